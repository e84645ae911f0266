"""The ``planet`` and ``planet-collision`` scenarios.

Units: ``units = "code"`` runs with G = 1 and Jupiter's mass and radius as
the units of mass and length (time unit sqrt(R_J^3 / G M_J) = 1642 s);
``units = "si"`` runs in kg, m, s with G = 6.6743e-11. Every dimensional
parameter is read in the chosen system, and those left at their defaults
are converted (the defaults are Jupiter's in either system).
"""
from __future__ import annotations

import numpy as np

from sphkit import IdealGas, TimestepPolicy
from sphkit.checks import Check
from sphkit.errors import ParameterError
from sphkit.scenarios import Param, Scenario, check_positive
from sphkit.timestep import CFL, EnergyCriterion, ForceCriterion

from .planet import code_units, planet_simulation, polytrope_density

__all__ = ["PlanetScenario", "PlanetCollision"]

#: parameter -> its dimension as powers of (mass, length, time)
_DIMENSIONS = {"mass": (1, 0, 0), "radius": (0, 1, 0), "omega": (0, 0, -1),
               "period": (0, 0, 1), "t_end": (0, 0, 1), "mass1": (1, 0, 0),
               "mass2": (1, 0, 0), "radius1": (0, 1, 0), "radius2": (0, 1, 0),
               "omega1": (0, 0, -1), "omega2": (0, 0, -1), "period1": (0, 0, 1),
               "period2": (0, 0, 1)}


def _common(**over):
    p = {
        "units": Param("code", "", "unit system of every dimensional parameter: 'code' "
                       "(G = M_J = R_J = 1, time unit 1642 s) or 'si' (kg, m, s)",
                       choices=("code", "si")),
        "n": Param(600, "", "particles per planet (600, 2400, 9600 ...); with two planets "
                   "the second gets n M2/M1 so that all particles weigh the same"),
        "lattice": Param("hcp", "", "lattice stretched onto the density profile",
                         choices=("hcp", "cubic")),
        "seed": Param(0, "", "random rotation of the lattice"),
        "relax_tol": Param(0.01, "", "relaxation criterion: RMS net force / RMS gravity"),
        "relax_tau": Param(0.3, "t_dyn", "damping time of the relaxation"),
        "relax_tables": Param(True, "", "relax planets read from a table before use"),
        "cache": Param(True, "", "keep relaxed planets on disk and reuse them"),
        "cache_dir": Param("", "", "cache directory ('' = $SPHKIT_CACHE/planets or "
                           "~/.cache/sphkit/planets)"),
        # the number is sphkit.gravity.DIRECT_BELOW (a test keeps them equal; not
        # imported here, so that listing scenarios loads no gravity code)
        "gravity": Param("auto", "", "self-gravity solver (auto: the exact direct sum "
                         "below 2000 particles, where it costs at most ~2x the tree, else the tree)",
                         choices=("auto", "direct", "tree")),
        "theta": Param(0.6, "", "opening angle of the tree gravity (when it is used)"),
        "eta": Param(1.2, "", "h = eta (m/rho)^(1/3)"),
        "cfl": Param(0.3, "", "Courant number"),
        "alpha": Param(1.0, "", "Monaghan viscosity alpha"),
        "beta": Param(2.0, "", "Monaghan viscosity beta"),
        "n_outputs": Param(10, "", "output times, evenly spaced"),
        "integrator": Param("leapfrog", "", "time integrator (any registered name; "
                            "leapfrog-bins: individual time steps)"),
    }
    p.update(over)
    return p


class _PlanetBase(Scenario):
    """Shared unit handling and planet making."""

    def resolve(self, overrides=None):
        values = super().resolve(overrides)
        given = set(overrides or {})
        if values["units"] == "si":
            u = code_units("si")
            for k, (a, b, c) in _DIMENSIONS.items():
                if k in values and k not in given:
                    values[k] = self.params[k].default * u["mass"]**a * u["length"]**b \
                        * u["time"]**c
            if values.get("v_unit") == "speed" and "v_contact" not in given:
                values["v_contact"] *= u["length"] / u["time"]
        return values

    def swift_units(self, params):
        """cgs sizes of the run's units: code (M_J, R_J, sqrt(R_J^3 / G M_J)) or SI."""
        if params["units"] == "si":     # kg, m, s
            return {"length": 100.0, "mass": 1000.0, "time": 1.0}
        u = code_units("si")            # the code units' sizes in SI
        return {"length": u["length"] * 100.0, "mass": u["mass"] * 1000.0, "time": u["time"]}

    @staticmethod
    def _G(params):
        return code_units(params["units"])["G"]

    @staticmethod
    def spin(params, suffix=""):
        period = params["period" + suffix]
        return 2 * np.pi / period if period else params["omega" + suffix]

    def make_planet(self, params, n, M, R, omega, table=""):
        """Particles of one relaxed planet centred at rest (apart from spin); and its record."""
        from .cache import build_planet, relaxed_from_table

        G = self._G(params)
        cache_dir = params["cache_dir"] or None
        if table:
            if params["relax_tables"]:
                parts, info = relaxed_from_table(
                    table, G=G, omega=omega, eta=params["eta"], tau=params["relax_tau"],
                    tol=params["relax_tol"], cache=params["cache"], cache_dir=cache_dir,
                    gravity=params["gravity"])
            else:
                from .table import read_table
                parts = read_table(table, gamma=2.0, eta=params["eta"])
                com = np.average(parts.x, axis=0, weights=parts.m)
                vcom = np.average(parts.v, axis=0, weights=parts.m)
                parts.x = parts.x - com
                parts.v = parts.v - vcom + np.cross([0.0, 0.0, omega], parts.x)
                info = {"source": str(table), "relaxed": False}
            return parts, info
        om_code = omega / np.sqrt(G * M / R**3)
        planet = build_planet(n=n, omega=om_code, lattice=params["lattice"],
                              seed=params["seed"], eta=params["eta"], tau=params["relax_tau"],
                              tol=params["relax_tol"], cache=params["cache"],
                              cache_dir=cache_dir, gravity=params["gravity"])
        info = dict(planet.info, from_cache=planet.from_cache,
                    cache_file=str(planet.path) if planet.path else None, omega_code=om_code)
        info.pop("history", None)
        return planet.scaled(M, R, G), info

    def simulation(self, params, particles, name, extra=()):
        """CubicSpline(3), IdealGas(2), MonaghanViscosity, AdaptiveH, Leapfrog, gravity.

        ``extra``: further timestep constraints (the collision's Approach).
        Checks: energy drift at most 1e-3 (the leapfrog with the softening's
        grad-h terms keeps 3e-5 on the default collision); up to 10 % of the
        particles may be isolated (ejecta in vacuum are physical).
        """
        from sphkit.checks import EnergyDrift, Isolated

        policy = TimestepPolicy(constraints=(CFL(params["cfl"]), ForceCriterion(),
                                             EnergyCriterion()) + tuple(extra))
        sim = planet_simulation(particles, G=self._G(params), eta=params["eta"],
                                theta=params["theta"],
                                eos=IdealGas(gamma=2.0), gravity=params["gravity"],
                                name=name, alpha=params["alpha"], beta=params["beta"],
                                timestep=policy, integrator=params["integrator"])
        sim.checks = [c for c in sim.checks if not isinstance(c, (EnergyDrift, Isolated))]
        sim.checks += [EnergyDrift(limit=1e-3), Isolated(fraction=0.1)]
        return sim

    def check(self, params):
        if params["n"] < 8:
            raise ParameterError(f"n = {params['n']}; expected >= 8 particles per planet")
        if not 0 < params["theta"] <= 1.5:
            raise ParameterError(f"theta = {params['theta']!r}; expected 0 < theta <= 1.5 "
                                 "(0.6 is the default; smaller is more accurate)")
        check_positive(params, ("relax_tol", "relax_tau", "eta", "t_end"))
        from sphkit import CubicSpline
        from sphkit.memory import check_memory
        from sphkit.smoothing import check_smoothing_factor, expected_neighbours
        check_smoothing_factor(params["eta"], CubicSpline(3), "eta",
                               self.n_planets * params["n"], "particles of the scene")
        # a lattice stretched onto the profile, relaxed before the run: the same lists
        check_memory(self.n_planets * params["n"],
                     expected_neighbours(params["eta"], CubicSpline(3)), 3,
                     "n (particles per planet)", extra_per_particle=200.0)
        if params["n_outputs"] < 1:
            raise ParameterError(f"n_outputs = {params['n_outputs']}; expected >= 1")


class PlanetScenario(_PlanetBase):
    """One relaxed, isolated n = 1 polytrope (a Jupiter), evolved for a few t_dyn."""

    name = "planet"
    n_planets = 1
    description = ("an isolated relaxed Jupiter-like n = 1 polytrope (gamma = 2), "
                   "evolved to test its equilibrium")
    params = _common(
        mass=Param(1.0, "mass", "planet mass (default Jupiter's)"),
        radius=Param(1.0, "length", "planet radius R = sqrt(pi K / 2 G) (default Jupiter's)"),
        omega=Param(0.0, "1/time", "solid-body spin about z (Jupiter: 0.289 code units, "
                    "1.76e-4 s^-1)"),
        period=Param(0.0, "time", "spin period; overrides omega when not 0 (negative: "
                     "retrograde)"),
        table=Param("", "", "particle table (x y z vx vy vz m rho p) instead of a "
                    "generated planet"),
        t_end=Param(5.0, "time", "end time (code unit = one dynamical time)"),
    )

    def check(self, params):
        super().check(params)
        check_positive(params, ("mass", "radius"))

    def build(self, params):
        omega = self.spin(params)
        parts, info = self.make_planet(params, params["n"], params["mass"], params["radius"],
                                       omega, params["table"])
        self.setup = {"planet": info}
        sim = self.simulation(params, parts, self.name)
        sim.checks.append(Relaxed(self.setup, params["relax_tol"]))
        if not params["table"]:
            M, R = params["mass"], params["radius"]

            def reference(t, particles):
                com = np.average(particles.x, axis=0, weights=particles.m)
                r = np.linalg.norm(particles.x - com, axis=1)
                return {"rho": polytrope_density(r, M, R)}
            sim.reference = reference
        return sim

    def analyse(self, recorder, params, directory):
        """analysis.json: conserved quantities and remnant at every output."""
        from .figures import write_analysis

        return [write_analysis(recorder, directory, G=self._G(params),
                               setup=getattr(self, "setup", {}))]

    def figures(self, recorder, params, directory):
        from .figures import conserved_figure, profile_figure, snapshot_figure

        paths = [snapshot_figure(recorder, directory, title="isolated planet"),
                 conserved_figure(recorder, directory, G=self._G(params))]
        if not params["table"]:
            paths.append(profile_figure(recorder, directory, params["mass"], params["radius"]))
        return paths


class PlanetCollision(_PlanetBase):
    """Two relaxed, spinning planets on the Kepler orbit that gives the asked-for contact."""

    name = "planet-collision"
    n_planets = 2
    description = ("two rotating Jupiters (2 x 600 particles) in a glancing collision that "
                   "merges, with debris")
    params = _common(
        mass1=Param(1.0, "mass", "mass of planet 1 (default Jupiter's)"),
        mass2=Param(1.0, "mass", "mass of planet 2"),
        radius1=Param(1.0, "length", "radius of planet 1 (default Jupiter's)"),
        radius2=Param(1.0, "length", "radius of planet 2"),
        omega1=Param(0.289, "1/time", "spin of planet 1 about z (0.289 = Jupiter's 9.925 h)"),
        omega2=Param(0.289, "1/time", "spin of planet 2 about z"),
        period1=Param(0.0, "time", "spin period of planet 1; overrides omega1 when not 0"),
        period2=Param(0.0, "time", "spin period of planet 2; overrides omega2 when not 0"),
        b=Param(0.5, "R1+R2", "impact parameter at contact, sin of the impact angle "
                "(0 head-on, 1 grazing)"),
        v_contact=Param(1.0, "", "relative speed at contact, in units of v_unit"),
        v_unit=Param("v_esc", "", "unit of v_contact: the mutual escape speed "
                     "sqrt(2G(M1+M2)/(R1+R2)), or the unit system's speed",
                     choices=("v_esc", "speed")),
        separation=Param(1.5, "R1+R2", "centre distance at the start"),
        table1=Param("", "", "particle table for planet 1 instead of a generated one"),
        table2=Param("", "", "particle table for planet 2"),
        t_end=Param(30.0, "time", "end time (code unit = 1642 s)"),
    )

    def check(self, params):
        super().check(params)
        check_positive(params, ("mass1", "mass2", "radius1", "radius2", "v_contact"))
        if not 0 <= params["b"] <= 1:
            raise ParameterError(f"b = {params['b']!r}; expected 0 <= b <= 1 (units of R1+R2)")
        if not params["separation"] >= 1:
            raise ParameterError(f"separation = {params['separation']!r}; expected >= 1 "
                                 "(units of R1 + R2: 1 starts at contact)")

    def build(self, params):
        from .collision import approach_orbit, escape_speed, place_bodies

        G = self._G(params)
        n1 = params["n"]
        n2 = max(8, int(round(n1 * params["mass2"] / params["mass1"])))
        p1, info1 = self.make_planet(params, n1, params["mass1"], params["radius1"],
                                     self.spin(params, "1"), params["table1"])
        p2, info2 = self.make_planet(params, n2, params["mass2"], params["radius2"],
                                     self.spin(params, "2"), params["table2"])
        M1, M2 = float(p1.m.sum()), float(p2.m.sum())
        R1 = params["radius1"] if not params["table1"] else _outer_radius(p1)
        R2 = params["radius2"] if not params["table2"] else _outer_radius(p2)
        vesc = escape_speed(M1, M2, R1, R2, G)
        vc = params["v_contact"] * (vesc if params["v_unit"] == "v_esc" else 1.0)
        app = approach_orbit(M1, M2, R1 + R2, vc, params["b"],
                             params["separation"] * (R1 + R2), G)
        parts, body = place_bodies(p1, p2, app)
        self.body = body
        self.setup = {"planet1": info1, "planet2": info2, "n1": p1.n, "n2": p2.n,
                      "orbit": {"t_contact": app.t_contact, "v_contact": app.v_contact,
                                "v_esc": app.v_esc, "b": app.b, "r_contact": app.r_contact,
                                "start_separation": float(app.r[0]),
                                "eccentricity": app.eccentricity,
                                "periapsis": app.periapsis}}
        from sphkit.timestep import Approach

        sim = self.simulation(params, parts, self.name,
                              extra=(Approach(body, C=params["cfl"]),))
        sim.checks.append(Relaxed(self.setup, params["relax_tol"]))
        return sim

    def study_results(self, params, directory):
        """For studies: the remnant at the end (``analysis.json``'s last row)."""
        import json
        from pathlib import Path

        try:
            rows = json.loads((Path(directory) / "analysis.json").read_text())["remnant"]
        except (OSError, ValueError, KeyError):
            return {}
        last = rows[-1] if rows else {}
        return {k: last.get(k) for k in ("remnant_mass", "remnant_fraction",
                                          "ejected_fraction", "spin_period", "n_cores")}

    def analyse(self, recorder, params, directory):
        """analysis.json: the remnant, ejecta and spin at every output time."""
        import json

        from .figures import remnant_series, write_analysis

        G = self._G(params)
        rem = remnant_series(recorder, G)
        ana = write_analysis(recorder, directory, G=G, setup=getattr(self, "setup", {}),
                             body=getattr(self, "body", None), remnants=rem)
        rows = json.loads(ana.read_text())["remnant"]
        cores = [r["n_cores_in_remnant"] for r in rows] if len(rows) == len(rem) else None
        self._analysis = (recorder, rem, cores)
        return [ana]

    def figures(self, recorder, params, directory):
        """snapshots.png and conserved.png (with the remnant mass from :meth:`analyse`)."""
        from .figures import conserved_figure, snapshot_figure

        if getattr(self, "_analysis", (None,))[0] is not recorder:
            self.analyse(recorder, params, directory)
        _, rem, cores = self._analysis
        return [snapshot_figure(recorder, directory, title="planet collision"),
                conserved_figure(recorder, directory, G=self._G(params), remnant=True,
                                 remnants=rem, cores=cores)]


def _outer_radius(p):
    com = np.average(p.x, axis=0, weights=p.m)
    return float(np.linalg.norm(p.x - com, axis=1).max())


class Relaxed(Check):
    """Every planet of the set-up was relaxed to its equilibrium before the run.

    Reads the relaxation records of :meth:`PlanetScenario.make_planet`: a
    relaxation that stopped at its time limit (``converged = False``, with
    its force residual against ``relax_tol``) fails; a planet read from a
    table without relaxation (``relax_tables=false``) is not judged. An
    unrelaxed planet rings and sheds its outer layers, which the run would
    otherwise report as physics.
    """

    name = "relaxed"

    def __init__(self, setup, tol):
        self.setup, self.tol = setup, float(tol)

    def evaluate(self, sim, report):
        infos = {k: v for k, v in self.setup.items() if k.startswith("planet")}
        bad, unjudged = [], []
        worst = 0.0
        for label, info in infos.items():
            if info.get("relaxed") is False:
                unjudged.append(label)
                continue
            worst = max(worst, float(info.get("residual", 0.0)))
            if not info.get("converged", False):
                bad.append(f"{label} (force residual {info.get('residual', float('nan')):.3g}"
                           f" after {info.get('t_relax', float('nan')):.3g} t_dyn)")
        if bad:
            return self._result(False, worst, self.tol,
                                "relaxation did not converge: " + ", ".join(bad)
                                + f"; expected a force residual below relax_tol = {self.tol:g} "
                                "(more particles, a larger relax_tol, or a longer relaxation)")
        if unjudged and len(unjudged) == len(infos):
            return self._result(None, None, self.tol,
                                "not judged: read from a table without relaxation")
        return self._result(True, worst, self.tol,
                            f"{len(infos) - len(unjudged)} planet(s) relaxed, force residual "
                            f"at most {worst:.3g}")
