"""The square test (``square``): a dense square in pressure equilibrium (n = 32:
1792 particles to t = 2). No random numbers: the lattices are regular."""
from __future__ import annotations

import numpy as np
import pytest

from sphkit import ParameterError, get_scenario


def run(overrides):
    sc = get_scenario("square")
    params = sc.resolve(overrides)
    sim = sc.build(params)
    rep = sim.run(sc.t_end(params), sc.output_times(params))
    return sc, params, sim, rep


def test_the_set_up_is_in_pressure_equilibrium_with_equal_masses():
    sc = get_scenario("square")
    params = sc.resolve({"n": 32})
    p = sc.initial_particles(params)
    assert np.ptp(p.m) == 0.0
    pressure = (params["gamma"] - 1.0) * p.rho * p.u
    assert np.allclose(pressure, 2.5, rtol=1e-14)
    inside = np.max(np.abs(p.x), axis=1) < 0.25
    assert inside.sum() == 32 * 32 and set(p.rho[inside]) == {4.0}
    # the box's mass: 1 x 0.75 + 4 x 0.25
    assert p.m.sum() == pytest.approx(1.75, rel=1e-12)


def test_todays_scheme_rounds_the_square():
    sc, params, sim, rep = run({"n": 32, "scheme": "monaghan"})
    c = {c["name"]: c for c in rep.checks}["square-shape"]
    print(c["detail"])
    assert rep.status == "suspect" and rep.failed_checks == ["square-shape"]
    assert c["value"] < 0.3          # measured 0.13: the corners nearly a circle's
    assert "pressure blip" in c["detail"]
    assert rep.energy_drift < 1e-4
    assert np.abs(rep.conserved[-1]["momentum"]).max() < 1e-12


def test_without_a_contrast_nothing_moves_and_the_square_is_kept():
    """contrast = 1: uniform gas on one lattice; the check passes (nothing crossed)."""
    sc, params, sim, rep = run({"n": 32, "contrast": 1.0, "t_end": 0.5, "n_outputs": 1})
    c = {c["name"]: c for c in rep.checks}["square-shape"]
    print(c["detail"])
    assert c["passed"] is True and c["value"] == pytest.approx(1.0, abs=1e-9)
    assert rep.status == "ok", rep.failed_checks
    assert np.abs(sim.particles.v).max() < 1e-10


@pytest.mark.parametrize("over, match", [
    ({"n": 30}, "n = 30; expected a multiple of 4"),
    ({"n": 8}, "n = 8"),
    ({"contrast": 3.0}, "contrast = 3.0"),
    ({"pressure": 0.0}, "pressure = 0.0; expected > 0"),
    ({"beta": -1.0}, "beta = -1.0"),
])
def test_bad_set_ups_are_refused(over, match):
    with pytest.raises(ParameterError, match=match):
        get_scenario("square").resolve(over)
