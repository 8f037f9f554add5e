"""Reproduction of the paper: Figs. 2, 4, 5, 6, the contact stresses, and its seven claims.

Every claim is decided on fixed grids by the model as configured; the verdict is what
the numbers give. The report also shows how each verdict changes under the other
readings of the paper (printed Eq. 3 pressure, no bulldozing, slip power 1).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import jax
import numpy as np

from .. import (
    OPERATING_QUANTITIES,
    OPTION_QUANTITIES,
    SOIL_QUANTITIES,
    Options,
    Soil,
    Wheel,
    contact,
    evaluate_many,
    jit,
    pyplot,
    rim_stresses,
    rolling_performance,
    save_figure,
    write_text,
)

# Operating points of the paper (docs/model.md, "Operating points used by the paper").
FIG2_LOAD, FIG2_SLIP, YAW_DEG = 49.0, 0.3, 25.0
YAW = OPERATING_QUANTITIES["yaw_deg"].to_model(YAW_DEG)
FIG5_LOAD = 32.7
SAMPLES = {"I": (0.12, 0.30), "II": (0.15, 0.33), "III": (0.15, 0.30), "IV": (0.15, 0.27), "V": (0.18, 0.30)}
CLAIM_DIAMETERS = (0.25, 0.275, 0.30, 0.325, 0.35)
CLAIM_WIDTHS = (0.10, 0.125, 0.15, 0.175, 0.20)
CLAIM6_SLIPS = tuple(float(s) for s in np.round(np.arange(1, 13) * 0.05, 2))
CLAIM7_SLIPS = tuple(float(s) for s in np.round(np.arange(1, 61) * 0.01, 2))
CLAIM7_WINDOW = (0.15, 0.25)

CLAIM_TEXT = {
    1: "P_D increases with D and with B (Fig. 2a)",
    2: "Increasing D is more effective than increasing B for P_D",
    3: "T increases with D and with B (Fig. 2b)",
    4: "SRM decreases slightly with D at fixed B (Fig. 4)",
    5: "SRM increases significantly with B at fixed D (Fig. 4)",
    6: "chi decreases with the width-diameter ratio across the five samples (Fig. 6)",
    7: "chi is largest at about 20 % slip (Fig. 6)",
}

VARIANTS = {
    "reference": {},
    "pressure=paper": {"pressure": "paper"},
    "bulldozing=false": {"bulldozing": False},
    "psi_slip_power=1": {"psi_slip_power": 1},
}


def _evaluate_sets(sets: dict, soil: Soil, options: Options) -> dict:
    """Evaluate several named point sets in one batched call; split the results."""
    names = list(sets)
    flat = {k: np.concatenate([np.broadcast_to(sets[n][k], np.shape(sets[n]["diameter"])).ravel()
                               for n in names]) for k in sets[names[0]]}
    out = evaluate_many(flat, soil, options)
    results, start = {}, 0
    for n in names:
        shape = np.shape(sets[n]["diameter"])
        size = int(np.prod(shape))
        results[n] = {k: v[start:start + size].reshape(shape) for k, v in out.items()}
        start += size
    return results


def _geometry_grid(diameters, widths, load, slip):
    D, B = np.meshgrid(np.asarray(diameters), np.asarray(widths), indexing="ij")
    return dict(diameter=D, width=B, load=np.full_like(D, load), slip=np.full_like(D, slip),
                yaw=np.full_like(D, YAW))


def _sample_grid(slips):
    B = np.array([b for b, _ in SAMPLES.values()])[:, None] * np.ones(len(slips))
    D = np.array([d for _, d in SAMPLES.values()])[:, None] * np.ones(len(slips))
    i = np.ones((len(SAMPLES), 1)) * np.asarray(slips)
    return dict(diameter=D, width=B, load=np.full_like(D, FIG5_LOAD), slip=i, yaw=np.full_like(D, YAW))


def _monotone(grid, axis, sign):
    steps = np.diff(grid, axis=axis) * sign
    return bool(np.all(steps > 0)), float(np.min(steps))


@jit
def _pull_elasticities(diameter, width, soil, options):
    def pull(d, b):
        return rolling_performance(Wheel(diameter=d, width=b), soil, FIG2_LOAD, FIG2_SLIP, options, throw=False).drawbar_pull
    dd, db = jax.grad(pull, argnums=(0, 1))(diameter, width)
    return diameter / FIG2_LOAD * dd, width / FIG2_LOAD * db


def decide_claims(soil: Soil, options: Options, grids: dict | None = None) -> list[dict]:
    """The seven claims of the paper (docs/model.md), decided on the grids of the
    reproduction issue.

    **Returns:** a list of `{"id", "claim", "holds", "evidence"}` dicts.
    """
    grids = grids or _evaluate_sets({"geometry": _geometry_grid(CLAIM_DIAMETERS, CLAIM_WIDTHS, FIG2_LOAD, FIG2_SLIP),
                                     "samples": _sample_grid(CLAIM7_SLIPS)}, soil, options)
    geo, smp = grids["geometry"], grids["samples"]
    axes = {"diameters_m": list(CLAIM_DIAMETERS), "widths_m": list(CLAIM_WIDTHS),
            "rows": "diameter", "columns": "width"}
    claims = []

    def add(i, holds, **evidence):
        claims.append({"id": i, "claim": CLAIM_TEXT[i], "holds": bool(holds), "evidence": evidence})

    for i, key in ((1, "drawbar_pull"), (3, "torque")):
        along_d, min_d = _monotone(geo[key], 0, +1)
        along_b, min_b = _monotone(geo[key], 1, +1)
        add(i, along_d and along_b, increases_with_D=along_d, increases_with_B=along_b,
            smallest_step_along_D=min_d, smallest_step_along_B=min_b,
            grid={**axes, "values": geo[key].tolist(), "unit": "N" if i == 1 else "N m"})
    e_d, e_b = (float(v) for v in _pull_elasticities(0.30, 0.15, soil, options))
    add(2, e_d > e_b, at={"diameter_m": 0.30, "width_m": 0.15, "load_N": FIG2_LOAD, "slip": FIG2_SLIP},
        D_over_W_dPD_dD=e_d, B_over_W_dPD_dB=e_b)
    moment = geo["steering_moment"]
    dec_d, min_d = _monotone(moment, 0, -1)
    add(4, dec_d, decreases_with_D=dec_d, smallest_decrease_along_D=min_d,
        grid={**axes, "values": moment.tolist(), "unit": "N m"})
    inc_b, min_b = _monotone(moment, 1, +1)
    add(5, inc_b, increases_with_B=inc_b, smallest_increase_along_B=min_b,
        relative_increase_B_0p10_to_0p20=(moment[:, -1] / moment[:, 0] - 1).tolist())
    chi = smp["chi"]
    pick = [CLAIM7_SLIPS.index(s) for s in CLAIM6_SLIPS]
    by_sample = chi[:, pick]
    decreasing = np.all(np.diff(by_sample, axis=0) < 0, axis=0)
    add(6, bool(np.all(decreasing)), slips=list(CLAIM6_SLIPS), samples=list(SAMPLES),
        width_diameter_ratios=[b / d for b, d in SAMPLES.values()], chi=by_sample.tolist(),
        decreasing_at_slip=decreasing.tolist())
    best = {name: CLAIM7_SLIPS[int(np.nanargmax(chi[k]))] for k, name in enumerate(SAMPLES)}
    add(7, all(CLAIM7_WINDOW[0] <= s <= CLAIM7_WINDOW[1] for s in best.values()),
        slip_of_maximum_chi=best, window=list(CLAIM7_WINDOW),
        max_chi={name: float(np.nanmax(chi[k])) for k, name in enumerate(SAMPLES)})
    return sorted(claims, key=lambda c: c["id"])


# --- figures ------------------------------------------------------------------------------

# Curves that may run close together (the widths of Fig. 2, the samples of Figs. 5 and 6)
# each have a marker and a line style of their own, so that a reader tells them apart
# where they overlap.
_MARKERS = ("o", "s", "^", "D", "v", "P", "X")
_STYLES = ("-", "--", "-.", ":", (0, (5, 1)), (0, (3, 1, 1, 1, 1, 1)), (0, (1, 2)))


def _style(k: int, count: int) -> dict:
    """The marker and line style of the `k`-th of `count` curves (a marker every few points)."""
    return {"marker": _MARKERS[k % len(_MARKERS)], "ls": _STYLES[k % len(_STYLES)], "ms": 4,
            "markevery": (k % 3, max(1, count))}

def _figure_geometry(out: Path, grid, diameters, widths):
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for ax, key, label in ((axes[0], "drawbar_pull", "drawbar pull $P_D$ (N)"),
                           (axes[1], "torque", "driving torque $T$ (N m)")):
        for k, b in enumerate(widths):
            ax.plot(diameters, grid[key][:, k], label=f"B = {b:.3f} m", **_style(k, len(diameters) // 6))
        ax.set_xlabel("wheel diameter D (m)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    axes[0].axhline(0, color="k", lw=0.6)
    axes[0].set_title(f"Fig. 2a — W = {FIG2_LOAD:g} N, i = {FIG2_SLIP:g}")
    axes[1].set_title(f"Fig. 2b — W = {FIG2_LOAD:g} N, i = {FIG2_SLIP:g}")
    fig.tight_layout()
    save_figure(fig, out / "fig2_drawbar_pull_torque.png", dpi=120)

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for k, b in enumerate(widths):
        axes[0].plot(diameters, grid["steering_moment"][:, k], label=f"B = {b:.3f} m", **_style(k, len(diameters) // 6))
    axes[0].set_xlabel("wheel diameter D (m)")
    parts = ("shear", "longitudinal", "lateral_bulldozing", "lateral_friction")
    mid = len(diameters) // 2
    bottom = np.zeros(len(widths))
    for part in parts:
        values = grid[f"steering_moment_{part}"][mid]
        axes[1].bar(widths, values, bottom=bottom, width=0.8 * (widths[1] - widths[0]), label=part.replace("_", " "))
        bottom += values
    axes[1].set_xlabel(f"wheel width B (m), D = {diameters[mid]:.3f} m")
    for ax in axes:
        ax.set_ylabel("steering resistance moment M (N m)")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    # The stacked bars fill their panel: the legend goes beside it, where it hides none.
    axes[1].legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0)
    axes[0].set_title(f"Fig. 4 — W = {FIG2_LOAD:g} N, i = {FIG2_SLIP:g}, β = {YAW_DEG:g}°")
    axes[1].set_title("parts of M (Eqs. 16, 18, 21, 24)")
    fig.tight_layout()
    save_figure(fig, out / "fig4_steering_moment.png", dpi=120)


def _figure_samples(out: Path, smp, slips):
    plt = pyplot()
    labels = [f"{n}: B = {b:.2f}, D = {d:.2f} m (ζ = {b / d:.2f})" for n, (b, d) in SAMPLES.items()]
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    every = max(1, len(slips) // 6)
    for k, label in enumerate(labels):
        axes[0].plot(slips, smp["psi"][k], label=label, **_style(k, every))
        axes[1].plot(slips, smp["eta_s"][k], label=label, **_style(k, every))
    axes[0].axhline(0, color="k", lw=0.6)
    axes[0].set_ylabel("traction index Ψ (–)")
    axes[1].set_ylabel(r"steering index $\eta_s$ (–)")
    axes[0].set_title(f"Fig. 5 — W = {FIG5_LOAD:g} N, β = {YAW_DEG:g}°")
    for ax in axes:
        ax.set_xlabel("slip i (–)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    save_figure(fig, out / "fig5_indices_vs_slip.png", dpi=120)

    fig, ax = plt.subplots(figsize=(6.5, 4.4))
    for k, label in enumerate(labels):
        line, = ax.plot(slips, smp["chi"][k], label=label, **_style(k, every))
        j = int(np.nanargmax(smp["chi"][k]))
        ax.plot(slips[j], smp["chi"][k][j], "o", color=line.get_color(), ms=9, mec="k", zorder=3)
    ax.axvspan(*CLAIM7_WINDOW, color="0.9", label="claim 7 window")
    ax.set_xlabel("slip i (–)")
    ax.set_ylabel(r"comprehensive index $\chi = 0.7\Psi + 0.3\eta_s$ (–)")
    ax.set_title("Fig. 6 — large dots: maximum over slip")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    save_figure(fig, out / "fig6_chi_vs_slip.png", dpi=120)


def _figure_stresses(out: Path, soil: Soil, options: Options):
    plt = pyplot()
    wheel = Wheel(diameter=0.30, width=0.15)
    state = contact(wheel, soil, FIG2_LOAD, FIG2_SLIP, options)
    theta = np.linspace(float(state.theta_r), float(state.theta_f), 400)
    sigma, tau = rim_stresses(theta, state.theta_f, wheel, soil, FIG2_SLIP, options)
    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    ax.plot(np.degrees(theta), np.asarray(sigma) / 1e3, label="radial stress σ (Eqs. 3–4)")
    ax.plot(np.degrees(theta), np.asarray(tau) / 1e3, label="shear stress τ (Eqs. 5–7)")
    ax.axvline(np.degrees(float(state.theta_m)), color="0.5", ls="--", lw=0.8, label="θm (Eq. 1)")
    ax.set_xlabel("rim angle θ from bottom-dead-centre (deg)")
    ax.set_ylabel("stress (kPa)")
    ax.set_title(f"Contact stresses — D = 0.30 m, B = 0.15 m, W = {FIG2_LOAD:g} N, i = {FIG2_SLIP:g}")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, out / "contact_stress.png", dpi=120)


# --- report ---------------------------------------------------------------------------------

def _explain(claim: dict) -> str:
    e = claim["evidence"]
    i = claim["id"]
    if i in (1, 3):
        what = "P_D" if i == 1 else "T"
        unit = "N" if i == 1 else "N m"
        return (f"Along D: {'increases' if e['increases_with_D'] else 'does not increase'} on every column "
                f"(smallest step {e['smallest_step_along_D']:+.4g} {unit}). Along B: "
                f"{'increases' if e['increases_with_B'] else 'does not increase'} on every row "
                f"(smallest step {e['smallest_step_along_B']:+.4g} {unit}). {what} on the grid "
                f"(rows D = {e['grid']['diameters_m']} m, columns B = {e['grid']['widths_m']} m):\n\n"
                + _matrix(e["grid"]["values"]))
    if i == 2:
        return (f"At D = 0.30 m, B = 0.15 m: (D/W)·∂P_D/∂D = {e['D_over_W_dPD_dD']:.5g}, "
                f"(B/W)·∂P_D/∂B = {e['B_over_W_dPD_dB']:.5g} (autodiff).")
    if i == 4:
        return (f"{'Decreases' if e['decreases_with_D'] else 'Does not decrease'} along D on every column "
                f"(smallest decrease {e['smallest_decrease_along_D']:+.4g} N m; negative means it grows). "
                "M on the grid:\n\n" + _matrix(e["grid"]["values"]))
    if i == 5:
        rel = ", ".join(f"{100 * r:.0f} %" for r in e["relative_increase_B_0p10_to_0p20"])
        return (f"{'Increases' if e['increases_with_B'] else 'Does not increase'} along B on every row "
                f"(smallest step {e['smallest_increase_along_B']:+.4g} N m); from B = 0.10 to 0.20 m "
                f"M grows by {rel} for D = 0.25 … 0.35 m.")
    if i == 6:
        bad = [s for s, ok in zip(e["slips"], e["decreasing_at_slip"]) if not ok]
        rows = "\n".join(f"| {n} | {z:.3f} | " + " | ".join(f"{v:.4f}" for v in row) + " |"
                         for n, z, row in zip(e["samples"], e["width_diameter_ratios"], e["chi"]))
        head = "| sample | ζ | " + " | ".join(f"i={s:g}" for s in e["slips"]) + " |\n|" + "---|" * (len(e["slips"]) + 2)
        return (("χ decreases from sample I to V at every slip." if not bad else
                 f"χ does not decrease monotonically from I to V at slips {bad}.") + "\n\n" + head + "\n" + rows)
    if i == 7:
        best = ", ".join(f"{k}: {v:g}" for k, v in e["slip_of_maximum_chi"].items())
        return f"Slip of maximum χ over i = 0.01 … 0.60: {best} (window {e['window']})."
    raise KeyError(i)


def _matrix(values) -> str:
    head = "| D \\ B | " + " | ".join(f"{b:g}" for b in CLAIM_WIDTHS) + " |\n|" + "---|" * (len(CLAIM_WIDTHS) + 1)
    rows = "\n".join(f"| {d:g} | " + " | ".join(f"{v:.4g}" for v in row) + " |" for d, row in zip(CLAIM_DIAMETERS, values))
    return head + "\n" + rows


_DEPENDS = {
    1: "P_D = traction − R_B: the bulldozing term (Eqs. 11–12, factors at δ) grows with B and with sinkage, "
       "so the verdict along B hinges on bulldozing being subtracted and on the pressure law.",
    2: "Depends on the same bulldozing term; D lowers sinkage, B multiplies R_B.",
    3: "T = r²B∫τ: depends mainly on the pressure law through θf.",
    4: "M is dominated by the rim shear Mτ, which scales with r; the side-wall and longitudinal parts "
       "fall with sinkage. Depends on ξ, K_lateral (not in the paper) and the pressure law.",
    5: "All four parts grow with B; robust to the readings.",
    6: "Raw χ is dominated by η_s (two orders larger than Ψ), so this is mostly a steering statement.",
    7: "Depends on the slip power of Ψ and on Ψ's sign-preserving square; raw χ follows η_s, "
       "which changes with slip only through θf.",
}


def reproduce(out: Path, soil: Soil, options: Options = Options(), progress=None, extra_sections=(),
              inputs: str = "") -> dict:
    """Write figures, `claims.json` and `REPORT.md` into `out`; return the claims.

    **Arguments:**

    - `out`: output folder (created).
    - `soil`, `options`: the configuration (defaults: the paper's soil, docs/model.md's readings).
    - `progress`: a text stream for progress lines, or None.
    - `extra_sections`: callables `(out, soil, options) -> markdown` appended to the report
      (e.g. the optimal-design section).
    - `inputs`: where the soil and option values came from, one line for the report
      (`describe_inputs`), or "".

    **Returns:** `{"claims": [...], "variants": {name: {id: holds}}}`.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)

    def say(text):
        if progress is not None:
            print(text, file=progress, flush=True)

    fig_diameters = np.linspace(0.20, 0.40, 21)
    slips = np.asarray(CLAIM7_SLIPS)
    say("reproduce: evaluating the paper's grids (compiles once) ...")
    grids = _evaluate_sets({"geometry": _geometry_grid(CLAIM_DIAMETERS, CLAIM_WIDTHS, FIG2_LOAD, FIG2_SLIP),
                            "samples": _sample_grid(CLAIM7_SLIPS),
                            "figure": _geometry_grid(fig_diameters, CLAIM_WIDTHS, FIG2_LOAD, FIG2_SLIP)},
                           soil, options)
    claims = decide_claims(soil, options, grids)
    variants = {"reference": {c["id"]: c["holds"] for c in claims}}
    for name, change in VARIANTS.items():
        if name == "reference":
            continue
        say(f"reproduce: claims under {name} ...")
        variant = dataclasses.replace(options, **change)
        variants[name] = {c["id"]: c["holds"] for c in decide_claims(soil, variant)}
    say("reproduce: figures ...")
    _figure_geometry(out, grids["figure"], fig_diameters, np.asarray(CLAIM_WIDTHS))
    _figure_samples(out, grids["samples"], slips)
    _figure_stresses(out, soil, options)

    result = {"claims": claims, "variants": {k: {str(i): v for i, v in d.items()} for k, d in variants.items()}}
    write_text(out / "claims.json", json.dumps({"claims": claims}, indent=2) + "\n")
    sections = [section(out, soil, options) for section in extra_sections]
    write_text(out / "REPORT.md", _report(claims, variants, soil, options, sections, inputs))
    return result


def _report(claims, variants, soil: Soil, options: Options, sections, inputs: str = "") -> str:
    names = list(variants)
    lines = [
        "# Reproduction of Liu et al. (2012)",
        "",
        "Generated by `diffwheel reproduce`. The model is docs/model.md's reading of the paper; every verdict",
        "below is what the model computes on the stated grids, not what the paper reports.",
        "",
        "Configuration: soil "
        + ", ".join(f"{key} = {float(q.from_model(getattr(soil, q.name))):.6g}" for key, q in SOIL_QUANTITIES.items()
                    if getattr(soil, q.name) is not None)
        + f"; pressure = {options.pressure.name}, bulldozing = "
        f"{str(options.bulldozing).lower()}, θr = {OPTION_QUANTITIES['theta_r_deg'].from_model(float(options.theta_r)):g}°, ξ = {float(options.xi):g}, "
        f"A1 = {float(options.A1):g}, A2 = {float(options.A2):g}, slip power of Ψ = {options.psi_slip_power}.",
        "",
        *([f"Sources of these values: {inputs}.", ""] if inputs else []),
        "Grids: claims 1, 3, 4, 5 on D ∈ {0.25 … 0.35} m × B ∈ {0.10 … 0.20} m (5 × 5), W = 49 N, i = 0.3, β = 25°;",
        "claim 2 by autodiff at D = 0.30 m, B = 0.15 m; claims 6, 7 on the five Table 3 samples at W = 32.7 N.",
        "",
        "## Verdicts",
        "",
        "| # | claim | " + " | ".join(names) + " |",
        "|---|---|" + "---|" * len(names),
    ]
    for c in claims:
        cells = " | ".join("holds" if variants[n][c["id"]] else "**does not hold**" for n in names)
        lines.append(f"| {c['id']} | {c['claim']} | {cells} |")
    lines += ["", "Columns: the reference configuration, then one reading changed at a time: the printed Eq. 3",
              "pressure law, no bulldozing resistance in P_D, and (1 − i)¹ in Ψ.", ""]
    for c in claims:
        lines += [f"## Claim {c['id']}: {c['claim']} — {'holds' if c['holds'] else 'does not hold'}", "",
                  _explain(c), "", f"What it depends on: {_DEPENDS[c['id']]}", ""]
    lines += ["## Figures", "",
              "![Fig. 2](fig2_drawbar_pull_torque.png)", "", "![Fig. 4](fig4_steering_moment.png)", "",
              "![Fig. 5](fig5_indices_vs_slip.png)", "", "![Fig. 6](fig6_chi_vs_slip.png)", "",
              "![Contact stresses](contact_stress.png)", ""]
    for section in sections:
        lines += [section, ""]
    return "\n".join(lines)
