"""``sumo-merge fig5`` as a user meets it, in real subprocesses: absurd seed counts, runs the
summary leaves out, and Ctrl-C at every stage of an experiment."""

from __future__ import annotations

import functools
import os
import re
import resource
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import psutil
import pytest

from agents.config import MAX_SEEDS, DqnConfig, Fig5Config
from agents.experiment import STOP_GRACE_S, _run_in_workers, _Worker
from agents.records import EVAL_COLUMNS

REPO = Path(__file__).resolve().parents[2]
MEMORY_LIMIT_BYTES = 3 * 2**30
"""Address space a CLI subprocess of these tests may take: a billion seeds would need far more
(and a machine's whole memory without a limit)."""


def _limited_memory() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_LIMIT_BYTES, MEMORY_LIMIT_BYTES))


def sumo_merge(
    *args: str, cwd: Path, timeout: float = 120.0, limit_memory: bool = True
) -> subprocess.CompletedProcess:
    """``sumo-merge ARGS`` in a subprocess, of limited memory unless it trains; its rc, stdout
    and stderr."""
    return subprocess.run(
        [sys.executable, "-m", "agents.cli", *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=timeout,
        preexec_fn=_limited_memory if limit_memory else None,
    )


def tiny_spec(folder: Path, seeds: str = "[0, 1]", agents: str = '["dqn"]', **dqn: object) -> Path:
    """A fig5 spec of the flat DQN with the settings ``dqn`` (TOML values)."""
    settings = {"budget_s": 2.0, "eval_every_s": 0.5, "eval_episodes": 1, **dqn}
    lines = ["[dqn]", *(f"{k} = {v!r}".replace("'", '"') for k, v in settings.items())]
    lines += ["[fig5]", f"seeds = {seeds}", f"agents = {agents}"]
    spec = folder / "tiny.toml"
    spec.write_text("\n".join(lines) + "\n")
    return spec


def one_line_error(result: subprocess.CompletedProcess, message: str) -> None:
    assert result.returncode == 2, result.stderr
    assert "Traceback" not in result.stderr, result.stderr
    assert result.stderr.strip().splitlines() == [f"sumo-merge fig5: error: {message}"]


# -------------------------------------------------------------------------------- seed counts
def test_a_billion_seeds_is_refused_at_once_by_name(tmp_path):
    """The count is checked before a seed list is built: at once, in little memory."""
    spec = tiny_spec(tmp_path)
    out = tmp_path / "out"
    for mode in ("--status", "--summarise-only", "--finish-only", None):
        args = ["fig5", str(spec), "--seeds", "1000000000", "--out-dir", str(out)]
        start = time.perf_counter()
        result = sumo_merge(*args, *([mode] if mode else []), cwd=tmp_path)
        assert time.perf_counter() - start < 60.0
        one_line_error(result, f"--seeds = 1000000000: expected at most {MAX_SEEDS} seeds")
    assert not out.exists()
    result = sumo_merge("fig5", str(spec), "--seeds", str(MAX_SEEDS + 1), "--status", cwd=tmp_path)
    one_line_error(result, f"--seeds = {MAX_SEEDS + 1}: expected at most {MAX_SEEDS} seeds")
    listed = tiny_spec(tmp_path, seeds=str(list(range(MAX_SEEDS + 1))))
    result = sumo_merge("fig5", str(listed), "--status", "--out-dir", str(out), cwd=tmp_path)
    one_line_error(
        result,
        f"{listed} [fig5]: Fig5Config.seeds: {MAX_SEEDS + 1} seeds, expected at most "
        f"{MAX_SEEDS} (MAX_SEEDS)",
    )


def test_the_seed_bound_is_the_configs():
    assert len(Fig5Config(agents=("dqn",), seeds=tuple(range(MAX_SEEDS))).seeds) == MAX_SEEDS
    with pytest.raises(ValueError, match=rf"Fig5Config\.seeds: {MAX_SEEDS + 1} seeds, expected"):
        Fig5Config(agents=("dqn",), dqn=DqnConfig(), seeds=list(range(MAX_SEEDS + 1)))


# ---------------------------------------------------------------------------- runs left out
def test_summarise_only_and_status_name_the_runs_they_leave_out(tmp_path):
    """An empty or a header-only eval.csv: one stderr line per run and why, and the count of
    runs the curves average; the summary's n_runs counts only the run with rows."""
    spec = tiny_spec(tmp_path, seeds="[0, 1, 2, 3]", budget_s=2.0, eval_every_s=1.0)
    out = tmp_path / "out"
    header = ",".join(EVAL_COLUMNS)
    for seed in range(3):
        (out / "dqn" / f"seed_{seed}").mkdir(parents=True)
    (out / "dqn/seed_0/eval.csv").write_text(
        f"{header}\n0.0,0,0,0,-10.0,0.0,1.0,0.0,0.1\n1.0,10,10,1,-5.0,0.5,0.5,1.0,0.1\n"
    )
    (out / "dqn/seed_1/eval.csv").write_text("")
    (out / "dqn/seed_2/eval.csv").write_text(f"{header}\n")
    result = sumo_merge("fig5", str(spec), "--summarise-only", "--out-dir", str(out), cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert result.stderr.splitlines() == [
        f"{out}/dqn/seed_1: left out of the summary: eval.csv is empty (0 bytes)",
        f"{out}/dqn/seed_2: left out of the summary: eval.csv has its header but no rows",
        f"{out}/dqn/seed_3: left out of the summary: no eval.csv",
        f"{out}: the dqn curves average 1 of the experiment's 4 runs (3 left out)",
    ]
    assert pd.read_csv(out / "fig5_summary.csv")["n_runs"].max() == 1
    result = sumo_merge("fig5", str(spec), "--status", "--out-dir", str(out), cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert result.stderr.splitlines() == [
        f"{out}/dqn/seed_1: no evaluation rows, a summary leaves it out: eval.csv is empty "
        "(0 bytes)",
        f"{out}/dqn/seed_2: no evaluation rows, a summary leaves it out: eval.csv has its "
        "header but no rows",
    ]
    assert result.stdout.splitlines()[-1] == f"{out}: 4 runs: 3 unfinished, 1 not started"
    (out / "dqn/seed_2/eval.csv").write_bytes(b"\xff\xfe not text\n")
    result = sumo_merge("fig5", str(spec), "--summarise-only", "--out-dir", str(out), cwd=tmp_path)
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert result.stderr.splitlines()[-1].startswith(
        f"sumo-merge fig5: error: {out}/dqn/seed_2/eval.csv: not a table of evaluation rows ("
    )


# -------------------------------------------------------------------------------------- Ctrl-C
INTERRUPT_SPEC = {
    "training_clock": "modelled",  # the same rows from the same seed, under any load
    "budget_s": 2.0,
    "eval_every_s": 0.25,
    "eval_episodes": 2,
    "checkpoint_every_s": 0.9,
    "batch_size": 32,
}
"""Runs of a few seconds whose snapshot evaluations take a few seconds more. The checkpoints
fall between evaluation points (a run resumed from a checkpoint taken at the very step of an
evaluation takes that evaluation's snapshot one env step early: a matter of the trainer's
resume, not of stopping)."""
STOPPED_WITHIN_S = 15.0
"""How soon after Ctrl-C ``sumo-merge fig5`` must have exited (a loaded machine's seconds)."""
MEASURED = [c for c in EVAL_COLUMNS if c not in ("wall_time_s", "eval_duration_s")]
"""What a row measures (the wall-time columns aside)."""


@pytest.fixture(scope="module")
def undisturbed(tmp_path_factory):
    """The interrupt spec's three runs, trained one after the other without a signal."""
    folder = tmp_path_factory.mktemp("undisturbed")
    spec = tiny_spec(folder, seeds="[0, 1, 2]", **INTERRUPT_SPEC)
    result = sumo_merge(
        "fig5",
        str(spec),
        "--out-dir",
        str(folder / "out"),
        "--workers",
        "1",
        cwd=folder,
        timeout=300,
        limit_memory=False,
    )
    assert result.returncode == 0, result.stderr
    return folder / "out"


def _rows(run: Path) -> pd.DataFrame:
    return pd.read_csv(run / "eval.csv")[MEASURED]


def _run_files(out: Path) -> list[str]:
    """Every run's files and folders (the step count in a checkpoint file's name as
    ``<steps>``)."""
    names = (p.relative_to(out).as_posix() for p in out.glob("*/seed_*/*"))
    return sorted(re.sub(r"^(.*/checkpoint_\w+?_)\d+\.", r"\1<steps>.", n) for n in names)


def _stage(out: Path, stage: str) -> bool:
    """Whether some run of ``out`` is at ``stage``: ``"training"`` (a checkpoint written, the run
    not finished) or ``"evaluating"`` (trained, some but not all snapshots evaluated)."""
    for run in out.glob("*/seed_*"):
        finished = (run / "model.zip").is_file()
        if stage == "training" and (run / "checkpoint.json").is_file() and not finished:
            return True
        if stage == "evaluating" and finished and (run / "eval.csv").is_file():
            rows = len((run / "eval.csv").read_text().splitlines()) - 1
            if 0 < rows < len(list((run / "snapshots").glob("*.npz"))):
                return True
    return False


def _group_processes(group: int) -> list[psutil.Process]:
    alive = []
    for process in psutil.process_iter():
        try:
            if os.getpgid(process.pid) == group and process.status() != psutil.STATUS_ZOMBIE:
                alive.append(process)
        except (ProcessLookupError, psutil.NoSuchProcess):
            pass
    return alive


def interrupt_fig5(spec: Path, out: Path, stage: str, *flags: str, group: bool = True) -> list[str]:
    """Start ``sumo-merge fig5`` in its own process group, wait for ``stage``, send SIGINT as
    a terminal's Ctrl-C does (to the whole group; ``group`` False: to the parent alone) and
    check that it stops: rc 130 within :data:`STOPPED_WITHIN_S`, one line and no traceback,
    no process of the group left, the experiment unfinished. Returns the runs started
    (``<agent>/seed_<k>``)."""
    process = subprocess.Popen(
        [sys.executable, "-m", "agents.cli", "fig5", str(spec), "--out-dir", str(out), *flags],
        cwd=spec.parent,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        deadline = time.monotonic() + 240.0
        while not _stage(out, stage):
            assert process.poll() is None, f"ended before {stage}: {process.communicate()}"
            assert time.monotonic() < deadline, f"never reached {stage}"
            time.sleep(0.02)
        sent = time.monotonic()
        if group:
            os.killpg(process.pid, signal.SIGINT)
        else:
            process.send_signal(signal.SIGINT)
        _, stderr = process.communicate(timeout=60.0)
        stopped_after = time.monotonic() - sent
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
            process.communicate()
    assert process.returncode == 130, stderr
    assert stopped_after < STOPPED_WITHIN_S, stopped_after
    assert "Traceback" not in stderr, stderr
    assert (
        stderr.splitlines()[-1]
        == "interrupted: the last checkpoint and the evaluation CSV are kept"
    )
    deadline = time.monotonic() + 10.0  # the forkserver and resource tracker follow the parent
    while _group_processes(process.pid) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not _group_processes(process.pid)
    assert not (out / "fig5.png").exists()  # stopped before its end
    return sorted(run.relative_to(out).as_posix() for run in out.glob("*/seed_*"))


def resume_and_compare(spec: Path, out: Path, undisturbed: Path, *flags: str) -> None:
    """``--resume`` finishes every run, with the undisturbed run's files and rows (the modelled
    clock: a resumed run continues exactly, ``agents.train``'s docstring)."""
    result = sumo_merge(
        "fig5",
        str(spec),
        "--out-dir",
        str(out),
        "--resume",
        *flags,
        cwd=spec.parent,
        timeout=300,
        limit_memory=False,
    )
    assert result.returncode == 0, result.stderr
    assert _run_files(out) == _run_files(undisturbed)
    assert not list(out.rglob("snapshots.discarded"))
    runs = sorted(p.relative_to(undisturbed).as_posix() for p in undisturbed.glob("*/seed_*"))
    assert len(runs) == 3
    for run in runs:
        pd.testing.assert_frame_equal(_rows(out / run), _rows(undisturbed / run))


@pytest.mark.sumo
@pytest.mark.parametrize(
    ("stage", "flags", "group"),
    [
        ("training", ("--workers", "2"), True),
        ("evaluating", ("--workers", "2"), True),
        ("training", ("--workers", "2"), False),
        ("evaluating", ("--workers", "1"), True),
    ],
    ids=["pool-training", "pool-evaluating", "pool-training-parent-only", "one-by-one-evaluating"],
)
def test_ctrl_c_stops_fig5_at_once_and_resume_finishes_it(
    tmp_path, undisturbed, stage, flags, group
):
    """Ctrl-C during training or snapshot evaluation, in the local pool or one run after the
    other (there, run 2 trains while run 1 is evaluated: both stages at once): fig5 exits 130
    within seconds, the runs not started never start, and --resume gives the undisturbed
    run's files and rows."""
    spec = tiny_spec(tmp_path, seeds="[0, 1, 2]", **INTERRUPT_SPEC)
    out = tmp_path / "out"
    started = interrupt_fig5(spec, out, stage, *flags, group=group)
    assert "dqn/seed_2" not in started  # queued behind two runs, never started
    assert not (out / "dqn/seed_2").exists()
    resume_and_compare(spec, out, undisturbed, *flags)


@pytest.mark.sumo
@pytest.mark.parametrize("stage", ["training", "evaluating"])
def test_ctrl_c_stops_fig5_on_ray_and_resume_finishes_it(tmp_path, undisturbed, stage):
    pytest.importorskip("ray")
    spec = tiny_spec(tmp_path, seeds="[0, 1, 2]", **INTERRUPT_SPEC)
    out = tmp_path / "out"
    interrupt_fig5(spec, out, stage, "--ray")
    resume_and_compare(spec, out, undisturbed, "--ray")


# ------------------------------------------------------------------------------ worker processes
def _fail_once_running(other: Path) -> None:
    """Fail as soon as the job that writes ``other`` runs."""
    deadline = time.monotonic() + 60.0
    while not other.exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    other.with_suffix(".failed").write_text(str(time.time()))
    raise ValueError("this run's settings are bad")


def _sleep_long(pid_file: Path) -> None:
    pid_file.write_text(str(os.getpid()))
    time.sleep(120.0)


def test_a_failed_worker_job_fails_the_call_and_stops_the_others(tmp_path):
    """The job's own exception (the worker's traceback as a note), raised at once: the job
    still running is stopped, the one not started never starts."""
    pid_file, never = tmp_path / "sleeper.pid", tmp_path / "never.pid"
    jobs = [
        ("[1/3] sleeper", functools.partial(_sleep_long, pid_file)),
        ("[2/3] failing", functools.partial(_fail_once_running, pid_file)),
        ("[3/3] queued", functools.partial(_sleep_long, never)),
    ]
    with pytest.raises(ValueError, match="this run's settings are bad") as failure:
        _run_in_workers(jobs, workers=2)
    returned = time.time()
    assert any("[2/3] failing, in its worker process:" in note for note in failure.value.__notes__)
    sleeper = int(pid_file.read_text())
    assert not psutil.pid_exists(sleeper)  # stopped and reaped, not left to sleep
    assert not never.exists()
    # stopped by its stop request, not killed after STOP_GRACE_S
    assert returned - float(pid_file.with_suffix(".failed").read_text()) < STOP_GRACE_S / 4


def _fail_at_length() -> None:
    raise ValueError("x" * 2**20)  # more than a pipe holds


def test_a_large_failure_comes_through_whichever_way_the_worker_is_waited_for():
    with pytest.raises(ValueError, match=r"^x{1048576}\n\[1/1\] large, in its worker process:"):
        _run_in_workers([("[1/1] large", _fail_at_length)], workers=1)
    worker = _Worker.start("[1/1] large", _fail_at_length)
    with pytest.raises(ValueError, match=r"^x{1048576}\n\[1/1\] large, in its worker process:"):
        worker.outcome()
