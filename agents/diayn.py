"""DIAYN skill discovery on stable-baselines3's SAC (paper II-B, IV-A, IV-B).

The skills agent learns pi_theta(a | s, z) for z ~ U{0..n_skills-1} with the pseudo-reward
r_z = log q_phi(z | s') - log p(z) (paper II-B), q_phi a discriminator
trained concurrently to recognise the skill from the state. The environment stack is
``SkillObservation(BinnedObservation(ActionNoise(SumoMergeEnv)))``: the policy sees the binned
observation (12 entries) followed by one-hot(z); the env's own reward is ignored for training
(it is still logged).

Classes
-------
DiaynReplayBuffer
    SB3 replay buffer whose ``sample()`` hands out pseudo-rewards instead of the stored rewards.
DIAYN
    ``SAC`` subclass that owns the discriminator and trains it on every sampled batch.
DiaynEpisodeLog
    The per-episode training log (and checkpoints, and the episode budget) as an SB3 callback.

Functions
---------
make_skill_env, make_skill_vec_env, build_diayn, skill_set_from_model
    The building blocks of :func:`agents.train.train_skills`.

Departure from the paper
------------------------
The paper's SAC (Haarnoja et al. 2018) has a separate state-value network V_psi with a target
copy. SB3's SAC is the later variant without V: twin Q networks, each with a Polyak-averaged
target copy (tau), and the soft value is computed from the target Qs and the policy's entropy.
Both have 2 x 64 leaky-ReLU layers and Xavier normal init as in the paper. The entropy
coefficient is fixed (0.1, the authors' code), not learned.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from functools import partial
from typing import Any

import gymnasium as gym
import numpy as np
import torch
import torch.nn.functional as F
from stable_baselines3 import SAC
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.type_aliases import ReplayBufferSamples, RolloutReturn, TrainFreq
from stable_baselines3.common.vec_env import SubprocVecEnv, VecEnv, VecNormalize

from sumo_merge import BinnedObservation, ScenarioConfig, SumoMergeEnv
from sumo_merge.validation import is_int

from .checkpoints import EpisodeRecorder
from .config import DISCRIMINATOR_INPUTS, DiaynConfig
from .fused_sac import FusedDiaynStep, fused_step_unsupported
from .networks import (
    DISCRIMINATOR_NET_ARCH,
    DQN_ACTIVATIONS,
    Discriminator,
    LeakyReLU001,
    NumpySkillActor,
    SkillPolicy,
    apply_he_init,
    apply_xavier_init,
    build_actor,
    sac_policy_kwargs,
)
from .records import CsvLog, jsonable
from .skill_collector import CollectorVecEnv
from .skill_set import SkillSet
from .skills import ActionNoise, SkillObservation

__all__ = [
    "DIAYN",
    "DIAYN_POLICY",
    "FUSED_UPDATE",
    "DiaynEpisodeLog",
    "DiaynReplayBuffer",
    "build_diayn",
    "make_skill_env",
    "make_skill_vec_env",
    "skill_set_from_model",
]

DIAYN_POLICY = SkillPolicy
"""SB3 policy of the skills agent (SAC's MLP actor and twin critics)."""
DEVICE = "cpu"
"""Networks this small run fastest on the CPU."""
FUSED_UPDATE = True
"""Whether :func:`build_diayn`'s models (and so :func:`agents.train.train_skills`) train with
the fused step (:class:`agents.fused_sac.FusedDiaynStep`); False: through SB3's ``SAC.train``
with the relabel hook, the reference the fused step is tested against (a benchmark sets it to
time both paths)."""


# ------------------------------------------------------------------------------- the SAC hook
class DiaynReplayBuffer(ReplayBuffer):
    """Replay buffer whose samples carry DIAYN pseudo-rewards.

    It stores transitions as SB3's ``ReplayBuffer`` does (with the env's reward). When a
    ``relabel`` function is attached (:class:`DIAYN` attaches its own), ``sample()`` passes the
    batch through it before returning, so ``SAC.train`` consumes the relabelled batch unchanged.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.relabel: Any = None
        """``ReplayBufferSamples -> ReplayBufferSamples`` applied by :meth:`sample`, or None."""

    def sample(self, batch_size: int, env: VecNormalize | None = None) -> ReplayBufferSamples:
        samples = super().sample(batch_size, env=env)
        return samples if self.relabel is None else self.relabel(samples)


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
    the rewards stored in the buffer (the env's) are never used for learning. Sampling outside
    :meth:`train` relabels too but does not update q_phi.

    With ``fused_update`` (the default) :meth:`train` runs the same steps as one fused
    computation per batch instead (:class:`agents.fused_sac.FusedDiaynStep`: the same batches,
    random draws, losses and parameter updates to float rounding, tested against this hook
    path); it falls back to the hook path for settings the fused step does not cover (for
    example a non-fused Adam or a replaced ``relabel`` hook).

    On a :class:`agents.skill_collector.CollectorVecEnv` (``DiaynConfig.collector = "process"``)
    the transitions come from a collector process acting with a numpy copy of the actor one
    training phase old: :meth:`collect_rollouts` hands the collector the actor and receives the
    next block, :meth:`_sample_action` returns the actions it took; SB3's loop is otherwise the
    same (see that module).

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
    discriminator_fused_adam
        q_phi's Adam with torch's fused kernel (see :attr:`DiaynConfig.fused_adam`).
    fused_update
        Train with :class:`agents.fused_sac.FusedDiaynStep` (the same losses and updates as the
        hook path through ``SAC.train``, in fewer operations) wherever it applies
        (:func:`agents.fused_sac.fused_step_unsupported`); False: always ``SAC.train``.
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
        discriminator_fused_adam: bool = False,
        discriminator_activation: str = LeakyReLU001.__name__,
        discriminator_input: str = "next_state",
        random_warmup: bool = True,
        store_executed_action: bool = False,
        fused_update: bool = True,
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
        self.discriminator_fused_adam = bool(discriminator_fused_adam)
        self.discriminator_activation = discriminator_activation
        if discriminator_input not in DISCRIMINATOR_INPUTS:
            raise ValueError(
                f"DIAYN.discriminator_input = {discriminator_input!r}: expected one of "
                f"{list(DISCRIMINATOR_INPUTS)}"
            )
        self.discriminator_input = discriminator_input
        self.random_warmup = bool(random_warmup)
        self.store_executed_action = bool(store_executed_action)
        self.fused_update = bool(fused_update)
        self._fused_step: FusedDiaynStep | None = None
        self._discriminator_training = False
        self._discriminator_stats: list[tuple[float, float]] = []
        self._acting_actor: NumpySkillActor | None = None
        self._action_rng = np.random.default_rng(kwargs.get("seed"))
        super().__init__(policy, env, **kwargs)

    # ------------------------------------------------------------------ setup and persistence
    def _setup_model(self) -> None:
        super()._setup_model()
        n_skills = self.n_skills
        if not is_int(n_skills) or n_skills < 2:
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
        self.discriminator = Discriminator(
            self.obs_dim,
            n_skills,
            self.discriminator_net_arch,
            self.discriminator_activation,
        ).to(self.device)
        self.discriminator_optimizer = torch.optim.Adam(
            self.discriminator.parameters(),
            lr=lr,
            fused=getattr(self, "discriminator_fused_adam", False) or None,
        )
        self._log_p_z = -math.log(n_skills)
        self.replay_buffer.relabel = self.relabel

    def _excluded_save_params(self) -> list[str]:
        return [
            *super()._excluded_save_params(),
            "discriminator",
            "discriminator_optimizer",
            "_discriminator_stats",
            "_acting_actor",
            "_action_rng",
            "_fused_step",
        ]

    def set_random_seed(self, seed: int | None = None) -> None:
        """SB3's seeding, plus the generator of the actions sampled during collection."""
        super().set_random_seed(seed)
        self._action_rng = np.random.default_rng(seed)

    # ------------------------------------------------------------------ collection
    def _setup_learn(self, *args: Any, **kwargs: Any) -> Any:
        self._acting_actor = None  # weights may have been loaded since the last copy
        return super()._setup_learn(*args, **kwargs)

    def collect_rollouts(
        self, env: VecEnv, callback: Any, train_freq: TrainFreq, *args: Any, **kwargs: Any
    ) -> RolloutReturn:
        """SB3's rollout; from a :class:`CollectorVecEnv`, after the lock-step exchange (this
        actor out for the block after next, the next block in)."""
        if isinstance(env, CollectorVecEnv):
            env.exchange(self.actor, self._n_updates, train_freq.frequency, self.gradient_steps)
        return super().collect_rollouts(env, callback, train_freq, *args, **kwargs)

    def _sample_action(
        self, learning_starts: int, action_noise: Any = None, n_envs: int = 1
    ) -> tuple[np.ndarray, np.ndarray]:
        """SB3's action sampling, with the policy's sample drawn by a numpy copy of the actor.

        After ``learning_starts`` SB3 samples a ~ pi(. | s, z) through ``predict`` (a torch
        forward per env step); here the same distribution, tanh(mu + sigma eps) with eps from
        this model's own seeded generator, comes from :class:`agents.networks.NumpySkillActor`,
        re-copied after every training phase (the actor changes only there). The returned pair
        (executed action, buffer action) is built exactly as SB3 builds it.
        """
        if isinstance(self.env, CollectorVecEnv):  # the collector acted already
            return self.env.next_actions()
        warming_up = self.random_warmup and self.num_timesteps < learning_starts
        if warming_up or action_noise is not None:
            return super()._sample_action(learning_starts, action_noise, n_envs)
        if self._acting_actor is None:
            self._acting_actor = NumpySkillActor.from_actor(self.actor)
        obs = np.asarray(self._last_obs, dtype=np.float32).reshape(n_envs, -1)
        eps = self._action_rng.standard_normal((n_envs, self.action_space.shape[0]))
        squashed = self._acting_actor.squashed(obs, eps.astype(np.float32))
        low, high = self.action_space.low, self.action_space.high
        unscaled = np.clip(self.policy.unscale_action(squashed), low, high)  # as predict() does
        buffer_action = self.policy.scale_action(unscaled)
        return self.policy.unscale_action(buffer_action), buffer_action

    def _store_transition(
        self,
        replay_buffer: ReplayBuffer,
        buffer_action: np.ndarray,
        new_obs: Any,
        reward: np.ndarray,
        dones: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        """SB3's storage; with ``store_executed_action`` the stored action is the one the env
        executed (``info["executed_action"]`` of :class:`agents.skills.ActionNoise`, the noisy
        action), scaled to the policy's [-1, 1] box like SB3's own (it may leave the box when
        the noise is unclipped)."""
        if self.store_executed_action:
            executed = np.stack([np.asarray(info["executed_action"]) for info in infos])
            buffer_action = self.policy.scale_action(executed.astype(np.float32))
        super()._store_transition(replay_buffer, buffer_action, new_obs, reward, dones, infos)

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        state_dicts, variables = super()._get_torch_save_params()
        return [*state_dicts, "discriminator", "discriminator_optimizer"], variables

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
        """The hook of :class:`DiaynReplayBuffer`: pseudo-rewards in, and q_phi trained in train()
        on s' (or on s with ``discriminator_input="state"``, as the authors' code does)."""
        rewards = self.pseudo_reward(samples.next_observations).reshape(-1, 1)
        if self._discriminator_training:
            states = (
                samples.observations
                if self.discriminator_input == "state"
                else samples.next_observations
            )
            self._discriminator_stats.append(self.discriminator_step(states))
        return samples._replace(rewards=rewards.to(samples.rewards.dtype))

    def train(self, gradient_steps: int, batch_size: int = 64) -> None:
        """SAC's ``train`` with the discriminator trained on every sampled batch (see the class):
        fused when ``fused_update`` and the settings allow it, else through ``SAC.train``."""
        start = len(self._discriminator_stats)
        if not self.discriminator.training:
            self.discriminator.train(True)
        try:
            fused_step = self._fused_step_for_training()
            if fused_step is not None:
                self._train_fused(fused_step, gradient_steps, batch_size)
            else:
                self._discriminator_training = True
                super().train(gradient_steps, batch_size)
        finally:
            self._discriminator_training = False
            self._acting_actor = None  # the actor changed: copy it again before acting
        new = self._discriminator_stats[start:]
        if new:
            self.logger.record("train/discriminator_loss", sum(s[0] for s in new) / len(new))
            self.logger.record("train/discriminator_accuracy", sum(s[1] for s in new) / len(new))

    def _fused_step_for_training(self) -> FusedDiaynStep | None:
        """The fused step if ``fused_update``, the relabel hook is this model's own (checked on
        every call: a replaced hook gets ``SAC.train``) and the settings allow it (checked until
        the step is built, at the first training phase that can use it)."""
        if not self.fused_update or self.replay_buffer.relabel != self.relabel:
            return None
        if self._fused_step is None and fused_step_unsupported(self) is None:
            self._fused_step = FusedDiaynStep(self)
        return self._fused_step

    def _train_fused(
        self, fused_step: FusedDiaynStep, gradient_steps: int, batch_size: int
    ) -> None:
        """``SAC.train``'s bookkeeping (training mode, learning rates, update count, logged
        losses) around :meth:`FusedDiaynStep.run`."""
        self.policy.set_training_mode(True)
        self._update_learning_rate([self.actor.optimizer, self.critic.optimizer])
        stats = fused_step.run(gradient_steps, batch_size)
        self._discriminator_stats.extend(stats["discriminator"])
        self._n_updates += gradient_steps
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/ent_coef", float(self.ent_coef_tensor))
        actor_losses, critic_losses = stats["actor_loss"], stats["critic_loss"]
        self.logger.record("train/actor_loss", sum(actor_losses) / len(actor_losses))
        self.logger.record("train/critic_loss", sum(critic_losses) / len(critic_losses))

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
        accel_half_width_mps2=config.accel_noise_half_width_mps2,
        clip=config.clip_noisy_action,
    )
    if config.n_bins is not None:
        env = BinnedObservation(env, config.n_bins)
    return SkillObservation(env, config.n_skills)


def make_recorded_skill_env(config: DiaynConfig, scenario: ScenarioConfig) -> EpisodeRecorder:
    """:func:`make_skill_env` in an :class:`agents.checkpoints.EpisodeRecorder` (what a
    checkpoint needs to rebuild the episode in progress)."""
    return EpisodeRecorder(make_skill_env(config, scenario))


def make_skill_vec_env(config: DiaynConfig, scenario: ScenarioConfig) -> gym.Env | VecEnv:
    """The training env: :func:`make_recorded_skill_env`, or ``config.n_envs`` of them in worker
    processes (libsumo runs one simulation per process), or with ``config.collector`` "process"
    a :class:`CollectorVecEnv` whose collector process runs :func:`make_skill_env`."""
    if config.collector == "process":
        probe = make_skill_env(config, scenario)  # the spaces; SUMO is not started
        try:
            spaces = probe.observation_space, probe.action_space
        finally:
            probe.close()
        return CollectorVecEnv(
            partial(make_skill_env, config, scenario),
            *spaces,
            seed=config.seed,
            learning_starts=config.learning_starts_steps,
            random_warmup=config.random_warmup,
            lead_blocks=config.collector_lead_blocks,
        )
    if config.n_envs == 1:
        return make_recorded_skill_env(config, scenario)
    return SubprocVecEnv(
        [partial(make_recorded_skill_env, config, scenario) for _ in range(config.n_envs)]
    )


def build_diayn(
    config: DiaynConfig,
    env: gym.Env | VecEnv,
    verbose: int = 0,
    tensorboard_log: str | None = None,
) -> DIAYN:
    """The DIAYN model of ``config`` on ``env`` with :func:`sac_policy_kwargs` and the config's
    initialisation (Xavier normal, or the authors' He normal); SB3's TensorBoard logs go to
    ``tensorboard_log`` (None: none); the update is fused as :data:`FUSED_UPDATE` says."""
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
        train_freq=(config.train_freq // config.n_envs, "step"),
        gradient_steps=config.gradient_steps,
        ent_coef=config.ent_coef,
        policy_kwargs=sac_policy_kwargs(config.fused_adam, config.activation),
        discriminator_fused_adam=config.fused_adam,
        discriminator_activation=DQN_ACTIVATIONS[config.activation].__name__,
        discriminator_input=config.discriminator_input,
        random_warmup=config.random_warmup,
        store_executed_action=config.store_executed_action,
        fused_update=FUSED_UPDATE,
        seed=config.seed,
        device=DEVICE,
        verbose=verbose,
        tensorboard_log=tensorboard_log,
    )
    return apply_he_init(model) if config.weight_init == "he_normal" else apply_xavier_init(model)


def skill_set_from_model(
    model: DIAYN,
    config: DiaynConfig,
    scenario: ScenarioConfig,
    training: dict[str, Any] | None = None,
) -> SkillSet:
    """A :class:`SkillSet` holding copies of ``model``'s actor and discriminator.

    The actor is rebuilt with :func:`agents.networks.build_actor` (as :meth:`SkillSet.load` does)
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
    discriminator = Discriminator(
        model.obs_dim, model.n_skills, model.discriminator_net_arch, model.discriminator_activation
    )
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


class DiaynEpisodeLog(BaseCallback):
    """Per-episode log of a DIAYN run (any number of workers), written row by row to
    ``training_log.csv``; a checkpoint every ``checkpoint_every`` episodes; stops training after
    ``max_episodes`` finished episodes (counting those before a resume).

    The episode's pseudo-reward sum is evaluated in one batch at the episode's end with the
    discriminator of that moment (one forward pass per episode instead of one per step). A
    checkpoint that falls due at an episode's end is written at the next rollout's start (where
    nothing is in flight, :mod:`agents.checkpoints`); the episodes in progress then are part of
    it (:meth:`state`, :meth:`restore`).
    """

    def __init__(
        self,
        max_episodes: int | None,
        log: CsvLog,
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
        self._restored: tuple[dict[str, Any], dict[str, np.ndarray]] | None = None
        self._checkpoint_due = False
        self._t0 = time.perf_counter()

    def state(self) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        """The episodes in progress and the discriminator's statistics since the last episode's
        end, as ``(json, arrays)`` for :func:`agents.checkpoints.save_checkpoint`'s ``extra``."""
        model: DIAYN = self.model  # type: ignore[assignment]
        width = model.obs_dim + model.n_skills
        arrays = {
            f"next_obs_{i}": np.asarray(obs, dtype=np.float32).reshape(len(obs), width)
            for i, obs in enumerate(self._next_obs)
        }
        meta = {
            "env_reward": list(self._env_reward),
            "discriminator_stats": [list(s) for s in model._discriminator_stats],
        }
        return meta, arrays

    def restore(self, meta: dict[str, Any], arrays: dict[str, np.ndarray]) -> None:
        """Continue from :meth:`state` (applied when training starts)."""
        self._restored = (meta, arrays)

    def _on_training_start(self) -> None:
        n = self.training_env.num_envs
        self._next_obs = [[] for _ in range(n)]
        self._env_reward = [0.0] * n
        if self._restored is not None:
            meta, arrays = self._restored
            self._restored = None
            if len(meta["env_reward"]) != n:
                raise ValueError(
                    f"a checkpoint of {len(meta['env_reward'])} envs, this run has {n}"
                )
            self._next_obs = [list(arrays[f"next_obs_{i}"]) for i in range(n)]
            self._env_reward = [float(r) for r in meta["env_reward"]]
            model: DIAYN = self.model  # type: ignore[assignment]
            model._discriminator_stats = [
                (float(a), float(b)) for a, b in meta["discriminator_stats"]
            ]
        self._t0 = time.perf_counter()

    def _on_training_end(self) -> None:
        self.logger.dump(self.num_timesteps)  # SB3 dumps every few episodes: the rest, now

    def _on_rollout_start(self) -> None:
        if self._checkpoint_due and self.checkpoint is not None:
            self._checkpoint_due = False
            self.checkpoint(self.episodes)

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
            pseudo_reward_sum = float(model.pseudo_reward(batch).sum())
            skill = int(info["skill"])
            # TensorBoard (SB3's logger, dumped every few episodes): each skill's own curves.
            self.logger.record_mean(f"skills/env_return_skill_{skill:02d}", self._env_reward[i])
            self.logger.record_mean(f"skills/pseudo_return_skill_{skill:02d}", pseudo_reward_sum)
            self.logger.record_mean(f"skills/finished_skill_{skill:02d}", float(info["finished"]))
            self.log.append(
                {
                    "episode": self.episodes,
                    "total_steps": self.num_timesteps,
                    "steps": len(self._next_obs[i]),
                    "skill": skill,
                    "pseudo_reward_sum": pseudo_reward_sum,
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
            if self.episodes % self.checkpoint_every == 0:
                self._checkpoint_due = True
        return self.max_episodes is None or self.episodes < self.max_episodes
