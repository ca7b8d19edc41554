"""The authors' stored Fig. 5 runs as an experiment folder of this project, summarised as R1's.

    python scripts/import_authors_runs.py docs/results/references/authors-stored-runs \\
        --out-dir docs/results/authors-stored-runs
    python scripts/import_authors_runs.py \\
        docs/results/references/authors-stored-runs-plain-skills \\
        --out-dir docs/results/authors-stored-runs-plain-skills

SOURCE holds one folder per stored run, ``test_<k>/`` (their repository's ``tests/test_31`` to
``tests/test_40``: the runs behind their Fig. 5, over skills trained with the controlled
randomisation; ``tests/test_21`` to ``tests/test_30``: the same over skills trained without it), each with the files their training callback
saved for the flat DQN (``baseline_*``) and the high level over randomised skills
(``hrl16_*``): ``test_times.npy`` (the training time of each evaluation: every 4 s of their
400 s), ``test_episode_finish_rate.npy`` and ``test_episode_reward.npy`` (its 10 greedy episodes'
finish rate and mean reward) and ``training_times.npy`` (the training time at the end of each
SB3 rollout of ``train_freq`` agent steps).

Writes ``OUT/dqn/seed_<k>/eval.csv`` and ``OUT/hrl/seed_<k>/eval.csv`` (this project's columns)
with a ``config.json`` naming the source files, then the summary tables and ``fig5.png`` of
``sumo-merge fig5`` with R1's settings (``experiments/r1-authors-as-coded.toml``: the paper's
15 s trailing running average, the 4 s grid, the 40 / 100 / 200 / 400 s milestones) and the
seeds of the stored runs. So their curves and ours go through the same code:
``python scripts/results_tables.py docs/results/r1-authors-clock=ours OUT=authors`` tables them
side by side, ``--figure PNG`` draws them in one figure.

What their files do not hold is left empty: the agent steps at an evaluation are the
``train_freq`` agent steps of each rollout finished by then (an evaluation ran during the next
rollout, so up to ``train_freq - 1`` more had been taken); the env steps are the agent steps for
the flat DQN and unknown for the high level (it stores decisions; each ran a skill for up to 16
env steps), whose runs are therefore left out of the curves against env steps; the training
episodes, the collision rate and the wall times are not stored.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from agents.cli import spec_configs
from agents.config import DQN_PROFILES
from agents.curves import (
    AUTHORS_REPOSITORY,
    FIG5_PLOT_FILE,
    plot_fig5,
    run_dir,
    summarise_fig5,
)
from agents.records import CONFIG_FILE, EVAL_COLUMNS, EVAL_FILE
from sumo_merge.files import atomic_write

REPO = Path(__file__).resolve().parent.parent
R1_SPEC = REPO / "experiments" / "r1-authors-as-coded.toml"
PREFIXES = {"dqn": "baseline", "hrl": "hrl16"}
"""The authors' file prefix of each agent."""
ARRAYS = ("test_times", "test_episode_finish_rate", "test_episode_reward", "training_times")
MACHINE = "the authors' machine (Windows 10, SB3 2.1.0, PyTorch 2.1.1+cu121 on a GPU)"
"""What their model zips record of the machine (``cpu`` of ``fig5_runs.csv``)."""


def _load(folder: Path, agent: str) -> dict[str, np.ndarray]:
    arrays = {}
    for name in ARRAYS:
        path = folder / f"{PREFIXES[agent]}_{name}.npy"
        if not path.is_file():
            raise SystemExit(f"{path}: missing (expected the authors' {name} of {agent!r})")
        array = np.load(path, allow_pickle=False)
        if array.ndim != 1 or not np.all(np.isfinite(array)):
            raise SystemExit(f"{path}: expected a 1-d array of finite numbers, got {array.shape}")
        arrays[name] = array.astype(float)
    n = len(arrays["test_times"])
    for name in ("test_episode_finish_rate", "test_episode_reward"):
        if len(arrays[name]) != n:
            raise SystemExit(
                f"{folder}: {PREFIXES[agent]}_{name}.npy has {len(arrays[name])} values, "
                f"expected one per test time ({n})"
            )
    for name in ("test_times", "training_times"):
        if np.any(np.diff(arrays[name]) < 0):
            raise SystemExit(f"{folder}: {PREFIXES[agent]}_{name}.npy is not non-decreasing")
    return arrays


def eval_frame(arrays: dict[str, np.ndarray], agent: str, train_freq: int) -> pd.DataFrame:
    """One run's ``eval.csv`` rows from the authors' arrays (see the module docstring)."""
    times = arrays["test_times"]
    rollouts = np.searchsorted(arrays["training_times"], times, side="right")
    agent_steps = rollouts * train_freq
    empty = pd.array([pd.NA] * len(times), dtype="Int64")
    return pd.DataFrame(
        {
            "training_time_s": times,
            "env_steps": pd.array(agent_steps, dtype="Int64") if agent == "dqn" else empty,
            "agent_steps": agent_steps,
            "episodes": empty,
            "mean_episode_reward": arrays["test_episode_reward"],
            "finish_rate": arrays["test_episode_finish_rate"],
            "collision_rate": np.nan,
            "wall_time_s": np.nan,
            "eval_duration_s": np.nan,
        }
    )[list(EVAL_COLUMNS)]


def _run_folders(source: Path) -> dict[int, Path]:
    runs = {}
    for folder in sorted(source.glob("test_*")):
        suffix = folder.name.removeprefix("test_")
        if folder.is_dir() and suffix.isdigit():
            runs[int(suffix)] = folder
    if not runs:
        raise SystemExit(f"{source}: no test_<k>/ folders (expected the authors' stored runs)")
    return runs


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("source", type=Path, help="folder of the authors' test_<k>/ folders")
    parser.add_argument("--out-dir", type=Path, required=True, help="experiment folder to write")
    args = parser.parse_args(argv)
    runs = _run_folders(args.source)
    _, r1 = spec_configs(R1_SPEC)
    config = dataclasses.replace(r1, seeds=tuple(runs))
    for agent in config.agents:
        train_freq = int(DQN_PROFILES["authors"][agent]["train_freq"])
        for seed, folder in runs.items():
            frame = eval_frame(_load(folder, agent), agent, train_freq)
            out = run_dir(args.out_dir, agent, seed)
            out.mkdir(parents=True, exist_ok=True)
            atomic_write(out / EVAL_FILE, lambda tmp, f=frame: f.to_csv(tmp, index=False))
            record = {
                "kind": "authors-stored-run",
                "agent": agent,
                "source": f"{AUTHORS_REPOSITORY}: tests/{folder.name}/{PREFIXES[agent]}_*.npy",
                "machine": {"cpu": MACHINE},
            }
            text = json.dumps(record, indent=2) + "\n"
            atomic_write(out / CONFIG_FILE, lambda tmp, s=text: Path(tmp).write_text(s))
    tables = summarise_fig5(args.out_dir, config)
    plot_fig5(
        tables,
        args.out_dir / FIG5_PLOT_FILE,
        running_average_s=config.running_average_s,
        title=(
            f"The authors' stored runs (their tests/test_{min(runs)}..{max(runs)}): "
            "reward and finish rate (mean ± SEM over runs)"
        ),
    )
    print(f"{len(runs)} runs per agent written to {args.out_dir}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
