"""SumoMergeEnv: the paper's highway on-ramp merge as a Gymnasium environment on libsumo."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np

from .config import NGSIM_MEAN_SPEED_MPS, ScenarioConfig
from .driver_model import UniformStream, make_acceleration_sampler, make_algorithm1
from .names import EGO_ID, HIGHWAY_PREFIX, LANE_ROLES, LaneRole
from .network import RoadGeometry, load_geometry, load_vehicle_types
from .observation import OBSERVATION_SIZE, ObservationScale, neighbours, normalise, slot
from .reward import reward_terms, total_reward
from .sumo_backend import SumoBackend
from .traffic import traffic_layout
from .validation import check_choice, check_number, check_real

LANE_CHANGE_PROB_RANGE = (-0.1, 1.1)
"""Range of the ego's lane-change probability action l_p."""
RAMP_END_TOLERANCE_M = 1e-9
"""SUMO stops a car at the dead end of the ramp exactly at the ramp end; this absorbs rounding."""
EGO_START_X_M = 0.0
"""Where the ego starts an episode of the preset (front bumper, m from the road start)."""
EGO_START_LANE: LaneRole = "ramp"
"""The lane the ego starts an episode of the preset on."""


@dataclass(frozen=True)
class InitialState:
    """A hand-built start: ``env.reset(options={"initial_state": InitialState(...)})``.

    Replaces the preset's random draws for one episode (the dense inflow still runs). Positions
    are front bumpers in metres from the road start; values off the road or speeds outside
    [v_min, v_max] raise ``ValueError`` (nothing is clipped).
    """

    ego_x_m: float = EGO_START_X_M
    ego_speed_mps: float = NGSIM_MEAN_SPEED_MPS
    ego_lane: LaneRole = EGO_START_LANE
    highway: tuple[tuple[float, float], ...] = ()
    """(x_m, speed_mps) of each highway car."""

    def check(self, geometry: RoadGeometry, v_min: float, v_max: float) -> None:
        """Raise ``ValueError`` naming the field if the state does not fit the road."""
        check_choice(self, "ego_lane", LANE_ROLES)
        end = geometry.ramp_end_m if self.ego_lane == "ramp" else geometry.road_length_m
        check_real(self, "ego_x_m", 0.0, end, high_open=True)
        check_real(self, "ego_speed_mps", v_min, v_max)
        for i, car in enumerate(self.highway):
            if len(car) != 2:
                raise ValueError(f"InitialState.highway[{i}] = {car!r}: expected (x_m, speed_mps)")
            x_m, speed_mps = car
            label = f"InitialState.highway[{i}]"
            check_number(f"{label} x_m", x_m, 0.0, geometry.road_length_m, high_open=True)
            check_number(f"{label} speed_mps", speed_mps, v_min, v_max)


class SumoMergeEnv(gym.Env[np.ndarray, np.ndarray]):
    """Highway on-ramp merge (Gurses et al.) simulated by SUMO through libsumo.

    ## Description
    A straight road along the x axis: one highway lane and an on-ramp to its right that ends at
    ``ramp_end_m``; merging is legal from ``merge_start_m``; the highway ends at
    ``road_length_m``. All three come from the SUMO network (default 65 / 213 / 263 m). The ego
    starts on the ramp at 0 m; highway cars are driven by the paper's Algorithm 1 through SUMO
    speed commands and never change lanes (they see the ego as their leader once it has merged in
    front of them). SUMO vehicle ids: ``ego`` and ``hw.<n>``.

    ## Action Space
    ``Box([-a_max, -0.1], [a_max, 1.1], (2,), float32)``: acceleration a (m/s^2, a_max = 4.5) and
    lane-change probability l_p. Values outside the box are clipped to it; NaN, inf or a shape
    other than (2,) raise ``ValueError``. On the ramp at x >= merge start: l_p >= 1 merges,
    0 < l_p < 1 merges with probability l_p, l_p <= 0 stays; elsewhere l_p is ignored. The new
    speed is v + a dt clipped to [v_min, v_max]; the position advances by v dt + a' dt^2 / 2 with
    the effective (clipped) acceleration a'.

    ## Observation Space
    ``Box(low, high, (12,), float32)``, entries as in :mod:`sumo_merge.observation`:

    ===  ====================  ======================================
    0    speed                 (v - v_min) / (v_max - v_min)
    1,2  on_highway, on_ramp   one-hot lane
    3    merge_legal           on the ramp and x >= merge start
    4,5  front                 relative speed / (v_max - v_min), gap / d_max
    6,7  rear                  same
    8,9  front-left            same (highway car ahead, ramp only)
    10,11 rear-left            same (highway car behind, ramp only)
    ===  ====================  ======================================

    ## Rewards
    r = c w_c + h w_h + m w_m + nm w_nm (:mod:`sumo_merge.reward`); the unweighted terms are in
    ``info["reward_terms"]`` every step.

    ## Starting State
    Ego on the ramp at 0 m with speed N(9.01, 1); highway traffic from the preset ("paper": n cars
    at 50 (i-1) + N(23.28, 1) m with speeds N(9.01, 1); "dense": the authors' code). All speeds are
    clipped to [v_min, v_max].

    ## Episode End
    Terminated on a collision (the ego overlaps a car on its lane, a merge into an occupied spot
    included) or when the ego reaches the ramp end unmerged (c = -1), or when the ego's front
    passes the road end (finished). Truncated after ``max_episode_s`` of simulated time.

    ## Arguments
    ``gymnasium.make("SumoMerge-v0", config=ScenarioConfig(...))`` or ``SumoMergeEnv(config)``.
    The network and vehicle types are read and checked in ``__init__``; SUMO starts at the first
    ``reset``. One live libsumo env per process (libsumo's limit; ``sumo_interface="traci"`` runs
    SUMO over a socket instead, e.g. with ``gui=True``); ``close()`` is safe to call twice.

    ## Info
    ``ego_x_m``, ``ego_speed_mps``, ``ego_lane`` ("ramp" | "highway"), ``merged``, ``collision``,
    ``finished``, ``sim_time_s`` (since the episode start), ``reward_terms``. The running episode
    number (also in the FCD file) is :attr:`episode`.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": []}

    def __init__(self, config: ScenarioConfig | None = None) -> None:
        self.config = config = config if config is not None else ScenarioConfig()
        if not isinstance(config, ScenarioConfig):
            raise TypeError(f"config must be a ScenarioConfig, got {type(config).__name__}")
        self.geometry = load_geometry(config.net_file, config.edges)
        self.vehicle_types = load_vehicle_types(config.vtype_file)
        p = config.driver
        self.scale = ObservationScale(config.min_speed_mps, p.max_speed_mps, p.observation_range_m)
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
            interface=config.sumo_interface,
            gui=config.gui,
        )
        self._traffic = traffic_layout(config)
        # Constants of the hot loop, looked up once.
        self._driver = p
        self._decide = make_algorithm1(p)
        self._accelerate = make_acceleration_sampler(p)
        self._weights = config.reward
        self._dt = config.dt_s
        self._v_min, self._v_max = config.min_speed_mps, p.max_speed_mps
        self._d_max = p.observation_range_m
        self._a_max = p.max_accel_mps2
        self._len_hw = self.vehicle_types.highway_length_m
        self._len_ego = self.vehicle_types.ego_length_m
        self._merge_start = self.geometry.merge_start_m
        self._ramp_end = self.geometry.ramp_end_m
        self._road_end = self.geometry.road_length_m
        self._max_steps = config.max_episode_steps
        self._inflow = self._traffic.has_inflow
        self._episode = -1
        self._live = False
        self._uniform: UniformStream | None = None
        # Vehicle state, highway cars front-first.
        self._hw_ids: list[str] = []
        self._hw_x: list[float] = []
        self._hw_v: list[float] = []
        self._ego_x = 0.0
        self._ego_v = 0.0
        self._ego_on_ramp = True
        self._steps = 0
        self._next_car = 0
        self._entry_gap_m = math.inf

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
    def episode(self) -> int:
        """0-based number of the current episode since the env was built (-1 before reset)."""
        return self._episode

    @property
    def fcd_path(self) -> Path | None:
        return self._backend.fcd_path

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
        if not backend.running:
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
            cars = [(float(x), float(v)) for x, v in initial.highway]
        else:
            ego_x, ego_role = EGO_START_X_M, EGO_START_LANE
            ego_v, cars = self._traffic.initial_vehicles(rng, self.road_length_m, v_min, v_max)
        self._entry_gap_m = self._traffic.entry_gap(rng)
        cars.sort(key=lambda c: -c[0])  # front-first
        types = self.vehicle_types
        backend.add(EGO_ID, types.ego_type, ego_role, ego_x, ego_v, self._episode)
        self._hw_ids = [f"{HIGHWAY_PREFIX}{i}" for i in range(len(cars))]
        self._next_car = len(cars)
        for vid, (x, v) in zip(self._hw_ids, cars, strict=True):
            backend.add(vid, types.highway_type, "highway", x, v, self._episode)
        backend.step((), ())  # inserts everybody at their exact position and speed
        (self._ego_x,), (self._ego_v,) = backend.read((EGO_ID,))
        self._hw_x, self._hw_v = backend.read(self._hw_ids)
        self._ego_on_ramp = ego_role == "ramp"
        self._steps = 0
        self._live = True
        obs, front_gap, _ = self._observe()
        terms = reward_terms(
            False, front_gap, self._ego_v, self._ego_on_ramp, cfg.driver, cfg.reward
        )
        return obs, self._info(False, False, terms)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if not self._live:
            raise RuntimeError("SumoMergeEnv.step called before reset() or after the episode ended")
        accel, lane_p = self._action_values(action)
        p = self._driver
        dt, v_min, v_max = self._dt, self._v_min, self._v_max
        uniform = self._uniform.draw
        backend = self._backend

        # The ego's decision, from its state at t.
        ex, ev = self._ego_x, self._ego_v
        on_ramp = self._ego_on_ramp
        merge = False
        if on_ramp and ex >= self._merge_start:
            if lane_p >= 1.0:
                merge = True
            elif lane_p > 0.0:
                merge = uniform() < lane_p
        ev_new = min(max(ev + accel * dt, v_min), v_max)

        # Algorithm 1 for every highway car, front-first, from the state at t. A car's leader is
        # the car before it, or the ego if the ego is on the highway between the two.
        ids, xs, vs = self._hw_ids, self._hw_x, self._hw_v
        d_max, len_hw = self._d_max, self._len_hw
        ego_pending = not on_ramp
        lead_x = lead_v = lead_len = math.nan
        has_lead = False
        decide, accelerate = self._decide, self._accelerate
        speeds = [ev_new]
        for k in range(len(ids)):
            x = xs[k]
            v = vs[k]
            if ego_pending and ex >= x:
                lead_x, lead_v, lead_len, has_lead = ex, ev, self._len_ego, True
                ego_pending = False
            gap = lead_x - lead_len - x
            if has_lead and gap < d_max:
                rel = lead_v - v
            else:
                gap, rel = d_max, v
            a = accelerate(decide(v, gap, rel), uniform())
            speeds.append(min(max(v + a * dt, v_min), v_max))
            lead_x, lead_v, lead_len, has_lead = x, v, len_hw, True

        # Inflow: a car enters at 0 m once the rearmost one is a fresh gap away.
        entering = None
        if self._inflow and (not xs or xs[-1] >= self._entry_gap_m):
            entering = self._add_entering_car()

        # One SUMO step.
        if merge:
            backend.merge(EGO_ID, ex)
            self._ego_on_ramp = on_ramp = False
        ids = [EGO_ID, *ids]
        arrived = backend.step(ids, speeds)
        finished_by_sumo = False
        if arrived:
            finished_by_sumo = EGO_ID in arrived
            ids = [vid for vid in ids if vid not in arrived]
        if entering is not None:
            ids.append(entering)
        xs, vs = backend.read(ids)
        if finished_by_sumo:  # SUMO removed the ego past the road end: its state is the command's
            ego_x, ego_v = ex + 0.5 * (ev + ev_new) * dt, ev_new
        else:
            ego_x, ego_v = xs[0], vs[0]
            del ids[0], xs[0], vs[0]
        if xs != sorted(xs, reverse=True):  # only after cars overlapped on the highway
            order = sorted(range(len(xs)), key=xs.__getitem__, reverse=True)
            ids, xs, vs = [ids[k] for k in order], [xs[k] for k in order], [vs[k] for k in order]
        self._hw_ids, self._hw_x, self._hw_v = ids, xs, vs
        self._ego_x, self._ego_v = ego_x, ego_v
        self._steps += 1

        # Episode end and reward, from the state at t + dt.
        obs, front_gap, overlap = self._observe()
        collision = overlap or (on_ramp and ego_x >= self._ramp_end - RAMP_END_TOLERANCE_M)
        finished = not collision and (finished_by_sumo or ego_x >= self._road_end)
        terminated = collision or finished
        truncated = not terminated and self._steps >= self._max_steps
        weights = self._weights
        terms = reward_terms(collision, front_gap, ego_v, on_ramp, p, weights)
        reward = total_reward(terms, weights)
        if terminated or truncated:
            self._live = False
        return obs, reward, terminated, truncated, self._info(collision, finished, terms)

    def _add_entering_car(self) -> str:
        """Queue the inflow's next car at 0 m; it enters in the coming SUMO step."""
        vid = f"{HIGHWAY_PREFIX}{self._next_car}"
        self._next_car += 1
        speed = self._traffic.entry_speed(self.np_random, self._v_min, self._v_max)
        self._backend.add(
            vid, self.vehicle_types.highway_type, "highway", 0.0, speed, self._episode
        )
        self._entry_gap_m = self._traffic.entry_gap(self.np_random)
        return vid

    def close(self) -> None:
        """End the SUMO simulation (writes the FCD file). Safe to call twice."""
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
        if not (math.isfinite(accel) and math.isfinite(lane_p)):
            raise ValueError(f"action must be finite, got {action!r}")
        a_max = self._a_max
        lo, hi = LANE_CHANGE_PROB_RANGE
        return min(max(accel, -a_max), a_max), min(max(lane_p, lo), hi)

    def _observe(self) -> tuple[np.ndarray, float, bool]:
        """The ego's observation, its raw front gap (capped at d_max) and whether it overlaps."""
        d_max = self._d_max
        x, v, on_ramp = self._ego_x, self._ego_v, self._ego_on_ramp
        xs, vs = self._hw_x, self._hw_v
        len_hw, len_ego = self._len_hw, self._len_ego
        ahead, behind, overlap = neighbours(x, xs, len_hw, len_ego)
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
        values = normalise(v, on_ramp, on_ramp and x >= self._merge_start, slots, self.scale)
        return np.array(values, dtype=np.float32), front[1], overlap

    def _info(self, collision: bool, finished: bool, terms: dict[str, float]) -> dict[str, Any]:
        return {
            "ego_x_m": self._ego_x,
            "ego_speed_mps": self._ego_v,
            "ego_lane": "ramp" if self._ego_on_ramp else "highway",
            "merged": not self._ego_on_ramp,
            "collision": collision,
            "finished": finished,
            "sim_time_s": self._steps * self._dt,
            "reward_terms": terms,
        }
