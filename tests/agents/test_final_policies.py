"""Committed runs keep their final policy as policy.npz (the snapshot format) instead of SB3's
model.zip: it drives exactly as the model did, and every command that reads a run reads it."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from agents.behaviour import behaviour_episodes
from agents.config import DqnConfig
from agents.records import MODEL_FILE, POLICY_FILE
from agents.train import train_dqn
from sumo_merge import ScenarioConfig

pytestmark = pytest.mark.sumo

REPOSITORY = Path(__file__).resolve().parents[2]
R2 = REPOSITORY / "docs" / "results" / "r2-paper-on-authors-traffic"
COMPARED = ["seed", "reward", "steps", "finished", "collision", "merged", "merge_x_m"]


@pytest.mark.parametrize("kind", ["dqn", "hrl"])
def test_a_committed_runs_policy_drives_its_committed_behaviour_episodes(kind, tmp_path):
    """R2's committed behaviour table, episode for episode, from the run's policy.npz alone."""
    committed = pd.read_csv(R2 / "behaviour" / "behaviour_episodes.csv")
    name = f"docs/results/r2-paper-on-authors-traffic/{kind}/seed_0"
    expected = committed[committed["run"] == name].head(3)
    assert len(expected) == 3, "the committed table lists the run"
    run = tmp_path / kind / "seed_0"
    shutil.copytree(R2 / kind / "seed_0", run)
    if (run / MODEL_FILE).is_file():  # not converted yet in this checkout: convert it here
        script = REPOSITORY / "scripts" / "export_final_policies.py"
        subprocess.run([sys.executable, str(script), str(tmp_path), "--delete-models"], check=True)
    assert (run / POLICY_FILE).is_file() and not (run / MODEL_FILE).exists()
    got = behaviour_episodes([run], episodes=3, seed=int(expected["seed"].iloc[0]))
    pd.testing.assert_frame_equal(
        got[COMPARED].reset_index(drop=True), expected[COMPARED].reset_index(drop=True)
    )


def test_training_writes_the_final_policy_beside_the_model(tmp_path):
    config = DqnConfig(budget_s=None, budget_steps=200, buffer_size=5_000, eval_every_s=1000.0)
    train_dqn(config, ScenarioConfig(), tmp_path / "run", evaluate_now=False)
    policy = tmp_path / "run" / POLICY_FILE
    assert policy.is_file() and (tmp_path / "run" / MODEL_FILE).is_file()
    with np.load(policy, allow_pickle=False) as data:
        assert set(data.files) == {"weights", "meta"}
    assert policy.stat().st_size < 60_000
