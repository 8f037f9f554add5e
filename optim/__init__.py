"""Gradient-based wheel design on top of diffwheel (installed as `diffwheel.optim`).

A `DesignProblem` fixes the load, soil, boxes on (D, B, slip), constraints and an
objective; `optimise` maximises it by multi-start augmented-Lagrangian projected Newton;
`pareto_front` traces the traction–steering trade-off over the weight A1 of χ.
`MissionProblem` and `design` size the wheels of a rover (`load_rover`) for its mission,
robust to the soil (docs/design.md). Uses diffwheel's public API only, and
`diffwheel.model`'s internal API of the registry.

Each name is imported from its module on first use, so that the command line reads the
mission's defaults (`_defaults`) without importing the optimiser.
"""

import lazy_loader

__getattr__, __dir__, __all__ = lazy_loader.attach(__name__, submod_attrs={
    "_defaults": ["MISSION_OBJECTIVES"],
    "_mission": ["MissionDesign", "MissionProblem", "cvar_weights", "design", "mission_goals"],
    "_mission_front": ["mission_front", "weight_grid"],
    "_pareto": ["pareto_front"],
    "_plot": ["plot_design_path", "plot_pareto"],
    "_problem": ["CONSTRAINTS", "DESIGN_VARIABLES", "MAX_ENTRY_ANGLE", "OBJECTIVES", "PROBLEM_FIELDS",
                 "REQUIRED_FIELDS", "DesignProblem", "problem_from_spec"],
    "_rover": ["ROVER_QUANTITIES", "Rover", "RoverMetrics", "RoverSpec", "load_rover", "max_slope",
               "mission_metrics", "point_turn_moment", "soil_samples", "wheel_mass"],
    "_sensitivity": ["DESIGN_PARAMETERS", "design_sensitivity", "parameter_vector", "with_parameters"],
    "_solver": ["DesignResult", "evaluate_designs", "initial_points", "objective_scale", "optimise", "to_design"],
})
