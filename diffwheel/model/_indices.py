"""Dimensionless evaluation indices Ψ, η_s and χ (Table 2, Eq. 27)."""

from __future__ import annotations

import jax.numpy as jnp


def signed_square(x):
    """s(x) = x·|x|: the square that keeps the sign of x."""
    return x * jnp.abs(x)


def traction_index(drawbar_pull, torque, load, slip, diameter, slip_power: int = 2):
    """Traction performance index Ψ (Table 2).

    Ψ = s(P_D/W)·(1 − i)^p / (2T/(D·W)), s(x) = x·|x|.

    The paper prints (P_D/W)², which rewards a negative drawbar pull as much as a positive
    one; the sign-preserving square equals the paper wherever P_D >= 0. The printed slip
    power p = 2 is the reference; its own words (tractive efficiency × pull coefficient)
    give p = 1, offered as an option. T_s in Table 2 is the driving torque T.

    **Arguments:** `drawbar_pull` P_D, N; `torque` T, N m; `load` W, N; `slip` i;
    `diameter` D, m; `slip_power` p (1 or 2).

    **Returns:** Ψ (–).
    """
    return signed_square(drawbar_pull / load) * (1.0 - slip) ** slip_power / (2.0 * torque / (diameter * load))


def steering_index(steering_moment, load, diameter):
    """Steering performance index η_s = D / (M/W) = D·W/M (Table 2), dimensionless.

    **Arguments:** `steering_moment` M, N m; `load` W, N; `diameter` D, m.
    """
    return diameter * load / steering_moment


def comprehensive_index(psi, eta_s, A1=0.7, A2=0.3):
    """Comprehensive evaluation index χ = A1·Ψ + A2·η_s (Eq. 27).

    Raw, as printed (A1 = 0.7, A2 = 0.3 from the paper's fuzzy evaluation). η_s is about
    two orders of magnitude larger than Ψ for the paper's wheels, so the raw χ follows
    η_s; `normalised_index` weights each index relative to a reference design instead.
    """
    return A1 * psi + A2 * eta_s


def normalised_index(psi, eta_s, psi_reference, eta_s_reference, A1=0.7, A2=0.3):
    """χ with each index divided by its magnitude at a reference design.

    χ_n = A1·Ψ/|Ψ_ref| + A2·η_s/η_s,ref, so χ_n = A1·sign(Ψ_ref) + A2 at the reference.
    An option, not the paper's index.
    """
    return A1 * psi / jnp.abs(psi_reference) + A2 * eta_s / eta_s_reference
