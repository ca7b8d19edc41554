"""DIAYN's gradient step fused: discriminator, twin critics and actor in one pass per batch.

:class:`agents.diayn.DIAYN` trains through SB3's ``SAC.train`` with a replay-buffer hook that
relabels rewards and steps the discriminator (paper II-B). For networks of 2 x 64 units most of
that step's time is spent around the arithmetic, not in it: module calls, distribution objects,
autograd's graph, ``Optimizer.step``'s bookkeeping, fresh tensors for every sample.
:class:`FusedDiaynStep` computes the same losses and the same parameter updates with far fewer
operations:

* the batch indices of all gradient steps of a call are drawn at its start, from the generator
  and in the order SB3's ``ReplayBuffer.sample`` draws them, and the rows are gathered straight
  from the buffer's arrays, once per call;
* the discriminator's forward on s' gives both the pseudo-reward and its own loss (when it is
  trained on s', as in the paper);
* the actor runs once on s and s' together, and so does the discriminator when it is trained on
  s and rewards from s' (the authors' code); the actor's mu and log sigma heads are one matrix;
* the two critics (and the two target critics) run as one stacked network
  (:class:`StackedTwinQ`): one matrix product for both first layers, one batched product per
  further layer;
* every network's parameters live in one flat buffer (:class:`FlatParameters`), so the Polyak
  update of all target tensors is one operation, and gradients are written into place;
* every gradient is written out by hand (the chain rule of these MLPs, the squashed Gaussian's
  log-density and the losses), so no autograd graph is built (the steps run in
  ``torch.inference_mode``, activations in place), and the actor's loss reaches the critics'
  inputs only (SB3 also computes the critics' weight gradients of it, which its next
  ``zero_grad`` discards);
* Adam's steps are direct calls of torch's fused kernel on the optimisers' own states
  (:class:`DirectFusedAdam`), one for the discriminator and the critics, one for the actor,
  without ``Optimizer.step``'s per-call grouping and bookkeeping.

Nothing about what is learned changes: SB3's modules, optimisers and their states stay the
source of truth (the flat buffers are the storage their parameters and states are views of), so
checkpoints, saved models and skill sets hold the same entries, and the random numbers are drawn
from the same generators in the same order, so a seeded run gives SB3's run to float rounding
(tests/agents/test_fused_sac.py checks it against ``SAC.train``).

Classes
-------
Activation
    A hidden activation (leaky ReLU or ReLU) with its derivative.
FlatParameters
    Parameters re-pointed into one flat buffer, with a gradient buffer of the same layout.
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

import itertools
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
    "FlatParameters",
    "FusedDiaynStep",
    "StackedTwinQ",
    "fused_step_unsupported",
    "mlp_layers",
]

SQUASH_EPSILON = 1e-6
"""SB3's ``SquashedDiagGaussianDistribution.epsilon`` in log(1 - tanh(u)^2 + epsilon)."""
LOG_SQRT_2PI = math.log(math.sqrt(2 * math.pi))
"""The constant of the normal log-density, as ``torch.distributions.Normal.log_prob`` has it."""

Saved = list[tuple[torch.Tensor, torch.Tensor]]
"""What a forward keeps for its backward: each layer's input and output (after its activation,
which has the pre-activation's sign)."""


# ------------------------------------------------------------------------------ activations
class Activation:
    """A hidden activation and its derivative, as torch's autograd computes it.

    Parameters
    ----------
    slope
        Negative slope (>= 0) of a leaky ReLU; None for ReLU.
    """

    def __init__(self, slope: float | None) -> None:
        self.slope = slope

    @classmethod
    def of(cls, module: torch.nn.Module) -> Activation | None:
        """The activation of a ``LeakyReLU`` or ``ReLU`` module, or None for another module."""
        if isinstance(module, torch.nn.LeakyReLU) and module.negative_slope >= 0:
            return cls(float(module.negative_slope))
        if isinstance(module, torch.nn.ReLU):
            return cls(None)
        return None

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Activation) and other.slope == self.slope

    def __hash__(self) -> int:
        return hash(self.slope)

    def forward_(self, z: torch.Tensor) -> torch.Tensor:
        """The activation of ``z``, in place (``z`` is a fresh pre-activation)."""
        return F.relu_(z) if self.slope is None else F.leaky_relu_(z, self.slope)

    def backward(self, grad: torch.Tensor, out: torch.Tensor) -> torch.Tensor:
        """The gradient with respect to the pre-activation, from the activation's output ``out``
        (it has the pre-activation's sign), with autograd's kernels for in-place activations."""
        if self.slope is None:
            return torch.ops.aten.threshold_backward(grad, out, 0.0)
        return torch.ops.aten.leaky_relu_backward(grad, out, self.slope, True)


def mlp_layers(
    net: torch.nn.Module, activate_last: bool = False
) -> tuple[list[torch.nn.Linear], Activation] | None:
    """(Linear layers, hidden activation) of a ``[Linear, act, ..., Linear]`` stack (with
    ``activate_last``: ``[Linear, act, ..., Linear, act]``) of biased layers and one kind of
    activation, or None for any other layout."""
    if not isinstance(net, torch.nn.Sequential):
        return None
    modules = list(net)
    linears, acts = modules[0::2], [Activation.of(m) for m in modules[1::2]]
    if not linears or not acts or len(modules) != 2 * len(linears) - (not activate_last):
        return None
    if any(a is None or a != acts[0] for a in acts):
        return None
    if not all(isinstance(m, torch.nn.Linear) and m.bias is not None for m in linears):
        return None
    return linears, acts[0]  # type: ignore[return-value]


# ---------------------------------------------------------------------- flat parameters
class FlatParameters:
    """Parameters whose data are consecutive blocks of one flat buffer, with a gradient buffer of
    the same layout.

    Each block is one parameter, or a stack of equally shaped parameters (the two critics' layer
    j): its view has the shape ``(k, *shape)`` for a stack of k, the parameter's own for one.
    Every parameter's ``data`` becomes its place in the buffer, so the modules, state dicts and
    optimisers that hold the parameters see the same numbers; the buffer lets one kernel call
    update them all (Polyak averaging, Adam).

    Parameters
    ----------
    blocks
        Lists of parameters, one list per block, in buffer order.
    """

    def __init__(self, blocks: Sequence[Sequence[torch.nn.Parameter]]) -> None:
        self.blocks = [list(block) for block in blocks]
        for block in self.blocks:
            if any(p.shape != block[0].shape or p.dtype != torch.float32 for p in block):
                raise ValueError("FlatParameters needs float32 blocks of equal shapes")
        self.shapes = [
            block[0].shape if len(block) == 1 else torch.Size((len(block), *block[0].shape))
            for block in self.blocks
        ]
        self.offsets = np.cumsum([0, *(shape.numel() for shape in self.shapes)]).tolist()
        self.numel = int(self.offsets[-1])
        self.params = [p for block in self.blocks for p in block]
        """Every parameter, in buffer order."""
        self.bind()

    def views(self, flat: torch.Tensor) -> list[torch.Tensor]:
        """The blocks of a buffer of this layout (views)."""
        return [
            flat[start:end].view(shape)
            for start, end, shape in zip(self.offsets, self.offsets[1:], self.shapes, strict=False)
        ]

    def span(self, flat: torch.Tensor, first: int, last: int, shape: Sequence[int]) -> torch.Tensor:
        """A view of blocks ``first..last`` of ``flat`` as one tensor of ``shape``."""
        return flat[self.offsets[first] : self.offsets[last + 1]].view(shape)

    def param_views(self, flat: torch.Tensor) -> list[torch.Tensor]:
        """Each parameter's place in a buffer of this layout, in :attr:`params` order."""
        out = []
        for block, view in zip(self.blocks, self.views(flat), strict=True):
            out += [view] if len(block) == 1 else list(view.unbind(0))
        return out

    @torch.no_grad()
    def bind(self) -> None:
        """Copy the parameters into a fresh buffer and make their data views of it."""
        flat = torch.zeros(self.numel)
        views = self.param_views(flat)
        for param, view in zip(self.params, views, strict=True):
            view.copy_(param.detach())
            param.data = view
        self.flat = flat
        self.tensors = self.views(flat)
        self.grad_flat = torch.zeros(self.numel)
        self.grads = self.views(self.grad_flat)
        self._places = [(p, p.data_ptr(), p.shape) for p in self.params]

    def is_bound(self) -> bool:
        """Whether every parameter still is its view of the buffer (replacing a parameter's
        ``data``, not its values, breaks the link)."""
        return all(p.data_ptr() == ptr and p.shape == shape for p, ptr, shape in self._places)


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
    def blocks(self) -> list[list[torch.nn.Parameter]]:
        """``[[W_0], [b_0], [W_1], [b_1], ...]``: the order of :meth:`backward`'s gradients."""
        return [[p] for lin in self.linears for p in (lin.weight, lin.bias)]

    def _activated(self, i: int) -> bool:
        return i < len(self.linears) - 1 or self.activate_last

    def forward(self, x: torch.Tensor, saved: Saved | None = None) -> torch.Tensor:
        """The output for inputs ``(n, in)``; with ``saved``, what the backward needs (each
        layer's input and output)."""
        h = x
        for i, lin in enumerate(self.linears):
            z = F.linear(h, lin.weight, lin.bias)
            out = self.activation.forward_(z) if self._activated(i) else z
            if saved is not None:
                saved.append((h, out))
            h = out
        return h

    def backward(
        self, saved: Saved, grad: torch.Tensor, out: Sequence[torch.Tensor], rows: int | None = None
    ) -> None:
        """Write the gradients ``[dW_0, db_0, ...]`` of the scalar whose gradient with respect to
        the output is ``grad`` into ``out``; ``rows``: only the first ``rows`` samples of the
        forward's took part (the rest of a batched forward did not)."""
        for i in range(len(self.linears) - 1, -1, -1):
            h, out_i = saved[i]
            if rows is not None:
                h, out_i = h[:rows], out_i[:rows]
            if self._activated(i):
                grad = self.activation.backward(grad, out_i)
            torch.mm(grad.T, h, out=out[2 * i])
            torch.sum(grad, 0, out=out[2 * i + 1])
            if i > 0:
                grad = torch.mm(grad, self.linears[i].weight)


# --------------------------------------------------------------------------- stacked critics
class StackedTwinQ:
    """The two Q networks of an SB3 ``ContinuousCritic`` as one stacked network.

    Layer j's weights of both networks are one block ``(2, out_j, in_j)`` of a
    :class:`FlatParameters` buffer (and the biases one block ``(2, out_j)``), so SB3's modules,
    state dicts and optimisers keep working on the same numbers. Activations are kept
    feature-major ``(2, units, batch)``: the first layers of both networks are one matrix
    product, every further layer one batched product, and every weight gradient comes out in
    the parameters' own layout.

    Parameters
    ----------
    critic
        An SB3 ``ContinuousCritic`` with two ``[Linear, act, ..., Linear]`` Q networks of equal
        shapes and one output each.
    """

    def __init__(self, critic: torch.nn.Module) -> None:
        nets = [mlp_layers(q) for q in critic.q_networks]
        if len(nets) != 2 or any(n is None for n in nets):
            raise ValueError("StackedTwinQ needs two [Linear, act, ..., Linear] Q networks")
        (first, activation), (second, other) = nets  # type: ignore[misc]
        if [lin.weight.shape for lin in first] != [lin.weight.shape for lin in second]:
            raise ValueError("StackedTwinQ needs two Q networks of the same shapes")
        if activation != other or len(first) < 2 or first[-1].out_features != 1:
            raise ValueError("StackedTwinQ needs two Q networks of one activation and one output")
        self.activation = activation
        self.n_layers = len(first)
        self.flat = FlatParameters(
            [[getattr(a, name), getattr(b, name)] for a, b in zip(first, second, strict=True)
             for name in ("weight", "bias")]
        )  # fmt: skip

    def forward(self, inputs_t: torch.Tensor, saved: Saved | None = None) -> torch.Tensor:
        """Q values ``(2, batch)`` of both networks for feature-major inputs ``(in, batch)``;
        with ``saved``, what :meth:`backward` needs."""
        tensors = self.flat.tensors
        weight, bias = tensors[0], tensors[1]
        z = torch.addmm(bias.view(-1, 1), weight.view(-1, weight.shape[2]), inputs_t)
        out = self.activation.forward_(z)
        if saved is not None:
            saved.append((inputs_t, out))
        h = out.view(2, weight.shape[1], -1)
        last = self.n_layers - 1
        for j in range(1, last + 1):
            weight, bias = tensors[2 * j], tensors[2 * j + 1]
            z = torch.baddbmm(bias.unsqueeze(2), weight, h)
            out = self.activation.forward_(z) if j < last else z
            if saved is not None:
                saved.append((h, out))
            h = out
        return h.view(2, -1)

    def backward(
        self,
        saved: Saved,
        grad_q: torch.Tensor,
        weight_grads: bool = True,
        input_rows: slice | None = None,
    ) -> torch.Tensor | None:
        """With ``weight_grads``, write the stacked gradients of the scalar whose gradient with
        respect to the Q values ``(2, batch)`` is ``grad_q`` into :attr:`flat`'s gradient
        buffer; return its gradient ``(rows, batch)`` with respect to the inputs'
        ``input_rows`` (or None)."""
        tensors, out = self.flat.tensors, self.flat.grads
        grad = grad_q.reshape(2, 1, -1)
        last = self.n_layers - 1
        for j in range(last, 0, -1):
            h, out_j = saved[j]
            if j < last:
                grad = self.activation.backward(grad, out_j)
            if weight_grads:
                torch.bmm(grad, h.transpose(1, 2), out=out[2 * j])
                torch.sum(grad, 2, out=out[2 * j + 1])
            grad = torch.bmm(tensors[2 * j].transpose(1, 2), grad)
        inputs_t, out_0 = saved[0]
        grad = self.activation.backward(grad.view(out_0.shape), out_0)
        weight = tensors[0]
        if weight_grads:
            torch.mm(grad, inputs_t.T, out=out[0].view(-1, weight.shape[2]))
            torch.sum(grad, 1, out=out[1].view(-1))
        if input_rows is None:
            return None
        return torch.mm(weight.reshape(-1, weight.shape[2])[:, input_rows].T, grad)


# ----------------------------------------------------------------------------------- Adam
class DirectFusedAdam:
    """``torch.optim.Adam(fused=True)`` steps of :class:`FlatParameters` as direct calls of
    ``torch._fused_adam_``.

    ``Optimizer.step`` regroups the parameters, gradients and states by device and type and
    increments each parameter's step count on every call. Here each optimiser's state tensors
    (``exp_avg``, ``exp_avg_sq``, ``step``) are made views of flat buffers (:meth:`prepare`
    moves states there, also after a load replaced them), so all step counts are incremented by
    one operation and the lists for the kernel are built once. The state stays the optimiser's
    own (its ``state_dict`` is unchanged), it is initialised as ``Adam`` initialises it, and the
    kernel gets the per-parameter lists and arguments ``Adam.step`` gives it: the parameters and
    states are bitwise those of ``optimizer.step()``. Optimisers of the same settings are
    stepped by one call.

    Parameters
    ----------
    parts
        ``(optimizer, flat)`` pairs: a ``torch.optim.Adam`` with ``fused=True`` and one
        parameter group (:meth:`unsupported`) whose parameters are exactly ``flat.params``.
    """

    def __init__(self, parts: Sequence[tuple[torch.optim.Optimizer, FlatParameters]]) -> None:
        for optimizer, flat in parts:
            reason = self.unsupported(optimizer)
            if reason is not None:
                raise ValueError(f"DirectFusedAdam cannot step {reason}")
            group = optimizer.param_groups[0]["params"]
            if len(group) != len(flat.params) or {id(p) for p in group} != {
                id(p) for p in flat.params
            }:
                raise ValueError("DirectFusedAdam: the optimiser must hold exactly flat.params")
        self.parts = list(parts)
        self.moments = [(torch.zeros(flat.numel), torch.zeros(flat.numel)) for _, flat in parts]
        sizes = [len(flat.params) for _, flat in parts]
        self.steps = torch.zeros(sum(sizes), dtype=_get_scalar_dtype(is_fused=True))
        """Every parameter's step count (its state's ``step`` is its 0-dim view)."""
        starts = np.cumsum([0, *sizes]).tolist()
        self._step_slices = [slice(a, b) for a, b in itertools.pairwise(starts)]
        self._lists: list[tuple[Any, ...]] = []
        self._bound: tuple[list[Any], list[Any]] | None = None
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
        """Move every state into the flat buffers (initialising empty ones as Adam does) and
        (re)read the settings; ``ValueError`` if an optimiser's parameters are at different
        steps (Adam counts each parameter's updates; these are updated together)."""
        if self._unchanged():
            return  # nothing was replaced since the last call
        calls: list[tuple[list[int], dict[str, Any]]] = []
        for i, (optimizer, flat) in enumerate(self.parts):
            exp_avg, exp_avg_sq = self.moments[i]
            steps = self.steps[self._step_slices[i]]
            places = zip(
                flat.params,
                flat.param_views(exp_avg),
                flat.param_views(exp_avg_sq),
                steps.unbind(0),
                strict=True,
            )
            for p, avg, avg_sq, step in places:
                state = optimizer.state[p]
                if len(state) == 0:
                    avg.zero_()
                    avg_sq.zero_()
                    step.zero_()
                elif state["step"].data_ptr() != step.data_ptr() or any(
                    state[key].data_ptr() != mine.data_ptr()
                    for key, mine in (("exp_avg", avg), ("exp_avg_sq", avg_sq))
                ):
                    avg.copy_(state["exp_avg"])
                    avg_sq.copy_(state["exp_avg_sq"])
                    step.copy_(state["step"])
                state["step"], state["exp_avg"], state["exp_avg_sq"] = step, avg, avg_sq
            if not bool((steps == steps[0]).all()):
                raise ValueError(
                    f"the parameters of one {type(optimizer).__name__} are at different steps "
                    f"{sorted(set(steps.tolist()))}"
                )
            group = optimizer.param_groups[0]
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
            if calls and calls[-1][1] == kwargs:  # the same settings: one kernel call
                calls[-1][0].append(i)
            else:
                calls.append(([i], kwargs))
        # Per-parameter lists, as Adam.step passes them: the kernel's rounding depends on how a
        # tensor's elements split into vector lanes, so flat buffers would round differently.
        self._lists = []
        for members, kwargs in calls:
            lists: list[list[torch.Tensor]] = [[], [], [], [], []]
            for i in members:
                flat = self.parts[i][1]
                lists[0] += flat.params
                lists[1] += flat.param_views(flat.grad_flat)
                lists[2] += flat.param_views(self.moments[i][0])
                lists[3] += flat.param_views(self.moments[i][1])
                lists[4] += list(self.steps[self._step_slices[i]].unbind(0))
            self._lists.append((*lists, kwargs))
        self._bound = self._signature()

    def _signature(self) -> tuple[list[Any], list[Any]]:
        """What :meth:`prepare` depends on: the settings, and the buffers and state tensors
        themselves (a load replaces them; the objects are held, so they cannot be mistaken for
        new ones)."""
        settings: list[Any] = []
        objects: list[Any] = []
        for optimizer, flat in self.parts:
            group = optimizer.param_groups[0]
            settings += [group["lr"], group["betas"], group["eps"], group["weight_decay"]]
            objects += [flat.flat, flat.grad_flat]
            for p in flat.params:
                state = optimizer.state.get(p, {})
                objects += [state.get(key) for key in ("step", "exp_avg", "exp_avg_sq")]
        return settings, objects

    def _unchanged(self) -> bool:
        if not self._bound:
            return False
        settings, objects = self._signature()
        return settings == self._bound[0] and all(
            a is b for a, b in zip(objects, self._bound[1], strict=True)
        )

    @torch.no_grad()
    def step(self) -> None:
        """One Adam step of every optimiser with the gradients in the buffers' ``grad_flat``."""
        self.steps.add_(1)
        for params, grads, exp_avgs, exp_avg_sqs, steps, kwargs in self._lists:
            torch._fused_adam_(params, grads, exp_avgs, exp_avg_sqs, [], steps, **kwargs)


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
    if any(mlp_layers(net) is None for net in nets):
        return "a critic or discriminator that is not a [Linear, activation, ..., Linear] stack"
    if mlp_layers(actor.latent_pi, activate_last=True) is None or not all(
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

    The actor runs once on s and s' together (2 n rows; the gradient flows from the first n),
    and so does the discriminator when it is trained on s and rewards on s'. Its mu and
    log sigma heads are one block of its flat buffer (one matrix product for both).

    Build it once per model; :meth:`run` re-reads everything that a load may have replaced
    (optimiser states, learning rates, the parameters' link to the flat buffers).
    """

    def __init__(self, model: Any) -> None:
        reason = fused_step_unsupported(model)
        if reason is not None:
            raise ValueError(f"the fused DIAYN step does not support {reason}")
        self.model = model
        policy = model.policy
        actor = policy.actor
        trunk, activation = mlp_layers(actor.latent_pi, activate_last=True)  # type: ignore[misc]
        self.actor_trunk = DenseMlp(trunk, activation, activate_last=True)
        heads = [[actor.mu.weight], [actor.log_std.weight], [actor.mu.bias], [actor.log_std.bias]]
        self.actor = FlatParameters([*self.actor_trunk.blocks, *heads])
        self.action_dim = int(actor.mu.out_features)
        self.critic = StackedTwinQ(policy.critic)
        self.target = StackedTwinQ(policy.critic_target)
        layers, activation = mlp_layers(model.discriminator.net)  # type: ignore[misc]
        self.discriminator = DenseMlp(layers, activation, activate_last=False)
        self.disc = FlatParameters(self.discriminator.blocks)
        self.actor_adam = DirectFusedAdam([(actor.optimizer, self.actor)])
        # q_phi's and the critics' steps fall at the same point (after one backward): one call.
        self.critic_adam = DirectFusedAdam(
            [
                (model.discriminator_optimizer, self.disc),
                (policy.critic.optimizer, self.critic.flat),
            ]
        )

    def _prepare(self) -> None:
        for flat in (self.actor, self.disc, self.critic.flat, self.target.flat):
            if not flat.is_bound():
                flat.bind()
        self.actor_adam.prepare()
        self.critic_adam.prepare()
        # the heads as one (2 action_dim, hidden) matrix and its bias, in the buffers
        n_trunk = len(self.actor_trunk.blocks)
        hidden = self.actor_trunk.linears[-1].out_features
        two_a = 2 * self.action_dim
        self.head = (
            self.actor.span(self.actor.flat, n_trunk, n_trunk + 1, (two_a, hidden)),
            self.actor.span(self.actor.flat, n_trunk + 2, n_trunk + 3, (two_a,)),
        )
        self.head_grad = (
            self.actor.span(self.actor.grad_flat, n_trunk, n_trunk + 1, (two_a, hidden)),
            self.actor.span(self.actor.grad_flat, n_trunk + 2, n_trunk + 3, (two_a,)),
        )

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
        self, obs: torch.Tensor, eps: torch.Tensor, saved: Saved, constants: _Constants
    ) -> tuple[torch.Tensor, ...]:
        """(tanh(u), log pi(tanh(u) | obs), then what the backward needs) for u = mu + sigma eps
        (SB3's squashed Gaussian), ``eps`` standard normal of the shape of mu.

        The Gaussian's log-density at u is -eps^2 / 2 - log sigma - log sqrt(2 pi) per entry;
        SB3 evaluates it as -((u - mu)^2) / (2 sigma^2) - log sigma - ..., the same number up to
        rounding, whose gradients with respect to mu and log sigma through u and through mu,
        sigma cancel: only -log sigma's remains, which is what the backward uses.
        """
        a = self.action_dim
        h = self.actor_trunk.forward(obs, saved)
        heads = F.linear(h, *self.head)
        mean, raw_log_std = heads[:, :a], heads[:, a:]
        log_std = torch.clamp(raw_log_std, LOG_STD_MIN, LOG_STD_MAX)
        noise = eps * log_std.exp()
        action = torch.tanh(mean + noise)
        one_minus_a2 = torch.sub(constants.one, action * action)
        squash_base = one_minus_a2 + constants.squash_epsilon
        # -(log sigma + eps^2 / 2 + log(1 - a^2 + epsilon)) summed, minus the constant
        log_prob = torch.addcmul(log_std, eps, eps, value=0.5).add_(torch.log(squash_base))
        log_prob = torch.sum(log_prob, 1).neg_().sub_(constants.log_density_constant)
        return action, log_prob, h, raw_log_std, log_std, noise, one_minus_a2, squash_base

    def _actor_backward(
        self,
        saved: Saved,
        pi: Sequence[torch.Tensor],
        grad_action: torch.Tensor,
        grad_heads: torch.Tensor,
        constants: _Constants,
    ) -> None:
        """Write the gradients of the actor loss mean(alpha log pi(a|s) - min_k Q_k(s, a)) into
        the actor's gradient buffer, given its gradient ``grad_action`` ``(n, action_dim)``
        through the critics (the part of -min Q); ``pi`` is :meth:`_actor`'s output for the
        n samples that take part, ``grad_heads`` room for the heads' gradient ``(n, 2 a)``.

        With log pi = const - sum log sigma - sum log(1 - a^2 + epsilon), a = tanh(u),
        u = mu + sigma eps: dL/da = grad_action + (alpha / n) 2 a / (1 - a^2 + epsilon),
        dL/du = dL/da (1 - a^2), dL/dmu = dL/du, dL/dlog sigma = dL/du sigma eps - alpha / n
        (zero where SB3's clamp of log sigma is active).
        """
        action, h, raw_log_std, log_std, noise, one_minus_a2, squash_base = pi
        a = self.action_dim
        grad_a = torch.addcdiv(grad_action, action, squash_base, value=constants.two_alpha_over_n)
        grad_mean = torch.mul(grad_a, one_minus_a2, out=grad_heads[:, :a])
        grad_log_std = torch.addcmul(constants.neg_alpha_over_n, grad_mean, noise)
        torch.mul(grad_log_std, raw_log_std == log_std, out=grad_heads[:, a:])
        weight_grad, bias_grad = self.head_grad
        torch.mm(grad_heads.T, h, out=weight_grad)
        torch.sum(grad_heads, 0, out=bias_grad)
        grad_h = torch.mm(grad_heads, self.head[0])
        self.actor_trunk.backward(saved, grad_h, self.actor.grads, rows=len(grad_heads))

    # ------------------------------------------------------------------------ run
    def run(self, gradient_steps: int, batch_size: int) -> dict[str, Any]:
        """``gradient_steps`` fused steps on batches of ``batch_size``.

        Returns the per-step ``critic_loss``, ``actor_loss`` (lists of floats) and
        ``discriminator`` (a list of (loss, accuracy) tuples), as SB3's ``train`` and
        :meth:`agents.diayn.DIAYN.discriminator_step` compute them. The steps run in
        ``torch.inference_mode`` (no gradient is ever recorded: they are written out), the
        set-up that re-points parameters and states before it.
        """
        self._prepare()
        with torch.inference_mode():
            return self._run(gradient_steps, batch_size)

    def _run(self, gradient_steps: int, batch_size: int) -> dict[str, Any]:
        model = self.model
        buffer = model.replay_buffer
        obs_dim, n_skills = model.obs_dim, model.n_skills
        alpha = float(model.ent_coef_tensor)
        gamma, tau = float(model.gamma), float(model.tau)
        train_on_state = model.discriminator_input == "state"
        a = self.action_dim
        width = obs_dim + n_skills
        n, steps = batch_size, gradient_steps

        def gather(array: np.ndarray, rows: torch.Tensor) -> torch.Tensor:
            flat = torch.from_numpy(array.reshape(array.shape[0] * array.shape[1], -1))
            return flat.index_select(0, rows).to(torch.float32)

        def per_step(t: torch.Tensor) -> tuple[torch.Tensor, ...]:
            return t.view(steps, n, *t.shape[1:]).unbind(0)

        # Every batch of the call, gathered at once, and each step's views of it.
        rows = self._indices(steps, n)
        obs_all = gather(buffer.observations, rows)
        next_all = gather(buffer.next_observations, rows)
        critic_inputs = torch.cat([obs_all, gather(buffer.actions, rows)], dim=1)
        pi_inputs = critic_inputs.clone()  # the actions are replaced by the actor's, per step
        next_inputs = torch.cat([next_all, torch.empty(steps * n, a)], dim=1)
        actor_inputs = torch.cat([obs_all.view(steps, n, width), next_all.view(steps, n, width)], 1)
        dones = gather(buffer.dones, rows)[:, 0] * (1 - gather(buffer.timeouts, rows)[:, 0])
        skills_all = next_all[:, obs_dim:].argmax(dim=1, keepdim=True)
        # q_phi's labels: the skill of the state it is trained on (s and s' share it).
        labels_all = obs_all[:, obs_dim:].argmax(dim=1) if train_on_state else skills_all[:, 0]
        one_hot_all = F.one_hot(labels_all, n_skills).to(torch.float32)
        batches = zip(
            actor_inputs.unbind(0),
            per_step(next_all[:, :obs_dim]),
            per_step(critic_inputs),
            per_step(pi_inputs),
            per_step(next_inputs),
            per_step(skills_all),
            per_step(one_hot_all),
            per_step(one_hot_all * (-1.0 / n)),  # d(mean -log q_label) / d log q
            per_step((1 - dones) * gamma),
            strict=True,
        )
        constants = _Constants(alpha, n, a, float(model._log_p_z), tau)

        # per step: critic loss * 2 n, sum alpha log pi - min Q, sum log q_label
        losses = torch.empty(steps, 3)
        predicted = torch.empty(steps, n, dtype=torch.int64)
        eps = torch.empty(2, n, a)
        eps_both = eps.view(2 * n, a)
        grad_q = torch.empty(2, n)
        grad_heads = torch.empty(n, 2 * a)
        action_rows = slice(width, width + a)
        critic_flat, target_flat = self.critic.flat.flat, self.target.flat.flat
        for g, batch in enumerate(batches):
            both, next_states, inputs, pi_in, next_in, skills, one_hot, nll_grad, discount = batch
            loss = losses[g]

            # The discriminator: the pseudo-reward from q_phi before its step (DIAYN.relabel),
            # and q_phi's cross-entropy gradient (softmax - one_hot) / n, by autograd's kernel.
            disc_saved: Saved = []
            if train_on_state:  # [s; s'] in one forward: trained on s, rewards from s'
                logits = self.discriminator.forward(both[:, :obs_dim], disc_saved)
                log_q_both = torch.log_softmax(logits, 1)
                log_q, log_q_next, logits = log_q_both[:n], log_q_both[n:], logits[:n]
            else:
                logits = self.discriminator.forward(next_states, disc_saved)
                log_q = log_q_next = torch.log_softmax(logits, 1)
            reward = log_q_next.gather(1, skills).view(-1).sub_(constants.log_p_z)
            disc_grad = torch._log_softmax_backward_data(nll_grad, log_q, 1, torch.float32)
            torch.dot(log_q.view(-1), one_hot.view(-1), out=loss[2])
            torch.argmax(logits, 1, out=predicted[g])

            # SAC: the actor at s and s' in one forward (SB3's order of draws: s, then s').
            eps[0].normal_()
            eps[1].normal_()
            actor_saved: Saved = []
            out = self._actor(both, eps_both, actor_saved, constants)
            action, log_prob = out[0], out[1]
            next_in[:, width:] = action[n:]
            next_q = self.target.forward(next_in.T)
            soft_next = torch.minimum(next_q[0], next_q[1]).sub_(log_prob[n:], alpha=alpha)
            target_q = torch.addcmul(reward, discount, soft_next)

            # The critics: 0.5 (mse(Q1, y) + mse(Q2, y)), gradient (Q_k - y) / n.
            critic_saved: Saved = []
            td = self.critic.forward(inputs.T, critic_saved).sub_(target_q)
            torch.dot(td.view(-1), td.view(-1), out=loss[0])
            self.critic.backward(critic_saved, td.mul_(constants.inv_n))
            self.discriminator.backward(
                disc_saved, disc_grad, self.disc.grads, rows=n if train_on_state else None
            )
            self.critic_adam.step()

            # The actor: mean(alpha log pi - min_k Q_k(s, a_pi)) against the updated critics.
            pi_in[:, width:] = action[:n]
            q_saved: Saved = []
            q_pi = self.critic.forward(pi_in.T, q_saved)
            first_is_min = q_pi[0] <= q_pi[1]  # SB3's min over the critics picks the first
            torch.mul(first_is_min, constants.neg_inv_n, out=grad_q[0])
            torch.sub(constants.neg_inv_n, grad_q[0], out=grad_q[1])
            actor_terms = torch.minimum(q_pi[0], q_pi[1]).neg_().add_(log_prob[:n], alpha=alpha)
            torch.sum(actor_terms, 0, out=loss[1])
            grad_action = self.critic.backward(q_saved, grad_q, False, action_rows)
            pi = [t[:n] for t in (action, *out[2:])]
            self._actor_backward(actor_saved, pi, grad_action.T, grad_heads, constants)
            self.actor_adam.step()

            target_flat.mul_(constants.keep).add_(critic_flat, alpha=tau)
        hits = (predicted == labels_all.view(steps, n)).sum(1)
        values = losses.tolist()
        return {
            "critic_loss": [v[0] * (0.5 / n) for v in values],
            "actor_loss": [v[1] / n for v in values],
            # the accuracy as SB3's float32 mean of the hits computes it
            "discriminator": [
                (-v[2] / n, float(np.float32(h) / np.float32(n)))
                for v, h in zip(values, hits.tolist(), strict=True)
            ],
        }


class _Constants:
    """The scalars of one training phase as 0-dim float32 tensors (an operation with a Python
    number wraps it in a new tensor each time)."""

    def __init__(self, alpha: float, n: int, action_dim: int, log_p_z: float, tau: float) -> None:
        def scalar(value: float) -> torch.Tensor:
            return torch.full((), value)

        self.inv_n, self.neg_inv_n = scalar(1.0 / n), scalar(-1.0 / n)
        self.neg_alpha_over_n = scalar(-alpha / n)
        self.two_alpha_over_n = 2 * alpha / n
        self.log_p_z = scalar(log_p_z)
        self.one, self.squash_epsilon = scalar(1.0), scalar(SQUASH_EPSILON)
        self.log_density_constant = scalar(action_dim * LOG_SQRT_2PI)
        self.keep = scalar(1 - tau)
        """1 - tau, the share of a target tensor that Polyak averaging keeps."""
