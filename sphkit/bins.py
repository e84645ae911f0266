r"""Hierarchical individual time steps: power-of-two time bins on an integer time line.

Each output interval ``[t0, t1]`` is cut into :math:`2^{D}` ticks (``depth``
D). A particle steps in a bin of :math:`2^k` ticks, the largest power of two
within its own step (the :class:`~sphkit.timestep.TimestepPolicy` of its
last evaluation, times ``step_factor`` but not below the shortest of all),
and begins a step only at a tick its bin divides, so that every bin's steps
end together and all particles meet again at ``t1``
(GADGET-2, Springel 2005; SWIFT, Schaller et al. 2024). A bin may deepen
at the end of any of the particle's steps and rise where the time line is
aligned for the larger bin.

Kick-drift-kick per bin: at each tick where some particles' steps end (the
*active* ones), every particle is drifted to that time with its half-step
velocity, the active particles get new densities and forces
(:meth:`~sphkit.simulation.Simulation.derivatives_active`), from their
neighbours' positions at that time and velocities and energies predicted
there (:math:`v_n + a_n (t - t_n)`; their density and h are those of their
last evaluation), then their closing half kick, a new bin and the opening
half kick of the next step. A global step (every particle in one bin) is
the leapfrog of :class:`~sphkit.integrators.Leapfrog`.

Limiter (Saitoh & Makino 2009): no particle's bin exceeds ``factor`` (2)
times the smallest of its interacting neighbours'. An active particle's new
bin is cut to that; an inactive particle whose bin exceeds ``factor`` times
an active neighbour's new bin is woken: its step is cut to end at that
neighbour's next step end, and its opening half kick is corrected to the
shortened step (the kick it received for the part it will not take is taken
back), so that the step stays a kick-drift-kick step and energy is kept
(Durier & Dalla Vecchia 2012).

Checkpoints and sync points fall on output times only, where every particle
is synchronised (a mid-interval state holds particles at different times);
each interval chooses its bins afresh from the state at its start, so a
resumed run repeats the uninterrupted one bit for bit.
"""
from __future__ import annotations

from typing import ClassVar

import attrs
import numpy as np

from . import _threads
from .errors import NumericalError, TimestepCollapse, format_indices
from .integrators import Integrator, Leapfrog, _dt_check, _remaining
from .timestep import StepInfo
from .validators import boolean, in_range, integer

__all__ = ["BinnedLeapfrog", "bin_ticks", "pairs_limiter_min", "pairs_limiter_wake"]


def _power_of_two(instance, attribute, value):
    if value < 2 or value & (value - 1):
        from .errors import ParameterError
        raise ParameterError(f"BinnedLeapfrog.{attribute.name} = {value!r}; expected a power "
                             "of two >= 2")


def bin_ticks(dt, scale, ti_max):
    """The largest power of two of ticks (``scale`` long each) within ``dt``,
    at most ``ti_max`` (int64); 0 where ``dt`` is shorter than one tick."""
    q = np.asarray(dt, dtype=float) / scale
    q = np.minimum(q, float(ti_max))
    _, e = np.frexp(q)                        # q = f 2^e, 0.5 <= f < 1
    out = np.zeros(q.shape, dtype=np.int64)
    ok = q >= 1.0
    out[ok] = np.left_shift(np.int64(1), (e[ok] - 1).astype(np.int64))
    return out


def _lowbit(ti: int, ti_max: int) -> int:
    """The largest power of two dividing ``ti`` (``ti_max`` at 0)."""
    return ti_max if ti == 0 else ti & -ti


def _predict(rho, h, rate, dt, adaptive, dim):
    """Density (and, adaptive, h) of every particle predicted ``dt`` after its
    last evaluation from its rate since the one before: second order for the
    inactive particles whose density the active ones read, kept within a factor
    of 2 of the last value (a shock passing between evaluations)."""
    # only where the rate is not 0 (most of a blast's cold gas at rest): elsewhere
    # the prediction is the last value itself, bit for bit, and the power costs
    k = np.flatnonzero(rate != 0.0)
    rp = rho.copy()
    rk = rho[k]
    rp[k] = np.clip(rk + rate[k] * dt[k], 0.5 * rk, 2.0 * rk)
    if not adaptive:
        return rp, h
    hp = h.copy()
    hp[k] = h[k] * (rk / rp[k]) ** (1.0 / dim)
    return rp, hp


def _drift_loop(x, vh, uh, wh, a, du, dw, ti_beg, ti_end, ti, step, scale, xo, vp, up, wp,
                i0, i1):
    """The drift and the prediction of :meth:`BinnedLeapfrog.advance` in one pass
    (the numpy expressions' arithmetic, element by element): ``xo = x + step
    vh`` and ``vp, up, wp = vh, uh, wh + lag (a, du, dw)``, ``lag`` each
    particle's time from its step's middle to ``ti``; particles ``i0:i1``."""
    d = x.shape[1]
    nw = wh.shape[1]
    for i in range(i0, i1):
        lag = (float(ti - ti_beg[i]) - 0.5 * float(ti_end[i] - ti_beg[i])) * scale
        for k in range(d):
            xo[i, k] = x[i, k] + step * vh[i, k]
            vp[i, k] = vh[i, k] + lag * a[i, k]
        up[i] = uh[i] + lag * du[i]
        for k in range(nw):
            wp[i, k] = wh[i, k] + lag * dw[i, k]


def _predict_loop(rho, h, rate, ti_ev, ti, scale, adaptive, dim, rp, hp, i0, i1):
    """:func:`_predict` in one pass (its arithmetic, element by element) over
    particles ``i0:i1``."""
    for i in range(i0, i1):
        r = rho[i]
        rp[i] = r
        hp[i] = h[i]
        if rate[i] != 0.0:
            q = min(max(r + rate[i] * ((ti - ti_ev[i]) * scale), 0.5 * r), 2.0 * r)
            rp[i] = q
            if adaptive:
                f = r / q
                if dim == 2:
                    f = np.sqrt(f)
                elif dim == 3:
                    f = f ** (1.0 / 3.0)
                hp[i] = h[i] * f


_LOOPS = None


def _loops():
    """The two loops above compiled (numba, cached on disk): for scenes on the
    compiled engine only, which has imported numba already."""
    global _LOOPS
    if _LOOPS is None:
        import numba
        jit = numba.njit(cache=True, nogil=True)
        _LOOPS = (jit(_drift_loop), jit(_predict_loop))
    return _LOOPS


def _drift(sim, x, vh, uh, wh, a, du, dw, ti_beg, ti_end, ti, step, scale):
    """``(x + step vh, vh + lag a, uh + lag du, wh + lag dw)``: every particle
    drifted to tick ``ti`` and its values predicted there; compiled where the
    scene's engine is (the same numbers, bit for bit), numpy elsewhere."""
    if sim._engine is None:
        lag = ((ti - ti_beg) - 0.5 * (ti_end - ti_beg)) * scale
        return (x + step * vh, vh + lag[:, None] * a, uh + lag * du, wh + lag[:, None] * dw)
    out = (np.empty_like(x), np.empty_like(vh), np.empty_like(uh), np.empty_like(wh))
    n = x.shape[0]
    _threads.run(_loops()[0], n, x, vh, uh, wh, a, du, dw, ti_beg, ti_end, ti, step, scale,
                 *out, nthreads=_threads.threads_for(n))
    return out


def _predicted(sim, rho, h, rate, ti_ev, ti, scale, adaptive, dim):
    """:func:`_predict` at tick ``ti``, compiled where the scene's engine is."""
    if sim._engine is None or dim not in (1, 2, 3):
        return _predict(rho, h, rate, (ti - ti_ev) * scale, adaptive, dim)
    rp, hp = np.empty_like(rho), np.empty_like(h)
    n = rho.shape[0]
    _threads.run(_loops()[1], n, rho, h, rate, ti_ev, ti, scale, adaptive, dim, rp, hp,
                 nthreads=_threads.threads_for(n))
    return rp, (hp if adaptive else h)


def pairs_limiter_min(pairs, rows, D):
    """:meth:`Simulation.limiter_min` from a pair list (the numpy path)."""
    D = np.asarray(D, dtype=np.int64)
    g = D.copy()
    np.minimum.at(g, pairs.i, D[pairs.j])
    np.minimum.at(g, pairs.j, D[pairs.i])
    return g[rows]


def pairs_limiter_wake(pairs, rows, D, Dnew, factor):
    """:meth:`Simulation.limiter_wake` from a pair list (the numpy path)."""
    D = np.asarray(D, dtype=np.int64)
    Dnew = np.asarray(Dnew, dtype=np.int64)
    act = np.zeros(D.size, dtype=bool)
    act[rows] = True
    w = np.full(D.size, int(D.max()) + 1, dtype=np.int64)
    for a, b in ((pairs.i, pairs.j), (pairs.j, pairs.i)):
        k = act[a] & (D[b] > factor * Dnew[a])
        np.minimum.at(w, b[k], Dnew[a[k]])
    return w


@attrs.define
class BinnedLeapfrog(Integrator):
    r"""Kick-drift-kick leapfrog with hierarchical individual time steps.

    See the module docstring for the scheme. Second order; each particle's
    step is the largest power-of-two fraction of the output interval within
    its own step of the timestep policy.

    Parameters
    ----------
    dt : float or None
        None (default): each particle's own step. A number: one fixed step
        for every particle, which is the global kick-drift-kick leapfrog
        (:class:`~sphkit.integrators.Leapfrog` with that ``dt``): a fixed step
        leaves nothing individual.
    limiter : bool
        The Saitoh & Makino (2009) limiter with the wake-up of inactive
        neighbours (default True).
    factor : int
        The limiter's largest ratio of neighbouring bins (a power of two).
        Default 2, within Saitoh & Makino's 4: on Sedov 2D (64^2) it keeps
        energy to 4.6e-3 against 9.9e-3 with 4, for 8 % more particle updates
        (an interacting particle with a longer step feels its neighbour's
        change only at its step's end, an error in proportion to the factor;
        the figures with ``step_factor`` 1).
    step_factor : float
        A particle's bin is the largest power of two within its own step
        times ``step_factor`` (default 0.5), but not below the shortest step
        of all particles, which a global step takes. A global step is that
        shortest step, far shorter than most particles' own, which makes a
        global run more accurate than its Courant number says; at their own
        steps the particles need a smaller factor for the same accuracy. On
        Sedov 2D (64^2, 3 outputs, 1 thread): energy 6.9e-4 with 0.5 against
        the global leapfrog's 8.3e-4 and 4.6e-3 with 1.0, with 1.9e5
        particle updates against 8.0e5 (global) and 1.2e5 (1.0).
    depth : int
        The integer time line holds ``2**depth`` ticks per output interval: the
        deepest bin (default 40; a step below ``interval / 2**depth`` is refused).
    """

    name: ClassVar[str] = "leapfrog-bins"
    order: ClassVar[int] = 2
    dt: float | None = attrs.field(default=None, validator=_dt_check)
    limiter: bool = attrs.field(default=True, validator=boolean)
    factor: int = attrs.field(default=2, validator=[integer(min=2), _power_of_two])
    step_factor: float = attrs.field(default=0.5, validator=in_range(0, 1, lo_open=True))
    depth: int = attrs.field(default=40, validator=integer(min=1, max=52))

    def advance(self, sim, t0, t1):
        if self.dt is not None:
            Leapfrog(dt=self.dt).advance(sim, t0, t1)
            return
        if not _remaining(t0, t1):
            return
        ti_max = 1 << int(self.depth)
        scale = (t1 - t0) / ti_max
        x, v, u, w = sim.get_state()
        cached = sim.cached_derivatives()
        a, du, dw = cached if cached is not None else sim.derivatives(x, v, u, w, t0)
        n = x.shape[0]
        everyone = np.arange(n, dtype=np.int64)
        dbin, info = self._own_bins(sim, everyone, 0, ti_max, scale, t0)
        if self.limiter:
            dbin = self._limit_all(sim, everyone, dbin)
        ti_beg = np.zeros(n, dtype=np.int64)
        ti_end = dbin.copy()
        # each particle's density at its last evaluation and its rate since the
        # one before (within this interval: 0 at its start), for the prediction
        last = sim.last
        rho_ev, h_ev = last.rho.copy(), last.h.copy()
        ti_ev = np.zeros(n, dtype=np.int64)
        rate = np.zeros(n)
        adaptive = sim.smoothing.adaptive
        dim = x.shape[1]
        half = 0.5 * scale * dbin.astype(float)
        vh, uh, wh = v + half[:, None] * a, u + half * du, w + half[:, None] * dw
        ti = 0
        while True:
            ti_next = int(ti_end.min())
            dt_sub = (ti_next - ti) * scale
            # drifted to t, and the values there: v_n + a_n (t - t_n) = v_half + a_n (t - t_mid)
            x, vp, up, wp = _drift(sim, x, vh, uh, wh, a, du, dw, ti_beg, ti_end, ti_next,
                                   dt_sub, scale)
            ti = ti_next
            t = t1 if ti == ti_max else t0 + ti * scale
            rows = np.flatnonzero(ti_end == ti)
            if rows.size == n:
                a, du, dw = sim.derivatives(x, vp, up, wp, t)
            else:
                rho_p, h_p = _predicted(sim, rho_ev, h_ev, rate, ti_ev, ti, scale, adaptive, dim)
                a, du, dw = sim.derivatives_active(x, vp, up, wp, t, rows, rho_p, h_p)
            rho_new = sim.last.rho[rows]
            gap = (ti - ti_ev[rows]) * scale
            rate[rows] = np.where(gap > 0, (rho_new - rho_ev[rows]) / np.where(gap > 0, gap, 1.0),
                                  0.0)
            rho_ev[rows], h_ev[rows], ti_ev[rows] = rho_new, sim.last.h[rows], ti
            half = 0.5 * scale * (ti_end[rows] - ti_beg[rows]).astype(float)
            vh[rows] += half[:, None] * a[rows]
            uh[rows] += half * du[rows]
            wh[rows] += half[:, None] * dw[rows]
            if ti == ti_max:
                sim.set_state(x, vh, uh, wh)
                sim.keep_derivatives()
                sim.end_step(t, dt_sub, info, synchronised=False)
                return
            new, info = self._own_bins(sim, rows, ti, ti_max, scale, t)
            dbin[rows] = new
            if self.limiter:
                self._limit_active(sim, rows, dbin, ti, ti_beg, ti_end, scale, a, du, dw,
                                   vh, uh, wh)
            ti_beg[rows] = ti
            ti_end[rows] = ti + dbin[rows]
            half = 0.5 * scale * dbin[rows].astype(float)
            vh[rows] += half[:, None] * a[rows]
            uh[rows] += half * du[rows]
            wh[rows] += half[:, None] * dw[rows]
            sim.state.record_bins(self.depth, dbin[rows])
            sim.set_state(x, vh, uh, wh)
            x = sim.particles.x               # wrapped into a periodic box
            sim.end_step(t, dt_sub, info, synchronised=False)

    def _own_bins(self, sim, rows, ti, ti_max, scale, t):
        """New bins of ``rows`` at tick ``ti`` from their own steps, aligned
        (a bin divides ``ti``); the StepInfo of the smallest."""
        dt_all, which = sim.per_particle_dt()
        dt, which = dt_all[rows], which[rows]
        # the longer steps shortened by step_factor, but none below the
        # shortest step of all (which a global step would take)
        dt = np.minimum(dt, np.maximum(float(self.step_factor) * dt, float(dt_all.min())))
        k = int(np.argmin(dt))
        names = [c.name for c in sim.timestep.constraints]
        name = names[which[k]] if which[k] >= 0 else "dt_max"
        floor = sim.timestep.dt_min
        if not dt[k] >= max(floor, scale):
            i = int(rows[k])
            why = (f"fell below the floor dt_min = {floor:.3e}" if not dt[k] >= floor else
                   f"is shorter than the deepest time bin ({scale:.3e}, 2^-{self.depth} of the "
                   "output interval: raise BinnedLeapfrog.depth or output more often)")
            raise TimestepCollapse(
                f"t = {t:.6g}: timestep {dt[k]:.3e} from constraint '{name}' at particle "
                f"{format_indices([i])} {why}", t=t, constraint=name, dt=float(dt[k]),
                indices=[i])
        b = np.minimum(bin_ticks(dt, scale, ti_max), _lowbit(ti, ti_max))
        return b, StepInfo(float(dt[k]), name, int(rows[k]))

    def _limit_all(self, sim, rows, dbin):
        """At the interval's start (all active): cut every bin to ``factor``
        times its neighbours' smallest, until no bin changes."""
        f = int(self.factor)
        for _ in range(64):
            g = sim.limiter_min(rows, dbin)
            new = np.minimum(dbin, f * g)
            if np.array_equal(new, dbin):
                return dbin
            dbin = new
        raise NumericalError("the timestep limiter did not settle in 64 passes", field="dt")

    def _limit_active(self, sim, rows, dbin, ti, ti_beg, ti_end, scale, a, du, dw,
                      vh, uh, wh):
        """The limiter after the active particles' new bins (``dbin[rows]``):
        cut them to ``factor`` times their neighbours' smallest bin, and wake
        the inactive neighbours whose bin exceeds ``factor`` times theirs."""
        f = int(self.factor)
        g = sim.limiter_min(rows, dbin)
        dbin[rows] = np.minimum(dbin[rows], f * g)
        wake = sim.limiter_wake(rows, dbin, dbin, f)
        end = ti + wake
        woke = np.flatnonzero((wake <= dbin.max()) & (end < ti_end))
        if woke.size == 0:
            return
        # the step so far is closed at ti with the acceleration it began with
        # (the half kick it had for the rest taken back, Durier & Dalla Vecchia
        # 2012), and a new one of the neighbour's bin opened there with it: the
        # force the shock brings then enters over that short step alone
        shift = scale * ((ti - ti_beg[woke]) - 0.5 * (ti_end[woke] - ti_beg[woke])
                         + 0.5 * wake[woke]).astype(float)
        vh[woke] += shift[:, None] * a[woke]
        uh[woke] += shift * du[woke]
        wh[woke] += shift[:, None] * dw[woke]
        ti_beg[woke] = ti
        ti_end[woke] = end[woke]
        dbin[woke] = f * wake[woke]
        sim.state.woken += int(woke.size)
