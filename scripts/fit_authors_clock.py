"""The authors' time axis: how much work their Fig. 5 runs did by each second, and the modelled
clock's costs that reproduce it.

    python scripts/fit_authors_clock.py docs/results/references/authors-stored-runs
                                        [--spec experiments/r1-authors-as-coded.toml]
                                        [--steps-per-decision-from docs/results/r1-modelled]

The authors' stored runs behind the paper's Fig. 5 (their repository's ``tests/test_31`` ..
``test_40``, CC0; ``docs/results/references/authors-stored-runs/`` holds the two files used here)
record, in ``baseline_training_times.npy`` (the flat DQN) and ``hrl16_training_times.npy`` (the
high level), the training time on their machine (wall clock minus the test episodes, paper IV-B)
at the end of every rollout of SB3's DQN: every ``train_freq`` agent steps. So agent steps by any
second are known to within one rollout, and each rollout's duration is ``train_freq`` agent steps
plus, once learning has started, ``gradient_steps`` gradient steps.

Per agent, least squares of the rollouts' durations on those two counts gives the cost of an
agent step (for the flat DQN an env step with SB3's work; for the high level one decision with
its skill's low-level steps) and of a gradient step, on their machine. The modelled clock splits
a step's cost further (``modelled_env_step_s``, ``modelled_skill_step_s``,
``modelled_agent_step_s``): this script takes the split of the clock's defaults (a fit of R2's
logs), and for the high level the low-level steps per decision of a folder of runs with the
same skills and settings (their ``eval.csv``'s env steps over agent steps at the last row).
Prints JSON: the agent steps by 4 / 40 / 100 / 200 / 400 s (range over the runs), the fitted
costs and the TOML lines of the ``[dqn]`` / ``[hrl]`` tables.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from agents.cli import spec_configs
from agents.cli_options import OptionError
from agents.config import MODELLED_COST_FIELDS, DqnConfig, DqnSettings, HrlConfig

RUN_FILES = {"dqn": "baseline_training_times.npy", "hrl": "hrl16_training_times.npy"}
"""The authors' file of each agent's rollout end times, in each of their run folders."""
MILESTONES_S = (4.0, 40.0, 100.0, 200.0, 400.0)
"""Training seconds at which the agent steps done are reported."""


def rollout_end_times(folder: Path, agent: str) -> list[np.ndarray]:
    """Each stored run's training time (s) at the end of every rollout, the runs in name order."""
    paths = sorted(folder.glob(f"*/{RUN_FILES[agent]}"))
    if not paths:
        raise ValueError(f"{folder}: no */{RUN_FILES[agent]} (expected the authors' test_* runs)")
    return [np.load(path) for path in paths]


def fit_rollouts(
    times: Sequence[np.ndarray], *, train_freq: int, gradient_steps: int, learning_starts: int
) -> tuple[float, float]:
    """(seconds per agent step, seconds per gradient step): least squares of the rollouts'
    durations on ``train_freq`` agent steps and, for rollouts ending past ``learning_starts``
    agent steps, ``gradient_steps`` gradient steps."""
    counts, durations = [], []
    for run in times:
        steps = train_freq * np.arange(1, len(run) + 1)
        learning = steps > learning_starts
        counts.append(np.c_[np.full(len(run), float(train_freq)), gradient_steps * learning])
        durations.append(np.diff(np.r_[0.0, run]))
    (step_s, gradient_s), *_ = np.linalg.lstsq(
        np.vstack(counts), np.concatenate(durations), rcond=None
    )
    return float(step_s), float(gradient_s)


def steps_per_decision(folder: Path) -> float:
    """Mean low-level env steps per decision of the high-level runs in ``folder/hrl/seed_*``."""
    ratios = []
    for rows_file in sorted(folder.glob("hrl/seed_*/eval.csv")):
        last = pd.read_csv(rows_file).iloc[-1]
        ratios.append(last["env_steps"] / last["agent_steps"])
    if not ratios:
        raise ValueError(f"{folder}: no hrl/seed_*/eval.csv to count env steps per decision")
    return float(np.mean(ratios))


def split_costs(agent: str, step_s: float, low_level_steps: float) -> dict[str, float]:
    """An agent step's fitted cost split as the clock's defaults split it."""
    if agent == "dqn":
        default = DqnConfig()
        env, sb3 = default.modelled_env_step_s, default.modelled_agent_step_s
        scale = step_s / (env + sb3)
        return {"modelled_env_step_s": scale * env, "modelled_agent_step_s": scale * sb3}
    default = HrlConfig(skill_set="unused")
    env, skill = default.modelled_env_step_s, default.modelled_skill_step_s
    sb3 = default.modelled_agent_step_s
    scale = step_s / (low_level_steps * (env + skill) + sb3)
    return {
        "modelled_env_step_s": scale * env,
        "modelled_skill_step_s": scale * skill,
        "modelled_agent_step_s": scale * sb3,
    }


def learning_starts(config: DqnSettings) -> int:
    """Agent steps before SB3's first gradient step, as :func:`agents.dqn.build_dqn` sets it."""
    if config.schedule_steps is None:
        raise ValueError("the spec's DQN settings need schedule_steps (the authors' profile)")
    return int(config.learning_starts_fraction * config.schedule_steps)


def fit(folder: Path, templates: dict[str, DqnSettings], low_level_steps: float) -> dict[str, Any]:
    """The JSON this script prints (see the module docstring)."""
    result: dict[str, Any] = {"folder": str(folder), "steps_per_decision": low_level_steps}
    for agent, config in templates.items():
        times = rollout_end_times(folder, agent)
        step_s, gradient_s = fit_rollouts(
            times,
            train_freq=config.train_freq,
            gradient_steps=config.gradient_steps,
            learning_starts=learning_starts(config),
        )
        costs = split_costs(agent, step_s, low_level_steps)
        costs["modelled_gradient_step_s"] = gradient_s
        by_second = {}
        for second in MILESTONES_S:
            done = [
                float(np.interp(second, run, config.train_freq * np.arange(1, len(run) + 1)))
                for run in times
            ]
            by_second[f"{second:g}"] = [round(min(done)), round(max(done))]
        result[agent] = {
            "runs": len(times),
            "agent_steps_by_s": by_second,
            "agent_step_s": step_s,
            "gradient_step_s": gradient_s,
            "costs_s": costs,
            "toml": [f"{k} = {costs[k]:.3e}" for k in MODELLED_COST_FIELDS if k in costs],
        }
    return result


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder", type=Path, help="the authors' stored runs (test_*/ folders)")
    parser.add_argument(
        "--spec",
        type=Path,
        default=Path("experiments/r1-authors-as-coded.toml"),
        help="the experiment whose DQN settings the runs used",
    )
    parser.add_argument(
        "--steps-per-decision-from",
        type=Path,
        default=Path("docs/results/r1-modelled"),
        help="runs of the same high level, for its env steps per decision",
    )
    args = parser.parse_args(argv)
    try:
        _, config = spec_configs(args.spec)
        templates = {agent: config.template(agent) for agent in config.agents}
        low_level = steps_per_decision(args.steps_per_decision_from) if "hrl" in templates else 1.0
        result = fit(args.folder, templates, low_level)
    except (OptionError, ValueError, OSError) as exc:
        parser.error(str(exc))  # one line, exit status 2
    print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
