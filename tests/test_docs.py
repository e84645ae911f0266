"""The docs' numbers come from runs this test repeats.

* README.md's sample report is what ``sphkit run shock-tube`` prints (all but
  the wall-time figures, which are the machine's);
* docs/stability.md's table lists exactly the registered cases with their
  expected verdicts; the ``slow`` test reruns the suite and checks every
  verdict and error printed there.
"""
from __future__ import annotations

import re
from pathlib import Path

import pytest

from sphkit.cli import run_scenario

ROOT = Path(__file__).resolve().parents[1]
#: report lines whose figures are wall times
WALL = ("cost",)


def _readme_report():
    text = (ROOT / "README.md").read_text()
    block = text.split("run report: shock-tube", 1)[1].split("```", 1)[0]
    lines = ("run report: shock-tube" + block).rstrip("\n").splitlines()
    return [ln for ln in lines if not ln.startswith("outputs in")]


def _comparable(lines):
    return [ln for ln in lines if not ln.strip().startswith(WALL)]


def test_readme_sample_report_is_what_the_run_prints(tmp_path):
    report, _ = run_scenario("shock-tube", out=tmp_path / "out", progress=False,
                             figures=False)
    printed = report.table().rstrip("\n").splitlines()
    readme = _readme_report()
    assert _comparable(printed) == _comparable(readme)
    # the cost line has the same shape: steps and evaluations are not the machine's
    cost = [ln for ln in printed if ln.strip().startswith("cost")][0]
    assert re.search(r"40 steps, 165 rhs evals", cost)
    assert "40 steps, 165 rhs evals" in [ln for ln in readme if "cost" in ln][0]


def _stability_rows():
    rows = {}
    for line in (ROOT / "docs" / "stability.md").read_text().splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) >= 9 and cells[1] in ("ok", "suspect", "failed") and cells[0] != "case":
            rows[cells[0]] = cells
    return rows


def test_stability_table_lists_the_registered_cases():
    from sphkit.stability import cases

    rows = _stability_rows()
    reg = cases()
    assert set(rows) == set(reg)
    for name, case in reg.items():
        assert rows[name][1] == case.expect, name          # the "expected" column
        assert rows[name][2] == case.expect, name          # the verdict the docs report
        assert rows[name][-1] == "yes", name


@pytest.mark.slow
def test_stability_table_is_what_the_suite_gives(tmp_path):
    """Rerun every case: the verdict, the failed checks and the error (as
    printed, 3 significant digits) are the docs' own."""
    from sphkit.stability import run_suite

    rows = _stability_rows()
    for r in run_suite(out=tmp_path):
        doc = rows[r["case"]]
        print(r["case"], r["verdict"], r.get("error"), doc)
        assert doc[2] == r["verdict"]
    md = {ln.split("|")[1].strip(): ln for ln in (tmp_path / "stability.md").read_text()
          .splitlines() if ln.startswith("| ") and not ln.startswith("| case")}
    for name, doc in rows.items():
        got = [c.strip() for c in md[name].strip().strip("|").split("|")]
        # case, expected, verdict, failed checks, error, energy drift, steps: not wall time
        assert got[:7] == doc[:7], name


# ---------------------------------------------------------------------------
# the machinery that runs the docs' code blocks (conftest.py at the root)

import conftest as docblocks  # noqa: E402  (the root conftest, imported by pytest)


def test_output_comparison_finds_a_changed_number():
    doc = "L1(rho) 0.00913 = 1.62 x (spacing 0.0075)\n40 steps"
    assert docblocks.compare_text(doc, doc) is None
    msg = docblocks.compare_text(doc, "L1(rho) 0.00917 = 1.62 x (spacing 0.0075)\n40 steps")
    assert msg and "documented 0.00913, printed 0.00917" in msg
    assert docblocks.compare_text(doc, doc.replace("40 steps", "41 steps"))
    # within the relative tolerance of 1e-6: the same
    assert docblocks.compare_text("E = 1.9461762107467888", "E = 1.9461762107467") is None
    assert docblocks.compare_text("E = 1.94617621", "E = 1.94617821")


def test_output_comparison_text_and_wall_times():
    doc = "  cost       0.181 s wall (0.061 s of it), 40 steps, 4.518 ms/step"
    got = "  cost       2.5 s wall (1.2 s of it), 40 steps, 60.1 ms/step"
    assert docblocks.compare_text(doc, got) is None            # wall times are the machine's
    assert docblocks.compare_text(doc, got.replace("40 steps", "39 steps"))
    assert "differs" in docblocks.compare_text("status: ok", "status: suspect (energy)")
    # "..." alone on a line: any lines; inside a line: any text
    assert docblocks.compare_text("first\n...\nlast", "first\na\nb\nlast") is None
    assert docblocks.compare_text("first\n...\nlast", "first\nlast") is None
    assert docblocks.compare_text("first\n...\nlast", "first\na\nlast but one")
    assert docblocks.compare_text("meshio v...-->", "meshio v5.3.5-->") is None
    # runs of spaces are alignment
    assert docblocks.compare_text("a   b", "a b") is None


def test_json_listing_compared_as_data():
    doc = '{"n": 440, "python": "...", "x": [0.1, 0.2]}'
    assert docblocks.compare("json", doc, '{"x": [0.1, 0.2], "python": "3.12", "n": 440}') is None
    assert "$.n" in docblocks.compare("json", doc, '{"x": [0.1, 0.2], "python": "3", "n": 441}')
    assert "keys" in docblocks.compare("json", doc, '{"x": [0.1, 0.2], "n": 440}')


def _fenced_blocks(path):
    text = path.read_text()
    return [(text.count("\n", 0, m.start()) + 1, m.group(1))
            for m in re.finditer(r"^```([\w-]*)\n", text, re.M)
            if not text[:m.start()].count("\n```") % 2]


def test_every_runnable_block_of_the_docs_is_a_test():
    """Each python, sh and console block of README.md and docs/*.md is collected
    (runs, or is skipped with its reason), and the listings the docs compare
    follow a block or name what produces them."""
    from sybil import Document

    pages = [ROOT / "README.md"] + sorted((ROOT / "docs").glob("*.md"))
    for page in pages:
        doc = Document(page.read_text(), str(page))
        regions = list(docblocks.parse_page(doc))
        lines = {getattr(r.parsed, "line", None) for r in regions}
        for r in regions:
            b = r.parsed
            if isinstance(b, docblocks.Block) and "skip" in b.directives:
                assert b.directives["skip"], f"{page.name}:{b.line}: a skip needs its reason"
        fence_lines = [ln for ln, lang in _fenced_blocks(page)
                       if lang in docblocks.RUNNABLE]
        missing = [ln for ln in fence_lines if ln not in lines]
        assert not missing, f"{page.name}: blocks at lines {missing} are not collected"


def test_setup_finds_the_readme_section():
    blocks = docblocks.python_blocks_of_section("README.md#composing-a-simulation-by-hand")
    assert len(blocks) == 1 and "Simulation(particles=particles" in blocks[0][0]
    with pytest.raises(AssertionError, match="no Python block"):
        docblocks.python_blocks_of_section("README.md#no-such-section")
