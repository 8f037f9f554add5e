"""The model as a fit sees it: the measured outputs at every row of a test series for a
vector of fitted keys (traced by the solve), and the fitted curves with their Jacobian."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from ..model._params import OPERATING_QUANTITIES, WHEEL_QUANTITIES, Options, Soil, Wheel, soil_from_vector
from ..model._rolling import rolling_performance
from ..runtime._compile import jit
from ._data import MEASURED_OUTPUTS


def _predict(x, base: Soil, options: Options, rows: dict, keys):
    """The measured outputs at every row, `(rows, outputs)`, and their status `(rows,)`.
    `rows`: the input columns (`_model_rows`), in model units."""
    soil = soil_from_vector(x, base, keys)

    def one(point):
        wheel = Wheel(diameter=point["diameter"], width=point["width"], grouser_height=point.get("grouser_height"),
                      grouser_count=point.get("grouser_count"))
        r = rolling_performance(wheel, soil, point["load"], point["slip"], options,
                                slip_angle=point.get("slip_angle"), throw=False)
        return jnp.stack([getattr(r, k) for k in MEASURED_OUTPUTS]), r.status

    return jax.vmap(one)(rows)


def _model_rows(inputs: dict, length: int | None = None) -> dict:
    """`{model name: array}` of a table's input columns, in model units (the slip angle in
    rad), padded to `length` rows by repeating the first."""
    quantities = {**WHEEL_QUANTITIES, **OPERATING_QUANTITIES}
    return {quantities[k].name: jnp.asarray(_padded(np.asarray(quantities[k].to_model(v)), length or len(v), None))
            for k, v in inputs.items()}


def _padded(array: np.ndarray, rows: int, fill) -> np.ndarray:
    pad = rows - len(array)
    if pad == 0:
        return array
    filler = np.repeat(array[:1], pad, axis=0) if fill is None else np.full((pad,) + array.shape[1:], fill)
    return np.concatenate([array, filler])


@jit(static_argnames=("keys",))
def _curves(x, base, options, rows, keys):
    """Predictions and their Jacobian ∂f/∂x at the points of the fitted curves."""
    f = lambda y: _predict(y, base, options, rows, keys)[0]  # noqa: E731
    return f(x), jax.jacfwd(f)(x)
