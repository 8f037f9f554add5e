"""Command-line interface: argument parsing, error reporting, output — no physics here.

Every bad input exits with status 2 and one line on stderr naming the parameter (or
file) and what is allowed.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

from ._evaluate import evaluate_point
from ._params import PRESETS, ParameterError, Wheel, build_inputs, check_value, load_toml, parse_setting

EXIT_BAD_INPUT = 2


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        raise ParameterError(f"{message} (see '{self.prog} --help')")


def _number(name):
    def convert(text):
        try:
            return float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {text!r}") from None
    return convert


def _setting(text):
    key, sep, value = text.partition("=")
    if not sep:
        raise argparse.ArgumentTypeError(f"--set takes KEY=VALUE, got {text!r}")
    return key.strip(), value.strip()


def add_model_arguments(parser: argparse.ArgumentParser) -> None:
    """The soil and option flags shared by every command."""
    parser.add_argument("--soil", default="liu2012", metavar="NAME|FILE.toml",
                        help=f"soil preset ({', '.join(PRESETS)}) or a TOML file of --set keys "
                             "(default: liu2012, the paper's Table 1)")
    parser.add_argument("--set", dest="settings", action="append", type=_setting, default=[],
                        metavar="KEY=VALUE",
                        help="override a soil or model parameter; keys: n, kc, kphi, c, phi_deg, K, c1, "
                             "c2, gamma, K_lateral, theta_r_deg, xi, A1, A2, psi_slip_power, pressure "
                             "(bekker|paper), bulldozing (true|false)")


def add_operating_arguments(parser: argparse.ArgumentParser) -> None:
    """The wheel and operating-point flags of `evaluate` and `sensitivity`."""
    parser.add_argument("--diameter", type=_number("diameter"), required=True, help="wheel diameter D, m")
    parser.add_argument("--width", type=_number("width"), required=True, help="wheel width B, m")
    parser.add_argument("--load", type=_number("load"), required=True, help="vertical load W, N")
    parser.add_argument("--slip", type=_number("slip"), required=True, help="slip ratio i, 0 <= i < 1")
    parser.add_argument("--yaw", type=_number("yaw"), default=25.0, help="steering yaw angle beta, deg (default 25)")


def model_inputs(args):
    """(Soil, Options) from --soil and --set."""
    soil = args.soil
    settings = {}
    if soil.endswith(".toml") or Path(soil).is_file():
        spec = load_toml(soil)
        soil, settings = spec["preset"], spec["settings"]
    for key, value in args.settings:
        settings[key] = parse_setting(key, value)
    return build_inputs(settings, soil)


def operating_point(args):
    """Validated (wheel, load, slip, yaw in rad) from the flags."""
    for name in ("diameter", "width", "load", "slip"):
        check_value(name, getattr(args, name))
    check_value("yaw_deg", args.yaw)
    return Wheel(args.diameter, args.width), args.load, args.slip, math.radians(args.yaw)


_UNITS = {"theta_f": "rad", "theta_m": "rad", "sinkage": "m", "drawbar_pull": "N",
          "bulldozing_resistance": "N", "torque": "N m", "steering_moment": "N m",
          "psi": "-", "eta_s": "-", "chi": "-"}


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


def cmd_evaluate(args) -> int:
    soil, options = model_inputs(args)
    wheel, load, slip, yaw = operating_point(args)
    values = evaluate_point(wheel, soil, load, slip, yaw, options).as_floats()
    if args.json:
        print(json.dumps(values, indent=2))
    else:
        print(f"D = {args.diameter:g} m, B = {args.width:g} m, W = {args.load:g} N, i = {args.slip:g}, "
              f"yaw = {args.yaw:g} deg, soil = {args.soil}")
        print(_table(values))
    return 0


def cmd_reproduce(args) -> int:
    from . import _reproduce

    soil, options = model_inputs(args)
    claims = _reproduce.reproduce(Path(args.out), soil, options, progress=sys.stderr)
    if args.json:
        print(json.dumps(claims, indent=2))
    else:
        for c in claims["claims"]:
            print(f"claim {c['id']}: {'holds' if c['holds'] else 'does not hold'} — {c['claim']}")
        print(f"wrote {args.out}/REPORT.md, claims.json and figures")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="diffwheel", description="Differentiable terramechanics of rigid rover wheels.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser("evaluate", help="all model outputs at one operating point")
    add_operating_arguments(p)
    add_model_arguments(p)
    p.add_argument("--json", action="store_true", help="print one JSON object (SI units)")
    p.set_defaults(run=cmd_evaluate)

    p = sub.add_parser("reproduce", help="reproduce the paper's figures and check its claims")
    p.add_argument("--out", default="reproduction", help="output folder (default: reproduction)")
    add_model_arguments(p)
    p.add_argument("--json", action="store_true", help="also print claims.json")
    p.set_defaults(run=cmd_reproduce)
    return parser


def main(argv=None) -> int:
    """Entry point of the `diffwheel` console script."""
    try:
        args = build_parser().parse_args(argv)
        return args.run(args)
    except ParameterError as err:
        print(f"diffwheel: error: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except BrokenPipeError:
        return 0
    except OSError as err:
        print(f"diffwheel: error: {err.filename or ''}: {err.strerror or err}", file=sys.stderr)
        return EXIT_BAD_INPUT


if __name__ == "__main__":
    sys.exit(main())
