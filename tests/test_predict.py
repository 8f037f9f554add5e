"""`predict` and the data reader it shares with `fit`: the model at every row of a measured
series equals `evaluate` there, the errors are the stated measures, the reader takes
comment lines, unused columns and the steered wheel's outputs, and refuses a misspelt
column with the right name."""

import csv
import json
import math
import warnings

import fit_data as fd
import numpy as np
import pytest

import diffwheel as dw
from diffwheel.calibration._data import MEASURED_OUTPUTS, STATE_COLUMNS, from_columns, read_csv
from diffwheel.cli._commands import main

SHIPPED = "steered_wheel_smooth"


def _raw_rows():
    """The shipped file's header and data rows, read here with the csv module alone."""
    path = dw.data_files()[SHIPPED]
    lines = [line for line in path.read_text().splitlines() if line.strip() and not line.startswith("#")]
    rows = list(csv.reader(lines))
    return rows[0], rows[1:]


def _posable(header, row) -> bool:
    """Whether the registry's ranges admit the row's slip and slip angle."""
    return all(dw.BOUNDS[k].contains(float(row[header.index(k)])) for k in STATE_COLUMNS)


def test_the_shipped_series_is_the_shared_file_unchanged():
    import pathlib

    shared = pathlib.Path("/work/shared/data/steered_wheel_smooth.csv")
    shipped = dw.data_files()[SHIPPED]
    if shared.exists():
        assert shipped.read_bytes() == shared.read_bytes()
    text = shipped.read_text()
    assert text.startswith("# Single-wheel tests") and "MIT licence" in text
    header, rows = _raw_rows()
    assert len(rows) == 81 and {"lateral_force", "drawbar_pull", "sinkage", "trial"} <= set(header)


@pytest.fixture(scope="module")
def fitted_soil(tmp_path_factory):
    """A soil from `diffwheel fit --out`, fitted to the shipped rows the model can pose,
    written with the file's comment header and its unused columns kept."""
    folder = tmp_path_factory.mktemp("fit")
    path = dw.data_files()[SHIPPED]
    header, _ = _raw_rows()
    kept = []
    for line in path.read_text().splitlines():
        if line.startswith("#") or line.startswith("trial,"):
            kept.append(line)
        elif _posable(header, next(csv.reader([line]))):
            kept.append(line)
    data = folder / "posable.csv"
    data.write_text("\n".join(kept) + "\n")
    out = folder / "soil"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        code = main(["fit", str(data), "--fit", "n,K", "--soil", "lunar-nominal", "--starts", "2", "--out", str(out)])
    assert code in (0, 1) and (out / "soil.toml").is_file()
    return out / "soil.toml"


@pytest.fixture(scope="module")
def prediction(fitted_soil):
    """`diffwheel predict` on the shipped series by its name, in one call."""
    import contextlib
    import io

    stdout, stderr = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        with warnings.catch_warnings():
            warnings.simplefilter("always")
            warnings.showwarning = lambda message, *a, **k: print(f"warning: {message}", file=stderr)
            code = main(["predict", SHIPPED, "--soil", str(fitted_soil), "--json"])
    assert code == 0, stderr.getvalue()
    return json.loads(stdout.getvalue()), stderr.getvalue()


def test_predict_equals_evaluate_at_each_row(prediction, fitted_soil):
    answer, _ = prediction
    soil, options, _ = dw.resolve_inputs(str(fitted_soil))
    rows = answer["rows"]
    # Rows at each slip angle, the smallest and largest slips among them.
    picked = [0, 3, 6, 8, 14, 21, 22, 29, len(rows) - 1]
    for r in picked:
        row = rows[r]
        x = row["inputs"]
        out = dw.evaluate(dw.Wheel(x["diameter"], x["width"]), soil, x["load"], x["slip"],
                          math.radians(dw.DEFAULT_YAW_DEG), options, slip_angle=math.radians(x["slip_angle_deg"]))
        for k in MEASURED_OUTPUTS:
            expected = float(getattr(out.rolling, k))
            assert row["predicted"][k] == pytest.approx(expected, rel=1e-10, abs=1e-13), (r, k)
    # The rows are the file's, in its order, with their lines.
    header, raw = _raw_rows()
    posable = [row for row in raw if _posable(header, row)]
    assert len(rows) == len(posable)
    for row, line in zip(rows, posable):
        assert row["inputs"]["slip"] == float(line[header.index("slip")])
        assert row["measured"]["lateral_force"] == float(line[header.index("lateral_force")])


def test_rows_the_model_cannot_pose_are_counted_and_named(prediction):
    answer, stderr = prediction
    header, raw = _raw_rows()
    outside = [row for row in raw if not _posable(header, row)]
    assert answer["rows_skipped"] == len(outside)
    assert answer["rows_predicted"] + answer["rows_skipped"] + answer["rows_unsolved"] == answer["rows_read"] == len(raw)
    lines = [i for i, line in enumerate(dw.data_files()[SHIPPED].read_text().splitlines(), start=1)
             if line[:1].isdigit() and not _posable(header, next(csv.reader([line])))]
    assert [s["line"] for s in answer["skipped"]] == lines
    # Named on stderr once, while the model cannot pose every row (the skidding wheel).
    assert stderr.count(f"skipped {len(outside)} of {len(raw)} rows") == (1 if outside else 0), stderr
    # The unused columns are named once.
    assert stderr.count("ignoring columns 'trial', 'rim_speed', 'carriage_speed'") == 1, stderr


def test_errors_are_the_stated_measures(prediction):
    answer, _ = prediction
    rows = [r for r in answer["rows"] if r["status"] == 0]

    def measures(subset, key):
        e = np.array([r["predicted"][key] - r["measured"][key] for r in subset])
        scale = {"N": np.array([r["inputs"]["load"] for r in subset]),
                 "m": np.array([r["inputs"]["diameter"] / 2 for r in subset])}[dw.OUTPUT_QUANTITIES[key].unit]
        return {"rows": len(subset), "rms": math.sqrt(np.mean(e**2)), "mean_error": np.mean(e),
                "mean_abs": np.mean(np.abs(e)), "mean_abs_normalised": np.mean(np.abs(e) / scale),
                "max_abs": np.max(np.abs(e))}

    assert set(answer["errors"]) == {"drawbar_pull", "sinkage", "lateral_force"}
    for key, got in answer["errors"].items():
        for name, value in measures(rows, key).items():
            assert got[name] == pytest.approx(value, rel=1e-12), (key, name)
    # By slip angle: the three nominal angles of the series.
    labels = [g["slip_angle_deg"] for g in answer["groups"]]
    assert labels == [0.0, 15.0, 30.0]
    for g in answer["groups"]:
        subset = [r for r in rows if abs(r["inputs"]["slip_angle_deg"] - g["slip_angle_deg"]) < 2]
        assert g["rows"] == len(subset)
        assert g["errors"]["lateral_force"]["mean_abs_normalised"] == pytest.approx(
            measures(subset, "lateral_force")["mean_abs_normalised"], rel=1e-12)
        # Each angle of the series has driven and skidding rows: both parts, by the slip's sign.
        assert [p["wheel"] for p in g["parts"]] == ["driven", "skidding"]
        for p in g["parts"]:
            part = [r for r in subset if (r["inputs"]["slip"] >= 0) == (p["wheel"] == "driven")]
            assert p["rows"] == len(part) > 0
            for key, got in p["errors"].items():
                for name, value in measures(part, key).items():
                    assert got[name] == pytest.approx(value, rel=1e-12), (g["slip_angle_deg"], p["wheel"], key, name)
    assert sum(p["rows"] for g in answer["groups"] for p in g["parts"]) == len(answer["rows"])


def test_a_group_of_one_kind_of_wheel_is_not_split():
    """A slip angle whose rows are all driven (or all skidding) has no parts; the text
    and the report show the parts only where there are some."""
    columns = {"diameter": [0.116] * 4, "width": [0.05] * 4, "load": [20.0] * 4, "slip": [0.2, 0.5, -0.3, -0.6],
               "slip_angle_deg": [0.0, 0.0, 15.0, 15.0], "drawbar_pull": [1.0, 2.0, -5.0, -9.0]}
    result = dw.predict(from_columns(columns), "lunar-nominal")
    assert [g["slip_angle_deg"] for g in result.groups] == [0.0, 15.0]
    assert [g["parts"] for g in result.groups] == [[], []]
    assert "driven (i ≥ 0)" not in result.table() and "skidding (i < 0)" not in result.report(figure=None)
    mixed = dw.predict(from_columns({**{k: v[:3] for k, v in columns.items()}, "slip_angle_deg": [0.0] * 3}),
                       "lunar-nominal")
    assert [p["wheel"] for p in mixed.groups[0]["parts"]] == ["driven", "skidding"]
    assert "    skidding (i < 0) (1 rows)" in mixed.table()
    assert "drawbar_pull, β_s 0°, skidding (i < 0) | 1 |" in mixed.report(figure=None)


def test_out_writes_the_report_figure_and_never_replaces_without_overwrite(fitted_soil, tmp_path, capsys):
    out = tmp_path / "prediction"
    args = ["predict", SHIPPED, "--soil", str(fitted_soil), "--out", str(out)]
    assert main(args) == 0
    written = {p.name for p in out.iterdir()}
    assert written == {"REPORT.md", "predict.json", "predictions.csv", "predict.png"}
    report = (out / "REPORT.md").read_text()
    assert "β_s 15°" in report and "of the load" in report and "(predict.png)" in report
    assert (out / "predict.png").read_bytes()[:4] == b"\x89PNG"
    with open(out / "predictions.csv") as f:
        table = list(csv.DictReader(f))
    assert len(table) == json.loads((out / "predict.json").read_text())["rows_predicted"]
    capsys.readouterr()
    before = (out / "REPORT.md").stat().st_mtime_ns
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--out" in err and "--overwrite" in err, err
    assert (out / "REPORT.md").stat().st_mtime_ns == before
    (out / "mine.txt").write_text("the user's")
    assert main([*args, "--overwrite"]) == 0
    assert (out / "mine.txt").read_text() == "the user's"


@pytest.mark.parametrize("args,needles", [
    # --out is checked first, before the data are read.
    (["predict", "absent.csv", "--soil", "liu2012", "--out", "{nonempty}"], ["--out", "not empty"]),
    (["predict", "absent.csv", "--soil", "liu2012"], ["absent.csv", "no such file", SHIPPED]),
    (["predict", SHIPPED], ["--soil"]),
    # A bad option is one line, before the data's warnings.
    (["predict", SHIPPED, "--soil", "liu2012", "--set", "shear=frob"], ["shear must be one of"]),
    (["predict", SHIPPED, "--soil", "liu2012", "--set", "n=9"], ["n must be", dw.BOUNDS["n"].describe()]),
    (["predict", SHIPPED, "--soil", "nowhere.toml"], ["nowhere.toml"]),
])
def test_bad_input_is_one_line_before_any_work(tmp_path, capsys, args, needles):
    nonempty = tmp_path / "full"
    nonempty.mkdir()
    (nonempty / "x").write_text("")
    args = [a.replace("{nonempty}", str(nonempty)) for a in args]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("diffwheel: error: ") and "Traceback" not in err, err
    assert all(n in err for n in needles), err


_PLAIN = "diameter,width,load,slip,slip_angle_deg,drawbar_pull,lateral_force\n" \
         "0.3,0.15,50,0.1,0,1.5,0.0\n0.3,0.15,50,0.3,10,2.5,4.0\n0.3,0.15,60,0.5,20,3.0,7.0\n"


@pytest.mark.parametrize("column,suggested", [
    ("lateral_forse", "lateral_force"), ("Load", "load"), ("slip_angle", "slip_angle_deg"),
    ("sinkage_mm", "sinkage"), ("drawbar_pull_std", "drawbar_pull_sd"),
])
def test_a_misspelt_column_is_an_error_suggesting_the_right_name(tmp_path, capsys, column, suggested):
    header, *rows = _PLAIN.splitlines()
    names = header.split(",") + ["sinkage"]
    names[names.index(suggested) if suggested in names else -1] = column
    path = tmp_path / "misspelt.csv"
    path.write_text(",".join(names) + "\n" + "\n".join(r + ",0.02" for r in rows) + "\n")
    for command in (["predict", str(path), "--soil", "liu2012"], ["fit", str(path), "--fit", "n"]):
        assert main(command) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and f"unknown column {column!r}" in err and f"did you mean {suggested!r}" in err, err


def test_comment_lines_and_unused_columns_are_read_as_the_plain_table(tmp_path):
    plain = tmp_path / "plain.csv"
    plain.write_text(_PLAIN)
    header, *rows = _PLAIN.splitlines()
    noisy = tmp_path / "annotated.csv"
    noisy.write_text("# Where these come from, with a comma, and a \"quote\n"
                     f"trial,{header},operator\n"
                     "  # a comment inside the table\n"
                     + "".join(f"{i + 1},{r},\"A, B\"\n" + ("\n" if i == 0 else "") for i, r in enumerate(rows)))
    a = read_csv(plain)
    with pytest.warns(UserWarning, match=r"ignoring columns 'trial', 'operator'") as caught:
        b = read_csv(noisy)
    assert sum("ignoring" in str(w.message) for w in caught) == 1
    assert b.ignored == ("trial", "operator")
    assert a.inputs.keys() == b.inputs.keys() and all(np.array_equal(a.inputs[k], b.inputs[k]) for k in a.inputs)
    assert np.array_equal(a.values, b.values, equal_nan=True)
    assert list(a.lines) == [2, 3, 4] and list(b.lines) == [4, 6, 7]
    # A table given in Python may carry anything in a column the model does not use.
    table = {k: a.inputs[k] for k in a.inputs} | {"drawbar_pull": a.values[:, 0], "operator": ["x", "y", "z"]}
    with pytest.warns(UserWarning, match="'operator'"):
        c = from_columns(table)
    assert np.array_equal(c.values[:, 0], a.values[:, 0])


def test_slip_and_slip_angle_of_the_registry_ranges_only_are_skipped(tmp_path):
    lo_slip = dw.BOUNDS["slip"].lo
    text = ("diameter,width,load,slip,slip_angle_deg,lateral_force\n"
            f"0.3,0.15,50,{lo_slip - 0.5},0,1\n0.3,0.15,50,0.2,10,2\n0.3,0.15,50,0.2,{dw.BOUNDS['slip_angle_deg'].hi + 1},3\n")
    path = tmp_path / "states.csv"
    path.write_text(text)
    with pytest.raises(dw.ParameterError, match=r"row 1 \(line 2\), column slip"):
        read_csv(path)
    with pytest.warns(UserWarning, match=r"skipped 2 of 3 rows.*slip outside.*slip_angle_deg outside"):
        data = read_csv(path, skip_outside=True)
    assert data.rows == 1 and [s.line for s in data.skipped] == [2, 4]
    # A load or a size out of range stays an error: a typo, not a state the model lacks.
    path.write_text(text.replace("0.3,0.15,50,0.2,10", "0.3,0.15,-50,0.2,10"))
    with pytest.raises(dw.ParameterError, match="column load"):
        read_csv(path, skip_outside=True)


def test_nominal_slip_angles_group_the_scattered_yaw():
    table = {"diameter": np.full(7, 0.3), "width": np.full(7, 0.15), "load": np.full(7, 50.0),
             "slip": np.full(7, 0.2), "slip_angle_deg": np.array([0.1, 15.1, 0.0, 14.9, 30.4, 29.6, 0.3]),
             "drawbar_pull": np.ones(7)}
    groups = dw.slip_angle_groups(from_columns(table))
    assert [g[0] for g in groups] == [0.1, 15.0, 30.0]
    assert [list(g[1]) for g in groups] == [[0, 2, 6], [1, 3], [4, 5]]


def test_lateral_force_and_aligning_moment_fit_the_side_slip_keys():
    """Noise-free F_y and M_z from the SciPy reference (`travel`) at slip angles 5–30°:
    with only those columns, the fit finds the side walls' shear modulus and the friction
    angle it was given."""
    soil = fd.reference_soil()
    truth = {"K_lateral": 0.03, "phi_deg": 30.0}
    soil["K_lateral"] = truth["K_lateral"]
    rows = []
    for beta in (5.0, 15.0, 30.0):
        for slip in (0.1, 0.4):
            for load in fd.LOADS:
                r = fd.ref.travel(0.3, 0.15, load, slip, soil, slip_angle=math.radians(beta))
                rows.append((0.3, 0.15, load, slip, beta, r["lateral_force"], r["aligning_moment"]))
    names = ("diameter", "width", "load", "slip", "slip_angle_deg", "lateral_force", "aligning_moment")
    table = dict(zip(names, np.array(rows).T))
    table.update({"lateral_force_sd": np.full(len(rows), 0.1), "aligning_moment_sd": np.full(len(rows), 0.01)})
    fixed = {k: v for k, v in fd.TRUTH_DEG.items() if k != "phi_deg"}
    result = dw.fit(table, tuple(truth), settings={**fixed, "K_lateral": 0.015, "phi_deg": 34.0}, starts=2)
    assert set(result.residuals) == {"lateral_force", "aligning_moment"}
    assert result.converged and result.chi_squared < 1e-6
    for k, v in truth.items():
        assert result.values[k] == pytest.approx(v, rel=1e-5), k


def test_a_row_without_a_solution_is_counted_not_compared():
    table = {"diameter": np.array([0.3, 0.3, 0.3]), "width": np.array([0.15, 0.15, 0.15]),
             "load": np.array([50.0, 1e5, 60.0]), "slip": np.array([0.2, 0.2, 0.4]),
             "drawbar_pull": np.array([5.0, 5.0, 6.0])}
    result = dw.predict(table, "liu2012")
    assert result.unsolved == 1 and result.status[1] != 0 and result.errors["drawbar_pull"]["rows"] == 2
    soil = dw.soil_preset("liu2012")
    expected = [float(dw.rolling_performance(dw.Wheel(0.3, 0.15), soil, w, i).drawbar_pull)
                for w, i in ((50.0, 0.2), (60.0, 0.4))]
    assert result.errors["drawbar_pull"]["mean_error"] == pytest.approx(np.mean(np.array(expected) - [5.0, 6.0]),
                                                                        rel=1e-10)
    # Over a subset of the rows (a mask or indices): the same measures of those rows.
    assert result.errors_over(np.ones(3, dtype=bool)) == result.errors
    first = result.errors_over([0])["drawbar_pull"]
    assert first["rows"] == 1 and first["mean_error"] == pytest.approx(expected[0] - 5.0, rel=1e-10)
    assert first["mean_abs_normalised"] == pytest.approx(abs(expected[0] - 5.0) / 50.0, rel=1e-10)


def _validation_script():
    import importlib.util
    import pathlib

    path = pathlib.Path(__file__).resolve().parents[1] / "benchmarks" / "validation.py"
    spec = importlib.util.spec_from_file_location("benchmarks_validation", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_validation_page_states_each_check_as_its_numbers_decide():
    script = _validation_script()

    def errors(**shares):
        return {k: {"rows": 5, "mean_abs_normalised": v} for k, v in shares.items()}

    fit = {"keys": ["n"], "values": {"n": 1.0}, "stderr": {"n": 0.1}, "converged": True, "message": "converged",
           "rows": 10, "measurements": 30, "unidentifiable": []}
    results = {
        "series": SHIPPED, "rows": 81, "rows_posed": 81, "rows_skipped": 0, "skipped": "", "straight_rows": 27,
        "settings": {}, "start": {"n": 1.0}, "starts": 4, "fits": {"straight": fit, "all": fit},
        "errors": {
            "start": {"all": errors(drawbar_pull=0.5)},
            "fit_straight": {"all": errors(lateral_force=0.03, drawbar_pull=0.03),
                             "0": errors(lateral_force=0.01, drawbar_pull=0.01),
                             "15": errors(lateral_force=0.049, drawbar_pull=0.02),
                             "30": errors(lateral_force=0.051, drawbar_pull=0.04),
                             "30|skidding": errors(lateral_force=0.2, drawbar_pull=0.3)},
            "fit_all": {"all": errors(lateral_force=0.02, drawbar_pull=0.03, sinkage=0.049)},
        },
    }
    rows = {line.split(" | ")[0].lstrip("| "): line for line in script._checks(results)}
    lateral = next(v for k, v in rows.items() if "lateral_force" in k)
    pull = next(v for k, v in rows.items() if "drawbar_pull" in k)
    assert "5.1% (worst slip angle) | does not hold" in lateral
    assert "4.0% (worst slip angle) | holds" in pull
    assert "4.9% (sinkage) | holds" in next(v for k, v in rows.items() if "every output" in k)
    assert "81 of 81 | holds" in next(v for k, v in rows.items() if "every row" in k)
    page = script.markdown(results)
    assert "| 0° (fitted) | 5 |" in page and "| 15° | 5 | 4.9% | 2.0% |" in page
    assert "| 30°, skidding (i < 0) | 5 | 20.0% | 30.0% |" in page   # shown, but the checks are the angles' own
    results["rows_posed"], results["rows_skipped"] = 70, 11
    assert "70 of 81 | does not hold" in "\n".join(script._checks(results))


def test_a_served_predict_prints_what_it_prints_in_its_own_process(tmp_path):
    """`predict` is a quick command of the resident server: its answer and its warning
    lines, the second time too, are those of a process of its own."""
    import os
    import subprocess
    import sys

    def run(args, served):
        env = dict(os.environ, DIFFWHEEL_CACHE_DIR=str(tmp_path / ("served" if served else "own")),
                   DIFFWHEEL_SERVER="on" if served else "off")
        return subprocess.run([sys.executable, "-m", "diffwheel", *args], capture_output=True, text=True, env=env,
                              timeout=900)

    args = ["predict", SHIPPED, "--soil", "lunar-nominal", "--json"]
    try:
        here = run(args, served=False)
        assert here.returncode == 0 and "ignoring columns" in here.stderr, here.stderr
        for _ in range(2):
            there = run(args, served=True)
            assert (there.returncode, there.stdout, there.stderr) == (here.returncode, here.stdout, here.stderr)
        bad = run(["predict", SHIPPED, "--soil", "lunar-nominal", "--set", "xi=2"], served=True)
        assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "xi" in bad.stderr
    finally:
        run(["server", "stop"], served=True)


def test_the_reader_takes_the_states_the_registry_allows(tmp_path, monkeypatch):
    """The reader holds no range of its own: once the registry admits skidding (slip < 0)
    and a wheel yawed the other way, it reads them."""
    path = tmp_path / "skid.csv"
    path.write_text("diameter,width,load,slip,slip_angle_deg,drawbar_pull\n0.3,0.15,50,-0.5,-10,-4\n"
                    "0.3,0.15,50,0.2,10,2\n")
    if dw.BOUNDS["slip"].contains(-0.5) and dw.BOUNDS["slip_angle_deg"].contains(-10.0):
        assert read_csv(path).rows == 2   # the registry admits them already
    else:
        with pytest.raises(dw.ParameterError):
            read_csv(path)
    monkeypatch.setitem(dw.BOUNDS, "slip", dw.Bound(-1.0, 1.0, True, False, "1"))
    monkeypatch.setitem(dw.BOUNDS, "slip_angle_deg", dw.Bound(-90.0, 90.0, False, True, "deg"))
    data = read_csv(path)
    assert data.rows == 2 and list(data.inputs["slip"]) == [-0.5, 0.2] and list(data.inputs["slip_angle_deg"]) == [-10, 10]


@pytest.mark.parametrize("argv, named", [(["--all-keys", "n,phi"], "--all-keys: unknown key 'phi'"),
                                         (["--straight-keys", "n,n"], "--straight-keys: n is given more than once"),
                                         (["--set", "lateral_shear=dahlx"], "lateral_shear must be one of")])
def test_the_validation_script_refuses_a_bad_key_before_its_fits(argv, named, tmp_path, capsys, monkeypatch):
    script = _validation_script()

    def no_fits(*args, **kwargs):
        raise AssertionError("the fits started")

    monkeypatch.setattr(script, "run", no_fits)
    assert script.main([*argv, "--docs", str(tmp_path), "--name", "v"]) == 2
    err = capsys.readouterr().err
    assert named in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert not any(tmp_path.iterdir())
