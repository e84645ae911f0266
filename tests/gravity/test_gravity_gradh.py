"""Grad-h terms of the gravitational softening (Price & Monaghan 2007).

With the softening following an adaptive h, total energy is conserved only if
the force carries the softening's grad-h correction. Measured on this
Evrard-like collapse (739 particles, seed-free lattice, t = 0 -> 1): energy
drift 9.2e-4 with the terms, 2.8e-2 without.
"""
from __future__ import annotations

import numpy as np
import pytest

from sphkit import CubicSpline, IdealGas, MonaghanViscosity, Particles, Simulation
from sphkit.gravity import DirectGravity, softening_gradh
from sphkit.smoothing import AdaptiveH


def _collapse(gradh: bool):
    k = 11
    g = (np.arange(k) + 0.5) / k * 2 - 1
    x = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    x = x[np.linalg.norm(x, axis=1) < 1]
    x = x * np.sqrt(np.linalg.norm(x, axis=1))[:, None]       # rho ~ 1/r
    n = len(x)
    p = Particles(x=x, v=np.zeros_like(x), m=np.full(n, 1.0 / n), u=np.full(n, 0.05),
                  h=np.full(n, 0.1))
    sim = Simulation(particles=p, kernel=CubicSpline(3), eos=IdealGas(5 / 3),
                     viscosity=MonaghanViscosity(), gravity=DirectGravity(),
                     smoothing=AdaptiveH(), gravity_gradh=gradh)
    return sim, sim.run(1.0, [0.5, 1.0])


@pytest.fixture(scope="module")
def runs():
    return {flag: _collapse(flag) for flag in (True, False)}


def test_energy_conserved_with_softening_gradh(runs):
    sim, report = runs[True]
    assert sim.particles.n == 739
    # thermal energy grew by an order of magnitude: the collapse is well under way
    assert report.conserved[-1]["E_th"] > 0.4
    assert report.energy_drift < 3e-3          # measured 9.2e-4


def test_without_the_terms_energy_drifts_much_more(runs):
    with_terms, without = runs[True][1].energy_drift, runs[False][1].energy_drift
    assert without > 10 * with_terms, (with_terms, without)   # measured 2.8e-2 vs 9.2e-4


def test_correction_is_antisymmetric(runs):
    sim, _ = runs[True]
    p = sim.particles
    dens = sim.smoothing.density(sim.kernel, p.x, p.m, p.h)
    a = softening_gradh(sim.kernel, dens.pairs, p.m, dens.h, dens.rho, dens.omega, 1.0)
    total = np.abs((p.m[:, None] * a).sum(axis=0)).max()
    scale = np.sum(p.m * np.linalg.norm(a, axis=1))
    assert scale > 0
    assert total <= 1e-13 * scale
