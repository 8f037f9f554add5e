"""Many operating points at once: flat arrays in, flat arrays out, compiled once.

The jobs (reproduction, sweeps, optimisation grids) all evaluate the model at many
points that differ in a few inputs. `evaluate_many` vmaps the model over those inputs in
fixed-size chunks, so that memory stays bounded and one compiled function serves every
chunk (the last one is padded). Each chunk is split over every JAX device
(`jax.sharding`), and a point's outputs do not depend on how many devices there are.
"""

from __future__ import annotations

import functools
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from ..model._evaluate import OUTPUT_QUANTITIES, evaluate
from ..model._params import (
    NUMERIC_KEYS,
    NUMERIC_SOIL_KEYS,
    OPTION_QUANTITIES,
    POINT_QUANTITIES,
    SOIL_QUANTITIES,
    WHEEL_QUANTITIES,
    Options,
    ParameterError,
    Soil,
    Wheel,
    _left_out,
)
from ..runtime._compile import jit

OPERATING_INPUTS = tuple(POINT_QUANTITIES)
# The inputs a point may leave out (the grousers, the slip angle): the model then leaves
# their terms out of its program.
OPTIONAL_INPUTS = tuple(k for k, q in POINT_QUANTITIES.items() if q.optional)
# The model fields a point may vary: the numeric soil and option keys (`NUMERIC_KEYS`).
SOIL_INPUTS = tuple(SOIL_QUANTITIES[k].name for k in NUMERIC_SOIL_KEYS)
OPTION_INPUTS = tuple(q.name for k, q in OPTION_QUANTITIES.items() if k in NUMERIC_KEYS)
VARIABLES = OPERATING_INPUTS + SOIL_INPUTS + OPTION_INPUTS
OUTPUT_KEYS = tuple(OUTPUT_QUANTITIES)
OUTPUT_UNITS = {k: q.unit for k, q in OUTPUT_QUANTITIES.items()}
# Points per device per compiled call: large enough that the per-call overhead is small,
# small enough to bound the peak memory of a sweep.
DEFAULT_CHUNK = 2048
# Points per vectorised pass within a call (`map_points`). Small enough for the vmapped
# model's temporaries to stay in cache: 2·nodes·Y_NODES values a point in the rim-shear
# integral, and a few hundred a point in each array of the `dahl` law's path integral
# (the rim's panels times their sub-nodes), whose derivative otherwise runs from main
# memory (docs/performance.md).
SUB_BATCH = 128
AXIS = "points"


def point_outputs(values: dict, soil: Soil, options: Options) -> dict:
    """Flat outputs (OUTPUT_KEYS and `status`) at one point.

    **Arguments:**

    - `values`: mapping with every OPERATING_INPUTS key but the OPTIONAL_INPUTS (SI, angles
      in rad) and optionally soil or option fields that replace those of `soil` and `options`.
    - `soil`, `options`: the fixed inputs.
    """
    soil = eqx.tree_at(lambda s: [getattr(s, k) for k in SOIL_INPUTS if k in values], soil,
                       [jnp.asarray(values[k], jnp.float64) for k in SOIL_INPUTS if k in values], is_leaf=_left_out)
    options = eqx.tree_at(lambda o: [getattr(o, k) for k in OPTION_INPUTS if k in values], options,
                          [jnp.asarray(values[k], jnp.float64) for k in OPTION_INPUTS if k in values])
    wheel = Wheel(**{q.name: values.get(q.name) if q.optional else values[q.name] for q in WHEEL_QUANTITIES.values()})
    perf = evaluate(wheel, soil, values["load"], values["slip"], values["yaw"], options,
                    slip_angle=values.get("slip_angle"), throw=False)
    return {**perf.outputs(), "status": perf.status}


def map_points(point_function):
    """`point_function(values, soil, options)` over a leading axis of `values`, in
    vectorised passes of `SUB_BATCH` points (`jax.lax.map` of a `jax.vmap`), or in one pass
    where the length is not a multiple of it (so that the program holds one copy of the
    model). Every mapped length runs the same pass; a point's outputs may differ in
    rounding between a mapped length and a vmap of another (XLA's code for a vmapped loop
    differs with its length; tests/test_sweep.py holds them to 1e-12)."""
    vmapped = jax.vmap(point_function, in_axes=(0, None, None))

    def mapped(values, soil, options):
        length = jax.tree.leaves(values)[0].shape[0]
        if length <= SUB_BATCH or length % SUB_BATCH:
            return vmapped(values, soil, options)
        return jax.lax.map(lambda v: point_function(v, soil, options), values, batch_size=SUB_BATCH)

    return mapped


def sharded(point_function):
    """`point_function(values, soil, options)` vmapped over a chunk split across all devices
    (`map_points` on each).

    The chunk's leading axis is sharded over a one-axis `Mesh` of this process's devices
    (`jax.local_devices()`) with a `NamedSharding`, and each device
    runs one single-device executable of the vmapped function on its own shard. (A
    `shard_map` over the mesh is compiled by the SPMD partitioner into a different
    program whose results differ from the one-device program's in the last bit; the
    same executable everywhere gives the same bits whatever the device count.)

    The options are compiled in as constants (one compilation for each distinct
    `Options`): XLA then simplifies the rim rule for the exit angle θr and ξ, rather than
    carrying them as traced values through every node of the solve.

    **Arguments:** `point_function`: flat dict of scalars, `Soil`, `Options` -> pytree.

    **Returns:** `run(values, soil, options)`: `values` a dict of 1-D NumPy arrays whose
    length is a multiple of `jax.local_device_count()`, `options` with concrete values;
    the result is a pytree of NumPy arrays over the whole chunk.
    """
    mapped = map_points(point_function)
    local = jit(lambda values, soil, options: mapped(values, soil, options.tree()), static_argnums=2)

    def run(values: dict, soil: Soil, options: Options):
        frozen = _Constant(options)
        if jax.local_device_count() == 1:  # nothing to shard: skip placing shards, a fixed cost a chunk
            return jax.tree.map(np.asarray, local(values, soil, frozen))
        sharding = _sharding(tuple(jax.local_devices()))
        arrays = {k: jax.make_array_from_callback(v.shape, sharding, lambda index, v=v: v[index])
                  for k, v in values.items()}
        shards = zip(*(a.addressable_shards for a in arrays.values()))
        pieces = [local({k: s.data for k, s in zip(arrays, row)}, soil, frozen) for row in shards]
        length = len(next(iter(values.values())))
        out = jax.tree.map(lambda *p: jax.make_array_from_single_device_arrays((length,), sharding, list(p)),
                           *pieces)
        return jax.tree.map(np.asarray, out)

    return run


class _Constant:
    """A pytree of concrete scalars as a static (hashable) jit argument, equal by value."""

    def __init__(self, tree):
        leaves, self.treedef = jax.tree.flatten(tree)
        self.leaves = tuple(float(x) for x in leaves)

    def __hash__(self):
        return hash((self.treedef, self.leaves))

    def __eq__(self, other):
        return isinstance(other, _Constant) and (self.treedef, self.leaves) == (other.treedef, other.leaves)

    def tree(self):
        return jax.tree.unflatten(self.treedef, [jnp.asarray(x, jnp.float64) for x in self.leaves])


@functools.cache
def _sharding(devices: tuple) -> NamedSharding:
    return NamedSharding(Mesh(np.asarray(devices), (AXIS,)), PartitionSpec(AXIS))


evaluate_chunk = sharded(point_outputs)


def chunk_size(total: int, chunk: int = DEFAULT_CHUNK, devices: int | None = None) -> int:
    """Points per compiled call for `total` points: `devices` slices of one size.

    The slice is a power of two up to `chunk` (few distinct shapes, so few compilations)
    that depends on `total` and `chunk` only: every device then runs the same compiled
    program on the same points whatever the device count, which keeps results
    bit-identical (XLA's code for a vmapped loop may differ with its length).

    **Arguments:** `total` points; `chunk` points per device at most; `devices` per call
    (default `jax.local_device_count()`).
    """
    devices = jax.local_device_count() if devices is None else devices
    return min(chunk, 1 << max(0, total - 1).bit_length()) * devices


def evaluate_range(inputs, start: int, stop: int, soil: Soil, options: Options, size: int):
    """The model at points `start <= k < stop`, in pieces of at most `size` points.

    **Arguments:**

    - `inputs`: `inputs(a, b)` -> dict of VARIABLES names to 1-D arrays of the inputs of
      points a..b-1 (SI units, yaw in rad).
    - `start`, `stop`: the range of point numbers.
    - `soil`, `options`: inputs shared by every point.
    - `size`: points per compiled call (`chunk_size`), split over this process's devices.

    **Yields:** `(a, b, outputs)` for consecutive pieces: every OUTPUT_KEYS entry (NaN
    where the status is not ok) and `status` (a `Status`: 0 ok, 1 sinks past axle, 2 not converged, 3 a skid outside the model).
    """
    for a in range(start, stop, size):
        b = min(a + size, stop)
        # Pad the piece with its first point, so that every call has one shape.
        piece = {k: np.concatenate([v, np.full(size - (b - a), v[0])]) for k, v in inputs(a, b).items()}
        out = {k: np.asarray(v)[: b - a] for k, v in evaluate_chunk(piece, soil, options).items()}
        bad = out["status"] != 0
        yield a, b, {k: np.where(bad, np.nan, v) if k in OUTPUT_KEYS else v for k, v in out.items()}


def collect(pieces, start: int, stop: int, on_chunk=None) -> dict:
    """The `(a, b, outputs)` pieces of `evaluate_range(..., start, stop, ...)` gathered
    into flat arrays over points start..stop-1.

    **Arguments:** `pieces`; `start`, `stop`: their range; `on_chunk`: optional callback
    `(done, stop - start)` after each piece.
    """
    total = stop - start
    results = {k: np.empty(total) for k in OUTPUT_KEYS}
    results["status"] = np.empty(total, dtype=np.int32)
    for a, b, out in pieces:
        for k in results:
            results[k][a - start:b - start] = out[k]
        if on_chunk is not None:
            on_chunk(b - start, total)
    return results


def evaluate_many(values: dict, soil: Soil, options: Options = Options(), chunk: int = DEFAULT_CHUNK,
                  on_chunk=None) -> dict:
    """The model at many points; infeasible points are flagged, never raised.

    **Arguments:**

    - `values`: mapping of VARIABLES names to arrays (or scalars) that broadcast to one
      shape; OPERATING_INPUTS are required but the OPTIONAL_INPUTS (SI units, angles in rad).
    - `soil`, `options`: inputs shared by every point.
    - `chunk`: points per device per compiled call; memory is O(chunk).
    - `on_chunk`: optional callback `(done, total)` after each chunk (progress bars).

    **Returns:** dict of NumPy arrays of the broadcast shape: every OUTPUT_KEYS entry (NaN
    where the status is not ok) and `status` (a `Status`: 0 ok, 1 sinks past axle, 2 not converged, 3 a skid outside the model).
    """
    unknown = set(values) - set(VARIABLES)
    if unknown:
        raise ParameterError(f"unknown input {sorted(unknown)[0]!r}; known: {', '.join(VARIABLES)}")
    missing = [k for k in OPERATING_INPUTS if k not in values and k not in OPTIONAL_INPUTS]
    if missing:
        raise ParameterError(f"{missing[0]} must be given")
    arrays = np.broadcast_arrays(*[np.asarray(values[k], dtype=np.float64) for k in values])
    shape = arrays[0].shape
    flat = {k: a.ravel() for k, a in zip(values, arrays)}
    total = math.prod(shape)
    pieces = evaluate_range(lambda a, b: {k: v[a:b] for k, v in flat.items()}, 0, total, soil, options,
                            chunk_size(total, chunk))
    results = collect(pieces, 0, total, on_chunk)
    return {k: v.reshape(shape) for k, v in results.items()}
