"""Shared test machinery: random points in the stated ranges, the model as one flat
vector function (compiled once per set of static options and shared by every test),
and the SciPy reference mapped to the same vector.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import reference as ref

import diffwheel as dw

# Flat inputs of the model (angles in rad) and outputs, in a fixed order.
INPUTS = ("diameter", "width", "load", "slip", "yaw", "n", "kc", "kphi", "c", "phi", "K",
          "c1", "c2", "gamma", "K_lateral", "n1", "kc_prime", "kphi_prime")
SOIL_INPUTS = INPUTS[5:]
OUTPUTS = ("theta_f", "theta_m", "sinkage", "drawbar_pull", "bulldozing_resistance", "torque",
           "shear", "longitudinal", "lateral_bulldozing", "lateral_friction", "steering_moment",
           "psi", "eta_s", "chi")
ROLLING_OUTPUTS = OUTPUTS[:6]

# The ranges of the accuracy requirements (issue 2, plus β for issue 3).
RANGES = dict(diameter=(0.15, 0.5), width=(0.05, 0.3), load=(10.0, 150.0), slip=(0.02, 0.7),
              yaw=(np.deg2rad(5), np.deg2rad(40)), n=(0.8, 1.3), K=(0.003, 0.03),
              phi=(np.deg2rad(20), np.deg2rad(40)), c=(0.0, 1000.0))
TABLE1 = dict(n=1.125, kc=779.13, kphi=1.38e6, c=179.71, phi=np.deg2rad(32.05), K=0.01,
              c1=0.43, c2=0.32, gamma=15696.0, K_lateral=0.01, yaw=np.deg2rad(25.0),
              n1=0.0, kc_prime=0.0, kphi_prime=0.0)


def random_points(seed: int, count: int, pressure: str = "bekker", **ranges) -> np.ndarray:
    """`count` points (rows in INPUTS order) uniform over RANGES and `ranges` (more
    inputs, e.g. a law's soil keys, as (lo, hi)), Table 1 elsewhere, keeping only loads
    the wheel carries under the `pressure` law (the reference decides)."""
    rng = np.random.default_rng(seed)
    rows = []
    while len(rows) < count:
        p = dict(TABLE1)
        p.update({k: rng.uniform(*v) for k, v in RANGES.items()})
        p["K_lateral"] = rng.uniform(0.003, 0.03)
        p.update({k: rng.uniform(*v) for k, v in ranges.items()})
        row = np.array([p[k] for k in INPUTS])
        try:
            ref.entry_angle(*row[:2], row[2], row[3], reference_soil(row), pressure=pressure)
        except ValueError:
            continue
        rows.append(row)
    return np.array(rows)


def reference_soil(row) -> dict:
    p = dict(zip(INPUTS, row))
    return {k: float(p[k]) for k in SOIL_INPUTS}


def reference_outputs(row, pressure="bekker", bulldozing=True) -> np.ndarray:
    """The reference's outputs at one point, in OUTPUTS order."""
    D, B, W, i, yaw = (float(v) for v in row[:5])
    soil = reference_soil(row)
    roll = ref.rolling(D, B, W, i, soil, pressure=pressure, bulldozing=bulldozing)
    steer = ref.steering(D, B, W, i, yaw, soil, pressure=pressure)
    idx = ref.indices(D, B, W, i, yaw, soil, pressure=pressure, bulldozing=bulldozing)
    values = {**roll, **steer, "steering_moment": steer["total"], **idx}
    return np.array([values[k] for k in OUTPUTS])


def model_vector(x, options: dw.Options, throw: bool = False):
    """The model at one point as a vector function of INPUTS: (OUTPUTS vector, status).
    `throw=True` at concrete inputs runs `dw.evaluate`'s compiled one-point program."""
    p = dict(zip(INPUTS, x))
    soil = dw.Soil(**{k: p[k] for k in SOIL_INPUTS})
    out = dw.evaluate(dw.Wheel(p["diameter"], p["width"]), soil, p["load"], p["slip"], p["yaw"], options, throw=throw)
    values = {**out.as_dict(), **out.as_dict()["steering_moment_parts"]}
    return jnp.stack([values[k] for k in OUTPUTS]), out.status


@jax.jit
def model_batch(x, options):
    """Vectorised `model_vector` over rows of x."""
    return jax.vmap(lambda row: model_vector(row, options))(x)


@jax.jit
def model_jacobian_batch(x, options):
    """d OUTPUTS / d INPUTS at each row of x, forward mode: shape (rows, outputs, inputs)."""
    return jax.vmap(jax.jacfwd(lambda row: model_vector(row, options)[0]))(x)


def options(pressure="bekker", bulldozing=True, **kw) -> dw.Options:
    return dw.Options(pressure=pressure, bulldozing=bulldozing, **kw)


def output_scale(row) -> np.ndarray:
    """Natural magnitude of each output at a point, for absolute tolerances where an
    output can cross zero (drawbar pull, Ψ, χ): W for forces, W·D for moments."""
    D, W = row[0], row[2]
    scale = {"theta_f": 1.0, "theta_m": 1.0, "sinkage": D, "drawbar_pull": W, "bulldozing_resistance": W,
             "torque": W * D, "shear": W * D, "longitudinal": W * D, "lateral_bulldozing": W * D,
             "lateral_friction": W * D, "steering_moment": W * D, "psi": 1.0, "eta_s": 1.0, "chi": 1.0}
    return np.array([scale[k] for k in OUTPUTS])


def input_scale(row) -> np.ndarray:
    """Natural magnitude of each input (|x|, or a typical size where x may be zero)."""
    typical = dict(c=100.0, slip=1.0, yaw=1.0, phi=1.0, n1=1.0, kc_prime=10.0, kphi_prime=100.0)
    return np.array([max(abs(v), typical.get(k, 0.0)) for k, v in zip(INPUTS, row)])


def central_differences(row, pressure="bekker", bulldozing=True, which=None, step=1e-5) -> np.ndarray:
    """d OUTPUTS / d INPUTS of the reference by central differences, step = step·input_scale."""
    which = range(len(INPUTS)) if which is None else which
    h = step * input_scale(row)
    jac = np.full((len(OUTPUTS), len(INPUTS)), np.nan)
    for j in which:
        up, down = row.copy(), row.copy()
        up[j] += h[j]
        down[j] -= h[j]
        jac[:, j] = (reference_outputs(up, pressure, bulldozing) - reference_outputs(down, pressure, bulldozing)) / (2 * h[j])
    return jac
