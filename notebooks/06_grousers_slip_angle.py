# %% [markdown]
# # Grousers, and a wheel at a slip angle
#
# Two extensions of the rolling wheel beyond Liu et al. (2012), stated in docs/model.md:
#
# - **slip angle** β_s (Ishigami et al. 2007): the lateral shear under the rim and the
#   leading side wall give the lateral force F_y and the aligning moment M_z, at the same
#   entry angle as the straight wheel;
# - **grousers** of height h_g, N_g around the rim (the `trapped-soil` law): the soil
#   shears on the cylinder r + λ·h_g, λ the fraction of the rim over which the soil
#   between grousers is carried with the wheel, with the rim's normal force.
#
# The wheel and soil are Ishigami et al.'s: r = 0.09 m, b = 0.11 m, W = 64.68 N on their
# lunar simulant (`ishigami2007-simulant`). Their F_x is the rim's integral without the
# bulldozing resistance R_B of Liu et al.'s Eq. 11 (which, with this soil's cohesion of
# 800 Pa, would outweigh the thrust), so the figures leave R_B out (`bulldozing = false`).
# Every curve below comes from one compiled program (`evaluate_many`, vmapped over the
# points).

# %%
import os
import tempfile
from pathlib import Path

import numpy as np

import diffwheel as dw

dw.enable_cache()  # compiled programs kept on disk: a second run of this notebook skips most of its compiling

OUT = Path(os.environ.get("DIFFWHEEL_NOTEBOOK_OUT", tempfile.mkdtemp()))
soil = dw.soil_preset("ishigami2007-simulant")
options = dw.Options(bulldozing=False)
D, B, W = 0.18, 0.11, 64.68
slips = np.linspace(0.0, 0.9, 46)
angles = np.radians([0.0, 5.0, 10.0, 20.0])
heights = [0.0, 0.005, 0.01]
COUNT = 18.0

# %% [markdown]
# One batch holds both figures: slip × slip angle on the smooth rim (h_g = 0), and slip ×
# grouser height driving straight (β_s = 0). h_g = 0 and β_s = 0 give the smooth, straight
# wheel's outputs exactly.

# %%
s1, a1 = np.meshgrid(slips, angles, indexing="ij")
s2, h2 = np.meshgrid(slips, heights, indexing="ij")
values = dict(diameter=D, width=B, load=W, yaw=np.radians(25.0),
              slip=np.concatenate([s1.ravel(), s2.ravel()]),
              slip_angle=np.concatenate([a1.ravel(), np.zeros(s2.size)]),
              grouser_height=np.concatenate([np.zeros(s1.size), h2.ravel()]), grouser_count=COUNT)
out = dw.evaluate_many(values, soil, options)
n1 = s1.size
print("infeasible points:", int((out["status"] != 0).sum()))
fx, fy = (out[k][:n1].reshape(s1.shape) for k in ("drawbar_pull", "lateral_force"))
pull = out["drawbar_pull"][n1:].reshape(s2.shape)

# %% [markdown]
# ## F_x and F_y against slip at β_s = 0, 5, 10, 20° (Ishigami et al. 2007's figure)
#
# At a given longitudinal slip the vertical balance does not involve the lateral shear,
# so F_x (the drawbar pull) is the same at every β_s; Ishigami et al.'s measured F_x falls
# with β_s through moduli they fit as functions of β_s, which diffwheel holds fixed. F_y
# grows with β_s and falls with slip, as the lateral displacement r(1 − i)(θf − θ) tan β_s
# shrinks.

# %%
plt = dw.pyplot()
fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.2))
for k, a in enumerate(angles):
    ax1.plot(slips, fx[:, k], label=f"β_s = {np.degrees(a):.0f}°")
    ax2.plot(slips, fy[:, k], label=f"β_s = {np.degrees(a):.0f}°")
ax1.set(xlabel="slip i", ylabel="F_x = drawbar pull, N", title="longitudinal force")
ax2.set(xlabel="slip i", ylabel="F_y, N", title="lateral force")
for ax in (ax1, ax2):
    ax.axhline(0, color="k", lw=0.5)
    ax.legend()
fig.tight_layout()
dw.save_figure(fig, OUT / "slip_angle_forces.png")
print("F_y at i = 0.2:", {f"{np.degrees(a):.0f} deg": round(float(np.interp(0.2, slips, fy[:, k])), 2)
                          for k, a in enumerate(angles)})

# %% [markdown]
# ## Drawbar pull against slip, smooth and grousered
#
# 18 grousers of 5 and 10 mm: the shear surface is larger and moves faster than the rim,
# so the thrust is mobilised at lower slip; it levels off at the soil's strength over
# that surface.

# %%
fig, ax = plt.subplots(figsize=(6, 4.2))
for k, h in enumerate(heights):
    ax.plot(slips, pull[:, k], label="smooth" if h == 0 else f"h_g = {h * 1000:.0f} mm, N_g = {COUNT:.0f}")
ax.axhline(0, color="k", lw=0.5)
ax.set(xlabel="slip i", ylabel="drawbar pull P_D, N", title="smooth and grousered wheels")
ax.legend()
fig.tight_layout()
dw.save_figure(fig, OUT / "grouser_drawbar_pull.png")
print("P_D at i = 0.2:", [round(float(np.interp(0.2, slips, pull[:, k])), 2) for k in range(len(heights))])
