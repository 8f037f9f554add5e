"""Gradient-based wheel design on top of diffwheel.

A `DesignProblem` fixes the load, soil, boxes on (D, B, slip), constraints and an
objective; `optimise` maximises it by multi-start augmented-Lagrangian L-BFGS (optax);
`pareto_front` traces the traction–steering trade-off over the weight A1 of χ.
"""

from ._problem import DESIGN_VARIABLES, MAX_ENTRY_ANGLE, OBJECTIVES, DesignProblem
from ._solver import DesignResult, evaluate_designs, initial_points, optimise, to_design

__all__ = ["DESIGN_VARIABLES", "MAX_ENTRY_ANGLE", "OBJECTIVES", "DesignProblem", "DesignResult",
           "evaluate_designs", "initial_points", "optimise", "to_design"]
