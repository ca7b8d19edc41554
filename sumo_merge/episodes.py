"""One episode loop for every caller: evaluation, diagnostics, the demo.

:func:`run_episode` resets a Gymnasium env, steps it with a policy until the episode ends and
returns an :class:`EpisodeSummary`; :class:`MergeTracker` is its merge bookkeeping, also usable on
its own (a wrapper that runs several low-level steps per step tracks the merge with it), and
:class:`StepTotals` its sums over the low-level steps (speeds, headways, reward terms). Works on
the raw env and on any wrapper stack whose ``info`` has the env's keys; torch-free.

A wrapper whose step runs several low-level env steps (``agents.hierarchical.SkillOptions``)
reports them in its step's ``info``: ``low_level_steps`` (how many ran) and
``low_level_infos`` (their infos, in order), so that per-step means and sums cover every low-level
step, not only the last one of each wrapper step.
"""

from __future__ import annotations

import math
import operator
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass
from typing import Any

import gymnasium as gym

from .reward import REWARD_TERMS

REWARD_TERM_COLUMNS: tuple[str, ...] = tuple(f"reward_{term}" for term in REWARD_TERMS)
"""Columns of the per-episode sums of the unweighted reward terms, ``reward_<term>`` for each of
:data:`sumo_merge.reward.REWARD_TERMS`, in that order."""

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
    "episode_time_s",
    "mean_speed_mps",
    "mean_time_headway_after_merge_s",
    *REWARD_TERM_COLUMNS,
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


class StepTotals:
    """Sums over the low-level steps of an episode, for :class:`EpisodeSummary`'s means and sums.

    :meth:`update` after every step with that step's ``info``; a step whose info has
    ``low_level_infos`` (a wrapper running several low-level steps) counts each of those infos as
    one low-level step, any other info is one low-level step itself. The reset info is not a
    step. Per low-level info:

    * ``ego_speed_mps`` (when present) adds to the speed sum and count;
    * ``reward_terms`` (when present) adds each of :data:`~sumo_merge.reward.REWARD_TERMS` to its
      sum (the env's unweighted terms);
    * a time headway ``front_gap_m / ego_speed_mps`` (s) is counted when ``merged`` is true (the
      ego is on the highway after that step), ``front_gap_m`` is finite and >= 0 (there is a car
      ahead and no overlap: the overlap of a collision has no headway) and the speed is > 0.

    ``episode_time_s`` is ``sim_time_s`` of the latest step's info (NaN until one reports it).
    """

    __slots__ = (
        "episode_time_s",
        "headway_steps",
        "headway_sum_s",
        "speed_steps",
        "speed_sum_mps",
        "term_steps",
        "term_sums",
    )

    def __init__(self) -> None:
        self.episode_time_s: float = math.nan
        self.speed_sum_mps = 0.0
        self.speed_steps = 0
        self.headway_sum_s = 0.0
        self.headway_steps = 0
        self.term_sums: dict[str, float] = dict.fromkeys(REWARD_TERMS, 0.0)
        self.term_steps = 0

    def update(self, info: Mapping[str, Any]) -> None:
        """Take the ``info`` of one step (one low-level step, or several: ``low_level_infos``)."""
        low_level = info.get("low_level_infos")
        for step_info in (info,) if low_level is None else low_level:
            self._add(step_info)
        if "sim_time_s" in info:
            self.episode_time_s = float(info["sim_time_s"])

    def _add(self, info: Mapping[str, Any]) -> None:
        speed = info.get("ego_speed_mps")
        if speed is not None:
            speed = float(speed)
            self.speed_sum_mps += speed
            self.speed_steps += 1
            if info.get("merged", False) and speed > 0.0:
                gap = float(info.get("front_gap_m", math.nan))
                if math.isfinite(gap) and gap >= 0.0:
                    self.headway_sum_s += gap / speed
                    self.headway_steps += 1
        terms = info.get("reward_terms")
        if terms is not None:
            sums = self.term_sums
            for term in REWARD_TERMS:
                sums[term] += float(terms[term])
            self.term_steps += 1

    @property
    def mean_speed_mps(self) -> float:
        """Mean ``ego_speed_mps`` over the low-level steps that report it (NaN: none did)."""
        return self.speed_sum_mps / self.speed_steps if self.speed_steps else math.nan

    @property
    def mean_time_headway_s(self) -> float:
        """Mean time headway (s) over the counted steps (NaN: none, e.g. never merged)."""
        return self.headway_sum_s / self.headway_steps if self.headway_steps else math.nan

    def reward_term_sums(self) -> dict[str, float]:
        """``reward_<term>`` (:data:`REWARD_TERM_COLUMNS`): each unweighted term summed over the
        low-level steps; NaN for all when no step reported ``reward_terms``."""
        if not self.term_steps:
            return dict.fromkeys(REWARD_TERM_COLUMNS, math.nan)
        return {f"reward_{term}": total for term, total in self.term_sums.items()}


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
    episode_time_s: float = math.nan
    """Simulated time (s) at the end of the episode: ``info["sim_time_s"]`` of the last step
    (the env's clock starts at 0 at reset); NaN if the env does not report it."""
    mean_speed_mps: float = math.nan
    """Mean of ``info["ego_speed_mps"]`` over the low-level steps (the ego's speed after each
    step; the reset state excluded; :class:`StepTotals`); NaN if not reported."""
    mean_time_headway_after_merge_s: float = math.nan
    """The ego's time headway (s) to the car ahead, ``info["front_gap_m"] /
    info["ego_speed_mps"]``, averaged over the low-level steps after which the ego is on the
    highway (``info["merged"]``: from the merging step on, for an ego starting on the ramp) with a
    car ahead (:class:`StepTotals`); NaN if there is no such step (never merged, or no car ahead
    after merging)."""
    reward_collision: float = math.nan
    """Sum over the low-level steps of the unweighted collision term c (``info["reward_terms"]``);
    NaN if not reported. The other ``reward_<term>`` fields likewise (:data:`REWARD_TERM_COLUMNS`);
    the episode's ``reward`` is their sum weighted by the scenario's ``RewardWeights``."""
    reward_headway: float = math.nan
    """Sum of the unweighted headway term h (see ``reward_collision``)."""
    reward_speed: float = math.nan
    """Sum of the unweighted speed term m (see ``reward_collision``)."""
    reward_not_merged: float = math.nan
    """Sum of the unweighted not-merged term nm (see ``reward_collision``)."""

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
    ``collision`` come from the last step's info (False when absent); the means and sums over
    low-level steps from :class:`StepTotals` (NaN for what the env does not report).
    """
    seed = None if seed is None else operator.index(seed)
    obs, info = env.reset(seed=seed, options=options)
    tracker = MergeTracker(info)
    totals = StepTotals()
    total, steps, decisions = 0.0, 0, 0
    terminated = truncated = False
    while not (terminated or truncated):
        obs, reward, terminated, truncated, info = env.step(policy(obs))
        total += float(reward)
        decisions += 1
        steps += int(info.get("low_level_steps", 1))
        tracker.update(info)
        totals.update(info)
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
        episode_time_s=totals.episode_time_s,
        mean_speed_mps=totals.mean_speed_mps,
        mean_time_headway_after_merge_s=totals.mean_time_headway_s,
        **totals.reward_term_sums(),
    )
