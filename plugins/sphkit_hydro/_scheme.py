"""The hydrodynamic scheme of the standard test scenes, built in one place (and the
value of a check that their studies collect).

Every scene of :mod:`sphkit_hydro` that judges a scheme (the Gresho–Chan
vortex, the sound wave, Noh's implosions, the square, Kelvin–Helmholtz)
takes its artificial viscosity from :func:`viscosity` and its parameters from
:func:`scheme_params`, so a new choice of scheme (a per-particle switch) is
one parameter and one line here, not an edit of every scene.
"""
from __future__ import annotations

from sphkit.errors import ParameterError
from sphkit.scenarios import Param
from sphkit.switches import SCHEMES, scheme_param, scheme_viscosity

__all__ = ["scheme_params", "viscosity", "check_scheme", "check_value", "label"]


def scheme_params(alpha: float = 1.0, beta: float = 2.0, scheme: str = "monaghan") -> dict:
    """The parameters of the scheme: its name (:func:`sphkit.switches.scheme_param`,
    default ``scheme``) and Monaghan's ``alpha`` and ``beta`` (for the
    constant-coefficient schemes)."""
    return {
        "scheme": scheme_param(scheme),
        "alpha": Param(alpha, "", "Monaghan viscosity alpha (constant)"),
        "beta": Param(beta, "", "Monaghan viscosity beta (constant)"),
    }


def check_scheme(params: dict) -> None:
    """A known scheme, ``alpha`` and ``beta`` >= 0 (a ParameterError naming the value)."""
    if params["scheme"] not in SCHEMES:
        scheme_viscosity(params["scheme"])          # raises, naming the nearest
    for k in ("alpha", "beta"):
        if not params[k] >= 0:
            raise ParameterError(f"{k} = {params[k]!r}; expected >= 0 (0: no viscosity)")


def viscosity(params: dict):
    """The artificial viscosity the scene runs with, from its resolved ``params``."""
    return scheme_viscosity(params["scheme"], params["alpha"], params["beta"])


def label(params: dict) -> str:
    """The scheme as a figure's title names it: ``monaghan, alpha = 1`` for the
    constant-coefficient schemes, the name alone for a switch."""
    name = params["scheme"]
    if name in ("monaghan", "balsara", "signal"):
        return f"{name}, alpha = {params['alpha']:g}"
    return name


def check_value(directory, check, key):
    """``{key: the named check's value}`` from the run's report.json (``{}`` if absent)."""
    import json
    from pathlib import Path

    try:
        rep = json.loads((Path(directory) / "report.json").read_text())
    except (OSError, ValueError):
        return {}
    for c in rep.get("checks", []):
        if c.get("name") == check and c.get("value") is not None:
            return {key: float(c["value"])}
    return {}
