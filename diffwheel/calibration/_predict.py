"""A calibrated model against measured tests it may not have been fitted to: the model at
every row of a test series, and the error of each measured output as published
comparisons of terramechanics models report it.

The rows are one batch (`evaluate` vmapped over them, one compiled program for every
series of up to the same power-of-two number of rows), so that each row's numbers are
`evaluate`'s at that row. A row whose operating state lies outside the states the model
can pose (a slip or slip angle outside the registry's ranges) is left out and counted
(`TestData.skipped`); a row the model cannot solve (the wheel sinks past its axle) is
counted with its status.

The errors of an output over the rows where it was measured and the model solved:
RMS, mean error (bias, predicted − measured), mean |error|, and mean |error| over each
row's own scale: the load W for a force, the radius r for a sinkage, W·r for a moment
(`NORMALISERS`), the dimensionless error that comparisons across wheels and loads quote.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..model._evaluate import DEFAULT_YAW_DEG, OUTPUT_QUANTITIES, evaluate
from ..model._params import (
    OPERATING_QUANTITIES,
    OPTION_QUANTITIES,
    SOIL_QUANTITIES,
    WHEEL_QUANTITIES,
    Options,
    ParameterError,
    Soil,
    Wheel,
    given,
    to_model,
)
from ..model._registry import display_unit
from ..model._settings import build_inputs
from ..model._sources import describe_inputs, resolve_inputs
from ..runtime._compile import jit
from ._data import MEASURED_OUTPUTS, TestData, load_data, skip_reasons

# Each measured output's scale by its unit: what its error is divided by, row by row.
NORMALISERS = {"N": "load", "m": "radius", "N m": "load × radius"}
# Rows whose slip angles lie within this of each other (sorted, gap by gap) are one nominal
# slip angle of the series: a rig's measured yaw scatters by tenths of a degree about the
# angle it was set to, and series step by 5° or more.
_GROUP_GAP_DEG = 2.0
FIGURE = "predict.png"
_FEWEST_ROWS = 8   # rows padded to a power of two from this: series of similar size share one program


def _scale(output: str, load: np.ndarray, radius: np.ndarray) -> np.ndarray:
    how = NORMALISERS[OUTPUT_QUANTITIES[output].unit]
    return {"load": load, "radius": radius, "load × radius": load * radius}[how]


def _errors(predicted, measured, scale) -> dict:
    """The error measures of one output over the rows given (1-D arrays, all finite)."""
    e = predicted - measured
    if e.size == 0:
        return {"rows": 0, "rms": None, "mean_error": None, "mean_abs": None, "mean_abs_normalised": None,
                "max_abs": None}
    return {"rows": int(e.size), "rms": float(np.sqrt(np.mean(e**2))), "mean_error": float(np.mean(e)),
            "mean_abs": float(np.mean(np.abs(e))), "mean_abs_normalised": float(np.mean(np.abs(e) / scale)),
            "max_abs": float(np.max(np.abs(e)))}


def slip_angle_groups(data: TestData) -> list:
    """`[(label in degrees or None, row indices)]`: the rows by nominal slip angle (values
    within `_GROUP_GAP_DEG` of their neighbours together, labelled by their median to
    0.1°), in increasing order; one group labelled None for a series without slip angles."""
    if "slip_angle_deg" not in data.inputs:
        return [(None, np.arange(data.rows))]
    beta = data.inputs["slip_angle_deg"]
    order = np.argsort(beta, kind="stable")
    cuts = np.flatnonzero(np.diff(beta[order]) > _GROUP_GAP_DEG) + 1
    groups = []
    for rows in np.split(order, cuts):
        label = round(float(np.median(beta[rows])), 1) + 0.0  # + 0.0: no "-0"
        groups.append((label, np.sort(rows)))
    return groups


def _group_name(label) -> str:
    return "straight" if label is None else f"β_s {label:g}°"


# How a wheel turns, by the sign of its slip: driven (i >= 0, it turns at least as fast as
# it travels) or skidding (i < 0, braked or locked); the two are compared apart because the
# model's laws for them differ (docs/model.md, "Skid").
WHEEL_STATES = (("driven", "i ≥ 0", lambda slip: slip >= 0.0), ("skidding", "i < 0", lambda slip: slip < 0.0))


def _parts(data: TestData, rows) -> list:
    """`[(state, rows)]`: `rows` split by `WHEEL_STATES` where they hold both; [] otherwise."""
    slip = data.inputs["slip"][rows]
    parts = [(name, rows[test(slip)]) for name, _, test in WHEEL_STATES]
    return parts if all(part.size for _, part in parts) else []


def _breakdown(angles: bool, split: bool) -> str:
    """How the errors are broken down: by slip angle, and/or driven and skidding apart."""
    return " and ".join((["by slip angle"] if angles else []) + (["by driven and skidding rows"] if split else []))


_SLIP_SIGNS = {name: sign for name, sign, _ in WHEEL_STATES}


def _part_name(state: str) -> str:
    return f"{state} ({_SLIP_SIGNS[state]})"


def _resolve(soil, settings: dict | None):
    """(soil, options, inputs with sources) from a preset name, a soil TOML file, a `Soil`
    or a `FitResult` (its soil and options), with `settings` (`--set` keys) over them."""
    settings = dict(settings or {})
    if isinstance(soil, str):
        return resolve_inputs(soil, settings)
    if isinstance(soil, Soil):
        base, options, inputs, source = soil, Options(), None, "Soil"
    elif hasattr(soil, "soil") and hasattr(soil, "options") and isinstance(soil.soil, Soil):
        base, options, inputs, source = soil.soil, soil.options, dict(soil.inputs), "FitResult"
    else:
        raise ParameterError(f"soil must be a preset name, a soil file, a Soil or a FitResult, got {type(soil).__name__}")
    fields = {f.name: getattr(options, f.name) for f in dataclasses.fields(options)}
    built_soil, built_options = build_inputs(settings, base, **fields)
    if inputs is None:
        inputs = {}
        for k, q in SOIL_QUANTITIES.items():
            inputs[k] = {"value": float(q.from_model(np.asarray(given(getattr(base, q.name))))), "source": source}
        for k, q in OPTION_QUANTITIES.items():
            v = getattr(options, q.name)
            value = v.name if isinstance(v, eqx.Module) else float(q.from_model(np.asarray(v))) if q.kind is float else v
            inputs[k] = {"value": value, "source": source}
    inputs.update({k: {"value": v, "source": "--set"} for k, v in settings.items()})
    return built_soil, built_options, inputs


def _point_values(data: TestData) -> dict:
    """`{model name: (rows,) array}` of the series' inputs in model units, and the yaw
    `evaluate` takes by default (the steering moment is not compared)."""
    quantities = {**WHEEL_QUANTITIES, **OPERATING_QUANTITIES}
    values = {quantities[k].name: np.asarray(quantities[k].to_model(v), dtype=float) for k, v in data.inputs.items()}
    values["yaw"] = np.full(data.rows, to_model("yaw_deg", DEFAULT_YAW_DEG, math))
    return values


def _errors_over(data: TestData, predicted, status, rows) -> dict:
    """`{output: errors}` over `rows` (indices) for every output measured in the series."""
    load, radius = data.inputs["load"], 0.5 * data.inputs["diameter"]
    result = {}
    for j, k in enumerate(MEASURED_OUTPUTS):
        if not data.measured[:, j].any():
            continue
        use = rows[data.measured[rows, j] & (status[rows] == 0)]
        result[k] = _errors(predicted[use, j], data.values[use, j], _scale(k, load[use], radius[use]))
    return result


@jit
def _rows(values: dict, soil: Soil, options: Options) -> dict:
    """Every output of `evaluate` and its status at each row of `values` (vmapped; the
    optional inputs a series leaves out are left out of the program)."""
    def one(v):
        wheel = Wheel(**{q.name: v.get(q.name) for q in WHEEL_QUANTITIES.values()})
        perf = evaluate(wheel, soil, v["load"], v["slip"], v["yaw"], options, slip_angle=v.get("slip_angle"),
                        throw=False)
        return {**perf.outputs(), "status": perf.status}

    return jax.vmap(one)(values)


def evaluate_rows(data: TestData, soil: Soil, options: Options) -> dict:
    """`{output: (rows,)}` every output of `evaluate` at each row of `data` (NaN where the
    status is not 0) and `status`, in one compiled call."""
    values = _point_values(data)
    size = max(_FEWEST_ROWS, 1 << max(0, data.rows - 1).bit_length())
    padded = {k: jnp.asarray(np.concatenate([v, np.full(size - data.rows, v[0])])) for k, v in values.items()}
    out = {k: np.asarray(v)[: data.rows] for k, v in _rows(padded, soil, options).items()}
    bad = out["status"] != 0
    return {k: v if k == "status" else np.where(bad, np.nan, v) for k, v in out.items()}


@dataclasses.dataclass(frozen=True)
class Prediction:
    """The model at every row of a test series, against the measurements.

    **Fields:**

    - `data`: the series (`TestData`; its `skipped` rows are outside the model's ranges).
    - `predicted`: `(rows, len(MEASURED_OUTPUTS))` the model's outputs, NaN where the
      model has no answer (`status` not 0).
    - `outputs`: `{output: (rows,)}` every output of `evaluate` at each row (the yaw at
      its default), NaN where the status is not 0; `status`: `(rows,)` (`Status`).
    - `errors`: `{output: {rows, rms, mean_error, mean_abs, mean_abs_normalised,
      max_abs}}` over every row where the output was measured and the model solved;
      `groups`: `[{"slip_angle_deg": label or None, "rows": n, "errors": {...}, "parts": [...]}]`
      the same by nominal slip angle (`slip_angle_groups`), and in `parts`, where a slip
      angle has both, its driven (i ≥ 0) and skidding (i < 0) rows apart:
      `[{"wheel": "driven" or "skidding", "rows": n, "errors": {...}}]`.
    - `soil`, `options`, `inputs`: the model's inputs, every value with its source.
    """

    data: TestData
    predicted: np.ndarray
    outputs: dict
    status: np.ndarray
    errors: dict
    groups: list
    soil: Soil
    options: Options
    inputs: dict

    def errors_over(self, rows) -> dict:
        """`{output: errors}` (as `errors`) over the rows given by a boolean mask or
        indices, e.g. the skidding ones, `data.inputs["slip"] < 0`."""
        rows = np.asarray(rows)
        rows = np.flatnonzero(rows) if rows.dtype == bool else rows.astype(int)
        return _errors_over(self.data, self.predicted, self.status, rows)

    @property
    def compared(self) -> tuple:
        """The outputs measured in at least one row the model solved."""
        return tuple(self.errors)

    @property
    def unsolved(self) -> int:
        return int(np.sum(self.status != 0))

    def summary(self) -> str:
        """What was compared, in one sentence: rows predicted, skipped and unsolved."""
        skipped = len(self.data.skipped)
        total = self.data.rows_read or self.data.rows + skipped
        parts = [f"predicted {self.data.rows - self.unsolved} of the {total} rows of {self.data.source}"]
        if skipped:
            parts.append(f"{skipped} skipped, outside the model's ranges")
        if total - skipped > self.data.rows:
            parts.append(f"{total - skipped - self.data.rows} not selected")
        if self.unsolved:
            parts.append(f"{self.unsolved} without a solution (the wheel sinks past its axle or the solve fails)")
        return "; ".join(parts)

    def as_json(self) -> dict:
        """`diffwheel predict --json`: `summary`, `errors`, `groups`, `rows` (each row's
        line, inputs, measured and predicted outputs, status), `skipped`, `inputs`."""
        def number(v):
            return float(v) if np.isfinite(v) else None

        rows = []
        for r in range(self.data.rows):
            rows.append({"line": int(self.data.lines[r]),
                         "inputs": {k: float(v[r]) for k, v in self.data.inputs.items()},
                         "measured": {k: number(self.data.values[r, j]) for j, k in enumerate(MEASURED_OUTPUTS)
                                      if self.data.measured[r, j]},
                         "predicted": {k: number(self.predicted[r, j]) for j, k in enumerate(MEASURED_OUTPUTS)},
                         "status": int(self.status[r])})
        return {"summary": self.summary(), "data": self.data.source,
                "rows_read": self.data.rows_read or self.data.rows + len(self.data.skipped),
                "rows_predicted": self.data.rows - self.unsolved,
                "rows_skipped": len(self.data.skipped), "rows_unsolved": self.unsolved,
                "normalised_by": {k: NORMALISERS[OUTPUT_QUANTITIES[k].unit] for k in self.errors},
                "errors": self.errors, "groups": self.groups, "rows": rows,
                "skipped": [{"line": s.line, "row": s.row, "outside": s.columns} for s in self.data.skipped],
                "inputs": self.inputs}

    def table(self) -> str:
        """The errors as text: one line per output, then one per slip angle."""
        if not self.errors:
            return "no measured output at a row the model solved: nothing to compare"
        lines = []
        width = max(len(k) for k in self.errors)
        for k, e in self.errors.items():
            unit = display_unit(OUTPUT_QUANTITIES[k].unit)
            lines.append(f"{k:<{width}}  {e['rows']:>3} rows  RMS {e['rms']:<9.4g} {unit:<4} mean |error| "
                         f"{e['mean_abs']:<9.4g} {unit:<4} = {e['mean_abs_normalised']:7.2%} of the "
                         f"{NORMALISERS[OUTPUT_QUANTITIES[k].unit]}  (bias {e['mean_error']:+.3g} {unit})")
        def shown(errors):
            return ", ".join(f"{k} {e['mean_abs_normalised']:.2%}" for k, e in errors.items() if e["rows"]) or "no row solved"

        split = any(g["parts"] for g in self.groups)
        if len(self.groups) > 1 or split:
            lines.append(f"mean |error| / scale {_breakdown(len(self.groups) > 1, split)}:")
            for g in self.groups:
                lines.append(f"  {_group_name(g['slip_angle_deg'])} ({g['rows']} rows): {shown(g['errors'])}")
                lines += [f"    {_part_name(p['wheel'])} ({p['rows']} rows): {shown(p['errors'])}" for p in g["parts"]]
        return "\n".join(lines)

    def report(self, figure: str | None = FIGURE) -> str:
        """REPORT.md: what was compared, the errors overall and by slip angle, the inputs."""
        out = ["# Predictions against measured tests", "",
               f"The model at every row of {self.data.source}, against what was measured: {self.summary()}."]
        if self.data.skipped:
            out += ["", f"Rows skipped, whose operating state the model cannot pose: {skip_reasons(self.data.skipped)}."]
        if self.data.ignored:
            out += ["", f"Columns not used: {', '.join(self.data.ignored)}."]
        head = ["| output | rows | RMS | mean error (bias) | mean abs. error | mean abs. error / scale |",
                "|---|---|---|---|---|---|"]

        def row(k, e, name=None):
            unit = display_unit(OUTPUT_QUANTITIES[k].unit)
            if not e["rows"]:
                return f"| {name or k} | 0 | – | – | – | – |"
            return (f"| {name or k} | {e['rows']} | {e['rms']:.4g} {unit} | {e['mean_error']:+.4g} {unit} | "
                    f"{e['mean_abs']:.4g} {unit} | {e['mean_abs_normalised']:.2%} of the "
                    f"{NORMALISERS[OUTPUT_QUANTITIES[k].unit]} |")

        out += ["", "## Errors", "", "Error = predicted − measured, over the rows where the output was measured and "
                "the model solved; the last column divides each row's |error| by that row's load (a force), "
                "radius (a sinkage) or load × radius (a moment).", "", *head]
        out += [row(k, e) for k, e in self.errors.items()]
        split = any(g["parts"] for g in self.groups)
        if len(self.groups) > 1 or split:
            out += ["", f"## {_breakdown(len(self.groups) > 1, split).capitalize()}", ""]
            if split:
                out += ["Each group's rows, then, where it has both, its driven (i ≥ 0) and skidding (i < 0) rows "
                        "apart: the model's laws for the two differ (docs/model.md, \"Skid\").", ""]
            out += head
            for g in self.groups:
                name = _group_name(g["slip_angle_deg"])
                out += [row(k, e, f"{k}, {name}") for k, e in g["errors"].items()]
                for p in g["parts"]:
                    out += [row(k, e, f"{k}, {name}, {_part_name(p['wheel'])}") for k, e in p["errors"].items()]
        out += ["", "## Inputs", "", f"Soil and options, by source: {describe_inputs(self.inputs)}."]
        if figure:
            out += ["", f"![measured against predicted]({figure})", "",
                    "Top: each output against the slip, one colour per slip angle; dots: measured, open squares: "
                    "the model at the same rows. Bottom: predicted against measured (the line: equal)."]
        return "\n".join(out) + "\n"

    def figure(self):
        """Measured against predicted, per slip angle: each output against the slip (top)
        and predicted against measured (bottom)."""
        from ..runtime._io import pyplot

        plt = pyplot()
        outputs = list(self.errors) or [k for k in MEASURED_OUTPUTS if self.data.measured[:, MEASURED_OUTPUTS.index(k)].any()]
        fig, axes = plt.subplots(2, len(outputs), figsize=(4.2 * len(outputs), 7.0), squeeze=False)
        colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
        slip = self.data.inputs["slip"]
        for a, key in enumerate(outputs):
            j = MEASURED_OUTPUTS.index(key)
            q = OUTPUT_QUANTITIES[key]
            top, parity = axes[0, a], axes[1, a]
            for g_index, (label, rows) in enumerate(slip_angle_groups(self.data)):
                colour = colours[g_index % len(colours)]
                rows = rows[np.argsort(slip[rows], kind="stable")]
                measured = rows[self.data.measured[rows, j]]
                top.plot(slip[measured], self.data.values[measured, j], "o", ms=4, color=colour,
                         label=f"{_group_name(label)}" if a == 0 else None)
                top.plot(slip[rows], self.predicted[rows, j], "s", ms=4.5, mfc="none", mew=1.0, color=colour)
                parity.plot(self.data.values[measured, j], self.predicted[measured, j], "o", ms=4, color=colour)
            top.set_xlabel("slip i")
            top.set_ylabel(f"{key} ({display_unit(q.unit)})")
            top.grid(alpha=0.3)
            finite = self.data.values[:, j][self.data.measured[:, j]]
            both = np.concatenate([finite, self.predicted[:, j][np.isfinite(self.predicted[:, j])]])
            if both.size:
                lo, hi = float(both.min()), float(both.max())
                pad = 0.05 * (hi - lo or 1.0)
                parity.plot([lo - pad, hi + pad], [lo - pad, hi + pad], color="0.4", lw=0.8)
            parity.set_xlabel(f"measured {key} ({display_unit(q.unit)})")
            parity.set_ylabel(f"predicted {key}")
            parity.grid(alpha=0.3)
            if key in self.errors and self.errors[key]["rows"]:
                e = self.errors[key]
                parity.set_title(f"mean |error| {e['mean_abs_normalised']:.1%} of the "
                                 f"{NORMALISERS[q.unit]}", fontsize=9)
        handles, labels = axes[0, 0].get_legend_handles_labels()
        for marker, face, label in (("o", "0.3", "measured"), ("s", "none", "predicted")):
            handles.append(plt.Line2D([], [], ls="none", marker=marker, mfc=face, mec="0.3", color="0.3"))
            labels.append(label)
        axes[0, 0].legend(handles, labels, fontsize=8)
        fig.tight_layout()
        return fig

    def csv(self) -> str:
        """predictions.csv: each row's line, inputs, and measured and predicted outputs."""
        names = list(self.data.inputs)
        header = ["line", *names, "status", *(f"{k}{suffix}" for k in MEASURED_OUTPUTS
                                               for suffix in ("_measured", "_predicted"))]
        lines = [",".join(header)]
        for r in range(self.data.rows):
            cells = [str(int(self.data.lines[r])), *(repr(float(self.data.inputs[k][r])) for k in names),
                     str(int(self.status[r]))]
            for j in range(len(MEASURED_OUTPUTS)):
                for v in (self.data.values[r, j], self.predicted[r, j]):
                    cells.append(repr(float(v)) if np.isfinite(v) else "")
            lines.append(",".join(cells))
        return "\n".join(lines) + "\n"

    def write(self, out: str | Path, figure: bool = True) -> list:
        """Write REPORT.md, predict.json, predictions.csv (and predict.png) into the folder
        `out`, each atomically, the figure first. **Returns:** the paths written."""
        from ..runtime._io import save_figure, write_text

        out = Path(out)
        paths = []
        if figure:
            save_figure(self.figure(), out / FIGURE, dpi=130)
            paths.append(out / FIGURE)
        for name, text in (("predict.json", json.dumps(self.as_json(), indent=2) + "\n"),
                           ("predictions.csv", self.csv()), ("REPORT.md", self.report(FIGURE if figure else None))):
            write_text(out / name, text)
            paths.append(out / name)
        return paths


def predict(data, soil, *, settings: dict | None = None) -> Prediction:
    """The model at every row of a measured test series, and the error of each output.

    **Arguments:**

    - `data`: a CSV path, the name of a shipped series (`dw.data_files()`), a mapping of
      columns or a `TestData` (the columns of `dw.fit`'s data). Rows whose slip or slip
      angle lie outside the model's ranges are skipped and named in a warning.
    - `soil`: a preset name, a soil TOML file (e.g. `fit --out`'s soil.toml), a `Soil`
      or a `FitResult` (its soil and options); no default, as the soil checked is the
      point of the comparison.
    - `settings`: `--set` keys (soil keys, options and laws; angles in degrees) over it.

    **Returns:** a `Prediction`; `ParameterError` for bad data or inputs, before any
    computation.
    """
    # The soil and options first: a bad one is an error before the data's warnings.
    built_soil, options, inputs = _resolve(soil, settings)
    table = load_data(data, skip_outside=True)
    out = evaluate_rows(table, built_soil, options)
    status = np.asarray(out["status"])
    predicted = np.stack([out[k] for k in MEASURED_OUTPUTS], axis=1)
    every = np.arange(table.rows)
    overall = {k: e for k, e in _errors_over(table, predicted, status, every).items() if e["rows"]}
    groups = [{"slip_angle_deg": label, "rows": int(rows.size), "errors": _errors_over(table, predicted, status, rows),
               "parts": [{"wheel": state, "rows": int(part.size), "errors": _errors_over(table, predicted, status, part)}
                         for state, part in _parts(table, rows)]}
              for label, rows in slip_angle_groups(table)]
    return Prediction(data=table, predicted=predicted, outputs={k: np.asarray(v) for k, v in out.items() if k != "status"},
                      status=status, errors=overall, groups=groups, soil=built_soil, options=options, inputs=inputs)
