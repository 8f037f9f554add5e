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
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import json
import math
import os
import re
import shutil
import warnings
import zlib
from pathlib import Path

import equinox as eqx
import jax
import numpy as np
import pandas as pd
import xarray as xr
import zarr
from zarr.codecs import BloscCodec

from .._version import __version__
from ..model._contact import Status
from ..model._evaluate import DEFAULT_YAW_DEG
from ..model._params import (
    NUMERIC_KEYS,
    POINT_QUANTITIES,
    SETTABLE_QUANTITIES,
    SOIL_QUANTITIES,
    Options,
    ParameterError,
    Soil,
    check_number,
    check_value,
    given,
    soil_preset,
    to_model,
)
from ..runtime._host import code_fingerprint
from ..runtime._io import atomic_path, check_output, exclusive_lock, replace_path, write_text
from ._batch import DEFAULT_CHUNK, OPERATING_INPUTS, OUTPUT_KEYS, OUTPUT_UNITS, chunk_size, collect, evaluate_range
from ._grid import grid_values
from ._workers import WorkerError, usable_cores  # noqa: F401  (WorkerError: re-exported)

# Numeric `--set` keys: the soil and option parameters a sweep can vary point by point
# (the others, such as the laws, change the compiled model: one value a sweep).
GRID_KEYS = NUMERIC_KEYS
# Keys given in degrees, and the model input (rad) each one sets.
_DEGREES = {k: q.name for k, q in SETTABLE_QUANTITIES.items() if q.degrees}
INPUT_UNITS = {k: "rad" if q.degrees else q.unit for k, q in POINT_QUANTITIES.items()} | {
    k: SETTABLE_QUANTITIES[k].unit for k in GRID_KEYS}
STORE_CHUNK = 1 << 17         # points per chunk of a Zarr store (1 MiB a variable)
STATUS_FILL = -1               # status of a point a partial store has not computed yet
# Byte-shuffled LZ4 (Blosc): on the float64 outputs of a sweep it compresses better than
# zarr's default zstd and writes faster; the workers write their own store chunks, so
# that time is taken from the evaluation.
_STORE_CODEC = BloscCodec(cname="lz4", clevel=5, shuffle="shuffle")
_PROGRESS = ".diffwheel-progress"  # completed-chunk markers inside a partial store
# Compiled calls in one task of an in-memory sweep: enough that a task's overhead is small,
# few enough that a worker's reply (every output of the task's points) stays small.
_TASK_PIECES = 16
# Below this many points a sweep stays in-process by default: starting a local cluster
# (importing JAX in each worker and loading its compiled programs) costs seconds.
WORKER_MIN_POINTS = 1 << 20


def default_workers(total: int) -> int:
    """Local worker processes for a sweep of `total` points: one per usable core on a CPU
    host from `WORKER_MIN_POINTS` points, else 0 (in-process)."""
    cores = usable_cores()
    if len(cores) < 2 or total < WORKER_MIN_POINTS or jax.default_backend() != "cpu":
        return 0
    return len(cores)


# A Dask address: an optional protocol (tcp, tls, ucx, ws, wss), a host name or an IPv4
# or bracketed IPv6 address and a port (which Dask requires); or inproc://NAME. No spaces.
_SCHEDULER_ADDRESS = re.compile(r"(?:(?:tcp|tls|ucx|ws|wss)://)?(?:[A-Za-z0-9._-]+|\[[0-9A-Fa-f:.]+\]):[0-9]{1,5}/?"
                                r"|inproc://\S+", re.ASCII)


def check_workers(workers, scheduler) -> None:
    """Raise `ParameterError` unless `workers` (None or 0..cores) and `scheduler` (None, an
    address, or a `distributed.Client`) are a valid choice of where a sweep runs."""
    cores = len(usable_cores())
    if workers is not None and not (isinstance(workers, int) and 0 <= workers <= cores):
        raise ParameterError(f"workers must be a whole number in [0, {cores}] (one per usable core), got {workers!r}")
    if workers is not None and scheduler is not None:
        raise ParameterError("give workers or scheduler, not both (a scheduler's cluster has its own workers)")
    if isinstance(scheduler, str) and not _SCHEDULER_ADDRESS.fullmatch(scheduler):
        # Checked here: distributed takes any text, then waits out its timeout on it and
        # leaves a client behind whose cleanup fails as the process exits.
        raise ParameterError(f"scheduler must be the address of a Dask scheduler, [PROTOCOL://]HOST:PORT "
                             f"(e.g. tcp://host:8786), got {scheduler!r}")


@contextlib.contextmanager
def sweep_client(total: int, workers: int | None = None, scheduler=None):
    """Where a sweep of `total` points runs, for the `with` block: a `distributed.Client`,
    or None for this process.

    **Arguments:** `total` points; `workers`, `scheduler` as in `sweep`.

    **Returns:** (yields) None in-process (`workers` 0, or by default a sweep below
    `WORKER_MIN_POINTS` or on one core); else a client of the cluster at `scheduler`, or
    of a local cluster of `workers` (default one per core) worker processes, started for
    the block and stopped after it.
    """
    check_workers(workers, scheduler)
    workers = default_workers(total) if workers is None and scheduler is None else workers
    if scheduler is None and not workers:
        yield None
        return
    from . import _dask  # only here: distributed is slow to import, and small sweeps never need it

    with _dask.client(workers, scheduler) as client:
        yield client


def sweep_devices(client) -> int:
    """Evaluations a sweep runs at once on `client` (`sweep_client`): this process's JAX
    devices, or the threads of the cluster's workers."""
    if client is None:
        return jax.local_device_count()
    from . import _dask

    return _dask.worker_threads(client)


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
class _Grid:
    """`inputs(start, stop)` of `evaluate_range` over the grid of `coords` (points in C
    order); picklable, so that a worker process builds its own inputs."""

    coords: dict

    def __call__(self, start: int, stop: int) -> dict:
        index = np.unravel_index(np.arange(start, stop), tuple(len(v) for v in self.coords.values()))
        return {_DEGREES.get(k, k): SETTABLE_QUANTITIES[k].to_model(v[i]) if k in _DEGREES else v[i]
                for (k, v), i in zip(self.coords.items(), index)}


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


def _run(tasks: list, client):
    """`(task, task())` for each of `tasks`: here in order (`client` None), or on the Dask
    cluster of `client` as they finish."""
    if client is None:
        return ((task, task()) for task in tasks)
    from . import _dask

    return _dask.run(client, tasks)


def _progress(pairs, done: int, total: int, on_chunk):
    """The `(task, value)` pairs of `_run`, calling `on_chunk(points done, total)` after the
    consumer has taken each (`done` points were done before the first). Closes `pairs` on
    leaving, so that a cluster's unfinished tasks are cancelled while its client is open."""
    with contextlib.closing(pairs):
        for task, value in pairs:
            done += task.stop - task.start
            yield task, value
            if on_chunk is not None:
                on_chunk(done, total)


def grid_coordinates(soil: Soil, given: dict) -> dict:
    """Validated 1-D coordinate arrays of a sweep, in dimension order (see `sweep`)."""
    unknown = set(given) - set(OPERATING_INPUTS) - set(GRID_KEYS)
    if unknown:
        raise ParameterError(f"cannot sweep {sorted(unknown)[0]!r}; sweepable: "
                             f"{', '.join(OPERATING_INPUTS + GRID_KEYS)}")
    coords = {}
    for key in OPERATING_INPUTS + GRID_KEYS:
        if key not in given:
            continue
        check_number(key, given[key])
        values = np.atleast_1d(np.asarray(given[key], dtype=np.float64))
        if values.ndim != 1 or values.size == 0:
            raise ParameterError(f"{key} must be a number or a non-empty 1-D sequence, got shape {values.shape}")
        values = grid_values(values)  # the command line's grid, whichever way it is given
        q = POINT_QUANTITIES.get(key)
        if q is not None:  # an operating input, in the model's units (rad)
            check_value(q.key, values, scale=q.scale)
        else:
            check_value(key, values)
        coords[key] = values
    if "c1" in coords or "c2" in coords:
        # Soil checks c1 + c2 < 1; the largest pair decides it for the whole grid.
        dataclasses.replace(soil, **{k: np.max(coords[k]) for k in ("c1", "c2") if k in coords})
    return coords


def fixed_inputs(soil: Soil, options: Options, coords: dict) -> dict:
    """The `--set` keys a sweep does not vary, with their values (angles in degrees).

    Values are numbers or strings (NetCDF attributes cannot be booleans).
    """
    fixed = {}
    for key, q in SETTABLE_QUANTITIES.items():
        if key in coords:
            continue
        value = getattr(soil if key in SOIL_QUANTITIES else options, q.name)
        fixed[key] = (value.name if isinstance(value, eqx.Module) else str(value).lower() if q.kind is bool
                      else value if q.kind is int else float(q.from_model(np.asarray(given(value)))))
    fixed["nodes"] = options.nodes
    return fixed


def _variable_attributes(key: str) -> dict:
    if key == "status":
        return {"units": "1", "flag_values": np.asarray(list(Status), dtype=np.int32),
                "flag_meanings": " ".join(s.label for s in Status)}
    return {"units": OUTPUT_UNITS[key]}


def _dataset_attributes(attrs: dict) -> dict:
    return {"title": "diffwheel sweep", "diffwheel_version": __version__, **attrs}


def _coordinates(coords: dict) -> dict:
    return {k: (k, v, {"units": INPUT_UNITS[k]}) for k, v in coords.items()}


def _dataset(coords: dict, results: dict, attrs: dict) -> xr.Dataset:
    dims = tuple(coords)
    data = {k: (dims, v, _variable_attributes(k)) for k, v in results.items()}
    return xr.Dataset(data, coords=_coordinates(coords), attrs=_dataset_attributes(attrs))


# --- writers -----------------------------------------------------------------------------

def write_netcdf(ds: xr.Dataset, path: str | Path, overwrite: bool = False) -> None:
    """Write a sweep to NetCDF-4 atomically; an existing file is replaced only with `overwrite`."""
    check_output(path, "path", overwrite=overwrite)
    with atomic_path(path) as tmp:
        ds.to_netcdf(tmp, engine="netcdf4")


SWEEP_FORMATS = (".nc", ".csv", ".zarr")


def check_sweep_output(path: str | Path, flag: str, overwrite: bool = False) -> Path:
    """`path` as a `Path` if a sweep can be written there (`check_output`: a `.nc` or `.csv`
    file, with the CSV's sidecar, or a `.zarr` store); else a `ParameterError` naming `flag`."""
    path = Path(path)
    store = path.suffix.lower() == ".zarr"
    check_output(path, flag, kind="store" if store else "file", suffixes=SWEEP_FORMATS, overwrite=overwrite,
                 replaceable=is_sweep_store)
    if path.suffix.lower() == ".csv":
        check_output(csv_sidecar(path), flag, overwrite=overwrite)
    return path


def csv_sidecar(path: str | Path) -> Path:
    """The JSON file beside a CSV sweep (`NAME.csv.json`) that holds what a CSV cannot: the
    dataset's attributes (the fixed inputs and their sources) and every column's unit."""
    path = Path(path)
    return path.with_name(path.name + ".json")


def write_csv(ds: xr.Dataset, path: str | Path, rows: int = 1 << 16, overwrite: bool = False) -> None:
    """Write a sweep as CSV atomically, one row per point (C order over the grid), and its
    `csv_sidecar`; existing files are replaced only with `overwrite`.

    Columns: the coordinates in dimension order, every output, then status. Floats are
    written in their shortest exact form, NaN as `nan`. Memory is O(rows).
    """
    check_output(path, "path", overwrite=overwrite)
    check_output(csv_sidecar(path), "path", overwrite=overwrite)
    dims, shape = ds.status.dims, ds.status.shape
    outputs = list(OUTPUT_KEYS) + ["status"]
    flat = {k: ds[k].values.reshape(-1) for k in outputs}
    total = math.prod(shape)
    with atomic_path(path) as tmp, open(tmp, "w", newline="") as f:
        for start in range(0, total, rows):
            stop = min(start + rows, total)
            index = np.unravel_index(np.arange(start, stop), shape)
            frame = {d: ds[d].values[i] for d, i in zip(dims, index)}
            frame.update({k: flat[k][start:stop] for k in outputs})
            pd.DataFrame(frame).to_csv(f, header=start == 0, index=False, na_rep="nan")
    units = {k: ds[k].attrs.get("units", "1") for k in (*dims, *outputs)}
    attrs = {k: v.tolist() if isinstance(v, np.ndarray) else v for k, v in ds.attrs.items()}
    write_text(csv_sidecar(path), json.dumps({"attributes": attrs, "units": units}, indent=2) + "\n")


# Bytes a point of every output takes in memory, and (roughly, from above) in each file
# format: a store's compression keeps it below the raw size, CSV text ~20 columns of up
# to ~20 characters.
POINT_BYTES = 8 * len(OUTPUT_KEYS) + 4
_FILE_POINT_BYTES = {".nc": POINT_BYTES, ".zarr": POINT_BYTES, ".csv": 400}


def _available_memory() -> float | None:
    """Bytes of memory available to a new allocation (Linux's MemAvailable), or None."""
    try:
        with open("/proc/meminfo") as f:
            fields = dict(line.split(":", 1) for line in f)
        return float(fields["MemAvailable"].split()[0]) * 1024
    except (OSError, KeyError, ValueError):
        return None


def check_room(total: int, suffix: str | None, folder: str | Path = ".") -> None:
    """Raise `ParameterError` before a sweep of `total` points starts if its results would
    not fit in memory (every format but `.zarr`, which streams, is gathered in memory
    first) or its file (`suffix`; None: no file) on the disk of `folder`."""
    def gb(n):
        return f"{n / 1e9:.3g} GB"

    if suffix != ".zarr":
        need, have = total * POINT_BYTES, _available_memory()
        if have is not None and need > have:
            raise ParameterError(f"a sweep of {total} points needs ~{gb(need)} of memory for its results and "
                                 f"{gb(have)} is available; write it to a .zarr store, which streams to disk")
    if suffix is not None:
        need, have = total * _FILE_POINT_BYTES[suffix], shutil.disk_usage(folder).free
        if need > have:
            raise ParameterError(f"a sweep of {total} points needs up to ~{gb(need)} on disk as {suffix} and "
                                 f"{gb(have)} is free in {folder}")


# --- resumable Zarr stores ----------------------------------------------------------------

def store_chunks(shape: tuple, chunk: int) -> tuple:
    """Chunk shape of a store: trailing axes whole, one axis split, leading axes 1.

    Such a chunk is a contiguous range of point numbers (C order) of at most `chunk`
    points, so every store chunk is written once, whole, by the chunk loop.
    """
    block = [1] * len(shape)
    size = 1
    for axis in reversed(range(len(shape))):
        if size * shape[axis] > chunk:
            block[axis] = max(1, chunk // size)
            break
        block[axis] = shape[axis]
        size *= shape[axis]
    return tuple(block)


def _regions(shape: tuple, block: tuple):
    """(start, stop, region) of every store chunk, in point order."""
    grid = [-(-n // b) for n, b in zip(shape, block)]
    for index in np.ndindex(*grid):
        region = tuple(slice(i * b, min((i + 1) * b, n)) for i, b, n in zip(index, block, shape))
        start = int(np.ravel_multi_index([s.start for s in region], shape))
        yield start, start + math.prod(s.stop - s.start for s in region), region


def _create_store(path: Path, coords: dict, attrs: dict, block: tuple) -> None:
    """An empty store: coordinates, attributes, and the outputs without data."""
    xr.Dataset(coords=_coordinates(coords), attrs=_dataset_attributes(attrs)).to_zarr(
        path, mode="w", consolidated=False)
    group = zarr.open_group(path, mode="r+")
    shape = tuple(len(v) for v in coords.values())
    for key in list(OUTPUT_KEYS) + ["status"]:
        status = key == "status"
        attributes = {k: v.tolist() if isinstance(v, np.ndarray) else v for k, v in _variable_attributes(key).items()}
        group.create_array(key, shape=shape, chunks=block, dtype=np.int32 if status else np.float64,
                           fill_value=STATUS_FILL if status else np.nan, dimension_names=tuple(coords),
                           attributes=attributes, compressors=_STORE_CODEC)


def is_sweep_store(path: str | Path) -> bool:
    """Whether `path` holds a complete store written by `sweep` (its group metadata says so)."""
    try:
        meta = json.loads((Path(path) / "zarr.json").read_text())
        return meta["attributes"]["title"] == _dataset_attributes({})["title"]
    except (OSError, ValueError, KeyError, TypeError):
        return False


def chunk_checksums(out: dict) -> dict:
    """CRC-32 of each output's values in one store chunk, as stored (C order)."""
    return {k: zlib.crc32(np.ascontiguousarray(v)) for k, v in sorted(out.items())}


def _stored_checksums(group, region: tuple):
    """`chunk_checksums` of what `group` holds at `region`, or None where it cannot be read."""
    try:
        return chunk_checksums({k: group[k][region] for k in list(OUTPUT_KEYS) + ["status"]})
    except Exception:  # a missing array or a damaged chunk file: the chunk is recomputed
        return None


def _open_partial(partial: Path, spec: str, shape: tuple, block: tuple):
    """The zarr group of a resumable partial store, or the reason it cannot be resumed."""
    spec_file = partial / _PROGRESS / "spec.json"
    try:
        if spec_file.read_text() != spec:
            return None, "it holds another sweep (other inputs, chunking or diffwheel code)"
        group = zarr.open_group(partial, mode="r+")
        for key in list(OUTPUT_KEYS) + ["status"]:
            array = group[key]
            if array.shape != shape or array.chunks != block:
                return None, f"its {key} array has the wrong shape"
    except Exception as err:  # unreadable or truncated metadata, in whatever form zarr reports it
        return None, f"it is damaged ({type(err).__name__}: {err})"
    return group, None


def _fill_store(path: Path, coords: dict, attrs: dict, task, chunks: tuple, client, on_chunk,
                restart: bool) -> None:
    """Evaluate the store chunks `path` lacks into `.NAME.partial`, then move it onto `path`.

    `task(start, stop, store, region, marker)` is the `_Points` that computes and stores
    one chunk; `chunks` is `(chunk, store_chunk)` of `sweep`; `client` is where the tasks
    run (`sweep_client`); `restart` as in `sweep`.

    A chunk counts as stored once every variable's part of it is written and its marker
    file, holding the checksums of what was written, exists (both written by the task):
    an interruption anywhere loses at most the chunks in flight, and a resume recomputes
    every chunk whose stored values no longer match their checksums (a deleted or damaged
    chunk file). One process writes a store at a time (`.NAME.lock`).
    """
    with exclusive_lock(path.with_name(f".{path.name}.lock"), str(path)):
        partial = path.with_name(f".{path.name}.partial")
        shape = tuple(len(v) for v in coords.values())
        block = store_chunks(shape, chunks[1])
        regions = list(_regions(shape, block))
        spec = json.dumps({"coords": {k: v.tolist() for k, v in coords.items()},
                           "attrs": _dataset_attributes(attrs), "chunks": chunks, "code": code_fingerprint()},
                          sort_keys=True)
        done = _resumable_chunks(path, partial, spec, coords, attrs, block, regions, restart)
        total = math.prod(shape)
        finished = sum(stop - start for (start, stop, _), d in zip(regions, done) if d)
        if on_chunk is not None:
            on_chunk(finished, total)
        # Absolute: a worker's working directory is not the client's.
        markers = (partial / _PROGRESS).absolute()
        tasks = [task(start, stop, str(partial.absolute()), region, str(markers / f"{k}.done"))
                 for k, ((start, stop, region), d) in enumerate(zip(regions, done)) if not d]
        for _ in _progress(_run(tasks, client), finished, total, on_chunk):
            pass
        if np.any(zarr.open_array(partial / "status", mode="r")[...] == STATUS_FILL):
            raise RuntimeError(f"{path}: points are missing from the finished store; --restart recomputes it")
        with warnings.catch_warnings():
            # xarray opens a store fastest from consolidated metadata; zarr warns that v3 has
            # no spec for it yet, and that the markers are no part of the hierarchy.
            warnings.filterwarnings("ignore", message="Consolidated metadata", category=UserWarning)
            warnings.filterwarnings("ignore", message="Object at", category=UserWarning)
            zarr.consolidate_metadata(partial)
        replace_path(partial, path, is_sweep_store)
        shutil.rmtree(path / _PROGRESS)


def _resumable_chunks(path: Path, partial: Path, spec: str, coords: dict, attrs: dict, block: tuple,
                      regions: list, restart: bool) -> np.ndarray:
    """Which chunks of `regions` the partial store `partial` of the sweep `spec` holds,
    verified, after creating it afresh where there is none (or with `restart`); a
    `ParameterError` if it cannot be resumed."""
    shape = tuple(len(v) for v in coords.values())
    markers = partial / _PROGRESS
    done = np.zeros(len(regions), dtype=bool)
    group, why = (None, None) if not os.path.lexists(partial) else _open_partial(partial, spec, shape, block)
    if why is not None and not restart:
        raise ParameterError(f"{path}: the partial store {partial.name} beside it cannot be resumed: {why}; "
                             "--restart (restart=True) discards it and starts afresh")
    if restart and os.path.lexists(partial):
        group = None
        shutil.rmtree(partial) if partial.is_dir() and not partial.is_symlink() else partial.unlink()
    if group is None:
        _create_store(partial, coords, attrs, block)
        markers.mkdir()
        write_text(markers / "spec.json", spec)  # last: the store is ready to resume
        return done
    lost = 0
    for k, (_, _, region) in enumerate(regions):
        marker = markers / f"{k}.done"
        if marker.is_file():
            try:
                done[k] = json.loads(marker.read_text()) == _stored_checksums(group, region)
            except ValueError:
                pass
            lost += not done[k]
    if lost:
        warnings.warn(f"{path}: {lost} stored chunk(s) of the partial store were missing or damaged; "
                      "recomputing them", stacklevel=4)
    return done
