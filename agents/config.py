"""Settings of the DQN learners: the flat low-level baseline and the skill-based high level.

Both follow the paper (IV-A; SPEC section 9) where it speaks and the authors' released code where
it is silent. Every value is a configurable default; nothing is a hidden constant.

Classes
-------
DqnConfig
    DQN hyper-parameters, the training budget (seconds of training time or agent steps), the
    evaluation and checkpoint schedule, the seed and the discrete-action variant.
HrlConfig
    :class:`DqnConfig` plus the skill set and the number of low-level steps per skill.

Both are frozen and validated at construction: a bad value raises ``ValueError`` naming the field.
``to_dict()`` gives a JSON-able dict and ``from_dict()`` rebuilds the config from it (unknown keys
are refused), so a run's ``config.json`` reloads into the config that made it.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any, Literal, Self, TypeVar

T = TypeVar("T")

__all__ = ["ACTION_VARIANTS", "ActionVariant", "BudgetKind", "DqnConfig", "HrlConfig"]

ActionVariant = Literal["paper", "authors"]
ACTION_VARIANTS: tuple[str, ...] = ("paper", "authors")
BudgetKind = Literal["time", "steps"]


def _fail(obj: object, name: str, expected: str) -> None:
    raise ValueError(f"{type(obj).__name__}.{name} = {getattr(obj, name)!r}: expected {expected}")


def _check_real(
    obj: object,
    name: str,
    low: float,
    high: float = math.inf,
    *,
    low_open: bool = False,
    high_open: bool = False,
    allow_none: bool = False,
) -> None:
    value = getattr(obj, name)
    if value is None and allow_none:
        return
    lo, hi = ("(" if low_open else "["), (")" if high_open else "]")
    expected = f"a finite number in {lo}{low:g}, {high:g}{hi}" + (" or None" if allow_none else "")
    ok = isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
    if ok:
        ok = (value > low if low_open else value >= low) and (
            value < high if high_open else value <= high
        )
    if not ok:
        _fail(obj, name, expected)


def _check_int(obj: object, name: str, low: int, *, allow_none: bool = False) -> None:
    value = getattr(obj, name)
    if value is None and allow_none:
        return
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        _fail(obj, name, f"an integer >= {low}" + (" or None" if allow_none else ""))


def config_from_dict(cls: type[T], data: Mapping[str, Any], source: str | None = None) -> T:
    """``cls(**data)`` for a config dataclass; unknown keys raise ``ValueError`` naming
    ``source`` (default: the class name) and the known fields."""
    where = source or cls.__name__
    if not isinstance(data, Mapping):
        raise ValueError(f"{where}: expected a mapping of fields, got {type(data).__name__}")
    known = {f.name for f in fields(cls)}
    unknown = sorted(set(data) - known)
    if unknown:
        raise ValueError(f"{where}: unknown field(s) {unknown}; known: {sorted(known)}")
    return cls(**dict(data))


@dataclass(frozen=True)
class DqnConfig:
    """DQN settings of the flat low-level baseline (and, through :class:`HrlConfig`, the high level).

    Exactly one of ``budget_s`` (seconds of training time, the paper's budget) and
    ``budget_steps`` (agent steps) is set. Fractions of "the budget" (learning start, exploration
    decay) are fractions of whichever is set: with a time budget they follow training time, not
    steps (see :mod:`agents.budget`).
    """

    learning_rate: float = 0.9e-3
    """Adam learning rate, constant (paper IV-A)."""
    batch_size: int = 512
    """Transitions per gradient step (paper IV-A)."""
    buffer_size: int = 1_000_000
    """Replay buffer capacity in transitions (paper IV-A)."""
    gamma: float = 0.98
    """Discount factor per agent step (authors' code)."""
    target_update_interval: int = 256
    """Agent steps between hard copies of the online Q network into the target network (authors)."""
    train_freq: int = 16
    """Agent steps between training phases (paper IV-A: 8 gradient steps every 16 steps)."""
    gradient_steps: int = 8
    """Gradient steps per training phase (paper IV-A)."""
    exploration_initial_eps: float = 1.0
    """Epsilon of the epsilon-greedy exploration at the start of training (paper IV-A)."""
    exploration_final_eps: float = 0.05
    """Epsilon once the exploration decay is over (paper IV-A)."""
    exploration_fraction: float = 0.35
    """Fraction of the budget over which epsilon decays linearly to its final value (paper IV-A)."""
    learning_starts_fraction: float = 0.10
    """Fraction of the budget spent collecting uniformly random transitions before the first
    gradient step (authors' code)."""
    budget_s: float | None = 200.0
    """Training budget in seconds of training time (evaluation and checkpoints excluded; paper
    IV-B: 200 s). None when ``budget_steps`` is set."""
    budget_steps: int | None = None
    """Training budget in agent steps (SB3 ``total_timesteps``; for the high level, skill
    decisions). None when ``budget_s`` is set."""
    eval_every_s: float = 2.0
    """Seconds of training time between evaluations; 0.2 reproduces the paper's Fig. 5 [ours: 2.0
    by default, evaluation then costs a fraction of the training wall time]."""
    eval_episodes: int = 10
    """Greedy (epsilon 0) episodes per evaluation (paper IV-B)."""
    eval_seed: int = 10_000
    """Episode k of every evaluation is reset with seed ``eval_seed + k``: the same episodes at
    every evaluation, disjoint from the training seeds."""
    checkpoint_every_s: float | None = 30.0
    """Seconds of training time between checkpoints (model, replay buffer, counters); None writes
    only the final one."""
    seed: int = 0
    """Seed of the training env, SB3 (numpy, torch, action space) and the network initialisation."""
    torch_threads: int = 1
    """``torch.set_num_threads`` of the training process."""
    action_variant: ActionVariant = "paper"
    """Discrete actions of the flat DQN (``sumo_merge.DiscreteActions``): "paper", or "authors" to
    reproduce the defects of the authors' env. The high level ignores it (skills act)."""

    def __post_init__(self) -> None:
        _check_real(self, "learning_rate", 0.0, low_open=True)
        _check_int(self, "batch_size", 1)
        _check_int(self, "buffer_size", 1)
        _check_real(self, "gamma", 0.0, 1.0)
        for name in ("target_update_interval", "train_freq", "gradient_steps"):
            _check_int(self, name, 1)
        _check_real(self, "exploration_initial_eps", 0.0, 1.0)
        _check_real(self, "exploration_final_eps", 0.0, 1.0)
        if self.exploration_final_eps > self.exploration_initial_eps:
            _fail(
                self,
                "exploration_final_eps",
                f"at most exploration_initial_eps = {self.exploration_initial_eps}",
            )
        _check_real(self, "exploration_fraction", 0.0, 1.0, low_open=True)
        _check_real(self, "learning_starts_fraction", 0.0, 1.0, high_open=True)
        _check_real(self, "budget_s", 0.0, low_open=True, allow_none=True)
        _check_int(self, "budget_steps", 1, allow_none=True)
        if (self.budget_s is None) == (self.budget_steps is None):
            raise ValueError(
                f"{type(self).__name__}.budget_s = {self.budget_s!r}, budget_steps = "
                f"{self.budget_steps!r}: expected exactly one of the two to be set (a step budget "
                "needs budget_s=None)"
            )
        _check_real(self, "eval_every_s", 0.0, low_open=True)
        _check_int(self, "eval_episodes", 1)
        _check_int(self, "eval_seed", 0)
        _check_real(self, "checkpoint_every_s", 0.0, low_open=True, allow_none=True)
        _check_int(self, "seed", 0)
        _check_int(self, "torch_threads", 1)
        if self.action_variant not in ACTION_VARIANTS:
            _fail(self, "action_variant", f"one of {list(ACTION_VARIANTS)}")

    @property
    def budget_kind(self) -> BudgetKind:
        """``"time"`` if ``budget_s`` is set, else ``"steps"``."""
        return "time" if self.budget_s is not None else "steps"

    def to_dict(self) -> dict[str, Any]:
        """The fields as a JSON-able dict (field name -> value)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Self:
        """Rebuild a config from :meth:`to_dict`'s output; unknown keys raise ``ValueError``."""
        return config_from_dict(cls, data)


@dataclass(frozen=True)
class HrlConfig(DqnConfig):
    """The skill-based high-level DQN: the DQN settings of :class:`DqnConfig` plus the skills.

    The high-level agent picks one of the skill set's skills; the skill then drives for
    ``steps_per_skill`` low-level steps. All DQN settings (budget, steps, intervals) count
    high-level decisions, as SB3 sees them. ``skill_set`` has no default:
    ``HrlConfig(skill_set="runs/skills/skill_set.zip")``.
    """

    steps_per_skill: int = 16
    """Low-level steps a chosen skill drives before the high level decides again (paper IV-A)."""
    skill_set: str = field(kw_only=True)
    """Path of the frozen skill set (``agents.skills.SkillSet.save``); a path-like is stored as str."""

    def __post_init__(self) -> None:
        super().__post_init__()
        _check_int(self, "steps_per_skill", 1)
        if isinstance(self.skill_set, os.PathLike):
            object.__setattr__(self, "skill_set", os.fspath(self.skill_set))
        if not isinstance(self.skill_set, str) or not self.skill_set:
            _fail(self, "skill_set", "a non-empty path")
