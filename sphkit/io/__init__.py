"""Output: atomic file writes, VTU particle snapshots and PVD time series.

- :func:`atomic_path`, :func:`atomic_write_bytes`, :func:`atomic_write_text`,
  :func:`write_json`: write a file so readers never see it half-written.
- :func:`particle_fields`, :func:`write_vtu`: one snapshot as a .vtu file
  (one vertex cell per particle, field data ``TIME``).
- :class:`PVDCollection`, :class:`SnapshotWriter`: numbered snapshots listed
  in a .pvd that ParaView opens as a time series.
"""
from .atomic import (atomic_path, atomic_write_bytes, atomic_write_text, to_builtin,
                     write_json)
from .vtu import PVDCollection, SnapshotWriter, particle_fields, write_vtu

__all__ = [
    "atomic_path",
    "atomic_write_bytes",
    "atomic_write_text",
    "to_builtin",
    "write_json",
    "particle_fields",
    "write_vtu",
    "PVDCollection",
    "SnapshotWriter",
]
