"""Bridges from spikerl to other reinforcement-learning libraries.

Each integration is a submodule that imports its library only when it is imported itself, so
``import spikerl`` (and ``import spikerl.integrations``) never needs an optional package:

- :mod:`spikerl.integrations.sb3` — spikerl's spiking actor as a Stable-Baselines3 TD3/DDPG
  policy (``pip install 'spikerl[sb3]'``).
"""

__all__: list[str] = []
