"""A run's output directory: locked while a run uses it, never mixing two runs.

:class:`OutputDir` is what ``sphkit run`` (:func:`sphkit.runner.run_scenario`)
writes into:

* **a lock** -- ``.sphkit.lock`` created exclusively (``O_CREAT | O_EXCL``)
  with the owner's host, pid and start time. A second run into the same
  directory stops with :class:`~sphkit.errors.OutputError` naming the run
  that holds it. A lock left by a process that no longer exists (a run
  killed with SIGKILL) is taken over, with a notice.
* **no stale outputs** -- a new run first removes what the previous run
  there wrote (listed in ``.sphkit-files.json``; for directories written
  before the list existed, the snapshot VTUs, the PVD and the JSON files
  sphkit writes), so a PVD never points at missing files and no figure or
  report of an earlier run sits beside new data. Files sphkit did not write
  are never touched.
* **no orphaned temporary files** -- ``.NAME.tmp-PID-*`` files of
  :mod:`sphkit.io.atomic` whose process is gone are removed.
* **clear errors** -- a path that is a file, a directory that cannot be
  created or written, or a full disk raise :class:`OutputError` with the
  path and the reason, never a raw traceback.
"""
from __future__ import annotations

import contextlib
import errno
import json
import logging
import os
import re
import socket
import time
from pathlib import Path

from ..errors import OutputError

__all__ = ["OutputDir", "LOCK_NAME", "MANIFEST_NAME"]

LOCK_NAME = ".sphkit.lock"
MANIFEST_NAME = ".sphkit-files.json"
#: what a directory written before the manifest existed may hold from sphkit
_LEGACY = ("snapshot_[0-9][0-9][0-9][0-9].vtu", "snapshot.pvd", "report.json", "run.json",
           "analysis.json")
_TMP = re.compile(r"^\..+\.tmp-(\d+)-[0-9a-f]+")
_log = logging.getLogger("sphkit")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, someone else's
        return True
    return True


def _reason(exc: OSError) -> str:
    return {errno.ENOSPC: "the disk is full", errno.EROFS: "the file system is read-only",
            errno.EACCES: "permission denied", errno.EPERM: "permission denied",
            errno.ENOTDIR: "a part of the path is a file, not a directory"}.get(
        exc.errno, exc.strerror or str(exc))


class OutputDir:
    """Lock ``path`` for one run, clear the previous run's files, record this run's.

    With ``resume=True`` the previous run's files are kept: that run goes on.

    Use as a context manager; :meth:`record` adds a written file to the
    manifest (written at once, atomically), :meth:`io_error` turns an
    ``OSError`` into an :class:`OutputError` naming the path.
    """

    def __init__(self, path, resume: bool = False):
        self.path = Path(path)
        self.lock = self.path / LOCK_NAME
        self.files: list[str] = []
        self.resume = bool(resume)
        self._held = False

    # ------------------------------------------------------------------
    def __enter__(self):
        try:
            self.path.mkdir(parents=True, exist_ok=True)
        except FileExistsError:
            raise OutputError(f"output directory {self.path}: exists and is not a directory; "
                              "choose another --out") from None
        except OSError as exc:
            raise OutputError(f"output directory {self.path}: cannot be created "
                              f"({_reason(exc)}); choose another --out") from None
        if not self.path.is_dir():
            raise OutputError(f"output directory {self.path}: exists and is not a directory; "
                              "choose another --out")
        if self.resume and not self.path.joinpath(MANIFEST_NAME).exists():
            raise OutputError(f"{self.path}: no run to resume here (no {MANIFEST_NAME})")
        self._acquire()
        try:
            if self.resume:   # the run goes on: keep its files and their list
                self.files = json.loads((self.path / MANIFEST_NAME).read_text())["files"]
            else:
                self._clear_previous()
            self._clear_orphans()
            self._write_manifest()
        except OSError as exc:
            self._release()
            raise self.io_error(exc, self.path) from None
        return self

    def __exit__(self, *exc):
        self._release()
        return False

    # ------------------------------------------------------------------
    def _acquire(self):
        info = {"host": socket.gethostname(), "pid": os.getpid(),
                "started": time.strftime("%Y-%m-%d %H:%M:%S")}
        for _ in range(2):
            try:
                fd = os.open(self.lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                owner = self._owner()
                if owner is not None and self._stale(owner):
                    _log.warning("taking over %s: its run (pid %s) no longer exists",
                                 self.lock, owner.get("pid"))
                    with contextlib.suppress(FileNotFoundError):
                        self.lock.unlink()
                    continue
                who = (f"pid {owner.get('pid')} on {owner.get('host')}, started "
                       f"{owner.get('started')}" if owner else "another run")
                raise OutputError(
                    f"output directory {self.path} is in use by {who}; wait for it to finish "
                    f"or choose another --out (if no run is using it, delete {self.lock})"
                ) from None
            except OSError as exc:
                raise OutputError(f"output directory {self.path}: cannot be written "
                                  f"({_reason(exc)}); choose another --out") from None
            with os.fdopen(fd, "w") as f:
                json.dump(info, f)
            self._held = True
            return

    def _owner(self) -> dict | None:
        try:
            return json.loads(self.lock.read_text())
        except (OSError, ValueError):
            return None

    @staticmethod
    def _stale(owner: dict) -> bool:
        if owner.get("host") != socket.gethostname():
            return False  # cannot tell from here: assume it runs
        try:
            return not _alive(int(owner.get("pid")))
        except (TypeError, ValueError):
            return False

    def _release(self):
        if self._held:
            with contextlib.suppress(OSError):
                self.lock.unlink()
            self._held = False

    def _clear_previous(self):
        manifest = self.path / MANIFEST_NAME
        names: list[str] = []
        if manifest.exists():
            try:
                names = [str(n) for n in json.loads(manifest.read_text()).get("files", [])]
            except (OSError, ValueError, AttributeError):
                names = []
        for pattern in _LEGACY:
            names += [p.name for p in self.path.glob(pattern)]
        for name in set(names):
            if "/" in name or name.startswith("."):
                continue  # only plain files sphkit wrote in this directory
            with contextlib.suppress(FileNotFoundError):
                (self.path / name).unlink()

    def _clear_orphans(self):
        for p in self.path.iterdir():
            m = _TMP.match(p.name)
            if m and not _alive(int(m.group(1))):
                with contextlib.suppress(OSError):
                    p.unlink()

    def _write_manifest(self):
        from .atomic import write_json
        write_json(self.path / MANIFEST_NAME, {"files": sorted(set(self.files))})

    # ------------------------------------------------------------------
    def record(self, *paths) -> None:
        """Add files this run wrote (they are cleared by the next run here)."""
        for p in paths:
            self.files.append(Path(p).name)
        try:
            self._write_manifest()
        except OSError as exc:
            raise self.io_error(exc, self.path / MANIFEST_NAME) from None

    def io_error(self, exc: OSError, path=None) -> OutputError:
        where = path if path is not None else getattr(exc, "filename", None) or self.path
        return OutputError(f"cannot write {where}: {_reason(exc)}")
