"""The review page: a run's takeovers, one by one, played back on the console's canvas (docs/console.md, "Review").

``python -m hiril.console --review RUN_DIR`` (a run directory, or a folder of them) serves:

* ``/review`` (``?run=NAME`` picks a run; ``/`` opens it with --review): the page;
* ``/review/runs.json``: the runs it can show (names of directories with config.json and transitions.log);
* ``/review/takeovers.json?run=NAME``: the takeovers (:meth:`hiril.console.replay.RunLog.takeovers`) and tau;
* ``/review/episode.json?run=NAME&worker=W&episode=E``: the episode replayed exactly
  (:func:`hiril.console.replay.replay_episode`): the road, one scene per state, and per step what the log
  says (DU(s, a_RL), a_RL, a_H, the applied action, who drove, the station), the replay's check against
  the log, and where a checkpoint exists the intended path of each step.

The intended path is :class:`hiril.gate.intention.IntentionPlanner`'s, from the logged observation and
a_RL of the step, with the run's **last checkpoint** (``checkpoints/last.pt``): the weights at the end of the
run, not those that drove then (the log names the version of those, ``weight_version``; they are not kept).
It is computed in a child process that holds torch (hiril.console.policy_child), so that the console's own
process never imports it: torch's start costs seconds, and so does its exit on a loaded machine, which
would hold up the console's shutdown.

Only run names listed by ``runs.json`` are opened: a query cannot name any other path. Replays run one
at a time (libsumo holds one simulation per process), each once: the last few are kept.
"""

from __future__ import annotations

import asyncio
import logging
import threading
from collections import OrderedDict
from dataclasses import fields
from pathlib import Path
from typing import Any

from aiohttp import web

from hiril.console import policy_child
from hiril.console.bridge import scene_for_page
from hiril.console.replay import RunLog, env_options, replay_episode
from hiril.gate.config import GateConfig
from hiril.gate.intervention import run_tau
from hiril.transport.translog import LOG_NAME

log = logging.getLogger(__name__)

REVIEW_HTML = Path(__file__).parent / "static" / "review.html"
KEEP = 8
"""Replayed episodes kept in memory."""
LAST = Path("checkpoints") / "last.pt"
INTENTION = {k: next(f.default for f in fields(GateConfig) if f.name == f"intention_{k}")
             for k in ("steps", "every", "du_points", "compiled")}
"""The path drawn, as the gate draws it live (its defaults: 2 s at 0.1 s, the policy re-chosen every 0.5 s,
DU at 3 rolled points, compiled)."""


def find_runs(root: Path) -> dict[str, Path]:
    """name -> run directory: ``root`` itself when it is a run, else its subdirectories that are."""
    def is_run(p: Path) -> bool:
        return (p / "config.json").is_file() and (p / LOG_NAME).is_file()

    if is_run(root):
        return {root.name: root}
    return {p.name: p for p in sorted(root.iterdir()) if p.is_dir() and is_run(p)} if root.is_dir() else {}


class ReviewPages:
    """The review routes over one folder of runs."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root) if root else None
        self._lock = threading.Lock()  # one replay at a time: one env, one libsumo
        self._runs: dict[str, RunLog] = {}
        self.child = policy_child.TorchChild()  # the intended paths: torch stays out of the console's process
        self._done: OrderedDict[tuple[str, str, int], dict[str, Any]] = OrderedDict()
        self._env: Any = None
        self._env_key: Any = None

    def routes(self) -> list[web.RouteDef]:
        return [web.get("/review", self._page), web.get("/review/runs.json", self._list),
                web.get("/review/takeovers.json", self._takeovers), web.get("/review/episode.json", self._episode)]

    async def _page(self, _req: web.Request) -> web.FileResponse:
        return web.FileResponse(REVIEW_HTML)

    def _names(self) -> dict[str, Path]:
        if self.root is None:
            raise web.HTTPNotFound(text="this console reviews no runs: start it with --review RUN_DIR")
        return find_runs(self.root)

    def _run(self, req: web.Request) -> tuple[str, RunLog]:
        names = self._names()
        name = req.query.get("run") or (next(iter(names)) if len(names) == 1 else "")
        if name not in names:
            raise web.HTTPNotFound(text=f"no run {name!r} here: pick one of {sorted(names)}")
        run = self._runs.get(name)
        if run is None:  # read once (a live run's later records show after a console restart)
            run = self._runs[name] = RunLog.read(names[name])
        return name, run

    async def _list(self, _req: web.Request) -> web.Response:
        return web.json_response({"runs": sorted(self._names())})

    async def _takeovers(self, req: web.Request) -> web.Response:
        name, run = await asyncio.get_running_loop().run_in_executor(None, self._run, req)
        return web.json_response({"run": name, "config": {k: run.config.get(k) for k in ("algo", "scenario", "seed",
                                                                                        "runtime", "operator")},
                                  "episodes": len(run.episodes), "tau": self._tau(run),
                                  "takeovers": [t.to_dict() for t in run.takeovers()]})

    async def _episode(self, req: web.Request) -> web.Response:
        try:
            worker, episode = req.query.get("worker", ""), int(req.query["episode"])
        except (KeyError, ValueError):
            raise web.HTTPBadRequest(text="give ?run=NAME&worker=W&episode=E (an integer)") from None
        loop = asyncio.get_running_loop()
        name, run = await loop.run_in_executor(None, self._run, req)
        try:
            body = await loop.run_in_executor(None, self.episode, name, run, worker, episode)
        except KeyError as exc:
            raise web.HTTPNotFound(text=str(exc.args[0])) from None
        except ValueError as exc:
            raise web.HTTPUnprocessableEntity(text=str(exc)) from None
        return web.json_response(body)

    def episode(self, name: str, run: RunLog, worker: str, episode: int) -> dict[str, Any]:
        """The episode's playback (see the module docstring); replayed once, then kept."""
        key = (name, worker, episode)
        with self._lock:
            if key in self._done:
                self._done.move_to_end(key)
                return self._done[key]
            steps = run.steps(worker, episode)
            opts = env_options(run.config)
            env_key = (opts["scenario"], opts["obs"], opts["time_limit_s"], opts["config"])
            if self._env is None or self._env_key != env_key:
                from hiril.env import DriveEnv

                if self._env is not None:
                    self._env.close()
                self._env, self._env_key = DriveEnv(**opts), env_key
            rep = replay_episode(run, worker, episode, env=self._env)
            road = rep.scenes[0]["road"]
            intentions = self._intentions(name, run, road, steps)
            frames = [{"step": tr.step, "du": tr.du_rl, "a_rl": tr.action_rl, "a_h": tr.action_h,
                       "action": tr.action, "source": tr.source, "station": tr.station, "delta": tr.delta,
                       "reward": tr.reward, "weight_version": tr.weight_version,
                       "intention": intentions[i] if intentions else None} for i, tr in enumerate(steps)]
            body = {"run": name, "worker": worker, "episode": episode, "seed": rep.seed, "road": road,
                    "scenes": [scene_for_page(s) for s in rep.scenes], "frames": frames, "tau": self._tau(run),
                    "replay": {"exact": rep.exact, "checked": rep.checked, "mismatches": rep.mismatches[:20]},
                    "intention_from": "checkpoints/last.pt" if intentions else None, "dt": self._env.cfg.step_length}
            self._done[key] = body
            while len(self._done) > KEEP:
                self._done.popitem(last=False)
            return body

    def _tau(self, run: RunLog) -> float | None:
        """tau_risk the run had reached (hiril.gate.intervention.run_tau; the last checkpoint read in the
        policy child), None where none is known."""
        return run_tau(run.path, run.config, lambda: self.child.call(policy_child.tau_of, str(run.path / LAST))
                       if _has_policy(run) else None)

    def _intentions(self, name: str, run: RunLog, road: dict[str, Any], steps: list[Any]) -> list[Any] | None:
        if not _has_policy(run):
            return None
        env = self._env
        layout = env.layout()
        rows = [(tr.episode, tr.step, tr.obs, tr.obs_shape, tr.action_rl, tr.du_rl) for tr in steps]
        tau = self._tau(run)
        out = self.child.call(policy_child.plan, str(run.path / LAST), road, layout, rows, INTENTION)
        if out is not None:
            out = [None if it is None else {**it, "tau": tau if tau is not None else 0.0} for it in out]
        return out

    def close(self) -> None:
        with self._lock:
            if self._env is not None:
                self._env.close()
                self._env = None
            self.child.close()


def _has_policy(run: RunLog) -> bool:
    return (run.path / LAST).is_file() and run.config.get("obs", "kinematic") == "kinematic"
