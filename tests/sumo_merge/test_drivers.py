"""Highway drivers: Algorithm 1 through speed commands or SUMO's own models, per car (real libsumo)."""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import libsumo
import numpy as np
import pytest

from sumo_merge import ScenarioConfig, SumoMergeEnv
from sumo_merge.config import scenario_profile
from sumo_merge.drivers import (
    SUMO_CAR_FOLLOW_MODELS,
    Algorithm1Driver,
    SumoDriver,
    check_driver_models,
)
from sumo_merge.network import ScenarioError
from sumo_merge.sumo_backend import sumo_options
from tests.sumo_merge.conftest import act, start

SUMO_DEFAULT_SPEED_MODE = 31
"""SUMO's speed mode of a car nobody commands (all safety checks on)."""
PROFILE = "paper-sumo-drivers"


def sumo_profile(**overrides) -> ScenarioConfig:
    return ScenarioConfig.from_profile(PROFILE, **overrides)


def speed_modes(env: SumoMergeEnv) -> dict[str, int]:
    """SUMO's speed mode of every highway car on the road now."""
    return {
        vid: libsumo.vehicle.getSpeedMode(vid)
        for vid, x in zip(env._hw_ids, env._hw_x, strict=True)
        if x >= 0.0
    }


# --------------------------------------------------------------------------- the choice
@pytest.mark.sumo
def test_by_default_every_highway_car_is_algorithm1_and_commanded(make_env):
    env = make_env(traffic="dense")
    env.reset(seed=0)
    assert env.config.sumo_driver_fraction == 0.0
    assert {type(env._drivers.driver_of(vid)) for vid in env._hw_ids} == {Algorithm1Driver}
    assert set(speed_modes(env).values()) == {0}
    assert not env._backend.detect_collisions  # SUMO's options as before: detection off
    opts = sumo_options(0.1, 0)
    assert opts[opts.index("--collision.action") + 1] == "none"


@pytest.mark.sumo
def test_fraction_one_leaves_every_highway_car_to_sumo(make_env):
    env = make_env(sumo_profile())
    env.reset(seed=0)
    modes = speed_modes(env)
    assert modes and set(modes.values()) == {SUMO_DEFAULT_SPEED_MODE}
    assert env._backend.detect_collisions
    assert {type(env._drivers.driver_of(vid)) for vid in env._hw_ids} == {SumoDriver}
    for _ in range(50):  # entering cars are SUMO's too, and stay on the highway lane
        *_, terminated, truncated, _ = env.step(act(0.0, 0.0))
        assert terminated is truncated is False
    assert set(speed_modes(env).values()) == {SUMO_DEFAULT_SPEED_MODE}
    assert env._next_car > len(modes)  # the inflow added cars
    lanes = {libsumo.vehicle.getLaneID(vid) for vid in speed_modes(env)}
    assert lanes <= {"approach_1", "merge_1", "exit_0"}


@pytest.mark.sumo
def test_a_sumo_car_follows_its_vtype_not_algorithm1(make_env):
    """Alone on the road, Algorithm 1 accelerates a car below v_nom by >= 0.25 m/s^2 every step;
    Krauss holds the car at its desired speed (speedFactor x 29.16 m/s, near 9 m/s)."""
    speeds = {}
    for fraction in (0.0, 1.0):
        env = make_env(sumo_profile(traffic="paper", sumo_driver_fraction=fraction))
        start(env, ego_x_m=0.0, highway=((100.0, 6.0),))
        trace = []
        for _ in range(100):
            env.step(act(0.0, 0.0))
            trace.append(env.highway_cars[0][1])
        speeds[fraction] = trace
        env.close()
    assert speeds[0.0][-1] > 9.0  # Algorithm 1: up to v_nom and beyond by its Maintain draws
    sumo = speeds[1.0]
    assert all(b >= a - 0.6 for a, b in itertools.pairwise(sumo))  # Krauss' dawdling
    assert 8.0 < np.mean(sumo[-30:]) < 10.5 and np.std(sumo[-30:]) < 0.5


@pytest.mark.sumo
def test_a_sumo_car_brakes_for_the_merged_ego_and_does_not_hit_it(make_env):
    env = make_env(sumo_profile(traffic="paper"))
    start(env, ego_x_m=100.0, ego_speed_mps=5.0, highway=((85.0, 9.0),))
    _, _, terminated, _, info = env.step(act(0.0, 1.0))  # merge 10 m ahead of the car
    assert info["merged"] and not terminated
    for _ in range(60):
        _, _, terminated, _, info = env.step(act(0.0, 0.0))
        assert not info["collision"], info
    assert env.highway_cars[0][1] < 6.0  # it slowed to the ego's 5 m/s


@pytest.mark.sumo
def test_mixed_fraction_assigns_drivers_per_car_reproducibly(make_env):
    env = make_env(traffic="dense", sumo_driver_fraction=0.5)
    env.reset(seed=3)
    first = (list(env._hw_ids), set(env._drivers.sumo_driven))
    modes = speed_modes(env)
    assert {modes[v] for v in first[1] if v in modes} <= {SUMO_DEFAULT_SPEED_MODE}
    assert {modes[v] for v in modes if v not in first[1]} == {0}
    assert 0 < len(first[1]) < len(first[0])
    for _ in range(30):
        env.step(act(0.0, 0.0))
    env.reset(seed=3)
    assert (list(env._hw_ids), set(env._drivers.sumo_driven)) == first
    draws = {frozenset(env._drivers.sumo_driven)}
    for _ in range(5):
        env.reset()
        draws.add(frozenset(env._drivers.sumo_driven))
    assert len(draws) > 1


@pytest.mark.sumo
@pytest.mark.parametrize("fraction", [0.5, 1.0])
def test_sumo_drivers_leave_the_env_s_random_stream_untouched(make_env, fraction):
    """The same seed gives the same initial traffic whoever drives it, and the ego's own merge
    draws come from the same stream."""
    states = {}
    for f in (0.0, fraction):
        env = make_env(traffic="dense", sumo_driver_fraction=f)
        _, info = env.reset(seed=21)
        states[f] = (env.highway_cars, info["ego_speed_mps"], env.np_random.random())
        env.close()
    assert states[0.0] == states[fraction]


# --------------------------------------------------------------------------- collisions
@pytest.mark.sumo
def test_a_rear_end_into_a_sumo_car_is_seen_by_both_rules(make_env):
    env = make_env(sumo_profile(traffic="paper"))
    start(env, ego_lane="highway", ego_x_m=40.0, ego_speed_mps=20.0, highway=((50.0, 5.0),))
    for _ in range(20):
        _, _, terminated, _, info = env.step(act(4.5, 0.0))
        if terminated:
            break
    assert info["collision"] and info["collision_source"] == "both"


@pytest.mark.sumo
def test_without_sumo_drivers_the_env_s_rule_alone_decides(make_env):
    env = make_env(traffic="paper")
    start(env, ego_lane="highway", ego_x_m=40.0, ego_speed_mps=20.0, highway=((50.0, 5.0),))
    for _ in range(20):
        _, _, terminated, _, info = env.step(act(4.5, 0.0))
        if terminated:
            break
    assert info["collision"] and info["collision_source"] == "env"


# --------------------------------------------------------------------------- the profile
def test_the_profile_ships_its_vtypes_next_to_it():
    table, _ = scenario_profile(PROFILE)
    path = Path(table["vtype_file"])
    assert path.is_absolute() and path.is_file()
    check_driver_models(path)
    cfg = sumo_profile()
    assert (cfg.traffic, cfg.sumo_driver_fraction, cfg.vtype_file) == ("dense", 1.0, str(path))
    assert 'carFollowModel="Krauss"' in path.read_text(encoding="utf-8")


def test_a_user_s_scenario_folder_of_sumo_drivers_reads_its_own_vtypes(tmp_path, monkeypatch):
    table, _ = scenario_profile(PROFILE)
    folder = tmp_path / "mine"
    folder.mkdir()
    (folder / "types.add.xml").write_bytes(Path(table["vtype_file"]).read_bytes())
    (folder / "scenario.toml").write_text(
        '[scenario]\nsumo_driver_fraction = 1.0\nvtype_file = "types.add.xml"\n'
    )
    monkeypatch.chdir(Path(__file__).parent)  # not the folder
    cfg = ScenarioConfig.from_profile(folder)
    assert Path(cfg.vtype_file) == (folder / "types.add.xml").resolve()
    check_driver_models(cfg.vtype_file)


@pytest.mark.sumo
def test_the_profile_keeps_the_paper_s_speed_and_headway(make_env):
    """Mean speed 9.01 m/s and front-to-front headway 23.28 m of NGSIM (paper III-A), measured
    on the road over seeded episodes of an ego that merges at once."""
    env = make_env(sumo_profile())
    speeds, headways = [], []
    for seed in range(4):
        env.reset(seed=seed)
        while True:
            *_, terminated, truncated, _ = env.step(act(0.0, 1.0))
            cars = [c for c in env.highway_cars if 0.0 <= c[0] <= env.road_length_m]
            speeds += [v for _, v in cars]
            headways += [a[0] - b[0] for a, b in itertools.pairwise(cars)]
            if terminated or truncated:
                break
    assert abs(np.mean(speeds) - 9.01) < 0.5
    assert abs(np.mean(headways) - 23.28) < 1.5


# --------------------------------------------------------------------------- bad input
def _vtypes(tmp_path: Path, highway: str) -> Path:
    path = tmp_path / "types.add.xml"
    path.write_text(
        "<additional>\n"
        '    <vType id="ego" length="5" minGap="0" sigma="0"/>\n'
        f"    {highway}\n"
        "</additional>\n",
        encoding="utf-8",
    )
    return path


@pytest.mark.parametrize(
    ("highway", "expected"),
    [
        (
            '<vType id="highway" length="5" carFollowModel="Kraus"/>',
            "vType 'highway' (line 3): carFollowModel = 'Kraus': expected one of ['Krauss'",
        ),
        (
            '<vType id="highway" length="5" carFollowModel="idm"/>',
            "carFollowModel = 'idm': expected one of",
        ),
        (
            '<vType id="highway" length="5" laneChangeModel="LC2014"/>',
            "vType 'highway' (line 3): laneChangeModel = 'LC2014': expected one of ['default'",
        ),
        (
            '<vType id="highway" length="5"><carFollowing-Foo tau="1"/></vType>',
            "vType 'highway' (line 3): <carFollowing-Foo>: car-following model = 'Foo'",
        ),
    ],
)
def test_an_unknown_driver_model_is_refused_before_sumo_starts(tmp_path, highway, expected):
    path = _vtypes(tmp_path, highway)
    with pytest.raises(ScenarioError) as caught:
        SumoMergeEnv(ScenarioConfig(vtype_file=path, sumo_driver_fraction=1.0))
    message = str(caught.value)
    assert message.startswith(f"{path}: ") and expected in message and "\n" not in message
    # and it is refused whatever drives the cars: SUMO would not start on it either
    with pytest.raises(ScenarioError):
        SumoMergeEnv(ScenarioConfig(vtype_file=path))


@pytest.mark.parametrize("model", SUMO_CAR_FOLLOW_MODELS[:4] + ("IDM", "EIDM", "W99"))
def test_sumo_s_own_model_names_are_accepted(tmp_path, model):
    check_driver_models(_vtypes(tmp_path, f'<vType id="highway" carFollowModel="{model}"/>'))


@pytest.mark.parametrize("value", [-0.1, 1.5, math.nan, math.inf, "half", None])
def test_a_fraction_outside_0_1_is_refused(value):
    with pytest.raises(ValueError, match=r"ScenarioConfig\.sumo_driver_fraction = "):
        ScenarioConfig(sumo_driver_fraction=value)

