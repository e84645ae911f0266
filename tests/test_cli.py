"""The ``sphkit`` command line: list, show, run, its outputs and its errors.

Runs go through the installed console script in a subprocess (real exit
codes and streams); the quick error paths call :func:`sphkit.cli.main` in
process.
"""
from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import xml.etree.ElementTree as ET

import meshio
import numpy as np
import pytest

import sphkit
from sphkit.cli import main
from sphkit_hydro import SodShockTube

SPHKIT = os.path.join(os.path.dirname(sys.executable), "sphkit")


def sphkit_cli(*args, cwd=None):
    return subprocess.run([SPHKIT, *args], capture_output=True, text=True, cwd=cwd,
                          timeout=180)


def pvd_entries(path):
    root = ET.parse(path).getroot()
    assert root.get("type") == "Collection"
    return [(float(d.get("timestep")), d.get("file")) for d in root.iter("DataSet")]


def vtu_time(path):
    m = re.search(r'Name="TIME"[^>]*>\s*([^<\s]+)\s*<', path.read_text(errors="replace"))
    assert m, f"no TIME field data in {path}"
    return float(m.group(1))


# ---------------------------------------------------------------- list / show
def test_list(capsys):
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    lines = {ln.split()[0]: ln for ln in out.splitlines() if ln.strip()}
    assert "Liu & Liu" in lines["shock-tube"]
    assert "Sod" in lines["sod"] and "Toro" in lines["sod"]


def test_show_prints_every_parameter_with_default_and_unit(capsys):
    assert main(["show", "sod"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("sod: ")
    rows = {ln.split()[0]: ln for ln in out.splitlines()[3:] if ln.strip()}
    params = SodShockTube.params
    assert set(rows) == set(params)
    for name, p in params.items():
        row = rows[name]
        assert repr(p.default) in row, (name, row)
        if p.unit:
            assert re.search(rf"\s{re.escape(p.unit)}\s", row), (name, row)
        assert p.help.split()[0] in row
    # the sod defaults, not the Liu & Liu ones
    assert "0.125" in rows["rho_r"] and "'adaptive'" in rows["smoothing"]
    assert "time" in rows["t_end"] and "length" in rows["x_min"]


# ---------------------------------------------------------------- a good run
@pytest.fixture(scope="module")
def good_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("cli") / "D"
    proc = sphkit_cli("run", "shock-tube", "--set", "n_outputs=2", "--out", str(out),
                      "--no-progress", cwd=out.parent)
    return proc, out


def test_run_exit_and_console(good_run):
    proc, out = good_run
    assert proc.returncode == 0, proc.stderr
    assert "status: ok" in proc.stdout and "L1 error vs reference" in proc.stdout
    assert "sphkit: error" not in proc.stderr


def test_run_writes_snapshots_and_pvd(good_run):
    proc, out = good_run
    vtus = sorted(p.name for p in out.glob("*.vtu"))
    assert vtus == ["snapshot_0000.vtu", "snapshot_0001.vtu", "snapshot_0002.vtu"]
    entries = pvd_entries(out / "snapshot.pvd")
    assert [f for _, f in entries] == vtus
    assert [t for t, _ in entries] == pytest.approx([0.0, 0.1, 0.2])
    for t, f in entries:
        assert vtu_time(out / f) == pytest.approx(t)
        mesh = meshio.read(out / f)
        assert mesh.points.shape == (440, 3)  # 400 particles + 40 frozen buffers
        fluid = mesh.point_data["fixed"] == 0
        assert fluid.sum() == 400
        rho = mesh.point_data["density"]
        assert np.isfinite(rho).all()
        # buffers' own sums are truncated at the far ends; the fluid's are not
        assert rho[fluid].min() > 0.2 and rho[fluid].max() < 1.1
        assert {"velocity", "internal_energy", "pressure", "fixed"} <= set(mesh.point_data)
    last = meshio.read(out / "snapshot_0002.vtu")
    assert last.point_data["velocity"][:, 0].max() > 0.6  # the gas moved (u* = 0.673)


def test_run_writes_run_json(good_run):
    proc, out = good_run
    run = json.loads((out / "run.json").read_text())
    assert run["scenario"] == "shock-tube"
    assert run["sphkit_version"] == sphkit.__version__
    params = run["parameters"]
    assert params["n_outputs"] == 2  # the override, converted to int
    assert params["n_left"] == 320 and params["dt"] == 0.005 and params["integrator"] == "rk4"
    assert set(params) == set(sphkit.get_scenario("shock-tube").params)
    assert run["components"]["integrator"]["class"] == "RK4"


def test_run_writes_report_json(good_run):
    proc, out = good_run
    rep = json.loads((out / "report.json").read_text())
    assert rep["status"] == "ok"
    assert rep["steps"] == 40
    assert rep["wall_time"] > 0
    assert [e["t"] for e in rep["errors"]] == pytest.approx([0.0, 0.1, 0.2])
    rho = [e["rho"] for e in rep["errors"]]
    assert all(0 < r < 0.02 for r in rho)
    # the same L1(rho) at t = 0.2 as the in-process run in test_shocktube (9.13e-3)
    assert rho[-1] == pytest.approx(9.13e-3, rel=0.05)
    assert rep["energy_drift"] < 2e-6


def test_run_writes_profiles_figure(good_run):
    proc, out = good_run
    png = out / "profiles.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert png.stat().st_size > 10_000


# ---------------------------------------------------------------- bad parameters
def test_unknown_parameter(capsys):
    assert main(["run", "shock-tube", "--set", "unknown=1", "--no-progress"]) == 1
    err = capsys.readouterr().err
    assert "unknown parameter 'unknown'" in err and "known: preset" in err
    assert main(["run", "shock-tube", "--set", "n_lef=10", "--no-progress"]) == 1
    err = capsys.readouterr().err
    assert "did you mean 'n_left'" in err


def test_unknown_parameter_exit_code_from_console_script(tmp_path):
    proc = sphkit_cli("run", "shock-tube", "--set", "n_outputz=1", "--no-progress",
                      cwd=tmp_path)
    assert proc.returncode == 1
    assert "did you mean 'n_outputs'" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert not (tmp_path / "sphkit-output").exists()  # nothing written


def test_bad_values(capsys):
    assert main(["run", "shock-tube", "--set", "n_left=abc", "--no-progress"]) == 1
    err = capsys.readouterr().err
    assert "'n_left'" in err and "'abc'" in err and "int" in err
    assert main(["run", "shock-tube", "--set", "integrator=rk5", "--no-progress"]) == 1
    err = capsys.readouterr().err
    assert "'rk5'" in err and "did you mean 'rk4'" in err
    assert main(["run", "shock-tube", "--set", "n_left", "--no-progress"]) == 1
    err = capsys.readouterr().err
    assert "key=value" in err
    assert main(["run", "shock-tube", "--set", "dt=-1", "--no-progress"]) == 1
    assert "dt = -1.0" in capsys.readouterr().err


# ---------------------------------------------------------------- a failing run
def test_failing_run_keeps_finished_snapshots(tmp_path):
    """Forward Euler with dt = 0.01 (outputs every 0.05) drives u negative at
    t = 0.07, step 7 (measured: particles [343, 364, 365], at the shock): exit
    code 1, the message on stderr, report.json with the failure, the t = 0
    and t = 0.05 snapshots kept and listed in a valid PVD."""
    out = tmp_path / "F"
    proc = sphkit_cli("run", "shock-tube", "--set", "integrator=euler", "--set", "dt=0.01",
                      "--out", str(out), "--no-progress", cwd=tmp_path)
    assert proc.returncode == 1
    # warned before the run (dt 4.2x the policy's step), then stopped with the error
    assert proc.stderr.startswith("sphkit: the fixed step dt = 0.01 is 4.2x the timestep policy")
    assert "\nsphkit: error: t = 0.07" in proc.stderr
    assert "internal energy went negative" in proc.stderr
    assert re.search(r"particle\(s\) \[\d+", proc.stderr)
    assert "Traceback" not in proc.stderr
    rep = json.loads((out / "report.json").read_text())
    assert rep["status"] == "failed" and rep["error"].startswith("NumericalError")
    assert rep["t_end"] == pytest.approx(0.07)
    assert rep["steps"] == 7
    assert [e["t"] for e in rep["errors"]] == pytest.approx([0.0, 0.05])
    entries = pvd_entries(out / "snapshot.pvd")
    assert entries == [(0.0, "snapshot_0000.vtu"), (0.05, "snapshot_0001.vtu")]
    for t, f in entries:
        assert vtu_time(out / f) == pytest.approx(t)
        assert np.isfinite(meshio.read(out / f).point_data["density"]).all()
    assert not (out / "snapshot_0002.vtu").exists()
    assert (out / "run.json").exists()


def test_engine_and_threads_options(tmp_path, capsys):
    """`--engine compiled --threads 1` runs the compiled loops on one thread, says so in
    the printed report and in run.json, and gives the numpy run's answer."""
    pytest.importorskip("numba")
    out_c, out_n = tmp_path / "c", tmp_path / "n"
    args = ["run", "shock-tube", "--set", "n_outputs=1", "--no-progress", "--no-figures"]
    assert main(args + ["--engine", "compiled", "--threads", "1", "--out", str(out_c)]) == 0
    text = capsys.readouterr().out
    assert "engine     compiled (numba" in text and "1 thread)" in text
    assert main(args + ["--engine", "numpy", "--out", str(out_n)]) == 0
    assert "engine     numpy (engine='numpy')" in capsys.readouterr().out
    run_c = json.loads((out_c / "run.json").read_text())
    assert run_c["components"]["engine"]["class"] == "compiled"
    assert run_c["components"]["engine"]["threads"] == 1
    rc = json.loads((out_c / "report.json").read_text())["errors"][-1]
    rn = json.loads((out_n / "report.json").read_text())["errors"][-1]
    for k in ("rho", "p", "v", "u"):
        assert abs(rc[k] - rn[k]) <= 1e-12 * rn[k]
    sphkit.set_threads(None)


def test_threads_option_is_checked(capsys):
    with pytest.raises(SystemExit):
        main(["run", "shock-tube", "--threads", "0"])
    assert "expected a whole number >= 1" in capsys.readouterr().err
