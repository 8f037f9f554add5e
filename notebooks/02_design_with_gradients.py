# %% [markdown]
# # Designing a wheel with gradients
#
# χ(D, B, i) is differentiable end to end — through the entry-angle solve, by the
# implicit-function theorem — so a gradient-based optimiser can search the design space
# under constraints. `optim.optimise` runs several starts together (vmap) and returns the
# best feasible one with its active constraints and KKT multipliers.

# %%
import os
import tempfile
from pathlib import Path

import jax
import numpy as np

import diffwheel as dw
from diffwheel import optim

dw.enable_cache()  # compiled programs kept on disk: a second run of this notebook skips most of its compiling

OUT = Path(os.environ.get("DIFFWHEEL_NOTEBOOK_OUT", tempfile.mkdtemp()))

# %% [markdown]
# ## The gradient the optimiser follows

# %%
soil = dw.soil_preset()
chi = lambda d, b, i: dw.evaluate(dw.Wheel(diameter=d, width=b), soil, 32.7, i, np.radians(25.0)).chi  # noqa: E731
gradient = jax.jit(jax.grad(chi, argnums=(0, 1, 2)))
print("d chi / d(D, B, i) at the paper's sample III, 20 % slip:", gradient(0.30, 0.15, 0.20))

# %% [markdown]
# ## A torque-limited design
#
# Boxes on D, B and slip; the driving torque may not exceed 1.5 N m (a motor limit).

# %%
problem = optim.DesignProblem(load=32.7, diameter_range=(0.2, 0.4), width_range=(0.1, 0.2),
                              slip_range=(0.05, 0.6), max_torque=1.5)
result = optim.optimise(problem, starts=16)
print(result.design, "chi =", round(result.objective, 5))
print("active:", result.active_constraints, "multipliers:", result.multipliers)
print("converged:", result.converged, "KKT residual:", result.kkt_residual)
optim.plot_design_path(problem, result, OUT / "design_path.png")

# %% [markdown]
# χ rewards a large diameter and a narrow wheel (η_s = D·W/M dominates the raw χ), so
# the optimum sits on the largest diameter and the smallest width; the torque limit then
# fixes the slip. A minimum drawbar pull changes the picture: the wheel must slip more.

# %%
pulling = optim.DesignProblem(load=32.7, diameter_range=(0.2, 0.4), width_range=(0.1, 0.2),
                              slip_range=(0.05, 0.6), min_drawbar_pull=0.5)
print(optim.optimise(pulling).design)

# %% [markdown]
# ## The traction–steering trade-off
#
# Varying the weight A1 of Ψ (A2 = 1 − A1) traces the Pareto front of (Ψ, η_s). Because
# η_s is two orders of magnitude larger than Ψ, the raw χ follows η_s until A1 is close to 1;
# between A1 ≈ 0.98 and 1 the optimum moves across the whole box and the solver needs many
# more iterations (check `converged`; `diffwheel pareto --points N` runs a full sweep of A1).

# %%
front = optim.pareto_front(problem, [0.0, 0.7, 1.0])
for p in front:
    print(f"A1 = {p['A1']:.2f}: D = {p['diameter']:.3f}, B = {p['width']:.3f}, i = {p['slip']:.3f}, "
          f"psi = {p['psi']:+.4f}, eta_s = {p['eta_s']:.3f}, converged: {p['converged']}")
optim.plot_pareto(front, OUT / "pareto.png")
