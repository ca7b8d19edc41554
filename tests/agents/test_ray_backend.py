"""The Ray backend of the Fig. 5 experiment: the same folders and rows as the local backend."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import pandas as pd
import psutil
import pytest

from agents.config import DqnConfig, Fig5Config
from agents.experiment import run_fig5
from agents.ray_backend import LOCAL_RAY_HOST, _evaluate_task, _task_frame, run_fig5_on_ray
from agents.records import EVAL_COLUMNS
from sumo_merge import ScenarioConfig, SumoMergeEnv

ray = pytest.importorskip("ray")


LOOPBACK = {LOCAL_RAY_HOST, "::ffff:127.0.0.1"}
"""How a socket bound to the loopback address shows (IPv4, or IPv4 mapped on an IPv6 socket)."""


def _listening_addresses(processes: list[psutil.Process]) -> set[str]:
    """The addresses ``processes`` listen on (TCP)."""
    pids = {p.pid for p in processes}
    return {
        c.laddr.ip
        for c in psutil.net_connections(kind="tcp")
        if c.status == psutil.CONN_LISTEN and c.pid in pids
    }


@pytest.mark.sumo
def test_a_local_ray_instance_listens_on_the_loopback_address_only(tmp_path, monkeypatch):
    """run_fig5_on_ray's own local instance (no address, no connection yet): no dashboard, and
    every socket Ray's processes listen on is bound to 127.0.0.1 (Ray's default is the machine's
    network address, and every interface for some services). Runs before the module's Ray
    instance is started."""
    assert not ray.is_initialized(), "this test must run before the module's ray_instance"
    seen: dict = {}
    real_init = ray.init

    def init(**kwargs):
        context = real_init(**kwargs, num_cpus=1)
        ours = psutil.Process().children(recursive=True)
        seen.update(
            kwargs=kwargs,
            gcs=ray.get_runtime_context().gcs_address,
            nodes={n["NodeManagerAddress"] for n in ray.nodes()},
            listening=_listening_addresses(ours),
            processes=len(ours),
        )
        return context

    monkeypatch.setattr(ray, "init", init)
    config = Fig5Config(agents=("dqn",), seeds=(0,), dqn=tiny_config().dqn)
    run_fig5_on_ray(config, ScenarioConfig(), tmp_path / "out")
    assert not ray.is_initialized()  # its own instance: shut down at the end
    assert seen["kwargs"] == {"address": "local", "include_dashboard": False}
    assert seen["gcs"].startswith(f"{LOCAL_RAY_HOST}:") and seen["nodes"] == {LOCAL_RAY_HOST}
    assert seen["processes"] >= 2 and seen["listening"]  # the GCS and the raylet at least
    assert seen["listening"] <= LOOPBACK, seen["listening"]
    assert (tmp_path / "out" / "fig5.png").is_file()


@pytest.fixture(scope="module")
def ray_instance():
    """A local Ray instance of 2 CPUs for this module's tests, shut down after them."""
    ray.init(address="local", num_cpus=2, include_dashboard=False)
    yield ray
    ray.shutdown()


def tiny_config() -> Fig5Config:
    """2 seeds of the flat DQN, 1 s of training (CPU) time each, a snapshot every 0.5 s."""
    dqn = DqnConfig(
        budget_s=1.0,
        batch_size=32,
        eval_every_s=0.5,
        eval_episodes=1,
        checkpoint_every_s=None,
        training_clock="process_cpu",
    )
    return Fig5Config(agents=("dqn",), seeds=(0, 1), dqn=dqn)


def run_files(out: Path) -> list[str]:
    """Every run folder's files and folders, relative to ``out`` (the checkpoint state file's name
    holds the run's step count: ``<steps>``)."""
    names = (p.relative_to(out).as_posix() for p in out.glob("*/seed_*/*"))
    return sorted(re.sub(r"_state_\d+\.npz$", "_state_<steps>.npz", n) for n in names)


def eval_rows(run: Path, skip: tuple[str, ...] = ()) -> list[dict]:
    """The run's eval.csv rows, one per snapshot, without the columns ``skip``."""
    rows = pd.read_csv(run / "eval.csv")
    assert list(rows.columns) == list(EVAL_COLUMNS)
    assert len(rows) == len(list((run / "snapshots").glob("*.npz"))) >= 2
    return rows.drop(columns=list(skip)).to_dict("records")


@pytest.mark.sumo
def test_ray_runs_fill_the_same_folders_with_the_same_rows(tmp_path, ray_instance):
    """Training time is measured, so two trainings of a run differ in their snapshots; the same
    snapshot files evaluated by the two backends give the same rows."""
    config, scenario = tiny_config(), ScenarioConfig()
    local, on_ray = tmp_path / "local", tmp_path / "ray"
    run_fig5(config, scenario, local, workers=2)
    assert run_fig5_on_ray(config, scenario, on_ray) == on_ray / "fig5.png"
    assert ray.is_initialized()  # the caller's connection is used, and left open

    assert run_files(on_ray) == run_files(local)
    assert "dqn/seed_1/model.zip" in run_files(local)
    for name in ("fig5_config.json", "dqn/seed_0/config.json", "dqn/seed_1/config.json"):
        assert json.loads((on_ray / name).read_text()) == json.loads((local / name).read_text())
    for seed in (0, 1):
        assert eval_rows(on_ray / f"dqn/seed_{seed}")[-1]["training_time_s"] >= 1.0
    for name in ("fig5_summary.csv", "fig5_milestones.csv", "fig5.png"):
        assert (on_ray / name).is_file()

    # the local runs' snapshot files, evaluated again by Ray tasks: the same rows but for the
    # evaluations' durations (every other column comes from the snapshot or its episodes)
    again = tmp_path / "again"
    for seed in (0, 1):
        shutil.copytree(local / f"dqn/seed_{seed}", again / f"dqn/seed_{seed}")
        (again / f"dqn/seed_{seed}/eval.csv").unlink()
    run_fig5_on_ray(config, scenario, again)  # finished runs: skipped, their snapshots evaluated
    for seed in (0, 1):
        run = Path("dqn", f"seed_{seed}")
        skip = ("eval_duration_s",)
        assert eval_rows(again / run, skip) == eval_rows(local / run, skip)

    # a failed task fails the experiment with its own error; resume=True finishes the run
    rows = (on_ray / "dqn/seed_1/eval.csv").read_bytes()
    (on_ray / "dqn/seed_1/model.zip").unlink()
    with pytest.raises(FileExistsError, match="resume=True") as failure:
        run_fig5_on_ray(config, scenario, on_ray)
    assert type(failure.value) is FileExistsError
    run_fig5_on_ray(config, scenario, on_ray, resume=True)
    assert run_files(on_ray) == run_files(local)
    assert (on_ray / "dqn/seed_1/eval.csv").read_bytes() == rows
    with pytest.raises(ValueError, match="already connected to Ray"):
        run_fig5_on_ray(config, scenario, on_ray, address="auto")


@pytest.mark.sumo
def test_a_task_refuses_a_worker_with_a_live_simulation(tmp_path):
    """A re-used Ray worker must hold no SUMO simulation (libsumo: one per process)."""
    env = SumoMergeEnv(ScenarioConfig())
    try:
        env.reset(seed=0)
        with pytest.raises(RuntimeError, match="live in this Ray worker before the task"):
            _evaluate_task(tmp_path, str(tmp_path))
        env.close()
        with (
            pytest.raises(RuntimeError, match="live in this Ray worker after the task"),
            _task_frame(str(Path.cwd())),
        ):
            env.reset(seed=0)  # a task that leaves its env open
    finally:
        env.close()
