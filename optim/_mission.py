"""Wheel design for a rover's mission, robust to the soil: the problem and its solution.

`MissionProblem` is a problem as `optim._solver`'s augmented-Lagrangian projected Newton sees one
(`lower`, `upper`, `performance(x)`, `goal(x, metrics)`), so that `design` runs the same
compiled inner solve and multiplier update as `optimise`, over (D, B, slip[, h_g]).

Under soil uncertainty (sample-average approximation over S soils drawn once, common
random numbers), the objective is the sample mean and each constraint g_k <= 0 is
replaced by its upper conditional value-at-risk at level P,

    CVaR_P(g_k) = mean of the (1 − P)·S largest g_k over the samples (fractional weights),

a smooth-almost-everywhere bound above the P-quantile: CVaR_P(g_k) <= 0 implies
P(g_k <= 0) >= P on the samples (Rockafellar & Uryasev 2000), so the chance constraint
holds with some conservatism. With one sample (no uncertainty) CVaR is g itself.
"""

from __future__ import annotations

import dataclasses
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

import diffwheel as dw
from diffwheel import Options, ParameterError, Quantity, Soil, Wheel, jit
from diffwheel.model import to_model

from ._defaults import MISSION_CONFIDENCE, MISSION_OBJECTIVES, MISSION_SAMPLES, MISSION_STARTS
from ._problem import MAX_ENTRY_ANGLE
from ._rover import ROVER_QUANTITIES, Rover, RoverSpec, max_slope, mission_metrics, point_turn_moment, soil_samples
from ._solver import (
    FEASIBILITY_TOLERANCE,
    KKT_TOLERANCE,
    TARGETS,
    augmented_lagrangian,
    choose_start,
    initial_penalties,
    initial_points,
)

# A user's objectives, and the weighted sum of the trade-off sweep (`mission_front`).
_OBJECTIVES = MISSION_OBJECTIVES + ("weighted",)
# Per-slope constraints, in this order for each required slope.
MISSION_CONSTRAINTS = ("drawbar_pull_margin", "max_torque", "entry_angle")
# The metrics of a design (`design_metrics`) beside the model's outputs, as reports give them.
METRIC_QUANTITIES = {q.key: q for q in (
    Quantity("energy_per_metre", "J/m", "E", "energy per metre travelled, the steepest required slope's"),
    Quantity("drawbar_pull_margin", "N", "ΔP_D", "least drawbar pull over the downhill force"),
    Quantity("max_slope_deg", "deg", "α*", "climbable slope", field="max_slope", degrees=True),
    Quantity("wheel_mass", "kg", "m_w", "mass of one wheel"),
    Quantity("point_turn_moment", "N m", "M", "steering resistance moment of one wheel in a point turn"),
)}
_SLOPE = METRIC_QUANTITIES["max_slope_deg"]


def cvar_weights(samples: int, confidence: float) -> np.ndarray:
    """Weights w (sum 1) on the sorted-descending samples whose dot product with them is
    the upper CVaR at `confidence`: 1/((1 − P)S) on the largest ⌊(1 − P)S⌋, the remainder
    on the next; with one sample, [1]."""
    tail = max((1.0 - confidence) * samples, 1.0)
    w = np.clip(tail - np.arange(samples), 0.0, 1.0)
    return w / w.sum()


class MissionProblem(eqx.Module):
    """Minimise the energy per metre (or another objective) of a rover's wheels over
    (D, B, slip[, h_g]), every required slope climbed and the torque limit met, for every
    soil sample in the CVaR sense (module docstring).

    **Arguments:**

    - `spec`: the `RoverSpec` (`load_rover`).
    - `objective`: "energy" (minimise E, default), "slope" (maximise the climbable slope
      at the slip box's upper end), "mass" (minimise the wheel mass), "chi" (maximise χ
      at the steepest slope's load), or "weighted": minimise
      Σ w_k f_k / s_k over (E, wheel mass, −slope) with `weights` and `scales`.
    - `samples`: soil samples S (ignored without uncertainty: one, the nominal soil).
    - `confidence`: P of the chance constraints.
    - `seed`: seed of the soil draws.
    - `weights`, `scales`: of "weighted" (3 each).
    - `min_slope_deg`: an ε-constraint: climbable slope >= this (None: none).
    - `max_wheel_mass`: an ε-constraint on the wheel mass, kg (None: none).
    """

    rover: Rover
    soils: Soil
    options: Options
    box_lower: jax.Array
    box_upper: jax.Array
    grouser_height: jax.Array | None
    grouser_count: jax.Array | None
    tail_weights: jax.Array
    weights: jax.Array
    scales: jax.Array
    yaw: jax.Array
    min_slope: jax.Array
    max_wheel_mass: jax.Array
    reach: jax.Array
    objective: str = eqx.field(static=True)
    variables: tuple = eqx.field(static=True)
    epsilon: bool = eqx.field(static=True)

    def __init__(self, spec: RoverSpec, objective: str = "energy", samples: int = MISSION_SAMPLES,
                 confidence: float = MISSION_CONFIDENCE, seed: int = 0, weights=(1.0, 0.0, 0.0), scales=(1.0, 1.0, 1.0),
                 min_slope_deg=None, max_wheel_mass=None, epsilon: bool | None = None):
        if objective not in _OBJECTIVES:
            raise ParameterError(f"objective must be one of {', '.join(MISSION_OBJECTIVES)}, got {objective!r}")
        if not (isinstance(samples, int) and 1 <= samples <= 100_000):
            raise ParameterError(f"samples must be an integer in [1, 100000], got {samples!r}")
        if not (0.5 <= float(confidence) < 1.0):
            raise ParameterError(f"confidence must be a number in [0.5, 1), got {confidence!r}")
        self.rover, self.options, self.objective = spec.rover, spec.options, objective
        self.soils = soil_samples(spec, samples, seed)
        n = jax.tree.leaves(self.soils)[0].shape[0]
        self.tail_weights = jnp.asarray(cvar_weights(n, float(confidence)))
        r = spec.ranges
        boxes = [r["diameter_range"], r["width_range"], r["slip_range"]]
        lo, hi = r["grouser_height_range"]
        grousered = hi > 0
        self.variables = ("diameter", "width", "slip") + (("grouser_height",) if lo < hi else ())
        if lo < hi:
            boxes.append((lo, hi))
        self.grouser_height = jnp.asarray(lo, jnp.float64) if grousered and lo == hi else None
        self.grouser_count = jnp.asarray(spec.grouser_count, jnp.float64) if grousered else None
        self.box_lower = jnp.array([b[0] for b in boxes], jnp.float64)
        self.box_upper = jnp.array([b[1] for b in boxes], jnp.float64)
        self.weights = jnp.asarray(weights, jnp.float64)
        self.scales = jnp.asarray(scales, jnp.float64)
        self.yaw = jnp.asarray(to_model("yaw_deg", dw.DEFAULT_YAW_DEG, math))
        # Absent ε-limits sit far from active, as `DesignProblem`'s absent constraints.
        self.min_slope = jnp.asarray(-1.0 if min_slope_deg is None else _SLOPE.to_model(min_slope_deg, math))
        self.max_wheel_mass = jnp.asarray(1e30 if max_wheel_mass is None else float(max_wheel_mass))
        self.epsilon = bool(min_slope_deg is not None or max_wheel_mass is not None) if epsilon is None else epsilon
        self.reach = jnp.zeros(())

    def tiled(self, samples: int, confidence: float = MISSION_CONFIDENCE) -> "MissionProblem":
        """This deterministic problem with its one soil repeated `samples` times: the same
        problem (the mean and CVaR of equal values are that value) in the shapes of a
        robust problem of `samples` soils, so that both run one compiled solver."""
        soils = jax.tree.map(lambda v: jnp.repeat(v, samples, axis=0), self.soils)
        return eqx.tree_at(lambda p: (p.soils, p.tail_weights), self,
                           (soils, jnp.asarray(cvar_weights(samples, float(confidence)))))

    # --- the solver's interface -----------------------------------------------------------
    @property
    def lower(self):
        return self.box_lower

    @property
    def upper(self):
        return self.box_upper

    @property
    def design_variables(self) -> tuple:
        return self.variables

    @property
    def samples(self) -> int:
        return int(self.tail_weights.shape[0])

    def wheel(self, x) -> Wheel:
        """The wheel of design x."""
        height = x[3] if len(self.variables) == 4 else self.grouser_height
        count = self.grouser_count if (height is not None) else None
        return Wheel(diameter=x[0], width=x[1], grouser_height=height, grouser_count=count)

    def _needs_slope(self) -> bool:
        return self.objective in ("slope", "weighted") or self.epsilon

    def performance(self, x):
        """Every sample's metrics at design x: (`RoverMetrics`, climbable slope or None,
        χ or None), each with a leading sample axis."""
        wheel, slip = self.wheel(x), x[2]

        def one(soil):
            metrics = mission_metrics(self.rover, wheel, soil, slip, self.options)
            slope = max_slope(self.rover, wheel, soil, self.box_upper[2], self.options) if self._needs_slope() else None
            chi = None
            if self.objective == "chi":
                load = self.rover.load(jnp.max(jnp.atleast_1d(self.rover.slope)))
                chi = dw.evaluate(wheel, soil, load, slip, self.yaw, self.options, throw=False).chi
            return metrics, slope, chi
        return jax.vmap(one)(self.soils)

    def constraint_names(self) -> tuple:
        slopes = ROVER_QUANTITIES["slope_deg"].from_model(np.atleast_1d(np.asarray(self.rover.slope)))
        names = [f"{name}@{s:g}deg" for s in slopes for name in MISSION_CONSTRAINTS]
        return tuple(names) + (("min_slope", "max_wheel_mass") if self.epsilon else ())

    def sample_constraints(self, x, performance):
        """(samples, constraints) scaled g <= 0: per slope, −margin/(m g/N),
        T/T_max − 1, θf/80° − 1; then the ε-constraints."""
        metrics, slope, _ = performance
        rover = self.rover
        g = jnp.stack([-metrics.drawbar_pull_margin / rover.weight_per_wheel,
                       metrics.torque / rover.max_torque - 1.0,
                       metrics.theta_f / MAX_ENTRY_ANGLE - 1.0], axis=-1)
        g = g.reshape(g.shape[0], -1)
        if self.epsilon:
            extra = jnp.stack([jnp.broadcast_to((self.min_slope - slope) / 0.1, g.shape[:1]),
                               metrics.wheel_mass / self.max_wheel_mass - 1.0], axis=-1)
            g = jnp.concatenate([g, extra], axis=-1)
        return g

    def sample_objective(self, performance):
        """The quantity maximised, per sample."""
        metrics, slope, chi = performance
        energy = jnp.max(metrics.energy_per_metre, axis=-1)   # on the steepest (costliest) required slope
        if self.objective == "energy":
            return -energy
        if self.objective == "mass":
            return -metrics.wheel_mass
        if self.objective == "slope":
            return slope
        if self.objective == "chi":
            return chi
        parts = jnp.stack([energy, metrics.wheel_mass, -slope], axis=-1) / self.scales
        return -parts @ self.weights

    def goal(self, x, performance):
        """(mean objective over the samples, CVaR of each constraint over the samples)."""
        f = jnp.mean(self.sample_objective(performance))
        g = self.sample_constraints(x, performance)
        tail = jnp.sort(g, axis=0)[::-1]
        return f, self.tail_weights @ tail


@dataclasses.dataclass
class MissionDesign:
    """The outcome of `design`.

    **Fields:**

    - `design`: {"diameter", "width", "slip"[, "grouser_height"]}, SI (all four always:
      a fixed grouser height is reported as it is).
    - `objective`: the mean objective over the samples (as maximised).
    - `constraints`: `{name: CVaR of g}`; `active_constraints`: those at 0 and the bounds reached.
    - `converged`, `status`, `message`, `kkt_residual`, `iterations`, `starts`, `feasible_starts`,
      `converged_starts`.
    - `evaluations`: model evaluations over all starts, each a value and gradient of the
      objective and constraints over every soil sample (`MultiplierLoop.evaluations`; the
      objective's unit at the box centre counts one).
    - `multipliers`, `penalty`: the returned start's λ and μ, for a warm start
      (`design(warm=...)`, `design_together(warm=..., warm_penalty=True)`).
    """

    design: dict
    objective: float
    constraints: dict
    active_constraints: list
    converged: bool
    status: str
    message: str
    kkt_residual: float
    iterations: int
    starts: int
    feasible_starts: int
    evaluations: int
    multipliers: np.ndarray
    converged_starts: int = 0
    penalty: float | None = None


def design(problem: MissionProblem, starts: int = MISSION_STARTS, seed: int = 0, max_outer: int = 25, inner_steps: int = 10,
           progress=None, warm: MissionDesign | None = None) -> MissionDesign:
    """Solve a `MissionProblem` by `optimise`'s multi-start augmented-Lagrangian projected Newton.

    **Arguments:** as `optimise` (`starts`, `seed`, `max_outer`, `inner_steps`, `progress`);
    `warm`: a neighbouring problem's result (the previous point of a front), whose design
    and multipliers λ the first start begins at, instead of the box centre and λ = 0.

    **Returns:** a `MissionDesign`.
    """
    return design_together([problem], starts=starts, seed=seed, max_outer=max_outer, inner_steps=inner_steps,
                           progress=progress, warm=[warm])[0]


def design_together(problems: list, starts: int = 1, seed: int = 0, max_outer: int = 25, inner_steps: int = 10,
                    progress=None, warm: list | None = None, width: int | None = None,
                    hessian: str = "differences", groups: int = 1, warm_penalty: bool = False,
                    targets: tuple = TARGETS) -> list:
    """Solve several `MissionProblem`s of one structure (the same objective, variables,
    slopes and samples; any weights, scales, limits) in one vmapped program: `starts`
    starts each, all run together by `augmented_lagrangian(batched=True)`.

    **Arguments:** as `design`; `warm`: a `MissionDesign` or None for each problem, whose
    design and λ its first start begins at (and its penalty μ too if `warm_penalty`);
    `width`: pad the batch with copies of the last problem to this many problems (so that
    batches of different sizes run one compiled program; the copies' work is not counted);
    `hessian`, `groups`: the inner solve's Hessian and the threads the problems are
    split over (`augmented_lagrangian`; the batch padded to a multiple of `groups`);
    `targets`: where a start is done (`augmented_lagrangian`).

    **Returns:** a `MissionDesign` for each problem.
    """
    count = len(problems)
    width = -(-max(width or count, count) // groups) * groups
    padded = list(problems) + [problems[-1]] * (width - count)
    nvar, names = len(problems[0].variables), problems[0].constraint_names()
    u = np.tile(initial_points(starts, seed, nvar), (len(padded), 1))
    lam0 = np.zeros((len(u), len(names)))
    mu0 = initial_penalties(len(u))
    for k, w in enumerate(warm or []):
        if w is not None:
            lo, hi = np.asarray(problems[k].lower), np.asarray(problems[k].upper)
            u[k * starts] = np.clip((np.array([w.design[v] for v in problems[k].variables]) - lo) / (hi - lo), 0.0, 1.0)
            lam0[k * starts] = w.multipliers
            if warm_penalty and w.penalty is not None:
                mu0[k * starts] = w.penalty
    scales, units = zip(*(mission_scale(p) for p in padded))
    if len(padded) == 1:
        stacked = padded[0]
    else:
        # In NumPy: on the host, a stack of a few numbers is cheaper than a dispatch to JAX.
        stacked = jax.tree.map(lambda *leaves: np.repeat(np.stack([np.asarray(v) for v in leaves]), starts, axis=0),
                               *padded)
    loop = augmented_lagrangian(stacked, u, np.repeat(np.asarray(scales), starts), len(names), max_outer, inner_steps,
                                progress, "design", lam0=lam0, mu0=mu0, batched=len(padded) > 1, hessian=hessian,
                                groups=groups if len(padded) > 1 else 1, targets=targets)
    return [_outcome(problems[k], loop, slice(k * starts, (k + 1) * starts), scales[k], units[k])
            for k in range(count)]


def _outcome(problem: MissionProblem, loop, rows: slice, scale, unit_evaluations: int) -> MissionDesign:
    """The `MissionDesign` of one problem from its starts' `rows` of the loop."""
    names = problem.constraint_names()
    x, f, g, kkt, at_lower, at_upper, lam, mu, done = (a[rows] for a in (
        loop.x, loop.f, loop.g, loop.kkt, loop.at_lower, loop.at_upper, loop.multipliers, loop.penalties, loop.done))
    starts = len(x)
    feasible = np.max(np.maximum(g, 0.0), axis=1) <= FEASIBILITY_TOLERANCE
    k = choose_start(f, g, done, scale)
    active = [n for n, gk, lk in zip(names, g[k], lam[k]) if gk > -1e-6 or lk > 0]
    for j, var in enumerate(problem.variables):
        active += [f"{var}_min"] * bool(at_lower[k, j]) + [f"{var}_max"] * bool(at_upper[k, j])
    d = {v: float(x[k, j]) for j, v in enumerate(problem.variables)}
    d.setdefault("grouser_height", 0.0 if problem.grouser_height is None else float(problem.grouser_height))
    status = "converged" if done[k] else "not converged" if feasible.any() else "infeasible"
    if status == "infeasible":
        worst = names[int(np.argmax(g[k]))]
        message = (f"no design meets every constraint: {worst} is violated by {g[k].max():.3g} (scaled) at the "
                   "least-violating start; widen the boxes, raise max_torque or lower the slopes")
    elif status == "not converged":
        message = f"not converged: KKT residual {float(kkt[k]):.2g} > {KKT_TOLERANCE:g} (the best feasible start)"
    else:
        message = ""
    return MissionDesign(design=d, objective=float(f[k]), constraints=dict(zip(names, map(float, g[k]))),
                         active_constraints=active, converged=bool(done[k]), status=status, message=message,
                         kkt_residual=float(kkt[k]), iterations=int(loop.iterations[rows][k]), starts=starts,
                         feasible_starts=int(feasible.sum()),
                         evaluations=int(loop.evaluations[rows].sum()) + unit_evaluations, multipliers=lam[k],
                         converged_starts=int(np.sum(done)), penalty=float(mu[k]))


def mission_scale(problem: MissionProblem):
    """The objective's unit of the merit and the model evaluations it took: for
    "weighted" the sum of |weights| (each term is already relative to its box-centre
    value, and the weighted sum itself may vanish at the centre; no evaluation), else
    |objective| at the box centre (one)."""
    if problem.objective == "weighted":
        return np.float64(max(float(np.sum(np.abs(np.asarray(problem.weights)))), 1e-12)), 0
    f0, _ = _mission_goal(problem, 0.5 * (problem.lower + problem.upper))
    return np.float64(max(abs(float(f0)), 1e-12)), 1


@jit
def _mission_goal(problem: MissionProblem, x):
    return problem.goal(x, problem.performance(x))


@jit
def mission_goals(problem: MissionProblem, x):
    """(objective, constraints) at many designs (rows of x): grids and checks."""
    return jax.vmap(lambda row: problem.goal(row, problem.performance(row)))(x)


def _metrics_at(rover: Rover, wheel: Wheel, soil: Soil, slip, slip_top, options: Options, yaw):
    metrics = mission_metrics(rover, wheel, soil, slip, options)
    return (metrics, max_slope(rover, wheel, soil, slip_top, options),
            point_turn_moment(rover, wheel, soil, slip, options, yaw))


_nominal_metrics = jit(_metrics_at)


def design_metrics(spec: RoverSpec, problem: MissionProblem, d: dict) -> dict:
    """The mission metrics of design `d` on the nominal soil (JSON floats, the steepest
    required slope's values for the per-slope ones)."""
    x = jnp.array([d[v] for v in problem.variables])
    out = _nominal_metrics(spec.rover, problem.wheel(x), spec.soil, x[2], problem.upper[2], spec.options, problem.yaw)
    return _metrics_row(jax.tree.map(np.asarray, out))


def designs_metrics(spec: RoverSpec, problem: MissionProblem, designs: list, width: int | None = None) -> list:
    """`design_metrics` of several designs of `problem`'s variables in one vmapped call
    (padded with copies of the last design to `width`, so that lists of different lengths
    run one compiled program)."""
    x = np.array([[d[v] for v in problem.variables] for d in designs], np.float64)
    x = np.concatenate([x, np.repeat(x[-1:], max(0, (width or len(x)) - len(x)), axis=0)])
    out = jax.tree.map(np.asarray, _many_nominal_metrics(spec.rover, problem, spec.soil, jnp.asarray(x), spec.options))
    return [_metrics_row(jax.tree.map(lambda a, k=k: a[k], out)) for k in range(len(designs))]


@jit
def _many_nominal_metrics(rover: Rover, problem: MissionProblem, soil: Soil, x, options: Options):
    return jax.vmap(lambda row: _metrics_at(rover, problem.wheel(row), soil, row[2], problem.upper[2], options,
                                                 problem.yaw))(x)


def _metrics_row(out) -> dict:
    metrics, slope, moment = out
    k = int(np.argmax(metrics.energy_per_metre))
    return {"energy_per_metre": float(metrics.energy_per_metre[k]),
            "drawbar_pull_margin": float(np.min(np.asarray(metrics.drawbar_pull_margin))),
            "max_slope_deg": float(_SLOPE.from_model(slope)),
            "wheel_mass": float(metrics.wheel_mass), "torque": float(np.max(np.asarray(metrics.torque))),
            "sinkage_entry_angle_deg": float(np.degrees(np.max(np.asarray(metrics.theta_f)))),
            "point_turn_moment": float(moment)}


@jit
def _sample_metrics(rover: Rover, wheel: Wheel, soils: Soil, slip, slip_top, options: Options):
    def one(soil):
        m = mission_metrics(rover, wheel, soil, slip, options)
        return (jnp.max(m.energy_per_metre), jnp.min(m.drawbar_pull_margin), jnp.max(m.torque),
                max_slope(rover, wheel, soil, slip_top, options))
    return jax.vmap(one)(soils)


def sample_metrics(spec: RoverSpec, problem: MissionProblem, d: dict, soils: Soil) -> dict:
    """Per-sample arrays of energy per metre, the least drawbar-pull margin, the largest
    torque and the climbable slope (deg) of design `d` over the batched `soils`."""
    x = jnp.array([d[v] for v in problem.variables])
    e, margin, torque, slope = _sample_metrics(spec.rover, problem.wheel(x), soils, x[2], problem.upper[2],
                                               spec.options)
    return {"energy_per_metre": np.asarray(e), "drawbar_pull_margin": np.asarray(margin),
            "torque": np.asarray(torque), "max_slope_deg": _SLOPE.from_model(np.asarray(slope))}


def distribution(samples: dict) -> dict:
    """`{metric: {mean, p05, p95}}` of per-sample arrays."""
    return {k: {"mean": float(np.mean(v)), "p05": float(np.quantile(v, 0.05)), "p95": float(np.quantile(v, 0.95))}
            for k, v in samples.items()}
