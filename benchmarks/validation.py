"""The validation of docs/validation.md: a soil calibrated on measured tests, checked on
tests it was not fitted to.

    python benchmarks/validation.py [--set KEY=VALUE ...] [--straight-keys K,K,...]
                                    [--all-keys K,K,...] [--starts N] [--docs DIR] [--name NAME]

On the shipped series `steered_wheel_smooth` (a smooth wheel driven and skidding at slip
angles 0°, 15° and 30°; its header says where it comes from): the soil is fitted to the
straight runs (0°) only and predicts the 15° and 30° runs; then it is fitted to every
run. Each soil's predictions of every row, and their errors by slip angle, are written to
docs/NAME.md with the figures and fitted soils in docs/NAME/ (NAME `validation` unless
`--name` gives another; replaced at each run, but for a passage written by hand between
`KEPT_BEGIN` and `KEPT_END`, which is kept). `--set` chooses options and laws
(`diffwheel predict --set`), so that the validation of a new law is this command with the
law's key. Rows whose operating state the model cannot pose (a slip angle or slip outside
the registry's range) are skipped and counted, as `predict` does.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import warnings
from pathlib import Path

import diffwheel as dw
from diffwheel.calibration._data import skip_reasons
from diffwheel.calibration._fit_inputs import fit_keys
from diffwheel.model._settings import parse_setting

ROOT = Path(__file__).resolve().parents[1]
SERIES = "steered_wheel_smooth"
# The soil the authors of the series hand-tuned to it (its header: terramechanics/
# set_soil_params.m): p = k z^N, i.e. kc = 0 and kphi = k; density 1330 kg/m³ under
# Earth's gravity; K the shear modulus. Where the header gives none: φ at the angle of
# repose (29°, a loose granular soil's friction angle is near it), K_lateral = K, and
# Wong & Reece's c1, c2 of sand, as the presets take them. The start of both fits.
START = dict(n=1.46, kc=0.0, kphi=8.0e6, c=1000.0, phi_deg=29.0, K=0.021, gamma=1330 * 9.81, K_lateral=0.021,
             c1=0.43, c2=0.32)
STRAIGHT_KEYS = ("n", "kphi", "c", "phi_deg", "K")
ALL_KEYS = ("n", "kphi", "c", "phi_deg", "K", "K_lateral")
# The acceptance: mean |error| of the predicted forces within this share of the load.
CHECK = 0.05
STARTS = 16


# A slip angle's label and its driven or skidding part (`Prediction.groups`' "parts").
SPLIT = "|"


def _errors_by_group(prediction) -> dict:
    """`{label: {output: errors}}` with "all" for every row, then each slip angle, and
    under "ANGLE|driven" and "ANGLE|skidding" its rows split where it has both (the
    groups and parts of `dw.predict`)."""
    out = {"all": prediction.errors}
    for group in prediction.groups:
        label = f"{group['slip_angle_deg']:g}"
        out[label] = {k: e for k, e in group["errors"].items() if e["rows"]}
        for part in group["parts"]:
            out[f"{label}{SPLIT}{part['wheel']}"] = {k: e for k, e in part["errors"].items() if e["rows"]}
    return out


def _fit_summary(result) -> dict:
    return {"keys": list(result.keys), "values": result.values, "stderr": result.stderr,
            "converged": bool(result.converged), "message": result.message, "rows": result.data.rows,
            "measurements": result.measurements, "unidentifiable": list(result.unidentifiable)}


def run(settings: dict, straight_keys=STRAIGHT_KEYS, all_keys=ALL_KEYS, starts: int = STARTS) -> dict:
    """The whole validation: fits, predictions and their errors (and the objects behind
    them, under `"objects"`)."""
    # Soil keys of `settings` change the start; the others are options and laws.
    soil_settings = {**START, **{k: v for k, v in settings.items() if k in dw.SOIL_KEYS}}
    with warnings.catch_warnings(record=True) as said:
        warnings.simplefilter("always")
        data = dw.read_csv(SERIES, skip_outside=True)
    for w in said:
        print(f"validation: {w.message}", file=sys.stderr)
    groups = dw.slip_angle_groups(data)
    straight_rows = next(rows for label, rows in groups if label is not None and abs(label) < 1.0)
    straight = data.select(straight_rows)
    start_soil, _ = dw.build_inputs({k: v for k, v in soil_settings.items() if k in dw.SOIL_KEYS}, "liu2012")
    start = dw.predict(data, start_soil, settings={k: v for k, v in settings.items() if k in dw.OPTION_KEYS})
    print(f"validation: fitting {', '.join(straight_keys)} to the {straight.rows} straight rows", file=sys.stderr)
    fit_straight = dw.fit(straight, straight_keys, soil=start_soil, settings=settings, starts=starts)
    from_straight = dw.predict(data, fit_straight)
    print(f"validation: fitting {', '.join(all_keys)} to all {data.rows} rows", file=sys.stderr)
    fit_all = dw.fit(data, all_keys, soil=start_soil, settings=settings, starts=starts)
    from_all = dw.predict(data, fit_all)
    return {
        "series": SERIES, "rows": data.rows + len(data.skipped), "rows_posed": data.rows,
        "rows_skipped": len(data.skipped), "skipped": skip_reasons(data.skipped),
        "straight_rows": straight.rows, "settings": settings, "start": soil_settings, "starts": starts,
        "errors": {"start": _errors_by_group(start), "fit_straight": _errors_by_group(from_straight),
                   "fit_all": _errors_by_group(from_all)},
        "fits": {"straight": _fit_summary(fit_straight), "all": _fit_summary(fit_all)},
        "objects": {"start": start, "from_straight": from_straight, "from_all": from_all,
                    "fit_straight": fit_straight, "fit_all": fit_all},
    }


def _pct(e: dict | None, key: str) -> str:
    return "–" if not e or key not in e else f"{e[key]['mean_abs_normalised']:.1%}"


def _error_table(results: dict, which: str) -> list:
    errors = results["errors"][which]
    outputs = list(errors["all"])
    lines = ["| slip angle | rows | " + " | ".join(f"{k} (/ {dw.NORMALISERS[dw.OUTPUT_QUANTITIES[k].unit]})"
                                                   for k in outputs) + " |",
             "|---|---|" + "---|" * len(outputs)]
    for label, e in errors.items():
        rows = max((v["rows"] for v in e.values()), default=0)
        angle, _, part = label.partition(SPLIT)
        fitted = which == "fit_straight" and angle != "all" and abs(float(angle)) < 1
        name = ("all rows" if label == "all" else f"{angle}°" + (" (fitted)" if fitted else "")
                + (f", {part} ({'i ≥ 0' if part == 'driven' else 'i < 0'})" if part else ""))
        lines.append(f"| {name} | {rows} | " + " | ".join(_pct(e, k) for k in outputs) + " |")
    return lines


def _fit_table(fit: dict) -> list:
    lines = ["| key | value | standard error |", "|---|---|---|"]
    for k in fit["keys"]:
        v, s = fit["values"][k], fit["stderr"][k]
        unit = dw.SOIL_QUANTITIES[k].unit
        unit = "" if unit == "1" else f" {unit}"
        lines.append(f"| `{k}` | {v:.4g}{unit} | {s:.2g}{unit} |" if math.isfinite(s) else
                     f"| `{k}` | {v:.4g}{unit} | not determined |")
    return lines


def _checks(results: dict) -> list:
    """The issue's checks on these numbers, each with its verdict."""
    out = []
    straight = results["errors"]["fit_straight"]
    steered = [label for label in straight if label != "all" and SPLIT not in label and abs(float(label)) >= 1]
    for key in ("lateral_force", "drawbar_pull"):
        worst = max((straight[g][key]["mean_abs_normalised"] for g in steered if key in straight[g]), default=None)
        verdict = "–" if worst is None else ("holds" if worst <= CHECK else "does not hold")
        shown = "–" if worst is None else f"{worst:.1%}"
        out.append(f"| fitted on 0° only, {key} at {' and '.join(f'{g}°' for g in steered)} within "
                   f"{CHECK:.0%} of the load | {shown} (worst slip angle) | {verdict} |")
    every = results["errors"]["fit_all"]["all"]
    worst_key = max(every, key=lambda k: every[k]["mean_abs_normalised"])
    worst = every[worst_key]["mean_abs_normalised"]
    out.append(f"| fitted on all, every output within {CHECK:.0%} | {worst:.1%} ({worst_key}) | "
               f"{'holds' if worst <= CHECK else 'does not hold'} |")
    skipped = results["rows_skipped"]
    out.append(f"| every row of the series posed (skidding runs included) | {results['rows_posed']} of "
               f"{results['rows']} | {'holds' if not skipped else 'does not hold'} |")
    return out


def _held(results: dict) -> str:
    """The sentence naming the start's soil keys that neither fit fits (they stay at the start)."""
    fitted = set(results["fits"]["straight"]["keys"]) | set(results["fits"]["all"]["keys"])
    held = [f"{k} = {v:g}" for k, v in results["start"].items() if k not in fitted]
    return f" Held at the start in both fits (not fitted): {', '.join(held)}." if held else ""


def markdown(results: dict, name: str = "validation") -> str:
    settings = results["settings"]
    options = {k: v for k, v in settings.items() if k in dw.OPTION_KEYS}
    with_options = f", settings={options!r}" if options else ""
    straight_keys = tuple(results["fits"]["straight"]["keys"])
    given = ", ".join(f"`{k} = {v}`" for k, v in settings.items()) or "none (the reference readings)"
    fits = results["fits"]
    lines = [
        "# Validation: a calibrated soil on tests it was not fitted to",
        "",
        "Generated by `python benchmarks/validation.py` (the numbers, the figures and the fitted soils in "
        f"[{name}/]({name}/)); rerun it after a change to the model, with `--set` for a new law's option "
        "and `--all-keys` (`--straight-keys`) for the soil keys to fit.",
        "",
        "A calibrated model is useful for design if it predicts tests it was not fitted to. The series "
        f"`{results['series']}` (shipped with the package, `diffwheel/data/{results['series']}.csv`; its header "
        "gives its source, Carnegie Mellon University's robomechanics/3d-terramechanics, MIT licence, and its frame) "
        "holds a smooth wheel (r 0.058 m, b 0.050 m) in a lunar-regolith simulant, driven and skidding, at slip "
        "angles 0°, 15° and 30°: drawbar pull, lateral force and sinkage, one row per trial. It is the only measured "
        "data the model is tuned to; the other series of that data set are kept for independent checks.",
        "",
        "The workflow, as a user runs it (the notebook `notebooks/08_validate_steered_wheel.py` runs it too):",
        "",
        "```python",
        "import diffwheel as dw",
        f"data = dw.read_csv(\"{results['series']}\", skip_outside=True)   # rows the model cannot pose: skipped, counted",
        "straight = data.select(abs(data.inputs[\"slip_angle_deg\"]) < 1)",
        "start = dw.Soil.from_degrees(" + ", ".join(f"{k}={v:g}" for k, v in results["start"].items()) + ")",
        f"fitted = dw.fit(straight, {straight_keys!r}, soil=start{with_options})",
        "print(dw.predict(data, fitted).table())                    # errors by slip angle",
        "```",
        "",
        "and on the command line, with a soil from `diffwheel fit --out`:",
        "",
        "```bash",
        f"diffwheel predict {results['series']} --soil docs/{name}/straight.toml --out prediction",
        "```",
        "",
        "## What was compared",
        "",
        f"Options and laws: {given}. Rows: {results['rows_posed']} of the {results['rows']} "
        f"({results['straight_rows']} of them straight runs)."
        + (f" The other {results['rows_skipped']} are skipped, as `predict` skips them: {results['skipped']}; the "
           "model cannot pose them yet, so they are left out of every fit and every error below."
           if results["rows_skipped"] else ""),
        "",
        "Both fits start from the authors' hand-tuned soil (the file's header): "
        + ", ".join(f"{k} = {v:g}" for k, v in results["start"].items())
        + f" (φ at the angle of repose, K_lateral = K, c1 and c2 of sand where the header gives none); "
        f"{results['starts']} starts each, the noise of each output estimated from its residuals. The error of an "
        "output is its mean |predicted − measured| over each row's load (forces) or radius (sinkage), as published "
        "comparisons report them (`diffwheel predict`)."
        + _held(results),
        "",
        "## Fitted on the straight runs, predicting the steered ones",
        "",
        f"Fitted to the {fits['straight']['rows']} straight rows ({fits['straight']['measurements']} measured values; "
        f"{'converged' if fits['straight']['converged'] else 'not converged: ' + fits['straight']['message']}):",
        "",
        *_fit_table(fits["straight"]),
        "",
        *_error_table(results, "fit_straight"),
        "",
        f"![fitted on 0°, predicting 15° and 30°]({name}/straight.png)",
        "",
        "## Fitted on every run",
        "",
        f"Fitted to all {fits['all']['rows']} rows ({fits['all']['measurements']} measured values; "
        f"{'converged' if fits['all']['converged'] else 'not converged: ' + fits['all']['message']}):",
        "",
        *_fit_table(fits["all"]),
        "",
        *_error_table(results, "fit_all"),
        "",
        f"![fitted on every run]({name}/all.png)",
        "",
        "## The starting soil, unfitted",
        "",
        *_error_table(results, "start"),
        "",
        "## Checks",
        "",
        "| check | measured | verdict |", "|---|---|---|",
        *_checks(results),
        "",
    ]
    for name in ("straight", "all"):
        sentences = fits[name]["unidentifiable"]
        if sentences:
            lines += [f"Not determined by the {'straight runs' if name == 'straight' else 'whole series'}: "
                      + "; ".join(sentences) + ".", ""]
    return "\n".join(lines)


# A passage of NAME.md written by hand (a summary over several runs, say) between these two
# lines is carried over into the file a run writes, after its first paragraph: a rerun
# replaces what it generated, not what a person wrote.
KEPT_BEGIN = "<!-- written by hand: benchmarks/validation.py keeps this passage -->"
KEPT_END = "<!-- end of the passage written by hand -->"


def kept_passage(old: str | None) -> str | None:
    """The hand-written passage of `old` (a NAME.md; None if there is none), markers
    included, or None. `ValueError` if `old` opens a passage it does not close (or closes
    one it did not open)."""
    if old is None or (KEPT_BEGIN not in old and KEPT_END not in old):
        return None
    start, end = old.find(KEPT_BEGIN), old.find(KEPT_END)
    if start < 0 or end < start or old.count(KEPT_BEGIN) != 1 or old.count(KEPT_END) != 1:
        raise ValueError(f"the hand-written passage must open once with {KEPT_BEGIN!r} and then close once with "
                         f"{KEPT_END!r}")
    return old[start:end + len(KEPT_END)]


def with_kept_passage(new: str, old: str | None) -> str:
    """`new` (the markdown a run generated) with the hand-written passage of `old` (the
    file it replaces, `kept_passage`) after its heading and first paragraph."""
    passage = kept_passage(old)
    if passage is None:
        return new
    heading, paragraph, rest = new.split("\n\n", 2)
    return "\n\n".join((heading, paragraph, passage, rest))


def _existing(docs: Path, name: str) -> str | None:
    target = docs / f"{name}.md"
    return target.read_text() if target.exists() else None


def write(results: dict, docs: Path, name: str = "validation") -> None:
    """docs/NAME.md and docs/NAME/ (figures, soils, results.json); a hand-written passage of
    an existing NAME.md is kept (`with_kept_passage`)."""
    target = docs / f"{name}.md"
    markdown_text = with_kept_passage(markdown(results, name), _existing(docs, name))
    folder = docs / name
    folder.mkdir(parents=True, exist_ok=True)
    objects = results["objects"]
    for which, prediction in (("straight", objects["from_straight"]), ("all", objects["from_all"])):
        dw.save_figure(prediction.figure(), folder / f"{which}.png", dpi=110)
    dw.write_text(folder / "straight.toml", objects["fit_straight"].soil_toml())
    dw.write_text(folder / "all.toml", objects["fit_all"].soil_toml())
    plain = {k: v for k, v in results.items() if k != "objects"}
    dw.write_text(folder / "results.json", json.dumps(plain, indent=2, default=float) + "\n")
    dw.write_text(target, markdown_text)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--set", dest="settings", action="append", default=[], metavar="KEY=VALUE",
                        help="an option or law (or a soil key over the start), as diffwheel predict --set")
    parser.add_argument("--straight-keys", default=",".join(STRAIGHT_KEYS), help="keys fitted to the straight runs")
    parser.add_argument("--all-keys", default=",".join(ALL_KEYS), help="keys fitted to every run")
    parser.add_argument("--starts", type=int, default=STARTS, help=f"starts of each fit (default {STARTS})")
    parser.add_argument("--docs", type=Path, default=ROOT / "docs", help="where NAME.md goes (default docs/)")
    parser.add_argument("--name", default="validation", help="NAME.md and NAME/ (default validation)")
    args = parser.parse_args(argv)
    settings = {}
    try:
        for text in args.settings:
            key, _, value = text.partition("=")
            settings[key.strip()] = parse_setting(key.strip(), value.strip())
        # A misspelt key or law stops the script here, before its fits.
        dw.build_inputs(settings)
        straight_keys, all_keys = fit_keys(args.straight_keys, "--straight-keys"), fit_keys(args.all_keys, "--all-keys")
    except ValueError as error:
        print(f"validation.py: {error}", file=sys.stderr)
        return 2
    try:   # a passage that would be lost is refused before the fits, not after them
        kept_passage(_existing(args.docs, args.name))
    except ValueError as error:
        print(f"validation.py: {args.docs / (args.name + '.md')}: {error}", file=sys.stderr)
        return 2
    results = run(settings, straight_keys, all_keys, args.starts)
    write(results, args.docs, args.name)
    for which in ("fit_straight", "fit_all"):
        print(f"{which}: " + "; ".join(f"{g}: " + ", ".join(f"{k} {e['mean_abs_normalised']:.1%}" for k, e in v.items())
                                        for g, v in results["errors"][which].items()))
    print(f"wrote {args.docs / (args.name + '.md')} and {args.docs / args.name}/")
    return 0


if __name__ == "__main__":
    sys.exit(main())
