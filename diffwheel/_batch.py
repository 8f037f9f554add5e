"""Many operating points at once: flat arrays in, flat arrays out, compiled once.

The jobs (reproduction, sweeps, optimisation grids) all evaluate the model at many
points that differ in a few inputs. `evaluate_many` vmaps the model over those inputs in
fixed-size chunks, so that memory stays bounded and one compiled function serves every
chunk (the last one is padded).
"""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._evaluate import performance_state
from ._params import Options, ParameterError, Soil, Wheel

OPERATING_INPUTS = ("diameter", "width", "load", "slip", "yaw")
SOIL_INPUTS = ("n", "kc", "kphi", "c", "phi", "K", "c1", "c2", "gamma", "K_lateral")
OPTION_INPUTS = ("theta_r", "xi", "A1", "A2")
VARIABLES = OPERATING_INPUTS + SOIL_INPUTS + OPTION_INPUTS
OUTPUT_KEYS = ("theta_f", "theta_m", "sinkage", "drawbar_pull", "bulldozing_resistance", "torque",
               "steering_moment", "steering_moment_shear", "steering_moment_longitudinal",
               "steering_moment_lateral_bulldozing", "steering_moment_lateral_friction",
               "psi", "eta_s", "chi")
DEFAULT_CHUNK = 32768


def point_outputs(values: dict, soil: Soil, options: Options) -> dict:
    """Flat outputs (OUTPUT_KEYS and `status`) at one point.

    **Arguments:**

    - `values`: mapping with every OPERATING_INPUTS key (SI, yaw in rad) and optionally
      soil or option fields that replace those of `soil` and `options`.
    - `soil`, `options`: the fixed inputs.
    """
    soil = eqx.tree_at(lambda s: [getattr(s, k) for k in SOIL_INPUTS if k in values], soil,
                       [jnp.asarray(values[k], jnp.float64) for k in SOIL_INPUTS if k in values])
    options = eqx.tree_at(lambda o: [getattr(o, k) for k in OPTION_INPUTS if k in values], options,
                          [jnp.asarray(values[k], jnp.float64) for k in OPTION_INPUTS if k in values])
    wheel = Wheel(values["diameter"], values["width"])
    perf = performance_state(wheel, soil, values["load"], values["slip"], values["yaw"], options)
    out = perf.as_dict()
    flat = {k: v for k, v in out.items() if k != "steering_moment_parts"}
    flat.update({f"steering_moment_{k}": v for k, v in out["steering_moment_parts"].items()})
    flat["status"] = perf.status
    return flat


@jax.jit
def _evaluate_chunk(values: dict, soil: Soil, options: Options) -> dict:
    return jax.vmap(lambda v: point_outputs(v, soil, options))(values)


def evaluate_many(values: dict, soil: Soil, options: Options = Options(), chunk: int = DEFAULT_CHUNK,
                  on_chunk=None) -> dict:
    """The model at many points; infeasible points are flagged, never raised.

    **Arguments:**

    - `values`: mapping of VARIABLES names to arrays (or scalars) that broadcast to one
      shape; OPERATING_INPUTS are required (SI units, yaw in rad).
    - `soil`, `options`: inputs shared by every point.
    - `chunk`: points per compiled call; memory is O(chunk).
    - `on_chunk`: optional callback `(done, total)` after each chunk (progress bars).

    **Returns:** dict of NumPy arrays of the broadcast shape: every OUTPUT_KEYS entry (NaN
    where the status is not ok) and `status` (0 ok, 1 sinks past axle, 2 not converged).
    """
    unknown = set(values) - set(VARIABLES)
    if unknown:
        raise ParameterError(f"unknown input {sorted(unknown)[0]!r}; known: {', '.join(VARIABLES)}")
    missing = [k for k in OPERATING_INPUTS if k not in values]
    if missing:
        raise ParameterError(f"{missing[0]} must be given")
    arrays = np.broadcast_arrays(*[np.asarray(values[k], dtype=np.float64) for k in values])
    shape = arrays[0].shape
    flat = {k: a.ravel() for k, a in zip(values, arrays)}
    total = math.prod(shape)
    # Powers of two up to `chunk`: few distinct shapes, so few compilations.
    size = min(chunk, 1 << max(0, total - 1).bit_length())
    results = {k: np.empty(total) for k in OUTPUT_KEYS}
    results["status"] = np.empty(total, dtype=np.int32)
    for start in range(0, total, size):
        stop = min(start + size, total)
        # Pad the last chunk with its first point, so that every call has one shape.
        piece = {k: np.concatenate([a[start:stop], np.full(size - (stop - start), a[start])]) for k, a in flat.items()}
        out = _evaluate_chunk(piece, soil, options)
        for k in results:
            results[k][start:stop] = np.asarray(out[k])[: stop - start]
        if on_chunk is not None:
            on_chunk(stop, total)
    bad = results["status"] != 0
    for k in OUTPUT_KEYS:
        results[k][bad] = np.nan
    return {k: v.reshape(shape) for k, v in results.items()}
