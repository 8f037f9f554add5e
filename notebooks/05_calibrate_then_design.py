# %% [markdown]
# # Calibrate the soil to wheel tests, then design on it — with error bars
#
# A design is only as good as its soil parameters. Here a single-wheel test series
# (drawbar pull, torque and sinkage against slip, two wheels, two loads) calibrates the
# soil with `dw.fit`: weighted least squares with the model's exact Jacobian, standard
# errors and correlations from the Gauss–Newton covariance, a shear-box prior on φ, and
# the directions the tests cannot determine named. The calibrated soil then goes to the
# wheel optimiser, and the fitted covariance Σ is carried to the optimal design through
# the optimum's sensitivity G = d(D*, B*, slip*)/d(soil): Cov(design*) ≈ G Σ Gᵀ.

# %%
import math
import os
import tempfile
from pathlib import Path

import numpy as np

import diffwheel as dw
from diffwheel import optim

dw.enable_cache()  # compiled programs kept on disk: a second run of this notebook skips most of its compiling

OUT = Path(os.environ.get("DIFFWHEEL_NOTEBOOK_OUT", tempfile.mkdtemp()))

# %% [markdown]
# ## A test series
#
# Synthetic here, so that the truth is known: the Ishigami et al. (2007) lunar simulant,
# measured with Gaussian noise of 0.5 N, 0.05 N m and 0.5 mm. A rig's CSV file with the
# same columns goes to `dw.fit` (or `diffwheel fit`) as it is.

# %%
truth = dw.soil_preset("ishigami2007-simulant")
noise = {"drawbar_pull": 0.5, "torque": 0.05, "sinkage": 5e-4}
rng = np.random.default_rng(2012)
columns = {k: [] for k in ("diameter", "width", "load", "slip", *noise)}
for diameter, width in ((0.25, 0.10), (0.30, 0.15)):
    for load in (30.0, 60.0):
        for slip in np.linspace(0.05, 0.6, 6):
            out = dw.rolling_performance(dw.Wheel(diameter=diameter, width=width), truth, load, slip)
            for key, value in (("diameter", diameter), ("width", width), ("load", load), ("slip", slip)):
                columns[key].append(value)
            for key, sd in noise.items():
                columns[key].append(float(getattr(out, key)) + sd * rng.standard_normal())
columns = {k: np.array(v) for k, v in columns.items()}
print(len(columns["slip"]), "rows,", 3 * len(columns["slip"]), "measured values")

# %% [markdown]
# ## Calibration
#
# Six soil parameters from the paper's soil as the start, a shear-box prior
# φ = 37 ± 1.5°. The noise of each output is estimated from its residuals.

# %%
keys = ("n", "kc", "kphi", "c", "phi_deg", "K")
fitted = dw.fit(columns, keys, priors={"phi_deg": (37.0, 1.5)})
truth_values = dict(zip(keys, dw.soil_vector(truth, keys)))
for k in keys:
    v, s = fitted.values[k], fitted.stderr[k]
    print(f"{k:8s} {v:12.5g} ± {s:<10.3g} (truth {truth_values[k]:.5g}, {abs(v - truth_values[k]) / s:.1f} σ away)")
print("converged:", fitted.converged)
print("residual RMS / range:", {k: round(r["rms_relative"], 4) for k, r in fitted.residuals.items()})
print("not determined:", fitted.unidentifiable or "nothing")
fitted.write(OUT / "calibration")

# %% [markdown]
# `calibration/fit.png` shows the measurements against the fitted curves with ±2σ bands;
# `calibration/soil.toml` is a soil file for every command (`--soil calibration/soil.toml`).
#
# ## The optimal wheel on the calibrated soil

# %%
problem = optim.DesignProblem(load=40.0, diameter_range=(0.15, 0.5), width_range=(0.05, 0.3),
                              slip_range=(0.05, 0.6), max_torque=2.5, max_sinkage=0.02, soil=fitted.soil)
design = optim.optimise(problem)
print(design.design, "active:", design.active_constraints, "converged:", design.converged)

# %% [markdown]
# ## Propagating the calibration's uncertainty to the design
#
# `design_sensitivity` differentiates the optimum through its KKT conditions (per unit of
# each parameter, φ per degree, as the fit reports it). With G its rows for D*, B* and
# slip* and Σ the fitted covariance, Cov(D*, B*, slip*) ≈ G Σ Gᵀ — valid while the
# active set stays the same.

# %%
sensitivity = optim.design_sensitivity(problem, design)
variables = ("diameter", "width", "slip")
G = np.array([[sensitivity[v][k] for k in keys] for v in variables])
cov = G @ fitted.covariance @ G.T
error = np.sqrt(np.diag(cov))
for v, e in zip(variables, error):
    print(f"{v}* = {design.design[v]:.4g} ± {e:.2g} (1σ)")
# Which parameters' uncertainty moves each design variable most.
for i, v in enumerate(variables):
    share = {k: (G[i, j] ** 2) * fitted.covariance[j, j] for j, k in enumerate(keys)}
    top = max(share, key=share.get)
    print(f"{v}*: mostly from {top}")

# %%
plt = dw.pyplot()
fig, ax = plt.subplots(figsize=(5.5, 3.2))
labels = ["D* (m)", "B* (m)", "slip*"]
values = [design.design[v] for v in variables]
ax.bar(labels, values, yerr=2 * error, capsize=6, color=["#4c72b0", "#55a868", "#c44e52"], alpha=0.8)
ax.set_title("optimal wheel on the calibrated soil, ±2σ from the fit")
ax.grid(axis="y", alpha=0.3)
dw.save_figure(fig, OUT / "design_error_bars.png", dpi=120)
assert all(math.isfinite(e) for e in error)

# %% [markdown]
# D* sits on its upper bound, where no soil parameter moves it; B* and slip* move. The
# width's uncertainty comes mostly from kc, which these tests barely determine (the fit
# says so: at the widths tested, kc/B is small beside kφ). A wheel narrower than any
# tested one leans on exactly that term, so the next test to run is one with another
# width — the calibration, the design and its error bars say where the data are thin.
