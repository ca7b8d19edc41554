"""DIAYN's gradient step fused: discriminator, twin critics and actor in one pass per batch.

:class:`agents.diayn.DIAYN` trains through SB3's ``SAC.train`` with a replay-buffer hook that
relabels rewards and steps the discriminator (paper II-B). For networks of 2 x 64 units most of
that step's time is spent around the arithmetic, not in it: module calls, distribution objects,
autograd's graph, ``Optimizer.step``'s bookkeeping, fresh tensors for every sample.
:class:`FusedDiaynStep` computes the same losses and the same parameter updates with far fewer
operations:

* the batch indices of all gradient steps of a call are drawn at once, from the generator and in
  the order SB3's ``ReplayBuffer.sample`` draws them, and the rows are gathered straight from
  the buffer's arrays;
* the discriminator's forward on s' gives both the pseudo-reward and its own loss (when it is
  trained on s', as in the paper);
* the two critics (and the two target critics) run as one stacked network
  (:class:`StackedTwinQ`): one matrix product for both first layers, one batched product per
  further layer, one Polyak update of every target tensor;
* every gradient is written out by hand (the chain rule of these MLPs, the squashed Gaussian's
  log-density and the losses), so no autograd graph is built, and the actor's loss reaches the
  critics' inputs only (SB3 also computes the critics' weight gradients of it, which its next
  ``zero_grad`` discards);
* each Adam step is one call of torch's fused kernel on the optimisers' own states
  (:class:`DirectFusedAdam`), without ``Optimizer.step``'s per-call grouping and checks.

Nothing about what is learned changes: SB3's modules, optimisers and their states stay the
source of truth (the stacked critic tensors are the storage the critics' parameters are views
of), so checkpoints, saved models and skill sets are unchanged, and the random numbers are drawn
from the same generators in the same order, so a seeded run gives SB3's run to float rounding
(tests/agents/test_fused_sac.py checks it against ``SAC.train``).

Classes
-------
Activation
    A hidden activation (leaky ReLU or ReLU) with its derivative.
DenseMlp
    Forward and hand-written backward of a stack of ``torch.nn.Linear`` layers.
StackedTwinQ
    An SB3 twin critic whose parameters are views of stacked ``(2, ...)`` tensors.
DirectFusedAdam
    Steps ``torch.optim.Adam(fused=True)`` optimisers by calling their kernel directly.
FusedDiaynStep
    The whole gradient step of a DIAYN model; :func:`fused_step_unsupported` says when it
    applies.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from stable_baselines3.common.torch_layers import FlattenExtractor
from stable_baselines3.sac.policies import LOG_STD_MAX, LOG_STD_MIN
from torch.optim.optimizer import _get_scalar_dtype

__all__ = [
    "Activation",
    "DenseMlp",
    "DirectFusedAdam",
    "FusedDiaynStep",
    "StackedTwinQ",
    "fused_step_unsupported",
]

SQUASH_EPSILON = 1e-6
"""SB3's ``SquashedDiagGaussianDistribution.epsilon`` in log(1 - tanh(u)^2 + epsilon)."""
LOG_SQRT_2PI = math.log(math.sqrt(2 * math.pi))
"""The constant of the normal log-density, as ``torch.distributions.Normal.log_prob`` has it."""

Saved = list[tuple[torch.Tensor, torch.Tensor]]
"""What a forward keeps for its backward: (layer input, pre-activation) of each layer."""


# ------------------------------------------------------------------------------ activations
class Activation:
    """A hidden activation and its derivative, as torch's autograd computes it.

    Parameters
    ----------
    slope
        Negative slope of a leaky ReLU; None for ReLU.
    """

    def __init__(self, slope: float | None) -> None:
        self.slope = slope

    @classmethod
    def of(cls, module: torch.nn.Module) -> Activation | None:
        """The activation of a ``LeakyReLU`` or ``ReLU`` module, or None for another module."""
        if isinstance(module, torch.nn.LeakyReLU):
            return cls(float(module.negative_slope))
        if isinstance(module, torch.nn.ReLU):
            return cls(None)
        return None

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Activation) and other.slope == self.slope

    def __hash__(self) -> int:
        return hash(self.slope)

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        return F.relu(z) if self.slope is None else F.leaky_relu(z, self.slope)

    def backward(self, grad: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        """The gradient with respect to the pre-activation ``z`` (autograd's own kernels)."""
        if self.slope is None:
            return torch.ops.aten.threshold_backward(grad, z, 0.0)
        return torch.ops.aten.leaky_relu_backward(grad, z, self.slope, False)


def _mlp_layers(net: torch.nn.Module) -> tuple[list[torch.nn.Linear], Activation] | None:
    """(Linear layers, hidden activation) of an ``[Linear, act, ..., Linear(, act)]`` stack with
    biases and one kind of activation, or None for any other layout."""
    if not isinstance(net, torch.nn.Sequential):
        return None
    modules = list(net)
    linears, acts = modules[0::2], [Activation.of(m) for m in modules[1::2]]
    if not linears or not acts or any(a is None or a != acts[0] for a in acts):
        return None
    if not all(isinstance(m, torch.nn.Linear) and m.bias is not None for m in linears):
        return None
    return linears, acts[0]  # type: ignore[return-value]


# ------------------------------------------------------------------------ batch-major MLPs
class DenseMlp:
    """Forward and hand-written backward of ``Linear`` layers with one hidden activation,
    batch-major (rows are samples), on the layers' own parameters.

    Parameters
    ----------
    linears
        The layers, in order.
    activation
        The activation after every layer but the last, and after the last with
        ``activate_last``.
    activate_last
        Whether the last layer is followed by the activation too (SB3's actor trunk is).
    """

    def __init__(
        self, linears: Sequence[torch.nn.Linear], activation: Activation, activate_last: bool
    ) -> None:
        self.linears = list(linears)
        self.activation = activation
        self.activate_last = activate_last

    @property
    def parameters(self) -> list[torch.nn.Parameter]:
        """``[W_0, b_0, W_1, b_1, ...]``, the order of :meth:`backward`'s gradients."""
        return [p for lin in self.linears for p in (lin.weight, lin.bias)]

    def _activated(self, i: int) -> bool:
        return i < len(self.linears) - 1 or self.activate_last

    def forward(self, x: torch.Tensor, saved: Saved | None = None) -> torch.Tensor:
        """The output for inputs ``(n, in)``; with ``saved``, what the backward needs."""
        h = x
        for i, lin in enumerate(self.linears):
            z = F.linear(h, lin.weight, lin.bias)
            if saved is not None:
                saved.append((h, z))
            h = self.activation.forward(z) if self._activated(i) else z
        return h

    def backward(
        self, saved: Saved, grad: torch.Tensor, input_grad: bool = False
    ) -> tuple[list[torch.Tensor], torch.Tensor | None]:
        """(gradients ``[dW_0, db_0, ...]``, gradient of the input or None) of the scalar whose
        gradient with respect to the output is ``grad``."""
        grads: list[torch.Tensor] = []
        for i in range(len(self.linears) - 1, -1, -1):
            h, z = saved[i]
            if self._activated(i):
                grad = self.activation.backward(grad, z)
            grads += [grad.sum(0), torch.mm(grad.T, h)]
            if i > 0 or input_grad:
                grad = torch.mm(grad, self.linears[i].weight)
        grads.reverse()
        return grads, (grad if input_grad else None)


# --------------------------------------------------------------------------- stacked critics
class StackedTwinQ:
    """The two Q networks of an SB3 ``ContinuousCritic`` as one stacked network.

    Layer j's weights of both networks live in one tensor ``(2, out_j, in_j)`` (and the biases in
    ``(2, out_j)``); each network's ``Linear`` parameters are re-pointed to views of it, so SB3's
    modules, state dicts and optimisers keep working on the same numbers. Activations are kept
    feature-major ``(2, units, batch)``: the first layers of both networks are one matrix
    product, every further layer one batched product, and every weight gradient comes out
    contiguous in the parameters' own layout (torch's fused Adam needs that).

    Parameters
    ----------
    critic
        An SB3 ``ContinuousCritic`` with two ``[Linear, act, ..., Linear]`` Q networks of equal
        shapes and one output each.
    """

    def __init__(self, critic: torch.nn.Module) -> None:
        self.critic = critic
        nets = [_mlp_layers(q) for q in critic.q_networks]
        if len(nets) != 2 or any(n is None for n in nets):
            raise ValueError("StackedTwinQ needs two [Linear, act, ..., Linear] Q networks")
        (first, activation), (second, other) = nets  # type: ignore[misc]
        if [lin.weight.shape for lin in first] != [lin.weight.shape for lin in second]:
            raise ValueError("StackedTwinQ needs two Q networks of the same shapes")
        if activation != other or len(first) < 2 or first[-1].out_features != 1:
            raise ValueError("StackedTwinQ needs two Q networks of one activation and one output")
        if len(list(critic.q_networks[0])) != 2 * len(first) - 1:
            raise ValueError("StackedTwinQ needs Q networks without an output activation")
        self.layers = list(zip(first, second, strict=True))
        self.activation = activation
        self.tensors: list[torch.Tensor] = []
        """Stacked weight and bias of each layer, in order: ``[W_0, b_0, W_1, b_1, ...]``."""
        self.bind()

    def _views(self) -> list[tuple[torch.nn.Parameter, torch.Tensor]]:
        pairs = []
        for j, (a, b) in enumerate(self.layers):
            weight, bias = self.tensors[2 * j], self.tensors[2 * j + 1]
            pairs += [(a.weight, weight[0]), (b.weight, weight[1]), (a.bias, bias[0])]
            pairs.append((b.bias, bias[1]))
        return pairs

    def is_bound(self) -> bool:
        """Whether every parameter is still the view of its stacked tensor (something that
        replaces a parameter's ``data``, not its values, breaks the link)."""
        return bool(self.tensors) and all(
            p.data_ptr() == v.data_ptr() and p.shape == v.shape for p, v in self._views()
        )

    @torch.no_grad()
    def bind(self) -> None:
        """Copy the parameters into fresh stacked tensors and make them views of those."""
        tensors = []
        for a, b in self.layers:
            tensors.append(torch.stack([a.weight.detach(), b.weight.detach()]).contiguous())
            tensors.append(torch.stack([a.bias.detach(), b.bias.detach()]).contiguous())
        self.tensors = tensors
        for param, view in self._views():
            param.data = view

    def parameters_in_order(self) -> list[torch.nn.Parameter]:
        """The SB3 parameters in the order of :meth:`split_gradients`' output."""
        return [p for p, _ in self._views()]

    def split_gradients(self, stacked: Sequence[torch.Tensor]) -> list[torch.Tensor]:
        """Per-parameter gradients (views) of stacked gradients, as :meth:`parameters_in_order`."""
        out = []
        for j in range(len(self.layers)):
            weight, bias = stacked[2 * j], stacked[2 * j + 1]
            out += [weight[0], weight[1], bias[0], bias[1]]
        return out

    def forward(self, inputs_t: torch.Tensor, saved: Saved | None = None) -> torch.Tensor:
        """Q values ``(2, batch)`` of both networks for feature-major inputs ``(in, batch)``;
        with ``saved``, what :meth:`backward` needs."""
        tensors = self.tensors
        weight, bias = tensors[0], tensors[1]
        z = torch.addmm(bias.reshape(-1, 1), weight.reshape(-1, weight.shape[2]), inputs_t)
        if saved is not None:
            saved.append((inputs_t, z))
        h = self.activation.forward(z).reshape(2, weight.shape[1], -1)
        last = len(tensors) // 2 - 1
        for j in range(1, last + 1):
            weight, bias = tensors[2 * j], tensors[2 * j + 1]
            z = torch.baddbmm(bias.unsqueeze(2), weight, h)
            if saved is not None:
                saved.append((h, z))
            h = self.activation.forward(z) if j < last else z
        return h.reshape(2, -1)

    def backward(
        self,
        saved: Saved,
        grad_q: torch.Tensor,
        weight_grads: bool = True,
        input_rows: slice | None = None,
    ) -> tuple[list[torch.Tensor], torch.Tensor | None]:
        """(stacked gradients ``[dW_0, db_0, ...]`` or [] without ``weight_grads``, gradient
        ``(rows, batch)`` of the inputs' ``input_rows`` or None) of the scalar whose gradient
        with respect to the Q values ``(2, batch)`` is ``grad_q``."""
        tensors = self.tensors
        grads: list[torch.Tensor] = []
        grad = grad_q.reshape(2, 1, -1)
        last = len(tensors) // 2 - 1
        for j in range(last, 0, -1):
            h, z = saved[j]
            if j < last:
                grad = self.activation.backward(grad, z)
            if weight_grads:
                grads += [grad.sum(2), torch.bmm(grad, h.transpose(1, 2))]
            grad = torch.bmm(tensors[2 * j].transpose(1, 2), grad)
        inputs_t, z = saved[0]
        grad = self.activation.backward(grad.reshape(z.shape), z)
        weight = tensors[0]
        if weight_grads:
            grads += [grad.sum(1).reshape(2, -1), torch.mm(grad, inputs_t.T).reshape(weight.shape)]
            grads.reverse()
        rows = None
        if input_rows is not None:
            rows = torch.mm(weight.reshape(-1, weight.shape[2])[:, input_rows].T, grad)
        return grads, rows


# ----------------------------------------------------------------------------------- Adam
class DirectFusedAdam:
    """``torch.optim.Adam(fused=True)`` steps as direct calls of ``torch._fused_adam_``.

    ``Optimizer.step`` regroups the parameters, gradients and states by device and type and
    checks them on every call; here the lists are built once per training phase
    (:meth:`prepare`) from the optimisers' own states, which they keep: a state is initialised
    as ``Adam`` initialises it, and the kernel and its arguments are those ``Adam.step`` uses,
    so the parameters and states are bitwise those of ``optimizer.step()``. Optimisers of the
    same settings (learning rate, betas, eps, weight decay) are stepped by one kernel call.

    Parameters
    ----------
    parts
        ``(optimizer, params)`` pairs: a ``torch.optim.Adam`` with ``fused=True`` and one
        parameter group (:meth:`unsupported`), and its parameters in the order their gradients
        will be given to :meth:`step`.
    """

    def __init__(self, parts: Sequence[tuple[torch.optim.Optimizer, Sequence[torch.Tensor]]]):
        for optimizer, params in parts:
            reason = self.unsupported(optimizer)
            if reason is not None:
                raise ValueError(f"DirectFusedAdam cannot step {reason}")
            group = optimizer.param_groups[0]["params"]
            if len(group) != len(params) or {id(p) for p in group} != {id(p) for p in params}:
                raise ValueError("DirectFusedAdam: params must be the optimiser's parameters")
        self.parts = [(optimizer, list(params)) for optimizer, params in parts]
        self.calls: list[tuple[slice, list[list[torch.Tensor]], dict[str, Any]]] = []
        self.prepare()

    @staticmethod
    def unsupported(optimizer: Any) -> str | None:
        """Why ``optimizer`` cannot be stepped directly, or None."""
        if type(optimizer) is not torch.optim.Adam:
            return f"a {type(optimizer).__name__} optimiser, not torch.optim.Adam"
        if len(optimizer.param_groups) != 1:
            return "an optimiser with several parameter groups"
        group = optimizer.param_groups[0]
        if not group.get("fused"):
            return "Adam without fused=True"
        for key in ("amsgrad", "maximize", "capturable", "differentiable"):
            if group.get(key):
                return f"Adam with {key}=True"
        if group.get("decoupled_weight_decay"):
            return "Adam with decoupled weight decay"
        if isinstance(group["lr"], torch.Tensor):
            return "Adam with a tensor learning rate"
        return None

    @torch.no_grad()
    def prepare(self) -> None:
        """(Re)read the settings and the state tensors (initialising states as Adam does)."""
        step_dtype = _get_scalar_dtype(is_fused=True)
        calls: list[tuple[slice, list[list[torch.Tensor]], dict[str, Any]]] = []
        start = 0
        for optimizer, params in self.parts:
            group = optimizer.param_groups[0]
            for p in params:
                state = optimizer.state[p]
                if len(state) == 0:
                    state["step"] = torch.zeros((), dtype=step_dtype, device=p.device)
                    state["exp_avg"] = torch.zeros_like(p, memory_format=torch.preserve_format)
                    state["exp_avg_sq"] = torch.zeros_like(p, memory_format=torch.preserve_format)
            beta1, beta2 = group["betas"]
            kwargs = {
                "amsgrad": False,
                "lr": float(group["lr"]),
                "beta1": float(beta1),
                "beta2": float(beta2),
                "weight_decay": float(group["weight_decay"]),
                "eps": float(group["eps"]),
                "maximize": False,
                "grad_scale": None,
                "found_inf": None,
            }
            lists = [
                list(params),
                [optimizer.state[p]["exp_avg"] for p in params],
                [optimizer.state[p]["exp_avg_sq"] for p in params],
                [optimizer.state[p]["step"] for p in params],
            ]
            end = start + len(params)
            if calls and calls[-1][2] == kwargs:  # the same settings: one kernel call
                previous, merged, _ = calls[-1]
                for into, more in zip(merged, lists, strict=True):
                    into += more
                calls[-1] = (slice(previous.start, end), merged, kwargs)
            else:
                calls.append((slice(start, end), lists, kwargs))
            start = end
        self.calls = calls
        self.steps = [s for _, lists, _ in calls for s in lists[3]]

    @torch.no_grad()
    def step(self, grads: Sequence[torch.Tensor]) -> None:
        """One Adam step of every optimiser with ``grads`` (all parameters' gradients, in
        ``parts``' order)."""
        torch._foreach_add_(self.steps, 1)
        for part, (params, exp_avgs, exp_avg_sqs, steps), kwargs in self.calls:
            part_grads = [g if g.is_contiguous() else g.contiguous() for g in grads[part]]
            torch._fused_adam_(params, part_grads, exp_avgs, exp_avg_sqs, [], steps, **kwargs)


# -------------------------------------------------------------------------------- the step
def fused_step_unsupported(model: Any) -> str | None:
    """Why :class:`FusedDiaynStep` cannot train ``model`` (an :class:`agents.diayn.DIAYN`), or
    None when it can: SAC with a fixed entropy coefficient, targets updated every step, no gSDE,
    twin MLP critics with their own flatten extractors, fused Adam optimisers, a plain replay
    buffer whose relabel hook is the model's own, no VecNormalize, the CPU."""
    policy = model.policy
    buffer = model.replay_buffer
    checks = (
        (model.use_sde, "gSDE"),
        (model.ent_coef_optimizer is not None, "a learned entropy coefficient"),
        (model.target_update_interval != 1, "target_update_interval != 1"),
        (model._vec_normalize_env is not None, "VecNormalize"),
        (getattr(buffer, "optimize_memory_usage", True), "a memory-optimised replay buffer"),
        (getattr(buffer, "relabel", None) != model.relabel, "a replaced relabel hook"),
        (policy.share_features_extractor, "a shared features extractor"),
        (len(policy.critic.q_networks) != 2, "not two critics"),
        (str(model.device) != "cpu", "a device other than the CPU"),
    )
    for failed, what in checks:
        if failed:
            return what
    for extractor in (
        policy.actor.features_extractor,
        policy.critic.features_extractor,
        policy.critic_target.features_extractor,
    ):
        if type(extractor) is not FlattenExtractor:
            return f"a {type(extractor).__name__} features extractor"
    actor = policy.actor
    nets = [*policy.critic.q_networks, *policy.critic_target.q_networks, model.discriminator.net]
    if any(_mlp_layers(net) is None for net in [*nets, actor.latent_pi]):
        return "a network that is not a [Linear, activation, ..., Linear] stack"
    if len(actor.latent_pi) % 2 or not all(
        isinstance(head, torch.nn.Linear) and head.bias is not None
        for head in (actor.mu, actor.log_std)
    ):
        return "an actor that is not a [Linear, activation, ...] trunk with Linear heads"
    for optimizer in (actor.optimizer, policy.critic.optimizer, model.discriminator_optimizer):
        reason = DirectFusedAdam.unsupported(optimizer)
        if reason is not None:
            return reason
    return None


class FusedDiaynStep:
    """The gradient steps of :meth:`agents.diayn.DIAYN.train`, fused (see the module docstring).

    Per gradient step, in SB3's order: the batch (indices drawn by ``np.random.randint`` as
    ``ReplayBuffer.sample`` draws them); the pseudo-reward from the discriminator before its
    step, and the discriminator's cross-entropy step; the actor's reparametrised actions at s
    and s' (two standard normal draws of torch's generator, as SB3's two ``action_log_prob``
    calls draw them); the soft target from the target critics; the critics' step; the actor's
    step against the updated critics; the Polyak update of the targets.

    Build it once per model; :meth:`run` re-reads everything that a load may have replaced
    (optimiser states, learning rates, the stacked critics' link to the parameters).
    """

    def __init__(self, model: Any) -> None:
        reason = fused_step_unsupported(model)
        if reason is not None:
            raise ValueError(f"the fused DIAYN step does not support {reason}")
        self.model = model
        policy = model.policy
        actor = policy.actor
        trunk, activation = _mlp_layers(actor.latent_pi)  # type: ignore[misc]
        self.actor_trunk = DenseMlp(trunk, activation, activate_last=True)
        self.actor_heads = (actor.mu, actor.log_std)
        self.actor_params = [*self.actor_trunk.parameters, actor.mu.weight, actor.mu.bias]
        self.actor_params += [actor.log_std.weight, actor.log_std.bias]
        self.critic = StackedTwinQ(policy.critic)
        self.target = StackedTwinQ(policy.critic_target)
        layers, activation = _mlp_layers(model.discriminator.net)  # type: ignore[misc]
        self.discriminator = DenseMlp(layers, activation, activate_last=False)
        self.actor_adam = DirectFusedAdam([(actor.optimizer, self.actor_params)])
        # q_phi's and the critics' steps fall at the same point (after one backward): one call.
        self.critic_adam = DirectFusedAdam(
            [
                (model.discriminator_optimizer, self.discriminator.parameters),
                (policy.critic.optimizer, self.critic.parameters_in_order()),
            ]
        )

    def _prepare(self) -> None:
        for stacked in (self.critic, self.target):
            if not stacked.is_bound():
                stacked.bind()
        self.actor_adam.prepare()
        self.critic_adam.prepare()

    def _indices(self, gradient_steps: int, batch_size: int) -> torch.Tensor:
        """Flat buffer rows ``(gradient_steps * batch_size,)`` of the batches, drawn from numpy's
        global generator as ``ReplayBuffer.sample`` draws them, one step after another (batch
        indices, then env indices; drawing the index of a single env consumes nothing)."""
        buffer = self.model.replay_buffer
        upper = buffer.buffer_size if buffer.full else buffer.pos
        n_envs = buffer.n_envs
        if n_envs == 1:
            rows = np.random.randint(0, upper, size=gradient_steps * batch_size)  # noqa: NPY002
        else:
            rows = np.empty((gradient_steps, batch_size), dtype=np.int64)
            for g in range(gradient_steps):
                batch = np.random.randint(0, upper, size=batch_size)  # noqa: NPY002
                env = np.random.randint(0, high=n_envs, size=(batch_size,))  # noqa: NPY002
                rows[g] = batch * n_envs + env
        return torch.from_numpy(np.ascontiguousarray(rows, dtype=np.int64).reshape(-1))

    # ------------------------------------------------------------------------ the actor
    def _actor(
        self, obs: torch.Tensor, eps: torch.Tensor, saved: Saved | None = None
    ) -> tuple[torch.Tensor, ...]:
        """(tanh(u), log pi(tanh(u) | obs) without its constant, then what the backward needs)
        for u = mu + sigma eps (SB3's squashed Gaussian).

        The Gaussian's log-density at u is -eps^2 / 2 - log sigma - log sqrt(2 pi) per entry;
        SB3 evaluates it as -((u - mu)^2) / (2 sigma^2) - log sigma - ..., the same number up to
        rounding, whose gradients with respect to mu and log sigma through u and through mu,
        sigma cancel: only -log sigma's remains, which is what the backward uses.
        """
        h = self.actor_trunk.forward(obs, saved)
        mu, log_std_head = self.actor_heads
        mean = F.linear(h, mu.weight, mu.bias)
        raw_log_std = F.linear(h, log_std_head.weight, log_std_head.bias)
        log_std = torch.clamp(raw_log_std, LOG_STD_MIN, LOG_STD_MAX)
        noise = eps * log_std.exp()
        action = torch.tanh(mean + noise)
        one_minus_a2 = 1 - action * action
        squash_base = one_minus_a2 + SQUASH_EPSILON
        log_prob = -(log_std.sum(1) + torch.log(squash_base).sum(1))
        return action, log_prob, h, raw_log_std, log_std, noise, one_minus_a2, squash_base

    # ------------------------------------------------------------------------ run
    @torch.no_grad()
    def run(self, gradient_steps: int, batch_size: int) -> dict[str, Any]:
        """``gradient_steps`` fused steps on batches of ``batch_size``.

        Returns the per-step ``critic_loss``, ``actor_loss`` (lists of floats) and
        ``discriminator`` (a list of (loss, accuracy) tuples), as SB3's ``train`` and
        :meth:`agents.diayn.DIAYN.discriminator_step` compute them.
        """
        self._prepare()
        model = self.model
        buffer = model.replay_buffer
        obs_dim, n_skills = model.obs_dim, model.n_skills
        alpha = float(model.ent_coef_tensor)
        gamma, tau, log_p_z = float(model.gamma), float(model.tau), float(model._log_p_z)
        train_on_state = model.discriminator_input == "state"
        action_dim = buffer.actions.shape[-1]
        width = obs_dim + n_skills
        n = batch_size

        def gather(array: np.ndarray, rows: torch.Tensor) -> torch.Tensor:
            flat = torch.from_numpy(array.reshape(array.shape[0] * array.shape[1], -1))
            return flat.index_select(0, rows).to(torch.float32)

        rows = self._indices(gradient_steps, batch_size)
        obs_actions = torch.cat(
            [gather(buffer.observations, rows), gather(buffer.actions, rows)], dim=1
        )
        next_all = gather(buffer.next_observations, rows)
        dones = gather(buffer.dones, rows)[:, 0] * (1 - gather(buffer.timeouts, rows)[:, 0])
        discount_all = (1 - dones) * gamma
        skills_all = next_all[:, obs_dim:].argmax(dim=1)
        # q_phi's labels: the skill of the state it is trained on (s and s' share it).
        labels_all = obs_actions[:, obs_dim:width].argmax(dim=1) if train_on_state else skills_all
        one_hot_all = F.one_hot(labels_all, n_skills).to(torch.float32)
        nll_grad = one_hot_all * (-1.0 / n)  # d(mean -log q_label) / d log q

        # (critic loss * 2 n, actor loss, discriminator loss, accuracy) of each step
        losses = torch.empty(gradient_steps, 4)
        eps = torch.empty(2, n, action_dim)
        inputs_pi = torch.empty(n, width + action_dim)
        inputs_next = torch.empty(n, width + action_dim)
        action_rows = slice(width, width + action_dim)
        for g in range(gradient_steps):
            part = slice(g * n, (g + 1) * n)
            current_inputs = obs_actions[part]
            obs, next_obs = current_inputs[:, :width], next_all[part]
            skills, labels, one_hot = skills_all[part], labels_all[part], one_hot_all[part]

            # The discriminator: the pseudo-reward from q_phi before its step (DIAYN.relabel),
            # and q_phi's cross-entropy gradient (softmax - one_hot) / n, by autograd's kernel.
            disc_saved: Saved = []
            if train_on_state:
                log_q_next = torch.log_softmax(self.discriminator.forward(next_obs[:, :obs_dim]), 1)
                logits = self.discriminator.forward(obs[:, :obs_dim], disc_saved)
                log_q = torch.log_softmax(logits, 1)
            else:
                logits = self.discriminator.forward(next_obs[:, :obs_dim], disc_saved)
                log_q = log_q_next = torch.log_softmax(logits, 1)
            reward = log_q_next.gather(1, skills[:, None])[:, 0] - log_p_z
            disc_grad = torch._log_softmax_backward_data(nll_grad[part], log_q, 1, torch.float32)
            losses[g, 2] = torch.dot(log_q.reshape(-1), one_hot.reshape(-1))
            losses[g, 3] = (logits.argmax(1) == labels).sum()  # divided by n below

            # SAC: the actor at s (kept for its gradient) and at s', SB3's order of draws.
            eps[0].normal_()
            eps[1].normal_()
            actor_saved: Saved = []
            action_pi, log_prob, *pi = self._actor(obs, eps[0], actor_saved)
            next_action, next_log_prob, *_ = self._actor(next_obs, eps[1])
            gaussian_constant = (eps * eps).sum(2) * -0.5 - action_dim * LOG_SQRT_2PI
            log_prob += gaussian_constant[0]
            next_log_prob += gaussian_constant[1]
            inputs_next[:, :width] = next_obs
            inputs_next[:, width:] = next_action
            next_q = self.target.forward(inputs_next.T)
            soft_next = torch.minimum(next_q[0], next_q[1]) - alpha * next_log_prob
            target_q = reward + discount_all[part] * soft_next

            # The critics: 0.5 (mse(Q1, y) + mse(Q2, y)), gradient (Q_k - y) / n.
            critic_saved: Saved = []
            td = self.critic.forward(current_inputs.T, critic_saved) - target_q
            losses[g, 0] = torch.dot(td.reshape(-1), td.reshape(-1))
            critic_grads, _ = self.critic.backward(critic_saved, td * (1.0 / n))
            disc_grads, _ = self.discriminator.backward(disc_saved, disc_grad)
            self.critic_adam.step([*disc_grads, *self.critic.split_gradients(critic_grads)])

            # The actor: mean(alpha log pi - min_k Q_k(s, a_pi)) against the updated critics.
            inputs_pi[:, :width] = obs
            inputs_pi[:, width:] = action_pi
            q_saved: Saved = []
            q_pi = self.critic.forward(inputs_pi.T, q_saved)
            first_is_min = q_pi[0] <= q_pi[1]  # SB3's min over the critics picks the first
            min_q = torch.where(first_is_min, q_pi[0], q_pi[1])
            losses[g, 1] = (alpha * log_prob - min_q).mean()
            grad_q = torch.stack([first_is_min, ~first_is_min]).to(torch.float32) * (-1.0 / n)
            _, grad_action = self.critic.backward(q_saved, grad_q, False, action_rows)
            grads = self._actor_gradients(actor_saved, action_pi, pi, grad_action.T, alpha, n)
            self.actor_adam.step(grads)

            torch._foreach_mul_(self.target.tensors, 1 - tau)
            torch._foreach_add_(self.target.tensors, self.critic.tensors, alpha=tau)
        values = losses.tolist()
        return {
            "critic_loss": [v[0] * (0.5 / n) for v in values],
            "actor_loss": [v[1] for v in values],
            # the accuracy as SB3's float32 mean of the hits computes it
            "discriminator": [(-v[2] / n, float(np.float32(v[3]) / np.float32(n))) for v in values],
        }

    def _actor_gradients(
        self,
        saved: Saved,
        action: torch.Tensor,
        pi: Sequence[torch.Tensor],
        grad_action: torch.Tensor,
        alpha: float,
        n: int,
    ) -> list[torch.Tensor]:
        """Gradients of the actor loss mean(alpha log pi(a|s) - min_k Q_k(s, a)) with respect to
        :attr:`actor_params`, given its gradient ``grad_action`` ``(n, action_dim)`` through the
        critics (the part of -min Q).

        With log pi = const - sum log sigma - sum log(1 - a^2 + epsilon), a = tanh(u),
        u = mu + sigma eps: dL/da = grad_action + (alpha / n) 2 a / (1 - a^2 + epsilon),
        dL/du = dL/da (1 - a^2), dL/dmu = dL/du, dL/dlog sigma = dL/du sigma eps - alpha / n
        (zero where SB3's clamp of log sigma is active).
        """
        h, raw_log_std, log_std, noise, one_minus_a2, squash_base = pi
        grad_a = torch.addcdiv(grad_action, action, squash_base, value=2 * alpha / n)
        grad_mean = grad_a * one_minus_a2
        grad_log_std = torch.where(raw_log_std == log_std, grad_mean * noise - alpha / n, 0.0)
        mu, log_std_head = self.actor_heads
        grad_h = torch.addmm(torch.mm(grad_mean, mu.weight), grad_log_std, log_std_head.weight)
        trunk, _ = self.actor_trunk.backward(saved, grad_h)
        heads = [torch.mm(grad_mean.T, h), grad_mean.sum(0), torch.mm(grad_log_std.T, h)]
        return [*trunk, *heads, grad_log_std.sum(0)]
