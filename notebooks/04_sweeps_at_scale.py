# %% [markdown]
# # Sweeps at scale, sharded
#
# `diffwheel.sweep` evaluates the model over the outer product of coordinate arrays and
# returns an `xarray.Dataset`. Points are evaluated by jit + vmap in fixed-size chunks
# (memory stays bounded) and each chunk is sharded over every JAX device. On a CPU,
# `XLA_FLAGS=--xla_force_host_platform_device_count=N` splits the machine into N devices;
# it must be set before JAX starts, so this notebook sets it first.

# %%
import os

os.environ.setdefault("XLA_FLAGS", "--xla_force_host_platform_device_count=2")

import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import jax  # noqa: E402
import numpy as np  # noqa: E402

import diffwheel as dw  # noqa: E402

dw.enable_cache()  # compiled programs kept on disk: a second run of this notebook skips most of its compiling

OUT = Path(os.environ.get("DIFFWHEEL_NOTEBOOK_OUT", tempfile.mkdtemp()))
print("devices:", jax.devices())

# %% [markdown]
# ## A slip-by-geometry sweep
#
# 20 diameters × 10 widths × 30 slips at the paper's load of 32.7 N: 6000 points.

# %%
start = time.perf_counter()
ds = dw.sweep(diameter=np.linspace(0.2, 0.4, 20), width=np.linspace(0.1, 0.2, 10), load=32.7,
              slip=np.linspace(0.02, 0.6, 30))
print(f"{ds.sizes} in {time.perf_counter() - start:.1f} s (including compilation, or its loading from the cache)")
print(ds["chi"].attrs, "infeasible points:", int((ds["status"] != 0).sum()))

# %% [markdown]
# Where is χ largest over slip, for each wheel? The answer is an xarray reduction.

# %%
best_slip = ds["chi"].idxmax("slip").squeeze()
print(best_slip.sel(width=0.1, method="nearest").round(3).values)

# %% [markdown]
# ## Infeasible points are flagged, not fatal
#
# A load the wheel cannot carry before sinking to its axle gives status 1 and NaN outputs
# at that point only.

# %%
soft = dw.sweep(diameter=[0.15, 0.3], width=[0.05, 0.15], load=[50.0, 3000.0], slip=0.3)
print(soft["status"].squeeze().values)
print(soft["drawbar_pull"].squeeze().values)

# %% [markdown]
# ## Writing results
#
# NetCDF and CSV are written atomically; a Zarr store is written chunk by chunk and an
# interrupted run resumes where it stopped (`diffwheel sweep ... --out FILE.zarr`).

# %%
dw.write_netcdf(ds, OUT / "sweep.nc")
dw.write_csv(soft, OUT / "infeasible.csv")
print(sorted(p.name for p in OUT.iterdir()))

# %% [markdown]
# ## More than one machine
#
# Large sweeps run on Dask: by default (from 2^20 points) a local cluster of one pinned
# worker process per core; `scheduler="tcp://host:8786"` (or a `distributed.Client`, e.g.
# of a dask-jobqueue Slurm cluster) runs them on an existing cluster, whose workers write
# their own chunks of a `.zarr` store. The results do not depend on where they ran
# (docs/sweeps.md).
