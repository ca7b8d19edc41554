"""Highway cars per lane: SUMO's drivers changing lanes on a multi-lane highway, read from SUMO
every step (real libsumo, the netconvert-built two-lane network)."""

from __future__ import annotations

import hashlib
from pathlib import Path

import libsumo
import pytest

from sumo_merge import InitialState, ScenarioConfig, SumoMergeEnv
from sumo_merge.drivers import check_driver_models
from sumo_merge.episodes import run_episode
from sumo_merge.observation import OBSERVATION_NAMES
from sumo_merge.policies import reference_policy
from tests.sumo_merge.conftest import act, start

SLOT = {name: i for i, name in enumerate(OBSERVATION_NAMES)}

PAPER_SUMO_DRIVERS_FCD_SHA256 = "361c4c9d9f08506098641850b92f2795d12f55c0d8b7c3c947de0e61039a0789"
"""sha256 of the FCD body (from ``<fcd-export``) of :func:`paper_sumo_drivers_episodes`, written
by the env as it was before it read the highway per lane (one front-first column)."""


def two_lane(**overrides) -> ScenarioConfig:
    """The library's two-lane scenario (SUMO's Krauss/LC2013 drivers), with ``overrides``."""
    return ScenarioConfig.from_profile("two-lane", **overrides)


ALGORITHM1_ONLY = {"sumo_driver_fraction": 0.0}


def lane_changes(env: SumoMergeEnv, seed: int) -> tuple[set[str], dict[str, set[int]]]:
    """Run a seeded gap-acceptance episode; the cars whose lane changed, and every car's lanes."""
    lanes: dict[str, set[int]] = {}
    changed: set[str] = set()
    last: dict[str, int] = {}

    def on_step(obs, reward, info):
        for vid, lane in zip(env._hw_ids, env.highway_car_lanes, strict=True):
            lanes.setdefault(vid, set()).add(lane)
            if vid in last and last[vid] != lane:
                changed.add(vid)
            last[vid] = lane

    run_episode(env, reference_policy("gap_acceptance", env, seed), seed, on_step=on_step)
    return changed, lanes


def sumo_lane_indices(env: SumoMergeEnv) -> dict[str, int]:
    """Each highway car's lane as SUMO has it, counted from the rightmost highway lane."""
    rank = env._backend.lane_rank
    return {
        vid: rank.get(libsumo.vehicle.getLaneID(vid), -1)
        for vid, x in zip(env._hw_ids, env._hw_x, strict=True)
        if x >= 0.0
    }


# --------------------------------------------------------------------------- lane changes
def test_the_two_lane_profile_is_sumo_s_drivers_on_both_lanes():
    cfg = two_lane()
    assert (cfg.traffic, cfg.traffic_lanes, cfg.sumo_driver_fraction) == ("dense", "all", 1.0)
    vtypes = Path(cfg.vtype_file).read_text(encoding="utf-8")
    assert 'carFollowModel="Krauss" laneChangeModel="LC2013"' in vtypes
    check_driver_models(cfg.vtype_file)


@pytest.mark.sumo
def test_sumo_drivers_change_lanes_on_the_two_lane_highway(make_env):
    env = make_env(two_lane(traffic="dense"))
    changed = set()
    for seed in range(3):
        changed |= lane_changes(env, seed)[0]
    assert len(changed) > 0


@pytest.mark.sumo
def test_the_env_s_lanes_are_sumo_s_every_step(make_env):
    env = make_env(two_lane(traffic="dense"))
    env.reset(seed=1)
    seen_left = False
    for _ in range(200):  # on the ramp, short of its end
        *_, terminated, _, _ = env.step(act(0.0, 0.0))
        assert not terminated
        on_road = dict(zip(env._hw_ids, env.highway_car_lanes, strict=True))
        assert {vid: on_road[vid] for vid in sumo_lane_indices(env)} == sumo_lane_indices(env)
        xs = [x for x, _ in env.highway_cars]
        assert xs == sorted(xs, reverse=True)  # front-first over both lanes
        seen_left = seen_left or 1 in on_road.values()
    assert seen_left


@pytest.mark.sumo
def test_algorithm1_cars_in_a_mix_keep_their_lane(make_env):
    env = make_env(two_lane(traffic="paper", sumo_driver_fraction=0.5))
    cars = tuple((x, 9.0, lane) for x in (30.0, 60.0, 90.0, 120.0, 150.0) for lane in (0, 1))
    kept = 0
    for seed in range(3):
        start(env, seed=seed, ego_x_m=0.0, highway=cars)
        lanes = zip(env._hw_ids, env.highway_car_lanes, strict=True)
        algorithm1 = {v: lane for v, lane in lanes if v not in env._drivers.sumo_driven}
        assert 0 < len(algorithm1) < len(cars)
        for _ in range(200):
            *_, terminated, truncated, _ = env.step(act(0.5, 1.0))
            now = sumo_lane_indices(env)
            assert {v: now[v] for v in algorithm1 if v in now} == {
                v: algorithm1[v] for v in algorithm1 if v in now
            }
            kept += len([v for v in algorithm1 if v in now])
            if terminated or truncated:
                break
    assert kept > 0
    assert libsumo.vehicle.getLaneChangeMode(next(iter(algorithm1))) == 0


# --------------------------------------------------------------------------- traffic on every lane
@pytest.mark.sumo
def test_traffic_all_fills_every_lane_and_keeps_the_rightmost_column(make_env):
    """Lane 0's column is drawn first, from the very draws of the one-lane layout; the left
    lane's is a column of its own."""
    columns = {}
    for lanes in ("rightmost", "all"):
        env = make_env(two_lane(traffic="dense", traffic_lanes=lanes))
        _, info = env.reset(seed=7)
        cars = list(zip(env.highway_cars, env.highway_car_lanes, strict=True))
        columns[lanes] = (info["ego_speed_mps"], cars)
        env.close()
    ego_v, rightmost = columns["rightmost"]
    assert {lane for _, lane in rightmost} == {0}
    assert columns["all"][0] == ego_v
    by_lane = {k: [c for c, lane in columns["all"][1] if lane == k] for k in (0, 1)}
    assert by_lane[0] == [c for c, _ in rightmost]
    assert len(by_lane[1]) >= 8 and by_lane[1] != by_lane[0]


@pytest.mark.sumo
@pytest.mark.parametrize("fraction", [0.0, 1.0])
def test_every_lane_has_its_own_inflow(make_env, fraction):
    env = make_env(two_lane(traffic="dense", traffic_lanes="all", sumo_driver_fraction=fraction))
    env.reset(seed=2)
    first = set(env._hw_ids)
    entered: dict[str, int] = {}
    for _ in range(200):
        env.step(act(0.0, 0.0))
        for vid, lane in zip(env._hw_ids, env.highway_car_lanes, strict=True):
            if vid not in first:
                entered.setdefault(vid, lane)
    assert {0, 1} <= set(entered.values())
    cars = list(zip(env.highway_cars, env.highway_car_lanes, strict=True))
    for k in (0, 1):  # each lane fed from the road start
        assert 0.0 <= min(x for (x, _), lane in cars if lane == k) < 30.0


@pytest.mark.sumo
def test_algorithm1_alone_on_every_lane_keeps_its_lanes(make_env):
    env = make_env(two_lane(**ALGORITHM1_ONLY))
    changed, lanes = lane_changes(env, seed=3)
    assert not changed and {lane for seen in lanes.values() for lane in seen} == {0, 1}


def test_an_unknown_traffic_lanes_is_refused_naming_the_field():
    with pytest.raises(ValueError) as caught:
        ScenarioConfig(traffic_lanes="both")
    message = str(caught.value)
    assert "traffic_lanes" in message and "'both'" in message and "rightmost" in message
    assert "\n" not in message


def test_a_profile_s_unknown_traffic_lanes_names_the_file(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text('[scenario]\ntraffic_lanes = "both"\n', encoding="utf-8")
    with pytest.raises(ValueError, match=r"bad.toml.*traffic_lanes"):
        ScenarioConfig.from_profile(path)


# --------------------------------------------------------------------------- the observation
@pytest.mark.sumo
def test_the_left_slots_of_a_merged_ego_see_the_left_lane(make_env):
    env = make_env(two_lane(traffic="paper"))
    obs, _ = start(
        env, ego_lane="highway", ego_x_m=100.0, ego_speed_mps=9.0,
        highway=((112.0, 9.0, 1), (90.0, 9.0, 1)),
    )  # fmt: skip
    d_max = env.config.driver.observation_range_m
    assert obs[SLOT["front_gap"]] == obs[SLOT["rear_gap"]] == 1.0  # its own lane is empty
    assert obs[SLOT["front_left_gap"]] == pytest.approx((112.0 - 5.0 - 100.0) / d_max, abs=1e-4)
    assert obs[SLOT["rear_left_gap"]] == pytest.approx((100.0 - 5.0 - 90.0) / d_max, abs=1e-4)
    # the same cars on the ego's own lane are its front and rear
    obs, info = start(
        env, ego_lane="highway", ego_x_m=100.0, ego_speed_mps=9.0,
        highway=((112.0, 9.0, 0), (90.0, 9.0, 0)),
    )  # fmt: skip
    assert obs[SLOT["front_gap"]] == pytest.approx(7.0 / d_max, abs=1e-4)
    assert obs[SLOT["rear_gap"]] == pytest.approx(5.0 / d_max, abs=1e-4)
    assert obs[SLOT["front_left_gap"]] == obs[SLOT["rear_left_gap"]] == 1.0
    assert info["front_gap_m"] == pytest.approx(7.0)


@pytest.mark.sumo
def test_a_ramp_ego_sees_the_rightmost_lane_only(make_env):
    env = make_env(two_lane(traffic="paper"))
    obs, _ = start(env, ego_x_m=80.0, ego_speed_mps=9.0, highway=((95.0, 9.0, 1),))
    assert obs[SLOT["front_left_gap"]] == obs[SLOT["rear_left_gap"]] == 1.0
    obs, _ = start(env, ego_x_m=80.0, ego_speed_mps=9.0, highway=((95.0, 9.0, 0),))
    assert obs[SLOT["front_left_gap"]] < 1.0


@pytest.mark.sumo
def test_a_sumo_car_changing_into_the_ego_s_lane_becomes_its_leader(make_env):
    """LC2013 keeps right: the car ahead on the left lane moves into the ego's free lane."""
    env = make_env(two_lane(traffic="paper"))
    start(
        env, ego_lane="highway", ego_x_m=100.0, ego_speed_mps=8.0,
        highway=((115.0, 9.0, 1),),
    )  # fmt: skip
    for _ in range(150):
        obs, _, terminated, _, info = env.step(act(0.0, 0.0))
        assert not terminated
        if env.highway_car_lanes == (0,):
            break
    assert env.highway_car_lanes == (0,), "the car never changed to the ego's lane"
    x, ego_x = env.highway_cars[0][0], info["ego_x_m"]
    assert info["front_gap_m"] == pytest.approx(x - 5.0 - ego_x)
    assert obs[SLOT["front_gap"]] < 1.0 and obs[SLOT["front_left_gap"]] == 1.0


@pytest.mark.sumo
def test_a_sumo_car_changing_in_behind_the_ego_becomes_its_follower(make_env):
    env = make_env(two_lane(traffic="paper"))
    start(
        env, ego_lane="highway", ego_x_m=100.0, ego_speed_mps=9.0,
        highway=((92.0, 9.0, 1),),
    )  # fmt: skip
    vid = env._hw_ids[0]
    libsumo.vehicle.changeLane(vid, 1, 5.0)  # SUMO lane 1 of the merge edge: the rightmost
    for _ in range(30):
        obs, _, terminated, _, _ = env.step(act(0.0, 0.0))
        assert not terminated
        if env.highway_car_lanes == (0,):
            break
    assert env.highway_car_lanes == (0,)
    assert obs[SLOT["rear_gap"]] < 1.0 and obs[SLOT["rear_left_gap"]] == 1.0


# --------------------------------------------------------------------------- collisions
@pytest.mark.sumo
def test_the_env_s_collision_rule_is_the_ego_s_lane(make_env):
    env = make_env(two_lane(traffic="paper"))
    start(env, ego_lane="highway", ego_x_m=100.0, ego_speed_mps=9.0, highway=((102.0, 9.0, 1),))
    _, _, terminated, _, info = env.step(act(0.0, 0.0))
    assert not terminated and not info["collision"]  # side by side on two lanes
    start(env, ego_lane="highway", ego_x_m=100.0, ego_speed_mps=9.0, highway=((102.0, 9.0, 0),))
    _, _, terminated, _, info = env.step(act(0.0, 0.0))
    assert terminated and info["collision"] and info["collision_source"] in ("env", "both")


# --------------------------------------------------------------------------- the one-lane road
def paper_sumo_drivers_episodes(fcd: Path) -> bytes:
    env = SumoMergeEnv(ScenarioConfig.from_profile("paper-sumo-drivers", fcd_path=str(fcd)))
    try:
        for seed in (0, 1, 2):
            run_episode(env, reference_policy("gap_acceptance", env, seed), seed)
            run_episode(env, reference_policy("merge", env, seed), seed + 10)
    finally:
        env.close()
    data = fcd.read_bytes()
    return data[data.index(b"<fcd-export") :]


@pytest.mark.sumo
def test_paper_sumo_drivers_read_per_lane_keeps_its_fcd_bytes(tmp_path):
    """The per-lane step on the paper's one-lane road gives the very FCD of the one column."""
    body = paper_sumo_drivers_episodes(tmp_path / "run.fcd.xml")
    assert hashlib.sha256(body).hexdigest() == PAPER_SUMO_DRIVERS_FCD_SHA256


@pytest.mark.sumo
def test_seeded_two_lane_runs_give_the_same_fcd_bytes(tmp_path):
    contents = []
    for run in range(2):
        fcd = tmp_path / f"run{run}.fcd.xml"
        env = SumoMergeEnv(two_lane(traffic="dense", fcd_path=str(fcd)))
        try:
            for seed in (4, 5):
                run_episode(env, reference_policy("merge", env, seed), seed)
        finally:
            env.close()
        data = fcd.read_bytes()
        contents.append(data[data.index(b"<fcd-export") :])
    assert contents[0] == contents[1] and b'lane="merge_2"' in contents[0]


# --------------------------------------------------------------------------- bad input
@pytest.mark.sumo
def test_a_car_on_another_lane_is_refused_where_algorithm1_keeps_the_rightmost(make_env):
    env = make_env(two_lane(traffic_lanes="rightmost", **ALGORITHM1_ONLY))
    with pytest.raises(ValueError, match=r"^InitialState.highway: a car on lane > 0") as caught:
        start(env, highway=((50.0, 9.0, 1),))
    assert "\n" not in str(caught.value)


@pytest.mark.parametrize("lane", [2, -1, 1.0, "1"])
def test_a_lane_off_the_highway_is_refused(lane):
    env = SumoMergeEnv(two_lane())
    try:
        with pytest.raises(ValueError, match=r"^InitialState.highway\[0\] lane = .*: expected"):
            env.reset(options={"initial_state": InitialState(highway=((50.0, 9.0, lane),))})
    finally:
        env.close()


def test_a_car_of_four_numbers_is_refused():
    env = SumoMergeEnv(two_lane())
    try:
        with pytest.raises(ValueError, match=r"or \(x_m, speed_mps, lane\)$"):
            env.reset(options={"initial_state": InitialState(highway=((50.0, 9.0, 0, 1),))})
    finally:
        env.close()
