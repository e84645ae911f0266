"""Reordering per-particle arrays, compiled: Morton order and back.

The compiled engine and the tree sort the particles along a space-filling
curve and bring their results back to the caller's order, several times a
step. numpy's fancy indexing of an (N, 3) array, a gather (``x[order]``)
or a scatter (``out[order] = a``), reads scattered rows in its row-by-row
path and stalls on each cache miss. The loops here do one pass that reads
in order and writes rows to their places, where the stores do not stall:
about ten times faster at N = 2 x 10^5 with a collision's real order
(benchmarks/README.md, "Timings formerly in docstrings"). A
gather by ``order`` is the scatter by its inverse, which the caller keeps
with the order (:func:`inverse`). The copies are exact, so results are the
same to the bit.

numba is imported, and the loops compiled (or loaded from numba's disk
cache), on the first call: only compiled paths call these. The loops do
not check their indices: ``order`` must be a permutation of
``range(len(a))`` (a Morton sort's argsort), as numpy's indexing would
raise where it is not.
"""
from __future__ import annotations

import numpy as np

from ._threads import run, threads_for

__all__ = ["inverse", "gather", "scatter"]

_KERNEL = None


def _place(a, to, out, i0, i1):
    """``out[to[i]] = a[i]`` for the rows ``i0:i1`` of ``a``."""
    for i in range(i0, i1):
        j = to[i]
        for c in range(a.shape[1]):
            out[j, c] = a[i, c]


def _kernel():
    global _KERNEL
    if _KERNEL is None:
        import numba

        _KERNEL = numba.njit(cache=True, nogil=True, boundscheck=False)(_place)
    return _KERNEL


def inverse(order: np.ndarray) -> np.ndarray:
    """The inverse permutation: ``inverse(order)[order[k]] == k``."""
    inv = np.empty_like(order)
    inv[order] = np.arange(order.size, dtype=order.dtype)
    return inv


def _rows(a, to, dtype):
    a = np.asarray(a, dtype=dtype)
    if a.ndim != 2 or a.shape[0] != to.shape[0]:
        # one value per particle (or an odd shape): numpy's 1D path is as fast
        return None, a
    a = np.ascontiguousarray(a)
    out = np.empty_like(a)
    n = to.shape[0]
    # (each row written once, wherever it goes: the same for any threads)
    run(_kernel(), n, a, to, out, nthreads=threads_for(n))
    return out, a


def gather(a, order: np.ndarray, inv: np.ndarray, dtype=None) -> np.ndarray:
    """``a[order]``, C-contiguous (of ``dtype`` if given), written as the
    scatter by ``inv = inverse(order)``."""
    out, a = _rows(a, inv, dtype)
    return out if out is not None else np.ascontiguousarray(a[order])


def scatter(a, order: np.ndarray) -> np.ndarray:
    """The array ``out`` with ``out[order] = a``: sorted values back in place."""
    out, a = _rows(a, order, None)
    if out is None:
        out = np.empty_like(a)
        out[order] = a
    return out
