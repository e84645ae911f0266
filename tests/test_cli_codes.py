"""Exit codes (one per outcome, one table) and input refused before any work starts."""
from __future__ import annotations

import json
import re
import signal
from pathlib import Path

import pytest

from sphkit import ParameterError, get_scenario
from sphkit.cli import EXIT_CODES, main

SMALL = ["--set", "n_left=64", "--set", "t_end=0.02", "--no-progress", "--no-figures"]
GUIDE = Path(__file__).resolve().parent.parent / "docs" / "user-guide.md"


# ---------------------------------------------------------------- exit codes
def test_ok_is_0(tmp_path):
    assert main(["run", "sod", *SMALL, "--out", str(tmp_path / "a")]) == 0


def test_error_is_1(tmp_path, capsys):
    assert main(["run", "sod", "--set", "n_lft=40", "--out", str(tmp_path / "a")]) == 1
    assert "did you mean 'n_left'" in capsys.readouterr().err
    # a run that starts and fails: 1 too, and report.json says failed
    assert main(["run", "shock-tube", "--set", "dt=0.02", "--no-progress", "--no-figures",
                 "--out", str(tmp_path / "b")]) == 1
    assert json.loads((tmp_path / "b" / "report.json").read_text())["status"] == "failed"


def test_usage_error_is_2(capsys):
    with pytest.raises(SystemExit) as e:
        main(["run", "sod", "--no-such-option"])
    assert e.value.code == 2
    with pytest.raises(SystemExit) as e:
        main([])
    assert e.value.code == 2


def test_suspect_is_3_not_the_usage_code(tmp_path, capsys):
    """Euler on the tube: the energy check fails; 3, and 0 with --allow-suspect."""
    args = ["run", "sod", "--set", "n_left=160", "--set", "integrator=euler", "--no-progress",
            "--no-figures"]
    assert main([*args, "--out", str(tmp_path / "a")]) == 3
    assert "verdict suspect" in capsys.readouterr().err
    assert main([*args, "--out", str(tmp_path / "b"), "--allow-suspect"]) == 0
    assert json.loads((tmp_path / "b" / "report.json").read_text())["status"] == "suspect"


def test_codes_are_distinct_and_interrupted_is_128_plus_the_signal():
    from sphkit.cli import exit_interrupted
    from sphkit.runner import Stopped

    assert sorted(EXIT_CODES) == [0, 1, 2, 3, 129, 130, 143]
    assert exit_interrupted(KeyboardInterrupt()) == 130
    assert exit_interrupted(Stopped(signal.SIGTERM)) == 143
    assert exit_interrupted(Stopped(signal.SIGHUP)) == 129


def test_help_epilog_lists_every_code(capsys):
    with pytest.raises(SystemExit):
        main(["--help"])
    out = capsys.readouterr().out
    assert "exit codes:" in out
    for code in EXIT_CODES:
        assert re.search(rf"^\s+{code}\s+\S", out, re.M), code


def test_user_guide_has_the_one_table():
    text = GUIDE.read_text()
    section = text.split("## Exit codes", 1)[1].split("\n## ", 1)[0]
    rows = re.findall(r"^\| `?(\d+)`?", section, re.M)
    assert sorted(int(r) for r in rows) == sorted(EXIT_CODES)


# ---------------------------------------------------------------- refused before work
@pytest.mark.parametrize("args, match", [
    (["--set", "n_left=320.5"], r"'n_left' = '320.5': expected an integer"),
    (["--set", "n_outputs=-3"], r"'n_outputs' = -3: expected an integer >= 1"),
    (["--set", "n_outputs=0"], r"'n_outputs' = 0"),
    (["--output-every", "0"], r"--output-every 0.0: expected a time > 0"),
    (["--output-every", "nan"], r"--output-every nan"),
    (["--output-times", ""], r"--output-times '': expected comma-separated times"),
    (["--output-times", "0.01,,0.02"], r"expected comma-separated times"),
    (["--set", "n_left=40", "--set", "n_left=80"], r"--set n_left: given twice"),
])
def test_run_refuses_before_any_work(tmp_path, capsys, args, match):
    out = tmp_path / "out"
    assert main(["run", "sod", *args, "--no-progress", "--out", str(out)]) == 1
    assert re.search(match, capsys.readouterr().err)
    assert not out.exists()          # refused before the output folder was touched


@pytest.mark.parametrize("value", [320.5, "320.5", True, float("inf")])
def test_integer_parameters_refuse_non_integers(value):
    with pytest.raises(ParameterError, match="'n_left'.*expected an integer"):
        get_scenario("sod").resolve({"n_left": value})


@pytest.mark.parametrize("value", [320, 320.0, "320", " 320 ", "320.0"])
def test_integer_parameters_take_whole_numbers(value):
    params = get_scenario("sod").resolve({"n_left": value})
    assert params["n_left"] == 320 and type(params["n_left"]) is int


def test_run_from_a_run_json_with_a_fractional_count(tmp_path, capsys):
    run = {"scenario": "sod", "parameters": {"n_left": 320.5, "t_end": 0.02}}
    (tmp_path / "run.json").write_text(json.dumps(run))
    assert main(["run", "--from", str(tmp_path / "run.json"), "--out",
                 str(tmp_path / "out"), "--no-progress"]) == 1
    assert "'n_left' = 320.5: expected an integer" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("args, match", [
    (["--vary", "n_left=40,80", "--vary", "n_left=60"], r"--vary n_left: given twice"),
    (["--zip", "cfl=0.3,0.4", "--zip", "cfl=0.2,0.1"], r"--zip cfl: given twice"),
    (["--set", "n_left=40", "--vary", "n_left=80,160"],
     r"n_left: given to --set and to --vary or --zip"),
    (["--vary", "n_left=64,128", "--metric", "rhoo"],
     r"--metric 'rhoo' is not known for scenario 'sod' \(did you mean 'rho'\?\)"),
    (["--vary", "n_left=64,128", "--metric", "remnant_mass"],
     r"--metric 'remnant_mass' is not known"),
])
def test_study_refuses_before_any_case_runs(tmp_path, capsys, args, match):
    out = tmp_path / "study"
    assert main(["study", "sod", *args, "--set", "t_end=0.02", "--jobs", "1",
                 "--out", str(out)] if "--set" not in args else
                ["study", "sod", *args, "--jobs", "1", "--out", str(out)]) == 1
    assert re.search(match, capsys.readouterr().err)
    assert not out.exists()          # no case ran


def test_study_api_refuses_set_and_vary_on_one_key():
    from sphkit.studies import plan

    with pytest.raises(ParameterError, match="n_left: given to --set and to --vary"):
        plan("sod", vary={"n_left": "40,80"}, sets={"n_left": 60})


# ---------------------------------------------------------------- a binary file as a table
BINARY = bytes(range(256)) * 8


@pytest.mark.parametrize("make, args, match", [
    (lambda d: (d / "run.json").write_bytes(BINARY), ["run", "--from", "{d}/run.json"],
     r"--from .*run.json: a binary file, not a run.json"),
    (lambda d: [(d / "run.json").write_bytes(BINARY), (d / ".sphkit-files.json").write_text(
        '{"files": []}')], ["resume", "{d}"], r"no readable run.json to resume from \(.*"
                                              r"run.json is a binary file, not JSON text\)"),
    (lambda d: (d / "run.json").write_bytes(BINARY), ["report", "{d}"],
     r"no readable run.json \(.*is a binary file"),
    (lambda d: (d / "run.json").write_text("[1, 2]"), ["report", "{d}"],
     r"run.json: no readable run.json \(a JSON list, not an object\)"),
])
def test_a_binary_file_given_as_a_table_is_named(tmp_path, capsys, make, args, match):
    make(tmp_path)
    assert main([a.format(d=tmp_path) for a in args]) == 1
    err = capsys.readouterr().err
    assert re.search(match, err), err
    assert "Traceback" not in err


def test_an_interrupt_after_the_run_finished_says_so(tmp_path, monkeypatch, capsys):
    """Ctrl-C while the figures are drawn: the run's report says ok, and so does
    the message (no 'continue with sphkit resume' for a run that ended)."""
    from sphkit.cli import main
    from sphkit_hydro.shocktube import ShockTube

    def figures(self, recorder, params, directory):
        raise KeyboardInterrupt
    monkeypatch.setattr(ShockTube, "figures", figures)
    code = main(["run", "sod", "--set", "n_left=64", "--set", "t_end=0.02", "--no-progress",
                 "--out", str(tmp_path / "run")])
    err = capsys.readouterr().err
    assert code == 130
    assert "interrupted after the run finished (report.json: ok)" in err
    assert "sphkit resume" not in err
