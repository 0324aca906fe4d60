"""One DDPG-family actor-critic with two actors: HDDPG (spiking) and DDPG (ANN), Algorithm 2.

The update reads top to bottom like the paper's Algorithm 2: select an action with exploration
noise (eq. 8), store the transition, sample a minibatch, update the critic on the TD loss
(eq. 10), update the actor on −Q (eq. 11), soft-update both targets (eq. 12). TD3's twin critics,
target smoothing and delayed policy updates are options of the same update (``AgentConfig``).
"""

from __future__ import annotations

import collections
import copy
import json
import math
import time
import warnings
from pathlib import Path
from typing import Any, Callable, Optional, Sequence

import gymnasium as gym
import numpy as np
import torch
from torch.profiler import record_function
from gymnasium.vector import AutoresetMode, SyncVectorEnv, VectorEnv
from tqdm.auto import tqdm

from spikerl.agents.checkpoint import (CheckpointError, architecture_problems, box_from_record, box_record, hidden_widths,
                                      read_checkpoint, save_checkpoint)
from spikerl.agents.config import AgentConfig, resolve_device
from spikerl.agents.losses import (actor_loss, clipped_double_q, critic_loss, frozen, inverted_gradients,
                                  smoothed_rates, soft_update_, td_target)
from spikerl.agents.metrics import MetricsLogger, training_summary
from spikerl.agents.networks import AnnActor, Critic, SpikingActor
from spikerl.agents.replay import FIELDS as REPLAY_FIELDS, ReplayBuffer
from spikerl.backends.common import use_persistent_compile_cache
from spikerl.coding import (ActionMap, BoxActionMap, BoxNormalizer, PopulationNormalizer, RunningNormalizer,
                            coding_from_spec, coding_spec, is_adaptive)
from spikerl.randomness import draw
from spikerl.validation import check_file_path, check_generator, check_int, check_real_array

# 1: a pickle (refused now; spikerl.convert converts it); 2: safetensors and a JSON record.
CHECKPOINT_FORMAT = 2
ADAM_STATE = {"step", "exp_avg", "exp_avg_sq"}
OPTIMIZER_EXECUTION = ("foreach", "fused")  # how Adam's step runs: the loading agent's own, whatever the file says
COUNTERS = ("num_timesteps", "num_updates", "num_episodes", "exploration_start")  # per parameter, as torch.optim.Adam keeps it (no amsgrad)
# Where an env puts what only an asymmetric critic sees, in the info of every reset and step.
CRITIC_OBSERVATION_KEY = "critic_observation"
Callback = Callable[["ActorCriticAgent", dict], Optional[bool]]
SUMMARY_WINDOW = 100  # episodes the verbose summary averages over, as Stable-Baselines3's ep_info_buffer


class ReproducibilityWarning(UserWarning):
    """A run continues under settings that change its floats: it is correct, but it will not repeat
    bit for bit the run that was never interrupted."""


def execution_record(config: AgentConfig) -> dict:
    """What a run's floats depend on beyond its seed and config values: the CPU thread count
    (matmul kernels split their sums by it) and whether the spiking layers run compiled (fused
    kernels round in another order). A checkpoint records it; a resumed run compares."""
    return {"threads": torch.get_num_threads(), "compile": bool(config.compile)}


def _require_box(name: str, space: Any, who: str) -> gym.spaces.Box:
    if not isinstance(space, gym.spaces.Box):
        raise TypeError(f"{who} needs a gymnasium Box {name}, got {space!r}")
    if space.shape == ():  # the codings read a row of channels per observation or action
        raise ValueError(f"{who}: the {name} must have at least one dimension, got {space!r} of shape (); "
                         f"for a single number use shape (1,)")
    return space


class _ShapeChecked(gym.Wrapper):
    """An env whose every observation is checked against its observation space's shape, so that a
    wrong one is named here rather than deep in the vector env that stacks it."""

    def _checked(self, observation: Any, call: str) -> Any:
        shape = np.shape(observation)
        if shape != self.observation_space.shape:
            raise ValueError(f"env.{call}() returned an observation of shape {shape}, but the env's observation_space "
                             f"{self.observation_space} has shape {self.observation_space.shape}")
        return observation

    def reset(self, **kwargs: Any) -> tuple:
        observation, info = self.env.reset(**kwargs)
        return self._checked(observation, "reset"), info

    def step(self, action: Any) -> tuple:
        observation, *rest = self.env.step(action)
        return (self._checked(observation, "step"), *rest)


class ActorCriticAgent:
    """The shared implementation of :class:`HDDPG` and :class:`DDPG`; use those two.

    Args:
        observation_space: a gymnasium ``Box``; bounded, unless ``observation_normalizer="running"``
            (a config field) or a ``normalizer`` is given.
        action_space: a gymnasium ``Box``; bounded unless ``action_map`` is given.
        config: an :class:`AgentConfig` (Table I defaults, sized for the MAV task; for a small
            task start from ``AgentConfig.preset("small-task", "hddpg")``).
        **overrides: any AgentConfig field as a keyword (``time_steps=5``, ``actor_lr=1e-3``, ...),
            replacing the config's; ``help(AgentConfig)`` gives each field's meaning.
        normalizer: callable ``obs [B, ...] -> [B, C]`` states in [0, 1] with ``num_channels``;
            default: the config's ``observation_normalizer`` of the observation space. One with an
            ``update(observations)`` method (:func:`~spikerl.coding.is_adaptive`) is fed every
            observation ``learn`` sees, and the replay buffer then keeps raw observations.
        action_map: callable ``rates [B, K] -> actions [B, D]`` with ``channels``; default:
            :class:`~spikerl.coding.BoxActionMap` of the action space.
        critic_observation_space: a bounded ``Box`` of what the critic sees besides the actor's
            state (asymmetric actor-critic, Pinto et al., 2018; not in the paper): the env puts
            it in ``info["critic_observation"]`` at every reset and step, and only the critic
            reads it, so the trained actor still acts on the observation alone. Simulation
            knows what a sensor does not (say, an obstacle out of the camera's view); a critic
            that knows it values the actor's actions by it. Default ``None``: a critic of the
            actor's state (eq. 9).
    """

    spiking: bool = False

    def __init__(
        self,
        observation_space: gym.spaces.Space,
        action_space: gym.spaces.Space,
        config: Optional[AgentConfig] = None,
        *,
        normalizer: Optional[Callable] = None,
        action_map: Optional[ActionMap] = None,
        critic_observation_space: Optional[gym.spaces.Space] = None,
        **overrides: Any,
    ):
        who = type(self).__name__
        self.observation_space = _require_box("observation space", observation_space, who)
        self.action_space = _require_box("action space", action_space, who)
        self.config = (config or AgentConfig()).replace(**overrides)
        self.critic_observation_space = (None if critic_observation_space is None else
                                         _require_box("critic observation space", critic_observation_space, who))
        try:
            self.normalizer = normalizer or self._default_normalizer(observation_space)
            self.action_map = action_map or BoxActionMap.from_space(action_space, self.config.action_population)
            self.critic_normalizer = (None if critic_observation_space is None else
                                      BoxNormalizer.from_space(critic_observation_space))
        except ValueError as error:
            raise ValueError(f"{who}: {error}") from None
        if np.asarray(self.action_map.low).shape != self.action_space.shape:
            raise ValueError(
                f"{who}: action_map produces actions of shape {np.asarray(self.action_map.low).shape}, "
                f"the action space has shape {self.action_space.shape}"
            )
        cfg = self.config
        state_dim, rate_dim = self.normalizer.num_channels, self.action_map.channels
        # an adaptive normalizer's code of an observation changes with its statistics: the buffer
        # keeps the observations, and each minibatch is coded when it is sampled
        replay_dim = int(np.prod(self.observation_space.shape)) if is_adaptive(self.normalizer) else state_dim
        extra_dim = 0 if self.critic_normalizer is None else self.critic_normalizer.num_channels
        with torch.random.fork_rng(devices=[]):
            # nn.Linear initialises from the global RNG: seed it locally so that runs repeat
            # without touching the caller's random state.
            torch.manual_seed(cfg.seed)
            self.actor = self._make_actor(self.actor_sizes)
            self.critic = Critic(state_dim + extra_dim, rate_dim, cfg.critic_hidden)
            # drawn after the others, so that turning it on leaves their initialisation as it was
            self.twin_critic = Critic(state_dim + extra_dim, rate_dim, cfg.critic_hidden) if cfg.twin_critics else None
        # initialised on the CPU, then moved: the same initial networks on every device
        self.device = resolve_device(cfg.device)
        for module in (self.actor, *self._critics()):
            module.to(self.device)
        self.actor_target = copy.deepcopy(self.actor)
        self.critic_target = copy.deepcopy(self.critic)
        self.twin_critic_target = copy.deepcopy(self.twin_critic)
        for target, _ in self._target_pairs():
            target.requires_grad_(False)
        # Adam's fused kernel (one pass over all parameters) where torch has one: ~7x faster on the
        # CPU than the loop over parameters, with the same update up to float rounding
        fused = self.device.type in ("cpu", "cuda")
        # before the first fused Adam: building one points torch.compile's cache at the temp
        # folder, and the compiled backends would then compile cold in every process
        use_persistent_compile_cache()
        self.actor_optimizer = torch.optim.Adam(self.actor.parameters(), lr=cfg.actor_lr, fused=fused)
        self.critic_optimizer = torch.optim.Adam([p for c in self._critics() for p in c.parameters()], lr=cfg.critic_lr,
                                                 fused=fused)
        self.replay = ReplayBuffer(cfg.buffer_size, replay_dim, rate_dim, extra_dim, self.device)
        # on the device, so that its draws never cross it
        self.generator = torch.Generator(device=self.device).manual_seed(cfg.seed)  # encoding, noise, exploration
        self.predict_generator = torch.Generator(device=self.device).manual_seed(cfg.seed + 1)  # predict() only
        self.rng = np.random.default_rng(cfg.seed)  # minibatches and episode seeds
        self.num_timesteps = 0
        self.num_updates = 0
        self.num_episodes = 0
        self.exploration_start = 0  # the step σ's schedule counts from (see restart_exploration)
        self.wall_time = 0.0  # seconds spent in learn(), over all its calls and resumes
        self._loaded_execution: Optional[dict] = None  # a loaded checkpoint's, until learn() compares it

    def _make_actor(self, sizes: list[int]) -> torch.nn.Module:
        raise NotImplementedError

    def _critics(self) -> list[Critic]:
        return [self.critic] + ([self.twin_critic] if self.twin_critic is not None else [])

    def _target_pairs(self) -> list[tuple[torch.nn.Module, torch.nn.Module]]:
        """(target, online) network pairs that eq. 12 soft-updates."""
        pairs = [(self.actor_target, self.actor), (self.critic_target, self.critic)]
        if self.twin_critic is not None:
            pairs.append((self.twin_critic_target, self.twin_critic))
        return pairs

    @property
    def actor_sizes(self) -> list[int]:
        """Layer widths of the actor: normalized state channels, hidden widths, rate channels."""
        return [self.normalizer.num_channels, *self.config.actor_hidden, self.action_map.channels]

    def _default_normalizer(self, space: gym.spaces.Box) -> Callable:
        cfg = self.config
        if cfg.observation_normalizer == "running":
            return RunningNormalizer.from_space(space, cfg.observation_clip, cfg.observation_population)
        if cfg.observation_population:
            return PopulationNormalizer.from_space(space, cfg.observation_population, out_of_bounds=cfg.out_of_bounds)
        return BoxNormalizer.from_space(space, cfg.out_of_bounds)

    # ----------------------------------------------------------------- acting
    def _states(self, observations: np.ndarray) -> torch.Tensor:
        """Normalized states in host memory, where the envs' observations are."""
        return self.normalizer(observations).to(torch.float32)

    def _replay_rows(self, observations: np.ndarray, states: torch.Tensor) -> torch.Tensor:
        """What the buffer keeps of a step: the states, or an adaptive normalizer's raw observations."""
        if is_adaptive(self.normalizer):
            return torch.as_tensor(np.asarray(observations, dtype=np.float32).reshape(len(observations), -1))
        return states

    def _replayed_states(self, rows: torch.Tensor) -> torch.Tensor:
        """The states of sampled buffer rows (:meth:`_replay_rows`), on the buffer's device."""
        if is_adaptive(self.normalizer):
            return self.normalizer(rows.cpu()).to(self.device, torch.float32)
        return rows

    @property
    def noise_std(self) -> float:
        """σ of the exploration noise now: the config's schedule, counted from ``exploration_start``."""
        return self.config.noise_at(self.num_timesteps - self.exploration_start)

    def restart_exploration(self) -> None:
        """Start σ's schedule over from ``config.noise_std`` at the current step.

        A curriculum calls this at each new stage (SDDPG's code resets its ε there), so that a
        harder world is explored as widely as the first one was, not at the floor σ reached by then.
        """
        self.exploration_start = self.num_timesteps

    def _with_noise(self, rates: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
        """a = f_DC(f_SAN(f_EC(s))) + κ with κ ~ N(0, σ²) at the current σ, clipped to [0, 1]."""
        noise = draw(torch.randn, rates.shape, generator, rates) * self.noise_std
        # eq. 8
        return (rates + noise).clamp(0.0, 1.0)

    def _explore(self, states: torch.Tensor) -> torch.Tensor:
        """Rates to execute while training, in host memory: random at first, then the policy with
        noise (eq. 8); the states go to the device and the rates come back once per vector step."""
        on_device = states.to(self.device)
        if self.num_timesteps < self.config.random_steps:
            return draw(torch.rand, (states.shape[0], self.action_map.channels), self.generator, on_device).cpu()
        with torch.no_grad():
            return self._with_noise(self.actor(on_device, self.generator), self.generator).cpu()

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: Optional[np.ndarray] = None,
        deterministic: bool = True,
        generator: Optional[torch.Generator | Sequence[torch.Generator]] = None,
    ) -> tuple[np.ndarray, Any]:
        """Actions for one observation or a batch, in Stable-Baselines3's form ``(action, state)``.

        The signature is SB3's ``predict(observation, state, episode_start, deterministic)``, so
        SB3's ``evaluate_policy`` and similar tools fly an agent as they fly an SB3 model. This
        actor has no state across calls: ``state`` comes back as given and ``episode_start`` is
        ignored. ``deterministic=True`` (the default, as SB3's TD3 adds no noise in predict
        either) omits the exploration noise κ; a spiking actor's Bernoulli encoder still draws
        from ``generator`` (default: the agent's own prediction generator), so pass a seeded
        generator for repeatable evaluation. A batch gives the same actions as its observations
        passed one at a time from the same generator; a sequence of one generator per row makes
        each row independent of the others in its batch (the noise of ``deterministic=False``
        then comes from the first).
        """
        if isinstance(observation, tuple) and len(observation) == 2 and isinstance(observation[1], dict):
            raise TypeError("observation is a tuple (observation, info), as env.reset() returns: "
                            "pass its first element, e.g. obs, info = env.reset(); agent.predict(obs)")
        obs = check_real_array("observation", observation, f"of shape {self.observation_space.shape} or "
                               f"(B, *{self.observation_space.shape})")
        single = obs.shape == self.observation_space.shape
        if not single and obs.shape[1:] != self.observation_space.shape:
            raise ValueError(
                f"observation must have shape {self.observation_space.shape} or (B, *{self.observation_space.shape}), got {obs.shape}"
            )
        batch = obs.reshape(1, *obs.shape) if single else obs
        # checked here, not only by the spiking actor's encoder, so that an ANN actor, which draws
        # from it only for noise, refuses what a spiking one would
        check_generator("generator", generator, len(batch))
        if len(batch) == 0:  # an empty batch has no actions, rather than no shape to act on
            return np.zeros((0, *self.action_space.shape), dtype=self.action_space.dtype), state
        self._check_actor_finite()
        generator = generator if generator is not None else self.predict_generator
        with torch.no_grad():
            rates = self.actor(self._states(batch).to(self.device), generator)
            if not deterministic:
                rates = self._with_noise(rates, generator[0] if isinstance(generator, Sequence) else generator)
            actions = self.action_map(rates.cpu()).numpy().astype(self.action_space.dtype)
        return (actions[0] if single else actions), state

    def _check_actor_finite(self) -> None:
        # A spike is U > u_th, which is False for NaN: a broken actor would act as a silent one.
        # Any NaN or inf weight makes the weights' one fused norm non-finite, at a tenth of the
        # cost of scanning each weight (the scan cost a policy call of the shipped HDDPG 40 %
        # more); only then (or when huge finite weights overflow it) are they scanned one by one.
        if bool(torch.isfinite(torch.nn.utils.get_total_norm(list(self.actor.parameters())))):
            return
        for name, parameter in self.actor.named_parameters():
            if not bool(torch.isfinite(parameter).all()):
                raise FloatingPointError(f"actor parameter {name} is not finite: this policy cannot act")

    # ----------------------------------------------------------------- learning
    def train_step(self) -> dict:
        """One gradient update of the critic(s) on a sampled minibatch; of the actor, then the soft
        update of the targets, on every ``policy_delay``-th call (every call by default).

        Its parts carry ``torch.profiler`` labels (``update/sample``, ``update/target``,
        ``update/critic``, ``update/critic_step``, ``update/actor``, ``update/actor_step``,
        ``update/soft_update``; benchmarks/mav_training.py --split times them)."""
        cfg = self.config
        update = self.num_updates + 1
        with record_function("update/sample"):
            batch = self.replay.sample(cfg.batch_size, self.rng)
            batch = batch._replace(states=self._replayed_states(batch.states),
                                   next_states=self._replayed_states(batch.next_states))
            critic_states = torch.cat((batch.states, batch.critic_extras), dim=1)
        with torch.no_grad(), record_function("update/target"):
            # eq. 10: the target spiking actor sees its own encoding of s′
            next_rates = self.actor_target(batch.next_states, self.generator)
            if cfg.target_noise_std > 0:
                next_rates = smoothed_rates(next_rates, cfg.target_noise_std, cfg.target_noise_clip, self.generator)
            next_critic_states = torch.cat((batch.next_states, batch.next_critic_extras), dim=1)
            next_q = self.critic_target(next_critic_states, next_rates)
            if self.twin_critic_target is not None:
                next_q = clipped_double_q(next_q, self.twin_critic_target(next_critic_states, next_rates))
            target = td_target(batch.rewards, batch.terminated, next_q, cfg.gamma)
        with record_function("update/critic"):
            q = self.critic(critic_states, batch.rates)
            loss_critic = critic_loss(q, target)
            if self.twin_critic is not None:  # both critics fit the one shared target; the logged loss is their sum
                loss_critic = loss_critic + critic_loss(self.twin_critic(critic_states, batch.rates), target)
            self._check_loss("critic", loss_critic, update)
            self.critic_optimizer.zero_grad(set_to_none=True)
            loss_critic.backward()
        with record_function("update/critic_step"):
            self.critic_optimizer.step()
        row = {"critic_loss": loss_critic.item(), "mean_q": q.mean().item()}

        if update % cfg.policy_delay == 0:
            with record_function("update/actor"):
                rates = self.actor(batch.states, self.generator)
                if cfg.invert_gradients:
                    rates = inverted_gradients(rates)
                # eq. 11 moves the actor alone: the critic's own weight gradients would be computed
                # only to be thrown away by its next zero_grad, so it is frozen for this pass
                with frozen(self.critic):
                    loss_actor = actor_loss(self.critic(critic_states, rates))
                    self._check_loss("actor", loss_actor, update)
                    self.actor_optimizer.zero_grad(set_to_none=True)
                    loss_actor.backward()
            with record_function("update/actor_step"):
                self.actor_optimizer.step()
            with record_function("update/soft_update"):
                for target_module, source in self._target_pairs():
                    soft_update_(target_module, source, cfg.tau)
            row["actor_loss"] = loss_actor.item()
        self.num_updates = update
        return row

    def _check_loss(self, name: str, loss: torch.Tensor, update: int) -> None:
        if not torch.isfinite(loss):
            raise FloatingPointError(
                f"{name} loss became {loss.item()} at update {update} "
                f"(step {self.num_timesteps}); training stopped before the {name}'s step, checkpoints on disk are untouched"
            )

    def learn(
        self,
        env: gym.Env | VectorEnv,
        total_timesteps: int,
        callback: Optional[Callback] = None,
        log_path: Optional[str | Path] = None,
        tensorboard_dir: Optional[str | Path] = None,
        checkpoint_path: Optional[str | Path] = None,
        checkpoint_every: Optional[int] = None,
        progress_bar: bool = True,
        verbose: int = 0,
    ) -> "ActorCriticAgent":
        """Train for ``total_timesteps`` more environment transitions (Algorithm 2).

        ``env`` is a gymnasium env or vector env whose spaces match the agent's. A single env,
        or a vector env with ``autoreset_mode=DISABLED``, is reset by the agent with seeds from
        its own RNG, so a run stopped at an episode boundary and resumed from its checkpoint
        continues exactly as if it had never stopped; with the default next-step autoreset,
        the step that only resets a sub-env is never stored. Each call starts fresh episodes.

        ``callback(agent, info)`` runs after every environment step; returning ``False`` stops
        training (:class:`~spikerl.agents.callbacks.EvalCallback` and
        :class:`~spikerl.agents.callbacks.CheckpointCallback` are two). ``log_path`` receives
        JSON-lines metrics: a row per episode and one every ``config.log_interval`` steps (losses,
        mean Q, spike rates, σ, ``wall_time``: seconds in ``learn`` over every call and resume).
        ``tensorboard_dir`` mirrors those scalars to TensorBoard (``pip install tensorboard``;
        without it, a warning and the JSON lines alone). ``checkpoint_path`` is rewritten
        atomically every ``checkpoint_every`` steps and at the end. ``progress_bar`` shows a tqdm
        bar of the steps; ``verbose=1`` also prints a summary every ``config.log_interval`` steps
        (episodes; mean return and length over the last 100; success rate where the env reports
        ``info["is_success"]``; steps/s; losses), as Stable-Baselines3's ``verbose=1``.

        A loaded agent whose checkpoint was saved under another thread count or compile setting
        warns (:class:`ReproducibilityWarning`) here: it trains correctly, but its floats part
        from those of the run that was never stopped.
        """
        check_int("total_timesteps", total_timesteps)
        if verbose not in (0, 1):
            raise ValueError(f"verbose must be 0 or 1, got {verbose!r}")
        self._warn_if_execution_changed()
        if checkpoint_every is not None:
            check_int("checkpoint_every", checkpoint_every)
            if checkpoint_path is None:
                raise ValueError("checkpoint_every needs a checkpoint_path to write to")
        envs, autoreset = self._as_vector_env(env)
        n = envs.num_envs
        cfg = self.config
        end = self.num_timesteps + total_timesteps
        logger = MetricsLogger(log_path, tensorboard_dir)
        needs_reset = np.ones(n, dtype=bool)
        is_reset_step = np.zeros(n, dtype=bool)
        observations: Optional[np.ndarray] = None
        critic_extras = np.zeros((n, self.replay.critic_extras.shape[1]), dtype=np.float32)
        episode_return, episode_length = np.zeros(n), np.zeros(n, dtype=int)
        losses: list[dict] = []
        next_log = self.num_timesteps + cfg.log_interval
        next_checkpoint = self.num_timesteps + checkpoint_every if checkpoint_every else None
        start_time, wall_at_start = time.perf_counter(), self.wall_time
        recent = collections.deque(maxlen=SUMMARY_WINDOW)  # (return, length, success or None) of the last episodes
        last_summary = (self.num_timesteps, self.wall_time)
        bar = tqdm(total=total_timesteps, disable=not progress_bar, desc=type(self).__name__, unit="step")
        try:
            while self.num_timesteps < end:
                if needs_reset.any():
                    observations, reset_infos = self._reset(envs, needs_reset, observations)
                    if is_adaptive(self.normalizer):
                        self.normalizer.update(observations[needs_reset])
                    critic_extras[needs_reset] = self._critic_extras(reset_infos, n)[needs_reset]
                    episode_return[needs_reset], episode_length[needs_reset] = 0.0, 0
                    needs_reset[:] = False
                states = self._states(observations)
                rates = self._explore(states)
                actions = self.action_map(rates).numpy().astype(self.action_space.dtype)
                next_observations, rewards, terminated, truncated, infos = envs.step(actions)
                self._check_step(next_observations, rewards)
                stored = ~is_reset_step
                if is_adaptive(self.normalizer):
                    self.normalizer.update(next_observations)
                next_states = self._states(next_observations)
                next_critic_extras = self._critic_extras(infos, n)
                extras = () if self.critic_normalizer is None else (critic_extras[stored], next_critic_extras[stored])
                self.replay.add(self._replay_rows(observations, states)[stored], rates[stored], rewards[stored],
                                self._replay_rows(next_observations, next_states)[stored], terminated[stored], *extras)
                done = (terminated | truncated) & stored
                episode_return[stored] += rewards[stored]
                episode_length[stored] += 1
                for i in np.flatnonzero(done):
                    self.num_episodes += 1
                    recent.append((float(episode_return[i]), int(episode_length[i]),
                                   bool(infos["is_success"][i]) if "is_success" in infos else None))
                    logger.log({"kind": "episode", "step": self.num_timesteps + int(stored[: i + 1].sum()),
                                "episode": self.num_episodes, "return": float(episode_return[i]),
                                "length": int(episode_length[i]), "terminated": bool(terminated[i]),
                                # gymnasium's convention for goal-reaching tasks (SB3 reads it too)
                                **({"success": bool(infos["is_success"][i])} if "is_success" in infos else {})})
                    episode_return[i], episode_length[i] = 0.0, 0
                if autoreset == AutoresetMode.DISABLED:
                    needs_reset = done.copy()
                else:
                    is_reset_step = done.copy()
                observations, critic_extras = next_observations, next_critic_extras
                new = int(stored.sum())
                self.num_timesteps += new
                self.wall_time = wall_at_start + time.perf_counter() - start_time
                bar.update(new)

                if self.num_timesteps >= cfg.learning_starts and len(self.replay) >= cfg.batch_size:
                    for _ in range(cfg.gradient_steps):
                        losses.append(self.train_step())
                if self.num_timesteps >= next_log:
                    row = self._train_row(losses, states)
                    logger.log(row)
                    if verbose:
                        tqdm.write(training_summary(row, list(recent), last_summary))
                        last_summary = (self.num_timesteps, self.wall_time)
                    losses = []
                    next_log += cfg.log_interval
                if next_checkpoint is not None and self.num_timesteps >= next_checkpoint:
                    self.save(checkpoint_path)
                    next_checkpoint += checkpoint_every
                if callback is not None and callback(self, {"step": self.num_timesteps, "rewards": rewards, "done": done}) is False:
                    break
        finally:
            bar.close()
            logger.close()
        if checkpoint_path is not None:
            self.save(checkpoint_path)
        return self

    def _as_vector_env(self, env: gym.Env | VectorEnv) -> tuple[VectorEnv, AutoresetMode]:
        if isinstance(env, VectorEnv):
            envs = env
            obs_space, act_space = env.single_observation_space, env.single_action_space
            mode = env.metadata.get("autoreset_mode", AutoresetMode.NEXT_STEP)
            mode = AutoresetMode(mode) if isinstance(mode, str) else mode
            if mode == AutoresetMode.SAME_STEP:
                raise ValueError("env: vector envs with autoreset_mode=SAME_STEP are not supported; use NEXT_STEP or DISABLED")
        elif isinstance(env, gym.Env):
            obs_space, act_space = env.observation_space, env.action_space
            envs = SyncVectorEnv([lambda: _ShapeChecked(env)], copy=True, autoreset_mode=AutoresetMode.DISABLED)
            mode = AutoresetMode.DISABLED
        else:
            raise TypeError(f"env must be a gymnasium Env or VectorEnv, got {type(env).__name__}")
        if obs_space.shape != self.observation_space.shape or act_space.shape != self.action_space.shape:
            raise ValueError(
                f"env spaces {obs_space} / {act_space} do not match the agent's "
                f"{self.observation_space} / {self.action_space}"
            )
        return envs, mode

    def _reset(self, envs: VectorEnv, mask: np.ndarray, observations: Optional[np.ndarray]) -> tuple[np.ndarray, dict]:
        seeds = [int(self.rng.integers(2**31 - 1)) if m else None for m in mask]
        # the first reset of a call resets every sub-env (a vector env needs it before a masked one)
        options = None if observations is None else {"reset_mask": mask}
        return envs.reset(seed=seeds, options=options)

    def _critic_extras(self, infos: dict, num_envs: int) -> np.ndarray:
        """``[num_envs, extra]`` normalized critic observations from a vector env's infos (rows of
        sub-envs that did not report one are zeros); ``[num_envs, 0]`` for a critic of the state."""
        if self.critic_normalizer is None:
            return np.zeros((num_envs, 0), dtype=np.float32)
        if CRITIC_OBSERVATION_KEY not in infos:
            raise ValueError(f"env info has no {CRITIC_OBSERVATION_KEY!r}: an agent made with a critic_observation_space "
                             "needs the critic's observation in the info of every reset and step")
        values = np.asarray(infos[CRITIC_OBSERVATION_KEY], dtype=np.float64)
        expected = (num_envs, *self.critic_observation_space.shape)
        if values.shape != expected:
            raise ValueError(f"info[{CRITIC_OBSERVATION_KEY!r}] must have shape {expected} (sub-envs × "
                             f"critic_observation_space), got {values.shape}")
        reported = np.asarray(infos.get("_" + CRITIC_OBSERVATION_KEY, np.ones(num_envs, dtype=bool)))
        extras = np.zeros((num_envs, self.critic_normalizer.num_channels), dtype=np.float32)
        if reported.any():
            extras[reported] = self.critic_normalizer(values[reported]).numpy()
        return extras

    def _check_step(self, observations: np.ndarray, rewards: np.ndarray) -> None:
        for name, value in (("observation", observations), ("reward", rewards)):
            finite = np.isfinite(np.asarray(value, dtype=np.float64))
            if not finite.all():
                env_index = int(np.argwhere(~finite)[0][0])
                raise ValueError(
                    f"environment returned a non-finite {name} at step {self.num_timesteps + 1} "
                    f"(sub-env {env_index}): {np.asarray(value)[env_index]}"
                )

    def _warn_if_execution_changed(self) -> None:
        saved, now = self._loaded_execution, execution_record(self.config)
        self._loaded_execution = None  # once per load
        if saved is None or saved == now:
            return
        changed = ", ".join(f"{key} {saved.get(key)!r} -> {value!r}" for key, value in now.items() if saved.get(key) != value)
        warnings.warn(f"this agent's checkpoint was saved under other execution settings ({changed}): training "
                      "continues correctly, but will not repeat bit for bit the run that was never stopped "
                      "(that needs the same seed, thread count, compile setting and machine)",
                      ReproducibilityWarning, stacklevel=3)

    def _train_row(self, losses: list[dict], states: torch.Tensor) -> dict:
        row: dict = {"kind": "train", "step": self.num_timesteps, "updates": self.num_updates,
                     "episodes": self.num_episodes, "noise_std": self.noise_std, "wall_time": self.wall_time}
        for key in ("critic_loss", "actor_loss", "mean_q"):
            values = [loss[key] for loss in losses if key in loss]  # a delayed policy skips actor_loss
            if values:
                row[key] = float(np.mean(values))
        # a separate generator: logging must not change the training random stream
        row["spike_rates"] = self.actor.layer_rates(states.to(self.device), torch.Generator().manual_seed(self.num_timesteps))
        return row

    # ----------------------------------------------------------------- persistence
    def _modules(self) -> dict[str, torch.nn.Module]:
        modules = {"actor": self.actor, "actor_target": self.actor_target, "critic": self.critic, "critic_target": self.critic_target}
        if self.twin_critic is not None:
            modules |= {"twin_critic": self.twin_critic, "twin_critic_target": self.twin_critic_target}
        return modules

    def save(self, path: str | Path, include_replay_buffer: bool = True, metadata: Optional[dict] = None) -> Path:
        """Write the whole training state atomically (temp file + rename) to ``path``.

        ``metadata``: a JSON object of your own stored with it (e.g. what task the agent acts in),
        read back by :func:`~spikerl.agents.checkpoint.checkpoint_metadata` without loading the agent.
        """
        return self._save(path, self._modules(), include_replay_buffer, metadata)

    def save_policy(self, path: str | Path, metadata: Optional[dict] = None) -> Path:
        """Write only what acting needs (actor, config, spaces, codings, counters) atomically.

        A tenth of :meth:`save`'s size without the buffer, for shipping a trained policy. The
        loaded agent predicts exactly as this one; its critic and optimizers start afresh, so
        training it further begins with an untrained critic. ``metadata`` as for :meth:`save`.
        """
        return self._save(path, {"actor": self.actor}, include_replay_buffer=False, metadata=metadata)

    def _save(self, path: str | Path, modules: dict[str, torch.nn.Module], include_replay_buffer: bool,
              metadata: Optional[dict]) -> Path:
        check_file_path("path", path)
        if metadata is not None and not isinstance(metadata, dict):
            raise ValueError(f"metadata must be a dict of JSON values or None, got {type(metadata).__name__}")
        policy_only = "critic" not in modules
        for name, module in modules.items():
            for key, value in module.state_dict().items():
                if not torch.isfinite(value).all():
                    raise FloatingPointError(f"refusing to save: {name}.{key} is not finite")
        tensors = {f"modules/{name}/{key}": value for name, m in modules.items() for key, value in m.state_dict().items()}
        tensors |= {"generator": self.generator.get_state(), "predict_generator": self.predict_generator.get_state()}
        optimizers = None
        if not policy_only:
            optimizers = {}
            for name, optimizer in self._optimizers().items():
                state = optimizer.state_dict()
                optimizers[name] = state["param_groups"]
                tensors |= {f"optimizers/{name}/{index}/{key}": value
                            for index, entries in state["state"].items() for key, value in entries.items()}
        replay = None
        if include_replay_buffer:
            stored = self.replay.state_dict()
            replay = {k: stored[k] for k in ("capacity", "position", "size")}
            tensors |= {f"replay/{k}": torch.from_numpy(stored[k]) for k in REPLAY_FIELDS}
        record = {
            "format": CHECKPOINT_FORMAT,
            "agent_class": type(self).__name__,
            **self._description(),
            "modules": sorted(modules),
            "optimizers": optimizers,
            "rng": self.rng.bit_generator.state,
            "generator_device": self.generator.device.type,  # a generator's state fits its device type only
            "counters": {"num_timesteps": self.num_timesteps, "num_updates": self.num_updates, "num_episodes": self.num_episodes,
                         "exploration_start": self.exploration_start},
            "wall_time": self.wall_time,
            "execution": execution_record(self.config),
            "replay": replay,
            "metadata": metadata or {},
        }
        return save_checkpoint(path, record, tensors)

    def _optimizers(self) -> dict[str, torch.optim.Optimizer]:
        return {"actor": self.actor_optimizer, "critic": self.critic_optimizer}

    @classmethod
    def load(cls, path: str | Path, **overrides: Any) -> "ActorCriticAgent":
        """Rebuild an agent saved by :meth:`save`; ``overrides`` change config fields (e.g. backend).

        Fields that shape the trained policy (``AgentConfig.POLICY_FIELDS``: sizes, T, neuron
        parameters, codings) cannot be overridden. The file holds only data (safetensors and
        JSON), so loading it runs no code; a file that is not a whole, valid checkpoint of this
        class is refused with one :class:`~spikerl.agents.checkpoint.CheckpointError` naming it
        and everything wrong with it.
        """
        record, tensors = read_checkpoint(path)
        return cls._from_checkpoint(record, tensors, path, **overrides)

    @classmethod
    def _from_checkpoint(cls, record: dict, tensors: dict[str, torch.Tensor], path: str | Path,
                         **overrides: Any) -> "ActorCriticAgent":
        _check_header(record, path)
        if record["agent_class"] != cls.__name__:
            raise CheckpointError(f"{path} holds a {record['agent_class']} agent, not {cls.__name__}; "
                                  f"use {record['agent_class']}.load")
        fixed = sorted(set(overrides) & set(AgentConfig.POLICY_FIELDS))
        if fixed:
            raise ValueError(f"cannot override {fixed} when loading {path}: they shape the trained policy")
        try:
            config = AgentConfig.from_dict(record["config"])
            critic_space = record["critic_observation_space"]
            problems = _width_problems(config, record.get("modules"), tensors)
            if problems:  # before anything is built: a forged width would allocate what it names
                raise ValueError("its config does not describe the networks it holds: " + "; ".join(problems))
            agent = cls(
                box_from_record(record["observation_space"]), box_from_record(record["action_space"]), config.replace(**overrides),
                normalizer=coding_from_spec(record["normalizer"]), action_map=coding_from_spec(record["action_map"]),
                critic_observation_space=None if critic_space is None else box_from_record(critic_space),
            )
        except (ValueError, TypeError, KeyError, AttributeError, IndexError) as error:
            raise CheckpointError(f"{path} does not describe a valid {cls.__name__}: {error}") from None
        agent._restore(record, tensors, path)
        return agent

    def load_parameters(self, path: str | Path) -> None:
        """Load a checkpoint's training state (a policy file: its actor) into this agent.

        The checkpoint must be of this agent's class, with the same architecture, T, neuron,
        codings and spaces; it is checked whole first, and on any refusal (one
        :class:`~spikerl.agents.checkpoint.CheckpointError` naming the file and each problem)
        this agent is left as it was.
        """
        record, tensors = read_checkpoint(path)
        _check_header(record, path)
        if record["agent_class"] != type(self).__name__:
            raise CheckpointError(f"{path} holds a {record['agent_class']} agent, not {type(self).__name__}")
        mine = self._description()
        # an adaptive normalizer's statistics are training state that loading takes, not identity
        problems = [f"{key} is {record.get(key)!r} in the checkpoint but {value!r} here"
                    for key, value in mine.items() if key != "config" and _identity(record.get(key)) != _identity(value)]
        config = AgentConfig.recorded(record["config"]) if isinstance(record["config"], dict) else {}
        problems += [f"config field {name} is {config.get(name)!r} in the checkpoint but {mine['config'][name]!r} here"
                     for name in AgentConfig.POLICY_FIELDS if config.get(name) != mine["config"][name]]
        if problems:
            raise CheckpointError(f"{path} does not fit this {type(self).__name__}: " + "; ".join(problems))
        self._restore(record, tensors, path)

    def _description(self) -> dict:
        """The parts of a checkpoint's record that say what agent it is (JSON values)."""
        return json.loads(json.dumps({
            "config": self.config.to_dict(), "observation_space": box_record(self.observation_space),
            "action_space": box_record(self.action_space),
            "critic_observation_space": None if self.critic_observation_space is None else box_record(self.critic_observation_space),
            "normalizer": coding_spec(self.normalizer), "action_map": coding_spec(self.action_map)}))

    def _restore(self, record: dict, tensors: dict[str, torch.Tensor], path: str | Path) -> None:
        """Check everything the checkpoint holds against this agent, then, only if all of it fits,
        load it: a refused checkpoint changes nothing."""
        try:
            plan = self._checked(record, tensors)
        except (TypeError, KeyError, AttributeError, ValueError, IndexError) as error:  # a record of the wrong shape
            raise CheckpointError(f"{path} has a malformed record: {type(error).__name__}: {error}") from None
        problems, names, states, optimizer_states, replay, statistics = plan
        if problems:
            raise CheckpointError(f"{path} does not fit this {type(self).__name__}: " + "; ".join(problems))
        # every check passed: from here on nothing can fail half-way
        own = self._modules()
        for name in names:
            own[name].load_state_dict(states[name])
        if record["optimizers"] is None:  # a policy file (save_policy): the target starts as the actor
            self.actor_target.load_state_dict(self.actor.state_dict())
        for name, state in optimizer_states.items():
            self._optimizers()[name].load_state_dict(state)
        if _generators_fit(record, self.generator):  # across device types they start afresh from the seed
            self.generator.set_state(tensors["generator"])
            self.predict_generator.set_state(tensors["predict_generator"])
        self.rng.bit_generator.state = record["rng"]
        counters = record["counters"]
        self.num_timesteps, self.num_updates, self.num_episodes, self.exploration_start = (
            counters[k] for k in COUNTERS)
        self.wall_time = float(record.get("wall_time", 0.0))  # files from before it was recorded: 0
        self._loaded_execution = record.get("execution")
        # a checkpoint saved without its buffer resumes with an empty one (and refills it)
        if replay is not None:
            self.replay.load_state_dict(replay)
        if statistics is not None:
            self.normalizer.load_statistics(statistics)

    def _checked(self, record: dict, tensors: dict[str, torch.Tensor]) -> tuple:
        """The problems of a checkpoint for this agent, and what to load from it if there are none."""
        problems: list[str] = []
        own = self._modules()
        names = record.get("modules")
        if not isinstance(names, list) or not names or not all(isinstance(n, str) and n in own for n in names):
            problems.append(f"modules must be a list of this agent's networks {sorted(own)}, got {names!r}")
            names = []
        policy_only = record.get("optimizers") is None
        if not policy_only and sorted(names) != sorted(own):
            problems.append(f"a training checkpoint must hold every network {sorted(own)}, it holds {sorted(names)}")
        if policy_only and names != ["actor"] and names:
            problems.append(f"a checkpoint without optimizers is a policy file and holds the actor alone, got {names}")
        states = {name: _prefixed(tensors, f"modules/{name}/") for name in names}
        for name in names:
            problems += [f"{name}: {problem}" for problem in architecture_problems(own[name], states[name])]
            problems += [f"{name}.{key} is not finite" for key, value in states[name].items()
                         if value.is_floating_point() and not torch.isfinite(value).all()]
        optimizer_states = {} if policy_only else self._optimizer_states(record["optimizers"], tensors, problems)
        for key in ("generator", "predict_generator") if _generators_fit(record, self.generator) else ():
            value, expected = tensors.get(key), getattr(self, key).get_state()
            if value is None or value.dtype != expected.dtype or value.shape != expected.shape:
                problems.append(f"{key} must be a {expected.dtype} state of shape {list(expected.shape)}, got "
                                f"{None if value is None else (value.dtype, list(value.shape))}")
                continue
            try:
                torch.Generator(device=self.device).set_state(value)  # a throwaway: the agent's own is set only once all fits
            except RuntimeError as error:
                problems.append(f"{key} is not a generator state: {error}")
        rng = np.random.default_rng()
        try:
            rng.bit_generator.state = record.get("rng")
        except (TypeError, ValueError, KeyError, OverflowError) as error:
            problems.append(f"rng is not a {type(self.rng.bit_generator).__name__} state: {error}")
        counters = record.get("counters")
        if not isinstance(counters, dict) or any(not _count(counters.get(k)) for k in COUNTERS):
            problems.append(f"counters must hold {list(COUNTERS)} as ints >= 0, got {counters!r}")
        wall_time = record.get("wall_time", 0.0)
        if isinstance(wall_time, bool) or not isinstance(wall_time, (int, float)) or not 0 <= wall_time < math.inf:
            problems.append(f"wall_time must be a number of seconds >= 0, got {wall_time!r}")
        execution = record.get("execution")
        if execution is not None and (not isinstance(execution, dict) or set(execution) != set(execution_record(self.config))):
            problems.append(f"execution must be None or a dict of {sorted(execution_record(self.config))}, got {execution!r}")
        replay = None
        if record.get("replay") is not None:
            replay = {**record["replay"], **{k: t.numpy() for k, t in _prefixed(tensors, "replay/").items()}}
            problems += self.replay.state_problems(replay)
        statistics = None
        if isinstance(self.normalizer, RunningNormalizer):
            statistics = record["normalizer"].get("statistics")
            problems += [f"normalizer {problem}" for problem in self.normalizer.statistics_problems(statistics)]
        return problems, names, states, optimizer_states, replay, statistics

    def _optimizer_states(self, groups: Any, tensors: dict[str, torch.Tensor], problems: list[str]) -> dict[str, dict]:
        """The optimizers' ``state_dict``s rebuilt from a checkpoint, each checked against its own."""
        states = {}
        for name, optimizer in self._optimizers().items():
            own = optimizer.state_dict()
            stored = groups.get(name) if isinstance(groups, dict) else None
            if not isinstance(stored, list) or [g.get("params") if isinstance(g, dict) else None for g in stored] != [
                    g["params"] for g in own["param_groups"]]:
                problems.append(f"optimizer {name} has param groups {stored!r}, not of this agent's networks")
                continue
            bad_settings = [f"{key}={group.get(key)!r}" for group, own_group in zip(stored, own["param_groups"])
                            for key, value in own_group.items()
                            if key not in ("params", *OPTIMIZER_EXECUTION) and not _same_kind(group.get(key), value)]
            if bad_settings or any(set(g) != set(o) for g, o in zip(stored, own["param_groups"])):
                problems.append(f"optimizer {name} has settings {bad_settings or [sorted(g) for g in stored]} that "
                                f"{type(optimizer).__name__} does not take")
                continue
            entries: dict[int, dict[str, torch.Tensor]] = {}
            for key, value in _prefixed(tensors, f"optimizers/{name}/").items():
                index, _, field = key.partition("/")
                entries.setdefault(int(index) if index.isdigit() else -1, {})[field] = value
            params = [p for group in optimizer.param_groups for p in group["params"]]
            if entries and sorted(entries) != list(range(len(params))):  # Adam keeps state for all or none
                problems.append(f"optimizer {name} has state for parameters {sorted(entries)}, not for all "
                                f"{len(params)} or none")
                continue
            for index, entry in entries.items():
                if set(entry) != ADAM_STATE:
                    problems.append(f"optimizer {name} state {index} holds {sorted(entry)}, not Adam's {sorted(ADAM_STATE)}")
                    continue
                for field, value in entry.items():
                    if value.dtype != params[index].dtype or (
                            value.shape != () if field == "step" else value.shape != params[index].shape):
                        problems.append(f"optimizer {name} state {index}/{field} is {value.dtype} of shape "
                                        f"{list(value.shape)}, for a {params[index].dtype} parameter of shape "
                                        f"{list(params[index].shape)}")
                    elif not torch.isfinite(value).all():
                        problems.append(f"optimizer {name} state {index}/{field} is not finite")
            # JSON made the betas a list; Adam reads them as a pair either way
            # in parameter order, as the optimizer made it (the tensors come back sorted by name)
            # how the step runs (fused kernel or not) is this agent's, not the file's: it follows the device
            states[name] = {"state": dict(sorted(entries.items())), "param_groups": [
                {**g, **({"betas": tuple(g["betas"])} if "betas" in g else {}),
                 **{key: own_group[key] for key in OPTIMIZER_EXECUTION if key in own_group}}
                for g, own_group in zip(stored, own["param_groups"])]}
        return states


MAX_UNVERIFIED_WIDTH = 4096
"""The widest hidden layer a checkpoint may name for a network it does not hold (a policy file's
critic, built afresh): no tensor in the file can confirm it, and ours are 512 wide."""


def _width_problems(config: AgentConfig, modules: Any, tensors: dict[str, torch.Tensor]) -> list[str]:
    """Hidden widths in ``config`` that the checkpoint's own weights contradict (or, for a network
    the file does not hold, that pass :data:`MAX_UNVERIFIED_WIDTH`), found without building anything."""
    held = modules if isinstance(modules, list) else []
    problems = []
    for network, field in (("actor", "actor_hidden"), ("critic", "critic_hidden"), ("twin_critic", "critic_hidden")):
        widths = list(getattr(config, field))
        if network in held:
            found = hidden_widths(_prefixed(tensors, f"modules/{network}/"))
            if found != widths:
                problems.append(f"config.{field} is {widths} but the file's {network} weights have hidden widths {found}")
        elif network != "twin_critic" and max(widths, default=0) > MAX_UNVERIFIED_WIDTH:
            problems.append(f"config.{field} is {widths}: wider than {MAX_UNVERIFIED_WIDTH} for a {network} the file "
                            "does not hold, so no tensor confirms it")
    return problems


def _generators_fit(record: dict, generator: torch.Generator) -> bool:
    """Whether a checkpoint's generator states are of ``generator``'s device type (a checkpoint
    from before the field was written: the CPU's)."""
    return record.get("generator_device", "cpu") == generator.device.type


def _check_header(record: dict, path: str | Path) -> None:
    if record.get("format") != CHECKPOINT_FORMAT:
        raise CheckpointError(f"{path} is not a spikerl agent checkpoint of format {CHECKPOINT_FORMAT} "
                              f"(found format {record.get('format')!r})")
    missing = sorted({"agent_class", "config", "observation_space", "action_space", "critic_observation_space",
                      "normalizer", "action_map", "modules", "optimizers", "rng", "counters", "replay"} - set(record))
    if missing:
        raise CheckpointError(f"{path} lacks {missing} in its record")


def _identity(coding_record: Any) -> Any:
    """A coding's record without the statistics an adaptive normalizer learns."""
    if isinstance(coding_record, dict):
        return {k: v for k, v in coding_record.items() if k != "statistics"}
    return coding_record


def _prefixed(tensors: dict[str, torch.Tensor], prefix: str) -> dict[str, torch.Tensor]:
    return {name[len(prefix):]: value for name, value in tensors.items() if name.startswith(prefix)}


def _same_kind(stored: Any, own: Any) -> bool:
    """Whether an optimizer setting read back from JSON has the type of the optimizer's own."""
    if isinstance(own, bool) or own is None:
        return stored is own or stored == own
    if isinstance(own, (int, float)):
        return isinstance(stored, (int, float)) and not isinstance(stored, bool) and math.isfinite(stored)
    if isinstance(own, (tuple, list)):
        return isinstance(stored, (tuple, list)) and len(stored) == len(own) and all(
            _same_kind(a, b) for a, b in zip(stored, own))
    return type(stored) is type(own)


def _count(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= 0


class HDDPG(ActorCriticAgent):
    """Hybrid DDPG: a spiking actor (encoder → SpikingMLP on ``config.backend`` → rate decoder)
    trained against a deep ANN critic (Neuro-Planner, Algorithm 2).

    ``HDDPG(observation_space, action_space, config=None, *, normalizer=None, action_map=None,
    critic_observation_space=None, **overrides)``: see :class:`ActorCriticAgent` for the
    arguments; every :class:`AgentConfig` field is a keyword override (``help(AgentConfig)``
    gives each one's meaning).
    """

    spiking = True

    def _make_actor(self, sizes: list[int]) -> torch.nn.Module:
        cfg = self.config
        return SpikingActor(sizes, cfg.neuron(), cfg.backend, cfg.time_steps, cfg.check_inputs, cfg.compile, cfg.encoder)


class DDPG(ActorCriticAgent):
    """Plain DDPG with an ANN actor of the same sizes ending in a sigmoid (the paper's baseline).

    Constructed as :class:`HDDPG` is, every :class:`AgentConfig` field a keyword override
    (``help(AgentConfig)``); the spiking actor's fields (T, the neuron's parameters, backend,
    compile) do not apply to its actor.
    """

    def _make_actor(self, sizes: list[int]) -> torch.nn.Module:
        return AnnActor(sizes)


AGENT_CLASSES: dict[str, type[ActorCriticAgent]] = {"HDDPG": HDDPG, "DDPG": DDPG}


def load_agent(path: str | Path, **overrides: Any) -> ActorCriticAgent:
    """Load a checkpoint of either agent class (read once), whichever it holds."""
    record, tensors = read_checkpoint(path)
    _check_header(record, path)
    kind = record["agent_class"]
    if kind not in AGENT_CLASSES:
        raise CheckpointError(f"{path} holds a {kind!r} agent; expected one of {sorted(AGENT_CLASSES)}")
    return AGENT_CLASSES[kind]._from_checkpoint(record, tensors, path, **overrides)
