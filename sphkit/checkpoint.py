"""Checkpoints at output times, and resuming from them bit for bit.

:meth:`Simulation.run(..., checkpoint=PATH) <sphkit.Simulation.run>` writes
one ``.npz`` file atomically at every output time (the previous one is
replaced, so a crash leaves the last complete checkpoint): the particle
state, the counters, the report so far and the checks' own state.
:func:`load` reads it back and ``run(..., resume=checkpoint)`` continues.

What makes the continuation bit-identical to an uninterrupted run:

* the state is saved as it was *before* the output time's right-hand side
  (``h`` is the input of the density solve, not its result), so the resumed
  run repeats that evaluation exactly;
* every run re-sorts the compiled engine's neighbour lists at each output
  time (:meth:`sphkit.engine.CompiledEngine.reset`), so the order of every
  sum after an output does not depend on what came before it;
* steps, evaluations, the timestep range and bindings, the h-solve
  failures, the fixed-step factor, the list-build count, the report's
  conserved quantities and errors, and the checks' running state are
  restored, not recomputed.

Checkpoints are taken at output times only (more ``n_outputs``, more
checkpoints): an interrupted or killed run resumes from its last output.
``sphkit run`` writes ``checkpoint.npz`` in its output directory and
``sphkit resume DIR`` continues it.
"""
from __future__ import annotations

import json
from pathlib import Path

import attrs
import numpy as np

from .errors import ParameterError

__all__ = ["Checkpoint", "save", "load", "FORMAT"]

#: format version of the file
FORMAT = 1
_STATE = ("x", "v", "u", "rho")


def save(path, sim, report, done: int, h_pre, steps0: int, evals0: int) -> Path:
    """Write the checkpoint of ``sim`` after ``done`` output times (atomically)."""
    from .io.atomic import atomic_path, to_builtin

    p = sim.particles
    eng = sim._engine
    meta = {
        "format": FORMAT, "t": sim.t, "t_start": report.t_start, "t_end": sim.t_end,
        "done": done, "n": p.n, "dim": p.dim, "name": sim.name,
        "steps": sim.steps - steps0, "rhs_evals": sim.rhs_evals - evals0,
        "binding": dict(sim._binding), "dt_range": list(sim._dt_range),
        "h_failures": sim._h_failures, "fixed_over": sim._fixed_over,
        "engine_rebuilds": None if eng is None else eng.rebuilds,
        "report": {k: getattr(report, k) for k in ("conserved", "errors", "energy_drift",
                                                   "momentum_drift",
                                                   "angular_momentum_drift")},
        "checks": [{"name": c.name, "state": c.state()} for c in sim.checks],
    }
    arrays = {k: np.asarray(getattr(p, k)) for k in _STATE}
    arrays["h"] = np.asarray(h_pre)
    target = Path(path)
    with atomic_path(target) as tmp:
        with open(tmp, "wb") as f:
            np.savez(f, meta=np.array(json.dumps(to_builtin(meta), allow_nan=False)),
                     **arrays)
    return target


@attrs.define
class Checkpoint:
    """A loaded checkpoint: ``meta`` (dict) and the state ``arrays``."""

    path: Path
    meta: dict
    arrays: dict

    @property
    def t(self) -> float:
        return float(self.meta["t"])

    @property
    def t_start(self) -> float:
        return float(self.meta["t_start"])

    @property
    def done(self) -> int:
        """Output times finished (the start counts as one)."""
        return int(self.meta["done"])

    def restore(self, sim, report) -> int:
        """Put the state and the counters back into ``sim`` and ``report``; return ``done``."""
        p = sim.particles
        m = self.meta
        if m["n"] != p.n or m["dim"] != p.dim:
            raise ParameterError(f"checkpoint {self.path}: {m['n']} particles in {m['dim']}D; "
                                 f"the simulation has {p.n} in {p.dim}D (another set-up?)")
        for k in _STATE:
            setattr(p, k, self.arrays[k].copy())
        p.h = self.arrays["h"].copy()
        sim.t = self.t
        report.t_start = self.t_start
        rep = m["report"]
        report.conserved = list(rep["conserved"])
        report.errors = list(rep["errors"])
        nan = float("nan")
        report.energy_drift = nan if rep["energy_drift"] is None else rep["energy_drift"]
        report.momentum_drift = nan if rep["momentum_drift"] is None else rep["momentum_drift"]
        report.angular_momentum_drift = (nan if rep["angular_momentum_drift"] is None
                                         else rep["angular_momentum_drift"])
        saved = {c["name"]: c["state"] for c in m["checks"]}
        for c in sim.checks:
            if c.name in saved:
                c.restore(saved[c.name])
            else:
                c.start(sim)
        return self.done

    def restore_counters(self, sim) -> None:
        """After the resumed run's first evaluation: the counters as they were saved."""
        m = self.meta
        sim.steps = int(m["steps"])
        sim.rhs_evals = int(m["rhs_evals"])
        sim._binding = dict(m["binding"])
        lo, hi = m["dt_range"]
        sim._dt_range = [np.inf if lo is None else lo, 0.0 if hi is None else hi]
        sim._h_failures = int(m["h_failures"])
        sim._fixed_over = float(m["fixed_over"])
        if sim._engine is not None and m["engine_rebuilds"] is not None:
            sim._engine.rebuilds = int(m["engine_rebuilds"])


def load(path) -> Checkpoint:
    """Read a checkpoint written by :func:`save`; a damaged file raises ParameterError."""
    import zipfile

    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
            arrays = {k: np.array(z[k]) for k in _STATE + ("h",)}
    except FileNotFoundError:
        raise ParameterError(f"no checkpoint at {path}") from None
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as exc:
        raise ParameterError(f"checkpoint {path} is damaged ({type(exc).__name__}: {exc})"
                             ) from None
    if meta.get("format") != FORMAT:
        raise ParameterError(f"checkpoint {path}: format {meta.get('format')!r}; this sphkit "
                             f"reads format {FORMAT}")
    return Checkpoint(path, meta, arrays)
