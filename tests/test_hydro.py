"""SPH sums: conservation of the pairwise forces, lattice density, pair
search against brute force, and the h-density solve.

Every random set uses a fixed seed (``SEED``) that the test prints and puts
in its assertion messages.
"""
from __future__ import annotations

import itertools

import numpy as np
import pytest

from sphkit.eos import IdealGas
from sphkit.hydro import density_sum, hydro_forces
from sphkit.kernels import KERNELS, CubicSpline, get_kernel
from sphkit.errors import ParameterError
from sphkit.pairs import Box, PairCache, Pairs, find_pairs
from sphkit.smoothing import AdaptiveH, ConstantH
from sphkit.viscosity import MonaghanViscosity

SEED = 20261213


def _rng(offset=0):
    print(f"seed = {SEED + offset}")
    return np.random.default_rng(SEED + offset)


def _random_gas(dim, n_side, rng, h_spread=1.5):
    """A jittered lattice (up to 0.4 dx per axis) with random v, m, u and h."""
    dx = 1.0 / n_side
    g = (np.arange(n_side) + 0.5) * dx
    x = np.array(list(itertools.product(*[g] * dim)), dtype=float)
    n = len(x)
    x += rng.uniform(-0.4, 0.4, x.shape) * dx
    v = rng.normal(size=(n, dim))
    m = rng.uniform(0.5, 1.5, n) / n
    u = rng.uniform(0.5, 2.0, n)
    h = 1.3 * dx * rng.uniform(1.0, h_spread, n)
    return x, v, m, u, h


def _forces(kernel, x, v, m, u, h, gradh):
    eos = IdealGas(gamma=5.0 / 3.0)
    if gradh:
        dens = AdaptiveH(eta=1.2, tol=1e-10).density(kernel, x, m, h)
        assert dens.failed.size == 0, dens.failed
        rho, h, omega, pairs = dens.rho, dens.h, dens.omega, dens.pairs
    else:
        pairs = find_pairs(x, h, kernel.support)
        rho = density_sum(kernel, pairs, m, h)
        omega = None
    p, c = eos.pressure(rho, u), eos.sound_speed(rho, u)
    f = hydro_forces(kernel, pairs, v, m, rho, p, c, h, MonaghanViscosity(alpha=1.0, beta=2.0),
                     omega)
    return f, pairs


@pytest.mark.parametrize("gradh", [False, True], ids=["constant-h", "grad-h"])
@pytest.mark.parametrize("dim, n_side", [(1, 150), (2, 18), (3, 8)])
def test_pairwise_forces_conserve_momentum_and_energy(dim, n_side, gradh):
    rng = _rng(dim)
    x, v, m, u, h = _random_gas(dim, n_side, rng)
    n = len(x)
    f, pairs = _forces(CubicSpline(dim=dim), x, v, m, u, h, gradh)
    assert len(pairs) > 2 * n, len(pairs)
    assert np.all(np.isfinite(f.a)) and np.all(np.isfinite(f.dudt))
    # some pairs approach, so the viscous term takes part
    assert np.any(np.einsum("pk,pk->p", v[pairs.i] - v[pairs.j], pairs.dx) < 0)

    mom = np.abs((m[:, None] * f.a).sum(axis=0)).max()
    scale = float(np.sum(m * np.linalg.norm(f.a, axis=1)))
    assert mom <= 1e-13 * scale, f"seed {SEED + dim}: |sum m a| = {mom:.3e}, scale {scale:.3e}"

    # dE/dt = sum m v.a + sum m du/dt = 0 exactly (pairwise)
    kin = m * np.einsum("ik,ik->i", v, f.a)
    th = m * f.dudt
    total = kin.sum() + th.sum()
    mag = np.abs(kin).sum() + np.abs(th).sum()
    assert abs(total) <= 1e-12 * mag, (
        f"seed {SEED + dim}: dE/dt = {total:.3e} against sum of |terms| {mag:.3e}")


def test_momentum_check_can_fail():
    """A single unpaired contribution breaks the balance by far more than 1e-13."""
    rng = _rng(3)
    x, v, m, u, h = _random_gas(3, 6, rng)
    f, pairs = _forces(CubicSpline(dim=3), x, v, m, u, h, False)
    a = f.a.copy()
    a[0] *= 1.0 + 1e-6
    mom = np.abs((m[:, None] * a).sum(axis=0)).max()
    assert mom > 1e-13 * float(np.sum(m * np.linalg.norm(a, axis=1)))


def _lattice(dim, n, dx, lo):
    g = lo + (np.arange(n) + 0.5) * dx
    return np.array(list(itertools.product(*[g] * dim)), dtype=float)


@pytest.mark.parametrize("dim", [1, 2, 3])
@pytest.mark.parametrize("name", sorted(KERNELS))
def test_density_of_a_periodic_lattice(name, dim):
    """rho = rho0 on a uniform periodic lattice, support radius 5.5 dx for every kernel."""
    kernel = get_kernel(name, dim)
    rho0, dx, lo = 2.5, 0.1, -0.3
    reach = 5.5 * dx
    n = int(np.ceil(2 * reach / dx)) + 1            # box wider than two support radii
    x = _lattice(dim, n, dx, lo)
    m = np.full(len(x), rho0 * dx**dim)
    h = np.full(len(x), reach / kernel.support)
    box = Box([lo] * dim, [lo + n * dx] * dim)
    rho = ConstantH().density(kernel, x, m, h, box).rho
    err = float(np.max(np.abs(rho / rho0 - 1.0)))
    assert err <= 1e-3, f"{name} {dim}D: max |rho/rho0 - 1| = {err:.2e} on the lattice"
    # translation invariance: every particle sees the same neighbourhood
    assert np.ptp(rho) <= 1e-12 * rho0, f"{name} {dim}D: rho varies by {np.ptp(rho):.2e}"


# -- pair search against brute force ----------------------------------------
def _brute_pairs(x, h, support, box, symmetric):
    n = len(x)
    i, j = np.triu_indices(n, k=1)
    dx = x[i] - x[j]
    if box is not None:
        L = box.length
        for k, per in enumerate(box.periodic):
            if per:
                dx[:, k] -= L[k] * np.round(dx[:, k] / L[k])
    r = np.linalg.norm(dx, axis=1)
    reach = support * (0.5 * (h[i] + h[j]) if symmetric == "mean" else np.maximum(h[i], h[j]))
    keep = r < reach
    return Pairs(i[keep], j[keep], dx[keep], r[keep])


def _assert_same_pairs(pairs, brute, label):
    n = 1 + max(int(pairs.j.max(initial=0)), int(brute.j.max(initial=0)))
    assert np.all(pairs.i < pairs.j), f"{label}: pairs not ordered i < j"
    key, kb = pairs.i * n + pairs.j, brute.i * n + brute.j
    assert np.unique(key).size == key.size, f"{label}: a pair is listed twice"
    missing, extra = np.setdiff1d(kb, key), np.setdiff1d(key, kb)
    assert missing.size == 0 and extra.size == 0, (
        f"{label}: {key.size} pairs found, {kb.size} by brute force; missing "
        f"{[(int(k // n), int(k % n)) for k in missing[:5]]}, extra "
        f"{[(int(k // n), int(k % n)) for k in extra[:5]]}")
    a, b = np.argsort(key), np.argsort(kb)
    np.testing.assert_allclose(pairs.dx[a], brute.dx[b], rtol=0, atol=1e-12, err_msg=label)
    np.testing.assert_allclose(pairs.r[a], brute.r[b], rtol=0, atol=1e-12, err_msg=label)


@pytest.mark.parametrize("symmetric", ["mean", "max"])
@pytest.mark.parametrize("case", [
    "1d-sweep", "1d-sweep-wide-h", "1d-sweep-uniform-h", "1d-lattice-uniform-h",
    "1d-lattice-ulp-h", "1d-lattice-offset", "1d-periodic",
    "2d-tree", "3d-tree", "3d-wide-h", "2d-periodic", "3d-periodic", "3d-periodic-one-axis",
])
def test_find_pairs_matches_brute_force(case, symmetric):
    rng = _rng(len(case))
    dim = int(case[0])
    n = {1: 300, 2: 400, 3: 500}[dim]
    spread = 4.0 if "wide" in case else 1.4     # hmax/hmin beyond 1.5: the per-particle path
    x = rng.uniform(-1.0, 2.0, (n, dim))
    h = 0.6 * (3.0**dim / n)**(1.0 / dim) * rng.uniform(1.0, spread, n)
    if "uniform" in case:          # one reach: the sweep's right-looking pass alone
        h = np.full(n, h[0])
    if "lattice" in case:
        # x_k = fl(x_{k-3} + 2h): the sum x + reach lands on a particle, whose
        # distance fl(x_k - x_{k-3}) still rounds below the reach about half the time;
        # far from the origin (x ~ 100, reach 2e-3) that rounding is relative to x;
        # with h one ulp apart the sweep takes both passes
        h0 = 1e-3 if "offset" in case else 0.015
        h = np.full(n, h0)
        x = np.empty(n)
        x[:3] = (100.0 if "offset" in case else -1.0) + rng.uniform(0.0, 2.0 * h0, 3)
        for k in range(3, n):
            x[k] = x[k - 3] + 2.0 * h0
        if "ulp" in case:
            h[::2] = np.nextafter(h0, 1.0)
        x = x[rng.permutation(n), None]
    box = None
    if "periodic" in case:
        per = [True] * dim if "one-axis" not in case else [True] + [False] * (dim - 1)
        box = Box([-1.0] * dim, [2.0] * dim, periodic=per)
    support = 2.0
    pairs = find_pairs(x, h, support, box, symmetric=symmetric)
    brute = _brute_pairs(x, h, support, box, symmetric)
    assert len(brute) > n, f"{case}: only {len(brute)} pairs; the test set is too sparse"
    if box is not None:
        # some pairs must cross the boundary, or minimum image is not tested
        wrapped = np.abs(brute.dx[:, 0]) < np.abs(x[brute.i, 0] - x[brute.j, 0]) - 1e-9
        assert wrapped.sum() >= 3, f"{case}: {wrapped.sum()} pairs across the boundary"
    _assert_same_pairs(pairs, brute, f"seed {SEED + len(case)}, {case}, {symmetric}")


def test_find_pairs_degenerate_inputs():
    x = np.zeros((1, 3))
    p = find_pairs(x, np.ones(1), 2.0)
    assert len(p) == 0 and p.dx.shape == (0, 3)
    with pytest.raises(Exception, match="symmetric = 'min'; expected 'mean' or 'max'"):
        find_pairs(np.zeros((3, 2)), np.ones(3), 2.0, symmetric="min")



def _same_bits(p, q, label):
    for f in ("i", "j", "dx", "r"):
        assert np.array_equal(getattr(p, f), getattr(q, f)), f"{label}: {f} differs"


@pytest.mark.parametrize("skin", [0.0, 0.05, 0.3, 2.0])
def test_pair_cache_gives_a_new_searchs_pairs_to_the_bit(skin):
    """A PairCache (1D, open, one h) reuses its sweep only where a new search
    lists the same pairs in the same order: over random moves -- small ones
    that keep the sorted order, ones that bring new partners within reach,
    and swaps of neighbours that change the order -- every call equals a
    search without the cache in every bit, and equals brute force; the cache
    both reused and searched again."""
    rng = _rng(40)
    n, hh = 300, 0.01
    x = np.sort(rng.uniform(0.0, 3.0, n))[:, None]
    h = np.full(n, hh)
    cache = PairCache(skin=skin)
    for step in range(60):
        kind = step % 3
        if kind == 0:      # a small drift, the order kept
            x = x + rng.normal(0.0, 1e-4, x.shape)
        elif kind == 1:    # a bigger one: partners come within reach
            x = x + rng.normal(0.0, 2e-3, x.shape)
        else:              # two neighbours in x trade places
            order = np.argsort(x[:, 0])
            a = order[rng.integers(0, n - 1)]
            b = order[np.searchsorted(x[order, 0], x[a, 0]) + 1]
            x = x.copy()
            x[[a, b]] = x[[b, a]]
        got = find_pairs(x, h, 2.0, cache=cache)
        _same_bits(got, find_pairs(x, h, 2.0), f"skin {skin}, step {step}")
        _assert_same_pairs(got, _brute_pairs(x, h, 2.0, None, "mean"), f"skin {skin}, step {step}")
    assert cache.reuses > 0 and cache.searches > 1, (cache.reuses, cache.searches)


def test_pair_cache_searches_again_for_a_new_h_or_set_and_checks_its_skin():
    rng = _rng(41)
    x = np.sort(rng.uniform(0.0, 1.0, 100))[:, None]
    cache = PairCache()
    find_pairs(x, np.full(100, 0.01), 2.0, cache=cache)
    for h_new, x_new in ((np.full(100, 0.012), x), (np.full(80, 0.01), x[:80])):
        before = cache.searches
        got = find_pairs(x_new, h_new, 2.0, cache=cache)
        assert cache.searches == before + 1
        _same_bits(got, find_pairs(x_new, h_new, 2.0), "new h or set")
    for bad in (-0.1, float("nan"), 10.0):
        with pytest.raises(ParameterError, match="PairCache: skin"):
            PairCache(skin=bad)


def test_shock_tube_with_the_pair_cache_is_bit_identical_to_new_searches():
    """The default tube reuses its pair search across evaluations (ConstantH
    keeps a PairCache) and ends in the same state, to the bit, as with a new
    search in every evaluation."""
    from sphkit.scenarios import get_scenario
    sc = get_scenario("shock-tube")
    params = sc.resolve({})
    a = sc.build(params)
    a.run(0.05)
    b = sc.build(params)
    object.__setattr__(b.smoothing, "_pairs", None)      # no cache: search every time
    b.run(0.05)
    assert a.smoothing._pairs.reuses > a.smoothing._pairs.searches > 0
    for f in ("x", "v", "u", "rho"):
        assert np.array_equal(getattr(a.particles, f), getattr(b.particles, f)), f


def test_signal_speed_against_brute_force():
    """vsig_i = max(c_i, max_j vsig_ij) over i's pairs, whether read from the
    forces (computed on first read) or from a simulation's last evaluation."""
    rng = _rng(42)
    x, v, m, u, h = _random_gas(2, 12, rng)
    kernel, visc = CubicSpline(dim=2), MonaghanViscosity()
    pairs = find_pairs(x, h, kernel.support)
    rho = density_sum(kernel, pairs, m, h)
    eos = IdealGas(gamma=5.0 / 3.0)
    p, c = eos.pressure(rho, u), eos.sound_speed(rho, u)
    f = hydro_forces(kernel, pairs, v, m, rho, p, c, h, visc)
    hij = 0.5 * (h[pairs.i] + h[pairs.j])
    vr = np.einsum("pk,pk->p", v[pairs.i] - v[pairs.j], pairs.dx)
    _, vs = visc.pi(vr, pairs.r**2, hij, 0.5 * (rho[pairs.i] + rho[pairs.j]),
                    0.5 * (c[pairs.i] + c[pairs.j]))
    want = c.copy()
    for k in range(len(pairs)):
        want[pairs.i[k]] = max(want[pairs.i[k]], vs[k])
        want[pairs.j[k]] = max(want[pairs.j[k]], vs[k])
    assert (want > c).sum() > 10          # the viscous term raises some
    np.testing.assert_array_equal(f.vsig, want)
    np.testing.assert_array_equal(f.vsig, want)       # a second read: the same array

# -- AdaptiveH ----------------------------------------------------------------
def _gather_density(kernel, x, m, h):
    d = np.linalg.norm(x[:, None, :] - x[None, :, :], axis=-1)
    return (m[None, :] * kernel.w(d, h[:, None])).sum(axis=1)


def test_adaptive_h_solves_the_h_rho_relation_3d():
    rng = _rng(30)
    n, dim, eta, tol = 300, 3, 1.2, 1e-8
    x = rng.random((n, dim))
    m = rng.uniform(0.5, 1.5, n) / n
    kernel = CubicSpline(dim=dim)
    res = AdaptiveH(eta=eta, tol=tol).density(kernel, x, m, np.full(n, 0.1))
    assert res.failed.size == 0, f"seed {SEED + 30}: failed {res.failed}"
    rel = np.abs(eta * (m / res.rho)**(1 / dim) / res.h - 1.0)
    bound = 1.5 * tol * max(1.0, float(res.omega.max()))
    assert rel.max() <= bound, f"seed {SEED + 30}: |h - eta (m/rho)^(1/3)|/h = {rel.max():.2e}"
    # rho is the gather sum at each particle's own h, self term included
    np.testing.assert_allclose(res.rho, _gather_density(kernel, x, m, res.h), rtol=1e-12)
    # Omega = 1 + h/(d rho) sum m dW/dh
    d = np.linalg.norm(x[:, None, :] - x[None, :, :], axis=-1)
    drho = (m[None, :] * kernel.dw_dh(d, res.h[:, None])).sum(axis=1)
    np.testing.assert_allclose(res.omega, 1.0 + res.h / (dim * res.rho) * drho, rtol=1e-10)
    # the returned pairs cover every particle's own support
    brute = _brute_pairs(x, res.h, kernel.support, None, "max")
    _assert_same_pairs(res.pairs, brute, f"seed {SEED + 30}: AdaptiveH pairs")


def test_adaptive_h_across_a_density_jump_1d():
    dim, eta, tol = 1, 1.2, 1e-8
    xl = -(np.arange(200)[::-1] + 0.5) * 0.005      # rho = 1
    xr = (np.arange(60) + 0.5) * 0.02               # rho = 0.25
    x = np.concatenate([xl, xr])[:, None]
    m = np.full(x.shape[0], 0.005)
    kernel = CubicSpline(dim=1)
    res = AdaptiveH(eta=eta, tol=tol).density(kernel, x, m, np.full(x.shape[0], 0.01))
    assert res.failed.size == 0, res.failed
    rel = np.abs(eta * (m / res.rho) / res.h - 1.0)
    assert rel.max() <= 1.5 * tol * max(1.0, float(res.omega.max())), rel.max()
    np.testing.assert_allclose(res.rho, _gather_density(kernel, x, m, res.h), rtol=1e-12)
    # far from the jump and the ends, the lattice densities and h = eta dx
    left, right = slice(50, 150), slice(215, 240)
    # (the cubic spline's lattice sum at h = 1.2 dx is 1.0018 rho: its known bias)
    np.testing.assert_allclose(res.rho[left], 1.0, rtol=3e-3)
    np.testing.assert_allclose(res.rho[right], 0.25, rtol=3e-3)
    np.testing.assert_allclose(res.h[left], eta * 0.005, rtol=3e-3)
    np.testing.assert_allclose(res.h[right], eta * 0.02, rtol=3e-3)
    # h rises monotonically across the jump
    jump = slice(180, 230)
    assert np.all(np.diff(res.h[jump]) > -1e-12), res.h[jump]


def test_adaptive_h_isolated_particle_is_reported_not_nan():
    rng = _rng(40)
    n = 200
    x = np.vstack([rng.random((n, 3)), [[100.0, 100.0, 100.0]]])
    m = np.full(n + 1, 1.0 / n)
    kernel = CubicSpline(dim=3)
    res = AdaptiveH(eta=1.2, tol=1e-8, h_max=0.5).density(kernel, x, m, np.full(n + 1, 0.1))
    assert res.failed.tolist() == [n], f"seed {SEED + 40}: failed = {res.failed.tolist()}"
    for name in ("rho", "h", "omega"):
        arr = getattr(res, name)
        assert np.all(np.isfinite(arr)), f"{name} has non-finite values"
    assert res.h[n] <= 0.5
    # the isolated particle has only its self term
    assert res.rho[n] == pytest.approx(m[n] * float(kernel.w0(res.h[n])), rel=1e-12)
    # forces on the set stay finite too
    eos = IdealGas()
    u = np.ones(n + 1)
    f = hydro_forces(kernel, res.pairs, np.zeros((n + 1, 3)), m, res.rho,
                     eos.pressure(res.rho, u), eos.sound_speed(res.rho, u), res.h, None,
                     res.omega)
    assert np.all(np.isfinite(f.a)) and np.all(np.isfinite(f.dudt))
    np.testing.assert_array_equal(f.a[n], 0.0)


@pytest.mark.parametrize("case", ["underflow", "duplicates-at-reach"])
def test_find_pairs_1d_uniform_reach_edge_sets(case):
    """The 1D sweep with one reach trims the candidates its margin admits, with
    the caller's own distance (r = sqrt(d^2)): where d^2 underflows (r = 0 for a
    pair exactly at the reach, which the caller keeps) and where many
    duplicates sit exactly at the reach (more than its two trimming passes
    remove; the caller's filter takes the rest), the pairs equal brute force."""
    rng = _rng(7 + len(case))
    print(f"seed {SEED + 7 + len(case)}")
    if case == "underflow":
        x = np.array([[0.0], [1e-170]])
        h = np.full(2, 5e-171)                        # reach 2h = |x_1 - x_0|
    else:
        reach = 0.03125
        x = np.r_[rng.uniform(-1.0, 2.0, 200), [0.5], np.full(30, 0.5 + reach)][:, None]
        h = np.full(x.shape[0], reach / 2.0)
        assert (x[-30:, 0] - 0.5 == reach).all()      # exactly at the reach
    pairs = find_pairs(x, h, 2.0)
    brute = _brute_pairs(x, h, 2.0, None, "mean")
    assert len(brute) > 0
    _assert_same_pairs(pairs, brute, case)
