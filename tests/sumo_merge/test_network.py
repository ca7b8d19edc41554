"""Scenario geometry and vehicle types read from real SUMO files.

Covers the committed network (road dimensions, lanes, ``segment`` and ``route_from``), a rebuild
of it with the real ``netconvert``, edited and rebuilt networks (the environment follows the
edit), every kind of bad network (rejected with a message naming the file and the element) and
:func:`sumo_merge.network.load_vehicle_types`.
"""

from __future__ import annotations

import re
import shutil
import xml.etree.ElementTree as ET
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import sumolib

import sumo_merge
from sumo_merge.netbuild import build_network
from sumo_merge.network import (
    RoadEdges,
    ScenarioError,
    check_net_file,
    check_vtype_file,
    load_geometry,
    load_vehicle_types,
)
from sumo_net import DEFAULT_NET_FILE, DEFAULT_VTYPE_FILE, NET_DIR

SOURCES = ("merge.nod.xml", "merge.edg.xml", "merge.con.xml", "merge.netccfg")
ROAD_LENGTH_M = 263.0
RAMP_END_M = 213.0
MERGE_START_M = 65.0
EDITED_RAMP_END_M = 180.0
EDITED_MERGE_START_M = 80.0
VEHICLE_LENGTH_M = 5.0
LANE_ROLES = {
    "approach_0": "ramp",
    "merge_0": "ramp",
    "approach_1": "highway",
    "merge_1": "highway",
    "exit_0": "highway",
}
EGO_START_X_M = 170.0
EGO_START_SPEED_MPS = 20.0
MAX_TEST_STEPS = 200
RAMP_END_SLACK_M = EGO_START_SPEED_MPS * 0.1  # one step of driving at the start speed


# ---------------------------------------------------------------------------- helpers
@pytest.fixture
def net_src(tmp_path: Path) -> Path:
    """A copy of the netconvert sources in ``tmp_path``."""
    for name in SOURCES:
        shutil.copy(NET_DIR / name, tmp_path / name)
    return tmp_path


def rebuild(src: Path) -> Path:
    """Run the real netconvert on the sources in ``src``; return the built ``merge.net.xml``."""
    return build_network(src)


def edit_xml(path: Path, edit: Callable[[ET.Element], None]) -> None:
    """Parse ``path``, apply ``edit`` to its root element and write it back."""
    tree = ET.parse(path)
    edit(tree.getroot())
    tree.write(path, encoding="UTF-8", xml_declaration=True)


def find(root: ET.Element, tag: str, **attrs: str) -> ET.Element:
    """The unique element ``tag`` below ``root`` with the given attribute values."""
    hits = [
        el for el in root.iter(tag) if all(el.get(key) == value for key, value in attrs.items())
    ]
    assert len(hits) == 1, f"expected one <{tag} {attrs}>, found {len(hits)}"
    return hits[0]


def move_node(src: Path, node_id: str, **coords: float) -> None:
    """Set the coordinates (``x=``, ``y=``) of a node in ``merge.nod.xml``."""

    def edit(root: ET.Element) -> None:
        node = find(root, "node", id=node_id)
        for key, value in coords.items():
            node.set(key, repr(float(value)))

    edit_xml(src / "merge.nod.xml", edit)


def error_of(net_file: Path, edges: RoadEdges | None = None) -> str:
    """The ScenarioError message of loading ``net_file``."""
    with pytest.raises(ScenarioError) as info:
        load_geometry(net_file, edges)
    return str(info.value)


def net_summary(net_file: Path) -> dict[str, object]:
    """Edges, lanes (id, length, shape) and connections of a network, as sumolib reads it."""
    net = sumolib.net.readNet(str(net_file))
    edges = {}
    for edge in net.getEdges():
        lanes = []
        for lane in edge.getLanes():
            connections = sorted(
                (
                    c.getFromLane().getID(),
                    c.getToLane().getID(),
                    c.getDirection(),
                    c.getState(),
                )
                for c in lane.getOutgoing()
            )
            shape = [tuple(round(v, 6) for v in point) for point in lane.getShape()]
            lanes.append((lane.getID(), round(lane.getLength(), 6), shape, connections))
        edges[edge.getID()] = (
            edge.getFromNode().getID(),
            edge.getToNode().getID(),
            lanes,
        )
    return edges


# ---------------------------------------------------------------------------- committed network
@pytest.fixture(scope="module")
def geometry() -> sumo_merge.RoadGeometry:
    return load_geometry(DEFAULT_NET_FILE)


def test_committed_dimensions(geometry: sumo_merge.RoadGeometry) -> None:
    assert geometry.road_length_m == ROAD_LENGTH_M
    assert geometry.ramp_end_m == RAMP_END_M
    assert geometry.merge_start_m == MERGE_START_M
    assert geometry.net_file == DEFAULT_NET_FILE
    assert geometry.edges == RoadEdges()


def test_committed_lane_lengths(geometry: sumo_merge.RoadGeometry) -> None:
    net = sumolib.net.readNet(str(DEFAULT_NET_FILE))
    expected = {"approach": 65.0, "merge": 148.0, "exit": 50.0}
    for edge_id, length in expected.items():
        for lane in net.getEdge(edge_id).getLanes():
            assert lane.getLength() == length, lane.getID()
    for seg in geometry.ramp + geometry.highway:
        assert seg.end_m - seg.start_m == expected[seg.edge_id], seg.lane_id


def test_committed_segments(geometry: sumo_merge.RoadGeometry) -> None:
    assert [s.lane_id for s in geometry.ramp] == ["approach_0", "merge_0"]
    assert [s.lane_id for s in geometry.highway] == ["approach_1", "merge_1", "exit_0"]
    assert [(s.start_m, s.end_m) for s in geometry.highway] == [
        (0.0, 65.0),
        (65.0, 213.0),
        (213.0, 263.0),
    ]
    assert [(s.edge_id, s.lane_index) for s in geometry.ramp] == [("approach", 0), ("merge", 0)]


def test_lane_roles(geometry: sumo_merge.RoadGeometry) -> None:
    assert geometry.lane_roles == LANE_ROLES


@pytest.mark.parametrize(
    ("role", "x_m", "lane_id"),
    [
        ("ramp", 0.0, "approach_0"),
        ("highway", 0.0, "approach_1"),
        ("ramp", 64.999, "approach_0"),
        ("highway", 64.999, "approach_1"),
        ("ramp", 65.0, "merge_0"),
        ("highway", 65.0, "merge_1"),
        ("ramp", 212.999, "merge_0"),
        ("highway", 212.999, "merge_1"),
        ("ramp", 213.0, "merge_0"),  # the ramp's last end
        ("highway", 213.0, "exit_0"),
        ("highway", 262.9, "exit_0"),
        ("highway", 263.0, "exit_0"),  # the road's last end
    ],
)
def test_segment_lookup(
    geometry: sumo_merge.RoadGeometry, role: str, x_m: float, lane_id: str
) -> None:
    assert geometry.segment(role, x_m).lane_id == lane_id


@pytest.mark.parametrize(
    ("role", "x_m"), [("ramp", 213.5), ("ramp", -0.1), ("highway", 263.1), ("highway", -1.0)]
)
def test_segment_outside_raises(geometry: sumo_merge.RoadGeometry, role: str, x_m: float) -> None:
    with pytest.raises(ValueError, match=role):
        geometry.segment(role, x_m)


def test_route_from(geometry: sumo_merge.RoadGeometry) -> None:
    assert geometry.route_from("approach") == ("approach", "merge", "exit")
    assert geometry.route_from("merge") == ("merge", "exit")
    assert geometry.route_from("exit") == ("exit",)


# ---------------------------------------------------------------------------- rebuild and edits
def test_rebuild_matches_committed(net_src: Path) -> None:
    built = rebuild(net_src)
    assert built == net_src / "merge.net.xml"
    assert net_summary(built) == net_summary(DEFAULT_NET_FILE)
    rebuilt = load_geometry(built)
    committed = load_geometry(DEFAULT_NET_FILE)
    assert rebuilt.highway == committed.highway
    assert rebuilt.ramp == committed.ramp


@pytest.mark.sumo
def test_edited_ramp_end_moves_the_scenario(net_src: Path) -> None:
    move_node(net_src, "ramp_end", x=EDITED_RAMP_END_M)
    net_file = rebuild(net_src)
    geo = load_geometry(net_file)
    assert geo.ramp_end_m == EDITED_RAMP_END_M
    assert geo.merge_start_m == MERGE_START_M
    assert geo.road_length_m == ROAD_LENGTH_M

    env = sumo_merge.SumoMergeEnv(sumo_merge.ScenarioConfig(net_file=net_file, n_highway_cars=0))
    try:
        assert env.ramp_end_m == EDITED_RAMP_END_M
        initial = sumo_merge.InitialState(ego_x_m=EGO_START_X_M, ego_speed_mps=EGO_START_SPEED_MPS)
        env.reset(options={"initial_state": initial})
        action = np.array([0.0, 0.0], dtype=np.float32)
        terminated = truncated = False
        info: dict = {}
        for _ in range(MAX_TEST_STEPS):
            _, _, terminated, truncated, info = env.step(action)
            if terminated or truncated:
                break
        assert terminated
        assert not truncated
        assert info["collision"] is True
        assert info["ego_lane"] == "ramp"
        assert info["ego_x_m"] == pytest.approx(EDITED_RAMP_END_M, abs=RAMP_END_SLACK_M)
        assert info["ego_x_m"] < RAMP_END_M - RAMP_END_SLACK_M
    finally:
        env.close()


def test_edited_merge_start(net_src: Path) -> None:
    move_node(net_src, "merge_start", x=EDITED_MERGE_START_M)
    geo = load_geometry(rebuild(net_src))
    assert geo.merge_start_m == EDITED_MERGE_START_M
    assert geo.ramp_end_m == RAMP_END_M
    assert geo.road_length_m == ROAD_LENGTH_M


# ---------------------------------------------------------------------------- bad networks
def test_missing_net_file(tmp_path: Path) -> None:
    missing = tmp_path / "nothing.net.xml"
    with pytest.raises(FileNotFoundError) as info:
        load_geometry(missing)
    assert str(missing) in str(info.value)


def test_malformed_net_file(tmp_path: Path) -> None:
    text = DEFAULT_NET_FILE.read_text(encoding="utf-8")
    broken = tmp_path / "broken.net.xml"
    broken.write_text(text[: len(text) // 2], encoding="utf-8")
    message = error_of(broken)
    assert str(broken) in message
    assert "file" in message
    assert "malformed XML" in message


def test_unknown_edge_id() -> None:
    message = error_of(DEFAULT_NET_FILE, RoadEdges(merge="nope"))
    assert str(DEFAULT_NET_FILE) in message
    assert "'nope'" in message


def test_merge_edge_with_one_lane(net_src: Path) -> None:
    def one_lane(root: ET.Element) -> None:
        find(root, "edge", id="merge").set("numLanes", "1")

    def reconnect(root: ET.Element) -> None:
        root.remove(find(root, "connection", **{"from": "approach", "fromLane": "0"}))
        find(root, "connection", **{"from": "approach", "fromLane": "1"}).set("toLane", "0")
        find(root, "connection", **{"from": "merge"}).set("fromLane", "0")

    edit_xml(net_src / "merge.edg.xml", one_lane)
    edit_xml(net_src / "merge.con.xml", reconnect)
    net_file = rebuild(net_src)
    message = error_of(net_file)
    assert str(net_file) in message
    assert "edge 'merge'" in message
    assert "1 lanes" in message


def test_exit_edge_with_two_lanes(net_src: Path) -> None:
    edit_xml(
        net_src / "merge.edg.xml", lambda root: find(root, "edge", id="exit").set("numLanes", "2")
    )
    net_file = rebuild(net_src)
    message = error_of(net_file)
    assert str(net_file) in message
    assert "edge 'exit'" in message
    assert "2 lanes" in message


def test_ramp_lane_that_ends_at_a_lane_drop(net_src: Path) -> None:
    # merge_0 leads into exit_0 like merge_1: a lane drop, the acceleration lane's end as
    # netconvert draws it without a connection file. Its end is the ramp end.
    def add_connection(root: ET.Element) -> None:
        ET.SubElement(
            root, "connection", {"from": "merge", "to": "exit", "fromLane": "0", "toLane": "0"}
        )

    edit_xml(net_src / "merge.con.xml", add_connection)
    net_file = rebuild(net_src)
    net = sumolib.net.readNet(str(net_file))
    assert net.getEdge("merge").getLane(0).getOutgoing()  # the edit took effect
    geo = load_geometry(net_file)
    assert (geo.merge_start_m, geo.ramp_end_m, geo.road_length_m) == (65.0, 213.0, 263.0)
    assert [s.lane_id for s in geo.ramp] == ["approach_0", "merge_0"]


def test_ramp_lane_that_continues_as_a_highway_lane(net_src: Path) -> None:
    # merge_0 continues as a second exit lane: no lane ends, so there is no merge.
    edit_xml(
        net_src / "merge.edg.xml", lambda root: find(root, "edge", id="exit").set("numLanes", "2")
    )

    def connect(root: ET.Element) -> None:
        find(root, "connection", **{"from": "merge"}).set("toLane", "1")
        ET.SubElement(
            root, "connection", {"from": "merge", "to": "exit", "fromLane": "0", "toLane": "0"}
        )

    edit_xml(net_src / "merge.con.xml", connect)
    net_file = rebuild(net_src)
    message = error_of(net_file)
    assert message.startswith(f"{net_file}: edge 'merge': has 2 lanes and none of them ends")


def test_ramp_lane_changes_not_blocked(net_src: Path) -> None:
    def allow_change(root: ET.Element) -> None:
        lane = find(find(root, "edge", id="approach"), "lane", index="0")
        del lane.attrib["changeLeft"]

    edit_xml(net_src / "merge.edg.xml", allow_change)
    net_file = rebuild(net_src)
    message = error_of(net_file)
    assert str(net_file) in message
    assert "'approach_0'" in message
    assert "changeLeft" in message


def test_merge_start_beyond_ramp_end_reverses_merge_lane(net_src: Path) -> None:
    move_node(net_src, "merge_start", x=250.0)  # the merge edge now runs backwards
    net_file = rebuild(net_src)
    message = error_of(net_file)
    assert message.startswith(f"{net_file}: lane 'merge_0': turns by 180 degrees from 'approach_0'")


def test_ramp_end_beyond_road_end_reverses_exit_lane(net_src: Path) -> None:
    move_node(net_src, "ramp_end", x=300.0)  # the exit edge now runs backwards
    net_file = rebuild(net_src)
    message = error_of(net_file)
    assert message.startswith(f"{net_file}: lane 'exit_0': turns by 180 degrees from 'merge_1'")


def hand_edit_net(tmp_path: Path, old: str, new: str) -> Path:
    """A copy of the committed network with one lane's ``length``/``shape`` text replaced."""
    text = DEFAULT_NET_FILE.read_text(encoding="utf-8")
    assert text.count(old) == 1, old
    path = tmp_path / "edited.net.xml"
    path.write_text(text.replace(old, new), encoding="utf-8")
    return path


def test_ramp_longer_than_road(tmp_path: Path) -> None:
    # merge_0 drawn consistently (straight along x, length = x extent) up to 300 m > 263 m.
    net_file = hand_edit_net(
        tmp_path,
        'length="148.00" shape="65.00,-4.80 213.00,-4.80"',
        'length="235.00" shape="65.00,-4.80 300.00,-4.80"',
    )
    message = error_of(net_file)
    assert str(net_file) in message
    assert "edge 'exit'" in message
    assert "ramp end 300.0 m is not before road end 263.0 m" in message


def test_merge_zone_of_zero_length(tmp_path: Path) -> None:
    # merge_0 of length 0: the ramp ends where the merge zone starts. A lane's length must be
    # positive, so the value check refuses it before the geometry is read.
    net_file = hand_edit_net(
        tmp_path,
        'length="148.00" shape="65.00,-4.80 213.00,-4.80"',
        'length="0.00" shape="65.00,-4.80 65.00,-4.80"',
    )
    message = error_of(net_file)
    assert message.startswith(f"{net_file}: lane 'merge_0' (line ")
    assert "length = '0.00': expected a finite number > 0" in message


def test_a_bent_exit_is_measured_along_its_lane(net_src: Path) -> None:
    move_node(net_src, "end", y=30.0)  # the exit lane becomes diagonal: a bend, not an error
    net_file = rebuild(net_src)
    geo = load_geometry(net_file)
    exit_length = sumolib.net.readNet(str(net_file)).getEdge("exit").getLane(0).getLength()
    assert exit_length > 50.0  # longer than its x extent
    assert geo.along_lanes
    assert (geo.merge_start_m, geo.ramp_end_m) == (MERGE_START_M, RAMP_END_M)
    assert geo.road_length_m == RAMP_END_M + exit_length
    assert geo.lane_offsets["exit_0"] == RAMP_END_M


def test_a_lane_longer_than_its_x_extent_counts_its_length(tmp_path: Path) -> None:
    # SUMO drives a lane by its length, whatever its shape: so do the positions.
    net_file = hand_edit_net(
        tmp_path,
        'length="50.00" shape="213.00,-1.60 263.00,-1.60"',
        'length="60.00" shape="213.00,-1.60 263.00,-1.60"',
    )
    geo = load_geometry(net_file)
    assert geo.along_lanes
    assert geo.road_length_m == RAMP_END_M + 60.0


def test_lanes_of_one_edge_of_different_lengths(tmp_path: Path) -> None:
    net_file = hand_edit_net(
        tmp_path,
        'length="148.00" shape="65.00,-4.80 213.00,-4.80"',
        'length="150.00" shape="65.00,-4.80 213.00,-4.80"',
    )
    message = error_of(net_file)
    assert message.startswith(f"{net_file}: edge 'merge': its lanes differ in length")


# ----------------------------------------------------------------- values SUMO must not see
BAD_NUMBERS = ("nan", "inf", "-inf", "", "abc")
"""Values no numeric attribute of a SUMO file may hold."""


def edited_net(tmp_path: Path, tag: str, element_id: str | None, attr: str, value: str) -> Path:
    """A copy of the committed network with one attribute of one element set to ``value``."""
    path = tmp_path / "edited.net.xml"
    shutil.copy(DEFAULT_NET_FILE, path)

    def edit(root: ET.Element) -> None:
        element = find(root, tag, id=element_id) if element_id else find(root, tag)
        element.set(attr, value)

    edit_xml(path, edit)
    return path


NET_VALUE_CASES = [
    ("lane", "approach_0", "length", (*BAD_NUMBERS, "-65", "0")),
    ("lane", "exit_0", "speed", (*BAD_NUMBERS, "-1", "0")),
    ("lane", "merge_1", "width", (*BAD_NUMBERS, "-3.2", "0")),
    ("lane", "merge_0", "shape", ("0.00,nan 65.00,-4.80", "65.00,-4.80 inf,-4.80", "65,-4.8", "")),
    ("lane", "approach_1", "index", ("-1", "1.5", "x", "")),
    ("junction", "end", "x", BAD_NUMBERS),
    ("junction", "ramp_end", "shape", ("213.00,nan 213.00,-6.40",)),
    ("location", None, "netOffset", ("nan,0.00", "0.00", "")),
    ("location", None, "convBoundary", ("0.00,0.00,inf,0.00", "0,0,263")),
]


@pytest.mark.parametrize(
    ("tag", "element_id", "attr", "value"),
    [(t, i, a, v) for t, i, a, values in NET_VALUE_CASES for v in values],
)
def test_bad_network_values_are_named_before_sumo_reads_them(
    tmp_path: Path, tag: str, element_id: str | None, attr: str, value: str
) -> None:
    net_file = edited_net(tmp_path, tag, element_id, attr, value)
    message = error_of(net_file)
    element = f"{tag} {element_id!r}" if element_id else f"<{tag}>"
    assert message.startswith(f"{net_file}: {element} (line "), message
    assert f"{attr} = {value!r}: expected " in message, message


def test_a_network_sumo_would_crash_on_is_refused(tmp_path: Path) -> None:
    # Every lane length "nan": before the checks, SUMO died of a segmentation fault (exit 139).
    text = DEFAULT_NET_FILE.read_text(encoding="utf-8")
    path = tmp_path / "nan.net.xml"
    path.write_text(re.sub(r'length="[^"]*"', 'length="nan"', text), encoding="utf-8")
    with pytest.raises(ScenarioError, match=r"lane 'approach_0' \(line \d+\): length = 'nan'"):
        sumo_merge.SumoMergeEnv(sumo_merge.ScenarioConfig(net_file=path))


def test_a_network_with_a_detector_is_refused(tmp_path: Path) -> None:
    # An additional element in a network makes SUMO write a file wherever its "file" says.
    outside = tmp_path / "outside.xml"
    path = tmp_path / "detector.net.xml"
    shutil.copy(DEFAULT_NET_FILE, path)
    detector = {"id": "d", "lane": "exit_0", "pos": "1", "period": "1", "file": str(outside)}
    edit_xml(path, lambda root: root.append(ET.Element("e1Detector", detector)))
    message = error_of(path)
    assert f"{path}: e1Detector 'd' (line " in message
    assert "not an element of a SUMO network" in message


def test_a_doctype_is_refused(tmp_path: Path) -> None:
    text = DEFAULT_NET_FILE.read_text(encoding="utf-8")
    doctype = '<!DOCTYPE net [<!ENTITY ext SYSTEM "file:///etc/hostname">]>\n<net '
    path = tmp_path / "doctype.net.xml"
    path.write_text(text.replace("<net ", doctype, 1), encoding="utf-8")
    assert "<!DOCTYPE net>" in error_of(path)


def test_a_folder_given_as_the_network(tmp_path: Path) -> None:
    with pytest.raises(IsADirectoryError, match="is a folder, expected a file"):
        load_geometry(tmp_path)


def test_the_network_checks_let_every_committed_value_through() -> None:
    check_net_file(DEFAULT_NET_FILE)
    check_vtype_file(DEFAULT_VTYPE_FILE)


# ---------------------------------------------------------------------------- vehicle types
def write_vtypes(tmp_path: Path, edit: Callable[[ET.Element], None]) -> Path:
    path = tmp_path / "vtypes.add.xml"
    shutil.copy(DEFAULT_VTYPE_FILE, path)
    edit_xml(path, edit)
    return path


def test_committed_vehicle_types() -> None:
    types = load_vehicle_types(DEFAULT_VTYPE_FILE)
    assert types.ego_length_m == VEHICLE_LENGTH_M
    assert types.highway_length_m == VEHICLE_LENGTH_M
    assert (types.ego_type, types.highway_type) == ("ego", "highway")
    assert types.vtype_file == DEFAULT_VTYPE_FILE


def test_missing_ego_vtype(tmp_path: Path) -> None:
    path = write_vtypes(tmp_path, lambda root: root.remove(find(root, "vType", id="ego")))
    with pytest.raises(ScenarioError) as info:
        load_vehicle_types(path)
    assert str(path) in str(info.value)
    assert "'ego'" in str(info.value)


@pytest.mark.parametrize("type_id", ["ego", "highway"])
@pytest.mark.parametrize("length", ["abc", "-5", "0", "nan"])
def test_bad_vtype_length(tmp_path: Path, type_id: str, length: str) -> None:
    path = write_vtypes(
        tmp_path, lambda root: find(root, "vType", id=type_id).set("length", length)
    )
    with pytest.raises(ScenarioError) as info:
        load_vehicle_types(path)
    assert str(path) in str(info.value)
    assert f"vType {type_id!r}" in str(info.value)


def test_missing_vtype_file(tmp_path: Path) -> None:
    missing = tmp_path / "none.add.xml"
    with pytest.raises(FileNotFoundError) as info:
        load_vehicle_types(missing)
    assert str(missing) in str(info.value)


VTYPE_VALUE_CASES = [
    ("length", (*BAD_NUMBERS, "-5", "0")),
    ("maxSpeed", (*BAD_NUMBERS, "-1", "0")),
    ("accel", (*BAD_NUMBERS, "-10", "0")),
    ("decel", (*BAD_NUMBERS, "-10", "0")),
    ("emergencyDecel", ("nan", "inf", "0")),
    ("minGap", (*BAD_NUMBERS, "-1")),
    ("sigma", (*BAD_NUMBERS, "-0.1", "1.5")),
    ("tau", (*BAD_NUMBERS, "-1")),
    ("speedDev", ("nan", "-0.1")),
    ("speedFactor", ("nan", "-1", "norm(1,nan)")),
    ("lcStrategic", ("nan", "inf")),
]


@pytest.mark.parametrize("type_id", ["ego", "highway"])
@pytest.mark.parametrize(
    ("attr", "value"), [(a, v) for a, values in VTYPE_VALUE_CASES for v in values]
)
def test_bad_vtype_values_are_named_before_sumo_reads_them(
    tmp_path: Path, type_id: str, attr: str, value: str
) -> None:
    path = write_vtypes(tmp_path, lambda root: find(root, "vType", id=type_id).set(attr, value))
    with pytest.raises(ScenarioError) as info:
        load_vehicle_types(path)
    message = str(info.value)
    assert message.startswith(f"{path}: vType {type_id!r} (line "), message
    assert f"{attr} = {value!r}: expected " in message, message


@pytest.mark.parametrize(
    ("tag", "attrs"),
    [
        ("edgeData", {"id": "e", "file": "/tmp/outside.xml"}),
        ("vehicle", {"id": "intruder", "type": "highway", "depart": "0", "route": "r"}),
        ("include", {"href": "other.xml"}),
    ],
)
def test_a_vtype_file_holds_only_vehicle_types(tmp_path: Path, tag: str, attrs: dict) -> None:
    path = write_vtypes(tmp_path, lambda root: root.append(ET.Element(tag, attrs)))
    with pytest.raises(ScenarioError, match="not an element of a SUMO vehicle-type file"):
        load_vehicle_types(path)


def test_good_vtype_values_pass(tmp_path: Path) -> None:
    values = {"sigma": "0.5", "tau": "1.0", "speedFactor": "normc(1,0.1,0.2,2)", "vClass": "taxi"}

    def edit(root: ET.Element) -> None:
        for key, value in values.items():
            find(root, "vType", id="ego").set(key, value)

    path = write_vtypes(tmp_path, edit)
    assert load_vehicle_types(path).ego_length_m == VEHICLE_LENGTH_M
