"""The `--set KEY=VALUE` settings (and a soil file's values): numbers and the keys'
types parsed, and a soil and options built from a preset and the settings."""

from __future__ import annotations

import re
from typing import Any

from ._params import (
    OPTION_QUANTITIES,
    SETTABLE_KEYS,
    SETTABLE_QUANTITIES,
    SOIL_QUANTITIES,
    Options,
    ParameterError,
    Soil,
    check_value,
)
from ._presets import DEFAULT_SOIL, soil_preset

# Numbers as the command line and `--set` take them: ASCII decimal notation only. Python's
# `float` and `int` also read digit-group underscores ("4_9" is 49) and digits of other
# scripts ("٤٩" is 49), which no user means as a wheel's size.
_FLOAT_TEXT = re.compile(r"[+-]?(?:(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?|inf|infinity|nan)",
                         re.ASCII | re.IGNORECASE)
_INT_TEXT = re.compile(r"[+-]?[0-9]+", re.ASCII)


def parse_number(text: str, kind: type = float):
    """`text` as a `float` (or, with `kind=int`, an `int`): ASCII decimal notation only
    (`0.3`, `-2`, `1e-3`, `inf`), surrounding spaces allowed; `ValueError` otherwise."""
    stripped = text.strip(" \t") if isinstance(text, str) else None
    pattern = _INT_TEXT if kind is int else _FLOAT_TEXT
    if stripped is None or not pattern.fullmatch(stripped):
        raise ValueError(f"not a {'whole ' if kind is int else ''}number in ASCII decimal notation: {text!r}")
    return kind(stripped)


def parse_setting(key: str, text: str) -> Any:
    """Convert the text of `--set key=text` (or a TOML string) to the key's value type."""
    q = SETTABLE_QUANTITIES.get(key)
    if q is None:
        raise ParameterError(f"unknown parameter {key!r}; known: {', '.join(SETTABLE_KEYS)}")
    if q.kind is str:
        return text
    if q.kind is bool:
        low = text.strip().lower()
        if low not in ("true", "false"):
            raise ParameterError(f"{key} must be true or false, got {text!r}")
        return low == "true"
    try:
        return parse_number(text, q.kind)
    except ValueError:
        allowed = f"one of {', '.join(map(str, q.choices))}" if q.choices else "a number"
        raise ParameterError(f"{key} must be {allowed}, got {text!r}") from None


def _model_values(module, quantities_: dict, settings: dict) -> dict:
    """The fields of `module` (None: none) with the `settings` of their keys applied, in the
    model's units."""
    values = {} if module is None else {q.name: getattr(module, q.name) for q in quantities_.values()}
    for key, q in quantities_.items():
        if key in settings:
            if q.degrees:
                check_value(key, settings[key])
            values[q.name] = q.to_model(float(settings[key])) if q.degrees else settings[key]
    return values


def build_inputs(settings: dict | None = None, soil: str | Soil = DEFAULT_SOIL,
                 **option_overrides) -> tuple[Soil, Options]:
    """A `(Soil, Options)` pair from a preset (or soil) and the flat `--set` keys.

    **Arguments:**

    - `settings`: mapping of keys in `SETTABLE_KEYS` to values (angles in degrees).
    - `soil`: preset name or a `Soil` that the soil keys override.
    - `option_overrides`: further `Options` fields (e.g. `nodes`).

    **Returns:** `(soil, options)`, validated.
    """
    settings = dict(settings or {})
    unknown = set(settings) - set(SETTABLE_KEYS)
    if unknown:
        raise ParameterError(f"unknown parameter {sorted(unknown)[0]!r}; known: {', '.join(SETTABLE_KEYS)}")
    base = soil_preset(soil) if isinstance(soil, str) else soil
    options = {**option_overrides, **_model_values(None, OPTION_QUANTITIES, settings)}
    return Soil(**_model_values(base, SOIL_QUANTITIES, settings)), Options(**options)
