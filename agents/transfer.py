"""Trained agents on roads and traffic they were not trained on: one row per agent and scenario.

The question (how brittle is a trained merging policy?) needs the agent to keep everything that
makes it the agent and to meet everything that makes the new road new. So a scenario splits in
two (:data:`WORLD_FIELDS`, :data:`AGENT_FIELDS`; a test checks every
:class:`~sumo_merge.ScenarioConfig` field is in exactly one):

* the **world**, taken from the target scenario: the network, the vehicle types, the traffic and
  who drives it;
* the **agent's interface**, kept from the run's own ``config.json``: the step length, what its
  actions mean (sampler, scale, the ego's kinematics), what it observes and how (observation,
  its speed and range scale), when a merge request counts, the episode length, and the reward it
  was trained with (which the rates below do not read).

:func:`transfer_rows` drives each run's final greedy policy (``policy.npz``, or ``model.zip``)
for ``episodes`` seeded episodes (episode k reset with ``seed + k``, the same episodes for
every agent on one scenario) on each target, and the reference policies (uniform random,
always-Merge, gap acceptance, on the continuous actions) on each target's own interface. A run
that cannot be driven on a target (the env refuses the combination) gets a row with the reason in
``note`` and no rates, instead of being left out. :func:`run_transfer` does it for many runs on
a process pool, resumable: the table is rewritten (atomically) after every finished pair, and
pairs already in it are skipped.
"""

from __future__ import annotations

import dataclasses
import math
import multiprocessing
import os
from collections.abc import Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from sumo_merge import ScenarioConfig, SumoMergeEnv
from sumo_merge.episodes import run_episode
from sumo_merge.files import atomic_write
from sumo_merge.policies import reference_policy
from sumo_merge.validation import check_seed, is_int

from .diagnostics import evaluate
from .evaluation import DEFAULT_START_METHOD
from .records import exclusive_lock, final_policy_file, read_run_record, run_scenario

__all__ = [
    "AGENT_FIELDS",
    "FIGURE_FILE",
    "POOLED_FILE",
    "REFERENCE_AGENTS",
    "TRANSFER_COLUMNS",
    "TRANSFER_FILE",
    "WORLD_FIELDS",
    "plot_transfer",
    "pooled",
    "read_transfer_table",
    "run_transfer",
    "transfer_rows",
    "transfer_runs",
    "transfer_scenario",
]

WORLD_FIELDS: tuple[str, ...] = (
    "net_file",
    "vtype_file",
    "route_file",
    "edges",
    "traffic",
    "n_highway_cars",
    "column_seed",
    "highway_driver",
    "sumo_driver_fraction",
    "traffic_lanes",
    "sumo_seed",
)
"""ScenarioConfig fields a target scenario supplies: its road, its traffic and its drivers."""

AGENT_FIELDS: tuple[str, ...] = (
    "dt_s",
    "action_sampler",
    "action_scale",
    "accel_clip",
    "merge_rule",
    "observation",
    "headway_shape",
    "min_speed_mps",
    "reward",
    "driver",
    "max_episode_s",
    "fcd_path",
    "fcd_precision",
    "sumo_interface",
    "gui",
)
"""ScenarioConfig fields kept from the agent's run: its interface to the road, and the run's
output options (no FCD is written: ``fcd_path`` is cleared). ``driver`` holds the ego's speed
and observation scale as well as Algorithm 1's constants: both stay the agent's (a target
changes the road and who drives on it, not Algorithm 1)."""

REFERENCE_AGENTS: tuple[str, ...] = ("random", "merge", "gap_acceptance")
"""The reference policies driven on every target (continuous actions)."""

TRANSFER_COLUMNS: tuple[str, ...] = (
    "scenario",
    "agent",
    "experiment",
    "seed",
    "run",
    "episodes",
    "finish_rate",
    "collision_rate",
    "timeout_rate",
    "merge_rate",
    "mean_merge_x_m",
    "mean_speed_mps",
    "note",
)
"""Columns of the transfer table: ``agent`` is the run's kind ("dqn", "hrl") or a reference
policy; ``run`` the run folder (empty for a reference policy); rates are fractions of the
episodes; ``mean_merge_x_m`` the mean over merging episodes of where the ego merged;
``mean_speed_mps`` the mean over episodes of the ego's time-mean speed; ``note`` why a row has
no rates."""

TRANSFER_FILE = "transfer.csv"
"""The table's file name in the output folder."""

POOLED_FILE = "transfer_pooled.csv"
"""The runs of one scenario, experiment and agent pooled (:func:`pooled`)."""

FIGURE_FILE = "transfer.png"
"""The pooled finish rates as agents x scenarios (:func:`plot_transfer`)."""


def transfer_scenario(agent: ScenarioConfig, target: ScenarioConfig) -> ScenarioConfig:
    """``target``'s world with ``agent``'s interface (module docstring); no FCD output."""
    world = {name: getattr(target, name) for name in WORLD_FIELDS}
    return dataclasses.replace(agent, **world, fcd_path=None)


def _rates(episodes: pd.DataFrame) -> dict[str, Any]:
    merged = episodes["merged"].astype(bool)
    merge_x = episodes.loc[merged, "merge_x_m"]
    return {
        "episodes": len(episodes),
        "finish_rate": float(episodes["finished"].astype(bool).mean()),
        "collision_rate": float(episodes["collision"].astype(bool).mean()),
        "timeout_rate": float(episodes["truncated"].astype(bool).mean()),
        "merge_rate": float(merged.mean()),
        "mean_merge_x_m": float(merge_x.mean()) if len(merge_x) else math.nan,
        "mean_speed_mps": float(episodes["mean_speed_mps"].mean()),
        "note": "",
    }


def _refused(exc: Exception) -> dict[str, Any]:
    rates = dict.fromkeys(TRANSFER_COLUMNS[5:-1], math.nan)
    rates["episodes"] = 0
    return {**rates, "note": f"not run: {exc}"}


def _reference_episodes(
    scenario: ScenarioConfig, policy: str, episodes: int, seed: int
) -> pd.DataFrame:
    env = SumoMergeEnv(scenario)
    try:
        act = reference_policy(policy, env, seed)
        runs = [run_episode(env, act, seed + k) for k in range(episodes)]
    finally:
        env.close()
    return pd.DataFrame([dataclasses.asdict(r) for r in runs])


def _run_facts(run: Path) -> dict[str, Any]:
    record = read_run_record(run)
    if not record:
        raise ValueError(f"{run}: no config.json (expected a train-dqn or train-hrl run folder)")
    return {
        "agent": record.get("kind"),
        "experiment": run.parent.parent.name,
        "seed": (record.get("config") or {}).get("seed"),
        "run": os.fspath(run),
    }


def transfer_rows(
    run: str | os.PathLike[str] | None,
    targets: Mapping[str, ScenarioConfig],
    episodes: int,
    seed: int,
    *,
    reference: str | None = None,
) -> list[dict[str, Any]]:
    """One row (:data:`TRANSFER_COLUMNS`) per target: the run's final greedy policy (or, with
    ``run=None``, the reference policy ``reference``) on ``targets[name]``'s world.

    Runs in this process (which must hold no live env); the env is built and closed per target.
    """
    if not is_int(episodes) or episodes < 1:
        raise ValueError(f"episodes = {episodes!r}: expected an integer >= 1")
    check_seed("seed", seed, episodes)
    rows = []
    if run is None:
        if reference not in REFERENCE_AGENTS:
            raise ValueError(f"reference = {reference!r}: expected one of {list(REFERENCE_AGENTS)}")
        for name, target in targets.items():
            facts = {"scenario": name, "agent": reference, "experiment": "reference"}
            facts.update(seed=seed, run="")
            scenario = dataclasses.replace(target, fcd_path=None)
            try:
                rates = _rates(_reference_episodes(scenario, reference, episodes, seed))
            except ValueError as exc:
                rates = _refused(exc)
            rows.append({**facts, **rates})
        return rows
    folder = Path(run)
    facts = _run_facts(folder)
    policy = final_policy_file(folder)
    if policy is None:
        raise FileNotFoundError(f"{folder}: no policy.npz or model.zip (a finished run holds one)")
    own = run_scenario(folder)
    for name, target in targets.items():
        try:
            scenario = transfer_scenario(own, target)
            rates = _rates(evaluate(policy, scenario, episodes, seed))
        except ValueError as exc:  # ScenarioError is one: the env refuses the combination
            rates = _refused(exc)
        rows.append({"scenario": name, **facts, **rates})
    return rows


def transfer_runs(experiments: Sequence[str | os.PathLike[str]]) -> list[Path]:
    """The finished runs of each experiment folder (``<agent>/seed_<k>/`` holding a final
    policy), in order: experiment, agent, seed."""
    runs: list[Path] = []
    for experiment in map(Path, experiments):
        if not experiment.is_dir():
            raise FileNotFoundError(f"no experiment folder at {experiment}")
        found = [
            seed_dir
            for seed_dir in experiment.glob("*/seed_*")
            if seed_dir.is_dir() and final_policy_file(seed_dir) is not None
        ]
        if not found:
            raise ValueError(f"{experiment}: no finished run (<agent>/seed_<k>/policy.npz)")
        runs += sorted(found, key=lambda p: (p.parent.name, int(p.name.split("_", 1)[1])))
    return runs


def read_transfer_table(path: str | os.PathLike[str]) -> pd.DataFrame:
    """A transfer table written by :func:`run_transfer` (an empty one if there is no file)."""
    path = Path(path)
    if not path.is_file():
        return pd.DataFrame(columns=list(TRANSFER_COLUMNS))
    text = ("scenario", "agent", "experiment", "run", "note")
    numbers = {c: [""] for c in TRANSFER_COLUMNS if c not in text}  # "" -> NaN there only
    table = pd.read_csv(
        path, dtype=dict.fromkeys(text, str), keep_default_na=False, na_values=numbers
    )
    if list(table.columns) != list(TRANSFER_COLUMNS):
        raise ValueError(
            f"{path}: columns {list(table.columns)}, expected {list(TRANSFER_COLUMNS)}"
        )
    return table


def _task(job: tuple[str | None, str | None, dict[str, ScenarioConfig], int, int]) -> list[dict]:
    run, reference, targets, episodes, seed = job
    try:
        return transfer_rows(run, targets, episodes, seed, reference=reference)
    except Exception as exc:  # a SUMO error holds objects that cannot cross to the parent
        raise RuntimeError(
            f"{run or reference} on {', '.join(targets)}: {type(exc).__name__}: {exc}"
        ) from None


def run_transfer(
    runs: Sequence[str | os.PathLike[str]],
    targets: Mapping[str, ScenarioConfig],
    out_dir: str | os.PathLike[str],
    episodes: int,
    seed: int,
    *,
    workers: int = 1,
    references: bool = True,
) -> pd.DataFrame:
    """Every run (and, with ``references``, every reference policy) on every target, into
    ``out_dir/transfer.csv``; pairs already in that table are skipped (a resumed call does the
    rest). ``workers`` processes, one (run, all its targets) job each at a time. Returns the
    table, sorted by scenario, experiment, agent, seed."""
    if not is_int(workers) or workers < 1:
        raise ValueError(f"workers = {workers!r}: expected an integer >= 1")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    path = out / TRANSFER_FILE
    with exclusive_lock(out / ".transfer.lock", f"transfer table {path}"):
        table = read_transfer_table(path)
        done = set(zip(table["scenario"], table["run"], table["agent"], strict=True))
        jobs = []
        for reference in REFERENCE_AGENTS if references else ():
            todo = {n: t for n, t in targets.items() if (n, "", reference) not in done}
            if todo:
                jobs.append((None, reference, todo, episodes, seed))
        for run in map(os.fspath, runs):
            kind = read_run_record(run).get("kind")
            todo = {n: t for n, t in targets.items() if (n, run, kind) not in done}
            if todo:
                jobs.append((run, None, todo, episodes, seed))
        rows = table.to_dict("records")

        def save(new: list[dict[str, Any]]) -> None:
            rows.extend(new)
            frame = _sorted(pd.DataFrame(rows, columns=list(TRANSFER_COLUMNS)))
            atomic_write(path, lambda tmp: frame.to_csv(tmp, index=False))

        if workers == 1:
            for job in jobs:
                save(_task(job))
        else:
            context = multiprocessing.get_context(DEFAULT_START_METHOD)
            with ProcessPoolExecutor(workers, mp_context=context) as pool:
                for future in as_completed([pool.submit(_task, job) for job in jobs]):
                    save(future.result())
        return _sorted(pd.DataFrame(rows, columns=list(TRANSFER_COLUMNS)))


def _sorted(table: pd.DataFrame) -> pd.DataFrame:
    order = table.assign(_ref=table["experiment"] != "reference")
    order = order.sort_values(["scenario", "_ref", "experiment", "agent", "seed", "run"])
    return order.drop(columns="_ref").reset_index(drop=True)


def pooled(table: pd.DataFrame) -> pd.DataFrame:
    """Runs of one scenario, experiment and agent pooled: the mean over the runs that were driven
    and the standard error of the finish rate over them (NaN below two runs); ``runs`` counts the
    runs driven, ``not_run`` those the env refused."""
    keys = ["scenario", "experiment", "agent"]
    driven = table[table["note"] == ""]
    groups = driven.groupby(keys, sort=True)
    out = groups[["finish_rate", "collision_rate", "timeout_rate", "mean_speed_mps"]].mean()
    out["finish_rate_sem"] = groups["finish_rate"].agg(
        lambda s: s.std(ddof=1) / np.sqrt(len(s)) if len(s) > 1 else np.nan
    )
    out["runs"] = groups.size()
    refused = table[table["note"] != ""].groupby(keys).size().rename("not_run")
    out = out.reset_index().merge(refused.reset_index(), on=keys, how="outer")
    out["runs"] = out["runs"].fillna(0).astype(int)
    out["not_run"] = out["not_run"].fillna(0).astype(int)
    return out.sort_values(keys).reset_index(drop=True)


def plot_transfer(table: pd.DataFrame, path: str | os.PathLike[str]) -> Path:
    """The pooled finish rate of every experiment's agents and of the reference policies (rows)
    on every scenario (columns), the value and the runs behind it in each cell; a cell is empty
    where nothing was driven, "not run" where the env refused. PNG, written atomically."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    summary = pooled(table)
    summary["row"] = summary["experiment"] + " / " + summary["agent"]
    scenarios = list(dict.fromkeys(table["scenario"]))
    rows = sorted(dict.fromkeys(summary["row"]), key=lambda r: (r.startswith("reference"), r))
    grid = np.full((len(rows), len(scenarios)), np.nan)
    labels = [["" for _ in scenarios] for _ in rows]
    for _, r in summary.iterrows():
        i, j = rows.index(r["row"]), scenarios.index(r["scenario"])
        if r["runs"]:
            grid[i, j] = r["finish_rate"]
            runs = f"\n({r['runs']} runs)" if r["runs"] > 1 else ""
            labels[i][j] = f"{r['finish_rate']:.2f}{runs}"
        elif r["not_run"]:
            labels[i][j] = "not run"
    fig = Figure(figsize=(2.5 + 1.3 * len(scenarios), 1.2 + 0.55 * len(rows)))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    image = ax.imshow(grid, vmin=0.0, vmax=1.0, cmap="RdYlGn", aspect="auto")
    for i, j in np.ndindex(grid.shape):
        ax.text(j, i, labels[i][j], ha="center", va="center", fontsize=7)
    ax.set_xticks(range(len(scenarios)), scenarios, rotation=30, ha="right", fontsize=8)
    ax.set_yticks(range(len(rows)), rows, fontsize=8)
    ax.set_title("finish rate on each scenario (runs pooled; greedy, seeded episodes)", fontsize=9)
    fig.colorbar(image, ax=ax, fraction=0.03)
    fig.tight_layout()
    return atomic_write(Path(path), lambda tmp: fig.savefig(tmp, format="png", dpi=110))
