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
with the derivative in K of the first-order term. The derivatives are those of the exact
path, from its sensitivity equation taken on the same panels (`_mobilisation_jvp`).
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
    # 1/(x_j − x_l) for l > j; for l < j it is −1/(x_l − x_j).
    inverse = {(j, l): 1.0 / (x[..., j] - x[..., l]) for j in range(count) for l in range(j + 1, count)}
    rows = []
    for j in range(count):
        coefficients = [jnp.ones_like(x[..., 0])]                   # of x^0, x^1, …
        for l in range(count):
            if l == j:
                continue
            scale = inverse[j, l] if l > j else -inverse[l, j]
            shifted = [jnp.zeros_like(coefficients[0])] + coefficients   # times x
            coefficients = [(a - x[..., l] * b) * scale for a, b in
                            zip(shifted, coefficients + [jnp.zeros_like(coefficients[0])])]
        rows.append(coefficients)
    return rows


def _apply(coefficients, vector):
    """Σ_k C[j][k] v_k for each j (`_lagrange_coefficients`' lists)."""
    return jnp.stack([sum(c * vector[..., k] for k, c in enumerate(row)) for row in coefficients], axis=-1)


def path_mobilisation(theta, theta_f, velocity, velocity_args, reversal, modulus, graded: bool = True):
    """The mobilised fraction M = (M_along, M_side) at the rim angles `theta` (rad, the
    layout of `_contact.rim_nodes`: front nodes from θf towards θm, then rear nodes from θr
    towards θm), for a rim point entering at `theta_f` and sliding with
    `velocity(θ, *velocity_args)` → `(u_along, u_side)` (m/rad; `velocity` a function of the
    angle and of `velocity_args` alone, so that the derivatives in them are the rule's),
    whose along-rim part reverses at ±`reversal` (rad, not differentiated); the modulus K
    (m, >= 0) of the slid distance. `graded=False` leaves out the panels graded towards
    ±θ*: M is then only as accurate as the rim's panels make it (at the coarse rule's
    nodes, within 4e-4 of the graded M near a reversal), which is all the solve's coarse
    steps need.

    Differentiated by the path's own sensitivity equation (`_mobilisation_jvp`), not
    through the panels' arithmetic.

    **Returns:** `(M_along, M_side)`, each of `theta`'s shape.
    """
    return _mobilisation(velocity, graded, theta, theta_f, velocity_args, reversal, modulus)


@functools.partial(jax.custom_jvp, nondiff_argnums=(0, 1))
def _mobilisation(velocity, graded, theta, theta_f, velocity_args, reversal, modulus):
    return _integrate(velocity, graded, theta, theta_f, velocity_args, reversal, modulus)[0]


def _integrate(velocity, graded, theta, theta_f, velocity_args, reversal, modulus):
    """`path_mobilisation`'s M, and the panels' quantities its derivative rule reuses."""
    count = theta.shape[-1]
    half = count // 2
    # The rim's nodes in the order a point meets them (φ rising).
    order = np.concatenate([np.arange(half), np.arange(count - 1, half - 1, -1)])
    extra = _graded_extra(graded, reversal, theta, theta_f)
    rim = theta[order]
    # The two falling sequences merged by rank (a merge, not a sort): each element's place
    # is its own index plus the number of the other's elements before it (a rim node
    # before an equal graded edge), counted by comparing every pair in one sum that XLA
    # fuses with its comparisons.
    at_rim = np.arange(count) + jnp.sum(extra[None, :] > rim[:, None], axis=-1, dtype=jnp.int32)
    at_extra = np.arange(extra.shape[0]) + jnp.sum(rim[None, :] >= extra[:, None], axis=-1, dtype=jnp.int32)
    ends = jnp.zeros(count + extra.shape[0], theta.dtype).at[at_rim].set(rim).at[at_extra].set(extra)
    starts = jnp.concatenate([jnp.reshape(theta_f, (1,)), ends[:-1]])
    length = starts - ends                                        # >= 0, rad
    y, w = gauss_legendre(SUB_NODES)
    sub = starts[:, None] - length[:, None] * y[None, :]
    u_along, u_side = velocity(sub, *velocity_args)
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
    moments = _stiff_moments(h_safe, SUB_NODES + 1)
    # a_j = Σ_k C_jk m_k, the moments of each Lagrange basis polynomial ℓ_j (a = V^(−T) m).
    basis = _lagrange_coefficients(x)
    weights = _apply(basis, moments[..., :SUB_NODES]) * h_safe[:, None]
    exact = (jnp.sum(weights * unit_along, axis=-1), jnp.sum(weights * unit_side, axis=-1))
    decay = jnp.exp(-h)
    gains = [jnp.where(stiff, e, s) for e, s in zip(exact, smooth)]
    _, along, side = jax.lax.associative_scan(_compose, (decay, gains[0], gains[1]))
    unsorted = np.argsort(order)
    at_nodes = at_rim[unsorted]
    path = along[at_nodes], side[at_nodes]
    limit = _locked_limit(velocity, theta, velocity_args, modulus)
    mobilised = tuple(jnp.where(positive, p, l) for p, l in zip(path, limit))
    panels = dict(length=length, sub=sub, u=(u_along, u_side), moving=moving, size=size, unit=(unit_along, unit_side),
                  k=k, positive=positive, rate=rate, climb=climb, h=h, h_safe=h_safe, basis=basis, moments=moments,
                  weights=weights, stiff=stiff, decay=decay, ends=(along, side), at_nodes=at_nodes, order=order, at_rim=at_rim,
                  at_extra=at_extra)
    return mobilised, panels


def _graded_extra(graded: bool, reversal, theta, theta_f):
    """The edges graded towards θ* (kept >= 0) and towards −θ* (kept <= 0), each falling,
    one falling sequence; those outside the contact end on its ends (panels of length 0).
    Empty without `graded`."""
    if not graded:
        return jnp.zeros((0,), theta.dtype)
    lowest = theta[theta.shape[-1] // 2]                          # the rear node nearest θr
    return jnp.clip(jnp.concatenate([jnp.maximum(_graded_edges(reversal, theta), 0.0),
                                     jnp.minimum(_graded_edges(-reversal, theta), 0.0)]), lowest, theta_f)


def _compose(a, b):
    """The affine maps M ↦ d·M + g of two panels composed: first a, then b."""
    return a[0] * b[0], b[0] * a[1] + b[1], b[0] * a[2] + b[2]


def _locked_limit(velocity, theta, velocity_args, modulus):
    """A locked wheel's M (K = 0): û − (K/|u|) dû/dφ, its value û and its first-order
    term's derivative in K."""
    (limit_along, limit_side), (turn_along, turn_side) = jax.jvp(
        lambda t: _speed_and_direction(*velocity(t, *velocity_args))[2], (theta,), (-jnp.ones_like(theta),))
    speed = _speed_and_direction(*velocity(theta, *velocity_args))[1]
    return limit_along - modulus * turn_along / speed, limit_side - modulus * turn_side / speed


@_mobilisation.defjvp
def _mobilisation_jvp(velocity, graded, primals, tangents):
    # The sensitivity of the path, not the derivative of its panels' arithmetic. On a
    # panel [φa, φb] (φ = θf − θ) at φ = φa + ℓy, M' = s − ρM in y with s = uℓ/K and
    # ρ = |u|ℓ/K; with Λ = ∫ ρ dy, H its rise and G = ∫ e^(−(H − Λ)) s dy, the panel maps
    # M ↦ e^(−H) M + G, and at fixed y (the panel moving with its ends)
    #
    #     Ṁb = e^(−H) Ṁa − Ḣ e^(−H) Ma + ∫ e^(−(H − Λ)) [ṡ − (Λ̇b − Λ̇) s] dy:
    #
    # an integral of the panel's own form, whose quadrature weights are linear in the
    # source. On a stiff panel, where Λ̇b − Λ̇ grows with H, it is written (Λb − Λ)·D with
    # D = (Λ̇b − Λ̇)/(Λb − Λ) of order 1 and taken with the exact moments of
    # (H − x)e^(−(H − x)), so that no large terms cancel (as K → 0, Ṁ → the tangent of û).
    # This is the derivative of the exact path, which the panels reproduce within their
    # accuracy.
    theta, theta_f, velocity_args, reversal, modulus = primals
    d_theta, d_theta_f, d_args, _, d_modulus = tangents
    (along, side), p = _integrate(velocity, graded, theta, theta_f, velocity_args, reversal, modulus)
    d_theta_f = jnp.broadcast_to(d_theta_f, jnp.shape(theta_f))
    # The panels' edges move with the rim's nodes and θf (the graded ones where clipped to them).
    _, d_extra = jax.jvp(lambda t, f: _graded_extra(graded, reversal, t, f), (theta, theta_f), (d_theta, d_theta_f))
    d_ends = jnp.zeros(p["ends"][0].shape, theta.dtype).at[p["at_rim"]].set(d_theta[p["order"]], unique_indices=True)
    d_ends = d_ends.at[p["at_extra"]].set(d_extra, unique_indices=True)
    d_starts = jnp.concatenate([jnp.reshape(d_theta_f, (1,)), d_ends[:-1]])
    length, d_length = p["length"], d_starts - d_ends
    y, w = gauss_legendre(SUB_NODES)
    d_sub = d_starts[:, None] - d_length[:, None] * y[None, :]
    _, (du_along, du_side) = jax.jvp(lambda t, a: velocity(t, *a), (p["sub"], velocity_args), (d_sub, d_args))
    u_along, u_side = p["u"]
    unit_along, unit_side = p["unit"]
    moving, k, stiff, rate = p["moving"], p["k"], p["stiff"], p["rate"]
    relative_k = jnp.where(p["positive"], d_modulus, 0.0) / k        # K̇/K
    d_size = jnp.where(moving, unit_along * du_along + unit_side * du_side, 0.0)
    d_rho = length[:, None] * (d_size / k - rate * relative_k) + d_length[:, None] * rate   # ρ̇
    d_climb = d_rho @ _integration_matrix(SUB_NODES).T
    d_h = d_rho @ w
    rest = d_h[:, None] - d_climb                                    # Λ̇b − Λ̇ at the sub-nodes
    # Smooth panels: the integral by the nodes in y.
    gentle = jnp.exp(p["climb"] - p["h"][:, None]) * w / k          # the smooth panels' weights over ℓ
    smooth = [jnp.sum(gentle * (length[:, None] * (du - (relative_k + rest) * u) + d_length[:, None] * u),
                      axis=-1) for du, u in ((du_along, u_along), (du_side, u_side))]
    # Stiff panels (ℓ > 0): in x = Λ − Λa, ṡ/ρ = u̇/|u| + (ℓ̇/ℓ − K̇/K)û, with D at the sub-nodes.
    gap = p["h"][:, None] - p["climb"]                               # Λb − Λ > 0 inside a stiff panel
    inside = stiff[:, None] & (gap > 0.0)
    ratio = jnp.where(inside, rest / jnp.where(inside, gap, 1.0), 0.0)
    stretch = jnp.where(stiff, d_length / jnp.where(stiff, length, 1.0), 0.0)[:, None] - relative_k
    inverse_size = jnp.where(moving, 1.0 / p["size"], 0.0)
    # The weights of (H − x)e^(−(H − x)) on a stiff panel: moments H·(m_k − m_(k+1)).
    h_safe, moments = p["h_safe"][:, None], p["moments"]
    lever = _apply(p["basis"], h_safe * (moments[..., :-1] - moments[..., 1:])) * h_safe
    weights = p["weights"]
    exact = [jnp.sum(weights * (du * inverse_size + stretch * unit) - lever * ratio * unit, axis=-1)
             for du, unit in ((du_along, unit_along), (du_side, unit_side))]
    decay = p["decay"]
    before = [jnp.concatenate([jnp.zeros((1,), e.dtype), e[:-1]]) for e in p["ends"]]
    gains = [jnp.where(stiff, e, s) - d_h * decay * m for e, s, m in zip(exact, smooth, before)]
    _, t_along, t_side = jax.lax.associative_scan(_compose, (decay, gains[0], gains[1]))
    at_nodes = p["at_nodes"]
    _, (l_along, l_side) = jax.jvp(lambda t, a, m: _locked_limit(velocity, t, a, m), (theta, velocity_args, modulus),
                                   (d_theta, d_args, d_modulus))
    positive = p["positive"]
    return (along, side), (jnp.where(positive, t_along[at_nodes], l_along),
                           jnp.where(positive, t_side[at_nodes], l_side))


def _speed_and_direction(u_along, u_side):
    """`(moving, |u|, û)` of the sliding velocity u: |u| is 1 and û is 0 where u = 0, so
    that the derivatives stay finite there."""
    squared = u_along * u_along + u_side * u_side
    moving = squared > 0.0
    size = jnp.sqrt(jnp.where(moving, squared, 1.0))
    return moving, size, (jnp.where(moving, u_along / size, 0.0), jnp.where(moving, u_side / size, 0.0))
