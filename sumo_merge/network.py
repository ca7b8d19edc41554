"""Scenario geometry read from the SUMO network and vehicle-type files (with sumolib).

The environment never hard-codes road dimensions: it asks :func:`load_geometry` for them, so a
user who edits ``sumo_net/merge.nod.xml`` and rebuilds gets the edited scenario.

The network must be a straight road along the x axis made of three edges (ids configurable in
:class:`RoadEdges`):

* ``approach``: two lanes, lane 0 (SUMO's rightmost) the on-ramp, lane 1 the highway; lane changes
  forbidden (``changeLeft`` on lane 0 must not allow passenger cars). Its length is the merge start.
* ``merge``: two lanes, the legal merge zone; the ramp lane ``merge_0`` dead-ends at its end,
  which is the ramp end.
* ``exit``: one lane continuing the highway up to the road end.
"""

from __future__ import annotations

import xml.sax
from dataclasses import dataclass
from pathlib import Path

import sumolib

from .names import EGO_TYPE, HIGHWAY_TYPE, LaneRole
from .validation import fail

GEOMETRY_TOLERANCE_M = 1e-6
"""How far a lane's drawn length may differ from its x extent (m) and still count as straight."""

LANE_CHANGE_CLASS = "passenger"
"""SUMO vehicle class of the scenario's cars (the vType default); lane-change permissions are
checked for it."""


class ScenarioError(ValueError):
    """A SUMO file does not describe the merge scenario. The message names file, element, problem."""


@dataclass(frozen=True)
class RoadEdges:
    """SUMO edge ids of the three road sections."""

    approach: str = "approach"
    """Two-lane edge before the legal merge zone (lane changes blocked)."""
    merge: str = "merge"
    """Two-lane edge of the legal merge zone; its ramp lane dead-ends."""
    exit: str = "exit"
    """One-lane highway edge after the ramp end."""

    def __post_init__(self) -> None:
        for name in ("approach", "merge", "exit"):
            value = getattr(self, name)
            if not isinstance(value, str) or not value:
                fail(self, name, "a non-empty edge id")
        if len({self.approach, self.merge, self.exit}) != 3:
            raise ValueError(f"RoadEdges ids must be distinct, got {self}")


@dataclass(frozen=True)
class LaneSegment:
    """One SUMO lane as a stretch of road ``[start_m, end_m)`` of the ramp or the highway."""

    lane_id: str
    edge_id: str
    lane_index: int
    start_m: float
    end_m: float


@dataclass(frozen=True)
class RoadGeometry:
    """Everything the environment needs to know about the road, in metres from the road start."""

    net_file: Path
    road_length_m: float
    """End of the highway: the ego finishes when its front passes it."""
    ramp_end_m: float
    """End of the on-ramp lane (a dead end)."""
    merge_start_m: float
    """Start of the legal merge zone."""
    highway: tuple[LaneSegment, ...]
    """Highway lanes from the road start to the road end."""
    ramp: tuple[LaneSegment, ...]
    """Ramp lanes from the road start to the ramp end."""
    edges: RoadEdges

    def segment(self, role: LaneRole, x_m: float) -> LaneSegment:
        """The lane of ``role`` ("ramp" | "highway") that holds road position ``x_m``."""
        segments = self.ramp if role == "ramp" else self.highway
        for seg in segments:
            if seg.start_m <= x_m < seg.end_m:
                return seg
        last = segments[-1]
        if x_m == last.end_m:
            return last
        raise ValueError(
            f"x = {x_m} m is outside the {role} lanes [0, {last.end_m}] m of {self.net_file}"
        )

    def route_from(self, edge_id: str) -> tuple[str, ...]:
        """The route (edge ids) from ``edge_id`` to the road end."""
        order = (self.edges.approach, self.edges.merge, self.edges.exit)
        return order[order.index(edge_id) :]

    @property
    def lane_roles(self) -> dict[str, LaneRole]:
        """SUMO lane id -> "ramp" | "highway" (for FCD analysis)."""
        roles: dict[str, LaneRole] = {seg.lane_id: "highway" for seg in self.highway}
        roles.update({seg.lane_id: "ramp" for seg in self.ramp})
        return roles


def _fail(path: Path, element: str, problem: str) -> ScenarioError:
    return ScenarioError(f"{path}: {element}: {problem}")


def _read_net(path: Path) -> sumolib.net.Net:
    if not path.is_file():
        raise FileNotFoundError(f"SUMO network file not found: {path}")
    try:
        return sumolib.net.readNet(str(path), withInternal=False)
    except xml.sax.SAXException as exc:
        raise _fail(path, "file", f"malformed XML ({exc})") from exc
    except Exception as exc:  # sumolib raises bare KeyError/AttributeError on odd content
        raise _fail(
            path, "file", f"not a readable SUMO network ({type(exc).__name__}: {exc})"
        ) from exc


def _lane_change_attributes(path: Path) -> dict[str, dict[str, str]]:
    """lane id -> {"changeLeft": ..., "changeRight": ...} (sumolib's Lane does not keep them)."""
    attrs: dict[str, dict[str, str]] = {}
    for lane in sumolib.xml.parse(str(path), "lane", attr_conversions={}):
        attrs[lane.id] = {
            key: getattr(lane, key)
            for key in ("changeLeft", "changeRight")
            if lane.hasAttribute(key)
        }
    return attrs


def _segment(path: Path, edge, index: int, start_m: float) -> LaneSegment:
    lane = edge.getLane(index)
    length = lane.getLength()
    shape = lane.getShape()
    x0, x1 = shape[0][0], shape[-1][0]
    ys = {round(p[1], 6) for p in shape}
    element = f"lane {lane.getID()!r}"
    if len(ys) != 1 or abs((x1 - x0) - length) > GEOMETRY_TOLERANCE_M:
        raise _fail(
            path,
            element,
            f"must be a straight line along +x (shape {shape}, length {length} m); "
            "x must be the distance from the road start",
        )
    if abs(x0 - start_m) > GEOMETRY_TOLERANCE_M:
        raise _fail(
            path, element, f"starts at x = {x0} m, expected {start_m} m (end of the lane before)"
        )
    return LaneSegment(lane.getID(), edge.getID(), index, x0, x1)


def load_geometry(net_file: str | Path, edges: RoadEdges | None = None) -> RoadGeometry:
    """Read and check the merge scenario's geometry from a SUMO ``.net.xml``.

    Raises
    ------
    FileNotFoundError
        The file does not exist.
    ScenarioError
        Malformed XML, unknown edge ids, wrong lane counts, missing connections, a ramp that is
        longer than the road, a merge zone of non-positive length, lane changes not blocked before
        the merge zone, or lanes not laid along the x axis. The message names file and element.
    """
    path = Path(net_file)
    edges = edges or RoadEdges()
    net = _read_net(path)
    found = {}
    for role in ("approach", "merge", "exit"):
        edge_id = getattr(edges, role)
        if not net.hasEdge(edge_id):
            known = sorted(e.getID() for e in net.getEdges())
            raise _fail(
                path, f"edge {edge_id!r}", f"not in the network (RoadEdges.{role}); edges: {known}"
            )
        found[role] = net.getEdge(edge_id)
    approach, merge, exit_ = found["approach"], found["merge"], found["exit"]
    for role, edge, lanes in (("approach", approach, 2), ("merge", merge, 2), ("exit", exit_, 1)):
        if edge.getLaneNumber() != lanes:
            what = "a ramp lane (0) and a highway lane (1)" if lanes == 2 else "one highway lane"
            raise _fail(
                path,
                f"edge {edge.getID()!r}",
                f"has {edge.getLaneNumber()} lanes, expected {lanes}: {what} ({role} section)",
            )

    # Connections: ramp approach_0 -> merge_0 (dead end), highway approach_1 -> merge_1 -> exit_0.
    def connected(lane, to_lane) -> bool:
        return any(c.getToLane() is to_lane for c in lane.getOutgoing())

    checks = (
        (approach.getLane(0), merge.getLane(0), "ramp"),
        (approach.getLane(1), merge.getLane(1), "highway"),
        (merge.getLane(1), exit_.getLane(0), "highway"),
    )
    for from_lane, to_lane, role in checks:
        if not connected(from_lane, to_lane):
            raise _fail(
                path,
                f"lane {from_lane.getID()!r}",
                f"has no connection to {to_lane.getID()!r} ({role} lane must continue)",
            )
    if merge.getLane(0).getOutgoing():
        raise _fail(path, f"lane {merge.getLane(0).getID()!r}", "the ramp lane must dead-end")

    lc = _lane_change_attributes(path)
    ramp_lane = approach.getLane(0).getID()
    change_left = lc.get(ramp_lane, {}).get("changeLeft")
    if change_left is None or change_left == "all" or LANE_CHANGE_CLASS in change_left.split():
        raise _fail(
            path,
            f"lane {ramp_lane!r}",
            f"lane changes must be blocked before the merge zone: changeLeft={change_left!r}, "
            f'expected a value without {LANE_CHANGE_CLASS!r} (e.g. changeLeft="emergency")',
        )

    ramp = (_segment(path, approach, 0, 0.0),)
    ramp += (_segment(path, merge, 0, ramp[-1].end_m),)
    highway = (_segment(path, approach, 1, 0.0),)
    highway += (_segment(path, merge, 1, highway[-1].end_m),)
    highway += (_segment(path, exit_, 0, highway[-1].end_m),)
    merge_start = ramp[0].end_m
    ramp_end = ramp[-1].end_m
    road_length = highway[-1].end_m
    if merge_start >= ramp_end:
        raise _fail(
            path,
            f"edge {merge.getID()!r}",
            f"merge start {merge_start} m is not before ramp end {ramp_end} m",
        )
    if ramp_end >= road_length:
        raise _fail(
            path,
            f"edge {exit_.getID()!r}",
            f"ramp end {ramp_end} m is not before road end {road_length} m",
        )
    return RoadGeometry(
        net_file=path,
        road_length_m=road_length,
        ramp_end_m=ramp_end,
        merge_start_m=merge_start,
        highway=highway,
        ramp=ramp,
        edges=edges,
    )


@dataclass(frozen=True)
class VehicleTypes:
    """Lengths of the scenario's two SUMO vehicle types."""

    vtype_file: Path
    ego_length_m: float
    highway_length_m: float
    ego_type: str = EGO_TYPE
    highway_type: str = HIGHWAY_TYPE


def load_vehicle_types(
    vtype_file: str | Path, ego_type: str = EGO_TYPE, highway_type: str = HIGHWAY_TYPE
) -> VehicleTypes:
    """Read the vehicle lengths from a SUMO additional file holding ``<vType>`` elements."""
    path = Path(vtype_file)
    if not path.is_file():
        raise FileNotFoundError(f"SUMO vehicle-type file not found: {path}")
    try:
        vtypes = {vt.id: vt for vt in sumolib.xml.parse(str(path), "vType")}
    except xml.sax.SAXException as exc:
        raise _fail(path, "file", f"malformed XML ({exc})") from exc
    lengths = {}
    for type_id in (ego_type, highway_type):
        if type_id not in vtypes:
            raise _fail(path, f"vType {type_id!r}", f"missing; found {sorted(vtypes)}")
        vt = vtypes[type_id]
        raw = vt.length if vt.hasAttribute("length") else None
        try:
            length = float(raw) if raw is not None else float("nan")
        except ValueError:
            length = float("nan")
        if not length > 0:  # also rejects NaN
            raise _fail(
                path,
                f"vType {type_id!r}",
                f"length must be a positive number of metres, got {raw!r}",
            )
        lengths[type_id] = length
    return VehicleTypes(path, lengths[ego_type], lengths[highway_type], ego_type, highway_type)
