"""A sweep's results as an `xarray.Dataset`: the coordinates and their units, the
attributes of the outputs and the status, and the inputs a sweep does not vary."""

from __future__ import annotations

import equinox as eqx
import numpy as np
import xarray as xr

from .._version import __version__
from ..model._contact import Status
from ..model._params import POINT_QUANTITIES, SETTABLE_QUANTITIES, SOIL_QUANTITIES, Options, Soil, given
from ._batch import OUTPUT_UNITS
from ._grid import GRID_KEYS

INPUT_UNITS = {k: "rad" if q.degrees else q.unit for k, q in POINT_QUANTITIES.items()} | {
    k: SETTABLE_QUANTITIES[k].unit for k in GRID_KEYS}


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
