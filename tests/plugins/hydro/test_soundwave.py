"""The sound wave (``acoustic-wave``) over ten periods against linear acoustics
(64 particles, 1D, a few seconds each). No random numbers."""
from __future__ import annotations

import numpy as np
import pytest

from sphkit import ParameterError, get_scenario
from sphkit_hydro.soundwave import wave_mode, wave_noise


def run(overrides):
    sc = get_scenario("acoustic-wave")
    params = sc.resolve(overrides)
    sim = sc.build(params)
    rep = sim.run(sc.t_end(params), sc.output_times(params))
    return sc, params, sim, rep


def test_the_initial_wave_is_the_linear_one():
    sc = get_scenario("acoustic-wave")
    params = sc.resolve({})
    p = sc.initial_particles(params)
    a = wave_mode(p.x, p.v)
    # v = A sin(2 pi x0): amplitude A, phase -pi/2 (to O(A) from the displacement)
    assert abs(a) == pytest.approx(params["amplitude"], rel=1e-2)
    assert np.angle(a) == pytest.approx(-np.pi / 2, abs=1e-2)
    assert sc.t_end(params) == 10.0


def test_todays_viscosity_damps_the_wave():
    """alpha = 1, beta = 2 at 64 particles per wavelength: 0.467 of the amplitude is
    left after 10 periods; the check says suspect."""
    sc, params, sim, rep = run({})
    c = {c["name"]: c for c in rep.checks}["sound-amplitude"]
    print(c["detail"])
    assert c["value"] == pytest.approx(0.467, abs=5e-3)
    assert rep.status == "suspect" and rep.failed_checks == ["sound-amplitude"]
    assert rep.energy_drift < 1e-6     # the viscosity's heat is kept


def test_without_viscosity_the_wave_keeps_its_amplitude():
    """alpha = beta = 0: 0.9995 after 10 periods; the run is ok."""
    sc, params, sim, rep = run({"alpha": 0.0, "beta": 0.0})
    c = {c["name"]: c for c in rep.checks}["sound-amplitude"]
    print(c["detail"])
    assert abs(c["value"] - 1.0) < 2e-3
    assert rep.status == "ok", rep.failed_checks
    # and it is about where linear acoustics puts it: L1(v) below half the wave's own
    # 2A/pi (measured 0.42 of it: the phase lag, -0.167 rad, and a growing noise)
    err = [e["v"] / (2 * params["amplitude"] / np.pi) for e in rep.errors]
    print("L1(v) / wave", err)
    assert err[-1] < 0.5
    # the density follows the wave, the lattice's SPH factor included (without it
    # L1(rho) would be 2.8x the wave's own from the start)
    err = [e["rho"] / (2 * params["amplitude"] / np.pi) for e in rep.errors]
    print("L1(rho) / wave", err)
    assert err[0] < 0.01 and err[1] < 0.05 and err[-1] < 0.5


def test_wave_noise_is_what_is_not_the_mode():
    """0 for the pure mode; a known share for the mode plus a zig-zag of the lattice."""
    x = (np.arange(64) + 0.5) / 64
    v = 1e-3 * np.sin(2 * np.pi * x)
    assert wave_noise(x, v) == pytest.approx(0.0, abs=1e-12)
    zig = 5e-4 * (-1.0) ** np.arange(64)          # orthogonal to the mode on the lattice
    # mean |zig| / mean |mode| = 5e-4 / (2e-3 / pi)
    assert wave_noise(x, v + zig) > 0.5
    assert wave_noise(x, v + 0.2 * zig) == pytest.approx(
        np.abs(0.2 * zig).mean() / np.abs(v).mean(), rel=0.3)


def test_a_wave_turned_to_noise_is_suspect_though_its_mode_is_kept():
    """128 per wavelength with the switch (alpha near 0) at CFL 0.3: the mode is kept
    (1.05) but the lattice's short waves grew to 3.1 times it; at CFL 0.15 they do not."""
    sc, params, sim, rep = run({"n": 128, "scheme": "cullen-dehnen"})
    c = {c["name"]: c for c in rep.checks}["sound-amplitude"]
    print(c["detail"])
    assert abs(c["value"] - 1.0) < 0.1                  # the amplitude alone would pass
    assert rep.status == "suspect" and rep.failed_checks == ["sound-amplitude"]
    assert "velocity off the wave's mode is over 0.5" in c["detail"]
    assert wave_noise(sim.particles.x, sim.particles.v) > 2.0
    sc, params, sim, rep = run({"n": 128, "scheme": "cullen-dehnen", "cfl": 0.15})
    assert rep.status == "ok", rep.failed_checks
    assert wave_noise(sim.particles.x, sim.particles.v) < 0.3


@pytest.mark.parametrize("over, match", [
    ({"n": 8}, "n = 8; expected >= 16"),
    ({"amplitude": 0.1}, "amplitude = 0.1"),
    ({"periods": 0.0}, "periods = 0.0; expected > 0"),
    ({"gamma": 0.9}, "gamma = 0.9; expected > 1"),
    ({"alpha": -1.0}, "alpha = -1.0; expected >= 0"),
    ({"integrator": "leepfrog"}, "did you mean 'leapfrog'"),
])
def test_bad_set_ups_are_refused(over, match):
    with pytest.raises(ParameterError, match=match):
        get_scenario("acoustic-wave").resolve(over)
