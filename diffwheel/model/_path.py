"""Janosi's law along a rim point's path: the vector Dahl model of the `dahl` lateral shear
law (`_laws.Dahl`, docs/model.md "Slip angle"), the numerics apart from the law.

A rim point enters the soil at θf and slides over it with the velocity u(θ) (m per radian
of the wheel's turn, `_stress.shear_velocities`); the fraction M of the strength it has
mobilised, a vector in the rim's tangent plane (along the rim, sideways), relaxes towards
the direction of that velocity over a slid distance K:

    dM/ds = (û − M)/K,  M(θf) = 0,  ds = |u| dφ,  φ = θf − θ,

which on a straight path is Janosi's |M| = 1 − e^(−j/K). With Λ = s/K the solution over a
panel [φa, φb] of the rim is exactly

    M(φb) = M(φa) e^(−H) + ∫_0^H e^(−(H − x)) û dx,   H = Λ(φb) − Λ(φa),

evaluated on each panel with `SUB_NODES` Gauss–Legendre nodes: Λ by the integral of the
interpolant of |u|/K; the integral, where H < 1, by the same nodes in φ (the integrand
e^(Λ − H)·u/K is smooth), else with û interpolated in x = Λ and the moments of e^(−(H − x))
in closed form (exact however stiff: as K → 0 it returns û). The panels are the rim's
quadrature nodes (`_contact.rim_nodes`), and, where a skidding rim's sliding velocity
reverses along the rim (cos θ* = (1 + i)q) and |u| has a corner at β_s = 0 (nearly one near
it), panels graded geometrically towards ±θ* (`GRADED`), so that every panel sees a smooth
integrand. A modulus 0 (a locked wheel) gives the limit û − (K/|u|) dû/dφ at K = 0: û,
with the derivative in K of the first-order term.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from ._quadrature import gauss_legendre

# Four nodes a panel: M within ~1e-8 (docs/model.md, "Slip angle"), and an axis XLA's CPU
# code vectorises whole.
SUB_NODES = 4
# Panels graded towards each of ±θ*: edges at θ* ± GRADED_FIRST·GRADED_RATIO^(−k), k = 0 … GRADED − 1.
GRADED, GRADED_FIRST, GRADED_RATIO = 5, 0.25, 6.0
# Below this H a panel's integral is taken in φ (the exponential is smooth there).
_STIFF = 1.0


@functools.lru_cache(maxsize=None)
def _integration_matrix(nodes: int) -> np.ndarray:
    """Q with Q[j, l] = ∫_0^{y_j} ℓ_l(y) dy for the Lagrange basis ℓ_l of the Gauss–Legendre
    nodes y on [0, 1]: Σ_l Q[j, l] f(y_l) ≈ ∫_0^{y_j} f."""
    y, _ = gauss_legendre(nodes)
    powers = np.arange(nodes)
    vandermonde = y[:, None] ** powers[None, :]                    # V[j, k] = y_j^k
    integrated = y[:, None] ** (powers + 1)[None, :] / (powers + 1)[None, :]
    return integrated @ np.linalg.inv(vandermonde)


def _graded_edges(centre, nodes_like):
    """θ* + GRADED_FIRST·GRADED_RATIO^(−k) (k rising), θ*, θ* − GRADED_FIRST·GRADED_RATIO^(−k) (k
    falling): falling θ."""
    offsets = GRADED_FIRST * GRADED_RATIO ** -np.arange(GRADED)
    return jnp.concatenate([centre + offsets, centre[None], centre - offsets[::-1]]).astype(nodes_like.dtype)


def _stiff_moments(h, count: int):
    """m_k = ∫_0^1 e^(−h(1 − y)) y^k dy, k < count, for h >= 1 (by m_k = (1 − k m_{k−1})/h)."""
    moments = [(1.0 - jnp.exp(-h)) / h]
    for k in range(1, count):
        moments.append((1.0 - k * moments[-1]) / h)
    return jnp.stack(moments, axis=-1)


def _lagrange_coefficients(x):
    """C[j][k], arrays with ℓ_j(x) = Σ_k C[j][k] x^k, the Lagrange basis of the nodes `x`
    (last axis), expanded by its factors (x − x_l)/(x_j − x_l) rather than by a linear
    solve, so that no LAPACK call enters the model's programs (a batched LAPACK solve inside
    the fit's loop hangs on XLA's CPU runtime). Lists, not one array: XLA fuses them
    into the sums that use them."""
    count = x.shape[-1]
    rows = []
    for j in range(count):
        coefficients = [jnp.ones_like(x[..., 0])]                   # of x^0, x^1, …
        for l in range(count):
            if l == j:
                continue
            scale = 1.0 / (x[..., j] - x[..., l])
            shifted = [jnp.zeros_like(coefficients[0])] + coefficients   # times x
            coefficients = [(a - x[..., l] * b) * scale for a, b in
                            zip(shifted, coefficients + [jnp.zeros_like(coefficients[0])])]
        rows.append(coefficients)
    return rows


def _apply(coefficients, vector):
    """Σ_k C[j][k] v_k for each j (`_lagrange_coefficients`' lists)."""
    return jnp.stack([sum(c * vector[..., k] for k, c in enumerate(row)) for row in coefficients], axis=-1)


@jax.custom_jvp
def _lagrange_moments(x, moments):
    """a_j = Σ_k C_jk m_k: the moments of each Lagrange basis polynomial ℓ_j of the nodes `x`
    (last axis) from the monomial moments m_k (`_lagrange_coefficients`): a = V^(−T) m for
    the Vandermonde matrix V_jk = x_j^k."""
    return _apply(_lagrange_coefficients(x), moments)


@_lagrange_moments.defjvp
def _lagrange_moments_jvp(primals, tangents):
    # a = V^(−T) m: da = V^(−T) (dm − dV^T a), (dV^T a)_k = Σ_j k x_j^(k−1) dx_j a_j; linear in
    # the tangents with C fixed. dV^T a by reductions over j, V^(−T) by a contraction: no
    # slice of a tangent, which would transpose to a pad of the whole array.
    x, moments = primals
    dx, dm = tangents
    c = _lagrange_coefficients(x)
    a = _apply(c, moments)
    power = dx * a
    shift = [jnp.zeros_like(x[..., 0])]
    for k in range(1, x.shape[-1]):
        shift.append(k * jnp.sum(power, axis=-1))                     # x^(k−1) by products
        power = power * x
    inverse = jnp.stack([jnp.stack(row, axis=-1) for row in c], axis=-2)   # C[..., j, k]
    return a, jnp.einsum("...jk,...k->...j", inverse, dm - jnp.stack(shift, axis=-1))


def path_mobilisation(theta, theta_f, velocity, reversal, modulus, graded: bool = True):
    """The mobilised fraction M = (M_along, M_side) at the rim angles `theta` (rad, the
    layout of `_contact.rim_nodes`: front nodes from θf towards θm, then rear nodes from θr
    towards θm), for a rim point entering at `theta_f` and sliding with `velocity(θ)` →
    `(u_along, u_side)` (m/rad), whose along-rim part reverses at ±`reversal` (rad); the
    modulus K (m, >= 0) of the slid distance. `graded=False` leaves out the panels graded
    towards ±θ*: M is then only as accurate as the rim's panels make it (at the coarse
    rule's nodes, within 4e-4 of the graded M near a reversal), which is all the solve's
    coarse steps need.

    **Returns:** `(M_along, M_side)`, each of `theta`'s shape.
    """
    count = theta.shape[-1]
    half = count // 2
    # The rim's nodes in the order a point meets them (φ rising).
    order = np.concatenate([np.arange(half), np.arange(count - 1, half - 1, -1)])
    lowest = theta[half]                                          # the rear node nearest θr
    # The edges graded towards θ* (kept >= 0) and towards −θ* (kept <= 0), each falling, one
    # falling sequence; those outside the contact end on its ends (panels of length 0).
    if graded:
        extra = jnp.clip(jnp.concatenate([jnp.maximum(_graded_edges(reversal, theta), 0.0),
                                          jnp.minimum(_graded_edges(-reversal, theta), 0.0)]), lowest, theta_f)
    else:
        extra = jnp.zeros((0,), theta.dtype)
    rim = theta[order]
    # The two falling sequences merged by rank (a merge, not a sort): each element's place
    # is its own index plus the number of the other's elements before it.
    at_rim = np.arange(count) + jnp.searchsorted(-extra, -rim, side="left", method="compare_all")
    at_extra = np.arange(extra.shape[0]) + jnp.searchsorted(-rim, -extra, side="right", method="compare_all")
    ends = jnp.zeros(count + extra.shape[0], theta.dtype).at[at_rim].set(rim).at[at_extra].set(extra)
    starts = jnp.concatenate([jnp.reshape(theta_f, (1,)), ends[:-1]])
    length = starts - ends                                        # >= 0, rad
    y, w = gauss_legendre(SUB_NODES)
    sub = starts[:, None] - length[:, None] * y[None, :]
    u_along, u_side = velocity(sub)
    moving, size, (unit_along, unit_side) = _speed_and_direction(u_along, u_side)
    positive = modulus > 0.0
    k = jnp.where(positive, modulus, 1.0)
    rate = jnp.where(moving, size, 0.0) / k                       # dΛ/dφ, 1/rad
    climb = length[:, None] * (rate @ _integration_matrix(SUB_NODES).T)   # Λ − Λ(φa) at the sub-nodes
    h = length * (rate @ w)
    # Smooth panels (H < 1): ∫ e^(Λ − H) u/K dφ by the nodes in φ.
    gentle = jnp.exp(climb - h[:, None]) * (w * length[:, None]) / k
    smooth = (jnp.sum(gentle * u_along, axis=-1), jnp.sum(gentle * u_side, axis=-1))
    # Stiff panels: û interpolated in x = Λ/H on [0, 1], the moments of e^(−H(1 − x)) exact.
    stiff = h >= _STIFF
    h_safe = jnp.where(stiff, h, _STIFF)
    x = jnp.where(stiff[:, None], climb / h_safe[:, None], y[None, :])
    weights = _lagrange_moments(x, _stiff_moments(h_safe, SUB_NODES)) * h_safe[:, None]
    exact = (jnp.sum(weights * unit_along, axis=-1), jnp.sum(weights * unit_side, axis=-1))
    decay = jnp.exp(-h)
    gains = [jnp.where(stiff, e, s) for e, s in zip(exact, smooth)]

    def combine(a, b):          # M ↦ d M + g composed: first a, then b
        return a[0] * b[0], b[0] * a[1] + b[1], b[0] * a[2] + b[2]

    _, along, side = jax.lax.associative_scan(combine, (decay, gains[0], gains[1]))
    unsorted = np.argsort(order)
    along, side = along[at_rim][unsorted], side[at_rim][unsorted]
    # A locked wheel (K = 0): û − (K/|u|) dû/dφ, its value û and its first-order term's
    # derivative in K.
    (limit_along, limit_side), (turn_along, turn_side) = jax.jvp(
        lambda t: _speed_and_direction(*velocity(t))[2], (theta,), (-jnp.ones_like(theta),))
    speed = _speed_and_direction(*velocity(theta))[1]
    limit_along = limit_along - modulus * turn_along / speed
    limit_side = limit_side - modulus * turn_side / speed
    return jnp.where(positive, along, limit_along), jnp.where(positive, side, limit_side)


def _speed_and_direction(u_along, u_side):
    """`(moving, |u|, û)` of the sliding velocity u: |u| is 1 and û is 0 where u = 0, so
    that the derivatives stay finite there."""
    squared = u_along * u_along + u_side * u_side
    moving = squared > 0.0
    size = jnp.sqrt(jnp.where(moving, squared, 1.0))
    return moving, size, (jnp.where(moving, u_along / size, 0.0), jnp.where(moving, u_side / size, 0.0))
