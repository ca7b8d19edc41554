"""The only module that talks to SUMO: an in-process libsumo simulation of the merge road.

libsumo runs one simulation per process and a second ``libsumo.start`` silently replaces the
first, so :class:`SumoBackend` refuses to start while another libsumo backend of this process is
live. The same adapter also drives SUMO over a TraCI socket (``interface="traci"``), which is much
slower but can show ``sumo-gui``; libsumo and TraCI share one API, so the code paths are the same.

Commanded vehicles (the ego, and the highway cars of Algorithm 1) are never left to SUMO's own
driver model: speed mode 0 (no safety checks)
with ``setSpeed(v + a dt)`` under the ballistic update gives x += v dt + a dt^2 / 2 exactly; lane
change mode 0 with lane changes applied by ``moveTo`` before the step, so that the lane and the
position after a step follow the paper's transition (``changeLane`` would only act after SUMO's
move, which mishandles a merge in the last metre of the ramp). An episode is reset by removing and
re-adding vehicles in the running simulation (much faster than ``load()``, which restarts SUMO).
Highway cars of :class:`sumo_merge.drivers.SumoDriver` are added without those modes: SUMO drives
them, and the env only reads them.

With a route file (``ScenarioConfig.route_file``) the highway cars are SUMO's demand: SUMO inserts
them itself, with its own insertion checks, and the env takes command of the Algorithm 1 ones as
they depart (:meth:`SumoBackend.departed`, :meth:`SumoBackend.command`). SUMO's random stream can
only be seeded when it starts, so such a backend restarts SUMO every episode
(:meth:`SumoBackend.restart`); each run writes its own FCD file beside the FCD output, which is
appended to it, every vehicle tagged with the run's episode, when the run ends
(:class:`_EpisodeFcd`): one FCD file of every episode, times counted from each episode's start.

A started backend that is never closed is closed anyway, by a :func:`weakref.finalize` hook, when
it is garbage-collected or the interpreter exits normally: SUMO writes its FCD file only up to its
output buffer until it is closed, so without the hook the file would lack its last time steps and
its closing tag. Only a crash (``kill -9``) leaves a truncated file (``read_fcd(partial=True)``).
"""

from __future__ import annotations

import gc
import itertools
import os
import re
import sys
import weakref
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import sumolib

from .names import SUMO_INTERFACES, LaneRole, SumoInterface
from .network import RoadGeometry, ScenarioError

EPISODE_PARAM = "episode"
"""Generic vehicle parameter holding the 0-based episode counter (written to the FCD file)."""

_live: weakref.ref[SumoBackend] | None = None
"""The live libsumo backend of this process, held weakly so that dropping it closes it."""
_traci_labels = itertools.count()


def sumo_options(
    dt_s: float,
    seed: int,
    fcd_path: str | Path | None = None,
    fcd_precision: int | None = None,
    detect_collisions: bool = False,
    insertion_checks: bool = False,
) -> list[str]:
    """SUMO command-line options of the scenario (``sumo_net/merge.sumocfg`` mirrors them).

    ``insertion_checks``: SUMO's own checks for the vehicles it inserts (a route file's demand,
    which SUMO places, delaying an insertion that is not safe); otherwise none, as every vehicle
    is placed by the env exactly where its traffic preset says.

    ``fcd_path`` turns on the FCD output with ``fcd_precision`` decimal places (None: SUMO's).
    ``detect_collisions``: SUMO's own collision detection runs and records what it sees
    (``--collision.action warn``: nobody is removed or stopped, the warning itself is silenced);
    otherwise it is off (``none``), as in every scenario whose cars all move by command, where it
    could only see the overlaps that the env's rule sees.
    """
    opts = [
        "--step-length",
        repr(float(dt_s)),
        "--step-method.ballistic",
        "true",
        "--seed",
        str(int(seed)),
        "--time-to-teleport",
        "-1",
        # Collisions are same-lane overlaps, detected by the environment (and reported by SUMO's
        # own detection, SumoBackend.collided); SUMO must not remove or teleport anybody, and
        # must not count a small gap as a collision.
        "--collision.action",
        "warn" if detect_collisions else "none",
        "--collision.mingap-factor",
        "0",
        *(() if insertion_checks else ("--insertion-checks", "none")),
        "--no-step-log",
        "true",
        "--no-warnings",
        "true",
        "--duration-log.disable",
        "true",
    ]
    if fcd_path is not None:
        opts += [
            "--fcd-output",
            str(fcd_path),
            "--fcd-output.acceleration",
            "true",
            "--fcd-output.params",
            EPISODE_PARAM,
        ]
        if fcd_precision is not None:
            opts += ["--precision", str(int(fcd_precision))]
    return opts


def display_problem() -> str | None:
    """Why ``sumo-gui`` cannot open a window here (no display), or None if it can.

    Without a display sumo-gui dies at start while TraCI retries its connection dozens of times
    before failing with a traceback, so a GUI run is refused at once instead (the CLI's ``--gui``
    check says the same).
    """
    if os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"):
        return None
    return "sumo-gui needs a display, and DISPLAY is not set"


def _live_backend() -> SumoBackend | None:
    return None if _live is None else _live()


class _EpisodeFcd:
    """The FCD output of a backend that restarts SUMO every episode: each run writes
    :attr:`run_path` (beside :attr:`path`), whose time steps :meth:`append` adds to :attr:`path`
    when the run ends, every ``<vehicle>`` tagged with the run's episode. :attr:`path` is a
    complete FCD file after every run (SUMO's header once, then every run's time steps)."""

    VEHICLE = re.compile(rb"(<vehicle [^>]*?)/>")
    ROOT = b"<fcd-export"
    CLOSE = b"</fcd-export>"

    def __init__(self, path: Path) -> None:
        self.path = path
        self.run_path = path.with_name(path.name + ".run")
        self.episode = -1
        """Episode of the current run."""
        self._close_at: int | None = None
        """Offset of the closing tag in :attr:`path`, once a run was appended (None: none yet)."""

    @staticmethod
    def _tagger(tag: bytes):
        def add(match: re.Match[bytes]) -> bytes:
            element = match.group(1).rstrip()
            return element + b"/>" if b' episode="' in element else element + tag + b"/>"

        return add

    def append(self) -> None:
        """Add the ended run's time steps to :attr:`path` and remove the run's own file."""
        if not self.run_path.is_file():
            return
        _blank_header_timestamp(self.run_path)
        data = self.run_path.read_bytes()
        root = data.find(self.ROOT)
        close = data.rfind(self.CLOSE)
        if root < 0 or close < 0:
            raise RuntimeError(f"{self.run_path}: SUMO's FCD output of one episode is incomplete")
        body_start = data.index(b">", root) + 1
        body = self.VEHICLE.sub(
            self._tagger(b' episode="%d"' % self.episode), data[body_start:close]
        )
        if self._close_at is None:
            with open(self.path, "wb") as fh:
                fh.write(data[:body_start] + body)
                self._close_at = fh.tell()
                fh.write(data[close:])
        else:
            with open(self.path, "r+b") as fh:
                fh.seek(self._close_at)
                fh.write(body.removeprefix(b"\n"))  # the first run's body ends with one
                self._close_at = fh.tell()
                fh.write(data[close:])
                fh.truncate()
        self.run_path.unlink()


def _end_simulation(
    sim: Any, fcd_path: Path | None, owner_pid: int, episodes: _EpisodeFcd | None = None
) -> None:
    """Close a simulation and complete its FCD file: the work of :meth:`SumoBackend.close`.

    Also the finalizer of a started backend (run when it is garbage-collected or at interpreter
    exit), so it holds no reference to the backend. The header time is blanked as in every close,
    so a file completed by the finalizer has the same bytes as one closed by hand. In a process
    forked from the owner it does nothing: the simulation (or TraCI socket) is the parent's.
    """
    if os.getpid() != owner_pid:
        return
    sim.close()
    if episodes is not None:
        episodes.append()
    elif fcd_path is not None:
        _blank_header_timestamp(fcd_path)


def _end_unattended(
    sim: Any, fcd_path: Path | None, owner_pid: int, episodes: _EpisodeFcd | None = None
) -> None:
    """:func:`_end_simulation` as a finalizer: a failure (say, a TraCI SUMO that already died) is
    one line on stderr, not a traceback at garbage collection or interpreter exit."""
    try:
        _end_simulation(sim, fcd_path, owner_pid, episodes)
    except Exception as exc:
        print(f"sumo_merge: closing an unclosed SUMO simulation failed: {exc}", file=sys.stderr)


def _blank_header_timestamp(path: Path) -> None:
    """Overwrite the wall-clock time SUMO writes into an output's header comment, in place.

    SUMO's header reads ``<!-- generated on 2026-12-13T01:33:09.479584+00:00 by ...``; blanking the
    time with same-length filler (no ``--``: illegal in an XML comment) keeps seeded runs byte-identical without copying the file.
    """
    marker = b"generated on "
    try:
        with open(path, "r+b") as fh:
            head = fh.read(4096)
            start = head.find(marker)
            if start < 0:
                return
            start += len(marker)
            end = head.find(b" by ", start)
            if end < 0:
                return
            width = end - start
            filler = b"(time blanked)"
            fh.seek(start)
            fh.write(filler.ljust(width) if len(filler) <= width else b" " * width)
    except FileNotFoundError:
        return


class SumoBackend:
    """A libsumo simulation of one road, with the vehicles the environment commands.

    Nothing is started in ``__init__``; :meth:`start` starts SUMO, :meth:`close` ends it and is
    safe to call twice. A started backend that is never closed is closed when it is
    garbage-collected or the interpreter exits (module docstring), so its FCD file is complete.
    ``gui=True`` is refused in ``__init__`` when there is no display (:func:`display_problem`).
    """

    def __init__(
        self,
        geometry: RoadGeometry,
        vtype_file: str | Path,
        dt_s: float,
        *,
        fcd_path: str | Path | None,
        fcd_precision: int,
        interface: SumoInterface,
        gui: bool,
        detect_collisions: bool = False,
        route_file: str | Path | None = None,
    ) -> None:
        if interface not in SUMO_INTERFACES:
            raise ValueError(f"interface = {interface!r}: expected one of {list(SUMO_INTERFACES)}")
        if gui and interface != "traci":
            raise ValueError("gui=True needs interface='traci' (libsumo has no GUI)")
        if gui and (problem := display_problem()) is not None:
            raise RuntimeError(f"gui=True: {problem}")
        self.interface = interface
        self.gui = gui
        self.geometry = geometry
        ramp_route = set(geometry.route_from(geometry.ramp[0].edge_id))
        self._first_merge_x_m = min(
            seg.start_m for seg in geometry.highway if seg.edge_id in ramp_route
        )
        self.lane_rank: dict[str, int] = {
            f"{seg.edge_id}_{seg.lane_index + k}": k
            for seg in geometry.highway
            for k in range(geometry.highway_lanes)
        }
        """Highway lane id -> its place from the right (0: the rightmost highway lane, the ego's)."""
        self.vtype_file = Path(vtype_file)
        self.dt_s = float(dt_s)
        self.fcd_path = None if fcd_path is None else Path(fcd_path)
        self.fcd_precision = fcd_precision
        self.detect_collisions = detect_collisions
        self.route_file = None if route_file is None else Path(route_file)
        """SUMO's demand (a route file), or None: the env adds every vehicle."""
        self._episode_fcd = (
            None if self.route_file is None or self.fcd_path is None else _EpisodeFcd(self.fcd_path)
        )
        self.seed: int | None = None
        self._running = False
        self._present: set[str] = set()
        self._routes: dict[str, str] = {}
        self._sim: Any = None
        self._finalizer: weakref.finalize | None = None

    def _bind(self, sim: Any) -> None:
        """Look the per-step calls up once (the step loop calls them per car)."""
        self._sim = sim
        v = sim.vehicle
        self._set_speed = v.setSpeed
        self._get_position = v.getPosition
        self._get_speed = v.getSpeed
        self._get_lane = v.getLaneID
        self._get_lane_position = v.getLanePosition
        self._sim_step = sim.simulationStep
        self._arrived_number = sim.simulation.getArrivedNumber
        self._arrived_ids = sim.simulation.getArrivedIDList
        self._departed_ids = sim.simulation.getDepartedIDList
        self._colliding_number = sim.simulation.getCollidingVehiclesNumber
        self._colliding_ids = sim.simulation.getCollidingVehiclesIDList
        libsumo = sys.modules.get("libsumo")
        if libsumo is not None and sim is libsumo and hasattr(libsumo, "_libsumo"):
            # libsumo's Python API is SWIG's shadow layer: every call above is a Python function
            # that only forwards to the C one (and simulationStep also runs TraCI step listeners,
            # of which this package adds none). The per-car calls bind the C functions themselves.
            c = libsumo._libsumo
            self._set_speed = c.vehicle_setSpeed
            self._get_position = c.vehicle_getPosition
            self._get_speed = c.vehicle_getSpeed
            self._get_lane = c.vehicle_getLaneID
            self._get_lane_position = c.vehicle_getLanePosition
            self._sim_step = c.simulation_step
            self._arrived_number = c.simulation_getArrivedNumber
            self._arrived_ids = c.simulation_getArrivedIDList
            self._colliding_number = c.simulation_getCollidingVehiclesNumber
            self._colliding_ids = c.simulation_getCollidingVehiclesIDList
        if self.route_file is not None:
            self._sim_step = self._demand_step(self._sim_step)

    def _demand_step(self, sim_step: Any) -> Any:
        """``sim_step`` raising :class:`ScenarioError` naming the route file when SUMO stops on
        its demand (a check of SUMO's own that :func:`sumo_merge.traffic.check_route_file` does
        not make, such as a departSpeed above the vType's maxSpeed), instead of SUMO's error."""
        route_file, sim = self.route_file, self._sim

        def step() -> None:
            try:
                sim_step()
            except Exception as exc:  # libsumo's or TraCI's FatalTraCIError / TraCIException
                raise ScenarioError(
                    f"{route_file}: SUMO stopped on its demand at t = "
                    f"{sim.simulation.getTime():g} s: {exc}"
                ) from exc

        return step

    @property
    def running(self) -> bool:
        return self._running

    def start(self, seed: int) -> None:
        """Start SUMO with ``--seed seed``. With libsumo, refuses if another libsumo backend of
        this process is live."""
        global _live
        if self._running:
            raise RuntimeError("this SumoBackend is already running")
        if self.interface == "libsumo" and _live_backend() not in (None, self):
            gc.collect()  # an unreachable backend in a reference cycle: its finalizer closes it
        if self.interface == "libsumo" and _live_backend() not in (None, self):
            raise RuntimeError(
                "another SumoMerge simulation is live in this process: libsumo runs one simulation "
                "per process and a second start would silently replace the first. Close the other "
                "environment first, or run environments in separate processes (SubprocVecEnv)."
            )
        if self.fcd_path is not None:
            self.fcd_path.parent.mkdir(parents=True, exist_ok=True)
        args = ["-n", str(self.geometry.net_file), "-a", str(self.vtype_file)]
        if self.route_file is not None:
            args += ["-r", str(self.route_file)]
        fcd = self.fcd_path if self._episode_fcd is None else self._episode_fcd.run_path
        args += sumo_options(
            self.dt_s,
            seed,
            fcd,
            self.fcd_precision,
            self.detect_collisions,
            insertion_checks=self.route_file is not None,
        )
        if self.interface == "libsumo":
            import libsumo  # here, not at the top: reading configs and --help never load SUMO

            cmd = ["sumo", *args]
            try:
                libsumo.start(cmd)
            except libsumo.TraCIException as exc:
                raise RuntimeError(f"SUMO failed to start with {cmd}: {exc}") from exc
            _live = weakref.ref(self)
            self._bind(libsumo)
        else:
            import traci

            cmd = [sumo_binary(self.gui), *args]
            if self.gui:
                cmd += ["--start", "true", "--quit-on-end", "true"]
            label = f"sumo_merge_{next(_traci_labels)}"
            try:
                traci.start(cmd, label=label, doSwitch=False)
            except (traci.exceptions.TraCIException, traci.exceptions.FatalTraCIError) as exc:
                raise RuntimeError(f"SUMO failed to start with {cmd}: {exc}") from exc
            self._bind(traci.getConnection(label))
        self._finalizer = weakref.finalize(
            self, _end_unattended, self._sim, self.fcd_path, os.getpid(), self._episode_fcd
        )
        self._running = True
        self.seed = seed
        self._present = set()
        self._routes = {}
        for seg in self.geometry.highway + self.geometry.ramp:
            if seg.edge_id not in self._routes:  # a route from every edge a vehicle starts on
                route_id = f"route_from_{seg.edge_id}"
                self._sim.route.add(route_id, list(self.geometry.route_from(seg.edge_id)))
                self._routes[seg.edge_id] = route_id

    def restart(self, seed: int, episode: int) -> None:
        """End the running simulation, if any, and start a new one with ``--seed seed`` for
        episode ``episode`` (a backend with a route file: its demand starts again, from SUMO's
        random stream of this seed)."""
        self.close()
        if self._episode_fcd is not None:
            self._episode_fcd.episode = episode
        self.start(seed)

    def departed(self) -> tuple[str, ...]:
        """Ids of the vehicles SUMO inserted in the last step (a route file's demand; the ones
        the env adds too)."""
        return self._departed_ids()

    def command(self, vehicle_id: str) -> None:
        """Take command of a vehicle SUMO inserted: speed mode 0 and lane change mode 0, as for
        a ``commanded`` vehicle of :meth:`add`."""
        v = self._sim.vehicle
        v.setSpeedMode(vehicle_id, 0)
        v.setLaneChangeMode(vehicle_id, 0)

    def close(self) -> None:
        """End the simulation (flushes the FCD file). Safe to call twice."""
        global _live
        if not self._running:
            return
        self._running = False
        self._present = set()
        if _live_backend() is self:
            _live = None
        hook = None if self._finalizer is None else self._finalizer.detach()
        if hook is not None:  # the finalizer's work, done now, and never again at exit
            _end_simulation(*hook[2])

    @property
    def time_s(self) -> float:
        return self._sim.simulation.getTime()

    def clear(self) -> None:
        """Remove every vehicle and advance one step (an empty FCD time step between episodes)."""
        remove = self._sim.vehicle.remove
        for vid in self._present:
            remove(vid)
        self._present = set()
        self._sim_step()

    def add(
        self,
        vehicle_id: str,
        type_id: str,
        role: LaneRole,
        x_m: float,
        speed_mps: float,
        episode: int,
        commanded: bool = True,
        lane: int = 0,
    ) -> None:
        """Queue a vehicle with its front bumper at road position ``x_m`` on the ramp or highway
        (``lane``: the highway lane, counted from the rightmost, 0).

        It enters SUMO at exactly that position and speed in the next :meth:`step`. A
        ``commanded`` vehicle is the env's from then on (speed mode 0, lane change mode 0: no
        safety checks, no lane changes of SUMO's own); any other keeps SUMO's default modes and
        is driven by the car-following and lane-change models of its vType.
        """
        seg = self.geometry.segment(role, x_m)
        v = self._sim.vehicle
        v.add(
            vehicle_id,
            self._routes[seg.edge_id],
            typeID=type_id,
            depart="now",
            departLane=str(seg.lane_index + lane),
            departPos=repr(x_m - seg.start_m),
            departSpeed=repr(speed_mps),
        )
        if commanded:
            v.setSpeedMode(vehicle_id, 0)
            v.setLaneChangeMode(vehicle_id, 0)
        if self.fcd_path is not None and self._episode_fcd is None:  # else: _EpisodeFcd tags
            v.setParameter(vehicle_id, EPISODE_PARAM, str(episode))
        self._present.add(vehicle_id)

    def merge(self, vehicle_id: str, x_m: float) -> None:
        """Move a ramp vehicle to the highway lane beside it, now (before the next step).

        Where the on-ramp is an edge of its own, the highway beside the ramp before the merge
        zone is another edge than any on the ramp vehicle's route, and SUMO can move a vehicle
        only onto its route: a merge at such an ``x_m`` (the authors' merge rule tests the
        position after the move, so the position before it may lie up to one step's travel
        short of the zone) puts the vehicle at the first highway position of its route, the
        merge zone's start. On a road whose ramp is a lane of the highway's edges (the paper's)
        every highway position is on the route, and nothing moves.
        """
        self.move(vehicle_id, "highway", max(x_m, self._first_merge_x_m))

    def move(self, vehicle_id: str, role: LaneRole, x_m: float, lane: int = 0) -> None:
        """Put a vehicle at road position ``x_m`` of the ramp or highway lane (``lane``: the
        highway lane counted from the rightmost), now (before the next step, which then moves it
        on by its commanded speed as usual)."""
        seg = self.geometry.segment(role, x_m)
        lane_id = seg.lane_id if not lane else f"{seg.edge_id}_{seg.lane_index + lane}"
        self._sim.vehicle.moveTo(vehicle_id, lane_id, x_m - seg.start_m)

    def step(self, vehicle_ids: Sequence[str], speeds_mps: Sequence[float]) -> tuple[str, ...]:
        """Command the speeds, advance one step; return the ids that left the road in it."""
        if len(vehicle_ids) != len(speeds_mps):
            raise ValueError(f"{len(vehicle_ids)} vehicle ids but {len(speeds_mps)} speeds")
        list(map(self._set_speed, vehicle_ids, speeds_mps))
        self._sim_step()
        if self._arrived_number():
            arrived = self._arrived_ids()
            self._present.difference_update(arrived)
            return arrived
        return ()

    def collided(self, vehicle_id: str) -> bool:
        """Whether SUMO's own collision detection saw ``vehicle_id`` run into a collision in the
        last step (SUMO reports a collision in the step it starts; ``--collision.mingap-factor
        0``: an overlap, nothing less). Always False without ``detect_collisions``."""
        return (
            self.detect_collisions
            and self._colliding_number() > 0
            and vehicle_id in self._colliding_ids()
        )

    def read(self, vehicle_ids: Sequence[str]) -> tuple[list[float], list[float]]:
        """Road positions (front bumper, m) and speeds (m/s) of the vehicles, as SUMO has them.

        On the paper's straight road along +x a position is the x coordinate; on any other road
        it is SUMO's lane position plus the offset of the lane's edge on the road
        (:attr:`RoadGeometry.along_lanes`), so that bends do not shorten the road.
        """
        if self.geometry.along_lanes:
            offsets = self.geometry.lane_offsets
            lanes = map(offsets.__getitem__, map(self._get_lane, vehicle_ids))
            xs = list(map(float.__add__, lanes, map(self._get_lane_position, vehicle_ids)))
        else:
            xs = [x for x, _ in map(self._get_position, vehicle_ids)]
        return xs, list(map(self._get_speed, vehicle_ids))

    def read_lanes(self, vehicle_ids: Sequence[str]) -> tuple[list[float], list[float], list[int]]:
        """:meth:`read`'s positions and speeds, and each vehicle's highway lane counted from the
        rightmost (:attr:`lane_rank`; -1 off the highway: the ramp, the acceleration lane), from
        one lane read per vehicle (the lane that also places it on a road not along +x)."""
        lane_ids = list(map(self._get_lane, vehicle_ids))
        rank = self.lane_rank.get
        lanes = [rank(lane_id, -1) for lane_id in lane_ids]
        if self.geometry.along_lanes:
            offsets = self.geometry.lane_offsets
            starts = map(offsets.__getitem__, lane_ids)
            xs = list(map(float.__add__, starts, map(self._get_lane_position, vehicle_ids)))
        else:
            xs = [x for x, _ in map(self._get_position, vehicle_ids)]
        return xs, list(map(self._get_speed, vehicle_ids)), lanes


def sumo_binary(gui: bool = False) -> str:
    """Path of the ``sumo`` (or ``sumo-gui``) binary, found by sumolib."""
    return sumolib.checkBinary("sumo-gui" if gui else "sumo")
