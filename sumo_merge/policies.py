"""Scripted ego policies on the 12-entry observation (no learning): baselines and demos."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .observation import OBSERVATION_NAMES

_I = {name: i for i, name in enumerate(OBSERVATION_NAMES)}


@dataclass(frozen=True)
class GapAcceptancePolicy:
    """Merge into the first gap that is long enough on both sides; otherwise hold speed.

    Gaps are read from the normalised observation (fractions of d_max); the target speed is a
    normalised speed too. A deterministic, readable baseline for demos and sanity checks.
    """

    min_front_gap: float = 0.4
    """Smallest normalised gap to the highway car ahead for a merge."""
    min_rear_gap: float = 0.3
    """Smallest normalised gap to the highway car behind for a merge."""
    target_speed: float = 0.25
    """Normalised speed the policy steers towards."""
    speed_gain_mps2: float = 4.0
    """Acceleration per unit of normalised speed error."""
    max_accel_mps2: float = 2.0

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        accel = self.speed_gain_mps2 * (self.target_speed - float(obs[_I["speed"]]))
        accel = min(max(accel, -self.max_accel_mps2), self.max_accel_mps2)
        merge = (
            obs[_I["merge_legal"]] > 0.5
            and obs[_I["front_left_gap"]] >= self.min_front_gap
            and obs[_I["rear_left_gap"]] >= self.min_rear_gap
        )
        return np.array([accel, 1.0 if merge else 0.0], dtype=np.float32)
