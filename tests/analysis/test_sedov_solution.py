"""Tests of the Sedov-Taylor point-blast solution (sphkit.analysis.sedov).

References: the published values are from Kamm & Timmes 2007, "On efficient
generation of numerically robust Sedov solutions", LA-UR-07-2849 (tables 1-4,
gamma = 1.4, and the standard test-problem energy), and the widely quoted
spherical shock-position constants xi0(1.4) = 1.0328, xi0(5/3) = 1.1517. The second, independent, method is a direct numerical
integration of the similarity ODEs of continuity, momentum and entropy,
which uses neither of the two first integrals the closed form rests on.
"""
import math
import time

import numpy as np
import pytest
from scipy.integrate import simpson, solve_ivp

from sphkit.analysis.sedov import SedovSolution
from sphkit.errors import ParameterError

DIMS = (1, 2, 3)
# dV = GEOMETRY_FACTOR r^(j-1) dr; the planar blast fills -R < x < R
GEOMETRY_FACTOR = {1: 2.0, 2: 2.0 * math.pi, 3: 4.0 * math.pi}
GAMMAS = (1.1, 1.4, 5.0 / 3.0, 2.0, 3.0)


def assert_printed(value, ref: str, factor: float = 1.0):
    """|value - ref| <= factor * half a unit in the last printed digit of ``ref``."""
    mantissa = ref.lower().split("e")[0]
    exponent = int(ref.lower().split("e")[1]) if "e" in ref.lower() else 0
    decimals = len(mantissa.split(".")[1]) if "." in mantissa else 0
    tol = factor * 0.5 * 10.0 ** (exponent - decimals)
    assert abs(value - float(ref)) <= tol, f"{value!r} vs {ref} (tol {tol:g})"


def energy_parts(s: SedovSolution, t: float, n: int = 200_001):
    """Kinetic and thermal energy and mass of the sampled profile inside the
    shock, by Simpson's rule on radii clustered towards the shock."""
    R = s.shock_radius(t)
    x = np.linspace(0.0, 1.0, n)
    r = R * (1.0 - (1.0 - x) ** 3)
    d = s.sample(r, t)
    dvol = GEOMETRY_FACTOR[s.dim] * r ** (s.dim - 1)
    kinetic = simpson(0.5 * d["rho"] * d["v"] ** 2 * dvol, x=r)
    thermal = simpson(d["p"] / (s.gamma - 1.0) * dvol, x=r)
    mass = simpson(d["rho"] * dvol, x=r)
    return kinetic, thermal, mass


# -- published values ------------------------------------------------------------
@pytest.mark.parametrize("gamma, ref", [(1.4, "1.0328"), (5.0 / 3.0, "1.1517")])
def test_spherical_xi0_matches_published(gamma, ref):
    s = SedovSolution(gamma, 3)
    print(f"gamma={gamma:.6g}: xi0 = {s.xi0:.8f} (published {ref}), alpha = {s.alpha:.8f}")
    assert_printed(s.xi0, ref)
    assert s.alpha == pytest.approx(s.xi0 ** -5, rel=1e-14)


def test_spherical_standard_energy_puts_shock_at_one():
    # Kamm & Timmes's standard spherical problem: E0 = 0.851072 (6 digits) puts
    # the gamma = 1.4 shock at r = 1 at t = 1, i.e. alpha = 0.851072.
    s = SedovSolution(1.4, 3, energy=0.851072)
    print(f"alpha = {s.alpha:.9f}, R(1) = {s.shock_radius(1.0):.9f}")
    assert_printed(s.alpha, "0.851072")
    assert s.shock_radius(1.0) == pytest.approx(1.0, abs=2e-7)


# Kamm & Timmes table 4, gamma = 1.4: their energy integrals J1 (kinetic), J2
# (thermal) and alpha, with dV = dr for the planar case (one side of the
# plane), dV = 2 pi r dr, 4 pi r^2 dr otherwise:
#   alpha = c_j (J1/2 + J2/(gamma-1)), c_j = 1, 2 pi, 4 pi.
KT_TABLE4 = {1: ("0.197928", "0.175834", "0.538548"),
             2: ("6.54053e-02", "4.95650e-02", "0.984041"),
             3: ("2.96269e-02", "2.11647e-02", "0.851060")}


@pytest.mark.parametrize("dim", DIMS)
def test_energy_integrals_against_kamm_timmes_table4(dim):
    g, t = 1.4, 1.0
    s = SedovSolution(g, dim)
    kinetic, thermal, _ = energy_parts(s, t)
    sides = 2.0 if dim == 1 else 1.0              # ours counts both sides of the plane
    c = GEOMETRY_FACTOR[dim] / sides
    scale = s.rho0 * s.shock_radius(t) ** (dim + 2) / t ** 2
    j1 = 2.0 * kinetic / sides / (c * scale)
    j2 = (g - 1.0) * thermal / sides / (c * scale)
    alpha_kt = s.alpha / sides
    r1, r2, ra = KT_TABLE4[dim]
    d2, da = j2 / float(r2) - 1.0, alpha_kt / float(ra) - 1.0
    print(f"dim={dim}: J1 = {j1:.7g} (KT {r1}), J2 = {j2:.7g} (KT {r2}, rel {d2:+.2e}), "
          f"alpha_KT = {alpha_kt:.7g} (KT {ra}, rel {da:+.2e}); our alpha = {s.alpha:.7g}")
    # The kinetic integral agrees to all six printed digits.
    assert_printed(j1, r1, factor=2.0)
    # The table's thermal integral (and so its alpha) is lower than ours by
    # 4.4e-4 (planar), 4.1e-5 (cylindrical), 1.8e-5 (spherical); probably lost
    # in the hot uniform-pressure core, V -> 1/gamma, where their integrand in V
    # is singular and which holds most thermal energy in the planar case. (LANL
    # ExactPack's tests of these entries are xfail at 6 digits, too; its standard
    # spherical energy, 0.851072, agrees with ours to 7 digits, not with the
    # table's 0.851060.) Our alpha is confirmed to 1e-11 by the ODE integration
    # below and the energy of the sampled profile equals E to 1e-14 (test
    # further down), so only 1e-3 is asserted against the table here.
    assert abs(d2) < 1e-3 and abs(da) < 1e-3


# Kamm & Timmes tables 1-3 (a subset of the rows), gamma = 1.4: lambda = r/R,
# their V = v t / r, f = v/v_2, g = rho/rho_2, h = p/p_2 (2: behind the shock).
KT_PROFILES = {
    1: {"lam": [0.9797, 0.9013, 0.8050, 0.7029, 0.5925, 0.4912, 0.3480, 0.2320, 0.1040],
        "V": [0.5500, 0.5300, 0.5100, 0.4950, 0.4850, 0.4800, 0.4770, 0.4763, 0.4762],
        "f": [0.9699, 0.8598, 0.7390, 0.6263, 0.5173, 0.4244, 0.2988, 0.1989, 0.0891],
        "g": [0.8620, 0.5159, 0.3020, 0.1823, 0.1075, 0.0641, 0.0263, 0.0095, 0.0013],
        "h": [0.9159, 0.6922, 0.5458, 0.4661, 0.4230, 0.4037, 0.3929, 0.3905, 0.3900]},
    2: {"lam": [0.9998, 0.9802, 0.9476, 0.9096, 0.8442, 0.7629, 0.6894, 0.5745, 0.4748,
                0.3654, 0.2000, 0.1000],
        "V": [0.4166, 0.4100, 0.4000, 0.3900, 0.3770, 0.3670, 0.3620, 0.3585, 0.3575,
              0.3572, 0.3571, 0.3571],
        "f": [0.9996, 0.9645, 0.9097, 0.8514, 0.7638, 0.6720, 0.5990, 0.4943, 0.4074,
              0.3133, 0.1714, 0.0857],
        "g": [0.9972, 0.7651, 0.5161, 0.3450, 0.1892, 0.0974, 0.0545, 0.0208, 0.0079,
              0.0021, 0.0001, 0.0000],
        "h": [0.9984, 0.8658, 0.7122, 0.5982, 0.4884, 0.4241, 0.3969, 0.3794, 0.3746,
              0.3732, 0.3729, 0.3729]},
    3: {"lam": [0.9913, 0.9773, 0.9342, 0.8747, 0.7950, 0.6788, 0.5794, 0.4560, 0.2960,
                0.1040],
        "V": [0.3300, 0.3250, 0.3120, 0.3000, 0.2915, 0.2870, 0.2860, 0.2857, 0.2857,
              0.2857],
        "f": [0.9814, 0.9529, 0.8745, 0.7872, 0.6952, 0.5844, 0.4971, 0.3909, 0.2537,
              0.0891],
        "g": [0.8388, 0.6454, 0.3248, 0.1508, 0.0620, 0.0174, 0.0052, 0.0009, 0.0000,
              0.0000],
        "h": [0.9116, 0.7992, 0.5929, 0.4674, 0.4021, 0.3732, 0.3672, 0.3656, 0.3655,
              0.3655]},
}


@pytest.mark.parametrize("dim", DIMS)
def test_profiles_against_kamm_timmes_tables(dim):
    g, t = 1.4, 1.0
    s = SedovSolution(g, dim)
    R, rdot = s.shock_radius(t), s.shock_speed(t)
    post = (s.rho0 * (g + 1) / (g - 1), 2 / (g + 1) * rdot, 2 / (g + 1) * s.rho0 * rdot ** 2)

    def scaled(lam):
        lam = np.asarray(lam, dtype=float)
        d = s.sample(lam * R, t)
        return {"V": d["v"] * t / (lam * R), "f": d["v"] / post[1],
                "g": d["rho"] / post[0], "h": d["p"] / post[2]}

    table = KT_PROFILES[dim]
    lam = np.array(table["lam"])
    ours, up, down = scaled(lam), scaled(lam + 1e-6), scaled(lam - 1e-6)
    worst = 0.0
    for key in ("V", "f", "g", "h"):
        # the table rounds both lambda and the value to 4 decimals
        slope = np.abs(up[key] - down[key]) / 2e-6
        tol = 1.05 * (5e-5 + 5e-5 * slope)
        err = np.abs(ours[key] - np.array(table[key]))
        worst = max(worst, float(np.max(err / tol)))
        assert np.all(err <= tol), (key, ours[key], table[key], err, tol)
    print(f"dim={dim}: largest |ours - table| / allowance = {worst:.3f}")


# -- independent method: the similarity ODEs -------------------------------------
def integrate_similarity_odes(gamma: float, dim: int, x_min: float = -10.0):
    """Integrate continuity, momentum and entropy in x = ln(r/R) from the shock
    inwards, for V = v t/(delta r), ln G = ln(rho/rho0), ln Z = ln(c^2 t^2/(delta r)^2),
    and the energy integral I = int G eta^(j+1) (V^2/2 + Z/(gamma(gamma-1))) d eta.
    The core x < x_min is added as a sphere of uniform pressure (its kinetic
    energy and the pressure's variation are smaller by eta_min^(1/B) there)."""
    g, j, d = gamma, dim, 2.0 / (dim + 2)

    def rhs(x, y):
        V, lnG, lnZ, _ = y
        zi = math.exp(-lnZ)
        # unknowns (V', (ln G)', (ln Z)'), ' = d/d ln(eta)
        m = np.array([[1.0, V - 1.0, 0.0],                                 # continuity
                      [g * (V - 1.0) * zi, 1.0, 1.0],                      # momentum / (Z/gamma)
                      [0.0, d * (1.0 - g) * (V - 1.0), d * (V - 1.0)]])    # entropy
        b = np.array([-j * V, g * (V / d - V * V) * zi - 2.0, 2.0 - 2.0 * d * V])
        dv, dlng, dlnz = np.linalg.solve(m, b)
        di = math.exp(lnG + (j + 2) * x) * (0.5 * V * V + math.exp(lnZ) / (g * (g - 1.0)))
        return [dv, dlng, dlnz, -di]

    y0 = [2.0 / (g + 1.0), math.log((g + 1.0) / (g - 1.0)),
          math.log(2.0 * g * (g - 1.0) / (g + 1.0) ** 2), 0.0]
    sol = solve_ivp(rhs, (0.0, x_min), y0, method="DOP853", rtol=1e-11, atol=1e-13,
                    dense_output=True)
    assert sol.status == 0, sol.message
    _, lnG, lnZ, I = sol.y[:, -1]
    p_core = math.exp(lnG + 2.0 * x_min + lnZ) / g          # p / (rho0 Rdot^2)
    I += math.exp(j * x_min) * p_core / (j * (g - 1.0))
    alpha = GEOMETRY_FACTOR[j] * d * d * I
    return alpha, sol


@pytest.mark.parametrize("gamma", (1.1, 1.4, 5.0 / 3.0, 2.0))
@pytest.mark.parametrize("dim", DIMS)
def test_closed_form_agrees_with_ode_integration(dim, gamma):
    s = SedovSolution(gamma, dim)
    alpha_ode, sol = integrate_similarity_odes(gamma, dim)
    xi0_ode = alpha_ode ** (-1.0 / (dim + 2))
    print(f"dim={dim} gamma={gamma:.6g}: closed form xi0 = {s.xi0:.12f} alpha = {s.alpha:.12f}; "
          f"ODE xi0 = {xi0_ode:.12f} (rel {xi0_ode / s.xi0 - 1:+.1e})")
    assert xi0_ode == pytest.approx(s.xi0, rel=1e-9)
    # The profiles, at t = 1 with E = rho0 = 1, down to eta = 0.1: further in,
    # the ODE integration itself degrades (an error in V grows like eta^-j towards
    # the singular point V = 1/gamma and even takes V below 1/gamma), while the
    # closed form keeps V > 1/gamma by construction.
    eta = np.array([1.0, 0.999, 0.99, 0.95, 0.9, 0.8, 0.6, 0.4, 0.2, 0.1])
    V, lnG, lnZ, _ = sol.sol(np.log(eta))
    rdot = s.shock_speed(1.0)
    d = s.sample(eta * s.shock_radius(1.0), 1.0)
    dev = [np.max(np.abs(np.log(d["rho"] / s.rho0) - lnG)),
           np.max(np.abs(d["v"] / (rdot * eta * V) - 1)),
           np.max(np.abs(np.log(d["p"] / (s.rho0 * rdot ** 2)) - (lnG + lnZ + 2 * np.log(eta))
                         + math.log(gamma)))]
    print(f"  largest deviation: ln rho {dev[0]:.1e}, v (rel) {dev[1]:.1e}, ln p {dev[2]:.1e}")
    assert max(dev) < 1e-7


# -- Rankine-Hugoniot, conservation, similarity --------------------------------
@pytest.mark.parametrize("gamma", GAMMAS)
@pytest.mark.parametrize("dim", DIMS)
def test_rankine_hugoniot_behind_the_shock(dim, gamma):
    s = SedovSolution(gamma, dim, energy=3.0, rho0=0.25)
    t = 0.7
    R, rdot = s.shock_radius(t), s.shock_speed(t)
    d = s.sample([R, R * (1 - 1e-9), R * (1 + 1e-12)], t)
    rh = {"rho": s.rho0 * (gamma + 1) / (gamma - 1), "v": 2 / (gamma + 1) * rdot,
          "p": 2 / (gamma + 1) * s.rho0 * rdot ** 2}
    rh["u"] = rh["p"] / ((gamma - 1) * rh["rho"])
    err = {k: d[k][0] / rh[k] - 1 for k in rh}
    print(f"dim={dim} gamma={gamma:.6g}: rel. deviation at r = R: "
          + ", ".join(f"{k} {v:+.1e}" for k, v in err.items()))
    for k in rh:
        assert d[k][0] == pytest.approx(rh[k], rel=1e-10)
        assert d[k][1] == pytest.approx(rh[k], rel=1e-6)
    assert (d["rho"][2], d["v"][2], d["p"][2], d["u"][2]) == (s.rho0, 0.0, 0.0, 0.0)
    assert rdot == pytest.approx(2.0 / (dim + 2) * R / t, rel=1e-14)


@pytest.mark.parametrize("gamma", GAMMAS)
@pytest.mark.parametrize("dim", DIMS)
def test_energy_and_swept_mass(dim, gamma):
    energy, rho0, t = 2.5, 0.7, 0.3
    s = SedovSolution(gamma, dim, energy=energy, rho0=rho0)
    kinetic, thermal, mass = energy_parts(s, t)
    swept = GEOMETRY_FACTOR[dim] * rho0 * s.shock_radius(t) ** dim / dim
    de, dm = (kinetic + thermal) / energy - 1, mass / swept - 1
    print(f"dim={dim} gamma={gamma:.6g}: E_kin/E = {kinetic / energy:.6f}, "
          f"(E_kin + E_th)/E - 1 = {de:+.1e}, M/M_swept - 1 = {dm:+.1e}")
    assert abs(de) < 1e-8
    assert abs(dm) < 1e-7     # rho ~ r^(j/(gamma-1)) is not smooth at r = 0 for j=1, gamma=3


@pytest.mark.parametrize("dim", DIMS)
def test_self_similarity(dim):
    gamma = 5.0 / 3.0
    s = SedovSolution(gamma, dim, energy=0.4, rho0=2.0)
    t1, t2 = 0.15, 2.3
    k = (t2 / t1) ** (2.0 / (dim + 2))                  # R(t2)/R(t1)
    eta = np.linspace(0.0, 1.3, 1001)
    a, b = s.sample(eta * s.shock_radius(t1), t1), s.sample(eta * s.shock_radius(t2), t2)
    assert s.shock_radius(t2) / s.shock_radius(t1) == pytest.approx(k, rel=1e-14)
    # v ~ R/t, p ~ rho0 (R/t)^2, rho unchanged
    vs = k * t1 / t2
    dev = max(np.max(np.abs(b["rho"] - a["rho"])) / s.rho0,
              np.max(np.abs(b["v"] - vs * a["v"])) / np.max(np.abs(vs * a["v"])),
              np.max(np.abs(b["p"] - vs ** 2 * a["p"])) / np.max(vs ** 2 * a["p"]))
    print(f"dim={dim}: largest scaled deviation between t={t1} and t={t2}: {dev:.1e}")
    np.testing.assert_allclose(b["rho"], a["rho"], rtol=1e-12)
    np.testing.assert_allclose(b["v"], vs * a["v"], rtol=1e-12)
    np.testing.assert_allclose(b["p"], vs ** 2 * a["p"], rtol=1e-12)
    # and the energy scaling R ~ (E/rho0)^(1/(j+2))
    s8 = SedovSolution(gamma, dim, energy=0.4 * 8.0, rho0=2.0)
    assert s8.shock_radius(t1) / s.shock_radius(t1) == pytest.approx(8.0 ** (1 / (dim + 2)), rel=1e-14)


@pytest.mark.parametrize("gamma", GAMMAS)
@pytest.mark.parametrize("dim", DIMS)
def test_centre_is_finite(dim, gamma):
    s = SedovSolution(gamma, dim)
    t = 1.0
    R, rdot = s.shock_radius(t), s.shock_speed(t)
    r = np.array([0.0, 1e-6, 1e-4, 2e-4]) * R
    d = s.sample(r, t)
    print(f"dim={dim} gamma={gamma:.6g}: p(0) = {d['p'][0]:.10g}, p(1e-4 R) = {d['p'][2]:.10g}, "
          f"rho(1e-4 R) = {d['rho'][2]:.3e}, u(1e-4 R) = {d['u'][2]:.3e}")
    assert d["rho"][0] == 0.0 and d["v"][0] == 0.0
    assert np.all(np.isfinite(d["p"])) and d["p"][0] > 0.0
    assert d["p"][1] == pytest.approx(d["p"][0], rel=1e-12)
    assert d["u"][0] == math.inf                       # u ~ r^(-j/(gamma-1)) diverges
    assert np.all(np.isfinite(d["u"][1:]) | (d["rho"][1:] == 0.0))
    # asymptotics: rho ~ r^(j/(gamma-1)), v -> (r/R) Rdot / gamma
    assert d["rho"][3] / d["rho"][2] == pytest.approx(2.0 ** (dim / (gamma - 1)), rel=1e-6)
    assert d["v"][2] == pytest.approx(1e-4 * rdot / gamma, rel=1e-6)


def test_gamma_two_is_continuous():
    # the closed form has a removable 0/0 at gamma = 2 (V_D = 1)
    for dim in DIMS:
        xi = [SedovSolution(g, dim).xi0 for g in (2.0 - 1e-7, 2.0, 2.0 + 1e-7)]
        print(f"dim={dim}: xi0 at gamma = 2 -/0/+ 1e-7: {xi}")
        assert abs(xi[0] - xi[1]) < 1e-6 and abs(xi[2] - xi[1]) < 1e-6
        assert xi[0] < xi[1] < xi[2]


def test_sample_shapes_and_vectorised():
    s = SedovSolution(1.4, 3)
    R = s.shock_radius(1.0)
    grid = np.linspace(0.0, 1.5 * R, 12).reshape(3, 4)
    d = s.sample(grid, 1.0)
    assert set(d) == {"rho", "v", "p", "u"}
    assert all(v.shape == (3, 4) for v in d.values())
    flat = s.sample(grid.ravel(), 1.0)
    for k in d:
        np.testing.assert_array_equal(d[k].ravel(), flat[k])
    assert s.sample(0.5 * R, 1.0)["rho"].shape == ()
    assert s.sample([0.5 * R], 1.0)["rho"][0] == s.sample(0.5 * R, 1.0)["rho"]
    r = np.random.default_rng(1).uniform(0.0, 1.2 * R, 100_000)
    start = time.perf_counter()
    big = s.sample(r, 1.0)
    print(f"sample() of 1e5 radii: {time.perf_counter() - start:.3f} s")
    assert np.all(np.isfinite(big["rho"])) and np.all(big["rho"] >= 0.0)
    # density increases outwards inside the shock for gamma = 1.4
    order = np.argsort(r)
    inside = r[order] <= R
    assert np.all(np.diff(big["rho"][order][inside]) >= 0.0)


# -- bad input -------------------------------------------------------------------
@pytest.mark.parametrize("kwargs, match", [
    (dict(gamma=1.0, dim=3), r"gamma = 1\.0; expected a finite value > 1"),
    (dict(gamma=0.5, dim=3), r"gamma = 0\.5"),
    (dict(gamma=math.nan, dim=3), r"gamma = nan"),
    (dict(gamma=math.inf, dim=1), r"gamma = inf"),
    (dict(gamma="x", dim=1), r"gamma = 'x'"),
    (dict(gamma=7.0, dim=3), r"gamma = 7\.0 with dim = 3; expected gamma < 7"),
    (dict(gamma=1.4, dim=0), r"dim = 0; expected 1 \(planar\), 2 \(cylindrical\) or 3"),
    (dict(gamma=1.4, dim=4), r"dim = 4"),
    (dict(gamma=1.4, dim=2.5), r"dim = 2\.5"),
    (dict(gamma=1.4, dim=True), r"dim = True"),
    (dict(gamma=1.4, dim="3"), r"dim = '3'"),
    (dict(gamma=1.4, dim=3, energy=0.0), r"energy = 0\.0; expected a finite value > 0"),
    (dict(gamma=1.4, dim=3, energy=-1.0), r"energy = -1\.0"),
    (dict(gamma=1.4, dim=3, energy=math.inf), r"energy = inf"),
    (dict(gamma=1.4, dim=3, rho0=0.0), r"rho0 = 0\.0; expected a finite value > 0"),
    (dict(gamma=1.4, dim=3, rho0=math.nan), r"rho0 = nan"),
])
def test_bad_parameters_raise(kwargs, match):
    with pytest.raises(ParameterError, match=match):
        SedovSolution(**kwargs)


@pytest.mark.parametrize("t", [0.0, -1.0, math.nan, math.inf, None])
def test_bad_time_raises(t):
    s = SedovSolution(1.4, 2)
    for call in (s.shock_radius, s.shock_speed, lambda t: s.sample([0.1], t)):
        with pytest.raises(ParameterError, match=r"t = .*; expected a finite value > 0"):
            call(t)


@pytest.mark.parametrize("r, match", [
    ([0.1, -0.2, 0.3], r"r = -0\.2 at flat index 1 \(1 bad value\(s\) in all\); expected finite radii >= 0"),
    ([math.nan, 0.1], r"r = nan at flat index 0"),
    ([[0.1, math.inf], [-1.0, 0.0]], r"r = inf at flat index 1 \(2 bad value\(s\) in all\)"),
    ("abc", r"r = 'abc'; expected an array of finite radii >= 0"),
])
def test_bad_radii_raise(r, match):
    with pytest.raises(ParameterError, match=match):
        SedovSolution(1.4, 1).sample(r, 1.0)
