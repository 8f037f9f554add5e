"""The rolling wheel: drawbar pull, driving torque, sinkage, bulldozing (Eqs. 8–12)."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._contact import Contact, Status, solve_rolling
from ._params import INPUT_QUANTITIES, WHEEL_QUANTITIES, Options, ParameterError, Soil, Wheel, ensure_in_range
from ._stress import passive_pressure


class RollingPerformance(eqx.Module):
    """Outputs of the rolling-wheel model.

    **Fields:**

    - `contact`: the solved `Contact` (θf, θm, θr, sinkage, residual, status).
    - `drawbar_pull`: P_D, N (Eq. 9; net of R_B when bulldozing is on).
    - `bulldozing_resistance`: R_B, N (Eqs. 11–12), reported whether or not subtracted.
    - `torque`: driving torque T, N m (Eq. 10).
    - `lateral_force`: F_y, N, the soil's force against the side-slip at slip angle β_s
      (`lateral_integrals`; 0 without one). The drawbar pull is the longitudinal force F_x.
    - `aligning_moment`: M_z, N m, positive when it turns the wheel towards its direction
      of travel (0 without a slip angle).
    """

    contact: Contact
    drawbar_pull: jax.Array
    bulldozing_resistance: jax.Array
    torque: jax.Array
    lateral_force: jax.Array
    aligning_moment: jax.Array

    @property
    def theta_f(self):
        return self.contact.theta_f

    @property
    def theta_m(self):
        return self.contact.theta_m

    @property
    def sinkage(self):
        return self.contact.sinkage

    @property
    def status(self):
        return self.contact.status


def bulldozing_resistance(sinkage, wheel: Wheel, soil: Soil):
    """Bulldozing resistance of the rim pushing soil ahead of it (Eqs. 11–12), N.

    R_B = B (0.67·c·h·Kpc + 0.5·γ·h²·Kpγ), factors at δ = arctan(2 tan φ / 3); see
    `passive_pressure` and `bearing_factors` for how the printed Eq. 11 is read.

    **Arguments:** `sinkage` h, m; `wheel`; `soil`.
    """
    return wheel.width * passive_pressure(sinkage, soil)


def front_friction(state: Contact, resistance, wheel: Wheel, soil: Soil, slip_angle, options: Options):
    """Friction of the bulldozed soil sliding along the rim's front at slip angle β_s (the
    `front_friction` option), N, and its lever ahead of the axle, m.

    The soil that the front of the rim pushes ahead of it (R_B, Eqs. 11–12) moves with the
    wheel along the heading, and the wheel slides sideways past it: Coulomb friction
    tan φ on the soil–rim interface (Terzaghi 1943, passive pressure on a rough wall), a
    lateral force F_f = tan φ·R_B·sgn(j_f)(1 − exp(−|j_f|/K_lat)) against the side-slip,
    mobilised, as the side wall is, by the lateral travel of the wheel while it crosses
    its contact, j_f = (x_f − x_r) tan β_s (x_f = r sin θf, x_r = r sin θr). It acts at
    the front of the contact, x = x_f.
    """
    r = wheel.radius
    reach = r * (jnp.sin(state.theta_f) - jnp.sin(state.theta_r))
    mobilised = options.shear.signed_mobilised(reach * jnp.tan(slip_angle), soil.K_lateral, soil)
    return jnp.tan(soil.phi) * resistance * mobilised, r * jnp.sin(state.theta_f)


def require_one_point(**inputs) -> None:
    """Raise `ParameterError` if any input (or field of a Soil, Wheel or Options) is an array.

    The model evaluates one operating point a call; under `jax.vmap` every input is a
    scalar again, so this holds there too.
    """
    for name, value in inputs.items():
        fields = ({f: getattr(value, f) for f in value.__dataclass_fields__} if isinstance(value, eqx.Module)
                  else {"": value})
        for field, leaf in fields.items():
            shape = next((s for x in jax.tree.leaves(leaf) if (s := np.shape(x))), ())
            if shape:
                label = f"{name}.{field}" if field else name
                raise ParameterError(
                    f"{label} has shape {shape}: one operating point a call; batch with jax.vmap "
                    "(see the README) or evaluate grids with dw.sweep")


def check_operating_point(load, slip, wheel: Wheel, soil: Soil, options: Options, **others):
    """`(wheel, load, slip)` with run-time range checks of the load, slip and the wheel's
    fields that raise under jit too; every input given (`others` too, e.g. `yaw`) must be
    one point (`require_one_point`)."""
    require_one_point(load=load, slip=slip, wheel=wheel, soil=soil, options=options, **others)
    load, slip = ensure_in_range(load, "load"), ensure_skid(ensure_in_range(slip, "slip"), soil)
    # Wheel checks concrete values only; traced ones (under jit) are checked here.
    wheel = Wheel(**{q.name: None if getattr(wheel, q.name) is None else ensure_in_range(getattr(wheel, q.name), key)
                     for key, q in WHEEL_QUANTITIES.items()})
    if wheel.grouser_height is not None:
        wheel = eqx.tree_at(lambda w: w.grouser_height, wheel, eqx.error_if(
            wheel.grouser_height, wheel.grouser_height >= wheel.radius,
            "grouser_height must be below the wheel radius D/2 (the grousers stand on the rim)"))
    return wheel, load, slip


def _skid_message(what: str) -> str:
    return (f"slip: a skidding wheel (slip < 0) needs {what} at its slip; "
            "give a smaller skid or a soil with c1 > c2 and n > n1")


def skid_problems(slip, soil: Soil, xp=np):
    """`(θm, exponent)`: elementwise, does the skid `slip` leave θm = (c1 + c2·i)·θf at or
    below 0, or the sinkage exponent n(i) = n + n1·i at or below 0? (Driven slips keep
    both positive by the soil's own ranges.)"""
    n = soil.sinkage_exponent(slip)
    return (soil.c1 + soil.c2 * slip <= 0), (n <= 0)


def check_skid(slip, soil: Soil):
    """Raise `ParameterError` if a concrete skid leaves θm or n(i) at or below 0."""
    try:
        theta_m, exponent = (np.any(np.asarray(v)) for v in skid_problems(np.asarray(slip, float), soil))
    except (jax.errors.TracerArrayConversionError, jax.errors.ConcretizationTypeError):
        return
    if theta_m:
        raise ParameterError(_skid_message("theta_m = (c1 + c2·slip)·theta_f > 0"))
    if exponent:
        raise ParameterError(_skid_message("a sinkage exponent n + n1·slip > 0"))


def ensure_skid(slip, soil: Soil):
    """`slip` with run-time errors (under jit too) where `check_skid` would raise."""
    theta_m, exponent = skid_problems(slip, soil, jnp)
    slip = eqx.error_if(slip, theta_m, _skid_message("theta_m = (c1 + c2·slip)·theta_f > 0"))
    return eqx.error_if(slip, exponent, _skid_message("a sinkage exponent n + n1·slip > 0"))


def check_slip_angle(slip_angle):
    """`slip_angle` (rad, or None) with a run-time range check that raises under jit too."""
    return None if slip_angle is None else ensure_in_range(slip_angle, "slip_angle_deg",
                                                              scale=INPUT_QUANTITIES["slip_angle_deg"].scale)


def raise_on_status(tree, status):
    """`tree` unchanged, with a run-time error (under jit too) carrying the `Status`
    message if any `status` is not ok."""
    for bad in (Status.SINKS_PAST_AXLE, Status.NOT_CONVERGED, Status.SKID_OUTSIDE_MODEL):
        tree = eqx.error_if(tree, status == bad, bad.message)
    return tree


def rolling_performance(wheel: Wheel, soil: Soil, load, slip, options: Options = Options(), *,
                        slip_angle=None, throw: bool = True) -> RollingPerformance:
    """Drawbar pull, driving torque, sinkage and bulldozing of a rigid wheel (Eqs. 1–12),
    smooth or grousered, and its lateral force and aligning moment at a slip angle.

    The entry angle solves the load balance W = r·B ∫(σ cos θ + τ sin θ) dθ (Eq. 8); then
    P_D = r·B ∫(τ cos θ − σ sin θ) dθ − R_B (Eq. 9) and T = r²·B ∫ τ dθ (Eq. 10), with the
    grousers' shear surface in τ (`grouser_terms`). At a slip angle β_s the lateral
    shear and the leading side wall give F_y and M_z (Ishigami et al. 2007,
    `lateral_integrals`), evaluated at the same solved θf (under a lateral shear law that
    follows each rim point's path, the rim's part from the solve's own evaluations, as
    P_D and T are). Works under jit, vmap and grad in every argument.

    **Arguments:**

    - `wheel`: diameter D and width B, m, and the grousers (`Wheel`).
    - `soil`: soil parameters.
    - `load`: vertical load W, N (> 0).
    - `slip`: slip ratio i, −1 <= i < 1, of the velocity component v_x along the wheel's
      heading: driven (i >= 0) i = 1 − v_x/(rω) (Eq. 2), skidding (i < 0)
      i = (rω − v_x)/v_x, −1 a locked wheel (docs/model.md, "Skid").
    - `options`: model readings (`Options()` is the reference).
    - `slip_angle`: β_s, rad, −90° < β_s <= 90° (None, the default: the straight wheel,
      whose programs leave the lateral terms out; 0 gives the same outputs). F_y and M_z
      are odd in β_s, every other output even.
    - `throw`: raise a run-time error naming the parameter if the load or slip is out of
      range or the point is infeasible (`Status`); with False nothing is checked and the
      contact's status says what happened (sweeps).

    **Returns:** a `RollingPerformance`; `ParameterError` if an input is an array (one
    point a call: batch with `jax.vmap`).
    """
    if throw:
        wheel, load, slip = check_operating_point(load, slip, wheel, soil, options, slip_angle=slip_angle)
        slip_angle = check_slip_angle(slip_angle)
    state, horizontal, torque, lateral = solve_rolling(wheel, soil, load, slip, options, slip_angle)
    resistance = bulldozing_resistance(state.sinkage, wheel, soil)
    pull = horizontal - resistance if options.bulldozing else horizontal
    lateral_force, aligning_moment, *wall = (jnp.zeros_like(torque), jnp.zeros_like(torque)) if lateral is None else lateral
    if wall:   # the side wall's friction along the heading (`wall_friction`)
        pull = pull - wall[0]
    if lateral is not None and options.front_friction and options.bulldozing:
        friction, lever = front_friction(state, resistance, wheel, soil, slip_angle, options)
        lateral_force, aligning_moment = lateral_force + friction, aligning_moment - lever * friction
    out = RollingPerformance(contact=state, drawbar_pull=pull, bulldozing_resistance=resistance, torque=torque,
                             lateral_force=lateral_force, aligning_moment=aligning_moment)
    return raise_on_status(out, out.status) if throw else out
