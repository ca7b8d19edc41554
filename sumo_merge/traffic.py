"""Initial traffic and inflow of the traffic presets, drawn from an injected Generator.

A preset (``ScenarioConfig.traffic``) is resolved once, by :func:`traffic_layout`, into a
:class:`TrafficLayout`: an object that draws the ego's initial speed and the highway cars of a new
episode and, when the preset feeds the road, the speed and spacing of the cars that enter it. The
environment asks the layout and never tests the preset's name. A new preset is a new subclass,
``class MyTraffic(TrafficLayout, preset="mine")``, with its name added to
:data:`sumo_merge.names.TRAFFIC_PRESETS`.

The random draws happen in a fixed order (ego speed, highway cars, first entry gap; then, per
entering car, its speed and the next gap), so a seeded episode is a function of its seed (and,
for the "authors" preset, of ``ScenarioConfig.column_seed``).

A route file (``ScenarioConfig.route_file``) replaces a preset's highway cars and inflow by SUMO's
own demand: :func:`check_route_file` and the section "SUMO demand" at the end of this module.
"""

from __future__ import annotations

import math
import re
import xml.parsers.expat
from abc import ABC, abstractmethod
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import ClassVar, Self

import numpy as np

from .config import (
    AUTHORS_COLUMN_SEED,
    COLUMN_SEED_LIMIT,
    NGSIM_MEAN_HEADWAY_M,
    NGSIM_MEAN_SPEED_MPS,
    PAPER_HIGHWAY_CARS,
    ScenarioConfig,
)
from .drivers import SUMO_CAR_FOLLOW_MODELS, SUMO_LANE_CHANGE_MODELS
from .names import EGO_ID, HIGHWAY_PREFIX, TRAFFIC_PRESETS
from .network import RoadGeometry, ScenarioError, VehicleTypes, check_route_values
from .validation import check_int, check_real, fail

Cars = list[tuple[float, float]]
"""(x_m, speed_mps) of highway cars, front bumpers in metres from the road start."""

LAYOUTS: dict[str, type[TrafficLayout]] = {}
"""Preset name -> its layout class (filled by the subclasses' ``preset=`` keyword)."""


class TrafficLayout(ABC):
    """How a traffic preset starts an episode and feeds the road.

    Subclasses implement :meth:`highway_cars`; a preset with an inflow sets ``has_inflow`` and
    implements :meth:`entry_gap` and :meth:`entry_speed`. Speeds are clipped to the scenario's
    [v_min, v_max], passed in by the environment.
    """

    preset: ClassVar[str]
    """The ``ScenarioConfig.traffic`` name of the layout."""
    has_inflow: ClassVar[bool] = False
    """Whether cars enter the highway at 0 m during the episode."""
    inflow_after_move: ClassVar[bool] = False
    """Whether the next car enters once the rearmost one is an entry gap from the road start after
    this step's move (the authors' code) rather than before it."""

    def __init_subclass__(cls, *, preset: str | None = None, **kwargs: object) -> None:
        super().__init_subclass__(**kwargs)
        if preset is None:
            return
        if preset not in TRAFFIC_PRESETS:
            raise TypeError(
                f"{cls.__name__}: preset {preset!r} is not in TRAFFIC_PRESETS {list(TRAFFIC_PRESETS)}"
            )
        if preset in LAYOUTS:
            raise TypeError(f"{cls.__name__}: preset {preset!r} is {LAYOUTS[preset].__name__}'s")
        cls.preset = preset
        LAYOUTS[preset] = cls

    @classmethod
    def from_scenario(cls, scenario: ScenarioConfig) -> Self:
        """The layout with the scenario's settings (the class's own defaults for the rest)."""
        return cls()

    def initial_vehicles(
        self,
        rng: np.random.Generator,
        road_length_m: float,
        min_speed_mps: float,
        max_speed_mps: float,
    ) -> tuple[float, Cars]:
        """The ego's initial speed (:meth:`ego_speed`) and the highway cars of a new episode
        (rearmost first), drawn in this order."""
        ego = self.ego_speed(rng, min_speed_mps, max_speed_mps)
        return ego, self.highway_cars(rng, road_length_m, min_speed_mps, max_speed_mps)

    def initial_vehicles_by_lane(
        self,
        rng: np.random.Generator,
        road_length_m: float,
        min_speed_mps: float,
        max_speed_mps: float,
        lanes: int,
    ) -> tuple[float, list[Cars]]:
        """:meth:`initial_vehicles` on ``lanes`` highway lanes (``traffic_lanes = "all"``): the
        ego's speed, then each lane's cars drawn independently, rightmost lane first; with one
        lane the very draws of :meth:`initial_vehicles`."""
        ego = self.ego_speed(rng, min_speed_mps, max_speed_mps)
        cars = [
            self.highway_cars(rng, road_length_m, min_speed_mps, max_speed_mps)
            for _ in range(lanes)
        ]
        return ego, cars

    def ego_speed(
        self, rng: np.random.Generator, min_speed_mps: float, max_speed_mps: float
    ) -> float:
        """The ego's initial speed: the paper's draw (:func:`ego_speed`) unless a preset says
        otherwise."""
        return ego_speed(rng, min_speed_mps, max_speed_mps)

    @abstractmethod
    def highway_cars(
        self,
        rng: np.random.Generator,
        road_length_m: float,
        min_speed_mps: float,
        max_speed_mps: float,
    ) -> Cars:
        """(x, v) of the initial highway cars on a road of ``road_length_m``, rearmost first."""

    def entry_gap(self, rng: np.random.Generator) -> float:
        """Distance (m) the rearmost car must have from the road start before the next car enters
        there; ``inf`` (and no draw) for a preset without inflow."""
        return math.inf

    def entry_speed(
        self, rng: np.random.Generator, min_speed_mps: float, max_speed_mps: float
    ) -> float:
        """Speed of a car entering at 0 m (only called when ``has_inflow``)."""
        raise NotImplementedError(f"{type(self).__name__} has no inflow")


@dataclass(frozen=True)
class PaperTraffic(TrafficLayout, preset="paper"):
    """The paper's layout (III-B): car i (1-based) at spacing (i - 1) + N(headway, std), no inflow."""

    spacing_m: float = 50.0
    """Distance between the nominal positions of successive cars."""
    headway_mean_m: float = NGSIM_MEAN_HEADWAY_M
    """Mean of the random offset of every car (and so the first car's mean position)."""
    headway_std_m: float = 1.0
    speed_mean_mps: float = NGSIM_MEAN_SPEED_MPS
    speed_std_mps: float = 1.0
    n_cars: int = PAPER_HIGHWAY_CARS
    """Cars placed (those beyond the road end are dropped): ``ScenarioConfig.n_highway_cars``."""

    def __post_init__(self) -> None:
        check_real(self, "spacing_m", 0.0)
        check_real(self, "headway_mean_m")
        check_real(self, "speed_mean_mps")
        for name in ("headway_std_m", "speed_std_mps"):
            check_real(self, name, 0.0)
        check_int(self, "n_cars", 0)

    @classmethod
    def from_scenario(cls, scenario: ScenarioConfig) -> Self:
        return cls(n_cars=scenario.n_highway_cars)

    def highway_cars(
        self,
        rng: np.random.Generator,
        road_length_m: float,
        min_speed_mps: float,
        max_speed_mps: float,
    ) -> Cars:
        return paper_cars(rng, self.n_cars, road_length_m, min_speed_mps, max_speed_mps, self)


@dataclass(frozen=True)
class DenseTraffic(TrafficLayout, preset="dense"):
    """The authors' code: the road filled at NGSIM headways, then fed by an inflow at 0 m."""

    has_inflow: ClassVar[bool] = True

    gap_mean_m: float = NGSIM_MEAN_HEADWAY_M
    """Mean front-to-front distance of successive cars (initial layout and inflow)."""
    gap_std_m: float = 1.0
    gap_clip_m: float = 3.0
    """Gaps are clipped to gap_mean_m +/- this."""
    shift_max_m: float = 8.63
    """Each initial car is moved back by U[0, shift_max_m]."""
    speed_mean_mps: float = 9.0
    speed_std_mps: float = 1.0
    speed_low_mps: float = 6.0
    speed_high_mps: float = 12.0

    def __post_init__(self) -> None:
        check_real(self, "gap_mean_m", 0.0, low_open=True)
        # A positive smallest gap: the initial layout is finite and cars enter one at a time.
        check_real(self, "gap_clip_m", 0.0, self.gap_mean_m, high_open=True)
        for name in ("gap_std_m", "shift_max_m", "speed_std_mps"):
            check_real(self, name, 0.0)
        check_real(self, "speed_mean_mps")
        check_real(self, "speed_low_mps")
        check_real(self, "speed_high_mps")
        if self.speed_low_mps > self.speed_high_mps:
            fail(self, "speed_low_mps", f"at most speed_high_mps = {self.speed_high_mps}")

    def highway_cars(
        self,
        rng: np.random.Generator,
        road_length_m: float,
        min_speed_mps: float,
        max_speed_mps: float,
    ) -> Cars:
        return dense_cars(rng, road_length_m, min_speed_mps, max_speed_mps, self)

    def entry_gap(self, rng: np.random.Generator) -> float:
        return dense_gap(rng, self)

    def entry_speed(
        self, rng: np.random.Generator, min_speed_mps: float, max_speed_mps: float
    ) -> float:
        return dense_speed(rng, min_speed_mps, max_speed_mps, self)


@dataclass(frozen=True)
class AuthorsTraffic(DenseTraffic, preset="authors"):
    """The authors' released code exactly (their ``constants.py`` and ``init_cars``).

    A column of base positions starts at 0 m and continues at successive gaps N(23.28, 1) clipped
    to +-3 m while below the road end (12 positions on the 263 m road with probability ~0.98, else
    11). Their code draws this column once, when ``constants.py`` is imported, and every episode of
    the process reuses it; here it is the column of ``column_seed`` (:func:`authors_column`: the
    very column their import draws after ``np.random.seed(column_seed)``), shared by every env of
    the scenario as by every env of their process, or a new one every episode when ``column_seed``
    is None. Every episode then moves each car back by its own U[0, 8.63] m and
    draws its speed, N(9, 1) clipped to [6, 12] m/s, so the car of base position 0 always starts
    at -8.63..0 m, beside or behind the ego (a car before the road start is driven by the env
    until it reaches the road). The ego starts at exactly 9 m/s. Inflow as in "dense", but the
    rearmost car's position after the step's move is what is compared with the entry gap.
    """

    inflow_after_move: ClassVar[bool] = True

    column_seed: int | None = AUTHORS_COLUMN_SEED
    """Seed of the column of base positions (``ScenarioConfig.column_seed``); None: every episode."""
    ego_speed_mps: float = 9.0
    """The ego's initial speed (their ``agent_inital_speed = v_nomm = 9``), clipped to
    [v_min, v_max]."""

    def __post_init__(self) -> None:
        super().__post_init__()  # the gap and speed parameters, as "dense"
        check_int(self, "column_seed", 0, COLUMN_SEED_LIMIT - 1, allow_none=True)
        check_real(self, "ego_speed_mps")

    @classmethod
    def from_scenario(cls, scenario: ScenarioConfig) -> Self:
        return cls(column_seed=scenario.column_seed)

    def column(self, rng: np.random.Generator, road_length_m: float) -> tuple[float, ...]:
        """The base positions of this episode: the fixed column of ``column_seed``, or a new one
        drawn from ``rng`` when it is None."""
        if self.column_seed is None:
            return column_positions(rng, road_length_m, self)
        return authors_column(self.column_seed, road_length_m, self)

    def ego_speed(
        self, rng: np.random.Generator, min_speed_mps: float, max_speed_mps: float
    ) -> float:
        return float(min(max(self.ego_speed_mps, min_speed_mps), max_speed_mps))  # no draw

    def highway_cars(
        self,
        rng: np.random.Generator,
        road_length_m: float,
        min_speed_mps: float,
        max_speed_mps: float,
    ) -> Cars:
        cars = []
        for base in self.column(rng, road_length_m):  # per car: its shift, then its speed
            x = base - float(rng.uniform(0.0, self.shift_max_m))
            cars.append((x, dense_speed(rng, min_speed_mps, max_speed_mps, self)))
        return cars


PAPER = PaperTraffic()
DENSE = DenseTraffic()
AUTHORS = AuthorsTraffic()


def traffic_layout(scenario: ScenarioConfig) -> TrafficLayout:
    """The layout of ``scenario.traffic``, with the scenario's settings."""
    return LAYOUTS[scenario.traffic].from_scenario(scenario)


def ego_speed(rng: np.random.Generator, min_speed_mps: float, max_speed_mps: float) -> float:
    """The ego's initial speed: N(9.01, 1) m/s clipped to [v_min, v_max]."""
    v = rng.normal(PAPER.speed_mean_mps, PAPER.speed_std_mps)
    return float(min(max(v, min_speed_mps), max_speed_mps))


def paper_cars(
    rng: np.random.Generator,
    n_cars: int,
    road_length_m: float,
    min_speed_mps: float,
    max_speed_mps: float,
    p: PaperTraffic = PAPER,
) -> Cars:
    """(x, v) of the highway cars, rearmost first; cars placed off the road are dropped."""
    offsets = rng.normal(p.headway_mean_m, p.headway_std_m, size=n_cars)
    speeds = np.clip(
        rng.normal(p.speed_mean_mps, p.speed_std_mps, size=n_cars), min_speed_mps, max_speed_mps
    )
    xs = p.spacing_m * np.arange(n_cars) + offsets
    return [
        (float(x), float(v)) for x, v in zip(xs, speeds, strict=True) if 0.0 <= x < road_length_m
    ]


def dense_gap(rng: np.random.Generator | np.random.RandomState, d: DenseTraffic = DENSE) -> float:
    """A front-to-front gap: N(23.28, 1) m clipped to +/- 3 m."""
    g = rng.normal(d.gap_mean_m, d.gap_std_m)
    return float(min(max(g, d.gap_mean_m - d.gap_clip_m), d.gap_mean_m + d.gap_clip_m))


def dense_speed(
    rng: np.random.Generator, min_speed_mps: float, max_speed_mps: float, d: DenseTraffic = DENSE
) -> float:
    """A speed: N(9, 1) m/s clipped to [6, 12] m/s, then to [v_min, v_max]."""
    v = min(max(rng.normal(d.speed_mean_mps, d.speed_std_mps), d.speed_low_mps), d.speed_high_mps)
    return float(min(max(v, min_speed_mps), max_speed_mps))


def dense_cars(
    rng: np.random.Generator,
    road_length_m: float,
    min_speed_mps: float,
    max_speed_mps: float,
    d: DenseTraffic = DENSE,
) -> Cars:
    """(x, v) of the initial dense traffic over the whole road, rearmost first."""
    positions = []
    x = dense_gap(rng, d)
    while x < road_length_m:
        positions.append(x)
        x += dense_gap(rng, d)
    shifts = rng.uniform(-d.shift_max_m, 0.0, size=len(positions))
    cars = []
    for x0, shift in zip(positions, shifts, strict=True):
        x = x0 + float(shift)
        if x >= 0.0:
            cars.append((x, dense_speed(rng, min_speed_mps, max_speed_mps, d)))
    return cars


def column_positions(
    rng: np.random.Generator | np.random.RandomState, road_length_m: float, d: DenseTraffic = DENSE
) -> tuple[float, ...]:
    """The authors' column of base positions: 0 m, then successive gaps of :func:`dense_gap`
    while below ``road_length_m``."""
    positions = []
    x = 0.0
    while x < road_length_m:
        positions.append(x)
        x += dense_gap(rng, d)
    return tuple(positions)


@lru_cache(maxsize=64)
def authors_column(seed: int, road_length_m: float, d: DenseTraffic = DENSE) -> tuple[float, ...]:
    """The fixed column of ``seed``, drawn once per seed and road: exactly the column the
    authors' ``constants.py`` draws at import after ``np.random.seed(seed)`` (numpy's legacy
    generator, ``RandomState(seed)``, whose normals their global ``np.random.normal`` returns)."""
    return column_positions(np.random.RandomState(seed), road_length_m, d)


# ------------------------------------------------------------------------------ SUMO demand
# A route file (.rou.xml) of flow, vehicle and trip elements on the highway replaces the traffic
# preset's highway cars and inflow: SUMO inserts its vehicles itself, with its own departPos,
# departSpeed, departLane and flow rates (vehsPerHour, period, probability, number), from its own
# random stream, which the env seeds anew every episode: SumoBackend.restart with --seed the
# first draw of the episode from np_random, so the same reset seed gives the same episode (and
# FCD bytes), whatever episodes ran before, and another seed other traffic. Each vehicle is driven per sumo_driver_fraction, as the preset's cars are: by
# SUMO's models, or by Algorithm 1 from the step after it departs (speed mode 0 and lane change
# mode 0 set as it departs). The preset ("paper") then only draws the ego's start.


DEPART_POS_WORDS = ("random", "free", "random_free", "base", "last", "stop", "splitFront")
"""SUMO's ``departPos`` keywords."""
DEPART_SPEED_WORDS = ("random", "max", "desired", "speedLimit", "last", "avg")
"""SUMO's ``departSpeed`` keywords."""
FLOW_RATES = ("vehsPerHour", "period", "probability")
"""A flow's rate attributes: SUMO takes one of them (or ``number`` over ``begin``..``end``)."""
SUMO_DEFAULT_LENGTH_M = 5.0
"""Length of a vType that gives none and no ``vClass`` (SUMO's passenger car)."""
DEMAND_ELEMENTS = ("vehicle", "flow", "trip")
"""The elements that put cars on the road."""
_CHILDREN: dict[str, tuple[str, ...]] = {
    "routes": ("vType", "vTypeDistribution", "route", *DEMAND_ELEMENTS),
    "vType": ("param",),
    "vTypeDistribution": ("vType",),
    "route": ("param",),
    **dict.fromkeys(DEMAND_ELEMENTS, ("route", "param")),
}
"""Where each element of a route file may be (a ``carFollowing-*`` model: in a vType)."""


def _vtype_lengths(vtype_file: Path) -> tuple[dict[str, float | None], set[str]]:
    """The vTypes of the vehicle-type file (id -> length, None for SUMO's default) and its
    vTypeDistribution ids (the file is checked already, by :func:`load_vehicle_types`)."""
    lengths: dict[str, float | None] = {}
    distributions: set[str] = set()
    parser = xml.parsers.expat.ParserCreate()

    def start(tag: str, attrs: dict[str, str]) -> None:
        if tag == "vType" and "id" in attrs:
            lengths[attrs["id"]] = _type_length(attrs)
        elif tag == "vTypeDistribution" and "id" in attrs:
            distributions.add(attrs["id"])

    parser.StartElementHandler = start
    with open(vtype_file, "rb") as f:
        parser.ParseFile(f)
    return lengths, distributions


def _type_length(attrs: dict[str, str]) -> float | None:
    """A vType's length: its ``length``, SUMO's default 5 m without one (and without a vClass,
    or vClass passenger), or None: a vClass's own default length, which is not read here."""
    if "length" in attrs:
        return float(attrs["length"])  # a positive number: check_route_values / check_vtype_file
    return SUMO_DEFAULT_LENGTH_M if attrs.get("vClass", "passenger") == "passenger" else None


def _seconds(text: str | None, low: float = 0.0) -> float | None:
    """A time in seconds >= ``low``, or None if ``text`` is none."""
    try:
        value = float(text) if text is not None else math.nan
    except ValueError:
        return None
    return value if math.isfinite(value) and value >= low else None


class _RouteFileCheck:
    """One pass of expat over a route file: each problem a :class:`ScenarioError` naming the
    file, the element (tag, id, line) and what was expected (:func:`check_route_file`)."""

    def __init__(self, path: Path, geometry: RoadGeometry, vehicle_types: VehicleTypes) -> None:
        self.path = path
        self.geometry = geometry
        self.vehicle_types = vehicle_types
        self.highway = geometry.highway_edges or (
            geometry.edges.approach,
            geometry.edges.merge,
            geometry.edges.exit,
        )
        self.type_lengths, distributions = _vtype_lengths(vehicle_types.vtype_file)
        self.vtype_file_types = set(self.type_lengths) | distributions
        self.distributions = distributions
        self.routes: dict[str, tuple[str, ...]] = {}
        self.cars: set[str] = set()
        self.open: list[tuple[str, dict[str, str], str]] = []
        """The open elements: (tag, attributes, label)."""
        self.embedded_route: tuple[str, ...] | None = None
        self.distribution_members: list[str] = []
        self.parser = xml.parsers.expat.ParserCreate()
        self.parser.StartElementHandler = self.start
        self.parser.EndElementHandler = self.end

    def run(self) -> None:
        with open(self.path, "rb") as f:
            self.parser.ParseFile(f)  # malformed XML: check_route_values has refused it
        if not self.cars:
            raise ScenarioError(
                f"{self.path}: <routes>: no vehicle, flow or trip: expected the highway's demand"
            )

    # -------------------------------------------------------------------- helpers
    def fail(self, label: str, problem: str) -> ScenarioError:
        return ScenarioError(f"{self.path}: {label}: {problem}")

    def label(self, tag: str, attrs: dict[str, str]) -> str:
        line = self.parser.CurrentLineNumber
        ident = attrs.get("id")
        return f"{tag} {ident!r} (line {line})" if ident is not None else f"<{tag}> (line {line})"

    def highway_text(self) -> str:
        return f"[{', '.join(repr(e) for e in self.highway)}] of {self.geometry.net_file}"

    def check_edges(self, label: str, name: str, edges: tuple[str, ...]) -> tuple[str, ...]:
        """A route's edges: consecutive edges of the highway path, to the road end."""
        for edge in edges:
            if edge not in self.highway:
                raise self.fail(
                    label,
                    f"{name}: edge {edge!r} is not on the highway: expected edges of the "
                    f"highway path {self.highway_text()}",
                )
        first = self.highway.index(edges[0]) if edges else 0
        if not edges or edges != self.highway[first:]:
            raise self.fail(
                label,
                f"{name} = {' '.join(edges)!r}: expected consecutive edges of the highway path "
                f"{self.highway_text()} to its end {self.highway[-1]!r} (the env's cars leave "
                "the road there)",
            )
        return edges

    def lanes_of(self, edge: str) -> int:
        return sum(1 for lane in self.geometry.lane_roles if lane.rpartition("_")[0] == edge)

    def highway_segment(self, edge: str):
        return next(seg for seg in self.geometry.highway if seg.edge_id == edge)

    # -------------------------------------------------------------------- elements
    def start(self, tag: str, attrs: dict[str, str]) -> None:
        label = self.label(tag, attrs)
        parent = self.open[-1][0] if self.open else None
        if parent is None:
            if tag != "routes":
                raise self.fail(label, "expected the root <routes> of a SUMO route file")
        elif tag.startswith("carFollowing-"):
            if parent != "vType":
                raise self.fail(label, f"not expected in <{parent}>: a model belongs in a <vType>")
        elif tag not in _CHILDREN.get(parent, ()):
            inside = ", ".join(f"<{t}>" for t in _CHILDREN.get(parent, ())) or "nothing"
            raise self.fail(label, f"not expected in <{parent}>: expected {inside}")
        if tag == "param" and attrs.get("key") == "episode":
            raise self.fail(label, "key 'episode' is the env's (each car's episode in the FCD)")
        if tag == "vType":
            self.vtype(label, attrs, in_distribution=parent == "vTypeDistribution")
        elif tag == "vTypeDistribution":
            self.distribution_members = []
            distribution = self.new_type(label, attrs)
            self.distributions.add(distribution)
            self.vtype_file_types.add(distribution)
        elif tag == "route":
            if "edges" not in attrs:
                raise self.fail(label, "expected edges")
            edges = self.check_edges(label, "edges", tuple(attrs["edges"].split()))
            if parent == "routes":
                if "id" not in attrs:
                    raise self.fail(label, "expected an id")
                self.routes[attrs["id"]] = edges
            else:
                self.embedded_route = edges
        elif tag in DEMAND_ELEMENTS:
            self.embedded_route = None
            self.car(label, tag, attrs)
        self.open.append((tag, attrs, label))

    def end(self, tag: str) -> None:
        _, attrs, label = self.open.pop()
        if tag in DEMAND_ELEMENTS:
            self.car_route(label, tag, attrs)
        elif tag == "vTypeDistribution":
            members = self.distribution_members + attrs.get("vTypes", "").split()
            if not members:
                raise self.fail(label, "expected vTypes or <vType> elements in it")
            for member in members:
                self.used_type(label, "vTypes", member)

    def new_type(self, label: str, attrs: dict[str, str]) -> str:
        type_id = attrs.get("id")
        if not type_id:
            raise self.fail(label, "expected an id")
        if type_id in self.vtype_file_types:
            raise self.fail(
                label,
                f"id {type_id!r} is a vType of {self.vehicle_types.vtype_file} already: "
                "expected a new id (or use that one)",
            )
        return type_id

    def vtype(self, label: str, attrs: dict[str, str], in_distribution: bool) -> None:
        type_id = self.new_type(label, attrs)
        for what, value, choices in (
            ("carFollowModel", attrs.get("carFollowModel"), SUMO_CAR_FOLLOW_MODELS),
            ("laneChangeModel", attrs.get("laneChangeModel"), SUMO_LANE_CHANGE_MODELS),
        ):
            if value is not None and value not in choices:
                raise self.fail(
                    label, f"{what} = {value!r}: expected one of {list(choices)} (SUMO's names)"
                )
        self.type_lengths[type_id] = _type_length(attrs)
        self.vtype_file_types.add(type_id)
        if in_distribution:
            self.distribution_members.append(type_id)

    def used_type(self, label: str, what: str, type_id: str) -> None:
        """A type a car or distribution uses: known, not the ego's, of the highway cars' length."""
        types = self.vehicle_types
        if type_id == types.ego_type:
            raise self.fail(
                label,
                f"{what} = {type_id!r} is the ego's vType: expected a highway car's, such as "
                f"{types.highway_type!r}",
            )
        if type_id not in self.vtype_file_types:
            raise self.fail(
                label,
                f"{what} = {type_id!r}: unknown vType: expected one of "
                f"{sorted(self.vtype_file_types - {types.ego_type})} (of "
                f"{types.vtype_file} or of this file, defined before it)",
            )
        if type_id in self.distributions:
            return  # its members were checked where it was defined
        length = self.type_lengths.get(type_id)
        if length != types.highway_length_m:
            got = "a vClass default" if length is None else f"{length:g} m"
            raise self.fail(
                label,
                f"{what} = {type_id!r} has length {got}: expected {types.highway_length_m:g} m, "
                f"the length of vType {types.highway_type!r} of {types.vtype_file} (the env "
                "measures every highway car's gap with it)",
            )

    def car(self, label: str, tag: str, attrs: dict[str, str]) -> None:
        """A vehicle, flow or trip's own attributes (its route: :meth:`car_route`)."""
        vid = attrs.get("id")
        if not vid:
            raise self.fail(label, "expected an id")
        if vid == EGO_ID:
            raise self.fail(
                label, f"id {EGO_ID!r} is the ego's: expected another id (the env adds the ego)"
            )
        if not vid.startswith(HIGHWAY_PREFIX):
            raise self.fail(
                label,
                f"id {vid!r}: expected an id starting with {HIGHWAY_PREFIX!r}, the env's highway "
                "cars' (their role in the FCD file)",
            )
        if vid in self.cars:
            raise self.fail(label, f"id {vid!r} is taken by an element before it")
        self.cars.add(vid)
        if "type" not in attrs:
            raise self.fail(
                label,
                f"expected a type (SUMO's default vType is no highway car's): such as "
                f"{self.vehicle_types.highway_type!r}",
            )
        self.used_type(label, "type", attrs["type"])
        if tag == "flow":
            self.flow(label, attrs)
        elif _seconds(attrs.get("depart")) is None:
            raise self.fail(
                label, f"depart = {attrs.get('depart')!r}: expected a time in seconds >= 0"
            )
        speed = attrs.get("departSpeed")
        if speed is not None and speed not in DEPART_SPEED_WORDS and _seconds(speed) is None:
            raise self.fail(
                label,
                f"departSpeed = {speed!r}: expected a speed in m/s >= 0 or one of "
                f"{list(DEPART_SPEED_WORDS)}",
            )

    def flow(self, label: str, attrs: dict[str, str]) -> None:
        rates = [name for name in FLOW_RATES if name in attrs]
        if len(rates) > 1:
            raise self.fail(label, f"{' and '.join(rates)}: expected one of {list(FLOW_RATES)}")
        begin = _seconds(attrs.get("begin", "0"))
        if begin is None:
            raise self.fail(label, f"begin = {attrs['begin']!r}: expected a time in seconds >= 0")
        if "end" in attrs and _seconds(attrs["end"], begin) is None:
            raise self.fail(label, f"end = {attrs['end']!r}: expected a time >= begin {begin:g} s")
        if "number" in attrs:
            number = attrs["number"]
            if not number.isdigit() or int(number) < 1:
                raise self.fail(label, f"number = {number!r}: expected an integer >= 1")
        if not rates:
            if "number" not in attrs or "end" not in attrs:
                raise self.fail(
                    label,
                    f"no rate: expected one of {list(FLOW_RATES)}, or number with end (a flow "
                    "without an end is fine: each episode restarts the demand)",
                )
            return
        rate, value = rates[0], attrs[rates[0]]
        number = _seconds(value)
        if rate == "period" and (m := re.fullmatch(r"exp\((.*)\)", value)):
            number = _seconds(m.group(1))
        good = number is not None and number > 0 and (rate != "probability" or number <= 1)
        if not good:
            expected = {
                "vehsPerHour": "cars per hour > 0",
                "period": "seconds > 0, or exp(rate) with rate > 0",
                "probability": "a probability per second in (0, 1]",
            }[rate]
            raise self.fail(label, f"{rate} = {value!r}: expected {expected}")

    def car_route(self, label: str, tag: str, attrs: dict[str, str]) -> None:
        """A car's route (attribute, embedded, or from/to) and its departure on it."""
        if self.embedded_route is not None:
            edges = self.embedded_route
        elif "route" in attrs:
            if attrs["route"] not in self.routes:
                raise self.fail(
                    label,
                    f"route = {attrs['route']!r}: no <route> of that id before it: expected "
                    f"one of {sorted(self.routes)}",
                )
            edges = self.routes[attrs["route"]]
        elif tag != "vehicle" and "from" in attrs and "to" in attrs:
            for name in ("from", "to"):
                if attrs[name] not in self.highway:
                    raise self.fail(
                        label,
                        f"{name}: edge {attrs[name]!r} is not on the highway: expected edges of "
                        f"the highway path {self.highway_text()}",
                    )
            first = self.highway.index(attrs["from"])
            if attrs["to"] != self.highway[-1]:
                raise self.fail(
                    label,
                    f"to = {attrs['to']!r}: expected the highway's last edge "
                    f"{self.highway[-1]!r} (the env's cars leave the road there)",
                )
            edges = self.highway[first:]
            for via in attrs.get("via", "").split():
                if via not in edges:
                    raise self.fail(
                        label,
                        f"via: edge {via!r} is not on the highway from {attrs['from']!r}: "
                        f"expected edges of the highway path {self.highway_text()}",
                    )
        else:
            how = "a route (attribute or <route> in it)"
            raise self.fail(
                label, f"expected {how}" + ("" if tag == "vehicle" else ", or from and to")
            )
        self.departure(label, attrs, edges[0])

    def departure(self, label: str, attrs: dict[str, str], edge: str) -> None:
        """``departLane`` and ``departPos`` on the edge the car departs from."""
        seg = self.highway_segment(edge)
        lanes = self.lanes_of(edge)
        lane = attrs.get("departLane")
        expected = (
            f"expected {seg.lane_index}: lane {seg.lane_index} of edge {edge!r} is the highway "
            "lane the env's highway cars drive on"
        )
        if lane is None or lane == "first":
            if seg.lane_index != 0:
                raise self.fail(
                    label,
                    f"departLane = {lane or 'first (SUMO default)'!r}: lane 0 of edge {edge!r} is "
                    f"the {self.geometry.lane_roles.get(f'{edge}_0', 'ramp')}; {expected}",
                )
        elif not lane.isdigit():
            raise self.fail(label, f"departLane = {lane!r}: {expected}")
        elif int(lane) >= lanes:
            raise self.fail(
                label,
                f"departLane = {lane!r}: edge {edge!r} has lanes 0 to {lanes - 1}; {expected}",
            )
        elif int(lane) != seg.lane_index:
            role = self.geometry.lane_roles.get(f"{edge}_{lane}", "highway")
            raise self.fail(
                label, f"departLane = {lane!r}: lane {lane} is the {role}'s; {expected}"
            )
        pos = attrs.get("departPos")
        length = seg.end_m - seg.start_m
        if pos is not None and pos not in DEPART_POS_WORDS:
            try:
                value = float(pos)
            except ValueError:
                value = math.nan
            if not -length <= value <= length:
                raise self.fail(
                    label,
                    f"departPos = {pos!r}: expected a position in metres on edge {edge!r} "
                    f"(-{length:g} to {length:g}, negative from its end) or one of "
                    f"{list(DEPART_POS_WORDS)}",
                )


def check_route_file(
    route_file: str | Path, geometry: RoadGeometry, vehicle_types: VehicleTypes
) -> Path:
    """The route file as a path, after checking, before SUMO starts, that the env can drive its
    demand on this road: each problem a :class:`~sumo_merge.network.ScenarioError` naming the
    file, the element (tag, id, line) and what was expected.

    Its elements and values first (:func:`sumo_merge.network.check_route_values`: XML, no
    DOCTYPE, only vTypes, routes, vehicles, flows and trips); then: every route, ``from``,
    ``to`` and ``via`` on the highway path, a route running on it to the road end; every car
    (vehicle, flow, trip) with an id starting ``hw.`` (never the ego's ``ego``), a known vType
    that is not the ego's and has the highway cars' length (vTypes and distributions of the
    vehicle-type file or of this file, with SUMO's model names), ``departLane`` the highway lane
    the env's cars drive on (SUMO's default "first" only where that is lane 0), ``departPos`` on
    the departure edge and ``departSpeed`` a speed or SUMO's keyword; a vehicle or trip a
    ``depart`` time, a flow one rate (``vehsPerHour``, ``period`` or ``exp(rate)``,
    ``probability``) or ``number`` with ``end``. A flow without an end is fine: the episodes end
    (``max_episode_s``), and each one restarts the demand. At least one car.
    """
    path = Path(route_file)
    check_route_values(path)
    _RouteFileCheck(path, geometry, vehicle_types).run()
    return path
