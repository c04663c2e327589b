"""Safety-informed evolution (Section 3 of the paper), one file per concept:

* ``cost_buffer.py``: the cost buffer B_C of unsafe states (step 1);
* ``sensitivity.py``: Equation 4 and its ``lambda_max`` floor (step 3);
* ``mutations.py``: ``theta_p = theta_a + G / lambda`` and the other operators (step 4);
* ``population.py``: batched evaluation of the population, the selection rule and the transfer
  (steps 5 to 7);
* ``step.py``: Algorithm 1, the generation that strings them together.
"""

from .cost_buffer import CostBuffer
from .mutations import OPERATORS, draw_noise, gaussian_mutation, safety_mutation
from .population import PopulationEvaluator, select, transfer
from .sensitivity import floored, sensitivity
from .step import EvolutionStep, Generation

__all__ = ["EvolutionStep", "Generation", "CostBuffer", "sensitivity", "floored", "draw_noise", "safety_mutation",
           "gaussian_mutation", "PopulationEvaluator", "select", "transfer", "OPERATORS"]
