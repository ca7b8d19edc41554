"""SB3 callbacks that measure training by the clock: budgets, progress, evaluations, checkpoints.

* :class:`TrainingTracker`: starts/pauses the :class:`agents.clock.TrainingClock` with ``learn()``
  and counts low-level env steps (``info["low_level_steps"]`` for the high level, else 1 per step)
  and episodes.
* :class:`TimeBudgetCallback`: stops ``learn()`` once ``budget_s`` of training time is used.
  A step budget is SB3's ``total_timesteps``, made exact by :class:`StepBudgetCallback`.
* :class:`PeriodicEvaluation`: every ``eval_every_s`` of training time (and at 0 s) pauses the
  clock, runs the evaluation episodes and appends one row to ``eval.csv`` at once.
* :class:`PeriodicCheckpoint`: calls a save function every ``every_s`` of training time (at the
  start of a rollout).
* :class:`TrainingTimeProgressBar`: a tqdm bar over training seconds (time budgets; step budgets
  use SB3's ``progress_bar``).
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import VecEnv
from tqdm import tqdm

from sumo_merge.validation import is_int, is_real

from .clock import TrainingClock, TrainingCounters, due, next_index
from .evaluation import (
    EpisodeRunner,
    PolicyFactory,
    PolicySnapshot,
    evaluation_row,
    evaluation_seeds,
)
from .networks import GreedyQPolicy
from .records import EVAL_COLUMNS, CsvLog, snapshot_name

__all__ = [
    "PeriodicCheckpoint",
    "PeriodicEvaluation",
    "StepBudgetCallback",
    "TimeBudgetCallback",
    "TrainingTimeProgressBar",
    "TrainingTracker",
]


class TrainingTracker(BaseCallback):
    """Runs the clock during ``learn()`` and counts env steps and episodes.

    Put it first in a ``CallbackList``: the clock starts (or resumes) at the start of training,
    before the other callbacks look at it, and pauses when ``learn()`` returns.
    """

    def __init__(self, clock: TrainingClock, counters: TrainingCounters) -> None:
        super().__init__()
        self.clock = clock
        self.counters = counters

    def _on_training_start(self) -> None:
        if not self.clock.started:
            self.clock.start()
        elif not self.clock.running:
            self.clock.resume()

    def _on_step(self) -> bool:
        steps = 0
        for info in self.locals["infos"]:
            steps += int(info.get("low_level_steps", 1))
        self.counters.env_steps += steps
        self.counters.episodes += int(np.count_nonzero(self.locals["dones"]))
        return True

    def _on_training_end(self) -> None:
        if self.clock.running:
            self.clock.pause()


class TimeBudgetCallback(BaseCallback):
    """Stops ``learn()`` at the first step at which ``budget_s`` of training time is used."""

    def __init__(self, clock: TrainingClock, budget_s: float) -> None:
        super().__init__()
        if not (is_real(budget_s) and budget_s > 0):
            raise ValueError(f"TimeBudgetCallback budget_s = {budget_s!r}: expected a number > 0")
        self.clock = clock
        self.budget_s = float(budget_s)

    def _on_step(self) -> bool:
        return self.clock.elapsed_s < self.budget_s


class StepBudgetCallback(BaseCallback):
    """Stops ``learn()`` exactly at ``budget_steps`` agent steps.

    SB3 alone stops at the end of the rollout (``train_freq`` steps) that reaches
    ``total_timesteps``, which overshoots after a checkpoint taken mid-rollout.
    """

    def __init__(self, budget_steps: int) -> None:
        super().__init__()
        if not (is_int(budget_steps) and budget_steps >= 1):
            raise ValueError(f"StepBudgetCallback budget_steps = {budget_steps!r}: expected >= 1")
        self.budget_steps = budget_steps

    def _on_step(self) -> bool:
        return self.num_timesteps < self.budget_steps


LOG_REDRAW_INTERVAL_S = 30.0
"""Seconds between redraws of a progress bar written to a file or pipe instead of a terminal."""


def _is_terminal(stream: Any) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):  # no isatty, or a closed stream
        return False


class TrainingTimeProgressBar(BaseCallback):
    """A tqdm bar over seconds of training time (for time budgets).

    Parameters
    ----------
    clock, budget_s
        The training clock and the budget the bar fills up to.
    update_every_steps
        Steps between updates of the bar (tqdm throttles drawing itself, too).
    """

    def __init__(self, clock: TrainingClock, budget_s: float, update_every_steps: int = 64) -> None:
        super().__init__()
        self.clock = clock
        self.budget_s = float(budget_s)
        self.update_every_steps = max(1, int(update_every_steps))
        self._bar: Any = None

    def _on_training_start(self) -> None:
        self._bar = tqdm(
            total=self.budget_s,
            initial=min(self.clock.elapsed_s, self.budget_s),
            unit="s",
            desc="training time",
            bar_format="{l_bar}{bar}| {n:.1f}/{total:.0f} s [wall {elapsed}<{remaining}]",
            # into a log file (no terminal) a redraw every 30 s, not every 0.1 s
            mininterval=0.1 if _is_terminal(sys.stderr) else LOG_REDRAW_INTERVAL_S,
        )

    def _sync(self) -> None:
        if self._bar is not None:
            self._bar.update(min(self.clock.elapsed_s, self.budget_s) - self._bar.n)

    def _on_step(self) -> bool:
        if self.n_calls % self.update_every_steps == 0:
            self._sync()
        return True

    def _on_training_end(self) -> None:
        self._sync()
        if self._bar is not None:
            self._bar.close()
            self._bar = None


class PeriodicEvaluation(BaseCallback):
    """Greedy evaluations at 0 s and every ``every_s`` seconds of training time, one CSV row each.

    At the first step at which the training clock reaches ``k * every_s`` (k = 0, 1, ...) the
    clock is paused, the evaluation env runs ``episodes`` episodes of the policy built by
    ``policy_fn(model)`` (greedy by default), and a row (:data:`EVAL_COLUMNS`) is appended to the
    CSV and recorded in SB3's logger as ``eval/*``. A step where the clock jumped several periods
    (a slow step) evaluates once. With ``final=True``, ``learn()``'s end evaluates the final model
    unless the last step was already evaluated.

    Parameters
    ----------
    eval_env
        An :class:`agents.evaluation.EpisodeRunner` (this process) or a one-env VecEnv of one
        (:func:`agents.evaluation.make_eval_worker`, another process).
    clock
        The training clock.
    log
        The CSV (a :class:`agents.records.CsvLog` of :data:`agents.records.EVAL_COLUMNS` or a
        path).
    every_s
        Seconds of training time between evaluations.
    episodes
        Episodes per evaluation.
    seed
        First reset seed of the evaluation episodes.
    counters
        Env steps and episodes for the rows; None uses SB3's ``num_timesteps`` and
        ``_episode_num``.
    policy_fn
        Model -> picklable policy (observation -> action).
    next_index
        k of the next evaluation (a resumed run continues its schedule).
    final
        Evaluate at the end of ``learn()``.
    seeds
        Which episodes evaluation i runs (:attr:`agents.config.DqnSettings.eval_seeds`):
        ``"per_evaluation"`` (``seed + i * episodes + k``), ``"same"`` (``seed + k``) or
        ``"fresh"`` (drawn from ``(run_seed, i)``).
    run_seed
        The run's seed (``"fresh"`` seeds only).
    snapshot_dir
        Instead of running the episodes, write a :class:`agents.evaluation.PolicySnapshot` of
        evaluation i to ``snapshot_dir / snapshot_name(i)`` and go on training (the clock is
        paused only while the file is written); the CSV is then written by whoever evaluates
        the snapshots (:func:`agents.train.evaluate_snapshots`).
    """

    def __init__(
        self,
        eval_env: EpisodeRunner | VecEnv,
        clock: TrainingClock,
        log: CsvLog | str | os.PathLike[str],
        every_s: float,
        episodes: int,
        seed: int,
        counters: TrainingCounters | None = None,
        *,
        policy_fn: PolicyFactory = GreedyQPolicy.from_model,
        next_index: int = 0,
        final: bool = True,
        seeds: str = "same",
        run_seed: int = 0,
        snapshot_dir: str | os.PathLike[str] | None = None,
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose)
        if isinstance(eval_env, VecEnv) and eval_env.num_envs != 1:
            raise ValueError(f"eval_env must hold one env, got {eval_env.num_envs}")
        if not every_s > 0:
            raise ValueError(f"every_s = {every_s!r}: expected > 0")
        self.eval_env = eval_env
        self.clock = clock
        self.log = log if isinstance(log, CsvLog) else CsvLog(log, EVAL_COLUMNS)
        self.every_s = float(every_s)
        self.first_seed, self.episodes, self.seed_mode = int(seed), int(episodes), seeds
        self.run_seed = int(run_seed)
        self.episode_seeds(0)  # an unknown seed mode fails here
        self.snapshot_dir = None if snapshot_dir is None else Path(snapshot_dir)
        self.counters = counters
        self.policy_fn = policy_fn
        self.next_index = int(next_index)
        self.final = final
        self.last_results: list[dict[str, Any]] = []
        """Per-episode results of the latest evaluation (:data:`sumo_merge.EPISODE_COLUMNS`)."""
        self._last_eval_timesteps: int | None = None

    def episode_seeds(self, index: int) -> list[int]:
        """Reset seeds of the episodes of evaluation ``index`` (see ``seeds``)."""
        return evaluation_seeds(
            self.seed_mode, self.first_seed, self.episodes, index, self.run_seed
        )

    def _maybe_evaluate(self) -> None:
        elapsed = self.clock.elapsed_s
        if due(elapsed, self.next_index, self.every_s):
            index = self.next_index
            self.next_index = next_index(elapsed, self.every_s, self.next_index)
            self.evaluate(index)

    def _on_training_start(self) -> None:
        # The 0 s evaluation of a new run. A resumed run evaluates at its first step, as the run
        # it continues would have: its checkpoint was taken at a rollout's start, before that step.
        if self.model.num_timesteps == 0:
            self._maybe_evaluate()

    def _on_step(self) -> bool:
        self._maybe_evaluate()
        return True

    def _on_training_end(self) -> None:
        if self.final and self._last_eval_timesteps != self.model.num_timesteps:
            self.evaluate(self.next_index)

    def evaluate(self, index: int) -> dict[str, Any]:
        """Run evaluation ``index`` now (clock paused) and append its row, or write its snapshot
        (``snapshot_dir``); returns the row (or the snapshot's counters)."""
        seeds = self.episode_seeds(index)
        counters = self.counters
        env_steps = counters.env_steps if counters else self.model.num_timesteps
        episodes = counters.episodes if counters else int(self.model._episode_num)
        with self.clock.paused():
            training_s = self.clock.elapsed_s
            wall_start = self.clock.wall_s
            policy = self.policy_fn(self.model)
            if self.snapshot_dir is not None:
                snapshot = PolicySnapshot(
                    index,
                    training_s,
                    env_steps,
                    int(self.model.num_timesteps),
                    episodes,
                    wall_start,
                    tuple(seeds),
                    policy,
                )
                snapshot.save(self.snapshot_dir / snapshot_name(index))
                self._last_eval_timesteps = self.model.num_timesteps
                return {"training_time_s": training_s, "env_steps": env_steps}
            if isinstance(self.eval_env, VecEnv):
                results = self.eval_env.env_method("run_episodes", policy, seeds, indices=[0])[0]
            else:
                results = self.eval_env.run_episodes(policy, seeds)
            duration = self.clock.wall_s - wall_start
        row = evaluation_row(
            results,
            training_time_s=training_s,
            env_steps=env_steps,
            agent_steps=int(self.model.num_timesteps),
            episodes=episodes,
            wall_time_s=wall_start,
            eval_duration_s=duration,
        )
        self.log.append(row)
        self.last_results = results
        self._last_eval_timesteps = self.model.num_timesteps
        for key in ("mean_episode_reward", "finish_rate", "collision_rate", "training_time_s"):
            self.logger.record(f"eval/{key}", row[key])
        self.logger.dump(self.model.num_timesteps)
        return row


class PeriodicCheckpoint(BaseCallback):
    """Calls ``save_fn()`` (clock paused) every ``every_s`` seconds of training time.

    The clock is read, and the checkpoint written, at the start of each rollout: there the
    previous rollout's transitions are stored and its gradient steps taken, so the checkpoint
    holds nothing in flight and a run resumed from it continues exactly
    (:mod:`agents.checkpoints`).

    Parameters
    ----------
    clock
        The training clock.
    every_s
        Seconds of training time between checkpoints; None: never (only explicit saves).
    save_fn
        Writes the checkpoint (e.g. :func:`save_checkpoint` with the run's state).
    next_index
        k of the next checkpoint at ``k * every_s`` (k >= 1).
    """

    def __init__(
        self,
        clock: TrainingClock,
        every_s: float | None,
        save_fn: Callable[[], Any],
        next_index: int = 1,
    ) -> None:
        super().__init__()
        self.clock = clock
        self.every_s = every_s
        self.save_fn = save_fn
        self.next_index = max(1, int(next_index))

    def _on_rollout_start(self) -> None:
        if self.every_s is not None:
            elapsed = self.clock.elapsed_s
            if due(elapsed, self.next_index, self.every_s):
                self.next_index = next_index(elapsed, self.every_s, self.next_index)
                with self.clock.paused():
                    self.save_fn()

    def _on_step(self) -> bool:
        return True
