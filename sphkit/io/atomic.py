"""Atomic file writes: a reader never sees a half-written file.

Every writer here puts the data into a temporary file in the target's own
directory, flushes it to disk and then ``os.replace``-s it onto the target,
which is atomic on POSIX and on Windows. If anything fails on the way the
temporary file is removed, the old target is left untouched and the
exception propagates.
"""
from __future__ import annotations

import contextlib
import json
import math
import os
import secrets
from pathlib import Path
from typing import Any, Iterator

import numpy as np

__all__ = ["atomic_path", "atomic_write_bytes", "atomic_write_text", "write_json",
           "to_builtin"]


def _temp_name(target: Path) -> Path:
    """``dir/.{stem}.tmp-{pid}-{random}{suffix}`` next to ``target``."""
    suffix = target.suffix
    stem = target.name[: len(target.name) - len(suffix)] if suffix else target.name
    token = secrets.token_hex(4)
    return target.with_name(f".{stem}.tmp-{os.getpid()}-{token}{suffix}")


def _fsync_file(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _fsync_dir(directory: Path) -> None:
    """Best effort: make the rename itself durable (not possible everywhere)."""
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path that replaces ``path`` when the block succeeds.

    The temporary file lives in the same directory as ``path`` (so the final
    rename never crosses file systems) and keeps its suffix at the end, so
    libraries that infer the format from the name (meshio) still work, e.g.
    ``.snap.tmp-4242-9f3a1c2e.vtu`` for ``snap.vtu``.

    Parameters
    ----------
    path : str or path-like
        The final file. Its directory must exist.

    Yields
    ------
    pathlib.Path
        Where the block must write the complete file.

    Raises
    ------
    OSError
        From the file system (missing directory, permissions, disk full, or
        the block never created the temporary file).

    Notes
    -----
    On success the temporary file is fsync-ed and renamed onto ``path``. On
    any exception it is removed and the exception is re-raised; the previous
    content of ``path`` (if any) is left intact.
    """
    target = Path(path)
    tmp = _temp_name(target)
    try:
        yield tmp
        _fsync_file(tmp)
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
    _fsync_dir(target.parent)


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically; return ``path`` as a Path."""
    target = Path(path)
    with atomic_path(target) as tmp:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
    return target


def atomic_write_text(path: str | os.PathLike, text: str,
                      encoding: str = "utf-8") -> Path:
    """Write ``text`` to ``path`` atomically; return ``path`` as a Path."""
    return atomic_write_bytes(path, text.encode(encoding))


def to_builtin(obj: Any) -> Any:
    """Recursively turn numpy scalars/arrays (and paths) into plain Python.

    Dicts, lists and tuples are walked; numpy arrays become nested lists,
    numpy scalars their Python equivalents, ``pathlib.Path`` a string. Dict
    keys that are numpy scalars become Python scalars. Non-finite floats
    (NaN, inf) become ``None`` so that the output is strict JSON.
    """
    if isinstance(obj, dict):
        return {to_builtin(k): to_builtin(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_builtin(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_builtin(obj.tolist())
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None  # strict JSON has no NaN or Infinity: null means "not defined"
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    return obj


def write_json(path: str | os.PathLike, obj: Any) -> Path:
    """Write ``obj`` as JSON (indent 2, sorted keys) to ``path`` atomically.

    numpy scalars and arrays are converted to Python numbers and lists (see
    :func:`to_builtin`). Raises ``TypeError`` for anything else JSON cannot
    encode, before the target is touched.
    """
    text = json.dumps(to_builtin(obj), indent=2, sort_keys=True) + "\n"
    return atomic_write_text(path, text)
