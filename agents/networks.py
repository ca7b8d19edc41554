"""Network shapes, activation and initialisation shared by the agents (paper IV-A, SPEC section 9).

Every network of the paper has hidden layers of 64 units with a leaky ReLU of slope 0.01 and is
initialised with Xavier normal weights (gain 1) and zero biases. stable-baselines3 builds the
networks itself from ``policy_kwargs``: :func:`sac_policy_kwargs` and :func:`dqn_policy_kwargs`
give the shapes and the activation, and :func:`apply_xavier_init` re-initialises a constructed
model (its ``net_arch`` hooks have no initialiser option).

Functions
---------
sac_policy_kwargs
    ``policy_kwargs`` of the skills agent's SAC: actor and twin critics with 2 x 64 units.
dqn_policy_kwargs
    ``policy_kwargs`` of the DQN agents: a Q network with 3 x 64 units.
xavier_init_
    Xavier normal weights and zero biases for every ``torch.nn.Linear`` of a module, in place.
apply_xavier_init
    :func:`xavier_init_` on an SB3 model's policy, then target networks := online networks.
"""

from __future__ import annotations

from typing import Any

import torch
from stable_baselines3.dqn.policies import DQNPolicy
from stable_baselines3.sac.policies import SACPolicy

__all__ = [
    "DQN_HIDDEN_LAYERS",
    "HIDDEN_UNITS",
    "LEAKY_RELU_SLOPE",
    "SAC_HIDDEN_LAYERS",
    "XAVIER_GAIN",
    "LeakyReLU001",
    "apply_xavier_init",
    "dqn_policy_kwargs",
    "hidden_layers",
    "sac_policy_kwargs",
    "xavier_init_",
]

LEAKY_RELU_SLOPE = 0.01
"""Negative slope of every hidden activation (paper IV-A)."""
HIDDEN_UNITS = 64
"""Units of every hidden layer (paper IV-A)."""
SAC_HIDDEN_LAYERS = 2
"""Hidden layers of the skills agent's policy, Q and discriminator networks."""
DQN_HIDDEN_LAYERS = 3
"""Hidden layers of the DQN agents' Q network."""
XAVIER_GAIN = 1.0
"""Gain ("scaling") of the Xavier normal initialisation (paper IV-A)."""

#: (online attribute, target attribute) pairs of SB3 policies whose targets must copy the online
#: network after a re-initialisation: SAC/TD3 critics and DQN Q networks.
_TARGET_PAIRS = (("critic", "critic_target"), ("q_net", "q_net_target"))


class LeakyReLU001(torch.nn.LeakyReLU):
    """``torch.nn.LeakyReLU`` with the paper's slope 0.01 fixed.

    SB3's ``activation_fn`` takes a class and calls it without arguments, so the slope has to be
    part of the class.
    """

    def __init__(self, inplace: bool = False) -> None:
        super().__init__(negative_slope=LEAKY_RELU_SLOPE, inplace=inplace)


def hidden_layers(n_layers: int) -> list[int]:
    """``n_layers`` hidden layers of :data:`HIDDEN_UNITS` units, as an SB3 ``net_arch`` list."""
    if isinstance(n_layers, bool) or not isinstance(n_layers, int) or n_layers < 1:
        raise ValueError(f"n_layers must be an integer >= 1, got {n_layers!r}")
    return [HIDDEN_UNITS] * n_layers


def sac_policy_kwargs() -> dict[str, Any]:
    """SB3 ``policy_kwargs`` of the skills agent: actor and critics with 2 x 64 leaky-ReLU layers.

    Returns
    -------
    dict
        ``dict(net_arch=dict(pi=[64, 64], qf=[64, 64]), activation_fn=LeakyReLU001)``; a fresh
        dict on every call, so callers may modify it.
    """
    layers = hidden_layers(SAC_HIDDEN_LAYERS)
    return {"net_arch": {"pi": list(layers), "qf": list(layers)}, "activation_fn": LeakyReLU001}


def dqn_policy_kwargs() -> dict[str, Any]:
    """SB3 ``policy_kwargs`` of the DQN agents: a Q network with 3 x 64 leaky-ReLU layers.

    Returns
    -------
    dict
        ``dict(net_arch=[64, 64, 64], activation_fn=LeakyReLU001)``; a fresh dict on every call.
    """
    return {"net_arch": hidden_layers(DQN_HIDDEN_LAYERS), "activation_fn": LeakyReLU001}


@torch.no_grad()
def xavier_init_(module: torch.nn.Module, gain: float = XAVIER_GAIN) -> torch.nn.Module:
    """Re-initialise every ``torch.nn.Linear`` inside ``module`` in place.

    Weights get :func:`torch.nn.init.xavier_normal_` (std = gain sqrt(2 / (fan_in + fan_out))),
    biases zeros. Other parameters are left alone. The tensors are modified in place, so
    optimisers that already hold them stay valid.

    Parameters
    ----------
    module
        Any module; ``module`` itself is included if it is a ``Linear``.
    gain
        Xavier gain, a positive finite number.

    Returns
    -------
    torch.nn.Module
        ``module``.
    """
    if isinstance(gain, bool) or not isinstance(gain, int | float) or not gain > 0:
        raise ValueError(f"gain must be a positive number, got {gain!r}")
    for layer in module.modules():
        if isinstance(layer, torch.nn.Linear):
            torch.nn.init.xavier_normal_(layer.weight, gain=float(gain))
            if layer.bias is not None:
                torch.nn.init.zeros_(layer.bias)
    return module


@torch.no_grad()
def apply_xavier_init(model: Any, gain: float = XAVIER_GAIN) -> Any:
    """Xavier-initialise an SB3 model's networks and make its target networks equal the online ones.

    Every ``Linear`` of ``model.policy`` (actor, critics, Q network, their targets) is
    re-initialised by :func:`xavier_init_`; then ``critic_target`` (SAC, TD3) and
    ``q_net_target`` (DQN) load the state of ``critic`` / ``q_net``, as SB3 does at construction.
    Call it right after constructing the model, before training.

    Parameters
    ----------
    model
        A stable-baselines3 model with a ``policy`` attribute (SAC, DQN, or a subclass).
    gain
        Xavier gain.

    Returns
    -------
    model
        The same model, for chaining.
    """
    policy = getattr(model, "policy", None)
    if not isinstance(policy, torch.nn.Module):
        raise TypeError(
            f"apply_xavier_init expects an SB3 model with a torch policy, got {type(model).__name__}"
        )
    xavier_init_(policy, gain)
    for online, target in _TARGET_PAIRS:
        if hasattr(policy, online) and hasattr(policy, target):
            getattr(policy, target).load_state_dict(getattr(policy, online).state_dict())
    return model


class _ModeCachingPolicy:
    """Mixin: ``set_training_mode`` returns at once when the mode is already set.

    SB3 calls ``policy.set_training_mode(False)`` before every action it predicts, and torch walks
    every sub-module to set the flag (about 0.2 ms for these small nets, a third of the cost of an
    action); the flag only flips between the collection and the training phases.
    """

    def set_training_mode(self, mode: bool) -> None:
        if self.training == mode:  # set together with every sub-module by the last switch
            return
        super().set_training_mode(mode)  # type: ignore[misc]


class SkillPolicy(_ModeCachingPolicy, SACPolicy):
    """SB3's SAC ``MlpPolicy`` with the cached training-mode switch."""


class QPolicy(_ModeCachingPolicy, DQNPolicy):
    """SB3's DQN ``MlpPolicy`` with the cached training-mode switch."""
