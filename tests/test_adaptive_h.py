r"""Adaptive smoothing lengths (:class:`sphkit.smoothing.AdaptiveH`) and grad-h SPH.

What is checked, and against what:

* **The h-rho relation.** After ``AdaptiveH.density`` every particle obeys
  :math:`h_i = \eta (m_i/\rho_i)^{1/d}` with :math:`\rho_i` the summed density
  at :math:`h_i`. The iteration stops when the Newton step
  :math:`|\Delta h_i| = |f_i/f'_i| \le` ``tol`` :math:`h_i` and keeps the h at
  which rho was summed, so the error left is about that one step. With
  :math:`h^*_i = \eta (m_i/\rho_i)^{1/d}`, to first order
  :math:`(h^*_i - h_i)/h_i = -f_i/(d\rho_i)` and
  :math:`\Delta h_i/h_i = -f_i/(d\rho_i\Omega_i)`, hence the bound asserted
  here:

  .. math:: |h_i - h^*_i| \le 1.01\,\Omega_i\,\mathrm{tol}\,h_i

  (1 % for the second-order terms). It is sharp: the largest
  :math:`|h-h^*|/(\Omega\,\mathrm{tol}\,h)` measured is 0.9958 at the default
  tol = 1e-5 and 0.9992 at tol = 1e-3 on the 3D lattice below (0.0022 tol,
  without Omega, on the Sod tube). The densities are checked against an
  independent brute-force O(N^2) sum at the returned h.
* **Bounds and failures.** ``h_min``/``h_max`` hold for every particle;
  particles pinned at a bound are exactly those listed in
  ``DensityResult.failed``; ``report.counters['h_failures']`` is 0 in a
  normal run and counts the isolated particle once per right-hand side in a
  contrived one, whose values stay finite.
* **Energy.** A 3D Gaussian overpressure in a periodic box (1728 particles,
  Monaghan viscosity, leapfrog with the adaptive step) conserves total
  energy to the measured 1.3e-5 (relative to E_tot; 0.4 % of the largest
  kinetic energy).
* **What the grad-h terms do.** In sphkit's formulation (u evolved with the
  pairwise du/dt of :func:`sphkit.hydro.hydro_forces`) kinetic plus thermal
  energy is conserved *by construction* whatever Omega is: each pair's
  :math:`m_i\dot u_i + m_j\dot u_j` cancels its :math:`m_i a_i\cdot v_i + m_j
  a_j\cdot v_j` exactly. Forcing Omega = 1 therefore leaves the energy
  drift unchanged (measured 1.24e-5 vs 1.29e-5 with grad-h, i.e. no
  measurable difference; asserted only that both stay within the bound). What
  the Omega terms buy is the first law: with them
  :math:`\dot u_i = (P_i/\rho_i^2)\,\dot\rho_i` for the adaptive-h density
  (measured to 3e-10, the finite-difference floor); with Omega = 1 it is
  off by 8.5 % (max over particles), and in an inviscid run the entropy
  function :math:`P/\rho^\gamma` drifts 4x more (rms 1.9e-4 vs 4.4e-5).
  Those two differences are robust and asserted.

Measured on the 2-core development VM (Python 3.11, numpy 2, shared): the
whole file runs in about 20-25 s.
"""
from __future__ import annotations

import attrs
import numpy as np
import pytest

from sphkit import (CFL, AdaptiveH, CubicSpline, ForceCriterion, IdealGas, Leapfrog,
                    MonaghanViscosity, Particles, Simulation, TimestepPolicy, get_scenario)
from sphkit.hydro import hydro_forces
from sphkit.pairs import Box

BOX = Box([0.0, 0.0, 0.0], [1.0, 1.0, 1.0])
GAMMA = 5.0 / 3.0


def _rng(seed):
    print(f"seed = {seed}")
    return np.random.default_rng(seed)


class UnitOmegaH(AdaptiveH):
    """AdaptiveH with the grad-h factors forced to 1 (the inconsistent scheme)."""

    def density(self, kernel, x, m, h, box=None):
        dens = super().density(kernel, x, m, h, box)
        dens.omega = np.ones_like(dens.rho)
        return dens


def gradient_lattice(n, seed, amp=0.3, jitter=0.1):
    """n^3 particles in the periodic unit box with a sinusoidal density gradient.

    A cubic lattice, jittered by ``jitter`` spacings (normal, fixed seed), then
    mapped ``x -> x - amp/(2 pi) sin(2 pi x)`` along the first axis, which gives
    rho ~ 1/(1 - amp cos 2 pi x): density ratio (1 + amp)/(1 - amp) = 1.86 at
    amp = 0.3 (2.3 in the summed density, with the jitter).
    """
    rng = _rng(seed)
    g = (np.arange(n) + 0.5) / n
    x = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    x = x + jitter / n * rng.standard_normal(x.shape)
    x[:, 0] -= amp / (2 * np.pi) * np.sin(2 * np.pi * x[:, 0])
    return np.mod(x, 1.0)


def brute_density(kernel, x, m, h, box=None):
    r""":math:`\rho_i = \sum_j m_j W(|x_i - x_j|, h_i)` over all pairs (minimum image)."""
    dx = x[:, None, :] - x[None, :, :]
    if box is not None:
        L = box.length
        dx -= L * np.round(dx / L)
    r = np.sqrt(np.einsum("ijk,ijk->ij", dx, dx))
    return (m[None, :] * kernel.w(r, h[:, None])).sum(axis=1)


def relation_error(smoothing, m, rho, h, dim):
    """|h - eta (m/rho)^(1/d)| / h."""
    return np.abs(h - smoothing.eta * (m / rho) ** (1.0 / dim)) / h


# ----------------------------------------------------------------------
# the h-rho relation
# ----------------------------------------------------------------------
def _engine(name):
    if name == "compiled":
        pytest.importorskip("numba")
    return name


def density(smoothing, engine, kernel, x, m, h, box=None):
    """The density solve on the numpy path or in the compiled engine."""
    if engine == "numpy":
        return smoothing.density(kernel, x, m, h, box)
    from sphkit.engine import CompiledEngine
    return CompiledEngine(kernel, None, smoothing, box).density(x, m, h)


@pytest.mark.parametrize("engine", ["numpy", "compiled"])
@pytest.mark.parametrize("tol", [None, 1e-3, 1e-10])
def test_h_rho_relation_3d_gradient(tol, engine):
    """3D jittered lattice with a density gradient (periodic, N = 1728).

    Measured max |h - h*|/(Omega tol h): 0.9958 (tol = 1e-5, the default),
    0.9992 (1e-3); rho_max/rho_min = 2.29, Omega in [0.83, 1.17]. tol = 1e-10
    failed 72 of 1728 particles (tol = 1e-8: 2) and took 6x longer before the
    fix in ``AdaptiveH.density`` that stops bisecting away from a round-off
    root. Both engines (numpy, the compiled engine) are checked.
    """
    _engine(engine)
    smoothing = AdaptiveH() if tol is None else AdaptiveH(tol=tol)
    n = 12
    x = gradient_lattice(n, seed=1)
    N = len(x)
    m = np.full(N, 1.0 / N)
    kernel = CubicSpline(3)
    dens = density(smoothing, engine, kernel, x, m, np.full(N, 1.2 / n), BOX)
    print(f"tol = {smoothing.tol}, engine = {engine}")
    assert dens.failed.size == 0, dens.failed
    # the problem is not trivially uniform
    assert dens.rho.max() / dens.rho.min() > 2.0
    err = relation_error(smoothing, m, dens.rho, dens.h, 3)
    ratio = err / (dens.omega * smoothing.tol)
    print(f"max |h - h*|/(Omega tol h) = {ratio.max():.4f}")
    assert ratio.max() <= 1.01
    # the densities are the plain gather sums at the returned h
    rho_ref = brute_density(kernel, x, m, dens.h, BOX)
    np.testing.assert_allclose(dens.rho, rho_ref, rtol=1e-12)


def test_h_rho_relation_sod_refresh():
    """The 1D Sod set-up (plugin ``sod``: adaptive h, eta = 1, fixed buffers)
    after ``Simulation.refresh()``: every particle, buffers included, obeys the
    bound; measured max |h - h*|/h = 0.0022 tol, no failures.
    """
    sim = get_scenario("sod").build(get_scenario("sod").resolve({}))
    assert isinstance(sim.smoothing, AdaptiveH)
    h0 = sim.particles.h.copy()
    sim.refresh()
    p, s = sim.particles, sim.smoothing
    assert sim.last.failed.size == 0
    err = relation_error(s, p.m, p.rho, p.h, 1)
    print(f"max |h - h*|/(tol h) = {(err / s.tol).max():.4f}")
    assert np.all(err <= 1.01 * sim.last.omega * s.tol)
    # refresh really solved for h: the discontinuity moved h off the guess
    assert np.abs(p.h / h0 - 1).max() > 0.1
    np.testing.assert_allclose(p.rho, brute_density(sim.kernel, p.x, p.m, p.h), rtol=1e-12)


@pytest.mark.parametrize("engine", ["numpy", "compiled"])
def test_h_bounds_respected_and_pinned_particles_failed(engine):
    """h_min/h_max that bind: every h stays inside; the particles pinned at a
    bound (within 2 tol of it) are exactly those whose unbounded h lies outside, and exactly those
    reported failed; the others still obey the h-rho relation. In this gather
    formulation rho_i(h_i) depends on h_i only, so the unbounded solution says
    which particles must pin.
    """
    n = 10
    x = gradient_lattice(n, seed=2)
    N = len(x)
    m = np.full(N, 1.0 / N)
    kernel = CubicSpline(3)
    engine = _engine(engine)
    free = density(AdaptiveH(), engine, kernel, x, m, np.full(N, 1.2 / n), BOX)
    assert free.failed.size == 0
    hs = np.sort(free.h)
    tol = AdaptiveH().tol

    def bound_near(k):
        # the middle of the widest gap among the sorted h near rank k, so that
        # no particle's h lies within the failure test's reach (~10 tol) of it
        w = np.arange(k - 50, k + 50)
        best = w[np.argmax(hs[w + 1] - hs[w])]
        assert hs[best + 1] - hs[best] > 60 * tol * hs[best]
        return 0.5 * (hs[best] + hs[best + 1])

    h_min, h_max = bound_near(N // 5), bound_near(4 * N // 5)
    s = AdaptiveH(h_min=h_min, h_max=h_max)
    dens = density(s, engine, kernel, x, m, np.full(N, 1.2 / n), BOX)
    assert dens.h.min() >= h_min and dens.h.max() <= h_max
    must_pin = np.flatnonzero((free.h < h_min) | (free.h > h_max))
    assert must_pin.size > 0.3 * N
    np.testing.assert_array_equal(np.sort(dens.failed), must_pin)
    # a pinned particle ends where bisection towards the bound stops: within
    # 2 tol of it (the last half-interval step is <= tol h); measured 1.97 tol
    near = lambda b: np.abs(dens.h / b - 1) <= 2 * tol * (1 + 1e-9)  # noqa: E731
    pinned = near(h_min) | near(h_max)
    np.testing.assert_array_equal(np.flatnonzero(pinned), must_pin)
    inside = ~pinned
    err = relation_error(s, m, dens.rho, dens.h, 3)
    assert np.all(err[inside] <= 1.01 * dens.omega[inside] * s.tol)
    assert np.all(np.isfinite(dens.rho)) and np.all(np.isfinite(dens.omega))
    # bounds that do not bind change nothing beyond the tolerance
    loose = density(AdaptiveH(h_min=0.5 * hs[0], h_max=2 * hs[-1]), engine,
                    kernel, x, m, np.full(N, 1.2 / n), BOX)
    assert loose.failed.size == 0
    np.testing.assert_allclose(loose.h, free.h, rtol=3 * tol)


# ----------------------------------------------------------------------
# failure counting in a run
# ----------------------------------------------------------------------
def _sod(**overrides):
    sc = get_scenario("sod")
    return sc, sc.resolve({"t_end": 0.02, **overrides})


def test_no_h_failures_in_normal_run():
    """The whole Sod run (t = 0.15): no particle fails, the counter says 0."""
    sc, params = _sod(t_end=0.15)
    sim = sc.build(params)
    rep = sim.run(params["t_end"])
    print(rep.table())
    assert rep.status == "ok"
    assert rep.rhs_evals > 5
    assert rep.counters["h_failures"] == 0


def test_h_failures_counted_for_isolated_particle():
    """The Sod tube plus one particle at x = 5, far beyond every support, with
    h_max = 0.05 (4x the largest h in the tube). The isolated particle sees
    only itself: rho = m W(0, h) < m eta/h for every h, so h runs into h_max
    and the particle fails in every right-hand side; the counter must equal
    the number of evaluations and the run must stay finite.
    """
    from sphkit_hydro.shocktube import SodShockTube

    sc, params = _sod()
    base = sc.build(params)
    p0 = base.particles
    h_tube = float(p0.h.max())
    h_max = 0.05
    assert h_max > 3 * h_tube
    p = Particles(x=np.append(p0.x[:, 0], 5.0), v=np.append(p0.v[:, 0], 0.0),
                  m=np.append(p0.m, p0.m[0]), u=np.append(p0.u, p0.u[-1]),
                  h=np.append(p0.h, h_tube), fixed=np.append(p0.fixed, False))
    lonely = p.n - 1
    smoothing = AdaptiveH(eta=base.smoothing.eta, h_max=h_max)
    sim = attrs.evolve(base, particles=p, smoothing=smoothing, reference=None)
    assert isinstance(sc, SodShockTube)
    rep = sim.run(params["t_end"])
    print(rep.table())
    assert rep.status == "ok"
    assert rep.counters["h_failures"] == rep.rhs_evals > 0
    np.testing.assert_array_equal(sim.last.failed, [lonely])
    q = sim.particles
    tol = smoothing.tol
    assert h_max * (1 - 2 * tol) <= q.h[lonely] <= h_max
    # rho is the self term alone; 1D cubic spline W(0, h) = 2/(3h)
    assert q.rho[lonely] == pytest.approx(q.m[lonely] * 2.0 / (3.0 * q.h[lonely]), rel=1e-12)
    for name in ("x", "v", "u", "h", "rho"):
        assert np.all(np.isfinite(getattr(q, name))), name
    for name in ("p", "cs", "a", "dudt", "omega"):
        assert np.all(np.isfinite(getattr(sim.last, name))), name
    # the tube is unaffected: its particles obey the relation
    tube = np.arange(lonely)
    err = relation_error(smoothing, q.m[tube], q.rho[tube], q.h[tube], 1)
    assert np.all(err <= 1.01 * sim.last.omega[tube] * smoothing.tol)


# ----------------------------------------------------------------------
# grad-h terms: the first law, energy and entropy
# ----------------------------------------------------------------------
def test_gradh_terms_give_first_law():
    r"""du_i/dt from hydro_forces (inviscid) against (P_i/rho_i^2) drho_i/dt,
    with drho/dt by a central difference of the adaptive-h density along a
    smooth velocity field (eps = 1e-5, tol = 1e-10). Measured max error
    relative to max |drho/dt|: 3.1e-10 with grad-h, 8.5e-2 with Omega = 1.
    """
    n = 12
    x = gradient_lattice(n, seed=3)
    N = len(x)
    m = np.full(N, 1.0 / N)
    rng = _rng(4)
    v = 0.1 * np.stack([np.sin(2 * np.pi * x[:, 1]), np.cos(2 * np.pi * x[:, 2]),
                        np.sin(2 * np.pi * x[:, 0])], 1) + 0.01 * rng.standard_normal(x.shape)
    u = np.full(N, 1.5) * (1 + 0.1 * rng.random(N))
    kernel, eos = CubicSpline(3), IdealGas(GAMMA)
    out = {}
    for s in (AdaptiveH(tol=1e-10), UnitOmegaH(tol=1e-10)):
        d = s.density(kernel, x, m, np.full(N, 1.2 / n), BOX)
        P, c = eos.pressure(d.rho, u), eos.sound_speed(d.rho, u)
        f = hydro_forces(kernel, d.pairs, v, m, d.rho, P, c, d.h, None, d.omega)
        eps = 1e-5
        rp = s.density(kernel, x + eps * v, m, d.h, BOX).rho
        rm = s.density(kernel, x - eps * v, m, d.h, BOX).rho
        drho = (rp - rm) / (2 * eps)
        err = np.abs(f.dudt * d.rho**2 / P - drho).max() / np.abs(drho).max()
        out[type(s).__name__] = err
        print(f"{type(s).__name__}: max |rho^2/P du/dt - drho/dt| / max|drho/dt| = {err:.3e}")
    assert out["AdaptiveH"] < 1e-8
    assert out["UnitOmegaH"] > 1e-2


def blob(n, A):
    """n^3 lattice in the periodic unit box, rho = 1, P = 1 + A exp(-r^2/0.15^2)."""
    g = (np.arange(n) + 0.5) / n
    x = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    N = len(x)
    r2 = ((x - 0.5) ** 2).sum(axis=1)
    P = 1.0 + A * np.exp(-r2 / 0.15**2)
    return Particles(x=x, v=np.zeros_like(x), m=np.full(N, 1.0 / N),
                     u=P / (GAMMA - 1.0), h=np.full(N, 1.2 / n))


def _blob_sim(smoothing, A, viscosity, timestep=None):
    kw = {} if timestep is None else {"timestep": timestep}
    return Simulation(particles=blob(12, A), kernel=CubicSpline(3), eos=IdealGas(GAMMA),
                      viscosity=viscosity, smoothing=smoothing, box=BOX,
                      integrator=Leapfrog(), **kw)


def test_energy_conserved_3d_overpressure():
    """Gaussian overpressure (A = 3, sigma = 0.15) in the periodic unit box,
    N = 12^3 = 1728, gamma = 5/3, Monaghan viscosity (alpha 1, beta 2),
    leapfrog with the adaptive step (CFL 0.3, force 0.25), to t = 0.3 (32
    steps; the blast has crossed about half the box).

    Measured: report.energy_drift = 1.30e-5 with grad-h (|dE| = 0.41 % of the
    largest kinetic energy, 5.0e-3), 1.24e-5 with Omega forced to 1 -- no
    measurable difference, as the formulation conserves energy for any
    Omega (module docstring). Bound: 5e-5 for both.
    """
    drifts = {}
    for s in (AdaptiveH(), UnitOmegaH()):
        sim = _blob_sim(s, 3.0, MonaghanViscosity())
        rep = sim.run(0.3, output_times=[0.06, 0.12, 0.18, 0.24])
        ek = max(c["E_kin"] for c in rep.conserved)
        print(type(s).__name__, rep.table().splitlines()[2:5], f"E_kin max {ek:.4e}")
        assert rep.status == "ok"
        assert rep.counters["h_failures"] == 0
        assert ek > 3e-3  # the blob did work
        assert rep.momentum_drift < 1e-12
        drifts[type(s).__name__] = rep.energy_drift
    print(drifts)
    assert drifts["AdaptiveH"] <= 5e-5
    assert drifts["UnitOmegaH"] <= 5e-5


def test_gradh_conserves_entropy_inviscid():
    """Inviscid small overpressure (A = 0.5): smooth adiabatic flow, so
    P/rho^gamma should stay constant. CFL 0.1 (31 steps to t = 0.2) so that
    the time error is below the spatial one. Measured rms relative change
    of the entropy function u/rho^(gamma-1): 4.4e-5 with grad-h, 1.9e-4 with
    Omega = 1. Asserted: grad-h rms < 1e-4 and < half of the Omega = 1 value.
    """
    policy = TimestepPolicy((CFL(0.1), ForceCriterion()))
    rms = {}
    for s in (AdaptiveH(), UnitOmegaH()):
        sim = _blob_sim(s, 0.5, None, policy)
        sim.refresh()
        A0 = sim.particles.u / sim.particles.rho ** (GAMMA - 1)
        rep = sim.run(0.2)
        assert rep.status == "ok" and rep.counters["h_failures"] == 0
        A1 = sim.particles.u / sim.particles.rho ** (GAMMA - 1)
        rms[type(s).__name__] = float(np.sqrt(np.mean((A1 / A0 - 1) ** 2)))
    print(rms)
    assert rms["AdaptiveH"] < 1e-4
    assert rms["AdaptiveH"] < 0.5 * rms["UnitOmegaH"]
