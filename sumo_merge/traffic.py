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
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from functools import lru_cache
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
from .names import TRAFFIC_PRESETS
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
