"""Fig. 5's curves from the runs' ``eval.csv`` files: running averages, mean +- SEM over seeds on
one time grid, the milestones beside the authors' numbers, and the figure (paper IV-C).

Aggregation (:func:`summarise_fig5`): the running average is applied to each run's own
evaluation times first; each run is then resampled onto the grid ``0, grid_step_s, ...,
budget_s`` by step interpolation: the value at grid time t is that of the run's last evaluation
at or before t (never a value measured later). An evaluation scheduled at k x ``eval_every_s``
happens at the first env step at or after that time, a few milliseconds late, so on a grid equal
to the schedule a point shows the previous evaluation: a lag of at most one evaluation period,
conservative. Grid times before a run's first evaluation (only t = 0) take the first evaluation;
grid times after its last evaluation (an unfinished run) are NaN for that run, and ``n_runs``
counts the runs measured at each time. Error of the mean: ``std(ddof=1) / sqrt(n)`` over the runs
(NaN for one run).

The same running averages are also resampled, by the same step rule, onto a grid of low-level
env steps (``0, grid_step_env_steps, ...``): the curves against experience rather than seconds,
which do not depend on how fast the machine is. ``fig5_runs.csv`` lists every run with the
machine it trained on; the curves of runs from different machines are not comparable on the time
axis, and :func:`summarise_fig5` warns when one experiment mixes them.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from sumo_merge.files import atomic_write
from sumo_merge.validation import is_real

from .config import Fig5Config
from .records import EVAL_COLUMNS, EVAL_FILE, read_run_record

log = logging.getLogger(__name__)

__all__ = [
    "AGENT_LABELS",
    "AUTHORS_FINISH_RATE",
    "AUTHORS_REPOSITORY",
    "ENV_STEP_SUMMARY_COLUMNS",
    "FIG5_CONFIG_FILE",
    "FIG5_ENV_STEP_SUMMARY_FILE",
    "FIG5_MILESTONES_FILE",
    "FIG5_PLOT_FILE",
    "FIG5_RUNS_FILE",
    "FIG5_SUMMARY_FILE",
    "LEFT_OUT_COLUMNS",
    "MILESTONES_S",
    "MILESTONE_COLUMNS",
    "PROFILES_PLOT_FILE",
    "PROFILES_SUMMARY_FILE",
    "PROFILE_COLUMNS",
    "PROFILE_FINISH_TARGET",
    "RUN_COLUMNS",
    "SUMMARY_COLUMNS",
    "Fig5Tables",
    "fig5_title",
    "has_evaluation_rows",
    "plot_fig5",
    "plot_fig5_experiments",
    "plot_profiles",
    "read_run_eval",
    "run_dir",
    "run_eval_rows",
    "running_average",
    "summarise_fig5",
    "summarise_profiles",
]

AGENT_LABELS: Mapping[str, str] = {"dqn": "flat DQN (baseline)", "hrl": "HRL (skills)"}
"""Legend labels of the agents."""

FIG5_CONFIG_FILE = "fig5_config.json"
FIG5_SUMMARY_FILE = "fig5_summary.csv"
FIG5_MILESTONES_FILE = "fig5_milestones.csv"
FIG5_ENV_STEP_SUMMARY_FILE = "fig5_summary_env_steps.csv"
FIG5_RUNS_FILE = "fig5_runs.csv"
FIG5_PLOT_FILE = "fig5.png"

MILESTONES_S: tuple[float, ...] = (40.0, 100.0, 200.0, 400.0)
"""Training times (s) of the milestone table: the three at which the authors' stored results are
compared (:data:`AUTHORS_FINISH_RATE`), and the end of the authors' 400 s runs."""
AUTHORS_FINISH_RATE: Mapping[str, Mapping[float, float]] = {
    "hrl": {40.0: 0.80, 100.0: 0.93, 200.0: 0.99},
    "dqn": {40.0: 0.21, 100.0: 0.41, 200.0: 0.72},
}
"""The authors' stored results (their env and machine, 10 runs each): finish rate
at 40 / 100 / 200 s of training, HRL with randomised skills and the flat DQN."""

AUTHORS_REPOSITORY = (
    "bilkentsyslab/Developing-Driving-Strategies-Efficiently-A-Skill-Based-Hierarchical-"
    "Reinforcement-Learning-Approach"
)
"""The authors' GitHub repository (CC0): their code, stored runs and skill checkpoints."""

SUMMARY_COLUMNS: tuple[str, ...] = (
    "agent",
    "training_time_s",
    "n_runs",
    "reward_mean",
    "reward_sem",
    "finish_rate_mean",
    "finish_rate_sem",
)
"""Columns of ``fig5_summary.csv``: per agent and grid time, the runs measured there and the mean
and error of the mean over them of the running-averaged mean episodic reward and finish rate."""
MILESTONE_COLUMNS: tuple[str, ...] = (
    "agent",
    "training_time_s",
    "n_runs",
    "finish_rate_mean",
    "finish_rate_sem",
    "authors_finish_rate",
)
"""Columns of ``fig5_milestones.csv``: the summary's finish rate (running-averaged, mean and SEM
over the runs) at each of :data:`MILESTONES_S` (NaN beyond the runs' training time) next to the
authors' number for that agent."""

ENV_STEP_SUMMARY_COLUMNS: tuple[str, ...] = ("agent", "env_steps", *SUMMARY_COLUMNS[2:])
"""Columns of ``fig5_summary_env_steps.csv``: as :data:`SUMMARY_COLUMNS`, on the grid of
low-level env steps (the running averages are still over ``running_average_s`` of training
time)."""
RUN_COLUMNS: tuple[str, ...] = (
    "agent",
    "seed",
    "cpu",
    "first_eval_env_steps_per_s",
    "evaluations",
    "training_time_s",
    "env_steps",
    "episodes",
    "wall_time_s",
)
"""Columns of ``fig5_runs.csv``, one row per run with evaluations: the CPU of the machine it
trained on (its ``config.json``; "unknown" for runs recorded before machines were); the env
steps per second of training time at its first evaluation after the first env step (NaN
without one), a speed index of the machine: before learning starts a run follows the same
trajectory for the same seed and settings on any machine, so two machines' indices of the same
run compare their speed even where both report the same CPU model; its number of evaluations,
and at its last evaluation the training time, low-level env steps, training episodes and the run's wall time
(training, checkpoints and snapshots; evaluation in other processes is not in it)."""
PROFILES_SUMMARY_FILE = "profiles_summary.csv"
PROFILES_PLOT_FILE = "profiles.png"
PROFILE_FINISH_TARGET = 0.95
"""Finish rate (running-averaged) whose first crossing is each run's "training time needed"
in the comparison of driver profiles (the reuse claim's question)."""
PROFILE_COLUMNS: tuple[str, ...] = (
    "profile",
    "agent",
    "n_runs",
    "runs_reaching_target",
    "time_to_target_s_mean",
    "time_to_target_s_sem",
    "mean_curve_time_to_target_s",
    "training_time_s_total",
    "final_finish_rate_mean",
    "final_finish_rate_sem",
)
"""Columns of ``profiles_summary.csv``, one row per driver profile and agent: the runs; how many
reached :data:`PROFILE_FINISH_TARGET` (their running average, at an evaluation), the mean and
error of the mean of the training time at which they first did (over the runs that did; NaN if
none), the first grid time at which the mean curve did (NaN: not reached), the training time of
all the runs together (s; what training every run of this agent for this profile cost), and the
mean +- SEM finish rate at the end of the budget."""
LEFT_OUT_COLUMNS: tuple[str, ...] = ("agent", "seed", "folder", "reason")
"""Columns of :attr:`Fig5Tables.left_out`: a run of the experiment that has no evaluation rows
and why (:func:`run_eval_rows`)."""
UNKNOWN_CPU = "unknown"
"""``cpu`` of a run whose record names no machine."""

_GRID_DECIMALS = 9
"""Grid times are rounded to this many decimals (0.6, not 0.6000000000000001)."""


def run_dir(out_dir: str | os.PathLike[str], agent: str, seed: int) -> Path:
    """The folder of one run: ``out_dir/<agent>/seed_<seed>``."""
    return Path(out_dir) / agent / f"seed_{int(seed)}"


# --------------------------------------------------------------------------------- aggregation
def running_average(
    times_s: Sequence[float] | np.ndarray,
    values: Sequence[float] | np.ndarray,
    window_s: float,
) -> np.ndarray:
    """Trailing running average over a time window (paper IV-C: "the last 15 seconds").

    Point i gets the mean of the values whose time lies in ``(times_s[i] - window_s,
    times_s[i]]``: the lower bound is exclusive, the upper inclusive (points at the same time as
    point i count, the point itself always does). Bounds are compared exactly, without a
    tolerance. Early points average over what exists since the start (fewer points).

    Parameters
    ----------
    times_s
        Non-decreasing times (s), finite.
    values
        One value per time.
    window_s
        Window length (s), > 0.

    Returns
    -------
    numpy.ndarray
        float64 array of the same length as ``values``.
    """
    t = np.asarray(times_s, dtype=float)
    v = np.asarray(values, dtype=float)
    if t.ndim != 1 or v.shape != t.shape:
        raise ValueError(
            f"times_s and values must be 1-d of the same length, got shapes {t.shape} and {v.shape}"
        )
    if not (is_real(window_s) and window_s > 0):
        raise ValueError(f"window_s = {window_s!r}: expected a finite number > 0")
    if not np.all(np.isfinite(t)):
        raise ValueError("times_s must be finite")
    if np.any(np.diff(t) < 0):
        raise ValueError("times_s must be non-decreasing")
    lo = np.searchsorted(t, t - window_s, side="right")  # first index with time > t_i - window
    hi = np.searchsorted(t, t, side="right")  # one past the last index with time <= t_i
    return np.array([v[a:b].mean() for a, b in zip(lo, hi, strict=True)], dtype=float)


def _grid(budget_s: float, step_s: float) -> np.ndarray:
    n = math.floor(budget_s / step_s + 1e-9)
    return np.round(np.arange(n + 1, dtype=float) * step_s, _GRID_DECIMALS)


def _step_resample(times_s: np.ndarray, values: np.ndarray, grid_s: np.ndarray) -> np.ndarray:
    """Value of the last time at or before each grid time; the first value before the first time;
    NaN after the last time."""
    index = np.searchsorted(times_s, grid_s, side="right") - 1
    out = values[np.clip(index, 0, len(values) - 1)].astype(float)
    out[grid_s > times_s[-1]] = np.nan
    return out


def _read_eval(path: Path) -> pd.DataFrame:
    try:
        df = pd.read_csv(path)
    except pd.errors.EmptyDataError:  # blank lines only: no header either
        return pd.DataFrame(columns=list(EVAL_COLUMNS))
    except (pd.errors.ParserError, UnicodeDecodeError) as exc:
        first_line = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
        raise ValueError(f"{path}: not a table of evaluation rows ({first_line})") from None
    missing = [c for c in ("training_time_s", "mean_episode_reward", "finish_rate") if c not in df]
    if missing:
        raise ValueError(f"{path}: missing column(s) {missing} (expected {list(EVAL_COLUMNS)})")
    return df.sort_values("training_time_s", kind="stable").reset_index(drop=True)


def run_eval_rows(folder: Path) -> tuple[pd.DataFrame | None, str]:
    """A run folder's evaluation rows, or None and why it has none: ``"no eval.csv"``,
    ``"eval.csv is empty (0 bytes)"`` or ``"eval.csv has its header but no rows"`` (a run
    resumed from scratch, or whose rows were all discarded). The reason is ``""`` with rows.
    ``ValueError`` naming the file when it is not a table of evaluation rows."""
    path = folder / EVAL_FILE
    if not path.is_file():
        return None, f"no {EVAL_FILE}"
    if path.stat().st_size == 0:
        return None, f"{EVAL_FILE} is empty (0 bytes)"
    df = _read_eval(path)
    if df.empty:
        return None, f"{EVAL_FILE} has its header but no rows"
    return df, ""


def read_run_eval(folder: Path) -> pd.DataFrame | None:
    """A run folder's evaluation rows, None when it has no ``eval.csv`` or no rows yet
    (:func:`run_eval_rows` says which)."""
    return run_eval_rows(folder)[0]


def has_evaluation_rows(out_dir: str | os.PathLike[str], config: Fig5Config) -> bool:
    """Whether any run of ``config`` under ``out_dir`` (``<agent>/seed_<k>``) has an evaluation
    row: what :func:`summarise_fig5` needs to summarise that folder."""
    return any(
        read_run_eval(run_dir(out_dir, agent, seed)) is not None
        for agent in config.agents
        for seed in config.seeds
    )


def _first_eval_speed(df: pd.DataFrame) -> float:
    """Env steps per second of training time at a run's first evaluation after its first env step
    (the speed index of ``fig5_runs.csv``); NaN without one."""
    started = df[df["env_steps"] > 0]
    if started.empty:
        return float("nan")
    first = started.iloc[0]
    return float(first["env_steps"] / first["training_time_s"])


def _counts_env_steps(df: pd.DataFrame) -> bool:
    """Whether a run's rows count its env steps: runs imported from records that do not (the
    authors' stored high-level runs count decisions only) leave the column empty, and are left
    out of the curves against env steps."""
    return bool(df["env_steps"].notna().all())


def _count(value: Any) -> int | None:
    """An ``eval.csv`` count as an int, None where the run's records do not hold it."""
    return None if pd.isna(value) else int(value)


def _mean_sem(stack: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per column of a (runs x times) array with NaN gaps: count, mean, std(ddof=1)/sqrt(n)."""
    ok = ~np.isnan(stack)
    n = ok.sum(axis=0)
    total = np.where(ok, stack, 0.0).sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(n > 0, total / np.maximum(n, 1), np.nan)
        dev2 = np.where(ok, (stack - mean) ** 2, 0.0).sum(axis=0)
        sem = np.where(n > 1, np.sqrt(dev2 / np.maximum(n - 1, 1)) / np.sqrt(n), np.nan)
    return n, mean, sem


@dataclass(frozen=True)
class Fig5Tables:
    """What :func:`summarise_fig5` writes: the curves against training time and against env
    steps, the milestones and the runs."""

    time: pd.DataFrame
    """``fig5_summary.csv`` (:data:`SUMMARY_COLUMNS`)."""
    env_steps: pd.DataFrame
    """``fig5_summary_env_steps.csv`` (:data:`ENV_STEP_SUMMARY_COLUMNS`)."""
    milestones: pd.DataFrame
    """``fig5_milestones.csv`` (:data:`MILESTONE_COLUMNS`)."""
    runs: pd.DataFrame
    """``fig5_runs.csv`` (:data:`RUN_COLUMNS`)."""
    left_out: pd.DataFrame = dataclasses.field(
        default_factory=lambda: pd.DataFrame(columns=list(LEFT_OUT_COLUMNS))
    )
    """The experiment's runs without evaluation rows, left out of the curves
    (:data:`LEFT_OUT_COLUMNS`); not written to a file (each is logged), counted in the figure's
    legend."""


def _run_cpu(folder: Path) -> str:
    machine = read_run_record(folder).get("machine")
    if isinstance(machine, Mapping) and isinstance(machine.get("cpu"), str):
        return machine["cpu"]
    return UNKNOWN_CPU


def _statistics_frame(
    agent: str, x_name: str, x: np.ndarray, curves: Mapping[str, list[np.ndarray]]
) -> pd.DataFrame:
    n, reward_mean, reward_sem = _mean_sem(np.vstack(curves["reward"]))
    _, finish_mean, finish_sem = _mean_sem(np.vstack(curves["finish_rate"]))
    return pd.DataFrame(
        {
            "agent": agent,
            x_name: x,
            "n_runs": n,
            "reward_mean": reward_mean,
            "reward_sem": reward_sem,
            "finish_rate_mean": finish_mean,
            "finish_rate_sem": finish_sem,
        }
    )


def summarise_fig5(out_dir: str | os.PathLike[str], config: Fig5Config) -> Fig5Tables:
    """Aggregate the runs of the experiment into the curves of Fig. 5 and write the tables.

    For each agent of ``config.agents`` and seed of ``config.seeds`` with a non-empty
    ``out_dir/<agent>/seed_<k>/eval.csv``: the running average (:func:`running_average`,
    ``config.running_average_s``) of ``mean_episode_reward`` and ``finish_rate`` at the run's
    evaluation times, step-resampled onto ``0, grid_step_s, ..., budget_s`` and onto
    ``0, grid_step_env_steps, ...`` up to the largest env-step count of any run (see the module
    docstring); then per agent and grid point the number of runs measured there, the mean and
    the error of the mean (``std(ddof=1) / sqrt(n)``, NaN for n = 1) over those runs. Runs
    without evaluation rows (no ``eval.csv``, an empty one, or its header alone:
    :func:`run_eval_rows`) are left out, so that a partial experiment can be summarised, but not
    silently: a warning names each and why, another counts them per agent, the tables list them
    (:attr:`Fig5Tables.left_out`) and the figure's legend counts them; runs whose
    ``env_steps`` column is empty (imported records that do not count them, such as the authors'
    stored high-level runs) are on the time grid only.

    Writes, atomically, ``out_dir/fig5_summary.csv`` (:data:`SUMMARY_COLUMNS`),
    ``fig5_summary_env_steps.csv`` (:data:`ENV_STEP_SUMMARY_COLUMNS`), ``fig5_milestones.csv``
    (:data:`MILESTONE_COLUMNS`: the same statistics of the finish rate at exactly 40, 100, 200
    and 400 s, by the same step rule, NaN beyond the runs' last evaluation, with the authors'
    numbers where they give one) and ``fig5_runs.csv`` (:data:`RUN_COLUMNS`). Logs a warning
    when the runs come from more than one CPU model and an agent's training clock is one a
    machine bends (CPU or wall time; not ``"modelled"``).

    Parameters
    ----------
    out_dir
        The experiment's folder (:func:`run_fig5`).
    config
        The experiment (agents, seeds, budget, window, grids).

    Returns
    -------
    Fig5Tables
        The four tables, sorted by agent (in ``config.agents`` order), then time, env steps or
        seed.

    Raises
    ------
    FileNotFoundError
        If no run has evaluation rows.
    """
    out = Path(out_dir)
    grid = _grid(config.budget_s, config.resolved_grid_step_s)
    milestones = np.asarray(MILESTONES_S, dtype=float)
    runs: list[tuple[str, int, pd.DataFrame, np.ndarray, np.ndarray]] = []
    run_rows, left_out = [], []
    for agent in config.agents:
        for seed in config.seeds:
            folder = run_dir(out, agent, seed)
            df, reason = run_eval_rows(folder)
            if df is None:
                log.warning("%s: left out of the summary: %s", folder, reason)
                left_out.append(
                    {"agent": agent, "seed": seed, "folder": str(folder), "reason": reason}
                )
                continue
            t = df["training_time_s"].to_numpy(dtype=float)
            reward = running_average(t, df["mean_episode_reward"], config.running_average_s)
            finish = running_average(t, df["finish_rate"], config.running_average_s)
            runs.append((agent, seed, df, reward, finish))
            last = df.iloc[-1]
            run_rows.append(
                {
                    "agent": agent,
                    "seed": seed,
                    "cpu": _run_cpu(folder),
                    "first_eval_env_steps_per_s": _first_eval_speed(df),
                    "evaluations": len(df),
                    "training_time_s": last["training_time_s"],
                    "env_steps": _count(last["env_steps"]),
                    "episodes": _count(last["episodes"]),
                    "wall_time_s": last["wall_time_s"],
                }
            )
    if not runs:
        raise FileNotFoundError(
            f"no evaluation rows under {out} for agents {list(config.agents)} and seeds "
            f"{list(config.seeds)} (expected <agent>/seed_<k>/{EVAL_FILE})"
        )
    step = config.grid_step_env_steps
    counted = [df for _, _, df, _, _ in runs if _counts_env_steps(df)]
    max_steps = max((int(df["env_steps"].iloc[-1]) for df in counted), default=0)
    step_grid = np.arange(max_steps // step + 1, dtype=np.int64) * step
    time_frames, step_frames, milestone_rows = [], [], []
    for agent in config.agents:
        mine = [r for r in runs if r[0] == agent]
        if not mine:
            continue
        by_time: dict[str, list[np.ndarray]] = {"reward": [], "finish_rate": []}
        by_steps: dict[str, list[np.ndarray]] = {"reward": [], "finish_rate": []}
        at_milestones: list[np.ndarray] = []
        for _, _, df, reward, finish in mine:
            t = df["training_time_s"].to_numpy(dtype=float)
            by_time["reward"].append(_step_resample(t, reward, grid))
            by_time["finish_rate"].append(_step_resample(t, finish, grid))
            at_milestones.append(_step_resample(t, finish, milestones))
            if _counts_env_steps(df):
                steps = df["env_steps"].to_numpy(dtype=float)
                by_steps["reward"].append(_step_resample(steps, reward, step_grid))
                by_steps["finish_rate"].append(_step_resample(steps, finish, step_grid))
        time_frames.append(_statistics_frame(agent, "training_time_s", grid, by_time))
        if by_steps["reward"]:
            step_frames.append(_statistics_frame(agent, "env_steps", step_grid, by_steps))
        m_n, m_mean, m_sem = _mean_sem(np.vstack(at_milestones))
        for k, time_s in enumerate(MILESTONES_S):
            milestone_rows.append(
                {
                    "agent": agent,
                    "training_time_s": time_s,
                    "n_runs": int(m_n[k]),
                    "finish_rate_mean": m_mean[k],
                    "finish_rate_sem": m_sem[k],
                    "authors_finish_rate": AUTHORS_FINISH_RATE[agent].get(time_s, math.nan),
                }
            )
    tables = Fig5Tables(
        time=pd.concat(time_frames, ignore_index=True)[list(SUMMARY_COLUMNS)],
        env_steps=(
            pd.concat(step_frames, ignore_index=True)[list(ENV_STEP_SUMMARY_COLUMNS)]
            if step_frames
            else pd.DataFrame(columns=list(ENV_STEP_SUMMARY_COLUMNS))
        ),
        milestones=pd.DataFrame(milestone_rows, columns=list(MILESTONE_COLUMNS)),
        runs=pd.DataFrame(run_rows, columns=list(RUN_COLUMNS)).astype(
            {"env_steps": "Int64", "episodes": "Int64"}
        ),
        left_out=pd.DataFrame(left_out, columns=list(LEFT_OUT_COLUMNS)),
    )
    for agent in config.agents:
        n_left = sum(row["agent"] == agent for row in left_out)
        if n_left:
            log.warning(
                "%s: the %s curves average %d of the experiment's %d runs (%d left out)",
                out,
                agent,
                len(config.seeds) - n_left,
                len(config.seeds),
                n_left,
            )
    for name, frame in (
        (FIG5_SUMMARY_FILE, tables.time),
        (FIG5_ENV_STEP_SUMMARY_FILE, tables.env_steps),
        (FIG5_MILESTONES_FILE, tables.milestones),
        (FIG5_RUNS_FILE, tables.runs),
    ):
        atomic_write(out / name, lambda tmp, frame=frame: frame.to_csv(tmp, index=False))
    cpus = sorted(set(tables.runs["cpu"]))
    bent = [a for a in config.agents if config.template(a).training_clock != "modelled"]
    if len(cpus) > 1 and bent:  # the modelled clock counts work: no machine bends it
        log.warning(
            "%s: the runs trained on %d different machines (%s; see %s): their curves are not "
            "comparable on the time axis",
            out,
            len(cpus),
            ", ".join(cpus),
            FIG5_RUNS_FILE,
        )
    return tables


# ------------------------------------------------------------------------------------ plotting
FIGURE_SIZE_IN = (12.0, 7.0)
FIGURE_DPI = 120
BAND_ALPHA = 0.25
GRID_ALPHA = 0.3
AGENT_COLORS: Mapping[str, str] = {"hrl": "tab:blue", "dqn": "tab:orange"}


def fig5_title(agents: Sequence[str]) -> str:
    """Fig. 5's default title, naming the agents drawn: the paper's pair as "HRL and baseline",
    a single agent by its legend label (an experiment of high levels only has no baseline)."""
    if set(agents) == {"hrl", "dqn"}:
        who = "HRL and baseline"
    else:
        who = " and ".join(AGENT_LABELS.get(a, a) for a in agents)
    return f"{who}: reward and finish rate (mean ± SEM over runs)"


def plot_fig5(
    tables: Fig5Tables,
    path: str | os.PathLike[str],
    *,
    running_average_s: float | None = None,
    title: str | None = None,
) -> Path:
    """Draw Fig. 5: average episodic reward and finish rate of both agents, against training time
    (left, the paper's axis) and against low-level env steps (right).

    One line per agent (the mean over runs) with a shaded band of mean +- error of the mean; the
    legend gives the number of runs, and of the runs left out for want of evaluation rows. Against env steps a curve is drawn only where all of the
    agent's runs are measured (runs reach different step counts in the same time; a tail over
    fewer runs would jump). PNG, drawn on a matplotlib ``Figure`` (Agg, no pyplot state) and
    written atomically.

    Parameters
    ----------
    tables
        :func:`summarise_fig5`'s tables.
    path
        PNG destination.
    running_average_s
        The running-average window, for the axis labels (None: not mentioned).
    title
        Figure title (default: :func:`fig5_title` of the agents drawn).

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    return plot_fig5_experiments(
        [("", tables)], path, running_average_s=running_average_s, title=title
    )


EXPERIMENT_LINE_STYLES: tuple[str, ...] = ("-", "--", ":", "-.")
"""Line style of each experiment in :func:`plot_fig5_experiments`, in order."""


def plot_fig5_experiments(
    experiments: Sequence[tuple[str, Fig5Tables]],
    path: str | os.PathLike[str],
    *,
    running_average_s: float | None = None,
    title: str | None = None,
) -> Path:
    """:func:`plot_fig5` of several experiments in one figure, to compare their curves.

    ``experiments`` are ``(label, tables)`` pairs: an agent keeps its colour in every
    experiment, each experiment has its own line style (:data:`EXPERIMENT_LINE_STYLES`, at most
    that many experiments) and its label after the agent's in the legend (none when empty). An
    agent an experiment has no env-step counts for is left out of its env-step panels.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    if not 1 <= len(experiments) <= len(EXPERIMENT_LINE_STYLES):
        raise ValueError(
            f"{len(experiments)} experiments: expected 1 to {len(EXPERIMENT_LINE_STYLES)}"
        )
    for label, tables in experiments:
        where = f"experiment {label!r}: " if label else ""
        for name, frame, columns in (
            ("time", tables.time, SUMMARY_COLUMNS),
            ("env_steps", tables.env_steps, ENV_STEP_SUMMARY_COLUMNS),
        ):
            missing = [c for c in columns if c not in frame.columns]
            if missing:
                raise ValueError(
                    f"{where}summary {name!r} lacks column(s) {missing} (expected {list(columns)})"
                )
            if frame.empty:
                raise ValueError(f"{where}summary {name!r} is empty: nothing to plot")
    fig = Figure(figsize=FIGURE_SIZE_IN, dpi=FIGURE_DPI)
    FigureCanvasAgg(fig)
    axes = fig.subplots(2, 2, sharex="col", sharey="row")
    drawn: list[str] = []
    for (experiment, tables), style in zip(experiments, EXPERIMENT_LINE_STYLES, strict=False):
        summary = tables.time
        order = [a for a in ("hrl", "dqn") if a in set(summary["agent"])]
        order += [a for a in dict.fromkeys(summary["agent"]) if a not in order]
        drawn += [a for a in order if a not in drawn]
        for column, (frame, x_name) in enumerate(
            ((tables.time, "training_time_s"), (tables.env_steps, "env_steps"))
        ):
            for agent in order:
                rows = frame[frame["agent"] == agent].sort_values(x_name)
                if rows.empty:  # no env-step counts for this agent's runs
                    continue
                n_max = int(rows["n_runs"].max())
                if column == 1:
                    rows = rows[rows["n_runs"] == n_max]
                x = rows[x_name].to_numpy(dtype=float)
                color = AGENT_COLORS.get(agent)
                label = f"{AGENT_LABELS.get(agent, agent)}, {n_max} run{'s' if n_max != 1 else ''}"
                n_left = int((tables.left_out["agent"] == agent).sum())
                if n_left:
                    label += f" ({n_left} left out: no evaluation rows)"
                if experiment:
                    label += f", {experiment}"
                for row, stat in enumerate(("reward", "finish_rate")):
                    mean = rows[f"{stat}_mean"].to_numpy(dtype=float)
                    sem = np.nan_to_num(rows[f"{stat}_sem"].to_numpy(dtype=float), nan=0.0)
                    ax = axes[row, column]
                    (line,) = ax.plot(
                        x, mean, color=color, linewidth=1.5, linestyle=style, label=label
                    )
                    ax.fill_between(
                        x,
                        mean - sem,
                        mean + sem,
                        color=line.get_color(),
                        alpha=BAND_ALPHA,
                        linewidth=0,
                    )
    suffix = f"\n(running mean over {running_average_s:g} s)" if running_average_s else ""
    axes[0, 0].set_ylabel(f"average episodic reward [-]{suffix}")
    axes[1, 0].set_ylabel(f"finish rate [-]{suffix}")
    axes[1, 0].set_ylim(-0.02, 1.02)
    axes[1, 0].set_xlabel("training time [s]")
    axes[1, 1].set_xlabel("low-level env steps [-]")
    axes[0, 1].set_title("against env steps", fontsize=9)
    axes[0, 0].set_title("against training time", fontsize=9)
    for ax in axes.flat:
        ax.grid(True, alpha=GRID_ALPHA)
        ax.legend(loc="best", fontsize=7)
    fig.suptitle(title if title is not None else fig5_title(drawn))
    fig.tight_layout()
    return atomic_write(Path(path), lambda tmp: fig.savefig(tmp, format="png"))


# --------------------------------------------------------------------------- driver profiles
def _time_to_target(times_s: np.ndarray, finish: np.ndarray, target: float) -> float:
    reached = np.flatnonzero(finish >= target - 1e-12)
    return float(times_s[reached[0]]) if reached.size else math.nan


def summarise_profiles(out_dir: str | os.PathLike[str], config: Fig5Config) -> pd.DataFrame:
    """Compare the driver profiles of an experiment with ``config.profiles``: per profile and
    agent, the training time its runs needed to reach :data:`PROFILE_FINISH_TARGET` and what all
    of them cost (:data:`PROFILE_COLUMNS`), from each part's runs
    (``out_dir/<profile>/<agent>/seed_<k>/eval.csv``) and summary (``fig5_summary.csv``, written
    by :func:`summarise_fig5` first). Writes ``out_dir/profiles_summary.csv`` atomically."""
    out = Path(out_dir)
    rows = []
    for profile in config.profiles:
        label = Fig5Config.profile_label(profile)
        part = out / label
        summary = pd.read_csv(part / FIG5_SUMMARY_FILE)
        for agent in config.agents:
            times, totals, finals = [], [], []
            for seed in config.seeds:
                df = read_run_eval(run_dir(part, agent, seed))
                if df is None:
                    continue
                t = df["training_time_s"].to_numpy(dtype=float)
                finish = running_average(t, df["finish_rate"], config.running_average_s)
                times.append(_time_to_target(t, finish, PROFILE_FINISH_TARGET))
                totals.append(float(t[-1]))
                finals.append(float(finish[-1]))
            if not totals:
                continue
            reached = np.array([x for x in times if not math.isnan(x)], dtype=float)
            _, t_mean, t_sem = (
                _mean_sem(reached[:, None]) if reached.size else ([0], [math.nan], [math.nan])
            )
            _, f_mean, f_sem = _mean_sem(np.array(finals, dtype=float)[:, None])
            curve = summary[summary["agent"] == agent].sort_values("training_time_s")
            rows.append(
                {
                    "profile": label,
                    "agent": agent,
                    "n_runs": len(totals),
                    "runs_reaching_target": int(reached.size),
                    "time_to_target_s_mean": float(t_mean[0]),
                    "time_to_target_s_sem": float(t_sem[0]),
                    "mean_curve_time_to_target_s": _time_to_target(
                        curve["training_time_s"].to_numpy(dtype=float),
                        curve["finish_rate_mean"].to_numpy(dtype=float),
                        PROFILE_FINISH_TARGET,
                    ),
                    "training_time_s_total": float(sum(totals)),
                    "final_finish_rate_mean": float(f_mean[0]),
                    "final_finish_rate_sem": float(f_sem[0]),
                }
            )
    table = pd.DataFrame(rows, columns=list(PROFILE_COLUMNS))
    atomic_write(out / PROFILES_SUMMARY_FILE, lambda tmp: table.to_csv(tmp, index=False))
    return table


def plot_profiles(out_dir: str | os.PathLike[str], config: Fig5Config) -> Path:
    """``out_dir/profiles.png``: the finish rate against training time of both agents, one panel
    per driver profile (from each part's ``fig5_summary.csv``), with the target of
    :data:`PROFILE_FINISH_TARGET` dashed; written atomically."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    out = Path(out_dir)
    labels = [Fig5Config.profile_label(p) for p in config.profiles]
    if not labels:
        raise ValueError("the experiment has no driver profiles to compare")
    fig = Figure(figsize=(4.0 * len(labels), 3.6), dpi=FIGURE_DPI)
    FigureCanvasAgg(fig)
    axes = np.atleast_1d(fig.subplots(1, len(labels), sharey=True))
    for ax, label in zip(axes, labels, strict=True):
        summary = pd.read_csv(out / label / FIG5_SUMMARY_FILE)
        for agent in [a for a in ("hrl", "dqn") if a in set(summary["agent"])]:
            rows = summary[summary["agent"] == agent].sort_values("training_time_s")
            t = rows["training_time_s"].to_numpy(dtype=float)
            mean = rows["finish_rate_mean"].to_numpy(dtype=float)
            sem = np.nan_to_num(rows["finish_rate_sem"].to_numpy(dtype=float), nan=0.0)
            n_max = int(rows["n_runs"].max())
            (line,) = ax.plot(
                t,
                mean,
                color=AGENT_COLORS.get(agent),
                linewidth=1.5,
                label=f"{AGENT_LABELS.get(agent, agent)}, {n_max} runs",
            )
            ax.fill_between(t, mean - sem, mean + sem, color=line.get_color(), alpha=BAND_ALPHA)
        ax.axhline(PROFILE_FINISH_TARGET, color="grey", linestyle="--", linewidth=0.8)
        ax.set_title(f"profile {label!r}", fontsize=9)
        ax.set_xlabel("training time [s]")
        ax.set_ylim(-0.02, 1.02)
        ax.grid(True, alpha=GRID_ALPHA)
        ax.legend(loc="lower right", fontsize=7)
    axes[0].set_ylabel(f"finish rate [-]\n(running mean over {config.running_average_s:g} s)")
    fig.tight_layout()
    path = out / PROFILES_PLOT_FILE
    return atomic_write(path, lambda tmp: fig.savefig(tmp, format="png"))
