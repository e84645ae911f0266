"""Equations of state: the conformance suite, reference numbers, errors.

Reference numbers: VERIFY.md (n = 1 polytrope, G = M = R = 1: K = 2/pi,
rho_c = pi/4, central sound speed 1; an ideal gas with gamma = 2 at u = K rho
gives P = K rho^2).
"""
from __future__ import annotations

import math

import attrs
import numpy as np
import pytest

from sphkit.eos import IdealGas, Isothermal, Polytrope, Tait
from sphkit.errors import NumericalError, ParameterError
from sphkit.testing import check_eos

SEED = 20261213


def _rng():
    print(f"seed = {SEED}")
    return np.random.default_rng(SEED)


@pytest.mark.parametrize("eos, kwargs", [
    (IdealGas(), {}),
    (IdealGas(gamma=5.0 / 3.0), {}),
    (IdealGas(gamma=2.0), {"rho": np.geomspace(1e-4, 1e4, 9), "u": np.geomspace(1e-6, 1e6, 7)}),
    (Polytrope(), {}),
    (Polytrope(K=2.0 / math.pi, gamma=2.0), {}),
    (Polytrope(K=3.0, gamma=5.0 / 3.0), {}),
    (Polytrope(K=1.0, gamma=1.0), {}),
    (Isothermal(cs=0.3), {}),
    (Tait(), {"rho": np.linspace(900.0, 1100.0, 11), "positive_pressure": False}),
    (Tait(rho0=1.0, c0=20.0, gamma=7.0), {"rho": np.linspace(0.95, 1.05, 11),
                                          "positive_pressure": False}),
], ids=repr)
def test_eos_conforms(eos, kwargs):
    figures = check_eos(eos, **kwargs)
    assert figures["cs2_err"] < 1e-6, figures


def test_check_eos_on_random_states():
    rng = _rng()
    rho = rng.uniform(0.01, 100.0, 50)
    u = rng.uniform(0.0, 10.0, 50)
    u[3] = 0.0   # u = 0 is a valid state of an ideal gas
    figures = check_eos(IdealGas(gamma=1.4), rho, u)
    assert figures["roundtrip_err"] < 1e-14, (SEED, figures)


def test_ideal_gas_numbers():
    eos = IdealGas(gamma=1.4)
    rho = np.array([1.0, 0.125, 2.0])
    u = np.array([2.5, 2.0, 3.0])
    # p = (gamma - 1) rho u: Sod's left and right states, and one more
    np.testing.assert_allclose(eos.pressure(rho, u), [1.0, 0.1, 2.4], rtol=1e-15)
    np.testing.assert_allclose(eos.sound_speed(rho, u), np.sqrt(1.4 * 0.4 * u), rtol=1e-15)
    # c = sqrt(gamma p / rho): Sod's left state has c = sqrt(1.4)
    assert float(eos.sound_speed(1.0, 2.5)) == pytest.approx(math.sqrt(1.4), rel=1e-15)
    np.testing.assert_allclose(eos.internal_energy(rho, [1.0, 0.1, 2.4]), u, rtol=1e-15)
    assert not eos.barotropic


def test_ideal_gas_gamma2_on_the_polytrope_adiabat():
    """VERIFY.md: gamma = 2 started at u = K rho gives P = K rho^2 exactly."""
    K = 2.0 / math.pi
    rho = np.linspace(0.01, math.pi / 4, 20)
    gas, poly = IdealGas(gamma=2.0), Polytrope(K=K, gamma=2.0)
    np.testing.assert_allclose(gas.pressure(rho, K * rho), poly.pressure(rho), rtol=1e-15)
    np.testing.assert_allclose(gas.sound_speed(rho, K * rho), poly.sound_speed(rho), rtol=1e-15)
    np.testing.assert_allclose(poly.internal_energy(rho), K * rho, rtol=1e-15)


def test_polytrope_n1_jupiter_numbers():
    """P = K rho^2; with K = 2/pi and rho_c = pi/4 the central sound speed is 1."""
    K = 2.0 / math.pi
    eos = Polytrope(K=K, gamma=2.0)
    rho = np.array([0.5, 1.0, math.pi / 4])
    np.testing.assert_allclose(eos.pressure(rho), K * rho**2, rtol=1e-15)
    assert float(eos.pressure(math.pi / 4)) == pytest.approx(math.pi / 8, rel=1e-15)
    assert float(eos.sound_speed(math.pi / 4)) == pytest.approx(1.0, rel=1e-15)
    # u is ignored by a barotropic law
    np.testing.assert_array_equal(eos.pressure(rho, np.array([5.0, -1.0, 0.0])),
                                  eos.pressure(rho))
    assert eos.barotropic


def test_isothermal_numbers():
    eos = Isothermal(cs=0.3)
    rho = np.array([0.1, 1.0, 7.0])
    np.testing.assert_allclose(eos.pressure(rho), 0.09 * rho, rtol=1e-15)
    np.testing.assert_array_equal(eos.sound_speed(rho), [0.3, 0.3, 0.3])


def test_tait_reference_state():
    eos = Tait(rho0=1000.0, c0=10.0, gamma=7.0)
    assert float(eos.pressure(1000.0)) == 0.0
    assert float(eos.sound_speed(1000.0)) == pytest.approx(10.0, rel=1e-15)
    assert eos.B == pytest.approx(1000.0 * 100.0 / 7.0, rel=1e-15)
    # 1 % compression: p = B (1.01^7 - 1)
    assert float(eos.pressure(1010.0)) == pytest.approx(eos.B * (1.01**7 - 1), rel=1e-13)
    assert float(eos.pressure(990.0)) < 0.0   # tension below rho0


@pytest.mark.parametrize("make, value", [
    (lambda: IdealGas(gamma=1.0), "1.0"),
    (lambda: IdealGas(gamma=0.5), "0.5"),
    (lambda: IdealGas(gamma=float("nan")), "nan"),
    (lambda: Polytrope(K=0.0), "0.0"),
    (lambda: Polytrope(K=-2.0), "-2.0"),
    (lambda: Polytrope(K=1.0, gamma=0.0), "0.0"),
    (lambda: Isothermal(cs=0.0), "0.0"),
    (lambda: Tait(rho0=-1.0), "-1.0"),
    (lambda: Tait(c0=0.0), "0.0"),
])
def test_invalid_parameters_raise_parameter_error(make, value):
    with pytest.raises(ParameterError) as info:
        make()
    msg = str(info.value)
    assert f"= {value}" in msg and "expected >" in msg, msg


def test_validate_names_the_indices():
    eos = IdealGas()
    rho = np.ones(10)
    rho[[2, 7]] = [0.0, -3.0]
    with pytest.raises(NumericalError) as info:
        eos.validate(rho, np.ones(10))
    assert info.value.indices.tolist() == [2, 7]
    assert "[2, 7]" in str(info.value) and "rho > 0" in str(info.value), str(info.value)
    assert info.value.field == "rho"

    u = np.ones(10)
    u[5] = -0.25
    with pytest.raises(NumericalError) as info:
        eos.validate(np.ones(10), u)
    assert info.value.indices.tolist() == [5]
    assert "[5]" in str(info.value) and "-0.25" in str(info.value), str(info.value)
    assert info.value.field == "u"


def test_validate_barotropic_ignores_u_but_not_rho():
    eos = Polytrope()
    eos.validate(np.ones(4), np.array([-1.0, 0.0, np.nan, 1.0]))   # no error: u is unused
    with pytest.raises(NumericalError, match=r"particle\(s\) \[1\]"):
        eos.validate(np.array([1.0, np.nan, 1.0]), None)


# -- broken laws: the suite must catch each ----------------------------------
@attrs.define(frozen=True)
class IsothermalSoundSpeed(IdealGas):
    """c = sqrt((gamma - 1) u): the isothermal, not the adiabatic, sound speed."""

    def sound_speed(self, rho, u):
        return np.sqrt((self.gamma - 1.0) * np.asarray(u))


@attrs.define(frozen=True)
class BadInverse(IdealGas):
    def internal_energy(self, rho, p):
        return np.asarray(p) / (self.gamma * np.asarray(rho))


@attrs.define(frozen=True)
class NoValidation(IdealGas):
    def validate(self, rho, u):
        return None


@attrs.define(frozen=True)
class WrongError(IdealGas):
    def validate(self, rho, u):
        if np.any(~(np.asarray(rho) > 0)):
            raise ValueError("bad rho")


@attrs.define(frozen=True)
class NegativePressure(Polytrope):
    def pressure(self, rho, u=None):
        return -super().pressure(rho)

    def sound_speed(self, rho, u=None):
        return np.zeros(np.shape(rho))


@attrs.define(frozen=True)
class OffAdiabat(Polytrope):
    def internal_energy(self, rho, p=None):
        return 2.0 * super().internal_energy(rho)


@pytest.mark.parametrize("eos, pattern", [
    (IsothermalSoundSpeed(), r"IsothermalSoundSpeed\(gamma=1\.4\): sound speed c = .* "
                             r"dp/drho\|_u \+ p/rho\^2 dp/du\|_rho"),
    (BadInverse(), r"BadInverse\(gamma=1\.4\): internal_energy\(rho, pressure\(rho, u\)\)"),
    (NoValidation(), r"NoValidation\(gamma=1\.4\): validate accepted rho\[3\] = 0\.0"),
    (WrongError(), r"WrongError\(gamma=1\.4\): validate with rho\[3\] = 0\.0 raised ValueError"),
    (NegativePressure(), r"NegativePressure\(K=1\.0, gamma=2\.0\): pressure -0\.01 at rho = 0\.1"),
    (OffAdiabat(), r"OffAdiabat\(K=1\.0, gamma=2\.0\): internal_energy is not on the adiabat"),
], ids=lambda v: type(v).__name__ if not isinstance(v, str) else "")
def test_broken_eos_is_caught(eos, pattern):
    with pytest.raises(AssertionError, match=pattern):
        check_eos(eos)


def test_check_eos_asks_for_resolvable_states():
    # Tait at rho << rho0: p ~ -B everywhere, c^2 far below round-off of p
    with pytest.raises(AssertionError, match="finite differences of p resolve"):
        check_eos(Tait(), positive_pressure=False)
    with pytest.raises(AssertionError, match="expected p > 0"):
        check_eos(Tait(), rho=np.linspace(900.0, 1100.0, 5))
