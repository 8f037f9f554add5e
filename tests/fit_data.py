"""Synthetic wheel-test series for the fit's tests and benchmark: the SciPy reference
(`reference.py`, which shares no code with the model) at a soil unlike the presets, on
a grid of wheels, loads and slips, with seeded Gaussian noise. Reproducible: the same
arguments give the same numbers on every machine that runs the reference."""

from __future__ import annotations

import csv

import numpy as np
import reference as ref

# The paper's soil (liu2012) but for the six keys a calibration would fit: softer, more
# cohesive, a smaller friction angle, a larger shear modulus.
BASE = dict(ref.SOIL_TABLE1)
TRUTH_DEG = dict(n=0.9, kc=5.0e4, kphi=8.0e5, c=900.0, phi_deg=30.0, K=0.02)
KEYS = tuple(TRUTH_DEG)
# Two wheels (the widths separate kc from kphi), two loads (separate c from phi), five slips.
WHEELS = ((0.25, 0.08), (0.30, 0.20))
LOADS = (40.0, 80.0)
SLIPS = tuple(np.round(np.linspace(0.05, 0.6, 5), 4))
NOISE = dict(drawbar_pull=1.0, torque=0.1, sinkage=1.0e-3)   # N, N m, m
OUTPUTS = tuple(NOISE)


def reference_soil(truth_deg: dict = TRUTH_DEG) -> dict:
    soil = {**BASE, **{k: v for k, v in truth_deg.items() if k != "phi_deg"}}
    if "phi_deg" in truth_deg:
        soil["phi"] = np.radians(truth_deg["phi_deg"])
    return soil


def series(wheels=WHEELS, loads=LOADS, slips=SLIPS, truth_deg: dict = TRUTH_DEG) -> dict:
    """Noise-free columns {diameter, width, load, slip, drawbar_pull, torque, sinkage}."""
    soil = reference_soil(truth_deg)
    rows = []
    for diameter, width in wheels:
        for load in loads:
            for slip in slips:
                r = ref.rolling(diameter, width, load, float(slip), soil)
                rows.append((diameter, width, load, float(slip), *(r[k] for k in OUTPUTS)))
    rows = np.array(rows)
    return dict(zip(("diameter", "width", "load", "slip", *OUTPUTS), rows.T))


def noisy(clean: dict, seed: int, noise: dict = NOISE, with_sd: bool = False) -> dict:
    """`clean` with N(0, noise²) added to each output (seeded); with `with_sd`, the
    `<output>_sd` columns too."""
    rng = np.random.default_rng(seed)
    out = dict(clean)
    for k in OUTPUTS:
        out[k] = clean[k] + noise[k] * rng.standard_normal(len(clean[k]))
        if with_sd:
            out[f"{k}_sd"] = np.full(len(clean[k]), noise[k])
    return out


def write_csv(path, columns: dict) -> None:
    """The columns as a CSV file, full precision."""
    names = list(columns)
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(names)
        for row in zip(*(columns[k] for k in names)):
            writer.writerow([repr(float(v)) for v in row])
