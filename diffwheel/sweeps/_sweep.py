"""Sweeps: the model over a grid of inputs, as an `xarray.Dataset`, in memory or on disk.

A sweep is the outer product of 1-D coordinate arrays (diameter, width, load, slip, yaw
and any numeric soil or option parameter). Points are numbered in C order over the grid;
they are evaluated in chunks by `_batch.evaluate_range` (jit + vmap, sharded over every
JAX device), so memory is O(chunk) plus the results — and O(chunk) alone when the
results go to a Zarr store chunk by chunk, where an interrupted sweep resumes.

Large sweeps run on Dask (`_dask`): a local cluster of one worker process per core, or
an existing cluster at a scheduler's address; each task evaluates one store chunk (or one
piece of an in-memory sweep) and writes it itself, so the results are identical, bit for
bit, whatever the worker count.

Coordinates use the names and units of the command line: `diameter`, `width` (m),
`load` (N), `slip` (1), `yaw` (rad), and the `--set` keys, so `phi_deg` and
`theta_r_deg` are in degrees. Each variable's `units` attribute says so.

The parts are modules of their own: the grid (`_grid`), where the tasks run (`_cluster`),
the dataset (`_dataset`), the room it needs (`_room`), its files (`_files`) and resumable
stores (`_store`); this module is the sweep and its task.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import shutil  # noqa: F401  (the tests stub shutil.disk_usage through this module)
from pathlib import Path

import jax
import numpy as np
import xarray as xr
import zarr

from ..model._evaluate import DEFAULT_YAW_DEG
from ..model._params import Options, ParameterError, Soil, to_model
from ..model._presets import soil_preset
from ..runtime._io import check_output, write_text
from ._batch import DEFAULT_CHUNK, chunk_size, collect, evaluate_range
from ._cluster import _progress, _run, check_workers, sweep_client
from ._dataset import _dataset, fixed_inputs
from ._grid import _Grid, grid_coordinates
from ._room import check_room
from ._store import STORE_CHUNK, _fill_store, chunk_checksums, is_sweep_store, store_chunks  # noqa: F401  (store_chunks: re-exported)
from ._workers import WorkerError, usable_cores  # noqa: F401  (re-exported)

# Compiled calls in one task of an in-memory sweep: enough that a task's overhead is small,
# few enough that a worker's reply (every output of the task's points) stays small.
_TASK_PIECES = 16


def sweep(soil: Soil | str = "liu2012", options: Options = Options(), *, diameter, width, load, slip,
          yaw=to_model("yaw_deg", DEFAULT_YAW_DEG, math), store=None, chunk: int = DEFAULT_CHUNK,
          store_chunk: int = STORE_CHUNK, workers: int | None = None, scheduler=None, on_chunk=None,
          overwrite: bool = False, restart: bool = False, sources: dict | None = None, **parameters) -> xr.Dataset:
    """The model at every point of a grid; infeasible points are flagged, never raised.

    Every input given is a dimension of the result, in the order diameter, width, load,
    slip, yaw, then the parameters in `GRID_KEYS` order; one value gives a dimension of
    length 1. Inputs not given come from `soil` and `options` and are recorded in the
    dataset's attributes.

    **Arguments:**

    - `soil`: preset name or `Soil`; `options`: model readings.
    - `diameter`, `width` (m), `load` (N), `slip`, `yaw` (rad; default 25°): a number or
      a 1-D sequence each.
    - `parameters`: any of `GRID_KEYS` (the `--set` keys: `phi_deg`, `theta_r_deg` in
      degrees), and the optional inputs `grouser_height` (m), `grouser_count`,
      `slip_angle` (rad), a number or a 1-D sequence each (left out: a smooth wheel
      driving straight).
    - `store`: optional path of a Zarr store (`.zarr`) written chunk by chunk. It appears
      only when complete (until then it is `.NAME.partial` beside it, and `.NAME.lock`
      keeps a second writer out); calling again with the same inputs after an
      interruption resumes, keeping only the stored chunks whose checksums still match.
    - `overwrite`: replace an existing store at `store` (only ever a store `sweep` wrote).
    - `restart`: discard a partial store at `store` and start afresh. A partial store that
      cannot be resumed (of other inputs or code, or damaged) is an error without it.
    - `chunk`: points per device per compiled call; memory is O(chunk). Results depend
      on it in the last bit (XLA compiles each length differently), never on the device
      or worker count.
    - `store_chunk`: most points in one chunk of the store, which is one task on a
      cluster; an interruption loses at most the chunks in flight.
    - `workers`: 0 evaluates in this process, sharded over its JAX devices; n >= 1 on a
      local Dask cluster of n single-threaded worker processes (at most one per usable
      core) of one device each, which build their inputs and write their store chunks
      themselves. Default: one per core for sweeps of `WORKER_MIN_POINTS` (2^20) points or
      more on a CPU host, else 0. The results are the same bit for bit either way.
    - `scheduler`: run on an existing Dask cluster instead: its scheduler's address
      (`tcp://host:8786`) or a `distributed.Client`. Its workers must import this version
      of diffwheel, and with `store` see the store's folder at the same path.
    - `sources`: optional `{key: source}` of the soil and option values (`input_sources`
      of `resolve_inputs`); those of the fixed inputs become the attribute
      `input_sources` (a JSON object).
    - `on_chunk`: optional callback `(done, total)`: once at the start (`done` > 0 when
      resuming), then after each store chunk (with `store`) or every 16 compiled calls.

    **Returns:** an `xarray.Dataset` with every output of `evaluate --json` as a variable
    (`OUTPUT_KEYS`, NaN where the point is infeasible) and `status` (0 ok, 1 the load sinks
    the wheel past its axle, 2 the solve did not converge). With `store`, the dataset is
    opened lazily from the store. Raises `ParameterError` naming the input if a value is
    out of range, and before any work if the results would not fit in memory (without
    `store`) or on disk (with it).
    """
    for name, value in (("chunk", chunk), ("store_chunk", store_chunk)):
        if not (isinstance(value, int) and value >= 1):
            raise ParameterError(f"{name} must be a whole number >= 1, got {value!r}")
    check_workers(workers, scheduler)
    soil = soil_preset(soil) if isinstance(soil, str) else soil
    coords = grid_coordinates(soil, dict(diameter=diameter, width=width, load=load, slip=slip, yaw=yaw,
                                         **parameters))
    shape = tuple(len(v) for v in coords.values())
    total = math.prod(shape)
    attrs = fixed_inputs(soil, options, coords)
    if sources is not None:
        attrs["input_sources"] = json.dumps({k: v for k, v in sources.items() if k not in coords})
    if store is not None:
        store = check_output(store, "store", kind="store", suffixes=(".zarr",), overwrite=overwrite,
                             replaceable=is_sweep_store)
    check_room(total, None if store is None else store.suffix, Path(store or ".").absolute().parent)
    # Points per device per call: the same in every process, whatever its device count.
    per_device = chunk_size(total, chunk, devices=1)
    # Soil and options travel to the workers with every task: as NumPy, not device arrays.
    task = functools.partial(_Points, _Grid(coords), *jax.tree.map(np.asarray, (soil, options)), per_device)
    with sweep_client(total, workers, scheduler) as client:
        if store is not None:
            _fill_store(store, coords, attrs, task, (chunk, store_chunk), client, on_chunk, restart)
            return xr.open_zarr(store, chunks=None)
        if on_chunk is not None:
            on_chunk(0, total)
        step = _TASK_PIECES * per_device * jax.local_device_count()
        tasks = [task(a, min(a + step, total)) for a in range(0, total, step)]
        done = _progress(_run(tasks, client), 0, total, on_chunk)
        results = collect(((t.start, t.stop, out) for t, out in done), 0, total)
        return _dataset(coords, {k: v.reshape(shape) for k, v in results.items()}, attrs)


@dataclasses.dataclass(frozen=True)
class _Points:
    """A sweep's unit of work, run in this process or on a Dask worker: the outputs of
    points start..stop-1 of `grid` (`evaluate_range`, `per_device` points a call on each
    of the process's devices).

    With `store`, the points are one whole chunk of that Zarr store, at `region`: they are
    written there, then their checksums (`chunk_checksums`) into the file `marker`, and
    nothing is returned, so that neither the outputs nor their compression pass through
    the client. Written twice (a task rerun after its worker died), a chunk holds the
    same bits.
    """

    grid: _Grid
    soil: Soil
    options: Options
    per_device: int
    start: int
    stop: int
    store: str | None = None
    region: tuple | None = None
    marker: str | None = None

    def __call__(self):
        size = self.per_device * jax.local_device_count()
        out = collect(evaluate_range(self.grid, self.start, self.stop, self.soil, self.options, size),
                      self.start, self.stop)
        if self.store is None:
            return out
        arrays = zarr.open_group(self.store, mode="r+")
        block = [s.stop - s.start for s in self.region]
        for name, values in out.items():
            arrays[name][self.region] = values.reshape(block)
        write_text(self.marker, json.dumps(chunk_checksums(out)))  # last: the chunk counts as stored
        return None
