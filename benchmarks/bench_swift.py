"""sphkit beside SWIFT: the cost of a step, and the time to solution, in one invocation.

Usage::

    python benchmarks/bench_swift.py --swift /work/swift/minimal-3d/swift \\
        --swift-collision /work/swift/minimal-3d-g2/swift
    SWIFT=/path/to/swift python benchmarks/bench_swift.py --only sphere --n 100000
    python benchmarks/bench_swift.py --only sedov --sedov-n 32      # a quick look
    python benchmarks/bench_swift.py --only sedov --repeat 5        # the medians of 5 runs

SWIFT (https://swift.strw.leidenuniv.nl, built from its public source; see
``docs/swift.md``) is found from ``--swift PATH`` or ``$SWIFT``; without it
the script says so and exits 0 (it is not a CI test). Every row runs both
codes one after the other on the same particles, so they see the same
machine under about the same load (each row prints the 1-minute load).

Rows (``--only`` picks some):

* **sphere**: the cost of one step with every particle active, on the 3D
  throughput benchmark's sphere (``bench_pysph_3d.sphere``: N particles,
  u = 0.05, gamma = 5/3, cubic spline, ~58 neighbours, fixed dt = 1e-4), on 1
  thread and on every core. SWIFT: ``dt_min = dt_max = dt`` (every particle
  in one time bin, active every step), its Minimal SPH; the mean of its
  ``timesteps.txt`` wall-clock column over the steps after the first
  ``--skip`` (the start, row 0, excluded). sphkit: ``bench_pysph_3d.run_sphkit``
  (the compiled engine, leapfrog, the mean step after the first). The ICs
  and the parameter file come from :func:`sphkit.io.swift.write_swift_ics`
  and :func:`~sphkit.io.swift.write_swift_parameters`.
* **sedov**: time to solution on ``sphkit export sedov --set dim=3 --set
  n=48`` (110 592 particles to R = 0.3): SWIFT on the exported ICs and
  parameter file as they are (individual time steps), its snapshots read back
  by ``sphkit import-swift`` (:func:`sphkit.export.import_swift_report`) for
  the same report as sphkit's own ``sphkit run`` of the scene: wall time,
  steps, L1(rho) at t_end, energy drift.
* **collision**: the same for ``planet-collision`` (its defaults; SWIFT with
  ``--self-gravity``), which needs a SWIFT configured with
  ``--with-adiabatic-index=2``: ``--swift-collision PATH`` or
  ``$SWIFT_COLLISION`` (the row is skipped without it).
* **impact**: the same for ``earth-impact`` (``--impact-set KEY=VALUE`` for
  its parameters, e.g. ``n``): the layered, settled bodies exported with
  their ``MaterialIDs`` and SWIFT's ``EoS:planetary_use_*`` flags, SWIFT
  configured ``--with-hydro=planetary --with-equation-of-state=planetary``
  (``--swift-planetary PATH`` or ``$SWIFT_PLANETARY``; skipped without it),
  run with ``--self-gravity``; both codes' outcome at the end (remnant,
  disk and its angular momentum, by :mod:`sphkit.analysis.impact` on each
  code's last snapshot) is printed beside the wall times.

The wall times are each code's own: SWIFT's sum of its ``timesteps.txt``
wall-clock column (the start included, reading the ICs and writing
snapshots not), sphkit's ``RunReport.wall_time`` (``Simulation.run``: steps
and output times, set-up excluded). sphkit's ``sphkit run`` writes its
snapshots and checkpoints on a thread of its own while it steps (on 2
cores, competing with the loops), so the sedov and collision rows also run
the scene with no files (the sub-row "sphkit, no files": the same run,
checks and report, no snapshot writer, recorder or checkpoint), which
leaves out what SWIFT's column leaves out. Ratios are SWIFT's over
sphkit's: above 1, sphkit is faster. ``--repeat K`` runs each scene row K
times in a row and adds a line with the medians and the ratios' range.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from bench_pysph_3d import DT, run_sphkit, sphere  # noqa: E402

from sphkit.io.swift import (read_swift_timesteps, write_swift_ics,  # noqa: E402
                             write_swift_parameters)


def load() -> float:
    return os.getloadavg()[0]


def find_swift(path, env) -> Path | None:
    """The SWIFT binary from ``path`` or the environment variable ``env``."""
    cand = path or os.environ.get(env)
    if not cand:
        return None
    p = Path(cand)
    if not (p.is_file() and os.access(p, os.X_OK)):
        raise SystemExit(f"bench_swift: {p} is not an executable SWIFT binary")
    return p


def run_swift(swift: Path, params: Path, threads: int, gravity: bool = False) -> dict:
    """Run SWIFT in the parameter file's folder; its cost from timesteps.txt."""
    cmd = [str(swift), "--hydro"] + (["--self-gravity"] if gravity else []) + \
        [f"--threads={threads}", params.name]
    t0 = time.perf_counter()
    r = subprocess.run(cmd, cwd=params.parent, capture_output=True, text=True)
    total = time.perf_counter() - t0
    (params.parent / "swift.log").write_text(r.stdout + r.stderr)
    if r.returncode != 0:
        raise SystemExit(f"SWIFT failed ({r.returncode}) in {params.parent}:\n"
                         f"{(r.stdout + r.stderr)[-1500:]}")
    found = sorted(params.parent.glob("timesteps*.txt"))
    return {"process_s": total, "timesteps": found[0], **read_swift_timesteps(found[0])}


def _swift_step_walls(timesteps: Path) -> np.ndarray:
    """Wall-clock seconds of each step after the start (row 0)."""
    rows = [line.split() for line in timesteps.read_text().splitlines()
            if line.strip() and not line.lstrip().startswith("#")]
    return np.array([float(r[12]) / 1e3 for r in rows if int(r[0]) > 0])


# ---------------------------------------------------------------------------- sphere
def sphere_swift(swift: Path, x: np.ndarray, steps: int, threads: int, skip: int,
                 work: Path) -> dict:
    n = len(x)
    h = np.full(n, 1.2 * (4.0 / 3.0 * np.pi / n) ** (1.0 / 3.0))
    d = work / f"sphere-{threads}"
    d.mkdir(parents=True, exist_ok=True)
    units = {"length": 1.0, "mass": 1.0, "time": 1.0}
    write_swift_ics(d / "ics.hdf5", x, np.zeros_like(x), np.full(n, 1.0 / n), h,
                    np.full(n, 0.05), units=units, box_size=8.0, origin=[-4.0] * 3)
    span = DT * steps
    params = write_swift_parameters(
        d / "swift.yml", ics_file="ics.hdf5", units=units, t_end=span, n_outputs=1,
        box_size=8.0, eos="ideal", gamma=5.0 / 3.0, gravity=False, eta=1.2 * 2 / 1.825742,
        # dt_max a hair above dt: span / steps in SWIFT's integer time line may round
        # above dt, and then every particle would take dt / 2
        cfl=0.1, dt_min=DT * 1e-3, dt_max=DT * (1 + 1e-6), run_name="sphkit bench_swift sphere",
        extra={"Snapshots": {"delta_time": 4 * span},          # the initial snapshot only
               "SPH": {"h_tolerance": 1e-3, "minimal_temperature": 0.0},
               "Scheduler": {"max_top_level_cells": 16}})
    res = run_swift(swift, params, threads)
    walls = _swift_step_walls(res["timesteps"])
    later = walls[skip:] if walls.size > skip else walls
    if walls.size != steps or res["mean_active"] != n:
        raise SystemExit(f"SWIFT took {walls.size} steps ({res['mean_active']:g} particles "
                         f"active on average), not {steps} steps of dt = {DT} with all {n}")
    return {"N": n, "per_step": float(later.mean()), "steps": int(walls.size),
            "updates_per_step": res["mean_active"]}


def bench_sphere(swift, args, work) -> list[dict]:
    x = sphere(args.n)
    rows = []
    for threads in args.threads:
        lo = load()
        sw = sphere_swift(swift, x, args.steps, threads, args.skip, work)
        sk = run_sphkit(args.n, args.steps, threads)
        rows.append({"row": "sphere", "N": sw["N"], "threads": threads,
                     "swift_s_per_step": sw["per_step"],
                     "sphkit_s_per_step": sk["per_step_excl_first"],
                     "ratio": sw["per_step"] / sk["per_step_excl_first"],
                     "swift_active": sw["updates_per_step"], "load": lo})
        r = rows[-1]
        print(f"| sphere, one step, all active | {r['N']} | {threads} | "
              f"{r['swift_s_per_step']:.4f} s | {r['sphkit_s_per_step']:.4f} s | "
              f"{r['ratio']:.2f} | {lo:.2f} |", flush=True)
    return rows


# ---------------------------------------------------------------------------- scenes
def _final(report) -> dict:
    err = report.final_errors
    return {"wall_s": report.wall_time, "steps": report.steps,
            "l1_rho": err.get("rho"), "energy_drift": report.energy_drift,
            "status": report.status}


#: the outcome keys of a scene's results printed under its row (the impacts')
OUTCOME = ("remnant_M_earth", "disk_M_moon", "disk_L_EM", "disk_iron_fraction",
           "ejecta_M_earth", "spin_period_h")


def bare_run(name, sets) -> dict:
    """sphkit's run of the scene with no files: ``Simulation.run`` to its end
    over its own output times, with its checks and its report, and no
    snapshot writer, recorder or checkpoint -- SWIFT's wall time leaves out
    its own snapshot writing in the same way."""
    from sphkit.scenarios import get_scenario

    sc = get_scenario(name)
    params = sc.resolve(sets)
    sim = sc.build(params)
    return _final(sim.run(sc.t_end(params), sc.output_times(params)))


def bench_scene(swift, name, sets, threads, work, gravity, bare=False, run=0) -> dict:
    from sphkit.engine import set_threads
    from sphkit.export import export_swift, import_swift_report
    from sphkit.runner import run_scenario

    lo = load()
    d = work / (name if not run else f"{name}-{run + 1}")
    info = export_swift(name, sets, out=d / "export")
    res = run_swift(swift, info["params_file"], threads, gravity=gravity)
    snaps = sorted(info["dir"].glob("snapshot_*.hdf5"))
    _, _, rep = import_swift_report(info["dir"], snaps, out=d / "from-swift", figures=False,
                                    timesteps=res["timesteps"])
    sw = _final(rep)
    sw["updates"] = res["updates"]
    set_threads(threads)
    report, _ = run_scenario(name, sets, out=d / "sphkit", progress=False, figures=False,
                             threads=threads)
    sk = _final(report)
    sw["results"], sk["results"] = dict(rep.results or {}), dict(report.results or {})
    row = {"row": name, "sets": sets, "N": info["n"], "threads": threads, "swift": sw,
           "sphkit": sk, "ratio": sw["wall_s"] / sk["wall_s"], "load": lo}
    if bare:
        row["sphkit_no_files"] = nf = bare_run(name, sets)
        row["ratio_no_files"] = sw["wall_s"] / nf["wall_s"]
    fmt = (lambda v: "-" if v is None or v != v else f"{v:.3g}")
    print(f"| {name} {' '.join(f'{k}={v}' for k, v in sets.items())} | {info['n']} | "
          f"{threads} | {sw['wall_s']:.1f} s, {sw['steps']} steps, L1(rho) {fmt(sw['l1_rho'])}, "
          f"energy {fmt(sw['energy_drift'])} | {sk['wall_s']:.1f} s, {sk['steps']} steps, "
          f"L1(rho) {fmt(sk['l1_rho'])}, energy {fmt(sk['energy_drift'])} | "
          f"{row['ratio']:.2f} | {lo:.2f} |", flush=True)
    if bare:
        print(f"|   sphkit, no files | | | | {nf['wall_s']:.1f} s, {nf['steps']} steps, "
              f"L1(rho) {fmt(nf['l1_rho'])}, energy {fmt(nf['energy_drift'])} | "
              f"{row['ratio_no_files']:.2f} | {load():.2f} |", flush=True)
    for k in (k for k in OUTCOME if k in sw["results"] or k in sk["results"]):
        print(f"|   {k} | | | {fmt(sw['results'].get(k))} | {fmt(sk['results'].get(k))} "
              "| | |", flush=True)
    return row


def repeated(k, *args, **kw) -> list[dict]:
    """:func:`bench_scene` ``k`` times in a row (each run SWIFT, then sphkit,
    then sphkit without files), and with ``k > 1`` a line of the medians: on
    a machine whose wall times vary by 20 % from run to run, one pair of
    runs does not say which code is faster by less than that."""
    rows = [bench_scene(*args, run=r, **kw) for r in range(k)]
    if k > 1:
        med = _medians(rows)
        rows[-1]["medians"] = med
        span = f"{med['ratio_min']:.2f}-{med['ratio_max']:.2f}"
        print(f"|   median of {k} runs | | | {med['swift_s']:.1f} s | {med['sphkit_s']:.1f} s | "
              f"{med['ratio']:.2f} ({span}) | |", flush=True)
        if "ratio_no_files" in med:
            span = f"{med['ratio_no_files_min']:.2f}-{med['ratio_no_files_max']:.2f}"
            print(f"|   median of {k} runs, no files | | | | {med['sphkit_no_files_s']:.1f} s | "
                  f"{med['ratio_no_files']:.2f} ({span}) | |", flush=True)
    return rows


def _medians(rows) -> dict:
    """The medians (and the ranges of the ratios) of :func:`bench_scene`'s rows."""
    med = {"runs": len(rows),
           "swift_s": float(np.median([r["swift"]["wall_s"] for r in rows])),
           "sphkit_s": float(np.median([r["sphkit"]["wall_s"] for r in rows]))}
    for key in ("ratio", "ratio_no_files"):
        vals = [r[key] for r in rows if key in r]
        if vals:
            med[key] = float(np.median(vals))
            med[key + "_min"], med[key + "_max"] = float(min(vals)), float(max(vals))
    nf = [r["sphkit_no_files"]["wall_s"] for r in rows if "sphkit_no_files" in r]
    if nf:
        med["sphkit_no_files_s"] = float(np.median(nf))
    return med


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--swift", help="SWIFT binary (Minimal SPH, cubic spline, gamma 5/3); "
                    "default $SWIFT")
    ap.add_argument("--swift-collision", help="SWIFT binary configured with "
                    "--with-adiabatic-index=2, for the collision; default $SWIFT_COLLISION")
    ap.add_argument("--swift-planetary", help="SWIFT binary configured with "
                    "--with-hydro=planetary --with-equation-of-state=planetary, for the "
                    "impact; default $SWIFT_PLANETARY")
    ap.add_argument("--only", nargs="+", choices=("sphere", "sedov", "collision", "impact"),
                    default=("sphere", "sedov", "collision", "impact"))
    ap.add_argument("--n", type=int, default=100_000, help="sphere: about this many particles")
    ap.add_argument("--steps", type=int, default=16,
                    help="sphere: steps (a power of 2: SWIFT's time line)")
    ap.add_argument("--skip", type=int, default=1, help="sphere: SWIFT steps left out first")
    ap.add_argument("--threads", type=int, nargs="+", default=None,
                    help="sphere: thread counts (default 1 and every core)")
    ap.add_argument("--sedov-n", type=int, default=48, help="sedov: particles per side")
    ap.add_argument("--collision-set", action="append", default=[], metavar="KEY=VALUE",
                    help="collision: a scene parameter (repeatable)")
    ap.add_argument("--impact-set", action="append", default=[], metavar="KEY=VALUE",
                    help="impact: an earth-impact parameter (repeatable)")
    ap.add_argument("--repeat", type=int, default=1, metavar="K",
                    help="sedov, collision, impact: run each K times in a row and print "
                    "the medians (default 1)")
    ap.add_argument("--work", help="folder for the runs (default: a temporary one, removed)")
    ap.add_argument("--json", help="write the rows here")
    args = ap.parse_args(argv)
    if args.repeat < 1:
        ap.error(f"--repeat {args.repeat}: expected a whole number >= 1")
    swift = find_swift(args.swift, "SWIFT")
    if swift is None and set(args.only) == {"impact"}:
        swift = find_swift(args.swift_planetary, "SWIFT_PLANETARY")
    if swift is None:
        print("bench_swift: no SWIFT binary (give --swift PATH or set $SWIFT); skipped")
        return 0
    cores = os.cpu_count() or 1
    args.threads = args.threads or sorted({1, cores})
    work = Path(args.work) if args.work else Path(tempfile.mkdtemp(prefix="bench-swift-"))
    print(f"SWIFT {swift}; {cores} cores; load {load():.2f} at the start")
    print("| work | N | threads | SWIFT | sphkit | SWIFT/sphkit | load |")
    print("|---|---:|---:|---|---|---:|---:|")
    rows = []
    try:
        if "sphere" in args.only:
            rows += bench_sphere(swift, args, work)
        if "sedov" in args.only:
            rows += repeated(args.repeat, swift, "sedov", {"dim": 3, "n": args.sedov_n}, cores,
                             work, gravity=False, bare=True)
        if "collision" in args.only:
            coll = find_swift(args.swift_collision, "SWIFT_COLLISION")
            if coll is None:
                print("collision: no SWIFT with --with-adiabatic-index=2 (give "
                      "--swift-collision PATH or set $SWIFT_COLLISION); skipped")
            else:
                sets = dict(s.split("=", 1) for s in args.collision_set)
                rows += repeated(args.repeat, coll, "planet-collision", sets, cores, work,
                                 gravity=True, bare=True)
        if "impact" in args.only:
            plan = find_swift(args.swift_planetary, "SWIFT_PLANETARY")
            if plan is None:
                print("impact: no SWIFT with --with-hydro=planetary "
                      "--with-equation-of-state=planetary (give --swift-planetary PATH or "
                      "set $SWIFT_PLANETARY); skipped")
            else:
                sets = dict(s.split("=", 1) for s in args.impact_set)
                rows += repeated(args.repeat, plan, "earth-impact", sets, cores, work,
                                 gravity=True)
    finally:
        if not args.work:
            shutil.rmtree(work, ignore_errors=True)
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1, default=str))
    print(f"load {load():.2f} at the end")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
