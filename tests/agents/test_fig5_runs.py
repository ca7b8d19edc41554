"""``sumo-merge fig5`` as a user meets it, in real subprocesses: absurd seed counts, runs the
summary leaves out, and Ctrl-C at every stage of an experiment."""

from __future__ import annotations

import resource
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from agents.config import MAX_SEEDS, DqnConfig, Fig5Config
from agents.records import EVAL_COLUMNS

REPO = Path(__file__).resolve().parents[2]
MEMORY_LIMIT_BYTES = 3 * 2**30
"""Address space a CLI subprocess of these tests may take: a billion seeds would need far more
(and a machine's whole memory without a limit)."""


def _limited_memory() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_LIMIT_BYTES, MEMORY_LIMIT_BYTES))


def sumo_merge(*args: str, cwd: Path, timeout: float = 120.0) -> subprocess.CompletedProcess:
    """``sumo-merge ARGS`` in a subprocess of limited memory; its rc, stdout and stderr."""
    return subprocess.run(
        [sys.executable, "-m", "agents.cli", *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=timeout,
        preexec_fn=_limited_memory,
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
