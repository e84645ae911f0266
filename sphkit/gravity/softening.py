"""Cubic-spline softened gravity (Price & Monaghan 2007): force, potential, grad-h terms."""
from __future__ import annotations

import math

import numpy as np

from ..hydro import pair_sum, pair_sum_vec

__all__ = ["softened_force", "softened_potential", "softening_gradh", "pair_softening",
           "pair_gravity_select", "far_weight", "BAND"]


def _broadcast(r, h):
    r = np.asarray(r, dtype=float)
    h = np.asarray(h, dtype=float)
    return np.broadcast_arrays(r, h)


def softened_force(r, h):
    r"""Softened force magnitude per unit :math:`G m_j`, cubic spline (support 2h).

    .. math::
        f = h^{-2}(\tfrac43 q - \tfrac65 q^3 + \tfrac12 q^4),\ q<1;\quad
        h^{-2}(\tfrac83 q - 3q^2 + \tfrac65 q^3 - \tfrac16 q^4 - \tfrac{1}{15q^2}),
        \ 1\le q<2;\quad r^{-2},\ q \ge 2

    with :math:`q = r/h`. It is the magnitude of an attraction: the
    acceleration of *i* towards *j* is
    :math:`\mathbf a_i = -G m_j f(r_{ij}, h)\,\hat{\mathbf r}_{ij}`,
    :math:`\mathbf r_{ij} = \mathbf x_i - \mathbf x_j`. ``f(0, h) = 0``.

    Parameters
    ----------
    r : array_like
        Separations, >= 0 [length].
    h : array_like
        Smoothing lengths, > 0 [length]; broadcast against ``r``.

    Returns
    -------
    numpy.ndarray or float
        ``f`` [1/length^2], the shape of ``broadcast(r, h)``.

    References
    ----------
    Price D. J., Monaghan J. J., 2007, MNRAS 374, 1347, eq. (A1).
    """
    r, h = _broadcast(r, h)
    f_over_r, _ = _force_over_r_and_potential(r.ravel(), h.ravel())
    out = (r.ravel() * f_over_r).reshape(r.shape)
    return float(out) if out.ndim == 0 else out


def softened_potential(r, h):
    r"""Softened potential per unit :math:`G m_j`, cubic spline (support 2h).

    .. math::
        \phi = h^{-1}(\tfrac23 q^2 - \tfrac{3}{10} q^4 + \tfrac{1}{10} q^5 - \tfrac75),\ q<1;
        \quad h^{-1}(\tfrac43 q^2 - q^3 + \tfrac{3}{10} q^4 - \tfrac{1}{30} q^5
        - \tfrac85 + \tfrac{1}{15q}),\ 1\le q<2;\quad -r^{-1},\ q \ge 2

    with :math:`q = r/h`, so that :math:`d\phi/dr` = :func:`softened_force`
    and :math:`\phi(0, h) = -7/(5h)`. The potential of particle *i* due to
    *j* is :math:`G m_j \phi(r_{ij}, h)` (negative).

    Parameters
    ----------
    r : array_like
        Separations, >= 0 [length].
    h : array_like
        Smoothing lengths, > 0 [length]; broadcast against ``r``.

    Returns
    -------
    numpy.ndarray or float
        ``phi`` [1/length], the shape of ``broadcast(r, h)``.

    References
    ----------
    Price D. J., Monaghan J. J., 2007, MNRAS 374, 1347, eq. (A2).
    """
    r, h = _broadcast(r, h)
    _, phi = _force_over_r_and_potential(r.ravel(), h.ravel())
    out = phi.reshape(r.shape)
    return float(out) if out.ndim == 0 else out


def _inner(q):
    """(h^3 f/r, h phi) of the softening for q < 1; scalars or arrays."""
    q2 = q * q
    return 4.0 / 3.0 + q2 * (-1.2 + 0.5 * q), q2 * (2.0 / 3.0 + q2 * (-0.3 + 0.1 * q)) - 1.4


def _outer(q, iq):
    """(h^3 f/r, h phi) of the softening for 1 <= q < 2, given q and iq = 1/q; scalars or arrays."""
    q2 = q * q
    return (8.0 / 3.0 + q * (-3.0 + q * (1.2 - q / 6.0)) - iq * iq * iq / 15.0,
            q2 * (4.0 / 3.0 + q * (-1.0 + q * (0.3 - q / 30.0))) - 1.6 + iq / 15.0)


def pair_softening(r, h):
    """``(f(r, h) / r, phi(r, h))`` for one pair (scalars); the compiled loops' form.

    The same polynomials as :func:`_force_over_r_and_potential` (``_inner``,
    ``_outer``), branch by branch; finite at r = 0 (f/r -> 4/(3h^3)).
    """
    q = r / h
    if q < 1.0:
        a, b = _inner(q)
        return a / (h * h * h), b / h
    if q < 2.0:
        a, b = _outer(q, 1.0 / q)
        return a / (h * h * h), b / h
    return 1.0 / (r * r * r), -1.0 / r


#: relative width, in r^2, of the band below (2 max(h_i, h_j))^2 over which a pair
#: passes from the near field to the far field (:func:`far_weight`)
BAND = 2.0 ** -18


def far_weight(r2, T, kinv):
    r"""Share of a pair in the far field: 0 for ``r2 <= T (1 - BAND)``, 1 for
    ``r2 >= T``, linear between; ``T = max((2 h_i)^2, (2 h_j)^2)`` and
    ``kinv = 1 / (BAND T)`` (the caller's, so that a loop needs no division).

    A solver that sums only the far field (``far_only=True`` of
    :meth:`DirectGravity.accelerations` and :meth:`TreeGravity.accelerations`)
    weighs each pair's Newtonian term by this share, and the compiled engine
    sums one minus it times the softened term over its neighbour lists. The
    two loops compute r^2 with different floating-point contractions, so a
    hard cut at T could count a pair within an ulp of it twice or not at
    all; across the band the two shares differ by at most a few ulps / BAND
    (about 1e-10), and the softened and Newtonian terms agree to O(BAND^2)
    there (the softened force is C1 at q = 2). The compiled solvers use the
    same shares when they sum both fields themselves, so their split is
    exact; ``DirectGravity(engine="numpy")`` keeps a hard cut at T, which
    differs from them by O(BAND^2) of a band pair's term.
    """
    return min(max((r2 - T) * kinv + 1.0, 0.0), 1.0)


def near_share(r2, hi, ihi, hj, ihj):
    """A pair's share in the near field, ``1 - far_weight``, from both
    particles' h and 1/h: T = (2 max(h_i, h_j))^2 and 1 / (BAND T) without a
    division (the compiled engine's loops, which sum the near field)."""
    return 1.0 - far_weight(r2, max(4.0 * hi * hi, 4.0 * hj * hj),
                            (0.25 / BAND) * min(ihi * ihi, ihj * ihj))


def _softened(r, inv_r, h, ih):
    """``(f/r, phi)`` of :func:`pair_softening` for ``r``, ``1/r``, ``h``, ``1/h``,
    free of branches and divisions: each piece is evaluated and one selected
    (scalars; the compiled loops' form)."""
    q = r * ih
    qi = min(q, 1.0)
    qo = min(max(q, 1.0), 2.0)
    iq = h * inv_r if q < 2.0 else 0.5
    fi, pi = _inner(qi)
    fo, po = _outer(qo, iq if q >= 1.0 else 1.0)
    f = (fi if q < 1.0 else fo) * (ih * ih * ih)
    p = (pi if q < 1.0 else po) * ih
    return (f if q < 2.0 else inv_r * inv_r * inv_r), (p if q < 2.0 else -inv_r)


def pair_gravity_select(r2, hi, ihi, hj, ihj):
    """``(f/r, phi)`` per unit G m_j of one pair, given h and 1/h of both particles.

    Newtonian beyond 2 max(h_i, h_j), else the mean of the two particles'
    softened kernels (symmetric in i, j). Free of branches: every piece is
    evaluated and one selected, so that loops over many softened pairs (the
    direct sum's, the tree's, the engine's near field) vectorise, which is
    faster than a branch per pair (timed on a 10^5 tree walk; see
    benchmarks/README.md, "Timings formerly in docstrings"). Exactly
    Newtonian beyond 2 max(h_i, h_j) (the mean of two equal values is that
    value). Scalars; the compiled loops' form.
    """
    r = math.sqrt(r2)
    inv_r = 1.0 / r
    f1, p1 = _softened(r, inv_r, hi, ihi)
    f2, p2 = _softened(r, inv_r, hj, ihj)
    return 0.5 * (f1 + f2), 0.5 * (p1 + p2)


def _force_over_r_and_potential(r, h):
    """``(f(r, h) / r, phi(r, h))`` on 1-D arrays; finite at r = 0 (f/r -> 4/(3h^3)).

    The one piecewise evaluation of the softened force and potential that
    every public function and the numpy solvers use; :func:`pair_softening`
    is its per-pair twin for compiled loops, built from the same polynomials.
    """
    out_f = np.empty(r.shape)
    out_p = np.empty(r.shape)
    q = r / h
    inner = q < 1.0
    outer = (q >= 1.0) & (q < 2.0)
    far = ~(inner | outer)
    hi = h[inner]
    a, b = _inner(q[inner])
    out_f[inner] = a / (hi * hi * hi)
    out_p[inner] = b / hi
    ho = h[outer]
    a, b = _outer(q[outer], 1.0 / q[outer])
    out_f[outer] = a / (ho * ho * ho)
    out_p[outer] = b / ho
    rf = r[far]
    out_f[far] = 1.0 / (rf * rf * rf)
    out_p[far] = -1.0 / rf
    return out_f, out_p


def softening_gradh(kernel, pairs, m, h, rho, omega, G):
    r"""Acceleration from the variation of the softening length with h (grad-h terms).

    When the softening follows an adaptive h, the potential energy changes
    as h does; energy is conserved only with the correction of Price &
    Monaghan (2007, eq. 28):

    .. math::
        \mathbf a_i = -\frac{G}{2}\sum_j m_j\Big[\frac{\zeta_i}{\Omega_i}\nabla_i W_{ij}(h_i)
                     + \frac{\zeta_j}{\Omega_j}\nabla_i W_{ij}(h_j)\Big],\qquad
        \zeta_i = \frac{\partial h_i}{\partial\rho_i}\sum_j m_j
                  \frac{\partial\phi(r_{ij}, h_i)}{\partial h_i}

    with :math:`\partial h/\partial\rho = -h/(d\rho)` and
    :math:`\partial\phi/\partial h = -(\phi + r\,d\phi/dr)/h` (zero beyond 2h,
    so the sums run over the SPH neighbour pairs). The self term is left out,
    matching the potential energy of :class:`DirectGravity`. Pairwise
    antisymmetric, like the hydrodynamic forces.

    Parameters
    ----------
    kernel : Kernel
        The SPH kernel (its gradient carries the density's response to motion).
    pairs : Pairs
        The neighbour pairs of the density solve (i < j).
    m, h, rho, omega : (N,) arrays
    G : float
    """
    i, j, r = pairs.i, pairs.j, pairs.r
    n = m.size
    d = kernel.dim
    # d phi / dh = -(phi + r f) / h, with r f = r^2 (f / r)
    fr_i, phi_i = _force_over_r_and_potential(r, h[i])
    fr_j, phi_j = _force_over_r_and_potential(r, h[j])
    dphi_i = -(phi_i + r * r * fr_i) / h[i]
    dphi_j = -(phi_j + r * r * fr_j) / h[j]
    zeta = -h / (d * rho) * pair_sum(n, pairs, m[j] * dphi_i, m[i] * dphi_j)
    A = zeta / omega
    rsafe = np.where(r > 0, r, 1.0)
    F = 0.5 * G * (A[i] * kernel.dw_dr(r, h[i]) + A[j] * kernel.dw_dr(r, h[j]))
    fe = (F / rsafe)[:, None] * pairs.dx
    return pair_sum_vec(n, pairs.dx.shape[1], pairs, -m[j][:, None] * fe, m[i][:, None] * fe)

