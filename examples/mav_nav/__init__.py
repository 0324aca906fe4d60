"""mav_nav: the paper's MAV 3D visual navigation task in pybullet, as a gymnasium environment.

    import gymnasium, mav_nav
    env = gymnasium.make("MAVNav-v0", world="train-4")

Worlds are JSON data (:mod:`mav_nav.worlds`); the vehicle and its PX4-style velocity controller
are in :mod:`mav_nav.vehicle`, the depth camera in :mod:`mav_nav.camera`, the state and its
eq. 2 normalization in :mod:`mav_nav.observation`, eq. 13 and the Fig. 6 judgment in
:mod:`mav_nav.reward`, many episodes at once in :mod:`mav_nav.batched`, and the scripted
baseline in :mod:`mav_nav.scripted`. The eq. 7 rate map is the library's
:class:`~spikerl.coding.NeuroPlannerVelocityMap`, re-exported here.
"""

import gymnasium
from spikerl.coding import NeuroPlannerVelocityMap

from mav_nav.batched import EpisodeOutcome, MAVNavBatch, evaluate_pairs, summarize
from mav_nav.camera import CameraConfig
from mav_nav.env import DEFAULT_MAX_STEPS, MAVNavEnv
from mav_nav.scripted import ScriptedPolicy, StraightLinePolicy
from mav_nav.vehicle import ControllerGains, Rates, VehicleParams
from mav_nav.worlds import Pair, World, WorldError, load_pairs, load_world, shipped_worlds

ENV_ID = "MAVNav-v0"

if ENV_ID not in gymnasium.registry:
    gymnasium.register(id=ENV_ID, entry_point="mav_nav.env:MAVNavEnv")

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
    "shipped_worlds",
    "summarize",
]
