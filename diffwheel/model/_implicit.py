"""Scalar roots differentiated by the implicit-function theorem, whatever found them.

For a residual F(x, p) = 0 solved for x, dx = −(∂F/∂p · dp) / (∂F/∂x), and any outputs
O(x, p) computed with it change by ∂O/∂p · dp + ∂O/∂x · dx. Derivatives never pass
through the solver's iterations, so they cost one linearisation of (F, O) whatever the
iteration count, and a law that changes the residual changes only `system`. Outputs
that do not enter the residual (`downstream`) are linearised once, in (x, p) together.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from ..runtime import _jax  # noqa: F401  (float64 and the compilation cache, before any computation)


def implicit_root(solve, system, downstream=None):
    """Wrap a scalar root finder so that its root and outputs are differentiable.

    **Arguments:**

    - `solve(params)` -> `(x, outputs, info)`: the root x of `system(x, params)[0]`, the
      outputs `system(x, params)[1]` there (as accurately as the solver has them: it may
      have extrapolated them to x), and `info`, a pytree of floats (a residual, say) that
      is not differentiated. With `downstream`, `outputs` is the pair
      `(system's outputs, downstream(x, params))`.
    - `system(x, params)` -> `(residual, outputs)`: the residual F(x, p) and the outputs
      O(x, p), an ordinary differentiable function.
    - `downstream(x, params)` -> outputs that do not enter the residual (None: none): they
      are linearised once, with the tangent (dx, dp), where `system`'s outputs share its
      two linearisations (in p, and in x for ∂F/∂x) with the residual.

    **Returns:** a function `params -> (x, outputs, info)` with the values of `solve` and
    the implicit-function derivatives (forward and reverse mode: `jax.custom_jvp`).
    """
    @jax.custom_jvp
    def root(params):
        return solve(params)

    @root.defjvp
    def root_jvp(primals, tangents):
        (params,), (d_params,) = primals, tangents
        x, outputs, info = solve(params)
        _, (d_residual, d_outputs) = jax.jvp(lambda p: system(x, p), (params,), (d_params,))
        _, (slope, output_slopes) = jax.jvp(lambda y: system(y, params), (x,), (jnp.ones_like(x),))
        dx = -d_residual / slope
        d_outputs = jax.tree.map(lambda d, s: d + s * dx, d_outputs, output_slopes)
        if downstream is not None:
            _, d_later = jax.jvp(downstream, (x, params), (dx, d_params))
            d_outputs = (d_outputs, d_later)
        return (x, outputs, info), (dx, d_outputs, jax.tree.map(jnp.zeros_like, info))

    return root
