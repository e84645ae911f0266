"""Scenario plugins are found through the ``sphkit.scenarios`` entry-point group.

A throwaway distribution is "installed" by writing its module and a
``.dist-info`` directory (METADATA + entry_points.txt, what pip writes) into a
temporary directory that goes on PYTHONPATH of a fresh ``sphkit`` process:
importlib.metadata discovers it exactly as it would a pip-installed package,
but nothing touches the shared virtual environment (other test runs there
would see the plugin) and no build backend is needed (pip cannot build a
wheel offline here: the venv has no ``wheel``). Removing the directory
uninstalls it.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap
import xml.etree.ElementTree as ET

import pytest

from sphkit import Scenario, ScenarioNotFound, get_scenario
from sphkit.errors import ParameterError, SphkitError

SPHKIT = os.path.join(os.path.dirname(sys.executable), "sphkit")

MYTUBE = textwrap.dedent('''
    """A third party's scenarios: one built on sphkit_hydro, one on sphkit alone."""
    import attrs
    import numpy as np

    from sphkit import Box, IdealGas, Particles, Scenario, Simulation, get_kernel
    from sphkit.scenarios import Param
    from sphkit_hydro import ShockTube

    _NEW = dict(preset="sod", x_min=-0.5, x_max=0.5, n_left=64, h=0.0,
                integrator="leapfrog", dt=0.0, t_end=0.1, n_outputs=2)


    class MyTube(ShockTube):
        name = "my-tube"
        description = "a throwaway coarse Sod tube from a test plugin"
        params = {k: (attrs.evolve(p, default=_NEW[k]) if k in _NEW else p)
                  for k, p in ShockTube.params.items()}


    class MyStill(Scenario):
        name = "my-still"
        description = "uniform gas at rest in a periodic box (stays at rest)"
        params = {"n": Param(32, "", "particles"),
                  "t_end": Param(0.05, "time", "end time"),
                  "n_outputs": Param(1, "", "outputs")}

        def build(self, params):
            n = params["n"]
            x = (np.arange(n) + 0.5) / n
            p = Particles(x=x, v=np.zeros(n), m=np.full(n, 1.0 / n), u=np.full(n, 2.5),
                          h=np.full(n, 1.5 / n))
            return Simulation(particles=p, kernel=get_kernel("cubic", 1), eos=IdealGas(1.4),
                              box=Box([0.0], [1.0]), name=self.name)


    NOT_A_SCENARIO = 42
''')


def install_plugin(root, entry_points: dict[str, str], module: str = MYTUBE,
                   dist: str = "mytube"):
    """Write module ``mytube.py`` and ``<dist>-0.1.dist-info`` under ``root``."""
    root.mkdir(parents=True, exist_ok=True)
    (root / "mytube.py").write_text(module)
    info = root / f"{dist}-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {dist}\nVersion: 0.1\n")
    lines = "".join(f"{k} = {v}\n" for k, v in entry_points.items())
    (info / "entry_points.txt").write_text(f"[sphkit.scenarios]\n{lines}")
    (info / "top_level.txt").write_text("mytube\n")
    return root


def sphkit(*args, path=None, cwd=None):
    env = dict(os.environ)
    if path is not None:
        env["PYTHONPATH"] = os.pathsep.join([str(path)] + ([env["PYTHONPATH"]]
                                                          if env.get("PYTHONPATH") else []))
    return subprocess.run([SPHKIT, *args], capture_output=True, text=True, env=env, cwd=cwd,
                          timeout=120)


@pytest.fixture(scope="module")
def plugin(tmp_path_factory):
    return install_plugin(tmp_path_factory.mktemp("site") / "site",
                          {"my-tube": "mytube:MyTube", "my-still": "mytube:MyStill"})


def test_plugin_is_listed(plugin):
    proc = sphkit("list", path=plugin)
    assert proc.returncode == 0, proc.stderr
    lines = {ln.split()[0]: ln for ln in proc.stdout.splitlines() if ln.strip()}
    assert "a throwaway coarse Sod tube from a test plugin" in lines["my-tube"]
    assert "uniform gas at rest" in lines["my-still"]
    assert "shock-tube" in lines and "sod" in lines  # the built-ins are still there
    assert "my-tube" not in proc.stderr and "my-still" not in proc.stderr  # no warnings


def test_plugin_show_and_run(plugin, tmp_path):
    proc = sphkit("show", "my-tube", path=plugin)
    assert proc.returncode == 0, proc.stderr
    assert "n_left" in proc.stdout and "'sod'" in proc.stdout  # its own defaults

    out = tmp_path / "out"
    proc = sphkit("run", "my-tube", "--out", str(out), "--no-progress", path=plugin,
                  cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    report = json.loads((out / "report.json").read_text())
    assert report["status"] == "ok"
    assert report["scenario"] == "my-tube"
    assert report["t_end"] == pytest.approx(0.1)
    assert [e["t"] for e in report["errors"]] == pytest.approx([0.0, 0.05, 0.1])
    assert 0 < report["errors"][-1]["rho"] < 0.05  # coarse, but the Sod solution
    run = json.loads((out / "run.json").read_text())
    assert run["parameters"]["n_left"] == 64 and run["parameters"]["preset"] == "sod"
    pvd = ET.parse(out / "snapshot.pvd").getroot()
    files = [d.get("file") for d in pvd.iter("DataSet")]
    assert files == [f"snapshot_{k:04d}.vtu" for k in range(3)]
    assert all((out / f).exists() for f in files)
    assert (out / "profiles.png").stat().st_size > 0


def test_plain_scenario_plugin_runs(plugin, tmp_path):
    """A plugin that uses only sphkit's public API (Scenario's default
    t_end/output_times/figures) runs too."""
    proc = sphkit("run", "my-still", "--out", str(tmp_path / "o"), "--no-progress",
                  path=plugin, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    report = json.loads((tmp_path / "o" / "report.json").read_text())
    assert report["status"] == "ok" and report["errors"] == []
    assert report["energy_drift"] < 1e-10  # uniform periodic gas: nothing happens
    assert not (tmp_path / "o" / "profiles.png").exists()


def test_uninstall_removes_it(tmp_path):
    site = install_plugin(tmp_path / "site", {"my-tube": "mytube:MyTube"})
    assert "my-tube" in sphkit("list", path=site).stdout
    shutil.rmtree(site / "mytube-0.1.dist-info")
    proc = sphkit("list", path=site)
    assert proc.returncode == 0 and "my-tube" not in proc.stdout


# ---------------------------------------------------------------- errors
def test_unknown_scenario_suggests_nearest(capsys):
    with pytest.raises(ScenarioNotFound, match=r"did you mean 'shock-tube'"):
        get_scenario("shock-tub")
    proc = sphkit("run", "shock-tub", "--no-progress")
    assert proc.returncode == 1
    assert "no scenario named 'shock-tub'" in proc.stderr
    assert "did you mean 'shock-tube'" in proc.stderr
    assert "Traceback" not in proc.stderr and proc.stdout == ""
    # the same through main() in-process (fast): exit code and stderr
    from sphkit.cli import main

    assert main(["show", "sodd"]) == 1
    err = capsys.readouterr().err
    assert err.startswith("sphkit: error: ") and "did you mean 'sod'" in err


def test_entry_point_to_a_non_scenario_is_reported(tmp_path):
    """An entry point naming something that is not a Scenario subclass, or a
    module that does not import, is a clear sphkit error for ``run``/``show``;
    ``list`` still lists the good scenarios and marks the broken ones."""
    site = install_plugin(tmp_path / "site", {"not-a-scenario": "mytube:NOT_A_SCENARIO",
                                              "no-module": "nosuchmodule_sphkit:X"},
                          dist="broken")
    proc = sphkit("run", "not-a-scenario", "--no-progress", path=site, cwd=tmp_path)
    assert proc.returncode == 1
    assert "'not-a-scenario'" in proc.stderr and "mytube:NOT_A_SCENARIO" in proc.stderr
    assert "not a sphkit Scenario subclass" in proc.stderr
    assert "Traceback" not in proc.stderr

    proc = sphkit("list", path=site)
    assert proc.returncode == 0, proc.stderr
    lines = {ln.split()[0]: ln for ln in proc.stdout.splitlines() if ln.strip()}
    assert "broken" in lines["not-a-scenario"] and "broken" in lines["no-module"]
    assert "Liu & Liu" in lines["shock-tube"]


def test_registry_in_process_rejects_non_scenario(tmp_path, monkeypatch):
    """The same through the Python API: importlib.metadata picks the
    dist-info up from sys.path; the registry raises ScenarioNotFound (a
    SphkitError) naming the entry point, also for a module that does not
    import (not a bare ModuleNotFoundError traceback)."""
    site = install_plugin(tmp_path / "site", {"not-a-scenario": "mytube:NOT_A_SCENARIO",
                                              "no-module": "nosuchmodule_sphkit:X",
                                              "my-tube": "mytube:MyTube"},
                          dist="inproc")
    monkeypatch.syspath_prepend(str(site))
    monkeypatch.delitem(sys.modules, "mytube", raising=False)
    from sphkit.scenarios import registry

    reg = registry()
    assert "not-a-scenario" in list(reg) and "my-tube" in list(reg)
    with pytest.raises(SphkitError, match="not a sphkit Scenario subclass"):
        reg["not-a-scenario"]
    with pytest.raises(ScenarioNotFound, match=r"'no-module'.*could not be loaded.*"
                       r"nosuchmodule_sphkit"):
        reg["no-module"]
    cls = reg["my-tube"]
    assert issubclass(cls, Scenario) and cls.name == "my-tube"
    sys.modules.pop("mytube", None)


def test_check_positive_names_the_first_parameter_not_above_zero():
    from sphkit.scenarios import check_positive

    check_positive({"a": 1.0, "b": float("inf")}, ("a", "b"))      # inf passes, as before
    for bad in (0.0, -2.0, float("nan")):
        with pytest.raises(ParameterError, match=rf"^b = {bad!r}; expected > 0$"):
            check_positive({"a": 1.0, "b": bad, "c": -1.0}, ("a", "b", "c"))
