r"""Smoothing kernels.

A kernel is :math:`W(r, h) = \sigma_d h^{-d} f(q)` with :math:`q = r/h`,
compact support :math:`q < q_{max}` (``support``) and normalisation
:math:`\sigma_d` chosen so that :math:`\int W\,dV = 1` in ``dim`` dimensions.
A subclass gives ``f``, ``df`` (= df/dq), ``support`` and ``sigma``; values,
radial derivatives and h-derivatives on whole arrays follow.

Every concrete subclass registers itself by its ``name`` in :data:`KERNELS`,
so the contract tests (:func:`sphkit.testing.check_kernel`) see it at once.
"""
from __future__ import annotations

import abc
import math
from typing import ClassVar

import attrs
import numpy as np

from .fields import FieldOwner
from .errors import ParameterError, did_you_mean
from .validators import integer, one_of

__all__ = ["Kernel", "CubicSpline", "WendlandC2", "WendlandC4", "QuinticSpline",
           "KERNELS", "get_kernel"]

#: name -> Kernel subclass, filled as subclasses are defined.
KERNELS: dict[str, type["Kernel"]] = {}


#: a kernel's dimension: an int 1, 2 or 3
_check_dim = [integer(expected="1, 2 or 3"), one_of((1, 2, 3))]


def _ipow(h, d: int):
    """``h**d`` for a small integer ``d`` by products: numpy's ``power`` of an
    array is some 20x slower for d = 3 or 4 (and within an ulp of this)."""
    out = h
    for _ in range(d - 1):
        out = out * h
    return out


@attrs.define(frozen=True)
class Kernel(FieldOwner, abc.ABC):
    """Abstract SPH kernel in ``dim`` dimensions (support ``support * h``)."""

    dim: int = attrs.field(default=3, validator=_check_dim)

    #: registry name; set it in a subclass to register it
    name: ClassVar[str] = ""
    #: support radius in units of h
    support: ClassVar[float] = 2.0

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        if cls.__dict__.get("name") and not getattr(cls, "__abstractmethods__", None):
            KERNELS[cls.name] = cls

    # -- what a subclass provides -------------------------------------
    @abc.abstractmethod
    def f(self, q: np.ndarray) -> np.ndarray:
        """Dimensionless shape f(q); zero for q >= support."""

    @abc.abstractmethod
    def df(self, q: np.ndarray) -> np.ndarray:
        """df/dq; zero for q >= support."""

    @abc.abstractmethod
    def sigma(self) -> float:
        """Normalisation constant sigma_d for ``self.dim``."""

    # -- derived, on arrays -------------------------------------------
    def w(self, r, h):
        """Kernel value W(r, h) on arrays (broadcast)."""
        r = np.asarray(r, dtype=float)
        h = np.asarray(h, dtype=float)
        return self.sigma() / _ipow(h, self.dim) * self.f(r / h)

    def dw_dr(self, r, h):
        """Radial derivative dW/dr (<= 0 for a monotonic kernel)."""
        r = np.asarray(r, dtype=float)
        h = np.asarray(h, dtype=float)
        return self.sigma() / _ipow(h, self.dim + 1) * self.df(r / h)

    def dw_dh(self, r, h):
        r"""dW/dh = -\sigma_d h^{-d-1} (d f(q) + q f'(q)), used by grad-h terms."""
        r = np.asarray(r, dtype=float)
        h = np.asarray(h, dtype=float)
        q = r / h
        return -self.sigma() / _ipow(h, self.dim + 1) * (self.dim * self.f(q) + q * self.df(q))

    def w_and_dw_dh(self, r, h):
        """``(W, dW/dh)`` with one evaluation of f and df (the h-iteration's hot path)."""
        r = np.asarray(r, dtype=float)
        h = np.asarray(h, dtype=float)
        q = r / h
        f = self.f(q)
        norm = self.sigma() / _ipow(h, self.dim)
        return norm * f, -norm / h * (self.dim * f + q * self.df(q))

    def w0(self, h):
        """Self-contribution W(0, h)."""
        return self.sigma() * float(self.f(np.zeros(1))[0]) / _ipow(np.asarray(h, dtype=float), self.dim)


@attrs.define(frozen=True)
class CubicSpline(Kernel):
    r"""Cubic B-spline (Monaghan & Lattanzio 1985), support 2h.

    In the form of Liu & Liu (2003), eq. (3.23):

    .. math::
        W = \alpha_d \begin{cases} 2/3 - q^2 + q^3/2 & 0 \le q < 1 \\
                                   (2-q)^3/6 & 1 \le q < 2 \\ 0 & q \ge 2\end{cases}

    with :math:`\alpha_d = 1/h,\ 15/(7\pi h^2),\ 3/(2\pi h^3)` in 1, 2, 3D.
    """

    name: ClassVar[str] = "cubic"
    support: ClassVar[float] = 2.0

    def sigma(self):
        return (1.0, 15.0 / (7.0 * math.pi), 3.0 / (2.0 * math.pi))[self.dim - 1]

    def f(self, q):
        # (2-q)_+^3/6 - 4(1-q)_+^3/6: the two pieces without a branch
        q = np.asarray(q, dtype=float)
        t2 = np.maximum(2.0 - q, 0.0)
        t1 = np.maximum(1.0 - q, 0.0)
        return t2 * t2 * t2 / 6.0 - (2.0 / 3.0) * t1 * t1 * t1

    def df(self, q):
        q = np.asarray(q, dtype=float)
        t2 = np.maximum(2.0 - q, 0.0)
        t1 = np.maximum(1.0 - q, 0.0)
        return -0.5 * t2 * t2 + 2.0 * t1 * t1


@attrs.define(frozen=True)
class WendlandC2(Kernel):
    r"""Wendland C2 kernel (Wendland 1995; Dehnen & Aly 2012), support 2h.

    With :math:`s = q/2`: 1D :math:`f = (1-s)^3 (1+3s)`, :math:`\sigma = 5/8`;
    2D/3D :math:`f = (1-s)^4 (1+4s)`, :math:`\sigma = 7/(4\pi),\ 21/(16\pi)`.
    """

    name: ClassVar[str] = "wendland2"
    support: ClassVar[float] = 2.0

    def sigma(self):
        return (5.0 / 8.0, 7.0 / (4.0 * math.pi), 21.0 / (16.0 * math.pi))[self.dim - 1]

    def f(self, q):
        s = np.clip(np.asarray(q, dtype=float) / 2.0, 0.0, 1.0)
        if self.dim == 1:
            return (1 - s)**3 * (1 + 3 * s)
        return (1 - s)**4 * (1 + 4 * s)

    def df(self, q):
        s = np.clip(np.asarray(q, dtype=float) / 2.0, 0.0, 1.0)
        if self.dim == 1:
            return 0.5 * (-12.0 * s * (1 - s)**2)
        return 0.5 * (-20.0 * s * (1 - s)**3)


@attrs.define(frozen=True)
class WendlandC4(Kernel):
    r"""Wendland C4 kernel (Dehnen & Aly 2012), support 2h.

    With :math:`s = q/2`: 1D :math:`f = (1-s)^5 (1+5s+8s^2)`, :math:`\sigma = 3/4`;
    2D/3D :math:`f = (1-s)^6 (1+6s+35s^2/3)`, :math:`\sigma = 9/(4\pi),\ 495/(256\pi)`.
    """

    name: ClassVar[str] = "wendland4"
    support: ClassVar[float] = 2.0

    def sigma(self):
        return (3.0 / 4.0, 9.0 / (4.0 * math.pi), 495.0 / (256.0 * math.pi))[self.dim - 1]

    def f(self, q):
        s = np.clip(np.asarray(q, dtype=float) / 2.0, 0.0, 1.0)
        if self.dim == 1:
            return (1 - s)**5 * (1 + 5 * s + 8 * s * s)
        return (1 - s)**6 * (1 + 6 * s + 35.0 / 3.0 * s * s)

    def df(self, q):
        s = np.clip(np.asarray(q, dtype=float) / 2.0, 0.0, 1.0)
        if self.dim == 1:
            return 0.5 * (-14.0 * s * (1 + 4 * s) * (1 - s)**4)
        return 0.5 * (-56.0 / 3.0 * s * (1 + 5 * s) * (1 - s)**5)


@attrs.define(frozen=True)
class QuinticSpline(Kernel):
    r"""Quintic B-spline (Morris 1996), support 3h.

    :math:`f = (3-q)_+^5 - 6(2-q)_+^5 + 15(1-q)_+^5`,
    :math:`\sigma = 1/120,\ 7/(478\pi),\ 1/(120\pi)` in 1, 2, 3D.
    """

    name: ClassVar[str] = "quintic"
    support: ClassVar[float] = 3.0

    def sigma(self):
        return (1.0 / 120.0, 7.0 / (478.0 * math.pi), 1.0 / (120.0 * math.pi))[self.dim - 1]

    def f(self, q):
        q = np.asarray(q, dtype=float)
        return (np.clip(3 - q, 0, None)**5 - 6 * np.clip(2 - q, 0, None)**5
                + 15 * np.clip(1 - q, 0, None)**5)

    def df(self, q):
        q = np.asarray(q, dtype=float)
        return -5 * (np.clip(3 - q, 0, None)**4 - 6 * np.clip(2 - q, 0, None)**4
                     + 15 * np.clip(1 - q, 0, None)**4)


def get_kernel(name: str, dim: int) -> Kernel:
    """The registered kernel ``name`` in ``dim`` dimensions."""
    try:
        cls = KERNELS[name]
    except KeyError:
        raise ParameterError(f"unknown kernel {name!r}{did_you_mean(name, KERNELS)}; "
                             f"known: {', '.join(sorted(KERNELS))}") from None
    return cls(dim=dim)
