"""PySPH's examples beside sphkit's scenes on the standard hydro tests, measured alike.

Usage::

    python benchmarks/bench_pysph_hydro.py --pysph-python /tmp/pysph-venv/bin/python
    python benchmarks/bench_pysph_hydro.py --only kh --schemes cullen-dehnen --pysph-schemes mpm
    python benchmarks/bench_pysph_hydro.py --only noh --noh-n 50 --noh-t 0.4 --json noh.json

Every test runs PySPH's own example (the module shipped inside the installed
``pysph`` package, run as a subprocess of ``--pysph-python``; nothing of
PySPH is copied here) and sphkit's scene on the same set-up, one after the
other in this invocation, and measures both codes' outputs with the same
sphkit functions. Without a PySPH interpreter the script says so and exits
0 (it is not a CI test).

Tests (``--only`` picks some):

* **noh** -- ``pysph.examples.gas_dynamics.noh`` (1.0b2: a square lattice of
  100 x 100 in [-1, 1]^2, v_r = -1, gamma = 5/3, t = 0.6) beside ``sphkit
  run noh`` (a disc of radius 1 cut from the same lattice, 100 across: the
  same spacing 0.02 and mass 4e-4). ``--noh-n`` other than 100 sets the
  example's module constants ``nx, ny, dx, dxb2, h0, m0`` and scales its
  fixed step 1e-3 as 100/n. Measure: ``NohPlateau.measure`` of the noh
  scene (its check ``noh-plateau``) on each code's final particles: the
  mean density over 0.4 r_s < r < r_s - 2 s h_s over 16, and the wall
  heating (density and internal energy within 0.4 r_s over 16 and 1/2).
* **kh** -- ``kelvin_helmholtz_instability`` (McNally et al.'s smooth
  contrast-2 layers, as sphkit's scene) with ``nx`` set after its
  ``initialize()`` to ``--kh-n``, to the scene's ``t_end``, with output at
  the scene's own output times (``Solver.set_output_at_times``), beside
  ``sphkit run kelvin-helmholtz --set n=N``. Measure: the mode amplitude
  ``mode_amplitude(x, v, m/rho)`` at every output, fitted by the scene's
  check ``KHGrowth`` (the slope of ln M from t = 0.25 to the first output
  above 10 x the seed) over the scene's linear rate; the smallest M over the
  seed.
* **acoustic** -- ``acoustic_wave`` with ``--nparticles N``, its state set
  after ``initialize()`` to the scene's (gamma = 5/3, rho0 = 1, P0 = 1/gamma,
  relative amplitude 1e-3, ``periods`` periods), beside ``sphkit run
  acoustic-wave``. Measure: ``SoundAmplitude.measure`` (the velocity's
  Fourier mode at the end over the start's, and its phase lag).

Schemes: ``--schemes`` for sphkit's ``scheme`` parameter (default
monaghan, cullen-dehnen, sphenix), ``--pysph-schemes`` for the example's
``--scheme`` (default: the ones listed in ``PYSPH_SCHEMES`` per test, each
example's own default among them; ``mpm:fixed-dt`` is mpm with
``--no-adaptive-timestep``, i.e. the example's fixed step: in the Noh
example mpm's adaptive step of the cold gas at t = 0 is the whole run).
Each PySPH scheme runs with the parameters its example gives it (kernel,
h factor, switches, fixed or adaptive step); ``--pysph-kernel`` overrides
the kernel.

Both codes run serially: PySPH ``--no-openmp``, sphkit ``--threads 1``
(``--threads`` changes both). Before each measured run, each configuration
runs once as a warm-up, so that the measured run finds its compiled code
cached: PySPH with ``--max-steps 1`` (it generates and compiles all its
kernels in its set-up, in ``$HOME/.pysph``; HOME is ``--pysph-home``),
sphkit's scene at n = 32 to the same end time (numba compiles each loop at
its first call, and some, like the neighbour-list rebuild, are first called
late in a run; the wave: half a period, it runs on numpy at 64 particles).

Columns: N (particles; PySPH's ghosts left out), steps (each code's count
of accepted steps), run s (each code's own timer of its time loop: PySPH's
"Run took", sphkit's ``RunReport.wall_time``), wall s and cpu s (the whole
measured process: wall clock, user + system CPU; it includes the start,
the set-up and the outputs, e.g. sphkit's linear-rate solve for the KH
check, a few seconds), the measures, and the 1-minute load average at the
row's start. The scheme cell names the kernel each run used (PySPH's from
its log).
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import re
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_pysph_3d import pysph_versions  # noqa: E402  (the same versions line)

DEFAULT_PYSPH_PYTHON = "/tmp/pysph-venv/bin/python"
DEFAULT_PYSPH_HOME = "/tmp/pysph-bench-home"
SCHEMES = ("monaghan", "cullen-dehnen", "sphenix")
#: PySPH schemes per test: mpm (GasDScheme, its evolved alpha1/alpha2 switches) and
#: each example's default (crksph for Noh and KH, gsph for the wave)
PYSPH_SCHEMES = {"noh": ("mpm", "mpm:fixed-dt", "crksph"), "kh": ("mpm", "crksph"),
                 "acoustic": ("mpm", "gsph")}
#: ``SCHEME:VARIANT``: the example's scheme with these options added
VARIANTS = {"fixed-dt": ["--no-adaptive-timestep"]}
EXAMPLES = "pysph.examples.gas_dynamics."
SCENES = {"noh": "noh", "kh": "kelvin-helmholtz", "acoustic": "acoustic-wave"}

#: run in the PySPH interpreter: the example's Application, its module constants and
#: attributes set from the JSON in argv[1], output at the given times
DRIVER = r"""
import importlib, json, sys
cfg = json.loads(sys.argv[1])
mod = importlib.import_module(cfg["module"])
for k, v in cfg.get("constants", {}).items():
    setattr(mod, k, v)
App = getattr(mod, cfg["app"])

class Driven(App):
    def initialize(self):
        super().initialize()
        for k, v in cfg.get("attrs", {}).items():
            setattr(self, k, v)

app = Driven(fname=cfg["fname"])
app.setup(cfg["argv"])
if cfg.get("output_at_times"):
    app.solver.set_output_at_times(cfg["output_at_times"])
app.solve()
"""

#: run in the PySPH interpreter: every output file of a run, read with
#: pysph.solver.utils.load, saved as plain arrays "I__ARRAY__PROP" (and t, count)
CONVERT = r"""
import sys, numpy
from pysph.solver.utils import get_files, load
outdir, fname, dest = sys.argv[1:4]
props = ("x", "y", "z", "u", "v", "w", "m", "rho", "e", "h", "tag")
out, ts, counts = {}, [], []
for i, f in enumerate(get_files(outdir, fname)):
    d = load(f)
    ts.append(float(d["solver_data"]["t"]))
    counts.append(int(d["solver_data"]["count"]))
    for name, pa in d["arrays"].items():
        for k in props:
            if k in pa.properties:
                out["%d__%s__%s" % (i, name, k)] = numpy.array(pa.get(k), copy=True)
numpy.savez(dest, t=numpy.array(ts), count=numpy.array(counts), **out)
"""


def loadavg() -> float:
    try:
        return os.getloadavg()[0]
    except OSError:
        return float("nan")


# ------------------------------------------------------------------ PySPH output
def pysph_frames(data, dim: int) -> tuple[list[float], list[int], list[dict]]:
    """``(times, step counts, frames)`` from PySPH outputs saved as plain arrays.

    ``data`` maps ``"t"`` and ``"count"`` (one entry per output file) and
    ``"I__ARRAY__PROP"`` to the property PROP of the particle array ARRAY in
    output I (as ``CONVERT`` writes them from ``pysph.solver.utils.load``).
    Each frame holds sphkit's names: ``x`` and ``v`` as (N, dim) from PySPH's
    ``x, y, z`` and ``u, v, w`` (PySPH's ``u`` is a velocity), ``u`` the
    internal energy from ``e``, and ``m``, ``rho``, ``h``; the particles of
    all arrays together, ghosts (``tag != 0``) left out."""
    times = [float(t) for t in np.asarray(data["t"]).ravel()]
    counts = [int(c) for c in np.asarray(data["count"]).ravel()]
    per = {}
    for key in data.keys():
        parts = key.split("__")
        if len(parts) == 3:
            per.setdefault(int(parts[0]), {}).setdefault(parts[1], {})[parts[2]] = \
                np.asarray(data[key])
    frames = []
    for i in range(len(times)):
        cols = {k: [] for k in ("x", "v", "u", "m", "rho", "h")}
        for name in sorted(per.get(i, {})):
            a = per[i][name]
            n = len(a["x"])
            real = np.asarray(a["tag"]) == 0 if "tag" in a else np.ones(n, bool)
            zero = np.zeros(n)
            cols["x"].append(np.stack([a.get(k, zero) for k in ("x", "y", "z")[:dim]],
                                      axis=1)[real])
            cols["v"].append(np.stack([a.get(k, zero) for k in ("u", "v", "w")[:dim]],
                                      axis=1)[real])
            for mine, theirs in (("u", "e"), ("m", "m"), ("rho", "rho"), ("h", "h")):
                cols[mine].append(np.asarray(a.get(theirs, np.full(n, np.nan)))[real])
        frames.append({k: (np.concatenate(v) if v else np.empty((0, dim) if k in "xv"
                                                                 else 0))
                       for k, v in cols.items()})
    return times, counts, frames


def snap_times(times, wanted, tol: float = 1e-6) -> list[float]:
    """Each time within ``tol`` of a ``wanted`` one set to it.

    PySPH's time is a running sum of its steps, so an output asked for at
    t = 0.25 may be written at 0.2499999999999918; the scenes' checks compare
    times with their bounds (KH's fit starts at t >= 0.25), so the output
    times are snapped to the requested ones before measuring."""
    wanted = np.asarray(list(wanted), float)
    out = []
    for t in times:
        d = np.abs(wanted - t) if wanted.size else np.array([np.inf])
        out.append(float(wanted[d.argmin()]) if d.min() <= tol else float(t))
    return out


def _parse_pysph_log(outdir: Path) -> tuple[float | None, float | None, str | None]:
    """``(setup s, run s, kernel)``: PySPH's "Setup took", "Run took" and the
    kernel's class from its log."""
    setup = run = kernel = None
    for log in outdir.glob("*.log"):
        txt = log.read_text(errors="replace")
        m = re.findall(r"Setup took: ([0-9.eE+-]+) secs", txt)
        setup = float(m[-1]) if m else setup
        m = re.findall(r"Run took: ([0-9.eE+-]+) secs", txt)
        run = float(m[-1]) if m else run
        m = re.findall(r"Using kernel:\s*\n-+\n\s*(\w+)\(", txt)
        kernel = m[-1] if m else kernel
    return setup, run, kernel


def _timed(cmd, env=None, timeout=None) -> dict:
    """Run ``cmd``; its wall and CPU seconds (children's rusage) and output."""
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    try:
        p = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=timeout)
        rc, out = p.returncode, p.stdout + p.stderr
    except subprocess.TimeoutExpired as e:
        rc = f"timeout>{timeout:g}s"
        out = e.stdout.decode(errors="replace") if isinstance(e.stdout, bytes) else \
            (e.stdout or "")
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
    return {"rc": rc, "wall": wall, "cpu": cpu, "out": out}


def run_pysph(a, test: str, scheme: str, cfg: dict, dim: int, work: Path) -> dict:
    """Warm-up (one step), then the measured run of one example; its frames."""
    env = dict(os.environ, HOME=str(a.pysph_home), OMP_NUM_THREADS=str(a.threads))
    omp = ["--openmp"] if a.threads > 1 else ["--no-openmp"]
    kern = ["--kernel", a.pysph_kernel] if a.pysph_kernel else []
    out = work / f"pysph-{test}-{scheme.replace(':', '-')}"
    name, _, variant = scheme.partition(":")
    if variant and variant not in VARIANTS:
        raise SystemExit(f"bench_pysph_hydro: {scheme}: unknown variant {variant!r} "
                         f"(known: {', '.join(VARIANTS)})")
    base = ["--scheme", name, "-q", "--pfreq", "1000000000"] + omp + kern + cfg["argv"] \
        + VARIANTS.get(variant, [])
    warm = dict(cfg, argv=base + ["-d", str(out) + "-warm", "--max-steps", "1",
                                   "--disable-output"], output_at_times=None)
    w = _timed([a.pysph_python, "-c", DRIVER, json.dumps(warm)], env, a.timeout)
    row = {"code": "PySPH", "scheme": scheme, "warmup_wall": w["wall"], "load": loadavg()}
    if w["rc"] != 0:
        return {**row, "failed": f"warm-up rc={w['rc']}", "tail": w["out"][-2000:]}
    run = dict(cfg, argv=base + ["-d", str(out)])
    r = _timed([a.pysph_python, "-c", DRIVER, json.dumps(run)], env, a.timeout)
    setup, loop, kernel = _parse_pysph_log(out)
    row.update(wall=r["wall"], cpu=r["cpu"], setup=setup, run=loop, kernel=kernel)
    if r["rc"] != 0:
        return {**row, "failed": f"rc={r['rc']}", "tail": r["out"][-2000:]}
    dest = out / "frames.npz"
    c = subprocess.run([a.pysph_python, "-c", CONVERT, str(out), cfg["fname"], str(dest)],
                       env=env, capture_output=True, text=True)
    if c.returncode != 0:
        return {**row, "failed": "reading its output failed", "tail": c.stderr[-2000:]}
    with np.load(dest) as data:
        times, counts, frames = pysph_frames(data, dim)
    times = snap_times(times, [0.0] + list(cfg.get("output_at_times") or []))
    row.update(N=len(frames[-1]["m"]), steps=counts[-1], t_final=times[-1])
    return {**row, "times": times, "frames": frames}


# ------------------------------------------------------------------ sphkit
SPHKIT = "import sys; from sphkit.cli import main; sys.exit(main())"


def _sets(d: dict) -> list[str]:
    return [s for k, v in d.items() for s in ("--set", f"{k}={v}")]


def run_sphkit(a, scene: str, sets: dict, warm_sets: dict, dim: int, work: Path) -> dict:
    from sphkit.observers import Recorder

    out = work / f"sphkit-{scene}-{sets['scheme']}"
    common = ["run", scene, "--no-progress", "--no-figures", "--allow-suspect",
              "--threads", str(a.threads)]
    w = _timed([sys.executable, "-c", SPHKIT] + common + _sets({**sets, **warm_sets})
               + ["--out", str(out) + "-warm"], timeout=a.timeout)
    row = {"code": "sphkit", "scheme": sets["scheme"], "warmup_wall": w["wall"],
           "load": loadavg()}
    if w["rc"] != 0:
        return {**row, "failed": f"warm-up rc={w['rc']}", "tail": w["out"][-2000:]}
    r = _timed([sys.executable, "-c", SPHKIT] + common + _sets(sets) + ["--out", str(out)],
               timeout=a.timeout)
    row.update(wall=r["wall"], cpu=r["cpu"])
    if r["rc"] != 0:
        return {**row, "failed": f"rc={r['rc']}", "tail": r["out"][-2000:]}
    rep = json.loads((out / "report.json").read_text())
    rec = Recorder.from_snapshots(out / "snapshot.pvd", dim)
    row.update(N=rep["n_particles"], steps=rep["steps"], run=rep["wall_time"],
               t_final=rec.times[-1], status=rep["status"],
               own_check={c["name"]: c.get("value") for c in rep.get("checks", [])})
    return {**row, "times": rec.times, "frames": rec.frames}


# ------------------------------------------------------------------ measures
def _sim(frame: dict, t: float, kernel=None) -> SimpleNamespace:
    """What the scenes' checks read of a Simulation, from one output frame."""
    return SimpleNamespace(particles=SimpleNamespace(**frame), t=float(t), kernel=kernel)


def measure_noh(params: dict, times, frames) -> dict:
    from sphkit import get_kernel
    from sphkit.scenarios import get_scenario
    from sphkit_hydro.noh import NohPlateau

    check = NohPlateau(get_scenario("noh"), params)
    kernel = get_kernel(params["kernel"], params["dim"])
    plateau, count, c_rho, c_u, rs = check.measure(_sim(frames[-1], times[-1], kernel))
    return {"plateau": plateau, "plateau_count": count, "centre_rho": c_rho,
            "centre_u": c_u, "r_s": rs}


def measure_kh(params: dict, times, frames) -> dict:
    from sphkit.analysis.kelvin_helmholtz import mode_amplitude
    from sphkit.scenarios import get_scenario
    from sphkit_hydro.kelvin_helmholtz import KHGrowth

    sigma = get_scenario("kelvin-helmholtz").growth_rate(params)
    check = KHGrowth(sigma, params["seed_amplitude"])
    check.rows = [(float(t), mode_amplitude(f["x"], f["v"], f["m"] / f["rho"]))
                  for t, f in zip(times, frames)]
    res = check.evaluate(None, None)
    win = check.window()
    m = [r[1] for r in check.rows]
    return {"growth_ratio": res.value, "sigma": sigma, "m_min_seed":
            min(m) / params["seed_amplitude"], "m_end": m[-1],
            "window": [win[0][0], win[-1][0]] if win else None,
            "amplitudes": check.rows}


def measure_acoustic(params: dict, times, frames) -> dict:
    from sphkit_hydro.soundwave import SoundAmplitude

    check = SoundAmplitude(params)
    check.start(_sim(frames[0], times[0]))
    _, ratio, phase = check.measure(_sim(frames[-1], times[-1]))
    return {"amplitude": ratio, "phase": phase}


# ------------------------------------------------------------------ tests
def setups(a) -> dict:
    """Per test: the sphkit scene's overrides, its warm-up's, the PySPH driver's set-up."""
    kh_t = a.kh_t
    kh_times = [kh_t * (i + 1) / a.kh_outputs for i in range(a.kh_outputs)]
    noh_consts = {}
    noh_argv = ["--tf", repr(a.noh_t)]
    if a.noh_n != 100:          # the example's lattice is 100 across [-1, 1]
        dx = 2.0 / a.noh_n
        noh_consts = {"nx": a.noh_n, "ny": a.noh_n, "dx": dx, "dxb2": dx / 2,
                      "h0": 1.5 * dx, "m0": dx * dx, "tf": a.noh_t}
        noh_argv += ["--timestep", repr(1e-3 * 100 / a.noh_n)]
    g = 5.0 / 3.0
    return {
        "noh": dict(sets={"n": a.noh_n, "t_end": a.noh_t}, warm={"n": 32},
                    pysph={"module": EXAMPLES + "noh", "app": "NohImplosion",
                           "fname": "noh", "constants": noh_consts, "argv": noh_argv,
                           "output_at_times": [a.noh_t]}, dim=2, measure=measure_noh),
        "kh": dict(sets={"n": a.kh_n, "t_end": kh_t, "n_outputs": a.kh_outputs},
                   warm={"n": 32, "n_outputs": 10},
                   pysph={"module": EXAMPLES + "kelvin_helmholtz_instability",
                          "app": "KHInstability", "fname": "kh",
                          "attrs": {"nx": a.kh_n, "dx": 1.0 / a.kh_n, "dy": 1.0 / a.kh_n},
                          "argv": ["--tf", repr(kh_t)], "output_at_times": kh_times},
                   dim=2, measure=measure_kh),
        "acoustic": dict(sets={"n": a.wave_n, "periods": a.wave_periods},
                         warm={"periods": 0.5, "n_outputs": 1},
                         pysph={"module": EXAMPLES + "acoustic_wave", "app": "AcousticWave",
                                "fname": "acoustic",
                                "attrs": {"gamma": g, "rho_0": 1.0, "p_0": 1.0 / g,
                                          "c_0": 1.0, "delta_rho": 1e-3,
                                          "tf": float(a.wave_periods)},
                                "argv": ["--nparticles", str(a.wave_n),
                                         "--tf", repr(float(a.wave_periods))],
                                "output_at_times": [float(a.wave_periods)]},
                         dim=1, measure=measure_acoustic),
    }


COLUMNS = {
    "noh": ("plateau / 16", "centre rho / 16, u / 0.5"),
    "kh": ("growth / linear rate", "smallest M / seed; M at the end"),
    "acoustic": ("amplitude / start's", "phase lag (rad)"),
}


def _g(v, f="{:.3g}"):
    return "-" if v is None or (isinstance(v, float) and v != v) else f.format(v)


def cells(test: str, r: dict) -> tuple[str, str]:
    if test == "noh":
        return _g(r.get("plateau"), "{:.3f}"), \
            f"{_g(r.get('centre_rho'), '{:.2f}')}, {_g(r.get('centre_u'), '{:.2f}')}"
    if test == "kh":
        return _g(r.get("growth_ratio"), "{:.2f}"), \
            f"{_g(r.get('m_min_seed'), '{:.2f}')}; {_g(r.get('m_end'))}"
    return _g(r.get("amplitude"), "{:.4f}"), _g(r.get("phase"), "{:.3f}")


def print_row(test: str, r: dict) -> None:
    if r.get("failed"):
        print(f"| {r['code']} | {r['scheme']} | FAILED ({r['failed']}) | | | | | | | "
              f"{_g(r.get('load'), '{:.2f}')} |", flush=True)
        return
    m1, m2 = cells(test, r)
    scheme = r["scheme"] + (f" ({r['kernel']})" if r.get("kernel") else "")
    print(f"| {r['code']} | {scheme} | {r['N']} | {r.get('steps', '-')} | "
          f"{_g(r.get('run'), '{:.1f}')} | {r['wall']:.1f} | {r['cpu']:.1f} | {m1} | {m2} | "
          f"{r['load']:.2f} |", flush=True)


def bench_test(a, test: str, work: Path) -> list[dict]:
    from sphkit.scenarios import get_scenario

    s = setups(a)[test]
    scene = SCENES[test]
    print(f"\n**{test}** (sphkit `{scene}` " + " ".join(f"{k}={v}" for k, v in
                                                       s["sets"].items()) + ")\n")
    c1, c2 = COLUMNS[test]
    print(f"| code | scheme | N | steps | run s | wall s | cpu s | {c1} | {c2} | load |")
    print("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|", flush=True)
    rows = []

    def record(code, scheme, params, r):
        """Measure a finished run with the scene's own check (or say why it
        failed), then keep and print its row."""
        if not r.get("failed"):
            r.update(s["measure"](params, r.pop("times"), r.pop("frames")))
        else:
            sys.stderr.write(f"{code} {test} {scheme} failed ({r['failed']}):\n{r['tail']}\n")
        rows.append({"test": test, **r})
        print_row(test, r)

    for scheme in (PYSPH_SCHEMES[test] if a.pysph_schemes is None else a.pysph_schemes):
        params = get_scenario(scene).resolve({**s["sets"], "scheme": "monaghan"})
        record("PySPH", scheme, params, run_pysph(a, test, scheme, s["pysph"], s["dim"], work))
    for scheme in a.schemes:
        sets = {**s["sets"], "scheme": scheme}
        params = get_scenario(scene).resolve(sets)
        r = run_sphkit(a, scene, sets, s["warm"], s["dim"], work)
        r["kernel"] = params["kernel"]
        record("sphkit", scheme, params, r)
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--pysph-python", default=DEFAULT_PYSPH_PYTHON,
                    help=f"python of the venv PySPH is installed in ({DEFAULT_PYSPH_PYTHON})")
    ap.add_argument("--pysph-home", default=DEFAULT_PYSPH_HOME,
                    help="HOME for the PySPH runs: its compiled-code cache (%(default)s)")
    ap.add_argument("--only", nargs="+", choices=tuple(SCENES), default=tuple(SCENES))
    ap.add_argument("--schemes", nargs="*", default=list(SCHEMES),
                    help="sphkit schemes (default: %(default)s; none: PySPH only)")
    ap.add_argument("--pysph-schemes", nargs="*", default=None,
                    help="PySPH schemes for every test (default per test: "
                         + "; ".join(f"{k} {' '.join(v)}" for k, v in PYSPH_SCHEMES.items())
                         + ")")
    ap.add_argument("--pysph-kernel", default=None,
                    help="PySPH --kernel (e.g. QuinticSpline; default: the example's)")
    ap.add_argument("--noh-n", type=int, default=100, help="Noh: lattice points across [-1, 1]")
    ap.add_argument("--noh-t", type=float, default=0.6, help="Noh: end time")
    ap.add_argument("--kh-n", type=int, default=64, help="KH: particles per side")
    ap.add_argument("--kh-t", type=float, default=1.5, help="KH: end time")
    ap.add_argument("--kh-outputs", type=int, default=30, help="KH: output times")
    ap.add_argument("--wave-n", type=int, default=64, help="acoustic: particles per wavelength")
    ap.add_argument("--wave-periods", type=int, default=10, help="acoustic: periods")
    ap.add_argument("--threads", type=int, default=1,
                    help="threads of both codes (1: PySPH --no-openmp)")
    ap.add_argument("--timeout", type=float, default=1200.0,
                    help="seconds before one run is stopped (%(default)s)")
    ap.add_argument("--work", help="folder for the runs (default: a temporary one, removed)")
    ap.add_argument("--json", help="write the rows here")
    a = ap.parse_args(argv)
    py = Path(a.pysph_python)
    if not (py.is_file() and os.access(py, os.X_OK)):
        print(f"bench_pysph_hydro: no PySPH python at {py} (give --pysph-python PATH); "
              "skipped")
        return 0
    versions = pysph_versions(str(py))
    if versions is None:
        print(f"bench_pysph_hydro: {py} cannot import pysph; skipped")
        return 0
    Path(a.pysph_home).mkdir(parents=True, exist_ok=True)
    import sphkit
    work = Path(a.work) if a.work else Path(tempfile.mkdtemp(prefix="bench-pysph-hydro-"))
    work.mkdir(parents=True, exist_ok=True)
    print(f"{versions}; sphkit {sphkit.__version__}, python {platform.python_version()}; "
          f"{os.cpu_count()} cpus, {a.threads} thread(s) each; "
          f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, load {loadavg():.2f}")
    rows = []
    t0 = time.perf_counter()
    try:
        for test in (t for t in SCENES if t in a.only):
            rows += bench_test(a, test, work)
            if a.json:
                Path(a.json).write_text(json.dumps(rows, indent=1, default=str))
    finally:
        if not a.work:
            shutil.rmtree(work, ignore_errors=True)
    print(f"\n{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, load {loadavg():.2f} at "
          f"the end, {time.perf_counter() - t0:.0f} s in all")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
