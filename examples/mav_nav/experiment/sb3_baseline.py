"""Stable-Baselines3's TD3 as a baseline agent of the MAV runs: ``agent: "sb3-td3"`` in a run spec.

The ANN baseline an RL user would pick: SB3's ``TD3`` with its ``MlpPolicy`` (a tanh actor on the
env's [-1, 1]-scaled action Box, twin critics on the raw observation), trained through the same
:func:`~mav_nav.experiment.training.train` (curriculum, task settings, checkpoints, resume,
``metrics.jsonl``) and flown through the same :func:`~mav_nav.experiment.training.evaluate` as
HDDPG and DDPG. :class:`SB3TD3` gives an SB3 model the few members those two functions use;
its checkpoints are data only (:mod:`spikerl.integrations.sb3_checkpoint`).

How the run spec's :class:`~spikerl.agents.AgentConfig` reads for SB3 (:func:`td3_arguments`):
``actor_hidden``/``critic_hidden`` size ``net_arch``'s ``pi``/``qf``; ``actor_lr`` and
``critic_lr`` must be equal, SB3's one ``learning_rate``; ``buffer_size``, ``batch_size``,
``tau``, ``gamma``, ``learning_starts`` (SB3's: uniform random actions before it),
``gradient_steps`` (per vector step), ``policy_delay`` and ``seed`` are SB3's arguments of the
same names; ``twin_critics`` gives ``n_critics`` 2 (else 1); ``target_noise_std`` and
``target_noise_clip`` are ``target_policy_noise`` and ``target_noise_clip``, and ``noise_std``
is the σ of SB3's Gaussian action noise, each in the units of the [-1, 1] action (σ = 0.3 is
0.3 × half the action range); the noise is constant, so ``noise_std_final`` must equal it, and
each vector env draws its own (``VectorizedActionNoise``). The spiking fields (T, backend,
neuron, codings) do not apply. A field SB3 cannot honour (two learning rates, a decaying noise,
inverted gradients, random steps, a privileged critic, a noise restart) is refused by name.

Stable-Baselines3 is an optional extra (``pip install -e '.[sb3]'``), imported only here.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any, Callable, Optional

import gymnasium as gym
import numpy as np

from spikerl.agents import AgentConfig
from spikerl.agents.config import resolve_device
from spikerl.agents.metrics import MetricsLogger

SB3_AGENT = "sb3-td3"
INSTALL_HINT = "the sb3-td3 baseline runs on Stable-Baselines3, an optional extra: pip install -e '.[sb3]'"


def _sb3() -> tuple[Any, Any]:
    """``stable_baselines3`` and :mod:`spikerl.integrations.sb3_checkpoint`, or a SystemExit saying how to install them."""
    try:
        import stable_baselines3
        from spikerl.integrations import sb3_checkpoint
    except ImportError:
        raise SystemExit(INSTALL_HINT) from None
    return stable_baselines3, sb3_checkpoint


def config_problems(config: AgentConfig) -> list[str]:
    """The fields of ``config`` that SB3's TD3 cannot honour, each with its value and why (a run
    spec of the agent also refuses a privileged critic and a noise restart)."""
    problems = []
    if config.actor_lr != config.critic_lr:
        problems.append(f"config.actor_lr and config.critic_lr must be equal (SB3's TD3 has one learning_rate), "
                        f"got {config.actor_lr} and {config.critic_lr}")
    if config.noise_std_final != config.noise_std:
        problems.append(f"config.noise_std_final must equal config.noise_std (SB3's action noise is constant), "
                        f"got {config.noise_std_final} and {config.noise_std}")
    if config.invert_gradients:
        problems.append("config.invert_gradients must be false (SB3's TD3 has no inverted gradients), got true")
    if config.random_steps:
        problems.append(f"config.random_steps must be 0 (SB3 acts at random before learning_starts instead), "
                        f"got {config.random_steps}")
    return problems


def td3_arguments(config: AgentConfig, num_envs: int, action_dims: int) -> dict[str, Any]:
    """The ``stable_baselines3.TD3`` arguments that ``config`` reads as (module docstring), for
    ``num_envs`` vector envs and an action of ``action_dims`` dimensions; a ValueError naming
    every field SB3 cannot honour."""
    from stable_baselines3.common.noise import NormalActionNoise, VectorizedActionNoise

    problems = config_problems(config)
    if problems:
        raise ValueError(f"{SB3_AGENT}: " + "; ".join(problems))
    noise = NormalActionNoise(np.zeros(action_dims), np.full(action_dims, config.noise_std))
    return {"learning_rate": config.actor_lr, "buffer_size": config.buffer_size, "learning_starts": config.learning_starts,
            "batch_size": config.batch_size, "tau": config.tau, "gamma": config.gamma, "train_freq": (1, "step"),
            "gradient_steps": config.gradient_steps, "policy_delay": config.policy_delay,
            "target_policy_noise": config.target_noise_std, "target_noise_clip": config.target_noise_clip,
            "action_noise": VectorizedActionNoise(noise, num_envs), "seed": config.seed,
            "device": str(resolve_device(config.device)),
            "policy_kwargs": {"net_arch": {"pi": list(config.actor_hidden), "qf": list(config.critic_hidden)},
                              "n_critics": 2 if config.twin_critics else 1}}


class SB3TD3:
    """An SB3 ``TD3`` model with the members the MAV training and evaluation use.

    Make one with :meth:`create` or :meth:`load`. :meth:`learn` trains on a gymnasium vector env
    of the task (its sub-envs run under SB3's ``DummyVecEnv``), calling ``callback(self, info)``
    after every vector step as the agents' ``learn`` does, and logs the agents' episode rows.
    """

    spiking = False

    def __init__(self, model: Any, config: AgentConfig):
        self.model, self.config = model, config
        self.num_episodes = int(model._episode_num)

    @classmethod
    def create(cls, observation_space: gym.spaces.Box, action_space: gym.spaces.Box, config: AgentConfig,
               num_envs: int) -> "SB3TD3":
        """A fresh TD3 with ``MlpPolicy`` on these spaces, for ``num_envs`` vector envs."""
        sb3, _ = _sb3()
        model = sb3.TD3("MlpPolicy", None, _init_setup_model=False, **td3_arguments(config, num_envs, action_space.shape[0]))
        model.observation_space, model.action_space, model.n_envs = observation_space, action_space, num_envs
        model._setup_model()  # seeds torch, numpy and random from config.seed, as TD3(env=...) does
        return cls(model, config)

    @classmethod
    def load(cls, path: str | Path, config: AgentConfig, device: str = "cpu", resume: bool = False) -> "SB3TD3":
        """The model of a checkpoint :meth:`save` wrote; ``resume`` also restores the global random
        states SB3 draws from, so that a resumed run draws as the stopped one would have."""
        _, checkpoint = _sb3()
        return cls(checkpoint.load_model(path, device=str(resolve_device(device)), restore_rng=resume), config)

    @property
    def action_space(self) -> gym.spaces.Box:
        """The env's action space, as the agents have it."""
        return self.model.action_space

    @property
    def num_timesteps(self) -> int:
        """Environment transitions trained on."""
        return int(self.model.num_timesteps)

    @property
    def num_updates(self) -> int:
        """Critic updates made (SB3's ``_n_updates``)."""
        return int(self.model._n_updates)

    def save(self, path: str | Path, include_replay_buffer: bool = True, metadata: Optional[dict] = None) -> Path:
        """Write the model's training state as a data-only checkpoint, atomically."""
        _, checkpoint = _sb3()
        self.model._episode_num = self.num_episodes  # SB3 does not count the episodes of a step it was stopped at
        return checkpoint.save_model(self.model, path, metadata=metadata, include_replay_buffer=include_replay_buffer)

    def predict(self, observations: np.ndarray, state: Any = None, episode_start: Optional[np.ndarray] = None,
                deterministic: bool = True, generator: Any = None) -> tuple[np.ndarray, Any]:
        """Actions for a batch of observations in SB3's form (``deterministic``: without the action
        noise; ``state`` comes back as given); ``generator`` is unused, as the ANN actor draws nothing."""
        return self.model.predict(observations, deterministic=deterministic)[0], state

    def learn(self, envs: gym.vector.SyncVectorEnv, total_timesteps: int,
              callback: Optional[Callable[["SB3TD3", dict], Optional[bool]]] = None,
              log_path: Optional[str | Path] = None, progress_bar: bool = False) -> "SB3TD3":
        """Train for up to ``total_timesteps`` more transitions on the sub-envs of ``envs``.

        The envs start fresh episodes, seeded from the seed and the steps trained so far, so a
        stage and a resume each draw their own pairs, repeatably. ``callback`` returning False
        stops training after that vector step.
        """
        from stable_baselines3.common.callbacks import BaseCallback
        from stable_baselines3.common.vec_env import DummyVecEnv

        vec_env = DummyVecEnv([lambda env=env: env for env in envs.envs])
        vec_env.seed(int(self.config.seed) * 1_000_003 + self.num_timesteps)
        self.model.set_env(vec_env)
        logger = MetricsLogger(log_path)
        returns, lengths = np.zeros(vec_env.num_envs), np.zeros(vec_env.num_envs, dtype=int)
        learner, started, next_log = self, time.perf_counter(), self.num_timesteps + self.config.log_interval

        class Hook(BaseCallback):
            def _on_step(self) -> bool:
                rewards, dones, infos = self.locals["rewards"], self.locals["dones"], self.locals["infos"]
                returns[:] += rewards
                lengths[:] += 1
                step = learner.num_timesteps - vec_env.num_envs  # the transitions before this vector step
                for i in np.flatnonzero(dones):
                    learner.num_episodes += 1
                    logger.log({"kind": "episode", "step": step + int(i) + 1, "episode": learner.num_episodes,
                                "return": float(returns[i]), "length": int(lengths[i]),
                                "terminated": not infos[i].get("TimeLimit.truncated", False),
                                "success": bool(infos[i]["is_success"])})
                    returns[i], lengths[i] = 0.0, 0
                nonlocal next_log
                if learner.num_timesteps >= next_log:
                    logger.log({"kind": "train", "step": learner.num_timesteps, "updates": learner.num_updates,
                                "episodes": learner.num_episodes, "wall_time": time.perf_counter() - started})
                    next_log += learner.config.log_interval
                return callback is None or callback(learner, {"step": learner.num_timesteps, "rewards": rewards,
                                                              "done": dones}) is not False

        try:
            self.model.learn(total_timesteps, callback=Hook(), reset_num_timesteps=False,
                             progress_bar=progress_bar)
        finally:
            logger.close()
        return self
