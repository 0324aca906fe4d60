"""Spike coding: state normalization, uniform encoding, rate decoding and action maps (DESIGN §4).

Conventions: spike trains are time-major ``[T, B, N]`` float tensors of 0.0/1.0; rates and
normalized states are ``[B, N]`` in [0, 1].
"""

from __future__ import annotations

from typing import Optional, Protocol, Sequence

import numpy as np
import torch

from spikerl.randomness import draw
from spikerl.validation import (check_finite, check_fits, check_generator, check_int, check_positive, check_rates,
                                check_real_array, check_spikes)


def uniform_encode(
    normalized_state: torch.Tensor,
    time_steps: int,
    generator: Optional[torch.Generator | Sequence[torch.Generator]] = None,
) -> torch.Tensor:
    """Bernoulli-encode a ``[B, N]`` state in [0, 1] into ``[T, B, N]`` spikes (eq. 3).

    A channel spikes at step t iff its value exceeds a fresh draw M[i, t] ~ U(0, 1), so its mean
    rate equals its value. Pass a ``torch.Generator`` for a reproducible train: the draws are
    taken sample by sample (each sample's ``[T, N]`` block in turn), so encoding a batch gives the
    same spikes as encoding its samples one after another from the same generator. Pass a
    sequence of B generators to give every row its own stream, so that a row's spikes do not
    depend on which other rows share its batch (batched evaluation of independent episodes). A
    generator on another device than the state draws there (:func:`spikerl.randomness.draw`).
    """
    check_int("time_steps", time_steps)
    check_rates("normalized_state", normalized_state)
    batch, channels = normalized_state.shape
    check_generator("generator", generator, batch)
    check_fits("time_steps", time_steps, (time_steps, batch, channels), normalized_state.dtype, normalized_state.device,
               "the [T, B, N] spike train")
    if isinstance(generator, Sequence):
        draws = torch.stack([draw(torch.rand, (time_steps, channels), g, normalized_state) for g in generator], dim=1)
    else:
        draws = draw(torch.rand, (batch, time_steps, channels), generator, normalized_state).transpose(0, 1)
    # eq. 3
    return (normalized_state.unsqueeze(0) > draws).to(normalized_state.dtype).contiguous()


def regular_encode(
    normalized_state: torch.Tensor,
    time_steps: int,
    generator: Optional[torch.Generator | Sequence[torch.Generator]] = None,
) -> torch.Tensor:
    """Deterministically encode a ``[B, N]`` state in [0, 1] into ``[T, B, N]`` spikes (not the
    paper's: eq. 3 draws them).

    Each channel is an integrate-and-fire neuron driven by its value s: it starts at ½, adds s
    every step and fires, subtracting 1, whenever it reaches 1, so that it has fired
    floor(½ + t·s) times by step t, evenly spaced, and round(T·s) times in all (halves round up).
    The same state always gives the same spikes, where Bernoulli draws give a value of s a
    spread of sqrt(s(1 − s)/T) in its rate (0.22 at s = ½, T = 5). (PopSAN's deterministic
    encoder works so.) ``generator`` is taken, checked and unused, so that the two encoders are
    called alike.
    """
    check_int("time_steps", time_steps)
    check_rates("normalized_state", normalized_state)
    batch, channels = normalized_state.shape
    check_generator("generator", generator, batch)
    check_fits("time_steps", time_steps, (time_steps + 1, batch, channels), normalized_state.dtype,
               normalized_state.device, "the [T, B, N] spike train")
    steps = torch.arange(time_steps + 1, dtype=normalized_state.dtype, device=normalized_state.device)
    fired = torch.floor(0.5 + steps[:, None, None] * normalized_state.unsqueeze(0))  # spikes by step t
    return (fired[1:] - fired[:-1]).contiguous()


ENCODERS = {"bernoulli": uniform_encode, "regular": regular_encode}
"""Spike encoders by name (``AgentConfig.encoder``): each is ``f(state [B, N], T, generator) -> [T, B, N]``."""


def rate_decode(spikes: torch.Tensor) -> torch.Tensor:
    """Spike-count decoding, eq. 6: the ``[B, N]`` mean over t of ``[T, B, N]`` spikes, in [0, 1]."""
    check_spikes("spikes", spikes)
    # eq. 6
    return spikes.mean(0)


def bipolar(x: torch.Tensor, scale: torch.Tensor | float) -> torch.Tensor:
    """Split signed values into two non-negative channels, ``[max(x,0), max(−x,0)] / scale`` (eq. 2).

    For ``x`` of shape ``[..., N]`` the result is ``[..., 2N]`` with each element's positive and
    negative channel side by side, as eq. 2 orders φ, v_yaw and v_z.
    """
    if not isinstance(x, torch.Tensor):
        raise TypeError(f"x must be a torch.Tensor of signed values [..., N], got {type(x).__name__} (torch.as_tensor converts an array)")
    if isinstance(scale, torch.Tensor):
        if not bool((torch.isfinite(scale) & (scale > 0)).all()):
            raise ValueError(f"scale must be finite and > 0, got {scale}")
    else:
        check_positive("scale", scale)
    check_finite("x", x)
    scaled = x / scale
    return torch.stack((scaled.clamp(min=0), (-scaled).clamp(min=0)), dim=-1).flatten(-2)


class BoxNormalizer:
    """Maps observations of a bounded gymnasium ``Box`` to [0, 1] channels (eq. 2, generalised).

    A dimension with symmetric bounds (−h, h) becomes two bipolar channels ``bipolar(x, h)``; any
    other bounded dimension one channel ``(x − low)/(high − low)``. Observations outside the box
    raise by default; ``out_of_bounds="clip"`` clips them instead (an explicit choice, never a
    silent one).
    """

    def __init__(self, low: Sequence[float] | np.ndarray, high: Sequence[float] | np.ndarray, out_of_bounds: str = "raise"):
        low_t = torch.as_tensor(check_real_array("low", low, "(a Box's lower bounds)").reshape(-1))
        high_t = torch.as_tensor(check_real_array("high", high, "(a Box's upper bounds)").reshape(-1))
        if low_t.shape != high_t.shape:
            raise ValueError(f"low and high must have the same shape, got {tuple(low_t.shape)} and {tuple(high_t.shape)}")
        if low_t.numel() == 0:
            raise ValueError("low and high must bound at least one dimension, got empty bounds")
        unbounded = ~(torch.isfinite(low_t) & torch.isfinite(high_t))
        if bool(unbounded.any()):
            dims = torch.nonzero(unbounded).flatten().tolist()
            raise ValueError(
                f"observation space must be bounded to be normalized by its Box; dims {dims} have infinite bounds. "
                "An agent codes such a space with observation_normalizer='running' (running mean and std, as "
                "SB3's VecNormalize), or pass a normalizer of your own"
            )
        if bool((high_t <= low_t).any()):
            dims = torch.nonzero(high_t <= low_t).flatten().tolist()
            raise ValueError(f"high must exceed low in every dim; dims {dims} do not")
        # a one-channel dim divides by its span, and (x − low)/inf would map everything to 0
        overflowing = ~torch.isfinite(high_t - low_t) & (low_t != -high_t)
        if bool(overflowing.any()):
            dims = torch.nonzero(overflowing).flatten().tolist()
            raise ValueError(f"the span high - low must be a finite float64; in dims {dims} it overflows "
                             f"(low {low_t[overflowing].tolist()}, high {high_t[overflowing].tolist()})")
        if out_of_bounds not in ("raise", "clip"):
            raise ValueError(f"out_of_bounds must be 'raise' or 'clip', got {out_of_bounds!r}")
        self.low, self.high, self.out_of_bounds = low_t, high_t, out_of_bounds
        # exact: a Box declared symmetric stores bounds that negate exactly, in any float width
        self.symmetric = low_t == -high_t
        self.num_channels = int(low_t.numel() + self.symmetric.sum())
        # each dimension's first channel (a bipolar one takes two), and the columns of the
        # bipolar pairs and of the one-channel dims in that layout
        self._first_channel = torch.cumsum(torch.cat((torch.zeros(1, dtype=torch.long), 1 + self.symmetric[:-1].long())), 0)
        pairs = self._first_channel[self.symmetric]
        self._pair_columns = torch.stack((pairs, pairs + 1), dim=1).flatten()
        self._single_columns = self._first_channel[~self.symmetric]

    @classmethod
    def from_space(cls, space, out_of_bounds: str = "raise") -> "BoxNormalizer":
        """Build from a gymnasium ``Box`` (any shape; observations are flattened)."""
        return cls(space.low, space.high, out_of_bounds)

    def spec(self) -> dict:
        """The constructor's arguments as JSON values (:func:`coding_spec`)."""
        return {"low": self.low.tolist(), "high": self.high.tolist(), "out_of_bounds": self.out_of_bounds}

    def checked(self, observation: torch.Tensor | np.ndarray) -> torch.Tensor:
        """``[B, D]`` float64 observations, validated finite and inside the box (or clipped)."""
        obs = torch.as_tensor(observation, dtype=torch.float64)
        obs = obs.reshape(obs.shape[0], -1) if obs.dim() > 1 else obs.reshape(1, -1)
        if obs.shape[1] != self.low.numel():
            raise ValueError(f"observation must have {self.low.numel()} values per sample, got {obs.shape[1]}")
        check_finite("observation", obs)
        outside = (obs < self.low) | (obs > self.high)
        if bool(outside.any()):
            if self.out_of_bounds == "raise":
                row = int(torch.nonzero(outside.any(1))[0])
                dims = torch.nonzero(outside[row]).flatten()
                raise ValueError(
                    f"observation outside its Box bounds: sample {row} has {obs[row, dims].tolist()} in dims "
                    f"{dims.tolist()}, where the Box allows low {self.low[dims].tolist()} to high "
                    f"{self.high[dims].tolist()} ({int(outside.any(1).sum())} of {obs.shape[0]} samples outside); "
                    "set out_of_bounds='clip' (an AgentConfig field) if such observations are expected"
                )
            obs = torch.maximum(torch.minimum(obs, self.high), self.low)
        return obs

    def __call__(self, observation: torch.Tensor | np.ndarray) -> torch.Tensor:
        """Return the ``[B, num_channels]`` normalized state for ``[B, *shape]`` observations."""
        obs = self.checked(observation)
        # all dims of a kind at once (a loop over dims cost ~20 µs each); per element the same
        # float64 operations as one dim at a time, so the same bits
        sym, single = self.symmetric, ~self.symmetric
        state = torch.empty(obs.shape[0], self.num_channels, dtype=obs.dtype)
        state[:, self._pair_columns] = bipolar(obs[:, sym], self.high[sym])  # eq. 2
        state[:, self._single_columns] = (obs[:, single] - self.low[single]) / (self.high[single] - self.low[single])
        return state.to(torch.get_default_dtype())

    def observations(self, states: torch.Tensor | np.ndarray) -> torch.Tensor:
        """The inverse of :meth:`__call__`: the ``[B, D]`` float64 observations that ``[B, num_channels]``
        states code (a bipolar pair reads as h·(positive − negative)), so that states a replay
        buffer kept in this coding can be coded again by another normalizer of the same space."""
        coded = torch.as_tensor(states, dtype=torch.float64)
        if coded.dim() != 2 or coded.shape[1] != self.num_channels:
            raise ValueError(f"states must be [B, {self.num_channels}] (this normalizer's channels), got {tuple(coded.shape)}")
        check_finite("states", coded)
        first = self._first_channel
        positive = coded[:, first]
        negative = torch.where(self.symmetric, coded[:, (first + 1).clamp(max=self.num_channels - 1)], 0.0)
        return torch.where(self.symmetric, self.high * (positive - negative), self.low + positive * (self.high - self.low))


class PopulationNormalizer:
    """Population coding of a bounded ``Box``: each dimension becomes ``size`` channels with
    Gaussian receptive fields (as PopSAN encodes its states).

    Channel k of dimension d has rate exp(−½((x_d − μ_k)/σ)²) with centres μ_k evenly spaced over
    [low_d, high_d] and σ = ``width`` × their spacing. A value is then carried by a few strongly
    driven channels instead of one, so the Bernoulli encoder's noise at small T averages out
    across the population. Observations outside the box raise (or clip, as in
    :class:`BoxNormalizer`).
    """

    def __init__(self, low, high, size: int = 10, width: float = 0.5, out_of_bounds: str = "raise"):
        self._box = BoxNormalizer(low, high, out_of_bounds)
        self.size = check_int("size", size, minimum=2)
        self.width = check_positive("width", width)
        fraction = torch.linspace(0.0, 1.0, self.size, dtype=torch.float64)
        span = self._box.high - self._box.low
        self.centres = self._box.low[:, None] + span[:, None] * fraction[None, :]  # [D, K]
        self.sigma = span[:, None] * (self.width / (self.size - 1))
        self.num_channels = int(self._box.low.numel() * self.size)

    @classmethod
    def from_space(cls, space, size: int = 10, width: float = 0.5, out_of_bounds: str = "raise") -> "PopulationNormalizer":
        """Build from a gymnasium ``Box`` (any shape; observations are flattened)."""
        return cls(space.low, space.high, size, width, out_of_bounds)

    def spec(self) -> dict:
        """The constructor's arguments as JSON values (:func:`coding_spec`)."""
        return {**self._box.spec(), "size": self.size, "width": self.width}

    def __call__(self, observation: torch.Tensor | np.ndarray) -> torch.Tensor:
        """Return the ``[B, D·size]`` rates for ``[B, *shape]`` observations."""
        obs = self._box.checked(observation)  # [B, D], finite and inside the box (or clipped)
        z = (obs[:, :, None] - self.centres[None]) / self.sigma[None]
        rates = torch.exp(-0.5 * z * z).flatten(1).to(torch.get_default_dtype())
        # A field ~7 spacings away has a rate in float32's subnormal range (e^-87 … e^-103), and
        # every multiply by a subnormal takes a slow microcode path on x86: the critic, which
        # reads these rates, ran its first-layer matmuls up to 75× slower. As a spike probability
        # such a rate is 0.
        return rates.masked_fill(rates < torch.finfo(rates.dtype).tiny, 0.0)


class RunningNormalizer:
    """Standardizes observations by a running mean and variance, as Stable-Baselines3's
    ``VecNormalize`` does, for spaces without usable bounds; then codes z in [−clip, clip] as
    eq. 2 codes a symmetric Box (two channels per dim), or by ``population`` Gaussian receptive
    fields per dim over that interval (:class:`PopulationNormalizer`).

    z = clip((x − mean)/sqrt(var + epsilon), −clip, clip). It is *adaptive*: the agent calls
    :meth:`update` with every observation it trains on, and since the code of an observation
    changes as the statistics do, the replay buffer keeps the raw observations and codes each
    sampled minibatch with the statistics of the moment (as SB3 samples through
    ``VecNormalize``). Acting and evaluation leave the statistics alone. ``statistics``
    (``{"mean", "var", "count"}``, as :meth:`spec` writes them) restores a saved normalizer;
    without it the statistics start at mean 0, variance 1, count 0.
    """

    def __init__(self, dim: int, clip: float = 5.0, epsilon: float = 1e-8, population: int = 0, width: float = 0.5,
                 statistics: Optional[dict] = None):
        self.dim = check_int("dim", dim)
        self.clip = check_positive("clip", clip)
        self.epsilon = check_positive("epsilon", epsilon)
        self.population = check_int("population", population, minimum=0)
        self.width = check_positive("width", width)
        if self.population == 1:
            raise ValueError("population must be 0 (eq. 2's two channels per dim) or >= 2 (receptive fields), got 1")
        bounds = np.full(self.dim, self.clip)
        self.code = (PopulationNormalizer(-bounds, bounds, self.population, width, out_of_bounds="clip")
                      if self.population else BoxNormalizer(-bounds, bounds, out_of_bounds="clip"))
        self.num_channels = self.code.num_channels
        self.mean = torch.zeros(self.dim, dtype=torch.float64)
        self.var = torch.ones(self.dim, dtype=torch.float64)
        self.count = 0.0
        if statistics is not None:
            self.load_statistics(statistics)

    @classmethod
    def from_space(cls, space, clip: float = 5.0, population: int = 0) -> "RunningNormalizer":
        """For a gymnasium ``Box`` of any shape and bounds (observations are flattened)."""
        return cls(int(np.prod(space.shape)), clip, population=population)

    def spec(self) -> dict:
        """The constructor's arguments as JSON values (:func:`coding_spec`), the statistics included."""
        return {"dim": self.dim, "clip": self.clip, "epsilon": self.epsilon, "population": self.population,
                "width": self.width, "statistics": self.statistics()}

    def statistics(self) -> dict:
        """The running statistics as JSON values (float64 numbers, which JSON keeps exactly)."""
        return {"mean": self.mean.tolist(), "var": self.var.tolist(), "count": self.count}

    def statistics_problems(self, statistics: object) -> list[str]:
        """What keeps :meth:`load_statistics` from taking ``statistics`` (empty if nothing)."""
        if not isinstance(statistics, dict) or set(statistics) != {"mean", "var", "count"}:
            return [f"statistics must be a dict of mean, var and count, got {statistics!r:.200}"]
        problems = []
        for name in ("mean", "var"):
            value = statistics[name]
            if not (isinstance(value, list) and len(value) == self.dim
                    and all(isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v) for v in value)):
                problems.append(f"statistics {name} must be {self.dim} finite numbers, got {value!r:.200}")
        if problems == [] and min(statistics["var"]) < 0:
            problems.append(f"statistics var must be >= 0, got {statistics['var']!r:.200}")
        count = statistics["count"]
        if isinstance(count, bool) or not isinstance(count, (int, float)) or not 0 <= count < np.inf:
            problems.append(f"statistics count must be a number >= 0, got {count!r}")
        return problems

    def load_statistics(self, statistics: dict) -> None:
        """Take saved statistics (as :meth:`statistics` returns them); a ValueError naming every problem."""
        problems = self.statistics_problems(statistics)
        if problems:
            raise ValueError("; ".join(problems))
        self.mean = torch.tensor(statistics["mean"], dtype=torch.float64)
        self.var = torch.tensor(statistics["var"], dtype=torch.float64)
        self.count = float(statistics["count"])

    def _flat(self, observation: torch.Tensor | np.ndarray) -> torch.Tensor:
        obs = torch.as_tensor(observation, dtype=torch.float64, device="cpu")
        obs = obs.reshape(obs.shape[0], -1) if obs.dim() > 1 else obs.reshape(1, -1)
        if obs.shape[1] != self.dim:
            raise ValueError(f"observation must have {self.dim} values per sample, got {obs.shape[1]}")
        return check_finite("observation", obs)

    def update(self, observation: torch.Tensor | np.ndarray) -> None:
        """Fold a ``[B, *shape]`` batch into the statistics (Chan et al.'s parallel mean and variance)."""
        obs = self._flat(observation)
        if obs.shape[0] == 0:
            return
        n = float(obs.shape[0])
        batch_mean, batch_var = obs.mean(0), obs.var(0, correction=0)
        total = self.count + n
        delta = batch_mean - self.mean
        m2 = self.var * self.count + batch_var * n + delta * delta * (self.count * n / total)
        self.mean, self.var, self.count = self.mean + delta * (n / total), m2 / total, total

    def __call__(self, observation: torch.Tensor | np.ndarray) -> torch.Tensor:
        """The ``[B, num_channels]`` code of ``[B, *shape]`` observations under the current statistics."""
        obs = self._flat(observation)
        z = ((obs - self.mean) / torch.sqrt(self.var + self.epsilon)).clamp(-self.clip, self.clip)
        return self.code(z)


def is_adaptive(normalizer: object) -> bool:
    """Whether ``normalizer`` learns from the observations (it has an ``update`` method): its
    agent then feeds it every observation it trains on and replays raw observations."""
    return callable(getattr(normalizer, "update", None))


class ActionMap(Protocol):
    """Turns ``[B, channels]`` decoded rates in [0, 1] into ``[B, action_dim]`` environment actions."""

    channels: int
    low: np.ndarray
    high: np.ndarray

    def __call__(self, rates: torch.Tensor) -> torch.Tensor: ...


class BoxActionMap:
    """A generic map onto a bounded ``Box``: two groups of rate channels (r⁺, r⁻) per dimension.

    action = centre + half_range · (mean(r⁺) − mean(r⁻)), so equal rates give the centre of the
    box — the symmetric start the paper's eq. 7 is designed for — and (1, 0)/(0, 1) give
    high/low. ``population`` channels per group (default 1) refine the resolution of a spiking
    actor from 1/T to 1/(population·T). Channels are ordered dimension by dimension, each
    dimension's r⁺ group before its r⁻ group.

    ``pairs=False`` drops the r⁻ group: action = low + range · mean(r), one group per dimension.
    A sigmoid output read this way is a tanh-squashed action rescaled onto the box
    (σ(x) = (tanh(x/2) + 1)/2), as Stable-Baselines3's TD3 actor emits it.
    """

    def __init__(self, low: Sequence[float] | np.ndarray, high: Sequence[float] | np.ndarray, population: int = 1,
                 pairs: bool = True):
        self.low = np.asarray(low, dtype=np.float32).reshape(-1)
        self.high = np.asarray(high, dtype=np.float32).reshape(-1)
        if self.low.shape != self.high.shape:
            raise ValueError(f"low and high must have the same shape, got {self.low.shape} and {self.high.shape}")
        if not (np.isfinite(self.low).all() and np.isfinite(self.high).all()):
            raise ValueError(f"action space must be bounded: low and high must be finite, got low {self.low.tolist()}, high {self.high.tolist()}")
        if not (self.high > self.low).all():
            dims = np.flatnonzero(self.high <= self.low).tolist()
            raise ValueError(f"action space high must exceed low in every dim; dims {dims} do not (low {self.low.tolist()}, high {self.high.tolist()})")
        self.population = check_int("population", population)
        if not isinstance(pairs, bool):
            raise ValueError(f"pairs must be a bool, got {pairs!r}")
        self.pairs = pairs
        self.channels = (2 if pairs else 1) * self.population * self.low.size
        self._centre = torch.as_tensor((self.high + self.low) / 2, dtype=torch.float64)
        self._half = torch.as_tensor((self.high - self.low) / 2, dtype=torch.float64)

    @classmethod
    def from_space(cls, space, population: int = 1, pairs: bool = True) -> "BoxActionMap":
        """Build from a gymnasium ``Box`` action space."""
        return cls(space.low, space.high, population, pairs)

    def spec(self) -> dict:
        """The constructor's arguments as JSON values (:func:`coding_spec`)."""
        return {"low": self.low.astype(np.float64).tolist(), "high": self.high.astype(np.float64).tolist(),
                "population": self.population, "pairs": self.pairs}

    def __call__(self, rates: torch.Tensor) -> torch.Tensor:
        """``[B, channels]`` rates in [0, 1] → ``[B, D]`` actions inside the box."""
        check_rates("rates", rates, self.channels)
        groups = rates.view(rates.shape[0], self.low.size, 2 if self.pairs else 1, self.population).mean(-1)
        # one rate r per dimension is the pair (r, 1 − r): the same affine map
        difference = groups[:, :, 0] - groups[:, :, 1] if self.pairs else 2 * groups[:, :, 0] - 1
        return self._centre.to(rates.device, rates.dtype) + self._half.to(rates.device, rates.dtype) * difference


# Codings that a checkpoint can hold as data, by name: each has ``spec()`` (its constructor's
# arguments as JSON values) and is rebuilt as ``cls(**spec)``.
_CODINGS: dict[str, type] = {"box": BoxNormalizer, "population": PopulationNormalizer, "running": RunningNormalizer,
                             "box_action": BoxActionMap}


def register_coding(name: str, cls: type) -> None:
    """Let checkpoints hold instances of ``cls`` (a normalizer or action map of your own) as data.

    ``cls`` needs a ``spec()`` method returning its constructor's keyword arguments as JSON values,
    so that ``cls(**obj.spec())`` rebuilds ``obj``. A name may be registered once.
    """
    if not isinstance(name, str) or not name:
        raise ValueError(f"name must be a non-empty str, got {name!r}")
    if name in _CODINGS and _CODINGS[name] is not cls:
        raise ValueError(f"coding name {name!r} is taken by {_CODINGS[name].__name__}")
    if not callable(getattr(cls, "spec", None)):
        raise TypeError(f"{getattr(cls, '__name__', cls)!r} needs a spec() method to be saved as data")
    _CODINGS[name] = cls


def coding_spec(coding: object) -> dict:
    """``{"kind": name, **coding.spec()}`` for a registered coding (:func:`register_coding`)."""
    for name, cls in _CODINGS.items():
        if type(coding) is cls:
            return {"kind": name, **coding.spec()}
    raise TypeError(f"a {type(coding).__name__} cannot be saved as data: give it a spec() method and register it "
                    f"with spikerl.coding.register_coding (known: {sorted(_CODINGS)})")


def coding_from_spec(spec: dict) -> object:
    """The coding :func:`coding_spec` described; a ValueError naming what is wrong with ``spec``."""
    if not isinstance(spec, dict) or spec.get("kind") not in _CODINGS:
        kind = spec.get("kind") if isinstance(spec, dict) else spec
        raise ValueError(f"coding kind must be one of {sorted(_CODINGS)}, got {kind!r}")
    arguments = {k: v for k, v in spec.items() if k != "kind"}
    try:
        return _CODINGS[spec["kind"]](**arguments)
    except TypeError as error:
        raise ValueError(f"coding {spec['kind']!r} does not take {sorted(arguments)}: {error}") from None
