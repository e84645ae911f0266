"""Observers and output bookkeeping: snapshots of one run only, exact output times."""
from __future__ import annotations

from sphkit import get_scenario
from sphkit.runner import run_scenario
from sphkit.io.vtu import PVDCollection


def test_rerun_into_same_directory_leaves_no_stale_snapshots(tmp_path):
    out = tmp_path / "run"
    run_scenario("shock-tube", {"n_outputs": "4", "t_end": "0.02", "dt": "0.005"}, out,
                 progress=False, figures=False)
    assert len(list(out.glob("snapshot_*.vtu"))) == 5
    run_scenario("shock-tube", {"n_outputs": "1", "t_end": "0.01", "dt": "0.005"}, out,
                 progress=False, figures=False)
    names = sorted(p.name for p in out.glob("snapshot_*.vtu"))
    assert names == ["snapshot_0000.vtu", "snapshot_0001.vtu"]
    assert [t for t, _ in PVDCollection.read(out / "snapshot.pvd").entries] == [0.0, 0.01]


def test_output_times_are_round_numbers():
    sc = get_scenario("shock-tube")
    assert sc.output_times(sc.resolve({})) == [0.05, 0.1, 0.15, 0.2]
