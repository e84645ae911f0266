"""The Gresho–Chan vortex (``gresho``): the exact steady state, and today's scheme
judged against it (n = 32: 1024 particles to t = 1, a few seconds). No random
numbers: the lattice is regular."""
from __future__ import annotations

import numpy as np
import pytest

from sphkit import ParameterError, get_scenario
from sphkit_hydro.gresho import GreshoProfile, gresho_pressure, gresho_vphi, vphi_l1


def test_the_profile_is_an_exact_steady_state():
    """dP/dr = rho v_phi^2 / r (rho = 1) everywhere, P continuous at 0.2 and 0.4."""
    r = np.linspace(0.01, 0.6, 5901)
    r = r[(np.abs(r - 0.2) > 2e-3) & (np.abs(r - 0.4) > 2e-3)]
    d = 1e-6
    dpdr = (gresho_pressure(r + d) - gresho_pressure(r - d)) / (2 * d)
    assert np.max(np.abs(dpdr - gresho_vphi(r) ** 2 / r)) < 1e-6
    for rc in (0.2, 0.4):
        assert gresho_pressure(rc - 1e-12) == pytest.approx(gresho_pressure(rc + 1e-12),
                                                            abs=1e-9)
    assert gresho_pressure(0.0) == 5.0 and gresho_pressure(0.45) == pytest.approx(
        3 + 4 * np.log(2))


def test_the_check_passes_on_the_exact_state_and_fails_on_a_decayed_one():
    sc = get_scenario("gresho")
    params = sc.resolve({"n": 32})
    sim = sc.build(params)
    chk = GreshoProfile(params)
    assert chk.limit == pytest.approx(0.08)          # 0.04 x 64 / 32
    res = chk.evaluate(sim, None)
    assert res.passed is True and res.value < 1e-15
    sim.particles.v *= 0.5       # every speed halved: L1 = 0.5 <v_phi> inside r < 0.5
    l1, count = vphi_l1(sim.particles.x, sim.particles.v)
    r = np.hypot(*sim.particles.x.T)
    assert count == int((r < 0.5).sum())
    assert l1 == pytest.approx(0.5 * gresho_vphi(r[r < 0.5]).mean(), rel=1e-12)
    assert chk.evaluate(sim, None).passed is False


@pytest.fixture(scope="module")
def vortex():
    sc = get_scenario("gresho")
    params = sc.resolve({"n": 32, "scheme": "monaghan"})
    sim = sc.build(params)
    rep = sim.run(sc.t_end(params), sc.output_times(params))
    return sc, params, sim, rep


def test_todays_scheme_decays_the_vortex_and_is_suspect(vortex):
    """Constant alpha = 1, beta = 2: L1(v_phi) 0.193 at 32^2 (twice the check's 0.08)."""
    sc, params, sim, rep = vortex
    c = {c["name"]: c for c in rep.checks}["gresho-vphi"]
    print(c["detail"])
    assert c["value"] == pytest.approx(0.1933, abs=2e-3)
    assert rep.status == "suspect" and rep.failed_checks == ["gresho-vphi"]
    # the error grows with time (the viscosity keeps acting on the shear)
    chk = [k for k in sim.checks if isinstance(k, GreshoProfile)][0]
    vals = [v for _, v in chk.rows]
    assert len(vals) == 4 and all(a < b for a, b in zip(vals, vals[1:]))
    # what should be conserved is: energy to 1e-5, momentum to round-off
    assert rep.energy_drift < 1e-5
    assert np.abs(rep.conserved[-1]["momentum"]).max() < 1e-12
    # the density stays near 1 (the report's L1(rho) over r < 0.5, area 0.785)
    assert rep.final_errors["rho"] < 0.02


def test_the_recommended_switch_cuts_the_error_and_is_still_suspect():
    """The scene's default scheme (cullen-dehnen) at 32^2: L1(v_phi) 0.148 against
    constant alpha's 0.193, still over the check's 0.08."""
    sc = get_scenario("gresho")
    params = sc.resolve({"n": 32})
    assert params["scheme"] == "cullen-dehnen"
    sim = sc.build(params)
    rep = sim.run(sc.t_end(params), sc.output_times(params))
    c = {c["name"]: c for c in rep.checks}["gresho-vphi"]
    print(c["detail"])
    assert c["value"] == pytest.approx(0.1481, abs=2e-3)
    assert rep.status == "suspect" and rep.failed_checks == ["gresho-vphi"]
    # the switch's alpha is evolved, at CFL 0.3 the integration drifts more (7.8e-4)
    assert rep.energy_drift < 2e-3
    assert np.abs(rep.conserved[-1]["momentum"]).max() < 1e-12


def test_study_takes_the_vortex_error_as_its_metric(tmp_path):
    from sphkit.studies import study

    res = study("gresho", vary={"n": "16,24"}, sets={"t_end": 0.05, "n_outputs": 1},
                out=tmp_path, jobs=1)
    assert res.metric == "L1_vphi"
    vals = [res.value(r) for r in res.records]
    assert all(0 < v < 0.2 for v in vals), vals
    assert all(r["result_errors"] == ["L1_vphi"] for r in res.records)
    assert "L1_vphi" in res.table()


@pytest.mark.parametrize("over, match", [
    ({"n": 8}, "n = 8; expected >= 16"),
    ({"n": 4096}, "expected at most 2048"),
    ({"gamma": 1.0}, "gamma = 1.0; expected > 1"),
    ({"alpha": -1.0}, "alpha = -1.0; expected >= 0"),
    ({"beta": -0.5}, "beta = -0.5; expected >= 0"),
    ({"cfl": 0.0}, "cfl = 0.0; expected > 0"),
    ({"kernel": "cubik"}, "did you mean 'cubic'"),
    ({"h_factor": 0.3}, "h_factor"),
])
def test_bad_set_ups_are_refused(over, match):
    with pytest.raises(ParameterError, match=match):
        get_scenario("gresho").resolve(over)
