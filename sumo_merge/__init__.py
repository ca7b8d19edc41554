"""sumo-merge: the highway on-ramp merge of Gurses et al. on Eclipse SUMO, as a Gymnasium env.

``import sumo_merge`` registers ``"SumoMerge-v0"``. This package never imports torch or agents.
"""

from importlib.metadata import PackageNotFoundError, version

from gymnasium.envs.registration import register, registry

from .config import DriverParams, RewardWeights, ScenarioConfig, load_profile, profile_names
from .driver_model import DriverAction
from .env import InitialState, SumoMergeEnv
from .fcd import export_trajectories, merge_events, plot_time_space, read_fcd
from .network import RoadEdges, RoadGeometry, ScenarioError, load_geometry
from .observation import OBSERVATION_NAMES
from .wrappers import BinnedObservation, DiscreteActions

ENV_ID = "SumoMerge-v0"

try:
    __version__ = version("sumo-merge")
except PackageNotFoundError:  # run from a source tree that was not installed
    __version__ = "0+unknown"

if ENV_ID not in registry:
    # Truncation comes from ScenarioConfig.max_episode_s inside the env, so a directly built
    # SumoMergeEnv and gymnasium.make agree; no TimeLimit wrapper on top.
    register(id=ENV_ID, entry_point="sumo_merge.env:SumoMergeEnv")

__all__ = [
    "ENV_ID",
    "OBSERVATION_NAMES",
    "BinnedObservation",
    "DiscreteActions",
    "DriverAction",
    "DriverParams",
    "InitialState",
    "RewardWeights",
    "RoadEdges",
    "RoadGeometry",
    "ScenarioConfig",
    "ScenarioError",
    "SumoMergeEnv",
    "export_trajectories",
    "load_geometry",
    "load_profile",
    "merge_events",
    "plot_time_space",
    "profile_names",
    "read_fcd",
]
