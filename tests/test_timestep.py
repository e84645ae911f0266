"""TimestepPolicy's constraints: a list of Constraint instances, checked when the
policy is made (sphkit.timestep)."""
from __future__ import annotations

import pytest

from sphkit.errors import ParameterError
from sphkit.timestep import CFL, EnergyCriterion, ForceCriterion, TimestepPolicy


@pytest.mark.parametrize("constraints, match", [
    ([5], r"TimestepPolicy\.constraints\[0\] = 5 \(an int\); expected a timestep Constraint"),
    ((CFL(), "cfl"), r"constraints\[1\] = 'cfl' \(a str\); expected a timestep Constraint"),
    ([CFL, ForceCriterion()], r"constraints\[0\] = <class 'sphkit\.timestep\.CFL'> \(a class\);"
                              r" expected a timestep Constraint \(an instance: CFL\(\)\)"),
    ([None], r"constraints\[0\] = None \(a NoneType\)"),
    (CFL(), r"TimestepPolicy\.constraints = CFL\(C=0\.3\); expected a list of timestep "
            r"constraints: give a list: constraints=\[CFL\(\)\]"),
    (5, r"TimestepPolicy\.constraints = 5; expected a list of timestep constraints"),
    ("cfl", r"TimestepPolicy\.constraints = 'cfl'; expected a list of timestep constraints"),
    ((), r"TimestepPolicy needs at least one constraint"),
])
def test_constraints_refused(constraints, match):
    with pytest.raises(ParameterError, match=match):
        TimestepPolicy(constraints=constraints)


def test_constraints_accepted_as_a_tuple():
    cs = [CFL(C=0.2), EnergyCriterion()]
    p = TimestepPolicy(constraints=cs)
    assert p.constraints == tuple(cs) and isinstance(p.constraints, tuple)
    assert TimestepPolicy(constraints=(c for c in cs)).constraints == tuple(cs)
    assert [c.name for c in TimestepPolicy().constraints] == ["cfl", "force"]
