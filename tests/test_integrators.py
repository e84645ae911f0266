r"""Integrators: every registered one against an exact solution.

The problem is :class:`sphkit.testing.ODESimulation`, a Simulation whose
right-hand side is replaced by :math:`\ddot x = -\omega^2 x`,
:math:`\dot u = -k u` (exact: a rotation in phase space and
:math:`u_0 e^{-kt}`), run through ``Simulation.run`` exactly as a real
scene. Fixed-step integrators must show their declared order; the
error-controlled :class:`SolveIVP` must reach its tolerance and, with an
implicit method, a stiff problem in far fewer right-hand sides than RK45.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from sphkit.errors import ParameterError
from sphkit.integrators import (INTEGRATORS, RK4, Euler, Heun, Leapfrog,
                                SolveIVP, get_integrator)
from sphkit.testing import check_integrator, oscillator_simulation

T_END = 1.0
DTS = (0.05, 0.025, 0.0125)


def _fixed_step(cls):
    import attrs
    return "dt" in attrs.fields_dict(cls)


def _error_at_t_end(sim):
    x0, v0, u0, _ = (a.copy() for a in sim.get_state())
    sim.run(T_END)
    x, v, u, _ = sim.get_state()
    xe, ve, ue = sim.exact(T_END, x0, v0, u0)
    return max(np.abs(x - xe).max(), np.abs(v - ve).max(), np.abs(u - ue).max())


@pytest.mark.parametrize("name", sorted(INTEGRATORS))
def test_registered_integrator_conforms(name):
    """The conformance check, on every registered integrator."""
    cls = INTEGRATORS[name]
    figures = check_integrator(cls, dts=DTS)
    assert all(e < 0.1 for e in figures["errors"]), (name, figures)


@pytest.mark.parametrize("name", sorted(n for n, c in INTEGRATORS.items() if _fixed_step(c)))
def test_observed_order_of_convergence(name):
    """Error at t = 1 for dt, dt/2, dt/4; log2 of the ratios within 0.3 of ``order``."""
    cls = INTEGRATORS[name]
    errors = []
    for dt in DTS:
        sim = oscillator_simulation(cls(dt=dt))
        errors.append(_error_at_t_end(sim))
        assert sim.t == pytest.approx(T_END, abs=1e-12)
        assert sim.steps == round(T_END / dt), (name, dt, sim.steps)
    orders = [math.log2(errors[k] / errors[k + 1]) for k in range(len(DTS) - 1)]
    print(name, "errors", errors, "orders", orders)
    for p in orders:
        assert abs(p - cls.order) <= 0.3, (
            f"{name}: observed orders {orders} (errors {errors}); declared {cls.order}")


@pytest.mark.parametrize("cls, order", [(RK4, 4), (Heun, 2), (Euler, 1), (Leapfrog, 2)])
def test_declared_orders(cls, order):
    assert cls.order == order
    assert INTEGRATORS[cls.name] is cls


def test_leapfrog_costs_one_rhs_per_step():
    sim = oscillator_simulation(Leapfrog(dt=0.01))
    report = sim.run(T_END)
    # one evaluation per step, plus the first kick and the refresh at each output
    assert report.steps == 100
    assert report.rhs_evals <= report.steps + 3, report.rhs_evals


def test_rk4_costs_four_rhs_per_step():
    sim = oscillator_simulation(RK4(dt=0.1))
    report = sim.run(T_END)
    assert report.steps == 10 and report.rhs_evals == 4 * 10 + 2, report.rhs_evals


def test_adaptive_step_lands_on_the_end_time():
    """dt = None asks the timestep policy (the force criterion binds here)."""
    sim = oscillator_simulation(RK4())
    err = _error_at_t_end(sim)
    assert sim.t == pytest.approx(T_END, abs=1e-12)
    assert err < 1e-3, err
    assert set(sim.state.binding) <= {"force", "cfl", "dt_max"}, sim.state.binding


@pytest.mark.parametrize("method", ["RK45", "DOP853"])
@pytest.mark.parametrize("rtol", [1e-6, 1e-9])
def test_solve_ivp_reaches_its_tolerance(method, rtol):
    sim = oscillator_simulation(SolveIVP(method=method, rtol=rtol, atol=rtol * 1e-3))
    err = _error_at_t_end(sim)
    # the state is O(1): the error may be a few times rtol over the run, not more
    assert err <= 10 * rtol, f"{method} rtol = {rtol}: error {err:.3e}"
    assert sim.t == T_END


def _stiff_rate(lam):
    def rate(t, u):
        return -lam * (np.asarray(u) - math.cos(t))
    return rate


def _stiff_exact(t, u0, lam):
    """u' = -lam (u - cos t): particular solution plus decaying transient."""
    up = (lam * lam * math.cos(t) + lam * math.sin(t)) / (lam * lam + 1.0)
    c = u0 - lam * lam / (lam * lam + 1.0)
    return up + c * math.exp(-lam * t)


def _stiff_run(method, lam=1000.0):
    u0 = np.array([1.5, 0.5])
    sim = oscillator_simulation(SolveIVP(method=method, rtol=1e-6, atol=1e-9), omega=1.0,
                                rate=_stiff_rate(lam), u0=u0)
    report = sim.run(T_END)
    _, _, u, _ = sim.get_state()
    exact = np.array([_stiff_exact(T_END, a, lam) for a in u0])
    return report.rhs_evals, float(np.abs(u - exact).max())


def test_implicit_methods_win_on_a_stiff_problem():
    """du/dt = -1000 (u - cos t): Radau and BDF take far fewer evaluations than RK45."""
    n_rk45, err_rk45 = _stiff_run("RK45")
    assert err_rk45 < 1e-4, err_rk45
    for method in ("Radau", "BDF"):
        n, err = _stiff_run(method)
        print(method, n, err, "RK45", n_rk45, err_rk45)
        assert err < 1e-4, (method, err)
        assert n_rk45 >= 5 * n, (
            f"{method}: {n} right-hand sides against RK45's {n_rk45}; expected 5x fewer")


def test_unknown_integrator_suggests_the_nearest():
    with pytest.raises(ParameterError, match=r"unknown integrator 'leapfrg' "
                                             r"\(did you mean 'leapfrog'\?\)"):
        get_integrator("leapfrg")
    with pytest.raises(ParameterError, match=r"SolveIVP.method = 'rk45' \(did you mean 'RK45'"):
        SolveIVP(method="rk45")


@pytest.mark.parametrize("name", sorted(n for n, c in INTEGRATORS.items() if _fixed_step(c)))
@pytest.mark.parametrize("dt", [0.0, -0.1, float("nan"), float("inf")])
def test_bad_dt_raises_parameter_error(name, dt):
    with pytest.raises(ParameterError, match=r"dt = .*expected dt > 0"):
        get_integrator(name, dt=dt)


@pytest.mark.parametrize("key, value", [("rtol", 0.0), ("atol", -1.0)])
def test_bad_tolerance_raises_parameter_error(key, value):
    with pytest.raises(ParameterError, match=fr"SolveIVP.{key} = {value}; expected > 0"):
        SolveIVP(**{key: value})


def test_wrong_declared_order_is_caught():
    import attrs

    @attrs.define
    class Overclaimed(Euler):
        order = 2

    with pytest.raises(AssertionError, match=r"Overclaimed: observed order 1\.0\d* .* "
                                             r"declared order 2"):
        check_integrator(Overclaimed)


def test_in_place_update_is_caught():
    import attrs

    @attrs.define
    class InPlace(Euler):
        def advance(self, sim, t0, t1):
            t = t0
            while t1 - t > 1e-12:
                x, v, u, w = sim.get_state()
                a, du, dw = sim.derivatives(x, v, u, w, t)
                dt = min(self.dt, t1 - t)
                x += dt * v
                v += dt * a
                u += dt * du
                sim.set_state(x, v, u, w)
                t += dt
                sim.end_step(t, dt, sim.propose_dt())

    with pytest.raises(AssertionError, match="modified in place"):
        check_integrator(InPlace)
