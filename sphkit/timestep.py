r"""Named timestep constraints.

Each constraint returns the largest stable step and the particle that set
it; the :class:`TimestepPolicy` takes the smallest and records which
constraint bound, so every run can say what limited it.
"""
from __future__ import annotations

import abc
import math
from typing import ClassVar

import attrs
import numpy as np

from .errors import NumericalError, ParameterError, format_indices
from .validators import in_range, number

__all__ = ["Constraint", "CFL", "ForceCriterion", "EnergyCriterion", "Approach",
           "TimestepPolicy", "StepInfo"]


#: a Courant-like factor, 0 < C <= 1
_courant = in_range(0, 1, lo_open=True)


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
        # h > 0 and vsig >= 0 (finite): vsig = 0 gives inf, unconstrained
        # (0 / 0 or a NaN gives NaN, which the policy reports)
        with np.errstate(divide="ignore", invalid="ignore"):
            return self.C * state.h / state.vsig


def _norm2(a):
    """``|a_i|^2`` of each row of an (N, dim) array, the components added in
    a fixed order: in 3D (x^2 + z^2) + y^2, the order in which the
    ``np.einsum("ij,ij->i", a, a)`` this replaced added them (numpy 2.x),
    so that the runs measured with it stay the same to the bit, while the
    order no longer depends on numpy's version; :func:`_fused_loop` adds
    them in the same order."""
    q = a * a
    if q.shape[1] == 3:
        return (q[:, 0] + q[:, 2]) + q[:, 1]
    return q.sum(axis=1) if q.shape[1] != 2 else q[:, 0] + q[:, 1]


@attrs.define(frozen=True)
class ForceCriterion(Constraint):
    r"""Force criterion :math:`dt_i = C \sqrt{h_i/|a_i|}` (Monaghan 1992)."""

    name: ClassVar[str] = "force"
    C: float = attrs.field(default=0.25, validator=_courant)

    def per_particle(self, state):
        amag = np.sqrt(_norm2(np.asarray(state.a)))
        # h > 0 and a finite: a = 0 gives inf, unconstrained
        with np.errstate(divide="ignore", invalid="ignore"):
            return self.C * np.sqrt(state.h / amag)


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
    _order: np.ndarray | None = attrs.field(init=False, repr=False)
    _starts: np.ndarray = attrs.field(init=False, repr=False)
    _sizes: np.ndarray = attrs.field(init=False, repr=False)

    def __attrs_post_init__(self):
        # the bodies never change: label each particle by its body's index, and
        # group the particles body by body (no gather where they already are)
        labels, inv = np.unique(self.bodies, return_inverse=True)
        inv = inv.reshape(-1)
        order = np.argsort(inv, kind="stable")
        sizes = np.bincount(inv, minlength=labels.size)
        object.__setattr__(self, "_inv", inv)
        object.__setattr__(self, "_nb", labels.size)
        object.__setattr__(self, "_order", None if np.all(order == np.arange(inv.size)) else order)
        object.__setattr__(self, "_starts", np.concatenate([[0], np.cumsum(sizes)[:-1]]))
        object.__setattr__(self, "_sizes", sizes)

    def per_particle(self, state):
        x, v, m, h = state.x, state.v, state.m, state.h
        if x is None or v is None or m is None or h.size == 0:
            return np.full(h.shape, np.inf)
        if h.size != self._inv.size:
            raise ParameterError(f"Approach: {self._inv.size} body labels for {h.size} "
                                 "particles; expected one label per particle")
        if self._order is not None:
            x, v, m = x[self._order], v[self._order], m[self._order]
        # per body (the particles grouped body by body): centre of mass,
        # velocity and radius, the farthest particle from the centre
        com, vel, rad = [], [], []
        for a, k in zip(self._starts.tolist(), self._sizes.tolist()):
            X, mk = x[a:a + k], m[a:a + k]
            M = mk.sum()
            c = (mk @ X) / M
            com.append(c.tolist())
            vel.append(((mk @ v[a:a + k]) / M).tolist())
            D = X - c
            rad.append(math.sqrt(float(np.einsum("ij,ij->i", D, D).max())))
        hmin = float(h.min())
        nb = self._nb
        dt_body = [math.inf] * nb
        for ia in range(nb):
            for ib in range(ia + 1, nb):
                d = [b - a for a, b in zip(com[ia], com[ib])]
                dist = math.sqrt(sum(c * c for c in d))
                if dist == 0.0:
                    continue
                closing = -sum(c * (b - a) for c, a, b in zip(d, vel[ia], vel[ib])) / dist
                if closing <= 0.0:
                    continue
                dt = self.C * max(dist - rad[ia] - rad[ib], hmin) / closing
                dt_body[ia] = min(dt_body[ia], dt)
                dt_body[ib] = min(dt_body[ib], dt)
        return np.asarray(dt_body)[self._inv]


def _default_constraints():
    return (CFL(), ForceCriterion())


def _constraints(value) -> tuple:
    """Converter: the policy's constraints as a tuple of :class:`Constraint` instances.

    One constraint, not in a list, is refused with the hint to list it
    (``constraints=[CFL()]``); so is a class given for an instance.
    """
    name = "TimestepPolicy.constraints"
    if isinstance(value, Constraint):
        raise ParameterError(f"{name} = {value!r}; expected a list of timestep constraints: "
                             f"give a list: constraints=[{type(value).__name__}()]")
    if isinstance(value, (str, bytes)) or not np.iterable(value):
        raise ParameterError(f"{name} = {value!r}; expected a list of timestep constraints, "
                             "e.g. constraints=[CFL(), ForceCriterion()]")
    value = tuple(value)
    for i, c in enumerate(value):
        if not isinstance(c, Constraint):
            kind = "class" if isinstance(c, type) else type(c).__name__
            article = "an" if kind[0].lower() in "aeiou" else "a"
            hint = ", e.g. CFL()"
            if isinstance(c, type) and issubclass(c, Constraint):
                hint = f" (an instance: {c.__name__}())"
            raise ParameterError(f"{name}[{i}] = {c!r} ({article} {kind}); expected a "
                                 f"timestep Constraint{hint}")
    return value


@attrs.define(frozen=True)
class TimestepPolicy:
    """The smallest of several named constraints, within ``[dt_min, dt_max]``.

    Parameters
    ----------
    constraints : list or tuple of Constraint
        Default: CFL (C = 0.3) and the force criterion (C = 0.25). Kept as
        a tuple; anything but Constraint instances is refused.
    dt_max : float
        Upper bound (``inf`` by default).
    dt_min : float
        Floor: a step below it stops the run with
        :class:`~sphkit.errors.TimestepCollapse`. Default 1e-12.
    """

    constraints: tuple = attrs.field(factory=_default_constraints, converter=_constraints)
    dt_max: float = attrs.field(default=np.inf, validator=number(gt=0, finite=False))
    dt_min: float = attrs.field(default=1e-12, validator=number(ge=0))

    def __attrs_post_init__(self):
        if not self.constraints:
            raise ParameterError("TimestepPolicy needs at least one constraint")
        if not 0 <= self.dt_min < self.dt_max:
            raise ParameterError(f"TimestepPolicy: dt_min = {self.dt_min!r}, dt_max = "
                                 f"{self.dt_max!r}; expected 0 <= dt_min < dt_max")

    def propose(self, state, movable=None) -> StepInfo:
        """The binding constraint's step for the current state.

        A constraint that gives NaN for some particle (from a non-finite
        input) raises :class:`~sphkit.errors.NumericalError` naming those
        particles, rather than dropping out of the minimum.
        """
        best = StepInfo(float(self.dt_max), "dt_max", -1)
        for c in self.constraints:
            dts = c.per_particle(state)
            if movable is not None:
                dts = np.where(movable, dts, np.inf)
            k = int(np.argmin(dts))
            if dts[k] != dts[k]:     # argmin stops at the first NaN
                bad = np.flatnonzero(np.isnan(dts))
                raise NumericalError(
                    f"timestep constraint '{c.name}' gave dt = nan at particle(s) "
                    f"{format_indices(bad)}; expected a step > 0 (a non-finite h, vsig, a, "
                    "u or du/dt, or h = 0, in the last evaluation)", field="dt", indices=bad)
            if dts[k] < best.dt:
                best = StepInfo(float(dts[k]), c.name, k)
        return best

    def per_particle(self, state, movable=None) -> tuple[np.ndarray, np.ndarray]:
        """Each particle's step and the constraint that set it: ``(dt, which)``,
        ``which`` indexing :attr:`constraints` (-1: ``dt_max``). Particles not
        ``movable`` get ``dt_max``. For individual time steps
        (:mod:`sphkit.bins`); :meth:`propose` is its minimum. A NaN raises as
        in :meth:`propose`."""
        fused = _fused_per_particle(self, state, movable)
        if fused is not None:
            return fused
        n = state.h.shape[0]
        dt = np.full(n, float(self.dt_max))
        which = np.full(n, -1, dtype=np.int64)
        for k, c in enumerate(self.constraints):
            dts = np.asarray(c.per_particle(state), dtype=float)
            if movable is not None:
                dts = np.where(movable, dts, np.inf)
            # (the minimum is NaN where any value is: one pass, no mask)
            if dts.size and np.isnan(dts.min()):
                bad = np.flatnonzero(np.isnan(dts))
                raise NumericalError(
                    f"timestep constraint '{c.name}' gave dt = nan at particle(s) "
                    f"{format_indices(bad)}; expected a step > 0 (a non-finite h, vsig, a, "
                    "u or du/dt, or h = 0, in the last evaluation)", field="dt", indices=bad)
            less = dts < dt
            np.copyto(dt, dts, where=less)
            which[less] = k
        return dt, which


#: the constraints :func:`_fused_per_particle` evaluates in one loop (their code there)
_FUSED = {CFL: 0, ForceCriterion: 1, EnergyCriterion: 2}
_FUSED_KERNEL = None


def _fused_loop(kinds, Cs, h, vsig, a, u, dudt, movable, dt_max, dt, which):
    """:meth:`TimestepPolicy.per_particle` of the built-in constraints without
    its temporary arrays: each constraint's expression in numpy's order of
    operations (the same numbers to the bit), the minimum taken the same
    way, in one loop per constraint that the compiler vectorises (the
    square roots and divisions are most of the cost: at 110 592 particles
    the numpy path took ~2.4 ms, this loop ~0.6 ms, ~1 ms with its fresh
    output arrays). Returns whether any value was NaN (the caller then
    takes the numpy path, which raises with the particles named)."""
    nan = False
    n = h.shape[0]
    dim = a.shape[1]
    for i in range(n):
        dt[i] = dt_max
        which[i] = -1
    s = np.empty(n if 1 in kinds else 0)
    for i in range(s.shape[0]):
        # the order of _norm2
        if dim == 3:
            s[i] = (a[i, 0] * a[i, 0] + a[i, 2] * a[i, 2]) + a[i, 1] * a[i, 1]
        elif dim == 2:
            s[i] = a[i, 0] * a[i, 0] + a[i, 1] * a[i, 1]
        else:
            s[i] = a[i, 0] * a[i, 0]
    for k in range(kinds.shape[0]):
        kind = kinds[k]
        C = Cs[k]
        if kind == 0:
            for i in range(n):
                d = C * h[i] / vsig[i]
                nan |= d != d
                less = d < dt[i]
                dt[i] = d if less else dt[i]
                which[i] = k if less else which[i]
        elif kind == 1:
            for i in range(n):
                d = C * np.sqrt(h[i] / np.sqrt(s[i]))
                nan |= d != d
                less = d < dt[i]
                dt[i] = d if less else dt[i]
                which[i] = k if less else which[i]
        else:
            for i in range(n):
                du = dudt[i]
                d = C * u[i] / -du if du < 0 else np.inf
                nan |= d != d
                less = d < dt[i]
                dt[i] = d if less else dt[i]
                which[i] = k if less else which[i]
    if movable.shape[0]:
        # (after the loops, which then vectorise: a particle not movable keeps
        # dt_max, as where(movable, dts, inf) leaves it; a NaN there sends the
        # call to the numpy path, which gives the same)
        for i in range(n):
            if not movable[i]:
                dt[i] = dt_max
                which[i] = -1
    return nan


def _fused_per_particle(policy, state, movable):
    """``(dt, which)`` of :meth:`TimestepPolicy.per_particle` in one compiled
    pass where every constraint is a built-in one of :data:`_FUSED`, the
    state's arrays are float64 of the usual shapes (1 to 3 dimensions) and
    numba is already loaded (a compiled run's individual time steps: ~25
    passes over N arrays in numpy); None elsewhere, or where a value is NaN
    (the numpy path then gives the answer, or the error)."""
    import sys

    global _FUSED_KERNEL
    kinds = [_FUSED.get(type(c)) for c in policy.constraints]
    if None in kinds or "numba" not in sys.modules:
        return None
    # float64 arrays of the expected shapes only (numpy computes other dtypes
    # in their own precision, and broadcasts or refuses other shapes)
    h = state.h
    need = [h]
    if 0 in kinds:
        need.append(state.vsig)
    if 2 in kinds:
        need += [state.u, state.dudt]
    a = state.a if 1 in kinds else None
    if not all(isinstance(q, np.ndarray) and q.dtype == np.float64 for q in need + [a]
               if q is not None):
        return None
    n = h.shape[0]
    if any(q.shape != (n,) for q in need) or (a is not None and (
            a.ndim != 2 or a.shape[0] != n or a.shape[1] not in (1, 2, 3))):
        return None
    if movable is not None and np.shape(movable) != (n,):
        return None
    h = np.ascontiguousarray(h)
    vsig = np.ascontiguousarray(state.vsig) if 0 in kinds else h
    a = np.ascontiguousarray(a) if a is not None else np.zeros((n, 1))
    u = np.ascontiguousarray(state.u) if 2 in kinds else h
    dudt = np.ascontiguousarray(state.dudt) if 2 in kinds else h
    if _FUSED_KERNEL is None:
        import numba

        _FUSED_KERNEL = numba.njit(cache=True, error_model="numpy")(_fused_loop)
    mov = np.zeros(0, dtype=np.bool_) if movable is None else np.asarray(movable, dtype=np.bool_)
    dt = np.empty(n)
    which = np.empty(n, dtype=np.int64)
    Cs = np.array([float(c.C) for c in policy.constraints])
    if _FUSED_KERNEL(np.array(kinds, dtype=np.int64), Cs, h, vsig, a, u, dudt, mov,
                     float(policy.dt_max), dt, which):
        return None
    return dt, which

