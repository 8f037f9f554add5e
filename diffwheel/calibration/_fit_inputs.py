"""What a fit is asked: the soil keys to fit (`--fit`, `--fit auto`) and the Gaussian
priors on them (`--prior KEY=MEAN:SD`, `--prior-soil FILE.toml:REL_SD`), checked."""

from __future__ import annotations

import math

from ..model._laws import Bekker, JanosiHanamoto
from ..model._params import NUMERIC_SOIL_KEYS, SOIL_KEYS, ParameterError, check_value
from ..model._sources import resolve_inputs

FIT_KEYS = NUMERIC_SOIL_KEYS
# `--fit auto` chooses among these unless given its own candidates (`auto:KEY,KEY`): the
# keys of the reference pressure–sinkage and shear laws and of the stress distribution
# (c1, c2), which a single-wheel test series measures; γ and the side walls' K_lateral
# are measured apart.
AUTO_CANDIDATES = tuple(k for k in SOIL_KEYS if k != "K_lateral"
                        and k in (*Bekker.soil_keys, *JanosiHanamoto.soil_keys, "c1", "c2"))


def fit_keys(keys, flag: str = "fit") -> tuple:
    """The free parameters: a list of keys or a comma-separated string, each once, each a
    numeric soil key (`FIT_KEYS`); `ParameterError` naming `flag` otherwise."""
    if isinstance(keys, str):
        keys = [k.strip() for k in keys.split(",")]
    keys = tuple(keys)
    if not keys or any(not k for k in keys):
        raise ParameterError(f"{flag} takes a comma-separated list of soil keys, got {','.join(keys)!r}; "
                             f"known: {', '.join(FIT_KEYS)}")
    for k in keys:
        if k not in FIT_KEYS:
            raise ParameterError(f"{flag}: unknown key {k!r}; known: {', '.join(FIT_KEYS)}")
        if keys.count(k) > 1:
            raise ParameterError(f"{flag}: {k} is given more than once")
    return keys


def parse_fit(value, flag: str = "fit") -> tuple:
    """`(keys, auto)`: the keys to fit, and whether `--fit auto` chooses among them
    (`auto`: `AUTO_CANDIDATES`; `auto:KEY,KEY`: those)."""
    if isinstance(value, str) and (value.strip() == "auto" or value.strip().startswith("auto:")):
        text = value.strip()
        return (fit_keys(text[5:], flag) if text.startswith("auto:") else AUTO_CANDIDATES), True
    return fit_keys(value, flag), False


def parse_prior(text: str) -> tuple[str, float, float]:
    """`KEY=MEAN:SD` (the `--prior` option) as `(key, mean, sd)`."""
    key, sep, value = text.partition("=")
    mean, colon, sd = value.partition(":")
    try:
        if not (sep and colon):
            raise ValueError
        return key.strip(), float(mean), float(sd)
    except ValueError:
        raise ParameterError(f"--prior takes KEY=MEAN:SD (e.g. phi_deg=32:2), got {text!r}") from None


def parse_prior_soil(text, flag: str = "--prior-soil") -> tuple[str, float]:
    """`FILE.toml:REL_SD` (or a `(file, rel_sd)` pair) as `(file, rel_sd)`; the file is
    read when the priors are made (`priors_from_soil`)."""
    if isinstance(text, (tuple, list)) and len(text) == 2:
        path, rel = text
    else:
        path, colon, rel = str(text).rpartition(":")
        if not colon or not path:
            raise ParameterError(f"{flag} takes FILE.toml:REL_SD (e.g. soil_tests.toml:0.3), got {text!r}")
    try:
        rel = float(rel)
    except (TypeError, ValueError):
        raise ParameterError(f"{flag} takes FILE.toml:REL_SD, got a relative sd of {rel!r}") from None
    if not (math.isfinite(rel) and rel > 0):
        raise ParameterError(f"{flag}: the relative sd must be a finite number > 0, got {rel!r}")
    return str(path), rel


def priors_from_soil(path: str, rel_sd: float, keys) -> tuple[dict, list]:
    """Gaussian priors from a soil file's values: mean the file's value, sd `rel_sd` of
    it, for each of `keys` the file gives (itself or through its preset) and that is not
    0 (a relative sd of 0 says nothing); `(priors, notes)`, the notes naming the keys left
    without one."""
    _, _, inputs = resolve_inputs(path)
    priors, notes = {}, []
    for key in keys:
        entry = inputs[key]
        if entry["source"] == "default":
            notes.append(f"no prior on {key}: {path} does not give it")
        elif entry["value"] == 0:
            notes.append(f"no prior on {key}: it is 0 in {path}, and a relative sd of 0 says nothing")
        else:
            priors[key] = (float(entry["value"]), rel_sd * abs(float(entry["value"])))
    return priors, notes


def check_priors(priors: dict | None, keys: tuple, flag: str = "prior") -> dict:
    """`{key: (mean, sd)}` checked: a fitted key, a mean in its range, sd > 0."""
    out = {}
    for key, value in (priors or {}).items():
        if key not in keys:
            known = "known" if key in FIT_KEYS else "unknown"
            raise ParameterError(f"{flag} on {key!r}, which is not fitted ({known} key; fitted: {', '.join(keys)})")
        try:
            mean, sd = (float(v) for v in value)
        except (TypeError, ValueError):
            raise ParameterError(f"{flag} on {key} must be (mean, sd), got {value!r}") from None
        check_value(key, mean)
        if not (math.isfinite(sd) and sd > 0):
            raise ParameterError(f"{flag} on {key}: sd must be a finite number > 0, got {sd!r}")
        out[key] = (mean, sd)
    return out
