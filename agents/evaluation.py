"""Evaluation episodes of a policy, in this process or in a worker process.

libsumo runs one simulation per process, so an evaluation env beside a training env lives in a
worker process: an SB3 :class:`~stable_baselines3.common.vec_env.SubprocVecEnv` with one env
wrapped in :class:`EpisodeRunner` (:func:`make_eval_worker`). Instead of one pipe round trip per
env step, each evaluation sends a numpy snapshot of the policy (:class:`agents.networks.GreedyQPolicy`,
a few kB) with ``env_method("run_episodes", ...)`` and gets the episode results back: one round
trip per evaluation. Every episode is :func:`sumo_merge.run_episode`, the one episode loop of the
project.

The start method is ``forkserver`` by default: ``fork`` starts faster but copies a process that
has torch's thread pools (and possibly a live libsumo) loaded, which is unsafe once the worker
runs torch (the skills of the high level do). As with any ``forkserver``/``spawn`` child, the
worker imports the main module: a script that trains must keep its top-level code under
``if __name__ == "__main__":``.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import SubprocVecEnv

from sumo_merge import run_episode

__all__ = [
    "DEFAULT_START_METHOD",
    "EpisodeRunner",
    "Policy",
    "PolicyFactory",
    "make_eval_worker",
    "run_policy_episodes",
]

DEFAULT_START_METHOD = "forkserver"
"""Start method of evaluation worker processes (see the module docstring)."""

Policy = Callable[[np.ndarray], Any]
"""Observation -> action."""
PolicyFactory = Callable[[Any], Policy]
"""Builds the evaluation policy from a model, e.g. ``GreedyQPolicy.from_model``."""


class EpisodeRunner(gym.Wrapper):
    """Runs whole seeded episodes of a policy inside the env's process.

    ``run_episodes`` is what the evaluation worker executes (through SB3's ``env_method``); the
    wrapper changes nothing else.
    """

    def run_episodes(self, policy: Policy, seeds: Sequence[int]) -> list[dict[str, Any]]:
        """One :func:`sumo_merge.run_episode` per seed; their summaries as dicts
        (:data:`sumo_merge.EPISODE_COLUMNS`)."""
        return [run_episode(self.env, policy, int(seed)).as_dict() for seed in seeds]


@dataclass(frozen=True)
class _RunnerFactory:
    """Builds ``EpisodeRunner(env_fn())`` in the worker and limits its torch threads."""

    env_fn: Callable[[], gym.Env]
    torch_threads: int = 1

    def __call__(self) -> EpisodeRunner:
        env = self.env_fn()
        if "torch" in sys.modules:  # the high level's skills run torch in the worker
            sys.modules["torch"].set_num_threads(self.torch_threads)
        return EpisodeRunner(env)


def make_eval_worker(
    env_fn: Callable[[], gym.Env],
    *,
    start_method: str = DEFAULT_START_METHOD,
    torch_threads: int = 1,
) -> SubprocVecEnv:
    """A worker process holding ``EpisodeRunner(env_fn())``, as a one-env SubprocVecEnv.

    Parameters
    ----------
    env_fn
        Builds the evaluation env in the worker (picklable, e.g. a ``functools.partial`` of a
        module-level function; SB3 cloudpickles it).
    start_method
        ``"forkserver"`` (default), ``"spawn"`` or ``"fork"`` (see the module docstring).
    torch_threads
        ``torch.set_num_threads`` in the worker if it imports torch.

    Returns
    -------
    SubprocVecEnv
        Call ``close()`` when done (it closes the env, i.e. SUMO, in the worker).
    """
    return SubprocVecEnv([_RunnerFactory(env_fn, torch_threads)], start_method=start_method)


def run_policy_episodes(
    env_fn: Callable[[], gym.Env],
    policy: Policy,
    seeds: Sequence[int],
    *,
    start_method: str | None = None,
) -> list[dict[str, Any]]:
    """Episodes of ``policy`` on a fresh ``env_fn()``, closed afterwards.

    ``start_method`` None runs the env in this process (which must not hold a live SumoMergeEnv);
    otherwise in a worker process started with it.
    """
    if start_method is None:
        runner = EpisodeRunner(env_fn())
        try:
            return runner.run_episodes(policy, seeds)
        finally:
            runner.close()
    worker = make_eval_worker(env_fn, start_method=start_method)
    try:
        return worker.env_method("run_episodes", policy, list(seeds), indices=[0])[0]
    finally:
        worker.close()
