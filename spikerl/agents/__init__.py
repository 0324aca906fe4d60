"""Actor-critic agents: HDDPG (spiking actor + deep critic) and DDPG (ANN actor), one implementation."""

from spikerl.agents.agent import (AGENT_CLASSES, CRITIC_OBSERVATION_KEY, DDPG, HDDPG, ActorCriticAgent, ReproducibilityWarning,
                                  load_agent)
from spikerl.agents.callbacks import CheckpointCallback, EvalCallback, chain
from spikerl.agents.config import AgentConfig
from spikerl.agents.evaluation import EpisodeResults, evaluate_episodes, mean_return, run_episodes
from spikerl.agents.losses import (actor_loss, clipped_double_q, critic_loss, inverted_gradients, smoothed_rates,
                                  soft_update_, td_target)
from spikerl.agents.networks import AnnActor, Critic, SpikingActor
from spikerl.agents.replay import Batch, ReplayBuffer

__all__ = [
    "AGENT_CLASSES",
    "CRITIC_OBSERVATION_KEY",
    "ActorCriticAgent",
    "AgentConfig",
    "AnnActor",
    "Batch",
    "CheckpointCallback",
    "Critic",
    "DDPG",
    "EpisodeResults",
    "EvalCallback",
    "HDDPG",
    "ReplayBuffer",
    "ReproducibilityWarning",
    "SpikingActor",
    "actor_loss",
    "chain",
    "clipped_double_q",
    "critic_loss",
    "evaluate_episodes",
    "inverted_gradients",
    "load_agent",
    "mean_return",
    "run_episodes",
    "smoothed_rates",
    "soft_update_",
    "td_target",
]
