"""Run verdicts: each check fails on the case it exists for and passes on a sound run.

The cases are those a user meets (issue: stiff and extreme cases): forward
Euler on Sod, a fixed
step over the stability limit, particles that never meet a neighbour, and
set-ups that cannot give a meaningful answer (refused before any compute).
"""
from __future__ import annotations

import logging
import subprocess
import sys
import warnings

import numpy as np
import pytest

from sphkit import (ConstantH, CubicSpline, IdealGas, Leapfrog, Particles, ParameterError,
                    RunReport, Simulation, get_scenario)
from sphkit.checks import EnergyDrift, FixedStep, Isolated, ReferenceJump, verdict


def run(name, overrides=None):
    sc = get_scenario(name)
    params = sc.resolve(overrides or {})
    sim = sc.build(params)
    report = sim.run(sc.t_end(params), sc.output_times(params))
    return sim, report


def by_name(report):
    return {c["name"]: c for c in report.checks}


# ----------------------------------------------------------------------
# sound runs pass every check
# ----------------------------------------------------------------------
def test_sod_default_checks_all_pass():
    sim, rep = run("sod", {"n_left": 160})
    c = by_name(rep)
    assert set(c) == {"energy", "fixed-step", "reference-jump", "isolated", "neighbours",
                      "riemann-ends", "riemann-error", "riemann-states"}
    assert rep.status == "ok" and rep.failed_checks == []
    assert all(v["passed"] is True for v in c.values()), c
    assert c["energy"]["value"] < 1e-3          # leapfrog at its adaptive step
    assert c["isolated"]["value"] == 0.0


def test_course_report_tube_rk4_fixed_step_is_within_limit():
    """The course report's RK4 step (dt = 0.005) is 2.3x the policy's step: stable, ok."""
    sim, rep = run("shock-tube", {"t_end": 0.1})
    c = by_name(rep)["fixed-step"]
    print(c)
    assert 1.0 < c["value"] <= 3.0 and c["passed"] is True
    assert rep.status == "ok"


def test_report_gives_the_time_spent_at_the_output_times():
    """``output_time`` is the part of the wall time spent at the output times:
    an observer that sleeps 0.02 s at each of them (t = 0 and four more)
    puts at least 0.1 s there, and no more than the whole run; the table
    says it."""
    import time as _time
    from sphkit.observers import Observer

    class Slow(Observer):
        def observe(self, sim):
            _time.sleep(0.02)

    sc = get_scenario("shock-tube")
    params = sc.resolve({"t_end": 0.04})
    sim = sc.build(params)
    rep = sim.run(0.04, [0.01, 0.02, 0.03], observers=[Slow()])
    assert len(rep.conserved) == 5
    assert 5 * 0.02 <= rep.output_time < rep.wall_time, (rep.output_time, rep.wall_time)
    assert f"({rep.output_time:.3f} s of it at the 5 output times)" in rep.table()


# ----------------------------------------------------------------------
# each check fails where it should
# ----------------------------------------------------------------------
def test_euler_energy_drift_is_suspect():
    sim, rep = run("sod", {"n_left": 160, "integrator": "euler"})
    c = by_name(rep)["energy"]
    print(c)
    assert rep.status == "suspect" and "energy" in rep.failed_checks
    assert c["value"] > 0.05 and "Euler" in c["detail"]


def test_riemann_ends_pass_when_waves_stay_inside():
    sim, rep = run("sod", {"n_left": 80, "t_end": 0.05})
    assert by_name(rep)["riemann-ends"]["passed"] is True


def test_fixed_step_over_limit_warns_before_and_fails(caplog):
    """dt = 0.02 on the course report's tube is ~9x the policy's step."""
    with caplog.at_level(logging.WARNING, logger="sphkit"):
        try:
            sim, rep = run("shock-tube", {"dt": 0.02, "t_end": 0.04})
        except Exception as exc:   # an unstable step may also stop with a NumericalError
            rep = exc.report
    assert any("timestep policy" in r.getMessage() for r in caplog.records)
    c = by_name(rep)["fixed-step"] if rep.checks else None
    if rep.status != "failed":
        print(c)
        assert rep.status == "suspect" and c["passed"] is False and c["value"] > 3.0


def test_tiny_fixed_step_warns_with_step_count(caplog):
    sc = get_scenario("shock-tube")
    params = sc.resolve({"dt": 1e-9, "t_end": 0.05})
    sim = sc.build(params)
    sim.t_end = 0.05
    sim.refresh()
    with caplog.at_level(logging.WARNING, logger="sphkit"):
        FixedStep().start(sim)
    msg = " ".join(r.getMessage() for r in caplog.records)
    assert "5e+07 steps" in msg


def test_isolated_particles_are_suspect():
    """Constant h far below the spacing (set up by hand: the scenarios refuse it)."""
    n = 50
    x = np.linspace(0, 1, n)[:, None]
    p = Particles(x=x, v=np.zeros((n, 1)), m=np.full(n, 1.0 / n), u=np.ones(n),
                  h=np.full(n, 1e-4))
    sim = Simulation(particles=p, kernel=CubicSpline(dim=1), eos=IdealGas(1.4),
                     integrator=Leapfrog(), smoothing=ConstantH())
    rep = sim.run(0.01)
    c = by_name(rep)["isolated"]
    print(c)
    assert rep.status == "suspect" and c["value"] == 1.0 and "below the particle" in c["detail"]


def test_reference_jump_unit():
    rep = RunReport(t_start=0.0)
    rep.errors = [{"t": 0.0, "rho": 0.0}, {"t": 0.1, "rho": 0.01}, {"t": 0.2, "rho": 0.02}]
    r = ReferenceJump().evaluate(None, rep)
    assert r.passed is True and r.value == pytest.approx(1.0)
    rep.errors.append({"t": 0.3, "rho": 0.5})
    r = ReferenceJump().evaluate(None, rep)
    assert r.passed is False and r.value == pytest.approx(25 / 1.5) and "L1(rho)" in r.detail
    assert ReferenceJump().evaluate(None, RunReport()).passed is None


def test_energy_not_judged_with_moving_walls_and_verdict():
    from sphkit import Tait

    class Sim:
        integrator = Leapfrog()
        eos = IdealGas(1.4)

    rep = RunReport()
    rep.energy_drift = float("nan")
    r = EnergyDrift().evaluate(Sim(), rep)
    assert r.passed is None
    assert verdict([r]) == "ok"
    bad = EnergyDrift(limit=1e-3)
    rep.energy_drift = 2e-3
    assert verdict([r, bad.evaluate(Sim(), rep)]) == "suspect"
    Sim.eos = Tait()                       # barotropic: the total energy is not closed
    assert bad.evaluate(Sim(), rep).passed is None


def test_checks_are_per_scene():
    """A scene may drop or retune checks: the verdict follows what it declares.
    (Forward Euler also puts a density spike of 1.44 ahead of the rarefaction at
    n_left = 80, which ``riemann-states`` fails; dropped here with the energy check.)"""
    sc = get_scenario("sod")
    params = sc.resolve({"n_left": 80, "integrator": "euler"})
    sim = sc.build(params)
    sim.checks = [c for c in sim.checks if c.name not in ("energy", "riemann-states")] + [
        EnergyDrift(limit=1.0)]
    rep = sim.run(sc.t_end(params), sc.output_times(params))
    assert rep.status == "ok" and by_name(rep)["energy"]["limit"] == 1.0
    assert isinstance(sim.checks[-1], EnergyDrift) and any(isinstance(c, Isolated)
                                                           for c in sim.checks)


# ----------------------------------------------------------------------
# set-ups refused before any compute
# ----------------------------------------------------------------------
@pytest.mark.parametrize("overrides, match", [
    ({"n_left": 4}, r"n_left = 4; expected >= 8"),
    ({"h": 1e-6}, r"h = 1e-06 is below the particle spacing.*expected h >= 0.0075"),
    ({"h": 10.0}, r"more than a quarter of the tube.*expected h <= 0.075"),
    ({"rho_r": 1e-4, "p_r": 0.1}, r"leaves 0 particle\(s\) right.*n_left >= 80000"),
    ({"h": "nan"}, r"'h' = nan: expected a finite number"),
    ({"p_l": "inf"}, r"'p_l' = inf: expected a finite number"),
])
def test_setup_validation(overrides, match):
    with pytest.raises(ParameterError, match=match):
        get_scenario("shock-tube").resolve(overrides)


# ----------------------------------------------------------------------
# the command line: exit code 3 for suspect
# ----------------------------------------------------------------------
def test_cli_exit_codes_for_suspect(tmp_path):
    cmd = [sys.executable, "-m", "sphkit.cli", "run", "sod", "--set", "n_left=160",
           "--set", "integrator=euler", "--no-figures", "--no-progress"]
    proc = subprocess.run(cmd + ["--out", str(tmp_path / "a")], capture_output=True, text=True)
    assert proc.returncode == 3, proc.stderr
    assert "status: suspect (energy, riemann-states)" in proc.stdout and "FAIL  energy" in proc.stdout
    assert "verdict suspect" in proc.stderr
    proc = subprocess.run(cmd + ["--out", str(tmp_path / "b"), "--allow-suspect"],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    import json
    rep = json.loads((tmp_path / "b" / "report.json").read_text())
    assert rep["status"] == "suspect" and rep["failed_checks"] == ["energy", "riemann-states"]


# ----------------------------------------------------------------------
# close encounters: the approach constraint
# ----------------------------------------------------------------------
def _bodies_relative_speed(sim, body):
    p = sim.particles
    v = [np.average(p.v[body == b], axis=0, weights=p.m[body == b]) for b in (0, 1)]
    return float(np.linalg.norm(v[1] - v[0]))


def test_fast_head_on_collision_does_not_tunnel():
    """50 + 50 particles head-on at 100 v_esc: without the approach limit the steps
    (set by each planet's sound speed) were longer than a crossing and the planets
    passed through each other untouched. Now the gap closes by at most 30 % a step,
    the planets meet, and head-on they stop each other: the bodies' relative speed
    falls far below the initial one."""
    sc = get_scenario("planet-collision")
    params = sc.resolve({"n": 50, "b": 0.0, "v_contact": 100.0, "t_end": 1.0,
                         "n_outputs": 1})
    sim = sc.build(params)
    body = sc.body.copy()
    v0 = _bodies_relative_speed(sim, body)
    rep = sim.run(sc.t_end(params), sc.output_times(params))
    v1 = _bodies_relative_speed(sim, body)
    print(f"relative speed {v0:.3g} -> {v1:.3g}; bound by {rep.binding}")
    assert rep.binding.get("approach", 0) >= 1
    assert v1 < 0.2 * v0
    assert rep.status == "ok"


def test_approach_constraint_unit():
    from sphkit.timestep import Approach

    class S:
        x = np.array([[0.0, 0, 0], [0.2, 0, 0], [10.0, 0, 0], [10.2, 0, 0]])
        v = np.array([[1.0, 0, 0], [1.0, 0, 0], [-1.0, 0, 0], [-1.0, 0, 0]])
        m = np.ones(4)
        h = np.full(4, 0.1)
    c = Approach([0, 0, 1, 1], C=0.5)
    dt = c.per_particle(S)
    # centres 10 apart, radii 0.1 each, closing at 2: 0.5 * 9.8 / 2
    np.testing.assert_allclose(dt, 2.45)
    S.v = -S.v                       # moving apart: no limit
    assert np.all(np.isinf(c.per_particle(S)))


def _approach_reference(bodies, x, v, m, h, C):
    """The close-encounter limit written out body pair by body pair."""
    labels = sorted(set(bodies.tolist()))
    out = np.full(len(m), np.inf)
    stats = {}
    for b in labels:
        k = bodies == b
        com = (m[k, None] * x[k]).sum(0) / m[k].sum()
        vel = (m[k, None] * v[k]).sum(0) / m[k].sum()
        stats[b] = (com, vel, np.sqrt(((x[k] - com) ** 2).sum(1)).max())
    for ia, a in enumerate(labels):
        for b in labels[ia + 1:]:
            (ca, va, ra), (cb, vb, rb) = stats[a], stats[b]
            d = cb - ca
            dist = np.linalg.norm(d)
            w = -d @ (vb - va) / dist
            if w > 0:
                dt = C * max(dist - ra - rb, h.min()) / w
                for lab in (a, b):
                    out[bodies == lab] = np.minimum(out[bodies == lab], dt)
    return out


@pytest.mark.parametrize("dim", [2, 3])
def test_approach_constraint_interleaved_bodies(dim):
    """Three bodies whose particles are interleaved (labels not grouped, not
    0..n-1), two of them closing: the limit equals the pair-by-pair formula."""
    from sphkit.timestep import Approach

    seed = 11
    rng = np.random.default_rng(seed)
    print("seed", seed)
    bodies = rng.permutation(np.repeat([7, -2, 40], [30, 20, 25]))
    centre = {7: 0.0, -2: 5.0, 40: 12.0}
    drift = {7: 1.0, -2: -1.5, 40: 3.0}      # 7 and -2 close; 40 runs away
    x = rng.normal(scale=0.3, size=(bodies.size, dim))
    v = rng.normal(scale=0.05, size=(bodies.size, dim))
    for b in centre:
        x[bodies == b, 0] += centre[b]
        v[bodies == b, 0] += drift[b]

    class S:
        pass
    S.x, S.v, S.m, S.h = x, v, rng.random(bodies.size) + 0.5, rng.random(bodies.size) * 0.05 + 0.01
    dt = Approach(bodies, C=0.4).per_particle(S)
    ref = _approach_reference(bodies, S.x, S.v, S.m, S.h, 0.4)
    print("dt per body", {b: float(dt[bodies == b][0]) for b in centre})
    assert np.isfinite(dt[bodies == 7]).all() and np.isfinite(dt[bodies == -2]).all()
    np.testing.assert_allclose(dt, ref, rtol=1e-12)


def test_timestep_nan_is_diagnosed():
    """A NaN step from a constraint stops with the particle named, instead of
    the constraint dropping out silently (argmin stops at a NaN)."""
    from sphkit.errors import NumericalError
    from sphkit.timestep import TimestepPolicy

    class S:
        h = np.full(4, 0.1)
        vsig = np.array([1.0, 2.0, np.nan, 0.5])
        a = np.zeros((4, 3))
        u = np.ones(4)
        dudt = np.zeros(4)
    with pytest.raises(NumericalError, match=r"'cfl' gave dt = nan at particle\(s\) \[2\]"):
        TimestepPolicy().propose(S)
    S.vsig = np.array([1.0, 2.0, 0.0, 0.5])   # vsig = 0: unconstrained, not an error
    info = TimestepPolicy().propose(S)
    assert (info.constraint, info.index) == ("cfl", 1) and info.dt == pytest.approx(0.015)
    S.h = np.array([0.1, 0.1, 0.0, 0.1])        # h = 0 with vsig = 0: 0 / 0, named, no warning
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(NumericalError, match=r"\[2\]"):
            TimestepPolicy().propose(S)


def test_approach_needs_one_label_per_particle():
    from sphkit.errors import ParameterError
    from sphkit.timestep import Approach

    class S:
        x = np.zeros((5, 3))
        v = np.zeros((5, 3))
        m = np.ones(5)
        h = np.ones(5)
    with pytest.raises(ParameterError, match="4 body labels for 5 particles"):
        Approach([0, 0, 1, 1]).per_particle(S)


def test_euler_on_toro3_error_is_suspect_leapfrog_ok():
    """Forward Euler on Toro's blast conserves energy well enough (drift < 1 %) but
    its density error is 3.4x the leapfrog's at the same resolution: the
    resolution-scaled error check flags it, and passes the leapfrog."""
    ratio = {}
    for integ in ("leapfrog", "euler"):
        sim, rep = run("sod", {"preset": "toro3", "n_left": 120, "integrator": integ})
        c = by_name(rep)["riemann-error"]
        print(integ, c["detail"])
        ratio[integ] = c["value"]
        assert by_name(rep)["energy"]["passed"] is True
        assert rep.status == ("ok" if integ == "leapfrog" else "suspect")
    assert ratio["leapfrog"] < 1.5 < 3.0 < ratio["euler"]


def test_relaxed_check_reads_the_relaxation_records():
    """The planets' ``relaxed`` check: a relaxation stopped at its time limit fails
    (the 50-particle planet with relax_tol = 1e-6 stops at 30 t_dyn with a residual
    7.3e-3, measured), a converged one passes, an unrelaxed table is not judged."""
    from sphkit_gravity.scenarios import Relaxed

    ok = {"converged": True, "residual": 0.009, "t_relax": 6.0}
    stuck = {"converged": False, "residual": 0.0073, "t_relax": 30.0}
    rep = RunReport(scenario="x", n_particles=1, n_fixed=0, dim=3, t_start=0.0)
    r = Relaxed({"planet1": ok, "planet2": ok, "orbit": {}}, 0.01).evaluate(None, rep)
    assert r.passed is True and r.value == 0.009
    r = Relaxed({"planet1": ok, "planet2": stuck}, 1e-6).evaluate(None, rep)
    assert r.passed is False and "planet2 (force residual 0.0073 after 30 t_dyn)" in r.detail
    assert "planet1" not in r.detail
    r = Relaxed({"planet": {"relaxed": False, "source": "t.csv"}}, 0.01).evaluate(None, rep)
    assert r.passed is None and "not judged" in r.detail


def test_neighbours_check_fails_on_too_few_and_too_many():
    """h out of its sane range against the spacing: the adaptive Sod tube at eta = 0.7
    would have ~2.8 neighbours (under 3; the particles barely see each other) and is
    refused before it runs, naming h_factor; a 3D lattice with h = 0.3 spacings has
    ~0.9 (under 14.1, the 3D minimum), one with h = 4 spacings ~2145 (over the
    particle count, 216)."""
    from types import SimpleNamespace

    from sphkit.checks import Neighbours

    with pytest.raises(ParameterError, match=r"h_factor = 0.7: .* about 2.8 neighbours; "
                       r"expected 0.75 <= h_factor <= 3"):
        run("sod", {"n_left": 128, "h_factor": 0.7})
    sim, rep = run("sod", {"n_left": 128})
    assert by_name(rep)["neighbours"]["passed"] is True and "~4 to 4" in \
        by_name(rep)["neighbours"]["detail"]
    g = (np.arange(6) + 0.5) / 6
    x = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)

    def lattice(h):
        parts = Particles(x=x, v=np.zeros_like(x), m=np.full(216, 1 / 216), u=np.ones(216),
                          h=np.full(216, h / 6), rho=np.ones(216))
        fake = SimpleNamespace(particles=parts, kernel=CubicSpline(3), last=object(), t=0.0)
        chk = Neighbours()
        chk.start(fake)
        chk.observe(fake)
        return chk.evaluate(fake, None)

    r = lattice(0.3)
    print(r.detail)
    assert r.passed is False and r.value == 1.0 and "sane: 14.1 to 216" in r.detail
    r = lattice(4.0)
    print(r.detail)
    assert r.passed is False and r.value == 1.0 and "2.14e+03" in r.detail
