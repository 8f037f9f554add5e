"""The mission trade-off (energy per metre, wheel mass, climbable slope) and the report
of a mission design."""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import equinox as eqx
import numpy as np

import diffwheel as dw
from diffwheel import ParameterError
from diffwheel.model import display_unit

from ._defaults import MISSION_CONFIDENCE
from ._mission import (
    METRIC_QUANTITIES,
    MissionProblem,
    design,
    design_metrics,
    design_together,
    designs_metrics,
    distribution,
    sample_metrics,
)
from ._rover import RoverSpec, soil_samples
from ._solver import FEASIBILITY_TOLERANCE, KKT_TOLERANCE

# A point of the front is done at the tolerances that make it "converged": the stricter
# targets of a single design (`_solver.TARGETS`) make its several starts agree far below
# them, which a front of one start a problem, read at its printed digits, does not use.
_FRONT_TARGETS = (FEASIBILITY_TOLERANCE, KKT_TOLERANCE)

# Soil samples the report's distributions are drawn from, independent of the design's.
REPORT_SAMPLES = 1000
_REPORT_SEED = 12345


def weight_grid(points: int) -> np.ndarray:
    """Weights (w_E, w_m, w_α) on the simplex with `points` values per side (each row sums
    to 1), consecutive rows neighbours."""
    if points < 2:
        raise ParameterError(f"points must be an integer >= 2, got {points}")
    steps = np.linspace(0.0, 1.0, points)
    rows = []
    for j, a in enumerate(steps):
        bs = [b for b in steps if a + b <= 1.0 + 1e-12]
        # A snake: each row of the simplex runs the other way, so that consecutive weights
        # are neighbours (warm starts along the front).
        rows += [(a, b, 1.0 - a - b) for b in (bs if j % 2 == 0 else bs[::-1])]
    return np.clip(np.array(rows), 0.0, 1.0)


def default_groups(problems: int) -> int:
    """The threads `mission_front` splits `problems` over by default: one a usable core,
    with at least 4 problems a group (a choice, so that a group stays a batch; only two
    groups on two cores were measured, `benchmarks/rover_pareto.py`)."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    return max(1, min(cores, problems // 4))


def mission_front(spec: RoverSpec, weights: np.ndarray, samples: int = 1, confidence: float = MISSION_CONFIDENCE, starts: int = 4,
                  progress=None, warm: bool = True, mass_levels: int = 0, together: bool = True,
                  hessian: str = "differences", groups: int | None = None, **solver) -> list[dict]:
    """The trade-off of energy per metre, wheel mass and climbable slope: a weighted-sum
    sweep, then an ε-constraint sweep where weighted sums cannot reach.

    For each row of `weights`, minimise w_E E/E₀ + w_m m/m₀ − w_α α/α₀ under the mission's
    constraints (E₀, m₀, α₀: the box centre's values). A weighted sum finds only the convex
    hull's part of the front; the energy–mass trade between a light and a heavy wheel is
    not convex, so then, for `mass_levels` wheel-mass limits evenly between the weighted
    front's lightest and heaviest designs, minimise E under the limit (an ε-constraint).
    One compiled solver for all.

    **Arguments:**

    - `spec`: the rover; `weights`: (k, 3) rows (`weight_grid`).
    - `samples`, `confidence`: as `MissionProblem`; `starts`, `solver`: as `design`.
    - `together`: solve the weighted sums together in one vmapped program a group of
      `groups`, then the ε-constraints likewise (`design_together`), each ε-constraint's
      first start between the weighted-sum designs that bracket its limit in mass, with the
      lighter one's multipliers and penalty (`_epsilon_start`; one that does not converge
      so is solved again with the first penalty). Else one problem after another, each
      from the previous one's design and multipliers when `warm` (the front is continuous
      in the weights and limits).
    - `mass_levels`: how many ε-constraint designs (0: the weighted sums only).
    - `hessian`, `groups` (with `together`): the inner solve's Hessian, "differences" (at
      every step) or "quasi-newton" (by differences at each inner solve's first step, then
      damped BFGS: fewer evaluations, but a matrix learnt along the path may lead a
      start into another basin than Newton's, so it is not the default; docs/design.md);
      and how many threads the problems are split over (None: one a usable core, at
      least 4 problems a group; `design_together`). The groups change no
      design beyond the solver's tolerances: each problem's iterations are its own.

    **Returns:** one dict a problem: the weights, the wheel-mass limit (None for a weighted
    sum), the design, its nominal metrics, status, model evaluations.
    """
    base = MissionProblem(spec, "weighted", samples=samples, confidence=confidence)
    centre = {v: float(0.5 * (lo + hi)) for v, lo, hi in zip(base.variables, base.lower, base.upper)}
    centre.setdefault("grouser_height", 0.0)
    m0 = design_metrics(spec, base, centre)
    scales = (max(m0["energy_per_metre"], 1e-9), max(m0["wheel_mass"], 1e-9), max(METRIC_QUANTITIES["max_slope_deg"].to_model(m0["max_slope_deg"]), 1e-3))
    weights = np.atleast_2d(weights)

    # Every problem has the ε-constraints (absent ones inactive): one compiled solver. The
    # problems differ in their weights and mass limit alone, set on one template (its soil
    # samples drawn once).
    template = MissionProblem(spec, "weighted", samples=samples, confidence=confidence, scales=scales, epsilon=True)

    def problem(w, max_wheel_mass=None):
        limit = template.max_wheel_mass if max_wheel_mass is None else np.float64(max_wheel_mass)
        return eqx.tree_at(lambda p: (p.weights, p.max_wheel_mass), template, (np.asarray(w, np.float64), limit))

    def row(w, max_wheel_mass, p, result, metrics=None):
        metrics = design_metrics(spec, p, result.design) if metrics is None else metrics
        out = {"weights": [float(v) for v in w], "max_wheel_mass": max_wheel_mass, **result.design,
               **metrics, "status": result.status,
               "converged": result.converged, "evaluations": result.evaluations}
        if progress is not None:
            limit = "" if max_wheel_mass is None else f", wheel mass <= {max_wheel_mass:.4g} kg"
            print(f"design: weights {np.round(w, 3).tolist()}{limit}: E = {out['energy_per_metre']:.4g} J/m, wheel "
                  f"mass {out['wheel_mass']:.4g} kg, slope {out['max_slope_deg']:.4g} deg ({result.status})",
                  file=progress, flush=True)
        return out

    def levels_of(masses):
        return np.linspace(min(masses), max(masses), mass_levels + 2)[1:-1][::-1]

    if together:
        if groups is None:
            groups = default_groups(max(len(weights), mass_levels))
        # One width for both sweeps: one compiled program.
        width = max(len(weights), mass_levels)
        solver = dict(solver, hessian=hessian, groups=groups, width=width, targets=_FRONT_TARGETS)
        problems = [problem(w) for w in weights]
        results = design_together(problems, starts=starts, **solver)
        # The designs' metrics in one call a program, not one call a design.
        metrics = designs_metrics(spec, base, [r.design for r in results], width)
        front = [row(w, None, p, r, m) for w, p, r, m in zip(weights, problems, results, metrics)]
        found = [(f, r) for f, r in zip(front, results) if r.status != "infeasible"]
        if mass_levels and found:
            levels = levels_of([f["wheel_mass"] for f, _ in found])
            eps = [problem((1.0, 0.0, 0.0), float(level)) for level in levels]
            warm_starts = [_epsilon_start(found, level, scales[0], eps[0].variables) for level in levels]
            # The ε-starts carry their weighted-sum neighbour's penalty μ with its λ: they
            # begin near feasibility, and a penalty reset to its first value lets the inner
            # solve trade that feasibility away before μ has grown back. A problem that does
            # not converge so is solved again with the first penalty, as a cold multiplier
            # loop would be.
            results = design_together(eps, starts=starts, warm=warm_starts, warm_penalty=True, **solver)
            again = [k for k, r in enumerate(results) if r.status != "converged"]
            if again:
                retried = design_together([eps[k] for k in again], starts=starts,
                                          warm=[warm_starts[k] for k in again], **solver)
                for k, r in zip(again, retried):
                    results[k] = _better(results[k], r)
            metrics = designs_metrics(spec, base, [r.design for r in results], width)
            front += [row((1.0, 0.0, 0.0), float(level), p, r, m) for level, p, r, m in zip(levels, eps, results, metrics)]
        return front
    front, previous = [], None

    def solve(w, max_wheel_mass=None):
        nonlocal previous
        p = problem(w, max_wheel_mass)
        result = design(p, starts=starts, warm=previous if warm else None, **solver)
        if result.status != "infeasible":
            previous = result
        front.append(row(w, max_wheel_mass, p, result))
        return result

    results = [solve(w) for w in weights]
    found = [(f, r) for f, r in zip(front, results) if r.status != "infeasible"]
    if mass_levels and found:
        previous = min(found, key=lambda pair: pair[0]["energy_per_metre"])[1]
        for level in levels_of([f["wheel_mass"] for f, _ in found]):
            solve((1.0, 0.0, 0.0), float(level))
    return front


def _better(a, b):
    """Of two `MissionDesign`s of one problem, the converged one, else the feasible one,
    else `a`; both converged or both feasible: the better objective (`objective` is as
    maximised). Both tries' evaluations are counted in the one returned."""
    rank = {"converged": 0, "not converged": 1, "infeasible": 2}
    best = min((a, b), key=lambda r: (rank[r.status], -r.objective if r.status != "infeasible" else 0.0))
    return dataclasses.replace(best, evaluations=a.evaluations + b.evaluations)


def _epsilon_start(found: list, level: float, energy_scale: float, variables: tuple):
    """The warm start of the ε-constraint problem "min E, wheel mass <= `level`" from the
    weighted-sum designs `found` ((row, MissionDesign) pairs).

    The energy-minimising design among those within the limit is the answer when the
    limit does not bind; when it binds, the answer lies on the mass–energy trade between
    the two designs that bracket the limit in mass, the lighter of them the least-energy
    design under the limit, so that the start is their interpolation to the limit's mass
    (in the design variables), and the limit's multiplier the secant slope of that trade,
    −dE/dm · m_lim / E₀ (the merit's unit, E/E₀ a unit g of the scaled limit m/m_lim − 1).
    The other multipliers are the lighter design's."""
    under = [(f, r) for f, r in found if f["wheel_mass"] <= level]
    over = [(f, r) for f, r in found if f["wheel_mass"] > level]
    if not under:
        f, r = min(found, key=lambda pair: pair[0]["wheel_mass"])
        return r
    f_lo, r_lo = min(under, key=lambda pair: pair[0]["energy_per_metre"])
    cheaper = [(f, r) for f, r in over if f["energy_per_metre"] < f_lo["energy_per_metre"]]
    if not cheaper:
        return r_lo   # the limit does not bind
    f_hi, r_hi = min(cheaper, key=lambda pair: pair[0]["wheel_mass"])
    t = (level - f_lo["wheel_mass"]) / (f_hi["wheel_mass"] - f_lo["wheel_mass"])
    design = {v: (1.0 - t) * r_lo.design[v] + t * r_hi.design[v] for v in variables}
    slope = (f_hi["energy_per_metre"] - f_lo["energy_per_metre"]) / (f_hi["wheel_mass"] - f_lo["wheel_mass"])
    multipliers = np.array(r_lo.multipliers, np.float64)
    multipliers[-1] = max(-slope * level / energy_scale, 0.0)
    return dataclasses.replace(r_lo, design={**r_lo.design, **design}, multipliers=multipliers)


def energy_slope_map(spec: RoverSpec, problem: MissionProblem, d: dict, points: int = 25):
    """Energy per metre and climbable slope of designs over the (D, B) box, the other
    variables at `d`'s values (nominal soil): for the report's map."""
    import jax
    import jax.numpy as jnp


    lo, hi = np.asarray(problem.lower), np.asarray(problem.upper)
    D, B = np.meshgrid(np.linspace(lo[0], hi[0], points), np.linspace(lo[1], hi[1], points))
    soils = jax.tree.map(lambda v: jnp.asarray(v)[None], spec.soil)
    energy, slope = np.empty_like(D), np.empty_like(D)
    for idx in np.ndindex(D.shape):
        x = dict(d, diameter=float(D[idx]), width=float(B[idx]))
        s = sample_metrics(spec, problem, x, soils)
        energy[idx], slope[idx] = s["energy_per_metre"][0], s["max_slope_deg"][0]
    return D, B, energy, slope


# The quantities of the report's table, in its order: the design, then its metrics.
REPORT_QUANTITIES = {q.key: q for q in (
    *(dw.WHEEL_QUANTITIES[k] for k in ("diameter", "width", "grouser_height")), dw.OPERATING_QUANTITIES["slip"],
    *(METRIC_QUANTITIES[k] for k in ("energy_per_metre", "drawbar_pull_margin", "max_slope_deg", "wheel_mass")),
    dw.OUTPUT_QUANTITIES["torque"], METRIC_QUANTITIES["point_turn_moment"],
)}
# The axes of the distributions figure: each sampled quantity with its unit.
SAMPLE_LABELS = {k: f"{name}, {display_unit(REPORT_QUANTITIES[k].unit)}" for k, name in (
    ("energy_per_metre", "energy per metre"), ("drawbar_pull_margin", "drawbar-pull margin"),
    ("torque", "driving torque"), ("max_slope_deg", "climbable slope"))}


def write_report(out: str | Path, spec: RoverSpec, problem: MissionProblem, summary: dict, samples: dict,
                 front: list | None = None) -> list[str]:
    """REPORT.md, design_map.png and distributions.png (and pareto.png) into `out`.

    **Returns:** the names of the files written.
    """
    from diffwheel import pyplot, save_figure, write_text

    out = Path(out)
    out.mkdir(exist_ok=True)
    plt = pyplot()
    d = summary
    D, B, energy, slope = energy_slope_map(spec, problem, d, points=9)
    fig, ax = plt.subplots(figsize=(6, 4.5))
    cs = ax.contourf(D, B, energy, levels=15, cmap="viridis")
    fig.colorbar(cs, ax=ax, label="energy per metre, J/m (nominal soil)")
    cl = ax.contour(D, B, slope, levels=8, colors="w", linewidths=0.8)
    ax.clabel(cl, fmt="%.0f°", fontsize=8)
    ax.plot([d["diameter"]], [d["width"]], "r*", ms=14, label="design")
    ax.set_xlabel("diameter D, m")
    ax.set_ylabel("width B, m")
    ax.set_title(f"slip {d['slip']:.3g}, grousers {d['grouser_height'] * 1e3:.3g} mm: climbable slope (white)")
    ax.legend(loc="lower right")
    save_figure(fig, out / "design_map.png")
    plt.close(fig)
    files = ["REPORT.md", "design_map.png"]
    if samples:
        fig, axes = plt.subplots(1, len(samples), figsize=(3.2 * len(samples), 3))
        for ax, (k, v) in zip(np.atleast_1d(axes), samples.items()):
            ax.hist(v, bins=40, color="C0")
            ax.set_xlabel(SAMPLE_LABELS.get(k, k.replace("_", " ")))
        np.atleast_1d(axes)[0].set_ylabel("soil samples")
        fig.suptitle("The design over fresh soil samples", fontsize=10)
        fig.tight_layout()
        save_figure(fig, out / "distributions.png")
        plt.close(fig)
        files.append("distributions.png")
    if front:
        fig, ax = plt.subplots(figsize=(6, 4.5))
        sc = ax.scatter([p["wheel_mass"] for p in front], [p["energy_per_metre"] for p in front],
                        c=[p["max_slope_deg"] for p in front], cmap="plasma")
        fig.colorbar(sc, ax=ax, label="climbable slope, deg")
        ax.set_xlabel("wheel mass, kg")
        ax.set_ylabel("energy per metre, J/m (nominal soil)")
        ax.set_title(f"Front of energy, wheel mass and climbable slope ({len(front)} designs)", fontsize=10)
        fig.tight_layout()
        save_figure(fig, out / "pareto.png")
        plt.close(fig)
        files.append("pareto.png")
    lines = ["# Mission wheel design", "", f"Rover file: `{spec.source}`.", "",
             "| quantity | value |", "|---|---|"]
    units = {k: display_unit(q.unit) for k, q in REPORT_QUANTITIES.items()}
    for k, unit in units.items():
        if k in d:
            lines.append(f"| {k} | {d[k]:.6g} {unit} |")
    lines += ["", f"Active constraints: {', '.join(d['active_constraints']) or 'none'}. Status: {d['status']}.", ""]
    if d.get("distribution"):
        lines += [f"Under {len(next(iter(samples.values())))} fresh soil samples:", "",
                  "| metric | mean | p05 | p95 |", "|---|---|---|---|"]
        lines += [f"| {k} | {v['mean']:.4g} | {v['p05']:.4g} | {v['p95']:.4g} |" for k, v in d["distribution"].items()]
        lines += ["", f"Fraction of samples with a drawbar-pull margin >= 0: {d['margin_coverage']:.3f}.", ""]
    lines += ["![design on the energy–slope map](design_map.png)", ""]
    if samples:
        lines += ["![metric distributions](distributions.png)", ""]
    if front:
        lines += ["![trade-off](pareto.png)", ""]
    write_text(out / "REPORT.md", "\n".join(lines) + "\n")
    return files


def report_samples(spec: RoverSpec, problem: MissionProblem, d: dict) -> dict:
    """Per-sample metrics of design `d` over REPORT_SAMPLES fresh soils (empty without
    uncertainty)."""
    if not spec.uncertain:
        return {}
    return sample_metrics(spec, problem, d, soil_samples(spec, REPORT_SAMPLES, seed=_REPORT_SEED))


def summary_distribution(samples: dict) -> dict:
    return distribution(samples) if samples else {}
