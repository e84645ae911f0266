r"""Noh's implosion in 2D and 3D: cold gas streaming into the centre.

``sphkit run noh`` (``--set dim=3``): cold gas (:math:`\rho_0 = 1`,
:math:`p_0 = 10^{-6}`, :math:`\gamma = 5/3`) moving radially inward at speed
1 in a disc (2D, cylindrical implosion) or a ball (3D, spherical), cut from
a square or cubic lattice. The exact solution (Noh 1987): a shock runs out
at :math:`r_s = t/3`; behind it the gas is at rest with

.. math::
    \rho = \rho_0 \left(\frac{\gamma+1}{\gamma-1}\right)^d = 16\ (2D),\ 64\ (3D),
    \qquad u = \tfrac12,

and ahead of it it still falls in at speed 1, compressed by the geometry:
:math:`\rho = \rho_0 (1 + t/r)^{d-1}`. The gas's outer edge falls in
too; the inflow the exact solution assumes holds within
:math:`r < R - t` less one kernel support of the initial h (``R = 1`` the
radius cut; the gas is cold, so the edge's only disturbance is the missing
neighbours of the particles near it), and the reference is NaN beyond.
SPH without artificial conduction heats the gas at the centre ("wall
heating": too little density, too much internal energy there). The check ``noh-plateau`` (:class:`NohPlateau`) judges the
density between the centre and the shock against the exact plateau and
reports the wall heating.
"""
from __future__ import annotations

import numpy as np

from sphkit import IdealGas, Particles, Simulation, TimestepPolicy, get_integrator, get_kernel
from sphkit.checks import Check
from sphkit.errors import ParameterError
from sphkit.ics import cubic_lattice, lattice_axis
from sphkit.scenarios import Param, Scenario, check_positive
from sphkit.smoothing import AdaptiveH
from sphkit.switches import RECOMMENDED
from sphkit.timestep import CFL, EnergyCriterion, ForceCriterion

from ._scheme import check_scheme, scheme_params, viscosity

__all__ = ["NohImplosion", "NohPlateau", "noh_solution"]

#: particles per lattice side (across the diameter) when ``n = 0``
DEFAULT_N = {2: 100, 3: 32}


def noh_solution(r, t, dim, gamma=5.0 / 3.0, rho0=1.0):
    """Noh's exact solution at radius ``r``, time ``t`` > 0: ``(rho, v_r, u)``
    (cold gas ahead of the shock: ``u = 0`` there)."""
    r = np.asarray(r, float)
    rs = 0.5 * (gamma - 1.0) * t
    inside = r < rs
    rho_in = rho0 * ((gamma + 1.0) / (gamma - 1.0)) ** dim
    rho = np.where(inside, rho_in, rho0 * (1.0 + t / np.maximum(r, 1e-300)) ** (dim - 1))
    return rho, np.where(inside, 0.0, -1.0), np.where(inside, 0.5, 0.0)


class NohImplosion(Scenario):
    """Noh's cylindrical (2D) or spherical (3D) implosion of a disc or ball of cold gas."""

    name = "noh"
    description = ("Noh's implosion, cylindrical (2D) or spherical (3D): cold gas falls in "
                   "at speed 1, plateau density 16 or 64 behind the shock")
    params = {
        "dim": Param(2, "", "2 (cylindrical implosion) or 3 (spherical)"),
        "n": Param(0, "", "lattice particles across the diameter (0: 100 in 2D, 32 in 3D)"),
        "gamma": Param(5.0 / 3.0, "", "adiabatic index"),
        "p0": Param(1e-6, "", "pressure of the cold gas"),
        "kernel": Param("cubic", "", "smoothing kernel (any registered name)"),
        "h_factor": Param(1.2, "", "eta in h = eta (m/rho)^(1/dim) (adaptive h)"),
        "integrator": Param("leapfrog", "", "time integrator (any registered name)"),
        "cfl": Param(0.3, "", "Courant number"),
        **scheme_params(alpha=1.0, beta=2.0, scheme=RECOMMENDED),
        "t_end": Param(0.6, "time", "end time (the shock at r = t/3 for gamma = 5/3)"),
        "n_outputs": Param(3, "", "output times, evenly spaced"),
    }

    def lattice_n(self, params):
        return params["n"] or DEFAULT_N.get(params["dim"], 0)

    def check(self, params):
        from .shocktube import check_component_names

        check_component_names(params)
        check_scheme(params)
        d = params["dim"]
        if d not in (2, 3):
            raise ParameterError(f"dim = {d}; expected 2 or 3 (the planar implosion is the "
                                 "Riemann problem: sphkit run sod --set preset=noh)")
        n = self.lattice_n(params)
        if params["n"] < 0 or n < 16:
            raise ParameterError(f"n = {params['n']}; expected >= 16 lattice particles across "
                                 "the diameter, or 0 for the default")
        if n ** d > 4_000_000:
            raise ParameterError(f"n = {n} in {d}D is {n ** d} lattice points; expected at "
                                 "most 4e6 on one machine")
        check_positive(params, ("gamma", "p0", "h_factor", "cfl"))
        if not params["gamma"] > 1:
            raise ParameterError(f"gamma = {params['gamma']}; expected > 1")
        if not params["p0"] <= 1e-3:
            raise ParameterError(f"p0 = {params['p0']}; expected <= 1e-3 (the exact "
                                 "solution is for cold gas)")
        kernel = get_kernel(params["kernel"], d)
        from sphkit.memory import check_memory
        from sphkit.smoothing import check_smoothing_factor, expected_neighbours
        check_smoothing_factor(params["h_factor"], kernel, "h_factor")
        # the disc or ball cut from the lattice: pi/4 or pi/6 of n^d
        npart = int((np.pi / 4.0 if d == 2 else np.pi / 6.0) * n ** d)
        check_memory(npart, expected_neighbours(params["h_factor"], kernel), d,
                     "n (lattice particles across the diameter)")
        # the reference must hold up to the shock: the edge's disturbance (R - t less
        # one support of the ambient h) must stay outside it
        reach = kernel.support * params["h_factor"] * 2.0 / n
        rs = 0.5 * (params["gamma"] - 1.0) * params["t_end"]
        if not 1.0 - params["t_end"] - reach > rs:
            t_max = (1.0 - reach) / (1.0 + 0.5 * (params["gamma"] - 1.0))
            raise ParameterError(f"t_end = {params['t_end']}: the gas's outer edge (radius 1, "
                                 f"falling in at speed 1) would disturb the flow up to the "
                                 f"shock (r = {rs:.3g}); expected t_end <= {t_max:.3g}")

        # the plateau the check judges, 0.4 r_s < r < r_s - 2 s h_s, must exist
        rho_s = ((params["gamma"] + 1.0) / (params["gamma"] - 1.0)) ** d
        h_s = params["h_factor"] * (2.0 / n) / rho_s ** (1.0 / d)
        if not 0.6 * rs > 2.0 * kernel.support * h_s:
            raise ParameterError(
                f"n = {n}, t_end = {params['t_end']}: the shock (r = {rs:.3g}) leaves no "
                f"plateau clear of it and of the centre (two kernel supports at the plateau "
                f"density, {2.0 * kernel.support * h_s:.3g}, exceed 0.6 r_s); expected a "
                "finer lattice or a later t_end")

    def swift_units(self, params):
        """The implosion is dimensionless: its units are taken as 1 cm, 1 g, 1 s."""
        return {"length": 1.0, "mass": 1.0, "time": 1.0}

    def initial_particles(self, params):
        d, n = params["dim"], self.lattice_n(params)
        dx = 2.0 / n
        x = cubic_lattice(lattice_axis(n, dx, lo=-1.0), d)
        r = np.linalg.norm(x, axis=1)
        x, r = x[r < 1.0], r[r < 1.0]
        npart = len(x)
        u0 = params["p0"] / (params["gamma"] - 1.0)
        return Particles(x=x, v=-x / r[:, None], m=np.full(npart, dx ** d),
                         u=np.full(npart, u0), h=np.full(npart, params["h_factor"] * dx),
                         rho=np.ones(npart))

    def valid_radius(self, params, t):
        """Within this radius the gas has not felt its outer edge by time ``t``."""
        n = self.lattice_n(params)
        support = get_kernel(params["kernel"], params["dim"]).support
        return 1.0 - t - support * params["h_factor"] * 2.0 / n

    def build(self, params):
        d, g = params["dim"], params["gamma"]

        def reference(t, parts):
            r = np.linalg.norm(parts.x, axis=1)
            if t <= 0:
                rho, vr, u = np.ones_like(r), -np.ones_like(r), np.zeros_like(r)
            else:
                rho, vr, u = noh_solution(r, t, d, g)
            out = r > self.valid_radius(params, t)
            v = vr[:, None] * parts.x / np.where(r > 0, r, 1.0)[:, None]
            v[out] = np.nan
            return {"rho": np.where(out, np.nan, rho), "v": v}

        sim = Simulation(
            particles=self.initial_particles(params), kernel=get_kernel(params["kernel"], d),
            eos=IdealGas(g), viscosity=viscosity(params),
            integrator=get_integrator(params["integrator"]),
            timestep=TimestepPolicy(constraints=(CFL(params["cfl"]), ForceCriterion(),
                                                 EnergyCriterion())),
            smoothing=AdaptiveH(eta=params["h_factor"]), reference=reference,
            name=self.name)
        sim.checks.append(NohPlateau(self, params))
        return sim

    def study_results(self, params, directory):
        """For studies: ``plateau_error``, the plateau's relative density error."""
        from ._scheme import check_value
        return check_value(directory, NohPlateau.name, "plateau_error")

    def study_result_names(self):
        return ("plateau_error",)

    def study_error_names(self):
        return ("plateau_error",)

    def figures(self, recorder, params, directory):
        from sphkit.plotting import _plt, save_figure
        from pathlib import Path

        plt = _plt()
        t, fr = recorder.times[-1], recorder.frames[-1]
        r = np.linalg.norm(fr["x"], axis=1)
        fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4))
        rs = np.linspace(1e-3, self.valid_radius(params, t), 600)
        rho, _, u = noh_solution(rs, t, params["dim"], params["gamma"])
        a.plot(r, fr["rho"], ".", ms=1.5, alpha=0.4, label=f"SPH t = {t:.3g}")
        a.plot(rs, rho, "k-", lw=1.2, label="exact")
        b.plot(r, fr["u"], ".", ms=1.5, alpha=0.4)
        b.plot(rs, u, "k-", lw=1.2)
        a.set_xlabel("r"), b.set_xlabel("r"), a.set_ylabel(r"$\rho$"), b.set_ylabel("u")
        a.set_xlim(0, 0.6), b.set_xlim(0, 0.6)
        a.legend(fontsize=8)
        fig.suptitle(f"noh: {params['dim']}D, n = {self.lattice_n(params)}", fontsize=9)
        return [save_figure(fig, Path(directory) / "profiles.png")]


class NohPlateau(Check):
    r"""Behind the shock the gas sits at the exact plateau density, within
    ``tolerance`` (5 %), at the end.

    The plateau is judged on the particles with
    :math:`0.4\,r_s < r < r_s - 2 s h_s` (:math:`r_s = (\gamma-1)t/2` the
    shock's radius, :math:`h_s = \eta (m/\rho_s)^{1/d}` the smoothing length
    at the plateau density :math:`\rho_s`, ``s`` the kernel's support): clear
    of the smeared shock and of the centre. Its mean density against
    :math:`\rho_s` (16 in 2D, 64 in 3D) is the measure. The wall heating is
    reported beside it (not judged): the mean density and internal energy of
    the particles within :math:`0.4\,r_s` against the exact 16 or 64 and 1/2.
    Fails when the zone holds fewer than 10 particles (the set-up is refused
    before the run when the zone is empty at ``t_end``).
    """

    name = "noh-plateau"

    def __init__(self, scenario, params, tolerance=0.05):
        self.scenario, self.params, self.tolerance = scenario, params, float(tolerance)

    def measure(self, sim):
        """``(plateau mean / exact, its count, centre rho / exact, centre u / 0.5, r_s)``."""
        p, prm = sim.particles, self.params
        d, g = prm["dim"], prm["gamma"]
        t = sim.t
        rs = 0.5 * (g - 1.0) * t
        rho_s = ((g + 1.0) / (g - 1.0)) ** d
        m = float(np.median(p.m))
        h_s = prm["h_factor"] * (m / rho_s) ** (1.0 / d)
        r = np.linalg.norm(p.x, axis=1)
        zone = (r > 0.4 * rs) & (r < rs - 2.0 * sim.kernel.support * h_s)
        core = r < 0.4 * rs
        plateau = float(p.rho[zone].mean()) / rho_s if zone.any() else float("nan")
        c_rho = float(p.rho[core].mean()) / rho_s if core.any() else float("nan")
        c_u = float(p.u[core].mean()) / 0.5 if core.any() else float("nan")
        return plateau, int(zone.sum()), c_rho, c_u, rs

    def evaluate(self, sim, report):
        plateau, count, c_rho, c_u, rs = self.measure(sim)
        rho_s = ((self.params["gamma"] + 1.0) / (self.params["gamma"] - 1.0)) ** \
            self.params["dim"]
        if count < 10:     # a plateau the run cannot show is no plateau shown
            return self._result(False, None, self.tolerance,
                                f"{count} particles on the plateau (r_s = {rs:.3g}): too "
                                "few to show it; a finer lattice or a later t_end")
        err = abs(plateau - 1.0)
        ok = err <= self.tolerance
        detail = (f"plateau density {plateau * rho_s:.4g} (exact {rho_s:.4g}: "
                  f"{plateau - 1.0:+.1%}) over {count} particles behind the shock "
                  f"(r_s = {rs:.3g}); wall heating: within 0.4 r_s density {c_rho:.2f} and "
                  f"internal energy {c_u:.2f} of the exact")
        if not ok:
            detail += (f": the plateau is off by more than {self.tolerance:.0%} (the shock's "
                       "jump is not captured: viscosity, resolution or wall heating)")
        return self._result(ok, err, self.tolerance, detail)
