"""The largest bound remnant, the ejected mass and the spin (sphkit.analysis.remnant)."""
from __future__ import annotations

import numpy as np
import pytest

from sphkit.analysis.remnant import largest_remnant
from sphkit.errors import ParameterError
from sphkit_gravity.planet import place_particles, polytrope_density

SEED = 20240611


def test_remnant_of_a_blob_and_fast_particles():
    rng = np.random.default_rng(SEED)
    print(f"seed = {SEED}")
    nb, nf, ns = 400, 12, 30
    # a uniform sphere (R = 1, M = 1) spinning slowly, with small random motions
    r = np.cbrt(rng.uniform(0, 1, nb))
    d = rng.normal(size=(nb, 3))
    xb = d / np.linalg.norm(d, axis=1)[:, None] * r[:, None]
    omega = np.array([0.0, 0.0, 0.3])
    vb = np.cross(omega, xb) + 0.05 * rng.normal(size=(nb, 3))
    # fast particles leaving at 5 v_esc, and a small far-away clump bound to itself only
    xf = rng.normal(size=(nf, 3)) * 0.3 + [3.0, 0, 0]
    vf = rng.normal(size=(nf, 3)) + [5 * np.sqrt(2), 0, 0]
    xs = rng.normal(size=(ns, 3)) * 0.05 + [0, 30.0, 0]
    vs = np.tile([0.0, 0.5, 0.0], (ns, 1))
    x = np.concatenate([xb, xf, xs]) + [10.0, -5.0, 2.0]
    v = np.concatenate([vb, vf, vs]) + [0.5, 0.1, 0.0]
    m = np.concatenate([np.full(nb, 1.0 / nb), np.full(nf, 0.002), np.full(ns, 0.001)])
    h = np.full(m.size, 0.05)
    res = largest_remnant(x, v, m, h)
    assert res.converged
    assert res.bound[:nb].all() and not res.bound[nb:].any()
    assert res.mass == pytest.approx(1.0)
    assert res.ejected_mass == pytest.approx(nf * 0.002)
    assert res.ejected[nb:nb + nf].all() and not res.ejected[:nb].any()
    assert res.debris_mass == pytest.approx(ns * 0.001)
    assert np.allclose(res.v_com, np.average(vb, axis=0, weights=m[:nb]) + [0.5, 0.1, 0.0])
    assert res.omega[2] == pytest.approx(0.3, rel=0.1)
    assert res.period == pytest.approx(2 * np.pi / np.linalg.norm(res.omega))
    # starting from the densest particle finds the same blob
    rho = np.concatenate([np.full(nb, 1.0), np.full(nf, 0.01), np.full(ns, 0.5)])
    assert np.array_equal(largest_remnant(x, v, m, h, rho=rho, seed="density").bound,
                          res.bound)


def test_remnant_of_two_separated_bodies_is_the_bigger_one():
    x1, m1 = place_particles(300)
    x2, m2 = place_particles(100, M=0.3, R=0.7)
    x = np.concatenate([x1, x2 + [20.0, 0, 0]])
    v = np.concatenate([np.zeros((300, 3)), np.tile([0.0, 0.1, 0], (100, 1))])
    m = np.concatenate([m1, m2])
    rho = np.concatenate([polytrope_density(np.linalg.norm(x1, axis=1)),
                          polytrope_density(np.linalg.norm(x2, axis=1), 0.3, 0.7)])
    h = 1.2 * np.cbrt(m / np.maximum(rho, 0.05))     # SPH-like smoothing lengths
    # bound to each other (0.1 < v_esc = 0.36 at 20 R): pure binding counts both ...
    assert largest_remnant(x, v, m, h).mass == pytest.approx(1.3)
    # ... the friends-of-friends clump of the seed keeps the companion out
    res = largest_remnant(x, v, m, h, link=2.0)
    assert res.mass == pytest.approx(1.0)
    assert res.bound[:300].all() and not res.bound[300:].any()
    assert res.ejected_mass == 0.0 and res.debris_mass == pytest.approx(0.3)


def test_remnant_spin_of_a_solid_body_and_of_a_core_with_an_envelope():
    x, m = place_particles(500)
    omega = np.array([0.1, -0.05, 0.4])
    v = np.cross(omega, x)
    res = largest_remnant(x, v, m)
    assert np.allclose(res.omega, omega, rtol=1e-10)       # I^-1 L exact for a solid body
    assert np.allclose(res.omega_rigid, omega, rtol=1e-10)
    assert res.period == pytest.approx(2 * np.pi / np.linalg.norm(omega))
    # a slowly turning envelope: the core's rate stays, the rigid-body rate drops
    r = np.linalg.norm(x, axis=1)
    outer = r > np.median(r)
    x2 = np.where(outer[:, None], x * 1.8, x)
    v2 = np.where(outer[:, None], 0.2 * np.cross(omega, x2), np.cross(omega, x2))
    res2 = largest_remnant(x2, v2, m)
    assert res2.mass == pytest.approx(1.0)
    assert np.linalg.norm(res2.omega) == pytest.approx(np.linalg.norm(omega), rel=0.05)
    assert np.linalg.norm(res2.omega_rigid) < 0.6 * np.linalg.norm(omega)


def test_remnant_argument_errors():
    from sphkit.errors import ParameterError

    x, m = place_particles(50)
    v = np.zeros_like(x)
    with pytest.raises(ParameterError, match="rho"):
        largest_remnant(x, v, m, seed="density")
    with pytest.raises(ParameterError, match="link needs"):
        largest_remnant(x, v, m, link=2.0)
    with pytest.raises(ParameterError, match="internal energies"):
        largest_remnant(x, v, m, include_thermal=True)
    with pytest.raises(ParameterError, match="expected"):
        largest_remnant(x[:, :2], v, m)
    # hot gas: adding u unbinds particles that are bound by gravity alone
    hot = largest_remnant(x, v, m, u=np.full(50, 5.0), include_thermal=True)
    assert hot.mass < largest_remnant(x, v, m).mass


def test_potential_from_methods_agree():
    """The compiled direct sum gives the numpy reference's potential (sources a
    subset, the rest weightless); the tree gives it to its potential error."""
    from sphkit.analysis.remnant import potential_from

    rng = np.random.default_rng(2718)
    print("seed 2718")
    n = 3000
    x = rng.normal(size=(n, 3))
    m = rng.uniform(0.5, 1.5, n) / n
    h = rng.uniform(0.05, 0.3, n)
    src = rng.random(n) < 0.4
    ref = potential_from(x, m, h, src, G=2.0, method="numpy")
    direct = potential_from(x, m, h, src, G=2.0, method="direct")
    tree = potential_from(x, m, h, src, G=2.0, method="tree")
    auto = potential_from(x, m, h, np.flatnonzero(src), G=2.0)
    err_d = np.max(np.abs(direct - ref) / np.abs(ref))
    err_t = np.max(np.abs(tree - ref) / np.abs(ref))
    print(f"direct {err_d:.1e}, tree {err_t:.1e} (relative, worst particle)")
    assert err_d < 1e-12
    assert 0 < err_t < 1e-3
    np.testing.assert_array_equal(auto, direct)   # n < TREE_ABOVE: the direct sum
    with pytest.raises(ParameterError, match="method"):
        potential_from(x, m, h, src, method="fmm")
