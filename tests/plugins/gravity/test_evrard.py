r"""Evrard's adiabatic collapse (Evrard 1988; VERIFY.md): self-gravity + grad-h SPH.

A cold gas sphere, M = R = G = 1, :math:`\rho = 1/(2\pi r)` (so
:math:`M(<r) = r^2`), u = 0.05, gamma = 5/3, at rest, falls in, bounces
in a shock and re-expands. Continuum energies at t = 0:
:math:`E_{pot} = -\int_0^1 G M(r)\,dM/r = -\int_0^1 2r^2\,dr = -2/3`,
:math:`E_{th} = 0.05`, :math:`E_{tot} = -0.6167`.

Set-up: a cubic lattice cut to the unit sphere, then stretched radially so
that the k-th particle by radius sits at :math:`r = \sqrt{(k + 1/2)/N}`
(the discrete M(<r) = r^2; for the lattice this is r -> r^{3/2} up to the
lattice's own radial scatter); no random numbers. Equal masses 1/N,
cubic spline, AdaptiveH (eta 1.2, its default tol), Monaghan viscosity
(alpha 1, beta 2), DirectGravity with the softening following h, leapfrog
with the adaptive step (CFL 0.3, force criterion 0.25).

Measured on the 2-core development VM (shared, load 4-7, so wall times are
upper bounds):

========================  ================  ================  ===============
quantity                  N = 968 (CI)      N = 3016 (slow)   published
========================  ================  ================  ===============
E_pot(0)                  -0.6540 (-1.9 %)  -0.6607 (-0.9 %)  -2/3 continuum
E_th(0)                   0.05 (to 1e-17)   0.05 exact        0.05
max E_kin, at t           0.236, 0.85       0.299, 0.85
max E_th, at t            1.248, 1.2        1.340, 1.15       ~1.1-1.2 [*]
max |E_tot - E0|/|E0|     0.076 %           0.044 %           conserved
report.energy_drift       6.5e-4
steps (t = 0 -> 1.4)      157               281
wall                      15 s              114 s
========================  ================  ================  ===============

[*] the figure usually quoted for high-resolution runs; not re-derived here.
At higher N the thermal peak comes earlier and higher.

Energy is conserved this well because the softening's grad-h ("zeta")
terms of Price & Monaghan (2007) are in the force
(:func:`sphkit.gravity.softening_gradh`). Without them
(``Simulation(gravity_gradh=False)``) the same N = 968 run loses 4.09 % of
its energy through the collapse, an error that halves when N triples; with
a fixed softening of 0.05 instead of h it conserves 0.080 %
(``test_energy_error_without_softening_gradh``, slow).
"""
from __future__ import annotations

import attrs
import numpy as np
import pytest

from sphkit import (AdaptiveH, CubicSpline, IdealGas, Leapfrog, MonaghanViscosity,
                    Simulation)
from sphkit.gravity import DirectGravity
from sphkit_gravity.evrard import evrard_particles

E_POT0 = -2.0 / 3.0
U0 = 0.05


def evrard_sim(n_target: int, gravity=None, gravity_gradh: bool = True) -> Simulation:
    return Simulation(particles=evrard_particles(n_target), kernel=CubicSpline(3),
                      eos=IdealGas(5.0 / 3.0), viscosity=MonaghanViscosity(),
                      gravity=DirectGravity() if gravity is None else gravity,
                      smoothing=AdaptiveH(), integrator=Leapfrog(), name="evrard",
                      gravity_gradh=gravity_gradh)


def _history(report):
    t = np.array([c["t"] for c in report.conserved])
    return t, {k: np.array([c[k] for c in report.conserved])
               for k in ("E_kin", "E_th", "E_pot", "E_tot")}


def _summary(report):
    t, e = _history(report)
    e0 = e["E_tot"][0]
    out = {
        "N": report.n_particles, "steps": report.steps, "wall_s": report.wall_time,
        "E_pot0": e["E_pot"][0], "E_tot0": e0,
        "dE_max": float(np.max(np.abs(e["E_tot"] - e0)) / abs(e0)),
        "energy_drift": report.energy_drift,
        "Ekin_max": float(e["E_kin"].max()), "t_Ekin_max": float(t[np.argmax(e["E_kin"])]),
        "Eth_max": float(e["E_th"].max()), "t_Eth_max": float(t[np.argmax(e["E_th"])]),
        "h_failures": report.counters.get("h_failures"),
    }
    print(report.table())
    for k, v in out.items():
        print(f"  {k:>12} = {v:.6g}" if isinstance(v, float) else f"  {k:>12} = {v}")
    return out


OUTPUTS = [round(0.05 * k, 2) for k in range(1, 28)]   # 0.05 ... 1.35
T_END = 1.4


# ----------------------------------------------------------------------
# initial conditions
# ----------------------------------------------------------------------
def test_initial_profile_and_energies():
    """rho ~ 1/(2 pi r) and the t = 0 energies.

    E_th(0) = sum m u = 0.05 exactly (to 1e-12). E_pot(0) from DirectGravity
    (softened with h, no self term): measured -0.65401 at N = 968 (1.90 %
    less bound than -2/3) and -0.66071 at N = 3016 (0.89 %); asserted within
    3 % and closer at the larger N. SPH density in 0.2 < r < 0.8: median
    rho 2 pi r = 0.997 (N = 968), 1.000 (N = 3016); asserted within 10 %.
    """
    got = {}
    for n_target in (1000, 3000):
        sim = evrard_sim(n_target)
        sim.refresh()
        c = sim.conserved()
        p = sim.particles
        assert p.m.sum() == pytest.approx(1.0, rel=1e-14)
        assert abs(c["E_th"] - U0) <= 1e-12
        assert c["E_kin"] == 0.0
        assert sim.last.failed.size == 0
        r = np.linalg.norm(p.x, axis=1)
        assert r.max() < 1.0
        mid = (r > 0.2) & (r < 0.8)
        ratio = np.median(p.rho[mid] * 2 * np.pi * r[mid])
        got[n_target] = c["E_pot"]
        print(f"N = {p.n}: E_pot(0) = {c['E_pot']:.5f} ({c['E_pot'] / E_POT0 - 1:+.3%}), "
              f"E_th(0) - 0.05 = {c['E_th'] - U0:.1e}, median rho 2 pi r = {ratio:.3f}")
        assert 0.9 < ratio < 1.1
        assert abs(c["E_pot"] / E_POT0 - 1) < 0.03
    assert abs(got[3000] - E_POT0) < abs(got[1000] - E_POT0)


# ----------------------------------------------------------------------
# the collapse
# ----------------------------------------------------------------------
def _check_collapse(s, dE_bound, eth_min):
    assert s["h_failures"] == 0
    assert s["dE_max"] <= dE_bound
    assert s["Eth_max"] >= eth_min
    # the kinetic energy peaks while the gas still falls in; the bounce
    # (maximum compression, peak E_th) comes after it
    assert s["t_Ekin_max"] < s["t_Eth_max"]
    assert 0.9 <= s["t_Eth_max"] <= 1.3
    assert 0.6 <= s["t_Ekin_max"] <= 1.0


def test_evrard_collapse_ci():
    """N = 968 to t = 1.4, through maximum compression (about 30 s).

    Measured (module docstring): |dE|/|E0| = 0.076 %, max E_th = 1.248 at
    t = 1.2, max E_kin = 0.236 at t = 0.85. Bounds: 0.2 %, 1.1.
    """
    sim = evrard_sim(1000)
    rep = sim.run(T_END, output_times=OUTPUTS)
    s = _summary(rep)
    assert rep.status == "ok"
    assert rep.momentum_drift < 1e-12
    _check_collapse(s, dE_bound=2e-3, eth_min=1.1)


@pytest.mark.slow
def test_evrard_collapse_n3000():
    """N = 3016 to t = 1.4 (slow: 114 s measured, 281 steps).

    Measured: |dE|/|E0| = 0.044 %, max E_th = 1.340 at t = 1.15, max E_kin =
    0.299 at t = 0.85. Bounds: 0.15 %, 1.2.
    """
    sim = evrard_sim(3000)
    rep = sim.run(T_END, output_times=OUTPUTS)
    s = _summary(rep)
    assert rep.status == "ok"
    _check_collapse(s, dE_bound=1.5e-3, eth_min=1.2)


@attrs.define
class _FixedSoftening(DirectGravity):
    """DirectGravity with a constant softening, whatever h the caller passes."""

    eps: float = 0.05

    def accelerations(self, x, m, h):
        return super().accelerations(x, m, np.full(len(m), self.eps))

    def gradh_correction(self, kernel, pairs, m, h, rho, omega):
        return None  # the softening does not follow h


@pytest.mark.slow
def test_energy_error_without_softening_gradh():
    """The N = 968 run without the softening's grad-h terms loses 4.09 % of its
    energy; with a fixed softening 0.05 it keeps it to 0.080 %. The terms
    (default) bring the adaptive softening to 0.076 %. Asserted: the run
    without the terms is at least 10 x worse than both others.
    """
    fixed = _summary(evrard_sim(1000, gravity=_FixedSoftening()).run(T_END, output_times=OUTPUTS))
    without = _summary(evrard_sim(1000, gravity_gradh=False).run(T_END, output_times=OUTPUTS))
    with_terms = _summary(evrard_sim(1000).run(T_END, output_times=OUTPUTS))
    assert without["dE_max"] > 10 * fixed["dE_max"]
    assert without["dE_max"] > 10 * with_terms["dE_max"]


def test_scenario_is_this_setup():
    """`sphkit run evrard` builds exactly the particles and components tested here."""
    from sphkit import get_scenario

    sc = get_scenario("evrard")
    sim = sc.build(sc.resolve({}))
    ref = evrard_sim(1000)
    for k in ("x", "m", "u", "h"):
        assert np.array_equal(getattr(sim.particles, k), getattr(ref.particles, k))
    sim.refresh()
    c = sim.conserved()
    print(f"E_pot(0) = {c['E_pot']:.5f}")
    assert c["E_pot"] == pytest.approx(-0.65401, abs=1e-5)
    assert type(sim.gravity).__name__ == "DirectGravity" and sim.gravity_gradh
