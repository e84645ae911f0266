"""The Sedov–Taylor blast scenario (``sedov``) against the similarity solution.

Numbers at the defaults but n = 32 (1024 particles, 2D, gamma = 5/3, E = 1,
R = 0.3 at the end, t = 0.0676); the solution itself is tested in
``test_sedov_solution.py``.
"""
from __future__ import annotations

import numpy as np
import pytest

from sphkit import ParameterError, get_scenario


def run(overrides):
    sc = get_scenario("sedov")
    params = sc.resolve(overrides)
    sim = sc.build(params)
    rep = sim.run(sc.t_end(params), sc.output_times(params))
    return sc, params, sim, rep


@pytest.fixture(scope="module")
def blast():
    return run({"n": 32})


def test_blast_energy_is_deposited_and_conserved(blast):
    sc, params, sim, rep = blast
    c0 = rep.conserved[0]
    # E plus the cold ambient gas's u0 = p_ratio E / rho0 over the unit box
    assert c0["E_tot"] == pytest.approx(1.0 + 1e-6, rel=1e-12)
    assert c0["E_kin"] == 0.0
    print("energy drift", rep.energy_drift)
    assert rep.energy_drift <= 2e-3            # measured 8.0e-4
    assert np.abs(rep.conserved[-1]["momentum"]).max() < 1e-12


def test_shock_where_the_similarity_solution_puts_it(blast):
    sc, params, sim, rep = blast
    assert sc.t_end(params) == pytest.approx(
        (params["r_end"] / sc.solution(params).xi0) ** 2, rel=1e-12)   # 2D: R ~ t^(1/2)
    c = {c["name"]: c for c in rep.checks}["sedov-shock"]
    print(c["detail"])
    assert c["passed"] is True and c["value"] <= 1.0          # measured 0.75 h0
    assert rep.status == "ok", rep.failed_checks
    # nothing moves beyond the shock (the gas ahead of it is cold and at rest)
    p = sim.particles
    r = np.linalg.norm(p.x, axis=1)
    h0 = params["h_factor"] / params["n"]
    ahead = r > params["r_end"] + 3 * h0
    assert np.abs(p.v[ahead]).max() < 1e-3
    # the inside is emptied: the exact density falls towards zero at the centre
    assert p.rho[r < 0.1].max() < 0.5
    # errors against the solution: measured L1(rho) 0.116, L1(v) 0.118
    err = rep.final_errors
    assert err["rho"] <= 0.14 and err["v"] <= 0.14


def test_without_viscosity_the_blast_is_suspect():
    """alpha = beta = 0: no shock forms (measured density maximum 1.73, 1.7 h0 inside R)."""
    sc, params, sim, rep = run({"n": 32, "alpha": 0.0, "beta": 0.0})
    c = {c["name"]: c for c in rep.checks}["sedov-shock"]
    print(c["detail"])
    assert rep.status == "suspect" and rep.failed_checks == ["sedov-shock"]


@pytest.mark.parametrize("over, match", [
    ({"dim": 1}, "dim = 1"),
    ({"n": 8}, "n = 8; expected >= 32"),
    ({"r_end": 0.49}, "r_end = 0.49"),
    ({"p_ratio": 0.5}, "p_ratio = 0.5"),
    ({"gamma": 1.0}, "gamma = 1.0"),
    ({"n": 2000, "dim": 3}, "particles; expected at most"),
    # a kernel too wide for the lattice leaves no r_end at all: n or h_factor is named
    ({"n": 32, "h_factor": 3.0}, r"n = 32 with h_factor = 3.0 \(cubic\) leaves no room for "
                                 r"the blast.*expected n >= 40"),
])
def test_bad_set_ups_are_refused(over, match):
    with pytest.raises(ParameterError, match=match):
        get_scenario("sedov").resolve(over)


@pytest.mark.slow
def test_sedov_converges():
    """n = 32, 64, 128: L1(rho) 0.116, 0.087, 0.050 (measured); the shock's density
    maximum approaches the exact 4 (2.31, 2.83, ...)."""
    errs = []
    for n in (32, 64, 128):
        sc, params, sim, rep = run({"n": n})
        errs.append(rep.final_errors["rho"])
        print(n, rep.final_errors, [c["detail"] for c in rep.checks if c["name"] == "sedov-shock"])
        assert rep.status == "ok"
    assert errs[0] > errs[1] > errs[2]
    assert errs[2] < 0.5 * errs[0]


def test_cli_run_prints_and_writes_the_blast(tmp_path, capsys):
    """`sphkit run sedov`: the report (no reference at t = 0: a point blast) and 2D
    snapshots that ParaView reads (points padded to 3D)."""
    import meshio

    from sphkit.cli import main

    assert main(["run", "sedov", "--set", "n=32", "--out", str(tmp_path), "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "status: ok" in out and "sedov-shock" in out
    row0 = [ln for ln in out.splitlines() if ln.strip().startswith("0 ")][0]
    assert row0.split()[1:] == ["nan", "nan", "nan"]
    mesh = meshio.read(tmp_path / "snapshot_0003.vtu")
    assert mesh.points.shape == (1024, 3) and np.all(mesh.points[:, 2] == 0)
    assert (tmp_path / "profiles.png").stat().st_size > 10_000   # r-profiles vs the solution
