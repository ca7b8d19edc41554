"""Helpers shared by the env's tests: envs closed after the test, actions, hand-built starts."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from sumo_merge import InitialState, ScenarioConfig, SumoMergeEnv


@pytest.fixture
def make_env():
    """Build envs that are closed after the test (one live libsumo simulation per process):
    ``make_env(config)`` or ``make_env(**ScenarioConfig fields)``."""
    envs: list[SumoMergeEnv] = []

    def factory(config: ScenarioConfig | None = None, **kwargs) -> SumoMergeEnv:
        env = SumoMergeEnv(config if config is not None else ScenarioConfig(**kwargs))
        envs.append(env)
        return env

    yield factory
    for env in envs:
        env.close()


def act(a: float = 0.0, lane_p: float = 0.0) -> np.ndarray:
    """The continuous action [a, l_p]."""
    return np.array([a, lane_p], dtype=np.float32)


def start(env: gym.Env, seed: int = 0, **state) -> tuple[np.ndarray, dict]:
    """Reset ``env`` into the hand-built situation ``InitialState(**state)``."""
    return env.reset(seed=seed, options={"initial_state": InitialState(**state)})
