r"""The ``layered-planet`` scenario: one settled layered body left alone.

A body of ``M`` Earth masses, an iron core of ``core_fraction`` of its mass
under a rock mantle (``core_fraction = 0``: the mantle alone), built in
hydrostatic equilibrium and settled (:func:`sphkit.planetary.cache.build_body`,
cached, the stretched lattice: exactly ``n`` particles of equal mass), then
evolved on its own laws, with self-gravity, Monaghan viscosity and the
leapfrog for ``t_end`` dynamical times

.. math:: t_{dyn} = 1/\sqrt{G\bar\rho},\qquad \bar\rho = \frac{3M}{4\pi R^3}

(M and R the profile's). Units: SI. Materials (``eos``):

* ``"tillotson"``: Tillotson iron (100) under granite (101), isothermal at
  300 K, 1 bar at the surface;
* ``"aneos"``: ANEOS iron (401) under forsterite (400), isothermal at
  2000 K (sphkit's profile integration on the tables; needs WoMa's tables).

An equilibrium must stay put. The checks, each against the body at the
start of the run (the first output, t = 0):

``radius``
    :func:`~sphkit.planetary.bodies.body_radius` within ``drift_limit``
    (1 %) at every output;
``central-density``
    :func:`~sphkit.analysis.layers.central_density` (the innermost 1 % of
    the mass) within ``drift_limit`` at every output;
``interface`` (two layers)
    at most ``mixing_limit`` (1 %) of the core's mass, and of the mantle's,
    on the wrong side of the boundary at any output
    (:class:`~sphkit.analysis.layers.MaterialInterface`, radius about the
    centre of mass); the mixed shell's width is reported;
``eos-range``
    at most 1 % of the mass outside the law's table or under tension.

``heat_fraction`` > 0 sets the internal energy of the outermost such share
of the mass to ``heat_u`` at the start: a state set by hand (ANEOS
forsterite's table ends at its 8.8e6 K isotherm, u = 8.8e10 J/kg; 1e11
J/kg lies above it). Such a body is out of equilibrium, so it is judged
on ``eos-range`` (and the default checks) only, not on staying put.
"""
from __future__ import annotations

import math

import numpy as np

from sphkit.checks import Check
from sphkit.errors import ParameterError
from sphkit.scenarios import Param, Scenario, check_positive

__all__ = ["LayeredPlanet", "Drift", "RadiusDrift", "CentralDensityDrift", "t_dyn"]

#: layer materials (core, mantle) and the surface temperature [K] of each choice
_RECIPES = {"tillotson": (("Til_iron", "Til_granite"), 300.0),
            "aneos": (("ANEOS_iron", "ANEOS_forsterite"), 2000.0)}


def t_dyn(M: float, R: float, G: float) -> float:
    """The dynamical time :math:`1/\\sqrt{G\\bar\\rho}`, :math:`\\bar\\rho = 3M/(4\\pi R^3)`."""
    return float(1.0 / math.sqrt(G * 3.0 * M / (4.0 * math.pi * R**3)))


class Drift(Check):
    """Largest relative change of a measure of the body against its value at the first
    output, at most ``limit``. Subclasses set ``name``, ``what`` and :meth:`measure`."""

    what = ""

    def __init__(self, limit: float = 0.01):
        self.limit = float(limit)
        self.start(None)

    def measure(self, sim) -> float:  # pragma: no cover - abstract
        raise NotImplementedError

    def start(self, sim):
        self._ref, self._worst, self._at, self._last = None, 0.0, math.nan, None

    def observe(self, sim):
        if sim.last is None:
            return
        v = self.measure(sim)
        if self._ref is None:
            self._ref = v
        d = v / self._ref - 1.0
        self._last = v
        if abs(d) >= abs(self._worst):
            self._worst, self._at = d, sim.t

    def state(self):
        return {"ref": self._ref, "worst": self._worst, "at": self._at, "last": self._last}

    def restore(self, state):
        self._ref, self._worst = state["ref"], float(state["worst"])
        self._at = math.nan if state["at"] is None else float(state["at"])
        self._last = state["last"]

    def evaluate(self, sim, report):
        if self._ref is None:
            return self._result(None, None, self.limit, "not judged: no output")
        ok = abs(self._worst) <= self.limit
        return self._result(ok, abs(self._worst), self.limit,
                            f"{self.what} {self._ref:.6g} at the start, {self._last:.6g} at "
                            f"the end; largest change {self._worst:+.2%} (t = {self._at:.4g})"
                            + ("" if ok else f": over {self.limit:.0%}"))


class RadiusDrift(Drift):
    """The body's radius (:func:`sphkit.planetary.bodies.body_radius`) stays within
    ``limit`` of its start."""

    name = "radius"
    what = "radius [m]"

    def measure(self, sim):
        from sphkit.planetary.bodies import body_radius
        return body_radius(sim.particles)


class CentralDensityDrift(Drift):
    """The central density (:func:`sphkit.analysis.layers.central_density`) stays within
    ``limit`` of its start."""

    name = "central-density"
    what = "central density [kg/m^3]"

    def measure(self, sim):
        from sphkit.analysis.layers import central_density
        p = sim.particles
        return central_density(p.x, p.m, p.rho)


class LayeredPlanet(Scenario):
    """A settled layered body evolved on its own (module docstring)."""

    name = "layered-planet"
    description = ("a settled two-layer planet (iron under rock) left alone: radius, "
                   "central density and the core-mantle boundary must stay put (SI units)")
    params = {
        "n": Param(1500, "", "particles, of equal mass"),
        "M": Param(0.1, "M_earth", "the body's mass (0.1: the core's top 2.17 times as dense "
                   "as the mantle's bottom, Tillotson)"),
        "core_fraction": Param(0.3, "", "iron core's share of the mass (0: no core)"),
        "eos": Param("tillotson", "", "materials: Tillotson iron/granite or ANEOS "
                     "iron/forsterite (WoMa's tables)", choices=tuple(_RECIPES)),
        "t_end": Param(10.0, "t_dyn", "run time in dynamical times 1/sqrt(G rho_mean)"),
        "n_outputs": Param(10, "", "output times, evenly spaced"),
        "heat_fraction": Param(0.0, "", "set u = heat_u on the outermost this share of "
                               "the mass at the start"),
        "heat_u": Param(1.0e12, "J/kg", "the internal energy set by heat_fraction"),
        "drift_limit": Param(0.01, "", "radius and central density: largest relative "
                             "change allowed"),
        "mixing_limit": Param(0.01, "", "the core's and the mantle's mass allowed on the "
                              "wrong side of their boundary"),
        "seed": Param(1, "", "placement seed"),
        "cache": Param(True, "", "keep the settled body on disk and reuse it"),
        "cache_dir": Param("", "", "cache directory ('' = $SPHKIT_CACHE/planets or "
                           "~/.cache/sphkit/planets)"),
        "gravity": Param("auto", "", "self-gravity solver", choices=("auto", "direct", "tree")),
        "eta": Param(1.2, "", "h = eta (m/rho)^(1/3)"),
        "cfl": Param(0.3, "", "Courant number"),
        "alpha": Param(1.0, "", "Monaghan viscosity alpha"),
        "beta": Param(2.0, "", "Monaghan viscosity beta"),
    }

    def check(self, params):
        check_positive(params, ("M", "eta", "heat_u", "drift_limit", "mixing_limit"))
        if not 0 <= params["core_fraction"] < 1:
            raise ParameterError(f"core_fraction = {params['core_fraction']!r}; expected "
                                 "0 <= core_fraction < 1")
        if not 0 <= params["heat_fraction"] <= 1:
            raise ParameterError(f"heat_fraction = {params['heat_fraction']!r}; expected "
                                 "0 <= heat_fraction <= 1")
        n_core = params["n"] * params["core_fraction"]
        if params["n"] < 200 or 0 < n_core < 100:
            raise ParameterError(f"n = {params['n']} gives {params['n']} particles, "
                                 f"{n_core:.0f} in the core; expected n >= 200 and at least "
                                 "100 in a core")
        from .earth_impact import check_tables
        check_tables(params["eos"])

    def swift_units(self, params):
        return {"length": 100.0, "mass": 1000.0, "time": 1.0}

    def swift_internal_units(self, params):
        from .earth_impact import SWIFT_EARTH_UNITS
        return dict(SWIFT_EARTH_UNITS)

    def _layers(self, params):
        from sphkit.planetary.layer_eos import EosMaterial
        from sphkit.planetary.profile import Layer

        (core, mantle), T_s = _RECIPES[params["eos"]]
        names = (core, mantle) if params["core_fraction"] > 0 else (mantle,)
        return [Layer(EosMaterial.of(nm), "power=0") for nm in names], T_s

    def body(self, params):
        """The settled body ``(particles, profile, info)``, cached on disk and here."""
        from sphkit.planetary.cache import build_body
        from sphkit.planetary.profile import M_EARTH

        key = tuple(params[k] for k in ("n", "M", "core_fraction", "eos", "seed", "eta",
                                        "cache", "cache_dir"))
        got = getattr(self, "_body", None)
        if got is not None and got[0] == key:
            return got[1]
        layers, T_s = self._layers(params)
        M, cf = params["M"] * M_EARTH, params["core_fraction"]
        masses = [cf * M, (1 - cf) * M] if cf > 0 else [M]
        out = build_body(layers, masses, params["n"], P_s=1e5, T_s=T_s, method="stretched",
                         seed=params["seed"], eta=params["eta"], eos="materials",
                         cache=params["cache"], cache_dir=params["cache_dir"] or None)
        self._body = (key, out)
        return out

    def t_dyn(self, params) -> float:
        prof = self.body(params)[1]
        return t_dyn(prof.M, prof.R, prof.G)

    def t_end(self, params):
        return float(params["t_end"]) * self.t_dyn(params)

    def build(self, params):
        from sphkit import Particles, TimestepPolicy
        from sphkit.analysis.layers import MaterialInterface
        from sphkit.checks import EosRange
        from sphkit.fields import MATERIAL
        from sphkit.planetary.cache import layer_materials
        from sphkit.timestep import CFL, EnergyCriterion, ForceCriterion

        from .planet import planet_simulation

        parts, prof, info = self.body(params)
        x = parts.x - np.average(parts.x, axis=0, weights=parts.m)
        u = parts.u.copy()
        f = params["heat_fraction"]
        n_heat = 0
        if f > 0:
            r = np.linalg.norm(x, axis=1)
            order = np.argsort(r)[::-1]
            k = int(np.searchsorted(np.cumsum(parts.m[order]), f * parts.m.sum() * (1 - 1e-12)))
            heat = order[:k + 1]
            u[heat] = params["heat_u"]
            n_heat = heat.size
        p = Particles(x=x, v=np.zeros_like(x), m=parts.m, u=u, h=parts.h, rho=parts.rho,
                      fields={MATERIAL: parts.fields["material"]})
        layers, _ = self._layers(params)
        td = self.t_dyn(params)
        boundary = {}
        if len(prof.R_layer) > 1:
            rb = float(prof.R_layer[0])
            boundary = {"R_boundary": rb, "rho_core_top": float(prof.at("rho", rb * (1 - 1e-9))),
                        "rho_mantle_bottom": float(prof.at("rho", rb * (1 + 1e-9)))}
            boundary["contrast"] = boundary["rho_core_top"] / boundary["rho_mantle_bottom"]
        self.setup = {"t_dyn": td, "R_profile": prof.R, "M": prof.M, "n": p.n,
                      "from_cache": info.get("from_cache"), "n_heated": n_heat, **boundary}
        policy = TimestepPolicy(constraints=(CFL(params["cfl"]), ForceCriterion(),
                                             EnergyCriterion()))
        sim = planet_simulation(p, G=prof.G, eta=params["eta"], eos=layer_materials(layers),
                                gravity=params["gravity"], name=self.name,
                                alpha=params["alpha"], beta=params["beta"], timestep=policy)
        sim.checks.append(EosRange(fraction=0.01))
        if n_heat:
            # a body heated by hand is out of equilibrium: it is not judged on staying put
            return sim
        sim.checks += [RadiusDrift(params["drift_limit"]),
                       CentralDensityDrift(params["drift_limit"])]
        if len(layers) > 1:
            sim.checks.append(MaterialInterface(layers[0].material.mat_id,
                                                params["mixing_limit"]))
        return sim
