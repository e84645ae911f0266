"""The output directory: one run at a time, no stale or orphaned files, clear I/O errors."""
from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from sphkit.runner import run_scenario
from sphkit.errors import OutputError
from sphkit.io.outdir import LOCK_NAME, MANIFEST_NAME, OutputDir

SOD = {"n_left": 80, "t_end": 0.03, "n_outputs": 3}


def _pvd_files(d):
    import xml.etree.ElementTree as ET
    root = ET.parse(d / "snapshot.pvd").getroot()
    return [ds.get("file") for ds in root.iter("DataSet")]


def test_second_run_refused_while_locked(tmp_path):
    d = tmp_path / "out"
    with OutputDir(d):
        assert (d / LOCK_NAME).exists()
        with pytest.raises(OutputError, match=r"in use by pid %d" % os.getpid()):
            run_scenario("sod", SOD, out=d, progress=False, figures=False)
    assert not (d / LOCK_NAME).exists()      # released, the next run may start
    rep, _ = run_scenario("sod", SOD, out=d, progress=False, figures=False)
    assert rep.status == "ok" and not (d / LOCK_NAME).exists()


def test_stale_lock_of_dead_process_taken_over(tmp_path, caplog):
    d = tmp_path / "out"
    d.mkdir()
    proc = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True)
    dead = int(proc.stdout)                  # that process has exited
    import socket
    (d / LOCK_NAME).write_text(json.dumps({"host": socket.gethostname(), "pid": dead,
                                           "started": "then"}))
    rep, _ = run_scenario("sod", SOD, out=d, progress=False, figures=False)
    assert rep.status == "ok"
    assert any("no longer exists" in r.getMessage() for r in caplog.records)


def test_rerun_leaves_no_stale_snapshots_or_figures(tmp_path):
    d = tmp_path / "out"
    run_scenario("sod", dict(SOD, n_outputs=6), out=d, progress=False, figures=True)
    figs = sorted(p.name for p in d.glob("*.png"))
    assert figs and len(list(d.glob("snapshot_*.vtu"))) == 7
    (d / "my-notes.txt").write_text("mine")
    run_scenario("sod", SOD, out=d, progress=False, figures=False)
    vtus = sorted(p.name for p in d.glob("snapshot_*.vtu"))
    assert len(vtus) == 4 and sorted(_pvd_files(d)) == vtus
    assert not list(d.glob("*.png")), "a --no-figures rerun kept the old figures"
    assert (d / "my-notes.txt").read_text() == "mine"   # never touches foreign files
    listed = json.loads((d / MANIFEST_NAME).read_text())["files"]
    assert set(vtus) <= set(listed) and "report.json" in listed


def test_failed_rerun_does_not_leave_pvd_to_missing_files(tmp_path):
    """The second run fails at its first evaluation: the old PVD must not survive
    pointing at the VTUs that were cleared."""
    d = tmp_path / "out"
    run_scenario("sod", SOD, out=d, progress=False, figures=False)
    with pytest.raises(Exception):
        run_scenario("sod", dict(SOD, gamma=-1.0), out=d, progress=False, figures=False)
    if (d / "snapshot.pvd").exists():
        for f in _pvd_files(d):
            assert (d / f).exists(), f
    assert not (d / LOCK_NAME).exists()


def test_orphaned_temporary_files_removed(tmp_path):
    d = tmp_path / "out"
    d.mkdir()
    proc = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True)
    orphan = d / f".snapshot_0003.tmp-{int(proc.stdout)}-deadbeef.vtu"
    orphan.write_text("half a file")
    mine = d / f".report.tmp-{os.getpid()}-cafe0000.json"   # a live process's: kept
    mine.write_text("{")
    with OutputDir(d):
        pass
    assert not orphan.exists() and mine.exists()


def test_output_path_is_a_file(tmp_path):
    f = tmp_path / "afile"
    f.write_text("x")
    with pytest.raises(OutputError, match="exists and is not a directory"):
        run_scenario("sod", SOD, out=f, progress=False, figures=False)


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only directories")
def test_read_only_directory(tmp_path):
    d = tmp_path / "ro"
    d.mkdir()
    d.chmod(0o500)
    try:
        with pytest.raises(OutputError, match="permission denied"):
            run_scenario("sod", SOD, out=d, progress=False, figures=False)
    finally:
        d.chmod(0o700)


def test_io_error_message_names_path_and_reason(tmp_path):
    import errno
    od = OutputDir(tmp_path)
    err = od.io_error(OSError(errno.ENOSPC, "No space left on device"), tmp_path / "s.vtu")
    assert isinstance(err, OutputError) and "s.vtu" in str(err) and "disk is full" in str(err)


def test_cli_second_run_clear_message(tmp_path):
    d = tmp_path / "out"
    with OutputDir(d):
        proc = subprocess.run([sys.executable, "-m", "sphkit.cli", "run", "sod", "--set",
                               "n_left=80", "--out", str(d), "--no-figures"],
                              capture_output=True, text=True)
    assert proc.returncode == 1
    assert "sphkit: error: output directory" in proc.stderr and "in use by" in proc.stderr
    assert "Traceback" not in proc.stderr
