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
from ._params import Options, Soil, Wheel
from ._quadrature import clustered_rule, gauss_legendre
from ._stress import (
    passive_pressure,
    passive_pressure_coefficients,
    shear_stress,
)


Y_NODES = 16


class SteeringMoment(eqx.Module):
    """The four parts of the steering resistance moment, N·m.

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
        """M = Mτ + M_long + M_SB + M_SF (Eq. 26), N·m."""
        return self.shear + self.longitudinal + self.lateral_bulldozing + self.lateral_friction


def rim_shear_moment(state: Contact, wheel: Wheel, soil: Soil, yaw, options: Options):
    """Moment of the rim shear stresses about the steering axis (Eqs. 13–16), N·m.

    Mτ = ξ ∫_{−B/2}^{B/2} ∫_{θr}^{θf} τ_s · l · r dθ dy, with l = √(y² + (r sin θ)²),
    j_s = l tan β, σ_s = σ/ξ and τ_s = (c + σ_s tan φ)(1 − exp(−j_s/K)).

    σ is the rolling radial stress (Eqs. 3–4) over the whole contact [θr, θf]: the printed
    Eq. 15 writes cos θr for cos θf and an undefined upper limit θs; both are misprints.
    The θ rule is the rolling rule (`rim_nodes`); y uses Gauss–Legendre on [0, B/2], the
    integrand being even in y.
    """
    r = wheel.radius
    theta, w_theta = rim_nodes(state.theta_f, state.theta_m, state.theta_r, options.nodes)
    sigma = rim_radial_stress(jnp.cos(theta[: options.nodes]), state.theta_f, wheel, soil, options)
    u, w_y = clustered_rule(Y_NODES)
    y = 0.5 * wheel.width * u
    lever = jnp.sqrt(y**2 + (r * jnp.sin(theta))[:, None] ** 2)
    tau = shear_stress(sigma[:, None] / options.xi, lever * jnp.tan(yaw), soil.c, soil.phi, soil.K)
    # 2 × (B/2) × Σ_y: both halves of the rim.
    inner = wheel.width * jnp.sum(w_y * tau * lever, axis=1)
    return options.xi * r * jnp.sum(w_theta * inner)


def longitudinal_bulldozing_moment(state: Contact, wheel: Wheel, soil: Soil):
    """Bulldozing at the front and rear ends of the rim (Eqs. 17–18), N·m.

    M_long = ∫_0^{B/2} y [p(h) + p(h1)] dy = (B²/8)[p(h) + p(h1)], with the passive
    pressure p(z) = 0.67·c·z·Kpc + 0.5·γ·z²·Kpγ, front sinkage h, rear sinkage h1.
    """
    both = passive_pressure(state.sinkage, soil) + passive_pressure(state.rear_sinkage, soil)
    return wheel.width**2 / 8.0 * both


def lateral_bulldozing_moment(state: Contact, wheel: Wheel, soil: Soil):
    """Passive earth pressure on both side walls (Eqs. 19–21), N·m.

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
    """Janosi friction on both side walls (Eqs. 22–24), N·m.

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
    x = r * jnp.sin(alpha)
    depth = 2.0 * r * jnp.sin(0.5 * (state.theta_f + alpha)) * jnp.sin(0.5 * (state.theta_f - alpha))
    rho = jnp.sqrt(x**2 + (0.5 * wheel.width) ** 2)
    # Mobilised fraction of the friction: τ at unit strength, no normal stress.
    mobilised = shear_stress(0.0, rho * jnp.tan(yaw), 1.0, 0.0, soil.K_lateral)
    strength = soil.c * depth + jnp.tan(soil.phi) * passive_pressure(depth, soil)
    return wheel.width * state.theta_f * jnp.sum(w * mobilised * strength * r * jnp.cos(alpha))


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
