r"""Kelvin–Helmholtz instability on McNally et al.'s smooth set-up (2D, periodic).

``sphkit run kelvin-helmholtz``: the periodic unit box of McNally, Lyra &
Passy (2012): a middle strip of density 2 moving at -1/2 between gas of
density 1 moving at +1/2, joined by smooth layers of width ``L`` = 0.025 at
one pressure 5/2 (:func:`sphkit.analysis.kelvin_helmholtz.mcnally_profile`),
seeded with :math:`v_y = 0.01 \sin 4\pi x`. The particles sit on a square
lattice with masses :math:`m_i = \rho(y_i)\,\Delta^2`, so the profile is
exact at the start.

The default kernel is the quintic spline (``kernel``), not the cubic spline
of the other scenes: on the lattice, the cubic spline at ``h_factor`` 1.2
resists the sliding of the particles' columns like an elastic solid. A seed
:math:`v_y \propto \sin 4\pi x` in uniform gas at rest, a steady flow,
swings back as a shear wave (its amplitude through zero at t = 0.4, at
64^2 and 128^2 alike: the stiffness does not fall with the spacing), and
that stiffness holds back the mode here (with it, an inviscid run at 64^2
grows at 0.08 of the linear rate; with the quintic spline at 0.81). The
quintic spline's stiffness is about twelve times smaller (in the squared
frequency; at 32^2 the same seed keeps 0.94 of itself to t = 0.3, against
0.45 with the cubic spline).

The measure is McNally et al.'s amplitude of the seeded mode in
:math:`v_y` (:func:`~sphkit.analysis.kelvin_helmholtz.mode_amplitude`) at
every output. Its reference is the linear growth rate of that mode on
these profiles, :math:`\sigma = 2.83` for the defaults
(:func:`~sphkit.analysis.kelvin_helmholtz.linear_growth_rate`: the
linearised compressible Euler equations, solved here); the check
``kh-growth`` (:class:`KHGrowth`) fits the measured growth in the linear
phase and judges it against :math:`\sigma`.
"""
from __future__ import annotations

import numpy as np

from sphkit import Box, IdealGas, Particles, Simulation, TimestepPolicy, get_integrator, get_kernel
from sphkit.checks import Check
from sphkit.errors import ParameterError
from sphkit.ics import cubic_lattice, lattice_axis
from sphkit.scenarios import Param, Scenario, check_positive
from sphkit.smoothing import AdaptiveH
from sphkit.switches import RECOMMENDED
from sphkit.timestep import CFL, EnergyCriterion, ForceCriterion

from ._scheme import check_scheme, label, scheme_params, viscosity

__all__ = ["KelvinHelmholtz", "KHGrowth"]


class KelvinHelmholtz(Scenario):
    """McNally et al.'s smooth Kelvin–Helmholtz set-up, density contrast 2."""

    name = "kelvin-helmholtz"
    description = ("Kelvin-Helmholtz instability on McNally et al.'s (2012) smooth set-up "
                   "(2D, contrast 2): the mode's growth against the linear rate")
    params = {
        "n": Param(128, "", "particles per box side (a square lattice; masses follow rho)"),
        "contrast": Param(2.0, "", "density of the middle strip over the outer gas's (1)"),
        "L": Param(0.025, "length", "width of the smooth layers"),
        "pressure": Param(2.5, "", "the pressure everywhere"),
        "gamma": Param(5.0 / 3.0, "", "adiabatic index"),
        "seed_amplitude": Param(0.01, "", "amplitude of the seed v_y = A sin(4 pi x)"),
        "kernel": Param("quintic", "", "smoothing kernel (any registered name; the cubic "
                        "spline's lattice is too stiff in shear for the mode to grow)"),
        "h_factor": Param(1.2, "", "eta in h = eta (m/rho)^(1/2) (adaptive h)"),
        "integrator": Param("leapfrog", "", "time integrator (any registered name)"),
        "cfl": Param(0.3, "", "Courant number"),
        **scheme_params(alpha=1.0, beta=2.0, scheme=RECOMMENDED),
        "t_end": Param(1.5, "time", "end time (McNally et al. show the growth to t = 1.5)"),
        "n_outputs": Param(30, "", "output times, evenly spaced (the growth is fitted on them)"),
    }

    def check(self, params):
        from .shocktube import check_component_names

        check_component_names(params)
        check_scheme(params)
        n = params["n"]
        if n < 32:
            raise ParameterError(f"n = {n}; expected >= 32 particles per side (the layers, "
                                 "L = 0.025, need a few spacings)")
        if n > 2048:
            raise ParameterError(f"n = {n}; expected at most 2048 per side on one machine")
        check_positive(params, ("contrast", "L", "pressure", "seed_amplitude", "h_factor", "cfl"))
        if not params["L"] <= 0.1:
            raise ParameterError(f"L = {params['L']}; expected <= 0.1 (the layers at y = 1/4 "
                                 "and 3/4 must stay apart)")
        if not params["gamma"] > 1:
            raise ParameterError(f"gamma = {params['gamma']}; expected > 1")
        if not params["seed_amplitude"] <= 0.05:
            raise ParameterError(f"seed_amplitude = {params['seed_amplitude']}; expected "
                                 "<= 0.05 (the growth is judged in the linear phase)")
        if params["n_outputs"] < 10:
            raise ParameterError(f"n_outputs = {params['n_outputs']}; expected >= 10 (the "
                                 "growth is fitted on the outputs)")
        from sphkit.memory import check_memory
        from sphkit.smoothing import check_smoothing_factor, expected_neighbours
        kernel = get_kernel(params["kernel"], 2)
        check_smoothing_factor(params["h_factor"], kernel, "h_factor")
        # the step ~ 1/n: measured 1770 steps at n = 128 to t = 1.5
        check_memory(n * n, expected_neighbours(params["h_factor"], kernel), 2,
                     "n (particles per box side)", steps=9.2 * n * params["t_end"])

    def swift_units(self, params):
        """The set-up is dimensionless: its units are taken as 1 cm, 1 g, 1 s."""
        return {"length": 1.0, "mass": 1.0, "time": 1.0}

    def profile(self, params, y):
        from sphkit.analysis.kelvin_helmholtz import mcnally_profile
        return mcnally_profile(y, rho1=1.0, rho2=params["contrast"], L=params["L"])

    def growth_rate(self, params):
        """The linear growth rate of the seeded mode (k = 4 pi) on these profiles."""
        from sphkit.analysis.kelvin_helmholtz import linear_growth_rate
        return linear_growth_rate(gamma=params["gamma"], pressure=params["pressure"],
                                  rho2=params["contrast"], L=params["L"])

    def initial_particles(self, params):
        n = params["n"]
        dx = 1.0 / n
        x = cubic_lattice(lattice_axis(n, dx), 2)
        rho, vx, _ = self.profile(params, x[:, 1])
        v = np.stack([vx, params["seed_amplitude"] * np.sin(4 * np.pi * x[:, 0])], axis=1)
        return Particles(x=x, v=v, m=rho * dx * dx,
                         u=params["pressure"] / ((params["gamma"] - 1.0) * rho),
                         h=np.full(n * n, params["h_factor"] * dx), rho=rho)

    def build(self, params):
        sim = Simulation(
            particles=self.initial_particles(params), kernel=get_kernel(params["kernel"], 2),
            eos=IdealGas(params["gamma"]), viscosity=viscosity(params),
            integrator=get_integrator(params["integrator"]),
            timestep=TimestepPolicy(constraints=(CFL(params["cfl"]), ForceCriterion(),
                                                 EnergyCriterion())),
            smoothing=AdaptiveH(eta=params["h_factor"]), box=Box(lo=[0.0, 0.0], hi=[1.0, 1.0]),
            name=self.name)
        sim.checks.append(KHGrowth(self.growth_rate(params), params["seed_amplitude"]))
        return sim

    def figures(self, recorder, params, directory):
        """growth.png: the mode amplitude against time, with the linear rate;
        density.png: the density at the last output."""
        from pathlib import Path

        from sphkit.analysis.kelvin_helmholtz import mode_amplitude
        from sphkit.plotting import _plt, save_figure

        plt = _plt()
        t = np.array(recorder.times)
        m = np.array([mode_amplitude(f["x"], f["v"], f["m"] / f["rho"])
                      for f in recorder.frames])
        sigma = self.growth_rate(params)
        fig, ax = plt.subplots(figsize=(6, 4))
        ax.semilogy(t, m, "o-", ms=3, label="SPH: mode amplitude M")
        ts = np.linspace(0.0, t[-1], 200)
        ax.semilogy(ts, params["seed_amplitude"] * np.cosh(sigma * ts), "k--", lw=1,
                    label=f"seed x cosh(sigma t), sigma = {sigma:.3g} (linear rate)")
        ax.set_xlabel("t")
        ax.set_ylabel("M")
        ax.set_ylim(1e-4, 1.0)
        ax.legend(fontsize=8)
        ax.set_title(f"kelvin-helmholtz: n = {params['n']}, {label(params)}",
                     fontsize=9)
        out = [save_figure(fig, Path(directory) / "growth.png")]
        fr = recorder.frames[-1]
        x = np.asarray(fr["x"]) % 1.0
        fig, ax = plt.subplots(figsize=(5.6, 4.6))
        sc = ax.scatter(x[:, 0], x[:, 1], c=fr["rho"], s=72.0 / params["n"], cmap="viridis",
                        linewidths=0)
        ax.set_aspect("equal")
        ax.set_xlim(0, 1)
        ax.set_ylim(0, 1)
        fig.colorbar(sc, ax=ax, label=r"$\rho$")
        ax.set_title(f"kelvin-helmholtz: contrast {params['contrast']:g}, n = {params['n']}, "
                     f"{params['scheme']}, t = {recorder.times[-1]:.3g}", fontsize=9)
        out.append(save_figure(fig, Path(directory) / "density.png"))
        return out

    def study_results(self, params, directory):
        """For studies: ``growth_ratio``, the fitted growth over the linear rate."""
        from ._scheme import check_value
        return check_value(directory, KHGrowth.name, "growth_ratio")

    def study_result_names(self):
        return ("growth_ratio",)


class KHGrowth(Check):
    r"""The seeded mode grows at the linear rate: the growth rate fitted to
    :math:`\ln M(t)` within ``tolerance`` (20 %) of :math:`\sigma`, and
    :math:`M` never below ``kept`` (1/2) of the seed.

    :math:`M` is McNally et al.'s mode amplitude, measured at every output
    (the listing in the detail). The fit: a least-squares slope of
    :math:`\ln M` over the outputs from ``t_start`` (0.25) up to the first at
    which :math:`M` exceeds ``m_max`` (10 times the seed: 0.1, a tenth of the
    velocity jump), at least 3 of them. Why these bounds: on a sharp vortex
    sheet a seed :math:`v_y = v_0` with no displacement evolves as
    :math:`v_0 \cosh\sigma t` at the sheet -- it never falls below the seed,
    and the least-squares slope of :math:`\ln\cosh\sigma t` on outputs every
    0.05 from :math:`t = 0.25` to the first above :math:`\cosh\sigma t = 10`
    is :math:`0.93\,\sigma` for :math:`\sigma = 2.83`, inside the tolerance.
    The smooth layers and the weights away from them may let the amplitude
    dip a little; half the seed is the margin chosen for that. Fails when fewer than 3 outputs lie in the window (the mode
    grew too fast to fit). The linear rate is for inviscid gas: a scheme's
    viscosity slows the growth, and the check says so.
    """

    name = "kh-growth"

    def __init__(self, sigma, seed, tolerance=0.2, t_start=0.25, m_max=None, kept=0.5):
        self.sigma, self.seed, self.tolerance = float(sigma), float(seed), float(tolerance)
        self.kept = float(kept)
        self.t_start = float(t_start)
        self.m_max = 10.0 * self.seed if m_max is None else float(m_max)
        self.rows = []

    def start(self, sim):
        self.rows = [(float(sim.t), self.amplitude(sim))]

    def state(self):
        return {"rows": [list(r) for r in self.rows]}

    def restore(self, state):
        self.rows = [tuple(r) for r in state.get("rows", [])]

    @staticmethod
    def amplitude(sim):
        from sphkit.analysis.kelvin_helmholtz import mode_amplitude
        p = sim.particles
        return mode_amplitude(p.x, p.v, p.m / p.rho)

    def observe(self, sim):
        if sim.t > 0 and (not self.rows or sim.t > self.rows[-1][0]):
            self.rows.append((float(sim.t), self.amplitude(sim)))

    def window(self):
        """The outputs fitted: from ``t_start`` up to the first above ``m_max``."""
        out = []
        for t, m in self.rows:
            if t < self.t_start:
                continue
            out.append((t, m))
            if m > self.m_max:
                break
        return out

    def evaluate(self, sim, report):
        rows = self.window()
        listing = ", ".join(f"{m:.3g}" for _, m in self.rows[1:: max(1, len(self.rows) // 10)])
        if len(rows) < 3:
            return self._result(False, None, self.tolerance,
                                f"{len(rows)} outputs in the linear phase (t >= "
                                f"{self.t_start:g}, up to the first M > {self.m_max:g}): too "
                                f"few to fit -- the mode grew too fast (amplitudes {listing})")
        t = np.array([r[0] for r in rows])
        m = np.array([r[1] for r in rows])
        if not np.all(m > 0):
            return self._result(False, None, self.tolerance, "the mode amplitude vanished")
        rate = float(np.polyfit(t, np.log(m), 1)[0])
        ratio = rate / self.sigma
        m_min = min(mm for _, mm in self.rows)
        kept = m_min >= self.kept * self.seed
        ok = abs(ratio - 1.0) <= self.tolerance and kept
        detail = (f"growth rate {rate:.3g} over t = {t[0]:.3g}-{t[-1]:.3g} (M {m[0]:.3g} -> "
                  f"{m[-1]:.3g}), {ratio:.2f} of the linear rate {self.sigma:.3g}; M by "
                  f"output: {listing}, {self.rows[-1][1]:.3g} at t = {self.rows[-1][0]:.3g}")
        detail += f"; smallest M {m_min:.3g} ({m_min / self.seed:.2f} of the seed)"
        if not kept:
            detail += (f": the mode fell below {self.kept:g} of the seed (the scheme damps "
                       "it before it grows)")
        elif not ok:
            detail += (f": off by more than {self.tolerance:.0%} (the scheme "
                       + ("damps the instability: viscosity on the shear, or the "
                          "contact's surface tension)" if ratio < 1 else
                          "amplifies it: noise, or the step)"))
        return self._result(ok, ratio, 1.0 - self.tolerance, detail)
