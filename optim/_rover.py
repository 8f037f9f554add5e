"""A rover and its mission: the rover file, and the mission metrics of a wheel design.

The rover's own quantities (mass, wheel count, gravity, slopes, motor torque, areal mass
of the wheel shell) are the fields of `Rover`, each with its `Quantity` (unit, symbol,
range): the file's validation, the messages and docs/design.md read them from there.
The metrics (docs/design.md) are pure functions of (rover, wheel, soil, slip), jit-,
vmap- and grad-compatible.
"""

from __future__ import annotations

import dataclasses
import json
import math
import tomllib
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

import diffwheel as dw
from diffwheel import Options, ParameterError, Soil, Wheel
from diffwheel.model import (
    LOG_ENTRY_ANGLE_BOUNDS,
    bulldozing_resistance,
    quantities,
    quantity,
    rim_integrals,
    to_model,
)

# Named gravities of the rover file, m/s².
GRAVITIES = {"moon": 1.62, "mars": 3.71, "earth": 9.81}
# The model's range: a wheel sinks near its axle past θf = 80° (`MAX_ENTRY_ANGLE`), and
# no wheel of the Wong–Reece model climbs anywhere near 60°.
MAX_SLOPE_DEG = 60.0


def _field(*args, **kw):
    return eqx.field(converter=lambda v: jnp.asarray(v, dtype=jnp.float64), metadata=quantity(*args, **kw))


class Rover(eqx.Module):
    """A rover on identical wheels that share its weight equally, and its mission.

    **Arguments:** each field's unit, symbol and range are in its `Quantity`
    (`ROVER_QUANTITIES`; the keys of the rover file):

    - `mass`: m, kg, the whole rover (wheels included, fixed).
    - `wheels`: N, the number of driven wheels.
    - `gravity`: g, m/s².
    - `slope`: α, rad, the slopes it must climb (a vector; `slope_deg` in the file).
    - `max_torque`: T_max, N m per wheel (motor limit).
    - `wheel_areal_mass`: ρ_A, kg/m² of rim and side discs.
    """

    mass: jax.Array = _field("mass", "kg", "m", "rover mass, wheels included", 0, None, "()")
    wheels: jax.Array = _field("wheels", "1", "N", "number of identical driven wheels", 1, 64)
    gravity: jax.Array = _field("gravity", "m/s^2", "g", "gravity (moon 1.62, mars 3.71, earth 9.81)", 0, 100, "(]")
    slope: jax.Array = _field("slope_deg", "rad", "α", "slope to climb (a list: each must be climbed)", 0,
                              MAX_SLOPE_DEG, "[)", degrees=True)
    max_torque: jax.Array = _field("max_torque", "N m", "T_max", "motor torque limit per wheel", 0, None, "()")
    wheel_areal_mass: jax.Array = _field("wheel_areal_mass", "kg/m^2", "ρ_A", "areal mass of the rim and discs",
                                         0, None, "[)")

    def load(self, slope):
        """Load per wheel W = m g cos α / N, N, on slope α (rad)."""
        return self.mass * self.gravity * jnp.cos(slope) / self.wheels

    def downhill_force(self, slope):
        """Weight component along the slope per wheel, m g sin α / N, N."""
        return self.mass * self.gravity * jnp.sin(slope) / self.wheels

    @property
    def weight_per_wheel(self):
        """m g / N, N: the unit of the scaled margins."""
        return self.mass * self.gravity / self.wheels


ROVER_QUANTITIES = quantities(Rover)


class RoverMetrics(eqx.Module):
    """The mission metrics of a design on each required slope (leading axis: slopes).

    **Fields:**

    - `load`: W per wheel, N; `drawbar_pull`: P_D, N; `torque`: T, N m; `theta_f`: rad.
    - `drawbar_pull_margin`: P_D − m g sin α / N, N per wheel.
    - `energy_per_metre`: E = N T / (r (1 − i)), J/m, the whole rover.
    - `wheel_mass`: kg, one wheel (no slope axis).
    """

    load: jax.Array
    drawbar_pull: jax.Array
    torque: jax.Array
    theta_f: jax.Array
    drawbar_pull_margin: jax.Array
    energy_per_metre: jax.Array
    wheel_mass: jax.Array


def wheel_mass(wheel: Wheel, areal_mass):
    """Mass of one wheel, kg: ρ_A (π D B + 2 π D²/4 + h_g B N_g).

    The rim (π D B) and two side discs (π D²/4 each) of a shell of areal mass ρ_A, and
    N_g grousers as plates h_g × B of the same sheet.

    **Arguments:**

    - `wheel`: the `Wheel`.
    - `areal_mass`: ρ_A, kg/m².

    **Returns:** kg.
    """
    h, count = wheel.grousers if wheel.grousered else (0.0, 0.0)
    D, B = wheel.diameter, wheel.width
    return areal_mass * (math.pi * D * B + 0.5 * math.pi * D**2 + h * B * count)


def mission_metrics(rover: Rover, wheel: Wheel, soil: Soil, slip, options: Options = Options()) -> RoverMetrics:
    """The mission metrics of `wheel` at slip `slip` on each of the rover's slopes.

    **Arguments:**

    - `rover`: the `Rover`.
    - `wheel`: the design's `Wheel`.
    - `soil`, `options`: model inputs.
    - `slip`: the operating slip ratio i.

    **Returns:** a `RoverMetrics`, each field with the slopes as leading axis.
    """
    slope = jnp.atleast_1d(rover.slope)
    r = jax.vmap(lambda a: dw.rolling_performance(wheel, soil, rover.load(a), slip, options, throw=False))(slope)
    energy = rover.wheels * r.torque / (wheel.radius * (1.0 - slip))
    return RoverMetrics(load=rover.load(slope), drawbar_pull=r.drawbar_pull, torque=r.torque, theta_f=r.theta_f,
                        drawbar_pull_margin=r.drawbar_pull - rover.downhill_force(slope),
                        energy_per_metre=energy, wheel_mass=wheel_mass(wheel, rover.wheel_areal_mass))


def point_turn_moment(rover: Rover, wheel: Wheel, soil: Soil, slip, options: Options = Options(),
                      yaw=to_model("yaw_deg", dw.DEFAULT_YAW_DEG, math)):
    """Steering resistance moment M of one wheel of a point turn on level ground, N m.

    The wheel carries m g / N and yaws by `yaw` from its rolling contact at `slip`
    (Eqs. 13–26).
    """
    return dw.evaluate(wheel, soil, rover.load(0.0), slip, yaw, options, throw=False).steering.total


# Newton steps of the climbable slope and its entry angle together: from the level-ground
# contact and traction ratio four reach rounding over the example rover's box; two more
# are a margin for starts farther from the root.
_SLOPE_STEPS = 6


def max_slope(rover: Rover, wheel: Wheel, soil: Soil, slip, options: Options = Options()):
    """The steepest slope the rover climbs at slip `slip`: the root α* of
    P_D(W(α), i) − m g sin α / N, rad, differentiable (implicit-function theorem).

    The root and its entry angle θf are found together, by Newton's method on the load
    balance and the margin, (ln W(θf) − ln W(α), (P_D(θf) − m g sin α / N)/(m g/N)), in
    (ln θf, α) safeguarded to the model's range and [0, MAX_SLOPE_DEG]: each step one
    evaluation of the rim integrals and their slope in θf, where a Newton step on α alone
    solves the load balance anew at every trial slope. It starts from the level-ground
    contact, α0 = atan(P_D/W), θf scaled to the load at α0 by Bekker's power law W ∝
    θf^(2n+1). A wheel that cannot drive on level ground gets 0, one that climbs past
    MAX_SLOPE_DEG gets that bound (the derivatives are then those of the bound: 0). The
    derivatives are those of the margin's root in α (its own load balance solved there).

    **Arguments:** as `mission_metrics`; `slip` is the slip the climb is made at (the
    `design` command uses the slip box's upper end: the drawbar pull of the model grows
    with slip there, docs/design.md).

    **Returns:** α*, rad.
    """
    top = ROVER_QUANTITIES["slope_deg"].to_model(MAX_SLOPE_DEG, math)

    def performance(alpha, params):
        rover, wheel, soil, slip, options = params
        return dw.rolling_performance(wheel, soil, rover.load(alpha), slip, options, throw=False)

    # Every input is a parameter of the root, none closed over: under jit and vmap they are
    # tracers, which a custom derivative rule must receive as arguments.
    def system(alpha, params):
        rover = params[0]
        return performance(alpha, params).drawbar_pull - rover.downhill_force(alpha), ()

    def solve(params):
        rover_, wheel_, soil_, slip_, options_ = params
        weight = rover_.weight_per_wheel
        flat = performance(jnp.zeros(()), params)
        alpha0 = jnp.clip(jnp.arctan(jnp.maximum(flat.drawbar_pull, 0.0) / weight), 0.0, top)
        power = 2.0 * soil_.sinkage_exponent(slip_) + 1.0
        x0 = jnp.clip(jnp.log(flat.contact.theta_f) + jnp.log(jnp.cos(alpha0)) / power, *LOG_ENTRY_ANGLE_BOUNDS)

        def residuals(x):
            theta_f = jnp.exp(x)
            vertical, horizontal, _ = rim_integrals(theta_f, wheel_, soil_, slip_, options_)
            pull = horizontal
            if options_.bulldozing:
                pull = pull - bulldozing_resistance(wheel_.radius * (1.0 - jnp.cos(theta_f)), wheel_, soil_)
            return jnp.stack([jnp.log(vertical), pull / weight])

        def step(_, state):
            x, alpha = state
            r, dr = jax.jvp(residuals, (x,), (jnp.ones_like(x),))
            f1 = r[0] - jnp.log(rover_.load(alpha))
            f2 = r[1] - jnp.sin(alpha)
            # ∂/∂α of ln W(α) and of the scaled downhill force: −tan α and cos α.
            a11, a12, a21, a22 = dr[0], jnp.tan(alpha), dr[1], -jnp.cos(alpha)
            det = a11 * a22 - a12 * a21
            ok = jnp.isfinite(det) & (jnp.abs(det) > 1e-300)
            det = jnp.where(ok, det, 1.0)
            dx = jnp.where(ok, (a22 * f1 - a12 * f2) / det, 0.0)
            da = jnp.where(ok, (a11 * f2 - a21 * f1) / det, 0.0)
            return jnp.clip(x - dx, *LOG_ENTRY_ANGLE_BOUNDS), jnp.clip(alpha - da, 0.0, top)

        _, alpha = jax.lax.fori_loop(0, _SLOPE_STEPS, step, (x0, alpha0))
        # Level ground undriveable: 0, as the margin is negative on every slope.
        alpha = jnp.where(flat.drawbar_pull > 0.0, alpha, 0.0)
        return alpha, (), jnp.zeros(())

    root = dw.implicit_root(solve, system)
    alpha, _, _ = root((rover, wheel, soil, jnp.asarray(slip, jnp.float64), options))
    clipped = (alpha <= 0.0) | (alpha >= top)
    # Derivatives through the root only where it is interior.
    return jnp.where(clipped, jax.lax.stop_gradient(alpha), alpha)


# --- the rover file ---------------------------------------------------------------------

RANGE_KEYS = ("diameter_range", "width_range", "slip_range", "grouser_height_range")
FILE_KEYS = (*ROVER_QUANTITIES, *RANGE_KEYS, "grouser_count", "soil", "soil_sd", "soil_covariance")
_REQUIRED = (*ROVER_QUANTITIES, "diameter_range", "width_range", "slip_range")


@dataclasses.dataclass
class RoverSpec:
    """A rover file, read and checked (`load_rover`).

    **Fields:**

    - `rover`: the `Rover`.
    - `ranges`: `{name: (lo, hi)}` of `RANGE_KEYS` (grouser heights default (0, 0)).
    - `grouser_count`: N_g, or None (a smooth wheel when the heights are (0, 0)).
    - `soil`, `options`, `inputs`: the nominal soil, options, and where each value came
      from (`diffwheel.resolve_inputs`).
    - `soil_keys`, `soil_covariance`: the uncertain soil keys (their user units, angles in
      degrees) and their covariance; empty and None without uncertainty.
    - `source`: the file's path.
    """

    rover: Rover
    ranges: dict
    grouser_count: float | None
    soil: Soil
    options: Options
    inputs: dict
    soil_keys: tuple = ()
    soil_covariance: np.ndarray | None = None
    source: str = ""

    @property
    def uncertain(self) -> bool:
        return self.soil_covariance is not None


def _number(path, key, value, q=None):
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f"rover file {path}: {key} must be a number, got {value!r}")
    value = float(value)
    if q is not None and not q.bound.contains(np.asarray(value)):
        raise ParameterError(f"rover file {path}: {key} must be a finite number in {q.bound.describe()}, "
                             f"got {value:g}")
    return value


def _range(path, key, value, lo=0.0, hi=math.inf, equal=False):
    if not (isinstance(value, list) and len(value) == 2):
        raise ParameterError(f"rover file {path}: {key} must be a pair [LO, HI], got {value!r}")
    a, b = (_number(path, key, v) for v in value)
    if not (lo <= a and (a <= b if equal else a < b) and b <= hi and math.isfinite(b)):
        relation = "<=" if equal else "<"
        raise ParameterError(f"rover file {path}: {key} must satisfy {lo:g} <= LO {relation} HI <= {hi:g}, "
                             f"got [{a:g}, {b:g}]")
    return (a, b)


def _soil(path, value):
    """The nominal soil from the `soil` key: a preset, a TOML path (relative to the rover
    file), or a table of `--set` keys (with an optional `preset`)."""
    if isinstance(value, str):
        name = value
        if value.endswith(".toml") or (Path(path).parent / value).is_file():
            name = str(Path(path).parent / value)
        try:
            return dw.resolve_inputs(name)
        except ParameterError as err:
            raise ParameterError(f"rover file {path}: soil: {err}") from None
    if isinstance(value, dict):
        table = dict(value)
        preset = table.pop("preset", None)
        if preset is not None and not isinstance(preset, str):
            raise ParameterError(f"rover file {path}: soil.preset must be a preset name, got {preset!r}")
        settings = {}
        for key, v in table.items():
            if key not in dw.SETTABLE_KEYS:
                raise ParameterError(f"rover file {path}: soil.{key}: unknown key; known: preset, "
                                     f"{', '.join(dw.SETTABLE_KEYS)}")
            settings[key] = v
        try:
            return dw.resolve_inputs(preset or "liu2012", settings)
        except ParameterError as err:
            raise ParameterError(f"rover file {path}: soil.{err}") from None
    raise ParameterError(f"rover file {path}: soil must be a preset name, a TOML path or a [soil] table, "
                         f"got {value!r}")


def _covariance_from_fit(path, value):
    fit_path = Path(path).parent / value
    try:
        data = json.loads(fit_path.read_text())
        cov = data["covariance"]
        keys = tuple(cov)
        # fit.json writes null where the fit did not determine a key: no variance to sample.
        undetermined = next((a for a in keys if cov[a][a] is None), None)
        matrix = None if undetermined else np.array([[float(cov[a][b]) for b in keys] for a in keys])
    except FileNotFoundError:
        raise ParameterError(f"rover file {path}: soil_covariance: {fit_path}: no such file") from None
    except (ValueError, KeyError, TypeError, AttributeError):
        raise ParameterError(f"rover file {path}: soil_covariance: {fit_path} is not a fit.json with a "
                             "covariance (diffwheel fit --out DIR writes one)") from None
    if undetermined is not None:
        raise ParameterError(f"rover file {path}: soil_covariance: {undetermined} is not determined by the fit in "
                             f"{fit_path} (its covariance is null); refit with a prior on it or without it")
    for key in keys:
        if key not in dw.NUMERIC_SOIL_KEYS:
            raise ParameterError(f"rover file {path}: soil_covariance: unknown soil key {key!r} in {fit_path}")
    if not (np.all(np.isfinite(matrix)) and np.all(np.linalg.eigvalsh(0.5 * (matrix + matrix.T)) >= -1e-12 *
                                                     np.abs(matrix).max())):
        raise ParameterError(f"rover file {path}: soil_covariance: the covariance in {fit_path} is not "
                             "positive semi-definite")
    return keys, matrix


def load_rover(path: str | Path) -> RoverSpec:
    """Read and check a rover file (TOML; docs/design.md lists its keys).

    **Arguments:**

    - `path`: the file.

    **Returns:** a `RoverSpec`; `ParameterError` naming the key for anything wrong
    (unknown keys included).
    """
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ParameterError(f"rover file {path}: no such file") from None
    except IsADirectoryError:
        raise ParameterError(f"rover file {path}: is a folder") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise ParameterError(f"rover file {path}: not valid TOML ({err})".replace("\n", " ")) from None
    for key in data:
        if key not in FILE_KEYS:
            raise ParameterError(f"rover file {path}: unknown key {key!r}; known: {', '.join(FILE_KEYS)}")
    for key in _REQUIRED:
        if key not in data:
            raise ParameterError(f"rover file {path}: {key} is required")
    values = {}
    for key, q in ROVER_QUANTITIES.items():
        value = data[key]
        if key == "gravity" and isinstance(value, str):
            if value not in GRAVITIES:
                raise ParameterError(f"rover file {path}: gravity must be one of {', '.join(GRAVITIES)} or a number "
                                     f"in m/s^2, got {value!r}")
            value = GRAVITIES[value]
        if key == "slope_deg":
            slopes = value if isinstance(value, list) else [value]
            if not slopes:
                raise ParameterError(f"rover file {path}: slope_deg must be a number or a non-empty list")
            values[q.name] = q.to_model([_number(path, key, v, q) for v in slopes])
            continue
        values[q.name] = _number(path, key, value, q)
        if key == "wheels" and values[q.name] != int(values[q.name]):
            raise ParameterError(f"rover file {path}: wheels must be a whole number, got {values[q.name]:g}")
    rover = Rover(**values)
    ranges = {"diameter_range": _range(path, "diameter_range", data["diameter_range"]),
              "width_range": _range(path, "width_range", data["width_range"]),
              "slip_range": _range(path, "slip_range", data["slip_range"], 0.0, 0.95),
              "grouser_height_range": _range(path, "grouser_height_range", data.get("grouser_height_range", [0, 0]),
                                             0.0, 0.1, equal=True)}
    count = data.get("grouser_count")
    if count is not None:
        count = _number(path, "grouser_count", count, dw.WHEEL_QUANTITIES["grouser_count"])
    if ranges["grouser_height_range"][1] > 0 and count is None:
        raise ParameterError(f"rover file {path}: grouser_count is required with a grouser_height_range above 0")
    soil, options, inputs = _soil(path, data.get("soil", "liu2012"))
    keys, cov = (), None
    if "soil_sd" in data and "soil_covariance" in data:
        raise ParameterError(f"rover file {path}: soil_sd and soil_covariance: give one of them")
    if "soil_sd" in data:
        table = data["soil_sd"]
        if not isinstance(table, dict) or not table:
            raise ParameterError(f"rover file {path}: soil_sd must be a table of standard deviations by soil key")
        for key, value in table.items():
            if key not in dw.NUMERIC_SOIL_KEYS:
                raise ParameterError(f"rover file {path}: soil_sd.{key}: unknown soil key; known: "
                                     f"{', '.join(dw.NUMERIC_SOIL_KEYS)}")
            if _number(path, f"soil_sd.{key}", value) < 0 or not math.isfinite(value):
                raise ParameterError(f"rover file {path}: soil_sd.{key} must be a finite number >= 0, got {value:g}")
        keys = tuple(table)
        cov = np.diag([float(table[k]) ** 2 for k in keys])
    elif "soil_covariance" in data:
        if not isinstance(data["soil_covariance"], str):
            raise ParameterError(f"rover file {path}: soil_covariance must be the path of a fit.json")
        keys, cov = _covariance_from_fit(path, data["soil_covariance"])
    if cov is not None and not np.any(cov):
        keys, cov = (), None   # all standard deviations 0: the deterministic problem
    return RoverSpec(rover=rover, ranges=ranges, grouser_count=count, soil=soil, options=options, inputs=inputs,
                     soil_keys=keys, soil_covariance=cov, source=str(path))


def soil_samples(spec: RoverSpec, samples: int, seed: int = 0) -> Soil:
    """`samples` soils drawn from N(nominal, covariance) over `spec.soil_keys` (the other
    keys nominal), as one `Soil` with a leading sample axis; each value clipped into its
    key's range. The draws are fixed by `seed` (common random numbers: every design is
    judged on the same soils).

    **Returns:** a batched `Soil` (the nominal one, batched, without uncertainty).
    """
    if not spec.uncertain:
        return jax.tree.map(lambda v: jnp.asarray(v)[None], spec.soil)
    keys = spec.soil_keys
    mean = dw.soil_vector(spec.soil, keys)
    # Eigen-decomposition rather than Cholesky: a fit's covariance may be singular.
    w, v = np.linalg.eigh(0.5 * (spec.soil_covariance + spec.soil_covariance.T))
    root = v * np.sqrt(np.maximum(w, 0.0))
    z = np.random.default_rng(seed).standard_normal((samples, len(keys)))
    draws = mean + z @ root.T
    for j, key in enumerate(keys):
        b = dw.BOUNDS[key]
        span = max(abs(mean[j]), 1.0) * 1e-6
        lo = b.lo + (0 if b.lo_closed else span) if math.isfinite(b.lo) else -np.inf
        hi = b.hi - (0 if b.hi_closed else span) if math.isfinite(b.hi) else np.inf
        draws[:, j] = np.clip(draws[:, j], lo, hi)
    return jax.vmap(lambda row: dw.soil_from_vector(row, spec.soil, keys))(jnp.asarray(draws))
