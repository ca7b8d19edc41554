"""Every entry point of training: the one module that knows every learner and its env.

* :func:`train_dqn`: the flat low-level DQN baseline on the paper's six discrete actions.
* :func:`train_hrl`: the skill-based high-level DQN over a frozen skill set.
* :func:`train_skills`: DIAYN skills (SAC) for an episode or step budget.
* :func:`agent_env_fn`: the env factory of a DQN learner's config (also what evaluates it).

Output folder of the DQN learners (:func:`train_dqn`, :func:`train_hrl`)
-----------------------------------------------------------------------
``config.json`` (kind, config, scenario, seed, versions, machine), ``eval.csv``
(:data:`agents.records.EVAL_COLUMNS`), ``checkpoint.zip`` + ``checkpoint.json`` +
``checkpoint_state_<steps>.npz`` (:mod:`agents.checkpoints`), ``model.zip`` (final model; loaded
without unpickling, its weights into a model built from ``config.json``), ``policy.npz`` (the final
greedy policy in the snapshot format: what a committed run keeps), ``tb/`` (SB3's TensorBoard
logs), ``snapshots/`` (with ``evaluation="snapshots"``, the default). Every ``eval_every_s`` of
training time the greedy policy is evaluated on ``eval_episodes`` episodes (which ones:
``eval_seeds``): from a snapshot written then and evaluated after training (or by
:func:`agents.diagnostics.evaluate_snapshots` elsewhere), or inline by a worker process while
training pauses (:mod:`agents.evaluation`).

Resuming (``resume=True``) continues exactly where the last checkpoint was taken: the weights,
optimiser states, replay buffer, step counts, every random generator and the env's episode in
progress are restored (:mod:`agents.checkpoints`), so with a step budget or the modelled clock a
killed and resumed run ends with the weights and rows of one never stopped. (With a wall or CPU
clock the training time, and so the evaluation schedule and epsilon, depend on the machine's
speed in any run.) The training clock and the counters continue; rows of ``eval.csv`` (and
snapshots) made after the checkpoint describe a discarded model: the rows move to
``eval.discarded.csv``, the snapshots are deleted. A run killed before its first checkpoint
starts again from scratch. ``resume`` on a folder holding no run is an error, in every trainer.

Output folder of :func:`train_skills`
-------------------------------------
``skill_set/`` (the :class:`agents.skill_set.SkillSet`, with the discriminator), ``training_log.csv``
(one row per finished episode, :data:`agents.records.TRAINING_LOG_COLUMNS`), ``tb/`` (SB3's
TensorBoard logs with the discriminator's loss and accuracy and each skill's returns and finish
rate, ``skills/*_skill_<z>``), ``checkpoint.zip``
(+ ``checkpoint.json`` and the state file) every ``checkpoint_every_episodes`` and at the end.
"""

from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Callable, Sequence
from functools import partial
from pathlib import Path
from typing import Any

import gymnasium as gym
import pandas as pd
import torch
from stable_baselines3.common.callbacks import BaseCallback, CallbackList

from sumo_merge import ScenarioConfig, SumoMergeEnv
from sumo_merge.files import atomic_write_stream
from sumo_merge.validation import is_int

from .callbacks import (
    PeriodicCheckpoint,
    PeriodicEvaluation,
    StepBudgetCallback,
    TimeBudgetCallback,
    TrainingTimeProgressBar,
    TrainingTracker,
)
from .checkpoints import EpisodeRecorder, checkpoint_run_state, load_checkpoint, save_checkpoint
from .clock import ModelledTime, TrainingClock, TrainingCounters, training_time_fn
from .config import DiaynConfig, DqnConfig, DqnSettings, HrlConfig
from .diayn import DiaynEpisodeLog, build_diayn, make_skill_vec_env, skill_set_from_model
from .dqn import BudgetDQN, build_dqn, make_flat_env
from .evaluation import (
    DEFAULT_START_METHOD,
    PolicySnapshot,
    discard_snapshots,
    evaluate_pending_snapshots,
    make_eval_worker,
)
from .hierarchical import SkillSetLike, make_hrl_env
from .networks import GreedyQPolicy
from .records import (
    CHECKPOINT_FILE,
    CONFIG_FILE,
    EVAL_COLUMNS,
    EVAL_DISCARDED_FILE,
    EVAL_FILE,
    FILE_DIGESTS_KEY,
    MODEL_FILE,
    POLICY_FILE,
    SKILL_SET_DIR,
    SNAPSHOT_DIR,
    TENSORBOARD_DIR,
    TRAINING_LOG_COLUMNS,
    TRAINING_LOG_DISCARDED_FILE,
    TRAINING_LOG_FILE,
    CsvLog,
    check_same_settings,
    file_digests,
    machine,
    read_json,
    read_run_record,
    run_folder,
    snapshot_paths,
    versions,
    write_json,
)
from .skill_collector import CollectorVecEnv
from .skill_set import SkillSet

__all__ = [
    "DQN_RUN_FILES",
    "SKILL_RUN_FILES",
    "agent_env_fn",
    "is_finished_run",
    "train_dqn",
    "train_hrl",
    "train_skills",
]

DQN_RUN_FILES = (CHECKPOINT_FILE, EVAL_FILE, MODEL_FILE, POLICY_FILE)
"""Files whose presence means a folder holds a DQN run."""
SKILL_RUN_FILES = (CHECKPOINT_FILE, TRAINING_LOG_FILE)
"""Files whose presence means a folder holds a skill-training run."""
PROCESS_RESUME_REFUSED = (
    "{where}: a skill run with collector = 'process' cannot be resumed (its checkpoints do not "
    "hold the episode in flight in the collector process): train it again into a new folder"
)
"""The refusal of ``resume`` for a process-collector run (:func:`train_skills`)."""
UNBOUNDED_STEPS = 10**15
"""``total_timesteps`` of a time-budget ``learn()``: the budget callback stops it."""


def is_finished_run(folder: str | os.PathLike[str]) -> bool:
    """Whether ``folder`` holds a finished run: its ``model.zip``, or, for a run exported
    without its model, its ``config.json``, no checkpoint, every snapshot evaluated and an
    ``eval.csv`` whose last row reaches the budget in that record (the trainer evaluates once
    more when training stops, so the last row is the end of training; a killed run's rows stop
    short). Whether it is an experiment's run is :func:`agents.experiment.plan_fig5`'s question."""
    folder = Path(folder)
    if (folder / MODEL_FILE).is_file():
        return True
    checkpoint, rows_file = folder / CHECKPOINT_FILE, folder / EVAL_FILE
    if checkpoint.exists() or checkpoint.with_suffix(".json").exists() or not rows_file.is_file():
        return False
    budget = (read_run_record(folder) or {}).get("config", {})
    try:
        rows = pd.read_csv(rows_file)
    except (pd.errors.EmptyDataError, pd.errors.ParserError):
        return False
    if rows.empty or len(snapshot_paths(folder)) > len(rows):
        return False
    last = rows.iloc[-1]
    if budget.get("budget_s") is not None:
        return bool(last["training_time_s"] >= budget["budget_s"])
    if budget.get("budget_steps") is not None:
        return bool(last["env_steps"] >= budget["budget_steps"])
    return False


def _check_scenario(scenario: ScenarioConfig) -> None:
    """Read the scenario's SUMO files (no simulation starts): bad files fail before any folder,
    process or model is made."""
    if not isinstance(scenario, ScenarioConfig):
        raise TypeError(f"scenario must be a ScenarioConfig, got {type(scenario).__name__}")
    SumoMergeEnv(scenario).close()


# ----------------------------------------------------------------------------- DQN learners
def agent_env_fn(
    config: DqnSettings,
    scenario: ScenarioConfig,
    skill_set: SkillSetLike | None = None,
    video_folder: str | os.PathLike[str] | None = None,
) -> Callable[[], gym.Env]:
    """The (picklable) env factory of a DQN learner: flat actions for a :class:`DqnConfig`, skill
    options for an :class:`HrlConfig` (``skill_set`` overrides loading ``config.skill_set``);
    ``video_folder``: every episode recorded there as an MP4 (:func:`agents.dqn.base_env`)."""
    if isinstance(config, DqnConfig):
        return partial(make_flat_env, scenario, config.action_variant, video_folder)
    if isinstance(config, HrlConfig):
        skills = skill_set if skill_set is not None else config.skill_set
        return partial(make_hrl_env, scenario, skills, config.steps_per_skill, video_folder)
    raise TypeError(f"config must be a DqnConfig or HrlConfig, got {type(config).__name__}")


def final_policy(
    model: BudgetDQN, clock: TrainingClock, counters: TrainingCounters
) -> PolicySnapshot:
    """The run's final greedy policy as a snapshot (:data:`agents.records.POLICY_FILE`): its
    counters at the end of training; index -1 and no episodes, since it is no evaluation point."""
    return PolicySnapshot(
        -1,
        clock.elapsed_s,
        counters.env_steps,
        int(model.num_timesteps),
        counters.episodes,
        clock.wall_s,
        (),
        GreedyQPolicy.from_model(model),
    )


def _kind(config: DqnSettings) -> str:
    return "hrl" if isinstance(config, HrlConfig) else "dqn"


def _train_dqn_learner(
    config: DqnSettings,
    scenario: ScenarioConfig,
    out_dir: str | os.PathLike[str],
    env_fn: Callable[[], gym.Env],
    *,
    resume: bool,
    progress_bar: bool,
    callbacks: Sequence[BaseCallback],
    eval_start_method: str,
    evaluate_now: bool = True,
) -> Path:
    """Train a DQN on ``env_fn()`` within ``config``'s budget; the machinery of both DQN agents.

    Builds the training env (which checks the scenario's files) before it holds the run folder
    (one writer) and starts any evaluation worker with ``env_fn``, seeds SB3 (numpy, torch,
    action space, the env's first reset) with ``config.seed``, sets
    ``torch.set_num_threads(config.torch_threads)``, trains with :class:`TrainingTracker`,
    :class:`PeriodicEvaluation`, :class:`PeriodicCheckpoint` and the budget callback, then writes
    the final checkpoint and ``model.zip``.
    """
    if not isinstance(scenario, ScenarioConfig):
        raise TypeError(f"scenario must be a ScenarioConfig, got {type(scenario).__name__}")
    # Building the env reads the scenario's files and the skill set (SUMO starts at its first
    # reset): bad input fails here, before any folder, process or model is made.
    train_env = EpisodeRecorder(env_fn())
    try:
        with run_folder(out_dir, DQN_RUN_FILES, resume=resume) as out:
            model_file = _train_dqn_into(
                out,
                config,
                scenario,
                env_fn,
                train_env,
                resume=resume,
                progress_bar=progress_bar,
                callbacks=callbacks,
                eval_start_method=eval_start_method,
            )
    finally:
        train_env.close()
    if config.evaluation == "snapshots" and evaluate_now:
        evaluate_pending_snapshots(out, env_fn)
    return model_file


def _train_dqn_into(
    out: Path,
    config: DqnSettings,
    scenario: ScenarioConfig,
    env_fn: Callable[[], gym.Env],
    train_env: gym.Env,
    *,
    resume: bool,
    progress_bar: bool,
    callbacks: Sequence[BaseCallback],
    eval_start_method: str,
) -> Path:
    kind = _kind(config)
    checkpoint, model_file = out / CHECKPOINT_FILE, out / MODEL_FILE
    now: dict[str, Any] = {"kind": kind, "config": config.to_dict(), "scenario": scenario.to_dict()}
    now[FILE_DIGESTS_KEY] = file_digests(now)  # in the record and every checkpoint
    if resume and checkpoint.with_suffix(".json").is_file():  # fail fast, before any process
        saved_state = read_json(checkpoint.with_suffix(".json"))
        check_same_settings(out, saved_state, now)
        if saved_state.get("run", {}).get("complete") and model_file.is_file():
            return model_file  # the JSON is written after the zip: the run is complete
    if resume and not checkpoint.is_file() and is_finished_run(out):  # an exported run
        raise FileExistsError(
            f"{out} holds a finished run without its checkpoint: nothing to resume "
            "(remove the folder to train it again)"
        )
    torch.set_num_threads(config.torch_threads)
    log = CsvLog(out / EVAL_FILE, EVAL_COLUMNS)
    snapshots = config.evaluation == "snapshots"
    eval_env = None
    try:
        if not snapshots:
            eval_env = make_eval_worker(
                env_fn, start_method=eval_start_method, torch_threads=config.torch_threads
            )
        resumed = checkpoint.is_file()
        time_fn = training_time_fn(config)
        if resumed:
            model, state, _ = load_checkpoint(
                checkpoint,
                partial(build_dqn, train_env, config, str(out / TENSORBOARD_DIR)),
                time_fn=time_fn,
                wall_fn=time.perf_counter,
            )
            check_same_settings(out, state, now)
            run = state["run"]
            clock = model.training_clock
            session = int(run["session"]) + 1
            counters = TrainingCounters(int(run["env_steps"]), int(run["episodes"]))
            eval_index = int(run["eval_next_index"])
            checkpoint_index = int(run["checkpoint_next_index"])
            if snapshots:  # snapshots (and their rows) taken after the checkpoint are discarded
                kept = discard_snapshots(out, eval_index)
                log.truncate(kept, out / EVAL_DISCARDED_FILE)
            else:
                log.truncate(int(run["eval_rows"]), out / EVAL_DISCARDED_FILE)
            if run.get("complete"):
                if not model_file.is_file():
                    atomic_write_stream(model_file, model.save)
                if not (out / POLICY_FILE).is_file():
                    final_policy(model, clock, counters).save(out / POLICY_FILE)
                return model_file
        else:
            log.truncate(0, out / EVAL_DISCARDED_FILE)  # rows of a run killed before a checkpoint
            discard_snapshots(out, 0)
            clock = TrainingClock(time_fn, wall_fn=time.perf_counter)
            session, counters, eval_index, checkpoint_index = 0, TrainingCounters(), 0, 1
            model = build_dqn(
                train_env, config, tensorboard_log=str(out / TENSORBOARD_DIR), clock=clock
            )
            record = {
                **now,
                "seed": config.seed,
                "eval_start_method": eval_start_method,
                "versions": versions(),
                "machine": machine(),
            }
            write_json(out / CONFIG_FILE, record)

        if isinstance(time_fn, ModelledTime):  # the counts it reads exist from here on
            time_fn.bind(model, counters)
        evaluation = PeriodicEvaluation(
            eval_env,
            clock,
            log,
            config.eval_every_s,
            config.eval_episodes,
            config.eval_seed,
            counters,
            next_index=eval_index,
            seeds=config.eval_seeds,
            run_seed=config.seed,
            snapshot_dir=out / SNAPSHOT_DIR if snapshots else None,
        )

        def save(complete: bool, exact: bool = True) -> dict[str, Any]:
            run_state = {
                "session": session,
                "env_steps": counters.env_steps,
                "episodes": counters.episodes,
                "eval_next_index": evaluation.next_index,
                "eval_rows": None if snapshots else log.n_rows,
                "checkpoint_next_index": checkpointer.next_index,
                "complete": complete,
            }
            return save_checkpoint(
                model, checkpoint, {**now, "seed": config.seed, "run": run_state}, exact=exact
            )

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
            save(complete, exact=False)  # after learn(): the last counted step is not stored
            atomic_write_stream(model_file, model.save)
            final_policy(model, clock, counters).save(out / POLICY_FILE)
        return model_file
    finally:
        if eval_env is not None:
            with contextlib.suppress(Exception):
                eval_env.close()


def train_dqn(
    config: DqnConfig,
    scenario: ScenarioConfig,
    out_dir: str | os.PathLike[str],
    resume: bool = False,
    progress_bar: bool = False,
    *,
    callbacks: Sequence[BaseCallback] = (),
    eval_start_method: str = DEFAULT_START_METHOD,
    evaluate_now: bool = True,
) -> Path:
    """Train the flat low-level DQN baseline on ``DiscreteActions(SumoMergeEnv(scenario))``.

    Parameters
    ----------
    config
        The DQN settings and budget (``config.action_variant`` picks the discrete actions).
    scenario
        The scenario of training and evaluation.
    out_dir
        Output folder (see the module docstring); a fresh run needs one without a run.
    resume
        Continue the run in ``out_dir`` (an error if it holds none).
    progress_bar
        Show a progress bar.
    callbacks
        Extra SB3 callbacks, called after the built-in ones.
    eval_start_method
        Start method of the evaluation worker process.
    evaluate_now
        With snapshot evaluation: evaluate the snapshots before returning (False leaves them to
        :func:`evaluate_snapshots`, e.g. in another process while the next run trains).

    Returns
    -------
    pathlib.Path
        The final model, ``out_dir / "model.zip"``.
    """
    if not isinstance(config, DqnConfig):
        raise TypeError(f"train_dqn needs a DqnConfig, got {type(config).__name__}")
    return _train_dqn_learner(
        config,
        scenario,
        out_dir,
        agent_env_fn(config, scenario),
        resume=resume,
        progress_bar=progress_bar,
        callbacks=callbacks,
        eval_start_method=eval_start_method,
        evaluate_now=evaluate_now,
    )


def train_hrl(
    config: HrlConfig,
    scenario: ScenarioConfig,
    out_dir: str | os.PathLike[str],
    resume: bool = False,
    progress_bar: bool = False,
    *,
    skill_set: SkillSetLike | None = None,
    callbacks: Sequence[BaseCallback] = (),
    eval_start_method: str = DEFAULT_START_METHOD,
    evaluate_now: bool = True,
) -> Path:
    """Train the high-level DQN over ``config.skill_set``'s skills (the machinery of train_dqn).

    Budget, epsilon, learning start, target updates and training frequency count high-level
    decisions (SB3 steps); ``eval.csv``'s ``env_steps`` counts low-level steps. The parameters are
    those of :func:`train_dqn`, plus ``skill_set``: a skill-set object to use instead of loading
    ``config.skill_set`` (it must be picklable: the evaluation worker gets a copy);
    ``config.skill_set`` is still recorded.
    """
    if not isinstance(config, HrlConfig):
        raise TypeError(f"train_hrl needs an HrlConfig, got {type(config).__name__}")
    if skill_set is None:
        SkillSet.check_folder(config.skill_set, what="HrlConfig.skill_set")
    return _train_dqn_learner(
        config,
        scenario,
        out_dir,
        agent_env_fn(config, scenario, skill_set),
        resume=resume,
        progress_bar=progress_bar,
        callbacks=callbacks,
        eval_start_method=eval_start_method,
        evaluate_now=evaluate_now,
    )


# ------------------------------------------------------------------------------ skills agent
def train_skills(
    config: DiaynConfig,
    scenario: ScenarioConfig,
    out_dir: str | os.PathLike[str],
    episodes: int | None = None,
    total_steps: int | None = None,
    progress_bar: bool = False,
    resume: bool = False,
) -> SkillSet:
    """Train DIAYN skills on the scenario and save them (see the module docstring's folder).

    The pseudo-reward sum in ``training_log.csv`` is evaluated with the discriminator at the
    episode's end; the discriminator loss/accuracy are the means of its updates during the
    episode (NaN before ``learning_starts``). The env is closed before returning.

    Parameters
    ----------
    config
        Hyper-parameters; ``config.episodes`` is the budget when neither ``episodes`` nor
        ``total_steps`` is given.
    scenario
        The scenario (its ``fcd_path``, if set, records the whole training run).
    out_dir
        Output folder; a fresh run needs one without a run.
    episodes
        Stop after this many finished episodes.
    total_steps
        Stop after this many env steps. With ``episodes`` too, whichever comes first.
    progress_bar
        SB3's progress bar (needs ``tqdm`` and ``rich``).
    resume
        Continue the run in ``out_dir`` from its last checkpoint (an error if it holds no run;
        a run killed before its first checkpoint starts again). A run with ``config.collector``
        "process" is refused (``ValueError``): its checkpoints do not hold the collector's
        episode in flight (:mod:`agents.skill_collector`).

    Returns
    -------
    SkillSet
        The trained skills (``skill_set.path`` is where they were saved).
    """
    for name, value in (("episodes", episodes), ("total_steps", total_steps)):
        if value is not None and (not is_int(value) or value < 1):
            raise ValueError(f"{name} = {value!r}: expected None or an integer >= 1")
    if resume and config.collector == "process":
        raise ValueError(PROCESS_RESUME_REFUSED.format(where=out_dir))
    if episodes is None and total_steps is None:
        episodes = config.episodes
    budget_steps = total_steps if total_steps is not None else episodes * scenario.max_episode_steps
    _check_scenario(scenario)
    with run_folder(out_dir, SKILL_RUN_FILES, resume=resume) as out:
        return _train_skills_into(
            out, config, scenario, episodes, total_steps, budget_steps, progress_bar, resume
        )


def _train_skills_into(
    out: Path,
    config: DiaynConfig,
    scenario: ScenarioConfig,
    episodes: int | None,
    total_steps: int | None,
    budget_steps: int,
    progress_bar: bool,
    resume: bool,
) -> SkillSet:
    checkpoint_path = out / CHECKPOINT_FILE
    log_file = CsvLog(out / TRAINING_LOG_FILE, TRAINING_LOG_COLUMNS)
    run_doc: dict[str, Any] = {
        "kind": "diayn",
        "config": config.to_dict(),
        "scenario": scenario.to_dict(),
    }
    run_doc[FILE_DIGESTS_KEY] = file_digests(run_doc)
    tensorboard = str(out / TENSORBOARD_DIR)
    threads = torch.get_num_threads()
    torch.set_num_threads(config.torch_threads)
    env = make_skill_vec_env(config, scenario)
    start = time.perf_counter()
    try:
        restored = None
        if checkpoint_path.is_file():  # only with resume (run_folder)
            state = checkpoint_run_state(checkpoint_path)
            # Fields added since the checkpoint was written take their defaults.
            saved = {**state, "config": DiaynConfig.from_dict(state.get("config", {})).to_dict()}
            if saved["config"]["collector"] == "process":
                raise ValueError(PROCESS_RESUME_REFUSED.format(where=out))
            check_same_settings(out, saved, run_doc)
            model, state, restored = load_checkpoint(
                checkpoint_path, partial(build_diayn, config, env, tensorboard_log=tensorboard)
            )
            # Rows logged after the checkpoint belong to a discarded model.
            log_file.truncate(int(state["episodes"]), out / TRAINING_LOG_DISCARDED_FILE)
        else:
            log_file.truncate(0, out / TRAINING_LOG_DISCARDED_FILE)
            model = build_diayn(config, env, tensorboard_log=tensorboard)

        def checkpoint(done: int, exact: bool = True) -> None:
            state = {**run_doc, "episodes": done}
            exact = exact and config.collector == "inline"  # a collector's episode is not in it
            save_checkpoint(model, checkpoint_path, state, extra=log.state(), exact=exact)

        log = DiaynEpisodeLog(episodes, log_file, checkpoint, config.checkpoint_every_episodes)
        if restored is not None:
            log.restore(*restored)
        remaining = budget_steps - int(model.num_timesteps)
        if remaining > 0 and (episodes is None or log.episodes < episodes):
            model.learn(
                total_timesteps=remaining,
                callback=CallbackList([log, StepBudgetCallback(budget_steps)]),
                progress_bar=progress_bar,
                reset_num_timesteps=False,
                tb_log_name="DIAYN",
            )
        checkpoint(log.episodes, exact=False)  # the final one: the last counted step is not stored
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
    if isinstance(env, CollectorVecEnv):
        training["collector"] = config.collector
        training["collector_blocks"] = env.blocks_received
        training["max_actor_staleness_updates"] = env.max_staleness_updates
    skill_set = skill_set_from_model(model, config, scenario, training)
    skill_set.save(out / SKILL_SET_DIR)
    return skill_set
