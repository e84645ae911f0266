"""benchmarks/bench_swift.py's medians over repeated runs (the script itself needs SWIFT)."""
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
bench = pytest.importorskip("bench_swift")


def _row(sw, sk, nf=None):
    r = {"swift": {"wall_s": sw}, "sphkit": {"wall_s": sk}, "ratio": sw / sk}
    if nf is not None:
        r["sphkit_no_files"] = {"wall_s": nf}
        r["ratio_no_files"] = sw / nf
    return r


def test_medians_of_repeated_runs():
    rows = [_row(40.0, 20.0, 19.0), _row(36.0, 24.0, 18.0), _row(44.0, 22.0, 22.0)]
    med = bench._medians(rows)
    assert med["runs"] == 3
    assert med["swift_s"] == 40.0 and med["sphkit_s"] == 22.0
    assert med["ratio"] == pytest.approx(2.0)                 # of 2.0, 1.5, 2.0
    assert (med["ratio_min"], med["ratio_max"]) == (pytest.approx(1.5), pytest.approx(2.0))
    assert med["sphkit_no_files_s"] == 19.0
    assert med["ratio_no_files"] == pytest.approx(2.0)        # of 40/19, 2.0, 2.0
    assert med["ratio_no_files_max"] == pytest.approx(40.0 / 19.0)


def test_medians_without_the_no_files_run():
    med = bench._medians([_row(10.0, 5.0), _row(12.0, 4.0)])
    assert med["ratio"] == pytest.approx(2.5) and "ratio_no_files" not in med
    assert "sphkit_no_files_s" not in med


def test_repeat_must_be_positive(capsys):
    with pytest.raises(SystemExit):
        bench.main(["--repeat", "0"])
    assert "--repeat 0" in capsys.readouterr().err
