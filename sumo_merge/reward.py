"""The reward as named terms (paper III-G): r = c w_c + h w_h + m w_m + nm w_nm."""

from __future__ import annotations

from collections.abc import Callable

from .config import DriverParams, RewardWeights
from .names import HeadwayShape

REWARD_TERMS: tuple[str, ...] = ("collision", "headway", "speed", "not_merged")
"""Keys of :func:`reward_terms` (c, h, m, nm), in the paper's order."""


def headway_term(front_gap_m: float, params: DriverParams, shape: HeadwayShape = "paper") -> float:
    """h: -1 below d_close; (d - d_nom) / (d_nom - d_close) up to d_nom ("paper"; 0 for
    "authors"); 0 from d_nom on."""
    d_close, d_nom = params.close_gap_m, params.nominal_gap_m
    if front_gap_m < d_close:
        return -1.0
    if front_gap_m < d_nom:
        return (front_gap_m - d_nom) / (d_nom - d_close) if shape == "paper" else 0.0
    return 0.0


def speed_term(speed_mps: float, params: DriverParams) -> float:
    """m: (v - v_nom) / v_nom up to v_nom, (v_nom - v) / (v_max - v_nom) above."""
    v_nom = params.nominal_speed_mps
    if speed_mps <= v_nom:
        return (speed_mps - v_nom) / v_nom
    return (v_nom - speed_mps) / (params.max_speed_mps - v_nom)


def reward_terms(
    collided: bool,
    front_gap_m: float,
    speed_mps: float,
    on_ramp: bool,
    params: DriverParams,
    headway_shape: HeadwayShape = "paper",
) -> dict[str, float]:
    """The four unweighted terms of one step, keyed as :data:`REWARD_TERMS`
    (``headway_shape``: ``ScenarioConfig.headway_shape``)."""
    return {
        "collision": -1.0 if collided else 0.0,
        "headway": headway_term(front_gap_m, params, headway_shape),
        "speed": speed_term(speed_mps, params),
        "not_merged": -1.0 if on_ramp else 0.0,
    }


def total_reward(terms: dict[str, float], weights: RewardWeights) -> float:
    """The weighted sum of the terms."""
    return (
        terms["collision"] * weights.collision
        + terms["headway"] * weights.headway
        + terms["speed"] * weights.speed
        + terms["not_merged"] * weights.not_merged
    )


def make_reward(
    params: DriverParams, weights: RewardWeights, headway_shape: HeadwayShape = "paper"
) -> Callable[[bool, float, float, bool], tuple[dict[str, float], float]]:
    """``f(collided, front_gap_m, speed_mps, on_ramp)``: (:func:`reward_terms`,
    :func:`total_reward`) of one step with the constants bound, for the environment's step (the
    same operations, so the same floats)."""
    d_close, d_nom = params.close_gap_m, params.nominal_gap_m
    v_nom, v_max = params.nominal_speed_mps, params.max_speed_mps
    linear = headway_shape == "paper"
    w_c, w_h, w_m, w_nm = weights.collision, weights.headway, weights.speed, weights.not_merged

    def reward(
        collided: bool, front_gap_m: float, speed_mps: float, on_ramp: bool
    ) -> tuple[dict[str, float], float]:
        c = -1.0 if collided else 0.0
        if front_gap_m < d_close:
            h = -1.0
        elif front_gap_m < d_nom:
            h = (front_gap_m - d_nom) / (d_nom - d_close) if linear else 0.0
        else:
            h = 0.0
        if speed_mps <= v_nom:
            m = (speed_mps - v_nom) / v_nom
        else:
            m = (v_nom - speed_mps) / (v_max - v_nom)
        nm = -1.0 if on_ramp else 0.0
        terms = {"collision": c, "headway": h, "speed": m, "not_merged": nm}
        return terms, c * w_c + h * w_h + m * w_m + nm * w_nm

    return reward
