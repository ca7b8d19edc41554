"""Highway traffic from a user's SUMO route file (ScenarioConfig.route_file), on real libsumo."""

from __future__ import annotations

import dataclasses
import itertools
from pathlib import Path

import libsumo
import numpy as np
import pytest

from agents.cli import main
from sumo_merge import ScenarioConfig, SumoMergeEnv
from sumo_merge.drivers import Algorithm1Driver, SumoDriver
from sumo_merge.fcd import read_fcd
from tests.sumo_merge.conftest import act

SUMO_DEFAULT_SPEED_MODE = 31
"""SUMO's speed mode of a car nobody commands (all safety checks on)."""
FLOW = (
    '<flow id="hw.main" type="highway" route="highway" begin="0" vehsPerHour="1393" '
    'departLane="1" departPos="random" departSpeed="random"/>'
)
"""About NGSIM's 9.01 m/s at 23.28 m headway; random positions on the first edge, random speeds."""


def route_file(tmp_path: Path, *elements: str, name: str = "demand.rou.xml") -> Path:
    """A route file of the paper's highway route and ``elements``."""
    path = tmp_path / name
    body = "\n".join(f"    {e}" for e in elements)
    path.write_text(
        f'<routes>\n    <route id="highway" edges="approach merge exit"/>\n{body}\n</routes>\n',
        encoding="utf-8",
    )
    return path


def run(env, steps: int, lane_p: float = 0.0) -> list[dict]:
    infos = []
    for _ in range(steps):
        *_, terminated, truncated, info = env.step(act(0.0, lane_p))
        infos.append(info)
        if terminated or truncated:
            break
    return infos


# --------------------------------------------------------------------------- the demand drives
@pytest.mark.sumo
def test_flows_depart_and_algorithm1_drives_them(make_env, tmp_path):
    env = make_env(route_file=str(route_file(tmp_path, FLOW)), max_episode_s=30.0)
    env.reset(seed=0)
    seen: set[str] = set()
    for _ in range(200):
        *_, terminated, truncated, _ = env.step(act(0.0, 0.0))
        assert not (terminated or truncated)
        seen.update(env._hw_ids)
        modes = {libsumo.vehicle.getSpeedMode(vid) for vid in env._hw_ids}
        assert modes <= {0}  # commanded from the step after it departed
        xs = [x for x, _ in env.highway_cars]
        assert xs == sorted(xs, reverse=True)  # front-first, as the env's own cars
    assert len(seen) >= 6  # a car every 2.6 s for 20 s
    assert all(vid.startswith("hw.main.") for vid in seen)
    assert {type(env._drivers.driver_of(vid)) for vid in seen} == {Algorithm1Driver}
    lanes = {libsumo.vehicle.getLaneID(vid) for vid in env._hw_ids}
    assert lanes <= {"approach_1", "merge_1", "exit_0"}
    # they drive: the front car has moved on from where it departed, on the first edge
    assert env.highway_cars[0][0] > 65.0


@pytest.mark.sumo
def test_sumo_drivers_drive_the_demand_with_their_own_models(make_env, tmp_path):
    config = ScenarioConfig.from_profile(
        "paper-sumo-drivers", traffic="paper", route_file=str(route_file(tmp_path, FLOW))
    )
    env = make_env(config)
    env.reset(seed=0)
    for _ in range(100):
        run(env, 1)
        lanes = {libsumo.vehicle.getLaneID(vid) for vid in env._hw_ids}
        assert lanes <= {"approach_1", "merge_1", "exit_0"}  # never onto the ramp
    assert env._hw_ids
    assert {libsumo.vehicle.getSpeedMode(vid) for vid in env._hw_ids} == {SUMO_DEFAULT_SPEED_MODE}
    assert {type(env._drivers.driver_of(vid)) for vid in env._hw_ids} == {SumoDriver}


@pytest.mark.sumo
def test_every_episode_restarts_the_demand_into_one_fcd_file(make_env, tmp_path):
    fcd = tmp_path / "out.fcd.xml"
    env = make_env(
        route_file=str(route_file(tmp_path, FLOW)), fcd_path=str(fcd), max_episode_s=10.0
    )
    for seed in range(3):
        env.reset(seed=seed)
        infos = run(env, 1000, lane_p=1.0)
        assert infos[-1]["sim_time_s"] <= 10.0
    env.close()
    df = read_fcd(fcd)
    assert sorted(df.episode.unique()) == [0, 1, 2]
    assert not df.episode.isna().any()  # every row tagged, also in the step a car departs
    assert set(df.role) == {"ego", "highway"}
    for _, episode in df.groupby("episode"):
        assert episode.time_s.min() == 0.0  # each episode from its SUMO run's start
        assert episode.vehicle_id.str.startswith("hw.main.0").any()
    assert not fcd.with_name(fcd.name + ".run").exists()


# --------------------------------------------------------------------------- the config
@pytest.mark.parametrize(
    ("field", "value", "expected"),
    [
        ("traffic", "dense", "ScenarioConfig.traffic = 'dense': expected 'paper' when route_file"),
        ("n_highway_cars", 3, "ScenarioConfig.n_highway_cars = 3: expected its default 5"),
        ("sumo_seed", 7, "ScenarioConfig.sumo_seed = 7: expected None when route_file is set"),
    ],
)
def test_the_preset_s_traffic_is_refused_beside_a_route_file(field, value, expected):
    with pytest.raises(ValueError, match=expected.replace("(", r"\(").replace(")", r"\)")):
        ScenarioConfig(route_file="demand.rou.xml", **{field: value})


def test_a_scenario_folder_s_route_file_is_a_file_of_the_folder(tmp_path, monkeypatch):
    folder = tmp_path / "mine"
    folder.mkdir()
    route_file(folder, FLOW, name="flows.rou.xml")
    (folder / "scenario.toml").write_text('[scenario]\nroute_file = "flows.rou.xml"\n')
    monkeypatch.chdir(tmp_path.parent)
    config = ScenarioConfig.from_profile(folder)
    assert config.route_file == str((folder / "flows.rou.xml").resolve())


@pytest.mark.sumo
def test_the_cli_runs_a_route_file(tmp_path, capsys):
    path = route_file(tmp_path, FLOW)
    out = tmp_path / "out"
    argv = ["demo", "--episodes", "1", "--route-file", str(path), "--out-dir", str(out)]
    assert main(argv) == 0
    assert capsys.readouterr().out.splitlines()[0] == (
        f"scenario: paper with route_file {str(path)!r} (from --route-file)"
    )
    assert (read_fcd(out / "demo.fcd.xml").role == "highway").any()


def test_a_missing_route_file_is_one_line(tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["demo", "--route-file", "missing.rou.xml", "--out-dir", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert exit_info.value.code == 2, err
    assert "SUMO route file not found: missing.rou.xml" in err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err


# --------------------------------------------------------------------------- re-seeded
RANDOM_FLOWS = (
    FLOW,
    '<flow id="hw.sparse" type="highway" route="highway" begin="0" end="20" probability="0.1" '
    'departLane="1" departPos="random" departSpeed="random"/>',
)


def episode_trace(env, seed: int, steps: int = 150) -> list[tuple]:
    """The highway cars (id, x, v) after every step of the episode of ``seed``."""
    env.reset(seed=seed)
    trace = []
    for _ in range(steps):
        *_, terminated, truncated, _ = env.step(act(0.0, 1.0))
        trace.append(tuple(zip(env._hw_ids, env._hw_x, env._hw_v, strict=True)))
        if terminated or truncated:
            break
    return trace


@pytest.mark.sumo
def test_the_same_seed_gives_the_same_fcd_bytes(make_env, tmp_path):
    path = route_file(tmp_path, *RANDOM_FLOWS)
    fcd = tmp_path / "run.fcd.xml"
    contents = []
    for _ in range(2):
        env = make_env(route_file=str(path), fcd_path=str(fcd), max_episode_s=15.0)
        for seed in (3, 4):
            episode_trace(env, seed)
        env.close()
        contents.append(fcd.read_bytes())
        fcd.unlink()
    assert contents[0] == contents[1]
    assert b"hw.sparse." in contents[0]  # the probability flow departed too


@pytest.mark.sumo
def test_a_seeded_episode_does_not_depend_on_the_episodes_before(make_env, tmp_path):
    env = make_env(route_file=str(route_file(tmp_path, *RANDOM_FLOWS)))
    alone = episode_trace(env, 11)
    episode_trace(env, 12)
    env.reset()  # an unseeded episode in between
    assert episode_trace(env, 11) == alone


def departures(fcd: Path) -> dict[int, list[tuple]]:
    """Per episode, SUMO's insertion of each car: (id, time, x, speed) of its first FCD row, as
    SUMO placed it before the env commanded anything."""
    df = read_fcd(fcd)
    first = df[df.role == "highway"].groupby(["episode", "vehicle_id"], sort=False).head(1)
    return {
        int(e): [tuple(r) for r in g[["vehicle_id", "time_s", "x_m", "speed_mps"]].to_numpy()]
        for e, g in first.groupby("episode")
    }


@pytest.mark.sumo
def test_different_seeds_give_different_departures(make_env, tmp_path):
    fcd = tmp_path / "run.fcd.xml"
    env = make_env(
        route_file=str(route_file(tmp_path, *RANDOM_FLOWS)), fcd_path=str(fcd), max_episode_s=20.0
    )
    for seed in (0, 1, 0):
        episode_trace(env, seed, steps=200)
    env.reset()  # unseeded: the env's stream goes on, and draws new traffic too
    run(env, 200)
    env.close()
    by_episode = departures(fcd)
    first = {e: cars[0] for e, cars in by_episode.items()}
    assert first[0][0] == "hw.main.0" and first[0][2:] != first[1][2:]  # random departPos, speed
    assert by_episode[0] == by_episode[2]  # seed 0 again
    assert len({tuple(cars) for cars in by_episode.values()}) == 3
    sparse = [[c[1] for c in cars if c[0].startswith("hw.sparse.")] for cars in by_episode.values()]
    assert sparse[0] != sparse[1]  # the probability flow's departure times


# --------------------------------------------------------------------------- bad input
GOOD_TYPE = '<vType id="car" length="5" carFollowModel="IDM"/>'


def _flow(**attrs: str) -> str:
    """The good flow FLOW with ``attrs`` changed (None removes one)."""
    values = {
        "id": "hw.main",
        "type": "highway",
        "route": "highway",
        "begin": "0",
        "vehsPerHour": "1393",
        "departLane": "1",
        "departPos": "random",
    }
    values.update(attrs)
    text = " ".join(f'{k}="{v}"' for k, v in values.items() if v is not None)
    return f"<flow {text}/>"


BAD_ROUTE_FILES = [
    # (case, the route file's text or its elements after the highway route, the message)
    ("not XML", "route_file = 'flows'\n", "demand.rou.xml: file: malformed XML (syntax error"),
    (
        "another root",
        "<additional/>\n",
        "demand.rou.xml: <additional> (line 1): not a SUMO route file of the highway's demand: "
        "expected the root <routes>",
    ),
    (
        "a DOCTYPE",
        '<!DOCTYPE routes [<!ENTITY x SYSTEM "/etc/passwd">]>\n<routes/>\n',
        "<!DOCTYPE routes> (line 1): a SUMO route file of the highway's demand needs no DOCTYPE",
    ),
    (
        "a person",
        ['<person id="p" depart="0"/>', FLOW],
        "person 'p' (line 3): not an element of a SUMO route file of the highway's demand",
    ),
    ("no demand", [], "<routes>: no vehicle, flow or trip: expected the highway's demand"),
    (
        "an edge off the highway",
        ['<route id="off" edges="approach nowhere"/>'],
        "route 'off' (line 3): edges: edge 'nowhere' is not on the highway: expected edges of the "
        "highway path ['approach', 'merge', 'exit'] of",
    ),
    (
        "a route short of the road end",
        ['<route id="short" edges="approach merge"/>'],
        "route 'short' (line 3): edges = 'approach merge': expected consecutive edges of the "
        "highway path ['approach', 'merge', 'exit'] of",
    ),
    (
        "a route that skips an edge",
        ['<flow id="hw.f" type="highway" vehsPerHour="100"><route edges="approach exit"/></flow>'],
        "<route> (line 3): edges = 'approach exit': expected consecutive edges",
    ),
    (
        "a trip to an edge before the end",
        ['<trip id="hw.t" type="highway" depart="0" from="approach" to="merge" departLane="1"/>'],
        "trip 'hw.t' (line 3): to = 'merge': expected the highway's last edge 'exit'",
    ),
    (
        "the ego's id",
        ['<vehicle id="ego" type="highway" route="highway" depart="0" departLane="1"/>'],
        "vehicle 'ego' (line 3): id 'ego' is the ego's: expected another id (the env adds the ego)",
    ),
    (
        "an id without the highway prefix",
        [_flow(id="main")],
        "flow 'main' (line 3): id 'main': expected an id starting with 'hw.'",
    ),
    (
        "an unknown vType",
        [_flow(type="truck")],
        "flow 'hw.main' (line 3): type = 'truck': unknown vType: expected one of ['highway'] (of",
    ),
    ("the ego's vType", [_flow(type="ego")], "type = 'ego' is the ego's vType: expected a"),
    ("no vType", [_flow(type=None)], "flow 'hw.main' (line 3): expected a type (SUMO's default"),
    (
        "a vType of another length",
        ['<vType id="long" length="12"/>', _flow(type="long")],
        "flow 'hw.main' (line 4): type = 'long' has length 12 m: expected 5 m, the length of "
        "vType 'highway' of",
    ),
    (
        "a vType of an unknown model",
        ['<vType id="car" carFollowModel="Kraus"/>', _flow(type="car")],
        "vType 'car' (line 3): carFollowModel = 'Kraus': expected one of ['Krauss'",
    ),
    (
        "a vType the vtype file has",
        ['<vType id="highway" length="5"/>', FLOW],
        "vType 'highway' (line 3): id 'highway' is a vType of",
    ),
    (
        "a flow without a rate or bound",
        [_flow(vehsPerHour=None)],
        "flow 'hw.main' (line 3): no rate: expected one of ['vehsPerHour', 'period', "
        "'probability'], or number with end",
    ),
    (
        "a flow with two rates",
        [_flow(period="2")],
        "flow 'hw.main' (line 3): vehsPerHour and period: expected one of",
    ),
    (
        "a probability above 1",
        [_flow(vehsPerHour=None, probability="1.5")],
        "probability = '1.5': expected a probability per second in (0, 1]",
    ),
    (
        "an end before the begin",
        [_flow(begin="10", end="5")],
        "end = '5': expected a time >= begin",
    ),
    (
        "departLane beyond the lanes",
        [_flow(departLane="2")],
        "flow 'hw.main' (line 3): departLane = '2': edge 'approach' has lanes 0 to 1; expected 1: "
        "lane 1 of edge 'approach' is the highway lane the env's highway cars drive on",
    ),
    (
        "departLane on the ramp",
        [_flow(departLane="0")],
        "departLane = '0': lane 0 is the ramp's; expected 1",
    ),
    (
        "SUMO's default departLane, the ramp here",
        [_flow(departLane=None)],
        "departLane = 'first (SUMO default)': lane 0 of edge 'approach' is the ramp; expected 1",
    ),
    (
        "departPos off the edge",
        [_flow(departPos="70")],
        "departPos = '70': expected a position in metres on edge 'approach' (-65 to 65",
    ),
    (
        "departSpeed not a speed",
        [_flow(departSpeed="fast")],
        "departSpeed = 'fast': expected a speed in m/s >= 0 or one of ['random'",
    ),
    (
        "a route not defined",
        [_flow(route="elsewhere")],
        "route = 'elsewhere': no <route> of that id before it: expected one of ['highway']",
    ),
    (
        "a non-finite number",
        [_flow(vehsPerHour="nan")],
        "vehsPerHour = 'nan': expected a finite number",
    ),
]


def _bad_route_file(tmp_path: Path, content) -> Path:
    if isinstance(content, str):
        path = tmp_path / "demand.rou.xml"
        path.write_text(content, encoding="utf-8")
        return path
    return route_file(tmp_path, *content)


@pytest.mark.parametrize(
    ("content", "message"),
    [case[1:] for case in BAD_ROUTE_FILES],
    ids=[case[0] for case in BAD_ROUTE_FILES],
)
def test_a_route_file_that_does_not_fit_is_one_line_before_sumo_starts(
    content, message, tmp_path, capsys, monkeypatch
):
    path = _bad_route_file(tmp_path, content)

    def no_sumo(*args, **kwargs):
        raise AssertionError("SUMO started")

    monkeypatch.setattr(libsumo, "start", no_sumo)
    out = tmp_path / "out"
    with pytest.raises(SystemExit) as exit_info:
        main(["demo", "--episodes", "1", "--route-file", str(path), "--out-dir", str(out)])
    err = capsys.readouterr().err
    assert exit_info.value.code == 2, err
    assert err.startswith("sumo-merge demo: error: "), err
    assert message in err, err
    assert str(path) in err, err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    assert not out.exists() or not any(out.iterdir())


@pytest.mark.sumo
@pytest.mark.parametrize(
    "elements",
    [
        [FLOW],
        [_flow(vehsPerHour=None, period="exp(0.4)", end="50")],
        [_flow(vehsPerHour=None, number="5", end="10", departPos="0", departSpeed="desired")],
        [GOOD_TYPE, _flow(type="car", departPos="-3")],
        [
            '<vTypeDistribution id="mix"><vType id="a" length="5" probability="0.5"/>'
            '<vType id="b" length="5" carFollowModel="IDM" probability="0.5"/></vTypeDistribution>',
            _flow(type="mix"),
        ],
        ['<trip id="hw.t" type="highway" depart="1" from="merge" to="exit" departLane="1"/>'],
        [
            '<vehicle id="hw.v" type="highway" depart="0" departLane="0" departPos="10">'
            '<route edges="exit"/><param key="note" value="on the last edge"/></vehicle>'
        ],
    ],
    ids=["flow", "exp-period", "number-end", "own-vtype", "distribution", "trip", "vehicle"],
)
def test_sumo_s_demand_forms_are_accepted_and_run(elements, tmp_path, make_env):
    env = make_env(route_file=str(route_file(tmp_path, *elements)), max_episode_s=12.0)
    env.reset(seed=1)
    seen: set[str] = set()
    for _ in range(100):
        env.step(act(0.0, 0.0))
        seen.update(env._hw_ids)
    assert seen and all(vid.startswith("hw.") for vid in seen)


def test_a_flow_off_a_separate_ramp_edge_is_refused(tmp_path):
    config = ScenarioConfig.from_profile("two-lane")
    path = tmp_path / "ramp.rou.xml"
    path.write_text(
        '<routes>\n    <flow id="hw.r" type="highway" vehsPerHour="100">'
        '<route edges="ramp merge exit"/></flow>\n</routes>\n',
        encoding="utf-8",
    )
    with pytest.raises(ValueError, match="edges: edge 'ramp' is not on the highway"):
        SumoMergeEnv(dataclasses.replace(config, route_file=str(path), traffic="paper"))


# --------------------------------------------------------------------------- the library
@pytest.mark.sumo
def test_paper_flows_keeps_ngsim_s_speed_and_headway(make_env):
    """Mean speed 9.01 m/s and front-to-front headway 23.28 m of NGSIM (paper III-A), measured on
    the road over seeded episodes of an ego that merges at once (as paper-sumo-drivers')."""
    config = ScenarioConfig.from_profile("paper-flows")
    assert Path(config.route_file).parent.name == "paper-flows"
    env = make_env(config)
    speeds, headways, cars_seen = [], [], set()
    for seed in range(6):
        env.reset(seed=seed)
        while True:
            *_, terminated, truncated, _ = env.step(act(0.0, 1.0))
            cars = [c for c in env.highway_cars if 0.0 <= c[0] <= env.road_length_m]
            speeds += [v for _, v in cars]
            headways += [a[0] - b[0] for a, b in itertools.pairwise(cars)]
            cars_seen.update(env._hw_ids)
            if terminated or truncated:
                break
    assert abs(np.mean(speeds) - 9.01) < 0.5
    assert abs(np.mean(headways) - 23.28) < 1.5
    assert {vid.rsplit(".", 1)[0] for vid in cars_seen} >= {"hw.fill_merge", "hw.inflow"}
    assert {type(env._drivers.driver_of(vid)) for vid in env._hw_ids} == {SumoDriver}


@pytest.mark.sumo
def test_sumo_stopping_on_the_demand_mid_run_is_one_line(tmp_path, capsys):
    """A check of SUMO's own that check_route_file does not make (a departSpeed above the
    vType's maxSpeed of 50 m/s): SUMO stops in its step, the CLI says so in one line."""
    path = route_file(tmp_path, _flow(departSpeed="60"))
    with pytest.raises(SystemExit) as exit_info:
        main(["demo", "--episodes", "1", "--route-file", str(path), "--out-dir", str(tmp_path)])
    err = capsys.readouterr().err
    assert exit_info.value.code == 2, err
    assert f"{path}: SUMO stopped on its demand at t = 0 s: Departure speed for vehicle" in err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err


@pytest.mark.parametrize(
    ("options", "message"),
    [
        (
            ["--traffic", "dense"],
            "error: --traffic must be 'paper' when --route-file is set (the highway's cars are "
            "its demand alone; 'paper' then only draws the ego's start), got 'dense'",
        ),
        (["--n-highway-cars", "3"], "error: --n-highway-cars must be its default 5 when"),
        (["--sumo-seed", "5"], "error: --sumo-seed must be none when --route-file is set"),
    ],
)
def test_the_preset_s_traffic_beside_a_route_file_is_one_line(options, message, tmp_path, capsys):
    path = route_file(tmp_path, FLOW)
    with pytest.raises(SystemExit) as exit_info:
        main(["demo", "--route-file", str(path), *options, "--out-dir", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert exit_info.value.code == 2, err
    assert message in err, err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
