r"""The compiled engine: neighbour lists, fused density/h and force loops, threads.

A :class:`~sphkit.Simulation` evaluates its right-hand side either on the
numpy reference path (:mod:`sphkit.pairs`, :mod:`sphkit.hydro`,
:class:`sphkit.smoothing.AdaptiveH`) or here, with the same equations:

- **neighbours** (:mod:`sphkit.engine.neighbours`): per-particle lists in
  int32 from a Morton-ordered leaf tree, reused across steps while every
  particle stays within its list's skin;
- **density and h** in one pass per particle (the Newton-Raphson solve of
  :class:`~sphkit.smoothing.AdaptiveH`, or the constant-h sum), which with
  self-gravity also sums the softening's grad-h factor zeta at the solved h,
  and for a viscosity that asks for them the velocity gradients (with a
  constant h they are a pass of their own);
- **forces**: pressure and viscous accelerations, du/dt, the signal speed
  and, with self-gravity and an adaptive h, the softening's grad-h term and
  (in 3D, open boundaries) gravity's softened near field, the pairs within
  2 max(h_i, h_j), which the lists hold (the gravity solver then sums the
  far field alone; :func:`sphkit.gravity.splits_near_field`), in one pass
  per particle;
- **threads**: the loops are compiled ``nogil`` over index ranges and run
  on a pool of threads (:mod:`sphkit._threads`). Every particle's sums run
  over its own list in a fixed order, so results are bit-identical for any
  thread count.

The loops are compiled from the components' own definitions
(:mod:`sphkit.engine.codegen`); the equation of state is evaluated on whole
arrays between the two passes by its own numpy methods (it costs O(N), not
O(pairs)). numba is imported only when a scene uses this engine.

Thread count: :func:`set_threads`, the environment variable
``SPHKIT_THREADS``, or ``sphkit run --threads N``; default every core.
"""
from __future__ import annotations

import functools
import logging
import time

import numpy as np

from .. import _threads
from .._permute import gather, inverse, scatter
from .._threads import run, set_threads
from ..errors import ParameterError
from ..validators import check_integer, check_number

__all__ = ["CompiledEngine", "set_threads", "threads", "available", "COMPILED_ABOVE"]

#: ``engine="auto"`` compiles from this many particles up, per dimension. Below
#: it, importing numba and loading the cached loops (a first, cold compile
#: far more) costs more than the loops save in a typical run: a small 1D
#: step is cheap on the numpy path, while a 3D step of a few hundred
#: particles costs many times more there than compiled (figures in
#: benchmarks/README.md, "Timings formerly in docstrings").
COMPILED_ABOVE = {1: 1000, 2: 200, 3: 200}

#: scenes whose neighbour lists hold fewer entries than this run the loops on one
#: thread (~0.5 ms of work per pass, where handing chunks to the pool costs as much)
SERIAL_BELOW = 50_000

#: the O(N) pass that fills the force pass's particle table runs on one thread
#: below this many particles, the threshold of every O(N) pass over particles
#: (:data:`sphkit._threads.PARTICLES_SERIAL_BELOW`)
TABLE_SERIAL_BELOW = _threads.PARTICLES_SERIAL_BELOW

_log = logging.getLogger("sphkit.engine")

#: the phases :attr:`CompiledEngine.timings` times (seconds of wall time each):
#: ``sort`` the Morton order, the sorted copies of x and h and the lists'
#: displacement check (everything before the density pass but the searches), ``build`` the
#: list searches, ``density`` the density/h pass, ``table`` the force pass's
#: per-particle table, ``forces`` the force pass, ``gravity`` the gravity
#: solver's call (timed by the simulation, :meth:`CompiledEngine.timed`)
PHASES = ("sort", "build", "density", "table", "forces", "gravity")


@functools.lru_cache(maxsize=1)
def available() -> bool:
    """True if numba can be imported (looked up once: the lookup costs ~0.1 ms,
    and the direct sum asks at every call)."""
    import importlib.util
    return importlib.util.find_spec("numba") is not None


def threads() -> int:
    """Threads the compiled loops will use (see :mod:`sphkit._threads`)."""
    return _threads.threads()


class CompiledEngine:
    """Compiled right-hand side for one kernel, viscosity and smoothing policy.

    Parameters
    ----------
    kernel : Kernel
    viscosity : Viscosity or None
    smoothing : ConstantH or AdaptiveH
    box : Box or None
    skin : float
        Lists are built with radius ``support * h * (1 + skin)``, times each
        h's growth in the last solve where it grew (up to 1.5), and reused
        while ``support * h + 2 * max displacement`` stays inside it. A
        list's entries beyond the pairs cost every pass, and a skin only
        pays where lists last several steps: the default 0.03 (0.1 before
        2026-12-17; measured in benchmarks/README.md, "A thinner skin").
    leaf_size : int
        Particles per leaf of the neighbour tree.
    serial_below : int
        Lists with fewer entries than this run on one thread (the pool's
        wake-up costs more than the work); results are the same either way.
    resort_every : int
        A rebuild keeps the previous Morton order (and searches in one pass,
        sized by the previous counts) this many times before sorting again.

    Raises
    ------
    sphkit.engine.codegen.NotCompilable
        A component cannot be compiled (the caller falls back to numpy).
    """

    def __init__(self, kernel, viscosity, smoothing, box=None, skin=0.03,
                 leaf_size=16, resort_every=8, serial_below=SERIAL_BELOW):
        from ..smoothing import AdaptiveH, ConstantH
        from . import codegen

        if type(smoothing) not in (AdaptiveH, ConstantH):
            raise codegen.NotCompilable(f"the smoothing policy {type(smoothing).__name__} "
                                        "has no compiled form")
        if not available():
            raise codegen.NotCompilable("numba is not installed")
        self.kernel, self.viscosity, self.smoothing, self.box = kernel, viscosity, smoothing, box
        self.adaptive = type(smoothing) is AdaptiveH
        self.skin = check_number("CompiledEngine: skin", skin, ge=0.0, lt=10.0,
                                 expected="in [0, 10) (the lists' extra radius, as a "
                                 "fraction of the kernel's reach)")
        self.leaf_size = check_integer("CompiledEngine: leaf_size", leaf_size, min=1)
        self.n_threads = _threads.threads()
        self.mod = codegen.generate(kernel, viscosity)
        from . import neighbours
        self._nb = neighbours
        d = kernel.dim
        if box is not None:
            self.per = np.array(box.periodic, dtype=np.bool_)
            self.L = np.array(box.length, dtype=float)
        else:
            self.per = np.zeros(d, dtype=np.bool_)
            self.L = np.ones(d)
        self.order = None
        self._inv = None    # the inverse permutation of ``order``
        self._hint = None   # counts by particle from before a reset (see :meth:`reset`)
        self.lists = None
        self.rebuilds = 0
        self.resort_every = int(resort_every)
        self.serial_below = int(serial_below)
        self._since_sort = 0
        self._s = {}
        #: each h's growth in the last solve, clipped to [1, 1.5] (NaN: 1), in the
        #: order of that pass: ``(order, growth)`` (see :meth:`_radii`)
        self._grow_sorted = None
        #: density passes and resets so far: each replaces the state that
        #: :meth:`near_potential` reads
        self.evaluations = 0
        #: wall time per phase (:data:`PHASES`) so far, in seconds, and calls
        #: per phase (``calls``); one clock read per phase per call
        self.timings = dict.fromkeys(PHASES, 0.0)
        self.calls = dict.fromkeys(PHASES, 0)
        self._all = None
        #: the last density pass's rho, omega and zeta (original order): what a
        #: pass over some rows keeps for the others (kept across :meth:`reset`)
        self._prev = {}
        #: the same in the order of the pass that wrote them (while it holds)
        self._prev_sorted, self._prev_order = {}, None
        #: the last density pass's velocity-gradient sums (:meth:`density_gradients`)
        self._grads = None
        self._clear_rows()
        #: rows searched again on their own (:meth:`_prepare` with ``rows``)
        self.row_searches = 0

    # --------------------------------------------------------------- timings
    def timed(self, phase: str, t0: float) -> float:
        """Add the time since ``t0`` (``time.perf_counter()``) to ``phase``;
        returns the time now (the next phase's ``t0``)."""
        now = time.perf_counter()
        self.timings[phase] += now - t0
        self.calls[phase] += 1
        return now

    # ---------------------------------------------------------------- lists
    def reset(self) -> None:
        """Forget the lists and the order: the next call sorts and searches afresh.

        The results of a call depend on the order of its sums, which follows
        the Morton order of the last sort; :class:`~sphkit.Simulation` resets
        at every output time, so that a run resumed there (with a fresh
        engine) repeats the uninterrupted run bit for bit.
        """
        if self.order is not None and self._cnt is not None:
            # each particle's count: room for the next search (the lists do not
            # depend on it, so a resumed run, without it, finds the same ones)
            self._hint = np.empty(self.order.size, dtype=np.int64)
            self._hint[self.order] = self._cnt
        self.order = None
        self._inv = None
        self.lists = None
        self._since_sort = 0
        self._s = {}
        #: each h's growth in the last solve, clipped to [1, 1.5] (NaN: 1), in the
        #: order of that pass: ``(order, growth)`` (see :meth:`_radii`)
        self._grow_sorted = None
        self._clear_rows()
        self.evaluations += 1

    def _clear_rows(self):
        """Forget the state of the rows' own validity (see :meth:`_refresh_rows`)."""
        #: C: the sum over :meth:`_prepare` calls since the last full search of
        #: the largest displacement since the call before (a bound on any
        #: particle's displacement over that time, by the triangle inequality)
        self._C = 0.0
        self._Crow = None       # C when each row was searched (sorted positions)
        self._Rlow = None       # each particle's smallest radius since the full search
        self._xprev = None      # the sorted positions of the last call
        self._mixed = False     # rows searched on their own since the full search
        #: the lists of the last full search (every row); ``lists`` is these or,
        #: after a pass over some rows, the lists of the rows held (``_q``) only
        self._main = None
        self._q = None          # rows ``lists`` holds (bool, sorted positions), None: all
        self._fresh = None      # rows searched since the full search (``_main``'s are older)
        self._cnt = None        # each row's count in its latest search
        self._pass = None       # the rows of the pass being prepared (bool)

    def _wrap(self, x):
        if self.box is not None and self.per.any():
            return self._nb.wrap(self.box, x)
        return x

    def wrap(self, x):
        """Positions mapped into the periodic box: :meth:`sphkit.pairs.Box.wrap`
        (bit for bit), compiled; ``x`` itself without periodic axes."""
        return self._wrap(x)

    def _check_radius(self, R, hs):
        """Search radii capped below half the periodic box (minimum image)."""
        if not self.per.any():
            return R
        half = 0.5 * float(self.L[self.per].min())
        sup = float(self.kernel.support)
        k = int(np.argmax(hs))
        if sup * hs[k] >= half:
            raise ParameterError(
                f"kernel support {sup:g} x h = {sup * hs[k]:.4g} of particle "
                f"{int(self.order[k])} reaches half the periodic box ({half:.4g}); "
                "expected support x h < L/2: use a larger box or a smaller h")
        return np.minimum(R, half * (1.0 - 1e-9))

    def _build(self, xs, R, hs, same_order=False, previous=None):
        """Search afresh; ``previous``: the last lists' counts in the new order
        (after a re-sort), which size a one-pass search like ``same_order``."""
        t0 = time.perf_counter()
        R = self._check_radius(R, hs)
        guess = None
        if same_order and self.lists is not None:
            previous = self._cnt
        if previous is not None:
            # the previous counts bound the new ones closely
            guess = (previous * 1.25).astype(np.int64) + 8
        self.lists = self._nb.build_lists(xs, R, self.per, self.L, self.leaf_size, guess,
                                          nthreads=self._nthreads())
        self.rebuilds += 1
        self._C, self._mixed, self._xprev = 0.0, False, xs
        self._Crow = np.zeros(xs.shape[0])
        self._Rlow = self.lists.R.copy()
        self._main, self._q = self.lists, None
        self._fresh = np.zeros(xs.shape[0], dtype=np.bool_)
        self._cnt = np.diff(self.lists.offsets)
        self.timed("build", t0)

    def _build_rows(self, xs, R, hs, bad, keep=None):
        """Search the rows ``bad`` (sorted positions, increasing) afresh with the
        radii ``R`` (the others' radii as they are); ``lists`` then holds them
        and the rows ``keep`` (bool; default: the rows it holds, or the
        pass's) as they were (see :meth:`_hold`)."""
        t0 = time.perf_counter()
        R = self._check_radius(np.ascontiguousarray(R, dtype=float), hs)
        # the rows' last counts bound the new ones closely (one pass)
        guess = (self._cnt * 1.25).astype(np.int64) + 8
        # (a search per row costs ~20 list entries' passes: threaded from ~50 rows)
        nt = 1 if bad.size < 50 else self.n_threads
        sub = self._nb.build_lists(xs, R, self.per, self.L, self.leaf_size, guess,
                                   nthreads=nt, rows=bad)
        take = np.zeros(xs.shape[0], dtype=np.bool_)
        take[bad] = True
        if keep is None:
            keep = self._q if self._q is not None else self._pass
        self._hold(keep | take, sub, take)
        self._cnt[bad] = np.diff(sub.offsets)[bad]
        self._fresh[bad] = True
        self._Rlow = np.minimum(self._Rlow, R)
        self._Crow[bad] = self._C
        self._mixed = True
        self.row_searches += int(bad.size)
        self.timed("build", t0)

    def _hold(self, rows, sub=None, take=None):
        """Make ``lists`` hold the rows ``rows`` (bool, sorted positions) only:
        those of ``take`` from ``sub`` (just searched), the others from the
        rows ``lists`` holds now or from the full search's lists. A copy of
        these rows' entries and O(N), where putting them back into the full
        lists (``splice_rows``) copied every row at every sub-step. A row
        dropped that was searched since the full search is marked stale
        (searched again when next read), the full search's row being older."""
        src = np.full(rows.size, -1, dtype=np.int8)
        src[rows] = 2
        cur = None
        if self._q is not None:
            cur = self.lists
            src[rows & self._q] = 1
            drop = self._q & ~rows & self._fresh
            self._Crow[drop] = -np.inf
        if sub is not None:
            src[take] = 0
        R = sub.R if sub is not None else self.lists.R
        if rows.all() and sub is None and cur is None:
            self.lists = self._main
        else:
            self.lists = self._nb.pick_rows(src, sub, cur, self._main, R)
        self._q = None if rows.all() else rows
        if self._q is None:
            # every row held: these are the full lists now (no row is stale:
            # each was read, so searched again where it was)
            self._main = self.lists
            self._fresh[:] = False

    def _refresh_rows(self, xs, hs, rs, R_new):
        """Search again those rows of ``rs`` (sorted positions) that are no
        longer valid for a pass over them at ``xs`` with the smoothing lengths
        ``hs`` (a row searched gets the radius ``R_new``). Returns the largest
        displacement bound D of the rows kept, or None where a full search
        costs less (more than half of all rows to search).

        Exact (no pair missed): row i, searched when the bound C (see
        :meth:`_clear_rows`) was C_i, held every j with r_ij < max(R_i, R_j)
        then, with R_j >= Rlow_j; every particle moved at most D_i = C - C_i
        since, so a pair within s max(h_i, h_j) now was within s h_k + 2 D_i
        then (k the one of the larger h). The row is valid when (own)
        s h_i + 2 D_i <= R_i and (partners) 2 D_i <= Rlow_j - s h_j for every
        j. The few j that fail the second for the rows kept (h grown past
        an old radius: the set J) are searched now, and the rows in their
        fresh lists, which hold every particle within R_j of j, are searched
        now too (those read) or marked stale (the others); Rlow_j is then
        R_j: any other row k is at least R_j from j now and stays at least
        R_j - 2 (C' - C) >= R_j - 2 D_k' from it, so the test on Rlow_j stays
        exact for it.
        """
        sup = float(self.kernel.support)
        n = hs.size
        in_pass = np.zeros(n, dtype=np.bool_)
        in_pass[rs] = True
        self._pass = in_pass
        D = self._C - self._Crow[rs]
        own = sup * hs[rs] + 2.0 * D > self.lists.R[rs]
        reach = sup * hs
        # each particle's slack with the radii as they are (the rows searched
        # now take R_new, below)
        slack = np.minimum(self._Rlow, self.lists.R) - reach
        best = None
        # keep the rows that pass their own test, or search every row read
        # (then no partner's slack need cover a displacement): the fewer searches
        for bad in (own, None):
            first = rs if bad is None else rs[bad]
            theta = 0.0 if bad is None else 2.0 * float(D[~bad].max(initial=0.0))
            s_first = np.minimum(self._Rlow[first], R_new[first]) - reach[first]
            low = slack < theta
            low[first] = s_first < theta
            J = np.flatnonzero(low)
            if best is None or first.size + J.size < best[0].size + best[1].size:
                best = first, J
        first, J = best
        R = self.lists.R.copy()
        R[first] = R_new[first]
        # a row's search costs 1.4-2.6x a full search's per particle (Sedov 3D
        # 48^3, benchmarks/bench_rows_search.py): searching half the rows costs
        # about a full search; beyond that, search all
        if 2 * (first.size + J.size) > n:
            return None
        R[J] = np.maximum(R[J], R_new[J])
        if J.size:
            # (a mark per particle: np.union1d's sort cost ~1 ms a sub-step)
            mark = np.zeros(n, dtype=np.bool_)
            mark[first] = True
            mark[J] = True
            first = np.flatnonzero(mark)
        if first.size:
            # (the rows not read this pass are dropped from the lists held)
            self._build_rows(xs, R, hs, first, keep=self._pass)
        elif self._q is not None and not np.all(self._q[rs]):
            self._hold(self._pass)
        if J.size:
            L = self.lists
            cnt = L.offsets[J + 1] - L.offsets[J]
            start = np.repeat(L.offsets[J] - np.concatenate(([0], np.cumsum(cnt)[:-1])), cnt)
            mark = np.zeros(n, dtype=np.bool_)
            mark[L.nbr[start + np.arange(int(cnt.sum()))]] = True
            mark[first] = False
            near = np.flatnonzero(mark)
            read = in_pass[near]
            if read.any():
                self._build_rows(xs, R, hs, near[read])
            self._Crow[near[~read]] = -np.inf      # stale: searched when next read
            self._Rlow[J] = self.lists.R[J]
        D = self._C - self._Crow[rs]
        return float(D.max(initial=0.0))

    def _forces_ready(self, xs, hs, rs):
        """After a solve over the rows ``rs`` gave the smoothing lengths ``hs``:
        search again those rows that no longer hold every partner within
        ``s max(h_i, h_j)`` (:meth:`_refresh_rows`), or all rows where needed.
        The rows' densities stay as summed: a row searched again holds the
        same pairs within reach, in the same order."""
        R_new = self._radii(hs)
        if self._refresh_rows(xs, hs, rs, R_new) is None:
            self._build(xs, R_new, hs, same_order=True)

    def _advance(self, xs):
        """Add the largest displacement since the last call to the bound C."""
        if self._xprev is not None and self._xprev.shape == xs.shape:
            self._C += self._nb.max_displacement(xs, self._xprev, self.per, self.L)
        self._xprev = xs

    def _radii(self, hs):
        """Search radii of a fresh build for the sorted ``hs``: ``support * h *
        (1 + skin)``, times the growth of h in the last solve (its ratio, kept
        within [1, 1.5]; NaN counts as 1) where h grew, so that an h growing
        as fast again still fits the lists. (Any radii give the same sums:
        only the pairs within the kernel's reach are summed, in list order.)"""
        R = float(self.kernel.support) * (1.0 + self.skin) * hs
        gs = self._grow_sorted
        if gs is not None and gs[1].size == hs.size:
            order, g = gs
            if order is not self.order:
                g = scatter(g, order)[self.order]   # by particle, then in this order
            R *= g
        return R

    def _prepare(self, x, h, rows=None):
        """Sorted positions and h, with valid lists; returns (xs, hs, disp).

        ``rows`` (original indices; None: all): only these rows are read by the
        pass, and only those of them no longer valid are searched again
        (:meth:`_refresh_rows`); ``disp`` then bounds the displacement since
        each of them was searched."""
        x = self._wrap(np.asarray(x, dtype=float))
        n = x.shape[0]
        sup = float(self.kernel.support)
        if self.order is not None and self.order.size == n:
            xs = gather(x, self.order, self._inv)
            hs = np.ascontiguousarray(h[self.order], dtype=float)
            self._advance(xs)
            if rows is not None or self._mixed:
                rs, _ = self._rows(rows)
                disp = self._refresh_rows(xs, hs, rs, self._radii(hs))
                if disp is not None:
                    return xs, hs, disp
            else:
                disp = self._nb.max_displacement(xs, self.lists.x0, self.per, self.L)
                need = sup * hs + 2.0 * disp
                if np.all(need <= self.lists.R):
                    return xs, hs, disp
            if self._since_sort < self.resort_every:
                # particles moved beyond the skin: search again in the same order
                # (still nearly Morton-sorted), which lets one pass do the search
                self._since_sort += 1
                self._build(xs, self._radii(hs), hs, same_order=True)
                return xs, hs, 0.0
        self._since_sort = 0
        previous = None
        if self.order is not None and self.order.size == n and self.lists is not None:
            previous = np.empty(n, dtype=np.int64)       # by particle, then re-sorted
            previous[self.order] = self._cnt
        elif self._hint is not None and self._hint.size == n:
            previous = self._hint
        self._hint = None
        self.order = self._nb.morton_order(x, self.box)
        self._inv = inverse(self.order)
        xs = gather(x, self.order, self._inv)
        hs = np.ascontiguousarray(h[self.order], dtype=float)
        self._build(xs, self._radii(hs), hs,
                    previous=None if previous is None else previous[self.order])
        return xs, hs, 0.0

    def _unsort(self, a):
        """A per-particle array from Morton order back to the caller's order."""
        return scatter(a, self.order)

    def _unsort_rows(self, a, base, rs):
        """:meth:`_unsort` of ``a`` where only the rows ``rs`` (sorted positions)
        differ from ``base`` (the caller's order; None: zeros): a copy of
        ``base`` with those rows put in (the same array, bit for bit)."""
        out = np.zeros(a.shape, dtype=a.dtype) if base is None else \
            np.array(base, dtype=a.dtype, copy=True)
        out[self.order[rs]] = a[rs]
        return out

    # ---------------------------------------------------------------- passes
    def _nthreads(self):
        """Threads for the next pass: one below ``serial_below`` neighbour-list
        entries, where handing out chunks costs more than it saves (same results)."""
        self.n_threads = _threads.threads()
        if self.lists is not None and len(self.lists) < self.serial_below:
            return 1
        return self.n_threads

    def _rows(self, rows):
        """``rows`` (original indices, or None for all) as sorted positions in
        the Morton order, with the cumulative work of their lists (the
        chunks' cost for :func:`sphkit._threads.run`)."""
        L = self.lists
        n = self.order.size
        if rows is None:
            if self._all is None or self._all.size != n:
                self._all = np.arange(n, dtype=np.int64)
            return self._all, L.offsets
        rs = np.sort(self._inv[np.asarray(rows, dtype=np.int64)])
        cost = np.zeros(rs.size + 1, dtype=np.int64)
        np.cumsum(L.offsets[rs + 1] - L.offsets[rs], out=cost[1:])
        return rs, cost

    def _previous(self, name, n):
        """The last density pass's ``name`` (original order) in the Morton order."""
        prev = self._prev.get(name)
        kept = self._prev_sorted.get(name)
        if kept is not None and self._prev_order is self.order and kept.size == n:
            return kept.copy()           # (the same numbers, already in this order)
        if prev is None or prev.size != n:
            raise ParameterError(f"CompiledEngine.density(rows=...): no previous '{name}' of "
                                 f"{n} particles; expected a pass over all particles first")
        return np.ascontiguousarray(prev[self.order])

    def _kept_rho(self, rho, n):
        """The density the rows not summed keep: ``rho`` (original order) or the last pass's."""
        if rho is None:
            return self._previous("rho", n)
        return np.ascontiguousarray(np.asarray(rho, dtype=float)[self.order])

    def density(self, x, m, h, zeta=False, rows=None, rho=None, v=None):
        """Density and h: ``DensityResult`` with ``pairs=None`` (original order).

        ``zeta``: the next :meth:`forces` call will add the softening's grad-h
        term; with an adaptive h and a kernel whose support covers the
        softening's (K_SUPPORT >= 2) it is computed here, in the density pass.

        ``rows`` (original indices; None: all): solve and sum only these
        particles (the active ones of an individual time step), from the
        positions ``x`` of all; the others keep their values of the last pass
        (omega, zeta; rho, or ``rho`` where given: the caller's prediction)
        and their ``h`` as given. The rows' results are those of a pass over
        all particles, bit for bit.

        ``v`` (velocities, original order; adaptive h): the pass also sums the
        velocity gradients at the solved h, from the partners it has gathered
        (:meth:`density_gradients` gives them), in place of the separate pass
        :meth:`velocity_gradients`. Without it the pass is today's.
        """
        from ..smoothing import DensityResult

        mod = self.mod
        s = self.smoothing
        h = np.asarray(h, dtype=float)
        if self.adaptive:
            # the solve starts from h within [h_min, h_max]: the lists must hold
            # that h (a first iterate that converges is never checked against them)
            h = np.clip(h, s.h_min, s.h_max)
        rho_arg = rho
        t0, build0 = time.perf_counter(), self.timings["build"]
        xs, hs, disp = self._prepare(x, h, rows)
        t_in = self.timed("sort", t0 + (self.timings["build"] - build0))
        build0 = self.timings["build"]
        ms = np.ascontiguousarray(m[self.order], dtype=float)
        n = ms.size
        part = rows is not None
        rs, cost = self._rows(rows)
        sup = float(self.kernel.support)
        zeta_s = None
        self._grads = None
        if self.adaptive:
            fuse = bool(zeta) and sup >= 2.0
            grad = v is not None
            # positions and velocities side by side: a partner's from one cache line
            vs = np.concatenate((xs, gather(v, self.order, self._inv, float)), axis=1) \
                if grad else None
            gd = np.empty(n) if grad else None      # the gradient sums, before 1/(Omega rho)
            gc = np.empty(n) if grad else None
            zeta_s = (self._previous("zeta", n) if part else np.empty(n)) if fuse else None
            h0 = np.clip(hs, s.h_min, s.h_max)
            h_start = h0
            h_out = h0.copy() if part else np.empty(n)
            rho = self._kept_rho(rho, n) if part else np.empty(n)
            drho = np.zeros(n)
            active = np.zeros(n, dtype=np.bool_)
            overflow = np.zeros(n, dtype=np.bool_)
            widened = False
            for _ in range(s.max_iter):
                L = self.lists
                run(mod.density_adaptive, rs.size, xs, ms, h0, L.offsets, L.nbr, L.R, disp,
                    self.per, self.L, float(s.eta), float(s.tol), int(s.max_iter),
                    float(s.h_min), float(s.h_max), h_out, rho, drho, active, overflow,
                    zeta_s, vs, gd, gc, rs, nthreads=self._nthreads(), cost=cost)
                if not overflow.any():
                    break
                # some h outgrew its list: widen those radii and solve again from there
                h0 = h_out.copy()
                # an h that overflowed is usually still growing: give it room
                grow = np.where(overflow, 1.5, 1.0 + self.skin)
                if part:
                    # only the rows that overflowed are searched again (the
                    # others' lists stay valid for the displacement ``disp``)
                    R = self.lists.R.copy()
                    over = np.flatnonzero(overflow)
                    R[over] = np.maximum(R[over], sup * h0[over] * grow[over] + 2.0 * disp)
                    self._build_rows(xs, R, h0, over)
                else:
                    R = np.maximum(self.lists.R, sup * h0 * grow)
                    self._build(xs, R, h0, same_order=True)
                    disp = 0.0
                rs, cost = self._rows(rows)
                widened = True
            else:
                # still outgrowing its list after max_iter searches (a particle
                # without neighbours): as on the numpy path, keep the h reached,
                # sum there, and report the particle failed
                out = overflow.copy()
                R = np.maximum(self.lists.R, sup * h_out * (1.0 + self.skin))
                self._build(xs, R, h_out, same_order=True)
                disp = 0.0
                rs, cost = self._rows(rows)
                L = self.lists
                h1, r1, d1 = np.empty(n), np.empty(n), np.empty(n)
                a1 = np.zeros(n, dtype=np.bool_)
                o1 = np.zeros(n, dtype=np.bool_)
                z1 = np.empty(n) if fuse else None
                gd1 = np.empty(n) if grad else None
                gc1 = np.empty(n) if grad else None
                run(mod.density_adaptive, rs.size, xs, ms, h_out, L.offsets, L.nbr, L.R, 0.0,
                    self.per, self.L, float(s.eta), float(s.tol), 0, float(s.h_min),
                    float(s.h_max), h1, r1, d1, a1, o1, z1, vs, gd1, gc1, rs,
                    nthreads=self._nthreads(), cost=cost)
                rho[out], drho[out], active[out] = r1[out], d1[out], True
                if fuse:
                    zeta_s[out] = z1[out]
                if grad:
                    gd[out], gc[out] = gd1[out], gc1[out]
                widened = False
            # each h's growth in this solve (by particle): the next build's room
            with np.errstate(invalid="ignore"):
                growth = h_out / h_start
            self._grow_sorted = (self.order, np.fmin(np.fmax(growth, 1.0), 1.5))
            if widened and not self._mixed:
                # radii widened along the way (from a poor guess of h): fit the
                # lists to the solved h, so that later steps scan no excess
                self._build(xs, self._radii(h_out), h_out, same_order=True)
            elif self._mixed:
                # the forces read the partners' new h: the rows must hold them
                self._forces_ready(xs, h_out, rs)
            if part:
                # (elementwise: the rows' own, the others' of the last pass)
                with np.errstate(divide="ignore", invalid="ignore"):
                    om, f = s.finish(ms[rs], h_out[rs], rho[rs], drho[rs], active[rs],
                                     self.kernel.dim)
                omega = self._previous("omega", n)
                omega[rs] = om
                failed_s = rs[f]
            else:
                with np.errstate(divide="ignore", invalid="ignore"):
                    omega, failed_s = s.finish(ms, h_out, rho, drho, active, self.kernel.dim)
            hs = h_out
            if grad:
                self._grads = (gd, gc, rs, part)
        else:
            rho = self._kept_rho(rho, n) if part else np.empty(n)
            run(mod.density_constant, rs.size, xs, ms, hs, self.lists.offsets, self.lists.nbr,
                self.per, self.L, rho, rs, nthreads=self._nthreads(), cost=cost)
            omega = None
            failed_s = np.zeros(0, dtype=np.int64)
        self._s = {"xs": xs, "ms": ms, "hs": hs, "rho": rho, "omega": omega,
                   "zeta": zeta_s}
        self.evaluations += 1
        # the pass's time less the searches and sorts within it (timed apart)
        self.timed("density", t_in + (self.timings["build"] - build0))
        failed = np.sort(self.order[failed_s]) if failed_s.size else failed_s
        if part:
            # the others keep what they were given (rho, h) or had (omega, zeta):
            # those arrays with the rows' new values put in (O(rows), where a
            # scatter of every particle costs ~0.4 ms at 10^5)
            prev = self._prev
            un = functools.partial(self._unsort_rows, rs=rs)
            base_rho = prev["rho"] if rho_arg is None else rho_arg
            out = DensityResult(un(rho, base_rho), un(hs, h),
                                None if omega is None else un(omega, prev["omega"]), None,
                                failed)
            zeta_o = None if zeta_s is None else un(zeta_s, prev["zeta"])
        else:
            un = self._unsort
            out = DensityResult(un(rho), un(hs), None if omega is None else un(omega), None,
                                failed)
            zeta_o = None if zeta_s is None else un(zeta_s)
        self._prev = {"rho": out.rho, "omega": out.omega, "zeta": zeta_o}
        self._prev_order = self.order
        self._prev_sorted = {"rho": rho, "omega": omega, "zeta": zeta_s}
        return out

    @property
    def fuses_gradients(self) -> bool:
        """Whether :meth:`density` sums the velocity gradients when given ``v``
        (an adaptive h: the kernel gradient at the solved h_i); otherwise
        :meth:`velocity_gradients` is a pass of its own."""
        return self.adaptive

    def density_gradients(self, rows=None, prev=None):
        """``(div_v, curl_v)`` of every particle (original order) summed by the
        last :meth:`density` pass, which was given the velocities ``v``: the
        values of :meth:`velocity_gradients` with the same ``v`` (to
        round-off: the same terms, summed over the density pass's gathered
        list). ``rows`` and ``prev`` as there; ``rows`` must be the pass's."""
        if (rows is None) != (prev is None):
            raise ParameterError("CompiledEngine.density_gradients: rows and prev go "
                                 "together (the rows' new values, the others' previous)")
        if self._grads is None:
            raise RuntimeError("CompiledEngine.density_gradients() after a density pass "
                               "without velocities; expected density(..., v=v)")
        gd, gc, rs, part = self._grads
        if part != (rows is not None) or (part and not np.array_equal(
                rs, np.sort(self._inv[np.asarray(rows, dtype=np.int64)]))):
            raise ParameterError("CompiledEngine.density_gradients: rows differ from those "
                                 "of the last density pass; expected the same rows")
        s = self._s
        o = self.order
        if not part:
            norm = s["rho"] * s["omega"]
            return self._unsort(-gd / norm), self._unsort(gc / norm)
        div = np.ascontiguousarray(np.asarray(prev[0], dtype=float)[o])
        curl = np.ascontiguousarray(np.asarray(prev[1], dtype=float)[o])
        norm = s["rho"][rs] * s["omega"][rs]
        div[rs] = -gd[rs] / norm
        curl[rs] = gc[rs] / norm
        return self._unsort(div), self._unsort(curl)

    def velocity_gradients(self, v, rows=None, prev=None):
        """``(div_v, curl_v)`` of every particle (original order) at the state of
        the last :meth:`density` pass, with velocities ``v``
        (:func:`sphkit.hydro.velocity_gradients`). ``rows`` (original indices;
        None: all): only these particles' (the last pass's rows); the others
        keep ``prev`` ((div_v, curl_v), original order)."""
        if (rows is None) != (prev is None):
            raise ParameterError("CompiledEngine.velocity_gradients: rows and prev go "
                                 "together (the rows' new values, the others' previous)")
        if rows is None and self._q is not None:
            raise RuntimeError("CompiledEngine.velocity_gradients() of all particles after "
                               "a pass over some rows only; expected rows=")
        s = self._s
        o = self.order
        n = o.size
        vs = gather(v, o, self._inv, float)
        omega = s["omega"] if s["omega"] is not None else np.ones(0)
        if rows is None:
            div = np.empty(n)
            curl = np.empty(n)
        else:
            div = np.ascontiguousarray(np.asarray(prev[0], dtype=float)[o])
            curl = np.ascontiguousarray(np.asarray(prev[1], dtype=float)[o])
        L = self.lists
        rs, cost = self._rows(rows)
        run(self.mod.velocity_gradients, rs.size, s["xs"], vs, s["ms"], s["hs"], s["rho"], omega,
            self.adaptive, L.offsets, L.nbr, self.per, self.L, div, curl, rs,
            nthreads=self._nthreads(), cost=cost)
        return self._unsort(div), self._unsort(curl)

    def forces(self, v, p, c, G=None, G_near=None, rows=None, extras=None):
        """``(a, dudt, vsig, n_pairs)`` in original order, after :meth:`density`.

        ``G`` (not None) adds the softening's grad-h term of self-gravity.
        ``G_near`` (not None; 3D, adaptive h, a kernel whose support covers
        the softening's 2h): adds the softened near field of self-gravity
        with that constant (see :func:`sphkit.gravity.splits_near_field`);
        :meth:`near_potential` gives its potential. ``rows`` (original
        indices; None: all): the particles whose forces are summed (their
        partners' numbers are those of all particles); the other rows of the
        results are not defined. ``extras``: the viscosity's per-particle
        arguments, an (N, NX) array in original order whose columns are the
        quantities of :func:`sphkit.viscosity.column_inputs` (None: none).
        """
        t0 = time.perf_counter()
        mod = self.mod
        s = self._s
        o = self.order
        n = o.size
        vs = gather(v, o, self._inv, float)
        ps = np.ascontiguousarray(p[o], dtype=float)
        cs = np.ascontiguousarray(c[o], dtype=float)
        L = self.lists
        rs, cost = self._rows(rows)
        nt = self._nthreads()
        omega = s["omega"] if s["omega"] is not None else np.ones(0)
        zeta = np.zeros(0)
        if G is not None and s["omega"] is not None:
            zeta = s["zeta"]            # computed in the density pass, or here
            if zeta is None:
                zeta = np.zeros(n) if rows is None else self._previous("zeta", n)
                run(mod.softening_zeta, rs.size, s["xs"], s["ms"], s["hs"], s["rho"],
                    L.offsets, L.nbr, self.per, self.L, zeta, rs, nthreads=nt, cost=cost)
                self._prev["zeta"] = self._unsort(zeta)
                if self._prev_order is self.order:
                    self._prev_sorted["zeta"] = zeta
        nx = int(mod.NX)
        if nx:
            if extras is None or np.shape(extras) != (n, nx):
                raise ParameterError(f"CompiledEngine.forces: extras of shape "
                                     f"{np.shape(extras) if extras is not None else None}; "
                                     f"expected {(n, nx)} (the viscosity's per-particle "
                                     "arguments)")
            X = np.ascontiguousarray(np.asarray(extras, dtype=float)[o])
        else:
            X = np.empty((n, 0))
        Q = np.empty((n, mod._NQ))
        # the table's rows the pass reads: a pass over some rows reads those
        # rows and their partners only (the others' are left unwritten)
        need = rs if rows is None else self._nb.partners(L, rs)
        run(mod.pair_factors, need.size, s["xs"], vs, s["ms"], ps, s["rho"], cs, omega, zeta,
            s["hs"], self.adaptive, X, Q, need,
            nthreads=nt if need.size >= TABLE_SERIAL_BELOW else 1)
        t0 = self.timed("table", t0)
        a = np.zeros((n, self.kernel.dim))
        du = np.zeros(n)
        vsig = np.zeros(n)
        nn = np.zeros(n, dtype=np.int64)
        if G_near is not None:
            self._require_near_gravity()
            if G is not None and float(G) != float(G_near):
                raise ParameterError(f"G = {G!r} and G_near = {G_near!r}; expected one constant")
            G = G_near
        run(mod.forces, rs.size, Q, float(G) if G is not None else 0.0, self.adaptive,
            zeta.shape[0] == n, L.offsets, L.nbr, self.per, self.L, a, du, vsig, nn,
            None if G_near is None else float(G_near), rs, nthreads=nt, cost=cost)
        if rows is None:
            un = self._unsort
        else:
            # (the other rows are zeros, as the pass left them)
            un = functools.partial(self._unsort_rows, base=None, rs=rs)
        out = un(a), un(du), un(vsig), int(nn.sum()) // 2
        self.timed("forces", t0)
        return out

    def limiter_min(self, rows, D):
        """For each particle of ``rows`` (original indices), the smallest
        ``D`` (int64, one per particle, original order) among its interacting
        partners at the last :meth:`density` pass (its own where smaller);
        the timestep limiter's gather. Returns an array like ``rows``."""
        s = self._s
        rs, cost = self._rows(rows)
        Ds = np.ascontiguousarray(np.asarray(D, dtype=np.int64)[self.order])
        g = np.empty(self.order.size, dtype=np.int64)
        L = self.lists
        run(self.mod.limiter_min, rs.size, s["xs"], s["hs"], L.offsets, L.nbr, self.per,
            self.L, self.adaptive, Ds, g, rs, nthreads=self._nthreads(), cost=cost)
        return g[self._inv[np.asarray(rows, dtype=np.int64)]]

    def limiter_wake(self, rows, D, Dnew, factor):
        """For every particle, the smallest new bin ``Dnew`` of an active
        partner (``rows``) for which its own ``D`` exceeds ``factor`` times
        that bin, else ``D.max() + 1`` (int64 arrays, original order); the
        timestep limiter's wake-up (one thread: it writes partners' rows)."""
        s = self._s
        rs, _ = self._rows(rows)
        Ds = np.ascontiguousarray(np.asarray(D, dtype=np.int64)[self.order])
        Dn = Ds if Dnew is D else np.ascontiguousarray(np.asarray(Dnew, dtype=np.int64)
                                                        [self.order])
        w = np.full(self.order.size, int(Ds.max()) + 1, dtype=np.int64)
        L = self.lists
        self.mod.limiter_wake(s["xs"], s["hs"], L.offsets, L.nbr, self.per, self.L,
                              self.adaptive, Ds, Dn, int(factor), w, rs, 0, rs.size)
        return self._unsort(w)

    def near_potential(self, evaluation=None):
        """The potential per unit mass (per unit G) of gravity's softened near
        field, the part :meth:`forces` adds with ``G_near``, in original
        order, at the state of the last :meth:`density` call (computed on
        demand: only the diagnostics read it).

        ``evaluation``: the :attr:`evaluations` count the caller's state
        belongs to; a later density pass has replaced that state, which is
        then an error rather than a wrong potential.
        """
        self._require_near_gravity()
        if evaluation is not None and evaluation != self.evaluations:
            raise RuntimeError(f"the near-field potential of density pass {evaluation} was "
                               f"asked for after pass {self.evaluations} replaced its state")
        s = self._s
        if "xs" not in s:
            raise RuntimeError("near_potential() before any density() call")
        L = self.lists
        n = s["ms"].size
        phi = np.empty(n)
        rs, cost = self._rows(None)
        run(self.mod.near_potential, n, s["xs"], s["ms"], s["hs"], L.offsets, L.nbr, phi, rs,
            nthreads=self._nthreads(), cost=cost)
        return self._unsort(phi)

    def _require_near_gravity(self):
        if not self.near_gravity_ok():
            raise ParameterError("the engine sums the near field of gravity only in 3D, "
                                 "with an adaptive h, open boundaries and a kernel "
                                 "support of at least 2h")

    def near_gravity_ok(self) -> bool:
        """Whether :meth:`forces` can sum the softened near field of gravity:
        3D, adaptive h (lists within K_SUPPORT max(h_i, h_j)), no periodic
        axis, and a kernel support of at least the softening's 2h."""
        return (self.kernel.dim == 3 and self.adaptive and not self.per.any()
                and float(self.kernel.support) >= 2.0)

    def pairs(self):
        """The interacting pairs (i < j, original indices) as :class:`sphkit.pairs.Pairs`.

        For components that need a pair list (a gravity solver with its own
        grad-h correction); costs O(pairs) memory.
        """
        from ..pairs import Pairs, _separation

        if self._q is not None:
            raise RuntimeError("CompiledEngine.pairs() after a pass over some rows only; "
                               "expected a pass over all particles first")
        L = self.lists
        s = self._s
        n = self.order.size
        i = np.repeat(np.arange(n), np.diff(L.offsets))
        j = L.nbr.astype(np.int64)
        keep = i < j
        i, j = self.order[i[keep]], self.order[j[keep]]
        x, h = self._unsort(s["xs"]), self._unsort(s["hs"])
        dx = _separation(x, i, j, self.box)
        r = np.sqrt(np.einsum("ij,ij->i", dx, dx))
        sup = float(self.kernel.support)
        reach = sup * (np.maximum(h[i], h[j]) if self.adaptive else 0.5 * (h[i] + h[j]))
        k = r < reach
        flip = i[k] > j[k]
        a, b = np.where(flip, j[k], i[k]), np.where(flip, i[k], j[k])
        dxk = dx[k]
        dxk[flip] *= -1.0
        return Pairs(a, b, dxk, r[k])

    def describe(self) -> dict:
        import numba
        return {"class": "compiled", "numba": numba.__version__, "threads": self.n_threads,
                "skin": self.skin, "leaf_size": self.leaf_size}

    @property
    def nbytes(self) -> int:
        """Memory held by the neighbour lists and sorted copies."""
        total = self.lists.nbytes if self.lists is not None else 0
        if self._main is not None and self._main is not self.lists:
            total += self._main.nbytes
        for v in self._s.values():
            if isinstance(v, np.ndarray):
                total += v.nbytes
        return total
