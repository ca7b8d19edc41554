"""DIAYN on SB3's SAC: pseudo-reward hook, discriminator, training run and diagnostics."""

from __future__ import annotations

import copy
import dataclasses
import json
import math

import numpy as np
import pandas as pd
import pytest
import torch
from stable_baselines3.common.logger import configure
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

import sumo_merge
from agents.checkpoints import load_sb3_weights
from agents.config import DIAYN_PROFILES, DiaynConfig, apply_diayn_profile
from agents.diagnostics import SKILLS_SUMMARY_COLUMNS, SKILLS_SUMMARY_FILE, skill_diagnostics
from agents.diayn import (
    DIAYN,
    DiaynReplayBuffer,
    build_diayn,
    make_skill_env,
    skill_set_from_model,
)
from agents.hierarchical import make_hrl_env
from agents.networks import LEAKY_RELU_SLOPE, Discriminator
from agents.records import SKILL_SET_DIR, TRAINING_LOG_COLUMNS, TRAINING_LOG_FILE
from agents.skill_set import SkillSet
from agents.train import train_skills
from sumo_merge import ScenarioConfig

pytestmark = pytest.mark.sumo

N_SKILLS = 10
OBS_DIM = 12
BATCH = 64
N_TRANSITIONS = 300
HUGE_ENV_REWARD = 1e6
"""Stored env reward that would blow SAC's critic loss up to ~1e12 if it were used."""
SANE_CRITIC_LOSS = 1e4
TINY = DiaynConfig(learning_starts_steps=100, batch_size=BATCH)
"""Small enough for tests: training starts after 100 env steps."""


@pytest.fixture
def model():
    env = make_skill_env(TINY, ScenarioConfig())
    try:
        diayn = build_diayn(TINY, env)
        diayn.set_logger(configure(None, []))
        yield diayn
    finally:
        env.close()


def _batch(n: int, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Observations [state, one-hot(z)] of n random states and skills, plus states and skills."""
    gen = torch.Generator().manual_seed(seed)
    states = torch.rand(n, OBS_DIM, generator=gen)
    skills = torch.randint(0, N_SKILLS, (n,), generator=gen)
    one_hot = torch.nn.functional.one_hot(skills, N_SKILLS).float()
    return torch.cat([states, one_hot], dim=1), states, skills


def _by_hand(discriminator: torch.nn.Module, states, skills) -> torch.Tensor:
    with torch.no_grad():
        log_q = torch.log_softmax(discriminator(states), dim=1)
    return log_q[torch.arange(len(skills)), skills] - math.log(1.0 / N_SKILLS)


def _fill(model: DIAYN, n: int, reward: float) -> None:
    obs, _, _ = _batch(n + 1, seed=1)
    obs = obs.numpy()
    action = np.zeros((1, 2), np.float32)
    for i in range(n):
        done = np.array([i % 50 == 49])
        model.replay_buffer.add(
            obs[i : i + 1], obs[i + 1 : i + 2], action, np.array([reward]), done, [{}]
        )


# ----------------------------------------------------------------------------------- config
def test_config_defaults_follow_the_paper_and_the_authors_code():
    c = DiaynConfig()
    assert (c.n_skills, c.n_bins, c.episodes, c.buffer_size) == (10, 10, 10_000, 10_000)
    assert (c.learning_rate, c.batch_size, c.gamma, c.ent_coef, c.tau) == (
        5e-4,
        256,
        0.98,
        0.1,
        0.005,
    )
    assert (c.train_freq, c.gradient_steps, c.randomise) == (16, 4, True)
    assert c.discriminator_learning_rate == c.learning_rate
    assert DiaynConfig(discriminator_lr=1e-3).discriminator_learning_rate == 1e-3


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("n_skills", 1),
        ("episodes", 0),
        ("gamma", 1.5),
        ("tau", 0.0),
        ("learning_rate", float("nan")),
        ("discriminator_lr", -1.0),
        ("batch_size", 2.5),
        ("randomise", 1),
        ("accel_noise_std_mps2", -0.1),
        ("accel_noise_half_width_mps2", -0.5),
        ("store_executed_action", "yes"),
        ("discriminator_input", "obs"),
        ("activation", "tanh"),
        ("weight_init", "kaiming"),
        ("torch_threads", 0),
    ],
)
def test_config_rejects_bad_values_naming_the_field(field, value):
    with pytest.raises(ValueError, match=f"DiaynConfig.{field} "):
        DiaynConfig(**{field: value})


# ---------------------------------------------------------------------------- discriminator
def test_discriminator_architecture_and_init():
    disc = Discriminator(OBS_DIM, N_SKILLS)
    linears = [m for m in disc.modules() if isinstance(m, torch.nn.Linear)]
    assert [(m.in_features, m.out_features) for m in linears] == [(12, 64), (64, 64), (64, 10)]
    slopes = [m.negative_slope for m in disc.modules() if isinstance(m, torch.nn.LeakyReLU)]
    assert slopes == [LEAKY_RELU_SLOPE] * 2
    assert all(torch.count_nonzero(m.bias) == 0 for m in linears)
    assert disc(torch.zeros(3, OBS_DIM)).shape == (3, N_SKILLS)


def test_model_uses_the_diayn_buffer_and_sac_settings(model):
    assert isinstance(model.replay_buffer, DiaynReplayBuffer)
    assert model.replay_buffer.relabel == model.relabel
    assert model.obs_dim == OBS_DIM and model.n_skills == N_SKILLS
    assert float(model.ent_coef_tensor) == pytest.approx(TINY.ent_coef)
    assert model.ent_coef_optimizer is None
    assert (model.train_freq.frequency, model.gradient_steps) == (16, 4)


# ----------------------------------------------------------------------------- pseudo-reward
def test_pseudo_reward_is_log_q_minus_log_p_from_the_current_discriminator(model):
    obs, states, skills = _batch(BATCH)
    reward = model.pseudo_reward(obs)
    assert reward.shape == (BATCH,)
    assert torch.allclose(reward, _by_hand(model.discriminator, states, skills), atol=1e-6)

    model.discriminator_step(obs)  # one cross-entropy update moves q_phi
    updated = model.pseudo_reward(obs)
    assert not torch.allclose(updated, reward)
    assert torch.allclose(updated, _by_hand(model.discriminator, states, skills), atol=1e-6)

    with torch.no_grad():  # a manual edit: the last layer now favours skill 0 everywhere
        last = model.discriminator.net[-1]
        last.weight.zero_()
        last.bias.copy_(torch.arange(N_SKILLS, 0, -1, dtype=torch.float32))
    edited = model.pseudo_reward(obs)
    expected = torch.log_softmax(last.bias, 0)[skills] + math.log(N_SKILLS)
    assert torch.allclose(edited, expected, atol=1e-6)


def test_discriminator_learns_to_recognise_skills(model):
    obs, _, _ = _batch(BATCH)
    before = model.discriminator_accuracy(obs)
    losses = [model.discriminator_step(obs)[0] for _ in range(200)]
    assert losses[-1] < losses[0]
    assert model.discriminator_accuracy(obs) > max(before, 0.5)


def test_sac_trains_on_pseudo_rewards_not_on_stored_env_rewards(model):
    _fill(model, N_TRANSITIONS, HUGE_ENV_REWARD)
    assert np.all(model.replay_buffer.rewards[:N_TRANSITIONS] == HUGE_ENV_REWARD)
    seen: list[tuple[dict, object]] = []
    original = model.replay_buffer.relabel

    def spy(samples):
        before = copy.deepcopy(model.discriminator.state_dict())
        out = original(samples)
        seen.append((before, out))
        return out

    model.replay_buffer.relabel = spy
    gradient_steps = 3
    model.train(gradient_steps=gradient_steps, batch_size=BATCH)

    assert len(seen) == gradient_steps  # one relabelled batch per SAC gradient step
    disc = Discriminator(OBS_DIM, N_SKILLS)
    for before, samples in seen:
        disc.load_state_dict(before)
        states = samples.next_observations[:, :OBS_DIM]
        skills = samples.next_observations[:, OBS_DIM:].argmax(dim=1)
        expected = _by_hand(disc, states, skills).reshape(-1, 1)
        assert torch.allclose(samples.rewards, expected, atol=1e-6)
        assert samples.rewards.abs().max() < math.log(N_SKILLS) + 50
    # The discriminator was updated between the gradient steps ...
    first, second = seen[0][0], seen[1][0]
    assert any(not torch.equal(first[k], second[k]) for k in first)
    # ... and SAC's critic loss is that of rewards of order 1, not 1e6.
    assert model.logger.name_to_value["train/critic_loss"] < SANE_CRITIC_LOSS
    assert 0 <= model.logger.name_to_value["train/discriminator_accuracy"] <= 1

    # Control: with the hook removed the same update sees the env rewards.
    model.replay_buffer.relabel = None
    model.train(gradient_steps=1, batch_size=BATCH)
    assert model.logger.name_to_value["train/critic_loss"] > HUGE_ENV_REWARD


def test_sampling_outside_train_relabels_without_training_the_discriminator(model):
    _fill(model, N_TRANSITIONS, HUGE_ENV_REWARD)
    state = copy.deepcopy(model.discriminator.state_dict())
    samples = model.replay_buffer.sample(BATCH)
    assert torch.allclose(samples.rewards[:, 0], model.pseudo_reward(samples.next_observations))
    for name, value in model.discriminator.state_dict().items():
        assert torch.equal(value, state[name])


def test_collection_samples_the_policy_through_a_numpy_copy_synced_after_training(model):
    """After learning starts, actions are drawn from pi(. | s, z) as SB3's predict draws them
    (same moments), stored scaled as SB3 stores them, and the copy follows every training phase."""
    obs, _, _ = _batch(1, seed=3)
    model._last_obs = obs.numpy()
    ours = np.array([model._sample_action(learning_starts=0)[0][0] for _ in range(3000)])
    sb3 = np.array([model.predict(obs.numpy(), deterministic=False)[0][0] for _ in range(3000)])
    np.testing.assert_allclose(ours.mean(axis=0), sb3.mean(axis=0), atol=0.1)
    np.testing.assert_allclose(ours.std(axis=0), sb3.std(axis=0), rtol=0.1, atol=0.02)
    action, buffer_action = model._sample_action(learning_starts=0)
    np.testing.assert_allclose(model.policy.scale_action(action), buffer_action, atol=1e-6)
    assert np.all(np.abs(buffer_action) <= 1.0)
    copy = model._acting_actor
    _fill(model, 300, reward=0.0)
    model.train(gradient_steps=2, batch_size=BATCH)
    model._sample_action(learning_starts=0)
    assert model._acting_actor is not copy  # re-copied from the trained actor
    latent = model._acting_actor.mean_log_std(obs.numpy())[0]
    with torch.no_grad():
        torch_mean = model.actor.get_action_dist_params(obs)[0].numpy()
    np.testing.assert_allclose(latent, torch_mean, atol=1e-6)


def test_skill_set_acts_like_the_model_and_sb3_save_keeps_the_discriminator(model, tmp_path):
    skills = skill_set_from_model(model, TINY, ScenarioConfig())
    obs, states, z = _batch(BATCH)
    expected, _ = model.predict(obs.numpy(), deterministic=True)
    got = skills.act_batch(states.numpy(), z.numpy(), deterministic=True)
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-6)  # numpy copy vs SB3's torch

    model.save(tmp_path / "diayn.zip")
    env = make_skill_env(TINY, ScenarioConfig())
    try:
        restored = build_diayn(dataclasses.replace(TINY, seed=TINY.seed + 1), env)
        load_sb3_weights(restored, tmp_path / "diayn.zip")  # weights only, nothing unpickled
    finally:
        env.close()
    assert restored.n_skills == N_SKILLS
    for name, value in model.discriminator.state_dict().items():
        assert torch.equal(value, restored.discriminator.state_dict()[name])
    assert restored.replay_buffer.relabel == restored.relabel


# ------------------------------------------------------------------------- end-to-end (SUMO)
def test_tiny_training_run_writes_a_loadable_skill_set_and_diagnostics(tmp_path):
    scenario = ScenarioConfig()
    steps = 600
    skills = train_skills(TINY, scenario, tmp_path, total_steps=steps)

    log = pd.read_csv(tmp_path / TRAINING_LOG_FILE)
    assert list(log.columns) == list(TRAINING_LOG_COLUMNS)
    assert len(log) >= 1 and log["steps"].sum() <= steps
    assert log["skill"].between(0, N_SKILLS - 1).all()
    assert log["discriminator_loss"].notna().any()  # training started after 100 steps
    assert skills.metadata["training"]["env_steps"] >= steps
    assert skills.metadata["training"]["gradient_steps"] > 0

    # TensorBoard: the discriminator's accuracy and each skill's own returns
    (run,) = (tmp_path / "tb").iterdir()
    events = EventAccumulator(str(run))
    events.Reload()
    tags = set(events.Tags()["scalars"])
    assert "train/discriminator_accuracy" in tags
    played = {f"skills/env_return_skill_{z:02d}" for z in log["skill"].unique()}
    assert played <= tags and {t for t in tags if t.startswith("skills/env_return")} == played

    loaded = SkillSet.load(tmp_path / SKILL_SET_DIR)
    assert loaded.metadata["diayn_config"]["learning_starts_steps"] == TINY.learning_starts_steps
    assert loaded.metadata["scenario"]["traffic"] == scenario.traffic
    _, states, z = _batch(BATCH)
    assert np.array_equal(
        skills.act_batch(states.numpy(), z.numpy(), deterministic=True),
        loaded.act_batch(states.numpy(), z.numpy(), deterministic=True),
    )
    assert np.array_equal(
        skills.skill_probabilities(states.numpy()), loaded.skill_probabilities(states.numpy())
    )

    diag_dir = tmp_path / "diagnostics"
    summary = skill_diagnostics(loaded, scenario, diag_dir, episodes_per_skill=1, skills=[0, 1])
    assert list(summary.columns) == list(SKILLS_SUMMARY_COLUMNS)
    assert summary["skill"].tolist() == [0, 1]
    on_disk = pd.read_csv(diag_dir / SKILLS_SUMMARY_FILE)
    assert on_disk["skill"].tolist() == [0, 1]
    for column in ("merge_rate", "collision_rate", "finish_rate", "discriminator_accuracy"):
        assert summary[column].between(0, 1).all(), column
    assert (summary["mean_speed_mps"] > 0).all()
    for z_ in (0, 1):
        png = diag_dir / f"skill_{z_:02d}_time_space.png"
        assert png.stat().st_size > 0
    assert (diag_dir / "skills.fcd.xml").stat().st_size > 0


def test_episode_budget_stops_after_that_many_episodes(tmp_path):
    skills = train_skills(TINY, ScenarioConfig(), tmp_path, episodes=2)
    log = pd.read_csv(tmp_path / TRAINING_LOG_FILE)
    assert log["episode"].tolist() == [0, 1]
    assert skills.metadata["training"]["episodes"] == 2
    assert skills.metadata["training"]["env_steps"] == log["steps"].sum()


def test_training_is_reproducible_from_the_seed(tmp_path):
    logs, actions = [], []
    _, states, z = _batch(BATCH)
    for run in ("a", "b"):
        skills = train_skills(TINY, ScenarioConfig(), tmp_path / run, episodes=2)
        logs.append(pd.read_csv(tmp_path / run / TRAINING_LOG_FILE).drop(columns="wall_time_s"))
        actions.append(skills.act_batch(states.numpy(), z.numpy(), deterministic=True))
    pd.testing.assert_frame_equal(logs[0], logs[1])
    assert np.array_equal(actions[0], actions[1])


def test_train_skills_with_two_sumo_workers(tmp_path):
    """n_envs > 1 collects in SubprocVecEnv workers; the log has episodes of both."""
    cfg = dataclasses.replace(TINY, n_envs=2, train_freq=16)
    skill_set = train_skills(cfg, ScenarioConfig(), tmp_path, total_steps=2000)
    log = pd.read_csv(tmp_path / "training_log.csv")
    assert len(log) >= 2 and log["total_steps"].max() <= 2000
    assert skill_set.metadata["diayn_config"]["n_envs"] == 2


def test_train_freq_must_be_a_multiple_of_the_workers():
    with pytest.raises(ValueError, match="train_freq"):
        DiaynConfig(n_envs=3, train_freq=16)


def test_killed_skill_training_resumes_from_its_checkpoint(tmp_path):
    """Rows and checkpoints are written as training goes; a resumed run continues both."""
    cfg = dataclasses.replace(TINY, checkpoint_every_episodes=1)
    train_skills(cfg, ScenarioConfig(), tmp_path, total_steps=700)
    log = pd.read_csv(tmp_path / "training_log.csv")
    state = json.loads((tmp_path / "checkpoint.json").read_text())
    assert state["episodes"] == len(log) >= 1 and state["num_timesteps"] == 700
    # As if the run had logged one more episode and then been killed before the next checkpoint.
    with open(tmp_path / "training_log.csv", "a", encoding="utf-8") as f:
        f.write(",".join(["999"] * len(log.columns)) + "\n")
    with pytest.raises(FileExistsError, match="resume"):
        train_skills(cfg, ScenarioConfig(), tmp_path, total_steps=1400)
    with pytest.raises(ValueError, match="other settings"):
        train_skills(
            dataclasses.replace(cfg, gamma=0.5),
            ScenarioConfig(),
            tmp_path,
            total_steps=1400,
            resume=True,
        )
    skills = train_skills(cfg, ScenarioConfig(), tmp_path, total_steps=1400, resume=True)
    resumed = pd.read_csv(tmp_path / "training_log.csv")
    assert resumed["episode"].tolist() == list(range(len(resumed)))
    assert len(resumed) > len(log)
    pd.testing.assert_frame_equal(resumed.iloc[: len(log)], log)  # the old rows are kept
    assert resumed["total_steps"].iloc[len(log)] > 700  # the step count continued
    discarded = pd.read_csv(tmp_path / "training_log.discarded.csv")
    assert discarded["episode"].tolist() == [999]
    assert skills.metadata["training"]["env_steps"] == 1400
    assert skills.metadata["training"]["resumed"] is True


def test_skills_without_binning_on_the_authors_raw_observation(tmp_path):
    """n_bins None: the skills see the env's observation as it is (the authors' float16 layout)."""
    scenario = ScenarioConfig.from_profile("authors")
    config = DiaynConfig(n_bins=None, learning_starts_steps=100, n_skills=3)
    skills = train_skills(config, scenario, tmp_path, total_steps=300)
    loaded = SkillSet.load(skills.path)
    assert loaded.n_bins is None
    base = sumo_merge.SumoMergeEnv(scenario)
    assert loaded.wrap_env(base) is base
    env = make_hrl_env(scenario, loaded)
    try:
        obs, _ = env.reset(seed=2)
        assert obs.dtype == np.float16
        _, _, _, _, info = env.step(1)
        assert info["low_level_steps"] >= 1
    finally:
        env.close()


def test_fused_adam_gives_the_same_updates_to_float_rounding():
    """DiaynConfig.fused_adam changes how Adam runs, not what SAC and q_phi learn."""
    params = {}
    for fused in (False, True):
        env = make_skill_env(TINY, ScenarioConfig())
        try:
            model = build_diayn(dataclasses.replace(TINY, fused_adam=fused), env)
            model.set_logger(configure(None, []))
            _fill(model, 300, reward=0.0)
            np.random.seed(0)  # noqa: NPY002 (SB3 samples batch indices from this generator)
            torch.manual_seed(0)
            model.train(gradient_steps=5, batch_size=BATCH)
            params[fused] = [
                p.detach().clone()
                for net in (model.actor, model.critic, model.discriminator)
                for p in net.parameters()
            ]
            assert model.discriminator_optimizer.param_groups[0]["fused"] is (
                True if fused else None
            )
        finally:
            env.close()
    for unfused, fused in zip(params[False], params[True], strict=True):
        torch.testing.assert_close(fused, unfused, rtol=1e-5, atol=1e-6)


# ------------------------------------------------------------------------ the authors' DIAYN
AUTHORS = DiaynConfig(
    **{
        **apply_diayn_profile({"profile": "authors"}),
        "learning_starts_steps": 100,
        "batch_size": 64,
    }
)
"""The authors' DIAYN profile, small enough for tests."""


def test_authors_profile_names_their_code_and_explicit_values_win():
    c = DiaynConfig(**apply_diayn_profile({"profile": "authors"}))
    assert (c.episodes, c.buffer_size, c.n_bins, c.learning_starts_steps) == (
        5_000,
        1_000_000,
        None,
        256,
    )
    assert (c.accel_noise_half_width_mps2, c.lp_noise_half_width) == (0.9, 0.15)
    assert not c.clip_noisy_action and c.store_executed_action and not c.random_warmup
    assert (c.discriminator_input, c.activation, c.weight_init) == ("state", "relu", "he_normal")
    assert apply_diayn_profile({"profile": "authors", "episodes": 7})["episodes"] == 7
    assert apply_diayn_profile({"profile": "paper"}) == {} and DIAYN_PROFILES["paper"] == {}
    with pytest.raises(ValueError, match="profile = 'nope': expected one of"):
        apply_diayn_profile({"profile": "nope"})


def test_authors_networks_use_relu_and_he_init(tmp_path):
    scenario = ScenarioConfig.from_profile("authors")
    env = make_skill_env(AUTHORS, scenario)
    try:
        model = build_diayn(AUTHORS, env)
    finally:
        env.close()
    # The ReLU skill set saves, reloads and acts like the model.
    saved = skill_set_from_model(model, AUTHORS, scenario).save(tmp_path / "set")
    loaded = SkillSet.load(saved)
    obs, states, z = _batch(BATCH)
    expected, _ = model.predict(obs.numpy(), deterministic=True)
    got = loaded.act_batch(states.numpy(), z.numpy(), deterministic=True)
    np.testing.assert_allclose(got, expected, rtol=1e-6, atol=1e-6)  # a in m/s^2, up to 4.5
    assert loaded.discriminator.activation == "ReLU"
    for net in (model.actor, model.critic, model.discriminator):
        acts = [type(m) for m in net.modules() if isinstance(m, torch.nn.ReLU | torch.nn.LeakyReLU)]
        assert acts and set(acts) == {torch.nn.ReLU}
    # He normal: hidden weights' std ~ sqrt(2 / fan_in); outputs Xavier uniform (bounded).
    hidden = model.critic.q_networks[0][2].weight  # the 64 -> 64 layer
    assert hidden.std().item() == pytest.approx(math.sqrt(2 / 64), rel=0.1)
    out = model.critic.q_networks[0][-1].weight
    assert out.abs().max().item() <= math.sqrt(6 / (64 + 1)) + 1e-6
    assert all(
        torch.count_nonzero(m.bias) == 0
        for m in model.actor.modules()
        if isinstance(m, torch.nn.Linear)
    )
    target = model.critic_target.state_dict()
    assert all(torch.equal(v, target[k]) for k, v in model.critic.state_dict().items())


def test_authors_collection_acts_with_the_policy_and_stores_the_noisy_action():
    def collect(config: DiaynConfig) -> DIAYN:
        env = make_skill_env(config, ScenarioConfig.from_profile("authors"))
        try:
            model = build_diayn(config, env)
            model.learn(90)  # all before learning_starts (100)
            return model
        finally:
            env.close()

    model = collect(AUTHORS)
    # The policy acted (through its numpy copy) although training had not started ...
    assert model._acting_actor is not None
    # ... and the stored actions are the noisy ones, unclipped: the policy's tanh actions lie in
    # [-1, 1], the executed ones leave it by up to 0.9 / 4.5 = 0.2 (a) and 0.15 / 0.6 = 0.25 (l_p).
    stored = model.replay_buffer.actions[: model.replay_buffer.pos, 0]
    assert np.abs(stored).max() > 1.0
    assert np.all(np.abs(stored[:, 0]) <= 1.2 + 1e-5)
    assert np.all(np.abs(stored[:, 1]) <= 1.25 + 1e-5)
    # Control: the paper's settings warm up with uniform actions and store the policy's.
    paper = collect(dataclasses.replace(AUTHORS, random_warmup=True, store_executed_action=False))
    assert paper._acting_actor is None
    assert np.abs(paper.replay_buffer.actions[: paper.replay_buffer.pos]).max() <= 1.0


def test_authors_discriminator_is_trained_on_s_not_on_s_prime(model):
    _fill(model, N_TRANSITIONS, 0.0)
    samples = model.replay_buffer.sample(BATCH)  # relabel outside train(): no discriminator step
    inputs = []
    original = model.discriminator_step

    def spy(states):
        inputs.append(states)
        return original(states)

    model.discriminator_step = spy
    model._discriminator_training = True
    try:
        model.discriminator_input = "state"
        model.relabel(samples)
        model.discriminator_input = "next_state"
        model.relabel(samples)
    finally:
        model._discriminator_training = False
    assert torch.equal(inputs[0], samples.observations)
    assert torch.equal(inputs[1], samples.next_observations)
