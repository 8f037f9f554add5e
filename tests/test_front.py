"""The mission front's problems split over threads (a vmapped program and a multiplier
loop a group) find the designs of one program: each problem's iterations are its own."""

import dataclasses
from pathlib import Path

import numpy as np

from diffwheel import optim

ROOT = Path(__file__).resolve().parents[1]


def test_front_in_groups_finds_the_designs_of_one_program():
    spec = optim.load_rover(ROOT / "examples" / "lunar_rover.toml")
    spec = dataclasses.replace(spec, soil_keys=(), soil_covariance=None)   # the nominal soil, as the benchmark
    weights = optim.weight_grid(3)
    kwargs = dict(starts=1, max_outer=10, inner_steps=10, mass_levels=4)
    plain = optim.mission_front(spec, weights, groups=1, **kwargs)
    fast = optim.mission_front(spec, weights, groups=2, **kwargs)
    assert len(plain) == len(fast) == len(weights) + 4
    assert all(p["status"] == "converged" for p in plain + fast), [(p["status"], q["status"]) for p, q in zip(plain, fast)]
    box = {k: np.ptp(spec.ranges[f"{k}_range"]) for k in ("diameter", "width", "slip", "grouser_height")}
    for p, q in zip(plain, fast):
        assert p["weights"] == q["weights"] and p["max_wheel_mass"] == q["max_wheel_mass"]
        # Both converged (KKT 1e-7): the same optimum, to a millionth of each box.
        for k, width in box.items():
            assert abs(p[k] - q[k]) <= 1e-6 * width, (k, p[k], q[k])
        for k in ("energy_per_metre", "wheel_mass", "max_slope_deg"):
            assert abs(p[k] - q[k]) <= 1e-7 * abs(p[k]), (k, p[k], q[k])
