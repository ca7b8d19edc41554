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
    RewardWeights,
    ScenarioConfig,
    SumoMergeEnv,
    read_fcd,
    run_episode,
)
from sumo_merge.episodes import REWARD_TERM_COLUMNS, StepTotals
from sumo_merge.policies import GapAcceptancePolicy
from sumo_merge.reward import REWARD_TERMS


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


def terms(c: float = 0.0, h: float = 0.0, m: float = 0.0, nm: float = 0.0) -> dict:
    return {"collision": c, "headway": h, "speed": m, "not_merged": nm}


def low(speed: float, merged: bool, gap: float, step_terms: dict, t: float) -> dict:
    """One low-level step's info with the keys StepTotals reads."""
    return step(
        0.0,
        merged,
        ego_speed_mps=speed,
        front_gap_m=gap,
        reward_terms=step_terms,
        sim_time_s=t,
    )


def test_new_columns_are_the_last_fields_and_nan_when_not_reported() -> None:
    assert REWARD_TERM_COLUMNS == tuple(f"reward_{t}" for t in REWARD_TERMS)
    assert EPISODE_COLUMNS[-7:] == (
        "episode_time_s",
        "mean_speed_mps",
        "mean_time_headway_after_merge_s",
        *REWARD_TERM_COLUMNS,
    )
    env = ScriptedEnv([(1.0, True, False, step(10.0, True))], reset_info=step(0.0, False))
    summary = run_episode(env, lambda obs: 0, seed=0).as_dict()
    assert all(math.isnan(summary[c]) for c in EPISODE_COLUMNS[-7:])


def test_means_and_sums_over_low_level_steps_by_hand() -> None:
    """A plain step is one low-level step; a wrapper step counts each of its low_level_infos."""
    options = [
        low(12.0, False, math.inf, terms(h=-0.5, m=0.2, nm=-1.0), 0.2),
        low(8.0, True, 16.0, terms(h=-0.25, m=-0.1), 0.3),  # merged: headway 16 / 8 = 2 s
        low(10.0, True, math.inf, terms(m=0.1), 0.4),  # no car ahead: no headway
    ]
    wrapper_info = {**options[-1], "low_level_steps": 3, "low_level_infos": tuple(options)}
    env = ScriptedEnv(
        [
            (-1.5, False, False, low(10.0, False, math.inf, terms(m=0.1, nm=-1.0), 0.1)),
            (-2.0, False, False, wrapper_info),
            (3.0, False, False, low(5.0, True, 20.0, terms(m=-0.4), 0.5)),  # 20 / 5 = 4 s
            (-9.0, True, False, low(5.0, True, -1.0, terms(c=-1.0, h=-1.0), 0.6)),  # overlap
        ],
        reset_info=low(99.0, False, math.inf, terms(nm=-1.0), 0.0),  # the reset is no step
    )
    summary = run_episode(env, lambda obs: 0, seed=2)
    assert (summary.steps, summary.agent_steps) == (6, 4)
    assert summary.episode_time_s == 0.6
    assert summary.mean_speed_mps == pytest.approx((10 + 12 + 8 + 10 + 5 + 5) / 6)
    assert summary.mean_time_headway_after_merge_s == pytest.approx((2.0 + 4.0) / 2)
    sums = {k: getattr(summary, k) for k in REWARD_TERM_COLUMNS}
    assert sums == pytest.approx(
        {
            "reward_collision": -1.0,
            "reward_headway": -1.75,
            "reward_speed": 0.1 + 0.2 - 0.1 + 0.1 - 0.4,
            "reward_not_merged": -2.0,
        }
    )


def test_headway_is_nan_without_a_car_ahead_after_the_merge() -> None:
    totals = StepTotals()
    totals.update(low(10.0, False, 12.0, terms(), 0.1))  # a gap on the ramp does not count
    totals.update(low(10.0, True, math.inf, terms(), 0.2))
    assert math.isnan(totals.mean_time_headway_s) and totals.mean_speed_mps == 10.0
    totals.update(low(0.0, True, 12.0, terms(), 0.3))  # standing: no headway either
    assert math.isnan(totals.mean_time_headway_s)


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


@pytest.mark.sumo
@pytest.mark.parametrize(
    ("action", "merges"), [((0.5, 1.0), True), ((0.0, 0.0), False)], ids=["merge", "never"]
)
def test_real_env_new_columns_by_hand(tmp_path, action, merges) -> None:
    """A constant action: the columns from the infos by hand, the speeds also from the FCD."""
    weights = RewardWeights(collision=7.0, headway=2.0, speed=3.0, not_merged=0.5)
    fcd_path = tmp_path / "run.fcd.xml"
    env = SumoMergeEnv(ScenarioConfig(reward=weights, fcd_path=fcd_path))
    constant = np.array(action, np.float32)
    episodes: list[tuple[EpisodeSummary, list[dict]]] = []
    try:
        for seed in (0, 1, 2):
            infos: list[dict] = []
            summary = run_episode(
                env, lambda obs: constant, seed, on_step=lambda o, r, i, out=infos: out.append(i)
            )
            episodes.append((summary, infos))
    finally:
        env.close()
    fcd = read_fcd(fcd_path)
    ego = fcd[fcd["vehicle_id"] == "ego"]
    headways = []
    for k, (summary, infos) in enumerate(episodes):
        assert summary.merged == merges
        assert summary.episode_time_s == infos[-1]["sim_time_s"]
        assert summary.episode_time_s == pytest.approx(summary.steps * 0.1)
        speeds = [i["ego_speed_mps"] for i in infos]
        assert summary.mean_speed_mps == pytest.approx(float(np.mean(speeds)), rel=1e-12)
        # FCD: the inserted state, then one row per step (SUMO removes a finished ego)
        fcd_speeds = ego.loc[ego["episode"] == k, "speed_mps"].to_numpy()[1:]
        assert len(fcd_speeds) >= len(speeds) - 1
        np.testing.assert_allclose(fcd_speeds, speeds[: len(fcd_speeds)], atol=1e-3)
        by_hand = [
            i["front_gap_m"] / i["ego_speed_mps"]
            for i in infos
            if i["merged"] and 0.0 <= i["front_gap_m"] < math.inf  # not the overlap of a crash
        ]
        if by_hand:
            headways.append(by_hand)
            assert summary.mean_time_headway_after_merge_s == pytest.approx(np.mean(by_hand))
        else:
            assert math.isnan(summary.mean_time_headway_after_merge_s)
        sums = {t: math.fsum(i["reward_terms"][t] for i in infos) for t in REWARD_TERMS}
        for t in REWARD_TERMS:
            assert getattr(summary, f"reward_{t}") == pytest.approx(sums[t], abs=1e-9)
        weighted = sum(getattr(weights, t) * getattr(summary, f"reward_{t}") for t in REWARD_TERMS)
        assert weighted == pytest.approx(summary.reward, rel=1e-9, abs=1e-9)
        if not merges:  # to the ramp end on the ramp: c once, nm every step
            assert summary.collision and summary.reward_collision == -1.0
            assert summary.reward_not_merged == -summary.steps
    assert bool(headways) == merges  # merging behind the paper's cars gives headways
