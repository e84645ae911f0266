r"""The ``earth-impact`` scenario: a Canup-style Moon-forming giant impact.

A proto-Earth of 0.887 Earth masses and an impactor of 0.133 (Canup 2004's
favoured case), each an iron core of 30 % of its mass under a rock mantle,
built in hydrostatic equilibrium and settled (:func:`sphkit.planetary.cache.build_body`,
cached), meet at the mutual escape speed with impact parameter b = 0.7
(:func:`sphkit.planetary.impact.impact_geometry`, started ``t_before``
before contact). Units: SI (kg, m, s); the masses are given in Earth masses.

Materials (``eos``):

* ``"tillotson"`` (default, no tables): Tillotson iron (SWIFT's id 100)
  under granite (101), both isothermal at 300 K, 1 bar at the surface;
* ``"aneos"``: ANEOS iron (401) under forsterite (400) from WoMa's tables,
  adiabatic from 2000 K at the surface (the profile by WoMa's solver where
  it is installed).

The run evolves both on sphkit's own laws
(:class:`~sphkit.planetary.materials.Materials`),
self-gravity (the tree above 2000 particles, opening angle 0.3), Monaghan
viscosity and the leapfrog with one global adaptive step: at 5000 particles
over 12 h it kept the angular momentum to 3.1e-5 in 0.73 times the CPU time
of individual time steps (``leapfrog-bins``, 1.2e-4: over the 1e-4 limit).
``analysis.json`` and the report's ``results`` give the bound remnant, the
disk and the ejecta
(:func:`sphkit.analysis.impact.impact_outcome`, the remnant's radius from
its mass at the proto-Earth's mean density), each per material and per
body of origin, the disk's angular momentum and iron fraction, the
remnant's spin period and the moon mass the disk would make (Ida, Canup &
Stewart 1997).
"""
from __future__ import annotations

import numpy as np

from sphkit.checks import Check
from sphkit.errors import ParameterError
from sphkit.scenarios import Param, Scenario, check_positive

__all__ = ["EarthImpact", "AngularMomentumDrift", "LargestRemnant", "M_MOON", "L_EM",
           "moon_mass_estimate"]

M_MOON = 7.342e22        #: kg
L_EM = 3.5e34            #: kg m^2 s^-1, the Earth-Moon system's angular momentum (Canup 2004)
HOUR = 3600.0

#: layer materials, (surface pressure [Pa], surface temperature [K]) of each choice
_RECIPES = {
    "tillotson": ((("Til_iron", "power=0"), ("Til_granite", "power=0")), 1e5, 300.0),
    "aneos": ((("ANEOS_iron", "adiabatic"), ("ANEOS_forsterite", "adiabatic")), 1e5, 2000.0),
}


def moon_mass_estimate(L_disk: float, M_disk: float, M_planet: float, R_planet: float,
                       G: float, M_esc: float = 0.0) -> float:
    r"""The moon a disk accretes (Ida, Canup & Stewart 1997; Canup 2004, eq. 1):

    .. math:: M_M \approx 1.9\,\frac{L_D}{\sqrt{G M_p a_R}} - 1.1\,M_D - 1.9\,M_{esc},
              \qquad a_R = 2.9\,R_p,

    :math:`a_R` the Roche radius, :math:`M_{esc}` the disk mass escaping
    during accretion (0 here). Negative: the disk is too compact for a moon."""
    if M_disk <= 0:
        return 0.0
    return float(1.9 * L_disk / np.sqrt(G * M_planet * 2.9 * R_planet) - 1.1 * M_disk
                 - 1.9 * M_esc)


class AngularMomentumDrift(Check):
    """Relative drift of the total angular momentum (the report's, max over the
    outputs, against the sum of the particles' |m x x v|) at most ``limit``."""

    name = "angular-momentum"

    def __init__(self, limit: float = 1e-4):
        self.limit = float(limit)

    def evaluate(self, sim, report):
        d = report.angular_momentum_drift
        if d != d:
            return self._result(None, None, self.limit, "not judged: no angular momentum")
        ok = d <= self.limit
        return self._result(ok, d, self.limit, f"angular momentum drift {d:.2e} "
                            f"{'<=' if ok else '>'} {self.limit:g}")


class LargestRemnant(Check):
    """A disruption: the largest bound remnant at the end holds at most ``limit`` of the
    total mass (:func:`sphkit.analysis.impact.impact_outcome` on the last state, the
    remnant's radius from its mass at ``mean_density``; an analysis that did not
    converge fails)."""

    name = "disruption"

    def __init__(self, limit: float, G: float, mean_density: float):
        self.limit, self.G, self.mean_density = float(limit), float(G), float(mean_density)

    def evaluate(self, sim, report):
        from sphkit.analysis.impact import impact_outcome

        p = sim.particles
        out = impact_outcome(p.x, p.v, p.m, G=self.G, h=p.h, mean_density=self.mean_density)
        f = out.M_remnant / float(p.m.sum())
        ok = bool(out.converged) and f <= self.limit
        detail = (f"largest bound remnant {f:.3f} of the total mass ({out.remnant.sum()} of "
                  f"{p.n} particles; disk {out.M_disk / p.m.sum():.3f}, unbound "
                  f"{out.M_ejecta / p.m.sum():.3f}) at t = {sim.t:.4g}")
        if not out.converged:
            detail += f"; the bound-mass search did not converge in {out.iterations} iterations"
        elif not ok:
            detail += f"; over {self.limit:g}: not disrupted"
        return self._result(ok, f, self.limit, detail)


#: SWIFT's internal units for the SI planetary scenes, as SWIFT's planetary examples
#: take them: Earth's radius and mass (cgs), seconds. In SI, SWIFT's first step
#: ended with NaN potentials (masses times squared lengths reach ~1e38, the top of
#: its single-precision gravity multipoles).
SWIFT_EARTH_UNITS = {"length": 6.371e8, "mass": 5.9724e27, "time": 1.0}


def check_tables(eos: str) -> None:
    """``eos = 'aneos'`` needs WoMa's tables installed (a ParameterError saying how)."""
    if eos == "aneos":
        from sphkit.planetary.tables import woma_data_dir
        if woma_data_dir() is None:
            raise ParameterError("eos = 'aneos' needs WoMa's tables (pip install "
                                 "'sphkit[planetary]'); eos = 'tillotson' needs none")


class EarthImpact(Scenario):
    """Canup-style Moon-forming impact of two layered, settled bodies (module docstring)."""

    name = "earth-impact"
    description = ("a Moon-forming giant impact: 0.887 + 0.133 Earth masses, iron cores "
                   "under rock, b = 0.7 at the escape speed (SI units)")
    params = {
        "n": Param(20000, "", "particles in all, of equal mass (the impactor gets its "
                   "mass share)"),
        "eos": Param("tillotson", "", "materials: Tillotson iron/granite (no tables) or "
                     "ANEOS iron/forsterite (WoMa's tables)", choices=tuple(_RECIPES)),
        "M_target": Param(0.887, "M_earth", "proto-Earth mass"),
        "M_impactor": Param(0.133, "M_earth", "impactor mass"),
        "core_fraction": Param(0.3, "", "iron core's share of each body's mass"),
        "b": Param(0.7, "", "impact parameter at contact, sin of the impact angle"),
        "v_contact": Param(1.0, "v_esc", "relative speed at contact in units of the mutual "
                           "escape speed (>= 1)"),
        "remnant_max": Param(0.0, "", "judge a disruption: the largest bound remnant at "
                             "the end at most this share of the total mass (0: not judged)"),
        "tension_max": Param(0.1, "", "the mass share allowed in Tillotson's (floored) "
                             "tension at any output (the expanding spalled mantle: 6.3 % at "
                             "5000 particles); 1: not limited"),
        "t_before": Param(3600.0, "s", "start this long before contact"),
        "t_end": Param(43200.0, "s", "end time from the start (12 h: 11 h after contact)"),
        "n_outputs": Param(12, "", "output times, evenly spaced"),
        "placement": Param("stretched", "", "particles on the profiles: a stretched HCP "
                           "lattice (exactly the asked counts, so both bodies' particles "
                           "weigh the same) or SEAGen's shells (about the asked counts)",
                           choices=("stretched", "seagen")),
        "seed": Param(1, "", "placement seed of the bodies"),
        "cache": Param(True, "", "keep the settled bodies on disk and reuse them"),
        "cache_dir": Param("", "", "cache directory ('' = $SPHKIT_CACHE/planets or "
                           "~/.cache/sphkit/planets)"),
        "gravity": Param("auto", "", "self-gravity solver (auto: the direct sum below 2000 "
                         "particles, else the tree)", choices=("auto", "direct", "tree")),
        "theta": Param(0.3, "", "opening angle of the tree gravity (0.3: angular momentum "
                       "drift 3.1e-5 over 12 h at 5000 particles; 0.5: 1.6e-4 in the "
                       "first 2 h)"),
        "eta": Param(1.2, "", "h = eta (m/rho)^(1/3)"),
        "cfl": Param(0.3, "", "Courant number"),
        "alpha": Param(1.0, "", "Monaghan viscosity alpha"),
        "beta": Param(2.0, "", "Monaghan viscosity beta"),
        "integrator": Param("leapfrog", "", "time integrator (leapfrog: one global step; "
                            "leapfrog-bins: individual time steps)"),
    }

    def check(self, params):
        check_positive(params, ("M_target", "M_impactor", "t_before", "eta"))
        if params["M_impactor"] > params["M_target"]:
            raise ParameterError(f"M_impactor = {params['M_impactor']!r} > M_target = "
                                 f"{params['M_target']!r}; expected the target the larger")
        if not 0 < params["core_fraction"] < 1:
            raise ParameterError(f"core_fraction = {params['core_fraction']!r}; expected "
                                 "0 < core_fraction < 1")
        if not 0 <= params["b"] < 1:
            raise ParameterError(f"b = {params['b']!r}; expected 0 <= b < 1")
        if not params["v_contact"] >= 1:
            raise ParameterError(f"v_contact = {params['v_contact']!r} v_esc; expected >= 1 "
                                 "(the bodies meet from an unbound orbit)")
        n_imp = params["n"] * params["M_impactor"] / (params["M_target"] + params["M_impactor"])
        if n_imp < 400:
            # the body checks (density against the profile) need particles more than
            # 2h from the core-mantle boundary, which a smaller impactor does not have
            raise ParameterError(f"n = {params['n']} gives the impactor {n_imp:.0f} "
                                 "particles; expected n large enough for >= 400")
        if not 0 <= params["remnant_max"] < 1:
            raise ParameterError(f"remnant_max = {params['remnant_max']!r}; expected 0 (not "
                                 "judged) or a share 0 < remnant_max < 1 of the total mass")
        if not 0 < params["tension_max"] <= 1:
            raise ParameterError(f"tension_max = {params['tension_max']!r}; expected a "
                                 "share 0 < tension_max <= 1 of the mass")
        if not 0 < params["theta"] <= 1.5:
            raise ParameterError(f"theta = {params['theta']!r}; expected 0 < theta <= 1.5")
        check_tables(params["eos"])

    def swift_units(self, params):
        return {"length": 100.0, "mass": 1000.0, "time": 1.0}

    def swift_internal_units(self, params):
        return dict(SWIFT_EARTH_UNITS)

    def _layers(self, params):
        from sphkit.planetary.layer_eos import EosMaterial, WomaMaterial, woma_available
        from sphkit.planetary.profile import Layer

        names, P_s, T_s = _RECIPES[params["eos"]]
        # ANEOS profiles by WoMa's solver where installed (minutes faster); Tillotson
        # by sphkit's integration on the run's own laws
        woma = params["eos"] == "aneos" and woma_available()
        layers = [Layer(WomaMaterial(nm) if woma else EosMaterial.of(nm), rel)
                  for nm, rel in names]
        return layers, P_s, T_s

    def bodies(self, params):
        """The settled target and impactor: ``[(particles, profile, info), ...]``."""
        from sphkit.planetary.cache import build_body
        from sphkit.planetary.profile import M_EARTH

        layers, P_s, T_s = self._layers(params)
        Mt, Mi = params["M_target"], params["M_impactor"]
        out = []
        for M in (Mt, Mi):
            n = int(round(params["n"] * M / (Mt + Mi)))
            cf = params["core_fraction"]
            out.append(build_body(layers, [cf * M * M_EARTH, (1 - cf) * M * M_EARTH], n,
                                  P_s=P_s, T_s=T_s, method=params["placement"],
                                  seed=params["seed"], eta=params["eta"],
                                  eos="materials", cache=params["cache"],
                                  cache_dir=params["cache_dir"] or None))
        return out

    def build(self, params):
        from sphkit import Particles, TimestepPolicy
        from sphkit.checks import EnergyDrift, EosRange, Isolated
        from sphkit.fields import MATERIAL
        from sphkit.planetary.bodies import body_radius
        from sphkit.planetary.cache import layer_materials
        from sphkit.planetary.impact import impact_geometry, place_impact
        from sphkit.planetary.profile import G_SI, R_EARTH
        from sphkit.timestep import CFL, EnergyCriterion, ForceCriterion

        from .collision import BODY
        from .planet import planet_simulation

        (pt, prof_t, info_t), (pi, prof_i, info_i) = self.bodies(params)
        Mt, Mi = float(pt.m.sum()), float(pi.m.sum())
        Rt, Ri = body_radius(pt), body_radius(pi)
        v_esc = float(np.sqrt(2 * G_SI * (Mt + Mi) / (Rt + Ri)))
        geo = impact_geometry(Mt, Mi, Rt, Ri, b=params["b"],
                              v_contact=params["v_contact"] * v_esc,
                              t_before=params["t_before"], G=G_SI, orbit="unbound")
        both = place_impact(pt, pi, geo)
        body = np.concatenate([np.zeros(pt.n, np.int8), np.ones(pi.n, np.int8)])
        parts = Particles(x=both.x, v=both.v, m=both.m, u=both.u, h=both.h, rho=both.rho,
                          fields={MATERIAL: both.fields["material"], BODY: body})
        layers, _, _ = self._layers(params)

        def record(info, prof, R):
            keep = {k: info.get(k) for k in ("from_cache", "path", "profile_s", "placement_s")}
            chk = info.get("check", {})
            keep["check"] = {k: {"value": v["value"], "passed": v["passed"]}
                             for k, v in chk.items() if isinstance(v, dict)}
            keep.update(R_profile=prof.R, R=R, R_over_R_earth=R / R_EARTH,
                        settle_s=info.get("settle", {}).get("wall_time"))
            return keep

        self.setup = {"target": record(info_t, prof_t, Rt), "impactor": record(info_i, prof_i, Ri),
                      "n_target": pt.n, "n_impactor": pi.n,
                      "geometry": {"b": geo.b, "angle_deg": geo.angle, "v_contact": geo.v_contact,
                                   "v_esc": v_esc, "v_inf": geo.v_inf,
                                   "t_to_contact": geo.t_to_contact, "d_contact": geo.d_contact,
                                   "start_separation": float(np.linalg.norm(geo.r_rel))}}
        policy = TimestepPolicy(constraints=(CFL(params["cfl"]), ForceCriterion(),
                                             EnergyCriterion()))
        sim = planet_simulation(parts, G=G_SI, eta=params["eta"], theta=params["theta"],
                                eos=layer_materials(layers), gravity=params["gravity"],
                                name=self.name, alpha=params["alpha"], beta=params["beta"],
                                timestep=policy, integrator=params["integrator"])
        sim.checks = [c for c in sim.checks if not isinstance(c, (EnergyDrift, Isolated))]
        # ejecta in vacuum are physical: up to 10 % of the particles may be isolated;
        # the expanding, cold, spalled mantle lies below Tillotson's reference density
        # (its tension floored, as SWIFT does): by default up to 10 % of the mass in
        # tension (6.3 % at 5000 particles; a disruption's debris: nearly all),
        # 1 % outside a table
        sim.checks += [EnergyDrift(limit=1e-3), AngularMomentumDrift(limit=1e-4),
                       Isolated(fraction=0.1),
                       EosRange(fraction=0.01, tension_fraction=params["tension_max"])]
        if params["remnant_max"] > 0:
            sim.checks.append(LargestRemnant(params["remnant_max"], G_SI,
                                             Mt / (4.0 / 3.0 * np.pi * Rt**3)))
        return sim

    # ------------------------------------------------------------- analysis
    def outcome(self, frame, rho_mean):
        """:func:`~sphkit.analysis.impact.impact_outcome` of one frame and its summary
        in planetary units."""
        from sphkit.analysis.impact import impact_outcome
        from sphkit.planetary.profile import G_SI, M_EARTH, R_EARTH

        out = impact_outcome(frame["x"], frame["v"], frame["m"], G=G_SI, h=frame["h"],
                             mean_density=rho_mean)
        fields = frame.get("fields", {})
        mat = fields.get("material")
        s = out.summary(material=mat)
        body = fields.get("body")
        L = float(np.linalg.norm(out.L_disk))
        s.update(remnant_M_earth=out.M_remnant / M_EARTH, disk_M_moon=out.M_disk / M_MOON,
                 ejecta_M_earth=out.M_ejecta / M_EARTH, disk_L_EM=L / L_EM,
                 remnant_R_earth=out.R_remnant / R_EARTH,
                 spin_period_h=out.period / HOUR,
                 moon_estimate_M_moon=moon_mass_estimate(L, out.M_disk, out.M_remnant,
                                                         out.R_remnant, G_SI) / M_MOON)
        if body is not None:
            body = np.asarray(body)
            s["disk_from_impactor"] = out.fraction_in_disk(body == 1)
            s["by_body"] = {("target", "impactor")[int(k)]: v
                            for k, v in out.masses_by(body).items()}
        return s

    @staticmethod
    def mean_density(frame):
        """The proto-Earth's mean density, from the first frame's target particles."""
        from sphkit.planetary.bodies import body_radius
        from sphkit import Particles

        tgt = np.asarray(frame["fields"]["body"]) == 0
        p = Particles(x=frame["x"][tgt], v=frame["v"][tgt], m=frame["m"][tgt],
                      u=frame["u"][tgt], h=frame["h"][tgt])
        return float(p.m.sum() / (4.0 / 3.0 * np.pi * body_radius(p)**3))

    def analyse(self, recorder, params, directory):
        """analysis.json: the set-up and the outcome at up to four output times (every
        output below 5000 particles), the last always."""
        from pathlib import Path

        from sphkit.io.atomic import write_json

        frames = recorder.frames
        if not frames:
            return []
        rho_mean = self.mean_density(frames[0])
        k = len(frames)
        pick = range(k) if frames[0]["m"].size < 5000 else \
            sorted(set(np.linspace(0, k - 1, min(k, 4)).round().astype(int).tolist()))
        rows = [{"t": recorder.times[i], **self.outcome(frames[i], rho_mean)}
                for i in pick if i > 0]
        path = write_json(Path(directory) / "analysis.json",
                          {"setup": getattr(self, "setup", {}), "units": "SI (kg, m, s)",
                           "remnant_mean_density": rho_mean, "outcome": rows})
        return [path]

    def study_results(self, params, directory):
        """The outcome at the end (``analysis.json``'s last row), planetary units."""
        import json
        from pathlib import Path

        try:
            rows = json.loads((Path(directory) / "analysis.json").read_text())["outcome"]
        except (OSError, ValueError, KeyError):
            return {}
        last = rows[-1] if rows else {}
        return {k: last.get(k) for k in (
            "remnant_M_earth", "disk_M_moon", "disk_L_EM", "disk_iron_fraction",
            "disk_from_impactor", "ejecta_M_earth", "spin_period_h", "moon_estimate_M_moon",
            "converged")}

    def figures(self, recorder, params, directory):
        from .figures import snapshot_figure

        return [snapshot_figure(recorder, directory, title="Moon-forming impact")]
