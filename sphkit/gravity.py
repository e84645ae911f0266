r"""Self-gravity: the abstract contract, the softening, and the direct sum.

Only scenes with self-gravity import this module; a shock tube never does.
The tree solver lives in :mod:`sphkit.treegrav`, which is imported only when
a tree is actually asked for (:func:`choose_gravity`), and which imports its
own optional dependency (numba) only when it is first used.

Softening
---------
Gravity between SPH particles is softened with the cubic-spline kernel
(support :math:`2h`) the hydrodynamics uses, so that the gravitational force
follows from the same mass distribution as the density (Price & Monaghan
2007, MNRAS 374, 1347, eqs. A1-A2). Per unit :math:`G m_j`, with
:math:`q = r/h`, the force magnitude :math:`f(r, h)` and potential
:math:`\phi(r, h)` are

.. math::

    f(r, h) = \begin{cases}
      h^{-2}\,(\tfrac43 q - \tfrac65 q^3 + \tfrac12 q^4) & 0 \le q < 1 \\
      h^{-2}\,(\tfrac83 q - 3 q^2 + \tfrac65 q^3 - \tfrac16 q^4
               - \tfrac{1}{15 q^2}) & 1 \le q < 2 \\
      r^{-2} & q \ge 2
    \end{cases}

.. math::

    \phi(r, h) = \begin{cases}
      h^{-1}\,(\tfrac23 q^2 - \tfrac{3}{10} q^4 + \tfrac{1}{10} q^5
               - \tfrac75) & 0 \le q < 1 \\
      h^{-1}\,(\tfrac43 q^2 - q^3 + \tfrac{3}{10} q^4 - \tfrac{1}{30} q^5
               - \tfrac85 + \tfrac{1}{15 q}) & 1 \le q < 2 \\
      -r^{-1} & q \ge 2
    \end{cases}

so that :math:`d\phi/dr = f`, both are continuous at :math:`q = 1, 2`, and
:math:`\phi(0, h) = -7/(5h)`. The acceleration of particle *i* and its
potential per unit mass are (attractive: :math:`\hat r_{ij}` points from
*j* to *i*)

.. math::

    \mathbf a_i = -G \sum_{j \ne i} m_j\, \bar f_{ij}\, \hat{\mathbf r}_{ij},
    \qquad
    \Phi_i = G \sum_{j \ne i} m_j\, \bar\phi_{ij},
    \qquad \mathbf r_{ij} = \mathbf x_i - \mathbf x_j,

with the symmetrised kernels :math:`\bar f_{ij} = \tfrac12[f(r_{ij}, h_i) +
f(r_{ij}, h_j)]` and :math:`\bar\phi_{ij} = \tfrac12[\phi(r_{ij}, h_i) +
\phi(r_{ij}, h_j)]`. The pair force is then exactly antisymmetric, so total
momentum is conserved to round-off, and :math:`W = \tfrac12\sum_i m_i
\Phi_i`.
"""
from __future__ import annotations

import abc

import attrs
import numpy as np

from .errors import ParameterError, ParticleError, did_you_mean, format_indices
from .hydro import pair_sum, pair_sum_vec

__all__ = ["Gravity", "DirectGravity", "softened_force", "softened_potential",
           "choose_gravity", "GRAVITY_METHODS"]

#: methods :func:`choose_gravity` accepts
GRAVITY_METHODS = ("auto", "direct", "tree")


def _positive(instance, attribute, value):
    if not value > 0:
        raise ParameterError(f"{type(instance).__name__}.{attribute.name} = {value!r}; expected > 0")


def _positive_int(instance, attribute, value):
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ParameterError(
            f"{type(instance).__name__}.{attribute.name} = {value!r}; expected an integer >= 1")


@attrs.define
class Gravity(abc.ABC):
    """Abstract gravity solver.

    Contract: :meth:`accelerations` takes positions ``x`` (N, 3), masses ``m``
    (N,) and softening lengths ``h`` (N,) -- the SPH smoothing lengths, so the
    softening follows h -- and returns the acceleration (N, 3) and the
    potential per unit mass (N,). Pairwise forces must be antisymmetric so
    that total momentum is conserved; the potential energy is
    ``0.5 * sum(m * phi)``.

    Parameters
    ----------
    G : float
        Gravitational constant in the scene's units (1 in code units,
        6.674e-11 in SI).
    """

    G: float = attrs.field(default=1.0, validator=_positive)

    @abc.abstractmethod
    def accelerations(self, x: np.ndarray, m: np.ndarray, h: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray]:
        """Return ``(a, phi)``: acceleration (N, 3) and potential (N,)."""

    def gradh_correction(self, kernel, pairs, m, h, rho, omega):
        """Force term from the softening's dependence on an adaptive h, or ``None``.

        The default is :func:`softening_gradh`, right for any solver whose
        softening is the cubic spline of length h (the contract above). A
        solver with a fixed or another softening must override this (return
        ``None`` for a softening that does not follow h).
        """
        return softening_gradh(kernel, pairs, m, h, rho, omega, self.G)

    def potential_energy(self, x, m, h) -> float:
        """Total gravitational potential energy ``0.5 * sum(m * phi)``."""
        _, phi = self.accelerations(x, m, h)
        return 0.5 * float(np.sum(m * phi))


# ----------------------------------------------------------------------
# softening (cubic spline, support 2h; Price & Monaghan 2007)
# ----------------------------------------------------------------------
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
    out = np.empty(r.shape)
    q = r / h
    inner = q < 1.0
    outer = (q >= 1.0) & (q < 2.0)
    far = ~(inner | outer)
    qi, hi = q[inner], h[inner]
    out[inner] = qi * (4.0 / 3.0 + qi * qi * (-1.2 + 0.5 * qi)) / (hi * hi)
    qo, ho = q[outer], h[outer]
    out[outer] = (qo * (8.0 / 3.0 + qo * (-3.0 + qo * (1.2 - qo / 6.0)))
                  - 1.0 / (15.0 * qo * qo)) / (ho * ho)
    rf = r[far]
    out[far] = 1.0 / (rf * rf)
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
    out = np.empty(r.shape)
    q = r / h
    inner = q < 1.0
    outer = (q >= 1.0) & (q < 2.0)
    far = ~(inner | outer)
    qi, hi = q[inner], h[inner]
    q2 = qi * qi
    out[inner] = (q2 * (2.0 / 3.0 + q2 * (-0.3 + 0.1 * qi)) - 1.4) / hi
    qo, ho = q[outer], h[outer]
    q2 = qo * qo
    out[outer] = (q2 * (4.0 / 3.0 + qo * (-1.0 + qo * (0.3 - qo / 30.0)))
                  - 1.6 + 1.0 / (15.0 * qo)) / ho
    out[far] = -1.0 / r[far]
    return float(out) if out.ndim == 0 else out


def _force_over_r_and_potential(r, h):
    """``(f(r, h) / r, phi(r, h))`` on 1-D arrays; finite at r = 0 (f/r -> 4/(3h^3))."""
    out_f = np.empty(r.shape)
    out_p = np.empty(r.shape)
    q = r / h
    inner = q < 1.0
    outer = (q >= 1.0) & (q < 2.0)
    far = ~(inner | outer)
    qi, hi = q[inner], h[inner]
    q2 = qi * qi
    out_f[inner] = (4.0 / 3.0 + q2 * (-1.2 + 0.5 * qi)) / (hi * hi * hi)
    out_p[inner] = (q2 * (2.0 / 3.0 + q2 * (-0.3 + 0.1 * qi)) - 1.4) / hi
    qo, ho = q[outer], h[outer]
    q2 = qo * qo
    out_f[outer] = (8.0 / 3.0 + qo * (-3.0 + qo * (1.2 - qo / 6.0))
                    - 1.0 / (15.0 * q2 * qo)) / (ho * ho * ho)
    out_p[outer] = (q2 * (4.0 / 3.0 + qo * (-1.0 + qo * (0.3 - qo / 30.0)))
                    - 1.6 + 1.0 / (15.0 * qo)) / ho
    rf = r[far]
    out_f[far] = 1.0 / (rf * rf * rf)
    out_p[far] = -1.0 / rf
    return out_f, out_p


def _check_inputs(owner: str, x, m, h):
    """Validate and convert ``x`` (N, 3), ``m`` (N,), ``h`` (N,) to float arrays."""
    x = np.asarray(x, dtype=float)
    m = np.asarray(m, dtype=float)
    h = np.asarray(h, dtype=float)
    if x.ndim != 2 or x.shape[1] != 3:
        raise ParameterError(
            f"{owner}: positions x have shape {x.shape}; expected (N, 3) -- "
            "self-gravity is three-dimensional")
    n = x.shape[0]
    if m.shape != (n,):
        raise ParameterError(f"{owner}: masses m have shape {m.shape}; expected ({n},)")
    if h.shape != (n,):
        raise ParameterError(f"{owner}: softening lengths h have shape {h.shape}; expected ({n},)")
    bad = np.flatnonzero(~np.isfinite(x).all(axis=1))
    if bad.size:
        raise ParticleError(f"{owner}: non-finite positions x at particles "
                            f"{format_indices(bad)}", field="x", indices=bad)
    bad = np.flatnonzero(~(np.isfinite(m) & (m >= 0)))
    if bad.size:
        raise ParticleError(f"{owner}: masses m = {m[bad[:8]].tolist()} at particles "
                            f"{format_indices(bad)}; expected finite and >= 0",
                            field="m", indices=bad)
    bad = np.flatnonzero(~(np.isfinite(h) & (h > 0)))
    if bad.size:
        raise ParticleError(f"{owner}: softening lengths h = {h[bad[:8]].tolist()} at particles "
                            f"{format_indices(bad)}; expected finite and > 0",
                            field="h", indices=bad)
    return x, m, h


# ----------------------------------------------------------------------
# direct summation
# ----------------------------------------------------------------------
@attrs.define
class DirectGravity(Gravity):
    r"""Direct O(N^2) softened summation: the exact reference.

    .. math::

        \mathbf a_i = -G \sum_{j \ne i} m_j\, \tfrac12\,[f(r_{ij}, h_i) +
        f(r_{ij}, h_j)]\, \frac{\mathbf x_i - \mathbf x_j}{r_{ij}},
        \qquad
        \Phi_i = G \sum_{j \ne i} m_j\, \tfrac12\,[\phi(r_{ij}, h_i) +
        \phi(r_{ij}, h_j)]

    with :math:`f`, :math:`\phi` the cubic-spline softening of
    :func:`softened_force` / :func:`softened_potential` (Price & Monaghan
    2007). Averaging the two kernels makes each pair force exactly
    antisymmetric (the same floating-point numbers are used for *ij* and
    *ji*), so :math:`\sum_i m_i \mathbf a_i = 0` to round-off.

    **Self term.** The sum excludes *j = i* for the force (which is zero
    anyway) *and for the potential*: :math:`\Phi_i` has no
    :math:`G m_i \phi(0, h_i) = -\tfrac75 G m_i/h_i` self-energy, so that
    :math:`W = \tfrac12\sum m_i\Phi_i` is the pair sum, which tends to the
    continuum binding energy as h -> 0. (A code that wants the SPH
    self-energy, e.g. to match a kernel-smoothed density exactly, adds
    :math:`-\tfrac75 G m_i / h_i` to each :math:`\Phi_i`.)

    Rows *i* are processed in chunks of ``max(1, chunk_elements // N)``
    targets, so no N x N array is ever formed; the work buffers take
    ``50 * max(chunk_elements, N)`` bytes or so (6.6 MB at the default),
    plus the index arrays of the softened pairs of one chunk. Cost: about
    15-25 ns of CPU time per pair (numpy, one core), i.e. ~2 s for
    N = 10^4.

    Parameters
    ----------
    G : float
        Gravitational constant, > 0.
    chunk_elements : int
        Upper bound on the number of pairs held at once (chunk rows times N),
        >= 1. Default 2**17 (131,072): chunks that stay in cache are
        faster than big ones.

    References
    ----------
    Price D. J., Monaghan J. J., 2007, MNRAS 374, 1347.
    """

    chunk_elements: int = attrs.field(default=2**17, validator=_positive_int)

    def accelerations(self, x, m, h):
        """Return ``(a, phi)``: acceleration (N, 3) and potential per unit mass (N,).

        Parameters
        ----------
        x : (N, 3) array
            Positions [length].
        m : (N,) array
            Masses, >= 0 [mass].
        h : (N,) array
            Softening (smoothing) lengths, > 0 [length]; the softening
            reaches 2h.

        Raises
        ------
        ParameterError
            ``x`` is not (N, 3) or ``m``, ``h`` are not (N,).
        ParticleError
            Non-finite positions, negative masses or h <= 0.
        """
        x, m, h = _check_inputs(type(self).__name__, x, m, h)
        n = x.shape[0]
        a = np.zeros((n, 3))
        phi = np.zeros(n)
        if n < 2:
            return a, phi
        G = float(self.G)
        rows = int(max(1, min(n, self.chunk_elements // n)))
        four_h2 = 4.0 * h * h
        xs, ys, zs = (np.ascontiguousarray(x[:, k]) for k in range(3))
        # work buffers, reused for every chunk (allocation would cost ~15 %)
        fbuf = np.empty((6, rows, n))
        bbuf = np.empty((2, rows, n), dtype=bool)
        for s in range(0, n, rows):
            e = min(n, s + rows)
            c = e - s
            dx, dy, dz, r2, fr, inv_r = (b[:c] for b in fbuf)
            soft, tmp = bbuf[0, :c], bbuf[1, :c]
            np.subtract(xs[s:e, None], xs[None, :], out=dx)
            np.subtract(ys[s:e, None], ys[None, :], out=dy)
            np.subtract(zs[s:e, None], zs[None, :], out=dz)
            np.multiply(dx, dx, out=r2)
            np.multiply(dy, dy, out=fr)
            r2 += fr
            np.multiply(dz, dz, out=fr)
            r2 += fr
            k = np.arange(c)
            # the self pair: r2 = inf gives 1/r = 0 and is never "softened"
            r2[k, s + k] = np.inf
            # softened where r < 2 max(h_i, h_j)
            np.less(r2, four_h2[s:e, None], out=soft)
            np.less(r2, four_h2[None, :], out=tmp)
            soft |= tmp
            np.sqrt(r2, out=fr)
            with np.errstate(divide="ignore"):  # coincident pairs: inf, but soft
                np.divide(1.0, fr, out=inv_r)
            np.multiply(inv_r, inv_r, out=fr)
            fr *= inv_r  # f / r = 1 / r^3
            ii, jj = np.nonzero(soft)
            if ii.size:
                r = np.sqrt(r2[ii, jj])
                f_i, p_i = _force_over_r_and_potential(r, h[s + ii])
                f_j, p_j = _force_over_r_and_potential(r, h[jj])
                fr[ii, jj] = 0.5 * (f_i + f_j)
                inv_r[ii, jj] = -0.5 * (p_i + p_j)
            phi[s:e] = -G * (inv_r @ m)
            fr *= m[None, :]
            a[s:e, 0] = -G * np.einsum("ij,ij->i", fr, dx)
            a[s:e, 1] = -G * np.einsum("ij,ij->i", fr, dy)
            a[s:e, 2] = -G * np.einsum("ij,ij->i", fr, dz)
        return a, phi


# ----------------------------------------------------------------------
# choosing a solver
# ----------------------------------------------------------------------
#: below this many particles ``choose_gravity(method="auto")`` picks the direct
#: sum. benchmarks/bench_gravity.py puts the per-evaluation crossover at
#: N ~ 200-1200 (0.04 s direct vs 0.011 s tree CPU time at N = 1000); below
#: 1000 the direct sum costs < 0.03 s, is exact, conserves momentum to
#: round-off and needs no numba start-up (0.7 s, 19 s when compiling).
DIRECT_BELOW = 1000


def choose_gravity(n: int, method: str = "auto", G: float = 1.0, theta: float = 0.45,
                   direct_below: int = DIRECT_BELOW) -> Gravity:
    """Return a gravity solver suited to ``n`` particles.

    ``"direct"`` gives :class:`DirectGravity` (exact, O(N^2));
    ``"tree"`` gives :class:`sphkit.treegrav.TreeGravity` (O(N log N),
    opening angle ``theta``); ``"auto"`` gives the direct sum when
    ``n < direct_below`` and the tree otherwise. :mod:`sphkit.treegrav` is
    imported only when the tree is chosen.

    Parameters
    ----------
    n : int
        Number of particles, >= 0.
    method : {"auto", "direct", "tree"}
    G : float
        Gravitational constant, > 0.
    theta : float
        Tree opening angle, 0 < theta <= 1.5 (ignored by the direct sum).
    direct_below : int
        Size below which ``"auto"`` takes the direct sum.

    Raises
    ------
    ParameterError
        Unknown ``method`` (with the nearest valid name), negative ``n``,
        or an invalid ``G`` / ``theta``.
    """
    if method not in GRAVITY_METHODS:
        raise ParameterError(
            f"gravity method {method!r} is not known{did_you_mean(method, GRAVITY_METHODS)}; "
            f"expected one of {', '.join(GRAVITY_METHODS)}")
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
        raise ParameterError(f"choose_gravity: n = {n!r}; expected an integer >= 0")
    if method == "auto":
        method = "direct" if n < direct_below else "tree"
    if method == "direct":
        return DirectGravity(G=G)
    from .treegrav import TreeGravity
    return TreeGravity(G=G, theta=theta)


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
    dphi_i = -(softened_potential(r, h[i]) + r * softened_force(r, h[i])) / h[i]
    dphi_j = -(softened_potential(r, h[j]) + r * softened_force(r, h[j])) / h[j]
    zeta = -h / (d * rho) * pair_sum(n, pairs, m[j] * dphi_i, m[i] * dphi_j)
    A = zeta / omega
    rsafe = np.where(r > 0, r, 1.0)
    F = 0.5 * G * (A[i] * kernel.dw_dr(r, h[i]) + A[j] * kernel.dw_dr(r, h[j]))
    fe = (F / rsafe)[:, None] * pairs.dx
    return pair_sum_vec(n, pairs.dx.shape[1], pairs, -m[j][:, None] * fe, m[i][:, None] * fe)
