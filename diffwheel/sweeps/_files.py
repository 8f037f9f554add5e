"""A sweep's files: NetCDF, CSV with its JSON sidecar, and the check of an output path
before any work (a `.zarr` store is written by `_store`)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import xarray as xr

from ..runtime._io import atomic_path, check_output, write_text
from ._batch import OUTPUT_KEYS
from ._store import is_sweep_store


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
