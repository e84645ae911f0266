"""Exceptions raised by sphkit.

Every error names the offending value, the particle indices where there are
any, and what was expected. Library code raises these; it never prints an
error or exits the interpreter.
"""
from __future__ import annotations

import difflib
from typing import Iterable, Sequence

import numpy as np

__all__ = [
    "SphkitError",
    "ParticleError",
    "ParameterError",
    "NumericalError",
    "OutputError",
    "TimestepCollapse",
    "ScenarioNotFound",
    "did_you_mean",
    "all_finite",
    "format_indices",
]


class SphkitError(Exception):
    """Base class of every error sphkit raises on purpose."""


class ParticleError(SphkitError, ValueError):
    """Particle data that cannot be simulated (NaN, h <= 0, m <= 0, u < 0, ...).

    Attributes
    ----------
    field : str
        Name of the offending array.
    indices : numpy.ndarray
        Indices of the offending particles.
    """

    def __init__(self, message: str, field: str = "", indices: Sequence[int] = ()):
        super().__init__(message)
        self.field = field
        self.indices = np.asarray(indices, dtype=np.int64)


class ParameterError(SphkitError, ValueError):
    """A parameter name or value that is not accepted."""


class ScenarioNotFound(SphkitError, KeyError):
    """No registered scenario has this name."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0]) if self.args else ""


class OutputError(SphkitError, OSError):
    """The output directory cannot be used: in use by another run, not writable, full."""


class NumericalError(SphkitError, FloatingPointError):
    """The run became unphysical (non-finite values, rho <= 0, u < 0, ...).

    Attributes
    ----------
    t : float
        Simulation time at which the problem was detected.
    field : str
        The quantity that went wrong.
    indices : numpy.ndarray
        The offending particles.
    """

    def __init__(self, message: str, t: float = float("nan"), field: str = "",
                 indices: Sequence[int] = ()):
        super().__init__(message)
        self.t = t
        self.field = field
        self.indices = np.asarray(indices, dtype=np.int64)


class TimestepCollapse(NumericalError):
    """The timestep fell below its floor.

    Attributes
    ----------
    constraint : str
        Name of the binding timestep constraint.
    dt : float
        The timestep that was asked for.
    """

    def __init__(self, message: str, t: float, constraint: str, dt: float,
                 indices: Sequence[int] = ()):
        super().__init__(message, t=t, field="dt", indices=indices)
        self.constraint = constraint
        self.dt = dt


def did_you_mean(name: str, choices: Iterable[str]) -> str:
    """Return ``" (did you mean 'x'?)"`` for the nearest choice, or ``""``."""
    close = difflib.get_close_matches(str(name), list(choices), n=1, cutoff=0.5)
    return f" (did you mean {close[0]!r}?)" if close else ""


def format_indices(indices, limit: int = 8) -> str:
    """Short text for a list of particle indices: ``[3, 17, 42, ...] (12 in all)``."""
    idx = np.asarray(indices).ravel()
    head = ", ".join(str(int(i)) for i in idx[:limit])
    if idx.size > limit:
        return f"[{head}, ...] ({idx.size} in all)"
    return f"[{head}]"


def all_finite(*arrays) -> bool:
    """Whether the arrays hold no inf or nan, by their sums: a finite sum has
    neither (the cheap first test of the guards, which then search particle
    by particle only when it fails; an overflowing sum of finite values only
    sends them there). Overflow and inf - inf warn nothing and never raise,
    whatever numpy's error state."""
    with np.errstate(over="ignore", invalid="ignore"):
        return all(np.isfinite(np.add.reduce(a, axis=None)) for a in arrays)

