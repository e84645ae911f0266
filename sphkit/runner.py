"""The run layer: one scenario run, from its parameters to a finished output folder.

What ``sphkit run``, ``sphkit resume``, ``sphkit report`` and every case of
a study (:mod:`sphkit.studies`) go through; :mod:`sphkit.cli` only parses
arguments and calls these functions.

* :func:`run_scenario` resolves and builds a scenario, locks and clears its
  output folder (:class:`sphkit.io.outdir.OutputDir`), writes ``run.json``
  (the resolved parameters, the components, their provenance hash), runs it
  with the snapshot, recorder and progress observers, and writes
  ``report.json``, the analysis and the figures;
* :func:`resume_run` continues a stopped run from ``checkpoint.npz``, and
  refuses one whose ``run.json`` no longer describes the run that wrote the
  checkpoint (:func:`provenance`);
* :func:`report_run` reads a run's report back and redraws its figures;
* :func:`stop_on_signals`: while a run goes, SIGTERM and SIGHUP (what batch
  schedulers send) stop it as Ctrl-C does -- the last sync point is
  checkpointed, the report says ``interrupted``, the lock is released.
"""
from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import logging
import signal
import sys
import threading
from pathlib import Path

from .errors import OutputError, ParameterError, SphkitError

__all__ = ["run_scenario", "resume_run", "report_run", "output_interval",
           "check_output_times", "provenance", "stop_on_signals", "Stopped",
           "CHECKPOINT_MINUTES", "STOP_SIGNALS"]

#: default wall time between mid-run checkpoints of ``sphkit run`` (minutes)
CHECKPOINT_MINUTES = 10.0
#: signals that stop a run as Ctrl-C does (SIGINT raises KeyboardInterrupt itself)
STOP_SIGNALS = tuple(getattr(signal, n) for n in ("SIGTERM", "SIGHUP") if hasattr(signal, n))
_log = logging.getLogger("sphkit")


class Stopped(KeyboardInterrupt):
    """A run stopped by a signal (SIGTERM, SIGHUP): handled exactly like Ctrl-C.

    ``signum`` is the signal's number.
    """

    def __init__(self, signum: int):
        self.signum = int(signum)
        super().__init__(f"stopped by {signal.Signals(self.signum).name}")


@contextlib.contextmanager
def stop_on_signals(signals=STOP_SIGNALS):
    """Within the block, the ``signals`` raise :class:`Stopped` in the main thread.

    The first one raises; later ones are ignored while the run writes its
    checkpoint and report (a scheduler may repeat its SIGTERM). The previous
    handlers are put back at the end. Outside the main thread (a Dask worker's
    task) signal handlers cannot be set and nothing changes.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, frame):
        for s in signals:
            signal.signal(s, signal.SIG_IGN)
        raise Stopped(signum)

    previous = {}
    try:
        for s in signals:
            previous[s] = signal.signal(s, handler)
        yield
    finally:
        for s, h in previous.items():
            signal.signal(s, h)


def provenance(name, params, components) -> dict:
    """What a run is: ``{"sha256", "scenario", "parameters", "components"}``.

    ``sha256`` is the hash of the canonical JSON (sorted keys, no spaces) of
    the scenario's name, its resolved parameters and its components
    (:meth:`Simulation.describe`; the compiled engine's thread count left
    out: results do not depend on it). ``run.json`` holds the hash, the
    checkpoint the whole record (so that a mismatch names its keys).
    """
    from .io.atomic import to_builtin

    components = dict(components or {})
    if isinstance(components.get("engine"), dict):   # results do not depend on threads
        components["engine"] = {k: v for k, v in components["engine"].items()
                                if k != "threads"}
    body = to_builtin({"scenario": name, "parameters": params, "components": components})
    text = json.dumps(body, sort_keys=True, separators=(",", ":"))
    return {"sha256": hashlib.sha256(text.encode()).hexdigest(), **body}


def _provenance_diff(saved: dict, now: dict) -> list[str]:
    """``key (checkpoint A, run.json B)`` for each parameter or component that differs."""
    out = []
    if saved.get("scenario") != now["scenario"]:
        out.append(f"scenario (checkpoint {saved.get('scenario')!r}, run.json "
                   f"{now['scenario']!r})")
    for part in ("parameters", "components"):
        a, b = saved.get(part) or {}, now[part] or {}
        for k in sorted(set(a) | set(b)):
            if a.get(k) != b.get(k):
                label = k if part == "parameters" else f"components.{k}"
                out.append(f"{label} (checkpoint {a.get(k)!r}, run.json {b.get(k)!r})")
    return out


def check_provenance(ck_state, prov: dict, out_dir) -> None:
    """Refuse to resume when the checkpoint was written by another run than ``run.json``'s."""
    saved = ck_state.meta.get("provenance")
    if saved is None:
        _log.warning("sphkit: %s: the checkpoint records no provenance (an older sphkit); "
                     "resuming without checking that run.json describes its run",
                     ck_state.path)
        return
    if saved.get("sha256") == prov["sha256"]:
        return
    diff = _provenance_diff(saved, prov) or ["(the hash only)"]
    raise ParameterError(f"{out_dir}: run.json does not describe the run that wrote the "
                         f"checkpoint; it differs in {'; '.join(diff)}. Resume needs the "
                         "run.json that run wrote; for a new run with these parameters use "
                         f"sphkit run --from {out_dir} --out ANOTHER_DIR")


def _check_components(out_dir, components) -> None:
    """Refuse a ``run.json`` whose components are not those its parameters build
    (an edited file would claim a run that is not the one resumed)."""
    from .checkpoint import comparable

    claimed = _read_json(Path(out_dir) / "run.json", "no readable run.json").get("components")
    now = comparable(components)
    claimed = comparable(claimed) if isinstance(claimed, dict) else claimed
    if claimed != now:
        keys = sorted(k for k in set(now) | set(claimed or {})
                      if (claimed or {}).get(k) != now.get(k))
        raise ParameterError(
            f"{out_dir}: run.json's components differ from those its parameters build, in "
            f"{', '.join(f'components.{k}' for k in keys) or 'components'} (run.json "
            + "; ".join(f"{k}: {(claimed or {}).get(k)!r}" for k in keys)
            + "). Resume needs the run.json that run wrote")


def run_scenario(name, overrides=None, out=None, progress=True, figures=True, stream=None,
                 engine=None, threads=None, checkpoint_every=None,
                 checkpoint_minutes=CHECKPOINT_MINUTES, output_times=None):
    """Resolve, build and run a scenario; write its outputs; return ``(report, out_dir)``.

    ``engine`` (``"auto"``, ``"numpy"``, ``"compiled"``; default: the
    scenario's choice) sets :attr:`Simulation.engine`; ``threads`` the
    compiled loops' thread count (:func:`sphkit.set_threads`).
    ``checkpoint_every`` (steps) and ``checkpoint_minutes`` (default 10; None:
    off) add checkpoints between the output times (:mod:`sphkit.checkpoint`);
    one is written at every output time and on Ctrl-C, SIGTERM or SIGHUP in
    any case (:func:`stop_on_signals`). ``output_times`` (a list of times in
    ``(0, t_end]``) replaces the scenario's own (``n_outputs`` evenly
    spaced); recorded in ``run.json``.

    Writes, in ``out`` (default ``sphkit-output/NAME``): one VTU per output
    time plus ``snapshot.pvd``, ``run.json`` (resolved parameters, components,
    their provenance hash, sphkit version), ``report.json`` and the
    scenario's figures. A run that fails still writes ``report.json`` with
    its status and keeps every snapshot it finished; the error is re-raised.
    The directory is locked while the run uses it and the previous run's
    files there are removed first (:class:`sphkit.io.outdir.OutputDir`); I/O
    failures raise :class:`~sphkit.errors.OutputError` naming the folder
    that failed (the output directory, or a cache elsewhere).
    """
    from .scenarios import get_scenario

    if threads is not None:
        from .engine import set_threads
        set_threads(threads)
    scenario = get_scenario(name)
    params = scenario.resolve(overrides or {})
    out_dir = Path(out) if out else Path("sphkit-output") / name
    ck = {"every": checkpoint_every, "minutes": checkpoint_minutes}
    times = check_output_times(output_times, scenario.t_end(params))
    with stop_on_signals():
        return _in_outdir(out_dir, False, _run_in, scenario, name, params, progress,
                          figures, stream, engine, ck=ck, times=times)


def check_output_times(times, t_end):
    """Explicit output times, sorted, each in (0, t_end] (t_end is always added)."""
    if times is None:
        return None
    try:
        out = sorted({float(t) for t in times})
    except (TypeError, ValueError):
        raise ParameterError(f"output times {times!r}: expected numbers") from None
    if not out:
        raise ParameterError("output times: none given; expected at least one time in "
                             f"(0, t_end = {t_end:g}]")
    bad = [t for t in out if not (0 < t <= t_end)]
    if bad:
        raise ParameterError(f"output times {bad} lie outside (0, t_end = {t_end:g}]")
    return out if out and out[-1] == t_end else out + [t_end]


def output_interval(dt, t_end):
    """Output times every ``dt`` up to ``t_end`` (``t_end`` included)."""
    if not (dt > 0 and dt == dt and dt != float("inf")):
        raise ParameterError(f"--output-every {dt!r}: expected a time > 0")
    n = int(t_end / dt + 1e-9)
    if n > 100_000:
        raise ParameterError(f"--output-every {dt:g} gives {n} outputs up to t_end = "
                             f"{t_end:g}; expected at most 100000")
    return [float(f"{dt * (k + 1):.12g}") for k in range(n)]


def _in_outdir(out_dir, keep, fn, *args, **kw):
    """``fn(od, *args, **kw)`` inside the locked output directory (``keep``: the run
    there goes on, keep its files); OSErrors as OutputError naming the folder."""
    from .io.outdir import OutputDir

    with OutputDir(out_dir, resume=keep) as od:
        try:
            return fn(od, *args, **kw)
        except OSError as exc:
            if isinstance(exc, SphkitError):
                raise
            raise io_error(od, exc) from None


def _caches() -> dict:
    """The folders besides ``--out`` a run writes to: sphkit's and numba's caches."""
    import os

    from .engine.codegen import cache_dir

    out = {"the sphkit engine cache (SPHKIT_CACHE)": cache_dir()}
    if os.environ.get("NUMBA_CACHE_DIR"):
        out["the numba cache (NUMBA_CACHE_DIR)"] = Path(os.environ["NUMBA_CACHE_DIR"])
    return out


def io_error(od, exc: OSError) -> OutputError:
    """An OSError of a run as an OutputError naming the folder it happened in.

    A path inside the output directory is the output directory's problem
    (:meth:`OutputDir.io_error`); a path elsewhere -- the compiled engine's
    cache, numba's -- is named as that folder, with how to move it. A full
    disk without a path (a failed ``write``) lists the free space of each
    folder the run writes to.
    """
    from .io.outdir import _reason

    out = od.path.resolve()
    name = getattr(exc, "filename", None)
    caches = _caches()
    if name:
        p = Path(name).resolve()
        if p == out or out in p.parents:
            return od.io_error(exc)
        for label, d in caches.items():
            d = d.resolve()
            if p == d or d in p.parents:
                return OutputError(f"cannot write {p}, in {label} {d}, not the output "
                                   f"directory: {_reason(exc)}; point the variable at a "
                                   "folder with space")
        return OutputError(f"cannot write {p} (outside the output directory {od.path}): "
                           f"{_reason(exc)}")
    if exc.errno == errno.ENOSPC:
        import shutil

        free = []
        for label, d in {"the output directory": od.path, **caches}.items():
            probe = d
            while not probe.exists() and probe != probe.parent:
                probe = probe.parent
            try:
                free.append(f"{label} {d}: {shutil.disk_usage(probe).free / 2**20:.0f} MiB "
                            "free")
            except OSError:
                free.append(f"{label} {d}: unknown")
        return OutputError("a write failed: the disk is full (the file was not named); "
                           + "; ".join(free))
    return od.io_error(exc)


def resume_run(out, progress=True, figures=True, stream=None, threads=None):
    """Continue the run in ``out`` from its last checkpoint; return ``(report, out_dir)``.

    Reads ``run.json`` (scenario, parameters, engine) and ``checkpoint.npz``,
    keeps the snapshots up to the checkpoint and writes the rest; the run
    ends bit-identical to one that was never stopped (:mod:`sphkit.checkpoint`).
    A ``run.json`` whose parameters or components differ from those the
    checkpoint recorded is refused (:class:`ParameterError` naming them).
    """
    from .scenarios import get_scenario

    out_dir = Path(out)
    run = _read_json(out_dir / "run.json", "no readable run.json to resume from")
    if threads is not None:
        from .engine import set_threads
        set_threads(threads)
    try:
        scenario = get_scenario(run["scenario"])
        params = scenario.resolve(run["parameters"])
    except (KeyError, TypeError, AttributeError) as exc:
        raise ParameterError(f"{out_dir}/run.json: not a run.json sphkit wrote "
                             f"({type(exc).__name__}: {exc})") from None
    ck = run.get("checkpoint") or {"every": None, "minutes": CHECKPOINT_MINUTES}
    with stop_on_signals():
        return _in_outdir(out_dir, True, _run_in, scenario, run["scenario"], params,
                          progress, figures, stream, run.get("engine"), resume=True, ck=ck,
                          times=run.get("output_times"))


def _read_json(path: Path, what: str) -> dict:
    """A JSON object from ``path``; anything else (missing, binary, not JSON) a
    ParameterError saying ``what``."""
    try:
        obj = json.loads(path.read_text())
    except UnicodeDecodeError:
        raise ParameterError(f"{path.parent}: {what} ({path} is a binary file, not JSON "
                             "text)") from None
    except (OSError, ValueError) as exc:
        raise ParameterError(f"{path.parent}: {what} ({type(exc).__name__}: {exc})"
                             ) from None
    if not isinstance(obj, dict):
        raise ParameterError(f"{path}: {what} (a JSON {type(obj).__name__}, not an object)")
    return obj


def _start(od, scenario, name, params, engine, ck, times, resume):
    """Build the simulation; write ``run.json`` (a new run) or check it against the
    checkpoint (a resumed one). Returns ``(sim, checkpoint state or None)``."""
    from . import __version__
    from .checkpoint import load
    from .io.atomic import write_json

    out_dir = od.path
    ckpath = out_dir / "checkpoint.npz"
    ck_state = load(ckpath) if resume else None
    sim = scenario.build(params)
    if engine is not None:
        sim.engine = engine
    components = sim.describe()
    prov = provenance(name, params, components)
    if resume:
        check_provenance(ck_state, prov, out_dir)
        _check_components(out_dir, components)
    sim.provenance = prov
    if not resume:
        write_json(out_dir / "run.json", {"scenario": name, "sphkit_version": __version__,
                                          "parameters": params, "components": components,
                                          "provenance": prov["sha256"],
                                          "engine": engine, "checkpoint": ck,
                                          "output_times": times,
                                          "n_particles": sim.particles.n,
                                          "python": sys.version.split()[0]})
        od.record(out_dir / "run.json", out_dir / "report.json", out_dir / "snapshot.pvd",
                  ckpath)
    return sim, ck_state


def _observers(out_dir, sim, ck_state, progress, stream):
    """The snapshot writer, the recorder (read back from the snapshots on resume) and,
    on a terminal, the progress bar."""
    from .observers import ProgressBar, Recorder, SnapshotObserver

    if ck_state is None:
        recorder = Recorder()
    else:
        recorder = Recorder.from_snapshots(out_dir / "snapshot.pvd", sim.particles.dim,
                                           ck_state.done)
        if len(recorder.times) != ck_state.done:
            raise ParameterError(f"{out_dir}: the checkpoint is at output {ck_state.done} but "
                                 f"only {len(recorder.times)} snapshots are listed; cannot "
                                 "resume")
    snaps = SnapshotObserver(out_dir, resume=None if ck_state is None else ck_state.done)
    observers = [snaps, recorder]
    stream = stream or sys.stderr
    if progress and (stream is not sys.stderr or stream.isatty()):
        observers.append(ProgressBar(stream=stream))  # not into a log file
    return snaps, recorder, observers


def _run_in(od, scenario, name, params, progress, figures, stream, engine, resume=False,
            ck=None, times=None):
    out_dir = od.path
    sim, ck_state = _start(od, scenario, name, params, engine, ck, times, resume)
    snaps, recorder, observers = _observers(out_dir, sim, ck_state, progress, stream)
    try:
        outputs = times if times is not None else scenario.output_times(params)
        report = sim.run(scenario.t_end(params), outputs, observers,
                         checkpoint=out_dir / "checkpoint.npz", resume=ck_state,
                         checkpoint_every=(ck or {}).get("every"),
                         checkpoint_minutes=(ck or {}).get("minutes"))
    except BaseException as exc:  # Ctrl-C and SIGTERM too: the report says how far it got
        od.record(*snaps.paths)
        rep = getattr(exc, "report", None)
        if rep is not None:
            rep.write_json(out_dir / "report.json")
        raise
    od.record(*snaps.paths)
    report.write_json(out_dir / "report.json")
    od.record(*scenario.analyse(recorder, params, out_dir))
    report.results = dict(scenario.study_results(params, out_dir))
    if report.results:
        report.write_json(out_dir / "report.json")
    if figures:
        od.record(*scenario.figures(recorder, params, out_dir))
    return report, out_dir


def report_run(out, figures=True):
    """A finished or stopped run's report from ``out/report.json``, and (``figures``)
    its figures redrawn from its snapshots; returns ``(report, paths)``."""
    import tempfile

    from .io.outdir import OutputDir
    from .observers import Recorder
    from .report import RunReport
    from .scenarios import get_scenario

    out_dir = Path(out)
    run = _read_json(out_dir / "run.json", "no readable run.json")
    try:
        report = RunReport.from_dict(_read_json(out_dir / "report.json",
                                                "no readable report.json"))
    except (TypeError, KeyError) as exc:
        raise ParameterError(f"{out_dir}/report.json: not a report sphkit wrote ({exc})"
                             ) from None
    if not figures:
        return report, []
    scenario = get_scenario(run["scenario"])
    params = scenario.resolve(run["parameters"])
    with OutputDir(out_dir, resume=True) as od:
        recorder = Recorder.from_snapshots(out_dir / "snapshot.pvd", report.dim)
        with tempfile.TemporaryDirectory() as tmp:   # analysis.json stays as the run wrote it
            scenario.analyse(recorder, params, tmp)
        paths = scenario.figures(recorder, params, out_dir)
        od.record(*paths)
    return report, paths
