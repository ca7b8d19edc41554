"""The training clock: training time excludes pauses; wall time does not; both restore."""

from __future__ import annotations

import time

import pytest

from agents.clock import TrainingClock, due, next_index
from tests.conftest import FakeTime


def test_clock_excludes_pauses_and_restores():
    fake = FakeTime()
    clock = TrainingClock(time_fn=fake)
    assert clock.elapsed_s == 0.0 and not clock.started
    clock.start()
    fake.advance(2.0)
    with clock.paused():
        fake.advance(10.0)
        assert clock.elapsed_s == 2.0
    fake.advance(1.0)
    assert clock.elapsed_s == 3.0 and clock.wall_s == 13.0
    clock.pause()
    with clock.paused():  # a no-op when not running
        fake.advance(4.0)
    assert clock.elapsed_s == 3.0 and clock.wall_s == 17.0
    with pytest.raises(RuntimeError):
        clock.pause()
    with pytest.raises(RuntimeError):
        clock.start()
    restored = TrainingClock.from_state(clock.state_dict(), time_fn=fake)
    restored.start()
    fake.advance(0.5)
    assert restored.elapsed_s == 3.5 and restored.wall_s == 17.5
    with pytest.raises(ValueError, match="training_time_s"):
        TrainingClock(training_time_s=-1.0)


def test_schedule_points_tolerate_float_sums():
    assert due(0.6, 3, 0.2)  # 3 * 0.2 > 0.6 in floats
    assert not due(0.59, 3, 0.2)
    assert next_index(0.6, 0.2, 3) == 4
    assert next_index(1.05, 0.2, 3) == 6  # a slow step skips the points it jumped over


def test_training_time_and_wall_time_can_come_from_different_sources():
    """A CPU-time clock (parallel runs on one machine) still reports the run's wall time."""
    cpu, wall = FakeTime(), FakeTime()
    clock = TrainingClock(cpu, wall_fn=wall)
    clock.start()
    cpu.advance(1.0)
    wall.advance(3.0)
    assert (clock.elapsed_s, clock.wall_s) == (1.0, 3.0)
    restored = TrainingClock.from_state(clock.state_dict(), cpu, wall)
    restored.start()
    cpu.advance(0.5)
    wall.advance(2.0)
    assert (restored.elapsed_s, restored.wall_s) == (1.5, 5.0)
    assert TrainingClock.measuring("process_cpu")._time is time.process_time
    assert TrainingClock.measuring("wall")._time is time.perf_counter
    with pytest.raises(ValueError, match="clock 'gpu': expected one of"):
        TrainingClock.measuring("gpu")
