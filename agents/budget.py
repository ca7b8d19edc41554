"""Training budgets, periodic evaluation, checkpoints and the training driver of the DQN agents.

The paper (IV-B) gives each agent 200 s of *training time* and evaluates it every 0.2 s of
training time with 10 greedy episodes; evaluation time does not count. This module measures that
time and schedules everything by it, through SB3 callbacks:

* :class:`TrainingClock`: seconds of training time (wall time with pauses for evaluation and
  checkpoints taken out) and the run's wall time; an injectable ``time_fn`` for tests.
* :class:`TrainingTracker`: starts/pauses the clock with ``learn()`` and counts low-level env
  steps (``info["low_level_steps"]`` for the high level, else 1 per step) and episodes.
* :class:`TimeBudgetCallback`: stops ``learn()`` once ``budget_s`` of training time is used.
  A step budget is SB3's ``total_timesteps``, made exact by :class:`StepBudgetCallback`.
* :class:`PeriodicEvaluation`: every ``eval_every_s`` of training time (and at 0 s) pauses the
  clock, runs ``eval_episodes`` greedy episodes on the evaluation env and appends one row to
  ``eval.csv`` at once (open, append, close: a killed run keeps every row it measured).
* :class:`PeriodicCheckpoint`, :func:`save_checkpoint`, :func:`load_checkpoint`: atomic
  checkpoints (model, replay buffer, clock, counters, config) to continue a killed run.
* :class:`TrainingTimeProgressBar`: a tqdm bar over training seconds (time budgets; step budgets
  use SB3's ``progress_bar``).

Evaluation process
------------------
libsumo runs one simulation per process, so the evaluation env lives in a worker process: an SB3
:class:`~stable_baselines3.common.vec_env.SubprocVecEnv` with one env wrapped in
:class:`EpisodeRunner` (:func:`make_eval_worker`). Instead of one pipe round trip per env step
(about 0.25 ms here, ten times a SUMO step), each evaluation sends a numpy snapshot of the greedy
policy (:class:`agents.dqn.GreedyQPolicy`, a few kB) with ``env_method("run_episodes", ...)`` and
gets the episode results back: one round trip per evaluation. The start method is ``forkserver``
by default: ``fork`` starts in 25 ms instead of about 2 s but copies a process that has torch's
thread pools (and possibly a live libsumo) loaded, which is unsafe once the worker runs torch (the
skills of the high level do). Episode k of every evaluation is reset with seed
``eval_seed + k``: every evaluation sees the same episodes, so the curves compare policies, not
draws. As with any ``forkserver``/``spawn`` child, the worker imports the main module: a script
that trains must keep its top-level code under ``if __name__ == "__main__":``.

Output folder of :func:`train_dqn` (and :func:`agents.hierarchical.train_hrl`)
------------------------------------------------------------------------------
``config.json`` (kind, config, scenario, seed, versions), ``eval.csv`` (:data:`EVAL_COLUMNS`),
``checkpoint.zip`` + ``checkpoint.json`` + ``checkpoint_replay_buffer_<steps>.pkl``, ``model.zip``
(final model), ``tb/`` (SB3's TensorBoard logs, with the evaluation rows as ``eval/*``).
Resuming (``resume=True``) continues the step count (``reset_num_timesteps=False``), the training
clock (so epsilon continues from the elapsed training time), the counters and the evaluation
schedule; rows of ``eval.csv`` written after the checkpoint describe a discarded model and move
to ``eval.discarded.csv``. The resumed session reseeds SB3 and the env with a seed derived from
(seed, session): the run is reproducible, but not identical to an uninterrupted one.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import datetime as _dt
import json
import math
import os
import sys
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any, BinaryIO, Literal

import gymnasium as gym
import numpy as np
import pandas as pd
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.vec_env import SubprocVecEnv, VecEnv

from sumo_merge import ScenarioConfig
from sumo_merge.files import atomic_write_stream

from .config import DqnConfig, HrlConfig
from .dqn import BudgetDQN, GreedyQPolicy, PolicyFactory, make_dqn, make_flat_env

__all__ = [
    "CHECKPOINT_FILE",
    "CONFIG_FILE",
    "EPISODE_COLUMNS",
    "EVAL_COLUMNS",
    "EVAL_DISCARDED_FILE",
    "EVAL_FILE",
    "MODEL_FILE",
    "TENSORBOARD_DIR",
    "EpisodeRunner",
    "EvalLog",
    "PeriodicCheckpoint",
    "PeriodicEvaluation",
    "StepBudgetCallback",
    "TimeBudgetCallback",
    "TrainingClock",
    "TrainingCounters",
    "TrainingTimeProgressBar",
    "TrainingTracker",
    "evaluate",
    "load_checkpoint",
    "make_eval_worker",
    "run_training",
    "save_checkpoint",
    "train_dqn",
]

CONFIG_FILE = "config.json"
EVAL_FILE = "eval.csv"
EVAL_DISCARDED_FILE = "eval.discarded.csv"
CHECKPOINT_FILE = "checkpoint.zip"
MODEL_FILE = "model.zip"
TENSORBOARD_DIR = "tb"

EVAL_COLUMNS: tuple[str, ...] = (
    "training_time_s",
    "env_steps",
    "agent_steps",
    "episodes",
    "mean_episode_reward",
    "finish_rate",
    "collision_rate",
    "wall_time_s",
    "eval_duration_s",
)
"""Columns of ``eval.csv``: training time of the evaluation, low-level env steps and agent steps
(SB3 ``num_timesteps``; equal for the flat DQN) and training episodes so far, the greedy episodes'
mean reward, finish and collision rates, the run's wall time when the evaluation began and how
long it took (wall seconds)."""

EPISODE_COLUMNS: tuple[str, ...] = (
    "seed",
    "reward",
    "steps",
    "agent_steps",
    "finished",
    "collision",
    "truncated",
    "merged",
    "merge_x_m",
)
"""One evaluation episode: its reset seed, total reward, low-level steps, agent decisions, end
flags, whether the ego merged and the ego's x (m) on the first step it was merged (NaN if not)."""

UNBOUNDED_STEPS = 10**15
"""``total_timesteps`` of a time-budget ``learn()``: the budget callback stops it."""
OPERATIONAL_FIELDS = frozenset({"checkpoint_every_s", "torch_threads"})
"""Config fields that may change when a run is resumed (they do not affect what is learnt)."""
DEFAULT_START_METHOD = "forkserver"
"""Start method of the evaluation worker process (see the module docstring)."""
_EPS_S = 1e-9
"""Tolerance of schedule comparisons (0.6 s is "3 x 0.2 s" although 3 * 0.2 > 0.6 in floats)."""

Kind = Literal["dqn", "hrl"]


# ---------------------------------------------------------------------------------------- clock
class TrainingClock:
    """Seconds of training time and of wall time of one training run.

    Training time runs between :meth:`start` and :meth:`pause`, and again after :meth:`resume`;
    wall time runs from :meth:`start` on, paused or not. Both continue from the values given at
    construction (a resumed run).

    Parameters
    ----------
    time_fn
        Monotonic seconds; inject a fake for tests.
    training_time_s, wall_time_s
        Seconds already used by earlier sessions of the run.
    """

    def __init__(
        self,
        time_fn: Callable[[], float] = time.perf_counter,
        *,
        training_time_s: float = 0.0,
        wall_time_s: float = 0.0,
    ) -> None:
        for name, value in (("training_time_s", training_time_s), ("wall_time_s", wall_time_s)):
            if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0):
                raise ValueError(f"TrainingClock {name} = {value!r}: expected a number >= 0")
        self._time = time_fn
        self._training_s = float(training_time_s)
        self._wall_s = float(wall_time_s)
        self._started_at: float | None = None
        self._running_since: float | None = None

    @property
    def started(self) -> bool:
        """Whether :meth:`start` was called."""
        return self._started_at is not None

    @property
    def running(self) -> bool:
        """Whether training time is running (started and not paused)."""
        return self._running_since is not None

    def start(self) -> None:
        """Start both clocks; raises ``RuntimeError`` if already started."""
        if self.started:
            raise RuntimeError("TrainingClock already started")
        now = self._time()
        self._started_at = self._running_since = now

    def pause(self) -> None:
        """Stop training time (evaluation, checkpoint, end of ``learn``); wall time goes on."""
        if self._running_since is None:
            raise RuntimeError("TrainingClock.pause: the clock is not running")
        self._training_s += self._time() - self._running_since
        self._running_since = None

    def resume(self) -> None:
        """Let training time run again after :meth:`pause`."""
        if not self.started:
            raise RuntimeError("TrainingClock.resume: the clock was never started")
        if self.running:
            raise RuntimeError("TrainingClock.resume: the clock is already running")
        self._running_since = self._time()

    @contextlib.contextmanager
    def paused(self) -> Iterator[None]:
        """``with clock.paused():`` excludes the block from training time (no-op if not running)."""
        was_running = self.running
        if was_running:
            self.pause()
        try:
            yield
        finally:
            if was_running:
                self.resume()

    @property
    def elapsed_s(self) -> float:
        """Seconds of training time so far."""
        if self._running_since is None:
            return self._training_s
        return self._training_s + (self._time() - self._running_since)

    @property
    def wall_s(self) -> float:
        """Seconds of wall time since the run started (earlier sessions included)."""
        if self._started_at is None:
            return self._wall_s
        return self._wall_s + (self._time() - self._started_at)

    def state_dict(self) -> dict[str, float]:
        """``{"training_time_s", "wall_time_s"}``, to continue the run with :meth:`from_state`."""
        return {"training_time_s": self.elapsed_s, "wall_time_s": self.wall_s}

    @classmethod
    def from_state(
        cls, state: Mapping[str, float], time_fn: Callable[[], float] = time.perf_counter
    ) -> TrainingClock:
        """A new (not started) clock continuing from :meth:`state_dict`'s output."""
        return cls(
            time_fn,
            training_time_s=float(state["training_time_s"]),
            wall_time_s=float(state["wall_time_s"]),
        )


@dataclass
class TrainingCounters:
    """What training has consumed, besides time (mutable, shared by the callbacks)."""

    env_steps: int = 0
    """Low-level env steps: the sum of ``info["low_level_steps"]`` (1 per step when absent)."""
    episodes: int = 0
    """Training episodes ended (terminated or truncated)."""


# ------------------------------------------------------------------------------------ callbacks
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
        if not (isinstance(budget_s, int | float) and math.isfinite(budget_s) and budget_s > 0):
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
        if isinstance(budget_steps, bool) or not isinstance(budget_steps, int) or budget_steps < 1:
            raise ValueError(f"StepBudgetCallback budget_steps = {budget_steps!r}: expected >= 1")
        self.budget_steps = budget_steps

    def _on_step(self) -> bool:
        return self.num_timesteps < self.budget_steps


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
        from tqdm import tqdm  # installed with stable-baselines3[extra]; checked by the caller

        self._bar = tqdm(
            total=self.budget_s,
            initial=min(self.clock.elapsed_s, self.budget_s),
            unit="s",
            desc="training time",
            bar_format="{l_bar}{bar}| {n:.1f}/{total:.0f} s [wall {elapsed}<{remaining}]",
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


def _due(elapsed_s: float, next_index: int, every_s: float) -> bool:
    return elapsed_s + _EPS_S >= next_index * every_s


def _next_index(elapsed_s: float, every_s: float, current: int) -> int:
    return max(current + 1, math.floor((elapsed_s + _EPS_S) / every_s) + 1)


class EvalLog:
    """An append-only CSV of evaluation rows: each row is written (and the file closed) at once.

    Parameters
    ----------
    path
        The CSV file; created with a header row by the first :meth:`append`.
    columns
        Column names, in order (:data:`EVAL_COLUMNS`).
    """

    def __init__(self, path: str | os.PathLike[str], columns: Sequence[str] = EVAL_COLUMNS) -> None:
        self.path = Path(path)
        self.columns = tuple(columns)
        self.n_rows = len(self.read())
        """Rows in the file (read once, then counted)."""

    def read(self) -> list[dict[str, str]]:
        """The rows as dicts of strings ([] if the file does not exist)."""
        if not self.path.is_file() or self.path.stat().st_size == 0:
            return []
        with open(self.path, newline="", encoding="utf-8") as f:
            reader = csv.DictReader(f)
            if tuple(reader.fieldnames or ()) != self.columns:
                raise ValueError(
                    f"{self.path}: header {reader.fieldnames} differs from the expected "
                    f"columns {list(self.columns)}"
                )
            return list(reader)

    def append(self, row: Mapping[str, Any]) -> None:
        """Append one row (keys must be exactly :attr:`columns`); flushed and closed at once."""
        if set(row) != set(self.columns):
            raise ValueError(
                f"row keys {sorted(row)} differ from the columns {sorted(self.columns)}"
            )
        new = not self.path.is_file() or self.path.stat().st_size == 0
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with open(self.path, "a", newline="", encoding="utf-8") as f:
            writer = csv.writer(f)
            if new:
                writer.writerow(self.columns)
            writer.writerow([_csv_value(row[c]) for c in self.columns])
            f.flush()
        self.n_rows += 1

    def truncate(self, n_rows: int, discarded: str | os.PathLike[str] | None = None) -> int:
        """Keep the first ``n_rows`` rows; append the others to ``discarded`` (if given).

        Returns
        -------
        int
            How many rows were removed.
        """
        rows = self.read()
        extra = rows[n_rows:]
        if extra and discarded is not None:
            spill = EvalLog(discarded, self.columns)
            for row in extra:
                spill.append(row)
        if extra:
            kept = rows[:n_rows]

            def write(f: BinaryIO) -> None:
                lines = [",".join(self.columns)]
                lines += [",".join(r[c] for c in self.columns) for r in kept]
                f.write(("\n".join(lines) + "\n").encode("utf-8"))

            atomic_write_stream(self.path, write)
        self.n_rows = min(len(rows), n_rows)
        return len(extra)


def _csv_value(value: Any) -> str:
    if isinstance(value, bool | np.bool_):
        return str(int(value))
    if isinstance(value, float | np.floating):
        return repr(float(value))
    return str(value)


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
        An :class:`EpisodeRunner` (this process) or a one-env VecEnv of one
        (:func:`make_eval_worker`, another process).
    clock
        The training clock.
    log
        The CSV (an :class:`EvalLog` or a path).
    every_s
        Seconds of training time between evaluations.
    episodes
        Episodes per evaluation.
    seed
        Episode k of every evaluation is reset with ``seed + k``.
    counters
        Env steps and episodes for the rows; None uses SB3's ``num_timesteps`` and
        ``_episode_num``.
    policy_fn
        Model -> picklable policy (observation -> action).
    next_index
        k of the next evaluation (a resumed run continues its schedule).
    final
        Evaluate at the end of ``learn()``.
    """

    def __init__(
        self,
        eval_env: EpisodeRunner | VecEnv,
        clock: TrainingClock,
        log: EvalLog | str | os.PathLike[str],
        every_s: float,
        episodes: int,
        seed: int,
        counters: TrainingCounters | None = None,
        *,
        policy_fn: PolicyFactory = GreedyQPolicy.from_model,
        next_index: int = 0,
        final: bool = True,
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose)
        if isinstance(eval_env, VecEnv) and eval_env.num_envs != 1:
            raise ValueError(f"eval_env must hold one env, got {eval_env.num_envs}")
        if not every_s > 0:
            raise ValueError(f"every_s = {every_s!r}: expected > 0")
        self.eval_env = eval_env
        self.clock = clock
        self.log = log if isinstance(log, EvalLog) else EvalLog(log)
        self.every_s = float(every_s)
        self.seeds = [int(seed) + k for k in range(int(episodes))]
        self.counters = counters
        self.policy_fn = policy_fn
        self.next_index = int(next_index)
        self.final = final
        self.last_results: list[dict[str, Any]] = []
        """Per-episode results of the latest evaluation (:data:`EPISODE_COLUMNS`)."""
        self._last_eval_timesteps: int | None = None

    def _maybe_evaluate(self) -> None:
        elapsed = self.clock.elapsed_s
        if _due(elapsed, self.next_index, self.every_s):
            self.next_index = _next_index(elapsed, self.every_s, self.next_index)
            self.evaluate()

    def _on_training_start(self) -> None:
        self._maybe_evaluate()

    def _on_step(self) -> bool:
        self._maybe_evaluate()
        return True

    def _on_training_end(self) -> None:
        if self.final and self._last_eval_timesteps != self.model.num_timesteps:
            self.evaluate()

    def evaluate(self) -> dict[str, Any]:
        """Run one evaluation now (clock paused), append its row and return it."""
        with self.clock.paused():
            training_s = self.clock.elapsed_s
            wall_start = self.clock.wall_s
            policy = self.policy_fn(self.model)
            if isinstance(self.eval_env, VecEnv):
                results = self.eval_env.env_method("run_episodes", policy, self.seeds, indices=[0])[
                    0
                ]
            else:
                results = self.eval_env.run_episodes(policy, self.seeds)
            duration = self.clock.wall_s - wall_start
        counters = self.counters
        row = {
            "training_time_s": training_s,
            "env_steps": counters.env_steps if counters else self.model.num_timesteps,
            "agent_steps": int(self.model.num_timesteps),
            "episodes": counters.episodes if counters else int(self.model._episode_num),
            "mean_episode_reward": float(np.mean([r["reward"] for r in results])),
            "finish_rate": float(np.mean([r["finished"] for r in results])),
            "collision_rate": float(np.mean([r["collision"] for r in results])),
            "wall_time_s": wall_start,
            "eval_duration_s": duration,
        }
        self.log.append(row)
        self.last_results = results
        self._last_eval_timesteps = self.model.num_timesteps
        for key in ("mean_episode_reward", "finish_rate", "collision_rate", "training_time_s"):
            self.logger.record(f"eval/{key}", row[key])
        self.logger.dump(self.model.num_timesteps)
        return row


class PeriodicCheckpoint(BaseCallback):
    """Calls ``save_fn()`` (clock paused) every ``every_s`` seconds of training time.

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

    def _on_step(self) -> bool:
        if self.every_s is not None:
            elapsed = self.clock.elapsed_s
            if _due(elapsed, self.next_index, self.every_s):
                self.next_index = _next_index(elapsed, self.every_s, self.next_index)
                with self.clock.paused():
                    self.save_fn()
        return True


# ----------------------------------------------------------------------------- episode runner
class EpisodeRunner(gym.Wrapper):
    """Runs whole seeded episodes of a policy inside the env's process.

    ``run_episodes`` is what the evaluation worker executes (through SB3's ``env_method``); the
    wrapper changes nothing else.
    """

    def run_episodes(
        self, policy: Callable[[np.ndarray], Any], seeds: Sequence[int]
    ) -> list[dict[str, Any]]:
        """One episode per seed: ``reset(seed=s)``, then ``policy(obs)`` until it ends.

        Parameters
        ----------
        policy
            Observation -> action.
        seeds
            Reset seed of each episode.

        Returns
        -------
        list of dict
            One dict per episode with the keys :data:`EPISODE_COLUMNS`. ``steps`` counts
            low-level steps (``info["low_level_steps"]`` when the env reports them), and
            ``merge_x_m`` is ``info["merge_x_m"]`` or the ego's x on the first step the ego is
            merged.
        """
        results = []
        for seed in seeds:
            obs, info = self.env.reset(seed=int(seed))
            merged = bool(info.get("merged", False))
            merge_x = math.nan
            total, steps, decisions = 0.0, 0, 0
            terminated = truncated = False
            while not (terminated or truncated):
                obs, reward, terminated, truncated, info = self.env.step(policy(obs))
                total += float(reward)
                decisions += 1
                steps += int(info.get("low_level_steps", 1))
                now_merged = bool(info.get("merged", False))
                if now_merged and not merged:
                    merge_x = float(info.get("merge_x_m", info.get("ego_x_m", math.nan)))
                merged = now_merged
            results.append(
                {
                    "seed": int(seed),
                    "reward": total,
                    "steps": steps,
                    "agent_steps": decisions,
                    "finished": bool(info.get("finished", False)),
                    "collision": bool(info.get("collision", False)),
                    "truncated": bool(truncated),
                    "merged": merged,
                    "merge_x_m": merge_x,
                }
            )
        return results


@dataclass(frozen=True)
class _RunnerFactory:
    """Builds ``EpisodeRunner(env_fn())`` in the worker and limits its torch threads."""

    env_fn: Callable[[], gym.Env]
    torch_threads: int = 1

    def __call__(self) -> EpisodeRunner:
        env = self.env_fn()
        if "torch" in sys.modules:  # the high level's skills run torch in the worker
            sys.modules["torch"].set_num_threads(self.torch_threads)
        return EpisodeRunner(env)


def make_eval_worker(
    env_fn: Callable[[], gym.Env],
    *,
    start_method: str = DEFAULT_START_METHOD,
    torch_threads: int = 1,
) -> SubprocVecEnv:
    """A worker process holding ``EpisodeRunner(env_fn())``, as a one-env SubprocVecEnv.

    Parameters
    ----------
    env_fn
        Builds the evaluation env in the worker (picklable, e.g. a ``functools.partial`` of a
        module-level function; SB3 cloudpickles it).
    start_method
        ``"forkserver"`` (default), ``"spawn"`` or ``"fork"`` (see the module docstring).
    torch_threads
        ``torch.set_num_threads`` in the worker if it imports torch.

    Returns
    -------
    SubprocVecEnv
        Call ``close()`` when done (it closes the env, i.e. SUMO, in the worker).
    """
    return SubprocVecEnv([_RunnerFactory(env_fn, torch_threads)], start_method=start_method)


# -------------------------------------------------------------------------------- checkpoints
def _buffer_files(path: Path) -> list[Path]:
    return sorted(path.parent.glob(f"{path.stem}_replay_buffer_*.pkl"))


def save_checkpoint(
    model: BaseAlgorithm, path: str | os.PathLike[str], state: Mapping[str, Any]
) -> dict[str, Any]:
    """Write a checkpoint atomically: replay buffer, model (with ``state``), then a JSON copy.

    Files (``path = .../checkpoint.zip``): ``checkpoint_replay_buffer_<num_timesteps>.pkl``,
    ``checkpoint.zip`` (SB3's ``model.save``; the state is stored inside it as the model
    attribute ``checkpoint_state``, so model and state cannot disagree) and ``checkpoint.json``
    (the same state, for people). Each file is written to ``<name>.tmp`` and moved into place with
    :func:`os.replace`; the zip names its buffer file and older buffer files are deleted only
    after the new zip is in place, so a kill at any moment leaves a loadable checkpoint.

    Parameters
    ----------
    model
        The model; its ``training_clock`` (if any) is saved in the state as ``"clock"``.
    path
        The ``.zip`` file.
    state
        JSON-able run state (config, counters, ...).

    Returns
    -------
    dict
        The state as written, with ``num_timesteps``, ``clock``, ``replay_buffer`` and
        ``saved_at`` added.
    """
    path = Path(path)
    if path.suffix != ".zip":
        raise ValueError(f"checkpoint path must end in .zip, got {path}")
    path.parent.mkdir(parents=True, exist_ok=True)
    steps = int(model.num_timesteps)
    out = dict(state)
    out["num_timesteps"] = steps
    clock = getattr(model, "training_clock", None)
    if clock is not None:
        out["clock"] = clock.state_dict()
    buffer_name = None
    if getattr(model, "replay_buffer", None) is not None:
        buffer_name = f"{path.stem}_replay_buffer_{steps}.pkl"
        atomic_write_stream(path.parent / buffer_name, model.save_replay_buffer)
    out["replay_buffer"] = buffer_name
    out["saved_at"] = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
    text = json.dumps(out, indent=2, allow_nan=False)  # fails early if state is not JSON-able
    model.checkpoint_state = out
    atomic_write_stream(path, model.save)
    atomic_write_stream(path.with_suffix(".json"), lambda f: f.write((text + "\n").encode("utf-8")))
    for old in _buffer_files(path):
        if old.name != buffer_name:
            old.unlink(missing_ok=True)
    return out


def load_checkpoint(
    path: str | os.PathLike[str],
    env: gym.Env | VecEnv | None = None,
    *,
    time_fn: Callable[[], float] = time.perf_counter,
    device: str = "cpu",
    model_class: type[BaseAlgorithm] | None = None,
) -> tuple[BudgetDQN, dict[str, Any]]:
    """Load a :func:`save_checkpoint` checkpoint to continue training.

    Parameters
    ----------
    path
        The checkpoint ``.zip``.
    env
        The training env to attach (SB3 wraps it as at construction); None for prediction only.
    time_fn
        Time source of the restored clock.
    device
        Torch device.
    model_class
        The SB3 class saved (default :class:`agents.dqn.BudgetDQN`; DIAYN checkpoints use
        :class:`agents.diayn.DIAYN`).

    Returns
    -------
    (BudgetDQN, dict)
        The model with its replay buffer and a restored, not yet started ``training_clock``
        (``model.learn(..., reset_num_timesteps=False)`` continues the step count, and with a
        time budget epsilon continues from the clock), and the saved state.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no checkpoint at {path}")
    model = (model_class or BudgetDQN).load(path, env=env, device=device)
    state = getattr(model, "checkpoint_state", None)
    if not isinstance(state, dict):
        raise ValueError(f"{path}: a model without checkpoint state (not a save_checkpoint file)")
    buffer_name = state.get("replay_buffer")
    if buffer_name:
        buffer_path = path.parent / buffer_name
        if not buffer_path.is_file():
            raise FileNotFoundError(f"{path}: its replay buffer {buffer_path} is missing")
        model.load_replay_buffer(buffer_path)
    clock_state = state.get("clock")
    model.training_clock = (
        TrainingClock.from_state(clock_state, time_fn) if clock_state else TrainingClock(time_fn)
    )
    return model, state


# ------------------------------------------------------------------------------------ training
def _jsonable(value: Any) -> Any:
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: _jsonable(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if value is None or isinstance(value, bool | int | float | str):
        return value
    return str(value)


def _versions() -> dict[str, str]:
    import stable_baselines3
    import torch

    return {
        "python": sys.version.split()[0],
        "stable_baselines3": stable_baselines3.__version__,
        "torch": torch.__version__,
        "gymnasium": gym.__version__,
        "numpy": np.__version__,
    }


def _session_seed(seed: int, session: int) -> int:
    return int(np.random.SeedSequence([seed, session]).generate_state(1)[0])


def _check_resume(
    state: Mapping[str, Any], kind: str, config: DqnConfig, scenario_doc: Any
) -> None:
    problems = []
    if state.get("kind") != kind:
        problems.append(f"kind: checkpoint {state.get('kind')!r}, now {kind!r}")
    saved = dict(state.get("config", {}))
    now = config.to_dict()
    for name in sorted(set(saved) | set(now)):
        if name not in OPERATIONAL_FIELDS and saved.get(name) != now.get(name):
            problems.append(f"config.{name}: checkpoint {saved.get(name)!r}, now {now.get(name)!r}")
    if state.get("scenario") != scenario_doc:
        problems.append("scenario differs from the checkpoint's")
    if problems:
        raise ValueError(
            "cannot resume: the run was started with other settings (" + "; ".join(problems) + ")"
        )


def run_training(
    kind: Kind,
    config: DqnConfig,
    scenario: ScenarioConfig,
    out_dir: str | os.PathLike[str],
    env_fn: Callable[[], gym.Env],
    *,
    resume: bool = False,
    progress_bar: bool = False,
    callbacks: Sequence[BaseCallback] = (),
    eval_start_method: str = DEFAULT_START_METHOD,
    extra_record: Mapping[str, Any] | None = None,
) -> Path:
    """Train a DQN on ``env_fn()`` within ``config``'s budget; the machinery of both agents.

    Seeds SB3 (numpy, torch, action space, the env's first reset) with ``config.seed``, sets
    ``torch.set_num_threads(config.torch_threads)``, starts the evaluation worker
    (:func:`make_eval_worker` with ``env_fn``), trains with :class:`TrainingTracker`,
    :class:`PeriodicEvaluation`, :class:`PeriodicCheckpoint` and, for time budgets,
    :class:`TimeBudgetCallback`, then writes the final checkpoint and ``model.zip``. See the
    module docstring for the output folder and resuming.

    Parameters
    ----------
    kind
        ``"dqn"`` or ``"hrl"`` (recorded; a resume must match).
    config
        Settings (budget, schedule, seed).
    scenario
        The scenario (recorded; a resume must match).
    out_dir
        Output folder; it must not hold a run unless ``resume`` is True.
    env_fn
        Builds the env (picklable: it also builds the evaluation env in the worker).
    resume
        Continue the run in ``out_dir`` from its checkpoint (a fresh start if it has none).
    progress_bar
        SB3's bar for step budgets, a training-time bar for time budgets.
    callbacks
        Extra SB3 callbacks, called after the built-in ones.
    eval_start_method
        Start method of the evaluation worker.
    extra_record
        More JSON-able entries for ``config.json``.

    Returns
    -------
    pathlib.Path
        ``out_dir / "model.zip"``.
    """
    if kind not in ("dqn", "hrl"):
        raise ValueError(f"kind = {kind!r}: expected 'dqn' or 'hrl'")
    if not isinstance(config, DqnConfig):
        raise TypeError(f"config must be a DqnConfig, got {type(config).__name__}")
    if not isinstance(scenario, ScenarioConfig):
        raise TypeError(f"scenario must be a ScenarioConfig, got {type(scenario).__name__}")
    if progress_bar and config.budget_kind == "time":
        import tqdm  # noqa: F401  (fail before training if it is missing)
    import torch

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    checkpoint, model_file = out / CHECKPOINT_FILE, out / MODEL_FILE
    log_path = out / EVAL_FILE
    existing = [p.name for p in (checkpoint, log_path, model_file) if p.exists()]
    if existing and not resume:
        raise FileExistsError(
            f"{out} already holds a run ({', '.join(existing)}): pass resume=True to continue it "
            "or choose another out_dir"
        )
    torch.set_num_threads(config.torch_threads)
    scenario_doc = _jsonable(scenario)
    if resume and checkpoint.with_suffix(".json").is_file():  # fail fast, before any process
        saved_state = json.loads(checkpoint.with_suffix(".json").read_text(encoding="utf-8"))
        _check_resume(saved_state, kind, config, scenario_doc)
        if saved_state.get("run", {}).get("complete") and model_file.is_file():
            return model_file  # the JSON is written after the zip: the run is complete
    log = EvalLog(log_path)
    eval_env = make_eval_worker(
        env_fn, start_method=eval_start_method, torch_threads=config.torch_threads
    )
    train_env: gym.Env | None = None
    try:
        train_env = env_fn()
        resumed = resume and checkpoint.is_file()
        if resumed:
            model, state = load_checkpoint(checkpoint, train_env)
            _check_resume(state, kind, config, scenario_doc)
            run = state["run"]
            clock = model.training_clock
            session = int(run["session"]) + 1
            counters = TrainingCounters(int(run["env_steps"]), int(run["episodes"]))
            eval_index, checkpoint_index = (
                int(run["eval_next_index"]),
                int(run["checkpoint_next_index"]),
            )
            log.truncate(int(run["eval_rows"]), out / EVAL_DISCARDED_FILE)
            model.tensorboard_log = str(out / TENSORBOARD_DIR)
            model.set_random_seed(_session_seed(config.seed, session))
            if run.get("complete"):
                if not model_file.is_file():
                    atomic_write_stream(model_file, model.save)
                return model_file
        else:
            log.truncate(0, out / EVAL_DISCARDED_FILE)  # rows of a run killed before a checkpoint
            clock = TrainingClock()
            session, counters, eval_index, checkpoint_index = 0, TrainingCounters(), 0, 1
            model = make_dqn(
                train_env, config, tensorboard_log=str(out / TENSORBOARD_DIR), clock=clock
            )
            record = {
                "kind": kind,
                "config": config.to_dict(),
                "scenario": scenario_doc,
                "seed": config.seed,
                "eval_start_method": eval_start_method,
                "versions": _versions(),
                **dict(extra_record or {}),
            }
            text = json.dumps(_jsonable(record), indent=2) + "\n"
            atomic_write_stream(out / CONFIG_FILE, lambda f: f.write(text.encode("utf-8")))

        evaluation = PeriodicEvaluation(
            eval_env,
            clock,
            log,
            config.eval_every_s,
            config.eval_episodes,
            config.eval_seed,
            counters,
            next_index=eval_index,
        )

        def save(complete: bool) -> dict[str, Any]:
            run_state = {
                "session": session,
                "env_steps": counters.env_steps,
                "episodes": counters.episodes,
                "eval_next_index": evaluation.next_index,
                "eval_rows": log.n_rows,
                "checkpoint_next_index": checkpointer.next_index,
                "complete": complete,
            }
            state = {
                "kind": kind,
                "config": config.to_dict(),
                "scenario": scenario_doc,
                "seed": config.seed,
                "run": run_state,
            }
            return save_checkpoint(model, checkpoint, state)

        checkpointer = PeriodicCheckpoint(
            clock, config.checkpoint_every_s, partial(save, False), checkpoint_index
        )
        chain: list[BaseCallback] = [TrainingTracker(clock, counters), evaluation, checkpointer]
        if config.budget_s is not None:
            chain.append(TimeBudgetCallback(clock, config.budget_s))
            if progress_bar:
                chain.append(TrainingTimeProgressBar(clock, config.budget_s))
            total = UNBOUNDED_STEPS
        else:
            chain.append(StepBudgetCallback(config.budget_steps))
            total = config.budget_steps - model.num_timesteps
        chain.extend(callbacks)
        if total > 0 and (config.budget_s is None or clock.elapsed_s < config.budget_s):
            model.learn(
                total_timesteps=total,
                callback=CallbackList(chain),
                tb_log_name=kind.upper(),
                reset_num_timesteps=not resumed,
                progress_bar=progress_bar and config.budget_s is None,
            )
        if config.budget_s is not None:
            complete = clock.elapsed_s >= config.budget_s
        else:
            complete = model.num_timesteps >= config.budget_steps
        with clock.paused():
            save(complete)
            atomic_write_stream(model_file, model.save)
        return model_file
    finally:
        with contextlib.suppress(Exception):
            eval_env.close()
        if train_env is not None:
            train_env.close()


def train_dqn(
    config: DqnConfig,
    scenario: ScenarioConfig,
    out_dir: str | os.PathLike[str],
    resume: bool = False,
    progress_bar: bool = False,
    *,
    callbacks: Sequence[BaseCallback] = (),
    eval_start_method: str = DEFAULT_START_METHOD,
) -> Path:
    """Train the flat low-level DQN baseline on ``DiscreteActions(SumoMergeEnv(scenario))``.

    Parameters
    ----------
    config
        The DQN settings and budget (``config.action_variant`` picks the discrete actions).
    scenario
        The scenario of training and evaluation.
    out_dir
        Output folder (see the module docstring).
    resume
        Continue the run in ``out_dir`` from its last checkpoint.
    progress_bar
        Show a progress bar.
    callbacks
        Extra SB3 callbacks.
    eval_start_method
        Start method of the evaluation worker process.

    Returns
    -------
    pathlib.Path
        The final model, ``out_dir / "model.zip"``.
    """
    if isinstance(config, HrlConfig):
        raise TypeError("train_dqn got an HrlConfig: use agents.hierarchical.train_hrl")
    env_fn = partial(make_flat_env, scenario, config.action_variant)
    return run_training(
        "dqn",
        config,
        scenario,
        out_dir,
        env_fn,
        resume=resume,
        progress_bar=progress_bar,
        callbacks=callbacks,
        eval_start_method=eval_start_method,
    )


def _run_record(folder: Path) -> dict[str, Any]:
    path = folder / CONFIG_FILE
    if not path.is_file():
        return {}
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not valid JSON ({exc})") from exc


def evaluate(
    model_path: str | os.PathLike[str],
    scenario: ScenarioConfig,
    episodes: int,
    seed: int,
    kind: Kind = "dqn",
    *,
    action_variant: str | None = None,
    skill_set: Any = None,
    steps_per_skill: int | None = None,
    start_method: str | None = None,
) -> pd.DataFrame:
    """Greedy (epsilon 0) episodes of a saved flat or high-level DQN.

    Settings the env needs and the model does not hold (the flat DQN's action variant; the high
    level's skill set and steps per skill) come from the ``config.json`` next to the model unless
    given.

    Parameters
    ----------
    model_path
        A ``model.zip`` (or checkpoint) of :func:`train_dqn` / ``train_hrl``.
    scenario
        The evaluation scenario.
    episodes
        Number of episodes; episode k is reset with seed ``seed + k``.
    seed
        Seed of the first episode.
    kind
        ``"dqn"`` (flat) or ``"hrl"`` (high level).
    action_variant, skill_set, steps_per_skill
        Overrides of the values in ``config.json``.
    start_method
        None: run the env in this process (which must not hold a live SumoMergeEnv); else a
        worker process with this start method.

    Returns
    -------
    pandas.DataFrame
        One row per episode, columns :data:`EPISODE_COLUMNS` (seed, reward, steps, ...,
        merge_x_m).
    """
    if kind not in ("dqn", "hrl"):
        raise ValueError(f"kind = {kind!r}: expected 'dqn' or 'hrl'")
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes = {episodes!r}: expected an integer >= 1")
    model_path = Path(model_path)
    if not model_path.is_file():
        raise FileNotFoundError(f"no model at {model_path}")
    saved = _run_record(model_path.parent).get("config", {})
    if kind == "dqn":
        variant = action_variant or saved.get("action_variant", "paper")
        env_fn: Callable[[], gym.Env] = partial(make_flat_env, scenario, variant)
    else:
        from .hierarchical import make_hrl_env  # agents.hierarchical imports this module

        skills = skill_set if skill_set is not None else saved.get("skill_set")
        if skills is None:
            raise ValueError(
                f"no skill set for {model_path}: pass skill_set= (no config.json with one beside it)"
            )
        steps = steps_per_skill or int(saved.get("steps_per_skill", 16))
        env_fn = partial(make_hrl_env, scenario, skills, steps)
    policy = GreedyQPolicy.from_model(BudgetDQN.load(model_path, device="cpu"))
    seeds = [int(seed) + k for k in range(episodes)]
    if start_method is None:
        runner = EpisodeRunner(env_fn())
        try:
            results = runner.run_episodes(policy, seeds)
        finally:
            runner.close()
    else:
        worker = make_eval_worker(env_fn, start_method=start_method)
        try:
            results = worker.env_method("run_episodes", policy, seeds, indices=[0])[0]
        finally:
            worker.close()
    return pd.DataFrame(results, columns=list(EPISODE_COLUMNS))
