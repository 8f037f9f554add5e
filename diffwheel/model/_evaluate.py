"""The whole model at one operating point: rolling, steering and the indices."""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax
import numpy as np

from ..runtime._compile import jit
from ._contact import Status, load_capacity
from ._indices import comprehensive_index, steering_index, traction_index
from ._laws import PRESSURE_LAWS
from ._params import (
    INPUT_QUANTITIES,
    SOIL_QUANTITIES,
    Options,
    ParameterError,
    Soil,
    Wheel,
    check_kind,
    check_value,
    ensure_in_range,
    from_model,
)
from ._registry import Quantity
from ._rolling import (
    RollingPerformance,
    check_operating_point,
    check_skid,
    check_slip_angle,
    raise_on_status,
    require_one_point,
    rolling_performance,
)
from ._steering import SteeringMoment, steering_moment_parts

DEFAULT_YAW_DEG = 25.0
# The soil keys that set the sinkage under any pressure law, but the laws' extension keys
# (those with a default, which leaves the reference law as it is): a failed solve names them.
_SINKAGE_KEYS = tuple(k for k, q in SOIL_QUANTITIES.items()
                      if any(k in law.soil_keys for law in PRESSURE_LAWS.values())
                      and Soil.__dataclass_fields__[q.name].default is dataclasses.MISSING)


_PARTS = ("shear", "longitudinal", "lateral_bulldozing", "lateral_friction")
# Every output, under the keys of `evaluate --json` (the steering parts flat, as sweeps
# and CSV columns name them): the registry's outputs (`_registry`).
OUTPUT_QUANTITIES = {q.key: q for q in (
    Quantity("theta_f", "rad", "θf", "entry angle (Eq. 8)"),
    Quantity("theta_m", "rad", "θm", "angle of maximum stress (Eq. 1)"),
    Quantity("sinkage", "m", "h", "sinkage r(1 − cos θf)"),
    Quantity("drawbar_pull", "N", "P_D", "drawbar pull, net of bulldozing when it is on (Eq. 9)"),
    Quantity("bulldozing_resistance", "N", "R_B", "bulldozing resistance (Eqs. 11–12)"),
    Quantity("torque", "N m", "T", "driving torque (Eq. 10)"),
    Quantity("lateral_force", "N", "F_y", "lateral force against the side-slip (Ishigami et al. 2007)"),
    Quantity("aligning_moment", "N m", "M_z", "self-aligning moment of the lateral force"),
    Quantity("steering_moment", "N m", "M", "steering resistance moment (Eq. 26)"),
    Quantity("steering_moment_shear", "N m", "Mτ", "rim shear moment (Eq. 16)"),
    Quantity("steering_moment_longitudinal", "N m", "M_long", "bulldozing at the rim's ends (Eq. 18)"),
    Quantity("steering_moment_lateral_bulldozing", "N m", "M_SB", "side-wall passive pressure (Eq. 21)"),
    Quantity("steering_moment_lateral_friction", "N m", "M_SF", "side-wall friction (Eq. 24)"),
    Quantity("psi", "1", "Ψ", "traction index (Table 2)"),
    Quantity("eta_s", "1", "η_s", "steering index (Table 2)"),
    Quantity("chi", "1", "χ", "comprehensive index (Eq. 27)"),
)}


class Performance(eqx.Module):
    """Every output of the model at one operating point (SI).

    **Fields:**

    - `rolling`: `RollingPerformance` (θf, θm, sinkage, drawbar pull, bulldozing, torque,
      lateral force, aligning moment).
    - `steering`: `SteeringMoment` (its four parts; `.total` is M).
    - `psi`, `eta_s`, `chi`: the indices Ψ, η_s, χ (Table 2, Eq. 27).
    """

    rolling: RollingPerformance
    steering: SteeringMoment
    psi: jax.Array
    eta_s: jax.Array
    chi: jax.Array

    @property
    def status(self):
        return self.rolling.status

    def outputs(self) -> dict:
        """`{key: value}` of every output in `OUTPUT_QUANTITIES`."""
        r, s = self.rolling, self.steering
        return {"theta_f": r.theta_f, "theta_m": r.theta_m, "sinkage": r.sinkage,
                "drawbar_pull": r.drawbar_pull, "bulldozing_resistance": r.bulldozing_resistance,
                "torque": r.torque, "lateral_force": r.lateral_force, "aligning_moment": r.aligning_moment,
                "steering_moment": s.total,
                **{f"steering_moment_{part}": getattr(s, part) for part in _PARTS},
                "psi": self.psi, "eta_s": self.eta_s, "chi": self.chi}

    def as_dict(self) -> dict:
        """`outputs` with the steering parts grouped, as `diffwheel evaluate --json` prints them."""
        flat = self.outputs()
        parts = {part: flat.pop(f"steering_moment_{part}") for part in _PARTS}
        keys = list(flat)
        at = keys.index("steering_moment") + 1
        return {**{k: flat[k] for k in keys[:at]}, "steering_moment_parts": parts, **{k: flat[k] for k in keys[at:]}}

    def as_floats(self) -> dict:
        """`as_dict` with Python floats (for JSON), at a single point."""
        def convert(tree):
            return {k: convert(v) for k, v in tree.items()} if isinstance(tree, dict) else float(tree)
        # The outputs computed from fields (the total moment) in NumPy: no JAX program to make.
        return convert(jax.tree.map(np.asarray, self).as_dict())


def _model(wheel: Wheel, soil: Soil, load, slip, yaw, options: Options, slip_angle=None) -> Performance:
    """The whole model, unchecked: infeasible points carry a status."""
    rolling = rolling_performance(wheel, soil, load, slip, options, slip_angle=slip_angle, throw=False)
    steering = steering_moment_parts(rolling.contact, wheel, soil, yaw, options)
    psi = traction_index(rolling.drawbar_pull, rolling.torque, load, slip, wheel.diameter,
                         options.psi_slip_power)
    eta_s = steering_index(steering.total, load, wheel.diameter)
    chi = comprehensive_index(psi, eta_s, options.A1, options.A2)
    return Performance(rolling=rolling, steering=steering, psi=psi, eta_s=eta_s, chi=chi)


# Compiled once per set of static options and shared by every concrete call.
_model_jit = jit(_model, one_point=True)
_capacity_jit = jit(load_capacity, one_point=True)


def _concrete_point(*values) -> bool:
    """Whether every leaf of `values` is a concrete number (no tracer)."""
    return not any(isinstance(x, jax.core.Tracer) for x in jax.tree.leaves(values))


def evaluate(wheel: Wheel, soil: Soil, load, slip, yaw, options: Options = Options(), *, slip_angle=None,
             throw: bool = True) -> Performance:
    """Rolling performance, steering resistance moment and the indices Ψ, η_s, χ.

    The wheel rolls at slip i under load W (Eqs. 1–12), smooth or grousered (`Wheel`),
    straight or at a slip angle β_s (lateral force and aligning moment, Ishigami et al.
    2007); stopped there, it yaws by β (Eqs. 13–26); the indices follow (Table 2, Eq. 27).
    jit-, vmap- and grad-compatible in every argument.

    **Arguments:**

    - `wheel`: diameter and width, m, and the grousers (height, m, and count).
    - `soil`: soil parameters.
    - `load`: vertical load W, N (> 0).
    - `slip`: slip ratio i, −1 <= i < 1, along the wheel's heading: driven (i >= 0)
      1 − v_x/(rω), skidding (i < 0) (rω − v_x)/v_x, −1 a locked wheel.
    - `yaw`: steering yaw angle β, rad, 0 < β < π/2 (the paper: 25°).
    - `options`: model readings (`Options()` is the reference).
    - `slip_angle`: slip angle β_s of the travel, rad, −90° < β_s <= 90° (None, the
      default: straight, with the lateral outputs 0 and left out of the program).
    - `throw`: what an input out of range or an infeasible point (`Status`) does. True:
      an error naming the parameter — at concrete inputs a `ParameterError` (the largest
      load the wheel carries, where it sinks past its axle), computed by one compiled
      program shared by every call; under jit, vmap or grad a run-time error
      (`equinox.error_if`). False: nothing is checked, and `Performance.status` says
      what happened (sweeps and optimisers, which must not stop at one bad point).

    **Returns:** a `Performance`; `ParameterError` if an input is an array (one point a
    call: batch with `jax.vmap`, or grids with `dw.sweep`).
    """
    for name, value, kind in (("wheel", wheel, Wheel), ("soil", soil, Soil), ("options", options, Options)):
        check_kind(name, value, kind)
    if not throw:
        return _model(wheel, soil, load, slip, yaw, options, slip_angle)
    if not _concrete_point(wheel, soil, load, slip, yaw, options, slip_angle):
        wheel, load, slip = check_operating_point(load, slip, wheel, soil, options, yaw=yaw, slip_angle=slip_angle)
        yaw = ensure_in_range(yaw, "yaw_deg", scale=INPUT_QUANTITIES["yaw_deg"].scale)
        out = _model(wheel, soil, load, slip, yaw, options, check_slip_angle(slip_angle))
        return raise_on_status(out, out.status)
    require_one_point(wheel=wheel, soil=soil, options=options, load=load, slip=slip, yaw=yaw, slip_angle=slip_angle)
    check_value("load", load)
    check_value("slip", slip)
    check_skid(slip, soil)
    check_value("yaw_deg", from_model("yaw_deg", yaw))
    if slip_angle is not None:
        check_value("slip_angle_deg", from_model("slip_angle_deg", slip_angle))
    out = _model_jit(wheel, soil, load, slip, yaw, options, slip_angle)
    status = int(out.status)
    if status == Status.SINKS_PAST_AXLE:
        most = float(_capacity_jit(0.5 * np.pi, wheel, soil, slip, options))
        raise ParameterError(
            f"load must be below {most:.4g} N for this wheel and soil at slip {float(slip):g}: "
            f"at {float(load):g} N the wheel sinks past its axle (theta_f > 90 deg)")
    if status == Status.NOT_CONVERGED:
        # The solve fails where the entry angle leaves its range (below 1e-6 rad: a load
        # far too small for the soil's stiffness) or the stresses overflow: name the
        # inputs that set the sinkage, so that the extreme one can be seen.
        given = {"diameter": wheel.diameter, "width": wheel.width, "load": load,
                 **{k: getattr(soil, SOIL_QUANTITIES[k].name) for k in _SINKAGE_KEYS}}
        raise ParameterError(
            f"{Status.NOT_CONVERGED.message} ("
            + ", ".join(f"{k} = {float(v):g}" for k, v in given.items())
            + "); one of these is outside the model's working range (e.g. a load far too small for the soil's moduli)")
    return out
