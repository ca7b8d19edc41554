"""Tests for sumo_merge.traffic: the "paper" and "dense" initial layouts and the ego's speed."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

from sumo_merge import TRAFFIC_PRESETS, ScenarioConfig
from sumo_merge.traffic import (
    DENSE,
    LAYOUTS,
    PAPER,
    DenseTraffic,
    PaperTraffic,
    TrafficLayout,
    dense_cars,
    dense_gap,
    dense_speed,
    ego_speed,
    paper_cars,
    traffic_layout,
)

ROAD = 263.0
V_MIN, V_MAX = 3.0, 29.16
GAP_LO, GAP_HI = 23.28 - 3.0, 23.28 + 3.0  # 20.28, 26.28
SHIFT = 8.63


def rng(seed: int) -> np.random.Generator:
    return np.random.default_rng(seed)


def test_presets_match_spec() -> None:
    assert (PAPER.spacing_m, PAPER.headway_mean_m, PAPER.headway_std_m) == (50.0, 23.28, 1.0)
    assert (PAPER.speed_mean_mps, PAPER.speed_std_mps) == (9.01, 1.0)
    assert (DENSE.gap_mean_m, DENSE.gap_std_m, DENSE.gap_clip_m) == (23.28, 1.0, 3.0)
    assert DENSE.shift_max_m == SHIFT
    assert (DENSE.speed_mean_mps, DENSE.speed_low_mps, DENSE.speed_high_mps) == (9.0, 6.0, 12.0)


# ----------------------------------------------------------------------------- paper


@pytest.mark.parametrize("seed", range(20))
def test_paper_cars_positions_and_speeds(seed: int) -> None:
    cars = paper_cars(rng(seed), 5, ROAD, V_MIN, V_MAX)
    assert len(cars) == 5  # car 5 at 223.28 +- 6 < 263
    for i, (x, v) in enumerate(cars, start=1):
        assert abs(x - (50.0 * (i - 1) + 23.28)) < 6.0
        assert V_MIN <= v <= V_MAX
        assert isinstance(x, float)
        assert isinstance(v, float)
    xs = [x for x, _ in cars]
    assert xs == sorted(xs)  # rearmost first


def test_paper_cars_speed_clipping() -> None:
    cars = paper_cars(rng(3), 200, 1e9, 8.9, 9.1)
    speeds = np.array([v for _, v in cars])
    assert len(cars) == 200
    assert np.all((speeds >= 8.9) & (speeds <= 9.1))
    assert np.any(speeds == 8.9)
    assert np.any(speeds == 9.1)


def test_paper_cars_statistics() -> None:
    cars = paper_cars(rng(11), 2000, 1e9, 0.0, 1e3)
    offsets = np.array([x - 50.0 * i for i, (x, _) in enumerate(cars)])
    speeds = np.array([v for _, v in cars])
    se = 1.0 / np.sqrt(len(cars))
    assert abs(offsets.mean() - 23.28) < 4 * se
    assert abs(speeds.mean() - 9.01) < 4 * se
    assert abs(offsets.std() - 1.0) < 0.1


@pytest.mark.parametrize("seed", range(10))
def test_paper_cars_beyond_road_dropped(seed: int) -> None:
    everything = paper_cars(rng(seed), 10, 1e9, V_MIN, V_MAX)
    on_road = paper_cars(rng(seed), 10, ROAD, V_MIN, V_MAX)
    assert len(everything) == 10
    assert on_road == [(x, v) for x, v in everything if x < ROAD]
    assert len(on_road) == 5  # car 6 at 273.28 +- 6 is past 263 m
    assert all(x < ROAD for x, _ in on_road)


def test_paper_cars_short_road_and_zero_cars() -> None:
    assert paper_cars(rng(0), 0, ROAD, V_MIN, V_MAX) == []
    assert paper_cars(rng(0), 5, 10.0, V_MIN, V_MAX) == []  # even car 1 (23.28 +- 6) is off


def test_paper_cars_reproducible() -> None:
    a = paper_cars(rng(42), 5, ROAD, V_MIN, V_MAX)
    b = paper_cars(rng(42), 5, ROAD, V_MIN, V_MAX)
    c = paper_cars(rng(43), 5, ROAD, V_MIN, V_MAX)
    assert a == b
    assert a != c


# ----------------------------------------------------------------------------- dense


def test_dense_gap_range() -> None:
    g = rng(1)
    gaps = np.array([dense_gap(g) for _ in range(20_000)])
    assert np.all((gaps >= GAP_LO - 1e-12) & (gaps <= GAP_HI + 1e-12))
    assert abs(gaps.mean() - 23.28) < 4 / np.sqrt(len(gaps))
    wide = DenseTraffic(gap_std_m=10.0)
    gaps = np.array([dense_gap(g, wide) for _ in range(2000)])
    assert gaps.min() == wide.gap_mean_m - wide.gap_clip_m
    assert gaps.max() == wide.gap_mean_m + wide.gap_clip_m


def test_dense_speed_range() -> None:
    g = rng(2)
    speeds = np.array([dense_speed(g, V_MIN, V_MAX) for _ in range(20_000)])
    assert np.all((speeds >= 6.0) & (speeds <= 12.0))
    assert abs(speeds.mean() - 9.0) < 4 / np.sqrt(len(speeds))
    wide = DenseTraffic(speed_std_mps=10.0)
    speeds = np.array([dense_speed(g, V_MIN, V_MAX, wide) for _ in range(2000)])
    assert (speeds.min(), speeds.max()) == (6.0, 12.0)
    narrow = np.array([dense_speed(g, 8.5, 9.5) for _ in range(2000)])
    assert (narrow.min(), narrow.max()) == (8.5, 9.5)


def test_dense_cars_layout() -> None:
    for seed in range(200):
        cars = dense_cars(rng(seed), ROAD, V_MIN, V_MAX)
        xs = np.array([x for x, _ in cars])
        speeds = np.array([v for _, v in cars])
        # unshifted front-to-front gaps in [20.28, 26.28] and shifts in [-8.63, 0]
        # -> 10 (all gaps 26.28) to 12 (all gaps 20.28) cars fit before 263 m
        assert 10 <= len(cars) <= 12, seed
        assert np.all((xs >= 0.0) & (xs < ROAD)), seed
        diffs = np.diff(xs)
        assert np.all(diffs > GAP_LO - SHIFT), seed
        assert np.all(diffs < GAP_HI + SHIFT), seed
        assert GAP_LO - SHIFT <= xs[0] <= GAP_HI, seed
        assert np.all((speeds >= 6.0) & (speeds <= 12.0)), seed


def test_dense_cars_count_is_about_road_over_headway() -> None:
    counts = [len(dense_cars(rng(s), ROAD, V_MIN, V_MAX)) for s in range(300)]
    assert abs(np.mean(counts) - ROAD / 23.28) < 1.0
    assert 11 in counts


def test_dense_cars_reproducible() -> None:
    assert dense_cars(rng(5), ROAD, V_MIN, V_MAX) == dense_cars(rng(5), ROAD, V_MIN, V_MAX)
    assert dense_cars(rng(5), ROAD, V_MIN, V_MAX) != dense_cars(rng(6), ROAD, V_MIN, V_MAX)


def test_dense_cars_long_road_scales() -> None:
    cars = dense_cars(rng(9), 10_000.0, V_MIN, V_MAX)
    assert abs(len(cars) - 10_000.0 / 23.28) < 10
    xs = np.array([x for x, _ in cars])
    assert np.all(np.diff(xs) > GAP_LO - SHIFT)


# ----------------------------------------------------------------------------- ego


def test_ego_speed() -> None:
    g = rng(8)
    speeds = np.array([ego_speed(g, 8.9, 9.1) for _ in range(2000)])
    assert np.all((speeds >= 8.9) & (speeds <= 9.1))
    assert (speeds.min(), speeds.max()) == (8.9, 9.1)
    free = np.array([ego_speed(g, 0.0, 1e3) for _ in range(20_000)])
    assert abs(free.mean() - 9.01) < 4 / np.sqrt(len(free))
    assert abs(free.std() - 1.0) < 0.05
    assert isinstance(ego_speed(rng(0), V_MIN, V_MAX), float)
    assert ego_speed(rng(4), V_MIN, V_MAX) == ego_speed(rng(4), V_MIN, V_MAX)


# ----------------------------------------------------------------------------- layouts


def test_every_preset_has_one_layout() -> None:
    assert set(LAYOUTS) == set(TRAFFIC_PRESETS)
    for name, cls in LAYOUTS.items():
        assert cls.preset == name
        assert isinstance(traffic_layout(ScenarioConfig(traffic=name)), cls)


def test_traffic_layout_takes_the_scenario_settings() -> None:
    assert traffic_layout(ScenarioConfig()) == PAPER
    assert traffic_layout(ScenarioConfig(n_highway_cars=2)) == PaperTraffic(n_cars=2)
    assert traffic_layout(ScenarioConfig(traffic="dense", n_highway_cars=2)) == DENSE
    assert not PAPER.has_inflow and DENSE.has_inflow


@pytest.mark.parametrize("seed", range(5))
def test_paper_layout_draws_as_the_functions_do(seed: int) -> None:
    """The layout draws the ego's speed, then the cars, and nothing for an entry gap."""
    g, ref = rng(seed), rng(seed)
    layout = PaperTraffic(n_cars=3)
    ego, cars = layout.initial_vehicles(g, ROAD, V_MIN, V_MAX)
    assert ego == ego_speed(ref, V_MIN, V_MAX)
    assert cars == paper_cars(ref, 3, ROAD, V_MIN, V_MAX)
    assert layout.entry_gap(g) == math.inf
    assert g.random() == ref.random()  # same state: no hidden draw
    with pytest.raises(NotImplementedError, match="no inflow"):
        layout.entry_speed(g, V_MIN, V_MAX)


@pytest.mark.parametrize("seed", range(5))
def test_dense_layout_draws_as_the_functions_do(seed: int) -> None:
    g, ref = rng(seed), rng(seed)
    ego, cars = DENSE.initial_vehicles(g, ROAD, V_MIN, V_MAX)
    assert ego == ego_speed(ref, V_MIN, V_MAX)
    assert cars == dense_cars(ref, ROAD, V_MIN, V_MAX)
    assert DENSE.entry_gap(g) == dense_gap(ref)
    assert DENSE.entry_speed(g, V_MIN, V_MAX) == dense_speed(ref, V_MIN, V_MAX)


@pytest.mark.parametrize(
    ("cls", "kwargs", "name"),
    [
        (PaperTraffic, {"n_cars": -1}, "n_cars"),
        (PaperTraffic, {"headway_std_m": -1.0}, "headway_std_m"),
        (PaperTraffic, {"spacing_m": float("nan")}, "spacing_m"),
        (DenseTraffic, {"gap_clip_m": 23.28}, "gap_clip_m"),  # a gap of 0 m could be drawn
        (DenseTraffic, {"gap_mean_m": 0.0}, "gap_mean_m"),
        (DenseTraffic, {"speed_low_mps": 13.0}, "speed_low_mps"),
    ],
)
def test_layout_parameters_are_validated(cls: type, kwargs: dict, name: str) -> None:
    with pytest.raises(ValueError, match=f"{cls.__name__}.{name}"):
        cls(**kwargs)


def test_a_layout_registers_under_a_known_preset_only() -> None:
    with pytest.raises(TypeError, match="TRAFFIC_PRESETS"):

        class Mine(TrafficLayout, preset="mine"):
            def highway_cars(self, rng, road_length_m, min_speed_mps, max_speed_mps):
                return []

    with pytest.raises(TypeError, match="PaperTraffic"):

        @dataclass(frozen=True)
        class Other(TrafficLayout, preset="paper"):
            def highway_cars(self, rng, road_length_m, min_speed_mps, max_speed_mps):
                return []

    assert LAYOUTS["paper"] is PaperTraffic
