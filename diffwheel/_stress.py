"""The soil stress laws, written once and used by rolling and steering alike.

All functions are elementwise jax.numpy and broadcast over their arguments.
"""

from __future__ import annotations

import jax.numpy as jnp

from . import _elementary
from ._params import Options, Soil, Wheel


def pressure_modulus(wheel: Wheel, soil: Soil, options: Options):
    """Equivalent modulus k_eq such that σ = k_eq (cos θ − cos θf)^n, in Pa.

    - `pressure="bekker"` (reference): k_eq = (kc/B + kφ)·r^n, Bekker's
      p = (kc/B + kφ) z^n with z = r (cos θ − cos θf).
    - `pressure="paper"`: k_eq = (kc + kφ·B)·(D/2B)^n, Eq. 3 as printed. It drops
      Bekker's factor B^(n−1) and is dimensionally consistent only if kc, kφ are read
      as Reece's dimensionless moduli; an option, not the default.

    **Arguments:** `wheel`, `soil`, `options`.

    **Returns:** k_eq, Pa.
    """
    r, B = wheel.radius, wheel.width
    if options.pressure == "paper":
        return (soil.kc + soil.kphi * B) * (r / B) ** soil.n
    return (soil.kc / B + soil.kphi) * r**soil.n


def bekker_stress(cosine_difference, k_eq, n):
    """The stress law of Eqs. 3–4: σ = k_eq·(cos θe − cos θf)^n, Pa, zero where the
    difference is not positive.

    Written as k_eq·exp(n·ln d) so that its derivatives reuse the value (σ·n/d and σ·ln d)
    instead of evaluating a second power.
    """
    positive = cosine_difference > 0
    # The double `where` keeps the gradient finite at the contact edges, where d = 0.
    safe = jnp.where(positive, cosine_difference, 1.0)
    return jnp.where(positive, k_eq * jnp.exp(n * jnp.log(safe)), 0.0)


def radial_stress(theta, theta_f, theta_m, theta_r, k_eq, n):
    """Normal stress on the rim at angle θ (Eqs. 3–4), Pa.

    Front region θm <= θ <= θf: σ = k_eq (cos θ − cos θf)^n.
    Rear region θr <= θ < θm: θ is mapped to the equivalent front angle
    θe = θf − (θ − θr)/(θm − θr)·(θf − θm) and σ = k_eq (cos θe − cos θf)^n.

    **Arguments:**

    - `theta`: rim angle from bottom-dead-centre, rad.
    - `theta_f`, `theta_m`, `theta_r`: entry, maximum-stress and exit angles, rad.
    - `k_eq`: modulus from `pressure_modulus`, Pa.
    - `n`: sinkage exponent.

    **Returns:** σ(θ) >= 0, Pa (zero outside the contact).
    """
    rear = theta_f - (theta - theta_r) / (theta_m - theta_r) * (theta_f - theta_m)
    theta_e = jnp.where(theta >= theta_m, theta, rear)
    inside = (theta >= theta_r) & (theta <= theta_f)
    return jnp.where(inside, bekker_stress(jnp.cos(theta_e) - jnp.cos(theta_f), k_eq, n), 0.0)


def rolling_shear_displacement(theta, theta_f, slip, radius):
    """Shear displacement of the soil under a rolling rim (Eq. 7), m.

    j(θ) = r[(θf − θ) − (1 − i)(sin θf − sin θ)], for rim angles |θ| <= π/2; both sines
    by the polynomial (`_elementary`: XLA evaluates sin θf at every node).
    """
    return radius * ((theta_f - theta) - (1.0 - slip) * (_elementary.sin(theta_f) - _elementary.sin(theta)))


def shear_strength(normal_stress, cohesion, phi):
    """Mohr–Coulomb shear strength c + σ tan φ, Pa: the limit of the Janosi–Hanamoto
    shear stress at large displacement (`shear_stress`)."""
    return cohesion + normal_stress * jnp.tan(phi)


def mobilised_fraction(displacement, modulus):
    """Fraction 1 − exp(−j/K) of the shear strength that a displacement j mobilises
    (Janosi–Hanamoto); the paper prints e^(−jK), a misprint. j and K in m.

    Computed as 1 − e^(−j/K) with the polynomial `_elementary.exp`, which XLA vectorises
    (its `expm1` made the rim-shear moment ~2x as costly; see there). For j ≪ K the
    difference is accurate to ~1e-16 absolute rather than relative, which is all the
    stress integrals see.
    """
    return 1.0 - _elementary.exp(-displacement * (1.0 / modulus))


def shear_stress(normal_stress, displacement, cohesion, phi, modulus):
    """Janosi–Hanamoto shear stress (Eqs. 5–6, 13, 23), Pa.

    τ = (c + σ tan φ)(1 − exp(−j/K)): `shear_strength` × `mobilised_fraction`.

    **Arguments:**

    - `normal_stress`: σ, Pa.
    - `displacement`: shear displacement j, m.
    - `cohesion`: c, Pa.
    - `phi`: internal friction angle, rad.
    - `modulus`: shear deformation modulus K, m.

    **Returns:** τ, Pa.
    """
    return shear_strength(normal_stress, cohesion, phi) * mobilised_fraction(displacement, modulus)


def bearing_factors(phi):
    """Terzaghi's passive-pressure coefficients at the local-shear angle (Eqs. 11–12).

    All factors are evaluated at δ = arctan(2 tan φ / 3) (Terzaghi's local shear, which the
    0.67·c cohesion factor of Eq. 11 belongs with):

    - Nq = exp(2(3π/4 − δ/2) tan δ) / (2 cos²(π/4 + δ/2))
    - Nc = (Nq − 1) cot δ
    - Nγ = 2(Nq + 1) tan δ / (1 + 0.4 sin 4δ)
    - Kpc = (Nc − tan δ) cos² δ,  Kpγ = (2 Nγ / tan δ + 1) cos² δ

    The printed Eq. 11 carries a stray Kpγ factor on the cohesion term, and Eq. 12 names
    the coefficients Kpe/Kpv; we read them as Kpc/Kpγ.

    **Arguments:** `phi`: internal friction angle, rad.

    **Returns:** `(Kpc, Kpγ)`, dimensionless.
    """
    delta = jnp.arctan(2.0 * jnp.tan(phi) / 3.0)
    tan_d, cos2_d = jnp.tan(delta), jnp.cos(delta) ** 2
    n_q = jnp.exp(2.0 * (0.75 * jnp.pi - 0.5 * delta) * tan_d) / (2.0 * jnp.cos(0.25 * jnp.pi + 0.5 * delta) ** 2)
    n_c = (n_q - 1.0) / tan_d
    n_gamma = 2.0 * (n_q + 1.0) * tan_d / (1.0 + 0.4 * jnp.sin(4.0 * delta))
    return (n_c - tan_d) * cos2_d, (2.0 * n_gamma / tan_d + 1.0) * cos2_d


def passive_pressure_coefficients(soil: Soil):
    """(α, β) of the passive pressure p(z) = α·z + β·z² (Eq. 11): α = 0.67·c·Kpc, β = 0.5·γ·Kpγ."""
    kpc, kpg = bearing_factors(soil.phi)
    return 0.67 * soil.c * kpc, 0.5 * soil.gamma * kpg


def passive_pressure(depth, soil: Soil):
    """Bulldozing resistance per unit width of a blade reaching `depth` (Eq. 11), N/m.

    p(z) = 0.67·c·z·Kpc + 0.5·γ·z²·Kpγ. The rolling bulldozing resistance is R_B = B·p(h)
    (Eq. 11); the steering wheel's longitudinal bulldozing uses p(h) and p(h1) (Eq. 17).
    """
    alpha, beta = passive_pressure_coefficients(soil)
    return alpha * depth + beta * depth**2
