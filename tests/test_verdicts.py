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
    from sphkit_hydro.sedov import SedovShock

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


# ----------------------------------------------------------------------
# 2. sanity bounds relative to the scene
# ----------------------------------------------------------------------
def test_neighbour_number_above_the_particle_count_is_not_sane():
    """20 particles in 1D with h = 8 spacings: ~32 neighbours each, more than there
    are particles (under the old fixed bound of 2000, so it passed)."""
    from types import SimpleNamespace

    from sphkit import CubicSpline, Particles
    from sphkit.checks import Neighbours

    x = (np.arange(20) + 0.5) / 20
    parts = Particles(x=x, v=np.zeros(20), m=np.full(20, 1 / 20), u=np.ones(20),
                      h=np.full(20, 8 / 20), rho=np.ones(20))
    fake = SimpleNamespace(particles=parts, kernel=CubicSpline(1), last=object(), t=0.0)
    chk = Neighbours()
    chk.start(fake)
    chk.observe(fake)
    r = chk.evaluate(fake, None)
    print(r.detail)
    assert r.passed is False and "~32 to 32" in r.detail and "to 20, the particle count" in r.detail
    parts.h[:] = 1.5 / 20                        # 6 neighbours: sane
    chk.start(fake)
    chk.observe(fake)
    assert chk.evaluate(fake, None).passed is True


@pytest.mark.parametrize("scenario, key, value, extra", [
    ("sod", "h_factor", 0.3, {"n_left": 160}),         # was: TimestepCollapse at t = 0
    ("sod", "h_factor", 3.5, {}),                       # was: accepted
    ("shock-tube", "h_factor", 0.5, {"h": 0.0}),        # was: u < 0 at t = 0.03
    ("tait-pulse", "h_factor", 0.4, {}),                # was: suspect after 4644 steps
    ("tait-pulse", "h_factor", 8.0, {}),                # was: suspect
    ("sedov", "h_factor", 0.4, {"n": 32}),              # was: TimestepCollapse
    ("evrard", "eta", 0.4, {}),                         # was: TimestepCollapse
    ("evrard", "eta", 5.0, {}),                         # was: non-finite v after 4 steps
    ("planet-collision", "eta", 0.4, {"n": 50}),        # was: TimestepCollapse
    ("planet-collision", "eta", 4.0, {"n": 50}),        # was: dt = nan
])
def test_smoothing_factor_out_of_range_is_refused_naming_it(scenario, key, value, extra):
    sc = get_scenario(scenario)
    with pytest.raises(ParameterError, match=rf"{key} = {value}: with the \w+ kernel .* "
                       rf"neighbours; expected [0-9.]+ <= {key} <= [0-9.]+ "):
        sc.resolve({key: value, **extra})


def test_adaptive_eta_out_of_range_is_refused_before_the_first_step():
    """A hand-composed simulation (no scenario) with AdaptiveH(eta=0.3): a
    ParameterError naming AdaptiveH.eta, not a timestep collapse."""
    import attrs

    from sphkit import AdaptiveH
    from sphkit.smoothing import smoothing_factor_range

    sc = get_scenario("sod")
    params = sc.resolve({"n_left": 80})
    sim = sc.build(params)
    sim = attrs.evolve(sim, smoothing=AdaptiveH(eta=0.3))
    with pytest.raises(ParameterError, match=r"AdaptiveH.eta = 0.3: .*expected 0.75 <= "
                       r"AdaptiveH.eta <= 3 "):
        sim.run(params["t_end"])
    assert smoothing_factor_range(sim.kernel) == (0.75, 3.0)
    from sphkit import get_kernel
    assert smoothing_factor_range(get_kernel("quintic", 3)) == (0.5, 2.0)


def test_h_failures_are_printed_in_the_report():
    rep = RunReport(scenario="x", rhs_evals=40, counters={"h_failures": 40})
    assert "WARNING: in 40 particle-evaluations (of 40 evaluations) h did not converge" \
        in rep.table()
    rep.counters["h_failures"] = 0
    assert "WARNING" not in rep.table() and "h_failures 0" in rep.table()


# ----------------------------------------------------------------------
# 4. calibration: verdicts that do not depend on resolution the wrong way
# ----------------------------------------------------------------------
@pytest.mark.parametrize("n_left", [80, 120, 160])
def test_noh_wall_heating_is_suspect_at_every_resolution(n_left):
    """Noh's implosion: the wall heating (density ~2.6 at the wall against 4) is the
    same at every resolution, and so is the verdict. Before, the L1 scale alone
    (first order in the spacing) passed it at n_left = 80 and 120 (2.0x, 2.8x) and
    failed it at 320 (4.4x)."""
    sim, rep, _ = run("sod", {"preset": "noh", "n_left": n_left})
    c = by_name(rep)["riemann-states"]
    print(n_left, c["detail"], by_name(rep)["riemann-error"]["detail"])
    assert rep.status == "suspect" and c["passed"] is False
    assert 0.35 < c["value"] < 0.6 and abs(c["detail"].count("x = ")) == 1
    assert abs(float(c["detail"].split("x = ")[1].split(",")[0])) < 0.02   # at the wall


@pytest.mark.parametrize("n_left", [80, 160, 320])
def test_sod_states_pass_at_every_resolution(n_left):
    sim, rep, _ = run("sod", {"n_left": n_left})
    c = by_name(rep)["riemann-states"]
    print(n_left, c["detail"])
    assert rep.status == "ok" and c["passed"] is True and c["value"] < 0.1


@pytest.mark.parametrize("v", [0.0, 0.5])
@pytest.mark.parametrize("n_left", [80, 160])
def test_contact_is_ok_when_its_sound_heads_reach_the_ends(v, n_left):
    """A contact (density 1 | 0.25, p = 1, v = 0 or 0.5 on both sides) run to
    t = 0.6, when v -+ c (c = 1.18 and 2.37) has long crossed the tube: nothing
    but the contact moves in the exact solution, so the ends disturb nothing;
    the verdict is ok (it was suspect on riemann-ends)."""
    sim, rep, _ = run("sod", {"n_left": n_left, "rho_l": 1.0, "v_l": v, "p_l": 1.0,
                              "rho_r": 0.25, "v_r": v, "p_r": 1.0, "t_end": 0.6})
    c = by_name(rep)
    print({k: d["detail"] for k, d in c.items()})
    assert rep.status == "ok", rep.failed_checks
    assert c["riemann-ends"]["passed"] is True and c["riemann-states"]["value"] < 0.2
    assert all(np.isfinite(e["rho"]) for e in rep.errors)     # no end masked


def test_toro3_euler_stays_suspect_on_the_states():
    sim, rep, _ = run("sod", {"preset": "toro3", "n_left": 120, "integrator": "euler"})
    assert rep.status == "suspect" and by_name(rep)["riemann-states"]["value"] > 0.5


# ----------------------------------------------------------------------
# 3. every scene refuses a set-up it cannot hold, before it is built
# ----------------------------------------------------------------------
@pytest.mark.parametrize("scenario, overrides, lower", [
    ("sedov", {"n": 1200}, "lower n (particles per box side)"),       # 1.44e6 particles
    ("sedov", {"dim": 3, "n": 120}, "lower n (particles per box side)"),
    ("tait-pulse", {"n": 2_000_000}, "lower n"),
    ("evrard", {"n": 2_000_000}, "lower n"),
    ("planet", {"n": 1_000_000}, "lower n (particles per planet)"),
    ("planet-collision", {"n": 600_000}, "lower n (particles per planet)"),
    ("sod", {"n_left": 20_000_000}, "fewer particles (n_left)"),
])
def test_scene_refuses_what_memory_cannot_hold(monkeypatch, scenario, overrides, lower):
    """With 2 GiB available (80 % of it usable) each scene refuses a set-up whose
    estimate is larger, naming the estimate, the limit and what to lower; its
    defaults still fit."""
    import sphkit.memory

    monkeypatch.setattr(sphkit.memory, "available_memory", lambda: (2.0 * 2**30, "test"))
    sc = get_scenario(scenario)
    with pytest.raises(ParameterError, match=r"needs about [0-9.]+ GiB .*expected at most "
                       r"1.6 GiB") as err:
        sc.resolve(overrides)
    print(err.value)
    assert lower in str(err.value)
    sc.resolve({})


def test_memory_limit_follows_ulimit(tmp_path):
    """Under ``ulimit -v`` (1.5 GB) a Tait pulse of 2e6 particles is refused with the
    address-space limit named (before, it allocated until MemoryError)."""
    import subprocess
    import sys

    code = ("from sphkit import get_scenario\n"
            "try:\n    get_scenario('tait-pulse').resolve({'n': 2000000})\n"
            "except Exception as e:\n    print(type(e).__name__, e)\n")
    out = subprocess.run(["bash", "-c", f"ulimit -v 1500000; {sys.executable} -c \"{code}\""],
                         capture_output=True, text=True, timeout=120)
    print(out.stdout, out.stderr[-500:])
    assert out.stdout.startswith("ParameterError this set-up needs about")
    assert "ulimit -v" in out.stdout and "steps" in out.stdout


def test_memory_estimate_paths():
    from sphkit.memory import estimate_memory

    need, path = estimate_memory(100, 18, 2)          # below the compiled threshold
    assert path == "numpy" and need == 100 * (400 + 160 * 18)
    need, path = estimate_memory(10**6, 58, 3, engine="compiled")
    assert path == "compiled" and need == 1.7e9


def test_smoothing_factor_larger_than_the_body_is_refused():
    """A planet of 20 particles at eta = 3 (in range): ~905 neighbours each, more than
    the scene holds; refused naming eta (it stopped on dt = nan at t = 0.05). Two
    planets of 50 at eta = 1.2 (58 neighbours, of 100) still run (a stability case)."""
    with pytest.raises(ParameterError, match=r"eta = 3.0: a particle would have about 905 "
                       r"neighbours, more than the 20 particles of the scene.*eta <= 0.84"):
        get_scenario("planet").resolve({"n": 20, "eta": 3.0})
    get_scenario("planet").resolve({"n": 20, "eta": 0.8})
    get_scenario("planet-collision").resolve({"n": 50, "eta": 1.2})
