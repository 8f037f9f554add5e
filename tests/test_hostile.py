"""What a hostile run found (issue 29): numbers that are not ASCII decimals, values of the
wrong type, shapes that do not match, outputs that cannot be written and runs without
bound, each refused with one line (exit 2 on the command line) before any work."""

import json
import math
import time

import numpy as np
import pytest

import diffwheel as dw
from diffwheel.cli._commands import main
from diffwheel.model._params import ParameterError
from diffwheel.model._settings import parse_setting

POINT = ["evaluate", "--diameter", "0.3", "--width", "0.15", "--load", "49", "--slip", "0.3"]
PROBLEM = ["--load", "32.7", "--diameter-range", "0.2", "0.4", "--width-range", "0.1", "0.2",
           "--slip-range", "0.05", "0.6", "--max-torque", "1.5"]
ROVER = "examples/lunar_rover.toml"


def refused(capsys, argv, *needles, seconds=None):
    """`argv` exits 2 with one line on stderr holding every needle, nothing on stdout,
    and (if `seconds`) within that time: before any long work."""
    started = time.perf_counter()
    assert main(argv) == 2
    took = time.perf_counter() - started
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert out == "" and len(lines) == 1 and lines[0].startswith("diffwheel: error:"), err
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])
    if seconds is not None:
        assert took < seconds, took
    return lines[0]


def with_flag(flag, value):
    args = list(POINT)
    if flag in args:
        args[args.index(flag) + 1] = value
    else:
        args += [flag, value]
    return args


@pytest.mark.parametrize("flag", ["--diameter", "--width", "--load", "--yaw", "--grouser-count", "--slip"])
@pytest.mark.parametrize("text", ["4_9", "٤٩", "0x31", "1_0.5", "４９"])
def test_numbers_are_ascii_decimals(capsys, flag, text):
    refused(capsys, with_flag(flag, text), flag.lstrip("-"), "ASCII", repr(text))


@pytest.mark.parametrize("text,value", [("49", 49.0), ("-2", -2.0), ("1e-3", 1e-3), (".5", 0.5), ("5.", 5.0),
                                        (" 3 ", 3.0), ("+1E2", 100.0)])
def test_ascii_decimals_are_read_as_before(text, value):
    from diffwheel.model._settings import parse_number

    assert parse_number(text) == value
    assert parse_number("inf") == math.inf and math.isnan(parse_number("nan"))


def test_whole_number_flags_and_settings_are_ascii_too(capsys):
    refused(capsys, ["pareto", *PROBLEM, "--points", "1_1"], "points", "'1_1'")
    refused(capsys, ["sweep", "--diameter", "0.3", "--width", "0.15", "--load", "49", "--slip", "0.3",
                     "--out", "x.nc", "--chunk", "٤"], "chunk")
    with pytest.raises(ParameterError, match="psi_slip_power"):
        parse_setting("psi_slip_power", "٢")
    with pytest.raises(ParameterError, match="kc"):
        parse_setting("kc", "1_000")
    assert parse_setting("kc", "1000") == 1000.0


def test_a_repeated_flag_without_a_value_is_an_error(capsys):
    refused(capsys, POINT + ["--json", "--json"], "--json", "more than once")


def test_a_wheel_of_unmatched_shapes_is_refused():
    with pytest.raises(ParameterError, match=r"diameter \(2,\), width \(3,\)"):
        dw.Wheel([0.3, 0.4], [0.1, 0.12, 0.15])
    assert dw.Wheel([0.3, 0.4], [0.1, 0.12]).diameter.shape == (2,)  # one shape: a batch


def test_a_soil_that_is_not_a_soil_is_named():
    with pytest.raises(ParameterError, match="soil must be a diffwheel.Soil, got dict"):
        dw.evaluate(dw.Wheel(0.3, 0.15), {"n": 1.1}, 49.0, 0.3, 0.4)
    with pytest.raises(ParameterError, match="wheel must be a diffwheel.Wheel"):
        dw.evaluate((0.3, 0.15), dw.soil_preset(), 49.0, 0.3, 0.4)


@pytest.mark.parametrize("name", ["load", "slip"])
def test_a_truth_value_is_not_a_number(name):
    point = {"load": 49.0, "slip": 0.3, name: True}
    with pytest.raises(ParameterError, match=f"{name} must be a number, got True"):
        dw.evaluate(dw.Wheel(0.3, 0.15), dw.soil_preset(), point["load"], point["slip"], 0.4)
    with pytest.raises(ParameterError, match="diameter must be a number"):
        dw.Wheel(True, 0.15)


def test_a_sweep_axis_of_truth_values_is_refused():
    with pytest.raises(ParameterError, match="load must be a number"):
        dw.sweep(diameter=0.3, width=0.15, load=[True, False], slip=0.3)


@pytest.mark.parametrize("box,needle", [(["--diameter-range", "0", "0.4"], "diameter"),
                                        (["--width-range", "0", "0.2"], "width")])
def test_a_box_of_wheels_of_no_size_is_refused(capsys, box, needle):
    args = list(PROBLEM)
    i = args.index(box[0])
    args[i:i + 3] = box
    refused(capsys, ["optimise", *args], needle, "got 0", seconds=20)


def test_a_problem_file_number_given_as_a_string_is_refused(capsys, tmp_path):
    problem = tmp_path / "p.toml"
    problem.write_text('load = "32.7"\ndiameter_range = [0.2, 0.4]\nwidth_range = [0.1, 0.2]\n'
                       'slip_range = [0.05, 0.6]\nmax_torque = 1.5\n')
    refused(capsys, ["optimise", "--problem", str(problem)], "load must be a number", "'32.7'", seconds=20)
    problem.write_text(problem.read_text().replace('"32.7"', "32.7").replace("1.5", "true"))
    refused(capsys, ["optimise", "--problem", str(problem)], "max_torque must be a number", seconds=20)


# Folders no file can be made in, whatever the permissions say (root may write anywhere
# the kernel lets it; /proc lets no one).
@pytest.mark.parametrize("argv,flag", [
    (["design", ROVER, "--out", "/proc/x"], "--out"),
    (["sensitivity", *POINT[1:], "--out", "/proc/s"], "--out"),
    (["pareto", *PROBLEM, "--plot", "/proc/p.png"], "--plot"),
    (["optimise", *PROBLEM, "--plot", "/proc/x.png"], "--plot"),
])
def test_an_output_that_cannot_be_written_is_refused_first(capsys, argv, flag):
    refused(capsys, argv, flag, "/proc", "not writable", seconds=20)


@pytest.mark.parametrize("argv,bound", [
    (["design", ROVER, "--pareto", "--points", "0"], "[2, 10]"),
    (["design", ROVER, "--pareto", "--points", "100000"], "[2, 10]"),
    (["pareto", *PROBLEM, "--points", "100000"], "[2, 101]"),
])
def test_fronts_are_bounded_before_any_solve(capsys, argv, bound):
    refused(capsys, argv, "points", bound, seconds=20)


SWEEP = ["sweep", "--width", "0.15", "--load", "49", "--slip", "0.3", "--out", "x.nc"]


def test_a_huge_grid_axis_is_refused_before_it_is_built(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    refused(capsys, [*SWEEP, "--diameter", "0.2:0.4:1000000000"], "diameter", "1,000,000", seconds=5)


@pytest.mark.parametrize("grid,shown", [("0.2:inf:5", "inf"), ("0.2:-inf:5", "-inf"), ("nan:0.4:3", "nan")])
def test_an_infinite_grid_bound_is_named(capsys, tmp_path, monkeypatch, grid, shown):
    monkeypatch.chdir(tmp_path)
    line = refused(capsys, [*SWEEP, "--diameter", grid], "finite", f"got {shown} in")
    assert "got nan" not in line or shown == "nan"


@pytest.mark.parametrize("address", ["not a url", "notaurl", "tcp://host", "http//x:1"])
def test_a_scheduler_address_is_checked_before_connecting(capsys, tmp_path, monkeypatch, address):
    monkeypatch.chdir(tmp_path)
    refused(capsys, [*SWEEP, "--diameter", "0.3", "--scheduler", address], "scheduler", repr(address), seconds=5)


def test_python_sweep_coordinates_are_the_values_typed(tmp_path):
    ds = dw.sweep(diameter=np.linspace(0.2, 0.4, 11), width=0.15, load=49.0, slip=[0.1, 0.3])
    assert float(ds["drawbar_pull"].sel(diameter=0.3, slip=0.3).squeeze()) == pytest.approx(
        float(dw.evaluate(dw.Wheel(0.3, 0.15), dw.soil_preset(), 49.0, 0.3, np.radians(25.0)).as_floats()["drawbar_pull"]), rel=1e-12)
    assert 0.3 in ds["diameter"].values and 0.30000000000000004 not in ds["diameter"].values


def test_python_and_command_line_grids_are_one(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["sweep", "--diameter", "0.2:0.4:11", "--width", "0.15", "--load", "49", "--slip", "0.3",
                 "--out", "g.nc", "--json"]) == 0
    json.loads(capsys.readouterr().out)
    import xarray as xr

    with xr.open_dataset(tmp_path / "g.nc") as cli:
        py = dw.sweep(diameter=np.linspace(0.2, 0.4, 11), width=0.15, load=49.0, slip=0.3)
        assert np.array_equal(cli["diameter"].values, py["diameter"].values)
        assert np.array_equal(cli["drawbar_pull"].values, py["drawbar_pull"].values)
