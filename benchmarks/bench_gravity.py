"""Cost of one gravity evaluation vs N: direct sum and Barnes-Hut tree.

Usage::

    python benchmarks/bench_gravity.py            # N = 1e3 ... 1e5
    python benchmarks/bench_gravity.py --quick    # N = 1e3 ... 1e4
    python benchmarks/bench_gravity.py --sizes 1000 5000 --budget 30

Particles: the n = 1 polytrope planet of tests/gravity/test_gravity.py (G = M = R =
1, h = 1.2 (m/rho)^(1/3)), fixed seed. For each N the table gives the
seconds per evaluation of ``accelerations`` (best of a few repeats), the
tree's 99th-percentile and largest per-particle relative force error
against the direct sum where that was run, and a log-log least-squares
growth exponent t ~ N^p for each solver. The direct sum is skipped where
its predicted time (t ~ N^2 from the last size run) exceeds ``--budget``
seconds (default 60), and the output says so. Last, the tree's start-up
cost -- importing numba and the first call, in a fresh interpreter -- is
measured with an empty numba cache (compilation) and with the cache
filled (loading).
"""
from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sphkit.gravity import DirectGravity  # noqa: E402

SEED = 20240601


def polytrope(n: int, seed: int = SEED):
    """Equal-mass n = 1 polytrope, rho = (pi/4) sin(pi r)/(pi r), M = R = 1."""
    rng = np.random.default_rng(seed)
    grid = np.linspace(0.0, 1.0, 20001)
    frac = (np.sin(np.pi * grid) - np.pi * grid * np.cos(np.pi * grid)) / np.pi
    r = np.interp(rng.random(n), frac, grid)
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1)[:, None]
    m = np.full(n, 1.0 / n)
    h = 1.2 * (m / (0.25 * np.pi * np.sinc(r))) ** (1.0 / 3.0)
    return r[:, None] * u, m, h


def best_time(fun, repeats: int) -> tuple[float, float, object]:
    """Best wall time of ``repeats`` calls, the CPU time (all threads) of that call, result."""
    best, cpu, out = np.inf, np.nan, None
    for _ in range(repeats):
        c0 = time.process_time()
        t0 = time.perf_counter()
        out = fun()
        t = time.perf_counter() - t0
        if t < best:
            best, cpu = t, time.process_time() - c0
    return best, cpu, out


def fit_exponent(ns, ts) -> float:
    if len(ns) < 2:
        return float("nan")
    p, _ = np.polyfit(np.log(ns), np.log(ts), 1)
    return float(p)


_STARTUP = """
import time
t0 = time.perf_counter()
import numpy as np
from sphkit.gravity.tree import TreeGravity
t1 = time.perf_counter()
rng = np.random.default_rng(0)
x = rng.normal(size=(1000, 3)); m = np.full(1000, 1e-3); h = np.full(1000, 0.05)
g = TreeGravity()
t2 = time.perf_counter(); c2 = time.process_time()
g.accelerations(x, m, h)
t3 = time.perf_counter(); c3 = time.process_time()
g.accelerations(x, m, h)
t4 = time.perf_counter()
print(t1 - t0, t3 - t2, c3 - c2, t4 - t3)
"""


def startup(cache_dir: str | None) -> tuple[float, float, float, float]:
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    if cache_dir is not None:
        env["NUMBA_CACHE_DIR"] = cache_dir
    out = subprocess.run([sys.executable, "-c", _STARTUP], env=env, capture_output=True,
                         text=True, check=True, cwd=str(ROOT))
    imp, first, first_cpu, second = (float(v) for v in out.stdout.split())
    return imp, first, first_cpu, second


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+",
                    default=[1000, 3000, 10_000, 30_000, 100_000])
    ap.add_argument("--quick", action="store_true", help="N = 1e3, 3e3, 1e4 only")
    ap.add_argument("--budget", type=float, default=60.0,
                    help="skip the direct sum where it would take longer than this [s]")
    ap.add_argument("--theta", type=float, default=0.6)
    args = ap.parse_args(argv)
    sizes = [1000, 3000, 10_000] if args.quick else sorted(args.sizes)

    import numba
    from sphkit.gravity.tree import TreeGravity
    from sphkit._threads import threads as sphkit_threads

    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"load average at start {load:.2f} (other processes share the CPUs: wall times "
          "scale with it)")
    print(f"python {platform.python_version()}, numpy {np.__version__}, numba {numba.__version__}, "
          f"{os.cpu_count()} CPUs, threads {sphkit_threads()}; "
          f"{platform.processor() or platform.machine()}")
    tree = TreeGravity(theta=args.theta)
    print(f"polytrope planet, seed {SEED}; tree theta = {tree.theta}, quadrupole, "
          f"leaf_size {tree.leaf_size}, group_size {tree.group_size}, "
          f"{tree.multipole_precision} precision multipoles\n")
    direct = DirectGravity()
    tree.compile()  # start-up is measured separately below

    rows = []
    nd, td, nt, tt = [], [], [], []
    last_direct = None
    for n in sizes:
        x, m, h = polytrope(n)
        reps_t = 5 if n <= 10_000 else 2
        t_tree, c_tree, (a_t, _) = best_time(lambda: tree.accelerations(x, m, h), reps_t)
        nt.append(n)
        tt.append(t_tree)
        predicted = None if last_direct is None else last_direct[1] * (n / last_direct[0]) ** 2
        if predicted is not None and predicted > args.budget:
            rows.append((n, None, None, t_tree, c_tree, None, None, predicted))
            continue
        reps_d = 3 if n <= 3000 else 1
        t_dir, c_dir, (a_d, _) = best_time(lambda: direct.accelerations(x, m, h), reps_d)
        last_direct = (n, t_dir)
        nd.append(n)
        td.append(t_dir)
        err = np.linalg.norm(a_t - a_d, axis=1) / np.linalg.norm(a_d, axis=1)
        rows.append((n, t_dir, c_dir, t_tree, c_tree, np.percentile(err, 99), err.max(), None))

    print("seconds per evaluation: wall (best of repeats) and CPU time of that call, all threads")
    print(f"{'N':>8} {'direct wall':>12} {'cpu':>8} {'tree wall':>10} {'cpu':>8} {'speed-up':>9} "
          f"{'tree err p99':>13} {'max':>9}")
    skipped = []
    for n, t_dir, c_dir, t_tree, c_tree, p99, emax, pred in rows:
        if t_dir is None:
            skipped.append((n, pred))
            print(f"{n:>8} {'skipped':>12} {'':>8} {t_tree:>10.4f} {c_tree:>8.3f} {'':>9} "
                  f"{'-':>13} {'-':>9}")
        else:
            print(f"{n:>8} {t_dir:>12.4f} {c_dir:>8.3f} {t_tree:>10.4f} {c_tree:>8.3f} "
                  f"{t_dir / t_tree:>9.1f} {p99:>13.2e} {emax:>9.2e}")
    for n, pred in skipped:
        print(f"  direct skipped at N = {n}: predicted {pred:.0f} s > budget {args.budget:.0f} s "
              "(t ~ N^2 from the last size run)")
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"load average at end {load:.2f}")
    cd_ = [r[2] for r in rows if r[1] is not None]
    ct_ = [r[4] for r in rows]
    for label, dts, tts in (("wall", td, tt), ("CPU ", cd_, ct_)):
        print(f"\ngrowth exponent t ~ N^p from {label} times (log-log least squares): "
              f"direct p = {fit_exponent(nd, dts):.2f} over N = {nd[0]}..{nd[-1]}; "
              f"tree p = {fit_exponent(nt, tts):.2f} over N = {nt[0]}..{nt[-1]}")
        if len(nd) >= 2:
            pd, kd = np.polyfit(np.log(nd), np.log(dts), 1)
            pt, kt = np.polyfit(np.log(nt), np.log(tts), 1)
            if pd > pt:
                print(f"  fitted crossover (direct = tree): N ~ {np.exp((kt - kd) / (pd - pt)):.0f}")

    print("\ntree start-up in a fresh interpreter (import sphkit.gravity.tree; first call on "
          "N = 1000, which imports numba and compiles or loads the kernels; second call):")
    with tempfile.TemporaryDirectory() as empty:
        for label in ("empty numba cache", "filled cache     "):
            imp, first, first_cpu, second = startup(empty)
            print(f"  {label}: import {imp:.2f} s, first call {first:.2f} s wall "
                  f"({first_cpu:.2f} s CPU), second call {second * 1e3:.1f} ms")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
