"""One episode loop for every caller: evaluation, diagnostics, the demo.

:func:`run_episode` resets a Gymnasium env, steps it with a policy until the episode ends and
returns an :class:`EpisodeSummary`; :class:`MergeTracker` is its merge bookkeeping, also usable on
its own (a wrapper that runs several low-level steps per step tracks the merge with it). Works on
the raw env and on any wrapper stack whose ``info`` has the env's keys; torch-free.
"""

from __future__ import annotations

import math
import operator
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass
from typing import Any

import gymnasium as gym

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
"""Fields of :class:`EpisodeSummary`, in order (the columns of an episode table)."""


class MergeTracker:
    """Whether the ego has merged, and where it was on the first step it was merged.

    Built from the reset ``info``; :meth:`update` after every step. ``merge_x_m`` is NaN until the
    first step on which ``info["merged"]`` turns true (so it stays NaN for an ego that starts on
    the highway), then ``info["merge_x_m"]`` if the step reports one (a wrapper that knows the
    merge point), else ``info["ego_x_m"]``. ``merged`` is ``info["merged"]`` of the latest reset
    or step.
    """

    __slots__ = ("merge_x_m", "merged")

    def __init__(self, info: Mapping[str, Any]) -> None:
        self.merged: bool = bool(info.get("merged", False))
        self.merge_x_m: float = math.nan

    def update(self, info: Mapping[str, Any]) -> None:
        """Take the ``info`` of one step."""
        merged = bool(info.get("merged", False))
        if merged and not self.merged and math.isnan(self.merge_x_m):
            self.merge_x_m = float(info.get("merge_x_m", info.get("ego_x_m", math.nan)))
        self.merged = merged


@dataclass(frozen=True)
class EpisodeSummary:
    """The outcome of one episode (fields :data:`EPISODE_COLUMNS`)."""

    seed: int | None
    """Seed of the episode's reset (None: the env's generator continued)."""
    reward: float
    """Sum of the rewards of the episode's steps."""
    steps: int
    """Low-level env steps: ``info["low_level_steps"]`` summed (1 per step when absent)."""
    agent_steps: int
    """Decisions of the policy: ``env.step`` calls."""
    finished: bool
    """The ego passed the road end (``info["finished"]`` of the last step)."""
    collision: bool
    """The episode ended in a collision (``info["collision"]`` of the last step)."""
    truncated: bool
    """The episode was cut off by the time limit."""
    merged: bool
    """The ego was on the highway at the end (``info["merged"]`` of the last step)."""
    merge_x_m: float
    """The ego's x (m) on the first step it was merged (:class:`MergeTracker`); NaN if never."""

    def as_dict(self) -> dict[str, Any]:
        """The fields as a dict keyed by :data:`EPISODE_COLUMNS`, in that order."""
        return asdict(self)


def run_episode(
    env: gym.Env,
    policy: Callable[[Any], Any],
    seed: int | None = None,
    *,
    options: dict[str, Any] | None = None,
    on_step: Callable[[Any, float, dict[str, Any]], None] | None = None,
) -> EpisodeSummary:
    """Run one episode: ``env.reset(seed=seed, options=options)``, then ``env.step(policy(obs))``
    until it terminates or is truncated.

    ``on_step(obs, reward, info)`` is called after every step with the step's new observation,
    reward and info (to collect speeds, visited observations, ...). ``finished`` and
    ``collision`` come from the last step's info (False when absent).
    """
    seed = None if seed is None else operator.index(seed)
    obs, info = env.reset(seed=seed, options=options)
    tracker = MergeTracker(info)
    total, steps, decisions = 0.0, 0, 0
    terminated = truncated = False
    while not (terminated or truncated):
        obs, reward, terminated, truncated, info = env.step(policy(obs))
        total += float(reward)
        decisions += 1
        steps += int(info.get("low_level_steps", 1))
        tracker.update(info)
        if on_step is not None:
            on_step(obs, reward, info)
    return EpisodeSummary(
        seed=seed,
        reward=total,
        steps=steps,
        agent_steps=decisions,
        finished=bool(info.get("finished", False)),
        collision=bool(info.get("collision", False)),
        truncated=bool(truncated),
        merged=tracker.merged,
        merge_x_m=tracker.merge_x_m,
    )
