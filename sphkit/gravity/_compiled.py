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

__all__ = ["pair_softening", "pair_gravity", "pair_gravity_select", "direct_sum", "FASTMATH"]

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
def pair_gravity(r2, hi, hj):
    """``(f/r, phi)`` per unit G m_j of one pair: Newtonian beyond 2 max(h_i, h_j),
    else the mean of the two particles' softened kernels (symmetric in i, j)."""
    hm = 2.0 * max(hi, hj)
    r = math.sqrt(r2)
    if r2 >= hm * hm:
        inv_r = 1.0 / r
        return inv_r * inv_r * inv_r, -inv_r
    f1, p1 = pair_softening(r, hi)
    f2, p2 = pair_softening(r, hj)
    return 0.5 * (f1 + f2), 0.5 * (p1 + p2)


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
    """:func:`pair_gravity` without branches, given also 1/h of both particles.

    For loops over lists where many pairs are softened (the tree's near
    leaves): there a vectorised loop that evaluates every piece beats one
    that branches (0.56 against 0.90 s for a 10^5 tree walk, measured);
    where nearly every pair is Newtonian (the direct sum) the branch wins.
    Exactly Newtonian beyond 2 max(h_i, h_j) (the mean of two equal values
    is that value).
    """
    r = math.sqrt(r2)
    inv_r = 1.0 / r
    f1, p1 = _softened(r, inv_r, hi, ihi)
    f2, p2 = _softened(r, inv_r, hj, ihj)
    return 0.5 * (f1 + f2), 0.5 * (p1 + p2)


# reassociation and FMA contraction let the j-sum vectorise (1.5x measured); no
# finite-math assumptions. Each target's sum is still one fixed sequence of
# operations, so results do not depend on the thread count.
@numba.njit(cache=True, parallel=True, error_model="numpy", fastmath=set(FASTMATH))
def direct_sum(xs, ms, hs):
    """Per unit G: acceleration (N, 3) and potential (N,) over all pairs j != i.

    Gathered per target with the symmetrised softening (mean of the two
    particles' kernels), so each pair force is the same number seen from
    either side: momentum and angular momentum are conserved to round-off.
    Results do not depend on the thread count.
    """
    n = ms.shape[0]
    acc = np.empty((n, 3))
    pot = np.empty(n)
    for i in numba.prange(n):
        xi = xs[i, 0]
        yi = xs[i, 1]
        zi = xs[i, 2]
        hi = hs[i]
        ax = 0.0
        ay = 0.0
        az = 0.0
        ph = 0.0
        for j in range(n):
            dx = xi - xs[j, 0]
            dy = yi - xs[j, 1]
            dz = zi - xs[j, 2]
            fr, phi = pair_gravity(dx * dx + dy * dy + dz * dz, hi, hs[j])
            mj = ms[j] if j != i else 0.0   # the self-pair adds nothing
            fm = mj * fr
            ax -= fm * dx
            ay -= fm * dy
            az -= fm * dz
            ph += mj * phi
        acc[i, 0] = ax
        acc[i, 1] = ay
        acc[i, 2] = az
        pot[i] = ph
    return acc, pot
