r"""Evrard's adiabatic collapse (Evrard 1988) as a scenario: ``sphkit run evrard``.

A cold gas sphere, M = R = G = 1, :math:`\rho = 1/(2\pi r)` (so
:math:`M(<r) = r^2`), u = 0.05, gamma = 5/3, at rest, falls in, bounces in a
shock and re-expands. Continuum energies at t = 0: :math:`E_{pot} = -2/3`,
:math:`E_{th} = 0.05`. Set-up: a cubic lattice cut to the unit sphere and
stretched radially so that the k-th particle by radius sits at
:math:`r = \sqrt{(k + 1/2)/N}` (the discrete M(<r) = r^2); no random
numbers. Cubic spline, AdaptiveH, Monaghan viscosity (alpha 1, beta 2),
self-gravity with the softening following h and its grad-h terms, leapfrog
with the adaptive step. ``tests/plugins/gravity/test_evrard.py`` checks its energies against
the published collapse; it is also a case of ``sphkit check``.
"""
from __future__ import annotations

import numpy as np

from sphkit import (AdaptiveH, CubicSpline, IdealGas, MonaghanViscosity, Particles,
                    Simulation, get_integrator)
from sphkit.errors import ParameterError
from sphkit.ics import lattice_sphere, stretched_sphere
from sphkit.scenarios import Param, Scenario, check_positive

__all__ = ["EvrardCollapse", "evrard_particles"]


def evrard_particles(n_target: int, eta: float = 1.2, u0: float = 0.05) -> Particles:
    """Stretched-lattice Evrard sphere with about ``n_target`` particles (deterministic)."""
    x, _ = lattice_sphere(n_target)           # no particle at the centre
    x, r = stretched_sphere(x, np.sqrt)       # M(<r) = r^2
    n = len(x)
    m = np.full(n, 1.0 / n)
    rho = 1.0 / (2.0 * np.pi * r)
    return Particles(x=x, v=np.zeros_like(x), m=m, u=np.full(n, u0),
                     h=eta * (m / rho) ** (1.0 / 3.0))


class EvrardCollapse(Scenario):
    """Evrard's collapse of a cold, self-gravitating gas sphere."""

    name = "evrard"
    description = "Evrard's adiabatic collapse of a cold gas sphere (self-gravity, shocks)"
    params = {
        "n": Param(1000, "", "about this many particles (a stretched lattice)"),
        "u0": Param(0.05, "", "initial specific internal energy (G M / R units)"),
        "eta": Param(1.2, "", "h = eta (m/rho)^(1/3)"),
        "gravity": Param("auto", "", "self-gravity solver (auto: the direct sum below "
                         "2000 particles, else the tree)", choices=("auto", "direct", "tree")),
        "t_end": Param(1.4, "", "end time (the bounce is at t ~ 0.8-1.2)"),
        "n_outputs": Param(28, "", "output times, evenly spaced"),
        "integrator": Param("leapfrog", "", "time integrator (any registered name; "
                            "leapfrog-bins: individual time steps)"),
    }

    def check(self, params):
        if params["n"] < 100:
            raise ParameterError(f"n = {params['n']}; expected >= 100 (fewer cannot "
                                 "resolve the bounce)")
        check_positive(params, ("u0", "eta", "t_end"))
        from sphkit.memory import check_memory
        from sphkit.smoothing import check_smoothing_factor, expected_neighbours
        check_smoothing_factor(params["eta"], CubicSpline(3), "eta", params["n"])
        # the set-up carves the sphere from a cubic lattice of 6/pi n points
        check_memory(params["n"], expected_neighbours(params["eta"], CubicSpline(3)), 3, "n",
                     extra_per_particle=6.0 / np.pi * 3 * 8 * 4)

    def swift_units(self, params):
        """G = M = R = 1: taken as 1 cm, 1 g, 1 s for SWIFT (the export sets
        PhysicalConstants:G to the run's G = 1)."""
        return {"length": 1.0, "mass": 1.0, "time": 1.0}

    def build(self, params):
        from sphkit.gravity import choose_gravity

        particles = evrard_particles(params["n"], params["eta"], params["u0"])
        return Simulation(particles=particles, kernel=CubicSpline(3), eos=IdealGas(5.0 / 3.0),
                          viscosity=MonaghanViscosity(), smoothing=AdaptiveH(eta=params["eta"]),
                          gravity=choose_gravity(particles.n, method=params["gravity"]),
                          integrator=get_integrator(params["integrator"]), name=self.name)
