"""How much memory a set-up will need, checked against the machine before it is built.

A scene calls :func:`check_memory` in its ``check`` (before any array is
made) with its particle count and the neighbours each will have; the run is
refused with a :class:`~sphkit.errors.ParameterError` giving the estimate,
the limit and what to lower, instead of growing until the operating system
kills it.

The estimate, measured with the peak resident size of Sedov blasts (2D,
n = 128 and 256 per side; 3D, n = 32):

* the numpy path stores the pair arrays (i, j, dx, r, W, dW and the force
  loop's temporaries): about :data:`BYTES_PER_PARTICLE` (400) plus
  :data:`BYTES_PER_NEIGHBOUR` (160) per neighbour of each particle -- measured
  3.2 KB per particle in 2D (18 neighbours; the estimate gives 3.3 KB) and 7.2
  KB in 3D (58 neighbours; the estimate gives 9.7 KB);
* the compiled engine keeps neighbour lists of indices only: about
  :data:`COMPILED_BYTES_PER_PARTICLE` (1.7 KB) per particle (measured 1.2 KB
  in 2D, the particles' own arrays included).

The limit is the memory available now (``MemAvailable`` in
``/proc/meminfo``, else ``os.sysconf``), or what is left under the process's
address-space limit (``ulimit -v``) if that is lower, times :data:`USABLE` (0.8).
"""
from __future__ import annotations

import os

from .errors import ParameterError

__all__ = ["BYTES_PER_PARTICLE", "BYTES_PER_NEIGHBOUR", "COMPILED_BYTES_PER_PARTICLE",
           "USABLE", "available_memory", "estimate_memory", "check_memory"]

BYTES_PER_PARTICLE = 400
BYTES_PER_NEIGHBOUR = 160
COMPILED_BYTES_PER_PARTICLE = 1700
#: the share of the available memory a set-up may take
USABLE = 0.8


def available_memory() -> tuple[float, str]:
    """``(bytes, where from)``: the memory this process may still take."""
    avail, source = None, ""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    avail, source = float(line.split()[1]) * 1024.0, "MemAvailable"
                    break
    except OSError:
        pass
    if avail is None:
        try:
            avail = float(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
            source = "free physical memory"
        except (ValueError, OSError, AttributeError):
            avail, source = float("inf"), "unknown"
    try:
        import resource

        soft = resource.getrlimit(resource.RLIMIT_AS)[0]
        if soft not in (resource.RLIM_INFINITY, -1):
            left = float(soft) - _address_space_used()
            if left < avail:
                avail, source = max(left, 0.0), "left under the address-space limit (ulimit -v)"
    except (ImportError, OSError, ValueError):
        pass
    return avail, source


def _address_space_used() -> float:
    """This process's virtual size (``VmSize``), bytes; 0 if unknown."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmSize:"):
                    return float(line.split()[1]) * 1024.0
    except OSError:
        pass
    return 0.0


def _path(n: int, dim: int, engine: str) -> str:
    if engine in ("numpy", "compiled"):
        return engine
    from importlib.util import find_spec

    from .engine import COMPILED_ABOVE

    return "compiled" if n >= COMPILED_ABOVE[dim] and find_spec("numba") else "numpy"


def estimate_memory(n: int, neighbours: float, dim: int, engine: str = "auto",
                    extra_per_particle: float = 0.0) -> tuple[float, str]:
    """``(bytes, path)``: the memory of ``n`` particles with ``neighbours`` each on
    the path ``engine`` would take (``auto``: as :class:`~sphkit.Simulation` picks),
    plus ``extra_per_particle`` bytes of the scene's own set-up (a lattice)."""
    path = _path(int(n), int(dim), engine)
    per = (COMPILED_BYTES_PER_PARTICLE if path == "compiled"
           else BYTES_PER_PARTICLE + BYTES_PER_NEIGHBOUR * float(neighbours))
    return float(n) * (per + float(extra_per_particle)), path


def check_memory(n: int, neighbours: float, dim: int, lower: str, engine: str = "auto",
                 extra_per_particle: float = 0.0, steps: float | None = None,
                 limit: float | None = None) -> float:
    """Refuse a set-up whose estimate (:func:`estimate_memory`) exceeds the limit.

    ``lower`` says what to change (e.g. ``"n (particles per side)"``);
    ``steps``, when the scene can estimate them, are named in the message.
    Returns the estimate in bytes.
    """
    need, path = estimate_memory(n, neighbours, dim, engine, extra_per_particle)
    if limit is None:
        avail, source = available_memory()
        limit = USABLE * avail
        where = f"{USABLE:.0%} of {avail / 2**30:.1f} GiB ({source})"
    else:
        where = "the limit given"
    if need > limit:
        per = need / max(float(n), 1.0)
        fit = int(limit / per)
        run = f"; it would also take about {steps:.3g} steps" if steps else ""
        raise ParameterError(
            f"this set-up needs about {need / 2**30:.1f} GiB ({int(n)} particles x "
            f"~{per / 1e3:.2g} KB on the {path} path, ~{neighbours:.0f} neighbours each"
            f"{run}); expected at most {limit / 2**30:.1f} GiB ({where}): lower {lower} "
            f"(at most ~{fit} particles fit)")
    return need
