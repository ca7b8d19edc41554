"""SumoMergeEnv: the paper's highway on-ramp merge as a Gymnasium environment on libsumo."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar, Literal

import gymnasium as gym
import numpy as np

from .config import NGSIM_MEAN_SPEED_MPS, SUMO_SEED_LIMIT, ScenarioConfig
from .driver_model import UniformStream
from .drivers import Algorithm1Driver, DriverMix, EgoMove, check_driver_models
from .names import EGO_ID, HIGHWAY_PREFIX, LANE_ROLES, LaneRole
from .network import RoadGeometry, load_geometry, load_vehicle_types
from .observation import (
    OBSERVATION_SIZE,
    RAW_DTYPE,
    ObservationScale,
    make_normaliser,
    neighbours,
    neighbours_front_first,
    raw,
    slot,
)
from .render import RoadPicture
from .reward import make_reward
from .sumo_backend import SumoBackend, display_problem
from .traffic import check_route_file, traffic_layout
from .validation import check_choice, check_number, check_real

RENDER_MODES = ("rgb_array", "human")
"""The env's render modes (see the class docstring)."""
LANE_CHANGE_PROB_RANGE = (-0.1, 1.1)
"""Range of the ego's lane-change probability action l_p."""
RAMP_END_TOLERANCE_M = 1e-9
"""SUMO stops a car at the dead end of the ramp exactly at the ramp end; this absorbs rounding."""
EGO_START_X_M = 0.0
"""Where the ego starts an episode of the preset (front bumper, m from the road start)."""
EGO_START_LANE: LaneRole = "ramp"
"""The lane the ego starts an episode of the preset on."""
COLLISION_SOURCES = ("env", "sumo", "both")
"""``info["collision_source"]`` of a collision: the env's rule saw it, SUMO's own collision
detection saw it, or both (None without a collision)."""
CollisionSource = Literal["env", "sumo", "both"]
UPSTREAM_LIMIT_M = 30.0
"""How far before the road start a highway car may start (front bumper, m). SUMO's road begins at
0 m, so the env drives such a car itself (Algorithm 1 and the same kinematics) and hands it to SUMO
in the step its front reaches the road; the authors' layout puts one at -8.63..0 m."""
_INF = math.inf
_NOBODY_ENTERS: tuple[list[str], list[tuple[str, float, float]], None] = ([], [], None)
"""What :meth:`SumoMergeEnv._cars_enter` returns when no car is upstream and nothing flows in
(its lists are only read)."""


class ClippedAcceleration:
    """``accel_clip="paper"``: the ego's acceleration is clipped to [-a_max, a_max], and its
    position advances with the effective acceleration once the speed clip binds (SUMO's
    ballistic update: x += v dt + a' dt^2 / 2)."""

    def __init__(self, max_accel_mps2: float, dt_s: float, v_min: float, v_max: float) -> None:
        self.max_accel_mps2 = max_accel_mps2
        self._dt, self._v_min, self._v_max = dt_s, v_min, v_max

    def shift(self, free_speed: float, speed: float) -> float:
        """Extra displacement (m) beyond the ballistic update when the speed clip binds."""
        return 0.0

    def move(self, x_m: float, v_mps: float, accel: float) -> tuple[float, float, float]:
        """(x, v at t + dt, the shift of :meth:`shift`) from x, v at t and the commanded
        acceleration, clipped to [-a_max, a_max]."""
        dt, v_min, v_max, a_max = self._dt, self._v_min, self._v_max, self.max_accel_mps2
        # min(max(accel, -a_max), a_max), without the calls (a_max = inf: no clip)
        accel = -a_max if accel < -a_max else a_max if accel > a_max else accel
        v_free = v_mps + accel * dt
        v_next = v_min if v_free < v_min else v_max if v_free > v_max else v_free
        shift = self.shift(v_free, v_next) if v_next != v_free else 0.0
        return x_m + 0.5 * (v_mps + v_next) * dt + shift, v_next, shift


class UnclippedAcceleration(ClippedAcceleration):
    """``accel_clip="authors"``: the acceleration is applied unclipped, x += v dt + a dt^2 / 2
    with the commanded a; only the speed is clipped to [v_min, v_max]."""

    def __init__(self, max_accel_mps2: float, dt_s: float, v_min: float, v_max: float) -> None:
        super().__init__(math.inf, dt_s, v_min, v_max)  # no clip of the acceleration

    def shift(self, free_speed: float, speed: float) -> float:
        return 0.5 * self._dt * (free_speed - speed)


class MergeRule:
    """When the ego's merge request counts (``merge_rule``), and where the observation's merge
    flag turns on."""

    threshold_m: float
    """Where requests start to count (``SumoMergeEnv.merge_threshold_m``)."""

    def counts(self, x_m: float, x_next_m: float) -> bool:
        """Whether a request of the ego at ``x_m`` moving to ``x_next_m`` counts."""
        raise NotImplementedError

    def past(self, x_m: float) -> bool:
        """Whether the ego at ``x_m`` is in the merge zone (the observation's flag)."""
        raise NotImplementedError


class MergeBeforeMove(MergeRule):
    """The "paper" rule: a request counts before the move, from the merge start on."""

    def __init__(self, merge_start_m: float) -> None:
        self.threshold_m = merge_start_m

    def counts(self, x_m: float, x_next_m: float) -> bool:
        return x_m >= self.threshold_m

    def past(self, x_m: float) -> bool:
        return x_m >= self.threshold_m


class MergeAfterMove(MergeRule):
    """The "authors" rule: a request counts after the move, once the ego is past the merge start
    plus half its length."""

    def __init__(self, merge_start_m: float, ego_length_m: float) -> None:
        self.threshold_m = merge_start_m + 0.5 * ego_length_m

    def counts(self, x_m: float, x_next_m: float) -> bool:
        return x_next_m > self.threshold_m

    def past(self, x_m: float) -> bool:
        return x_m > self.threshold_m


@dataclass(frozen=True)
class InitialState:
    """A hand-built start: ``env.reset(options={"initial_state": InitialState(...)})``.

    Replaces the preset's random draws for one episode (the inflow of "dense" and "authors" still
    runs). Positions are front bumpers in metres from the road start; values off the road (for a
    highway car: more than :data:`UPSTREAM_LIMIT_M` before it) or speeds outside [v_min, v_max]
    raise ``ValueError`` (nothing is clipped).
    """

    ego_x_m: float = EGO_START_X_M
    ego_speed_mps: float = NGSIM_MEAN_SPEED_MPS
    ego_lane: LaneRole = EGO_START_LANE
    highway: tuple[tuple[float, float] | tuple[float, float, int], ...] = ()
    """(x_m, speed_mps) of each highway car (x from -UPSTREAM_LIMIT_M, before the road end), on
    the rightmost highway lane, or (x_m, speed_mps, lane) with ``lane`` the highway lane counted
    from the rightmost (0) on a multi-lane highway with traffic on every lane or SUMO drivers."""

    def check(self, geometry: RoadGeometry, v_min: float, v_max: float) -> None:
        """Raise ``ValueError`` naming the field if the state does not fit the road (a highway
        car may start up to :data:`UPSTREAM_LIMIT_M` before it)."""
        check_choice(self, "ego_lane", LANE_ROLES)
        end = geometry.ramp_end_m if self.ego_lane == "ramp" else geometry.road_length_m
        check_real(self, "ego_x_m", 0.0, end, high_open=True)
        check_real(self, "ego_speed_mps", v_min, v_max)
        for i, car in enumerate(self.highway):
            if len(car) not in (2, 3):
                raise ValueError(
                    f"InitialState.highway[{i}] = {car!r}: expected (x_m, speed_mps) or "
                    "(x_m, speed_mps, lane)"
                )
            x_m, speed_mps = car[0], car[1]
            label = f"InitialState.highway[{i}]"
            if len(car) == 3:
                lane = car[2]
                if type(lane) is not int or not 0 <= lane < geometry.highway_lanes:
                    raise ValueError(
                        f"{label} lane = {lane!r}: expected a highway lane 0 to "
                        f"{geometry.highway_lanes - 1} (0 the rightmost) of {geometry.net_file}"
                    )
            check_number(
                f"{label} x_m", x_m, -UPSTREAM_LIMIT_M, geometry.road_length_m, high_open=True
            )
            check_number(f"{label} speed_mps", speed_mps, v_min, v_max)


class SumoMergeEnv(gym.Env[np.ndarray, np.ndarray]):
    """Highway on-ramp merge (Gurses et al.) simulated by SUMO through libsumo.

    ## Description
    A highway and an on-ramp to its right that ends at ``ramp_end_m``; merging is legal from
    ``merge_start_m``; the highway ends at ``road_length_m``. All three come from the SUMO
    network (:func:`sumo_merge.network.load_geometry`; the paper's straight road by default,
    65 / 213 / 263 m), as metres along the lanes from the road start. The highway may have 1 to
    6 lanes, the ramp be a lane of its edges or an edge of its own feeding an acceleration lane,
    the road bend (the scenario library: ``ScenarioConfig.from_profile("two-lane")``, ...). The
    ego starts on the ramp at 0 m and merges into the highway's rightmost lane, which it keeps
    to the road end: the paper's action space has no other lane change. Highway cars are driven
    by the paper's Algorithm 1 through SUMO speed commands and never change lanes (they see the
    ego as their leader once it has merged in front of them); the traffic fills the rightmost
    lane, or every highway lane (``traffic_lanes="all"``: the preset's layout and inflow per
    lane). With ``sumo_driver_fraction`` > 0, that share of them is driven by SUMO's own
    car-following and lane-change models instead (:mod:`sumo_merge.drivers`; the scenario
    profile "paper-sumo-drivers": all of them, by Krauss, on the paper's road; "two-lane": with
    lane changes), and the env then reads every car's lane from SUMO each step: leaders,
    followers, the observation, the collision rule and the inflow work per lane. SUMO vehicle
    ids: ``ego`` and ``hw.<n>``.

    ## Action Space
    ``Box([-a_max, -0.1], [a_max, 1.1], (2,), float32)``: acceleration a (m/s^2, a_max = 4.5) and
    lane-change probability l_p. Values outside the box are clipped to it (a is not, under
    ``accel_clip="authors"``); NaN, inf or a shape other than (2,) raise ``ValueError``. On the
    ramp at x >= merge start: l_p >= 1 merges, 0 < l_p < 1 merges with probability l_p, l_p <= 0
    stays; elsewhere l_p is ignored. The new speed is v + a dt clipped to [v_min, v_max]; the
    position advances by v dt + a' dt^2 / 2 with the effective (clipped) acceleration a'.
    :class:`sumo_merge.DiscreteActions` gives the six discrete actions of the flat DQN.

    ## Observation Space
    ``Box(low, high, (12,), float32)``, entries as in :mod:`sumo_merge.observation`:

    ===  ====================  ======================================
    0    speed                 (v - v_min) / (v_max - v_min)
    1,2  on_highway, on_ramp   one-hot lane
    3    merge_legal           on the ramp and x >= merge start
    4,5  front                 relative speed / (v_max - v_min), gap / d_max
    6,7  rear                  same
    8,9  front-left            same, on the lane to the ego's left
    10,11 rear-left            same
    ===  ====================  ======================================

    The lane to the left of a ramp ego is the highway's rightmost lane; that of a merged ego is
    the highway lane to its left (empty on the paper's single-lane highway, and where the
    traffic keeps the rightmost lane).

    With ``observation="authors"`` it is the authors' raw float16 layout instead
    (``Box(..., float16)``, :data:`sumo_merge.observation.RAW_OBSERVATION_NAMES`).

    ## Rewards
    r = c w_c + h w_h + m w_m + nm w_nm (:mod:`sumo_merge.reward`); the unweighted terms are in
    ``info["reward_terms"]`` every step.

    ## Starting State
    Ego on the ramp at 0 m with speed N(9.01, 1) (9 m/s exactly for "authors"); highway traffic
    from the preset ("paper": n cars at 50 (i-1) + N(23.28, 1) m with speeds N(9.01, 1); "dense" and
    "authors": the authors' code, see below). All speeds are clipped to [v_min, v_max].
    With a ``route_file`` the highway traffic is that file's SUMO demand instead (the preset's
    cars and inflow are not placed; ``traffic`` stays "paper", whose ego start is kept): SUMO
    restarts every episode and inserts it with its own insertion checks, Algorithm 1 taking
    command of a car (or SUMO keeping it, per ``sumo_driver_fraction``) as it departs
    (:func:`sumo_merge.traffic.check_route_file`). The FCD file then counts each episode's time
    from 0.

    ## Episode End
    Terminated on a collision (the ego overlaps a car on its lane, a merge into an occupied spot
    included; a car beside it on another lane is none) or when the ego reaches the ramp end unmerged (c = -1), or when the ego's front
    passes the road end (finished). Truncated after ``max_episode_s`` of simulated time. With SUMO
    drivers, SUMO's own collision detection also counts (whichever of the two sees a collision of
    the ego first); without them it is off, as every car moves by command and SUMO could only see
    the overlaps the env's rule sees.

    ## Scenario switches
    Each field below of :class:`~sumo_merge.ScenarioConfig` replaces one piece of the paper's text
    by what the authors' released code ran for Fig. 5 (their ``environments/`` package); the
    default is the paper's everywhere, ``ScenarioConfig.from_profile("authors")`` turns all on.

    ==================  ==============================  ==========================================
    field               "paper" (default)               "authors" (their code)
    ==================  ==============================  ==========================================
    ``traffic``         n = 5 cars at 50 (i-1) +        (value "authors") a column of base
                        N(23.28, 1) m, speeds N(9.01,   positions 0, then gaps N(23.28, 1) clipped
                        1); ego N(9.01, 1) m/s; no      to +-3 m over the whole road, drawn once
                        inflow (III-B)                  (``column_seed``: by default their column
                                                        after np.random.seed(3)) and reused; every
                                                        episode each car moved back by its own
                                                        U[0, 8.63] m and given a speed
                                                        clip(N(9, 1), 6, 12), so a car is always at
                                                        -8.63..0 m (driven by the env until it
                                                        reaches the road); ego at 9 m/s; inflow at
                                                        0 m. "dense" is the same road without that
                                                        car, drawn afresh every episode.
    ``action_sampler``  the draws of III-E: Exp of      Exp of scale 0.75 (mean 0.75), Accelerate
                        rate 0.75, Accelerate <= 2,     <= 3, Hard-Accelerate max(2 + Exp, 4.5),
                        Hard-Accelerate <= 3, Maintain  Maintain clipped Laplace, Merge with
                        truncated Laplace, Merge a = 0  Maintain's draw (discrete actions only)
    ``action_scale``    discrete a as drawn             discrete a times a_max = 4.5: Maintain
                                                        +-1.125, Accelerate <= 13.5, Hard-
                                                        Accelerate >= 20.25, Decelerate >= -9,
                                                        Hard-Decelerate -9..-20.25 m/s^2
    ``accel_clip``      a clipped to [-a_max, a_max];   a applied unclipped: x += v dt +
                        x advances with the effective   a dt^2 / 2 and v += a dt, only v clipped
                        acceleration (SUMO ballistic)   to [v_min, v_max]
    ``highway_driver``  Algorithm 1 with the draws of   their level-0 code: the "authors" draws,
                        III-E, leader within d_max,     a leader at any distance, the ego seen
                        the ego seen at its state at t  after its move (and a merge in this step),
                                                        x with the unclipped acceleration
    ``merge_rule``      request counts before the       counts after the move, if the ego is then
                        move, from the merge start      past merge start + half its length
                        (65 m)                          (67.5 m)
    ``observation``     normalised 12 entries (III-D),  raw metres and m/s in float16: left lane
                        float32                         then own lane, rear before front, gap
                                                        first, front speeds v - v_front, empty
                                                        slot (30 m, 0), merge flag on both lanes
    ``headway_shape``   h linear between d_close and    h = 0 there (their linear part is
                        d_nom (III-G)                   commented out)
    ==================  ==============================  ==========================================

    The "authors" profile also sets their constants (``driver``: v_nom = 9 m/s, d_close = 3.865 m,
    d_nom = 23.28 m). What is not reproduced: their highway cars leave at 265.5 m, ours at the road
    end (263 m), and their first entry gap carries over from the previous episode (here a fresh
    draw of the same distribution).

    ## Arguments
    ``gymnasium.make("SumoMerge-v0", config=ScenarioConfig(...))`` or ``SumoMergeEnv(config)``.
    The network and vehicle types are read and checked in ``__init__``; SUMO starts at the first
    ``reset``. One live libsumo env per process (libsumo's limit; ``sumo_interface="traci"`` runs
    SUMO over a socket instead, e.g. with ``gui=True``); ``close()`` is safe to call twice, and an
    env that is never closed is closed when it is garbage-collected or the interpreter exits, so
    its FCD file is always complete (only a crash cuts it: ``read_fcd(path, partial=True)``).

    ## Rendering
    ``render_mode="rgb_array"``: ``render()`` returns a top-down ``uint8`` frame of the ramp, the
    highway's rightmost lane and their cars (:mod:`sumo_merge.render`; ``metadata["render_fps"]`` is one frame per step), what
    Gymnasium's ``RecordVideo`` records. ``render_mode="human"``: SUMO's own viewer, sumo-gui,
    shows every step (over TraCI, whatever ``sumo_interface`` says; needs a display, refused in
    ``__init__`` without one); ``render()`` then returns None.

    ## Info
    ``ego_x_m``, ``ego_speed_mps``, ``ego_lane`` ("ramp" | "highway"), ``merged``, ``collision``,
    ``collision_source`` (None, or who saw the collision: "env" its rule, "sumo" SUMO's own
    detection, "both"), ``finished``, ``sim_time_s`` (since the episode start), ``reward_terms`` (unweighted) and
    ``front_gap_m``: on the highway, the bumper-to-bumper distance (m) from the ego's front to the
    rear of the car ahead of it (the car of the observation's front slot), at any distance (the
    observation and the headway term cap it at d_max), negative when the two overlap (a
    collision); ``math.inf`` when no car is ahead, and on the ramp (nobody drives there; the ramp
    end, a standing car for the observation and the headway term, is not reported). It is read
    from the state only. The running episode number (also in the FCD file) is :attr:`episode`.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": list(RENDER_MODES)}

    def __init__(
        self, config: ScenarioConfig | None = None, render_mode: str | None = None
    ) -> None:
        self.config = config = config if config is not None else ScenarioConfig()
        if not isinstance(config, ScenarioConfig):
            raise TypeError(f"config must be a ScenarioConfig, got {type(config).__name__}")
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ValueError(
                f"render_mode = {render_mode!r}: expected None or one of {list(RENDER_MODES)}"
            )
        if render_mode == "human" and display_problem() is not None:
            raise ValueError(f"render_mode = 'human': {display_problem()}")
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": 1.0 / config.dt_s}
        self.geometry = load_geometry(config.net_file, config.edges)
        self.vehicle_types = load_vehicle_types(config.vtype_file)
        check_driver_models(config.vtype_file)
        self._demand = (
            None
            if config.route_file is None
            else check_route_file(config.route_file, self.geometry, self.vehicle_types)
        )
        """The route file whose SUMO demand is the highway traffic, or None (the preset's)."""
        p = config.driver
        self.scale = ObservationScale(config.min_speed_mps, p.max_speed_mps, p.observation_range_m)
        self._raw_obs = config.observation == "authors"
        if self._raw_obs:
            low, high = self.scale.raw_bounds()
            self.observation_space = gym.spaces.Box(low, high, (OBSERVATION_SIZE,), RAW_DTYPE)
        else:
            low, high = self.scale.bounds()
            self.observation_space = gym.spaces.Box(low, high, (OBSERVATION_SIZE,), np.float32)
        self.action_space = gym.spaces.Box(
            np.array([-p.max_accel_mps2, LANE_CHANGE_PROB_RANGE[0]], dtype=np.float32),
            np.array([p.max_accel_mps2, LANE_CHANGE_PROB_RANGE[1]], dtype=np.float32),
            dtype=np.float32,
        )
        self._backend = SumoBackend(
            self.geometry,
            config.vtype_file,
            config.dt_s,
            fcd_path=config.fcd_path,
            fcd_precision=config.fcd_precision,
            interface="traci" if render_mode == "human" else config.sumo_interface,
            gui=config.gui or render_mode == "human",
            detect_collisions=config.sumo_driver_fraction > 0.0,
            route_file=self._demand,
        )
        self._sumo_detects_collisions = self._backend.detect_collisions
        self._traffic = traffic_layout(config)
        # The switches of the step, each a strategy object chosen here (the step never tests a
        # switch's name): the ego's kinematics (accel_clip), the merge rule, the highway drivers.
        self._driver = p
        self._dt = config.dt_s
        self._v_min, self._v_max = config.min_speed_mps, p.max_speed_mps
        self._d_max = p.observation_range_m
        self._len_hw = self.vehicle_types.highway_length_m
        self._len_ego = self.vehicle_types.ego_length_m
        kinematics = (
            UnclippedAcceleration if config.accel_clip == "authors" else ClippedAcceleration
        )
        self._kinematics = kinematics(p.max_accel_mps2, self._dt, self._v_min, self._v_max)
        self._merge_rule: MergeRule = (
            MergeAfterMove(self.geometry.merge_start_m, self._len_ego)
            if config.merge_rule == "authors"
            else MergeBeforeMove(self.geometry.merge_start_m)
        )
        self._algorithm1 = Algorithm1Driver(
            p,
            config.highway_driver,
            dt_s=self._dt,
            min_speed_mps=self._v_min,
            highway_length_m=self._len_hw,
            ego_length_m=self._len_ego,
        )
        self._drivers = DriverMix(config.sumo_driver_fraction, self._algorithm1)
        self._all_commanded = not self._drivers.any_sumo
        n_lanes = self.geometry.highway_lanes
        self._fed_lanes = n_lanes if config.traffic_lanes == "all" else 1
        """Highway lanes the traffic fills and feeds, from the rightmost."""
        self._per_lane = self._drivers.any_sumo or self._fed_lanes > 1
        """Whether the step reads the highway cars per lane: with SUMO's drivers (who may
        change lanes) or traffic on several lanes. Otherwise every highway car keeps the
        rightmost lane, one front-first column (the paper's road, Algorithm 1 alone)."""
        self._read_lanes = self._per_lane and n_lanes > 1
        """Whether SUMO's lane of every car is read each step (a one-lane highway has one)."""
        if self._per_lane:
            self._cars_enter = self._cars_enter_by_lane  # type: ignore[method-assign]
            self._read_state = self._read_state_by_lane  # type: ignore[method-assign]
            self._observe = self._observe_by_lane  # type: ignore[method-assign]
        self._normalise = make_normaliser(self.scale)
        self._reward = make_reward(p, config.reward, config.headway_shape)
        self._merge_threshold = self._merge_rule.threshold_m
        self._ramp_end = self.geometry.ramp_end_m
        self._road_end = self.geometry.road_length_m
        self._max_steps = config.max_episode_steps
        self._inflow = self._traffic.has_inflow
        self._inflow_after_move = self._traffic.inflow_after_move
        self._episode = -1
        self._live = False
        self._uniform: UniformStream | None = None
        # Vehicle state, highway cars front-first; the last _n_upstream of them are still before
        # the road start (driven here, not in SUMO yet).
        self._hw_ids: list[str] = []
        self._hw_x: list[float] = []
        self._hw_v: list[float] = []
        self._hw_lane: list[int] = []
        """Highway lane of each highway car (counted from the rightmost, -1 off the highway),
        kept when :attr:`_per_lane`."""
        self._entry_gaps: list[float] = []
        """The inflow's next entry gap of every fed lane, when :attr:`_per_lane`."""
        self._n_upstream = 0
        self._ahead = -1
        """Index of the highway car ahead of the ego (the observation's), -1 if none."""
        self._ego_x = 0.0
        self._ego_v = 0.0
        self._ego_on_ramp = True
        self._steps = 0
        self._next_car = 0
        self._entry_gap_m = math.inf
        self._picture = RoadPicture(
            self.road_length_m,
            self.ramp_end_m,
            self.merge_start_m,
            self._len_ego,
            self._len_hw,
        )
        self._background: np.ndarray | None = None

    # ------------------------------------------------------------------ properties
    @property
    def road_length_m(self) -> float:
        return self.geometry.road_length_m

    @property
    def ramp_end_m(self) -> float:
        return self.geometry.ramp_end_m

    @property
    def merge_start_m(self) -> float:
        return self.geometry.merge_start_m

    @property
    def merge_threshold_m(self) -> float:
        """Where a merge request starts to count: the merge start ("paper" rule, ego at or past
        it before the move) or the merge start plus half the ego's length ("authors" rule, ego
        past it after the move)."""
        return self._merge_threshold

    @property
    def episode(self) -> int:
        """0-based number of the current episode since the env was built (-1 before reset)."""
        return self._episode

    @property
    def fcd_path(self) -> Path | None:
        return self._backend.fcd_path

    @property
    def highway_cars(self) -> tuple[tuple[float, float], ...]:
        """(x_m, speed_mps) of the highway cars now, front first (front bumpers; cars still
        before the road start included, with negative x)."""
        return tuple(zip(self._hw_x, self._hw_v, strict=True))

    @property
    def highway_car_lanes(self) -> tuple[int, ...]:
        """The highway lane of each car of :attr:`highway_cars`, counted from the rightmost (0,
        the ego's lane; -1: off the highway, e.g. on an acceleration lane), as SUMO had it after
        the last step."""
        if self._per_lane:
            return tuple(self._hw_lane)
        return (0,) * len(self._hw_x)

    # ------------------------------------------------------------------ gym API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        initial = self._initial_state_option(options)
        cfg = self.config
        v_min, v_max = cfg.min_speed_mps, cfg.driver.max_speed_mps
        if initial is not None:
            initial.check(self.geometry, v_min, v_max)  # before SUMO is touched
        rng = self.np_random
        backend = self._backend
        if self._demand is not None:
            if initial is not None and initial.highway:
                raise ValueError(
                    "InitialState.highway: expected () with a route_file (the highway traffic is "
                    f"the demand of {self._demand})"
                )
            backend.restart(self._demand_seed(), self._episode + 1)
        elif not backend.running:
            sumo_seed = cfg.sumo_seed
            if sumo_seed is None:
                sumo_seed = seed % 2**31 if seed is not None else int(rng.integers(2**31))
            backend.start(sumo_seed)
        else:
            backend.clear()
        self._episode += 1
        self._uniform = UniformStream(rng)
        if initial is not None:
            ego_v, ego_x, ego_role = initial.ego_speed_mps, initial.ego_x_m, initial.ego_lane
            cars = [(float(c[0]), float(c[1]), c[2] if len(c) == 3 else 0) for c in initial.highway]
            if not self._per_lane and any(lane for _, _, lane in cars):
                raise ValueError(
                    "InitialState.highway: a car on lane > 0, but Algorithm 1's traffic keeps the "
                    "rightmost lane (0) unless ScenarioConfig.traffic_lanes = 'all' or "
                    "sumo_driver_fraction > 0"
                )
        elif self._demand is not None:  # the ego's start alone: the demand is SUMO's
            ego_x, ego_role = EGO_START_X_M, EGO_START_LANE
            ego_v, cars = self._traffic.ego_speed(rng, v_min, v_max), []
        else:
            ego_x, ego_role = EGO_START_X_M, EGO_START_LANE
            ego_v, by_lane = self._traffic.initial_vehicles_by_lane(
                rng, self.road_length_m, v_min, v_max, self._fed_lanes
            )
            cars = [(x, v, lane) for lane, column in enumerate(by_lane) for x, v in column]
        if self._per_lane:
            self._entry_gaps = [self._traffic.entry_gap(rng) for _ in range(self._fed_lanes)]
        else:
            self._entry_gap_m = self._traffic.entry_gap(rng)
        cars.sort(key=lambda c: -c[0])  # front-first (a stable sort: lanes in order at one x)
        types = self.vehicle_types
        backend.add(EGO_ID, types.ego_type, ego_role, ego_x, ego_v, self._episode)
        self._hw_ids = [f"{HIGHWAY_PREFIX}{i}" for i in range(len(cars))]
        self._hw_lane = [lane for _, _, lane in cars]
        self._next_car = len(cars)
        drivers = self._drivers
        drivers.start_episode(rng)  # draws nothing from rng itself (drivers.DriverMix)
        sumo_driven = [drivers.assign(vid) for vid in self._hw_ids]
        upstream = [
            (vid, x, v) for vid, (x, v, _) in zip(self._hw_ids, cars, strict=True) if x < 0.0
        ]
        n_road = len(cars) - len(upstream)
        for vid, (x, v, lane), sumo in zip(self._hw_ids[:n_road], cars, sumo_driven, strict=False):
            backend.add(vid, types.highway_type, "highway", x, v, self._episode, not sumo, lane)
        backend.step((), ())  # inserts everybody at their exact position and speed
        if self._demand is not None:
            self._hw_ids = self._departed(ego_expected=True)
        (self._ego_x,), (self._ego_v,) = backend.read((EGO_ID,))
        self._hw_x, self._hw_v = backend.read(self._hw_ids[:n_road] if upstream else self._hw_ids)
        if self._demand is not None and len(self._hw_ids) > 1:  # front-first, as SUMO put them
            order = sorted(range(len(self._hw_ids)), key=self._hw_x.__getitem__, reverse=True)
            self._hw_ids = [self._hw_ids[k] for k in order]
            self._hw_x = [self._hw_x[k] for k in order]
            self._hw_v = [self._hw_v[k] for k in order]
        for _, x, v in upstream:
            self._hw_x.append(x)
            self._hw_v.append(v)
        if self._per_lane and self._hw_x != sorted(self._hw_x, reverse=True):
            # front-first, as the per-lane stages need it (read back from SUMO, two cars at
            # nearly one x on two lanes may have swapped by rounding)
            order = sorted(range(len(self._hw_x)), key=self._hw_x.__getitem__, reverse=True)
            self._hw_ids = [self._hw_ids[k] for k in order]
            self._hw_x = [self._hw_x[k] for k in order]
            self._hw_v = [self._hw_v[k] for k in order]
            self._hw_lane = [self._hw_lane[k] for k in order]
        self._n_upstream = len(upstream)
        self._ego_on_ramp = ego_role == "ramp"
        self._steps = 0
        self._live = True
        obs, front_gap, _ = self._observe()
        terms, _ = self._reward(False, front_gap, self._ego_v, self._ego_on_ramp)
        return obs, self._info(False, False, terms, None)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """One step of dt, as named stages (HighwayEnv's ``AbstractEnv.step`` is the model):
        the ego decides from the state at t (:meth:`_ego_decides`: acceleration, merge request),
        the highway drivers act (``DriverMix.act``: Algorithm 1, SUMO, or both), the cars before the road start
        and the inflow enter (:meth:`_cars_enter`), the commands go to SUMO and SUMO steps once
        (:meth:`_sumo_steps`), the state at t + dt is read (:meth:`_read_state`) and the outcome
        follows from it (:meth:`_outcome`: collision, finish, timeout, reward, info).

        The stages run in this order because the random draws must: the ego's merge draw, then
        one Algorithm 1 draw per car front-first, then the inflow's (the paper's and the
        authors' streams, and so their trajectories, are the same as in one inline step).
        """
        if not self._live:
            raise RuntimeError("SumoMergeEnv.step called before reset() or after the episode ended")
        accel, lane_p = self._action_values(action)
        ego = self._ego_decides(accel, lane_p)
        if self._per_lane:  # the highway drivers act (drivers.DriverMix.act)
            speeds, shifts = self._drivers.act_by_lane(
                self._hw_x, self._hw_v, self._hw_ids, self._hw_lane, ego, self._uniform.draw
            )
        else:
            speeds, shifts = self._drivers.act(
                self._hw_x, self._hw_v, self._hw_ids, ego, self._uniform.draw
            )
        if self._n_upstream or self._inflow:
            entered, upstream, entering = self._cars_enter(speeds, shifts)
        else:
            entered, upstream, entering = _NOBODY_ENTERS
        in_sumo, arrived = self._sumo_steps(ego, speeds, shifts)
        if self._demand is not None:  # SUMO inserted the demand's new cars in the step
            entered = self._departed()
        finished_by_sumo = self._read_state(ego, in_sumo, arrived, entered, upstream, entering)
        return self._outcome(finished_by_sumo)

    # ------------------------------------------------------------------ the stages of a step
    def _ego_decides(self, accel: float, lane_p: float) -> EgoMove:
        """The ego's move from its state at t (x, v at t + dt by ``accel_clip``'s kinematics)
        and its merge request (``merge_rule``; a probabilistic request draws one uniform)."""
        x, v, on_ramp = self._ego_x, self._ego_v, self._ego_on_ramp
        x_next, v_next, shift = self._kinematics.move(x, v, accel)
        merging = False
        if on_ramp and lane_p > 0.0 and self._merge_rule.counts(x, x_next):
            merging = lane_p >= 1.0 or self._uniform.draw() < lane_p
        return x, v, x_next, v_next, shift, on_ramp, merging

    def _cars_enter(
        self, speeds: list[float], shifts: dict[int, float] | None
    ) -> tuple[list[str], list[tuple[str, float, float]], str | None]:
        """Cars before the road start move (by their speeds); those reaching it are queued to
        enter SUMO in this step. The inflow queues a car at 0 m once the rearmost one is a fresh
        gap away. Returns (entered ids, cars still upstream (id, x, v), the inflow's id)."""
        xs, vs, ids = self._hw_x, self._hw_v, self._hw_ids
        n_cars = len(ids)
        entered: list[str] = []
        upstream: list[tuple[str, float, float]] = []
        if self._n_upstream:
            highway_type = self.vehicle_types.highway_type
            backend, sumo = self._backend, self._drivers.sumo_driven
            dt = self._dt
            for k in range(n_cars - self._n_upstream, n_cars):
                v_new = speeds[k + 1]
                x_next = xs[k] + 0.5 * (vs[k] + v_new) * dt + (shifts or {}).get(k, 0.0)
                if x_next >= 0.0:
                    commanded = ids[k] not in sumo
                    backend.add(
                        ids[k], highway_type, "highway", x_next, v_new, self._episode, commanded
                    )
                    entered.append(ids[k])
                else:
                    upstream.append((ids[k], x_next, v_new))
        entering = None
        if self._inflow:
            if not xs:
                due = True
            elif self._inflow_after_move:
                rear_next = xs[-1] + 0.5 * (vs[-1] + speeds[-1]) * self._dt
                due = rear_next + (shifts or {}).get(n_cars - 1, 0.0) > self._entry_gap_m
            else:
                due = xs[-1] >= self._entry_gap_m
            if due:
                entering = self._add_entering_car()
        return entered, upstream, entering

    def _sumo_steps(
        self, ego: EgoMove, speeds: list[float], shifts: dict[int, float] | None
    ) -> tuple[list[str], tuple[str, ...]]:
        """The commands to SUMO (the ego's merge or authors' shift by ``moveTo``, the speeds of
        the commanded cars) and one SUMO step. Returns the ids in SUMO before the step (ego
        first) and those that left the road in it."""
        x, _, _, _, shift, on_ramp, merging = ego
        backend = self._backend
        if merging:
            backend.merge(EGO_ID, self._on_lane(x + shift, self._road_end))
            self._ego_on_ramp = False
        elif shift:
            end = self._ramp_end if on_ramp else self._road_end
            backend.move(EGO_ID, "ramp" if on_ramp else "highway", self._on_lane(x + shift, end))
        ids = self._hw_ids
        n_road = len(ids) - self._n_upstream
        if shifts:
            xs, lanes = self._hw_x, self._hw_lane if self._per_lane else None
            for k, car_shift in shifts.items():
                if k < n_road:
                    x_new = self._on_lane(xs[k] + car_shift, self._road_end)
                    backend.move(ids[k], "highway", x_new, lanes[k] if lanes else 0)
        if self._n_upstream:
            in_sumo, speeds = [EGO_ID, *ids[:n_road]], speeds[: n_road + 1]
        else:
            in_sumo = [EGO_ID, *ids]
        if self._all_commanded:
            return in_sumo, backend.step(in_sumo, speeds)
        drivers = self._drivers
        if drivers.all_sumo:  # the ego alone is commanded
            return in_sumo, backend.step((EGO_ID,), (speeds[0],))
        sumo = drivers.sumo_driven
        commanded = [(vid, s) for vid, s in zip(in_sumo, speeds, strict=False) if vid not in sumo]
        return in_sumo, backend.step([c[0] for c in commanded], [c[1] for c in commanded])

    def _read_state(
        self,
        ego: EgoMove,
        in_sumo: list[str],
        arrived: tuple[str, ...],
        entered: list[str],
        upstream: list[tuple[str, float, float]],
        entering: str | None,
    ) -> bool:
        """The state at t + dt as SUMO has it (the cars before the road start as moved here),
        highway cars front-first. Returns whether SUMO removed the ego past the road end."""
        ids = in_sumo
        finished_by_sumo = False
        if arrived:
            finished_by_sumo = EGO_ID in arrived
            ids = [vid for vid in ids if vid not in arrived]
            self._drivers.left(arrived)
        ids += entered
        if entering is not None:
            ids.append(entering)
        xs, vs = self._backend.read(ids)
        if finished_by_sumo:  # SUMO removed the ego past the road end: its state is the command's
            ego_x, ego_v = ego[2], ego[3]
        else:
            ego_x, ego_v = xs[0], vs[0]
            del ids[0], xs[0], vs[0]
        for vid, x, v in upstream:
            ids.append(vid)
            xs.append(x)
            vs.append(v)
        self._n_upstream = len(upstream)
        if xs != sorted(xs, reverse=True):  # only after cars overlapped on the highway
            order = sorted(range(len(xs)), key=xs.__getitem__, reverse=True)
            ids, xs, vs = [ids[k] for k in order], [xs[k] for k in order], [vs[k] for k in order]
        self._hw_ids, self._hw_x, self._hw_v = ids, xs, vs
        self._ego_x, self._ego_v = ego_x, ego_v
        self._steps += 1
        return finished_by_sumo

    # ------------------------------------------------------------------ the stages per lane
    def _cars_enter_by_lane(
        self, speeds: list[float], shifts: dict[int, float] | None
    ) -> tuple[list[str], list[tuple[str, float, float, int]], list[str]]:
        """:meth:`_cars_enter` with the cars' lanes: a car before the road start enters on its
        lane, and every fed lane has its own inflow, due once that lane's rearmost car is the
        lane's fresh gap away (lanes from the rightmost; their draws in that order). Returns
        (entered ids, cars still upstream (id, x, v, lane), the inflow's ids)."""
        xs, vs, ids, lanes = self._hw_x, self._hw_v, self._hw_ids, self._hw_lane
        n_cars = len(ids)
        entered: list[str] = []
        upstream: list[tuple[str, float, float, int]] = []
        if self._n_upstream:
            highway_type = self.vehicle_types.highway_type
            backend, sumo = self._backend, self._drivers.sumo_driven
            dt = self._dt
            for k in range(n_cars - self._n_upstream, n_cars):
                v_new = speeds[k + 1]
                x_next = xs[k] + 0.5 * (vs[k] + v_new) * dt + (shifts or {}).get(k, 0.0)
                if x_next >= 0.0:
                    commanded = ids[k] not in sumo
                    backend.add(
                        ids[k],
                        highway_type,
                        "highway",
                        x_next,
                        v_new,
                        self._episode,
                        commanded,
                        lanes[k],
                    )
                    entered.append(ids[k])
                else:
                    upstream.append((ids[k], x_next, v_new, lanes[k]))
        entering: list[str] = []
        if self._inflow and not self._read_lanes:  # one lane: its rearmost car is the last one
            gap = self._entry_gaps[0]
            if not xs:
                due = True
            elif self._inflow_after_move:
                rear_next = xs[-1] + 0.5 * (vs[-1] + speeds[-1]) * self._dt
                due = rear_next + (shifts or {}).get(n_cars - 1, 0.0) > gap
            else:
                due = xs[-1] >= gap
            if due:
                entering.append(self._add_entering_car(0))
        elif self._inflow:
            for lane, gap in enumerate(self._entry_gaps):
                # this lane's rearmost car
                rear = next((k for k in range(n_cars - 1, -1, -1) if lanes[k] == lane), -1)
                if rear < 0:
                    due = True
                elif self._inflow_after_move:
                    rear_next = xs[rear] + 0.5 * (vs[rear] + speeds[rear + 1]) * self._dt
                    due = rear_next + (shifts or {}).get(rear, 0.0) > gap
                else:
                    due = xs[rear] >= gap
                if due:
                    entering.append(self._add_entering_car(lane))
        return entered, upstream, entering

    def _read_state_by_lane(
        self,
        ego: EgoMove,
        in_sumo: list[str],
        arrived: tuple[str, ...],
        entered: list[str],
        upstream: list[tuple[str, float, float, int]],
        entering: list[str],
    ) -> bool:
        """:meth:`_read_state` with every car's lane as SUMO has it (one lane read per car, on a
        highway of several lanes), highway cars front-first over all lanes."""
        ids = in_sumo
        finished_by_sumo = False
        if arrived:
            finished_by_sumo = EGO_ID in arrived
            ids = [vid for vid in ids if vid not in arrived]
            self._drivers.left(arrived)
        ids += entered
        if entering:
            ids += entering
        read_lanes = self._read_lanes
        if read_lanes:
            xs, vs, lanes = self._backend.read_lanes(ids)
        else:  # one lane: every car's is 0
            xs, vs = self._backend.read(ids)
        if finished_by_sumo:  # SUMO removed the ego past the road end: its state is the command's
            ego_x, ego_v = ego[2], ego[3]
        else:
            ego_x, ego_v = xs[0], vs[0]
            del ids[0], xs[0], vs[0]
            if read_lanes:
                del lanes[0]
        for vid, x, v, lane in upstream:
            ids.append(vid)
            xs.append(x)
            vs.append(v)
            if read_lanes:
                lanes.append(lane)
        self._n_upstream = len(upstream)
        if xs != sorted(xs, reverse=True):  # cars side by side on two lanes, or overlapping
            order = sorted(range(len(xs)), key=xs.__getitem__, reverse=True)
            ids, xs, vs = [ids[k] for k in order], [xs[k] for k in order], [vs[k] for k in order]
            if read_lanes:
                lanes = [lanes[k] for k in order]
        if not read_lanes:
            lanes = [0] * len(xs)
        self._hw_ids, self._hw_x, self._hw_v, self._hw_lane = ids, xs, vs, lanes
        self._ego_x, self._ego_v = ego_x, ego_v
        self._steps += 1
        return finished_by_sumo

    def _observe_by_lane(self) -> tuple[np.ndarray, float, bool]:
        """:meth:`_observe` from the cars of each lane: the ego's own lane (on the highway its
        rightmost lane) for front and rear, the lane to its left (for a ramp ego the highway's
        rightmost lane) for front-left and rear-left; the env's collision rule on the ego's
        lane alone."""
        d_max = self._d_max
        x, v, on_ramp = self._ego_x, self._ego_v, self._ego_on_ramp
        xs, vs = self._hw_x, self._hw_v
        len_hw, len_ego = self._len_hw, self._len_ego
        empty = (v, d_max)
        if self._read_lanes:
            lanes = self._hw_lane
            rightmost = [k for k, lane in enumerate(lanes) if lane == 0]
            a, b, overlap = neighbours_front_first(x, [xs[k] for k in rightmost], len_hw, len_ego)
            ahead = rightmost[a] if a >= 0 else -1
            behind = rightmost[b] if b >= 0 else -1
        else:  # one lane: all of them
            ahead, behind, overlap = neighbours_front_first(x, xs, len_hw, len_ego)
        self._ahead = ahead  # for info["front_gap_m"]
        ahead_slot = empty if ahead < 0 else slot(xs[ahead] - len_hw - x, vs[ahead], v, d_max)
        behind_slot = empty if behind < 0 else slot(x - len_ego - xs[behind], vs[behind], v, d_max)
        if on_ramp:
            front = slot(self._ramp_end - x, 0.0, v, d_max)
            slots = (front, empty, ahead_slot, behind_slot)
            overlap = False
        else:
            front = ahead_slot
            left_slots = (empty, empty)
            if self._read_lanes:
                left = [k for k, lane in enumerate(self._hw_lane) if lane == 1]
                a, b, _ = neighbours_front_first(x, [xs[k] for k in left], len_hw, len_ego)
                left_slots = (
                    empty if a < 0 else slot(xs[left[a]] - len_hw - x, vs[left[a]], v, d_max),
                    empty if b < 0 else slot(x - len_ego - xs[left[b]], vs[left[b]], v, d_max),
                )
            slots = (front, behind_slot, *left_slots)
        if self._raw_obs:
            return raw(v, on_ramp, self._merge_rule.past(x), slots, d_max), front[1], overlap
        values = self._normalise(v, on_ramp, on_ramp and self._merge_rule.past(x), *slots)
        return np.array(values, np.float32), front[1], overlap

    def _outcome(
        self, finished_by_sumo: bool
    ) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Episode end and reward from the state at t + dt. A collision is the env's rule (the
        ego overlaps a car on its lane, or reaches the ramp end unmerged) or SUMO's own
        collision detection of the ego, whichever fires: ``info["collision_source"]``."""
        on_ramp, ego_x, ego_v = self._ego_on_ramp, self._ego_x, self._ego_v  # after any merge
        obs, front_gap, overlap = self._observe()
        by_env = overlap or (on_ramp and ego_x >= self._ramp_end - RAMP_END_TOLERANCE_M)
        by_sumo = self._sumo_detects_collisions and self._backend.collided(EGO_ID)
        collision = by_env or by_sumo
        source = (
            None if not collision else "both" if by_env and by_sumo else "env" if by_env else "sumo"
        )
        finished = not collision and (finished_by_sumo or ego_x >= self._road_end)
        terminated = collision or finished
        truncated = not terminated and self._steps >= self._max_steps
        terms, reward = self._reward(collision, front_gap, ego_v, on_ramp)
        if terminated or truncated:
            self._live = False
        return obs, reward, terminated, truncated, self._info(collision, finished, terms, source)

    @staticmethod
    def _on_lane(x_m: float, end_m: float) -> float:
        """``x_m`` kept on a lane [0, end_m] for SUMO's moveTo (a move past the end is one past
        it anyway: the step then carries the car beyond)."""
        return min(max(x_m, 0.0), end_m)

    def _demand_seed(self) -> int:
        """SUMO's seed for this episode of a route file's demand: the env's first draw of the
        episode, so that the episode (SUMO's departures, departPos "random", probability flows,
        its drivers' dawdling) is a function of the reset's seed alone, whatever ran before."""
        return int(self.np_random.integers(SUMO_SEED_LIMIT))

    def _departed(self, ego_expected: bool = False) -> list[str]:
        """The demand's cars SUMO inserted in the last step, each given its driver
        (``sumo_driver_fraction``): the env commands the Algorithm 1 ones from now on."""
        departed = list(self._backend.departed())
        if ego_expected:
            if EGO_ID not in departed:
                raise RuntimeError(
                    f"SUMO did not insert the ego at the episode start (its insertion checks "
                    f"refused it beside the demand of {self._demand})"
                )
            departed.remove(EGO_ID)
        drivers, backend = self._drivers, self._backend
        for vid in departed:
            if not drivers.assign(vid):
                backend.command(vid)
        return departed

    def _add_entering_car(self, lane: int = 0) -> str:
        """Queue the inflow's next car at 0 m of highway lane ``lane``; it enters in the coming
        SUMO step."""
        vid = f"{HIGHWAY_PREFIX}{self._next_car}"
        self._next_car += 1
        speed = self._traffic.entry_speed(self.np_random, self._v_min, self._v_max)
        commanded = not self._drivers.assign(vid)
        highway_type = self.vehicle_types.highway_type
        self._backend.add(vid, highway_type, "highway", 0.0, speed, self._episode, commanded, lane)
        if self._per_lane:
            self._entry_gaps[lane] = self._traffic.entry_gap(self.np_random)
        else:
            self._entry_gap_m = self._traffic.entry_gap(self.np_random)
        return vid

    def render(self) -> np.ndarray | None:
        """The current frame with ``render_mode="rgb_array"`` (the road alone before the first
        reset); None otherwise (``"human"``: sumo-gui shows the run itself)."""
        if self.render_mode != "rgb_array":
            return None
        if self._background is None:
            self._background = self._picture.background()
        if self._episode < 0:
            return self._background.copy()
        cars = self._hw_x
        if self._read_lanes:  # the picture has one highway lane: the ego's
            cars = [x for x, lane in zip(cars, self._hw_lane, strict=True) if lane == 0]
        return self._picture.frame(self._background, self._ego_x, self._ego_on_ramp, cars)

    def close(self) -> None:
        """End the SUMO simulation (completes the FCD file). Safe to call twice; without it, SUMO
        is closed when the env is garbage-collected or the interpreter exits."""
        self._live = False
        self._backend.close()

    # ------------------------------------------------------------------ helpers
    @staticmethod
    def _initial_state_option(options: dict[str, Any] | None) -> InitialState | None:
        if not options:
            return None
        unknown = sorted(set(options) - {"initial_state"})
        if unknown:
            raise ValueError(
                f"unknown reset option(s) {unknown}: the only option is 'initial_state'"
            )
        initial = options["initial_state"]
        if not isinstance(initial, InitialState):
            raise ValueError(
                f"reset option 'initial_state' must be a sumo_merge.InitialState, got {type(initial).__name__}"
            )
        return initial

    def _action_values(self, action: Any) -> tuple[float, float]:
        if type(action) is not np.ndarray or action.shape != (2,):
            try:
                action = np.asarray(action, dtype=np.float64)
            except (TypeError, ValueError) as exc:
                raise ValueError(f"action must be 2 numbers [a, l_p], got {action!r}") from exc
            if action.shape != (2,):
                raise ValueError(
                    f"action must have shape (2,) = [a, l_p], got shape {action.shape}"
                )
        accel, lane_p = action.tolist()
        if not (-_INF < accel < _INF and -_INF < lane_p < _INF):  # NaN fails too
            raise ValueError(f"action must be finite, got {action!r}")
        lo, hi = LANE_CHANGE_PROB_RANGE
        # min(max(value, low), high), without the calls
        lane_p = lo if lane_p < lo else hi if lane_p > hi else lane_p
        return accel, lane_p

    def _observe(self) -> tuple[np.ndarray, float, bool]:
        """The ego's observation, its raw front gap (capped at d_max) and whether it overlaps."""
        d_max = self._d_max
        x, v, on_ramp = self._ego_x, self._ego_v, self._ego_on_ramp
        xs, vs = self._hw_x, self._hw_v
        len_hw, len_ego = self._len_hw, self._len_ego
        ahead, behind, overlap = neighbours(x, xs, len_hw, len_ego)
        self._ahead = ahead  # for info["front_gap_m"]
        ahead_slot = (v, d_max) if ahead < 0 else slot(xs[ahead] - len_hw - x, vs[ahead], v, d_max)
        behind_slot = (
            (v, d_max) if behind < 0 else slot(x - len_ego - xs[behind], vs[behind], v, d_max)
        )
        if on_ramp:
            # The ramp end is a zero-speed vehicle ahead; nobody else drives on the ramp, and a
            # highway car beside the ego is no collision.
            front = slot(self._ramp_end - x, 0.0, v, d_max)
            slots = (front, (v, d_max), ahead_slot, behind_slot)
            overlap = False
        else:
            front = ahead_slot
            slots = (front, behind_slot, (v, d_max), (v, d_max))
        if self._raw_obs:
            return raw(v, on_ramp, self._merge_rule.past(x), slots, d_max), front[1], overlap
        values = self._normalise(v, on_ramp, on_ramp and self._merge_rule.past(x), *slots)
        return np.array(values, np.float32), front[1], overlap

    def _info(
        self,
        collision: bool,
        finished: bool,
        terms: dict[str, float],
        collision_source: CollisionSource | None,
    ) -> dict[str, Any]:
        # front_gap_m, read from the state only: the observation's front car (the nearest one
        # at or past the ego's front, found by _observe), at any distance.
        front_gap = math.inf
        if not self._ego_on_ramp and self._ahead >= 0:
            front_gap = self._hw_x[self._ahead] - self._len_hw - self._ego_x
        return {
            "ego_x_m": self._ego_x,
            "ego_speed_mps": self._ego_v,
            "ego_lane": "ramp" if self._ego_on_ramp else "highway",
            "merged": not self._ego_on_ramp,
            "collision": collision,
            "collision_source": collision_source,
            "finished": finished,
            "sim_time_s": self._steps * self._dt,
            "reward_terms": terms,
            "front_gap_m": front_gap,
        }
