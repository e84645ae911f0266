"""Run the code blocks of README.md and docs/*.md as tests (with Sybil).

Every fenced block of those files becomes a test item, in the order of the
page, all blocks of one page sharing one Python namespace and one working
directory (a fresh temporary folder, the current directory of every block).

What each block does (see ``_blocks``):

* ```python: executed; what it prints is compared with its output block, if
  it has one. A block under a line ``**`NAME`**`` is the file NAME: it is
  written into the working directory (and the folder put on ``sys.path``), so
  that later blocks import it.
* ```sh / ```console: run by bash in the working directory (``set -e``: every
  command must exit 0), with this environment's ``bin`` first on PATH, so
  ``sphkit`` is this checkout's. In a ```console block, lines starting with
  ``$ `` are the commands and the lines after each one are its output.
* ```text / ```xml / ```json / ```toml: listings. A listing is compared with
  the output of the block just before it when nothing but blank lines lies
  between them, or when it follows an ``<!-- output -->`` comment. A listing
  under ``<!-- output-of: COMMAND -->`` is compared with what COMMAND (bash,
  in the page's working directory) prints; one under
  ``<!-- excerpt-of: PATH -->`` must appear, line for line, in the
  repository's file PATH.

HTML comments just before a block steer it (they do not render):

* ``<!-- skip: REASON -->``: the block is not run; the test is reported as
  skipped with REASON;
* ``<!-- slow: REASON -->``: the block runs under the ``slow`` marker
  (``pytest -m slow``) only;
* ``<!-- clone: REASON -->``: a ```sh block that runs in a fresh copy of the
  repository's tracked files (as a new user's clone; the README's first
  command), under the ``slow`` marker;
* ``<!-- setup: FILE#SECTION -->``: runs the Python blocks of FILE's section
  (``#`` and the heading's anchor) in this page's namespace first.

How output is compared (``_compare``): line by line, after trailing blanks;
a run of spaces matches any run of spaces; a line ``...`` matches any lines
and ``...`` inside a line any text; every number is compared to a relative
tolerance of 1e-6 (absolute 1e-12, round-off of quantities that vanish);
numbers followed by the unit ``s`` or ``ms`` are wall-clock times (the
machine's) and match any number. A JSON listing compared with JSON is
compared as data (the same rules for numbers; the string ``"..."`` matches
any value).
"""
from __future__ import annotations

import contextlib
import difflib
import io
import json
import math
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

try:
    from sybil import Region, Sybil
    from sybil.parsers.markdown.lexers import FencedCodeBlockLexer
except ImportError:  # pragma: no cover - sybil is in the `test` extra
    Sybil = None

ROOT = Path(__file__).resolve().parent
RUNNABLE = {"python", "sh", "console"}
LISTING = {"text", "xml", "json", "toml"}
#: per block, at most this long (a slow block's runs included)
TIMEOUT_S = 1800
NUMBER = r"[-+]?(?:\d+\.\d*|\.\d+|\d+)(?:[eE][-+]?\d+)?"
_NUM = re.compile(NUMBER)
_WALL = re.compile(r"(" + NUMBER + r")(?= ?m?s\b)")
_DIRECTIVE = re.compile(r"<!--\s*([a-z-]+)\s*(?::\s*(.*?))?\s*-->", re.S)
_LABEL = re.compile(r"\*\*`([^`]+)`\*\*\s*$")


# ---------------------------------------------------------------- comparison

def _line_regex(line: str):
    """A regex for one expected line, and which of its numbers are wall times."""
    if line.strip() == "...":
        return None, []
    walls = {m.start(1) for m in _WALL.finditer(line)}
    out, kinds, pos = [], [], 0
    for m in re.finditer(NUMBER + r"|\.\.\.| +", line):
        out.append(re.escape(line[pos:m.start()]))
        tok = m.group(0)
        if tok == "...":
            out.append(".*?")
        elif tok.startswith(" ") and tok.strip() == "":
            out.append(" *" if m.start() == 0 else " +")
        else:
            out.append("(" + NUMBER + ")")
            kinds.append("wall" if m.start() in walls else float(tok))
        pos = m.end()
    out.append(re.escape(line[pos:]))
    return "".join(out), kinds


def _close(a: float, b: float) -> bool:
    return math.isclose(a, b, rel_tol=1e-6, abs_tol=1e-12)


def compare_text(expected: str, got: str) -> str | None:
    """None when `got` matches `expected` (the rules above), else what differs."""
    exp = [ln.rstrip() for ln in expected.strip("\n").splitlines()]
    out = [ln.rstrip() for ln in got.strip("\n").splitlines()]
    parts, kinds = [], []
    for ln in exp:
        rx, k = _line_regex(ln)
        parts.append(r"(?:[^\n]*\n)*?" if rx is None else rx + r"\n")
        kinds += k
    m = re.fullmatch("".join(parts), "\n".join(out) + "\n")
    if m is None:
        # wall times shown as <wall> on both sides, so that the diff shows what counts
        def mask(lines):
            return [_WALL.sub("<wall>", ln) for ln in lines]
        diff = "\n".join(difflib.unified_diff(mask(exp), mask(out), "documented", "printed",
                                               lineterm=""))
        return "the output's text differs from the documented one:\n" + diff
    bad = []
    for i, (k, g) in enumerate(zip(kinds, m.groups())):
        if k != "wall" and not _close(k, float(g)):
            bad.append(f"  number {i + 1}: documented {k!r}, printed {g}")
    if bad:
        return ("numbers differ (relative tolerance 1e-6):\n" + "\n".join(bad)
                + "\nprinted:\n" + "\n".join(out))
    return None


def compare_json(expected, got, where="$") -> str | None:
    if expected == "...":
        return None
    if isinstance(expected, bool) or expected is None or isinstance(expected, str):
        return None if expected == got else f"{where}: documented {expected!r}, written {got!r}"
    if isinstance(expected, (int, float)):
        if isinstance(got, (int, float)) and not isinstance(got, bool) and _close(expected, got):
            return None
        return f"{where}: documented {expected!r}, written {got!r}"
    if isinstance(expected, dict):
        if not isinstance(got, dict) or set(expected) != set(got):
            keys = sorted(set(got)) if isinstance(got, dict) else got
            return f"{where}: documented keys {sorted(expected)}, written {keys}"
        for k in expected:
            msg = compare_json(expected[k], got[k], f"{where}.{k}")
            if msg:
                return msg
        return None
    if isinstance(expected, list):
        if not isinstance(got, list) or len(got) != len(expected):
            return f"{where}: documented {expected!r}, written {got!r}"
        for i, (e, g) in enumerate(zip(expected, got)):
            msg = compare_json(e, g, f"{where}[{i}]")
            if msg:
                return msg
        return None
    return f"{where}: cannot compare {expected!r}"


def compare(language: str, expected: str, got: str) -> str | None:
    if language == "json":
        try:
            e = json.loads(expected)
        except ValueError:
            return compare_text(expected, got)
        try:
            g = json.loads(got)
        except ValueError as exc:
            return f"the documented listing is JSON, the output is not ({exc}):\n{got}"
        return compare_json(e, g)
    return compare_text(expected, got)


# ---------------------------------------------------------------- running

class Page:
    """A page's working directory (made at its first block, removed at the end),
    with the page's files (its labelled blocks) written into it at once, so that
    a block finds them whichever blocks the run selects."""

    def __init__(self):
        self.dir: Path | None = None
        self.files: dict[str, str] = {}
        self.registries: list[tuple[dict, dict]] = []

    def workdir(self) -> Path:
        if self.dir is None:
            # what a page registers (a kernel, an integrator) leaves with the page
            from sphkit.integrators import INTEGRATORS
            from sphkit.kernels import KERNELS
            self.registries = [(reg, dict(reg)) for reg in (KERNELS, INTEGRATORS)]
            self.dir = Path(tempfile.mkdtemp(prefix="sphkit-docs-"))
            for name, text in self.files.items():
                target = self.dir / name
                target.parent.mkdir(parents=True, exist_ok=True)
                target.write_text(text)
        return self.dir


def _env(page: Page):
    env = dict(os.environ)
    env["PATH"] = str(Path(sys.executable).parent) + os.pathsep + env.get("PATH", "")
    env["PYTHONPATH"] = str(page.workdir()) + os.pathsep + env.get("PYTHONPATH", "")
    env.setdefault("MPLBACKEND", "Agg")
    return env


def run_sh(page: Page, script: str, what: str, cwd=None) -> str:
    trap = 'trap \'echo "docs: command failed (exit $?): $BASH_COMMAND" >&2\' ERR\n'
    proc = subprocess.run(["bash", "-c", "set -eo pipefail\n" + trap + script],
                          cwd=cwd or page.workdir(), env=_env(page), capture_output=True,
                          text=True, timeout=TIMEOUT_S)
    if proc.returncode != 0:
        raise AssertionError(f"{what}: exit code {proc.returncode}\n--- script\n{script}"
                             f"\n--- stdout\n{proc.stdout[-4000:]}\n--- stderr\n"
                             f"{proc.stderr[-4000:]}")
    return proc.stdout


@contextlib.contextmanager
def _in_dir(page: Page):
    old = os.getcwd()
    d = str(page.workdir())
    os.chdir(d)
    sys.path.insert(0, d)
    try:
        yield
    finally:
        os.chdir(old)
        with contextlib.suppress(ValueError):
            sys.path.remove(d)


def run_python(page: Page, namespace: dict, source: str, filename: str) -> str:
    buf = io.StringIO()
    with _in_dir(page), contextlib.redirect_stdout(buf):
        namespace.setdefault("__name__", "__main__")
        exec(compile(source, filename, "exec"), namespace)
    return buf.getvalue()


def python_blocks_of_section(spec: str) -> list[tuple[str, int]]:
    """The Python blocks of FILE#anchor, with their line numbers."""
    name, _, anchor = spec.partition("#")
    text = (ROOT / name).read_text()
    blocks, inside, line0 = [], False, 0
    for m in re.finditer(r"^(#+) ([^\n]*)$|^```python\n(.*?)^```", text, re.M | re.S):
        if m.group(1):
            slug = re.sub(r"[^\w\- ]", "", m.group(2).lower()).replace(" ", "-")
            inside = slug == anchor
        elif inside:
            blocks.append((m.group(3), text.count("\n", 0, m.start()) + 1))
    if not blocks:
        raise AssertionError(f"setup: no Python block under {spec!r}")
    return blocks


# ---------------------------------------------------------------- parsing

def _raw_source(text: str, region) -> str:
    """The block's lines as written (less the fence's own indentation)."""
    fence_line_end = text.index("\n", region.start) + 1
    indent = region.start - (text.rfind("\n", 0, region.start) + 1)
    body = text[fence_line_end:text.rfind("\n", 0, region.end) + 1]
    return "".join(ln[indent:] if ln[:indent].strip() == "" else ln
                   for ln in body.splitlines(keepends=True))


class Block:
    """One fenced block and what the page says about it."""

    def __init__(self, region, document):
        self.region = region
        self.language = region.lexemes["language"].strip().split()[0]
        self.source = _raw_source(document.text, region)
        self.line = document.text.count("\n", 0, region.start) + 1
        self.path = document.path
        self.name = f"{Path(document.path).name}:{self.line} ({self.language})"
        self.directives: dict[str, str] = {}
        self.label: str | None = None
        self.output: Block | None = None     # the listing that shows this block's output
        self.gap = ""                        # text between the previous block and this one

    def read_gap(self, gap: str):
        self.gap = gap
        tail = gap
        while True:
            stripped = tail.rstrip()
            m = None
            for m in _DIRECTIVE.finditer(stripped):
                pass
            if m is not None and m.end() == len(stripped):
                self.directives[m.group(1)] = (m.group(2) or "").strip()
                tail = stripped[:m.start()]
                continue
            lab = _LABEL.search(stripped)
            if lab and self.label is None:
                self.label = lab.group(1)
            break

    @property
    def prose_before(self) -> bool:
        return bool(self.gap.strip())


class Evaluator:
    def __init__(self, block: Block, page: Page, run):
        self.block, self.page, self.run = block, page, run
        self.slow = "slow" in block.directives or "clone" in block.directives

    def __call__(self, example):
        b = self.block
        if "skip" in b.directives:
            pytest.skip(f"{b.name}: {b.directives['skip'] or 'marked skip'}")
        self.run(example.namespace)


def _check_output(block: Block, got: str):
    out = block.output
    if out is None:
        return
    msg = compare(out.language, out.source, got)
    if msg:
        raise AssertionError(f"{block.path}, block at line {block.line} ({block.language}): "
                             f"its output differs from the listing at line {out.line}\n{msg}")


def _check_file(block: Block, page: Page):
    """A labelled block is a file: it must parse, and it is on disk as shown."""
    if block.language == "python":
        compile(block.source, f"{block.path}:{block.line} ({block.label})", "exec")
    elif block.language == "toml" and sys.version_info >= (3, 11):
        import tomllib
        tomllib.loads(block.source)
    assert (page.workdir() / block.label).read_text() == block.source


def _python_runner(block: Block, page: Page):
    def run(namespace):
        if block.label:           # a file of the page (written with the working directory)
            _check_file(block, page)
            return
        got = run_python(page, namespace, block.source, f"{block.path}:{block.line}")
        _check_output(block, got)
    return run


def _clone(page: Page) -> Path:
    """A copy of the repository's tracked files in the page's working directory."""
    target = page.workdir() / "clone"
    files = subprocess.run(["git", "-C", str(ROOT), "ls-files"], capture_output=True,
                           text=True, check=True).stdout.splitlines()
    for name in files:
        src = ROOT / name
        if src.is_file():
            (target / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, target / name)
    return target


def _sh_runner(block: Block, page: Page):
    def run(namespace):
        if "clone" in block.directives:
            _check_output(block, run_sh(page, block.source, block.name, cwd=_clone(page)))
            return
        if block.language != "console":
            _check_output(block, run_sh(page, block.source, block.name))
            return
        cmds, current = [], None
        for ln in block.source.splitlines():
            if ln.startswith("$ "):
                current = [ln[2:], []]
                cmds.append(current)
            elif current is not None:
                current[1].append(ln)
        for cmd, expected in cmds:
            got = run_sh(page, cmd, f"{block.name}: $ {cmd}")
            msg = compare_text("\n".join(expected), got)
            if msg:
                raise AssertionError(f"{block.path}, line {block.line}: `$ {cmd}`\n{msg}")
    return run


def _listing_runner(block: Block, page: Page):
    def run(namespace):
        if "output-of" in block.directives:
            got = run_sh(page, block.directives["output-of"], block.name)
            msg = compare(block.language, block.source, got)
            if msg:
                raise AssertionError(f"{block.path}, listing at line {block.line}: not what "
                                     f"`{block.directives['output-of']}` prints\n{msg}")
        else:
            path = block.directives["excerpt-of"]
            lines = [ln.strip() for ln in (ROOT / path).read_text().splitlines()]
            want = [ln.strip() for ln in block.source.strip("\n").splitlines()]
            n = len(want)
            if not any(lines[i:i + n] == want for i in range(len(lines) - n + 1)):
                raise AssertionError(f"{block.path}, listing at line {block.line}: these lines "
                                     f"are not in {path} as shown:\n" + "\n".join(want))
    return run


def _setup_runner(spec: str, page: Page, path: str):
    def run(namespace):
        buf = io.StringIO()
        for source, line in python_blocks_of_section(spec):
            with _in_dir(page), contextlib.redirect_stdout(buf):
                namespace.setdefault("__name__", "__main__")
                exec(compile(source, f"{spec.split('#')[0]}:{line}", "exec"), namespace)
    return run


def parse_page(document):
    """Sybil parser: one region per runnable block, compared listing or setup."""
    page = Page()
    document.namespace["__docs_page__"] = page
    lexed = list(FencedCodeBlockLexer(language=r"[\w-]*")(document))
    blocks, prev_end = [], 0
    for region in lexed:
        b = Block(region, document)
        b.read_gap(document.text[prev_end:region.start])
        prev_end = region.end
        blocks.append(b)
    for prev, b in zip([None] + blocks, blocks):
        if (b.language in LISTING and prev is not None and prev.language in RUNNABLE
                and prev.output is None and prev.label is None
                and "output-of" not in b.directives and "excerpt-of" not in b.directives
                and (not b.prose_before or "output" in b.directives)):
            prev.output = b
            b.paired = True
    for m in re.finditer(r"^<!--\s*setup:\s*(\S+)\s*-->[ \t]*$", document.text, re.M):
        yield Region(m.start(), m.end(), m.group(1),
                     Evaluator(_FakeBlock(m, document), page,
                               _setup_runner(m.group(1), page, document.path)))
    for b in blocks:
        if b.label and b.language in ("python", "toml"):
            page.files[b.label] = b.source
    for b in blocks:
        if b.language == "python":
            run = _python_runner(b, page)
        elif b.language in ("sh", "console"):
            run = _sh_runner(b, page)
        elif b.language == "toml" and b.label:
            run = _python_runner(b, page)     # written as a file, like a labelled Python block
        elif b.language in LISTING and ({"output-of", "excerpt-of"} & set(b.directives)):
            run = _listing_runner(b, page)
        elif "skip" in b.directives:
            run = None
        else:
            continue                           # a listing: compared with its block, or prose
        yield Region(b.region.start, b.region.end, b, Evaluator(b, page, run))


class _FakeBlock:
    def __init__(self, m, document):
        self.directives = {}
        self.line = document.text.count("\n", 0, m.start()) + 1
        self.name = f"{Path(document.path).name}:{self.line} (setup)"


def _teardown(namespace):
    page = namespace.get("__docs_page__")
    if page is not None and page.dir is not None:
        for registry, before in page.registries:
            registry.clear()
            registry.update(before)
        for name, mod in list(sys.modules.items()):
            f = getattr(mod, "__file__", None) or ""
            if f.startswith(str(page.dir)):
                del sys.modules[name]
        shutil.rmtree(page.dir, ignore_errors=True)


if Sybil is not None:
    pytest_collect_file = Sybil(
        parsers=[parse_page],
        patterns=["README.md", "docs/*.md"],
        teardown=_teardown,
    ).pytest()


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    """Blocks marked ``<!-- slow: ... -->`` carry pytest's ``slow`` marker."""
    for item in items:
        ev = getattr(getattr(getattr(item, "example", None), "region", None), "evaluator", None)
        if isinstance(ev, Evaluator) and ev.slow:
            item.add_marker(pytest.mark.slow)
