"""Noh's cylindrical and spherical implosions (``noh``): the exact solution, and
today's scheme judged against it (2D at the default 100 across the diameter,
7860 particles; 3D on a 20^3 lattice here, the 32^3 default under ``slow``).
No random numbers: the lattices are regular."""
from __future__ import annotations

import numpy as np
import pytest

from sphkit import ParameterError, get_scenario
from sphkit_hydro.noh import noh_solution


@pytest.mark.parametrize("dim, plateau", [(2, 16.0), (3, 64.0)])
def test_the_exact_solution_satisfies_the_jump_conditions(dim, plateau):
    """Across the shock at r_s = t/3 (speed s = 1/3): mass, momentum and energy fluxes
    in the shock's frame are continuous (cold gas ahead: p = 0)."""
    g, t = 5.0 / 3.0, 0.6
    rs = t / 3.0
    (rho1, rho2), (v1, v2), (u1, u2) = noh_solution(np.array([rs * (1 + 1e-12),
                                                              rs * (1 - 1e-12)]), t, dim)
    assert rho2 == plateau and v2 == 0.0 and u2 == 0.5
    s = 1.0 / 3.0
    p1, p2 = 0.0, (g - 1.0) * rho2 * u2
    w1, w2 = v1 - s, v2 - s
    assert rho1 * w1 == pytest.approx(rho2 * w2, rel=1e-9)
    assert rho1 * w1 ** 2 + p1 == pytest.approx(rho2 * w2 ** 2 + p2, rel=1e-9)
    h1, h2 = u1 + p1 / rho1 + 0.5 * w1 ** 2, u2 + p2 / rho2 + 0.5 * w2 ** 2
    assert h1 == pytest.approx(h2, rel=1e-9)


def run(overrides):
    sc = get_scenario("noh")
    params = sc.resolve(overrides)
    sim = sc.build(params)
    rep = sim.run(sc.t_end(params), sc.output_times(params))
    return sc, params, sim, rep


def test_cylindrical_implosion_misses_the_plateau_by_wall_heating():
    """2D, n = 100: plateau 14.95 against 16 (-6.6 %): over the 5 % the check allows."""
    sc, params, sim, rep = run({"scheme": "monaghan"})
    c = {c["name"]: c for c in rep.checks}["noh-plateau"]
    print(c["detail"])
    assert c["value"] == pytest.approx(0.0656, abs=3e-3)
    assert rep.status == "suspect" and rep.failed_checks == ["noh-plateau"]
    assert rep.energy_drift < 2e-3                      # measured 6.5e-4
    # the inflow ahead of the shock is where the exact solution puts it
    p = sim.particles
    r = np.linalg.norm(p.x, axis=1)
    ahead = (r > 0.3) & (r < sc.valid_radius(params, 0.6))
    rho_ex, _, _ = noh_solution(r[ahead], 0.6, 2)
    assert np.abs(p.rho[ahead] / rho_ex - 1).max() < 0.1
    vr = np.einsum("ij,ij->i", p.v[ahead], p.x[ahead]) / r[ahead]
    assert np.abs(vr + 1.0).max() < 0.02


def test_spherical_implosion_on_a_small_lattice_is_suspect():
    """3D on a 24^3 lattice to t = 0.55 (7208 particles): far from the plateau of 64."""
    sc, params, sim, rep = run({"dim": 3, "n": 24, "t_end": 0.55, "n_outputs": 1,
                                  "scheme": "monaghan"})
    c = {c["name"]: c for c in rep.checks}["noh-plateau"]
    print(sim.particles.n, c["detail"])
    assert rep.status == "suspect" and "noh-plateau" in rep.failed_checks
    assert c["value"] > 0.3
    assert rep.energy_drift < 2e-3
    assert np.abs(rep.conserved[-1]["momentum"]).max() < 1e-12


@pytest.mark.slow
def test_spherical_implosion_at_the_default_32_cubed():
    """The default 3D run (17256 particles): plateau 20.9 against 64 (-67 %)."""
    sc, params, sim, rep = run({"dim": 3, "scheme": "monaghan"})
    c = {c["name"]: c for c in rep.checks}["noh-plateau"]
    print(c["detail"])
    assert c["value"] == pytest.approx(0.673, abs=0.01)
    assert rep.status == "suspect"


@pytest.mark.parametrize("over, match", [
    ({"dim": 1}, "dim = 1; expected 2 or 3"),
    ({"n": 8}, "n = 8; expected >= 16"),
    ({"n": -4}, "n = -4"),
    ({"p0": 0.1}, "p0 = 0.1; expected <= 1e-3"),
    ({"t_end": 0.9}, r"t_end = 0.9: the gas's outer edge.*expected t_end <= 0\.714"),
    ({"dim": 3, "n": 20}, r"t_end = 0.6.*expected t_end <= 0\.57"),
    ({"alpha": -1.0}, "alpha = -1.0"),
    ({"dim": 3, "n": 20, "t_end": 0.45}, "leaves no plateau clear of it"),
])
def test_bad_set_ups_are_refused(over, match):
    with pytest.raises(ParameterError, match=match):
        get_scenario("noh").resolve(over)
