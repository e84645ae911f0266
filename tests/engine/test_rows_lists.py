"""Neighbour lists searched for the active rows only (individual time steps):
a pass over some rows searches again only those of its rows that are no
longer valid, gives the sums of lists searched afresh for every row, and
finds a fast particle that entered a stale row's reach."""
from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("numba")

from sphkit import AdaptiveH, Box, ConstantH, CubicSpline, MonaghanViscosity  # noqa: E402
from sphkit.engine import CompiledEngine  # noqa: E402
from sphkit._permute import gather  # noqa: E402


def lattice(n1, dim, seed):
    rng = np.random.default_rng(seed)
    print(f"lattice(n1={n1}, dim={dim}, seed={seed})")
    g = (np.arange(n1) + 0.5) / n1
    x = np.stack(np.meshgrid(*[g] * dim, indexing="ij"), -1).reshape(-1, dim)
    x = x + 0.1 / n1 * rng.standard_normal(x.shape)
    n = x.shape[0]
    m = np.full(n, 1.0 / n)
    h = 1.3 / n1 * (1 + 0.1 * rng.random(n))
    v = rng.standard_normal((n, dim))
    p = 1.0 + 0.1 * rng.random(n)
    c = np.sqrt(1.4 * p)
    return x, m, h, v, p, c


def engine(dim, adaptive, periodic):
    box = Box([0.0] * dim, [1.0] * dim) if periodic else None
    return CompiledEngine(CubicSpline(dim), MonaghanViscosity(),
                          AdaptiveH(tol=1e-10) if adaptive else ConstantH(), box=box)


def fresh_like(eng, x, h):
    """A copy of ``eng`` with every row searched afresh at ``x`` in the same order."""
    import copy
    e2 = copy.copy(eng)         # (what a pass changes in place, copied)
    e2._prev, e2._Crow = dict(eng._prev), eng._Crow.copy()
    e2.timings, e2.calls = dict(eng.timings), dict(eng.calls)
    xs = gather(e2._wrap(np.asarray(x, dtype=float)), e2.order, e2._inv)
    hs = np.ascontiguousarray(np.asarray(h, dtype=float)[e2.order])
    if e2.adaptive:
        hs = np.clip(hs, e2.smoothing.h_min, e2.smoothing.h_max)
    e2._build(xs, e2._radii(hs), hs, same_order=True)
    return e2


def rows_pass(eng, x, m, h, v, p, c, rows, rho):
    d = eng.density(x, m, h, rows=rows, rho=rho)
    a, du, vsig, _ = eng.forces(v, p, c, rows=rows)
    return d, a, du


@pytest.mark.parametrize("dim,adaptive,periodic", [(3, True, True), (3, False, False),
                                                   (2, True, False)])
def test_rows_only_search_gives_the_sums_of_a_full_search(dim, adaptive, periodic):
    n1 = 14 if dim == 3 else 30
    x, m, h, v, p, c = lattice(n1, dim, seed=11)
    n = x.shape[0]
    eng = engine(dim, adaptive, periodic)
    d0 = eng.density(x, m, h)
    eng.forces(v, p, c)
    builds = eng.rebuilds
    rng = np.random.default_rng(12)
    rows = np.flatnonzero(rng.random(n) < 0.1)
    # a drift beyond the skin: the rows read must be searched again
    x1 = x + 0.05 / n1 * v
    if periodic:
        x1 %= 1.0
    ref = fresh_like(eng, x1, d0.h)
    d, a, du = rows_pass(eng, x1, m, d0.h, v, p, c, rows, d0.rho)
    assert eng.rebuilds == builds, "a full search where the rows' own were enough"
    print("rows", rows.size, "searched", eng.row_searches, "of", n)
    assert 0 < eng.row_searches <= 3 * rows.size
    d2, a2, du2 = rows_pass(ref, x1, m, d0.h, v, p, c, rows, d0.rho)
    assert np.array_equal(d.rho[rows], d2.rho[rows])
    assert np.array_equal(d.h[rows], d2.h[rows])
    assert np.array_equal(a[rows], a2[rows])
    assert np.array_equal(du[rows], du2[rows])
    # the same positions again: nothing is searched
    searched = eng.row_searches
    eng.density(x1, m, d.h, rows=rows, rho=d.rho)
    assert eng.row_searches == searched and eng.rebuilds == builds


@pytest.mark.parametrize("adaptive", [True, False])
def test_a_fast_particle_entering_a_stale_row_is_found(adaptive):
    x, m, h, v, p, c = lattice(12, 3, seed=21)
    n = x.shape[0]
    eng = engine(3, adaptive, False)
    d0 = eng.density(x, m, h)
    eng.forces(v, p, c)
    rng = np.random.default_rng(22)
    q = int(np.argmin(np.linalg.norm(x - 0.5, axis=1)))
    far = int(np.argmax(np.linalg.norm(x - x[q], axis=1)))
    # a few sub-steps of small drifts over other rows: q's row goes stale
    xk = x.copy()
    for _ in range(3):
        xk = xk + 2e-4 * v
        act = np.flatnonzero(rng.random(n) < 0.2)
        act = act[act != q]
        eng.density(xk, m, d0.h, rows=act, rho=d0.rho)
    # then one particle jumps from the far corner next to q
    xk = xk.copy()
    xk[far] = xk[q] + 0.4 * d0.h[q]
    rows = np.array([q])
    ref = fresh_like(eng, xk, d0.h)
    d, a, du = rows_pass(eng, xk, m, d0.h, v, p, c, rows, d0.rho)
    d2, a2, du2 = rows_pass(ref, xk, m, d0.h, v, p, c, rows, d0.rho)
    assert np.array_equal(d.rho[q], d2.rho[q]) and np.array_equal(a[q], a2[q])
    # and the newcomer is in q's list (its density counts it)
    s = int(eng._inv[q])
    assert int(eng._inv[far]) in eng.lists.nbr[eng.lists.offsets[s]:eng.lists.offsets[s + 1]]
    assert d.rho[q] > d0.rho[q] * 1.05


@pytest.mark.parametrize("dim", [2, 3])
def test_rows_search_with_a_guess_gives_the_full_search_rows(dim):
    """The one-pass rows search into the room of a guess, where some rows do
    not fit (searched again alone) and where all do, or none."""
    from sphkit.engine import neighbours as nb
    rng = np.random.default_rng(5)
    print("seed 5, 3000 random particles, periodic unit box, dim", dim)
    x = rng.random((3000, dim))
    xs = np.ascontiguousarray(x[nb.morton_order(x)])
    R = 0.05 * (1 + rng.random(3000))
    per, L = np.ones(dim, dtype=np.bool_), np.ones(dim)
    full = nb.build_lists(xs, R, per, L)
    rows = np.sort(rng.choice(3000, 400, replace=False))
    others = np.setdiff1d(np.arange(3000), rows)
    for guess in (None, np.full(3000, 3), np.diff(full.offsets) + 1,
                  np.where(rng.random(3000) < 0.1, 2, 200)):
        sub = nb.build_lists(xs, R, per, L, guess=guess, rows=rows)
        for i in rows:
            assert np.array_equal(full.nbr[full.offsets[i]:full.offsets[i + 1]],
                                  sub.nbr[sub.offsets[i]:sub.offsets[i + 1]])
        assert not np.diff(sub.offsets)[others].any()


def assert_lists_hold_every_pair(eng, rows):
    """Each row of ``rows`` (original indices) in the engine's lists holds every
    partner within support x max(h_i, h_j) at the last pass (brute force,
    minimum image)."""
    xs, hs = eng._s["xs"], eng._s["hs"]
    sup = float(eng.kernel.support)
    L = eng.lists
    for i in rows:
        s_ = int(eng._inv[i])
        d = xs - xs[s_]
        d -= np.round(d)
        r = np.sqrt((d * d).sum(axis=1))
        need = np.flatnonzero(r < sup * np.maximum(hs, hs[s_]))
        need = need[need != s_]
        got = L.nbr[L.offsets[s_]:L.offsets[s_ + 1]]
        assert np.all(np.isin(need, got)), (i, np.setdiff1d(need, got))


def test_passes_over_changing_rows_hold_every_pair():
    """Sub-steps of individual time steps: passes over changing sets of rows
    (some rows read at every pass, some every other, some at random) while
    every particle drifts. The engine holds only the rows of the last pass
    (a row searched but then dropped is searched again when next read, its
    full-search row being older): every row read holds every pair within
    reach (brute force), its sums are those of lists searched afresh (to
    round-off: a row kept sums its pairs from a longer list), and a pass
    over all particles after them holds every pair of every row."""
    x, m, h, v, p, c = lattice(12, 3, seed=31)
    n = x.shape[0]
    eng = engine(3, True, True)
    d0 = eng.density(x, m, h)
    eng.forces(v, p, c)
    rng = np.random.default_rng(32)
    print("seed 32")
    fast = rng.random(n) < 0.05
    every2 = rng.random(n) < 0.08
    xk = x.copy()
    kept = False
    for k in range(16):
        xk = (xk + 0.0015 / 12 * v * np.where(fast, 4.0, 1.0)[:, None]) % 1.0
        act = fast | (every2 & (k % 2 == 0)) | (rng.random(n) < 0.02)
        rows = np.flatnonzero(act)
        before = eng.row_searches, eng.rebuilds
        ref = fresh_like(eng, xk, d0.h)
        d, a, du = rows_pass(eng, xk, m, d0.h, v, p, c, rows, d0.rho)
        assert_lists_hold_every_pair(eng, rows)
        d2, a2, du2 = rows_pass(ref, xk, m, d0.h, v, p, c, rows, d0.rho)
        np.testing.assert_allclose(d.rho[rows], d2.rho[rows], rtol=1e-13)
        np.testing.assert_allclose(a[rows], a2[rows], rtol=1e-10, atol=1e-10 * np.abs(a2).max())
        searched = eng.row_searches - before[0]
        kept = kept or 0 < searched < rows.size
        print(f"pass {k}: {rows.size} rows, {searched} searched, "
              f"{eng.rebuilds - before[1]} full searches, "
              f"{n if eng._q is None else int(eng._q.sum())} rows held")
    # some passes kept rows from earlier searches, and none needed a full search
    assert kept and eng.rebuilds == 1
    # the pair list of every row is refused while only some rows are held
    with pytest.raises(RuntimeError, match="some rows only"):
        eng.pairs()
    eng.density(xk, m, d0.h)
    eng.forces(v, p, c)
    assert eng._q is None
    assert_lists_hold_every_pair(eng, np.arange(n))


def test_rows_search_inside_and_at_the_faces_of_a_periodic_box():
    """Groups of rows whose box lies the largest radius inside the periodic
    box's faces skip the image tests; those at the faces test every image.
    Both give the rows of the full search, entry for entry, and both kinds
    of group occur here."""
    from sphkit.engine import neighbours as nb
    seed = 11
    rng = np.random.default_rng(seed)
    n = 20000
    print(f"seed {seed}, {n} random particles, periodic box [-0.5, 0.5)^3")
    x = rng.random((n, 3)) - 0.5
    xs = np.ascontiguousarray(x[nb.morton_order(x)])
    R = 0.03 * (1 + rng.random(n))
    R[::997] = 0.1                       # a few large radii set the reach
    per, L = np.ones(3, dtype=np.bool_), np.ones(3)
    full = nb.build_lists(xs, R, per, L)
    rows = np.sort(rng.choice(n, 4000, replace=False))
    sub = nb.build_lists(xs, R, per, L, rows=rows)
    for i in rows:
        assert np.array_equal(full.nbr[full.offsets[i]:full.offsets[i + 1]],
                              sub.nbr[sub.offsets[i]:sub.offsets[i + 1]]), i
    # the two kinds of group (3 levels above the leaves) among the rows'
    k = nb._compiled()
    nleaf = (n + 15) // 16
    nl2 = 1 << int(np.ceil(np.log2(nleaf)))
    lo, hi, rmax = k.boxes(xs, R, 16, nleaf, nl2)
    groups = np.unique((nl2 + rows // 16) >> nb._row_group_levels(nl2))
    inner = np.all((lo[1] + L - hi[groups] >= rmax[1]) & (lo[groups] - hi[1] + L >= rmax[1]),
                   axis=1)
    assert inner.any() and not inner.all()
