"""Smoothing-length policies: how density and h are found each step.

A policy returns the density, the smoothing lengths, the grad-h factors
(``None`` for the constant-h scheme) and the pair list that the forces use.
"""
from __future__ import annotations

import abc
from typing import ClassVar

import attrs
import numpy as np

from .hydro import density_sum, pair_sum
from .fields import FieldOwner
from .errors import ParameterError
from .validators import integer, positive
from .neighbours import PairCache, Pairs, find_pairs

__all__ = ["SmoothingLength", "ConstantH", "AdaptiveH", "DensityResult"]


@attrs.define
class DensityResult:
    """Density, h, grad-h factors (or ``None``) and pairs of one evaluation."""

    rho: np.ndarray
    h: np.ndarray
    omega: np.ndarray | None
    pairs: Pairs
    #: particles whose h could not be converged or that have no neighbours
    failed: np.ndarray = attrs.field(factory=lambda: np.zeros(0, dtype=np.int64))


@attrs.define(frozen=True)
class SmoothingLength(FieldOwner, abc.ABC):
    """Abstract policy for density and smoothing length."""

    #: whether h changes during the run (the state's h is then updated)
    adaptive: ClassVar[bool] = False

    @abc.abstractmethod
    def density(self, kernel, x, m, h, box=None) -> DensityResult:
        """Density (and h) at positions ``x`` with masses ``m`` and current ``h``."""


@attrs.define(frozen=True)
class ConstantH(SmoothingLength):
    r"""Fixed h per particle; density by summation with the pair-mean h.

    :math:`\rho_i = \sum_j m_j W(r_{ij}, (h_i + h_j)/2)` (self term included).
    In 1D with open ends and one h the pair search is reused between
    evaluations where it provably lists the same pairs
    (:class:`~sphkit.neighbours.PairCache`; results are bit-identical).
    """

    adaptive: ClassVar[bool] = False
    _pairs: PairCache = attrs.field(factory=PairCache, init=False, eq=False, repr=False)

    def density(self, kernel, x, m, h, box=None) -> DensityResult:
        pairs = find_pairs(x, h, kernel.support, box, symmetric="mean", cache=self._pairs)
        return DensityResult(density_sum(kernel, pairs, m, h), h, None, pairs)


_positive = positive


@attrs.define(frozen=True)
class AdaptiveH(SmoothingLength):
    r"""h and density solved together (Springel & Hernquist 2002; Price 2012).

    Each particle satisfies :math:`h_i = \eta (m_i/\rho_i)^{1/d}` with
    :math:`\rho_i = \sum_j m_j W(r_{ij}, h_i)`; the root of
    :math:`f(h) = \rho_{sum}(h) - m (\eta/h)^d` is found by Newton-Raphson
    inside a bracket (bisection whenever Newton would leave it), at most
    ``max_iter`` iterations, within ``[h_min, h_max]``. The grad-h factor

    .. math:: \Omega_i = 1 + \frac{h_i}{d\,\rho_i}\sum_j m_j \frac{\partial W_{ij}(h_i)}{\partial h_i}

    enters the forces (:func:`sphkit.hydro.hydro_forces`) so that energy is
    conserved. Particles whose iteration does not converge, or that meet
    ``h_max`` without neighbours, keep the bounded h, are listed in
    ``DensityResult.failed`` and counted in the run report.

    This method is the readable reference; the compiled engine
    (:mod:`sphkit.engine`, ``Simulation(engine=...)``) runs the same
    per-particle iteration (same bracket, step limits and convergence test)
    fused with the density sums, and shares :meth:`finish`.

    Parameters
    ----------
    eta : float
        :math:`h = \eta (m/\rho)^{1/d}`; 1.2 gives about 58 neighbours in 3D
        with the cubic spline.
    tol : float
        Relative tolerance on h.
    max_iter : int
        Iteration cap.
    h_min, h_max : float
        Bounds on h (absolute; defaults 0 and inf).
    slack : float
        Neighbours are searched within ``slack`` times the current h, so that
        h may grow by that factor before a new search is needed.
    """

    adaptive: ClassVar[bool] = True
    eta: float = attrs.field(default=1.2, validator=_positive)
    tol: float = attrs.field(default=1e-5, validator=_positive)
    max_iter: int = attrs.field(default=30, validator=integer(min=1))
    h_min: float = 0.0
    h_max: float = np.inf
    slack: float = 1.05

    def _sums(self, kernel, pairs, m, h, n):
        i, j, r = pairs.i, pairs.j, pairs.r
        wi, dhi = kernel.w_and_dw_dh(r, h.take(i))   # j as seen by i (zero beyond 2 h_i)
        wj, dhj = kernel.w_and_dw_dh(r, h.take(j))
        w0, dh0 = kernel.w_and_dw_dh(np.zeros(n), h)
        mi, mj = m.take(i), m.take(j)
        rho = m * w0 + pair_sum(n, pairs, mj * wi, mi * wj)
        drho = m * dh0 + pair_sum(n, pairs, mj * dhi, mi * dhj)
        return rho, drho

    def density(self, kernel, x, m, h, box=None) -> DensityResult:
        n, d = x.shape
        h = np.clip(np.array(h, dtype=float), self.h_min, self.h_max)
        lo = np.full(n, self.h_min)
        hi = np.full(n, self.h_max)
        active = np.ones(n, dtype=bool)
        h_search = h * self.slack
        pairs = find_pairs(x, h_search, kernel.support, box, symmetric="max")
        for _ in range(self.max_iter):
            rho, drho = self._sums(kernel, pairs, m, h, n)
            rho_h = m * (self.eta / h)**d
            f = rho - rho_h
            df = drho + d * rho_h / h
            # f rises with h (more neighbours, rho_h falls): f < 0 -> h too small
            lo = np.where(active & (f < 0), np.maximum(lo, h), lo)
            hi = np.where(active & (f > 0), np.minimum(hi, h), hi)
            with np.errstate(divide="ignore", invalid="ignore"):
                h_new = h - f / df
            # from a too-large guess Newton overshoots to a tiny h (m (eta/h)^d is
            # steeply convex) and then crawls back by (1 + 1/d) per iteration, so
            # 30 iterations may not suffice; cut any step to a factor of 2
            h_new = np.clip(h_new, 0.5 * h, 2.0 * h)
            # a step already within tol is accepted even if it touches the bracket:
            # at a round-off root (f ~ 1e-16, lo = h) h_new == lo, and bisecting
            # from there (to 2h when hi = inf) threw converged particles away
            out = ((h_new <= lo) | (h_new >= hi)) & ~(np.abs(h_new - h) <= self.tol * h)
            bad = ~np.isfinite(h_new) | out | (df <= 0)
            mid = np.where(np.isfinite(hi), 0.5 * (lo + hi), 2.0 * h)
            h_new = np.clip(np.where(bad, mid, h_new), self.h_min, self.h_max)
            # converged particles keep the h at which rho was summed, so that
            # rho, h and omega below are exactly consistent
            active = active & (np.abs(h_new - h) > self.tol * h)
            if not active.any():
                break
            h = np.where(active, h_new, h)
            if (h > h_search).any():
                h_search = np.maximum(h_search, h * self.slack)
                pairs = find_pairs(x, h_search, kernel.support, box, symmetric="max")
        else:
            rho, drho = self._sums(kernel, pairs, m, h, n)
        return self._result(kernel, pairs, m, h, rho, drho, active, d)

    def finish(self, m, h, rho, drho, active, d):
        r"""Grad-h factors and failed particles from the converged sums.

        :math:`\Omega = 1 + h/(d\rho)\,\partial\rho/\partial h`, guarded to 1 where it
        falls below 0.1; failed: not converged, or h pinned at a bound.
        Shared by the numpy path and the compiled engine.
        """
        omega = 1.0 + h / (d * rho) * drho
        rho_h = m * (self.eta / h)**d
        stuck = active | (np.abs(rho - rho_h) > 10 * self.tol * d * rho)
        failed = np.flatnonzero(stuck)
        omega = np.where(omega > 0.1, omega, 1.0)  # guard the correction, never divide by ~0
        return omega, failed

    def _result(self, kernel, pairs, m, h, rho, drho, active, d):
        omega, failed = self.finish(m, h, rho, drho, active, d)
        keep = pairs.r < kernel.support * np.maximum(h.take(pairs.i), h.take(pairs.j))
        final = Pairs(pairs.i.compress(keep), pairs.j.compress(keep),
                      pairs.dx.compress(keep, axis=0), pairs.r.compress(keep))
        return DensityResult(rho, h, omega, final, failed)
