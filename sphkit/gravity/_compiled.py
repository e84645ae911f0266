"""Compiled (numba) gravity loops: the direct sum and the shared softening.

Imported only by a gravity solver that runs compiled, so importing
:mod:`sphkit.gravity` never imports numba. The softening polynomials are
those of :mod:`sphkit.gravity.softening` (their one definition), compiled
here for scalar use; the compiled code is cached on disk.
"""
from __future__ import annotations

import math
import types

import numba
import numpy as np

from . import softening as _soft

__all__ = ["pair_softening", "pair_gravity_select", "candidate_sum", "direct_sum", "FASTMATH"]

#: the fast-math flags of the gravity loops: reassociation and FMA contraction
#: (so that sums over pairs vectorise), no finite-math assumptions
FASTMATH = frozenset({"nsz", "arcp", "contract", "afn", "reassoc"})

_jit = numba.njit(cache=True, error_model="numpy")
_inline = numba.njit(cache=True, error_model="numpy", inline="always")
_inner = _inline(_soft._inner)
_outer = _inline(_soft._outer)
# the same function, resolving its helpers (_inner, _outer) in this module's
# compiled namespace instead of the numpy one
pair_softening = _jit(types.FunctionType(_soft.pair_softening.__code__, globals(),
                                         "pair_softening"))


@_inline
def _softened(r, inv_r, h, ih):
    """``(f/r, phi)`` of :func:`pair_softening` for ``r``, ``1/r``, ``h``, ``1/h``,
    free of branches and divisions: each piece is evaluated and one selected."""
    q = r * ih
    qi = min(q, 1.0)
    qo = min(max(q, 1.0), 2.0)
    iq = h * inv_r if q < 2.0 else 0.5
    fi, pi = _inner(qi)
    fo, po = _outer(qo, iq if q >= 1.0 else 1.0)
    f = (fi if q < 1.0 else fo) * (ih * ih * ih)
    p = (pi if q < 1.0 else po) * ih
    return (f if q < 2.0 else inv_r * inv_r * inv_r), (p if q < 2.0 else -inv_r)


@_inline
def pair_gravity_select(r2, hi, ihi, hj, ihj):
    """``(f/r, phi)`` per unit G m_j of one pair, given h and 1/h of both particles.

    Newtonian beyond 2 max(h_i, h_j), else the mean of the two particles'
    softened kernels (symmetric in i, j). Free of branches: every piece is
    evaluated and one selected, so that loops over many softened pairs (the
    direct sum's and the tree's softened lists) vectorise; for a 10^5 tree
    walk 0.56 s against 0.90 s with a branch per pair, measured. Exactly
    Newtonian beyond 2 max(h_i, h_j) (the mean of two equal values is that
    value).
    """
    r = math.sqrt(r2)
    inv_r = 1.0 / r
    f1, p1 = _softened(r, inv_r, hi, ihi)
    f2, p2 = _softened(r, inv_r, hj, ihj)
    return 0.5 * (f1 + f2), 0.5 * (p1 + p2)


def direct_sum(xs, ms, hs):
    """Per unit G: acceleration (N, 3) and potential (N,) over all pairs j != i.

    Gathered per target with the symmetrised softening (mean of the two
    particles' kernels), so each pair force is the same number seen from
    either side: momentum and angular momentum are conserved to round-off.
    Results do not depend on the thread count.

    Each target sums over every particle with :func:`candidate_sum` (the
    tree's softened candidates use the same): every pair as Newtonian with
    the softened ones (r < 2 max(h_i, h_j), the self-pair among them) masked
    to zero and flagged, then the flagged pairs, gathered first into
    contiguous buffers, with the branch-free :func:`pair_gravity_select`. On the default collision's 1200 particles
    (8 % of the pairs softened), one thread, measured in one process while
    another job loaded the machine: 9.0-10.5 ms against 19.6-20.5 ms for
    one loop that branches per pair (same results to 3e-15); gathering
    by the flags instead of computing the distances again saved a third. Threaded over blocks of targets
    (:func:`sphkit._threads.run`).
    """
    from .._threads import run
    n = ms.shape[0]
    hs = np.asarray(hs, dtype=float)
    S = np.empty((7, n))            # x, y, z, m, h, 1/h, (2h)^2: candidate_sum's rows
    S[0:3] = xs.T
    S[3] = ms
    S[4] = hs
    S[5] = 1.0 / hs
    S[6] = 4.0 * hs * hs
    acc = np.empty((n, 3))
    pot = np.empty(n)
    run(_direct_blocks, (n + _BLOCK - 1) // _BLOCK, S, np.arange(n), acc, pot)
    return acc, pot


#: targets per task of the direct sum: its buffers are allocated once per block
_BLOCK = 64


@_inline
def candidate_sum(xi, yi, zi, hi, ihi, i, S, ids, ns, near, buf):
    """``(a_x, a_y, a_z, phi)`` per unit G at target ``i`` from ``ns`` candidates.

    ``S`` (7, >= ns) holds the candidates' x, y, z, m, h, 1/h and (2h)^2 in
    rows, ``ids`` their particle indices (the target's own entry adds
    nothing); ``near`` (uint8) and ``buf`` (6, >= ns) are work space. Two
    loops that the compiler vectorises: every candidate as Newtonian, those
    within 2 max(h_i, h_j) masked to zero and flagged; then the flagged ones,
    gathered into ``buf``, with the branch-free :func:`pair_gravity_select`.
    The one evaluation of the direct sum's pairs and of the tree's softened
    candidates.
    """
    h2i = 4.0 * hi * hi
    ax = 0.0
    ay = 0.0
    az = 0.0
    ph = 0.0
    for k in range(ns):
        dx = xi - S[0, k]
        dy = yi - S[1, k]
        dz = zi - S[2, k]
        r2 = dx * dx + dy * dy + dz * dz
        far = r2 >= max(h2i, S[6, k])
        near[k] = 0 if far else 1
        inv_r = 1.0 / math.sqrt(r2 if far else 1.0)
        mi = (S[3, k] if far else 0.0) * inv_r
        c3 = mi * inv_r * inv_r
        ax -= c3 * dx
        ay -= c3 * dy
        az -= c3 * dz
        ph -= mi
    nc = 0
    for k in range(ns):
        if near[k] and ids[k] != i:
            for q in range(6):
                buf[q, nc] = S[q, k]
            nc += 1
    for k in range(nc):
        dx = xi - buf[0, k]
        dy = yi - buf[1, k]
        dz = zi - buf[2, k]
        fr, phi = pair_gravity_select(dx * dx + dy * dy + dz * dz, hi, ihi, buf[4, k], buf[5, k])
        fm = buf[3, k] * fr
        ax -= fm * dx
        ay -= fm * dy
        az -= fm * dz
        ph += buf[3, k] * phi
    return ax, ay, az, ph


# reassociation and FMA contraction let the j-sums vectorise; no finite-math
# assumptions. Each target's sums are still one fixed sequence of operations,
# so results do not depend on the thread count.
@numba.njit(cache=True, nogil=True, error_model="numpy", fastmath=set(FASTMATH))
def _direct_blocks(S, ids, acc, pot, b0, b1):
    """The targets of blocks ``b0:b1`` of :func:`direct_sum`: every particle a candidate."""
    n = S.shape[1]
    block = _BLOCK
    for b in range(b0, b1):
        buf = np.empty((6, n))       # softened partners of one target
        near = np.empty(n, dtype=np.uint8)
        for i in range(b * block, min(n, (b + 1) * block)):
            ax, ay, az, ph = candidate_sum(S[0, i], S[1, i], S[2, i], S[4, i], S[5, i], i, S,
                                           ids, n, near, buf)
            acc[i, 0] = ax
            acc[i, 1] = ay
            acc[i, 2] = az
            pot[i] = ph
