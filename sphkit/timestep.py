r"""Named timestep constraints.

Each constraint returns the largest stable step and the particle that set
it; the :class:`TimestepPolicy` takes the smallest and records which
constraint bound, so every run can say what limited it.
"""
from __future__ import annotations

import abc
from typing import ClassVar

import attrs
import numpy as np

from .errors import ParameterError

__all__ = ["Constraint", "CFL", "ForceCriterion", "EnergyCriterion", "Approach",
           "TimestepPolicy", "StepInfo"]


def _courant(instance, attribute, value):
    if not 0 < value <= 1:
        raise ParameterError(f"{type(instance).__name__}.{attribute.name} = {value!r}; "
                             "expected 0 < value <= 1")


@attrs.define(frozen=True)
class StepInfo:
    """What the policy proposed: ``dt``, the binding constraint and its particle."""

    dt: float
    constraint: str
    index: int


@attrs.define(frozen=True)
class Constraint(abc.ABC):
    """A named timestep limit."""

    name: ClassVar[str] = ""

    @abc.abstractmethod
    def per_particle(self, state) -> np.ndarray:
        """Largest stable dt of each particle (``inf`` where unconstrained).

        ``state`` offers ``h``, ``vsig``, ``a``, ``u``, ``dudt`` arrays of the
        last right-hand-side evaluation.
        """


@attrs.define(frozen=True)
class CFL(Constraint):
    r"""Courant condition with the viscous signal speed, :math:`dt_i = C h_i / v_{sig,i}`.

    :math:`v_{sig,i} = \max(c_i, \max_j v_{sig,ij})` includes the viscous
    term (Monaghan 1989, 1992).
    """

    name: ClassVar[str] = "cfl"
    C: float = attrs.field(default=0.3, validator=_courant)

    def per_particle(self, state):
        vsig = state.vsig
        with np.errstate(divide="ignore"):
            return np.where(vsig > 0, self.C * state.h / np.where(vsig > 0, vsig, 1.0), np.inf)


@attrs.define(frozen=True)
class ForceCriterion(Constraint):
    r"""Force criterion :math:`dt_i = C \sqrt{h_i/|a_i|}` (Monaghan 1992)."""

    name: ClassVar[str] = "force"
    C: float = attrs.field(default=0.25, validator=_courant)

    def per_particle(self, state):
        amag = np.sqrt(np.einsum("ij,ij->i", state.a, state.a))
        with np.errstate(divide="ignore"):
            return np.where(amag > 0, self.C * np.sqrt(state.h / np.where(amag > 0, amag, 1.0)),
                            np.inf)


@attrs.define(frozen=True)
class EnergyCriterion(Constraint):
    r"""Cooling limit :math:`dt_i = C u_i / |du_i/dt|` where u falls.

    Keeps u positive in strong rarefactions and near vacuum.
    """

    name: ClassVar[str] = "energy"
    C: float = attrs.field(default=0.3, validator=_courant)

    def per_particle(self, state):
        du = state.dudt
        falling = du < 0
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(falling, self.C * state.u / np.where(falling, -du, 1.0), np.inf)


@attrs.define(frozen=True, eq=False)
class Approach(Constraint):
    r"""Close-encounter limit between bodies that do not yet touch.

    The local constraints see only neighbours: two bodies approaching
    across empty space can pass through each other in one step, each
    step longer than a crossing, with every constraint satisfied. For
    bodies labelled by ``bodies`` (an integer per particle), with centres
    of mass :math:`\mathbf X_a`, velocities :math:`\mathbf V_a` and radii
    :math:`R_a` (the farthest particle from the centre), every pair that
    closes at speed :math:`w = -\hat{\mathbf d}\cdot(\mathbf V_a - \mathbf V_b) > 0`
    limits the step of its particles to

    .. math:: dt = C\,\max(d - R_a - R_b,\ h_{min}) / w

    so the gap closes by at most a fraction C of itself per step, and by
    at most C h_min once the bodies touch. Bodies moving apart do not
    constrain the step.
    """

    name: ClassVar[str] = "approach"
    bodies: np.ndarray = attrs.field(converter=lambda b: np.asarray(b, dtype=np.int64))
    C: float = attrs.field(default=0.3, validator=_courant)
    _inv: np.ndarray = attrs.field(init=False, repr=False)
    _nb: int = attrs.field(init=False, repr=False)

    def __attrs_post_init__(self):
        # the bodies never change: label each particle by its body's index once
        labels, inv = np.unique(self.bodies, return_inverse=True)
        object.__setattr__(self, "_inv", inv.reshape(-1))
        object.__setattr__(self, "_nb", labels.size)

    def per_particle(self, state):
        x, v, m, h = state.x, state.v, state.m, state.h
        out = np.full(h.shape, np.inf)
        if x is None or v is None or m is None:
            return out
        inv, nb = self._inv, self._nb
        mass = np.bincount(inv, weights=m, minlength=nb)
        com = np.stack([np.bincount(inv, weights=m * x[:, k], minlength=nb)
                        for k in range(x.shape[1])], axis=1) / mass[:, None]
        vel = np.stack([np.bincount(inv, weights=m * v[:, k], minlength=nb)
                        for k in range(v.shape[1])], axis=1) / mass[:, None]
        d2 = ((x - com[inv]) ** 2).sum(axis=1)
        rad2 = np.zeros(nb)
        np.maximum.at(rad2, inv, d2)
        rad = np.sqrt(rad2)
        hmin = float(h.min())
        dt_body = np.full(nb, np.inf)
        for ia in range(nb):
            for ib in range(ia + 1, nb):
                d = com[ib] - com[ia]
                dist = float(np.sqrt(d @ d))
                if dist == 0.0:
                    continue
                closing = -float(d @ (vel[ib] - vel[ia])) / dist
                if closing <= 0.0:
                    continue
                dt = self.C * max(dist - rad[ia] - rad[ib], hmin) / closing
                dt_body[ia] = min(dt_body[ia], dt)
                dt_body[ib] = min(dt_body[ib], dt)
        return dt_body[inv]


def _default_constraints():
    return (CFL(), ForceCriterion())


@attrs.define(frozen=True)
class TimestepPolicy:
    """The smallest of several named constraints, within ``[dt_min, dt_max]``.

    Parameters
    ----------
    constraints : tuple of Constraint
        Default: CFL (C = 0.3) and the force criterion (C = 0.25).
    dt_max : float
        Upper bound (``inf`` by default).
    dt_min : float
        Floor: a step below it stops the run with
        :class:`~sphkit.errors.TimestepCollapse`. Default 1e-12.
    """

    constraints: tuple = attrs.field(factory=_default_constraints, converter=tuple)
    dt_max: float = np.inf
    dt_min: float = 1e-12

    def __attrs_post_init__(self):
        if not self.constraints:
            raise ParameterError("TimestepPolicy needs at least one constraint")
        if not 0 <= self.dt_min < self.dt_max:
            raise ParameterError(f"TimestepPolicy: dt_min = {self.dt_min!r}, dt_max = "
                                 f"{self.dt_max!r}; expected 0 <= dt_min < dt_max")

    def propose(self, state, movable=None) -> StepInfo:
        """The binding constraint's step for the current state."""
        best = StepInfo(float(self.dt_max), "dt_max", -1)
        for c in self.constraints:
            dts = c.per_particle(state)
            if movable is not None:
                dts = np.where(movable, dts, np.inf)
            k = int(np.argmin(dts))
            if dts[k] < best.dt:
                best = StepInfo(float(dts[k]), c.name, k)
        return best
