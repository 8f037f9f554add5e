# %% [markdown]
# # Reproducing Liu et al. (2012) with diffwheel
#
# The paper models a rigid lunar-rover wheel on sand: Wong–Reece stresses under a rolling
# wheel (Eqs. 1–12), the steering resistance moment of a wheel yawing in place
# (Eqs. 13–26), and three dimensionless indices Ψ, η_s and χ (Table 2, Eq. 27).
# This notebook evaluates the model at the paper's operating points, reproduces its
# figures and decides its seven claims. Run it as a script (`python notebooks/01_reproduce_paper.py`)
# or open it with jupytext.

# %%
import math
import os
import tempfile
from pathlib import Path

import diffwheel as dw
from diffwheel import paper

dw.enable_cache()  # compiled programs kept on disk: a second run of this notebook skips most of its compiling

OUT = Path(os.environ.get("DIFFWHEEL_NOTEBOOK_OUT", tempfile.mkdtemp()))

# %% [markdown]
# ## The paper's soil and how its misprints are read
#
# `soil_preset()` is Table 1 completed with the values the paper leaves out (docs/model.md):
# the shear modulus K, the θm coefficients c1, c2 and the unit weight γ.

# %%
soil = dw.soil_preset()
preset = dw.PRESETS["liu2012"]
print(preset.source)
print("assumed:", preset.assumed)

# %% [markdown]
# Eq. 3 as printed, (kc + kφB)(D/2B)^n, is dimensionally inconsistent with Table 1's
# units; the reference reading is Bekker's (kc/B + kφ)r^n. At the paper's point the printed
# form is stiffer, so the wheel sinks less:

# %%
wheel = dw.Wheel(diameter=0.30, width=0.15)
yaw = math.radians(25.0)
for pressure in ("bekker", "paper"):
    out = dw.evaluate(wheel, soil, 49.0, 0.3, yaw, dw.Options(pressure=pressure))
    print(f"{pressure:>6}: sinkage {float(out.rolling.sinkage) * 1e3:.2f} mm, "
          f"P_D {float(out.rolling.drawbar_pull):+.3f} N, T {float(out.rolling.torque):.3f} N m, "
          f"M {float(out.steering.total):.3f} N m")

# %% [markdown]
# The drawbar pull at the paper's point is negative: the bulldozing resistance
# (Eqs. 11–12) exceeds the net traction. Ψ uses the sign-preserving square s(x) = x|x|,
# so such a wheel scores a negative traction index rather than a positive one.

# %%
out = dw.evaluate(wheel, soil, 49.0, 0.3, yaw)
print("bulldozing resistance R_B =", float(out.rolling.bulldozing_resistance), "N")
print("Psi =", float(out.psi), " eta_s =", float(out.eta_s), " chi =", float(out.chi))

# %% [markdown]
# ## Figures and claims
#
# `reproduce` evaluates every grid in one vmapped, compiled call, writes the figures and
# decides each claim on fixed grids; the verdict is what the model computes.

# %%
result = paper.reproduce(OUT, soil)
for claim in result["claims"]:
    print(f"claim {claim['id']}: {'holds' if claim['holds'] else 'does NOT hold'} — {claim['claim']}")

# %% [markdown]
# How the verdicts change when one reading of the paper changes:

# %%
for name, verdicts in result["variants"].items():
    print(f"{name:>18}: " + " ".join(f"{i}:{'Y' if v else 'n'}" for i, v in verdicts.items()))
print("figures and REPORT.md in", OUT)
