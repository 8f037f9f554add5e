"""Gradient-based wheel design on top of diffwheel.

A `DesignProblem` fixes the load, soil, boxes on (D, B, slip), constraints and an
objective; `optimise` maximises it by multi-start augmented-Lagrangian L-BFGS (optax);
`pareto_front` traces the traction–steering trade-off over the weight A1 of χ.
"""

from ._paper import optimal_wheel_section, paper_design_problem
from ._pareto import pareto_front
from ._plot import plot_design_path, plot_pareto
from ._problem import CONSTRAINTS, DESIGN_VARIABLES, MAX_ENTRY_ANGLE, OBJECTIVES, PROBLEM_FIELDS, DesignProblem, problem_from_spec
from ._sensitivity import DESIGN_PARAMETERS, design_sensitivity, parameter_vector, with_parameters
from ._solver import DesignResult, evaluate_designs, initial_points, objective_scale, optimise, to_design

__all__ = ["CONSTRAINTS", "DESIGN_PARAMETERS", "design_sensitivity", "parameter_vector", "with_parameters", "DESIGN_VARIABLES", "MAX_ENTRY_ANGLE", "OBJECTIVES", "DesignProblem", "DesignResult",
           "PROBLEM_FIELDS", "evaluate_designs", "initial_points", "objective_scale", "optimal_wheel_section", "optimise", "paper_design_problem", "pareto_front", "plot_design_path",
           "plot_pareto", "problem_from_spec", "to_design"]
