"""Top-down frames of the merge road for ``render_mode="rgb_array"``, drawn with numpy alone.

A frame shows the road from its start (left) to its end (right): the highway lane on top, the
ramp lane below it up to the ramp's dead end, the lane line between them solid before the merge
zone and dashed along it (where the ego may change lanes), the ego in red and the highway cars in
blue, each as long as its vehicle type. Cars still before the road start are not drawn.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

__all__ = ["COLOURS", "PX_PER_M", "RoadPicture"]

PX_PER_M = 4
"""Pixels per metre along and across the road."""
LANE_WIDTH_M = 4.0
"""Drawn width of a lane (m); SUMO's lanes are 3.2 m, widened so that a car reads at 4 px/m."""
MARGIN_PX = 8
"""Grass around the road (px)."""
CAR_INSET_PX = 3
"""Gap between a car and its lane's edges (px)."""
DASH_PX = (12, 8)
"""Lane-line dash and gap along the merge zone (px)."""

COLOURS: dict[str, tuple[int, int, int]] = {
    "grass": (84, 130, 53),
    "asphalt": (90, 90, 90),
    "line": (235, 235, 235),
    "ramp_end": (200, 40, 40),
    "ego": (220, 50, 47),
    "highway": (38, 110, 196),
}
"""RGB of each element of a frame."""


def _even(n: int) -> int:
    return n + (n % 2)  # video encoders want even sizes


@dataclass(frozen=True)
class RoadPicture:
    """The still part of a frame (road, lanes, lines), drawn once; :meth:`frame` adds the cars.

    Parameters
    ----------
    road_length_m, ramp_end_m, merge_start_m
        The road's geometry (metres from the road start).
    ego_length_m, highway_length_m
        The cars' lengths.
    """

    road_length_m: float
    ramp_end_m: float
    merge_start_m: float
    ego_length_m: float
    highway_length_m: float

    @property
    def lane_px(self) -> int:
        return round(LANE_WIDTH_M * PX_PER_M)

    @property
    def shape(self) -> tuple[int, int, int]:
        """(height, width, 3) of a frame."""
        width = _even(2 * MARGIN_PX + math.ceil(self.road_length_m * PX_PER_M))
        return _even(2 * MARGIN_PX + 2 * self.lane_px), width, 3

    def _x(self, x_m: float) -> int:
        return MARGIN_PX + round(x_m * PX_PER_M)

    def lane_top(self, on_ramp: bool) -> int:
        """The first pixel row of a lane."""
        return MARGIN_PX + (self.lane_px if on_ramp else 0)

    def background(self) -> np.ndarray:
        """The road without cars, ``uint8`` of :attr:`shape`."""
        frame = np.empty(self.shape, dtype=np.uint8)
        frame[:] = COLOURS["grass"]
        lane = self.lane_px
        top, end = MARGIN_PX, self._x(self.road_length_m)
        frame[top : top + lane, MARGIN_PX:end] = COLOURS["asphalt"]
        ramp_end = self._x(self.ramp_end_m)
        frame[top + lane : top + 2 * lane, MARGIN_PX:ramp_end] = COLOURS["asphalt"]
        frame[top + lane : top + 2 * lane, ramp_end - 2 : ramp_end] = COLOURS["ramp_end"]
        line = top + lane - 1
        merge = self._x(self.merge_start_m)
        frame[line : line + 2, MARGIN_PX:merge] = COLOURS["line"]
        dash, gap = DASH_PX
        for start in range(merge, ramp_end, dash + gap):
            frame[line : line + 2, start : min(start + dash, ramp_end)] = COLOURS["line"]
        return frame

    def frame(
        self,
        background: np.ndarray,
        ego_x_m: float,
        ego_on_ramp: bool,
        highway_x_m: Sequence[float],
    ) -> np.ndarray:
        """A new frame: ``background`` with the cars (front bumpers at the given x) drawn on."""
        frame = background.copy()
        cars = [(x, False, self.highway_length_m, "highway") for x in highway_x_m]
        cars.append((ego_x_m, ego_on_ramp, self.ego_length_m, "ego"))
        width = frame.shape[1]
        for x_m, on_ramp, length_m, colour in cars:
            front = min(self._x(x_m), width - MARGIN_PX)
            rear = max(self._x(x_m - length_m), MARGIN_PX)
            if front <= rear:  # not on the road yet
                continue
            top = self.lane_top(on_ramp) + CAR_INSET_PX
            frame[top : top + self.lane_px - 2 * CAR_INSET_PX, rear:front] = COLOURS[colour]
        return frame
