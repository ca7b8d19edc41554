"""Network shapes, activation and Xavier initialisation of the agents (agents/networks.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from stable_baselines3 import DQN, SAC

import sumo_merge
from agents.networks import (
    LEAKY_RELU_SLOPE,
    LeakyReLU001,
    NumpyMlp,
    NumpySkillActor,
    OneSkillActor,
    apply_xavier_init,
    dqn_policy_kwargs,
    sac_policy_kwargs,
    xavier_init_,
)
from agents.skills import SkillObservation

N_SKILLS = 10
OBS_DIM = 12
ACTION_DIM = 2
N_DISCRETE_ACTIONS = 6
STD_REL_TOL = 0.03
"""Relative tolerance of a sample std over >= 100,000 weights (its sampling error is ~0.2%)."""
POOLED_STD_REL_TOL = 0.1
"""Relative tolerance of the pooled normalised std over the ~15,000 weights of small networks."""


@pytest.fixture
def skill_env():
    env = SkillObservation(sumo_merge.BinnedObservation(sumo_merge.SumoMergeEnv()), N_SKILLS)
    try:
        yield env
    finally:
        env.close()


@pytest.fixture
def discrete_env():
    env = sumo_merge.DiscreteActions(sumo_merge.SumoMergeEnv())
    try:
        yield env
    finally:
        env.close()


def _mlp_shape(module: torch.nn.Module) -> list[tuple[int, int] | float]:
    """(in, out) of each Linear and the slope of each LeakyReLU001, in order."""
    shape: list[tuple[int, int] | float] = []
    for layer in module.modules():
        if isinstance(layer, torch.nn.Linear):
            shape.append((layer.in_features, layer.out_features))
        elif isinstance(layer, torch.nn.LeakyReLU):
            assert isinstance(layer, LeakyReLU001)
            shape.append(layer.negative_slope)
        else:
            assert not isinstance(layer, torch.nn.ReLU | torch.nn.Tanh), layer
    return shape


def _normalised_weights(module: torch.nn.Module) -> torch.Tensor:
    """Every Linear weight divided by its Xavier normal std sqrt(2 / (fan_in + fan_out))."""
    parts = [
        layer.weight.detach().flatten() / math.sqrt(2.0 / (layer.in_features + layer.out_features))
        for layer in module.modules()
        if isinstance(layer, torch.nn.Linear)
    ]
    return torch.cat(parts)


def test_leaky_relu_has_the_papers_slope():
    assert LEAKY_RELU_SLOPE == 0.01
    act = LeakyReLU001()
    assert act.negative_slope == LEAKY_RELU_SLOPE
    assert torch.allclose(act(torch.tensor([-2.0, 3.0])), torch.tensor([-0.02, 3.0]))


def test_policy_kwargs_are_fresh_dicts():
    assert sac_policy_kwargs() == {
        "net_arch": {"pi": [64, 64], "qf": [64, 64]},
        "activation_fn": LeakyReLU001,
    }
    assert dqn_policy_kwargs() == {
        "net_arch": [64, 64, 64],
        "activation_fn": LeakyReLU001,
        "optimizer_kwargs": {"foreach": True},
    }
    first = sac_policy_kwargs()
    first["net_arch"]["pi"].append(1)
    assert sac_policy_kwargs()["net_arch"]["pi"] == [64, 64]


def test_sac_actor_and_critics_have_two_hidden_layers_of_64(skill_env):
    model = SAC("MlpPolicy", skill_env, policy_kwargs=sac_policy_kwargs(), device="cpu")
    in_dim = OBS_DIM + N_SKILLS
    s = LEAKY_RELU_SLOPE
    assert _mlp_shape(model.actor.latent_pi) == [(in_dim, 64), s, (64, 64), s]
    assert _mlp_shape(model.actor.mu) == [(64, ACTION_DIM)]
    assert _mlp_shape(model.actor.log_std) == [(64, ACTION_DIM)]
    assert len(model.critic.q_networks) == 2
    for q_net in (*model.critic.q_networks, *model.critic_target.q_networks):
        assert _mlp_shape(q_net) == [(in_dim + ACTION_DIM, 64), s, (64, 64), s, (64, 1)]


def test_dqn_q_net_has_three_hidden_layers_of_64(discrete_env):
    model = DQN("MlpPolicy", discrete_env, policy_kwargs=dqn_policy_kwargs(), device="cpu")
    s = LEAKY_RELU_SLOPE
    expected = [(OBS_DIM, 64), s, (64, 64), s, (64, 64), s, (64, N_DISCRETE_ACTIONS)]
    assert _mlp_shape(model.q_net) == expected
    assert _mlp_shape(model.q_net_target) == expected


@pytest.mark.parametrize("gain", [1.0, 2.0])
def test_xavier_init_has_the_xavier_normal_std_and_zero_biases(gain):
    torch.manual_seed(0)
    fan_in, fan_out = 1000, 400
    net = torch.nn.Sequential(torch.nn.Linear(fan_in, fan_out), torch.nn.LeakyReLU())
    assert xavier_init_(net, gain=gain) is net
    weight, bias = net[0].weight.detach(), net[0].bias.detach()
    expected_std = gain * math.sqrt(2.0 / (fan_in + fan_out))
    assert weight.std().item() == pytest.approx(expected_std, rel=STD_REL_TOL)
    assert abs(weight.mean().item()) < STD_REL_TOL * expected_std
    assert torch.count_nonzero(bias).item() == 0


def test_xavier_init_rejects_a_bad_gain():
    with pytest.raises(ValueError, match="gain"):
        xavier_init_(torch.nn.Linear(2, 2), gain=0.0)


def test_apply_xavier_init_on_sac_reinitialises_everything_and_syncs_targets(skill_env):
    torch.manual_seed(0)
    model = SAC("MlpPolicy", skill_env, policy_kwargs=sac_policy_kwargs(), device="cpu")
    params_before = [p.data_ptr() for p in model.actor.parameters()]
    # SB3's own init (torch's kaiming-uniform default) is far from Xavier normal.
    assert _normalised_weights(model.actor).std().item() < 1 - POOLED_STD_REL_TOL
    assert apply_xavier_init(model) is model
    for net in (model.actor, model.critic):
        assert _normalised_weights(net).std().item() == pytest.approx(1.0, rel=POOLED_STD_REL_TOL)
        for layer in net.modules():
            if isinstance(layer, torch.nn.Linear):
                assert torch.count_nonzero(layer.bias).item() == 0
    target = model.critic_target.state_dict()
    for name, value in model.critic.state_dict().items():
        assert torch.equal(value, target[name]), name
    # In place: the optimisers still hold the re-initialised tensors.
    assert [p.data_ptr() for p in model.actor.parameters()] == params_before
    held = model.actor.optimizer.param_groups[0]["params"]
    assert all(a is b for a, b in zip(held, model.actor.parameters(), strict=True))


def test_apply_xavier_init_on_dqn_syncs_the_target(discrete_env):
    torch.manual_seed(0)
    model = DQN("MlpPolicy", discrete_env, policy_kwargs=dqn_policy_kwargs(), device="cpu")
    apply_xavier_init(model)
    assert _normalised_weights(model.q_net).std().item() == pytest.approx(
        1.0, rel=POOLED_STD_REL_TOL
    )
    target = model.q_net_target.state_dict()
    for name, value in model.q_net.state_dict().items():
        assert torch.equal(value, target[name]), name


def test_apply_xavier_init_rejects_a_non_model():
    with pytest.raises(TypeError):
        apply_xavier_init(object())


def test_training_mode_switch_is_cached_but_still_switches():
    """The cached switch skips the module walk only when the mode is already set."""
    import gymnasium as gym
    from stable_baselines3 import DQN, SAC

    from agents.networks import QPolicy, SkillPolicy

    box = gym.make("Pendulum-v1")
    sac = SAC(SkillPolicy, box, policy_kwargs=sac_policy_kwargs(), device="cpu")
    dqn = DQN(QPolicy, gym.make("CartPole-v1"), policy_kwargs=dqn_policy_kwargs(), device="cpu")
    # the target networks stay in eval mode by SB3's design; the online nets follow the switch
    for policy, online in ((sac.policy, ("actor", "critic")), (dqn.policy, ("q_net",))):
        for mode in (False, True, True, False, False, True):
            policy.set_training_mode(mode)
            for name in online:
                assert all(m.training == mode for m in getattr(policy, name).modules())


@pytest.mark.parametrize(
    "activation",
    [LeakyReLU001, torch.nn.ReLU, torch.nn.Tanh, lambda: torch.nn.LeakyReLU(1.5)],
    ids=["leaky_relu_0.01", "relu", "tanh", "leaky_relu_1.5"],
)
def test_numpy_mlp_equals_torch_and_leaves_its_input_alone(activation):
    torch.manual_seed(0)
    net = torch.nn.Sequential(
        torch.nn.Flatten(),
        torch.nn.Linear(7, 16),
        activation(),
        torch.nn.Linear(16, 16),
        activation(),
        torch.nn.Linear(16, 3),
    )
    x = torch.randn(64, 7) * 3
    expected = net(x).detach().numpy()
    copy = NumpyMlp.from_module(net)
    inputs = x.numpy().copy()
    np.testing.assert_allclose(copy(inputs), expected, rtol=1e-5, atol=1e-6)
    np.testing.assert_array_equal(inputs, x.numpy())
    for row, want in zip(inputs, expected, strict=True):  # one observation at a time
        np.testing.assert_allclose(copy(row), want, rtol=1e-5, atol=1e-6)
    activation_first = NumpyMlp([("leaky_relu", (np.float32(0.5),))])
    negative = -np.ones(3, dtype=np.float32)
    assert activation_first(negative).tolist() == [-0.5, -0.5, -0.5]
    assert negative.tolist() == [-1.0, -1.0, -1.0]


def test_one_skill_actor_refuses_other_layouts():
    linear = NumpyMlp([("linear", (np.ones((4, 3), np.float32), np.zeros(3, np.float32)))])
    head = NumpyMlp([("linear", (np.ones((3, 2), np.float32), np.zeros(2, np.float32)))])
    OneSkillActor(NumpySkillActor(linear, head, head), obs_dim=2, n_skills=2)
    with pytest.raises(ValueError, match="4 inputs, expected obs_dim \\+ n_skills = 5"):
        OneSkillActor(NumpySkillActor(linear, head, head), obs_dim=2, n_skills=3)
    tanh_first = NumpyMlp([("tanh", ()), *linear.layers])
    with pytest.raises(TypeError, match="linear first layer"):
        OneSkillActor(NumpySkillActor(tanh_first, head, head), obs_dim=2, n_skills=2)
    deep_head = NumpyMlp([*head.layers, ("tanh", ())])
    with pytest.raises(TypeError, match="one linear layer per head"):
        OneSkillActor(NumpySkillActor(linear, deep_head, head), obs_dim=2, n_skills=2)
