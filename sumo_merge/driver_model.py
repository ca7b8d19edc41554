"""The paper's discrete driving actions and Algorithm 1, as plain Python (no SUMO).

The six actions (paper III-E, SPEC section 6) are sampled by inverse transform from one uniform
number ``u`` in [0, 1), so every sampler is a pure function that tests can drive exactly; the
randomness comes from an injected ``numpy.random.Generator`` (:func:`sample_action`, or
:class:`UniformStream` for the environment's hot loop).
"""

from __future__ import annotations

import math
from enum import IntEnum
from typing import Literal

import numpy as np

from .config import DriverParams

ActionVariant = Literal["paper", "authors"]


class DriverAction(IntEnum):
    """The discrete actions, in the paper's order."""

    MAINTAIN = 0
    ACCELERATE = 1
    DECELERATE = 2
    HARD_ACCELERATE = 3
    HARD_DECELERATE = 4
    MERGE = 5


MERGE_PROBABILITY = 1.0
"""l_p of the Merge action (a certain merge request); every other action uses 0."""


def exponential_from_uniform(u: float, rate: float) -> float:
    """Inverse CDF of Exp(rate) at ``u`` in [0, 1)."""
    return -math.log1p(-u) / rate


def truncated_laplace_from_uniform(u: float, scale: float, limit: float) -> float:
    """Inverse CDF of Laplace(0, scale) truncated to [-limit, limit], at ``u`` in [0, 1).

    The sign comes from ``u < 0.5``; the magnitude is an Exp(1/scale) truncated to [0, limit].
    """
    s = 2.0 * u - 1.0
    mass = -math.expm1(-limit / scale)  # P(|X| <= limit) of the untruncated Laplace
    magnitude = -scale * math.log1p(-abs(s) * mass)
    return math.copysign(min(magnitude, limit), s)


def acceleration_from_uniform(
    action: int, u: float, params: DriverParams, variant: ActionVariant = "paper"
) -> float:
    """Acceleration (m/s^2) of ``action`` for the uniform draw ``u`` in [0, 1).

    ``variant="authors"`` reproduces the two defects of the authors' discrete environment
    (SPEC section 9): Hard-Accelerate is max(2 + Exp, 4.5) and the result is multiplied by a_max.
    """
    p = params
    if action == DriverAction.MAINTAIN:
        a = truncated_laplace_from_uniform(u, p.maintain_laplace_scale_mps2, p.maintain_limit_mps2)
    elif action == DriverAction.ACCELERATE:
        a = min(
            p.maintain_limit_mps2 + exponential_from_uniform(u, p.exp_rate_per_mps2),
            p.moderate_limit_mps2,
        )
    elif action == DriverAction.DECELERATE:
        a = max(
            -p.maintain_limit_mps2 - exponential_from_uniform(u, p.exp_rate_per_mps2),
            -p.moderate_limit_mps2,
        )
    elif action == DriverAction.HARD_ACCELERATE:
        exp = exponential_from_uniform(u, p.exp_rate_per_mps2)
        if variant == "authors":
            a = max(p.moderate_limit_mps2 + exp, p.max_accel_mps2)
        else:
            a = min(p.moderate_limit_mps2 + exp, p.hard_accel_limit_mps2)
    elif action == DriverAction.HARD_DECELERATE:
        a = max(
            -p.moderate_limit_mps2 - exponential_from_uniform(u, p.exp_rate_per_mps2),
            -p.max_accel_mps2,
        )
    elif action == DriverAction.MERGE:
        a = 0.0
    else:
        raise ValueError(f"unknown driver action {action!r}: expected 0..5 ({list(DriverAction)})")
    if variant == "authors":
        return a * p.max_accel_mps2
    if variant != "paper":
        raise ValueError(f"unknown action variant {variant!r}: expected 'paper' or 'authors'")
    return a


def lane_change_probability(action: int) -> float:
    """l_p of ``action``: 1 for Merge, 0 otherwise."""
    return MERGE_PROBABILITY if action == DriverAction.MERGE else 0.0


def sample_action(
    action: int,
    rng: np.random.Generator,
    params: DriverParams,
    variant: ActionVariant = "paper",
) -> tuple[float, float]:
    """Draw ``(a, l_p)`` for a discrete action with the injected generator."""
    return (
        acceleration_from_uniform(action, float(rng.random()), params, variant),
        lane_change_probability(action),
    )


def time_to_collision_s(gap_m: float, rel_speed_mps: float, params: DriverParams) -> float:
    """TTC to the front vehicle: gap / closing speed when closing (v_rel < 0), else TTC_d + 1."""
    if rel_speed_mps < 0.0:
        return gap_m / -rel_speed_mps
    return params.ttc_decelerate_s + 1.0


def algorithm1(
    speed_mps: float, front_gap_m: float, front_rel_speed_mps: float, params: DriverParams
) -> DriverAction:
    """The paper's Algorithm 1: the action of an environment car from its front observation.

    ``front_gap_m`` and ``front_rel_speed_mps`` are the observed front slot (v_front - v_self);
    with no vehicle within d_max they are d_max and the car's own speed (paper III-D).
    """
    ttc = time_to_collision_s(front_gap_m, front_rel_speed_mps, params)
    if ttc <= params.ttc_hard_decelerate_s or front_gap_m <= params.close_gap_m:
        return DriverAction.HARD_DECELERATE
    if ttc <= params.ttc_decelerate_s:
        return DriverAction.DECELERATE
    if speed_mps <= params.nominal_speed_mps:
        return DriverAction.ACCELERATE
    return DriverAction.MAINTAIN


class UniformStream:
    """Uniform draws in [0, 1) from a ``numpy.random.Generator``, fetched in blocks.

    One ``rng.random()`` call per draw costs more than the rest of a car's update; a block of
    ``block_size`` draws at a time keeps the sequence a deterministic function of the generator.
    """

    __slots__ = ("_block", "_i", "_rng", "block_size")

    def __init__(self, rng: np.random.Generator, block_size: int = 1024) -> None:
        if block_size < 1:
            raise ValueError(f"block_size must be >= 1, got {block_size}")
        self._rng = rng
        self.block_size = block_size
        self._block: list[float] = []
        self._i = 0

    def __call__(self) -> float:
        i = self._i
        if i == len(self._block):
            self._block = self._rng.random(self.block_size).tolist()
            i = 0
        self._i = i + 1
        return self._block[i]
