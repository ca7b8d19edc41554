"""Names shared by the package's modules and files: SUMO ids and the choice sets of the configs.

Each choice set is a ``Literal`` type (for annotations) and a tuple of its values (for validation
and command-line choices), written next to each other so that they cannot drift apart. This module
imports nothing, so every other module may use it.
"""

from __future__ import annotations

from typing import Literal

EGO_ID = "ego"
"""SUMO vehicle id of the ego."""
HIGHWAY_PREFIX = "hw."
"""SUMO vehicle ids of highway cars are this prefix plus a per-episode counter."""
EGO_TYPE = "ego"
"""SUMO vType id of the ego in the vehicle-type file."""
HIGHWAY_TYPE = "highway"
"""SUMO vType id of the highway cars in the vehicle-type file."""

LaneRole = Literal["ramp", "highway"]
LANE_ROLES: tuple[str, ...] = ("ramp", "highway")
"""What a lane of the road is: part of the on-ramp or of the highway."""

TrafficPreset = Literal["paper", "dense", "authors"]
TRAFFIC_PRESETS: tuple[str, ...] = ("paper", "dense", "authors")
"""Initial traffic and inflow (:mod:`sumo_merge.traffic`): "paper" (paper III-B), "dense" (the road
filled and fed at NGSIM headways, drawn afresh every episode) or "authors" (the authors' released
code exactly: a fixed column of positions, a car beside or behind the ego, the ego at 9 m/s)."""

TrafficLanes = Literal["rightmost", "all"]
TRAFFIC_LANES: tuple[str, ...] = ("rightmost", "all")
"""Which highway lanes the traffic preset fills and feeds: "rightmost" (the ego's lane, the paper's
one-lane highway) or "all" (a column of the preset on every highway lane, drawn per lane)."""

ActionVariant = Literal["paper", "authors"]
ACTION_VARIANTS: tuple[str, ...] = ("paper", "authors")
"""Shorthand of :class:`sumo_merge.DiscreteActions` for both its switches at once
(``action_sampler`` and ``action_scale``): "paper" (paper III-E) or "authors" (their released code)."""

# The scenario switches (fields of ScenarioConfig): each "paper" (the paper's text, the default) or
# "authors" (what the authors' released code ran). SumoMergeEnv's docstring tabulates them.

ActionSampler = Literal["paper", "authors"]
ACTION_SAMPLERS: tuple[str, ...] = ("paper", "authors")
"""Draws of the six discrete actions (:func:`sumo_merge.driver_model.make_acceleration_sampler`)."""

ActionScale = Literal["paper", "authors"]
ACTION_SCALES: tuple[str, ...] = ("paper", "authors")
"""Factor on a discrete action's acceleration: "paper" 1, "authors" a_max (their env's x4.5)."""

AccelClip = Literal["paper", "authors"]
ACCEL_CLIPS: tuple[str, ...] = ("paper", "authors")
"""The ego's acceleration: "paper" clipped to [-a_max, a_max], "authors" applied unclipped."""

HighwayDriver = Literal["paper", "authors"]
HIGHWAY_DRIVERS: tuple[str, ...] = ("paper", "authors")
"""Algorithm 1 of the highway cars: "paper" (paper III-F) or "authors" (their level-0 code)."""

MergeRule = Literal["paper", "authors"]
MERGE_RULES: tuple[str, ...] = ("paper", "authors")
"""When a merge request counts: "paper" (before the move, from the merge start) or "authors"
(after the move, past the merge start plus half a car length)."""

ObservationEncoding = Literal["paper", "authors"]
OBSERVATION_ENCODINGS: tuple[str, ...] = ("paper", "authors")
"""The ego's observation: "paper" (normalised, :mod:`sumo_merge.observation`) or "authors" (their
raw float16 layout)."""

HeadwayShape = Literal["paper", "authors"]
HEADWAY_SHAPES: tuple[str, ...] = ("paper", "authors")
"""Headway term of the reward between d_close and d_nom: "paper" (linear, paper III-G) or
"authors" (0, their released code)."""

ReferencePolicy = Literal["random", "merge", "gap_acceptance"]
REFERENCE_POLICIES: tuple[str, ...] = ("random", "merge", "gap_acceptance")
"""Policies without learning (:mod:`sumo_merge.policies`): uniformly random actions, always Merge,
and the scripted gap-acceptance driver."""

SumoInterface = Literal["libsumo", "traci"]
SUMO_INTERFACES: tuple[str, ...] = ("libsumo", "traci")
"""How SUMO runs: "libsumo" (in the Python process) or "traci" (a SUMO process over a socket,
which can show ``sumo-gui``)."""
