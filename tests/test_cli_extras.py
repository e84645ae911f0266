"""The command line a user expects: --version, --import, output times, run --from,
sphkit report, truthful run.json, duplicate plugin names, a collision's results."""
from __future__ import annotations

import json
import logging
import subprocess
import sys
import textwrap

import pytest

from sphkit import ParameterError, get_scenario
from sphkit.cli import main


def _run(*args):
    return main(list(args) + ["--no-progress"])


def test_preset_states_are_what_run_json_records(tmp_path):
    """`--set preset=toro3 --set rho_l=2` used to record rho_l = 2 while the run
    used the preset's 1; now the clash is refused and run.json holds the preset's."""
    sc = get_scenario("sod")
    with pytest.raises(ParameterError, match="rho_l given with preset='toro3'"):
        sc.resolve({"preset": "toro3", "rho_l": 2})
    assert _run("run", "sod", "--set", "preset=toro3", "--set", "n_left=64", "--out",
                str(tmp_path), "--no-figures") == 0
    params = json.loads((tmp_path / "run.json").read_text())["parameters"]
    assert (params["rho_l"], params["p_l"], params["p_r"]) == (1.0, 1000.0, 0.01)
    assert sc.resolve(params) == params          # what resume and --from do


def test_run_from_reproduces_a_run(tmp_path, capsys):
    a, b = tmp_path / "a", tmp_path / "b"
    assert _run("run", "sod", "--set", "preset=toro3", "--set", "n_left=64",
                "--output-every", "0.004", "--out", str(a), "--no-figures") == 0
    first = capsys.readouterr().out
    assert _run("run", "--from", str(a / "run.json"), "--out", str(b), "--no-figures") == 0
    second = capsys.readouterr().out
    ra, rb = (json.loads((d / "report.json").read_text()) for d in (a, b))
    assert ra["errors"] == rb["errors"] and ra["steps"] == rb["steps"]
    assert [e["t"] for e in ra["errors"]] == [0.0, 0.004, 0.008, 0.012]

    def strip(text):
        return [ln for ln in text.splitlines() if "cost" not in ln and "outputs in" not in ln]
    assert strip(first) == strip(second)
    # --from plus --set: the same run with one change
    c = tmp_path / "c"
    assert _run("run", "--from", str(a), "--set", "n_left=128", "--out", str(c),
                "--no-figures") == 0
    assert json.loads((c / "run.json").read_text())["parameters"]["n_left"] == 128
    assert main(["run", "sod", "--from", str(a)]) == 1


def test_output_times(tmp_path, capsys):
    assert _run("run", "shock-tube", "--output-times", "0.05,0.12", "--out", str(tmp_path),
                "--no-figures") == 0
    rep = json.loads((tmp_path / "report.json").read_text())
    assert [e["t"] for e in rep["errors"]] == [0.0, 0.05, 0.12, 0.2]
    assert len(list(tmp_path.glob("snapshot_*.vtu"))) == 4
    capsys.readouterr()
    assert main(["run", "shock-tube", "--output-times", "0.05,0.3", "--out",
                 str(tmp_path / "x")]) == 1
    assert "lie outside (0, t_end = 0.2]" in capsys.readouterr().err
    assert main(["run", "shock-tube", "--output-times", "a,b", "--out", str(tmp_path / "y")]) == 1
    assert main(["run", "shock-tube", "--output-every", "-1", "--out", str(tmp_path / "z")]) == 1


def test_report_reprints_and_redraws(tmp_path, capsys):
    assert _run("run", "shock-tube", "--out", str(tmp_path)) == 0
    printed = capsys.readouterr().out.split("outputs in")[0].rstrip("\n")
    fig = tmp_path / "profiles.png"
    fig.unlink()
    assert main(["report", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert out.startswith(printed)                     # the same report, every line
    assert fig.stat().st_size > 10_000 and "figures redrawn" in out
    assert main(["report", str(tmp_path / "nothing")]) == 1


def test_import_registers_a_users_kernel(tmp_path):
    """`sphkit --import MODULE`: a kernel defined in the user's own file, no plugin."""
    (tmp_path / "mykernel.py").write_text(textwrap.dedent('''
        import math
        from typing import ClassVar
        import attrs
        import numpy as np
        from sphkit import Kernel

        @attrs.define(frozen=True)
        class WendlandC6(Kernel):
            name: ClassVar[str] = "wendland6"
            support: ClassVar[float] = 2.0

            def sigma(self):
                return (55 / 64, 39 / (14 * math.pi), 1365 / (512 * math.pi))[self.dim - 1]

            def f(self, q):
                s = np.clip(np.asarray(q, dtype=float) / 2.0, 0.0, 1.0)
                if self.dim == 1:
                    return (1 - s)**7 * (1 + 7 * s + 19 * s**2 + 21 * s**3)
                return (1 - s)**8 * (1 + 8 * s + 25 * s**2 + 32 * s**3)

            def df(self, q):
                s = np.clip(np.asarray(q, dtype=float) / 2.0, 0.0, 1.0)
                if self.dim == 1:
                    return 0.5 * (-6 * s * (1 - s)**6 * (3 + 18 * s + 35 * s**2))
                return 0.5 * (-22 * s * (1 - s)**7 * (1 + 7 * s + 16 * s**2))
        '''))
    cmd = [sys.executable, "-m", "sphkit.cli", "--import", "mykernel", "run", "shock-tube",
           "--set", "kernel=wendland6", "--out", str(tmp_path / "out"), "--no-progress",
           "--no-figures"]
    p = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    assert "run report: shock-tube" in p.stdout and "status: ok" in p.stdout
    comp = json.loads((tmp_path / "out" / "run.json").read_text())["components"]["kernel"]
    assert comp["class"] == "WendlandC6"
    p = subprocess.run(cmd[:4] + ["nosuchmodule"] + cmd[5:], cwd=tmp_path,
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 1 and "--import nosuchmodule" in p.stderr


def test_two_plugins_with_one_name_are_reported(monkeypatch, caplog):
    from importlib.metadata import EntryPoint

    import sphkit.scenarios as scen

    eps = [EntryPoint("sod", "sphkit_hydro:SodShockTube", "sphkit.scenarios"),
           EntryPoint("sod", "sphkit_hydro:LiuLiuShockTube", "sphkit.scenarios")]
    monkeypatch.setattr(scen, "entry_points", lambda group: eps)
    monkeypatch.setattr(scen, "_warned", set())
    with caplog.at_level(logging.WARNING, logger="sphkit"):
        cls = scen.registry()["sod"]
    assert cls.__name__ == "LiuLiuShockTube"
    msg = " ".join(r.getMessage() for r in caplog.records)
    assert "'sod' is registered twice" in msg and "SodShockTube" in msg


def test_collision_results_in_the_printed_report(tmp_path, capsys):
    assert _run("run", "planet-collision", "--set", "n=50", "--set", "t_end=2",
                "--set", f"cache_dir={tmp_path}/cache", "--out", str(tmp_path / "o"),
                "--no-figures") in (0, 2)
    out = capsys.readouterr().out
    line = [ln for ln in out.splitlines() if ln.strip().startswith("results")][0]
    assert "remnant_mass" in line and "ejected_fraction" in line and "spin_period" in line
    rep = json.loads((tmp_path / "o" / "report.json").read_text())
    ana = json.loads((tmp_path / "o" / "analysis.json").read_text())["remnant"][-1]
    assert rep["results"]["remnant_mass"] == ana["remnant_mass"]
