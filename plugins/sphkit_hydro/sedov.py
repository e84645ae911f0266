r"""Sedov–Taylor: a point blast in cold gas, against the similarity solution.

``sphkit run sedov``: energy :math:`E` deposited at the centre of a periodic
box of uniform gas (:math:`\rho_0`, a pressure :math:`10^{-6}` of the
blast's) drives a strong shock, whose radius grows as
:math:`R = \xi_0 (E t^2/\rho_0)^{1/(d+2)}` with the density just behind it
:math:`\rho_0(\gamma+1)/(\gamma-1)` and a near-vacuum inside
(:class:`sphkit.analysis.sedov.SedovSolution`). The run ends when
:math:`R` reaches ``r_end`` of the box side; the reference is the
similarity solution at every particle (the report's L1 errors), and the
check ``sedov-shock`` asks that the shock be where the solution puts it and
be a shock (:class:`SedovShock`).
"""
from __future__ import annotations

import numpy as np

from sphkit import (Box, IdealGas, Particles, Simulation, TimestepPolicy,
                    get_integrator, get_kernel)
from sphkit.checks import Check
from sphkit.errors import ParameterError
from sphkit.ics import cubic_lattice, lattice_axis
from sphkit.scenarios import Param, Scenario, check_positive
from sphkit.switches import scheme_param, scheme_viscosity
from sphkit.smoothing import AdaptiveH
from sphkit.timestep import CFL, EnergyCriterion, ForceCriterion

__all__ = ["SedovBlast", "SedovShock"]



def _integrator(params):
    """The integrator's name: ``auto`` is leapfrog-bins in 3D (individual
    steps: 0.27x the global leapfrog's wall time at 48^3, 0.41x at 32^3) and
    the leapfrog in 2D (64^2: 0.83x in one back-to-back pair, not clearly less;
    docs/user-guide.md, "Individual time steps")."""
    name = params["integrator"]
    if name == "auto":
        return "leapfrog-bins" if params["dim"] == 3 else "leapfrog"
    return name

class SedovBlast(Scenario):
    """A Sedov–Taylor blast on a lattice in a periodic box of side 1."""

    name = "sedov"
    description = ("Sedov-Taylor point blast (2D or 3D, periodic box), against the "
                   "similarity solution")
    params = {
        "dim": Param(2, "", "2 (cylindrical blast) or 3 (spherical)"),
        "n": Param(64, "", "particles per box side (a square or cubic lattice)"),
        "gamma": Param(5.0 / 3.0, "", "adiabatic index"),
        "energy": Param(1.0, "", "blast energy E (per unit length in 2D)"),
        "rho0": Param(1.0, "", "ambient density"),
        "p_ratio": Param(1e-6, "", "ambient pressure over the blast's mean pressure "
                         "(gamma-1) E / V_box: the gas is cold"),
        "r_end": Param(0.3, "length", "shock radius at the end (the box side is 1)"),
        "kernel": Param("cubic", "", "smoothing kernel (any registered name)"),
        "h_factor": Param(1.2, "", "eta in h = eta (m/rho)^(1/dim)"),
        "integrator": Param("auto", "", "time integrator (any registered name; auto: "
                            "leapfrog-bins, individual time steps, in 3D, where they "
                            "cost less, and the global leapfrog in 2D)"),
        "cfl": Param(0.3, "", "Courant number"),
        "alpha": Param(1.0, "", "Monaghan viscosity alpha"),
        "beta": Param(2.0, "", "Monaghan viscosity beta"),
        "scheme": scheme_param(),
        "n_outputs": Param(3, "", "output times, evenly spaced"),
    }

    def check(self, params):
        from .shocktube import check_component_names

        if params["integrator"] != "auto":
            check_component_names(params)
        else:
            check_component_names(params, keys=("kernel",))
        if params["dim"] not in (2, 3):
            raise ParameterError(f"dim = {params['dim']}; expected 2 or 3 (the planar "
                                 "blast is a Riemann problem: scenario 'sod')")
        if params["n"] < 32:
            raise ParameterError(f"n = {params['n']}; expected >= 32 particles per side "
                                 "(fewer leave the shock unresolved), e.g. n = 64")
        if params["n"] ** params["dim"] > 4_000_000:
            raise ParameterError(f"n = {params['n']} in {params['dim']}D is "
                                 f"{params['n'] ** params['dim']} particles; expected at most "
                                 "4e6 on one machine")
        check_positive(params, ("gamma", "energy", "rho0", "p_ratio", "h_factor", "cfl"))
        from sphkit.memory import check_memory
        from sphkit.smoothing import check_smoothing_factor, expected_neighbours
        kernel = get_kernel(params["kernel"], params["dim"])
        check_smoothing_factor(params["h_factor"], kernel, "h_factor")
        # measured: 192 steps at n = 64 in 2D, in proportion to n (the CFL step ~ h)
        check_memory(params["n"] ** params["dim"], expected_neighbours(params["h_factor"], kernel),
                     params["dim"], "n (particles per box side)",
                     steps=3.0 * params["n"] if params["dim"] == 2 else None)
        if not params["gamma"] > 1:
            raise ParameterError(f"gamma = {params['gamma']}; expected > 1")
        if not params["p_ratio"] < 1e-2:
            raise ParameterError(f"p_ratio = {params['p_ratio']}; expected < 1e-2 (the "
                                 "similarity solution is for a strong shock into cold gas)")
        # the shock must stay clear of its periodic images and span several h
        dx = 1.0 / params["n"]
        support = get_kernel(params["kernel"], params["dim"]).support
        reach = support * params["h_factor"] * dx
        if 8 * dx > 0.5 - 2 * reach:
            # no r_end fits: the kernel is too wide for this lattice
            n_min = int(np.ceil(16 + 4 * support * params["h_factor"] - 1e-9))
            raise ParameterError(
                f"n = {params['n']} with h_factor = {params['h_factor']} ({params['kernel']}) "
                f"leaves no room for the blast: 8 spacings ({8 * dx:.3g}) exceed the box "
                f"half-side less two kernel supports ({0.5 - 2 * reach:.3g}); expected "
                f"n >= {n_min} at this h_factor, or a smaller h_factor")
        if not 8 * dx <= params["r_end"] <= 0.5 - 2 * reach:
            raise ParameterError(f"r_end = {params['r_end']}; expected between "
                                 f"{8 * dx:.3g} (8 spacings) and {0.5 - 2 * reach:.3g} (the box "
                                 "half-side less two kernel supports)")

    def swift_units(self, params):
        """The blast is dimensionless: its units are taken as 1 cm, 1 g, 1 s."""
        return {"length": 1.0, "mass": 1.0, "time": 1.0}

    def solution(self, params):
        from sphkit.analysis.sedov import SedovSolution
        return SedovSolution(params["gamma"], params["dim"], params["energy"], params["rho0"])

    def t_end(self, params):
        sol = self.solution(params)
        d = params["dim"]
        return float(np.sqrt(params["rho0"] / params["energy"])
                     * (params["r_end"] / sol.xi0) ** ((d + 2) / 2.0))

    def initial_particles(self, params):
        d, n = params["dim"], params["n"]
        dx = 1.0 / n
        x = cubic_lattice(lattice_axis(n, dx, lo=-0.5), d)
        m = np.full(len(x), params["rho0"] * dx ** d)
        h0 = params["h_factor"] * dx
        # the energy goes to the particles within one kernel support of the centre,
        # weighted by the kernel (the lattice has no particle at r = 0)
        kernel = get_kernel(params["kernel"], d)
        r = np.linalg.norm(x, axis=1)
        w = kernel.w(r, np.full(len(r), h0))
        w = w / w.sum()
        # u0 = p0 / ((gamma - 1) rho0) with p0 = p_ratio (gamma - 1) E / V, V = 1
        u0 = params["p_ratio"] * params["energy"] / params["rho0"]
        u = u0 + params["energy"] * w / m
        return Particles(x=x, v=np.zeros_like(x), m=m, u=u, h=np.full(len(x), h0),
                         rho=np.full(len(x), params["rho0"]))

    def build(self, params):
        d = params["dim"]
        particles = self.initial_particles(params)
        sol = self.solution(params)
        g = params["gamma"]

        def reference(t, parts):
            if t <= 0:   # a point blast: no reference at the start
                nan = np.full(parts.n, np.nan)
                return {"rho": nan, "p": nan, "v": np.full((parts.n, d), np.nan)}
            r = np.linalg.norm(parts.x, axis=1)
            f = sol.sample(r, t)
            rhat = parts.x / np.where(r > 0, r, 1.0)[:, None]
            return {"rho": f["rho"], "p": f["p"], "v": f["v"][:, None] * rhat}

        sim = Simulation(
            particles=particles, kernel=get_kernel(params["kernel"], d), eos=IdealGas(g),
            viscosity=scheme_viscosity(params["scheme"], params["alpha"], params["beta"]),
            integrator=get_integrator(_integrator(params)),
            timestep=TimestepPolicy(constraints=(CFL(params["cfl"]), ForceCriterion(),
                                                 EnergyCriterion())),
            smoothing=AdaptiveH(eta=params["h_factor"]),
            box=Box(lo=[-0.5] * d, hi=[0.5] * d), reference=reference, name=self.name)
        sim.checks.append(SedovShock(self, params))
        return sim


    def figures(self, recorder, params, directory):
        from sphkit.plotting import radial_profile_figure

        return [radial_profile_figure(recorder, self.solution(params), directory,
                                      title=f"sedov: {params['dim']}D, n = {params['n']} per "
                                      "side")]


class SedovShock(Check):
    r"""The shock is where the similarity solution puts it, and it is a shock,
    at every output time.

    From the radial density profile (bins of half the ambient smoothing
    length :math:`h_0`) at an output: the radius of its maximum must lie
    within ``limit`` (1.5) :math:`h_0` of :math:`R(t)`, and the maximum must
    rise at least a third of the jump :math:`\Delta\rho = 2\rho_0/(\gamma-1)`
    above the ambient density. Every output at which the shock has run at
    least 8 spacings (the shortest ``r_end`` the scene accepts; before that the
    shell is not resolved yet) is judged, not only the last; the worst is
    reported. SPH smears the thin shell; measured at the
    defaults (R = 0.3): n = 32, maximum 2.31 (0.44 of the jump) 0.75 h0
    inside R; n = 64, 2.83 (0.61) 0.25 h0 inside; n = 48 with six outputs,
    from R = 8.3 spacings on, 0.38-0.58 of the jump within 0.74 h0. Without
    artificial viscosity (``alpha = beta = 0``, n = 32) the particles stream
    through each other: maximum 1.73 (0.24 of the jump) 1.7 h0 inside R --
    the L1 error alone (0.202 against 0.116) would not have told.
    """

    name = "sedov-shock"
    #: the shock is judged once it has run this many spacings
    min_spacings = 8.0

    def __init__(self, scenario, params, limit=1.5):
        self.scenario, self.params, self.limit = scenario, params, float(limit)
        self._rows = []

    def start(self, sim):
        self._rows = []

    def state(self):
        return {"rows": [list(r) for r in self._rows]}

    def restore(self, state):
        self._rows = [tuple(r) for r in state.get("rows", [])]

    def profile(self, sim):
        """Radial bins (of h0 / 2) of the density: ``(centres, mean rho)``."""
        h0 = self.params["h_factor"] / self.params["n"]
        p = sim.particles
        r = np.linalg.norm(p.x, axis=1)
        edges = np.arange(0.0, 0.5 + 0.5 * h0, 0.5 * h0)
        k = np.digitize(r, edges) - 1
        ok = (k >= 0) & (k < len(edges) - 1)
        total = np.bincount(k[ok], weights=p.rho[ok], minlength=len(edges) - 1)
        count = np.bincount(k[ok], minlength=len(edges) - 1)
        mean = np.where(count > 0, total / np.maximum(count, 1), np.nan)
        return 0.5 * (edges[1:] + edges[:-1]), mean

    def measure(self, sim, t):
        """``(t, R, r_max, rho_max, off, rise)`` of the profile now."""
        p = self.params
        h0 = p["h_factor"] / p["n"]
        R = self.scenario.solution(p).shock_radius(t)
        centres, rho = self.profile(sim)
        k = int(np.nanargmax(rho))
        jump = 2.0 * p["rho0"] / (p["gamma"] - 1.0)
        return (float(t), float(R), float(centres[k]), float(rho[k]),
                float(abs(centres[k] - R) / h0), float((rho[k] - p["rho0"]) / jump))

    def observe(self, sim):
        if sim.t <= 0 or sim.last is None:
            return
        R = self.scenario.solution(self.params).shock_radius(sim.t)
        if R >= self.min_spacings / self.params["n"]:
            self._rows.append(self.measure(sim, sim.t))

    def evaluate(self, sim, report):
        p = self.params
        rows = list(self._rows)
        if not rows or rows[-1][0] < report.t_end:
            rows.append(self.measure(sim, report.t_end))
        bad = [r for r in rows if r[4] > self.limit or r[5] < 1.0 / 3.0]
        t, R, rk, rho_k, off, rise = bad[0] if bad else max(rows, key=lambda r: r[4])
        jump = 2.0 * p["rho0"] / (p["gamma"] - 1.0)
        when = "" if t == rows[-1][0] else f" at t = {t:.4g}"
        detail = (f"density maximum {rho_k:.3g} at r = {rk:.3g}{when}: {off:.2g} h0 from "
                  f"R = {R:.3g}, {rise:.2f} of the jump to {p['rho0'] + jump:.3g}")
        if len(rows) > 1:
            detail += f" ({len(rows)} outputs judged)"
        if bad:
            detail += (f" (expected within {self.limit:g} h0 and at least 1/3 of the jump: "
                       "the shock is misplaced or not captured -- viscosity, step or "
                       "resolution)")
        return self._result(not bad, off, self.limit, detail)
