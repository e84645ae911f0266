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

__all__ = ["pair_softening", "pair_gravity", "direct_sum"]

_jit = numba.njit(cache=True)
_inner = _jit(_soft._inner)
_outer = _jit(_soft._outer)
# the same function, resolving its helpers (_inner, _outer) in this module's
# compiled namespace instead of the numpy one
pair_softening = _jit(types.FunctionType(_soft.pair_softening.__code__, globals(),
                                         "pair_softening"))


@numba.njit(cache=True)
def pair_gravity(r2, hi, hj):
    """``(f/r, phi)`` per unit G m_j of one pair: Newtonian beyond 2 max(h_i, h_j),
    else the mean of the two particles' softened kernels (symmetric in i, j)."""
    hm = 2.0 * max(hi, hj)
    if r2 >= hm * hm:
        inv_r = 1.0 / math.sqrt(r2)
        return inv_r * inv_r * inv_r, -inv_r
    r = math.sqrt(r2)
    f1, p1 = pair_softening(r, hi)
    f2, p2 = pair_softening(r, hj)
    return 0.5 * (f1 + f2), 0.5 * (p1 + p2)


# reassociation and FMA contraction let the j-sum vectorise (1.5x measured); no
# finite-math assumptions. Each target's sum is still one fixed sequence of
# operations, so results do not depend on the thread count.
@numba.njit(cache=True, parallel=True, fastmath={"nsz", "arcp", "contract", "afn", "reassoc"})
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
            if j == i:
                continue
            dx = xi - xs[j, 0]
            dy = yi - xs[j, 1]
            dz = zi - xs[j, 2]
            fr, phi = pair_gravity(dx * dx + dy * dy + dz * dz, hi, hs[j])
            fm = ms[j] * fr
            ax -= fm * dx
            ay -= fm * dy
            az -= fm * dz
            ph += ms[j] * phi
        acc[i, 0] = ax
        acc[i, 1] = ay
        acc[i, 2] = az
        pot[i] = ph
    return acc, pot
