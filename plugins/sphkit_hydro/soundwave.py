r"""A sound wave over many periods, against linear acoustics.

``sphkit run acoustic-wave``: one wavelength of a small-amplitude travelling
sound wave in a periodic 1D box of side 1, gas at :math:`\rho_0 = 1`,
:math:`P_0 = 1/\gamma` (so :math:`c_0 = 1`, one period per unit time):

.. math::
    \rho = \rho_0 [1 + A \sin k(x - c_0 t)],\qquad v = c_0 A \sin k(x - c_0 t),
    \qquad P = P_0 (\rho/\rho_0)^\gamma,

with :math:`k = 2\pi`. Linear acoustics keeps the wave's amplitude for
ever; a scheme's dissipation (the artificial viscosity acts in every
compression) damps it, its dispersion shifts its phase. The particles
have equal masses, displaced from a lattice by
:math:`\xi = (A/k)\cos kx_0` so that their density follows the wave. The run
lasts ``periods`` periods; the check ``sound-amplitude``
(:class:`SoundAmplitude`) measures the wave's Fourier mode in the velocity
at every output, and judges the amplitude against the start's.
"""
from __future__ import annotations

import math

import numpy as np

from sphkit import Box, IdealGas, Particles, Simulation, TimestepPolicy, get_integrator, get_kernel
from sphkit.checks import Check
from sphkit.errors import ParameterError
from sphkit.scenarios import Param, Scenario, check_positive
from sphkit.smoothing import AdaptiveH
from sphkit.timestep import CFL, EnergyCriterion, ForceCriterion

from ._scheme import check_scheme, scheme_params, viscosity

__all__ = ["SoundWave", "SoundAmplitude", "wave_mode"]

K = 2.0 * math.pi


def wave_mode(x, v):
    r"""The complex amplitude of the wave's mode in the velocity,
    :math:`a = (2/N)\sum_i v_i e^{-ikx_i}` (:math:`|a|` is the amplitude of
    :math:`v`; a wave running at :math:`c_0` turns it by :math:`e^{-ikc_0t}`)."""
    x = np.asarray(x, float).reshape(len(v), -1)[:, 0]
    v = np.asarray(v, float).reshape(len(x), -1)[:, 0]
    return complex(2.0 / len(x) * np.sum(v * np.exp(-1j * K * x)))


def wave_noise(x, v):
    r"""How much of the velocity is not the wave: :math:`\langle|v_i - \mathrm{Re}(a
    e^{ikx_i})|\rangle / \langle|\mathrm{Re}(a e^{ikx_i})|\rangle` with :math:`a`
    the mode (:func:`wave_mode`); 0 for a pure wave, infinite without one."""
    x = np.asarray(x, float).reshape(len(v), -1)[:, 0]
    v = np.asarray(v, float).reshape(len(x), -1)[:, 0]
    wave = np.real(wave_mode(x, v) * np.exp(1j * K * x))
    size = float(np.abs(wave).mean())
    return float(np.abs(v - wave).mean()) / size if size > 0 else math.inf


class SoundWave(Scenario):
    """A travelling sound wave in a periodic 1D box, run for many periods."""

    name = "acoustic-wave"
    description = ("a small sound wave over many periods (1D, periodic): its amplitude "
                   "against linear acoustics")
    params = {
        "n": Param(64, "", "particles per wavelength (the box holds one)"),
        "amplitude": Param(1e-3, "", "relative density amplitude A of the wave"),
        "gamma": Param(5.0 / 3.0, "", "adiabatic index (P0 = 1/gamma: c0 = 1)"),
        "periods": Param(10.0, "", "run time in wave periods (1 per unit time)"),
        "kernel": Param("cubic", "", "smoothing kernel (any registered name)"),
        "h_factor": Param(1.2, "", "eta in h = eta m/rho (adaptive h)"),
        "integrator": Param("leapfrog", "", "time integrator (any registered name)"),
        "cfl": Param(0.3, "", "Courant number"),
        **scheme_params(alpha=1.0, beta=2.0),
        "n_outputs": Param(10, "", "output times, evenly spaced (one per period by default)"),
    }

    def check(self, params):
        from .shocktube import check_component_names

        check_component_names(params)
        check_scheme(params)
        if params["n"] < 16:
            raise ParameterError(f"n = {params['n']}; expected >= 16 particles per "
                                 "wavelength (fewer cannot carry the wave)")
        if params["n"] > 100_000:
            raise ParameterError(f"n = {params['n']}; expected at most 100000")
        if not 0 < params["amplitude"] <= 0.01:
            raise ParameterError(f"amplitude = {params['amplitude']}; expected 0 < A <= 0.01 "
                                 "(the reference is linear acoustics)")
        check_positive(params, ("h_factor", "cfl", "periods"))
        if not params["gamma"] > 1:
            raise ParameterError(f"gamma = {params['gamma']}; expected > 1")
        if params["periods"] > 1000:
            raise ParameterError(f"periods = {params['periods']}; expected at most 1000")
        from sphkit.smoothing import check_smoothing_factor
        check_smoothing_factor(params["h_factor"], get_kernel(params["kernel"], 1), "h_factor")

    def t_end(self, params):
        return float(params["periods"])

    def swift_units(self, params):
        """The wave is dimensionless: its units are taken as 1 cm, 1 g, 1 s."""
        return {"length": 1.0, "mass": 1.0, "time": 1.0}

    def wave(self, params, x, t):
        """The linear solution at ``x``, time ``t``: ``(rho, v, P)``."""
        A, g = params["amplitude"], params["gamma"]
        s = A * np.sin(K * (np.asarray(x, float) - t))
        rho = 1.0 + s
        return rho, s, rho ** g / g

    def initial_particles(self, params):
        n, A, g = params["n"], params["amplitude"], params["gamma"]
        dx = 1.0 / n
        x0 = (np.arange(n) + 0.5) * dx
        x = x0 + A / K * np.cos(K * x0)
        rho, v, p = self.wave(params, x0, 0.0)
        return Particles(x=x, v=v, m=np.full(n, dx), u=p / ((g - 1.0) * rho),
                         h=np.full(n, params["h_factor"] * dx), rho=rho)

    def lattice_density(self, params):
        r"""The SPH density of the unperturbed lattice, :math:`\rho_0 (1 + \epsilon)`:
        with :math:`h = \eta\,m/\rho` solved with it, the kernel's discrete sum on
        the lattice is not exactly 1 (:math:`\epsilon` is 1.8e-3 at ``eta = 1.2``,
        the size of the wave), so the reference carries the same factor."""
        kernel = get_kernel(params["kernel"], 1)
        dx = 1.0 / params["n"]
        rho = 1.0
        for _ in range(50):
            h = params["h_factor"] * dx / rho
            j = np.arange(-int(np.ceil(kernel.support * h / dx)) - 1,
                          int(np.ceil(kernel.support * h / dx)) + 2)
            rho = float(np.sum(kernel.w(np.abs(j) * dx, np.full(j.size, h))) * dx)
        return rho

    def build(self, params):
        norm = self.lattice_density(params)

        def reference(t, parts):
            rho, v, p = self.wave(params, parts.x[:, 0], t)
            # P = (gamma - 1) rho u: the SPH density's factor enters it too
            return {"rho": norm * rho, "v": v, "p": norm * p}

        sim = Simulation(
            particles=self.initial_particles(params), kernel=get_kernel(params["kernel"], 1),
            eos=IdealGas(params["gamma"]), viscosity=viscosity(params),
            integrator=get_integrator(params["integrator"]),
            timestep=TimestepPolicy(constraints=(CFL(params["cfl"]), ForceCriterion(),
                                                 EnergyCriterion())),
            smoothing=AdaptiveH(eta=params["h_factor"]), box=Box(lo=[0.0], hi=[1.0]),
            reference=reference, name=self.name)
        sim.checks.append(SoundAmplitude(params))
        return sim

    def study_results(self, params, directory):
        """For studies: ``amplitude_ratio``, the wave's amplitude at the end over the start's."""
        from ._scheme import check_value
        return check_value(directory, SoundAmplitude.name, "amplitude_ratio")

    def study_result_names(self):
        return ("amplitude_ratio",)


class SoundAmplitude(Check):
    r"""The wave keeps its amplitude: at the end, :math:`|a(t)|/|a(0)|` within
    ``tolerance`` (0.1) of linear acoustics' 1, and the velocity is still the
    wave: what is not its mode (:func:`wave_noise`) at most ``noise`` (1/2)
    of the mode.

    :math:`a` is the wave's Fourier mode in the velocity (:func:`wave_mode`),
    measured at every output; the phase :math:`\arg[a(t) e^{ikc_0t}/a(0)]`
    (the dispersion's lag) is reported. A non-dissipative scheme keeps the
    amplitude to a fraction of a percent over ten periods (measured without
    viscosity, docs/hydro-tests.md); a constant ``alpha = 1`` damps it in
    every compression. The second condition catches the opposite failure:
    with alpha near 0 (no viscosity, or a switch that has decayed) the leapfrog
    at CFL 0.3 lets the lattice's short waves grow until they outweigh the
    wave, while its mode still looks kept (at 128 per wavelength with
    ``cullen-dehnen`` the velocity off the mode is 3.1 times the mode after 10
    periods, 0.24 at CFL 0.15).
    """

    name = "sound-amplitude"

    def __init__(self, params, tolerance=0.1, noise=0.5):
        self.params, self.tolerance, self.noise = params, float(tolerance), float(noise)
        self.rows = []
        self._a0 = None

    def start(self, sim):
        self._a0 = wave_mode(sim.particles.x, sim.particles.v)
        self.rows = []

    def state(self):
        return {"a0": [self._a0.real, self._a0.imag] if self._a0 is not None else None,
                "rows": [list(r) for r in self.rows]}

    def restore(self, state):
        a0 = state.get("a0")
        self._a0 = None if a0 is None else complex(a0[0], a0[1])
        self.rows = [tuple(r) for r in state.get("rows", [])]

    def measure(self, sim):
        """``(t, amplitude ratio, phase lag in radians)`` now."""
        r = wave_mode(sim.particles.x, sim.particles.v) * np.exp(1j * K * sim.t) / self._a0
        return float(sim.t), float(abs(r)), float(np.angle(r))

    def observe(self, sim):
        if sim.t > 0 and self._a0 is not None:
            self.rows.append(self.measure(sim))

    def evaluate(self, sim, report):
        if self._a0 is None or not abs(self._a0) > 0:
            return self._result(None, None, self.tolerance, "not judged: no wave at the start")
        t, ratio, phase = self.measure(sim)
        noise = wave_noise(sim.particles.x, sim.particles.v)
        kept = abs(ratio - 1.0) <= self.tolerance
        clean = noise <= self.noise
        periods = t      # c0 = 1, wavelength 1
        detail = (f"amplitude after {periods:.3g} periods {ratio:.4g} of the start's (linear "
                  f"acoustics: 1), phase lag {phase:.3g} rad, velocity off the mode "
                  f"{noise:.3g} of it")
        if len(self.rows) > 1:
            detail += "; by period: " + ", ".join(f"{a:.3g}" for _, a, _ in self.rows)
        if not kept:
            detail += (f": off by more than {self.tolerance:g} (the scheme damps or "
                       "amplifies the wave: its viscosity acts on sound)")
        if not clean:
            detail += (f"{';' if not kept else ':'} the velocity off the wave's mode is over "
                       f"{self.noise:g} of it (the lattice's short waves grew: an unstable "
                       "step with little viscosity; a smaller cfl)")
        return self._result(kept and clean, ratio, 1.0 - self.tolerance, detail)
