"""DIAYN collected in a second process (agents.skill_collector): the authors' ratio of gradient
steps to transitions kept exactly, the bounded staleness of the collecting actor, the same
transitions as the inline run wherever the schedules give the same actor, reproducible seeded
runs, resume refused, Ctrl-C stopping both processes. Real libsumo (in the collector process),
real SB3 and torch, tiny budgets."""

from __future__ import annotations

import dataclasses
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import psutil
import pytest
import torch

from agents.cli import main
from agents.config import DiaynConfig
from agents.diayn import build_diayn, make_skill_env, make_skill_vec_env
from agents.records import TRAINING_LOG_FILE
from agents.skill_collector import CollectorVecEnv
from agents.train import train_skills
from sumo_merge import ScenarioConfig

pytestmark = pytest.mark.sumo  # SUMO runs in the collector process (and inline in this one)

TINY = DiaynConfig(learning_starts_steps=64, batch_size=32, seed=3)
"""Training from 64 stored transitions, 4 gradient steps of 32 every 16 transitions."""
STEPS = 400


def _learn(config: DiaynConfig, steps: int):
    """A DIAYN model of ``config`` after ``learn(steps)``, and its (closed) training env."""
    env = make_skill_vec_env(config, ScenarioConfig())
    try:
        model = build_diayn(config, env)
        model.learn(total_timesteps=steps)
    finally:
        env.close()
    return model, env


def _expected_updates(config: DiaynConfig, steps: int) -> int:
    """SB3's count: ``gradient_steps`` after every rollout of ``train_freq`` transitions that
    ends past ``learning_starts`` (learn(steps) collects whole rollouts up to ``steps``)."""
    ends = range(config.train_freq, steps + 1, config.train_freq)
    return config.gradient_steps * sum(end > config.learning_starts_steps for end in ends)


@pytest.mark.parametrize(
    ("random_warmup", "lead"),
    [(True, 1), (False, 1), (False, 3)],
    ids=["warm-up", "policy-from-start", "policy-from-start-lead-3"],
)
def test_the_process_collector_keeps_the_ratio_the_bound_and_the_inline_transitions(
    random_warmup, lead
):
    """The same gradient steps per transition as the inline run (and SB3's count), each block
    acted by an actor at most ``lead`` training phases old (and exactly that once training runs),
    and, until the first block the two schedules act with different actors, the very
    transitions of the inline run: the collector acts as DIAYN's inline ``_sample_action`` does
    (SB3's warm-up, or the policy's squashed Gaussian with the same seeded draws)."""
    config = dataclasses.replace(TINY, random_warmup=random_warmup)
    inline, _ = _learn(config, STEPS)
    process_config = dataclasses.replace(config, collector="process", collector_lead_blocks=lead)
    process, env = _learn(process_config, STEPS)
    assert isinstance(env, CollectorVecEnv)
    assert process.num_timesteps == inline.num_timesteps == STEPS
    assert process._n_updates == inline._n_updates == _expected_updates(config, STEPS) > 0
    trained = STEPS - config.learning_starts_steps
    assert process._n_updates / trained == pytest.approx(
        config.gradient_steps / config.train_freq, rel=0.1
    )
    assert env.blocks_received == STEPS // config.train_freq
    assert env.lead_blocks == lead
    assert env.staleness_limit_updates == lead * config.gradient_steps
    assert env.max_staleness_updates == lead * config.gradient_steps  # reached, never exceeded
    # Blocks up to the first training phase (the block ending past learning_starts) are acted
    # by the initial actor in both schedules; the next one inline by the trained actor.
    same = (config.learning_starts_steps // config.train_freq + 1) * config.train_freq
    buffers = inline.replay_buffer, process.replay_buffer
    for name in ("observations", "actions", "next_observations", "rewards", "dones", "timeouts"):
        a, b = (getattr(buffer, name)[:STEPS] for buffer in buffers)
        np.testing.assert_array_equal(a[:same], b[:same], err_msg=name)
    assert not np.array_equal(buffers[0].actions[same:STEPS], buffers[1].actions[same:STEPS])


def _run(out: Path, config: DiaynConfig):
    return train_skills(config, ScenarioConfig(), out, total_steps=STEPS)


@pytest.fixture(scope="module")
def process_runs(tmp_path_factory):
    """Two process-collector runs of one seed."""
    config = dataclasses.replace(TINY, collector="process")
    root = tmp_path_factory.mktemp("process_runs")
    return config, [(root / name, _run(root / name, config)) for name in ("a", "b")]


def test_two_process_runs_of_one_seed_are_identical(process_runs):
    """The lock-step hand-off is by counts, not timing: the same log and the same weights."""
    _, [(out_a, skills_a), (out_b, skills_b)] = process_runs
    log_a, log_b = (pd.read_csv(out / TRAINING_LOG_FILE) for out in (out_a, out_b))
    assert len(log_a) >= 2
    pd.testing.assert_frame_equal(
        log_a.drop(columns="wall_time_s"), log_b.drop(columns="wall_time_s")
    )
    for net in ("actor", "discriminator"):
        a, b = (getattr(s, net).state_dict() for s in (skills_a, skills_b))
        assert all(torch.equal(a[k], b[k]) for k in a), net
    training = skills_a.metadata["training"]
    assert training["collector"] == "process"
    assert training["gradient_steps"] == skills_b.metadata["training"]["gradient_steps"] > 0
    assert training["max_actor_staleness_updates"] == TINY.gradient_steps


def test_resuming_a_process_run_is_refused_in_one_line(process_runs, capsys):
    config, [(out, _), _] = process_runs
    with pytest.raises(ValueError, match="collector = 'process' cannot be resumed"):
        train_skills(config, ScenarioConfig(), out, total_steps=2 * STEPS, resume=True)
    for collector in ("process", "inline"):  # inline: its checkpoint says process
        with pytest.raises(SystemExit) as exit_info:
            main(
                ["train-skills", "--out-dir", str(out), "--resume", "--collector", collector]
                + ["--total-steps", str(2 * STEPS), "--no-diagnostics", "--no-progress"]
            )
        err = capsys.readouterr().err
        assert exit_info.value.code == 2, err
        assert "cannot be resumed" in err and str(out) in err, err
        assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err


def test_a_process_collector_needs_one_env_and_leads_by_1_to_4_blocks(capsys):
    assert DiaynConfig(collector="process", collector_lead_blocks=4).collector_lead_blocks == 4
    with pytest.raises(ValueError, match=r"collector_lead_blocks = 5: expected an integer in"):
        DiaynConfig(collector="process", collector_lead_blocks=5)
    with pytest.raises(ValueError, match=r"collector_lead_blocks = 0: expected an integer in"):
        DiaynConfig(collector="process", collector_lead_blocks=0)
    with pytest.raises(ValueError, match=r"collector_lead_blocks = 2: expected 1 with collector"):
        DiaynConfig(collector_lead_blocks=2)
    with pytest.raises(ValueError, match=r"DiaynConfig.n_envs = 2: expected 1 with collector"):
        DiaynConfig(collector="process", n_envs=2)
    with pytest.raises(ValueError, match=r"DiaynConfig.collector = 'thread': expected one of"):
        DiaynConfig(collector="thread")
    with pytest.raises(SystemExit) as exit_info:
        main(["train-skills", "--out-dir", "unused", "--collector", "process", "--n-envs", "2"])
    err = capsys.readouterr().err
    assert exit_info.value.code == 2 and "Traceback" not in err, err
    assert len(err.strip().splitlines()) == 1 and "collector" in err, err


def _missing_network_env():
    """An env factory failing as a bad input does (run in the collector process)."""
    raise FileNotFoundError("/nowhere/road.net.xml: no such network")


def test_a_failing_collector_raises_its_own_error_in_the_learner():
    """The collector's exception reaches the learner as itself (bad input stays a one-line
    error of the CLI), with the collector's traceback as a note; the collector is gone."""
    probe = make_skill_env(TINY, ScenarioConfig())
    spaces = probe.observation_space, probe.action_space
    probe.close()
    env = CollectorVecEnv(
        _missing_network_env, *spaces, seed=0, learning_starts=0, random_warmup=True
    )
    try:
        with pytest.raises(FileNotFoundError, match="no such network") as error:
            env.reset()
        assert "in the skill collector process" in "".join(error.value.__notes__)
    finally:
        env.close()
    assert not psutil.pid_exists(env.collector_pid) or (
        psutil.Process(env.collector_pid).status() == psutil.STATUS_ZOMBIE
    )


def _group_processes(group: int) -> list[psutil.Process]:
    alive = []
    for process in psutil.process_iter():
        try:
            if os.getpgid(process.pid) == group and process.status() != psutil.STATUS_ZOMBIE:
                alive.append(process)
        except (ProcessLookupError, psutil.NoSuchProcess):
            pass
    return alive


def test_ctrl_c_stops_the_learner_and_the_collector_within_seconds(tmp_path):
    out = tmp_path / "run"
    process = subprocess.Popen(
        [sys.executable, "-m", "agents.cli", "train-skills", "--out-dir", str(out)]
        + ["--collector", "process", "--learning-starts-steps", "64", "--batch-size", "32"]
        + ["--total-steps", "1000000", "--no-diagnostics", "--no-progress"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        deadline = time.monotonic() + 120.0
        log = out / TRAINING_LOG_FILE
        while not (log.is_file() and len(log.read_text().splitlines()) >= 3):  # training
            assert process.poll() is None, process.communicate()
            assert time.monotonic() < deadline, "no episode logged"
            time.sleep(0.05)
        # the CLI, the forkserver and the collector (its child) at least
        assert len(_group_processes(process.pid)) >= 3, "no collector process"
        sent = time.monotonic()
        os.killpg(process.pid, signal.SIGINT)
        _, err = process.communicate(timeout=60.0)
        stopped_after = time.monotonic() - sent
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
            process.communicate()
    assert process.returncode == 130, err
    assert stopped_after < 10.0, stopped_after
    assert "Traceback" not in err, err
    deadline = time.monotonic() + 10.0  # the forkserver follows the parent
    while _group_processes(process.pid) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not _group_processes(process.pid)
