"""``python -m hiril.learner``: replay, updates, checkpoints, versioned weights, metrics.

    python -m hiril.learner --zenoh tcp/HOST:7447 --run default --algo hiril --run-dir runs/dist

Takes the gate's labelled Transitions (``transitions/<worker>``), appends each one to the
durable log ``<run-dir>/transitions.log`` (hiril.transport.translog) *before* adding it to
the prioritized replay, makes ``updates_per_step`` agent updates per transition after
``learning_starts`` (Algorithm 1, the same ``BaseAgent.update`` as the embedded trainer),
publishes a new weights version every ``publish_every`` updates, fills one
:class:`hiril.metrics.EpisodeRecorder` per (worker, episode) from the transitions and
writes the finished episodes to ``episodes.jsonl``: the embedded trainer's definitions;
with their TensorBoard scalars in ``tb/`` as hiril.train writes them (--no-tensorboard: none).

``--device cuda`` (or cuda:N, mps) runs the updates on that torch device: the replay stays in
NumPy on the CPU (a batch is moved over once per update) and the weights it publishes are CPU
tensors, so the gates, on the CPU, use them as a CPU learner's.

Restart with the same ``--run-dir``: the checkpoint (agent, replay with priorities,
counters, open episodes, log offset) is loaded and every log record after that offset is
added to replay again, so no delivered transition is lost.
"""

from __future__ import annotations

import logging
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
import tyro

from hiril.agents import AgentConfig
from hiril.agents.base import DeviceError, require_compiler, require_device
from hiril.agents.options import AgentOptions, Algo, LearnConfig
from hiril.env.drive_env import EnvConfig
from hiril.env.observation import check_slots
from hiril.learner.state import LearnerState
from hiril.replay.buffer import ReplayConfig
from hiril.train.config import TrainConfig, check_demos
from hiril.train.demos import DemosError, read_demos
from hiril.train.rundir import jsonable
from hiril.transport.codec import Decoder, Reject, Rejected, RejectionCounter
from hiril.transport.keys import check_id
from hiril.transport.messages import EpisodeAbort, LearnerProgress, TransitionMessage, WeightsMeta
from hiril.transport.service import (
    MetricsTicker,
    ServiceConfig,
    announce_ready,
    connect,
    parse_cli,
    setup_logging,
    stop_on_signals,
)
from hiril.transport.session import Node
from hiril.transport.weights import encode_policy, sha256

log = logging.getLogger("hiril.learner")
DRAIN_QUIET_S = 0.1  # at shutdown, a transition queue quiet this long is taken to be empty (s)


@dataclass(frozen=True)
class LearnerConfig(ServiceConfig):
    """The learner (one per run)."""

    learner_id: str = "learner-0"
    algo: Algo = "hiril"
    """Agent: hiril, td3, iarl or hula (must match the gate's)."""
    seed: int = 0
    """Agent seed (must match the gate's)."""
    run_dir: Path = Path("runs/dist")
    """Run directory, laid out as hiril.train's: config.json, transitions.log, episodes.jsonl,
    train_stats.jsonl, eval.jsonl, tb/ (TensorBoard), checkpoints/ (last.pt, best.pt), plots/."""
    agent: Annotated[AgentOptions, tyro.conf.OmitArgPrefixes] = field(default_factory=AgentOptions)
    """Agent options (hiril.agents.options, as hiril.train and hiril.gate nest them)."""
    learn: Annotated[LearnConfig, tyro.conf.OmitArgPrefixes] = field(default_factory=LearnConfig)
    """First update, update-to-data ratio and the torch --device of the updates
    (hiril.agents.options.LearnConfig, as hiril.train's; the gates stay on the CPU)."""
    utd_slack: float | None = 128.0
    """Rate limiter of the update-to-data ratio: when the transitions received run ahead of the
    updates (at --updates-per-step) by more than this many, the learner tells the gate to hold
    the policy's steps until it has caught up (LearnerProgress.limit), so a distributed run
    trains at the embedded ratio whatever the number of workers. None = off: the workers run
    free and the ratio is what the learner's speed makes it (learner/utd)."""
    episodes: int | None = None
    """Stop after this many finished training episodes (all workers together): final checkpoint,
    best.pt, plots, exit 0 (hiril.up --episodes stops the stack then). None = run until SIGTERM."""
    scenario: str = "0"
    """The workers' scenario: the periodic greedy evaluation drives it, and config.json records it."""
    obs: Literal["kinematic", "bev"] = TrainConfig.obs
    """The workers' observation (for the evaluation env and config.json; the agent takes the
    shape from the transitions)."""
    obs_gaps: bool = EnvConfig.obs_gaps
    """The workers' --obs-gaps (evaluation env, config.json)."""
    obs_slots: str = EnvConfig.obs_slots
    """The workers' --obs-slots (evaluation env, config.json)."""
    eval_every: int = TrainConfig.eval_every
    """Every this many finished episodes, run the greedy actor alone on eval_episodes episodes of
    --scenario on validation seeds in this process, as hiril.train does (eval.jsonl, best.pt,
    plots/eval.png); the workers wait meanwhile. 0 = off."""
    eval_episodes: int = TrainConfig.eval_episodes
    """Greedy episodes per periodic evaluation."""
    eval_seed: int = TrainConfig.eval_seed
    """First validation seed (hiril.train's)."""
    max_updates_per_pass: int = 8
    """At most this many updates between two looks at the bus (keeps weights/queries responsive)."""
    publish_every: int = 50
    """Publish a new weights version every this many updates."""
    checkpoint_every_s: float = 60.0
    """Write a checkpoint this often (s), and at exit."""
    train: bool = True
    """--no-train: only log and count transitions (benchmarks)."""
    tensorboard: bool = TrainConfig.tensorboard
    """Also write TensorBoard event files into <run-dir>/tb/, as hiril.train does: rollout/ and human/
    per episode, train/, replay/, learner/ per stats flush, eval/, at the received-transition
    (env-step) count (hiril.train.tensorboard). --no-tensorboard: the JSONL files only."""
    threads: int = 1
    """torch CPU threads."""
    demos: str | None = TrainConfig.demos
    """A Minari dataset id whose human steps pre-fill the replay's human part (D2) before the first
    update, as hiril.train --demos does (hiril.train.demos); checked against the first transition's
    observation shape. None: an empty replay."""
    demos_path: Path | None = TrainConfig.demos_path
    """Where --demos is looked up (hiril.train's; None: $MINARI_DATASETS_PATH, else ~/.minari/datasets)."""
    replay: ReplayConfig = field(default_factory=ReplayConfig)
    """Prioritized replay (Tables A1-A2)."""

    def __post_init__(self) -> None:
        super().__post_init__()
        check_id(self.learner_id, "--learner-id")
        check_demos(self.demos, self.algo)
        check_slots(self.obs_slots, "--obs-slots")
        if self.max_updates_per_pass < 1:
            raise ValueError(f"--max-updates-per-pass must be >= 1, got {self.max_updates_per_pass}")
        if self.publish_every < 1 or self.checkpoint_every_s <= 0 or self.threads < 1:
            raise ValueError("--publish-every >= 1, --checkpoint-every-s > 0 and --threads >= 1 needed")
        if self.utd_slack is not None and not self.utd_slack >= 0:
            raise ValueError(f"--utd-slack must be >= 0 transitions, or None (no rate limit), got {self.utd_slack}")
        if self.episodes is not None and self.episodes < 1:
            raise ValueError(f"--episodes must be >= 1, or None (until SIGTERM), got {self.episodes}")
        if self.eval_every < 0 or self.eval_episodes < 1:
            raise ValueError(f"--eval-every must be >= 0 (0 = off) and --eval-episodes >= 1, got {self.eval_every}, "
                             f"{self.eval_episodes}")
        self.agent_config()

    def agent_config(self) -> AgentConfig:
        """The learning agent's config: --algo, --seed, the agent options and --device."""
        return self.agent.agent_config(self.algo, self.seed, self.learn.device, self.learn.compile)

    def run_config(self) -> dict[str, Any]:
        """config.json of a run this learner starts: hiril.train's fields (so hiril.evaluate and
        hiril.experiments.compare read it unchanged), ``runtime: distributed`` and ``learner`` (this config).
        hiril.up writes a fuller one (with the gate's and workers' options) before starting it."""
        tc = TrainConfig(algo=self.algo, scenario=self.scenario, seed=self.seed, episodes=self.episodes or 1,
                         obs=self.obs, obs_gaps=self.obs_gaps, obs_slots=self.obs_slots, agent=self.agent,
                         learn=self.learn, replay=self.replay, eval_every=self.eval_every,
                         eval_episodes=self.eval_episodes, eval_seed=self.eval_seed, run_dir=self.run_dir,
                         threads=self.threads, tensorboard=self.tensorboard, demos=self.demos,
                         demos_path=self.demos_path)
        return {**jsonable(tc), "runtime": "distributed", "learner": jsonable(self)}


class LearnerService:
    """The learner's loop on an open node (role "learner"); :meth:`run_once` is one pass."""

    def __init__(self, cfg: LearnerConfig, node: Node, stop: threading.Event | None = None) -> None:
        import torch

        import hiril.agents  # noqa: F401 - import before READY, not on the first transition

        torch.set_num_threads(cfg.threads)
        self.cfg, self.node, self.keys = cfg, node, node.keys
        self.stop = stop or threading.Event()  # set on SIGTERM: a periodic evaluation ends early
        demos = read_demos(cfg.demos, cfg.demos_path) if cfg.demos is not None else None
        self.state = LearnerState(cfg.run_dir, cfg.algo, cfg.agent_config(), cfg.replay, config=cfg.run_config(),
                                  episode_limit=cfg.episodes, tensorboard=cfg.tensorboard, demos=demos,
                                  run_env={"obs": cfg.obs, "obs_gaps": cfg.obs_gaps, "obs_slots": cfg.obs_slots})
        self.counter = RejectionCounter()
        self.gates: set[str] = set()
        self.presence = node.watch_alive("gate")
        self.tq = node.subscribe(self.keys.transitions_all, capacity=65536)
        self.dec = Decoder(TransitionMessage, counter=self.counter, is_known_sender=self.gates.__contains__)
        self.blob_q = node.serve(self.keys.weights_blob)
        self.metrics = MetricsTicker(node, cfg.metrics_every_s, cfg.router_lost_warn_s)
        self._blob: bytes | None = None
        self._meta: WeightsMeta | None = None
        self._since_publish = 0
        self._next_ckpt = time.monotonic() + cfg.checkpoint_every_s
        self._next_meta = time.monotonic() + 2.0
        self._stats: dict[str, list[float]] = {}
        self.finished = False  # --episodes reached: main() stops, close() writes the final files
        self._limited = False
        self._limited_s = 0.0  # seconds the rate limiter held the gate's policy steps
        self._limited_since = 0.0
        self._next_progress = 0.0
        self._eval_env: Any = None
        self._best: tuple[float, float] | None = None
        self._next_eval = cfg.eval_every * (self.state.episodes_done // cfg.eval_every + 1) if cfg.eval_every else 0
        if self.state.agent is not None:  # restarted: publish past every version a gate may have used
            self.state.weight_version = max(self.state.weight_version, self.state.max_version_seen)
            self._publish_weights()

    # -- weights -----------------------------------------------------------------------
    def _publish_weights(self, bump: bool = True) -> None:
        st = self.state
        st.agent.env_steps = max(st.agent.env_steps, st.received)  # drives the gate's Eq. (21) schedule
        if bump:
            st.weight_version += 1
        self._blob = encode_policy(st.agent.policy_state())
        self._meta = WeightsMeta(sender=self.node.ident, version=st.weight_version, sha256=sha256(self._blob),
                                 nbytes=len(self._blob), learner_step=st.agent.n_updates, t_ns=time.time_ns())
        self.node.publish(self.keys.weights_meta, self._meta)
        log.info("published weights version %d after %d updates", st.weight_version, st.agent.n_updates)

    def _serve_blob(self) -> None:
        while (q := self.blob_q.try_recv()) is not None:
            with q:
                if self._blob is not None:
                    q.reply(q.key_expr, self._blob)

    # -- transitions ---------------------------------------------------------------------
    def _take(self, payload: bytes, key: str) -> int:
        msg = self.dec.decode(payload, key=key)
        if isinstance(msg, Rejected):
            return 0
        if msg.worker != self.keys.chunk(key, 1):
            self.counter.add(Rejected(Reject.SENDER_MISMATCH,
                                      f"worker {msg.worker!r} on the key of {self.keys.chunk(key, 1)!r}",
                                      key, msg.sender))
            return 0
        if self.state.is_duplicate(msg):  # a gate re-sent it after this learner restarted: logged already
            self.state.duplicates += 1
            return 0
        self.state.log.append(payload)  # durable before it counts as delivered (ARCHITECTURE §7)
        if isinstance(msg, EpisodeAbort):
            self.state.abort(msg)
            return 0
        self.state.add(msg)
        return 1

    def _update(self) -> None:
        st, cfg = self.state, self.cfg
        n = int(min(self.owed(), cfg.max_updates_per_pass))
        for _ in range(n):
            stats = st.agent.update(st.replay).to_dict()
            for k, v in stats.items():
                if v is not None:
                    self._stats.setdefault(k, []).append(float(v))
            self._since_publish += 1
            if self._since_publish >= cfg.publish_every:
                self._since_publish = 0
                self._publish_weights()

    def run_once(self) -> None:
        for item in self.presence.drain():  # a gate that has left stays known: its last transitions still count
            if item.kind == "put":
                self.gates.add(item.key.rsplit("/", 1)[-1])
        self._serve_blob()
        first = self.tq.get(timeout=0.005 if self.owed() < 1 else 0.0)
        new = 0
        st = self.state
        for item in ([first] if first else []) + self.tq.drain():
            done = st.episodes_done
            new += self._take(item.payload, item.key)
            if st.episodes_done != done:
                self._episode_done()
        if self.owed() >= 1:
            self._update()
        self._serve_blob()
        if self._meta is not None and time.monotonic() >= self._next_meta:  # for gates that (re)started since
            self._next_meta = time.monotonic() + 2.0
            self.node.publish(self.keys.weights_meta, self._meta)
        self._progress()
        if self.metrics.due():
            self._flush()
        if time.monotonic() >= self._next_ckpt:
            self._next_ckpt = time.monotonic() + self.cfg.checkpoint_every_s
            st.save()

    def _episode_done(self) -> None:
        """An episode finished: the periodic evaluation and the end of the run happen here, at the
        episode count hiril.train has them at, after the updates its steps are owed (as there).
        At the end the gate is told first (LearnerProgress.done), so no worker starts another step."""
        st, cfg = self.state, self.cfg
        due_eval = cfg.eval_every and cfg.train and st.episodes_done >= self._next_eval and st.agent is not None
        due_end = cfg.episodes is not None and st.episodes_done >= cfg.episodes and not self.finished
        if not (due_eval or due_end):
            return
        if due_end:
            self.finished = True
            log.info("%d episodes finished: the run is complete", st.episodes_done)
        # Done, or the hold while the updates catch up and the evaluation runs: said again after every
        # pass, as the gate lets the policy's steps go on after 10 s without a word (GateService._holding_back).
        self._progress(force=True, holding=bool(due_eval))
        while cfg.train and self.owed() >= 1:
            self._update()
            self._progress(holding=bool(due_eval))
        if due_eval:
            self._next_eval = cfg.eval_every * (st.episodes_done // cfg.eval_every + 1)
            self.periodic_eval()

    # -- update-to-data ratio ------------------------------------------------------------
    def owed(self) -> float:
        """Updates owed: Algorithm 1's updates_per_step for each transition from the learning_starts-th
        on (hiril.train's rule, so both runtimes make the same number of updates for the same data),
        less the updates made. Derived from the counters, so a restarted learner catches up."""
        st, learn = self.state, self.cfg.learn
        if not self.cfg.train or st.agent is None:
            return 0.0
        return max(0, st.received - learn.learning_starts + 1) * learn.updates_per_step - self._updates()

    def behind(self) -> float:
        """Transitions received beyond what the updates made cover at --updates-per-step (>= 0)."""
        utd = self.cfg.learn.updates_per_step
        return max(0.0, self.owed() / utd) if utd > 0 else 0.0

    def _updates(self) -> int:
        return self.state.agent.n_updates if self.state.agent is not None else 0

    def utd(self) -> float:
        """Measured update-to-data ratio: updates per transition from the learning_starts-th on (the
        transitions hiril.train updates after; 1.0 when every owed update is made)."""
        n = self.state.received - self.cfg.learn.learning_starts + 1
        return self._updates() / n if n > 0 else 0.0

    def _progress(self, force: bool = False, holding: bool = False) -> None:
        """Publish LearnerProgress (at most every 5 ms, at once when the limit flips). ``holding``:
        ask the gate to hold the policy's steps whatever the ratio (a periodic evaluation runs)."""
        behind = self.behind()
        limit = holding or (self.cfg.utd_slack is not None and behind > self.cfg.utd_slack)
        now = time.monotonic()
        if limit != self._limited:
            if limit:
                self._limited_since = now
            else:
                self._limited_s += now - self._limited_since
            self._limited = limit
            force = True
        if not force and now < self._next_progress:
            return
        self._next_progress = now + 0.005
        self.node.publish(self.keys.learner_progress, LearnerProgress(
            sender=self.node.ident, received=self.state.received, updates=self._updates(), behind=behind,
            limit=limit and not self.finished, done=self.finished, t_ns=time.time_ns()), block=False)

    # -- periodic evaluation ----------------------------------------------------------------
    def periodic_eval(self) -> dict[str, float] | None:
        """hiril.train's periodic greedy evaluation, here: the workers wait (the limiter holds them,
        and no transitions are taken meanwhile)."""
        from hiril.train.evaluate import periodic_eval

        if self._eval_env is None:
            from hiril.env import DriveEnv, EnvConfig  # libsumo: only when an evaluation runs

            self._eval_env = DriveEnv(self.cfg.scenario, obs=self.cfg.obs,
                                      config=EnvConfig(obs_gaps=self.cfg.obs_gaps, obs_slots=self.cfg.obs_slots))
        st = self.state
        def stop() -> bool:  # before each evaluation episode: keep the gate's hold fresh, heed SIGTERM
            self._progress(force=True, holding=True)
            return self.stop.is_set()

        row, self._best = periodic_eval(st.rundir, self._eval_env, st.agent, st.episodes_done, st.received,
                                        self.cfg.eval_seed, self.cfg.eval_episodes, self._best,
                                        self.state.rundir.config(), stop=stop)
        return row

    def values(self) -> dict[str, float]:
        st = self.state
        v = {"learner/received": st.received, "learner/episodes": st.episodes_done, "learner/aborts": st.aborts,
             "learner/episodes_cut": st.cut_episodes, "learner/duplicates": st.duplicates,
             "learner/log_records": st.log.records, "weights/version": st.weight_version,
             "train/updates": st.agent.n_updates if st.agent is not None else 0,
             "replay/size": len(st.replay) if st.replay is not None else 0,
             "replay/human": st.replay.n_human if st.replay is not None else 0,
             "learner/utd": self.utd(), "learner/behind": self.behind(),
             "learner/limited_s": self._limited_s + (time.monotonic() - self._limited_since if self._limited else 0.0),
             **self.counter.as_metrics()}
        v.update({f"learner/from/{k}": n for k, n in st.label_counts.items()})
        v["learner/episodes_beyond_limit"] = st.beyond_limit
        v["learner/transitions_beyond_limit"] = st.beyond_limit_rows
        return v

    def _flush(self) -> None:
        rec: dict[str, Any] = {k: float(np.mean(x)) for k, x in self._stats.items()}
        self._stats.clear()
        values = self.values()
        if rec:
            self.state.rundir.append("train_stats.jsonl", {**rec, **values, "t": time.time()},
                                     step=int(values["learner/received"]))
        self.metrics.publish({**values, **rec}, int(values["learner/received"]))  # rec keys are train/... already

    def close(self, drain_s: float = 2.0) -> None:
        """Leave, take what is still on its way, then checkpoint. The token goes first: from then
        on the gate holds what it finishes (for the next learner) instead of sending it here, and
        what it had sent before is taken and logged until DRAIN_QUIET_S pass without any
        (at most ``drain_s``). Without this a stopped learner lost what arrived while it saved its
        checkpoint, which a gate that dies too can no longer re-send."""
        self.node.withdraw()
        deadline = time.monotonic() + drain_s
        while time.monotonic() < deadline and (item := self.tq.get(timeout=DRAIN_QUIET_S)) is not None:
            for it in [item, *self.tq.drain()]:
                self._take(it.payload, it.key)
        self._flush()
        self.state.save()
        self.state.close()
        self._plot()
        if self._eval_env is not None:
            self._eval_env.close()

    def _plot(self) -> None:
        """plots/training.png and plots/eval.png, as hiril.train draws them."""
        from hiril.train.plots import plot_eval_curves, plot_training_curves

        rd = self.state.rundir
        label = f"{self.cfg.algo} seed {self.cfg.seed} (distributed)"
        episodes = list(rd.read("episodes.jsonl"))
        if episodes:
            plot_training_curves({label: [episodes]}, rd.plots / "training.png", title=rd.path.name)
        evals = list(rd.read("eval.jsonl"))
        if evals:
            plot_eval_curves({label: [evals]}, rd.plots / "eval.png", title=rd.path.name)


def main(argv: list[str] | None = None) -> int:
    cfg = parse_cli(LearnerConfig, argv, __doc__)
    setup_logging(cfg.log_level)
    stop = stop_on_signals()
    if cfg.tensorboard:  # before connecting: a missing package is one line and exit 2, as a bad option is
        from hiril.train.tensorboard import TensorBoardError, require_tensorboard

        try:
            require_tensorboard()
        except TensorBoardError as e:
            print(f"hiril.learner: {e}", file=sys.stderr)
            return 2
    try:  # before connecting: a device this machine lacks is one line and exit 2, as a bad option is
        require_device(cfg.learn.device)
        if cfg.learn.compile:
            require_compiler(cfg.learn.device)
    except DeviceError as e:
        print(f"hiril.learner: {e}", file=sys.stderr)
        return 2
    node = connect(cfg, "learner", cfg.learner_id)
    service = None
    try:
        service = LearnerService(cfg, node, stop)
        node.announce()
        announce_ready("learner", node.ident, cfg.zenoh)
        while not stop.is_set() and not service.finished:
            service.run_once()
        return 0
    except DemosError as e:  # --demos refused: one line and exit 2, as for a bad option
        print(f"hiril.learner: {e}", file=sys.stderr)
        return 2
    finally:
        if service is not None:
            service.close()
        node.close()


if __name__ == "__main__":
    sys.exit(main())
