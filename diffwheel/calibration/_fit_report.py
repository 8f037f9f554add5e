"""The result of a fit and what is made of it: the `--json` object and fit.json, the soil
file (soil.toml, `--soil FILE` reproduces the fitted model), REPORT.md, and the figures
of the fitted curves (fit.png) and of a cross-validation (cv.png)."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import jax.numpy as jnp
import numpy as np

from ..model._params import (
    OPERATING_QUANTITIES,
    OPTION_KEYS,
    SOIL_KEYS,
    SOIL_QUANTITIES,
    WHEEL_QUANTITIES,
    Options,
    Soil,
)
from ..model._registry import DIMENSIONLESS
from ._data import MEASURED_OUTPUTS, SD_SUFFIX, TestData
from ._fit_model import _curves, _model_rows
from ._fit_stats import PRIOR_CONFLICT, _finite_or_none


@dataclasses.dataclass(frozen=True)
class FitResult:
    """A calibrated soil with its uncertainties.

    **Fields:**

    - `keys`: the fitted parameters, in order (`phi_deg` in degrees, SI otherwise).
    - `values`, `stderr`: `{key: float}`; a stderr is `inf` where the data and priors
      carry no information at all on the parameter (see `unidentifiable`).
    - `at_bound`: `{key: None | "lower" | "upper"}`: a value within `BOUND_MARGIN` of its
      box's width of an end of its range (the joint ranges included); `bounds`: each in words.
    - `covariance`: `(p, p)` Gauss–Newton covariance (JᵀWJ + P)⁻¹ in the keys' units,
      priors included; NaN in the rows and columns of a key with no information at all
      (an infinite stderr), whose variance is undefined.
    - `correlation`: `(p, p)` the covariance as correlations (of the floored covariance
      where a key has no information: ±1 along the degeneracy).
    - `unidentifiable`: one sentence per parameter or combination the data do not
      determine (empty if they determine all).
    - `residuals`: `{output: {"rms": …, "rms_relative": …}}` per measured output, the
      RMS of fitted − measured and that over (max − min) of the measured values.
    - `noise`: `{output: {"sd": σ, "estimated": bool}}`: the σ the fit used (an output
      with `_sd` columns: their RMS; estimated: σ̂_k = √(S_k/ν_k) at the minimum).
    - `converged`: the solve met its tolerance at a minimum inside the boxes (step and
      Newton decrement below tolerance, no end held against a gradient pointing inwards,
      the Hessian of the objective positive semi-definite in the free directions);
      `message` says which did not, and what to try.
    - `follows_data`: no output's RMS residual exceeds half the size of its measured values
      (the larger of their RMS about 0 and about their mean; and, where σ is given, 2σ):
      False for data no soil in the ranges can fit.
    - `prior_conflicts`: a sentence per fitted value more than `PRIOR_CONFLICT` prior sds
      from its prior.
    - `starts`, `iterations`: starts run; steps of the best one.
    - `chi_squared`: Σ ((f − y)/σ)² with σ as used, priors included; `measurements`: N.
    - `soil`, `options`, `inputs`: the fitted soil, the options, and every soil and option
      value with its source (`resolve_inputs`; the fitted keys' source is the fit).
    - `data`, `predictions`: the test series and the fitted outputs `(rows, outputs)`.
    - `priors`: `{key: (mean, sd)}`; `notes`: sentences on how the priors were made.
    - `cross_validation`: the leave-one-group-out result (`fit(..., cross_validate=BY)`),
      or None; `auto`: how `--fit auto` chose the keys, or None.
    """

    keys: tuple
    values: dict
    stderr: dict
    covariance: np.ndarray
    correlation: np.ndarray
    unidentifiable: list
    residuals: dict
    noise: dict
    converged: bool
    message: str
    starts: int
    iterations: int
    chi_squared: float
    measurements: int
    soil: Soil
    options: Options
    inputs: dict
    data: TestData
    predictions: np.ndarray
    priors: dict
    at_bound: dict = dataclasses.field(default_factory=dict)
    bounds: list = dataclasses.field(default_factory=list)
    follows_data: bool = True
    prior_conflicts: list = dataclasses.field(default_factory=list)
    notes: list = dataclasses.field(default_factory=list)
    cross_validation: dict | None = None
    auto: dict | None = None
    internal: dict | None = dataclasses.field(default=None, repr=False, compare=False)

    def as_json(self) -> dict:
        """The `diffwheel fit --json` object: `parameters` (value, stderr, at_bound),
        `converged`, `follows_data`, `message`, `residuals`, `correlation`,
        `unidentifiable`, `bounds`, `starts`; `prior_conflicts` with priors,
        `cross_validation` and `auto` when asked for. A stderr with no information is null."""
        out = {
            "parameters": {k: {"value": self.values[k], "stderr": _finite_or_none(self.stderr[k]),
                               "at_bound": self.at_bound.get(k)} for k in self.keys},
            "converged": bool(self.converged),
            "follows_data": bool(self.follows_data),
            "message": self.message,
            "residuals": {k: {"rms": _finite_or_none(v["rms"]), "rms_relative": _finite_or_none(v["rms_relative"])}
                          for k, v in self.residuals.items()},
            "correlation": {a: {b: _finite_or_none(self.correlation[i, j]) for j, b in enumerate(self.keys)}
                            for i, a in enumerate(self.keys)},
            "unidentifiable": list(self.unidentifiable),
            "bounds": list(self.bounds),
            "starts": int(self.starts),
        }
        if self.priors:
            out["prior_conflicts"] = list(self.prior_conflicts)
        if self.cross_validation is not None:
            out["cross_validation"] = self.cross_validation
        if self.auto is not None:
            out["auto"] = self.auto
        return out

    def details(self) -> dict:
        """`as_json` and what fit.json adds: the covariance (null for a key with no
        information), noise, priors, sources."""
        cov = {a: {b: _finite_or_none(self.covariance[i, j]) for j, b in enumerate(self.keys)}
               for i, a in enumerate(self.keys)}
        return {**self.as_json(), "covariance": cov, "noise": self.noise,
                "priors": {k: {"mean": m, "sd": s} for k, (m, s) in self.priors.items()}, "notes": list(self.notes),
                "iterations": int(self.iterations), "chi_squared": _finite_or_none(self.chi_squared),
                "measurements": self.measurements, "data": self.data.source, "inputs": self.inputs}

    def soil_toml(self) -> str:
        """A soil file with every soil key (the fitted ones at their fitted values) and the
        options that are not at their defaults: `--soil FILE` reproduces the fitted model."""
        lines = [f"# Soil fitted by `diffwheel fit` to {self.data.source} ({self.measurements} measurements).",
                 f"# Fitted: {', '.join(self.keys)}; each with its standard error. Other keys as given.", ""]
        for key in SOIL_KEYS + OPTION_KEYS:
            entry = self.inputs[key]
            if key in OPTION_KEYS and entry["source"] == "default":
                continue
            if key in SOIL_KEYS and getattr(self.soil, SOIL_QUANTITIES[key].name) is None:
                continue      # left out (a law's key that no law in use reads): left out again
            value = entry["value"]
            text = (str(value).lower() if isinstance(value, bool) else json.dumps(value) if isinstance(value, str)
                    else repr(float(value)) if isinstance(value, float) else str(value))
            if key in self.keys:
                side = self.at_bound.get(key)
                note = f"  # ± {self.stderr[key]:.3g} (fitted{f', at the {side} end of its range' if side else ''})"
            else:
                note = f"  # {entry['source']}"
            lines.append(f"{key} = {text}{note}")
        return "\n".join(lines) + "\n"

    def report(self, figure: str | None = "fit.png", cv_figure: str | None = "cv.png") -> str:
        """REPORT.md: the fit in words and tables."""
        unit = {k: "" if SOIL_QUANTITIES[k].unit == DIMENSIONLESS else SOIL_QUANTITIES[k].unit for k in self.keys}
        state = ("converged" if self.converged and self.follows_data else
                 "converged, but the model does NOT follow these data" if self.converged else "NOT converged")
        out = ["# Soil calibration", "",
               f"Fitted {', '.join(self.keys)} to {self.measurements} measurements of "
               f"{', '.join(self.residuals)} in {self.data.source} ({self.data.rows} rows), by maximum likelihood "
               f"with each estimated noise profiled out and the model's exact Jacobian (projected "
               f"Levenberg–Marquardt inside the ranges, {self.starts} starts; {state}, {self.iterations} steps from "
               f"the best start; χ² = {self.chi_squared:.4g}).", ""]
        if not (self.converged and self.follows_data):
            out += [f"**{'Not converged' if not self.converged else 'Does not follow the data'}:** {self.message}", ""]
        out += ["| parameter | value | standard error | relative | at an end | prior |", "|---|---|---|---|---|---|"]
        for k in self.keys:
            v, s = self.values[k], self.stderr[k]
            rel = f"{s / abs(v):.2%}" if v and math.isfinite(s) else "–"
            prior = f"{self.priors[k][0]:.6g} ± {self.priors[k][1]:.3g}" if k in self.priors else "–"
            out.append(f"| `{k}` | {v:.6g} {unit[k]} | {s:.3g} {unit[k]} | {rel} | {self.at_bound.get(k) or '–'} "
                       f"| {prior} |")
        out += ["", "Standard errors are from the Gauss–Newton covariance (JᵀWJ + P)⁻¹, priors included: "
                "an interval of ±2 standard errors holds the truth in about 95 % of repeated tests if the noise is "
                "Gaussian and the model right (one-sided for a parameter at an end of its range)."]
        if self.bounds:
            out += ["", "## Parameters at an end of their range", ""] + [f"- {s}" for s in self.bounds]
        if self.priors:
            out += ["", "## Fitted values against their priors", ""]
            out += [f"- {s}" for s in self.prior_conflicts] or [
                f"Every fitted value is within {PRIOR_CONFLICT:g} prior standard deviations of its prior."]
            out += [f"- {s}" for s in self.notes]
        if self.auto is not None:
            out += ["", "## Which parameters the data determine (`--fit auto`)", "", self.auto["summary"], ""]
            out += [f"- `{k}` fixed at {v['value']:.6g} ({v['source']}): {v['reason']}"
                    for k, v in self.auto["fixed"].items()]
        out += ["", "## What the data do not determine", ""]
        out += [f"- {s}" for s in self.unidentifiable] or ["Every fitted parameter is determined (no direction of "
                                                          "the scaled Fisher matrix has a standard error above 100 %)."]
        out += ["", "## Correlations", "", "| | " + " | ".join(f"`{k}`" for k in self.keys) + " |",
                "|---|" + "---|" * len(self.keys)]
        for i, a in enumerate(self.keys):
            out.append(f"| `{a}` | " + " | ".join(f"{self.correlation[i, j]:+.3f}" for j in range(len(self.keys))) + " |")
        out += ["", "## Residuals and noise", "", "| output | RMS residual | RMS / range | noise σ used |",
                "|---|---|---|---|"]
        for k, r in self.residuals.items():
            n = self.noise[k]
            rel = f"{r['rms_relative']:.2%}" if r["rms_relative"] is not None else "–"
            out.append(f"| {k} | {r['rms']:.4g} | {rel} | {n['sd']:.4g} "
                       f"({'estimated from the residuals' if n['estimated'] else f'given ({k}{SD_SUFFIX})'}) |")
        if figure:
            out += ["", f"![measured against fitted]({figure})", "",
                    "Points: measurements. Lines: the fitted model; dark band ±2σ of the fitted curve (parameter "
                    "uncertainty), light band ±2σ of a new measurement (with the noise)."]
        if self.cross_validation is not None:
            out += _cv_report(self.cross_validation, cv_figure)
        return "\n".join(out) + "\n"

    def figure(self, points: int = 41):
        """fit.png: one panel per measured output against slip, one line per wheel and
        load, with ±2σ bands of the fitted curve and of a new measurement."""
        from ..runtime._io import pyplot

        plt = pyplot()
        data, outputs = self.data, list(self.residuals)
        groups = sorted({_group(data, r) for r in range(data.rows)})
        grid = {g: np.linspace(*_slip_span(data, g), points) for g in groups}
        others = [k for k in data.inputs if k != "slip"]
        curves = {k: np.concatenate([np.full(points, g[j]) for g in groups]) for j, k in enumerate(others)}
        rows = _model_rows({**curves, "slip": np.concatenate([grid[g] for g in groups])})
        x = jnp.asarray([self.values[k] for k in self.keys])
        pred, jac = (np.asarray(a) for a in _curves(x, self.soil, self.options, rows, self.keys))
        with np.errstate(invalid="ignore", over="ignore"):
            band = np.sqrt(np.maximum(np.einsum("nkp,pq,nkq->nk", jac, self.covariance, jac), 0.0))
        fig, axes = plt.subplots(1, len(outputs), figsize=(4.2 * len(outputs), 3.6), squeeze=False)
        colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
        for a, key in enumerate(outputs):
            ax, j = axes[0, a], MEASURED_OUTPUTS.index(key)
            noise = self.noise[key]["sd"]
            for g_index, g in enumerate(groups):
                colour = colours[g_index % len(colours)]
                span = slice(g_index * points, (g_index + 1) * points)
                y, s = pred[span, j], band[span, j]
                ax.fill_between(grid[g], y - 2 * np.hypot(s, noise), y + 2 * np.hypot(s, noise), color=colour,
                                alpha=0.12, lw=0)
                ax.fill_between(grid[g], y - 2 * s, y + 2 * s, color=colour, alpha=0.3, lw=0)
                ax.plot(grid[g], y, color=colour, lw=1.2,
                        label=_describe_group(data, g) if a == 0 else None)
                rows_g = [r for r in range(data.rows) if _group(data, r) == g and data.measured[r, j]]
                yerr = 2 * data.sd[rows_g, j] if np.isfinite(data.sd[rows_g, j]).all() else None
                ax.errorbar(data.inputs["slip"][rows_g], data.values[rows_g, j], yerr=yerr, fmt="o", ms=3.5,
                            color=colour, lw=0.8)
            q = _output_quantity(key)
            ax.set_xlabel("slip i")
            ax.set_ylabel(f"{key} ({q.unit})")
            ax.grid(alpha=0.3)
        if len(groups) <= 10:
            axes[0, 0].legend(fontsize=7)
        fig.tight_layout()
        return fig

    def cv_figure(self):
        """cv.png: per output, each held-out measurement against its prediction by the fit
        that left its group out (and against the full fit's, grey), with the 1:1 line."""
        from ..runtime._io import pyplot

        plt = pyplot()
        cv, data = self.cross_validation, self.data
        outputs = list(cv["outputs"])
        fig, axes = plt.subplots(1, len(outputs), figsize=(4.2 * len(outputs), 3.8), squeeze=False)
        colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
        held = np.asarray(self.internal["cv_predictions"])
        labels = self.internal["cv_labels"]
        for a, key in enumerate(outputs):
            ax, j = axes[0, a], MEASURED_OUTPUTS.index(key)
            m = data.measured[:, j]
            ax.plot(data.values[m, j], self.predictions[m, j], "o", color="0.7", ms=3, label="fit to every group")
            for g_index, group in enumerate(cv["groups"]):
                rows = np.flatnonzero((labels == g_index) & m)
                ax.plot(data.values[rows, j], held[rows, j], "o", ms=4, color=colours[g_index % len(colours)],
                        label=f"{group['group']} left out" if a == 0 and len(cv["groups"]) <= 10 else None)
            finite = np.concatenate([data.values[m, j], held[m, j][np.isfinite(held[m, j])]])
            lo, hi = float(finite.min()), float(finite.max())
            ax.plot([lo, hi], [lo, hi], "k-", lw=0.8)
            q = _output_quantity(key)
            ax.set_xlabel(f"measured {key} ({q.unit})")
            ax.set_ylabel(f"predicted ({q.unit})")
            ax.set_title(f"{key}: prediction RMS {cv['outputs'][key]['prediction_rms']:.3g}, "
                         f"fit RMS {cv['outputs'][key]['fit_rms']:.3g}", fontsize=8)
            ax.grid(alpha=0.3)
        axes[0, 0].legend(fontsize=7)
        fig.suptitle(f"Leave one {cv['by']} out: each group predicted by the fit without it", fontsize=9)
        fig.tight_layout()
        return fig

    def write(self, out: str | Path, figure: bool = True) -> list:
        """Write soil.toml, fit.json, REPORT.md (and fit.png, and cv.png after a
        cross-validation) into the folder `out`; each file atomically, the figures (the
        only step that can fail on the data) first.

        **Returns:** the paths written.
        """
        from ..runtime._io import save_figure, write_text

        out = Path(out)
        paths = []
        if figure:
            figures = [("fit.png", self.figure)] + ([("cv.png", self.cv_figure)] if self.cross_validation else [])
            for name, make in figures:
                save_figure(make(), out / name, dpi=130)
                paths.append(out / name)
        for name, text in (("soil.toml", self.soil_toml()), ("fit.json", json.dumps(self.details(), indent=2) + "\n"),
                           ("REPORT.md", self.report("fit.png" if figure else None, "cv.png" if figure else None))):
            write_text(out / name, text)
            paths.append(out / name)
        return paths


def _cv_report(cv: dict, figure: str | None) -> list:
    out = ["", f"## How well it predicts: leave one {cv['by']} out", "",
           f"Each of the {len(cv['groups'])} groups ({cv['by']}) was left out in turn, the fit repeated on the "
           "others (from the full fit's values, all folds in one vectorised solve) and the left-out group "
           "predicted. A prediction error near the fit's residual and the noise says the calibration transfers "
           "across the groups; a larger one, that it holds only for the data it saw.", "",
           "| output | prediction RMS (left out) | mean prediction error | fit RMS residual | noise σ |",
           "|---|---|---|---|---|"]
    for k, v in cv["outputs"].items():
        out.append(f"| {k} | {v['prediction_rms']:.4g} | {v['prediction_bias']:+.4g} | {v['fit_rms']:.4g} | "
                   f"{v['noise_sd']:.4g} |")
    out += ["", "| group left out | rows | converged | " + " | ".join(f"{k} RMS" for k in cv["outputs"]) + " |",
            "|---|---|---|" + "---|" * len(cv["outputs"])]
    for g in cv["groups"]:
        out.append(f"| {g['group']} | {g['rows']} | {'yes' if g['converged'] else 'no'} | "
                   + " | ".join("–" if g["prediction_rms"].get(k) is None else f"{g['prediction_rms'][k]:.4g}"
                                for k in cv["outputs"]) + " |")
    if figure:
        out += ["", f"![left-out groups against their predictions]({figure})"]
    return out


def _output_quantity(key):
    from ..model._evaluate import OUTPUT_QUANTITIES

    return OUTPUT_QUANTITIES[key]


def _group(data: TestData, row: int) -> tuple:
    """The wheel and operating point of `row` but its slip: one curve of the figure."""
    return tuple(float(v[row]) for k, v in data.inputs.items() if k != "slip")


def _describe_group(data: TestData, group: tuple, names=None) -> str:
    """"D 0.3 m, B 0.15 m, W 49 N", in the registry's symbols and the columns' units."""
    quantities = {**WHEEL_QUANTITIES, **OPERATING_QUANTITIES}
    names = names if names is not None else [k for k in data.inputs if k != "slip"]

    def unit(q):
        return "°" if q.degrees else "" if q.unit == DIMENSIONLESS else f" {q.unit}"

    return ", ".join(f"{quantities[k].symbol} {v:g}{unit(quantities[k])}" for k, v in zip(names, group))


def _slip_span(data: TestData, group) -> tuple:
    rows = [r for r in range(data.rows) if _group(data, r) == group]
    slips = data.inputs["slip"][rows]
    return float(slips.min()), float(slips.max()) if slips.max() > slips.min() else float(slips.min()) + 1e-3
