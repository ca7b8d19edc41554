"""Tests of sumo_merge.wrappers that need no SUMO: the wrappers on a tiny space-carrying env."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from sumo_merge.config import DriverParams, ScenarioConfig
from sumo_merge.driver_model import DriverAction, acceleration_from_uniform
from sumo_merge.observation import BINARY_ENTRIES, REAL_ENTRIES, ObservationScale
from sumo_merge.wrappers import DEFAULT_BINS, BinnedObservation, DiscreteActions

LOW, HIGH = ObservationScale(3.0, 29.16, 30.0).bounds()


class SpaceEnv(gym.Env):
    """Carries the observation and action spaces of SumoMergeEnv; returns a fixed observation."""

    def __init__(self, **scenario: Any) -> None:
        self.observation_space = gym.spaces.Box(LOW, HIGH, dtype=np.float32)
        self.action_space = gym.spaces.Box(
            np.array([-4.5, -0.1], dtype=np.float32),
            np.array([4.5, 1.1], dtype=np.float32),
            dtype=np.float32,
        )
        self.config = ScenarioConfig(**scenario)
        self.next_obs = np.zeros(12, dtype=np.float32)
        self.last_action: Any = None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        return self.next_obs.copy(), {}

    def step(self, action: Any):
        self.last_action = action
        return self.next_obs.copy(), 0.0, False, False, {}


def centre(i: int, k: int, n: int = DEFAULT_BINS) -> float:
    lo, hi = float(LOW[i]), float(HIGH[i])
    return lo + (k + 0.5) * (hi - lo) / n


def binned() -> BinnedObservation:
    return BinnedObservation(SpaceEnv())


# ----------------------------------------------------------------------------- BinnedObservation


def test_default_bins_and_space_unchanged() -> None:
    w = binned()
    assert DEFAULT_BINS == 10
    assert w.n_bins == 10
    assert w.observation_space == w.env.observation_space


def test_low_and_high_map_to_outer_bin_centres() -> None:
    w = binned()
    out = w.observation(LOW.copy())
    idx = w.bin_indices(LOW.copy())
    assert idx.tolist() == [0] * len(REAL_ENTRIES)
    for i in REAL_ENTRIES:
        assert out[i] == pytest.approx(centre(i, 0), abs=1e-6)
    out = w.observation(HIGH.copy())
    assert w.bin_indices(HIGH.copy()).tolist() == [9] * len(REAL_ENTRIES)
    for i in REAL_ENTRIES:
        assert out[i] == pytest.approx(centre(i, 9), abs=1e-6)
    # concrete values: speed/gaps in [0, 1] -> 0.05 and 0.95; relative speeds +-0.9 * 29.16/26.16
    assert out[0] == pytest.approx(0.95, abs=1e-6)
    assert out[4] == pytest.approx(0.9 * 29.16 / 26.16, abs=1e-6)


def test_inner_edge_goes_to_upper_bin() -> None:
    w = binned()
    obs = np.zeros(12, dtype=np.float32)
    obs[0] = 0.5  # speed: edge between bins 4 and 5
    obs[5] = 0.5  # front gap: same edge
    obs[4] = 0.0  # relative speed: symmetric range, 0 is the edge between bins 4 and 5
    obs[7] = 0.0  # rear gap: the low end, bin 0
    k = dict(zip(REAL_ENTRIES, w.bin_indices(obs).tolist(), strict=True))
    assert (k[0], k[5], k[4], k[7]) == (5, 5, 5, 0)
    out = w.observation(obs)
    assert out[0] == pytest.approx(0.55, abs=1e-6)
    assert out[5] == pytest.approx(0.55, abs=1e-6)
    assert out[4] == pytest.approx(centre(4, 5), abs=1e-6)


def test_inner_edges_with_exact_widths() -> None:
    w = BinnedObservation(SpaceEnv(), n_bins=4)  # width 0.25 on [0, 1]: exact edges
    for k, edge in enumerate([0.25, 0.5, 0.75], start=1):
        obs = np.zeros(12, dtype=np.float32)
        obs[[0, 5, 7, 9, 11]] = edge
        got = dict(zip(REAL_ENTRIES, w.bin_indices(obs).tolist(), strict=True))
        assert [got[i] for i in (0, 5, 7, 9, 11)] == [k] * 5
        below = np.nextafter(np.float32(edge), np.float32(0.0))
        obs[[0, 5, 7, 9, 11]] = below
        got = dict(zip(REAL_ENTRIES, w.bin_indices(obs).tolist(), strict=True))
        assert [got[i] for i in (0, 5, 7, 9, 11)] == [k - 1] * 5


def test_binary_entries_unchanged() -> None:
    w = binned()
    for bits in ([1.0, 0.0, 1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]):
        obs = np.full(12, 0.37, dtype=np.float32)
        obs[list(BINARY_ENTRIES)] = bits
        out = w.observation(obs)
        assert out[list(BINARY_ENTRIES)].tolist() == bits
        assert out.dtype == np.float32
        assert out.shape == (12,)
    assert obs[0] == np.float32(0.37)  # input not modified


def test_bin_indices_range_and_centres_inside_space() -> None:
    w = binned()
    rng = np.random.default_rng(0)
    space = w.env.observation_space
    for _ in range(500):
        obs = rng.uniform(LOW, HIGH).astype(np.float32)
        idx = w.bin_indices(obs)
        assert idx.dtype == np.int64
        assert np.all((idx >= 0) & (idx <= 9))
        out = w.observation(obs)
        assert space.contains(out)
        # every binned value is within half a bin of the original
        width = (HIGH - LOW).astype(np.float64) / 10
        dist = np.abs(out[list(REAL_ENTRIES)] - obs[list(REAL_ENTRIES)])
        assert np.all(dist <= width[list(REAL_ENTRIES)] / 2 + 1e-6)
    # values outside the range are clipped to the outer bins
    assert w.bin_indices(LOW - 1.0).tolist() == [0] * 9
    assert w.bin_indices(HIGH + 1.0).tolist() == [9] * 9


def test_binned_reset_and_step() -> None:
    env = SpaceEnv()
    env.next_obs = np.array([0.5, 1, 0, 0, 0.0, 0.5, 0, 0.5, 0, 0.5, 0, 0.5], dtype=np.float32)
    w = BinnedObservation(env)
    obs, _ = w.reset(seed=0)
    assert obs[0] == pytest.approx(0.55, abs=1e-6)
    obs, *_ = w.step(np.zeros(2, dtype=np.float32))
    assert obs[5] == pytest.approx(0.55, abs=1e-6)


@pytest.mark.parametrize("n_bins", [1, 0, -3, 2.5, 10.0, True, "10"])
def test_bad_n_bins(n_bins: Any) -> None:
    with pytest.raises(ValueError, match="n_bins"):
        BinnedObservation(SpaceEnv(), n_bins=n_bins)


def test_two_bins() -> None:
    w = BinnedObservation(SpaceEnv(), n_bins=2)
    obs = np.zeros(12, dtype=np.float32)
    obs[0] = 0.49
    obs[5] = 0.5
    k = dict(zip(REAL_ENTRIES, w.bin_indices(obs).tolist(), strict=True))
    assert (k[0], k[5]) == (0, 1)
    out = w.observation(obs)
    assert out[0] == pytest.approx(0.25, abs=1e-6)
    assert out[5] == pytest.approx(0.75, abs=1e-6)


# ----------------------------------------------------------------------------- DiscreteActions


def test_discrete_actions_space_and_merge() -> None:
    w = DiscreteActions(SpaceEnv())
    w.reset(seed=0)
    assert w.action_space == gym.spaces.Discrete(6)
    np.testing.assert_array_equal(w.action(int(DriverAction.MERGE)), [0.0, 1.0])
    a = w.action(int(DriverAction.ACCELERATE))
    assert 0.25 <= a[0] <= 2.0
    assert a[1] == 0.0


def test_discrete_actions_seeded_draws() -> None:
    def draws(seed: int) -> list[float]:
        w = DiscreteActions(SpaceEnv())
        w.reset(seed=seed)
        return [float(w.action(i)[0]) for i in range(6)]

    assert draws(3) == draws(3)
    assert draws(3) != draws(4)
    w = DiscreteActions(SpaceEnv())
    w.reset(seed=3)
    u = np.random.default_rng(3).random()  # gymnasium seeds np_random as default_rng(seed)
    expected = acceleration_from_uniform(DriverAction.DECELERATE, u, DriverParams())
    assert float(w.action(int(DriverAction.DECELERATE))[0]) == pytest.approx(expected)


AUTHORS_ACTIONS = {"action_sampler": "authors", "action_scale": "authors", "accel_clip": "authors"}


@pytest.mark.parametrize(
    "build",
    [
        lambda: DiscreteActions(SpaceEnv(accel_clip="authors"), variant="authors"),
        lambda: DiscreteActions(SpaceEnv(**AUTHORS_ACTIONS)),
    ],
    ids=["variant", "scenario"],
)
def test_discrete_actions_authors_are_scaled_and_unclipped(build) -> None:
    w = build()
    assert (w.sampler, w.scale) == ("authors", 4.5)
    w.reset(seed=1)
    hard = [w.action(int(DriverAction.HARD_ACCELERATE))[0] for _ in range(200)]
    assert min(hard) >= 20.25 and max(hard) > 25.0  # max(2 + Exp, 4.5) * 4.5, not clipped
    hard_dec = [w.action(int(DriverAction.HARD_DECELERATE))[0] for _ in range(200)]
    assert -20.25 <= min(hard_dec) and max(hard_dec) <= -9.0
    acc = [w.action(int(DriverAction.ACCELERATE))[0] for _ in range(2000)]
    assert max(acc) == 13.5  # the authors' cap 3, times 4.5
    merge = [w.action(int(DriverAction.MERGE)) for _ in range(200)]
    assert all(m[1] == 1.0 and -1.125 <= m[0] <= 1.125 for m in merge)
    assert any(m[0] != 0.0 for m in merge)  # Merge takes Maintain's draw


def test_discrete_actions_scale_and_sampler_switch_separately() -> None:
    scaled = DiscreteActions(SpaceEnv(action_scale="authors", accel_clip="authors"))
    assert (scaled.sampler, scaled.scale) == ("paper", 4.5)
    scaled.reset(seed=2)
    hard = [scaled.action(int(DriverAction.HARD_ACCELERATE))[0] for _ in range(200)]
    assert min(hard) >= 9.0 and max(hard) == 13.5  # min(2 + Exp, 3) * 4.5
    drawn = DiscreteActions(SpaceEnv(action_sampler="authors"))
    assert (drawn.sampler, drawn.scale) == ("authors", 1.0)


def test_discrete_actions_authors_variant_needs_unclipped_accelerations() -> None:
    with pytest.raises(ValueError, match="accel_clip='authors'"):
        DiscreteActions(SpaceEnv(), variant="authors")
    paper = DiscreteActions(SpaceEnv(**AUTHORS_ACTIONS), variant="paper")
    assert (paper.sampler, paper.scale) == ("paper", 1.0)


@pytest.mark.parametrize("action", [-1, 6])
def test_discrete_actions_reject_bad_action(action: int) -> None:
    w = DiscreteActions(SpaceEnv())
    w.reset(seed=0)
    with pytest.raises(ValueError, match="discrete action"):
        w.action(action)


def test_discrete_actions_reject_bad_variant() -> None:
    with pytest.raises(ValueError, match="variant"):
        DiscreteActions(SpaceEnv(), variant="nonsense")  # type: ignore[arg-type]
