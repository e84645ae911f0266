"""Compiled (numba) inner loop of the adaptive-h density solve, for built-in kernels.

The plain-numpy path in :mod:`sphkit.smoothing` is the reference and works for
any :class:`~sphkit.kernels.Kernel` subclass; this module repeats its
per-particle Newton-Raphson iteration exactly (same bracketing, step limits
and convergence test) in a compiled loop for the kernels sphkit ships. numba
is imported on first use only, and its compiled code is cached on disk, so a
process pays the compilation once per installation.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["kernel_code", "density_solve", "available"]

# kernel codes understood by the compiled loop
_CUBIC, _W2_1D, _W2, _W4_1D, _W4, _QUINTIC = range(6)
_SOLVER = None


def kernel_code(kernel) -> int:
    """Code of a built-in kernel for the compiled loop, or -1 (use numpy).

    Only the exact built-in classes qualify: a subclass may override ``f``.
    """
    from .kernels import CubicSpline, QuinticSpline, WendlandC2, WendlandC4

    t = type(kernel)
    if t is CubicSpline:
        return _CUBIC
    if t is WendlandC2:
        return _W2_1D if kernel.dim == 1 else _W2
    if t is WendlandC4:
        return _W4_1D if kernel.dim == 1 else _W4
    if t is QuinticSpline:
        return _QUINTIC
    return -1


def available() -> bool:
    """True if numba can be imported."""
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


def _f_df(code, q):
    """(f, df/dq) of the built-in kernels, scalar; mirrors sphkit.kernels."""
    if code == 0:
        t2 = max(2.0 - q, 0.0)
        t1 = max(1.0 - q, 0.0)
        return t2 * t2 * t2 / 6.0 - (2.0 / 3.0) * t1 * t1 * t1, -0.5 * t2 * t2 + 2.0 * t1 * t1
    if code == 5:
        a, b, c = max(3.0 - q, 0.0), max(2.0 - q, 0.0), max(1.0 - q, 0.0)
        return (a**5 - 6.0 * b**5 + 15.0 * c**5,
                -5.0 * (a**4 - 6.0 * b**4 + 15.0 * c**4))
    s = min(max(q / 2.0, 0.0), 1.0)
    if code == 1:
        return (1 - s)**3 * (1 + 3 * s), 0.5 * (-12.0 * s * (1 - s)**2)
    if code == 2:
        return (1 - s)**4 * (1 + 4 * s), 0.5 * (-20.0 * s * (1 - s)**3)
    if code == 3:
        return (1 - s)**5 * (1 + 5 * s + 8 * s * s), 0.5 * (-14.0 * s * (1 + 4 * s) * (1 - s)**4)
    return ((1 - s)**6 * (1 + 6 * s + 35.0 / 3.0 * s * s),
            0.5 * (-56.0 / 3.0 * s * (1 + 5 * s) * (1 - s)**5))


def _sums(code, sigma, support, d, offsets, nbr, r, m, i, hh):
    """rho_i and d rho_i / d h_i at smoothing length ``hh`` (self term included)."""
    norm = sigma / hh**d
    f0, _ = _f_df(code, 0.0)
    rho = m[i] * norm * f0
    drho = -m[i] * norm / hh * (d * f0)
    for k in range(offsets[i], offsets[i + 1]):
        q = r[k] / hh
        if q < support:
            fq, dfq = _f_df(code, q)
            mj = m[nbr[k]]
            rho += mj * norm * fq
            drho -= mj * norm / hh * (d * fq + q * dfq)
    return rho, drho


def _solve(code, sigma, support, d, offsets, nbr, r, m, h0, h_search, eta, tol, max_iter,
           h_min, h_max, h_out, rho_out, drho_out, active_out, overflow_out):
    n = m.size
    for i in range(n):
        hh = h0[i]
        lo, hi = h_min, h_max
        active = True
        rho = 0.0
        drho = 0.0
        for _ in range(max_iter):
            rho, drho = _sums(code, sigma, support, d, offsets, nbr, r, m, i, hh)
            rho_h = m[i] * (eta / hh)**d
            f = rho - rho_h
            df = drho + d * rho_h / hh
            if f < 0:
                lo = max(lo, hh)
            if f > 0:
                hi = min(hi, hh)
            hn = hh - f / df if df != 0.0 else math.nan
            if hn == hn:
                hn = min(max(hn, 0.5 * hh), 2.0 * hh)
            small = abs(hn - hh) <= tol * hh
            out = (hn <= lo or hn >= hi) and not small
            if hn != hn or out or df <= 0:
                hn = 0.5 * (lo + hi) if math.isfinite(hi) else 2.0 * hh
            hn = min(max(hn, h_min), h_max)
            if not abs(hn - hh) > tol * hh:
                active = False
                break
            hh = hn
            if hh > h_search[i]:
                overflow_out[i] = True
                break
        else:
            # not converged: sums at the final h, as the numpy path does
            rho, drho = _sums(code, sigma, support, d, offsets, nbr, r, m, i, hh)
        h_out[i] = hh
        rho_out[i] = rho
        drho_out[i] = drho
        active_out[i] = active


def _compiled():
    global _SOLVER, _f_df, _sums
    if _SOLVER is None:
        import numba

        # _solve and _sums look their helpers up in this module's globals
        # when they compile
        _f_df = numba.njit(cache=True)(_f_df)
        _sums = numba.njit(cache=True)(_sums)
        _SOLVER = numba.njit(cache=True)(_solve)
    return _SOLVER


def density_solve(code, kernel, pairs, m, h, h_search, eta, tol, max_iter, h_min, h_max):
    """Per-particle h-rho solve over the pair list; returns h, rho, drho/dh, active, overflow."""
    n = m.size
    i = np.concatenate([pairs.i, pairs.j])
    j = np.concatenate([pairs.j, pairs.i])
    r = np.concatenate([pairs.r, pairs.r])
    order = np.argsort(i, kind="stable")
    nbr, rr = j[order].astype(np.int64), r[order]
    offsets = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(i, minlength=n), out=offsets[1:])
    h_out = np.empty(n)
    rho = np.empty(n)
    drho = np.empty(n)
    active = np.zeros(n, dtype=np.bool_)
    overflow = np.zeros(n, dtype=np.bool_)
    _compiled()(code, float(kernel.sigma()), float(kernel.support), int(kernel.dim), offsets,
                nbr, rr, np.ascontiguousarray(m, dtype=float), np.ascontiguousarray(h, float),
                np.ascontiguousarray(h_search, float), float(eta), float(tol), int(max_iter),
                float(h_min), float(h_max), h_out, rho, drho, active, overflow)
    return h_out, rho, drho, active, overflow
