"""Hand a scene to SWIFT, and bring SWIFT's snapshots back.

``sphkit export NAME [--set ...] --out DIR`` builds the scene (for a planet
collision: the relaxed, spinning planets on their orbit) and writes, in
``DIR``:

* ``ics.hdf5`` -- SWIFT's HDF5 initial conditions (:func:`sphkit.io.swift.write_swift_ics`),
  in the scene's own units;
* ``swift.yml`` -- a matching SWIFT parameter file, headed by the
  ``./configure`` options and the command line the run needs
  (:func:`sphkit.io.swift.write_swift_parameters`);
* ``export.json`` -- the scenario, its resolved parameters, the units and
  the shift applied to fit the box, so that the snapshots can be read back.

``sphkit import-swift DIR SNAPSHOT.hdf5 ... --out OUT`` reads SWIFT's
snapshots (:func:`sphkit.io.swift.read_swift_snapshot`, swiftsimio), prints
and writes (``report.json``) the scene's run report on them, writes them as
VTU files with a PVD for ParaView, and runs the scene's analysis and figures
(a collision's remnant, ejecta and spin in ``analysis.json``).

What SWIFT needs, from its source (``docs/swift.md`` has the runs): every
particle inside ``[0, BoxSize)`` on every axis after the
``InitialConditions:shift`` (``src/space.c``; the ICs hold the positions
already in the box, so no shift is asked for); a periodic scene keeps its box
(``periodic: 1``, ``BoxSize`` = the box), any other sits in a larger
non-periodic box (:func:`_placement`); frozen particles are SWIFT boundary
particles, the lowest IDs (:func:`_boundary_ids`,
``--with-forcing=boundary-particles``). ``sphkit import-swift`` prints the
scene's own report on the snapshots (:func:`swift_report`). Tested without
SWIFT by ``tests/io/test_swift_export.py`` (SWIFT's domain condition for every
scene, a round trip that gives a sphkit run's report) and
``tests/test_export.py``; ``pip install 'sphkit[swift]'`` brings h5py and
swiftsimio.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .errors import ParameterError

__all__ = ["export_swift", "import_swift", "import_swift_report", "swift_report"]


def _eos(sim):
    """``(eos, gamma, materials)`` for SWIFT: the ideal gas, or a
    :class:`~sphkit.planetary.Materials` of SWIFT's own materials (its
    planetary EoS, with the material ids the particles carry)."""
    from .eos import IdealGas

    if isinstance(sim.eos, IdealGas):
        return "ideal", float(sim.eos.gamma), None
    if type(sim.eos).__module__.startswith("sphkit.planetary"):
        from .planetary.swift import swift_materials

        gamma, mats = swift_materials(sim.eos, sim.particles.fields.get("material"))
        return "planetary", gamma, mats
    raise ParameterError(f"{type(sim.eos).__name__}: SWIFT export knows the ideal gas and "
                         "sphkit.planetary.Materials of SWIFT's materials only")


def _scheme(sim, params) -> dict:
    """The scene's kernel, eta, Courant number and opening angle in SWIFT's conventions
    (:func:`sphkit.io.swift.swift_h_factor`: the same support radius and step)."""
    from .io.swift import swift_h_factor
    from .timestep import CFL

    kname = type(sim.kernel).name
    out = {"kernel": kname}
    eta = getattr(sim.smoothing, "eta", None)
    if eta is not None:
        out["eta"] = float(eta) * swift_h_factor(kname, sim.particles.dim)
    courant = [c.C for c in sim.timestep.constraints if isinstance(c, CFL)]
    if courant:
        out["cfl"] = float(courant[0]) / (2.0 * sim.kernel.support)
    theta = getattr(sim.gravity, "theta", None) or params.get("theta")
    if theta:
        out["theta"] = float(theta)
    return out


def _viscosity_note(sim, params) -> dict:
    """The scene's viscosity and, where it is not a constant-alpha one, what that
    means for a side-by-side run: the parameter file asks for SWIFT's constant-alpha
    schemes (Minimal SPH, planetary), not for the switch."""
    from .viscosity import MonaghanViscosity

    visc = sim.viscosity
    out = {"class": type(visc).__name__, "scheme": params.get("scheme")}
    if visc is not None and not isinstance(visc, MonaghanViscosity):
        name = params.get("scheme") or type(visc).__name__
        out["note"] = (f"sphkit runs the {name} viscosity; the parameter file is for "
                       "SWIFT's constant-alpha scheme, so the two runs differ in their "
                       "viscosity (--set scheme=monaghan exports a like-for-like scene; "
                       "SWIFT's own switch is --with-hydro=sphenix)")
    return out


#: room around a non-periodic scene, as a fraction of its extent on each side,
#: at least; and the safety factor on the distance its fastest particle travels
BOX_MARGIN, SPEED_FACTOR = 0.5, 1.5


def _placement(sim, name, t_end, box_margin=None) -> dict:
    """Where the particles go in SWIFT's box: ``write_swift_ics`` keywords.

    A periodic scene keeps its own box (``BoxSize`` = the box, the positions
    moved by ``-lo`` into ``[0, L)``, ``InitialConditions:periodic: 1``).
    Any other scene sits in the middle of a non-periodic box with room on
    each side: ``box_margin`` times its extent if given, else the larger of
    :data:`BOX_MARGIN` times its extent and :data:`SPEED_FACTOR` times the
    distance its fastest particle covers by ``t_end`` at its initial speed
    (SWIFT removes a particle that leaves a non-periodic box: a collision's
    debris flies far). The ICs hold the positions already in the box, so the
    parameter file asks SWIFT for no shift.
    """
    box = getattr(sim, "box", None)
    p = sim.particles
    if box is None or not any(box.periodic):
        extent = float(np.ptp(p.x, axis=0).max()) or 1.0
        if box_margin is not None:
            margin = float(box_margin)
            if not (np.isfinite(margin) and margin >= 0):
                raise ParameterError(f"box_margin = {box_margin!r}; expected a number >= 0 "
                                     "(the room on each side, in units of the scene's extent)")
        else:
            vmax = float(np.linalg.norm(p.v, axis=1).max()) if p.n else 0.0
            margin = max(BOX_MARGIN, SPEED_FACTOR * vmax * float(t_end) / extent)
        return {"periodic": False, "box_margin": margin}
    if box_margin is not None:
        raise ParameterError(f"box_margin = {box_margin!r}: {name} is periodic; its box is "
                             "the scene's own")
    if not all(box.periodic):
        raise ParameterError(f"{name}: a box periodic along {list(box.periodic)} only; SWIFT "
                             "boxes are periodic along every axis or none")
    if len(box.lo) != p.dim:
        raise ParameterError(f"{name}: a {len(box.lo)}D box for {p.dim}D particles")
    return {"periodic": True, "box_size": box.length.tolist(), "origin": list(box.lo)}


def _boundary_ids(fixed: np.ndarray) -> tuple[np.ndarray, int | None]:
    """Particle IDs with the frozen (boundary) particles first.

    SWIFT's ``--with-forcing=boundary-particles`` treats every particle with
    ``ID <= BoundaryParticles:boundary_particle_max_id`` (an ``int``) as a
    boundary particle (``src/forcing/boundary_particles/forcing.h``): its hydro
    and gravity accelerations are reset to 0 after every force pass. So the
    boundary particles get the IDs ``1 .. n_fixed`` (in sphkit's order), the
    others ``n_fixed + 1 .. N``; without boundary particles the IDs are ``1 .. N``.
    """
    n = fixed.size
    nf = int(fixed.sum())
    if not nf:
        return np.arange(1, n + 1, dtype=np.uint64), None
    if nf >= 2**31 - 1:
        raise ParameterError(f"{nf} boundary particles; SWIFT's boundary_particle_max_id "
                             "is a 32-bit int")
    ids = np.empty(n, dtype=np.uint64)
    ids[fixed] = np.arange(1, nf + 1, dtype=np.uint64)
    ids[~fixed] = np.arange(nf + 1, n + 1, dtype=np.uint64)
    return ids, nf


def export_swift(name, overrides=None, out=None, box_margin=None) -> dict:
    """Write ``ics.hdf5``, ``swift.yml`` and ``export.json`` for scenario ``name``.

    ``box_margin``: the room around a non-periodic scene on each side, in
    units of its extent (default: see :func:`_placement`)."""
    from .io.atomic import write_json
    from .io.outdir import OutputDir
    from .io.swift import write_swift_ics, write_swift_parameters
    from .scenarios import get_scenario

    scenario = get_scenario(name)
    params = scenario.resolve(overrides or {})
    units = scenario.swift_units(params)
    sim = scenario.build(params)
    eos, gamma, materials = _eos(sim)
    p = sim.particles
    place = _placement(sim, name, scenario.t_end(params), box_margin)
    sim.refresh()                      # the density and h the run starts from
    dim = p.dim
    fixed = np.asarray(p.fixed, dtype=bool).copy()
    ids, boundary_max_id = _boundary_ids(fixed)
    boundary_fixed = None
    if boundary_max_id is not None:
        # at rest: SWIFT holds them in place; moving: they keep their velocity
        boundary_fixed = not np.any(p.v[fixed] != 0)
    x = sim.box.wrap(p.x) if place["periodic"] else p.x
    pad = np.zeros((p.n, 3 - dim))
    x3, v3 = np.hstack([x, pad]), np.hstack([p.v, pad])
    out_dir = Path(out) if out else Path("sphkit-output") / f"{name}-swift"
    gravity = sim.gravity is not None
    G = getattr(sim.gravity, "G", None) if gravity else None
    scheme = _scheme(sim, params)
    kernel = scheme["kernel"]
    with OutputDir(out_dir) as od:
        ics = out_dir / "ics.hdf5"
        write_swift_ics(ics, x3, v3, p.m, p.h, p.u, rho=p.rho, units=units, dim=dim,
                        ids=ids, kernel=kernel,
                        fields={p.specs[k]: a for k, a in p.fields.items()}, **place)
        from .io.swift import read_swift_snapshot
        back = read_swift_snapshot(ics, reader="h5py")
        box = back["box_size"]
        internal, conv = _internal_units(scenario, params, units)
        softening = float(np.median(p.h)) * 2.0 / 2.8 if gravity else None
        yml = write_swift_parameters(
            out_dir / "swift.yml", ics_file=ics.name, units=internal,
            t_end=scenario.t_end(params), n_outputs=int(params.get("n_outputs", 1)),
            box_size=np.asarray(box) * conv["length"], eos=eos, gamma=gamma,
            G=None if G is None else G * conv["G"], gravity=gravity, materials=materials,
            periodic=place["periodic"],
            softening=None if softening is None else softening * conv["length"],
            dim=dim, shift=None, run_name=f"sphkit {name}",
            boundary_max_id=boundary_max_id, boundary_fixed=boundary_fixed,
            extra=conv["extra"], **scheme)
        meta = {"scenario": name, "parameters": params, "units": units,
                "swift_internal_units": internal, "n": p.n,
                "dim": dim, "box_size": np.asarray(box).tolist(),
                "periodic": place["periodic"], "box_margin": place.get("box_margin"),
                "shift": None if back.get("shift") is None else
                np.asarray(back["shift"]).tolist(),
                "boundary_max_id": boundary_max_id, "n_boundary": int(fixed.sum()),
                "t_end": scenario.t_end(params), "eos": eos, "gamma": gamma,
                "gravity": gravity, "G": G, "kernel": kernel,
                "viscosity": _viscosity_note(sim, params),
                "files": ["ics.hdf5", "swift.yml"],
                "fields": [f.to_dict() for f in p.specs.values()]}
        write_json(out_dir / "export.json", meta)
        od.record(ics, yml, out_dir / "export.json")
    return {**meta, "dir": out_dir, "ics": ics, "params_file": yml}


def _internal_units(scenario, params, units) -> tuple[dict, dict]:
    """SWIFT's internal units for the scene and the factors from the scene's units.

    Returns the internal units and ``{"length": L_scene / L_int, "G": G_int / G_scene,
    "extra": ...}``, where ``extra`` asks SWIFT for snapshots in the scene's units when
    the two differ (the time unit must be the same: times, steps and output times are
    then written unchanged)."""
    internal = dict(scenario.swift_internal_units(params))
    same = {"length": 1.0, "G": 1.0, "extra": None}
    if all(float(internal.get(k, 0)) == float(units.get(k, 0))
           for k in ("length", "mass", "time")):
        return internal, same
    for k in ("length", "mass", "time"):
        if not float(internal.get(k, 0)) > 0:
            raise ParameterError(f"{scenario.name}: swift_internal_units {k} = "
                                 f"{internal.get(k)!r}; expected a size in cgs > 0")
    if float(internal["time"]) != float(units["time"]):
        raise ParameterError(f"{scenario.name}: swift_internal_units time = "
                             f"{internal['time']!r} s, the scene's is {units['time']!r} s; "
                             "expected the same time unit")
    L = float(units["length"]) / float(internal["length"])
    M = float(units["mass"]) / float(internal["mass"])
    out = {"UnitMass_in_cgs": float(units["mass"]),
           "UnitLength_in_cgs": float(units["length"]),
           "UnitVelocity_in_cgs": float(units["length"]) / float(units["time"]),
           "UnitCurrent_in_cgs": float(units.get("current", 1.0)),
           "UnitTemp_in_cgs": float(units.get("temperature", 1.0))}
    # G [L^3 M^-1 T^-2]: its number in internal units is G_scene L^3 / M
    return internal, {"length": L, "G": L ** 3 / M, "extra": {"Snapshots": out}}


def _check_snapshot(s) -> None:
    """A snapshot sphkit can judge: a time, and finite gas fields (named otherwise)."""
    from .errors import format_indices

    if s.get("time") is None or not np.isfinite(s["time"]):
        raise ParameterError(f"{s['path']}: no finite Header/Time ({s.get('time')!r}); "
                             "each snapshot needs its time")
    names = {"x": "Coordinates", "v": "Velocities", "m": "Masses", "h": "SmoothingLengths",
             "u": "InternalEnergies", "rho": "Densities", "phi": "Potentials"}
    for key, dataset in names.items():
        a = s.get(key)
        if a is None:
            continue
        bad = ~np.isfinite(np.asarray(a, dtype=float))
        if bad.ndim == 2:
            bad = bad.any(axis=1)
        if bad.any():
            idx = np.flatnonzero(bad)
            raise ParameterError(f"{s['path']}: PartType0/{dataset} is not finite at "
                                 f"particle(s) {format_indices(idx)} (in the file's order); "
                                 "expected finite values")


def _sphkit_order(export_dir, snaps) -> list[np.ndarray]:
    """For each snapshot, the row of every particle in sphkit's order.

    The ICs hold the particles in sphkit's order with their IDs; SWIFT
    reorders them, and removes any that leave a non-periodic box (named here)."""
    from .io.swift import read_swift_snapshot

    ic_ids = read_swift_snapshot(Path(export_dir) / "ics.hdf5", reader="h5py")["ids"]
    rows = []
    for s in snaps:
        order = np.argsort(s["ids"], kind="stable")
        ids = s["ids"][order]
        k = np.minimum(np.searchsorted(ids, ic_ids), ids.size - 1)
        missing = ids[k] != ic_ids
        if missing.any() or s["n"] != ic_ids.size:
            raise ParameterError(
                f"{s['path']}: snapshot at t = {s['time']:g} has {s['n']} particles; the "
                f"export had {ic_ids.size}"
                + (f" (IDs {ic_ids[missing][:8].tolist()}"
                   f"{' ...' if missing.sum() > 8 else ''} missing: SWIFT removes particles "
                   "that leave a non-periodic box; export with a larger --box-margin)"
                   if missing.any() else ""))
        rows.append(order[k])
    return rows


def _put_state(sim, snap, row, w0) -> None:
    """A snapshot's state into ``sim`` as at a sphkit output time: the positions,
    velocities and energies SWIFT evolved; sphkit's right-hand side evaluated there
    (the neighbour data the checks read); then SWIFT's own density and smoothing
    lengths, the pressure and sound speed from them, and SWIFT's potential where
    the snapshot has one (``Potentials``, with ``--self-gravity``)."""
    p, dim = sim.particles, sim.particles.dim
    x, v = snap["x"][row][:, :dim], snap["v"][row][:, :dim]
    u, h = snap["u"][row], snap["h"][row]
    object.__setattr__(p, "h", np.array(h))
    sim.last = None
    sim.set_state(np.array(x), np.array(v), np.array(u), w0)
    sim.t = float(snap["time"])
    sim.reset_engine()
    sim.refresh()
    last = sim.last
    if snap.get("rho") is not None:
        rho = np.array(snap["rho"][row])
        last.rho, last.h = rho, np.array(h)
        # evaluate: the per-particle fields too (a Materials law picks each one's EoS)
        pres, cs = sim.eos.evaluate(rho, np.asarray(p.u, dtype=float), fields=p.fields)
        last.p, last.cs = np.asarray(pres, dtype=float), np.asarray(cs, dtype=float)
        object.__setattr__(p, "rho", rho)
        object.__setattr__(p, "h", np.array(h))
    if snap.get("phi") is not None and sim.gravity is not None:
        # SWIFT's own potential (its softening): the energy it conserves
        last._phi, last._phi_near = np.array(snap["phi"][row]), None


def _start_checks(sim) -> None:
    """The checks' ``start``, without their warnings about sphkit's own stepping
    (a fixed step too large for the policy): SWIFT chose its steps itself."""
    import logging

    log = logging.getLogger("sphkit")
    level = log.level
    log.setLevel(logging.ERROR)
    try:
        for chk in sim.checks:
            chk.start(sim)
    finally:
        log.setLevel(level)


def swift_report(scenario, params, snaps, rows, timing=None):
    """The scene's :class:`~sphkit.report.RunReport` on SWIFT's snapshots.

    Each snapshot is one output time of a sphkit run: the L1 errors against
    the scene's reference, the conserved quantities and their drifts
    (:func:`sphkit.loop.record_output`) and the scene's checks, observed at
    every snapshot and judged at the last, exactly as a sphkit run does them
    at its output times. ``timing`` (:func:`sphkit.io.swift.read_swift_timesteps`)
    gives the wall time and the steps. Returns ``(report, recorder)``.
    """
    from .checks import verdict
    from .loop import record_output
    from .observers import Recorder
    from .report import RunReport

    sim = scenario.build(params)
    p = sim.particles
    w0 = sim.get_state()[3].copy()
    sim.t_end, sim.output_times = float(snaps[-1]["time"]), tuple(s["time"] for s in snaps)
    report = RunReport(scenario=sim.name, n_particles=p.n, n_fixed=int(p.fixed.sum()),
                       dim=p.dim, t_start=float(snaps[0]["time"]),
                       components={"code": "SWIFT"})
    rec = Recorder()
    c0 = None
    for k, (snap, row) in enumerate(zip(snaps, rows)):
        _put_state(sim, snap, row, w0)
        if c0 is None:
            c0 = sim.conserved()
        record_output(sim, report, c0)
        if k == 0:
            _start_checks(sim)
        for chk in sim.checks:
            chk.observe(sim)
        rec.observe(sim)
    report.t_end = sim.t
    report.n_fixed = int(p.fixed.sum())
    if timing:
        report.wall_time = float(timing["wall_time"])
        report.steps = report.rhs_evals = int(timing["steps"])
        report.dt_min, report.dt_max = timing["dt_min"], timing["dt_max"]
        report.counters["particle_updates"] = int(timing["updates"])
    results = [chk.evaluate(sim, report) for chk in sim.checks]
    report.checks = [r.to_dict() for r in results]
    report.status = verdict(results)
    return report, rec


def import_swift(export_dir, snapshots, out=None, figures=True, timesteps=None):
    """SWIFT snapshots as sphkit outputs: VTUs + PVD, the report, analysis and figures.

    :func:`import_swift_report` without the report: returns the output folder
    and the analysis and figure files written (the report is in its
    ``report.json``).
    """
    out_dir, files, _ = import_swift_report(export_dir, snapshots, out, figures, timesteps)
    return out_dir, files


def import_swift_report(export_dir, snapshots, out=None, figures=True, timesteps=None):
    """SWIFT snapshots as sphkit outputs: VTUs + PVD, the report, analysis and figures.

    ``export_dir`` is the folder :func:`export_swift` wrote (its
    ``export.json`` names the scene and its parameters). The scene's report on
    the snapshots (:func:`swift_report`) is written as ``report.json`` in the
    output folder; ``timesteps`` is SWIFT's ``timesteps.txt`` (default: the one
    beside the first snapshot, if any) for the wall time and the steps.
    Returns the output folder, the analysis and figure files written and the
    :class:`~sphkit.report.RunReport`.
    """
    from .fields import Field
    from .io.outdir import OutputDir
    from .io.swift import read_swift_fields, read_swift_snapshot, read_swift_timesteps
    from .io.vtu import SnapshotWriter
    from .particles import Particles
    from .scenarios import get_scenario

    try:
        meta = json.loads((Path(export_dir) / "export.json").read_text())
    except (OSError, ValueError) as exc:
        raise ParameterError(f"{export_dir}: no readable export.json ({exc}); give the folder "
                             "sphkit export wrote") from None
    scenario = get_scenario(meta["scenario"])
    params = scenario.resolve(meta["parameters"])
    snaps = [dict(read_swift_snapshot(s), path=s) for s in snapshots]
    if not snaps:
        raise ParameterError("no snapshots given")
    for s in snaps:
        _check_snapshot(s)
    snaps.sort(key=lambda s: s["time"])
    rows = _sphkit_order(export_dir, snaps)
    if timesteps is None:
        found = sorted(Path(snaps[0]["path"]).parent.glob("timesteps*.txt"))
        timesteps = found[0] if found else None
    timing = read_swift_timesteps(timesteps) if timesteps is not None else None
    dim = int(meta["dim"])
    # the constant per-particle fields: SWIFT keeps those it knows (MaterialIDs),
    # the ICs hold the others; derived and evolved ones SWIFT does not compute
    specs = [f for f in map(Field.from_dict, meta.get("fields", [])) if f.kind == "constant"]
    ic_fields = read_swift_fields(Path(export_dir) / "ics.hdf5", specs) if specs else {}
    out_dir = Path(out) if out else Path(export_dir) / "from-swift"
    report, rec = swift_report(scenario, params, snaps, rows, timing)
    with OutputDir(out_dir) as od:
        writer = SnapshotWriter(out_dir)
        for s, row, frame in zip(snaps, rows, rec.frames):
            fields = {}
            if specs:
                own = read_swift_fields(s["path"], specs)
                src = {**ic_fields, **{k: v[row] for k, v in own.items()}}
                fields = {f: src[f.name] for f in specs if f.name in src}
            parts = Particles(x=s["x"][row][:, :dim], v=s["v"][row][:, :dim], m=s["m"][row],
                              u=s["u"][row], h=frame["h"], rho=frame["rho"], fields=fields,
                              fixed=frame["fixed"])
            od.record(writer.write(parts, float(s["time"])))
        od.record(writer.pvd.path)
        files = list(scenario.analyse(rec, params, out_dir))
        report.results = dict(scenario.study_results(params, out_dir))
        report.write_json(out_dir / "report.json")
        od.record(out_dir / "report.json")
        if figures:
            files += list(scenario.figures(rec, params, out_dir))
        od.record(*files)
    return out_dir, files, report
