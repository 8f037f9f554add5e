"""A sweep's grid: its axes as the user would type them (values rounded to 15 significant
digits, the largest axis a sweep takes, checked before an axis is built), its coordinates
checked against the registry, and the model inputs of any range of its points.

No xarray, zarr or Dask: the command line parses its grids with it before those load.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..model._params import (
    NUMERIC_KEYS,
    POINT_QUANTITIES,
    SETTABLE_QUANTITIES,
    ParameterError,
    Soil,
    check_number,
    check_value,
)
from ._batch import OPERATING_INPUTS

# Values of one axis: a million already makes a sweep of 10^6 points per value of every
# other axis; a larger LO:HI:N is a typo (and would cost its memory before any check).
MAX_AXIS = 1_000_000
# Numeric `--set` keys: the soil and option parameters a sweep can vary point by point
# (the others, such as the laws, change the compiled model: one value a sweep).
GRID_KEYS = NUMERIC_KEYS
# Keys given in degrees, and the model input (rad) each one sets.
_DEGREES = {k: q.name for k, q in SETTABLE_QUANTITIES.items() if q.degrees}


def grid_values(values) -> np.ndarray:
    """`values` (float64) rounded to 15 significant digits, so that those a user types are
    exact: `np.linspace(0.2, 0.4, 11)` holds 0.30000000000000004, and the rounded axis 0.3,
    which `ds.sel(diameter=0.3)` finds. The change is below 1e-15 relative, and rounding
    twice changes nothing, so the command line and Python give one grid."""
    values = np.asarray(values, dtype=np.float64)
    flat = [float(f"{v:.15g}") for v in values.ravel().tolist()]
    return np.array(flat, dtype=np.float64).reshape(values.shape)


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


@dataclasses.dataclass(frozen=True)
class _Grid:
    """`inputs(start, stop)` of `evaluate_range` over the grid of `coords` (points in C
    order); picklable, so that a worker process builds its own inputs."""

    coords: dict

    def __call__(self, start: int, stop: int) -> dict:
        index = np.unravel_index(np.arange(start, stop), tuple(len(v) for v in self.coords.values()))
        return {_DEGREES.get(k, k): SETTABLE_QUANTITIES[k].to_model(v[i]) if k in _DEGREES else v[i]
                for (k, v), i in zip(self.coords.items(), index)}
