"""The default shock tube: sphkit against the course report's method, same run.

Usage::

    python benchmarks/bench_course_method.py            # ~30 s: the table and the paired ratio
    python benchmarks/bench_course_method.py --loops    # also a plain-Python double loop (~20 s)

The course report integrated its tube with an O(N^2) numpy program: every
pair of particles at once as N x N arrays built by broadcasting, a cubic
spline, Monaghan's viscosity and RK4. This script runs that method
(``rhs_numpy``) on exactly the particles of ``sphkit run shock-tube``
(320 + 80 moving, 40 fixed buffers, h = 0.015, cubic spline, Monaghan
viscosity with alpha = beta = 1 and eps = 0.01, ideal gas gamma = 1.4, RK4
with dt = 0.005 for 40 steps to t = 0.2), with the same equations as
sphkit's constant-h scheme (summation density with the self term,
symmetric pressure and viscous terms, du/dt from p_i/rho_i^2 + Pi/2), in
the same invocation as sphkit's scenario on both of its paths
(``engine="numpy"``, which ``auto`` takes at this size, and
``engine="compiled"``, caches warm). Run time is the integration alone
(set-up excluded) for every row; the table gives each method's time, how
many times faster sphkit's default run is, and the largest difference of
the final density from sphkit's, which shows that every row computed the
same tube.

This VM's speed drifts by up to 2x within minutes, so the ratio of two runs
a minute apart is partly the drift. The course method therefore also runs
in blocks of its steps, each block followed by one default sphkit run
(``--pairs``, default 10); the "paired" line gives the median and range of
block time (scaled to the whole run) over the run that followed it.

``--loops`` adds the same method written as a double loop in plain Python,
which is not what the course report did (it is ~3x slower than its numpy
arrays), for comparison with older figures.
"""
from __future__ import annotations

import argparse
import math
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "plugins"))

from sphkit import Simulation, get_scenario  # noqa: E402

GAMMA, ALPHA, BETA, EPS = 1.4, 1.0, 1.0, 0.01


def w_dw(r, h):
    """Cubic spline in 1D (Liu & Liu form): W and dW/dr, scalars."""
    q = r / h
    if q < 1.0:
        return (2.0 / 3.0 - q * q + 0.5 * q ** 3) / h, (-2.0 * q + 1.5 * q * q) / (h * h)
    if q < 2.0:
        return (2.0 - q) ** 3 / 6.0 / h, -0.5 * (2.0 - q) ** 2 / (h * h)
    return 0.0, 0.0


def rhs_loops(x, v, u, m, h, fixed):
    n = len(x)
    rho = [m[i] * w_dw(0.0, h)[0] for i in range(n)]
    for i in range(n):
        for j in range(i + 1, n):
            w, _ = w_dw(abs(x[i] - x[j]), h)
            rho[i] += m[j] * w
            rho[j] += m[i] * w
    p = [(GAMMA - 1.0) * rho[i] * u[i] for i in range(n)]
    c = [math.sqrt(GAMMA * (GAMMA - 1.0) * max(u[i], 0.0)) for i in range(n)]
    a = [0.0] * n
    du = [0.0] * n
    for i in range(n):
        for j in range(i + 1, n):
            dx = x[i] - x[j]
            r = abs(dx)
            if r >= 2.0 * h:
                continue
            _, g = w_dw(r, h)
            e = dx / r if r > 0 else 0.0
            vr = (v[i] - v[j]) * dx
            mu = min(h * vr / (dx * dx + EPS * h * h), 0.0)
            cij = 0.5 * (c[i] + c[j])
            pi = (-ALPHA * cij * mu + BETA * mu * mu) / (0.5 * (rho[i] + rho[j]))
            Ai, Aj = p[i] / rho[i] ** 2, p[j] / rho[j] ** 2
            F = (Ai + Aj + pi) * g
            a[i] -= m[j] * F * e
            a[j] += m[i] * F * e
            ve = (v[i] - v[j]) * e
            du[i] += m[j] * (Ai + 0.5 * pi) * g * ve
            du[j] += m[i] * (Aj + 0.5 * pi) * g * ve
    for i in range(n):
        if fixed[i]:
            a[i] = du[i] = 0.0
    return a, du, rho


def rhs_numpy(x, v, u, m, h, fixed):
    dx = x[:, None] - x[None, :]
    r = np.abs(dx)
    q = r / h
    w = np.where(q < 1, (2 / 3 - q * q + 0.5 * q ** 3) / h,
                 np.where(q < 2, (2 - np.minimum(q, 2)) ** 3 / 6 / h, 0.0))
    g = np.where(q < 1, (-2 * q + 1.5 * q * q) / h ** 2,
                 np.where(q < 2, -0.5 * (2 - np.minimum(q, 2)) ** 2 / h ** 2, 0.0))
    rho = w @ m
    p = (GAMMA - 1) * rho * u
    c = np.sqrt(GAMMA * (GAMMA - 1) * np.maximum(u, 0))
    with np.errstate(invalid="ignore", divide="ignore"):
        e = np.where(r > 0, dx / r, 0.0)
    vij = v[:, None] - v[None, :]
    mu = np.minimum(h * vij * dx / (dx * dx + EPS * h * h), 0.0)
    cij = 0.5 * (c[:, None] + c[None, :])
    pi = (-ALPHA * cij * mu + BETA * mu * mu) / (0.5 * (rho[:, None] + rho[None, :]))
    A = p / rho ** 2
    F = (A[:, None] + A[None, :] + pi) * g
    a = -(F * e) @ m
    du = ((A[:, None] + 0.5 * pi) * g * vij * e) @ m
    a[fixed] = 0.0
    du[fixed] = 0.0
    return a, du, rho


def rk4(rhs, x, v, u, m, h, fixed, dt, steps, lists, block=0, between=None):
    """The course method's RK4; with ``block``, ``between()`` is called after
    every ``block`` steps, outside the timed blocks, whose times are returned."""
    conv = (lambda a: list(map(float, a))) if lists else np.asarray
    x, v, u = conv(x), conv(v), conv(u)

    def f(x, v, u):
        a, du, rho = rhs(x, v, u, m, h, fixed)
        return np.asarray(v, float), np.asarray(a, float), np.asarray(du, float), rho

    X, V, U = (np.asarray(z, float) for z in (x, v, u))
    blocks, t0 = [], time.perf_counter()
    for step in range(steps):
        k1 = f(conv(X), conv(V), conv(U))
        s2 = (X + 0.5 * dt * k1[0], V + 0.5 * dt * k1[1], U + 0.5 * dt * k1[2])
        k2 = f(*(conv(z) for z in s2))
        s3 = (X + 0.5 * dt * k2[0], V + 0.5 * dt * k2[1], U + 0.5 * dt * k2[2])
        k3 = f(*(conv(z) for z in s3))
        s4 = (X + dt * k3[0], V + dt * k3[1], U + dt * k3[2])
        k4 = f(*(conv(z) for z in s4))
        X = X + dt / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        V = V + dt / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        U = U + dt / 6 * (k1[2] + 2 * k2[2] + 2 * k3[2] + k4[2])
        if block and ((step + 1) % block == 0 or step + 1 == steps):
            blocks.append(time.perf_counter() - t0)
            if between is not None:
                between()
            t0 = time.perf_counter()
    rho = np.asarray(rhs(conv(X), conv(V), conv(U), m, h, fixed)[2], float)
    return X, rho, blocks


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--loops", action="store_true",
                    help="also the method as a plain-Python double loop (not the course's)")
    ap.add_argument("--reps", type=int, default=3, help="best of this many sphkit runs")
    ap.add_argument("--pairs", type=int, default=10,
                    help="default runs interleaved with the course method's steps (the paired ratio)")
    args = ap.parse_args(argv)

    sc = get_scenario("shock-tube")
    params = sc.resolve({})
    base = sc.build(params)
    p0 = base.particles
    x, v, u, m = p0.x[:, 0].copy(), p0.v[:, 0].copy(), p0.u.copy(), p0.m.copy()
    h = float(p0.h[0])
    assert np.all(p0.h == h)
    fixed = p0.fixed.copy()
    dt, steps = params["dt"], int(round(params["t_end"] / params["dt"]))

    def one_run(engine):
        sim = Simulation(particles=p0, kernel=base.kernel, eos=base.eos,
                         viscosity=base.viscosity, integrator=base.integrator,
                         smoothing=base.smoothing, timestep=base.timestep, engine=engine)
        rep = sim.run(params["t_end"])
        return rep.wall_time, sim.particles.rho.copy(), rep.rhs_evals

    def sphkit_run(engine):
        best, rho = np.inf, None
        for _ in range(args.reps):
            t, rho, evals = one_run(engine)
            best = min(best, t)
        return best, rho, evals

    # the compiled engine's cache is warmed by one untimed run
    Simulation(particles=p0, kernel=base.kernel, eos=base.eos, viscosity=base.viscosity,
               integrator=base.integrator, engine="compiled").run(dt)
    rows = []
    t_np, rho_ref, evals = sphkit_run("numpy")
    rows.append(("sphkit, engine numpy (the default, auto)", t_np, rho_ref))
    t_c, rho_c, _ = sphkit_run("compiled")
    rows.append(("sphkit, engine compiled", t_c, rho_c))
    # the course report's method; a default sphkit run follows every block of
    # its steps, and each block (scaled to the whole run) is set against it
    block = max(1, steps // args.pairs)
    runs = []
    _, rho, blocks = rk4(rhs_numpy, x, v, u, m, h, fixed, dt, steps, lists=False,
                         block=block, between=lambda: runs.append(one_run("numpy")[0]))
    t_course = sum(blocks)
    rows.append(("course report's method: numpy N x N broadcasting, RK4", t_course, rho))
    nsteps = [block] * (len(blocks) - 1) + [steps - block * (len(blocks) - 1)]
    paired = [b * steps / k / t for b, k, t in zip(blocks, nsteps, runs)]
    if args.loops:
        t0 = time.perf_counter()
        _, rho, _ = rk4(rhs_loops, x, v, u, m, h, fixed, dt, steps, lists=True)
        rows.append(("the same as a plain-Python double loop (not the course's)",
                     time.perf_counter() - t0, rho))

    import numba
    print("# bench_course_method: `sphkit run shock-tube` against the course report's method")
    print(f"python {platform.python_version()}, numpy {np.__version__}, numba {numba.__version__}, "
          f"{os.cpu_count()} CPUs, load {os.getloadavg()[0]:.2f}, {time.strftime('%Y-%m-%d %H:%M')}")
    print(f"N = {p0.n} ({int(fixed.sum())} fixed), RK4 dt = {dt}, {steps} steps, "
          f"{evals} rhs evaluations by sphkit\n")
    print("| method | run s | course method's time / this | max abs diff of final rho vs sphkit |")
    print("|---|---:|---:|---:|")
    for name, t, rho in rows:
        print(f"| {name} | {t:.4g} | {t_course / t:.3g} | {np.max(np.abs(rho - rho_ref)):.2e} |")
    q = np.percentile(paired, [0, 50, 100])
    print(f"\npaired: the course method against the default run (numpy path) that follows "
          f"each block of {block} of its steps, {len(paired)} pairs: the default run is "
          f"{q[1]:.3g}x faster (median; range {q[0]:.3g}-{q[2]:.3g}x)")


if __name__ == "__main__":
    main()
