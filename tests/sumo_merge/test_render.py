"""render_mode="rgb_array": top-down frames of the env's state, recorded by RecordVideo."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import sumo_merge
from sumo_merge import InitialState, SumoMergeEnv
from sumo_merge.render import COLOURS, PX_PER_M

pytestmark = pytest.mark.sumo


def _columns_of(frame: np.ndarray, colour: str, rows: slice) -> np.ndarray:
    """The pixel columns where ``colour`` appears in ``rows``."""
    hit = np.all(frame[rows] == np.array(COLOURS[colour], dtype=np.uint8), axis=-1)
    return np.flatnonzero(hit.any(axis=0))


def test_frames_show_the_cars_where_the_env_has_them():
    env = SumoMergeEnv(render_mode="rgb_array")
    try:
        assert env.metadata["render_fps"] == pytest.approx(10.0)  # one frame per 0.1 s step
        road = env.render()
        start = InitialState(ego_x_m=40.0, highway=((120.0, 20.0), (200.0, 20.0)))
        env.reset(seed=0, options={"initial_state": start})
        frame = env.render()
    finally:
        env.close()
    assert frame.dtype == np.uint8 and frame.shape == road.shape and frame.shape[2] == 3
    assert frame.shape[0] % 2 == 0 and frame.shape[1] % 2 == 0  # what video encoders need
    assert frame.shape[1] >= env.road_length_m * PX_PER_M
    picture = env._picture
    top, lane = picture.lane_top(False), picture.lane_px
    highway, ramp = slice(top, top + lane), slice(top + lane, top + 2 * lane)
    # The ego on the ramp, its front at 40 m (one SUMO insertion step later: a few px on).
    ego = _columns_of(frame, "ego", ramp)
    assert ego.size and not _columns_of(frame, "ego", highway).size
    assert ego.max() == pytest.approx(picture._x(env._ego_x), abs=1)
    cars = _columns_of(frame, "highway", highway)
    assert not _columns_of(frame, "highway", ramp).size
    gaps = np.flatnonzero(np.diff(cars) > 1)
    assert len(gaps) + 1 == 2  # two highway cars, drawn apart
    assert not _columns_of(road, "ego", slice(None)).size  # before the first reset: no cars


def test_a_two_lane_frame_shows_the_ego_s_lane_alone():
    """The picture has one highway lane, the ego's: a car on the lane to its left is not drawn
    there (it would look like a collision)."""
    scenario = sumo_merge.ScenarioConfig.from_profile("two-lane", traffic="paper")
    env = SumoMergeEnv(scenario, render_mode="rgb_array")
    try:
        start = InitialState(ego_x_m=40.0, highway=((120.0, 9.0, 0), (200.0, 9.0, 1)))
        env.reset(seed=0, options={"initial_state": start})
        frame = env.render()
    finally:
        env.close()
    picture = env._picture
    top, lane = picture.lane_top(False), picture.lane_px
    cars = _columns_of(frame, "highway", slice(top, top + lane))
    assert cars.size and cars.max() <= picture._x(125.0)  # the rightmost lane's car alone


def test_a_mode_the_env_does_not_have_is_refused(monkeypatch):
    with pytest.raises(ValueError, match="render_mode = 'ansi': expected None or one of"):
        SumoMergeEnv(render_mode="ansi")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(ValueError, match="render_mode = 'human': sumo-gui needs a display"):
        SumoMergeEnv(render_mode="human")


def test_record_video_records_one_frame_per_step(tmp_path):
    pytest.importorskip("moviepy", reason="the video extra: pip install -e '.[video]'")
    imageio = pytest.importorskip("imageio")
    env = gym.wrappers.RecordVideo(
        gym.make(sumo_merge.ENV_ID, render_mode="rgb_array"),
        str(tmp_path),
        episode_trigger=lambda episode: episode == 0,
        disable_logger=True,
    )
    env.reset(seed=5)
    steps, done = 0, False
    while not done:
        _, _, terminated, truncated, _ = env.step(np.array([1.0, 0.0], dtype=np.float32))
        steps += 1
        done = terminated or truncated
        if not done:  # the reset's frame and one per step (the episode's end writes the video)
            assert len(env.recorded_frames) == steps + 1
            assert env.recorded_frames[-1].shape == env.recorded_frames[0].shape
    env.close()
    assert steps > 50
    (video,) = tmp_path.glob("*.mp4")
    with imageio.get_reader(video) as reader:
        # moviepy rounds the clip's duration at 10 fps and may drop the last frame
        assert reader.count_frames() in (steps, steps + 1)
