"""Scenarios and their registry.

A scenario knows physics and initial conditions: it declares its parameters
(with defaults, units and a one-line meaning), builds a
:class:`~sphkit.simulation.Simulation` from resolved parameters, and may
provide a reference solution. Scenarios are found through the entry-point
group ``sphkit.scenarios``; sphkit never imports a plugin by name, and a
plugin's module is imported only when its scenario is asked for.
"""
from __future__ import annotations

import abc
import math
from collections.abc import Mapping
from importlib.metadata import entry_points
from typing import Any, ClassVar

import attrs

from .errors import ParameterError, ScenarioNotFound, did_you_mean

__all__ = ["Param", "Scenario", "check_positive", "ScenarioRegistry", "registry", "get_scenario",
           "ENTRY_POINT_GROUP"]

ENTRY_POINT_GROUP = "sphkit.scenarios"


@attrs.frozen
class Param:
    """A scenario parameter: default, unit and meaning.

    ``choices`` restricts string parameters; the type of ``default`` is the
    parameter's type (values given as text, e.g. on the command line, are
    converted to it).
    """

    default: Any
    unit: str = ""
    help: str = ""
    choices: tuple = ()

    def convert(self, name: str, value):
        kind = type(self.default)
        try:
            if kind in (int, float) and isinstance(value, bool):
                raise TypeError(value)        # True is no particle count
            if kind is int:
                value = _integer(value)
            elif isinstance(value, str) and kind is not str:
                if kind is bool:
                    low = value.strip().lower()
                    if low not in ("true", "false", "1", "0", "yes", "no"):
                        raise ValueError(value)
                    value = low in ("true", "1", "yes")
                elif self.default is None:
                    value = _auto(value)
                else:
                    value = kind(value)
            elif kind is float and isinstance(value, int) and not isinstance(value, bool):
                value = float(value)
            elif self.default is not None and not isinstance(value, kind) and not (
                    kind is float and isinstance(value, (int, float))):
                value = kind(value)
        except (TypeError, ValueError):
            what = "an integer" if kind is int else f"a value of type {kind.__name__}"
            raise ParameterError(f"parameter {name!r} = {value!r}: expected {what} "
                                 f"(default {self.default!r})") from None
        if isinstance(value, float) and not value == value or value in (float("inf"),
                                                                        float("-inf")):
            raise ParameterError(f"parameter {name!r} = {value!r}: expected a finite number "
                                 f"(default {self.default!r})")
        if self.choices and value not in self.choices:
            raise ParameterError(f"parameter {name!r} = {value!r}"
                                 f"{did_you_mean(value, self.choices)}; expected one of "
                                 f"{', '.join(map(str, self.choices))}")
        return value


def check_positive(params: dict, names) -> None:
    """Refuse any of the parameters ``names`` that is not > 0 (a ParameterError
    naming it and its value; NaN is refused, inf passes)."""
    for k in names:
        if not params[k] > 0:
            raise ParameterError(f"{k} = {params[k]!r}; expected > 0")


def _integer(value) -> int:
    """An integer parameter's value: an int, or a float or text holding a whole number
    (``"320"``, ``320.0``); ``320.5`` raises ValueError instead of becoming 320."""
    import numbers

    if isinstance(value, numbers.Integral):
        return int(value)
    if isinstance(value, str):
        text = value.strip()
        try:
            return int(text)
        except ValueError:
            value = float(text)
    if isinstance(value, numbers.Real) and float(value).is_integer():
        return int(value)
    raise ValueError(value)


def _auto(text: str):
    low = text.strip().lower()
    if low in ("none", ""):
        return None
    for conv in (int, float):
        try:
            return conv(text)
        except ValueError:
            pass
    return text


class Scenario(abc.ABC):
    """A runnable scene. Subclass, declare ``params``, implement :meth:`build`.

    Class attributes
    ----------------
    name : str
        Registry name (the entry-point name should match).
    description : str
        One line for ``sphkit list``.
    params : dict[str, Param]
        Every parameter the scenario accepts.
    """

    name: ClassVar[str] = ""
    description: ClassVar[str] = ""
    params: ClassVar[dict[str, Param]] = {}

    def resolve(self, overrides: Mapping[str, Any] | None = None) -> dict:
        """Defaults updated by ``overrides``; unknown names suggest the nearest."""
        values = {k: p.default for k, p in self.params.items()}
        for key, value in (overrides or {}).items():
            if key not in self.params:
                raise ParameterError(f"unknown parameter {key!r} for scenario {self.name!r}"
                                     f"{did_you_mean(key, self.params)}; known: "
                                     f"{', '.join(self.params)}")
            values[key] = self.params[key].convert(key, value)
        n_out = values.get("n_outputs")
        if isinstance(n_out, int) and n_out < 1:   # the default output_times' count
            raise ParameterError(f"parameter 'n_outputs' = {n_out!r}: expected an integer "
                                 ">= 1 (the output times, t_end the last)")
        t_end = values.get("t_end")
        if isinstance(t_end, (int, float)) and not (math.isfinite(t_end) and t_end > 0):
            raise ParameterError(f"parameter 't_end' = {t_end!r}: expected a finite end "
                                 "time > 0")
        self.check(values)
        return values

    def check(self, params: dict) -> None:
        """Cross-parameter validation hook (raise ParameterError); default none."""

    @abc.abstractmethod
    def build(self, params: dict):
        """A ready :class:`~sphkit.simulation.Simulation` for resolved ``params``."""

    def t_end(self, params: dict) -> float:
        """End time of the run (default: the ``t_end`` parameter)."""
        if "t_end" not in params:
            raise ParameterError(f"scenario {self.name!r} declares no 't_end' parameter; "
                                 "declare one or override Scenario.t_end()")
        return float(params["t_end"])

    def output_times(self, params: dict) -> list[float]:
        """Output times (default: ``n_outputs`` evenly spaced up to ``t_end``)."""
        n = int(params.get("n_outputs", 1))
        t1 = self.t_end(params)
        # 12 significant digits: 0.2 * 3 / 4 is 0.15, not 0.15000000000000002
        return [float(f"{t1 * (k + 1) / n:.12g}") for k in range(n - 1)] + [t1]

    def analyse(self, recorder, params: dict, directory) -> list:
        """Post-run analysis from a :class:`~sphkit.observers.Recorder` (written files
        returned). Runs also with ``--no-figures``. Default: none."""
        return []

    def swift_units(self, params: dict) -> dict:
        """The scene's units as their sizes in cgs, ``{"length": cm, "mass": g, "time": s}``,
        for ``sphkit export`` (SWIFT). Default: not declared (a ParameterError)."""
        raise ParameterError(f"scenario {self.name!r} does not declare its units for SWIFT: "
                             "define swift_units(params) returning the cgs sizes of its units "
                             "of length, mass and time")

    def swift_internal_units(self, params: dict) -> dict:
        """SWIFT's ``InternalUnitSystem`` for ``sphkit export``, as cgs sizes. Default: the
        scene's own units (:meth:`swift_units`). A scene whose numbers overflow SWIFT's
        single-precision fields in its own units (masses of 1e24 kg times lengths of 1e7 m
        squared in the gravity multipoles) names others here, with the same time unit:
        the ICs stay in the scene's units and SWIFT converts them on reading, the
        parameter file is written in these, and the snapshots come back in the scene's
        units (``Snapshots:Unit*_in_cgs``)."""
        return self.swift_units(params)

    def study_results(self, params: dict, directory) -> dict:
        """Numbers a study collects from a finished run in ``directory`` besides the
        report's (e.g. a collision's remnant mass). Default: none."""
        return {}

    def study_result_names(self) -> tuple | None:
        """The keys :meth:`study_results` returns, when known before any run (a study
        checks ``--metric`` against them first). Default: ``()`` when
        :meth:`study_results` is not overridden, else ``None`` (not declared; a
        study then checks against its first finished case)."""
        if type(self).study_results is Scenario.study_results:
            return ()
        return None

    def study_error_names(self) -> tuple:
        """The keys of :meth:`study_results` that are errors against an exact solution
        (e.g. the Gresho vortex's ``L1_vphi``): a study takes them as they are, as it
        does the report's L1 errors, instead of as the difference to its finest case,
        and fits their convergence order. Default: none."""
        return ()

    def figures(self, recorder, params: dict, directory) -> list:
        """Write the scenario's figures from a :class:`~sphkit.observers.Recorder`;
        return their paths. Default: none."""
        return []


_warned: set = set()


def _warn_duplicate(group, name, first, second):
    """Two plugins register one name: say so (once), and which one is used."""
    key = (group, name, first.value, second.value)
    if key in _warned:
        return
    _warned.add(key)
    import logging

    def who(ep):
        dist = getattr(ep, "dist", None)
        return f"{ep.value}" + (f" (package {dist.name})" if dist is not None else "")

    logging.getLogger("sphkit").warning(
        "sphkit: %s name %r is registered twice: by %s and by %s; using the latter "
        "(uninstall one, or rename its entry point)", group, name, who(first), who(second))


class ScenarioRegistry(Mapping):
    """Lazy mapping name -> Scenario class, read from entry points."""

    def __init__(self, group: str = ENTRY_POINT_GROUP):
        self.group = group
        self._loaded: dict[str, type[Scenario]] = {}

    def _entry_points(self):
        out = {}
        for ep in entry_points(group=self.group):
            old = out.get(ep.name)
            if old is not None and old.value != ep.value:
                _warn_duplicate(self.group, ep.name, old, ep)
            out[ep.name] = ep
        return out

    def __getitem__(self, name: str) -> type[Scenario]:
        if name in self._loaded:
            return self._loaded[name]
        eps = self._entry_points()
        if name not in eps:
            raise ScenarioNotFound(f"no scenario named {name!r}{did_you_mean(name, eps)}; "
                                   f"installed: {', '.join(sorted(eps)) or 'none'}")
        try:
            obj = eps[name].load()
        except Exception as exc:  # a broken plugin: name it instead of a traceback
            raise ScenarioNotFound(f"entry point {name!r} ({eps[name].value}) could not be "
                                   f"loaded: {type(exc).__name__}: {exc}") from exc
        if not (isinstance(obj, type) and issubclass(obj, Scenario)):
            raise ScenarioNotFound(f"entry point {name!r} ({eps[name].value}) is not a "
                                   "sphkit Scenario subclass")
        self._loaded[name] = obj
        return obj

    def __iter__(self):
        return iter(sorted(self._entry_points()))

    def __len__(self) -> int:
        return len(self._entry_points())


def registry() -> ScenarioRegistry:
    """A fresh view of the installed scenarios."""
    return ScenarioRegistry()


def get_scenario(name: str) -> Scenario:
    """An instance of the installed scenario ``name``."""
    return registry()[name]()
