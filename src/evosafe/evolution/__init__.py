"""Safety-informed evolution (Section 3 of the paper), one file per concept.

The evolutionary step has seven steps, numbered the same way in every docstring: the paper's
Algorithm 1, lines 1-4 (1 sample unsafe states from B_C, 2 draw G, 3 Equation 4's lambda,
4 mutate), then 5 evaluation, 6 selection, 7 transfer.

* ``cost_buffer.py``: the cost buffer B_C of unsafe states, which step 1 samples;
* ``sensitivity.py``: Equation 4 and its ``lambda_max`` floor (step 3);
* ``mutations.py``: the noise G (step 2) and ``theta_p = theta_a + G / lambda`` with the other
  operators (step 4);
* ``population.py``: batched evaluation of the population (step 5), the selection rule (step 6)
  and the transfer (step 7);
* ``step.py``: the generation that strings steps 1-6 together;
* ``callback.py``: the step in the trainer's loop, step 7 (the transfer) included.
"""

from .cost_buffer import CostBuffer
from .mutations import OPERATORS, draw_noise, gaussian_mutation, safety_mutation
from .population import PopulationEvaluator, select, transfer
from .sensitivity import floored, sensitivity
from .step import EvolutionStep, Generation

__all__ = ["EvolutionStep", "Generation", "CostBuffer", "sensitivity", "floored", "draw_noise", "safety_mutation",
           "gaussian_mutation", "PopulationEvaluator", "select", "transfer", "OPERATORS"]
