"""The "authors" scenario against the figures measured in the authors' own env, as JSON.

    python scripts/validate_authors_env.py              # the validation figures
    python scripts/validate_authors_env.py --table      # each switch's effect on the finish rates
    python scripts/validate_authors_env.py --table --markdown   # the same as a Markdown table

The validation figures (``ScenarioConfig.from_profile("authors")``):

* gaps when the ego, driven at constant speed (a = 0, l_p = 0) on the continuous env, first
  reaches 65 m, over 50 seeded episodes: how many episodes have a highway car behind the ego, and
  the median bumper gaps to the nearest car in front and behind (negative: beside, overlapping);
  once for the profile's fixed column (``column_seed = 0``) and once with a fresh column every
  episode (``column_seed = None``, the distribution over their import-time draws);
* the mean number of highway cars per episode at the start;
* finish rates over 100 episodes of the flat DQN's discrete env (``DiscreteActions``), where the
  authors' reference figures come from: uniformly random actions, always Merge, and random
  actions with the paper's actions instead of their defects (``action_sampler``,
  ``action_scale`` and ``accel_clip`` back to "paper"); always Merge on the continuous env too.

``--table`` measures the uniform-random and always-Merge finish rates (discrete and continuous
env, 100 episodes each) of the paper's scenario with each switch turned to "authors" alone, of
the authors' profile with each switch turned back to "paper" alone, and of both profiles.
Episode k of every measurement is ``reset(seed=seed + k)``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from typing import Any

import numpy as np

from sumo_merge import ScenarioConfig, SumoMergeEnv, reference_rates

AUTHORS_FIGURES: dict[str, Any] = {
    "with_car_behind_min": 45,
    "median_front_gap_m": 16.0,
    "median_rear_gap_m": 0.73,
    "gap_tolerance_m": 2.0,
    "random_finish_max": 0.05,
    "merge_finish": (0.25, 0.42),
    "random_paper_actions_finish": (0.30, 0.48),
}
"""The targets (issue 9): from the authors' env, 50 gap episodes and 100 rate episodes."""

THEIR_ENV_MEASURED: dict[str, Any] = {
    "median_front_gap_m_over_columns": 13.52,
    "median_rear_gap_m_over_columns": 0.62,
    "median_front_gap_m_per_column_50_episodes": [16.23, 16.91, 11.87, 15.99, 13.71, 14.43],
    "median_rear_gap_m_per_column_50_episodes": [0.03, -1.41, 1.47, 0.73, 0.99, 0.30],
    "random_finish_per_column": [0.00, 0.00, 0.00, 0.00, 0.00, 0.00],
    "merge_finish_per_column": [0.32, 0.34, 0.33, 0.28, 0.25, 0.26],
    "merge_continuous_finish_per_column": [0.36, 0.27, 0.38, 0.42, 0.30, 0.28],
    "random_paper_actions_finish_per_column": [0.38, 0.50, 0.37, 0.45, 0.40, 0.40],
}
"""The authors' env run unchanged on this machine (``environments/traffic_env_multi*.py`` of their
repository, numpy seeds 0-5: one import-time column each; 100 rate episodes, 50 gap episodes;
"over columns": 2,000 episodes with a fresh column each). Their 16.0 m is one column's median:
the 50-episode medians of six columns spread over 11.9-16.9 m (and -1.4-1.5 m behind); column 3,
the default ``column_seed``, is the one of the reference figures."""

PAPER_ACTIONS = {"action_sampler": "paper", "action_scale": "paper", "accel_clip": "paper"}
"""The paper's actions instead of the authors' defects."""

SWITCHES: dict[str, dict[str, Any]] = {
    "traffic": {"traffic": "authors"},
    "action_sampler": {"action_sampler": "authors"},
    "action_scale": {"action_scale": "authors", "accel_clip": "authors"},
    "accel_clip": {"accel_clip": "authors"},
    "highway_driver": {"highway_driver": "authors"},
    "merge_rule": {"merge_rule": "authors"},
    "observation": {"observation": "authors"},
    "headway_shape": {"headway_shape": "authors"},
    "driver constants": {
        "driver": {"nominal_speed_mps": 9.0, "close_gap_m": 3.865, "nominal_gap_m": 23.28}
    },
}
"""Rows of ``--table``: the fields each switch sets to the authors' values. ``action_scale`` comes
with ``accel_clip`` (scaled but clipped to +-4.5 m/s^2 is no configuration of their code); the
``accel_clip`` row alone only matters for the authors' Hard-Accelerate (>= 4.5 m/s^2)."""

PAPER_VALUES: dict[str, dict[str, Any]] = {
    "traffic": {"traffic": "paper"},
    "column_seed": {"column_seed": None},
    "action_sampler": {"action_sampler": "paper"},
    "action_scale": {"action_scale": "paper"},
    "accel_clip": {"accel_clip": "paper"},
    "highway_driver": {"highway_driver": "paper"},
    "merge_rule": {"merge_rule": "paper"},
    "observation": {"observation": "paper"},
    "headway_shape": {"headway_shape": "paper"},
    "driver constants": {
        "driver": {"nominal_speed_mps": 9.01, "close_gap_m": 3.9, "nominal_gap_m": 23.3}
    },
    "paper actions": PAPER_ACTIONS,
}
"""Rows of ``--table`` on the authors' profile: the fields each one turns back to the paper's
(``column_seed`` None: a fresh column every episode instead of the fixed one)."""


def gaps_at(
    scenario: ScenarioConfig, episodes: int = 50, seed: int = 0, x_m: float = 65.0
) -> dict[str, Any]:
    """Drive the ego at constant speed (a = 0, l_p = 0) until it first reaches ``x_m``; count the
    episodes with a highway car behind it and take the median bumper gaps to the nearest car in
    front and behind then (negative: beside it). Also the mean number of highway cars at the
    start (those before the road start included)."""
    env = SumoMergeEnv(scenario)
    hold = np.zeros(2, dtype=np.float32)
    front, rear, cars = [], [], []
    length = env.vehicle_types.highway_length_m
    try:
        for k in range(episodes):
            _, info = env.reset(seed=seed + k)
            cars.append(len(env.highway_cars))
            done = False
            while info["ego_x_m"] < x_m and not done:
                _, _, terminated, truncated, info = env.step(hold)
                done = terminated or truncated
            ego = info["ego_x_m"]
            ahead = [x - length - ego for x, _ in env.highway_cars if x >= ego]
            behind = [
                ego - env.vehicle_types.ego_length_m - x for x, _ in env.highway_cars if x < ego
            ]
            if ahead:
                front.append(min(ahead))
            if behind:
                rear.append(min(behind))
    finally:
        env.close()
    return {
        "episodes": episodes,
        "column_seed": scenario.column_seed,
        "with_car_behind": len(rear),
        "median_front_gap_m": round(statistics.median(front), 3) if front else None,
        "median_rear_gap_m": round(statistics.median(rear), 3) if rear else None,
        "mean_cars": round(float(np.mean(cars)), 3),
    }


def rate(scenario: ScenarioConfig, policy: str, episodes: int, seed: int, discrete: bool) -> float:
    return reference_rates(scenario, policy, episodes, seed, discrete=discrete)["finish_rate"]


def validation(gap_episodes: int = 50, rate_episodes: int = 100, seed: int = 0) -> dict[str, Any]:
    """The validation figures of the authors' profile (module docstring), with the targets and
    whether each is met."""
    authors = ScenarioConfig.from_profile("authors")
    fixed = gaps_at(authors, gap_episodes, seed)
    fresh = gaps_at(ScenarioConfig.from_profile("authors", column_seed=None), gap_episodes, seed)
    paper_actions = ScenarioConfig.from_profile("authors", **PAPER_ACTIONS)
    rates = {
        "random": rate(authors, "random", rate_episodes, seed, True),
        "merge": rate(authors, "merge", rate_episodes, seed, True),
        "random_paper_actions": rate(paper_actions, "random", rate_episodes, seed, True),
        "merge_continuous": rate(authors, "merge", rate_episodes, seed, False),
        "random_continuous": rate(authors, "random", rate_episodes, seed, False),
    }
    t = AUTHORS_FIGURES
    tol = t["gap_tolerance_m"]

    def near(value: float | None, target: float) -> bool:
        return value is not None and abs(value - target) <= tol

    checks = {}
    for name, g in (("fixed_column", fixed), ("fresh_columns", fresh)):
        checks[f"{name}_car_behind"] = (
            g["with_car_behind"] >= t["with_car_behind_min"] * gap_episodes / 50
        )
        checks[f"{name}_front_gap_near_16.0"] = near(
            g["median_front_gap_m"], t["median_front_gap_m"]
        )
        checks[f"{name}_front_gap_near_their_median_over_columns"] = near(
            g["median_front_gap_m"], THEIR_ENV_MEASURED["median_front_gap_m_over_columns"]
        )
        checks[f"{name}_rear_gap_near_0.73"] = near(g["median_rear_gap_m"], t["median_rear_gap_m"])
    lo, hi = t["merge_finish"]
    plo, phi = t["random_paper_actions_finish"]
    checks["random_finish"] = rates["random"] <= t["random_finish_max"]
    checks["merge_finish"] = lo <= rates["merge"] <= hi
    checks["random_paper_actions_finish"] = plo <= rates["random_paper_actions"] <= phi
    return {
        "profile": "authors",
        "seed": seed,
        "gaps_at_65m": fixed,
        "gaps_at_65m_fresh_columns": fresh,
        "finish_rates": rates,
        "rate_episodes": rate_episodes,
        "targets": {k: list(v) if isinstance(v, tuple) else v for k, v in t.items()},
        "their_env_measured": THEIR_ENV_MEASURED,
        "checks": checks,
    }


def _row(name: str, scenario: ScenarioConfig, episodes: int, seed: int) -> dict[str, Any]:
    return {
        "row": name,
        "random_discrete": rate(scenario, "random", episodes, seed, True),
        "merge_discrete": rate(scenario, "merge", episodes, seed, True),
        "random_continuous": rate(scenario, "random", episodes, seed, False),
        "merge_continuous": rate(scenario, "merge", episodes, seed, False),
    }


def switch_table(episodes: int = 100, seed: int = 0) -> list[dict[str, Any]]:
    """Finish rates of the four reference runs for: the paper's scenario, each switch alone on
    it, the authors' profile, and the authors' profile with each switch back to the paper's."""
    rows = [_row("paper", ScenarioConfig(), episodes, seed)]
    for name, fields in SWITCHES.items():
        rows.append(_row(f"paper + {name}", ScenarioConfig.from_dict(fields), episodes, seed))
    rows.append(_row("authors", ScenarioConfig.from_profile("authors"), episodes, seed))
    for name, fields in PAPER_VALUES.items():
        scenario = ScenarioConfig.from_profile("authors", **fields)
        rows.append(_row(f"authors - {name}", scenario, episodes, seed))
    return rows


def markdown(rows: list[dict[str, Any]]) -> str:
    head = "| scenario | random (discrete) | Merge (discrete) | random (continuous) | Merge (continuous) |"
    lines = [head, "|---|---:|---:|---:|---:|"]
    for r in rows:
        cells = [
            f"{r[k]:.2f}"
            for k in ("random_discrete", "merge_discrete", "random_continuous", "merge_continuous")
        ]
        lines.append(f"| {r['row']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--table", action="store_true", help="finish rates per switch")
    parser.add_argument("--markdown", action="store_true", help="with --table: a Markdown table")
    parser.add_argument("--episodes", type=int, default=100, help="episodes per finish rate")
    parser.add_argument("--gap-episodes", type=int, default=50, help="episodes of the gap figures")
    parser.add_argument("--seed", type=int, default=0, help="episode k is reset(seed=seed + k)")
    args = parser.parse_args(argv)
    if args.table:
        rows = switch_table(args.episodes, args.seed)
        out = (
            markdown(rows)
            if args.markdown
            else json.dumps({"episodes": args.episodes, "seed": args.seed, "rows": rows}, indent=2)
        )
        print(out)
        return 0
    print(json.dumps(validation(args.gap_episodes, args.episodes, args.seed), indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
