"""Particle tables: whitespace-separated ``x y z vx vy vz m rho p``, one particle a line.

This is the format the course's lab hands out. ``#`` starts a comment (a
whole line or the rest of one); blank lines are skipped. Units are whatever
the file uses (SI or code units); the reader does not convert.

Malformed rows raise with the file, the line number and the line itself:

* :class:`~sphkit.errors.ParameterError` -- wrong number of columns, a
  field that is not a number;
* :class:`~sphkit.errors.ParticleError` -- non-finite values, ``m <= 0``,
  ``rho <= 0``, ``p < 0`` (its ``indices`` are the particle rows, from 0).

The specific internal energy is ``u = p / ((gamma - 1) rho)`` (ideal gas),
the smoothing length a first guess ``h = eta (m / rho)^(1/3)``.
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from sphkit import Particles
from sphkit.errors import ParameterError, ParticleError

__all__ = ["COLUMNS", "read_columns", "read_table", "write_table", "write_particles"]

#: the columns, in order
COLUMNS = ("x", "y", "z", "vx", "vy", "vz", "m", "rho", "p")


def _show(line: str, limit: int = 80) -> str:
    line = line.rstrip("\n")
    return repr(line if len(line) <= limit else line[:limit] + "...")


def read_columns(path) -> dict:
    """Read a table; return ``{"x": (N,3), "v": (N,3), "m", "rho", "p": (N,), "lines": (N,)}``.

    ``lines`` holds each particle's line number (from 1) in the file.
    """
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as e:
        raise ParameterError(f"cannot read particle table {os.fspath(path)!r}: "
                             f"{e.strerror or e}") from None
    rows, linenos = [], []
    for lineno, raw in enumerate(text.splitlines(), start=1):
        body = raw.split("#", 1)[0].strip()
        if not body:
            continue
        fields = body.split()
        if len(fields) != len(COLUMNS):
            raise ParameterError(
                f"{path}:{lineno}: expected {len(COLUMNS)} columns ({' '.join(COLUMNS)}), "
                f"found {len(fields)}: {_show(raw)}")
        vals = []
        for name, f in zip(COLUMNS, fields):
            try:
                vals.append(float(f))
            except ValueError:
                raise ParameterError(f"{path}:{lineno}: column {name!r} = {f!r} is not a "
                                     f"number: {_show(raw)}") from None
        k = len(rows)
        for name, val in zip(COLUMNS, vals):
            if not np.isfinite(val):
                raise ParticleError(f"{path}:{lineno}: column {name!r} = {val!r} is not "
                                    f"finite: {_show(raw)}", field=name, indices=[k])
        m, rho, p = vals[6], vals[7], vals[8]
        for name, val, ok, want in (("m", m, m > 0, "m > 0"), ("rho", rho, rho > 0, "rho > 0"),
                                    ("p", p, p >= 0, "p >= 0")):
            if not ok:
                raise ParticleError(f"{path}:{lineno}: {name} = {val!r}; expected {want}: "
                                    f"{_show(raw)}", field=name, indices=[k])
        rows.append(vals)
        linenos.append(lineno)
    if not rows:
        raise ParameterError(f"{path}: no particle rows (expected lines of "
                             f"{' '.join(COLUMNS)})")
    a = np.array(rows)
    return {"x": a[:, 0:3], "v": a[:, 3:6], "m": a[:, 6], "rho": a[:, 7], "p": a[:, 8],
            "lines": np.array(linenos)}


def read_table(path, gamma: float = 2.0, eta: float = 1.2) -> Particles:
    """Read a table into :class:`~sphkit.particles.Particles`.

    ``u = p / ((gamma - 1) rho)``; ``h = eta (m / rho)^(1/3)``; the table's
    density is kept as the first guess ``rho``. Two particles at the same
    position raise a :class:`ParticleError` naming both lines.
    """
    if not gamma > 1:
        raise ParameterError(f"gamma = {gamma!r}; expected > 1 (u = p / ((gamma - 1) rho))")
    c = read_columns(path)
    u = c["p"] / ((gamma - 1.0) * c["rho"])
    h = eta * (c["m"] / c["rho"])**(1.0 / 3.0)
    parts = Particles(x=c["x"], v=c["v"], m=c["m"], u=u, h=h, rho=c["rho"])
    try:
        parts.validate()
    except ParticleError as e:
        lines = c["lines"][e.indices[:8]].tolist()
        raise ParticleError(f"{path}: lines {lines}: {e}", field=e.field,
                            indices=e.indices) from None
    return parts


def write_table(path, x, v, m, rho, p, header: str = "") -> Path:
    """Write a table atomically (``%.17g``: reading it back gives the same numbers)."""
    from sphkit.io.atomic import atomic_write_text

    x = np.asarray(x, dtype=float).reshape(-1, 3)
    v = np.asarray(v, dtype=float).reshape(-1, 3)
    cols = np.column_stack([x, v, np.asarray(m, float), np.asarray(rho, float),
                            np.asarray(p, float)])
    lines = [f"# {line}" for line in header.splitlines()] if header else []
    lines.append("# " + " ".join(COLUMNS))
    lines += [" ".join(f"{val:.17g}" for val in row) for row in cols]
    return atomic_write_text(path, "\n".join(lines) + "\n")


def write_particles(path, particles: Particles, gamma: float = 2.0, header: str = "") -> Path:
    """Write particles with ``p = (gamma - 1) rho u``."""
    p = (gamma - 1.0) * particles.rho * particles.u
    return write_table(path, particles.x, particles.v, particles.m, particles.rho, p, header)
