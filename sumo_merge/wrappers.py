"""Wrappers of SumoMergeEnv: discrete actions (low-level DQN) and binned observations (skills).

Both record their constructor arguments (``gymnasium.utils.RecordConstructorArgs``), so a wrapped
env's ``spec`` rebuilds the whole stack: ``gymnasium.make(env.spec)``.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.utils import RecordConstructorArgs

from .driver_model import DriverAction, lane_change_probability, make_acceleration_sampler
from .names import ACTION_VARIANTS, ActionSampler, ActionVariant
from .observation import REAL_ENTRIES
from .validation import check_choice, check_int, fail

DEFAULT_BINS = 10
"""Bins per real-valued observation entry (paper III-D)."""


class DiscreteActions(gym.ActionWrapper, RecordConstructorArgs):
    """The paper's six discrete actions (III-E), in its order (:class:`DriverAction`).

    ``Discrete(6)``: 0 Maintain, 1 Accelerate, 2 Decelerate, 3 Hard-Accelerate, 4 Hard-Decelerate,
    5 Merge. Each step draws the action's acceleration from its distribution with the env's
    ``np_random`` (so a seeded reset fixes the draws) and passes ``[a, l_p]`` to the env.

    The draws follow the scenario's ``action_sampler`` and the acceleration is multiplied by a_max
    when its ``action_scale`` is "authors" (their env's x4.5); ``variant`` ("paper" | "authors")
    sets both at once instead. Nothing is clipped here: the env clips a to [-a_max, a_max] unless
    its ``accel_clip`` is "authors", so ``variant="authors"`` needs that scenario (it raises
    otherwise: their accelerations were never clipped, Hard-Accelerate gives >= 20.25 m/s^2).
    """

    def __init__(self, env: gym.Env, variant: ActionVariant | None = None) -> None:
        RecordConstructorArgs.__init__(self, variant=variant)
        gym.ActionWrapper.__init__(self, env)
        self.variant = variant
        scenario = env.unwrapped.config
        if variant is None:
            sampler, scale = scenario.action_sampler, scenario.action_scale
        else:
            check_choice(self, "variant", ACTION_VARIANTS)
            sampler = scale = variant
            if variant == "authors" and scenario.accel_clip != "authors":
                fail(
                    self,
                    "variant",
                    "'paper' on a scenario with accel_clip='paper' (the authors' accelerations "
                    "are applied unclipped: build the env with ScenarioConfig(accel_clip='authors'),"
                    " or leave variant=None and set the scenario's action_sampler/action_scale)",
                )
        self.sampler: ActionSampler = sampler
        """The draws in use (``ScenarioConfig.action_sampler`` or the variant)."""
        self.scale: float = scenario.driver.max_accel_mps2 if scale == "authors" else 1.0
        """Factor on every drawn acceleration (a_max for the authors' scale, else 1)."""
        self.action_space = gym.spaces.Discrete(len(DriverAction))
        self._accelerate = make_acceleration_sampler(scenario.driver, sampler)

    def action(self, action: Any) -> np.ndarray:
        index = int(action)
        if not 0 <= index < len(DriverAction):
            raise ValueError(
                f"discrete action must be in 0..{len(DriverAction) - 1}, got {action!r}"
            )
        accel = self._accelerate(index, float(self.np_random.random())) * self.scale
        return np.array([accel, lane_change_probability(index)])


class BinnedObservation(gym.ObservationWrapper, RecordConstructorArgs):
    """Quantises every real-valued observation entry into ``n_bins`` equal bins over its range.

    An entry x in [low, high] becomes the centre of its bin, low + (k + 1/2) (high - low) / n with
    k = min(floor((x - low) / (high - low) n), n - 1); the 0/1 entries (lane one-hot, merge legal)
    are kept. The space stays the env's Box; :meth:`bin_indices` gives the integer bins.
    """

    def __init__(self, env: gym.Env, n_bins: int = DEFAULT_BINS) -> None:
        RecordConstructorArgs.__init__(self, n_bins=n_bins)
        gym.ObservationWrapper.__init__(self, env)
        self.n_bins = n_bins
        check_int(self, "n_bins", 2)
        space = env.observation_space
        self._idx = np.array(REAL_ENTRIES)
        self._low = space.low[self._idx].astype(np.float64)
        self._width = (space.high[self._idx] - space.low[self._idx]).astype(np.float64) / n_bins

    def bin_indices(self, observation: np.ndarray) -> np.ndarray:
        """Bin index (0..n_bins-1) of each real-valued entry (order of ``REAL_ENTRIES``)."""
        return self._bins(observation).astype(np.int64)

    def _bins(self, observation: np.ndarray) -> np.ndarray:
        # The bin indices as float64 (exact integers): np.clip's values through two ufuncs.
        k = np.floor(
            (np.asarray(observation, dtype=np.float64)[self._idx] - self._low) / self._width
        )
        np.maximum(k, 0.0, out=k)
        return np.minimum(k, self.n_bins - 1, out=k)

    def observation(self, observation: np.ndarray) -> np.ndarray:
        out = np.array(observation, dtype=self.observation_space.dtype, copy=True)
        k = self._bins(observation)
        k += 0.5
        out[self._idx] = self._low + k * self._width
        return out
