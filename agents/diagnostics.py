"""What trained agents do: evaluations of saved agents and snapshots, seeded roll-outs of skills
and agents with FCD files and pictures.

* :func:`evaluate`: greedy episodes of a saved DQN agent, with the settings of its run.
* :func:`baselines`: the reference policies (random, always-Merge, gap acceptance, an untrained
  network) on a scenario, on the same episodes as an agent's evaluation.
* :func:`evaluate_snapshots`: a training run's curve, from the policy snapshots it left.
* :func:`skill_diagnostics`: every skill of a skill set on the same seeded episodes; a per-skill
  summary (merge, collision and finish rates, merge position, speed, discriminator accuracy) and a
  time-space picture of each skill (the paper's Fig. 3 and 4).
* :func:`rollout`: episodes of a saved agent or of one skill, with SUMO's FCD file, a time-space
  PNG per episode and a summary CSV.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from sumo_merge import (
    EPISODE_COLUMNS,
    ScenarioConfig,
    SumoMergeEnv,
    load_geometry,
    plot_time_space,
    read_fcd,
    reference_rates,
    run_episode,
)
from sumo_merge.files import atomic_write, disk_full, no_space_error
from sumo_merge.validation import check_seed, is_int

from .config import AGENTS, DqnConfig, HrlConfig
from .dqn import build_dqn, load_greedy_policy
from .evaluation import evaluate_pending_snapshots, run_policy_episodes
from .hierarchical import SkillSetLike
from .networks import GreedyQPolicy
from .records import CONFIG_FILE, agent_config_from_record, read_run_record, run_scenario
from .skill_set import SkillSet
from .train import agent_env_fn

__all__ = [
    "BASELINE_COLUMNS",
    "DIAGNOSTICS_SEED",
    "ROLLOUT_FCD_FILE",
    "ROLLOUT_PNG",
    "SKILLS_EPISODES_FILE",
    "SKILLS_FCD_FILE",
    "SKILLS_SUMMARY_COLUMNS",
    "SKILLS_SUMMARY_FILE",
    "baselines",
    "best_single_skill",
    "evaluate",
    "evaluate_snapshots",
    "rollout",
    "skill_diagnostics",
]

SKILLS_SUMMARY_FILE = "skills_summary.csv"
SKILLS_EPISODES_FILE = "skills_episodes.csv"
SKILLS_FCD_FILE = "skills.fcd.xml"
SKILL_TIME_SPACE_PNG = "skill_{skill:02d}_time_space.png"
"""File name pattern of :func:`skill_diagnostics`' per-skill time-space pictures."""
ROLLOUT_FCD_FILE = "rollout.fcd.xml"
"""FCD file of an agent roll-out, inside the output folder."""
ROLLOUT_PNG = "rollout_episode_{episode:03d}.png"
"""File name pattern of an agent roll-out's time-space pictures (episode: the FCD's number)."""
DIAGNOSTICS_SEED = 12345
"""Default seed of :func:`skill_diagnostics` (roll-out e of every skill uses seed + e)."""
SKILLS_SUMMARY_COLUMNS = (
    "skill",
    "episodes",
    "merge_rate",
    "mean_merge_x_m",
    "collision_rate",
    "finish_rate",
    "truncation_rate",
    "mean_speed_mps",
    "mean_steps",
    "mean_env_return",
    "discriminator_accuracy",
)
"""Columns of ``skills_summary.csv``, in order."""


# ------------------------------------------------------------------------- saved agents
def evaluate(
    model_path: str | os.PathLike[str],
    scenario: ScenarioConfig | None,
    episodes: int,
    seed: int,
    kind: str | None = None,
    *,
    action_variant: str | None = None,
    skill_set: SkillSetLike | str | os.PathLike[str] | None = None,
    steps_per_skill: int | None = None,
    start_method: str | None = None,
    video_folder: str | os.PathLike[str] | None = None,
) -> pd.DataFrame:
    """Greedy (epsilon 0) episodes of a saved flat or high-level DQN.

    What the env needs and the model does not hold (the scenario; the flat DQN's action variant;
    the high level's skill set and steps per skill) comes from the run's ``config.json`` next to
    the model unless given here.

    Parameters
    ----------
    model_path
        A ``model.zip`` (or checkpoint) of :func:`train_dqn` / :func:`train_hrl`, or the
        ``policy.npz`` (the final policy in the snapshot format) that a committed run keeps.
    scenario
        The evaluation scenario; None: the run's recorded one.
    episodes
        Number of episodes; episode k is reset with seed ``seed + k``.
    seed
        Seed of the first episode.
    kind
        ``"dqn"`` (flat) or ``"hrl"`` (high level); None: the run's recorded kind. A kind that
        contradicts the record is an error.
    action_variant, skill_set, steps_per_skill
        Overrides of the values in ``config.json``.
    start_method
        None: run the env in this process (which must not hold a live SumoMergeEnv); else a
        worker process with this start method.
    video_folder
        Record every episode as an MP4 there (Gymnasium's ``RecordVideo``, one frame per
        low-level step; the ``video`` extra).

    Returns
    -------
    pandas.DataFrame
        One row per episode, columns :data:`sumo_merge.EPISODE_COLUMNS`.
    """
    if kind is not None and kind not in AGENTS:
        raise ValueError(f"kind = {kind!r}: expected 'dqn' or 'hrl'")
    if not is_int(episodes) or episodes < 1:
        raise ValueError(f"episodes = {episodes!r}: expected an integer >= 1")
    check_seed("seed", seed, episodes)
    model_path = Path(model_path)
    if not model_path.is_file():
        raise FileNotFoundError(f"no model at {model_path}")
    folder = model_path.parent
    record = read_run_record(folder)
    recorded_kind = record.get("kind")
    if kind is not None and recorded_kind is not None and kind != recorded_kind:
        raise ValueError(
            f"{model_path}: {folder / CONFIG_FILE} records a {recorded_kind!r} run, not {kind!r}"
        )
    kind = kind or recorded_kind
    if kind is None:
        raise ValueError(
            f"{model_path}: no {CONFIG_FILE} beside it: give the kind ('dqn' or 'hrl')"
        )
    skills_object = (
        None if skill_set is None or isinstance(skill_set, str | os.PathLike) else skill_set
    )
    if record:
        config = agent_config_from_record(record, folder / CONFIG_FILE)
    elif kind == "hrl" and skill_set is None:
        raise ValueError(
            f"{model_path}: no {CONFIG_FILE} beside it names a skill set: give one (--skill-set)"
        )
    elif kind == "hrl":
        config = HrlConfig(skill_set="(given)", budget_steps=1, budget_s=None)
    else:
        config = DqnConfig()
    overrides: dict[str, Any] = {}
    if action_variant is not None and kind == "dqn":
        overrides["action_variant"] = action_variant
    if skill_set is not None and skills_object is None and kind == "hrl":
        overrides["skill_set"] = os.fspath(skill_set)
    if steps_per_skill is not None and kind == "hrl":
        overrides["steps_per_skill"] = steps_per_skill
    config = dataclasses.replace(config, **overrides)
    if isinstance(config, HrlConfig) and skills_object is None:
        SkillSet.check_folder(config.skill_set, what=f"the skill set of {model_path}")
    if scenario is None:
        scenario = run_scenario(folder)
    env_fn = agent_env_fn(config, scenario, skills_object)
    probe = env_fn()  # SUMO starts at reset: building the env only gives its spaces
    try:
        policy = load_greedy_policy(model_path, probe, config)
    finally:
        probe.close()
    if video_folder is not None:
        env_fn = agent_env_fn(config, scenario, skills_object, video_folder)
    seeds = [int(seed) + k for k in range(episodes)]
    results = run_policy_episodes(env_fn, policy, seeds, start_method=start_method)
    return pd.DataFrame(results, columns=list(EPISODE_COLUMNS))


def evaluate_snapshots(
    run_dir: str | os.PathLike[str],
    *,
    workers: int = 1,
    start_method: str | None = None,
    limit: int | None = None,
) -> int:
    """Evaluate a training run's snapshots that have no ``eval.csv`` row yet, on the run's env
    (its ``config.json``: scenario, actions or skill set); see
    :func:`agents.evaluation.evaluate_pending_snapshots` (resumable, one evaluator per run) and
    :func:`agents.evaluation.evaluate_snapshot_files` (``workers``, ``start_method``). Returns
    how many rows were appended.
    """
    folder = Path(run_dir)
    record = read_run_record(folder)
    if not record:
        raise FileNotFoundError(f"{folder}: no {CONFIG_FILE} (not a run of train_dqn/train_hrl)")
    config = agent_config_from_record(record, folder / CONFIG_FILE)
    env_fn = agent_env_fn(config, run_scenario(folder))
    return evaluate_pending_snapshots(
        folder, env_fn, workers=workers, start_method=start_method, limit=limit
    )


BASELINE_COLUMNS = (
    "policy",
    "actions",
    "episodes",
    "finish_rate",
    "collision_rate",
    "truncation_rate",
    "merge_rate",
    "mean_reward",
)
"""Columns of :func:`baselines`' table."""


def _summary(policy: str, actions: str, rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    n = len(rows)
    return {
        "policy": policy,
        "actions": actions,
        "episodes": n,
        "finish_rate": sum(bool(r["finished"]) for r in rows) / n,
        "collision_rate": sum(bool(r["collision"]) for r in rows) / n,
        "truncation_rate": sum(bool(r["truncated"]) for r in rows) / n,
        "merge_rate": sum(bool(r["merged"]) for r in rows) / n,
        "mean_reward": float(np.mean([r["reward"] for r in rows])),
    }


def untrained_agent_rows(
    config: DqnConfig | HrlConfig, scenario: ScenarioConfig, episodes: int, seed: int
) -> list[dict[str, Any]]:
    """Greedy episodes of an untrained Q network built as ``config`` builds it (its seed, its
    initialisation): what the agent scores at training time 0 before any gradient step."""
    env_fn = agent_env_fn(config, scenario)
    env = env_fn()  # SUMO starts at reset: building the model only needs the spaces
    try:
        policy = GreedyQPolicy.from_model(build_dqn(env, config))
    finally:
        env.close()
    seeds = [int(seed) + k for k in range(episodes)]
    return run_policy_episodes(env_fn, policy, seeds)


def baselines(
    scenario: ScenarioConfig,
    episodes: int,
    seed: int,
    *,
    skill_set: str | os.PathLike[str] | None = None,
) -> pd.DataFrame:
    """The reference policies on ``scenario``, episode k reset with ``seed + k`` for every one.

    Uniform random and always-Merge on the continuous env (the skills' actions) and on the flat
    DQN's discrete env; the scripted gap-acceptance driver (continuous); an untrained flat DQN
    (the paper's network, seed ``seed``); with ``skill_set``, on the high level's env (a skill
    every 16 steps): an untrained high level, a uniformly random skill at every decision (from a
    generator of ``seed``), and each skill k alone ("skill k": what the high level could get by
    finding the best single skill). Returns one row per policy, columns :data:`BASELINE_COLUMNS`.
    """
    check_seed("seed", seed, episodes)
    rows = []
    for policy, discrete in (
        ("random", False),
        ("random", True),
        ("merge", False),
        ("merge", True),
        ("gap_acceptance", False),
    ):
        rates = reference_rates(scenario, policy, episodes, seed, discrete=discrete)
        rows.append({c: rates[c] for c in BASELINE_COLUMNS if c in rates})
        rows[-1].update(policy=policy, actions="discrete" if discrete else "continuous")
    untrained = untrained_agent_rows(DqnConfig(seed=seed), scenario, episodes, seed)
    rows.append(_summary("untrained flat DQN", "discrete", untrained))
    if skill_set is not None:
        hrl = HrlConfig(skill_set=os.fspath(skill_set), seed=seed)
        rows.append(
            _summary("untrained HRL", "skills", untrained_agent_rows(hrl, scenario, episodes, seed))
        )
        env_fn = agent_env_fn(hrl, scenario)
        seeds = [int(seed) + k for k in range(episodes)]
        n_skills = SkillSet.load(skill_set).n_skills
        rng = np.random.default_rng(seed)
        rows.append(
            _summary(
                "random skill",
                "skills",
                run_policy_episodes(env_fn, lambda obs: int(rng.integers(n_skills)), seeds),
            )
        )
        rows += single_skill_rows(hrl, scenario, episodes, seed)
    return pd.DataFrame(rows, columns=list(BASELINE_COLUMNS))


def single_skill_rows(
    config: HrlConfig, scenario: ScenarioConfig, episodes: int, seed: int
) -> list[dict[str, Any]]:
    """Each skill of ``config``'s skill set alone on the high level's env (``config``'s steps
    per skill; the same skill at every decision), episode k reset with ``seed + k``: the same
    episodes as an evaluation of the high level with that seed. One row per skill, ``"skill
    k"``, with the columns of :data:`BASELINE_COLUMNS`: what the high level gets by finding the
    best single skill."""
    check_seed("seed", seed, episodes)
    env_fn = agent_env_fn(config, scenario)
    seeds = [int(seed) + k for k in range(episodes)]
    n_skills = SkillSet.load(config.skill_set).n_skills
    return [
        _summary(f"skill {z}", "skills", run_policy_episodes(env_fn, lambda obs, z=z: z, seeds))
        for z in range(n_skills)
    ]


def best_single_skill(
    config: HrlConfig, scenario: ScenarioConfig, episodes: int, seed: int
) -> tuple[int, dict[str, Any]]:
    """The skill that, alone, finishes most of the episodes (:func:`single_skill_rows`; a tie goes
    to the higher mean reward, then the lower index), and its row. Picked on the very episodes it
    is scored on, it is the strongest single-skill policy there: what a high level must beat to
    show more than having found one good skill."""
    rows = single_skill_rows(config, scenario, episodes, seed)
    best = max(range(len(rows)), key=lambda z: (rows[z]["finish_rate"], rows[z]["mean_reward"], -z))
    return best, rows[best]


# ------------------------------------------------------------------------------ skills
def _write_csv(df: pd.DataFrame, path: Path) -> Path:
    return atomic_write(path, lambda tmp: df.to_csv(tmp, index=False))


def _read_own_fcd(path: Path, lane_roles: dict[str, str]) -> pd.DataFrame:
    """The FCD file this module's roll-outs just wrote; ``OSError(ENOSPC)`` naming it when SUMO
    could not finish it on a full disk (SUMO stops writing without a word)."""
    try:
        return read_fcd(path, lane_roles=lane_roles)
    except ValueError as exc:
        if disk_full(path):
            raise no_space_error(path) from exc
        raise


def _nanmean(values: list[float]) -> float:
    finite = [v for v in values if not math.isnan(v)]
    return float(np.mean(finite)) if finite else math.nan


def skill_diagnostics(
    skill_set: SkillSet,
    scenario: ScenarioConfig,
    out_dir: Path,
    episodes_per_skill: int = 3,
    seed: int = DIAGNOSTICS_SEED,
    skills: Sequence[int] | None = None,
    deterministic: bool = False,
) -> pd.DataFrame:
    """Run every skill on seeded episodes and summarise what it does.

    Roll-out e of every skill starts from ``reset(seed=seed + e)`` (the same traffic for all
    skills), without the controlled randomisation, with actions sampled from the skill (unless
    ``deterministic``) by a generator seeded from ``(seed, skill, e)``. Needs no other live
    simulation in the process (run it after training has closed its env). Writes into
    ``out_dir``: ``skills.fcd.xml`` (SUMO FCD of all roll-outs), ``skills_episodes.csv`` (one
    row per roll-out), ``skills_summary.csv`` (the returned frame) and per skill
    ``skill_<zz>_time_space.png`` (its first roll-out).

    Returns
    -------
    pandas.DataFrame
        One row per skill, columns :data:`SKILLS_SUMMARY_COLUMNS`: rates of merging, collision (ramp
        end included), finishing and truncation; ``mean_merge_x_m`` (``info["ego_x_m"]`` at the
        first merged step, mean over merging roll-outs); ``mean_speed_mps`` (mean over roll-outs
        of the time-mean ego speed); ``mean_steps``; ``mean_env_return``;
        ``discriminator_accuracy`` (share of visited states s' whose skill the saved
        discriminator's arg-max names; NaN without a discriminator).
    """
    if not is_int(episodes_per_skill) or episodes_per_skill < 1:
        raise ValueError(f"episodes_per_skill must be an integer >= 1, got {episodes_per_skill!r}")
    check_seed("seed", seed, episodes_per_skill)
    chosen = list(range(skill_set.n_skills)) if skills is None else [int(z) for z in skills]
    for z in chosen:
        if not 0 <= z < skill_set.n_skills:
            raise ValueError(f"skills must be in 0..{skill_set.n_skills - 1}, got {z}")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    fcd_path = out_dir / SKILLS_FCD_FILE
    base = SumoMergeEnv(dataclasses.replace(scenario, fcd_path=fcd_path))
    env = skill_set.wrap_env(base)
    has_disc = skill_set.discriminator is not None
    rows: list[dict[str, Any]] = []
    sim_episode = -1  # the env numbers its episodes 0, 1, ... from its first reset (FCD "episode")
    try:
        for z in chosen:
            for e in range(episodes_per_skill):
                rng = np.random.default_rng([seed, z, e])
                sim_episode += 1
                speeds: list[float] = []
                visited: list[np.ndarray] = []

                def record(
                    obs: np.ndarray,
                    reward: float,
                    info: dict[str, Any],
                    speeds: list[float] = speeds,
                    visited: list[np.ndarray] = visited,
                ) -> None:
                    speeds.append(info["ego_speed_mps"])
                    visited.append(obs)

                def policy(obs: np.ndarray, z: int = z, rng: np.random.Generator = rng) -> Any:
                    return skill_set.act(obs, z, deterministic=deterministic, rng=rng)

                episode = run_episode(env, policy, seed + e, on_step=record)
                accuracy = math.nan
                if has_disc:
                    probs = skill_set.skill_probabilities(np.asarray(visited))
                    accuracy = float(np.mean(probs.argmax(axis=1) == z))
                rows.append(
                    {
                        "skill": z,
                        "rollout": e,
                        "seed": seed + e,
                        "sim_episode": sim_episode,
                        "steps": episode.steps,
                        "merged": episode.merged,
                        "merge_x_m": episode.merge_x_m,
                        "collision": episode.collision,
                        "finished": episode.finished,
                        "truncated": episode.truncated,
                        "mean_speed_mps": float(np.mean(speeds)),
                        "env_return": episode.reward,
                        "discriminator_accuracy": accuracy,
                    }
                )
    finally:
        env.close()
    episodes_df = pd.DataFrame(rows)
    _write_csv(episodes_df, out_dir / SKILLS_EPISODES_FILE)
    summary = []
    for z, group in episodes_df.groupby("skill", sort=True):
        summary.append(
            {
                "skill": int(z),
                "episodes": len(group),
                "merge_rate": float(group["merged"].mean()),
                "mean_merge_x_m": _nanmean(group["merge_x_m"].tolist()),
                "collision_rate": float(group["collision"].mean()),
                "finish_rate": float(group["finished"].mean()),
                "truncation_rate": float(group["truncated"].mean()),
                "mean_speed_mps": float(group["mean_speed_mps"].mean()),
                "mean_steps": float(group["steps"].mean()),
                "mean_env_return": float(group["env_return"].mean()),
                "discriminator_accuracy": _nanmean(group["discriminator_accuracy"].tolist()),
            }
        )
    summary_df = pd.DataFrame(summary, columns=list(SKILLS_SUMMARY_COLUMNS))
    _write_csv(summary_df, out_dir / SKILLS_SUMMARY_FILE)

    fcd = _read_own_fcd(fcd_path, base.geometry.lane_roles)
    geometry = base.geometry
    for z in chosen:
        first = episodes_df[episodes_df["skill"] == z].iloc[0]
        plot_time_space(
            fcd,
            out_dir / SKILL_TIME_SPACE_PNG.format(skill=z),
            merge_start_m=geometry.merge_start_m,
            ramp_end_m=geometry.ramp_end_m,
            road_length_m=geometry.road_length_m,
            title=f"Skill {z} (seed {int(first['seed'])})",
            episode=int(first["sim_episode"]),
        )
    return summary_df


def rollout(
    scenario: ScenarioConfig | None,
    out_dir: Path,
    *,
    model: Path | None = None,
    kind: str | None = None,
    skill_set: Path | None = None,
    skill: int | None = None,
    episodes: int = 1,
    seed: int = 0,
    label: str | None = None,
    video: Path | None = None,
) -> pd.DataFrame:
    """Run ``episodes`` seeded episodes of a saved model (``model``, optionally ``kind``) or of
    one skill (``skill_set`` + ``skill``), writing the FCD file and one time-space PNG per episode
    (:data:`ROLLOUT_PNG`).

    ``scenario`` None uses the one the model's run (or the skill set) was trained on. ``label``:
    what the model's pictures call the agent (default: its kind and run folder). ``video``: with
    ``model``, a folder where every episode is also recorded as an MP4. Returns the per-episode
    summary (also written as ``rollout.csv``).
    """
    if (model is None) == (skill_set is None):
        raise ValueError("rollout: give either --model (with --kind) or --skill-set (with --skill)")
    if video is not None and model is None:
        raise ValueError("rollout: --video records a saved model's episodes: give --model")
    if episodes < 1:
        raise ValueError(f"rollout: --episodes must be >= 1, got {episodes}")
    check_seed("rollout: seed", seed, episodes)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    if skill_set is not None:
        skills = SkillSet.load(skill_set)
        if skill is None or not 0 <= skill < skills.n_skills:
            raise ValueError(f"rollout: --skill must be in 0..{skills.n_skills - 1}, got {skill}")
        if scenario is None:
            scenario = skills.scenario()
        return skill_diagnostics(
            skills, scenario, out_dir, episodes_per_skill=episodes, seed=seed, skills=[skill]
        )
    if kind not in (None, "dqn", "hrl"):
        raise ValueError(f"rollout: --kind must be 'dqn' or 'hrl' with --model, got {kind!r}")
    model = Path(model)
    if scenario is None:
        scenario = run_scenario(model.parent)
    fcd = out_dir / ROLLOUT_FCD_FILE
    with_fcd = dataclasses.replace(scenario, fcd_path=fcd)
    summary = evaluate(
        model, with_fcd, episodes=episodes, seed=seed, kind=kind, video_folder=video
    )
    kind = str(read_run_record(model.parent).get("kind", kind))
    geometry = load_geometry(scenario.net_file, scenario.edges)
    df = _read_own_fcd(fcd, geometry.lane_roles)
    if label is None:
        label = f"{kind.upper()} agent {model.parent.name}"
    for episode in sorted(df["episode"].dropna().unique()):
        plot_time_space(
            df,
            out_dir / ROLLOUT_PNG.format(episode=int(episode)),
            merge_start_m=geometry.merge_start_m,
            ramp_end_m=geometry.ramp_end_m,
            road_length_m=geometry.road_length_m,
            episode=int(episode),
            title=f"{label}, seed {seed + int(episode)}",
        )
    _write_csv(summary, out_dir / "rollout.csv")
    return summary
