r"""A stiff case: an acoustic pulse in Tait water, where the sound speed sets the step.

``sphkit run tait-pulse``: water (:math:`\rho_0` = 1000 kg/m^3, :math:`c_0` =
1480 m/s, Tait exponent 7) at rest in a periodic 1 m tube, with a Gaussian
density excess :math:`\delta\rho = A\rho_0 e^{-(x - 1/2)^2/2w^2}`. Linear
acoustics (d'Alembert) splits it into two halves running at :math:`\pm c_0`:

.. math::
    \rho = \rho_0 + \tfrac12[\delta\rho(x - c_0 t) + \delta\rho(x + c_0 t)],\qquad
    v = \frac{c_0}{2\rho_0}[\delta\rho(x - c_0 t) - \delta\rho(x + c_0 t)]

(periodic images included), the reference of the run. The equation of state
is stiff: the pressure changes by :math:`c_0^2\,\delta\rho` = 2.2 MPa for a
0.1 % density change, and the step is set by the Courant condition on
:math:`c_0` (about 0.2 microseconds per step at 400 particles). The
scenario's own check ``acoustic`` compares the density error with the
pulse itself.
"""
from __future__ import annotations

import numpy as np

from sphkit import Box, CubicSpline, Particles, Simulation, Tait, TimestepPolicy, get_integrator
from sphkit.checks import ScaledError
from sphkit.errors import ParameterError
from sphkit.scenarios import Param, Scenario, check_positive
from sphkit.smoothing import ConstantH
from sphkit.timestep import CFL, ForceCriterion

__all__ = ["TaitPulse", "AcousticError"]


class TaitPulse(Scenario):
    """A small acoustic pulse in Tait water in a periodic tube."""

    name = "tait-pulse"
    description = ("stiff equation of state: an acoustic pulse in Tait water (c0 = 1480 m/s), "
                   "periodic 1 m tube, against linear acoustics")
    params = {
        "n": Param(400, "", "particles (equal spacing, masses follow the density)"),
        "amplitude": Param(1e-3, "", "relative density excess A of the pulse"),
        "width": Param(0.04, "m", "Gaussian width w of the pulse"),
        "c0": Param(1480.0, "m/s", "sound speed of the Tait law"),
        "rho0": Param(1000.0, "kg/m^3", "reference density"),
        "h_factor": Param(1.5, "", "h / particle spacing"),
        "integrator": Param("leapfrog", "", "time integrator (any registered name)"),
        "dt": Param(0.0, "s", "fixed step; 0 = adaptive (the Courant condition on c0)"),
        "cfl": Param(0.3, "", "Courant number"),
        "crossings": Param(0.3, "", "end time in units of the tube's sound-crossing time"),
        "n_outputs": Param(4, "", "output times, evenly spaced"),
    }

    def check(self, params):
        if params["n"] < 32:
            raise ParameterError(f"n = {params['n']}; expected >= 32")
        if not 0 < params["amplitude"] <= 0.01:
            raise ParameterError(f"amplitude = {params['amplitude']}; expected 0 < A <= 0.01 "
                                 "(the reference is linear acoustics)")
        dx = 1.0 / params["n"]
        if not params["width"] >= 4 * dx:
            raise ParameterError(f"width = {params['width']} m spans fewer than 4 particle "
                                 f"spacings ({dx:.3g} m); expected width >= {4 * dx:.3g}")
        check_positive(params, ("c0", "rho0", "h_factor", "cfl", "crossings"))
        if params["dt"] < 0:
            raise ParameterError(f"dt = {params['dt']}; expected >= 0 (0 = adaptive)")
        from sphkit.memory import check_memory
        from sphkit.smoothing import check_smoothing_factor, expected_neighbours
        check_smoothing_factor(params["h_factor"], CubicSpline(1), "h_factor")
        # measured: 272 adaptive steps at n = 400, 0.3 crossings; the step ~ 1/n
        steps = (self.t_end(params) / params["dt"] if params["dt"] else
                 272.0 * params["n"] / 400.0 * params["crossings"] / 0.3)
        check_memory(params["n"], expected_neighbours(params["h_factor"], CubicSpline(1)), 1,
                     "n", steps=steps)

    def t_end(self, params):
        return params["crossings"] / params["c0"]

    def excess(self, params, x):
        """The pulse's density excess at ``x`` (periodic images of the Gaussian)."""
        A, w, rho0 = params["amplitude"], params["width"], params["rho0"]
        d = (np.asarray(x, float) - 0.5 + 0.5) % 1.0 - 0.5
        return A * rho0 * np.exp(-0.5 * (d / w) ** 2)

    def build(self, params):
        n, rho0, c0 = params["n"], params["rho0"], params["c0"]
        dx = 1.0 / n
        x = (np.arange(n) + 0.5) * dx
        rho = rho0 + self.excess(params, x)
        eos = Tait(rho0=rho0, c0=c0, gamma=7.0)
        particles = Particles(x=x, v=np.zeros(n), m=rho * dx, u=np.zeros(n),
                              h=np.full(n, params["h_factor"] * dx))

        # the SPH sum on a uniform lattice gives rho0 (1 + eps), eps the kernel's
        # discrete normalisation error (~1e-3 at h = 1.5 dx, the size of the pulse):
        # the reference carries the same factor
        kernel = CubicSpline(1)
        h = params["h_factor"] * dx
        j = np.arange(-int(np.ceil(kernel.support * h / dx)) - 1,
                      int(np.ceil(kernel.support * h / dx)) + 2)
        norm = float(np.sum(kernel.w(np.abs(j) * dx, np.full(j.size, h))) * dx)

        def reference(t, parts):
            xs = parts.x[:, 0]
            right, left = self.excess(params, xs - c0 * t), self.excess(params, xs + c0 * t)
            return {"rho": norm * (rho0 + 0.5 * (right + left)),
                    "v": 0.5 * c0 / rho0 * (right - left)}

        integ = params["integrator"]
        integrator = get_integrator(integ, dt=params["dt"]) if params["dt"] else \
            get_integrator(integ)
        sim = Simulation(particles=particles, kernel=kernel, eos=eos,
                         integrator=integrator, smoothing=ConstantH(),
                         timestep=TimestepPolicy(constraints=(CFL(params["cfl"]),
                                                              ForceCriterion())),
                         box=Box(lo=[0.0], hi=[1.0]), reference=reference, name=self.name)
        sim.checks.append(AcousticError(self, params))
        return sim


class AcousticError(ScaledError):
    """L1 of the density error at most ``limit`` times the L1 of the pulse itself.

    Measured at the defaults (400 particles, leapfrog, adaptive step): 0.011.
    """

    name = "acoustic"
    hint = "the step, the resolution or the integrator cannot carry the wave"

    def __init__(self, scenario, params, limit=0.05):
        super().__init__(scenario, params, limit)

    def scale(self, sim, report, t):
        dx = 1.0 / self.params["n"]
        x = (np.arange(self.params["n"]) + 0.5) * dx
        scale = float(np.sum(self.scenario.excess(self.params, x)) * dx)
        return scale, f"the pulse's {scale:.3g}"
