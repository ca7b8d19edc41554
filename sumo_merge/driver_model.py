"""The paper's discrete driving actions and Algorithm 1, as plain Python (no SUMO).

The six actions (paper III-E) are sampled by inverse transform from one uniform
number ``u`` in [0, 1), so every sampler is a pure function that tests can drive exactly; the
randomness comes from an injected ``numpy.random.Generator`` (:func:`sample_action`, or
:class:`UniformStream` for the environment's hot loop).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from enum import IntEnum

import numpy as np

from .config import DriverParams
from .names import ACTION_VARIANTS, ActionVariant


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


def make_acceleration_sampler(
    params: DriverParams, variant: ActionVariant = "paper"
) -> Callable[[int, float], float]:
    """``f(action, u)``: the acceleration (m/s^2) of ``action`` for the uniform draw ``u``.

    The constants are bound once, for the environment's per-car loop.
    ``variant="authors"`` reproduces the two defects of the discrete environment in the authors'
    released code (not in the paper): Hard-Accelerate is max(2 + Exp, 4.5) and the result is
    multiplied by a_max.
    """
    if variant not in ACTION_VARIANTS:
        raise ValueError(
            f"unknown action variant {variant!r}: expected one of {list(ACTION_VARIANTS)}"
        )
    b, c = params.maintain_laplace_scale_mps2, params.maintain_limit_mps2
    rate, moderate = params.exp_rate_per_mps2, params.moderate_limit_mps2
    hard, a_max = params.hard_accel_limit_mps2, params.max_accel_mps2
    authors = variant == "authors"
    scale = a_max if authors else 1.0

    def acceleration(action: int, u: float) -> float:
        if action == 0:  # Maintain
            return truncated_laplace_from_uniform(u, b, c) * scale
        if action == 5:  # Merge
            return 0.0
        e = exponential_from_uniform(u, rate)
        if action == 1:  # Accelerate
            return min(c + e, moderate) * scale
        if action == 2:  # Decelerate
            return max(-c - e, -moderate) * scale
        if action == 3:  # Hard-Accelerate
            return (max(moderate + e, a_max) if authors else min(moderate + e, hard)) * scale
        if action == 4:  # Hard-Decelerate
            return max(-moderate - e, -a_max) * scale
        raise ValueError(f"unknown driver action {action!r}: expected 0..5 ({list(DriverAction)})")

    return acceleration


def acceleration_from_uniform(
    action: int, u: float, params: DriverParams, variant: ActionVariant = "paper"
) -> float:
    """Acceleration (m/s^2) of ``action`` for the uniform draw ``u`` in [0, 1)
    (see :func:`make_acceleration_sampler`)."""
    return make_acceleration_sampler(params, variant)(action, u)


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
    return gap_m / -rel_speed_mps if rel_speed_mps < 0.0 else params.ttc_decelerate_s + 1.0


def make_algorithm1(params: DriverParams) -> Callable[[float, float, float], DriverAction]:
    """``f(speed, front_gap, front_rel_speed)``: the paper's Algorithm 1 with its constants bound.

    ``front_gap`` (m) and ``front_rel_speed`` (v_front - v_self, m/s) are the observed front slot;
    with no vehicle within d_max they are d_max and the car's own speed (paper III-D).
    """
    ttc_d, ttc_hd = params.ttc_decelerate_s, params.ttc_hard_decelerate_s
    d_close, v_nom = params.close_gap_m, params.nominal_speed_mps
    no_ttc = ttc_d + 1.0
    hard_dec, dec = DriverAction.HARD_DECELERATE, DriverAction.DECELERATE
    acc, maintain = DriverAction.ACCELERATE, DriverAction.MAINTAIN

    def decide(speed_mps: float, front_gap_m: float, front_rel_speed_mps: float) -> DriverAction:
        ttc = front_gap_m / -front_rel_speed_mps if front_rel_speed_mps < 0.0 else no_ttc
        if ttc <= ttc_hd or front_gap_m <= d_close:
            return hard_dec
        if ttc <= ttc_d:
            return dec
        if speed_mps <= v_nom:
            return acc
        return maintain

    return decide


def algorithm1(
    speed_mps: float, front_gap_m: float, front_rel_speed_mps: float, params: DriverParams
) -> DriverAction:
    """The paper's Algorithm 1: the action of an environment car from its front observation
    (see :func:`make_algorithm1`)."""
    return make_algorithm1(params)(speed_mps, front_gap_m, front_rel_speed_mps)


class UniformStream:
    """Uniform draws in [0, 1) from a ``numpy.random.Generator``, fetched in blocks.

    One ``rng.random()`` call per draw costs more than the rest of a car's update; a block of
    ``block_size`` draws at a time keeps the sequence a deterministic function of the generator.
    ``stream()`` or the faster bound ``stream.draw()`` give the next number.
    """

    __slots__ = ("block_size", "draw")

    def __init__(self, rng: np.random.Generator, block_size: int = 1024) -> None:
        if block_size < 1:
            raise ValueError(f"block_size must be >= 1, got {block_size}")
        self.block_size = block_size

        def blocks():
            while True:
                yield from rng.random(block_size).tolist()

        self.draw: Callable[[], float] = blocks().__next__

    def __call__(self) -> float:
        return self.draw()
