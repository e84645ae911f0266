r"""The SPH equations on pair arrays.

Each pair (i < j) is visited once; its contribution is added to i and
subtracted from j, so pairwise forces are antisymmetric by construction and
total momentum is conserved to round-off.

Constant (pair-mean) h, the course report's scheme (Liu & Liu 2003):

.. math::
    \rho_i = \sum_j m_j W(r_{ij}, \bar h_{ij}), \qquad
    \frac{dv_i}{dt} = -\sum_j m_j\Big(\frac{p_i}{\rho_i^2} + \frac{p_j}{\rho_j^2}
        + \Pi_{ij}\Big)\nabla_i W_{ij},\qquad
    \frac{du_i}{dt} = \sum_j m_j\Big(\frac{p_i}{\rho_i^2} + \frac{\Pi_{ij}}{2}\Big)
        v_{ij}\cdot\nabla_i W_{ij}

Variable h with grad-h terms (Springel & Hernquist 2002; Price 2012, eqs.
(35)-(38)) replaces :math:`p_i/\rho_i^2\,\nabla_i W_{ij}` by
:math:`p_i/(\Omega_i\rho_i^2)\,\nabla_i W_{ij}(h_i)` and
:math:`p_j/\rho_j^2\,\nabla_i W_{ij}` by :math:`p_j/(\Omega_j\rho_j^2)\,\nabla_i W_{ij}(h_j)`,
with the viscous term on the mean gradient. Both forms conserve total
energy exactly in the time-continuous limit.
"""
from __future__ import annotations

import numpy as np

from .neighbours import Pairs

__all__ = ["density_sum", "hydro_forces", "pair_mean_h", "pair_sum", "pair_sum_vec",
           "ForceResult"]


def pair_sum(n: int, pairs: Pairs, wi, wj=None):
    """Scatter pair values: ``out[i] += wi``, ``out[j] += wj`` (``wj`` defaults to ``wi``)."""
    out = np.bincount(pairs.i, weights=wi, minlength=n)
    out += np.bincount(pairs.j, weights=wi if wj is None else wj, minlength=n)
    return out


def pair_mean_h(h, pairs: Pairs):
    """:math:`\bar h_{ij} = (h_i + h_j)/2` of every pair (no gathers when all h are equal)."""
    if h.size and h[0] == h.min() == h.max():
        return np.full(len(pairs), float(h[0]))
    return 0.5 * (h[pairs.i] + h[pairs.j])


def density_sum(kernel, pairs: Pairs, m, h):
    r""":math:`\rho_i = m_i W(0, h_i) + \sum_{j\ne i} m_j W(r_{ij}, \bar h_{ij})`."""
    hij = pair_mean_h(h, pairs)
    w = kernel.w(pairs.r, hij)
    return m * kernel.w0(h) + pair_sum(m.size, pairs, m[pairs.j] * w, m[pairs.i] * w)


class ForceResult:
    """Accelerations, energy rates and per-particle signal speeds."""

    __slots__ = ("a", "dudt", "vsig")

    def __init__(self, a, dudt, vsig):
        self.a, self.dudt, self.vsig = a, dudt, vsig


def pair_sum_vec(n, dim, pairs, fi, fj):
    """Scatter pair vectors: ``out[i] += fi``, ``out[j] += fj`` (shape (N, dim))."""
    a = np.empty((n, dim))
    for k in range(dim):
        a[:, k] = (np.bincount(pairs.i, weights=fi[:, k], minlength=n)
                   + np.bincount(pairs.j, weights=fj[:, k], minlength=n))
    return a


def hydro_forces(kernel, pairs: Pairs, v, m, rho, p, c, h, viscosity=None,
                 omega=None) -> ForceResult:
    """Pressure and viscous accelerations and du/dt.

    Parameters
    ----------
    kernel : Kernel
    pairs : Pairs
        From :func:`sphkit.neighbours.find_pairs`.
    v : (N, dim) array
    m, rho, p, c, h : (N,) arrays
        Mass, density, pressure, sound speed, smoothing length.
    viscosity : Viscosity or None
        ``None`` adds no viscous term (and costs nothing).
    omega : (N,) array or None
        Grad-h correction factors; ``None`` selects the constant-h scheme
        with the pair-mean kernel gradient.
    """
    n, dim = v.shape
    i, j, r = pairs.i, pairs.j, pairs.r
    rsafe = np.where(r > 0, r, 1.0)
    e = pairs.dx / rsafe[:, None]                       # unit vector from j to i
    vij = v[i] - v[j]
    vr = np.einsum("pk,pk->p", vij, pairs.dx)
    Pi_ = p / (rho * rho)
    hij = pair_mean_h(h, pairs)
    if omega is None:
        g = kernel.dw_dr(r, hij)                         # grad_i W_ij = g e
        gi = gj = g
        Ai, Aj = Pi_[i], Pi_[j]
    else:
        gi = kernel.dw_dr(r, h[i])
        gj = kernel.dw_dr(r, h[j])
        g = 0.5 * (gi + gj)
        Ai, Aj = Pi_[i] / omega[i], Pi_[j] / omega[j]
    cij = 0.5 * (c[i] + c[j])
    if viscosity is not None:
        visc, vs = viscosity.pi(vr, r * r, hij, 0.5 * (rho[i] + rho[j]), cij)
    else:
        visc, vs = 0.0, cij
    # scalar force factor along e:  a_i -= m_j F e,  a_j += m_i F e
    Fi = Ai * gi
    Fj = Aj * gj
    half_visc = 0.5 * visc * g
    F = Fi + Fj + 2.0 * half_visc
    fe = F[:, None] * e
    mi, mj = m[i], m[j]
    a = pair_sum_vec(n, dim, pairs, -mj[:, None] * fe, mi[:, None] * fe)
    # v_ij . grad_i W_ij = (v_ij . e) g
    ve = vr / rsafe
    dudt = pair_sum(n, pairs, mj * (Fi + half_visc) * ve, mi * (Fj + half_visc) * ve)
    vsig = c.copy()
    if len(pairs):
        np.maximum.at(vsig, i, vs)
        np.maximum.at(vsig, j, vs)
    return ForceResult(a, dudt, vsig)
