"""Tests for sumo_merge.reward: the four terms of paper III-G and their weighted sum."""

from __future__ import annotations

import pytest

from sumo_merge.config import DriverParams, RewardWeights
from sumo_merge.reward import (
    REWARD_TERMS,
    headway_term,
    make_reward,
    reward_terms,
    speed_term,
    total_reward,
)

P = DriverParams()


@pytest.mark.parametrize("gap", [-5.0, 0.0, 1.0, 3.89])
def test_headway_below_d_close(gap: float) -> None:
    assert headway_term(gap, P) == -1.0
    assert headway_term(gap, P, "authors") == -1.0


def test_headway_linear_part() -> None:
    assert headway_term(3.9, P) == (3.9 - 23.3) / (23.3 - 3.9) == -1.0
    assert headway_term(13.6, P) == pytest.approx(-0.5, abs=1e-12)  # midpoint of [3.9, 23.3]
    assert headway_term(18.45, P) == pytest.approx(-0.25, abs=1e-12)
    assert headway_term(23.29, P) == pytest.approx(-0.01 / 19.4, rel=1e-6)


@pytest.mark.parametrize("gap", [23.3, 25.0, 29.34, 30.0, 1e6])
def test_headway_zero_from_d_nom(gap: float) -> None:
    assert headway_term(gap, P) == 0.0
    assert headway_term(gap, P, "authors") == 0.0


@pytest.mark.parametrize("gap", [3.9, 10.0, 13.6, 23.29])
def test_headway_authors_shape_is_zero_between(gap: float) -> None:
    assert headway_term(gap, P, "authors") == 0.0


def test_headway_uses_params() -> None:
    custom = DriverParams(close_gap_m=5.0, nominal_gap_m=25.0)
    assert headway_term(4.9, custom) == -1.0
    assert headway_term(15.0, custom) == pytest.approx(-0.5, abs=1e-12)
    assert headway_term(25.0, custom) == 0.0


def test_speed_term() -> None:
    assert speed_term(0.0, P) == -1.0
    assert speed_term(9.01, P) == 0.0
    assert speed_term(4.505, P) == -0.5
    assert speed_term(29.16, P) == -1.0
    assert speed_term((9.01 + 29.16) / 2, P) == pytest.approx(-0.5, abs=1e-12)
    assert speed_term(3.0, P) == pytest.approx((3.0 - 9.01) / 9.01, rel=1e-12)
    assert speed_term(10.0, P) == pytest.approx(-0.99 / 20.15, rel=1e-12)


def test_speed_term_is_continuous_at_v_nom() -> None:
    assert speed_term(9.01 - 1e-9, P) == pytest.approx(0.0, abs=1e-9)
    assert speed_term(9.01 + 1e-9, P) == pytest.approx(0.0, abs=1e-9)
    assert speed_term(9.01 + 1e-9, P) < 0.0


def test_reward_terms_collision_on_ramp() -> None:
    w = RewardWeights()
    terms = reward_terms(True, 13.6, 4.505, True, P)
    assert tuple(terms) == REWARD_TERMS == ("collision", "headway", "speed", "not_merged")
    assert terms["collision"] == -1.0
    assert terms["headway"] == pytest.approx(-0.5, abs=1e-12)
    assert terms["speed"] == -0.5
    assert terms["not_merged"] == -1.0
    assert total_reward(terms, w) == pytest.approx(-1000.0 - 0.5 - 0.5 - 1.0, abs=1e-9)


def test_reward_terms_clean_step_on_highway() -> None:
    terms = reward_terms(False, 30.0, 9.01, False, P)
    assert terms == {"collision": 0.0, "headway": 0.0, "speed": 0.0, "not_merged": 0.0}
    assert total_reward(terms, RewardWeights()) == 0.0


def test_reward_terms_follow_headway_shape() -> None:
    assert reward_terms(False, 13.6, 9.01, False, P)["headway"] == pytest.approx(-0.5)
    assert reward_terms(False, 13.6, 9.01, False, P, "authors")["headway"] == 0.0
    assert reward_terms(False, 3.0, 9.01, False, P, "authors")["headway"] == -1.0


def test_total_reward_with_custom_weights() -> None:
    w = RewardWeights(collision=10.0, headway=2.0, speed=3.0, not_merged=0.5)
    terms = reward_terms(True, 13.6, 4.505, True, P)
    # -1 * 10 + (-0.5) * 2 + (-0.5) * 3 + (-1) * 0.5
    assert total_reward(terms, w) == pytest.approx(-13.0, abs=1e-9)
    hand = {"collision": -1.0, "headway": -0.25, "speed": -0.75, "not_merged": -1.0}
    w2 = RewardWeights(collision=7.0, headway=-2.0, speed=0.0, not_merged=4.0)
    assert total_reward(hand, w2) == -7.0 + 0.5 + 0.0 - 4.0


@pytest.mark.parametrize("shape", ["paper", "authors"])
def test_make_reward_is_reward_terms_and_total_reward(shape) -> None:
    """The env's bound reward gives the same terms and the same float as the two functions."""
    params = DriverParams()
    weights = RewardWeights(collision=7.0, headway=-2.0, speed=0.3, not_merged=4.0)
    reward = make_reward(params, weights, shape)
    for collided in (False, True):
        for on_ramp in (False, True):
            for gap in (-1.0, 0.0, 2.0, params.close_gap_m, 10.0, params.nominal_gap_m, 29.9, 30.0):
                for v in (0.0, 3.3, params.nominal_speed_mps, 11.7, params.max_speed_mps):
                    terms = reward_terms(collided, gap, v, on_ramp, params, shape)
                    assert reward(collided, gap, v, on_ramp) == (
                        terms,
                        total_reward(terms, weights),
                    )
