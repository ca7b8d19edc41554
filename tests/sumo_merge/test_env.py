"""SumoMergeEnv against real libsumo: API, kinematics, observations, episode ends, seeding."""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import libsumo
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import sumo_merge
from sumo_merge import (
    BinnedObservation,
    DiscreteActions,
    InitialState,
    ScenarioConfig,
    SumoMergeEnv,
    read_fcd,
)
from sumo_merge.observation import OBSERVATION_NAMES, neighbours
from tests.conftest import load_script
from tests.sumo_merge.conftest import act, start

pytestmark = pytest.mark.sumo  # every test here but one runs a real SUMO simulation

IDX = {name: i for i, name in enumerate(OBSERVATION_NAMES)}
DT = 0.1
V_MIN, V_MAX = 3.0, 29.16
SPAN = V_MAX - V_MIN
D_MAX = 30.0
L = 5.0
INFO_KEYS = {
    "ego_x_m",
    "ego_speed_mps",
    "ego_lane",
    "merged",
    "collision",
    "collision_source",
    "finished",
    "sim_time_s",
    "reward_terms",
    "front_gap_m",
}


# --------------------------------------------------------------------------- API


def binned_discrete(env: gym.Env) -> gym.Env:
    return DiscreteActions(BinnedObservation(env, n_bins=5))


WRAPPERS = {
    "raw": lambda env: env,
    "discrete": DiscreteActions,
    "binned": BinnedObservation,
    "stack": binned_discrete,
}


@pytest.mark.parametrize("profile", ["paper", "authors"])
@pytest.mark.parametrize("made", [False, True], ids=["direct", "gym.make"])
@pytest.mark.parametrize("wrapper", list(WRAPPERS))
def test_check_env(wrapper, made, profile):
    """check_env passes on the raw env, each wrapper and the stack, on the paper's and the
    authors' scenario (float16 observations); with a spec (gym.make) it also rebuilds the wrapped
    env from its spec."""
    config = ScenarioConfig.from_profile(profile)
    env = gym.make(sumo_merge.ENV_ID, config=config) if made else SumoMergeEnv(config)
    try:
        wrapped = WRAPPERS[wrapper](env)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # check_env warns that the Box is not [-1, 1]
            check_env(wrapped, skip_render_check=True)
    finally:
        env.close()


def discrete_trace(env: gym.Env, seed: int, n_steps: int = 60) -> list:
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    trace = [obs]
    for _ in range(n_steps):
        obs, reward, terminated, truncated, info = env.step(int(rng.integers(6)))
        trace.append((obs, reward, info["ego_x_m"], info["ego_speed_mps"]))
        if terminated or truncated:
            break
    return trace


def test_wrapped_env_is_rebuilt_from_its_spec():
    config = ScenarioConfig(traffic="dense", max_episode_s=20.0, accel_clip="authors")
    env = DiscreteActions(
        BinnedObservation(gym.make(sumo_merge.ENV_ID, config=config), n_bins=5), "authors"
    )
    names = [w.name for w in env.spec.additional_wrappers]
    assert names == ["BinnedObservation", "DiscreteActions"]
    assert [w.kwargs for w in env.spec.additional_wrappers] == [
        {"n_bins": 5},
        {"variant": "authors"},
    ]
    try:
        first = discrete_trace(env, seed=8)
    finally:
        env.close()
    rebuilt = gym.make(env.spec)
    try:
        assert rebuilt.unwrapped.config == config
        assert (rebuilt.env.n_bins, rebuilt.variant) == (5, "authors")
        second = discrete_trace(rebuilt, seed=8)
    finally:
        rebuilt.close()
    assert len(first) == len(second) > 1
    np.testing.assert_array_equal(first[0], second[0])
    for (o1, *rest1), (o2, *rest2) in zip(first[1:], second[1:], strict=True):
        np.testing.assert_array_equal(o1, o2)
        assert rest1 == rest2
    again = env.spec.make()
    assert isinstance(again, DiscreteActions) and isinstance(again.env, BinnedObservation)
    again.close()


def test_the_spec_of_any_config_round_trips_through_json():
    """``env.spec.to_json()`` with a ScenarioConfig among gym.make's kwargs, read back by
    ``EnvSpec.from_json``, makes the same env again (the entry point takes the JSON's table)."""
    from gymnasium.envs.registration import EnvSpec

    config = ScenarioConfig.from_profile(
        "authors", fcd_path="runs/x.fcd.xml", reward="cautious", max_episode_s=5.0
    )
    env = DiscreteActions(gym.make(sumo_merge.ENV_ID, config=config), "authors")
    try:
        spec = EnvSpec.from_json(env.spec.to_json())
        rebuilt = gym.make(spec)
    finally:
        env.close()
    try:
        assert rebuilt.unwrapped.config == config
        assert isinstance(rebuilt, DiscreteActions) and rebuilt.variant == "authors"
        assert rebuilt.spec.to_json() == env.spec.to_json()
    finally:
        rebuilt.close()
    assert (
        sumo_merge.make_sumo_merge_env.metadata["render_modes"]
        == SumoMergeEnv.metadata["render_modes"]
    )


def test_gym_make_with_config_and_registration():
    assert sumo_merge.ENV_ID in gym.registry
    env = gym.make("SumoMerge-v0", config=ScenarioConfig(n_highway_cars=2, max_episode_s=5.0))
    try:
        obs, info = env.reset(seed=3)
        assert obs.shape == (12,) and obs.dtype == np.float32
        assert env.unwrapped.config.n_highway_cars == 2
        assert INFO_KEYS <= set(info)
    finally:
        env.close()


def test_spaces_and_geometry_from_the_network(make_env):
    env = make_env()
    assert env.action_space.shape == (2,)
    np.testing.assert_allclose(env.action_space.low, [-4.5, -0.1], rtol=1e-6)
    np.testing.assert_allclose(env.action_space.high, [4.5, 1.1], rtol=1e-6)
    assert env.observation_space.shape == (12,)
    assert (env.road_length_m, env.ramp_end_m, env.merge_start_m) == (263.0, 213.0, 65.0)


def test_close_twice_and_second_live_env_refused(make_env):
    env = make_env()
    env.reset(seed=0)
    other = SumoMergeEnv()
    with pytest.raises(RuntimeError, match="one simulation per process"):
        other.reset(seed=0)
    env.close()
    env.close()
    other.reset(seed=0)  # free again once the first is closed
    other.close()
    other.close()


def test_step_before_reset_and_after_end_raises(make_env):
    env = make_env(n_highway_cars=0)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(act())
    start(env, ego_lane="highway", ego_x_m=255.0, ego_speed_mps=20.0)
    terminated = False
    while not terminated:
        _, _, terminated, _, _ = env.step(act())
    with pytest.raises(RuntimeError, match="reset"):
        env.step(act())


@pytest.mark.parametrize(
    "bad", [np.array([np.nan, 0.0]), np.array([0.0, np.inf]), np.zeros(3), np.zeros((1, 2)), "x"]
)
def test_bad_actions_raise(make_env, bad):
    env = make_env()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(bad)


def test_actions_outside_the_box_are_clipped(make_env):
    env = make_env(n_highway_cars=0)
    results = []
    for a in (4.5, 100.0):
        start(env, ego_lane="highway", ego_x_m=10.0, ego_speed_mps=10.0)
        *_, info = env.step([a, 5.0])  # a plain list is accepted too
        results.append((info["ego_x_m"], info["ego_speed_mps"]))
    assert results[0] == results[1]


def test_info_keys_every_step_and_reward_is_weighted_sum(make_env):
    env = make_env(reward=sumo_merge.RewardWeights(collision=7.0, headway=2.0, speed=3.0))
    _, info = env.reset(seed=1)
    assert INFO_KEYS <= set(info)
    w = env.config.reward
    for _ in range(30):
        _, reward, terminated, truncated, info = env.step(act(0.5, 0.0))
        assert INFO_KEYS <= set(info)
        t = info["reward_terms"]
        assert set(t) == {"collision", "headway", "speed", "not_merged"}
        expected = (
            t["collision"] * w.collision
            + t["headway"] * w.headway
            + t["speed"] * w.speed
            + t["not_merged"] * w.not_merged
        )
        assert reward == pytest.approx(expected, abs=1e-12)
        if terminated or truncated:
            break


def test_front_gap_m_is_the_bumper_gap_to_the_car_ahead_at_any_distance(make_env):
    """info["front_gap_m"]: the observation's front car, uncapped; inf on the ramp or alone."""
    env = make_env(n_highway_cars=0)
    v = 12.0
    cars = ((100.0 + L + 45.0, 9.0), (100.0 + L + 80.0, 9.0), (90.0, 12.0))
    obs, info = start(env, ego_lane="highway", ego_x_m=100.0, ego_speed_mps=v, highway=cars)
    assert info["front_gap_m"] == pytest.approx(45.0, abs=1e-9)  # the nearest car ahead
    assert obs[IDX["front_gap"]] == 1.0  # beyond d_max for the observation
    for _ in range(40):
        obs, _, terminated, _, info = env.step(act(0.0))
        assert not terminated
        (x_front, _), *_ = sorted(c for c in env.highway_cars if c[0] >= info["ego_x_m"])
        assert info["front_gap_m"] == pytest.approx(x_front - L - info["ego_x_m"], abs=1e-9)
        seen = obs[IDX["front_gap"]] * D_MAX
        assert seen == pytest.approx(min(info["front_gap_m"], D_MAX), rel=1e-5)
    _, info = start(env, ego_lane="highway", ego_x_m=100.0, ego_speed_mps=v, highway=((90.0, v),))
    assert info["front_gap_m"] == math.inf  # only a car behind
    _, info = start(env, ego_x_m=100.0, ego_speed_mps=v, highway=((130.0, v),))
    assert info["front_gap_m"] == math.inf  # on the ramp: the highway car is beside, not ahead
    _, _, _, _, info = env.step(act(0.0, 1.0))  # merge: now it is ahead
    ((x_car, _),) = env.highway_cars
    assert info["merged"] and info["front_gap_m"] == pytest.approx(x_car - L - info["ego_x_m"])


def test_front_gap_m_is_the_observation_s_front_car_in_dense_traffic(make_env):
    """Step by step in the authors' traffic: the nearest car at or past the ego's front, as
    :func:`sumo_merge.observation.neighbours` finds it for the observation."""
    env = make_env(ScenarioConfig.from_profile("authors"))
    highway_steps = 0
    for seed in (0, 1, 2):
        _, info = env.reset(seed=seed)
        done = False
        while not done:
            _, _, terminated, truncated, info = env.step(act(0.3, 1.0))
            done = terminated or truncated
            if not info["merged"]:
                assert info["front_gap_m"] == math.inf
                continue
            highway_steps += 1
            xs = [x for x, _ in env.highway_cars]
            ahead, _, _ = neighbours(info["ego_x_m"], xs, L, L)
            expected = math.inf if ahead < 0 else xs[ahead] - L - info["ego_x_m"]
            assert info["front_gap_m"] == expected
    assert highway_steps > 10


# --------------------------------------------------------------------------- kinematics


@pytest.mark.parametrize("accel", [1.0, -0.5, 2.5])
def test_constant_acceleration_positions_exact(make_env, accel):
    env = make_env(n_highway_cars=0)
    x0, v0 = 5.0, 10.0
    start(env, ego_lane="highway", ego_x_m=x0, ego_speed_mps=v0)
    for k in range(1, 60):
        _, _, terminated, _, info = env.step(act(accel))
        t = k * DT
        assert info["ego_x_m"] == pytest.approx(x0 + v0 * t + 0.5 * accel * t * t, abs=1e-9)
        assert info["ego_speed_mps"] == pytest.approx(v0 + accel * t, abs=1e-9)
        assert info["sim_time_s"] == pytest.approx(t, abs=1e-12)
        assert not terminated


@pytest.mark.parametrize(
    ("v0", "accel", "bound"),
    [(3.2, -4.5, V_MIN), (29.0, 4.5, V_MAX)],
    ids=["v_min binds", "v_max binds"],
)
def test_speed_clip_uses_the_effective_acceleration(make_env, v0, accel, bound):
    env = make_env(n_highway_cars=0)
    x, v = 20.0, v0
    start(env, ego_lane="highway", ego_x_m=x, ego_speed_mps=v)
    for _ in range(5):
        _, _, _, _, info = env.step(act(accel))
        v_new = min(max(v + accel * DT, V_MIN), V_MAX)
        a_eff = (v_new - v) / DT
        x = x + v * DT + 0.5 * a_eff * DT * DT
        v = v_new
        assert info["ego_speed_mps"] == pytest.approx(v, abs=1e-9)
        assert info["ego_x_m"] == pytest.approx(x, abs=1e-9)
    assert v == bound


def test_min_speed_zero_lets_the_ego_stop(make_env):
    env = make_env(n_highway_cars=0, min_speed_mps=0.0)
    start(env, ego_lane="highway", ego_x_m=20.0, ego_speed_mps=1.0)
    for _ in range(5):
        _, _, _, _, info = env.step(act(-4.5))
    assert info["ego_speed_mps"] == 0.0
    # 1 -> 0.55 -> 0.1 -> 0 m/s; the last step brakes at the effective -1 m/s^2
    travelled = DT * ((1.0 + 0.55) / 2 + (0.55 + 0.1) / 2 + (0.1 + 0.0) / 2)
    assert info["ego_x_m"] == pytest.approx(20.0 + travelled, abs=1e-9)


# --------------------------------------------------------------------------- observation


def test_observation_empty_road(make_env):
    env = make_env(n_highway_cars=0)
    v = 12.0
    obs, _ = start(env, ego_lane="highway", ego_x_m=100.0, ego_speed_mps=v)
    e = v / SPAN
    expected = [(v - V_MIN) / SPAN, 1, 0, 0, e, 1, e, 1, e, 1, e, 1]
    np.testing.assert_allclose(obs, np.float32(expected), rtol=1e-6)


@pytest.mark.parametrize(
    ("gap", "seen"), [(20.0, True), (29.9, True), (30.0, False), (31.0, False)]
)
def test_observation_leader_within_and_beyond_range(make_env, gap, seen):
    env = make_env(n_highway_cars=0)
    v, v_lead = 12.0, 9.0
    obs, _ = start(
        env,
        ego_lane="highway",
        ego_x_m=100.0,
        ego_speed_mps=v,
        highway=((100.0 + L + gap, v_lead),),
    )
    if seen:
        assert obs[IDX["front_gap"]] == pytest.approx(gap / D_MAX, rel=1e-6)
        assert obs[IDX["front_rel_speed"]] == pytest.approx((v_lead - v) / SPAN, rel=1e-6)
    else:
        assert obs[IDX["front_gap"]] == 1.0
        assert obs[IDX["front_rel_speed"]] == pytest.approx(v / SPAN, rel=1e-6)


def test_observation_rear_vehicle_on_highway(make_env):
    env = make_env(n_highway_cars=0)
    obs, _ = start(
        env, ego_lane="highway", ego_x_m=100.0, ego_speed_mps=10.0, highway=((85.0, 11.0),)
    )
    assert obs[IDX["rear_gap"]] == pytest.approx((100.0 - L - 85.0) / D_MAX, rel=1e-6)
    assert obs[IDX["rear_rel_speed"]] == pytest.approx(1.0 / SPAN, rel=1e-6)
    assert obs[IDX["front_left_gap"]] == 1.0 and obs[IDX["rear_left_gap"]] == 1.0


def test_observation_ramp_end_is_a_zero_speed_leader(make_env):
    env = make_env(n_highway_cars=0)
    v = 8.0
    obs, info = start(env, ego_x_m=200.0, ego_speed_mps=v)
    assert info["ego_lane"] == "ramp"
    assert obs[IDX["on_ramp"]] == 1.0 and obs[IDX["on_highway"]] == 0.0
    assert obs[IDX["merge_legal"]] == 1.0
    assert obs[IDX["front_gap"]] == pytest.approx(13.0 / D_MAX, rel=1e-6)
    assert obs[IDX["front_rel_speed"]] == pytest.approx(-v / SPAN, rel=1e-6)
    obs, _ = start(env, ego_x_m=100.0, ego_speed_mps=v)  # ramp end 113 m away: not seen
    assert obs[IDX["front_gap"]] == 1.0
    assert obs[IDX["front_rel_speed"]] == pytest.approx(v / SPAN, rel=1e-6)


def test_observation_merge_legal_flag(make_env):
    env = make_env(n_highway_cars=0)
    assert start(env, ego_x_m=64.0)[0][IDX["merge_legal"]] == 0.0
    assert start(env, ego_x_m=65.0)[0][IDX["merge_legal"]] == 1.0
    assert start(env, ego_lane="highway", ego_x_m=100.0)[0][IDX["merge_legal"]] == 0.0


def test_observation_front_left_and_rear_left_on_the_ramp(make_env):
    env = make_env(n_highway_cars=0)
    obs, _ = start(
        env,
        ego_x_m=70.0,
        ego_speed_mps=10.0,
        highway=((90.0, 12.0), (60.0, 8.0), (120.0, 9.0), (20.0, 9.0)),
    )
    assert obs[IDX["front_left_gap"]] == pytest.approx((90.0 - L - 70.0) / D_MAX, rel=1e-6)
    assert obs[IDX["front_left_rel_speed"]] == pytest.approx(2.0 / SPAN, rel=1e-6)
    assert obs[IDX["rear_left_gap"]] == pytest.approx((70.0 - L - 60.0) / D_MAX, rel=1e-6)
    assert obs[IDX["rear_left_rel_speed"]] == pytest.approx(-2.0 / SPAN, rel=1e-6)
    # nothing behind on the ramp
    assert obs[IDX["rear_gap"]] == 1.0


def test_side_by_side_car_shows_gap_zero_and_is_no_collision(make_env):
    env = make_env(n_highway_cars=0)
    obs, _ = start(env, ego_x_m=70.0, ego_speed_mps=10.0, highway=((72.0, 10.0),))
    assert obs[IDX["front_left_gap"]] == 0.0
    _, _, terminated, _, info = env.step(act())
    assert not terminated and not info["collision"]


def test_binned_observation_is_the_bin_centre(make_env):
    env = BinnedObservation(make_env(n_highway_cars=0))
    obs, _ = env.reset(
        seed=0,
        options={
            "initial_state": InitialState(ego_lane="highway", ego_x_m=100.0, ego_speed_mps=12.0)
        },
    )
    k = min(math.floor((12.0 - V_MIN) / SPAN * 10), 9)
    assert obs[IDX["speed"]] == pytest.approx((k + 0.5) / 10, rel=1e-6)
    assert obs[IDX["on_highway"]] == 1.0 and obs[IDX["on_ramp"]] == 0.0
    assert env.observation_space.contains(obs)


# --------------------------------------------------------------------------- episode ends


def test_rear_end_collision(make_env):
    env = make_env(n_highway_cars=0)
    start(env, ego_lane="highway", ego_x_m=50.0, ego_speed_mps=20.0, highway=((70.0, 5.0),))
    for _ in range(50):
        _, reward, terminated, truncated, info = env.step(act(2.0))
        if terminated:
            break
    assert terminated and not truncated
    assert info["collision"] and not info["finished"]
    assert info["reward_terms"]["collision"] == -1.0
    assert reward <= -1000.0
    # the overlap is real: the ego's front is past the car's rear
    assert info["ego_x_m"] > 70.0 - L


def test_highway_car_rear_ends_a_slow_ego_collision(make_env):
    env = make_env(n_highway_cars=0, min_speed_mps=0.0)
    # a fast car 1 m behind: even hard braking cannot save it
    start(env, ego_lane="highway", ego_x_m=100.0, ego_speed_mps=0.0, highway=((94.0, 20.0),))
    _, _, terminated, _, info = env.step(act(0.0))
    assert terminated and info["collision"]


def test_merge_into_an_occupied_spot_is_a_collision(make_env):
    env = make_env(n_highway_cars=0)
    start(env, ego_x_m=100.0, ego_speed_mps=10.0, highway=((102.0, 10.0),))
    _, _, terminated, _, info = env.step(act(0.0, 1.0))
    assert info["merged"] and info["ego_lane"] == "highway"
    assert terminated and info["collision"]


def test_merge_into_a_free_gap_is_fine(make_env):
    env = make_env(n_highway_cars=0)
    start(env, ego_x_m=100.0, ego_speed_mps=10.0, highway=((130.0, 10.0), (80.0, 10.0)))
    obs, _, terminated, _, info = env.step(act(0.0, 1.0))
    assert info["merged"] and not terminated
    assert info["reward_terms"]["not_merged"] == 0.0
    assert obs[IDX["on_highway"]] == 1.0


def test_ramp_end_reached_unmerged_is_a_collision(make_env):
    env = make_env(n_highway_cars=0)
    start(env, ego_x_m=190.0, ego_speed_mps=20.0)
    steps = 0
    terminated = False
    while not terminated:
        _, _, terminated, _, info = env.step(act(0.0, 0.0))
        steps += 1
    assert info["collision"] and not info["finished"]
    assert info["ego_lane"] == "ramp"
    assert info["ego_x_m"] == pytest.approx(213.0, abs=1e-9)  # SUMO stops it at the dead end
    assert steps == math.ceil(23.0 / (20.0 * DT))
    assert info["reward_terms"]["collision"] == -1.0


def test_merge_in_the_last_metre_of_the_ramp_is_a_merge(make_env):
    env = make_env(n_highway_cars=0)
    start(env, ego_x_m=212.5, ego_speed_mps=20.0)
    _, _, terminated, _, info = env.step(act(0.0, 1.0))
    assert info["merged"] and not terminated
    assert info["ego_x_m"] == pytest.approx(214.5, abs=1e-9)


def test_finish_at_the_road_end(make_env):
    env = make_env(n_highway_cars=0)
    start(env, ego_lane="highway", ego_x_m=240.0, ego_speed_mps=20.0)
    steps = 0
    terminated = False
    while not terminated:
        _, _, terminated, truncated, info = env.step(act())
        steps += 1
    assert info["finished"] and not info["collision"] and not truncated
    assert steps == math.ceil(23.0 / 2.0)
    assert info["ego_x_m"] >= 263.0


def test_truncation_after_max_episode_s(make_env):
    env = make_env(n_highway_cars=0, max_episode_s=1.0)
    start(env, ego_lane="highway", ego_x_m=0.0, ego_speed_mps=3.0)
    for k in range(1, 11):
        _, _, terminated, truncated, info = env.step(act())
        assert not terminated
        assert truncated == (k == 10)
    assert not info["finished"]


def test_default_time_limit_is_1000_steps(make_env):
    env = make_env(n_highway_cars=0, min_speed_mps=0.0)
    start(env, ego_lane="highway", ego_x_m=0.0, ego_speed_mps=0.0)  # parked: never finishes
    steps = 0
    truncated = terminated = False
    while not (truncated or terminated):
        _, _, terminated, truncated, info = env.step(act(-1.0))
        steps += 1
    assert truncated and steps == 1000 and info["sim_time_s"] == pytest.approx(100.0)


# --------------------------------------------------------------------------- merging


def test_merge_request_before_the_merge_zone_is_ignored(make_env):
    env = make_env(n_highway_cars=0)
    start(env, ego_x_m=50.0, ego_speed_mps=10.0)
    merged_at = None
    for _ in range(30):
        x_before = env.unwrapped._ego_x
        _, _, _, _, info = env.step(act(0.0, 1.0))
        if info["merged"]:
            merged_at = x_before
            break
    assert merged_at is not None and merged_at >= 65.0
    assert merged_at < 66.0  # the first legal step


def test_probabilistic_merge_rate(make_env):
    env = make_env(n_highway_cars=0)
    merges = 0
    trials = 400
    for seed in range(trials):
        start(env, seed=seed, ego_x_m=100.0, ego_speed_mps=10.0)
        _, _, _, _, info = env.step(act(0.0, 0.3))
        merges += info["merged"]
    assert abs(merges / trials - 0.3) < 4 * math.sqrt(0.3 * 0.7 / trials)


@pytest.mark.parametrize("lane_p", [0.0, -0.1])
def test_no_merge_at_or_below_zero_probability(make_env, lane_p):
    env = make_env(n_highway_cars=0)
    start(env, ego_x_m=100.0, ego_speed_mps=10.0)
    for _ in range(20):
        _, _, _, _, info = env.step(act(0.0, lane_p))
        assert not info["merged"]


def test_highway_cars_treat_the_merged_ego_as_leader(make_env):
    env = make_env(n_highway_cars=0)
    # car 3 m behind the ego's rear after the merge: Algorithm 1 must hard-brake for the ego
    obs, _ = start(env, ego_x_m=100.0, ego_speed_mps=10.0, highway=((92.0, 10.0),))
    obs, _, terminated, _, _ = env.step(act(0.0, 1.0))
    assert not terminated and obs[IDX["on_highway"]] == 1.0
    rel_before = obs[IDX["rear_rel_speed"]] * SPAN
    obs, _, _, _, _ = env.step(act(0.0, 0.0))
    rel_after = obs[IDX["rear_rel_speed"]] * SPAN
    # Hard-Decelerate: at least 2 m/s^2 for one step
    assert rel_after <= rel_before - 2.0 * DT + 1e-9


def test_highway_cars_never_change_lane_and_keep_order(make_env):
    env = make_env(traffic="paper")
    env.reset(seed=5)
    for _ in range(200):
        _, _, terminated, truncated, _ = env.step(act(0.3, 0.0))
        xs = env._hw_x
        assert xs == sorted(xs, reverse=True)
        if terminated or truncated:
            break


# --------------------------------------------------------------------------- presets, seeding, FCD


def test_paper_preset_initial_state(make_env):
    env = make_env()
    xs0 = []
    for seed in range(50):
        _, info = env.reset(seed=seed)
        assert info["ego_x_m"] == 0.0 and info["ego_lane"] == "ramp"
        assert V_MIN <= info["ego_speed_mps"] <= V_MAX
        xs = sorted(env._hw_x)
        assert len(xs) == 5
        for i, x in enumerate(xs):
            assert abs(x - (50.0 * i + 23.28)) < 6.0
        xs0.append(xs[0])
    assert np.mean(xs0) == pytest.approx(23.28, abs=0.5)


def test_dense_preset_fills_the_road_and_feeds_it(make_env, tmp_path):
    fcd = tmp_path / "dense.fcd.xml"
    env = make_env(traffic="dense", fcd_path=fcd)
    env.reset(seed=2)
    n0 = len(env._hw_ids)
    assert 10 <= n0 <= 12
    for _ in range(300):
        _, _, terminated, truncated, _ = env.step(act(-2.0, 0.0))  # stay on the ramp, slowly
        if terminated or truncated:
            break
    env.close()
    df = read_fcd(fcd)
    highway = df[df["role"] == "highway"]
    assert highway["vehicle_id"].nunique() > n0  # cars entered
    entries = highway.groupby("vehicle_id")["x_m"].first()
    assert (entries.drop([f"hw.{i}" for i in range(n0)]) == 0.0).all()
    assert highway["x_m"].max() < 263.0  # cars leave at the road end


def run_episode(env: SumoMergeEnv, seed: int, n_steps: int = 150):
    rng = np.random.default_rng(123)
    obs, info = env.reset(seed=seed)
    trace = [(obs.copy(), 0.0, info["ego_x_m"], info["ego_speed_mps"])]
    for _ in range(n_steps):
        obs, reward, terminated, truncated, info = env.step(
            rng.uniform([-2.0, -0.1], [3.0, 0.3]).astype(np.float32)
        )
        trace.append((obs.copy(), reward, info["ego_x_m"], info["ego_speed_mps"]))
        if terminated or truncated:
            break
    return trace, list(env._hw_x)


def assert_same_trace(a, b):
    assert len(a[0]) == len(b[0])
    for (o1, r1, x1, v1), (o2, r2, x2, v2) in zip(a[0], b[0], strict=True):
        np.testing.assert_array_equal(o1, o2)
        assert (r1, x1, v1) == (r2, x2, v2)
    assert a[1] == b[1]


@pytest.mark.parametrize("traffic", ["paper", "dense"])
def test_seeded_determinism_trajectory_and_fcd_bytes(tmp_path, traffic):
    fcd = tmp_path / "run.fcd.xml"
    traces, contents = [], []
    for _ in range(2):
        env = SumoMergeEnv(ScenarioConfig(traffic=traffic, fcd_path=fcd))
        try:
            traces.append(run_episode(env, seed=11))
            traces.append(run_episode(env, seed=12))
        finally:
            env.close()
        contents.append(fcd.read_bytes())
    assert_same_trace(traces[0], traces[2])
    assert_same_trace(traces[1], traces[3])
    assert contents[0] == contents[1]
    assert b"<vehicle" in contents[0]
    # a different seed gives a different episode
    assert traces[0][0][0][2] == traces[1][0][0][2] == 0.0
    assert traces[0][1] != traces[1][1]


def test_same_seed_on_a_running_env_repeats_the_episode(make_env):
    env = make_env()
    first = run_episode(env, seed=4)
    run_episode(env, seed=5)
    assert_same_trace(first, run_episode(env, seed=4))


def test_fcd_has_episode_numbers_and_ids(tmp_path):
    fcd = tmp_path / "two.fcd.xml"
    env = SumoMergeEnv(ScenarioConfig(fcd_path=fcd))
    try:
        for seed in (0, 1):
            env.reset(seed=seed)
            for _ in range(20):
                env.step(act(0.0, 0.0))
    finally:
        env.close()
    df = read_fcd(fcd, lane_roles=env.geometry.lane_roles)
    assert sorted(df["episode"].dropna().unique().tolist()) == [0, 1]
    assert set(df["role"]) == {"ego", "highway"}
    ego = df[df["vehicle_id"] == "ego"]
    assert (ego["lane_role"] == "ramp").all()
    assert len(ego) == 2 * 21  # inserted state + 20 steps, per episode
    # FCD x is the road position: the ego starts each episode at 0 m
    assert ego.groupby("episode")["x_m"].min().tolist() == [0.0, 0.0]
    assert b"generated on (time blanked)" in fcd.read_bytes()[:300]


@pytest.mark.slow
def test_soak_20000_resets(make_env):
    env = make_env()
    env.reset(seed=0)
    for i in range(20_000):
        env.reset()
        if i % 997 == 0:
            env.step(act(1.0, 1.0))
    assert env.episode == 20_000


def test_traci_interface_gives_the_libsumo_trajectory(tmp_path):
    """The socket backend (the one sumo-gui needs) runs the same code path: same trajectory."""
    traces = []
    for interface in ("libsumo", "traci"):
        env = SumoMergeEnv(ScenarioConfig(sumo_interface=interface))
        try:
            traces.append(run_episode(env, seed=21, n_steps=80))
        finally:
            env.close()
    assert_same_trace(traces[0], traces[1])


def test_traci_env_may_run_beside_a_libsumo_env():
    lib = SumoMergeEnv()
    sock = SumoMergeEnv(ScenarioConfig(sumo_interface="traci"))
    try:
        lib.reset(seed=0)
        sock.reset(seed=0)
        lib.step(act())
        sock.step(act())
    finally:
        sock.close()
        lib.close()


@pytest.mark.parametrize(
    ("state", "field"),
    [
        (InitialState(ego_x_m=213.0), "ego_x_m"),
        (InitialState(ego_x_m=-1.0), "ego_x_m"),
        (InitialState(ego_speed_mps=40.0), "ego_speed_mps"),
        (InitialState(ego_lane="shoulder"), "ego_lane"),
        (InitialState(highway=((300.0, 9.0),)), r"highway\[0\] x_m"),
        (InitialState(highway=((30.0, math.nan),)), r"highway\[0\] speed_mps"),
    ],
)
def test_bad_initial_state_is_refused_and_the_env_stays_usable(make_env, state, field):
    env = make_env(n_highway_cars=0)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=field):
        env.reset(options={"initial_state": state})
    with pytest.raises(ValueError, match="initial_state"):
        env.reset(options={"initial": state})
    _, info = start(env, ego_lane="highway", ego_x_m=10.0, ego_speed_mps=10.0)
    assert info["ego_x_m"] == 10.0


def test_bench_env_breakdown_times_sumo_s_own_calls_inside_env_steps():
    """``scripts/bench_env.py``'s breakdown wraps the libsumo calls the backend holds: each
    kind of call is seen, the vehicles are counted, and SUMO's calls are a part of the step."""
    bench_env = load_script("bench_env")
    breakdown = bench_env.step_breakdown(bench_env.BREAKDOWN_SCENARIOS["dense"], 300, 0)
    parts = [breakdown[f"{key}_us"] for key in ("sumo_step", "getters", "set_speed")]
    assert all(part > 0.0 for part in parts), breakdown
    assert breakdown["mean_vehicles"] > 5.0  # dense traffic: the ego and about a dozen cars
    assert 0.0 < sum(parts) < breakdown["env_us"]  # the env's Python costs something
    assert breakdown["steps_per_s_without_python"] == pytest.approx(1e6 / sum(parts))


def test_bench_env_sumo_drivers_loop_runs_the_profile_s_cars_uncommanded():
    """The bare loop of the SUMO-drivers comparison: the profile's network and vTypes, a dozen
    highway cars left to SUMO (its default speed mode), the inflow keeping the road filled."""
    bench_env = load_script("bench_env")
    seen: dict[str, int] = {}
    step = libsumo.simulationStep

    def counting_step() -> None:
        step()
        for vid in libsumo.vehicle.getIDList():
            seen[vid] = libsumo.vehicle.getSpeedMode(vid)

    libsumo_step, libsumo.simulationStep = libsumo.simulationStep, counting_step
    try:
        assert bench_env.sumo_drivers_bare_loop(600, 200, 0) > 0.0
    finally:
        libsumo.simulationStep = libsumo_step
    highway = {vid: mode for vid, mode in seen.items() if vid != "ego"}
    assert seen["ego"] == 0 and set(highway.values()) == {31}
    assert len(highway) > 12  # the initial column, then the inflow
    result = bench_env.sumo_drivers_comparison(300, 1, 0)
    assert result["env_steps_per_s"] > 0.0 and result["ratio_env_to_bare"] > 0.0
