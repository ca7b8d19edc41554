"""Speed of SumoMerge-v0 against a bare libsumo loop on the same network, in one process.

    python scripts/bench_env.py [--steps 20000] [--rounds 3] [--resets 20000]
        [--sumo-drivers-only | --library-only]

Prints JSON: env steps/s with random actions (paper and dense presets and the authors' scenario
profile, the env itself and through ``gymnasium.make``), steps/s of a bare libsumo loop (per-car getPosition/getSpeed + setSpeed, no
Python logic, the same vehicles, re-inserted as often as the env resets), their ratio, the same
loop and ratio with libsumo's C functions called directly (as the env does), that loop reading
through subscriptions instead of getters (and its speed relative to the getters), reset time
and RSS growth over ``--resets`` resets. Rounds alternate bare loop and env; the median is kept.

``sumo_drivers``: the scenario profile "paper-sumo-drivers" (every highway car driven by SUMO's
Krauss) beside a bare libsumo loop of the same network, vehicle types and traffic (the ego
commanded, the "dense" layout's cars at their mean gaps left to SUMO, the same inflow rule, SUMO's
collision detection on, every car read every step, re-inserted as often as the env resets), with
Python wrappers and with libsumo's C functions; the target is env >= 0.6 of the loop.
``--sumo-drivers-only`` runs that part alone.

``library``: every scenario profile (the paper, the authors' and each library scenario) beside a
bare libsumo loop of its own network and traffic (libsumo's C functions; the cars commanded as
Algorithm 1's are, or left to SUMO as its drivers are); ``--library-only`` runs that part alone.

``breakdown_us_per_step``: for each of those scenarios, where an env step's time goes: SUMO's
simulation step, its getters and its ``setSpeed`` calls (each timed around the call), and the
rest (the env's Python: Algorithm 1, observation, reward, info), in one run; and the speed the env would have if that Python cost nothing, the bound that SUMO's own calls
set. Of the rounds, the one with the median SUMO share is printed whole.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import statistics
import sys
import time
from typing import Any

import gymnasium as gym
import libsumo
import numpy as np
import psutil

import sumo_merge
from sumo_merge import EGO_ID, HIGHWAY_PREFIX, ScenarioConfig, SumoMergeEnv
from sumo_merge.config import scenario_profile_names
from sumo_merge.names import EGO_TYPE, HIGHWAY_TYPE
from sumo_merge.network import load_geometry
from sumo_merge.sumo_backend import sumo_options
from sumo_merge.traffic import DENSE, PAPER

SUMO_DRIVERS_PROFILE = "paper-sumo-drivers"
"""The scenario profile of the SUMO-drivers comparison."""

TARGETS = {
    "env_paper_steps_per_s_min": 30_000,
    "ratio_env_paper_to_bare_min": 0.6,
    "ratio_env_sumo_drivers_to_bare_min": 0.6,
    "reset_ms_max": 0.5,
    "rss_growth_mb_max": 1.0,
}


def bare_loop(
    steps: int, episode_steps: int, seed: int, direct: bool = False, subscribed: bool = False
) -> float:
    """Steps/s of libsumo alone: the ego and the paper preset's highway cars, per-car getters +
    setSpeed. ``direct``: call libsumo's C functions, not its Python wrappers (as the env does).
    ``subscribed`` (with ``direct``): read position and speed through a subscription per car,
    one ``getAllSubscriptionResults`` per step, instead of two getters per car (a lever for the
    env's reads, measured against the getters)."""
    cfg = ScenarioConfig()
    geometry = load_geometry(cfg.net_file)
    cmd = ["sumo", "-n", str(cfg.net_file), "-a", str(cfg.vtype_file)]
    libsumo.start(cmd + sumo_options(cfg.dt_s, seed))
    v = libsumo.vehicle
    routes = {}
    for edge in (geometry.edges.approach, geometry.edges.merge, geometry.edges.exit):
        routes[edge] = f"route_from_{edge}"
        libsumo.route.add(routes[edge], list(geometry.route_from(edge)))
    # The ego at 0 m on the ramp and the cars at the mean positions of the paper preset.
    n_cars = cfg.n_highway_cars
    ids = [EGO_ID] + [f"{HIGHWAY_PREFIX}{i}" for i in range(n_cars)]
    places = [("ramp", 0.0)] + [
        ("highway", PAPER.headway_mean_m + PAPER.spacing_m * i) for i in range(n_cars)
    ]
    starts = []
    for role, x in places:
        seg = geometry.segment(role, x)
        starts.append((routes[seg.edge_id], str(seg.lane_index), x - seg.start_m))

    present: list[str] = []

    def insert() -> None:
        for vid in present:
            v.remove(vid)
        for vid, (route, lane, pos) in zip(ids, starts, strict=True):
            v.add(
                vid,
                route,
                typeID=EGO_TYPE if vid == EGO_ID else HIGHWAY_TYPE,
                depart="now",
                departLane=lane,
                departPos=str(pos),
                departSpeed="9.0",
            )
            v.setSpeedMode(vid, 0)
            v.setLaneChangeMode(vid, 0)
            if subscribed:
                v.subscribe(vid, (libsumo.constants.VAR_POSITION, libsumo.constants.VAR_SPEED))
        present[:] = ids
        libsumo.simulationStep()

    get_position, get_speed, set_speed = v.getPosition, v.getSpeed, v.setSpeed
    step = libsumo.simulationStep
    arrived_number, arrived_ids = (
        libsumo.simulation.getArrivedNumber,
        libsumo.simulation.getArrivedIDList,
    )
    if direct:
        c = libsumo._libsumo
        get_position, get_speed, set_speed = (
            c.vehicle_getPosition,
            c.vehicle_getSpeed,
            c.vehicle_setSpeed,
        )
        step = c.simulation_step
        arrived_number, arrived_ids = c.simulation_getArrivedNumber, c.simulation_getArrivedIDList
    position, speed = libsumo.constants.VAR_POSITION, libsumo.constants.VAR_SPEED
    get_all = libsumo._libsumo.vehicle_getAllSubscriptionResults
    insert()
    t0 = time.perf_counter()
    for k in range(steps):
        if k % episode_steps == episode_steps - 1:
            insert()
        if subscribed:
            state = get_all()
            for vid in present:
                read = state[vid]
                read[position]
                set_speed(vid, read[speed])
        else:
            for vid in present:
                get_position(vid)
                set_speed(vid, get_speed(vid))
        step()
        if arrived_number():  # cars that left the road (as the env must track them too)
            gone = arrived_ids()
            present[:] = [vid for vid in present if vid not in gone]
    elapsed = time.perf_counter() - t0
    libsumo.close()
    return steps / elapsed


def sumo_drivers_bare_loop(
    steps: int, episode_steps: int, seed: int, direct: bool = False
) -> float:
    """:func:`library_bare_loop` of the "paper-sumo-drivers" scenario: its network, vehicle
    types and SUMO options (collision detection on); the ego on the ramp commanded; highway cars
    at the "dense" preset's mean gap left to SUMO's Krauss, fed by the preset's inflow rule.
    ``direct``: libsumo's C functions, not its Python wrappers."""
    return library_bare_loop(SUMO_DRIVERS_PROFILE, steps, episode_steps, seed, direct=direct)


def sumo_drivers_comparison(steps: int, rounds: int, seed: int) -> dict[str, Any]:
    """The env on "paper-sumo-drivers" beside :func:`sumo_drivers_bare_loop`, alternating, in
    rounds; medians of steps/s and of the per-round ratios."""
    env_sps, bare, bare_c, ep_len = [], [], [], []
    for r in range(rounds):
        env = SumoMergeEnv(ScenarioConfig.from_profile(SUMO_DRIVERS_PROFILE))
        sps, mean_len = env_loop(env, steps, seed + r)
        env.close()
        env_sps.append(sps)
        ep_len.append(mean_len)
        episode_steps = max(2, round(mean_len))
        bare.append(sumo_drivers_bare_loop(steps, episode_steps, seed + r))
        bare_c.append(sumo_drivers_bare_loop(steps, episode_steps, seed + r, direct=True))
    med = statistics.median
    return {
        "profile": SUMO_DRIVERS_PROFILE,
        "env_steps_per_s": med(env_sps),
        "bare_libsumo_steps_per_s": med(bare),
        "ratio_env_to_bare": med(e / b for e, b in zip(env_sps, bare, strict=True)),
        "bare_libsumo_c_calls_steps_per_s": med(bare_c),
        "ratio_env_to_bare_c_calls": med(e / b for e, b in zip(env_sps, bare_c, strict=True)),
        "mean_episode_steps": med(ep_len),
    }


def library_bare_loop(
    name: str, steps: int, episode_steps: int, seed: int, direct: bool = True
) -> float:
    """Steps/s of libsumo alone on library scenario ``name``: its network (routes from every
    highway and ramp edge, however the net is drawn), vehicle types and SUMO options; the ego on
    the ramp at 0 m commanded by setSpeed; the highway cars at the mean positions of the
    scenario's traffic (the "paper" preset's places, else cars a "dense" mean gap apart from the
    road end back to 0 m, fed at 0 m by that gap; a scenario's route file: its demand, inserted by
    SUMO, in a SUMO restarted every episode as the env's), on the rightmost lane or, with
    ``traffic_lanes = "all"``, on every highway lane (each lane fed by its own rearmost car),
    commanded by setSpeed of their own speed when Algorithm 1 drives them, left to SUMO when
    SUMO's drivers do (``sumo_driver_fraction`` 1). Per step: every car's position and speed
    read (and its lane, where SUMO's drivers may change lanes on a multi-lane highway), the
    commands, one SUMO step, the arrivals (and, with SUMO drivers, the collision count) read, as
    the env does; re-inserted every ``episode_steps``. ``direct``: libsumo's C functions, as the
    env calls them, else its Python wrappers."""
    cfg = ScenarioConfig.from_profile(name)
    geometry = load_geometry(cfg.net_file, cfg.edges)
    sumo_cars = cfg.sumo_driver_fraction >= 1.0
    demand = cfg.route_file
    n_lanes = geometry.highway_lanes if cfg.traffic_lanes == "all" else 1
    read_lanes = sumo_cars and geometry.highway_lanes > 1
    rank = {
        f"{seg.edge_id}_{seg.lane_index + k}": k
        for seg in geometry.highway
        for k in range(geometry.highway_lanes)
    }
    args = ["-n", str(cfg.net_file), "-a", str(cfg.vtype_file)]
    args += [] if demand is None else ["-r", str(demand)]
    args += sumo_options(
        cfg.dt_s, seed, detect_collisions=sumo_cars, insertion_checks=demand is not None
    )
    libsumo.start(["sumo", *args])
    v = libsumo.vehicle
    routes = {}

    def add_routes() -> None:
        routes.clear()
        for seg in geometry.highway + geometry.ramp:
            if seg.edge_id not in routes:
                routes[seg.edge_id] = f"route_from_{seg.edge_id}"
                libsumo.route.add(routes[seg.edge_id], list(geometry.route_from(seg.edge_id)))

    add_routes()
    if demand is not None:
        places, gap = [], None
    elif cfg.traffic == "paper":
        places = [PAPER.headway_mean_m + PAPER.spacing_m * i for i in range(cfg.n_highway_cars)]
        places = sorted((x for x in places if x < geometry.road_length_m), reverse=True)
        gap = None
    else:
        gap = DENSE.gap_mean_m
        places = []
        x = geometry.road_length_m - gap / 2
        while x >= 0.0:
            places.append(x)
            x -= gap
    counter = [0]
    lane_of: dict[str, int] = {}
    """The lane each car was added on (an Algorithm 1 car keeps it)."""
    present: list[str] = []
    commanded: list[str] = []

    def add(vid: str, role: str, x: float, command: bool, lane: int = 0) -> None:
        seg = geometry.segment(role, x)
        v.add(
            vid,
            routes[seg.edge_id],
            typeID=EGO_TYPE if vid == EGO_ID else HIGHWAY_TYPE,
            depart="now",
            departLane=str(seg.lane_index + lane),
            departPos=repr(x - seg.start_m),
            departSpeed="9.0",
        )
        if command:
            v.setSpeedMode(vid, 0)
            v.setLaneChangeMode(vid, 0)
            commanded.append(vid)
        present.append(vid)
        lane_of[vid] = lane

    def departed() -> None:
        for vid in libsumo.simulation.getDepartedIDList():
            if vid != EGO_ID:
                present.append(vid)
                lane_of[vid] = 0
                if not sumo_cars:
                    v.setSpeedMode(vid, 0)
                    v.setLaneChangeMode(vid, 0)
                    commanded.append(vid)

    def insert() -> None:
        if demand is not None:  # the env's restart, its demand from the start again
            libsumo.simulation.load(args)
            add_routes()
        else:
            for vid in present:
                v.remove(vid)
        present.clear()
        commanded.clear()
        add(EGO_ID, "ramp", 0.0, True)
        for lane in range(n_lanes):
            for x in places:
                counter[0] += 1
                add(f"{HIGHWAY_PREFIX}{counter[0]}", "highway", x, not sumo_cars, lane)
        libsumo.simulationStep()
        if demand is not None:
            departed()

    get_position, get_speed, set_speed = v.getPosition, v.getSpeed, v.setSpeed
    get_lane = v.getLaneID
    step = libsumo.simulationStep
    sim = libsumo.simulation
    arrived_number, arrived_ids = sim.getArrivedNumber, sim.getArrivedIDList
    colliding_number = sim.getCollidingVehiclesNumber
    if direct:
        c = libsumo._libsumo
        get_position, get_speed, set_speed = (
            c.vehicle_getPosition,
            c.vehicle_getSpeed,
            c.vehicle_setSpeed,
        )
        step = c.simulation_step
        arrived_number, arrived_ids = c.simulation_getArrivedNumber, c.simulation_getArrivedIDList
        colliding_number = c.simulation_getCollidingVehiclesNumber
        get_lane = c.vehicle_getLaneID
    insert()
    t0 = time.perf_counter()
    if n_lanes == 1 and not read_lanes:  # one column: its rearmost car is the last one
        for k in range(steps):
            if k % episode_steps == episode_steps - 1:
                insert()
            rear_x = 0.0
            speeds = {}
            for vid in present:
                rear_x = get_position(vid)[0]
                speeds[vid] = get_speed(vid)
            for vid in commanded:
                set_speed(vid, speeds.get(vid, 9.0))
            step()
            if sumo_cars:
                colliding_number()
            if arrived_number():
                gone = arrived_ids()
                present[:] = [vid for vid in present if vid not in gone]
                commanded[:] = [vid for vid in commanded if vid not in gone]
            if demand is not None:
                departed()
            if gap is not None and rear_x >= gap:
                counter[0] += 1
                add(f"{HIGHWAY_PREFIX}{counter[0]}", "highway", 0.0, not sumo_cars)
    else:  # per lane: each lane's rearmost car, from the cars' lanes (SUMO's, or as added)
        for k in range(steps):
            if k % episode_steps == episode_steps - 1:
                insert()
            rear_x = [math.inf] * n_lanes
            speeds = {}
            for vid in present[1:]:  # the ego first
                x = get_position(vid)[0]
                lane = rank.get(get_lane(vid), -1) if read_lanes else lane_of[vid]
                if 0 <= lane < n_lanes and x < rear_x[lane]:
                    rear_x[lane] = x
                speeds[vid] = get_speed(vid)
            get_position(EGO_ID)
            get_speed(EGO_ID)
            for vid in commanded:
                set_speed(vid, speeds.get(vid, 9.0))
            step()
            if sumo_cars:
                colliding_number()
            if arrived_number():
                gone = arrived_ids()
                present[:] = [vid for vid in present if vid not in gone]
                commanded[:] = [vid for vid in commanded if vid not in gone]
            if demand is not None:
                departed()
            if gap is not None:
                for lane, rear in enumerate(rear_x):
                    if rear >= gap:
                        counter[0] += 1
                        add(f"{HIGHWAY_PREFIX}{counter[0]}", "highway", 0.0, not sumo_cars, lane)
    elapsed = time.perf_counter() - t0
    libsumo.close()
    return steps / elapsed


def library_comparison(steps: int, rounds: int, seed: int) -> dict[str, Any]:
    """Every scenario profile's env beside :func:`library_bare_loop` of its network and traffic,
    alternating, in rounds; medians of steps/s and of the per-round ratios."""
    med = statistics.median
    out: dict[str, Any] = {}
    for name in scenario_profile_names():
        env_sps, bare, ep_len = [], [], []
        for r in range(rounds):
            env = SumoMergeEnv(ScenarioConfig.from_profile(name))
            sps, mean_len = env_loop(env, steps, seed + r)
            env.close()
            env_sps.append(sps)
            ep_len.append(mean_len)
            bare.append(library_bare_loop(name, steps, max(2, round(mean_len)), seed + r))
        out[name] = {
            "env_steps_per_s": med(env_sps),
            "bare_libsumo_c_calls_steps_per_s": med(bare),
            "ratio_env_to_bare_c_calls": med(e / b for e, b in zip(env_sps, bare, strict=True)),
            "mean_episode_steps": med(ep_len),
        }
    return out


def env_loop(env: gym.Env, steps: int, seed: int) -> tuple[float, float]:
    """(steps/s, mean steps per episode) with uniform random actions, resets included."""
    rng = np.random.default_rng(seed)
    space = env.action_space
    actions = rng.uniform(space.low, space.high, size=(steps, 2)).astype(np.float32)
    env.reset(seed=seed)
    episodes = 1
    t0 = time.perf_counter()
    for a in actions:
        _, _, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            env.reset()
            episodes += 1
    elapsed = time.perf_counter() - t0
    return steps / elapsed, steps / episodes


BREAKDOWN_SCENARIOS = {
    "paper": ScenarioConfig(traffic="paper"),
    "dense": ScenarioConfig(traffic="dense"),
    "authors": ScenarioConfig.from_profile("authors"),
}
"""Scenarios of the breakdown, those of the env loops above: the paper and dense presets, and
the authors' scenario profile."""


def _timed(call: Any, totals: dict[str, float], key: str) -> Any:
    """``call`` with its time added to ``totals[key]`` and its count to ``totals["calls"]``."""
    clock = time.perf_counter

    def timed(*args: Any) -> Any:
        start = clock()
        out = call(*args)
        totals[key] += clock() - start
        totals["calls"] += 1
        return out

    return timed


def _wrapper_cost_s(calls: int = 200_000) -> float:
    """Seconds a :func:`_timed` wrapper adds to each call outside its timed window: wrapped
    calls of a no-op minus the no-op's own calls and minus what the wrapper timed."""
    totals = {"noop": 0.0, "calls": 0.0}
    wrapped = _timed(len, totals, "noop")
    start = time.perf_counter()
    for _ in range(calls):
        wrapped(EGO_ID)
    with_wrapper = time.perf_counter() - start
    start = time.perf_counter()
    for _ in range(calls):
        len(EGO_ID)
    bare = time.perf_counter() - start
    return max(0.0, (with_wrapper - bare - totals["noop"]) / calls)


def _counting_vehicles(sim_step: Any, totals: dict[str, float]) -> Any:
    """``sim_step`` followed by adding SUMO's vehicle count to ``totals["vehicles"]``."""

    def step() -> None:
        sim_step()
        totals["vehicles"] += libsumo.vehicle.getIDCount()
        totals["calls"] += 1  # the count's own call, outside every timed window

    return step


def step_breakdown(scenario: ScenarioConfig, steps: int, seed: int) -> dict[str, float]:
    """Microseconds per env step (random actions, resets included) of the env and of SUMO's own
    calls in it: ``simulationStep``, the position and speed getters, ``setSpeed``; and the mean
    number of vehicles in SUMO after a step.

    The SUMO calls are timed by wrapping the libsumo functions the backend holds (private
    attributes of :class:`sumo_merge.sumo_backend.SumoBackend`, bound at its start), in the same
    run as the env's total, so that a host whose speed drifts cannot split them. What the
    wrappers add outside their timed windows (:func:`_wrapper_cost_s` per call, and the vehicle
    count's call) is taken off the total; ``python_us`` is the rest of it.
    """
    totals = {"sumo_step": 0.0, "getters": 0.0, "set_speed": 0.0, "vehicles": 0.0, "calls": 0.0}
    wrapped = (
        ("_sim_step", "sumo_step"),
        ("_get_position", "getters"),
        ("_get_speed", "getters"),
        ("_set_speed", "set_speed"),
    )
    env = SumoMergeEnv(scenario)
    try:
        env.reset(seed=seed)  # starts SUMO: the backend binds its libsumo calls here
        backend = env._backend  # a benchmark instrumenting private attributes
        for attribute, key in wrapped:
            setattr(backend, attribute, _timed(getattr(backend, attribute), totals, key))
        backend._sim_step = _counting_vehicles(backend._sim_step, totals)
        steps_per_s = env_loop(env, steps, seed)[0]
    finally:
        env.close()
    overhead_s = totals.pop("calls") * _wrapper_cost_s()
    per_step = {
        "env_us": (steps / steps_per_s - overhead_s) / steps * 1e6,
        "mean_vehicles": totals.pop("vehicles") / steps,
    }
    for key, total in totals.items():
        per_step[f"{key}_us"] = total / steps * 1e6
    sumo_us = sum(per_step[f"{key}_us"] for key in totals)
    per_step["python_us"] = per_step["env_us"] - sumo_us
    per_step["sumo_share"] = sumo_us / per_step["env_us"]
    per_step["steps_per_s_without_python"] = 1e6 / sumo_us
    return per_step


def median_round(rounds: list[dict[str, float]]) -> dict[str, float]:
    """The round of :func:`step_breakdown` whose SUMO share is the median (the lower one of an
    even count), whole, so that its figures add up; with the range of the share over the rounds.
    """
    ordered = sorted(rounds, key=lambda r: r["sumo_share"])
    return {
        **ordered[(len(ordered) - 1) // 2],
        "sumo_share_min": ordered[0]["sumo_share"],
        "sumo_share_max": ordered[-1]["sumo_share"],
    }


def reset_soak(resets: int, seed: int) -> dict[str, float]:
    """Reset time and RSS growth over ``resets`` resets (after 1000 warm-up resets)."""
    env = SumoMergeEnv()
    env.reset(seed=seed)
    for _ in range(1000):
        env.reset()
    proc = psutil.Process()
    rss0 = proc.memory_info().rss
    times = np.empty(resets)
    for i in range(resets):
        t = time.perf_counter()
        env.reset()
        times[i] = time.perf_counter() - t
    rss1 = proc.memory_info().rss
    env.close()
    return {
        "reset_ms_mean": float(times.mean() * 1e3),
        "reset_ms_p95": float(np.percentile(times, 95) * 1e3),
        "rss_growth_mb": (rss1 - rss0) / 2**20,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20_000, help="steps per measurement")
    parser.add_argument("--rounds", type=int, default=3, help="alternating rounds (median kept)")
    parser.add_argument("--resets", type=int, default=20_000, help="resets of the soak")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--sumo-drivers-only",
        action="store_true",
        help="only the SUMO-drivers env beside its bare libsumo loop",
    )
    parser.add_argument(
        "--library-only",
        action="store_true",
        help="only every library scenario's env beside a bare libsumo loop of its net and traffic",
    )
    args = parser.parse_args(argv)
    if args.library_only:
        library = library_comparison(args.steps, args.rounds, args.seed)
        report = {
            "python": platform.python_version(),
            "steps_per_measurement": args.steps,
            "rounds": args.rounds,
            "library": library,
        }
        print(json.dumps(report, indent=2))
        return 0
    sumo_drivers = sumo_drivers_comparison(args.steps, args.rounds, args.seed)
    sumo_drivers_met = (
        sumo_drivers["ratio_env_to_bare"] >= TARGETS["ratio_env_sumo_drivers_to_bare_min"]
    )
    if args.sumo_drivers_only:
        print(
            json.dumps(
                {
                    "python": platform.python_version(),
                    "steps_per_measurement": args.steps,
                    "rounds": args.rounds,
                    "sumo_drivers": sumo_drivers,
                    "target_ratio_env_to_bare_min": TARGETS["ratio_env_sumo_drivers_to_bare_min"],
                    "target_met": sumo_drivers_met,
                },
                indent=2,
            )
        )
        return 0

    bare, bare_c, bare_sub, paper, paper_make, dense, authors, ep_len = ([] for _ in range(8))
    for r in range(args.rounds):
        env = SumoMergeEnv(ScenarioConfig(traffic="paper"))
        sps, mean_len = env_loop(env, args.steps, args.seed + r)
        env.close()
        paper.append(sps)
        ep_len.append(mean_len)
        # The bare loop re-inserts its cars as often as the env reset in this round.
        episode_steps = max(2, round(mean_len))
        bare.append(bare_loop(args.steps, episode_steps, args.seed + r))
        bare_c.append(bare_loop(args.steps, episode_steps, args.seed + r, direct=True))
        bare_sub.append(
            bare_loop(args.steps, episode_steps, args.seed + r, direct=True, subscribed=True)
        )
        env = gym.make(sumo_merge.ENV_ID)
        paper_make.append(env_loop(env, args.steps, args.seed + r)[0])
        env.close()
        env = SumoMergeEnv(ScenarioConfig(traffic="dense"))
        dense.append(env_loop(env, args.steps, args.seed + r)[0])
        env.close()
        env = SumoMergeEnv(ScenarioConfig.from_profile("authors"))
        authors.append(env_loop(env, args.steps, args.seed + r)[0])
        env.close()
    soak = reset_soak(args.resets, args.seed)
    med = statistics.median
    breakdowns = {
        name: [step_breakdown(scenario, args.steps, args.seed + r) for r in range(args.rounds)]
        for name, scenario in BREAKDOWN_SCENARIOS.items()
    }
    result = {
        "python": platform.python_version(),
        "libsumo": libsumo.__version__ if hasattr(libsumo, "__version__") else "unknown",
        "steps_per_measurement": args.steps,
        "rounds": args.rounds,
        "env_paper_steps_per_s": med(paper),
        "env_paper_gym_make_steps_per_s": med(paper_make),
        "env_dense_steps_per_s": med(dense),
        "env_authors_steps_per_s": med(authors),
        "bare_libsumo_steps_per_s": med(bare),
        "ratio_env_paper_to_bare": med(p / b for p, b in zip(paper, bare, strict=True)),
        "bare_libsumo_c_calls_steps_per_s": med(bare_c),
        "ratio_env_paper_to_bare_c_calls": med(p / b for p, b in zip(paper, bare_c, strict=True)),
        "bare_libsumo_subscriptions_steps_per_s": med(bare_sub),
        "ratio_bare_subscriptions_to_bare_c_calls": med(
            b / c for b, c in zip(bare_sub, bare_c, strict=True)
        ),
        "paper_mean_episode_steps": med(ep_len),
        "reset_ms_mean": soak["reset_ms_mean"],
        "reset_ms_p95": soak["reset_ms_p95"],
        "rss_growth_mb_over_resets": soak["rss_growth_mb"],
        "resets": args.resets,
        "breakdown_us_per_step": {
            name: median_round(rounds) for name, rounds in breakdowns.items()
        },
        "sumo_drivers": sumo_drivers,
        "library": library_comparison(args.steps, args.rounds, args.seed),
        "targets": TARGETS,
    }
    result["targets_met"] = {
        "env_paper_steps_per_s": result["env_paper_steps_per_s"]
        >= TARGETS["env_paper_steps_per_s_min"],
        "ratio_env_paper_to_bare": result["ratio_env_paper_to_bare"]
        >= TARGETS["ratio_env_paper_to_bare_min"],
        "reset_ms": result["reset_ms_mean"] <= TARGETS["reset_ms_max"],
        "rss_growth_mb": result["rss_growth_mb_over_resets"] <= TARGETS["rss_growth_mb_max"],
        "ratio_env_sumo_drivers_to_bare": sumo_drivers_met,
    }
    print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
