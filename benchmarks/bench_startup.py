"""Start-up cost of the compiled paths: cold (empty caches) and warm (caches filled).

Usage::

    python benchmarks/bench_startup.py            # 2 cold + 2 warm processes

Each measurement is a fresh interpreter with ``NUMBA_CACHE_DIR`` and
``SPHKIT_CACHE`` pointing at one temporary folder, emptied before the
cold runs. In it the script times, one after the other:

* ``import sphkit``;
* the first right-hand side of a 3D scene on the compiled engine (2000
  particles, cubic spline, Monaghan viscosity, adaptive h): numba's
  import, the generated module, the neighbour search, the density and
  force loops -- compiled (cold) or loaded from the cache (warm);
* the first right-hand side with self-gravity added (softening grad-h pass
  and the compiled direct sum);
* the first call of the tree (``TreeGravity``);
* a second right-hand side of the gravity scene, for scale.

The shock tube at its default size stays on the numpy path and pays none
of this (tests/test_no_gravity.py checks that it never imports numba).
"""
from __future__ import annotations

import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CHILD = r"""
import json, sys, time
t0 = time.perf_counter()
import numpy as np
import sphkit
from sphkit import AdaptiveH, CubicSpline, IdealGas, MonaghanViscosity, Particles, Simulation
t_import = time.perf_counter() - t0
rng = np.random.default_rng(1)
n = 2000
x = rng.normal(size=(n, 3)) * 0.4
p = Particles(x=x, v=np.zeros((n, 3)), m=np.full(n, 1 / n), u=np.full(n, 0.05),
              h=np.full(n, 0.1))
def sim(gravity):
    return Simulation(particles=p, kernel=CubicSpline(3), eos=IdealGas(5 / 3),
                      viscosity=MonaghanViscosity(), smoothing=AdaptiveH(), gravity=gravity,
                      engine="compiled")
def first(s):
    t = time.perf_counter(); s.refresh(); return time.perf_counter() - t
out = {"import sphkit": t_import}
out["first rhs, hydro"] = first(sim(None))
from sphkit.gravity import DirectGravity
g = sim(DirectGravity())
out["first rhs, hydro + direct gravity"] = first(g)
from sphkit.gravity.tree import TreeGravity
t = time.perf_counter(); TreeGravity().accelerations(p.x, p.m, p.h)
out["first tree call"] = time.perf_counter() - t
out["second rhs, hydro + direct gravity"] = first(g)
print(json.dumps(out))
"""


def run(env):
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", CHILD], env=env, capture_output=True,
                          text=True, cwd=str(ROOT))
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(proc.stderr)
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    out["whole process"] = wall
    return out


def main():
    import numba
    cache = Path(tempfile.mkdtemp(prefix="sphkit-startup-"))
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache / "numba"), SPHKIT_CACHE=str(cache),
               PYTHONPATH=str(ROOT) + os.pathsep + str(ROOT / "plugins"))
    rows = []
    try:
        for label in ("cold", "warm", "warm"):
            if label == "cold":
                shutil.rmtree(cache, ignore_errors=True)
                cache.mkdir()
            rows.append((label, run(env)))
    finally:
        shutil.rmtree(cache, ignore_errors=True)
    print("# bench_startup: first-call costs of the compiled paths [s]")
    print(f"python {platform.python_version()}, numba {numba.__version__}, {os.cpu_count()} CPUs, "
          f"load {os.getloadavg()[0]:.2f}, {time.strftime('%Y-%m-%d %H:%M')}\n")
    keys = list(rows[0][1])
    print("| stage | " + " | ".join(label for label, _ in rows) + " |")
    print("|---|" + "---:|" * len(rows))
    for k in keys:
        print(f"| {k} | " + " | ".join(f"{r[k]:.2f}" for _, r in rows) + " |")


if __name__ == "__main__":
    main()
