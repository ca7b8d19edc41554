"""Time budget and periodic evaluation on the training clock (real SB3, real libsumo).

Training time is driven by a fake time source injected into TrainingClock, advanced by a callback
at every env step, so the schedules are exact and nothing sleeps. The evaluation env runs in a
real worker process (forkserver), as in training runs.
"""

from __future__ import annotations

import csv
from functools import partial

import numpy as np
import pandas as pd
import pytest
from stable_baselines3.common.callbacks import BaseCallback, CallbackList

from agents.callbacks import (
    LOG_REDRAW_INTERVAL_S,
    PeriodicEvaluation,
    TimeBudgetCallback,
    TrainingTimeProgressBar,
    TrainingTracker,
)
from agents.clock import TrainingClock, TrainingCounters
from agents.config import DqnConfig
from agents.dqn import build_dqn, make_flat_env
from agents.evaluation import make_eval_worker
from agents.networks import GreedyQPolicy
from agents.records import EVAL_COLUMNS
from sumo_merge import ScenarioConfig
from tests.conftest import Advance, FakeTime

pytestmark = pytest.mark.sumo

STEP_S = 0.25
"""Fake training seconds per env step (a binary fraction: sums are exact)."""
EVAL_S = 5.0
"""Fake wall seconds one evaluation takes."""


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


def _evaluation(mode: str, run_seed: int = 0) -> PeriodicEvaluation:
    """An evaluation callback of 3 episodes from seed 100 (no env: only its seeds are used)."""
    return PeriodicEvaluation(
        None, TrainingClock(), "no-such-dir/eval.csv", 1.0, 3, 100, seeds=mode, run_seed=run_seed
    )


def test_evaluation_episodes_per_protocol():
    """per_evaluation: new episodes at every point, the same for every run; same: one set;
    fresh: the run's own draws."""
    per = _evaluation("per_evaluation")
    assert per.episode_seeds(0) == [100, 101, 102] and per.episode_seeds(2) == [106, 107, 108]
    assert _evaluation("per_evaluation", run_seed=5).episode_seeds(2) == per.episode_seeds(2)
    same = _evaluation("same")
    assert same.episode_seeds(0) == same.episode_seeds(7) == [100, 101, 102]
    fresh = _evaluation("fresh", run_seed=1)
    assert fresh.episode_seeds(3) == _evaluation("fresh", run_seed=1).episode_seeds(3)
    assert fresh.episode_seeds(3) != fresh.episode_seeds(4)
    assert fresh.episode_seeds(3) != _evaluation("fresh", run_seed=2).episode_seeds(3)
    with pytest.raises(ValueError, match="seeds = 'lucky'"):
        _evaluation("lucky")


class _Stream:
    """A text stream that says whether it is a terminal."""

    def __init__(self, terminal: bool) -> None:
        self.terminal, self.text = terminal, []

    def isatty(self) -> bool:
        return self.terminal

    def write(self, text: str) -> None:
        self.text.append(text)

    def flush(self) -> None:
        pass


@pytest.mark.parametrize("terminal", [True, False])
def test_the_progress_bar_redraws_rarely_into_a_log(monkeypatch, terminal):
    """Into a terminal the bar redraws as tqdm likes; into a file or pipe every 30 s."""
    stream = _Stream(terminal)
    monkeypatch.setattr("sys.stderr", stream)
    bar = TrainingTimeProgressBar(TrainingClock(time_fn=FakeTime()), budget_s=10.0)
    bar._on_training_start()
    assert bar._bar.mininterval == (0.1 if terminal else LOG_REDRAW_INTERVAL_S)
    bar._on_training_end()
    assert "training time" in "".join(stream.text)
