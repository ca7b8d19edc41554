"""Every network of the agents: shapes, activation, initialisation and numpy inference copies.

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
build_actor
    An untrained SB3 SAC actor of the skills agent (what a saved skill set is loaded into).

Classes
-------
SkillPolicy, QPolicy
    SB3's SAC and DQN MLP policies with a cached training-mode switch.
Discriminator
    DIAYN's q_phi(z | s): an MLP obs_dim -> 64 -> 64 -> n_skills, returning logits.
NumpyMlp, NumpySkillActor
    Numpy copies of torch MLPs and of the SAC actor, for inference where no gradient flows.
GreedyQPolicy
    A numpy copy of a DQN's greedy (epsilon 0) policy: cheap to evaluate and to send to a worker.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import DQN
from stable_baselines3.common.torch_layers import FlattenExtractor
from stable_baselines3.dqn.policies import DQNPolicy
from stable_baselines3.sac.policies import LOG_STD_MAX, LOG_STD_MIN, Actor, SACPolicy

from sumo_merge.validation import is_real

__all__ = [
    "ACTIVATIONS",
    "DISCRIMINATOR_NET_ARCH",
    "DQN_ACTIVATIONS",
    "DQN_HIDDEN_LAYERS",
    "HIDDEN_UNITS",
    "LEAKY_RELU_SLOPE",
    "SAC_HIDDEN_LAYERS",
    "XAVIER_GAIN",
    "Discriminator",
    "GreedyQPolicy",
    "LeakyReLU001",
    "NumpyMlp",
    "NumpySkillActor",
    "OneSkillActor",
    "QPolicy",
    "SkillPolicy",
    "activation_class",
    "apply_he_init",
    "apply_xavier_init",
    "build_actor",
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


DQN_ACTIVATIONS: dict[str, type[torch.nn.Module]] = {
    "leaky_relu": LeakyReLU001,
    "relu": torch.nn.ReLU,
}
"""Hidden activations a config may name: the paper's leaky ReLU 0.01, or ReLU (SB3's default,
what the authors' stored models and their DIAYN code use)."""


def _named_activation(activation: str) -> type[torch.nn.Module]:
    if activation not in DQN_ACTIVATIONS:
        raise ValueError(
            f"unknown activation {activation!r}: expected one of {sorted(DQN_ACTIVATIONS)}"
        )
    return DQN_ACTIVATIONS[activation]


def sac_policy_kwargs(fused_adam: bool = False, activation: str = "leaky_relu") -> dict[str, Any]:
    """SB3 ``policy_kwargs`` of the skills agent: actor and critics with 2 x 64 hidden layers.

    ``fused_adam`` gives their Adam optimisers torch's fused kernel: the same update to float
    rounding, in fewer Python-level operations per step. ``activation`` names the hidden
    activation (:data:`DQN_ACTIVATIONS`; paper IV-A: leaky ReLU 0.01).

    Returns
    -------
    dict
        ``dict(net_arch=dict(pi=[64, 64], qf=[64, 64]), activation_fn=LeakyReLU001)`` (plus
        ``optimizer_kwargs``); a fresh dict on every call, so callers may modify it.
    """
    layers = hidden_layers(SAC_HIDDEN_LAYERS)
    kwargs: dict[str, Any] = {
        "net_arch": {"pi": list(layers), "qf": list(layers)},
        "activation_fn": _named_activation(activation),
    }
    if fused_adam:
        kwargs["optimizer_kwargs"] = {"fused": True}
    return kwargs


def dqn_policy_kwargs(
    net_arch: Sequence[int] | None = None, activation: str = "leaky_relu"
) -> dict[str, Any]:
    """SB3 ``policy_kwargs`` of the DQN agents; by default the paper's 3 x 64 leaky-ReLU layers.

    Adam runs torch's ``foreach`` implementation: on the CPU torch would pick its per-tensor loop,
    and the two give bitwise the same parameters (tested), the ``foreach`` one in fewer
    Python-level operations per gradient step. (The fused kernel is faster still, but not
    bitwise the same, so the DQNs would no longer train exactly as SB3's defaults do.)

    Returns
    -------
    dict
        ``dict(net_arch=[...], activation_fn=..., optimizer_kwargs={"foreach": True})``; a fresh
        dict on every call.
    """
    arch = hidden_layers(DQN_HIDDEN_LAYERS) if net_arch is None else [int(u) for u in net_arch]
    return {
        "net_arch": arch,
        "activation_fn": _named_activation(activation),
        "optimizer_kwargs": {"foreach": True},
    }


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
    if not (is_real(gain) and gain > 0):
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


@torch.no_grad()
def he_init_(layers: Sequence[torch.nn.Linear], outputs: Sequence[torch.nn.Linear]) -> None:
    """The authors' DIAYN initialisation, in place: Kaiming (He) normal weights for the hidden
    ``layers``, Xavier uniform for the ``outputs``, every bias zero."""
    for layer in layers:
        torch.nn.init.kaiming_normal_(layer.weight)
    for layer in outputs:
        torch.nn.init.xavier_uniform_(layer.weight)
    for layer in (*layers, *outputs):
        if layer.bias is not None:
            torch.nn.init.zeros_(layer.bias)


def _split_mlp(module: torch.nn.Module) -> tuple[list[torch.nn.Linear], list[torch.nn.Linear]]:
    """(hidden Linears, [output Linear]) of a plain MLP stack: its last Linear is the output."""
    linears = [m for m in module.modules() if isinstance(m, torch.nn.Linear)]
    return linears[:-1], linears[-1:]


@torch.no_grad()
def apply_he_init(model: Any) -> Any:
    """:func:`he_init_` on an SB3 SAC model (actor trunk hidden, ``mu`` and ``log_std`` outputs;
    each critic's last layer an output) and its discriminator, if any; the target critics then
    copy the critics. Returns ``model``."""
    policy = model.policy
    actor = policy.actor
    he_init_(
        [m for m in actor.latent_pi.modules() if isinstance(m, torch.nn.Linear)],
        [actor.mu, actor.log_std],
    )
    for q_net in policy.critic.q_networks:
        he_init_(*_split_mlp(q_net))
    policy.critic_target.load_state_dict(policy.critic.state_dict())
    discriminator = getattr(model, "discriminator", None)
    if discriminator is not None:
        he_init_(*_split_mlp(discriminator))
    return model


class _ModeCachingPolicy:
    """Mixin: ``set_training_mode`` returns at once when the mode is already set.

    SB3 calls ``policy.set_training_mode(False)`` before every action it predicts, and torch walks
    every sub-module to set the flag, a large share of the cost of one action for networks this
    small; the flag only flips between the collection and the training phases.
    """

    def set_training_mode(self, mode: bool) -> None:
        if self.training == mode:  # set together with every sub-module by the last switch
            return
        super().set_training_mode(mode)  # type: ignore[misc]


class SkillPolicy(_ModeCachingPolicy, SACPolicy):
    """SB3's SAC ``MlpPolicy`` with the cached training-mode switch."""


class QPolicy(_ModeCachingPolicy, DQNPolicy):
    """SB3's DQN ``MlpPolicy`` with the cached training-mode switch."""


# ------------------------------------------------------------------------------ skills agent
ACTIVATIONS: dict[str, type[torch.nn.Module]] = {
    LeakyReLU001.__name__: LeakyReLU001,
    torch.nn.ReLU.__name__: torch.nn.ReLU,
}
"""Activations a saved skill set may name: the loader maps names to classes through this table,
so nothing is imported or unpickled from the files."""
DISCRIMINATOR_NET_ARCH = (HIDDEN_UNITS,) * SAC_HIDDEN_LAYERS
"""Hidden layers of q_phi (paper IV-A: 2 x 64)."""


def activation_class(name: str) -> type[torch.nn.Module]:
    """The activation class named ``name`` in :data:`ACTIVATIONS`; ``ValueError`` otherwise."""
    if name not in ACTIVATIONS:
        raise ValueError(f"unknown activation {name!r}: expected one of {sorted(ACTIVATIONS)}")
    return ACTIVATIONS[name]


class Discriminator(torch.nn.Module):
    """q_phi(z | s): an MLP from the (binned) state to the logits of the skills.

    ``obs_dim -> 64 -> 64 -> n_skills`` with leaky ReLU 0.01 (or the named ``activation``) and
    Xavier normal init (gain 1), zero biases (paper IV-A).

    Parameters
    ----------
    obs_dim
        Entries of the state (the env observation, without the one-hot).
    n_skills
        Number of skills (outputs).
    net_arch
        Hidden layer widths.
    activation
        Name of the hidden activation in :data:`ACTIVATIONS`.
    """

    def __init__(
        self,
        obs_dim: int,
        n_skills: int,
        net_arch: Sequence[int] = DISCRIMINATOR_NET_ARCH,
        activation: str = LeakyReLU001.__name__,
    ) -> None:
        super().__init__()
        self.obs_dim, self.n_skills, self.net_arch = int(obs_dim), int(n_skills), tuple(net_arch)
        self.activation = activation
        """Name of the hidden activation (:data:`ACTIVATIONS`)."""
        activation_fn = activation_class(activation)
        layers: list[torch.nn.Module] = []
        width = self.obs_dim
        for hidden in self.net_arch:
            layers += [torch.nn.Linear(width, int(hidden)), activation_fn()]
            width = int(hidden)
        layers.append(torch.nn.Linear(width, self.n_skills))
        self.net = torch.nn.Sequential(*layers)
        xavier_init_(self)

    def forward(self, states: torch.Tensor) -> torch.Tensor:
        """Logits ``(n, n_skills)`` of q_phi(z | s) for states ``(n, obs_dim)``."""
        return self.net(states)


def build_actor(
    obs_dim: int,
    n_skills: int,
    action_low: np.ndarray,
    action_high: np.ndarray,
    net_arch: list[int],
    activation: str = LeakyReLU001.__name__,
) -> Actor:
    """An untrained SB3 SAC :class:`~stable_baselines3.sac.policies.Actor` of the skills agent.

    Its input is ``obs_dim`` observation entries followed by one-hot(z) of ``n_skills`` entries
    (a ``FlattenExtractor``, no gSDE, as SB3's ``SAC("MlpPolicy")`` builds it); its output, as in
    SB3, is squashed to [-1, 1] and rescaled to [action_low, action_high] by the caller.
    """
    low = np.concatenate([np.full(obs_dim, -np.inf), np.zeros(n_skills)]).astype(np.float32)
    high = np.concatenate([np.full(obs_dim, np.inf), np.ones(n_skills)]).astype(np.float32)
    obs_space = gym.spaces.Box(low, high, dtype=np.float32)
    action_space = gym.spaces.Box(
        np.asarray(action_low, dtype=np.float32),
        np.asarray(action_high, dtype=np.float32),
        dtype=np.float32,
    )
    extractor = FlattenExtractor(obs_space)
    return Actor(
        obs_space,
        action_space,
        net_arch=list(net_arch),
        features_extractor=extractor,
        features_dim=extractor.features_dim,
        activation_fn=activation_class(activation),
    )


# ---------------------------------------------------------------------- numpy inference copies
class NumpyMlp:
    """A numpy copy of a torch MLP (SB3's ``Flatten``/``Linear``/activation stacks) for inference.

    Where no gradient flows (evaluation, frozen skills, action selection) a numpy forward of these
    small networks costs a fraction of a torch call, and the copy pickles to a few kB (it is what
    an evaluation worker receives). Supports Flatten, Identity, Linear, LeakyReLU, ReLU and Tanh;
    other layers raise ``TypeError``. Outputs equal torch's to float32 rounding.

    Parameters
    ----------
    layers
        ``(kind, parameters)`` in forward order, as :meth:`from_module` builds them.
    """

    def __init__(self, layers: list[tuple[str, tuple[Any, ...]]]) -> None:
        self.layers = layers

    @classmethod
    @torch.no_grad()
    def from_module(cls, module: torch.nn.Module) -> NumpyMlp:
        """Copy the leaves of ``module`` in forward (registration) order."""
        ops: list[tuple[str, tuple[Any, ...]]] = []
        for leaf in module.modules():
            if list(leaf.children()):
                continue  # a container: its leaves follow in forward order
            if isinstance(leaf, torch.nn.Linear):
                weight = leaf.weight.detach().cpu().numpy().T.astype(np.float32)
                bias = (
                    leaf.bias.detach().cpu().numpy().astype(np.float32)
                    if leaf.bias is not None
                    else np.zeros(weight.shape[1], dtype=np.float32)
                )
                ops.append(("linear", (weight.copy(), bias.copy())))
            elif isinstance(leaf, torch.nn.LeakyReLU):
                ops.append(("leaky_relu", (np.float32(leaf.negative_slope),)))
            elif isinstance(leaf, torch.nn.ReLU):
                ops.append(("leaky_relu", (np.float32(0.0),)))
            elif isinstance(leaf, torch.nn.Tanh):
                ops.append(("tanh", ()))
            elif isinstance(leaf, torch.nn.Flatten | torch.nn.Identity):
                continue  # inputs are already flat vectors
            else:
                raise TypeError(f"NumpyMlp cannot copy a {type(leaf).__name__} layer")
        return cls(ops)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """The output for inputs ``(..., in_dim)`` (float32).

        Each layer works in place on the fresh array its linear map returns; a leaky ReLU of
        slope s in [0, 1] is max(x, s x), the same values as torch's (x if x > 0 else s x) with
        fewer temporaries than ``np.where``.
        """
        x = np.asarray(x, dtype=np.float32)
        if self.layers and self.layers[0][0] != "linear":
            x = x.copy()  # never modify the caller's array
        return _forward(self.layers, x)


def _forward(layers: list[tuple[str, tuple[Any, ...]]], x: np.ndarray) -> np.ndarray:
    """:class:`NumpyMlp`'s layers applied to ``x``, which the first layer may modify in place."""
    for kind, params in layers:
        if kind == "linear":
            x = np.dot(x, params[0])
            x += params[1]
        elif kind == "leaky_relu":
            slope = params[0]
            if 0 <= slope <= 1:
                np.maximum(x, slope * x, out=x)
            else:
                x = np.where(x > 0, x, slope * x)
        else:  # tanh
            np.tanh(x, out=x)
    return x


class GreedyQPolicy:
    """The greedy (epsilon 0) action of a DQN, from a numpy copy of its Q network.

    The action of ``model.predict(obs, deterministic=True)`` for one observation (first maximum,
    as ``torch.argmax``), except where two Q values lie within float rounding of each other: the
    numpy and torch sums round differently in the last bits, so such near-ties may break the
    other way. On 5,000 random observations of R2's trained Q networks the two differed by about
    1e-7 of the values (at most 2e-5), and no action differed. See :class:`NumpyMlp` for why
    numpy.
    """

    def __init__(self, q_net: NumpyMlp) -> None:
        self.q_net = q_net

    @classmethod
    def from_model(cls, model: DQN) -> GreedyQPolicy:
        """Snapshot of ``model.q_net`` (SB3 ``QNetwork``: features extractor, then the MLP)."""
        return cls(NumpyMlp.from_module(model.q_net))

    def q_values(self, observation: np.ndarray) -> np.ndarray:
        """Q values of the actions at one observation."""
        return self.q_net(np.asarray(observation, dtype=np.float32).reshape(-1))

    def __call__(self, observation: np.ndarray) -> int:
        """The greedy action (first maximum, as ``torch.argmax``)."""
        return int(np.argmax(self.q_values(observation)))


class NumpySkillActor:
    """A numpy copy of an SB3 SAC :class:`~stable_baselines3.sac.policies.Actor` (no gSDE).

    :meth:`squashed` returns tanh(mu) (deterministic) or tanh(mu + sigma eps) for given standard
    normal ``eps``, in [-1, 1], as ``Actor.get_action_dist_params`` plus SB3's squashing do;
    scaling to the action box is the caller's.
    """

    def __init__(self, latent: NumpyMlp, mu: NumpyMlp, log_std: NumpyMlp) -> None:
        self.latent, self.mu, self.log_std = latent, mu, log_std

    @classmethod
    def from_actor(cls, actor: Actor) -> NumpySkillActor:
        """Copy ``actor``'s weights (taken now: copy again after the actor trains)."""
        if actor.use_sde:
            raise TypeError("NumpySkillActor does not copy gSDE actors")
        return cls(
            NumpyMlp.from_module(actor.latent_pi),
            NumpyMlp.from_module(actor.mu),
            NumpyMlp.from_module(actor.log_std),
        )

    def mean_log_std(self, inputs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(mu, log sigma)`` for inputs ``(n, in_dim)``, log sigma clamped as SB3 does."""
        latent = self.latent(inputs)
        # np.minimum(np.maximum(.)) is np.clip's result without its Python dispatch layers
        log_std = self.log_std(latent)
        np.maximum(log_std, LOG_STD_MIN, out=log_std)
        np.minimum(log_std, LOG_STD_MAX, out=log_std)
        return self.mu(latent), log_std

    def squashed(self, inputs: np.ndarray, eps: np.ndarray | None) -> np.ndarray:
        """tanh(mu) when ``eps`` is None, else tanh(mu + exp(log sigma) eps)."""
        mean, log_std = self.mean_log_std(inputs)
        if eps is None:
            return np.tanh(mean)
        return np.tanh(mean + np.exp(log_std) * eps)


class OneSkillActor:
    """:meth:`NumpySkillActor.squashed` of one input ``[obs, one_hot(skill)]`` at a time.

    A frozen skill acts once per low-level step, one observation at a time, so the small costs
    around the matrix products decide its speed. Here the one-hot part of the first layer's
    product, ``one_hot(z) @ W[obs_dim:]``, is the row ``W[obs_dim + z]``: it is folded into a
    per-skill bias, so the first product is ``obs @ W[:obs_dim]``; the mu and log sigma heads
    (one linear layer each in SB3's actor) are one matrix; and every product is matrix-vector.
    The values equal :meth:`NumpySkillActor.squashed`'s to float32 rounding (the sums are
    grouped differently).

    Parameters
    ----------
    actor
        The numpy copy of the actor (its latent network starts with a linear layer of
        ``obs_dim + n_skills`` inputs; each head is one linear layer).
    obs_dim, n_skills
        The input layout: ``obs_dim`` observation entries, then a one-hot of ``n_skills``.
    """

    def __init__(self, actor: NumpySkillActor, obs_dim: int, n_skills: int) -> None:
        layers = actor.latent.layers
        heads = (actor.mu.layers, actor.log_std.layers)
        if (
            not layers
            or layers[0][0] != "linear"
            or any([kind for kind, _ in head] != ["linear"] for head in heads)
        ):
            raise TypeError(
                "OneSkillActor needs a linear first layer and one linear layer per head"
            )
        weight, bias = layers[0][1]
        if weight.shape[0] != obs_dim + n_skills:
            raise ValueError(
                f"the actor's first layer has {weight.shape[0]} inputs, expected obs_dim + "
                f"n_skills = {obs_dim + n_skills}"
            )
        self._first_weight = np.ascontiguousarray(weight[:obs_dim])
        self._skill_bias = np.ascontiguousarray(bias[None, :] + weight[obs_dim:])
        self._hidden = layers[1:]
        (mu_weight, mu_bias), (std_weight, std_bias) = (head[0][1] for head in heads)
        self._head_weight = np.ascontiguousarray(np.concatenate([mu_weight, std_weight], axis=1))
        self._head_bias = np.concatenate([mu_bias, std_bias])
        self.action_dim = int(mu_weight.shape[1])

    def squashed(self, obs: np.ndarray, skill: int, eps: np.ndarray | None) -> np.ndarray:
        """tanh(mu) when ``eps`` is None, else tanh(mu + exp(log sigma) eps), for one float32
        observation ``(obs_dim,)`` and skill; ``eps`` has shape ``(action_dim,)``."""
        x = np.dot(obs, self._first_weight)
        x += self._skill_bias[skill]
        out = np.dot(_forward(self._hidden, x), self._head_weight)
        out += self._head_bias
        mean, log_std = out[: self.action_dim], out[self.action_dim :]
        if eps is None:
            return np.tanh(mean)
        np.maximum(log_std, LOG_STD_MIN, out=log_std)
        np.minimum(log_std, LOG_STD_MAX, out=log_std)
        return np.tanh(mean + np.exp(log_std) * eps)
