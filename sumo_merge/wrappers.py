"""Wrappers of SumoMergeEnv: discrete actions (low-level DQN) and binned observations (skills).

Both record their constructor arguments (``gymnasium.utils.RecordConstructorArgs``), so a wrapped
env's ``spec`` rebuilds the whole stack: ``gymnasium.make(env.spec)``.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.utils import RecordConstructorArgs

from .driver_model import DriverAction, acceleration_from_uniform, lane_change_probability
from .names import ACTION_VARIANTS, ActionVariant
from .observation import REAL_ENTRIES
from .validation import check_choice, check_int

DEFAULT_BINS = 10
"""Bins per real-valued observation entry (paper III-D)."""


class DiscreteActions(gym.ActionWrapper, RecordConstructorArgs):
    """The paper's six discrete actions (III-E), in its order (:class:`DriverAction`).

    ``Discrete(6)``: 0 Maintain, 1 Accelerate, 2 Decelerate, 3 Hard-Accelerate, 4 Hard-Decelerate,
    5 Merge. Each step draws the action's acceleration from its distribution with the env's
    ``np_random`` (so a seeded reset fixes the draws). ``variant="authors"`` reproduces the two
    defects of the discrete env in the authors' released code (not in the paper) so that their
    effect can be measured.
    """

    def __init__(self, env: gym.Env, variant: ActionVariant = "paper") -> None:
        RecordConstructorArgs.__init__(self, variant=variant)
        gym.ActionWrapper.__init__(self, env)
        self.variant = variant
        check_choice(self, "variant", ACTION_VARIANTS)
        self.action_space = gym.spaces.Discrete(len(DriverAction))
        self._params = env.unwrapped.config.driver
        self._low = env.action_space.low.astype(np.float64)
        self._high = env.action_space.high.astype(np.float64)

    def action(self, action: Any) -> np.ndarray:
        index = int(action)
        if not 0 <= index < len(DriverAction):
            raise ValueError(
                f"discrete action must be in 0..{len(DriverAction) - 1}, got {action!r}"
            )
        u = float(self.np_random.random())
        accel = acceleration_from_uniform(index, u, self._params, self.variant)
        # The authors' variant scales beyond a_max; the env's box clips it, as theirs did.
        return np.clip(np.array([accel, lane_change_probability(index)]), self._low, self._high)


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
        k = np.floor(
            (np.asarray(observation, dtype=np.float64)[self._idx] - self._low) / self._width
        )
        return np.clip(k, 0, self.n_bins - 1).astype(np.int64)

    def observation(self, observation: np.ndarray) -> np.ndarray:
        out = np.array(observation, dtype=np.float32, copy=True)
        out[self._idx] = self._low + (self.bin_indices(observation) + 0.5) * self._width
        return out
