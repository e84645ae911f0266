r"""The square test: a dense square in pressure equilibrium with its surroundings.

``sphkit run square``: a periodic unit box (2D) of gas at rest at one
pressure :math:`P = 2.5` (:math:`\gamma = 5/3`), with density 4 inside the
square :math:`|x|, |y| < 1/4` and 1 outside (Saitoh & Makino 2013). The
exact solution is the initial state: nothing moves. Equal-mass particles
on two lattices (spacing :math:`1/n` outside, half that inside) make the
density jump sharp; SPH's density smooths it over a kernel, so the pressure
computed from it jumps at the edges (the "pressure blip"), and in the
standard density-energy formulation the resulting spurious surface tension
pulls the square's corners in, towards a circle. The check ``square-shape``
(:class:`SquareShape`) measures how much of its corners the square keeps and
how many particles have crossed its edge, and reports the pressure blip.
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

__all__ = ["SquareTest", "SquareShape"]

#: the square's half-side
HALF = 0.25


def _centred(x):
    return (np.asarray(x, float) + 0.5) % 1.0 - 0.5


class SquareTest(Scenario):
    """A square of density 4 in gas of density 1 at one pressure, periodic unit box."""

    name = "square"
    description = ("square test (2D, periodic): a square of density 4 in pressure "
                   "equilibrium with gas of density 1 keeps its shape")
    params = {
        "n": Param(64, "", "outer lattice particles per box side (the square's lattice "
                   "has twice as many per length); a multiple of 4"),
        "contrast": Param(4.0, "", "density inside the square over outside (1)"),
        "pressure": Param(2.5, "", "the pressure everywhere"),
        "gamma": Param(5.0 / 3.0, "", "adiabatic index"),
        "kernel": Param("cubic", "", "smoothing kernel (any registered name)"),
        "h_factor": Param(1.2, "", "eta in h = eta (m/rho)^(1/2) (adaptive h)"),
        "integrator": Param("leapfrog", "", "time integrator (any registered name)"),
        "cfl": Param(0.3, "", "Courant number"),
        **scheme_params(alpha=1.0, beta=2.0, scheme=RECOMMENDED),
        "t_end": Param(2.0, "time", "end time (about 4 sound crossings of the square)"),
        "n_outputs": Param(4, "", "output times, evenly spaced"),
    }

    def check(self, params):
        from .shocktube import check_component_names

        check_component_names(params)
        check_scheme(params)
        n = params["n"]
        if n < 16 or n % 4:
            raise ParameterError(f"n = {n}; expected a multiple of 4, >= 16 (the square's "
                                 "edges at +-1/4 fall between lattice cells)")
        if n > 1024:
            raise ParameterError(f"n = {n}; expected at most 1024 per side on one machine")
        if params["contrast"] not in (1.0, 4.0, 9.0, 16.0):
            raise ParameterError(f"contrast = {params['contrast']}; expected 4 (or 1, 9, 16: "
                                 "equal masses need a whole number of lattice refinements, "
                                 "contrast = k^2)")
        check_positive(params, ("pressure", "h_factor", "cfl"))
        if not params["gamma"] > 1:
            raise ParameterError(f"gamma = {params['gamma']}; expected > 1")
        from sphkit.memory import check_memory
        from sphkit.smoothing import check_smoothing_factor, expected_neighbours
        kernel = get_kernel(params["kernel"], 2)
        check_smoothing_factor(params["h_factor"], kernel, "h_factor")
        # 0.75 n^2 outside, contrast x 0.25 n^2 inside; the step ~ 1/n: measured 1701
        # steps at n = 64 to t = 2
        npart = int(round((0.75 + 0.25 * params["contrast"]) * n * n))
        check_memory(npart, expected_neighbours(params["h_factor"], kernel), 2,
                     "n (outer particles per box side)",
                     steps=13.3 * n * params["t_end"])

    def swift_units(self, params):
        """The square is dimensionless: its units are taken as 1 cm, 1 g, 1 s."""
        return {"length": 1.0, "mass": 1.0, "time": 1.0}

    def initial_particles(self, params):
        n, g, P = params["n"], params["gamma"], params["pressure"]
        k = int(round(np.sqrt(params["contrast"])))
        dx = 1.0 / n
        outer = cubic_lattice(lattice_axis(n, dx, lo=-0.5), 2)
        outer = outer[np.max(np.abs(outer), axis=1) > HALF]
        ni = int(round(2 * HALF * n * k))
        inner = cubic_lattice(lattice_axis(ni, dx / k, lo=-HALF), 2)
        x = np.concatenate([outer, inner])
        rho = np.concatenate([np.ones(len(outer)), np.full(len(inner), float(k * k))])
        npart = len(x)
        h = params["h_factor"] * dx / np.sqrt(rho)
        return Particles(x=x, v=np.zeros_like(x), m=np.full(npart, dx * dx),
                         u=P / ((g - 1.0) * rho), h=h, rho=rho)

    def build(self, params):
        particles = self.initial_particles(params)
        contrast, P = params["contrast"], params["pressure"]

        def reference(t, parts):
            inside = np.max(np.abs(_centred(parts.x)), axis=1) < HALF
            return {"rho": np.where(inside, contrast, 1.0), "p": np.full(parts.n, P),
                    "v": np.zeros_like(parts.x)}

        sim = Simulation(
            particles=particles, kernel=get_kernel(params["kernel"], 2),
            eos=IdealGas(params["gamma"]), viscosity=viscosity(params),
            integrator=get_integrator(params["integrator"]),
            timestep=TimestepPolicy(constraints=(CFL(params["cfl"]), ForceCriterion(),
                                                 EnergyCriterion())),
            smoothing=AdaptiveH(eta=params["h_factor"]),
            box=Box(lo=[-0.5, -0.5], hi=[0.5, 0.5]), reference=reference, name=self.name)
        sim.checks.append(SquareShape(params,
                                      dense=np.max(np.abs(particles.x), axis=1) < HALF))
        return sim

    def study_results(self, params, directory):
        """For studies: ``corner_retention``, the check's measure at the end."""
        from ._scheme import check_value
        return check_value(directory, SquareShape.name, "corner_retention")

    def study_result_names(self):
        return ("corner_retention",)

    def figures(self, recorder, params, directory):
        from pathlib import Path

        from sphkit.plotting import _plt, save_figure

        plt = _plt()
        fig, axes = plt.subplots(1, 2, figsize=(10, 4.6))
        for ax, k in zip(axes, (0, -1)):
            fr = recorder.frames[k]
            x = _centred(fr["x"])
            sc = ax.scatter(x[:, 0], x[:, 1], c=fr["rho"], s=1.0, cmap="viridis")
            ax.set_aspect("equal")
            ax.set_title(f"t = {recorder.times[k]:.3g}", fontsize=9)
            fig.colorbar(sc, ax=ax, label=r"$\rho$")
        fig.suptitle(f"square: n = {params['n']}, {label(params)}", fontsize=9)
        return [save_figure(fig, Path(directory) / "square.png")]


class SquareShape(Check):
    r"""The square keeps its shape: at the end its corners have kept at least
    ``retention`` (1/2) of their way out from a circle, and at most ``fraction``
    (1 %) of its particles' number have crossed its edge.

    The corners: :math:`c = \max_i (|x_i| + |y_i|)` over the square's particles
    (those inside it at the start) is :math:`c_0 = 1/2 - \Delta_i` at the start
    (:math:`\Delta_i` the square's lattice spacing: its corner particle sits
    half a spacing in on each axis) and :math:`c_\circ = \sqrt{2/\pi}/2 = 0.399`
    for a circle of the square's area; the retention is
    :math:`(c - c_\circ)/(c_0 - c_\circ)`: 1 for the square kept, 0 for a
    circle. The edge: the square's particles now outside
    :math:`\max(|x|, |y|) < 1/4 + \Delta` plus the outer gas's now inside
    :math:`1/4 - \Delta` (:math:`\Delta = 1/n` the outer spacing), over the
    square's count: a square that grows or shrinks. The pressure blip is
    reported beside them (not judged): the largest :math:`|P_i/P - 1|` at the
    first evaluation and at the end, and how far from the edge it sits.
    """

    name = "square-shape"

    def __init__(self, params, dense, retention=0.5, fraction=0.01):
        self.params, self.retention, self.fraction = params, float(retention), float(fraction)
        self.dense = np.asarray(dense, bool).copy()
        k = int(round(np.sqrt(params["contrast"])))
        self.c0 = 2.0 * HALF - 1.0 / (params["n"] * k)
        self.c_circle = 2.0 * HALF * np.sqrt(2.0 / np.pi)
        self._blip0 = None

    def start(self, sim):
        self._blip0 = None

    def state(self):
        return {"blip0": self._blip0}

    def restore(self, state):
        self._blip0 = state.get("blip0")

    def blip(self, sim):
        """``(max |P/P0 - 1|, its distance from the square's edge in spacings)``."""
        if sim.last is None:
            return None
        dev = np.abs(sim.last.p / self.params["pressure"] - 1.0)
        k = int(np.argmax(dev))
        edge = abs(np.max(np.abs(_centred(sim.particles.x[k]))) - HALF) * self.params["n"]
        return float(dev[k]), float(edge)

    def observe(self, sim):
        if self._blip0 is None:
            b = self.blip(sim)
            self._blip0 = None if b is None else list(b)

    def misplaced(self, sim):
        """The fraction of the square's particle number that has crossed its edge."""
        x = _centred(sim.particles.x)
        d = np.max(np.abs(x), axis=1)
        delta = 1.0 / self.params["n"]
        out = self.dense & (d > HALF + delta)
        inn = ~self.dense & (d < HALF - delta)
        return (int(out.sum()) + int(inn.sum())) / max(int(self.dense.sum()), 1)

    def corner_retention(self, sim):
        """``(retention, c)``: how much of the corners' way out from a circle is kept."""
        x = _centred(sim.particles.x[self.dense])
        c = float(np.max(np.abs(x[:, 0]) + np.abs(x[:, 1])))
        return (c - self.c_circle) / (self.c0 - self.c_circle), c

    def evaluate(self, sim, report):
        frac = self.misplaced(sim)
        keep, c = self.corner_retention(sim)
        ok = keep >= self.retention and frac <= self.fraction
        detail = (f"corners kept {keep:.2f} of their way out from a circle (largest |x| + |y| "
                  f"{c:.3g}: square {self.c0:.3g}, circle {self.c_circle:.3g}), "
                  f"{frac:.2%} of the square's particle number across its edge at "
                  f"t = {sim.t:.4g}")
        end = self.blip(sim)
        if self._blip0 is not None:
            detail += (f"; pressure blip {self._blip0[0]:.3g} at the start "
                       f"({self._blip0[1]:.2g} spacings from the edge)")
        if end is not None:
            detail += f", {end[0]:.3g} at the end ({end[1]:.2g} spacings from the edge)"
        if not ok:
            detail += (f": the square does not keep its shape (expected corners >= "
                       f"{self.retention:g} and at most {self.fraction:.0%} across the edge; "
                       "the pressure blip's surface tension rounds it)")
        return self._result(ok, keep, self.retention, detail)
