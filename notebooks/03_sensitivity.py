# %% [markdown]
# # Sensitivity, and what it means for a design
#
# Which soil parameters matter most — and if the soil is softer than assumed, how should
# the wheel change? `diffwheel.sensitivity` gives the gradient and the elasticity of every
# output with respect to every input in one reverse-mode pass; `optim.design_sensitivity`
# differentiates the optimal design itself through its KKT conditions.

# %%
import math
import os
import tempfile
from pathlib import Path

import diffwheel as dw
from diffwheel import optim
from diffwheel.analysis._sensitivity import ranked_inputs, sensitivity_report

dw.enable_cache()  # compiled programs kept on disk: a second run of this notebook skips most of its compiling

OUT = Path(os.environ.get("DIFFWHEEL_NOTEBOOK_OUT", tempfile.mkdtemp()))

# %% [markdown]
# ## Sensitivity at one operating point
#
# The elasticity (x/|y|)·∂y/∂x is the % change of an output per % change of an input.

# %%
soil = dw.soil_preset()
table = dw.sensitivity(dw.Wheel(diameter=0.30, width=0.15), soil, 49.0, 0.3, math.radians(25.0))
for output in ("chi", "drawbar_pull", "sinkage"):
    print(output, [(k, round(e, 3)) for k, e in ranked_inputs(table, output)[:4]])
sensitivity_report(table, OUT / "sensitivity", "Paper's wheel, W = 49 N, i = 0.3.")

# %% [markdown]
# The sinkage exponent n dominates almost everything: the stress law is a power of n, and
# Table 1 gives n to four digits without an uncertainty. A 1 % error in n moves χ by
# several per cent — more than a 1 % change of the wheel diameter.
#
# ## Sensitivity of the optimal wheel

# %%
problem = optim.DesignProblem(load=32.7, diameter_range=(0.2, 0.4), width_range=(0.1, 0.2),
                              slip_range=(0.05, 0.6), max_torque=1.5)
result = optim.optimise(problem)
design = optim.design_sensitivity(problem, result)
print("optimum:", result.design, "active:", result.active_constraints)
for parameter in ("n", "kphi", "K", "phi_deg", "max_torque"):
    print(f"d slip*/d {parameter} = {design['slip'][parameter]:+.4g},  d chi*/d {parameter} = "
          f"{design['objective'][parameter]:+.4g}")

# %% [markdown]
# D* and B* sit on their bounds, so they do not move; the torque limit fixes the slip.
# A larger K (a soil that needs more shear displacement to mobilise its strength) lets the
# wheel slip more before it reaches the torque limit. These derivatives hold while the
# active set stays the same; the tests check them against re-optimising with each
# parameter perturbed.
