"""Training clock, time budget, periodic evaluation and checkpoints (real SB3, real libsumo).

Training time is driven by a fake time source injected into TrainingClock, advanced by a callback
at every env step, so the schedules are exact and nothing sleeps. The evaluation env runs in a
real worker process (forkserver), as in training runs.
"""

from __future__ import annotations

import csv
from functools import partial
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from stable_baselines3.common.callbacks import BaseCallback, CallbackList

from agents.callbacks import PeriodicEvaluation, TimeBudgetCallback, TrainingTracker
from agents.checkpoints import load_checkpoint, save_checkpoint
from agents.clock import TrainingClock, TrainingCounters
from agents.config import DqnConfig
from agents.dqn import BudgetDQN, build_dqn, make_flat_env
from agents.evaluation import make_eval_worker
from agents.networks import GreedyQPolicy
from agents.records import EVAL_COLUMNS, CsvLog
from sumo_merge import ScenarioConfig

STEP_S = 0.25
"""Fake training seconds per env step (a binary fraction: sums are exact)."""
EVAL_S = 5.0
"""Fake wall seconds one evaluation takes."""


class FakeTime:
    """A settable time source."""

    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now

    def advance(self, seconds: float) -> None:
        self.now += seconds


class Advance(BaseCallback):
    """Advances the fake time by ``seconds`` at every env step."""

    def __init__(self, fake: FakeTime, seconds: float) -> None:
        super().__init__()
        self.fake, self.seconds = fake, seconds

    def _on_step(self) -> bool:
        self.fake.advance(self.seconds)
        return True


class Crash(BaseCallback):
    """Raises at step ``at``: a run killed mid-training."""

    def __init__(self, at: int) -> None:
        super().__init__()
        self.at = at

    def _on_step(self) -> bool:
        if self.num_timesteps >= self.at:
            raise RuntimeError("simulated crash")
        return True


@pytest.fixture(scope="module")
def eval_worker():
    worker = make_eval_worker(partial(make_flat_env, ScenarioConfig(), "paper"))
    yield worker
    worker.close()


def _slow_greedy(fake: FakeTime):
    """Greedy policy factory whose evaluation takes EVAL_S fake seconds (clock paused)."""

    def build(model):
        fake.advance(EVAL_S)
        return GreedyQPolicy.from_model(model)

    return build


def _train_with_evaluation(tmp_path, eval_worker, *, budget_s, extra=()):
    fake = FakeTime()
    clock = TrainingClock(time_fn=fake)
    counters = TrainingCounters()
    config = DqnConfig(budget_s=budget_s, buffer_size=10_000)
    env = make_flat_env(ScenarioConfig())
    evaluation = PeriodicEvaluation(
        eval_worker,
        clock,
        tmp_path / "eval.csv",
        every_s=1.0,
        episodes=2,
        seed=500,
        counters=counters,
        policy_fn=_slow_greedy(fake),
    )
    callbacks = [
        TrainingTracker(clock, counters),
        Advance(fake, STEP_S),
        evaluation,
        TimeBudgetCallback(clock, budget_s),
        *extra,
    ]
    model = build_dqn(env, config, clock=clock)
    try:
        model.learn(10**9, callback=CallbackList(callbacks))
    finally:
        env.close()
    return model, clock, evaluation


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


def test_rows_at_training_times_and_budget_stops(tmp_path, eval_worker):
    model, clock, evaluation = _train_with_evaluation(tmp_path, eval_worker, budget_s=6.0)
    # The budget counts training time only: 6 s / 0.25 s per step, although every evaluation
    # also took 5 s of (fake) wall time.
    assert model.num_timesteps == 24
    assert clock.elapsed_s == 6.0
    df = pd.read_csv(tmp_path / "eval.csv")
    assert list(df.columns) == list(EVAL_COLUMNS)
    assert df["training_time_s"].tolist() == [0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
    assert df["env_steps"].tolist() == [0, 4, 8, 12, 16, 20, 24]
    assert df["agent_steps"].tolist() == df["env_steps"].tolist()
    assert (df["eval_duration_s"] == EVAL_S).all()
    # Wall time of row k: k s of training plus k earlier evaluations of 5 s.
    assert df["wall_time_s"].tolist() == [k * (1.0 + EVAL_S) for k in range(7)]
    assert clock.wall_s == 6.0 + 7 * EVAL_S
    assert df["finish_rate"].between(0, 1).all() and df["collision_rate"].between(0, 1).all()
    results = evaluation.last_results
    assert [r["seed"] for r in results] == [500, 501]
    assert np.isclose(df["mean_episode_reward"].iloc[-1], np.mean([r["reward"] for r in results]))


def test_csv_survives_an_exception_mid_training(tmp_path, eval_worker):
    with pytest.raises(RuntimeError, match="simulated crash"):
        _train_with_evaluation(tmp_path, eval_worker, budget_s=60.0, extra=[Crash(at=10)])
    with open(tmp_path / "eval.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [float(r["training_time_s"]) for r in rows] == [0.0, 1.0, 2.0]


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


def test_eval_log_appends_and_truncates(tmp_path):
    log = CsvLog(tmp_path / "eval.csv", columns=("a", "b"))
    for k in range(4):
        log.append({"a": k, "b": 0.5 * k})
    assert log.n_rows == 4
    with pytest.raises(ValueError, match="differ"):
        log.append({"a": 1})
    moved = log.truncate(2, tmp_path / "discarded.csv")
    assert moved == 2 and log.n_rows == 2
    assert [r["a"] for r in CsvLog(tmp_path / "eval.csv", ("a", "b")).read()] == ["0", "1"]
    assert [r["b"] for r in CsvLog(tmp_path / "discarded.csv", ("a", "b")).read()] == [
        "1.0",
        "1.5",
    ]
    with pytest.raises(ValueError, match="header"):
        CsvLog(tmp_path / "eval.csv", columns=("x",))
    assert Path(tmp_path / "eval.csv").read_text().startswith("a,b\n")
