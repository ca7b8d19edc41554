"""The fused DIAYN gradient step (agents/fused_sac.py) against SB3's ``SAC.train`` with the
DIAYN relabel hook: the same batches, random draws, losses and parameter updates."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from stable_baselines3.common.logger import configure
from stable_baselines3.common.vec_env import DummyVecEnv

from agents.checkpoints import load_sb3_weights
from agents.config import DiaynConfig, apply_diayn_profile
from agents.diayn import DIAYN, build_diayn, make_skill_env
from agents.fused_sac import StackedTwinQ, fused_step_unsupported
from sumo_merge import ScenarioConfig

N_TRANSITIONS = 3000
PAPER = DiaynConfig(buffer_size=5000, learning_starts_steps=0)
AUTHORS = DiaynConfig(
    **{
        **apply_diayn_profile({"profile": "authors"}),
        "buffer_size": 5000,
        "learning_starts_steps": 0,
    }
)
PARAM_ATOL = 1e-6
PARAM_RTOL = 1e-5
LOSS_RTOL = 1e-5


def _scenario(config: DiaynConfig) -> ScenarioConfig:
    return ScenarioConfig.from_profile("authors") if config.n_bins is None else ScenarioConfig()


def _model(config: DiaynConfig, fused: bool) -> DIAYN:
    """A DIAYN model of ``config`` (SUMO is never started) whose buffer holds random transitions:
    one-hot skills, episode ends and time-outs, and env rewards SAC must not see."""
    scenario = _scenario(config)
    if config.n_envs == 1:
        env = make_skill_env(config, scenario)
    else:
        env = DummyVecEnv([lambda: make_skill_env(config, scenario)] * config.n_envs)
    model = build_diayn(config, env)
    model.fused_update = fused
    model.set_logger(configure(None, []))
    buffer = model.replay_buffer
    rng = np.random.default_rng(7)
    shape = (N_TRANSITIONS // config.n_envs, config.n_envs)  # SB3 splits the size over envs
    obs_dim, n_skills = model.obs_dim, model.n_skills
    skills = rng.integers(0, n_skills, shape)
    for array in (buffer.observations, buffer.next_observations):
        array[: shape[0], :, :obs_dim] = rng.normal(size=(*shape, obs_dim))
        array[: shape[0], :, obs_dim:] = np.eye(n_skills)[skills]
    buffer.actions[: shape[0]] = rng.uniform(-1, 1, (*shape, 2))
    buffer.rewards[: shape[0]] = 1e6
    buffer.dones[: shape[0]] = rng.random(shape) < 0.05
    buffer.timeouts[: shape[0]] = buffer.dones[: shape[0]] * (rng.random(shape) < 0.5)
    buffer.pos = shape[0]
    return model


def _state(model: DIAYN) -> list[torch.Tensor]:
    """Every trained tensor: parameters of actor, critics, targets and discriminator, and the
    Adam states of their optimisers."""
    tensors = [
        p.detach().clone()
        for net in (model.actor, model.critic, model.critic_target, model.discriminator)
        for p in net.parameters()
    ]
    for optimizer in (model.actor.optimizer, model.critic.optimizer, model.discriminator_optimizer):
        for group in optimizer.param_groups:
            for p in group["params"]:
                state = optimizer.state[p]  # empty before the first step
                tensors += [
                    state[k].clone() for k in ("step", "exp_avg", "exp_avg_sq") if k in state
                ]
    return tensors


def _train(model: DIAYN, seed: int, gradient_steps: int, batch_size: int) -> dict[str, float]:
    np.random.seed(seed)  # noqa: NPY002 (SB3 samples batch indices from this generator)
    torch.manual_seed(seed)
    start = len(model._discriminator_stats)
    model.train(gradient_steps, batch_size)
    logged = dict(model.logger.name_to_value)
    stats = model._discriminator_stats[start:]
    logged["per_step_discriminator_loss"] = [s[0] for s in stats]
    logged["per_step_discriminator_accuracy"] = [s[1] for s in stats]
    logged["numpy_state"] = np.random.get_state()[1].copy()  # noqa: NPY002
    logged["torch_state"] = torch.get_rng_state()
    return logged


def _assert_same(reference: dict, fused: dict) -> None:
    for key in ("train/critic_loss", "train/actor_loss", "train/discriminator_loss"):
        assert fused[key] == pytest.approx(reference[key], rel=LOSS_RTOL, abs=1e-7), key
    assert fused["train/discriminator_accuracy"] == reference["train/discriminator_accuracy"]
    assert fused["train/n_updates"] == reference["train/n_updates"]
    assert fused["train/ent_coef"] == pytest.approx(reference["train/ent_coef"])
    np.testing.assert_allclose(
        fused["per_step_discriminator_loss"], reference["per_step_discriminator_loss"], rtol=1e-5
    )
    assert fused["per_step_discriminator_accuracy"] == reference["per_step_discriminator_accuracy"]
    # The same random numbers were drawn: batch indices (numpy) and actions' noise (torch).
    assert np.array_equal(fused["numpy_state"], reference["numpy_state"])
    assert torch.equal(fused["torch_state"], reference["torch_state"])


@pytest.mark.parametrize(
    ("config", "batch_size"),
    [
        (PAPER, 256),  # leaky ReLU, Xavier init, q_phi trained on s'
        (AUTHORS, 256),  # ReLU, He init, q_phi trained on s, stored noisy actions
        (dataclasses.replace(PAPER, n_envs=2), 100),  # two workers' buffer, an odd batch
        (dataclasses.replace(PAPER, discriminator_lr=1e-3, gamma=0.9, tau=0.05), 64),
    ],
    ids=["paper", "authors", "two-envs-batch-100", "own-discriminator-lr"],
)
def test_fused_step_equals_sb3_sac_train_with_the_relabel_hook(config, batch_size):
    reference, fused = _model(config, fused=False), _model(config, fused=True)
    for a, b in zip(_state(reference), _state(fused), strict=True):
        assert torch.equal(a, b)  # the same initial weights
    for call, steps in enumerate((1, 1, 4, 3)):
        logged_ref = _train(reference, call, steps, batch_size)
        logged_fused = _train(fused, call, steps, batch_size)
        _assert_same(logged_ref, logged_fused)
        for a, b in zip(_state(reference), _state(fused), strict=True):
            torch.testing.assert_close(b, a, rtol=PARAM_RTOL, atol=PARAM_ATOL)
    assert reference._fused_step is None and fused._fused_step is not None
    # The updates did move every network (the comparison is not between untouched weights).
    untouched = _model(config, fused=True)
    n_params = sum(
        len(list(net.parameters()))
        for net in (fused.actor, fused.critic, fused.critic_target, fused.discriminator)
    )
    before, after = _state(untouched)[:n_params], _state(fused)[:n_params]
    assert all(not torch.equal(a, b) for a, b in zip(before, after, strict=True))


def test_the_critics_parameters_stay_sb3s_and_views_of_the_stacked_tensors(tmp_path):
    model = _model(PAPER, fused=True)
    _train(model, 0, 3, 64)
    stacked = model._fused_step.critic
    assert stacked.is_bound()
    first = model.critic.q_networks[1][0].weight
    assert first.data_ptr() == stacked.tensors[0][1].data_ptr()
    # SB3's save and the project's weights-only load give back the trained numbers ...
    model.save(tmp_path / "model.zip")
    restored = _model(dataclasses.replace(PAPER, seed=1), fused=True)
    load_sb3_weights(restored, tmp_path / "model.zip")
    for a, b in zip(_state(model), _state(restored), strict=True):
        assert torch.equal(a, b)
    # ... and both continue identically (the fused step binds to the loaded weights).
    _train(restored, 5, 2, 64)
    _train(model, 5, 2, 64)
    for a, b in zip(_state(model), _state(restored), strict=True):
        assert torch.equal(a, b)


def test_a_parameter_replaced_behind_the_stacks_back_is_bound_again():
    model = _model(PAPER, fused=True)
    _train(model, 0, 1, 64)
    layer = model.critic.q_networks[0][2]
    layer.weight.data = torch.zeros_like(layer.weight)  # a new tensor, not new values
    assert not model._fused_step.critic.is_bound()
    reference = _model(PAPER, fused=False)
    _train(reference, 0, 1, 64)
    reference.critic.q_networks[0][2].weight.data = torch.zeros_like(layer.weight)
    _assert_same(_train(reference, 1, 2, 64), _train(model, 1, 2, 64))
    for a, b in zip(_state(reference), _state(model), strict=True):
        torch.testing.assert_close(b, a, rtol=PARAM_RTOL, atol=PARAM_ATOL)
    assert model._fused_step.critic.is_bound()


def test_settings_the_fused_step_does_not_cover_train_through_sac_train():
    model = _model(dataclasses.replace(PAPER, fused_adam=False), fused=True)
    assert fused_step_unsupported(model) == "Adam without fused=True"
    _train(model, 0, 2, 64)
    assert model._fused_step is None
    model = _model(PAPER, fused=True)
    assert fused_step_unsupported(model) is None
    model.replay_buffer.relabel = None
    assert fused_step_unsupported(model) == "a replaced relabel hook"
    model.replay_buffer.relabel = model.relabel
    model.fused_update = False
    _train(model, 0, 1, 64)
    assert model._fused_step is None


def test_sac_never_sees_the_stored_env_rewards():
    """The buffer's rewards are 1e6: a critic loss of order 1 means the pseudo-rewards were used."""
    model = _model(PAPER, fused=True)
    logged = _train(model, 0, 4, 256)
    assert model._fused_step is not None
    assert logged["train/critic_loss"] < 1e3


def test_stacked_twin_q_refuses_critics_of_other_shapes():
    critic = _model(PAPER, fused=True).critic
    critic.q_networks[1][0] = torch.nn.Linear(24, 32)
    with pytest.raises(ValueError, match="same shapes"):
        StackedTwinQ(critic)
