"""Jupiter-like planets: profile, placement, relaxation, cache, equilibrium, orbit,
collision conservation, rotation, tables, the scenarios (remnant analysis:
tests/analysis/test_remnant.py).

Reference numbers (shared/VERIFY.md, n = 1 polytrope in G = M = R = 1):
K = 2/pi, rho_c = pi/4, W = -3/4, U = 1/4; half the mass inside 0.6066 R,
90 % inside 0.8485 R; two planets 4 R apart on a parabolic head-on orbit
touch at sqrt(2) after 1.72.
"""
from __future__ import annotations

import json
import time

import numpy as np
import pytest

from sphkit import IdealGas
from sphkit.errors import ParameterError, ParticleError
from sphkit.gravity import DirectGravity

from sphkit_gravity.cache import CACHE_STATS, PlanetSpec, build_planet, planet_cache_dir
from sphkit_gravity.collision import approach_orbit, escape_speed, place_bodies
from sphkit_gravity.planet import (central_density, enclosed_mass, half_mass_radius,
                                   place_particles, planet_simulation, polytrope_K,
                                   polytrope_density, radius_of_mass_fraction)
from sphkit_gravity.table import read_columns, read_table, write_table

SEED = 20240611


# ---------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def cache_root(tmp_path_factory):
    return tmp_path_factory.mktemp("planet-cache")


@pytest.fixture(scope="module")
def relaxed600(cache_root):
    t0 = time.perf_counter()
    planet = build_planet(PlanetSpec(n=600), cache_dir=cache_root)
    print(f"relaxed 600 particles in {time.perf_counter() - t0:.1f} s: residual "
          f"{planet.residual:.3e}, creep {planet.info['creep']:.1e} after "
          f"{planet.info['t_relax']:.1f} t_dyn, E_kin/|W| = {planet.info['ekin_ratio']:.2e}")
    return planet


@pytest.fixture(scope="module")
def spun300(cache_root):
    return build_planet(PlanetSpec(n=300, omega=0.289), cache_dir=cache_root)


# ---------------------------------------------------------------------- profile
def test_profile_reference_numbers():
    assert polytrope_K() == pytest.approx(2 / np.pi)
    assert central_density() == pytest.approx(np.pi / 4)
    assert enclosed_mass(1.0) == pytest.approx(1.0)
    assert radius_of_mass_fraction(0.5) == pytest.approx(0.6066, abs=1e-4)
    assert radius_of_mass_fraction(0.9) == pytest.approx(0.8485, abs=1e-4)
    r = np.linspace(0, 1, 20001)
    mass = np.trapezoid(4 * np.pi * r**2 * polytrope_density(r), r)
    assert mass == pytest.approx(1.0, rel=1e-6)
    # SI: K = 2.0767e5 m^5 kg^-1 s^-2 and rho_c = 4363 kg/m^3 for Jupiter
    from sphkit_gravity.planet import G_SI, M_JUPITER, R_JUPITER
    assert polytrope_K(R_JUPITER, G_SI) == pytest.approx(2.0767e5, rel=1e-3)
    assert central_density(M_JUPITER, R_JUPITER) == pytest.approx(4363, rel=1e-3)


@pytest.mark.parametrize("n", [600, 2400])
def test_placement_reproduces_enclosed_mass(n):
    x, m = place_particles(n, M=3.0, R=2.0)
    assert m.sum() == pytest.approx(3.0) and np.all(m == m[0])
    r = np.sort(np.linalg.norm(x - np.average(x, axis=0, weights=m), axis=1))
    assert r.max() < 2.0
    # M(<r) of the particles against the profile, everywhere, within a particle or two
    m_part = np.arange(1, n + 1) * 3.0 / n
    err = np.max(np.abs(m_part - enclosed_mass(r, 3.0, 2.0))) / 3.0
    print(f"n = {n}: max |M_particles(<r) - M(<r)| / M = {err:.2e}")
    assert err < 3.0 / n
    rh = half_mass_radius(x, m)
    print(f"n = {n}: half-mass radius {rh / 2.0:.4f} R (0.6066 expected)")
    assert rh / 2.0 == pytest.approx(0.6066, rel=0.01)


def test_placement_is_a_lattice_not_random():
    x, _ = place_particles(600)
    from scipy.spatial import cKDTree
    d, _ = cKDTree(x).query(x, k=2)
    nn = d[:, 1]
    # lattice: the nearest-neighbour distance varies smoothly (random would give ~50 %)
    local = nn / (1.0 / np.cbrt(600 * polytrope_density(np.linalg.norm(x, axis=1)) / 1.0))
    assert np.std(local) / np.mean(local) < 0.15


# ---------------------------------------------------------------------- relaxation, cache
def test_relaxed_planet_meets_criterion(relaxed600):
    p = relaxed600
    assert p.info["converged"]
    assert p.residual < p.spec.tol
    assert p.info["creep"] < p.spec.creep_tol
    assert p.info["ekin_ratio"] < 1e-4
    # the softened, discrete W is close to -3/4 (softening makes it a bit less bound)
    assert p.info["W"] == pytest.approx(-0.75, rel=0.05)
    assert half_mass_radius(p.x, p.m) == pytest.approx(0.6066, rel=0.03)
    assert np.allclose(p.u, polytrope_K() * p.rho)


def test_cache_second_build_is_a_hit(tmp_path):
    spec = PlanetSpec(n=100, t_min=0.5, t_max=1.0)
    before = dict(CACHE_STATS)
    first = build_planet(spec, cache_dir=tmp_path)
    assert not first.from_cache and first.path.exists()
    mtime = first.path.stat().st_mtime_ns
    second = build_planet(spec, cache_dir=tmp_path)
    assert second.from_cache
    assert CACHE_STATS["hits"] == before["hits"] + 1
    assert CACHE_STATS["writes"] == before["writes"] + 1
    assert first.path.stat().st_mtime_ns == mtime
    for k in ("x", "v", "m", "u", "h", "rho"):
        assert np.array_equal(getattr(first, k), getattr(second, k))
    assert second.info["residual"] == first.info["residual"]
    # another recipe is another entry; no temporary files are left behind
    assert PlanetSpec(n=100, omega=0.1).key() != spec.key()
    assert [f.name for f in tmp_path.iterdir()] == [first.path.name]
    # a damaged entry is ignored and rebuilt: foreign bytes, and a zip cut short
    # (a run killed while writing it; this used to raise BadZipFile in every later run)
    good = first.path.read_bytes()
    for damaged in (b"not an npz", good[: len(good) // 2]):
        first.path.write_bytes(damaged)
        third = build_planet(spec, cache_dir=tmp_path)
        assert not third.from_cache
        assert build_planet(spec, cache_dir=tmp_path).from_cache


def test_cache_dir_from_environment(monkeypatch, tmp_path):
    monkeypatch.setenv("SPHKIT_CACHE", str(tmp_path))
    assert planet_cache_dir() == tmp_path / "planets"
    assert planet_cache_dir(tmp_path / "x") == tmp_path / "x"
    monkeypatch.delenv("SPHKIT_CACHE")
    assert planet_cache_dir().parts[-3:] == (".cache", "sphkit", "planets")


# ---------------------------------------------------------------------- equilibrium
def _central_density(p):
    """Mean SPH density of the innermost 2 % of the particles (at least 8)."""
    r = np.linalg.norm(p.x - np.average(p.x, axis=0, weights=p.m), axis=1)
    return float(np.mean(p.rho[np.argsort(r)[:max(8, p.n // 50)]]))


def _evolve_isolated(planet, t_end):
    parts = planet.scaled()
    sim = planet_simulation(parts, eos=IdealGas(gamma=2.0), gravity="direct")
    sim.refresh()
    rho_c0 = _central_density(sim.particles)
    rh0 = half_mass_radius(sim.particles.x, sim.particles.m)
    rep = sim.run(t_end, output_times=list(np.arange(1.0, t_end, 1.0)))
    p = sim.particles
    c = sim.conserved()
    W = abs(c["E_pot"])
    out = {"rho_c0": rho_c0, "rho_c": _central_density(p), "rh0": rh0,
           "rh": half_mass_radius(p.x, p.m), "ekin_ratio": c["E_kin"] / W,
           "energy_drift": rep.energy_drift, "report": rep}
    print(f"N = {p.n}: rho_c {rho_c0:.4f} -> {out['rho_c']:.4f} (pi/4 = {np.pi / 4:.4f}), "
          f"r_half {rh0:.4f} -> {out['rh']:.4f} (0.6066), E_kin/|W| = {out['ekin_ratio']:.2e}, "
          f"energy drift {rep.energy_drift:.2e}, {rep.steps} steps, {rep.wall_time:.1f} s")
    return out


def _check_equilibrium(o, tol_rho):
    # central density against the relaxed start (SPH smooths the peak below pi/4)
    assert o["rho_c"] == pytest.approx(o["rho_c0"], rel=tol_rho)
    assert 0.8 * np.pi / 4 < o["rho_c0"] < np.pi / 4
    assert o["rh"] == pytest.approx(o["rh0"], rel=0.02)
    assert o["rh"] == pytest.approx(0.6066, rel=0.03)
    assert o["ekin_ratio"] < 1e-3
    assert o["energy_drift"] <= 1e-3


def test_isolated_planet_600_stays_in_equilibrium(relaxed600):
    o = _evolve_isolated(relaxed600, 5.0)
    _check_equilibrium(o, 0.05)


@pytest.mark.slow
def test_isolated_planet_2400_stays_in_equilibrium(cache_root):
    planet = build_planet(PlanetSpec(n=2400), cache_dir=cache_root)
    print(f"relaxed 2400: residual {planet.residual:.3e}, creep {planet.info['creep']:.1e}, "
          f"{planet.info['t_relax']:.1f} t_dyn, {planet.info['wall_time']:.0f} s")
    assert planet.info["converged"]
    o = _evolve_isolated(planet, 5.0)
    _check_equilibrium(o, 0.03)


# ---------------------------------------------------------------------- rotation
def test_spun_planet_angular_momentum_is_I_omega(spun300):
    M, R, G = 2.0, 3.0, 1.5
    p = spun300.scaled(M, R, G)
    omega = 0.289 * np.sqrt(G * M / R**3)
    L = np.cross(p.x, p.m[:, None] * p.v).sum(axis=0)
    # the inertia tensor of the particles: L = I . Omega (products of inertia included)
    r2 = np.einsum("ij,ij->i", p.x, p.x)
    inertia = np.eye(3) * np.sum(p.m * r2) - np.einsum("i,ij,ik->jk", p.m, p.x, p.x)
    assert np.allclose(L, inertia @ [0.0, 0.0, omega], rtol=0, atol=1e-12 * L[2])
    Izz, Ixx = inertia[2, 2], inertia[0, 0]
    assert L[2] == pytest.approx(Izz * omega, rel=1e-12)
    assert np.hypot(L[0], L[1]) < 0.01 * L[2]        # nearly symmetric about z
    # a rotating planet relaxes oblate: larger moment of inertia about the spin axis
    print(f"spun planet: I_zz / I_xx = {Izz / Ixx:.4f}")
    assert Izz / Ixx > 1.01
    assert spun300.info["converged"]


# ---------------------------------------------------------------------- orbit
def _integrate_two_points(app, M1, M2, G):
    from scipy.integrate import solve_ivp

    def f(t, y):
        x1, x2, v1, v2 = y[:3], y[3:6], y[6:9], y[9:]
        d = x2 - x1
        a = G * d / np.linalg.norm(d)**3
        return np.concatenate([v1, v2, M2 * a, -M1 * a])

    def contact(t, y):
        return np.linalg.norm(y[3:6] - y[:3]) - app.r_contact
    contact.terminal = True
    y0 = np.concatenate([app.x1, app.x2, app.v1, app.v2])
    sol = solve_ivp(f, (0, 10 * app.t_contact + 10), y0, rtol=1e-11, atol=1e-13,
                    events=contact, method="DOP853")
    y = sol.y_events[0][0]
    r, v = y[3:6] - y[:3], y[9:] - y[6:9]
    return sol.t_events[0][0], r, v


@pytest.mark.parametrize("M1, M2, vc_esc, b, d", [
    (1.0, 1.0, 1.0, 0.0, 4.0),     # VERIFY.md: parabolic head-on, touch at sqrt(2) after 1.72
    (1.0, 1.0, 1.1, 0.6, 4.0),     # the glancing showcase, hyperbolic
    (1.0, 0.3, 0.8, 0.5, 3.0),     # bound, unequal masses
    (2.0, 1.0, 1.3, 0.95, 6.0),    # nearly grazing
])
def test_orbit_reaches_contact_as_requested(M1, M2, vc_esc, b, d):
    G, rc = 1.0, 2.0
    vc = vc_esc * escape_speed(M1, M2, 1.0, 1.0, G)
    app = approach_orbit(M1, M2, rc, vc, b, d, G)
    assert np.allclose(M1 * app.x1 + M2 * app.x2, 0, atol=1e-14)
    assert np.allclose(M1 * app.v1 + M2 * app.v2, 0, atol=1e-14)
    t, r, v = _integrate_two_points(app, M1, M2, G)
    speed = np.linalg.norm(v)
    bb = np.linalg.norm(np.cross(r, v)) / (np.linalg.norm(r) * speed)
    print(f"t_contact {t:.6f} (predicted {app.t_contact:.6f}), v {speed:.6f} ({vc:.6f}), "
          f"b {bb:.6f} ({b})")
    assert t == pytest.approx(app.t_contact, rel=1e-6)
    assert speed == pytest.approx(vc, rel=1e-8)
    assert bb == pytest.approx(b, abs=1e-7)
    if b == 0.0 and vc_esc == 1.0:
        assert app.t_contact == pytest.approx(1.72, abs=0.005)
        assert speed == pytest.approx(np.sqrt(2), rel=1e-8)


def test_orbit_that_never_was_that_far_apart_is_rejected():
    with pytest.raises(ParameterError, match="apoapsis"):
        approach_orbit(1.0, 1.0, 2.0, 0.5, 0.3, 10.0)
    with pytest.raises(ParameterError, match="b ="):
        approach_orbit(1.0, 1.0, 2.0, 1.0, 1.5, 4.0)


# ---------------------------------------------------------------------- collision
def test_short_collision_conserves_momentum_and_energy(spun300):
    M, R, G = 1.0, 1.0, 1.0
    p1 = spun300.scaled(M, R, G)
    p2 = spun300.scaled(M, R, G)
    app = approach_orbit(M, M, 2 * R, 1.1 * escape_speed(M, M, R, R), 0.6, 2.3 * R)
    parts, body = place_bodies(p1, p2, app)
    assert body.sum() == p2.n
    sim = planet_simulation(parts, eos=IdealGas(gamma=2.0), gravity="direct")
    assert isinstance(sim.gravity, DirectGravity)
    t_end = app.t_contact + 1.0          # through first contact
    rep = sim.run(t_end, output_times=[app.t_contact])
    c0, c1 = rep.conserved[0], rep.conserved[-1]
    dP = np.linalg.norm(np.subtract(c1["momentum"], c0["momentum"])) / c0["momentum_scale"]
    L0 = np.array(c0["angular_momentum"])
    dL = np.linalg.norm(np.array(c1["angular_momentum"]) - L0) / np.linalg.norm(L0)
    print(f"collision 2 x 300 to t = {t_end:.3f} ({rep.steps} steps, {rep.wall_time:.1f} s): "
          f"dP/P {dP:.2e}, dL/L {dL:.2e}, energy drift {rep.energy_drift:.2e}")
    assert dP <= 1e-6
    assert dL <= 1e-6
    # the issue asks for 1e-2; measured 7.3e-5 with the softening grad-h terms
    # (1.9e-3 without them), so hold it to 1e-3
    assert rep.energy_drift <= 1e-3
    # the bodies did touch: some heating by shocks
    assert c1["E_th"] > c0["E_th"]


# ---------------------------------------------------------------------- tables
def test_table_round_trip(tmp_path):
    rng = np.random.default_rng(SEED)
    print(f"seed = {SEED}")
    n = 50
    x, v = rng.normal(size=(n, 3)), rng.normal(size=(n, 3))
    m, rho, p = rng.uniform(0.1, 1, n), rng.uniform(0.1, 1, n), rng.uniform(0, 1, n)
    path = write_table(tmp_path / "planet.txt", x, v, m, rho, p, header="a test planet")
    text = path.read_text().splitlines()
    # comments and blank lines are allowed anywhere
    text.insert(3, "")
    text.insert(5, "   # an indented comment")
    text[7] += "   # a trailing comment"
    path.write_text("\n".join(text) + "\n")
    c = read_columns(path)
    for k, ref in (("x", x), ("v", v), ("m", m), ("rho", rho), ("p", p)):
        assert np.array_equal(c[k], ref)
    parts = read_table(path, gamma=2.0, eta=1.2)
    assert np.allclose(parts.u, p / rho)              # u = p / ((gamma - 1) rho)
    assert np.allclose(parts.h, 1.2 * np.cbrt(m / rho))
    parts = read_table(path, gamma=5 / 3)
    assert np.allclose(parts.u, p / (2 / 3 * rho))


GOOD = "0 0 0 0 0 0 1 1 1"


@pytest.mark.parametrize("bad, error, words", [
    ("0 0 0 0 0 0 1 1", ParameterError, "expected 9 columns"),
    ("0 0 0 0 0 0 1 1 1 1", ParameterError, "found 10"),
    ("0 0 zero 0 0 0 1 1 1", ParameterError, "'z' = 'zero' is not a number"),
    ("0 0 0 nan 0 0 1 1 1", ParticleError, "'vx' = nan is not finite"),
    ("0 0 0 0 0 0 inf 1 1", ParticleError, "not finite"),
    ("0 0 0 0 0 0 0 1 1", ParticleError, "m = 0.0; expected m > 0"),
    ("0 0 0 0 0 0 1 -1 1", ParticleError, "rho = -1.0; expected rho > 0"),
    ("0 0 0 0 0 0 1 1 -0.5", ParticleError, "p = -0.5; expected p >= 0"),
])
def test_table_rejects_malformed_rows_naming_the_line(tmp_path, bad, error, words):
    path = tmp_path / "bad.txt"
    path.write_text(f"# x y z vx vy vz m rho p\n1 2 3 0 0 0 1 1 1\n\n{bad}\n{GOOD}\n")
    with pytest.raises(error) as info:
        read_columns(path)
    msg = str(info.value)
    assert f"bad.txt:4:" in msg and words in msg and bad in msg
    if error is ParticleError:
        assert info.value.indices.tolist() == [1]


def test_table_empty_and_duplicates(tmp_path):
    path = tmp_path / "empty.txt"
    path.write_text("# nothing here\n\n")
    with pytest.raises(ParameterError, match="no particle rows"):
        read_columns(path)
    path.write_text(f"{GOOD}\n1 0 0 0 0 0 1 1 1\n{GOOD}\n")
    with pytest.raises(ParticleError, match=r"lines \[1, 3\]"):
        read_table(path)
    with pytest.raises(ParameterError, match="cannot read"):
        read_columns(tmp_path / "missing.txt")


# ---------------------------------------------------------------------- scenarios
def test_scenarios_resolve_units():
    from sphkit.scenarios import get_scenario
    from sphkit_gravity.planet import M_JUPITER, R_JUPITER

    sc = get_scenario("planet-collision")
    p = sc.resolve({})
    assert (p["n"], p["b"], p["omega1"], p["units"]) == (600, 0.5, 0.289, "code")
    si = sc.resolve({"units": "si", "mass2": 5e26})
    assert si["mass1"] == M_JUPITER and si["radius2"] == R_JUPITER and si["mass2"] == 5e26
    assert si["omega1"] == pytest.approx(1.76e-4, rel=2e-3)
    assert si["t_end"] == pytest.approx(p["t_end"] * 1642, rel=1e-3)
    with pytest.raises(ParameterError, match="b ="):
        sc.resolve({"b": 1.5})


def test_planet_scenario_runs_end_to_end(tmp_path, monkeypatch):
    from sphkit.cli import run_scenario

    monkeypatch.setenv("SPHKIT_CACHE", str(tmp_path / "cache"))
    over = {"n": 100, "t_end": 0.5, "n_outputs": 2}
    report, out = run_scenario("planet", over, out=tmp_path / "run", progress=False)
    assert report.status == "ok" and report.n_particles == 100
    for f in ("snapshot.pvd", "run.json", "report.json", "snapshots.png", "conserved.png",
              "profile.png", "analysis.json"):
        assert (out / f).exists(), f
    assert len(list(out.glob("*.vtu"))) == 3
    ana = json.loads((out / "analysis.json").read_text())
    assert ana["remnant"][-1]["remnant_fraction"] > 0.99
    assert report.errors and report.errors[-1]["rho"] < 0.2   # vs the n = 1 profile
    # the second run finds the relaxed planet in the cache
    hits = CACHE_STATS["hits"]
    run_scenario("planet", over, out=tmp_path / "run2", progress=False, figures=False)
    assert CACHE_STATS["hits"] == hits + 1


def test_planet_scenario_from_a_table(tmp_path):
    from sphkit.scenarios import get_scenario

    x, m = place_particles(80, M=2.0, R=1.5)
    rho = polytrope_density(np.linalg.norm(x, axis=1), 2.0, 1.5) + 0.01
    path = write_table(tmp_path / "given.txt", x, np.zeros_like(x), m, rho,
                       polytrope_K(1.5) * rho**2)
    sc = get_scenario("planet")
    params = sc.resolve({"table": str(path), "relax_tables": False, "omega": 0.2,
                         "cache": False, "t_end": 0.2})
    sim = sc.build(params)
    assert sim.particles.n == 80 and sim.particles.m.sum() == pytest.approx(2.0)
    Lz = np.cross(sim.particles.x, sim.particles.m[:, None] * sim.particles.v)[:, 2].sum()
    assert Lz > 0
    rep = sim.run(0.2)
    assert rep.status == "ok"


def test_gravity_help_states_the_real_auto_threshold():
    """The planets' `gravity` help text quotes sphkit.gravity.DIRECT_BELOW (not imported there)."""
    from sphkit.gravity import DIRECT_BELOW
    from sphkit_gravity import PlanetScenario

    assert f"below {DIRECT_BELOW} particles" in PlanetScenario.params["gravity"].help
