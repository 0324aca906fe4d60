"""Named :class:`~spikerl.agents.config.AgentConfig` presets, by agent (``"hddpg"``, ``"ddpg"``).

AgentConfig's own defaults are Table I's, sized for the MAV task (3 × 512 units, learning rates
1e-5 / 1e-4): on a small control task they run at about 110 ms a step and learn slowly. The
``"small-task"`` preset is for tasks the size of gymnasium's Pendulum-v1: 2 × 256 units, learning
rates of 1e-3, 1 000 random steps first, constant exploration noise. Its spiking actor codes each
observation dimension with 10 Gaussian receptive fields, encodes them as regular (deterministic)
spikes rather than eq. 3's Bernoulli draws, and reads each action polarity from 5 output neurons:
with eq. 2's plain bipolar channels and one neuron per polarity, T = 5 Bernoulli encoding is too
noisy and 6-level rates too coarse to balance the pendulum, and with Bernoulli-encoded fields the
actor balances 0.23 rad off upright for want of resolution there (docs/benchmarks.md).
"""

from __future__ import annotations

_SMALL_TASK = {
    "actor_hidden": [256, 256],
    "critic_hidden": [256, 256],
    "actor_lr": 1e-3,
    "critic_lr": 1e-3,
    "gamma": 0.98,
    "tau": 0.005,
    "batch_size": 256,
    "noise_std": 0.1,
    "noise_std_final": 0.1,
    "noise_decay_steps": 1,
    "random_steps": 1000,
    "learning_starts": 1000,
    "log_interval": 1000,
}

PRESETS: dict[str, dict[str, dict]] = {
    "small-task": {
        "ddpg": _SMALL_TASK,
        "hddpg": {**_SMALL_TASK, "time_steps": 5, "backend": "stbp", "encoder": "regular", "observation_population": 10,
                  "action_population": 5},
    },
}
"""Preset name → agent name → the AgentConfig fields it sets (the rest keep their defaults)."""
