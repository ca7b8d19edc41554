"""The option wrapper and the high-level DQN (real SB3, real libsumo).

``ToySkills`` is a stand-in skill set with known behaviour (it is a policy, not a mock of SUMO):
skill 0 floors it and never merges, skill 1 accelerates gently and merges as soon as merging is
legal, skill 2 draws its acceleration from the generator it is given.
"""

from __future__ import annotations

import copy
import math
import pickle

import gymnasium as gym
import numpy as np
import pandas as pd
import pytest
from stable_baselines3 import DQN

import sumo_merge
from agents.config import HrlConfig
from agents.diagnostics import evaluate
from agents.hierarchical import LowLevelInfos, SkillOptions, make_hrl_env
from agents.networks import build_actor
from agents.skill_set import SkillSet
from agents.train import train_hrl
from sumo_merge import BinnedObservation, ScenarioConfig, SumoMergeEnv
from sumo_merge.reward import REWARD_TERMS

pytestmark = pytest.mark.sumo

MERGE_LEGAL = 3
"""Index of the observation's merge-legal flag."""


class ToySkills:
    """Three hand-written skills on binned observations (module level: picklable by reference)."""

    n_skills = 3
    n_bins = 10

    def __init__(self) -> None:
        self.seen: list[np.ndarray] = []

    def act(self, obs_binned, skill, deterministic=False, rng=None):
        self.seen.append(np.array(obs_binned))
        if skill == 0:
            return np.array([4.5, 0.0], dtype=np.float32)
        if skill == 1:
            merge = 1.0 if obs_binned[MERGE_LEGAL] > 0.5 else 0.0
            return np.array([0.5, merge], dtype=np.float32)
        return np.array([rng.uniform(-2.0, 2.0), 0.0], dtype=np.float32)


@pytest.fixture
def options_env():
    skills = ToySkills()
    env = SkillOptions(SumoMergeEnv(ScenarioConfig()), skills, steps_per_skill=16)
    yield env, skills
    env.close()


def test_spaces_and_exactly_16_low_level_steps(options_env):
    env, skills = options_env
    assert env.action_space == gym.spaces.Discrete(3)
    assert env.observation_space == env.unwrapped.observation_space
    obs, info = env.reset(seed=3)
    t0 = info["sim_time_s"]
    binner = BinnedObservation(env.unwrapped, 10)
    for k in (1, 2):
        skills.seen.clear()
        first_input = binner.observation(obs)
        obs, _, terminated, truncated, info = env.step(1)
        assert not (terminated or truncated)
        assert info["low_level_steps"] == 16 and info["skill"] == 1
        assert info["sim_time_s"] - t0 == pytest.approx(k * 16 * 0.1)
        assert len(skills.seen) == 16
        np.testing.assert_array_equal(skills.seen[0], first_input)  # the skills see bins
    assert obs in env.observation_space
    assert not np.array_equal(obs, binner.observation(obs))  # the high level sees plain values
    with pytest.raises(ValueError, match="skill"):
        env.step(3)


def test_stops_early_at_the_ramp_end(options_env):
    env, _ = options_env
    start = sumo_merge.InitialState(ego_x_m=200.0, ego_speed_mps=20.0)
    _, info0 = env.reset(seed=0, options={"initial_state": start})
    _, reward, terminated, truncated, info = env.step(0)  # full throttle, never merges
    assert terminated and not truncated and info["collision"]
    assert 1 <= info["low_level_steps"] < 16
    assert info["sim_time_s"] - info0["sim_time_s"] == pytest.approx(info["low_level_steps"] * 0.1)
    # By hand: the same start, the same actions, until the episode ends.
    env.close()
    plain = SumoMergeEnv(ScenarioConfig())
    try:
        plain.reset(seed=0, options={"initial_state": start})
        total, steps, done = 0.0, 0, False
        while not done:
            _, r, term, trunc, _ = plain.step(np.array([4.5, 0.0], dtype=np.float32))
            total, steps, done = total + r, steps + 1, term or trunc
    finally:
        plain.close()
    assert steps == info["low_level_steps"] and reward == total


def test_reward_is_the_sum_of_the_low_level_rewards(options_env):
    env, skills = options_env
    plan = [2, 2, 1, 2, 1, 1, 1, 1]
    obs, _ = env.reset(seed=11)
    high = []
    for z in plan:
        obs, reward, terminated, truncated, info = env.step(z)
        high.append((reward, info["low_level_steps"], info.get("merge_x_m")))
        if terminated or truncated:
            break
    final_obs = obs
    env.close()

    plain = SumoMergeEnv(ScenarioConfig())  # the same seeded low-level sequence, by hand
    binner = BinnedObservation(plain, skills.n_bins)
    try:
        obs, info = plain.reset(seed=11)
        merged = info["merged"]
        by_hand = []
        for z in plan[: len(high)]:
            total, steps, merge_x, done = 0.0, 0, None, False
            while steps < 16 and not done:
                action = skills.act(binner.observation(obs), z, rng=plain.np_random)
                obs, r, term, trunc, info = plain.step(action)
                total, steps, done = total + r, steps + 1, term or trunc
                if info["merged"] and not merged:
                    merge_x = info["ego_x_m"]
                merged = info["merged"]
            by_hand.append((total, steps, merge_x))
    finally:
        plain.close()
    assert high == by_hand
    np.testing.assert_array_equal(final_obs, obs)
    assert any(m is not None for _, _, m in high)  # skill 1 merged on the way


def test_a_deep_copy_of_a_step_info_shares_only_its_low_level_infos(options_env):
    """SB3's DummyVecEnv deep-copies every info: the low-level record is shared (it is never
    written to), the rest of the info is copied as before, and the record survives a pickle (a
    SubprocVecEnv's pipe) as a LowLevelInfos of equal infos."""
    env, _ = options_env
    env.reset(seed=5)
    *_, info = env.step(1)
    copied = copy.deepcopy([info])[0]
    assert copied is not info and copied == info
    assert type(info["low_level_infos"]) is LowLevelInfos
    assert copied["low_level_infos"] is info["low_level_infos"]
    assert copied["reward_terms"] is not info["reward_terms"]
    sent = pickle.loads(pickle.dumps(info))
    assert type(sent["low_level_infos"]) is LowLevelInfos
    assert list(sent["low_level_infos"]) == list(info["low_level_infos"])
    assert len(info["low_level_infos"]) == info["low_level_steps"] == 16


def test_low_level_infos_reach_the_episode_summary(options_env):
    """A high-level step's info carries every low-level info, so the episode's means and sums
    cover all low-level steps (not only the last of each option)."""
    env, skills = options_env
    plan = [2, 2, 1, 1]
    decisions: list[int] = []

    def policy(obs):
        k = len(decisions)
        decisions.append(k)
        return plan[k] if k < len(plan) else 1

    high_infos = []
    summary = sumo_merge.run_episode(env, policy, 11, on_step=lambda o, r, i: high_infos.append(i))
    env.close()
    plain = SumoMergeEnv(ScenarioConfig())  # the same seeded low-level sequence, by hand
    binner = BinnedObservation(plain, skills.n_bins)
    infos = []
    try:
        obs, _ = plain.reset(seed=11)
        for k, high in enumerate(high_infos):
            z = plan[k] if k < len(plan) else 1
            option = []
            for _ in range(high["low_level_steps"]):
                action = skills.act(binner.observation(obs), z, rng=plain.np_random)
                obs, _, _, _, info = plain.step(action)
                option.append(info)
            assert list(high["low_level_infos"]) == option
            assert high["ego_speed_mps"] == option[-1]["ego_speed_mps"]  # the rest: the last's
            infos += option
    finally:
        plain.close()
    assert summary.steps == len(infos) > summary.agent_steps == len(high_infos)
    speeds = [i["ego_speed_mps"] for i in infos]
    assert summary.mean_speed_mps == pytest.approx(np.mean(speeds), rel=1e-12)
    headways = [
        i["front_gap_m"] / i["ego_speed_mps"]
        for i in infos
        if i["merged"] and 0.0 <= i["front_gap_m"] < math.inf
    ]
    assert headways and summary.mean_time_headway_after_merge_s == pytest.approx(np.mean(headways))
    for term in REWARD_TERMS:
        total = math.fsum(i["reward_terms"][term] for i in infos)
        assert getattr(summary, f"reward_{term}") == pytest.approx(total, abs=1e-9)
    assert summary.episode_time_s == infos[-1]["sim_time_s"]
    assert summary.episode_time_s == pytest.approx(len(infos) * 0.1)


def test_real_skill_set_drives_the_options(tmp_path):
    env = SumoMergeEnv(ScenarioConfig())
    low, high = env.action_space.low, env.action_space.high
    env.close()
    actor = build_actor(12, 4, low, high, [64, 64])
    SkillSet(actor, n_skills=4, n_bins=10, obs_dim=12, action_low=low, action_high=high).save(
        tmp_path / "skills"
    )
    options = make_hrl_env(ScenarioConfig(), tmp_path / "skills", steps_per_skill=4)
    try:
        assert options.action_space.n == 4
        options.reset(seed=1)
        _, _, terminated, truncated, info = options.step(2)
        assert info["low_level_steps"] == 4 or terminated or truncated
    finally:
        options.close()


def test_train_hrl_counts_low_level_steps(tmp_path):
    config = HrlConfig(
        skill_set="toy",  # recorded; the object below is used
        budget_s=None,
        budget_steps=48,
        buffer_size=5_000,
        eval_every_s=0.5,
        eval_episodes=2,
    )
    model_path = train_hrl(config, ScenarioConfig(), tmp_path, skill_set=ToySkills())
    rows = pd.read_csv(tmp_path / "eval.csv")
    last = rows.iloc[-1]
    assert last["agent_steps"] == 48
    assert 48 < last["env_steps"] <= 48 * 16  # low-level steps, summed from the options
    df = evaluate(model_path, ScenarioConfig(), 2, seed=5, kind="hrl", skill_set=ToySkills())
    assert df["seed"].tolist() == [5, 6]
    assert (df["steps"] >= df["agent_steps"]).all()
    assert all(math.isnan(x) or 65.0 <= x <= 213.0 for x in df["merge_x_m"])


def test_the_modelled_clock_charges_the_high_level_for_its_skills_steps(tmp_path):
    config = HrlConfig(
        skill_set="toy",
        training_clock="modelled",
        budget_s=0.5,
        eval_every_s=0.25,
        eval_episodes=1,
        buffer_size=5_000,
        modelled_env_step_s=1e-4,
        modelled_skill_step_s=1e-4,
        modelled_agent_step_s=1e-3,
        modelled_gradient_step_s=1e-3,
    )
    model_path = train_hrl(config, ScenarioConfig(), tmp_path, skill_set=ToySkills())
    model = DQN.load(model_path, device="cpu")
    last = pd.read_csv(tmp_path / "eval.csv").iloc[-1]
    assert last["agent_steps"] == model.num_timesteps
    assert last["env_steps"] > 3 * last["agent_steps"]  # several low-level steps a decision
    modelled = 2e-4 * last["env_steps"] + 1e-3 * last["agent_steps"] + 1e-3 * model._n_updates
    assert model._n_updates > 0
    assert last["training_time_s"] == pytest.approx(modelled)
    assert 0.5 <= modelled < 0.5 + 16 * 2e-4 + 1e-3 + 8e-3 + 1e-9
