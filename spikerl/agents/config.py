"""Every hyperparameter of the actor-critic agents in one record (defaults: the paper's Table I)."""

from __future__ import annotations

import dataclasses
import json
import math
import numbers
import secrets
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Optional

import numpy as np
import torch

from spikerl import backends
from spikerl.coding import ENCODERS
from spikerl.neurons import TSLIF
from spikerl.validation import check_int, check_positive, check_unit_interval

# The agent seeds torch generators (which take seeds below 2**64) with ``seed`` and ``seed + 1``
# and numpy's default_rng with ``seed``; the signed 64-bit range leaves room for both and fits
# the int64 columns that results tables store seeds in.
MAX_SEED = 2**63 - 1


def _plain(value: Any) -> Any:
    """``value`` with NumPy scalars and arrays as the Python numbers and lists they hold, so that a
    config built from NumPy values seeds torch and saves to JSON like one built from literals."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, (list, tuple)):
        return type(value)(_plain(v) for v in value)
    return value


def _layer_widths(name: str, value: Any) -> tuple:
    """``value`` as a tuple of hidden widths (each checked by the caller), or a TypeError naming ``name``."""
    if isinstance(value, (str, bytes)) or not isinstance(value, (list, tuple)):
        raise TypeError(f"{name} must be a sequence of ints such as (64, 64), got {type(value).__name__} {value!r}")
    return tuple(value)


def check_device_name(name: str) -> str:
    """``name`` if it names a torch device (``"cpu"``, ``"cuda"``, ``"cuda:1"``, …) or is ``"auto"``,
    else a ValueError naming it; whether that device exists here is :func:`resolve_device`'s to say."""
    if name == "auto":
        return name
    try:
        torch.device(name)
    except (RuntimeError, TypeError):
        raise ValueError(f"device must be 'cpu', 'cuda', 'cuda:N' or 'auto', got {name!r}") from None
    return name


def resolve_device(name: str) -> torch.device:
    """The torch device ``name`` stands for on this machine (``"auto"``: the first CUDA device if
    there is one, else the CPU), or a ValueError if it names a CUDA device this machine lacks."""
    if check_device_name(name) == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    device = torch.device(name)
    if device.type == "cuda":
        count = torch.cuda.device_count() if torch.cuda.is_available() else 0
        if (device.index or 0) >= count:
            raise ValueError(f"device {name!r} is not available here ({count} CUDA devices); use 'cpu' or 'auto'")
    return device


@dataclass(frozen=True)
class AgentConfig:
    """Hyperparameters of :class:`~spikerl.agents.HDDPG` / :class:`~spikerl.agents.DDPG`.

    Defaults follow Table I of the Neuro-Planner paper and the SDDPG reference code.

    Exploration (eq. 8): Gaussian noise κ ~ N(0, σ²) is added to the actor's rates and the sum
    clipped to [0, 1]. σ decays linearly from ``noise_std`` to ``noise_std_final`` over the first
    ``noise_decay_steps`` environment steps and stays there.

    TD3's three changes to DDPG (Fujimoto et al., 2018; none is in the paper, all off by
    default): ``twin_critics`` trains a second critic and takes the smaller of the two target
    values in eq. 10 (clipped double-Q); ``target_noise_std`` > 0 adds clipped Gaussian noise
    (at most ``target_noise_clip``) to the target actor's rates before the target critic reads
    them (target policy smoothing); ``policy_delay`` = d updates the actor and soft-updates the
    targets on every d-th critic update only.

    ``invert_gradients`` (Hausknecht & Stone, 2016; not in the paper, off by default) scales the
    critic's gradient on each actor rate by the room left towards the bound it pushes to
    (:func:`~spikerl.agents.inverted_gradients`), so the actor is not driven into saturation.

    ``device`` is where the networks, their optimizers, the replay buffer and every update run;
    the envs step on the CPU, and each vector step moves their observations and transitions there
    and the rates back once.

    ``seed`` seeds the networks' initialisation, the exploration noise, the encoder and the replay
    sampling (default 0, so that runs repeat). ``None`` draws a fresh seed, as Stable-Baselines3
    does; the config then holds the drawn seed, and so does every checkpoint, so such a run can be
    repeated too. NumPy numbers and arrays are taken as the Python values they hold.

    :meth:`preset` gives named starting points (``AgentConfig.preset("small-task", "hddpg")`` for
    tasks the size of Pendulum-v1). Every field is also a keyword argument of the agents' constructors.

    Attributes:
        actor_hidden: hidden layer widths of the actor (spiking for HDDPG, ReLU for DDPG).
        critic_hidden: hidden layer widths of the critic (an ANN of the state and the rates).
        buffer_size: replay buffer capacity, in transitions.
        batch_size: transitions per gradient update.
        tau: η of eq. 12, the soft target update after every gradient update, in (0, 1].
        actor_lr: Adam's learning rate for the actor.
        critic_lr: Adam's learning rate for the critic(s).
        gamma: the discount γ of eq. 10.
        time_steps: T, the spiking actor's simulation steps per control step (eq. 3-6).
        encoder: how the spiking actor turns a state into input spikes: ``"bernoulli"``, eq. 3's
            draws (the paper's), or ``"regular"``, a deterministic integrate-and-fire code that
            fires round(T·s) evenly spaced spikes (:func:`~spikerl.coding.regular_encode`).
        backend: the spiking layers' gradient method: ``"stbp"``, ``"bptt"`` or ``"slayer"``.
        compile: run the backend's fused (torch.compile) form where it has one: the same spikes and
            gradient, faster; ``False`` runs the eager loops.
        decay_current: the TS-LIF current decay (eq. 5).
        decay_voltage: the TS-LIF voltage decay (eq. 5).
        threshold: the TS-LIF firing threshold (eq. 5).
        surrogate: the spike's surrogate gradient: ``"rectangular"`` (eq. 28), ``"exponential"``
            (SLAYER's) or ``"fast_sigmoid"``.
        detach_reset: leave the reset path out of the gradient (the paper keeps it).
        observation_population: 0 codes the state by eq. 2's bipolar channels; K >= 2 by K Gaussian
            receptive fields per observation dimension.
        observation_normalizer: how observations become [0, 1] channels: ``"box"`` by the
            observation space's bounds (eq. 2, or its population code), which it must have;
            ``"running"`` by a running mean and std, clipped to ±``observation_clip``, as SB3's
            ``VecNormalize`` (:class:`~spikerl.coding.RunningNormalizer`; for unbounded spaces).
        observation_clip: the z-score bound of ``"running"`` (the code of ±clip is a full rate).
        out_of_bounds: what ``"box"`` does with an observation outside the Box: ``"raise"``, or
            ``"clip"`` it to the bounds.
        action_population: rate channels per action polarity (their mean is the rate).
        noise_std: σ of the exploration noise of eq. 8 at the start, in rate units.
        noise_std_final: σ after ``noise_decay_steps``.
        noise_decay_steps: environment steps over which σ decays linearly.
        twin_critics: TD3's clipped double-Q.
        target_noise_std: TD3's target policy smoothing noise, in rate units (0: off).
        target_noise_clip: the bound of that noise.
        policy_delay: critic updates per actor and target update (TD3: 2).
        invert_gradients: scale the critic's gradient on each rate by the room left towards its bound.
        random_steps: uniformly random rates for the first steps (0: the policy from the start).
        learning_starts: environment steps before the first gradient update.
        gradient_steps: gradient updates per (vector) environment step.
        log_interval: environment steps between metric rows (and ``verbose`` summaries).
        seed: seeds every random stream of the agent; ``None`` draws one (see above).
        check_inputs: check that the actor's inputs are 0/1 spikes (the agent's own encoder makes them).
        device: ``"cpu"``, ``"cuda"``, ``"cuda:1"`` or ``"auto"`` (CUDA if present).
    """

    actor_hidden: tuple[int, ...] = (512, 512, 512)
    critic_hidden: tuple[int, ...] = (512, 512, 512)
    buffer_size: int = 100_000
    batch_size: int = 256
    tau: float = 0.01  # η of eq. 12, applied after every gradient update
    actor_lr: float = 1e-5
    critic_lr: float = 1e-4
    gamma: float = 0.99
    time_steps: int = 5  # T of the spiking actor
    encoder: str = "bernoulli"  # "bernoulli": eq. 3's draws; "regular": deterministic integrate-and-fire spikes
    backend: str = "stbp"
    compile: bool = True  # the backend's fused (torch.compile) form where it has one: same spikes and gradient
    decay_current: float = 0.5
    decay_voltage: float = 0.75
    threshold: float = 0.5
    surrogate: str = "rectangular"
    detach_reset: bool = False  # gradient without the reset path (TSLIF.detach_reset); the paper keeps it
    observation_population: int = 0  # 0: eq. 2's channels; K ≥ 2: K Gaussian receptive fields per dim
    observation_normalizer: str = "box"  # "box": eq. 2 by the space's bounds; "running": VecNormalize's mean and std
    observation_clip: float = 5.0  # z-score bound of the "running" normalizer
    out_of_bounds: str = "raise"  # "box" on an observation outside the space: "raise" or "clip"
    action_population: int = 1  # rate channels per action polarity (BoxActionMap's population)
    noise_std: float = 0.5
    noise_std_final: float = 0.05
    noise_decay_steps: int = 100_000
    twin_critics: bool = False  # TD3's clipped double-Q
    target_noise_std: float = 0.0  # TD3's target policy smoothing, in rate units (rates lie in [0, 1])
    target_noise_clip: float = 0.25
    policy_delay: int = 1  # critic updates per actor (and target) update
    invert_gradients: bool = False  # bounded-action gradients of eq. 11 (inverted_gradients)
    random_steps: int = 0  # uniformly random rates for the first steps (0: the policy from the start)
    learning_starts: int = 256  # environment steps before the first gradient update
    gradient_steps: int = 1  # gradient updates per (vector) environment step
    log_interval: int = 1000  # environment steps between metric rows
    seed: Optional[int] = 0
    check_inputs: bool = False  # scan actor inputs for 0/1 (the agent's own encoder makes them)
    device: str = "cpu"  # where the networks and the update run: "cpu", "cuda", "cuda:1", or "auto" (cuda if present)

    def __post_init__(self) -> None:
        for field in dataclasses.fields(self):
            object.__setattr__(self, field.name, _plain(getattr(self, field.name)))
        object.__setattr__(self, "actor_hidden", _layer_widths("actor_hidden", self.actor_hidden))
        object.__setattr__(self, "critic_hidden", _layer_widths("critic_hidden", self.critic_hidden))
        if self.seed is None:
            object.__setattr__(self, "seed", secrets.randbelow(MAX_SEED + 1))
        for name in ("buffer_size", "batch_size", "time_steps", "noise_decay_steps", "gradient_steps", "log_interval",
                     "action_population", "policy_delay"):
            check_int(name, getattr(self, name))
        for name in ("random_steps", "learning_starts", "seed", "observation_population"):
            check_int(name, getattr(self, name), minimum=0)
        if self.seed > MAX_SEED:
            raise ValueError(f"seed must be an int in [0, 2**63 - 1], got {self.seed}")
        if self.buffer_size < self.batch_size:
            # a buffer that never holds a minibatch would train without a single update
            raise ValueError(f"buffer_size must be >= batch_size={self.batch_size}, got {self.buffer_size}")
        for i, h in enumerate(self.actor_hidden):
            check_int(f"actor_hidden[{i}]", h)
        for i, h in enumerate(self.critic_hidden):
            check_int(f"critic_hidden[{i}]", h)
        for name in ("actor_lr", "critic_lr"):
            check_positive(name, getattr(self, name))
        # η = 0 would leave the target networks at their initial weights for the whole run (eq. 12)
        check_unit_interval("tau", self.tau, closed_right=True, closed_left=False)
        check_unit_interval("gamma", self.gamma, closed_right=True)
        for name in ("twin_critics", "invert_gradients", "check_inputs", "compile"):
            if not isinstance(getattr(self, name), bool):
                raise TypeError(f"{name} must be a bool, got {getattr(self, name)!r}")
        for name in ("noise_std", "noise_std_final", "target_noise_std", "target_noise_clip"):
            value = getattr(self, name)
            if isinstance(value, bool) or not (isinstance(value, numbers.Real) and math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
        try:
            # an old name of a fused form ("stbp-compiled", as older checkpoints store it) is the backend, compiled
            backend, compile = backends.canonical(self.backend, self.compile)
        except (ValueError, TypeError):  # TypeError: a name that cannot be looked up at all, e.g. a list
            raise ValueError(f"backend must be one of the registered backends {backends.available()}, got {self.backend!r}") from None
        object.__setattr__(self, "backend", backend)
        object.__setattr__(self, "compile", compile)
        for name, allowed in (("observation_normalizer", ("box", "running")), ("out_of_bounds", ("raise", "clip")),
                              ("encoder", tuple(ENCODERS))):
            if getattr(self, name) not in allowed:
                raise ValueError(f"{name} must be one of {list(allowed)}, got {getattr(self, name)!r}")
        check_positive("observation_clip", self.observation_clip)
        if self.observation_population == 1:
            raise ValueError("observation_population must be 0 (eq. 2 channels) or >= 2 (a population), got 1")
        self.neuron()  # validates decay_current, decay_voltage, threshold, surrogate, detach_reset
        check_device_name(self.device)

    # Fields that shape the policy a checkpoint holds: a loaded agent must keep them.
    POLICY_FIELDS = ("actor_hidden", "critic_hidden", "time_steps", "decay_current", "decay_voltage", "threshold",
                     "surrogate", "detach_reset", "encoder", "observation_population", "observation_normalizer", "observation_clip",
                     "action_population", "buffer_size",
                     "twin_critics")

    @classmethod
    def recorded(cls, data: dict) -> dict:
        """A config dict as written by :meth:`to_dict`, with the fields an older version did not
        write at their defaults (which are what that version did), for comparing field by field."""
        defaults = {f.name: f.default for f in dataclasses.fields(cls) if f.default is not dataclasses.MISSING}
        return {**defaults, **data}

    def neuron(self) -> TSLIF:
        """The TS-LIF parameters of every actor layer."""
        return TSLIF(self.decay_current, self.decay_voltage, self.threshold, self.surrogate, self.detach_reset)

    def noise_at(self, step: int) -> float:
        """σ of the exploration noise after ``step`` environment steps (linear decay)."""
        fraction = min(step / self.noise_decay_steps, 1.0)
        return self.noise_std + fraction * (self.noise_std_final - self.noise_std)

    def replace(self, **changes: Any) -> "AgentConfig":
        """A copy with ``changes`` applied (validated)."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        """Plain-data form (JSON-safe)."""
        data = dataclasses.asdict(self)
        data["actor_hidden"], data["critic_hidden"] = list(self.actor_hidden), list(self.critic_hidden)
        return data

    @classmethod
    def from_dict(cls, data: dict) -> "AgentConfig":
        """Inverse of :meth:`to_dict`; unknown keys are refused by name."""
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"unknown AgentConfig keys {unknown}; known keys: {sorted(known)}")
        return cls(**data)

    @classmethod
    def preset(cls, name: str, agent: str = "hddpg", **overrides: Any) -> "AgentConfig":
        """A named preset for ``agent`` (``"hddpg"`` or ``"ddpg"``) with ``overrides`` applied;
        :data:`~spikerl.agents.presets.PRESETS` lists them (``"small-task"``: Pendulum-sized tasks)."""
        from spikerl.agents.presets import PRESETS

        if name not in PRESETS:
            raise ValueError(f"preset must be one of {sorted(PRESETS)}, got {name!r}")
        if agent not in PRESETS[name]:
            raise ValueError(f"agent must be one of {sorted(PRESETS[name])} for preset {name!r}, got {agent!r}")
        return cls.from_dict({**PRESETS[name][agent], **overrides})

    @classmethod
    def from_json(cls, path: str | Path, section: str | None = None) -> "AgentConfig":
        """Load from a JSON file, optionally from one named ``section`` of it."""
        data = json.loads(Path(path).read_text())
        if section is not None:
            if section not in data:
                raise KeyError(f"section {section!r} not in {path}; sections: {sorted(data)}")
            data = data[section]
        return cls.from_dict(data)
