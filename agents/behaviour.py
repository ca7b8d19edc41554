"""What trained agents do, side by side: one row of driving behaviour per run, and runs pooled.

For the "one skill set, many drivers" experiment: agents trained under different driver reward
profiles (``sumo_merge/profiles``) must be shown to drive differently, or not. Every run is
evaluated greedily (:func:`agents.diagnostics.evaluate`, with the kind, actions or skill set of
its ``config.json``) on the same seeded episodes, by default on the scenario it was trained on.

* :func:`behaviour_episodes`: the episodes of every run, one row each
  (:data:`sumo_merge.EPISODE_COLUMNS` beside the run's kind, seed and driver profile).
* :func:`summarise_runs` / :func:`behaviour_summary`: one row per run
  (:data:`BEHAVIOUR_COLUMNS`): rates, merge position, speed, time headway after the merge, episode
  time, return and each unweighted reward term, each as a mean over the run's episodes with its
  standard error over those episodes.
* :func:`aggregate_runs`: the runs of one kind and profile pooled (the seeds): the mean over runs
  of each run's value and its standard error over the runs.
* :func:`write_behaviour`: the three tables as CSV files, each written atomically.
* :func:`skills_by_profile`: each skill of a skill set alone, with its return under every driver
  profile's reward: what a high level over that set can reach for each profile by finding one
  skill, and whether the profiles' best skills differ at all.
* :func:`skill_choices`: which skills each trained high level picks, on the same episodes: the
  share of its decisions that went to each skill (does it use the skill that drives best alone,
  or another, or a mix?).

Standard error everywhere: ``std(ddof=1) / sqrt(n)`` over the n values that exist (a rate's over
its 0/1 outcomes), NaN when n < 2, as the curves of :mod:`agents.curves`. The ``sem_over``
column of each table says whether n counts episodes or runs.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from sumo_merge import EPISODE_COLUMNS, RewardWeights, ScenarioConfig, load_profile, profile_names
from sumo_merge.episodes import REWARD_TERM_COLUMNS, run_episode
from sumo_merge.files import atomic_write
from sumo_merge.reward import REWARD_TERMS
from sumo_merge.validation import is_int

from .config import HrlConfig
from .diagnostics import evaluate
from .dqn import load_greedy_policy
from .evaluation import run_policy_episodes
from .records import (
    CONFIG_FILE,
    MODEL_FILE,
    POLICY_FILE,
    agent_config_from_record,
    final_policy_file,
    read_run_record,
    run_scenario,
)
from .skill_set import SkillSet
from .train import agent_env_fn

__all__ = [
    "BEHAVIOUR_BY_PROFILE_COLUMNS",
    "BEHAVIOUR_BY_PROFILE_FILE",
    "BEHAVIOUR_COLUMNS",
    "BEHAVIOUR_EPISODES",
    "BEHAVIOUR_EPISODES_FILE",
    "BEHAVIOUR_FILE",
    "BEHAVIOUR_SEED",
    "SKILLS_BY_PROFILE_FILE",
    "SKILL_CHOICES_COLUMNS",
    "SKILL_CHOICES_FILE",
    "aggregate_runs",
    "behaviour_episodes",
    "behaviour_summary",
    "profile_of",
    "skill_choices",
    "skills_by_profile",
    "summarise_runs",
    "write_behaviour",
    "write_skill_choices",
]

BEHAVIOUR_EPISODES = 20
"""Default number of greedy episodes per run."""
BEHAVIOUR_SEED = 100_000
"""Default seed of the first episode (episode k: seed + k), as ``sumo-merge evaluate``'s."""
BEHAVIOUR_EPISODES_FILE = "behaviour_episodes.csv"
"""Every episode of every run (:func:`behaviour_episodes`)."""
BEHAVIOUR_FILE = "behaviour.csv"
"""One row per run (:func:`summarise_runs`)."""
BEHAVIOUR_BY_PROFILE_FILE = "behaviour_by_profile.csv"
"""One row per kind and profile, the runs pooled (:func:`aggregate_runs`)."""
SKILLS_BY_PROFILE_FILE = "skills_by_profile.csv"
"""One row per skill of the high level's skill set (:func:`skills_by_profile`)."""
SKILL_CHOICES_FILE = "skill_choices.csv"
"""One row per high-level run and skill (:func:`skill_choices`)."""
CUSTOM_PROFILE = "custom"
"""Profile name of reward weights that match no shipped driver profile."""

WEIGHT_COLUMNS: tuple[str, ...] = tuple(f"w_{term}" for term in REWARD_TERMS)
"""The training scenario's reward weights, ``w_<term>`` for each reward term."""
RUN_COLUMNS: tuple[str, ...] = (
    "run",
    "kind",
    "run_seed",
    "profile",
    *WEIGHT_COLUMNS,
    "eval_profile",
)
"""What identifies a run: its folder, kind (``dqn`` | ``hrl``), seed (``config.json``), the
driver profile and reward weights it was trained with, and the profile of the evaluation
scenario's weights (the training one's unless a scenario was given)."""

METRICS: dict[str, str] = {
    "finish_rate": "finished",
    "collision_rate": "collision",
    "merge_rate": "merged",
    "mean_merge_x_m": "merge_x_m",
    "mean_speed_mps": "mean_speed_mps",
    "mean_time_headway_after_merge_s": "mean_time_headway_after_merge_s",
    "mean_episode_time_s": "episode_time_s",
    "mean_reward": "reward",
    **{f"mean_{column}": column for column in REWARD_TERM_COLUMNS},
}
"""Each per-run metric and the episode column (:data:`sumo_merge.EPISODE_COLUMNS`) it averages:
rates are the share of episodes that finished / collided / ended merged; ``mean_merge_x_m`` over
the episodes with a merge position, ``mean_time_headway_after_merge_s`` over those with a
headway (merged with a car ahead); ``mean_reward`` is the return under the evaluation scenario's
weights, ``mean_reward_<term>`` the unweighted per-episode sum of that term."""

_METRIC_COLUMNS: tuple[str, ...] = tuple(c for m in METRICS for c in (m, f"{m}_sem"))

BEHAVIOUR_COLUMNS: tuple[str, ...] = (
    *RUN_COLUMNS,
    "episodes",
    "first_seed",
    "merge_episodes",
    "headway_episodes",
    "sem_over",
    *_METRIC_COLUMNS,
)
"""Columns of :func:`summarise_runs`: :data:`RUN_COLUMNS`; ``episodes`` and ``first_seed``
(episode k reset with ``first_seed + k``); ``merge_episodes`` / ``headway_episodes`` (how many
episodes have a merge position / a headway); ``sem_over`` ("episodes"); then each of
:data:`METRICS` and its ``_sem`` (standard error over the episodes)."""

GROUP_COLUMNS: tuple[str, ...] = ("kind", "profile", *WEIGHT_COLUMNS, "eval_profile")
"""What :func:`aggregate_runs` pools runs by."""

BEHAVIOUR_BY_PROFILE_COLUMNS: tuple[str, ...] = (
    *GROUP_COLUMNS,
    "runs",
    "run_seeds",
    "episodes",
    "sem_over",
    *_METRIC_COLUMNS,
)
"""Columns of :func:`aggregate_runs`: :data:`GROUP_COLUMNS`; ``runs`` and ``run_seeds`` (the
runs pooled, their seeds space-separated); ``episodes`` (per run); ``sem_over`` ("runs"); then
each of :data:`METRICS` (the mean over runs of the runs' values) and its ``_sem`` (standard error
over the runs)."""


def profile_of(weights: RewardWeights) -> str:
    """The name of the shipped driver profile with exactly these weights, else "custom"."""
    for name in profile_names():
        if load_profile(name) == weights:
            return name
    return CUSTOM_PROFILE


def _mean_sem(values: Any) -> tuple[float, float, int]:
    """Mean, standard error (``std(ddof=1) / sqrt(n)``, NaN for n < 2) and n of the non-NaN
    values."""
    array = np.asarray(values, dtype=float)
    array = array[~np.isnan(array)]
    n = int(array.size)
    if n == 0:
        return math.nan, math.nan, 0
    sem = float(np.std(array, ddof=1) / math.sqrt(n)) if n > 1 else math.nan
    return float(np.mean(array)), sem, n


def _run_folder(folder: str | os.PathLike[str]) -> Path:
    """The folder, checked to hold a trained run (its final policy, ``policy.npz`` or
    ``model.zip``, and ``config.json``)."""
    path = Path(folder)
    if final_policy_file(path) is None:
        raise FileNotFoundError(
            f"{path}: no {MODEL_FILE} or {POLICY_FILE} (expected the output folder of train-dqn "
            "or train-hrl)"
        )
    if not (path / CONFIG_FILE).is_file():
        raise FileNotFoundError(
            f"{path}: no {CONFIG_FILE} (expected the output folder of train-dqn or train-hrl)"
        )
    return path


def _checked_run_folders(
    run_folders: Sequence[str | os.PathLike[str]], episodes: int, seed: int
) -> list[Path]:
    """The run folders, each checked by :func:`_run_folder`, after checking that they are a
    non-empty list and that ``episodes`` (>= 1) and ``seed`` (>= 0) are valid."""
    if isinstance(run_folders, str | os.PathLike) or not run_folders:
        raise ValueError(f"run_folders = {run_folders!r}: expected a list of run folders")
    if not is_int(episodes) or episodes < 1:
        raise ValueError(f"episodes = {episodes!r}: expected an integer >= 1")
    if not is_int(seed) or seed < 0:
        raise ValueError(f"seed = {seed!r}: expected an integer >= 0")
    return [_run_folder(f) for f in run_folders]


def _run_seed(record: dict[str, Any]) -> Any:
    """The seed a run's ``config.json`` record gives (top level, or in its config)."""
    return record.get("seed", record.get("config", {}).get("seed"))


def _run_facts(folder: Path, scenario: ScenarioConfig | None) -> dict[str, Any]:
    """The :data:`RUN_COLUMNS` of a run folder."""
    record = read_run_record(folder)
    trained = run_scenario(folder)
    return {
        "run": str(folder),
        "kind": record.get("kind"),
        "run_seed": _run_seed(record),
        "profile": profile_of(trained.reward),
        **{f"w_{term}": float(getattr(trained.reward, term)) for term in REWARD_TERMS},
        "eval_profile": profile_of((scenario or trained).reward),
    }


def behaviour_episodes(
    run_folders: Sequence[str | os.PathLike[str]],
    scenario: ScenarioConfig | None = None,
    episodes: int = BEHAVIOUR_EPISODES,
    seed: int = BEHAVIOUR_SEED,
    *,
    start_method: str | None = None,
) -> pd.DataFrame:
    """Greedy episodes of every run on the same seeds: episode k of every run is reset with
    ``seed + k``.

    Parameters
    ----------
    run_folders
        Output folders of ``train-dqn`` / ``train-hrl`` (``config.json`` and ``policy.npz`` or
        ``model.zip``); all are checked before any episode runs.
    scenario
        The evaluation scenario of every run; None: each run's own training scenario.
    episodes, seed
        Episodes per run (>= 1) and the seed of the first one (>= 0).
    start_method
        As :func:`agents.diagnostics.evaluate`: None runs the episodes in this process.

    Returns
    -------
    pandas.DataFrame
        One row per episode: :data:`RUN_COLUMNS`, then :data:`sumo_merge.EPISODE_COLUMNS`.
    """
    folders = _checked_run_folders(run_folders, episodes, seed)
    seen: set[Path] = set()
    for folder in folders:
        if folder.resolve() in seen:
            raise ValueError(f"run folder {folder} is given twice: expected each run once")
        seen.add(folder.resolve())
    facts = [_run_facts(folder, scenario) for folder in folders]
    frames = []
    for folder, run in zip(folders, facts, strict=True):
        policy_file = final_policy_file(folder)
        df = evaluate(policy_file, scenario, episodes, int(seed), start_method=start_method)
        for column in reversed(RUN_COLUMNS):
            df.insert(0, column, run[column])
        frames.append(df)
    return pd.concat(frames, ignore_index=True)[[*RUN_COLUMNS, *EPISODE_COLUMNS]]


def summarise_runs(episodes: pd.DataFrame) -> pd.DataFrame:
    """One row per run of :func:`behaviour_episodes`' table, in the order of first appearance;
    columns :data:`BEHAVIOUR_COLUMNS` (means and standard errors over the run's episodes)."""
    rows = []
    for _, group in episodes.groupby("run", sort=False):
        first = group.iloc[0]
        row: dict[str, Any] = {c: first[c] for c in RUN_COLUMNS}
        row["episodes"] = len(group)
        row["first_seed"] = int(group["seed"].min())
        row["merge_episodes"] = int(group["merge_x_m"].notna().sum())
        row["headway_episodes"] = int(group["mean_time_headway_after_merge_s"].notna().sum())
        row["sem_over"] = "episodes"
        for metric, column in METRICS.items():
            row[metric], row[f"{metric}_sem"], _ = _mean_sem(group[column].astype(float))
        rows.append(row)
    return pd.DataFrame(rows, columns=list(BEHAVIOUR_COLUMNS))


def behaviour_summary(
    run_folders: Sequence[str | os.PathLike[str]],
    scenario: ScenarioConfig | None = None,
    episodes: int = BEHAVIOUR_EPISODES,
    seed: int = BEHAVIOUR_SEED,
    *,
    start_method: str | None = None,
) -> pd.DataFrame:
    """One row of behaviour per run (:data:`BEHAVIOUR_COLUMNS`), every run evaluated greedily on
    the same seeded episodes (:func:`behaviour_episodes`, same parameters)."""
    return summarise_runs(
        behaviour_episodes(run_folders, scenario, episodes, seed, start_method=start_method)
    )


def aggregate_runs(runs: pd.DataFrame) -> pd.DataFrame:
    """The rows of :func:`summarise_runs` pooled by kind and driver profile
    (:data:`GROUP_COLUMNS`): per metric the mean over the runs and its standard error over the
    runs (a run without a value, e.g. no merge, is left out of that metric); columns
    :data:`BEHAVIOUR_BY_PROFILE_COLUMNS`, sorted by kind and profile."""
    rows = []
    for keys, group in runs.groupby(list(GROUP_COLUMNS), sort=True):
        row: dict[str, Any] = dict(zip(GROUP_COLUMNS, keys, strict=True))
        row["runs"] = len(group)
        row["run_seeds"] = " ".join(str(s) for s in group["run_seed"])
        per_run = sorted(set(group["episodes"]))
        row["episodes"] = per_run[0] if len(per_run) == 1 else " ".join(map(str, per_run))
        row["sem_over"] = "runs"
        for metric in METRICS:
            row[metric], row[f"{metric}_sem"], _ = _mean_sem(group[metric])
        rows.append(row)
    return pd.DataFrame(rows, columns=list(BEHAVIOUR_BY_PROFILE_COLUMNS))


def write_behaviour(episodes: pd.DataFrame, out_dir: str | os.PathLike[str]) -> dict[str, Path]:
    """Write :func:`behaviour_episodes`' table and its two summaries into ``out_dir``, each CSV
    atomically (:data:`BEHAVIOUR_EPISODES_FILE`, :data:`BEHAVIOUR_FILE`,
    :data:`BEHAVIOUR_BY_PROFILE_FILE`); returns their paths by file name."""
    out = Path(out_dir)
    runs = summarise_runs(episodes)
    tables = {
        BEHAVIOUR_EPISODES_FILE: episodes,
        BEHAVIOUR_FILE: runs,
        BEHAVIOUR_BY_PROFILE_FILE: aggregate_runs(runs),
    }
    return {
        name: atomic_write(out / name, lambda tmp, df=df: df.to_csv(tmp, index=False))
        for name, df in tables.items()
    }


SKILL_CHOICES_COLUMNS: tuple[str, ...] = (
    "run",
    "run_seed",
    "episodes",
    "first_seed",
    "skill",
    "decisions",
    "share",
    "episodes_with_skill",
)
"""Columns of :func:`skill_choices`: the run, its seed, the episodes and the first one's seed,
then per skill the decisions that chose it, their share of all the run's decisions, and the
episodes in which it was chosen at least once."""


def _skill_recorder(chosen: list[int]) -> Any:
    """A :func:`sumo_merge.episodes.run_episode` ``on_step`` that appends each decision's skill."""

    def record(_obs: Any, _reward: float, info: dict[str, Any]) -> None:
        chosen.append(int(info["skill"]))

    return record


def skill_choices(
    run_folders: Sequence[str | os.PathLike[str]],
    episodes: int = BEHAVIOUR_EPISODES,
    seed: int = BEHAVIOUR_SEED,
) -> pd.DataFrame:
    """Which skills each trained high level chooses: its greedy policy over the behaviour
    episodes (episode k reset with ``seed + k``, the episodes of :func:`behaviour_episodes`) on
    the scenario it was trained on, every decision's skill counted.

    Only the high-level runs among ``run_folders`` are rolled out (a flat DQN picks no skills);
    every folder is checked first. Runs in this process (which must hold no live SumoMergeEnv).

    Returns
    -------
    pandas.DataFrame
        One row per high-level run and skill of its set, every skill listed (0 decisions where
        never chosen); columns :data:`SKILL_CHOICES_COLUMNS`.
    """
    folders = _checked_run_folders(run_folders, episodes, seed)
    rows: list[dict[str, Any]] = []
    for folder in folders:
        record = read_run_record(folder)
        if record.get("kind") != "hrl":
            continue
        config = agent_config_from_record(record, folder / CONFIG_FILE)
        assert isinstance(config, HrlConfig)
        env = agent_env_fn(config, run_scenario(folder))()
        policy = load_greedy_policy(final_policy_file(folder), env, config)
        n_skills = int(env.action_space.n)
        decisions = np.zeros(n_skills, dtype=np.int64)
        used_in = np.zeros(n_skills, dtype=np.int64)
        try:
            for k in range(episodes):
                chosen: list[int] = []
                record_skill = _skill_recorder(chosen)
                run_episode(env, policy, int(seed) + k, on_step=record_skill)
                counts = np.bincount(chosen, minlength=n_skills)
                decisions += counts
                used_in += counts > 0
        finally:
            env.close()
        run_seed = _run_seed(record)
        for skill in range(n_skills):
            rows.append(
                {
                    "run": str(folder),
                    "run_seed": run_seed,
                    "episodes": int(episodes),
                    "first_seed": int(seed),
                    "skill": skill,
                    "decisions": int(decisions[skill]),
                    "share": float(decisions[skill] / decisions.sum()),
                    "episodes_with_skill": int(used_in[skill]),
                }
            )
    return pd.DataFrame(rows, columns=list(SKILL_CHOICES_COLUMNS))


def write_skill_choices(choices: pd.DataFrame, out_dir: str | os.PathLike[str]) -> Path:
    """Write :func:`skill_choices`' table as ``out_dir/``:data:`SKILL_CHOICES_FILE`,
    atomically; returns its path."""
    return atomic_write(
        Path(out_dir) / SKILL_CHOICES_FILE, lambda tmp: choices.to_csv(tmp, index=False)
    )


SKILL_METRICS: dict[str, str] = {m: c for m, c in METRICS.items() if m != "mean_reward"}
"""The per-run metrics that do not depend on the reward weights, for one skill alone."""


def skills_by_profile(
    hrl: HrlConfig,
    scenario: ScenarioConfig,
    profiles: Mapping[str, RewardWeights],
    episodes: int = BEHAVIOUR_EPISODES,
    seed: int = BEHAVIOUR_SEED,
) -> pd.DataFrame:
    """Each skill of ``hrl``'s skill set alone on the high level's env (the same skill at every
    decision) over the behaviour episodes (episode k reset with ``seed + k``), with its mean
    return under each of ``profiles``' reward weights (a label -> weights mapping, e.g.
    ``{"cautious": load_profile("cautious")}``).

    A skill never sees the reward, so one set of episodes serves every profile: the return under
    profile p is the weighted sum of the episode's unweighted term sums, sum_k w_k^p * sum_t
    term_k(t) (paper III-G, linear in the weights). This is what a high level over this skill
    set reaches for a profile by finding its best single skill; if all profiles prefer the same
    skill, their high levels can drive differently only by combining skills. Runs in this
    process (which must hold no live SumoMergeEnv).

    Returns
    -------
    pandas.DataFrame
        One row per skill: ``skill``, ``episodes``, ``first_seed``, each of
        :data:`SKILL_METRICS` with its ``_sem`` over the episodes, then ``return_<profile>`` and
        ``return_<profile>_sem`` per profile label, and ``best_for``: the profile labels
        (space-separated, in ``profiles``' order) whose highest mean return is this skill's.
    """
    if not is_int(episodes) or episodes < 1:
        raise ValueError(f"episodes = {episodes!r}: expected an integer >= 1")
    if not isinstance(profiles, Mapping) or not profiles:
        raise ValueError(f"profiles = {profiles!r}: expected a mapping label -> RewardWeights")
    weights = dict(profiles)
    skill_set = SkillSet.load(hrl.skill_set)
    env_fn = agent_env_fn(hrl, scenario, skill_set)
    seeds = [int(seed) + k for k in range(episodes)]
    rows = []
    for z in range(skill_set.n_skills):
        df = pd.DataFrame(run_policy_episodes(env_fn, lambda obs, z=z: z, seeds))
        row: dict[str, Any] = {"skill": z, "episodes": len(df), "first_seed": seeds[0]}
        for metric, column in SKILL_METRICS.items():
            row[metric], row[f"{metric}_sem"], _ = _mean_sem(df[column].astype(float))
        for name, w in weights.items():
            returns = sum(df[f"reward_{term}"] * getattr(w, term) for term in REWARD_TERMS)
            row[f"return_{name}"], row[f"return_{name}_sem"], _ = _mean_sem(returns)
        rows.append(row)
    table = pd.DataFrame(rows)
    best = {name: int(table[f"return_{name}"].idxmax()) for name in weights}
    table["best_for"] = [
        " ".join(name for name in weights if best[name] == k) for k in range(len(table))
    ]
    return table
