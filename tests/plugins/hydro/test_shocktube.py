"""The shock-tube scenarios against the exact Riemann solution.

Reference figures come from /work/shared/VERIFY.md (Liu & Liu at t = 0.2 and
Toro's tests); the exact solver's own numbers are checked in test_riemann.py.
Bounds on the L1 error and the energy drift are regression bounds: each
comment gives the value measured when the bound was set (1D runs are
deterministic, there is no randomness anywhere here).
"""
from __future__ import annotations

import numpy as np
import pytest

from sphkit import NumericalError, get_scenario

# Liu & Liu (the seed's set-up) at t = 0.2, membrane at x = 0
LL = dict(p_star=0.42935, u_star=0.67310, rho_star_l=0.5467, rho_star_r=0.4573,
          rho_r=0.25, shock=0.2969, contact=0.1346, rare_tail=-0.0751, rare_head=-0.2366)
# Sod (Toro test 1), shock at x0 + 1.7522 t
SOD = dict(p_star=0.30313, u_star=0.92745, rho_star_l=0.42632, rho_star_r=0.26557,
           rho_r=0.125, shock_speed=1.7522)


# ---------------------------------------------------------------- helpers
def run(name, overrides=None):
    """Resolve, build and run a scenario to its end with its own output times."""
    sc = get_scenario(name)
    params = sc.resolve(overrides or {})
    sim = sc.build(params)
    report = sim.run(sc.t_end(params), sc.output_times(params))
    return sim, report, params


def profile(sim):
    """Moving particles sorted by x: x, rho, v, p, h."""
    p = sim.particles
    mov = ~p.fixed
    x = p.x[mov, 0]
    o = np.argsort(x)
    return dict(x=x[o], rho=p.rho[mov][o], v=p.v[mov, 0][o], p=sim.last.p[mov][o],
                h=p.h[mov][o])


def crossings(x, f, level, lo, hi):
    """Positions in (lo, hi) where f crosses level (linear interpolation)."""
    m = (x > lo) & (x < hi)
    xs, fs = x[m], f[m]
    s = np.sign(fs - level)
    idx = np.flatnonzero(s[:-1] != s[1:])
    return [xs[i] + (level - fs[i]) * (xs[i + 1] - xs[i]) / (fs[i + 1] - fs[i]) for i in idx]


def plateau(prof, field, lo, hi, min_count=5):
    """Median of ``field`` over particles in (lo, hi); insists on enough of them."""
    m = (prof["x"] > lo) & (prof["x"] < hi)
    assert m.sum() >= min_count, f"only {m.sum()} particles in ({lo:.4f}, {hi:.4f})"
    return float(np.median(prof[field][m]))


def check_star_region(prof, ref, t, contact, shock, tail, h, rtol, pos_tol):
    """Shock and contact positions and the star plateaus of a left-rarefaction/right-shock
    problem, ``pos_tol`` in units of ``h``; returns the measured numbers."""
    level_s = 0.5 * (ref["rho_star_r"] + ref["rho_r"])
    xs = crossings(prof["x"], prof["rho"], level_s, contact + 3 * h, shock + 0.2)
    assert xs, "no shock found"
    x_shock = xs[-1]
    level_c = 0.5 * (ref["rho_star_l"] + ref["rho_star_r"])
    xc = crossings(prof["x"], prof["rho"], level_c, tail + 3 * h, shock - 3 * h)
    assert xc, "no contact found"
    x_contact = xc[-1]
    got = dict(
        shock=x_shock, contact=x_contact,
        rho_star_r=plateau(prof, "rho", contact + 3 * h, shock - 3 * h),
        rho_star_l=plateau(prof, "rho", tail + 3 * h, contact - 3 * h),
        p_star=plateau(prof, "p", tail + 3 * h, shock - 3 * h),
        u_star=plateau(prof, "v", tail + 3 * h, shock - 3 * h),
    )
    assert abs(x_shock - shock) < pos_tol * h, (x_shock, shock, h)
    assert abs(x_contact - contact) < pos_tol * h, (x_contact, contact, h)
    for k in ("rho_star_r", "rho_star_l", "p_star", "u_star"):
        assert got[k] == pytest.approx(ref[k], rel=rtol), (k, got[k], ref[k])
    return got


# ---------------------------------------------------------------- Liu & Liu
@pytest.fixture(scope="module")
def liu_liu():
    return run("shock-tube")


def test_liu_liu_default_setup(liu_liu):
    """The seed's set-up: 320 + 80 equal-mass particles, h = 0.015, 40 RK4 steps."""
    sim, report, params = liu_liu
    assert report.status == "ok"
    assert report.n_particles - report.n_fixed == 400
    assert report.steps == 40
    assert report.t_end == pytest.approx(0.2)
    assert [e["t"] for e in report.errors] == pytest.approx([0, 0.05, 0.1, 0.15, 0.2])


def test_liu_liu_waves_and_plateaus(liu_liu):
    """At t = 0.2 (measured: shock 0.2976, contact 0.1301, rho*R 0.4551,
    rho*L 0.5440, p* 0.4273, u* 0.6754 -- all within 0.5 % of exact)."""
    sim, report, params = liu_liu
    prof = profile(sim)
    h = params["h"]
    got = check_star_region(prof, LL, 0.2, LL["contact"], LL["shock"], LL["rare_tail"],
                            h, rtol=0.02, pos_tol=2.0)
    # the contact smears over about one h: tighter than the 2h allowed for the shock
    assert abs(got["contact"] - LL["contact"]) < h
    # one clean density jump at the shock, no ringing across the mid level
    assert len(crossings(prof["x"], prof["rho"], 0.5 * (LL["rho_star_r"] + LL["rho_r"]),
                         0.15, 0.5)) == 1
    # undisturbed states beyond the waves
    assert plateau(prof, "rho", LL["shock"] + 3 * h, 0.55) == pytest.approx(0.25, rel=1e-3)
    assert plateau(prof, "rho", -0.55, LL["rare_head"] - 3 * h) == pytest.approx(1.0, rel=1e-3)


def test_liu_liu_l1_and_energy(liu_liu):
    sim, report, params = liu_liu
    err = report.final_errors
    assert err["t"] == pytest.approx(0.2)
    # measured L1(rho) = 9.13e-3 at t = 0.2 (L1(p) 1.00e-2, L1(v) 1.72e-2)
    assert err["rho"] <= 0.0119
    assert err["v"] <= 0.0224
    # the error is dominated by the smeared jumps and grows as they develop
    rho_l1 = [e["rho"] for e in report.errors]
    assert rho_l1[-1] > rho_l1[0] > 0
    # measured drift 6.2e-7 (RK4, dt = 0.005, buffers at rest do no work)
    assert report.energy_drift <= 2e-6


def test_liu_liu_adaptive_h():
    """h = 1.2 m/rho (grad-h) with RK4; n_left = 160 and dt = 0.001 to keep it
    cheap (the default fixed dt = 0.005 is far above the CFL step of the finer
    h and fails, see the next test). Measured: shock 0.3006, contact 0.1324,
    rho*R 0.4559, rho*L 0.5465, p* 0.4291, u* 0.6738, L1(rho) 7.93e-3,
    energy drift 1.1e-7."""
    sim, report, params = run("shock-tube", {"smoothing": "adaptive", "dt": 0.001,
                                             "n_left": 160, "n_outputs": 1})
    assert report.status == "ok" and report.steps == 200
    prof = profile(sim)
    h_star = plateau(prof, "h", LL["contact"] + 0.02, LL["shock"] - 0.02)
    assert h_star == pytest.approx(1.2 * 0.00375 / LL["rho_star_r"], rel=0.05)
    check_star_region(prof, LL, 0.2, LL["contact"], LL["shock"], LL["rare_tail"],
                      h_star, rtol=0.03, pos_tol=2.0)
    assert report.final_errors["rho"] <= 0.0103
    assert report.energy_drift <= 1e-6


def test_liu_liu_adaptive_h_too_large_fixed_dt_stops_cleanly():
    """Adaptive h with the default fixed dt = 0.005 (about 10x the CFL limit of
    h = 1.2 dx on the dense side) is unstable: the run must stop with a
    NumericalError that names the field and the particles -- measured: u < 0 at
    particles [335, 337, 338] in an RK4 stage at t = 0.0075 -- and leave the last
    accepted state finite, never NaN."""
    sc = get_scenario("shock-tube")
    params = sc.resolve({"smoothing": "adaptive", "n_outputs": 1})
    sim = sc.build(params)
    with pytest.raises(NumericalError) as info:
        sim.run(sc.t_end(params), sc.output_times(params))
    err = info.value
    assert err.field in ("u", "rho", "x", "v", "dt")
    assert err.indices.size > 0
    assert str(int(err.indices[0])) in str(err)
    assert err.t < 0.05
    assert err.report.status == "failed" and err.report.error.startswith("NumericalError")
    p = sim.particles
    for a in (p.x, p.v, p.u, p.h):
        assert np.isfinite(a).all()


def test_liu_liu_leapfrog_adaptive_dt():
    """Leapfrog with the CFL step (dt = 0): 88 steps, bound by cfl.
    Measured: shock 0.2977, contact 0.1302, rho*R 0.4552, p* 0.4273, u* 0.6754,
    L1(rho) 9.03e-3, energy drift 4.9e-6."""
    sim, report, params = run("shock-tube", {"integrator": "leapfrog", "dt": 0.0,
                                             "n_outputs": 1})
    assert set(report.binding) <= {"cfl", "force", "energy"} and report.binding
    prof = profile(sim)
    check_star_region(prof, LL, 0.2, LL["contact"], LL["shock"], LL["rare_tail"],
                      params["h"], rtol=0.03, pos_tol=2.0)
    assert report.final_errors["rho"] <= 0.0118
    assert report.energy_drift <= 1.5e-5


# ---------------------------------------------------------------- Sod
@pytest.fixture(scope="module")
def sod():
    return run("sod")


def test_sod_waves_and_plateaus(sod):
    """PySPH's set-up, adaptive h, leapfrog, t = 0.15. Measured: shock 0.2644
    (exact 0.2628), contact 0.1389 (0.1391), rho*R 0.2649 with h ~ 0.0059 there."""
    sim, report, params = sod
    assert report.status == "ok"
    t = report.t_end
    assert t == pytest.approx(0.15)
    prof = profile(sim)
    shock, contact = SOD["shock_speed"] * t, SOD["u_star"] * t
    tail = -0.07027 * t  # rarefaction tail speed u* - c*L from the exact solver
    h_star = plateau(prof, "h", contact + 0.02, shock - 0.02)
    assert 0.004 < h_star < 0.008  # eta m / rho*R = 0.0059
    check_star_region(prof, SOD, t, contact, shock, tail, h_star, rtol=0.02, pos_tol=2.0)
    assert plateau(prof, "rho", shock + 0.03, 0.45) == pytest.approx(0.125, rel=2e-3)


def test_sod_l1_and_energy(sod):
    sim, report, params = sod
    err = report.final_errors
    # measured L1(rho) = 3.38e-3, L1(v) = 9.38e-3 at t = 0.15
    assert err["rho"] <= 0.0044
    assert err["v"] <= 0.0122
    # measured drift 2.6e-6 (adaptive leapfrog; waves have not reached the buffers)
    assert report.energy_drift <= 8e-6


def test_sod_converges_first_order():
    """L1(rho) at t = 0.15 halves as the resolution doubles (first order, as
    expected with shocks). Measured: 6.75e-3, 3.38e-3, 1.69e-3 (ratios 2.00, 2.00)."""
    l1 = []
    for n in (160, 320, 640):
        sim, report, params = run("sod", {"n_left": n, "n_outputs": 1})
        assert report.status == "ok"
        l1.append(report.final_errors["rho"])
    assert l1[0] > l1[1] > l1[2]
    assert l1[0] / l1[1] >= 1.6, l1
    assert l1[1] / l1[2] >= 1.6, l1


# ---------------------------------------------------------------- Toro's hard cases
def test_toro3_strong_blast_runs_and_gets_the_star_state():
    """Toro test 3 (p_L / p_R = 1e5) on the sod set-up (adaptive h, leapfrog with
    the CFL step), n_left = 60, t = 0.01. What happens: it runs to the end
    (490 steps, all bound by cfl) with finite values; no NumericalError. Measured:
    p* plateau 461.1 (exact 460.894), u* 19.58 (19.5975), shell density 6.0
    (5.99924) with over- and undershoots at its edges; L1(rho) 4.3e-2."""
    sim, report, params = run("sod", {"preset": "toro3", "n_left": 60, "t_end": 0.01,
                                      "n_outputs": 1})
    assert report.status == "ok"
    p = sim.particles
    for a in (p.x, p.v, p.u, p.h, p.rho, sim.last.p):
        assert np.isfinite(a).all()
    t = 0.01
    tail, contact, shock = -13.8996 * t, 19.5975 * t, 23.5175 * t
    prof = profile(sim)
    h = float(np.median(prof["h"]))
    assert plateau(prof, "p", tail + 3 * h, contact - 3 * h) == pytest.approx(460.894, rel=0.02)
    assert plateau(prof, "v", tail + 3 * h, contact - 3 * h) == pytest.approx(19.5975, rel=0.02)
    assert plateau(prof, "rho", tail + 3 * h, contact - 3 * h) == pytest.approx(0.57506,
                                                                                rel=0.02)
    # the thin shocked shell between contact and shock (exact rho = 5.99924)
    shell = plateau(prof, "rho", contact + 0.25 * (shock - contact),
                    shock - 0.25 * (shock - contact), min_count=3)
    assert shell == pytest.approx(5.99924, rel=0.1)
    # undisturbed gas ahead of the shock
    assert plateau(prof, "p", shock + 0.05, 0.45) == pytest.approx(0.01, rel=0.02)
    assert report.final_errors["rho"] <= 0.056  # measured 4.34e-2
    assert report.energy_drift <= 2e-4  # measured 4.6e-5


def test_toro2_near_vacuum_runs_finite():
    """Toro test 2 ("123": two rarefactions leaving p* = 0.00189, rho* = 0.0219)
    on the sod set-up, n_left = 160, t = 0.15. What happens: it runs to the end
    (124 steps; one bound by the energy criterion) with finite, positive values;
    no NumericalError. SPH fills the near-vacuum too much (centre rho 0.043 vs
    0.030 exact at x = +-0.07) but the rarefactions are right (L1(v) 5.8e-3).
    The gas flows out through the open ends at +-2 against p = 0.4: the energy
    it loses is that work, and the energy check judges the rest."""
    sim, report, params = run("sod", {"preset": "toro2", "n_left": 160, "n_outputs": 1})
    assert report.status == "ok"
    p = sim.particles
    for a in (p.x, p.v, p.u, p.h, p.rho, sim.last.p):
        assert np.isfinite(a).all()
    assert (p.u >= 0).all() and (p.rho > 0).all()
    prof = profile(sim)
    centre = np.abs(prof["x"]) < 0.1
    assert prof["rho"][centre].max() < 0.08  # was 1; exact rho <= 0.06 here
    assert prof["p"][centre].max() < 0.01
    # the flow stays symmetric: v(-x) = -v(x)
    assert np.allclose(prof["v"], -prof["v"][::-1], atol=1e-8)
    err = report.final_errors
    assert err["v"] <= 0.0075  # measured 5.76e-3
    assert err["rho"] <= 0.0076  # measured 5.81e-3
    # the gas loses the work it does on the outflowing reservoirs, p v t at each end
    # (2 x 0.4 x 2 x 0.15 = 0.24 of E = 3.08); the energy check counts it ...
    e0, e1 = report.conserved[0]["E_tot"], report.conserved[-1]["E_tot"]
    assert (e0 - e1) == pytest.approx(0.24, rel=1e-3), (e0, e1)
    # ... so the drift is judged against it: measured 1.9e-5
    assert report.energy_drift <= 1e-4
