"""What every agent shares: config, acting with Eq. (21) exploration, the delayed actor
step (Eq. 32), target updates, RNG streams and checkpoints. The Agent protocol and
UpdateStats live in hiril.agents.protocol (re-exported here).

Subclasses (one per file) supply the critic: ``_build_critic``, ``_critic_step`` and
``_q_for_actor`` (with ``_critic_noise`` and ``_actor_noise`` when they draw random numbers: an
update draws first, then runs its arithmetic as pure functions of tensors, which
``AgentConfig.compile`` compiles), and optionally ``risk`` and ``_priorities``.
"""

from __future__ import annotations

import copy
import logging
import re
import shutil
from dataclasses import asdict, dataclass
from enum import Enum
from typing import Any, ClassVar, Literal

import numpy as np
import torch
from torch import Tensor, nn

from hiril.agents.objectives import exploration_std, smoothed_target_action, smoothing_noise
from hiril.agents.protocol import Agent, UpdateStats
from hiril.nets.actor import Actor
from hiril.nets.losses import hiril_actor_loss
from hiril.nets.trunk import save_relu_outputs
from hiril.replay.buffer import ReplayBatch, ReplayBuffer
from hiril.replay.priorities import td_priority

__all__ = ["AgentConfig", "BCConfig", "UpdateStats", "Agent", "BaseAgent", "CompileError", "CriticStep", "DeviceError",
           "check_device_name", "require_compiler", "require_device", "soft_update"]

log = logging.getLogger(__name__)

_DEVICE = re.compile(r"cpu|mps|cuda(:\d+)?")


class DeviceError(ValueError):
    """A torch device this process cannot use (no CUDA, no such GPU, no MPS); the message says what to pass."""


class CompileError(DeviceError):
    """``--compile`` on a machine where torch.compile cannot build its kernels; the message says what to do."""


def require_compiler(device: str) -> None:
    """CompileError unless torch.compile can build kernels for ``device`` here: a C++ compiler for the
    CPU (inductor's: ``$CXX``, else ``g++``), Triton for a GPU.
    Checked at start-up by the entry points and by an agent built with ``AgentConfig.compile``, so that
    a run refuses at once instead of failing at its first update."""
    dev = torch.device(check_device_name(device))
    if dev.type == "cpu":
        try:
            from torch._inductor import cpp_builder

            cpp_builder.get_cpp_compiler()
        except Exception as exc:  # InvalidCxxCompiler, or an older torch without the helper
            if isinstance(exc, (ImportError, AttributeError)) and shutil.which("g++"):
                return
            raise CompileError("--compile needs a C++ compiler for torch.compile's CPU kernels (inductor runs $CXX, "
                               "else g++); install one (Debian: apt install g++) or drop --compile") from None
    elif dev.type == "cuda":
        try:
            import triton  # noqa: F401
        except ImportError:
            raise CompileError("--compile on a GPU needs Triton (pip install triton, or a torch build that ships "
                               "it); drop --compile otherwise") from None


def check_device_name(device: str) -> str:
    """``device`` if it names a torch device the agents support: cpu, cuda, cuda:N or mps (the form only;
    whether this machine has it is :func:`require_device`'s question). ValueError otherwise."""
    if not isinstance(device, str) or not _DEVICE.fullmatch(device):
        raise ValueError(f"--device must be cpu, cuda, cuda:N (N the GPU's index) or mps, got {device!r}")
    return device


def require_device(device: str) -> torch.device:
    """The torch device ``device`` names, checked to exist in this process: DeviceError, saying what
    to pass instead, for CUDA on a CPU build of torch or without a visible GPU, a GPU index past the
    last one, or MPS where it is not available. Entry points call it at start-up, before anything
    is trained or written; every agent calls it when built."""
    dev = torch.device(check_device_name(device))
    if dev.type == "cuda":
        if not torch.cuda.is_available():
            why = ("this torch is a CPU build" if torch.version.cuda is None
                   else f"this torch is built for CUDA {torch.version.cuda} but sees no GPU")
            raise DeviceError(f"--device {device}: torch.cuda.is_available() is False ({why}); use --device cpu")
        n = torch.cuda.device_count()
        if dev.index is not None and dev.index >= n:
            raise DeviceError(f"--device {device}: this machine has {n} CUDA device(s), cuda:0 to cuda:{n - 1}; "
                              "use one of them, or --device cuda (the current one)")
    elif dev.type == "mps" and not torch.backends.mps.is_available():
        raise DeviceError(f"--device {device}: torch.backends.mps.is_available() is False (MPS needs Apple "
                          "silicon and a macOS build of torch); use --device cpu")
    return dev


@dataclass(frozen=True)
class AgentConfig:
    """Hyper-parameters shared by all agents; defaults are the paper's Table A1 where it gives one."""

    gamma: float = 0.95
    """Discount factor (Table A1)."""
    batch_size: int = 128
    """Transitions per update (Table A1)."""
    actor_lr: float = 2e-4
    """Policy network Adam learning rate (Table A1)."""
    critic_lr: float = 5e-4
    """Value network Adam learning rate (Table A1)."""
    policy_delay: int = 2
    """Actor and target updates once every this many critic updates (Table A1)."""
    target_tau: float = 0.005
    """Polyak factor of the target networks (not in the paper; TD3's value)."""
    expl_start: float = 1.0
    """Exploration noise std a_std of Eq. (21) at the start (Table A1: initial exploration 1)."""
    expl_end: float = 0.05
    """Exploration noise std after the decay (Table A1: final exploration 0.05)."""
    expl_decay_steps: int = 30_000
    """Env steps of the linear decay (not in the paper: about half of 400 S0 episodes; untuned)."""
    target_noise: float = 0.2
    """TD3 target policy smoothing std (0 disables), used by every agent's target action."""
    target_noise_clip: float = 0.5
    """Clip of the target smoothing noise."""
    hidden: tuple[int, ...] = (256, 128, 64)
    """FC widths of actor and critic (Table A1: 256, 128, 64, then the 2 actions)."""
    conv_channels: tuple[int, ...] = (6, 16)
    """BEV conv trunk channels (Table A1), used when observations are (C, H, W)."""
    max_grad_norm: float | None = None
    """Clip gradient norms to this value; None = no clipping (norms are reported either way)."""
    seed: int = 0
    """Seed of every generator the agent owns (nets init, noise, replay sampling, tau/theta)."""
    device: str = "cpu"
    """Torch device of the networks, their optimizers and the update: cpu, cuda, cuda:N or mps. Replay
    batches are moved to it once per update, td errors come back to the CPU for the priorities, and
    :meth:`BaseAgent.state_dict` / :meth:`BaseAgent.policy_state` hold CPU tensors, so a checkpoint or
    a weights blob of a GPU learner loads on a CPU machine. Acting on another device than cpu takes
    the torch path (the NumPy mirror, ``fast_inference``, is CPU only)."""
    compile: bool = False
    """``torch.compile`` the update's arithmetic: the critic's objective (target action, target and
    online critic, loss, Eq. 13-15 / 29) and the actor's (Eq. 32), forward and backward, each one
    graph; the random draws, the optimizer steps, the replay and the priorities stay eager. Same
    mathematics on the same draws (results agree within float tolerance, not bitwise); costs a
    compile of some tens of seconds at the first update, and a C++ compiler (docs/benchmarks.md
    has the measured gain). False = eager PyTorch."""
    fast_inference: bool = True
    """Act (and score DU) on batches of up to hiril.nets.fast.MAX_ROWS flat observations with the
    NumPy mirror of the nets (hiril.nets.fast: same formulas, about half the time per gate step);
    False = always torch. The random draws differ from torch's, the distributions do not."""

    def __post_init__(self) -> None:
        if not 0.0 <= self.gamma < 1.0:
            raise ValueError(f"gamma must be in [0, 1), got {self.gamma}")
        for name in ("batch_size", "policy_delay"):
            v = getattr(self, name)
            if not isinstance(v, int) or v < 1:
                raise ValueError(f"{name} must be a positive int, got {v!r}")
        for name in ("actor_lr", "critic_lr"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        if not 0.0 < self.target_tau <= 1.0:
            raise ValueError(f"target_tau must be in (0, 1], got {self.target_tau}")
        if self.expl_start < 0 or self.expl_end < 0:
            raise ValueError(f"exploration std must be >= 0, got start {self.expl_start}, end {self.expl_end}")
        if not isinstance(self.expl_decay_steps, int) or self.expl_decay_steps < 0:
            raise ValueError(f"expl_decay_steps must be an int >= 0, got {self.expl_decay_steps!r}")
        if self.target_noise < 0 or self.target_noise_clip < 0:
            raise ValueError("target_noise and target_noise_clip must be >= 0")
        if self.max_grad_norm is not None and not self.max_grad_norm > 0:
            raise ValueError(f"max_grad_norm must be > 0 or None, got {self.max_grad_norm}")
        if not self.hidden or any((not isinstance(h, int)) or h < 1 for h in self.hidden):
            raise ValueError(f"hidden must be positive ints, e.g. (256, 128, 64), got {self.hidden!r}")
        check_device_name(self.device)


@dataclass(frozen=True)
class BCConfig:
    """Behaviour cloning on the human rows, Eq. (32)'s second term: the settings HiRIL and IARL share
    (a mixin of HiRILConfig and IARLConfig, so that both take the same options with the same defaults)."""

    bc_weight: float = 100.0
    """lambda of Eq. (32). The paper gives none. With the Q term normalised (~1), lambda = 1 let the
    greedy S0 policy collapse in short runs; 100 against 50 raised S2 / S3 / S5 success
    (docs/hiril.md, docs/results/s0-lanes-bc100). IARL takes HiRIL's value, so that the two differ in
    what triggers a takeover, not in how strongly they imitate."""
    bc: bool = True
    """Behaviour cloning on the human rows; False is the "no BC" ablation (Fig. 8)."""
    bc_filter: Literal["none", "q"] = "none"
    """Which human rows BC clones: "none" every one (Eq. (32) as printed); "q" only those whose action
    the critic rates above the policy's own, Q(s, a_H) > Q(s, pi(s)) (the Q-filter of Nair et al.
    2018, AWAC's idea): a row it rates below trains the actor by -Q like a policy row, so a bad
    operator's mistakes are not copied (issue 21; Fig. 5 shows BC copying them)."""
    bc_filter_after: int = 0
    """With ``bc_filter="q"``: updates during which the filter waits and BC clones every human row, so
    that a young critic, which knows little yet, does not reject good actions (with the expert the
    filter from the first update cost training collisions: docs/results/s0-qbc); 0 = filter from
    the first update."""
    q_normalize: bool = True
    """Divide Eq. (32)'s Q term by mean |Q| (TD3+BC), so lambda trades Q against BC independently of
    the return scale; False is Eq. (32) as printed (see hiril.nets.losses.hiril_actor_loss)."""

    def _check_bc(self) -> None:
        """The BC fields' validation (the configs' __post_init__ call it)."""
        if not self.bc_weight >= 0:
            raise ValueError(f"bc_weight (lambda of Eq. 32) must be >= 0, got {self.bc_weight}")
        if self.bc_filter not in ("none", "q"):
            raise ValueError(f"bc_filter must be 'none' or 'q', got {self.bc_filter!r}")
        if not isinstance(self.bc_filter_after, int) or self.bc_filter_after < 0:
            raise ValueError(f"bc_filter_after (updates before the Q-filter starts) must be an int >= 0, "
                             f"got {self.bc_filter_after!r}")


@dataclass
class CriticStep:
    """What a subclass' critic step hands back to ``BaseAgent.update``: tensors only, so that the
    step can run inside a compiled graph (``AgentConfig.compile``); the update reads the floats."""

    loss: Tensor  # scalar, with grad
    td_error: Tensor  # [B] detached, for Eq. (27)
    q_mean: Tensor  # scalar, detached
    target_mean: Tensor  # scalar, detached
    kl: Tensor | None = None  # scalar, detached


@torch.no_grad()
def soft_update(target: nn.Module, source: nn.Module, tau: float) -> None:
    """theta' <- tau theta + (1 - tau) theta' for every parameter and buffer."""
    _lerp_all(list(target.parameters()), list(source.parameters()), list(target.buffers()), list(source.buffers()),
              tau)


@torch.no_grad()
def _lerp_all(target: list[Tensor], source: list[Tensor], target_buffers: list[Tensor], source_buffers: list[Tensor],
              tau: float) -> None:
    """soft_update on parameter lists: one foreach lerp (the same lerp per tensor, bitwise, in one call)."""
    if target:
        torch._foreach_lerp_(target, source, tau)
    for t, s in zip(target_buffers, source_buffers):
        t.copy_(s)


def _plain(x: Any) -> Any:
    """Config values as plain Python (enums -> their values), so checkpoints load with
    torch.load(weights_only=True)."""
    if isinstance(x, Enum):
        return x.value
    if isinstance(x, dict):
        return {k: _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return type(x)(_plain(v) for v in x)
    return x


def _cpu(x: Any) -> Any:
    """Every tensor in ``x`` (nested dicts, lists, tuples) on the CPU; a CPU tensor is itself, not a copy.
    Checkpoints and weights blobs hold CPU tensors so that they load on any machine."""
    if isinstance(x, Tensor):
        return x.cpu()
    if isinstance(x, dict):
        return {k: _cpu(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return type(x)(_cpu(v) for v in x)
    return x


def _grad_step(opt: torch.optim.Optimizer, loss: Tensor, params: list[Tensor], max_norm: float | None) -> float:
    """Backward, the total gradient norm (reported), clipping when ``max_norm`` is set, optimizer step.

    ``params`` are all the parameters ``opt`` steps (their grads are reset here, as
    ``opt.zero_grad(set_to_none=True)`` would, without its per-call profiler record)."""
    for p in params:
        p.grad = None
    loss.backward()
    if max_norm is not None:
        norm = torch.nn.utils.clip_grad_norm_(params, max_norm)
    else:  # the same 2-norm clip_grad_norm_ reports, without its clip pass and per-call checks
        grads = [p.grad for p in params if p.grad is not None]
        norm = torch.linalg.vector_norm(torch.stack(torch._foreach_norm(grads))) if grads else torch.zeros(())
    opt.step()
    return float(norm)


class BaseAgent:
    """Shared machinery; see the module docstring for what subclasses add."""

    name: ClassVar[str] = "base"
    #: Whether the actor-side process needs the critic (it scores risk).
    critic_in_policy: ClassVar[bool] = False

    def __init__(self, obs_shape: tuple[int, ...], act_dim: int, config: AgentConfig) -> None:
        if not isinstance(act_dim, int) or act_dim < 1:
            raise ValueError(f"act_dim must be a positive int, got {act_dim!r}")
        self.obs_shape = tuple(int(d) for d in obs_shape)
        self.act_dim = act_dim
        self.config = config
        self.device = require_device(config.device)
        seeds = np.random.SeedSequence(config.seed).generate_state(5)
        init_gen = torch.Generator().manual_seed(int(seeds[0]))
        self.rng_act = np.random.default_rng(int(seeds[1]))  # exploration noise
        self.rng_learn = np.random.default_rng(int(seeds[2]))  # replay sampling
        self.gen_act = torch.Generator(device=self.device).manual_seed(int(seeds[3]))  # risk scoring
        self.gen_learn = torch.Generator(device=self.device).manual_seed(int(seeds[4]))  # taus/thetas/target noise
        self.rng_fast = np.random.default_rng([int(seeds[3]), 1])  # risk scoring on the NumPy path
        self._fast: Any = None  # hiril.nets.fast.FastPolicy, built on first use (False: not supported)
        self.actor = Actor(self.obs_shape, act_dim, config.hidden, config.conv_channels, init_gen).to(self.device)
        self.critic = self._build_critic(init_gen).to(self.device)
        self.actor_target = copy.deepcopy(self.actor).requires_grad_(False)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        # The optimizers are built on first use (:attr:`actor_opt`): an acting-side agent (the gate, a
        # local worker, an evaluation) never needs them, and building one imports torch._dynamo
        # (1.5-3 s on the 2-core development VM).
        self._opts: dict[str, torch.optim.Adam] = {}  # "actor_opt" / "critic_opt" -> built
        self._opt_states: dict[str, dict[str, Any]] = {}  # loaded (load_state_dict), applied when built
        # Parameter lists, taken once (the optimizers hold these same tensors): the update walks
        # them several times per step, and a module-tree walk costs more than the list.
        self._params = {name: (list(net.parameters()), list(net.buffers())) for name, net in (
            ("actor", self.actor), ("critic", self.critic), ("actor_target", self.actor_target),
            ("critic_target", self.critic_target))}
        self.env_steps = 0  # exploratory actions taken (drives the Eq. (21) schedule)
        self.n_updates = 0  # critic updates done
        # The update's arithmetic on pre-drawn noise (pure functions of tensors), compiled on request.
        self._critic_fn = self._critic_objective
        self._actor_fn = self._actor_objective
        if config.compile:
            require_compiler(config.device)
            save_relu_outputs(self.critic)  # the actor's graph would store bool ReLU masks (trunk.OutputSavingReLU)
            self._critic_fn = torch.compile(self._critic_objective, fullgraph=True, dynamic=False)
            self._actor_fn = torch.compile(self._actor_objective, fullgraph=True, dynamic=False)

    def _built(self, which: str, net: nn.Module, lr: float) -> torch.optim.Adam:
        opt = self._opts.get(which)
        if opt is None:
            # Fused Adam: same update rule, one kernel for all tensors.
            opt = self._opts[which] = torch.optim.Adam(net.parameters(), lr=lr,
                                                       fused=self.device.type in ("cpu", "cuda"))
            if which in self._opt_states:  # a checkpoint's state, loaded before the optimizer existed
                opt.load_state_dict(self._opt_states.pop(which))
        return opt

    @property
    def actor_opt(self) -> torch.optim.Adam:
        """The actor's Adam, built on first use, with the state :meth:`load_state_dict` gave it (an empty
        state either way, so an agent whose optimizers were built late updates exactly as one built with
        them)."""
        return self._built("actor_opt", self.actor, self.config.actor_lr)

    @property
    def critic_opt(self) -> torch.optim.Adam:
        """The critic's Adam, built on first use (as :attr:`actor_opt`)."""
        return self._built("critic_opt", self.critic, self.config.critic_lr)

    # ------------------------------------------------------------ subclass hooks
    def _build_critic(self, generator: torch.Generator) -> nn.Module:
        raise NotImplementedError

    def _critic_step(self, b: dict[str, Tensor], next_act: Tensor, noise: Any = None) -> CriticStep:
        """Critic loss on the torch batch ``b`` (keys = ReplayBatch fields) with target action a', on
        the draws ``noise`` of :meth:`_critic_noise` (None: drawn from gen_learn here)."""
        raise NotImplementedError

    def _critic_noise(self, batch: int) -> Any:
        """The critic step's random draws for a batch of ``batch`` rows, from gen_learn (None: it takes none)."""
        return None

    def _q_for_actor(self, obs: Tensor, act: Tensor, noise: Any = None) -> Tensor:
        """The Q used by the actor loss, [B], differentiable w.r.t. act, on the draws ``noise`` of
        :meth:`_actor_noise` (None: drawn from gen_learn here)."""
        raise NotImplementedError

    def _actor_noise(self, batch: int) -> Any:
        """The draws of one :meth:`_q_for_actor` call on ``batch`` rows, from gen_learn (None: none)."""
        return None

    def _bc_mask(self, delta: Tensor) -> Tensor:
        """D2 membership used by the actor loss (Eq. 32); all False = no BC, -Q on every row."""
        return torch.zeros_like(delta)

    @property
    def bc_weight(self) -> float:
        """lambda of Eq. (32): the config's (BCConfig) while BC is on; 0 for agents without it."""
        c = self.config
        return c.bc_weight if isinstance(c, BCConfig) and c.bc else 0.0

    @property
    def q_normalize(self) -> bool:
        """Whether the actor's Q term is divided by mean |Q| (hiril.nets.losses.hiril_actor_loss);
        only with a BC term to balance (without one it would only rescale the loss)."""
        return bool(getattr(self.config, "q_normalize", False)) and self.bc_weight > 0

    def _priorities(self, td_error: np.ndarray, batch: ReplayBatch, eps: float) -> np.ndarray:
        """k_i for the sampled rows: Eq. (27) by default."""
        return td_priority(td_error, eps)

    def risk(self, obs: np.ndarray, act: np.ndarray) -> np.ndarray | None:
        return None

    # ------------------------------------------------------------ acting
    def exploration_std(self) -> float:
        """Current a_std of Eq. (21)."""
        c = self.config
        return exploration_std(self.env_steps, c.expl_start, c.expl_end, c.expl_decay_steps)

    def _check_obs(self, obs: np.ndarray) -> np.ndarray:
        o = np.asarray(obs, dtype=np.float32)
        if o.shape[1:] != self.obs_shape or o.ndim != len(self.obs_shape) + 1:
            raise ValueError(f"obs must be [B, {', '.join(map(str, self.obs_shape))}], got {o.shape}")
        return o

    def _obs_tensor(self, obs: np.ndarray) -> Tensor:
        return torch.as_tensor(self._check_obs(obs), device=self.device)

    def _fast_critic(self) -> nn.Module | None:
        """The critic the NumPy path mirrors for risk scoring (None: actor only)."""
        return None

    def fast_policy(self, rows: int) -> Any:
        """The NumPy mirror (hiril.nets.fast.FastPolicy) for a batch of ``rows`` states, or None when
        the torch path is to be used (switched off, too many rows, unsupported nets)."""
        from hiril.nets import fast

        if not self.config.fast_inference or rows > fast.MAX_ROWS or self._fast is False:
            return None
        if self._fast is None or not self._fast.valid():  # first use, or a parameter was replaced
            critic = self._fast_critic()
            self._fast = fast.FastPolicy(self.actor, critic) if fast.supports(self.actor, critic) else False
        return self._fast or None

    def _check_act(self, act: np.ndarray, b: int) -> np.ndarray:
        a = np.asarray(act, dtype=np.float32)
        if a.shape != (b, self.act_dim):
            raise ValueError(f"act must be [{b}, {self.act_dim}], got {a.shape}")
        return a

    def _act_tensor(self, act: np.ndarray, b: int) -> Tensor:
        return torch.as_tensor(self._check_act(act, b), device=self.device)

    @torch.inference_mode()
    def act(self, obs: np.ndarray, explore: bool) -> np.ndarray:
        """Eq. (21): a_RL = clip(pi(s) + xi * a_std, -1, 1), xi ~ N(0, I); greedy pi(s) when not explore.

        obs [B, *obs_shape] -> float32 [B, A]. Exploratory calls advance the noise schedule by B.
        """
        o = self._check_obs(obs)
        fast = self.fast_policy(o.shape[0])
        a = fast.actor(o) if fast is not None else self.actor(torch.as_tensor(o, device=self.device)).cpu().numpy()
        if explore:
            std = self.exploration_std()
            a = np.clip(a + std * self.rng_act.standard_normal(a.shape), -1.0, 1.0)
            self.env_steps += a.shape[0]
        return a.astype(np.float32)

    # ------------------------------------------------------------ learning
    def _batch_tensors(self, batch: ReplayBatch) -> dict[str, Tensor]:
        """The batch's NumPy arrays as tensors on the agent's device (one copy per field and update
        on a GPU; on the CPU they share the arrays' memory); floats as float32, bools kept."""
        out = {}
        for k, v in batch._asdict().items():
            if k == "indices":
                continue
            t = torch.as_tensor(np.asarray(v), device=self.device)
            out[k] = t.float() if t.dtype not in (torch.bool,) else t
        return out

    # The update in phases (each a method, so bench/update.py times the real code path part by part).
    def _sample(self, replay: ReplayBuffer, batch_size: int) -> tuple[ReplayBatch, dict[str, Tensor]]:
        """Draw the batch (Eq. 26 sampling, IS weights) and move it to torch."""
        batch = replay.sample(batch_size, self.rng_learn)
        return batch, self._batch_tensors(batch)

    @torch.no_grad()
    def _target_action(self, b: dict[str, Tensor], noise: Tensor | None = None) -> Tensor:
        """a' = pi'(s') with TD3 target policy smoothing (``noise`` [B, A] ~ N(0, I), else drawn here)."""
        c = self.config
        return smoothed_target_action(self.actor_target(b["next_obs"]), c.target_noise, c.target_noise_clip,
                                      self.gen_learn, noise)

    def _update_noise(self, b: dict[str, Tensor]) -> dict[str, Any]:
        """Every draw of the critic's half of an update, from gen_learn, in the order the eager code has
        always taken them: the target smoothing noise, then the critic's own."""
        c, n = self.config, b["obs"].shape[0]
        smooth = None
        if c.target_noise > 0:
            smooth = smoothing_noise((n, self.act_dim), self.gen_learn, self._params["actor_target"][0][0])
        return {"smooth": smooth, "critic": self._critic_noise(n)}

    def _critic_objective(self, b: dict[str, Tensor], noise: dict[str, Any]) -> CriticStep:
        """The critic's half of an update on drawn noise, a pure function of tensors (what
        ``AgentConfig.compile`` compiles): a' (TD3 smoothing), the target, the loss."""
        return self._critic_step(b, self._target_action(b, noise["smooth"]), noise["critic"])

    def _write_priorities(self, replay: ReplayBuffer, batch: ReplayBatch, td_error: Tensor) -> tuple[np.ndarray,
                                                                                                     np.ndarray]:
        """New k_i (Eq. 27/28) of the sampled rows into the sum tree; returns (td, k) as float64 [B]."""
        td = td_error.cpu().numpy().astype(np.float64)
        k = self._priorities(td, batch, replay.config.eps)
        replay.update_priorities(batch.indices, k)
        return td, k

    def _soft_updates(self) -> None:
        """Polyak step of both target networks (soft_update, on the lists taken at construction)."""
        for name in ("critic", "actor"):
            (tp, tb), (sp, sb) = self._params[name + "_target"], self._params[name]
            _lerp_all(tp, sp, tb, sb, self.config.target_tau)

    def update(self, replay: ReplayBuffer, batch_size: int | None = None) -> UpdateStats:
        """One critic step (+ delayed actor and target step), then new priorities for the batch."""
        c = self.config
        bs = c.batch_size if batch_size is None else batch_size
        batch, b = self._sample(replay, bs)
        if self.n_updates == 0 and c.compile:
            log.info("%s: compiling the update (torch.compile, AgentConfig.compile): some tens of seconds, once",
                     self.name)
        step = self._critic_fn(b, self._update_noise(b))
        critic_norm = _grad_step(self.critic_opt, step.loss, self._params["critic"][0], c.max_grad_norm)
        td, k = self._write_priorities(replay, batch, step.td_error)
        self.n_updates += 1
        actor = {}
        if self.n_updates % c.policy_delay == 0:
            actor = self._actor_step(b)
            self._soft_updates()
        return UpdateStats(
            n_updates=self.n_updates,
            critic_loss=float(step.loss.detach()),
            td_abs_mean=float(np.abs(td).mean()),
            q_mean=float(step.q_mean),
            target_mean=float(step.target_mean),
            critic_grad_norm=critic_norm,
            is_weight_mean=float(batch.weights.mean()),
            priority_mean=float(k.mean()),
            human_fraction=float(batch.delta.mean()),
            du_rl_mean=float(batch.du_rl.mean()),
            kl=None if step.kl is None else float(step.kl),
            **actor,
        )

    def _actor_objective(self, b: dict[str, Tensor], noise: Any, cloned: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """Eq. (32) on drawn noise, BC on the rows ``cloned`` [B] bool, a pure function of tensors (what
        ``AgentConfig.compile`` compiles): (loss, Q(s, pi(s)) [B] detached, pi(s) [B, A] detached)."""
        pi = self.actor(b["obs"])  # [B, A]
        q_pi = self._q_for_actor(b["obs"], pi, noise)  # [B]
        loss = hiril_actor_loss(q_pi, pi, b["a_h"], cloned, self.bc_weight, self.q_normalize)
        return loss, q_pi.detach(), pi.detach()

    def _actor_step(self, b: dict[str, Tensor]) -> dict[str, float | None]:
        """Eq. (32) via hiril.nets.losses.hiril_actor_loss; the critic is not stepped here."""
        noise = self._actor_noise(b["obs"].shape[0])  # drawn before the Q-filter's, as it always was
        human = self._bc_mask(b["delta"])  # [B] bool
        cloned, kept = human, None
        if self.bc_weight > 0 and self._q_filter_on() and bool(human.any()):
            with torch.no_grad():
                pi = self.actor(b["obs"])  # what the objective's pi(s) will be (the actor is deterministic)
            cloned = self._q_filter(b["obs"], pi, b["a_h"], human)
            kept = float(cloned.sum()) / float(human.sum())
        critic_params = self._params["critic"][0]
        for p in critic_params:  # critic.requires_grad_(False) without the module walk
            p.requires_grad_(False)
        try:
            loss, q_pi, pi = self._actor_fn(b, noise, cloned)
        finally:
            for p in critic_params:
                p.requires_grad_(True)
        norm = _grad_step(self.actor_opt, loss, self._params["actor"][0], self.config.max_grad_norm)
        bc = None
        if self.bc_weight > 0 and bool(cloned.any()):
            with torch.no_grad():
                bc = float(((pi - b["a_h"]) ** 2).sum(-1)[cloned].mean())
        return {"actor_loss": float(loss.detach()), "q_pi_mean": float(q_pi.mean()), "bc_loss": bc,
                "bc_kept": kept, "actor_grad_norm": norm}

    def _q_filter_on(self) -> bool:
        """Whether this update's BC is Q-filtered: ``bc_filter="q"``, past the ``bc_filter_after``
        updates that wait (n_updates counts this update already: updates 1..N wait)."""
        after = getattr(self.config, "bc_filter_after", 0)
        return getattr(self.config, "bc_filter", "none") == "q" and (after == 0 or self.n_updates > after)

    @torch.no_grad()
    def _q_filter(self, obs: Tensor, pi: Tensor, a_h: Tensor, human: Tensor) -> Tensor:
        """The human rows [B] bool whose a_H the critic rates above pi(s): Q-bar(s, a_H) > Q-bar(s, pi(s))
        (``bc_filter="q"``), both scored in one call so that they share the critic's draws."""
        o = obs[human]
        q = self._q_for_actor(torch.cat([o, o]), torch.cat([a_h[human], pi[human]]))
        n = o.shape[0]
        keep = human.clone()
        keep[human] = q[:n] > q[n:]
        return keep

    # ------------------------------------------------------------ checkpoints
    def state_dict(self) -> dict[str, Any]:
        """Nets, optimizers, counters and RNG states: resuming continues identically (deep copy).

        Only CPU tensors and plain Python values: safe for torch.save / torch.load(weights_only=True), and
        a GPU learner's checkpoint loads on a CPU machine. The torch generators' states are those of the
        agent's device type (recorded as ``rng.device``; see :meth:`load_state_dict`).
        """
        return copy.deepcopy(_cpu({
            "name": self.name,
            "config": _plain(asdict(self.config)),
            "actor": self.actor.state_dict(),
            "critic": self.critic.state_dict(),
            "actor_target": self.actor_target.state_dict(),
            "critic_target": self.critic_target.state_dict(),
            "actor_opt": self.actor_opt.state_dict(),
            "critic_opt": self.critic_opt.state_dict(),
            "counters": {"env_steps": self.env_steps, "n_updates": self.n_updates},
            "rng": {
                "act": self.rng_act.bit_generator.state,
                "learn": self.rng_learn.bit_generator.state,
                "gen_act": self.gen_act.get_state(),
                "gen_learn": self.gen_learn.get_state(),
                "fast": self.rng_fast.bit_generator.state,
                "device": self.device.type,
            },
        }))

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict` onto this agent's device, whichever device wrote it. Training
        then goes on bit-identically on the same device type; from another one (a GPU run resumed on
        a CPU), the torch generators (taus, weight samples, target noise) cannot take the other
        device's state and keep this agent's seeding (a warning says so)."""
        self._check_name(state)
        self.actor.load_state_dict(state["actor"])
        self.critic.load_state_dict(state["critic"])
        self.actor_target.load_state_dict(state["actor_target"])
        self.critic_target.load_state_dict(state["critic_target"])
        for which in ("actor_opt", "critic_opt"):  # into a built optimizer now, else when it is built
            if which in self._opts:
                self._opts[which].load_state_dict(state[which])
            else:
                self._opt_states[which] = state[which]
        self.env_steps = int(state["counters"]["env_steps"])
        self.n_updates = int(state["counters"]["n_updates"])
        self.rng_act.bit_generator.state = state["rng"]["act"]
        self.rng_learn.bit_generator.state = state["rng"]["learn"]
        saved_device = state["rng"].get("device", "cpu")  # checkpoints from before --device: CPU ones
        if saved_device == self.device.type:
            self.gen_act.set_state(state["rng"]["gen_act"])
            self.gen_learn.set_state(state["rng"]["gen_learn"])
        else:
            log.warning("agent state from a %s agent loaded on %s: its torch generators' states are for the other "
                        "device, so the taus, weight samples and target noise go on from this agent's seed",
                        saved_device, self.device.type)
        if "fast" in state["rng"]:  # checkpoints from before the NumPy path lack it
            self.rng_fast.bit_generator.state = state["rng"]["fast"]

    def policy_state(self) -> dict[str, Any]:
        """What an actor-side process needs to act and score risk: actor (+ critic) weights, env_steps.
        CPU tensors whatever the agent's device: the gates and local workers act on the CPU."""
        d: dict[str, Any] = {"name": self.name, "actor": self.actor.state_dict(), "env_steps": self.env_steps}
        if self.critic_in_policy:
            d["critic"] = self.critic.state_dict()
        return copy.deepcopy(_cpu(d))

    def load_policy_state(self, state: dict[str, Any]) -> None:
        """Apply a :meth:`policy_state` from the learner (acting side)."""
        self._check_name(state)
        self.actor.load_state_dict(state["actor"])
        if self.critic_in_policy:
            if "critic" not in state:
                raise ValueError(f"{self.name} policy state lacks the critic weights it needs to score risk")
            self.critic.load_state_dict(state["critic"])
        self.env_steps = int(state["env_steps"])

    def _check_name(self, state: dict[str, Any]) -> None:
        if state.get("name") != self.name:
            raise ValueError(f"state is for agent {state.get('name')!r}, this agent is {self.name!r}")
