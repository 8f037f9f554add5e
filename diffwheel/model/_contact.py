"""The contact state of a rolling wheel: the entry-angle solve of the load balance (Eq. 8).

θf is found by a safeguarded secant iteration (`_secant_solve`) and differentiated by the
implicit-function theorem (`implicit_root`) on the load balance (`_load_balance`), never
through the iterations.
"""

from __future__ import annotations

import enum
import functools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._elementary import cos, sin, sin_cos
from ._implicit import implicit_root
from ._params import Options, Soil, Wheel
from ._path import path_mobilisation
from ._quadrature import clustered_rule, gauss_legendre
from ._stress import (
    equivalent_angle,
    lateral_shear_displacement,
    passive_pressure,
    passive_pressure_coefficients,
    rolling_shear_displacement,
    shear_displacements,
    shear_velocities,
    skid_scale,
    velocity_reversal,
)


class Status(enum.IntEnum):
    """Outcome of a point's evaluation, carried by every output that has one."""

    OK = 0
    SINKS_PAST_AXLE = 1
    NOT_CONVERGED = 2
    # A skid (slip < 0) that leaves θm = (c1 + c2·i)·θf or n(i) at or below 0: outside the
    # model (docs/model.md, "Skid"), flagged where a concrete call raises.
    SKID_OUTSIDE_MODEL = 3

    @property
    def label(self) -> str:
        """Short name (`ok`, `sinks_past_axle`, `not_converged`, `skid_outside_model`), as in
        file attributes."""
        return self.name.lower()

    @property
    def message(self) -> str:
        """What went wrong and what to do, in one line."""
        return _STATUS_MESSAGES[self]


_STATUS_MESSAGES = {
    Status.OK: "ok",
    Status.SINKS_PAST_AXLE: "load: the wheel sinks past its axle (theta_f reaches 90 deg) before it carries this "
                            "load; reduce the load or enlarge the wheel",
    Status.NOT_CONVERGED: "theta_f: the load-balance solve did not converge for these inputs",
    Status.SKID_OUTSIDE_MODEL: "slip: a skidding wheel (slip < 0) needs theta_m = (c1 + c2·slip)·theta_f > 0 and a "
                               "sinkage exponent n + n1·slip > 0 at its slip; give a smaller skid or a soil with "
                               "c1 > c2 and n > n1",
}

_AXLE = 0.5 * np.pi            # θf at which the wheel has sunk to its axle
_LOG_AXLE = float(np.log(_AXLE))
_LOG_MIN = float(np.log(1e-6))
# (ln θf) bounds of the solve, for the layers above that solve θf jointly with another unknown.
LOG_ENTRY_ANGLE_BOUNDS = (_LOG_MIN, _LOG_AXLE)
# On |ln W(θf) − ln W| before the last step: that step is taken without another
# evaluation (the other integrals follow it to first order), and leaves an error of
# order tolerance^1.6, below 1e-12.
_TOLERANCE = 1e-8
_MAX_ITERATIONS = 40
_COARSE_STEPS, _COARSE_NODES = 3, 6


def max_stress_angle(theta_f, slip, soil: Soil):
    """θm = (c1 + c2·i)·θf (Eq. 1), rad."""
    return (soil.c1 + soil.c2 * slip) * theta_f


def rim_nodes(theta_f, theta_m, theta_r, nodes: int):
    """Quadrature nodes and weights over [θr, θf], split at θm, clustered at both ends.

    Front region: θ = θf − (θf − θm)·s; rear region: θ = θr + (θm − θr)·s, with the
    clustered rule s = u³ (`clustered_rule`). With `nodes` = 16 on each region (the
    default) every rolling and steering output is within ~1e-10 relative of adaptive
    quadrature over n 0.8–1.3, K 0.003–0.03 m and slip 0.02–0.7; 12 give ~1e-7.

    Rear node k maps (Eq. 4, `equivalent_angle`) onto the equivalent front angle
    θe = front node k, so both regions share one evaluation of the pressure law
    (`rim_radial_stress`).

    **Returns:** `(theta, weight)` of shape `(2·nodes,)`, front then rear, with
    Σ weight·f(theta) ≈ ∫ f dθ.
    """
    s, w = clustered_rule(nodes)
    theta = jnp.concatenate([theta_f - (theta_f - theta_m) * s, theta_r + (theta_m - theta_r) * s])
    weight = jnp.concatenate([(theta_f - theta_m) * w, (theta_m - theta_r) * w])
    return theta, weight


def rim_radial_stress(cos_front, theta_f, slip, wheel: Wheel, soil: Soil, options: Options, sinkage_angle=None):
    """Radial stress at the `rim_nodes` (front then rear) from the cosines of the front
    nodes, which are the equivalent angles θe of both regions, Pa; with the sinkage
    exponent at the slip angle `sinkage_angle` (`_sinkage_angle`; None: at the slip alone).

    cos θf by the polynomial (`_elementary`): XLA evaluates a per-point factor inside the
    loop over the nodes, once a node, and its own float64 `cos` is a library call."""
    half = options.pressure.stress(cos_front - cos(theta_f), wheel, soil, soil.sinkage_exponent(slip, sinkage_angle))
    return jnp.concatenate([half, half])


def rim_stresses(theta, theta_f, wheel: Wheel, soil: Soil, slip, options: Options):
    """Radial and shear stress of the rolling rim at any angles `theta` (Eqs. 1, 3–7), Pa;
    zero outside the contact [θr, θf].

    For a grousered wheel τ is the shear stress on its shear surface r_s = q·r
    (`grouser_terms`): (c + (σ/q) tan φ)(1 − e^(−j_s/K)), with the normal stress σ/q there.

    **Returns:** `(sigma, tau)`, shaped like `theta`.
    """
    theta_e = equivalent_angle(theta, theta_f, max_stress_angle(theta_f, slip, soil), options.theta_r)
    inside = (theta >= options.theta_r) & (theta <= theta_f)
    sigma = options.pressure.stress(jnp.cos(theta_e) - jnp.cos(theta_f), wheel, soil, soil.sinkage_exponent(slip))
    sigma = jnp.where(inside, sigma, 0.0)
    scale = skid_scale(slip)
    if wheel.grousered:
        ratio = 1.0 + grouser_terms(wheel, soil, options)
        j = shear_displacements(theta, theta_f, slip, wheel.radius, ratio)
        tau = options.shear.strength(sigma / ratio, soil) * options.shear.signed_mobilised(j, soil.K * scale, soil)
        return sigma, jnp.where(inside, tau, 0.0)
    j = shear_displacements(theta, theta_f, slip, wheel.radius)
    tau = options.shear.strength(sigma, soil) * options.shear.signed_mobilised(j, soil.K * scale, soil)
    return sigma, jnp.where(inside, tau, 0.0)


def grouser_terms(wheel: Wheel, soil: Soil, options: Options):
    """ε = λ·h_g/r of a grousered wheel (docs/model.md, "Grousers"): its soil shears on the
    cylinder r_s = r + λ·h_g = (1 + ε)·r, with the lug coefficient λ of the grouser law
    (`options.grousers`, `TrappedSoil` by default).

    On that surface the shear displacement is j_s = r[(1 + ε)(θf − θ) − (1 − i)(sin θf − sin θ)]
    (the surface moves at r_s·ω, the centre at r(1 − i)ω); the normal force per radian is
    the rim's, r·B·σ, spread over r_s·B, so the normal stress there is σ/(1 + ε) and the
    tangential force per radian r_s·B·τ_s = B(c·r_s + r·σ tan φ)(1 − e^(−j_s/K)) never
    exceeds the Mohr–Coulomb strength of the surface.

    **Returns:** ε, dimensionless, exactly 0 at h_g = 0 or N_g = 0.
    """
    height, count = wheel.grousers
    return options.grousers.lug_coefficient(height, count, wheel.radius, soil) * (height / wheel.radius)


# Jitted although it is called inside other jitted functions: the entry-angle solve
# calls it at four places with two rule sizes, and a jitted function is traced (and
# lowered) once for each rule size; XLA inlines it, so the program is the same.
@functools.partial(jax.jit, static_argnames=("nodes", "with_lateral"))
def rim_integrals(theta_f, wheel: Wheel, soil: Soil, slip, options: Options, nodes: int | None = None,
                  slip_angle=None, sinkage_angle=None, with_lateral: bool = False):
    """The three rim integrals of the rolling wheel (Eqs. 8–10), for scalar inputs.

    - vertical: W = r·B ∫ (σ cos θ + τ sin θ) dθ, N
    - horizontal: r·B ∫ (τ cos θ − σ sin θ) dθ (drawbar pull before bulldozing), N
    - torque: T = r²·B ∫ τ dθ, N m

    For a grousered wheel (`Wheel.grousered`) the soil shears on the cylinder
    r_s = (1 + ε)·r (`grouser_terms`): τ becomes τ_t = (1 + ε)·τ_s in W and the pull, with
    τ_s = strength(σ/(1 + ε))·mobilised(j_s) the shear stress on that surface, and
    (1 + ε)²·τ_s in T (lever r_s).

    `nodes` overrides `options.nodes` (the solve's first steps use a coarser rule; under a
    lateral shear law that follows each rim point's path, that path is then integrated
    without its graded panels, `path_mobilisation`).

    A skidding wheel (i < 0) shears with the displacement of `shear_displacements`, odd
    in j (`ShearLaw.signed_mobilised`). `slip_angle` β_s (rad) is given when the lateral
    shear law couples τ_x to the lateral displacement (`LateralShearLaw.couples`); τ is
    then the law's τ_x. `sinkage_angle` β_s is given when the sinkage exponent depends on
    it (`_sinkage_angle`).

    `with_lateral` (under a lateral shear law that follows each rim point's path, with
    `slip_angle`): the rim's lateral shear force and its moment (`_lateral_shear_sums`) as
    well, from the same path, which is most of either's cost (`_shares_path`).

    **Returns:** `(vertical, horizontal, torque)`, and with `with_lateral` the rim's lateral
    shear force, N, and its moment, N m.
    """
    graded = nodes is None
    nodes = options.nodes if nodes is None else nodes
    theta_m = max_stress_angle(theta_f, slip, soil)
    theta, weight = rim_nodes(theta_f, theta_m, options.theta_r, nodes)
    sin, cos = sin_cos(theta)
    sigma = rim_radial_stress(cos[:nodes], theta_f, slip, wheel, soil, options, sinkage_angle)
    scale = skid_scale(slip)
    if wheel.grousered:
        # Each grouser term is added to the smooth rim's expression as a term that is
        # exactly 0 at ε = 0 (h_g = 0 or N_g = 0), so that such a wheel gives the smooth
        # rim's integrals bit for bit (whatever XLA fuses or contracts).
        relative = grouser_terms(wheel, soil, options)
        j = _surface_displacement(theta, theta_f, wheel, slip, relative)   # r[(1 + ε)(θf − θ) − ...]
        if slip_angle is None:
            mobilised = options.shear.signed_mobilised(j, soil.K * scale, soil)
            strength = options.shear.strength(sigma, soil)
            # (1 + ε)·strength(σ/(1 + ε)) − strength(σ): the surface's extra strength a radian.
            extra = (1.0 + relative) * options.shear.strength(sigma / (1.0 + relative), soil) - strength
            tau = strength * mobilised + extra * mobilised
        else:
            # The lateral shear law's τ_x (and τ_y) on the surface r_s, normal stress σ/(1 + ε).
            tau, tau_y = (
                (1.0 + relative) * t for t in _rim_shear(theta, theta_f, sigma / (1.0 + relative), j, wheel, soil,
                                                         slip, options, slip_angle, 1.0 + relative, graded))
        tau_torque = tau + tau * relative
    else:
        relative = None
        j = shear_displacements(theta, theta_f, slip, wheel.radius)
        tau, tau_y = _rim_shear(theta, theta_f, sigma, j, wheel, soil, slip, options, slip_angle, graded=graded)
        tau_torque = tau
    rb = wheel.radius * wheel.width
    vertical = rb * jnp.sum(weight * (sigma * cos + tau * sin))
    horizontal = rb * jnp.sum(weight * (tau * cos - sigma * sin))
    torque = rb * wheel.radius * jnp.sum(weight * tau_torque)
    if with_lateral:
        return vertical, horizontal, torque, *_lateral_shear_sums(weight, tau_y, sin, wheel, relative)
    return vertical, horizontal, torque


def _lateral_shear_sums(weight, tau_y, sin_theta, wheel: Wheel, relative=None):
    """The rim's lateral shear force r·B ∑ w τ_y, N, and its moment ∑ x dF at
    x = r_s sin θ ahead of the axle, N m (r_s = (1 + ε)r on a grousered wheel, `relative`
    ε), from τ_y at the rim nodes (`lateral_integrals`)."""
    r = wheel.radius
    lever = r**2 if relative is None else r * (r + relative * r)
    return r * wheel.width * jnp.sum(weight * tau_y), lever * wheel.width * jnp.sum(weight * tau_y * sin_theta)


def _rim_shear(theta, theta_f, sigma, j, wheel: Wheel, soil: Soil, slip, options: Options, slip_angle,
               tip_ratio=None, graded: bool = True):
    """`(τ_x, τ_y)` at the rim nodes from the (skid-scaled) longitudinal displacement j: the
    shear law's τ_x on its own (τ_y None), or the lateral shear law's stresses at slip
    angle `slip_angle` (on the shear surface r_s = `tip_ratio`·r of a grousered rim);
    `graded` as `_rim_path`. Where only τ_x is used, XLA leaves τ_y out of the program."""
    scale = skid_scale(slip)
    if slip_angle is None:
        return options.shear.strength(sigma, soil) * options.shear.signed_mobilised(j, soil.K * scale, soil), None
    tan_beta = jnp.tan(slip_angle)
    j_y = lateral_shear_displacement(theta, theta_f, slip, wheel.radius, tan_beta)
    return options.lateral_shear.stresses(options.shear, sigma, j, j_y, soil, soil.K * scale, soil.K_lateral * scale,
                                          _rim_path(theta, theta_f, slip, wheel.radius, tan_beta, tip_ratio,
                                                    options, graded))


def _rim_path(theta, theta_f, slip, radius, tan_beta, tip_ratio, options: Options, graded: bool = True):
    """The lateral shear law's `path` argument (`LateralShearLaw.stresses`): modulus ↦ the
    mobilised fraction along each rim point's path at the nodes `theta`, where the law
    follows it, else None; `graded` as `path_mobilisation`."""
    if not options.lateral_shear.follows_path:
        return None

    # Where the panels are graded is a numerical choice, not a function of the inputs.
    reversal = jax.lax.stop_gradient(velocity_reversal(slip, tip_ratio))
    return functools.partial(path_mobilisation, theta, theta_f, shear_velocities, (slip, radius, tan_beta, tip_ratio),
                             reversal, graded=graded)


def _surface_displacement(theta, theta_f, wheel: Wheel, slip, relative):
    """The (skid-scaled, `shear_displacements`) displacement on a grousered wheel's shear
    surface r_s = (1 + ε)r: the rim's plus ε·r(θf − θ), times 1 + i when skidding. Driven,
    one expression as the grousered rim has always computed it, so that its rounding is
    unchanged."""
    arc = (relative * wheel.radius) * (theta_f - theta)
    driven = rolling_shear_displacement(theta, theta_f, slip, wheel.radius) + arc
    skid = shear_displacements(theta, theta_f, slip, wheel.radius) + arc * (1.0 + slip)
    return jnp.where(slip < 0, skid, driven)


def _shares_path(slip_angle, options: Options) -> bool:
    """Whether the rim's lateral shear comes from the rim integrals' own evaluation
    (`rim_integrals(with_lateral=True)`): at a slip angle, under a lateral shear law that
    follows each rim point's path, whose integral costs most of either; the side wall is
    then summed apart (`_lateral_outputs`). Other laws keep `lateral_integrals` apart
    from the solve, so that their programs are those of the straight wheel."""
    return slip_angle is not None and options.lateral_shear.follows_path


def _coupled(slip_angle, options: Options):
    """`slip_angle` where the lateral shear law makes the rim integrals depend on it, else None."""
    return slip_angle if slip_angle is not None and options.lateral_shear.couples else None


def _sinkage_angle(slip_angle, soil: Soil):
    """`slip_angle` where the sinkage exponent depends on it (`n2` given), else None."""
    return slip_angle if slip_angle is not None and soil.n2 is not None else None


def side_wall_nodes(theta_f, theta_r, r, nodes: int):
    """The leading side wall's quadrature, x = r sin α for α in [max(θr, −θf), θf]: `(sin α,
    H, x_f − x, dx)` at the nodes, H = r(cos α − cos θf) the wall's depth there and dx the
    weights of ∫ dx. Behind −θf (a rebound past it) the rim is above the surface and no
    wall is submerged: the interval ends there, so that the integrands, analytic in α on
    it, take plain Gauss–Legendre (H's corner at −θf would cost it its accuracy)."""
    u, w = gauss_legendre(nodes)
    theta_r = jnp.maximum(theta_r, -theta_f)
    alpha = theta_r + (theta_f - theta_r) * u
    sin_alpha, cos_alpha = sin_cos(alpha)
    half_sum, half_difference = 0.5 * (theta_f + alpha), 0.5 * (theta_f - alpha)
    depth = jnp.maximum(2.0 * r * sin(half_sum) * sin(half_difference), 0.0)
    travel = 2.0 * r * cos(half_sum) * sin(half_difference)         # x_f − x = r(sin θf − sin α)
    return sin_alpha, depth, travel, (theta_f - theta_r) * w * r * cos_alpha


def side_wall_slip(theta_f, depth, sin_alpha, travel, slip, r, soil: Soil):
    """The slip of the side wall in its own plane, over v_x, of the strip at x = r sin α:
    `(u_x, |u|, j_t)`, the slip along the heading and its size at the strip's centre of
    pressure, and the distance j_t = |u|(x_f − x) the strip has slid past its soil since
    the soil met the front, m (`travel` = x_f − x; docs/model.md, "Slip angle").

    The wall turns with the wheel: its point d below the axle at x moves, relative to the
    soil, by v_x(1 − (d/r)/κ) along the heading and −v_x(x/r)/κ vertically (1/κ = rω/v_x:
    1/(1 − i) driven, 1 + i skidding, 0 locked). It is taken at the strip's centre of
    pressure d_c = r cos θf + ζ_c, ζ_c = H(α_p/2 + 2β_p H/3)/(α_p + β_p H) for the passive
    pressure p(z) = α_p z + β_p z² (Eq. 11) of the strip of depth H = `depth`.
    """
    a_p, b_p = passive_pressure_coefficients(soil)
    weight = a_p + b_p * depth
    positive = weight > 0.0
    centre = depth * jnp.where(positive, (0.5 * a_p + (2.0 / 3.0) * b_p * depth) / jnp.where(positive, weight, 1.0),
                               0.5)
    turns = jnp.where(slip >= 0.0, 1.0 / (1.0 - jnp.where(slip >= 0.0, slip, 0.0)), 1.0 + slip)   # 1/κ = rω/v_x
    along, down = 1.0 - (r * cos(theta_f) + centre) / r * turns, sin_alpha * turns
    squared = along**2 + down**2
    # The double `where` keeps the derivative of √ finite where the wall does not slide.
    size = jnp.where(squared > 0.0, jnp.sqrt(jnp.where(squared > 0.0, squared, 1.0)), 0.0)
    return along, size, size * travel


# Where the side wall's pressure, mobilised by |j_w|, is smoothed at β_s = 0: |j_w| is
# read as √(j_w² + (ε K_lat)²) − ε K_lat, so that F_x is differentiable there.
WALL_FRICTION_SMOOTHING = 1e-3


def lateral_integrals(theta_f, wheel: Wheel, soil: Soil, slip, slip_angle, options: Options):
    """Lateral force and aligning moment of a wheel travelling at slip angle β_s
    (Ishigami et al. 2007), for scalar inputs.

    - rim: τ_y = (c + σ tan φ)(1 − exp(−j_y/K_lat)), j_y = r(1 − i)(θf − θ) tan β_s
      (`lateral_shear_displacement`): F_τ = r·B ∫ τ_y dθ, at x = r sin θ ahead of the
      axle; on a grousered wheel the shear surface r_s = (1 + ε)r of `grouser_terms`,
      F_τ = B ∫ (c·r_s + r·σ tan φ)(1 − exp(−j_y/K_lat)) dθ at x = r_s sin θ;
    - leading side wall: the passive pressure p(H) of Eq. 11 on the submerged disc,
      H(x) = √(r² − x²) − r cos θf deep at x = r sin α, α ∈ [max(θr, −θf), θf], mobilised
      by the soil's lateral displacement beside the wall, j_w = (x_f − x) tan β_s, or
      along the wall's resultant displacement (the law `side_wall`, `SideWallLaw`;
      `side_wall_integrals`): F_s = ∫ q dx, q = p(H)(1 − exp(−j_w/K_lat)) under `"lateral"`;
    - F_y = F_τ + F_s, N, the soil's force against the side-slip (> 0 for β_s > 0);
    - M_z = −∫ x dF_y, N m: positive (aligning) when the lateral force acts behind the
      axle, where it turns the wheel towards its direction of travel.

    σ is the rolling stress (Eqs. 3–4); the vertical balance does not involve τ_y
    (Ishigami et al.'s F_z), so θf is the straight wheel's at the same slip.

    **Returns:** `(lateral_force, aligning_moment)`, and with the option `wall_friction`
    the side wall's friction along the heading (`wall_friction`) third.
    """
    # Behind a barrier, XLA cannot merge these nodes with the rolling or steering ones, so
    # that their programs, and results, stay those of the straight wheel.
    theta_f, wheel, soil, slip, slip_angle, options = jax.lax.optimization_barrier(
        (theta_f, wheel, soil, slip, slip_angle, options))
    nodes = options.nodes
    r = wheel.radius
    theta_m = max_stress_angle(theta_f, slip, soil)
    theta, weight = rim_nodes(theta_f, theta_m, options.theta_r, nodes)
    sin_theta, cos_theta = sin_cos(theta)
    sigma = rim_radial_stress(cos_theta[:nodes], theta_f, slip, wheel, soil, options,
                              _sinkage_angle(slip_angle, soil))
    tan_beta = jnp.tan(slip_angle)
    j_y = lateral_shear_displacement(theta, theta_f, slip, r, tan_beta)
    scale = skid_scale(slip)
    relative = grouser_terms(wheel, soil, options) if wheel.grousered else None
    if options.lateral_shear.couples:
        # τ_y from both displacements (on the shear surface r_s of a grousered rim, normal
        # stress σ/(1 + ε), over r_s·B dθ).
        if wheel.grousered:
            j_x = _surface_displacement(theta, theta_f, wheel, slip, relative)
            tau_y = (1.0 + relative) * options.lateral_shear.stresses(
                options.shear, sigma / (1.0 + relative), j_x, j_y, soil, soil.K * scale, soil.K_lateral * scale,
                _rim_path(theta, theta_f, slip, r, tan_beta, 1.0 + relative, options))[1]
        else:
            j_x = shear_displacements(theta, theta_f, slip, r)
            tau_y = options.lateral_shear.stresses(options.shear, sigma, j_x, j_y, soil, soil.K * scale,
                                                   soil.K_lateral * scale,
                                                   _rim_path(theta, theta_f, slip, r, tan_beta, None, options))[1]
    else:
        mobilised = options.shear.signed_mobilised(j_y, soil.K_lateral * scale, soil)
        tau_y = options.shear.strength(sigma, soil) * mobilised
        if wheel.grousered:
            # On the grousered wheel's shear surface r_s = (1 + ε)r (`grouser_terms`): the
            # rim's normal force, its strength over r_s·B dθ.
            extra = (1.0 + relative) * options.shear.strength(sigma / (1.0 + relative), soil) - options.shear.strength(
                sigma, soil)
            tau_y = tau_y + extra * mobilised
    return _lateral_totals(*_lateral_shear_sums(weight, tau_y, sin_theta, wheel, relative),
                           side_wall_integrals(theta_f, r, soil, slip, tan_beta, options))


def _lateral_totals(shear_force, shear_moment, wall):
    """`lateral_integrals`' outputs from the rim's lateral shear force and moment
    (`_lateral_shear_sums`) and the side wall's outputs (`side_wall_integrals`)."""
    wall_force, wall_moment, *friction = wall
    # 0.0 - : +0 at β_s = 0, not -0
    return (shear_force + wall_force, 0.0 - (shear_moment + wall_moment), *friction)


def side_wall_integrals(theta_f, r, soil: Soil, slip, tan_beta, options: Options):
    """The leading side wall's lateral force, N, and its moment ∫ x dF, N m, at slip angle
    β_s = arctan(`tan_beta`) (`lateral_integrals`), and with the option `wall_friction` its
    friction along the heading, N, third (`wall_friction`): the pressure of the law
    `options.side_wall` summed over the wall's nodes (`side_wall_nodes`)."""
    sin_alpha, depth, travel, dx = side_wall_nodes(theta_f, options.theta_r, r, options.nodes)
    # The in-plane slip only where a law uses it, so that the reference's program is unchanged.
    in_plane = (side_wall_slip(theta_f, depth, sin_alpha, travel, slip, r, soil)
                if options.side_wall.slides or options.wall_friction else None)
    j_w = travel * tan_beta
    j_t = None if in_plane is None else in_plane[2]
    passive = passive_pressure(depth, soil)
    if options.wall_friction:
        # The friction's normal force grows as |j_w|: smoothed, so that F_x is
        # differentiable at β_s = 0 (`WALL_FRICTION_SMOOTHING`).
        eps = WALL_FRICTION_SMOOTHING * soil.K_lateral
        magnitude = jnp.where(j_w == 0.0, 0.0, jnp.sqrt(j_w**2 + eps**2) - eps)
        pressure, normal = options.side_wall.pressure(options.shear, passive, j_w, j_t, soil, magnitude)
    else:
        pressure = options.side_wall.pressure(options.shear, passive, j_w, j_t, soil)
    out = (jnp.sum(dx * pressure), jnp.sum(dx * pressure * r * sin_alpha))
    return (*out, wall_friction(normal, dx, in_plane, soil, options)) if options.wall_friction else out


def wall_friction(normal, dx, in_plane, soil: Soil, options: Options):
    """Friction of the leading side wall along the heading at slip angle β_s (the
    `wall_friction` option), N: > 0 against the travel, subtracted from the drawbar pull;
    at the side wall's nodes of `side_wall_integrals` (`side_wall_nodes`, weights dx), with
    the wall's normal pressure there, `normal`, and its slip in its plane, `in_plane`
    (`side_wall_slip`).

    The leading wall presses the soil beside it with the side wall's normal pressure q per
    length (`SideWallLaw.pressure` of the law `side_wall`, with the lateral displacement
    |j_w|, smoothed, for j_w's share) and slides past it: Coulomb friction tan φ on the
    wall (Terzaghi's rough wall), against the wall's slip in its own plane, u = (u_x, u_z)
    over v_x at the strip's centre of pressure (the wall turns with the wheel). The strip
    has slid |u|(x_f − x) since its soil met the front. The friction along the heading:

        F_w = tan φ ∫ q·m(|u|(x_f − x), K)·u_x/|u| dx.

    A locked or braked wheel's wall slides forward and resists; a driven wheel's, turning
    faster than it travels, slides backwards below the axle and pushes. *Left out:* the
    friction's vertical part (in the load balance) and its moment about the axle (in T).
    """
    along, length, j_t = in_plane
    slid = options.shear.signed_mobilised(j_t, soil.K, soil)
    direction = along / jnp.where(length > 0.0, length, 1.0)
    return jnp.tan(soil.phi) * jnp.sum(dx * normal * slid * direction)


def load_capacity(theta_f, wheel: Wheel, soil: Soil, slip, options: Options = Options()):
    """Vertical load W(θf) that the rim carries at entry angle θf (Eq. 8), N."""
    return rim_integrals(theta_f, wheel, soil, slip, options)[0]


def load_residual(theta_f, wheel: Wheel, soil: Soil, load, slip, options: Options = Options()):
    """Load-balance residual W(θf) − W of Eq. 8, N: zero at the solved entry angle."""
    return load_capacity(theta_f, wheel, soil, slip, options) - load


def bekker_entry_angle(wheel: Wheel, soil: Soil, load, slip, options: Options = Options(), sinkage_angle=None):
    """Entry angle from Bekker's closed-form rigid-wheel sinkage, rad.

    z = [3W / ((3 − n)·B·k·√D)]^(2/(2n+1)) with σ = k·z^n (k = k_eq / r^n, n at the
    slip), i.e. without shear stresses and the θm shift; the solve starts here.
    """
    r, n = wheel.radius, soil.sinkage_exponent(slip, sinkage_angle)
    k = options.pressure.modulus(wheel, soil, n) / r**n
    three_minus_n = jnp.maximum(3.0 - n, 0.1)
    z = (3.0 * load / (three_minus_n * wheel.width * k * jnp.sqrt(wheel.diameter))) ** (2.0 / (2.0 * n + 1.0))
    return jnp.arccos(jnp.clip(1.0 - z / r, 0.0, 1.0 - 1e-12))


def _load_balance(theta_f, params):
    """The load-balance residual W(θf) − W of Eq. 8 (N) and the outputs at θf: the other
    two rim integrals (horizontal, torque), and where the rim's lateral shear shares their
    path (`_shares_path`) its force and moment: the system `_entry_angle` solves and
    differentiates."""
    wheel, soil, load, slip, options, slip_angle = params
    vertical, *others = rim_integrals(theta_f, wheel, soil, slip, options, slip_angle=_coupled(slip_angle, options),
                                      sinkage_angle=_sinkage_angle(slip_angle, soil),
                                      with_lateral=_shares_path(slip_angle, options))
    return vertical - load, tuple(others)


def _lateral_outputs(theta_f, params):
    """At a slip angle, the lateral force and aligning moment at θf (`lateral_integrals`),
    or, where the rim's lateral shear shares the rim integrals' path (`_shares_path`), the
    side wall's outputs alone (`side_wall_integrals`), else (): outputs of `_entry_angle`
    that do not enter the residual."""
    wheel, soil, load, slip, options, slip_angle = params
    if slip_angle is None:
        return ()
    if _shares_path(slip_angle, options):
        return side_wall_integrals(theta_f, wheel.radius, soil, slip, jnp.tan(slip_angle), options)
    return lateral_integrals(theta_f, wheel, soil, slip, slip_angle, options)


def _secant_solve(params):
    """Safeguarded secant iteration on g(x) = ln W(e^x) − ln W, x = ln θf.

    W(θf) is close to the power law of Bekker's rigid wheel, W ∝ θf^(2n+1), so g is
    nearly linear in x with slope 2n + 1: that slope takes the first step from Bekker's
    sinkage, and secants through the last two iterates take the next ones. Each step
    needs only the value of the rim integrals, much cheaper than a value and its slope by
    forward mode. Steps leaving the bracket of the root fall back to bisection. The first
    steps use a coarse rule (`_COARSE_NODES`); they only need to bring the iterate near
    the root.

    Returns (θf, (rim, lateral), g): the outputs of `_load_balance` at the solution (the
    other rim integrals, and the rim's lateral shear where it shares their path,
    extrapolated to it), those of `_lateral_outputs` (evaluated there), and g at the last
    evaluation.
    """
    wheel, soil, load, slip, options, slip_angle = params

    coupled, sinkage_angle = _coupled(slip_angle, options), _sinkage_angle(slip_angle, soil)
    with_lateral = _shares_path(slip_angle, options)

    def evaluate(x, nodes=None):
        vertical, *others = rim_integrals(jnp.exp(x), wheel, soil, slip, options, nodes, coupled, sinkage_angle,
                                          with_lateral)
        return jnp.log(vertical) - jnp.log(load), jnp.stack(others)

    def step(x, g, dg, lo, hi):
        newton = x - g / dg
        inside = jnp.isfinite(newton) & (newton > lo) & (newton < hi)
        # An overshoot past the axle first probes the axle itself: that settles at once
        # whether the load can be carried at all.
        probe_axle = (newton >= hi) & (hi == _LOG_AXLE)
        return jnp.where(inside, newton, jnp.where(probe_axle, _LOG_AXLE, 0.5 * (lo + hi)))

    def bracket(x, g, lo, hi):
        return jnp.where(g < 0, x, lo), jnp.where(g > 0, x, hi)

    def secant(x_old, g_old, x, g, fallback):
        slope = (g - g_old) / (x - x_old)
        return jnp.where(jnp.isfinite(slope) & (slope > 0), slope, fallback)

    power_law_slope = 2.0 * soil.sinkage_exponent(slip, sinkage_angle) + 1.0
    x = jnp.clip(jnp.log(bekker_entry_angle(wheel, soil, load, slip, options, sinkage_angle)), _LOG_MIN, _LOG_AXLE)
    lo, hi = jnp.asarray(_LOG_MIN), jnp.asarray(_LOG_AXLE)
    g, _ = evaluate(x, _COARSE_NODES)
    lo, hi = bracket(x, g, lo, hi)

    def coarse_step(_, state):
        x, g, slope, lo, hi = state
        x_new = step(x, g, slope, lo, hi)
        g_new, _ = evaluate(x_new, _COARSE_NODES)
        return (x_new, g_new, secant(x, g, x_new, g_new, slope), *bracket(x_new, g_new, lo, hi))

    # A loop rather than unrolled steps: one copy of the coarse rule in the program,
    # which compiles in less time.
    x, g, slope, lo, hi = jax.lax.fori_loop(0, _COARSE_STEPS, coarse_step, (x, g, power_law_slope, lo, hi))

    def unfinished(state):
        x, g, *_, k = state
        sinks = (x >= _LOG_AXLE) & (g < 0)
        # At least two fine evaluations: the last step needs the secant slopes of the
        # other integrals.
        return ((jnp.abs(g) > _TOLERANCE) & ~sinks & (k < _MAX_ITERATIONS)) | (k < 1)

    def body(state):
        x, g, slope, lo, hi, others, _, k = state
        x_new = step(x, g, slope, lo, hi)
        g_new, others_new = evaluate(x_new)
        lo, hi = bracket(x_new, g_new, lo, hi)
        d_theta = jnp.exp(x_new) - jnp.exp(x)
        slopes = jnp.where(d_theta != 0, (others_new - others) / d_theta, 0.0)
        return x_new, g_new, secant(x, g, x_new, g_new, slope), lo, hi, others_new, slopes, k + 1

    g, others = evaluate(x)
    lo, hi = bracket(x, g, jnp.asarray(_LOG_MIN), jnp.asarray(_LOG_AXLE))
    x, g, slope, _, _, others, slopes, _ = jax.lax.while_loop(
        unfinished, body, (x, g, slope, lo, hi, others, jnp.zeros_like(others), 0))
    # The last step, unevaluated; the other integrals follow it to first order.
    theta_f = jnp.exp(x)
    converged = jnp.abs(g) <= _TOLERANCE
    solved = jnp.where(converged, jnp.exp(x - g / slope), theta_f)
    rim = tuple(others + slopes * (solved - theta_f))
    return solved, (rim, _lateral_outputs(solved, params)), g


_entry_angle = implicit_root(_secant_solve, _load_balance, _lateral_outputs)


class Contact(eqx.Module):
    """The contact state of a wheel rolling at slip i under load W.

    **Fields:**

    - `theta_f`: entry angle θf, rad.
    - `theta_m`: angle of maximum stress θm, rad (Eq. 1).
    - `theta_r`: exit angle θr, rad.
    - `sinkage`: h = r(1 − cos θf), m.
    - `rear_sinkage`: h1 = r(1 − cos θr), m.
    - `slip`: the slip ratio i the wheel rolls at.
    - `residual`: ln W − ln W_load at the last evaluated iterate, before the final
      step; the residual at `theta_f` is far smaller (the tests check it below 1e-12 of W).
    - `status`: a `Status` code (0 ok, 1 the load sinks the wheel past its axle, 2 not
      converged, 3 a skid outside the model).
    """

    theta_f: jax.Array
    theta_m: jax.Array
    theta_r: jax.Array
    sinkage: jax.Array
    rear_sinkage: jax.Array
    slip: jax.Array
    residual: jax.Array
    status: jax.Array


def solve_rolling(wheel: Wheel, soil: Soil, load, slip, options: Options = Options(), slip_angle=None):
    """The contact state and the outputs of the rim at the solution.

    **Arguments:** as `contact`, and `slip_angle` β_s, rad (None: the straight wheel, no
    lateral outputs computed).

    **Returns:** `(Contact, horizontal, torque, lateral)`: see `contact` and
    `rim_integrals`; `lateral` is `(lateral_force, aligning_moment)` of
    `lateral_integrals` (with the wall's friction third under `wall_friction`), or None
    without a slip angle.
    """
    theta_f, ((horizontal, torque, *shear), lateral), g = _entry_angle((wheel, soil, load, slip, options, slip_angle))
    if shear:
        lateral = _lateral_totals(*shear, lateral)
    theta_r = options.theta_r
    converged = jnp.abs(g) <= _TOLERANCE
    sinks = (theta_f >= _AXLE * (1 - 1e-12)) & (g < 0)
    status = jnp.where(converged, int(Status.OK), jnp.where(sinks, int(Status.SINKS_PAST_AXLE), int(Status.NOT_CONVERGED)))
    outside = (soil.c1 + soil.c2 * slip <= 0) | (soil.sinkage_exponent(slip) <= 0)
    status = jnp.where(outside, int(Status.SKID_OUTSIDE_MODEL), status)
    r = wheel.radius
    state = Contact(
        theta_f=theta_f,
        theta_m=max_stress_angle(theta_f, slip, soil),
        theta_r=theta_r,
        sinkage=r * (1.0 - jnp.cos(theta_f)),
        rear_sinkage=r * (1.0 - jnp.cos(theta_r)),
        slip=jnp.asarray(slip, dtype=jnp.float64),
        residual=g,
        status=status.astype(jnp.int32),
    )
    return state, horizontal, torque, (tuple(lateral) if lateral else None)


def contact(wheel: Wheel, soil: Soil, load, slip, options: Options = Options()) -> Contact:
    """Solve the load balance (Eq. 8) for the entry angle; no error on failure.

    The status field says whether the solve succeeded; `rolling_performance` and
    `evaluate` raise on a bad status, sweeps report it.

    **Arguments:**

    - `wheel`, `soil`, `options`: model inputs.
    - `load`: vertical load W, N.
    - `slip`: slip ratio i, −1 <= i < 1 (skidding below 0; docs/model.md, "Skid").

    **Returns:** a `Contact`.
    """
    return solve_rolling(wheel, soil, load, slip, options)[0]
