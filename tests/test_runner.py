"""The run layer (:mod:`sphkit.runner`): provenance on resume, I/O errors named by the
folder they happen in, and case locks taken over only from processes that are gone."""
from __future__ import annotations

import errno
import json
import socket
import subprocess
import sys

import pytest

from sphkit.checkpoint import load
from sphkit.cli import main
from sphkit.errors import OutputError, ParameterError
from sphkit.io.outdir import LOCK_NAME, OutputDir
from sphkit.runner import provenance, resume_run, run_scenario
from sphkit.studies import run_study_case

SOD = {"n_left": 64, "t_end": 0.02, "n_outputs": 2}


# ---------------------------------------------------------------- provenance
@pytest.fixture
def finished(tmp_path):
    out = tmp_path / "run"
    run_scenario("sod", SOD, out=out, progress=False, figures=False)
    return out


def test_run_json_and_checkpoint_carry_one_provenance_hash(finished):
    run = json.loads((finished / "run.json").read_text())
    saved = load(finished / "checkpoint.npz").meta["provenance"]
    assert len(run["provenance"]) == 64 and saved["sha256"] == run["provenance"]
    assert saved["parameters"] == run["parameters"]
    # the hash is of the canonical record: recomputed from run.json, the same
    assert provenance(run["scenario"], run["parameters"], run["components"])["sha256"] == \
        run["provenance"]


@pytest.mark.parametrize("key, value, named", [
    ("gamma", 1.6, "gamma (checkpoint 1.4, run.json 1.6)"),
    ("n_left", 80, "n_left (checkpoint 64, run.json 80)"),
    ("t_end", 0.03, "t_end (checkpoint 0.02, run.json 0.03)"),
])
def test_resume_refuses_a_run_json_that_is_not_the_checkpoints(finished, key, value, named):
    path = finished / "run.json"
    run = json.loads(path.read_text())
    run["parameters"][key] = value
    path.write_text(json.dumps(run))
    with pytest.raises(ParameterError, match="does not describe the run that wrote the "
                       "checkpoint") as e:
        resume_run(finished, progress=False, figures=False)
    assert named in str(e.value)
    assert not (finished / LOCK_NAME).exists()


def test_cli_resume_names_the_differing_key(finished, capsys):
    path = finished / "run.json"
    run = json.loads(path.read_text())
    run["parameters"]["kernel"] = "quintic"
    path.write_text(json.dumps(run))
    assert main(["resume", str(finished), "--no-progress", "--no-figures"]) == 1
    err = capsys.readouterr().err
    assert "kernel (checkpoint 'cubic', run.json 'quintic')" in err
    assert "components.kernel" in err


# ---------------------------------------------------------------- the right folder
def _failing_run(monkeypatch, exc):
    import sphkit.simulation

    def run(self, *a, **kw):
        raise exc
    monkeypatch.setattr(sphkit.simulation.Simulation, "run", run)


def test_full_cache_named_as_the_cache_not_the_output(tmp_path, monkeypatch):
    cache = tmp_path / "cache"
    monkeypatch.setenv("SPHKIT_CACHE", str(cache))
    full = OSError(errno.ENOSPC, "No space left on device",
                   str(cache / "engine" / "__pycache__" / "sphkit_engine_0.nbi"))
    _failing_run(monkeypatch, full)
    out = tmp_path / "out"
    with pytest.raises(OutputError) as e:
        run_scenario("sod", SOD, out=out, progress=False, figures=False)
    msg = str(e.value)
    assert "the disk is full" in msg and "sphkit engine cache (SPHKIT_CACHE)" in msg
    assert str(cache / "engine") in msg and "not the output directory" in msg


def test_full_disk_without_a_file_name_lists_each_folder(tmp_path, monkeypatch):
    cache = tmp_path / "cache"
    monkeypatch.setenv("SPHKIT_CACHE", str(cache))
    _failing_run(monkeypatch, OSError(errno.ENOSPC, "No space left on device"))
    out = tmp_path / "out"
    with pytest.raises(OutputError) as e:
        run_scenario("sod", SOD, out=out, progress=False, figures=False)
    msg = str(e.value)
    assert "the file was not named" in msg
    assert f"the output directory {out}:" in msg and f"SPHKIT_CACHE) {cache / 'engine'}:" in msg


def test_full_output_directory_named_as_the_output(tmp_path, monkeypatch):
    out = tmp_path / "out"
    _failing_run(monkeypatch, OSError(errno.ENOSPC, "No space left on device",
                                      str(out / "snapshot_0001.vtu")))
    with pytest.raises(OutputError, match=r"cannot write .*snapshot_0001.vtu: the disk is "
                       "full$"):
        run_scenario("sod", SOD, out=out, progress=False, figures=False)


# ---------------------------------------------------------------- case locks
def _lock(d, pid):
    d.mkdir(parents=True, exist_ok=True)
    (d / LOCK_NAME).write_text(json.dumps({"host": socket.gethostname(), "pid": pid,
                                           "started": "2026-01-01 00:00:00"}))


def _task(d):
    return {"scenario": "sod", "overrides": {"n_left": "64", "t_end": "0.02"},
            "varied": {"n_left": "64"}, "key": "k0", "dir": str(d), "repeat": 1}


@pytest.fixture
def live_pid():
    p = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(120)"])
    yield p.pid
    p.kill()
    p.wait()


@pytest.fixture
def dead_pid():
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def test_output_dir_held_by_another_live_process_is_refused(tmp_path, live_pid):
    _lock(tmp_path / "out", live_pid)
    with pytest.raises(OutputError, match=f"in use by pid {live_pid}"):
        with OutputDir(tmp_path / "out"):
            pass
    assert json.loads((tmp_path / "out" / LOCK_NAME).read_text())["pid"] == live_pid


def test_case_lock_of_a_live_process_is_not_taken_over(tmp_path, live_pid):
    d = tmp_path / "case"
    _lock(d, live_pid)
    rec = run_study_case(_task(d))
    assert rec["status"] == "failed" and f"in use by pid {live_pid}" in rec["error"]
    assert json.loads((d / LOCK_NAME).read_text())["pid"] == live_pid   # left alone
    assert not (d / "report.json").exists()


def test_case_lock_of_a_process_that_is_gone_is_taken_over(tmp_path, dead_pid):
    d = tmp_path / "case"
    _lock(d, dead_pid)
    rec = run_study_case(_task(d))
    assert rec["status"] == "ok", rec["error"]
    assert not (d / LOCK_NAME).exists()
    assert json.loads((d / "report.json").read_text())["status"] == "ok"


def test_provenance_ignores_the_thread_count_only():
    comps = {"kernel": {"class": "CubicSpline"},
             "engine": {"class": "compiled", "threads": 4, "skin": 0.1}}
    a = provenance("sod", {"n_left": 64}, comps)
    b = provenance("sod", {"n_left": 64}, {**comps, "engine": {**comps["engine"], "threads": 1}})
    c = provenance("sod", {"n_left": 64}, {**comps, "engine": {**comps["engine"], "skin": 0.2}})
    assert a["sha256"] == b["sha256"] != c["sha256"]
    assert comps["engine"]["threads"] == 4          # the caller's dict is left alone


def test_resume_refuses_a_run_json_with_edited_components(finished):
    """The parameters build the components; a run.json that claims others (here
    alpha = 0.5 while its parameters give 1.0) is not the run being resumed."""
    path = finished / "run.json"
    run = json.loads(path.read_text())
    run["components"]["viscosity"]["alpha"] = 0.5
    path.write_text(json.dumps(run))
    with pytest.raises(ParameterError, match=r"components differ from those its parameters "
                                             r"build, in components.viscosity"):
        resume_run(finished, progress=False, figures=False)
    assert not (finished / LOCK_NAME).exists()


def test_resume_of_an_unedited_run_json_is_accepted(finished):
    report, _ = resume_run(finished, progress=False, figures=False)
    assert report.status == "ok"
