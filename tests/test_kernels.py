"""Kernels: the conformance suite on every registered kernel, plus the
documented normalisations and proof that the suite can fail.

Every kernel in :data:`sphkit.kernels.KERNELS` is checked in 1, 2 and 3D by
:func:`sphkit.testing.check_kernel`, so a newly registered kernel is tested
the moment it exists.
"""
from __future__ import annotations

import math

import attrs
import numpy as np
import pytest

from sphkit.errors import ParameterError
from sphkit.kernels import KERNELS, CubicSpline, Kernel, get_kernel
from sphkit.testing import check_kernel


@pytest.mark.parametrize("dim", [1, 2, 3])
@pytest.mark.parametrize("name", sorted(KERNELS))
def test_registered_kernel_conforms(name, dim):
    figures = check_kernel(KERNELS[name], dims=(dim,))
    # the quadrature is far better than the contract's 1e-6 for polynomial kernels
    assert all(abs(v - 1.0) < 1e-9 for v in figures[dim]["norm"]), (name, dim, figures)


def test_check_kernel_accepts_instances():
    figures = check_kernel(CubicSpline(dim=2), dims=(1, 2, 3))
    assert sorted(figures) == [1, 2, 3]


@pytest.mark.parametrize("dim, alpha", [(1, 1.0), (2, 15.0 / (7.0 * math.pi)),
                                        (3, 3.0 / (2.0 * math.pi))])
def test_cubic_spline_documented_normalisation(dim, alpha):
    """Liu & Liu (2003) eq. (3.23): alpha_d = 1/h, 15/(7 pi h^2), 3/(2 pi h^3)."""
    k = CubicSpline(dim=dim)
    assert k.sigma() == pytest.approx(alpha, rel=1e-15)
    for h in (0.37, 1.0, 2.5):
        # W(0, h) = alpha_d (2/3) / h^d
        assert float(k.w0(h)) == pytest.approx(2.0 / 3.0 * alpha / h**dim, rel=1e-14), h
        assert float(k.w(0.0, h)) == pytest.approx(2.0 / 3.0 * alpha / h**dim, rel=1e-14), h
        # the two pieces of eq. (3.23) at q = 0.5 and q = 1.5
        assert float(k.w(0.5 * h, h)) == pytest.approx(
            alpha / h**dim * (2 / 3 - 0.25 + 0.125 / 2), rel=1e-14)
        assert float(k.w(1.5 * h, h)) == pytest.approx(alpha / h**dim * 0.5**3 / 6, rel=1e-14)


# -- deliberately broken kernels: the suite must catch each ------------------
# (no ``name``, so they never enter the registry)
@attrs.define(frozen=True)
class WrongSigma(CubicSpline):
    """3D normalisation used in every dimension."""

    def sigma(self):
        return 3.0 / (2.0 * math.pi)


@attrs.define(frozen=True)
class WrongGradient(CubicSpline):
    """df off by 1 % (a typo-sized mistake)."""

    def df(self, q):
        return 1.01 * super().df(q)


@attrs.define(frozen=True)
class WrongHPower(CubicSpline):
    """dW/dr with h^-d instead of h^-(d+1)."""

    def dw_dr(self, r, h):
        return self.sigma() / np.asarray(h, float)**self.dim * self.df(np.asarray(r) / h)


@attrs.define(frozen=True)
class WrongDwDh(CubicSpline):
    """dW/dh without the d f(q) term."""

    def dw_dh(self, r, h):
        r, h = np.asarray(r, float), np.asarray(h, float)
        q = r / h
        return -self.sigma() / h**(self.dim + 1) * q * self.df(q)

    def w_and_dw_dh(self, r, h):
        return self.w(r, h), self.dw_dh(r, h)


@attrs.define(frozen=True)
class LeakyTail(Kernel):
    """Gaussian truncated at 2h without going to zero there."""

    support = 2.0

    def sigma(self):
        # normalised on [0, 2h] so the integral passes and the tail check must catch it
        from scipy import integrate
        s = {1: 2.0, 2: 2 * math.pi, 3: 4 * math.pi}[self.dim]
        return 1.0 / integrate.quad(lambda q: s * q**(self.dim - 1) * math.exp(-q * q), 0, 2)[0]

    def f(self, q):
        q = np.asarray(q, float)
        return np.exp(-q * q)            # not zero at q = 2 (or beyond)

    def df(self, q):
        q = np.asarray(q, float)
        return -2 * q * np.exp(-q * q)


@attrs.define(frozen=True)
class NegativeLobe(CubicSpline):
    """A kernel that dips below zero (its 1D normalisation and gradients stay right)."""

    def f(self, q):
        q = np.asarray(q, float)
        bump = np.where(q < 2, np.sin(np.pi * q)**3, 0.0)
        return super().f(q) + 0.2 * bump

    def df(self, q):
        q = np.asarray(q, float)
        dbump = np.where(q < 2, 3 * np.pi * np.sin(np.pi * q)**2 * np.cos(np.pi * q), 0.0)
        return super().df(q) + 0.2 * dbump


@attrs.define(frozen=True)
class SingularCentre(CubicSpline):
    """f infinite at q = 0."""

    def f(self, q):
        q = np.asarray(q, float)
        with np.errstate(divide="ignore"):
            return super().f(q) + np.where(q == 0, np.inf, 0.0)


@pytest.mark.parametrize("cls, dim, pattern", [
    (WrongSigma, 1, r"WrongSigma in 1D: integral of W dV = 0\.4774648"),
    (WrongSigma, 2, r"WrongSigma in 2D: integral of W dV = 0\.7 at h = 1\.0"),
    (WrongGradient, 3, r"WrongGradient in 3D: dW/dr = .* central difference"),
    (WrongHPower, 2, r"WrongHPower in 2D: dW/dr = .* central difference"),
    (WrongDwDh, 3, r"WrongDwDh in 3D: dW/dh = .* central difference"),
    (LeakyTail, 1, r"LeakyTail in 1D: w = .* at q = 2 >= support 2"),
    (NegativeLobe, 1, r"NegativeLobe in 1D: W < 0 at q = 1\.52"),
    (SingularCentre, 3, r"SingularCentre in 3D: f\(0\) = \[inf\]"),
])
def test_broken_kernel_is_caught(cls, dim, pattern):
    with pytest.raises(AssertionError, match=pattern):
        check_kernel(cls, dims=(dim,))


def test_broken_kernels_are_not_registered():
    for cls in (WrongSigma, WrongGradient, WrongHPower, WrongDwDh, LeakyTail, NegativeLobe,
                SingularCentre):
        assert cls not in KERNELS.values(), cls


def test_check_kernel_rejects_non_kernels():
    with pytest.raises(TypeError, match="not a sphkit Kernel"):
        check_kernel(object)


def test_get_kernel_unknown_name_suggests_nearest():
    with pytest.raises(ParameterError, match=r"unknown kernel 'cubik' \(did you mean 'cubic'\?\)"):
        get_kernel("cubik", 3)
    with pytest.raises(ParameterError, match=r"did you mean 'wendland4'"):
        get_kernel("wendland_4", 2)


def test_get_kernel_bad_dimension():
    with pytest.raises(ParameterError, match=r"dim = 4; expected 1, 2 or 3"):
        get_kernel("cubic", 4)


def test_registry_is_filled_by_subclassing():
    assert {"cubic", "wendland2", "wendland4", "quintic"} <= set(KERNELS)
    for name, cls in KERNELS.items():
        assert cls.name == name and issubclass(cls, Kernel)
