"""Sensitivity of the optimal design to the soil and the torque limit (KKT implicit differentiation).

At a solution x* with free variables F (not on a bound) and active constraints A,

    ∇_F L(x, λ; p) = 0,   g_A(x; p) = 0,   L = −f/s + Σ_A λ_k g_k,

hold identically in the parameters p as long as the active set does not change. The
implicit-function theorem gives

    [∇²_FF L   ∇_F g_Aᵀ] [dx_F/dp]      [∂(∇_F L)/∂p]
    [∇_F g_A       0    ] [dλ_A/dp ] = − [  ∂g_A/∂p   ],

and the variables on a bound do not move. The envelope theorem gives the change of the
optimal objective, df*/dp = −s·∂L/∂p.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from diffwheel import NUMERIC_SOIL_KEYS, jit, soil_from_vector, soil_vector

from ._problem import CONSTRAINTS, DesignProblem
from ._solver import DesignResult, evaluate_design, objective_scale

# Every numeric soil key (φ in degrees), then the torque limit.
SOIL_PARAMETERS = NUMERIC_SOIL_KEYS
DESIGN_PARAMETERS = SOIL_PARAMETERS + ("max_torque",)


def parameter_vector(problem: DesignProblem) -> np.ndarray:
    """DESIGN_PARAMETERS of a problem (φ in degrees)."""
    return np.append(soil_vector(problem.soil, SOIL_PARAMETERS), float(problem.max_torque))


def with_parameters(problem: DesignProblem, p) -> DesignProblem:
    """`problem` with DESIGN_PARAMETERS set from the vector p (traceable)."""
    soil = soil_from_vector(p[:-1], problem.soil, SOIL_PARAMETERS)
    # Traced values cannot pass `replace`'s checks: substitute the leaves themselves.
    return eqx.tree_at(lambda q: (q.soil, q.max_torque), problem, (soil, jnp.asarray(p[-1])))


@jit(static_argnames=("free", "active"))
def _kkt_derivatives(problem, x_star, lam, scale, p, free, active):
    free, active = list(free), list(active)

    def lagrangian(x, lam_a, p):
        f, g, _ = evaluate_design(with_parameters(problem, p), x)
        return -f / scale + jnp.dot(lam_a, g[jnp.array(active, dtype=int)]) if active else -f / scale

    def residual(x_f, lam_a, p):
        x = x_star.at[jnp.array(free, dtype=int)].set(x_f)
        stationarity = jax.grad(lagrangian)(x, lam_a, p)[jnp.array(free, dtype=int)]
        _, g, _ = evaluate_design(with_parameters(problem, p), x)
        return jnp.concatenate([stationarity, g[jnp.array(active, dtype=int)]])

    x_f = x_star[jnp.array(free, dtype=int)]
    j_z = jnp.concatenate(jax.jacfwd(residual, argnums=(0, 1))(x_f, lam, p), axis=1)
    j_p = jax.jacfwd(residual, argnums=2)(x_f, lam, p)
    dz = -jnp.linalg.lstsq(j_z, j_p)[0]
    d_objective = -scale * jax.grad(lagrangian, argnums=2)(x_star, lam, p)
    return dz[: len(free)], d_objective


def design_sensitivity(problem: DesignProblem, result: DesignResult) -> dict:
    """d(D*, B*, slip*)/d(each soil parameter and the torque limit), and d(objective*)/d(·).

    **Arguments:**

    - `problem`: the `DesignProblem` that was solved.
    - `result`: its `DesignResult` (the active set and multipliers are read from it).

    **Returns:** `{"diameter": {param: derivative}, "width": …, "slip": …, "objective": …}`,
    per unit of each parameter (φ per degree, the torque limit per N m; zero for the
    torque limit when the problem has none). Valid while the active set does not change.
    """
    variables = problem.design_variables
    x_star = jnp.array([result.design[k] for k in variables])
    on_bound = {v.rsplit("_", 1)[0] for v in result.active_constraints if v.endswith(("_min", "_max"))
                and v.rsplit("_", 1)[0] in variables}
    free = tuple(j for j, v in enumerate(variables) if v not in on_bound)
    active = tuple(k for k, name in enumerate(CONSTRAINTS) if name in result.active_constraints)
    lam = jnp.array([result.multipliers[CONSTRAINTS[k]] for k in active])
    p = jnp.asarray(parameter_vector(problem))
    d_free, d_objective = (np.asarray(a) for a in
                           _kkt_derivatives(problem, x_star, lam, objective_scale(problem), p, free, active))
    out = {}
    for j, var in enumerate(variables):
        row = d_free[free.index(j)] if j in free else np.zeros(len(DESIGN_PARAMETERS))
        out[var] = {name: float(v) for name, v in zip(DESIGN_PARAMETERS, row)}
    out["objective"] = {name: float(v) for name, v in zip(DESIGN_PARAMETERS, d_objective)}
    if "max_torque" not in problem.constraint_names():
        for var in out:
            out[var]["max_torque"] = 0.0
    return out
