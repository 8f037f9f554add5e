"""Calibration of the soil to measured wheel tests: one likelihood, its minimum inside the
registry's ranges, the uncertainty of what it finds, and how well it predicts.

The statistical model: each measured value y_rk (row r, output k of `MEASURED_OUTPUTS`)
is the model's f_k(x; wheel_r, W_r, i_r) plus independent Gaussian noise, of standard
deviation σ_rk where the data give it (`<output>_sd` columns), else of one unknown σ_k per
output. With σ_k profiled out of the likelihood and optional Gaussian priors
x_j ~ N(μ_j, s_j²), the fit minimises one objective,

    F(x) = ½ Σ_given ((f − y)/σ)² + Σ_k (ν_k/2) ln S_k(x) + ½ Σ_j ((x_j − μ_j)/s_j)²,

S_k the residual sum of squares of an output whose noise is estimated and ν_k = n_k (1 − p/N)
its share of the N − p degrees of freedom (Box & Draper 1965, the determinant criterion
for independent responses, with each response's degrees of freedom), so that at the
minimum σ̂_k² = S_k/ν_k, the unbiased residual variance.

Each parameter is fitted in a coordinate z with a box [a, b] that lies inside the
registry's range as the loader reads it: z = ln x for a parameter whose range starts at or
above 0 (from 1e-12 of its upper end where the range starts at 0), x otherwise; c2 as the
fraction of 1 − c1 it takes and n1 between −n and its upper end, so that the joint ranges
c1 + c2 < 1 and n + n1 > 0 are boxes too. The box keeps `EDGE` of its width inside each
end: every fitted value, written with repr, loads again. The solve is a projected
Levenberg–Marquardt (`levenberg_marquardt`: a parameter at an end of its box with the
gradient pushing it out is held there) with the model's exact Jacobian, from several
starts at once (vmapped). A value within `BOUND_MARGIN` of its box's width of an end is
`at_bound` there, and named in words.

The covariance of x is the Gauss–Newton one, C = (JᵀWJ + P)⁻¹ with J = ∂f/∂x exact
(forward mode through the implicit entry-angle solve), W = diag(σ⁻²) (σ̂ where estimated)
and P = diag(s⁻²): the posterior covariance of the linearised model.

What the data cannot determine is read from the Fisher matrix of the data alone,
F = JᵀWJ, in units of each parameter's own scale (relative, ln x, for a positive one;
absolute for the others): an eigenvalue λ < 1 is a direction whose standard error
exceeds one unit (100 % for a relative one), and it is named in words.

optimistix is not used for the solve: its least-squares solvers minimise a sum of squares
without bounds, and this objective is neither (the profiled noise makes it a sum of
logarithms; the ranges make it a box-constrained problem whose active ends must be held).

This module is the fit and its solve; the keys and priors asked for are `_fit_inputs`,
the model at the data's rows `_fit_model`, the statistics at the minimum `_fit_stats`, and
the result with its report, figures and soil file `_fit_report`.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

from ..model._params import (
    BOUNDS,
    OPTION_KEYS,
    SOIL_KEYS,
    SOIL_QUANTITIES,
    Options,
    ParameterError,
    Soil,
    given,
    soil_from_vector,
    soil_vector,
)
from ..model._presets import DEFAULT_SOIL
from ..model._settings import build_inputs
from ..model._sources import resolve_inputs
from ..runtime._compile import jit
from ._data import MEASURED_OUTPUTS, TestData, load_data
from ._fit_inputs import (
    check_priors,
    parse_fit,
    parse_prior_soil,
    priors_from_soil,
)
from ._fit_model import _model_rows, _padded, _predict
from ._fit_report import FitResult, _describe_group
from ._fit_stats import (
    _finite_or_none,
    _rms,
    _uncertainty,
    noise_estimates,
    prior_conflicts,
    residual_statistics,
)

# `--fit auto` keeps a set of keys in which every combination has a standard error of at
# most this, in the keys' own scales (relative for a positive key), from the data alone.
AUTO_STANDARD_ERROR = 0.5
DEFAULT_STARTS = 16
# A positive key whose registry range starts at 0 is fitted from this fraction of its upper
# end (of 1 where it has none): ln x needs a finite end, and below it the key is 0 to the
# model's precision.
FLOOR = 1e-12
# Each fitted value stays this fraction of its box's width (in z) inside each end, so that
# it is inside the registry's range after conversion and printing (exp(ln 1e8) > 1e8).
EDGE = 1e-9
# A value within this fraction of its box's width of an end is at that end (`at_bound`).
BOUND_MARGIN = 1e-6
# The joint ranges are kept by this much: c1 + c2 ≤ 1 − JOINT_MARGIN, n + n1 ≥ JOINT_MARGIN.
JOINT_MARGIN = 1e-9
# A minimum: the loop's step below _TOLERANCE, the decrease a Newton step in the free
# directions still promises below _DECREMENT (in units of the log-likelihood, where one
# standard error is ½), no end's gradient pointing inwards by more, and the Gauss–Newton
# Hessian of F in the free directions with no eigenvalue below −_CURVATURE of the largest.
_MAX_STEPS = 256
_TOLERANCE = 1e-8
_DECREMENT = 1e-6
_CURVATURE = 1e-9
# An estimated output's residual sum of squares is floored at ν_k·(this × the RMS of its
# values)²: noise below it is the model's rounding, and ln S_k stays finite.
_NOISE_FLOOR = 1e-9
# A positive parameter fitted below this fraction of its start has collapsed to 0.
_COLLAPSED = 1e-6
_ROW_BUCKET = 8        # rows padded to a multiple of this: designs of similar size share one program
_START_SPREAD_LOG = 1.0   # sd of the random starts in z = ln x (a factor ~2.7)
_START_SPREAD_LINEAR = 0.15   # as a fraction of the box for the others
CROSS_VALIDATION_GROUPS = {
    "wheel": ("diameter", "width", "grouser_height", "grouser_count"),
    "load": ("load",),
    "slip_angle": ("slip_angle_deg",),
    "grouser_height": ("grouser_height",),
    "curve": None,     # every input but the slip: one curve of the figure
    "row": (),         # each row alone
}


# --- the parameter coordinates ----------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class Coordinate:
    """How one fitted parameter x follows from its coordinate z (static: hashable).

    `kind` "plain": x = e^z (`log`, a range starting at or above 0) or x = z; "c2":
    c2 = (1 − c1 − JOINT_MARGIN)·e^z, z ≤ 0 (c1 fitted or fixed); "n1":
    n1 = lo + (hi − lo)·z, z in [0, 1], lo = −n + JOINT_MARGIN, hi n1's upper end. The box
    of z is `box`; inside it every x is inside its range and the joint ranges.
    """

    key: str
    log: bool
    kind: str = "plain"

    @classmethod
    def of(cls, key: str) -> Coordinate:
        if key == "c2":
            return cls(key, True, "c2")
        if key == "n1":
            return cls(key, False, "n1")
        return cls(key, SOIL_QUANTITIES[key].bound.lo >= 0)

    def ends(self, fixed: dict) -> tuple:
        """The registry's ends of z (before `EDGE`), given the values `fixed` of the keys
        that are not fitted (c1's upper end is 1 − c2 when c2 is fixed, n's lower end
        −n1 when a negative n1 is fixed)."""
        if self.kind == "c2":
            return math.log(FLOOR), 0.0
        if self.kind == "n1":
            return 0.0, 1.0
        bound = BOUNDS[self.key]
        lo, hi = bound.lo, bound.hi
        if self.key == "c1" and "c2" in fixed:
            hi = min(hi, 1.0 - fixed["c2"] - JOINT_MARGIN)
        if self.key == "n" and fixed.get("n1") is not None:
            lo = max(lo, -fixed["n1"] + JOINT_MARGIN)
        if not self.log:
            return lo, hi
        lo = lo if lo > 0 else FLOOR * (hi if math.isfinite(hi) else 1.0)
        return math.log(lo), math.log(hi) if math.isfinite(hi) else math.inf

    def box(self, fixed: dict) -> tuple:
        """[a, b]: `ends` with `EDGE` of the width kept inside each finite end."""
        lo, hi = self.ends(fixed)
        width = hi - lo if math.isfinite(hi - lo) else max(abs(lo), abs(hi) if math.isfinite(hi) else 0.0, 1.0)
        a = lo + EDGE * width if math.isfinite(lo) else lo
        b = hi - EDGE * width if math.isfinite(hi) else hi
        return a, b

    def side(self, side: str, fixed: dict) -> str:
        """An end in words: "the upper end of its range, 1e+08"."""
        if self.kind == "c2":
            return ("its lower end, 0" if side == "lower" else
                    "the upper end of its joint range: c1 + c2 reaches 1")
        if self.kind == "n1":
            return ("the lower end of its joint range: n + n1 reaches 0" if side == "lower"
                    else f"its upper end, {BOUNDS['n1'].hi:g}")
        lo, hi = self.ends(fixed)
        if side == "lower":
            value = math.exp(lo) if self.log else lo
            zero = self.log and BOUNDS[self.key].lo == 0 and not (self.key == "n" and "n1" in fixed)
            return ("its lower end, 0 (fitted down to {:.3g})".format(value) if zero
                    else f"its lower end, {value:.6g}")
        value = math.exp(hi) if self.log else hi
        joint = self.key == "c1" and "c2" in fixed
        return (f"the upper end of its joint range: c1 + c2 reaches 1 (c2 = {fixed['c2']:g})" if joint
                else f"its upper end, {value:.6g}")

    @property
    def scale_name(self) -> str:
        """How a direction's component is read: relative (ln x) or absolute."""
        return f"ln {self.key}" if self.log else self.key


def _fixed_values(base: Soil, keys) -> dict:
    """The values (user units) of the joint-range partners that are not fitted."""
    out = {}
    for key in ("c1", "c2", "n", "n1"):
        if key not in keys:
            value = getattr(base, SOIL_QUANTITIES[key].name)
            out[key] = None if value is None else float(SOIL_QUANTITIES[key].from_model(np.asarray(value)))
    return out


def _to_x(z, coordinates, base: Soil):
    """x (user units, φ in degrees) at z: traceable. The joint partners (c1 of c2, n of n1)
    are the fitted ones where they are fitted, else the base soil's."""
    index = {c.key: j for j, c in enumerate(coordinates)}
    xs = [None] * len(coordinates)
    for j, c in enumerate(coordinates):
        if c.kind == "plain":
            xs[j] = jnp.exp(z[j]) if c.log else z[j]

    def current(key):
        return xs[index[key]] if key in index else getattr(base, key)

    for j, c in enumerate(coordinates):
        if c.kind == "c2":
            xs[j] = (1.0 - current("c1") - JOINT_MARGIN) * jnp.exp(z[j])
        elif c.kind == "n1":
            lo = -current("n") + JOINT_MARGIN
            xs[j] = lo + (BOUNDS["n1"].hi - lo) * z[j]
    return jnp.stack(xs)


def _to_z(x, coordinates, fixed: dict, boxes) -> np.ndarray:
    """z at x (the inverse of `_to_x`), clipped into the boxes."""
    values = dict(zip((c.key for c in coordinates), x))
    values = {**{k: v for k, v in fixed.items() if v is not None}, **values}
    z = []
    for c, value, (a, b) in zip(coordinates, x, boxes):
        if c.kind == "c2":
            room = 1.0 - values["c1"] - JOINT_MARGIN
            t = math.log(value / room) if value > 0 and room > 0 else -math.inf
        elif c.kind == "n1":
            lo = -values["n"] + JOINT_MARGIN
            t = (value - lo) / (BOUNDS["n1"].hi - lo)
        else:
            t = (math.log(value) if value > 0 else -math.inf) if c.log else value
        z.append(min(max(t, a), b))
    return np.array(z)


def too_few(count: int, p: int, where: str, what: str = "") -> ParameterError | None:
    """The one rule on the amount of data, stated once: a fit needs more measured values
    than fitted parameters — in all, and of each output whose noise it estimates (with as
    many, one output's residuals could vanish and its estimated noise with them)."""
    if count > p:
        return None
    return ParameterError(f"{where}: {count} measured values{what} for {p} fitted parameters; a fit needs more "
                          "measured values than fitted parameters (in all, and of each output whose noise it "
                          "estimates: give its _sd column or measure more)")


# --- the compiled solve -----------------------------------------------------------------


def levenberg_marquardt(fn, objective, z0, lo, hi, max_steps: int = _MAX_STEPS, tolerance: float = _TOLERANCE):
    """Minimise F(r(z)) over the box lo ≤ z ≤ hi by a projected Levenberg–Marquardt, for
    an objective whose Gauss–Newton model is ½ Σ c_i r_i² (weights c from `objective`).

    Each step holds the coordinates at an end whose gradient points out of the box, solves
    (H + λ·diag(H)) δ = −g in the others (H = Jᵀ diag(c) J, g = Jᵀ(c·r); Marquardt's
    scaling), clips z + δ into the box and keeps it if it lowers F; λ follows the ratio ρ of
    the actual to the predicted decrease (Nielsen's rule: λ·max(1/3, 1 − (2ρ − 1)³) on
    success, ×ν with ν doubling on failure). The residual and its Jacobian come from one
    forward-mode pass (`jax.jacfwd`) at each trial point, so that the model appears once in
    the compiled loop. Stops: a step (kept or not) below `tolerance`·(1 + |z|) in the max
    norm, or a projected gradient that vanishes to rounding.

    **Arguments:** `fn(z) -> (r, aux)`; `objective(r, aux) -> (F, c)` (F = inf where the
    model has no answer); `z0`, the start; `lo`, `hi`: the box; `max_steps`; `tolerance`.

    **Returns:** `dict(z, r, jac, aux, cost, steps, converged, first_aux)`: the last kept
    point, its residual, Jacobian ∂r/∂z, auxiliary output and F, and the auxiliary output at
    `z0`.
    """
    def with_residual(v):
        r, aux = fn(v)
        return r, (r, aux)

    def evaluate(z):
        jac, (r, aux) = jax.jacfwd(with_residual, has_aux=True)(z)
        return r, jac, aux

    r0, aux0 = jax.tree.map(lambda s: jnp.zeros(s.shape, s.dtype), jax.eval_shape(fn, z0))
    state = dict(z=z0, r=r0, jac=jnp.zeros(r0.shape + z0.shape), aux=aux0, first_aux=aux0, cost=jnp.asarray(jnp.inf),
                 c=jnp.zeros_like(r0), trial=z0, predicted=jnp.asarray(jnp.inf), damping=jnp.asarray(1e-3),
                 growth=jnp.asarray(2.0), steps=jnp.asarray(0), converged=jnp.asarray(False))

    def body(s):
        r, jac, aux = evaluate(s["trial"])
        trial_aux = aux
        cost, c = objective(r, aux)
        first = s["steps"] == 0
        accept = jnp.isfinite(cost) & (cost < s["cost"])
        rho = jnp.where(first | (s["predicted"] <= 0), 0.5, (s["cost"] - cost) / s["predicted"])
        small_step = jnp.max(jnp.abs(s["trial"] - s["z"])) <= tolerance * (1.0 + jnp.max(jnp.abs(s["z"])))
        damping = jnp.where(accept, s["damping"] * jnp.maximum(1 / 3, 1 - (2 * rho - 1) ** 3),
                            s["damping"] * s["growth"])
        growth = jnp.where(accept, 2.0, 2.0 * s["growth"])
        kept = jax.tree.map(lambda a, b: jnp.where(accept, a, b), (s["trial"], r, jac, aux, cost, c),
                            (s["z"], s["r"], s["jac"], s["aux"], s["cost"], s["c"]))
        z, r, jac, aux, cost, c = kept
        g = jac.T @ (c * r)
        h = jac.T @ (c[:, None] * jac)
        free = ~(((z <= lo) & (g > 0)) | ((z >= hi) & (g < 0)))
        both = free[:, None] & free[None, :]
        hf = jnp.where(both, h, 0.0) + jnp.diag(jnp.where(free, 0.0, 1.0))
        gf = jnp.where(free, g, 0.0)
        scale = jnp.maximum(jnp.diag(hf), 1e-12 * jnp.max(jnp.diag(hf)) + 1e-300)
        delta = -jnp.linalg.solve(hf + damping * jnp.diag(scale), gf)
        trial = jnp.clip(z + jnp.where(jnp.isfinite(delta), delta, 0.0), lo, hi)
        d = trial - z
        flat = jnp.max(jnp.abs(gf)) <= 1e-14 * (1.0 + jnp.abs(cost))
        return dict(z=z, r=r, jac=jac, aux=aux, c=c,
                    first_aux=jax.tree.map(lambda a, b: jnp.where(first, a, b), trial_aux, s["first_aux"]),
                    cost=cost, trial=trial, predicted=-(g @ d + 0.5 * d @ h @ d), damping=damping,
                    growth=growth, steps=s["steps"] + 1,
                    converged=((small_step & ~first) | flat) & jnp.isfinite(cost))

    def going(s):
        return ~s["converged"] & (s["steps"] < max_steps) & (s["damping"] < 1e16)

    end = jax.lax.while_loop(going, body, state)
    return {k: end[k] for k in ("z", "r", "jac", "aux", "cost", "c", "steps", "converged", "first_aux")}


@jit(static_argnames=("keys", "coordinates"))
def _solve(z_starts, use, problem, base, options, keys, coordinates):
    """The projected Levenberg–Marquardt of F in every lane at once (vmapped): lane l from
    `z_starts[l]` on the rows `use[l]` (1: in the objective; cross-validation leaves a
    group out). At each end point: F, the predictions at every row, their status, the exact
    Jacobian ∂f/∂x at the measured cells, the gradient and Gauss–Newton Hessians of F in z,
    each estimated output's scaled residual sum of squares and ν, and the status at the
    start."""
    rows, observed, weight, estimated, prior_mean, prior_weight, lo, hi, scale = problem
    outputs = len(MEASURED_OUTPUTS)
    measured = weight > 0
    p = len(keys)

    def lane(z0, use_rows):
        cells = measured & (use_rows[:, None] > 0)
        count = jnp.sum(cells)
        n_k = jnp.sum(jnp.where(estimated[None, :], cells, False), axis=0)
        nu = n_k * (1.0 - p / jnp.maximum(count, 1))
        floor = jnp.maximum(nu, 1.0) * _NOISE_FLOOR**2
        kind_cells = jnp.where(cells & estimated[None, :], jnp.arange(outputs)[None, :], jnp.where(cells, -1, -2))
        kind = jnp.concatenate([kind_cells.ravel(), jnp.where(prior_weight > 0, -1, -2)])
        onehot = (kind[:, None] == jnp.arange(outputs)[None, :]).astype(jnp.float64)
        square = (kind == -1).astype(jnp.float64)

        def fn(z):
            x = _to_x(z, coordinates, base)
            pred, status = _predict(x, base, options, rows, keys)
            r = jnp.where(cells, (pred - observed) * weight, 0.0)
            usable = jnp.all(jnp.where(cells, (status == 0)[:, None] & jnp.isfinite(pred), True))
            prior = jnp.where(prior_weight > 0, (x - prior_mean) * prior_weight, 0.0)
            return jnp.concatenate([jnp.where(usable, r, 0.0).ravel(), prior]), (x, pred, status, usable)

        def parts(r):
            sums = onehot.T @ r**2 + floor
            log_term = jnp.where(nu > 0, 0.5 * nu * jnp.log(sums), 0.0)
            cost = 0.5 * jnp.sum(square * r**2) + jnp.sum(log_term)
            c = square + onehot @ jnp.where(nu > 0, nu / sums, 0.0)
            return cost, c, sums

        def objective(r, aux):
            cost, c, _ = parts(r)
            return jnp.where(aux[3] & jnp.isfinite(cost), cost, jnp.inf), c

        end = levenberg_marquardt(fn, objective, z0, lo, hi)
        x, pred, status, usable = end["aux"]
        r, jac = end["r"], end["jac"]
        _, c, sums = parts(r)
        g = jac.T @ (c * r)
        h = jac.T @ (c[:, None] * jac)
        per_output = jac.T @ (onehot * r[:, None])          # (p, outputs): ∂S_k/∂z / 2
        h_full = h - per_output @ jnp.diag(jnp.where(nu > 0, 2 * nu / sums**2, 0.0)) @ per_output.T
        dx_dz = jax.jacfwd(lambda v: _to_x(v, coordinates, base))(end["z"])
        jac_cells = jac[: weight.size].reshape(weight.shape + (p,))
        jac_cells = jnp.where(cells[..., None], jac_cells / jnp.where(measured, weight, 1.0)[..., None], 0.0)
        jac_x = jac_cells @ jnp.linalg.inv(dx_dz)
        return dict(x=x, z=end["z"], cost=end["cost"], success=end["converged"], steps=end["steps"], pred=pred,
                    status=status, jac=jac_x, gradient=g, hessian=h, hessian_full=h_full,
                    sums=(sums - floor) * scale**2, nu=nu, start_status=end["first_aux"][2])

    return jax.vmap(lane)(z_starts, use)


# --- the fit ----------------------------------------------------------------------------

def _inputs(soil, settings):
    """(base soil, options, inputs with sources) from a preset, file or Soil and `settings`."""
    if isinstance(soil, Soil):
        base, options = build_inputs(settings, soil)
        inputs = {k: {"value": float(SOIL_QUANTITIES[k].from_model(np.asarray(given(getattr(base, SOIL_QUANTITIES[k].name))))),
                      "source": "Soil"} for k in SOIL_KEYS}
        _, _, defaults = resolve_inputs(DEFAULT_SOIL, {k: v for k, v in (settings or {}).items() if k in OPTION_KEYS})
        inputs.update({k: defaults[k] for k in OPTION_KEYS})
        return base, options, inputs
    return resolve_inputs(soil, settings)


def _starts(x0, coordinates, fixed, boxes, starts: int, seed: int) -> np.ndarray:
    """`starts` points in z: the base soil first (clipped into the boxes), then random ones
    around it, kept 2 % of each box's width inside its ends."""
    rng = np.random.default_rng(seed)
    z0 = _to_z(x0, coordinates, fixed, boxes)
    out = [z0]
    for _ in range(starts - 1):
        z = []
        for c, value, (a, b) in zip(coordinates, z0, boxes):
            width = b - a if math.isfinite(b - a) else 10.0
            spread = _START_SPREAD_LOG if c.log else _START_SPREAD_LINEAR * min(width, 10.0)
            inner = 0.02 * width
            z.append(min(max(value + spread * rng.standard_normal(), a + inner), b - inner))
        out.append(z)
    return np.array(out)


def _status_error(data: TestData, row: int, status: int, where: str) -> ParameterError:
    from ..model._contact import Status

    load = data.inputs["load"][row]
    if status == Status.SINKS_PAST_AXLE:
        return ParameterError(f"{data.where(row)}, column load: at {where} the wheel sinks past its axle under "
                              f"{load:g} N (theta_f reaches 90 deg); remove the row, or start from a firmer soil "
                              "(--soil, --set)")
    return ParameterError(f"{data.where(row)}: at {where} {Status(status).message}; remove the row, or start from "
                          "a soil nearer the data (--soil, --set)")


def _check_amount(table: TestData, use: np.ndarray, p: int, where: str) -> None:
    """`too_few` over the rows `use`: in all, and per output whose noise is estimated."""
    cells = table.measured & use[:, None]
    error = too_few(int(cells.sum()), p, where)
    if error:
        raise error
    for j, k in enumerate(MEASURED_OUTPUTS):
        if cells[:, j].any() and not np.isfinite(table.sd[:, j]).any():
            error = too_few(int(cells[:, j].sum()), p, where, f" of {k} (its noise is estimated)")
            if error:
                raise error


def _cv_labels(table: TestData, by: str) -> tuple[np.ndarray, list]:
    """`(labels, names)`: each row's group for `--cross-validate BY`, and each group in words."""
    if by not in CROSS_VALIDATION_GROUPS:
        raise ParameterError(f"--cross-validate groups by one of {', '.join(CROSS_VALIDATION_GROUPS)}, got {by!r}")
    columns = CROSS_VALIDATION_GROUPS[by]
    if columns is None:
        columns = tuple(k for k in table.inputs if k != "slip")
    if by == "row":
        keys = [(r,) for r in range(table.rows)]
        names = [f"row {r + 1}" for r in range(table.rows)]
    else:
        present = tuple(k for k in columns if k in table.inputs)
        if not present:
            raise ParameterError(f"--cross-validate {by}: {table.source} has no {' or '.join(columns)} column")
        keys = [tuple(float(table.inputs[k][r]) for k in present) for r in range(table.rows)]
        names = None
    order = list(dict.fromkeys(keys))
    labels = np.array([order.index(k) for k in keys])
    if names is None:
        names = [_describe_group(table, g, present) for g in order]
    if len(order) < 2:
        raise ParameterError(f"--cross-validate {by}: {table.source} has one {by} only ({names[0]}); leaving it "
                             "out leaves nothing to fit")
    return labels, names


class _Problem:
    """The arrays of one fit's objective, made once for every set of keys it runs."""

    def __init__(self, table: TestData, base: Soil, options: Options, keys: tuple, priors: dict):
        self.table, self.base, self.options, self.keys, self.priors = table, base, options, keys, priors
        self.coordinates = tuple(Coordinate.of(k) for k in keys)
        self.fixed = _fixed_values(base, keys)
        self.boxes = [c.box(self.fixed) for c in self.coordinates]
        for c, (a, b) in zip(self.coordinates, self.boxes):
            if not a < b:
                raise ParameterError(f"{c.key} cannot be fitted: its range is empty with the other keys as given "
                                     f"({', '.join(f'{k} = {v:g}' for k, v in self.fixed.items() if v is not None)})")
        self.bucket = -(-table.rows // _ROW_BUCKET) * _ROW_BUCKET
        measured = table.measured
        self.estimated = np.array([measured[:, j].any() and not np.isfinite(table.sd[:, j]).any()
                                   for j in range(len(MEASURED_OUTPUTS))])
        # An estimated output's residuals are scaled by the RMS of its values: ln S_k moves
        # by a constant, the minimum stays, and a value of 1e308 does not overflow.
        scale = np.ones(len(MEASURED_OUTPUTS))
        for j in np.flatnonzero(self.estimated):
            scale[j] = _rms(table.values[measured[:, j], j]) or 1.0
        self.scale = scale
        weight = np.where(np.isfinite(table.sd), 1.0 / np.where(np.isfinite(table.sd), table.sd, 1.0), 0.0)
        weight[:, self.estimated] = np.where(measured[:, self.estimated], 1.0 / scale[self.estimated], 0.0)
        self.weight = weight
        self.prior_mean = np.array([priors.get(k, (0.0, 1.0))[0] for k in keys])
        self.prior_weight = np.array([1.0 / priors[k][1] if k in priors else 0.0 for k in keys])
        self.arrays = (_model_rows(table.inputs, self.bucket),
                       jnp.asarray(_padded(np.nan_to_num(table.values), self.bucket, 0.0)),
                       jnp.asarray(_padded(weight, self.bucket, 0.0)), jnp.asarray(self.estimated),
                       jnp.asarray(self.prior_mean), jnp.asarray(self.prior_weight),
                       jnp.asarray([a for a, _ in self.boxes]), jnp.asarray([b for _, b in self.boxes]),
                       jnp.asarray(scale))

    def solve(self, z_starts: np.ndarray, use: np.ndarray) -> dict:
        use = _padded(use.astype(float), self.bucket, 0.0)
        out = _solve(jnp.asarray(z_starts), jnp.asarray(np.broadcast_to(use, (len(z_starts), self.bucket))),
                     self.arrays, self.base, self.options, self.keys, self.coordinates)
        return jax.tree.map(np.asarray, out)


def _minimum_check(out: dict, best: int, problem: _Problem) -> tuple[dict, list, list]:
    """`(at_bound, failures, pushed)` at lane `best`: each key's end (or None), what keeps
    the point from being a minimum (sentences; empty: a minimum), and whether the data push
    each key at an end out of its range (the gradient points out)."""
    z, g = out["z"][best], out["gradient"][best]
    h, h_full = out["hessian"][best], out["hessian_full"][best]
    lo, hi = (np.array(v) for v in zip(*problem.boxes))
    width = np.where(np.isfinite(hi - lo), hi - lo, np.maximum(np.abs(lo), 1.0))
    near_lo = z - lo <= BOUND_MARGIN * width
    near_hi = np.isfinite(hi) & (hi - z <= BOUND_MARGIN * width)
    at_bound = {k: "lower" if a else "upper" if b else None for k, a, b in zip(problem.keys, near_lo, near_hi)}
    curvature = np.maximum(np.diag(h), 1e-300)
    promise = g**2 / (2 * curvature)
    pushed = (near_lo & (g > 0)) | (near_hi & (g < 0))
    failures = []
    if not out["success"][best]:
        failures.append(f"the solve stopped after {int(out['steps'][best])} steps without meeting its tolerance")
    inward = (near_lo & (g < 0)) | (near_hi & (g > 0))
    for j in np.flatnonzero(inward & (promise > _DECREMENT)):
        failures.append(f"{problem.keys[j]} is held at an end though moving it inwards lowers the objective")
    free = ~(near_lo | near_hi)
    if free.any():
        hf, gf = h[np.ix_(free, free)], g[free]
        decrement = 0.5 * float(gf @ np.linalg.pinv(hf, rcond=1e-12) @ gf)
        if not decrement <= _DECREMENT:
            failures.append(f"a Newton step would still lower the objective by {decrement:.2g} (tolerance "
                            f"{_DECREMENT:g})")
        eig = np.linalg.eigvalsh(0.5 * (h_full[np.ix_(free, free)] + h_full[np.ix_(free, free)].T))
        if eig.min() < -_CURVATURE * max(float(np.abs(eig).max()), 1e-300):
            failures.append("the objective curves downwards along a free direction (a saddle, not a minimum)")
    return at_bound, failures, pushed


def _fit_once(problem: _Problem, inputs: dict, starts: int, seed: int, notes: list) -> FitResult:
    """One fit of `problem.keys`: the multistart solve, the checks of its minimum and the
    statistics at it."""
    table, keys, coordinates = problem.table, problem.keys, problem.coordinates
    count = table.count
    x0 = soil_vector(problem.base, keys)
    z_starts = _starts(x0, coordinates, problem.fixed, problem.boxes, starts, seed)
    out = problem.solve(z_starts, np.ones(table.rows, bool))
    start_status = out["start_status"][0, : table.rows]
    bad = np.flatnonzero(start_status != 0)
    if bad.size:
        raise _status_error(table, int(bad[0]), int(start_status[bad[0]]), "the starting soil")
    cost = np.where(np.isfinite(out["cost"]), out["cost"], np.inf)
    if not np.isfinite(cost).any():
        j = np.unravel_index(np.nanargmax(np.abs(np.where(table.measured, table.values, 0.0))), table.values.shape)
        raise ParameterError(f"{table.where(int(j[0]))}, column {MEASURED_OUTPUTS[j[1]]}: the fit's objective "
                             f"is not finite at any start (the value {float(table.values[j])!r} overflows its square)")
    # Lanes within _DECREMENT of the lowest F are the same minimum to the data (a valley
    # along which only a combination is determined): of those, the one with the fewest
    # keys at an end of their range.
    lo, hi = (np.array(v) for v in zip(*problem.boxes))
    width = np.where(np.isfinite(hi - lo), hi - lo, np.maximum(np.abs(lo), 1.0))
    log = np.array([c.log and c.kind == "plain" for c in coordinates])
    collapsed = log & (out["x"] < _COLLAPSED * np.where(x0 > 0, x0, np.inf))
    ends = np.sum((out["z"] - lo <= BOUND_MARGIN * width) | (hi - out["z"] <= BOUND_MARGIN * width) | collapsed,
                  axis=1)
    tied = np.flatnonzero(cost <= cost.min() + _DECREMENT)
    best = int(tied[np.lexsort((cost[tied], ends[tied]))[0]])
    status = out["status"][best, : table.rows]
    bad = np.flatnonzero(status != 0)
    if bad.size:
        raise _status_error(table, int(bad[0]), int(status[bad[0]]), "the fitted soil")
    x = out["x"][best]
    at_bound, failures, pushed = _minimum_check(out, best, problem)

    pred = out["pred"][best, : table.rows]
    noise, weight = noise_estimates(table, problem.estimated, problem.weight, out["nu"][best], out["sums"][best])
    jac = out["jac"][best, : table.rows]            # ∂f/∂x: (rows, outputs, p)
    scale = np.array([abs(v) if c.log else 1.0 for v, c in zip(x, coordinates)])
    with np.errstate(over="ignore", invalid="ignore"):
        fisher = np.einsum("rk,rkp,rkq->pq", weight**2, jac * scale, jac * scale)
    covariance, correlation, stderr, sentences = _uncertainty(fisher, problem.prior_weight, x, coordinates)
    # A positive parameter that ran off towards 0 inside its box: its ln-scale covariance
    # says nothing about how large it might be (a linearisation at the end of a valley).
    for c, value, start, side in zip(coordinates, x, x0, at_bound.values()):
        if c.log and c.kind == "plain" and side is None and value < _COLLAPSED * start:
            sentences.append(f"{c.key} runs to 0 ({value:.3g}, from {start:.3g} at the start): these data are "
                             f"explained as well or better without it, and its standard error holds only near 0")

    residuals, lack = residual_statistics(table, pred, problem.estimated, noise)

    bounds = []
    for j, (c, side) in enumerate(zip(coordinates, at_bound.values())):
        if side is None:
            continue
        where = c.side(side, problem.fixed)
        zero = side == "lower" and c.log and c.kind != "c2" and BOUNDS[c.key].lo == 0
        if zero:
            why = "these data are explained as well or better without it"
        elif pushed[j]:
            why = "the data push it past what the range allows"
        else:
            why = "it sits at the end, where the data put it"
        bounds.append(f"{c.key} is at {where}: {why}; its standard error holds on one side only")

    conflicts = prior_conflicts(problem.priors, keys, x)
    advice = ("try more --starts, a start nearer the data (--soil, --set), priors on the keys the data do not "
              "determine (--prior, --prior-soil), or fewer keys (--fit auto)")
    if failures:
        message = "; ".join(failures) + ": the values are the best found, not a minimum; " + advice
    elif lack:
        message = ("the solve converged, but the model does not follow these data: " + "; ".join(lack)
                   + (f" (at an end of its range: {', '.join(k for k, s in at_bound.items() if s)})"
                      if any(at_bound.values()) else "")
                   + ": no soil in the ranges fits them; check the columns, their units and signs")
    else:
        message = "converged"
    fitted = soil_from_vector(jnp.asarray(x), problem.base, keys)
    values = {k: float(v) for k, v in zip(keys, x)}
    inputs = {**inputs, **{k: {"value": values[k], "source": f"fit to {table.source}"} for k in keys}}
    with np.errstate(over="ignore", invalid="ignore"):
        r = np.where(weight > 0, (pred - np.nan_to_num(table.values)) * weight, 0.0)
        chi2 = float(np.sum(r**2) + np.sum(((x - problem.prior_mean) * problem.prior_weight) ** 2))
    return FitResult(
        keys=keys, values=values, stderr={k: float(s) for k, s in zip(keys, stderr)}, covariance=covariance,
        correlation=correlation, unidentifiable=sentences, residuals=residuals, noise=noise,
        converged=not failures, message=message, starts=starts, iterations=int(out["steps"][best]),
        chi_squared=chi2, measurements=count, soil=fitted, options=problem.options, inputs=inputs, data=table,
        predictions=pred, priors=dict(problem.priors), at_bound=at_bound, bounds=bounds, follows_data=not lack,
        prior_conflicts=conflicts, notes=list(notes),
        internal={"problem": problem, "z": out["z"][best], "fisher": fisher})


def _cross_validation(result: FitResult, by: str, labels: np.ndarray, names: list, starts: int) -> tuple[dict, np.ndarray]:
    """Leave each group out in turn, refit from the full fit's point (every fold a lane of
    one vmapped solve), predict the group left out."""
    problem, table = result.internal["problem"], result.data
    groups = len(names)
    lanes = starts if groups <= starts else -(-groups // _ROW_BUCKET) * _ROW_BUCKET
    folds = [min(g, groups - 1) for g in range(lanes)]
    use = np.array([labels != g for g in folds])
    z = np.repeat(result.internal["z"][None], lanes, axis=0)
    padded = np.zeros((lanes, problem.bucket))
    padded[:, : table.rows] = use
    out = jax.tree.map(np.asarray, _solve(jnp.asarray(z), jnp.asarray(padded), problem.arrays, problem.base,
                                          problem.options, problem.keys, problem.coordinates))
    held = np.full(table.values.shape, np.nan)
    per_group = []
    for g in range(groups):
        rows = labels == g
        pred = out["pred"][g, : table.rows]
        ok = out["status"][g, : table.rows] == 0
        held[rows & ok] = pred[rows & ok]
        rms = {}
        for j, k in enumerate(MEASURED_OUTPUTS):
            if k not in result.residuals:
                continue
            m = rows & table.measured[:, j]
            rms[k] = _finite_or_none(_rms(held[m, j] - table.values[m, j])) if m.any() else None
        per_group.append({"group": names[g], "rows": int(rows.sum()),
                          "converged": bool(out["success"][g] and np.isfinite(out["cost"][g])),
                          "prediction_rms": rms})
    outputs = {}
    for j, k in enumerate(MEASURED_OUTPUTS):
        if k not in result.residuals:
            continue
        m = table.measured[:, j] & np.isfinite(held[:, j])
        err = held[m, j] - table.values[m, j]
        outputs[k] = {"prediction_rms": _rms(err), "prediction_bias": float(np.mean(err)) if err.size else math.nan,
                      "fit_rms": result.residuals[k]["rms"], "noise_sd": result.noise[k]["sd"],
                      "predicted": int(m.sum()), "measured": int(table.measured[:, j].sum())}
    return {"by": by, "groups": per_group, "outputs": outputs}, held


def _choose(result: FitResult) -> dict:
    """The keys of `result` that `--fit auto` drops, with the reason: those at an end of
    their range, then, one at a time, the largest component of the least determined
    direction of the data's Fisher matrix among the rest (in the keys' own scales), until
    every direction has a standard error of at most `AUTO_STANDARD_ERROR`."""
    keys, fisher = list(result.keys), result.internal["fisher"]
    coordinates = result.internal["problem"].coordinates
    drop = {k: f"the data put it at {coordinates[keys.index(k)].side(s, result.internal['problem'].fixed)}"
            for k, s in result.at_bound.items() if s}
    kept = [k for k in keys if k not in drop]
    while kept:
        index = [keys.index(k) for k in kept]
        lam, vec = np.linalg.eigh(np.nan_to_num(fisher[np.ix_(index, index)]))
        if lam[0] >= AUTO_STANDARD_ERROR**-2:
            break
        v = vec[:, 0]
        j = int(np.argmax(np.abs(v)))
        others = [kept[i] for i in np.argsort(-np.abs(v)) if i != j and abs(v[i]) >= 0.1][:3]
        se = 1 / math.sqrt(lam[0]) if lam[0] > 0 else math.inf
        drop[kept[j]] = (f"{'with ' + ', '.join(others) + ' ' if others else ''}the data leave a combination "
                         f"dominated by it with a standard error of {se:.2g} in its own scale (threshold "
                         f"{AUTO_STANDARD_ERROR:g})")
        kept.pop(j)
    return drop


def fit(data, fit, *, soil=DEFAULT_SOIL, settings: dict | None = None, priors: dict | None = None,
        prior_soil=None, starts: int = DEFAULT_STARTS, seed: int = 0, cross_validate: str | None = None) -> FitResult:
    """Fit soil parameters to measured wheel tests, with standard errors and correlations.

    Minimises one objective, the negative log-likelihood with each estimated noise profiled
    out and the priors added (see the module's docstring), by a projected Levenberg–Marquardt
    with the exact Jacobian inside the registry's ranges, from `starts` starts at once.

    **Arguments:**

    - `data`: a CSV path, a mapping of columns (dict, DataFrame) or a `TestData`: one row
      per measurement, columns diameter, width, load, slip (SI), optionally
      grouser_height, grouser_count, slip_angle_deg (`OPTIONAL_INPUT_COLUMNS`), any of
      the measured outputs (empty or NaN: not measured) and optionally `<output>_sd`.
    - `fit`: the keys to fit (a list or a comma-separated string; `FIT_KEYS`), or `"auto"`
      (`"auto:KEY,KEY"`): the largest set of `AUTO_CANDIDATES` (those keys) the data
      determine, the others fixed at the given soil (`FitResult.auto` says why).
    - `soil`: the starting soil: a preset name, a soil TOML file or a `Soil`.
    - `settings`: `--set` values (soil keys, options; angles in degrees) over `soil`.
    - `priors`: `{key: (mean, sd)}` Gaussian priors on fitted keys (φ in degrees).
    - `prior_soil`: `"FILE.toml:REL_SD"` or `(file, rel_sd)`: a prior on every fitted key
      the file gives (`priors_from_soil`); `priors` override it key by key.
    - `starts`: number of starts (the first is the starting soil); `seed`: of the others.
    - `cross_validate`: leave one group out and predict it, grouping by one of
      `CROSS_VALIDATION_GROUPS` (wheel, load, slip_angle, grouser_height, curve, row).

    **Returns:** a `FitResult`. `ParameterError` (naming the row and column, or the
    argument) for bad data, unknown keys, bad priors, too few measurements (`too_few`), or
    a row that sinks the wheel past its axle at the start or at the fit.
    """
    table = load_data(data)
    keys, auto = parse_fit(fit)
    if not (isinstance(starts, int) and 1 <= starts <= 1024):
        raise ParameterError(f"starts must be an integer in [1, 1024], got {starts!r}")
    notes, merged = [], {}
    if prior_soil is not None:
        path, rel = parse_prior_soil(prior_soil)
        merged, notes = priors_from_soil(path, rel, keys)
    merged.update(priors or {})
    priors = check_priors(merged, keys)
    base, options, inputs = _inputs(soil, settings)
    everything = np.ones(table.rows, bool)
    _check_amount(table, everything, 1 if auto else len(keys), table.source)
    labels = names = None
    if cross_validate is not None:
        labels, names = _cv_labels(table, cross_validate)
        for g, name in enumerate(names):
            _check_amount(table, labels != g, 1 if auto else len(keys),
                          f"--cross-validate {cross_validate}: leaving out {name} leaves {table.source} with")
    x0 = soil_vector(base, keys)
    for k, value in zip(keys, x0):
        if Coordinate.of(k).log and Coordinate.of(k).kind == "plain" and value <= 0:
            raise ParameterError(f"{k} = {value:g} cannot start a fit (it is fitted as ln {k}): give a positive "
                                 f"starting value (--set {k}=...)")

    def run(chosen):
        chosen_priors = {k: v for k, v in priors.items() if k in chosen}
        _check_amount(table, everything, len(chosen), table.source)
        return _fit_once(_Problem(table, base, options, chosen, chosen_priors), inputs, starts, seed, notes)

    if not auto:
        result = run(keys)
    else:
        current, fixed, rounds = keys, {}, 0
        while True:
            result = run(current)
            rounds += 1
            drop = _choose(result)
            if not drop:
                break
            for k, reason in drop.items():
                fixed[k] = {"value": inputs[k]["value"], "source": inputs[k]["source"], "reason": reason}
            current = tuple(k for k in current if k not in drop)
            if not current:
                raise ParameterError(f"--fit auto: these data determine none of {', '.join(keys)} (each is at an end "
                                     "of its range or undetermined with the others fixed); give priors "
                                     "(--prior, --prior-soil) or more measurements")
        summary = (f"Of the candidates {', '.join(keys)}, the data determine {', '.join(current)} "
                   f"(every combination to a standard error of {AUTO_STANDARD_ERROR:g} or better in the keys' own "
                   f"scales, none at an end of its range, in {rounds} fits); "
                   + (f"{', '.join(fixed)} {'stays' if len(fixed) == 1 else 'stay'} at the given soil." if fixed
                      else "none is fixed."))
        result = dataclasses.replace(result, auto={"candidates": list(keys), "kept": list(current), "fixed": fixed,
                                                   "fits": rounds, "summary": summary})
    if cross_validate is not None:
        cv, held = _cross_validation(result, cross_validate, labels, names, starts)
        result = dataclasses.replace(result, cross_validation=cv,
                                     internal={**result.internal, "cv_predictions": held, "cv_labels": labels})
    return result
