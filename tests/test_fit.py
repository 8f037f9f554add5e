"""`diffwheel fit` and `dw.fit`: calibration to synthetic tests made by the SciPy reference
(which shares no code with the model), the honesty of the uncertainties, what the data
cannot determine, priors, and the command line's answers to bad data.

The reference is evaluated once per design; trials re-noise it, and every fit of one
design shape runs the same compiled program.
"""

import json
import math
import subprocess
import sys
from pathlib import Path

import fit_data as fd
import numpy as np
import pytest

import diffwheel as dw
from diffwheel import optim
from diffwheel.cli._commands import main

ROOT = Path(__file__).resolve().parents[1]
STARTS = 8
TRIALS = 30


@pytest.fixture(scope="module")
def clean():
    return fd.series()


@pytest.fixture(scope="module")
def one_width():
    """One wheel at four loads: the widths no longer separate kc from kphi."""
    return fd.series(wheels=((0.30, 0.15),), loads=(30.0, 50.0, 70.0, 90.0))


@pytest.fixture(scope="module")
def trials(clean):
    """TRIALS fits of re-noised data, noise estimated from the residuals."""
    return [dw.fit(fd.noisy(clean, seed), fd.KEYS, starts=STARTS, seed=seed) for seed in range(TRIALS)]


def test_truth_lies_within_two_standard_errors_in_most_trials(trials):
    inside = np.array([[abs(r.values[k] - fd.TRUTH_DEG[k]) <= 2 * r.stderr[k] for k in fd.KEYS] for r in trials])
    assert all(r.converged for r in trials)
    # Nominal 95 %: at least 85 % over every interval, and no parameter far below it.
    assert inside.mean() >= 0.85, inside.mean(axis=0)
    assert inside.mean(axis=0).min() >= 0.75, dict(zip(fd.KEYS, inside.mean(axis=0)))


def test_rms_residual_and_estimated_noise_are_at_the_noise_level(trials):
    for k, sigma in fd.NOISE.items():
        rms = np.array([r.residuals[k]["rms"] for r in trials]) / sigma
        estimated = np.array([r.noise[k]["sd"] for r in trials]) / sigma
        # 60 values for 6 parameters: the residual RMS is about sqrt(1 - 6/60) of the noise.
        assert 0.85 <= rms.mean() <= 1.05, (k, rms.mean())
        assert 0.9 <= estimated.mean() <= 1.1, (k, estimated.mean())
        assert all(r.noise[k]["estimated"] for r in trials)


def test_fit_of_noise_free_data_recovers_the_truth(clean):
    # The reference and the model agree to ~1e-10: the fit must land on the truth.
    given = fd.noisy(clean, 0, noise={k: 0.0 for k in fd.OUTPUTS})
    given.update({f"{k}_sd": np.full(len(clean["slip"]), s) for k, s in fd.NOISE.items()})
    result = dw.fit(given, fd.KEYS, starts=STARTS)
    assert result.converged and result.unidentifiable == []
    for k in fd.KEYS:
        assert result.values[k] == pytest.approx(fd.TRUTH_DEG[k], rel=1e-5), k
        assert 0 < result.stderr[k] < 0.5 * abs(fd.TRUTH_DEG[k]), k
    assert all(not n["estimated"] and n["sd"] == pytest.approx(fd.NOISE[k]) for k, n in result.noise.items())
    assert result.chi_squared < 1e-6


def test_given_standard_deviations_give_intervals_that_cover(clean):
    results = [dw.fit(fd.noisy(clean, 100 + seed, with_sd=True), fd.KEYS, starts=STARTS) for seed in range(10)]
    inside = np.array([[abs(r.values[k] - fd.TRUTH_DEG[k]) <= 2 * r.stderr[k] for k in fd.KEYS] for r in results])
    assert inside.mean() >= 0.85


def test_kc_and_kphi_from_one_width_are_named_unidentifiable(one_width):
    result = dw.fit(fd.noisy(one_width, 7), fd.KEYS, starts=STARTS)
    pair = [s for s in result.unidentifiable if "kc" in s and "kphi" in s]
    assert len(pair) == 1 and "combination" in pair[0], result.unidentifiable
    assert len(result.unidentifiable) == 1, result.unidentifiable
    # Bekker: sigma = (kc/B + kphi) z^n, so at one width only kc/B + kphi is measured.
    assert math.isinf(result.stderr["kc"]) and math.isinf(result.stderr["kphi"])
    assert result.correlation[1, 2] == pytest.approx(-1.0, abs=1e-3)
    k_eq = result.values["kc"] / 0.15 + result.values["kphi"]
    assert k_eq == pytest.approx(fd.TRUTH_DEG["kc"] / 0.15 + fd.TRUTH_DEG["kphi"], rel=0.3)
    printed = result.as_json()
    assert printed["parameters"]["kc"]["stderr"] is None and json.dumps(printed)


def test_a_prior_sets_the_parameter_the_data_cannot(one_width):
    prior = (3.0e4, 2.0e3)
    result = dw.fit(fd.noisy(one_width, 7), fd.KEYS, starts=STARTS, priors={"kc": prior})
    assert result.values["kc"] == pytest.approx(prior[0], abs=0.5 * prior[1])
    assert 0.9 * prior[1] <= result.stderr["kc"] <= prior[1] * 1.001
    # The data fix kc/B + kphi; with kc from its prior, kphi takes up the difference.
    unfitted = dw.fit(fd.noisy(one_width, 7), fd.KEYS, starts=STARTS)
    k_eq = unfitted.values["kc"] / 0.15 + unfitted.values["kphi"]
    assert result.values["kphi"] == pytest.approx(k_eq - result.values["kc"] / 0.15, rel=0.02)
    assert math.isfinite(result.stderr["kphi"])
    assert any("kc" in s and "prior" in s for s in result.unidentifiable), result.unidentifiable


@pytest.fixture(scope="module")
def data_file(clean, tmp_path_factory):
    path = tmp_path_factory.mktemp("fit") / "tests.csv"
    fd.write_csv(path, fd.noisy(clean, 3))
    return path


def test_command_prints_the_schema_and_writes_a_usable_soil(data_file, tmp_path, capsys):
    out = tmp_path / "calibrated"
    args = ["fit", str(data_file), "--fit", ",".join(fd.KEYS), "--starts", str(STARTS), "--out", str(out), "--json"]
    assert main(args) == 0
    printed = json.loads(capsys.readouterr().out)
    assert list(printed) == ["parameters", "converged", "follows_data", "message", "residuals", "correlation",
                             "unidentifiable", "bounds", "starts"]
    assert list(printed["parameters"]) == list(fd.KEYS) and printed["starts"] == STARTS and printed["converged"]
    assert all(set(v) == {"value", "stderr", "at_bound"} for v in printed["parameters"].values())
    assert printed["follows_data"] and printed["message"] == "converged" and printed["bounds"] == []
    assert set(printed["residuals"]) == set(fd.OUTPUTS)
    for k, r in printed["residuals"].items():
        span = np.ptp(fd.noisy(fd.series(), 3)[k])
        assert r["rms_relative"] == pytest.approx(r["rms"] / span, rel=1e-9)
    assert printed["correlation"]["kc"]["kc"] == pytest.approx(1.0)
    assert sorted(p.name for p in out.iterdir()) == ["REPORT.md", "fit.json", "fit.png", "soil.toml"]
    # Every command reads the soil file as --soil reads it.
    soil, _, inputs = dw.resolve_inputs(str(out / "soil.toml"))
    for k in fd.KEYS:
        assert inputs[k]["value"] == pytest.approx(printed["parameters"][k]["value"], rel=1e-12), k
    assert float(soil.K) == pytest.approx(printed["parameters"]["K"]["value"], rel=1e-12)
    assert "kphi" in (out / "REPORT.md").read_text()
    # A rover file designs on the calibrated soil and its covariance, as `fit` wrote them.
    rover = (ROOT / "examples" / "lunar_rover.toml").read_text().split("[soil_sd]")[0]
    rover = rover.replace('soil = "lunar-nominal"', 'soil = "soil.toml"\nsoil_covariance = "fit.json"')
    (out / "rover.toml").write_text(rover)
    spec = optim.load_rover(out / "rover.toml")
    written = json.loads((out / "fit.json").read_text())["covariance"]
    assert spec.soil_keys == tuple(written) and set(spec.soil_keys) == set(fd.KEYS)
    np.testing.assert_array_equal(spec.soil_covariance, [[written[a][b] for b in spec.soil_keys] for a in spec.soil_keys])
    assert spec.inputs["kphi"]["value"] == pytest.approx(printed["parameters"]["kphi"]["value"], rel=1e-12)
    assert spec.uncertain
    (out / "rover.toml").unlink()
    # Again into the same folder: refused without --overwrite, before any work.
    assert main(args) == 2 and "--overwrite" in capsys.readouterr().err


def _rows(path):
    lines = path.read_text().splitlines()
    return lines[0].split(","), [line.split(",") for line in lines[1:]]


def _variant(data_file, tmp_path, edit):
    header, rows = _rows(data_file)
    header, rows = edit(header, rows)
    path = tmp_path / "bad.csv"
    path.write_text("\n".join(",".join(r) for r in [header, *rows]) + "\n")
    return path


def _set(column, row, value):
    def edit(header, rows):
        rows[row - 1][header.index(column)] = value
        return header, rows
    return edit


def _drop(column):
    def edit(header, rows):
        j = header.index(column)
        return [h for i, h in enumerate(header) if i != j], [[c for i, c in enumerate(r) if i != j] for r in rows]
    return edit


def _rename(column, name):
    def edit(header, rows):
        return [name if h == column else h for h in header], rows
    return edit


def _keep(rows_kept, columns):
    def edit(header, rows):
        js = [header.index(c) for c in columns]
        return [header[j] for j in js], [[r[j] for j in js] for r in rows[:rows_kept]]
    return edit


@pytest.mark.parametrize("edit,needles", [
    (_drop("slip"), ["missing column", "slip"]),
    (_rename("torque", "torqe"), ["unknown column", "torqe", "did you mean 'torque'"]),
    (_set("load", 3, "-40"), ["row 3 (line 4)", "load"]),
    (_set("slip", 5, "1.0"), ["row 5", "slip"]),
    (_set("torque", 2, "nan"), ["row 2", "torque"]),
    (_set("width", 4, ""), ["row 4", "width", "empty"]),
    (_set("diameter", 6, "big"), ["row 6", "diameter"]),
    (_set("load", 7, "1e4"), ["row 7", "load", "axle"]),
    (_keep(1, ["diameter", "width", "load", "slip", "torque"]), ["1 measured values", "6 fitted"]),
])
def test_bad_data_is_one_line_naming_the_row_and_column(data_file, tmp_path, capsys, edit, needles):
    bad = _variant(data_file, tmp_path, edit)
    out = tmp_path / "never"
    assert main(["fit", str(bad), "--fit", ",".join(fd.KEYS), "--starts", str(STARTS), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err and err.startswith("diffwheel: error: "), err
    assert all(n in err for n in needles), err
    assert not out.exists()


@pytest.mark.parametrize("extra,needles", [
    (["--fit", "n,frobnicate"], ["--fit", "frobnicate"]),
    (["--fit", "n,n"], ["--fit", "more than once"]),
    (["--fit", "n,kc", "--prior", "phi_deg=30"], ["--prior", "KEY=MEAN:SD"]),
    (["--fit", "n,kc", "--prior", "phi_deg=30:2"], ["--prior", "phi_deg", "not fitted"]),
    (["--fit", "n,kc", "--prior", "n=1:0"], ["--prior", "sd"]),
    (["--fit", "n,kc", "--prior", "n=9:0.1"], ["n must be"]),
    (["--fit", "n,kc", "--starts", "0"], ["starts"]),
])
def test_bad_options_are_one_line_naming_the_option(data_file, capsys, extra, needles):
    assert main(["fit", str(data_file), *extra]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and all(n in err for n in needles), err


def _grousered_series():
    """Noise-free tests of a grousered wheel at a slip angle, from the reference's `travel`."""
    h_g, n_g, beta_deg = 0.01, 18.0, 10.0
    soil = fd.reference_soil()
    rows = []
    for diameter, width in fd.WHEELS:
        for load in fd.LOADS:
            for slip in fd.SLIPS[1::2]:
                r = fd.ref.travel(diameter, width, load, float(slip), soil, slip_angle=math.radians(beta_deg),
                                  grouser_height=h_g, grouser_count=n_g)
                rows.append((diameter, width, h_g, n_g, load, float(slip), beta_deg, *(r[k] for k in fd.OUTPUTS)))
    names = ("diameter", "width", "grouser_height", "grouser_count", "load", "slip", "slip_angle_deg", *fd.OUTPUTS)
    table = dict(zip(names, np.array(rows).T))
    table.update({f"{k}_sd": np.full(len(rows), s) for k, s in fd.NOISE.items()})
    return table


def test_grousers_and_slip_angle_columns_enter_the_fit():
    table = _grousered_series()
    keys = ("c", "phi_deg", "K")
    fixed = {k: v for k, v in fd.TRUTH_DEG.items() if k not in keys}
    result = dw.fit(table, keys, settings=fixed, starts=4)
    assert result.converged and result.chi_squared < 1e-6
    for k in keys:
        assert result.values[k] == pytest.approx(fd.TRUTH_DEG[k], rel=1e-5), k
    # An optional column, once given, needs a value in every row; its range is the registry's.
    for column, value, needles in (("grouser_height", np.nan, ["row 2", "grouser_height"]),
                                   ("slip_angle_deg", 95.0, ["row 2", "slip_angle_deg", "90"])):
        bad = {k: v.copy() for k, v in table.items()}
        bad[column][1] = value
        with pytest.raises(dw.ParameterError) as err:
            dw.fit(bad, keys, settings=fixed)
        assert all(n in str(err.value) for n in needles), str(err.value)


def test_sd_columns_are_checked_where_the_output_is_measured(tmp_path):
    table = fd.noisy(fd.series(wheels=((0.3, 0.15),), loads=(50.0,), slips=(0.1, 0.3, 0.5)), 0, with_sd=True)
    table["torque_sd"][1] = 0.0
    with pytest.raises(dw.ParameterError, match=r"data row 2, column torque_sd"):
        dw.fit(table, ["n"])
    table["torque_sd"][1] = np.nan
    with pytest.raises(dw.ParameterError, match=r"data row 2, column torque_sd: empty"):
        dw.fit(table, ["n"])


def test_coordinates_keep_every_fitted_key_inside_its_range():
    import jax.numpy as jnp

    from diffwheel.calibration._fit import Coordinate, _fixed_values, _to_x, _to_z

    base = dw.soil_preset()
    for key in dw.FIT_KEYS:
        keys = (key,)
        c, bound = Coordinate.of(key), dw.SOIL_QUANTITIES[key].bound
        fixed = _fixed_values(base, keys)
        a, b = c.box(fixed)
        top = b if math.isfinite(b) else a + 60.0
        for z in np.linspace(a, top, 7):
            x = float(_to_x(jnp.asarray([z]), (c,), base)[0])
            assert bound.contains(x), (key, z, x)
        inside = 0.5 if key != "n1" else 0.2
        z = _to_z([inside], (c,), fixed, [(a, b)])
        assert float(_to_x(jnp.asarray(z), (c,), base)[0]) == pytest.approx(inside, rel=1e-12), key
    assert Coordinate.of("kphi").log and not Coordinate.of("n1").log
    # The joint ranges at the ends of both boxes: c1 + c2 < 1 and n + n1 > 0, as the loader reads them.
    for pair in (("c1", "c2"), ("n", "n1")):
        coordinates = tuple(Coordinate.of(k) for k in pair)
        boxes = [cc.box(_fixed_values(base, pair)) for cc in coordinates]
        for corner in ((0, 0), (0, 1), (1, 0), (1, 1)):
            z = jnp.asarray([box[i] for box, i in zip(boxes, corner)])
            x = dict(zip(pair, (float(v) for v in _to_x(z, coordinates, base))))
            settings = {**{k: float(dw.soil_vector(base, (k,))[0]) for k in ("c1", "c2", "n")}, **x}
            dw.build_inputs(settings)
            assert all(dw.BOUNDS[k].contains(v) for k, v in x.items()), x


def test_console_script_answers_bad_data_without_a_traceback(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("diameter,width,load,slip,torque\n0.3,0.15,50,0.2,1.0\n0.3,0.15,50,1.5,2.0\n")
    proc = subprocess.run([sys.executable, "-m", "diffwheel", "fit", str(bad), "--fit", "n"],
                          capture_output=True, text=True)
    assert proc.returncode == 2 and proc.stdout == ""
    assert proc.stderr.count("\n") == 1 and "row 2 (line 3), column slip" in proc.stderr


def test_a_row_sinking_past_its_axle_at_the_fit_is_an_error_naming_it(clean, monkeypatch):
    from diffwheel.calibration import _fit

    solve = _fit._solve

    def sinking_at_the_end(*args, **kw):
        out = solve(*args, **kw)
        return {**out, "status": out["status"].at[:, 1].set(int(dw.Status.SINKS_PAST_AXLE))}

    monkeypatch.setattr(_fit, "_solve", sinking_at_the_end)
    with pytest.raises(dw.ParameterError, match=r"data row 2, column load: at the fitted soil .*axle"):
        dw.fit(fd.noisy(clean, 0), fd.KEYS, starts=STARTS)


# --- issue 27: bounds, priors from a soil file, --fit auto, cross-validation -------------

def _model_series(wheels, loads, slips, truth_deg=fd.TRUTH_DEG):
    """Noise-free columns from the model itself (the statistics' tests: the model is right)."""
    import jax.numpy as jnp

    from diffwheel.calibration._fit_model import _model_rows, _predict

    rows = [(d, b, w, float(i)) for d, b in wheels for w in loads for i in slips]
    columns = {k: np.array(v) for k, v in zip(("diameter", "width", "load", "slip"), zip(*rows))}
    soil = dw.Soil.from_degrees(**{**{k: v for k, v in fd.BASE.items() if k != "phi"},
                                   "phi_deg": math.degrees(fd.BASE["phi"]), **truth_deg})
    pred, status = _predict(jnp.zeros(0), soil, dw.Options(), _model_rows(columns), ())
    assert (np.asarray(status) == 0).all()
    return {**columns, **dict(zip(fd.OUTPUTS, np.asarray(pred).T))}


def test_cross_validated_error_is_the_noise_level_on_model_data():
    clean = _model_series(fd.WHEELS, (30.0, 45.0, 60.0, 75.0, 90.0, 105.0), fd.SLIPS)
    ratios = {k: [] for k in fd.OUTPUTS}
    for seed in range(4):
        result = dw.fit(fd.noisy(clean, 40 + seed), fd.KEYS, starts=STARTS, cross_validate="load")
        cv = result.cross_validation
        assert result.converged and cv["by"] == "load" and len(cv["groups"]) == 6
        assert all(g["converged"] and g["rows"] == 10 for g in cv["groups"])
        for k in fd.OUTPUTS:
            assert cv["outputs"][k]["predicted"] == cv["outputs"][k]["measured"] == 60
            ratios[k].append(cv["outputs"][k]["prediction_rms"] / fd.NOISE[k])
            # Predicting data it did not see is no better than fitting data it saw.
            assert cv["outputs"][k]["prediction_rms"] >= cv["outputs"][k]["fit_rms"]
    for k, r in ratios.items():
        assert abs(np.mean(r) - 1) <= 0.2, (k, r)
    printed = result.as_json()
    assert printed["cross_validation"]["outputs"].keys() == set(fd.OUTPUTS) and json.dumps(printed)


def test_cross_validation_is_in_the_text_json_report_and_figure(data_file, tmp_path, capsys):
    out = tmp_path / "cv"
    args = ["fit", str(data_file), "--fit", ",".join(fd.KEYS), "--starts", str(STARTS), "--cross-validate", "wheel"]
    assert main(args + ["--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "cross-validation, leave one wheel out (2 groups)" in text and "prediction RMS" in text
    assert sorted(p.name for p in out.iterdir()) == ["REPORT.md", "cv.png", "fit.json", "fit.png", "soil.toml"]
    report = (out / "REPORT.md").read_text()
    assert "## How well it predicts: leave one wheel out" in report and "](cv.png)" in report
    written = json.loads((out / "fit.json").read_text())["cross_validation"]
    assert [g["rows"] for g in written["groups"]] == [10, 10]
    assert main(["fit", str(data_file), "--fit", "n", "--cross-validate", "yaw"]) == 2
    assert "--cross-validate" in capsys.readouterr().err


def test_a_fit_pushed_to_an_end_says_so_and_its_soil_loads(tmp_path, capsys):
    # Cohesionless data: the best c is 0, the closed lower end of its range.
    clean = _model_series(fd.WHEELS, fd.LOADS, fd.SLIPS, {**fd.TRUTH_DEG, "c": 0.0})
    table = fd.noisy(clean, 5, noise={k: 0.0 for k in fd.OUTPUTS})
    table.update({f"{k}_sd": np.full(len(table["slip"]), s) for k, s in fd.NOISE.items()})
    path = tmp_path / "sand.csv"
    fd.write_csv(path, table)
    out = tmp_path / "calibrated"
    fixed = [a for k in ("n", "kc", "kphi", "K") for a in ("--set", f"{k}={fd.TRUTH_DEG[k]!r}")]
    args = ["fit", str(path), "--fit", "c,phi_deg", "--starts", "4", *fixed]
    assert main(args + ["--json", "--out", str(out)]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed["converged"] and printed["parameters"]["c"]["at_bound"] == "lower"
    assert printed["parameters"]["phi_deg"]["at_bound"] is None
    assert printed["parameters"]["phi_deg"]["value"] == pytest.approx(fd.TRUTH_DEG["phi_deg"], rel=1e-6)
    assert any(s.startswith("c is at its lower end, 0") for s in printed["bounds"])
    assert "## Parameters at an end of their range" in (out / "REPORT.md").read_text()
    soil, _, inputs = dw.resolve_inputs(str(out / "soil.toml"))
    assert inputs["c"]["value"] == printed["parameters"]["c"]["value"] > 0
    assert main(args) == 0
    assert "at an end: c is at its lower end, 0" in capsys.readouterr().out


def test_prior_soil_makes_a_prior_of_every_fitted_key_and_flags_conflicts(data_file, tmp_path, capsys):
    tests = tmp_path / "soil_tests.toml"
    values = {**fd.TRUTH_DEG, "phi_deg": 45.0}     # a shear box far from the truth, 30°
    tests.write_text('preset = "liu2012"\n' + "".join(f"{k} = {v!r}\n" for k, v in values.items()))
    result = dw.fit(data_file, fd.KEYS, starts=STARTS, prior_soil=f"{tests}:0.05", priors={"K": (0.02, 0.01)})
    assert result.priors["phi_deg"] == (45.0, pytest.approx(2.25)) and result.priors["K"] == (0.02, 0.01)
    assert set(result.priors) == set(fd.KEYS)
    assert [s.split(" = ")[0] for s in result.prior_conflicts] == ["phi_deg"], result.prior_conflicts
    assert main(["fit", str(data_file), "--fit", "phi_deg,c", "--prior-soil", f"{tests}:0.05", "--json",
                 "--starts", "4"]) in (0, 1)
    printed = json.loads(capsys.readouterr().out)
    assert printed["prior_conflicts"] and "phi_deg" in printed["prior_conflicts"][0]
    for bad in (f"{tests}", f"{tests}:0", f"{tests}:x", f"{tmp_path / 'none.toml'}:0.1"):
        assert main(["fit", str(data_file), "--fit", "c", "--prior-soil", bad]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and ("--prior-soil" in err or "no such file" in err), err


def test_fit_auto_keeps_what_the_data_determine(one_width, clean):
    # At one width only kc/B + kphi is measured: auto keeps one of kc, kphi.
    result = dw.fit(fd.noisy(one_width, 7), "auto:" + ",".join(fd.KEYS), starts=STARTS)
    assert result.converged and result.auto["candidates"] == list(fd.KEYS)
    assert not {"kc", "kphi"} <= set(result.keys) and set(result.keys) >= {"c", "phi_deg", "K"}, result.auto
    assert set(result.auto["fixed"]) == set(fd.KEYS) - set(result.keys)
    assert all(v["reason"] for v in result.auto["fixed"].values()) and result.unidentifiable == []
    # Two widths separate them: every candidate is kept.
    both = dw.fit(fd.noisy(clean, 7), "auto:" + ",".join(fd.KEYS), starts=STARTS)
    assert both.keys == fd.KEYS and both.auto["fixed"] == {} and both.converged
    assert "auto" in both.as_json() and "Which parameters the data determine" in both.report()


# --- issue 29: answers that are what they claim ------------------------------------------

def test_data_no_soil_can_fit_are_not_reported_as_a_fit(tmp_path, capsys):
    path = tmp_path / "impossible.csv"
    path.write_text("diameter,width,load,slip,drawbar_pull\n" +
                    "".join(f"0.3,0.15,40,{i},{1000 + k}\n" for k, i in enumerate((0.1, 0.2, 0.3, 0.4, 0.5))))
    assert main(["fit", str(path), "--fit", "kc,kphi,phi_deg", "--starts", "4", "--json"]) == 1
    printed = json.loads(capsys.readouterr().out)
    assert not printed["follows_data"] and "does not follow these data" in printed["message"]
    assert main(["fit", str(path), "--fit", "kc,kphi,phi_deg", "--starts", "4"]) == 1
    captured = capsys.readouterr()
    assert "does NOT follow these data" in captured.out and "not usable" in captured.err


@pytest.mark.parametrize("text,needle", [
    # σ given: 2 values for 2 parameters.
    ("diameter,width,load,slip,drawbar_pull,drawbar_pull_sd\n0.3,0.15,40,0.2,10.0,1.0\n0.3,0.15,40,0.3,12.0,1.0\n",
     "2 measured values for 2 fitted parameters"),
    # σ estimated: 4 values in all, but 2 of each output, whose residuals two parameters could zero.
    ("diameter,width,load,slip,drawbar_pull,torque\n0.3,0.15,40,0.2,10.0,1.0\n0.3,0.15,40,0.3,12.0,1.2\n",
     "2 measured values of drawbar_pull (its noise is estimated) for 2 fitted parameters"),
])
def test_too_few_measurements_are_refused_by_one_rule(tmp_path, capsys, text, needle):
    path = tmp_path / "few.csv"
    path.write_text(text)
    assert main(["fit", str(path), "--fit", "c,phi_deg"]) == 2
    err = capsys.readouterr().err
    assert needle in err and "a fit needs more measured values than fitted parameters" in err, err


def test_a_huge_cell_leaks_no_numpy_warning(data_file, tmp_path, capsys):
    header, rows = _rows(data_file)
    rows[3][header.index("drawbar_pull")] = "1e308"
    path = tmp_path / "huge.csv"
    path.write_text("\n".join(",".join(r) for r in [header, *rows]) + "\n")
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        code = main(["fit", str(path), "--fit", "c,phi_deg", "--starts", "2", "--json"])
    captured = capsys.readouterr()
    assert "overflow" not in captured.err.lower() or "overflows its square" in captured.err, captured.err
    assert code in (1, 2)
    if code == 1:
        assert json.loads(captured.out)["follows_data"] is False


def test_an_undetermined_key_has_no_covariance_in_fit_json(one_width, tmp_path):
    result = dw.fit(fd.noisy(one_width, 7), fd.KEYS, starts=STARTS)
    result.write(tmp_path, figure=False)
    written = json.loads((tmp_path / "fit.json").read_text())
    assert written["parameters"]["kc"]["stderr"] is None
    assert written["covariance"]["kc"]["kc"] is None and written["covariance"]["kc"]["n"] is None
    assert written["covariance"]["n"]["n"] > 0
    rover = (ROOT / "examples" / "lunar_rover.toml").read_text().split("[soil_sd]")[0]
    rover = rover.replace('soil = "lunar-nominal"', 'soil = "soil.toml"\nsoil_covariance = "fit.json"')
    (tmp_path / "rover.toml").write_text(rover)
    with pytest.raises(dw.ParameterError, match=r"kc.*not determined"):
        optim.load_rover(tmp_path / "rover.toml")


def test_out_of_range_values_are_printed_with_their_digits(tmp_path):
    for settings, needle in (({"kphi": 100000000.00000018}, "got 100000000.00000018"),
                             ({"c1": 0.0}, "got 0.0"),
                             ({"c1": 0.5, "c2": 0.5}, "c1 + c2 = 1.0")):
        with pytest.raises(dw.ParameterError, match=needle.replace("+", r"\+").replace(".", r"\.")):
            dw.build_inputs(settings)
