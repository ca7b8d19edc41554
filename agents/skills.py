"""Skill discovery's env plumbing: the skill-conditioned observation and controlled randomisation.

Classes
-------
SkillObservation
    Draws a skill z ~ U{0..n_skills-1} at every reset and appends one-hot(z) to the observation
    (DIAYN's pi(a | s, z), paper II-B).
ActionNoise
    The paper's controlled randomisation (IV-B): a + N(0, 1), l_p + U(-0.1, 0.1), clipped (or the
    authors' uniform, unclipped variant).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from sumo_merge.validation import check_bool, check_int, check_real

from .config import DEFAULT_ACCEL_NOISE_STD_MPS2, DEFAULT_LP_NOISE_HALF_WIDTH, DEFAULT_N_SKILLS

__all__ = ["ActionNoise", "SkillObservation"]

SKILL_STREAM_TAG = 0x5C111
"""Mixed into the reset seed so the skill draws are independent of the env's own random stream."""
NOISE_STREAM_TAG = 0x401CE
"""Same for the action noise stream."""


def _seeded_rng(seed: int | None, tag: int) -> np.random.Generator:
    """A generator from ``(seed, tag)``; OS entropy when ``seed`` is None."""
    if seed is None:
        return np.random.default_rng()
    return np.random.default_rng([int(seed), tag])


# ---------------------------------------------------------------------------------- wrappers
class SkillObservation(gym.ObservationWrapper):
    """Appends one-hot(z) of the episode's skill z to the observation (DIAYN's pi(a | s, z)).

    At every ``reset`` a skill z is drawn uniformly from ``0 .. n_skills - 1`` (p(z) uniform,
    paper II-B) unless ``fixed_skill`` is set. The draws come from the wrapper's own generator,
    reseeded from ``(seed, SKILL_STREAM_TAG)`` by ``reset(seed=seed)`` (OS entropy if the first
    reset has no seed), so the env's traffic stream is untouched and the same seed gives the same
    skill. ``info["skill"]`` is z on reset and on every step.

    Parameters
    ----------
    env
        Environment with a 1-D ``Box`` observation space.
    n_skills
        Number of skills, >= 1.
    fixed_skill
        Run this skill in every episode instead of drawing one; ``None`` draws.

    Notes
    -----
    The observation space is the env's Box extended by ``n_skills`` entries with low 0 and
    high 1, ``float32``.
    """

    def __init__(
        self, env: gym.Env, n_skills: int = DEFAULT_N_SKILLS, fixed_skill: int | None = None
    ) -> None:
        super().__init__(env)
        self.n_skills = n_skills
        check_int(self, "n_skills", 1)
        space = env.observation_space
        if not isinstance(space, gym.spaces.Box) or len(space.shape) != 1:
            raise ValueError(f"SkillObservation needs a 1-D Box observation space, got {space}")
        self.obs_dim = int(space.shape[0])
        self.observation_space = gym.spaces.Box(
            np.concatenate([space.low, np.zeros(self.n_skills)]).astype(np.float32),
            np.concatenate([space.high, np.ones(self.n_skills)]).astype(np.float32),
            dtype=np.float32,
        )
        self._fixed_skill: int | None = None
        self.fixed_skill = fixed_skill
        self.skill_rng: np.random.Generator | None = None
        """Generator of the skill draws (created at the first reset)."""
        self._skill = self._fixed_skill if self._fixed_skill is not None else 0
        self._one_hot = self._encode(self._skill)

    @property
    def fixed_skill(self) -> int | None:
        """The skill run in every episode, or ``None`` to draw one per episode."""
        return self._fixed_skill

    @fixed_skill.setter
    def fixed_skill(self, value: int | None) -> None:
        previous, self._fixed_skill = self._fixed_skill, value
        try:
            check_int(self, "fixed_skill", 0, self.n_skills - 1, allow_none=True)
        except ValueError:
            self._fixed_skill = previous
            raise

    @property
    def skill(self) -> int:
        """The skill of the current episode."""
        return self._skill

    def _encode(self, skill: int) -> np.ndarray:
        one_hot = np.zeros(self.n_skills, dtype=np.float32)
        one_hot[skill] = 1.0
        return one_hot

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        if seed is not None or self.skill_rng is None:
            self.skill_rng = _seeded_rng(seed, SKILL_STREAM_TAG)
        if self._fixed_skill is not None:
            self._skill = self._fixed_skill
        else:
            self._skill = int(self.skill_rng.integers(self.n_skills))
        self._one_hot = self._encode(self._skill)
        obs, info = self.env.reset(seed=seed, options=options)
        info["skill"] = self._skill
        return self.observation(obs), info

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        info["skill"] = self._skill
        return self.observation(obs), reward, terminated, truncated, info

    def observation(self, observation: np.ndarray) -> np.ndarray:
        return np.concatenate([np.asarray(observation, dtype=np.float32), self._one_hot])


class ActionNoise(gym.ActionWrapper):
    """Controlled randomisation of the executed action (paper IV-B), for skill training only.

    The executed action is ``[a + noise_a, l_p + U(-lp_half_width, lp_half_width)]`` with
    ``noise_a`` ~ N(0, accel_std_mps2) (the paper) or, when ``accel_half_width_mps2`` is set,
    U(-accel_half_width_mps2, accel_half_width_mps2) (the authors' code), clipped to the env's
    action box when ``clip`` (the paper's reading; the authors' code does not clip). The draws
    come from the wrapper's own generator, reseeded from ``(seed, NOISE_STREAM_TAG)`` by
    ``reset(seed=seed)`` (OS entropy if the first reset has no seed). With ``enabled=False`` the
    action passes through unchanged. ``info["executed_action"]`` is the action the env received.

    Parameters
    ----------
    env
        Environment with a ``Box((2,))`` action space [a, l_p].
    accel_std_mps2
        Standard deviation of the normal acceleration noise (m/s^2), >= 0.
    lp_half_width
        Half-width of the uniform lane-change-probability noise, >= 0.
    enabled
        Switch; may be changed later through the attribute of the same name.
    accel_half_width_mps2
        Half-width (m/s^2) of a uniform acceleration noise used instead of the normal one, or
        ``None``.
    clip
        Clip the noisy action to the action box.
    """

    def __init__(
        self,
        env: gym.Env,
        accel_std_mps2: float = DEFAULT_ACCEL_NOISE_STD_MPS2,
        lp_half_width: float = DEFAULT_LP_NOISE_HALF_WIDTH,
        enabled: bool = True,
        accel_half_width_mps2: float | None = None,
        clip: bool = True,
    ) -> None:
        super().__init__(env)
        space = env.action_space
        if not isinstance(space, gym.spaces.Box) or space.shape != (2,):
            raise ValueError(f"ActionNoise needs a Box((2,)) action space [a, l_p], got {space}")
        self.accel_std_mps2 = accel_std_mps2
        self.lp_half_width = lp_half_width
        self.enabled = enabled
        self.accel_half_width_mps2 = accel_half_width_mps2
        self.clip = clip
        check_real(self, "accel_std_mps2", 0.0)
        check_real(self, "lp_half_width", 0.0)
        check_real(self, "accel_half_width_mps2", 0.0, allow_none=True)
        check_bool(self, "enabled")
        check_bool(self, "clip")
        self.accel_std_mps2 = float(accel_std_mps2)
        self.lp_half_width = float(lp_half_width)
        if accel_half_width_mps2 is not None:
            self.accel_half_width_mps2 = float(accel_half_width_mps2)
        self._low = space.low.astype(np.float64)
        self._high = space.high.astype(np.float64)
        self.noise_rng: np.random.Generator | None = None
        """Generator of the noise draws (created at the first reset, or the first action)."""

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        if seed is not None or self.noise_rng is None:
            self.noise_rng = _seeded_rng(seed, NOISE_STREAM_TAG)
        return self.env.reset(seed=seed, options=options)

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        executed = self.action(action)
        obs, reward, terminated, truncated, info = self.env.step(executed)
        info["executed_action"] = np.array(executed, dtype=np.float32)
        return obs, reward, terminated, truncated, info

    def action(self, action: Any) -> Any:
        if not self.enabled:
            return action
        if self.noise_rng is None:
            self.noise_rng = _seeded_rng(None, NOISE_STREAM_TAG)
        rng = self.noise_rng
        values = np.asarray(action, dtype=np.float64)
        if values.shape != (2,):
            raise ValueError(f"action must have shape (2,) = [a, l_p], got shape {values.shape}")
        if self.accel_half_width_mps2 is None:
            accel_noise = rng.normal(0.0, self.accel_std_mps2)
        else:
            half = self.accel_half_width_mps2
            accel_noise = rng.uniform(-half, half)
        noise = np.array([accel_noise, rng.uniform(-self.lp_half_width, self.lp_half_width)])
        noisy = values + noise
        if self.clip:
            noisy = np.clip(noisy, self._low, self._high)
        return noisy.astype(np.float32)
