r"""Exact Riemann solver for the 1D Euler equations of an ideal gas.

Follows E. F. Toro, *Riemann Solvers and Numerical Methods for Fluid
Dynamics* (3rd ed., Springer 2009), chapter 4. With :math:`A_K = 2/((\gamma+1)\rho_K)`,
:math:`B_K = p_K(\gamma-1)/(\gamma+1)` and sound speed :math:`c_K = \sqrt{\gamma p_K/\rho_K}`
the star pressure :math:`p_*` is the root of (Toro section 4.2)

.. math::
    f(p) = f_L(p) + f_R(p) + u_R - u_L, \qquad
    f_K(p) = \begin{cases}
      (p - p_K)\sqrt{A_K/(p + B_K)} & p > p_K \text{ (shock)}\\
      \frac{2 c_K}{\gamma-1}\left[(p/p_K)^{(\gamma-1)/(2\gamma)} - 1\right]
        & p \le p_K \text{ (rarefaction)}
    \end{cases}

and :math:`u_* = \tfrac12(u_L+u_R) + \tfrac12[f_R(p_*) - f_L(p_*)]`.
The root is found by Newton-Raphson (section 4.3). The solution is self-similar
in :math:`\xi = (x - x_0)/t` and is sampled as in sections 4.4-4.5; vacuum
generation, :math:`2(c_L+c_R)/(\gamma-1) \le u_R-u_L` (the pressure positivity
condition), is sampled as in section 4.6.
"""
from __future__ import annotations

import math

import attrs
import numpy as np

from ..errors import ParameterError, SphkitError

__all__ = ["RiemannState", "ExactRiemannSolver"]


def _check(test, expected: str):
    def validate(instance, attribute, value):
        if not (test(value) and math.isfinite(value)):
            raise ParameterError(f"RiemannState: {attribute.name} = {value!r}; expected {expected}")
    return validate


@attrs.frozen
class RiemannState:
    """Primitive state of one side of a Riemann problem.

    Parameters
    ----------
    rho : float
        Density, > 0.
    u : float
        Velocity.
    p : float
        Pressure, >= 0 (p = 0 is a cold gas).
    """

    rho: float = attrs.field(converter=float, validator=_check(lambda v: v > 0.0, "a finite value > 0"))
    u: float = attrs.field(converter=float, validator=_check(lambda v: True, "a finite value"))
    p: float = attrs.field(converter=float, validator=_check(lambda v: v >= 0.0, "a finite value >= 0"))


def _as_state(value, side: str) -> RiemannState:
    if isinstance(value, RiemannState):
        return value
    try:
        rho, u, p = value
    except (TypeError, ValueError):
        raise ParameterError(f"ExactRiemannSolver: {side} = {value!r}; expected a "
                             "RiemannState or a tuple (rho, u, p)") from None
    return RiemannState(rho, u, p)


class ExactRiemannSolver:
    r"""Exact solution of the Riemann problem for the 1D Euler equations (Toro ch. 4).

    Parameters
    ----------
    left, right : RiemannState or tuple (rho, u, p)
        States for :math:`x < x_0` and :math:`x > x_0` at :math:`t = 0`.
    gamma : float
        Ratio of specific heats, > 1.
    x0 : float
        Position of the initial discontinuity.
    tol : float
        Newton-Raphson stops when :math:`2|p_{k+1}-p_k|/(p_{k+1}+p_k) <` ``tol``
        (Toro section 4.3.2).
    max_iter : int
        Most Newton-Raphson iterations before :class:`~sphkit.errors.SphkitError`.

    Attributes
    ----------
    p_star, u_star : float
        Pressure and velocity of the star region. With vacuum generation
        ``p_star = 0`` and ``u_star = nan`` (there is no contact).
    rho_star_left, rho_star_right : float
        Densities either side of the contact: :math:`\rho_K (p_*/p_K)^{1/\gamma}`
        behind a rarefaction, :math:`\rho_K (p_* + g p_K)/(g p_* + p_K)`,
        :math:`g = (\gamma-1)/(\gamma+1)`, behind a shock (Toro section 4.4); 0 with vacuum.
    vacuum : bool
        Whether the initial data generate vacuum (Toro section 4.6).
    """

    def __init__(self, left, right, gamma: float = 1.4, x0: float = 0.0,
                 tol: float = 1e-12, max_iter: int = 100):
        self.left, self.right = _as_state(left, "left"), _as_state(right, "right")
        if not (gamma > 1.0 and math.isfinite(gamma)):
            raise ParameterError(f"ExactRiemannSolver: gamma = {gamma!r}; expected a finite value > 1")
        if not math.isfinite(x0):
            raise ParameterError(f"ExactRiemannSolver: x0 = {x0!r}; expected a finite value")
        if not (tol > 0.0 and tol < 1.0):
            raise ParameterError(f"ExactRiemannSolver: tol = {tol!r}; expected 0 < tol < 1")
        if int(max_iter) != max_iter or max_iter < 1:
            raise ParameterError(f"ExactRiemannSolver: max_iter = {max_iter!r}; expected an integer >= 1")
        self.gamma, self.x0 = float(gamma), float(x0)
        self.tol, self.max_iter = float(tol), int(max_iter)
        L, R, g = self.left, self.right, self.gamma
        self.c_left, self.c_right = math.sqrt(g * L.p / L.rho), math.sqrt(g * R.p / R.rho)
        du = R.u - L.u
        self.vacuum = 2.0 * (self.c_left + self.c_right) / (g - 1.0) <= du
        if self.vacuum:
            self.p_star, self.u_star, self.rho_star_left, self.rho_star_right = 0.0, math.nan, 0.0, 0.0
            return
        self.p_star = self._solve_pressure()
        fl, fr = self._f_k(self.p_star, L, self.c_left)[0], self._f_k(self.p_star, R, self.c_right)[0]
        self.u_star = 0.5 * (L.u + R.u) + 0.5 * (fr - fl)
        self.rho_star_left, self.rho_star_right = self._rho_star(L), self._rho_star(R)

    # -- star region ---------------------------------------------------------
    def _f_k(self, p: float, s: RiemannState, c: float) -> tuple[float, float]:
        """Toro's :math:`f_K(p)` and its derivative (sections 4.2, 4.3)."""
        g = self.gamma
        if p > s.p:                                   # shock
            a, b = 2.0 / ((g + 1.0) * s.rho), (g - 1.0) / (g + 1.0) * s.p
            q = math.sqrt(a / (p + b))
            return (p - s.p) * q, q * (1.0 - 0.5 * (p - s.p) / (p + b))
        if s.p == 0.0:                                # p == p_K == 0: cold gas, c_K = 0
            return 0.0, math.inf
        ratio = p / s.p                               # rarefaction
        f = 2.0 * c / (g - 1.0) * (ratio ** ((g - 1.0) / (2.0 * g)) - 1.0)
        return f, ratio ** (-(g + 1.0) / (2.0 * g)) / (s.rho * c)

    def _initial_guess(self) -> float:
        r"""Starting pressure (Toro section 4.3.2, adaptive choice as in section 9.5):
        primitive-variable (PVRS) :math:`p_{pv} = \tfrac12(p_L+p_R) - \tfrac18(u_R-u_L)(\rho_L+\rho_R)(c_L+c_R)`
        if p_max <= 2 p_min and p_min <= p_pv <= p_max; two-rarefaction
        :math:`p_{tr} = [(c_L+c_R-\tfrac{\gamma-1}2(u_R-u_L))/(c_L p_L^{-z}+c_R p_R^{-z})]^{1/z}`,
        :math:`z = (\gamma-1)/(2\gamma)`, if p_pv < p_min; else two-shock
        :math:`(g_L p_L + g_R p_R - (u_R-u_L))/(g_L+g_R)`, :math:`g_K = \sqrt{A_K/(p_{pv}+B_K)}`.
        A guess that is not > 0 is replaced by p_tr, or by a tiny p > 0."""
        L, R, g = self.left, self.right, self.gamma
        cl, cr, du = self.c_left, self.c_right, R.u - L.u
        p_min, p_max = min(L.p, R.p), max(L.p, R.p)
        tiny = self.tol * max(p_max, 0.5 * (L.rho + R.rho) * du * du)   # > 0 without vacuum
        p_pv = max(0.0, 0.5 * (L.p + R.p) - 0.125 * du * (L.rho + R.rho) * (cl + cr))
        z = (g - 1.0) / (2.0 * g)
        p_tr = math.nan
        if p_min > 0.0:     # numerator > 0 exactly when there is no vacuum
            p_tr = ((cl + cr - 0.5 * (g - 1.0) * du) / (cl / L.p ** z + cr / R.p ** z)) ** (1.0 / z)
        if p_min <= p_pv <= p_max and p_max <= 2.0 * p_min:
            guess = p_pv
        elif p_pv < p_min:
            guess = p_tr
        else:
            p0 = max(p_pv, tiny)
            gl = math.sqrt(2.0 / ((g + 1.0) * L.rho) / (p0 + (g - 1.0) / (g + 1.0) * L.p))
            gr = math.sqrt(2.0 / ((g + 1.0) * R.rho) / (p0 + (g - 1.0) / (g + 1.0) * R.p))
            guess = (gl * L.p + gr * R.p - du) / (gl + gr)
        if not guess > 0.0:
            guess = p_tr if p_tr > 0.0 else tiny
        return guess

    def _solve_pressure(self) -> float:
        """Newton-Raphson on f(p) = 0 (Toro section 4.3.2). An iterate <= 0 is
        replaced by tol times the previous one, which keeps p > 0 and, f being
        increasing and concave, puts the next iterates left of the root, whence
        Newton rises monotonically to it."""
        L, R = self.left, self.right
        p, f = self._initial_guess(), math.nan
        for _ in range(self.max_iter):
            fl, dl = self._f_k(p, L, self.c_left)
            fr, dr = self._f_k(p, R, self.c_right)
            f = fl + fr + R.u - L.u
            p_new = p - f / (dl + dr)
            if not p_new > 0.0:
                p_new = self.tol * p
            change = 2.0 * abs(p_new - p) / (p_new + p)
            p = p_new
            if change < self.tol:
                return p
        raise SphkitError(
            f"ExactRiemannSolver: Newton-Raphson did not converge in max_iter = {self.max_iter} "
            f"iterations (last p = {p!r}, residual f(p) = {f!r}, tol = {self.tol!r})")

    def _rho_star(self, s: RiemannState) -> float:
        g, ps = self.gamma, self.p_star
        if ps > s.p:
            r = (g - 1.0) / (g + 1.0)
            return s.rho * (ps + r * s.p) / (r * ps + s.p)
        return s.rho * (ps / s.p) ** (1.0 / g)

    def _shock_speed(self, s: RiemannState, sign: float) -> float:
        r"""Shock speed :math:`S_K = u_K \mp \sqrt{((\gamma+1)p_* + (\gamma-1)p_K)/(2\rho_K)}` (section 4.4)."""
        g = self.gamma
        return s.u + sign * math.sqrt(((g + 1.0) * self.p_star + (g - 1.0) * s.p) / (2.0 * s.rho))

    def wave_speeds(self) -> dict[str, float]:
        r"""Speeds of the waves, left to right.

        Returns
        -------
        dict
            ``'left_shock'`` or ``'left_head'``, ``'left_tail'`` (rarefaction:
            :math:`u_L - c_L` and :math:`u_* - c_{*L}`, :math:`c_{*L} = c_L (p_*/p_L)^{(\gamma-1)/(2\gamma)}`);
            ``'contact'`` (:math:`u_*`); ``'right_shock'`` or ``'right_tail'``,
            ``'right_head'``. With vacuum there is no ``'contact'`` and the tails
            are the vacuum fronts :math:`u_L + 2c_L/(\gamma-1)`, :math:`u_R - 2c_R/(\gamma-1)`
            (Toro section 4.6).
        """
        L, R, g = self.left, self.right, self.gamma
        z = (g - 1.0) / (2.0 * g)
        out: dict[str, float] = {}
        if self.vacuum:
            out["left_head"], out["left_tail"] = L.u - self.c_left, L.u + 2.0 * self.c_left / (g - 1.0)
            out["right_tail"], out["right_head"] = R.u - 2.0 * self.c_right / (g - 1.0), R.u + self.c_right
            return out
        if self.p_star > L.p:
            out["left_shock"] = self._shock_speed(L, -1.0)
        else:
            out["left_head"] = L.u - self.c_left
            out["left_tail"] = self.u_star - self.c_left * (self.p_star / L.p) ** z
        out["contact"] = self.u_star
        if self.p_star > R.p:
            out["right_shock"] = self._shock_speed(R, +1.0)
        else:
            out["right_tail"] = self.u_star + self.c_right * (self.p_star / R.p) ** z
            out["right_head"] = R.u + self.c_right
        return out

    # -- sampling ------------------------------------------------------------
    def _fan(self, xi: np.ndarray, s: RiemannState, c: float, sign: float):
        r"""Inside a rarefaction fan (Toro section 4.5); sign = -1 left, +1 right:
        :math:`w = \tfrac2{\gamma+1} \mp \tfrac{\gamma-1}{(\gamma+1)c_K}(u_K-\xi)`,
        :math:`\rho = \rho_K w^{2/(\gamma-1)}`, :math:`p = p_K w^{2\gamma/(\gamma-1)}`,
        :math:`v = \tfrac2{\gamma+1}(\pm c_K + \tfrac{\gamma-1}2 u_K + \xi)` (upper sign left)."""
        g = self.gamma
        w = 2.0 / (g + 1.0) - sign * (g - 1.0) / ((g + 1.0) * c) * (s.u - xi)
        return (s.rho * w ** (2.0 / (g - 1.0)),
                2.0 / (g + 1.0) * (-sign * c + 0.5 * (g - 1.0) * s.u + xi),
                s.p * w ** (2.0 * g / (g - 1.0)))

    def sample(self, x, t: float) -> dict[str, np.ndarray]:
        r"""The solution at positions ``x`` and time ``t``.

        Parameters
        ----------
        x : array_like
            Positions (any shape).
        t : float
            Time, >= 0. At ``t = 0`` the initial states are returned (``x < x0``
            left, ``x >= x0`` right).

        Returns
        -------
        dict of numpy.ndarray
            ``'rho'``, ``'v'`` (velocity), ``'p'`` and ``'u'``, the specific
            internal energy :math:`p/((\gamma-1)\rho)`, each shaped like ``x``.
            In a vacuum region rho = p = u = 0 and v = (x - x0)/t, which joins
            the velocities at the two vacuum fronts continuously.
        """
        if not (t >= 0.0 and math.isfinite(t)):
            raise ParameterError(f"ExactRiemannSolver.sample: t = {t!r}; expected a finite value >= 0")
        x = np.asarray(x, dtype=float)
        L, R, g = self.left, self.right, self.gamma
        rho, v, p = np.empty_like(x), np.empty_like(x), np.empty_like(x)

        def put(mask, values):
            for arr, val in zip((rho, v, p), values):
                arr[mask] = val[mask] if isinstance(val, np.ndarray) else val

        if t == 0.0:
            put(x < self.x0, (L.rho, L.u, L.p))
            put(x >= self.x0, (R.rho, R.u, R.p))
        else:
            xi = (x - self.x0) / t
            ws = self.wave_speeds()
            if self.vacuum:                           # Toro section 4.6
                inner_l, inner_r = xi < ws["left_tail"], xi > ws["right_tail"]
                put(~inner_l & ~inner_r, (0.0, xi, 0.0))
            else:
                inner_l = xi < self.u_star
                inner_r = ~inner_l
            for side, s, c, sign, inner in (("left", L, self.c_left, -1.0, inner_l),
                                            ("right", R, self.c_right, 1.0, inner_r)):
                # sign * (xi - speed) > 0 means "outside of that wave" on this side
                if f"{side}_shock" in ws:
                    outer = inner & (sign * (xi - ws[f"{side}_shock"]) > 0.0)
                    star, fan = inner & ~outer, None
                else:
                    outer = inner & (sign * (xi - ws[f"{side}_head"]) > 0.0)
                    fan, star = inner & ~outer, None
                    if not self.vacuum:
                        star = fan & (sign * (xi - ws[f"{side}_tail"]) < 0.0)
                        fan &= ~star
                put(outer, (s.rho, s.u, s.p))
                if star is not None:
                    rs = self.rho_star_left if side == "left" else self.rho_star_right
                    put(star, (rs, self.u_star, self.p_star))
                if fan is not None and fan.any():
                    for arr, val in zip((rho, v, p), self._fan(xi[fan], s, c, sign)):
                        arr[fan] = val
        with np.errstate(divide="ignore", invalid="ignore"):
            u = np.where(rho > 0.0, p / ((g - 1.0) * rho), 0.0)
        return {"rho": rho, "v": v, "p": p, "u": u}
