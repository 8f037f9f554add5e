"""The statistics of a fit at its minimum: the covariance and standard errors from the
Fisher matrix and the priors, what the data do not determine (in words), each output's
noise, the residuals and whether the model follows the data, and priors in conflict."""

from __future__ import annotations

import math

import numpy as np

from ._data import MEASURED_OUTPUTS

# A direction of the scaled Fisher matrix with an eigenvalue below this is undetermined:
# its standard error exceeds one unit of the parameters' own scales (100 % relative).
UNIDENTIFIABLE_EIGENVALUE = 1.0
# Eigenvalues below this fraction of the largest are zero to float64 precision (an exact
# degeneracy such as kc and kφ at one wheel width): no information at all.
_SINGULAR = 1e-12
# The model follows the data unless an output's RMS residual exceeds this fraction of the
# size of its measured values (the larger of their RMS about 0 and about their mean) and,
# where σ is given, twice σ: a model that misses the data by as much as they are large.
_LACK_OF_FIT = 0.5
PRIOR_CONFLICT = 3.0   # a fitted value more than this many prior sds from its prior is flagged


def _finite_or_none(v):
    return float(v) if v is not None and math.isfinite(v) else None


def _rms(values) -> float:
    """RMS of `values` without overflow (a 1e308 residual squares to inf)."""
    values = np.asarray(values, dtype=float)
    if values.size == 0:
        return math.nan
    top = float(np.max(np.abs(values)))
    if top == 0 or not math.isfinite(top):
        return top
    return top * math.sqrt(float(np.mean((values / top) ** 2)))


def _describe_direction(v, se, coordinates, singular) -> str:
    """One undetermined direction `v` (unit vector in the scaled coordinates) in words."""
    # Every parameter that moves along it by more than 2 % of the largest move, at most four.
    order = [j for j in np.argsort(-np.abs(v)) if abs(v[j]) >= 0.02][:4]
    how = "no information on it" if singular else f"standard error {se:.2g}{' relative' if coordinates[order[0]].log else ''}"
    if len(order) == 1:
        return f"{coordinates[order[0]].key} is not determined by these data ({how})"
    names = [coordinates[j].key for j in order]
    if len(order) == 2:
        a, b = order
        w = np.array([v[b], -v[a]])
        w = w / np.linalg.norm(w) * (1 if w[0] >= 0 else -1)
        combination = (f"{w[0]:.2f}·{coordinates[a].scale_name} {'+' if w[1] >= 0 else '−'} "
                       f"{abs(w[1]):.2f}·{coordinates[b].scale_name}")
        return (f"{names[0]} and {names[1]}: only the combination {combination} is determined by these data, "
                f"not each ({'no information on the other' if singular else f'the other direction has a standard error of {se:.2g}'})")
    sign = 1 if v[order[0]] >= 0 else -1
    terms = " ".join(f"{'+' if sign * v[j] >= 0 else '−'} {abs(v[j]):.2f}·{coordinates[j].scale_name}"
                     for j in order).lstrip("+ ")
    return (f"{', '.join(names[:-1])} and {names[-1]}: the combination {terms} is not determined by these data "
            f"({how}); only combinations across it are")


def _uncertainty(data_s, prior_weight, x, coordinates):
    """(covariance, correlation, stderr, unidentifiable sentences) from the data's Fisher
    matrix in the parameters' own scales (t = ln x or x) and the priors' weights (1/sd
    in x), in the parameters' units. A key with no information at all has an infinite
    stderr and NaN covariance; the correlations are those of the floored covariance."""
    scale = np.array([abs(v) if c.log else 1.0 for v, c in zip(x, coordinates)])
    data_s = np.nan_to_num(data_s, nan=0.0, posinf=0.0, neginf=0.0)
    total_s = data_s + np.diag((prior_weight * scale) ** 2)
    lam_d, vec_d = np.linalg.eigh(data_s)
    top = max(float(lam_d.max()), 0.0)
    sentences = []
    for k in np.argsort(lam_d):
        lam = float(lam_d[k])
        if lam >= UNIDENTIFIABLE_EIGENVALUE:
            break
        v = vec_d[:, k]
        singular = lam <= _SINGULAR * top
        text = _describe_direction(v, 1 / math.sqrt(lam) if lam > 0 else math.inf, coordinates, singular)
        determined = float(v @ total_s @ v)
        if determined >= UNIDENTIFIABLE_EIGENVALUE:
            with_prior = [c.key for c, w in zip(coordinates, prior_weight) if w > 0 and abs(v[coordinates.index(c)]) > 0.2]
            text += (f"; the prior{'s' if len(with_prior) > 1 else ''} on {' and '.join(with_prior)} "
                     f"set{'' if len(with_prior) > 1 else 's'} it" if with_prior else "; the priors set it")
        sentences.append(text)
    lam_t, vec_t = np.linalg.eigh(total_s)
    top_t = max(float(lam_t.max()), 0.0)
    floor = _SINGULAR * top_t if top_t > 0 else 1.0
    cov_s = (vec_t / np.maximum(lam_t, floor)) @ vec_t.T
    sd_s = np.sqrt(np.diag(cov_s))
    correlation = cov_s / np.outer(sd_s, sd_s)
    stderr = sd_s * scale
    for k in np.flatnonzero(lam_t <= floor):
        stderr[np.abs(vec_t[:, k]) > 1e-6] = math.inf
    covariance = cov_s * np.outer(scale, scale)
    none = ~np.isfinite(stderr)
    covariance[none, :] = np.nan
    covariance[:, none] = np.nan
    return covariance, correlation, stderr, sentences


def noise_estimates(table, estimated, weight, nu, sums) -> tuple[dict, np.ndarray]:
    """`({output: {"sd": σ, "estimated": bool}}, weights)` of the measured outputs of
    `table`: the RMS of the given sds, or σ̂_k = √(S_k/ν_k) at the minimum where the noise
    is `estimated` (`nu`, `sums`: ν_k, S_k); the residual weights 1/σ with σ̂ in place."""
    measured = table.measured
    noise, weight = {}, weight.copy()
    for j, k in enumerate(MEASURED_OUTPUTS):
        m = measured[:, j]
        if not m.any():
            continue
        if estimated[j]:
            nu_k = float(nu[j])
            sd = math.sqrt(max(float(sums[j]), 0.0) / nu_k) if nu_k > 0 else math.nan
            noise[k] = {"sd": sd, "estimated": True}
            weight[m, j] = 1.0 / sd if sd > 0 else 0.0
        else:
            noise[k] = {"sd": _rms(table.sd[m, j]), "estimated": False}
    return noise, weight


def residual_statistics(table, pred, estimated, noise: dict) -> tuple[dict, list]:
    """`(residuals, lack)`: `{output: {"rms", "rms_relative"}}` of the fitted values `pred`
    against the measured ones, and a sentence per output the model does not follow
    (`_LACK_OF_FIT`)."""
    residuals, lack = {}, []
    for j, k in enumerate(MEASURED_OUTPUTS):
        m = table.measured[:, j]
        if not m.any():
            continue
        values = table.values[m, j]
        res = pred[m, j] - values
        span = float(values.max() - values.min())
        rms = _rms(res)
        residuals[k] = {"rms": rms, "rms_relative": rms / span if span > 0 else None}
        size = max(_rms(values - values.mean()), _rms(values))
        sd_given = None if estimated[j] else noise[k]["sd"]
        if rms > _LACK_OF_FIT * size and (sd_given is None or rms > 2 * sd_given):
            lack.append(f"the RMS residual of {k}, {rms:.4g}, is {rms / size:.0%} of the size of its measured values "
                        f"(their RMS about 0, or about their mean if larger)")
    return residuals, lack


def prior_conflicts(priors: dict, keys: tuple, x) -> list:
    """A sentence per fitted value of `x` more than `PRIOR_CONFLICT` prior sds from its prior."""
    conflicts = []
    for k, (mean, sd) in priors.items():
        distance = abs(x[keys.index(k)] - mean) / sd
        if distance > PRIOR_CONFLICT:
            conflicts.append(f"{k} = {x[keys.index(k)]:.4g} is {distance:.1f} prior standard deviations from its "
                             f"prior {mean:.4g} ± {sd:.3g}: the data and the prior disagree")
    return conflicts
