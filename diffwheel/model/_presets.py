"""The built-in soils: published values, each with its source and what had to be assumed."""

from __future__ import annotations

import dataclasses

from ._params import ParameterError, Soil


@dataclasses.dataclass(frozen=True)
class SoilPreset:
    """A published soil with the source of its values and what had to be assumed."""

    name: str
    values: dict
    source: str
    assumed: str

    def soil(self) -> Soil:
        return Soil.from_degrees(**self.values)


_SAND_REECE = dict(c1=0.43, c2=0.32)   # Wong & Reece (1967), sand
_CLAY_REECE = dict(c1=0.18, c2=0.32)   # Wong & Reece (1967), clay
_EARTH_G = 9.81

PRESETS: dict[str, SoilPreset] = {p.name: p for p in [
    SoilPreset(
        "liu2012",
        dict(n=1.125, kc=779.13, kphi=1.38e6, c=179.71, phi_deg=32.05, K=0.01,
             gamma=1600 * _EARTH_G, K_lateral=0.01, **_SAND_REECE),
        "Liu et al. 2012, Table 1 (their soil bin, Liu et al. 2010)",
        "K = K_lateral = 0.01 m (Wong/Janosi, sand), c1, c2 (Wong & Reece, sand), "
        "gamma = 1600 kg/m^3 x 9.81 m/s^2 (docs/model.md)",
    ),
    SoilPreset(
        "lll-dry-sand",
        dict(n=1.1, kc=990, kphi=1.52843e6, c=1040, phi_deg=28, K=0.025,
             gamma=1600 * _EARTH_G, K_lateral=0.025, **_SAND_REECE),
        "Wong, Theory of Ground Vehicles: dry sand, Land Locomotion Lab",
        "K = K_lateral = 0.025 m (Wong, loose sand), c1, c2 (Wong & Reece, sand), "
        "gamma = 1600 kg/m^3 x 9.81 m/s^2",
    ),
    SoilPreset(
        "lll-sandy-loam-15",
        dict(n=0.7, kc=5270, kphi=1.51504e6, c=1720, phi_deg=29, K=0.01,
             gamma=1700 * _EARTH_G, K_lateral=0.01, **_SAND_REECE),
        "Wong, Theory of Ground Vehicles: sandy loam, LLL, 15 % moisture",
        "K = K_lateral = 0.01 m, c1, c2 (Wong & Reece, sand), gamma = 1700 kg/m^3 x 9.81 m/s^2",
    ),
    SoilPreset(
        "thailand-clay-38",
        dict(n=0.5, kc=13190, kphi=6.9215e5, c=4140, phi_deg=13, K=0.006,
             gamma=1800 * _EARTH_G, K_lateral=0.006, **_CLAY_REECE),
        "Wong, Theory of Ground Vehicles: clayey soil, Thailand, 38 % moisture",
        "K = K_lateral = 0.006 m (Wong, clay), c1, c2 (Wong & Reece, clay), "
        "gamma = 1800 kg/m^3 x 9.81 m/s^2",
    ),
    SoilPreset(
        "lete-sand",
        dict(n=0.79, kc=1.02e5, kphi=5.301e6, c=1300, phi_deg=31.1, K=0.01,
             gamma=1600 * _EARTH_G, K_lateral=0.01, **_SAND_REECE),
        "Wong, Theory of Ground Vehicles: LETE sand",
        "K = K_lateral = 0.01 m (Wong, firm sand), c1, c2 (Wong & Reece, sand), "
        "gamma = 1600 kg/m^3 x 9.81 m/s^2",
    ),
    SoilPreset(
        "lunar-nominal",
        dict(n=1.0, kc=1400, kphi=8.2e5, c=170, phi_deg=35, K=0.018,
             gamma=1600 * 1.62, K_lateral=0.018, **_SAND_REECE),
        "Costes, Farmer & George 1972 (NASA TR R-401); Lunar Sourcebook ch. 9",
        "K_lateral = K, c1, c2 (Wong & Reece, sand), gamma = 1600 kg/m^3 x 1.62 m/s^2 (Moon)",
    ),
    SoilPreset(
        "ishigami2007-simulant",
        dict(n=1.0, kc=1370, kphi=8.14e5, c=800, phi_deg=37.2, K=0.036,
             gamma=1600 * _EARTH_G, K_lateral=0.036, **_SAND_REECE),
        "Ishigami et al. 2007, J. Field Robotics (lunar simulant, soil bin on Earth)",
        "K_lateral = K (their longitudinal K at beta = 0), c1, c2 (Wong & Reece, sand), "
        "gamma = 1600 kg/m^3 x 9.81 m/s^2",
    ),
    SoilPreset(
        "hit-lss1",
        dict(n=1.10, kc=15600, kphi=2.4074e6, c=250, phi_deg=31.9, K=0.010,
             gamma=1600 * _EARTH_G, K_lateral=0.010, **_SAND_REECE),
        "Ding et al. 2015 (HIT-LSS1 lunar simulant, soil bin on Earth)",
        "K_lateral = K, c1, c2 (Wong & Reece, sand), gamma = 1600 kg/m^3 x 9.81 m/s^2",
    ),
]}
DEFAULT_SOIL = "liu2012"

def soil_preset(name: str = DEFAULT_SOIL) -> Soil:
    """The built-in soil `name` (see `PRESETS`; default: the paper's Table 1 sand)."""
    if name not in PRESETS:
        raise ParameterError(f"soil: unknown preset {name!r}; known: {', '.join(PRESETS)}")
    return PRESETS[name].soil()
