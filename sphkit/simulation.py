"""The Simulation: particles and components composed, one right-hand side (the run loop: :mod:`sphkit.loop`)."""
from __future__ import annotations

import time
from typing import Callable

import attrs
import numpy as np

from .analysis.norms import l1_error, quadrature_weights
from .checks import default_checks
from .eos import EquationOfState
from .evaluation import Derived, ParticleStage
from .fields import FieldSet
from .errors import (NumericalError, ParameterError, ParticleError, TimestepCollapse,
                     all_finite, did_you_mean, format_indices)
from .hydro import hydro_forces, velocity_gradients
from . import loop
from .integrators import Integrator, Leapfrog
from .kernels import Kernel
from .pairs import Box
from .particles import Particles
from .report import RunReport
from .runstate import RunState
from .smoothing import ConstantH, SmoothingLength
from .timestep import TimestepPolicy
from .viscosity import GRADIENTS, Viscosity, column_inputs, pair_inputs

__all__ = ["Simulation", "Derived", "ENGINES"]

#: values of ``Simulation.engine``
ENGINES = ("auto", "numpy", "compiled")


def _engine_threshold(dim):
    from .engine import COMPILED_ABOVE
    return COMPILED_ABOVE[dim]


def _default_gradh(gravity) -> bool:
    """Whether the solver keeps Gravity's own softening grad-h term (the engine fuses it)."""
    from .gravity import Gravity
    return type(gravity).gradh_correction is Gravity.gradh_correction


def _check_finite(t, x, v, u, where, evolved=None):
    """Raise :class:`NumericalError` naming the first non-finite field and its particles.
    ``evolved``: the evolved per-particle fields, name -> array."""
    evolved = evolved or {}
    if all_finite(x, v, u, *evolved.values()):
        return
    for name, arr in (("x", x), ("v", v), ("u", u), *evolved.items()):
        if all_finite(arr):
            continue
        bad = ~np.isfinite(arr)
        if bad.ndim == 2:
            bad = bad.any(axis=1)
        if bad.any():
            idx = np.flatnonzero(bad)
            raise NumericalError(f"t = {t:.6g}: {name} became non-finite at particle(s) "
                                 f"{format_indices(idx)} {where}", t=t, field=name, indices=idx)


@attrs.define
class DensityKept:
    """What the particles outside an active set keep: density and grad-h factor."""

    rho: np.ndarray
    omega: np.ndarray | None


def _merge(old, new, rows):
    """``old`` with the rows ``rows`` taken from ``new`` (a new array)."""
    out = np.array(old, copy=True)
    out[rows] = new[rows]
    return out


def _check_type(cls, allow_none=False):
    def check(instance, attribute, value):
        if value is None and allow_none:
            return
        if not isinstance(value, cls):
            raise ParameterError(f"Simulation.{attribute.name} = {value!r}; expected an "
                                 f"instance of {cls.__name__}{' or None' if allow_none else ''}")
    return check


@attrs.define(eq=False)
class Simulation:
    """Particles plus components; evaluates the SPH right-hand side and runs.

    Parameters
    ----------
    particles : Particles
        Initial state (copied and validated).
    kernel : Kernel
    eos : EquationOfState
    viscosity : Viscosity or None
        ``None``: inviscid (no viscous term is computed).
    gravity : Gravity or None
        ``None``: no self-gravity; the gravity module is then never imported.
    integrator : Integrator
        Default: :class:`~sphkit.integrators.Leapfrog` with the adaptive step.
    timestep : TimestepPolicy
        Named constraints (CFL and force criterion by default).
    smoothing : SmoothingLength
        Default: :class:`~sphkit.smoothing.ConstantH`.
    gravity_gradh : bool
        With gravity and an adaptive h, add the softening's grad-h terms
        (Price & Monaghan 2007) so that energy is conserved; default True.
    near_field_in_engine : bool
        With the compiled engine in 3D, an adaptive h and the library's
        :class:`~sphkit.gravity.DirectGravity` or
        :class:`~sphkit.gravity.tree.TreeGravity`, the engine sums the
        softened near field of gravity (the pairs within 2 max(h_i, h_j)) in
        its force pass, over its neighbour lists, and the solver only the
        far field (:func:`sphkit.gravity.splits_near_field`); the same
        forces to round-off (about 1e-10 of one pair's term for a pair within
        a relative 2^-18 of 2 max(h) in r^2, where the two fields share it),
        at less cost. Default True; False leaves all of gravity to the solver.
    forces : sequence of Force
        Extra body forces (:mod:`sphkit.forces`), e.g. velocity damping for
        relaxation. Default none.
    box : Box or None
        Periodic box for the neighbour search.
    boundary : Boundary or None
        Open ends (:mod:`sphkit.boundaries`): the particles it names at each
        evaluation are frozen reservoir gas (they feel no force and keep
        ``v`` and ``u``), so gas flows in and out across the ends;
        ``particles.fixed`` then follows it after every step. ``None``
        (default): ``particles.fixed`` is fixed for the whole run.
    engine : {"auto", "numpy", "compiled"}
        How the right-hand side is evaluated. ``"numpy"``: the readable
        reference path (pair arrays, :mod:`sphkit.hydro`). ``"compiled"``:
        :mod:`sphkit.engine` (numba; neighbour lists, fused loops, threads),
        the same equations; a ``ParameterError`` if the components cannot be
        compiled. ``"auto"`` (default): compiled from
        :data:`sphkit.engine.COMPILED_ABOVE` particles up when numba is
        installed, falling back to numpy with a one-line notice (logger
        ``sphkit.engine``) for a component that cannot be compiled.
    max_steps : int or None
        The most steps a run may take (default 10^7; None: no limit). A run
        whose first step says it would need more is refused before it steps
        (:class:`ParameterError` with the estimate), and one that reaches it
        stops with a :class:`NumericalError`: a shrinking step, not a long run.
    sync_steps : int
        Every this many steps (default 100) the compiled engine starts its
        neighbour lists afresh (as at every output time), whether or not the
        run writes checkpoints; mid-run checkpoints fall on these points, so
        a run's results never depend on when it wrote them.
    reference : callable or None
        ``reference(t, particles) -> dict`` of exact fields (``rho``, ``v``,
        ``p``, ``u``) at the particle positions, NaN where undefined; the run
        report then gives their L1 errors at every output time.
    name : str
        Label for reports.
    """

    particles: Particles = attrs.field(validator=_check_type(Particles))
    kernel: Kernel = attrs.field(validator=_check_type(Kernel))
    eos: EquationOfState = attrs.field(validator=_check_type(EquationOfState))
    viscosity: Viscosity | None = attrs.field(default=None,
                                              validator=_check_type(Viscosity, True))
    gravity: object = None
    integrator: Integrator = attrs.field(factory=Leapfrog, validator=_check_type(Integrator))
    timestep: TimestepPolicy = attrs.field(factory=TimestepPolicy,
                                           validator=_check_type(TimestepPolicy))
    smoothing: SmoothingLength = attrs.field(factory=ConstantH,
                                             validator=_check_type(SmoothingLength))
    gravity_gradh: bool = True
    near_field_in_engine: bool = True
    forces: tuple = attrs.field(default=(), converter=tuple)
    box: Box | None = None
    boundary: object = None
    engine: str = attrs.field(default="auto")
    reference: Callable | None = None
    name: str = ""
    checks: list = attrs.field(factory=default_checks, converter=list)
    sync_steps: int = attrs.field(default=100)
    max_steps: int | None = attrs.field(default=10_000_000)
    t: float = 0.0

    # run-time state, not parameters
    #: the counters a checkpoint saves (steps, evaluations, timestep bindings ...)
    state: RunState = attrs.field(factory=RunState, init=False)
    t_end: float = attrs.field(default=0.0, init=False)
    #: the output times of the run going on (or last run), t_end included
    output_times: tuple = attrs.field(default=(), init=False)
    last: Derived | None = attrs.field(default=None, init=False)
    _last_current: bool = attrs.field(default=False, init=False)
    _observers: tuple = attrs.field(default=(), init=False)
    _engine: object = attrs.field(default=None, init=False)
    _engine_note: dict | None = attrs.field(default=None, init=False)
    #: the numpy path's pairs of the last evaluation (the timestep limiter reads them)
    _pairs: object = attrs.field(default=None, init=False)
    #: the run loop's sync points while a run is on (:class:`sphkit.loop.SyncPoints`)
    _sync: object = attrs.field(default=None, init=False)
    #: the per-particle fields declared by the particles and the components
    field_set: FieldSet = attrs.field(factory=FieldSet, init=False)
    #: where the run came from (:func:`sphkit.runner.provenance`: the scenario, its
    #: resolved parameters, the components and their hash); every checkpoint keeps it
    provenance: dict | None = attrs.field(default=None, init=False)
    #: the viscosity's per-particle pair arguments (:func:`sphkit.viscosity.pair_inputs`)
    _visc_inputs: tuple = attrs.field(default=(), init=False)
    #: the same for its conduction term (where it conducts)
    _cond_inputs: tuple = attrs.field(default=(), init=False)
    #: whether the viscosity has a stage between the density and force passes
    _stage: bool = attrs.field(default=False, init=False)

    @max_steps.validator
    def _check_max_steps(self, attribute, value):
        if value is not None and (isinstance(value, bool) or not isinstance(
                value, (int, np.integer)) or value < 1):
            raise ParameterError(f"Simulation.max_steps = {value!r}; expected an integer "
                                 ">= 1 or None (no limit)")

    @sync_steps.validator
    def _check_sync(self, attribute, value):
        if not (isinstance(value, (int, np.integer)) and value >= 1):
            raise ParameterError(f"Simulation.sync_steps = {value!r}; expected an integer >= 1")

    @engine.validator
    def _check_engine(self, attribute, value):
        if value not in ENGINES:
            raise ParameterError(f"Simulation.engine = {value!r} is not known"
                                 f"{did_you_mean(str(value), ENGINES)}; expected one of "
                                 f"{', '.join(ENGINES)}")
        # a new choice is resolved again at the next evaluation
        object.__setattr__(self, "_engine", None)
        object.__setattr__(self, "_engine_note", None)

    def __attrs_post_init__(self):
        if self.particles.n == 0:
            raise ParticleError("the particles are empty; a Simulation needs at least one")
        self.particles = self.particles.copy().validate()
        if self.kernel.dim != self.particles.dim:
            raise ParameterError(f"kernel is {self.kernel.dim}D but the particles are "
                                 f"{self.particles.dim}D")
        if self.gravity is not None:
            from .gravity import Gravity  # only scenes with gravity import it
            if not isinstance(self.gravity, Gravity):
                raise ParameterError(f"Simulation.gravity = {self.gravity!r}; expected an "
                                     "instance of Gravity or None")
            if self.particles.dim != 3:
                raise ParameterError("self-gravity needs 3D particles; got "
                                     f"{self.particles.dim}D")
        if self.boundary is not None:
            from .boundaries import Boundary
            if not isinstance(self.boundary, Boundary):
                raise ParameterError(f"Simulation.boundary = {self.boundary!r}; expected an "
                                     "instance of sphkit.boundaries.Boundary or None")
            self.particles.fixed = np.asarray(self.boundary.frozen(self.particles.x), bool)
        if self.box is not None and len(self.box.lo) != self.particles.dim:
            raise ParameterError(f"box has {len(self.box.lo)} axes; the particles are "
                                 f"{self.particles.dim}D")
        self.field_set = FieldSet.gather(self.particles, self.components())
        visc = self.viscosity
        if visc is not None:
            grads = type(visc).gradients
            if not isinstance(grads, tuple) or not set(grads) <= set(GRADIENTS):
                bad = [g for g in (grads if isinstance(grads, tuple) else [grads])
                       if g not in GRADIENTS]
                raise ParameterError(
                    f"{type(visc).__name__}.gradients = {grads!r}: "
                    f"{bad[0]!r}{did_you_mean(str(bad[0]), GRADIENTS) if bad else ''} is "
                    f"not a velocity gradient the engine sums; expected a tuple of "
                    f"{', '.join(GRADIENTS)}")
            names = tuple(self.field_set.specs)
            self._visc_inputs = pair_inputs(visc, names)
            self._cond_inputs = pair_inputs(visc, names, "conduction") \
                if type(visc).conducts else ()
            self._stage = bool(grads or self._visc_inputs or self._cond_inputs)
        # a component whose fields update before the forces (a switch) runs there
        self._stage = self._stage or bool(self.field_set.before_forces())

    def components(self) -> tuple:
        """The components present (None left out): kernel, eos, viscosity,
        gravity, smoothing, the body forces."""
        return tuple(c for c in (self.kernel, self.eos, self.viscosity, self.gravity,
                                 self.smoothing, *self.forces) if c is not None)

    # ------------------------------------------------------------------ state
    @property
    def steps(self) -> int:
        """Steps taken since the simulation was built (:attr:`state`)."""
        return self.state.steps

    @steps.setter
    def steps(self, value):
        self.state.steps = value

    @property
    def rhs_evals(self) -> int:
        """Right-hand sides evaluated since the simulation was built."""
        return self.state.rhs_evals

    @rhs_evals.setter
    def rhs_evals(self, value):
        self.state.rhs_evals = value

    @property
    def last_is_current(self) -> bool:
        """Whether :attr:`last` was evaluated at the current state (a leapfrog
        then reuses its forces)."""
        return self._last_current

    @last_is_current.setter
    def last_is_current(self, value):
        self._last_current = bool(value)

    @property
    def engine_rebuilds(self) -> int | None:
        """Neighbour-list builds of the compiled engine (None on the numpy path)."""
        return None if self._engine is None else self._engine.rebuilds

    @engine_rebuilds.setter
    def engine_rebuilds(self, value):
        if self._engine is not None and value is not None:
            self._engine.rebuilds = int(value)

    @property
    def evolves_u(self) -> bool:
        """False for barotropic equations of state."""
        return not self.eos.barotropic

    def get_state(self):
        """``(x, v, u, w)``: the evolved state; ``w`` holds the evolved
        per-particle fields as columns (``field_set.evolved``; (N, 0) if none)."""
        p = self.particles
        return p.x, p.v, p.u, self.field_set.pack(p)

    def set_state(self, x, v, u, w):
        p = self.particles
        if self.box is not None and any(self.box.periodic):
            x = self.box.wrap(x) if self._engine is None else self._engine.wrap(x)
        # internal arrays of the right shape and dtype: skip the attrs converters
        # (they copy), which would cost a copy of the state every step
        object.__setattr__(p, "x", x)
        object.__setattr__(p, "v", v)
        object.__setattr__(p, "u", u)
        if w.shape[1] or self.field_set.evolved:
            self.field_set.unpack(p, w)
        if self.boundary is not None:
            object.__setattr__(p, "fixed", self.boundary.frozen(x))
        if self.last is not None:
            object.__setattr__(p, "rho", self.last.rho)
            if self.smoothing.adaptive:
                object.__setattr__(p, "h", self.last.h)
            self._keep_derived_fields()
        self._last_current = False

    def _keep_derived_fields(self):
        for name in self.field_set.derived:
            self.particles.fields[name] = self.last.fields[name]

    def cached_derivatives(self):
        """``(a, dudt, dw)`` of the last evaluation if it belongs to the current state."""
        if self._last_current and self.last is not None:
            return self.last.a, self.last.dudt, self.last.dw
        return None

    def keep_derivatives(self):
        """Declare the last evaluation current (the leapfrog reuses its forces)."""
        self._last_current = True

    # ------------------------------------------------------------------ physics
    def derivatives(self, x, v, u, w, t):
        """One right-hand-side evaluation: ``(a, dudt, dw)`` at state ``(x, v, u, w)``.

        neighbours -> density -> eos -> hydro forces (+ viscosity) -> gravity
        (only if the scene has it) -> the per-particle fields' hooks (only if
        a component declares fields). ``w`` and ``dw`` are the evolved
        fields and their rates, one column each (see :meth:`get_state`).
        """
        return self._evaluate(x, v, u, w, t, None)

    def derivatives_active(self, x, v, u, w, t, rows, rho=None, h=None):
        """The right-hand side of the particles ``rows`` only (an individual
        time step's active ones, :mod:`sphkit.bins`): ``(a, dudt, dw)`` for
        every particle, new in the rows and the last evaluation's elsewhere.

        ``x`` holds every particle drifted to ``t``; ``v``, ``u``, ``w`` the
        inactive particles' values predicted to ``t`` (the pressure and the
        viscosity read them). The rows' density and h are solved afresh; the
        other particles take ``rho`` and ``h`` (their values predicted to
        ``t``; None: those of the last evaluation) and keep the grad-h factor
        of their last evaluation. The rows' results equal those of
        :meth:`derivatives` at the same state with those densities, on
        either path.
        """
        if self.last is None:
            raise ParameterError("Simulation.derivatives_active before any evaluation; "
                                 "expected derivatives() over all particles first")
        rows = np.asarray(rows, dtype=np.int64)
        if type(self).derivatives is not Simulation.derivatives:
            # a subclass's own right-hand side: evaluated whole, its rows kept
            prev = self.last
            a, dudt, dw = self.derivatives(x, v, u, w, t)
            last = self.last
            last.a, last.dudt = _merge(prev.a, a, rows), _merge(prev.dudt, dudt, rows)
            last.dw = _merge(prev.dw, dw, rows)
            self._last_current = False
            return last.a, last.dudt, last.dw
        return self._evaluate(x, v, u, w, t, rows, rho, h)

    def _evaluate(self, x, v, u, w, t, rows, rho_keep=None, h_keep=None):
        """:meth:`derivatives` (``rows`` None) or :meth:`derivatives_active`."""
        p = self.particles
        self.rhs_evals += 1
        self.state.updates += p.n if rows is None else int(rows.size)
        # a diverging stage (RK substep, leapfrog predictor) must stop as a
        # NumericalError naming the particles, not as scipy's ValueError
        first = self.steps == 0 and self.last is None
        _check_finite(t, x, v, u, "in the initial state (before any step)" if first else
                      "in a right-hand-side evaluation at stage time t (try a smaller timestep)",
                      {n: w[:, i] for i, n in enumerate(self.field_set.evolved)})
        eng = self._resolve_engine()
        grav = self.gravity
        # the compiled engine fuses the softening's grad-h term into its loops
        # when the solver keeps the default (cubic spline softening of length h):
        # its factor zeta comes out of the density pass, the term out of the forces
        fuse_soft = grav is not None and self.gravity_gradh and _default_gradh(grav)
        h_in = p.h if rows is None else (self.last.h if h_keep is None else h_keep)
        if eng is None:
            if rows is None:
                dens = self.smoothing.density(self.kernel, x, p.m, h_in, self.box)
            else:
                prev = self.last if rho_keep is None else DensityKept(rho_keep, self.last.omega)
                dens = self.smoothing.density_rows(self.kernel, x, p.m, h_in, self.box, rows,
                                                   prev)
            self._pairs = dens.pairs
        else:
            # a switch's velocity gradients come out of the density pass where it can
            fuse_grad = self._stage and bool(self._gradients()) and eng.fuses_gradients
            dens = eng.density(x, p.m, h_in, zeta=fuse_soft, rows=rows, rho=rho_keep,
                               v=v if fuse_grad else None)
        rho, h = dens.rho, dens.h
        pr, cs = self._eos(rho, u, t)
        gradh = grav is not None and dens.omega is not None and self.gravity_gradh
        near = self._near_split(eng)
        phi_near = None
        fixed = p.fixed if self.boundary is None else self.boundary.frozen(x)
        pre, pair_args, cond_args, extras, grads = None, (), (), None, None
        if self._stage:
            pre, pair_args, cond_args, extras, grads = self._before_forces(
                eng, dens, x, v, u, w, t, rho, pr, cs, h, fixed, rows)
        if eng is None:
            f = hydro_forces(self.kernel, dens.pairs, v, p.m, rho, pr, cs, h,
                             self.viscosity, dens.omega, pair_args, cond_args)
            a, dudt, vsig, n_pairs = f.a, f.dudt, f._vsig, len(dens.pairs)   # (vsig deferred)
        else:
            fused = fuse_soft and dens.omega is not None
            a, dudt, vsig, n_pairs = eng.forces(v, pr, cs, grav.G if fused else None,
                                                G_near=grav.G if near else None, rows=rows,
                                                extras=extras)
        phi = None
        if grav is not None:
            t_grav = time.perf_counter()
        if grav is not None and rows is not None:
            # the active targets alone; the potential of a partial evaluation is
            # left undefined (None: the full evaluation at each output gives it)
            ag = np.zeros_like(a)
            ag[rows] = grav.accelerations_rows(x, p.m, h, rows, far_only=True)[0] if near \
                else grav.accelerations_rows(x, p.m, h, rows)[0]
            a += ag
            if eng is not None:
                eng.timed("gravity", t_grav)
        elif grav is not None:
            if near:
                # the far field here; the engine summed the softened near field,
                # whose potential it gives when the potential is read
                # the far field's potential too is summed when read (Gravity.far_field)
                ag, phi_far = grav.far_field(x, p.m, h)
                G, token = float(grav.G), eng.evaluations
                phi = 0.0
                phi_near = lambda: phi_far() + G * eng.near_potential(token)  # noqa: E731
            else:
                ag, phi = grav.accelerations(x, p.m, h)
            if eng is not None:
                eng.timed("gravity", t_grav)
            a += ag
            if gradh and (eng is None or not _default_gradh(grav)):
                pairs = dens.pairs if eng is None else eng.pairs()
                corr = grav.gradh_correction(self.kernel, pairs, p.m, h, rho, dens.omega)
                if corr is not None:
                    a += corr
        for force in self.forces:
            a += force.acceleration(self, x, v, t)
        if not self.evolves_u:
            dudt = np.zeros_like(dudt)
        if fixed.any():
            a[fixed] = 0.0
            dudt[fixed] = 0.0
        self.state.h_failures += dens.failed.size
        if rows is not None:
            # the rows' new rates, the others' of their last evaluation
            prev = self.last
            a = _merge(prev.a, a, rows)
            dudt = _merge(prev.dudt, dudt, rows)
            vsig = _merge(prev.vsig, vsig() if callable(vsig) else vsig, rows)
        last = Derived(rho=rho, p=pr, cs=cs, h=h, vsig=vsig, a=a, dudt=dudt, u=u,
                       phi=phi, omega=dens.omega, n_pairs=n_pairs,
                       failed=dens.failed, x=x, v=v, m=p.m, phi_near=phi_near, grads=grads)
        if self.field_set:
            last.fields, dw = self.field_set.evaluate(last, p, w, fixed, start=pre)
            last.dw = dw if rows is None else _merge(self.last.dw, dw, rows)
        else:
            last.dw = w          # (N, 0): no fields, nothing evaluated
        self.last = last
        self._last_current = rows is None and x is p.x and v is p.v and u is p.u
        return a, dudt, last.dw

    def _gradients(self) -> tuple:
        """The velocity gradients the viscosity asks for (() without one)."""
        return type(self.viscosity).gradients if self.viscosity is not None else ()

    def _before_forces(self, eng, dens, x, v, u, w, t, rho, pr, cs, h, fixed, rows=None):
        """The viscosity's stage between the passes: its velocity gradients, its
        fields' hook (:class:`~sphkit.evaluation.ParticleStage`), and the
        per-particle arguments of its pair terms. Returns ``(pre, pair_args,
        cond_args, extras, grads)``: the hooks' ``(fields, dw)`` so far (None
        without hooks), the numpy path's ``(array, side)`` pairs of ``pi`` and
        of ``conduction``, the compiled path's columns and the gradients (None
        if none asked for). ``rows`` (an individual time step's active
        particles): their gradients anew, the others' of the last evaluation
        (the hook then runs on every particle, with the inactive ones' state
        predicted to ``t``)."""
        p = self.particles
        visc = self.viscosity
        want = self._gradients()
        grads = {}
        if want:
            prev = None
            if rows is not None:
                kept = self.last.grads
                if kept is None or set(kept) != {"div_v", "curl_v"}:
                    raise ParameterError("Simulation.derivatives_active: the last evaluation "
                                         "has no velocity gradients to keep for the inactive "
                                         "particles; expected derivatives() over all "
                                         "particles first")
                prev = (kept["div_v"], kept["curl_v"])
            if eng is None:
                div, curl = velocity_gradients(self.kernel, dens.pairs, v, p.m, rho, h,
                                               dens.omega)
                if rows is not None:
                    div, curl = _merge(prev[0], div, rows), _merge(prev[1], curl, rows)
            elif eng.fuses_gradients:
                div, curl = eng.density_gradients(rows, prev)     # (summed by the density pass)
            else:
                div, curl = eng.velocity_gradients(v, rows, prev)
            grads = {"div_v": div, "curl_v": curl}
        pre = None
        if self.field_set.before_forces():
            st = ParticleStage(rho=rho, p=pr, cs=cs, h=h, x=x, v=v, u=u, m=p.m, t=t,
                               support=float(self.kernel.support), omega=dens.omega,
                               **{k: a for k, a in grads.items() if k in want})
            pre = self.field_set.evaluate(st, p, w, fixed, before=True)
            fields = pre[0]
        else:
            fields = dict(p.fields)
            for i, name in enumerate(self.field_set.evolved):
                fields[name] = w[:, i]
        builtin = {"c": cs, "rho": rho, "h": h, "u": u, "p": pr}

        def value(q):
            return builtin[q] if q in builtin else np.asarray(fields[q], dtype=float)

        pair_args = tuple((value(q), side) for _, q, side in self._visc_inputs)
        cond_args = tuple((value(q), side) for _, q, side in self._cond_inputs)
        cols = column_inputs(visc) if visc is not None else ()
        extras = np.column_stack([value(q) for q in cols]) if cols else None
        return pre, pair_args, cond_args, extras, grads or None

    def _eos(self, rho, u, t=None):
        """``(p, cs)`` at ``(rho, u)``: the equation of state's one call
        (:meth:`EquationOfState.evaluate <sphkit.eos.EquationOfState.evaluate>`),
        validated, with the per-particle fields when the law declares any (a
        :class:`~sphkit.planetary.Materials` reads the material id); a
        NumericalError names the (stage) time ``t``, default :attr:`t`."""
        fields = self.particles.fields if type(self.eos).fields else None
        try:
            return self.eos.evaluate(rho, u, fields)
        except NumericalError as e:
            t = self.t if t is None else t
            raise NumericalError(f"t = {t:.6g}: {e}", t=t, field=e.field,
                                 indices=e.indices) from None

    def limiter_min(self, rows, D):
        """For each particle of ``rows``, the smallest ``D`` (an int64 per
        particle) among its interacting partners at the last evaluation, its
        own included (the timestep limiter's gather, :mod:`sphkit.bins`)."""
        rows = np.asarray(rows, dtype=np.int64)
        if self._engine is not None:
            return self._engine.limiter_min(rows, D)
        from .bins import pairs_limiter_min
        if self._pairs is None:                 # a right-hand side without pairs
            return np.asarray(D, dtype=np.int64)[rows]
        return pairs_limiter_min(self._pairs, rows, D)

    def limiter_wake(self, rows, D, Dnew, factor):
        """For every particle, the smallest new bin ``Dnew`` of an interacting
        active partner (``rows``) whose ``factor`` times is below its own ``D``;
        ``D.max() + 1`` where there is none (the limiter's wake-up)."""
        rows = np.asarray(rows, dtype=np.int64)
        if self._engine is not None:
            return self._engine.limiter_wake(rows, D, Dnew, factor)
        from .bins import pairs_limiter_wake
        if self._pairs is None:
            return np.full(len(D), int(np.max(D)) + 1, dtype=np.int64)
        return pairs_limiter_wake(self._pairs, rows, D, Dnew, factor)

    def _near_split(self, eng) -> bool:
        """Whether the engine sums gravity's softened near field this evaluation
        (:attr:`near_field_in_engine`, :func:`sphkit.gravity.splits_near_field`);
        the run report's engine entry says which."""
        if eng is None or self.gravity is None:
            return False
        from .gravity import splits_near_field
        ok = bool(self.near_field_in_engine) and eng.near_gravity_ok() \
            and splits_near_field(self.gravity)
        if self._engine_note is not None:
            self._engine_note["gravity_near_field"] = "engine" if ok else "solver"
        return ok

    def _resolve_engine(self):
        """The compiled engine, or None for the numpy path (decided once per Simulation)."""
        if self._engine_note is not None:
            return self._engine
        note = {"class": "numpy"}
        if self.engine == "numpy":
            note["reason"] = "engine='numpy'"
        elif self.engine == "auto" and self.particles.n < _engine_threshold(self.particles.dim):
            note["reason"] = (f"auto: fewer than {_engine_threshold(self.particles.dim)} "
                              f"particles in {self.particles.dim}D")
        else:
            from .engine import CompiledEngine
            from .engine.codegen import NotCompilable
            try:
                self._engine = CompiledEngine(self.kernel, self.viscosity, self.smoothing,
                                              self.box)
                note = self._engine.describe()
            except NotCompilable as e:
                if self.engine == "compiled":
                    raise ParameterError(f"engine='compiled': {e}") from None
                import logging
                logging.getLogger("sphkit.engine").warning(
                    "sphkit: %s; using the numpy path", e)
                note["reason"] = str(e)
        self._engine_note = note
        return self._engine

    def propose_dt(self):
        """The timestep policy applied to the last evaluation; raises on collapse."""
        info = self._propose()
        if not info.dt >= self.timestep.dt_min:
            idx = [info.index] if info.index >= 0 else []
            start = ""
            if self.steps == 0:
                # nothing has evolved yet: the set-up itself gives this step
                i = idx[0] if idx else int(np.argmin(self.last.h))
                eta = getattr(self.smoothing, "eta", None)
                start = (f" at the start, before any step: the set-up gives it (particle {i}: "
                         f"h = {self.last.h[i]:.3g}, rho = {self.last.rho[i]:.3g}, "
                         f"c = {self.last.cs[i]:.3g}; smoothing {type(self.smoothing).__name__}"
                         + (f" eta = {eta:g}" if eta is not None else "")
                         + f", kernel {type(self.kernel).__name__}): check the smoothing "
                         "factor, the kernel and the initial states")
            raise TimestepCollapse(
                f"t = {self.t:.6g}: timestep {info.dt:.3e} from constraint '{info.constraint}' "
                f"at particle {format_indices(idx)} fell below the floor "
                f"dt_min = {self.timestep.dt_min:.3e}" + start, t=self.t,
                constraint=info.constraint, dt=info.dt, indices=idx)
        return info

    def _propose(self):
        """The policy's step for the last evaluation (fixed particles left
        out), its errors dated."""
        fixed = self.particles.fixed
        try:
            return self.timestep.propose(self.last, movable=~fixed if fixed.any() else None)
        except NumericalError as e:
            raise NumericalError(f"t = {self.t:.6g}: {e}", t=self.t, field=e.field,
                                 indices=e.indices) from None

    def per_particle_dt(self):
        """``(dt, which)``: each particle's step by the timestep policy at the
        last evaluation and the index of the constraint that set it
        (:meth:`TimestepPolicy.per_particle`); fixed particles get ``dt_max``."""
        fixed = self.particles.fixed
        try:
            return self.timestep.per_particle(self.last, movable=~fixed if fixed.any() else None)
        except NumericalError as e:
            raise NumericalError(f"t = {self.t:.6g}: {e}", t=self.t, field=e.field,
                                 indices=e.indices) from None

    def end_step(self, t, dt, info, steps: int = 1, synchronised: bool = True):
        """Guards and bookkeeping after a step. ``synchronised``: False for a
        sub-step of individual time steps (:mod:`sphkit.bins`), after which the
        particles are at different times: no sync point (nor checkpoint) there."""
        if info.constraint == "fixed" and self.last is not None:
            # a fixed step is not limited by the policy; record how far it exceeds it
            advice = self._propose().dt
            if advice > 0:
                self.state.fixed_over = max(self.state.fixed_over, dt / advice)
        self.t = t
        # the range of the steps asked for (info.dt): a step cut short to land
        # on an output time says nothing about stability
        self.state.record_step(info.dt, info.constraint, steps)
        if self.max_steps is not None and self.state.steps > self.max_steps:
            raise NumericalError(
                f"t = {t:.6g}: {self.state.steps} steps, more than max_steps = "
                f"{self.max_steps}, {self.t_end - t:.3g} before t_end = {self.t_end:g} "
                f"(the last step {dt:.3e}, set by '{info.constraint}'): the step shrank; "
                "see the report's timestep line", t=t, field="dt")
        self.check_state()
        if self._sync is not None and steps == 1 and synchronised and \
                self._sync.due(self.steps):
            self._sync.reached(self)
        for ob in self._observers:
            ob.on_step(self, dt, info.constraint)

    def check_state(self):
        """Raise :class:`NumericalError` on non-finite x, v, u or u < 0."""
        p = self.particles
        _check_finite(self.t, p.x, p.v, p.u, f"after step {self.steps}",
                      {n: p.fields[n] for n in self.field_set.evolved})
        if self.evolves_u and (p.u < 0).any():
            idx = np.flatnonzero(p.u < 0)
            raise NumericalError(
                f"t = {self.t:.6g}: internal energy went negative (u = {p.u[idx[0]]:.3e}) at "
                f"particle(s) {format_indices(idx)} after step {self.steps}; expected u >= 0 "
                + self._u_hint(), t=self.t, field="u", indices=idx)

    def _u_hint(self) -> str:
        if self.state.fixed_over > 0:
            return ("(the fixed dt is up to %.1fx the timestep policy's step: take a smaller one or an "
                    "adaptive step)" % self.state.fixed_over)
        from .timestep import EnergyCriterion
        if not any(isinstance(c, EnergyCriterion) for c in self.timestep.constraints):
            return "(add the EnergyCriterion timestep constraint or lower the Courant number)"
        return "(lower the Courant number or the energy criterion's C)"

    # ------------------------------------------------------------------ diagnostics
    def refresh(self):
        """Evaluate the right-hand side at the current state (fills ``last``, rho)."""
        x, v, u, w = self.get_state()
        self.derivatives(x, v, u, w, self.t)
        self.particles.rho = self.last.rho
        if self.smoothing.adaptive:
            self.particles.h = self.last.h
        if self.field_set:
            self._keep_derived_fields()

    def conserved(self) -> dict:
        """Total energy (kinetic + thermal + gravitational), momentum and angular momentum."""
        p = self.particles
        ekin = 0.5 * float(np.sum(p.m * np.einsum("ij,ij->i", p.v, p.v)))
        eth = float(np.sum(p.m * p.u))
        epot = 0.0
        if self.gravity is not None and self.last is not None and self.last.phi is not None:
            epot = 0.5 * float(np.sum(p.m * self.last.phi))
        mom = (p.m[:, None] * p.v).sum(axis=0)
        out = {"t": self.t, "E_kin": ekin, "E_th": eth, "E_pot": epot,
               "E_tot": ekin + eth + epot, "momentum": mom.tolist(),
               "momentum_scale": float(np.sum(p.m * np.linalg.norm(p.v, axis=1)))}
        if p.dim == 3:
            ell = np.cross(p.x, p.m[:, None] * p.v)
            out["angular_momentum"] = ell.sum(axis=0).tolist()
            out["angular_momentum_scale"] = float(np.linalg.norm(ell, axis=1).sum())
        return out

    def output_fields(self) -> dict:
        """Derived fields written beside the particle state."""
        if self.last is None:
            return {}
        return {"pressure": self.last.p, "sound_speed": self.last.cs,
                "acceleration": self.last.a}

    def errors_now(self) -> dict | None:
        """L1 errors of rho, v, p, u against the reference at the current time."""
        if self.reference is None:
            return None
        p = self.particles
        ref = self.reference(self.t, p)
        mov = ~p.fixed
        w = quadrature_weights(p.x[mov], p.m[mov], p.rho[mov])
        have = {"rho": p.rho, "v": p.v if p.dim > 1 else p.v[:, 0], "u": p.u,
                "p": self.last.p if self.last is not None else None}
        out = {"t": self.t}
        for k in ("rho", "p", "v", "u"):
            if k in ref and have.get(k) is not None:
                out[k] = l1_error(np.asarray(have[k])[mov], np.asarray(ref[k])[mov], w)
        return out

    # ------------------------------------------------------------------ run
    def run(self, t_end: float, output_times=None, observers=(), checkpoint=None,
            resume=None, checkpoint_every: int | None = None,
            checkpoint_minutes: float | None = None) -> RunReport:
        """Run to ``t_end``; call observers at each output time (:func:`sphkit.loop.run`).

        Parameters
        ----------
        t_end : float
            End time (> current ``t``).
        output_times : sequence of float, optional
            Times in ``(t, t_end]`` at which observers and the error norms are
            evaluated; ``t`` and ``t_end`` are always included.
        observers : sequence of Observer
        checkpoint : path, optional
            Write a checkpoint there (atomically) at every output time, from
            which :meth:`run` with ``resume`` continues (see
            :mod:`sphkit.checkpoint`); on Ctrl-C, the last sync point's.
        checkpoint_every : int, optional
            Also write one at the first sync point (every ``sync_steps``
            steps) after this many steps since the last.
        checkpoint_minutes : float, optional
            Also write one at the first sync point after this many minutes
            of wall time since the last.
        resume : sphkit.checkpoint.Checkpoint, optional
            Continue the run that wrote it: the state, counters and the
            report so far are restored, and the run goes on from the
            checkpoint's output time to the same ``t_end`` with the same
            output times; it ends bit-identical to the uninterrupted run.

        Returns
        -------
        RunReport
            Also attached as ``error.report`` to a :class:`SphkitError` that
            stops the run; observers' ``finish`` is called either way.

        Raises
        ------
        ParameterError
            Before any work: a ``t_end`` or output time that is not a finite
            number in range, a ``checkpoint_every`` that is not an integer >= 1.
        """
        return loop.run(self, t_end, output_times, observers, checkpoint, resume,
                        checkpoint_every, checkpoint_minutes)

    def reset_engine(self):
        """Fresh neighbour lists at every output time, so that a run resumed from
        a checkpoint sums in the same order as the run that wrote it."""
        if self._engine is not None:
            if self.last is not None:
                # a deferred near-field potential reads the engine state the reset drops
                _ = self.last.phi
            self._engine.reset()

    def fixed_step_factor(self) -> float | None:
        """A fixed step over the policy's step at the last evaluation (None if adaptive)."""
        dt = getattr(self.integrator, "dt", None)
        if dt is None or self.last is None:
            return None
        advice = self._propose().dt
        return float(dt / advice) if advice > 0 else None

    def describe(self) -> dict:
        """The components and their parameters, for reports and run files."""
        def desc(c):
            if c is None:
                return None
            d = {"class": type(c).__name__}
            if attrs.has(type(c)):
                d.update({k: (v if isinstance(v, (int, float, str, bool, type(None)))
                              else repr(v)) for k, v in attrs.asdict(c, recurse=False).items()
                          if not k.startswith("_")})     # parameters, not caches
            return d
        out = {k: desc(getattr(self, k)) for k in ("kernel", "eos", "viscosity", "gravity",
                                                   "integrator", "timestep", "smoothing")}
        out["forces"] = [desc(f) for f in self.forces]
        if self.field_set:
            out["fields"] = self.field_set.describe()
        if self.boundary is not None:
            out["boundary"] = desc(self.boundary)
        self._near_split(self._resolve_engine())    # notes where gravity's near field goes
        out["engine"] = dict(self._engine_note)
        return out
