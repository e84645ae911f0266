r"""Compiled neighbour lists: a Morton-ordered leaf tree, gathered per particle.

The engine's neighbour search, in 1, 2 and 3 dimensions, open or periodic,
for smoothing lengths that vary by orders of magnitude.

Method
------
1. Particles are sorted along a Morton (Z-order) curve of their quantised
   positions (``63 // dim`` bits per axis). The engine then works on the
   sorted copy, so that neighbours sit close in memory.
2. Consecutive runs of ``leaf_size`` sorted particles form the leaves; an
   implicit binary tree over the leaves (heap numbering, node 1 the root,
   leaf ``k`` at node ``n_leaf2 + k``) carries per node the tight bounding
   box of its particles and the largest search radius :math:`R_{max}` in it.
3. Each leaf finds the leaves whose box comes closer than
   :math:`\max(R_{max}^{leaf}, R_{max}^{node})`: the 16 leaves under one
   node :data:`GROUP_LEVELS` levels up walk the tree once, with that
   node's box and largest radius (a superset of each one's candidates),
   and each keeps from it the leaves that pass its own test
   (:func:`_leaf_candidates`), which are exactly those, in the same
   order, that a walk of its own would find. One leaf walking alone took a
   third of the search's time at 2 x 10^5 particles; walking per 16 leaves
   is faster on one thread and on two (groups of 4, 8 and 32 leaves were
   close behind or between; timings in benchmarks/README.md, "Timings
   formerly in docstrings"). Each of its particles then
   tests the particles of those leaves and keeps ``j`` when
   :math:`r_{ij} < \max(R_i, R_j)`, the symmetric criterion that lets
   either particle of a pair see the other (grad-h schemes need it; the
   constant-h pair-mean criterion is a subset).
4. In 3D (planets, every self-gravitating scene, periodic boxes) the search
   tests each pair once, from its lower index: each leaf copies the
   particles of its candidate leaves from itself on (a lower leaf found
   its pairs with this one) once into contiguous buffers, its own first,
   and each of its particles tests those after itself in one loop that
   vectorises, indexed unsigned (no negative-index wrap-around), then
   keeps the hits in a loop without a branch (:func:`_leaf_pass_open3`).
   That gives each particle its upper list (partners j > i); a
   transposition (:func:`_lower_counts`, :func:`_merge`) adds each
   particle's lower list in front, so that every row ascends, as the
   general loop's rows do. It tests more particles than a per-particle
   cut by leaf boxes would (1442 against 518 per particle for a 10^5
   lattice sphere, before the halving), each for less, and the halving
   makes the search faster on one thread and on two (timed on the default
   collision's state; benchmarks/README.md). The
   transposition runs in one chunk of particles per thread (at most
   four, each holding a count per particle): each chunk
   counts its entries in every later row (:func:`_lower_counts`), a serial
   prefix over rows and chunks gives each chunk where its entries start
   (:func:`_lower_starts`), and each chunk writes them (:func:`_merge`);
   the lists do not depend on the chunks (threading it makes
   ``build_lists`` faster on two threads; benchmarks/README.md). On
   periodic axes each candidate leaf is copied shifted onto its image
   nearest the leaf (:func:`_image_shifts`; every image within reach where
   boxes span most of the box), so that the loop needs no minimum image
   per pair: on a Sedov blast's state (periodic, 32^3) this made a search
   3.6-7.6x faster than the general loop's, less than one force pass
   (at 48^3 about two; benchmarks/README.md, "Neighbour lists in a blast"). 1D and 2D use
   the general loop, which tests every pair from both sides; both give
   the same lists, in the same order.
5. ``rows=`` searches the lists of a subset of particles only (the active
   ones of a step with individual timesteps), each row in full over the
   tree of all particles: in 3D the rows of a group of leaves share their
   candidates (:func:`_rows_pass3`), elsewhere each row runs the general
   loop's test (:func:`_rows_pass`). :func:`pick_rows` gathers the rows a
   pass reads from the lists that hold them (:func:`splice_rows` puts new
   rows in place of the old in full lists). The engine searches again only the rows that a pass reads
   and that are no longer valid (``CompiledEngine._refresh_rows``: a
   bound on every particle's displacement since each row was searched,
   and each particle's smallest radius since the last full search).

The result is a compact per-particle list (CSR: ``offsets`` of length N + 1
and ``nbr`` in int32), memory O(N x neighbours), nothing per pair in
floating point. Each list is in a fixed order that depends only on the
positions and radii, never on the number of threads, so every sum over it
is bit-identical for any thread count.

Periodic axes use the minimum image; a search radius must then stay below
half the box length (checked by the caller).

Reuse (Verlet lists with a skin): a list built with radii :math:`R_i` at
positions :math:`x^0` still holds every pair that is within
:math:`\max(s h_i, s h_j)` now, as long as
:math:`s h_i + 2 \max_k |x_k - x_k^0| \le R_i` for every particle
(:func:`max_displacement` gives the maximum).
"""
from __future__ import annotations

import math

import numpy as np

from .._threads import run, threads, threads_for


__all__ = ["NeighbourLists", "build_lists", "morton_order", "max_displacement", "splice_rows",
           "pick_rows", "wrap", "partners"]


def _morton_keys(x, lo, scale, bits):
    n, d = x.shape
    keys = np.empty(n, dtype=np.int64)
    top = (1 << bits) - 1
    for i in range(n):
        key = 0
        for k in range(d):
            c = int((x[i, k] - lo[k]) * scale)
            c = min(max(c, 0), top)
            for b in range(bits):
                key |= ((c >> b) & 1) << (d * b + (d - 1 - k))
        keys[i] = key
    return keys


def _leaf_boxes(xs, R, leaf_size, nleaf, nl2):
    n, d = xs.shape
    nn = 2 * nl2
    # filled by loops: np.full costs more compile time than the whole search
    lo = np.empty((nn, d))
    hi = np.empty((nn, d))
    rmax = np.empty(nn)
    for nd in range(nn):
        rmax[nd] = 0.0
        for k in range(d):
            lo[nd, k] = np.inf
            hi[nd, k] = -np.inf
    for leaf in range(nleaf):
        node = nl2 + leaf
        for i in range(leaf * leaf_size, min(n, (leaf + 1) * leaf_size)):
            for k in range(d):
                lo[node, k] = min(lo[node, k], xs[i, k])
                hi[node, k] = max(hi[node, k], xs[i, k])
            rmax[node] = max(rmax[node], R[i])
    width = nl2 // 2
    while width >= 1:
        for nd in range(width, 2 * width):
            a = 2 * nd
            b = a + 1
            for k in range(d):
                lo[nd, k] = min(lo[a, k], lo[b, k])
                hi[nd, k] = max(hi[a, k], hi[b, k])
            rmax[nd] = max(rmax[a], rmax[b])
        width //= 2
    return lo, hi, rmax


def _gap(alo, ahi, blo, bhi, per, L):
    """Per-axis gap between two intervals, minimum image on periodic axes."""
    g = max(blo - ahi, alo - bhi, 0.0)
    if per:
        g = min(g, max(blo + L - ahi, alo - bhi - L, 0.0), max(blo - L - ahi, alo - bhi + L, 0.0))
    return g


def _box_gap2(lo, hi, a, b, per, L, open3):
    """Squared distance between the boxes of nodes ``a`` and ``b`` (minimum
    image on periodic axes; ``open3``: an open 3D box, without the image
    tests)."""
    s = 0.0
    if open3:
        for k in range(3):
            g = max(lo[b, k] - hi[a, k], lo[a, k] - hi[b, k], 0.0)
            s += g * g
    else:
        for k in range(lo.shape[1]):
            g = _gap(lo[a, k], hi[a, k], lo[b, k], hi[b, k], per[k], L[k])
            s += g * g
    return s


def _candidates(me, lo, hi, rmax, nl2, per, L, open3):
    """Leaves whose box comes within max(R_me, R_leaf) of node ``me``'s box, in
    leaf order: for a leaf (``me = nl2 + leaf``) its candidates; for an
    ancestor of several leaves a superset of each one's (its box holds
    theirs, its largest R bounds theirs), which :func:`_leaf_candidates`
    filters."""
    cap = 64
    out = np.empty(cap, dtype=np.int64)
    cnt = 0
    stack = np.empty(128, dtype=np.int64)
    stack[0] = 1
    sp = 1
    ra = rmax[me]
    while sp > 0:
        sp -= 1
        nd = stack[sp]
        reach = max(ra, rmax[nd])
        if not _box_gap2(lo, hi, me, nd, per, L, open3) < reach * reach:
            continue
        if nd >= nl2:
            if cnt == cap:
                cap *= 2
                new = np.empty(cap, dtype=np.int64)
                # an element loop, not a slice assignment: numba compiles the
                # slice copy in ~6 s of the cold start, the loop in ~0
                for q in range(cnt):
                    new[q] = out[q]
                out = new
            out[cnt] = nd - nl2
            cnt += 1
        else:
            # right child first on the stack: leaves come out in sorted order
            stack[sp] = 2 * nd + 1
            stack[sp + 1] = 2 * nd
            sp += 2
    return out[:cnt]


#: leaves per walk of the candidate search: the leaves under one node
#: GROUP_LEVELS above them walk the tree once, with that node's box, and each
#: keeps its own candidates from the walk's superset (the same test as a walk
#: of its own at the leaves: the same candidates, in the same order)
GROUP_LEVELS = 4


def _group_levels(nl2):
    """:data:`GROUP_LEVELS`, fewer where the tree is not that deep."""
    gl = GROUP_LEVELS
    while gl > 0 and (nl2 >> gl) == 0:
        gl -= 1
    return gl


def _leaf_candidates(leaf, group, sup, lo, hi, rmax, nl2, per, L, open3):
    """The candidates of ``leaf`` (those of :func:`_candidates` for the leaf
    itself) from ``sup``, the candidates of ``group``, an ancestor node."""
    if group == nl2 + leaf:
        return sup
    me = nl2 + leaf
    ra = rmax[me]
    out = np.empty(sup.shape[0], dtype=np.int64)
    cnt = 0
    for q in range(sup.shape[0]):
        nd = nl2 + sup[q]
        reach = max(ra, rmax[nd])
        if _box_gap2(lo, hi, me, nd, per, L, open3) < reach * reach:
            out[cnt] = sup[q]
            cnt += 1
    return out[:cnt]


def _leaf_pass(xs, R, lo, hi, nl2, nleaf, leaf_size, rmax, per, L, offsets, nbr, counts, fill,
               leaf0, leaf1):
    """Search of the leaves ``leaf0:leaf1`` (threaded over leaf ranges): the
    general loop, any dimension, periodic axes by minimum image (3D runs
    :func:`_leaf_pass_open3`)."""
    n, d = xs.shape
    gl = _group_levels(nl2)
    group = -1
    sup = np.empty(0, dtype=np.int64)
    for leaf in range(leaf0, leaf1):
        if (nl2 + leaf) >> gl != group:
            group = (nl2 + leaf) >> gl
            sup = _candidates(group, lo, hi, rmax, nl2, per, L, False)
        cand = _leaf_candidates(leaf, group, sup, lo, hi, rmax, nl2, per, L, False)
        for i in range(leaf * leaf_size, min(n, (leaf + 1) * leaf_size)):
            Ri = R[i]
            c = 0
            pos = offsets[i] if fill else 0
            room = offsets[i + 1] - offsets[i] if fill else 0
            for ci in range(cand.shape[0]):
                node = nl2 + cand[ci]
                # skip a leaf whose box lies beyond reach of this particle
                reach = max(Ri, rmax[node])
                s = 0.0
                for k in range(d):
                    g = _gap(xs[i, k], xs[i, k], lo[node, k], hi[node, k], per[k], L[k])
                    s += g * g
                if not s < reach * reach:
                    continue
                j0 = cand[ci] * leaf_size
                j1 = min(n, j0 + leaf_size)
                for j in range(j0, j1):
                    if j == i:
                        continue
                    r2 = 0.0
                    for k in range(d):
                        dx = xs[i, k] - xs[j, k]
                        if per[k]:
                            dx -= L[k] * math.floor(dx / L[k] + 0.5)
                        r2 += dx * dx
                    Rij = max(Ri, R[j])
                    if r2 < Rij * Rij:
                        if fill and c < room:
                            nbr[pos + c] = j
                        c += 1
            counts[i] = c


def _rows_pass(xs, R, lo, hi, nl2, leaf_size, rmax, per, L, rows, offsets, nbr, counts, fill,
               r0, r1):
    """The lists of the particles ``rows[r0:r1]`` only (threaded over ranges of
    ``rows``), each in full (every j, lower and upper, in increasing j), by
    the general loop's test: its leaf's candidates, then the particles of
    those within reach. ``offsets``/``counts`` are indexed by position in
    ``rows``."""
    n, d = xs.shape
    last = -1
    cand = np.empty(0, dtype=np.int64)
    for r in range(r0, r1):
        i = rows[r]
        leaf = i // leaf_size
        if leaf != last:
            cand = _candidates(nl2 + leaf, lo, hi, rmax, nl2, per, L, False)
            last = leaf
        Ri = R[i]
        c = 0
        pos = offsets[r] if fill else 0
        room = offsets[r + 1] - offsets[r] if fill else 0
        for ci in range(cand.shape[0]):
            node = nl2 + cand[ci]
            reach = max(Ri, rmax[node])
            s = 0.0
            for k in range(d):
                g = _gap(xs[i, k], xs[i, k], lo[node, k], hi[node, k], per[k], L[k])
                s += g * g
            if not s < reach * reach:
                continue
            j0 = cand[ci] * leaf_size
            j1 = min(n, j0 + leaf_size)
            for j in range(j0, j1):
                if j == i:
                    continue
                r2 = 0.0
                for k in range(d):
                    dx = xs[i, k] - xs[j, k]
                    if per[k]:
                        # (positions inside the box: |dx| < L, one image off)
                        if dx >= 0.5 * L[k]:
                            dx -= L[k]
                        elif dx < -0.5 * L[k]:
                            dx += L[k]
                    r2 += dx * dx
                Rij = max(Ri, R[j])
                if r2 < Rij * Rij:
                    if fill and c < room:
                        nbr[pos + c] = j
                    c += 1
        counts[r] = c


def _row_alone(X, Y, Z, R, lo, hi, nl2, leaf_size, rmax, per, L, i, nbr, pos, room, noimg):
    """Row ``i`` by the general loop's test (its leaf's candidates, each cut by
    the particle's distance to its box, minimum image per pair): written from
    ``nbr[pos]`` on, up to ``room`` entries; returns the row's count."""
    n = X.shape[0]
    leaf = i // leaf_size
    cand = _candidates(nl2 + leaf, lo, hi, rmax, nl2, per, L, noimg)
    Ri = R[i]
    x0 = X[i]
    x1 = Y[i]
    x2 = Z[i]
    c = 0
    for ci in range(cand.shape[0]):
        node = nl2 + cand[ci]
        reach = max(Ri, rmax[node])
        g0 = _gap(x0, x0, lo[node, 0], hi[node, 0], per[0], L[0])
        g1 = _gap(x1, x1, lo[node, 1], hi[node, 1], per[1], L[1])
        g2 = _gap(x2, x2, lo[node, 2], hi[node, 2], per[2], L[2])
        if not g0 * g0 + g1 * g1 + g2 * g2 < reach * reach:
            continue
        j0 = cand[ci] * leaf_size
        j1 = min(n, j0 + leaf_size)
        for j in range(j0, j1):
            if j == i:
                continue
            d0 = x0 - X[j]
            d1 = x1 - Y[j]
            d2 = x2 - Z[j]
            if not noimg:
                if per[0]:
                    if d0 >= 0.5 * L[0]:
                        d0 -= L[0]
                    elif d0 < -0.5 * L[0]:
                        d0 += L[0]
                if per[1]:
                    if d1 >= 0.5 * L[1]:
                        d1 -= L[1]
                    elif d1 < -0.5 * L[1]:
                        d1 += L[1]
                if per[2]:
                    if d2 >= 0.5 * L[2]:
                        d2 -= L[2]
                    elif d2 < -0.5 * L[2]:
                        d2 += L[2]
            Rij = max(Ri, R[j])
            if d0 * d0 + d1 * d1 + d2 * d2 < Rij * Rij:
                if c < room:
                    nbr[pos + c] = j
                c += 1
    return c


#: rows of one group below which :func:`_rows_pass3` searches each on its own
FEW_ROWS = 4

#: levels above the leaves of the node whose rows share one walk and one copy
#: of candidates in the rows' 3D search (:func:`_rows_pass3`)
ROW_GROUP_LEVELS = 3


def _row_group_levels(nl2):
    """:data:`ROW_GROUP_LEVELS`, fewer where the tree is not that deep."""
    gl = ROW_GROUP_LEVELS
    while gl > 0 and (nl2 >> gl) == 0:
        gl -= 1
    return gl


def _rows_pass3(X, Y, Z, R, lo, hi, nl2, leaf_size, rmax, per, L, rows, offsets, nbr, counts,
                fill, r0, r1):
    """:func:`_rows_pass` in 3D, the tests as in :func:`_leaf_pass_open3`.
    Active particles cluster (6 to 12 rows per leaf in a Sedov blast at
    48^3): the rows under one node :data:`ROW_GROUP_LEVELS` levels above the
    leaves share one walk of the tree (the candidates of that node's box
    and largest radius) and one copy of the candidates' particles into
    contiguous buffers, shifted onto each periodic image within reach
    (:func:`_image_shifts_axes`). Each row then skips the copied leaves
    whose box lies beyond its reach and tests the others' particles in
    loops without a branch or a minimum image, keeping every j but itself
    in increasing j (the candidates come in leaf order; sorted where a leaf
    has several images). A group with fewer than :data:`FEW_ROWS` rows
    searches each on its own (:func:`_row_alone`): there the walk and the
    copy would cost more than they save. A group whose box lies the largest
    radius inside the periodic box's faces walks and copies without image
    tests (only the direct image can come within reach of it). The rows of
    one leaf test only the copies within reach of that leaf's box and
    largest radius (one pass over
    the group's per leaf: on the Sedov states below a group's candidates
    span 230-300 leaves, and a row tests the particles of ~35). On states
    of a Sedov blast at
    48^3 (2440 to 19592 of 110592 rows), 1.2-1.9x faster than the general
    loop's :func:`_rows_pass` (benchmarks/bench_rows_search.py)."""
    n = X.shape[0]
    cap = 1024
    C, CI, flag, hits = _buffers(cap)
    noimg = not (per[0] or per[1] or per[2])
    shifts = np.zeros((27 * 64, 3))
    nimg = np.empty(64, dtype=np.int64)
    S = np.empty((27 * 64 + 1, 7))
    SQ = np.empty(27 * 64 + 1, dtype=np.uint64)
    ns = 0
    gl = _row_group_levels(nl2)
    last = -1
    group_done = -1
    um = np.uint64(0)
    multi = False
    inner = noimg
    few = np.uint64(0)
    SL = np.empty(64, dtype=np.int64)
    nsl = 0
    leaf_done = -1
    for r in range(r0, r1):
        i = rows[r]
        group = (nl2 + i // leaf_size) >> gl
        if group != last:
            last = group
            # a group with few rows: each searched on its own (the set-up below
            # costs as much as ~10 rows' tests)
            e = r + 1
            while e < r1 and e - r < FEW_ROWS and (nl2 + rows[e] // leaf_size) >> gl == group:
                e += 1
            few = np.uint64(e - r < FEW_ROWS)
        if few:
            counts[r] = _row_alone(X, Y, Z, R, lo, hi, nl2, leaf_size, rmax, per, L, i,
                                   nbr, offsets[r] if fill else 0,
                                   offsets[r + 1] - offsets[r] if fill else 0, noimg)
            continue
        if group != group_done:
            group_done = group
            # one walk of the tree per group of leaves: the candidates of the
            # group's box, which each row then cuts by its own distance
            me = group
            # a group whose box lies at least the largest radius inside the
            # faces of the periodic box (the particles' box shifted by L): no
            # image but the direct one comes within reach of it, so the walk
            # and the copies need no image test (the same candidates, the same
            # copies: a blast away from the faces)
            inner = noimg
            if not noimg:
                inner = True
                for k in range(3):
                    if per[k] and (lo[1, k] + L[k] - hi[me, k] < rmax[1]
                                   or lo[me, k] - hi[1, k] + L[k] < rmax[1]):
                        inner = False
            cand = _candidates(group, lo, hi, rmax, nl2, per, L, inner)
            nc = cand.shape[0]
            # each candidate's images within reach, found once
            if shifts.shape[0] < 27 * nc:
                shifts = np.zeros((27 * nc, 3))
                nimg = np.empty(nc, dtype=np.int64)
            elif nimg.shape[0] < nc:
                nimg = np.empty(nc, dtype=np.int64)
            m = 0
            multi = False
            for ci in range(nc):
                k = 1
                if not inner:
                    k = _image_shifts_axes(lo, hi, me, nl2 + cand[ci],
                                           max(rmax[me], rmax[nl2 + cand[ci]]), per, L,
                                           shifts[27 * ci:])
                    multi = multi or k > 1
                nimg[ci] = k
                m += k * (min(n, (cand[ci] + 1) * leaf_size) - cand[ci] * leaf_size)
            if m > cap:
                cap = 2 * m
                C, CI, flag, hits = _buffers(cap)
            if S.shape[0] < 27 * nc + 1:
                S = np.empty((27 * nc + 1, 7))
                SQ = np.empty(27 * nc + 1, dtype=np.uint64)
            ns = 0
            q = np.uint64(0)
            for ci in range(nc):
                a = np.uint64(cand[ci] * leaf_size)
                b = np.uint64(min(n, (cand[ci] + 1) * leaf_size))
                for im in range(nimg[ci]):
                    e0 = 0.0
                    e1 = 0.0
                    e2 = 0.0
                    if not inner:
                        e0 = shifts[27 * ci + im, 0]
                        e1 = shifts[27 * ci + im, 1]
                        e2 = shifts[27 * ci + im, 2]
                    for t in range(b - a):
                        C[0, q + t] = X[a + t] + e0
                        C[1, q + t] = Y[a + t] + e1
                        C[2, q + t] = Z[a + t] + e2
                        C[3, q + t] = R[a + t]
                        CI[q + t] = np.int32(a + t)
                    nd = nl2 + cand[ci]
                    S[ns, 0] = lo[nd, 0] + e0
                    S[ns, 1] = hi[nd, 0] + e0
                    S[ns, 2] = lo[nd, 1] + e1
                    S[ns, 3] = hi[nd, 1] + e1
                    S[ns, 4] = lo[nd, 2] + e2
                    S[ns, 5] = hi[nd, 2] + e2
                    S[ns, 6] = rmax[nd]
                    SQ[ns] = q
                    ns += 1
                    q += b - a
            SQ[ns] = q
            um = np.uint64(m)
            leaf_done = -1
        leaf = nl2 + i // leaf_size
        if leaf != leaf_done:
            # the copies within reach of this row's leaf (its box, its largest
            # radius): the rows of a leaf test only these, in the same order
            leaf_done = leaf
            if SL.shape[0] < ns:
                SL = np.empty(ns, dtype=np.int64)
            nsl = 0
            for sg in range(ns):
                g0 = max(S[sg, 0] - hi[leaf, 0], lo[leaf, 0] - S[sg, 1], 0.0)
                g1 = max(S[sg, 2] - hi[leaf, 1], lo[leaf, 1] - S[sg, 3], 0.0)
                g2 = max(S[sg, 4] - hi[leaf, 2], lo[leaf, 2] - S[sg, 5], 0.0)
                reach = max(rmax[leaf], S[sg, 6])
                if g0 * g0 + g1 * g1 + g2 * g2 < reach * reach:
                    SL[nsl] = sg
                    nsl += 1
        x0 = X[i]
        x1 = Y[i]
        x2 = Z[i]
        Ri = R[i]
        ii = np.int32(i)
        c = 0
        for qq in range(nsl):
            sg = SL[qq]
            # skip a copy whose box lies beyond reach of this particle
            g0 = max(S[sg, 0] - x0, x0 - S[sg, 1], 0.0)
            g1 = max(S[sg, 2] - x1, x1 - S[sg, 3], 0.0)
            g2 = max(S[sg, 4] - x2, x2 - S[sg, 5], 0.0)
            reach = max(Ri, S[sg, 6])
            if not g0 * g0 + g1 * g1 + g2 * g2 < reach * reach:
                continue
            for t in range(SQ[sg], SQ[sg + 1]):
                d0 = x0 - C[0, t]
                d1 = x1 - C[1, t]
                d2 = x2 - C[2, t]
                Rij = max(Ri, C[3, t])
                hits[c] = CI[t]
                c += (d0 * d0 + d1 * d1 + d2 * d2 < Rij * Rij) & (CI[t] != ii)
        room = offsets[r + 1] - offsets[r] if fill else 0
        if room > 0:
            if multi:
                _sort_small(hits, c)
            pos = offsets[r]
            for k in range(min(c, room)):
                nbr[pos + k] = hits[k]
        counts[r] = c


def _buffers(cap):
    """Work space of :func:`_leaf_pass_open3` for ``cap`` candidates: their x, y,
    z and R (rows of ``C``), their indices, the test's flags and the hits."""
    return (np.empty((4, cap)), np.empty(cap, dtype=np.int32), np.empty(cap, dtype=np.uint8),
            np.empty(cap + 1, dtype=np.int32))


def _image_shifts(lo, hi, a, b, reach, per, L, out):
    """The periodic images of node ``b``'s box that come within ``reach`` of
    node ``a``'s box: their shift vectors in ``out`` (rows of 3), how many
    (0 to 27; one, the nearest image, unless the boxes span most of the box).
    On an open axis the shift is 0."""
    cnt = 0
    r2 = reach * reach
    for s0 in range(-1, 2):
        if s0 != 0 and not per[0]:
            continue
        for s1 in range(-1, 2):
            if s1 != 0 and not per[1]:
                continue
            for s2 in range(-1, 2):
                if s2 != 0 and not per[2]:
                    continue
                d0 = s0 * L[0]
                d1 = s1 * L[1]
                d2 = s2 * L[2]
                g0 = max(lo[b, 0] + d0 - hi[a, 0], lo[a, 0] - hi[b, 0] - d0, 0.0)
                g1 = max(lo[b, 1] + d1 - hi[a, 1], lo[a, 1] - hi[b, 1] - d1, 0.0)
                g2 = max(lo[b, 2] + d2 - hi[a, 2], lo[a, 2] - hi[b, 2] - d2, 0.0)
                if g0 * g0 + g1 * g1 + g2 * g2 < r2:
                    out[cnt, 0] = d0
                    out[cnt, 1] = d1
                    out[cnt, 2] = d2
                    cnt += 1
    return cnt


def _image_shifts_axes(lo, hi, a, b, reach, per, L, out):
    """:func:`_image_shifts` (the same images, in the same order), testing the
    27 combinations only over the shifts that each axis alone admits (one
    per axis but where the boxes span most of the box): a third of the
    candidate set-up's time in the rows' search went to the 27 tests."""
    r2 = reach * reach
    ok = np.zeros((3, 3), dtype=np.bool_)
    for k in range(3):
        for s in range(-1, 2):
            if s != 0 and not per[k]:
                continue
            d = s * L[k]
            g = max(lo[b, k] + d - hi[a, k], lo[a, k] - hi[b, k] - d, 0.0)
            ok[k, s + 1] = g * g < r2
    cnt = 0
    for s0 in range(-1, 2):
        if not ok[0, s0 + 1]:
            continue
        for s1 in range(-1, 2):
            if not ok[1, s1 + 1]:
                continue
            for s2 in range(-1, 2):
                if not ok[2, s2 + 1]:
                    continue
                d0 = s0 * L[0]
                d1 = s1 * L[1]
                d2 = s2 * L[2]
                g0 = max(lo[b, 0] + d0 - hi[a, 0], lo[a, 0] - hi[b, 0] - d0, 0.0)
                g1 = max(lo[b, 1] + d1 - hi[a, 1], lo[a, 1] - hi[b, 1] - d1, 0.0)
                g2 = max(lo[b, 2] + d2 - hi[a, 2], lo[a, 2] - hi[b, 2] - d2, 0.0)
                if g0 * g0 + g1 * g1 + g2 * g2 < r2:
                    out[cnt, 0] = d0
                    out[cnt, 1] = d1
                    out[cnt, 2] = d2
                    cnt += 1
    return cnt


def _leaf_pass_open3(X, Y, Z, R, lo, hi, nl2, nleaf, leaf_size, rmax, per, L, offsets, nbr,
                     counts, fill, leaf0, leaf1):
    """:func:`_leaf_pass` in 3D, each pair tested once: particle i tests only
    the partners j > i, and lists them (its upper list, in increasing j;
    :func:`_merge` then gives each j its lower list by transposition). Each
    leaf copies the particles of its candidate leaves from itself on (the
    pairs with a lower leaf were found by that leaf) once into contiguous
    buffers, its own first, and each of its particles tests those after
    itself in one loop that vectorises, then keeps the hits in a second loop
    without a branch. ``offsets``/``counts`` here are those of the upper
    lists.

    Periodic axes: each candidate leaf is copied shifted onto its periodic
    image nearest the leaf (:func:`_image_shifts`), so that the test needs
    no minimum image per pair; where several images of one leaf come within
    reach (boxes spanning most of the periodic box: few particles), each is
    copied, the copies of the leaf itself tested against j > i too, and the
    hits put back in increasing j (a pair lies within reach in one image at
    most, the radii being below half the box)."""
    n = X.shape[0]
    cap = 1024
    C, CI, flag, hits = _buffers(cap)
    noimg = not (per[0] or per[1] or per[2])
    shifts = np.zeros((27, 3))
    gl = _group_levels(nl2)
    group = -1
    sup = np.empty(0, dtype=np.int64)
    for leaf in range(leaf0, leaf1):
        if (nl2 + leaf) >> gl != group:
            group = (nl2 + leaf) >> gl
            sup = _candidates(group, lo, hi, rmax, nl2, per, L, noimg)
        cand = _leaf_candidates(leaf, group, sup, lo, hi, rmax, nl2, per, L, noimg)
        s0 = leaf * leaf_size
        s1 = min(n, s0 + leaf_size)
        me = nl2 + leaf
        # the images of each candidate leaf (one, unshifted, without periodic axes)
        m = 0
        own = False
        multi = False
        for ci in range(cand.shape[0]):
            if cand[ci] >= leaf:
                k = 1
                if not noimg:
                    k = _image_shifts(lo, hi, me, nl2 + cand[ci],
                                      max(rmax[me], rmax[nl2 + cand[ci]]), per, L, shifts)
                    multi = multi or k > 1
                m += k * (min(n, (cand[ci] + 1) * leaf_size) - cand[ci] * leaf_size)
                own = own or cand[ci] == leaf
        if m > cap:
            cap = 2 * m
            C, CI, flag, hits = _buffers(cap)
        q = np.uint64(0)
        for ci in range(cand.shape[0]):
            if cand[ci] < leaf:
                continue
            # unsigned offsets (no negative-index wrap-around): the copies
            # take about a third less time
            a = np.uint64(cand[ci] * leaf_size)
            b = np.uint64(min(n, (cand[ci] + 1) * leaf_size))
            k = 1
            if not noimg:
                k = _image_shifts(lo, hi, me, nl2 + cand[ci],
                                  max(rmax[me], rmax[nl2 + cand[ci]]), per, L, shifts)
            for im in range(k):
                if noimg:
                    for t in range(b - a):
                        C[0, q + t] = X[a + t]
                        C[1, q + t] = Y[a + t]
                        C[2, q + t] = Z[a + t]
                        C[3, q + t] = R[a + t]
                        CI[q + t] = np.int32(a + t)
                else:
                    e0 = shifts[im, 0]
                    e1 = shifts[im, 1]
                    e2 = shifts[im, 2]
                    for t in range(b - a):
                        C[0, q + t] = X[a + t] + e0
                        C[1, q + t] = Y[a + t] + e1
                        C[2, q + t] = Z[a + t] + e2
                        C[3, q + t] = R[a + t]
                        CI[q + t] = np.int32(a + t)
                q += b - a
        um = np.uint64(m)
        for i in range(s0, s1):
            x0 = X[i]
            x1 = Y[i]
            x2 = Z[i]
            Ri = R[i]
            room = offsets[i + 1] - offsets[i] if fill else 0
            if multi:
                # several images of a leaf (its own among them, maybe): every
                # copy tested, against j > i
                ii = np.int32(i)
                for t in range(um):
                    d0 = x0 - C[0, t]
                    d1 = x1 - C[1, t]
                    d2 = x2 - C[2, t]
                    Rij = max(Ri, C[3, t])
                    flag[t] = (d0 * d0 + d1 * d1 + d2 * d2 < Rij * Rij) & (CI[t] > ii)
                t0 = np.uint64(0)
            else:
                # the candidates ascend in j, the own leaf first (candidates come out
                # in leaf order): those after i are the partners j > i
                t0 = np.uint64(i - s0 + 1) if own else np.uint64(0)
                for t in range(t0, um):
                    d0 = x0 - C[0, t]
                    d1 = x1 - C[1, t]
                    d2 = x2 - C[2, t]
                    Rij = max(Ri, C[3, t])
                    flag[t] = d0 * d0 + d1 * d1 + d2 * d2 < Rij * Rij
            c = 0
            if room > 0:
                for t in range(t0, um):
                    hits[c] = CI[t]
                    c += flag[t]
                if multi:
                    _sort_small(hits, c)
                pos = offsets[i]
                for k in range(min(c, room)):
                    nbr[pos + k] = hits[k]
            else:
                for t in range(t0, um):
                    c += flag[t]
            counts[i] = c


def _sort_small(a, c):
    """Insertion sort of ``a[:c]`` in place (a few hits, rarely out of order)."""
    for p in range(1, c):
        v = a[p]
        q = p - 1
        while q >= 0 and a[q] > v:
            a[q + 1] = a[q]
            q -= 1
        a[q + 1] = v


def _lower_counts(up_off, up_nbr, up_cnt, bounds, low, c0, c1):
    """``low[c, j]``: how many particles i < j of chunk ``c`` (``bounds[c] <= i
    < bounds[c + 1]``) list j in their upper lists, for chunks ``c0:c1``."""
    n = up_cnt.shape[0]
    for c in range(c0, c1):
        row = low[c]
        for j in range(n):
            row[j] = 0
        for i in range(bounds[c], bounds[c + 1]):
            # unsigned indices (no negative-index wrap-around): with those in
            # _merge, the transposition takes half the time (0.39 -> 0.18 ms
            # on the default collision's state at t = 25)
            a = np.uint64(up_off[i])
            for k in range(np.uint64(up_cnt[i])):
                row[np.uint64(up_nbr[a + k])] += 1


def _lower_starts(up_cnt, low, offsets):
    """The final lists' ``offsets`` from the upper and per-chunk lower counts,
    and ``low[c, j]`` turned into where chunk c's entries of row j start:
    after the earlier chunks' (so that each lower list ascends)."""
    nc, n = low.shape
    offsets[0] = 0
    for j in range(n):
        s = offsets[j]
        for c in range(nc):
            k = low[c, j]
            low[c, j] = s
            s += k
        offsets[j + 1] = s + up_cnt[j]


def _merge(up_off, up_nbr, up_cnt, offsets, start, bounds, nbr, c0, c1):
    """The symmetric lists from the upper ones, for the particles of chunks
    ``c0:c1``: each row holds its lower list (every i < j that listed j, in
    increasing i) and then its upper list (copied), so that it ascends, as
    the general search's lists do. Chunk c writes its own rows' upper lists
    and, from ``start[c]`` on (:func:`_lower_starts`), its particles'
    entries in the later rows' lower lists: the chunks write disjoint
    entries, and the lists do not depend on the chunks."""
    for c in range(c0, c1):
        st = start[c]
        for i in range(bounds[c], bounds[c + 1]):
            a = np.uint64(up_off[i])
            b = np.uint64(offsets[i + 1] - up_cnt[i])
            m = np.uint64(up_cnt[i])
            for k in range(m):
                nbr[b + k] = up_nbr[a + k]
            ii = np.int32(i)
            for k in range(m):
                j = np.uint64(up_nbr[a + k])
                nbr[np.uint64(st[j])] = ii
                st[j] += 1


def _compact(cap_offsets, nbr_cap, offsets, nbr):
    """Copy each particle's entries from the search's room to the final list
    (unsigned indices: the copy vectorises)."""
    n = offsets.shape[0] - 1
    for i in range(n):
        a = np.uint64(cap_offsets[i])
        b = np.uint64(offsets[i])
        for k in range(np.uint64(offsets[i + 1] - offsets[i])):
            nbr[b + k] = nbr_cap[a + k]


def _max_displacement(x, x0, per, L):
    n, d = x.shape
    best = 0.0
    for i in range(n):
        s = 0.0
        for k in range(d):
            dx = x[i, k] - x0[i, k]
            # (the minimum image is dx itself within a quarter box: skipped)
            if per[k] and abs(dx) >= 0.25 * L[k]:
                dx -= L[k] * math.floor(dx / L[k] + 0.5)
            s += dx * dx
        best = max(best, s)
    return math.sqrt(best)


def _wrap_inside(x, lo, L, per, out, bad, i0, i1):
    """``out = lo + (x - lo)`` on the periodic axes (``x`` on the others), the
    arithmetic of :meth:`sphkit.pairs.Box.wrap` where every position lies
    inside the box, in one pass over the rows ``i0:i1``; ``bad[0]`` set
    (``out`` unfinished) at the first that does not (or is NaN)."""
    d = x.shape[1]
    for i in range(i0, i1):
        for k in range(d):
            if per[k]:
                t = x[i, k] - lo[k]
                if not (t >= 0.0 and t < L[k]):
                    bad[0] = True
                    return
                out[i, k] = lo[k] + t
            else:
                out[i, k] = x[i, k]


def _mark_partners(offsets, nbr, rs, need, r0, r1):
    """``need`` True at the rows ``rs[r0:r1]`` and at every entry of their
    lists (threads marking the same particle write the same value)."""
    for r in range(r0, r1):
        i = rs[r]
        need[i] = True
        for k in range(offsets[i], offsets[i + 1]):
            need[nbr[k]] = True


def _splice(off, nbr, take, sub_off, sub_nbr, new_off, out, i0, i1):
    for i in range(i0, i1):
        dst = new_off[i]
        if take[i]:
            a = sub_off[i]
            for k in range(sub_off[i + 1] - a):
                out[dst + k] = sub_nbr[a + k]
        else:
            a = off[i]
            for k in range(off[i + 1] - a):
                out[dst + k] = nbr[a + k]


def _pick(src, a_off, a_nbr, b_off, b_nbr, c_off, c_nbr, new_off, out, i0, i1):
    """Row i of ``out`` from list a, b or c (``src[i]`` 0, 1 or 2; -1: empty)."""
    for i in range(i0, i1):
        w = src[i]
        if w < 0:
            continue
        dst = new_off[i]
        if w == 0:
            a = a_off[i]
            for k in range(a_off[i + 1] - a):
                out[dst + k] = a_nbr[a + k]
        elif w == 1:
            a = b_off[i]
            for k in range(b_off[i + 1] - a):
                out[dst + k] = b_nbr[a + k]
        else:
            a = c_off[i]
            for k in range(c_off[i + 1] - a):
                out[dst + k] = c_nbr[a + k]


_K = None


def _compiled():
    """numba versions of the loops, compiled once (cached on disk)."""
    global _K
    if _K is None:
        import types

        import numba

        thr = numba.njit(cache=True, nogil=True)
        ser = numba.njit(cache=True)
        global _gap, _box_gap2, _candidates, _leaf_candidates, _group_levels, _buffers
        global _row_group_levels, _row_alone
        global _image_shifts, _sort_small, _image_shifts_axes
        _image_shifts = ser(_image_shifts)
        _image_shifts_axes = ser(_image_shifts_axes)
        _sort_small = ser(_sort_small)
        _gap = ser(_gap)
        _box_gap2 = ser(_box_gap2)
        _candidates = ser(_candidates)
        _leaf_candidates = ser(_leaf_candidates)
        _group_levels = ser(_group_levels)
        _row_group_levels = ser(_row_group_levels)
        _row_alone = ser(_row_alone)
        _buffers = ser(_buffers)
        # the search (sphkit._threads, over leaf ranges) and the 3D
        # search's transposition (over chunks of particles) are threaded, and so
        # are the wrap and the partners' marks from 20 000 particles
        # (sphkit._threads.threads_for); the other O(N) helpers run serially,
        # which costs milliseconds at 10^6 particles
        _K = types.SimpleNamespace(keys=ser(_morton_keys), boxes=ser(_leaf_boxes),
                                   mark=thr(_mark_partners),
                                   wrap=thr(_wrap_inside),
                                   leaf_pass=thr(_leaf_pass),
                                   leaf_pass3=thr(_leaf_pass_open3), disp=ser(_max_displacement),
                                   rows_pass=thr(_rows_pass),
                                   rows_pass3=thr(_rows_pass3), pick=thr(_pick), splice=thr(_splice),
                                   compact=ser(_compact), lower=thr(_lower_counts),
                                   starts=ser(_lower_starts), merge=thr(_merge))
    return _K


def morton_order(x, box=None):
    """Permutation that sorts positions ``x`` (N, dim) along the Morton curve."""
    k = _compiled()
    n, d = x.shape
    bits = 63 // d if d > 1 else 62
    if box is not None:
        lo = np.array(box.lo, dtype=float)
        side = float(np.max(box.length))
        lo = np.where(box.periodic, lo, x.min(axis=0))
        side = max(side, float((x.max(axis=0) - lo).max()))
    else:
        lo = x.min(axis=0)
        side = float((x.max(axis=0) - lo).max())
    if not side > 0:
        side = 1.0
    scale = (1 << bits) / (side * (1.0 + 1e-12))
    keys = k.keys(x, lo, scale, bits)
    return np.argsort(keys, kind="stable")


def max_displacement(x, x0, per, L) -> float:
    """Largest (minimum-image) distance between ``x`` and ``x0``."""
    if x.shape[0] == 0:
        return 0.0
    return float(_compiled().disp(x, x0, per, L))


def wrap(box, x) -> np.ndarray:
    """:meth:`sphkit.pairs.Box.wrap` (the same arithmetic, bit for bit), in one
    compiled pass where every position lies inside the box (the usual case),
    where numpy's column by column costs ~1 ms at 10^5 particles."""
    x = np.asarray(x, dtype=float)
    if x.ndim == 2 and x.shape[0]:
        out = np.empty_like(x, order="C")
        per = np.array(box.periodic, dtype=np.bool_)
        bad = np.zeros(1, dtype=np.bool_)
        n = x.shape[0]
        run(_compiled().wrap, n, np.ascontiguousarray(x), np.array(box.lo, dtype=float),
            np.array(box.length, dtype=float), per, out, bad, nthreads=threads_for(n))
        if not bad[0]:
            return out
    return box.wrap(x)


def partners(lists, rs) -> np.ndarray:
    """The rows ``rs`` (sorted positions) and every particle in their lists,
    as increasing sorted positions."""
    need = np.zeros(lists.offsets.size - 1, dtype=np.bool_)
    rs = np.ascontiguousarray(rs, dtype=np.int64)
    # (the work is the rows' entries, tens a row: threaded from ~600 rows)
    run(_compiled().mark, rs.size, lists.offsets, lists.nbr, rs, need,
        nthreads=threads_for(32 * rs.size))
    return np.flatnonzero(need)


def splice_rows(lists, sub, take):
    """``lists`` with the rows where ``take`` (bool, by sorted position) taken
    from ``sub`` (a :func:`build_lists` result with ``rows=``), the others
    kept; radii from ``sub`` (those of the search that built the new rows)."""
    off = lists.offsets
    counts = np.where(take, np.diff(sub.offsets), np.diff(off))
    new_off = np.zeros(off.size, dtype=np.int64)
    np.cumsum(counts, out=new_off[1:])
    out = np.empty(int(new_off[-1]), dtype=np.int32)
    # (threaded over ranges of rows: each row's copy is its own)
    run(_compiled().splice, off.size - 1, off, lists.nbr, take, sub.offsets, sub.nbr, new_off,
        out, cost=new_off)
    return NeighbourLists(new_off, out, sub.R, lists.x0)


def pick_rows(src, a, b, c, R):
    """Lists whose row i is row i of ``a``, ``b`` or ``c`` (``src[i]`` 0, 1 or
    2, int8 by sorted position) and empty where ``src[i]`` is -1: the rows a
    pass reads, gathered from the lists that hold them, in O(N) plus the
    rows' entries (:func:`splice_rows` copies every row); radii ``R``."""
    counts = np.zeros(src.size, dtype=np.int64)
    for w, lst in enumerate((a, b, c)):
        if lst is not None:
            sel = src == w
            counts[sel] = (lst.offsets[1:] - lst.offsets[:-1])[sel]
    new_off = np.zeros(src.size + 1, dtype=np.int64)
    np.cumsum(counts, out=new_off[1:])
    out = np.empty(int(new_off[-1]), dtype=np.int32)
    empty = (np.zeros(src.size + 1, dtype=np.int64), np.zeros(0, dtype=np.int32))
    args = []
    for lst in (a, b, c):
        args += [lst.offsets, lst.nbr] if lst is not None else list(empty)
    run(_compiled().pick, src.size, src, *args, new_off, out, cost=new_off)
    return NeighbourLists(new_off, out, R, (a if a is not None else c).x0)


class NeighbourLists:
    """Per-particle neighbour lists of sorted particles (CSR, int32)."""

    __slots__ = ("offsets", "nbr", "R", "x0")

    def __init__(self, offsets, nbr, R, x0):
        self.offsets, self.nbr, self.R, self.x0 = offsets, nbr, R, x0

    @property
    def nbytes(self) -> int:
        return self.offsets.nbytes + self.nbr.nbytes + self.R.nbytes + self.x0.nbytes

    def __len__(self) -> int:
        return self.nbr.size


def build_lists(xs, R, per, L, leaf_size: int = 16, guess=None,
                nthreads: int | None = None, rows=None) -> NeighbourLists:
    """All ``j != i`` with ``r_ij < max(R_i, R_j)`` for sorted positions ``xs``.

    With ``guess`` (an upper estimate of each particle's count, e.g. from the
    previous build in the same order) the search runs once into that room
    and is compacted; only if some particle does not fit is it run again,
    into a room sized by the counts of that first pass (which counts every
    row in full). Without it, one pass counts and a second fills. The
    3D search fills upper lists (j > i) into the room, which
    :func:`_merge` turns into the final lists; without a guess its room is
    sized exactly, half the final lists' length.

    Parameters
    ----------
    xs : (N, dim) array
        Positions, already in Morton order (:func:`morton_order`) and inside
        the box on periodic axes.
    R : (N,) array
        Search radius of each particle.
    per : (dim,) bool array
        Periodic axes.
    L : (dim,) array
        Box lengths (ignored on open axes).
    nthreads : int or None
        Threads of the search (default :func:`sphkit._threads.threads`).
    rows : int array or None
        Search the lists of these particles only (indices into ``xs``,
        increasing; e.g. the active particles of a step with individual
        timesteps): each of their rows is the row a full build gives (every
        ``j``, with every particle's radius), in the same order; every other
        row is empty. ``guess`` (one count per particle, like ``rows``' own
        full-size array) then sizes a one-pass search of the rows as above.
        The tree is built over all particles, the rows are searched in
        parallel, each on its own.
    """
    k = _compiled()
    n, d = xs.shape
    nt = threads() if nthreads is None else int(nthreads)
    R = np.ascontiguousarray(R, dtype=float)
    nleaf = max(1, (n + leaf_size - 1) // leaf_size)
    nl2 = 1
    while nl2 < nleaf:
        nl2 *= 2
    lo, hi, rmax = k.boxes(xs, R, leaf_size, nleaf, nl2)
    if rows is not None:
        return _build_rows(k, xs, R, per, L, leaf_size, nl2, lo, hi, rmax, rows, nthreads,
                           guess)
    counts = np.zeros(n, dtype=np.int64)
    offsets = np.zeros(n + 1, dtype=np.int64)
    half = d == 3
    if half:
        P = np.ascontiguousarray(xs.T)
        kern, head = k.leaf_pass3, (P[0], P[1], P[2])
    else:
        kern, head = k.leaf_pass, (xs,)

    def search(offs, out, fill, cost=None):
        run(kern, nleaf, *head, R, lo, hi, nl2, nleaf, leaf_size, rmax, per, L, offs, out,
            counts, fill, nthreads=nthreads, cost=cost)

    def finish(room_offsets, room):
        """The final lists from what the search wrote into ``room``."""
        if half:
            # the transposition in one chunk of particles per thread (at most 4:
            # each chunk holds a count per particle), cut by their upper lists'
            # lengths (the lists do not depend on the chunks)
            nc = max(1, min(nt, 4, n // 64))
            up = np.zeros(n + 1, dtype=np.int64)
            np.cumsum(counts, out=up[1:])
            bounds = np.searchsorted(up, up[-1] * np.arange(nc + 1) / nc).astype(np.int64)
            bounds[0], bounds[-1] = 0, n
            low = np.empty((nc, n), dtype=np.int64)
            run(k.lower, nc, room_offsets, room, counts, bounds, low, nthreads=nt)
            k.starts(counts, low, offsets)
            nbr = np.empty(int(offsets[-1]), dtype=np.int32)
            run(k.merge, nc, room_offsets, room, counts, offsets, low, bounds, nbr, nthreads=nt)
        else:
            np.cumsum(counts, out=offsets[1:])
            nbr = np.empty(int(offsets[-1]), dtype=np.int32)
            k.compact(room_offsets, room, offsets, nbr)
        return NeighbourLists(offsets, nbr, R, xs.copy())

    if guess is not None and guess.shape[0] == n:
        # (the 3D search fills upper lists, within the same room)
        cap = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(guess, out=cap[1:])
        room = np.empty(int(cap[-1]), dtype=np.int32)
        # the previous counts also balance the threads' work (by leaf)
        search(cap, room, True, cost=cap[np.minimum(np.arange(nleaf + 1) * leaf_size, n)])
        if np.all(counts <= guess):
            return finish(cap, room)
        del room
        # the pass counted every row in full, also where the room was short:
        # those counts size the second pass exactly (no counting pass)
    else:
        search(offsets, np.zeros(0, dtype=np.int32), False)
    exact = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(counts, out=exact[1:])
    room = np.empty(int(exact[-1]), dtype=np.int32)
    search(exact, room, True)
    if not half:
        return NeighbourLists(exact, room, R, xs.copy())
    return finish(exact, room)


def _build_rows(k, xs, R, per, L, leaf_size, nl2, lo, hi, rmax, rows, nthreads, guess=None):
    """:func:`build_lists` for the particles ``rows`` only (the others' rows empty)."""
    n = xs.shape[0]
    rows = np.asarray(rows)
    if rows.ndim != 1 or (rows.size and (rows.dtype.kind not in "iu" or rows.min() < 0
                                         or rows.max() >= n
                                         or np.any(np.diff(rows) <= 0))):
        from ..errors import ParameterError
        raise ParameterError(f"build_lists: rows = {rows!r}; expected increasing particle "
                             f"indices in [0, {n})")
    rows = rows.astype(np.int64)
    m = rows.size
    counts = np.zeros(m, dtype=np.int64)
    zero = np.zeros(m + 1, dtype=np.int64)
    if xs.shape[1] == 3:
        P = np.ascontiguousarray(xs.T)
        kern, head = k.rows_pass3, (P[0], P[1], P[2])
    else:
        kern, head = k.rows_pass, (xs,)

    def search(offs, out, fill):
        run(kern, m, *head, R, lo, hi, nl2, leaf_size, rmax, per, L, rows, offs, out,
            counts, fill, nthreads=nthreads)

    done = False
    if guess is not None and np.shape(guess) == (n,):
        # one pass into the room of the guess, compacted, where every row fits
        cap = np.zeros(m + 1, dtype=np.int64)
        np.cumsum(np.asarray(guess, dtype=np.int64)[rows], out=cap[1:])
        room = np.empty(int(cap[-1]), dtype=np.int32)
        search(cap, room, True)
        fit = np.minimum(counts, cap[1:] - cap[:-1])
        sub = np.zeros(m + 1, dtype=np.int64)
        np.cumsum(fit, out=sub[1:])
        nbr = np.empty(int(sub[-1]), dtype=np.int32)
        k.compact(cap, room, sub, nbr)
        over = np.flatnonzero(fit < counts)
        if over.size:
            # the rows that did not fit, again into rooms of their counts (from
            # the pass above, which counted every row in full), put in place
            o_cnt = np.zeros(m, dtype=np.int64)
            o_cnt[over] = counts[over]
            o_off = np.zeros(m + 1, dtype=np.int64)
            np.cumsum(o_cnt, out=o_off[1:])
            o_nbr = np.empty(int(o_off[-1]), dtype=np.int32)
            c2 = np.zeros(over.size, dtype=np.int64)
            # (by position in ``over``: o_off there, since the other rows are empty)
            oo = np.append(o_off[over], o_off[-1])
            run(kern, over.size, *head, R, lo, hi, nl2, leaf_size, rmax, per, L,
                rows[over], oo, o_nbr, c2, True, nthreads=nthreads)
            take = np.zeros(m, dtype=np.bool_)
            take[over] = True
            full = np.zeros(m + 1, dtype=np.int64)
            np.cumsum(counts, out=full[1:])
            out = np.empty(int(full[-1]), dtype=np.int32)
            run(k.splice, m, sub, nbr, take, o_off, o_nbr, full, out, nthreads=nthreads)
            sub, nbr = full, out
        done = True
    if not done:
        if guess is None:
            search(zero, np.zeros(0, dtype=np.int32), False)
        # (else the pass above counted every row in full)
        sub = np.zeros(m + 1, dtype=np.int64)
        np.cumsum(counts, out=sub[1:])
        nbr = np.empty(int(sub[-1]), dtype=np.int32)
        search(sub, nbr, True)
    per_row = np.zeros(n, dtype=np.int64)
    per_row[rows] = counts
    offsets = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(per_row, out=offsets[1:])
    return NeighbourLists(offsets, nbr, R, xs.copy())
