"""Multi-start augmented-Lagrangian L-BFGS for wheel design problems.

Why this solver:

- The box on (D, B, i) is removed by x = lo + (hi − lo)(1 + sin z)/2. Unlike a logistic
  map it reaches the bounds exactly at finite z (optima of wheel problems often sit on a
  bound: the largest diameter allowed), and it keeps every trial point inside the box,
  where the model is valid.
- The inequality constraints g(x) <= 0 (scaled by their limits) enter through the
  Powell–Hestenes–Rockafellar augmented Lagrangian

      L_μ(z, λ) = −f(x)/|f₀| + (1/2μ) Σ_k [max(0, λ_k + μ g_k)² − λ_k²],

  minimised in z by L-BFGS (optax) at fixed (λ, μ); then λ ← max(0, λ + μ g), and μ
  grows tenfold while the violation does not shrink by 4×. Unlike a pure penalty the
  constraints are met to ~1e-8 with bounded μ, and λ are the KKT multipliers.
- Starts run together under vmap; the best feasible one is returned.
- When no start ends feasible, each violated constraint's best reachable value under the
  others is found by the same compiled solver (`DesignProblem(reach=...)`), so that the
  result says which limit cannot be met and by how much, rather than returning the
  least-violating start as if it were an optimum.

A design has converged when every constraint holds to 1e-7 (relative) and the projected
KKT residual (stationarity in x scaled by the box, complementarity) is below 1e-6.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import optax

from diffwheel import jit

from ._problem import CONSTRAINTS, DESIGN_VARIABLES, MAX_ENTRY_ANGLE, DesignProblem

FEASIBILITY_TOLERANCE = 1e-7
KKT_TOLERANCE = 1e-6
# Of the merit's gradient in z, where L-BFGS stops: below what the KKT test resolves.
INNER_TOLERANCE = 1e-9
_BOUND_TOLERANCE = 1e-7


def to_design(z, lower, upper):
    """x = lo + (hi − lo)(1 + sin z)/2: unconstrained z onto the box [lo, hi]."""
    return lower + (upper - lower) * 0.5 * (1.0 + jnp.sin(z))


# Jitted although it is mostly called inside other jitted functions: L-BFGS, its line
# search, the multiplier update and the KKT derivatives call it in many places, and a
# jitted function's trace is reused at each of them, where a plain one would trace the
# whole model again at every call site.
@jax.jit
def evaluate_design(problem: DesignProblem, x):
    """(quantity maximised, constraints g, Performance) at design x = (D, B, slip), as
    `DesignProblem.goal` defines them."""
    perf = problem.performance(x)
    f, g = problem.goal(x, perf)
    return f, g, perf


@jit
def evaluate_designs(problem: DesignProblem, x):
    """Objective and constraints at many designs (rows of x), for grids and checks."""
    f, g, _ = jax.vmap(lambda row: evaluate_design(problem, row))(x)
    return f, g


@jit
def _performance_at(problem: DesignProblem, x):
    return problem.performance(x)


def _merit(z, multipliers, penalty, problem, scale):
    x = to_design(z, problem.lower, problem.upper)
    f, g, _ = evaluate_design(problem, x)
    shifted = jnp.maximum(0.0, multipliers + penalty * g)
    return -f / scale + jnp.sum(shifted**2 - multipliers**2) / (2.0 * penalty)


@jit
def _inner_solve(z, multipliers, penalty, problem, scale, steps):
    """L-BFGS on the augmented Lagrangian for every start: at most `steps` iterations
    each, fewer once the merit's gradient in z is below `INNER_TOLERANCE` (further
    iterations would only spend line-search trials on rounding noise).

    **Returns:** the starts' z, their L-BFGS iterations and their model evaluations: the
    first value and gradient, then every trial of the line searches (each a value and
    gradient).
    """
    def one(z, lam, mu):
        fun = lambda z: _merit(z, lam, mu, problem, scale)  # noqa: E731
        solver = optax.lbfgs()

        def going(carry):
            i, _, _, _, grad, _ = carry
            return (i < steps) & (jnp.max(jnp.abs(grad)) > INNER_TOLERANCE)

        def body(carry):
            i, z, state, value, grad, count = carry
            updates, state = solver.update(grad, state, z, value=value, grad=grad, value_fn=fun)
            # The line search leaves the value and gradient at its accepted point in the state.
            value, grad = optax.tree_utils.tree_get(state, "value"), optax.tree_utils.tree_get(state, "grad")
            count = count + optax.tree_utils.tree_get(state, "num_linesearch_steps")
            return i + 1, optax.apply_updates(z, updates), state, value, grad, count

        value, grad = jax.value_and_grad(fun)(z)
        i, z, *_, count = jax.lax.while_loop(going, body, (jnp.asarray(0), z, solver.init(z), value, grad,
                                                           jnp.asarray(1)))
        return z, i, count
    return jax.vmap(one)(z, multipliers, penalty)


@jit
def _update(z, multipliers, penalty, problem, scale):
    """Multiplier update λ ← max(0, λ + μg), and each start's design, objective,
    constraints and projected KKT residual at the updated multipliers: one value and
    gradient of the model a start (the Lagrangian's gradient by one vector–Jacobian
    product at the updated λ)."""
    lower, upper = problem.lower, problem.upper

    def one(z, lam, mu):
        x = to_design(z, lower, upper)
        (f, g), pullback = jax.vjp(lambda x: evaluate_design(problem, x)[:2], x)
        lam = jnp.maximum(0.0, lam + mu * g)
        # ∇x(−f/scale + λ·g), scaled by the box.
        grad = pullback((-1.0 / scale, lam))[0] * (upper - lower)
        at_lower = x <= lower + _BOUND_TOLERANCE * (upper - lower)
        at_upper = x >= upper - _BOUND_TOLERANCE * (upper - lower)
        # At a bound the gradient may point out of the box; its size is the bound's multiplier.
        stationarity = jnp.where(at_lower, jnp.minimum(grad, 0.0), jnp.where(at_upper, jnp.maximum(grad, 0.0), grad))
        kkt = jnp.maximum(jnp.max(jnp.abs(stationarity)), jnp.max(jnp.abs(lam * g)))
        bound_multipliers = jnp.where(at_lower, jnp.maximum(grad, 0.0), 0.0) + jnp.where(at_upper, jnp.maximum(-grad, 0.0), 0.0)
        return lam, x, f, g, kkt, at_lower, at_upper, bound_multipliers
    return jax.vmap(one)(z, multipliers, penalty)


@dataclasses.dataclass
class DesignResult:
    """The outcome of `optimise`.

    **Fields:**

    - `design`: {"diameter": m, "width": m, "slip": –[, "grouser_height": m]} of the best
      feasible start (of the least-violating start when none is feasible).
    - `objective`: its objective value.
    - `outputs`: every model output there (the keys of `diffwheel evaluate --json`).
    - `constraints`: scaled constraint values g (<= 0 is feasible; 1e-6 = 1e-6 relative).
    - `active_constraints`: constraints and bounds holding with equality at the optimum.
    - `multipliers`: KKT multipliers of the active constraints and bounds (per unit of the
      objective scaled by its value at the box centre, and per unit box width for bounds);
      empty when no start is feasible (an infeasible problem has none).
    - `iterations`: L-BFGS iterations of the returned start.
    - `kkt_residual`: projected KKT residual (see the module docstring).
    - `converged`: feasibility and KKT residual within tolerance.
    - `path`: (outer iterations + 1, variables) designs of the returned start, for plots.
    - `starts`, `feasible_starts`: how many starts ran and ended feasible.
    - `status`: "converged"; "not converged" (the best feasible start misses the KKT
      tolerance); or "infeasible" (no start ends feasible).
    - `message`: "" when converged, else one line saying why (for "infeasible": which
      constraint cannot be met and the best value reachable under the others).
    """

    design: dict
    objective: float
    outputs: dict
    constraints: dict
    active_constraints: list
    multipliers: dict
    iterations: int
    kkt_residual: float
    converged: bool
    path: np.ndarray
    starts: int
    feasible_starts: int
    status: str = "converged"
    message: str = ""

    @property
    def infeasible(self) -> bool:
        """No start ended feasible."""
        return self.status == "infeasible"

    def as_json(self) -> dict:
        """The fields of `diffwheel optimise --json`."""
        o = self.outputs
        return {**self.design, "chi": o["chi"], "psi": o["psi"], "eta_s": o["eta_s"], "torque": o["torque"],
                "drawbar_pull": o["drawbar_pull"], "sinkage": o["sinkage"], "steering_moment": o["steering_moment"],
                "lateral_force": o["lateral_force"], "aligning_moment": o["aligning_moment"],
                "objective": self.objective, "active_constraints": self.active_constraints,
                "multipliers": self.multipliers, "constraints": self.constraints, "converged": self.converged,
                "iterations": self.iterations, "kkt_residual": self.kkt_residual, "starts": self.starts,
                "feasible_starts": self.feasible_starts, "status": self.status, "message": self.message}


def objective_scale(problem: DesignProblem):
    """|objective| at the box centre (1 with `reach`): the unit in which the merit
    function and the constraint multipliers are expressed."""
    f0, _ = evaluate_designs(problem, (0.5 * (problem.lower + problem.upper))[None])
    # A reached constraint's g is already relative to its limit. On the host, in NumPy: an
    # operation dispatched to JAX costs a new process a compilation.
    return np.float64(1.0 if np.asarray(problem.reach).any() else max(abs(float(f0[0])), 1e-12))


def initial_points(starts: int, seed: int = 0, variables: int = len(DESIGN_VARIABLES)) -> np.ndarray:
    """z of the starts: the box centre, then uniform random points over the box."""
    rng = np.random.default_rng(seed)
    z = np.arcsin(rng.uniform(-1.0, 1.0, size=(starts, variables)))
    z[0] = 0.0
    return z


@dataclasses.dataclass
class MultiplierLoop:
    """What `augmented_lagrangian` leaves of each start (NumPy arrays, a leading start axis).

    **Fields:** `x` designs; `f` objectives; `g` constraints; `kkt` projected KKT
    residuals; `at_lower`, `at_upper` bounds reached; `bound_multipliers`; `multipliers`
    λ at the last update (a warm start's `lam0`); `done`
    (feasible and stationary); `iterations` (L-BFGS iterations); `evaluations` (model
    evaluations: each value and gradient of the objective and constraints counts one,
    line-search trials and multiplier updates included).
    """

    x: np.ndarray
    f: np.ndarray
    g: np.ndarray
    kkt: np.ndarray
    at_lower: np.ndarray
    at_upper: np.ndarray
    bound_multipliers: np.ndarray
    multipliers: np.ndarray
    done: np.ndarray
    iterations: np.ndarray
    evaluations: np.ndarray


def augmented_lagrangian(problem, z, scale, constraints: int, max_outer: int, inner_steps: int, progress=None,
                         name: str = "optimise", on_update=None, lam0=None) -> MultiplierLoop:
    """The multiplier loop of `optimise`, for any problem with its interface (`lower`,
    `upper`, `goal`, ...): `inner_steps` of L-BFGS on the augmented Lagrangian for every
    start (`_inner_solve`), then λ ← max(0, λ + μg) and μ ×10 where the violation did not
    fall to a quarter (`_update`), until every start is feasible and stationary or
    `max_outer` updates.

    **Arguments:** `problem`; `z`, the starts' unconstrained points; `scale`, the
    objective's unit; `constraints`, the length of g; `max_outer`, `inner_steps`;
    `progress`, a text stream for one line per update headed `name`; `on_update(x)`,
    called with every update's designs; `lam0`: the starts' initial multipliers (starts,
    constraints), e.g. a neighbouring problem's (a warm start; its penalty is not carried
    over: μ grows to ill-conditioning by the end of a solve); None: 0.

    **Returns:** a `MultiplierLoop`.
    """
    starts = z.shape[0]
    lam = np.zeros((starts, constraints)) if lam0 is None else np.asarray(lam0, np.float64)
    mu = np.full((starts,), 10.0)
    last_violation = np.full(starts, np.inf)
    steps = np.asarray(inner_steps)
    iterations = np.zeros(starts, dtype=int)
    evaluations = np.zeros(starts, dtype=int)
    done = np.zeros(starts, dtype=bool)
    for outer in range(max_outer):
        z, its, count = _inner_solve(z, lam, mu, problem, scale, steps)
        iterations += np.where(done, 0, np.asarray(its))
        # Every start runs until all are done: a done start's further evaluations count too.
        evaluations += np.asarray(count) + 1   # + the update's value and gradient
        lam, *diagnosis = _update(z, lam, mu, problem, scale)
        x, f, g, kkt, at_lower, at_upper, bound_mult = (np.asarray(a) for a in diagnosis)
        violation = np.max(np.maximum(g, 0.0), axis=1)
        mu = np.where(violation > 0.25 * last_violation, np.minimum(mu * 10.0, 1e8), mu)
        last_violation = violation
        if on_update is not None:
            on_update(x)
        done = (violation <= FEASIBILITY_TOLERANCE) & (kkt <= KKT_TOLERANCE)
        if progress is not None:
            ok = violation <= FEASIBILITY_TOLERANCE
            best = f"{f[ok].max():.8g}" if ok.any() else "none feasible yet"
            print(f"{name}: update {outer + 1:2d}: best feasible objective {best}, "
                  f"{done.sum()}/{starts} starts converged", file=progress, flush=True)
        if done.all():
            break
    return MultiplierLoop(x, f, g, kkt, at_lower, at_upper, bound_mult, np.asarray(lam), done, iterations,
                          evaluations)


def optimise(problem: DesignProblem, starts: int = 16, seed: int = 0, max_outer: int = 30,
             inner_steps: int = 30, progress=None, diagnose: bool = True) -> DesignResult:
    """Maximise `problem`'s objective over (D, B, slip) from several starts at once.

    **Arguments:**

    - `problem`: a `DesignProblem`.
    - `starts`: number of starts run together under vmap (the first is the box centre).
    - `seed`: seed of the random starts.
    - `max_outer`: most augmented-Lagrangian updates.
    - `inner_steps`: L-BFGS iterations between updates.
    - `progress`: a text stream for one line per update, or None.
    - `diagnose`: when no start ends feasible, find the best reachable value of each
      violated constraint for `DesignResult.message` (`infeasibility_message`; one more
      run of the solver per violated constraint).

    **Returns:** a `DesignResult`.
    """
    z = initial_points(starts, seed, len(problem.design_variables))
    path = [np.asarray(to_design(z, problem.lower, problem.upper))]
    loop = augmented_lagrangian(problem, z, objective_scale(problem), len(CONSTRAINTS), max_outer, inner_steps,
                                progress, "optimise", path.append)
    x, f, g, kkt, at_lower, at_upper, bound_mult, lam, done, iterations = (
        loop.x, loop.f, loop.g, loop.kkt, loop.at_lower, loop.at_upper, loop.bound_multipliers, loop.multipliers,
        loop.done, loop.iterations)
    violation = np.max(np.maximum(g, 0.0), axis=1)
    feasible = violation <= FEASIBILITY_TOLERANCE
    score = np.where(feasible, f, -np.inf)
    best = int(np.argmax(score)) if feasible.any() else int(np.argmin(violation))
    result = _result(problem, best, x, f, g, kkt, at_lower, at_upper, bound_mult, lam, done,
                     iterations, np.stack(path)[:, best], starts, int(feasible.sum()))
    if result.infeasible and diagnose:
        if progress is not None:
            print("optimise: no start is feasible; finding the best value reachable of each violated constraint",
                  file=progress, flush=True)
        result.message = infeasibility_message(problem, result, starts=starts, seed=seed, max_outer=max_outer,
                                               inner_steps=inner_steps)
    return result


def describe_constraint(problem: DesignProblem, name: str) -> str:
    """A constraint of `problem` in words with its limit, e.g. "max torque 1.5 N·m"."""
    if name == "entry_angle":
        return f"entry angle θf <= {math.degrees(MAX_ENTRY_ANGLE):g} deg"
    limit, unit = _LIMITS[name]
    return f"{name.replace('_', ' ').replace('ratio', 'B/D')} {limit(problem):g}{unit}"


# The `DesignProblem` argument that states each constraint (the entry angle is always on).
_ARGUMENTS = {"max_torque": "max_torque", "min_drawbar_pull": "min_drawbar_pull", "max_sinkage": "max_sinkage",
              "min_ratio": "ratio_range", "max_ratio": "ratio_range", "min_lateral_force": "min_lateral_force"}
# Of each constraint: its limit in `problem` and unit, and its quantity at a result.
_LIMITS = {"max_torque": (lambda p: float(p.max_torque), " N·m"),
           "min_drawbar_pull": (lambda p: float(p.min_drawbar_pull), " N"),
           "max_sinkage": (lambda p: float(p.max_sinkage), " m"),
           "min_ratio": (lambda p: float(p.ratio_range[0]), ""), "max_ratio": (lambda p: float(p.ratio_range[1]), ""),
           "min_lateral_force": (lambda p: float(p.min_lateral_force), " N")}
_QUANTITIES = {"entry_angle": (lambda r: math.degrees(r.outputs["theta_f"]), " deg"),
               "max_torque": (lambda r: r.outputs["torque"], " N·m"),
               "min_drawbar_pull": (lambda r: r.outputs["drawbar_pull"], " N"),
               "max_sinkage": (lambda r: r.outputs["sinkage"], " m"),
               "min_ratio": (lambda r: r.design["width"] / r.design["diameter"], ""),
               "max_ratio": (lambda r: r.design["width"] / r.design["diameter"], ""),
               "min_lateral_force": (lambda r: r.outputs["lateral_force"], " N")}


def infeasibility_message(problem: DesignProblem, result: DesignResult, **solver) -> str:
    """One line on an infeasible `result`: which constraints cannot be met, and the best
    value of each one's quantity reachable.

    A constraint violated at the least-violating start that no design in the box meets
    even alone is reported with its best value in the box; if each can be met alone, each
    is reported with its best value under the other stated constraints. The best values
    come from `optimise` of `problem.replace(reach=name, ...)`.

    **Arguments:**

    - `problem`: the problem `result` came from.
    - `result`: its `DesignResult` (no start feasible).
    - `solver`: `starts`, `seed`, `max_outer`, `inner_steps`, as for `optimise`.

    **Returns:** e.g. "min drawbar pull 2 N cannot be met: the best under max torque
    1.5 N·m is -4.2 N".
    """
    violated = [name for name, gk in result.constraints.items() if gk > FEASIBILITY_TOLERANCE]

    def best(name, alone):
        others = [] if alone else [n for n in problem.constraint_names() if n not in (name, "entry_angle")]
        # Alone: every other stated limit lifted (the entry angle, the model's own, kept).
        lifted = {a: None for a in _ARGUMENTS.values() if alone and a != _ARGUMENTS.get(name)}
        reached = optimise(problem.replace(reach=name, **lifted), diagnose=False, **solver)
        if reached.infeasible or -reached.objective <= FEASIBILITY_TOLERANCE:
            return None
        quantity, unit = _QUANTITIES[name]
        where = f"under {', '.join(describe_constraint(problem, n) for n in others)}" if others else "in the box"
        found = "the best" if reached.converged else "the best found (not converged)"
        return f"{describe_constraint(problem, name)} cannot be met: {found} {where} is {quantity(reached):.3g}{unit}"

    parts = [part for part in (best(name, alone=True) for name in violated) if part]
    if not parts:
        parts = [part for part in (best(name, alone=False) for name in violated) if part]
    return "; ".join(parts) or (f"no start found a design meeting {', '.join(describe_constraint(problem, n) for n in violated)} "
                                "together, though each can be met: try more starts")


def _result(problem, k, x, f, g, kkt, at_lower, at_upper, bound_mult, lam, done, iterations, path, starts, n_feasible):
    names = problem.constraint_names()
    perf = _performance_at(problem, x[k])
    active, multipliers = [], {}
    stated = [(name, gk, lk) for name, gk, lk in zip(CONSTRAINTS, g[k], lam[k]) if name in names]
    for name, gk, lk in stated:
        if gk > -1e-6 or lk > 0:
            active.append(name)
            multipliers[name] = float(lk)
    for j, var in enumerate(problem.design_variables):
        for flag, side in ((at_lower, "min"), (at_upper, "max")):
            if flag[k, j]:
                active.append(f"{var}_{side}")
                multipliers[f"{var}_{side}"] = float(bound_mult[k, j])
    feasible = n_feasible > 0
    if not feasible:
        multipliers = {}
    status = "converged" if done[k] else "not converged" if feasible else "infeasible"
    message = {"converged": "", "infeasible": "no start ended feasible",
               "not converged": f"not converged: KKT residual {float(kkt[k]):.2g} > {KKT_TOLERANCE:g} "
                                f"after {int(iterations[k])} iterations (the best feasible start)"}[status]
    return DesignResult(
        design={v: float(x[k, j]) for j, v in enumerate(problem.design_variables)},
        objective=float(f[k]),
        outputs=perf.as_floats(),
        constraints={name: float(gk) for name, gk, _ in stated},
        active_constraints=active,
        multipliers=multipliers,
        iterations=int(iterations[k]),
        kkt_residual=float(kkt[k]),
        converged=bool(done[k]),
        path=path,
        starts=starts,
        feasible_starts=n_feasible,
        status=status,
        message=message,
    )
