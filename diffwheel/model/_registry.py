"""One registry of every named input and output: key, unit, symbol, range, one-line doc.

An input's `Quantity` stands in the metadata of the module field it sets
(`eqx.field(metadata=quantity(...))`), so that adding a field with its quantity is all a
new soil key, option or law needs: validation, the command line (`--set`, TOML soil
files), sweeps, sensitivities, reports and the documentation read it from there.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np

# Units in UDUNITS spelling, "1" for dimensionless: file attributes take them as they are,
# tables and messages through `display_unit`.
DIMENSIONLESS = "1"


@dataclasses.dataclass(frozen=True)
class Bound:
    """Allowed interval of one parameter, in the unit users give it in."""

    lo: float
    hi: float
    lo_closed: bool
    hi_closed: bool
    unit: str
    whole: bool = False     # only whole numbers (a count)

    def contains(self, x, xp=np):
        """Elementwise: is `x` finite and inside (and whole, for a count)? `xp` is numpy or
        jax.numpy."""
        above = x >= self.lo if self.lo_closed else x > self.lo
        below = x <= self.hi if self.hi_closed else x < self.hi
        inside = xp.isfinite(x) & above & below
        return inside & (x == xp.round(x)) if self.whole else inside

    def describe(self) -> str:
        lo = "-inf" if self.lo == -math.inf else f"{self.lo:g}"
        hi = "inf" if self.hi == math.inf else f"{self.hi:g}"
        unit = "" if self.unit == DIMENSIONLESS else f" {self.unit}"
        interval = f"{'[' if self.lo_closed else '('}{lo}, {hi}{']' if self.hi_closed else ')'}{unit}"
        return f"{interval}, a whole number" if self.whole else interval


@dataclasses.dataclass(frozen=True)
class Quantity:
    """A named input or output, as users see it.

    **Fields:**

    - `key`: the user's name (`--set KEY`, TOML key, sweep coordinate, JSON key).
    - `unit`: the unit users give and get it in (UDUNITS; `"1"` dimensionless).
    - `symbol`: the paper's symbol; `doc`: one line.
    - `bound`: the allowed range (inputs), in `unit`; None for outputs and choices.
    - `field`: the module field it sets, when that differs from `key` (`phi` for
      `phi_deg`); `degrees`: the key is in degrees and the field in radians.
    - `kind`: `float`, `int`, `bool` or `str`; `choices`: the allowed values of an int
      or str (a law's name).
    - `optional`: an input a point may leave out (None), whose terms the model then
      leaves out (the grousers, the slip angle).
    - `if_given`: an optional soil key in a sensitivity table only where the soil gives
      it: no value stands for it left out (K_r: 0 is outside its range), or its law is
      one a soil opts into (n2).
    """

    key: str
    unit: str
    symbol: str
    doc: str
    bound: Bound | None = None
    field: str | None = None
    degrees: bool = False
    kind: type = float
    choices: tuple = ()
    optional: bool = False
    if_given: bool = False

    @property
    def name(self) -> str:
        """The module field (or function argument) the quantity sets."""
        return self.field or self.key

    def to_model(self, value, xp=np):
        """A user's value in the model's unit (radians for a key in degrees); `xp` is numpy,
        jax.numpy or math, so that a value keeps its type (a float stays a float)."""
        if not self.degrees:
            return value
        return math.radians(value) if xp is math else xp.deg2rad(value)

    def from_model(self, value, xp=np):
        """A model value in the user's unit; `xp` as for `to_model`."""
        return xp.degrees(value) if self.degrees else value

    @property
    def scale(self) -> float:
        """The factor from the model's unit to the user's (180/π for a key in degrees), for
        range checks of model values."""
        return 180 / math.pi if self.degrees else 1.0

    def describe(self) -> str:
        """`key`, unit and range (or choices) in a few words, for help texts and tables."""
        if self.choices:
            return f"{self.key} ({'|'.join(map(str, self.choices))})"
        if self.kind is bool:
            return f"{self.key} (true|false)"
        return f"{self.key} {self.bound.describe()}" if self.bound else self.key


def quantity(key: str, unit: str, symbol: str, doc: str, lo=None, hi=None, closed: str = "[]", **kwargs) -> dict:
    """Field metadata carrying the `Quantity` of `key`; `lo`, `hi` (None: unbounded) and
    `closed` (`"[]"`, `"(]"`, `"[)"` or `"()"`) give its range in the user's unit."""
    unit = "deg" if kwargs.get("degrees") else unit
    whole = kwargs.pop("whole", False)
    bound = None
    if kwargs.get("kind", float) is float:   # ints and names have choices, booleans two values
        bound = Bound(-math.inf if lo is None else lo, math.inf if hi is None else hi, closed[0] == "[",
                      closed[1] == "]", unit, whole)
    return {"quantity": Quantity(key, unit, symbol, doc, bound, **kwargs)}


@functools.cache
def quantities(module) -> dict:
    """`{key: Quantity}` of the fields of an equinox module class that carry one, in
    field order."""
    out = {}
    for f in dataclasses.fields(module):
        q = f.metadata.get("quantity")
        if q is not None:
            out[q.key] = dataclasses.replace(q, field=f.name if f.name != q.key else None)
    return out


def display_unit(unit: str) -> str:
    """A unit as tables show it: "–" for dimensionless."""
    return "–" if unit == DIMENSIONLESS else unit

