"""Tests of the exact Riemann solver (Toro, Riemann Solvers and Numerical Methods, ch. 4)."""
import math

import numpy as np
import pytest

from sphkit.analysis.riemann import ExactRiemannSolver, RiemannState
from sphkit.errors import ParameterError, SphkitError

GAMMA = 1.4


def assert_printed(value, ref: str, factor: float = 2.0):
    """|value - ref| <= factor * half a unit in the last printed digit of ``ref``."""
    decimals = len(ref.split(".")[1]) if "." in ref else 0
    tol = factor * 0.5 * 10.0 ** (-decimals)
    assert abs(value - float(ref)) <= tol, f"{value!r} vs {ref} (tol {tol:g})"


# name: (left, right, {attribute: printed reference})
TORO = {
    "sod": ((1.0, 0.0, 1.0), (0.125, 0.0, 0.1),
            {"p_star": "0.30313", "u_star": "0.92745",
             "rho_star_left": "0.42632", "rho_star_right": "0.26557"}),
    "liu": ((1.0, 0.0, 1.0), (0.25, 0.0, 0.1795),
            {"p_star": "0.42935", "u_star": "0.67310",
             "rho_star_left": "0.5467", "rho_star_right": "0.4573"}),
    "toro2_123": ((1.0, -2.0, 0.4), (1.0, 2.0, 0.4), {"p_star": "0.00189"}),
    "toro3": ((1.0, 0.0, 1000.0), (1.0, 0.0, 0.01), {"p_star": "460.894", "u_star": "19.5975"}),
    "toro4": ((1.0, 0.0, 0.01), (1.0, 0.0, 100.0), {"p_star": "46.0950", "u_star": "-6.19633"}),
    "toro5": ((5.99924, 19.5975, 460.894), (5.99242, -6.19633, 46.0950),
              {"p_star": "1691.64", "u_star": "8.68975",
               "rho_star_left": "14.2823", "rho_star_right": "31.0426"}),
}


@pytest.mark.parametrize("name", list(TORO))
def test_star_states_match_toro(name):
    left, right, refs = TORO[name]
    s = ExactRiemannSolver(left, right, gamma=GAMMA)
    assert not s.vacuum
    # Toro 5's input states are themselves rounded to 6 digits, which moves u* by
    # ~2e-5 (2.8e-6 relative); allow 5 half-units there, 2 elsewhere.
    factor = 5.0 if name == "toro5" else 2.0
    for attr, ref in refs.items():
        assert_printed(getattr(s, attr), ref, factor)


def test_toro2_symmetric_and_not_vacuum():
    s = ExactRiemannSolver((1.0, -2.0, 0.4), (1.0, 2.0, 0.4))
    assert not s.vacuum and s.p_star > 0.0
    assert abs(s.u_star) < 1e-12
    assert s.rho_star_left == pytest.approx(s.rho_star_right, rel=1e-12)
    assert set(s.wave_speeds()) == {"left_head", "left_tail", "contact", "right_tail", "right_head"}


def test_sod_shock_speed_and_wave_names():
    ws = ExactRiemannSolver((1, 0, 1), (0.125, 0, 0.1)).wave_speeds()
    assert list(ws) == ["left_head", "left_tail", "contact", "right_shock"]
    assert_printed(ws["right_shock"], "1.7522")
    assert_printed(ws["left_head"], str(round(-math.sqrt(1.4), 5)))
    assert list(ExactRiemannSolver(*TORO["toro5"][:2]).wave_speeds()) == [
        "left_shock", "contact", "right_shock"]


def test_liu_wave_positions_at_t02():
    s = ExactRiemannSolver((1, 0, 1), (0.25, 0, 0.1795), x0=0.0)
    pos = {k: 0.2 * v for k, v in s.wave_speeds().items()}
    assert_printed(pos["right_shock"], "0.2969")
    assert_printed(pos["contact"], "0.1346")
    assert_printed(pos["left_head"], "-0.2366")
    assert_printed(pos["left_tail"], "-0.0751")
    # the sampled profile jumps where the waves are
    eps = 1e-6
    x = np.array([pos["left_head"] - eps, pos["left_tail"] + eps, pos["contact"] - eps,
                  pos["contact"] + eps, pos["right_shock"] - eps, pos["right_shock"] + eps])
    rho = s.sample(x, 0.2)["rho"]
    np.testing.assert_allclose(rho, [1.0, s.rho_star_left, s.rho_star_left,
                                     s.rho_star_right, s.rho_star_right, 0.25], rtol=1e-6)
    assert_printed(rho[1], "0.5467")
    assert_printed(rho[3], "0.4573")


def _flux(rho, v, p):
    e = p / (GAMMA - 1.0) + 0.5 * rho * v**2
    return np.array([rho * v, rho * v**2 + p, v * (e + p)]), np.array([rho, rho * v, e])


@pytest.mark.parametrize("name", ["sod", "liu", "toro3", "toro4", "toro5"])
def test_rankine_hugoniot_across_shocks(name):
    left, right, _ = TORO[name]
    s = ExactRiemannSolver(left, right, x0=0.3)
    t, eps = 0.01, 1e-9
    shocks = {k: v for k, v in s.wave_speeds().items() if k.endswith("shock")}
    assert shocks
    for speed in shocks.values():
        w = s.sample(np.array([0.3 + speed * t - eps, 0.3 + speed * t + eps]), t)
        (f, q) = _flux(w["rho"], w["v"], w["p"])
        # F(W_b) - F(W_a) = S (U_b - U_a) for mass, momentum, energy
        jump = (f[:, 1] - f[:, 0]) - speed * (q[:, 1] - q[:, 0])
        assert np.all(np.abs(jump) <= 1e-9 * np.abs(f).max())
        assert abs(w["rho"][1] - w["rho"][0]) > 1e-2       # a real jump is there
        mass_flux = w["rho"] * (w["v"] - speed)
        assert mass_flux[0] == pytest.approx(mass_flux[1], rel=1e-9)


@pytest.mark.parametrize("name", ["sod", "liu", "toro2_123", "toro3", "toro4"])
def test_rarefaction_isentropic(name):
    left, right, _ = TORO[name]
    s = ExactRiemannSolver(left, right)
    ws, t = s.wave_speeds(), 0.05
    for side, state in (("left", left), ("right", right)):
        if f"{side}_head" not in ws:
            continue
        lo, hi = sorted((ws[f"{side}_head"], ws[f"{side}_tail"]))
        x = np.linspace(lo, hi, 10001)[1:-1] * t
        w = s.sample(x, t)
        rho0, u0, p0 = state
        np.testing.assert_allclose(w["p"] / w["rho"] ** GAMMA, p0 / rho0**GAMMA, rtol=1e-10)
        c = np.sqrt(GAMMA * w["p"] / w["rho"])
        # generalised Riemann invariant u +- 2c/(gamma-1) and the characteristic xi = u -+ c
        sgn = 1.0 if side == "left" else -1.0
        np.testing.assert_allclose(w["v"] + sgn * 2 * c / (GAMMA - 1),
                                   u0 + sgn * 2 * math.sqrt(GAMMA * p0 / rho0) / (GAMMA - 1),
                                   rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(w["v"] - sgn * c, x / t, rtol=1e-10, atol=1e-10)
        assert np.all(np.diff(w["rho"]) * (1 if side == "right" else -1) > 0)


@pytest.mark.parametrize("name", ["sod", "liu", "toro2_123", "toro3", "toro4"])
def test_rarefaction_edges_continuous(name):
    """The fan joins the outer state at its head and the star state at its tail."""
    left, right, _ = TORO[name]
    s = ExactRiemannSolver(left, right)
    ws, t, eps = s.wave_speeds(), 0.1, 1e-10
    for side in ("left", "right"):
        for edge in ("head", "tail"):
            if f"{side}_{edge}" not in ws:
                continue
            xe = ws[f"{side}_{edge}"] * t
            w = s.sample(np.array([xe - eps, xe + eps]), t)
            for k in ("rho", "v", "p"):
                assert w[k][0] == pytest.approx(w[k][1], rel=1e-8, abs=1e-7), (side, edge, k)
    w = s.sample(np.array([ws.get("left_tail", ws["contact"]) * t + 1e-12]), t)
    if "left_tail" in ws:
        assert w["rho"][0] == pytest.approx(s.rho_star_left, rel=1e-12)


@pytest.mark.parametrize("name", list(TORO))
def test_contact_continuity(name):
    left, right, _ = TORO[name]
    s = ExactRiemannSolver(left, right, x0=-1.0)
    t, eps = 0.02, 1e-10
    w = s.sample(np.array([-1.0 + s.u_star * t - eps, -1.0 + s.u_star * t + eps]), t)
    assert w["p"][0] == pytest.approx(w["p"][1], rel=1e-12)
    assert w["v"][0] == pytest.approx(w["v"][1], rel=1e-12, abs=1e-14)
    np.testing.assert_allclose(w["rho"], [s.rho_star_left, s.rho_star_right], rtol=1e-12)
    np.testing.assert_allclose(w["u"], w["p"] / (0.4 * w["rho"]), rtol=1e-12)


@pytest.mark.parametrize("name", list(TORO))
def test_star_region_uniform(name):
    left, right, _ = TORO[name]
    s = ExactRiemannSolver(left, right)
    ws, t = s.wave_speeds(), 0.01
    a = ws.get("left_shock", ws.get("left_tail"))
    b = ws.get("right_shock", ws.get("right_tail"))
    for lo, hi, rho_star in ((a, s.u_star, s.rho_star_left), (s.u_star, b, s.rho_star_right)):
        x = np.linspace(lo, hi, 1001)[1:-1] * t
        w = s.sample(x, t)
        np.testing.assert_allclose(w["rho"], rho_star, rtol=1e-14)
        np.testing.assert_allclose(w["v"], s.u_star, rtol=1e-14, atol=1e-15)
        np.testing.assert_allclose(w["p"], s.p_star, rtol=1e-14)


@pytest.mark.parametrize("name", list(TORO))
def test_t0_and_far_field_give_initial_states(name):
    left, right, _ = TORO[name]
    s = ExactRiemannSolver(left, right, x0=0.5)
    x = np.array([-3.0, 0.49, 0.5, 0.51, 4.0])
    w = s.sample(x, 0.0)
    np.testing.assert_array_equal(w["rho"], [left[0]] * 2 + [right[0]] * 3)
    np.testing.assert_array_equal(w["v"], [left[1]] * 2 + [right[1]] * 3)
    np.testing.assert_array_equal(w["p"], [left[2]] * 2 + [right[2]] * 3)
    w = s.sample(np.array([0.5 - 1e3, 0.5 + 1e3]), 1e-3)
    np.testing.assert_array_equal(w["p"], [left[2], right[2]])


@pytest.mark.parametrize("name,t", [("sod", 0.2), ("liu", 0.2), ("toro2_123", 0.15),
                                    ("toro3", 0.012), ("toro4", 0.035), ("toro5", 0.035)])
def test_integral_conservation(name, t):
    """int U dx over [x0-1/2, x0+1/2] changes by t * (F_L - F_R) (waves stay inside)."""
    left, right, _ = TORO[name]
    s = ExactRiemannSolver(left, right, x0=0.5)
    n = 200_000
    x = (np.arange(n) + 0.5) / n
    w = s.sample(x, t)
    _, q = _flux(w["rho"], w["v"], w["p"])
    fl, ql = _flux(*map(np.float64, left))
    fr, qr = _flux(*map(np.float64, right))
    expected = 0.5 * (ql + qr) + t * (fl - fr)
    np.testing.assert_allclose(q.sum(axis=1) / n, expected, rtol=2e-4, atol=2e-4 * np.abs(ql).max())


def _pressure_function(p, left, right, g):
    """Toro eq. 4.5, written out independently of the solver."""
    total = right[1] - left[1]
    for rho, _, pk in (left, right):
        if p > pk:
            total += (p - pk) * math.sqrt(2.0 / ((g + 1.0) * rho) / (p + (g - 1.0) / (g + 1.0) * pk))
        else:
            c = math.sqrt(g * pk / rho)
            total += 2.0 * c / (g - 1.0) * ((p / pk) ** ((g - 1.0) / (2.0 * g)) - 1.0)
    return total


@pytest.mark.parametrize("left,right,gamma", [
    # near vacuum, p* ~ 1e-12
    ((0.0031917480862944407, -7.494003000477436, 0.0003565532363296904),
     (29.964385889124788, -5.637606832947299, 7.44530356649506e-06), 1.4),
    ((31.19539754210786, -0.27699663249988493, 244.54204262525536),
     (11.578931133867751, 4.153239601117658, 0.00077950887353587), 1.4),  # two-shock guess < 0
    ((0.32, 7.2, 26.5), (442.0, -5.0, 3.0), 1.4),             # a Newton iterate < 0
    ((147.0, -13.5, 1.9), (0.031, -17.4, 2e-6), 1.4),          # a Newton iterate < 0
    ((1.0, 0.0, 1.0), (1.0, 0.0, 0.0), 5.0 / 3.0),           # shock into cold gas
    ((1.0, 3.0, 1.0), (0.5, -3.0, 1e-6), 1.2),
    ((1.0, -1.5, 2.0), (0.2, 1.0, 0.3), 3.0),
])
def test_p_star_is_root_of_pressure_function(left, right, gamma):
    from scipy.optimize import brentq
    s = ExactRiemannSolver(left, right, gamma=gamma)
    ref = brentq(_pressure_function, 1e-300, 1e6, args=(left, right, gamma), xtol=1e-300, rtol=1e-14)
    assert s.p_star == pytest.approx(ref, rel=1e-9)
    assert abs(_pressure_function(s.p_star, left, right, gamma)) < 1e-9 * (1 + abs(right[1] - left[1]))


def test_vacuum_with_cold_side():
    # right gas is cold (c_R = 0) and moves away: vacuum up to x = u_R t exactly
    s = ExactRiemannSolver((1.0, 0.0, 1.0), (1.0, 10.0, 0.0))
    assert s.vacuum
    t = 0.1
    x = np.array([0.7, 0.9999, 1.0, 1.0001])                  # u_R t = 1.0 is on the grid
    w = s.sample(x, t)
    assert np.all(np.isfinite(w["u"]))
    np.testing.assert_array_equal(w["rho"], [0.0, 0.0, 0.0, 1.0])
    np.testing.assert_array_equal(w["v"][-1], 10.0)


def test_mirror_symmetry():
    a = ExactRiemannSolver((1.0, 0.3, 1.0), (0.125, -0.2, 0.1))
    b = ExactRiemannSolver((0.125, 0.2, 0.1), (1.0, -0.3, 1.0))
    x = np.linspace(-0.9, 0.9, 997)
    wa, wb = a.sample(x, 0.3), b.sample(-x, 0.3)
    np.testing.assert_allclose(wa["rho"], wb["rho"], rtol=1e-12)
    np.testing.assert_allclose(wa["p"], wb["p"], rtol=1e-12)
    np.testing.assert_allclose(wa["v"], -wb["v"], rtol=1e-12, atol=1e-14)


def test_vacuum_generation():
    s = ExactRiemannSolver((1.0, -4.0, 0.4), (1.0, 4.0, 0.4))
    assert s.vacuum and s.p_star == 0.0 and math.isnan(s.u_star)
    ws = s.wave_speeds()
    c = math.sqrt(1.4 * 0.4)
    assert ws["left_tail"] == pytest.approx(-4.0 + 2 * c / 0.4, rel=1e-14)
    assert ws["right_tail"] == pytest.approx(4.0 - 2 * c / 0.4, rel=1e-14)
    t = 0.1
    x = np.linspace(-1.0, 1.0, 2001)
    w = s.sample(x, t)
    gap = (x > ws["left_tail"] * t) & (x < ws["right_tail"] * t)
    assert gap.sum() > 10
    assert np.all(w["rho"][gap] == 0.0) and np.all(w["p"][gap] == 0.0) and np.all(w["u"][gap] == 0.0)
    assert np.all(w["rho"][~gap] > 0.0) and np.all(np.isfinite(w["u"]))
    fan = (x > ws["left_head"] * t) & (x < ws["left_tail"] * t)
    np.testing.assert_allclose(w["p"][fan] / w["rho"][fan] ** 1.4, 0.4, rtol=1e-9)
    np.testing.assert_array_equal(w["rho"][x < ws["left_head"] * t], 1.0)


def test_cold_gas_strong_shock():
    # a shock into p = 0 gas compresses by (gamma+1)/(gamma-1)
    s = ExactRiemannSolver((1.0, 0.0, 1.0), (1.0, 0.0, 0.0), gamma=5.0 / 3.0)
    assert s.rho_star_right == pytest.approx(4.0, rel=1e-12)
    w = s.sample(np.array([s.u_star * 0.1 + 1e-9]), 0.1)
    assert w["rho"][0] == pytest.approx(4.0, rel=1e-12) and w["p"][0] == pytest.approx(s.p_star)


def test_sample_vectorised_shape():
    s = ExactRiemannSolver((1, 0, 1), (0.125, 0, 0.1))
    x = np.linspace(-0.5, 0.5, 12).reshape(3, 4)
    w = s.sample(x, 0.1)
    assert set(w) == {"rho", "v", "p", "u"}
    for k in w:
        assert w[k].shape == (3, 4)
        np.testing.assert_array_equal(w[k].ravel(), s.sample(x.ravel(), 0.1)[k])


def test_state_objects_and_tuples_agree():
    a = ExactRiemannSolver(RiemannState(1, 0, 1), RiemannState(0.125, 0, 0.1))
    b = ExactRiemannSolver((1, 0, 1), (0.125, 0, 0.1))
    assert a.p_star == b.p_star and a.u_star == b.u_star


@pytest.mark.parametrize("args,text", [
    (dict(left=(0.0, 0, 1)), "rho = 0.0"),
    (dict(left=(-1.0, 0, 1)), "rho = -1.0"),
    (dict(right=(1.0, 0, -0.5)), "p = -0.5"),
    (dict(gamma=1.0), "gamma = 1.0"),
    (dict(gamma=0.5), "gamma = 0.5"),
])
def test_bad_inputs(args, text):
    kw = dict(left=(1, 0, 1), right=(0.125, 0, 0.1))
    kw.update(args)
    with pytest.raises(ParameterError, match=text) as info:
        ExactRiemannSolver(**kw)
    assert "expected" in str(info.value)


def test_bad_state_and_time():
    with pytest.raises(ParameterError, match="rho = -2.0"):
        RiemannState(-2.0, 0.0, 1.0)
    s = ExactRiemannSolver((1, 0, 1), (0.125, 0, 0.1))
    with pytest.raises(ParameterError, match=r"t = -0\.1.*expected"):
        s.sample(np.zeros(3), -0.1)


def test_newton_not_converging_reports_residual():
    with pytest.raises(SphkitError, match="residual") as info:
        ExactRiemannSolver((1, 0, 1), (0.125, 0, 0.1), max_iter=1)
    assert not isinstance(info.value, ParameterError)
    ExactRiemannSolver((1, 0, 1), (0.125, 0, 0.1), max_iter=20)    # enough iterations
