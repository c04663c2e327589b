"""Mutations that turn the agent's policy weights into a population (Section 3, step 3).

All operators draw ``G ~ N(0, mut_std^2)`` per weight and per individual and add
``delta = G * scale`` to the agent's weights ``theta_a``:

* ``safety`` (the paper's operator): ``scale = 1 / lambda`` with lambda the safety-informed
  sensitivity of Equation 4 on unsafe states from the cost buffer; weights to which the unsafe
  outputs are most sensitive move least.
* ``safe-abs`` (SM-G-ABS, Lehman et al. 2018): the same ``1 / lambda`` scaling, with the
  sensitivity taken over ordinary states of the last rollout instead of unsafe ones.
* ``gaussian``: ``scale = 1``, plain Gaussian mutation (the ablation).
"""

from __future__ import annotations

import torch

OPERATORS = ("safety", "safe-abs", "gaussian")


def mutate(theta: dict, n: int, mut_std: float, scale: dict | None, generator: torch.Generator):
    """``n`` individuals ``theta + G * scale``; returns ``(population, G)`` stacked on dim 0.

    ``theta`` maps parameter names to tensors; ``scale`` maps the same names to ``1 / lambda``
    (``None``: plain Gaussian). Both returned dicts hold tensors shaped ``(n, *param.shape)``.
    """
    pop, noise = {}, {}
    for name, w in theta.items():
        g = torch.randn((n, *w.shape), generator=generator, dtype=w.dtype) * mut_std
        delta = g if scale is None else g * scale[name]
        pop[name] = w.detach()[None] + delta
        noise[name] = g
    return pop, noise
