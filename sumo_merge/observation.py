"""The 12-entry observation of a vehicle (paper III-D), ego and highway cars alike.

Order (index: name):

====  ======================  ==========================================================
 0    ``speed``               (v - v_min) / (v_max - v_min)
 1    ``on_highway``          1 on the highway lane (paper l = 0), else 0
 2    ``on_ramp``             1 on the on-ramp lane (paper l = 1), else 0
 3    ``merge_legal``         1 on the ramp at or past the merge start (a merge request is
                              honoured), else 0
 4    ``front_rel_speed``     (v_front - v) / (v_max - v_min)
 5    ``front_gap``           bumper-to-bumper gap / d_max, clipped to [0, 1]
 6    ``rear_rel_speed``      (v_rear - v) / (v_max - v_min)
 7    ``rear_gap``            gap / d_max, clipped to [0, 1]
 8    ``front_left_rel_speed`` as 4, for the nearest car ahead on the lane to the left
 9    ``front_left_gap``       as 5
10    ``rear_left_rel_speed``  as 6, for the nearest car behind on the lane to the left
11    ``rear_left_gap``        as 7
====  ======================  ==========================================================

The lane to the left of a ramp vehicle is the highway's rightmost lane; that of a vehicle on a
multi-lane highway the highway lane to its left (:meth:`sumo_merge.RoadGeometry.left_of`), where
the env sees the cars SUMO has there (traffic on every lane, or SUMO's drivers changing lanes);
on the paper's single-lane highway there is none, so its slots are empty and the paper's road
keeps its numbers.

A slot with no vehicle within d_max has relative speed v (the observer's own speed) and gap d_max
(paper text). For a ramp vehicle the end of the ramp is a vehicle with zero speed ahead of it. A
vehicle beside the observer on the other lane has a negative gap, shown as 0 (a same-lane overlap
ends the episode). "Ahead" means a front bumper at or past the observer's front bumper.

The authors' code ran another layout, ``ScenarioConfig.observation = "authors"`` (their
``observe``: normalisation and binning switched off), in float16, order :data:`RAW_OBSERVATION_NAMES`:

====  ============================  ====================================================
 0    ``speed_mps``                 v
 1,2  ``on_highway``, ``on_ramp``   one-hot lane, as above
 3    ``past_merge_start``          1 past the merge rule's threshold, on either lane
 4,5  ``left_rear_gap_m``,          bumper gap (>= 0) and v_rear - v of the nearest car behind
      ``left_rear_rel_speed_mps``   on the lane to the left (the highway, for a ramp vehicle)
 6,7  ``left_front_gap_m``,         gap and v - v_front (sign flipped) of the nearest car ahead
      ``left_front_closing_mps``    on the lane to the left
 8,9  ``rear_gap_m``, ...           as 4, 5 on the own lane
10,11 ``front_gap_m``, ...          as 6, 7 on the own lane (the ramp end: a car of speed 0)
====  ============================  ====================================================

There, an empty slot (nobody within d_max) is (d_max, 0), and a highway vehicle's left lane is
empty.
"""

from __future__ import annotations

import operator
from bisect import bisect_right
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

OBSERVATION_NAMES: tuple[str, ...] = (
    "speed",
    "on_highway",
    "on_ramp",
    "merge_legal",
    "front_rel_speed",
    "front_gap",
    "rear_rel_speed",
    "rear_gap",
    "front_left_rel_speed",
    "front_left_gap",
    "rear_left_rel_speed",
    "rear_left_gap",
)
OBSERVATION_SIZE = len(OBSERVATION_NAMES)
BINARY_ENTRIES: tuple[int, ...] = (1, 2, 3)
"""Indices of the 0/1 entries (not binned)."""
REAL_ENTRIES: tuple[int, ...] = tuple(i for i in range(OBSERVATION_SIZE) if i not in BINARY_ENTRIES)
"""Indices of the real-valued entries (binned by :class:`sumo_merge.BinnedObservation`)."""
REL_SPEED_ENTRIES: tuple[int, ...] = (4, 6, 8, 10)
GAP_ENTRIES: tuple[int, ...] = (5, 7, 9, 11)

RAW_OBSERVATION_NAMES: tuple[str, ...] = (
    "speed_mps",
    "on_highway",
    "on_ramp",
    "past_merge_start",
    "left_rear_gap_m",
    "left_rear_rel_speed_mps",
    "left_front_gap_m",
    "left_front_closing_mps",
    "rear_gap_m",
    "rear_rel_speed_mps",
    "front_gap_m",
    "front_closing_mps",
)
"""The authors' raw layout (``observation = "authors"``), in order."""
RAW_DTYPE = np.float16
"""dtype of the authors' raw observation (their ``np.array(..., dtype=np.float16)``)."""
RAW_GAP_ENTRIES: tuple[int, ...] = (4, 6, 8, 10)
RAW_SPEED_ENTRIES: tuple[int, ...] = (5, 7, 9, 11)


@dataclass(frozen=True)
class ObservationScale:
    """Normalisation constants of the observation."""

    min_speed_mps: float
    max_speed_mps: float
    range_m: float

    @property
    def speed_span_mps(self) -> float:
        return self.max_speed_mps - self.min_speed_mps

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(low, high) of every entry. Relative speeds lie in [-v_max, v_max] (the ramp end is a
        zero-speed vehicle), i.e. beyond +-1 after normalisation when v_min > 0."""
        low = np.zeros(OBSERVATION_SIZE, dtype=np.float32)
        high = np.ones(OBSERVATION_SIZE, dtype=np.float32)
        rel = self.max_speed_mps / self.speed_span_mps
        for i in REL_SPEED_ENTRIES:
            low[i], high[i] = -rel, rel
        return low, high

    def raw_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(low, high) of the authors' raw layout, in :data:`RAW_DTYPE`: speed [v_min, v_max],
        gaps [0, d_max], relative speeds [-v_max, v_max] (rounding to float16 is monotone, so every
        raw observation lies inside)."""
        low = np.zeros(OBSERVATION_SIZE, dtype=np.float64)
        high = np.ones(OBSERVATION_SIZE, dtype=np.float64)
        low[0], high[0] = self.min_speed_mps, self.max_speed_mps
        for i in RAW_GAP_ENTRIES:
            high[i] = self.range_m
        for i in RAW_SPEED_ENTRIES:
            low[i], high[i] = -self.max_speed_mps, self.max_speed_mps
        return low.astype(RAW_DTYPE), high.astype(RAW_DTYPE)


def slot(
    gap_m: float | None, other_speed_mps: float, own_speed_mps: float, range_m: float
) -> tuple[float, float]:
    """(relative speed, gap) of a neighbour slot; an empty or out-of-range slot is (v, d_max)."""
    if gap_m is None or gap_m >= range_m:
        return own_speed_mps, range_m
    return other_speed_mps - own_speed_mps, gap_m


def normalise(
    speed_mps: float,
    on_ramp: bool,
    merge_legal: bool,
    slots: tuple[
        tuple[float, float], tuple[float, float], tuple[float, float], tuple[float, float]
    ],
    scale: ObservationScale,
) -> list[float]:
    """The 12 entries from the raw values; ``slots`` = front, rear, front-left, rear-left."""
    return make_normaliser(scale)(speed_mps, on_ramp, merge_legal, *slots)


def make_normaliser(scale: ObservationScale) -> Callable[..., list[float]]:
    """:func:`normalise` with the constants of ``scale`` bound and the slots as four arguments
    (front, rear, front-left, rear-left), for the environment's step."""
    span = scale.speed_span_mps
    v_min = scale.min_speed_mps
    d_max = scale.range_m

    def normaliser(
        speed_mps: float,
        on_ramp: bool,
        merge_legal: bool,
        front: tuple[float, float],
        rear: tuple[float, float],
        front_left: tuple[float, float],
        rear_left: tuple[float, float],
    ) -> list[float]:
        # gap entries: 0 at or below 0, 1 from d_max on, gap / d_max between
        f_rel, f_gap = front
        r_rel, r_gap = rear
        fl_rel, fl_gap = front_left
        rl_rel, rl_gap = rear_left
        return [
            (speed_mps - v_min) / span,
            0.0 if on_ramp else 1.0,
            1.0 if on_ramp else 0.0,
            1.0 if merge_legal else 0.0,
            f_rel / span,
            0.0 if f_gap <= 0.0 else 1.0 if f_gap >= d_max else f_gap / d_max,
            r_rel / span,
            0.0 if r_gap <= 0.0 else 1.0 if r_gap >= d_max else r_gap / d_max,
            fl_rel / span,
            0.0 if fl_gap <= 0.0 else 1.0 if fl_gap >= d_max else fl_gap / d_max,
            rl_rel / span,
            0.0 if rl_gap <= 0.0 else 1.0 if rl_gap >= d_max else rl_gap / d_max,
        ]

    return normaliser


def neighbours(
    x_m: float, xs: list[float], lengths_m: float, own_length_m: float
) -> tuple[int, int, bool]:
    """Nearest vehicle ahead and behind ``x_m`` among ``xs`` (one lane), and whether any overlaps.

    Returns (index ahead or -1, index behind or -1, overlap). Ahead: x >= x_m. All vehicles of
    the lane have length ``lengths_m``; the observer has ``own_length_m``. Overlap: a positive
    shared stretch of road (a gap below 0).
    """
    ahead = behind = -1
    best_ahead = best_behind = float("inf")
    overlap = False
    for i, x in enumerate(xs):
        d = x - x_m
        if d >= 0.0:
            if d < best_ahead:
                best_ahead, ahead = d, i
            if d < lengths_m:
                overlap = True
        else:
            if -d < best_behind:
                best_behind, behind = -d, i
            if -d < own_length_m:
                overlap = True
    return ahead, behind, overlap


def neighbours_front_first(
    x_m: float, xs: list[float], lengths_m: float, own_length_m: float
) -> tuple[int, int, bool]:
    """:func:`neighbours` of a lane whose ``xs`` are front-first (non-increasing), by bisection:
    the same indices (the first of equal positions) and the same overlap (the nearest car on
    either side is the one that overlaps first)."""
    i = bisect_right(xs, -x_m, key=operator.neg)  # xs[:i] are ahead (x >= x_m)
    ahead = i - 1
    while ahead > 0 and xs[ahead - 1] == xs[ahead]:
        ahead -= 1
    behind = i if i < len(xs) else -1
    overlap = (ahead >= 0 and xs[ahead] - x_m < lengths_m) or (
        behind >= 0 and x_m - xs[behind] < own_length_m
    )
    return ahead, behind, overlap


def raw(
    speed_mps: float,
    on_ramp: bool,
    past_merge_start: bool,
    slots: tuple[
        tuple[float, float], tuple[float, float], tuple[float, float], tuple[float, float]
    ],
    range_m: float,
) -> np.ndarray:
    """The authors' raw layout (:data:`RAW_OBSERVATION_NAMES`) from the same ``slots`` as
    :func:`normalise` (front, rear, front-left, rear-left, each (v_other - v, gap) of
    :func:`slot`)."""
    front, rear, front_left, rear_left = slots
    out = [
        speed_mps,
        0.0 if on_ramp else 1.0,
        1.0 if on_ramp else 0.0,
        1.0 if past_merge_start else 0.0,
    ]
    for (rel_speed, gap), sign in (
        (rear_left, 1.0),
        (front_left, -1.0),
        (rear, 1.0),
        (front, -1.0),
    ):
        if gap >= range_m:  # empty
            out += (range_m, 0.0)
        else:
            out += (gap if gap > 0.0 else 0.0, sign * rel_speed)
    return np.array(out, dtype=RAW_DTYPE)


def normalised_from_raw(observation: np.ndarray, scale: ObservationScale) -> np.ndarray:
    """The normalised 12 entries (float32) of an authors' raw observation, as far as it tells.

    ``merge_legal`` becomes "on the ramp and past the merge start"; an empty raw slot (gap d_max)
    the paper's (v, d_max). Values keep the float16 rounding of the raw layout.
    """
    r = np.asarray(observation, dtype=np.float64)
    v, on_ramp = float(r[0]), r[2] > 0.5

    def slot_of(gap_i: int, sign: float) -> tuple[float, float]:
        gap = float(r[gap_i])
        if gap >= scale.range_m:
            return v, scale.range_m
        return sign * float(r[gap_i + 1]), gap

    slots = (slot_of(10, -1.0), slot_of(8, 1.0), slot_of(6, -1.0), slot_of(4, 1.0))
    values = normalise(v, on_ramp, bool(on_ramp and r[3] > 0.5), slots, scale)
    return np.array(values, dtype=np.float32)
