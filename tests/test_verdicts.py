"""Verdict classes: every output judged, sanity bounds relative to the scene,
set-ups refused before they are built, calibration across resolutions."""
from __future__ import annotations

import numpy as np
import pytest

from sphkit import ParameterError, RunReport, get_scenario


def run(name, overrides=None, wrap_reference=None):
    sc = get_scenario(name)
    params = sc.resolve(overrides or {})
    sim = sc.build(params)
    if wrap_reference is not None:
        sim.reference = wrap_reference(sim.reference)
    times = sc.output_times(params)
    report = sim.run(sc.t_end(params), times)
    return sim, report, times


def by_name(report):
    return {c["name"]: c for c in report.checks}


# ----------------------------------------------------------------------
# 1. every output time is judged
# ----------------------------------------------------------------------
def test_scaled_error_judges_every_output_not_only_the_last():
    """A reference wrong by 0.5 in rho at the first of four outputs only (an error
    that is gone again at the end, as when two pulses overlap): the final error is
    the sound run's (0.28x the scale, spacing 0.05 x density range 0.875), but that
    output was 10x the scale off. (An error that falls afterwards is no jump:
    ``reference-jump`` passes; before every output was judged this run was ``ok``.)"""
    times = get_scenario("sod").output_times(get_scenario("sod").resolve({"n_left": 80}))
    t_bad = times[0]

    def wrap(ref):
        def wrong_at_one_time(t, particles):
            out = ref(t, particles)
            if abs(t - t_bad) < 1e-12:
                out = dict(out, rho=np.asarray(out["rho"], float) + 0.5)
            return out
        return wrong_at_one_time

    sim, rep, _ = run("sod", {"n_left": 80}, wrap)
    c = by_name(rep)["riemann-error"]
    print(c, [(e["t"], e["rho"]) for e in rep.errors])
    assert rep.errors[-1]["rho"] < 0.015 and rep.errors[1]["rho"] > 0.4
    assert rep.status == "suspect" and rep.failed_checks == ["riemann-error"]
    assert f"at t = {t_bad:.4g}" in c["detail"] and c["value"] > 10
    # the same run with the true reference is ok: the check passes on a sound run
    sim, rep, _ = run("sod", {"n_left": 80})
    assert rep.status == "ok" and by_name(rep)["riemann-error"]["value"] < 1.0


def test_scaled_error_unit_worst_output():
    """ScaledError on a report alone: the worst output, not the last, decides."""
    from sphkit.checks import ScaledError

    class Flat(ScaledError):
        name = "flat"

        def scale(self, sim, report, t):
            return 0.01, "0.01"

    rep = RunReport(t_start=0.0, t_end=1.0,
                    errors=[{"t": 0.0, "rho": 0.5}, {"t": 0.5, "rho": 0.05},
                            {"t": 1.0, "rho": 0.001}])
    r = Flat(None, {}, limit=3.0).evaluate(None, rep)
    assert r.passed is False and r.value == pytest.approx(5.0) and "t = 0.5" in r.detail
    rep.errors[1]["rho"] = 0.02           # at 2x: passes; the start (t = 0) is not judged
    r = Flat(None, {}, limit=3.0).evaluate(None, rep)
    assert r.passed is True and r.value == pytest.approx(2.0)


def test_sedov_shock_judges_every_output_once_resolved():
    """The Sedov check on lattices whose density is the similarity solution at each
    output, except one output in the middle where no shock has formed (the gas
    uniform): judged only at the end that run was ok; now it is not. Outputs before
    the shock has run 8 spacings (the shell unresolved) are not judged."""
    from types import SimpleNamespace

    from sphkit import Particles
    from sphkit_sod.sedov import SedovShock

    sc = get_scenario("sedov")
    params = sc.resolve({"n": 64})
    sol = sc.solution(params)
    t_end = sc.t_end(params)
    parts = sc.initial_particles(params)
    r = np.linalg.norm(parts.x, axis=1)

    def at(t, uniform=False):
        rho = np.full(parts.n, params["rho0"]) if uniform else sol.sample(r, t)["rho"]
        p = Particles(x=parts.x, v=parts.v, m=parts.m, u=parts.u, h=parts.h, rho=rho)
        return SimpleNamespace(particles=p, t=t, last=object())

    report = RunReport(t_start=0.0, t_end=t_end)
    times = [0.05 * t_end, 0.5 * t_end, t_end]       # R = 2.9, 9.1, 12.8 spacings
    for bad in (1, None, 0):
        chk = SedovShock(sc, params)
        chk.start(None)
        for k, t in enumerate(times):
            chk.observe(at(t, uniform=k == bad))
        res = chk.evaluate(at(t_end), report)
        print(bad, res.detail)
        if bad == 1:
            assert res.passed is False and f"at t = {times[1]:.4g}" in res.detail
        else:                     # sound, or wrong only before the shell is resolved
            assert res.passed is True and "2 outputs judged" in res.detail
