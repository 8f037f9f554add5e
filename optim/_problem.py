"""A wheel design problem: bounds, constraints and an objective over (D, B, slip)."""

from __future__ import annotations

import math
from typing import Callable

import equinox as eqx
import jax
import jax.numpy as jnp

import diffwheel as dw
from diffwheel import Options, ParameterError, Performance, Soil, Wheel
from diffwheel._params import check_value

DESIGN_VARIABLES = ("diameter", "width", "slip")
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
    return jnp.array([a, b])


def _limit(name, value, positive=True):
    if value is None:
        return None
    value = float(value)
    if not math.isfinite(value) or (positive and value <= 0):
        raise ParameterError(f"{name} must be a finite number{' > 0' if positive else ''}, got {value:g}")
    return jnp.asarray(value)


class DesignProblem(eqx.Module):
    """Maximise an objective of the model over diameter, width and slip.

    Every constraint is written g(x) <= 0 and scaled by its limit, so that g = 1e-6 means
    a violation of 1e-6 relative.

    **Arguments:**

    - `load`: vertical load W, N.
    - `diameter_range`, `width_range`: (lo, hi) boxes, m.
    - `slip_range`: (lo, hi) box of the slip ratio, within [0, 1).
    - `max_torque`: driving torque T <= max_torque, N·m (None: no limit).
    - `min_drawbar_pull`: P_D >= min_drawbar_pull, N (None: no limit); scaled by W.
    - `max_sinkage`: h <= max_sinkage, m (None: no limit).
    - `ratio_range`: (lo, hi) bounds on ζ = B/D (None: no bounds).
    - `objective`: "chi" (default), "psi", "eta_s", or a function `Performance -> scalar`
      to be maximised (differentiable).
    - `soil`, `options`: the model inputs (default: the paper's soil, MODEL.md's readings).
    - `yaw`: steering yaw angle β, rad (default 25°).

    The wheel is also kept from sinking near its axle (θf <= 80°), where the model no
    longer applies.
    """

    load: jax.Array
    diameter_range: jax.Array
    width_range: jax.Array
    slip_range: jax.Array
    max_torque: jax.Array | None
    min_drawbar_pull: jax.Array | None
    max_sinkage: jax.Array | None
    ratio_range: jax.Array | None
    soil: Soil
    options: Options
    yaw: jax.Array
    objective: str | Callable = eqx.field(static=True)

    def __init__(self, load, diameter_range, width_range, slip_range, *, max_torque=None, min_drawbar_pull=None,
                 max_sinkage=None, ratio_range=None, objective="chi", soil: Soil | None = None,
                 options: Options | None = None, yaw=math.radians(dw.DEFAULT_YAW_DEG)):
        self.load = _limit("load", load)
        self.diameter_range = _pair("diameter_range", diameter_range, 0.0)
        self.width_range = _pair("width_range", width_range, 0.0)
        self.slip_range = _pair("slip_range", slip_range, 0.0, 0.999)
        self.max_torque = _limit("max_torque", max_torque)
        self.min_drawbar_pull = _limit("min_drawbar_pull", min_drawbar_pull, positive=False)
        self.max_sinkage = _limit("max_sinkage", max_sinkage)
        self.ratio_range = None if ratio_range is None else _pair("ratio_range", ratio_range, 0.0)
        if not (callable(objective) or objective in OBJECTIVES):
            raise ParameterError(f"objective must be one of {', '.join(OBJECTIVES)} or a function, got {objective!r}")
        self.objective = objective
        self.soil = dw.soil_preset() if soil is None else soil
        self.options = Options() if options is None else options
        check_value("yaw_deg", math.degrees(float(yaw)))
        self.yaw = jnp.asarray(float(yaw))

    @property
    def lower(self):
        return jnp.stack([self.diameter_range[0], self.width_range[0], self.slip_range[0]])

    @property
    def upper(self):
        return jnp.stack([self.diameter_range[1], self.width_range[1], self.slip_range[1]])

    def constraint_names(self) -> tuple[str, ...]:
        """Names of the constraints, in the order of `constraints`."""
        names = ["entry_angle"]
        if self.max_torque is not None:
            names.append("max_torque")
        if self.min_drawbar_pull is not None:
            names.append("min_drawbar_pull")
        if self.max_sinkage is not None:
            names.append("max_sinkage")
        if self.ratio_range is not None:
            names += ["min_ratio", "max_ratio"]
        return tuple(names)

    def performance(self, x) -> Performance:
        """The model at design x = (D, B, slip), without run-time checks."""
        return dw.performance_state(Wheel(x[0], x[1]), self.soil, self.load, x[2], self.yaw, self.options)

    def objective_value(self, perf: Performance):
        """The quantity maximised."""
        if callable(self.objective):
            return self.objective(perf)
        return getattr(perf, self.objective)

    def constraints(self, x, perf: Performance):
        """Scaled constraint values g(x), feasible where every entry is <= 0."""
        g = [perf.rolling.theta_f / MAX_ENTRY_ANGLE - 1.0]
        if self.max_torque is not None:
            g.append(perf.rolling.torque / self.max_torque - 1.0)
        if self.min_drawbar_pull is not None:
            g.append((self.min_drawbar_pull - perf.rolling.drawbar_pull) / self.load)
        if self.max_sinkage is not None:
            g.append(perf.rolling.sinkage / self.max_sinkage - 1.0)
        if self.ratio_range is not None:
            ratio = x[1] / x[0]
            g += [1.0 - ratio / self.ratio_range[0], ratio / self.ratio_range[1] - 1.0]
        return jnp.stack(g)
