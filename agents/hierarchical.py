"""The skill-based high level (paper IV-A): a DQN that picks a frozen skill every 16 steps.

:class:`SkillOptions` turns SumoMergeEnv into a semi-MDP whose actions are skills: one high-level
step runs the chosen skill for ``steps_per_skill`` low-level steps (or until the episode ends),
and the high-level transition is (s, z, s_fin', r_cm) with r_cm the plain sum of the low-level
rewards (the authors' code). :func:`agents.train.train_hrl` trains SB3's DQN on it with the flat
baseline's machinery and settings.

Choices
-------
* The high-level observation is the env's plain 12-entry observation (not binned): the high
  level sees what the flat DQN sees, so the comparison is between the action abstractions only.
  The skills get their :class:`sumo_merge.BinnedObservation` view of it internally.
* While a skill runs its actions are sampled (not its mean; the authors' code), with the env's
  own generator (``self.np_random``, seeded by ``reset(seed=...)``): a seeded episode is
  reproducible, in training and in evaluation alike.
* ``info`` of a high-level step is the last low-level step's, plus ``low_level_steps`` (how many
  ran), ``low_level_infos`` (the infos of those low-level steps, in order, as the env returned
  them), ``skill`` and, if the ego merged during the option, ``merge_x_m`` (its x on the first
  merged low-level step). ``info["reward_terms"]`` is the last low-level step's: means and sums
  over every low-level step (speed, headway, reward terms) read ``low_level_infos``, as
  :func:`sumo_merge.run_episode` does (``sumo_merge.episodes.StepTotals``).
* ``low_level_infos`` is a :class:`LowLevelInfos`: a record of finished steps, shared rather than
  copied by ``copy.deepcopy``. SB3's ``DummyVecEnv`` deep-copies every step's infos; copying 16
  low-level infos was about a tenth of a high-level training step.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import gymnasium as gym
import numpy as np

from sumo_merge import BinnedObservation, MergeTracker, ScenarioConfig
from sumo_merge.validation import check_int

from .dqn import base_env
from .skill_set import SkillSet

__all__ = ["LowLevelInfos", "SkillOptions", "SkillSetLike", "load_skill_set", "make_hrl_env"]


class LowLevelInfos(tuple):
    """The infos of one high-level step's low-level steps, in order; read-only by contract.

    ``copy.deepcopy`` returns the record itself: each info is a fresh dict from the env that
    nothing writes to after the step, so a deep copy (SB3's ``DummyVecEnv`` makes one of every
    step's infos) would only cost time.
    """

    __slots__ = ()

    def __deepcopy__(self, memo: dict[int, Any]) -> LowLevelInfos:
        return self


@runtime_checkable
class SkillSetLike(Protocol):
    """What :class:`SkillOptions` needs of a skill set (:class:`agents.skill_set.SkillSet` has it)."""

    n_skills: int
    n_bins: int | None

    def act(
        self,
        obs_binned: np.ndarray,
        skill: int,
        deterministic: bool = False,
        rng: np.random.Generator | None = None,
    ) -> np.ndarray: ...


def load_skill_set(skill_set: SkillSetLike | str | os.PathLike[str]) -> SkillSetLike:
    """A skill set object as is, or ``agents.skill_set.SkillSet.load(path)`` for a path."""
    if isinstance(skill_set, str | os.PathLike):
        return SkillSet.load(Path(skill_set))
    if not isinstance(skill_set, SkillSetLike):
        raise TypeError(
            f"skill_set must be a path or have n_skills, n_bins and act(), got "
            f"{type(skill_set).__name__}"
        )
    return skill_set


def _as_is(observation: np.ndarray) -> np.ndarray:
    return observation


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
    low-level ``terminated`` / ``truncated`` and its info plus ``low_level_steps``,
    ``low_level_infos`` (a tuple of the low-level infos, in order), ``skill`` and (when the ego
    merged during the option) ``merge_x_m``.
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
        self.steps_per_skill = steps_per_skill
        check_int(self, "steps_per_skill", 1)
        self.skill_set = skill_set = load_skill_set(skill_set)
        self.deterministic_skills = bool(deterministic_skills)
        self.action_space = gym.spaces.Discrete(int(skill_set.n_skills))
        wrap = getattr(skill_set, "wrap_env", None)  # SkillSet checks the env's spaces
        if callable(wrap):
            view = wrap(env)
        elif skill_set.n_bins is None:
            view = env
        else:
            view = BinnedObservation(env, skill_set.n_bins)
        # The skills' view of an observation: binned, or as the env gives it.
        self._skill_view = view.observation if isinstance(view, gym.ObservationWrapper) else _as_is
        self._obs: np.ndarray | None = None
        self._merges: MergeTracker | None = None

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        obs, info = self.env.reset(seed=seed, options=options)
        self._obs = obs
        self._merges = MergeTracker(info)
        return obs, info

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        try:
            skill = int(action)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"skill must be an integer, got {action!r}") from exc
        if not 0 <= skill < self.action_space.n or skill != np.asarray(action).item():
            raise ValueError(f"skill must be in 0..{self.action_space.n - 1}, got {action!r}")
        if self._obs is None or self._merges is None:
            raise RuntimeError("SkillOptions.step called before reset()")
        rng = self.np_random
        act, binned = self.skill_set.act, self._skill_view
        merges = self._merges
        merged_before = merges.merged
        total = 0.0
        steps = 0
        obs = self._obs
        terminated = truncated = False
        info: dict[str, Any] = {}
        infos: list[dict[str, Any]] = []
        while steps < self.steps_per_skill and not (terminated or truncated):
            low_action = act(binned(obs), skill, deterministic=self.deterministic_skills, rng=rng)
            obs, reward, terminated, truncated, info = self.env.step(low_action)
            total += float(reward)
            steps += 1
            merges.update(info)
            infos.append(info)
        self._obs = obs
        info = dict(info)
        info["low_level_steps"] = steps
        info["low_level_infos"] = LowLevelInfos(infos)
        info["skill"] = skill
        if merges.merged and not merged_before:
            info["merge_x_m"] = merges.merge_x_m
        return obs, total, terminated, truncated, info


def make_hrl_env(
    scenario: ScenarioConfig | None,
    skill_set: SkillSetLike | str | os.PathLike[str],
    steps_per_skill: int = 16,
    video_folder: str | os.PathLike[str] | None = None,
) -> SkillOptions:
    """The high level's env: ``SkillOptions(SumoMergeEnv(scenario), skill_set, steps_per_skill)``.

    Parameters
    ----------
    scenario
        The scenario; None is ``ScenarioConfig()``.
    skill_set
        A skill set, or the path of a saved :class:`agents.skill_set.SkillSet` (loaded here, so in
        the evaluation worker too).
    steps_per_skill
        Low-level steps per skill decision.
    video_folder
        Record every episode as an MP4 there, a frame per low-level step
        (:func:`agents.dqn.base_env`).
    """
    return SkillOptions(base_env(scenario, video_folder), load_skill_set(skill_set), steps_per_skill)
