"""Command-line interface: argument parsing, error reporting, output — no physics here.

Every bad input exits with status 2 and one line on stderr naming the parameter (or
file) and what is allowed.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
import warnings
from pathlib import Path

import numpy as np

from ..calibration._data import INPUT_COLUMNS, MEASURED_OUTPUTS, OPTIONAL_INPUT_COLUMNS, SD_SUFFIX, data_files
from ..calibration._fit import DEFAULT_STARTS
from ..model._evaluate import OUTPUT_QUANTITIES, evaluate
from ..model._params import (
    NUMERIC_KEYS,
    SETTABLE_QUANTITIES,
    ParameterError,
    Wheel,
    check_number,
    check_value,
    to_model,
)
from ..model._presets import DEFAULT_SOIL, PRESETS
from ..model._registry import DIMENSIONLESS, display_unit
from ..model._settings import parse_number, parse_setting
from ..model._sources import describe_inputs, input_sources, resolve_inputs
from ..optim._defaults import MISSION_CONFIDENCE, MISSION_OBJECTIVES, MISSION_SAMPLES, MISSION_STARTS
from ..runtime._io import check_output, figure_suffixes
from ..runtime._warnings import one_line, warn, warning_line
from ..sweeps._batch import DEFAULT_CHUNK
from . import _client
from ._overview import COMMANDS, overview_parser

EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130  # 128 + SIGINT, as shells report it
# The largest fronts asked for: each point of `pareto` is an optimisation of its own (a
# few seconds), and `design --pareto` solves points·(points+1)/2 problems of a simplex.
MAX_PARETO_POINTS = 101
MAX_FRONT_POINTS = 10


def _once(action: type) -> type:
    """`action`, but a flag given twice is an error rather than the last one winning."""
    class Once(action):
        def __call__(self, parser, namespace, values, option_string=None):
            seen = namespace.__dict__.setdefault("_given_flags", set())
            if self.dest in seen:
                raise argparse.ArgumentError(self, "given more than once; give it once")
            seen.add(self.dest)
            super().__call__(parser, namespace, values, option_string)
    return Once


# Every flag that sets one value is given once (`--json --json` too); `--set` and
# `--prior` append, and --help/--version exit.
_ONCE = {"store": _once(argparse._StoreAction), "store_true": _once(argparse._StoreTrueAction),
         "store_false": _once(argparse._StoreFalseAction)}


class _Parser(argparse.ArgumentParser):
    def __init__(self, *args, **kwargs):
        # No prefix matching: an abbreviation would change meaning when a flag is added.
        kwargs.setdefault("allow_abbrev", False)
        super().__init__(*args, **kwargs)

    def add_argument(self, *args, **kwargs):
        if args and args[0].startswith("-") and kwargs.get("action", "store") in _ONCE:
            kwargs["action"] = _ONCE[kwargs.get("action", "store")]
        if kwargs.get("type") is int:  # whole numbers in ASCII digits, as every number
            kwargs["type"] = _number(args[0].lstrip("-"), int)
        return super().add_argument(*args, **kwargs)

    def error(self, message):
        raise ParameterError(f"{message} (see '{self.prog} --help')")


def _number(name, kind=float):
    def convert(text):
        try:
            return parse_number(text, kind)
        except ValueError:
            what = "a whole number" if kind is int else "a number"
            raise argparse.ArgumentTypeError(f"{name} must be {what} (ASCII digits), got {text!r}") from None
    return convert


def _setting(text):
    key, sep, value = text.partition("=")
    if not sep:
        raise argparse.ArgumentTypeError(f"--set takes KEY=VALUE, got {text!r}")
    return key.strip(), value.strip()


def add_model_arguments(parser: argparse.ArgumentParser, soil_required: bool = False) -> None:
    """The soil and option flags shared by every command; `soil_required`: no default soil
    (`predict`, which checks a calibrated one)."""
    parser.add_argument("--soil", default=None if soil_required else "liu2012", required=soil_required,
                        metavar="NAME|FILE.toml",
                        help=f"soil preset ({', '.join(PRESETS)}) or a TOML file of --set keys: every soil key, "
                             "or preset = NAME for those it leaves out"
                             + ("" if soil_required else " (default: liu2012, the paper's Table 1)"))
    parser.add_argument("--set", dest="settings", action="append", type=_setting, default=[],
                        metavar="KEY=VALUE",
                        help="override a soil or model parameter (docs/cli.md lists each with its unit and "
                             f"range); keys: {', '.join(q.describe() for q in SETTABLE_QUANTITIES.values())}")


def add_operating_arguments(parser: argparse.ArgumentParser, value=_number) -> None:
    """The wheel and operating-point flags: numbers (`evaluate`, `sensitivity`) or, with
    `value=_grid`, grids (`sweep`)."""
    parser.add_argument("--diameter", type=value("diameter"), required=True, help="wheel diameter D, m")
    parser.add_argument("--width", type=value("width"), required=True, help="wheel width B, m")
    parser.add_argument("--load", type=value("load"), required=True, help="vertical load W, N")
    parser.add_argument("--slip", type=value("slip"), required=True, help="slip ratio i, -1 <= i < 1: 1 - v_x/(r omega) driven, (r omega - v_x)/v_x skidding (-1: locked)")
    parser.add_argument("--yaw", type=value("yaw"), default=25.0, help="steering yaw angle beta, deg (default 25)")
    add_travel_arguments(parser, value)


def add_travel_arguments(parser: argparse.ArgumentParser, value=_number, height: bool = True) -> None:
    """The slip angle and grouser flags (default: a smooth wheel driving straight, whose
    programs leave those terms out); `height=False` leaves out `--grouser-height`."""
    parser.add_argument("--slip-angle", type=value("slip-angle"), metavar="DEG",
                        help="slip angle beta_s of the travel to the wheel's heading, deg, (-90, 90] (default: none, "
                             "straight; Ishigami et al. 2007)")
    if height:
        parser.add_argument("--grouser-height", type=value("grouser-height"), metavar="M",
                            help="grouser height h_g, m, [0, 0.1] and below D/2 (default: none, a smooth rim)")
    parser.add_argument("--grouser-count", type=value("grouser-count"), metavar="N",
                        help="number of grousers around the rim, a whole number in [0, 200] (default 0 when a "
                             "grouser height is given)")


def model_inputs(args, settings=None):
    """(Soil, Options, inputs) from --soil and the --set pairs (`settings`, default
    `args.settings`); `inputs` records every soil and option value and its source
    (`resolve_inputs`)."""
    keys = [key for key, _ in args.settings]
    repeated = next((k for k in keys if keys.count(k) > 1), None)
    if repeated is not None:
        raise ParameterError(f"--set {repeated} is given more than once; give each key once")
    values = {key: parse_setting(key, value) for key, value in (args.settings if settings is None else settings)}
    return resolve_inputs(args.soil, values)


def operating_point(args):
    """Validated (wheel, load, slip, yaw in rad, slip angle in rad or None) from the flags."""
    for name in ("diameter", "width", "load", "slip"):
        check_value(name, getattr(args, name))
    check_value("yaw_deg", args.yaw)
    slip_angle = None
    if args.slip_angle is not None:
        check_value("slip_angle_deg", args.slip_angle)
        slip_angle = to_model("slip_angle_deg", args.slip_angle, math)
    wheel = Wheel(diameter=args.diameter, width=args.width, grouser_height=args.grouser_height,
                  grouser_count=args.grouser_count)
    return wheel, args.load, args.slip, to_model("yaw_deg", args.yaw, math), slip_angle


def _travel_text(args) -> str:
    """The slip angle and grousers given, as the heading of a command's output shows them."""
    given = [("slip angle", args.slip_angle, " deg"), ("grouser height", args.grouser_height, " m"),
             ("grousers", args.grouser_count, "")]
    return "".join(f", {name} = {value:g}{unit}" for name, value, unit in given if value is not None)


_UNITS = {k: display_unit(q.unit) for k, q in OUTPUT_QUANTITIES.items()}


def _table(values: dict) -> str:
    rows = []
    for key, value in values.items():
        if isinstance(value, dict):
            for part, v in value.items():
                rows.append((f"  {part}", f"{v:.6g}", "N m"))
        else:
            extra = f"  ({math.degrees(value):.3f} deg)" if _UNITS.get(key) == "rad" else ""
            rows.append((key, f"{value:.6g}{extra}", _UNITS.get(key, "")))
    width = max(len(r[0]) for r in rows)
    return "\n".join(f"{name:<{width}}  {value:<28} {unit}" for name, value, unit in rows)


def add_overwrite_argument(parser: argparse.ArgumentParser) -> None:
    """`--overwrite`, for every command that writes files."""
    parser.add_argument("--overwrite", action="store_true",
                        help="replace existing output files (never anything else: a .zarr store only if this "
                             "program wrote it)")


def check_plot(args) -> None:
    """Check `--plot` before any work: a bad path must not cost a finished optimisation."""
    if args.plot:
        check_output(args.plot, "--plot", suffixes=figure_suffixes(), overwrite=args.overwrite)


def warn_if_immobile(drawbar_pull: float, what: str = "this wheel", hint: str = "") -> None:
    """Warn when the drawbar pull P_D (N) is negative: the wheel's resistances (bulldozing,
    compaction) outweigh its thrust. `hint` ends the line."""
    if drawbar_pull < 0:
        warn(f"drawbar pull P_D = {drawbar_pull:.3g} N < 0: {what} cannot propel itself at this slip{hint}")


def cmd_evaluate(args) -> int:
    soil, options, inputs = model_inputs(args)
    wheel, load, slip, yaw, slip_angle = operating_point(args)
    values = evaluate(wheel, soil, load, slip, yaw, options, slip_angle=slip_angle).as_floats()
    warn_if_immobile(values["drawbar_pull"])
    if args.json:
        print(json.dumps({**values, "inputs": inputs}, indent=2))
    else:
        print(f"D = {args.diameter:g} m, B = {args.width:g} m, W = {args.load:g} N, i = {args.slip:g}, "
              f"yaw = {args.yaw:g} deg{_travel_text(args)}")
        print(f"inputs: {describe_inputs(inputs)}")
        print(_table(values))
    return 0


def cmd_reproduce(args) -> int:
    from .. import paper

    check_output(args.out, "--out", kind="folder", overwrite=args.overwrite)
    soil, options, inputs = model_inputs(args)
    claims = paper.reproduce(Path(args.out), soil, options, progress=sys.stderr,
                                  extra_sections=[paper.optimal_wheel_section], inputs=describe_inputs(inputs))
    if args.json:
        print(json.dumps(claims, indent=2))
    else:
        for c in claims["claims"]:
            print(f"claim {c['id']}: {'holds' if c['holds'] else 'does not hold'} — {c['claim']}")
        print(f"wrote {args.out}/REPORT.md, claims.json and figures")
    return 0


def parse_range(name: str, text: str) -> np.ndarray:
    """`X` (one value) or `LO:HI:N` (N evenly spaced values including both ends).

    The values are rounded to 15 significant digits, so that those the user would type
    are exact (0.2:0.4:11 gives 0.3, not 0.30000000000000004, and `ds.sel(diameter=0.3)`
    finds it); the error of the spacing is then below 1e-15 relative.
    """
    from ..sweeps._grid import MAX_AXIS, grid_values

    parts = text.split(":")
    try:
        if len(parts) == 1:
            return np.array([parse_number(text)])
        if len(parts) != 3:
            raise ValueError
        lo, hi, count = parse_number(parts[0]), parse_number(parts[1]), parse_number(parts[2], int)
    except ValueError:
        raise ParameterError(f"{name} takes a number or LO:HI:N (N a whole number; ASCII digits), got {text!r}") from None
    bad = next((b for b in (lo, hi) if not math.isfinite(b)), None)
    if bad is not None:
        raise ParameterError(f"{name}: LO and HI of LO:HI:N must be finite, got {bad} in {text!r}")
    if count < 1 or (count == 1 and lo != hi):
        raise ParameterError(f"{name}: LO:HI:N needs N >= 2, or N = 1 with LO = HI, got {text!r}")
    if count > MAX_AXIS:
        raise ParameterError(f"{name}: LO:HI:N allows N up to {MAX_AXIS:,} values on one axis, got {count:,}")
    return grid_values(np.linspace(lo, hi, count))


def _grid(name):
    def convert(text):
        try:
            return parse_range(name, text)
        except ParameterError as err:
            raise argparse.ArgumentTypeError(str(err)) from None
    return convert


class _ProgressBar:
    """`on_chunk(done, total)` callback drawing a bar on a stream, at most 10 times a second."""

    def __init__(self, stream, width: int = 30):
        self.stream, self.width = stream, width
        self.start = self.resumed = self.shown = None
        self.open = False

    def __call__(self, done: int, total: int) -> None:
        now = time.perf_counter()
        if self.start is None:
            self.start, self.resumed = now, done
        if done < total and self.shown is not None and now - self.shown < 0.1:
            return
        self.shown = now
        self.open = done < total
        filled = self.width * done // max(total, 1)
        self.stream.write(f"\rsweep |{'#' * filled}{' ' * (self.width - filled)}| {done}/{total} points, "
                          f"{now - self.start:.1f} s" + ("" if self.open else "\n"))
        self.stream.flush()

    def close(self) -> None:
        """End an unfinished bar's line, so that an error message starts on its own."""
        if self.open:
            self.stream.write("\n")
            self.open = False


def cmd_sweep(args) -> int:
    # Here, not at the top: xarray, pandas and zarr are slow to import and only sweeps need them.
    from ..sweeps._cluster import check_workers, sweep_client, sweep_devices
    from ..sweeps._files import check_sweep_output, write_csv, write_netcdf
    from ..sweeps._room import check_room
    from ..sweeps._sweep import sweep
    from ..sweeps._workers import WorkerError

    out = check_sweep_output(args.out, "--out", args.overwrite)
    store = out.suffix.lower() == ".zarr"
    if args.restart and not store:
        raise ParameterError("--restart applies to a .zarr --out only (other formats are written whole)")
    # Numeric keys may take a range; any other value is left to parse_setting to judge.
    ranged = {k: v for k, v in args.settings if ":" in v and k in NUMERIC_KEYS}
    soil, options, inputs = model_inputs(args, [(k, v) for k, v in args.settings if k not in ranged])
    grid = {k: parse_range(k, v) for k, v in ranged.items()}
    travel = {k: v for k, v in (("slip_angle", None if args.slip_angle is None
                                              else to_model("slip_angle_deg", args.slip_angle)),
                                ("grouser_height", args.grouser_height), ("grouser_count", args.grouser_count))
              if v is not None}
    sizes = [np.size(v) for v in (args.diameter, args.width, args.load, args.slip, args.yaw, *travel.values(),
                                  *grid.values())]
    check_room(math.prod(sizes), out.suffix.lower(), out.absolute().parent)
    check_workers(args.workers, args.scheduler)
    bar = _ProgressBar(sys.stderr)
    started = time.perf_counter()
    try:
        # The cluster is opened here, so that the summary can count its workers.
        with sweep_client(math.prod(sizes), args.workers, args.scheduler) as client:
            devices = sweep_devices(client)
            ds = sweep(soil, options, diameter=args.diameter, width=args.width, load=args.load, slip=args.slip,
                       yaw=to_model("yaw_deg", args.yaw), store=out if store else None, chunk=args.chunk,
                       workers=0 if client is None else None, scheduler=client, on_chunk=bar,
                       overwrite=args.overwrite, restart=args.restart, sources=input_sources(inputs), **travel, **grid)
    except WorkerError as err:
        bar.close()
        print(f"diffwheel: error: {one_line(err)}; a .zarr store keeps its finished chunks (the same command "
              "resumes)", file=sys.stderr)
        return 1
    finally:
        bar.close()
    if out.suffix.lower() == ".nc":
        write_netcdf(ds, out, overwrite=args.overwrite)
    elif out.suffix.lower() == ".csv":
        write_csv(ds, out, overwrite=args.overwrite)
    seconds = time.perf_counter() - started
    points = int(ds.status.size)
    summary = {"points": points, "seconds": round(seconds, 3),
               "points_per_second": round((points - bar.resumed) / seconds, 1),
               "devices": devices, "infeasible": int((ds.status.values != 0).sum())}
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(f"wrote {out}: {points} points ({summary['infeasible']} infeasible) in {seconds:.1f} s, "
              f"{summary['points_per_second']:.0f} points/s on {summary['devices']} device(s)")
    return 0


def cmd_sensitivity(args) -> int:
    from ..analysis._sensitivity import sensitivity, sensitivity_report

    if args.out:
        check_output(args.out, "--out", kind="folder", overwrite=args.overwrite)
    soil, options, inputs = model_inputs(args)
    wheel, load, slip, yaw, slip_angle = operating_point(args)
    table = sensitivity(wheel, soil, load, slip, yaw, options, slip_angle=slip_angle)
    if args.out:
        heading = (f"At D = {args.diameter:g} m, B = {args.width:g} m, W = {args.load:g} N, i = {args.slip:g}, "
                   f"yaw = {args.yaw:g} deg{_travel_text(args)}. Soil and options, by source: "
                   f"{describe_inputs(inputs)}.")
        sensitivity_report(table, args.out, heading)
    if args.json:
        print(json.dumps({**table, "inputs": inputs}, indent=2))
    elif args.out:
        print(f"wrote {Path(args.out) / 'REPORT.md'} and {Path(args.out) / 'tornado.png'}")
    else:
        from ..analysis._sensitivity import ranked_inputs

        print("elasticities (x/|y|)·dy/dx (% change of the output per % change of the input), "
              "the five largest of each output:")
        for output in table:
            top = ", ".join(f"{k} {e:+.3g}" for k, e in ranked_inputs(table, output)[:5])
            print(f"{output}: {top}")
    return 0


def add_problem_arguments(parser: argparse.ArgumentParser, objective: bool = True) -> None:
    """The design-problem flags of `optimise` and `pareto` (or `--problem FILE.toml`);
    `objective=False` leaves out `--objective` (pareto maximises chi by definition)."""
    parser.add_argument("--problem", metavar="FILE.toml",
                        help="a TOML file with the fields below (load, diameter_range = [lo, hi], ...); flags override it")
    parser.add_argument("--load", type=_number("load"), help="vertical load W, N")
    for name, unit in (("diameter", "m"), ("width", "m"), ("slip", "-")):
        parser.add_argument(f"--{name}-range", nargs=2, type=_number(f"{name}-range"), metavar=("LO", "HI"),
                            help=f"box of the {name}, {unit}")
    parser.add_argument("--max-torque", type=_number("max-torque"), help="driving torque limit, N m")
    parser.add_argument("--min-drawbar-pull", type=_number("min-drawbar-pull"), help="least drawbar pull, N")
    parser.add_argument("--max-sinkage", type=_number("max-sinkage"), help="largest sinkage, m")
    parser.add_argument("--ratio-range", nargs=2, type=_number("ratio-range"), metavar=("LO", "HI"),
                        help="bounds on the width-diameter ratio B/D")
    if objective:
        parser.add_argument("--objective", choices=("chi", "psi", "eta_s"), help="quantity maximised (default chi)")
    parser.add_argument("--yaw", type=_number("yaw"), help="steering yaw angle, deg (default 25)")
    parser.add_argument("--grouser-height-range", nargs=2, type=_number("grouser-height-range"), metavar=("LO", "HI"),
                        help="box of the grouser height, m, in [0, 0.1]: a design variable if LO < HI, fixed if "
                             "LO = HI (default: a smooth wheel)")
    add_travel_arguments(parser, height=False)
    parser.add_argument("--min-lateral-force", type=_number("min-lateral-force"),
                        help="least lateral force F_y, N, at the --slip-angle (a wheel that must hold a cross-slope)")
    parser.add_argument("--starts", type=int, default=16, help="starts run together (default 16)")


def design_problem(args):
    """A DesignProblem from --problem and the problem flags."""
    import tomllib

    from ..optim import REQUIRED_FIELDS, problem_from_spec

    spec, source = {}, "problem"
    if args.problem:
        source = f"problem file {args.problem}"
        try:
            spec = tomllib.loads(Path(args.problem).read_text())
        except FileNotFoundError:
            raise ParameterError(f"{source}: no such file") from None
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
            raise ParameterError(f"{source}: not valid TOML ({err})") from None
    flags = {"load": args.load, "diameter_range": args.diameter_range, "width_range": args.width_range,
             "slip_range": args.slip_range, "max_torque": args.max_torque, "min_drawbar_pull": args.min_drawbar_pull,
             "max_sinkage": args.max_sinkage, "ratio_range": args.ratio_range,
             "objective": getattr(args, "objective", None), "yaw_deg": args.yaw,
             "grouser_height_range": args.grouser_height_range, "grouser_count": args.grouser_count,
             "slip_angle_deg": args.slip_angle, "min_lateral_force": args.min_lateral_force}
    spec.update({k: v for k, v in flags.items() if v is not None})
    for name in REQUIRED_FIELDS:
        if spec.get(name) is None:
            flag = f"--{name.replace('_', '-')}"
            raise ParameterError(f"{source}: {name} is required (or give {flag})" if args.problem
                                 else f"{flag} is required (or give it in --problem FILE.toml)")
    if not 1 <= args.starts <= 1024:
        raise ParameterError(f"starts must be an integer in [1, 1024], got {args.starts}")
    check_problem_numbers(spec, source)
    soil, options, inputs = model_inputs(args)
    return problem_from_spec(spec, soil, options, source), inputs


# A box's ends that are a wheel's own size: each end is a diameter or a width, so a box
# from 0 asks for a wheel of no size (which the model refuses at the first evaluation).
_SIZE_BOXES = {"diameter_range": "diameter", "width_range": "width"}


def check_problem_numbers(spec: dict, source: str) -> None:
    """Raise `ParameterError` naming `source` unless every numeric field of a design
    problem is a number (a TOML string "32.7" or a true is not) and the diameter and width
    boxes hold wheels of some size."""
    for key, value in spec.items():
        if key == "objective":
            continue
        for v in value if isinstance(value, (list, tuple)) else [value]:
            try:
                check_number(key, v)
            except ParameterError as err:
                raise ParameterError(f"{source}: {err}") from None
        if key in _SIZE_BOXES and isinstance(value, (list, tuple)):
            for v in value:
                try:
                    check_value(_SIZE_BOXES[key], v)
                except ParameterError as err:
                    raise ParameterError(f"{source}: {key}: {err}") from None


def solver_outcome(infeasible: bool, converged: bool, message: str, summary: dict, as_json: bool) -> int | None:
    """Exit code 1 if the solver found no feasible design (`message` on stderr, and the
    `summary` on stdout with --json); else None, after a warning if it did not converge."""
    if infeasible:
        print(f"diffwheel: error: {message}", file=sys.stderr)
        if as_json:
            print(json.dumps(summary, indent=2))
        return 1
    if not converged:
        warn(message)
    return None


def cmd_optimise(args) -> int:
    from .. import optim

    check_plot(args)
    problem, inputs = design_problem(args)
    result = optim.optimise(problem, starts=args.starts, progress=sys.stderr)
    if args.plot:
        optim.plot_design_path(problem, result, args.plot)
    summary = result.as_json()
    if (code := solver_outcome(result.infeasible, result.converged, result.message, summary, args.json)) is not None:
        return code
    warn_if_immobile(result.outputs["drawbar_pull"], "the optimal wheel", " (--min-drawbar-pull 0 asks for one that drives)")
    if args.sensitivity:
        summary["design_sensitivity"] = optim.design_sensitivity(problem, result)
    if args.json:
        print(json.dumps({**summary, "inputs": inputs}, indent=2))
    else:
        d = result.design
        grousers = f", grouser height = {d['grouser_height']:.4g} m" if "grouser_height" in d else ""
        print(f"optimum: D = {d['diameter']:.5g} m, B = {d['width']:.5g} m, slip = {d['slip']:.4g}{grousers}; "
              f"objective = {result.objective:.6g} ({'converged' if result.converged else 'NOT converged'}, "
              f"{result.iterations} iterations, KKT residual {result.kkt_residual:.2g})")
        print(f"active constraints: {', '.join(result.active_constraints) or 'none'}")
        print(f"inputs: {describe_inputs(inputs)}")
        shown = ("chi", "psi", "eta_s", "torque", "drawbar_pull", "sinkage", "steering_moment") + (
            ("lateral_force", "aligning_moment") if problem.slip_angle is not None else ())
        print(_table({k: summary[k] for k in shown}))
    return 0 if result.converged else 1


def cmd_pareto(args) -> int:
    from .. import optim

    check_plot(args)
    if not 2 <= args.points <= MAX_PARETO_POINTS:
        raise ParameterError(f"points must be an integer in [2, {MAX_PARETO_POINTS}], got {args.points}")
    problem, inputs = design_problem(args)
    if problem.objective != "chi":
        raise ParameterError(f"objective: pareto maximises chi over A1 by definition, got {problem.objective!r} "
                             "(remove it from the problem file)")
    front = optim.pareto_front(problem, np.linspace(0.0, 1.0, args.points), starts=args.starts, progress=sys.stderr)
    if args.plot:
        optim.plot_pareto(front, args.plot)
    infeasible = [p for p in front if p["status"] == "infeasible"]
    failed = [p for p in front if not p["converged"]]
    if infeasible:
        print(f"diffwheel: error: {infeasible[0]['message']} ({len(infeasible)} of {len(front)} points of the front "
              "infeasible)", file=sys.stderr)
    elif failed:
        weights = ", ".join(f"{p['A1']:.2f}" for p in failed)
        warn(f"{len(failed)} of {len(front)} points not converged (A1 = {weights}): not optimal")
    immobile = [p for p in front if p["drawbar_pull"] < 0 and p["status"] != "infeasible"]
    if immobile:
        pulls = [p["drawbar_pull"] for p in immobile]
        warn(f"drawbar pull P_D < 0 ({min(pulls):.3g} to {max(pulls):.3g} N) at {len(immobile)} of {len(front)} "
             "points: these wheels cannot propel themselves at their slip (--min-drawbar-pull 0 asks for ones that drive)")
    if args.json:
        print(json.dumps({"front": front, "inputs": inputs}, indent=2))
    elif not infeasible:
        print(f"inputs: {describe_inputs(inputs)}")
        for p in front:
            print(f"A1 = {p['A1']:.2f}: D = {p['diameter']:.4g} m, B = {p['width']:.4g} m, slip = {p['slip']:.3g}, "
                  f"psi = {p['psi']:.5g}, eta_s = {p['eta_s']:.5g}, P_D = {p['drawbar_pull']:.3g} N"
                  + ("" if p["converged"] else f" ({p['status'].upper()})"))
    return 1 if failed else 0


def cmd_design(args) -> int:
    from ..optim import _mission as mission
    from ..optim import _mission_front as front_
    from ..optim._rover import load_rover

    if args.out:
        check_output(args.out, "--out", kind="folder", overwrite=args.overwrite)
    if not 1 <= args.starts <= 1024:
        raise ParameterError(f"starts must be an integer in [1, 1024], got {args.starts}")
    if not 0 <= args.mass_levels <= 1000:
        raise ParameterError(f"mass-levels must be an integer in [0, 1000], got {args.mass_levels}")
    if args.pareto and not 2 <= args.points <= MAX_FRONT_POINTS:
        raise ParameterError(f"points must be an integer in [2, {MAX_FRONT_POINTS}] (weights per side of the simplex: "
                             f"{MAX_FRONT_POINTS * (MAX_FRONT_POINTS + 1) // 2} problems at most), got {args.points}")
    spec = load_rover(args.rover)
    problem = mission.MissionProblem(spec, args.objective, samples=args.samples, confidence=args.confidence)
    result = mission.design(problem, starts=args.starts, progress=sys.stderr)
    summary = {**result.design, **mission.design_metrics(spec, problem, result.design),
               "active_constraints": result.active_constraints, "objective": args.objective,
               "status": result.status, "converged": result.converged, "message": result.message,
               "constraints": result.constraints, "samples": problem.samples if spec.uncertain else 0,
               "confidence": args.confidence if spec.uncertain else None, "evaluations": result.evaluations}
    infeasible = result.status == "infeasible"
    if (code := solver_outcome(infeasible, result.converged, result.message, summary, args.json)) is not None:
        return code
    samples = front_.report_samples(spec, problem, result.design)
    summary["distribution"] = front_.summary_distribution(samples)
    if samples:
        summary["margin_coverage"] = float(np.mean(samples["drawbar_pull_margin"] >= 0.0))
    front = None
    if args.pareto:
        front = front_.mission_front(spec, front_.weight_grid(args.points), samples=args.samples if spec.uncertain
                                     else 1, confidence=args.confidence, starts=max(2, args.starts // 2),
                                     mass_levels=args.mass_levels, progress=sys.stderr)
        summary["front"] = front
    if args.out:
        front_.write_report(args.out, spec, problem, summary, samples, front)
    if args.json:
        print(json.dumps({**summary, "inputs": spec.inputs}, indent=2))
    else:
        print(f"design: D = {summary['diameter']:.5g} m, B = {summary['width']:.5g} m, grouser height = "
              f"{summary['grouser_height']:.4g} m, slip = {summary['slip']:.4g} ({result.status})")
        print(f"energy per metre {summary['energy_per_metre']:.5g} J/m, wheel mass {summary['wheel_mass']:.4g} kg, "
              f"climbable slope {summary['max_slope_deg']:.4g} deg, drawbar-pull margin "
              f"{summary['drawbar_pull_margin']:.4g} N (nominal soil)")
        print(f"active constraints: {', '.join(result.active_constraints) or 'none'}")
        for k, v in summary["distribution"].items():
            print(f"{k}: mean {v['mean']:.4g}, p05 {v['p05']:.4g}, p95 {v['p95']:.4g} (fresh soil samples)")
        if args.out:
            print(f"wrote {Path(args.out) / 'REPORT.md'}")
    return 0 if result.converged else 1


def _settings(args) -> dict:
    """The --set pairs as `{key: value}`, each key once."""
    keys = [key for key, _ in args.settings]
    repeated = next((k for k in keys if keys.count(k) > 1), None)
    if repeated is not None:
        raise ParameterError(f"--set {repeated} is given more than once; give each key once")
    return {key: parse_setting(key, value) for key, value in args.settings}


def cmd_fit(args) -> int:
    from ..calibration._fit import CROSS_VALIDATION_GROUPS, fit
    from ..calibration._fit_inputs import check_priors, parse_fit, parse_prior, parse_prior_soil
    from ..model._params import SOIL_QUANTITIES

    if args.out:
        check_output(args.out, "--out", kind="folder", overwrite=args.overwrite)
    keys, _ = parse_fit(args.fit, "--fit")
    priors = {}
    for text in args.prior:
        key, mean, sd = parse_prior(text)
        if key in priors:
            raise ParameterError(f"--prior {key} is given more than once; give each key once")
        priors[key] = (mean, sd)
    check_priors(priors, keys, "--prior")
    prior_soil = parse_prior_soil(args.prior_soil) if args.prior_soil else None
    if args.cross_validate is not None and args.cross_validate not in CROSS_VALIDATION_GROUPS:
        raise ParameterError(f"--cross-validate groups by one of {', '.join(CROSS_VALIDATION_GROUPS)}, "
                             f"got {args.cross_validate!r}")
    result = fit(args.data, args.fit, soil=args.soil, settings=_settings(args), priors=priors, prior_soil=prior_soil,
                 starts=args.starts, cross_validate=args.cross_validate)
    keys = result.keys
    if args.out:
        result.write(args.out)
    if not result.converged:
        warn(f"the fit did not converge: {result.message}")
    elif not result.follows_data:
        warn(f"the fit is not usable: {result.message}")
    if args.json:
        print(json.dumps(result.as_json(), indent=2))
    else:
        state = ("converged" if result.converged and result.follows_data else
                 "converged, but the model does NOT follow these data" if result.converged else "NOT converged")
        print(f"fitted {', '.join(keys)} to {result.measurements} measured values in {args.data} "
              f"({state}, best of {result.starts} starts, {result.iterations} steps)")
        if result.auto is not None:
            print(f"auto: {result.auto['summary']}")
            for k, v in result.auto["fixed"].items():
                print(f"  {k} fixed at {v['value']:.6g}: {v['reason']}")
        width = max(len(k) for k in keys)
        for k in keys:
            unit = display_unit(SOIL_QUANTITIES[k].unit)
            v, e = result.values[k], result.stderr[k]
            rel = f"  ({e / abs(v):.1%})" if v and math.isfinite(e) else ""
            end = f"  at its {result.at_bound[k]} end" if result.at_bound.get(k) else ""
            print(f"  {k:<{width}}  {v:<12.6g} ± {e:<10.3g} {unit}{rel}{end}")
        for k, r in result.residuals.items():
            n = result.noise[k]
            rel = f" ({r['rms_relative']:.1%} of the range)" if r["rms_relative"] is not None else ""
            print(f"residual {k}: RMS {r['rms']:.4g} {_UNITS[k]}{rel}; noise sd {n['sd']:.4g} {_UNITS[k]} "
                  f"({'estimated' if n['estimated'] else 'given'})")
        for sentence in result.bounds:
            print(f"at an end: {sentence}")
        for sentence in result.prior_conflicts:
            print(f"prior: {sentence}")
        for sentence in result.notes:
            print(f"prior: {sentence}")
        for sentence in result.unidentifiable:
            print(f"unidentifiable: {sentence}")
        if result.cross_validation is not None:
            cv = result.cross_validation
            print(f"cross-validation, leave one {cv['by']} out ({len(cv['groups'])} groups):")
            for k, v in cv["outputs"].items():
                print(f"  {k}: prediction RMS {v['prediction_rms']:.4g} {_UNITS[k]} (mean error "
                      f"{v['prediction_bias']:+.4g}); fit RMS residual {v['fit_rms']:.4g}; noise sd {v['noise_sd']:.4g}")
        if args.out:
            figures = "fit.png and cv.png" if result.cross_validation is not None else "and fit.png"
            print(f"wrote {Path(args.out) / 'soil.toml'}, fit.json, REPORT.md{',' if figures[0] == 'f' else ''} "
                  f"{figures}")
    return 0 if result.converged and result.follows_data else 1


def cmd_predict(args) -> int:
    from ..calibration._predict import FIGURE, predict

    if args.out:
        check_output(args.out, "--out", kind="folder", overwrite=args.overwrite)
    result = predict(args.data, args.soil, settings=_settings(args))
    if args.out:
        result.write(args.out)
    if result.unsolved:
        warn(f"{result.unsolved} row(s) without a solution (status in the output): left out of the errors")
    if args.json:
        print(json.dumps(result.as_json(), indent=2))
    else:
        print(f"{result.summary()}")
        print(f"inputs: {describe_inputs(result.inputs)}")
        print(result.table())
        if args.out:
            print(f"wrote {Path(args.out) / 'REPORT.md'}, predict.json, predictions.csv and {FIGURE}")
    return 0


def cmd_soils(args) -> int:
    presets = {name: {"values": p.values, "source": p.source, "assumed": p.assumed} for name, p in PRESETS.items()}
    if args.json:
        print(json.dumps(presets, indent=2))
        return 0
    for name, p in presets.items():
        print(f"{name}{' (default)' if name == DEFAULT_SOIL else ''}: {p['source']}")
        print("  " + ", ".join(f"{k} = {v:g}" + ("" if SETTABLE_QUANTITIES[k].unit == DIMENSIONLESS
                                                 else f" {SETTABLE_QUANTITIES[k].unit}") for k, v in p["values"].items()))
        print(f"  assumed: {p['assumed']}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = overview_parser(_Parser)
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))

    def command(name, more=""):
        # --help starts with the one line saying what the command does.
        line = COMMANDS[name]
        return sub.add_parser(name, help=line, description=f"{line[0].upper()}{line[1:]}." + (f" {more}" if more else ""))

    p = command("evaluate")
    add_operating_arguments(p)
    add_model_arguments(p)
    p.add_argument("--json", action="store_true", help="print one JSON object (SI units)")
    p.set_defaults(run=cmd_evaluate)

    p = command("reproduce")
    p.add_argument("--out", default="reproduction", help="output folder (default: reproduction)")
    add_model_arguments(p)
    p.add_argument("--json", action="store_true", help="also print claims.json")
    add_overwrite_argument(p)
    p.set_defaults(run=cmd_reproduce)

    p = command("sweep",
                "Each grid flag takes a number (fixed) or LO:HI:N (N evenly spaced "
                "values including both ends); so does --set KEY=... for numeric keys.")
    add_operating_arguments(p, value=_grid)
    add_model_arguments(p)
    p.add_argument("--out", required=True, help="output file: .nc (NetCDF), .csv, or .zarr (resumable)")
    p.add_argument("--chunk", type=int, default=DEFAULT_CHUNK,
                   help=f"points per device per compiled call (default {DEFAULT_CHUNK}); memory grows with it")
    p.add_argument("--workers", type=int, default=None,
                   help="worker processes of a local Dask cluster, one core and one device each (0: this "
                        "process, sharded over its devices); default: one per core from 2^20 points on a CPU "
                        "host, else 0")
    p.add_argument("--scheduler", metavar="ADDRESS", default=None,
                   help="run on the Dask cluster of the scheduler at ADDRESS (e.g. tcp://host:8786); its "
                        "workers write a .zarr --out themselves, so it must be on a file system they share")
    p.add_argument("--json", action="store_true", help="print a JSON summary")
    add_overwrite_argument(p)
    p.add_argument("--restart", action="store_true",
                   help="discard a partial .zarr store left by an interrupted or damaged run and start afresh "
                        "(by default the same command resumes it)")
    p.set_defaults(run=cmd_sweep)

    p = command("sensitivity")
    add_operating_arguments(p)
    add_model_arguments(p)
    p.add_argument("--json", action="store_true", help="print {output: {input: {gradient, elasticity}}}")
    p.add_argument("--out", metavar="DIR", help="write REPORT.md and tornado.png into DIR")
    add_overwrite_argument(p)
    p.set_defaults(run=cmd_sensitivity)

    p = command("optimise")
    add_problem_arguments(p)
    add_model_arguments(p)
    p.add_argument("--json", action="store_true", help="print the optimum as one JSON object")
    p.add_argument("--plot", metavar="FILE.png", help="draw the path over the objective map")
    p.add_argument("--sensitivity", action="store_true",
                   help="add d(D*, B*, slip*)/d(soil parameters, torque limit) by KKT implicit differentiation")
    add_overwrite_argument(p)
    p.set_defaults(run=cmd_optimise)

    p = command("pareto")
    add_problem_arguments(p, objective=False)
    add_model_arguments(p)
    p.add_argument("--points", type=int, default=11,
                   help=f"values of A1 from 0 to 1 (default 11, at most {MAX_PARETO_POINTS})")
    p.add_argument("--json", action="store_true", help="print the front as JSON")
    p.add_argument("--plot", metavar="FILE.png", help="draw psi against eta_s")
    add_overwrite_argument(p)
    p.set_defaults(run=cmd_pareto)

    p = command("design",
                "ROVER.toml gives the rover (mass, wheels, gravity, slope_deg, max_torque, wheel_areal_mass), "
                "the boxes on the design and the soil, optionally [soil_sd] or soil_covariance (docs/design.md).")
    p.add_argument("rover", metavar="ROVER.toml", help="the rover file")
    p.add_argument("--objective", default=MISSION_OBJECTIVES[0], choices=MISSION_OBJECTIVES,
                   help="minimise the energy per metre (default) or the wheel mass, or maximise the climbable "
                        "slope or chi")
    p.add_argument("--confidence", type=float, default=MISSION_CONFIDENCE,
                   help=f"probability P with which each constraint must hold over the soil (default {MISSION_CONFIDENCE})")
    p.add_argument("--samples", type=int, default=MISSION_SAMPLES,
                   help=f"soil samples of the sample-average approximation (default {MISSION_SAMPLES}; ignored "
                        "without uncertainty)")
    p.add_argument("--starts", type=int, default=MISSION_STARTS, help=f"starts run together (default {MISSION_STARTS})")
    p.add_argument("--pareto", action="store_true",
                   help="also the front of energy per metre, wheel mass and climbable slope (weighted sums, then "
                        "minimum energy under wheel-mass limits)")
    p.add_argument("--points", type=int, default=4, help=f"weights per side of the --pareto simplex (default 4, at most {MAX_FRONT_POINTS})")
    p.add_argument("--mass-levels", type=int, default=6,
                   help="wheel-mass limits of the --pareto ε-constraint sweep (default 6; 0: weighted sums only)")
    p.add_argument("--out", metavar="DIR", help="write REPORT.md and figures into DIR")
    p.add_argument("--json", action="store_true", help="print the design as one JSON object")
    add_overwrite_argument(p)
    p.set_defaults(run=cmd_design)

    p = command("fit",
                f"DATA.csv has one row per measurement: {', '.join(INPUT_COLUMNS)} (SI), optionally "
                f"{', '.join(OPTIONAL_INPUT_COLUMNS)}, and any of {', '.join(MEASURED_OUTPUTS)} (an empty cell: "
                f"not measured), optionally their {SD_SUFFIX} columns (else each output's noise is estimated from "
                "its residuals); # lines are comments, other columns are ignored (named on stderr). Several "
                "wheels and loads fit one soil.")
    p.add_argument("data", metavar="DATA.csv", help="the measured test series (CSV with a header row)")
    p.add_argument("--fit", required=True, metavar="KEY,KEY,...",
                   help="the soil keys to fit, comma-separated (e.g. n,kc,kphi,c,phi_deg,K); the others stay as "
                        "--soil and --set give them, which also give the start. 'auto' (or auto:KEY,KEY,...): the "
                        "largest set of n,kc,kphi,c,phi_deg,K,c1,c2 (or those keys) the data determine")
    add_model_arguments(p)
    p.add_argument("--prior", action="append", default=[], metavar="KEY=MEAN:SD",
                   help="a Gaussian prior on a fitted key (e.g. phi_deg=32:2 from a shear-box test); repeatable")
    p.add_argument("--prior-soil", metavar="FILE.toml:REL_SD",
                   help="a Gaussian prior on every fitted key the soil file gives: its value, sd REL_SD of it "
                        "(e.g. bevameter.toml:0.3); --prior overrides it key by key")
    p.add_argument("--cross-validate", nargs="?", const="curve", metavar="BY",
                   help="leave one group out, refit, predict it: BY is wheel, load, slip_angle, grouser_height, "
                        "curve (the default: every input but the slip) or row")
    p.add_argument("--starts", type=int, default=DEFAULT_STARTS,
                   help=f"starts run together, the first at the given soil, the others around it (default {DEFAULT_STARTS})")
    p.add_argument("--out", metavar="DIR",
                   help="write soil.toml (usable as --soil), fit.json, REPORT.md and fit.png (and cv.png)")
    p.add_argument("--json", action="store_true",
                   help="print {parameters: {KEY: {value, stderr, at_bound}}, converged, follows_data, message, "
                        "residuals: {OUTPUT: {rms, rms_relative}}, correlation, unidentifiable, bounds, starts} "
                        "(and prior_conflicts, cross_validation, auto when asked for)")
    add_overwrite_argument(p)
    p.set_defaults(run=cmd_fit)

    p = command("predict",
                "DATA.csv has the columns of fit's data (a shipped series by its name: "
                f"{', '.join(data_files()) or 'none'}); each row's operating point is evaluated with the soil and "
                "options, in one compiled program, and each measured output's error is reported: RMS, bias, "
                "mean |error| and mean |error| over each row's load (forces), radius (sinkage) or load x radius "
                "(moments), overall, per slip angle and, within a slip angle, for its driven (i >= 0) and skidding (i < 0) "
                "rows apart. Rows whose slip or slip angle the model cannot pose are "
                "skipped and counted (on stderr).")
    p.add_argument("data", metavar="DATA.csv", help="the measured test series (CSV with a header row), or a shipped "
                                                    "series' name")
    add_model_arguments(p, soil_required=True)
    p.add_argument("--out", metavar="DIR", help="write REPORT.md, predict.json, predictions.csv and predict.png "
                                                "(measured against predicted, per slip angle) into DIR")
    p.add_argument("--json", action="store_true",
                   help="print {summary, errors: {OUTPUT: {rows, rms, mean_error, mean_abs, mean_abs_normalised, "
                        "max_abs}}, groups, rows, skipped, inputs}")
    add_overwrite_argument(p)
    p.set_defaults(run=cmd_predict)

    p = command("soils")
    p.add_argument("--json", action="store_true", help="print {name: {values, source, assumed}}")
    p.set_defaults(run=cmd_soils)

    p = command("server", _client.DETAILS)
    _client.add_arguments(p)
    p.set_defaults(run=_client.control)
    return parser


def reference_markdown() -> str:
    """The CLI reference (docs/cli.md), generated from the parser itself."""
    import os

    # argparse wraps usage lines to the terminal width; fix it so the file is reproducible.
    saved, os.environ["COLUMNS"] = os.environ.get("COLUMNS"), "100"
    try:
        parser = build_parser()
        sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
        usages = {name: p.format_usage().strip() for name, p in sub.choices.items()}
    finally:
        if saved is None:
            del os.environ["COLUMNS"]
        else:
            os.environ["COLUMNS"] = saved
    lines = ["# Command-line reference", "",
             "Generated from the parser by `python -c 'import diffwheel.cli._commands as c; print(c.reference_markdown())'`;",
             "a test keeps this file equal to that output. Every command exits with status 2 and one line",
             "on stderr for bad input.", ""]
    for name, p in sub.choices.items():
        lines += [f"## diffwheel {name}", "", sub._name_parser_map[name].description or
                  next(a.help for a in sub._choices_actions if a.dest == name), "", "```", usages[name], "```", "",
                  "| flag | meaning |", "|---|---|"]
        for action in p._actions:
            if isinstance(action, argparse._HelpAction):
                continue
            flags = ", ".join(action.option_strings)
            meta = f" {' '.join(action.metavar) if isinstance(action.metavar, tuple) else action.metavar}" \
                if action.metavar else ""
            choices = f" (one of {', '.join(map(str, action.choices))})" if action.choices else ""
            required = " (required)" if action.required else ""
            lines.append(f"| `{flags}{meta.replace('|', '/')}` | {(action.help or '').replace('|', '/')}{choices}{required} |")
        lines.append("")
    lines += ["## Soil and option keys", "",
              "The keys of `--set KEY=VALUE` and of soil TOML files, from the registry of the model's fields "
              "(`diffwheel.SOIL_QUANTITIES`, `diffwheel.OPTION_QUANTITIES`). Numeric keys can be swept "
              "(`--set KEY=LO:HI:N`).", "",
              "| key | symbol | unit | allowed | meaning |", "|---|---|---|---|---|"]
    for q in SETTABLE_QUANTITIES.values():
        allowed = (" / ".join(map(str, q.choices)) if q.choices else "true / false" if q.kind is bool
                   else q.bound.describe().removesuffix(f" {q.unit}"))
        lines.append(f"| `{q.key}` | {q.symbol} | {display_unit(q.unit)} | {allowed} | {q.doc} |")
    lines.append("")
    return "\n".join(lines)


def _output_broken(err: OSError) -> bool:
    """Whether `err`, an error without a file name, is one of writing the standard output
    (a full disk, `> /dev/full`): a print's."""
    import errno

    try:
        sys.stdout.flush()
    except OSError:
        return True
    return err.errno in (errno.ENOSPC, errno.EDQUOT, errno.EFBIG, errno.EIO)


def main(argv=None) -> int:
    """Entry point of the `diffwheel` console script."""
    try:
        with warnings.catch_warnings():
            warnings.showwarning = warning_line
            args = build_parser().parse_args(argv)
            return args.run(args)
    except ParameterError as err:
        print(f"diffwheel: error: {one_line(err)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("diffwheel: interrupted; a .zarr store keeps its finished chunks (the same command resumes)",
              file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        return 0
    except OSError as err:
        if err.filename is None and _output_broken(err):
            print(_client.output_error(sys.stdout, err), file=sys.stderr)
            return 1
        where = f"{one_line(err.filename)}: " if err.filename else ""
        print(f"diffwheel: error: {where}{one_line(err.strerror or err)}", file=sys.stderr)
        return EXIT_BAD_INPUT


if __name__ == "__main__":
    sys.exit(main())
