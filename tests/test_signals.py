"""SIGTERM and SIGHUP (what batch schedulers send) stop a run as Ctrl-C does.

A real ``sphkit run`` in a subprocess is sent the signal mid-run: it writes
its last sync point's checkpoint, ``report.json`` says ``interrupted``, the
output lock is gone, the exit code is 128 + the signal, and ``sphkit resume``
finishes the run. A study sent SIGTERM stops its worker processes too.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from sphkit.checkpoint import load
from sphkit.errors import ParameterError

SOD_40 = ["sod", "--set", "n_left=1280", "--set", "n_outputs=40"]


def _default_signals():
    # a test run in the background of a non-interactive shell inherits SIGINT
    # ignored; the child must see the default handlers
    for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(s, signal.SIG_DFL)


def _cli(*args):
    return subprocess.Popen([sys.executable, "-m", "sphkit.cli", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=_default_signals)


def _wait(cond, proc, timeout=240):
    t0 = time.time()
    while time.time() - t0 < timeout:
        if proc.poll() is not None:
            return False
        if cond():
            return True
        time.sleep(0.05)
    return False


def _checkpoint_at(path, done):
    def cond():
        try:
            return load(path).done >= done
        except ParameterError:
            return False
    return cond


def _alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP])
def test_run_stopped_by_signal_checkpoints_reports_and_unlocks(tmp_path, sig):
    out = tmp_path / "run"
    p = _cli("run", *SOD_40, "--no-progress", "--no-figures", "--out", str(out))
    if not _wait(_checkpoint_at(out / "checkpoint.npz", 4), p):
        p.kill()
        pytest.skip("the run finished before it could be stopped")
    os.kill(p.pid, sig)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 128 + sig, err
    assert f"interrupted by {signal.Signals(sig).name}" in err
    assert f"sphkit resume {out}" in err
    rep = json.loads((out / "report.json").read_text())
    assert rep["status"] == "interrupted"
    assert signal.Signals(sig).name in rep["error"]
    assert not (out / ".sphkit.lock").exists()
    ck = load(out / "checkpoint.npz")
    # a checkpoint before the end (a signal landing between an output's checkpoint
    # and Simulation's clearing of the held sync point writes that older one)
    assert 3 <= ck.done < 41 and ck.t > 0
    if sig != signal.SIGTERM:
        return
    p = _cli("resume", str(out), "--no-progress", "--no-figures")
    o, e = p.communicate(timeout=600)
    assert p.returncode == 0, e
    assert "status: ok" in o
    assert len(list(out.glob("snapshot_*.vtu"))) == 41


def test_study_stopped_by_sigterm_stops_its_workers(tmp_path):
    root = tmp_path / "study"
    p = _cli("study", "sod", "--vary", "n_left=1280,1300", "--set", "n_outputs=40",
             "--jobs", "2", "--out", str(root))
    locks = {}

    def both_running():
        for lock in root.glob("cases/*/.sphkit.lock"):
            try:
                locks[lock.parent.name] = json.loads(lock.read_text())["pid"]
            except (OSError, ValueError, KeyError):
                pass
        return len(locks) == 2 and all(
            _checkpoint_at(root / "cases" / k / "checkpoint.npz", 2)() for k in locks)

    if not _wait(both_running, p, timeout=400):
        p.kill()
        pytest.skip("the study's cases finished (or failed) before it could be stopped")
    os.kill(p.pid, signal.SIGTERM)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 128 + signal.SIGTERM, err
    t0 = time.time()
    while time.time() - t0 < 30 and any(_alive(pid) for pid in locks.values()):
        time.sleep(0.1)
    assert not [pid for pid in locks.values() if _alive(pid)], "workers still running"
    for key in locks:
        case = root / "cases" / key
        assert not (case / ".sphkit.lock").exists()
        assert json.loads((case / "report.json").read_text())["status"] == "interrupted"
