r"""The Gresho–Chan vortex: a steady, rotating flow held by its pressure gradient.

``sphkit run gresho``: a 2D periodic unit box of gas at :math:`\rho = 1`,
:math:`\gamma = 5/3`, rotating about the centre with (Gresho & Chan 1990)

.. math::
    v_\phi = 5r \ (r < 0.2),\quad 2 - 5r \ (0.2 \le r < 0.4),\quad 0 \ (r \ge 0.4),

.. math::
    P = 5 + \tfrac{25}{2} r^2 \ (r < 0.2),\quad
        9 + \tfrac{25}{2} r^2 - 20 r + 4 \ln 5r \ (0.2 \le r < 0.4),\quad
        3 + 4 \ln 2 \ (r \ge 0.4),

so that :math:`dP/dr = \rho v_\phi^2 / r` everywhere: the flow is an exact,
steady solution of the Euler equations. It is a hard test of SPH: the
particles shear past each other, the artificial viscosity acts on the
shear (Balsara 1995; Cullen & Dehnen 2010) and the zeroth-order error of
SPH's pressure gradient scatters them, so the profile decays. The reference
is the initial state itself; the run ends at ``t_end`` (1: about 0.8 of a
turn at the velocity peak). The measure is the mean over the particles
within ``r < 0.5`` of :math:`|v_{\phi,i} - v_\phi(r_i)|`, judged by the check
``gresho-vphi`` (:class:`GreshoProfile`).

Built as: a square lattice (``n`` per side), the exact pressure profile,
the kernel, adaptive h (``eta = h_factor``), the leapfrog with the CFL,
force and energy criteria, and the scheme of :mod:`._scheme` (by default
the recommended ``cullen-dehnen``, :data:`sphkit.switches.RECOMMENDED`;
``scheme=monaghan`` is the constant ``alpha`` and ``beta``).
"""
from __future__ import annotations

import math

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

__all__ = ["GreshoVortex", "GreshoProfile", "gresho_vphi", "gresho_pressure"]

#: the radius within which the profile is judged
R_JUDGED = 0.5


def gresho_vphi(r):
    """The vortex's azimuthal velocity at radius ``r``."""
    r = np.asarray(r, float)
    return np.where(r < 0.2, 5.0 * r, np.where(r < 0.4, 2.0 - 5.0 * r, 0.0))


def gresho_pressure(r):
    """The pressure that holds the vortex (rho = 1), continuous at r = 0.2 and 0.4."""
    r = np.asarray(r, float)
    inner = 5.0 + 12.5 * r ** 2
    mid = 9.0 + 12.5 * r ** 2 - 20.0 * r + 4.0 * np.log(5.0 * np.maximum(r, 0.2))
    outer = np.full_like(r, 3.0 + 4.0 * math.log(2.0))
    return np.where(r < 0.2, inner, np.where(r < 0.4, mid, outer))


def _centred(x):
    """Positions relative to the vortex's centre, wrapped into the periodic box."""
    return (np.asarray(x, float) + 0.5) % 1.0 - 0.5


def vphi_l1(x, v):
    """``(mean |v_phi - v_phi(r)| over the particles within r < 0.5, their number)``."""
    xc = _centred(x)
    r = np.hypot(xc[:, 0], xc[:, 1])
    inside = r < R_JUDGED
    rr = np.where(r > 0, r, 1.0)
    vphi = (xc[:, 0] * v[:, 1] - xc[:, 1] * v[:, 0]) / rr
    err = np.abs(vphi - gresho_vphi(r))[inside]
    return float(err.mean()), int(inside.sum())


class GreshoVortex(Scenario):
    """The Gresho–Chan vortex on a square lattice in the periodic unit box."""

    name = "gresho"
    description = ("Gresho-Chan vortex (2D, periodic unit box, gamma = 5/3): a steady "
                   "rotating flow, L1 of v_phi against the exact profile")
    params = {
        "n": Param(64, "", "particles per box side (a square lattice)"),
        "gamma": Param(5.0 / 3.0, "", "adiabatic index"),
        "kernel": Param("cubic", "", "smoothing kernel (any registered name)"),
        "h_factor": Param(1.2, "", "eta in h = eta (m/rho)^(1/2) (adaptive h)"),
        "integrator": Param("leapfrog", "", "time integrator (any registered name)"),
        "cfl": Param(0.3, "", "Courant number"),
        **scheme_params(alpha=1.0, beta=2.0, scheme=RECOMMENDED),
        "t_end": Param(1.0, "time", "end time (0.8 of a turn at the velocity peak r = 0.2)"),
        "n_outputs": Param(4, "", "output times, evenly spaced"),
    }

    def check(self, params):
        from .shocktube import check_component_names

        check_component_names(params)
        check_scheme(params)
        if params["n"] < 16:
            raise ParameterError(f"n = {params['n']}; expected >= 16 particles per side "
                                 "(fewer leave the vortex's core, r < 0.2, under 4 spacings)")
        if params["n"] > 2048:
            raise ParameterError(f"n = {params['n']} is {params['n'] ** 2} particles; "
                                 "expected at most 2048 per side on one machine")
        check_positive(params, ("gamma", "h_factor", "cfl"))
        if not params["gamma"] > 1:
            raise ParameterError(f"gamma = {params['gamma']}; expected > 1")
        from sphkit.memory import check_memory
        from sphkit.smoothing import check_smoothing_factor, expected_neighbours
        kernel = get_kernel(params["kernel"], 2)
        check_smoothing_factor(params["h_factor"], kernel, "h_factor")
        # the CFL step ~ h / c: about 14 n steps per unit time (measured: 911 at 64^2)
        check_memory(params["n"] ** 2, expected_neighbours(params["h_factor"], kernel), 2,
                     "n (particles per box side)", steps=14.0 * params["n"] * params["t_end"])

    def swift_units(self, params):
        """The vortex is dimensionless: its units are taken as 1 cm, 1 g, 1 s."""
        return {"length": 1.0, "mass": 1.0, "time": 1.0}

    def initial_particles(self, params):
        n = params["n"]
        dx = 1.0 / n
        x = cubic_lattice(lattice_axis(n, dx, lo=-0.5), 2)
        r = np.hypot(x[:, 0], x[:, 1])
        vphi = gresho_vphi(r)
        v = np.stack([-vphi * x[:, 1] / r, vphi * x[:, 0] / r], axis=1)
        u = gresho_pressure(r) / (params["gamma"] - 1.0)
        return Particles(x=x, v=v, m=np.full(n * n, dx * dx), u=u,
                         h=np.full(n * n, params["h_factor"] * dx), rho=np.ones(n * n))

    def reference(self, t, parts):
        """The steady state: rho = 1, v and p of the vortex, within r < 0.5 (NaN beyond)."""
        xc = _centred(parts.x)
        r = np.hypot(xc[:, 0], xc[:, 1])
        rr = np.where(r > 0, r, 1.0)
        vphi = gresho_vphi(r)
        v = np.stack([-vphi * xc[:, 1] / rr, vphi * xc[:, 0] / rr], axis=1)
        out = r >= R_JUDGED
        v[out] = np.nan
        return {"rho": np.where(out, np.nan, 1.0),
                "p": np.where(out, np.nan, gresho_pressure(r)), "v": v}

    def build(self, params):
        sim = Simulation(
            particles=self.initial_particles(params), kernel=get_kernel(params["kernel"], 2),
            eos=IdealGas(params["gamma"]), viscosity=viscosity(params),
            integrator=get_integrator(params["integrator"]),
            timestep=TimestepPolicy(constraints=(CFL(params["cfl"]), ForceCriterion(),
                                                 EnergyCriterion())),
            smoothing=AdaptiveH(eta=params["h_factor"]),
            box=Box(lo=[-0.5, -0.5], hi=[0.5, 0.5]), reference=self.reference,
            name=self.name)
        sim.checks.append(GreshoProfile(params))
        return sim

    def study_results(self, params, directory):
        """For studies: ``L1_vphi``, the check ``gresho-vphi``'s measure at the end."""
        from ._scheme import check_value
        return check_value(directory, GreshoProfile.name, "L1_vphi")

    def study_result_names(self):
        return ("L1_vphi",)

    def study_error_names(self):
        return ("L1_vphi",)

    def figures(self, recorder, params, directory):
        return [vphi_figure(recorder, directory, f"gresho: n = {params['n']} per side, "
                                                 f"{label(params)}")]


class GreshoProfile(Check):
    r"""The vortex keeps its profile: the mean :math:`|v_{\phi,i} - v_\phi(r_i)|` over the
    particles within :math:`r < 0.5` at the end at most ``limit``.

    The limit is the figure a modern SPH scheme reaches at 64 x 64
    particles, 0.04 (viscosity switches and conduction; e.g. SPHENIX, Borrow
    et al. 2022), taken to fall in proportion to the spacing:
    :math:`0.04 \times 64/n`. The measure is also kept at every output
    (``rows``). Measured with today's scheme (constant ``alpha = 1``,
    ``beta = 2``; docs/hydro-tests.md): 0.193 at 32^2, 0.159 at 64^2 -- the
    shear viscosity and the scatter decay the profile, and the check says so;
    with the recommended switch 0.148 and 0.112.
    """

    name = "gresho-vphi"
    #: the modern scheme's figure at 64 particles per side
    LIMIT_64 = 0.04

    def __init__(self, params):
        self.params = params
        self.limit = self.LIMIT_64 * 64.0 / params["n"]
        self.rows = []

    def start(self, sim):
        self.rows = []

    def state(self):
        return {"rows": [list(r) for r in self.rows]}

    def restore(self, state):
        self.rows = [tuple(r) for r in state.get("rows", [])]

    def observe(self, sim):
        if sim.t > 0:
            l1, _ = vphi_l1(sim.particles.x, sim.particles.v)
            self.rows.append((float(sim.t), l1))

    def evaluate(self, sim, report):
        l1, count = vphi_l1(sim.particles.x, sim.particles.v)
        ok = l1 <= self.limit
        detail = (f"L1(v_phi) {l1:.3g} per particle over the {count} within r < "
                  f"{R_JUDGED:g} at t = {sim.t:.4g}")
        if len(self.rows) > 1:
            detail += " (" + ", ".join(f"{v:.3g} at t = {t:.3g}" for t, v in self.rows[:-1]) \
                + " before)"
        if not ok:
            detail += (f": over {self.limit:.3g} (0.04 x 64/n, a modern scheme's error: "
                       "the viscosity acts on the shear, or the resolution is too coarse)")
        return self._result(ok, l1, self.limit, detail)


def vphi_figure(recorder, directory, title=""):
    """v_phi against r at the last output, the exact profile as a line."""
    from pathlib import Path

    from sphkit.plotting import _plt, save_figure

    plt = _plt()
    t, fr = recorder.times[-1], recorder.frames[-1]
    xc = _centred(fr["x"])
    r = np.hypot(xc[:, 0], xc[:, 1])
    vphi = (xc[:, 0] * fr["v"][:, 1] - xc[:, 1] * fr["v"][:, 0]) / np.where(r > 0, r, 1.0)
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(r, vphi, ".", ms=1.5, alpha=0.5, label=f"SPH t = {t:.3g}")
    rs = np.linspace(0.0, 0.7, 701)
    ax.plot(rs, gresho_vphi(rs), "k-", lw=1.2, label="exact")
    ax.set_xlabel("r")
    ax.set_ylabel(r"$v_\phi$")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=8)
    return save_figure(fig, Path(directory) / "vphi.png")
