"""`jit`: `jax.jit` with the XLA options the model is fastest under, for every compiled entry point.

XLA:CPU hands some fused reductions to YNNPACK ("ynn" fusions). For the float64 rim
integrals its kernels are slower than XLA's own loops, so they are switched off
(docs/performance.md has the measurement). The option is passed
per compilation (`compiler_options`), so nothing else in the user's process changes; a
jaxlib that does not know it compiles without it.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp

from . import _jax  # noqa: F401  (float64 and the compilation cache, before any computation)
from ._traces import TracedFunction, storable

_NO_YNN = {"xla_cpu_experimental_ynn_fusion_type": ""}


@functools.cache
def compiler_options() -> dict:
    """The options `jit` passes: `_NO_YNN` if this jaxlib accepts it, else none."""
    try:
        jax.jit(jnp.negative, compiler_options=_NO_YNN).lower(1.0).compile()
    except Exception:  # an older or newer XLA without the flag
        return {}
    return dict(_NO_YNN)


def jit(fun=None, **kwargs):
    """`jax.jit(fun, **kwargs)` compiled with `compiler_options()`; usable as a decorator,
    with or without arguments. For diffwheel's own functions (static arguments by name
    only), a call at concrete inputs runs the program traced once and stored on disk
    (`_traces`), so that a new process does not trace the model again.

    The `jax.jit` object is made at the first call, not here: probing the options starts
    the JAX backend, which must wait until the user has chosen devices (`XLA_FLAGS`).
    """
    if fun is None:
        return functools.partial(jit, **kwargs)
    compiled = None

    @functools.wraps(fun)
    def call(*args, **kw):
        nonlocal compiled
        if compiled is None:
            jitted = jax.jit(fun, compiler_options=compiler_options(), **kwargs)
            storable_here = storable(fun) and set(kwargs) <= {"static_argnames"}
            static = kwargs.get("static_argnames", ())
            compiled = (TracedFunction(fun, jitted, compiler_options(), (static,) if isinstance(static, str) else static)
                        if storable_here else jitted)
        return compiled(*args, **kw)

    return call
