r"""Time integrators.

An integrator advances a :class:`~sphkit.simulation.Simulation` from ``t0``
to exactly ``t1``. It talks to the simulation through four calls:
``get_state()`` / ``set_state(x, v, u, w)``, ``derivatives(x, v, u, w, t)``
(one right-hand-side evaluation, returning ``(a, dudt, dw)``),
``propose_dt()`` (the timestep policy on the last evaluation) and
``end_step(t, dt, info)`` (guards, bookkeeping, observers). ``w`` is the
(N, k) array of the evolved per-particle fields (:mod:`sphkit.fields`),
``dw`` their rates; an integrator advances them exactly as it advances
``u``, and with no such field they are (N, 0) arrays that cost nothing.

Runge-Kutta variants that differ only in coefficients are data: a
:class:`ButcherTableau` subclass of :class:`ExplicitRK`.
"""
from __future__ import annotations

import abc
from typing import ClassVar

import attrs
import numpy as np

from .errors import NumericalError, ParameterError, did_you_mean
from .timestep import StepInfo
from .validators import number, optional, positive

__all__ = ["Integrator", "ExplicitRK", "RK4", "Heun", "Euler", "Leapfrog", "SolveIVP",
           "INTEGRATORS", "get_integrator"]

#: name -> Integrator subclass
INTEGRATORS: dict[str, type["Integrator"]] = {}


#: a fixed step, or None for an adaptive one
_dt_check = optional(number(gt=0, expected="dt > 0 or None for an adaptive step"))


def _remaining(t, t1):
    return t1 - t > 1e-12 * max(1.0, abs(t1))


@attrs.define
class Integrator(abc.ABC):
    """Abstract integrator."""

    name: ClassVar[str] = ""
    #: formal order of accuracy (used by the convergence tests)
    order: ClassVar[int] = 0

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        if cls.__dict__.get("name") and not getattr(cls, "__abstractmethods__", None):
            INTEGRATORS[cls.name] = cls

    @abc.abstractmethod
    def advance(self, sim, t0: float, t1: float) -> None:
        """Advance ``sim`` from ``t0`` to exactly ``t1``."""

    def _step_size(self, sim, dt, t, t1):
        if dt is None:
            info = sim.propose_dt()
        else:
            info = StepInfo(float(dt), "fixed", -1)
        rem = t1 - t
        if rem <= info.dt * (1 + 1e-9):  # round-off: the last step lands on t1
            return rem, info
        h = info.dt
        # avoid a sliver of a last step: split the remainder evenly
        if t + h < t1 and t1 - (t + h) < 0.1 * h:
            h = 0.5 * (t1 - t)
        return h, info


@attrs.define
class ExplicitRK(Integrator):
    r"""Explicit Runge-Kutta method from a Butcher tableau (class attributes
    ``A``, ``b``, ``c``).

    Parameters
    ----------
    dt : float or None
        Fixed step; ``None`` asks the timestep policy before every step.
    """

    dt: float | None = attrs.field(default=None, validator=_dt_check)
    A: ClassVar[tuple] = ()
    b: ClassVar[tuple] = ()
    c: ClassVar[tuple] = ()

    def advance(self, sim, t0, t1):
        t = t0
        A, b, c = self.A, self.b, self.c
        while _remaining(t, t1):
            y0 = sim.get_state()                      # (x, v, u, w)
            ks = []
            a, du, dw = sim.derivatives(*y0, t)
            dt, info = self._step_size(sim, self.dt, t, t1)
            ks.append((y0[1], a, du, dw))
            for s in range(1, len(b)):
                y = _combine(y0, dt, A[s], ks)
                a, du, dw = sim.derivatives(*y, t + c[s] * dt)
                ks.append((y[1], a, du, dw))
            sim.set_state(*_combine(y0, dt, b, ks))
            t += dt
            sim.end_step(t, dt, info)


def _combine(y0, dt, coefs, ks):
    """``y0 + dt * sum(coef * k)`` for each of (x, v, u, w), in new arrays
    (the sums in the tableau's order, as a hand-written stage would add them)."""
    y = [a.copy() for a in y0]
    for coef, k in zip(coefs, ks):
        if coef:
            for a, ka in zip(y, k):
                a += dt * coef * ka
    return tuple(y)


@attrs.define
class RK4(ExplicitRK):
    """Classical fourth-order Runge-Kutta (the course report's 1D choice)."""

    name: ClassVar[str] = "rk4"
    order: ClassVar[int] = 4
    A: ClassVar[tuple] = ((), (0.5,), (0.0, 0.5), (0.0, 0.0, 1.0))
    b: ClassVar[tuple] = (1 / 6, 1 / 3, 1 / 3, 1 / 6)
    c: ClassVar[tuple] = (0.0, 0.5, 0.5, 1.0)


@attrs.define
class Heun(ExplicitRK):
    """Heun's second-order method (explicit trapezoid)."""

    name: ClassVar[str] = "heun"
    order: ClassVar[int] = 2
    A: ClassVar[tuple] = ((), (1.0,))
    b: ClassVar[tuple] = (0.5, 0.5)
    c: ClassVar[tuple] = (0.0, 1.0)


@attrs.define
class Euler(ExplicitRK):
    """Forward Euler, first order (a baseline, not for production)."""

    name: ClassVar[str] = "euler"
    order: ClassVar[int] = 1
    A: ClassVar[tuple] = ((),)
    b: ClassVar[tuple] = (1.0,)
    c: ClassVar[tuple] = (0.0,)


@attrs.define
class Leapfrog(Integrator):
    r"""Kick-drift-kick leapfrog, second order, with an adaptive global step.

    .. math::
        v^{n+1/2} = v^n + \tfrac{dt}{2} a^n,\quad x^{n+1} = x^n + dt\, v^{n+1/2},\quad
        v^{n+1} = v^{n+1/2} + \tfrac{dt}{2} a^{n+1}

    and likewise for u and the evolved per-particle fields ``w``. The forces
    at :math:`n+1` are evaluated with the
    predicted :math:`v^n + dt\,a^n`, :math:`u^n + dt\,\dot u^n` (needed by the
    viscosity and the pressure) and reused as the first kick of the next
    step, so each step costs one right-hand side.

    Parameters
    ----------
    dt : float or None
        Fixed step; ``None`` (default) uses the timestep policy.
    """

    name: ClassVar[str] = "leapfrog"
    order: ClassVar[int] = 2
    dt: float | None = attrs.field(default=None, validator=_dt_check)

    def advance(self, sim, t0, t1):
        t = t0
        while _remaining(t, t1):
            x, v, u, w = sim.get_state()
            cached = sim.cached_derivatives()
            if cached is None:
                a, du, dw = sim.derivatives(x, v, u, w, t)
            else:
                a, du, dw = cached
            dt, info = self._step_size(sim, self.dt, t, t1)
            vh = v + 0.5 * dt * a
            uh = u + 0.5 * dt * du
            wh = w + 0.5 * dt * dw
            x = x + dt * vh
            a1, du1, dw1 = sim.derivatives(x, v + dt * a, u + dt * du, w + dt * dw, t + dt)
            sim.set_state(x, vh + 0.5 * dt * a1, uh + 0.5 * dt * du1, wh + 0.5 * dt * dw1)
            sim.keep_derivatives()
            t += dt
            sim.end_step(t, dt, info)


_IVP_METHODS = ("RK45", "RK23", "DOP853", "Radau", "BDF", "LSODA")


@attrs.define
class SolveIVP(Integrator):
    """Wrapper around :func:`scipy.integrate.solve_ivp` (the report's 3D choice).

    The whole state (x, v, u where it evolves, and the evolved per-particle
    fields) is one vector. Explicit
    methods (RK45, DOP853) suit most runs; the implicit Radau and BDF build a
    finite-difference Jacobian of size (2 dim + 1) N squared and are meant
    for small stiff problems.

    Parameters
    ----------
    method : str
        One of RK45, RK23, DOP853, Radau, BDF, LSODA.
    rtol, atol : float
        Error-control tolerances.
    max_step : float
        Largest step the solver may take.
    """

    name: ClassVar[str] = "solve_ivp"
    order: ClassVar[int] = 5
    method: str = "RK45"
    rtol: float = attrs.field(default=1e-6, validator=positive)
    atol: float = attrs.field(default=1e-9, validator=positive)
    max_step: float = attrs.field(default=np.inf, validator=number(gt=0, finite=False))

    def __attrs_post_init__(self):
        if self.method not in _IVP_METHODS:
            raise ParameterError(f"SolveIVP.method = {self.method!r}"
                                 f"{did_you_mean(self.method, _IVP_METHODS)}; "
                                 f"expected one of {', '.join(_IVP_METHODS)}")

    def advance(self, sim, t0, t1):
        from scipy.integrate import solve_ivp

        x, v, u, w = sim.get_state()
        shape, wshape = x.shape, w.shape
        nx = x.size
        evolve_u = sim.evolves_u
        nu = u.size if evolve_u else 0

        def unpack(y):
            X = y[:nx].reshape(shape)
            V = y[nx:2 * nx].reshape(shape)
            U = y[2 * nx:2 * nx + nu] if evolve_u else u
            W = y[2 * nx + nu:].reshape(wshape)
            return X, V, U, W

        def fun(t, y):
            X, V, U, W = unpack(y)
            a, du, dw = sim.derivatives(X, V, U, W, t)
            parts = [V.ravel(), a.ravel()]
            if evolve_u:
                parts.append(du)
            parts.append(dw.ravel())
            return np.concatenate(parts)

        y0 = np.concatenate([x.ravel(), v.ravel()] + ([u] if evolve_u else []) + [w.ravel()])
        sol = solve_ivp(fun, (t0, t1), y0, method=self.method, rtol=self.rtol,
                        atol=self.atol, max_step=self.max_step)
        if sol.status != 0:
            raise NumericalError(f"solve_ivp ({self.method}) failed at t = {sol.t[-1]:.6g}: "
                                 f"{sol.message}", t=float(sol.t[-1]), field="solve_ivp")
        X, V, U, W = unpack(sol.y[:, -1])
        sim.set_state(X.copy(), V.copy(), np.array(U, dtype=float), W.copy())
        nsteps = max(sol.t.size - 1, 1)
        dt = (t1 - t0) / nsteps
        sim.end_step(t1, dt, StepInfo(dt, f"{self.method} error control", -1), steps=nsteps)


def get_integrator(name: str, **kwargs) -> Integrator:
    """Build the registered integrator ``name``; unknown names suggest the nearest."""
    try:
        cls = INTEGRATORS[name]
    except KeyError:
        raise ParameterError(f"unknown integrator {name!r}{did_you_mean(name, INTEGRATORS)}; "
                             f"known: {', '.join(sorted(INTEGRATORS))}") from None
    return cls(**kwargs)
