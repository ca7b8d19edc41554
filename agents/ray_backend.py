"""The Fig. 5 experiment on Ray: every training run is a Ray task, every run's evaluation another.

:func:`run_fig5_on_ray` executes the plan of :func:`agents.experiment.plan_fig5` (the same
skips and resumes as :func:`agents.experiment.run_fig5`) on a local Ray instance or a running Ray
cluster, then summarises with :func:`agents.experiment.finish_fig5`: the output folder has the
layout and the files of the local backend's.

* Each training run is one task of one CPU; the evaluation of its snapshots
  (:func:`agents.diagnostics.evaluate_snapshots`) is another task of one CPU, which Ray starts
  once that training has finished and a CPU is free: training never waits for evaluation, and
  the curves do not depend on how long evaluation takes. Finished runs whose snapshots a killed
  experiment left unevaluated get an evaluation task too.
* The tasks read and write the run folders themselves: the driver and every node of a cluster
  must see ``out_dir``, the skill set and the scenario's files at the same paths (a shared
  file system), and each task works in the driver's working directory, so relative paths mean
  what they mean to the driver. Every node needs this package installed in its Python.
* libsumo runs one simulation per process, and a second ``libsumo.start`` in a process silently
  replaces the first. A one-CPU task has its worker process to itself while it runs. Workers are
  re-used by later tasks, as the local one-after-another backend re-uses its process from run
  to run: trainers and evaluations close their envs (on errors too), every task checks that no
  simulation is live in its worker when it starts and when it ends, and sets its working
  directory and torch threads itself. A fresh process for every task (``max_calls=1``) would
  pay the interpreter start and the imports of torch, SB3 and libsumo twice a run.
* A failed task fails the experiment with the task's own exception; the tasks still queued or
  running are cancelled (their runs resume with ``resume=True``, like a killed local run).
* A local instance (no ``address``) listens on ``127.0.0.1`` only and starts no dashboard
  (:data:`LOCAL_RAY_INIT`): it serves this machine's experiment, and nothing on the network
  needs to reach it. Ray's own default is the machine's network address, every interface for
  some of its services, and a dashboard whenever its packages are installed. Where it listens
  is logged. For a dashboard, start a cluster with one (``ray start --head
  --include-dashboard=true``) and pass its address.
* ``ray`` is imported only when a function here runs: the package imports without Ray
  (``pip install -e '.[ray]'`` installs it).
"""

from __future__ import annotations

import contextlib
import logging
import os
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import libsumo
import torch

from sumo_merge import ScenarioConfig

from .config import Fig5Config
from .diagnostics import evaluate_snapshots
from .experiment import Fig5Run, finish_fig5, plan_fig5
from .records import EVAL_COLUMNS, EVAL_FILE, CsvLog, snapshot_paths

__all__ = [
    "LOCAL_RAY_HOST",
    "LOCAL_RAY_INIT",
    "RAY_INSTALL_HINT",
    "TASK_OPTIONS",
    "import_ray",
    "run_fig5_on_ray",
]

log = logging.getLogger(__name__)

RAY_INSTALL_HINT = "pip install -e '.[ray]'"
"""How to install Ray into this project's environment."""
TASK_OPTIONS: Mapping[str, Any] = {"num_cpus": 1}
"""``ray.remote`` options of the training and the evaluation tasks: one CPU each."""
LOCAL_RAY_HOST = "127.0.0.1"
"""The only address a local Ray instance listens on."""
LOCAL_RAY_INIT: Mapping[str, Any] = {"address": "local", "include_dashboard": False}
"""``ray.init``'s arguments for a local instance (bound to :data:`LOCAL_RAY_HOST` besides,
by :func:`_start_local_ray`)."""


def import_ray() -> Any:
    """The ``ray`` module; ``ModuleNotFoundError`` saying how to install it if it is missing."""
    try:
        import ray
    except ImportError as exc:
        raise ModuleNotFoundError(f"Ray is not installed ({RAY_INSTALL_HINT})", name="ray") from exc
    return ray


def _start_local_ray(ray: Any) -> str:
    """``ray.init(**LOCAL_RAY_INIT)`` listening on :data:`LOCAL_RAY_HOST` only; returns the
    address of its control store (GCS), which it logs.

    Ray resolves a local instance's node address to the machine's network address, so that
    other nodes could join it, unless its support of clusters is off (Ray's switch for the
    systems it runs no clusters on, ``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER``, read when Ray is
    imported). That switch is turned off while the instance starts: its services then bind to
    the loopback address. A Ray without that switch would listen where it chooses; the log line
    says where, and a warning says so."""
    constants = getattr(getattr(ray, "_private", None), "ray_constants", None)
    switch = getattr(constants, "ENABLE_RAY_CLUSTER", None)
    if switch is not None:
        constants.ENABLE_RAY_CLUSTER = False
    try:
        ray.init(**LOCAL_RAY_INIT)
    finally:
        if switch is not None:
            constants.ENABLE_RAY_CLUSTER = switch
    address = str(ray.get_runtime_context().gcs_address)
    host = address.rpartition(":")[0]
    if host != LOCAL_RAY_HOST:
        log.warning(
            "local Ray instance listening on %s, not on %s only: this Ray version binds where "
            "it chooses (no dashboard)",
            address,
            LOCAL_RAY_HOST,
        )
    else:
        log.info("local Ray instance on %s only (GCS %s), no dashboard", LOCAL_RAY_HOST, address)
    return address


# ---------------------------------------------------------------------------------------- tasks
def _check_no_simulation(when: str) -> None:
    if libsumo.simulation.isLoaded():
        raise RuntimeError(
            f"a SUMO simulation is live in this Ray worker {when} the task: libsumo runs one "
            "simulation per process, and every task must close its envs"
        )


@contextlib.contextmanager
def _task_frame(cwd: str) -> Iterator[None]:
    """What every task runs in: the driver's working directory, one torch thread, and no SUMO
    simulation live in the worker when the task starts or when it has ended."""
    _check_no_simulation("before")
    try:
        os.chdir(cwd)
    except OSError as exc:
        raise FileNotFoundError(
            f"the driver's working directory {cwd} is not reachable on this Ray node ({exc}): "
            "the Ray backend needs a file system shared at the same paths"
        ) from exc
    torch.set_num_threads(1)  # the trainers then set their config's torch_threads
    yield
    _check_no_simulation("after")


def _train_task(run: Fig5Run, cwd: str) -> str:
    """A training task: the run, its snapshots left to its evaluation task."""
    with _task_frame(cwd):
        return str(run.train(evaluate_now=False))


def _evaluate_task(folder: Path, cwd: str, *trained: Any) -> int:
    """An evaluation task: the run folder's unevaluated snapshots. ``trained`` holds the run's
    training task when there is one: Ray starts this task when that one has finished, and
    fails it with that task's error if it failed."""
    with _task_frame(cwd):
        return evaluate_snapshots(folder)


def _has_unevaluated_snapshots(folder: Path) -> bool:
    return len(snapshot_paths(folder)) > CsvLog(folder / EVAL_FILE, EVAL_COLUMNS).n_rows


def _task_error(ray: Any, exc: BaseException) -> BaseException:
    """The exception a task raised (RayTaskError carries it as ``cause``), else ``exc``."""
    cause = getattr(exc, "cause", None)
    if isinstance(exc, ray.exceptions.RayTaskError) and isinstance(cause, Exception):
        return cause
    return exc


def _execute(ray: Any, todo: tuple[Fig5Run, ...], unevaluated: list[Path]) -> None:
    """Submit the training and evaluation tasks of ``todo``, and evaluation tasks for the
    finished runs ``unevaluated``; wait for all of them."""
    train = ray.remote(**TASK_OPTIONS)(_train_task)
    evaluate = ray.remote(**TASK_OPTIONS)(_evaluate_task)
    cwd = os.getcwd()
    what: dict[Any, str] = {}
    for run in todo:
        task = train.remote(run, cwd)
        what[task] = f"{run.tag}: trained ({run.budget}) in {run.folder}"
        if run.evaluates_snapshots:
            what[evaluate.remote(run.folder, cwd, task)] = f"{run.tag}: snapshots evaluated"
        log.info("%s: queued on Ray", run.tag)
    for folder in unevaluated:
        what[evaluate.remote(folder, cwd)] = f"{folder}: snapshots evaluated"
    waiting = list(what)
    try:
        while waiting:
            (done,), waiting = ray.wait(waiting, num_returns=1)
            try:
                ray.get(done)
            except ray.exceptions.RayError as exc:
                raise _task_error(ray, exc) from exc
            log.info("%s", what[done])
    except BaseException:
        for task in waiting:  # a failed task (or Ctrl-C) stops the experiment
            ray.cancel(task)
        raise


# ------------------------------------------------------------------------------------ experiment
def run_fig5_on_ray(
    config: Fig5Config,
    scenario: ScenarioConfig,
    out_dir: str | os.PathLike[str],
    *,
    address: str | None = None,
    resume: bool = False,
) -> Path:
    """Run the Fig. 5 experiment as Ray tasks (see the module docstring); the same runs, skips,
    resumes, folder and figure as :func:`agents.experiment.run_fig5`.

    As many tasks run at once as Ray has CPUs (a local instance: the machine's cores); with
    more of them than free cores, use the templates' ``training_clock="process_cpu"``, as with
    local workers. With nothing to train or evaluate, Ray is not started.

    Parameters
    ----------
    config, scenario, out_dir, resume
        As for :func:`agents.experiment.run_fig5`. ``out_dir`` (and every path of the config and
        scenario) must be the same path on every node of a cluster: a shared file system.
    address
        None: this process's Ray connection if it has one (``ray.init`` called before),
        otherwise a new local Ray instance on ``127.0.0.1`` only, without a dashboard
        (:data:`LOCAL_RAY_INIT`), shut down at the end. An address (``"auto"``,
        ``"host:6379"``, ``"ray://host:10001"``): ``ray.init(address=address)``, disconnected at
        the end.

    Returns
    -------
    pathlib.Path
        The figure, ``out_dir / "fig5.png"``.

    Raises
    ------
    ModuleNotFoundError
        If Ray is not installed.
    FileNotFoundError, FileExistsError, ValueError
        As :func:`agents.experiment.run_fig5`; an error raised in a task is raised here.
    """
    ray = import_ray()
    connected = ray.is_initialized()
    if connected and address is not None:
        raise ValueError(
            f"address = {address!r}: this process is already connected to Ray; "
            "give address=None to use that connection"
        )
    plan = plan_fig5(config, scenario, out_dir, resume=resume)
    training = {run.folder for run in plan.todo}
    unevaluated = [  # finished runs whose evaluation a killed experiment left unfinished
        folder
        for folder in plan.folders
        if folder not in training and _has_unevaluated_snapshots(folder)
    ]
    if plan.todo or unevaluated:  # else no task: no Ray either
        if not connected and address is None:
            _start_local_ray(ray)
        elif not connected:
            ray.init(address=address)
        try:
            _execute(ray, plan.todo, unevaluated)
        finally:
            if not connected:
                ray.shutdown()
    return finish_fig5(config, scenario, plan)
