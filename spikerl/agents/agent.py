"""One DDPG-family actor-critic with two actors: HDDPG (spiking) and DDPG (ANN), Algorithm 2.

The update reads top to bottom like the paper's Algorithm 2: select an action with exploration
noise (eq. 8), store the transition, sample a minibatch, update the critic on the TD loss
(eq. 10), update the actor on −Q (eq. 11), soft-update both targets (eq. 12). TD3's twin critics,
target smoothing and delayed policy updates are options of the same update (``AgentConfig``).
"""

from __future__ import annotations

import copy
import time
from pathlib import Path
from typing import Any, Callable, Optional, Sequence

import gymnasium as gym
import numpy as np
import torch
from gymnasium.vector import AutoresetMode, SyncVectorEnv, VectorEnv
from tqdm.auto import tqdm

from spikerl.agents.checkpoint import atomic_save, check_architecture, load_checkpoint
from spikerl.agents.config import AgentConfig
from spikerl.agents.losses import (actor_loss, clipped_double_q, critic_loss, inverted_gradients, smoothed_rates,
                                  soft_update_, td_target)
from spikerl.agents.metrics import MetricsLogger
from spikerl.agents.networks import AnnActor, Critic, SpikingActor
from spikerl.agents.replay import ReplayBuffer
from spikerl.coding import ActionMap, BoxActionMap, BoxNormalizer, PopulationNormalizer
from spikerl.validation import check_int

CHECKPOINT_FORMAT = 1
# Where an env puts what only an asymmetric critic sees, in the info of every reset and step.
CRITIC_OBSERVATION_KEY = "critic_observation"
Callback = Callable[["ActorCriticAgent", dict], Optional[bool]]


def _box_spec(space: gym.spaces.Box) -> dict:
    return {"low": space.low.tolist(), "high": space.high.tolist(), "shape": list(space.shape), "dtype": str(space.dtype)}


def _box_from_spec(spec: dict) -> gym.spaces.Box:
    dtype = np.dtype(spec["dtype"])
    return gym.spaces.Box(np.array(spec["low"], dtype=dtype), np.array(spec["high"], dtype=dtype), tuple(spec["shape"]), dtype)


def _require_box(name: str, space: Any, who: str) -> gym.spaces.Box:
    if not isinstance(space, gym.spaces.Box):
        raise TypeError(f"{who} needs a gymnasium Box {name}, got {space!r}")
    return space


class ActorCriticAgent:
    """The shared implementation of :class:`HDDPG` and :class:`DDPG`; use those two.

    Args:
        observation_space: a gymnasium ``Box``; it must be bounded unless ``normalizer`` is given.
        action_space: a gymnasium ``Box``; bounded unless ``action_map`` is given.
        config: an :class:`AgentConfig` (Table I defaults); keyword ``overrides`` replace fields.
        normalizer: callable ``obs [B, ...] -> [B, C]`` states in [0, 1] with ``num_channels``;
            default: :class:`~spikerl.coding.BoxNormalizer` of the observation space.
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
        extra_dim = 0 if self.critic_normalizer is None else self.critic_normalizer.num_channels
        with torch.random.fork_rng(devices=[]):
            # nn.Linear initialises from the global RNG: seed it locally so that runs repeat
            # without touching the caller's random state.
            torch.manual_seed(cfg.seed)
            self.actor = self._make_actor(self.actor_sizes)
            self.critic = Critic(state_dim + extra_dim, rate_dim, cfg.critic_hidden)
            # drawn after the others, so that turning it on leaves their initialisation as it was
            self.twin_critic = Critic(state_dim + extra_dim, rate_dim, cfg.critic_hidden) if cfg.twin_critics else None
        self.actor_target = copy.deepcopy(self.actor)
        self.critic_target = copy.deepcopy(self.critic)
        self.twin_critic_target = copy.deepcopy(self.twin_critic)
        for target, _ in self._target_pairs():
            target.requires_grad_(False)
        self.actor_optimizer = torch.optim.Adam(self.actor.parameters(), lr=cfg.actor_lr)
        self.critic_optimizer = torch.optim.Adam([p for c in self._critics() for p in c.parameters()], lr=cfg.critic_lr)
        self.replay = ReplayBuffer(cfg.buffer_size, state_dim, rate_dim, extra_dim)
        self.generator = torch.Generator().manual_seed(cfg.seed)  # encoding, noise, exploration
        self.predict_generator = torch.Generator().manual_seed(cfg.seed + 1)  # predict() only
        self.rng = np.random.default_rng(cfg.seed)  # minibatches and episode seeds
        self.num_timesteps = 0
        self.num_updates = 0
        self.num_episodes = 0
        self.exploration_start = 0  # the step σ's schedule counts from (see restart_exploration)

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
        if self.config.observation_population:
            return PopulationNormalizer.from_space(space, self.config.observation_population)
        return BoxNormalizer.from_space(space)

    # ----------------------------------------------------------------- acting
    def _states(self, observations: np.ndarray) -> torch.Tensor:
        return self.normalizer(observations).to(torch.float32)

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
        noise = torch.randn(rates.shape, generator=generator) * self.noise_std
        # eq. 8
        return (rates + noise).clamp(0.0, 1.0)

    def _explore(self, states: torch.Tensor) -> torch.Tensor:
        """Rates to execute while training: random at first, then the policy with noise (eq. 8)."""
        if self.num_timesteps < self.config.random_steps:
            return torch.rand(states.shape[0], self.action_map.channels, generator=self.generator)
        with torch.no_grad():
            return self._with_noise(self.actor(states, self.generator), self.generator)

    def predict(
        self,
        observation: np.ndarray,
        deterministic: bool = True,
        generator: Optional[torch.Generator | Sequence[torch.Generator]] = None,
    ) -> tuple[np.ndarray, None]:
        """Actions for one observation or a batch, in Stable-Baselines3's form ``(action, None)``.

        ``deterministic=True`` omits the exploration noise κ; a spiking actor's Bernoulli
        encoder still draws from ``generator`` (default: the agent's own prediction generator),
        so pass a seeded generator for repeatable evaluation. A batch gives the same actions as
        its observations passed one at a time from the same generator; a sequence of one
        generator per row makes each row independent of the others in its batch (the noise of
        ``deterministic=False`` then comes from the first).
        """
        obs = np.asarray(observation, dtype=np.float64)
        single = obs.shape == self.observation_space.shape
        if not single and obs.shape[1:] != self.observation_space.shape:
            raise ValueError(
                f"observation must have shape {self.observation_space.shape} or (B, *{self.observation_space.shape}), got {obs.shape}"
            )
        batch = obs.reshape(1, *obs.shape) if single else obs
        generator = generator if generator is not None else self.predict_generator
        with torch.no_grad():
            rates = self.actor(self._states(batch), generator)
            if not deterministic:
                rates = self._with_noise(rates, generator[0] if isinstance(generator, Sequence) else generator)
            actions = self.action_map(rates).numpy().astype(self.action_space.dtype)
        return (actions[0] if single else actions), None

    # ----------------------------------------------------------------- learning
    def train_step(self) -> dict:
        """One gradient update of the critic(s) on a sampled minibatch; of the actor, then the soft
        update of the targets, on every ``policy_delay``-th call (every call by default)."""
        cfg = self.config
        update = self.num_updates + 1
        batch = self.replay.sample(cfg.batch_size, self.rng)
        critic_states = torch.cat((batch.states, batch.critic_extras), dim=1)
        with torch.no_grad():
            # eq. 10: the target spiking actor sees its own encoding of s′
            next_rates = self.actor_target(batch.next_states, self.generator)
            if cfg.target_noise_std > 0:
                next_rates = smoothed_rates(next_rates, cfg.target_noise_std, cfg.target_noise_clip, self.generator)
            next_critic_states = torch.cat((batch.next_states, batch.next_critic_extras), dim=1)
            next_q = self.critic_target(next_critic_states, next_rates)
            if self.twin_critic_target is not None:
                next_q = clipped_double_q(next_q, self.twin_critic_target(next_critic_states, next_rates))
            target = td_target(batch.rewards, batch.terminated, next_q, cfg.gamma)
        q = self.critic(critic_states, batch.rates)
        loss_critic = critic_loss(q, target)
        if self.twin_critic is not None:  # both critics fit the one shared target; the logged loss is their sum
            loss_critic = loss_critic + critic_loss(self.twin_critic(critic_states, batch.rates), target)
        self._check_loss("critic", loss_critic, update)
        self.critic_optimizer.zero_grad(set_to_none=True)
        loss_critic.backward()
        self.critic_optimizer.step()
        row = {"critic_loss": loss_critic.item(), "mean_q": q.mean().item()}

        if update % cfg.policy_delay == 0:
            rates = self.actor(batch.states, self.generator)
            if cfg.invert_gradients:
                rates = inverted_gradients(rates)
            loss_actor = actor_loss(self.critic(critic_states, rates))
            self._check_loss("actor", loss_actor, update)
            self.actor_optimizer.zero_grad(set_to_none=True)
            loss_actor.backward()
            self.actor_optimizer.step()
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
    ) -> "ActorCriticAgent":
        """Train for ``total_timesteps`` more environment transitions (Algorithm 2).

        ``env`` is a gymnasium env or vector env whose spaces match the agent's. A single env,
        or a vector env with ``autoreset_mode=DISABLED``, is reset by the agent with seeds from
        its own RNG, so a run stopped at an episode boundary and resumed from its checkpoint
        continues exactly as if it had never stopped; with the default next-step autoreset,
        the step that only resets a sub-env is never stored. Each call starts fresh episodes.

        ``callback(agent, info)`` runs after every environment step; returning ``False`` stops
        training. ``log_path`` receives JSON-lines metrics; ``checkpoint_path`` is rewritten
        atomically every ``checkpoint_every`` steps and at the end.
        """
        check_int("total_timesteps", total_timesteps)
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
        start_time = time.perf_counter()
        bar = tqdm(total=total_timesteps, disable=not progress_bar, desc=type(self).__name__, unit="step")
        try:
            while self.num_timesteps < end:
                if needs_reset.any():
                    observations, reset_infos = self._reset(envs, needs_reset, observations)
                    critic_extras[needs_reset] = self._critic_extras(reset_infos, n)[needs_reset]
                    episode_return[needs_reset], episode_length[needs_reset] = 0.0, 0
                    needs_reset[:] = False
                states = self._states(observations)
                rates = self._explore(states)
                actions = self.action_map(rates).numpy().astype(self.action_space.dtype)
                next_observations, rewards, terminated, truncated, infos = envs.step(actions)
                self._check_step(next_observations, rewards)
                stored = ~is_reset_step
                next_states = self._states(next_observations)
                next_critic_extras = self._critic_extras(infos, n)
                extras = () if self.critic_normalizer is None else (critic_extras[stored], next_critic_extras[stored])
                self.replay.add(
                    states[stored].numpy(), rates[stored].numpy(), rewards[stored],
                    next_states[stored].numpy(), terminated[stored].astype(np.float32), *extras,
                )
                done = (terminated | truncated) & stored
                episode_return[stored] += rewards[stored]
                episode_length[stored] += 1
                for i in np.flatnonzero(done):
                    self.num_episodes += 1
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
                bar.update(new)

                if self.num_timesteps >= cfg.learning_starts and len(self.replay) >= cfg.batch_size:
                    for _ in range(cfg.gradient_steps):
                        losses.append(self.train_step())
                if self.num_timesteps >= next_log:
                    logger.log(self._train_row(losses, states, start_time))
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
            envs = SyncVectorEnv([lambda: env], copy=True, autoreset_mode=AutoresetMode.DISABLED)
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

    def _train_row(self, losses: list[dict], states: torch.Tensor, start_time: float) -> dict:
        row: dict = {"kind": "train", "step": self.num_timesteps, "updates": self.num_updates,
                     "episodes": self.num_episodes, "noise_std": self.noise_std,
                     "wall_time": time.perf_counter() - start_time}
        for key in ("critic_loss", "actor_loss", "mean_q"):
            values = [loss[key] for loss in losses if key in loss]  # a delayed policy skips actor_loss
            if values:
                row[key] = float(np.mean(values))
        # a separate generator: logging must not change the training random stream
        row["spike_rates"] = self.actor.layer_rates(states, torch.Generator().manual_seed(self.num_timesteps))
        return row

    # ----------------------------------------------------------------- persistence
    def _modules(self) -> dict[str, torch.nn.Module]:
        modules = {"actor": self.actor, "actor_target": self.actor_target, "critic": self.critic, "critic_target": self.critic_target}
        if self.twin_critic is not None:
            modules |= {"twin_critic": self.twin_critic, "twin_critic_target": self.twin_critic_target}
        return modules

    def save(self, path: str | Path, include_replay_buffer: bool = True) -> Path:
        """Write the whole training state atomically (temp file + rename) to ``path``."""
        return self._save(path, self._modules(), include_replay_buffer)

    def save_policy(self, path: str | Path) -> Path:
        """Write only what acting needs (actor, config, spaces, codings, counters) atomically.

        A tenth of :meth:`save`'s size without the buffer, for shipping a trained policy. The
        loaded agent predicts exactly as this one; its critic and optimizers start afresh, so
        training it further begins with an untrained critic.
        """
        return self._save(path, {"actor": self.actor}, include_replay_buffer=False)

    def _save(self, path: str | Path, modules: dict[str, torch.nn.Module], include_replay_buffer: bool) -> Path:
        if path is None:
            raise ValueError("path must be a file path, got None")
        policy_only = "critic" not in modules
        for name, module in modules.items():
            for key, value in module.state_dict().items():
                if not torch.isfinite(value).all():
                    raise FloatingPointError(f"refusing to save: {name}.{key} is not finite")
        data = {
            "format": CHECKPOINT_FORMAT,
            "agent_class": type(self).__name__,
            "config": self.config.to_dict(),
            "observation_space": _box_spec(self.observation_space),
            "action_space": _box_spec(self.action_space),
            "critic_observation_space": None if self.critic_observation_space is None else _box_spec(self.critic_observation_space),
            "normalizer": self.normalizer,
            "action_map": self.action_map,
            "modules": {name: m.state_dict() for name, m in modules.items()},
            "optimizers": None if policy_only else {"actor": self.actor_optimizer.state_dict(),
                                                    "critic": self.critic_optimizer.state_dict()},
            "generator": self.generator.get_state(),
            "predict_generator": self.predict_generator.get_state(),
            "rng": self.rng.bit_generator.state,
            "counters": {"num_timesteps": self.num_timesteps, "num_updates": self.num_updates, "num_episodes": self.num_episodes,
                         "exploration_start": self.exploration_start},
            "replay": self.replay.state_dict() if include_replay_buffer else None,
        }
        return atomic_save(data, path)

    @classmethod
    def load(cls, path: str | Path, **overrides: Any) -> "ActorCriticAgent":
        """Rebuild an agent saved by :meth:`save`; ``overrides`` change config fields (e.g. backend).

        Fields that shape the trained policy (``AgentConfig.POLICY_FIELDS``: sizes, T, neuron
        parameters, codings) cannot be overridden.
        """
        return cls._from_checkpoint(load_checkpoint(path), path, **overrides)

    @classmethod
    def _from_checkpoint(cls, data: dict, path: str | Path, **overrides: Any) -> "ActorCriticAgent":
        if data.get("format") != CHECKPOINT_FORMAT:
            raise ValueError(f"{path} is not a spikerl agent checkpoint of format {CHECKPOINT_FORMAT} "
                             f"(found format {data.get('format')!r})")
        if data["agent_class"] != cls.__name__:
            raise ValueError(f"{path} holds a {data['agent_class']} agent, not {cls.__name__}; use {data['agent_class']}.load")
        fixed = sorted(set(overrides) & set(AgentConfig.POLICY_FIELDS))
        if fixed:
            raise ValueError(f"cannot override {fixed} when loading {path}: they shape the trained policy")
        config = AgentConfig.from_dict(data["config"])
        critic_space = data.get("critic_observation_space")  # absent from checkpoints before it existed
        agent = cls(
            _box_from_spec(data["observation_space"]), _box_from_spec(data["action_space"]), config.replace(**overrides),
            normalizer=data["normalizer"], action_map=data["action_map"],
            critic_observation_space=None if critic_space is None else _box_from_spec(critic_space),
        )
        agent._restore(data)
        return agent

    def load_parameters(self, path: str | Path) -> None:
        """Load a checkpoint's training state (a policy file: its actor) into this agent; architectures must match."""
        data = load_checkpoint(path)
        if data["agent_class"] != type(self).__name__:
            raise ValueError(f"{path} holds a {data['agent_class']} agent, not {type(self).__name__}")
        self._restore(data)

    def _restore(self, data: dict) -> None:
        modules = {name: m for name, m in self._modules().items() if name in data["modules"]}
        for name, module in modules.items():
            check_architecture(name, module, data["modules"][name])
        for name, module in modules.items():
            module.load_state_dict(data["modules"][name])
        if data["optimizers"] is None:  # a policy file (save_policy): the target starts as the actor
            self.actor_target.load_state_dict(self.actor.state_dict())
        else:
            self.actor_optimizer.load_state_dict(data["optimizers"]["actor"])
            self.critic_optimizer.load_state_dict(data["optimizers"]["critic"])
        self.generator.set_state(data["generator"])
        self.predict_generator.set_state(data["predict_generator"])
        self.rng.bit_generator.state = data["rng"]
        counters = data["counters"]
        self.num_timesteps, self.num_updates, self.num_episodes = (
            counters["num_timesteps"], counters["num_updates"], counters["num_episodes"])
        self.exploration_start = counters.get("exploration_start", 0)  # absent from checkpoints before it existed
        # a checkpoint saved without its buffer resumes with an empty one (and refills it)
        if data["replay"] is not None:
            self.replay.load_state_dict(data["replay"])


class HDDPG(ActorCriticAgent):
    """Hybrid DDPG: a spiking actor (encoder → SpikingMLP on ``config.backend`` → rate decoder)
    trained against a deep ANN critic (Neuro-Planner, Algorithm 2)."""

    spiking = True

    def _make_actor(self, sizes: list[int]) -> torch.nn.Module:
        cfg = self.config
        return SpikingActor(sizes, cfg.neuron(), cfg.backend, cfg.time_steps, cfg.check_inputs)


class DDPG(ActorCriticAgent):
    """Plain DDPG with an ANN actor of the same sizes ending in a sigmoid (the paper's baseline)."""

    def _make_actor(self, sizes: list[int]) -> torch.nn.Module:
        return AnnActor(sizes)


AGENT_CLASSES: dict[str, type[ActorCriticAgent]] = {"HDDPG": HDDPG, "DDPG": DDPG}


def load_agent(path: str | Path, **overrides: Any) -> ActorCriticAgent:
    """Load a checkpoint of either agent class (read once), whichever it holds."""
    data = load_checkpoint(path)
    kind = data.get("agent_class")
    if kind not in AGENT_CLASSES:
        raise ValueError(f"{path} holds a {kind!r} agent; expected one of {sorted(AGENT_CLASSES)}")
    return AGENT_CLASSES[kind]._from_checkpoint(data, path, **overrides)
