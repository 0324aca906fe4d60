"""mav_nav: the paper's MAV 3D visual navigation task in pybullet, as a gymnasium environment.

    import gymnasium, mav_nav
    env = gymnasium.make("MAVNav-v0", world="train-4")

Worlds are JSON data (:mod:`mav_nav.sim.worlds`); the vehicle and its PX4-style velocity controller
are in :mod:`mav_nav.sim.vehicle`, the depth camera in :mod:`mav_nav.sim.camera`, the state and its
eq. 2 normalization in :mod:`mav_nav.task.observation`, the departures a run may add to the
paper's memoryless env (history, obstacle memory, a critic's view) in :mod:`mav_nav.task.pieces`, eq. 13 and the Fig. 6 judgment in
:mod:`mav_nav.task.reward`, many episodes at once in :mod:`mav_nav.task.batched`, and the scripted
baseline in :mod:`mav_nav.task.scripted`. The eq. 7 rate map is
:class:`~mav_nav.task.action_map.NeuroPlannerVelocityMap`.
"""

import gymnasium
from mav_nav.task.action_map import NeuroPlannerVelocityMap

from mav_nav.task.batched import EpisodeOutcome, MAVNavBatch, evaluate_pairs, summarize
from mav_nav.sim.camera import CameraConfig
from mav_nav.task.env import DEFAULT_MAX_STEPS, MAVNavEnv
from mav_nav.task.pieces import make_env
from mav_nav.task.scripted import ScriptedPolicy, StraightLinePolicy
from mav_nav.sim.vehicle import ControllerGains, Rates, VehicleParams
from mav_nav.sim.worlds import Pair, World, WorldError, load_pairs, load_world, shipped_worlds

ENV_ID = "MAVNav-v0"

if ENV_ID not in gymnasium.registry:
    gymnasium.register(id=ENV_ID, entry_point="mav_nav.task.env:MAVNavEnv")

__all__ = [
    "CameraConfig",
    "ControllerGains",
    "DEFAULT_MAX_STEPS",
    "ENV_ID",
    "EpisodeOutcome",
    "MAVNavBatch",
    "MAVNavEnv",
    "NeuroPlannerVelocityMap",
    "Pair",
    "Rates",
    "ScriptedPolicy",
    "StraightLinePolicy",
    "VehicleParams",
    "World",
    "WorldError",
    "evaluate_pairs",
    "load_pairs",
    "load_world",
    "make_env",
    "shipped_worlds",
    "summarize",
]
