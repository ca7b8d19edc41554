"""Initial traffic and inflow of the two presets (SPEC section 3), drawn from an injected Generator."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .config import NGSIM_MEAN_HEADWAY_M, NGSIM_MEAN_SPEED_MPS


@dataclass(frozen=True)
class PaperTraffic:
    """The paper's layout (III-B): car i (1-based) at spacing (i - 1) + N(headway, std)."""

    spacing_m: float = 50.0
    """Distance between the nominal positions of successive cars."""
    headway_mean_m: float = NGSIM_MEAN_HEADWAY_M
    """Mean of the random offset of every car (and so the first car's mean position)."""
    headway_std_m: float = 1.0
    speed_mean_mps: float = NGSIM_MEAN_SPEED_MPS
    speed_std_mps: float = 1.0


@dataclass(frozen=True)
class DenseTraffic:
    """The authors' code: the road filled at NGSIM headways, then fed by an inflow at 0 m."""

    gap_mean_m: float = NGSIM_MEAN_HEADWAY_M
    """Mean front-to-front distance of successive cars (initial layout and inflow)."""
    gap_std_m: float = 1.0
    gap_clip_m: float = 3.0
    """Gaps are clipped to gap_mean_m +/- this."""
    shift_max_m: float = 8.63
    """Each initial car is moved back by U[0, shift_max_m]."""
    speed_mean_mps: float = 9.0
    speed_std_mps: float = 1.0
    speed_low_mps: float = 6.0
    speed_high_mps: float = 12.0


PAPER = PaperTraffic()
DENSE = DenseTraffic()


def ego_speed(rng: np.random.Generator, min_speed_mps: float, max_speed_mps: float) -> float:
    """The ego's initial speed: N(9.01, 1) m/s clipped to [v_min, v_max]."""
    v = rng.normal(PAPER.speed_mean_mps, PAPER.speed_std_mps)
    return float(min(max(v, min_speed_mps), max_speed_mps))


def paper_cars(
    rng: np.random.Generator,
    n_cars: int,
    road_length_m: float,
    min_speed_mps: float,
    max_speed_mps: float,
    p: PaperTraffic = PAPER,
) -> list[tuple[float, float]]:
    """(x, v) of the highway cars, rearmost first; cars placed off the road are dropped."""
    offsets = rng.normal(p.headway_mean_m, p.headway_std_m, size=n_cars)
    speeds = np.clip(
        rng.normal(p.speed_mean_mps, p.speed_std_mps, size=n_cars), min_speed_mps, max_speed_mps
    )
    xs = p.spacing_m * np.arange(n_cars) + offsets
    return [
        (float(x), float(v)) for x, v in zip(xs, speeds, strict=True) if 0.0 <= x < road_length_m
    ]


def dense_gap(rng: np.random.Generator, d: DenseTraffic = DENSE) -> float:
    """A front-to-front gap: N(23.28, 1) m clipped to +/- 3 m."""
    g = rng.normal(d.gap_mean_m, d.gap_std_m)
    return float(min(max(g, d.gap_mean_m - d.gap_clip_m), d.gap_mean_m + d.gap_clip_m))


def dense_speed(
    rng: np.random.Generator, min_speed_mps: float, max_speed_mps: float, d: DenseTraffic = DENSE
) -> float:
    """A speed: N(9, 1) m/s clipped to [6, 12] m/s, then to [v_min, v_max]."""
    v = min(max(rng.normal(d.speed_mean_mps, d.speed_std_mps), d.speed_low_mps), d.speed_high_mps)
    return float(min(max(v, min_speed_mps), max_speed_mps))


def dense_cars(
    rng: np.random.Generator,
    road_length_m: float,
    min_speed_mps: float,
    max_speed_mps: float,
    d: DenseTraffic = DENSE,
) -> list[tuple[float, float]]:
    """(x, v) of the initial dense traffic over the whole road, rearmost first."""
    positions = []
    x = dense_gap(rng, d)
    while x < road_length_m:
        positions.append(x)
        x += dense_gap(rng, d)
    shifts = rng.uniform(-d.shift_max_m, 0.0, size=len(positions))
    cars = []
    for x0, shift in zip(positions, shifts, strict=True):
        x = x0 + float(shift)
        if x >= 0.0:
            cars.append((x, dense_speed(rng, min_speed_mps, max_speed_mps, d)))
    return cars
