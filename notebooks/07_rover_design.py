# %% [markdown]
# # Designing the wheels of a lunar rover, robust to the soil
#
# A 6-wheel, 135 kg rover on the Moon must climb 3° on the `lunar-nominal` soil with
# motors of 30 N m per wheel (`examples/lunar_rover.toml`). We size its wheels — diameter,
# width, grouser height (24 grousers) — and the operating slip for the least energy per
# metre, first on the nominal soil, then robustly: the soil's friction angle and sinkage
# exponent are known only to ±2° and ±0.1 (one standard deviation), and the climb must
# succeed with probability 0.9 (CVaR chance constraints over soil samples, docs/design.md).
# What does robustness cost in energy per metre and wheel mass?

# %%
import dataclasses
import os
import tempfile
from pathlib import Path

import numpy as np

from diffwheel import enable_cache, optim, pyplot, save_figure
from diffwheel.optim import _mission as mission

enable_cache()  # compiled programs kept on disk: a second run of this notebook skips most of its compiling

OUT = Path(os.environ.get("DIFFWHEEL_NOTEBOOK_OUT", tempfile.mkdtemp()))
ROOT = Path(optim.__file__).resolve().parents[1]
spec = optim.load_rover(ROOT / "examples" / "lunar_rover.toml")
print(f"load per wheel on 3°: {float(spec.rover.load(np.radians(3.0))):.2f} N; uncertain: {spec.soil_keys}")

# %% [markdown]
# ## Nominal and robust designs
#
# The nominal design ignores the spread (the same file without `[soil_sd]`); the robust one
# averages the energy over 16 soil samples and asks the climb and torque limit to hold in
# their worst 10 % on average (CVaR at 0.9).

# %%
nominal_spec = dataclasses.replace(spec, soil_keys=(), soil_covariance=None)
# (Its one soil repeated 16 times: the robust problem's shapes, so one compiled solver serves both.)
nominal_problem = optim.MissionProblem(nominal_spec, "energy").tiled(16, 0.9)
nominal = optim.design(nominal_problem, starts=2)
robust_problem = optim.MissionProblem(spec, "energy", samples=16, confidence=0.9)
robust = optim.design(robust_problem, starts=2)
for name, result in (("nominal", nominal), ("robust", robust)):
    d = result.design
    print(f"{name}: D = {d['diameter']:.3f} m, B = {d['width']:.3f} m, h_g = {d['grouser_height'] * 1e3:.1f} mm, "
          f"slip = {d['slip']:.3f} ({result.status}); active: {', '.join(result.active_constraints)}")

# %% [markdown]
# ## What robustness costs, and what it buys
#
# Both designs on 1000 fresh soil samples (a seed the design never saw), and on the nominal soil.

# %%
fresh = optim.soil_samples(spec, 1000, seed=7)
rows = {}
for name, result, problem in (("nominal", nominal, nominal_problem), ("robust", robust, robust_problem)):
    metrics = mission.design_metrics(spec, problem, result.design)
    samples = mission.sample_metrics(spec, problem, result.design, fresh)
    rows[name] = (metrics, samples)
    print(f"{name}: nominal soil E = {metrics['energy_per_metre']:.1f} J/m, wheel mass "
          f"{metrics['wheel_mass']:.2f} kg, climbs {metrics['max_slope_deg']:.1f}°; fresh soils: mean E = "
          f"{samples['energy_per_metre'].mean():.1f} J/m, climbs 3° in "
          f"{100 * np.mean(samples['drawbar_pull_margin'] >= 0):.1f} %")
(mn, sn), (mr, sr) = rows["nominal"], rows["robust"]
print(f"robustness costs {mr['energy_per_metre'] - mn['energy_per_metre']:+.1f} J/m on the nominal soil "
      f"({100 * (mr['energy_per_metre'] / mn['energy_per_metre'] - 1):+.0f} %) and "
      f"{mr['wheel_mass'] - mn['wheel_mass']:+.2f} kg per wheel")

# %%
plt = pyplot()
fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
for name, (_, s) in rows.items():
    axes[0].hist(s["drawbar_pull_margin"], bins=50, alpha=0.6, label=name)
    axes[1].hist(s["energy_per_metre"], bins=50, alpha=0.6, label=name)
axes[0].axvline(0.0, color="k", lw=0.8)
axes[0].set_xlabel("drawbar-pull margin on 3°, N per wheel")
axes[1].set_xlabel("energy per metre, J/m")
axes[0].set_ylabel("fresh soil samples")
axes[0].legend()
fig.tight_layout()
save_figure(fig, OUT / "rover_robust_vs_nominal.png")
