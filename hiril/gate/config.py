"""Configuration of the risk gate service (``python -m hiril.gate``)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated

import tyro

from hiril.agents import AgentConfig
from hiril.agents.options import AgentOptions, Algo
from hiril.gate.arbitration import ArbitrationConfig
from hiril.gate.intervention import InterventionConfig, settle_lookahead
from hiril.transport.keys import SHARD_ALL, check_id, check_shard
from hiril.transport.service import ServiceConfig, check_spin_us


@dataclass(frozen=True)
class GateConfig(ServiceConfig):
    """The risk gate (one per run)."""

    gate_id: str = "gate-0"
    """This gate's id (sender of its commands, leases and transitions)."""
    workers: str = SHARD_ALL
    """The workers this gate serves: '*' (all of the run's), a prefix and one '*' ('siteA-*': the
    workers whose --worker-id starts with siteA-) or one worker id. Gates of one run with disjoint
    shards each answer only their own workers and ship their transitions to the one learner
    (docs/capacity.md). A sharded gate serves only workers with --inference gate (every gate would
    publish its TauState on the one tau key, which a local worker follows)."""
    stations: str = SHARD_ALL
    """The operator stations this gate arbitrates, as for --workers ('siteA-*'): give each gate of a
    sharded run its own (a station leased by two gates at once would hold two workers)."""
    algo: Algo = "hiril"
    """Agent: hiril, td3, iarl or hula (must match the learner's)."""
    seed: int = 0
    """Agent seed (must match the learner's: both start from the same version-0 networks)."""
    intervention: Annotated[InterventionConfig, tyro.conf.OmitArgPrefixes] = field(
        default_factory=InterventionConfig)
    """Who drives (hiril.gate.intervention.InterventionConfig, as hiril.train nests it). The adapted
    budget threshold lives in the gate's memory: a restarted gate starts again from --tau-risk."""
    agent: Annotated[AgentOptions, tyro.conf.OmitArgPrefixes] = field(default_factory=AgentOptions)
    """Agent options (hiril.agents.options; must match the learner's: the gate acts and scores DU
    with the learner's networks, so it builds the same agent)."""
    explore: bool = True
    """Add Eq. (21) exploration noise to a_RL (--no-explore for evaluation)."""
    max_wait_s: float = 1.0
    """A pending takeover waits this long for a free station, then the safe fallback drives (s)."""
    lease_timeout_s: float = 0.2
    """Revoke a lease after this much input silence (s)."""
    batch_window_ms: float = 1.0
    """When some workers wait for an action and others' next StepObs is due (command out
    less than this long ago), wait up to this long for them so a_RL and DU of all are
    computed in one batched call (0 = never wait)."""
    roster_every_s: float = 0.5
    """Publish the Roster this often (s)."""
    hold_mb: float = 256.0
    """While no learner is alive, keep the finished transitions (and episode aborts) in memory,
    up to this many MB, and send them once one is (the oldest beyond are dropped and counted in
    gate/held_dropped), after the --resend-s re-send. 0 = send regardless (no holding, no re-send)."""
    hold_dir: Path | None = None
    """Also write what is held to <hold-dir>/held-<run>.log, so that a gate killed while no
    learner is alive loses none of it: the next gate of the run (same --hold-dir) sends it first.
    The gate also keeps each worker's next episode number there (<hold-dir>/episodes-<run>.json),
    so that a worker restarted together with the gate goes on counting instead of reusing numbers
    the learner has logged (which it would drop as re-sent copies), and its takeover threshold's
    state (<hold-dir>/threshold-<run>.json: the budget rule's tau and the steps it counted), so that
    a restarted gate goes on with the same tau and schedule (hiril.evaluate --operator reads it too).
    None = memory only. hiril.up and compose.yaml set it to the run's directory."""
    resend_s: float = 5.0
    """When a learner comes back after none was alive, send again what went out in the last this
    many seconds before the old one left: a killed learner loses what sat in its queue unlogged
    (the learner drops what it had logged: learner/duplicates). 0 = no re-send."""
    hold_grace_s: float = 0.5
    """Send held transitions this long after a learner's token appears (its own discovery of the
    gate's token, which makes it accept the gate's messages, takes a few ms)."""
    threads: int = 1
    """torch CPU threads."""
    spin_us: float = 0.0
    """Poll instead of sleeping for up to this many microseconds after a command goes out, while
    its worker's next StepObs is due (and in the batching window): the answer is handled sooner, at
    the price of a busy core while waiting; worth it where every process has a core of its own
    (measured: docs/benchmarks.md, bench/transport.py). 0 = sleep (default)."""

    tau_every_ms: float = 20.0
    """Publish TauState (the threshold, the rate limit's hold, what was counted and taken per worker)
    this often while workers that infer locally are joined (hiril.gate.local); at once when the hold
    changes. A worker replays its own uncounted steps on it, so this paces only other workers' share
    of the budget and the acknowledgements of its Transitions."""

    intention_steps: int = 20
    """The operator's view of what the policy would drive next: roll a_RL this many env steps
    ahead (2 s at 0.1 s) for each worker a station watches (hiril.gate.intention, docs/console.md).
    0 = off. A view only: the decisions do not depend on it."""
    intention_every: int = 5
    """Along the intention, the policy chooses its action every this many env steps and holds it
    in between (each choice is a policy evaluation and an observation: bench/console.py times it)."""
    intention_du_points: int = 3
    """Rolled points scored for DU besides the current step (one batched critic call; 0 = colour
    the whole path by the current DU)."""
    intention_compiled: bool = True
    """Roll the intention and score its DU with the compiled loop (hiril.gate.compiled, numba: a
    fraction of the gate's CPU, bench/console.py; the same path up to float32 rounding in the network
    sums). --no-intention-compiled, or numba not installed: the NumPy and Python functions it mirrors."""
    intention_hz: float = 10.0
    """At most this many intentions per second for a watched worker that the policy drives at
    simulation speed (a worker a person paces or that waits for a station gets one every step)."""

    def __post_init__(self) -> None:
        super().__post_init__()
        settle_lookahead(self, self.algo)  # the workers' observations: checked per episode
        check_id(self.gate_id, "--gate-id")
        check_shard(self.workers, "--workers")
        check_shard(self.stations, "--stations")
        if not 0 <= self.intention_steps <= 100 or not 1 <= self.intention_every <= max(1, self.intention_steps):
            raise ValueError(f"--intention-steps must be in [0, 100] and --intention-every in [1, intention-steps], "
                             f"got {self.intention_steps}, {self.intention_every}")
        if not 0 <= self.intention_du_points <= 16 or not self.intention_hz > 0:
            raise ValueError(f"--intention-du-points must be in [0, 16] and --intention-hz > 0, got "
                             f"{self.intention_du_points}, {self.intention_hz}")
        if not self.tau_every_ms > 0:
            raise ValueError(f"--tau-every-ms must be > 0, got {self.tau_every_ms}")
        if self.batch_window_ms < 0:
            raise ValueError(f"--batch-window-ms must be >= 0, got {self.batch_window_ms}")
        if not self.hold_mb >= 0 or not self.hold_grace_s >= 0 or not self.resend_s >= 0:
            raise ValueError(f"--hold-mb, --hold-grace-s and --resend-s must be >= 0, got {self.hold_mb}, "
                             f"{self.hold_grace_s}, {self.resend_s}")
        check_spin_us(self.spin_us)
        if self.hold_dir is not None and not self.hold_mb > 0:
            raise ValueError("--hold-dir spools what the gate holds, and --hold-mb 0 holds nothing: "
                             "give --hold-mb > 0 or drop --hold-dir")
        if self.roster_every_s <= 0 or self.threads < 1:
            raise ValueError("--roster-every-s must be > 0 and --threads >= 1")
        self.agent_config()  # validates algo and refuses options the algorithm does not have
        self.arbitration()

    def agent_config(self) -> AgentConfig:
        return self.agent.agent_config(self.algo, self.seed)

    def arbitration(self) -> ArbitrationConfig:
        return ArbitrationConfig(lease_timeout_s=self.lease_timeout_s, max_wait_s=self.max_wait_s)
