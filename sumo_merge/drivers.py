"""Who drives a highway car: one small class per kind of driver.

* :class:`Algorithm1Driver`: the paper's Algorithm 1 (III-F) through SUMO speed commands, in the
  variant of ``ScenarioConfig.highway_driver`` ("paper" or "authors"). The car is added with speed
  mode 0 and lane change mode 0 and moves exactly as commanded.
* :class:`SumoDriver`: SUMO's own driver, the ``carFollowModel`` and ``laneChangeModel`` of the
  car's vType (Krauss and LC2013 unless the vType names others). The env adds the car with SUMO's
  default speed and lane change modes, never commands it and only reads its state; SUMO's own
  safety checks and cooperation (slowing for a merging ego) apply to it.

``ScenarioConfig.sumo_driver_fraction`` mixes the two per car (:class:`DriverMix`). Which car gets
which driver is drawn from a generator spawned off the env's ``np_random`` at reset, and only when
the fraction is strictly between 0 and 1, so the random stream of the env itself (traffic,
Algorithm 1, merge draws) is the same whatever the fraction: an all-Algorithm-1 run is exactly the
paper's, and an all-SUMO run starts from the very traffic of the same seed.

:func:`check_driver_models` refuses a vehicle-type file naming a car-following or lane-change
model SUMO does not know, before SUMO starts (SUMO itself would quit with a one-line error on
stderr that a libsumo user never sees).
"""

from __future__ import annotations

import math
import xml.parsers.expat
from abc import ABC
from collections.abc import Callable
from pathlib import Path
from typing import ClassVar

import numpy as np

from .config import DriverParams
from .driver_model import make_highway_driver
from .names import HighwayDriver
from .network import ScenarioError

SUMO_CAR_FOLLOW_MODELS: tuple[str, ...] = (
    "Krauss",
    "KraussOrig1",
    "KraussPS",
    "KraussX",
    "EIDM",
    "IDM",
    "IDMM",
    "BKerner",
    "Daniel1",
    "PWagner2009",
    "SmartSK",
    "Wiedemann",
    "W99",
    "Rail",
    "ACC",
    "CACC",
    "CC",
)
"""SUMO's car-following models (a vType's ``carFollowModel`` or a ``carFollowing-<model>`` child);
names are case-sensitive, as SUMO reads them."""
SUMO_LANE_CHANGE_MODELS: tuple[str, ...] = ("default", "DK2008", "LC2013", "LC2013_CC", "SL2015")
"""SUMO's lane-change models (a vType's ``laneChangeModel``)."""


def check_driver_models(vtype_file: str | Path) -> None:
    """Raise :class:`~sumo_merge.network.ScenarioError` naming the file, the vType and the value
    if a vType of ``vtype_file`` names a car-following or lane-change model SUMO does not know.

    The file's other values are :func:`sumo_merge.network.check_vtype_file`'s; this reads only
    the model names, so call it after that check (``load_vehicle_types`` runs it).
    """
    path = Path(vtype_file)
    parser = xml.parsers.expat.ParserCreate()
    vtype: list[str] = []  # the enclosing vType's label, while inside one

    def problem(element: str, what: str, value: str, choices: tuple[str, ...]) -> ScenarioError:
        return ScenarioError(
            f"{path}: {element}: {what} = {value!r}: expected one of {list(choices)} "
            "(SUMO's names, case-sensitive)"
        )

    def start(tag: str, attrs: dict[str, str]) -> None:
        line = parser.CurrentLineNumber
        if tag == "vType":
            label = f"vType {attrs.get('id', '?')!r} (line {line})"
            vtype.append(label)
            model = attrs.get("carFollowModel")
            if model is not None and model not in SUMO_CAR_FOLLOW_MODELS:
                raise problem(label, "carFollowModel", model, SUMO_CAR_FOLLOW_MODELS)
            model = attrs.get("laneChangeModel")
            if model is not None and model not in SUMO_LANE_CHANGE_MODELS:
                raise problem(label, "laneChangeModel", model, SUMO_LANE_CHANGE_MODELS)
        elif tag.startswith("carFollowing-"):
            model = tag.removeprefix("carFollowing-")
            if model not in SUMO_CAR_FOLLOW_MODELS:
                where = vtype[-1] if vtype else f"line {line}"
                raise problem(
                    f"{where}: <{tag}>", "car-following model", model, SUMO_CAR_FOLLOW_MODELS
                )

    def end(tag: str) -> None:
        if tag == "vType" and vtype:
            vtype.pop()

    parser.StartElementHandler = start
    parser.EndElementHandler = end
    try:
        with open(path, "rb") as f:
            parser.ParseFile(f)
    except xml.parsers.expat.ExpatError as exc:
        raise ScenarioError(f"{path}: file: malformed XML ({exc})") from exc


EgoMove = tuple[float, float, float, float, float, bool, bool]
"""The ego's decision in a step: x and v at t, x and v at t + dt, the authors' extra shift of x
(accel_clip "authors"), whether it is on the ramp at t, whether it merges in this step (a tuple:
the step's hot path)."""


class HighwayCarDriver(ABC):
    """A kind of highway driver. ``commanded``: whether the env sends the car speed commands (and
    adds it with speed mode 0 and lane change mode 0), or SUMO drives it."""

    kind: ClassVar[str]
    """The driver's name in messages and ``env.highway_drivers``."""
    commanded: ClassVar[bool]


class SumoDriver(HighwayCarDriver):
    """SUMO's own driver: the vType's car-following and lane-change models drive the car.

    The env reads the car's position and speed after every step and never sets them. Before the
    road start (a car the "authors" traffic places at negative x) there is no SUMO lane yet: such a
    car keeps its initial speed until it reaches the road, where SUMO takes over.
    """

    kind = "sumo"
    commanded = False


class Algorithm1Driver(HighwayCarDriver):
    """The paper's Algorithm 1 (III-F), acting through SUMO speed commands.

    Every step, front-first, each Algorithm 1 car draws its acceleration from the state at t: its
    leader is the car ahead of it (Algorithm 1 or SUMO-driven), or the ego once the ego is on the
    highway between the two. The variants of ``highway_driver``: "paper" sees a leader within
    d_max and the ego at its state at t; "authors" (their level-0 code) sees a leader at any
    distance, the ego after its move (and after a merge in this step), and moves the car by the
    unclipped acceleration where the speed clip binds (:meth:`act`'s ``shifts``).
    """

    kind = "algorithm1"
    commanded = True

    def __init__(
        self,
        params: DriverParams,
        variant: HighwayDriver,
        *,
        dt_s: float,
        min_speed_mps: float,
        highway_length_m: float,
        ego_length_m: float,
    ) -> None:
        self.variant = variant
        self.sees_ego_after_move = variant == "authors"
        """Variant "authors": the ego is seen after its move, and after a merge in this step."""
        self.moves_unclipped = variant == "authors"
        """Variant "authors": a car moves by its unclipped acceleration where the clip binds."""
        drive: Callable[[float, float, float, float], float] = make_highway_driver(params, variant)
        leader_range = math.inf if variant == "authors" else params.observation_range_m
        self._constants = (
            dt_s,
            min_speed_mps,
            params.max_speed_mps,
            params.observation_range_m,
            highway_length_m,
            ego_length_m,
            leader_range,
            drive,
        )
        """What :meth:`act` needs every step, in one tuple (one attribute lookup)."""

    def act(
        self,
        xs: list[float],
        vs: list[float],
        ids: list[str],
        ego: EgoMove,
        uniform: Callable[[], float],
        sumo_driven: list[bool] | None = None,
    ) -> tuple[list[float], dict[int, float] | None]:
        """The speeds at t + dt, the ego's first and then every highway car's (front-first
        ``xs``, ``vs``, ``ids``), and the extra displacement of the cars whose speed clip binds
        ("authors"), by index, or None.

        ``ego``: the ego's move (x, v at t; x, v at t + dt; its shift; on the ramp at t; merging
        in this step). The ego leads the car behind it once it is on the highway, at its state
        at t ("paper") or after its move and merge ("authors").

        ``sumo_driven[k]``: car k is SUMO's; it leads the car behind it as any car does, draws
        nothing, and its entry is its speed at t (what it keeps before the road start). One
        uniform draw per Algorithm 1 car, front-first: the order of the paper's stream.
        """
        dt, v_min, v_max, d_max, len_hw, len_ego, hw_range, drive = self._constants
        ex, ev, ex_next, ev_next, _, on_ramp, merging = ego
        unclipped = self.moves_unclipped
        if self.sees_ego_after_move:
            ego_pending, ego_lead_x, ego_lead_v = not on_ramp or merging, ex_next, ev_next
        else:
            ego_pending, ego_lead_x, ego_lead_v = not on_ramp, ex, ev
        speeds = [ev_next]
        add_speed = speeds.append
        lead_x = lead_v = lead_len = math.nan
        has_lead = False
        shifts: dict[int, float] | None = None
        for k, (x, v) in enumerate(zip(xs, vs, strict=True)):
            if ego_pending and ego_lead_x >= x:
                lead_x, lead_v, lead_len, has_lead = ego_lead_x, ego_lead_v, len_ego, True
                ego_pending = False
            if sumo_driven is not None and sumo_driven[k]:
                add_speed(v)
                lead_x, lead_v, lead_len, has_lead = x, v, len_hw, True
                continue
            gap = lead_x - lead_len - x
            if has_lead and gap < hw_range:
                rel = lead_v - v
            else:
                gap, rel = d_max, v
            v_free = v + drive(v, gap, rel, uniform()) * dt
            # min(max(v_free, v_min), v_max), without the two calls
            v_new = v_min if v_free < v_min else v_max if v_free > v_max else v_free
            if unclipped and v_new != v_free:
                if shifts is None:
                    shifts = {}
                shifts[k] = 0.5 * dt * (v_free - v_new)
            add_speed(v_new)
            lead_x, lead_v, lead_len, has_lead = x, v, len_hw, True
        return speeds, shifts

    def act_by_lane(
        self,
        xs: list[float],
        vs: list[float],
        lanes: list[int],
        ego: EgoMove,
        uniform: Callable[[], float],
        sumo_driven: list[bool] | None = None,
    ) -> tuple[list[float], dict[int, float] | None]:
        """:meth:`act` on a highway of several lanes: ``lanes[k]`` is car k's lane (counted from
        the rightmost, the ego's), and a car's leader is the nearest car ahead of it on its own
        lane (the ego, once on the highway, on the rightmost lane). The draws are :meth:`act`'s:
        one per Algorithm 1 car, front-first over all lanes; with every car on one lane this is
        :meth:`act` exactly."""
        dt, v_min, v_max, d_max, len_hw, len_ego, hw_range, drive = self._constants
        ex, ev, ex_next, ev_next, _, on_ramp, merging = ego
        unclipped = self.moves_unclipped
        if self.sees_ego_after_move:
            ego_pending, ego_lead_x, ego_lead_v = not on_ramp or merging, ex_next, ev_next
        else:
            ego_pending, ego_lead_x, ego_lead_v = not on_ramp, ex, ev
        speeds = [ev_next]
        add_speed = speeds.append
        leaders: dict[int, tuple[float, float, float]] = {}
        """Lane -> (x, v, length) of the last car seen on it (the leader of the next one)."""
        shifts: dict[int, float] | None = None
        for k, (x, v, lane) in enumerate(zip(xs, vs, lanes, strict=True)):
            if ego_pending and lane == 0 and ego_lead_x >= x:
                leaders[0] = (ego_lead_x, ego_lead_v, len_ego)
                ego_pending = False
            if sumo_driven is not None and sumo_driven[k]:
                add_speed(v)
                leaders[lane] = (x, v, len_hw)
                continue
            lead = leaders.get(lane)
            if lead is not None and (gap := lead[0] - lead[2] - x) < hw_range:
                rel = lead[1] - v
            else:
                gap, rel = d_max, v
            v_free = v + drive(v, gap, rel, uniform()) * dt
            v_new = v_min if v_free < v_min else v_max if v_free > v_max else v_free
            if unclipped and v_new != v_free:
                if shifts is None:
                    shifts = {}
                shifts[k] = 0.5 * dt * (v_free - v_new)
            add_speed(v_new)
            leaders[lane] = (x, v, len_hw)
        return speeds, shifts


class DriverMix:
    """Which driver each highway car gets, and the highway drivers' stage of a step.

    ``sumo_fraction`` (``ScenarioConfig.sumo_driver_fraction``): 0, every car is Algorithm 1's;
    1, every car is SUMO's; in between, each car is SUMO's with that probability. 0 and 1 draw
    nothing; in between, :meth:`start_episode` spawns a child generator off the env's
    ``np_random`` (which leaves that generator's own stream untouched) and :meth:`assign` takes
    one uniform number of it per car: the initial cars front-first, then each entering car.

    :attr:`act` is the stage itself, chosen here once: Algorithm 1's loop alone, SUMO alone (the
    cars' speeds are SUMO's to set), or the loop with the SUMO cars skipped.
    """

    def __init__(self, sumo_fraction: float, algorithm1: Algorithm1Driver) -> None:
        self.sumo_fraction = float(sumo_fraction)
        self.mixed = 0.0 < self.sumo_fraction < 1.0
        """Whether cars of both kinds can meet in an episode."""
        self.all_sumo = self.sumo_fraction == 1.0
        self.any_sumo = self.sumo_fraction > 0.0
        self.sumo_driven: set[str] = set()
        """Ids of this episode's SUMO-driven cars (those still on the road or before it)."""
        self._algorithm1 = algorithm1
        self._rng: np.random.Generator | None = None
        self.act: Callable[
            [list[float], list[float], list[str], EgoMove, Callable[[], float]],
            tuple[list[float], dict[int, float] | None],
        ]
        """``act(xs, vs, ids, ego, uniform)``: :meth:`Algorithm1Driver.act`'s result for the
        highway cars now (front-first), whoever drives them."""
        if self.all_sumo:
            self.act = self._all_sumo
        elif self.mixed:
            self.act = self._mixed
        else:
            self.act = algorithm1.act

    def driver_of(self, vehicle_id: str) -> HighwayCarDriver:
        """The driver of a car of this episode."""
        return SUMO if vehicle_id in self.sumo_driven else self._algorithm1

    def start_episode(self, rng: np.random.Generator) -> None:
        """A new episode: no car assigned yet; this episode's draws come from a child of ``rng``."""
        self.sumo_driven = set()
        self._rng = rng.spawn(1)[0] if self.mixed else None

    def assign(self, vehicle_id: str) -> bool:
        """Choose the driver of a new car; True if it is SUMO's (then the env must not command
        it)."""
        if not self.any_sumo:
            return False
        if self.mixed:
            if self._rng is None:
                raise RuntimeError("DriverMix.assign called before start_episode")
            if not self._rng.random() < self.sumo_fraction:
                return False
        self.sumo_driven.add(vehicle_id)
        return True

    def act_by_lane(
        self,
        xs: list[float],
        vs: list[float],
        ids: list[str],
        lanes: list[int],
        ego: EgoMove,
        uniform: Callable[[], float],
    ) -> tuple[list[float], dict[int, float] | None]:
        """:attr:`act` on a highway of several lanes (``lanes``: each car's, from the rightmost;
        :meth:`Algorithm1Driver.act_by_lane`)."""
        if self.all_sumo:
            return [ego[3], *vs], None
        sumo = self.sumo_driven
        driven = [vid in sumo for vid in ids] if self.mixed else None
        return self._algorithm1.act_by_lane(xs, vs, lanes, ego, uniform, driven)

    def left(self, vehicle_ids: tuple[str, ...]) -> None:
        """Cars that left the road."""
        if self.sumo_driven:
            self.sumo_driven.difference_update(vehicle_ids)

    @staticmethod
    def _all_sumo(
        xs: list[float], vs: list[float], ids: list[str], ego: EgoMove, uniform: Callable[[], float]
    ) -> tuple[list[float], None]:
        return [ego[3], *vs], None

    def _mixed(
        self,
        xs: list[float],
        vs: list[float],
        ids: list[str],
        ego: EgoMove,
        uniform: Callable[[], float],
    ) -> tuple[list[float], dict[int, float] | None]:
        sumo = self.sumo_driven
        return self._algorithm1.act(xs, vs, ids, ego, uniform, [vid in sumo for vid in ids])


SUMO = SumoDriver()
"""The one SUMO driver (it has no state)."""
