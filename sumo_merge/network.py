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

Both files are user-provided and SUMO reads them as they are: a value SUMO cannot handle (a lane
length of ``nan``) crashes it without a message, and an element that is no part of a network or of
a vehicle type (a detector with a ``file`` attribute) makes SUMO write files wherever it says.
So before sumolib or SUMO see a file, :func:`check_net_file` and :func:`check_vtype_file` read
every element and attribute: only the elements of a network (of vehicle types) are allowed, no
``DOCTYPE`` (whose entities could pull in other files), every number must be finite and within the
range SUMO's schema gives it (lengths, speeds and widths positive, coordinates and shapes finite,
indices non-negative integers, ``sigma`` in [0, 1], ...). A bad value raises
:class:`ScenarioError` naming the file, the element (``lane 'approach_0'``, line) and the
attribute.
"""

from __future__ import annotations

import math
import re
import xml.parsers.expat
import xml.sax
from collections.abc import Callable, Mapping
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


# ------------------------------------------------------------------ values of the SUMO files
_Rule = Callable[[str], str | None]
"""Checks one attribute value: None if it is good, else what was expected."""


def _number(text: str) -> float | None:
    try:
        return float(text)
    except ValueError:
        return None


def _real(low: float = -math.inf, *, low_open: bool = False, high: float = math.inf) -> _Rule:
    """A rule: a finite number in the range (``low`` excluded when ``low_open``)."""
    if low == -math.inf:
        expected = "a finite number"
    elif high < math.inf:
        expected = f"a number in [{low:g}, {high:g}]"
    else:
        expected = f"a finite number {'>' if low_open else '>='} {low:g}"

    def check(text: str) -> str | None:
        value = _number(text)
        ok = value is not None and math.isfinite(value) and value <= high
        ok = ok and (value > low if low_open else value >= low)
        return None if ok else expected

    return check


_positive = _real(0.0, low_open=True)
_non_negative = _real(0.0)
_finite = _real()
_unit = _real(0.0, high=1.0)


def _index(text: str) -> str | None:
    return None if re.fullmatch(r"\+?[0-9]+", text.strip()) else "an integer >= 0"


def _integer(text: str) -> str | None:
    return None if re.fullmatch(r"[+-]?[0-9]+", text.strip()) else "an integer"


def _coordinates(text: str, sizes: tuple[int, ...]) -> bool:
    parts = text.split(",")
    return len(parts) in sizes and _finite_all(parts)


def _finite_all(parts: list[str]) -> bool:
    values = [_number(p) for p in parts]
    return all(v is not None and math.isfinite(v) for v in values)


def _position(text: str) -> str | None:
    return None if _coordinates(text, (2, 3)) else "a point x,y of finite numbers"


def _boundary(text: str) -> str | None:
    return None if _coordinates(text, (4,)) else "four finite numbers x0,y0,x1,y1"


def _shape_of(minimum: int) -> _Rule:
    def check(text: str) -> str | None:
        points = text.split()
        if len(points) >= minimum and all(_coordinates(p, (2, 3)) for p in points):
            return None
        least = f"at least {minimum} " if minimum else ""
        return f"{least}points x,y[,z] of finite numbers, separated by spaces"

    return check


def _distribution(text: str) -> str | None:
    """A number >= 0 or a distribution ``name(a,b,...)`` of finite numbers (``speedFactor``)."""
    if _non_negative(text) is None:
        return None
    match = re.fullmatch(r"\s*[A-Za-z_]+\((.*)\)\s*", text)
    if match and _finite_all(match.group(1).split(",")):
        return None
    return "a finite number >= 0 or a distribution such as norm(1,0.1) of finite numbers"


NET_VALUES: Mapping[str, Mapping[str, _Rule]] = {
    "net": {
        "junctionCornerDetail": _integer,
        "junctionLinkDetail": _integer,
        "limitTurnSpeed": _finite,
        "internalJunctionsVehicleWidth": _finite,
    },
    "location": {"netOffset": _position, "convBoundary": _boundary, "origBoundary": _boundary},
    "type": {
        "priority": _integer,
        "numLanes": _index,
        "speed": _positive,
        "friction": _positive,
        "width": _positive,
        "sidewalkWidth": _positive,
        "bikeLaneWidth": _positive,
    },
    "restriction": {"speed": _positive},
    "edge": {"priority": _integer, "length": _positive, "shape": _shape_of(2), "distance": _finite},
    "lane": {
        "index": _index,
        "speed": _positive,
        "friction": _positive,
        "length": _positive,
        "endOffset": _non_negative,
        "width": _positive,
        "shape": _shape_of(2),
        "outlineShape": _shape_of(0),
    },
    "stopOffset": {"value": _non_negative},
    "junction": {
        "x": _finite,
        "y": _finite,
        "z": _finite,
        "shape": _shape_of(0),
        "radius": _non_negative,
    },
    "request": {"index": _index},
    "connection": {
        "fromLane": _index,
        "toLane": _index,
        "contPos": _finite,
        "visibility": _finite,
        "speed": _finite,
        "length": _finite,
        "shape": _shape_of(0),
        "linkIndex": _integer,
        "linkIndex2": _integer,
    },
    "tlLogic": {"offset": _finite},
    "phase": {
        "duration": _positive,
        "minDur": _non_negative,
        "maxDur": _non_negative,
        "earliestEnd": _finite,
        "latestEnd": _finite,
        "vehext": _non_negative,
        "yellow": _non_negative,
        "red": _non_negative,
    },
    "taz": {"shape": _shape_of(0)},
    "tazSource": {"weight": _non_negative},
    "tazSink": {"weight": _non_negative},
    "neigh": {},
    "param": {},
    "prohibition": {},
    "roundabout": {},
    "condition": {},
    "assignment": {},
    "function": {},
    "conflict": {},
}
"""The elements of a SUMO network file (``net_file.xsd``) and the checks of their numeric
attributes (the schema's ranges; lane widths and lengths positive)."""

_VTYPE_POSITIVE = (
    "length maxSpeed desiredMaxSpeed accel decel emergencyDecel apparentDecel width height mass "
    "actionStepLength maxSpeedLat lcAccelLat Mbegin Mflatness jerkmax massFactor maxPower "
    "maxTraction sigmaStep stepping tPersDrive tPersEstimate tpreview"
)
_VTYPE_NON_NEGATIVE = (
    "minGap tau speedDev probability minGapLat boardingDuration loadingDuration scale "
    "jmAdvance jmCrossingGap jmDriveRedSpeed jmIgnoreFoeSpeed jmStoplineGap jmStoplineGapMinor "
    "lcAssertive lcCooperativeMinSpeed lcCooperativeRoundabout lcImpatience lcLaneDiscipline "
    "lcLookaheadLeft lcMaxDistLatStanding lcMaxSpeedLatStanding lcOvertakeRight lcPushyGap "
    "lcSigma lcSpeedGainLookahead lcSpeedGainRemainTime lcSpeedGainRight lcSpeedGainUrgency "
    "lcStrategicLookahead lcTimeToImpatience lcTurnAlignmentDistance epsilonacc sigmaerror "
    "sigmagap sigmaleader speedFactorPremature startupDelay taccmax treaction"
)
VTYPE_VALUES: Mapping[str, _Rule] = {
    **dict.fromkeys(_VTYPE_POSITIVE.split(), _positive),
    **dict.fromkeys(_VTYPE_NON_NEGATIVE.split(), _non_negative),
    **dict.fromkeys(("sigma", "jmSigmaMinor", "ccoolness"), _unit),
    **dict.fromkeys(("jmIgnoreFoeProb", "jmIgnoreJunctionFoeProb"), _unit),
    **dict.fromkeys(("personCapacity", "containerCapacity"), _index),
    "speedFactor": _distribution,
}
"""Checks of a ``<vType>``'s numeric attributes (the ranges of SUMO's ``vTypeType`` schema;
``sigma`` and the probabilities in [0, 1]). Every other attribute that holds a number must hold a
finite one."""

VTYPE_FILE_ROOTS = ("additional", "routes")
"""Root elements of a vehicle-type file (SUMO reads it as an additional file)."""
VTYPE_FILE_ELEMENTS = frozenset({"vType", "vTypeDistribution", "param"})
"""What a vehicle-type file may hold besides its root (and ``carFollowing-*`` models): nothing
that SUMO would add to the simulation (vehicles, routes) or that would write files (detectors,
``edgeData``)."""

_NAME_ATTRIBUTES = frozenset(
    {
        "id",
        "refId",
        "from",
        "to",
        "name",
        "type",
        "lane",
        "edge",
        "via",
        "tl",
        "programID",
        "incLanes",
        "intLanes",
        "prohibitor",
        "prohibited",
        "nodes",
        "edges",
        "bidi",
        "crossingEdges",
        "key",
        "value",
        "color",
        "vTypes",
    }
)
"""Attributes that name things (ids, references, free text): never read as numbers, so a name
such as "inf" is no infinite number."""


def _element(tag: str, attrs: Mapping[str, str], line: int) -> str:
    ident = attrs.get("id")
    return f"{tag} {ident!r} (line {line})" if ident is not None else f"<{tag}> (line {line})"


def _check_values(
    path: Path,
    what: str,
    roots: tuple[str, ...],
    allowed: Callable[[str], bool],
    rules: Callable[[str], Mapping[str, _Rule]],
) -> None:
    """Read every element of the XML file ``path`` and raise :class:`ScenarioError` at the first
    element that is not ``allowed`` or attribute that fails its rule (or, for attributes without
    one, holds a non-finite number). ``what`` names the kind of file for the messages."""
    parser = xml.parsers.expat.ParserCreate()
    depth = 0

    def start(tag: str, attrs: dict[str, str]) -> None:
        nonlocal depth
        line = parser.CurrentLineNumber
        if depth == 0 and tag not in roots:
            expected = " or ".join(f"<{r}>" for r in roots)
            raise _fail(path, f"<{tag}> (line {line})", f"not {what}: expected the root {expected}")
        if depth > 0 and not allowed(tag):
            raise _fail(
                path,
                _element(tag, attrs, line),
                f"not an element of {what}; such a file holds no other elements (SUMO would act "
                "on them: add vehicles, write output files)",
            )
        depth += 1
        checks = rules(tag)
        for name, value in attrs.items():
            rule = checks.get(name)
            if rule is not None:
                expected = rule(value)
            elif name in _NAME_ATTRIBUTES or ":" in name:
                expected = None
            else:
                number = _number(value)
                infinite = number is not None and not math.isfinite(number)
                expected = "a finite number" if infinite else None
            if expected is not None:
                raise _fail(
                    path, _element(tag, attrs, line), f"{name} = {value!r}: expected {expected}"
                )

    def end(tag: str) -> None:
        nonlocal depth
        depth -= 1

    def doctype(name: str, *args: object) -> None:
        raise _fail(
            path,
            f"<!DOCTYPE {name}> (line {parser.CurrentLineNumber})",
            f"{what} needs no DOCTYPE (its entities could read other files); remove it",
        )

    parser.StartElementHandler = start
    parser.EndElementHandler = end
    parser.StartDoctypeDeclHandler = doctype
    try:
        with open(path, "rb") as f:
            parser.ParseFile(f)
    except xml.parsers.expat.ExpatError as exc:
        raise _fail(path, "file", f"malformed XML ({exc})") from exc


def _readable_file(path: Path, what: str) -> None:
    if path.is_dir():
        raise IsADirectoryError(f"{what} {path} is a folder, expected a file")
    if not path.is_file():
        raise FileNotFoundError(f"{what} not found: {path}")


def check_net_file(net_file: str | Path) -> None:
    """Refuse a network file with elements that are not a network's or values SUMO cannot take
    (module docstring): :class:`ScenarioError` naming the file, the element and the attribute."""
    path = Path(net_file)
    _readable_file(path, "SUMO network file")
    _check_values(
        path,
        "a SUMO network",
        ("net",),
        lambda tag: tag in NET_VALUES,
        lambda tag: NET_VALUES.get(tag, {}),
    )


def check_vtype_file(vtype_file: str | Path) -> None:
    """Refuse a vehicle-type file with other elements than vehicle types or values SUMO cannot
    take (module docstring): :class:`ScenarioError` naming the file, the vType and the attribute."""
    path = Path(vtype_file)
    _readable_file(path, "SUMO vehicle-type file")
    _check_values(
        path,
        "a SUMO vehicle-type file",
        VTYPE_FILE_ROOTS,
        lambda tag: tag in VTYPE_FILE_ELEMENTS or tag.startswith("carFollowing-"),
        lambda tag: VTYPE_VALUES if tag == "vType" else {},
    )


def _read_net(path: Path) -> sumolib.net.Net:
    check_net_file(path)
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
        The file does not exist (``IsADirectoryError``: it is a folder).
    ScenarioError
        Elements or values SUMO must not see (:func:`check_net_file`), malformed XML, unknown edge ids, wrong lane counts, missing connections, a ramp that is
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
    """Read the vehicle lengths from a SUMO additional file holding ``<vType>`` elements (checked
    first by :func:`check_vtype_file`)."""
    path = Path(vtype_file)
    check_vtype_file(path)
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
