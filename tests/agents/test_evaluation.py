"""Policy snapshots: written during training, evaluated later in one or several processes, with
the same rows either way; a killed evaluation resumes where it stopped."""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pandas as pd
import pytest
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from agents.config import DqnConfig
from agents.diagnostics import evaluate_snapshots
from agents.dqn import build_dqn, make_flat_env
from agents.evaluation import SNAPSHOT_FORMAT_VERSION, PolicySnapshot, discard_snapshots
from agents.networks import GreedyQPolicy, NumpyMlp
from agents.records import EVAL_COLUMNS, CsvLog, snapshot_paths
from agents.train import train_dqn
from sumo_merge import ScenarioConfig

pytestmark = pytest.mark.sumo

MEASURED = [c for c in EVAL_COLUMNS if c != "eval_duration_s"]
"""Columns that do not depend on how long the evaluation took."""


def test_a_snapshot_round_trip_keeps_the_greedy_actions(tmp_path):
    env = make_flat_env(ScenarioConfig())
    try:
        model = build_dqn(env, DqnConfig(budget_s=None, budget_steps=100, net_arch=(32, 16)))
    finally:
        env.close()
    snapshot = PolicySnapshot(3, 1.5, 40, 40, 2, 2.0, (7, 8), GreedyQPolicy.from_model(model))
    loaded = PolicySnapshot.load(snapshot.save(tmp_path / "s.npz"))
    assert (loaded.index, loaded.seeds, loaded.training_time_s) == (3, (7, 8), 1.5)
    obs = np.random.default_rng(0).random((20, 12), dtype=np.float32)
    for o in obs:
        np.testing.assert_array_equal(loaded.policy.q_values(o), snapshot.policy.q_values(o))
    (tmp_path / "bad.npz").write_bytes(b"not a snapshot")
    with pytest.raises(ValueError, match=r"bad\.npz: not a policy snapshot"):
        PolicySnapshot.load(tmp_path / "bad.npz")


def _snapshot_of_random_net(seed: int = 0) -> PolicySnapshot:
    rng = np.random.default_rng(seed)
    layers = [
        ("linear", (rng.standard_normal((12, 8), dtype=np.float32), rng.random(8, np.float32))),
        ("leaky_relu", (np.float32(0.01),)),
        ("linear", (rng.standard_normal((8, 6), dtype=np.float32), rng.random(6, np.float32))),
    ]
    return PolicySnapshot(5, 1.0, 30, 30, 1, 1.5, (9,), GreedyQPolicy(NumpyMlp(layers)))


def test_a_snapshot_is_two_archive_members_and_a_version_1_file_still_loads(tmp_path):
    snapshot = _snapshot_of_random_net()
    path = snapshot.save(tmp_path / "v2.npz")
    with np.load(path) as data:
        assert sorted(data.files) == ["meta", "weights"]
        assert data["weights"].size == 12 * 8 + 8 + 8 * 6 + 6
        assert json.loads(str(data["meta"]))["format_version"] == SNAPSHOT_FORMAT_VERSION == 2

    # version 1, as the code before the packed format wrote it: an array per weight and bias
    meta = {
        "format_version": 1,
        "layers": [["linear", []], ["leaky_relu", [0.01]], ["linear", []]],
        "index": 5, "training_time_s": 1.0, "env_steps": 30, "agent_steps": 30,
        "episodes": 1, "wall_time_s": 1.5, "seeds": [9],
    }  # fmt: skip
    (w0, b0), _, (w2, b2) = (params for _, params in snapshot.policy.q_net.layers)
    np.savez(tmp_path / "v1.npz", w0=w0, b0=b0, w2=w2, b2=b2, meta=np.array(json.dumps(meta)))
    obs = np.random.default_rng(1).random((10, 12), dtype=np.float32)
    for loaded in (PolicySnapshot.load(path), PolicySnapshot.load(tmp_path / "v1.npz")):
        assert (loaded.index, loaded.seeds, loaded.wall_time_s) == (5, (9,), 1.5)
        for o in obs:
            np.testing.assert_array_equal(loaded.policy.q_values(o), snapshot.policy.q_values(o))


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"format_version": 3}, r"format_version 3, expected one of \(1, 2\)"),
        ({"layers": [["linear", [12, 8]]]}, r"weights: 158 values, the layers use 104"),
        ({"layers": [["linear", [12, 80]]]}, r"weights: 158 values, the layers need more"),
        ({"layers": [["softmax", []]]}, r"layer kind 'softmax'"),
    ],
)
def test_a_snapshot_whose_meta_does_not_fit_is_refused_naming_the_file(tmp_path, change, message):
    path = _snapshot_of_random_net().save(tmp_path / "s.npz")
    with np.load(path) as data:
        weights, meta = data["weights"], {**json.loads(str(data["meta"])), **change}
    np.savez(path, weights=weights, meta=np.array(json.dumps(meta)))
    with pytest.raises(ValueError, match=r"s\.npz: not a policy snapshot \(" + message):
        PolicySnapshot.load(path)


def test_snapshot_rows_do_not_depend_on_workers_and_resume_after_a_kill(tmp_path):
    run = tmp_path / "run"
    config = DqnConfig(budget_s=None, budget_steps=600, eval_every_s=0.05, eval_episodes=2)
    train_dqn(config, ScenarioConfig(), run)
    full = pd.read_csv(run / "eval.csv")
    assert len(full) == len(snapshot_paths(run)) >= 3
    assert full["agent_steps"].iloc[-1] == 600
    # TensorBoard: one point per row, at its env step, with its training time as the time
    events = EventAccumulator(str(run / "tb" / "eval"))
    events.Reload()
    finish = events.Scalars("eval/finish_rate")
    assert [e.step for e in finish] == full["env_steps"].tolist()
    assert [e.value for e in finish] == pytest.approx(full["finish_rate"].tolist())
    assert [e.wall_time for e in finish] == pytest.approx(full["training_time_s"].tolist())
    assert {"eval/collision_rate", "eval/return"} <= set(events.Tags()["scalars"])

    again = tmp_path / "again"
    shutil.copytree(run, again)
    log = CsvLog(again / "eval.csv", EVAL_COLUMNS)
    log.truncate(1)  # an evaluation killed after its first row
    assert evaluate_snapshots(again, limit=1) == 1
    assert evaluate_snapshots(again, workers=2) == len(full) - 2
    assert evaluate_snapshots(again) == 0  # nothing left
    pd.testing.assert_frame_equal(pd.read_csv(again / "eval.csv")[MEASURED], full[MEASURED])


def test_discarded_snapshots_are_deleted_not_left_beside_the_run(tmp_path):
    """A resumed run's snapshots from the lost model are deleted: no snapshots.discarded/."""
    folder = tmp_path / "run"
    for index in range(5):
        snapshot = dataclasses.replace(_snapshot_of_random_net(), index=index)
        snapshot.save(folder / "snapshots" / f"snapshot_{index:07d}.npz")
    assert discard_snapshots(folder, 3) == 3
    assert [p.name for p in snapshot_paths(folder)] == [f"snapshot_{i:07d}.npz" for i in range(3)]
    assert sorted(p.name for p in folder.iterdir()) == ["snapshots"]
    assert discard_snapshots(folder, 0) == 0 and snapshot_paths(folder) == []
    (folder / "snapshots" / "snapshot_0000009.npz").write_bytes(b"not a snapshot")
    with pytest.raises(ValueError, match=r"snapshot_0000009\.npz: not a policy snapshot"):
        discard_snapshots(folder, 0)
    assert (folder / "snapshots" / "snapshot_0000009.npz").is_file()


INTERRUPTED_EVALUATION = """
import functools, sys
from pathlib import Path
from agents.dqn import make_flat_env
from agents.evaluation import evaluate_snapshot_files
paths = sorted(Path(sys.argv[1]).glob("*.npz"))
try:
    for row in evaluate_snapshot_files(functools.partial(make_flat_env), paths, workers=2):
        print("row", flush=True)
except KeyboardInterrupt:
    print("interrupted", flush=True)
    sys.exit(130)
"""


def test_ctrl_c_stops_the_snapshot_workers_at_once_without_a_traceback(tmp_path):
    """Ctrl-C reaches the whole process group: the pool's workers leave it to the parent, which
    terminates them; nothing is left running and no worker prints a traceback."""
    folder = tmp_path / "snapshots"
    for index in range(40):
        snapshot = dataclasses.replace(
            _snapshot_of_random_net(), index=index, seeds=tuple(range(10 * index, 10 * index + 5))
        )
        snapshot.save(folder / f"snapshot_{index:07d}.npz")
    process = subprocess.Popen(
        [sys.executable, "-c", INTERRUPTED_EVALUATION, str(folder)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        assert process.stdout.readline() == "row\n"  # the workers are evaluating
        sent = time.monotonic()
        os.killpg(process.pid, signal.SIGINT)
        out, err = process.communicate(timeout=60.0)
        stopped_after = time.monotonic() - sent
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
            process.communicate()
    assert process.returncode == 130 and out.splitlines()[-1] == "interrupted", (out, err)
    assert stopped_after < 10.0 and "Traceback" not in err, err
    assert len(out.splitlines()) < 40  # stopped before the end
    deadline = time.monotonic() + 10.0
    while time.monotonic() < deadline:
        try:
            os.killpg(process.pid, 0)  # any process of the group still alive?
        except ProcessLookupError:
            break
        time.sleep(0.1)
    else:
        pytest.fail("processes of the evaluation are left running after Ctrl-C")
