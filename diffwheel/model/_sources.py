"""A command's inputs and the source of each value: a soil file (TOML), a preset, `--set`
or a field's default."""

from __future__ import annotations

import dataclasses
import tomllib
from pathlib import Path

import equinox as eqx

from ._params import (
    OPTION_KEYS,
    OPTION_QUANTITIES,
    SETTABLE_KEYS,
    SETTABLE_QUANTITIES,
    SOIL_KEYS,
    SOIL_QUANTITIES,
    Options,
    ParameterError,
    Soil,
    given,
)
from ._presets import DEFAULT_SOIL, PRESETS, soil_preset
from ._settings import build_inputs


def load_toml(path: str | Path) -> dict:
    """Read a soil/options TOML file: the `--set` keys, plus an optional `preset` name.

    A file names its base soil (`preset = "NAME"`, which supplies the soil keys it leaves
    out) or gives every soil key: a soil is never completed silently from another one.
    Option keys it leaves out keep their defaults.

    **Arguments:**

    - `path`: the file.

    **Returns:** `{"preset": NAME or None, "settings": {key: value}}`.
    """
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ParameterError(f"soil file {path}: no such file") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise ParameterError(f"soil file {path}: not valid TOML ({err})".replace("\n", " ")) from None
    out = {}
    for key, value in data.items():
        if key == "preset":
            continue
        if key not in SETTABLE_KEYS:
            raise ParameterError(f"soil file {path}: unknown key {key!r}; known: preset, {', '.join(SETTABLE_KEYS)}")
        kind = SETTABLE_QUANTITIES[key].kind
        expected = (int, float) if kind is float else kind
        if isinstance(value, bool) and kind is not bool or not isinstance(value, expected):
            raise ParameterError(f"soil file {path}: {key} has the wrong type ({type(value).__name__})")
        out[key] = float(value) if kind is float else value
    preset = data.get("preset")
    if preset is not None and (not isinstance(preset, str) or preset not in PRESETS):
        raise ParameterError(f"soil file {path}: preset must be one of {', '.join(PRESETS)}, got {preset!r}")
    defaulted = _soil_defaults()
    missing = [k for k in SOIL_KEYS if k not in out and k not in defaulted]
    if preset is None and missing:
        raise ParameterError(f"soil file {path}: missing soil keys {', '.join(missing)}; give every soil key "
                             f"or name the base soil with preset = \"NAME\" ({', '.join(PRESETS)})")
    return {"preset": preset, "settings": out}


def is_soil_file(soil: str) -> bool:
    """Does the `--soil` value name a TOML file rather than a preset?"""
    return soil.endswith(".toml") or Path(soil).is_file()


def _field_defaults(module, quantities_: dict) -> dict:
    """`{key: default}` of the fields of `module` that have one, as users give them."""
    fields = {f.name: f.default for f in dataclasses.fields(module) if f.default is not dataclasses.MISSING}
    values = {}
    for key, q in quantities_.items():
        if q.name in fields:
            value = fields[q.name]
            values[key] = (value.name if isinstance(value, eqx.Module)
                           else float(q.from_model(given(value))) if q.kind is float else value)
    return values


def _soil_defaults() -> dict:
    """The soil keys with a default (laws' extension keys that leave the reference as it is)."""
    return _field_defaults(Soil, SOIL_QUANTITIES)


def _defaults() -> dict:
    """Every settable key that has a default (the options, and the soil's extension keys)."""
    return {**_field_defaults(Options, OPTION_QUANTITIES), **_soil_defaults()}


def resolve_inputs(soil: str = DEFAULT_SOIL, settings: dict | None = None) -> tuple[Soil, Options, dict]:
    """The model inputs of a command, and where each value came from.

    **Arguments:**

    - `soil`: a preset name or the path of a soil TOML file (see `load_toml`).
    - `settings`: `--set` values (keys in `SETTABLE_KEYS`, angles in degrees); they
      override the file.

    **Returns:** `(soil, options, inputs)`, where `inputs` maps every key of `SOIL_KEYS`
    and `OPTION_KEYS` to `{"value": v, "source": s}`: v as the `--set` key takes it
    (angles in degrees) and s one of `"--set"`, `"file PATH"`, `"preset NAME"`, `"default"`.
    """
    settings = dict(settings or {})
    if is_soil_file(soil):
        spec = load_toml(soil)
        preset, given = spec["preset"], {**spec["settings"]}
        origin = {k: f"file {soil}" for k in given}
    else:
        soil_preset(soil)  # an unknown name is an error before anything else
        preset, given, origin = soil, {}, {}
    given.update(settings)
    origin.update({k: "--set" for k in settings})
    built_soil, options = build_inputs(given, preset or DEFAULT_SOIL)
    base = PRESETS[preset].values if preset else {}
    defaults = _defaults()
    inputs = {}
    for key in SOIL_KEYS + OPTION_KEYS:
        if key in given:
            inputs[key] = {"value": given[key], "source": origin[key]}
        elif key in base:
            inputs[key] = {"value": base[key], "source": f"preset {preset}"}
        else:
            inputs[key] = {"value": defaults[key], "source": "default"}
    return built_soil, options, inputs


def describe_inputs(inputs: dict) -> str:
    """`inputs` of `resolve_inputs` as one line, grouped by source."""
    groups: dict[str, list[str]] = {}
    for key, entry in inputs.items():
        value = entry["value"]
        text = str(value).lower() if isinstance(value, bool) else f"{value:g}" if isinstance(value, float) else str(value)
        groups.setdefault(entry["source"], []).append(f"{key} = {text}")
    return "; ".join(f"{source}: {', '.join(items)}" for source, items in groups.items())


def input_sources(inputs: dict) -> dict:
    """`{key: source}` of the `inputs` of `resolve_inputs`."""
    return {k: v["source"] for k, v in inputs.items()}
