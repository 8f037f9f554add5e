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
    """dx_F/dp from the KKT system, and df*/dp (module docstring).

    The blocks take as few derivative passes as the system allows, which keeps the
    program small to compile: ∇_FF L and ∂(∇_F L)/∂p = (∂(∇_p L)/∂x_F)ᵀ (mixed partials
    commute) are the forward derivative, one tangent for each free variable rather than one
    for each parameter, of the reverse-mode gradient in (x, p); ∂(∇_F L)/∂λ_A = ∇_F g_Aᵀ
    and ∂g_A/∂λ_A = 0, since L is linear in λ; ∇g_A in (x, p) comes from the same reverse
    pass as ∇L (batched over the rows L, g_A)."""
    free_at, active_at = jnp.array(free, dtype=int), jnp.array(active, dtype=int)

    def values(x, p):
        f, g, _ = evaluate_design(with_parameters(problem, p), x)
        g_a = g[active_at]
        lagrangian = -f / scale + jnp.dot(lam, g_a) if active else -f / scale
        return jnp.concatenate([lagrangian[None], g_a])

    def gradients(x_f):
        # (∇L, ∇g_A) in x and in p: one reverse pass, batched over the 1 + |A| rows.
        return jax.jacrev(values, argnums=(0, 1))(x_star.at[free_at].set(x_f), p)

    # One tangent for each free variable; the gradients themselves (unbatched) the primal.
    (g_x, g_p), (d_x, d_p) = jax.vmap(lambda t: jax.jvp(gradients, (x_star[free_at],), (t,)),
                                      out_axes=(None, 0))(jnp.eye(len(free)))
    hessian, mixed = d_x[:, 0, free_at].T, d_p[:, 0]        # rows: ∇_F L; columns: x_F, p
    if active:
        g_f = g_x[1:, free_at]
        j_z = jnp.block([[hessian, g_f.T], [g_f, jnp.zeros((len(active), len(active)))]])
        j_p = jnp.concatenate([mixed, g_p[1:]])
    else:
        j_z, j_p = hessian, mixed
    dz = -jnp.linalg.lstsq(j_z, j_p)[0]
    return dz[: len(free)], -scale * g_p[0]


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
