"""sumo-merge: the highway on-ramp merge of Gurses et al. on Eclipse SUMO, as a Gymnasium env.

``import sumo_merge`` registers ``"SumoMerge-v0"``. This package never imports torch or agents.
The names that need libsumo, pandas or matplotlib (the env, the scripted policies, the FCD
tools) are imported on first use (:data:`LAZY_NAMES`), so that reading configs and a command
line's ``--help`` load none of them.
"""

from collections.abc import Mapping
from importlib import import_module
from importlib.metadata import PackageNotFoundError, version
from typing import TYPE_CHECKING, Any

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
from .episodes import EPISODE_COLUMNS, EpisodeSummary, MergeTracker, run_episode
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
from .validation import config_from_dict, config_to_dict
from .wrappers import BinnedObservation, DiscreteActions

if TYPE_CHECKING:
    from .env import InitialState, SumoMergeEnv
    from .fcd import export_trajectories, merge_events, plot_time_space, read_fcd
    from .policies import GapAcceptancePolicy, reference_policy, reference_rates

LAZY_NAMES: dict[str, str] = {
    "InitialState": "env",
    "SumoMergeEnv": "env",
    "export_trajectories": "fcd",
    "merge_events": "fcd",
    "plot_time_space": "fcd",
    "read_fcd": "fcd",
    "GapAcceptancePolicy": "policies",
    "reference_policy": "policies",
    "reference_rates": "policies",
}
"""Public names imported from their module on first use (the module they live in)."""


def __getattr__(name: str) -> Any:
    module = LAZY_NAMES.get(name)
    if module is None:
        raise AttributeError(f"module 'sumo_merge' has no attribute {name!r}")
    value = getattr(import_module(f".{module}", __name__), name)
    globals()[name] = value  # once imported, an ordinary attribute
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(LAZY_NAMES))


ENV_ID = "SumoMerge-v0"

try:
    __version__ = version("sumo-merge")
except PackageNotFoundError:  # run from a source tree that was not installed
    __version__ = "0+unknown"


def make_sumo_merge_env(
    config: ScenarioConfig | Mapping[str, Any] | None = None, render_mode: str | None = None
) -> "SumoMergeEnv":
    """The entry point of ``SumoMerge-v0``: a :class:`SumoMergeEnv` of ``config``, which may also
    be a table of :class:`ScenarioConfig` fields (:meth:`ScenarioConfig.from_dict`). That is
    what a spec becomes in JSON: ``EnvSpec.from_json(env.spec.to_json())`` makes the same env."""
    if isinstance(config, Mapping):
        config = ScenarioConfig.from_dict(config, source=f"{ENV_ID} config")
    return __getattr__("SumoMergeEnv")(config, render_mode=render_mode)


make_sumo_merge_env.metadata = {"render_modes": ["rgb_array", "human"]}  # type: ignore[attr-defined]
"""``SumoMergeEnv.metadata``'s render modes, read by ``gymnasium.make`` from its entry point
before the env module (and libsumo) is imported; a test keeps the two equal."""

if ENV_ID not in registry:
    # Truncation comes from ScenarioConfig.max_episode_s inside the env, so a directly built
    # SumoMergeEnv and gymnasium.make agree; no TimeLimit wrapper on top.
    register(id=ENV_ID, entry_point="sumo_merge:make_sumo_merge_env")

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
    "make_sumo_merge_env",
    "merge_events",
    "plot_time_space",
    "profile_names",
    "read_fcd",
    "reference_policy",
    "reference_rates",
    "run_episode",
    "scenario_profile_names",
]
