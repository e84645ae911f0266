"""Error norms against a reference solution."""
from __future__ import annotations

import numpy as np

__all__ = ["quadrature_weights", "l1_error"]


def quadrature_weights(x: np.ndarray, m: np.ndarray, rho: np.ndarray) -> np.ndarray:
    """Volume each particle stands for.

    In 1D the particle's own spacing (half the distance between its two
    neighbours, one-sided at the ends), the quadrature used by the PySPH
    peer baseline; in 2D and 3D the SPH volume ``m / rho``.
    """
    x = np.asarray(x)
    if x.ndim == 2 and x.shape[1] > 1:
        return m / rho
    x = x.ravel()
    n = x.size
    if n < 2:
        return m / rho
    order = np.argsort(x, kind="stable")
    xs = x[order]
    dx = np.empty(n)
    dx[1:-1] = 0.5 * (xs[2:] - xs[:-2])
    dx[0] = xs[1] - xs[0]
    dx[-1] = xs[-1] - xs[-2]
    out = np.empty(n)
    out[order] = dx
    return out


def l1_error(f: np.ndarray, f_exact: np.ndarray, weights: np.ndarray) -> float:
    r""":math:`L_1 = \sum_i w_i |f_i - f_{exact}(x_i)|`, over particles where the
    reference is defined (finite); ``nan`` if none is."""
    f = np.asarray(f, dtype=float)
    f_exact = np.asarray(f_exact, dtype=float)
    if f.ndim == 2:  # vectors: the error of the magnitude of the difference
        diff = np.sqrt(np.sum((f - f_exact)**2, axis=1))
        ok = np.all(np.isfinite(f_exact), axis=1)
    else:
        diff = np.abs(f - f_exact)
        ok = np.isfinite(f_exact)
    if not ok.any():
        return float("nan")
    return float(np.sum(weights[ok] * diff[ok]))
