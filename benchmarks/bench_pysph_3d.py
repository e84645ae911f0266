"""3D throughput next to PySPH: its grad-h gas scheme and sphkit's compiled engine, same particles.

Usage::

    python benchmarks/bench_pysph_3d.py          # N ~ 1e4, 1e5; 10 steps; 1 thread, all cores
    python benchmarks/bench_pysph_3d.py --sizes 10000 --steps 5
    python benchmarks/bench_pysph_3d.py --threads 1 --json out.json
    python benchmarks/bench_pysph_3d.py --pysph-python /path/to/venv/bin/python \\
        --pysph-script ../shared/peers/pysph/pysph_mpm3d.py

Both codes run in this invocation, one after the other for each row (N,
threads), so they see the same machine under about the same load (the
header and the last column give the load average).

**PySPH** (1.0b2): the peer script ``shared/peers/pysph/pysph_mpm3d.py``,
run as a subprocess with ``--n N --steps S --disable-output -q``:
``GasDScheme(adaptive_h_scheme='mpm')``, cubic spline, PEC integrator with
``GasDFluidStep`` (one acceleration evaluation per step), fixed dt = 1e-4,
density (h) iteration tolerance 1e-3. One thread is its serial Cython build
(no ``--openmp``); k threads is ``--openmp`` with ``OMP_NUM_THREADS=k``
("all": ``os.cpu_count()``). It runs from a temporary directory (PySPH writes
an output folder and a log into the working directory) with
``HOME=--pysph-home`` (default /tmp/pysph-bench-home), where PySPH and
compyle cache the extension modules they generate and compile. The first run
of each build (serial, OpenMP) in a fresh HOME therefore generates code and
runs gcc, which takes minutes; that time is outside PySPH's timed loop, and
later invocations reuse the cache. The script prints a ``RESULT`` line; the
table uses its ``per_step_excl_first`` (the mean step after the first).

**sphkit**: the same particles, built here by :func:`sphere` (a copy of the
peer script's function; the script checks that its N equals the N PySPH
reports): mass 1/N, u = 0.05, v = 0, h = 1.2 (4/3 pi / N)^(1/3), ideal gas
gamma = 5/3, ``CubicSpline(3)``, ``MonaghanViscosity(alpha=1, beta=2)``,
``AdaptiveH(eta=1.2, tol=1e-3)``, ``Leapfrog(dt=1e-4)``,
``engine="compiled"`` (numba). ``sim.refresh()`` first: the initial
evaluation, which also compiles or loads the compiled loops, untimed as
PySPH's initial evaluation is. Then S steps, each
``sim.integrator.advance(sim, t, t + dt)`` timed with ``time.perf_counter``;
the leapfrog reuses the last step's forces, so each step is one right-hand
side (the script checks the count), as in PySPH's PEC step. The step
includes sphkit's per-step guards (finite state, u >= 0, the timestep
advice recorded for a fixed dt). Threads: ``sphkit.engine.set_threads(1)``
or ``set_threads(None)`` (every core of the process) or k.

Columns: s/step is the mean wall time of steps 2..S for both codes (all
steps when S = 1); particle-steps/s = N / (s/step); the ratio is sphkit's
throughput over PySPH's, so a value above 1 means sphkit is faster. The
JSON (``--json``) also keeps each code's mean over all S steps, its own
reported figures, and sanity values (mean h and rho after the run, which
should agree between the two codes to a few per cent).

Known differences between the two schemes (the comparison is of cost per
step on the same problem, not of identical arithmetic):

* viscosity: PySPH's ``MPMAccelerations`` uses a signal-velocity form
  (Monaghan 1997, alpha1 = 1, beta = 2) with the artificial conduction
  switched off (alpha2 = 0; it costs the same either way) and no switches
  (``update_alpha1/2=False``); sphkit uses Monaghan (1992),
  alpha = 1, beta = 2, eps = 0.01;
* both solve h and rho together by the grad-h ("mpm", Price 2012 style)
  iteration with h = 1.2 (m/rho)^(1/3) (eta = kernel_factor = 1.2) and
  include the grad-h (Omega) factors in the forces; the tolerances are both
  1e-3 but not defined identically (PySPH iterates the whole density group
  until every particle has converged, sphkit's Newton-Raphson stops per
  particle on the relative change of h);
* integrator: PySPH's predict-evaluate-correct and sphkit's kick-drift-kick
  leapfrog, both one right-hand side per step;
* neighbours: PySPH rebuilds its NNPS every evaluation (and in every
  density iteration as h changes); sphkit keeps per-particle lists with a
  skin and rebuilds them only when a particle leaves it.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sphkit import (AdaptiveH, CubicSpline, IdealGas, Leapfrog, MonaghanViscosity,  # noqa: E402
                    Particles, Simulation)
from sphkit.engine import set_threads  # noqa: E402
from sphkit.ics import box_axis, cubic_lattice, inside_sphere, jitter  # noqa: E402
from sphkit.engine import threads as engine_threads  # noqa: E402

DT = 1e-4
SIZES = (10_000, 100_000)
DEFAULT_PYSPH_PYTHON = "/tmp/pysph-venv/bin/python"
DEFAULT_PYSPH_HOME = "/tmp/pysph-bench-home"


def default_pysph_script() -> Path:
    shared = Path("/work/shared")
    base = shared if shared.is_dir() else ROOT.parent / "shared"
    return base / "peers" / "pysph" / "pysph_mpm3d.py"


def load() -> float | None:
    return os.getloadavg()[0] if hasattr(os, "getloadavg") else None


# ---------------------------------------------------------------------------- particles
def sphere(n: int, seed: int = 7) -> np.ndarray:
    """The peer script's particles: a lattice in [-1, 1]^3 cut to r < 1, jittered."""
    side = int(round((6 * n / np.pi) ** (1 / 3)))
    x = inside_sphere(cubic_lattice(box_axis(side, -1.0, 1.0), 3))
    return jitter(x, 0.05 * (2 / side), seed)


def make_sim(x: np.ndarray) -> Simulation:
    n = len(x)
    m = np.full(n, 1.0 / n)
    h = np.full(n, 1.2 * (4.0 / 3.0 * np.pi / n) ** (1.0 / 3.0))
    p = Particles(x=x, v=np.zeros_like(x), m=m, u=np.full(n, 0.05), h=h)
    return Simulation(particles=p, kernel=CubicSpline(3), eos=IdealGas(5.0 / 3.0),
                      viscosity=MonaghanViscosity(alpha=1.0, beta=2.0),
                      smoothing=AdaptiveH(eta=1.2, tol=1e-3), integrator=Leapfrog(dt=DT),
                      engine="compiled")


# ---------------------------------------------------------------------------- sphkit
def run_sphkit(n_arg: int, steps: int, threads: int | None) -> dict:
    """Initial evaluation (untimed), then ``steps`` timed leapfrog steps."""
    set_threads(threads)
    x = sphere(n_arg)
    sim = make_sim(x)
    t0 = time.perf_counter()
    sim.refresh()
    setup = time.perf_counter() - t0
    evals0 = sim.rhs_evals
    c0 = time.process_time()
    ts = [time.perf_counter()]
    for _ in range(steps):
        sim.integrator.advance(sim, sim.t, sim.t + DT)
        ts.append(time.perf_counter())
    cpu = time.process_time() - c0
    per_step = np.diff(ts)
    later = per_step[1:] if steps > 1 else per_step
    n = len(x)
    return dict(N=n, steps=sim.steps, threads=engine_threads(),
                rhs_evals=sim.rhs_evals - evals0, refresh_s=setup,
                loop_s=ts[-1] - ts[0], per_step=float((ts[-1] - ts[0]) / steps),
                per_step_excl_first=float(later.mean()), min_step=float(per_step.min()),
                cpu_s=cpu, h_mean=float(sim.particles.h.mean()),
                rho_mean=float(sim.last.rho.mean()),
                finite=bool(np.isfinite(sim.particles.x).all()
                            and np.isfinite(sim.particles.u).all()))


# ---------------------------------------------------------------------------- PySPH
_FIELD = re.compile(r"(\w+)(?:\([^)]*\))?=(\S+)")


def _value(s: str):
    if s in ("True", "False"):
        return s == "True"
    t = s[:-1] if s.endswith("s") else s
    for conv in (int, float):
        try:
            return conv(t)
        except ValueError:
            pass
    return s


def parse_result(text: str) -> dict | None:
    """The fields of the peer script's ``RESULT`` line (seconds without their 's')."""
    for line in reversed(text.splitlines()):
        if line.startswith("RESULT "):
            return {k: _value(v) for k, v in _FIELD.findall(line[len("RESULT "):])}
    return None


def pysph_versions(python: str) -> str | None:
    code = ("import pysph, numpy, Cython, compyle, sys; print('pysph', pysph.__version__, "
            "'numpy', numpy.__version__, 'Cython', Cython.__version__, "
            "'compyle', compyle.__version__, 'python', sys.version.split()[0])")
    try:
        r = subprocess.run([python, "-c", code], capture_output=True, text=True, timeout=120)
    except (OSError, subprocess.TimeoutExpired):
        return None
    return r.stdout.strip() if r.returncode == 0 else None


def run_pysph(python: str, script: Path, home: Path, n_arg: int, steps: int,
              threads: int, timeout: float) -> dict:
    cmd = [python, str(script), "--n", str(n_arg), "--steps", str(steps),
           "--disable-output", "-q"]
    env = dict(os.environ, HOME=str(home))
    if threads > 1:
        cmd.insert(2, "--openmp")
        env["OMP_NUM_THREADS"] = str(threads)
    else:
        env.pop("OMP_NUM_THREADS", None)
    home.mkdir(parents=True, exist_ok=True)
    work = tempfile.mkdtemp(prefix="bench_pysph_3d_")
    t0 = time.perf_counter()
    try:
        r = subprocess.run(cmd, cwd=work, env=env, capture_output=True, text=True,
                           timeout=timeout)
        out, rc = r.stdout + r.stderr, r.returncode
    except subprocess.TimeoutExpired as e:
        out = (e.stdout or b"").decode(errors="replace") if isinstance(e.stdout, bytes) \
            else (e.stdout or "")
        rc = "timeout"
    finally:
        shutil.rmtree(work, ignore_errors=True)
    wall = time.perf_counter() - t0
    res = parse_result(out) if rc == 0 else None
    if res is None:
        tail = "\n".join(out.strip().splitlines()[-15:])
        return dict(error=f"exit {rc} after {wall:.0f} s", output_tail=tail,
                    command=" ".join(cmd))
    res["process_wall_s"] = wall
    res["command"] = " ".join(cmd)
    return res


# ---------------------------------------------------------------------------- main
def parse_threads(values) -> list[tuple[str, int | None, int]]:
    """'1', 'all', 'k' -> (label, sphkit set_threads argument, PySPH thread count)."""
    out = []
    ncpu = os.cpu_count() or 1
    for v in values:
        if v == "all":
            out.append((f"all ({ncpu})", None, ncpu))
        else:
            try:
                k = int(v)
            except ValueError:
                raise SystemExit(f"--threads {v!r}: expected a whole number or 'all'") from None
            if k < 1:
                raise SystemExit(f"--threads {v!r}: expected >= 1")
            out.append((str(k), k, k))
    return out


def fmt(v, spec):
    return "-" if v is None else format(v, spec)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=list(SIZES),
                    help="sphere(n) arguments, about N (default 10000 100000)")
    ap.add_argument("--steps", type=int, default=10, help="timed steps per run (10)")
    ap.add_argument("--threads", nargs="+", default=["1", "all"],
                    help="thread counts: whole numbers or 'all' (default: 1 all)")
    ap.add_argument("--pysph-python", default=DEFAULT_PYSPH_PYTHON,
                    help=f"python of the venv PySPH is installed in ({DEFAULT_PYSPH_PYTHON})")
    ap.add_argument("--pysph-script", default=str(default_pysph_script()),
                    help="the peer script pysph_mpm3d.py (default %(default)s)")
    ap.add_argument("--pysph-home", default=DEFAULT_PYSPH_HOME,
                    help="HOME for the PySPH runs, where its compile cache lives "
                         f"({DEFAULT_PYSPH_HOME})")
    ap.add_argument("--pysph-timeout", type=float, default=3600.0,
                    help="seconds allowed per PySPH process, compiles included (3600)")
    ap.add_argument("--json", help="also write all measurements to this file")
    a = ap.parse_args(argv)
    if a.steps < 1:
        ap.error("--steps must be >= 1")
    rows_spec = parse_threads(a.threads)

    script = Path(a.pysph_script)
    pv = pysph_versions(a.pysph_python) if Path(a.pysph_python).exists() else None
    if pv is None or not script.is_file():
        what = (f"PySPH peer script not found: {script}" if pv is not None else
                f"PySPH cannot be imported with {a.pysph_python}")
        print(f"bench_pysph_3d: {what}.\n"
              "Install PySPH 1.0b2 in a venv of its own, e.g.\n"
              "    bash ../shared/peers/pysph/run_baseline.sh --quick   "
              "# creates /tmp/pysph-venv (and runs a short baseline)\n"
              "or\n"
              "    python3 -m venv /tmp/pysph-venv && "
              "/tmp/pysph-venv/bin/pip install pysph==1.0b2\n"
              "then pass --pysph-python (and --pysph-script) if they live elsewhere.",
              file=sys.stderr)
        return 2

    import numba

    import sphkit
    info = dict(date=time.strftime("%Y-%m-%d %H:%M:%S %Z"), sphkit=sphkit.__version__,
                python=platform.python_version(), numpy=np.__version__,
                numba=numba.__version__, machine=platform.machine(), cpus=os.cpu_count(),
                loadavg_start=os.getloadavg() if hasattr(os, "getloadavg") else None,
                pysph=pv, pysph_python=a.pysph_python, pysph_script=str(script),
                pysph_home=a.pysph_home, steps=a.steps, dt=DT)
    la = info["loadavg_start"]
    print("# bench_pysph_3d: PySPH GasDScheme 'mpm' vs sphkit compiled engine, 3D sphere, "
          "same particles")
    print(f"{info['date']}; python {info['python']}, numpy {info['numpy']}, "
          f"numba {info['numba']}, sphkit {info['sphkit']}, {platform.machine()}, "
          f"{info['cpus']} CPUs, load average "
          + (" ".join(f"{v:.2f}" for v in la) if la else "n/a"))
    print(f"PySPH side: {pv}")
    print(f"{a.steps} steps of dt = {DT:g} per run; s/step = mean of steps 2..{a.steps}"
          if a.steps > 1 else f"1 step of dt = {DT:g} per run")
    print()

    rows = []
    for n_arg in a.sizes:
        n_here = len(sphere(n_arg))
        for label, sk_threads, py_threads in rows_spec:
            row = dict(n_arg=n_arg, N=n_here, threads=label, load=load())
            sk = run_sphkit(n_arg, a.steps, sk_threads)
            row["sphkit"] = sk
            print(f"  N = {sk['N']:>6} threads {label:<8} sphkit {sk['per_step_excl_first']:8.4f} "
                  f"s/step  (all steps {sk['per_step']:.4f}, refresh {sk['refresh_s']:.2f} s, "
                  f"{sk['rhs_evals']} rhs, {sk['threads']} threads, h_mean {sk['h_mean']:.5f}, "
                  f"rho_mean {sk['rho_mean']:.4f})", flush=True)
            if sk["rhs_evals"] != a.steps or sk["steps"] != a.steps:
                print(f"  warning: sphkit took {sk['steps']} steps with {sk['rhs_evals']} "
                      f"right-hand sides; expected {a.steps} of each", flush=True)
            py = run_pysph(a.pysph_python, script, Path(a.pysph_home), n_arg, a.steps,
                           py_threads, a.pysph_timeout)
            row["pysph"] = py
            if "error" in py:
                print(f"  N = {n_here:>6} threads {label:<8} PySPH failed ({py['error']}):\n"
                      f"    {py['command']}\n" + "\n".join("    | " + s for s in
                                                          py["output_tail"].splitlines()),
                      flush=True)
            else:
                print(f"  N = {int(py.get('N', -1)):>6} threads {label:<8} PySPH  "
                      f"{py.get('per_step_excl_first', float('nan')):8.4f} s/step  "
                      f"(all steps {py.get('per_step', float('nan')):.4f}, process "
                      f"{py['process_wall_s']:.1f} s, openmp {py.get('openmp')}, threads "
                      f"{py.get('threads')}, density iters/step "
                      f"{py.get('density_iters_per_step')}, h_mean {py.get('h_mean')}, "
                      f"rho_mean {py.get('rho_mean')})", flush=True)
                if int(py.get("N", -1)) != n_here:
                    print(f"  warning: PySPH reports N = {py.get('N')}, sphere({n_arg}) "
                          f"here gives {n_here}: the particle sets differ", flush=True)
            rows.append(row)

    print()
    print("| N | threads | sphkit s/step | sphkit particle-steps/s | PySPH s/step "
          "| PySPH particle-steps/s | sphkit/PySPH throughput | load |")
    print("|---:|---|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        sk, py = r["sphkit"], r["pysph"]
        sk_s = sk["per_step_excl_first"]
        sk_tp = sk["N"] / sk_s
        py_s = py.get("per_step_excl_first") if "error" not in py else None
        py_tp = py["N"] / py_s if py_s else None
        ratio = sk_tp / py_tp if py_tp else None
        r.update(sphkit_throughput=sk_tp, pysph_throughput=py_tp, ratio=ratio)
        print(f"| {sk['N']} | {r['threads']} | {sk_s:.4g} | {sk_tp:.4g} | {fmt(py_s, '.4g')} "
              f"| {fmt(py_tp, '.4g')} | {fmt(ratio, '.2f')} | {fmt(r['load'], '.2f')} |")
    info["loadavg_end"] = os.getloadavg() if hasattr(os, "getloadavg") else None
    print()
    print("s/step: mean wall time per step after the first; particle-steps/s = N / (s/step); "
          "ratio > 1: sphkit faster. load: 1-minute load average when the row started.")

    if a.json:
        with open(a.json, "w") as f:
            json.dump(dict(info=info, rows=rows), f, indent=1)
        print(f"wrote {a.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
