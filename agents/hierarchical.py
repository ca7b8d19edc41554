"""The skill-based high level (paper IV-A): a DQN that picks a frozen skill every 16 steps.

:class:`SkillOptions` turns SumoMergeEnv into a semi-MDP whose actions are skills: one high-level
step runs the chosen skill for ``steps_per_skill`` low-level steps (or until the episode ends),
and the high-level transition is (s, z, s_fin', r_cm) with r_cm the plain sum of the low-level
rewards (the authors' code). :func:`train_hrl` trains SB3's DQN on it with the flat baseline's
machinery and settings (:func:`agents.budget.run_training`).

Choices
-------
* The high-level observation is the env's plain 12-entry observation (not binned): the high
  level sees what the flat DQN sees, so the comparison is between the action abstractions only.
  The skills get their :class:`sumo_merge.BinnedObservation` view of it internally.
* While a skill runs its actions are sampled (not its mean; the authors' code), with the env's
  own generator (``self.np_random``, seeded by ``reset(seed=...)``): a seeded episode is
  reproducible, in training and in evaluation alike.
* ``info`` of a high-level step is the last low-level step's, plus ``low_level_steps`` (how many
  ran), ``skill`` and, if the ego merged during the option, ``merge_x_m`` (its x on the first
  merged low-level step). ``info["reward_terms"]`` is the last low-level step's.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from functools import partial
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import gymnasium as gym
import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from sumo_merge import BinnedObservation, ScenarioConfig, SumoMergeEnv

from .budget import DEFAULT_START_METHOD, run_training
from .config import HrlConfig

__all__ = ["SkillOptions", "SkillSetLike", "load_skill_set", "make_hrl_env", "train_hrl"]


@runtime_checkable
class SkillSetLike(Protocol):
    """What :class:`SkillOptions` needs of a skill set (:class:`agents.skills.SkillSet` has it)."""

    n_skills: int
    n_bins: int

    def act(
        self,
        obs_binned: np.ndarray,
        skill: int,
        deterministic: bool = False,
        rng: np.random.Generator | None = None,
    ) -> np.ndarray: ...


def load_skill_set(skill_set: SkillSetLike | str | os.PathLike[str]) -> SkillSetLike:
    """A skill set object as is, or ``agents.skills.SkillSet.load(path)`` for a path."""
    if isinstance(skill_set, str | os.PathLike):
        from .skills import SkillSet

        return SkillSet.load(Path(skill_set))
    if not isinstance(skill_set, SkillSetLike):
        raise TypeError(
            f"skill_set must be a path or have n_skills, n_bins and act(), got "
            f"{type(skill_set).__name__}"
        )
    return skill_set


class SkillOptions(gym.Wrapper):
    """High-level actions = skills: each step runs one frozen skill for up to ``steps_per_skill``.

    Parameters
    ----------
    env
        A SumoMergeEnv (continuous actions, plain observations) or a wrapper keeping its spaces.
    skill_set
        The frozen skills (:class:`SkillSetLike`).
    steps_per_skill
        Low-level steps per high-level step (16 in the paper).
    deterministic_skills
        Act with the skills' mean actions instead of samples.

    Notes
    -----
    Action space ``Discrete(skill_set.n_skills)``; observation space the env's. ``step(z)``
    returns the last low-level observation, the sum of the low-level rewards, the last
    low-level ``terminated`` / ``truncated`` and its info plus ``low_level_steps``, ``skill``
    and (when the ego merged during the option) ``merge_x_m``.
    """

    def __init__(
        self,
        env: gym.Env,
        skill_set: SkillSetLike,
        steps_per_skill: int = 16,
        *,
        deterministic_skills: bool = False,
    ) -> None:
        super().__init__(env)
        skill_set = load_skill_set(skill_set)
        if (
            isinstance(steps_per_skill, bool)
            or not isinstance(steps_per_skill, int)
            or steps_per_skill < 1
        ):
            raise ValueError(f"steps_per_skill must be an integer >= 1, got {steps_per_skill!r}")
        self.skill_set = skill_set
        self.steps_per_skill = steps_per_skill
        self.deterministic_skills = bool(deterministic_skills)
        self.action_space = gym.spaces.Discrete(int(skill_set.n_skills))
        wrap = getattr(skill_set, "wrap_env", None)  # SkillSet checks the env's spaces
        self._binner = wrap(env) if callable(wrap) else BinnedObservation(env, skill_set.n_bins)
        self._obs: np.ndarray | None = None
        self._merged = False

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        obs, info = self.env.reset(seed=seed, options=options)
        self._obs = obs
        self._merged = bool(info.get("merged", False))
        return obs, info

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        try:
            skill = int(action)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"skill must be an integer, got {action!r}") from exc
        if not 0 <= skill < self.action_space.n or skill != np.asarray(action).item():
            raise ValueError(f"skill must be in 0..{self.action_space.n - 1}, got {action!r}")
        if self._obs is None:
            raise RuntimeError("SkillOptions.step called before reset()")
        rng = self.np_random
        act, binned = self.skill_set.act, self._binner.observation
        total = 0.0
        steps = 0
        merge_x = math.nan
        obs = self._obs
        terminated = truncated = False
        info: dict[str, Any] = {}
        while steps < self.steps_per_skill and not (terminated or truncated):
            low_action = act(binned(obs), skill, deterministic=self.deterministic_skills, rng=rng)
            obs, reward, terminated, truncated, info = self.env.step(low_action)
            total += float(reward)
            steps += 1
            merged = bool(info.get("merged", False))
            if merged and not self._merged and math.isnan(merge_x):
                merge_x = float(info.get("ego_x_m", math.nan))
            self._merged = merged
        self._obs = obs
        info = dict(info)
        info["low_level_steps"] = steps
        info["skill"] = skill
        if not math.isnan(merge_x):
            info["merge_x_m"] = merge_x
        return obs, total, terminated, truncated, info


def make_hrl_env(
    scenario: ScenarioConfig | None,
    skill_set: SkillSetLike | str | os.PathLike[str],
    steps_per_skill: int = 16,
) -> SkillOptions:
    """The high level's env: ``SkillOptions(SumoMergeEnv(scenario), skill_set, steps_per_skill)``.

    Parameters
    ----------
    scenario
        The scenario; None is ``ScenarioConfig()``.
    skill_set
        A skill set, or the path of a saved :class:`agents.skills.SkillSet` (loaded here, so in
        the evaluation worker too).
    steps_per_skill
        Low-level steps per skill decision.
    """
    return SkillOptions(SumoMergeEnv(scenario), load_skill_set(skill_set), steps_per_skill)


def train_hrl(
    config: HrlConfig,
    scenario: ScenarioConfig,
    out_dir: str | os.PathLike[str],
    resume: bool = False,
    progress_bar: bool = False,
    *,
    skill_set: SkillSetLike | None = None,
    callbacks: Sequence[BaseCallback] = (),
    eval_start_method: str = DEFAULT_START_METHOD,
) -> Path:
    """Train the high-level DQN over ``config.skill_set``'s skills (same machinery as train_dqn).

    Budget, epsilon, learning start, target updates and training frequency count high-level
    decisions (SB3 steps); ``eval.csv``'s ``env_steps`` counts low-level steps.

    Parameters
    ----------
    config
        DQN settings, budget, ``steps_per_skill`` and the skill-set path.
    scenario
        The scenario of training and evaluation.
    out_dir
        Output folder (see :mod:`agents.budget`).
    resume
        Continue the run in ``out_dir`` from its last checkpoint.
    progress_bar
        Show a progress bar.
    skill_set
        A skill-set object to use instead of loading ``config.skill_set`` (it must be picklable:
        the evaluation worker gets a copy); ``config.skill_set`` is still recorded.
    callbacks
        Extra SB3 callbacks.
    eval_start_method
        Start method of the evaluation worker process.

    Returns
    -------
    pathlib.Path
        The final model, ``out_dir / "model.zip"``.
    """
    if not isinstance(config, HrlConfig):
        raise TypeError(f"config must be an HrlConfig, got {type(config).__name__}")
    skills = skill_set if skill_set is not None else config.skill_set
    if isinstance(skills, str | os.PathLike) and not Path(skills).exists():
        raise FileNotFoundError(f"HrlConfig.skill_set = {config.skill_set!r}: no such skill set")
    env_fn = partial(make_hrl_env, scenario, skills, config.steps_per_skill)
    return run_training(
        "hrl",
        config,
        scenario,
        out_dir,
        env_fn,
        resume=resume,
        progress_bar=progress_bar,
        callbacks=callbacks,
        eval_start_method=eval_start_method,
    )
