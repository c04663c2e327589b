"""Safety-informed sensitivity: Equation 4 of the paper.

For a batch ``b`` of unsafe states and the policy's action-mean network ``y = f_theta(s)`` with
``|y|`` outputs, every weight ``w`` of ``f`` gets

    lambda_w = (1/|y|) sum_j (1/|b|) sum_{s in b} | d f_theta(s)_j / d w |

and every ``lambda_w <= lambda_max`` is replaced by ``lambda_max`` (so ``1/lambda`` never exceeds
``1/lambda_max``): :func:`floored`, the one place the floor is applied. :func:`sensitivity`
computes the unfloored lambda exactly, per weight, three ways:

* :func:`sensitivity_mlp`, the fast path, for ``nn.Sequential`` stacks of ``nn.Linear`` and
  element-wise activations. For a linear layer ``z = W a + c`` the derivative factorises per state:
  ``d y_j / d W_kl = delta_jk * a_l`` with ``delta_jk = d y_j / d z_k``, hence
  ``sum_j |d y_j / d W_kl| = (sum_j |delta_jk|) * |a_l|`` and the mean over states is one matrix
  product ``D^T |A|`` of per-state row sums ``D`` and absolute layer inputs ``|A|``. The ``delta``
  of all states are one batched backward sweep of ``(|b|, |y|, width)`` matrices.
* :func:`sensitivity_functional`, generic: ``torch.func.vmap(jacrev(...))`` over the states, for
  networks with other layers.
* :func:`sensitivity_reference`, the definition itself: one backward pass per state and per output.
  Slow; it is the independent reference the tests and the benchmark compare against.

Each returns a dict ``{parameter name: tensor shaped like the parameter}``.
"""

from __future__ import annotations

import torch
from torch import nn
from torch.func import functional_call, jacrev, vmap

_ELEMENTWISE = (nn.Tanh, nn.ReLU)


def _derivative(act: nn.Module, z: torch.Tensor, a: torch.Tensor) -> torch.Tensor:
    if isinstance(act, nn.Tanh):
        return 1.0 - a * a
    return (z > 0).to(z.dtype)


def is_plain_mlp(net: nn.Module) -> bool:
    if not isinstance(net, nn.Sequential) or not len(net) or not isinstance(net[-1], nn.Linear):
        return False
    for i, m in enumerate(net):
        want = nn.Linear if i % 2 == 0 else _ELEMENTWISE
        if not isinstance(m, want):
            return False
    return True


@torch.no_grad()
def sensitivity_mlp(net: nn.Sequential, states: torch.Tensor) -> dict:
    """Equation 4 for Linear/activation stacks, by the per-state factorisation (see module doc)."""
    linears = [m for m in net if isinstance(m, nn.Linear)]
    acts = [m for m in net if isinstance(m, _ELEMENTWISE)]
    inputs, derivs = [], []
    a = states
    for i, lin in enumerate(linears):
        inputs.append(a)
        z = torch.nn.functional.linear(a, lin.weight, lin.bias)
        if i < len(acts):
            a = acts[i](z)
            derivs.append(_derivative(acts[i], z, a))
        else:
            a = z
    B, J = states.shape[0], linears[-1].out_features
    scale = 1.0 / (B * J)
    names = {id(p): n for n, p in net.named_parameters()}
    out = {}
    delta = None  # (B, J, width): d y / d z of the current layer; the identity for the output layer
    for i in reversed(range(len(linears))):
        lin = linears[i]
        if delta is None:
            row_sums = torch.ones(B, J, dtype=states.dtype)
        else:
            row_sums = delta.abs().sum(1)
        out[names[id(lin.weight)]] = scale * row_sums.T @ inputs[i].abs()
        out[names[id(lin.bias)]] = scale * row_sums.sum(0)
        if i > 0:
            w = lin.weight if delta is None else delta @ lin.weight
            if delta is None:
                w = w.expand(B, J, lin.in_features)
            delta = w * derivs[i - 1][:, None, :]
    return {n: out[n] for n, _ in net.named_parameters()}


def sensitivity_functional(net: nn.Module, states: torch.Tensor) -> dict:
    """Equation 4 for any differentiable network, with ``vmap(jacrev)`` over the states."""
    params = {n: p.detach() for n, p in net.named_parameters()}

    def f(p, s):
        return functional_call(net, p, (s[None],))[0]

    jac = vmap(jacrev(f), in_dims=(None, 0))(params, states)  # name -> (B, J, *shape)
    return {n: j.abs().mean(dim=(0, 1)) for n, j in jac.items()}


def sensitivity_reference(net: nn.Module, states: torch.Tensor) -> dict:
    """Equation 4 straight from its definition: a backward pass per state and output."""
    params = dict(net.named_parameters())
    total = {n: torch.zeros_like(p) for n, p in params.items()}
    count = 0
    for s in states:
        y = net(s[None])[0]
        for j in range(y.shape[0]):
            grads = torch.autograd.grad(y[j], list(params.values()), retain_graph=True)
            for (n, _), g in zip(params.items(), grads):
                total[n] += g.abs()
            count += 1
    return {n: t / count for n, t in total.items()}


def sensitivity(net: nn.Module, states: torch.Tensor) -> dict:
    """Equation 4 before its floor: the mean absolute derivative of the outputs, per weight."""
    states = states.to(next(net.parameters()).dtype)
    return sensitivity_mlp(net, states) if is_plain_mlp(net) else sensitivity_functional(net, states)


def floored(lam: dict, lambda_max: float) -> dict:
    """Equation 4's floor: every ``lambda_w <= lambda_max`` becomes ``lambda_max``."""
    return {n: torch.clamp(v, min=lambda_max) for n, v in lam.items()}


def lambda_stats(lam_raw: dict, lambda_max: float) -> dict:
    """Smallest, median and largest unfloored lambda, and the share the floor replaced."""
    flat = torch.cat([v.reshape(-1) for v in lam_raw.values()])
    return {
        "lambda_min": float(flat.min()), "lambda_median": float(flat.median()), "lambda_largest": float(flat.max()),
        "lambda_floored_share": float((flat <= lambda_max).float().mean()),
    }
