"""The ``sphkit`` command line: it parses arguments and calls the run layer.

One parser-builder (``_add_NAME``) and one handler (``_cmd_NAME``) per
subcommand: ``list``, ``show``, ``run``, ``resume``, ``check``, ``study``,
``export``, ``import-swift``, ``report``. The runs themselves are
:mod:`sphkit.runner`'s; the exit codes are :data:`EXIT_CODES`.
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import time
from pathlib import Path

from .runner import (CHECKPOINT_MINUTES, Stopped, output_interval, report_run, resume_run,
                     run_scenario)

__all__ = ["main", "EXIT_CODES", "EXIT_OK", "EXIT_ERROR", "EXIT_USAGE", "EXIT_SUSPECT",
           "exit_interrupted"]

#: the run (or command) ended well: verdict ok (or suspect with --allow-suspect)
EXIT_OK = 0
#: a sphkit error: input refused before work started, or a run that failed
EXIT_ERROR = 1
#: a usage error on the command line (argparse's own code)
EXIT_USAGE = 2
#: the run finished with the verdict suspect (a check failed)
EXIT_SUSPECT = 3
#: what each code means (also in ``sphkit --help`` and the user guide)
EXIT_CODES = {
    EXIT_OK: "ok: the run's verdict is ok (or suspect with --allow-suspect); other "
             "commands: done",
    EXIT_ERROR: "error: input refused before any work, a run that failed (report.json "
                "says failed), sphkit check with a case not as expected",
    EXIT_USAGE: "usage error: unknown option, missing or malformed argument",
    EXIT_SUSPECT: "suspect: the run finished but a check failed (report.json names it)",
    # 128 + the signal's number (POSIX: SIGINT 2, SIGHUP 1, SIGTERM 15)
    130: "interrupted by Ctrl-C (SIGINT): checkpoint written, report.json says "
         "interrupted, continue with sphkit resume",
    129: "stopped by SIGHUP, as Ctrl-C",
    143: "stopped by SIGTERM (a batch scheduler), as Ctrl-C",
}


def exit_interrupted(exc: BaseException) -> int:
    """128 + the signal that stopped the run (SIGINT for a plain Ctrl-C)."""
    return 128 + int(exc.signum if isinstance(exc, Stopped) else signal.SIGINT)


def _epilog() -> str:
    import textwrap

    rows = [textwrap.fill(what, 79, initial_indent=f"  {code:>3}  ",
                          subsequent_indent=" " * 7) for code, what in EXIT_CODES.items()]
    return "exit codes:\n" + "\n".join(rows)


def _keyed(items, flag, example):
    """``KEY=VALUE`` items as a dict; a malformed item or a repeated key is refused."""
    from .errors import ParameterError

    out = {}
    for item in items or ():
        if "=" not in item:
            raise ParameterError(f"{flag} {item!r}: expected {example}")
        k, v = item.split("=", 1)
        k = k.strip()
        if k in out:
            raise ParameterError(f"{flag} {k}: given twice ({out[k]!r} and {v.strip()!r}); "
                                 "give each key once")
        out[k] = v.strip()
    return out


def _parse_sets(items, flag="--set"):
    return _keyed(items, flag, "key=value")


def _pairs(items, flag):
    return _keyed(items, flag, "KEY=V1,V2,...")


def _import_modules(names):
    import importlib

    from .errors import ParameterError

    if names and os.getcwd() not in sys.path:
        sys.path.insert(0, os.getcwd())
    for name in names:
        try:
            importlib.import_module(name)
        except ImportError as exc:
            raise ParameterError(f"--import {name}: {exc}") from None


def _read_run_json(path):
    """``--from``'s run.json: ``(scenario, parameters, the whole record)``."""
    import json

    from .errors import ParameterError

    path = Path(path)
    path = path / "run.json" if path.is_dir() else path
    try:
        run = json.loads(path.read_text())
        return run["scenario"], dict(run["parameters"]), run
    except UnicodeDecodeError:
        raise ParameterError(f"--from {path}: a binary file, not a run.json (JSON text)"
                             ) from None
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
        raise ParameterError(f"--from {path}: not a readable run.json "
                             f"({type(exc).__name__}: {exc})") from None


def _output_times(text):
    """``--output-times T1,T2,...`` as floats; an empty list or item is refused."""
    from .errors import ParameterError

    items = [t.strip() for t in text.split(",")]
    try:
        if not text.strip() or not all(items):
            raise ValueError(text)
        return [float(t) for t in items]
    except ValueError:
        raise ParameterError(f"--output-times {text!r}: expected comma-separated times, "
                             "e.g. 0.05,0.1,0.15") from None


def _run_args(args):
    """``sphkit run``'s scenario, overrides and run_scenario keywords (``--from`` too)."""
    from .errors import ParameterError
    from .scenarios import get_scenario

    sets = _parse_sets(args.sets)
    kw = {"engine": args.engine, "checkpoint_every": args.checkpoint_every,
          "checkpoint_minutes": args.checkpoint_minutes or None}
    if args.from_run:
        if args.name:
            raise ParameterError("give a scenario name or --from, not both")
        name, params, run = _read_run_json(args.from_run)
        sets = {**params, **sets}
        if args.engine is None:
            kw["engine"] = run.get("engine")
        ck = run.get("checkpoint") or {}
        if args.checkpoint_every is None and ck.get("every"):
            kw["checkpoint_every"] = ck["every"]
        times = run.get("output_times")
    else:
        if not args.name:
            raise ParameterError("sphkit run: give a scenario name (sphkit list) or --from "
                                 "RUN_JSON")
        name, times = args.name, None
    if args.output_times is not None and args.output_every is not None:
        raise ParameterError("give --output-times or --output-every, not both")
    if args.output_times is not None:
        times = _output_times(args.output_times)
    elif args.output_every is not None:
        sc = get_scenario(name)
        times = output_interval(args.output_every, sc.t_end(sc.resolve(sets)))
    kw["output_times"] = times
    return name, sets, kw


def _version():
    from . import __version__
    return __version__


def _threads_arg(text):
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        raise argparse.ArgumentTypeError(f"{text!r}: expected a whole number >= 1")
    return n


def _log_to_stderr():
    """Show sphkit's INFO messages (e.g. a planet being relaxed) on stderr."""
    import logging

    log = logging.getLogger("sphkit")
    if not log.handlers:
        handler = logging.StreamHandler(sys.stderr)
        handler.setFormatter(logging.Formatter("%(name)s: %(message)s"))
        log.addHandler(handler)
        log.setLevel(logging.INFO)



# ---------------------------------------------------------------- subcommands
def _add_list(sub):
    sub.add_parser("list", help="installed scenarios with one-line descriptions")


def _cmd_list(args) -> int:
    from .errors import SphkitError
    from .scenarios import registry

    reg = registry()
    names = list(reg)
    width = max((len(n) for n in names), default=0)
    for n in names:
        try:  # one broken plugin must not hide the others
            desc = reg[n].description
        except SphkitError as exc:
            desc = f"(broken: {exc})"
            print(f"sphkit: warning: {exc}", file=sys.stderr)
        print(f"{n:<{width}}  {desc}")
    if not names:
        print("no scenarios installed")
    return EXIT_OK


def _add_show(sub):
    sub.add_parser("show", help="a scenario's parameters, defaults and units").add_argument(
        "name")


def _cmd_show(args) -> int:
    from .scenarios import get_scenario

    sc = get_scenario(args.name)
    print(f"{sc.name}: {sc.description}\n")
    rows = [(k, repr(p.default), p.unit, p.help + (f" [{'|'.join(map(str, p.choices))}]"
                                                  if p.choices else ""))
            for k, p in sc.params.items()]
    w = [max(len(r[c]) for r in rows) for c in range(3)]
    print(f"{'name':<{w[0]}}  {'default':<{w[1]}}  {'unit':<{w[2]}}  meaning")
    for r in rows:
        print(f"{r[0]:<{w[0]}}  {r[1]:<{w[1]}}  {r[2]:<{w[2]}}  {r[3]}")
    return EXIT_OK


def _add_run_common(p):
    """The options ``run`` and ``resume`` share."""
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--no-figures", action="store_true", help="skip the figures")
    p.add_argument("--allow-suspect", action="store_true",
                   help=f"exit with {EXIT_OK}, not {EXIT_SUSPECT}, when the run finishes "
                        "with the verdict 'suspect'")


def _add_run(sub):
    rn = sub.add_parser("run", help="run a scenario")
    rn.add_argument("name", nargs="?", help="the scenario (not with --from)")
    rn.add_argument("--from", dest="from_run", metavar="RUN_JSON",
                    help="repeat the run that wrote this run.json (or the run folder "
                         "holding it): its scenario, parameters, engine, output times and "
                         "checkpoint options; --set changes a parameter on top")
    rn.add_argument("--output-times", metavar="T1,T2,...",
                    help="output at these times (t_end is always one) instead of the "
                         "scenario's n_outputs evenly spaced")
    rn.add_argument("--output-every", type=float, metavar="DT",
                    help="output every DT up to t_end")
    rn.add_argument("--set", dest="sets", action="append", metavar="KEY=VALUE",
                    help="override a parameter (repeatable, each key once)")
    rn.add_argument("--out", help="output directory (default sphkit-output/NAME)")
    _add_run_common(rn)
    rn.add_argument("--engine", choices=("auto", "numpy", "compiled"), default=None,
                    help="right-hand side: numpy reference path or the compiled engine "
                         "(default auto: compiled from a few hundred particles up)")
    rn.add_argument("--threads", type=_threads_arg, default=None, metavar="N",
                    help="threads of the compiled loops (default: SPHKIT_THREADS or every "
                         "core); results do not depend on it")
    rn.add_argument("--checkpoint-every", type=_threads_arg, default=None, metavar="STEPS",
                    help="also checkpoint every STEPS steps (at the next sync point, every "
                         "100 steps); one is written at every output time and on Ctrl-C, "
                         "SIGTERM or SIGHUP")
    rn.add_argument("--checkpoint-minutes", type=float, default=CHECKPOINT_MINUTES,
                    metavar="M", help="also checkpoint every M minutes of wall time "
                    f"(default {CHECKPOINT_MINUTES:g}; 0: off)")


def _finished(args, report, out_dir) -> int:
    """Print a finished run's report; its exit code."""
    print(report.table())
    print(f"outputs in {out_dir}/ (open snapshot.pvd in ParaView)")
    if report.status == "suspect":
        print(f"sphkit: verdict suspect: failed checks {', '.join(report.failed_checks)} "
              "(see the report's checks)", file=sys.stderr)
        return EXIT_OK if args.allow_suspect else EXIT_SUSPECT
    return EXIT_OK


def _cmd_run(args) -> int:
    name, sets, kw = _run_args(args)
    args.resume_dir = args.out or str(Path("sphkit-output") / name)
    report, out_dir = run_scenario(name, sets, args.out, progress=not args.no_progress,
                                   figures=not args.no_figures, threads=args.threads, **kw)
    return _finished(args, report, out_dir)


def _add_resume(sub):
    rs = sub.add_parser("resume", help="continue an interrupted or killed run from its last "
                        "checkpoint (bit-identical to an uninterrupted run)")
    rs.add_argument("dir", help="the run's output directory")
    _add_run_common(rs)
    rs.add_argument("--threads", type=_threads_arg, default=None, metavar="N",
                    help="threads of the compiled loops; results do not depend on it")


def _cmd_resume(args) -> int:
    args.resume_dir = args.dir
    report, out_dir = resume_run(args.dir, progress=not args.no_progress,
                                 figures=not args.no_figures, threads=args.threads)
    return _finished(args, report, out_dir)


def _add_check(sub):
    ck = sub.add_parser("check", help="the stability suite: stiff and extreme cases, each "
                        "with the verdict a trustworthy run must give")
    ck.add_argument("cases", nargs="*", help="cases to run (default: all)")
    ck.add_argument("--fast", action="store_true", help="only the fast subset (CI)")
    ck.add_argument("--list", action="store_true", help="list the cases and exit")
    ck.add_argument("--out", default="sphkit-output/check",
                    help="where the table and figure go (default sphkit-output/check)")


def _cmd_check(args) -> int:
    import logging

    from .stability import cases, run_suite, table

    if args.list:
        for c in cases().values():
            print(f"{c.name:<22} {c.expect:<8} {'fast ' if c.fast else '     '}{c.about}")
        return EXIT_OK
    logging.getLogger("sphkit").setLevel(logging.ERROR)   # the runs' own warnings
    rows = run_suite(args.cases or None, fast=args.fast, out=args.out, stream=sys.stderr)
    print(table(rows))
    bad = [r["case"] for r in rows if not r["passed"]]
    print(f"{len(rows) - len(bad)} of {len(rows)} cases as expected; table and figure in "
          f"{args.out}/" + (f"; NOT as expected: {', '.join(bad)}" if bad else ""))
    return EXIT_ERROR if bad else EXIT_OK


def _add_study(sub):
    st = sub.add_parser("study", help="error against run time over a grid of set-ups: "
                        "every combination of the --vary values, resumable, in parallel")
    st.add_argument("name")
    st.add_argument("--vary", action="append", metavar="KEY=V1,V2,...",
                    help="a parameter and its values; the study runs the product of all "
                         "--vary keys (repeatable, each key once)")
    st.add_argument("--zip", action="append", metavar="KEY=V1,V2,...",
                    help="parameters changed together, value by value (repeatable; equal "
                         "lengths)")
    st.add_argument("--set", dest="sets", action="append", metavar="KEY=VALUE",
                    help="a parameter common to every case (repeatable; not a --vary or "
                         "--zip key)")
    st.add_argument("--repeat", type=_threads_arg, default=1, metavar="R",
                    help="runs per case; its wall time is their median (default 1)")
    st.add_argument("--jobs", type=_threads_arg, default=None, metavar="J",
                    help="cases at once in local processes (default: one per core)")
    st.add_argument("--metric", default=None,
                    help="what the figure plots against time: rho, v, p, u (final L1), "
                         "energy_drift, or a scenario result such as remnant_mass")
    st.add_argument("--scheduler", metavar="ADDRESS",
                    help="run the cases on a Dask distributed cluster: the scheduler's "
                         "address (tcp://host:8786) or its scheduler file")
    st.add_argument("--figures", action="store_true", help="also each case's own figures")
    st.add_argument("--out", help="study folder (default sphkit-output/study-NAME)")


def _cmd_study(args) -> int:
    import logging

    from .studies import study

    logging.getLogger("sphkit").setLevel(logging.WARNING)   # not every case's INFO

    def progress(rec, done, total):
        errs = rec.get("final_errors") or {}
        err = f"L1(rho) {errs['rho']:.3g}" if errs.get("rho") is not None else ""
        for k in rec.get("result_errors") or ():     # the scene's own exact error
            if (rec.get("results") or {}).get(k) is not None:
                err = f"{k} {rec['results'][k]:.3g}"
                break
        wall = f"{rec['wall_s']:.2f} s" if rec.get("wall_s") is not None else ""
        print(f"[{done}/{total}] {rec['varied']}: {rec['status']} {err} {wall}",
              file=sys.stderr)

    res = study(args.name, vary=_pairs(args.vary, "--vary"), zip=_pairs(args.zip, "--zip"),
                sets=_parse_sets(args.sets), repeat=args.repeat, out=args.out,
                jobs=args.jobs, figures=args.figures, metric=args.metric, progress=progress,
                scheduler=args.scheduler)
    print(res.table())
    print(f"study in {res.root}/ (study.json, study.csv, study.png; one folder per case "
          "in cases/)")
    return EXIT_OK


def _add_export(sub):
    ex = sub.add_parser("export", help="write a scene's initial conditions for SWIFT (HDF5) "
                        "with a matching parameter file")
    ex.add_argument("name")
    ex.add_argument("--set", dest="sets", action="append", metavar="KEY=VALUE",
                    help="override a parameter (repeatable, each key once)")
    ex.add_argument("--out", help="folder (default sphkit-output/NAME-swift)")
    ex.add_argument("--box-margin", type=float, default=None, metavar="F",
                    help="room around a non-periodic scene on each side, in units of its "
                    "extent (default: 0.5, or more so that its fastest particle stays in "
                    "SWIFT's box)")


def _cmd_export(args) -> int:
    from .export import export_swift

    info = export_swift(args.name, _parse_sets(args.sets), args.out,
                        box_margin=args.box_margin)
    print(f"exported {args.name}: {info['n']} particles in {info['dim']}D, units "
          f"{info['units']} (cgs), box {info['box_size']}"
          + (" (periodic)" if info["periodic"] else " (non-periodic)"))
    if info["boundary_max_id"] is not None:
        print(f"  {info['n_boundary']} frozen particles as SWIFT boundary particles "
              f"(IDs <= {info['boundary_max_id']}; --with-forcing=boundary-particles)")
    print(f"  {info['ics']}\n  {info['params_file']}\n  {info['dir']}/export.json")
    if info["viscosity"].get("note"):
        print(f"  note: {info['viscosity']['note']}")
    print("SWIFT: see the configure line and the command at the top of swift.yml; "
          f"then sphkit import-swift {info['dir']} snapshot_*.hdf5")
    return EXIT_OK


def _add_import_swift(sub):
    im = sub.add_parser("import-swift", help="SWIFT snapshots of an exported scene back as "
                        "VTU/PVD, with the scene's analysis and figures")
    im.add_argument("export_dir", help="the folder sphkit export wrote")
    im.add_argument("snapshots", nargs="+", help="SWIFT snapshot files (HDF5)")
    im.add_argument("--out", help="folder (default EXPORT_DIR/from-swift)")
    im.add_argument("--no-figures", action="store_true", help="skip the figures")
    im.add_argument("--timesteps", help="SWIFT's timesteps file, for the wall time and the "
                    "steps (default: timesteps*.txt beside the first snapshot)")


def _cmd_import_swift(args) -> int:
    from .export import import_swift_report

    out_dir, files, report = import_swift_report(args.export_dir, args.snapshots, args.out,
                                                 figures=not args.no_figures,
                                                 timesteps=args.timesteps)
    print(report.table())
    print(f"{len(args.snapshots)} SWIFT snapshot(s) in {out_dir}/ (open snapshot.pvd in "
          "ParaView); also report.json"
          + (f", {', '.join(Path(f).name for f in files)}" if files else ""))
    return EXIT_OK


def _add_report(sub):
    rp = sub.add_parser("report", help="print a finished (or stopped) run's report and "
                        "redraw its figures from its files")
    rp.add_argument("dir", help="the run's output directory")
    rp.add_argument("--no-figures", action="store_true", help="only print the report")


def _cmd_report(args) -> int:
    report, drawn = report_run(args.dir, figures=not args.no_figures)
    print(report.table())
    if drawn:
        print(f"figures redrawn: {', '.join(str(p) for p in drawn)}")
    return EXIT_OK


#: subcommand -> (parser-builder, handler), in ``sphkit --help``'s order
COMMANDS = {"list": (_add_list, _cmd_list), "show": (_add_show, _cmd_show),
            "run": (_add_run, _cmd_run), "resume": (_add_resume, _cmd_resume),
            "check": (_add_check, _cmd_check), "study": (_add_study, _cmd_study),
            "export": (_add_export, _cmd_export),
            "import-swift": (_add_import_swift, _cmd_import_swift),
            "report": (_add_report, _cmd_report)}


def parser() -> argparse.ArgumentParser:
    """The ``sphkit`` argument parser (every subcommand's, the exit codes in the epilog)."""
    ap = argparse.ArgumentParser(prog="sphkit", description="Smoothed particle hydrodynamics "
                                 "scenarios: list them, show their parameters, run them.",
                                 epilog=_epilog(),
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    for add, _ in COMMANDS.values():
        add(sub)
    ap.add_argument("--version", action="version", version=f"sphkit {_version()}")
    ap.add_argument("--import", dest="imports", action="append", default=[],
                    metavar="MODULE", help="import MODULE first (e.g. one that registers a "
                    "kernel or a component; the working directory is on the path); "
                    "repeatable")
    return ap


def _finished_status(exc, out_dir, started) -> str | None:
    """The verdict of a run that had finished when the interrupt came (its
    report.json written by this process), else None (the run itself was cut)."""
    if getattr(exc, "report", None) is not None or not out_dir:
        return None
    try:
        path = Path(out_dir) / "report.json"
        if path.stat().st_mtime < started:
            return None
        status = json.loads(path.read_text()).get("status")
    except (OSError, ValueError, AttributeError):
        return None
    return status if status in ("ok", "suspect") else None


def main(argv=None) -> int:
    from .errors import SphkitError

    started = time.time()
    args = parser().parse_args(argv)
    _log_to_stderr()
    try:
        _import_modules(args.imports)
        return COMMANDS[args.cmd][1](args)
    except SphkitError as exc:
        print(f"sphkit: error: {exc}", file=sys.stderr)
        return EXIT_ERROR
    except KeyboardInterrupt as exc:   # Ctrl-C, or SIGTERM/SIGHUP during a run
        where = getattr(args, "resume_dir", None)
        by = f" by {signal.Signals(exc.signum).name}" if isinstance(exc, Stopped) else ""
        done = _finished_status(exc, where, started)
        if done is not None:       # the run had ended: only what follows it was cut
            print(f"sphkit: interrupted{by} after the run finished (report.json: {done}); "
                  "its figures or analysis may be incomplete", file=sys.stderr)
        else:
            print(f"sphkit: interrupted{by}; finished snapshots are kept"
                  + (f"; continue with: sphkit resume {where}" if where else ""),
                  file=sys.stderr)
        return exit_interrupted(exc)
    except BrokenPipeError:  # e.g. `sphkit show sod | head`: the reader left early
        try:
            sys.stdout = open(os.devnull, "w")
        except OSError:  # pragma: no cover
            pass
        return EXIT_OK


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
