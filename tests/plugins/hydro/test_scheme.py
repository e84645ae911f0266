"""The standard tests' scenes take their viscosity from one place
(``sphkit_hydro._scheme``): the parameters it declares reach the simulation."""
from __future__ import annotations

import pytest

from sphkit import MonaghanViscosity, get_scenario
from sphkit.switches import RECOMMENDED, CullenDehnenViscosity, scheme_viscosity
from sphkit_hydro import _scheme

SCENES = {"gresho": {"n": 16}, "acoustic-wave": {"n": 16}, "noh": {"n": 40},
          "square": {"n": 16}, "kelvin-helmholtz": {"n": 32}}


@pytest.mark.parametrize("name", sorted(SCENES))
def test_the_scene_builds_its_viscosity_from_the_scheme_params(name):
    sc = get_scenario(name)
    assert set(_scheme.scheme_params()) <= set(sc.params)
    params = sc.resolve({**SCENES[name], "alpha": 0.3, "beta": 0.7, "scheme": "monaghan"})
    sim = sc.build(params)
    assert sim.viscosity == MonaghanViscosity(alpha=0.3, beta=0.7)
    assert sim.viscosity == _scheme.viscosity(params)
    # the constant coefficients' defaults: alpha = 1, beta = 2
    d = sc.resolve(SCENES[name])
    assert (d["alpha"], d["beta"]) == (1.0, 2.0)
    # the 2D/3D test scenes run the recommended switch; the 1D sound wave the constant one
    want = "monaghan" if name == "acoustic-wave" else RECOMMENDED
    assert d["scheme"] == want
    assert sc.build(d).viscosity == scheme_viscosity(want)


def test_the_recommended_scheme_is_the_cullen_dehnen_switch():
    """What the 2D/3D scenes run by default: SPHENIX's simplified switch, no conduction."""
    assert RECOMMENDED == "cullen-dehnen"
    visc = scheme_viscosity(RECOMMENDED)
    assert isinstance(visc, CullenDehnenViscosity) and not getattr(visc, "conducts", False)
    for name in ("sod", "shock-tube", "sedov", "acoustic-wave"):
        assert get_scenario(name).resolve({})["scheme"] == "monaghan", name


def test_figure_titles_name_the_scheme_and_alpha_only_where_it_is_constant():
    assert _scheme.label({"scheme": "monaghan", "alpha": 1.0}) == "monaghan, alpha = 1"
    assert _scheme.label({"scheme": "balsara", "alpha": 0.5}) == "balsara, alpha = 0.5"
    assert _scheme.label({"scheme": "cullen-dehnen", "alpha": 1.0}) == "cullen-dehnen"
