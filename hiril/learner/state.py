"""The learner's durable state: agent, replay, open episodes, transition log, checkpoints.

Kept apart from the bus loop (hiril.learner) so that rebuilding after a restart —
checkpoint, then every log record after the checkpoint's offset — is plain code.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import numpy as np
import torch

from hiril.metrics import EpisodeRecorder
from hiril.replay.buffer import ReplayBuffer, ReplayConfig
from hiril.replay.buffer import Transition as ReplayTransition
from hiril.train.demos import Demos, prefill
from hiril.train.rundir import RunDir, save_checkpoint
from hiril.transport.codec import Decoder, Rejected
from hiril.transport.messages import EpisodeAbort, Transition, TransitionMessage, obs_from_bytes
from hiril.transport.translog import LOG_NAME, TransitionLog, read_records

log = logging.getLogger(__name__)

SEEN_EPISODES = 64  # episodes per worker remembered for duplicate checks
ABORTED = 1 << 30  # the "last step" of an aborted episode: nothing of it may follow


def to_replay(msg: Transition) -> ReplayTransition:
    """The replay row of a wire Transition (a_H and DU(s, a_H) are 0 when no human acted: Delta = 0)."""
    zeros = np.zeros(len(msg.action), dtype=np.float32)
    human = bool(msg.delta)
    return ReplayTransition(
        obs=obs_from_bytes(msg.obs, msg.obs_shape), action=np.asarray(msg.action, dtype=np.float32),
        reward=float(msg.reward_shaped), next_obs=obs_from_bytes(msg.next_obs, msg.obs_shape),
        terminated=bool(msg.terminated), truncated=bool(msg.truncated), delta=human,
        a_rl=np.asarray(msg.action_rl, dtype=np.float32),
        a_h=np.asarray(msg.action_h, dtype=np.float32) if human and msg.action_h is not None else zeros,
        du_rl=float(msg.du_rl), du_h=float(msg.du_h) if human and msg.du_h is not None else 0.0)


class LearnerState:
    """Everything the learner must not lose; see the module docstring."""

    def __init__(self, run_dir: Path, algo: str, agent_config: Any, replay_config: ReplayConfig,
                 config: Any = None, episode_limit: int | None = None, tensorboard: bool = False,
                 demos: Demos | None = None, run_env: dict[str, Any] | None = None) -> None:
        """``tensorboard``: also write the episodes' scalars to the run's event files (tb/,
        hiril.train.tensorboard) at the received-transition count; hiril.learner passes its
        --tensorboard (LearnerConfig.tensorboard, hiril.train's default). ``demos`` (--demos):
        pre-fill a new replay's human part with them when the first transition gives the
        observation shape, checked against it and ``run_env`` (the workers' obs options)."""
        self.rundir = RunDir(run_dir)
        self.demos, self.run_env = demos, dict(run_env or {})
        self.algo, self.agent_config, self.replay_config = algo, agent_config, replay_config
        self.agent: Any = None
        self.replay: ReplayBuffer | None = None
        self.received = self.episodes_done = self.aborts = self.weight_version = 0
        self.cut_episodes = 0  # open episodes ended because the worker's next one began (a gate was lost)
        self.max_version_seen = 0
        self.label_counts: dict[str, int] = {}
        self.recorders: dict[tuple[str, int], EpisodeRecorder] = {}
        self._written: set[tuple[str, int]] = set()  # episodes already in episodes.jsonl (rebuild only)
        # worker -> {episode: last logged step, ABORTED after its abort}, the latest SEEN_EPISODES
        # episodes per worker: a gate re-sends what a killed learner may have lost (is_duplicate()).
        self.seen: dict[str, dict[int, int]] = {}
        self.duplicates = 0
        self.episode_limit: int | None = episode_limit
        self.beyond_limit = 0  # episodes that finished after the limit (in flight when the run ended)
        self.beyond_limit_rows = 0  # their transitions: in transitions.log, not in the replay
        ckpt = self.rundir.checkpoints / "last.pt"
        offset = 0
        if ckpt.exists():
            offset = self._load(ckpt)
        elif not (self.rundir.path / "config.json").exists():
            self.rundir.create(config if config is not None else {"algo": algo}, exist_ok=True)
        self.rundir.record_start("hiril.learner", episode=self.episodes_done, env_steps=self.received)
        if tensorboard:  # before the log is re-read: an episode it finishes for the first time is logged there too
            self.rundir.open_tensorboard()
        log_path = self.rundir.path / LOG_NAME
        if log_path.exists():
            self._rebuild(log_path, offset)
        self.log = TransitionLog(log_path)

    # -- data ---------------------------------------------------------------------------
    def _ensure(self, obs_shape: list[int]) -> None:
        if self.agent is None:
            from hiril.agents import make_agent

            if self.demos is not None:  # refused before there is a replay a checkpoint could keep without them
                self.demos.check(tuple(obs_shape), 2, self.run_env)
            self.agent = make_agent(self.algo, tuple(obs_shape), 2, self.agent_config)
            self.replay = ReplayBuffer(tuple(obs_shape), 2, self.replay_config)
            if self.demos is not None:  # a new replay: a restarted learner's checkpoint holds them already
                kept = prefill(self.replay, self.demos)
                log.info("--demos %s: %d human steps of %d episodes pre-filled the replay (D2)",
                         self.demos.dataset_id, kept, self.demos.episodes)

    def is_duplicate(self, msg: Transition | EpisodeAbort) -> bool:
        """True when ``msg`` is already logged (a gate's re-send after this learner restarted)."""
        last = self.seen.get(msg.worker, {}).get(msg.episode)
        if last is None:
            return False
        return last == ABORTED or (isinstance(msg, Transition) and msg.step <= last)

    def _mark(self, worker: str, episode: int, step: int) -> None:
        eps = self.seen.setdefault(worker, {})
        eps[episode] = max(step, eps.get(episode, -1))
        while len(eps) > SEEN_EPISODES:
            del eps[min(eps)]

    def add(self, msg: Transition) -> None:
        """One delivered transition: replay row, episode metrics, label counts. Once the run has its
        episode_limit, a transition still arriving (from an episode in flight) is logged, not trained on."""
        for w, e in [k for k in self.recorders if k[0] == msg.worker and k[1] < msg.episode]:
            self._cut(w, e)
        self._mark(msg.worker, msg.episode, msg.step)
        if self.episode_limit is not None and self.episodes_done >= self.episode_limit:
            self.beyond_limit_rows += 1
            return
        self._ensure(msg.obs_shape)
        assert self.replay is not None
        self.replay.add(to_replay(msg))
        self.received += 1
        key = f"{msg.worker}/{msg.source}"
        self.label_counts[key] = self.label_counts.get(key, 0) + 1
        self.max_version_seen = max(self.max_version_seen, msg.weight_version)
        rec = self.recorders.setdefault((msg.worker, msg.episode), EpisodeRecorder(msg.episode, msg.worker))
        rec.step(msg.reward, msg.reward_shaped - msg.reward, bool(msg.delta), msg.info,
                 fallback=msg.source == "fallback", lookahead=msg.lookahead)
        if msg.terminated or msg.truncated:  # the extra hiril.train's episodes carry
            self._finish(msg.worker, msg.episode, du_rl_last=msg.du_rl, human_at_end=bool(msg.delta))

    def abort(self, msg: EpisodeAbort) -> None:
        """The worker vanished: its open episode ends as truncated."""
        self._mark(msg.worker, msg.episode, ABORTED)
        self.aborts += 1
        self._finish(msg.worker, msg.episode, truncated=True, end=msg.reason)

    def _cut(self, worker: str, episode: int) -> None:
        """A gate delivers a worker's steps in order, so a row of a later episode means this open
        one will get no more: its gate died mid-episode (no EpisodeAbort) and the next gate
        started the worker at the next episode number. It ends truncated, as a lost worker's does."""
        log.warning("episode %d of %s ended without its last step (its gate was lost): truncated", episode, worker)
        self._mark(worker, episode, ABORTED)
        self.cut_episodes += 1
        self._finish(worker, episode, truncated=True, end="gate_lost")

    def _finish(self, worker: str, episode: int, **extra: Any) -> None:
        rec = self.recorders.pop((worker, episode), None)
        if rec is None:
            return
        if self.episode_limit is not None and self.episodes_done >= self.episode_limit:
            self.beyond_limit += 1  # the run has its --episodes: logged (transitions.log), not a training episode
            return
        self.episodes_done += 1
        if (worker, episode) not in self._written:
            # Global step: the env steps received so far (this episode's last one included), as hiril.train's.
            self.rundir.append("episodes.jsonl", rec.finish(**extra).to_dict(), step=self.received)

    # -- persistence ---------------------------------------------------------------------
    def save(self) -> Path | None:
        """Checkpoint (atomic rename); the log is fsynced first so its offset is durable."""
        self.log.sync()
        state = {
            "agent": self.agent.state_dict() if self.agent is not None else None,
            "episode": self.episodes_done,  # as in hiril.train's checkpoints (hiril.evaluate reports it)
            "obs_shape": list(self.agent.obs_shape) if self.agent is not None else None,
            "replay": self.replay.state_dict() if self.replay is not None else None,
            "counters": {"received": self.received, "episodes_done": self.episodes_done, "aborts": self.aborts,
                         "cut_episodes": self.cut_episodes,
                         "weight_version": self.weight_version, "max_version_seen": self.max_version_seen},
            "label_counts": dict(self.label_counts),
            "recorders": {f"{w}|{e}": dict(vars(r)) for (w, e), r in self.recorders.items()},
            "log_offset": self.log.offset,
            "seen": {w: dict(eps) for w, eps in self.seen.items()},
        }
        self.rundir.checkpoints.mkdir(parents=True, exist_ok=True)
        return save_checkpoint(state, self.rundir.checkpoints / "last.pt")

    def _load(self, path: Path) -> int:
        from hiril.agents import agent_from_state

        state = torch.load(path, weights_only=False, map_location="cpu")
        if state["agent"] is not None:
            shape = tuple(state["obs_shape"])
            # The checkpoint's agent config, on this learner's --device (a GPU run goes on on a CPU and back).
            self.agent = agent_from_state(state["agent"], shape, 2, self.agent_config.device)
            self.replay = ReplayBuffer(shape, 2, self.replay_config)
            self.replay.load_state_dict(state["replay"])
        c = state["counters"]
        self.received, self.episodes_done, self.aborts = c["received"], c["episodes_done"], c["aborts"]
        self.cut_episodes = c.get("cut_episodes", 0)  # older checkpoints lack it
        self.weight_version, self.max_version_seen = c["weight_version"], c["max_version_seen"]
        self.label_counts = dict(state["label_counts"])
        for k, d in state["recorders"].items():
            w, e = k.rsplit("|", 1)
            rec = EpisodeRecorder(int(e), w)  # a field newer than the checkpoint keeps its initial value
            rec.__dict__.update(d)
            self.recorders[(w, int(e))] = rec
        self.seen = {w: {int(e): int(n) for e, n in eps.items()} for w, eps in state.get("seen", {}).items()}
        log.info("checkpoint %s: %d transitions, weights v%d", path, self.received, self.weight_version)
        return int(state["log_offset"])

    def _rebuild(self, path: Path, offset: int) -> None:
        dec = Decoder(TransitionMessage)
        self._written = {(r.get("worker", ""), int(r["episode"])) for r in self.rundir.read("episodes.jsonl")}
        n = 0
        for _, payload in read_records(path, offset):
            msg = dec.decode(payload)
            if isinstance(msg, Rejected):
                continue
            if isinstance(msg, EpisodeAbort):
                self.abort(msg)
            else:
                self.add(msg)
                n += 1
        self._written = set()
        if n:
            log.info("re-added %d logged transitions after the checkpoint (log offset %d)", n, offset)

    def close(self) -> None:
        self.log.close()
        self.rundir.close()
