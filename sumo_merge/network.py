"""Scenario geometry read from the SUMO network and vehicle-type files (with sumolib).

The environment never hard-codes road dimensions: it asks :func:`load_geometry` for them, so a
user who edits ``sumo_net/merge.nod.xml`` and rebuilds gets the edited scenario.

The network must be a merge: a highway of 1 to :data:`MAX_HIGHWAY_LANES` lanes and one on-ramp
lane that joins its rightmost lane from the right, either as lane 0 of the highway's own edges
(the paper's ``approach``/``merge``/``exit``) or as an edge of its own feeding an acceleration
lane, the rightmost lane of a highway edge with one lane more (as netconvert and OSM draw it).
:func:`load_geometry` finds the roles from the network itself:

* the ramp end: the end of the one lane that dead-ends (no connection, on an edge the road goes
  on from) or ends at a lane drop (it only leads into lanes the lane to its left leads into);
* the ramp: that lane and, back from it, each lane that leads into it alone;
* the highway: the lane to the left of the ramp's last lane, its rightmost lane, followed
  forward to the road end and back to the road start through the connections;
* the legal merge zone: the ramp lanes from which ``changeLeft`` lets passenger cars onto the
  highway, up to the ramp end; lane changes must be blocked before it.

The ids of :class:`RoadEdges` settle the ambiguous cases (which of two edges the highway takes,
which edge holds the ramp's end); an id that is not the default must be in the network. Every
edge must be on the highway or the ramp, and the road may bend but not turn back
(:data:`MAX_TURN_DEG`).

Positions are metres from the road start (the highway's start), measured along the lanes: on a
road laid straight along +x from x = 0, as the paper's is, they are the lanes' x coordinates
(read exactly as they always were); on any other they are SUMO's lane positions plus the offset
of the lane's edge on the road (:attr:`RoadGeometry.along_lanes`), which needs every lane of an
edge to have the edge's length and no junction-internal lanes (netconvert
``--no-internal-links``). The on-ramp must reach back to the road start, where the ego starts.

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

import itertools
import math
import re
import xml.parsers.expat
import xml.sax
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import sumolib

from .names import EGO_TYPE, HIGHWAY_TYPE, LaneRole
from .validation import fail

GEOMETRY_TOLERANCE_M = 1e-6
"""How far a lane's drawn length may differ from its x extent (m) and still count as straight
along x; also how far lane lengths of one edge may differ."""

MAX_HIGHWAY_LANES = 6
"""Most highway lanes a merge network may have (the NGSIM I-80 section has six)."""

MAX_TURN_DEG = 90.0
"""Sharpest turn (degrees) from one lane of the highway or ramp to the next: a merge road bends,
it does not turn back."""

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
    """Everything the environment needs to know about the road, in metres from the road start
    (the start of the highway), measured along the lanes."""

    net_file: Path
    road_length_m: float
    """End of the highway: the ego finishes when its front passes it."""
    ramp_end_m: float
    """End of the on-ramp lane (a dead end, or a lane drop)."""
    merge_start_m: float
    """Start of the legal merge zone."""
    highway: tuple[LaneSegment, ...]
    """The highway's rightmost lane from the road start to the road end: where the ego merges
    and Algorithm 1's cars drive."""
    ramp: tuple[LaneSegment, ...]
    """Ramp lanes from the ramp's start (at or before the road start) to the ramp end."""
    edges: RoadEdges
    highway_edges: tuple[str, ...] = ()
    """The highway's edges from the road start to the road end."""
    ramp_edges: tuple[str, ...] = ()
    """The on-ramp's own edges, before the edge where it joins the highway (none when the ramp
    is a lane of the highway's edges)."""
    highway_lanes: int = 1
    """Lanes of the highway (the on-ramp's lane not counted)."""
    along_lanes: bool = False
    """Positions are SUMO lane positions plus :attr:`lane_offsets` (a road that is not straight
    along +x from x = 0); False: they are x coordinates (the paper's straight road)."""
    lane_offsets: Mapping[str, float] = field(default_factory=dict)
    """Lane id -> road position of the lane's start, for every lane of the road's edges (used
    when :attr:`along_lanes`)."""
    lane_role_of: Mapping[str, LaneRole] = field(default_factory=dict)
    """Lane id -> "ramp" | "highway" for every lane of the road."""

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
            f"x = {x_m} m is outside the {role} lanes [{segments[0].start_m:g}, {last.end_m}] m "
            f"of {self.net_file}"
        )

    def route_from(self, edge_id: str) -> tuple[str, ...]:
        """The route (edge ids) from ``edge_id`` to the road end."""
        highway = self.highway_edges or (self.edges.approach, self.edges.merge, self.edges.exit)
        if edge_id in highway:
            return highway[highway.index(edge_id) :]
        joined = highway.index(self.ramp[-1].edge_id)
        return self.ramp_edges[self.ramp_edges.index(edge_id) :] + highway[joined:]

    def left_of(self, lane_id: str) -> str | None:
        """The highway lane to the left of lane ``lane_id`` of the road (for a ramp lane beside
        the highway: the highway's rightmost lane), or None: the highway's leftmost lane, a ramp
        lane with no highway beside it."""
        edge_id, _, index = lane_id.rpartition("_")
        left = f"{edge_id}_{int(index) + 1}"
        return left if self.lane_roles.get(left) == "highway" else None

    @property
    def lane_roles(self) -> dict[str, LaneRole]:
        """SUMO lane id -> "ramp" | "highway" (for FCD analysis)."""
        if self.lane_role_of:
            return dict(self.lane_role_of)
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
        "route",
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


def readable_file(path: Path, what: str) -> None:
    """Raise ``FileNotFoundError`` / ``IsADirectoryError`` naming ``what`` unless ``path`` is a file."""
    if path.is_dir():
        raise IsADirectoryError(f"{what} {path} is a folder, expected a file")
    if not path.is_file():
        raise FileNotFoundError(f"{what} not found: {path}")


def check_net_file(net_file: str | Path) -> None:
    """Refuse a network file with elements that are not a network's or values SUMO cannot take
    (module docstring): :class:`ScenarioError` naming the file, the element and the attribute."""
    path = Path(net_file)
    readable_file(path, "SUMO network file")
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
    readable_file(path, "SUMO vehicle-type file")
    _check_values(
        path,
        "a SUMO vehicle-type file",
        VTYPE_FILE_ROOTS,
        lambda tag: tag in VTYPE_FILE_ELEMENTS or tag.startswith("carFollowing-"),
        lambda tag: VTYPE_VALUES if tag == "vType" else {},
    )


ROUTE_FILE_ELEMENTS = frozenset(
    {"vType", "vTypeDistribution", "route", "vehicle", "flow", "trip", "param"}
)
"""What a route file of the highway's demand may hold besides its root ``<routes>`` (and
``carFollowing-*`` models of its vTypes): vehicle types, routes and the vehicles, flows and trips
on them; nothing that would write files, stop vehicles or add persons."""


def check_route_values(route_file: str | Path) -> None:
    """Refuse a route file with other elements than :data:`ROUTE_FILE_ELEMENTS`, a DOCTYPE, or
    values SUMO cannot take, as :func:`check_vtype_file` does for vehicle types (what the demand
    may be on this road is :func:`sumo_merge.traffic.check_route_file`'s)."""
    path = Path(route_file)
    readable_file(path, "SUMO route file")
    _check_values(
        path,
        "a SUMO route file of the highway's demand",
        ("routes",),
        lambda tag: tag in ROUTE_FILE_ELEMENTS or tag.startswith("carFollowing-"),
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


def _lane_attributes(path: Path) -> dict[str, dict[str, str]]:
    """lane id -> {"changeLeft": ..., "changeRight": ...} (sumolib's Lane does not keep them)."""
    attrs: dict[str, dict[str, str]] = {}
    for lane in sumolib.xml.parse(str(path), "lane", attr_conversions={}):
        attrs[lane.id] = {
            key: getattr(lane, key)
            for key in ("changeLeft", "changeRight")
            if lane.hasAttribute(key)
        }
    return attrs


def _internal_connection(path: Path) -> str | None:
    """The first connection that runs through a junction-internal lane, as an element name."""
    for conn in sumolib.xml.parse(str(path), "connection", attr_conversions={}):
        via = conn.via if conn.hasAttribute("via") else None
        if via and not conn.attr_from.startswith(":"):
            return f"connection {conn.attr_from}_{conn.fromLane} -> {conn.to}_{conn.toLane}"
    return None


def _turn_deg(before, after) -> float:
    """How far (degrees, 0..180) lane ``after`` turns from the end of lane ``before``."""

    def heading(a: tuple[float, ...], b: tuple[float, ...]) -> float:
        return math.degrees(math.atan2(b[1] - a[1], b[0] - a[0]))

    s0, s1 = before.getShape(), after.getShape()
    turn = heading(s1[0], s1[1]) - heading(s0[-2], s0[-1])
    return abs((turn + 180.0) % 360.0 - 180.0)


def _straight_along_x(lane, start_x: float) -> bool:
    """Whether the lane lies on a line of constant y drawn towards +x, as long as its x extent,
    from ``start_x``: then its x coordinates are distances from the road start."""
    shape = lane.getShape()
    x0, x1 = shape[0][0], shape[-1][0]
    return (
        len({round(p[1], 6) for p in shape}) == 1
        and all(b[0] > a[0] for a, b in itertools.pairwise(shape))
        and abs((x1 - x0) - lane.getLength()) <= GEOMETRY_TOLERANCE_M
        and abs(x0 - start_x) <= GEOMETRY_TOLERANCE_M
    )


class _LaneGraph:
    """The lanes of a network and their connections, for :func:`load_geometry`."""

    def __init__(self, path: Path, net: sumolib.net.Net) -> None:
        self.path = path
        self.net = net
        self.edges = list(net.getEdges())
        self.successors: dict[str, list] = {}
        self.predecessors: dict[str, list] = {}
        for edge in self.edges:
            for lane in edge.getLanes():
                for conn in lane.getOutgoing():
                    to_lane = conn.getToLane()
                    self.successors.setdefault(lane.getID(), []).append(to_lane)
                    self.predecessors.setdefault(to_lane.getID(), []).append(lane)

    def after(self, lane) -> list:
        return self.successors.get(lane.getID(), [])

    def before(self, lane) -> list:
        return self.predecessors.get(lane.getID(), [])

    def fail(self, element: str, problem: str) -> ScenarioError:
        return _fail(self.path, element, problem)

    def next_on_path(self, lanes: list, named: str, field: str, at, where: str):
        """The lane among ``lanes`` that the highway takes: the rightmost one of their edge;
        several edges are a branch (the one named by ``RoadEdges.<field>`` if it is one)."""
        by_edge: dict[str, list] = {}
        for lane in lanes:
            by_edge.setdefault(lane.getEdge().getID(), []).append(lane)
        if not by_edge:
            return None
        if len(by_edge) > 1:
            if named not in by_edge:
                raise self.fail(
                    f"lane {at.getID()!r}",
                    f"the highway branches {where} it, onto edges {sorted(by_edge)}: a merge road "
                    f"has one highway (RoadEdges.{field} names the one to take; the others must go)",
                )
            by_edge = {named: by_edge[named]}
        (choice,) = by_edge.values()
        return min(choice, key=lambda lane: lane.getIndex())


def _ramp_end_lane(g: _LaneGraph, edges: RoadEdges):
    """The lane whose end is the ramp end: the one lane that dead-ends (no connection, on an edge
    the road goes on from) or that ends at a lane drop (it only leads into lanes that the lane to
    its left also leads into, of an edge with one lane less)."""
    named = edges.merge if g.net.hasEdge(edges.merge) else None
    ends = []
    for edge in g.edges:
        if (named is not None and edge.getID() != named) or not edge.getOutgoing():
            continue  # not the named merge edge, or the end of the road
        for lane in edge.getLanes():
            after = g.after(lane)
            if not after:
                ends.append(lane)
            elif lane.getIndex() == 0 and edge.getLaneNumber() > 1:
                fewer = {n.getEdge().getLaneNumber() for n in after} == {edge.getLaneNumber() - 1}
                beside = {n.getID() for n in g.after(edge.getLane(1))}
                if fewer and {n.getID() for n in after} <= beside:
                    ends.append(lane)
    if not ends:
        if named is not None:
            raise g.fail(
                f"edge {named!r}",
                f"has {g.net.getEdge(named).getLaneNumber()} lanes and none of them ends "
                "(RoadEdges.merge): expected its lane 0, the ramp's, to dead-end beside the "
                "highway",
            )
        raise g.fail(
            "network",
            "no lane ends: a merge needs the on-ramp's lane to dead-end (or end at a lane drop) "
            "beside the highway's rightmost lane",
        )
    if len(ends) > 1:
        raise g.fail(
            f"lanes {[lane.getID() for lane in ends]}",
            "each dead-ends: a merge has one on-ramp lane that ends (the others must continue; "
            "RoadEdges.merge names the edge of the ramp's end)",
        )
    (end,) = ends
    edge = end.getEdge()
    if edge.getLaneNumber() < 2:
        raise g.fail(
            f"lane {end.getID()!r}",
            "dead-ends with no lane to its left: the on-ramp joins no highway (its last lane "
            "must end beside the highway's rightmost lane)",
        )
    if end.getIndex() != 0:
        raise g.fail(
            f"lane {end.getID()!r}",
            f"dead-ends but is lane {end.getIndex()} of edge {edge.getID()!r}: the on-ramp's "
            "lane must be the rightmost one (index 0), the highway to its left",
        )
    return end


def load_geometry(net_file: str | Path, edges: RoadEdges | None = None) -> RoadGeometry:
    """Read and check the merge scenario's geometry from a SUMO ``.net.xml`` (module docstring).

    Raises
    ------
    FileNotFoundError
        The file does not exist (``IsADirectoryError``: it is a folder).
    ScenarioError
        Elements or values SUMO must not see (:func:`check_net_file`), malformed XML, an edge id
        of ``edges`` that is not in the network, no lane or two lanes that end, a ramp that joins
        no highway or joins it on the left, a highway that branches or changes its lane count, a
        ramp longer than the road, lane changes not blocked before the merge zone, a road that
        turns back, edges that are not part of the merge. The message names file and element.
    """
    path = Path(net_file)
    edges = edges or RoadEdges()
    net = _read_net(path)
    defaults = RoadEdges()
    for role in ("approach", "merge", "exit"):
        edge_id = getattr(edges, role)
        if edge_id != getattr(defaults, role) and not net.hasEdge(edge_id):
            known = sorted(e.getID() for e in net.getEdges())
            raise _fail(
                path, f"edge {edge_id!r}", f"not in the network (RoadEdges.{role}); edges: {known}"
            )
    g = _LaneGraph(path, net)
    end = _ramp_end_lane(g, edges)

    # The ramp, back from its end: each lane before it that leads into it alone.
    ramp = [end]
    while before := [
        p for p in g.before(ramp[0]) if [n.getID() for n in g.after(p)] == [ramp[0].getID()]
    ]:
        if len(before) > 1:
            raise g.fail(
                f"lane {ramp[0].getID()!r}",
                f"lanes {sorted(p.getID() for p in before)} all lead into it: a merge has one "
                "on-ramp",
            )
        if before[0] in ramp:
            raise g.fail(f"lane {before[0].getID()!r}", "the ramp runs in a circle")
        ramp.insert(0, before[0])
    ramp_ids = {lane.getID() for lane in ramp}

    # The highway's rightmost lane through the merge edge, on to the road end and back to the
    # road start.
    highway = [end.getEdge().getLane(1)]
    while (
        nxt := g.next_on_path(g.after(highway[-1]), edges.exit, "exit", highway[-1], "after")
    ) is not None:
        if nxt in highway:
            raise g.fail(f"lane {nxt.getID()!r}", "the highway runs in a circle")
        highway.append(nxt)
    while True:
        before = [p for p in g.before(highway[0]) if p.getID() not in ramp_ids]
        prv = g.next_on_path(before, edges.approach, "approach", highway[0], "before")
        if prv is None:
            break
        if prv in highway:
            raise g.fail(f"lane {prv.getID()!r}", "the highway runs in a circle")
        highway.insert(0, prv)
    return _measure(g, highway, ramp, edges)


def _measure(g: _LaneGraph, highway: list, ramp: list, edges: RoadEdges) -> RoadGeometry:
    """The geometry of the lanes found by :func:`load_geometry`, checked."""
    path = g.path
    highway_edges = [lane.getEdge() for lane in highway]
    highway_ids = [e.getID() for e in highway_edges]
    ramp_edges = [lane.getEdge() for lane in ramp if lane.getEdge().getID() not in highway_ids]
    on_merge = set(highway_ids) | {e.getID() for e in ramp_edges}
    for edge in g.edges:
        if edge.getID() not in on_merge:
            if not edge.getOutgoing():
                problem = (
                    f"leads nowhere: it joins neither the highway {highway_ids} nor the on-ramp "
                    "(an on-ramp must end beside the highway's rightmost lane)"
                )
            else:
                problem = (
                    f"is neither on the highway {highway_ids} nor on the on-ramp: a merge network "
                    "holds the two alone"
                )
            raise g.fail(f"edge {edge.getID()!r}", problem)
    for edge in ramp_edges:
        if edge.getLaneNumber() != 1:
            raise g.fail(
                f"edge {edge.getID()!r}",
                f"has {edge.getLaneNumber()} lanes: an on-ramp of its own edge has one lane",
            )
    # Lanes of the highway: the rightmost one and those left of it, as many on every edge.
    ramp_ids = {lane.getID() for lane in ramp}
    counts = []
    for lane in highway:
        edge = lane.getEdge()
        below = [other.getID() for other in edge.getLanes()[: lane.getIndex()]]
        if any(other not in ramp_ids for other in below) or len(below) > 1:
            raise g.fail(
                f"edge {edge.getID()!r}",
                f"lanes {below} lie right of the highway's rightmost lane {lane.getID()!r}: "
                "only the on-ramp's lane may",
            )
        counts.append(edge.getLaneNumber() - lane.getIndex())
    first = highway_edges[0].getID()
    for lane, count in zip(highway, counts, strict=True):
        if count != counts[0]:
            raise g.fail(
                f"edge {lane.getEdge().getID()!r}",
                f"has {count} lanes of highway, expected {counts[0]} as edge {first!r} (the "
                "highway keeps its lanes; the on-ramp's lane is the one that ends)",
            )
    if not 1 <= counts[0] <= MAX_HIGHWAY_LANES:
        raise g.fail(
            f"edge {first!r}",
            f"has {counts[0]} lanes of highway, expected 1 to {MAX_HIGHWAY_LANES}",
        )
    for chain in (ramp, highway):
        for before, after in itertools.pairwise(chain):
            turn = _turn_deg(before, after)
            if turn > MAX_TURN_DEG:
                raise g.fail(
                    f"lane {after.getID()!r}",
                    f"turns by {turn:.0f} degrees from {before.getID()!r}: a merge road runs "
                    f"on ahead (bends of at most {MAX_TURN_DEG:g} degrees)",
                )

    # Positions: x coordinates on a straight road along +x from x = 0 (the paper's network,
    # read exactly as it always was), else lane positions plus the offsets of the lanes' edges.
    along_x = _straight_along_x(highway[0], 0.0) and all(
        _straight_along_x(lane, before.getShape()[-1][0])
        for before, lane in itertools.pairwise(highway)
    )
    merge_lane = next(lane for lane in highway if lane.getEdge() is ramp[-1].getEdge())
    along_x = along_x and _straight_along_x(ramp[-1], merge_lane.getShape()[0][0])
    along_x = along_x and all(
        _straight_along_x(lane, after.getShape()[0][0] - lane.getLength())
        and abs(lane.getShape()[-1][0] - after.getShape()[0][0]) <= GEOMETRY_TOLERANCE_M
        for lane, after in itertools.pairwise(ramp)
    )
    offsets: dict[str, float] = {}
    if along_x:
        highway_spans = [(lane.getShape()[0][0], lane.getShape()[-1][0]) for lane in highway]
        ramp_spans = [(lane.getShape()[0][0], lane.getShape()[-1][0]) for lane in ramp]
    else:
        internal = _internal_connection(path)
        if internal is not None:
            raise g.fail(
                internal,
                "runs through a junction-internal lane: on a road that is not straight along +x "
                "positions are lane positions plus edge offsets, which junction-internal lanes "
                "would break; build the network with netconvert --no-internal-links",
            )
        highway_spans = []
        start = 0.0
        for lane in highway:
            edge = lane.getEdge()
            lengths = {other.getID(): other.getLength() for other in edge.getLanes()}
            if max(lengths.values()) - min(lengths.values()) > GEOMETRY_TOLERANCE_M:
                raise g.fail(
                    f"edge {edge.getID()!r}",
                    f"its lanes differ in length {lengths}: positions along an edge must be the "
                    "same on every lane",
                )
            highway_spans.append((start, start + lane.getLength()))
            offsets.update(dict.fromkeys(lengths, start))
            start += lane.getLength()
        ramp_spans = []
        end_m = offsets[ramp[-1].getID()] + ramp[-1].getLength()
        for lane in reversed(ramp):
            ramp_spans.insert(0, (end_m - lane.getLength(), end_m))
            offsets.setdefault(lane.getID(), end_m - lane.getLength())
            end_m -= lane.getLength()
    highway_segments = tuple(
        LaneSegment(lane.getID(), lane.getEdge().getID(), lane.getIndex(), a, b)
        for lane, (a, b) in zip(highway, highway_spans, strict=True)
    )
    ramp_segments = tuple(
        LaneSegment(lane.getID(), lane.getEdge().getID(), lane.getIndex(), a, b)
        for lane, (a, b) in zip(ramp, ramp_spans, strict=True)
    )
    if ramp_segments[0].start_m > GEOMETRY_TOLERANCE_M:
        raise g.fail(
            f"lane {ramp[0].getID()!r}",
            f"the on-ramp starts {ramp_segments[0].start_m} m after the highway's start: the ego "
            "starts an episode on the ramp at 0 m, so the ramp must reach back to the road start",
        )

    # The legal merge zone: the ramp lanes from which a change left, onto the highway, is
    # allowed, up to the ramp end.
    lane_changes = _lane_attributes(path)
    highway_ids = {lane.getID() for lane in highway}

    def legal(lane) -> bool:
        edge = lane.getEdge()
        if edge.getLaneNumber() <= lane.getIndex() + 1:
            return False
        if edge.getLane(lane.getIndex() + 1).getID() not in highway_ids:
            return False
        value = lane_changes.get(lane.getID(), {}).get("changeLeft")
        return value is None or value == "all" or LANE_CHANGE_CLASS in value.split()

    zone = [legal(lane) for lane in ramp]
    if not zone[-1]:
        value = lane_changes.get(ramp[-1].getID(), {}).get("changeLeft")
        raise g.fail(
            f"lane {ramp[-1].getID()!r}",
            f"changeLeft={value!r} blocks merging at the ramp's end: the legal merge zone is "
            f"where the ramp lane lets {LANE_CHANGE_CLASS!r} cars change left, up to its end",
        )
    first = zone.index(True)
    if not all(zone[first:]):
        blocked = ramp[first + zone[first:].index(False)].getID()
        raise g.fail(
            f"lane {blocked!r}",
            "blocks changes onto the highway inside the merge zone: the legal merge zone runs "
            f"from its start ({ramp[first].getID()!r}) to the ramp end",
        )
    if first == 0:
        change_left = lane_changes.get(ramp[0].getID(), {}).get("changeLeft")
        raise g.fail(
            f"lane {ramp[0].getID()!r}",
            f"lane changes must be blocked before the merge zone: changeLeft={change_left!r}, "
            f'expected a value without {LANE_CHANGE_CLASS!r} (e.g. changeLeft="emergency")',
        )
    merge_start = ramp_segments[first].start_m
    ramp_end = ramp_segments[-1].end_m
    road_length = highway_segments[-1].end_m
    if merge_start >= ramp_end:
        raise g.fail(
            f"edge {ramp[first].getEdge().getID()!r}",
            f"merge start {merge_start} m is not before ramp end {ramp_end} m",
        )
    if ramp_end >= road_length:
        raise g.fail(
            f"edge {highway[-1].getEdge().getID()!r}",
            f"ramp end {ramp_end} m is not before road end {road_length} m",
        )
    lane_roles: dict[str, LaneRole] = {}
    for lane in highway:
        for other in lane.getEdge().getLanes()[lane.getIndex() :]:
            lane_roles[other.getID()] = "highway"
    lane_roles.update(dict.fromkeys(ramp_ids, "ramp"))
    return RoadGeometry(
        net_file=path,
        road_length_m=road_length,
        ramp_end_m=ramp_end,
        merge_start_m=merge_start,
        highway=highway_segments,
        ramp=ramp_segments,
        edges=edges,
        highway_edges=tuple(e.getID() for e in highway_edges),
        ramp_edges=tuple(e.getID() for e in ramp_edges),
        highway_lanes=counts[0],
        along_lanes=not along_x,
        lane_offsets=offsets,
        lane_role_of=lane_roles,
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
