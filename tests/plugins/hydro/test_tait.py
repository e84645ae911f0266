"""The stiff Tait-EOS case: an acoustic pulse in water, against linear acoustics."""
from __future__ import annotations

import numpy as np
import pytest

from sphkit import get_scenario


def _run(overrides=None):
    sc = get_scenario("tait-pulse")
    params = sc.resolve(overrides or {})
    sim = sc.build(params)
    rep = sim.run(sc.t_end(params), sc.output_times(params))
    return sc, params, sim, rep


def test_pulse_splits_and_travels_at_c0():
    """The two halves of the pulse peak at 0.5 -+ c0 t (within one spacing), with
    half the initial excess each (within 5 %); the step is the Courant step
    0.3 h / c, with c = c0 (rho/rho0)^3 a little above c0 (the SPH density of
    the lattice is 0.37 % above rho0, the pulse adds 0.05 %: measured
    dt c0 / 0.3 h = 0.986); the acoustic check passes (measured 0.035 of the
    pulse's L1)."""
    sc, params, sim, rep = _run()
    t = sc.t_end(params)
    p = sim.particles
    x, rho = p.x[:, 0], p.rho
    c0, dx = params["c0"], 1.0 / params["n"]
    excess = rho - np.median(rho)
    for side, centre in ((x < 0.5, 0.5 - c0 * t), (x > 0.5, 0.5 + c0 * t)):
        k = np.argmax(np.where(side, excess, -np.inf))
        print(f"peak at {x[k]:.4f}, expected {centre:.4f}; excess {excess[k]:.4f}")
        assert abs(x[k] - centre) <= dx
        assert excess[k] == pytest.approx(0.5 * params["amplitude"] * params["rho0"], rel=0.05)
    h = params["h_factor"] * dx
    assert rep.binding == {"cfl": rep.steps}
    ratio = rep.dt_max * c0 / (0.3 * h)
    print(f"dt c0 / (0.3 h) = {ratio:.4f}")
    assert 0.97 < ratio < 1.0
    c = {c["name"]: c for c in rep.checks}
    assert rep.status == "ok" and c["acoustic"]["value"] < 0.05
    assert c["energy"]["passed"] is None          # barotropic: not judged
    assert rep.momentum_drift < 1e-12


def test_fixed_step_over_courant_is_not_ok():
    *_, rep = _run({"dt": 7.5e-6})
    print(rep.failed_checks)
    assert rep.status == "suspect" and "fixed-step" in rep.failed_checks
