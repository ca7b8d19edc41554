"""Does sharing cores bend the CPU-time clock? Env steps per CPU second of one run, alone and
beside copies of itself or beside runs that learn.

    python scripts/bench_load.py [--budget-s 8] [--copies 1 2 4] [--learning-neighbours 0 1 3]

For each number of copies N, N identical trainings (R1's flat DQN: ``--scenario-profile authors
--dqn-profile authors``, seed 0, on the CPU-time clock) run at once for ``budget_s`` seconds of
their own CPU time, each snapshotting its policy every ``budget_s / 2`` s. Learning starts at
50,000 env steps, after these budgets, so every copy follows the same trajectory and the env
steps it did in its CPU seconds measure how fast the machine ran it. For each number of learning
neighbours M, one such run trains beside M runs of the same flat DQN that learn from their 500th
env step on (8 gradient steps of batch 128 every 32 steps, a replay buffer filling up), started
a few seconds before it and stopped after it. Prints one JSON object: per N the env steps per
CPU second of every copy, their mean, and the mean relative to the first N; per M the run's
env steps per CPU second and its ratio to the first N's mean.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

NEIGHBOUR_HEAD_START_S = 5.0
"""Wall seconds the learning neighbours run before the measured run starts (past their start-up
and their first 500 env steps, so they are learning while it runs)."""


def _env_steps_per_s(run: Path) -> float:
    """Env steps per second of training time at the run's last snapshot."""
    snapshots = sorted((run / "snapshots").glob("*.npz"))
    meta = json.loads(str(np.load(snapshots[-1])["meta"]))
    return meta["env_steps"] / meta["training_time_s"]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--budget-s", type=float, default=8.0, help="CPU seconds per copy")
    parser.add_argument("--copies", type=int, nargs="+", default=[1, 2, 4], help="copies at once")
    parser.add_argument(
        "--learning-neighbours", type=int, nargs="*", default=[1, 3], help="learning runs beside"
    )
    args = parser.parse_args(argv)
    if args.budget_s <= 0 or any(n < 1 for n in args.copies):
        parser.error("--budget-s must be > 0 and every --copies value >= 1")
    if any(m < 0 for m in args.learning_neighbours):
        parser.error("every --learning-neighbours value must be >= 0")
    command = [
        sys.executable, "-m", "agents.cli", "train-dqn", "--scenario-profile", "authors",
        "--dqn-profile", "authors", "--seed", "0", "--training-clock", "process_cpu",
        "--budget-s", str(args.budget_s), "--eval-every-s", str(args.budget_s / 2),
        "--checkpoint-every-s", str(10 * args.budget_s), "--no-progress",
    ]  # fmt: skip
    result: dict[str, object] = {"cpus": os.cpu_count(), "budget_s": args.budget_s, "runs": {}}
    with tempfile.TemporaryDirectory() as tmp:
        for n in args.copies:
            runs = [Path(tmp) / f"n{n}" / f"copy_{k}" for k in range(n)]
            procs = [
                subprocess.Popen(
                    [*command, "--out-dir", str(run)],
                    stdout=subprocess.DEVNULL,
                    stderr=subprocess.PIPE,
                )
                for run in runs
            ]
            for proc in procs:
                _, err = proc.communicate()
                if proc.returncode != 0:
                    print(err.decode(errors="replace").strip().splitlines()[-1], file=sys.stderr)
                    return 1
            speeds = [_env_steps_per_s(run) for run in runs]
            result["runs"][str(n)] = {"env_steps_per_cpu_s": speeds, "mean": float(np.mean(speeds))}
        base = result["runs"][str(args.copies[0])]["mean"]
        learning: dict[str, object] = {}
        for m in args.learning_neighbours:
            neighbours = [
                subprocess.Popen(
                    [
                        *command[: command.index("--budget-s")],
                        "--learning-starts-fraction", "0.001",
                        "--budget-s", str(20 * args.budget_s), "--eval-every-s", str(10 * args.budget_s),
                        "--checkpoint-every-s", str(100 * args.budget_s), "--no-progress",
                        "--out-dir", str(Path(tmp) / f"m{m}" / f"neighbour_{k}"),
                    ],
                    stdout=subprocess.DEVNULL,
                    stderr=subprocess.DEVNULL,
                )
                for k in range(m)
            ]  # fmt: skip
            time.sleep(NEIGHBOUR_HEAD_START_S if m else 0.0)
            probe = Path(tmp) / f"m{m}" / "probe"
            proc = subprocess.run([*command, "--out-dir", str(probe)], capture_output=True)
            for neighbour in neighbours:
                neighbour.terminate()
                neighbour.wait()
            if proc.returncode != 0:
                print(
                    proc.stderr.decode(errors="replace").strip().splitlines()[-1], file=sys.stderr
                )
                return 1
            speed = _env_steps_per_s(probe)
            learning[str(m)] = {
                "env_steps_per_cpu_s": speed,
                "relative_to_first_copies": speed / base,
            }
        result["learning_neighbours"] = learning
    for entry in result["runs"].values():
        entry["relative_to_first"] = entry["mean"] / base
    print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
