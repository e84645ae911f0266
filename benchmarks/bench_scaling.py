"""Cost of one SPH step against N in 3D: hydro alone, + direct gravity, + tree gravity.

Usage::

    python benchmarks/bench_scaling.py                 # N = 1e3, 3e3, 1e4, 3e4, 1e5
    python benchmarks/bench_scaling.py --quick         # N = 1e3, 3e3, 1e4
    python benchmarks/bench_scaling.py --sizes 1000 10000 --limit 30
    python benchmarks/bench_scaling.py --series hydro --engine numpy

A "step" is one right-hand side of :class:`sphkit.Simulation`
(``Simulation.derivatives``), which is what the leapfrog pays per step:
the AdaptiveH solve for h and rho (neighbour search, Newton-Raphson,
grad-h factors), the equation of state, ``hydro_forces`` with Monaghan
viscosity, and, for series (b) and (c), the gravity solver with the
softening following h.

Particles: a cubic lattice cut to the unit sphere (about N particles),
jittered by 0.1 spacing with a fixed seed, M = 1, u = 0.05, ideal gas
gamma = 5/3, cubic spline, eta = 1.2. Before timing, h is solved from the
uniform initial guess (untimed, once per N); each timed step then moves the particles
by a fresh seeded 1e-3-spacing displacement so that h must be re-solved
from the previous step's h, as in a run. The figure is the best of a few
repeats (fewer for large N).

Series:

* (a) hydro: ``gravity=None``;
* (b) hydro + ``DirectGravity`` (O(N^2));
* (c) hydro + ``TreeGravity`` (default theta = 0.45, numba). Its first call in this
  process (numba import and kernel compilation, or loading them from the
  on-disk cache) is timed separately and excluded from the series.

The AdaptiveH engine is the same for every N (``--engine``; default the
compiled loop where numba is installed); its own first call (compile or
cache load) falls in the untimed cold solve.

A series stops after the first N whose step took longer than ``--limit``
seconds (default 60), and a size is skipped without running when the
series' own growth (the last two sizes, or N^2 for the direct sum with
one point) predicts more than ``--skip-factor`` (default 2) times the
limit; the table says which. The last row is the least-squares slope of
log t against log N of each series.

Measured on the 2-core development VM (shared with other jobs, load ~2;
repeated runs scatter by up to +-50 % at N = 1e5), numba engine, best of 3
(1 for the 380 s point, which ran under the earlier skip factor of 3):

| N | pairs | hydro [s/step] | hydro+direct [s/step] | hydro+tree [s/step] |
|---:|---:|---:|---:|---:|
| 968 | 27100 | 0.0186 | 0.0426 | 0.061 |
| 3016 | 87520 | 0.068 | 0.235 | 0.0883 |
| 9952 | 296614 | 0.249 | 1.91 | 0.415 |
| 29992 | 906741 | 0.867 | 16.4 | 1.65 |
| 100024 | 3055579 | 3.94 | 380 | 5.05 |
| exponent p (t ~ N^p) | | 1.15 | 1.94 | 1.02 |

TreeGravity first call 0.55 s (numba cache warm). At N = 1e5 about 60 %
of the hydro step is the neighbour search (``find_pairs``, 3.0-3.5 s in a
separate timing against 0.45 s at N = 3e4: with h varying by more than
1.5x it goes through per-particle Python lists from ``query_ball_point``),
the rest the h iteration and ``hydro_forces`` (1.2-1.6 s).
"""
from __future__ import annotations

import argparse
import importlib.util
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sphkit import (AdaptiveH, CubicSpline, IdealGas, Leapfrog, MonaghanViscosity,  # noqa: E402
                    Particles, Simulation)
from sphkit.gravity import DirectGravity  # noqa: E402

SEED = 20240602
SIZES = (1000, 3000, 10_000, 30_000, 100_000)


def lattice_sphere(n_target: int, seed: int = SEED) -> tuple[Particles, float]:
    """Jittered cubic lattice in the unit sphere; returns the particles and the spacing."""
    rng = np.random.default_rng(seed)
    a = (4.0 * np.pi / 3.0 / n_target) ** (1.0 / 3.0)
    k = int(np.ceil(1.0 / a)) + 1
    g = (np.arange(-k, k) + 0.5) * a
    x = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    x = x[np.linalg.norm(x, axis=1) < 1.0]
    x = x + 0.1 * a * rng.standard_normal(x.shape)
    n = len(x)
    m = np.full(n, 1.0 / n)
    rho = 3.0 / (4.0 * np.pi)
    p = Particles(x=x, v=np.zeros_like(x), m=m, u=np.full(n, 0.05),
                  h=np.full(n, 1.2 * (m[0] / rho) ** (1.0 / 3.0)))
    return p, a


def make_sim(particles, gravity, engine):
    return Simulation(particles=particles, kernel=CubicSpline(3), eos=IdealGas(5.0 / 3.0),
                      viscosity=MonaghanViscosity(), gravity=gravity,
                      smoothing=AdaptiveH(engine=engine), integrator=Leapfrog())


def time_steps(sim, spacing, repeats, seed=SEED):
    """Best wall time of one ``derivatives`` call over ``repeats`` perturbed states."""
    rng = np.random.default_rng(seed + 1)
    x0, v, u = sim.get_state()
    best = np.inf
    for _ in range(repeats):
        x = x0 + 1e-3 * spacing * rng.standard_normal(x0.shape)
        t0 = time.perf_counter()
        sim.derivatives(x, v, u, 0.0)
        best = min(best, time.perf_counter() - t0)
        sim.particles.h = sim.last.h    # the next step starts from this h
    return best, sim.last.n_pairs


def fit_exponent(ns, ts) -> float:
    if len(ns) < 2:
        return float("nan")
    return float(np.polyfit(np.log(ns), np.log(ts), 1)[0])


def predict(ns, ts, n, default_power):
    if not ns:
        return 0.0
    if len(ns) >= 2:
        p = np.log(ts[-1] / ts[-2]) / np.log(ns[-1] / ns[-2])
    else:
        p = default_power
    return ts[-1] * (n / ns[-1]) ** p


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=list(SIZES))
    ap.add_argument("--quick", action="store_true", help="N = 1e3, 3e3, 1e4")
    ap.add_argument("--limit", type=float, default=60.0,
                    help="stop a series after a step longer than this [s]")
    ap.add_argument("--skip-factor", type=float, default=2.0,
                    help="skip a size predicted to take more than this times --limit")
    ap.add_argument("--series", nargs="+", choices=("hydro", "direct", "tree"),
                    default=["hydro", "direct", "tree"], help="which series to run")
    ap.add_argument("--engine", choices=("auto", "numpy", "numba"), default=None,
                    help="AdaptiveH engine; default numba where installed (one engine "
                         "for every N, unlike 'auto', which switches at 1000 particles)")
    args = ap.parse_args(argv)
    engine = args.engine or ("numba" if importlib.util.find_spec("numba") else "numpy")
    sizes = [s for s in args.sizes if s <= 10_000] if args.quick else args.sizes

    series = {}
    if "hydro" in args.series:
        series["hydro"] = (None, 1.0)
    if "direct" in args.series:
        series["hydro+direct"] = (DirectGravity, 2.0)
    tree_first = None
    if "tree" in args.series:
        try:
            from sphkit.gravity.tree import TreeGravity
        except ImportError as e:  # pragma: no cover
            print(f"tree series left out: {e}")
        else:
            t0 = time.perf_counter()
            TreeGravity().compile()
            tree_first = time.perf_counter() - t0
            series["hydro+tree"] = (TreeGravity, 1.1)

    print("# bench_scaling: one SPH step (AdaptiveH density + hydro forces [+ gravity])")
    print(f"python {platform.python_version()}, numpy {np.__version__}, "
          f"{platform.machine()}, {os.cpu_count()} CPUs, seed {SEED}, limit {args.limit:g} s, "
          f"AdaptiveH engine {engine}")
    if tree_first is not None:
        import numba
        print(f"TreeGravity first call (numba {numba.__version__} import + compile or "
              f"cache load), excluded below: {tree_first:.2f} s")
    print()

    done = {k: ([], []) for k in series}
    stopped = {k: None for k in series}
    rows = []
    for n_target in sizes:
        particles, spacing = lattice_sphere(n_target)
        n = particles.n
        # the cold solve for h from the uniform guess, once per N and untimed
        particles.h = AdaptiveH(engine=engine).density(CubicSpline(3), particles.x,
                                                       particles.m, particles.h).h
        row = {"N": n, "pairs": None}
        for name, (cls, power) in series.items():
            ns, ts = done[name]
            if stopped[name]:
                row[name] = stopped[name]
                continue
            guess = predict(ns, ts, n, power)
            if guess > args.skip_factor * args.limit:
                stopped[name] = f"skipped (predicted {guess:.0f} s)"
                row[name] = stopped[name]
                continue
            repeats = 3 if guess < 20 else 1
            sim = make_sim(particles, None if cls is None else cls(), engine)
            t, pairs = time_steps(sim, spacing, repeats)
            if row["pairs"] is None:
                row["pairs"] = pairs
            ns.append(n)
            ts.append(t)
            row[name] = f"{t:.3g}"
            print(f"  N = {n:>6}  {name:<13} {t:9.3f} s/step  ({pairs} pairs, "
                  f"{repeats} repeat(s))", flush=True)
            if t > args.limit:
                stopped[name] = f"stopped (N = {n} took {t:.0f} s)"
        rows.append(row)

    names = list(series)
    print()
    print("| N | pairs | " + " | ".join(f"{k} [s/step]" for k in names) + " |")
    print("|---:|---:|" + "---:|" * len(names))
    for r in rows:
        print(f"| {r['N']} | {r['pairs'] if r['pairs'] is not None else '-'} | "
              + " | ".join(r[k] for k in names) + " |")
    print("| exponent p (t ~ N^p) | | "
          + " | ".join(f"{fit_exponent(*done[k]):.2f}" for k in names) + " |")
    for k in names:
        if stopped[k]:
            print(f"\n{k}: series {stopped[k]}; limit {args.limit:g} s per step.")


if __name__ == "__main__":
    main()
