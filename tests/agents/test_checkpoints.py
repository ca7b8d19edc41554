"""Atomic checkpoints: model, replay buffer (only its filled rows) and clock, safe against kills."""

from __future__ import annotations

import numpy as np
import pytest

from agents.checkpoints import load_checkpoint, save_checkpoint
from agents.clock import TrainingClock
from agents.config import DqnConfig
from agents.dqn import BudgetDQN, build_dqn, make_flat_env
from sumo_merge import ScenarioConfig
from tests.conftest import FakeTime

pytestmark = pytest.mark.sumo


def test_checkpoint_round_trip_and_atomicity(tmp_path):
    fake = FakeTime()
    clock = TrainingClock(time_fn=fake)
    env = make_flat_env(ScenarioConfig())
    try:
        model = build_dqn(
            env, DqnConfig(budget_s=None, budget_steps=200, buffer_size=50_000), clock=clock
        )
        model.learn(128)  # SB3 collects whole rollouts of train_freq = 16 steps
        path = tmp_path / "checkpoint.zip"
        clock.start()
        fake.advance(7.0)
        first = save_checkpoint(model, path, {"note": "first"})
        model.learn(80, reset_num_timesteps=False)
        second = save_checkpoint(model, path, {"note": "second"})
        # A kill while writing the third checkpoint: the buffer is written, the zip is not.
        model.learn(16, reset_num_timesteps=False)

        def killed(*args, **kwargs):
            raise KeyboardInterrupt

        model.save = killed
        with pytest.raises(KeyboardInterrupt):
            save_checkpoint(model, path, {"note": "third"})
    finally:
        env.close()
    assert first["num_timesteps"] == 128 and second["num_timesteps"] == 208
    assert not list(tmp_path.glob("*.tmp"))
    names = sorted(p.name for p in tmp_path.iterdir())
    # The half-written third checkpoint left its buffer; the complete second one is intact.
    assert "checkpoint_replay_buffer_208.pkl" in names
    assert "checkpoint_replay_buffer_128.pkl" not in names
    loaded, state = load_checkpoint(path, model_class=BudgetDQN)
    assert state["note"] == "second" and loaded.num_timesteps == 208
    assert state["clock"]["training_time_s"] == 7.0
    assert loaded.training_clock.elapsed_s == 7.0 and not loaded.training_clock.started
    buffer = loaded.replay_buffer
    assert buffer.pos == 208 and buffer.observations.shape[0] == 50_000
    assert np.array_equal(buffer.observations[:208], model.replay_buffer.observations[:208])
    assert not buffer.observations[208:].any()
    # Only the filled rows are pickled: far less than the 50,000-row capacity.
    buffer_bytes = (tmp_path / "checkpoint_replay_buffer_208.pkl").stat().st_size
    assert buffer_bytes < 200_000
