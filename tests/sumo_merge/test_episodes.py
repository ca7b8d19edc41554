"""sumo_merge.episodes: the one episode loop, on a scripted fake env and on the real one."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from sumo_merge import (
    EPISODE_COLUMNS,
    EpisodeSummary,
    InitialState,
    MergeTracker,
    ScenarioConfig,
    SumoMergeEnv,
    run_episode,
)
from sumo_merge.policies import GapAcceptancePolicy


class ScriptedEnv(gym.Env):
    """Plays back a fixed list of (reward, terminated, truncated, info) steps; obs = step index."""

    observation_space = gym.spaces.Box(0.0, 100.0, (1,), np.float32)
    action_space = gym.spaces.Discrete(2)

    def __init__(self, steps: list[tuple[float, bool, bool, dict]], reset_info: dict) -> None:
        self.steps = steps
        self.reset_info = reset_info
        self.resets: list[tuple[int | None, dict | None]] = []
        self.actions: list[Any] = []
        self._k = 0

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.resets.append((seed, options))
        self._k = 0
        return np.zeros(1, np.float32), dict(self.reset_info)

    def step(self, action: Any):
        self.actions.append(action)
        reward, terminated, truncated, info = self.steps[self._k]
        self._k += 1
        return np.full(1, self._k, np.float32), reward, terminated, truncated, info


def step(x: float, merged: bool, **extra: Any) -> dict:
    return {"ego_x_m": x, "merged": merged, **extra}


def test_summary_fields_are_the_columns() -> None:
    assert tuple(f.name for f in dataclasses.fields(EpisodeSummary)) == EPISODE_COLUMNS
    summary = EpisodeSummary(1, -2.0, 3, 3, True, False, False, True, 70.0)
    assert list(summary.as_dict()) == list(EPISODE_COLUMNS)
    assert summary.as_dict()["merge_x_m"] == 70.0


def test_sums_rewards_counts_steps_and_reads_the_last_info() -> None:
    env = ScriptedEnv(
        [
            (-1.0, False, False, step(10.0, False)),
            (-1.0, False, False, step(20.0, True)),
            (0.5, True, False, step(30.0, True, finished=True, collision=False)),
        ],
        reset_info=step(0.0, False),
    )
    observed: list[tuple[float, float, dict]] = []
    summary = run_episode(
        env,
        lambda obs: int(obs[0]) % 2,
        seed=7,
        options={"k": 1},
        on_step=lambda obs, reward, info: observed.append((float(obs[0]), reward, info)),
    )
    assert env.resets == [(7, {"k": 1})]
    assert env.actions == [0, 1, 0]  # the policy saw each new observation
    assert summary == EpisodeSummary(
        seed=7,
        reward=-1.5,
        steps=3,
        agent_steps=3,
        finished=True,
        collision=False,
        truncated=False,
        merged=True,
        merge_x_m=20.0,
    )
    assert [(o, r) for o, r, _ in observed] == [(1.0, -1.0), (2.0, -1.0), (3.0, 0.5)]
    assert observed[-1][2]["finished"] is True


def test_merge_on_the_very_first_step_and_truncation() -> None:
    env = ScriptedEnv(
        [(0.0, False, False, step(66.0, True)), (0.0, False, True, step(67.0, True))],
        reset_info=step(65.0, False),
    )
    summary = run_episode(env, lambda obs: 0, seed=None)
    assert summary.seed is None and env.resets == [(None, None)]
    assert (summary.merged, summary.merge_x_m) == (True, 66.0)
    assert summary.truncated and not summary.finished and not summary.collision  # absent: False


def test_merged_already_at_reset_has_no_merge_point() -> None:
    env = ScriptedEnv(
        [(0.0, False, False, step(101.0, True)), (0.0, True, False, step(102.0, True))],
        reset_info=step(100.0, True),
    )
    summary = run_episode(env, lambda obs: 0, seed=0)
    assert summary.merged and math.isnan(summary.merge_x_m)


def test_never_merged() -> None:
    env = ScriptedEnv(
        [(-1000.0, True, False, step(213.0, False, collision=True))], reset_info=step(0.0, False)
    )
    summary = run_episode(env, lambda obs: 0, seed=np.int64(3))
    assert summary.seed == 3 and type(summary.seed) is int
    assert summary.collision and not summary.merged and math.isnan(summary.merge_x_m)


def test_low_level_steps_are_summed_and_a_reported_merge_point_wins() -> None:
    env = ScriptedEnv(
        [
            (-5.0, False, False, step(40.0, False, low_level_steps=5)),
            (-2.0, False, False, step(90.0, True, low_level_steps=5, merge_x_m=70.0)),
            (1.0, True, False, step(120.0, True, low_level_steps=2, finished=True)),
        ],
        reset_info=step(0.0, False),
    )
    summary = run_episode(env, lambda obs: 1, seed=1)
    assert (summary.steps, summary.agent_steps) == (12, 3)
    assert summary.merge_x_m == 70.0 and summary.finished


def test_merge_tracker_keeps_the_first_merge() -> None:
    tracker = MergeTracker({"merged": False})
    tracker.update({"merged": False, "ego_x_m": 60.0})
    assert not tracker.merged and math.isnan(tracker.merge_x_m)
    tracker.update({"merged": True, "ego_x_m": 70.0})
    tracker.update({"merged": False, "ego_x_m": 80.0})
    tracker.update({"merged": True, "ego_x_m": 90.0})
    assert tracker.merged and tracker.merge_x_m == 70.0
    assert math.isnan(MergeTracker({}).merge_x_m) and not MergeTracker({}).merged


# ----------------------------------------------------------------------------- real env
def hand_loop(env: gym.Env, policy, seed: int) -> tuple[float, int, float, dict]:
    """The loop run_episode replaces, written out."""
    obs, info = env.reset(seed=seed)
    total, steps, merge_x = 0.0, 0, math.nan
    while True:
        obs, reward, terminated, truncated, info = env.step(policy(obs))
        total += reward
        steps += 1
        if info["merged"] and math.isnan(merge_x):
            merge_x = info["ego_x_m"]
        if terminated or truncated:
            return total, steps, merge_x, info


@pytest.mark.sumo
@pytest.mark.parametrize("traffic", ["paper", "dense"])
def test_real_env_matches_the_hand_written_loop(traffic: str) -> None:
    env = SumoMergeEnv(ScenarioConfig(traffic=traffic))
    policy = GapAcceptancePolicy()
    try:
        for seed in (0, 3):
            speeds: list[float] = []

            def record(obs, reward, info, out=speeds) -> None:
                out.append(info["ego_speed_mps"])

            summary = run_episode(env, policy, seed, on_step=record)
            total, steps, merge_x, info = hand_loop(env, policy, seed)
            assert summary.reward == total
            assert summary.steps == summary.agent_steps == steps == len(speeds)
            assert summary.finished == info["finished"]
            assert summary.collision == info["collision"]
            assert summary.merged == info["merged"]
            both_nan = math.isnan(summary.merge_x_m) and math.isnan(merge_x)
            assert summary.merge_x_m == merge_x or both_nan
    finally:
        env.close()


@pytest.mark.sumo
def test_real_env_passes_reset_options() -> None:
    env = SumoMergeEnv(ScenarioConfig(n_highway_cars=0))
    start = InitialState(ego_lane="highway", ego_x_m=240.0, ego_speed_mps=20.0)
    try:
        summary = run_episode(
            env, lambda obs: np.zeros(2, np.float32), 0, options={"initial_state": start}
        )
    finally:
        env.close()
    assert summary.finished and summary.merged and math.isnan(summary.merge_x_m)
    assert summary.agent_steps == math.ceil(23.0 / 2.0)
