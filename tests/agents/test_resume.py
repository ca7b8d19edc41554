"""Exact resume: a run killed (SIGKILL) after a checkpoint and resumed ends with the weights and
rows of the same run never stopped, for every trainer (real SB3, real libsumo)."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pandas as pd
import pytest
import torch

from agents.checkpoints import load_from_zip_file

pytestmark = pytest.mark.sumo

TRAINERS = {
    "dqn": """
        from agents.config import DqnConfig
        from agents.train import train_dqn
        config = DqnConfig(budget_s=None, budget_steps=3000, buffer_size=20_000,
                           checkpoint_every_s=0.3, eval_every_s=0.5, eval_episodes=1,
                           eval_seeds="same")
        train_dqn(config, ScenarioConfig(), out, resume=resume)
    """,
    "dqn-modelled": """
        from agents.config import DqnConfig
        from agents.train import train_dqn
        config = DqnConfig(budget_s=2.0, training_clock="modelled", buffer_size=20_000,
                           checkpoint_every_s=1.0, eval_every_s=0.25, eval_episodes=1)
        train_dqn(config, ScenarioConfig(), out, resume=resume)
    """,
    "hrl": """
        from agents.config import HrlConfig
        from agents.train import train_hrl
        config = HrlConfig(skill_set="paper-randomised", budget_s=None, budget_steps=400,
                           buffer_size=20_000, checkpoint_every_s=0.3, eval_every_s=0.5,
                           eval_episodes=1, eval_seeds="same")
        train_hrl(config, ScenarioConfig(), out, resume=resume)
    """,
    "skills": """
        from agents.config import DiaynConfig
        from agents.train import train_skills
        config = DiaynConfig(learning_starts_steps=100, batch_size=64, n_skills=3,
                             checkpoint_every_episodes=1, n_envs=N_ENVS)
        train_skills(config, ScenarioConfig(), out, total_steps=TOTAL, resume=resume)
    """,
}


def _child(trainer: str, **values: int) -> str:
    body = textwrap.dedent(TRAINERS[trainer])
    for name, value in values.items():
        body = body.replace(name, str(value))
    head = "import sys\nfrom sumo_merge import ScenarioConfig\n"
    return head + "out, resume = sys.argv[1], len(sys.argv) > 2\n" + body


def _run(code: str, out: Path, *extra: str) -> None:
    subprocess.run([sys.executable, "-c", code, str(out), *extra], check=True, timeout=300)


def _kill_after_checkpoint_at(code: str, out: Path, steps: int) -> int:
    """Start the run, SIGKILL it once a checkpoint of at least ``steps`` is written; returns the
    checkpoint's step count."""
    child = subprocess.Popen(
        [sys.executable, "-c", code, str(out)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    state = out / "checkpoint.json"
    try:
        deadline = time.monotonic() + 240
        while True:
            if state.is_file():
                written = json.loads(state.read_text())
                if written["num_timesteps"] >= steps:
                    child.send_signal(signal.SIGKILL)
                    child.wait()
                    return int(written["num_timesteps"])
            assert child.poll() is None, "the run ended before the checkpoint it was to die at"
            assert time.monotonic() < deadline
            time.sleep(0.005)
    finally:
        child.kill()
        child.wait()


def _weights(path: Path) -> dict[str, torch.Tensor]:
    _, params, _ = load_from_zip_file(path, device="cpu", load_data=False)
    return {
        f"{module}.{name}": value
        for module, state in params.items()
        if not module.endswith("optimizer")
        for name, value in state.items()
    }


def _assert_same_weights(a: Path, b: Path) -> None:
    wa, wb = _weights(a), _weights(b)
    assert wa.keys() == wb.keys()
    different = [name for name in wa if not torch.equal(wa[name], wb[name])]
    assert not different, f"weights differ after resume: {different}"


@pytest.mark.parametrize(("trainer", "kill_at"), [("dqn", 1500), ("hrl", 150)])
def test_a_killed_dqn_run_resumes_to_the_straight_runs_weights(tmp_path, trainer, kill_at):
    code = _child(trainer)
    _run(code, tmp_path / "straight")
    killed = tmp_path / "killed"
    at = _kill_after_checkpoint_at(code, killed, kill_at)
    assert not json.loads((killed / "checkpoint.json").read_text())["run"]["complete"]
    _run(code, killed, "resume")
    final = json.loads((killed / "checkpoint.json").read_text())
    assert final["run"]["complete"] and final["num_timesteps"] > at
    _assert_same_weights(tmp_path / "straight" / "model.zip", killed / "model.zip")
    # The final evaluation (same weights, same episodes: the evaluation schedule follows CPU
    # time, so the episodes are one set for every evaluation) gives the same outcome.
    outcome = ["env_steps", "agent_steps", "episodes", "mean_episode_reward", "finish_rate"]
    straight = pd.read_csv(tmp_path / "straight" / "eval.csv")
    resumed = pd.read_csv(killed / "eval.csv")
    pd.testing.assert_series_equal(  # (the rows' counts differ: CPU time sets the schedule)
        straight[outcome].iloc[-1], resumed[outcome].iloc[-1], check_names=False
    )


@pytest.mark.parametrize("n_envs", [1, 2])
def test_killed_skill_training_resumes_to_the_straight_runs_weights_and_log(tmp_path, n_envs):
    total = 1400 * n_envs
    code = _child("skills", N_ENVS=n_envs, TOTAL=total)
    _run(code, tmp_path / "straight")
    killed = tmp_path / "killed"
    _kill_after_checkpoint_at(code, killed, total // 2)
    _run(code, killed, "resume")
    _assert_same_weights(tmp_path / "straight" / "checkpoint.zip", killed / "checkpoint.zip")
    for name in ("actor.pt", "discriminator.pt"):
        a = torch.load(tmp_path / "straight" / "skill_set" / name, weights_only=True)
        b = torch.load(killed / "skill_set" / name, weights_only=True)
        assert all(torch.equal(a[k], b[k]) for k in a)
    straight = pd.read_csv(tmp_path / "straight" / "training_log.csv")
    resumed = pd.read_csv(killed / "training_log.csv")
    assert len(straight) >= 3
    pd.testing.assert_frame_equal(
        straight.drop(columns="wall_time_s"), resumed.drop(columns="wall_time_s")
    )


def test_a_killed_run_on_the_modelled_clock_resumes_to_the_same_rows(tmp_path):
    """On the modelled clock the evaluation schedule is work, not seconds: every row of the
    resumed run is the straight run's, an evaluation due at the checkpoint's own step included
    (the checkpoint at 1 s, evaluations every 0.25 s)."""
    code = _child("dqn-modelled")
    _run(code, tmp_path / "straight")
    killed = tmp_path / "killed"
    _kill_after_checkpoint_at(code, killed, 1)
    _run(code, killed, "resume")
    _assert_same_weights(tmp_path / "straight" / "model.zip", killed / "model.zip")
    measured = ["training_time_s", "env_steps", "agent_steps", "episodes", "finish_rate"]
    straight = pd.read_csv(tmp_path / "straight" / "eval.csv")[measured]
    pd.testing.assert_frame_equal(straight, pd.read_csv(killed / "eval.csv")[measured])
