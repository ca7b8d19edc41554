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

TrafficPreset = Literal["paper", "dense"]
TRAFFIC_PRESETS: tuple[str, ...] = ("paper", "dense")
"""Initial traffic and inflow (:mod:`sumo_merge.traffic`): "paper" (paper III-B) or "dense" (the
authors' released code)."""

ActionVariant = Literal["paper", "authors"]
ACTION_VARIANTS: tuple[str, ...] = ("paper", "authors")
"""Samplers of the discrete actions: "paper" (paper III-E) or "authors" (their released code, with
its two defects; :func:`sumo_merge.driver_model.make_acceleration_sampler`)."""

HeadwayShape = Literal["paper", "authors"]
HEADWAY_SHAPES: tuple[str, ...] = ("paper", "authors")
"""Headway term of the reward between d_close and d_nom: "paper" (linear, paper III-G) or
"authors" (0, their released code)."""

SumoInterface = Literal["libsumo", "traci"]
SUMO_INTERFACES: tuple[str, ...] = ("libsumo", "traci")
"""How SUMO runs: "libsumo" (in the Python process) or "traci" (a SUMO process over a socket,
which can show ``sumo-gui``)."""
