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
number of threads. Every loop runs over the particles ``rows[i0:i1]`` (the
active ones of an individual time step, or all), its last three arguments;
:func:`sphkit._threads.run` hands the ranges to threads (the functions
are compiled ``nogil``). Pair terms are evaluated from quantities symmetric
in ``i`` and ``j`` (the same floating-point numbers from either side), so the
pairwise forces are antisymmetric and total momentum is conserved to
round-off.

The adaptive density pass and the force pass gather each particle's
partners once into contiguous rows (distances and masses; for the forces
the partners' rows of a per-particle table, :func:`pair_factors`), and then
sum over them in loops without branches -- every pair term is evaluated
and selected by its support test -- which the compiler vectorises
(timed in turns against the loops before; benchmarks/README.md, "Timings
formerly in docstrings"). The gathers keep only
the partners whose terms can be nonzero (the force pass those within the
pair's reach, the density pass those within the list's own radius): the
lists also hold the skin and, for the density, the pairs listed for the
partner's larger radius (192 entries per particle on the collision's late
state, of which 138 interact and 120 lie within R_i). Three things make them
vectorise: numba's numpy error model (a division by zero gives inf or nan,
as on the numpy path, instead of a branch to an exception), unsigned
indices (no negative-index wrap-around) and, for the sums only,
reassociation (:data:`FASTMATH`). The pair terms themselves are compiled
strictly, so that each is the same floating-point number seen from either
side (with the built-in components; a component that calls ``exp`` or
``log`` could meet a vectorised maths library, where installed, in one
side's sum and the scalar one in the other's, and then agree only to
round-off).

Reproducibility: a reassociated sum follows the vector width and FMA of
the CPU it was compiled on (numba compiles for the host). Results are
bit-identical for any thread count, and between machines with the same
instruction set; on a CPU with another vector width or without FMA they
agree to round-off, as the gravity loops already did. Sums in one fixed
order without fast-math (four interleaved partial sums) would give the
same bits everywhere, but cost a large share of the 10^5 hydro step
(timed in turns; benchmarks/README.md), so the engine does not use them.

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


#: per-particle columns the viscosity's pair terms read (its fields, u, p),
#: appended to the force pass's particle table
NX = 0
#: whether the viscosity adds artificial conduction (``cond_pair``) to du/dt
HAS_COND = False


def visc_pair(vr, r2, h_ij, rho_ij, c_ij, Qi, B, k):
    """The pair term with its per-particle arguments: particle i's from its
    row ``Qi`` of the table, j's from the gathered column ``k`` of ``B``
    (generated from the signature of the viscosity's ``pi``)."""
    return visc_pi(vr, r2, h_ij, rho_ij, c_ij)


def cond_pair(vr, r2, h_ij, rho_ij, c_ij, Qi, B, k):
    """The conduction pair term D_ij (generated from the viscosity's
    ``conduction``; this one is never called, HAS_COND being False)."""
    return 0.0


from sphkit.gravity.softening import (  # noqa: E402 (gravity scenes only)
    _inner, _outer, near_share, pair_gravity_select)
# </components>


def _self_sums(m, hh):
    norm = K_SIGMA / hh**DIM
    f0 = k_f(0.0)
    return m * norm * f0, -m * norm / hh * (DIM * f0)


def _r2(xs, i, j, per, L):
    """|x_i - x_j|^2 (minimum image on periodic axes)."""
    r2 = 0.0
    for k in range(DIM):
        d = xs[i, k] - xs[j, k]
        if per[k]:
            d -= L[k] * math.floor(d / L[k] + 0.5)
        r2 += d * d
    return r2


def _longest(offsets, rows, i0, i1):
    """The longest list among particles ``rows[i0:i1]``: the size of a chunk's buffers."""
    most = 0
    for ii in range(i0, i1):
        i = rows[ii]
        most = max(most, offsets[i + 1] - offsets[i])
    return most


def _gather(xs, ms, offsets, nbr, per, L, i, rb, mb, rcut):
    """Distances r_ij < ``rcut`` and masses m_j of particle i's list into ``rb``,
    ``mb``; returns their count. Computed once per particle, however many sums
    its Newton solve takes. The density pass passes the list's own radius R_i,
    which no h of the solve outgrows (K_SUPPORT h + 2 disp <= R_i): the
    entries beyond it, listed for their partner's larger radius, would add
    only zeros (at an exact hit r == R_i == K_SUPPORT h, a term that q's
    rounding leaves about 1e-48 of the sum). Every entry is written and the
    count advanced by the test, without a branch."""
    n = np.uint64(0)
    if DIM == 3:
        # particle i's position in locals (as in :func:`_gather_pairs`)
        x0 = xs[i, 0]
        x1 = xs[i, 1]
        x2 = xs[i, 2]
        for kk in range(np.uint64(offsets[i]), np.uint64(offsets[i + 1])):
            j = np.uint64(nbr[kk])
            d0 = x0 - xs[j, 0]
            d1 = x1 - xs[j, 1]
            d2 = x2 - xs[j, 2]
            if per[0]:
                d0 -= L[0] * math.floor(d0 / L[0] + 0.5)
            if per[1]:
                d1 -= L[1] * math.floor(d1 / L[1] + 0.5)
            if per[2]:
                d2 -= L[2] * math.floor(d2 / L[2] + 0.5)
            r = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
            rb[n] = r
            mb[n] = ms[j]
            n += np.uint64(1) if r < rcut else np.uint64(0)
        return n
    for kk in range(np.uint64(offsets[i]), np.uint64(offsets[i + 1])):
        j = np.uint64(nbr[kk])
        r = math.sqrt(_r2(xs, i, j, per, L))
        rb[n] = r
        mb[n] = ms[j]
        n += np.uint64(1) if r < rcut else np.uint64(0)
    return n


def _gather_v(XV, ms, offsets, nbr, per, L, i, rb, mb, VB, rcut):
    """:func:`_gather` from the table ``XV`` of positions and velocities (one
    row per particle: x in columns 0 to DIM-1, v in DIM to 2 DIM-1, so that a
    partner's numbers come from one cache line), keeping also each entry's
    v_ij . x_ij (row 0 of ``VB``) and v_ij x x_ij (rows 1-3; in 2D its z
    component in row 3), which the velocity-gradient sums
    (:func:`_grad_sums_r`) read; the density pass calls it when a viscosity
    asks for the gradients."""
    n = np.uint64(0)
    if DIM == 3:
        x0 = XV[i, 0]
        x1 = XV[i, 1]
        x2 = XV[i, 2]
        v0 = XV[i, 3]
        v1 = XV[i, 4]
        v2 = XV[i, 5]
        for kk in range(np.uint64(offsets[i]), np.uint64(offsets[i + 1])):
            j = np.uint64(nbr[kk])
            d0 = x0 - XV[j, 0]
            d1 = x1 - XV[j, 1]
            d2 = x2 - XV[j, 2]
            if per[0]:
                d0 -= L[0] * math.floor(d0 / L[0] + 0.5)
            if per[1]:
                d1 -= L[1] * math.floor(d1 / L[1] + 0.5)
            if per[2]:
                d2 -= L[2] * math.floor(d2 / L[2] + 0.5)
            w0 = v0 - XV[j, 3]
            w1 = v1 - XV[j, 4]
            w2 = v2 - XV[j, 5]
            r = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
            rb[n] = r
            mb[n] = ms[j]
            VB[0, n] = w0 * d0 + w1 * d1 + w2 * d2
            VB[1, n] = w1 * d2 - w2 * d1
            VB[2, n] = w2 * d0 - w0 * d2
            VB[3, n] = w0 * d1 - w1 * d0
            n += np.uint64(1) if r < rcut else np.uint64(0)
        return n
    for kk in range(np.uint64(offsets[i]), np.uint64(offsets[i + 1])):
        j = np.uint64(nbr[kk])
        r2 = 0.0
        vx = 0.0
        d0 = 0.0
        d1 = 0.0
        w0 = 0.0
        w1 = 0.0
        for k in range(DIM):
            d = XV[i, k] - XV[j, k]
            if per[k]:
                d -= L[k] * math.floor(d / L[k] + 0.5)
            w = XV[i, DIM + k] - XV[j, DIM + k]
            if k == 0:
                d0 = d
                w0 = w
            else:
                d1 = d
                w1 = w
            r2 += d * d
            vx += w * d
        r = math.sqrt(r2)
        rb[n] = r
        mb[n] = ms[j]
        VB[0, n] = vx
        VB[1, n] = 0.0
        VB[2, n] = 0.0
        VB[3, n] = w0 * d1 - w1 * d0
        n += np.uint64(1) if r < rcut else np.uint64(0)
    return n


def _grad_sums_r(rb, mb, VB, nk, hh):
    """The velocity-gradient sums of :func:`_grad_sums` over the density
    pass's gathered list (:func:`_gather_v`) at smoothing length hh: the
    kernel gradient at h_i, the pairs within K_SUPPORT h_i (coincident
    particles, r = 0, add nothing). Returns (div, c0, c1, c2) before the
    factor -1/(Omega_i rho_i). Free of branches, each pair's term selected
    by its test; compiled with reassociation (the sums vectorise), one fixed
    sequence per particle."""
    ih = 1.0 / hh
    gn = K_SIGMA / hh**(DIM + 1)
    div = 0.0
    c0 = 0.0
    c1 = 0.0
    c2 = 0.0
    for k in range(np.uint64(nk)):
        r = rb[k]
        q = r * ih
        inside = (q < K_SUPPORT) & (r > 0.0)
        f = mb[k] * (gn * k_df(q)) / r
        div += f * VB[0, k] if inside else 0.0
        if DIM == 3:
            c0 += f * VB[1, k] if inside else 0.0
            c1 += f * VB[2, k] if inside else 0.0
        if DIM >= 2:
            c2 += f * VB[3, k] if inside else 0.0
    return div, c0, c1, c2


def _sums_r(rb, mb, nk, m_i, hh):
    """rho_i and d rho_i / d h_i at smoothing length hh over the gathered list
    (self term included). Free of branches, each pair's term selected by
    q < K_SUPPORT, so that the loop vectorises (compiled with reassociation)."""
    ih = 1.0 / hh
    s_f = 0.0
    s_d = 0.0
    for k in range(np.uint64(nk)):
        q = rb[k] * ih
        fq = k_f(q)
        dfq = k_df(q)
        inside = q < K_SUPPORT
        s_f += mb[k] * fq if inside else 0.0
        s_d += mb[k] * (DIM * fq + q * dfq) if inside else 0.0
    rho0, drho0 = _self_sums(m_i, hh)
    norm = K_SIGMA / hh**DIM
    return rho0 + norm * s_f, drho0 - norm * ih * s_d


def _zeta_r(rb, mb, nk, hi, rho_i):
    """zeta_i = -h_i/(d rho_i) sum_j m_j d phi(r_ij, h_i)/d h_i at h_i = ``hi``
    (the softening's grad-h factor) over gathered distances ``rb`` and masses
    ``mb``, the pairs within 2 h_i. Each pair's term -(phi + r^2 f/r) / h_i, in
    units of 1/h_i^2, is -(b + q^2 a) of the softening's pieces (``_inner``
    below q = 1, ``_outer`` from 1 to 2, (a, b) = (h^3 f/r, h phi)); both are
    evaluated and one selected, so that the loop vectorises like
    :func:`_sums_r`. The density pass calls it for kernels whose support
    covers the softening's 2h (K_SUPPORT >= 2: every pair within 2 h_i is in
    the list), :func:`softening_zeta` for the others."""
    ih = 1.0 / hi
    s = 0.0
    for k in range(np.uint64(nk)):
        q = rb[k] * ih
        qi = min(q, 1.0)
        qo = min(max(q, 1.0), 2.0)
        ai, bi = _inner(qi)
        ao, bo = _outer(qo, 1.0 / qo)
        g = bi + qi * qi * ai if q < 1.0 else bo + qo * qo * ao
        s += mb[k] * g if q < 2.0 else 0.0
    return s * ih / (DIM * rho_i)


def density_adaptive(xs, ms, h0, offsets, nbr, R, disp, per, L, eta, tol, max_iter,
                     h_min, h_max, h_out, rho_out, drho_out, active_out, overflow_out,
                     zeta_out, vs, div_out, curl_out, rows, i0, i1):
    """Per-particle h-rho Newton-Raphson solve (AdaptiveH), fused with the sums.

    Each particle's distances are gathered once (:func:`_gather`), and every
    Newton step sums over them (:func:`_sums_r`). A particle whose h would
    outgrow the list's validity (K_SUPPORT h + 2 disp > R_i) stops with
    ``overflow_out[i] = True``. ``zeta_out`` (an array, not None): also the
    softening's grad-h factor (:func:`_zeta_r`) at the solved h, from the
    same gathered distances (for kernels with K_SUPPORT >= 2, whose support
    covers the softening's 2h; kernels narrower than that take the separate
    pass :func:`softening_zeta`). With None, numba prunes the branch before
    compiling, so a scene without gravity compiles no softening code.

    ``div_out`` (an array, not None; with ``curl_out`` and ``vs``, the
    table of positions and velocities of :func:`_gather_v`): also the
    velocity-gradient sums at the solved h (:func:`_grad_sums_r`), from the
    same gathered partners, whose products v_ij . x_ij and v_ij x x_ij the
    gather then keeps too (:func:`_gather_v`, reading the positions from
    ``vs``): ``div_out[i]`` = sum_j m_j v_ij . x_ij g_ij / r_ij,
    ``curl_out[i]`` = |sum_j m_j v_ij x x_ij g_ij / r_ij|, before the factor
    -1/(Omega_i rho_i) (1/(Omega_i rho_i) for the curl) that the caller
    applies once Omega is known. With None, numba prunes these branches,
    so a scene that asks for no gradients compiles the pass without them.
    """
    most = _longest(offsets, rows, i0, i1)
    rb = np.empty(most)
    mb = np.empty(most)
    # each entry's v_ij . x_ij and v_ij x x_ij (:func:`_gather_v`)
    VB = np.empty((4, most if div_out is not None else 0))
    for ii in range(i0, i1):
        i = rows[ii]
        if div_out is not None:
            nk = _gather_v(vs, ms, offsets, nbr, per, L, i, rb, mb, VB, R[i])
        else:
            nk = _gather(xs, ms, offsets, nbr, per, L, i, rb, mb, R[i])
        hh = min(max(h0[i], h_min), h_max)
        lo = h_min
        hi = h_max
        active = True
        overflow = False
        rho = 0.0
        drho = 0.0
        converged_or_out = False
        for _ in range(max_iter):
            rho, drho = _sums_r(rb, mb, nk, ms[i], hh)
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
            rho, drho = _sums_r(rb, mb, nk, ms[i], hh)
        h_out[i] = hh
        rho_out[i] = rho
        drho_out[i] = drho
        active_out[i] = active
        overflow_out[i] = overflow
        if zeta_out is not None:
            zeta_out[i] = _zeta_r(rb, mb, nk, hh, rho)
        if div_out is not None:
            dsum, c0, c1, c2 = _grad_sums_r(rb, mb, VB, nk, hh)
            div_out[i] = dsum
            curl_out[i] = math.sqrt(c0 * c0 + c1 * c1 + c2 * c2)


def density_constant(xs, ms, hs, offsets, nbr, per, L, rho_out, rows, i0, i1):
    """rho_i = m_i W(0, h_i) + sum_j m_j W(r_ij, (h_i + h_j)/2) (ConstantH)."""
    for ii in range(i0, i1):
        i = rows[ii]
        hi = hs[i]
        rho = ms[i] * (K_SIGMA * k_f(0.0) / hi**DIM)
        for kk in range(offsets[i], offsets[i + 1]):
            j = nbr[kk]
            r2 = _r2(xs, i, j, per, L)
            hij = 0.5 * (hi + hs[j])
            if r2 < (K_SUPPORT * hij) ** 2:
                rho += ms[j] * (K_SIGMA / hij**DIM * k_f(math.sqrt(r2) / hij))
        rho_out[i] = rho


def dw_dr(r, h):
    return K_SIGMA / h**(DIM + 1) * k_df(r / h)


def softening_zeta(xs, ms, hs, rho, offsets, nbr, per, L, zeta_out, rows, i0, i1):
    """:func:`_zeta_r` of every particle at its solved h, in a pass of its own,
    for kernels narrower than the softening's 2h (K_SUPPORT < 2). The pairs are
    then those within 2 h_i and within K_SUPPORT max(h_i, h_j) (the kernel's
    pairs, which the lists hold): a listed pair beyond the second is moved to
    r = 2 h_i, where its term is zero."""
    most = _longest(offsets, rows, i0, i1)
    rb = np.empty(most)
    mb = np.empty(most)
    for ii in range(i0, i1):
        i = rows[ii]
        hi = hs[i]
        nk = _gather(xs, ms, offsets, nbr, per, L, i, rb, mb, math.inf)
        for k in range(nk):
            if not rb[k] < K_SUPPORT * max(hi, hs[nbr[offsets[i] + k]]):
                rb[k] = 2.0 * hi
        zeta_out[i] = _zeta_r(rb, mb, nk, hi, rho[i])


#: columns of the per-particle table of :func:`forces` (one row per particle,
#: contiguous, so that a partner's numbers come from two cache lines): position,
#: velocity (DIM each, from columns 0 and 3), h, 1/h, the kernel gradient's
#: normalisation sigma/h^(d+1), A = p/(Omega rho^2), Z = zeta/Omega, c, rho, m
_QV = 3
_QH = 6
_QIH = 7
_QGN = 8
_QA = 9
_QZ = 10
_QC = 11
_QRHO = 12
_QM = 13
#: the first of the viscosity's per-particle columns (NX of them)
_QX = 14
_NQ = max(16, _QX + NX)


def pair_factors(xs, vs, ms, p, rho, c, omega, zeta, hs, adaptive, X, Q, rows, i0, i1):
    """The rows ``rows[i0:i1]`` of :func:`forces`' particle table ``Q`` (columns
    ``_Q*``), with the per-particle factors computed once rather than once
    per pair: the pressure term A = p/(Omega rho^2), Z = zeta/Omega (0
    without ``zeta``), and the kernel gradient's normalisation sigma/h^(d+1)
    with 1/h (no power or division per pair; both sides of a pair read the
    same numbers), and the viscosity's per-particle arguments ``X`` (N, NX)
    from column ``_QX``. A pass over some rows needs those rows and their
    partners only.
    """
    with_zeta = zeta.shape[0] == p.shape[0]
    for r in range(i0, i1):
        i = rows[r]
        for k in range(DIM):
            Q[i, k] = xs[i, k]
            Q[i, _QV + k] = vs[i, k]
        A = p[i] / (rho[i] * rho[i])
        Z = 0.0
        if adaptive:
            A = A / omega[i]
            if with_zeta:
                Z = zeta[i] / omega[i]
        Q[i, _QH] = hs[i]
        Q[i, _QIH] = 1.0 / hs[i]
        Q[i, _QGN] = K_SIGMA / hs[i]**(DIM + 1)
        Q[i, _QA] = A
        Q[i, _QZ] = Z
        Q[i, _QC] = c[i]
        Q[i, _QRHO] = rho[i]
        Q[i, _QM] = ms[i]
        for k in range(NX):
            Q[i, _QX + k] = X[i, k]


#: rows of the pair buffer of :func:`forces`, one column per list entry (the
#: partner's per-particle viscosity arguments in the last NX)
_NB = 13 + NX


def _gather_pairs(Q, offsets, nbr, per, L, i, adaptive, B):
    """The interacting partners of particle i's list into the columns of ``B``:
    dx, dy, dz (x_i - x_j, minimum image), r^2, v_ij . x_ij, and h, 1/h, the
    kernel-gradient normalisation, A, Z, c, rho, m of j (rows 0-12; rows DIM to
    2 unused below 3D); returns their count. A pair interacts within
    K_SUPPORT max(h_i, h_j) (``adaptive``) or K_SUPPORT (h_i + h_j)/2, the
    support test of the pair terms, made here once (:func:`_pair_terms` sums
    what is gathered): the lists also hold the pairs of their skin, whose
    terms are zero. Every entry is written and the
    count advanced by the test, without a branch. Indexed unsigned (no
    negative-index wrap-around in the loads)."""
    n = np.uint64(0)
    ui = np.uint64(i)
    hi = Q[ui, _QH]
    if DIM == 3:
        # particle i's position and velocity held in locals: the stores into B
        # may alias Q for the compiler, which then reloads them per entry (the
        # gather about a fifth faster; benchmarks/README.md, "Gathers without
        # reloads"), the same numbers
        x0 = Q[ui, 0]
        x1 = Q[ui, 1]
        x2 = Q[ui, 2]
        v0 = Q[ui, _QV]
        v1 = Q[ui, _QV + 1]
        v2 = Q[ui, _QV + 2]
        for kk in range(np.uint64(offsets[i]), np.uint64(offsets[i + 1])):
            j = np.uint64(nbr[kk])
            d0 = x0 - Q[j, 0]
            d1 = x1 - Q[j, 1]
            d2 = x2 - Q[j, 2]
            if per[0]:
                d0 -= L[0] * math.floor(d0 / L[0] + 0.5)
            if per[1]:
                d1 -= L[1] * math.floor(d1 / L[1] + 0.5)
            if per[2]:
                d2 -= L[2] * math.floor(d2 / L[2] + 0.5)
            r2 = d0 * d0 + d1 * d1 + d2 * d2
            vr = (v0 - Q[j, _QV]) * d0 + (v1 - Q[j, _QV + 1]) * d1 + (v2 - Q[j, _QV + 2]) * d2
            B[0, n] = d0
            B[1, n] = d1
            B[2, n] = d2
            B[3, n] = r2
            B[4, n] = vr
            for q in range(_QH, _QX + NX):
                B[q - 1, n] = Q[j, q]
            hj = Q[j, _QH]
            reach = K_SUPPORT * (max(hi, hj) if adaptive else 0.5 * (hi + hj))
            n += np.uint64(1) if r2 < reach * reach else np.uint64(0)
        return n
    for kk in range(np.uint64(offsets[i]), np.uint64(offsets[i + 1])):
        j = np.uint64(nbr[kk])
        r2 = 0.0
        vr = 0.0
        for k in range(DIM):
            d = Q[ui, k] - Q[j, k]
            if per[k]:
                d -= L[k] * math.floor(d / L[k] + 0.5)
            B[k, n] = d
            r2 += d * d
            vr += (Q[ui, _QV + k] - Q[j, _QV + k]) * d
        B[3, n] = r2
        B[4, n] = vr
        for q in range(_QH, _QX + NX):
            B[q - 1, n] = Q[j, q]
        hj = Q[j, _QH]
        reach = K_SUPPORT * (max(hi, hj) if adaptive else 0.5 * (hi + hj))
        n += np.uint64(1) if r2 < reach * reach else np.uint64(0)
    return n


def _pair_terms(B, nk, hi, ihi, gni, Ai, Zi, ci, rhoi, G, adaptive, with_zeta, G_near, T, Qi):
    """Each gathered pair's force factor m_j F / r, du/dt term and signal speed
    (rows 0-2 of ``T``); :func:`_gather_pairs` gathered only the pairs that
    interact.

    ``G_near`` (a float, not None): also the softened near field of
    self-gravity, each pair's :func:`pair_gravity_select` times its near
    share ``1 - far_weight`` (within 2 max(h_i, h_j); the gravity solver sums
    the far shares), added to the force factor. Its potential, which only
    the diagnostics read, is left to :func:`near_potential` (the compiler
    drops the potential's polynomials here). With None, numba prunes the
    branch before compiling.

    One element per pair and no reduction, compiled without fast-math, so
    that each pair term is the same floating-point number from either side
    (the pairwise forces are antisymmetric to the last bit); free of
    branches, so that the loop vectorises.
    """
    for k in range(np.uint64(nk)):
        r2 = B[3, k]
        vr = B[4, k]
        hj = B[5, k]
        hij = 0.5 * (hi + hj)
        r = math.sqrt(r2)
        ir = 1.0 / (r if r > 0 else 1.0)
        Aj = B[8, k]
        if adaptive:
            gi = gni * k_df(r * ihi)
            gj = B[7, k] * k_df(r * B[6, k])
            g = 0.5 * (gi + gj)
        else:
            g = dw_dr(r, hij)
            gi = g
            gj = g
        cij = 0.5 * (ci + B[10, k])
        if HAS_VISC:
            visc, vsp = visc_pair(vr, r2, hij, 0.5 * (rhoi + B[11, k]), cij, Qi, B, k)
        else:
            visc = 0.0
            vsp = cij
        F = Ai * gi + Aj * gj + visc * g
        if with_zeta:
            F += 0.5 * G * (Zi * gi + B[9, k] * gj)
        mj = B[12, k]
        T[0, k] = mj * F * ir
        if G_near is not None:
            ihj = B[6, k]
            fr, _ = pair_gravity_select(r2, hi, ihi, hj, ihj)
            T[0, k] += G_near * mj * near_share(r2, hi, ihi, hj, ihj) * fr
        T[1, k] = mj * (Ai * gi + 0.5 * visc * g) * (vr * ir)
        if HAS_COND:
            # artificial conduction: m_j D_ij g, D_ij antisymmetric in i and j
            T[1, k] += mj * cond_pair(vr, r2, hij, 0.5 * (rhoi + B[11, k]), cij, Qi, B, k) * g
        T[2, k] = vsp


def _reduce_pairs(B, T, nk, acc):
    """Sums of :func:`_pair_terms` over the gathered pairs: acceleration into
    ``acc``; returns (du/dt, the largest signal speed). Compiled with
    reassociation (the sums vectorise); one fixed sequence of operations per
    particle, whatever the thread count."""
    ax = 0.0
    ay = 0.0
    az = 0.0
    du = 0.0
    for k in range(np.uint64(nk)):
        f = T[0, k]
        ax -= f * B[0, k]
        if DIM > 1:
            ay -= f * B[1, k]
        if DIM > 2:
            az -= f * B[2, k]
        du += T[1, k]
    vs = 0.0
    for k in range(np.uint64(nk)):
        vs = max(vs, T[2, k])
    acc[0] = ax
    if DIM > 1:
        acc[1] = ay
    if DIM > 2:
        acc[2] = az
    return du, vs


def _sum_row(T, row, nk):
    """The sum of ``T[row, :nk]`` (compiled with reassociation: it vectorises)."""
    s = 0.0
    for k in range(np.uint64(nk)):
        s += T[row, k]
    return s


def forces(Q, G, adaptive, with_zeta, offsets, nbr, per, L, a_out, du_out, vsig_out, nn_out,
           G_near, rows, i0, i1):
    """Pressure, viscous (and softening grad-h) accelerations, du/dt, signal speed.

    ``Q``: the particle table of :func:`pair_factors`. ``adaptive``: grad-h
    scheme (pairs within K_SUPPORT max(h_i, h_j)); otherwise the constant-h
    scheme with the pair-mean h. ``with_zeta`` adds the softening's grad-h
    term with gravitational constant ``G``. Per particle, three loops over
    its list: a gather of the partners' numbers into contiguous rows
    (:func:`_gather_pairs`), the pair terms (:func:`_pair_terms`) and their
    sums (:func:`_reduce_pairs`); the last two vectorise.

    ``G_near`` (a float, not None; 3D, adaptive h): also the softened near
    field of self-gravity with that constant (:func:`_pair_terms`), into the
    accelerations; the gravity solver adds the far field, and
    :func:`near_potential` gives the near field's potential when it is
    asked for. With None, numba prunes it.
    """
    most = _longest(offsets, rows, i0, i1)
    B = np.empty((_NB, most))
    T = np.empty((3, most))
    acc = np.zeros(3)
    for ii in range(i0, i1):
        i = rows[ii]
        nk = _gather_pairs(Q, offsets, nbr, per, L, i, adaptive, B)
        _pair_terms(B, nk, Q[i, _QH], Q[i, _QIH], Q[i, _QGN], Q[i, _QA], Q[i, _QZ],
                    Q[i, _QC], Q[i, _QRHO], G, adaptive, with_zeta, G_near, T, Q[i])
        du, vsp = _reduce_pairs(B, T, nk, acc)
        for k in range(DIM):
            a_out[i, k] = acc[k]
        du_out[i] = du
        vsig_out[i] = max(Q[i, _QC], vsp)
        nn_out[i] = int(nk)


def _near_phi_terms(B, nk, hi, ihi, t):
    """Each gathered pair's near-field potential term m_j (1 - far_weight) phi
    into ``t[0]`` (``B``: rows r^2, h_j, m_j), the expressions of
    :func:`_pair_terms`; compiled strictly and free of branches, so that the
    loop vectorises."""
    for k in range(np.uint64(nk)):
        r2 = B[0, k]
        hj = B[1, k]
        ihj = 1.0 / hj
        _, phi = pair_gravity_select(r2, hi, ihi, hj, ihj)
        t[0, k] = B[2, k] * near_share(r2, hi, ihi, hj, ihj) * phi


def near_potential(xs, ms, hs, offsets, nbr, phi_out, rows, i0, i1):
    """The potential per unit mass and G of gravity's softened near field,
    the part :func:`forces` adds to the accelerations (3D, adaptive h, a
    kernel support of at least 2h): each pair within 2 max(h_i, h_j)
    weighted by its near share ``1 - far_weight``. The partners the force
    pass gathers, the same pair terms (:func:`_near_phi_terms`) and the same
    sum, at the state of the last density pass; a pass of its own because
    only the diagnostics (total energy) read it."""
    most = _longest(offsets, rows, i0, i1)
    B = np.empty((3, most))
    t = np.empty((1, most))
    for ii in range(i0, i1):
        i = rows[ii]
        hi = hs[i]
        ihi = 1.0 / hs[i]
        n = np.uint64(0)
        for kk in range(np.uint64(offsets[i]), np.uint64(offsets[i + 1])):
            j = np.uint64(nbr[kk])
            r2 = 0.0
            for k in range(DIM):
                d = xs[i, k] - xs[j, k]
                r2 += d * d
            hj = hs[j]
            B[0, n] = r2
            B[1, n] = hj
            B[2, n] = ms[j]
            reach = K_SUPPORT * max(hi, hj)
            n += np.uint64(1) if r2 < reach * reach else np.uint64(0)
        _near_phi_terms(B, n, hi, ihi, t)
        phi_out[i] = _sum_row(t, 0, n)


#: rows of the velocity-gradient pass's buffer: x_ij (3), v_ij (3), r^2, m_j, h_j
_NG = 9


def _gather_grad(xs, vs, ms, hs, offsets, nbr, per, L, i, adaptive, B):
    """The partners of particle i's list within the kernel's reach into the
    columns of ``B``: x_ij, v_ij (rows 0-2, 3-5), r^2, m_j, h_j; returns
    their count. The reach is K_SUPPORT h_i (``adaptive``: the gradient at
    h_i) or K_SUPPORT (h_i + h_j)/2; coincident particles (r = 0) add
    nothing. Every entry is written and the count advanced by the test,
    without a branch."""
    n = np.uint64(0)
    hi = hs[i]
    if DIM == 3:
        # particle i's position and velocity in locals (as in :func:`_gather_pairs`)
        x0 = xs[i, 0]
        x1 = xs[i, 1]
        x2 = xs[i, 2]
        v0 = vs[i, 0]
        v1 = vs[i, 1]
        v2 = vs[i, 2]
        for kk in range(np.uint64(offsets[i]), np.uint64(offsets[i + 1])):
            j = np.uint64(nbr[kk])
            d0 = x0 - xs[j, 0]
            d1 = x1 - xs[j, 1]
            d2 = x2 - xs[j, 2]
            if per[0]:
                d0 -= L[0] * math.floor(d0 / L[0] + 0.5)
            if per[1]:
                d1 -= L[1] * math.floor(d1 / L[1] + 0.5)
            if per[2]:
                d2 -= L[2] * math.floor(d2 / L[2] + 0.5)
            r2 = d0 * d0 + d1 * d1 + d2 * d2
            B[0, n] = d0
            B[1, n] = d1
            B[2, n] = d2
            B[3, n] = v0 - vs[j, 0]
            B[4, n] = v1 - vs[j, 1]
            B[5, n] = v2 - vs[j, 2]
            hj = hs[j]
            B[6, n] = r2
            B[7, n] = ms[j]
            B[8, n] = hj
            reach = K_SUPPORT * (hi if adaptive else 0.5 * (hi + hj))
            n += np.uint64(1) if (r2 < reach * reach) & (r2 > 0.0) else np.uint64(0)
        return n
    for kk in range(np.uint64(offsets[i]), np.uint64(offsets[i + 1])):
        j = np.uint64(nbr[kk])
        r2 = 0.0
        for k in range(DIM):
            d = xs[i, k] - xs[j, k]
            if per[k]:
                d -= L[k] * math.floor(d / L[k] + 0.5)
            B[k, n] = d
            B[3 + k, n] = vs[i, k] - vs[j, k]
            r2 += d * d
        hj = hs[j]
        B[6, n] = r2
        B[7, n] = ms[j]
        B[8, n] = hj
        reach = K_SUPPORT * (hi if adaptive else 0.5 * (hi + hj))
        n += np.uint64(1) if (r2 < reach * reach and r2 > 0.0) else np.uint64(0)
    return n


def _grad_sums(B, nk, hi, adaptive):
    """sum_j m_j v_ij . x_ij g_ij / r_ij and the components of sum_j m_j v_ij x
    x_ij g_ij / r_ij over the gathered partners (g_ij the kernel gradient at
    h_i, or at the pair mean h): returns (div, c0, c1, c2), before the
    factor -1/(Omega_i rho_i). Free of branches; compiled with reassociation
    (the sums vectorise), one fixed sequence per particle."""
    ih = 1.0 / hi
    gn = K_SIGMA / hi**(DIM + 1)
    div = 0.0
    c0 = 0.0
    c1 = 0.0
    c2 = 0.0
    for k in range(np.uint64(nk)):
        r = math.sqrt(B[6, k])
        if adaptive:
            g = gn * k_df(r * ih)
        else:
            g = dw_dr(r, 0.5 * (hi + B[8, k]))
        f = B[7, k] * g / r
        vx = B[3, k] * B[0, k]
        if DIM >= 2:
            vx += B[4, k] * B[1, k]
            c2 += f * (B[3, k] * B[1, k] - B[4, k] * B[0, k])
        if DIM == 3:
            vx += B[5, k] * B[2, k]
            c0 += f * (B[4, k] * B[2, k] - B[5, k] * B[1, k])
            c1 += f * (B[5, k] * B[0, k] - B[3, k] * B[2, k])
        div += f * vx
    return div, c0, c1, c2


def velocity_gradients(xs, vs, ms, hs, rho, omega, adaptive, offsets, nbr, per, L, div_out,
                       curl_out, rows, i0, i1):
    """The velocity divergence and the magnitude of its curl of particles
    ``rows[i0:i1]`` (:func:`sphkit.hydro.velocity_gradients`): the kernel
    gradient at h_i divided by Omega_i rho_i (``adaptive``), or at the pair
    mean h divided by rho_i. The pass between the density and the force
    passes, run only for a viscosity that asks for the gradients (with an
    adaptive h the density pass sums them instead, :func:`_grad_sums_r`;
    this pass remains for a constant h and for callers): a gather
    (:func:`_gather_grad`) and sums that vectorise (:func:`_grad_sums`), one
    fixed order per particle (bit-identical for any thread count)."""
    most = _longest(offsets, rows, i0, i1)
    B = np.empty((_NG, most))
    for ii in range(i0, i1):
        i = rows[ii]
        nk = _gather_grad(xs, vs, ms, hs, offsets, nbr, per, L, i, adaptive, B)
        div, c0, c1, c2 = _grad_sums(B, nk, hs[i], adaptive)
        norm = rho[i] * omega[i] if adaptive else rho[i]
        div_out[i] = -div / norm
        curl_out[i] = math.sqrt(c0 * c0 + c1 * c1 + c2 * c2) / norm


def _partner(xs, hs, per, L, adaptive, i, j):
    """Whether particles i and j interact: r_ij < K_SUPPORT max(h_i, h_j)
    (``adaptive``) or K_SUPPORT (h_i + h_j)/2, the test of :func:`_gather_pairs`."""
    r2 = _r2(xs, i, j, per, L)
    reach = K_SUPPORT * (max(hs[i], hs[j]) if adaptive else 0.5 * (hs[i] + hs[j]))
    return r2 < reach * reach


def limiter_min(xs, hs, offsets, nbr, per, L, adaptive, D, gmin_out, rows, i0, i1):
    """The timestep limiter's gather (Saitoh & Makino 2009): for each particle
    ``i`` of ``rows``, the smallest time-bin length ``D[j]`` among its
    interacting partners (``D[i]`` itself where it has none) into
    ``gmin_out[i]``. Integers: exact for any thread count."""
    for ii in range(i0, i1):
        i = rows[ii]
        g = D[i]
        for kk in range(offsets[i], offsets[i + 1]):
            j = nbr[kk]
            if D[j] < g and _partner(xs, hs, per, L, adaptive, i, j):
                g = D[j]
        gmin_out[i] = g


def limiter_wake(xs, hs, offsets, nbr, per, L, adaptive, D, Dnew, factor, wake_out, rows,
                 i0, i1):
    """The limiter's scatter: for each particle ``i`` of ``rows`` (the active
    ones, their new bins ``Dnew[i]``), every interacting partner ``j`` whose
    bin ``D[j]`` exceeds ``factor * Dnew[i]`` gets ``wake_out[j] =
    min(wake_out[j], Dnew[i])``. Called on one thread (it writes partners'
    entries); a minimum of integers does not depend on the order."""
    for ii in range(i0, i1):
        i = rows[ii]
        lim = factor * Dnew[i]
        for kk in range(offsets[i], offsets[i + 1]):
            j = nbr[kk]
            if D[j] > lim and _partner(xs, hs, per, L, adaptive, i, j):
                if Dnew[i] < wake_out[j]:
                    wake_out[j] = Dnew[i]


#: the functions the generator compiles: (name, threaded over an index range)
COMPILE = (("_r2", False), ("_self_sums", False), ("_longest", False), ("_gather", False),
           ("_sums_r", False), ("_gather_v", False), ("_grad_sums_r", False), ("dw_dr", False),
           ("_zeta_r", False),
           ("density_adaptive", True), ("density_constant", True), ("softening_zeta", True),
           ("pair_factors", True), ("_gather_pairs", False), ("_pair_terms", False),
           ("_reduce_pairs", False), ("_sum_row", False), ("forces", True),
           ("_near_phi_terms", False), ("near_potential", True), ("_gather_grad", False),
           ("_grad_sums", False), ("velocity_gradients", True),
           ("_partner", False),
           ("limiter_min", True), ("limiter_wake", True))

#: functions compiled with reassociation and FMA contraction (so that their
#: sums over a list vectorise), no finite-math assumptions. Each particle's
#: sum is still one fixed sequence of operations, so results do not depend
#: on the thread count.
FASTMATH = {"_sums_r": ("nsz", "arcp", "contract", "reassoc"),
            "_zeta_r": ("nsz", "arcp", "contract", "reassoc"),
            "_reduce_pairs": ("nsz", "contract", "reassoc"),
            "_sum_row": ("nsz", "contract", "reassoc"),
            "_grad_sums": ("nsz", "contract", "reassoc"),
            "_grad_sums_r": ("nsz", "contract", "reassoc")}
