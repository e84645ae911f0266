"""The compiled engine's per-step helpers are the numpy expressions they replace,
to the bit: the periodic wrap, the largest displacement, the individual time
steps' drift and density prediction, and the partners whose table rows a pass
over some rows reads."""
import math

import numpy as np
import pytest

pytest.importorskip("numba")

from sphkit import Box  # noqa: E402
from sphkit import bins  # noqa: E402
from sphkit.engine import neighbours as nb  # noqa: E402

SEED = 41


def bits(a):
    return np.ascontiguousarray(a).view(np.uint64)


@pytest.mark.parametrize("periodic", [(True, True, True), (True, False, True), (False, True)])
def test_wrap_is_box_wrap_to_the_bit(periodic):
    print(f"seed = {SEED}")
    rng = np.random.default_rng(SEED)
    d = len(periodic)
    box = Box(lo=[-0.5, 0.1, -0.3][:d], hi=[0.5, 2.0, 0.4][:d], periodic=periodic)
    lo, L = np.array(box.lo), box.length
    inside = lo + L * rng.random((5000, d))
    outside = lo + L * rng.uniform(-1.5, 2.5, (5000, d))      # the mod path
    edge = np.tile(lo, (4, 1))
    edge[1] += L * (1 - 1e-16)
    edge[2] -= 1e-300
    for x in (inside, outside, edge, inside[:0]):
        got, want = nb.wrap(box, x), box.wrap(x)
        assert got.shape == want.shape and np.array_equal(bits(got), bits(want))
    nan = inside.copy()
    nan[7, 0] = np.nan
    assert np.isnan(nb.wrap(box, nan)[7, 0])                   # as Box.wrap: no raise here


def test_max_displacement_is_the_minimum_image_formula():
    rng = np.random.default_rng(SEED)
    per, L = np.array([True, True, False]), np.array([1.0, 2.0, 1.0])
    x0 = rng.random((3000, 3)) * L
    # displacements across the quarter and the half box (the skipped image is 0 there)
    dx = rng.uniform(-0.7, 0.7, (3000, 3)) * L
    dx[:10, 0] = [0.25, -0.25, 0.2499999999999999, 0.5, -0.5, 0.75, 1e-17, -0.0, 0.0, 0.26]
    x = x0 + dx
    want = 0.0
    for i in range(x.shape[0]):
        s = 0.0
        for k in range(3):
            t = x[i, k] - x0[i, k]
            if per[k]:
                t -= L[k] * math.floor(t / L[k] + 0.5)
            s += t * t
        want = max(want, s)
    assert nb.max_displacement(x, x0, per, L) == math.sqrt(want)


class _Sim:
    """What the helpers read of a simulation: whether it runs compiled."""

    def __init__(self, compiled):
        self._engine = object() if compiled else None


@pytest.mark.parametrize("nw", [0, 2])
def test_bins_drift_compiled_is_numpy_to_the_bit(nw):
    rng = np.random.default_rng(SEED + nw)
    n, d = 4000, 3
    x, vh, a = rng.normal(size=(n, d)), rng.normal(size=(n, d)), rng.normal(size=(n, d))
    uh, du = rng.random(n), rng.normal(size=n)
    wh, dw = rng.normal(size=(n, nw)), rng.normal(size=(n, nw))
    ti_beg = rng.integers(0, 1 << 20, n)
    ti_end = ti_beg + (1 << rng.integers(0, 12, n))
    ti, step, scale = int(ti_end.max()), 3.7e-4, 1.0 / (1 << 40)
    ref = bins._drift(_Sim(False), x, vh, uh, wh, a, du, dw, ti_beg, ti_end, ti, step, scale)
    got = bins._drift(_Sim(True), x, vh, uh, wh, a, du, dw, ti_beg, ti_end, ti, step, scale)
    for g, r in zip(got, ref):
        assert g.shape == r.shape and np.array_equal(bits(g), bits(r))


@pytest.mark.parametrize("dim", [1, 2, 3])
@pytest.mark.parametrize("adaptive", [True, False])
def test_bins_prediction_compiled_is_numpy_to_the_bit(dim, adaptive):
    rng = np.random.default_rng(SEED + dim)
    n = 5000
    rho, h = rng.random(n) + 0.1, rng.random(n) * 0.1 + 0.01
    rate = np.where(rng.random(n) < 0.5, 0.0, rng.normal(size=n) * 40)   # some clipped
    ti_ev = rng.integers(0, 1 << 30, n)
    ti, scale = 1 << 30, 1e-9
    ref = bins._predicted(_Sim(False), rho, h, rate, ti_ev, ti, scale, adaptive, dim)
    got = bins._predicted(_Sim(True), rho, h, rate, ti_ev, ti, scale, adaptive, dim)
    for g, r in zip(got, ref):
        assert np.array_equal(bits(g), bits(r))
    assert (got[1] is h) == (not adaptive)
    assert np.any(got[0] == 2.0 * rho) and np.any(got[0] == 0.5 * rho)   # the clip reached


def test_partners_are_the_rows_and_their_lists():
    rng = np.random.default_rng(SEED)
    x = rng.random((2000, 3))
    xs = np.ascontiguousarray(x[nb.morton_order(x)])
    R = 0.06 * (1 + rng.random(2000))
    lists = nb.build_lists(xs, R, np.ones(3, dtype=np.bool_), np.ones(3))
    rs = np.sort(rng.choice(2000, 150, replace=False))
    want = set(rs.tolist())
    for i in rs:
        want |= set(lists.nbr[lists.offsets[i]:lists.offsets[i + 1]].tolist())
    got = nb.partners(lists, rs)
    assert np.array_equal(got, np.array(sorted(want)))
    assert 150 < got.size < 2000


# --------------------------------------------------------------- threaded passes
def _both_thread_counts(f):
    """``f()`` on one thread and on two: the results of each."""
    from sphkit import set_threads
    from sphkit._threads import max_threads

    if max_threads() < 2:
        pytest.skip("one core: nothing to compare")
    out = []
    try:
        for nt in (1, 2):
            set_threads(nt)
            out.append(f())
    finally:
        set_threads(None)
    return out


def test_passes_over_particles_are_threaded_only_above_the_threshold():
    from sphkit import _threads

    assert _threads.threads_for(_threads.PARTICLES_SERIAL_BELOW - 1) == 1
    assert _threads.threads_for(_threads.PARTICLES_SERIAL_BELOW) == _threads.threads()


def test_threaded_passes_are_the_serial_ones_to_the_bit():
    """Above the threshold the wrap, the reorderings, the drift, the density
    prediction and the partners' marks run on every thread: the same arrays
    as on one (each particle's values computed alone)."""
    from sphkit._permute import gather, inverse, scatter

    print(f"seed = {SEED}")
    rng = np.random.default_rng(SEED)
    n = 30_000
    box = Box(lo=[0.0, 0.0, 0.0], hi=[1.0, 1.0, 1.0], periodic=(True, True, True))
    x = rng.random((n, 3))
    out_of_box = x.copy()
    out_of_box[n - 3, 1] = 1.5                       # the last chunk's: the numpy path
    order = rng.permutation(n)
    inv = inverse(order)
    vh, a = rng.normal(size=(n, 3)), rng.normal(size=(n, 3))
    uh, du = rng.random(n), rng.normal(size=n)
    wh, dw = rng.normal(size=(n, 1)), rng.normal(size=(n, 1))
    ti_beg = rng.integers(0, 1 << 20, n)
    ti_end = ti_beg + (1 << rng.integers(0, 12, n))
    rho, h = rng.random(n) + 0.1, rng.random(n) * 0.1 + 0.01
    rate = np.where(rng.random(n) < 0.5, 0.0, rng.normal(size=n) * 40)
    ti_ev = rng.integers(0, 1 << 30, n)
    xs = np.ascontiguousarray(x[nb.morton_order(x)])
    lists = nb.build_lists(xs, np.full(n, 0.04), np.ones(3, dtype=np.bool_), np.ones(3))
    rs = np.sort(rng.choice(n, 5000, replace=False))

    def everything():
        return [nb.wrap(box, x), nb.wrap(box, out_of_box), gather(x, order, inv),
                scatter(x, order),
                *bins._drift(_Sim(True), x, vh, uh, wh, a, du, dw, ti_beg, ti_end,
                             int(ti_end.max()), 3.7e-4, 1.0 / (1 << 40)),
                *bins._predicted(_Sim(True), rho, h, rate, ti_ev, 1 << 30, 1e-9, True, 3),
                nb.partners(lists, rs)]

    one, two = _both_thread_counts(everything)
    for k, (p, q) in enumerate(zip(one, two)):
        assert p.shape == q.shape and np.array_equal(p.view(np.uint8), q.view(np.uint8)), k
    # and each is what numpy gives (no chunk left unwritten on both sides alike)
    assert np.array_equal(bits(one[0]), bits(box.wrap(x)))
    assert np.array_equal(bits(one[1]), bits(box.wrap(out_of_box)))
    assert np.array_equal(one[2], x[order]) and np.array_equal(one[3][order], x)
    ref = bins._drift(_Sim(False), x, vh, uh, wh, a, du, dw, ti_beg, ti_end, int(ti_end.max()),
                      3.7e-4, 1.0 / (1 << 40))
    ref += bins._predicted(_Sim(False), rho, h, rate, ti_ev, 1 << 30, 1e-9, True, 3)
    for k, r in enumerate(ref):
        assert np.array_equal(bits(one[4 + k]), bits(r)), k
    want = set(rs.tolist())
    for i in rs:
        want |= set(lists.nbr[lists.offsets[i]:lists.offsets[i + 1]].tolist())
    assert np.array_equal(one[-1], np.array(sorted(want)))


# ------------------------------------------------------ the individual steps' dt
def _dt_state(rng, n, dim):
    import types

    st = types.SimpleNamespace(h=rng.uniform(0.01, 1, n), vsig=rng.uniform(0, 3, n),
                               a=rng.normal(size=(n, dim)) * 10.0 ** rng.uniform(-3, 3, (n, 1)),
                               u=rng.uniform(0, 2, n), dudt=rng.normal(size=n))
    st.vsig[::97] = 0.0           # unconstrained by one constraint or another: inf
    st.a[::89] = 0.0
    st.dudt[::83] = 0.0
    st.vsig[5] = 0.0              # by none: dt_max, constraint -1
    st.a[5] = 0.0
    st.dudt[5] = 1.0
    # a tie: CFL(0.2) gives 0.2 * 0.3 / 1, the energy criterion 0.3 * 0.2 / 1
    st.h[6], st.vsig[6], st.a[6], st.u[6], st.dudt[6] = 0.3, 1.0, 0.0, 0.2, -1.0
    return st


def _numpy_dt(pol, st, mov):
    """The constraints' own numpy expressions, the force criterion's |a| by
    np.einsum as it was, and the policy's minimum, written out here."""
    from sphkit import timestep as ts

    n = st.h.size
    dt, which = np.full(n, float(pol.dt_max)), np.full(n, -1)
    for k, c in enumerate(pol.constraints):
        with np.errstate(divide="ignore", invalid="ignore"):
            if isinstance(c, ts.ForceCriterion):
                d = c.C * np.sqrt(st.h / np.sqrt(np.einsum("ij,ij->i", st.a, st.a)))
            else:
                d = c.per_particle(st)
        if mov is not None:
            d = np.where(mov, d, np.inf)
        less = d < dt
        dt[less], which[less] = d[less], k
    return dt, which


@pytest.mark.parametrize("dim", [1, 2, 3])
def test_per_particle_dt_in_one_pass_is_numpys_to_the_bit(dim, monkeypatch):
    """The compiled pass of the built-in constraints gives what their numpy
    expressions give, for every set of them, with dt_max and frozen particles."""
    from sphkit import timestep as ts

    print(f"seed = {SEED}")
    rng = np.random.default_rng(SEED + dim)
    n = 4000
    st = _dt_state(rng, n, dim)
    movable = rng.random(n) > 0.1
    sets = ([ts.CFL(), ts.ForceCriterion()],
            [ts.CFL(0.2), ts.ForceCriterion(0.1), ts.EnergyCriterion()],
            [ts.EnergyCriterion(), ts.CFL()])
    for cons in sets:
        for dt_max in (np.inf, 0.05):
            pol = ts.TimestepPolicy(constraints=cons, dt_max=dt_max)
            for mov in (None, movable):
                got = ts._fused_per_particle(pol, st, mov)
                assert got is not None
                with monkeypatch.context() as m:
                    m.setattr(ts, "_fused_per_particle", lambda *a: None)
                    want = pol.per_particle(st, mov)
                assert np.array_equal(bits(got[0]), bits(want[0]))
                assert np.array_equal(got[1], want[1])
                ref = _numpy_dt(pol, st, mov)
                assert np.array_equal(bits(got[0]), bits(ref[0]))
                assert np.array_equal(got[1], ref[1])
                assert got[1][5] == -1 and got[0][5] == dt_max
                if dt_max == np.inf and len(cons) == 3 and (mov is None or mov[6]):
                    assert got[0][6] == 0.2 * 0.3 == 0.3 * 0.2 and got[1][6] == 0   # the first


def test_per_particle_dt_nan_and_own_constraints_take_the_numpy_path():
    from sphkit import timestep as ts
    from sphkit.errors import NumericalError

    rng = np.random.default_rng(SEED)
    st = _dt_state(rng, 500, 3)
    st.h[17] = np.nan
    pol = ts.TimestepPolicy()
    assert ts._fused_per_particle(pol, st, None) is None
    with pytest.raises(NumericalError, match=r"constraint 'cfl' gave dt = nan at particle\(s\) "
                                             r"\[17\]"):
        pol.per_particle(st)

    class Half(ts.CFL):
        def per_particle(self, state):
            return 0.5 * super().per_particle(state)

    # a NaN at a frozen particle: the numpy path, which masks it and does not raise
    frozen = np.ones(500, dtype=bool)
    frozen[17] = False
    assert ts._fused_per_particle(pol, st, frozen) is None
    dt, which = pol.per_particle(st, frozen)
    assert dt[17] == np.inf and which[17] == -1
    ref = _numpy_dt(pol, st, frozen)
    assert np.array_equal(bits(dt), bits(ref[0])) and np.array_equal(which, ref[1])
    # states the one pass does not take: numpy's arithmetic and errors stand
    st.h[17] = 0.5
    assert ts._fused_per_particle(pol, st, frozen[:-1]) is None       # the wrong length
    st32 = type(st)(**{k: np.asarray(v, dtype=np.float32) for k, v in vars(st).items()})
    assert ts._fused_per_particle(pol, st32, None) is None            # float32
    st4 = type(st)(**vars(st))
    st4.a = np.zeros((500, 4))
    assert ts._fused_per_particle(pol, st4, None) is None             # 4 dimensions
    assert ts._fused_per_particle(pol, st, None) is not None
    own = ts.TimestepPolicy(constraints=[Half(), ts.ForceCriterion()])
    assert ts._fused_per_particle(own, st, None) is None      # not a built-in: numpy's
    dt, which = own.per_particle(st)
    with np.errstate(divide="ignore"):
        cfl = 0.5 * 0.3 * st.h / st.vsig
    assert np.array_equal(dt[which == 0], cfl[which == 0])
