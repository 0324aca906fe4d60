"""spikerl's spiking actor as a Stable-Baselines3 policy for TD3 (and DDPG).

>>> import stable_baselines3 as sb3                                            # doctest: +SKIP
>>> from spikerl.integrations.sb3 import SpikingTD3Policy                      # doctest: +SKIP
>>> model = sb3.TD3(SpikingTD3Policy, "Pendulum-v1", seed=0, policy_kwargs=dict(
...     time_steps=5, backend="stbp", hidden=[256, 256], observation_population=10,
...     action_population=5, net_arch=[256, 256]))                              # doctest: +SKIP
>>> model.learn(30_000)                                                        # doctest: +SKIP

What is spikerl's: the actor, which is the agents' :class:`~spikerl.agents.SpikingActor` —
a normalizer of the observation ``Box`` (:class:`~spikerl.coding.BoxNormalizer`, eq. 2, or a
:class:`~spikerl.coding.PopulationNormalizer`), uniform encoding over T = ``time_steps`` (eq. 3),
a :class:`~spikerl.SpikingMLP` of TS-LIF layers on any registered backend (eq. 5) and rate
decoding (eq. 6) — followed by :class:`~spikerl.coding.BoxActionMap` onto [-1, 1]. What is
SB3's: everything else — the algorithm, the replay buffer, exploration noise, the twin
``ContinuousCritic`` (which reads the raw observation through SB3's features extractor), the
rescaling of [-1, 1] onto the env's action ``Box``, ``save``/``load``, callbacks and
``evaluate_policy``. ``stable_baselines3.DDPG`` (TD3 with one critic, ``policy_delay=1`` and no
target smoothing) takes the same policy class.

The encoder is stochastic; it draws from one ``torch.Generator`` owned by the policy
(:attr:`SpikingTD3Policy.generator`), which the actor and its target share. Its seed is
``encoder_seed`` if given, else drawn from torch's global RNG, which SB3 seeds with the
algorithm's ``seed=``: a seeded model repeats its run. The generator's state is part of the
policy's ``state_dict`` (as ``_extra_state``), so ``save``/``load`` restores it and a loaded
model acts exactly as the saved one would have. ``predict(deterministic=True)`` omits SB3's
action noise but still encodes stochastically: reseed with :meth:`SpikingTD3Policy.seed_encoder`
for repeatable evaluation.

For NIR export, :func:`as_agent` gives the trained actor the attributes our own agents' actors
are exported from::

    from spikerl.deploy import deployment_metadata, save_nir
    agent = as_agent(model)
    save_nir(agent.actor.net, "actor.nir", dt=1e-3,
             metadata=deployment_metadata(agent.config.time_steps, agent.normalizer, agent.action_map,
                                          agent.config.encoder))
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Optional, Sequence, Union

import numpy as np
import torch
from gymnasium import spaces
from torch import nn

try:
    from stable_baselines3.common.policies import BasePolicy
    from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, FlattenExtractor
    from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
    from stable_baselines3.td3.policies import TD3Policy
except ImportError as error:  # pragma: no cover - exercised only without the extra
    raise ImportError(
        "spikerl.integrations.sb3 needs Stable-Baselines3: pip install 'spikerl[sb3]' "
        f"(importing it failed: {error})"
    ) from error

from spikerl.agents.config import AgentConfig
from spikerl.agents.networks import SpikingActor
from spikerl.coding import BoxActionMap, BoxNormalizer, PopulationNormalizer, is_adaptive, rate_decode
from spikerl.networks import SpikingMLP
from spikerl.neurons import TSLIF
from spikerl.neurons.surrogates import SurrogateLike

Normalizer = Union[BoxNormalizer, PopulationNormalizer]

# a torch.Generator takes seeds below 2**64; AgentConfig's bound keeps seeds in int64 columns too
_SEED_BOUND = 2**63 - 1


@dataclass(frozen=True)
class SpikingActorSettings:
    """What shapes the spiking actor of a :class:`SpikingTD3Policy`.

    The fields mean what :class:`~spikerl.agents.AgentConfig`'s fields of the same names mean
    (``hidden`` is its ``actor_hidden``) and are validated by it, with its messages.
    ``out_of_bounds`` is the normalizer's: ``"raise"`` (default) refuses an observation outside
    the observation ``Box``, ``"clip"`` clips it.
    """

    hidden: tuple[int, ...] = (256, 256)
    time_steps: int = 5
    backend: str = "stbp"
    compile: bool = True
    encoder: str = "bernoulli"
    observation_population: int = 0
    action_population: int = 1
    decay_current: float = 0.5
    decay_voltage: float = 0.75
    threshold: float = 0.5
    surrogate: SurrogateLike = "rectangular"
    detach_reset: bool = False
    out_of_bounds: str = "raise"

    def __post_init__(self) -> None:
        if isinstance(self.hidden, (str, bytes)) or not isinstance(self.hidden, Sequence):
            raise TypeError(f"hidden must be a sequence of layer widths such as [256, 256], got {self.hidden!r}")
        object.__setattr__(self, "hidden", tuple(self.hidden))
        if self.out_of_bounds not in ("raise", "clip"):
            raise ValueError(f"out_of_bounds must be 'raise' or 'clip', got {self.out_of_bounds!r}")
        # one set of checks for both: AgentConfig's messages name the field, expected and received
        self.agent_config()

    def agent_config(self, **others: Any) -> AgentConfig:
        """The :class:`~spikerl.agents.AgentConfig` of an HDDPG with this actor (``others``: its other fields)."""
        fields = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name not in ("hidden", "out_of_bounds")}
        return AgentConfig(actor_hidden=self.hidden, **fields, **others)

    def neuron(self) -> TSLIF:
        """The TS-LIF parameters of every actor layer."""
        return TSLIF(self.decay_current, self.decay_voltage, self.threshold, self.surrogate, self.detach_reset)

    def to_kwargs(self) -> dict[str, Any]:
        """The fields as ``policy_kwargs`` entries."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}


def _require_box(argument: str, space: Any, who: str) -> spaces.Box:
    if not isinstance(space, spaces.Box):
        raise TypeError(f"{who}: {argument} must be a gymnasium Box, got {space!r}")
    return space


def _check_normalizer(who: str, normalizer: Any, observation_space: spaces.Box) -> None:
    """Refuse a ``normalizer`` a spiking actor cannot use for ``observation_space``, naming why."""
    if is_adaptive(normalizer):
        raise ValueError(f"{who}: normalizer must be a fixed coding, got an adaptive {type(normalizer).__name__} that SB3 "
                         "would never update: normalize in SB3's VecNormalize and pass a BoxNormalizer of its clip range")
    if not callable(normalizer) or not isinstance(getattr(normalizer, "num_channels", None), int):
        raise TypeError(f"{who}: normalizer must be callable with an int num_channels, as spikerl.coding's are, "
                        f"got {type(normalizer).__name__}")
    probe = observation_space.sample()[None] * 0  # zeros of the space's shape: inside any clipped range
    try:
        coded = normalizer(probe)
    except ValueError as error:
        raise ValueError(f"{who}: normalizer does not take observations of {observation_space!r}: {error}") from None
    if tuple(coded.shape) != (1, normalizer.num_channels):
        raise ValueError(f"{who}: normalizer must return [B, num_channels={normalizer.num_channels}] states, "
                         f"got shape {list(coded.shape)} for one observation")


def make_normalizer(observation_space: spaces.Box, settings: SpikingActorSettings) -> Normalizer:
    """The normalizer HDDPG would build for ``observation_space`` (population coding if asked)."""
    if settings.observation_population:
        return PopulationNormalizer.from_space(observation_space, settings.observation_population,
                                               out_of_bounds=settings.out_of_bounds)
    return BoxNormalizer.from_space(observation_space, settings.out_of_bounds)


class SpikingTD3Actor(BasePolicy):
    """TD3's actor role played by spikerl's spiking actor.

    ``actor(obs)`` is observation ``[B, *shape]`` → :attr:`normalizer` → uniform encoding with
    :attr:`generator` → :attr:`spiking`'s SpikingMLP → rate decoding → :attr:`squashed_map`
    (:class:`~spikerl.coding.BoxActionMap` onto [-1, 1]^D), the squashed actions SB3 expects (it
    rescales them to the action ``Box``).
    Normalizing and encoding run on the CPU whatever the network's device, so the spikes, and
    with them a run, do not depend on it; only the spike train moves to the device.
    """

    def __init__(
        self,
        observation_space: spaces.Box,
        action_space: spaces.Box,
        settings: SpikingActorSettings,
        generator: torch.Generator,
        normalize_images: bool = True,
        normalizer: Optional[Normalizer] = None,
    ):
        super().__init__(observation_space, action_space, features_extractor=None,
                         normalize_images=normalize_images, squash_output=True)
        self.settings = settings
        self.generator = generator
        self.normalizer = normalizer if normalizer is not None else make_normalizer(observation_space, settings)
        # onto SB3's squashed space, and (for deployment) onto the env's Box: SB3's rescaling of
        # [-1, 1] to [low, high] is the same affine map, so the two give the same action
        self.action_dim = int(np.prod(action_space.shape))
        self.squashed_map = BoxActionMap(-np.ones(self.action_dim), np.ones(self.action_dim), settings.action_population)
        self.action_map = BoxActionMap.from_space(action_space, settings.action_population)
        sizes = [self.normalizer.num_channels, *settings.hidden, self.squashed_map.channels]
        # check_inputs off: the only input is this actor's own encoder's 0/1 spikes
        self.spiking = SpikingActor(sizes, settings.neuron(), settings.backend, settings.time_steps, check_inputs=False,
                                    compile=settings.compile, encoder=settings.encoder)

    @property
    def net(self) -> SpikingMLP:
        """The spiking network (what NIR exports)."""
        return self.spiking.net

    def states(self, obs: torch.Tensor) -> torch.Tensor:
        """``[B, *shape]`` observations → ``[B, channels]`` normalized states in [0, 1], on the CPU."""
        return self.normalizer(obs.detach().to("cpu")).to(self.net.layers[0].weight.dtype)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """``[B, *shape]`` observations → ``[B, action_dim]`` squashed actions in [-1, 1]."""
        spikes = self.spiking.encode(self.states(obs), self.generator)
        # SpikingActor.forward, with the spike train moved to the network's device
        rates = rate_decode(self.spiking.net(spikes.to(self.net.layers[0].weight.device)))
        return self.squashed_map(rates)

    def _predict(self, observation: PyTorchObs, deterministic: bool = False) -> torch.Tensor:
        # as SB3's TD3 actor: there is no exploration noise here to omit (SB3 adds it outside)
        return self(observation)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(settings=self.settings, generator=self.generator, normalizer=self.normalizer)
        return data


class SpikingTD3Policy(TD3Policy):
    """A ``TD3Policy`` whose actor and actor target are spikerl spiking actors (:class:`SpikingTD3Actor`)
    and whose critics are SB3's own ``ContinuousCritic``.

    Pass it to ``stable_baselines3.TD3`` or ``stable_baselines3.DDPG`` with the spiking actor's
    settings in ``policy_kwargs`` (all keyword-only, defaults in brackets):

    - ``hidden`` [(256, 256)]: the actor's hidden widths (``net_arch`` sizes the critics only);
    - ``time_steps`` [5]: T; ``backend`` ["stbp"]: a name from :func:`spikerl.backends.available`
      (registered in the process that loads the model, too); ``compile`` [True]: its fused form where it has one;
      ``encoder`` ["bernoulli"]: eq. 3's draws, or ``"regular"`` deterministic spikes;
    - ``observation_population`` [0]: 0 for eq. 2's channels, K ≥ 2 for K Gaussian receptive
      fields per dimension; ``action_population`` [1]: rate channels per action polarity;
    - ``decay_current``, ``decay_voltage``, ``threshold``, ``surrogate``, ``detach_reset``: the
      TS-LIF neuron (AgentConfig's defaults); ``out_of_bounds`` ["raise"]: or "clip";
    - ``encoder_seed`` [None]: the seed of :attr:`generator`; None draws it from torch's global
      RNG (seeded by SB3's ``seed=``);
    - ``normalizer`` [None]: the observations' coding into [0, 1] channels, for a space the
      default cannot code from its bounds. For an unbounded ``Box``, wrap the env in SB3's
      ``VecNormalize(venv, clip_obs=c)`` and pass ``normalizer=BoxNormalizer(-c * ones, c * ones)``
      (:class:`~spikerl.coding.BoxNormalizer` over the clipped range). It must be a fixed coding:
      an adaptive one (:class:`~spikerl.coding.RunningNormalizer`) would never be updated here,
      since SB3 normalizes in ``VecNormalize`` instead.

    The other arguments are ``TD3Policy``'s. ``net_arch`` is a list or ``dict(qf=[...])``; a
    ``"pi"`` entry is refused (the actor's widths are ``hidden``), and so is
    ``share_features_extractor=True`` (the actor has no features extractor to share: its
    normalizer and encoder are its input layer).
    """

    actor: SpikingTD3Actor
    actor_target: SpikingTD3Actor

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        lr_schedule: Schedule,
        net_arch: Optional[Union[list[int], dict[str, list[int]]]] = None,
        activation_fn: type[nn.Module] = nn.ReLU,
        features_extractor_class: type[BaseFeaturesExtractor] = FlattenExtractor,
        features_extractor_kwargs: Optional[dict[str, Any]] = None,
        normalize_images: bool = True,
        optimizer_class: type[torch.optim.Optimizer] = torch.optim.Adam,
        optimizer_kwargs: Optional[dict[str, Any]] = None,
        n_critics: int = 2,
        share_features_extractor: bool = False,
        *,
        hidden: Sequence[int] = (256, 256),
        time_steps: int = 5,
        backend: str = "stbp",
        compile: bool = True,
        encoder: str = "bernoulli",
        observation_population: int = 0,
        action_population: int = 1,
        decay_current: float = 0.5,
        decay_voltage: float = 0.75,
        threshold: float = 0.5,
        surrogate: SurrogateLike = "rectangular",
        detach_reset: bool = False,
        out_of_bounds: str = "raise",
        encoder_seed: Optional[int] = None,
        normalizer: Optional[Normalizer] = None,
    ):
        who = type(self).__name__
        _require_box("observation_space", observation_space, who)
        _require_box("action_space", action_space, who)
        if share_features_extractor:
            raise ValueError(f"{who}: share_features_extractor must be False, got True: the spiking actor has no features "
                             "extractor to share (its normalizer and encoder are its input layer)")
        if isinstance(net_arch, dict):
            if "pi" in net_arch:
                raise ValueError(f"{who}: net_arch sizes the critics only; set the spiking actor's widths with hidden=, "
                                 f"not net_arch['pi'] (got net_arch={net_arch!r})")
            if set(net_arch) != {"qf"}:
                raise ValueError(f"{who}: net_arch must be a list of widths or dict(qf=[...]), got {net_arch!r}")
            net_arch = list(net_arch["qf"])
        try:
            settings = SpikingActorSettings(
                hidden=hidden, time_steps=time_steps, backend=backend, compile=compile, encoder=encoder,
                observation_population=observation_population,
                action_population=action_population, decay_current=decay_current, decay_voltage=decay_voltage,
                threshold=threshold, surrogate=surrogate, detach_reset=detach_reset, out_of_bounds=out_of_bounds)
        except (TypeError, ValueError) as error:
            raise type(error)(f"{who}: {error}") from None
        # the spaces' problems, named now rather than deep inside SB3's constructor
        if normalizer is None:
            try:
                make_normalizer(observation_space, settings)
            except ValueError as error:
                raise ValueError(f"{who}: observation_space must be a bounded Box to be encoded as spikes, got "
                                 f"{observation_space!r}: {error.args[0].split('. ')[0]}. Wrap the env in SB3's "
                                 "VecNormalize(venv, clip_obs=c) and pass normalizer=BoxNormalizer(-c * ones, c * ones) "
                                 "in policy_kwargs") from None
        else:
            _check_normalizer(who, normalizer, observation_space)
        try:
            BoxActionMap.from_space(action_space, settings.action_population)
        except ValueError as error:
            raise ValueError(f"{who}: action_space must be a bounded Box, got {action_space!r}: {error}") from None
        if encoder_seed is None:
            # drawn from the global RNG, which SB3 has just seeded with the algorithm's seed
            encoder_seed = int(torch.randint(0, _SEED_BOUND, ()).item())
        elif isinstance(encoder_seed, bool) or not isinstance(encoder_seed, (int, np.integer)) or not 0 <= encoder_seed <= _SEED_BOUND:
            raise ValueError(f"{who}: encoder_seed must be None or an int in [0, 2**63 - 1], got {encoder_seed!r}")
        # Plain attributes may be set before nn.Module.__init__; these must be, because
        # TD3Policy.__init__ ends by calling _build, which makes the actors from them.
        self.settings = settings
        self.normalizer = normalizer
        self.encoder_seed = int(encoder_seed)
        self.generator = torch.Generator().manual_seed(self.encoder_seed)
        super().__init__(observation_space, action_space, lr_schedule, net_arch, activation_fn, features_extractor_class,
                         features_extractor_kwargs, normalize_images, optimizer_class, optimizer_kwargs, n_critics,
                         share_features_extractor)

    def make_actor(self, features_extractor: Optional[BaseFeaturesExtractor] = None) -> SpikingTD3Actor:
        """A spiking actor drawing from the policy's :attr:`generator` (``features_extractor`` must be None)."""
        if features_extractor is not None:
            raise ValueError("the spiking actor takes no features extractor (share_features_extractor must be False)")
        return SpikingTD3Actor(self.observation_space, self.action_space, self.settings, self.generator,
                               self.normalize_images, self.normalizer).to(self.device)

    def seed_encoder(self, seed: int) -> None:
        """Reseed :attr:`generator`, the encoder stream of the actor and its target (e.g. before evaluating)."""
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 0 <= seed <= _SEED_BOUND:
            raise ValueError(f"seed must be an int in [0, 2**63 - 1], got {seed!r}")
        self.generator.manual_seed(int(seed))

    def get_extra_state(self) -> dict[str, torch.Tensor]:
        """The encoder generator's state, saved in the ``state_dict`` beside the parameters."""
        return {"encoder_generator": self.generator.get_state()}

    def set_extra_state(self, state: Any) -> None:
        """Restore what :meth:`get_extra_state` saved."""
        value = state.get("encoder_generator") if isinstance(state, dict) else None
        if not isinstance(value, torch.Tensor) or value.dtype != torch.uint8:
            raise ValueError(f"{type(self).__name__}: the state_dict's _extra_state must hold the encoder generator's "
                             f"state as {{'encoder_generator': uint8 tensor}}, got {state!r}")
        # a model loaded onto a GPU maps every tensor there; a CPU generator takes a CPU state
        self.generator.set_state(value.to("cpu"))

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        # the generator's state travels in the state_dict; the seed only avoids a global draw on load
        data.update(self.settings.to_kwargs(), encoder_seed=self.encoder_seed, normalizer=self.normalizer)
        return data


@dataclass(frozen=True)
class SpikingAgentView:
    """An SB3 model's spiking actor with the attributes deployment code reads from a spikerl
    agent (``agent.actor.net``, ``agent.config.time_steps``, ``agent.normalizer``,
    ``agent.action_map``, ``agent.spiking``). ``action_map`` maps rates onto the env's action
    ``Box``, composing the actor's map onto [-1, 1] with SB3's rescaling."""

    actor: SpikingActor
    config: SpikingActorSettings
    normalizer: Normalizer
    action_map: BoxActionMap
    spiking: bool = True


def as_agent(model: Any) -> SpikingAgentView:
    """The minimal adapter from an SB3 model (or its :class:`SpikingTD3Policy`) to what spikerl's
    deployment reads from an agent; the view shares the model's modules (nothing is copied)."""
    policy = getattr(model, "policy", model)
    if not isinstance(policy, SpikingTD3Policy):
        raise TypeError(f"model must be an SB3 model with a SpikingTD3Policy (or the policy itself), got "
                        f"{type(model).__name__} with policy {type(policy).__name__}")
    actor = policy.actor
    return SpikingAgentView(actor=actor.spiking, config=policy.settings, normalizer=actor.normalizer,
                            action_map=actor.action_map)


__all__ = [
    "SpikingActorSettings",
    "SpikingAgentView",
    "SpikingTD3Actor",
    "SpikingTD3Policy",
    "as_agent",
    "make_normalizer",
]
