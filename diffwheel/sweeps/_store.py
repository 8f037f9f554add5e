"""Resumable Zarr stores of a sweep: the chunk shape, the empty store, the checksums of
its chunks, and the filling of the chunks a partial store (`.NAME.partial`, one writer at
a time under `.NAME.lock`) lacks, after which it moves onto its name."""

from __future__ import annotations

import json
import math
import os
import shutil
import warnings
import zlib
from pathlib import Path

import numpy as np
import xarray as xr
import zarr
from zarr.codecs import BloscCodec

from ..runtime._errors import ParameterError
from ..runtime._host import code_fingerprint
from ..runtime._io import exclusive_lock, replace_path, write_text
from ._batch import OUTPUT_KEYS
from ._cluster import _progress, _run
from ._dataset import _coordinates, _dataset_attributes, _variable_attributes

STORE_CHUNK = 1 << 17         # points per chunk of a Zarr store (1 MiB a variable)
STATUS_FILL = -1               # status of a point a partial store has not computed yet
# Byte-shuffled LZ4 (Blosc): on the float64 outputs of a sweep it compresses better than
# zarr's default zstd and writes faster; the workers write their own store chunks, so
# that time is taken from the evaluation.
_STORE_CODEC = BloscCodec(cname="lz4", clevel=5, shuffle="shuffle")
_PROGRESS = ".diffwheel-progress"  # completed-chunk markers inside a partial store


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
