"""Steering resistance moment of a wheel yawing in place (Eqs. 13–26).

The wheel has rolled at slip i, so θf, θm and the sinkage h come from the rolling solve;
it stops and yaws by β about the vertical axis through its centre. The resultant moment
is M = Mτ + M_long + M_SB + M_SF (Eq. 26).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from ._contact import Contact, rim_nodes, rim_radial_stress
from ._elementary import sin, sin_cos
from ._params import Options, Soil, Wheel
from ._quadrature import gauss_legendre
from ._stress import passive_pressure, passive_pressure_coefficients

# The y rule of the rim-shear integral: y = (B/2)·u², 12 Gauss–Legendre nodes in u. Near
# y = 0 the integrand grows like l ≈ |y| once |y| exceeds r·|sin θ|, and u² makes that
# smooth. Worst relative error of Mτ against adaptive quadrature over 30 random points of
# the test ranges (D 0.15–0.5 m, B 0.05–0.3 m, K 0.003–0.03 m, β 5–40°): 2e-10; 14 nodes
# give 1e-11, 10 give ~3e-9: 12 stay well inside the 1e-8 the model is tested to, where
# 10 would leave little margin.
Y_NODES, Y_POWER = 12, 2


class SteeringMoment(eqx.Module):
    """The four parts of the steering resistance moment, N m.

    **Fields:**

    - `shear`: Mτ, rim shear (Eq. 16).
    - `longitudinal`: M_long, bulldozing at both ends of the rim (Eq. 18).
    - `lateral_bulldozing`: M_SB, passive pressure on the side walls (Eq. 21).
    - `lateral_friction`: M_SF, friction on the side walls (Eq. 24).
    """

    shear: jax.Array
    longitudinal: jax.Array
    lateral_bulldozing: jax.Array
    lateral_friction: jax.Array

    @property
    def total(self):
        """M = Mτ + M_long + M_SB + M_SF (Eq. 26), N m."""
        return self.shear + self.longitudinal + self.lateral_bulldozing + self.lateral_friction


def rim_shear_moment(state: Contact, wheel: Wheel, soil: Soil, yaw, options: Options):
    """Moment of the rim shear stresses about the steering axis (Eqs. 13–16), N m.

    Mτ = ξ ∫_{−B/2}^{B/2} ∫_{θr}^{θf} τ_s · l · r dθ dy, with l = √(y² + (r sin θ)²),
    j_s = l tan β, σ_s = σ/ξ and τ_s = (c + σ_s tan φ)(1 − exp(−j_s/K)).

    σ is the rolling radial stress (Eqs. 3–4) over the whole contact [θr, θf]: the printed
    Eq. 15 writes cos θr for cos θf and an undefined upper limit θs; both are misprints.
    The θ rule is the rolling rule (`rim_nodes`); the integrand is even in y, and y uses a
    rule on [0, B/2] clustered at y = 0 (`Y_NODES`).
    """
    r = wheel.radius
    theta, w_theta = rim_nodes(state.theta_f, state.theta_m, state.theta_r, options.nodes)
    sin_theta, cos_theta = sin_cos(theta)
    sigma = rim_radial_stress(cos_theta[: options.nodes], state.theta_f, state.slip, wheel, soil, options)
    # τ_s = strength(θ) × mobilised(l): the strength is the same along y.
    strength = options.shear.strength(sigma / options.xi, soil)
    # The factor 2: both halves of the rim.
    return 2.0 * options.xi * r * options.shear.lever_integral(w_theta * strength, r * sin_theta, 0.5 * wheel.width,
                                                               jnp.tan(yaw), soil.K, soil, Y_NODES, Y_POWER)


def longitudinal_bulldozing_moment(state: Contact, wheel: Wheel, soil: Soil):
    """Bulldozing at the front and rear ends of the rim (Eqs. 17–18), N m.

    M_long = ∫_0^{B/2} y [p(h) + p(h1)] dy = (B²/8)[p(h) + p(h1)], with the passive
    pressure p(z) = 0.67·c·z·Kpc + 0.5·γ·z²·Kpγ, front sinkage h, rear sinkage h1.
    """
    both = passive_pressure(state.sinkage, soil) + passive_pressure(state.rear_sinkage, soil)
    return wheel.width**2 / 8.0 * both


def lateral_bulldozing_moment(state: Contact, wheel: Wheel, soil: Soil):
    """Passive earth pressure on both side walls (Eqs. 19–21), N m.

    M_SB = 2 ∫_0^{x_f} x ∫_{−√(r²−x²)}^{h−r} σ_lat dz dx, σ_lat = 0.67·c·Kpc + γ·d·Kpγ,
    d = (h − r) − z, x_f = r sin θf. The printed limits 0.5D sin θr and ±√((0.5D)² − x²)
    are misprints (the segment is bounded by the soil surface and the rim).

    The z-integral is p(H(x)) = α·H + β·H² (`passive_pressure_coefficients`), and with
    s = √(r² − x²) the x-integral is a polynomial: with a = r cos θf,
    M_SB = 2[α(h³/3 + a·h²/2) + β(h⁴/4 + a·h³/3)].
    """
    h, a = state.sinkage, wheel.radius * jnp.cos(state.theta_f)
    alpha, beta = passive_pressure_coefficients(soil)
    return 2.0 * (alpha * (h**3 / 3.0 + a * h**2 / 2.0) + beta * (h**4 / 4.0 + a * h**3 / 3.0))


def lateral_friction_moment(state: Contact, wheel: Wheel, soil: Soil, yaw, options: Options):
    """Janosi friction on both side walls (Eqs. 22–24), N m.

    M_SF = B ∫_0^{x_f} ∫_{−√(r²−x²)}^{h−r} τ_f dz dx, τ_f = (c + σ_lat tan φ)(1 − exp(−j_lat/K_lat)),
    j_lat = ρ tan β, ρ = √(x² + (B/2)²). The printed inner limits ±√(x² − (B/2)²) are a
    misprint. j_lat does not depend on z, so the z-integral is
    (1 − exp(−j_lat/K_lat))·(c·H + tan φ·p(H)), with H(x) = √(r² − x²) − r cos θf the depth
    of the segment. With x = r sin α the integrand is analytic on α ∈ [0, θf]
    (H = r(cos α − cos θf), dx = r cos α dα), so plain Gauss–Legendre converges fast.
    """
    r = wheel.radius
    u, w = gauss_legendre(options.nodes)
    alpha = state.theta_f * u
    sin_alpha, cos_alpha = sin_cos(alpha)
    x = r * sin_alpha
    depth = 2.0 * r * sin(0.5 * (state.theta_f + alpha)) * sin(0.5 * (state.theta_f - alpha))
    rho = jnp.sqrt(x**2 + (0.5 * wheel.width) ** 2)
    mobilised = options.shear.mobilised(rho * jnp.tan(yaw), soil.K_lateral, soil)
    strength = soil.c * depth + jnp.tan(soil.phi) * passive_pressure(depth, soil)
    return wheel.width * state.theta_f * jnp.sum(w * mobilised * strength * r * cos_alpha)


def steering_moment_parts(state: Contact, wheel: Wheel, soil: Soil, yaw, options: Options = Options()) -> SteeringMoment:
    """The four parts of the steering resistance moment at a solved contact.

    **Arguments:**

    - `state`: the rolling `Contact` at the slip the wheel rolled at.
    - `wheel`, `soil`, `options`: model inputs (ξ, K_lateral and the pressure law).
    - `yaw`: yaw angle β, rad, 0 < β < π/2.

    **Returns:** a `SteeringMoment`.
    """
    return SteeringMoment(
        shear=rim_shear_moment(state, wheel, soil, yaw, options),
        longitudinal=longitudinal_bulldozing_moment(state, wheel, soil),
        lateral_bulldozing=lateral_bulldozing_moment(state, wheel, soil),
        lateral_friction=lateral_friction_moment(state, wheel, soil, yaw, options),
    )
