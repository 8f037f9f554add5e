"""Sweeps: values against the SciPy reference, the dataset's layout, infeasible points,
the file formats, resuming a Zarr store, the command line, and invariance to the device
count (the worker count: test_cluster).

Every sweep here runs with `chunk=8` (8 points per compiled call), so that one compiled
function serves the whole file.
"""

import json
import os
import subprocess
import sys

import jax
import numpy as np
import pandas as pd
import pytest
import xarray as xr
from helpers import INPUTS, OUTPUTS, TABLE1, reference_outputs

import diffwheel as dw
from diffwheel.cli._commands import main
from diffwheel.sweeps import _batch, _sweep

CHUNK = 8
# 2 x 2 x 3 x 1 x 1 x 2 = 24 points; the 1e5 N load sinks every wheel.
GRID = dict(diameter=[0.25, 0.35], width=[0.12, 0.18], load=[30.0, 1e5, 60.0], slip=0.2, phi_deg=[28.0, 34.0])
SWEEP_NAME = {"shear": "steering_moment_shear", "longitudinal": "steering_moment_longitudinal",
              "lateral_bulldozing": "steering_moment_lateral_bulldozing",
              "lateral_friction": "steering_moment_lateral_friction"}
# 200 points, for comparisons that need many (same compiled shape as GRID).
WIDE = dict(diameter=[0.2, 0.25, 0.3, 0.35, 0.4], width=[0.1, 0.13, 0.16, 0.2], load=[20.0, 45.0, 80.0, 1e5, 150.0],
            slip=[0.1, 0.5])
CLI = ["sweep", "--diameter", "0.25:0.35:3", "--width", "0.15", "--load", "40:1e5:2", "--slip", "0.1:0.3:2",
       "--chunk", str(CHUNK)]


@pytest.fixture(scope="module")
def grid():
    return dw.sweep(chunk=CHUNK, **GRID)


def test_layout_and_units(grid):
    assert grid.status.dims == ("diameter", "width", "load", "slip", "yaw", "phi_deg")
    assert grid.status.shape == (2, 2, 3, 1, 1, 2)
    np.testing.assert_array_equal(grid["load"].values, GRID["load"])
    assert grid.yaw.item() == pytest.approx(np.radians(25.0))
    assert set(grid.data_vars) == set(_batch.OUTPUT_KEYS) | {"status"}
    units = {k: grid[k].attrs["units"] for k in grid.variables}
    assert units["diameter"] == "m" and units["load"] == "N" and units["yaw"] == "rad"
    assert units["phi_deg"] == "deg" and units["torque"] == "N m" and units["chi"] == "1"
    assert grid.attrs["kc"] == 779.13 and grid.attrs["pressure"] == "bekker" and "phi_deg" not in grid.attrs


def test_infeasible_points_are_flagged_and_nan(grid):
    sinks = grid.sel(load=1e5)
    assert (sinks.status == dw.Status.SINKS_PAST_AXLE).all()
    carried = grid.drop_sel(load=1e5)
    assert (carried.status == dw.Status.OK).all()
    for key in _batch.OUTPUT_KEYS:
        assert np.isnan(sinks[key]).all(), key
        assert np.isfinite(carried[key]).all(), key


@pytest.mark.parametrize("D,B,W,phi_deg", [(0.25, 0.18, 30.0, 28.0), (0.35, 0.12, 60.0, 34.0)])
def test_values_match_reference(grid, D, B, W, phi_deg):
    row = np.array([dict(TABLE1, diameter=D, width=B, load=W, slip=0.2, phi=np.radians(phi_deg))[k] for k in INPUTS])
    want = dict(zip(OUTPUTS, reference_outputs(row)))
    point = grid.sel(diameter=D, width=B, load=W, phi_deg=phi_deg).squeeze()
    for key, value in want.items():
        assert float(point[SWEEP_NAME.get(key, key)]) == pytest.approx(value, rel=1e-8, abs=1e-10 * abs(W * D)), key


def test_netcdf_round_trip(grid, tmp_path):
    dw.write_netcdf(grid, tmp_path / "g.nc")
    with xr.open_dataset(tmp_path / "g.nc") as back:
        assert back.identical(grid)
    assert os.listdir(tmp_path) == ["g.nc"]


def test_zarr_resumes_after_an_interrupt(grid, tmp_path):
    store = tmp_path / "g.zarr"
    calls = []

    def interrupt(done, total):
        calls.append(done)
        if len(calls) == 2:          # the start, then one chunk of 8 points
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        dw.sweep(chunk=CHUNK, store=store, store_chunk=CHUNK, on_chunk=interrupt, **GRID)
    assert not store.exists() and (tmp_path / ".g.zarr.partial").is_dir()
    # Store chunks hold 6 points (phi_deg x yaw x slip x load x 1 width): the first one is
    # stored, the second was in flight, and computing resumes at point 6.
    assert _sweep.store_chunks(grid.status.shape, CHUNK) == (1, 1, 3, 1, 1, 2)
    resumed = []
    out = dw.sweep(chunk=CHUNK, store=store, store_chunk=CHUNK, on_chunk=lambda done, _: resumed.append(done),
                   **GRID)
    assert resumed[0] == 6 and resumed[-1] == 24
    assert out.load().identical(grid)
    assert sorted(os.listdir(tmp_path)) == ["g.zarr"]
    assert ".diffwheel-progress" not in os.listdir(store)


def test_cli_csv_columns_and_values(tmp_path, capsys):
    path = tmp_path / "s.csv"
    assert main(CLI + ["--out", str(path), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["points"] == 12 and summary["infeasible"] == 6 and summary["devices"] == 1
    assert set(summary) == {"points", "seconds", "points_per_second", "devices", "infeasible"}
    table = pd.read_csv(path)
    assert list(table.columns) == (["diameter", "width", "load", "slip", "yaw"] + list(_batch.OUTPUT_KEYS)
                                   + ["status"])
    assert len(table) == 12
    ok = table[table.status == 0]
    row = ok.iloc[-1]
    ref_row = np.array([dict(TABLE1, **{k: row[k] for k in ("diameter", "width", "load", "slip", "yaw")})[k]
                        for k in INPUTS])
    want = dict(zip(OUTPUTS, reference_outputs(ref_row)))
    assert row["chi"] == pytest.approx(want["chi"], rel=1e-8)
    assert row["yaw"] == pytest.approx(np.radians(25.0))
    assert table[table.status != 0]["load"].eq(1e5).all() and table[table.status != 0].chi.isna().all()


def test_cli_zarr_and_netcdf_agree(tmp_path, capsys):
    for name in ("s.zarr", "s.nc"):
        assert main(CLI + ["--out", str(tmp_path / name)]) == 0
        assert "wrote" in capsys.readouterr().out
    with xr.open_zarr(tmp_path / "s.zarr") as z, xr.open_dataset(tmp_path / "s.nc") as n:
        assert z.load().identical(n.load())


@pytest.mark.parametrize("flag,value,needle", [
    ("--diameter", "0.3:0.2:x", "--diameter"), ("--slip", "0.1:0.5:0", "--slip"), ("--load", "1:2:1.5", "--load"),
    ("--width", "-0.1", "width"), ("--width", "0.1:0.2", "--width"), ("--set", "phi_deg=10:95:3", "phi_deg"),
    ("--set", "pressure=bekker:paper:2", "pressure"), ("--out", "s.txt", "--out"), ("--yaw", "0:30:4", "yaw"),
    ("--chunk", "0", "chunk"), ("--workers", "-1", "workers"),
])
def test_cli_bad_range_exits_2_with_one_line(capsys, flag, value, needle):
    given = {"--diameter": "0.3", "--width": "0.15", "--load": "49", "--slip": "0.3", "--out": "s.nc", flag: value}
    args = ["sweep"] + [part for item in given.items() for part in item]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and needle in err and "Traceback" not in err


_TWO_DEVICES = """
import sys, jax, diffwheel as dw
sys.path.insert(0, {tests!r})
import test_sweep
assert jax.device_count() == 2, jax.devices()
dw.write_netcdf(dw.sweep(chunk=test_sweep.CHUNK, **test_sweep.WIDE), {out!r})
"""


def test_results_do_not_depend_on_the_device_count(tmp_path):
    one = dw.sweep(chunk=CHUNK, **WIDE)
    out = tmp_path / "two.nc"
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2")
    code = _TWO_DEVICES.format(tests=os.path.dirname(__file__), out=str(out))
    subprocess.run([sys.executable, "-c", code], env=env, check=True)
    with xr.open_dataset(out) as two:
        assert (one.status != 0).sum() > 0 and (one.status == 0).sum() > 100
        for key in one.data_vars:
            np.testing.assert_array_equal(two[key].values, one[key].values, err_msg=key)


def test_cli_interrupt_exits_130_with_one_line_and_keeps_the_store(tmp_path, capsys, monkeypatch):


    real = _sweep.sweep

    def interrupted(*args, on_chunk, **kwargs):  # Ctrl-C once the first of 3 store chunks is stored
        def stop(done, total):
            on_chunk(done, total)
            if done > 0:
                raise KeyboardInterrupt
        return real(*args, on_chunk=stop, store_chunk=4, **kwargs)

    monkeypatch.setattr(_sweep, "sweep", interrupted)
    assert main(CLI + ["--out", str(tmp_path / "i.zarr")]) == 130
    err = capsys.readouterr().err
    lines = err.splitlines()
    assert "Traceback" not in err and err.endswith("\n") and lines[-1].startswith("diffwheel: interrupted")
    assert lines[-2].split("\r")[-1].startswith("sweep |")   # the bar's line, ended before the message
    assert os.listdir(tmp_path) == [".i.zarr.partial"]


def _random_values(count, seed):
    rng = np.random.default_rng(seed)
    return {"diameter": rng.uniform(0.2, 0.4, count), "width": rng.uniform(0.1, 0.2, count),
            "load": rng.uniform(20.0, 80.0, count), "slip": rng.uniform(-0.5, 0.6, count),
            "yaw": np.full(count, np.radians(25.0)), "slip_angle": rng.uniform(-0.5, 0.5, count)}


@pytest.mark.parametrize("settings", [{}, {"lateral_shear": "dahl", "n2": 0.1, "wall_friction": True,
                                          "side_wall": "resultant"}], ids=["reference", "dahl"])
def test_a_chunk_in_passes_matches_one_vmap(settings):
    """`_batch.map_points` evaluates a chunk of 2·SUB_BATCH points in two passes of a loop,
    and a length that is not a multiple of SUB_BATCH as one vmap; either way every output
    equals a plain `jax.vmap` of the model over the same points within rounding (1e-12)."""
    soil, options = dw.build_inputs(settings)

    def mapped(values):
        return _batch.map_points(_batch.point_outputs)(values, soil, options)

    def whole(values):
        return jax.vmap(lambda v: _batch.point_outputs(v, soil, options))(values)

    for count, loops in ((2 * _batch.SUB_BATCH, True), (_batch.SUB_BATCH + 8, False)):
        values = _random_values(count, seed=count)
        # The passes: one scan of two steps at the top of the program.
        passes = [e.params["length"] for e in jax.make_jaxpr(mapped)(values).jaxpr.eqns if e.primitive.name == "scan"]
        assert (passes == [2]) is loops, passes
        got, want = jax.jit(mapped)(values), jax.jit(whole)(values)
        np.testing.assert_array_equal(got["status"], want["status"])
        assert np.mean(np.asarray(want["status"]) == 0) > 0.5     # most points solve
        for key in _batch.OUTPUT_KEYS:
            np.testing.assert_allclose(got[key], want[key], rtol=1e-12, atol=1e-12 * np.nanmax(np.abs(want[key])),
                                       err_msg=key)
