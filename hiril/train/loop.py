"""Embedded training: env + agent + risk gate + simulated operator + learner in one process.

    python -m hiril.train --algo hiril --scenario 0 --seed 0 --episodes 400 --operator expert

Algorithm 1 of the paper, one update per env step. Writes a run directory (see
hiril.train.rundir) with the resolved config, per-episode metrics, training stats,
TensorBoard event files (tb/, hiril.train.tensorboard; --no-tensorboard: none), every
transition with its labels in transitions.log (the learner's log, hiril.transport.translog;
--no-transitions: none), checkpoints and PNG plots. ``--resume DIR`` continues a run from its
last checkpoint. ``--demos ID`` pre-fills the replay's human part from a Minari dataset
(hiril.train.demos).
"""

from __future__ import annotations

import dataclasses
import logging
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from hiril.agents import BaseAgent, make_agent
from hiril.agents.base import DeviceError, require_compiler, require_device
from hiril.env.training_view import TrainingView, episode_seed
from hiril.gate.decision import Gate
from hiril.gate.intervention import EpisodeInterventions
from hiril.metrics import EpisodeMetrics, EpisodeRecorder, RollingSummary, step_info
from hiril.replay.buffer import ReplayBuffer, Transition
from hiril.train.config import TrainConfig, config_from_json
from hiril.train.plots import plot_eval_curves, plot_training_curves
from hiril.train.rundir import RunDir, jsonable, run_name, save_checkpoint
from hiril.transport.codec import encode
from hiril.transport.messages import Transition as LoggedTransition
from hiril.transport.messages import obs_to_bytes
from hiril.transport.translog import LOG_NAME, TransitionLog

log = logging.getLogger(__name__)

class Trainer:
    """Runs :class:`TrainConfig`; ``run()`` returns the per-episode metrics."""

    def __init__(self, config: TrainConfig) -> None:
        from hiril.env import DriveEnv, EnvConfig  # libsumo is imported here, not at module import
        from hiril.operators.models import DangerMonitor, make_operator

        self.config = c = config
        require_device(c.learn.device)  # --device: refused before the env starts and anything is written
        if c.learn.compile:
            require_compiler(c.learn.device)
        if c.tensorboard:  # before anything is written: a missing package leaves no half-made run directory
            from hiril.train.tensorboard import require_tensorboard

            require_tensorboard()
        torch.set_num_threads(c.threads)
        env_cfg = EnvConfig(obs_gaps=c.obs_gaps, obs_slots=c.obs_slots)
        self.env = DriveEnv(c.scenario, obs=c.obs, time_limit_s=c.time_limit_s, config=env_cfg)
        obs_shape = self.env.observation_space.shape
        act_dim = int(self.env.action_space.shape[0])
        self.agent: BaseAgent = make_agent(c.algo, obs_shape, act_dim, c.agent_config())
        self.replay = ReplayBuffer(obs_shape, act_dim, c.replay)
        # The operator is seeded apart from the agent so that changing one does not move the other.
        self.operator = (None if c.operator == "none" or c.algo == "td3"
                         else make_operator(c.operator, seed=c.seed + 7919))
        self.monitor = DangerMonitor()
        self.gate = Gate(self.agent, c.intervention, has_operator=self.operator is not None, seed=c.seed)
        self.interventions = EpisodeInterventions(c.intervention)
        space = self.env.observation_space
        # --sensor-range and --obs-noise: their draws come from a generator of their own (view.rng).
        self.view = TrainingView(c.view.sensor_range, c.view.obs_noise, c.seed, space.low, space.high,
                                 kinematic=c.obs == "kinematic")
        if c.view.sensor_range is not None and c.obs != "kinematic":
            log.info("--sensor-range applies to the kinematic observation only; not used with --obs %s", c.obs)
        self.episode = 0
        self.total_steps = 0
        self._update_debt = 0.0  # updates owed at the update-to-data ratio (fractional ratios accumulate)
        self.history: list[EpisodeMetrics] = []
        self.best: tuple[float, float] | None = None  # (success, reward) of checkpoints/best.pt
        self._stats_acc: dict[str, list[float]] = {}
        self._log_offset: int | None = None  # the transition log's length at the checkpoint resumed from
        if c.resume is not None:
            self.rundir = RunDir(c.resume)
            self._check_resume_config(self.rundir.config())
            self._load(self.rundir.checkpoints / "last.pt")
        else:
            if c.demos is not None:  # before the run directory: a dataset refused leaves none behind
                self._prefill_demos(obs_shape, act_dim)
            path = c.run_dir or c.runs_root / run_name(
                f"s{c.scenario}" if c.scenario.isdigit() else Path(c.scenario).stem, c.algo, c.seed)
            self.rundir = RunDir(path).create(c)
        self.translog = self._open_transition_log() if c.transitions else None
        self.rundir.record_start("hiril.train", episode=self.episode, env_steps=self.total_steps)
        if c.tensorboard:
            # Resumed: events written after the checkpoint (by a run that was killed) are hidden.
            self.rundir.open_tensorboard(purge_step=self.total_steps + 1 if c.resume is not None else None)

    # ------------------------------------------------------------------ loop
    def run(self) -> list[EpisodeMetrics]:
        from tqdm.auto import tqdm

        c = self.config
        bar = tqdm(total=c.episodes, initial=self.episode, disable=not c.progress, unit="ep", dynamic_ncols=True)
        rolling = RollingSummary(window=50)
        for m in self.history[-50:]:
            rolling.add(m)
        t0 = time.perf_counter()
        try:
            while self.episode < c.episodes:
                if c.max_steps is not None and self.total_steps >= c.max_steps:
                    break
                m = self.run_episode()
                self.history.append(m)
                self.rundir.append("episodes.jsonl", m.to_dict(), step=self.total_steps)
                self._flush_stats()
                s = rolling.add(m)
                bar.update(1)
                bar.set_postfix(reward=f"{m.reward:.1f}", coll=f"{s.collision_rate:.2f}",
                                interv=f"{s.episode_intervention_rate:.2f}", succ=f"{s.success_rate:.2f}")
                if c.eval_every and self.episode % c.eval_every == 0:
                    self.periodic_eval()
                if self.episode % c.checkpoint_every == 0:
                    self.save()
        finally:
            bar.close()
        self.save()
        self.plot()
        log.info("trained %d episodes, %d steps in %.1f s", self.episode, self.total_steps, time.perf_counter() - t0)
        return self.history

    def run_episode(self) -> EpisodeMetrics:
        """One training episode (acting, the gate, the operator, the updates); run() adds the logging."""
        c = self.config
        seed = episode_seed(c.seed, self.episode)
        obs, _ = self.env.reset(seed=seed)
        self.view.reset(seed)  # per episode, as every hiril.sim worker does
        obs = self.view(obs)
        if self.operator is not None:
            self.operator.reset(seed=seed)
        self.monitor.reset()
        self.interventions.reset()
        rec = EpisodeRecorder(self.episode)
        done = False
        ahead_model = None
        if self.gate.lookahead is not None:  # the episode's rollout model, from its step-0 scene as a gate reads it
            ahead_model = self.gate.lookahead.model("", self.episode, self.env.scene().to_dict()["road"],
                                                    self.env.layout())
            if ahead_model is None:  # (a city route's layout is refused at start-up: check_for_algo)
                why = self.gate.lookahead.refused.get("")
                raise ValueError(f"--lookahead-steps needs a kinematic observation: {why}")
        while not done:
            scene_cache: list[Any] = []

            def scene(scene_cache: list[Any] = scene_cache):  # bound now: called within this step only
                if not scene_cache:
                    scene_cache.append(self.env.scene())
                return scene_cache[0]

            d = self.gate.propose(obs[None], explore=True, wants_control=lambda i: self.monitor.wants_control(scene()),
                                  holding=np.array([self.interventions.holding]), models=[ahead_model])
            a_rl, delta = d.a_rl[0], bool(d.delta[0])
            a_h = np.asarray(self.operator.act(scene()), dtype=np.float32) if delta else None
            st = self.gate.settle(obs, a_rl, float(d.du_rl[0]), "human" if delta else "rl", a_h)
            action = st.action
            next_obs, reward, terminated, truncated, info = self.env.step(action)
            next_obs = self.view(next_obs)
            step = self.interventions.record(delta, float(reward))  # Eq. (25)
            self.replay.add(Transition(obs, action, step.reward_shaped, next_obs, terminated, truncated,
                                       st.delta, st.a_rl, st.a_h, st.du_rl, st.du_h))
            if self.translog is not None:
                self._log_step(rec.steps, obs, next_obs, st, float(reward), step.reward_shaped, terminated,
                               truncated, info)
            rec.step(float(reward), step.shaping, delta, info,
                     lookahead=None if d.ahead is None else bool(d.ahead[0]))  # None: the look-ahead is off
            self.total_steps += 1
            if self.total_steps >= c.learn.learning_starts:
                self._update_debt += c.learn.updates_per_step
                while self._update_debt >= 1.0:
                    self._update_debt -= 1.0
                    self._accumulate(self.agent.update(self.replay).to_dict())
            obs = next_obs
            done = terminated or truncated
            if c.max_steps is not None and self.total_steps >= c.max_steps:
                break
        self.episode += 1
        return rec.finish(seed=seed, du_rl_last=float(d.du_rl[0]), human_at_end=delta)

    def _log_step(self, t: int, obs: np.ndarray, next_obs: np.ndarray, st: Any, reward: float, reward_shaped: float,
                  terminated: bool, truncated: bool, info: dict[str, Any]) -> None:
        """Step t of this episode into transitions.log, as the gate sends it to hiril.learner: worker "",
        the station is the simulated operator's name, the weight version the agent's update count."""
        assert self.translog is not None
        o, shape = obs_to_bytes(obs)
        human = st.source == "human"
        self.translog.append(encode(LoggedTransition(
            sender="hiril.train", worker="", episode=self.episode, step=t, obs=o, next_obs=obs_to_bytes(next_obs)[0],
            obs_shape=shape, action=st.action.tolist(), action_rl=st.a_rl.tolist(),
            action_h=st.a_h.tolist() if human else None, reward=reward, reward_shaped=float(reward_shaped),
            terminated=bool(terminated), truncated=bool(truncated), du_rl=st.du_rl, du_h=st.du_h if human else None,
            delta=int(st.delta), source=st.source, station=self.config.operator if human else "",
            weight_version=self.agent.n_updates, info=step_info(info))))

    def _open_transition_log(self) -> TransitionLog:
        """transitions.log, cut back to the checkpoint resumed from: the steps a killed run logged after
        it are taken again, and logged again, by this one."""
        path = self.rundir.path / LOG_NAME
        if self.config.resume is not None and path.exists():
            if self._log_offset is None:
                log.warning("--resume: the checkpoint records no length of %s; it is kept whole and goes on", path)
            elif path.stat().st_size > self._log_offset:
                os.truncate(path, self._log_offset)
        elif self.config.resume is not None:
            log.info("--resume: the run kept no transitions.log; it starts now, at episode %d", self.episode)
        return TransitionLog(path, fsync_every=4096)  # fsynced at each checkpoint (save)

    def _prefill_demos(self, obs_shape: tuple[int, ...], act_dim: int) -> None:
        """--demos: the dataset's human steps into the replay's human part (D2), before any step."""
        from hiril.train.demos import prefill, read_demos

        c = self.config
        demos = read_demos(c.demos, c.demos_path)
        demos.check(obs_shape, act_dim, {"obs": c.obs, "obs_gaps": c.obs_gaps, "obs_slots": c.obs_slots})
        kept = prefill(self.replay, demos)
        log.info("--demos %s: %d human steps of %d episodes pre-filled the replay (D2)%s", c.demos, kept,
                 demos.episodes, "" if kept == len(demos) else f"; the newest {kept} of {len(demos)} (replay capacity)")

    def _accumulate(self, stats: dict[str, float]) -> None:
        for k, v in stats.items():
            self._stats_acc.setdefault(k, []).append(v)

    def _flush_stats(self) -> None:
        if not self._stats_acc:
            return
        rec: dict[str, float] = {k: float(np.mean(v)) for k, v in self._stats_acc.items()}
        rec.update({"episode": self.episode, "time/env_steps": self.total_steps,
                    "risk/expl_std": self.agent.exploration_std(), "risk/tau": self.gate.tau_risk,
                    "risk/budget": self.gate.threshold.budget(), "replay/size": len(self.replay),
                    "replay/human": self.replay.n_human})
        self.rundir.append("train_stats.jsonl", rec, step=self.total_steps)
        self._stats_acc.clear()

    def periodic_eval(self) -> dict[str, float] | None:
        """Greedy actor on validation seeds of the training scenario (same env; the next
        training episode resets it with its own seed, so training is unchanged)."""
        from hiril.train.evaluate import periodic_eval

        c = self.config
        row, self.best = periodic_eval(self.rundir, self.env, self.agent, self.episode, self.total_steps, c.eval_seed,
                                       c.eval_episodes, self.best, jsonable(c))
        return row

    # ------------------------------------------------------------------ persistence
    def save(self) -> Path:
        """Checkpoint: networks + optimizers + counters + RNG (agent), replay + priorities, trainer state."""
        state = {
            "agent": self.agent.state_dict(),
            "replay": self.replay.state_dict(),
            "episode": self.episode,
            "total_steps": self.total_steps,
            "update_debt": self._update_debt,
            "operator_rng": self._operator_rng_state(),
            "obs_rng": self.view.rng.bit_generator.state,
            "threshold": self.gate.threshold.state_dict(),
            "takeover_rng": self.gate.rng.bit_generator.state,
            "best": self.best,
            "config": dataclasses.asdict(self.config),
            "log_offset": self._synced_log_offset(),
        }
        self.rundir.checkpoints.mkdir(parents=True, exist_ok=True)
        path = save_checkpoint(state, self.rundir.checkpoints / f"ckpt_{self.episode:05d}.pt")
        save_checkpoint(state, self.rundir.checkpoints / "last.pt")
        return path

    def _synced_log_offset(self) -> int | None:
        """transitions.log's length, fsynced, for the checkpoint (None without a log)."""
        if self.translog is None:
            return None
        self.translog.sync()
        return self.translog.offset

    #: Options that may change when a run is resumed; everything else must match config.json.
    #: (learn.device: where the updates run; a GPU run may go on on a CPU and back.)
    RESUMABLE = ("episodes", "max_steps", "eval_every", "eval_episodes", "resume", "run_dir", "runs_root", "progress",
                 "checkpoint_every", "threads", "tensorboard", "learn.device")

    def _check_resume_config(self, saved: dict[str, Any]) -> None:
        run, now = jsonable(config_from_json(saved)), jsonable(self.config)
        diff = [(k, a, b) for k, a, b in config_diff(run, now)
                if k not in self.RESUMABLE and k.split(".")[0] not in self.RESUMABLE]
        if diff:
            raise ValueError(f"--resume {self.config.resume}: options differ from the run's config.json: "
                             + ", ".join(f"{k} (run: {a!r}, now: {b!r})" for k, a, b in diff)
                             + "; pass the run's own values (only " + ", ".join(self.RESUMABLE) + " may change)")

    def _operator_rng_state(self) -> dict | None:
        rng = getattr(self.operator, "rng", None)
        return rng.bit_generator.state if isinstance(rng, np.random.Generator) else None

    def _load(self, path: Path) -> None:
        if not path.exists():
            raise FileNotFoundError(f"no checkpoint at {path}; --resume needs a run directory with checkpoints/last.pt")
        state = torch.load(path, weights_only=False, map_location="cpu")
        diff = [d for d in config_diff(state["agent"].get("config") or {}, jsonable(self.agent.config))
                if d[0] != "device"]  # where it ran is no setting of the method (--device may change)
        if diff:
            # The options match config.json (checked above), so these are library defaults that
            # changed since the run was made (docs/changelog.md). A resumed run goes
            # on as it was: with the checkpoint's own agent config.
            log.warning("--resume %s: the run was made with agent settings that today's defaults change (%s); "
                        "it goes on with its own", self.config.resume,
                        ", ".join(f"{k}: run {a!r}, default now {b!r}" for k, a, b in diff))
            from hiril.agents import agent_from_state

            self.agent = agent_from_state(state["agent"], self.agent.obs_shape, self.agent.act_dim,
                                          self.config.learn.device)
            self.gate = Gate(self.agent, self.config.intervention, has_operator=self.operator is not None,
                             seed=self.config.seed)
        else:
            self.agent.load_state_dict(state["agent"])
        self.replay.load_state_dict(state["replay"])
        self.episode, self.total_steps = int(state["episode"]), int(state["total_steps"])
        self._update_debt = float(state.get("update_debt", 0.0))
        self.best = tuple(state["best"]) if state.get("best") is not None else None
        self._log_offset = state.get("log_offset")  # None: a checkpoint from before transitions.log
        if "threshold" in state:
            self.gate.threshold.load_state_dict(state["threshold"])
        if "takeover_rng" in state:
            self.gate.rng.bit_generator.state = state["takeover_rng"]
        if state.get("operator_rng") and hasattr(self.operator, "rng"):
            self.operator.rng.bit_generator.state = state["operator_rng"]
        if state.get("obs_rng"):
            self.view.rng.bit_generator.state = state["obs_rng"]
        dropped = self.rundir.cut_back(self.episode)  # a killed run's rows after the checkpoint: taken again now
        if dropped:
            log.info("--resume: from episode %d; dropped what the run logged after that checkpoint: %s", self.episode,
                     ", ".join(f"{n} {k} rows" for n, k in dropped.items()))
        self.history = [EpisodeMetrics(**{k: v for k, v in r.items() if k in EpisodeMetrics.__dataclass_fields__})
                        for r in self.rundir.episodes()][: self.episode]

    def plot(self) -> Path:
        label = f"{self.config.algo} seed {self.config.seed}"
        evals = list(self.rundir.read("eval.jsonl"))
        if evals:
            plot_eval_curves({label: [evals]}, self.rundir.plots / "eval.png", title=str(self.rundir.path.name))
        return plot_training_curves({label: [[m.to_dict() for m in self.history]]},
                                    self.rundir.plots / "training.png", title=str(self.rundir.path.name))

    def close(self) -> None:
        self.env.close()
        if self.translog is not None:
            self.translog.close()
        self.rundir.close()


def config_diff(saved: dict[str, Any], now: dict[str, Any], prefix: str = "") -> list[tuple[str, Any, Any]]:
    """(dotted key, saved, now) for every value of two plain config dicts that differs; keys only
    one side has (fields added or removed since) are not compared."""
    out: list[tuple[str, Any, Any]] = []
    for k in sorted(saved.keys() & now.keys()):
        a, b = saved[k], now[k]
        if isinstance(a, dict) and isinstance(b, dict):
            out += config_diff(a, b, f"{prefix}{k}.")
        elif (list(a) if isinstance(a, (list, tuple)) else a) != (list(b) if isinstance(b, (list, tuple)) else b):
            out.append((prefix + k, a, b))
    return out


def main(argv: list[str] | None = None) -> None:
    import tyro

    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    config = tyro.cli(TrainConfig, args=argv, description=__doc__)
    if config.resume is not None and (Path(config.resume) / "config.json").exists():
        # --resume DIR: every option not given on the command line is the run's own (config.json),
        # not today's default; one given that differs is refused by the Trainer (unless resumable).
        base = dataclasses.replace(config_from_json(RunDir(config.resume).config()), resume=config.resume)
        config = tyro.cli(TrainConfig, args=argv, description=__doc__, default=base)
    from hiril.train.demos import DemosError
    from hiril.train.tensorboard import TensorBoardError

    log.info("%s", config.lookahead_note)

    try:
        trainer = Trainer(config)
    except (TensorBoardError, DemosError, DeviceError) as e:  # one line and exit 2, as for a bad option
        print(f"hiril.train: {e}", file=sys.stderr)
        raise SystemExit(2) from None
    try:
        trainer.run()
    finally:
        trainer.close()
    print(f"run directory: {trainer.rundir.path}")


if __name__ == "__main__":
    main()
