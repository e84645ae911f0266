"""The Kelvin–Helmholtz scene (``kelvin-helmholtz``) on McNally et al.'s smooth set-up:
the set-up, the growth check on known amplitudes, and today's scheme (n = 32, a
few seconds). No random numbers: the lattice is regular."""
from __future__ import annotations

import numpy as np
import pytest

from sphkit import ParameterError, get_scenario
from sphkit_hydro.kelvin_helmholtz import KHGrowth


def test_the_set_up_is_the_smooth_profile_at_one_pressure():
    sc = get_scenario("kelvin-helmholtz")
    params = sc.resolve({"n": 32})
    p = sc.initial_particles(params)
    rho, vx, _ = sc.profile(params, p.x[:, 1])
    assert np.allclose(p.rho, rho) and np.allclose(p.v[:, 0], vx)
    assert np.allclose((params["gamma"] - 1) * p.rho * p.u, 2.5, rtol=1e-14)
    assert p.m.sum() == pytest.approx(1.5, rel=1e-3)           # half the box at 2, half at 1
    from sphkit.analysis.kelvin_helmholtz import mode_amplitude
    assert mode_amplitude(p.x, p.v, p.m / p.rho) == pytest.approx(0.01, rel=1e-2)


class _Sim:
    def __init__(self, t):
        self.t = t


def _judge(amplitudes, sigma=2.83, dt=0.05):
    chk = KHGrowth(sigma, 0.01)
    chk.rows = [(k * dt, m) for k, m in enumerate(amplitudes)]
    return chk.evaluate(None, None)


def test_the_check_passes_the_linear_rate_and_fails_a_slow_or_a_fast_growth():
    t = np.arange(31) * 0.05
    exact = 0.01 * np.exp(2.83 * t)
    r = _judge(exact)
    assert r.passed is True and r.value == pytest.approx(1.0, abs=1e-9)
    # the window ends at the first output above 0.1: saturation after it is not fitted
    sat = np.minimum(exact, 0.12)
    assert _judge(sat).passed is True
    assert _judge(0.01 * np.exp(1.5 * t)).passed is False                  # damped
    assert _judge(0.01 * np.exp(4.0 * t)).passed is False                  # amplified
    fast = _judge(0.01 * np.exp(20.0 * t))          # above 0.1 by the first fitted output
    assert fast.passed is False and "too few to fit" in fast.detail
    # a sharp vortex sheet: v0 cosh(sigma t), fitted to 0.93 sigma
    r = _judge(0.01 * np.cosh(2.83 * t))
    assert r.passed is True and r.value == pytest.approx(0.927, abs=1e-3)
    # a seed that first falls to a fifth, then grows at the linear rate: damped
    dip = np.where(t < 0.5, 0.01 * np.exp(-3.2 * t),
                   0.01 * np.exp(-1.6) * np.exp(2.83 * (t - 0.5)))
    r = _judge(dip)
    assert r.passed is False and "fell below 0.5 of the seed" in r.detail


def test_todays_scheme_does_not_grow_the_mode():
    """n = 32 (the layers 0.8 spacings wide), alpha = 1: far below the linear rate."""
    sc = get_scenario("kelvin-helmholtz")
    params = sc.resolve({"n": 32, "t_end": 1.0, "n_outputs": 20, "scheme": "monaghan"})
    sim = sc.build(params)
    rep = sim.run(sc.t_end(params), sc.output_times(params))
    c = {c["name"]: c for c in rep.checks}["kh-growth"]
    print(c["detail"])
    assert rep.status == "suspect" and rep.failed_checks == ["kh-growth"]
    assert c["value"] < 0.5
    assert rep.energy_drift < 1e-4
    # the strips carry momentum (-0.21 along x): it is kept to round-off
    p0, p1 = np.array(rep.conserved[0]["momentum"]), np.array(rep.conserved[-1]["momentum"])
    assert np.abs(p1 - p0).max() < 1e-12


@pytest.mark.parametrize("kernel, kept", [("quintic", True), ("cubic", False)])
def test_a_transverse_seed_at_rest_is_steady_only_with_a_wide_kernel(kernel, kept):
    """Uniform gas (contrast 1), no shear, no viscosity: v_y = 0.01 sin 4 pi x is a
    steady flow, so its amplitude must stay. On the lattice the cubic spline (eta =
    1.2) resists the columns' sliding like an elastic solid: the seed swings back as
    a shear wave (0.45 of it left at t = 0.3 at n = 32, the same period at 64 and
    128), which is why the scene's default kernel is the quintic spline (0.94 kept)."""
    sc = get_scenario("kelvin-helmholtz")
    params = sc.resolve({"n": 32, "contrast": 1.0, "alpha": 0.0, "beta": 0.0,
                         "kernel": kernel, "t_end": 0.3, "n_outputs": 10})
    sim = sc.build(params)
    sim.particles.v[:, 0] = 0.0
    rep = sim.run(0.3, sc.output_times(params))
    chk = next(c for c in sim.checks if isinstance(c, KHGrowth))
    m_end = chk.rows[-1][1] / 0.01
    print(kernel, [round(m, 5) for _, m in chk.rows])
    assert rep.energy_drift < 1e-4
    if kept:
        assert m_end > 0.9
    else:
        assert m_end < 0.7


@pytest.mark.parametrize("over, match", [
    ({"n": 16}, "n = 16; expected >= 32"),
    ({"L": 0.2}, "L = 0.2; expected <= 0.1"),
    ({"contrast": 0.0}, "contrast = 0.0; expected > 0"),
    ({"seed_amplitude": 0.1}, "seed_amplitude = 0.1"),
    ({"n_outputs": 4}, "n_outputs = 4; expected >= 10"),
    ({"alpha": -1.0}, "alpha = -1.0"),
])
def test_bad_set_ups_are_refused(over, match):
    with pytest.raises(ParameterError, match=match):
        get_scenario("kelvin-helmholtz").resolve(over)


def test_the_check_passes_the_linearised_flow_from_the_seed():
    """The linearised equations started from the seed on the smooth profiles: M dips
    to 0.82 of the seed (the advected part of the seed), then grows at the linear
    rate; the check's fit gives 0.97 of it and passes."""
    from sphkit.analysis.kelvin_helmholtz import linear_mode_amplitude

    t = np.arange(31) * 0.05
    m = linear_mode_amplitude(t)
    assert m[0] == pytest.approx(0.01, rel=1e-12)
    assert m.min() == pytest.approx(0.0082, abs=2e-4)
    r = _judge(m)
    print(r.detail)
    assert r.passed is True and r.value == pytest.approx(0.97, abs=0.02)


def test_the_run_draws_the_growth_and_the_density_at_the_end(tmp_path):
    from sphkit.cli import run_scenario

    rep, _ = run_scenario("kelvin-helmholtz", {"n": 32, "t_end": 0.2, "n_outputs": 10},
                          out=tmp_path / "kh", progress=False, figures=True)
    for name in ("growth.png", "density.png"):
        f = tmp_path / "kh" / name
        assert f.is_file() and f.stat().st_size > 1000, name
