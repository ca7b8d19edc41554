"""The paper's Fig. 5 experiment (IV-C): the flat DQN and the skill-based HRL over seeds.

:func:`run_fig5` trains every (seed, agent) run of a :class:`agents.config.Fig5Config`, has their
policy snapshots evaluated, then writes the summary tables and the figure
(:mod:`agents.curves`).

Output folder of :func:`run_fig5`
---------------------------------
``fig5_config.json`` (the :class:`Fig5Config` and the scenario), ``<agent>/seed_<k>/`` (one
training run each, the folder of :func:`agents.train.train_dqn` /
:func:`agents.train.train_hrl`: ``config.json``, ``eval.csv``, ``snapshots/``, ``model.zip``,
...), ``fig5_summary.csv``, ``fig5_summary_env_steps.csv``, ``fig5_milestones.csv``,
``fig5_runs.csv`` and ``fig5.png``. With driver profiles: those files of each profile in
``<profile>/`` (beside its ``time_space_<agent>.png``), and ``profiles_summary.csv``,
``profiles.png``, ``behaviour*.csv`` and ``skills_by_profile.csv`` in the folder itself.

Choices
-------
* The CLI trains one run per core (``workers``), each in its own process, which evaluates its
  run's snapshots after training it; the budget is seconds of training time, counted by default
  as each process's CPU time, which runs side by side do not bend (``docs/RESULTS.md`` measures
  it). ``workers=1`` trains the runs one after the other, in the order seed 0 (dqn, hrl), seed 1
  (dqn, hrl), ..., each run's snapshots evaluated in a second process while the next run trains.
  Interleaving the agents per seed keeps a partially finished experiment balanced between them;
  with driver profiles the profiles are interleaved too (seed 0 of every profile, then seed 1),
  so an experiment stopped halfway has a few seeds of every profile, not every seed of a few.
* A run whose ``model.zip`` exists is skipped (after checking that its ``config.json`` was made
  with the same training settings and scenario, so runs of different experiments never mix): a
  killed experiment restarts where it stopped, and snapshots left unevaluated are evaluated. So
  is a run exported without its model (``scripts/export_fig5_runs.sh`` without ``--models``, as
  some of ``docs/results/`` are): its ``config.json`` and an ``eval.csv`` whose last row reaches
  the budget, no checkpoint and no snapshot left to evaluate. A
  run folder with an unfinished run stops the experiment before anything trains unless
  ``resume=True``, which continues it from its last checkpoint.
* Each run is its agent's template (``Fig5Config.dqn`` / ``hrl``) with the run's seed; by
  default both templates hold the paper's DQN settings and evaluate on the same episodes.
* Ctrl-C stops the experiment at any stage, within seconds, and leaves it resumable: the
  runs and evaluations under way end as a killed run does (last checkpoint and evaluation rows
  kept: ``resume=True`` continues), the runs not started yet never start. Worker processes
  ignore SIGINT (a terminal sends it to them too) and are stopped by the parent with SIGTERM,
  which ends their job as Ctrl-C would; one that does not stop within :data:`STOP_GRACE_S` is
  killed. A failed run stops the others the same way.
* What to train is decided once, by :func:`plan_fig5` (checks, skips, resumes), and the
  summary is made once, by :func:`finish_fig5`; :func:`run_fig5` executes the plan's runs in
  this process or a local process pool, :func:`agents.ray_backend.run_fig5_on_ray` as Ray
  tasks. Either way the folders hold the same files.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import logging
import math
import multiprocessing
import multiprocessing.connection
import os
import signal
import sys
import tempfile
import time
import traceback
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

import pandas as pd

from sumo_merge import ScenarioConfig
from sumo_merge.config import load_profile
from sumo_merge.files import atomic_write

from .behaviour import (
    BEHAVIOUR_FILE,
    BEHAVIOUR_SEED,
    SKILLS_BY_PROFILE_FILE,
    behaviour_episodes,
    skills_by_profile,
    write_behaviour,
)
from .config import DqnSettings, Fig5Config
from .curves import (
    FIG5_CONFIG_FILE,
    FIG5_PLOT_FILE,
    has_evaluation_rows,
    plot_fig5,
    plot_profiles,
    run_dir,
    run_eval_rows,
    summarise_fig5,
    summarise_profiles,
)
from .diagnostics import ROLLOUT_PNG, evaluate_snapshots, rollout
from .evaluation import DEFAULT_START_METHOD
from .records import (
    CHECKPOINT_FILE,
    CONFIG_FILE,
    EVAL_FILE,
    final_policy_file,
    read_json,
    read_run_record,
    settings_differences,
    snapshot_paths,
    write_json,
)
from .skill_set import SkillSet
from .train import DQN_RUN_FILES, is_finished_run, train_dqn, train_hrl

__all__ = [
    "Fig5Plan",
    "Fig5Run",
    "experiment_parts",
    "fig5_status",
    "finish_fig5",
    "plan_fig5",
    "run_fig5",
    "summarise_experiment",
    "write_profile_behaviour",
    "write_profile_pictures",
    "write_profile_skills",
]

log = logging.getLogger(__name__)


# ------------------------------------------------------------------------------------ planning
def _run_record(config: DqnSettings, agent: str, scenario: ScenarioConfig) -> dict[str, Any]:
    return {"kind": agent, "config": config.to_dict(), "scenario": scenario.to_dict()}


def _check_finished_run(folder: Path, expected: Mapping[str, Any]) -> None:
    """Refuse to skip a finished run that another experiment's settings made."""
    record = read_run_record(folder)
    if not record:
        raise ValueError(f"{folder}: a model.zip without {CONFIG_FILE}; not a run of train_dqn/hrl")
    problems = settings_differences(record, expected)
    if problems:
        raise ValueError(
            f"{folder} holds a finished run made with other settings ({'; '.join(problems)}): "
            "use another out_dir or delete that run"
        )


def budget_label(config: DqnSettings) -> str:
    """A run's budget in words: ``"200 s"`` or ``"5000 steps"``."""
    if config.budget_s is not None:
        return f"{config.budget_s:g} s"
    return f"{config.budget_steps} steps"


@dataclass(frozen=True)
class Fig5Run:
    """One (seed, agent) run of the experiment that still has to be trained (picklable: a
    worker process or a Ray task gets a copy and calls :meth:`train`)."""

    tag: str
    """``"[i/n] <agent> seed <k>"``, for the log."""
    agent: str
    """``"dqn"`` or ``"hrl"``."""
    config: DqnSettings
    """The agent's template with the run's seed."""
    scenario: ScenarioConfig
    """The experiment's scenario."""
    folder: Path
    """The run folder, ``out_dir/<agent>/seed_<k>``."""
    resume: bool
    """Continue the unfinished run in ``folder`` from its checkpoint (``resume`` was asked for
    and the folder holds a started run)."""

    @property
    def budget(self) -> str:
        """The run's budget, for the log (:func:`budget_label`)."""
        return budget_label(self.config)

    @property
    def evaluates_snapshots(self) -> bool:
        """Whether the run writes policy snapshots that need an evaluation afterwards."""
        return self.config.evaluation == "snapshots"

    def train(self, *, evaluate_now: bool, progress_bar: bool = False) -> Path:
        """Train the run in this process (which must hold no live SumoMergeEnv) with
        :func:`agents.train.train_dqn` / :func:`agents.train.train_hrl`; returns its
        ``model.zip``. ``evaluate_now`` False leaves the snapshots unevaluated, for
        :func:`agents.diagnostics.evaluate_snapshots` elsewhere."""
        train = train_hrl if self.agent == "hrl" else train_dqn
        return train(
            self.config,
            self.scenario,
            self.folder,
            resume=self.resume,
            progress_bar=progress_bar,
            evaluate_now=evaluate_now,
        )


@dataclass(frozen=True)
class Fig5Plan:
    """What :func:`plan_fig5` decided: every run's folder and the runs left to train."""

    out_dir: Path
    """The experiment's output folder."""
    folders: tuple[Path, ...]
    """Every run's folder, in run order (finished or not)."""
    todo: tuple[Fig5Run, ...]
    """The runs to train, in run order (finished runs are left out)."""
    part_dirs: tuple[Path, ...] = ()
    """The folder of each driver profile's runs (``out_dir/<profile>``), in profile order; just
    ``out_dir`` for an experiment without profiles."""


def experiment_parts(
    config: Fig5Config, scenario: ScenarioConfig, out_dir: str | os.PathLike[str]
) -> list[tuple[str | None, Path, ScenarioConfig]]:
    """``(profile label, folder, scenario)`` of each part of the experiment: one per driver
    profile of ``config.profiles`` (the scenario with that profile's reward weights, in
    ``out_dir/<label>``), or the one part ``(None, out_dir, scenario)`` without profiles."""
    out = Path(out_dir)
    if not config.profiles:
        return [(None, out, scenario)]
    return [
        (
            Fig5Config.profile_label(profile),
            out / Fig5Config.profile_label(profile),
            dataclasses.replace(scenario, reward=load_profile(profile)),
        )
        for profile in config.profiles
    ]


def _experiment_runs(
    config: Fig5Config, parts: list[tuple[str | None, Path, ScenarioConfig]]
) -> list[tuple[str | None, str, int, Path, DqnSettings, ScenarioConfig]]:
    """``(profile label, agent, seed, folder, run config, scenario)`` of every run of the
    experiment's ``parts`` (:func:`experiment_parts`), in run order: by seed, then profile, then
    agent (see the module's choices)."""
    return [
        (label, agent, seed, run_dir(part, agent, seed), config.run_config(agent, seed), scen)
        for seed in config.seeds
        for label, part, scen in parts
        for agent in config.agents
    ]


def _is_finished(folder: Path) -> bool:
    """:func:`agents.train.is_finished_run`, its error on an ``eval.csv`` that is not text
    naming the file."""
    try:
        return is_finished_run(folder)
    except UnicodeDecodeError as exc:
        raise ValueError(f"{folder / EVAL_FILE}: not a table of evaluation rows ({exc})") from None


def _holds_a_run(folder: Path) -> bool:
    """Whether a run was started in ``folder`` (any of the files by which its trainer knows one)."""
    return any((folder / name).exists() for name in DQN_RUN_FILES)


def plan_fig5(
    config: Fig5Config,
    scenario: ScenarioConfig,
    out_dir: str | os.PathLike[str],
    *,
    resume: bool = False,
) -> Fig5Plan:
    """Check the experiment, write ``fig5_config.json`` and list the runs left to train.

    Every way of executing the runs starts from this plan, so skipping and resuming are the
    same whatever trains the runs: a run whose ``model.zip`` exists is skipped, after checking that it was made with the
    same settings (all of them are checked before anything is trained), and so is a run exported
    without its model whose rows reach the budget (:func:`agents.train.is_finished_run`); an unfinished run
    resumes when ``resume`` is True and is an error otherwise (``FileExistsError``, raised
    here, before any run trains).
    """
    if not isinstance(config, Fig5Config):
        raise TypeError(f"config must be a Fig5Config, got {type(config).__name__}")
    if not isinstance(scenario, ScenarioConfig):
        raise TypeError(f"scenario must be a ScenarioConfig, got {type(scenario).__name__}")
    if "hrl" in config.agents:
        SkillSet.check_folder(config.template("hrl").skill_set, what="Fig5Config.hrl.skill_set")
    out = Path(out_dir)
    parts = experiment_parts(config, scenario, out)
    plan = _experiment_runs(config, parts)
    finished = {folder: _is_finished(folder) for *_, folder, _, _ in plan}
    for _, agent, _, folder, run_config, scen in plan:  # fail before training anything
        if finished[folder]:
            _check_finished_run(folder, _run_record(run_config, agent, scen))
        elif not resume and _holds_a_run(folder):  # else its trainer refuses it, but a pool
            raise FileExistsError(  # would train every other run before saying so
                f"{folder} holds an unfinished run: pass resume=True (--resume) to continue "
                "it from its checkpoint, or remove the folder to start it again"
            )

    write_json(out / FIG5_CONFIG_FILE, {"config": config.to_dict(), "scenario": scenario.to_dict()})
    todo = []
    for index, (label, agent, seed, folder, run_config, scen) in enumerate(plan, start=1):
        tag = f"[{index}/{len(plan)}] {f'{label} ' if label else ''}{agent} seed {seed}"
        if finished[folder]:
            log.info("%s: finished run in %s, skipped", tag, folder)
            continue
        todo.append(Fig5Run(tag, agent, run_config, scen, folder, resume and _holds_a_run(folder)))
    return Fig5Plan(
        out,
        tuple(folder for *_, folder, _, _ in plan),
        tuple(todo),
        tuple(part for _, part, _ in parts),
    )


STATUS_COLUMNS = (
    "profile",
    "agent",
    "seed",
    "state",
    "training_time_s",
    "budget",
    "env_steps",
    "snapshots",
    "rows",
    "last_finish_rate",
    "folder",
)
"""Columns of :func:`fig5_status`."""
RUN_STATES = ("finished", "evaluating", "unfinished", "not started", "other settings")
"""The states of a run in :func:`fig5_status`: ``finished`` (trained, every snapshot evaluated;
skipped by the next call), ``evaluating`` (trained, snapshots left to evaluate: the next call
evaluates them), ``unfinished`` (started, not trained to its budget: ``--resume`` continues it
from its checkpoint), ``not started``, ``other settings`` (a finished run of other settings: the
next call refuses the experiment)."""


def _run_status(folder: Path, expected: Mapping[str, Any]) -> tuple[dict[str, Any], str]:
    """The :data:`STATUS_COLUMNS` of one run folder (bar its labels), read-only, and why its
    ``eval.csv`` gives no rows when it exists but does (else ``""``)."""
    try:
        rows, reason = run_eval_rows(folder)
    except ValueError as exc:  # unreadable, or a row being appended this instant: no figure
        rows, reason = None, str(exc).removeprefix(f"{folder / EVAL_FILE}: ")
        reason = f"{EVAL_FILE} unreadable: {reason}"
    if not (folder / EVAL_FILE).is_file():
        reason = ""  # no rows yet: the state says why
    n_rows = 0 if rows is None else len(rows)
    last = rows.iloc[-1] if n_rows else None
    checkpoint: dict[str, Any] = {}
    meta = folder / Path(CHECKPOINT_FILE).with_suffix(".json")
    if meta.is_file():
        try:
            checkpoint = read_json(meta)
        except (OSError, ValueError):  # being replaced this instant (atomic writes): no figure
            checkpoint = {}
    training_s = checkpoint.get("clock", {}).get("training_time_s", math.nan)
    env_steps = checkpoint.get("run", {}).get("env_steps")  # low-level steps, as eval.csv's
    if last is not None and not last["training_time_s"] < training_s:  # NaN: no checkpoint
        training_s, env_steps = float(last["training_time_s"]), int(last["env_steps"])
    n_snapshots = len(snapshot_paths(folder))
    try:
        finished = _is_finished(folder)
    except ValueError:  # an unreadable eval.csv, reported by the caller
        finished = False
    if finished:
        try:
            _check_finished_run(folder, expected)
        except ValueError:
            state = "other settings"
        else:
            state = "evaluating" if n_snapshots > n_rows else "finished"
    elif _holds_a_run(folder) or n_snapshots:
        state = "unfinished"
    else:
        state = "not started"
    return {
        "state": state,
        "training_time_s": training_s,
        "env_steps": env_steps,
        "snapshots": n_snapshots,
        "rows": n_rows,
        "last_finish_rate": math.nan if last is None else float(last["finish_rate"]),
    }, reason


def fig5_status(
    config: Fig5Config, scenario: ScenarioConfig, out_dir: str | os.PathLike[str]
) -> pd.DataFrame:
    """Where each run of the experiment in ``out_dir`` stands, one row per run in run order.

    Read-only (it writes nothing and takes no run folder over), so it may be called while the
    experiment trains. Columns :data:`STATUS_COLUMNS`: the run's driver profile (empty without
    profiles), agent and seed; its state (:data:`RUN_STATES`); its training time and env steps
    so far (from its last evaluation row or its checkpoint, whichever is later; empty before
    either exists); its budget (``"200 s"`` or ``"5000 steps"``); its snapshot files and
    ``eval.csv`` rows; the finish rate of its last row; its folder.

    A run whose ``eval.csv`` exists but gives no rows (empty, its header alone, unreadable) is
    left out of a summary: a warning names it and why (its row shows no figures).
    """
    if not isinstance(config, Fig5Config):
        raise TypeError(f"config must be a Fig5Config, got {type(config).__name__}")
    records = []
    for label, agent, seed, folder, run_config, scen in _experiment_runs(
        config, experiment_parts(config, scenario, out_dir)
    ):
        status, no_rows = _run_status(folder, _run_record(run_config, agent, scen))
        if no_rows:
            log.warning("%s: no evaluation rows, a summary leaves it out: %s", folder, no_rows)
        records.append(
            {
                "profile": label or "",
                "agent": agent,
                "seed": seed,
                "budget": budget_label(run_config),
                "folder": str(folder),
                **status,
            }
        )
    table = pd.DataFrame.from_records(records, columns=list(STATUS_COLUMNS))
    return table.astype({"training_time_s": float, "env_steps": "Int64", "last_finish_rate": float})


def summarise_experiment(config: Fig5Config, out_dir: str | os.PathLike[str]) -> Path:
    """Write the tables and the figure of every part of the experiment from the runs'
    ``eval.csv`` files (:func:`agents.curves.summarise_fig5`, :func:`agents.curves.plot_fig5`
    in each part's folder), and with driver profiles the comparison of the profiles
    (:func:`agents.curves.summarise_profiles`, :func:`agents.curves.plot_profiles`); returns
    the figure of the whole: ``fig5.png``, or ``profiles.png`` with profiles.

    A driver profile none of whose runs has an evaluation row yet (an experiment stopped before
    reaching it) is left out of the comparison, with a warning; ``FileNotFoundError`` when no
    profile has one."""
    out = Path(out_dir)
    if config.profiles:
        started = tuple(
            p
            for p in config.profiles
            if has_evaluation_rows(out / Fig5Config.profile_label(p), config)
        )
        if not started:
            raise FileNotFoundError(
                f"no evaluation rows under any driver profile's folder of {out} "
                f"(expected <profile>/<agent>/seed_<k>/eval.csv)"
            )
        for profile in config.profiles:
            if profile not in started:
                log.warning(
                    "driver profile %r: no evaluation rows yet, left out of the summary",
                    Fig5Config.profile_label(profile),
                )
        config = dataclasses.replace(config, profiles=started)
    labels = [Fig5Config.profile_label(p) for p in config.profiles]
    figure = out / FIG5_PLOT_FILE
    for label in labels or [None]:
        part = out / label if label else out
        tables = summarise_fig5(part, config)
        figure = plot_fig5(
            tables,
            part / FIG5_PLOT_FILE,
            running_average_s=config.running_average_s,
            title=f"driver profile {label!r}: reward and finish rate (mean ± SEM over runs)"
            if label
            else None,
        )
    if labels:
        summarise_profiles(out, config)
        figure = plot_profiles(out, config)
    return figure


def write_profile_behaviour(config: Fig5Config, plan: Fig5Plan) -> Path | None:
    """With driver profiles: the behaviour tables of every finished run
    (:func:`agents.behaviour.behaviour_episodes` on ``config.behaviour_episodes`` held-out
    episodes, each run on its own profile's scenario; runs named relative to the experiment's
    folder) in the experiment's folder; skipped when ``behaviour.csv`` already lists exactly
    these runs. Returns ``behaviour.csv``'s path (None without profiles or finished runs)."""
    finished = [f for f in plan.folders if final_policy_file(f) is not None]
    if not config.profiles or not finished:
        return None
    out = plan.out_dir
    path = out / BEHAVIOUR_FILE
    names = [os.path.relpath(folder, out) for folder in finished]
    if path.is_file() and sorted(pd.read_csv(path)["run"].astype(str)) == sorted(names):
        return path
    episodes = behaviour_episodes(finished, episodes=config.behaviour_episodes)
    episodes["run"] = episodes["run"].map(lambda run: os.path.relpath(run, out))
    return write_behaviour(episodes, out)[BEHAVIOUR_FILE]


PROFILE_TIME_SPACE_PNG = "time_space_{agent}.png"
"""File name pattern, in a driver profile's folder, of :func:`write_profile_pictures`' pictures."""


def write_profile_pictures(config: Fig5Config, plan: Fig5Plan) -> list[Path]:
    """With driver profiles: one time-space picture per profile and agent of the same episode,
    so that the profiles' driving can be seen side by side (the reuse claim of the paper's
    sections I and V: one skill set, "divergent behavior" per reward).

    The episode is the behaviour table's first (reset seed :data:`agents.behaviour.BEHAVIOUR_SEED`,
    on each profile's scenario: the same traffic, another reward); the driver is the agent's run
    of the experiment's lowest seed, once it is finished. Written as
    ``<profile>/time_space_<agent>.png`` (:data:`PROFILE_TIME_SPACE_PNG`); a picture that exists is
    kept (a finished run does not change). Returns the pictures' paths."""
    if not config.profiles:
        return []
    seed = min(config.seeds)
    labels = [Fig5Config.profile_label(p) for p in config.profiles]
    pictures = []
    for label, part in zip(labels, plan.part_dirs, strict=True):
        for agent in config.agents:
            path = part / PROFILE_TIME_SPACE_PNG.format(agent=agent)
            run = run_dir(part, agent, seed)
            policy_file = final_policy_file(run)
            if not path.is_file() and policy_file is not None:
                with tempfile.TemporaryDirectory(dir=part, prefix=".rollout-") as tmp:
                    rollout(
                        None,
                        Path(tmp),
                        model=policy_file,
                        episodes=1,
                        seed=BEHAVIOUR_SEED,
                        label=f"driver profile {label!r}, {agent.upper()} run seed_{seed}",
                    )
                    os.replace(Path(tmp) / ROLLOUT_PNG.format(episode=0), path)
            if path.is_file():
                pictures.append(path)
    return pictures


def write_profile_skills(
    config: Fig5Config, scenario: ScenarioConfig, plan: Fig5Plan
) -> Path | None:
    """With driver profiles and the high level among the agents: each skill of its skill set
    alone, with its return under every profile's reward (:func:`agents.behaviour.skills_by_profile`
    on the behaviour episodes), as ``skills_by_profile.csv`` in the experiment's folder: which
    skill each profile's high level would pick if it picked one. Kept when it exists with these
    profiles and episodes (the skills and the episodes do not change). Returns its path."""
    if not config.profiles or "hrl" not in config.agents:
        return None
    path = plan.out_dir / SKILLS_BY_PROFILE_FILE
    profiles = {
        label: scen.reward for label, _, scen in experiment_parts(config, scenario, plan.out_dir)
    }
    if path.is_file():
        table = pd.read_csv(path)
        returns = [c for c in table.columns if c.startswith("return_")]
        expected = [f"return_{label}{sem}" for label in profiles for sem in ("", "_sem")]
        if returns == expected and (table["episodes"] == config.behaviour_episodes).all():
            return path
    table = skills_by_profile(config.hrl, scenario, profiles, episodes=config.behaviour_episodes)
    return atomic_write(path, lambda tmp: table.to_csv(tmp, index=False))


def finish_fig5(config: Fig5Config, scenario: ScenarioConfig, plan: Fig5Plan) -> Path:
    """Evaluate the snapshots still unevaluated (in this process), then write the tables and the
    figures (:func:`summarise_experiment`) and, with driver profiles, the behaviour tables
    (:func:`write_profile_behaviour`), the time-space pictures (:func:`write_profile_pictures`)
    and the skills' returns by profile (:func:`write_profile_skills`); returns the path of the
    experiment's figure."""
    for folder in plan.folders:  # runs whose evaluation a killed experiment left unfinished
        if (folder / CONFIG_FILE).is_file():  # (a stopped experiment has runs not started yet)
            evaluate_snapshots(folder)
    figure = summarise_experiment(config, plan.out_dir)
    write_profile_behaviour(config, plan)
    write_profile_pictures(config, plan)
    write_profile_skills(config, scenario, plan)
    return figure


# ----------------------------------------------------------------------------------- execution
INTERRUPTED_EXIT_CODE = 130
"""Exit code of a worker process stopped by a stop request (and of ``sumo-merge`` on Ctrl-C)."""
STOP_GRACE_S = 20.0
"""How long a stopped worker process gets to end its run in order (its trainer closes its
envs; files are written atomically, so a kill loses no more than the run's last seconds)
before it is killed."""


def _stop_requested(signum: int, frame: Any) -> None:
    raise KeyboardInterrupt


def _worker_main(job: Callable[[], object], errors: Connection) -> None:
    """What every worker process runs: ``job``, its failure sent to the parent.

    Ctrl-C is the parent's to handle: a terminal sends SIGINT to the whole process group, and a
    worker that took it itself would end with a traceback (multiprocessing prints one for a
    ``KeyboardInterrupt``), or leave its pipe to the parent half-written. So SIGINT is ignored
    here, and the parent's stop request, SIGTERM, raises ``KeyboardInterrupt`` instead: the job
    ends as a Ctrl-C ends it in one process (its trainer closes its envs; the last checkpoint
    and the evaluation rows so far stay), and the process exits quietly with
    :data:`INTERRUPTED_EXIT_CODE`."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _stop_requested)
    try:
        job()
    except KeyboardInterrupt:
        sys.exit(INTERRUPTED_EXIT_CODE)
    except BaseException as exc:
        trace = traceback.format_exc()
        try:
            errors.send((exc, trace))
        except Exception:  # an exception that does not pickle: its type and message
            errors.send((RuntimeError(f"{type(exc).__name__}: {exc}"), trace))
        sys.exit(1)
    finally:
        errors.close()


@dataclass
class _Worker:
    """A worker process running one job (:func:`_worker_main`), seen from the parent."""

    tag: str
    process: multiprocessing.process.BaseProcess
    errors: Connection
    """The parent's end of the pipe the job's failure comes through."""
    error: tuple[BaseException, str] | None = None
    pipe_open: bool = True
    """Until the job's one message (its failure) or the pipe's end has been read."""

    @classmethod
    def start(cls, tag: str, job: Callable[[], object]) -> _Worker:
        context = multiprocessing.get_context(DEFAULT_START_METHOD)
        reader, writer = context.Pipe(duplex=False)
        process = context.Process(target=_worker_main, args=(job, writer), name=tag)
        process.start()
        writer.close()
        return cls(tag, process, reader)

    def read_error(self) -> None:
        """Take the job's failure from the pipe if it sent one, without waiting."""
        try:
            if self.pipe_open and self.errors.poll():
                self.pipe_open = False
                self.error = self.errors.recv()
        except (EOFError, OSError):  # ended without a failure to send
            pass

    def outcome(self) -> None:
        """Wait for the process to end; then its job's exception raised here (with the worker's
        traceback as a note), ``KeyboardInterrupt`` if a stop request (not ours) ended it,
        nothing if it succeeded."""
        while self.pipe_open and self.process.is_alive():  # a failure first: it may not fit
            multiprocessing.connection.wait([self.process.sentinel, self.errors])  # the pipe
            self.read_error()
        self.process.join()
        self.read_error()
        self.errors.close()
        code = self.process.exitcode
        if code == 0:
            return
        if code == INTERRUPTED_EXIT_CODE:
            raise KeyboardInterrupt
        if self.error is not None:
            exc, trace = self.error
            exc.add_note(f"{self.tag}, in its worker process:\n{trace.rstrip()}")
            raise exc
        raise RuntimeError(f"{self.tag}: its worker process ended with exit code {code}")


def _stop(workers: Iterable[_Worker]) -> None:
    """Ask every live worker to stop (SIGTERM: see :func:`_worker_main`), wait for them up to
    :data:`STOP_GRACE_S`, kill the ones still running."""
    workers = [w for w in workers if w.process.is_alive()]
    for worker in workers:
        with contextlib.suppress(ProcessLookupError):
            worker.process.terminate()
    deadline = time.monotonic() + STOP_GRACE_S
    for worker in workers:
        worker.process.join(max(0.0, deadline - time.monotonic()))
        if worker.process.is_alive():
            log.warning("%s: its worker process did not stop; killed", worker.tag)
            worker.process.kill()
            worker.process.join()
        worker.errors.close()


def _run_in_workers(jobs: Sequence[tuple[str, Callable[[], object]]], workers: int) -> None:
    """Run ``(tag, job)`` pairs, at most ``workers`` at once, each in a fresh worker process
    (:func:`_worker_main`), in order of start. A failed job fails the call with the job's own
    exception, and Ctrl-C (``KeyboardInterrupt`` here) stops it; either way the jobs still
    running are stopped (:func:`_stop`) and the ones not started never start."""
    waiting = list(jobs)
    running: dict[Any, _Worker] = {}
    try:
        while waiting or running:
            while waiting and len(running) < workers:
                worker = _Worker.start(*waiting.pop(0))
                running[worker.process.sentinel] = worker
            pipes = {w.errors: w for w in running.values() if w.pipe_open}
            for ready in multiprocessing.connection.wait([*running, *pipes]):
                if ready in pipes:
                    pipes[ready].read_error()
                elif ready in running:
                    worker = running.pop(ready)
                    worker.outcome()
                    log.info("%s: finished", worker.tag)
    except BaseException:
        _stop(running.values())
        raise


def _train_in_worker(run: Fig5Run) -> Path:
    """A pool worker's job: train the run, then evaluate its snapshots in the same process."""
    return run.train(evaluate_now=True)


def _train_in_pool(todo: tuple[Fig5Run, ...], workers: int) -> None:
    """Whole runs in ``workers`` parallel processes, each evaluating its own snapshots."""
    for run in todo:
        log.info("%s: queued for %d workers", run.tag, workers)
    _run_in_workers([(run.tag, functools.partial(_train_in_worker, run)) for run in todo], workers)


def _train_in_turn(todo: tuple[Fig5Run, ...], *, background: bool, progress_bar: bool) -> None:
    """One run after another in this process; with ``background``, each run's snapshots are
    evaluated in a worker process while the next run trains (one at a time)."""
    evaluator: _Worker | None = None
    try:
        for run in todo:
            log.info("%s: training %s into %s", run.tag, run.budget, run.folder)
            run.train(evaluate_now=not background, progress_bar=progress_bar)
            if background:  # evaluate this run on the other core while the next one trains
                if evaluator is not None:
                    evaluator.outcome()  # its failure is the experiment's
                job = functools.partial(evaluate_snapshots, run.folder)
                evaluator = _Worker.start(f"{run.tag}: snapshot evaluation", job)
        if evaluator is not None:
            evaluator.outcome()
    except BaseException:
        if evaluator is not None:
            _stop([evaluator])
        raise


def run_fig5(
    config: Fig5Config,
    scenario: ScenarioConfig,
    out_dir: str | os.PathLike[str],
    *,
    resume: bool = False,
    progress_bar: bool = False,
    background_evaluation: bool = True,
    workers: int = 1,
) -> Path:
    """Run the Fig. 5 experiment: train every (seed, agent) run, then summarise and plot.

    Runs are trained one after the other in this process (see the module docstring for why not
    in parallel), each with :func:`agents.train.train_dqn` or :func:`agents.train.train_hrl` into
    ``out_dir/<agent>/seed_<k>/``. The caller must not hold a ``SumoMergeEnv`` open (libsumo runs
    one simulation per process), and a script calling this must keep its top-level code under
    ``if __name__ == "__main__":`` (the evaluation workers use ``forkserver``). The same runs as
    Ray tasks: :func:`agents.ray_backend.run_fig5_on_ray`.

    Parameters
    ----------
    config
        The experiment.
    scenario
        Scenario of training and evaluation, the same for every run.
    out_dir
        Output folder (created); see the module docstring for its layout.
    resume
        Continue unfinished runs from their checkpoints. Finished runs (``model.zip`` present)
        are skipped either way; runs not started yet start.
    progress_bar
        Show each run's training-time progress bar.
    background_evaluation
        With snapshot evaluation, evaluate each run's snapshots in another process while the
        next run trains (one evaluator at a time: one core trains, the other evaluates); False
        evaluates each run right after its training.
    workers
        Runs trained at once, each in its own process (which then evaluates its snapshots); 1
        trains them one after the other in this process (the evaluation of one run overlapping
        the training of the next). Runs side by side bend a wall-clock time axis (a warning
        says so): keep the templates' default ``training_clock="process_cpu"`` then.

    Returns
    -------
    pathlib.Path
        The figure, ``out_dir / "fig5.png"``.

    Raises
    ------
    FileNotFoundError
        If the HRL agent is requested and its skill set does not exist.
    FileExistsError
        If a run folder holds an unfinished run and ``resume`` is False.
    ValueError
        If a finished run in ``out_dir`` was made with other training settings or scenario.
    """
    if not isinstance(config, Fig5Config):
        raise TypeError(f"config must be a Fig5Config, got {type(config).__name__}")
    if not isinstance(workers, int) or isinstance(workers, bool) or workers < 1:
        raise ValueError(f"workers = {workers!r}: expected an integer >= 1")
    plan = plan_fig5(config, scenario, out_dir, resume=resume)
    if workers > 1:
        walls = [a for a in config.agents if config.template(a).training_clock == "wall"]
        if walls and len(plan.todo) > 1:
            log.warning(
                "%d workers with training_clock 'wall' (%s): runs side by side share the cores "
                "and the wall clock counts that; 'process_cpu' does not",
                workers,
                ", ".join(walls),
            )
        _train_in_pool(plan.todo, workers)
    else:
        background = background_evaluation and any(
            config.run_config(a, 0).evaluation == "snapshots" for a in config.agents
        )
        _train_in_turn(plan.todo, background=background, progress_bar=progress_bar)
    return finish_fig5(config, scenario, plan)
