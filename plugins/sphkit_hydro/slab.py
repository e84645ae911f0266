r"""The ``material-slab`` scenario: two materials at rest in pressure equilibrium.

A periodic box :math:`L \times L/4 \times L/4` (``L = 1`` m; without gravity
the scene is scale-free) holds a slab of the inner material (default
Tillotson iron) between two of the outer one (granite): the inner material
where :math:`|x - L/2| < L/4`. Both are at the same pressure ``P0`` and
temperature ``T`` (300 K): their densities solve :math:`P(\rho, T) = P_0`
(at 10 GPa iron 8231 kg/m^3 over granite 3464: a contrast of 2.38). The
particles sit on one cubic lattice of ``nx`` planes along x (spacing
:math:`\Delta = L/n_x`), so their masses follow the density,
:math:`m = \rho\Delta^3`. Nothing should move: the exact solution is rest.

The standard scheme of the planets (density summation, cubic spline,
adaptive h at ``eta``, Monaghan viscosity, leapfrog) smooths the density
across the boundary: the inner material's particles next to it read too
little density, the outer ones too much, and on a stiff law the pressure
jumps that follow push the particles. The checks judge what that does:

``interface``
    at most ``mixing_limit`` (1 %) of each material's mass on the wrong
    side of the boundary at any output
    (:class:`~sphkit.analysis.layers.MaterialInterface`, the distance from
    the slab's mid-plane); the mixed layer's width is reported;
``pressure``
    at every output the mass-weighted RMS of :math:`P/P_0 - 1` at most
    ``pressure_limit`` (0.1); the start's and the worst are reported;
``eos-range``
    at most 1 % of the mass under tension (or outside a table).

Run time ``t_end`` in sound crossings :math:`L/c` of the box, c the slower
material's sound speed at the start.
"""
from __future__ import annotations

import math

import numpy as np

from sphkit.checks import Check
from sphkit.errors import ParameterError
from sphkit.scenarios import Param, Scenario, check_positive

__all__ = ["MaterialSlab", "PressureSpread", "density_at"]

#: the materials the slab takes (Tillotson: no tables needed)
_MATERIALS = ("Til_iron", "Til_granite", "Til_basalt", "Til_water")


def density_at(material, P: float, T: float) -> float:
    """The density where ``material`` (an EosMaterial) has pressure ``P`` at ``T``
    (Brent's method between 0.5 and 5 times its reference density)."""
    from scipy.optimize import brentq

    rho0 = float(material.eos.rho_0)
    f = lambda r: float(material.pressure_T(r, T)) - P  # noqa: E731
    lo, hi = 0.5 * rho0, 5.0 * rho0
    if not f(lo) < 0 < f(hi):
        raise ParameterError(f"{material.name}: P0 = {P:.4g} Pa at T = {T:g} K is not "
                             f"reached between {lo:.4g} and {hi:.4g} kg/m^3; expected a "
                             "pressure the condensed law gives there")
    return float(brentq(f, lo, hi, xtol=1e-12 * rho0, rtol=1e-14))


class PressureSpread(Check):
    """The mass-weighted RMS of ``P/P0 - 1`` at most ``limit`` at every output."""

    name = "pressure"

    def __init__(self, P0: float, limit: float = 0.1):
        self.P0, self.limit = float(P0), float(limit)
        self.start(None)

    def start(self, sim):
        self._first, self._last, self._worst, self._at = None, None, 0.0, math.nan

    def observe(self, sim):
        if sim.last is None:
            return
        p = sim.particles
        rms = float(np.sqrt(np.average((sim.last.p / self.P0 - 1.0)**2, weights=p.m)))
        self._last = rms
        if self._first is None:
            self._first = rms
        if rms >= self._worst:
            self._worst, self._at = rms, float(sim.t)

    def state(self):
        return {"first": self._first, "last": self._last, "worst": self._worst,
                "at": self._at}

    def restore(self, state):
        self._first, self._worst = state["first"], float(state["worst"])
        self._last = state["last"]
        self._at = math.nan if state["at"] is None else float(state["at"])

    def evaluate(self, sim, report):
        if self._first is None:
            return self._result(None, None, self.limit, "not judged: no output")
        ok = self._worst <= self.limit
        return self._result(ok, self._worst, self.limit,
                            f"RMS |P/P0 - 1| {self._first:.3g} at the start, "
                            f"{self._last:.3g} at the end, at most {self._worst:.3g} "
                            f"(t = {self._at:.4g})"
                            + ("" if ok else f": over {self.limit:g}"))


class MaterialSlab(Scenario):
    """A slab of one material between two of another, at rest at one pressure
    (module docstring)."""

    name = "material-slab"
    description = ("two materials at rest in pressure equilibrium (iron between granite, "
                   "periodic box): does the boundary hold?")
    params = {
        "nx": Param(32, "", "lattice planes along x (the box holds nx x nx/4 x nx/4)"),
        "inner": Param("Til_iron", "", "the slab's material", choices=_MATERIALS),
        "outer": Param("Til_granite", "", "the material around it", choices=_MATERIALS),
        "P0": Param(1.0e10, "Pa", "the pressure of both"),
        "T": Param(300.0, "K", "the temperature of both"),
        "t_end": Param(10.0, "L/c", "run time in sound crossings of the box (the slower "
                       "material's c)"),
        "n_outputs": Param(10, "", "output times, evenly spaced"),
        "mixing_limit": Param(0.01, "", "each material's mass allowed on the wrong side"),
        "pressure_limit": Param(0.1, "", "largest RMS |P/P0 - 1| allowed"),
        "eta": Param(1.2, "", "h = eta (m/rho)^(1/3)"),
        "cfl": Param(0.3, "", "Courant number"),
        "alpha": Param(1.0, "", "Monaghan viscosity alpha"),
        "beta": Param(2.0, "", "Monaghan viscosity beta"),
    }

    def check(self, params):
        if params["nx"] < 24 or params["nx"] % 4:
            raise ParameterError(f"nx = {params['nx']}; expected a multiple of 4, >= 24 "
                                 "(a slab of nx/2 planes; the box nx/4 planes across, "
                                 "wider than twice the kernel's support)")
        if params["inner"] == params["outer"]:
            raise ParameterError(f"inner = outer = {params['inner']!r}; expected two "
                                 "materials")
        check_positive(params, ("P0", "T", "mixing_limit", "pressure_limit", "eta"))

    def swift_units(self, params):
        return {"length": 100.0, "mass": 1000.0, "time": 1.0}

    def _materials(self, params):
        from sphkit.planetary.layer_eos import EosMaterial
        return EosMaterial.of(params["inner"]), EosMaterial.of(params["outer"])

    def states(self, params) -> dict:
        """Density, u and c of each material at (P0, T), and the crossing time."""
        out = {}
        for key, mat in zip(("inner", "outer"), self._materials(params)):
            rho = density_at(mat, params["P0"], params["T"])
            u = float(mat.internal_energy_T(rho, params["T"]))
            out[key] = {"rho": rho, "u": u, "c": float(mat.sound_speed(rho, u)),
                        "mat_id": int(mat.mat_id)}
        out["contrast"] = out["inner"]["rho"] / out["outer"]["rho"]
        out["t_cross"] = 1.0 / min(out["inner"]["c"], out["outer"]["c"])
        return out

    def t_end(self, params):
        return float(params["t_end"]) * self.states(params)["t_cross"]

    def build(self, params):
        from sphkit import (AdaptiveH, CubicSpline, Leapfrog, MonaghanViscosity, Particles,
                            Simulation, TimestepPolicy)
        from sphkit.analysis.layers import MaterialInterface
        from sphkit.checks import EosRange
        from sphkit.fields import MATERIAL
        from sphkit.pairs import Box
        from sphkit.planetary.materials import Materials
        from sphkit.timestep import CFL, EnergyCriterion, ForceCriterion

        st = self.states(params)
        nx = params["nx"]
        ny = nx // 4
        a = 1.0 / nx
        g = (np.arange(nx) + 0.5) * a, (np.arange(ny) + 0.5) * a
        x = np.stack(np.meshgrid(g[0], g[1], g[1], indexing="ij"), axis=-1).reshape(-1, 3)
        inner = np.abs(x[:, 0] - 0.5) < 0.25
        rho = np.where(inner, st["inner"]["rho"], st["outer"]["rho"])
        u = np.where(inner, st["inner"]["u"], st["outer"]["u"])
        mat = np.where(inner, st["inner"]["mat_id"], st["outer"]["mat_id"]).astype(np.int32)
        m = rho * a**3
        parts = Particles(x=x, v=np.zeros_like(x), m=m, u=u,
                          h=np.full(x.shape[0], params["eta"] * a), rho=rho,
                          fields={MATERIAL: mat})
        inn, out = self._materials(params)
        eos = Materials({inn.mat_id: inn.eos, out.mat_id: out.eos})
        self.setup = st
        sim = Simulation(particles=parts, kernel=CubicSpline(3), eos=eos,
                         viscosity=MonaghanViscosity(alpha=params["alpha"],
                                                     beta=params["beta"]),
                         integrator=Leapfrog(), smoothing=AdaptiveH(eta=params["eta"]),
                         timestep=TimestepPolicy(constraints=(CFL(params["cfl"]),
                                                              ForceCriterion(),
                                                              EnergyCriterion())),
                         box=Box(lo=[0.0, 0.0, 0.0], hi=[1.0, ny * a, ny * a]),
                         name=self.name)
        sim.checks += [MaterialInterface(st["inner"]["mat_id"], params["mixing_limit"],
                                         geometry="slab"),
                       PressureSpread(params["P0"], params["pressure_limit"]),
                       EosRange(fraction=0.01)]
        return sim
