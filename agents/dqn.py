"""The paper's DQN (IV-A) on stable-baselines3, with budgets of training time or of steps.

SB3's :class:`~stable_baselines3.DQN` does the learning (loss, target network, epsilon-greedy
acting); this module only configures it and adds two hooks for budgets measured in seconds of
training time:

* epsilon: SB3's DQN sets ``exploration_rate = exploration_schedule(progress_remaining)`` in
  ``_on_step`` after every env step, with ``progress_remaining`` updated just before by
  ``_update_current_progress_remaining``. :class:`BudgetDQN` overrides only that progress
  update: with a time budget, progress is ``1 - training_time / budget_s`` (read from a
  :class:`agents.clock.TrainingClock`) instead of ``1 - steps / total_timesteps``. SB3's own
  linear schedule then decays epsilon 1 -> 0.05 over the first 35 % of the training *time*;
  the learning-rate schedule (constant here) sees the same progress.
* learning start: SB3 compares ``num_timesteps`` with the integer ``learning_starts``. With a
  time budget :func:`build_dqn` sets it to :data:`LEARNING_NOT_STARTED`, and
  :meth:`BudgetDQN._on_step` replaces it by the current step count at the first step at which
  ``learning_starts_fraction`` of the time budget is used (so a saved model records the step at
  which learning started). SB3 checks it once per rollout of ``train_freq`` steps, so the first
  gradient step comes at most 16 steps later.

With a step budget :class:`BudgetDQN` is SB3's DQN unchanged: ``learning_starts =
int(0.1 * budget_steps)`` and ``exploration_fraction`` over ``total_timesteps = budget_steps``.
With ``schedule_steps`` set (the authors' runs) both fractions refer to that many agent steps,
whatever budget stops training.

Functions and classes
---------------------
make_flat_env
    The flat baseline's env: ``DiscreteActions(SumoMergeEnv(scenario), variant)``.
build_dqn
    A :class:`BudgetDQN` with the paper's settings (3 x 64 leaky-ReLU Q network, Xavier init).
BudgetDQN
    SB3's DQN with the time-budget hooks above; saved models load without unpickling
    (:meth:`BudgetDQN.load_for_inference`).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3 import DQN
from stable_baselines3.common.type_aliases import GymEnv

from sumo_merge import ActionVariant, DiscreteActions, ScenarioConfig, SumoMergeEnv

from .checkpoints import load_sb3_weights
from .clock import TrainingClock
from .config import DqnSettings
from .evaluation import PolicySnapshot
from .networks import GreedyQPolicy, QPolicy, apply_xavier_init, dqn_policy_kwargs

__all__ = [
    "LEARNING_NOT_STARTED",
    "BudgetDQN",
    "base_env",
    "build_dqn",
    "load_greedy_policy",
    "make_flat_env",
]

LEARNING_NOT_STARTED = 2**62
"""``learning_starts`` of a time-budget model before the learning-start time is reached."""


def base_env(
    scenario: ScenarioConfig | None, video_folder: str | os.PathLike[str] | None = None
) -> gym.Env:
    """``SumoMergeEnv(scenario)``; with ``video_folder``, rendering ``rgb_array`` frames inside
    Gymnasium's ``RecordVideo``, which writes one MP4 per episode there (every low-level step a
    frame, whatever wraps the env; needs the ``video`` extra, moviepy)."""
    if video_folder is None:
        return SumoMergeEnv(scenario)
    return gym.wrappers.RecordVideo(
        SumoMergeEnv(scenario, render_mode="rgb_array"),
        os.fspath(video_folder),
        episode_trigger=lambda episode: True,
        disable_logger=True,
    )


def make_flat_env(
    scenario: ScenarioConfig | None = None,
    variant: ActionVariant | None = None,
    video_folder: str | os.PathLike[str] | None = None,
) -> gym.Env:
    """The flat DQN baseline's env: the paper's six discrete actions on SumoMergeEnv.

    Parameters
    ----------
    scenario
        The scenario; None is ``ScenarioConfig()``.
    variant
        None (the scenario's action switches), ``"paper"`` or ``"authors"``
        (:class:`sumo_merge.DiscreteActions`).
    video_folder
        Record every episode as an MP4 there (:func:`base_env`).

    Returns
    -------
    gymnasium.Env
        ``DiscreteActions(SumoMergeEnv(scenario), variant)``; SUMO starts at its first reset.
    """
    return DiscreteActions(base_env(scenario, video_folder), variant)


class BudgetDQN(DQN):
    """SB3's DQN whose epsilon and learning start follow a budget of training time.

    Parameters
    ----------
    *args, **kwargs
        Those of :class:`stable_baselines3.DQN`.
    time_budget_s
        Seconds of training time of the whole run; None: a step budget, plain SB3 behaviour.
    learning_starts_fraction
        With a time budget: learning starts once this fraction of ``time_budget_s`` is used
        (``learning_starts`` must then be :data:`LEARNING_NOT_STARTED`).
    training_clock
        The :class:`agents.clock.TrainingClock` measuring training time; required with a time
        budget, not saved with the model (attach a restored clock after ``load``).
    """

    def __init__(
        self,
        *args: Any,
        time_budget_s: float | None = None,
        schedule_steps: int | None = None,
        learning_starts_fraction: float = 0.1,
        training_clock: TrainingClock | None = None,
        **kwargs: Any,
    ) -> None:
        super().__init__(*args, **kwargs)
        self.time_budget_s = time_budget_s
        self.schedule_steps = schedule_steps
        self.learning_starts_fraction = learning_starts_fraction
        self.training_clock = training_clock

    def _training_time_s(self) -> float:
        if self.training_clock is None:
            raise RuntimeError(
                "BudgetDQN has a time budget but no training_clock: set model.training_clock"
            )
        return self.training_clock.elapsed_s

    def _setup_learn(self, *args: Any, **kwargs: Any) -> Any:
        if self.time_budget_s is not None:
            self._training_time_s()  # fail before training, not inside it
        return super()._setup_learn(*args, **kwargs)

    def _update_current_progress_remaining(self, num_timesteps: int, total_timesteps: int) -> None:
        schedule_steps = getattr(self, "schedule_steps", None)
        if schedule_steps is not None:
            self._current_progress_remaining = max(0.0, 1.0 - num_timesteps / schedule_steps)
            return
        if self.time_budget_s is None:
            super()._update_current_progress_remaining(num_timesteps, total_timesteps)
            return
        used = self._training_time_s() / self.time_budget_s
        self._current_progress_remaining = max(0.0, 1.0 - used)

    def _on_step(self) -> None:
        if (
            self.time_budget_s is not None
            and self.learning_starts == LEARNING_NOT_STARTED
            and self._training_time_s() >= self.learning_starts_fraction * self.time_budget_s
        ):
            self.learning_starts = self.num_timesteps
        super()._on_step()

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "training_clock"]

    @classmethod
    def load_for_inference(
        cls, path: str | os.PathLike[str], env: GymEnv, config: DqnSettings
    ) -> BudgetDQN:
        """A saved model (``model.zip`` or a checkpoint) on the CPU, for acting.

        The model is built anew by :func:`build_dqn` on ``env`` with ``config`` (the run's
        settings, from its ``config.json``), and only the weights are read from the file
        (:func:`agents.checkpoints.load_sb3_weights`: nothing is unpickled). Raises
        ``ValueError`` naming the file when it is not a saved DQN of these spaces and layers.
        """
        model = build_dqn(env, config)
        load_sb3_weights(model, path, "DQN model")
        return model


def load_greedy_policy(
    path: str | os.PathLike[str], env: GymEnv, config: DqnSettings
) -> GreedyQPolicy:
    """A run's greedy policy for ``env`` from its final policy file: a :data:`agents.records.
    POLICY_FILE` (the snapshot format) or a ``model.zip`` / checkpoint (its weights, through
    :meth:`BudgetDQN.load_for_inference`). Nothing is unpickled either way. ``ValueError``
    naming the file when its network does not fit ``env``'s observations and actions."""
    path = Path(path)
    if path.suffix != ".npz":
        return GreedyQPolicy.from_model(BudgetDQN.load_for_inference(path, env, config))
    policy = PolicySnapshot.load(path).policy
    linear = [params[0] for kind, params in policy.q_net.layers if kind == "linear"]
    n_in, n_out = (linear[0].shape[0], linear[-1].shape[1]) if linear else (0, 0)
    obs_size = int(np.prod(env.observation_space.shape))
    n_actions = int(getattr(env.action_space, "n", -1))
    if (n_in, n_out) != (obs_size, n_actions):
        raise ValueError(
            f"{path}: a policy of {n_in} inputs and {n_out} actions, the env has {obs_size} "
            f"observations and {n_actions} actions: a policy of another kind or skill set?"
        )
    return policy


def build_dqn(
    env: GymEnv,
    config: DqnSettings,
    tensorboard_log: str | None = None,
    *,
    clock: TrainingClock | None = None,
    verbose: int = 0,
) -> BudgetDQN:
    """An SB3 DQN with the paper's settings, ready to ``learn``.

    Q network 3 x 64 with leaky ReLU 0.01 (:func:`agents.networks.dqn_policy_kwargs`), Xavier
    normal weights and zero biases (:func:`agents.networks.apply_xavier_init`), the
    hyper-parameters of ``config``, seeded with ``config.seed``, on the CPU.

    Parameters
    ----------
    env
        A gymnasium env with a ``Discrete`` action space (SB3 wraps it in ``Monitor`` and a
        ``DummyVecEnv``), or a VecEnv.
    config
        The settings; its budget decides how epsilon and the learning start are scheduled (see
        the module docstring). With a step budget, call ``learn(config.budget_steps)``.
    tensorboard_log
        Folder of SB3's TensorBoard logs, or None.
    clock
        The training clock of a time budget (a new :class:`agents.clock.TrainingClock` if
        None); ignored, but attached, with a step budget.
    verbose
        SB3 verbosity.

    Returns
    -------
    BudgetDQN
        The model (a ``stable_baselines3.DQN``).
    """
    if not isinstance(config, DqnSettings):
        raise TypeError(f"config must be a DqnConfig or HrlConfig, got {type(config).__name__}")
    if clock is None:  # a modelled clock's source needs bind(model, counters) before it runs
        clock = TrainingClock.for_settings(config)
    if config.schedule_steps is not None:
        learning_starts = int(config.learning_starts_fraction * config.schedule_steps)
        time_budget_s = None  # epsilon and learning start follow schedule_steps
    elif config.budget_s is not None:
        learning_starts = LEARNING_NOT_STARTED
        time_budget_s = config.budget_s
    else:
        learning_starts = int(config.learning_starts_fraction * config.budget_steps)
        time_budget_s = None
    model = BudgetDQN(
        QPolicy,
        env,
        learning_rate=config.learning_rate,
        buffer_size=config.buffer_size,
        learning_starts=learning_starts,
        batch_size=config.batch_size,
        gamma=config.gamma,
        train_freq=config.train_freq,
        gradient_steps=config.gradient_steps,
        target_update_interval=config.target_update_interval,
        exploration_fraction=config.exploration_fraction,
        exploration_initial_eps=config.exploration_initial_eps,
        exploration_final_eps=config.exploration_final_eps,
        policy_kwargs=dqn_policy_kwargs(config.net_arch, config.activation),
        tensorboard_log=tensorboard_log,
        seed=config.seed,
        device="cpu",
        verbose=verbose,
        time_budget_s=time_budget_s,
        schedule_steps=config.schedule_steps,
        learning_starts_fraction=config.learning_starts_fraction,
        training_clock=clock,
    )
    if config.weight_init == "xavier_normal":
        apply_xavier_init(model)
    return model
