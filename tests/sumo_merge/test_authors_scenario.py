"""The "authors" scenario: each switch on a hand-built situation, and the validation figures of the
authors' own env (scripts/validate_authors_env.py) with real numbers."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from sumo_merge import (
    DiscreteActions,
    GapAcceptancePolicy,
    ScenarioConfig,
    read_fcd,
    reference_policy,
    reference_rates,
)
from sumo_merge.driver_model import DriverAction
from sumo_merge.observation import OBSERVATION_NAMES, RAW_OBSERVATION_NAMES, ObservationScale
from sumo_merge.traffic import AUTHORS, authors_column, traffic_layout
from tests.conftest import load_script
from tests.sumo_merge.conftest import act, start

REPO = Path(__file__).resolve().parents[2]
DT = 0.1
V_MIN, V_MAX = 3.0, 29.16
IDX = {name: i for i, name in enumerate(OBSERVATION_NAMES)}
RAW = {name: i for i, name in enumerate(RAW_OBSERVATION_NAMES)}
ROAD = 263.0
SHIFT = 8.63


# --------------------------------------------------------------------------- traffic = "authors"


def their_column(seed: int) -> tuple[float, ...]:
    """The authors' constants.py after np.random.seed(seed), written out."""
    rs = np.random.RandomState(seed)
    loc, d = [], 0.0
    while d < ROAD:
        loc.append(d)
        d += max(min(rs.normal(23.28, 1), 23.28 + 3), 23.28 - 3)
    return tuple(loc)


@pytest.mark.parametrize("seed", [0, 3, 7, 123])
def test_the_column_is_the_one_their_import_draws(seed: int) -> None:
    assert authors_column(seed, ROAD) == their_column(seed)


def test_authors_layout_has_a_car_beside_or_behind_the_ego_and_a_fixed_column() -> None:
    column = authors_column(3, ROAD)
    assert len(column) == 12 and column[0] == 0.0
    layouts = [traffic_layout(ScenarioConfig(traffic="authors")), AUTHORS]
    for seed in range(200):
        for layout in layouts:
            ego, cars = layout.initial_vehicles(np.random.default_rng(seed), ROAD, V_MIN, V_MAX)
            assert ego == 9.0
            assert len(cars) == 12
            assert -SHIFT <= cars[0][0] <= 0.0  # rearmost first: always at -8.63..0 m
            for (x, v), base in zip(cars, column, strict=True):
                assert base - SHIFT <= x <= base  # the same column, each car shifted anew
                assert 6.0 <= v <= 12.0


def test_column_seed_none_draws_a_new_column_every_episode() -> None:
    layout = traffic_layout(ScenarioConfig(traffic="authors", column_seed=None))
    rng = np.random.default_rng(0)
    firsts = set()
    for _ in range(50):
        _, cars = layout.initial_vehicles(rng, ROAD, V_MIN, V_MAX)
        assert -SHIFT <= cars[0][0] <= 0.0
        firsts.add(round(cars[1][0] + 100.0, 6))
    assert len(firsts) == 50


@pytest.mark.sumo
def test_a_car_before_the_road_start_is_driven_until_it_enters_sumo(make_env, tmp_path):
    fcd = tmp_path / "up.fcd.xml"
    env = make_env(n_highway_cars=0, fcd_path=fcd)
    obs, _ = start(env, ego_x_m=10.0, ego_speed_mps=9.0, highway=((-4.0, 12.0),))
    assert env.highway_cars == ((-4.0, 12.0),)
    assert obs[IDX["rear_left_gap"]] == pytest.approx((10.0 - 5.0 + 4.0) / 30.0)
    xs, vs = [-4.0], [12.0]
    for _ in range(8):
        env.step(act())
        ((x, v),) = env.highway_cars
        assert abs(v - vs[-1]) <= 0.25 * DT + 1e-9  # Maintain above v_nom
        assert x - xs[-1] == pytest.approx(0.5 * (v + vs[-1]) * DT, abs=1e-9)  # no jump
        xs.append(x)
        vs.append(v)
    env.close()
    df = read_fcd(fcd)
    entered = df[df["vehicle_id"] == "hw.0"]
    assert len(entered) >= 4  # in SUMO from the step its front reached 0 m
    assert entered["x_m"].min() >= 0.0
    assert entered["x_m"].iloc[-1] == pytest.approx(xs[-1], abs=1e-3)


@pytest.mark.sumo
def test_authors_traffic_in_the_env(make_env):
    env = make_env(traffic="authors")
    for seed in range(20):
        _, info = env.reset(seed=seed)
        assert info["ego_speed_mps"] == 9.0
        cars = env.highway_cars
        assert len(cars) == 12 and -SHIFT <= cars[-1][0] <= 0.0
    # the inflow keeps the road filled
    env.reset(seed=1)
    done = False
    while not done:
        _, _, terminated, truncated, info = env.step(act(0.0))
        done = terminated or truncated
    assert info["sim_time_s"] > 20.0 and len(env.highway_cars) >= 10


# --------------------------------------------------------------------------- actions and kinematics


@pytest.mark.sumo
def test_authors_hard_accelerate_is_applied_unclipped(make_env):
    env = make_env(accel_clip="authors")
    d = DiscreteActions(env, "authors")
    for seed in range(10):
        start(d, seed=seed, ego_lane="highway", ego_x_m=10.0, ego_speed_mps=5.0)
        *_, info = d.step(int(DriverAction.HARD_ACCELERATE))
        accel = (info["ego_speed_mps"] - 5.0) / DT
        assert accel >= 20.25 - 1e-9
        assert info["ego_x_m"] == pytest.approx(10.0 + 5.0 * DT + 0.5 * accel * DT * DT, abs=1e-9)
    # today's clipped variant of the same draws: +-4.5 m/s^2 at most
    clipped = DiscreteActions(env)
    assert clipped.scale == 1.0


@pytest.mark.sumo
@pytest.mark.parametrize(
    ("v0", "a", "v1", "dx"),
    [
        (10.0, 20.0, 12.0, 1.0 + 0.1),  # unclipped: a = 20
        (29.0, 20.0, V_MAX, 2.9 + 0.1),  # v clipped at v_max, x with the full a
        (3.0, -20.0, V_MIN, 0.3 - 0.1),  # v clipped at v_min, x with the full a
    ],
)
def test_accel_clip_authors_moves_with_the_commanded_acceleration(make_env, v0, a, v1, dx):
    env = make_env(n_highway_cars=0, accel_clip="authors")
    start(env, ego_lane="highway", ego_x_m=100.0, ego_speed_mps=v0)
    *_, info = env.step(act(a))
    assert info["ego_speed_mps"] == pytest.approx(v1, abs=1e-9)
    assert info["ego_x_m"] == pytest.approx(100.0 + dx, abs=1e-9)


@pytest.mark.sumo
def test_accel_clip_paper_clips_and_uses_the_effective_acceleration(make_env):
    env = make_env(n_highway_cars=0)
    start(env, ego_lane="highway", ego_x_m=100.0, ego_speed_mps=29.0)
    *_, info = env.step(act(20.0))
    assert info["ego_speed_mps"] == pytest.approx(V_MAX)
    assert info["ego_x_m"] == pytest.approx(100.0 + 0.5 * (29.0 + V_MAX) * DT, abs=1e-9)


@pytest.mark.sumo
def test_accel_clip_authors_on_the_ramp_and_across_edges(make_env):
    env = make_env(n_highway_cars=0, accel_clip="authors")
    start(env, ego_x_m=64.95, ego_speed_mps=28.0)
    *_, info = env.step(act(30.0, 1.0))  # past the approach edge, merging, v clipped
    assert info["ego_x_m"] == pytest.approx(64.95 + 2.8 + 0.15, abs=1e-9)
    assert info["ego_speed_mps"] == pytest.approx(V_MAX)


# --------------------------------------------------------------------------- highway_driver


@pytest.mark.sumo
def test_authors_highway_driver_sees_a_leader_beyond_d_max(make_env):
    # 35 m gap, closing at 9 m/s: TTC 3.9 s. The paper's car sees nobody within 30 m.
    state = {"ego_lane": "ramp", "ego_x_m": 0.0, "highway": ((100.0, 3.0), (60.0, 12.0))}
    speeds = {}
    for driver in ("paper", "authors"):
        env = make_env(highway_driver=driver)
        start(env, **state)
        env.step(act())
        speeds[driver] = env.highway_cars[1][1]
        env.close()
    assert speeds["paper"] >= 12.0 - 0.25 * DT - 1e-9  # Maintain
    assert speeds["authors"] <= 12.0 - 0.25 * DT + 1e-9  # Decelerate


@pytest.mark.sumo
def test_authors_highway_driver_reacts_to_a_merge_in_the_same_step(make_env):
    state = {"ego_x_m": 100.0, "ego_speed_mps": 9.0, "highway": ((93.0, 12.0),)}
    speeds = {}
    for driver in ("paper", "authors"):
        env = make_env(highway_driver=driver)
        start(env, **state)
        *_, info = env.step(act(0.0, 1.0))
        assert info["merged"] and not info["collision"]
        speeds[driver] = env.highway_cars[0][1]
        env.close()
    assert speeds["paper"] >= 12.0 - 0.25 * DT - 1e-9  # the ego was on the ramp at t
    assert speeds["authors"] <= 12.0 - 2.0 * DT + 1e-9  # Hard-Decelerate for the merged ego


@pytest.mark.sumo
def test_authors_highway_driver_moves_with_the_unclipped_acceleration(make_env):
    # At v_min behind a close leader: Hard-Decelerate, the speed stays at 3 m/s, but their car
    # still moves v dt + a dt^2 / 2 with a in [-4.5, -2].
    state = {"ego_x_m": 0.0, "highway": ((56.0, 3.0), (50.0, 3.0))}
    moved = {}
    for driver in ("paper", "authors"):
        env = make_env(highway_driver=driver)
        start(env, **state)
        env.step(act())
        moved[driver] = env.highway_cars[1][0] - 50.0
        assert env.highway_cars[1][1] == pytest.approx(V_MIN)
        env.close()
    assert moved["paper"] == pytest.approx(0.3, abs=1e-9)
    assert 0.3 - 0.5 * 4.5 * DT * DT - 1e-9 <= moved["authors"] <= 0.3 - 0.5 * 2.0 * DT * DT + 1e-9


@pytest.mark.sumo
def test_authors_highway_driver_uses_the_authors_draws(make_env):
    # A lone car at 5 m/s accelerates: the paper caps Accelerate at 2, their draws at 3 m/s^2.
    top = {}
    for driver in ("paper", "authors"):
        env = make_env(highway_driver=driver)
        accels = []
        for seed in range(300):
            start(env, seed=seed, highway=((100.0, 5.0),))
            env.step(act())
            accels.append((env.highway_cars[0][1] - 5.0) / DT)
        top[driver] = (max(accels), float(np.mean(accels)))
        env.close()
    assert top["paper"][0] == pytest.approx(2.0)
    assert 2.5 < top["authors"][0] <= 3.0 + 1e-9
    # means 0.98 (Exp of scale 0.75) and 1.22 m/s^2 (Exp of rate 0.75), on the same draws
    assert top["authors"][1] < top["paper"][1] - 0.15


# --------------------------------------------------------------------------- merge_rule


@pytest.mark.sumo
@pytest.mark.parametrize(
    ("x0", "v0", "paper", "authors"),
    [
        (66.0, 3.0, True, False),  # at 66.3 m after the move: ignored by their rule
        (64.5, 9.0, False, False),  # before 65 m before the move
        (67.0, 9.0, True, True),  # 67.9 m after the move
        (67.2, 3.0, True, False),  # exactly 67.5 m after the move: not past it
    ],
)
def test_merge_rule(make_env, x0, v0, paper, authors):
    for rule, expected in (("paper", paper), ("authors", authors)):
        env = make_env(n_highway_cars=0, merge_rule=rule)
        start(env, ego_x_m=x0, ego_speed_mps=v0)
        *_, info = env.step(act(0.0, 1.0))
        assert info["merged"] is expected, rule
        env.close()


@pytest.mark.sumo
def test_authors_merge_flag_in_the_observation(make_env):
    env = make_env(n_highway_cars=0, merge_rule="authors")
    assert env.merge_threshold_m == 67.5
    obs, _ = start(env, ego_x_m=67.4)
    assert obs[IDX["merge_legal"]] == 0.0
    obs, _ = start(env, ego_x_m=67.6)
    assert obs[IDX["merge_legal"]] == 1.0


# --------------------------------------------------------------------------- observation


@pytest.mark.sumo
def test_raw_observation_on_the_ramp(make_env):
    env = make_env(observation="authors", merge_rule="authors")
    assert env.observation_space.dtype == np.float16
    state = {"ego_x_m": 100.0, "ego_speed_mps": 10.0, "highway": ((120.0, 8.0), (98.0, 11.0))}
    obs, _ = start(env, **state)
    assert obs.dtype == np.float16 and obs in env.observation_space
    expected = [10.0, 0.0, 1.0, 1.0, 0.0, 1.0, 15.0, 2.0, 30.0, 0.0, 30.0, 0.0]
    np.testing.assert_array_equal(obs, np.array(expected, dtype=np.float16))
    # the ramp end is a car of speed 0 on the own lane once within 30 m
    obs, _ = start(env, ego_x_m=200.0, ego_speed_mps=9.01)
    assert obs[RAW["front_gap_m"]] == np.float16(13.0)
    assert obs[RAW["front_closing_mps"]] == np.float16(9.01)
    assert obs[RAW["speed_mps"]] == np.float16(9.01)


@pytest.mark.sumo
def test_raw_observation_on_the_highway(make_env):
    env = make_env(observation="authors")
    state = {
        "ego_lane": "highway",
        "ego_x_m": 150.0,
        "ego_speed_mps": 10.0,
        "highway": ((160.0, 9.0), (140.0, 12.5)),
    }
    obs, _ = start(env, **state)
    expected = [10.0, 1.0, 0.0, 1.0, 30.0, 0.0, 30.0, 0.0, 5.0, 2.5, 5.0, 1.0]
    np.testing.assert_array_equal(obs, np.array(expected, dtype=np.float16))


@pytest.mark.sumo
def test_gap_acceptance_refuses_the_raw_layout_and_reads_it_through_reference_policy(make_env):
    env = make_env(observation="authors")
    state = {"ego_x_m": 100.0, "ego_speed_mps": 10.0, "highway": ((140.0, 8.0), (80.0, 11.0))}
    obs, _ = start(env, **state)
    with pytest.raises(ValueError, match="raw"):
        GapAcceptancePolicy()(obs)
    action = reference_policy("gap_acceptance", env)(obs)
    assert action[1] == 1.0  # both gaps long: merge
    env.close()
    paper = make_env()
    paper_obs, _ = start(paper, **state)
    np.testing.assert_array_equal(GapAcceptancePolicy()(paper_obs), action)


@pytest.mark.sumo
def test_normalised_from_raw_inverts_the_raw_layout(make_env):
    from sumo_merge.observation import normalised_from_raw

    state = {"ego_x_m": 100.0, "ego_speed_mps": 10.0, "highway": ((120.0, 8.0), (98.0, 11.0))}
    raw_env = make_env(observation="authors")
    raw_obs, _ = start(raw_env, **state)
    raw_env.close()
    env = make_env()
    obs, _ = start(env, **state)
    scale = ObservationScale(V_MIN, V_MAX, 30.0)
    np.testing.assert_allclose(normalised_from_raw(raw_obs, scale), obs, atol=2e-3)


# --------------------------------------------------------------------------- headway_shape


@pytest.mark.sumo
def test_headway_shape_switch(make_env):
    state = {"ego_lane": "highway", "ego_x_m": 100.0, "ego_speed_mps": 9.0}
    terms = {}
    for shape in ("paper", "authors"):
        env = make_env(headway_shape=shape)
        _, info = start(env, highway=((120.0, 9.0),), **state)  # gap 15 m
        terms[shape] = info["reward_terms"]["headway"]
        env.close()
    assert terms["paper"] == pytest.approx((15.0 - 23.3) / (23.3 - 3.9))
    assert terms["authors"] == 0.0


# --------------------------------------------------------------------------- reference policies


@pytest.mark.sumo
def test_reference_rates_are_a_function_of_their_arguments():
    scenario = ScenarioConfig(max_episode_s=10.0)
    first = reference_rates(scenario, "random", 5, 3, discrete=True)
    assert first == reference_rates(scenario, "random", 5, 3, discrete=True)
    assert set(first) == {
        "policy",
        "discrete",
        "episodes",
        "seed",
        "finish_rate",
        "collision_rate",
        "truncation_rate",
        "merge_rate",
        "mean_reward",
        "mean_steps",
    }
    assert first["finish_rate"] + first["collision_rate"] + first["truncation_rate"] == 1.0
    with pytest.raises(ValueError, match="continuous"):
        reference_rates(scenario, "gap_acceptance", 1, 0, discrete=True)
    with pytest.raises(ValueError, match="episodes"):
        reference_rates(scenario, "merge", 0, 0)
    with pytest.raises(ValueError, match="reference policy"):
        reference_rates(scenario, "wander", 1, 0)  # type: ignore[arg-type]


def test_reference_policies_draw_uniformly_and_merge(make_env):
    env = make_env()
    d = DiscreteActions(env)
    uniform = reference_policy("random", d, seed=1)
    draws = [uniform(None) for _ in range(6000)]
    counts = np.bincount(draws, minlength=6)
    assert counts.min() > 900 and counts.max() < 1100
    assert reference_policy("merge", d)(None) == int(DriverAction.MERGE)
    np.testing.assert_array_equal(reference_policy("merge", env)(None), [0.0, 1.0])
    uniform = reference_policy("random", env, seed=2)
    box = np.array([uniform(None) for _ in range(2000)])
    assert box[:, 0].min() >= -4.5 and box[:, 0].max() <= 4.5
    assert box[:, 1].min() >= -0.1 and box[:, 1].max() <= 1.1
    assert abs(box[:, 0].mean()) < 0.2 and abs(box[:, 1].mean() - 0.5) < 0.05


# --------------------------------------------------------------------------- validation figures


@pytest.mark.sumo
def test_validation_gaps_at_65_m_match_the_authors_env():
    script = load_script("validate_authors_env")
    authors = ScenarioConfig.from_profile("authors")
    g = script.gaps_at(authors, episodes=50, seed=0)
    assert g["mean_cars"] == 12.0
    assert g["with_car_behind"] >= 45
    assert abs(g["median_front_gap_m"] - 16.0) <= 2.0
    assert abs(g["median_rear_gap_m"] - 0.73) <= 2.0
    # over columns (their import-time draw is unseeded): their env's median front gap is 13.52 m
    fresh = script.gaps_at(ScenarioConfig.from_profile("authors", column_seed=None), 50, 0)
    assert fresh["with_car_behind"] >= 45
    assert abs(fresh["median_front_gap_m"] - 13.52) <= 2.0
    assert abs(fresh["median_rear_gap_m"] - 0.62) <= 2.0


@pytest.mark.sumo
def test_validation_finish_rates_match_the_authors_env():
    authors = ScenarioConfig.from_profile("authors")
    assert reference_rates(authors, "random", 100, 0, discrete=True)["finish_rate"] <= 0.05
    merge = reference_rates(authors, "merge", 100, 0, discrete=True)["finish_rate"]
    assert 0.25 <= merge <= 0.42
    paper_actions = ScenarioConfig.from_profile(
        "authors", action_sampler="paper", action_scale="paper", accel_clip="paper"
    )
    random = reference_rates(paper_actions, "random", 100, 0, discrete=True)["finish_rate"]
    assert 0.30 <= random <= 0.48
