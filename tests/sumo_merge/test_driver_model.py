"""Tests for sumo_merge.driver_model: Algorithm 1, the six action samplers, the RNG plumbing."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sumo_merge.config import DriverParams
from sumo_merge.driver_model import (
    DriverAction,
    UniformStream,
    acceleration_from_uniform,
    algorithm1,
    exponential_from_uniform,
    lane_change_probability,
    make_acceleration_sampler,
    make_algorithm1,
    make_highway_driver,
    sample_action,
    time_to_collision_s,
    truncated_laplace_from_uniform,
)

P = DriverParams()
A = DriverAction
RATE = 0.75
GRID = np.append(np.linspace(0.0, 1.0, 10001, endpoint=False), 1.0 - 1e-16)
N_DRAWS = 100_000


def accel(action: int, us, sampler: str = "paper") -> np.ndarray:
    return np.array([acceleration_from_uniform(action, float(u), P, sampler) for u in us])


def test_paper_constants() -> None:
    assert (P.ttc_decelerate_s, P.ttc_hard_decelerate_s) == (5.0, 3.0)
    assert (P.close_gap_m, P.nominal_speed_mps, P.observation_range_m) == (3.9, 9.01, 30.0)
    assert P.exp_rate_per_mps2 == RATE
    assert 1.0 - 1e-16 < 1.0  # the top of the grid is a valid u


# ----------------------------------------------------------------------------- Algorithm 1


def test_ttc_when_closing() -> None:
    assert time_to_collision_s(10.0, -4.0, P) == 2.5
    assert time_to_collision_s(12.0, -4.0, P) == 3.0
    assert time_to_collision_s(20.0, -4.0, P) == 5.0


@pytest.mark.parametrize("rel", [0.0, 1e-9, 1.0, 9.01])
def test_ttc_not_closing_is_ttc_d_plus_one(rel: float) -> None:
    assert time_to_collision_s(10.0, rel, P) == 6.0
    custom = DriverParams(ttc_decelerate_s=7.0)
    assert time_to_collision_s(10.0, rel, custom) == 8.0


@pytest.mark.parametrize(
    ("speed", "gap", "rel", "expected"),
    [
        # TTC <= TTC_hd = 3 s
        (9.0, 10.0, -4.0, A.HARD_DECELERATE),  # TTC 2.5
        (9.0, 12.0, -4.0, A.HARD_DECELERATE),  # TTC exactly 3 (inclusive)
        (5.0, 0.5, -0.1, A.HARD_DECELERATE),  # TTC 5 but gap below d_close
        # gap <= d_close with no closing speed
        (5.0, 3.9, 0.0, A.HARD_DECELERATE),  # gap exactly d_close (inclusive)
        (12.0, 2.0, 3.0, A.HARD_DECELERATE),  # opening, but too close
        (5.0, 3.91, 0.0, A.ACCELERATE),  # just above d_close, slow
        (12.0, 3.91, 0.0, A.MAINTAIN),  # just above d_close, fast
        # 3 < TTC <= TTC_d = 5 s
        (9.0, 12.4, -4.0, A.DECELERATE),  # TTC 3.1
        (9.0, 16.0, -4.0, A.DECELERATE),  # TTC 4
        (9.0, 20.0, -4.0, A.DECELERATE),  # TTC exactly 5 (inclusive)
        (12.0, 20.0, -4.0, A.DECELERATE),  # fast does not matter
        (9.0, 20.4, -4.0, A.ACCELERATE),  # TTC 5.1, slow
        (12.0, 20.4, -4.0, A.MAINTAIN),  # TTC 5.1, fast
        # not closing
        (5.0, 10.0, 0.0, A.ACCELERATE),
        (9.0, 10.0, 2.0, A.ACCELERATE),
        (9.01, 10.0, 0.0, A.ACCELERATE),  # v == v_nom (inclusive)
        (9.02, 10.0, 0.0, A.MAINTAIN),
        (20.0, 10.0, 1.0, A.MAINTAIN),
    ],
)
def test_algorithm1_branches(speed: float, gap: float, rel: float, expected: DriverAction) -> None:
    assert algorithm1(speed, gap, rel, P) is expected


@pytest.mark.parametrize(
    ("speed", "expected"),
    [(3.0, A.ACCELERATE), (8.0, A.ACCELERATE), (9.01, A.ACCELERATE), (10.0, A.MAINTAIN)],
)
def test_algorithm1_no_vehicle_slot(speed: float, expected: DriverAction) -> None:
    # An empty front slot is (rel = own speed, gap = d_max) (paper III-D).
    assert algorithm1(speed, P.observation_range_m, speed, P) is expected


def test_algorithm1_uses_params() -> None:
    custom = DriverParams(ttc_decelerate_s=8.0, ttc_hard_decelerate_s=6.0, close_gap_m=5.0)
    assert algorithm1(9.0, 20.0, -4.0, custom) is A.HARD_DECELERATE  # TTC 5 <= 6
    assert algorithm1(9.0, 28.0, -4.0, custom) is A.DECELERATE  # TTC 7
    assert algorithm1(5.0, 5.0, 0.0, custom) is A.HARD_DECELERATE


# ----------------------------------------------------------------------------- samplers


def test_maintain_support_symmetry_and_monotone() -> None:
    a = accel(A.MAINTAIN, GRID)
    assert np.all(a >= -0.25)
    assert np.all(a <= 0.25)
    assert a[0] == pytest.approx(-0.25, abs=1e-12)
    assert a[-1] == pytest.approx(0.25, abs=1e-12)
    assert np.all(np.diff(a) >= 0.0)  # an inverse CDF
    us = GRID[1:-1]
    mirror = accel(A.MAINTAIN, 1.0 - us)
    inner = accel(A.MAINTAIN, us)
    off_centre = np.abs(us - 0.5) > 1e-12
    assert np.all(np.sign(inner[off_centre]) == -np.sign(mirror[off_centre]))
    np.testing.assert_allclose(inner, -mirror, rtol=0.0, atol=1e-9)
    assert acceleration_from_uniform(A.MAINTAIN, 0.5, P) == 0.0
    assert (
        acceleration_from_uniform(A.MAINTAIN, 0.25, P)
        < 0.0
        < acceleration_from_uniform(A.MAINTAIN, 0.75, P)
    )


def test_accelerate_support_and_clip() -> None:
    a = accel(A.ACCELERATE, GRID)
    assert np.all((a >= 0.25) & (a <= 2.0))
    assert np.all(np.diff(a) >= 0.0)
    assert acceleration_from_uniform(A.ACCELERATE, 0.0, P) == 0.25  # the Exp draw is 0
    u_clip = 1.0 - math.exp(-RATE * 1.75)  # Exp >= 1.75 <=> clipped at 2
    assert np.all(a[GRID >= u_clip + 1e-9] == 2.0)
    assert np.all(a[GRID < u_clip - 1e-9] < 2.0)
    assert a[-1] == 2.0


def test_decelerate_support_and_clip() -> None:
    a = accel(A.DECELERATE, GRID)
    assert np.all((a >= -2.0) & (a <= -0.25))
    assert np.all(np.diff(a) <= 0.0)
    assert acceleration_from_uniform(A.DECELERATE, 0.0, P) == -0.25
    u_clip = 1.0 - math.exp(-RATE * 1.75)
    assert np.all(a[GRID >= u_clip + 1e-9] == -2.0)
    assert np.all(a[GRID < u_clip - 1e-9] > -2.0)
    # mirror image of Accelerate
    np.testing.assert_array_equal(a, -accel(A.ACCELERATE, GRID))


def test_hard_accelerate_support_and_clip() -> None:
    a = accel(A.HARD_ACCELERATE, GRID)
    assert np.all((a >= 2.0) & (a <= 3.0))
    assert np.all(np.diff(a) >= 0.0)
    assert acceleration_from_uniform(A.HARD_ACCELERATE, 0.0, P) == 2.0
    u_clip = 1.0 - math.exp(-RATE * 1.0)
    assert np.all(a[GRID >= u_clip + 1e-9] == 3.0)
    assert np.all(a[GRID < u_clip - 1e-9] < 3.0)
    assert a[-1] == 3.0


def test_hard_decelerate_support_and_clip() -> None:
    a = accel(A.HARD_DECELERATE, GRID)
    assert np.all((a >= -4.5) & (a <= -2.0))
    assert np.all(np.diff(a) <= 0.0)
    assert acceleration_from_uniform(A.HARD_DECELERATE, 0.0, P) == -2.0
    u_clip = 1.0 - math.exp(-RATE * 2.5)
    assert np.all(a[GRID >= u_clip + 1e-9] == -4.5)
    assert np.all(a[GRID < u_clip - 1e-9] > -4.5)
    assert a[-1] == -4.5


def test_merge_and_lane_change_probability() -> None:
    assert np.all(accel(A.MERGE, GRID) == 0.0)
    assert lane_change_probability(A.MERGE) == 1.0
    for action in A:
        if action is not A.MERGE:
            assert lane_change_probability(action) == 0.0
    assert [int(x) for x in A] == [0, 1, 2, 3, 4, 5]


def test_sampler_values_in_between() -> None:
    # a = 0.25 + Exp(u) below the clip: exact inverse transform
    u = 0.3
    e = -math.log(1.0 - u) / RATE
    assert acceleration_from_uniform(A.ACCELERATE, u, P) == pytest.approx(0.25 + e, rel=1e-12)
    assert acceleration_from_uniform(A.DECELERATE, u, P) == pytest.approx(-0.25 - e, rel=1e-12)
    assert acceleration_from_uniform(A.HARD_ACCELERATE, u, P) == pytest.approx(2 + e, rel=1e-12)
    assert acceleration_from_uniform(A.HARD_DECELERATE, u, P) == pytest.approx(-2 - e, rel=1e-12)


# ----------------------------------------------------------------------------- distributions


def test_exponential_mean() -> None:
    rng = np.random.default_rng(12345)
    x = np.array([exponential_from_uniform(float(u), RATE) for u in rng.random(N_DRAWS)])
    assert np.all(x >= 0.0)
    se = x.std() / math.sqrt(N_DRAWS)
    assert abs(x.mean() - 1.0 / RATE) < 4 * se
    assert abs(x.std() - 1.0 / RATE) < 0.03  # Exp: std == mean
    assert exponential_from_uniform(0.0, RATE) == 0.0


def truncated_abs_laplace_mean(b: float, c: float) -> float:
    """E|a| for a ~ Laplace(0, b) truncated to [-c, c]: |a| ~ Exp(1/b) truncated to [0, c].

    int_0^c x e^{-x/b} / b dx = b - (c + b) e^{-c/b}; divided by P(|a| <= c) = 1 - e^{-c/b}:
    (b - (b + c) q) / (1 - q) = b - c q / (1 - q), q = e^{-c/b}.
    """
    q = math.exp(-c / b)
    return b - c * q / (1.0 - q)


def test_truncated_mean_formula() -> None:
    # check the closed form by a midpoint quadrature of the truncated density
    b, c = 0.1, 0.25
    n = 200_000
    x = (np.arange(n) + 0.5) * c / n
    w = np.exp(-x / b)
    assert float((x * w).sum() / w.sum()) == pytest.approx(truncated_abs_laplace_mean(b, c), 1e-8)
    assert truncated_abs_laplace_mean(b, c) == pytest.approx(0.0776435, abs=1e-6)


def test_maintain_distribution() -> None:
    rng = np.random.default_rng(2024)
    a = np.array([sample_action(A.MAINTAIN, rng, P)[0] for _ in range(N_DRAWS)])
    assert np.all(np.abs(a) <= 0.25)
    mag = np.abs(a)
    expected = truncated_abs_laplace_mean(0.1, 0.25)
    assert abs(mag.mean() - expected) < 4 * mag.std() / math.sqrt(N_DRAWS)
    p_pos = float(np.mean(a > 0.0))
    assert abs(p_pos - 0.5) < 4 * math.sqrt(0.25 / N_DRAWS)
    assert abs(a.mean()) < 4 * a.std() / math.sqrt(N_DRAWS)


def test_maintain_direct_matches_truncated_laplace_helper() -> None:
    for u in (0.0, 0.1, 0.4999, 0.5, 0.6, 0.999):
        assert acceleration_from_uniform(A.MAINTAIN, u, P) == truncated_laplace_from_uniform(
            u, 0.1, 0.25
        )


def test_accelerate_clip_probability() -> None:
    rng = np.random.default_rng(7)
    a = np.array([sample_action(A.ACCELERATE, rng, P)[0] for _ in range(N_DRAWS)])
    p_clip = math.exp(-RATE * 1.75)
    p_hat = float(np.mean(a == 2.0))
    assert abs(p_hat - p_clip) < 4 * math.sqrt(p_clip * (1 - p_clip) / N_DRAWS)
    # the un-clipped part is 0.25 + Exp, i.e. (a - 0.25) | a < 2 ~ Exp truncated to [0, 1.75)
    assert np.all(a[a < 2.0] >= 0.25)


# ----------------------------------------------------------------------------- the authors' sampler


def test_authors_hard_accelerate_is_at_least_a_max() -> None:
    a = accel(A.HARD_ACCELERATE, GRID, "authors")
    expected = np.array([max(2.0 + 0.75 * -math.log1p(-float(u)), 4.5) for u in GRID])
    np.testing.assert_array_equal(a, expected)
    assert np.all(a >= 4.5)
    assert a[0] == 4.5


def test_authors_exponential_has_scale_not_rate() -> None:
    # np.random.exponential(0.75): mean 0.75, so Accelerate = min(0.25 + E, 3) has mean ~1.0
    draws = accel(A.ACCELERATE, np.random.default_rng(0).random(N_DRAWS), "authors")
    assert draws.mean() == pytest.approx(0.25 + 0.75 * (1 - math.exp(-2.75 / 0.75)), abs=0.01)
    assert draws.max() == 3.0  # the authors' cap; the paper's is 2
    paper = accel(A.ACCELERATE, np.random.default_rng(0).random(N_DRAWS))
    assert paper.max() == 2.0 and paper.mean() > draws.mean() + 0.2


@pytest.mark.parametrize(
    ("action", "low", "high"),
    [(A.DECELERATE, -2.0, -0.25), (A.HARD_DECELERATE, -4.5, -2.0), (A.MAINTAIN, -0.25, 0.25)],
)
def test_authors_other_actions_ranges(action: DriverAction, low: float, high: float) -> None:
    a = accel(action, GRID, "authors")
    assert a.min() == low and a.max() == high


def test_authors_maintain_is_clipped_not_truncated() -> None:
    # Clipping piles P(|L| > 0.25) = exp(-2.5) ~ 0.082 of the mass onto +-0.25.
    draws = accel(A.MAINTAIN, np.random.default_rng(1).random(N_DRAWS), "authors")
    assert np.mean(np.abs(draws) == 0.25) == pytest.approx(math.exp(-2.5), abs=0.005)
    paper = accel(A.MAINTAIN, np.random.default_rng(1).random(N_DRAWS))
    assert np.mean(np.abs(paper) == 0.25) < 0.001


def test_authors_merge_uses_maintains_draw() -> None:
    np.testing.assert_array_equal(
        accel(A.MERGE, GRID, "authors"), accel(A.MAINTAIN, GRID, "authors")
    )
    assert np.all(accel(A.MERGE, GRID) == 0.0)


@pytest.mark.parametrize("action", list(A))
def test_unknown_sampler_raises(action: DriverAction) -> None:
    with pytest.raises(ValueError, match="sampler"):
        acceleration_from_uniform(action, 0.5, P, "nonsense")  # type: ignore[arg-type]


# ----------------------------------------------------------------------------- the authors' driver


def test_authors_algorithm1_ttc_with_eps_and_strict_nominal_speed() -> None:
    # Equal speeds: their TTC is gap / 0.1, so it only matters inside d_close, where both brake.
    assert algorithm1(9.0, 0.2, 0.0, P, "authors") == A.HARD_DECELERATE
    assert algorithm1(9.0, 10.0, 0.0, P) == algorithm1(9.0, 10.0, 0.0, P, "authors")
    # A faster leader: no TTC; then Accelerate only strictly below v_nom.
    assert algorithm1(9.01, 10.0, 1.0, P, "authors") == A.MAINTAIN
    assert algorithm1(9.01, 10.0, 1.0, P) == A.ACCELERATE
    # Closing at 2 m/s from 9 m: TTC 4.5 s.
    assert algorithm1(9.0, 9.0, -2.0, P, "authors") == A.DECELERATE
    with pytest.raises(ValueError, match="highway driver"):
        algorithm1(9.0, 9.0, -2.0, P, "nonsense")  # type: ignore[arg-type]


@pytest.mark.parametrize("action", [-1, 6, 42])
def test_unknown_action_raises(action: int) -> None:
    with pytest.raises(ValueError, match="action"):
        acceleration_from_uniform(action, 0.5, P)
    with pytest.raises(ValueError):
        sample_action(action, np.random.default_rng(0), P)


# ----------------------------------------------------------------------------- RNG plumbing


@pytest.mark.parametrize("action", list(A))
def test_sample_action_uses_injected_generator(action: DriverAction) -> None:
    first = [sample_action(action, np.random.default_rng(99), P) for _ in range(2)]
    assert first[0] == first[1]
    rng = np.random.default_rng(5)
    draws = [sample_action(action, rng, P) for _ in range(20)]
    us = np.random.default_rng(5).random(20)
    assert draws == [
        (acceleration_from_uniform(action, float(u), P), lane_change_probability(action))
        for u in us
    ]
    a, lp = draws[0]
    assert isinstance(a, float)
    assert lp == (1.0 if action is A.MERGE else 0.0)


def test_sample_action_authors_sampler() -> None:
    a, lp = sample_action(A.HARD_ACCELERATE, np.random.default_rng(1), P, "authors")
    assert a >= 4.5
    assert lp == 0.0


@pytest.mark.parametrize("block_size", [1, 3, 1024])
def test_uniform_stream_matches_generator(block_size: int) -> None:
    stream = UniformStream(np.random.default_rng(31), block_size=block_size)
    values = [stream() for _ in range(10)]
    expected = np.random.default_rng(31).random(10)
    assert values == expected.tolist()
    assert all(isinstance(v, float) and 0.0 <= v < 1.0 for v in values)


def test_uniform_stream_values_in_unit_interval() -> None:
    stream = UniformStream(np.random.default_rng(0), block_size=7)
    values = np.array([stream() for _ in range(5000)])
    assert np.all((values >= 0.0) & (values < 1.0))
    assert len(set(values.tolist())) == 5000


@pytest.mark.parametrize("block_size", [0, -1])
def test_uniform_stream_rejects_bad_block_size(block_size: int) -> None:
    with pytest.raises(ValueError, match="block_size"):
        UniformStream(np.random.default_rng(0), block_size=block_size)


@pytest.mark.parametrize("driver", ["paper", "authors"])
def test_highway_driver_is_algorithm1_then_its_draw(driver) -> None:
    """make_highway_driver inlines Algorithm 1 and the sampler: the same floats, bit for bit."""
    params = DriverParams()
    decide = make_algorithm1(params, driver)
    accelerate = make_acceleration_sampler(params, driver)
    drive = make_highway_driver(params, driver)
    rng = np.random.default_rng(5)
    for _ in range(20_000):
        v = float(rng.uniform(0.0, 15.0))
        gap = float(rng.choice([rng.uniform(-2.0, 40.0), params.close_gap_m, 30.0]))
        rel = float(rng.choice([rng.uniform(-12.0, 12.0), 0.0, v]))
        u = float(rng.choice([rng.random(), 0.0, 0.5]))
        assert drive(v, gap, rel, u) == accelerate(decide(v, gap, rel), u)
        assert math.copysign(1.0, drive(v, gap, rel, u)) == math.copysign(
            1.0, accelerate(decide(v, gap, rel), u)
        )
    with pytest.raises(ValueError, match="unknown highway driver"):
        make_highway_driver(params, "nobody")
