"""The SUMO driving environment (paper §6.1): ``import hiril.env`` registers the gymnasium ids.

SUMO's Python modules (libsumo, traci) are imported only when a DriveEnv is constructed.
"""

from hiril.env.drive_env import DriveEnv, EnvConfig
from hiril.env.kinematics import VehicleModel
from hiril.env.registration import register_envs
from hiril.env.reward import RewardConfig
from hiril.env.scenario import ScenarioError, ScenarioSpec, load_scenario
from hiril.env.scene import EgoState, RoadInfo, Scene, VehicleState
from hiril.env.wrappers import ControlNoise

register_envs()

__all__ = ["ControlNoise", "DriveEnv", "EgoState", "EnvConfig", "RewardConfig", "RoadInfo", "Scene",
           "ScenarioError", "ScenarioSpec", "VehicleModel", "VehicleState", "load_scenario", "register_envs"]
