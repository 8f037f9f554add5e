"""A wheel design problem: bounds, constraints and an objective over (D, B, slip)."""

from __future__ import annotations

import math
from typing import Callable

import equinox as eqx
import jax
import jax.numpy as jnp

import diffwheel as dw
from diffwheel import Options, ParameterError, Performance, Soil, Wheel
from diffwheel.model import from_model, to_model

DESIGN_VARIABLES = ("diameter", "width", "slip")
# A fourth design variable where the problem gives a grouser-height range (LO < HI).
GROUSER_VARIABLE = "grouser_height"
OBJECTIVES = ("chi", "psi", "eta_s")
# The model is no longer meaningful once the wheel has sunk near its axle.
MAX_ENTRY_ANGLE = math.radians(80.0)


def _pair(name, value, lo=-math.inf, hi=math.inf):
    try:
        a, b = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be a pair LO HI, got {value!r}") from None
    if not (math.isfinite(a) and math.isfinite(b) and lo <= a < b <= hi):
        raise ParameterError(f"{name} must satisfy {lo:g} <= LO < HI <= {hi:g}, got {a:g} {b:g}")
    return jnp.array([a, b], dtype=jnp.float64)


def _limit(name, value, positive=True):
    if value is None:
        return None
    value = float(value)
    if not math.isfinite(value) or (positive and value <= 0):
        raise ParameterError(f"{name} must be a finite number{' > 0' if positive else ''}, got {value:g}")
    return jnp.asarray(value, dtype=jnp.float64)


CONSTRAINTS = ("entry_angle", "max_torque", "min_drawbar_pull", "max_sinkage", "min_ratio", "max_ratio",
               "min_lateral_force")
# Stand-ins for absent limits: every problem has the same pytree structure, so one
# compiled solver serves them all; an absent constraint sits at g <= -1, never active.
_NO_LIMIT = 1e30


class DesignProblem(eqx.Module):
    """Maximise an objective of the model over diameter, width and slip.

    Every constraint is written g(x) <= 0 and scaled by its limit (the drawbar pull by
    the load), so that g = 1e-6 means a violation of 1e-6 relative.

    **Arguments:**

    - `load`: vertical load W, N.
    - `diameter_range`, `width_range`: (lo, hi) boxes, m.
    - `slip_range`: (lo, hi) box of the slip ratio, within [0, 1).
    - `max_torque`: driving torque T <= max_torque, N m (None: no limit).
    - `min_drawbar_pull`: P_D >= min_drawbar_pull, N (None: no limit).
    - `max_sinkage`: h <= max_sinkage, m (None: no limit).
    - `ratio_range`: (lo, hi) bounds on ζ = B/D (None: no bounds).
    - `objective`: "chi" (default), "psi", "eta_s", or a function `Performance -> scalar`
      to be maximised (differentiable).
    - `soil`, `options`: the model inputs (default: the paper's soil, docs/model.md's readings).
    - `yaw`: steering yaw angle β, rad (default 25°).
    - `grouser_height_range`: (lo, hi) box of the grouser height, m, within [0, 0.1]: a
      fourth design variable `grouser_height` when lo < hi, a fixed height when lo = hi
      (None: a smooth wheel).
    - `grouser_count`: grousers around the rim, fixed (None: 0 on a grousered wheel).
    - `slip_angle`: slip angle β_s of the travel, rad (None: straight).
    - `min_lateral_force`: F_y >= min_lateral_force, N (None: no limit; needs a slip
      angle): a wheel that must hold a cross-slope.

    - `reach`: None (default), or the name of a stated constraint (one of CONSTRAINTS)
      whose scaled value g is minimised instead of the objective, that constraint lifted
      and the others kept: the best value of its quantity reachable. `optimise` uses it to
      say how far from feasible a problem is; it is data, so that the same compiled solver
      runs it.

    The wheel is also kept from sinking near its axle (θf <= 80°, the `entry_angle`
    constraint), where the model no longer applies.
    """

    load: jax.Array
    diameter_range: jax.Array
    width_range: jax.Array
    slip_range: jax.Array
    max_torque: jax.Array
    min_drawbar_pull: jax.Array
    max_sinkage: jax.Array
    ratio_range: jax.Array
    given: jax.Array
    reach: jax.Array
    soil: Soil
    options: Options
    yaw: jax.Array
    min_lateral_force: jax.Array
    grouser_height_range: jax.Array | None
    grouser_height: jax.Array | None
    grouser_count: jax.Array | None
    slip_angle: jax.Array | None
    objective: str | Callable = eqx.field(static=True)

    def __init__(self, load, diameter_range, width_range, slip_range, *, max_torque=None, min_drawbar_pull=None,
                 max_sinkage=None, ratio_range=None, objective="chi", soil: Soil | None = None,
                 options: Options | None = None, yaw=to_model("yaw_deg", dw.DEFAULT_YAW_DEG, math), reach: str | None = None,
                 grouser_height_range=None, grouser_count=None, slip_angle=None, min_lateral_force=None):
        self.load = _limit("load", load)
        self.diameter_range = _pair("diameter_range", diameter_range, 0.0)
        self.width_range = _pair("width_range", width_range, 0.0)
        self.slip_range = _pair("slip_range", slip_range, 0.0, 0.999)
        given = (True, max_torque is not None, min_drawbar_pull is not None, max_sinkage is not None,
                 ratio_range is not None, ratio_range is not None, min_lateral_force is not None)
        self.given = jnp.array(given)
        self.max_torque = _limit("max_torque", _NO_LIMIT if max_torque is None else max_torque)
        self.min_drawbar_pull = _limit("min_drawbar_pull", -_NO_LIMIT if min_drawbar_pull is None else min_drawbar_pull,
                                       positive=False)
        self.max_sinkage = _limit("max_sinkage", _NO_LIMIT if max_sinkage is None else max_sinkage)
        self.ratio_range = _pair("ratio_range", (1 / _NO_LIMIT, _NO_LIMIT) if ratio_range is None else ratio_range, 0.0)
        if not (callable(objective) or objective in OBJECTIVES):
            raise ParameterError(f"objective must be one of {', '.join(OBJECTIVES)} or a function, got {objective!r}")
        self.objective = objective
        self.soil = dw.soil_preset() if soil is None else soil
        self.options = Options() if options is None else options
        dw.check_value("yaw_deg", from_model("yaw_deg", float(yaw), math))
        self.yaw = jnp.asarray(float(yaw), dtype=jnp.float64)
        self.min_lateral_force = _limit("min_lateral_force", -_NO_LIMIT if min_lateral_force is None
                                        else min_lateral_force, positive=False)
        self.grouser_height_range = self.grouser_height = None
        if grouser_height_range is not None:
            try:
                lo, hi = (float(v) for v in grouser_height_range)
            except (TypeError, ValueError):
                raise ParameterError(f"grouser_height_range must be a pair LO HI, got {grouser_height_range!r}") from None
            for v in (lo, hi):
                dw.check_value("grouser_height", v)
            if lo > hi:
                raise ParameterError(f"grouser_height_range must satisfy LO <= HI, got {lo:g} {hi:g}")
            if lo < hi:
                self.grouser_height_range = jnp.array([lo, hi], dtype=jnp.float64)
            else:
                self.grouser_height = jnp.asarray(lo, dtype=jnp.float64)
        if grouser_count is not None:
            dw.check_value("grouser_count", grouser_count)
        self.grouser_count = None if grouser_count is None else jnp.asarray(float(grouser_count), dtype=jnp.float64)
        if slip_angle is not None:
            dw.check_value("slip_angle_deg", from_model("slip_angle_deg", float(slip_angle), math))
        self.slip_angle = None if slip_angle is None else jnp.asarray(float(slip_angle), dtype=jnp.float64)
        if min_lateral_force is not None and slip_angle is None:
            raise ParameterError("min_lateral_force needs a slip angle (slip_angle, --slip-angle): a wheel driving "
                                 "straight has no lateral force")
        if reach is not None and (reach not in CONSTRAINTS or not given[CONSTRAINTS.index(reach)]):
            stated = [name for name, on in zip(CONSTRAINTS, given) if on]
            raise ParameterError(f"reach must be a stated constraint ({', '.join(stated)}), got {reach!r}")
        self.reach = jnp.array([name == reach for name in CONSTRAINTS], dtype=jnp.float64)

    def arguments(self) -> dict:
        """The keyword arguments of `DesignProblem(...)` that build this problem (None for
        a limit not stated)."""
        stated = dict(zip(CONSTRAINTS, self.given.tolist()))
        reach = [name for name, on in zip(CONSTRAINTS, self.reach.tolist()) if on]

        def pair(a):
            return tuple(float(v) for v in a)
        return dict(load=float(self.load), diameter_range=pair(self.diameter_range),
                    width_range=pair(self.width_range), slip_range=pair(self.slip_range),
                    max_torque=float(self.max_torque) if stated["max_torque"] else None,
                    min_drawbar_pull=float(self.min_drawbar_pull) if stated["min_drawbar_pull"] else None,
                    max_sinkage=float(self.max_sinkage) if stated["max_sinkage"] else None,
                    ratio_range=pair(self.ratio_range) if stated["min_ratio"] else None,
                    objective=self.objective, soil=self.soil, options=self.options, yaw=float(self.yaw),
                    reach=reach[0] if reach else None,
                    grouser_height_range=(pair(self.grouser_height_range) if self.grouser_height_range is not None
                                          else None if self.grouser_height is None
                                          else (float(self.grouser_height),) * 2),
                    grouser_count=None if self.grouser_count is None else float(self.grouser_count),
                    slip_angle=None if self.slip_angle is None else float(self.slip_angle),
                    min_lateral_force=float(self.min_lateral_force) if stated["min_lateral_force"] else None)

    def replace(self, **changes) -> "DesignProblem":
        """A copy with some arguments changed (e.g. `options`, `soil`, `objective`,
        `max_torque`; None lifts a limit), built and checked as `DesignProblem(...)` is.

        **Arguments:**

        - `changes`: keyword arguments of `DesignProblem`.

        **Returns:** a new `DesignProblem`.
        """
        arguments = self.arguments()
        unknown = sorted(set(changes) - set(arguments))
        if unknown:
            raise ParameterError(f"DesignProblem has no argument {unknown[0]!r}; known: {', '.join(arguments)}")
        return DesignProblem(**{**arguments, **changes})

    @property
    def design_variables(self) -> tuple[str, ...]:
        """The names of x: DESIGN_VARIABLES, and `grouser_height` where it has a range."""
        return DESIGN_VARIABLES + ((GROUSER_VARIABLE,) if self.grouser_height_range is not None else ())

    def _boxes(self):
        boxes = [self.diameter_range, self.width_range, self.slip_range]
        return boxes + ([self.grouser_height_range] if self.grouser_height_range is not None else [])

    @property
    def lower(self):
        return jnp.stack([box[0] for box in self._boxes()])

    @property
    def upper(self):
        return jnp.stack([box[1] for box in self._boxes()])

    def constraint_names(self) -> tuple[str, ...]:
        """Names of the constraints the problem states (a subset of CONSTRAINTS)."""
        return tuple(name for name, on in zip(CONSTRAINTS, self.given.tolist()) if on)

    def wheel(self, x) -> Wheel:
        """The wheel of design x (`design_variables`)."""
        height = x[3] if self.grouser_height_range is not None else self.grouser_height
        return Wheel(diameter=x[0], width=x[1], grouser_height=height, grouser_count=self.grouser_count)

    def performance(self, x) -> Performance:
        """The model at design x = (D, B, slip[, grouser_height]), without run-time checks."""
        return dw.evaluate(self.wheel(x), self.soil, self.load, x[2], self.yaw, self.options,
                           slip_angle=self.slip_angle, throw=False)

    def objective_value(self, perf: Performance):
        """The objective (`objective`) at a design."""
        if callable(self.objective):
            return self.objective(perf)
        return getattr(perf, self.objective)

    def goal(self, x, perf: Performance):
        """(quantity maximised, constraints g) as the solver sees them: the objective and
        every constraint; with `reach`, −g of the reached constraint and the others, the
        reached one set to −1 (never active, as an absent constraint)."""
        f, g = self.objective_value(perf), self.constraints(x, perf)
        reaching = self.reach > 0
        return (jnp.where(reaching.any(), -jnp.dot(self.reach, g), f), jnp.where(reaching, -1.0, g))

    def constraints(self, x, perf: Performance):
        """Scaled values g(x) of every entry of CONSTRAINTS; feasible where all are <= 0."""
        ratio = x[1] / x[0]
        return jnp.stack([
            perf.rolling.theta_f / MAX_ENTRY_ANGLE - 1.0,
            perf.rolling.torque / self.max_torque - 1.0,
            (self.min_drawbar_pull - perf.rolling.drawbar_pull) / self.load,
            perf.rolling.sinkage / self.max_sinkage - 1.0,
            1.0 - ratio / self.ratio_range[0],
            ratio / self.ratio_range[1] - 1.0,
            (self.min_lateral_force - perf.rolling.lateral_force) / self.load,
        ])


REQUIRED_FIELDS = ("load", "diameter_range", "width_range", "slip_range")
PROBLEM_FIELDS = ("load", "diameter_range", "width_range", "slip_range", "max_torque", "min_drawbar_pull",
                  "max_sinkage", "ratio_range", "objective", "yaw_deg", "grouser_height_range", "grouser_count",
                  "slip_angle_deg", "min_lateral_force")


def problem_from_spec(spec: dict, soil: Soil, options: Options, source: str = "problem") -> DesignProblem:
    """A `DesignProblem` from a flat mapping of PROBLEM_FIELDS (CLI flags or a TOML file).

    Ranges are [lo, hi] pairs, yaw_deg and slip_angle_deg are in degrees; a bad field is named in the error,
    prefixed by `source`.
    """
    unknown = set(spec) - set(PROBLEM_FIELDS)
    if unknown:
        raise ParameterError(f"{source}: unknown field {sorted(unknown)[0]!r}; known: {', '.join(PROBLEM_FIELDS)}")
    for name in REQUIRED_FIELDS:
        if spec.get(name) is None:
            raise ParameterError(f"{source}: {name} is required")
    kwargs = {k: v for k, v in spec.items() if k not in ("yaw_deg", "slip_angle_deg") and v is not None}
    # `is None`, not `or`: a yaw of 0 is a value (out of range), not an absent one.
    yaw_deg = dw.DEFAULT_YAW_DEG if spec.get("yaw_deg") is None else spec["yaw_deg"]
    try:
        if spec.get("slip_angle_deg") is not None:
            kwargs["slip_angle"] = to_model("slip_angle_deg", float(spec["slip_angle_deg"]), math)
        return DesignProblem(soil=soil, options=options, yaw=to_model("yaw_deg", float(yaw_deg), math), **kwargs)
    except ParameterError as err:
        raise ParameterError(f"{source}: {err}") from None
    except (TypeError, ValueError) as err:
        raise ParameterError(f"{source}: {err}") from None
