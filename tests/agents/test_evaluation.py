"""Policy snapshots: written during training, evaluated later in one or several processes, with
the same rows either way; a killed evaluation resumes where it stopped."""

from __future__ import annotations

import shutil

import numpy as np
import pandas as pd
import pytest

from agents.config import DqnConfig
from agents.diagnostics import evaluate_snapshots
from agents.dqn import build_dqn, make_flat_env
from agents.evaluation import PolicySnapshot
from agents.networks import GreedyQPolicy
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


def test_snapshot_rows_do_not_depend_on_workers_and_resume_after_a_kill(tmp_path):
    run = tmp_path / "run"
    config = DqnConfig(budget_s=None, budget_steps=600, eval_every_s=0.05, eval_episodes=2)
    train_dqn(config, ScenarioConfig(), run)
    full = pd.read_csv(run / "eval.csv")
    assert len(full) == len(snapshot_paths(run)) >= 3
    assert full["agent_steps"].iloc[-1] == 600

    again = tmp_path / "again"
    shutil.copytree(run, again)
    log = CsvLog(again / "eval.csv", EVAL_COLUMNS)
    log.truncate(1)  # an evaluation killed after its first row
    assert evaluate_snapshots(again, limit=1) == 1
    assert evaluate_snapshots(again, workers=2) == len(full) - 2
    assert evaluate_snapshots(again) == 0  # nothing left
    pd.testing.assert_frame_equal(pd.read_csv(again / "eval.csv")[MEASURED], full[MEASURED])
