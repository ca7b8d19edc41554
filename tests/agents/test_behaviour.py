"""agents.behaviour: trained runs side by side (real SB3 at a tiny budget, real libsumo)."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from agents.behaviour import (
    BEHAVIOUR_BY_PROFILE_COLUMNS,
    BEHAVIOUR_BY_PROFILE_FILE,
    BEHAVIOUR_COLUMNS,
    BEHAVIOUR_EPISODES,
    BEHAVIOUR_EPISODES_FILE,
    BEHAVIOUR_FILE,
    BEHAVIOUR_SEED,
    METRICS,
    RUN_COLUMNS,
    SKILL_CHOICES_COLUMNS,
    SKILL_CHOICES_FILE,
    aggregate_runs,
    behaviour_episodes,
    behaviour_summary,
    profile_of,
    skill_choices,
    skills_by_profile,
    summarise_runs,
    write_behaviour,
)
from agents.cli import build_parser, main
from agents.config import DqnConfig, HrlConfig
from agents.evaluation import run_policy_episodes
from agents.skill_set import SkillSet
from agents.train import agent_env_fn, train_dqn, train_hrl
from sumo_merge import EPISODE_COLUMNS, RewardWeights, ScenarioConfig, load_profile
from sumo_merge.reward import REWARD_TERMS

PROFILES = ("default", "cautious")
"""The driver profiles of the two tiny runs, in order."""


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> list[Path]:
    """Two flat DQN runs of a few hundred env steps, one per driver profile."""
    out = []
    for seed, profile in enumerate(PROFILES):
        folder = tmp_path_factory.mktemp(f"dqn-{profile}")
        config = DqnConfig(
            budget_s=None, budget_steps=300, eval_every_s=1000.0, eval_episodes=1, seed=seed
        )
        scenario = ScenarioConfig(n_highway_cars=3, reward=load_profile(profile))
        train_dqn(config, scenario, folder)
        out.append(folder)
    return out


def sem(values) -> float:
    values = np.asarray(values, dtype=float)
    return float(np.std(values, ddof=1) / math.sqrt(len(values)))


def weighted_return(row: pd.Series, weights: RewardWeights) -> float:
    return sum(getattr(weights, t) * row[f"mean_reward_{t}"] for t in REWARD_TERMS)


@pytest.mark.sumo
def test_runs_on_the_same_seeds_one_row_each(runs):
    episodes = behaviour_episodes(runs, episodes=3, seed=500)
    assert list(episodes.columns) == [*RUN_COLUMNS, *EPISODE_COLUMNS]
    for run in runs:  # the same episodes for every run
        assert episodes.loc[episodes["run"] == str(run), "seed"].tolist() == [500, 501, 502]
    rows = summarise_runs(episodes)
    assert list(rows.columns) == list(BEHAVIOUR_COLUMNS)
    assert rows["run"].tolist() == [str(r) for r in runs]
    assert rows["kind"].tolist() == ["dqn", "dqn"] and rows["run_seed"].tolist() == [0, 1]
    assert rows["profile"].tolist() == rows["eval_profile"].tolist() == list(PROFILES)
    assert rows["w_headway"].tolist() == [1.0, 5.0] and rows["w_speed"].tolist() == [1.0, 0.5]
    assert (rows["episodes"] == 3).all() and (rows["first_seed"] == 500).all()
    assert (rows["sem_over"] == "episodes").all()
    for (_, row), profile in zip(rows.iterrows(), PROFILES, strict=True):
        mine = episodes[episodes["run"] == row["run"]]
        assert row["finish_rate"] == mine["finished"].mean()
        assert row["mean_speed_mps"] == pytest.approx(mine["mean_speed_mps"].mean())
        assert row["mean_speed_mps_sem"] == pytest.approx(sem(mine["mean_speed_mps"]))
        assert row["collision_rate_sem"] == pytest.approx(sem(mine["collision"]))
        assert row["mean_episode_time_s"] == pytest.approx(mine["episode_time_s"].mean())
        merged = mine["merge_x_m"].dropna()
        assert row["merge_episodes"] == len(merged)
        if len(merged):
            assert row["mean_merge_x_m"] == pytest.approx(merged.mean())
        # each run on its own training scenario: its return is its own weighting of the terms
        weights = load_profile(profile)
        assert row["mean_reward"] == pytest.approx(weighted_return(row, weights), abs=1e-6)
    # behaviour_summary is the same thing in one call
    pd.testing.assert_frame_equal(behaviour_summary(runs, episodes=3, seed=500), rows)


@pytest.mark.sumo
def test_a_given_scenario_is_every_run_s_evaluation_scenario(runs, tmp_path):
    scenario = ScenarioConfig(n_highway_cars=3)
    episodes = behaviour_episodes(runs[1:], scenario, episodes=2, seed=7)
    rows = summarise_runs(episodes)
    assert rows["profile"].tolist() == ["cautious"] and rows["w_headway"].tolist() == [5.0]
    assert rows["eval_profile"].tolist() == ["default"]
    row = rows.iloc[0]
    assert row["mean_reward"] == pytest.approx(weighted_return(row, RewardWeights()), abs=1e-6)
    paths = write_behaviour(episodes, tmp_path / "out")
    assert sorted(paths) == sorted(
        [BEHAVIOUR_EPISODES_FILE, BEHAVIOUR_FILE, BEHAVIOUR_BY_PROFILE_FILE]
    )
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == sorted(paths)  # no temp files
    written = pd.read_csv(paths[BEHAVIOUR_FILE])
    assert list(written.columns) == list(BEHAVIOUR_COLUMNS)
    assert written["mean_reward"].tolist() == pytest.approx(rows["mean_reward"].tolist())
    pooled = pd.read_csv(paths[BEHAVIOUR_BY_PROFILE_FILE])
    assert list(pooled.columns) == list(BEHAVIOUR_BY_PROFILE_COLUMNS) and len(pooled) == 1
    assert len(pd.read_csv(paths[BEHAVIOUR_EPISODES_FILE])) == 2


def run_row(kind: str, profile: str, seed: int, value: float) -> dict:
    """A per-run row with every metric equal to ``value`` (its _sem: 0)."""
    weights = load_profile(profile)
    row = {
        "run": f"runs/{kind}-{profile}-{seed}",
        "kind": kind,
        "run_seed": seed,
        "profile": profile,
        **{f"w_{t}": getattr(weights, t) for t in REWARD_TERMS},
        "eval_profile": profile,
        "episodes": 4,
        "first_seed": 0,
        "merge_episodes": 4,
        "headway_episodes": 4,
        "sem_over": "episodes",
    }
    for metric in METRICS:
        row[metric], row[f"{metric}_sem"] = value, 0.0
    return row


def test_aggregate_runs_pools_seeds_by_kind_and_profile():
    rows = pd.DataFrame(
        [
            run_row("hrl", "default", 0, 1.0),
            run_row("dqn", "hasty", 0, 2.0),
            run_row("hrl", "default", 1, 3.0),
            run_row("hrl", "default", 2, 8.0),
        ],
        columns=list(BEHAVIOUR_COLUMNS),
    )
    rows.loc[2, "mean_time_headway_after_merge_s"] = math.nan  # that run never had a headway
    pooled = aggregate_runs(rows)
    assert list(pooled.columns) == list(BEHAVIOUR_BY_PROFILE_COLUMNS)
    assert pooled[["kind", "profile"]].values.tolist() == [["dqn", "hasty"], ["hrl", "default"]]
    hasty, default = pooled.iloc[0], pooled.iloc[1]
    assert (hasty["runs"], hasty["run_seeds"], hasty["episodes"]) == (1, "0", 4)
    assert hasty["finish_rate"] == 2.0 and math.isnan(hasty["finish_rate_sem"])  # one run
    assert (default["runs"], default["run_seeds"], default["sem_over"]) == (3, "0 1 2", "runs")
    assert default["mean_speed_mps"] == pytest.approx(4.0)
    assert default["mean_speed_mps_sem"] == pytest.approx(sem([1.0, 3.0, 8.0]))
    assert default["mean_time_headway_after_merge_s"] == pytest.approx(4.5)
    assert default["mean_time_headway_after_merge_s_sem"] == pytest.approx(sem([1.0, 8.0]))
    assert default["w_headway"] == 1.0 and hasty["w_not_merged"] == 3.0


def test_profile_names_of_reward_weights():
    assert profile_of(RewardWeights()) == "default"
    assert profile_of(load_profile("hasty")) == "hasty"
    assert profile_of(RewardWeights(headway=2.0)) == "custom"


def test_bad_run_folders_are_named_before_any_episode(tmp_path):
    with pytest.raises(ValueError, match="expected a list of run folders"):
        behaviour_episodes([])
    with pytest.raises(ValueError, match="expected a list of run folders"):
        behaviour_episodes(str(tmp_path))
    with pytest.raises(FileNotFoundError, match=re.escape(f"{tmp_path}: no model.zip")):
        behaviour_episodes([tmp_path])
    (tmp_path / "model.zip").write_bytes(b"")
    with pytest.raises(FileNotFoundError, match=r"no config\.json"):
        behaviour_episodes([tmp_path])
    with pytest.raises(ValueError, match="episodes = 0: expected an integer >= 1"):
        behaviour_episodes([tmp_path], episodes=0)
    with pytest.raises(ValueError, match="seed = -1: expected an integer >= 0"):
        behaviour_episodes([tmp_path], seed=-1)


def test_a_run_given_twice_is_refused(tmp_path):
    for name in ("model.zip", "config.json"):
        (tmp_path / name).write_text("{}")
    (tmp_path / "sub").mkdir()
    with pytest.raises(ValueError, match="is given twice: expected each run once"):
        behaviour_episodes([tmp_path, tmp_path / "sub" / ".."])


def test_the_command_s_defaults_are_the_module_s():
    args = build_parser().parse_args(["behaviour", "some/run"])
    assert (args.episodes, args.seed) == (BEHAVIOUR_EPISODES, BEHAVIOUR_SEED)


@pytest.mark.sumo
def test_skills_by_profile_weights_one_set_of_episodes_per_profile():
    """Each skill alone, on the high level's env: the return under the scenario's own weights is
    the episodes' own return, and every profile's best skill is named once."""
    hrl = HrlConfig(skill_set="paper-randomised")
    scenario = ScenarioConfig(n_highway_cars=3, reward=load_profile("cautious"))
    profiles = {name: load_profile(name) for name in ("cautious", "prompt")}
    table = skills_by_profile(hrl, scenario, profiles, episodes=2, seed=40)
    skills = SkillSet.load("paper-randomised")
    assert table["skill"].tolist() == list(range(skills.n_skills))
    assert (table["episodes"] == 2).all() and (table["first_seed"] == 40).all()
    assert [c for c in table.columns if c.startswith("return_")] == [
        "return_cautious",
        "return_cautious_sem",
        "return_prompt",
        "return_prompt_sem",
    ]
    env_fn = agent_env_fn(hrl, scenario, skills)
    for z in (0, skills.n_skills - 1):  # the same episodes, run again with skill z
        episodes = pd.DataFrame(run_policy_episodes(env_fn, lambda obs, z=z: z, [40, 41]))
        row = table.iloc[z]
        assert row["return_cautious"] == pytest.approx(episodes["reward"].mean(), abs=1e-6)
        assert row["finish_rate"] == episodes["finished"].mean()
        assert row["mean_speed_mps"] == pytest.approx(episodes["mean_speed_mps"].mean())
        prompt = load_profile("prompt")
        expected = sum(getattr(prompt, t) * episodes[f"reward_{t}"] for t in REWARD_TERMS)
        assert row["return_prompt"] == pytest.approx(expected.mean(), abs=1e-6)
    for name in profiles:
        best = table["best_for"].str.split().map(lambda names, name=name: name in names)
        assert best.sum() == 1
        assert table.loc[best, f"return_{name}"].item() == table[f"return_{name}"].max()
    with pytest.raises(ValueError, match="profiles"):
        skills_by_profile(hrl, scenario, ["cautious"], episodes=1)


@pytest.mark.sumo
def test_skill_choices_count_every_decision_of_the_high_level_runs_only(runs, tmp_path, capsys):
    """A tiny high level on a shipped set: one row per skill, its decisions are all the
    decisions of the same greedy episodes behaviour_episodes runs, and the flat run is left out;
    the command writes the same table."""
    hrl_run = tmp_path / "hrl"
    config = HrlConfig(
        skill_set="paper-randomised",
        budget_s=None,
        budget_steps=64,
        buffer_size=5_000,
        eval_every_s=1000.0,
        eval_episodes=1,
        seed=3,
    )
    train_hrl(config, ScenarioConfig(n_highway_cars=3), hrl_run)
    table = skill_choices([runs[0], hrl_run], episodes=3, seed=700)
    n_skills = SkillSet.load("paper-randomised").n_skills
    assert list(table.columns) == list(SKILL_CHOICES_COLUMNS)
    assert table["run"].tolist() == [str(hrl_run)] * n_skills  # no rows for the flat DQN
    assert table["skill"].tolist() == list(range(n_skills))
    assert (table["run_seed"] == 3).all() and (table["first_seed"] == 700).all()
    episodes = behaviour_episodes([hrl_run], episodes=3, seed=700)
    assert table["decisions"].sum() == episodes["agent_steps"].sum()
    assert table["share"].sum() == pytest.approx(1.0)
    assert table["share"].tolist() == pytest.approx(
        (table["decisions"] / table["decisions"].sum()).tolist()
    )
    assert ((table["episodes_with_skill"] > 0) == (table["decisions"] > 0)).all()
    assert (table["episodes_with_skill"] <= 3).all()
    assert table["episodes_with_skill"].max() >= 1
    with pytest.raises(ValueError, match="episodes = 0: expected an integer >= 1"):
        skill_choices([hrl_run], episodes=0)

    out = tmp_path / "behaviour"
    argv = ["behaviour", str(hrl_run), "--episodes", "3", "--seed", "700"]
    assert main([*argv, "--skill-choices", "--out-dir", str(out)]) == 0
    assert "share of each high level's decisions per skill" in capsys.readouterr().out
    pd.testing.assert_frame_equal(pd.read_csv(out / SKILL_CHOICES_FILE), table)
