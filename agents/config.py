"""Settings of every learner and of the Fig. 5 experiment: frozen, validated, torch-free.

The paper (IV-A, IV-B) gives most values; where it is silent the authors' released code does.
Every value is a configurable default here, once; nothing is a hidden constant. A bad value
raises ``ValueError`` naming the class, the field and what was expected (through
:mod:`sumo_merge.validation`, shared with the scenario's configs). ``to_dict()`` gives a JSON-able
dict and ``from_dict()`` rebuilds the config from it (unknown keys are refused), so a run's
``config.json`` reloads into the config that made it.

This module imports neither torch nor stable-baselines3: the command line builds its parser from
these classes before it knows whether it will train anything.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Self

from sumo_merge import ACTION_VARIANTS, ActionVariant
from sumo_merge.config import load_profile
from sumo_merge.validation import (
    SEED_LIMIT,
    check_bool,
    check_choice,
    check_int,
    check_real,
    config_from_dict,
    config_to_dict,
    fail,
    is_int,
)
from sumo_merge.wrappers import DEFAULT_BINS

__all__ = [
    "AGENTS",
    "DEFAULT_ACCEL_NOISE_STD_MPS2",
    "DEFAULT_LP_NOISE_HALF_WIDTH",
    "DEFAULT_N_SKILLS",
    "DIAYN_PROFILES",
    "DQN_PROFILES",
    "EVAL_PROTOCOLS",
    "MAX_SEEDS",
    "MODELLED_COST_FIELDS",
    "OPERATIONAL_FIELDS",
    "Agent",
    "DiaynConfig",
    "DqnConfig",
    "DqnSettings",
    "Fig5Config",
    "HrlConfig",
    "apply_diayn_profile",
    "apply_profiles",
]

DqnActivation = Literal["leaky_relu", "relu"]
DQN_ACTIVATIONS: tuple[str, ...] = ("leaky_relu", "relu")
WeightInit = Literal["xavier_normal", "torch_default"]
WEIGHT_INITS: tuple[str, ...] = ("xavier_normal", "torch_default")
ClockKind = Literal["wall", "process_cpu", "modelled"]
CLOCK_KINDS: tuple[str, ...] = ("wall", "process_cpu", "modelled")
MODELLED_COST_FIELDS: tuple[str, ...] = (
    "modelled_env_step_s",
    "modelled_skill_step_s",
    "modelled_agent_step_s",
    "modelled_gradient_step_s",
)
"""The fields of the modelled clock's costs (:mod:`agents.clock`): :class:`DqnSettings`'s, and
the skill's of :class:`HrlConfig`."""
EvaluationMode = Literal["snapshots", "inline"]
EVALUATION_MODES: tuple[str, ...] = ("snapshots", "inline")
SkillWeightInit = Literal["xavier_normal", "he_normal"]
SKILL_WEIGHT_INITS: tuple[str, ...] = ("xavier_normal", "he_normal")
DiscriminatorInput = Literal["next_state", "state"]
DISCRIMINATOR_INPUTS: tuple[str, ...] = ("next_state", "state")
Collector = Literal["inline", "process"]
COLLECTORS: tuple[str, ...] = ("inline", "process")
MAX_COLLECTOR_LEAD_BLOCKS = 4
"""Most blocks a process collector may run ahead (``DiaynConfig.collector_lead_blocks``): the
collecting actor stays at most this many training phases old, and the actor copies in flight
fit a pipe's buffer."""
EvalSeeds = Literal["per_evaluation", "same", "fresh"]
EVAL_SEEDS: tuple[str, ...] = ("per_evaluation", "same", "fresh")

Agent = Literal["dqn", "hrl"]
AGENTS: tuple[str, ...] = ("dqn", "hrl")
"""The DQN learners: the flat low-level baseline and the skill-based high level (paper IV-A)."""

DEFAULT_N_SKILLS = 10
"""Number of skills (paper IV-A)."""
DEFAULT_ACCEL_NOISE_STD_MPS2 = 1.0
"""Standard deviation of the acceleration noise of the controlled randomisation (paper IV-B)."""
DEFAULT_LP_NOISE_HALF_WIDTH = 0.1
"""Half-width of the uniform lane-change-probability noise of the controlled randomisation
(paper IV-B)."""

OPERATIONAL_FIELDS = frozenset({"checkpoint_every_s", "checkpoint_every_episodes", "torch_threads"})
"""Config fields that may change when a run is resumed or compared: they do not change what is
learnt or measured."""


class _Serialisable:
    """``to_dict`` / ``from_dict`` of a config dataclass (one implementation for all)."""

    def to_dict(self) -> dict[str, Any]:
        """The fields as a JSON-able dict (paths as strings, tuples as lists, nested dicts)."""
        return config_to_dict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], source: str | None = None) -> Self:
        """Rebuild a config from :meth:`to_dict`'s output; unknown keys raise ``ValueError``."""
        return config_from_dict(cls, data, source)


def _store_path(obj: object, name: str) -> None:
    """A path-like field is stored as ``str``; anything but a non-empty string is refused."""
    value = getattr(obj, name)
    if isinstance(value, os.PathLike):
        object.__setattr__(obj, name, os.fspath(value))
    if not isinstance(getattr(obj, name), str) or not getattr(obj, name):
        fail(obj, name, "a non-empty path")


@dataclass(frozen=True)
class DqnSettings(_Serialisable):
    """The DQN settings both DQN learners share (paper IV-A; the authors' code where it is silent).

    Exactly one of ``budget_s`` (seconds of training time, the paper's budget) and
    ``budget_steps`` (agent steps) is set. Fractions of "the budget" (learning start, exploration
    decay) are fractions of whichever is set: with a time budget they follow training time, not
    steps.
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
    """Fraction of the budget (or of ``schedule_steps``) over which epsilon decays linearly to its
    final value (paper IV-A)."""
    learning_starts_fraction: float = 0.10
    """Fraction of the budget (or of ``schedule_steps``) spent collecting uniformly random
    transitions before the first gradient step (authors' code)."""
    schedule_steps: int | None = None
    """Agent steps that ``exploration_fraction`` and ``learning_starts_fraction`` are fractions
    of, whatever stops training; None: the budget itself (with a time budget, fractions of the
    training time). The authors' runs: SB3's ``total_timesteps`` of 500,000 env steps (flat) and
    57,812 decisions (HRL), stopped by a 400 s time budget."""
    net_arch: tuple[int, ...] = (64, 64, 64)
    """Hidden layers of the Q network (paper IV-A: 3 x 64). A list is stored as a tuple."""
    activation: DqnActivation = "leaky_relu"
    """Hidden activation: "leaky_relu" (slope 0.01, paper IV-A) or "relu" (SB3's default, the
    authors' stored models)."""
    weight_init: WeightInit = "xavier_normal"
    """Initial weights: "xavier_normal" (gain 1, zero biases; paper IV-A) or "torch_default"
    (what SB3 builds, as in the authors' runs)."""
    budget_s: float | None = 200.0
    """Training budget in seconds of training time (evaluation and checkpoints excluded; paper
    IV-B: 200 s). None when ``budget_steps`` is set."""
    budget_steps: int | None = None
    """Training budget in agent steps (SB3 ``total_timesteps``; for the high level, skill
    decisions). None when ``budget_s`` is set."""
    eval_every_s: float = 2.0
    """Seconds of training time between evaluations; 0.2 reproduces the paper's Fig. 5 (IV-C)
    [ours: 2.0 by default, evaluation then costs a fraction of the training wall time]."""
    eval_episodes: int = 10
    """Greedy (epsilon 0) episodes per evaluation (paper IV-C)."""
    eval_seed: int = 10_000
    """First reset seed of the evaluation episodes (disjoint from the training seeds)."""
    eval_seeds: EvalSeeds = "per_evaluation"
    """Which episodes evaluation i runs: "per_evaluation" (episode k of evaluation i is reset with
    ``eval_seed + i * eval_episodes + k``: new episodes at every point of the curve, the same for
    every run and agent, so curves compare policies rather than draws and no policy is tuned to
    ten lucky episodes) [ours]; "same" (``eval_seed + k`` at every evaluation); "fresh" (seeds
    drawn from the run's seed: other episodes in every run; the authors' protocol)."""
    evaluation: EvaluationMode = "snapshots"
    """How the evaluations are run: "snapshots" (at each point the trainer writes a small
    snapshot of the greedy policy and goes on; the episodes run after training, or alongside in
    other processes, so the curve does not depend on how long they take) or "inline" (training
    pauses while a worker process runs them). The rows are the same either way."""
    training_clock: ClockKind = "process_cpu"
    """What the budget and the evaluation schedule count: "process_cpu" (the training process's
    CPU time, SUMO included: libsumo runs in-process), which other processes on the machine do
    not bend, so runs trained side by side get the same budget; or "wall" (wall time minus
    evaluations and checkpoints: the paper's training time, IV-B, the same on an otherwise idle
    machine). On the development machine two runs side by side did as many env steps per CPU
    second as one alone, within 3 % (docs/results/workers-check/README.md). Or "modelled": fixed seconds per unit of
    work (the ``modelled_*`` fields below; :mod:`agents.clock`), the same on every machine and
    under any load, so that a seed trains the same run everywhere [ours]."""
    modelled_env_step_s: float = 1.26e-4
    """Modelled clock: CPU seconds of one low-level env step (``SumoMergeEnv`` and the flat
    DQN's action wrapper). This and the other defaults: a fit of the flat and the high-level
    DQN's training logs (the paper's settings on the authors' traffic, 5 seeds each, ~1000 rows
    per run, on the development machine's faster host), split between env and SB3 in the ratio
    ``scripts/bench_clock_costs.py`` measured; that script measures them for other settings."""
    modelled_agent_step_s: float = 1.11e-4
    """Modelled clock: CPU seconds of SB3's own work per agent step (action selection, replay
    buffer, callbacks)."""
    modelled_gradient_step_s: float = 3.14e-3
    """Modelled clock: CPU seconds of one gradient step (of ``batch_size`` transitions on
    ``net_arch``; the default is the paper's 512 on 3 x 64)."""
    checkpoint_every_s: float | None = 30.0
    """Seconds of training time between checkpoints (model, replay buffer, counters); None writes
    only the final one."""
    seed: int = 0
    """Seed of the training env, SB3 (numpy, torch, action space) and the network initialisation."""
    torch_threads: int = 1
    """``torch.set_num_threads`` of the training process."""

    def __post_init__(self) -> None:
        check_real(self, "learning_rate", 0.0, low_open=True)
        check_int(self, "batch_size", 1)
        check_int(self, "buffer_size", 1)
        check_real(self, "gamma", 0.0, 1.0)
        for name in ("target_update_interval", "train_freq", "gradient_steps"):
            check_int(self, name, 1)
        check_real(self, "exploration_initial_eps", 0.0, 1.0)
        check_real(self, "exploration_final_eps", 0.0, 1.0)
        if self.exploration_final_eps > self.exploration_initial_eps:
            fail(
                self,
                "exploration_final_eps",
                f"at most exploration_initial_eps = {self.exploration_initial_eps}",
            )
        check_real(self, "exploration_fraction", 0.0, 1.0, low_open=True)
        check_real(self, "learning_starts_fraction", 0.0, 1.0, high_open=True)
        check_real(self, "budget_s", 0.0, low_open=True, allow_none=True)
        check_int(self, "budget_steps", 1, allow_none=True)
        check_int(self, "schedule_steps", 1, allow_none=True)
        if isinstance(self.net_arch, list):
            object.__setattr__(self, "net_arch", tuple(self.net_arch))
        if (
            not isinstance(self.net_arch, tuple)
            or not self.net_arch
            or not all(
                isinstance(u, int) and not isinstance(u, bool) and u >= 1 for u in self.net_arch
            )
        ):
            fail(self, "net_arch", "a non-empty tuple of integers >= 1")
        check_choice(self, "activation", DQN_ACTIVATIONS)
        check_choice(self, "weight_init", WEIGHT_INITS)
        check_choice(self, "eval_seeds", EVAL_SEEDS)
        check_choice(self, "evaluation", EVALUATION_MODES)
        check_choice(self, "training_clock", CLOCK_KINDS)
        for name in MODELLED_COST_FIELDS:
            if hasattr(self, name):  # the skill's cost is the high level's only
                check_real(self, name, 0.0)
        if (self.budget_s is None) == (self.budget_steps is None):
            raise ValueError(
                f"{type(self).__name__}.budget_s = {self.budget_s!r}, budget_steps = "
                f"{self.budget_steps!r}: expected exactly one of the two to be set (a step budget "
                "needs budget_s=None)"
            )
        check_real(self, "eval_every_s", 0.0, low_open=True)
        check_int(self, "eval_episodes", 1)
        check_int(self, "eval_seed", 0, SEED_LIMIT - 1)
        check_real(self, "checkpoint_every_s", 0.0, low_open=True, allow_none=True)
        check_int(self, "seed", 0, SEED_LIMIT - 1)
        check_int(self, "torch_threads", 1)


@dataclass(frozen=True)
class DqnConfig(DqnSettings):
    """The flat low-level DQN baseline: :class:`DqnSettings` plus its discrete actions."""

    action_variant: ActionVariant | None = None
    """Discrete actions (``sumo_merge.DiscreteActions``): None follows the scenario's
    ``action_sampler`` / ``action_scale``; "paper" or "authors" (the authors' env's defects,
    exact: needs the scenario's ``accel_clip="authors"``) override them."""

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.action_variant is not None:
            check_choice(self, "action_variant", ACTION_VARIANTS)


@dataclass(frozen=True)
class HrlConfig(DqnSettings):
    """The skill-based high-level DQN: :class:`DqnSettings` plus the skills it chooses from.

    The high-level agent picks one of the skill set's skills; the skill then drives for
    ``steps_per_skill`` low-level steps. All DQN settings (budget, steps, intervals) count
    high-level decisions, as SB3 sees them. ``skill_set`` has no default:
    ``HrlConfig(skill_set="runs/skills/skill_set")``.
    """

    steps_per_skill: int = 16
    """Low-level steps a chosen skill drives before the high level decides again (paper IV-A)."""
    modelled_agent_step_s: float = 2.20e-4
    """Modelled clock: CPU seconds of SB3's own work per skill decision (see
    :attr:`DqnSettings.modelled_env_step_s`; more than a flat step's, for the options' infos)."""
    modelled_skill_step_s: float = 0.91e-4
    """Modelled clock: CPU seconds a skill adds to each low-level step it drives (its forward
    pass, the controlled randomisation and the options wrapper)."""
    skill_set: str = field(kw_only=True)
    """Folder of the frozen skill set (``agents.skill_set.SkillSet.save``); a path-like is stored as
    str."""

    def __post_init__(self) -> None:
        super().__post_init__()
        check_int(self, "steps_per_skill", 1)
        _store_path(self, "skill_set")


_AUTHORS_DQN: Mapping[str, Any] = {
    "learning_rate": 1e-3,
    "batch_size": 128,
    "buffer_size": 100_000,
    "gamma": 0.98,
    "target_update_interval": 256,
    "train_freq": 32,
    "gradient_steps": 8,
    "exploration_initial_eps": 1.0,
    "exploration_final_eps": 0.07,
    "exploration_fraction": 0.3,
    "learning_starts_fraction": 0.1,
    "net_arch": (128, 128, 64),
    "activation": "relu",
    "weight_init": "torch_default",
}
"""The DQN settings stored in the authors' model zips (both agents)."""

DQN_PROFILES: Mapping[str, Mapping[str, Mapping[str, Any]]] = {
    "paper": {"dqn": {}, "hrl": {}},
    "authors": {
        "dqn": {**_AUTHORS_DQN, "schedule_steps": 500_000},
        "hrl": {**_AUTHORS_DQN, "schedule_steps": 57_812},
    },
}
"""Named DQN settings per agent: "paper" (the paper's IV-A, the field defaults) and "authors"
(their model zips; learning starts at 50,000 env steps flat and 5,781 decisions HRL, a tenth of
their SB3 ``total_timesteps``)."""

EVAL_PROTOCOLS: Mapping[str, Mapping[str, Any]] = {
    "paper": {"budget_s": 200.0, "budget_steps": None, "eval_every_s": 0.2, "eval_episodes": 10},
    "authors": {
        "budget_s": 400.0,
        "budget_steps": None,
        "eval_every_s": 4.0,
        "eval_episodes": 10,
        "eval_seeds": "fresh",
    },
}
"""Named training budgets and evaluation schedules: "paper" (IV-C: 200 s, 10 greedy episodes
every 0.2 s) and "authors" (their runs: 400 s, 10 fresh random episodes every 4 s). The default
``eval_seeds`` ("per_evaluation") is kept by "paper": the paper does not say which episodes."""


def apply_profiles(cls: type[DqnSettings], values: Mapping[str, Any]) -> dict[str, Any]:
    """``values`` with its ``profile`` (:data:`DQN_PROFILES`) and ``eval_protocol``
    (:data:`EVAL_PROTOCOLS`) names replaced by the settings they stand for; explicit values win.
    An unknown name raises ``ValueError`` naming the choices."""
    out = dict(values)
    base: dict[str, Any] = {}
    profile = out.pop("profile", None)
    if profile is not None:
        if profile not in DQN_PROFILES:
            raise ValueError(f"profile = {profile!r}: expected one of {sorted(DQN_PROFILES)}")
        base.update(DQN_PROFILES[profile]["hrl" if issubclass(cls, HrlConfig) else "dqn"])
    protocol = out.pop("eval_protocol", None)
    if protocol is not None:
        if protocol not in EVAL_PROTOCOLS:
            raise ValueError(
                f"eval_protocol = {protocol!r}: expected one of {sorted(EVAL_PROTOCOLS)}"
            )
        base.update(EVAL_PROTOCOLS[protocol])
    return {**base, **out}


@dataclass(frozen=True)
class DiaynConfig(_Serialisable):
    """Hyper-parameters and budget of the skills agent: DIAYN on SAC (paper II-B, IV-A, IV-B)."""

    n_skills: int = DEFAULT_N_SKILLS
    """Number of skills; p(z) is uniform over them (paper IV-A: 10)."""
    n_bins: int | None = DEFAULT_BINS
    """Bins per real-valued observation entry of the skills' view (paper III-D: 10); None: the
    observation as the env gives it (the authors' runs had binning switched off)."""
    episodes: int = 10_000
    """Training budget in finished episodes (paper IV-B: 10,000)."""
    learning_rate: float = 5e-4
    """Adam learning rate of the actor and critics (authors' code)."""
    batch_size: int = 256
    """Transitions per gradient step (authors' code)."""
    gamma: float = 0.98
    """Discount factor (authors' code)."""
    ent_coef: float = 0.1
    """Fixed entropy coefficient alpha (authors' code; not learned)."""
    tau: float = 0.005
    """Polyak coefficient of the target critics (authors' code)."""
    buffer_size: int = 10_000
    """Replay buffer capacity in transitions (paper IV-A)."""
    train_freq: int = 16
    """Env steps between two training phases, counted over all workers (authors' code: 16); SB3
    counts per worker, so it gets train_freq // n_envs."""
    gradient_steps: int = 4
    """Gradient steps per training phase (authors' code)."""
    learning_starts_steps: int = 1_000
    """Env steps of uniformly random actions before training starts [ours]."""
    discriminator_lr: float | None = None
    """Adam learning rate of the discriminator; ``None``: the same as ``learning_rate`` [ours]."""
    fused_adam: bool = True
    """Adam's fused kernel for the actor, critics and discriminator: the same update to float
    rounding with fewer Python-level operations per gradient step [ours]."""
    randomise: bool = True
    """Controlled randomisation of the executed action during training (paper IV-B)."""
    accel_noise_std_mps2: float = DEFAULT_ACCEL_NOISE_STD_MPS2
    """Std of the acceleration noise of the controlled randomisation (paper IV-B: 1 m/s^2)."""
    accel_noise_half_width_mps2: float | None = None
    """When set, the acceleration noise is U(-w, w) of this half-width (m/s^2) instead of the
    normal one (the authors' code: 0.9, their U(-0.2, 0.2) times their x4.5 scale)."""
    lp_noise_half_width: float = DEFAULT_LP_NOISE_HALF_WIDTH
    """Half-width of the uniform l_p noise of the controlled randomisation (paper IV-B: 0.1;
    the authors' code: 0.15)."""
    clip_noisy_action: bool = True
    """Clip the noisy action to the env's action box (the paper's reading); False passes it on
    unclipped, as the authors' code does (the env still treats l_p as a probability, and clips
    a unless the scenario's ``accel_clip`` is "authors")."""
    store_executed_action: bool = False
    """Store the executed (noisy) action in the replay buffer instead of the policy's; the
    authors' env adds the noise in place, so their buffer holds the noisy action."""
    random_warmup: bool = True
    """Uniformly random actions during the first ``learning_starts_steps`` (SB3's warm-up);
    False: the policy acts from the first step (the authors' code)."""
    discriminator_input: DiscriminatorInput = "next_state"
    """State the discriminator is trained on: "next_state" s' (the same state the pseudo-reward
    reads, paper II-B) or "state" s (the authors' code trains on s, rewards with s')."""
    activation: DqnActivation = "leaky_relu"
    """Hidden activation of actor, critics and discriminator: "leaky_relu" (slope 0.01,
    paper IV-A) or "relu" (the authors' code)."""
    weight_init: SkillWeightInit = "xavier_normal"
    """Initial weights: "xavier_normal" (gain 1, paper IV-A) or "he_normal" (the authors' code:
    Kaiming normal hidden layers, Xavier uniform output layers); biases zero."""
    checkpoint_every_episodes: int = 200
    """Finished episodes between two checkpoints (model, discriminator, replay buffer) [ours]."""
    n_envs: int = 1
    """SUMO workers collecting experience in parallel (``SubprocVecEnv`` processes when > 1)
    [ours]. ``train_freq`` counts transitions over all workers, so it must be a multiple."""
    seed: int = 0
    """Seed of torch, numpy, the env and the wrappers (worker i gets seed + i)."""
    torch_threads: int = 1
    """Threads torch may use during training (``torch.set_num_threads``)."""
    collector: Collector = "inline"
    """Where experience is collected [ours]: "inline" (SB3's loop: collect, then train, in
    turn) or "process" (one env in a second process, acting with a numpy copy of the actor
    while the learner trains: the same gradient steps per transition, the collecting actor
    ``collector_lead_blocks`` training phases older than inline; seeded and reproducible, but
    its random streams are not the inline run's). Needs n_envs 1; cannot be resumed."""
    collector_lead_blocks: int = 1
    """Blocks of ``train_freq`` transitions a "process" collector may run ahead of the learner
    [ours]: the collecting actor is this many training phases (times ``gradient_steps``
    updates) older than inline: 1 (lock-step) to 4 (MAX_COLLECTOR_LEAD_BLOCKS); 1 with "inline"."""

    def __post_init__(self) -> None:
        for name, minimum in (
            ("n_skills", 2),
            ("episodes", 1),
            ("batch_size", 1),
            ("buffer_size", 1),
            ("train_freq", 1),
            ("gradient_steps", 1),
            ("learning_starts_steps", 0),
            ("torch_threads", 1),
            ("n_envs", 1),
            ("checkpoint_every_episodes", 1),
        ):
            check_int(self, name, minimum)
        check_int(self, "seed", 0, SEED_LIMIT - 1)
        check_int(self, "n_bins", 2, allow_none=True)
        for name in ("learning_rate", "tau"):
            check_real(self, name, 0.0, 1.0, low_open=True)
        check_real(self, "discriminator_lr", 0.0, 1.0, low_open=True, allow_none=True)
        check_real(self, "gamma", 0.0, 1.0)
        for name in ("ent_coef", "accel_noise_std_mps2", "lp_noise_half_width"):
            check_real(self, name, 0.0)
        check_bool(self, "randomise")
        check_bool(self, "fused_adam")
        check_real(self, "accel_noise_half_width_mps2", 0.0, allow_none=True)
        for name in ("clip_noisy_action", "store_executed_action", "random_warmup"):
            check_bool(self, name)
        check_choice(self, "discriminator_input", DISCRIMINATOR_INPUTS)
        check_choice(self, "activation", DQN_ACTIVATIONS)
        check_choice(self, "weight_init", SKILL_WEIGHT_INITS)
        check_choice(self, "collector", COLLECTORS)
        check_int(self, "collector_lead_blocks", 1, MAX_COLLECTOR_LEAD_BLOCKS)
        if self.collector == "inline" and self.collector_lead_blocks != 1:
            fail(self, "collector_lead_blocks", "1 with collector = 'inline' (nothing runs ahead)")
        if self.collector == "process" and self.n_envs != 1:
            fail(self, "n_envs", "1 with collector = 'process' (its one env is the second process)")
        if self.train_freq % self.n_envs:
            fail(
                self,
                "train_freq",
                f"a multiple of n_envs = {self.n_envs} (it counts transitions of all workers)",
            )

    @property
    def discriminator_learning_rate(self) -> float:
        """``discriminator_lr``, or ``learning_rate`` when it is ``None``."""
        return self.learning_rate if self.discriminator_lr is None else self.discriminator_lr


DIAYN_PROFILES: Mapping[str, Mapping[str, Any]] = {
    "paper": {},
    "authors": {
        "episodes": 5_000,
        "n_bins": None,
        "buffer_size": 1_000_000,
        "learning_starts_steps": 256,
        "random_warmup": False,
        "accel_noise_half_width_mps2": 0.9,
        "lp_noise_half_width": 0.15,
        "clip_noisy_action": False,
        "store_executed_action": True,
        "discriminator_input": "state",
        "activation": "relu",
        "weight_init": "he_normal",
    },
}
"""Named DIAYN settings: "paper" (IV-A, IV-B: the field defaults) and "authors" (their
DIAYNPyTorch code and checkpoint metadata: 5,000 episodes, buffer 1e6, training from 256 stored
transitions with the policy acting, uniform noise U(+-0.9) m/s^2 and U(+-0.15) unclipped and
stored, the discriminator trained on s, ReLU, He-normal init, no observation binning)."""


def apply_diayn_profile(values: Mapping[str, Any]) -> dict[str, Any]:
    """``values`` with its ``profile`` name (:data:`DIAYN_PROFILES`) replaced by the settings it
    stands for; explicit values win. An unknown name raises ``ValueError`` naming the choices."""
    out = dict(values)
    profile = out.pop("profile", None)
    if profile is None:
        return out
    if profile not in DIAYN_PROFILES:
        raise ValueError(f"profile = {profile!r}: expected one of {sorted(DIAYN_PROFILES)}")
    return {**DIAYN_PROFILES[profile], **out}


MAX_SEEDS = 10_000
"""Most seeds a :class:`Fig5Config` takes (a thousand times the paper's 10 runs). Every seed is
a run of every agent (and driver profile) that the experiment plans, checks, records in
``fig5_config.json`` and lists in ``fig5 --status`` at once, so the count must stay one a run
of runs can hold: a mistyped count (an extra few zeros) is refused by name instead of exhausting
the memory."""


@dataclass(frozen=True)
class Fig5Config(_Serialisable):
    """The Fig. 5 experiment (paper IV-C): both agents over seeds, from one template each.

    Each run is its agent's template with the run's seed (:meth:`run_config`, through
    :func:`dataclasses.replace`); every training and evaluation setting (budget, evaluation
    schedule, DQN hyper-parameters, skill set) lives in the templates, with the templates' own
    defaults. ``hrl`` has no default: it names the skill set, and is required when ``"hrl"`` is
    one of the ``agents``.
    """

    dqn: DqnConfig = field(default_factory=DqnConfig)
    """Template of the flat DQN runs (its ``seed`` is replaced by each run's)."""
    hrl: HrlConfig | None = None
    """Template of the high-level runs (its ``seed`` is replaced by each run's); required when
    ``"hrl"`` is one of the ``agents``."""
    seeds: tuple[int, ...] = tuple(range(10))
    """Seeds of the repeated runs, one run per seed and agent (paper IV-C: 10 runs); distinct
    integers in [0, 2**32 - 1] (numpy's seeds), at most :data:`MAX_SEEDS` of them. A list is
    stored as a tuple."""
    agents: tuple[str, ...] = AGENTS
    """Agents to train: a non-empty subset of ``("dqn", "hrl")``, in this order of training within
    a seed. A list is stored as a tuple."""
    running_average_s: float = 15.0
    """Window (s of training time) of the trailing running average (paper IV-C: 15 s)."""
    grid_step_s: float | None = None
    """Step (s) of the common time grid of the summary; None uses the templates' evaluation
    period (:attr:`resolved_grid_step_s`)."""
    profiles: tuple[str, ...] = ()
    """Driver profiles (shipped names such as ``"cautious"``, or ``.toml`` paths) to repeat the
    whole experiment for: each in its own sub-folder named after the profile, with the
    scenario's reward weights replaced by the profile's and everything else the same (the paper's
    reuse claim, I and V: one skill set, several reward functions). Empty: the scenario's own
    reward, runs directly in the output folder. A list is stored as a tuple."""
    behaviour_episodes: int = 50
    """With ``profiles``: greedy episodes per trained run of the behaviour tables
    (:mod:`agents.behaviour`; the same held-out seeds for every run); an integer >= 1."""
    grid_step_env_steps: int = 1000
    """Step (low-level env steps) of the grid of the summary against env steps (the curves'
    second x axis: the same budget in seconds buys different numbers of steps on different
    machines); an integer >= 1."""

    def __post_init__(self) -> None:
        for name, cls in (("dqn", DqnConfig), ("hrl", HrlConfig)):
            value = getattr(self, name)
            if isinstance(value, Mapping):  # from JSON / TOML
                template = config_from_dict(cls, apply_profiles(cls, value), f"Fig5Config.{name}")
                object.__setattr__(self, name, template)
            elif value is not None and type(value) is not cls:
                fail(self, name, f"a {cls.__name__}" + (" or None" if name == "hrl" else ""))
        if self.dqn is None:
            fail(self, "dqn", "a DqnConfig")
        for name in ("seeds", "agents", "profiles"):
            if isinstance(getattr(self, name), list):
                object.__setattr__(self, name, tuple(getattr(self, name)))
        seeds = self.seeds
        if isinstance(seeds, tuple) and len(seeds) > MAX_SEEDS:
            raise ValueError(
                f"Fig5Config.seeds: {len(seeds)} seeds, expected at most {MAX_SEEDS} (MAX_SEEDS)"
            )
        if (
            not isinstance(seeds, tuple)
            or not seeds
            or not all(is_int(s) and 0 <= s < SEED_LIMIT for s in seeds)
            or len(set(seeds)) != len(seeds)
        ):
            fail(self, "seeds", f"a non-empty tuple of distinct integers in [0, {SEED_LIMIT - 1}]")
        agents = self.agents
        if (
            not isinstance(agents, tuple)
            or not agents
            or not all(a in AGENTS for a in agents)
            or len(set(agents)) != len(agents)
        ):
            fail(self, "agents", f"a non-empty tuple of distinct agents from {list(AGENTS)}")
        if "hrl" in agents and self.hrl is None:
            fail(self, "hrl", "an HrlConfig naming the skill set (the agents include 'hrl')")
        for agent in agents:
            if self.template(agent).budget_s is None:
                fail(self, agent, "a template with a time budget (budget_s; Fig. 5's x axis)")
        check_real(self, "running_average_s", 0.0, low_open=True)
        budget = max(self.template(a).budget_s for a in agents)
        check_real(self, "grid_step_s", 0.0, budget, low_open=True, allow_none=True)
        check_int(self, "grid_step_env_steps", 1)
        check_int(self, "behaviour_episodes", 1)
        profiles = self.profiles
        if not isinstance(profiles, tuple) or not all(
            isinstance(p, str) and p.strip() for p in profiles
        ):
            fail(self, "profiles", "a tuple of driver profile names or .toml paths")
        labels = [self.profile_label(p) for p in profiles]
        if len(set(labels)) != len(labels):
            fail(self, "profiles", f"profiles with distinct names (got {labels})")
        for profile in profiles:
            try:
                load_profile(profile)
            except (FileNotFoundError, ValueError) as exc:
                fail(self, "profiles", f"driver profiles that load ({exc})")

    @staticmethod
    def profile_label(profile: str) -> str:
        """The sub-folder name of a profile's runs: its name, or a path's file stem."""
        return Path(profile).stem if profile.endswith(".toml") else profile

    def template(self, agent: str) -> DqnSettings:
        """The template of ``agent`` (``"dqn"`` or ``"hrl"``)."""
        if agent == "dqn":
            return self.dqn
        if agent == "hrl" and self.hrl is not None:
            return self.hrl
        raise ValueError(f"Fig5Config has no template for agent {agent!r}")

    def run_config(self, agent: str, seed: int) -> DqnSettings:
        """The training config of one run: the agent's template with ``seed``."""
        return dataclasses.replace(self.template(agent), seed=int(seed))

    @property
    def budget_s(self) -> float:
        """The longest training budget of the agents (s): the figure's time axis."""
        return float(max(self.template(a).budget_s for a in self.agents))

    @property
    def resolved_grid_step_s(self) -> float:
        """The grid step in use: ``grid_step_s``, or the smallest evaluation period of the agents."""
        if self.grid_step_s is not None:
            return float(self.grid_step_s)
        return float(min(self.template(a).eval_every_s for a in self.agents))
