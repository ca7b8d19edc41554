"""The costs of the modelled training clock, measured on this machine for an experiment's settings.

    python scripts/bench_clock_costs.py experiments/<spec>.toml [--steps 4000] [--rounds 3]
                                        [--check-s 20]
    python scripts/bench_clock_costs.py --fit docs/results/<experiment> [--fit-seeds 5-9]
    python scripts/bench_clock_costs.py experiments/<spec>.toml --fit docs/results/<experiment>
                                        [--split spec]
    python scripts/bench_clock_costs.py --skill-set NAME_OR_DIR [--steps 4000] [--rounds 3]

``training_clock = "modelled"`` (:mod:`agents.clock`) counts training time as fixed CPU seconds
per low-level env step, per low-level step a skill drives, per agent step and per gradient step.
This script measures the costs of each agent of a spec (the process's CPU time, in one process;
the median of ``--rounds``):

* ``modelled_env_step_s``: an env step with random actions (resets included), on the agent's env;
* ``modelled_skill_step_s`` (HRL): a step of the high level's env with random skills, minus the
  env step: the skill's forward pass and the options wrapper (0 where the difference comes out
  negative: the skills' episodes can cost less per env step than random actions' do, and on a
  slow host that can outweigh the skills' own cost);
* ``modelled_agent_step_s``: SB3's own work per agent step (action selection, replay buffer,
  callbacks): ``learn`` without gradient steps, minus the env's steps (0 if negative, likewise);
* ``modelled_gradient_step_s``: one gradient step of the agent's batch and network, from
  ``learn`` with learning on, minus the steps' cost as just measured.

With ``--check-s S`` each agent then trains for S seconds of process CPU time
(``training_clock="process_cpu"``) and the JSON gives the modelled seconds of what it did, at the
costs just measured (how well they stand in for this machine) and at the spec's own costs (the
defaults unless it sets them: how much faster or slower this machine is than they say). Prints JSON, with the TOML lines
to paste into the spec's ``[dqn]`` / ``[hrl]`` tables.

With ``--fit FOLDER`` alone it measures nothing and fits the costs to the training logs of an
experiment's committed runs instead (the ``eval.csv`` rows' training time against their env steps,
agent steps and gradient steps): the defaults of :class:`agents.config.DqnSettings` come from
``--fit docs/results/r2-paper-on-authors-traffic --fit-seeds 5-9``. With a spec and ``--fit
FOLDER`` it measures the spec's costs, then scales them to the folder's logs
(:func:`fit_with_split`: this machine gives the split between the costs, the logs their
level; the JSON's ``fit`` holds the TOML lines), for a modelled-clock copy of an experiment
whose runs trained on the CPU-time clock; ``--split spec`` takes the split from the spec's own
costs instead (the defaults unless it sets them: a fit of R2's logs, where a high level's env
steps and decisions are not collinear), measuring nothing, so the same command gives the same
costs on every machine.

With ``--skill-set`` it puts a skill set's DIAYN training on the same clock, for comparing the
cost of training skills with the training of the agents that use them (issue "Trained once,
driven anywhere": what reusing skills saves). It measures, in one process, one after another:
a DIAYN transition of the set's settings on the set's own scenario (its env step, the actor's
action, SB3's buffer and callbacks; no learning), one DIAYN gradient step (the actor, both
critics and the discriminator, as its training ran them), and the flat DQN's env step and
gradient step at the modelled clock's defaults on the paper's road with the authors' traffic.
Each DIAYN cost is then expressed on the clock's level: the default's cost times the measured
ratio (the transition against the DQN env step, the DIAYN gradient step against the DQN's), so
that the same command gives the same modelled seconds on a faster or a slower machine as far as
the ratios hold. ``modelled_s`` is the set's recorded env steps and gradient steps at those
costs.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import platform
import statistics
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import torch

from agents.checkpoints import read_sb3_data
from agents.cli import spec_configs
from agents.cli_options import OptionError
from agents.clock import modelled_seconds
from agents.config import MODELLED_COST_FIELDS, DiaynConfig, DqnConfig, DqnSettings
from agents.diayn import build_diayn, make_skill_vec_env
from agents.dqn import LEARNING_NOT_STARTED, build_dqn
from agents.records import EVAL_FILE, MODEL_FILE, read_run_record
from agents.skill_set import SkillSet, resolve_skill_set
from agents.train import agent_env_fn, train_dqn, train_hrl
from sumo_merge import ScenarioConfig


def _cpu_per(fn, count: int) -> float:
    start = time.process_time()
    fn()
    return (time.process_time() - start) / count


def _random_steps(env: Any, steps: int, seed: int) -> int:
    """Step ``env`` with random actions for ``steps`` agent steps; the low-level steps done."""
    env.action_space.seed(seed)
    env.reset(seed=seed)
    low = 0
    for _ in range(steps):
        _, _, terminated, truncated, info = env.step(env.action_space.sample())
        low += int(info.get("low_level_steps", 1))
        if terminated or truncated:
            env.reset()
    return low


def measure(agent: str, config: DqnSettings, scenario: ScenarioConfig, steps: int) -> dict:
    """The four costs (seconds) of one agent's settings; see the module docstring."""
    torch.set_num_threads(config.torch_threads)
    env = agent_env_fn(config, scenario)()  # one SUMO per process: every figure uses this env
    flat = agent != "hrl"
    low_level = env if flat else env.unwrapped  # the high level's SumoMergeEnv, random actions
    _random_steps(low_level, 200, 0)  # warm-up
    costs = {"modelled_env_step_s": _cpu_per(lambda: _random_steps(low_level, steps, 1), steps)}
    low_per_agent, low_cost = 1.0, costs["modelled_env_step_s"]
    if not flat:
        decisions = max(1, steps // config.steps_per_skill)
        done: list[int] = []
        cpu = _cpu_per(lambda: done.append(_random_steps(env, decisions, 2)), 1)
        low_per_agent = done[0] / decisions
        costs["modelled_skill_step_s"] = max(0.0, cpu / done[0] - low_cost)
        low_cost += costs["modelled_skill_step_s"]
    # SB3's own work per agent step: learn() with learning never starting.
    agent_steps = max(config.batch_size, round(steps / low_per_agent))
    with tempfile.TemporaryDirectory() as tensorboard:  # logged as in a training run
        budget = dataclasses.replace(config, budget_s=None, budget_steps=agent_steps)
        model = build_dqn(env, budget, tensorboard_log=tensorboard)
        model.learning_starts = LEARNING_NOT_STARTED
        per_agent_step = _cpu_per(lambda: model.learn(agent_steps), agent_steps)
        costs["modelled_agent_step_s"] = max(0.0, per_agent_step - low_per_agent * low_cost)
        # Gradient steps as training interleaves them: learn() on, now with learning.
        model.learning_starts = 0
        updates = model._n_updates
        cpu = _cpu_per(lambda: model.learn(agent_steps, reset_num_timesteps=False), 1)
        gradient_steps = model._n_updates - updates
        costs["modelled_gradient_step_s"] = (cpu - agent_steps * per_agent_step) / gradient_steps
    env.close()
    return costs


def measure_diayn(config: DiaynConfig, scenario: ScenarioConfig, steps: int) -> dict:
    """CPU seconds of one DIAYN transition (env step, actor, buffer; no learning) and of one
    DIAYN gradient step (:meth:`agents.diayn.DIAYN.train`, fused when the settings allow it)."""
    torch.set_num_threads(config.torch_threads)
    env = make_skill_vec_env(dataclasses.replace(config, n_envs=1), scenario)
    with tempfile.TemporaryDirectory() as tensorboard:
        model = build_diayn(config, env, tensorboard_log=tensorboard)
        model.learning_starts = 0  # the actor acts from the first step (no random warm-up)
        model.gradient_steps = 0
        model.learn(max(steps // 10, config.batch_size))  # warm-up; fills the buffer past a batch
        per_step = _cpu_per(lambda: model.learn(steps, reset_num_timesteps=False), steps)
        model.gradient_steps = config.gradient_steps
        updates = model._n_updates
        cpu = _cpu_per(lambda: model.learn(steps, reset_num_timesteps=False), 1)
        gradient_steps = model._n_updates - updates
    env.close()
    return {"step_s": per_step, "gradient_step_s": (cpu - steps * per_step) / gradient_steps}


def skill_set_clock(name_or_path: str, steps: int, rounds: int) -> dict[str, Any]:
    """A skill set's DIAYN training on the modelled clock (see the module docstring)."""
    skill_set = SkillSet.load(resolve_skill_set(name_or_path))
    meta = skill_set.metadata
    where = f"{skill_set.path}/skill_set.json"
    if "diayn_config" not in meta or "training" not in meta:
        raise ValueError(f"{where}: no diayn_config or training record (an imported set?)")
    config = DiaynConfig.from_dict(meta["diayn_config"])
    scenario = skill_set.scenario()
    reference = DqnConfig()
    paper = ScenarioConfig(traffic="authors")
    measured = []
    for _ in range(rounds):
        dqn = measure("dqn", reference, paper, steps)
        diayn = measure_diayn(config, scenario, steps)
        measured.append(
            {
                **diayn,
                "dqn_env_step_s": dqn["modelled_env_step_s"],
                "dqn_gradient_step_s": dqn["modelled_gradient_step_s"],
            }
        )
    ratios = {
        "step": statistics.median(m["step_s"] / m["dqn_env_step_s"] for m in measured),
        "gradient_step": statistics.median(
            m["gradient_step_s"] / m["dqn_gradient_step_s"] for m in measured
        ),
    }
    costs = {
        "step_s": ratios["step"] * reference.modelled_env_step_s,
        "gradient_step_s": ratios["gradient_step"] * reference.modelled_gradient_step_s,
    }
    training = meta["training"]
    env_steps, gradient_steps = int(training["env_steps"]), int(training["gradient_steps"])
    return {
        "skill_set": str(name_or_path),
        "env_steps": env_steps,
        "gradient_steps": gradient_steps,
        "ratios_to_dqn": ratios,
        "costs_s": costs,
        "rounds_s": measured,
        "modelled_s": env_steps * costs["step_s"] + gradient_steps * costs["gradient_step_s"],
        "wall_time_s": training.get("wall_time_s"),
    }


def check(agent: str, config: DqnSettings, scenario: ScenarioConfig, costs: dict, seconds: float):
    """Train ``seconds`` of process CPU time; the modelled seconds of the counts it reached."""
    run = dataclasses.replace(
        config,
        budget_s=seconds,
        training_clock="process_cpu",
        eval_every_s=seconds,
        eval_episodes=1,
        checkpoint_every_s=None,
    )
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run"
        (train_hrl if agent == "hrl" else train_dqn)(run, scenario, out)
        saved = read_sb3_data(out / MODEL_FILE)  # the counters, read as JSON
        last = pd.read_csv(out / EVAL_FILE).iloc[-1]
    counts = {
        "env_steps": int(last["env_steps"]),
        "agent_steps": int(saved["num_timesteps"]),
        "gradient_steps": int(saved["_n_updates"]),
    }
    return {
        "measured_cpu_s": float(last["training_time_s"]),
        "modelled_s": modelled_seconds(dataclasses.replace(config, **costs), **counts),
        "modelled_s_at_spec_costs": modelled_seconds(config, **counts),
        **counts,
    }


def _gradient_steps(rows: pd.DataFrame, config: dict[str, Any]) -> pd.Series:
    """Gradient steps done by each row of a run's ``eval.csv``, from its DQN settings: SB3 trains
    ``gradient_steps`` after every ``train_freq`` agent steps past the learning start."""
    if config.get("schedule_steps"):
        start = int(config["learning_starts_fraction"] * config["schedule_steps"])
    else:
        started = rows["training_time_s"] >= config["learning_starts_fraction"] * config["budget_s"]
        start = int(rows.loc[started, "agent_steps"].iloc[0])
    steps = (rows["agent_steps"] - start).clip(lower=0)
    return steps // config["train_freq"] * config["gradient_steps"]


def _increments(folder: Path, agent: str, seeds: Sequence[int]) -> pd.DataFrame:
    """The increments between consecutive ``eval.csv`` rows of an agent's runs (training time,
    env steps, agent steps and gradient steps), all seeds together."""
    parts = []
    for seed in seeds:
        run = folder / agent / f"seed_{seed}"
        if not (run / EVAL_FILE).is_file():
            raise ValueError(f"{run / EVAL_FILE}: no such file (pick the runs with --fit-seeds)")
        rows = pd.read_csv(run / EVAL_FILE).sort_values("training_time_s")
        rows["gradient_steps"] = _gradient_steps(rows, read_run_record(run)["config"])
        parts.append(rows.diff().dropna())
    return pd.concat(parts)


def fit(folder: Path, seeds: Sequence[int]) -> dict[str, Any]:
    """Costs fitted to the training logs of an experiment's runs (least squares on the increments
    between evaluation rows): the flat DQN's per step and per gradient step, then the high
    level's per env step and per decision with the flat DQN's gradient cost."""
    flat = _increments(folder, "dqn", seeds)
    (step_s, gradient_s), *_ = np.linalg.lstsq(
        np.c_[flat["env_steps"], flat["gradient_steps"]], flat["training_time_s"], rcond=None
    )
    high = _increments(folder, "hrl", seeds)
    (low_level_s, decision_s), *_ = np.linalg.lstsq(
        np.c_[high["env_steps"], high["agent_steps"]],
        high["training_time_s"] - gradient_s * high["gradient_steps"],
        rcond=None,
    )
    return {
        "folder": str(folder),
        "seeds": list(seeds),
        "dqn_step_s": step_s,
        "gradient_step_s": gradient_s,
        "hrl_low_level_step_s": low_level_s,
        "hrl_decision_s": decision_s,
    }


def fit_with_split(
    folder: Path, seeds: Sequence[int], split: dict[str, dict[str, float]]
) -> dict[str, Any]:
    """Each agent's costs fitted to an experiment's training logs with their split taken from
    ``split`` (costs per agent: :func:`measure`'s on this machine, or a spec's own): per agent,
    least squares of the rows' increments on two unknowns, one factor ``scale`` for the split's
    costs of the steps (env, skill and agent step) and the gradient step's cost.

    The split between a high level's env steps and its decisions cannot come from its logs,
    where every decision is about ``steps_per_skill`` env steps (:func:`fit` then gives one of
    them a negative cost); the split's ratio fixes it, and the logs fix the level."""
    result: dict[str, Any] = {"folder": str(folder), "seeds": list(seeds), "agents": {}}
    for agent, costs in split.items():
        rows = _increments(folder, agent, seeds)
        per_env_step = costs["modelled_env_step_s"] + costs.get("modelled_skill_step_s", 0.0)
        steps_s = (
            per_env_step * rows["env_steps"] + costs["modelled_agent_step_s"] * rows["agent_steps"]
        )
        (scale, gradient_s), *_ = np.linalg.lstsq(
            np.c_[steps_s, rows["gradient_steps"]], rows["training_time_s"], rcond=None
        )
        if scale <= 0 or gradient_s <= 0:
            raise ValueError(
                f"{folder / agent}: the fit gives scale {scale:.3g} and gradient step "
                f"{gradient_s:.3g} s; expected both positive (do the runs' rows grow with their "
                "steps and gradient steps?)"
            )
        fitted = {k: scale * v for k, v in costs.items() if k != "modelled_gradient_step_s"}
        fitted["modelled_gradient_step_s"] = gradient_s
        result["agents"][agent] = {
            "scale": scale,
            "costs_s": fitted,
            "split_costs_s": costs,
            "toml": [f"{k} = {fitted[k]:.3e}" for k in MODELLED_COST_FIELDS if k in fitted],
        }
    return result


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "spec", nargs="?", type=Path, help="an experiment spec (needed unless --fit)"
    )
    parser.add_argument("--steps", type=int, default=4000, help="low-level steps per measurement")
    parser.add_argument("--rounds", type=int, default=3, help="measurements; the median is kept")
    parser.add_argument("--check-s", type=float, default=0.0, help="check by training S CPU s")
    parser.add_argument("--fit", type=Path, help="fit the costs to this experiment's runs")
    parser.add_argument("--fit-seeds", default="0-9", help="seeds to fit, e.g. 5-9 or 0,2")
    parser.add_argument(
        "--skill-set", help="a skill set's DIAYN training on the modelled clock (no spec)"
    )
    parser.add_argument(
        "--split",
        choices=("measured", "spec"),
        help="with a spec and --fit: split the fitted costs as measured here (the default), or "
        "as the spec's own",
    )
    args = parser.parse_args(argv)
    if args.split is not None and (args.fit is None or args.spec is None):
        parser.error(f"--split {args.split}: only with a spec and --fit")
    seeds: list[int] = []
    if args.fit is not None:
        low, _, high = args.fit_seeds.partition("-")
        try:
            seeds = list(range(int(low), int(high) + 1) if high else map(int, low.split(",")))
        except ValueError:
            parser.error(f"--fit-seeds {args.fit_seeds!r}: expected a range (5-9) or a list (0,2)")
    if args.skill_set is not None:
        if args.spec is not None or args.fit is not None:
            parser.error("--skill-set: without a spec or --fit")
        try:
            result = skill_set_clock(args.skill_set, args.steps, args.rounds)
        except (OSError, ValueError) as exc:
            parser.error(str(exc))  # one line, exit status 2
        result["machine"] = platform.processor() or platform.machine()
        print(json.dumps(result, indent=2))
        return 0
    if args.fit is not None and args.spec is None:
        try:
            print(json.dumps(fit(args.fit, seeds), indent=2))
        except ValueError as exc:
            parser.error(str(exc))  # one line, exit status 2
        return 0
    if args.spec is None:
        parser.error("give an experiment spec, e.g. experiments/r2-paper-on-authors-traffic.toml")
    try:
        scenario, config = spec_configs(args.spec)
    except (OptionError, ValueError) as exc:
        parser.error(str(exc))  # one line, exit status 2
    result: dict[str, Any] = {
        "spec": str(args.spec),
        "machine": platform.processor() or platform.machine(),
        "python": sys.version.split()[0],
        "steps": args.steps,
        "agents": {},
    }
    if args.fit is not None and args.split == "spec":  # nothing to measure
        result["steps"] = 0
        split = {
            agent: {
                k: getattr(config.template(agent), k)
                for k in MODELLED_COST_FIELDS
                if hasattr(config.template(agent), k)
            }
            for agent in config.agents
        }
    else:
        for agent in config.agents:
            template = config.template(agent)
            rounds = [measure(agent, template, scenario, args.steps) for _ in range(args.rounds)]
            costs = {k: statistics.median(r[k] for r in rounds) for k in rounds[0]}
            entry: dict[str, Any] = {"costs_s": costs, "rounds_s": rounds}
            entry["toml"] = [f"{k} = {costs[k]:.3e}" for k in MODELLED_COST_FIELDS if k in costs]
            if args.check_s > 0:
                entry["check"] = check(agent, template, scenario, costs, args.check_s)
            result["agents"][agent] = entry
        split = {agent: e["costs_s"] for agent, e in result["agents"].items()}
    if args.fit is not None:
        try:
            result["fit"] = fit_with_split(args.fit, seeds, split)
        except ValueError as exc:
            parser.error(str(exc))  # one line, exit status 2
    print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
