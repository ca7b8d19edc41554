"""Merge networks other than the paper's, read from real netconvert-built SUMO files.

Covers the scenario library (``sumo_merge/scenarios/<name>/``): each committed network is what
netconvert builds from its sources, has the geometry its profile states, and runs seeded and
reproducibly; positions along the lanes (a curved road, a ramp of its own edge) give the paper's
trajectories on roads of the paper's lengths; and networks that are no merge are refused naming
file and element, before SUMO starts.
"""

from __future__ import annotations

import hashlib
import shutil
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
import sumolib

from sumo_merge import InitialState, ScenarioConfig, SumoMergeEnv
from sumo_merge.config import scenario_profile, scenario_profile_names
from sumo_merge.fcd import read_fcd
from sumo_merge.netbuild import NET_FILE_NAME, build_network
from sumo_merge.network import MAX_HIGHWAY_LANES, RoadEdges, ScenarioError, load_geometry
from sumo_net import DEFAULT_NET_FILE, DEFAULT_VTYPE_FILE

from ..conftest import load_script
from .test_network import SOURCES, edit_xml, find, net_summary

LIBRARY_DIR = Path(__file__).resolve().parents[2] / "sumo_merge" / "scenarios"
LIBRARY = {
    # name: (merge start, ramp end, road end, highway lanes, ramp edges, x coordinates)
    "long-merge": (65.0, 313.0, 363.0, 1, (), True),
    "curved": (65.0, 213.0, 263.0, 1, (), False),
    "two-lane": (65.0, 213.0, 263.0, 2, ("ramp",), False),
    "i80": (65.0, 213.0, 503.0, 6, ("ramp",), False),
}
"""The library's scenarios and the geometry their networks must have."""
RANDOM_STEPS = 200
PAPER_LENGTHS = ("curved", "two-lane")
PAPER_TRAFFIC = {
    "traffic": "paper",
    "traffic_lanes": "rightmost",
    "sumo_driver_fraction": 0.0,
    "vtype_file": DEFAULT_VTYPE_FILE,
}
"""The paper's traffic and drivers (two-lane's own are SUMO's, on both lanes)."""
"""Library scenarios whose road has the paper's lengths along the lanes (65 / 213 / 263 m)."""
TRAJECTORY_TOLERANCE_M = 1e-6
"""How far positions on a road measured along its lanes may differ from the same positions as
x coordinates on the paper's straight road (the two sums round differently in the last bits)."""


def library_net(name: str) -> Path:
    return LIBRARY_DIR / name / NET_FILE_NAME


def sources(name: str, tmp_path: Path) -> Path:
    """A copy of the netconvert sources of library scenario ``name`` in ``tmp_path``."""
    for source in SOURCES:
        shutil.copy(LIBRARY_DIR / name / source, tmp_path / source)
    return tmp_path


def error_of(net_file: Path, edges: RoadEdges | None = None) -> str:
    with pytest.raises(ScenarioError) as info:
        load_geometry(net_file, edges)
    return str(info.value)


# ---------------------------------------------------------------------------- the library
SAME_ROAD_AS_PAPER = {"paper-sumo-drivers", "paper-flows"}
"""Library folders on the paper's network (their own vTypes only): no network to check here."""


def test_every_library_folder_is_a_profile() -> None:
    folders = {p.name for p in LIBRARY_DIR.iterdir() if (p / "scenario.toml").is_file()}
    assert folders == set(LIBRARY) | SAME_ROAD_AS_PAPER
    assert not any((LIBRARY_DIR / name / "merge.net.xml").exists() for name in SAME_ROAD_AS_PAPER)
    assert set(LIBRARY) | SAME_ROAD_AS_PAPER | {"paper", "authors"} == set(scenario_profile_names())


@pytest.mark.parametrize("name", sorted(LIBRARY))
def test_library_net_is_what_netconvert_builds(name: str, tmp_path: Path) -> None:
    built = build_network(sources(name, tmp_path))
    assert net_summary(built) == net_summary(library_net(name))


@pytest.mark.parametrize("name", sorted(LIBRARY))
def test_library_geometry(name: str) -> None:
    merge_start, ramp_end, road_end, lanes, ramp_edges, along_x = LIBRARY[name]
    config = ScenarioConfig.from_profile(name)
    assert Path(config.net_file) == library_net(name)
    assert Path(config.vtype_file) == LIBRARY_DIR / name / "vtypes.add.xml"
    geo = load_geometry(config.net_file, config.edges)
    assert (geo.merge_start_m, geo.ramp_end_m, geo.road_length_m) == (
        merge_start,
        ramp_end,
        road_end,
    )
    assert geo.highway_lanes == lanes
    assert geo.ramp_edges == ramp_edges
    assert geo.along_lanes is not along_x
    assert geo.ramp[0].start_m == 0.0
    roles = geo.lane_roles
    assert sum(role == "highway" for role in roles.values()) == lanes * len(geo.highway_edges)
    ramp_lanes = {lane for lane, role in roles.items() if role == "ramp"}
    assert ramp_lanes == {s.lane_id for s in geo.ramp}


def test_build_net_script_names_the_library(capsys: pytest.CaptureFixture[str]) -> None:
    build_net = load_script("build_net")
    with pytest.raises(SystemExit) as info:
        build_net.main(["--scenario", "nope"])
    assert info.value.code == 2
    assert "--scenario nope: expected one of ['curved', 'i80', 'long-merge', 'two-lane']" in (
        capsys.readouterr().err
    )


def test_two_lane_ramp_is_its_own_edge_feeding_an_acceleration_lane() -> None:
    geo = load_geometry(library_net("two-lane"))
    assert [s.lane_id for s in geo.ramp] == ["ramp_0", "merge_0"]
    assert [s.lane_id for s in geo.highway] == ["approach_0", "merge_1", "exit_0"]
    assert geo.route_from("ramp") == ("ramp", "merge", "exit")
    assert geo.route_from("approach") == ("approach", "merge", "exit")
    assert geo.lane_offsets["merge_2"] == 65.0
    assert geo.lane_offsets["exit_1"] == 213.0


def test_the_lane_to_the_left() -> None:
    two_lane = load_geometry(library_net("two-lane"))
    assert two_lane.left_of("ramp_0") is None  # the ramp's own edge: no highway beside it
    assert two_lane.left_of("merge_0") == "merge_1"  # the acceleration lane: the highway's right
    assert two_lane.left_of("merge_1") == "merge_2"
    assert two_lane.left_of("merge_2") is None
    assert two_lane.left_of("exit_0") == "exit_1"
    paper = load_geometry(DEFAULT_NET_FILE)
    assert paper.left_of("approach_0") == "approach_1"
    assert paper.left_of("merge_1") is None  # one highway lane: nothing to its left
    assert paper.left_of("exit_0") is None


def test_a_folder_path_is_a_profile(tmp_path: Path) -> None:
    folder = tmp_path / "mine"
    shutil.copytree(LIBRARY_DIR / "two-lane", folder)
    table, label = scenario_profile(folder)
    assert label == str(folder)
    assert Path(table["net_file"]) == folder.resolve() / NET_FILE_NAME
    config = ScenarioConfig.from_profile(folder, n_highway_cars=2)
    assert config.n_highway_cars == 2
    assert Path(config.net_file) == folder.resolve() / NET_FILE_NAME


def test_an_unknown_profile_names_the_library() -> None:
    with pytest.raises(
        ValueError, match=r"unknown scenario profile 'nope': expected one of \[.*'two-lane'"
    ):
        ScenarioConfig.from_profile("nope")


def run_random(config: ScenarioConfig, seed: int) -> tuple[list[tuple[float, ...]], bytes]:
    """Reset and RANDOM_STEPS seeded random actions (resetting after an episode's end): every
    step's ego position, speed, lane and highway cars, and the FCD file's bytes."""
    env = SumoMergeEnv(config)
    try:
        env.action_space.seed(seed)
        env.reset(seed=seed)
        rows = []
        for _ in range(RANDOM_STEPS):
            obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
            rows.append((info["ego_x_m"], info["ego_speed_mps"], info["merged"], reward))
            rows.append(tuple(float(v) for v in obs))
            rows.append(tuple(x for car in env.highway_cars for x in car))
            if terminated or truncated:
                env.reset()
    finally:
        env.close()
    return rows, Path(config.fcd_path).read_bytes()


@pytest.mark.sumo
@pytest.mark.parametrize("name", sorted(LIBRARY))
def test_library_scenario_runs_reproducibly(name: str, tmp_path: Path) -> None:
    config = ScenarioConfig.from_profile(name, fcd_path=tmp_path / "fcd.xml")
    first, first_fcd = run_random(config, seed=3)
    again, again_fcd = run_random(config, seed=3)
    other, _ = run_random(config, seed=4)
    assert first == again
    assert hashlib.sha256(first_fcd).digest() == hashlib.sha256(again_fcd).digest()
    assert first != other
    assert b'<vehicle id="ego"' in first_fcd and b'<vehicle id="hw.0"' in first_fcd


@pytest.mark.sumo
@pytest.mark.parametrize("name", PAPER_LENGTHS)
def test_positions_along_lanes_give_the_paper_trajectories(name: str, tmp_path: Path) -> None:
    # A road of the paper's lengths along its lanes, bent or with its ramp on an edge of its own,
    # is the paper's road: the same seed and actions give the paper's episode.
    paper, _ = run_random(ScenarioConfig(fcd_path=tmp_path / "paper.xml"), seed=5)
    config = ScenarioConfig.from_profile(name, fcd_path=tmp_path / "fcd.xml", **PAPER_TRAFFIC)
    bent, _ = run_random(config, seed=5)
    assert len(bent) == len(paper)
    for ours, theirs in zip(bent, paper, strict=True):
        assert ours == pytest.approx(theirs, abs=TRAJECTORY_TOLERANCE_M)
    # The ego keeps to the ramp and the highway's rightmost lane, and so do the highway cars.
    geo = load_geometry(config.net_file)
    lanes = read_fcd(config.fcd_path)
    assert any(info[2] for info in bent[::3])  # the random driver merged at least once
    rightmost = {s.lane_id for s in geo.highway}
    assert set(lanes[lanes["vehicle_id"] == "ego"]["lane_id"]) <= rightmost | {
        s.lane_id for s in geo.ramp
    }
    assert set(lanes[lanes["vehicle_id"] != "ego"]["lane_id"]) <= rightmost


def scripted(config: ScenarioConfig) -> list[dict]:
    """A hand-built start and scripted actions: the ego at constant speed across the junction
    at 65 m, then a merge in front of a highway car; every step's info."""
    env = SumoMergeEnv(config)
    try:
        initial = InitialState(ego_x_m=60.0, ego_speed_mps=10.0, highway=((150.0, 10.0),))
        _, info = env.reset(seed=0, options={"initial_state": initial})
        infos = [info]
        for lane_p in [0.0] * 20 + [1.0] * 5:
            infos.append(env.step(np.array([0.0, lane_p], dtype=np.float32))[4])
    finally:
        env.close()
    return infos


@pytest.mark.sumo
def test_curved_road_keeps_the_paper_kinematics() -> None:
    # On the arc, x += v dt for the ego at constant speed, read back from SUMO's lane positions,
    # and the highway car ahead of the merged ego is where it is on the paper's road.
    curved = scripted(ScenarioConfig.from_profile("curved", n_highway_cars=0))
    paper = scripted(ScenarioConfig(n_highway_cars=0))
    for step, info in enumerate(curved[:21]):
        assert info["ego_x_m"] == pytest.approx(60.0 + step, abs=TRAJECTORY_TOLERANCE_M)
    assert curved[21]["merged"]
    assert curved[-1]["ego_lane"] == "highway"
    for ours, theirs in zip(curved, paper, strict=True):
        for key in ("ego_x_m", "ego_speed_mps", "front_gap_m"):
            assert ours[key] == pytest.approx(theirs[key], abs=TRAJECTORY_TOLERANCE_M), key
        assert (ours["merged"], ours["collision"]) == (theirs["merged"], theirs["collision"])


# ---------------------------------------------------------------------------- not a merge
def test_two_dead_ending_lanes(tmp_path: Path) -> None:
    src = sources("two-lane", tmp_path)
    edit_xml(
        src / "merge.con.xml",
        lambda root: root.remove(find(root, "connection", **{"from": "merge", "fromLane": "2"})),
    )
    net_file = build_network(src)
    message = error_of(net_file)
    assert message.startswith(f"{net_file}: lanes ['merge_0', 'merge_2']: each dead-ends")


def test_a_ramp_joining_no_highway(tmp_path: Path) -> None:
    # The ramp edge ends at a node of its own, short of the highway.
    src = sources("two-lane", tmp_path)

    def add_node(root: ET.Element) -> None:
        ET.SubElement(root, "node", {"id": "nowhere", "x": "60", "y": "-20", "type": "priority"})

    def reroute(root: ET.Element) -> None:
        ramp = find(root, "edge", id="ramp")
        ramp.set("to", "nowhere")
        del ramp.attrib["shape"]

    edit_xml(src / "merge.nod.xml", add_node)
    edit_xml(src / "merge.edg.xml", reroute)
    edit_xml(
        src / "merge.con.xml",
        lambda root: root.remove(find(root, "connection", **{"from": "ramp"})),
    )
    net_file = build_network(src)
    message = error_of(net_file)
    assert message.startswith(
        f"{net_file}: edge 'ramp': leads nowhere: it joins neither the highway"
    )


def test_a_highway_that_branches(tmp_path: Path) -> None:
    # The highway after the merge splits into "main" and "off".
    src = sources("two-lane", tmp_path)

    def add_node(root: ET.Element) -> None:
        ET.SubElement(root, "node", {"id": "off_end", "x": "300", "y": "-30", "type": "priority"})

    def add_edge(root: ET.Element) -> None:
        find(root, "edge", id="exit").set("id", "main")
        ET.SubElement(
            root, "edge", {"id": "off", "from": "ramp_end", "to": "off_end", "numLanes": "1"}
        )

    def connect(root: ET.Element) -> None:
        for conn in root.iter("connection"):
            if conn.get("to") == "exit":
                conn.set("to", "main")
        ET.SubElement(
            root, "connection", {"from": "merge", "to": "off", "fromLane": "1", "toLane": "0"}
        )

    edit_xml(src / "merge.nod.xml", add_node)
    edit_xml(src / "merge.edg.xml", add_edge)
    edit_xml(src / "merge.con.xml", connect)
    net_file = build_network(src)
    message = error_of(net_file)
    assert message.startswith(
        f"{net_file}: lane 'merge_1': the highway branches after it, onto edges ['main', 'off']"
    )
    # Naming the highway's edge settles the branch; the off-ramp is still no part of a merge.
    message = error_of(net_file, RoadEdges(exit="main"))
    assert message.startswith(f"{net_file}: edge 'off': leads nowhere")


def test_too_many_highway_lanes(tmp_path: Path) -> None:
    src = sources("i80", tmp_path)
    lanes = MAX_HIGHWAY_LANES + 1

    def widen(root: ET.Element) -> None:
        for edge_id, count in (("approach", lanes), ("merge", lanes + 1), ("exit", lanes)):
            find(root, "edge", id=edge_id).set("numLanes", str(count))

    def connect(root: ET.Element) -> None:
        for i in (lanes - 1,):
            ET.SubElement(
                root,
                "connection",
                {"from": "approach", "to": "merge", "fromLane": str(i), "toLane": str(i + 1)},
            )
            ET.SubElement(
                root,
                "connection",
                {"from": "merge", "to": "exit", "fromLane": str(i + 1), "toLane": str(i)},
            )

    edit_xml(src / "merge.edg.xml", widen)
    edit_xml(src / "merge.con.xml", connect)
    net_file = build_network(src)
    message = error_of(net_file)
    assert message == (
        f"{net_file}: edge 'approach': has {lanes} lanes of highway, expected 1 to "
        f"{MAX_HIGHWAY_LANES}"
    )


def test_a_ramp_that_starts_after_the_road_start(tmp_path: Path) -> None:
    src = sources("two-lane", tmp_path)
    edit_xml(src / "merge.edg.xml", lambda root: find(root, "edge", id="ramp").set("length", "40"))
    net_file = build_network(src)
    message = error_of(net_file)
    assert message.startswith(
        f"{net_file}: lane 'ramp_0': the on-ramp starts 25.0 m after the highway's start"
    )


def test_an_acceleration_lane_that_forbids_merging(tmp_path: Path) -> None:
    text = library_net("long-merge").read_text(encoding="utf-8")
    old = 'length="248.00" shape="65.00,-4.80 313.00,-4.80"'
    assert text.count(old) == 1
    net_file = tmp_path / "blocked.net.xml"
    net_file.write_text(text.replace(old, old + ' changeLeft="emergency"'), encoding="utf-8")
    message = error_of(net_file)
    assert message.startswith(
        f"{net_file}: lane 'merge_0': changeLeft='emergency' blocks merging at the ramp's end"
    )


def test_internal_links_on_a_curved_road(tmp_path: Path) -> None:
    src = sources("curved", tmp_path)
    cfg = (src / "merge.netccfg").read_text(encoding="utf-8")
    on = cfg.replace('<no-internal-links value="true"/>', '<no-internal-links value="false"/>')
    assert on != cfg
    (src / "merge.netccfg").write_text(on, encoding="utf-8")
    net_file = build_network(src)
    message = error_of(net_file)
    assert message.startswith(
        f"{net_file}: connection approach_0 -> merge_0: runs through a junction-internal lane"
    )


def test_the_env_refuses_a_network_that_is_no_merge_before_sumo_starts(tmp_path: Path) -> None:
    # Not marked "sumo": the test fails if SUMO is started.
    src = sources("two-lane", tmp_path)
    edit_xml(
        src / "merge.con.xml",
        lambda root: root.remove(find(root, "connection", **{"from": "merge", "fromLane": "2"})),
    )
    net_file = build_network(src)
    with pytest.raises(ScenarioError, match=r"lanes \['merge_0', 'merge_2'\]: each dead-ends"):
        SumoMergeEnv(ScenarioConfig.from_profile("two-lane", net_file=net_file))


def test_the_paper_network_is_read_as_x_coordinates() -> None:
    geo = load_geometry(DEFAULT_NET_FILE)
    assert not geo.along_lanes
    assert geo.highway_lanes == 1
    assert geo.ramp_edges == ()
    assert sumolib.net.readNet(str(DEFAULT_NET_FILE)).getEdge("merge").getLaneNumber() == 2


@pytest.mark.sumo
def test_a_merge_just_short_of_a_separate_ramps_zone_lands_at_its_start():
    """The authors' merge rule tests the position after the move; the ego is merged at its
    position before it, which on `two-lane` may lie on the highway edge beside the ramp, off the
    ego's route: SUMO's moveTo would refuse. It lands at the merge zone's start instead."""
    scenario = ScenarioConfig.from_profile("two-lane", merge_rule="authors")
    env = SumoMergeEnv(scenario)
    try:
        state = InitialState(ego_x_m=64.8, ego_speed_mps=29.0)
        env.reset(seed=0, options={"initial_state": state})
        _, _, terminated, _, info = env.step(np.array([0.0, 1.0], dtype=np.float32))
        assert info["merged"] and not terminated
        assert info["ego_x_m"] == pytest.approx(65.0 + 29.0 * scenario.dt_s)
    finally:
        env.close()
