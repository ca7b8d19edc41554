"""sumo-merge: the highway on-ramp merge of Gurses et al. on Eclipse SUMO, as a Gymnasium env.

``import sumo_merge`` registers ``"SumoMerge-v0"``. This package never imports torch or agents.
"""

from importlib.metadata import PackageNotFoundError, version

from gymnasium.envs.registration import register, registry

from .config import (
    DriverParams,
    RewardWeights,
    ScenarioConfig,
    load_profile,
    profile_names,
    scenario_profile_names,
)
from .driver_model import DriverAction
from .env import InitialState, SumoMergeEnv
from .episodes import EPISODE_COLUMNS, EpisodeSummary, MergeTracker, run_episode
from .fcd import export_trajectories, merge_events, plot_time_space, read_fcd
from .names import (
    ACTION_VARIANTS,
    EGO_ID,
    HIGHWAY_PREFIX,
    REFERENCE_POLICIES,
    TRAFFIC_PRESETS,
    ActionVariant,
    ReferencePolicy,
    SumoInterface,
    TrafficPreset,
)
from .network import RoadEdges, RoadGeometry, ScenarioError, load_geometry
from .observation import OBSERVATION_NAMES, RAW_OBSERVATION_NAMES
from .policies import GapAcceptancePolicy, reference_policy, reference_rates
from .validation import config_from_dict, config_to_dict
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
    "ACTION_VARIANTS",
    "EGO_ID",
    "ENV_ID",
    "EPISODE_COLUMNS",
    "HIGHWAY_PREFIX",
    "OBSERVATION_NAMES",
    "RAW_OBSERVATION_NAMES",
    "REFERENCE_POLICIES",
    "TRAFFIC_PRESETS",
    "ActionVariant",
    "BinnedObservation",
    "DiscreteActions",
    "DriverAction",
    "DriverParams",
    "EpisodeSummary",
    "GapAcceptancePolicy",
    "InitialState",
    "MergeTracker",
    "ReferencePolicy",
    "RewardWeights",
    "RoadEdges",
    "RoadGeometry",
    "ScenarioConfig",
    "ScenarioError",
    "SumoInterface",
    "SumoMergeEnv",
    "TrafficPreset",
    "config_from_dict",
    "config_to_dict",
    "export_trajectories",
    "load_geometry",
    "load_profile",
    "merge_events",
    "plot_time_space",
    "profile_names",
    "read_fcd",
    "reference_policy",
    "reference_rates",
    "run_episode",
    "scenario_profile_names",
]
