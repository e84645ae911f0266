r"""The engine's fused per-particle loops (a template; see :mod:`sphkit.engine.codegen`).

This file is valid Python and can be imported as it is: the block between
the ``components`` markers holds the cubic spline in 3D with Monaghan
viscosity, so that the loops can be read and run (serially, uncompiled)
without the generator. :func:`sphkit.engine.codegen.generate` writes a module
that replaces that block by the scene's own components -- the kernel's
``f``/``df``, its normalisation, support and dimension, and the viscosity's
``pi`` -- translated from their classes' definitions, and then compiles
every function below with numba.

All loops gather: particle ``i`` sums over its own neighbour list, so each
thread writes only its own particles and the result does not depend on the
number of threads. Every loop runs over an index range ``[i0, i1)``, its
last two arguments; :func:`sphkit._threads.run` hands the ranges to threads
(the functions are compiled ``nogil``). Pair terms are evaluated from quantities symmetric in
``i`` and ``j`` (the same floating-point numbers from either side), so the
pairwise forces are antisymmetric and total momentum is conserved to
round-off.

The formulas are those of :mod:`sphkit.hydro` (the numpy reference) and
:class:`sphkit.smoothing.AdaptiveH`; see their docstrings.
"""
import math

import numpy as np

# <components>
DIM = 3
K_SIGMA = 3.0 / (2.0 * math.pi)
K_SUPPORT = 2.0
HAS_VISC = True


def k_f(q):
    t2 = np.maximum(2.0 - q, 0.0)
    t1 = np.maximum(1.0 - q, 0.0)
    return t2 * t2 * t2 / 6.0 - (2.0 / 3.0) * t1 * t1 * t1


def k_df(q):
    t2 = np.maximum(2.0 - q, 0.0)
    t1 = np.maximum(1.0 - q, 0.0)
    return -0.5 * t2 * t2 + 2.0 * t1 * t1


def visc_pi(vr, r2, h_ij, rho_ij, c_ij):
    mu = np.minimum(h_ij * vr / (r2 + 0.01 * h_ij * h_ij), 0.0)
    pi = (-1.0 * c_ij * mu + 2.0 * mu * mu) / rho_ij
    vsig = c_ij + 0.6 * (1.0 * c_ij - 2.0 * mu)
    return pi, vsig


from sphkit.gravity.softening import pair_softening  # noqa: E402 (gravity scenes only)
# </components>


def _sep(xs, i, j, per, L, dx):
    """dx = x_i - x_j (minimum image on periodic axes); returns r^2."""
    r2 = 0.0
    for k in range(DIM):
        d = xs[i, k] - xs[j, k]
        if per[k]:
            d -= L[k] * math.floor(d / L[k] + 0.5)
        dx[k] = d
        r2 += d * d
    return r2


def _self_sums(m, hh):
    norm = K_SIGMA / hh**DIM
    f0 = k_f(0.0)
    return m * norm * f0, -m * norm / hh * (DIM * f0)


def _sums(xs, ms, offsets, nbr, per, L, i, hh):
    """rho_i and d rho_i / d h_i at smoothing length hh (self term included)."""
    rho, drho = _self_sums(ms[i], hh)
    norm = K_SIGMA / hh**DIM
    reach2 = (K_SUPPORT * hh) ** 2
    dx = np.empty(DIM)
    for kk in range(offsets[i], offsets[i + 1]):
        j = nbr[kk]
        r2 = _sep(xs, i, j, per, L, dx)
        if r2 < reach2:
            q = math.sqrt(r2) / hh
            fq = k_f(q)
            dfq = k_df(q)
            rho += ms[j] * norm * fq
            drho -= ms[j] * norm / hh * (DIM * fq + q * dfq)
    return rho, drho


def density_adaptive(xs, ms, h0, offsets, nbr, R, disp, per, L, eta, tol, max_iter,
                     h_min, h_max, h_out, rho_out, drho_out, active_out, overflow_out,
                     zeta_out, i0, i1):
    """Per-particle h-rho Newton-Raphson solve (AdaptiveH), fused with the sums.

    A particle whose h would outgrow the list's validity
    (K_SUPPORT h + 2 disp > R_i) stops with ``overflow_out[i] = True``.
    ``zeta_out`` (an array, not None): also the softening's grad-h factor
    (:func:`_zeta`) at the solved h, over the same list while it is in cache
    (for kernels with K_SUPPORT >= 2, whose support covers the softening's
    2h; the results are those of the separate pass :func:`softening_zeta`,
    bit for bit). With None, numba prunes the branch before compiling, so a
    scene without gravity compiles no softening code.
    """
    for i in range(i0, i1):
        hh = min(max(h0[i], h_min), h_max)
        lo = h_min
        hi = h_max
        active = True
        overflow = False
        rho = 0.0
        drho = 0.0
        converged_or_out = False
        for _ in range(max_iter):
            rho, drho = _sums(xs, ms, offsets, nbr, per, L, i, hh)
            rho_h = ms[i] * (eta / hh)**DIM
            f = rho - rho_h
            df = drho + DIM * rho_h / hh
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
                converged_or_out = True
                break
            hh = hn
            if K_SUPPORT * hh + 2.0 * disp > R[i]:
                overflow = True
                converged_or_out = True
                break
        if not converged_or_out:
            rho, drho = _sums(xs, ms, offsets, nbr, per, L, i, hh)
        h_out[i] = hh
        rho_out[i] = rho
        drho_out[i] = drho
        active_out[i] = active
        overflow_out[i] = overflow
        if zeta_out is not None:
            zeta_out[i] = _zeta(xs, ms, h0, offsets, nbr, per, L, i, hh, rho)


def density_constant(xs, ms, hs, offsets, nbr, per, L, rho_out, i0, i1):
    """rho_i = m_i W(0, h_i) + sum_j m_j W(r_ij, (h_i + h_j)/2) (ConstantH)."""
    for i in range(i0, i1):
        hi = hs[i]
        rho = ms[i] * (K_SIGMA * k_f(0.0) / hi**DIM)
        dx = np.empty(DIM)
        for kk in range(offsets[i], offsets[i + 1]):
            j = nbr[kk]
            r2 = _sep(xs, i, j, per, L, dx)
            hij = 0.5 * (hi + hs[j])
            if r2 < (K_SUPPORT * hij) ** 2:
                rho += ms[j] * (K_SIGMA / hij**DIM * k_f(math.sqrt(r2) / hij))
        rho_out[i] = rho


def dw_dr(r, h):
    return K_SIGMA / h**(DIM + 1) * k_df(r / h)


def _zeta(xs, ms, hs, offsets, nbr, per, L, i, hi, rho_i):
    """zeta_i = -h_i/(d rho_i) sum_j m_j d phi(r_ij, h_i)/d h_i at h_i = ``hi``
    (the softening's grad-h factor), over the pairs within 2 h_i and within
    K_SUPPORT max(h_i, h_j). For K_SUPPORT >= 2 the second holds whenever the
    first does and ``hs`` is not read (the density pass calls it before every
    h is solved)."""
    s = 0.0
    dx = np.empty(DIM)
    for kk in range(offsets[i], offsets[i + 1]):
        j = nbr[kk]
        r2 = _sep(xs, i, j, per, L, dx)
        if r2 < (2.0 * hi) ** 2 and (K_SUPPORT >= 2.0 or
                                      r2 < (K_SUPPORT * max(hi, hs[j])) ** 2):
            r = math.sqrt(r2)
            fr, phi = pair_softening(r, hi)
            s += ms[j] * (-(phi + r2 * fr) / hi)
    return -hi / (DIM * rho_i) * s


def softening_zeta(xs, ms, hs, rho, offsets, nbr, per, L, zeta_out, i0, i1):
    """:func:`_zeta` of every particle at its solved h (a pass of its own, for
    kernels narrower than the softening's 2h)."""
    for i in range(i0, i1):
        zeta_out[i] = _zeta(xs, ms, hs, offsets, nbr, per, L, i, hs[i], rho[i])


def pair_factors(p, rho, omega, zeta, hs, adaptive, A, Z, gn, ih, i0, i1):
    """Per-particle factors of :func:`forces`, computed once rather than once per
    pair: the pressure term A = p/(Omega rho^2), Z = zeta/Omega (0 without
    ``zeta``), and the kernel gradient's normalisation sigma/h^(d+1) with 1/h
    (no power or division per pair; both sides of a pair read the same numbers).
    """
    with_zeta = zeta.shape[0] == p.shape[0]
    for i in range(i0, i1):
        A[i] = p[i] / (rho[i] * rho[i])
        Z[i] = 0.0
        if adaptive:
            A[i] = A[i] / omega[i]
            if with_zeta:
                Z[i] = zeta[i] / omega[i]
        gn[i] = K_SIGMA / hs[i]**(DIM + 1)
        ih[i] = 1.0 / hs[i]


def forces(xs, vs, ms, hs, rho, c, A, Z, gn, ih, G, adaptive, with_zeta, offsets, nbr, per,
           L, a_out, du_out, vsig_out, nn_out, i0, i1):
    """Pressure, viscous (and softening grad-h) accelerations, du/dt, signal speed.

    ``adaptive``: grad-h scheme (pairs within K_SUPPORT max(h_i, h_j));
    otherwise the constant-h scheme with the pair-mean h. ``A``, ``Z``, ``gn``,
    ``ih``: :func:`pair_factors`. ``with_zeta`` adds the softening's grad-h
    term with gravitational constant ``G``.
    """
    for i in range(i0, i1):
        hi = hs[i]
        Ai = A[i]
        Zi = Z[i]
        dx = np.empty(DIM)
        acc = np.zeros(DIM)
        du = 0.0
        vsig = c[i]
        nn = 0
        for kk in range(offsets[i], offsets[i + 1]):
            j = nbr[kk]
            r2 = _sep(xs, i, j, per, L, dx)
            hj = hs[j]
            hij = 0.5 * (hi + hj)
            if adaptive:
                reach = K_SUPPORT * max(hi, hj)
            else:
                reach = K_SUPPORT * hij
            if not r2 < reach * reach:
                continue
            nn += 1
            r = math.sqrt(r2)
            rsafe = r if r > 0 else 1.0
            Aj = A[j]
            if adaptive:
                gi = gn[i] * k_df(r * ih[i])
                gj = gn[j] * k_df(r * ih[j])
                g = 0.5 * (gi + gj)
            else:
                g = dw_dr(r, hij)
                gi = g
                gj = g
            vr = 0.0
            for k in range(DIM):
                vr += (vs[i, k] - vs[j, k]) * dx[k]
            cij = 0.5 * (c[i] + c[j])
            if HAS_VISC:
                visc, vsp = visc_pi(vr, r2, hij, 0.5 * (rho[i] + rho[j]), cij)
            else:
                visc = 0.0
                vsp = cij
            F = Ai * gi + Aj * gj + visc * g
            if with_zeta:
                F += 0.5 * G * (Zi * gi + Z[j] * gj)
            fm = ms[j] * F / rsafe
            for k in range(DIM):
                acc[k] -= fm * dx[k]
            du += ms[j] * (Ai * gi + 0.5 * visc * g) * (vr / rsafe)
            vsig = max(vsig, vsp)
        for k in range(DIM):
            a_out[i, k] = acc[k]
        du_out[i] = du
        vsig_out[i] = vsig
        nn_out[i] = nn


#: the functions the generator compiles: (name, threaded over an index range)
COMPILE = (("_sep", False), ("_self_sums", False), ("_sums", False), ("dw_dr", False),
           ("_zeta", False),
           ("density_adaptive", True), ("density_constant", True), ("softening_zeta", True),
           ("pair_factors", True), ("forces", True))
