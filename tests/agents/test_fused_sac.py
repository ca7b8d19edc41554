"""The fused DIAYN gradient step (agents/fused_sac.py) against SB3's ``SAC.train`` with the
DIAYN relabel hook: the same batches, random draws, losses and parameter updates."""

from __future__ import annotations

import copy
import dataclasses

import numpy as np
import pytest
import torch
from stable_baselines3.common.logger import configure
from stable_baselines3.common.vec_env import DummyVecEnv

from agents import fused_sac
from agents.checkpoints import load_sb3_weights
from agents.config import DiaynConfig, apply_diayn_profile
from agents.diayn import DIAYN, build_diayn, make_skill_env, skill_set_from_model
from agents.fused_sac import StackedTwinQ, fused_step_unsupported
from agents.skill_set import SkillSet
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
    stacked = model._fused_step.critic.flat
    assert stacked.is_bound()
    first = model.critic.q_networks[1][0].weight
    assert first.data_ptr() == stacked.tensors[0][1].data_ptr()  # a view of its stack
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
    assert not model._fused_step.critic.flat.is_bound()
    reference = _model(PAPER, fused=False)
    _train(reference, 0, 1, 64)
    reference.critic.q_networks[0][2].weight.data = torch.zeros_like(layer.weight)
    _assert_same(_train(reference, 1, 2, 64), _train(model, 1, 2, 64))
    for a, b in zip(_state(reference), _state(model), strict=True):
        torch.testing.assert_close(b, a, rtol=PARAM_RTOL, atol=PARAM_ATOL)
    assert model._fused_step.critic.flat.is_bound()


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


# ------------------------------------------------------------------------------ the pieces
def _autograd_grads(loss: torch.Tensor, tensors: list[torch.Tensor]) -> list[torch.Tensor]:
    return list(torch.autograd.grad(loss, tensors))


@pytest.mark.parametrize("activation", [torch.nn.LeakyReLU(0.01), torch.nn.ReLU()])
@pytest.mark.parametrize("activate_last", [False, True])
def test_dense_mlp_gradients_are_autograds(activation, activate_last):
    torch.manual_seed(0)
    layers = [torch.nn.Linear(12, 64), activation, torch.nn.Linear(64, 10)]
    if activate_last:
        layers.append(activation)
    net = torch.nn.Sequential(*layers)
    linears, act = fused_sac.mlp_layers(net, activate_last)
    mlp = fused_sac.DenseMlp(linears, act, activate_last)
    x, weights = torch.randn(96, 12), torch.randn(64, 10)  # the loss uses the first 64 rows
    expected = _autograd_grads((net(x)[:64] * weights).sum(), list(net.parameters()))
    with torch.no_grad():
        saved: list = []
        out = mlp.forward(x, saved)
        torch.testing.assert_close(out, net(x), rtol=0, atol=0)
        grads = [torch.empty_like(p) for p in net.parameters()]
        mlp.backward(saved, weights, grads, rows=64)
    for got, want in zip(grads, expected, strict=True):
        torch.testing.assert_close(got, want, rtol=1e-6, atol=1e-7)


def test_stacked_twin_q_equals_sb3s_critics_and_their_gradients():
    critic = _model(AUTHORS, fused=False).critic  # ReLU critics of He-initialised weights
    obs, actions = torch.randn(50, 22), torch.rand(50, 2) * 2 - 1
    actions.requires_grad_(True)
    q1, q2 = critic(obs, actions)
    weights = torch.randn(2, 50)
    loss = (q1[:, 0] * weights[0]).sum() + (q2[:, 0] * weights[1]).sum()
    params = list(critic.parameters())
    expected = _autograd_grads(loss, [*params, actions])
    stacked = StackedTwinQ(critic)
    assert all(p.data_ptr() != 0 for p in params) and stacked.flat.is_bound()
    with torch.no_grad():
        saved: list = []
        q = stacked.forward(torch.cat([obs, actions], 1).T, saved)
        torch.testing.assert_close(q, torch.stack([q1[:, 0], q2[:, 0]]), rtol=1e-6, atol=1e-6)
        grad_actions = stacked.backward(saved, weights, True, slice(22, 24))
    by_param = dict(
        zip(stacked.flat.params, stacked.flat.param_views(stacked.flat.grad_flat), strict=True)
    )
    for param, want in zip(params, expected[:-1], strict=True):
        torch.testing.assert_close(by_param[param], want, rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(grad_actions.T, expected[-1], rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("config", [PAPER, AUTHORS], ids=["paper", "authors"])
def test_the_actors_gradients_are_autograds_of_sb3s_actor_loss(config):
    """alpha log pi(a|s) through SB3's squashed Gaussian, plus a stand-in for -min Q: linear in
    the actions, whose gradient the fused step gets from the critics."""
    model = _model(config, fused=True)
    step = fused_sac.FusedDiaynStep(model)
    step._prepare()
    alpha, n = 0.1, 64
    obs = torch.randn(n, 22)
    critic_part = torch.randn(n, 2)
    torch.manual_seed(3)
    actions, log_prob = model.actor.action_log_prob(obs)  # draws eps from torch's generator
    loss = (alpha * log_prob + (actions * critic_part).sum(1)).mean()
    expected = _autograd_grads(loss, list(model.actor.parameters()))
    torch.manual_seed(3)
    eps = torch.empty(n, 2).normal_()
    with torch.no_grad():
        constants = fused_sac._Constants(alpha, n, 2, 0.0, 0.005)
        saved: list = []
        out = step._actor(obs, eps, saved, constants)
        torch.testing.assert_close(out[0], actions.detach(), rtol=1e-6, atol=1e-6)
        torch.testing.assert_close(out[1], log_prob.detach(), rtol=1e-5, atol=1e-5)
        step._actor_backward(
            saved, [out[0], *out[2:]], critic_part / n, torch.empty(n, 4), constants
        )
    by_param = dict(
        zip(step.actor.params, step.actor.param_views(step.actor.grad_flat), strict=True)
    )
    for param, want in zip(model.actor.parameters(), expected, strict=True):
        torch.testing.assert_close(by_param[param], want, rtol=1e-5, atol=1e-7)


def test_direct_fused_adam_is_bitwise_optimizer_step_and_keeps_its_state_dict():
    torch.manual_seed(0)
    nets = [torch.nn.Sequential(torch.nn.Linear(5, 4), torch.nn.Linear(4, 3)) for _ in range(2)]
    nets[1].load_state_dict(nets[0].state_dict())
    optimizers = [torch.optim.Adam(net.parameters(), lr=1e-3, fused=True) for net in nets]
    flat = fused_sac.FlatParameters([[p] for p in nets[1].parameters()])
    direct = fused_sac.DirectFusedAdam([(optimizers[1], flat)])
    for _ in range(3):
        grads = [torch.randn_like(p) for p in nets[0].parameters()]
        for p, g in zip(nets[0].parameters(), grads, strict=True):
            p.grad = g
        optimizers[0].step()
        for view, g in zip(flat.param_views(flat.grad_flat), grads, strict=True):
            view.copy_(g)
        direct.prepare()
        direct.step()
    for a, b in zip(nets[0].parameters(), nets[1].parameters(), strict=True):
        assert torch.equal(a, b)
    states = [opt.state_dict() for opt in optimizers]
    assert states[0]["param_groups"] == states[1]["param_groups"]
    for i, want in states[0]["state"].items():
        got = states[1]["state"][i]
        assert set(got) == set(want)
        assert all(torch.equal(got[k], want[k]) and got[k].dtype == want[k].dtype for k in want)
    # A state loaded from elsewhere (a checkpoint) is taken over by the next prepare.
    optimizers[1].load_state_dict(copy.deepcopy(states[0]))
    grads = [torch.randn_like(p) for p in nets[0].parameters()]
    for p, g in zip(nets[0].parameters(), grads, strict=True):
        p.grad = g
    optimizers[0].step()
    for view, g in zip(flat.param_views(flat.grad_flat), grads, strict=True):
        view.copy_(g)
    direct.prepare()
    direct.step()
    for a, b in zip(nets[0].parameters(), nets[1].parameters(), strict=True):
        assert torch.equal(a, b)


def test_a_skill_set_of_the_fused_learner_is_saved_as_before(tmp_path):
    """Same files (names, sizes: no bigger storages leak in), loaded weights-only, acting as the
    model does."""
    sets = {}
    for fused in (False, True):
        model = _model(PAPER, fused=fused)
        _train(model, 0, 3, 64)
        skills = skill_set_from_model(model, PAPER, ScenarioConfig())
        sets[fused] = (model, skills.save(tmp_path / f"set_{fused}"))
    files = {
        fused: sorted(p.relative_to(path) for p in path.rglob("*"))
        for fused, (_, path) in sets.items()
    }
    assert files[True] == files[False]
    for name in files[True]:
        sizes = {fused: (path / name).stat().st_size for fused, (_, path) in sets.items()}
        if name.suffix != ".json":
            assert sizes[True] == sizes[False], name
    model, path = sets[True]
    loaded = SkillSet.load(path)
    obs = torch.randn(32, 22)
    obs[:, 12:] = torch.nn.functional.one_hot(torch.arange(32) % 10, 10).float()
    expected, _ = model.predict(obs.numpy(), deterministic=True)
    got = loaded.act_batch(obs[:, :12].numpy(), obs[:, 12:].argmax(1).numpy(), deterministic=True)
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-6)


def test_a_model_saved_by_the_sb3_path_continues_under_the_fused_step(tmp_path):
    """What an older checkpoint holds (weights and Adam states of SAC.train's updates) is taken
    over: the fused step continues it as SAC.train does."""
    reference = _model(PAPER, fused=False)
    _train(reference, 0, 3, 64)
    reference.save(tmp_path / "sb3.zip")
    resumed = _model(dataclasses.replace(PAPER, seed=1), fused=True)
    load_sb3_weights(resumed, tmp_path / "sb3.zip")
    resumed._n_updates = reference._n_updates  # a counter: a checkpoint restores it apart
    _assert_same(_train(reference, 1, 3, 64), _train(resumed, 1, 3, 64))
    assert resumed._fused_step is not None
    for a, b in zip(_state(reference), _state(resumed), strict=True):
        torch.testing.assert_close(b, a, rtol=PARAM_RTOL, atol=PARAM_ATOL)
