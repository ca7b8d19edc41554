"""Training time: the clock every budget, schedule and curve of the DQN learners is measured by.

The paper (IV-B, IV-C) gives each agent a budget of *training time* and evaluates it at fixed
points of training time; evaluation does not count. :class:`TrainingClock` measures that time (wall
time with pauses for evaluations and checkpoints taken out) and the run's wall time, with an
injectable time source for tests. :func:`due` and :func:`next_index` are the schedule arithmetic of
"every ``every_s`` seconds of training time" shared by evaluations and checkpoints.

Measured time depends on the machine: a host twice as fast trains on twice the env steps in the
same budget, and since the learning start and the epsilon decay are fractions of the budget, it
also explores differently. :class:`ModelledTime` is the time source of ``training_clock =
"modelled"``: fixed seconds per low-level env step, per step a skill drives, per agent step and
per gradient step (:func:`modelled_seconds`; ``scripts/bench_clock_costs.py`` measures them), so
that a seed trains the same run on every machine and under any load.
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from typing import Any

from sumo_merge.validation import is_real

from .config import DqnSettings, HrlConfig

__all__ = [
    "CLOCK_TIME_FNS",
    "ModelledTime",
    "TrainingClock",
    "TrainingCounters",
    "clock_time_fn",
    "due",
    "modelled_seconds",
    "next_index",
    "training_time_fn",
]

SCHEDULE_TOLERANCE_S = 1e-9
"""Tolerance of schedule comparisons (0.6 s is "3 x 0.2 s" although 3 * 0.2 > 0.6 in floats)."""


class TrainingClock:
    """Seconds of training time and of wall time of one training run.

    Training time runs between :meth:`start` and :meth:`pause`, and again after :meth:`resume`;
    wall time runs from :meth:`start` on, paused or not. Both continue from the values given at
    construction (a resumed run).

    Parameters
    ----------
    time_fn
        Monotonic seconds that training time is measured in: wall time (``time.perf_counter``,
        the default) or the process's CPU time (``time.process_time``); inject a fake for tests.
    training_time_s, wall_time_s
        Seconds already used by earlier sessions of the run.
    wall_fn
        Monotonic wall seconds of :attr:`wall_s`; None: ``time_fn``.
    """

    def __init__(
        self,
        time_fn: Callable[[], float] = time.perf_counter,
        *,
        training_time_s: float = 0.0,
        wall_time_s: float = 0.0,
        wall_fn: Callable[[], float] | None = None,
    ) -> None:
        for name, value in (("training_time_s", training_time_s), ("wall_time_s", wall_time_s)):
            if not (is_real(value) and value >= 0):
                raise ValueError(f"TrainingClock {name} = {value!r}: expected a number >= 0")
        self._time = time_fn
        self._wall = time_fn if wall_fn is None else wall_fn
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
        self._started_at = self._wall()
        self._running_since = self._time()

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
        return self._wall_s + (self._wall() - self._started_at)

    def state_dict(self) -> dict[str, float]:
        """``{"training_time_s", "wall_time_s"}``, to continue the run with :meth:`from_state`."""
        return {"training_time_s": self.elapsed_s, "wall_time_s": self.wall_s}

    @classmethod
    def from_state(
        cls,
        state: Mapping[str, float],
        time_fn: Callable[[], float] = time.perf_counter,
        wall_fn: Callable[[], float] | None = None,
    ) -> TrainingClock:
        """A new (not started) clock continuing from :meth:`state_dict`'s output."""
        return cls(
            time_fn,
            training_time_s=float(state["training_time_s"]),
            wall_time_s=float(state["wall_time_s"]),
            wall_fn=wall_fn,
        )

    @classmethod
    def for_settings(cls, config: DqnSettings) -> TrainingClock:
        """A new clock whose training time is ``config.training_clock``'s
        (:func:`training_time_fn`; a modelled one still to be bound) and whose wall time is wall
        time."""
        return cls(training_time_fn(config), wall_fn=time.perf_counter)


CLOCK_TIME_FNS: Mapping[str, Callable[[], float]] = {
    "wall": time.perf_counter,
    "process_cpu": time.process_time,
}
"""What training time can be measured in: wall time (the paper's "training time", minus
evaluation) or the training process's CPU time (immune to other processes on the machine)."""


def clock_time_fn(kind: str) -> Callable[[], float]:
    """The time source of a measuring clock kind; ``ValueError`` naming the choices for another
    (``"modelled"`` is no clock of the machine: :func:`training_time_fn`)."""
    if kind not in CLOCK_TIME_FNS:
        raise ValueError(f"clock {kind!r}: expected one of {sorted(CLOCK_TIME_FNS)}")
    return CLOCK_TIME_FNS[kind]


def modelled_seconds(
    config: DqnSettings, *, env_steps: int, agent_steps: int, gradient_steps: int
) -> float:
    """Modelled training seconds of these counts at ``config``'s costs.

    ``env_steps * (modelled_env_step_s [+ modelled_skill_step_s for the high level, whose every
    low-level step a skill drives]) + agent_steps * modelled_agent_step_s + gradient_steps *
    modelled_gradient_step_s`` (a high-level agent step is one skill decision).
    """
    per_env_step = config.modelled_env_step_s
    if isinstance(config, HrlConfig):
        per_env_step += config.modelled_skill_step_s
    return (
        env_steps * per_env_step
        + agent_steps * config.modelled_agent_step_s
        + gradient_steps * config.modelled_gradient_step_s
    )


class ModelledTime:
    """The time source of ``training_clock = "modelled"``: :func:`modelled_seconds` of what the
    run has done so far.

    It reads the low-level env steps of the run's :class:`TrainingCounters` and the agent steps
    (``num_timesteps``) and gradient steps (``_n_updates``) of its SB3 model; :meth:`bind` both
    once they exist (a clock does not read its source before it starts). Between two reads only
    training moves the counts, so evaluations and checkpoints cost no modelled time, as the paper
    (IV-B) counts them.
    """

    def __init__(self, config: DqnSettings) -> None:
        self.config = config
        self._model: Any = None
        self._counters: TrainingCounters | None = None

    def bind(self, model: Any, counters: TrainingCounters) -> None:
        """Read the counts of ``model`` (an SB3 off-policy model) and ``counters`` from now on."""
        self._model, self._counters = model, counters

    def __call__(self) -> float:
        if self._model is None or self._counters is None:
            raise RuntimeError("ModelledTime read before bind(model, counters)")
        return modelled_seconds(
            self.config,
            env_steps=self._counters.env_steps,
            agent_steps=int(self._model.num_timesteps),
            gradient_steps=int(self._model._n_updates),
        )


def training_time_fn(config: DqnSettings) -> Callable[[], float]:
    """The time source of ``config.training_clock``: the machine's wall or CPU clock, or a new
    unbound :class:`ModelledTime`."""
    if config.training_clock == "modelled":
        return ModelledTime(config)
    return clock_time_fn(config.training_clock)


@dataclass
class TrainingCounters:
    """What training has consumed, besides time (mutable, shared by the callbacks)."""

    env_steps: int = 0
    """Low-level env steps: the sum of ``info["low_level_steps"]`` (1 per step when absent)."""
    episodes: int = 0
    """Training episodes ended (terminated or truncated)."""


def due(elapsed_s: float, index: int, every_s: float) -> bool:
    """Whether the ``index``-th point ``index * every_s`` of a schedule has been reached."""
    return elapsed_s + SCHEDULE_TOLERANCE_S >= index * every_s


def next_index(elapsed_s: float, every_s: float, current: int) -> int:
    """The index after ``current`` of the next point not yet reached (a slow step may skip some)."""
    return max(current + 1, math.floor((elapsed_s + SCHEDULE_TOLERANCE_S) / every_s) + 1)
