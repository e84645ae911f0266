"""The SWIFT hand-off as SWIFT sees it (no SWIFT needed here).

* every exported scene meets SWIFT's own domain condition on the ICs, with the
  shift its parameter file asks for (``src/space.c``, ``space_init``:
  after ``parts[k].x[j] += shift[j]``, a non-periodic run aborts with "Not all
  particles are within the specified domain" unless ``0 <= x[j] < dim[j]`` for
  j = 0, 1, 2, ``dim`` being ``Header/BoxSize``); periodic scenes stay periodic;
* frozen particles become SWIFT boundary particles (``ID <=
  BoundaryParticles:boundary_particle_max_id``,
  ``src/forcing/boundary_particles/forcing.h``);
* a round trip: a sphkit run's states written as SWIFT snapshots come back
  through ``import-swift`` with the run's own report figures.
"""
from __future__ import annotations

import re
import shutil

import numpy as np
import pytest

h5py = pytest.importorskip("h5py")

from sphkit import ParameterError, get_scenario, registry  # noqa: E402
from sphkit.cli import main  # noqa: E402
from sphkit.export import export_swift, import_swift_report  # noqa: E402
from sphkit.io.swift import read_swift_timesteps  # noqa: E402
from sphkit.observers import Recorder  # noqa: E402
from sphkit.report import RunReport  # noqa: E402

#: small versions of the scenes, so that every one is exported here
SMALL = {
    "sedov": {"n": 32},
    "sedov-3d": {"dim": 3, "n": 32},
    "sod": {},
    "shock-tube": {},
    "evrard": {"n": 300},
    "planet": {"n": 100},
    "planet-collision": {"n": 50},
    "earth-impact": {"n": 3100, "t_end": 600.0},
    "layered-planet": {"n": 1500, "t_end": 0.1},
    "gresho": {"n": 16},
    "acoustic-wave": {"n": 32},
    "noh": {"n": 40},
    "square": {"n": 16},
    "kelvin-helmholtz": {"n": 32},
}
#: scenes that cannot go to SWIFT, and why
REFUSED = {"tait-pulse": "does not declare its units",
           # its periodic box is nx/4 planes across: narrower than SWIFT's three
           # top-level cells of 1.1 kernel supports each
           "material-slab": "too small for the largest kernel support"}


def parse_yml(text: str) -> dict:
    """SWIFT's parameter file as {section: {key: value}} (its YAML subset)."""
    out, section = {}, None
    for line in text.splitlines():
        line = line.split("#")[0].rstrip()
        if not line:
            continue
        if not line.startswith(" "):
            section = line.rstrip(":")
            out[section] = {}
        else:
            key, value = line.strip().split(":", 1)
            out[section][key] = value.strip()
    return out


def swift_domain_ok(ics, yml) -> tuple[bool, str]:
    """SWIFT's condition on the ICs' positions (src/space.c, space_init)."""
    par = parse_yml(yml.read_text())
    ic = par["InitialConditions"]
    shift = np.zeros(3)
    if "shift" in ic:
        shift = np.array([float(v) for v in ic["shift"].strip("[]").split(",")])
    periodic = int(ic.get("periodic", "0")) == 1
    with h5py.File(ics, "r") as f:
        box = np.asarray(f["Header"].attrs["BoxSize"], dtype=np.float64)
        if box.size == 1:
            box = np.full(3, float(box[0]))
        x = f["PartType0/Coordinates"][()].astype(np.float64) + shift
    bad = ((x < 0) | (x >= box)).any(axis=1)
    return not bad.any(), (f"{int(bad.sum())} of {len(x)} particles outside [0, {box}) after "
                           f"the shift {shift} (periodic: {periodic})")


def _scene(key):
    return ("sedov", SMALL[key]) if key == "sedov-3d" else (key, SMALL[key])


def test_every_scene_is_covered():
    """A new scene must be added to SMALL (exported and checked) or REFUSED."""
    names = set(registry())
    assert names == {_scene(k)[0] for k in SMALL} | set(REFUSED), sorted(names)


@pytest.fixture(scope="module")
def exports(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("exports")
    out = {}
    for key in SMALL:
        name, sets = _scene(key)
        if name.startswith("planet") or name in ("earth-impact", "layered-planet"):
            sets = {**sets, "cache_dir": str(tmp / "cache")}
        out[key] = export_swift(name, sets, out=tmp / key)
    return out


@pytest.mark.parametrize("key", sorted(SMALL))
def test_swift_domain_condition_holds(exports, key):
    info = exports[key]
    ok, why = swift_domain_ok(info["ics"], info["params_file"])
    assert ok, why
    # the ICs hold the positions in the box already: SWIFT is asked for no shift
    par = parse_yml(info["params_file"].read_text())
    assert "shift" not in par["InitialConditions"]


@pytest.mark.parametrize("key", sorted(SMALL))
def test_periodic_scenes_stay_periodic(exports, key):
    info = exports[key]
    name, sets = _scene(key)
    sc = get_scenario(name)
    params = sc.resolve({**sets, **({"cache_dir": info["parameters"].get("cache_dir")}
                                     if "cache_dir" in info["parameters"] else {})})
    sim = sc.build(params)
    par = parse_yml(info["params_file"].read_text())
    with h5py.File(info["ics"], "r") as f:
        box = np.asarray(f["Header"].attrs["BoxSize"], dtype=np.float64)
        x = f["PartType0/Coordinates"][()]
    dim = sim.particles.dim
    if sim.box is not None and all(sim.box.periodic):
        assert par["InitialConditions"]["periodic"] == "1"
        assert info["periodic"] is True
        # the box is the scene's box, not a larger one around it
        np.testing.assert_allclose(box[:dim], sim.box.length, rtol=0, atol=0)
        # and the particles are the scene's, moved by -lo
        ids = f_ids = None
        with h5py.File(info["ics"], "r") as f:
            f_ids = f["PartType0/ParticleIDs"][()].astype(np.int64)
        ids = np.argsort(f_ids)
        np.testing.assert_allclose(x[ids][:, :dim] + np.array(sim.box.lo),
                                   sim.box.wrap(sim.particles.x), rtol=0, atol=1e-12)
    else:
        assert par["InitialConditions"]["periodic"] == "0"
        # room around the particles: at least a kernel support to each wall
        lo, hi = x[:, :dim].min(axis=0), x[:, :dim].max(axis=0)
        support = 2.0 * sim.particles.h.max()
        assert (lo > support).all() and (box[:dim] - hi > support).all()


@pytest.mark.parametrize("key", sorted(SMALL))
def test_the_fastest_particle_stays_in_swifts_box(exports, key):
    """SWIFT removes particles that leave a non-periodic box: there must be room for
    every particle to fly at 1.5 x its initial speed to t_end (a collision's debris)."""
    info = exports[key]
    if info["periodic"]:
        return
    with h5py.File(info["ics"], "r") as f:
        box = np.asarray(f["Header"].attrs["BoxSize"], dtype=np.float64)
        x = f["PartType0/Coordinates"][()]
        v = f["PartType0/Velocities"][()]
    dim = info["dim"]
    reach = 1.5 * np.linalg.norm(v, axis=1).max() * info["t_end"]
    room = np.minimum(x[:, :dim].min(axis=0), box[:dim] - x[:, :dim].max(axis=0))
    print(key, "room", room, "reach", reach)
    assert (room >= reach * (1 - 1e-12)).all()


def test_box_margin_is_the_users_choice(tmp_path):
    info = export_swift("evrard", {"n": 300}, out=tmp_path / "a", box_margin=2.0)
    with h5py.File(info["ics"], "r") as f:
        box = float(f["Header"].attrs["BoxSize"][0])
        x = f["PartType0/Coordinates"][()]
    extent = float(np.ptp(x, axis=0).max())
    h_max = 0.0
    with h5py.File(info["ics"], "r") as f:
        h_max = float(f["PartType0/SmoothingLength"][()].max()
                      * f["ICs_parameters"].attrs["sphkit_kernel_gamma"][0])
    assert box == pytest.approx(extent * 5.0 + 2 * h_max, rel=1e-9)
    with pytest.raises(ParameterError, match=r"box_margin = -1.0; expected a number >= 0"):
        export_swift("evrard", {"n": 300}, out=tmp_path / "b", box_margin=-1.0)
    with pytest.raises(ParameterError, match=r"sedov is periodic"):
        export_swift("sedov", {"n": 32}, out=tmp_path / "c", box_margin=1.0)


def test_a_switch_scene_says_its_viscosity_differs_from_swifts(tmp_path, capsys):
    """gresho runs the recommended switch: the export names it and says what a
    like-for-like export is; with constant alpha there is nothing to say."""
    import json

    assert main(["export", "gresho", "--set", "n=16", "--out", str(tmp_path / "a")]) == 0
    out = capsys.readouterr().out
    assert "note: sphkit runs the cullen-dehnen viscosity" in out
    assert "--set scheme=monaghan" in out
    meta = json.loads((tmp_path / "a" / "export.json").read_text())
    assert meta["viscosity"]["class"] == "CullenDehnenViscosity"
    assert meta["viscosity"]["scheme"] == "cullen-dehnen"
    info = export_swift("gresho", {"n": 16, "scheme": "monaghan"}, out=tmp_path / "b")
    assert info["viscosity"] == {"class": "MonaghanViscosity", "scheme": "monaghan"}


def test_sod_reservoirs_are_swift_boundary_particles(exports):
    info = exports["sod"]
    sc = get_scenario("sod")
    sim = sc.build(sc.resolve({}))
    fixed = sim.particles.fixed
    assert 0 < fixed.sum() < fixed.size
    with h5py.File(info["ics"], "r") as f:
        ids = f["PartType0/ParticleIDs"][()].astype(np.int64)
        v = f["PartType0/Velocities"][()]
    text = info["params_file"].read_text()
    par = parse_yml(text)
    max_id = int(par["BoundaryParticles"]["boundary_particle_max_id"])
    # SWIFT freezes ID <= max_id: exactly sphkit's frozen particles (the ICs in sphkit's order)
    assert max_id == int(fixed.sum()) == info["boundary_max_id"]
    np.testing.assert_array_equal(ids <= max_id, fixed)
    assert len(np.unique(ids)) == ids.size and ids.min() >= 1
    # at rest, so SWIFT holds them in place
    assert np.all(v[fixed] == 0) and par["BoundaryParticles"]["enable_fixed_position"] == "1"
    conf = re.search(r"^#\s+\./configure (.*)$", text, re.M).group(1).split()
    assert {"--with-forcing=boundary-particles", "--with-hydro-dimension=1",
            "--with-adiabatic-index=7/5"} <= set(conf)


@pytest.mark.parametrize("key, gamma", [("evrard", "5/3"), ("planet-collision", "2")])
def test_self_gravity_scenes_name_their_gravity(exports, key, gamma):
    info = exports[key]
    text = info["params_file"].read_text()
    par = parse_yml(text)
    grav = par["Gravity"]
    assert float(grav["max_physical_baryon_softening"]) > 0
    assert 0 < float(grav["theta_cr"]) < 1
    assert float(par["PhysicalConstants"]["G"]) == pytest.approx(info["G"])
    conf = re.search(r"^#\s+\./configure (.*)$", text, re.M).group(1).split()
    assert f"--with-adiabatic-index={gamma}" in conf
    assert re.search(r"^#\s+\./swift --hydro --self-gravity ", text, re.M)


def test_refused_scenes_say_why(tmp_path):
    for name, why in REFUSED.items():
        with pytest.raises(ParameterError, match=why):
            export_swift(name, {}, out=tmp_path / name)


def test_partly_periodic_box_is_refused(tmp_path, monkeypatch):
    from sphkit.export import _placement
    from sphkit.pairs import Box

    sc = get_scenario("sedov")
    sim = sc.build(sc.resolve({"n": 32}))
    sim.box = Box(lo=[-0.5, -0.5], hi=[0.5, 0.5], periodic=[True, False])
    with pytest.raises(ParameterError, match=r"periodic along \[True, False\] only"):
        _placement(sim, "sedov", 1.0)


# ----------------------------------------------------------------------------------------
# round trip: a sphkit run's states as SWIFT snapshots -> import-swift -> the same report
#: SWIFT's snapshot dataset names -> the ICs' (whose unit attributes they share)
IC_NAME = {"SmoothingLengths": "SmoothingLength", "InternalEnergies": "InternalEnergy",
           "Densities": "Density"}


def _fake_snapshots(info, frames, times, directory, seed):
    """SWIFT snapshots of the given states, as SWIFT lays them out: positions in
    its box, its h convention and dataset names, the particles in another order."""
    with h5py.File(info["ics"], "r") as f:
        shift = np.asarray(f["Header"].attrs["sphkit_shift"], dtype=np.float64)
        factor = float(f["ICs_parameters"].attrs["sphkit_h_factor"][0])
        ids = f["PartType0/ParticleIDs"][()]
    paths = []
    rng = np.random.default_rng(seed)
    print(f"snapshot permutation seed {seed}")
    for k, (t, fr) in enumerate(zip(times, frames)):
        n, dim = fr["x"].shape
        pad = np.zeros((n, 3 - dim))
        perm = rng.permutation(n)
        data = {"Coordinates": np.hstack([fr["x"], pad]) + shift,
                "Velocities": np.hstack([fr["v"], pad]), "Masses": fr["m"],
                "SmoothingLengths": fr["h"] * factor, "InternalEnergies": fr["u"],
                "Densities": fr["rho"], "ParticleIDs": ids}
        path = directory / f"snapshot_{k:04d}.hdf5"
        shutil.copy(info["ics"], path)
        with h5py.File(path, "r+") as f:
            f["Header"].attrs["Time"] = np.array([t])
            g = f["PartType0"]
            attrs = {name: dict(g[name].attrs) for name in g}
            for name in list(g):
                del g[name]
            for name, a in data.items():
                g.create_dataset(name, data=np.asarray(a)[perm])
                g[name].attrs.update(attrs[IC_NAME.get(name, name)])
        paths.append(path)
    return paths


@pytest.mark.parametrize("name, sets", [("sedov", {"n": 32}), ("sod", {}),
                                        ("evrard", {"n": 300, "t_end": 0.4, "n_outputs": 4})])
def test_round_trip_gives_the_runs_report(tmp_path, capsys, name, sets):
    argv = ["run", name, "--out", str(tmp_path / "run"), "--no-figures", "--no-progress"]
    for k, v in sets.items():
        argv += ["--set", f"{k}={v}"]
    assert main(argv) == 0
    capsys.readouterr()
    import json
    run = RunReport.from_dict(json.loads((tmp_path / "run" / "report.json").read_text()))
    info = export_swift(name, sets, out=tmp_path / "export")
    rec = Recorder.from_snapshots(tmp_path / "run" / "snapshot.pvd", info["dim"])
    snaps = _fake_snapshots(info, rec.frames, rec.times, tmp_path, seed=11)
    out, files, rep = import_swift_report(info["dir"], snaps[::-1], out=tmp_path / "back",
                                          figures=False)
    assert rep.n_fixed == run.n_fixed and rep.n_particles == run.n_particles
    assert [e["t"] for e in rep.errors] == [e["t"] for e in run.errors]
    for mine, theirs in zip(rep.errors, run.errors):
        for k in ("rho", "p", "v"):
            if theirs.get(k) is None or theirs[k] != theirs[k]:
                # undefined at t = 0 (a point blast): null in JSON, NaN once read
                assert not mine[k] == mine[k]
            else:
                assert mine[k] == pytest.approx(theirs[k], rel=1e-9), k
    for k in ("energy_drift", "momentum_drift", "angular_momentum_drift"):
        a, b = getattr(rep, k), getattr(run, k)
        assert (a != a and b != b) or a == pytest.approx(b, rel=1e-6, abs=1e-15), k
    assert [(c["name"], c["passed"]) for c in rep.checks] == \
        [(c["name"], c["passed"]) for c in run.checks]
    for mine, theirs in zip(rep.checks, run.checks):
        if theirs["value"] is not None and mine["name"] != "fixed-step":
            assert mine["value"] == pytest.approx(theirs["value"], rel=1e-6), mine["name"]
    assert (out / "report.json").is_file()


def test_cli_import_prints_the_report(tmp_path, capsys):
    info = export_swift("sedov", {"n": 32}, out=tmp_path / "export")
    sc = get_scenario("sedov")
    sim = sc.build(sc.resolve({"n": 32}))
    sim.refresh()
    p = sim.particles
    frame = {"x": p.x, "v": p.v, "m": p.m, "h": p.h, "u": p.u, "rho": p.rho}
    # the blast's state twice (a run ends after its start): no drift, one error row
    snaps = _fake_snapshots(info, [frame, frame], [0.0, 0.01], tmp_path, seed=3)
    (tmp_path / "timesteps.txt").write_text(TIMESTEPS)
    capsys.readouterr()
    assert main(["import-swift", str(info["dir"]), *map(str, snaps), "--no-figures"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("run report: sedov  (1024 particles, 2D)")
    assert "1.417 s wall" in out and " 3 steps" in out
    assert re.search(r"pass  energy +energy drift 0\.00e\+00", out)


TIMESTEPS = """\
# Host: test
#   Step           Time Scale-factor     Redshift      Time-step Time-bins      Updates    g-Updates    s-Updates Sink-Updates    b-Updates  Wall-clock time [ms]  Props    Dead time [ms]
       0   0.000000e+00    1.0000000    0.0000000   0.000000e+00    1   56        32768            0            0            0            0              1348.120     25           253.912
       1   6.764200e-05    1.0000000    0.0000000   6.764200e-05   47   47            8            0            0            0            0                58.629      1            14.508
       2   1.352840e-04    1.0000000    0.0000000   6.764200e-05   47   48          136            0            0            0            0                 5.924      0            15.196
       3   2.029260e-04    1.0000000    0.0000000   1.352840e-04   47   47            8            0            0            0            0                 4.070      0            11.665
"""


def test_read_swift_timesteps(tmp_path):
    path = tmp_path / "timesteps.txt"
    path.write_text(TIMESTEPS)
    t = read_swift_timesteps(path)
    assert t["steps"] == 3 and t["updates"] == 152
    assert t["wall_time"] == pytest.approx((1348.120 + 58.629 + 5.924 + 4.070) / 1e3)
    assert t["dt_min"] == 6.7642e-05 and t["dt_max"] == 1.35284e-04
    path.write_text(TIMESTEPS.replace("   47   47            8", "   47            8", 1))
    from sphkit.errors import OutputError
    with pytest.raises(OutputError, match=r"line 4 is not a SWIFT step row \(14 columns\)"):
        read_swift_timesteps(path)


def test_swift_potential_gives_the_energy(tmp_path):
    """With --self-gravity SWIFT writes Potentials: the energy is the one SWIFT
    conserves (its softening), not sphkit's potential of SWIFT's positions."""
    info = export_swift("evrard", {"n": 300}, out=tmp_path / "export")
    sc = get_scenario("evrard")
    sim = sc.build(sc.resolve({"n": 300}))
    sim.refresh()
    p = sim.particles
    phi = np.array(sim.last.phi)
    frame = {"x": p.x, "v": p.v, "m": p.m, "h": p.h, "u": p.u, "rho": p.rho}
    snaps = _fake_snapshots(info, [frame, frame], [0.0, 0.1], tmp_path, seed=5)
    for path, scale in zip(snaps, (1.0, 0.9)):
        with h5py.File(path, "r+") as f:
            ids = f["PartType0/ParticleIDs"][()].astype(np.int64)
            f["PartType0"].create_dataset("Potentials", data=scale * phi[ids - 1])
    _, _, rep = import_swift_report(info["dir"], snaps, out=tmp_path / "back", figures=False)
    e_pot = 0.5 * float(np.sum(p.m * phi))
    c0 = rep.conserved[0]
    assert c0["E_pot"] == pytest.approx(e_pot, rel=1e-12)
    assert rep.conserved[1]["E_pot"] == pytest.approx(0.9 * e_pot, rel=1e-12)
    scale = max(abs(c0["E_tot"]), c0["E_kin"] + c0["E_th"] + abs(c0["E_pot"]))
    assert rep.energy_drift == pytest.approx(0.1 * abs(e_pot) / scale, rel=1e-9)


def test_import_does_not_warn_about_sphkits_own_step(tmp_path, caplog, capsys):
    """shock-tube runs RK4 at a fixed dt, which sphkit's FixedStep check warns about
    at a run's start; SWIFT chose its own steps, so the import must not say so."""
    import logging

    info = export_swift("shock-tube", {}, out=tmp_path / "export")
    sc = get_scenario("shock-tube")
    sim = sc.build(sc.resolve({}))
    sim.refresh()
    p = sim.particles
    # a hotter gas than the scene's (sound speed x 20): the policy's step is
    # 20 x shorter, and the scene's fixed dt well above 3 x it
    frame = {"x": p.x, "v": p.v, "m": p.m, "h": p.h, "u": 400.0 * p.u, "rho": p.rho}
    snaps = _fake_snapshots(info, [frame, frame], [0.0, 0.05], tmp_path, seed=9)
    capsys.readouterr()
    logging.getLogger("sphkit").addHandler(caplog.handler)
    with caplog.at_level(logging.WARNING, logger="sphkit"):
        try:
            _, _, rep = import_swift_report(info["dir"], snaps, out=tmp_path / "back",
                                            figures=False)
        finally:
            logging.getLogger("sphkit").removeHandler(caplog.handler)
    assert not [r for r in caplog.records if "fixed step" in r.getMessage()]
    assert "fixed step" not in capsys.readouterr().err
    assert rep.n_fixed == int(p.fixed.sum()) > 0
    assert {c["name"]: c["passed"] for c in rep.checks}["fixed-step"] is True


@pytest.mark.parametrize("key", ["earth-impact", "layered-planet"])
def test_internal_units_split_keeps_swift_in_range(exports, key):
    """earth-impact is SI, whose gravity multipoles (M r^2 ~ 1e24 kg x (1e7 m)^2) overflow
    SWIFT's float32: SWIFT runs in Earth's mass and radius while the ICs stay SI
    (SWIFT converts them on reading) and the snapshots come back SI. The parameter
    file's numbers are then internal: G and the softening converted, times unchanged."""
    info = exports[key]
    par = parse_yml(info["params_file"].read_text())
    iu, snap = par["InternalUnitSystem"], par["Snapshots"]
    L_i, M_i = float(iu["UnitLength_in_cgs"]), float(iu["UnitMass_in_cgs"])
    assert (L_i, M_i) == (6.371e8, 5.9724e27)
    assert float(iu["UnitVelocity_in_cgs"]) == L_i          # time unit 1 s, as the scene's
    assert (float(snap["UnitLength_in_cgs"]), float(snap["UnitMass_in_cgs"]),
            float(snap["UnitVelocity_in_cgs"])) == (100.0, 1000.0, 100.0)
    with h5py.File(info["ics"], "r") as f:
        ic_units = {k: float(np.ravel(v)[0]) for k, v in f["Units"].attrs.items()}
    assert ic_units["Unit length in cgs (U_L)"] == 100.0   # the ICs stay SI
    # G: sphkit's SI value in Earth units, and SWIFT's own from its cgs G to 1e-4
    G_int = float(par["PhysicalConstants"]["G"])
    np.testing.assert_allclose(G_int, info["G"] * (100.0 / L_i) ** 3 / (1000.0 / M_i),
                               rtol=1e-12)
    np.testing.assert_allclose(G_int, 6.6743e-8 * M_i / L_i ** 3, rtol=1e-4)
    # the softening: a fraction of Earth's radius, not metres
    soft = float(par["Gravity"]["max_physical_baryon_softening"])
    assert 1e-3 < soft < 0.5, soft
    assert float(par["TimeIntegration"]["time_end"]) == pytest.approx(info["t_end"], rel=1e-12)
    # a scene in its own units gets no snapshot units
    sed = parse_yml(exports["sedov"]["params_file"].read_text())
    assert "UnitMass_in_cgs" not in sed["Snapshots"]
