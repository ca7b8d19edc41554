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


def _train_command(budget_s: float, out_dir: Path, *extra: str) -> list[str]:
    """R1's flat DQN, seed 0, on the CPU-time clock for ``budget_s`` seconds into ``out_dir``,
    snapshotting every ``budget_s / 2`` s and checkpointing only at the end."""
    return [
        sys.executable, "-m", "agents.cli", "train-dqn", "--scenario-profile", "authors",
        "--dqn-profile", "authors", "--seed", "0", "--training-clock", "process_cpu",
        "--budget-s", str(budget_s), "--eval-every-s", str(budget_s / 2),
        "--checkpoint-every-s", str(10 * budget_s), "--no-progress", "--out-dir", str(out_dir),
        *extra,
    ]  # fmt: skip


def _start(command: list[str], stderr: int = subprocess.PIPE) -> subprocess.Popen[bytes]:
    return subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=stderr)


def _finished(proc: subprocess.Popen[bytes]) -> bool:
    """Wait for ``proc``; on failure print its last error line and return False."""
    _, err = proc.communicate()
    if proc.returncode != 0:
        print(err.decode(errors="replace").strip().splitlines()[-1], file=sys.stderr)
    return proc.returncode == 0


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
    result: dict[str, object] = {"cpus": os.cpu_count(), "budget_s": args.budget_s, "runs": {}}
    with tempfile.TemporaryDirectory() as tmp:
        for n in args.copies:
            runs = [Path(tmp) / f"n{n}" / f"copy_{k}" for k in range(n)]
            procs = [_start(_train_command(args.budget_s, run)) for run in runs]
            if not all(_finished(proc) for proc in procs):
                return 1
            speeds = [_env_steps_per_s(run) for run in runs]
            result["runs"][str(n)] = {"env_steps_per_cpu_s": speeds, "mean": float(np.mean(speeds))}
        base = result["runs"][str(args.copies[0])]["mean"]
        learning: dict[str, object] = {}
        for m in args.learning_neighbours:
            neighbours = [
                _start(
                    _train_command(
                        20 * args.budget_s,
                        Path(tmp) / f"m{m}" / f"neighbour_{k}",
                        "--learning-starts-fraction",
                        "0.001",
                    ),
                    stderr=subprocess.DEVNULL,  # never read: a full pipe would stall it
                )
                for k in range(m)
            ]
            time.sleep(NEIGHBOUR_HEAD_START_S if m else 0.0)
            probe = Path(tmp) / f"m{m}" / "probe"
            probe_proc = _start(_train_command(args.budget_s, probe))
            ok = _finished(probe_proc)
            for neighbour in neighbours:
                neighbour.terminate()
                neighbour.communicate()
            if not ok:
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
