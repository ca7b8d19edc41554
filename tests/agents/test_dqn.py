"""The flat DQN: the paper's network and settings, epsilon and learning start by steps and by
training time, save/load, and a killed run resumed (real SB3, real libsumo)."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pandas as pd
import pytest
import torch
from stable_baselines3 import DQN
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.logger import configure

from agents.callbacks import TimeBudgetCallback, TrainingTracker
from agents.checkpoints import read_sb3_data
from agents.clock import TrainingClock, TrainingCounters
from agents.config import DqnConfig, HrlConfig, apply_profiles
from agents.diagnostics import evaluate
from agents.dqn import LEARNING_NOT_STARTED, BudgetDQN, build_dqn, make_flat_env
from agents.networks import GreedyQPolicy
from agents.train import train_dqn
from sumo_merge import EPISODE_COLUMNS, ScenarioConfig
from tests.conftest import Advance, FakeTime

pytestmark = pytest.mark.sumo


class Record(BaseCallback):
    """At each step: (num_timesteps, clock seconds, epsilon, gradient updates so far).

    SB3 updates epsilon after the callbacks of a step, so the epsilon seen at step n is the one
    computed after step n - 1, from the clock reading of that moment, which is what ``seconds``
    holds when this callback runs before the one advancing the fake time.
    """

    def __init__(self, clock: TrainingClock | None = None) -> None:
        super().__init__()
        self.clock = clock
        self.rows: list[tuple[int, float, float, int]] = []

    def _on_step(self) -> bool:
        seconds = self.clock.elapsed_s if self.clock is not None else math.nan
        m = self.model
        self.rows.append((m.num_timesteps, seconds, m.exploration_rate, m._n_updates))
        return True


def linear_eps(fraction_used: float) -> float:
    """The paper's schedule: 1 -> 0.05 linearly over the first 35 % of the budget."""
    return 0.05 if fraction_used > 0.35 else 1.0 + fraction_used * (0.05 - 1.0) / 0.35


@pytest.fixture
def flat_env():
    env = make_flat_env(ScenarioConfig())
    yield env
    env.close()


def test_config_validation_names_the_field():
    with pytest.raises(ValueError, match="budget_s"):
        DqnConfig(budget_s=10.0, budget_steps=100)
    with pytest.raises(ValueError, match="learning_rate"):
        DqnConfig(learning_rate=-1e-3)
    with pytest.raises(ValueError, match="exploration_fraction"):
        DqnConfig(exploration_fraction=0.0)
    with pytest.raises(ValueError, match="learning_starts_fraction"):
        DqnConfig(learning_starts_fraction=1.0)
    with pytest.raises(ValueError, match="action_variant"):
        DqnConfig(action_variant="other")
    with pytest.raises(ValueError, match="unknown field"):
        DqnConfig.from_dict({"gama": 0.9})
    config = HrlConfig(skill_set="skills", budget_s=None, budget_steps=1000)
    assert HrlConfig.from_dict(json.loads(json.dumps(config.to_dict()))) == config
    with pytest.raises(ValueError, match="steps_per_skill"):
        HrlConfig(skill_set="skills", steps_per_skill=0)


def test_q_network_is_the_papers(flat_env):
    model = build_dqn(flat_env, DqnConfig(seed=3))
    layers = list(model.q_net.q_net)
    linears = [m for m in layers if isinstance(m, torch.nn.Linear)]
    assert [(m.in_features, m.out_features) for m in linears] == [
        (12, 64),
        (64, 64),
        (64, 64),
        (64, 6),
    ]
    activations = [m for m in layers if not isinstance(m, torch.nn.Linear)]
    assert len(activations) == 3
    assert all(isinstance(m, torch.nn.LeakyReLU) and m.negative_slope == 0.01 for m in activations)
    for m in linears:  # Xavier normal, gain 1: std = sqrt(2 / (fan_in + fan_out)); zero biases
        w = m.weight.detach().numpy()
        expected = math.sqrt(2.0 / (m.in_features + m.out_features))
        assert abs(w.std() / expected - 1.0) < 0.12
        assert abs(w.mean()) < 0.1 * expected
        assert not m.bias.detach().numpy().any()
    for online, target in zip(
        model.q_net.state_dict().values(), model.q_net_target.state_dict().values(), strict=True
    ):
        assert torch.equal(online, target)


def test_hyperparameters_are_the_papers(flat_env):
    model = build_dqn(flat_env, DqnConfig(budget_s=None, budget_steps=20_000))
    assert isinstance(model, DQN)
    assert model.learning_rate == 0.9e-3
    assert model.policy.optimizer.param_groups[0]["lr"] == 0.9e-3
    assert model.batch_size == 512
    assert model.buffer_size == 1_000_000 and model.replay_buffer.buffer_size == 1_000_000
    assert model.gamma == 0.98
    assert model.tau == 1.0
    assert model.target_update_interval == 256
    assert (model.train_freq.frequency, model.train_freq.unit.value) == (16, "step")
    assert model.gradient_steps == 8
    assert model.exploration_initial_eps == 1.0 and model.exploration_final_eps == 0.05
    assert model.exploration_fraction == 0.35
    assert model.learning_starts == 2_000
    assert model.seed == 0 and model.device.type == "cpu"
    timed = build_dqn(flat_env, DqnConfig())
    assert timed.time_budget_s == 200.0 and timed.learning_starts == LEARNING_NOT_STARTED


def test_the_authors_profile_builds_their_stored_models(flat_env):
    """As stored in their model zips: [128, 128, 64] ReLU, lr 1e-3, batch 128, buffer 1e5, 8
    gradient steps every 32, epsilon 1 -> 0.07 over 30 % of 500,000 steps, learning from 50,000."""
    config = DqnConfig(**apply_profiles(DqnConfig, {"profile": "authors"}))
    model = build_dqn(flat_env, config)
    linears = [m for m in model.q_net.q_net if isinstance(m, torch.nn.Linear)]
    assert [m.out_features for m in linears] == [128, 128, 64, 6]
    assert any(isinstance(m, torch.nn.ReLU) for m in model.q_net.q_net)
    assert not any(isinstance(m, torch.nn.LeakyReLU) for m in model.q_net.q_net)
    assert (model.learning_rate, model.batch_size, model.buffer_size) == (1e-3, 128, 100_000)
    assert (model.train_freq.frequency, model.gradient_steps) == (32, 8)
    assert model.exploration_final_eps == 0.07 and model.exploration_fraction == 0.3
    assert model.learning_starts == 50_000 and model.time_budget_s is None
    model.set_logger(configure(None, []))
    model._update_current_progress_remaining(75_000, 10**15)  # half the decay, any budget
    model._on_step()
    assert model.exploration_rate == pytest.approx(1.0 + 0.5 * (0.07 - 1.0))
    hrl = HrlConfig(skill_set="s", **apply_profiles(HrlConfig, {"profile": "authors"}))
    assert int(hrl.learning_starts_fraction * hrl.schedule_steps) == 5_781
    timed = apply_profiles(DqnConfig, {"profile": "authors", "eval_protocol": "authors"})
    assert (timed["budget_s"], timed["eval_every_s"], timed["eval_seeds"]) == (400, 4.0, "fresh")
    with pytest.raises(ValueError, match="profile = 'mine': expected one of"):
        apply_profiles(DqnConfig, {"profile": "mine"})


def test_foreach_adam_trains_bitwise_as_the_per_tensor_loop(flat_env):
    """The DQN's Adam runs torch's foreach implementation; trained on the same seed with the
    per-tensor loop (torch's own choice on the CPU) it ends at exactly the same parameters."""
    config = DqnConfig(budget_s=None, budget_steps=600, buffer_size=10_000, seed=3)
    params = {}
    for foreach in (True, False):
        model = build_dqn(flat_env, config)
        groups = model.policy.optimizer.param_groups
        assert all(group["foreach"] for group in groups)
        for group in groups:
            group["foreach"] = foreach
        model.learn(600)
        assert model._n_updates > 100
        params[foreach] = [p.detach().clone() for p in model.policy.parameters()]
    assert all(torch.equal(a, b) for a, b in zip(params[True], params[False], strict=True))
    assert not torch.equal(params[True][0], build_dqn(flat_env, config).q_net.q_net[0].weight)


def test_epsilon_and_learning_start_over_a_step_budget(flat_env):
    model = build_dqn(flat_env, DqnConfig(budget_s=None, budget_steps=400, buffer_size=10_000))
    model.set_logger(configure(None, []))  # SB3's _on_step logs epsilon
    for steps_done, expected in ((0, 1.0), (70, 0.525), (140, 0.05), (300, 0.05)):
        model._update_current_progress_remaining(steps_done, 400)
        model._on_step()
        assert model.exploration_rate == pytest.approx(expected)
    model = build_dqn(flat_env, DqnConfig(budget_s=None, budget_steps=400, buffer_size=10_000))
    record = Record()
    model.learn(400, callback=record)
    eps = {n - 1: e for n, _, e, _ in record.rows}  # epsilon after n - 1 steps
    assert eps[70] == pytest.approx(0.525)  # 17.5 % of the budget
    for k in range(1, 400):
        assert eps[k] == pytest.approx(linear_eps(k / 400))
    assert all(eps[k] == pytest.approx(0.05) for k in range(140, 400))
    assert model.learning_starts == 40
    first_update = min(n for n, _, _, updates in record.rows if updates > 0)
    assert 40 < first_update <= 40 + 16 + 1  # SB3 trains after the first rollout past the start


def test_epsilon_and_learning_start_follow_training_time(flat_env):
    fake = FakeTime()
    clock = TrainingClock(time_fn=fake)
    model = build_dqn(flat_env, DqnConfig(budget_s=10.0, buffer_size=10_000), clock=clock)
    model.set_logger(configure(None, []))
    model._update_current_progress_remaining(0, 1)  # before any training time: epsilon 1
    model._on_step()
    assert model.exploration_rate == 1.0
    record = Record(clock)
    callbacks = [
        TrainingTracker(clock, TrainingCounters()),
        record,
        Advance(fake, 0.125),
        TimeBudgetCallback(clock, 10.0),
    ]
    model.learn(10**9, callback=CallbackList(callbacks))
    assert model.num_timesteps == 80  # 10 s of training time at 0.125 s per step
    by_time = {seconds: e for n, seconds, e, _ in record.rows if n > 1}
    assert by_time[1.75] == pytest.approx(0.525)  # 17.5 % of the budget's seconds
    for seconds, e in by_time.items():
        assert e == pytest.approx(linear_eps(seconds / 10.0))
    assert by_time[3.5] == pytest.approx(0.05) and by_time[9.875] == pytest.approx(0.05)
    # Learning starts at the first step with 1 s (10 %) of training time: step 8.
    assert model.learning_starts == 8
    assert all(updates == 0 for n, _, _, updates in record.rows if n <= 8)
    assert model._n_updates > 0


def test_save_load_gives_the_same_greedy_actions(flat_env, tmp_path):
    config = DqnConfig(budget_s=None, budget_steps=256, buffer_size=10_000)
    model = build_dqn(flat_env, config)
    model.learn(256)
    model.save(tmp_path / "model.zip")
    loaded = BudgetDQN.load_for_inference(tmp_path / "model.zip", flat_env, config)
    space = flat_env.observation_space
    space.seed(7)
    observations = np.stack([space.sample() for _ in range(50)])
    before, _ = model.predict(observations, deterministic=True)
    after, _ = loaded.predict(observations, deterministic=True)
    assert np.array_equal(before, after)
    greedy = GreedyQPolicy.from_model(loaded)
    assert [greedy(o) for o in observations] == before.tolist()
    assert len(set(before.tolist())) >= 1


CHILD = textwrap.dedent(
    """
    import sys
    from agents.train import train_dqn
    from agents.config import DqnConfig
    from sumo_merge import ScenarioConfig

    config = DqnConfig(budget_s=None, budget_steps=3000, buffer_size=20_000,
                       checkpoint_every_s=0.3, eval_every_s=0.1, eval_episodes=1,
                       evaluation=sys.argv[2])
    train_dqn(config, ScenarioConfig(), sys.argv[1])
    """
)


def _kill_at_first_checkpoint(out, evaluation: str) -> None:
    child = subprocess.Popen(
        [sys.executable, "-c", CHILD, str(out), evaluation], stderr=subprocess.DEVNULL
    )
    try:
        deadline = time.monotonic() + 40
        while not (out / "checkpoint.json").is_file():
            assert child.poll() is None, "the training process ended before its first checkpoint"
            assert time.monotonic() < deadline
            time.sleep(0.01)
        child.send_signal(signal.SIGKILL)
    finally:
        child.kill()
        child.wait()


KILLED_CONFIG = {
    "budget_s": None,
    "budget_steps": 3000,
    "buffer_size": 20_000,
    "checkpoint_every_s": 0.3,
    "eval_every_s": 0.1,
    "eval_episodes": 1,
}


def test_killed_run_resumes_its_step_count_and_rows(tmp_path):
    out = tmp_path / "run"
    config = DqnConfig(**KILLED_CONFIG, evaluation="inline")
    _kill_at_first_checkpoint(out, "inline")
    state = json.loads((out / "checkpoint.json").read_text())
    assert not state["run"]["complete"]
    at_checkpoint = state["num_timesteps"]
    assert 0 < at_checkpoint < 3000
    old_rows = pd.read_csv(out / "eval.csv")
    assert len(old_rows) >= state["run"]["eval_rows"] >= 1
    with pytest.raises(FileExistsError, match="resume=True"):
        train_dqn(config, ScenarioConfig(), out)
    with pytest.raises(ValueError, match="gamma"):
        train_dqn(DqnConfig(**{**config.to_dict(), "gamma": 0.9}), ScenarioConfig(), out, True)

    model_path = train_dqn(config, ScenarioConfig(), out, resume=True)

    final = json.loads((out / "checkpoint.json").read_text())
    assert final["run"]["complete"] and final["run"]["session"] == 1
    assert final["num_timesteps"] == 3000  # continued from the checkpoint, not restarted
    assert read_sb3_data(model_path)["num_timesteps"] == 3000
    rows = pd.read_csv(out / "eval.csv")
    kept = state["run"]["eval_rows"]
    pd.testing.assert_frame_equal(rows.iloc[:kept], old_rows.iloc[:kept])
    new = rows.iloc[kept:]
    assert len(new) > 0
    assert (new["agent_steps"] >= at_checkpoint).all()
    assert new["training_time_s"].min() >= state["clock"]["training_time_s"]
    assert rows["agent_steps"].is_monotonic_increasing
    assert rows["training_time_s"].is_monotonic_increasing
    discarded = len(old_rows) - kept
    if discarded:
        assert len(pd.read_csv(out / "eval.discarded.csv")) == discarded
    assert sorted(p.name for p in out.glob("checkpoint_*.npz")) == ["checkpoint_state_3000.npz"]
    assert not list(out.glob("*.pkl"))
    assert (out / "config.json").is_file() and (out / "tb").is_dir()
    df = evaluate(model_path, ScenarioConfig(), episodes=2, seed=40, kind="dqn")
    assert list(df.columns) == list(EPISODE_COLUMNS) and df["seed"].tolist() == [40, 41]
    assert os.path.getsize(model_path) > 0


def test_killed_snapshot_run_resumes_and_evaluates_every_kept_snapshot(tmp_path):
    """Snapshots after the checkpoint belong to a lost model: deleted; every kept snapshot
    and every new one gets exactly one row, in order."""
    out = tmp_path / "run"
    config = DqnConfig(**KILLED_CONFIG, evaluation="snapshots")
    _kill_at_first_checkpoint(out, "snapshots")
    state = json.loads((out / "checkpoint.json").read_text())
    assert state["run"]["eval_rows"] is None and not (out / "eval.csv").exists()
    # (a temporary file of a snapshot being written when the kill came is removed on resume)
    before = sorted(p.name for p in (out / "snapshots").glob("snapshot_*.npz"))
    assert before  # snapshots written during training, no episode run yet
    train_dqn(config, ScenarioConfig(), out, resume=True)
    kept = [n for n in before if int(n[9:16]) < state["run"]["eval_next_index"]]
    after = sorted(p.name for p in (out / "snapshots").iterdir())
    assert after[: len(kept)] == kept and len(after) > len(kept)
    assert not (out / "snapshots.discarded").exists()  # a lost model's policies: deleted
    rows = pd.read_csv(out / "eval.csv")
    assert len(rows) == len(after)
    assert rows["training_time_s"].is_monotonic_increasing
    assert rows["agent_steps"].is_monotonic_increasing and rows["agent_steps"].iloc[-1] == 3000


@pytest.mark.sumo
def test_the_evaluation_schedule_does_not_touch_training(tmp_path):
    """A step schedule (the authors' ``schedule_steps``) makes training a function of the seed and
    the env steps alone: evaluating every 10 ms on fresh episodes or once at the end leaves the
    same trained network, so two evaluation protocols compare the same policies per env step."""
    scenario = ScenarioConfig(n_highway_cars=3)
    common = {
        "budget_s": None,
        "budget_steps": 400,
        "schedule_steps": 200,
        "buffer_size": 10_000,
        "eval_episodes": 1,
        "seed": 3,
    }
    rare = DqnConfig(**common, eval_every_s=1000.0)
    often = DqnConfig(**common, eval_every_s=0.01, eval_seeds="fresh")
    weights = []
    for name, config in (("rare", rare), ("often", often)):
        train_dqn(config, scenario, tmp_path / name)
        model = DQN.load(tmp_path / name / "model.zip", device="cpu")
        weights.append([p.detach().clone() for p in model.q_net.parameters()])
        assert model._n_updates > 0
    assert len(pd.read_csv(tmp_path / "often" / "eval.csv")) > len(
        pd.read_csv(tmp_path / "rare" / "eval.csv")
    )
    for a, b in zip(*weights, strict=True):
        assert torch.equal(a, b)


@pytest.mark.sumo
def test_a_modelled_clock_trains_the_same_run_under_any_load(tmp_path):
    """training_clock="modelled": the budget, the learning start, epsilon and the evaluation
    points follow counts of work, so a seed trains the same network and logs the same rows
    whether or not the machine is busy (a second process spinning beside the second run)."""
    config = DqnConfig(
        training_clock="modelled",
        budget_s=1.0,
        eval_every_s=0.25,
        eval_episodes=1,
        buffer_size=10_000,
        seed=4,
        modelled_env_step_s=1e-3,
        modelled_agent_step_s=0.0,
        modelled_gradient_step_s=2e-3,
    )
    scenario = ScenarioConfig(n_highway_cars=3)
    train_dqn(config, scenario, tmp_path / "quiet")
    busy = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        train_dqn(config, scenario, tmp_path / "busy")
    finally:
        busy.kill()
        busy.wait()
    machine_columns = ["wall_time_s", "eval_duration_s"]
    quiet, loaded = (
        pd.read_csv(tmp_path / name / "eval.csv").drop(columns=machine_columns)
        for name in ("quiet", "busy")
    )
    pd.testing.assert_frame_equal(quiet, loaded)
    models = [DQN.load(tmp_path / name / "model.zip", device="cpu") for name in ("quiet", "busy")]
    assert models[0]._n_updates == models[1]._n_updates > 0
    for a, b in zip(models[0].q_net.parameters(), models[1].q_net.parameters(), strict=True):
        assert torch.equal(a, b)
    # the clock is the cost model of the counts: 1 ms per env step, 2 ms per gradient step
    last = quiet.iloc[-1]
    assert last["env_steps"] == last["agent_steps"] == models[0].num_timesteps
    modelled = 1e-3 * last["env_steps"] + 2e-3 * models[0]._n_updates
    assert last["training_time_s"] == pytest.approx(modelled)
    assert 1.0 <= modelled < 1.0 + 8 * 2e-3 + 1e-3  # stopped at the first step past the budget
    assert quiet["training_time_s"].tolist()[:4] == pytest.approx([0.0, 0.25, 0.5, 0.75], abs=0.02)
