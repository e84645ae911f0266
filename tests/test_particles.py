"""Bad particle data and runs that go wrong raise sphkit errors that name the
value, the field and the particle indices -- never a silent NaN.
"""
from __future__ import annotations

import numpy as np
import pytest

from sphkit import (CubicSpline, IdealGas, Isothermal, Leapfrog, Particles, RK4, Simulation,
                    TimestepPolicy, get_scenario)
from sphkit.errors import (NumericalError, ParameterError, ParticleError, SphkitError,
                           TimestepCollapse)
from sphkit.timestep import CFL, ForceCriterion

SEED = 20261213


def _rng():
    print(f"seed = {SEED}")
    return np.random.default_rng(SEED)


def _arrays(n=10, dim=3):
    rng = _rng()
    return dict(x=rng.random((n, dim)), v=rng.normal(size=(n, dim)) * 0.1,
                m=np.full(n, 1.0 / n), u=rng.uniform(0.5, 1.5, n), h=np.full(n, 0.4))


def _sim(**overrides):
    a = _arrays()
    a.update(overrides)
    return Simulation(particles=Particles(**a), kernel=CubicSpline(dim=a["x"].shape[1]),
                      eos=IdealGas())


def test_valid_particles_pass():
    p = Particles(**_arrays()).validate()
    assert p.n == 10 and p.dim == 3
    np.testing.assert_array_equal(p.ids, np.arange(10))


def _with(field, index, value):
    a = _arrays()
    arr = a[field].copy()
    arr[index] = value
    a[field] = arr
    return a


@pytest.mark.parametrize("field, index, value, pattern", [
    ("x", 4, np.nan, r"x is not finite at particle\(s\) \[4\] \(value .*nan"),
    ("x", 7, np.inf, r"x is not finite at particle\(s\) \[7\] \(value .*inf"),
    ("v", 2, np.nan, r"v is not finite at particle\(s\) \[2\]"),
    ("m", 3, np.nan, r"m is not finite at particle\(s\) \[3\]"),
    ("h", 5, 0.0, r"h = 0\.0 at particle\(s\) \[5\]; expected h > 0"),
    ("h", 1, -0.2, r"h = -0\.2 at particle\(s\) \[1\]; expected h > 0"),
    ("m", 8, 0.0, r"m = 0\.0 at particle\(s\) \[8\]; expected m > 0"),
    ("m", 0, -1.0, r"m = -1\.0 at particle\(s\) \[0\]; expected m > 0"),
    ("u", 6, -0.5, r"u = -0\.5 at particle\(s\) \[6\]; expected u >= 0"),
    ("u", 9, np.inf, r"u is not finite at particle\(s\) \[9\]"),
])
def test_bad_values_name_the_value_and_the_index(field, index, value, pattern):
    a = _with(field, index, value)
    with pytest.raises(ParticleError, match=pattern) as info:
        Particles(**a).validate()
    assert info.value.field == field
    assert info.value.indices.tolist() == [index]
    # a Simulation built on such particles refuses them the same way
    with pytest.raises(ParticleError, match=pattern):
        Simulation(particles=Particles(**a), kernel=CubicSpline(dim=3), eos=IdealGas())


def test_several_bad_particles_are_all_named():
    a = _arrays()
    a["h"][[2, 5, 9]] = [0.0, -1.0, 0.0]
    with pytest.raises(ParticleError, match=r"h = 0\.0 at particle\(s\) \[2, 5, 9\]") as info:
        Particles(**a).validate()
    assert info.value.indices.tolist() == [2, 5, 9]


def test_duplicate_positions_name_both_indices():
    a = _arrays()
    a["x"][6] = a["x"][2]
    with pytest.raises(ParticleError, match=r"particles \[2, 6\] share the position") as info:
        Particles(**a).validate()
    assert info.value.indices.tolist() == [2, 6]
    assert str(a["x"][2][0])[:6] in str(info.value)
    with pytest.raises(ParticleError, match=r"\[2, 6\]"):
        Simulation(particles=Particles(**a), kernel=CubicSpline(dim=3), eos=IdealGas())
    # the check can be switched off (e.g. for deliberately stacked test data)
    Particles(**a).validate(check_duplicates=False)


@pytest.mark.parametrize("field, shape, pattern", [
    ("v", (10, 2), r"v has shape \(10, 2\); expected \(10, 3\)"),
    ("v", (9, 3), r"v has shape \(9, 3\); expected \(10, 3\)"),
    ("m", (9,), r"m has shape \(9,\); expected \(10,\)"),
    ("u", (11,), r"u has shape \(11,\); expected \(10,\)"),
    ("h", (5,), r"h has shape \(5,\); expected \(10,\)"),
    ("x", (10, 4), r"positions have 4 columns; expected 1, 2 or 3"),
])
def test_wrong_shapes(field, shape, pattern):
    a = _arrays()
    a[field] = np.ones(shape)
    with pytest.raises(ParticleError, match=pattern) as info:
        Particles(**a)
    assert info.value.field == field


def test_one_dimensional_positions_are_a_column():
    p = Particles(x=np.linspace(0, 1, 5), v=np.zeros(5), m=np.ones(5), u=np.ones(5),
                  h=np.full(5, 0.3))
    assert p.x.shape == (5, 1) and p.dim == 1


def test_simulation_rejects_mismatched_components():
    with pytest.raises(ParameterError, match=r"kernel is 2D but the particles are 3D"):
        Simulation(particles=Particles(**_arrays()), kernel=CubicSpline(dim=2), eos=IdealGas())
    with pytest.raises(ParameterError, match=r"Simulation.eos = .*expected an instance of EquationOfState"):
        Simulation(particles=Particles(**_arrays()), kernel=CubicSpline(dim=3), eos="gas")
    with pytest.raises(ParameterError, match=r"t_end = 0\.0; expected a finite time > t"):
        _sim().run(0.0)


# -- runs that go wrong -------------------------------------------------------
@pytest.mark.filterwarnings("ignore::RuntimeWarning")
@pytest.mark.parametrize("integrator", ["rk4", "euler", "leapfrog"])
def test_sod_with_a_huge_step_raises_not_nan(integrator):
    """Sod with dt = 0.1 (about 100 CFL steps): u goes negative at the contact."""
    sc = get_scenario("sod")
    sim = sc.build(sc.resolve({"dt": 0.1, "integrator": integrator, "n_left": 80}))
    with pytest.raises(NumericalError) as info:
        sim.run(0.2)
    err = info.value
    assert err.field == "u" and err.indices.size > 0, (err.field, err.indices)
    assert str(int(err.indices[0])) in str(err), str(err)
    assert "u >= 0" in str(err)
    # the report rides along and says the run failed
    assert err.report.status == "failed" and err.report.error.startswith("NumericalError")


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
@pytest.mark.parametrize("integrator", [RK4(dt=1e308), Leapfrog(dt=1e308)],
                         ids=["rk4", "leapfrog"])
def test_overflowing_positions_raise_naming_the_particles(integrator):
    """Two fast particles overflow to inf within one step: NumericalError names them."""
    a = _arrays(n=20)
    a["v"] = np.zeros((20, 3))
    a["v"][[3, 7]] = 10.0
    sim = Simulation(particles=Particles(**a), kernel=CubicSpline(dim=3), eos=Isothermal(),
                     integrator=integrator)
    with pytest.raises(NumericalError, match=r"x became non-finite at particle\(s\)") as info:
        sim.run(1e308)
    if isinstance(integrator, RK4):
        assert info.value.indices.tolist() == [3, 7]
        assert "[3, 7]" in str(info.value)
    else:
        assert {3, 7} <= set(info.value.indices.tolist())
    assert info.value.field == "x"


def test_negative_internal_energy_is_caught_after_the_step():
    """A gas blob in homologous expansion (v = 3x), stepped far too coarsely with Euler."""
    from sphkit import Euler
    rng = _rng()
    n = 30
    x = np.sort(rng.uniform(-0.5, 0.5, n))[:, None]
    sim = Simulation(particles=Particles(x=x, v=3.0 * x, m=np.full(n, 1 / n),
                                         u=np.ones(n), h=np.full(n, 0.1)),
                     kernel=CubicSpline(dim=1), eos=IdealGas(), integrator=Euler(dt=1.0))
    with pytest.raises(NumericalError, match=r"internal energy went negative .* at "
                                             r"particle\(s\) \[") as info:
        sim.run(1.0)
    idx = info.value.indices
    assert idx.size > 0 and np.all(sim.particles.u[idx] < 0), (SEED, idx)
    assert np.all(sim.particles.u[np.setdiff1d(np.arange(n), idx)] >= 0)


def test_timestep_collapse_names_constraint_and_particle():
    sc = get_scenario("sod")
    sim = sc.build(sc.resolve({"n_left": 80}))   # leapfrog with the adaptive step
    sim.timestep = TimestepPolicy(constraints=(CFL(0.3), ForceCriterion()), dt_min=1.0)
    with pytest.raises(TimestepCollapse) as info:
        sim.run(0.15)
    err = info.value
    assert err.constraint in ("cfl", "force")
    assert f"constraint '{err.constraint}'" in str(err)
    assert err.indices.size == 1
    k = int(err.indices[0])
    assert f"at particle [{k}]" in str(err)
    assert err.dt < 1.0 and "dt_min = 1.000e+00" in str(err)
    # the named particle is the one that sets the step: the smallest h / v_sig
    last = sim.last
    dts = np.where(sim.particles.fixed, np.inf, 0.3 * last.h / last.vsig)
    if err.constraint == "cfl":
        assert k == int(np.argmin(dts)), (k, int(np.argmin(dts)))
    assert isinstance(err, NumericalError) and isinstance(err, SphkitError)
