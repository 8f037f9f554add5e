"""Whether a sweep's results fit, checked before it starts: in memory (every format but
a Zarr store, which streams to disk, is gathered in memory first) and on disk."""

from __future__ import annotations

import shutil
from pathlib import Path

from ..runtime._errors import ParameterError
from ._batch import OUTPUT_KEYS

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
