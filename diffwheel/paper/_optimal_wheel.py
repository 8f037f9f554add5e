"""The χ-optimal wheel in the paper's setting, as a section of `diffwheel reproduce`."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

import diffwheel as dw
from diffwheel.optim import DesignProblem, optimise, plot_design_path

from ._reproduce import CLAIM7_SLIPS, FIG5_LOAD, SAMPLES, YAW_DEG, _sample_grid

DIAMETER_BOX = (0.27, 0.33)
WIDTH_BOX = (0.12, 0.18)
SLIP_BOX = (0.01, 0.60)
TORQUE_REFERENCE = ("III", 0.20)  # the torque limit is this sample's torque at this slip


def paper_design_problem(soil: dw.Soil, options: dw.Options) -> DesignProblem:
    """W = 32.7 N, D and B boxes spanning the Table 3 samples, slip 0.01–0.60, and a
    torque limit equal to sample III's driving torque at 20 % slip."""
    width, diameter = SAMPLES[TORQUE_REFERENCE[0]]
    yaw = dw.OPERATING_QUANTITIES["yaw_deg"].to_model(YAW_DEG, math)
    limit = dw.evaluate(dw.Wheel(diameter=diameter, width=width), soil, FIG5_LOAD, TORQUE_REFERENCE[1],
                              yaw, options).rolling.torque
    return DesignProblem(FIG5_LOAD, DIAMETER_BOX, WIDTH_BOX, SLIP_BOX, max_torque=float(limit), soil=soil,
                         options=options, yaw=yaw)


def _drawbar_pull_sentence(pull: float) -> str:
    """The optimum's drawbar pull in words; a negative one is said to be so."""
    if pull >= 0:
        return f"Its drawbar pull is {pull:.4f} N."
    return (f"Its drawbar pull is {pull:.4f} N < 0: this wheel cannot propel itself at this slip (no drawbar-pull "
            "constraint is stated here; `diffwheel optimise --min-drawbar-pull` asks for a wheel that drives).")


def optimal_wheel_section(out: Path, soil: dw.Soil, options: dw.Options) -> str:
    """Optimise, draw `fig_optimal_wheel.png` and return the report section (Markdown)."""
    problem = paper_design_problem(soil, options)
    result = optimise(problem)
    plot_design_path(problem, result, Path(out) / "fig_optimal_wheel.png")
    limit = float(problem.max_torque)
    rows = []
    slips = np.asarray(CLAIM7_SLIPS)
    grid = dw.evaluate_many(_sample_grid(CLAIM7_SLIPS), soil, options)
    for s, (name, (b, d)) in enumerate(SAMPLES.items()):
        k = int(np.nanargmax(grid["chi"][s]))
        chi, torque = grid["chi"][s], grid["torque"][s, k]
        rows.append(f"| {name} | {d:.3f} | {b:.3f} | {slips[k]:.2f} | {chi[k]:.4f} | {torque:.4f} | "
                    f"{'yes' if torque <= limit * (1 + 1e-9) else 'no'} |")
    d = result.design
    o = result.outputs
    rows.append(f"| **optimum** | {d['diameter']:.4f} | {d['width']:.4f} | {d['slip']:.3f} | {o['chi']:.4f} | "
                f"{o['torque']:.4f} | yes |")
    return "\n".join([
        "## The χ-optimal wheel in the paper's setting",
        "",
        f"W = {FIG5_LOAD:g} N, β = {YAW_DEG:g}°, D ∈ {list(DIAMETER_BOX)} m, B ∈ {list(WIDTH_BOX)} m, "
        f"slip ∈ {list(SLIP_BOX)}, driving torque ≤ {limit:.4f} N m (sample {TORQUE_REFERENCE[0]}'s torque at "
        f"{TORQUE_REFERENCE[1]:.0%} slip). Found by `optim.optimise` (16 starts, augmented-Lagrangian L-BFGS): "
        f"{'converged' if result.converged else 'NOT converged'}, KKT residual {result.kkt_residual:.1e}, "
        f"active: {', '.join(result.active_constraints) or 'none'}. {_drawbar_pull_sentence(o['drawbar_pull'])}",
        "",
        "Samples at their own best slip (of 0.01 … 0.60), against the optimum:",
        "",
        "| wheel | D (m) | B (m) | slip | χ | T (N m) | within the torque limit |",
        "|---|---|---|---|---|---|---|",
        *rows,
        "",
        "![χ-optimal wheel](fig_optimal_wheel.png)",
    ])
