"""Sod shock tube: error and wall time vs N, against baselines run alongside.

Usage::

    python benchmarks/bench_sod.py                 # n_left = 160 ... 1280, 3 reps
    python benchmarks/bench_sod.py --quick         # n_left = 160, 320, 1 rep
    python benchmarks/bench_sod.py --pysph-results /tmp/pysph-baseline/results.json
    python benchmarks/bench_sod.py --no-baseline --nls 320 640 --reps 5

The scenario is sphkit's ``sod`` (PySPH's set-up: x in [-0.5, 0.5], rho 1 /
0.125, p 1 / 0.1, equal masses, t = 0.15). ``n_left`` particles lie left
of the membrane, so N = 9/8 n_left move (fixed buffer particles beyond the
ends are not counted). For every n_left the benchmark runs

* **sphkit** -- the scenario's defaults (adaptive h, leapfrog with adaptive
  step), plus any ``--set KEY=VALUE``. ``wall_s`` is ``RunReport.wall_time``
  (``Simulation.run`` only, no observers, no output), median over ``--reps``
  runs in this process; runs whose first sample takes longer than
  ``--cheap`` seconds are not repeated (like the PySPH driver's
  ``--cheap``). ``proc_s`` is the whole-process wall of one
  ``sphkit run sod --set n_left=... --no-figures --no-progress --out TMP``
  in a subprocess: interpreter start, imports, set-up, the run with its VTU
  snapshots, ``report.json``.
* **baseline** -- the naive method, measured in the same invocation: by
  default the course report's configuration, i.e. constant h (twice the
  coarser spacing, as the report's h = 0.015 on its 0.0075 right-hand
  spacing), RK4 with a fixed step. ``dt=cfl:C`` in ``--baseline`` means the
  fixed step a user would pick from the initial state,
  dt = C min(h) / max(c + |v|); ``dt=1e-4`` (PySPH's fixed step) gives the
  same error at N = 180 and costs ~100x more steps.
* **PySPH** (optional) -- read, not run, from the ``results.json`` that
  ``shared/peers/pysph/run_baseline.sh`` writes (rows of the Sod sweep for
  ``--pysph-scheme``, serial). Its ``run_s`` is PySPH's "Run took" (the
  time-stepping loop incl. two dumps) and ``wall_s`` the whole process
  (warm compile cache). If that file was measured at another time, its
  timings are not "in the same run": the table says when it was measured
  and the load averages, so compare with care.

L1(rho) is ``RunReport.final_errors['rho']`` = sum_i |rho_i - rho_exact(x_i)|
dx_i over the moving particles with dx_i half the distance between a
particle's two neighbours -- the same quadrature as the PySPH baseline
script.

Matched-accuracy comparison: for a target L1 (each baseline/PySPH row's
error) the time sphkit needs is interpolated linearly in log L1 vs log wall
between the two sphkit rows that bracket it (extrapolated from the nearest
two, and marked ``~``, when none do).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import platform
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import sphkit  # noqa: E402
from sphkit.scenarios import get_scenario  # noqa: E402

SCENARIO = "sod"
DEFAULT_NLS = (160, 320, 640, 1280)
QUICK_NLS = (160, 320)
DEFAULT_BASELINE = "smoothing=constant h=0 h_factor=2 integrator=rk4 dt=cfl:0.3"
DEFAULT_PYSPH = "/tmp/pysph-baseline/results.json"


# ------------------------------------------------------------------ helpers
def loadavg() -> float:
    try:
        return os.getloadavg()[0]
    except OSError:
        return float("nan")


def parse_sets(items) -> dict:
    out = {}
    for item in items or ():
        for tok in item.split():
            if "=" not in tok:
                raise SystemExit(f"bench_sod: {tok!r}: expected KEY=VALUE")
            k, v = tok.split("=", 1)
            out[k.strip()] = v.strip()
    return out


def fixed_cfl_dt(scenario, params: dict, courant: float) -> float:
    """The fixed step picked from the initial state: C min(h) / max(c + |v|)."""
    p = scenario.initial_particles(params)
    move = ~np.asarray(p.fixed, bool)
    g = float(params["gamma"])
    c = np.sqrt(g * (g - 1.0) * np.asarray(p.u)[move])
    v = np.abs(np.asarray(p.v).reshape(p.n, -1)[move]).max(axis=1)
    return float(courant * np.min(np.asarray(p.h)[move]) / np.max(c + v))


def resolve(scenario, overrides: dict) -> dict:
    """Resolve overrides; ``dt=cfl:C`` becomes the fixed CFL step of the initial state."""
    ov = dict(overrides)
    dt = str(ov.get("dt", ""))
    if dt.startswith("cfl:"):
        ov["dt"] = 0.0
        params = scenario.resolve(ov)
        ov["dt"] = fixed_cfl_dt(scenario, params, float(dt[4:]))
    return scenario.resolve(ov)


def run_once(scenario, params: dict):
    sim = scenario.build(params)
    n_move = int((~np.asarray(sim.particles.fixed, bool)).sum())
    c0 = time.process_time()
    rep = sim.run(scenario.t_end(params), scenario.output_times(params), [])
    return rep, n_move, time.process_time() - c0


def measure(scenario, overrides: dict, reps: int, cheap: float) -> dict:
    params = resolve(scenario, overrides)
    walls, cpus, rep, n = [], [], None, 0
    load0 = loadavg()
    while len(walls) < max(reps, 1):
        rep, n, cpu = run_once(scenario, params)
        walls.append(rep.wall_time)
        cpus.append(cpu)
        if rep.wall_time > cheap:
            break
    cpu = statistics.median(cpus)
    wall = statistics.median(walls)
    return dict(n_left=int(params["n_left"]), N=n, steps=int(rep.steps),
                rhs_evals=int(rep.rhs_evals), l1=float(rep.final_errors["rho"]),
                wall=wall, walls=walls, cpu=cpu, ms_step=1e3 * wall / max(rep.steps, 1),
                dt=params["dt"], status=str(rep.status), load=load0)


def sphkit_command() -> list[str]:
    exe = Path(sys.executable).parent / "sphkit"
    if exe.exists():
        return [str(exe)]
    found = shutil.which("sphkit")
    return [found] if found else [sys.executable, "-m", "sphkit.cli"]


def process_wall(overrides: dict) -> dict:
    """Whole-process wall of one ``sphkit run sod`` (imports + set-up + run + VTUs)."""
    out = Path(tempfile.mkdtemp(prefix="bench_sod_"))
    cmd = sphkit_command() + ["run", SCENARIO, "--no-figures", "--no-progress",
                              "--out", str(out)]
    for k, v in overrides.items():
        cmd += ["--set", f"{k}={v}"]
    try:
        ru0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        ru1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu = (ru1.ru_utime - ru0.ru_utime) + (ru1.ru_stime - ru0.ru_stime)
        res = dict(proc=wall, proc_cpu=cpu, rc=proc.returncode, cmd=" ".join(cmd[1:]))
        rep = out / "report.json"
        if proc.returncode == 0 and rep.exists():
            res["proc_run"] = float(json.loads(rep.read_text()).get("wall_time", math.nan))
        else:
            res["tail"] = (proc.stdout + proc.stderr)[-2000:]
        return res
    finally:
        shutil.rmtree(out, ignore_errors=True)


def time_to_reach(rows: list[dict], target: float, key: str = "wall"):
    """(rows' ``key``, extrapolated?) at L1 = target, interpolated in log L1 vs log key."""
    pts = sorted((r["l1"], r[key]) for r in rows
                 if r["l1"] > 0 and (r.get(key) or 0) > 0 and math.isfinite(r["l1"]))
    if len(pts) < 2 or not (target > 0):
        return math.nan, True
    le = np.log([p[0] for p in pts])
    lw = np.log([p[1] for p in pts])
    lt = math.log(target)
    for i in range(len(pts) - 1):
        if le[i] <= lt <= le[i + 1]:
            j, extra = i, False
            break
    else:
        j, extra = (0 if lt < le[0] else len(pts) - 2), True
    if le[j + 1] == le[j]:
        return float(math.exp(lw[j])), extra
    s = (lt - le[j]) / (le[j + 1] - le[j])
    return float(math.exp(lw[j] + s * (lw[j + 1] - lw[j]))), extra


def load_pysph(path: str, scheme: str) -> tuple[dict, dict]:
    with open(path) as f:
        d = json.load(f)
    rows = {}
    for r in d.get("rows", []):
        if (r.get("case") == "sod1d" and r.get("scheme") == scheme and not r.get("failed")
                and not r.get("openmp") and r.get("threads", 1) == 1 and r.get("N")):
            rows[int(r["N"])] = r
    return d.get("info", {}), rows


def f3(v, fmt="%.3g"):
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return fmt % v


# ------------------------------------------------------------------ main
def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nls", type=int, nargs="+", default=None,
                    help=f"n_left values (default {' '.join(map(str, DEFAULT_NLS))})")
    ap.add_argument("--reps", type=int, default=3, help="runs per n_left; median wall (3)")
    ap.add_argument("--cheap", type=float, default=30.0,
                    help="repeat only runs whose first sample is below this many s (30)")
    ap.add_argument("--quick", action="store_true",
                    help=f"n_left = {', '.join(map(str, QUICK_NLS))}, 1 rep")
    ap.add_argument("--set", dest="sets", action="append", metavar="KEY=VALUE",
                    help="override a parameter of the sphkit run (repeatable)")
    ap.add_argument("--baseline", default=DEFAULT_BASELINE,
                    help=f"overrides of the baseline run (default {DEFAULT_BASELINE!r}); "
                         "dt=cfl:C = fixed step C min(h)/max(c+|v|) of the initial state")
    ap.add_argument("--no-baseline", action="store_true", help="skip the baseline runs")
    ap.add_argument("--no-process", action="store_true",
                    help="skip the whole-process (subprocess) timing")
    ap.add_argument("--pysph-results", default=None,
                    help=f"results.json of shared/peers/pysph/run_baseline.sh "
                         f"(default {DEFAULT_PYSPH} if it exists)")
    ap.add_argument("--pysph-scheme", default="adke",
                    help="PySPH scheme to compare with (adke = the example's default)")
    ap.add_argument("--json", help="also write all measurements to this file")
    a = ap.parse_args(argv)

    nls = a.nls or (QUICK_NLS if a.quick else DEFAULT_NLS)
    reps = 1 if a.quick and a.reps == 3 else a.reps
    main_ov = parse_sets(a.sets)
    base_ov = {**main_ov, **parse_sets([a.baseline])}
    scenario = get_scenario(SCENARIO)

    info = dict(date=time.strftime("%Y-%m-%d %H:%M:%S %Z"), sphkit=sphkit.__version__,
                python=sys.version.split()[0], numpy=np.__version__,
                platform=platform.platform(), cpus=os.cpu_count(),
                loadavg_start=os.getloadavg() if hasattr(os, "getloadavg") else None,
                argv=" ".join(sys.argv[1:]))
    print(f"# sphkit Sod benchmark  ({info['date']})\n")
    print(f"sphkit {info['sphkit']}, Python {info['python']}, numpy {info['numpy']}, "
          f"{info['cpus']} cpus, {info['platform']}")
    print("load average at start: %s" % (", ".join("%.2f" % x for x in info["loadavg_start"])
                                          if info["loadavg_start"] else "-"))
    print(f"sphkit run: scenario defaults{(' + ' + str(main_ov)) if main_ov else ''}; "
          f"reps {reps} (repeat only if < {a.cheap:g} s)")
    if not a.no_baseline:
        print(f"baseline  : {base_ov}")
    print(flush=True)

    t_start = time.perf_counter()
    rows, base = [], []
    for nl in nls:
        ov = {**main_ov, "n_left": nl}
        r = measure(scenario, ov, reps, a.cheap)
        if not a.no_process:
            r.update(process_wall(ov))
        rows.append(r)
        msg = (f"[{time.perf_counter() - t_start:6.0f}s] sphkit   n_left={nl} N={r['N']} "
               f"steps={r['steps']} L1={r['l1']:.5f} wall={r['wall']:.2f}s "
               f"proc={f3(r.get('proc'), '%.2f')}s load={r['load']:.1f}")
        print(msg, file=sys.stderr, flush=True)
        if not a.no_baseline:
            b = measure(scenario, {**base_ov, "n_left": nl}, reps, a.cheap)
            base.append(b)
            print(f"[{time.perf_counter() - t_start:6.0f}s] baseline n_left={nl} N={b['N']} "
                  f"steps={b['steps']} L1={b['l1']:.5f} wall={b['wall']:.2f}s "
                  f"load={b['load']:.1f}", file=sys.stderr, flush=True)

    info["loadavg_end"] = os.getloadavg() if hasattr(os, "getloadavg") else None
    info["total_s"] = time.perf_counter() - t_start

    # ---------------------------------------------------------------- sphkit
    print("## sphkit (scenario defaults)\n")
    print("| n_left | N | steps | L1(rho) | wall_s (run) | cpu_s (run) | reps | ms/step "
          "| proc_s (1 run) | proc cpu_s | load |")
    print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        print(f"| {r['n_left']} | {r['N']} | {r['steps']} | {r['l1']:.5f} | {r['wall']:.2f} "
              f"| {r['cpu']:.2f} | {len(r['walls'])} | {r['ms_step']:.2f} "
              f"| {f3(r.get('proc'), '%.2f')} | {f3(r.get('proc_cpu'), '%.2f')} "
              f"| {r['load']:.1f} |")
    bad = [r for r in rows if r.get("rc") not in (None, 0)]
    for r in bad:
        print(f"\nsubprocess failed (rc={r['rc']}): {r['cmd']}\n{r.get('tail', '')}")
    if len(rows) >= 2:
        p = np.polyfit(np.log([r["N"] for r in rows]), np.log([r["l1"] for r in rows]), 1)[0]
        q = np.polyfit(np.log([r["N"] for r in rows]), np.log([r["wall"] for r in rows]), 1)[0]
        print(f"\nfits: L1 ~ N^{p:.2f}, wall ~ N^{q:.2f}")

    # ---------------------------------------------------------------- baseline
    if base:
        print(f"\n## baseline: {' '.join(f'{k}={v}' for k, v in parse_sets([a.baseline]).items())}\n")
        print("| N | steps | dt | L1(rho) | wall_s | cpu_s | ms/step | wall sphkit/baseline "
              "| L1 sphkit/baseline | sphkit s to baseline's L1 | baseline/sphkit at "
              "matched L1 |")
        print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
        for r, b in zip(rows, base):
            t, ex = time_to_reach(rows, b["l1"])
            print(f"| {b['N']} | {b['steps']} | {b['dt']:.3g} | {b['l1']:.5f} | {b['wall']:.2f} "
                  f"| {b['cpu']:.2f} | {b['ms_step']:.2f} | {r['wall'] / b['wall']:.2f} | {r['l1'] / b['l1']:.2f} "
                  f"| {'~' if ex else ''}{f3(t, '%.3g')} | {'~' if ex else ''}"
                  f"{f3(b['wall'] / t if t else math.nan, '%.3g')} |")

    # ---------------------------------------------------------------- PySPH
    path = a.pysph_results or (DEFAULT_PYSPH if os.path.exists(DEFAULT_PYSPH) else None)
    pys = {}
    if path:
        try:
            pinfo, pys = load_pysph(path, a.pysph_scheme)
        except (OSError, ValueError) as exc:
            print(f"\nPySPH results {path}: unreadable ({exc})")
            pinfo = {}
        if pys:
            print(f"\n## PySPH {pinfo.get('pysph', '?')} ({a.pysph_scheme}, serial) from {path}")
            print(f"measured {pinfo.get('start', '?')}; numpy {pinfo.get('numpy', '?')}, "
                  f"Cython {pinfo.get('cython', '?')} -- a separate process, not this run\n")
            print("| N | sphkit steps | PySPH steps | sphkit L1 | PySPH L1 | sphkit wall_s "
                  "| PySPH run_s | run ratio sphkit/PySPH | sphkit proc_s | PySPH wall_s "
                  "| proc ratio | sphkit proc cpu_s | PySPH cpu_s | cpu ratio | PySPH load |")
            print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
            for r in rows:
                q = pys.get(r["N"])
                if q is None:
                    continue
                pr, pw = q.get("run"), q.get("wall")
                print(f"| {r['N']} | {r['steps']} | {q.get('steps')} | {r['l1']:.5f} "
                      f"| {f3(q.get('l1_vol'), '%.5f')} | {r['wall']:.2f} | {f3(pr, '%.2f')} "
                      f"| {f3(r['wall'] / pr if pr else None, '%.3g')} "
                      f"| {f3(r.get('proc'), '%.2f')} | {f3(pw, '%.2f')} "
                      f"| {f3(r['proc'] / pw if pw and r.get('proc') else None, '%.3g')} "
                      f"| {f3(r.get('proc_cpu'), '%.2f')} | {f3(q.get('cpu'), '%.2f')} "
                      f"| {f3(r['proc_cpu'] / q['cpu'] if q.get('cpu') and r.get('proc_cpu') else None, '%.3g')} "
                      f"| {f3(q.get('load'), '%.1f')} |")
            print("\n### matched accuracy: time sphkit needs for each PySPH row's L1\n")
            print("| PySPH N | PySPH L1 | PySPH run_s | sphkit wall_s (interp.) | ratio "
                  "sphkit/PySPH | sphkit N (interp.) | PySPH cpu_s (process) | sphkit proc "
                  "cpu_s (interp.) | cpu ratio |")
            print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
            for n in sorted(pys):
                q = pys[n]
                t, ex = time_to_reach(rows, q.get("l1_vol", math.nan))
                # the N sphkit needs, interpolated the same way (log L1 vs log N)
                nn, _ = time_to_reach(rows, q.get("l1_vol", math.nan), key="N")
                tc, _ = time_to_reach(rows, q.get("l1_vol", math.nan), key="proc_cpu")
                pr, pc = q.get("run"), q.get("cpu")
                mark = "~" if ex else ""
                print(f"| {n} | {q.get('l1_vol', math.nan):.5f} | {f3(pr, '%.2f')} "
                      f"| {mark}{f3(t, '%.3g')} | {mark}{f3(t / pr if pr else None, '%.3g')} "
                      f"| {mark}{f3(nn, '%.0f')} | {f3(pc, '%.2f')} | {mark}{f3(tc, '%.3g')} "
                      f"| {mark}{f3(tc / pc if pc else None, '%.3g')} |")
            print("\n~ = extrapolated beyond sphkit's measured errors.")
        elif path:
            print(f"\nPySPH results {path}: no serial '{a.pysph_scheme}' Sod rows")

    print(f"\nload average at end: "
          f"{', '.join('%.2f' % x for x in info['loadavg_end']) if info['loadavg_end'] else '-'}"
          f"; benchmark took {info['total_s']:.0f} s")
    print("wall_s = Simulation.run only (median of reps); cpu_s = its CPU seconds; proc_s / "
          "proc cpu_s = wall / CPU of the whole `sphkit run` process (imports, set-up, run, VTU "
          "output); ms/step = wall_s/steps; load = 1-min load average when that row started; "
          "PySPH cpu_s = user+sys of its whole process (warm cache). cpu_s well below wall_s "
          "means the machine was contended: compare CPU columns then.")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(dict(info=info, sphkit=rows, baseline=base,
                           pysph={str(k): v for k, v in pys.items()}), f, indent=1, default=str)
    return 0


if __name__ == "__main__":
    sys.exit(main())
