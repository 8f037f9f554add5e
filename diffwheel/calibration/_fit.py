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
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from ..model._laws import Bekker, JanosiHanamoto
from ..model._params import (
    BOUNDS,
    NUMERIC_SOIL_KEYS,
    OPERATING_QUANTITIES,
    OPTION_KEYS,
    SOIL_KEYS,
    SOIL_QUANTITIES,
    WHEEL_QUANTITIES,
    Options,
    ParameterError,
    Soil,
    Wheel,
    check_value,
    given,
    soil_from_vector,
    soil_vector,
)
from ..model._presets import DEFAULT_SOIL
from ..model._registry import DIMENSIONLESS
from ..model._rolling import rolling_performance
from ..model._settings import build_inputs
from ..model._sources import resolve_inputs
from ..runtime._compile import jit
from ._data import MEASURED_OUTPUTS, SD_SUFFIX, TestData, load_data

FIT_KEYS = NUMERIC_SOIL_KEYS
# `--fit auto` chooses among these unless given its own candidates (`auto:KEY,KEY`): the
# keys of the reference pressure–sinkage and shear laws and of the stress distribution
# (c1, c2), which a single-wheel test series measures; γ and the side walls' K_lateral
# are measured apart.
AUTO_CANDIDATES = tuple(k for k in SOIL_KEYS if k != "K_lateral"
                        and k in (*Bekker.soil_keys, *JanosiHanamoto.soil_keys, "c1", "c2"))
# `--fit auto` keeps a set of keys in which every combination has a standard error of at
# most this, in the keys' own scales (relative for a positive key), from the data alone.
AUTO_STANDARD_ERROR = 0.5
DEFAULT_STARTS = 16
# A direction of the scaled Fisher matrix with an eigenvalue below this is undetermined:
# its standard error exceeds one unit of the parameters' own scales (100 % relative).
UNIDENTIFIABLE_EIGENVALUE = 1.0
# Eigenvalues below this fraction of the largest are zero to float64 precision (an exact
# degeneracy such as kc and kφ at one wheel width): no information at all.
_SINGULAR = 1e-12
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
# The model follows the data unless an output's RMS residual exceeds this fraction of the
# size of its measured values (the larger of their RMS about 0 and about their mean) and,
# where σ is given, twice σ: a model that misses the data by as much as they are large.
_LACK_OF_FIT = 0.5
# A positive parameter fitted below this fraction of its start has collapsed to 0.
_COLLAPSED = 1e-6
_ROW_BUCKET = 8        # rows padded to a multiple of this: designs of similar size share one program
_START_SPREAD_LOG = 1.0   # sd of the random starts in z = ln x (a factor ~2.7)
_START_SPREAD_LINEAR = 0.15   # as a fraction of the box for the others
PRIOR_CONFLICT = 3.0   # a fitted value more than this many prior sds from its prior is flagged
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


def fit_keys(keys, flag: str = "fit") -> tuple:
    """The free parameters: a list of keys or a comma-separated string, each once, each a
    numeric soil key (`FIT_KEYS`); `ParameterError` naming `flag` otherwise."""
    if isinstance(keys, str):
        keys = [k.strip() for k in keys.split(",")]
    keys = tuple(keys)
    if not keys or any(not k for k in keys):
        raise ParameterError(f"{flag} takes a comma-separated list of soil keys, got {','.join(keys)!r}; "
                             f"known: {', '.join(FIT_KEYS)}")
    for k in keys:
        if k not in FIT_KEYS:
            raise ParameterError(f"{flag}: unknown key {k!r}; known: {', '.join(FIT_KEYS)}")
        if keys.count(k) > 1:
            raise ParameterError(f"{flag}: {k} is given more than once")
    return keys


def parse_fit(value, flag: str = "fit") -> tuple:
    """`(keys, auto)`: the keys to fit, and whether `--fit auto` chooses among them
    (`auto`: `AUTO_CANDIDATES`; `auto:KEY,KEY`: those)."""
    if isinstance(value, str) and (value.strip() == "auto" or value.strip().startswith("auto:")):
        text = value.strip()
        return (fit_keys(text[5:], flag) if text.startswith("auto:") else AUTO_CANDIDATES), True
    return fit_keys(value, flag), False


def parse_prior(text: str) -> tuple[str, float, float]:
    """`KEY=MEAN:SD` (the `--prior` option) as `(key, mean, sd)`."""
    key, sep, value = text.partition("=")
    mean, colon, sd = value.partition(":")
    try:
        if not (sep and colon):
            raise ValueError
        return key.strip(), float(mean), float(sd)
    except ValueError:
        raise ParameterError(f"--prior takes KEY=MEAN:SD (e.g. phi_deg=32:2), got {text!r}") from None


def parse_prior_soil(text, flag: str = "--prior-soil") -> tuple[str, float]:
    """`FILE.toml:REL_SD` (or a `(file, rel_sd)` pair) as `(file, rel_sd)`; the file is
    read when the priors are made (`priors_from_soil`)."""
    if isinstance(text, (tuple, list)) and len(text) == 2:
        path, rel = text
    else:
        path, colon, rel = str(text).rpartition(":")
        if not colon or not path:
            raise ParameterError(f"{flag} takes FILE.toml:REL_SD (e.g. soil_tests.toml:0.3), got {text!r}")
    try:
        rel = float(rel)
    except (TypeError, ValueError):
        raise ParameterError(f"{flag} takes FILE.toml:REL_SD, got a relative sd of {rel!r}") from None
    if not (math.isfinite(rel) and rel > 0):
        raise ParameterError(f"{flag}: the relative sd must be a finite number > 0, got {rel!r}")
    return str(path), rel


def priors_from_soil(path: str, rel_sd: float, keys) -> tuple[dict, list]:
    """Gaussian priors from a soil file's values: mean the file's value, sd `rel_sd` of
    it, for each of `keys` the file gives (itself or through its preset) and that is not
    0 (a relative sd of 0 says nothing); `(priors, notes)`, the notes naming the keys left
    without one."""
    _, _, inputs = resolve_inputs(path)
    priors, notes = {}, []
    for key in keys:
        entry = inputs[key]
        if entry["source"] == "default":
            notes.append(f"no prior on {key}: {path} does not give it")
        elif entry["value"] == 0:
            notes.append(f"no prior on {key}: it is 0 in {path}, and a relative sd of 0 says nothing")
        else:
            priors[key] = (float(entry["value"]), rel_sd * abs(float(entry["value"])))
    return priors, notes


def check_priors(priors: dict | None, keys: tuple, flag: str = "prior") -> dict:
    """`{key: (mean, sd)}` checked: a fitted key, a mean in its range, sd > 0."""
    out = {}
    for key, value in (priors or {}).items():
        if key not in keys:
            known = "known" if key in FIT_KEYS else "unknown"
            raise ParameterError(f"{flag} on {key!r}, which is not fitted ({known} key; fitted: {', '.join(keys)})")
        try:
            mean, sd = (float(v) for v in value)
        except (TypeError, ValueError):
            raise ParameterError(f"{flag} on {key} must be (mean, sd), got {value!r}") from None
        check_value(key, mean)
        if not (math.isfinite(sd) and sd > 0):
            raise ParameterError(f"{flag} on {key}: sd must be a finite number > 0, got {sd!r}")
        out[key] = (mean, sd)
    return out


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

def _predict(x, base: Soil, options: Options, rows: dict, keys):
    """The measured outputs at every row, `(rows, outputs)`, and their status `(rows,)`.
    `rows`: the input columns (`_model_rows`), in model units."""
    soil = soil_from_vector(x, base, keys)

    def one(point):
        wheel = Wheel(diameter=point["diameter"], width=point["width"], grouser_height=point.get("grouser_height"),
                      grouser_count=point.get("grouser_count"))
        r = rolling_performance(wheel, soil, point["load"], point["slip"], options,
                                slip_angle=point.get("slip_angle"), throw=False)
        return jnp.stack([getattr(r, k) for k in MEASURED_OUTPUTS]), r.status

    return jax.vmap(one)(rows)


def _model_rows(inputs: dict, length: int | None = None) -> dict:
    """`{model name: array}` of a table's input columns, in model units (the slip angle in
    rad), padded to `length` rows by repeating the first."""
    quantities = {**WHEEL_QUANTITIES, **OPERATING_QUANTITIES}
    return {quantities[k].name: jnp.asarray(_padded(np.asarray(quantities[k].to_model(v)), length or len(v), None))
            for k, v in inputs.items()}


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


@jit(static_argnames=("keys",))
def _curves(x, base, options, rows, keys):
    """Predictions and their Jacobian ∂f/∂x at the points of the fitted curves."""
    f = lambda y: _predict(y, base, options, rows, keys)[0]  # noqa: E731
    return f(x), jax.jacfwd(f)(x)


# --- the result -------------------------------------------------------------------------

def _finite_or_none(v):
    return float(v) if v is not None and math.isfinite(v) else None


def _rms(values) -> float:
    """RMS of `values` without overflow (a 1e308 residual squares to inf)."""
    values = np.asarray(values, dtype=float)
    if values.size == 0:
        return math.nan
    top = float(np.max(np.abs(values)))
    if top == 0 or not math.isfinite(top):
        return top
    return top * math.sqrt(float(np.mean((values / top) ** 2)))


@dataclasses.dataclass(frozen=True)
class FitResult:
    """A calibrated soil with its uncertainties.

    **Fields:**

    - `keys`: the fitted parameters, in order (`phi_deg` in degrees, SI otherwise).
    - `values`, `stderr`: `{key: float}`; a stderr is `inf` where the data and priors
      carry no information at all on the parameter (see `unidentifiable`).
    - `at_bound`: `{key: None | "lower" | "upper"}`: a value within `BOUND_MARGIN` of its
      box's width of an end of its range (the joint ranges included); `bounds`: each in words.
    - `covariance`: `(p, p)` Gauss–Newton covariance (JᵀWJ + P)⁻¹ in the keys' units,
      priors included; NaN in the rows and columns of a key with no information at all
      (an infinite stderr), whose variance is undefined.
    - `correlation`: `(p, p)` the covariance as correlations (of the floored covariance
      where a key has no information: ±1 along the degeneracy).
    - `unidentifiable`: one sentence per parameter or combination the data do not
      determine (empty if they determine all).
    - `residuals`: `{output: {"rms": …, "rms_relative": …}}` per measured output, the
      RMS of fitted − measured and that over (max − min) of the measured values.
    - `noise`: `{output: {"sd": σ, "estimated": bool}}`: the σ the fit used (an output
      with `_sd` columns: their RMS; estimated: σ̂_k = √(S_k/ν_k) at the minimum).
    - `converged`: the solve met its tolerance at a minimum inside the boxes (step and
      Newton decrement below tolerance, no end held against a gradient pointing inwards,
      the Hessian of the objective positive semi-definite in the free directions);
      `message` says which did not, and what to try.
    - `follows_data`: no output's RMS residual exceeds half the size of its measured values
      (the larger of their RMS about 0 and about their mean; and, where σ is given, 2σ):
      False for data no soil in the ranges can fit.
    - `prior_conflicts`: a sentence per fitted value more than `PRIOR_CONFLICT` prior sds
      from its prior.
    - `starts`, `iterations`: starts run; steps of the best one.
    - `chi_squared`: Σ ((f − y)/σ)² with σ as used, priors included; `measurements`: N.
    - `soil`, `options`, `inputs`: the fitted soil, the options, and every soil and option
      value with its source (`resolve_inputs`; the fitted keys' source is the fit).
    - `data`, `predictions`: the test series and the fitted outputs `(rows, outputs)`.
    - `priors`: `{key: (mean, sd)}`; `notes`: sentences on how the priors were made.
    - `cross_validation`: the leave-one-group-out result (`fit(..., cross_validate=BY)`),
      or None; `auto`: how `--fit auto` chose the keys, or None.
    """

    keys: tuple
    values: dict
    stderr: dict
    covariance: np.ndarray
    correlation: np.ndarray
    unidentifiable: list
    residuals: dict
    noise: dict
    converged: bool
    message: str
    starts: int
    iterations: int
    chi_squared: float
    measurements: int
    soil: Soil
    options: Options
    inputs: dict
    data: TestData
    predictions: np.ndarray
    priors: dict
    at_bound: dict = dataclasses.field(default_factory=dict)
    bounds: list = dataclasses.field(default_factory=list)
    follows_data: bool = True
    prior_conflicts: list = dataclasses.field(default_factory=list)
    notes: list = dataclasses.field(default_factory=list)
    cross_validation: dict | None = None
    auto: dict | None = None
    internal: dict | None = dataclasses.field(default=None, repr=False, compare=False)

    def as_json(self) -> dict:
        """The `diffwheel fit --json` object: `parameters` (value, stderr, at_bound),
        `converged`, `follows_data`, `message`, `residuals`, `correlation`,
        `unidentifiable`, `bounds`, `starts`; `prior_conflicts` with priors,
        `cross_validation` and `auto` when asked for. A stderr with no information is null."""
        out = {
            "parameters": {k: {"value": self.values[k], "stderr": _finite_or_none(self.stderr[k]),
                               "at_bound": self.at_bound.get(k)} for k in self.keys},
            "converged": bool(self.converged),
            "follows_data": bool(self.follows_data),
            "message": self.message,
            "residuals": {k: {"rms": _finite_or_none(v["rms"]), "rms_relative": _finite_or_none(v["rms_relative"])}
                          for k, v in self.residuals.items()},
            "correlation": {a: {b: _finite_or_none(self.correlation[i, j]) for j, b in enumerate(self.keys)}
                            for i, a in enumerate(self.keys)},
            "unidentifiable": list(self.unidentifiable),
            "bounds": list(self.bounds),
            "starts": int(self.starts),
        }
        if self.priors:
            out["prior_conflicts"] = list(self.prior_conflicts)
        if self.cross_validation is not None:
            out["cross_validation"] = self.cross_validation
        if self.auto is not None:
            out["auto"] = self.auto
        return out

    def details(self) -> dict:
        """`as_json` and what fit.json adds: the covariance (null for a key with no
        information), noise, priors, sources."""
        cov = {a: {b: _finite_or_none(self.covariance[i, j]) for j, b in enumerate(self.keys)}
               for i, a in enumerate(self.keys)}
        return {**self.as_json(), "covariance": cov, "noise": self.noise,
                "priors": {k: {"mean": m, "sd": s} for k, (m, s) in self.priors.items()}, "notes": list(self.notes),
                "iterations": int(self.iterations), "chi_squared": _finite_or_none(self.chi_squared),
                "measurements": self.measurements, "data": self.data.source, "inputs": self.inputs}

    def soil_toml(self) -> str:
        """A soil file with every soil key (the fitted ones at their fitted values) and the
        options that are not at their defaults: `--soil FILE` reproduces the fitted model."""
        lines = [f"# Soil fitted by `diffwheel fit` to {self.data.source} ({self.measurements} measurements).",
                 f"# Fitted: {', '.join(self.keys)}; each with its standard error. Other keys as given.", ""]
        for key in SOIL_KEYS + OPTION_KEYS:
            entry = self.inputs[key]
            if key in OPTION_KEYS and entry["source"] == "default":
                continue
            if key in SOIL_KEYS and getattr(self.soil, SOIL_QUANTITIES[key].name) is None:
                continue      # left out (a law's key that no law in use reads): left out again
            value = entry["value"]
            text = (str(value).lower() if isinstance(value, bool) else json.dumps(value) if isinstance(value, str)
                    else repr(float(value)) if isinstance(value, float) else str(value))
            if key in self.keys:
                side = self.at_bound.get(key)
                note = f"  # ± {self.stderr[key]:.3g} (fitted{f', at the {side} end of its range' if side else ''})"
            else:
                note = f"  # {entry['source']}"
            lines.append(f"{key} = {text}{note}")
        return "\n".join(lines) + "\n"

    def report(self, figure: str | None = "fit.png", cv_figure: str | None = "cv.png") -> str:
        """REPORT.md: the fit in words and tables."""
        unit = {k: "" if SOIL_QUANTITIES[k].unit == DIMENSIONLESS else SOIL_QUANTITIES[k].unit for k in self.keys}
        state = ("converged" if self.converged and self.follows_data else
                 "converged, but the model does NOT follow these data" if self.converged else "NOT converged")
        out = ["# Soil calibration", "",
               f"Fitted {', '.join(self.keys)} to {self.measurements} measurements of "
               f"{', '.join(self.residuals)} in {self.data.source} ({self.data.rows} rows), by maximum likelihood "
               f"with each estimated noise profiled out and the model's exact Jacobian (projected "
               f"Levenberg–Marquardt inside the ranges, {self.starts} starts; {state}, {self.iterations} steps from "
               f"the best start; χ² = {self.chi_squared:.4g}).", ""]
        if not (self.converged and self.follows_data):
            out += [f"**{'Not converged' if not self.converged else 'Does not follow the data'}:** {self.message}", ""]
        out += ["| parameter | value | standard error | relative | at an end | prior |", "|---|---|---|---|---|---|"]
        for k in self.keys:
            v, s = self.values[k], self.stderr[k]
            rel = f"{s / abs(v):.2%}" if v and math.isfinite(s) else "–"
            prior = f"{self.priors[k][0]:.6g} ± {self.priors[k][1]:.3g}" if k in self.priors else "–"
            out.append(f"| `{k}` | {v:.6g} {unit[k]} | {s:.3g} {unit[k]} | {rel} | {self.at_bound.get(k) or '–'} "
                       f"| {prior} |")
        out += ["", "Standard errors are from the Gauss–Newton covariance (JᵀWJ + P)⁻¹, priors included: "
                "an interval of ±2 standard errors holds the truth in about 95 % of repeated tests if the noise is "
                "Gaussian and the model right (one-sided for a parameter at an end of its range)."]
        if self.bounds:
            out += ["", "## Parameters at an end of their range", ""] + [f"- {s}" for s in self.bounds]
        if self.priors:
            out += ["", "## Fitted values against their priors", ""]
            out += [f"- {s}" for s in self.prior_conflicts] or [
                f"Every fitted value is within {PRIOR_CONFLICT:g} prior standard deviations of its prior."]
            out += [f"- {s}" for s in self.notes]
        if self.auto is not None:
            out += ["", "## Which parameters the data determine (`--fit auto`)", "", self.auto["summary"], ""]
            out += [f"- `{k}` fixed at {v['value']:.6g} ({v['source']}): {v['reason']}"
                    for k, v in self.auto["fixed"].items()]
        out += ["", "## What the data do not determine", ""]
        out += [f"- {s}" for s in self.unidentifiable] or ["Every fitted parameter is determined (no direction of "
                                                          "the scaled Fisher matrix has a standard error above 100 %)."]
        out += ["", "## Correlations", "", "| | " + " | ".join(f"`{k}`" for k in self.keys) + " |",
                "|---|" + "---|" * len(self.keys)]
        for i, a in enumerate(self.keys):
            out.append(f"| `{a}` | " + " | ".join(f"{self.correlation[i, j]:+.3f}" for j in range(len(self.keys))) + " |")
        out += ["", "## Residuals and noise", "", "| output | RMS residual | RMS / range | noise σ used |",
                "|---|---|---|---|"]
        for k, r in self.residuals.items():
            n = self.noise[k]
            rel = f"{r['rms_relative']:.2%}" if r["rms_relative"] is not None else "–"
            out.append(f"| {k} | {r['rms']:.4g} | {rel} | {n['sd']:.4g} "
                       f"({'estimated from the residuals' if n['estimated'] else f'given ({k}{SD_SUFFIX})'}) |")
        if figure:
            out += ["", f"![measured against fitted]({figure})", "",
                    "Points: measurements. Lines: the fitted model; dark band ±2σ of the fitted curve (parameter "
                    "uncertainty), light band ±2σ of a new measurement (with the noise)."]
        if self.cross_validation is not None:
            out += _cv_report(self.cross_validation, cv_figure)
        return "\n".join(out) + "\n"

    def figure(self, points: int = 41):
        """fit.png: one panel per measured output against slip, one line per wheel and
        load, with ±2σ bands of the fitted curve and of a new measurement."""
        from ..runtime._io import pyplot

        plt = pyplot()
        data, outputs = self.data, list(self.residuals)
        groups = sorted({_group(data, r) for r in range(data.rows)})
        grid = {g: np.linspace(*_slip_span(data, g), points) for g in groups}
        others = [k for k in data.inputs if k != "slip"]
        curves = {k: np.concatenate([np.full(points, g[j]) for g in groups]) for j, k in enumerate(others)}
        rows = _model_rows({**curves, "slip": np.concatenate([grid[g] for g in groups])})
        x = jnp.asarray([self.values[k] for k in self.keys])
        pred, jac = (np.asarray(a) for a in _curves(x, self.soil, self.options, rows, self.keys))
        with np.errstate(invalid="ignore", over="ignore"):
            band = np.sqrt(np.maximum(np.einsum("nkp,pq,nkq->nk", jac, self.covariance, jac), 0.0))
        fig, axes = plt.subplots(1, len(outputs), figsize=(4.2 * len(outputs), 3.6), squeeze=False)
        colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
        for a, key in enumerate(outputs):
            ax, j = axes[0, a], MEASURED_OUTPUTS.index(key)
            noise = self.noise[key]["sd"]
            for g_index, g in enumerate(groups):
                colour = colours[g_index % len(colours)]
                span = slice(g_index * points, (g_index + 1) * points)
                y, s = pred[span, j], band[span, j]
                ax.fill_between(grid[g], y - 2 * np.hypot(s, noise), y + 2 * np.hypot(s, noise), color=colour,
                                alpha=0.12, lw=0)
                ax.fill_between(grid[g], y - 2 * s, y + 2 * s, color=colour, alpha=0.3, lw=0)
                ax.plot(grid[g], y, color=colour, lw=1.2,
                        label=_describe_group(data, g) if a == 0 else None)
                rows_g = [r for r in range(data.rows) if _group(data, r) == g and data.measured[r, j]]
                yerr = 2 * data.sd[rows_g, j] if np.isfinite(data.sd[rows_g, j]).all() else None
                ax.errorbar(data.inputs["slip"][rows_g], data.values[rows_g, j], yerr=yerr, fmt="o", ms=3.5,
                            color=colour, lw=0.8)
            q = _output_quantity(key)
            ax.set_xlabel("slip i")
            ax.set_ylabel(f"{key} ({q.unit})")
            ax.grid(alpha=0.3)
        if len(groups) <= 10:
            axes[0, 0].legend(fontsize=7)
        fig.tight_layout()
        return fig

    def cv_figure(self):
        """cv.png: per output, each held-out measurement against its prediction by the fit
        that left its group out (and against the full fit's, grey), with the 1:1 line."""
        from ..runtime._io import pyplot

        plt = pyplot()
        cv, data = self.cross_validation, self.data
        outputs = list(cv["outputs"])
        fig, axes = plt.subplots(1, len(outputs), figsize=(4.2 * len(outputs), 3.8), squeeze=False)
        colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
        held = np.asarray(self.internal["cv_predictions"])
        labels = self.internal["cv_labels"]
        for a, key in enumerate(outputs):
            ax, j = axes[0, a], MEASURED_OUTPUTS.index(key)
            m = data.measured[:, j]
            ax.plot(data.values[m, j], self.predictions[m, j], "o", color="0.7", ms=3, label="fit to every group")
            for g_index, group in enumerate(cv["groups"]):
                rows = np.flatnonzero((labels == g_index) & m)
                ax.plot(data.values[rows, j], held[rows, j], "o", ms=4, color=colours[g_index % len(colours)],
                        label=f"{group['group']} left out" if a == 0 and len(cv["groups"]) <= 10 else None)
            finite = np.concatenate([data.values[m, j], held[m, j][np.isfinite(held[m, j])]])
            lo, hi = float(finite.min()), float(finite.max())
            ax.plot([lo, hi], [lo, hi], "k-", lw=0.8)
            q = _output_quantity(key)
            ax.set_xlabel(f"measured {key} ({q.unit})")
            ax.set_ylabel(f"predicted ({q.unit})")
            ax.set_title(f"{key}: prediction RMS {cv['outputs'][key]['prediction_rms']:.3g}, "
                         f"fit RMS {cv['outputs'][key]['fit_rms']:.3g}", fontsize=8)
            ax.grid(alpha=0.3)
        axes[0, 0].legend(fontsize=7)
        fig.suptitle(f"Leave one {cv['by']} out: each group predicted by the fit without it", fontsize=9)
        fig.tight_layout()
        return fig

    def write(self, out: str | Path, figure: bool = True) -> list:
        """Write soil.toml, fit.json, REPORT.md (and fit.png, and cv.png after a
        cross-validation) into the folder `out`; each file atomically, the figures (the
        only step that can fail on the data) first.

        **Returns:** the paths written.
        """
        from ..runtime._io import save_figure, write_text

        out = Path(out)
        paths = []
        if figure:
            figures = [("fit.png", self.figure)] + ([("cv.png", self.cv_figure)] if self.cross_validation else [])
            for name, make in figures:
                save_figure(make(), out / name, dpi=130)
                paths.append(out / name)
        for name, text in (("soil.toml", self.soil_toml()), ("fit.json", json.dumps(self.details(), indent=2) + "\n"),
                           ("REPORT.md", self.report("fit.png" if figure else None, "cv.png" if figure else None))):
            write_text(out / name, text)
            paths.append(out / name)
        return paths


def _cv_report(cv: dict, figure: str | None) -> list:
    out = ["", f"## How well it predicts: leave one {cv['by']} out", "",
           f"Each of the {len(cv['groups'])} groups ({cv['by']}) was left out in turn, the fit repeated on the "
           "others (from the full fit's values, all folds in one vectorised solve) and the left-out group "
           "predicted. A prediction error near the fit's residual and the noise says the calibration transfers "
           "across the groups; a larger one, that it holds only for the data it saw.", "",
           "| output | prediction RMS (left out) | mean prediction error | fit RMS residual | noise σ |",
           "|---|---|---|---|---|"]
    for k, v in cv["outputs"].items():
        out.append(f"| {k} | {v['prediction_rms']:.4g} | {v['prediction_bias']:+.4g} | {v['fit_rms']:.4g} | "
                   f"{v['noise_sd']:.4g} |")
    out += ["", "| group left out | rows | converged | " + " | ".join(f"{k} RMS" for k in cv["outputs"]) + " |",
            "|---|---|---|" + "---|" * len(cv["outputs"])]
    for g in cv["groups"]:
        out.append(f"| {g['group']} | {g['rows']} | {'yes' if g['converged'] else 'no'} | "
                   + " | ".join("–" if g["prediction_rms"].get(k) is None else f"{g['prediction_rms'][k]:.4g}"
                                for k in cv["outputs"]) + " |")
    if figure:
        out += ["", f"![left-out groups against their predictions]({figure})"]
    return out


def _output_quantity(key):
    from ..model._evaluate import OUTPUT_QUANTITIES

    return OUTPUT_QUANTITIES[key]


def _group(data: TestData, row: int) -> tuple:
    """The wheel and operating point of `row` but its slip: one curve of the figure."""
    return tuple(float(v[row]) for k, v in data.inputs.items() if k != "slip")


def _describe_group(data: TestData, group: tuple, names=None) -> str:
    """"D 0.3 m, B 0.15 m, W 49 N", in the registry's symbols and the columns' units."""
    quantities = {**WHEEL_QUANTITIES, **OPERATING_QUANTITIES}
    names = names if names is not None else [k for k in data.inputs if k != "slip"]

    def unit(q):
        return "°" if q.degrees else "" if q.unit == DIMENSIONLESS else f" {q.unit}"

    return ", ".join(f"{quantities[k].symbol} {v:g}{unit(quantities[k])}" for k, v in zip(names, group))


def _slip_span(data: TestData, group) -> tuple:
    rows = [r for r in range(data.rows) if _group(data, r) == group]
    slips = data.inputs["slip"][rows]
    return float(slips.min()), float(slips.max()) if slips.max() > slips.min() else float(slips.min()) + 1e-3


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


def _padded(array: np.ndarray, rows: int, fill) -> np.ndarray:
    pad = rows - len(array)
    if pad == 0:
        return array
    filler = np.repeat(array[:1], pad, axis=0) if fill is None else np.full((pad,) + array.shape[1:], fill)
    return np.concatenate([array, filler])


def _describe_direction(v, se, coordinates, singular) -> str:
    """One undetermined direction `v` (unit vector in the scaled coordinates) in words."""
    # Every parameter that moves along it by more than 2 % of the largest move, at most four.
    order = [j for j in np.argsort(-np.abs(v)) if abs(v[j]) >= 0.02][:4]
    how = "no information on it" if singular else f"standard error {se:.2g}{' relative' if coordinates[order[0]].log else ''}"
    if len(order) == 1:
        return f"{coordinates[order[0]].key} is not determined by these data ({how})"
    names = [coordinates[j].key for j in order]
    if len(order) == 2:
        a, b = order
        w = np.array([v[b], -v[a]])
        w = w / np.linalg.norm(w) * (1 if w[0] >= 0 else -1)
        combination = (f"{w[0]:.2f}·{coordinates[a].scale_name} {'+' if w[1] >= 0 else '−'} "
                       f"{abs(w[1]):.2f}·{coordinates[b].scale_name}")
        return (f"{names[0]} and {names[1]}: only the combination {combination} is determined by these data, "
                f"not each ({'no information on the other' if singular else f'the other direction has a standard error of {se:.2g}'})")
    sign = 1 if v[order[0]] >= 0 else -1
    terms = " ".join(f"{'+' if sign * v[j] >= 0 else '−'} {abs(v[j]):.2f}·{coordinates[j].scale_name}"
                     for j in order).lstrip("+ ")
    return (f"{', '.join(names[:-1])} and {names[-1]}: the combination {terms} is not determined by these data "
            f"({how}); only combinations across it are")


def _uncertainty(data_s, prior_weight, x, coordinates):
    """(covariance, correlation, stderr, unidentifiable sentences) from the data's Fisher
    matrix in the parameters' own scales (t = ln x or x) and the priors' weights (1/sd
    in x), in the parameters' units. A key with no information at all has an infinite
    stderr and NaN covariance; the correlations are those of the floored covariance."""
    scale = np.array([abs(v) if c.log else 1.0 for v, c in zip(x, coordinates)])
    data_s = np.nan_to_num(data_s, nan=0.0, posinf=0.0, neginf=0.0)
    total_s = data_s + np.diag((prior_weight * scale) ** 2)
    lam_d, vec_d = np.linalg.eigh(data_s)
    top = max(float(lam_d.max()), 0.0)
    sentences = []
    for k in np.argsort(lam_d):
        lam = float(lam_d[k])
        if lam >= UNIDENTIFIABLE_EIGENVALUE:
            break
        v = vec_d[:, k]
        singular = lam <= _SINGULAR * top
        text = _describe_direction(v, 1 / math.sqrt(lam) if lam > 0 else math.inf, coordinates, singular)
        determined = float(v @ total_s @ v)
        if determined >= UNIDENTIFIABLE_EIGENVALUE:
            with_prior = [c.key for c, w in zip(coordinates, prior_weight) if w > 0 and abs(v[coordinates.index(c)]) > 0.2]
            text += (f"; the prior{'s' if len(with_prior) > 1 else ''} on {' and '.join(with_prior)} "
                     f"set{'' if len(with_prior) > 1 else 's'} it" if with_prior else "; the priors set it")
        sentences.append(text)
    lam_t, vec_t = np.linalg.eigh(total_s)
    top_t = max(float(lam_t.max()), 0.0)
    floor = _SINGULAR * top_t if top_t > 0 else 1.0
    cov_s = (vec_t / np.maximum(lam_t, floor)) @ vec_t.T
    sd_s = np.sqrt(np.diag(cov_s))
    correlation = cov_s / np.outer(sd_s, sd_s)
    stderr = sd_s * scale
    for k in np.flatnonzero(lam_t <= floor):
        stderr[np.abs(vec_t[:, k]) > 1e-6] = math.inf
    covariance = cov_s * np.outer(scale, scale)
    none = ~np.isfinite(stderr)
    covariance[none, :] = np.nan
    covariance[:, none] = np.nan
    return covariance, correlation, stderr, sentences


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
    measured = table.measured
    noise, weight = {}, problem.weight.copy()
    for j, k in enumerate(MEASURED_OUTPUTS):
        m = measured[:, j]
        if not m.any():
            continue
        if problem.estimated[j]:
            nu = float(out["nu"][best][j])
            sd = math.sqrt(max(float(out["sums"][best][j]), 0.0) / nu) if nu > 0 else math.nan
            noise[k] = {"sd": sd, "estimated": True}
            weight[m, j] = 1.0 / sd if sd > 0 else 0.0
        else:
            noise[k] = {"sd": _rms(table.sd[m, j]), "estimated": False}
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

    residuals, lack = {}, []
    for j, k in enumerate(MEASURED_OUTPUTS):
        m = measured[:, j]
        if not m.any():
            continue
        values = table.values[m, j]
        res = pred[m, j] - values
        span = float(values.max() - values.min())
        rms = _rms(res)
        residuals[k] = {"rms": rms, "rms_relative": rms / span if span > 0 else None}
        size = max(_rms(values - values.mean()), _rms(values))
        sd_given = None if problem.estimated[j] else noise[k]["sd"]
        if rms > _LACK_OF_FIT * size and (sd_given is None or rms > 2 * sd_given):
            lack.append(f"the RMS residual of {k}, {rms:.4g}, is {rms / size:.0%} of the size of its measured values "
                        f"(their RMS about 0, or about their mean if larger)")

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

    conflicts = []
    for k, (mean, sd) in problem.priors.items():
        distance = abs(x[keys.index(k)] - mean) / sd
        if distance > PRIOR_CONFLICT:
            conflicts.append(f"{k} = {x[keys.index(k)]:.4g} is {distance:.1f} prior standard deviations from its "
                             f"prior {mean:.4g} ± {sd:.3g}: the data and the prior disagree")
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
