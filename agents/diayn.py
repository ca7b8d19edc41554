"""DIAYN skill discovery on stable-baselines3's SAC (paper II-B, IV-A, IV-B; SPEC section 9).

The skills agent learns pi_theta(a | s, z) for z ~ U{0..n_skills-1} with the pseudo-reward
r_z = log q_phi(z | s') - log p(z), q_phi a discriminator trained concurrently to recognise the
skill from the state. The environment stack is
``SkillObservation(BinnedObservation(ActionNoise(SumoMergeEnv)))``: the policy sees the binned
observation (12 entries) followed by one-hot(z); the env's own reward is ignored for training
(it is still logged).

Classes
-------
DiaynConfig
    Hyper-parameters and budget (defaults: paper and the authors' code).
Discriminator
    q_phi(z | s): MLP obs_dim -> 64 -> 64 -> n_skills, returning logits.
DiaynReplayBuffer
    SB3 replay buffer whose ``sample()`` hands out pseudo-rewards instead of the stored rewards.
DIAYN
    ``SAC`` subclass that owns the discriminator and trains it on every sampled batch.

Functions
---------
make_skill_env, build_diayn, skill_set_from_model
    The building blocks of :func:`train_skills`.
train_skills
    Train the skills for an episode or step budget; write the skill set and a training log.
skill_diagnostics
    Seeded roll-outs of every skill with FCD output; a summary CSV and time-space PNGs.

Departure from the paper
------------------------
The paper's SAC (Haarnoja et al. 2018) has a separate state-value network V_psi with a target
copy. SB3's SAC is the later variant without V: twin Q networks, each with a Polyak-averaged
target copy (tau), and the soft value is computed from the target Qs and the policy's entropy.
Both have 2 x 64 leaky-ReLU layers and Xavier normal init as in the paper. The entropy
coefficient is fixed (0.1, the authors' code), not learned.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pandas as pd
import torch
import torch.nn.functional as F
from stable_baselines3 import SAC
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.type_aliases import ReplayBufferSamples
from stable_baselines3.common.vec_env import SubprocVecEnv, VecEnv, VecNormalize

import sumo_merge
from sumo_merge import BinnedObservation, ScenarioConfig, SumoMergeEnv
from sumo_merge.files import atomic_write
from sumo_merge.wrappers import DEFAULT_BINS

from .budget import EvalLog, StepBudgetCallback, load_checkpoint, save_checkpoint
from .config import config_from_dict
from .networks import (
    HIDDEN_UNITS,
    SAC_HIDDEN_LAYERS,
    LeakyReLU001,
    SkillPolicy,
    apply_xavier_init,
    sac_policy_kwargs,
    xavier_init_,
)
from .skills import (
    DEFAULT_ACCEL_STD_MPS2,
    DEFAULT_LP_HALF_WIDTH,
    DEFAULT_N_SKILLS,
    ActionNoise,
    SkillObservation,
    SkillSet,
    build_actor,
    jsonable,
)

__all__ = [
    "DIAYN",
    "DIAYN_POLICY",
    "SKILLS_EPISODES_CSV",
    "SKILLS_FCD_FILE",
    "SKILLS_SUMMARY_CSV",
    "SKILL_SET_DIR",
    "TRAINING_LOG_COLUMNS",
    "TRAINING_LOG_CSV",
    "DiaynConfig",
    "DiaynReplayBuffer",
    "Discriminator",
    "build_diayn",
    "make_skill_env",
    "make_skill_vec_env",
    "skill_diagnostics",
    "skill_set_from_model",
    "train_skills",
]

DIAYN_POLICY = SkillPolicy
"""SB3 policy of the skills agent (SAC's MLP actor and twin critics)."""
DISCRIMINATOR_NET_ARCH = (HIDDEN_UNITS,) * SAC_HIDDEN_LAYERS
"""Hidden layers of q_phi (paper IV-A: 2 x 64)."""
DEVICE = "cpu"
"""Networks this small run fastest on the CPU."""

SKILL_SET_DIR = "skill_set"
"""Sub-directory of ``out_dir`` that :func:`train_skills` saves the :class:`SkillSet` into."""
TRAINING_LOG_CSV = "training_log.csv"
CHECKPOINT_FILE = "checkpoint.zip"
"""Checkpoint of a skill-training run (with ``checkpoint.json`` and the replay buffer beside it)."""
"""Per-episode training log written by :func:`train_skills`."""
TRAINING_LOG_COLUMNS = (
    "episode",
    "total_steps",
    "steps",
    "skill",
    "pseudo_reward_sum",
    "env_reward_sum",
    "merged",
    "collision",
    "finished",
    "truncated",
    "discriminator_loss",
    "discriminator_accuracy",
    "wall_time_s",
)
"""Columns of ``training_log.csv``, in order."""
SKILLS_SUMMARY_CSV = "skills_summary.csv"
SKILLS_EPISODES_CSV = "skills_episodes.csv"
SKILLS_FCD_FILE = "skills.fcd.xml"
TIME_SPACE_PNG = "skill_{skill:02d}_time_space.png"
"""File name pattern of :func:`skill_diagnostics`' per-skill time-space pictures."""
DIAGNOSTICS_SEED = 12345
"""Default seed of :func:`skill_diagnostics` (roll-out e of every skill uses seed + e)."""
SUMMARY_COLUMNS = (
    "skill",
    "episodes",
    "merge_rate",
    "mean_merge_x_m",
    "collision_rate",
    "finish_rate",
    "truncation_rate",
    "mean_speed_mps",
    "mean_steps",
    "mean_env_return",
    "discriminator_accuracy",
)
"""Columns of ``skills_summary.csv``, in order."""


# ------------------------------------------------------------------------------------ config
def _check(cfg: object, name: str, ok: bool, expected: str) -> None:
    if not ok:
        raise ValueError(
            f"{type(cfg).__name__}.{name} = {getattr(cfg, name)!r}: expected {expected}"
        )


def _is_int(value: object) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_real(value: object) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


@dataclass(frozen=True)
class DiaynConfig:
    """Hyper-parameters of the skills agent. Invalid values raise ``ValueError`` naming the field."""

    n_skills: int = DEFAULT_N_SKILLS
    """Number of skills; p(z) is uniform over them (paper IV-A: 10)."""
    n_bins: int = DEFAULT_BINS
    """Bins per real-valued observation entry (paper III-D: 10)."""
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
    train_freq_steps: int = 16
    """Env steps between two training phases (authors' code)."""
    gradient_steps: int = 4
    """Gradient steps per training phase (authors' code)."""
    learning_starts_steps: int = 1_000
    """Env steps of uniformly random actions before training starts [ours]."""
    discriminator_lr: float | None = None
    """Adam learning rate of the discriminator; ``None``: the same as ``learning_rate`` [ours]."""
    randomise: bool = True
    """Controlled randomisation of the executed action during training (paper IV-B)."""
    accel_noise_std_mps2: float = DEFAULT_ACCEL_STD_MPS2
    """Std of the acceleration noise of the controlled randomisation (paper IV-B: 1 m/s^2)."""
    lp_noise_half_width: float = DEFAULT_LP_HALF_WIDTH
    """Half-width of the uniform l_p noise of the controlled randomisation (paper IV-B: 0.1)."""
    checkpoint_every_episodes: int = 200
    """Finished episodes between two checkpoints (model, discriminator, replay buffer) [ours]."""
    n_envs: int = 1
    """SUMO workers collecting experience in parallel (``SubprocVecEnv`` processes when > 1)
    [ours]. ``train_freq_steps`` counts transitions over all workers, so it must be a multiple."""
    seed: int = 0
    """Seed of torch, numpy, the env and the wrappers (worker i gets seed + i)."""
    torch_threads: int = 1
    """Threads torch may use during training (``torch.set_num_threads``)."""

    def __post_init__(self) -> None:
        for name, minimum in (
            ("n_skills", 2),
            ("n_bins", 2),
            ("episodes", 1),
            ("batch_size", 1),
            ("buffer_size", 1),
            ("train_freq_steps", 1),
            ("gradient_steps", 1),
            ("learning_starts_steps", 0),
            ("seed", 0),
            ("torch_threads", 1),
            ("n_envs", 1),
            ("checkpoint_every_episodes", 1),
        ):
            value = getattr(self, name)
            _check(self, name, _is_int(value) and value >= minimum, f"an integer >= {minimum}")
        for name in ("learning_rate", "tau"):
            value = getattr(self, name)
            _check(self, name, _is_real(value) and 0 < value <= 1, "a number in (0, 1]")
        _check(self, "gamma", _is_real(self.gamma) and 0 <= self.gamma <= 1, "a number in [0, 1]")
        for name in ("ent_coef", "accel_noise_std_mps2", "lp_noise_half_width"):
            value = getattr(self, name)
            _check(self, name, _is_real(value) and value >= 0, "a finite number >= 0")
        lr = self.discriminator_lr
        _check(
            self,
            "discriminator_lr",
            lr is None or (_is_real(lr) and 0 < lr <= 1),
            "None or a number in (0, 1]",
        )
        _check(self, "randomise", isinstance(self.randomise, bool), "a bool")
        _check(
            self,
            "train_freq_steps",
            self.train_freq_steps % self.n_envs == 0,
            f"a multiple of n_envs = {self.n_envs} (it counts transitions of all workers)",
        )

    @property
    def discriminator_learning_rate(self) -> float:
        """``discriminator_lr``, or ``learning_rate`` when it is ``None``."""
        return self.learning_rate if self.discriminator_lr is None else self.discriminator_lr

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> DiaynConfig:
        """A config from a dict of its fields (as saved in a skill set's metadata)."""
        return config_from_dict(cls, values)


# ------------------------------------------------------------------------------ discriminator
class Discriminator(torch.nn.Module):
    """q_phi(z | s): an MLP from the (binned) state to the logits of the skills.

    ``obs_dim -> 64 -> 64 -> n_skills`` with leaky ReLU 0.01 and Xavier normal init (gain 1),
    zero biases (paper IV-A).

    Parameters
    ----------
    obs_dim
        Entries of the state (the env observation, without the one-hot).
    n_skills
        Number of skills (outputs).
    net_arch
        Hidden layer widths.
    """

    def __init__(
        self, obs_dim: int, n_skills: int, net_arch: Sequence[int] = DISCRIMINATOR_NET_ARCH
    ) -> None:
        super().__init__()
        self.obs_dim, self.n_skills, self.net_arch = int(obs_dim), int(n_skills), tuple(net_arch)
        layers: list[torch.nn.Module] = []
        width = self.obs_dim
        for hidden in self.net_arch:
            layers += [torch.nn.Linear(width, int(hidden)), LeakyReLU001()]
            width = int(hidden)
        layers.append(torch.nn.Linear(width, self.n_skills))
        self.net = torch.nn.Sequential(*layers)
        xavier_init_(self)

    def forward(self, states: torch.Tensor) -> torch.Tensor:
        """Logits ``(n, n_skills)`` of q_phi(z | s) for states ``(n, obs_dim)``."""
        return self.net(states)


# ------------------------------------------------------------------------------- the SAC hook
class DiaynReplayBuffer(ReplayBuffer):
    """Replay buffer whose samples carry DIAYN pseudo-rewards.

    It stores transitions as SB3's ``ReplayBuffer`` does (with the env's reward). When a
    ``relabel`` function is attached (:class:`DIAYN` attaches its own), ``sample()`` passes the
    batch through it before returning, so ``SAC.train`` consumes the relabelled batch unchanged.
    The hook is not pickled (``save_replay_buffer`` stays model-free).
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.relabel: Any = None
        """``ReplayBufferSamples -> ReplayBufferSamples`` applied by :meth:`sample`, or None."""

    def sample(self, batch_size: int, env: VecNormalize | None = None) -> ReplayBufferSamples:
        samples = super().sample(batch_size, env=env)
        return samples if self.relabel is None else self.relabel(samples)

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["relabel"] = None
        return state


class DIAYN(SAC):
    """DIAYN (Eysenbach et al. 2018) as a stable-baselines3 ``SAC`` with a discriminator.

    Observations are ``[state (obs_dim), one-hot(z) (n_skills)]`` (:class:`SkillObservation`).

    How the pseudo-reward reaches SAC (the hook): the replay buffer is a
    :class:`DiaynReplayBuffer`, and this model attaches :meth:`relabel` to it. ``SAC.train``,
    unchanged, draws one batch per gradient step with ``replay_buffer.sample``; ``relabel`` then

    1. replaces the batch's rewards by r_z = log q_phi(z | s') - log p(z), p(z) = 1 / n_skills,
       computed with the *current* discriminator (z from the one-hot of s', s' the state part
       of the next observation), and
    2. while :meth:`train` runs, takes one cross-entropy step of the discriminator on the same
       batch (s' -> z),

    after which SAC does its usual critic, actor and target updates on the relabelled batch. So
    the rewards stored in the buffer (the env's) are never used for learning, and no SAC loss code
    is repeated here. Sampling outside :meth:`train` relabels too but does not update q_phi.

    The executed action includes the controlled randomisation (:class:`ActionNoise`, part of the
    env); the buffer stores the policy's action. Before ``learning_starts`` SB3 acts uniformly at
    random. See the module docstring for the departure from the paper's SAC (twin Q networks
    with target copies instead of a value network).

    Parameters
    ----------
    policy, env
        As for ``SAC``; ``env``'s observation space must end with the ``n_skills`` one-hot.
    n_skills
        Number of skills (required unless restored by ``DIAYN.load``).
    discriminator_lr
        Adam learning rate of q_phi; ``None``: the SAC ``learning_rate`` (a float).
    discriminator_net_arch
        Hidden layers of q_phi.
    **kwargs
        Passed to ``SAC``; ``replay_buffer_class`` defaults to :class:`DiaynReplayBuffer`.
    """

    def __init__(
        self,
        policy: str | type,
        env: gym.Env | Any,
        n_skills: int | None = None,
        discriminator_lr: float | None = None,
        discriminator_net_arch: Sequence[int] = DISCRIMINATOR_NET_ARCH,
        **kwargs: Any,
    ) -> None:
        buffer_class = kwargs.setdefault("replay_buffer_class", DiaynReplayBuffer)
        if buffer_class is not None and not issubclass(buffer_class, DiaynReplayBuffer):
            raise ValueError(
                f"DIAYN needs a DiaynReplayBuffer (subclass), got {buffer_class.__name__}"
            )
        self.n_skills = n_skills
        self.discriminator_lr = discriminator_lr
        self.discriminator_net_arch = tuple(discriminator_net_arch)
        self._discriminator_training = False
        self._discriminator_stats: list[tuple[float, float]] = []
        super().__init__(policy, env, **kwargs)

    # ------------------------------------------------------------------ setup and persistence
    def _setup_model(self) -> None:
        super()._setup_model()
        n_skills = self.n_skills
        if not _is_int(n_skills) or n_skills < 2:
            raise ValueError(f"DIAYN.n_skills must be an integer >= 2, got {n_skills!r}")
        space = self.observation_space
        if not isinstance(space, gym.spaces.Box) or len(space.shape) != 1:
            raise ValueError(f"DIAYN needs a 1-D Box observation space, got {space}")
        self.obs_dim = int(space.shape[0]) - n_skills
        if self.obs_dim < 1 or not (
            np.all(space.low[self.obs_dim :] == 0) and np.all(space.high[self.obs_dim :] == 1)
        ):
            raise ValueError(
                f"DIAYN: the observation space {space} does not end with a one-hot of "
                f"{n_skills} skills (SkillObservation)"
            )
        if not isinstance(self.replay_buffer, DiaynReplayBuffer):
            raise ValueError("DIAYN needs a DiaynReplayBuffer")
        lr = self.discriminator_lr
        if lr is None:
            if not isinstance(self.learning_rate, float | int):
                raise ValueError("DIAYN: give discriminator_lr when learning_rate is a schedule")
            lr = float(self.learning_rate)
        self.discriminator = Discriminator(self.obs_dim, n_skills, self.discriminator_net_arch).to(
            self.device
        )
        self.discriminator_optimizer = torch.optim.Adam(self.discriminator.parameters(), lr=lr)
        self._log_p_z = -math.log(n_skills)
        self.replay_buffer.relabel = self.relabel

    def _excluded_save_params(self) -> list[str]:
        return [
            *super()._excluded_save_params(),
            "discriminator",
            "discriminator_optimizer",
            "_discriminator_stats",
        ]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        state_dicts, variables = super()._get_torch_save_params()
        return [*state_dicts, "discriminator", "discriminator_optimizer"], variables

    def load_replay_buffer(self, *args: Any, **kwargs: Any) -> None:
        super().load_replay_buffer(*args, **kwargs)
        if not isinstance(self.replay_buffer, DiaynReplayBuffer):
            raise ValueError("DIAYN needs a DiaynReplayBuffer")
        self.replay_buffer.relabel = self.relabel

    # ------------------------------------------------------------------ DIAYN
    def split_observation(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(states (n, obs_dim), skills (n,) int64)`` of observations ``(n, obs_dim + n_skills)``."""
        if obs.ndim != 2 or obs.shape[1] != self.obs_dim + self.n_skills:
            raise ValueError(
                f"observations must have shape (n, {self.obs_dim + self.n_skills}), got "
                f"{tuple(obs.shape)}"
            )
        return obs[:, : self.obs_dim], obs[:, self.obs_dim :].argmax(dim=1)

    @torch.no_grad()
    def pseudo_reward(self, next_obs: torch.Tensor) -> torch.Tensor:
        """r_z = log q_phi(z | s') - log p(z) ``(n,)`` from the current discriminator.

        ``next_obs`` are observations ``(n, obs_dim + n_skills)``: s' is their state part, z the
        index of their one-hot.
        """
        states, skills = self.split_observation(next_obs.to(self.device, torch.float32))
        log_q = torch.log_softmax(self.discriminator(states), dim=1)
        return log_q.gather(1, skills[:, None])[:, 0] - self._log_p_z

    @torch.no_grad()
    def discriminator_accuracy(self, obs: torch.Tensor) -> float:
        """Fraction of observations whose skill the discriminator's arg-max recognises."""
        states, skills = self.split_observation(obs.to(self.device, torch.float32))
        return float((self.discriminator(states).argmax(dim=1) == skills).float().mean())

    def discriminator_step(self, next_obs: torch.Tensor) -> tuple[float, float]:
        """One Adam step of q_phi's cross-entropy on ``(s', z)``; returns (loss, accuracy)."""
        states, skills = self.split_observation(next_obs.to(self.device, torch.float32))
        logits = self.discriminator(states)
        loss = F.cross_entropy(logits, skills)
        self.discriminator_optimizer.zero_grad()
        loss.backward()
        self.discriminator_optimizer.step()
        accuracy = float((logits.detach().argmax(dim=1) == skills).float().mean())
        return float(loss.detach()), accuracy

    def relabel(self, samples: ReplayBufferSamples) -> ReplayBufferSamples:
        """The hook of :class:`DiaynReplayBuffer`: pseudo-rewards in, and q_phi trained in train()."""
        rewards = self.pseudo_reward(samples.next_observations).reshape(-1, 1)
        if self._discriminator_training:
            self._discriminator_stats.append(self.discriminator_step(samples.next_observations))
        return samples._replace(rewards=rewards.to(samples.rewards.dtype))

    def train(self, gradient_steps: int, batch_size: int = 64) -> None:
        """SAC's ``train`` with the discriminator trained on every sampled batch (see the class)."""
        start = len(self._discriminator_stats)
        self.discriminator.train(True)
        self._discriminator_training = True
        try:
            super().train(gradient_steps, batch_size)
        finally:
            self._discriminator_training = False
        new = self._discriminator_stats[start:]
        if new:
            self.logger.record("train/discriminator_loss", float(np.mean([s[0] for s in new])))
            self.logger.record("train/discriminator_accuracy", float(np.mean([s[1] for s in new])))

    def pop_discriminator_stats(self) -> tuple[float, float, int]:
        """Mean (loss, accuracy) of the discriminator steps since the last call, and their count.

        NaNs when there were none (before ``learning_starts``).
        """
        stats, self._discriminator_stats = self._discriminator_stats, []
        if not stats:
            return math.nan, math.nan, 0
        array = np.asarray(stats)
        return float(array[:, 0].mean()), float(array[:, 1].mean()), len(stats)


# ---------------------------------------------------------------------------- building blocks
def make_skill_env(config: DiaynConfig, scenario: ScenarioConfig) -> SkillObservation:
    """``SkillObservation(BinnedObservation(ActionNoise(SumoMergeEnv(scenario))))``.

    ``ActionNoise`` is enabled iff ``config.randomise``. SUMO starts at the first reset; close the
    returned env when done (one live simulation per process).
    """
    env: gym.Env = SumoMergeEnv(scenario)
    env = ActionNoise(
        env,
        accel_std_mps2=config.accel_noise_std_mps2,
        lp_half_width=config.lp_noise_half_width,
        enabled=config.randomise,
    )
    env = BinnedObservation(env, config.n_bins)
    return SkillObservation(env, config.n_skills)


def make_skill_vec_env(config: DiaynConfig, scenario: ScenarioConfig) -> gym.Env | VecEnv:
    """The training env: :func:`make_skill_env`, or ``config.n_envs`` of them in worker processes
    (libsumo runs one simulation per process)."""
    if config.n_envs == 1:
        return make_skill_env(config, scenario)
    return SubprocVecEnv([partial(make_skill_env, config, scenario) for _ in range(config.n_envs)])


def build_diayn(config: DiaynConfig, env: gym.Env | VecEnv, verbose: int = 0) -> DIAYN:
    """The DIAYN model of ``config`` on ``env`` with :func:`sac_policy_kwargs` and Xavier init."""
    model = DIAYN(
        DIAYN_POLICY,
        env,
        n_skills=config.n_skills,
        discriminator_lr=config.discriminator_learning_rate,
        learning_rate=config.learning_rate,
        buffer_size=config.buffer_size,
        learning_starts=config.learning_starts_steps,
        batch_size=config.batch_size,
        tau=config.tau,
        gamma=config.gamma,
        train_freq=(config.train_freq_steps // config.n_envs, "step"),
        gradient_steps=config.gradient_steps,
        ent_coef=config.ent_coef,
        policy_kwargs=sac_policy_kwargs(),
        seed=config.seed,
        device=DEVICE,
        verbose=verbose,
    )
    return apply_xavier_init(model)


def skill_set_from_model(
    model: DIAYN,
    config: DiaynConfig,
    scenario: ScenarioConfig,
    training: dict[str, Any] | None = None,
) -> SkillSet:
    """A :class:`SkillSet` holding copies of ``model``'s actor and discriminator.

    The actor is rebuilt with :func:`agents.skills.build_actor` (as :meth:`SkillSet.load` does)
    and loads the model's weights, so a saved and reloaded set acts identically.
    """
    env_space = model.action_space
    actor = build_actor(
        model.obs_dim,
        model.n_skills,
        env_space.low,
        env_space.high,
        list(model.actor.net_arch),
        model.actor.activation_fn.__name__,
    )
    actor.load_state_dict(model.actor.state_dict())
    discriminator = Discriminator(model.obs_dim, model.n_skills, model.discriminator_net_arch)
    discriminator.load_state_dict(model.discriminator.state_dict())
    return SkillSet(
        actor,
        n_skills=model.n_skills,
        n_bins=config.n_bins,
        obs_dim=model.obs_dim,
        action_low=env_space.low,
        action_high=env_space.high,
        discriminator=discriminator,
        metadata={
            "diayn_config": jsonable(config),
            "scenario": jsonable(scenario),
            "training": jsonable(training or {}),
        },
        seed=config.seed,
    )


class _EpisodeLog(BaseCallback):
    """Per-episode log of a DIAYN run (any number of workers), written row by row to
    ``training_log.csv``; a checkpoint every ``checkpoint_every`` episodes; stops training after
    ``max_episodes`` finished episodes (counting those before a resume).

    The episode's pseudo-reward sum is evaluated in one batch at the episode's end with the
    discriminator of that moment (one forward pass per episode instead of one per step).
    """

    def __init__(
        self,
        max_episodes: int | None,
        log: EvalLog,
        checkpoint: Callable[[int], None] | None = None,
        checkpoint_every: int = 1,
    ) -> None:
        super().__init__()
        self.max_episodes = max_episodes
        self.log = log
        self.checkpoint = checkpoint
        self.checkpoint_every = checkpoint_every
        self.episodes = log.n_rows
        """Finished episodes of the run, resumed sessions included."""
        self.session_episodes = 0
        self._next_obs: list[list[np.ndarray]] = []
        self._env_reward: list[float] = []
        self._t0 = time.perf_counter()

    def _on_training_start(self) -> None:
        n = self.training_env.num_envs
        self._next_obs = [[] for _ in range(n)]
        self._env_reward = [0.0] * n
        self._t0 = time.perf_counter()

    def _on_step(self) -> bool:
        model: DIAYN = self.model  # type: ignore[assignment]
        infos, rewards, dones = self.locals["infos"], self.locals["rewards"], self.locals["dones"]
        new_obs = self.locals["new_obs"]
        for i, (info, reward, done) in enumerate(zip(infos, rewards, dones, strict=True)):
            # SB3 puts the next episode's first observation into new_obs after a reset.
            self._next_obs[i].append(info["terminal_observation"] if done else new_obs[i])
            self._env_reward[i] += float(reward)
            if not done:
                continue
            batch = torch.as_tensor(np.asarray(self._next_obs[i], dtype=np.float32))
            loss, accuracy, _ = model.pop_discriminator_stats()
            self.log.append(
                {
                    "episode": self.episodes,
                    "total_steps": self.num_timesteps,
                    "steps": len(self._next_obs[i]),
                    "skill": int(info["skill"]),
                    "pseudo_reward_sum": float(model.pseudo_reward(batch).sum()),
                    "env_reward_sum": self._env_reward[i],
                    "merged": bool(info["merged"]),
                    "collision": bool(info["collision"]),
                    "finished": bool(info["finished"]),
                    "truncated": bool(info.get("TimeLimit.truncated", False)),
                    "discriminator_loss": loss,
                    "discriminator_accuracy": accuracy,
                    "wall_time_s": time.perf_counter() - self._t0,
                }
            )
            self.episodes += 1
            self.session_episodes += 1
            self._next_obs[i], self._env_reward[i] = [], 0.0
            if self.checkpoint is not None and self.episodes % self.checkpoint_every == 0:
                self.checkpoint(self.episodes)
        return self.max_episodes is None or self.episodes < self.max_episodes


def _write_csv(df: pd.DataFrame, path: Path) -> Path:
    return atomic_write(path, lambda tmp: df.to_csv(tmp, index=False))


def train_skills(
    config: DiaynConfig,
    scenario: ScenarioConfig,
    out_dir: Path,
    episodes: int | None = None,
    total_steps: int | None = None,
    progress_bar: bool = False,
    resume: bool = False,
) -> SkillSet:
    """Train DIAYN skills on the scenario and save them.

    Builds :func:`make_skill_env` and :func:`build_diayn`, trains, then writes into ``out_dir``:
    ``skill_set/`` (the :class:`SkillSet`, with the discriminator) and ``training_log.csv`` (one
    row per finished episode, columns :data:`TRAINING_LOG_COLUMNS`; the pseudo-reward sum there is
    evaluated with the discriminator at the episode's end, the discriminator loss/accuracy are the
    means of its updates during the episode, NaN before ``learning_starts``). The env is closed before
    returning. SB3's SAC replaces the paper's value network by twin Qs with target copies (see
    the module docstring).

    Parameters
    ----------
    config
        Hyper-parameters; ``config.episodes`` is the budget when neither ``episodes`` nor
        ``total_steps`` is given.
    scenario
        The scenario (its ``fcd_path``, if set, records the whole training run).
    out_dir
        Output directory (created).
    episodes
        Stop after this many finished episodes.
    total_steps
        Stop after this many env steps. With ``episodes`` too, whichever comes first.
    progress_bar
        SB3's progress bar (needs ``tqdm`` and ``rich``).

    Returns
    -------
    SkillSet
        The trained skills (``skill_set.path`` is where they were saved).
    """
    for name, value in (("episodes", episodes), ("total_steps", total_steps)):
        if value is not None and (not _is_int(value) or value < 1):
            raise ValueError(f"{name} must be None or an integer >= 1, got {value!r}")
    if episodes is None and total_steps is None:
        episodes = config.episodes
    budget_steps = total_steps if total_steps is not None else episodes * scenario.max_episode_steps
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    checkpoint_path = out_dir / CHECKPOINT_FILE
    log_file = EvalLog(out_dir / TRAINING_LOG_CSV, TRAINING_LOG_COLUMNS)
    run_doc = {
        "kind": "diayn",
        "config": dataclasses.asdict(config),
        "scenario": json.loads(json.dumps(scenario.to_dict())),
    }
    if not resume and (checkpoint_path.exists() or log_file.n_rows):
        raise FileExistsError(
            f"{out_dir} already holds a skill-training run ({CHECKPOINT_FILE}, {TRAINING_LOG_CSV}):"
            " pass resume=True (--resume) to continue it, or choose another output folder"
        )
    threads = torch.get_num_threads()
    torch.set_num_threads(config.torch_threads)
    env = make_skill_vec_env(config, scenario)
    start = time.perf_counter()
    try:
        if resume:
            model, state = load_checkpoint(checkpoint_path, env, model_class=DIAYN)
            saved = {k: state.get(k) for k in run_doc}
            if saved != run_doc:
                raise ValueError(
                    f"cannot resume {checkpoint_path}: it was started with other settings "
                    "(kind, DiaynConfig or scenario differ)"
                )
            # Rows logged after the checkpoint belong to a discarded model.
            log_file.truncate(int(state["episodes"]), out_dir / "training_log.discarded.csv")
            model.set_random_seed(config.seed + int(state["episodes"]))
        else:
            model = build_diayn(config, env)

        def checkpoint(done: int) -> None:
            save_checkpoint(model, checkpoint_path, {**run_doc, "episodes": done})

        log = _EpisodeLog(episodes, log_file, checkpoint, config.checkpoint_every_episodes)
        remaining = budget_steps - int(model.num_timesteps)
        if remaining > 0 and (episodes is None or log.episodes < episodes):
            model.learn(
                total_timesteps=remaining,
                callback=CallbackList([log, StepBudgetCallback(budget_steps)]),
                progress_bar=progress_bar,
                reset_num_timesteps=False,
            )
        checkpoint(log.episodes)  # the final checkpoint
        wall_time_s = time.perf_counter() - start
    finally:
        env.close()
        torch.set_num_threads(threads)
    training = {
        "episodes": log.episodes,
        "env_steps": int(model.num_timesteps),
        "gradient_steps": int(model._n_updates),
        "wall_time_s": wall_time_s,
        "budget_episodes": episodes,
        "budget_steps": total_steps,
        "resumed": bool(resume),
    }
    skill_set = skill_set_from_model(model, config, scenario, training)
    skill_set.save(out_dir / SKILL_SET_DIR)
    return skill_set


# ------------------------------------------------------------------------------- diagnostics
def _nanmean(values: list[float]) -> float:
    finite = [v for v in values if not math.isnan(v)]
    return float(np.mean(finite)) if finite else math.nan


def skill_diagnostics(
    skill_set: SkillSet,
    scenario: ScenarioConfig,
    out_dir: Path,
    episodes_per_skill: int = 3,
    seed: int = DIAGNOSTICS_SEED,
    skills: Sequence[int] | None = None,
    deterministic: bool = False,
) -> pd.DataFrame:
    """Run every skill on seeded episodes and summarise what it does.

    Roll-out e of every skill starts from ``reset(seed=seed + e)`` (the same traffic for all
    skills), without the controlled randomisation, with actions sampled from the skill (unless
    ``deterministic``) by a generator seeded from ``(seed, skill, e)``. Needs no other live
    simulation in the process (run it after training has closed its env). Writes into
    ``out_dir``: ``skills.fcd.xml`` (SUMO FCD of all roll-outs), ``skills_episodes.csv`` (one
    row per roll-out), ``skills_summary.csv`` (the returned frame) and per skill
    ``skill_<zz>_time_space.png`` (its first roll-out).

    Returns
    -------
    pandas.DataFrame
        One row per skill, columns :data:`SUMMARY_COLUMNS`: rates of merging, collision (ramp
        end included), finishing and truncation; ``mean_merge_x_m`` (``info["ego_x_m"]`` at the
        first merged step, mean over merging roll-outs); ``mean_speed_mps`` (mean over roll-outs
        of the time-mean ego speed); ``mean_steps``; ``mean_env_return``;
        ``discriminator_accuracy`` (share of visited states s' whose skill the saved
        discriminator's arg-max names; NaN without a discriminator).
    """
    if not _is_int(episodes_per_skill) or episodes_per_skill < 1:
        raise ValueError(f"episodes_per_skill must be an integer >= 1, got {episodes_per_skill!r}")
    chosen = list(range(skill_set.n_skills)) if skills is None else [int(z) for z in skills]
    for z in chosen:
        if not 0 <= z < skill_set.n_skills:
            raise ValueError(f"skills must be in 0..{skill_set.n_skills - 1}, got {z}")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    fcd_path = out_dir / SKILLS_FCD_FILE
    base = SumoMergeEnv(dataclasses.replace(scenario, fcd_path=fcd_path))
    env = skill_set.wrap_env(base)
    has_disc = skill_set.discriminator is not None
    rows: list[dict[str, Any]] = []
    sim_episode = -1  # the env numbers its episodes 0, 1, ... from its first reset (FCD "episode")
    try:
        for z in chosen:
            for e in range(episodes_per_skill):
                rng = np.random.default_rng([seed, z, e])
                obs, info = env.reset(seed=seed + e)
                sim_episode += 1
                speeds, visited = [], []
                env_return, steps, merge_x = 0.0, 0, math.nan
                while True:
                    action = skill_set.act(obs, z, deterministic=deterministic, rng=rng)
                    obs, reward, terminated, truncated, info = env.step(action)
                    env_return += reward
                    steps += 1
                    speeds.append(info["ego_speed_mps"])
                    visited.append(obs)
                    if info["merged"] and math.isnan(merge_x):
                        merge_x = info["ego_x_m"]
                    if terminated or truncated:
                        break
                accuracy = math.nan
                if has_disc:
                    probs = skill_set.skill_probabilities(np.asarray(visited))
                    accuracy = float(np.mean(probs.argmax(axis=1) == z))
                rows.append(
                    {
                        "skill": z,
                        "rollout": e,
                        "seed": seed + e,
                        "sim_episode": sim_episode,
                        "steps": steps,
                        "merged": bool(info["merged"]),
                        "merge_x_m": merge_x,
                        "collision": bool(info["collision"]),
                        "finished": bool(info["finished"]),
                        "truncated": bool(truncated),
                        "mean_speed_mps": float(np.mean(speeds)),
                        "env_return": env_return,
                        "discriminator_accuracy": accuracy,
                    }
                )
    finally:
        env.close()
    episodes_df = pd.DataFrame(rows)
    _write_csv(episodes_df, out_dir / SKILLS_EPISODES_CSV)
    summary = []
    for z, group in episodes_df.groupby("skill", sort=True):
        summary.append(
            {
                "skill": int(z),
                "episodes": len(group),
                "merge_rate": float(group["merged"].mean()),
                "mean_merge_x_m": _nanmean(group["merge_x_m"].tolist()),
                "collision_rate": float(group["collision"].mean()),
                "finish_rate": float(group["finished"].mean()),
                "truncation_rate": float(group["truncated"].mean()),
                "mean_speed_mps": float(group["mean_speed_mps"].mean()),
                "mean_steps": float(group["steps"].mean()),
                "mean_env_return": float(group["env_return"].mean()),
                "discriminator_accuracy": _nanmean(group["discriminator_accuracy"].tolist()),
            }
        )
    summary_df = pd.DataFrame(summary, columns=list(SUMMARY_COLUMNS))
    _write_csv(summary_df, out_dir / SKILLS_SUMMARY_CSV)

    fcd = sumo_merge.read_fcd(fcd_path, lane_roles=base.geometry.lane_roles)
    geometry = base.geometry
    for z in chosen:
        first = episodes_df[episodes_df["skill"] == z].iloc[0]
        sumo_merge.plot_time_space(
            fcd,
            out_dir / TIME_SPACE_PNG.format(skill=z),
            merge_start_m=geometry.merge_start_m,
            ramp_end_m=geometry.ramp_end_m,
            road_length_m=geometry.road_length_m,
            title=f"Skill {z} (seed {int(first['seed'])})",
            episode=int(first["sim_episode"]),
        )
    return summary_df
