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
from .names import ACTION_SAMPLERS, HIGHWAY_DRIVERS, ActionSampler, HighwayDriver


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


def clipped_laplace_from_uniform(u: float, scale: float, limit: float) -> float:
    """Inverse CDF of Laplace(0, scale) at ``u`` in [0, 1), clipped to [-limit, limit] (the
    authors' ``min(max(np.random.laplace(0, scale), -limit), limit)``: mass piles up at +-limit)."""
    if u < 0.5:
        return max(scale * math.log(2.0 * u), -limit) if u > 0.0 else -limit
    return min(-scale * math.log(2.0 * (1.0 - u)), limit)


def make_acceleration_sampler(
    params: DriverParams, sampler: ActionSampler = "paper"
) -> Callable[[int, float], float]:
    """``f(action, u)``: the acceleration (m/s^2) of ``action`` for the uniform draw ``u``.

    The constants are bound once, for the environment's per-car loop. With E an exponential draw
    and the limits of :class:`~sumo_merge.config.DriverParams` (c = 0.25, m = 2, h = 3,
    a_max = 4.5 m/s^2):

    =================  ==================================  =====================================
    action             ``sampler="paper"`` (paper III-E)   ``sampler="authors"`` (their code)
    =================  ==================================  =====================================
    E                  Exp of rate lambda = 0.75           Exp of *scale* 0.75 (numpy's argument)
    Maintain           Laplace(0, 0.1) truncated to +-c    Laplace(0, 0.1) clipped to +-c
    Accelerate         min(c + E, m)                       min(c + E, h)
    Decelerate         max(-c - E, -m)                     max(-c - E, -m)
    Hard-Accelerate    min(m + E, h)                       max(m + E, a_max): always >= a_max
    Hard-Decelerate    max(-m - E, -a_max)                 max(-m - E, -a_max)
    Merge              0                                   Maintain's draw
    =================  ==================================  =====================================

    The highway cars use the same table (they never Hard-Accelerate or Merge). The authors' env
    also multiplies the ego's discrete accelerations by a_max: that is ``action_scale``, applied by
    :class:`sumo_merge.DiscreteActions`, not here.
    """
    if sampler not in ACTION_SAMPLERS:
        raise ValueError(
            f"unknown action sampler {sampler!r}: expected one of {list(ACTION_SAMPLERS)}"
        )
    b, c = params.maintain_laplace_scale_mps2, params.maintain_limit_mps2
    rate, moderate = params.exp_rate_per_mps2, params.moderate_limit_mps2
    hard, a_max = params.hard_accel_limit_mps2, params.max_accel_mps2

    if sampler == "authors":
        exp_scale = rate  # np.random.exponential(0.75): 0.75 is numpy's scale (mean), not a rate
        clipped_laplace = clipped_laplace_from_uniform

        def authors(action: int, u: float) -> float:
            if action == 0 or action == 5:  # Maintain; Merge uses Maintain's draw
                return clipped_laplace(u, b, c)
            e = -math.log1p(-u) * exp_scale
            if action == 1:  # Accelerate
                return min(c + e, hard)
            if action == 2:  # Decelerate
                return max(-c - e, -moderate)
            if action == 3:  # Hard-Accelerate
                return max(moderate + e, a_max)
            if action == 4:  # Hard-Decelerate
                return max(-moderate - e, -a_max)
            raise ValueError(
                f"unknown driver action {action!r}: expected 0..5 ({list(DriverAction)})"
            )

        return authors

    # truncated_laplace_from_uniform(u, b, c) and exponential_from_uniform(u, rate), inlined for
    # the per-car loop (the same operations in the same order, so the same floats).
    mass = -math.expm1(-c / b)
    log1p, copysign = math.log1p, math.copysign

    def acceleration(action: int, u: float) -> float:
        if action == 0:  # Maintain
            s = 2.0 * u - 1.0
            magnitude = -b * log1p(-abs(s) * mass)
            return copysign(c if c < magnitude else magnitude, s)
        if action == 5:  # Merge
            return 0.0
        e = -log1p(-u) / rate
        # min(a, limit) and max(a, -limit) as conditionals (no builtin calls, the same result)
        if action == 1:  # Accelerate
            a = c + e
            return moderate if moderate < a else a
        if action == 2:  # Decelerate
            a = -c - e
            return -moderate if -moderate > a else a
        if action == 3:  # Hard-Accelerate
            a = moderate + e
            return hard if hard < a else a
        if action == 4:  # Hard-Decelerate
            a = -moderate - e
            return -a_max if -a_max > a else a
        raise ValueError(f"unknown driver action {action!r}: expected 0..5 ({list(DriverAction)})")

    return acceleration


def acceleration_from_uniform(
    action: int, u: float, params: DriverParams, sampler: ActionSampler = "paper"
) -> float:
    """Acceleration (m/s^2) of ``action`` for the uniform draw ``u`` in [0, 1)
    (see :func:`make_acceleration_sampler`)."""
    return make_acceleration_sampler(params, sampler)(action, u)


def lane_change_probability(action: int) -> float:
    """l_p of ``action``: 1 for Merge, 0 otherwise."""
    return MERGE_PROBABILITY if action == DriverAction.MERGE else 0.0


def sample_action(
    action: int,
    rng: np.random.Generator,
    params: DriverParams,
    sampler: ActionSampler = "paper",
) -> tuple[float, float]:
    """Draw ``(a, l_p)`` for a discrete action with the injected generator (unscaled)."""
    return (
        acceleration_from_uniform(action, float(rng.random()), params, sampler),
        lane_change_probability(action),
    )


def time_to_collision_s(gap_m: float, rel_speed_mps: float, params: DriverParams) -> float:
    """TTC to the front vehicle: gap / closing speed when closing (v_rel < 0), else TTC_d + 1."""
    return gap_m / -rel_speed_mps if rel_speed_mps < 0.0 else params.ttc_decelerate_s + 1.0


AUTHORS_TTC_EPS_S = 0.1
"""The authors' level-0 code: TTC is d / max(closing speed, eps) (eps = 0.1 m/s), and TTC_d + eps
when the leader is faster."""


def make_algorithm1(
    params: DriverParams, driver: HighwayDriver = "paper"
) -> Callable[[float, float, float], DriverAction]:
    """``f(speed, front_gap, front_rel_speed)``: the paper's Algorithm 1 with its constants bound.

    ``front_gap`` (m) and ``front_rel_speed`` (v_front - v_self, m/s) are the observed front slot;
    with no vehicle within d_max they are d_max and the car's own speed (paper III-D).
    ``driver="authors"`` is their level-0 code: TTC = gap / max(v_self - v_front, 0.1) unless the
    leader is faster, and Accelerate only strictly below v_nom (it never differs from the paper's
    choice except on ties of measure zero: both hard-brake within d_close anyway).
    """
    if driver not in HIGHWAY_DRIVERS:
        raise ValueError(
            f"unknown highway driver {driver!r}: expected one of {list(HIGHWAY_DRIVERS)}"
        )
    ttc_d, ttc_hd = params.ttc_decelerate_s, params.ttc_hard_decelerate_s
    d_close, v_nom = params.close_gap_m, params.nominal_speed_mps
    no_ttc = ttc_d + 1.0
    hard_dec, dec = DriverAction.HARD_DECELERATE, DriverAction.DECELERATE
    acc, maintain = DriverAction.ACCELERATE, DriverAction.MAINTAIN

    if driver == "authors":
        eps = AUTHORS_TTC_EPS_S
        faster_ttc = ttc_d + eps

        def authors(
            speed_mps: float, front_gap_m: float, front_rel_speed_mps: float
        ) -> DriverAction:
            if front_rel_speed_mps > 0.0:
                ttc = faster_ttc
            else:
                ttc = front_gap_m / max(-front_rel_speed_mps, eps)
            if ttc <= ttc_hd or front_gap_m <= d_close:
                return hard_dec
            if ttc <= ttc_d:
                return dec
            if speed_mps < v_nom:
                return acc
            return maintain

        return authors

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


def make_highway_driver(
    params: DriverParams, driver: HighwayDriver = "paper"
) -> Callable[[float, float, float, float], float]:
    """``f(speed, front_gap, front_rel_speed, u)``: a highway car's acceleration (m/s^2) in one
    call, ``accelerate(decide(speed, front_gap, front_rel_speed), u)`` with ``decide`` =
    :func:`make_algorithm1` and ``accelerate`` = :func:`make_acceleration_sampler` (sampler
    "paper" for driver "paper", "authors" for "authors", as the environment pairs them).

    The environment's per-car loop: both functions inlined (the same operations in the same
    order, so the same floats; ``tests/sumo_merge/test_driver_model.py`` compares them), which
    saves a call and the action dispatch per car and step.
    """
    if driver not in HIGHWAY_DRIVERS:
        raise ValueError(
            f"unknown highway driver {driver!r}: expected one of {list(HIGHWAY_DRIVERS)}"
        )
    ttc_d, ttc_hd = params.ttc_decelerate_s, params.ttc_hard_decelerate_s
    d_close, v_nom = params.close_gap_m, params.nominal_speed_mps
    b, c = params.maintain_laplace_scale_mps2, params.maintain_limit_mps2
    rate, moderate = params.exp_rate_per_mps2, params.moderate_limit_mps2
    hard, a_max = params.hard_accel_limit_mps2, params.max_accel_mps2
    log1p = math.log1p

    if driver == "authors":
        eps = AUTHORS_TTC_EPS_S
        faster_ttc = ttc_d + eps
        exp_scale = rate
        clipped_laplace = clipped_laplace_from_uniform

        def authors(
            speed_mps: float, front_gap_m: float, front_rel_speed_mps: float, u: float
        ) -> float:
            if front_rel_speed_mps > 0.0:
                ttc = faster_ttc
            else:
                ttc = front_gap_m / max(-front_rel_speed_mps, eps)
            if ttc <= ttc_hd or front_gap_m <= d_close:  # Hard-Decelerate
                a = -moderate - -log1p(-u) * exp_scale
                return -a_max if -a_max > a else a
            if ttc <= ttc_d:  # Decelerate
                a = -c - -log1p(-u) * exp_scale
                return -moderate if -moderate > a else a
            if speed_mps < v_nom:  # Accelerate
                a = c + -log1p(-u) * exp_scale
                return hard if hard < a else a
            return clipped_laplace(u, b, c)  # Maintain

        return authors

    no_ttc = ttc_d + 1.0
    mass = -math.expm1(-c / b)
    copysign = math.copysign

    def paper(speed_mps: float, front_gap_m: float, front_rel_speed_mps: float, u: float) -> float:
        ttc = front_gap_m / -front_rel_speed_mps if front_rel_speed_mps < 0.0 else no_ttc
        if ttc <= ttc_hd or front_gap_m <= d_close:  # Hard-Decelerate
            a = -moderate - -log1p(-u) / rate
            return -a_max if -a_max > a else a
        if ttc <= ttc_d:  # Decelerate
            a = -c - -log1p(-u) / rate
            return -moderate if -moderate > a else a
        if speed_mps <= v_nom:  # Accelerate
            a = c + -log1p(-u) / rate
            return moderate if moderate < a else a
        s = 2.0 * u - 1.0  # Maintain
        magnitude = -b * log1p(-abs(s) * mass)
        return copysign(c if c < magnitude else magnitude, s)

    return paper


def algorithm1(
    speed_mps: float,
    front_gap_m: float,
    front_rel_speed_mps: float,
    params: DriverParams,
    driver: HighwayDriver = "paper",
) -> DriverAction:
    """The paper's Algorithm 1: the action of an environment car from its front observation
    (see :func:`make_algorithm1`)."""
    return make_algorithm1(params, driver)(speed_mps, front_gap_m, front_rel_speed_mps)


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
