"""Actor-critic agents: HDDPG (spiking actor + deep critic) and DDPG (ANN actor), one implementation."""

from spikerl.agents.agent import DDPG, HDDPG, ActorCriticAgent
from spikerl.agents.config import AgentConfig
from spikerl.agents.losses import actor_loss, critic_loss, soft_update_, td_target
from spikerl.agents.networks import AnnActor, Critic, SpikingActor
from spikerl.agents.replay import Batch, ReplayBuffer

__all__ = [
    "ActorCriticAgent",
    "AgentConfig",
    "AnnActor",
    "Batch",
    "Critic",
    "DDPG",
    "HDDPG",
    "ReplayBuffer",
    "SpikingActor",
    "actor_loss",
    "critic_loss",
    "soft_update_",
    "td_target",
]
