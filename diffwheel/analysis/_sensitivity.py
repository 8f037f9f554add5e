"""Autodiff sensitivities of the model's outputs to every input, in one Jacobian pass."""

from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np

from ..model._evaluate import OUTPUT_QUANTITIES, evaluate
from ..model._params import (
    NUMERIC_SOIL_KEYS,
    OPERATING_QUANTITIES,
    SOIL_QUANTITIES,
    WHEEL_QUANTITIES,
    Options,
    Soil,
    Wheel,
    from_model,
    soil_from_vector,
    soil_vector,
    to_model,
)
from ..model._registry import display_unit
from ..runtime._compile import jit

SENSITIVITY_OUTPUTS = ("chi", "psi", "eta_s", "drawbar_pull", "torque", "steering_moment", "sinkage")
# At a slip angle, also the lateral outputs.
LATERAL_OUTPUTS = ("lateral_force", "aligning_moment")
# The inputs, in the units users give them (φ, β in degrees): geometry, the operating
# point, and every numeric soil key; the optional point inputs (grousers, slip angle) only
# where the point has them. A soil key left out (n1) has its sensitivity at 0: how much
# the answer would move with it.
_INPUT_QUANTITIES = {**WHEEL_QUANTITIES, **OPERATING_QUANTITIES, **{k: SOIL_QUANTITIES[k] for k in NUMERIC_SOIL_KEYS}}
_POINT_KEYS = tuple(k for k in {**WHEEL_QUANTITIES, **OPERATING_QUANTITIES})
_OPTIONAL_POINT_KEYS = tuple(k for k in _POINT_KEYS if _INPUT_QUANTITIES[k].optional)
# Soil keys in a table only where the soil gives them (the registry's `if_given`).
_SOIL_KEYS_IF_GIVEN = tuple(k for k in NUMERIC_SOIL_KEYS if SOIL_QUANTITIES[k].if_given)
SENSITIVITY_INPUTS = tuple(k for k in _INPUT_QUANTITIES if k not in _OPTIONAL_POINT_KEYS + _SOIL_KEYS_IF_GIVEN)


def sensitivity_keys(wheel: Wheel, slip_angle=None, soil: Soil | None = None) -> tuple[tuple, tuple]:
    """`(inputs, outputs)` of a point's sensitivity table: SENSITIVITY_INPUTS with the
    grousers (a grousered wheel), the slip angle (when given) and the soil keys that only
    a soil giving them has (K_r) in registry order, and SENSITIVITY_OUTPUTS with
    LATERAL_OUTPUTS at a slip angle."""
    given = {"grouser_height": wheel.grousered, "grouser_count": wheel.grousered,
             "slip_angle_deg": slip_angle is not None,
             **{k: soil is not None and getattr(soil, SOIL_QUANTITIES[k].name) is not None
                for k in _SOIL_KEYS_IF_GIVEN}}
    inputs = tuple(k for k in _INPUT_QUANTITIES if k not in _OPTIONAL_POINT_KEYS + _SOIL_KEYS_IF_GIVEN or given[k])
    return inputs, SENSITIVITY_OUTPUTS + (LATERAL_OUTPUTS if slip_angle is not None else ())


def _outputs(x, soil: Soil, options: Options, keys: tuple):
    inputs, outputs = keys
    p = dict(zip(inputs, x))
    points = sum(k in p for k in _POINT_KEYS)
    wheel = Wheel(diameter=p["diameter"], width=p["width"], grouser_height=p.get("grouser_height"),
                  grouser_count=p.get("grouser_count"))
    slip_angle = to_model("slip_angle_deg", p["slip_angle_deg"], jnp) if "slip_angle_deg" in p else None
    perf = evaluate(wheel, soil_from_vector(x[points:], soil, inputs[points:]), p["load"], p["slip"],
                    to_model("yaw_deg", p["yaw_deg"], jnp), options, slip_angle=slip_angle)
    values = perf.outputs()
    return jnp.stack([values[k] for k in outputs]), perf.status


@functools.partial(jit, static_argnums=3, one_point=True)
def _jacobian(x, soil, options, keys):
    # Reverse mode: one output cotangent per output instead of one tangent per input.
    values, status = _outputs(x, soil, options, keys)
    return values, status, jax.jacrev(lambda x: _outputs(x, soil, options, keys)[0])(x)


def input_vector(wheel: Wheel, soil: Soil, load, slip, yaw, slip_angle=None) -> np.ndarray:
    """The inputs of a point's table (`sensitivity_keys`) as one float64 vector (φ and the
    angles in degrees)."""
    inputs, _ = sensitivity_keys(wheel, slip_angle, soil)
    height, count = wheel.grousers if wheel.grousered else (None, None)
    given = {"diameter": wheel.diameter, "width": wheel.width, "grouser_height": height, "grouser_count": count,
             "load": load, "slip": slip, "yaw_deg": from_model("yaw_deg", float(yaw), math),
             "slip_angle_deg": None if slip_angle is None else from_model("slip_angle_deg", float(slip_angle), math)}
    point = [float(given[k]) for k in _POINT_KEYS if k in inputs]
    return np.concatenate([point, soil_vector(soil, tuple(k for k in inputs if k in SOIL_QUANTITIES))])


def sensitivity(wheel: Wheel, soil: Soil, load, slip, yaw, options: Options = Options(), *,
                slip_angle=None) -> dict:
    """Gradients and elasticities of the main outputs with respect to every input.

    One reverse-mode pass gives the Jacobian of SENSITIVITY_OUTPUTS (χ, Ψ, η_s, P_D, T,
    M, h; and F_y, M_z at a slip angle) with respect to SENSITIVITY_INPUTS (D, B, W, i, β,
    and every soil parameter; and h_g, N_g of a grousered wheel, β_s when given); the
    entry angle is differentiated by the implicit-function theorem.

    The elasticity is e = (x/|y|)·∂y/∂x: the log-derivative ∂ln y/∂ln x where y > 0, and
    with the sign of ∂y/∂x kept where y <= 0 (P_D and Ψ can be negative). It is the
    relative change of y per relative change of x (NaN where y = 0, as F_y and M_z are
    at β_s = 0).

    **Arguments:**

    - `wheel`, `soil`, `load` (N), `slip`, `yaw` (rad), `options`: the operating point.
    - `slip_angle`: β_s, rad (None: the straight wheel, without the lateral outputs).

    **Returns:** `{output: {input: {"gradient": ∂y/∂x, "elasticity": e}}}`; gradients with
    respect to φ and the angles are per degree (inputs `phi_deg`, `yaw_deg`,
    `slip_angle_deg`), all others in SI. Raises `ParameterError` if the load sinks the
    wheel past its axle.
    """

    evaluate(wheel, soil, float(load), float(slip), float(yaw), options,
             slip_angle=None if slip_angle is None else float(slip_angle))  # checks, with a clear error
    keys = sensitivity_keys(wheel, slip_angle, soil)
    x = input_vector(wheel, soil, load, slip, yaw, slip_angle)
    values, _, jac = (np.asarray(a) for a in _jacobian(x, soil, options, keys))
    out = {}
    for i, name in enumerate(keys[1]):
        scale = abs(values[i])
        out[name] = {inp: {"gradient": float(jac[i, j]),
                           "elasticity": float(x[j] / scale * jac[i, j]) if scale > 0 else float("nan")}
                     for j, inp in enumerate(keys[0])}
    return out


def ranked_inputs(table: dict, output: str) -> list[tuple[str, float]]:
    """Inputs ordered by the magnitude of their elasticity on `output`."""
    pairs = [(k, v["elasticity"]) for k, v in table[output].items()]
    return sorted(pairs, key=lambda kv: -abs(kv[1]))


def sensitivity_report(table: dict, out, heading: str, extra: str = "") -> None:
    """Write REPORT.md (inputs ranked by influence on each output) and tornado.png to `out`."""
    from pathlib import Path

    from ..runtime._io import save_figure, write_text

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    lines = ["# Sensitivity report", "", heading, "",
             "Elasticity e = (x/|y|)·∂y/∂x: the % change of the output per % change of the input "
             "(the sign is the sign of ∂y/∂x, also where the output is negative). Gradients are per unit "
             "of the input (φ and β per degree).", ""]
    for output in table:
        lines += [f"## {output} ({display_unit(OUTPUT_QUANTITIES[output].unit)})", "", "| rank | input | elasticity | gradient |",
                  "|---|---|---|---|"]
        for rank, (name, e) in enumerate(ranked_inputs(table, output), 1):
            g = table[output][name]["gradient"]
            lines.append(f"| {rank} | {name} ({display_unit(_INPUT_QUANTITIES[name].unit)}) | {e:+.4g} | {g:+.4g} |")
        lines.append("")
    lines += ["![tornado](tornado.png)", "", extra]
    write_text(out / "REPORT.md", "\n".join(lines) + "\n")
    save_figure(tornado_figure(table), out / "tornado.png", dpi=110)


def tornado_figure(table: dict):
    """Tornado plots of the elasticities, one panel per output, inputs sorted by size."""
    from ..runtime._io import pyplot

    plt = pyplot()
    rows = -(-len(table) // 4)
    fig, axes = plt.subplots(rows, 4, figsize=(16, 4 * rows))
    for ax, output in zip(axes.ravel(), table):
        ranked = ranked_inputs(table, output)[::-1]
        names = [k for k, _ in ranked]
        values = [v for _, v in ranked]
        ax.barh(names, values, color=["tab:red" if v < 0 else "tab:blue" for v in values])
        ax.axvline(0, color="k", lw=0.6)
        ax.set_title(f"{output} ({display_unit(OUTPUT_QUANTITIES[output].unit)})")
        ax.set_xlabel("elasticity (x/|y|)·∂y/∂x")
        ax.tick_params(axis="y", labelsize=8)
    for ax in axes.ravel()[len(table):]:
        ax.axis("off")
    fig.suptitle("Sensitivities: % change of each output per % change of each input")
    fig.tight_layout()
    return fig
