"""Speed and memory of diffwheel against a plain SciPy baseline, in one run.

    python benchmarks/run.py [--quick] [--out FILE.json] [--only fit|startup|steered]

writes benchmarks/results.json (atomically; a --quick run writes the git-ignored
benchmarks/results-quick.json instead, so that it never replaces a full run's record) and
prints it; `--only fit` (or `startup`) runs the calibration (or command-line start-up)
benchmark alone and replaces only its section (and its targets) in the results file. Measured:

- steady-state points/s of the rolling model alone and of the full χ (rolling +
  steering + indices), compiled, over random feasible points;
- the cost of the gradient of χ with respect to every input (reverse mode) relative to
  one forward evaluation of χ, both in calls of the library's chunk size, in a process
  pinned to one core (and, for comparison, in one call over all the points, and the ratio
  of wall times in this unpinned process);
- compile time of the full model's chunk function;
- peak RSS (the sweep's process and its workers together) and points/s of a 10^7-point
  `diffwheel sweep` to .zarr in a subprocess (10^5 with --quick), including start-up,
  compilation and writing; on several cores it runs on a local Dask cluster of one
  worker process per core;
- the same work per point by the SciPy baseline `tests/reference.py` (adaptive QUADPACK
  quad at epsrel 1e-13 and brentq per point), and the ratios;
- where the time goes: the cost of each stage of the model, per point;
- one 16-start design optimisation, after compilation;
- a 6-parameter soil calibration to 60 measurements (`dw.fit`, one start, after
  compilation) against `scipy.optimize.least_squares` with finite differences on the
  SciPy reference, same start, same data; and `diffwheel fit` on that file as a process;
- whole command-line processes as a user meets them (`evaluate` with an empty and with a
  warm compilation cache, `optimise` and `reproduce` warm) against the SciPy reference's
  one-point process, and one `dw.evaluate` call after the first.

Every core is used: unless XLA_FLAGS is set, the host platform is split into one JAX
device per core.
"""

from __future__ import annotations

import os
import sys

os.environ.setdefault("XLA_FLAGS", f"--xla_force_host_platform_device_count={os.cpu_count()}")
# Compile times and first calls are measured as compiles, here and in the processes started
# from here: no persistent cache (`startup_seconds` gives its commands one of their own).
os.environ["DIFFWHEEL_CACHE_DIR"] = ""
# The programs a sweep runs, compiled as a user's are (not the tests' `quick`).
os.environ["DIFFWHEEL_COMPILE"] = "default"

import argparse  # noqa: E402
import compileall  # noqa: E402
import importlib.util  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import subprocess  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import diffwheel as dw  # noqa: E402
from diffwheel.model._contact import contact, load_capacity  # noqa: E402
from diffwheel.model._params import given  # noqa: E402
from diffwheel.model._steering import Y_NODES  # noqa: E402
from diffwheel.runtime._compile import jit  # noqa: E402
from diffwheel.runtime._io import write_text  # noqa: E402
from diffwheel.sweeps import _batch  # noqa: E402

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "tests"))
import fit_data  # noqa: E402
import reference  # noqa: E402

TARGETS = {"full_chi_points_per_second": 100_000, "rolling_points_per_second": 250_000,
           # The full model of a grousered wheel at a slip angle.
           "travel_points_per_second": 100_000,
           # The full model at a slip angle with the steered wheel's laws (`Options.steered()`).
           "steered_points_per_second": 100_000, "steered_gradient_over_forward": 3.0,
           "gradient_over_forward": 3.0, "compile_seconds": 10.0, "sweep_peak_rss_gb": 2.0,
           "speedup_over_scipy": 5_000, "optimisation_seconds": 10.0,
           # Whole command-line processes, as multiples of the SciPy reference's one-point process.
           "evaluate_warm_over_scipy": 1.5, "evaluate_cold_over_scipy": 4.0, "optimise_warm_over_scipy": 8.0,
           "reproduce_warm_seconds": 30.0, "evaluate_call_seconds": 1e-3,
           # A 6-parameter fit after compilation against SciPy's finite-difference least squares.
           "fit_speedup_over_scipy": 100.0,
           # A leave-one-out of 6 groups (`fit --cross-validate`) as a multiple of the fit alone.
           "cross_validation_over_one_fit": 3.0}
# Targets met at or below their value (the others at or above).
_AT_MOST = ("gradient_over_forward", "steered_gradient_over_forward", "compile_seconds", "sweep_peak_rss_gb", "optimisation_seconds",
            "evaluate_warm_over_scipy", "evaluate_cold_over_scipy", "optimise_warm_over_scipy",
            "reproduce_warm_seconds", "evaluate_call_seconds", "cross_validation_over_one_fit")
# The random points: the paper's soil, wheels and loads around its operating points.
RANGES = dict(diameter=(0.2, 0.4), width=(0.1, 0.2), load=(20.0, 80.0), slip=(0.05, 0.6))
YAW = np.radians(25.0)
# Grousers and slip angle of the travel benchmark (m, count, rad).
TRAVEL_RANGES = dict(grouser_height=(0.0, 0.02), grouser_count=(12.0, 24.0), slip_angle=(0.0, np.radians(30.0)))


def random_points(count: int, seed: int = 0, travel: bool = False) -> dict:
    rng = np.random.default_rng(seed)
    ranges = {**RANGES, **(TRAVEL_RANGES if travel else {})}
    points = {k: rng.uniform(lo, hi, count) for k, (lo, hi) in ranges.items()}
    if travel:
        points["grouser_count"] = np.round(points["grouser_count"])   # a whole number
    points["yaw"] = np.full(count, YAW)
    return points


def best_time(function, repeat: int = 3) -> float:
    """Shortest wall time of `repeat` calls (the machine may be shared)."""
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        jax.block_until_ready(function())
        times.append(time.perf_counter() - start)
    return min(times)


def rolling_outputs(values, soil, options):
    out = dw.rolling_performance(dw.Wheel(diameter=values["diameter"], width=values["width"]), soil, values["load"], values["slip"],
                                 options, throw=False)
    return {"drawbar_pull": out.drawbar_pull, "torque": out.torque, "sinkage": out.sinkage, "status": out.status}


def split(points: dict, size: int) -> list:
    """`points` (dict of equal-length arrays) in consecutive pieces of at most `size`."""
    total = len(next(iter(points.values())))
    return [{k: v[a:a + size] for k, v in points.items()} for a in range(0, total, size)]


def throughput(run, points: dict, soil, options) -> float:
    """Steady-state points/s of a `_batch.sharded` function over `points`, chunk by chunk."""
    total = len(points["diameter"])
    chunks = split(points, _batch.chunk_size(total))
    run(chunks[0], soil, options)  # compile
    return total / best_time(lambda: [run(c, soil, options) for c in chunks])


def compile_seconds(points: dict, soil, options) -> float:
    """First call of the full model's chunk function minus a steady call: compilation."""
    first = time.perf_counter()
    _batch.evaluate_chunk(points, soil, options)
    first = time.perf_counter() - first
    return first - best_time(lambda: _batch.evaluate_chunk(points, soil, options), repeat=2)


def gradient_ratio(count: int, soil, options, per_call: int = _batch.DEFAULT_CHUNK, points: dict | None = None) -> dict:
    """Time of d χ / d (every input) per point, relative to χ alone (one device, vmapped),
    over `count` points in calls of `per_call` points.

    Every batched path of the library evaluates in chunks of `_batch.DEFAULT_CHUNK`, in
    vectorised passes of `_batch.SUB_BATCH` points (`_batch.map_points`), and so do both
    programs here; the reverse pass keeps the forward pass's per-node arrays for its
    transpose, so that larger passes run from main memory and cost more per point (the
    JSON records one call of 16,384 too, mapped the same way).
    """
    points = random_points(count, seed=1) if points is None else points
    for key in _batch.SOIL_INPUTS:
        points[key] = np.full(count, float(given(getattr(soil, key))))  # n1 too: every input
    for key in _batch.OPTION_INPUTS:
        points[key] = np.full(count, float(getattr(options, key)))
    calls = split(points, per_call)

    def chi(values, soil, options):
        return _batch.point_outputs(values, soil, options)["chi"]

    # Mapped over each call as the library maps a chunk (`_batch.map_points`).
    forward = jit(lambda v: _batch.map_points(chi)(v, soil, options))
    reverse = jit(lambda v: _batch.map_points(jax.grad(chi))(v, soil, options))
    jax.block_until_ready((forward(calls[0]), reverse(calls[0])))
    # Alternately, so that the machine's drift meets both alike.
    times = [(best_time(lambda: [forward(c) for c in calls], repeat=1),
              best_time(lambda: [reverse(c) for c in calls], repeat=1)) for _ in range(5)]
    t_forward, t_reverse = (min(t) for t in zip(*times))
    return {"inputs": len(points), "points_per_call": min(per_call, count), "forward_us_per_point": 1e6 * t_forward / count,
            "gradient_us_per_point": 1e6 * t_reverse / count, "gradient_over_forward": t_reverse / t_forward}


def gradient_ratio_on_one_core(count: int, per_call: int = _batch.DEFAULT_CHUNK) -> dict:
    """`gradient_ratio` in a child process pinned to one core with one device: what each
    evaluation costs, as a sweep worker pays it. (In this process XLA spreads the large
    fusions of the forward pass over both cores, and much less of the gradient's loops, so
    that the ratio of wall times, also recorded, is larger.)"""
    # Pinned before JAX starts, as the sweep workers are (its thread pool reads the CPUs).
    code = (f"import json, os, sys; os.sched_setaffinity(0, {{{max(os.sched_getaffinity(0))}}}); "
            f"sys.path.insert(0, {str(HERE)!r}); import run, diffwheel as dw; "
            f"soil, options = dw.build_inputs({{}}); "
            f"print(json.dumps(run.gradient_ratio({count}, soil, options, {per_call})))")
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=1")
    child = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    return {**json.loads(child.stdout.splitlines()[-1]), "pinned_to_one_core": True}


def steered_points(count: int, seed: int = 3) -> dict:
    """Random points of a steered wheel, driven and skidding: slip in [−0.6, 0.6], slip
    angle in [−30°, 30°], the paper's wheels and loads (`RANGES`) otherwise."""
    rng = np.random.default_rng(seed)
    points = random_points(count, seed=seed)
    points["slip"] = rng.uniform(-0.6, 0.6, count)
    points["slip_angle"] = rng.uniform(-np.radians(30.0), np.radians(30.0), count)
    return points


def steered_gradient_ratio(count: int, settings: dict) -> dict:
    """`gradient_ratio` at `steered_points` with the laws and soil keys `settings` (`--set`)."""
    soil, options = dw.build_inputs(settings)
    return gradient_ratio(count, soil, options, points=steered_points(count, seed=1))


# The steered section's variants, by `--set` keys: the reference laws (results key "today"), the
# resultant lateral shear law ("steered"), that law with slip sinkage (`n2`), with the
# side wall's friction too (`wall_friction`), and with the side wall along its resultant
# displacement (`side_wall`), and the last with the rim's shear along each point's path (`dahl`).
STEERED_VARIANTS = (("today", {"lateral_shear": "independent"}), ("steered", {"lateral_shear": "resultant"}),
                    ("slip_sinkage", {"lateral_shear": "resultant", "n2": 0.4}),
                    ("wall_friction", {"lateral_shear": "resultant", "n2": 0.4, "wall_friction": True}),
                    ("side_wall", {"lateral_shear": "resultant", "n2": 0.4, "wall_friction": True,
                                   "side_wall": "resultant"}),
                    ("dahl", {"lateral_shear": "dahl", "n2": 0.4, "wall_friction": True, "side_wall": "resultant"}))
# The variants the steered targets hold for: every one but the reference's.
_STEERED_NEW = tuple(name for name, _ in STEERED_VARIANTS if name != "today")


def steered_ab(count: int = 1 << 16, gradient_count: int = 8192) -> dict:
    """The resultant lateral shear law (`lateral_shear = "resultant"`, with and without slip
    sinkage, `STEERED_VARIANTS`) against the reference laws (`Options()`,
    under the results key "today"), in one run on the same points (`steered_points`): points/s of the full model (χ) at a
    slip angle, on every core, and the cost of d χ / d (every input) over one forward
    pass in a child process pinned to one core (as `gradient_ratio_on_one_core`)."""
    points = steered_points(count)
    out = {"points": count, "slip_range": [-0.6, 0.6], "slip_angle_range_deg": [-30.0, 30.0]}
    for name, settings in STEERED_VARIANTS:
        soil, options = dw.build_inputs(settings)
        code = (f"import json, os, sys; os.sched_setaffinity(0, {{{max(os.sched_getaffinity(0))}}}); "
                f"sys.path.insert(0, {str(HERE)!r}); import run; "
                f"print(json.dumps(run.steered_gradient_ratio({gradient_count}, {settings!r})))")
        env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=1")
        child = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
        out[name] = {"settings": settings, "lateral_shear": settings["lateral_shear"],
                     "full_chi_points_per_second": throughput(_batch.evaluate_chunk, points, soil, options),
                     "gradient": {**json.loads(child.stdout.splitlines()[-1]), "pinned_to_one_core": True}}
    out["steered_over_today"] = out["steered"]["full_chi_points_per_second"] / out["today"]["full_chi_points_per_second"]
    out["load_average_1min_at_end"] = os.getloadavg()[0]
    return out


def stage_costs(count: int, soil, options) -> dict:
    """µs per point of each stage (one device, vmapped): where the time goes."""
    p = {k: jnp.asarray(v) for k, v in random_points(count, seed=2).items()}
    wheel = jax.vmap(dw.Wheel)(p["diameter"], p["width"])
    theta = jnp.full(count, 0.5)
    per_point = jax.vmap(lambda f, w, i, wh: load_capacity(f, wh, soil, i, options))
    slope = jax.vmap(jax.value_and_grad(lambda f, w, i, wh: jnp.log(load_capacity(f, wh, soil, i, options))))
    solve = jax.vmap(lambda w, i, wh: contact(wh, soil, w, i, options))
    rolling = jax.vmap(lambda w, i, wh: dw.rolling_performance(wh, soil, w, i, options, throw=False))
    states = jit(solve)(p["load"], p["slip"], wheel)
    steering = jax.vmap(lambda s, y, wh: dw.steering_moment_parts(s, wh, soil, y, options))
    full = jax.vmap(lambda w, i, y, wh: dw.evaluate(wh, soil, w, i, y, options, throw=False))
    cases = {
        "load_integral": (per_point, (theta, p["load"], p["slip"], wheel)),
        "load_integral_value_and_slope": (slope, (theta, p["load"], p["slip"], wheel)),
        "entry_angle_solve": (solve, (p["load"], p["slip"], wheel)),
        "rolling": (rolling, (p["load"], p["slip"], wheel)),
        "steering_at_solved_contact": (steering, (states, p["yaw"], wheel)),
        "full_chi": (full, (p["load"], p["slip"], p["yaw"], wheel)),
    }
    costs = {}
    for name, (function, args) in cases.items():
        compiled = jit(function)
        jax.block_until_ready(compiled(*args))
        costs[name] = 1e6 * best_time(lambda: compiled(*args)) / count
    # The entry-angle solve against one evaluation of the load integral with its slope.
    costs["solve_over_value_and_slope"] = costs["entry_angle_solve"] / costs["load_integral_value_and_slope"]
    return {"us_per_point": costs, "rim_nodes": 2 * options.nodes,
            "rim_shear_nodes": 2 * options.nodes * Y_NODES, "ns_per_element": elementwise_costs()}


def elementwise_costs(count: int = 1 << 16) -> dict:
    """ns per float64 element of the operations the rim integrands are made of (one device)."""
    x = jnp.linspace(0.1, 1.0, count)
    operations = {"multiply_add": lambda x: 1.5 * x + 0.5, "sqrt": jnp.sqrt, "exp": jnp.exp, "expm1": jnp.expm1,
                  "log": jnp.log, "sin": jnp.sin, "cos": jnp.cos, "tan": jnp.tan, "power": lambda x: x**1.125}
    costs = {}
    for name, operation in operations.items():
        compiled = jit(operation)
        jax.block_until_ready(compiled(x))
        costs[name] = 1e9 * best_time(lambda: compiled(x), repeat=5) / count
    return costs


def scipy_baseline(count: int) -> dict:
    """Points/s of tests/reference.py: rolling alone, and everything χ needs."""
    p = random_points(count, seed=3)
    rows = [tuple(float(p[k][j]) for k in ("diameter", "width", "load", "slip", "yaw")) for j in range(count)]
    start = time.perf_counter()
    for D, B, W, i, _ in rows:
        reference.rolling(D, B, W, i, reference.SOIL_TABLE1)
    rolling = count / (time.perf_counter() - start)
    start = time.perf_counter()
    for D, B, W, i, yaw in rows:
        reference.indices(D, B, W, i, yaw, reference.SOIL_TABLE1)   # one θf solve, rolling, steering, χ
    return {"points": count, "rolling_points_per_second": rolling,
            "full_chi_points_per_second": count / (time.perf_counter() - start)}


def _tree_rss(root: int) -> int:
    """Resident bytes of process `root` and all its descendants (Linux /proc)."""
    children: dict = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as f:
                    parent = int(f.read().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            children.setdefault(parent, []).append(int(entry))
    total, todo = 0, [root]
    while todo:
        pid = todo.pop()
        todo.extend(children.get(pid, []))
        try:
            with open(f"/proc/{pid}/status") as f:
                total += next(int(line.split()[1]) * 1024 for line in f if line.startswith("VmRSS:"))
        except (OSError, StopIteration):
            pass
    return total


def sweep_subprocess(sizes: tuple, extra: tuple = (), env: dict | None = None) -> dict:
    """`diffwheel sweep` of prod(sizes) points to .zarr in a child (environment `env`,
    default ours): its summary and the peak resident memory of the child and its worker
    processes together (sampled every 0.2 s)."""
    grid = dict(diameter=(0.2, 0.4), width=(0.1, 0.2), load=(20.0, 80.0), slip=(0.05, 0.6))
    args = [a for (k, (lo, hi)), n in zip(grid.items(), sizes) for a in (f"--{k}", f"{lo}:{hi}:{n}")]
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        proc = subprocess.Popen([sys.executable, "-m", "diffwheel.cli._commands", "sweep", *args, "--out",
                                 str(Path(tmp) / "sweep.zarr"), "--json", *extra],
                                stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, env=env)
        peak = 0
        while proc.poll() is None:
            peak = max(peak, _tree_rss(proc.pid))
            time.sleep(0.2)
        seconds = time.perf_counter() - start
        if proc.returncode != 0:
            raise RuntimeError(f"diffwheel sweep failed with exit code {proc.returncode}")
    summary = json.loads(proc.stdout.read())
    return {"grid": list(sizes), "summary": summary, "wall_seconds_with_startup": seconds,
            "end_to_end_points_per_second": summary["points"] / seconds, "peak_rss_gb": peak / 1e9}


def optimisation_seconds(starts: int = 16) -> dict:
    """Wall time of one 16-start design optimisation (torque-limited χ, the paper's soil):
    the first call (compilation included) and the best of three after it."""
    from diffwheel import optim

    problem = optim.DesignProblem(32.7, (0.2, 0.4), (0.1, 0.2), (0.05, 0.6), max_torque=1.5)
    start = time.perf_counter()
    result = optim.optimise(problem, starts=starts)
    first = time.perf_counter() - start
    steady = best_time(lambda: optim.optimise(problem, starts=starts))
    return {"starts": starts, "first_call_seconds": first, "seconds_after_compilation": steady,
            "converged": result.converged, "iterations": result.iterations}


def fit_seconds(repeats: int = 3) -> dict:
    """A 6-parameter calibration (n, kc, kphi, c, φ, K) to 60 measurements: the 20 rows
    of `tests/fit_data.py` (two wheels, two loads, five slips; drawbar pull, torque,
    sinkage from the SciPy reference at its soil, noise of seed 3 with the noise's sd
    given, so that both solvers minimise the same χ²), from halfway (in ln x) between the
    paper's soil and the truth: from the paper's soil itself one local solve may end in
    the local minimum with kc → 0, which a multistart fit avoids but a one-start
    comparison must not time.

    `dw.fit` with one start, after compilation (best of `repeats`), against
    `scipy.optimize.least_squares` (MINPACK's Levenberg–Marquardt, 2-point finite
    differences) on `tests/reference.py` in the same coordinates (ln of each parameter),
    same start, same data, same tolerances; then `diffwheel fit` on the same CSV file as
    whole processes, as a user runs them (through the resident server the first starts):
    an empty compilation cache, warm, and warm with `--out` (the figure).
    """
    from scipy.optimize import least_squares

    load_before = os.getloadavg()[0]  # the machine may be shared: say how busy it was
    keys, columns = fit_data.KEYS, fit_data.noisy(fit_data.series(), 3, with_sd=True)
    truth = np.array([fit_data.TRUTH_DEG[k] for k in keys])
    start = np.sqrt(dw.soil_vector(dw.soil_preset(), keys) * truth)
    settings = dict(zip(keys, (float(v) for v in start)))
    dw.fit(columns, keys, starts=1, settings=settings)
    ours = best_time(lambda: dw.fit(columns, keys, starts=1, settings=settings).chi_squared, repeats)
    result = dw.fit(columns, keys, starts=1, settings=settings)

    rows = list(zip(*(columns[k] for k in ("diameter", "width", "load", "slip"))))
    observed = np.stack([columns[k] for k in fit_data.OUTPUTS], axis=1)
    sd = np.stack([columns[f"{k}_sd"] for k in fit_data.OUTPUTS], axis=1)
    evaluations = 0

    def residuals(log_x):
        nonlocal evaluations
        evaluations += 1
        soil = fit_data.reference_soil(dict(zip(keys, np.exp(log_x))))
        try:
            pred = np.array([[reference.rolling(*row, soil)[k] for k in fit_data.OUTPUTS] for row in rows])
        except ValueError:   # the wheel sinks past its axle at this trial soil
            return np.full(observed.size, 1e6)
        return ((pred - observed) / sd).ravel()

    started = time.perf_counter()
    theirs = least_squares(residuals, np.log(start), method="lm", diff_step=1e-7, xtol=1e-8, ftol=1e-8)
    scipy_seconds = time.perf_counter() - started
    scipy_values = dict(zip(keys, np.exp(theirs.x)))

    # Leave one group out of six (two wheels at three loads: six curves), every fold a lane of
    # one vmapped solve, against the fit of the same series alone; default starts, after
    # compilation (the folds run in the fit's own program).
    six = fit_data.noisy(fit_data.series(loads=(40.0, 60.0, 80.0)), 3)
    checked = dw.fit(six, keys, cross_validate="curve")
    one_fit = best_time(lambda: dw.fit(six, keys).chi_squared, repeats)
    with_cv = best_time(lambda: dw.fit(six, keys, cross_validate="curve").chi_squared, repeats)
    cross_validation = {"groups": len(checked.cross_validation["groups"]), "rows": checked.data.rows,
                        "fit_seconds": one_fit, "fit_and_cross_validation_seconds": with_cv,
                        "ratio": with_cv / one_fit,
                        "folds_converged": all(g["converged"] for g in checked.cross_validation["groups"])}

    csv = ["fit", "", "--fit", ",".join(keys), "--json"]
    with tempfile.TemporaryDirectory() as cache, tempfile.TemporaryDirectory() as folder:
        data = Path(folder) / "tests.csv"
        fit_data.write_csv(data, columns)
        csv[1] = str(data)
        cli = [sys.executable, "-m", "diffwheel", *csv]
        env = dict(os.environ, DIFFWHEEL_CACHE_DIR=cache)
        cold = _wall(cli, env)
        warm = min(_wall(cli, env) for _ in range(repeats))
        _wall(cli + ["--out", f"{folder}/out"], env)
        warm_out = min(_wall(cli + ["--out", f"{folder}/out", "--overwrite"], env) for _ in range(repeats))
        subprocess.run([sys.executable, "-m", "diffwheel", "server", "stop"], env=env, check=True, capture_output=True)
    return {"date": time.strftime("%Y-%m-%d %H:%M"),
            "load_average_1min": {"at_start": load_before, "at_end": os.getloadavg()[0]}, "parameters": list(keys), "measurements": int(observed.size),
            "diffwheel_seconds_after_compilation": ours, "diffwheel_iterations": result.iterations,
            "start": settings, "diffwheel_chi_squared": result.chi_squared, "scipy_seconds": scipy_seconds,
            "scipy_residual_evaluations": evaluations, "scipy_chi_squared": float(np.sum(theirs.fun ** 2)),
            "largest_relative_difference_of_the_fitted_values": max(
                abs(result.values[k] / scipy_values[k] - 1) for k in keys),
            "speedup_over_scipy": scipy_seconds / ours, "cross_validation": cross_validation,
            "cli_seconds": {"cold_cache": cold, "warm": warm, "warm_with_out": warm_out,
                            "default_starts": 16, "command": "diffwheel " + " ".join(csv).replace(str(data), "tests.csv")}}


def _wall(command: list, env: dict) -> float:
    """Wall time of one process running `command` (it must succeed), s."""
    start = time.perf_counter()
    subprocess.run(command, env=env, check=True, capture_output=True)
    return time.perf_counter() - start


def startup_seconds(repeats: int = 3) -> dict:
    """Wall time of whole command-line processes, as a user meets them: `diffwheel evaluate`
    of one point with an empty compilation cache (cold) and again (warm), `optimise` and
    `reproduce` warm, against the SciPy reference answering one point as a process; and one
    `dw.evaluate` call in this process after the first. Best of `repeats` (the cold call:
    of `repeats` new caches), as for the SciPy process.

    The quick commands as a user runs them, through the resident server the first of
    them starts (`diffwheel server`), and each in a process of its own
    (`DIFFWHEEL_SERVER=off`, in another cache folder), for the record.
    """
    point = ["--diameter", "0.3", "--width", "0.15", "--load", "49", "--slip", "0.3", "--json"]
    # The torque-limited problem of `optimisation_seconds`, so that the process's own work is known.
    design = ["--load", "32.7", "--diameter-range", "0.2", "0.4", "--width-range", "0.1", "0.2", "--slip-range",
              "0.05", "0.6", "--max-torque", "1.5", "--json"]
    scipy_point = (f"import sys; sys.path.insert(0, {str(HERE.parent / 'tests')!r}); import numpy as np, reference; "
                   "reference.indices(0.3, 0.15, 49.0, 0.3, np.radians(25.0), reference.SOIL_TABLE1)")
    cli = [sys.executable, "-m", "diffwheel"]
    # The bytecode of diffwheel's modules written first, as an installed package has it
    # (pip writes it at install, Python at a first import unless PYTHONDONTWRITEBYTECODE
    # is set): the times are those of an installation, not of Python compiling our source.
    for package in ("diffwheel", "diffwheel.optim"):
        compileall.compile_dir(Path(importlib.util.find_spec(package).origin).parent, quiet=1)

    def first_call(env):
        """Best of `repeats` first calls, each with a new empty cache (and its own server)."""
        seconds = []
        for _ in range(repeats):
            with tempfile.TemporaryDirectory() as empty:
                fresh = dict(env, DIFFWHEEL_CACHE_DIR=empty)
                seconds.append(_wall(cli + ["evaluate", *point], fresh))
                subprocess.run(cli + ["server", "stop"], env=fresh, check=True, capture_output=True)
        return min(seconds)

    def quick_commands(env):
        cold = first_call(env)
        _wall(cli + ["evaluate", *point], env)
        warm = min(_wall(cli + ["evaluate", *point], env) for _ in range(repeats))
        _wall(cli + ["optimise", *design], env)
        return {"evaluate_cold": cold, "evaluate_warm": warm,
                "optimise_warm": min(_wall(cli + ["optimise", *design], env) for _ in range(repeats))}

    with tempfile.TemporaryDirectory() as cache, tempfile.TemporaryDirectory() as own, \
            tempfile.TemporaryDirectory() as out:
        env = dict(os.environ, DIFFWHEEL_CACHE_DIR=cache, DIFFWHEEL_SERVER="on")
        scipy = min(_wall([sys.executable, "-c", scipy_point], env) for _ in range(repeats))
        served = quick_commands(env)
        subprocess.run(cli + ["server", "stop"], env=env, check=True, capture_output=True)
        alone = quick_commands(dict(env, DIFFWHEEL_CACHE_DIR=own, DIFFWHEEL_SERVER="off"))
        _wall(cli + ["reproduce", "--out", f"{out}/r", "--overwrite"], env)
        reproduce_warm = _wall(cli + ["reproduce", "--out", f"{out}/r", "--overwrite"], env)
    wheel, soil = dw.Wheel(diameter=0.3, width=0.15), dw.soil_preset()
    dw.evaluate(wheel, soil, 49.0, 0.3, 0.4)
    call = best_time(lambda: dw.evaluate(wheel, soil, 49.0, 0.3, 0.4), repeat=50)  # a call is short: many
    return {"date": time.strftime("%Y-%m-%d %H:%M"), "load_average_1min": os.getloadavg()[0],
            "scipy_one_point_process": scipy, **served, "reproduce_warm": reproduce_warm,
            "evaluate_call_after_first": call, "ratios": {k: v / scipy for k, v in served.items()},
            "each_in_its_own_process": {**alone, "ratios": {k: v / scipy for k, v in alone.items()}}}


# The benchmarks `--only` runs alone: each section's function, and how the targets it
# measures are read from the section.
_ALONE = {
    "fit": (fit_seconds, {"fit_speedup_over_scipy": lambda s: s["speedup_over_scipy"],
                          "cross_validation_over_one_fit": lambda s: s["cross_validation"]["ratio"]}),
    # The new laws' targets hold for each of them: the slower variant is the one judged.
    "steered": (steered_ab, {"steered_points_per_second": lambda s: min(
                                 s[v]["full_chi_points_per_second"] for v in _STEERED_NEW),
                             "steered_gradient_over_forward": lambda s: max(
                                 s[v]["gradient"]["gradient_over_forward"] for v in _STEERED_NEW)}),
    "startup": (startup_seconds, {"evaluate_warm_over_scipy": lambda s: s["ratios"]["evaluate_warm"],
                                  "evaluate_cold_over_scipy": lambda s: s["ratios"]["evaluate_cold"],
                                  "optimise_warm_over_scipy": lambda s: s["ratios"]["optimise_warm"],
                                  "reproduce_warm_seconds": lambda s: s["reproduce_warm"],
                                  "evaluate_call_seconds": lambda s: s["evaluate_call_after_first"]}),
}


def _targets(measured: dict) -> dict:
    """Each measured figure against its target."""
    return {k: {"target": TARGETS[k], "measured": v, "met": v <= TARGETS[k] if k in _AT_MOST else v >= TARGETS[k]}
            for k, v in measured.items()}


def results_path(quick: bool, out: str | None = None) -> Path:
    """Where a run's results go.

    **Arguments:**

    - `quick`: whether the run is a `--quick` one.
    - `out`: the `--out` option, or None.

    **Returns:** `out` if given; else benchmarks/results.json for a full run and the
    git-ignored benchmarks/results-quick.json for a quick one (the tracked file records
    full runs only).
    """
    if out is not None:
        return Path(out)
    return HERE / ("results-quick.json" if quick else "results.json")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="smaller sizes (a 10^5-point sweep)")
    parser.add_argument("--out", default=None,
                        help="results file (default: benchmarks/results.json, or results-quick.json with --quick)")
    parser.add_argument("--only", choices=tuple(_ALONE),
                        help="run one benchmark and replace its section (and its targets) in the results")
    args = parser.parse_args(argv)
    out = results_path(args.quick, args.out)
    if args.only is not None:
        results = json.loads(out.read_text()) if out.exists() else {}
        run_alone, reads = _ALONE[args.only]
        results[args.only] = run_alone()
        results.setdefault("targets", {}).update(_targets({k: read(results[args.only]) for k, read in reads.items()}))
        write_text(out, json.dumps(results, indent=2) + "\n")
        print(json.dumps(results[args.only], indent=2))
        return 0
    load_before = os.getloadavg()[0]  # the machine may be shared: say how busy it was
    soil, options = dw.build_inputs({})
    devices = jax.device_count()
    chunk = _batch.chunk_size(1 << 40)
    count = 1 << (15 if args.quick else 18)
    # First, while nothing is compiled: the RSS of the child must not count ours.
    sweep = sweep_subprocess((100, 10, 10, 10) if args.quick else (100, 100, 100, 10))
    # In-process sharding against one Dask worker process per core, on 10^6 points (10^5 quick).
    small = (100, 10, 10, 10) if args.quick else (100, 100, 10, 10)
    cores = len(os.sched_getaffinity(0))
    placement = {f"workers_{w}": sweep_subprocess(small, ("--workers", str(w)))["end_to_end_points_per_second"]
                 for w in (0, cores)}
    points = random_points(count)
    results = {
        "date": time.strftime("%Y-%m-%d %H:%M"), "quick": args.quick,
        "machine": {"cpus": os.cpu_count(), "processor": platform.processor() or platform.machine(),
                    "jax": jax.__version__, "devices": devices, "xla_flags": os.environ.get("XLA_FLAGS", ""),
                    "load_average_1min_at_start": load_before},
        "compile_seconds": compile_seconds({k: v[:chunk] for k, v in points.items()}, soil, options),
        "full_chi_points_per_second": throughput(_batch.evaluate_chunk, points, soil, options),
        "rolling_points_per_second": throughput(_batch.sharded(rolling_outputs), points, soil, options),
        "travel_points_per_second": throughput(_batch.evaluate_chunk, random_points(count, travel=True), soil, options),
        "gradient": gradient_ratio_on_one_core(4096 if args.quick else 16384),
        "gradient_unpinned": gradient_ratio(4096 if args.quick else 16384, soil, options),
        "gradient_one_call": gradient_ratio_on_one_core(4096 if args.quick else 16384, per_call=1 << 40),
        "sweep": sweep,
        "sweep_end_to_end_points_per_second_by_workers": placement,
        "scipy": scipy_baseline(20 if args.quick else 200),
        "stages": stage_costs(4096 if args.quick else 16384, soil, options),
        "optimisation": optimisation_seconds(),
        "fit": fit_seconds(),
        "startup": startup_seconds(),
        "steered": steered_ab(1 << 13 if args.quick else 1 << 16, 2048 if args.quick else 8192),
    }
    results["machine"]["load_average_1min_at_end"] = os.getloadavg()[0]
    scipy = results["scipy"]
    results["speedup_over_scipy"] = {
        "full_chi_steady": results["full_chi_points_per_second"] / scipy["full_chi_points_per_second"],
        "rolling_steady": results["rolling_points_per_second"] / scipy["rolling_points_per_second"],
        "sweep_end_to_end": sweep["end_to_end_points_per_second"] / scipy["full_chi_points_per_second"],
    }
    measured = {"full_chi_points_per_second": results["full_chi_points_per_second"],
                "rolling_points_per_second": results["rolling_points_per_second"],
                "travel_points_per_second": results["travel_points_per_second"],
                "gradient_over_forward": results["gradient"]["gradient_over_forward"],
                "compile_seconds": results["compile_seconds"], "sweep_peak_rss_gb": sweep["peak_rss_gb"],
                "speedup_over_scipy": results["speedup_over_scipy"]["sweep_end_to_end"],
                "optimisation_seconds": results["optimisation"]["seconds_after_compilation"]}
    for section, (_, reads) in _ALONE.items():
        measured.update({k: read(results[section]) for k, read in reads.items()})
    results["targets"] = _targets(measured)
    # Sections the other benchmark scripts wrote (sweep_ab.py, rover_pareto.py) stay.
    previous = json.loads(out.read_text()) if out.exists() else {}
    results = {**{k: v for k, v in previous.items() if k not in results}, **results}
    text = json.dumps(results, indent=2)
    write_text(out, text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
