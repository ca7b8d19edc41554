"""Tests for sumo_merge.observation: order, slots, normalisation, bounds and neighbour search."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from sumo_merge.observation import (
    BINARY_ENTRIES,
    GAP_ENTRIES,
    OBSERVATION_NAMES,
    OBSERVATION_SIZE,
    REAL_ENTRIES,
    REL_SPEED_ENTRIES,
    ObservationScale,
    neighbours,
    neighbours_front_first,
    normalise,
    slot,
)

V_MIN, V_MAX, D_MAX = 3.0, 29.16, 30.0
SCALE = ObservationScale(V_MIN, V_MAX, D_MAX)
SPAN = V_MAX - V_MIN  # 26.16


def test_names_and_index_groups() -> None:
    assert OBSERVATION_NAMES == (
        "speed",
        "on_highway",
        "on_ramp",
        "merge_legal",
        "front_rel_speed",
        "front_gap",
        "rear_rel_speed",
        "rear_gap",
        "front_left_rel_speed",
        "front_left_gap",
        "rear_left_rel_speed",
        "rear_left_gap",
    )
    assert OBSERVATION_SIZE == 12 == 1 + 2 + 1 + 4 * 2
    assert BINARY_ENTRIES == (1, 2, 3)
    assert REAL_ENTRIES == (0, 4, 5, 6, 7, 8, 9, 10, 11)
    assert REL_SPEED_ENTRIES == (4, 6, 8, 10)
    assert GAP_ENTRIES == (5, 7, 9, 11)


def test_scale_span() -> None:
    assert SCALE.speed_span_mps == pytest.approx(26.16, abs=1e-12)


# ----------------------------------------------------------------------------- slot


@pytest.mark.parametrize("gap", [None, 30.0, 30.0001, 100.0])
def test_empty_or_far_slot(gap: float | None) -> None:
    assert slot(gap, 5.0, 8.0, D_MAX) == (8.0, 30.0)


@pytest.mark.parametrize(("gap", "other"), [(12.0, 5.0), (29.99, 11.0), (0.0, 8.0), (-2.0, 0.0)])
def test_observed_slot(gap: float, other: float) -> None:
    assert slot(gap, other, 8.0, D_MAX) == (other - 8.0, gap)


# ----------------------------------------------------------------------------- normalise


def test_normalise_ramp_case_by_hand() -> None:
    v = 16.08
    slots = (
        slot(12.0, 0.0, v, D_MAX),  # ramp end: zero-speed vehicle 12 m ahead
        slot(None, 0.0, v, D_MAX),  # nobody behind on the ramp
        (2.0, -1.5),  # highway car beside, overlapping
        (-3.0, 0.0),  # highway car just behind, touching
    )
    out = normalise(v, True, True, slots, SCALE)
    expected = [
        (16.08 - 3.0) / 26.16,  # 0.5
        0.0,
        1.0,
        1.0,
        -16.08 / 26.16,
        12.0 / 30.0,
        16.08 / 26.16,
        1.0,
        2.0 / 26.16,
        0.0,
        -3.0 / 26.16,
        0.0,
    ]
    assert len(out) == 12
    assert out == pytest.approx(expected, abs=1e-12)
    assert out[0] == pytest.approx(0.5, abs=1e-12)
    assert out[5] == pytest.approx(0.4, abs=1e-12)


def test_normalise_highway_case_by_hand() -> None:
    v = 9.0
    slots = ((1.0, 15.0), (-2.0, 29.0), (v, D_MAX), (v, D_MAX))
    out = normalise(v, False, False, slots, SCALE)
    expected = [
        6.0 / 26.16,
        1.0,
        0.0,
        0.0,
        1.0 / 26.16,
        0.5,
        -2.0 / 26.16,
        29.0 / 30.0,
        9.0 / 26.16,
        1.0,
        9.0 / 26.16,
        1.0,
    ]
    assert out == pytest.approx(expected, abs=1e-12)


def test_normalise_speed_extremes_and_gap_edges() -> None:
    empty = (V_MIN, D_MAX)
    out = normalise(V_MIN, False, False, (empty, empty, empty, empty), SCALE)
    assert out[0] == 0.0
    out = normalise(V_MAX, False, False, ((0.0, -0.5), (0.0, 0.0), (0.0, 30.0), empty), SCALE)
    assert out[0] == 1.0
    assert (out[5], out[7], out[9]) == (0.0, 0.0, 1.0)


def test_normalise_on_highway_is_never_merge_legal_one_hot() -> None:
    empty = (9.0, D_MAX)
    out = normalise(9.0, True, False, (empty,) * 4, SCALE)
    assert out[1:4] == [0.0, 1.0, 0.0]


# ----------------------------------------------------------------------------- bounds


def test_bounds_values() -> None:
    low, high = SCALE.bounds()
    assert low.shape == high.shape == (12,)
    assert low.dtype == high.dtype == np.float32
    rel = np.float32(V_MAX / SPAN)
    for i in range(12):
        if i in REL_SPEED_ENTRIES:
            assert low[i] == -rel
            assert high[i] == rel
        else:
            assert (low[i], high[i]) == (0.0, 1.0)
    assert rel > 1.0  # beyond +-1 when v_min > 0


def test_bounds_contain_every_normalised_value() -> None:
    low, high = SCALE.bounds()
    speeds = [V_MIN, 3.0001, 9.01, 15.0, 29.0, V_MAX]
    gaps: list[float | None] = [None, -4.0, 0.0, 0.01, 12.0, 29.99, 30.0, 45.0]
    others = [*speeds, 0.0]  # 0.0: the ramp end, a zero-speed vehicle
    for v in speeds:
        for s in (slot(g, o, v, D_MAX) for g, o in itertools.product(gaps, others)):
            for on_ramp, legal in [(True, True), (True, False), (False, False)]:
                # the environment emits float32 observations
                out = np.array(normalise(v, on_ramp, legal, (s, s, s, s), SCALE), np.float32)
                assert np.all(out >= low), (v, s, out)
                assert np.all(out <= high), (v, s, out)
    # the extremes are reached: ramp end at v_max and an empty slot at v_max
    ramp_end = np.float32(normalise(V_MAX, True, True, ((-V_MAX, 1.0),) * 4, SCALE)[4])
    empty = np.float32(normalise(V_MAX, True, True, ((V_MAX, D_MAX),) * 4, SCALE)[4])
    assert ramp_end == low[4]
    assert empty == high[4]


# ----------------------------------------------------------------------------- neighbours


def test_neighbours_nearest_unsorted() -> None:
    xs = [40.0, 100.0, 60.0, 80.0, 20.0]
    assert neighbours(70.0, xs, 5.0, 5.0) == (3, 2, False)
    assert neighbours(200.0, xs, 5.0, 5.0) == (-1, 1, False)
    assert neighbours(0.0, xs, 5.0, 5.0) == (4, -1, False)


def test_neighbours_tie_counts_as_ahead() -> None:
    ahead, behind, overlap = neighbours(80.0, [60.0, 80.0], 5.0, 5.0)
    assert (ahead, behind) == (1, 0)
    assert overlap  # same front bumper: gap -5


def test_neighbours_empty() -> None:
    assert neighbours(50.0, [], 5.0, 5.0) == (-1, -1, False)


@pytest.mark.parametrize(
    ("x_other", "overlap"),
    [
        (104.0, True),  # ahead, gap 104 - 5 - 100 = -1
        (105.0, False),  # ahead, gap exactly 0
        (106.0, False),
        (96.0, True),  # behind, gap 100 - 5 - 96 = -1
        (95.0, False),  # behind, gap exactly 0
        (94.0, False),
    ],
)
def test_neighbours_overlap(x_other: float, overlap: bool) -> None:
    assert neighbours(100.0, [x_other], 5.0, 5.0)[2] is overlap


def test_neighbours_overlap_uses_the_right_lengths() -> None:
    # ahead: the other vehicle's length; behind: the observer's own length
    assert neighbours(100.0, [104.0], 5.0, 7.0)[2] is True  # gap -1
    assert neighbours(100.0, [105.0], 5.0, 7.0)[2] is False  # gap 0
    assert neighbours(100.0, [94.0], 5.0, 7.0)[2] is True  # gap 100 - 7 - 94 = -1
    assert neighbours(100.0, [93.0], 5.0, 7.0)[2] is False  # gap 0
    assert neighbours(100.0, [95.5], 7.0, 5.0)[2] is True  # gap 100 - 5 - 95.5 = -0.5
    assert neighbours(100.0, [95.0], 7.0, 5.0)[2] is False  # gap 0
    assert neighbours(100.0, [106.5], 7.0, 5.0)[2] is True  # gap 106.5 - 7 - 100 = -0.5
    assert neighbours(100.0, [107.0], 7.0, 5.0)[2] is False  # gap 0


def test_neighbours_overlap_with_any_vehicle_not_only_nearest() -> None:
    # the nearest ahead is far, but one behind overlaps
    assert neighbours(100.0, [150.0, 97.0, 50.0], 5.0, 5.0) == (0, 1, True)


def test_neighbours_of_a_front_first_lane_are_those_of_the_scan() -> None:
    """The bisection of a front-first lane gives :func:`neighbours`' answer: indices (the first
    of equal positions), overlap, at and between the cars, with ties and lengths that differ."""
    rng = np.random.default_rng(0)
    checked = 0
    for _ in range(1500):
        n = int(rng.integers(0, 9))
        xs = sorted(np.round(rng.uniform(0.0, 80.0, n) / 2.5) * 2.5, reverse=True)  # ties
        xs = [float(x) for x in xs]
        lengths = (float(rng.choice([5.0, 7.0])), float(rng.choice([4.0, 5.0])))
        probes = [*xs, *(x + d for x in xs for d in (-5.0, -0.5, 0.5, 5.0)), -1.0, 90.0]
        for x in probes:
            assert neighbours_front_first(x, xs, *lengths) == neighbours(x, xs, *lengths)
            checked += 1
    assert checked > 20_000
