"""What reusing skills saves on a new road: the break-even of retraining them, from committed runs.

The question of the issue "Trained once, driven anywhere", parts 2 and 3. On a library scenario,
three arms trained from scratch on it, the paper's settings on the modelled clock:

* (a) the high level over the unchanged shipped skill set `paper-randomised` (trained on the
  paper's road): ``hrl`` of ``docs/results/transfer-<scenario>/``;
* (b) the high level over skills trained on the scenario with `paper-randomised`'s DIAYN
  settings: ``hrl`` of ``docs/results/transfer-<scenario>-own-skills/``;
* (c) the flat DQN: ``dqn`` of ``docs/results/transfer-<scenario>/``.

For each arm, one row: the runs, the final finish rate of the mean curve (Fig. 5's curve, each
folder's ``fig5_summary.csv``) and its standard error, the best of the mean curve and when, and
the training time at which the mean curve first reaches the target. The target is 0.9, or, when
(b) or (c) never reaches 0.9, the best finish rate both of them reach (the lower of their two
bests): the level a practitioner can have either way. Arm (b)'s row also carries its skill
set's DIAYN training on the same modelled clock (``DIR/skill_costs/<set>.json``, written by
``python scripts/bench_clock_costs.py --skill-set NAME``) and the sum: the time retraining
skills costs before the high level has reached the target.

    python scripts/transfer_break_even.py docs/results/transfer

writes ``DIR/break_even.csv`` and prints it. A scenario whose folders are missing gets rows
saying so (``missing``), not estimates.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import pandas as pd

from sumo_merge.files import atomic_write

REPOSITORY = Path(__file__).resolve().parents[1]
RESULTS = REPOSITORY / "docs" / "results"
SCENARIOS = {
    "paper-sumo-drivers": ("transfer-sumo-drivers", "paper-sumo-drivers-randomised"),
    "i80": ("transfer-i80", "i80-randomised"),
}
"""Scenario -> (the experiment of arms (a) and (c); the skill set of arm (b), whose experiment
is the same name with ``-own-skills``)."""
TARGET_FINISH_RATE = 0.9
"""The finish rate the break-even is counted to (issue "Trained once, driven anywhere")."""
SUMMARY_FILE = "fig5_summary.csv"
ARMS = (
    ("a", "hrl over paper-randomised", "", "hrl"),
    ("b", "hrl over skills of this scenario", "-own-skills", "hrl"),
    ("c", "flat DQN", "", "dqn"),
)
"""(arm, what it is, experiment suffix, agent)."""


def curve(folder: Path, agent: str) -> pd.DataFrame | None:
    """The mean finish-rate curve of ``agent`` in an experiment's committed summary, or None."""
    path = folder / SUMMARY_FILE
    if not path.is_file():
        return None
    rows = pd.read_csv(path)
    rows = rows[(rows["agent"] == agent) & (rows["n_runs"] > 0)]
    return rows if len(rows) else None


def first_reaching(rows: pd.DataFrame, level: float) -> float | None:
    """The first training time at which the mean curve is at least ``level`` (None: never)."""
    reached = rows[rows["finish_rate_mean"] >= level - 1e-12]
    return float(reached["training_time_s"].iloc[0]) if len(reached) else None


def scenario_rows(scenario: str, experiment: str, skill_set: str, costs_dir: Path) -> list[dict]:
    curves = {
        arm: curve(RESULTS / f"{experiment}{suffix}", agent) for arm, _, suffix, agent in ARMS
    }
    bests = [
        float(c["finish_rate_mean"].max()) for a, c in curves.items() if a in "bc" and c is not None
    ]
    target = min([TARGET_FINISH_RATE, *bests]) if len(bests) == 2 else None
    costs_file = costs_dir / f"{skill_set}.json"
    skills_s = None
    if costs_file.is_file():
        skills_s = float(json.loads(costs_file.read_text(encoding="utf-8"))["modelled_s"])
    rows = []
    for arm, what, suffix, agent in ARMS:
        rows_ = curves[arm]
        row: dict = {
            "scenario": scenario,
            "arm": arm,
            "agent": what,
            "experiment": f"{experiment}{suffix}",
            "runs": None,
            "final_training_time_s": None,
            "final_finish_rate": None,
            "final_finish_rate_sem": None,
            "best_finish_rate": None,
            "best_at_s": None,
            "target_finish_rate": target,
            "reaches_target_at_s": None,
            "skill_training_modelled_s": skills_s if arm == "b" else None,
            "total_to_target_s": None,
            "missing": "",
        }
        if rows_ is None:
            row["missing"] = (
                f"no {SUMMARY_FILE} with {agent} runs in docs/results/{experiment}{suffix}"
            )
            rows.append(row)
            continue
        last = rows_.iloc[-1]
        best = rows_.loc[rows_["finish_rate_mean"].idxmax()]
        row |= {
            "runs": int(last["n_runs"]),
            "final_training_time_s": float(last["training_time_s"]),
            "final_finish_rate": float(last["finish_rate_mean"]),
            "final_finish_rate_sem": float(last["finish_rate_sem"]),
            "best_finish_rate": float(best["finish_rate_mean"]),
            "best_at_s": float(best["training_time_s"]),
        }
        if target is not None:
            reached = first_reaching(rows_, target)
            row["reaches_target_at_s"] = reached
            if arm == "b" and reached is not None and skills_s is not None:
                row["total_to_target_s"] = skills_s + reached
            elif arm != "b":
                row["total_to_target_s"] = reached
        rows.append(row)
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out_dir", type=Path, help="folder of break_even.csv and skill_costs/")
    args = parser.parse_args(argv)
    if not args.out_dir.is_dir():
        parser.error(f"{args.out_dir}: no such folder")
    rows = [
        row
        for scenario, (experiment, skill_set) in SCENARIOS.items()
        for row in scenario_rows(scenario, experiment, skill_set, args.out_dir / "skill_costs")
    ]
    table = pd.DataFrame(rows).to_csv(index=False, float_format="%.6g", lineterminator="\n")
    atomic_write(
        args.out_dir / "break_even.csv", lambda tmp: tmp.write_text(table, encoding="utf-8")
    )
    sys.stdout.write(table)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
