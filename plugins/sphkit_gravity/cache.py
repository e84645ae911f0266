"""Relaxed planets on disk: the recipe (the cache key), the result, the cache.

Relaxed planets in code units are stored as ``.npz`` files under
``$SPHKIT_CACHE/planets`` (default ``~/.cache/sphkit/planets``, or a directory
given explicitly), keyed by a SHA-256 of the dimensionless recipe
(:class:`PlanetSpec`) and :data:`CACHE_VERSION`. Any mass and radius are a
rescaling of the code-unit planet (:meth:`RelaxedPlanet.scaled`), so one
entry serves all of them. Planets read from a table are keyed by the
SHA-256 of the file's bytes and the relaxation settings
(:func:`relaxed_from_table`). Entries are written atomically (temporary
file, then rename): a reader never sees half a file, and a damaged or
foreign file is ignored and rebuilt.
"""
from __future__ import annotations

import hashlib
import json
import logging
import os
import zipfile
from pathlib import Path

import attrs
import numpy as np

from sphkit import Particles
from sphkit.errors import ParameterError
from sphkit.validators import check_number, integer, non_negative, positive, to_float

from .planet import place_particles, polytrope_K, relax

__all__ = ["PlanetSpec", "RelaxedPlanet", "build_planet", "planet_cache_dir",
           "relaxed_from_table", "CACHE_STATS", "CACHE_VERSION"]

#: bump when the placement or relaxation changes, so old cache entries are ignored
CACHE_VERSION = 3  # bump whenever the relaxation physics changes (3: softening grad-h terms)
#: counters of :func:`build_planet` / :func:`relaxed_from_table` in this process
CACHE_STATS = {"hits": 0, "misses": 0, "writes": 0}

_log = logging.getLogger("sphkit.planets")


# ----------------------------------------------------------------------
@attrs.frozen
class PlanetSpec:
    """Dimensionless recipe of a relaxed planet (G = M = R = 1); the cache key.

    Parameters
    ----------
    n : int
        Particles, >= 8.
    omega : float
        Spin about +z in units of ``sqrt(GM/R^3)`` (Jupiter: 0.289); the
        planet relaxes in the rotating frame. Rounded to 10 significant
        digits, so that a spin given in SI finds the code-unit entry.
    lattice : {"hcp", "cubic"}
    seed : int
        Random rotation of the lattice.
    eta : float
        ``h = eta (m/rho)^(1/3)``.
    tau : float
        Damping time [t_dyn].
    tol : float
        Force-residual criterion (see :func:`relax`).
    creep_tol : float
        Largest relative change of the half-mass radius over the last t_dyn.
    t_min, t_max : float
        Shortest and longest relaxation [t_dyn].
    """

    n: int = attrs.field(default=600, validator=integer(min=8))
    omega: float = attrs.field(default=0.0, converter=lambda w: float(f"{check_number('PlanetSpec.omega', w):.10g}"))
    lattice: str = "hcp"
    seed: int = attrs.field(default=0, validator=integer(min=0))
    eta: float = attrs.field(default=1.2, converter=to_float(), validator=positive)
    tau: float = attrs.field(default=0.3, converter=to_float(), validator=positive)
    tol: float = attrs.field(default=0.01, converter=to_float(), validator=positive)
    creep_tol: float = attrs.field(default=1e-3, converter=to_float(), validator=positive)
    t_min: float = attrs.field(default=2.0, converter=to_float(), validator=non_negative)
    t_max: float = attrs.field(default=30.0, converter=to_float(), validator=positive)

    def __attrs_post_init__(self):
        if self.lattice not in ("hcp", "cubic"):
            raise ParameterError(f"PlanetSpec.lattice = {self.lattice!r}; expected 'hcp' or "
                                 "'cubic'")
        if not abs(self.omega) < 1.0:
            raise ParameterError(f"PlanetSpec.omega = {self.omega!r} sqrt(GM/R^3); expected "
                                 "|omega| < 1 (break-up is near 0.5-0.7)")

    def key(self) -> str:
        """SHA-256 (first 20 hex digits) of the recipe and :data:`CACHE_VERSION`."""
        blob = json.dumps({"version": CACHE_VERSION, **attrs.asdict(self)}, sort_keys=True)
        return hashlib.sha256(blob.encode()).hexdigest()[:20]


@attrs.define(eq=False)
class RelaxedPlanet:
    """A relaxed planet in code units (G = M = R = 1) and how it was made."""

    spec: PlanetSpec
    x: np.ndarray
    v: np.ndarray
    m: np.ndarray
    u: np.ndarray
    h: np.ndarray
    rho: np.ndarray
    info: dict
    from_cache: bool = False
    path: Path | None = None

    @property
    def residual(self) -> float:
        """Force residual at the end of the relaxation."""
        return float(self.info["residual"])

    def scaled(self, M: float = 1.0, R: float = 1.0, G: float = 1.0) -> Particles:
        """The planet with mass ``M``, radius ``R`` in units where the constant is ``G``.

        Lengths scale with R, masses with M, velocities with sqrt(GM/R), u
        with GM/R, densities with M/R^3 (the n = 1 planet is self-similar).
        """
        vu = np.sqrt(G * M / R)
        return Particles(x=self.x * R, v=self.v * vu, m=self.m * M, u=self.u * vu * vu,
                         h=self.h * R, rho=self.rho * M / R**3)


def planet_cache_dir(override=None) -> Path:
    """``override``, else ``$SPHKIT_CACHE/planets``, else ``~/.cache/sphkit/planets``."""
    if override:
        return Path(override).expanduser()
    root = os.environ.get("SPHKIT_CACHE")
    if root:
        return Path(root).expanduser() / "planets"
    return Path.home() / ".cache" / "sphkit" / "planets"


_ARRAYS = ("x", "v", "m", "u", "h", "rho")


def _load(path: Path, spec: PlanetSpec, settings: dict | None = None):
    try:
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
            arrays = {k: np.array(z[k]) for k in _ARRAYS}
    except FileNotFoundError:
        return None
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as exc:
        # truncated (a run killed while another wrote it) or foreign: rebuild it
        _log.warning(
            "cache entry %s is damaged (%s: %s); relaxing the planet again",
            path, type(exc).__name__, exc)
        return None
    if (meta.get("spec") != attrs.asdict(spec) or meta.get("settings") != settings
            or arrays["m"].shape != (spec.n,)):
        return None
    return RelaxedPlanet(spec=spec, info=meta["info"], from_cache=True, path=path, **arrays)


def _save(path: Path, planet: RelaxedPlanet, settings: dict | None = None) -> None:
    from sphkit.io.atomic import atomic_path, to_builtin

    path.parent.mkdir(parents=True, exist_ok=True)
    meta = json.dumps(to_builtin({"spec": attrs.asdict(planet.spec), "info": planet.info,
                                  "settings": settings}))
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            np.savez(f, meta=np.array(meta), **{k: getattr(planet, k) for k in _ARRAYS})


def build_planet(spec: PlanetSpec | None = None, cache: bool = True, cache_dir=None,
                 gravity: str = "auto", **kwargs) -> RelaxedPlanet:
    """A relaxed planet for ``spec`` (or ``PlanetSpec(**kwargs)``), from the cache if there.

    The entry is ``planet_cache_dir(cache_dir) / f"polytrope-n{n}-{key}.npz"``,
    written atomically after a relaxation. :data:`CACHE_STATS` counts hits,
    misses and writes; ``RelaxedPlanet.from_cache`` says which this was.
    """
    spec = spec if spec is not None else PlanetSpec(**kwargs)
    path = planet_cache_dir(cache_dir) / f"polytrope-n{spec.n}-{spec.key()}.npz"
    if cache:
        hit = _load(path, spec)
        if hit is not None:
            CACHE_STATS["hits"] += 1
            return hit
        CACHE_STATS["misses"] += 1
    _log.info("relaxing a %d-particle planet (omega = %g); it will be cached as %s",
              spec.n, spec.omega, path if cache else "(not cached)")
    x, m = place_particles(spec.n, lattice=spec.lattice, seed=spec.seed)
    r = relax(x, m, K=polytrope_K(), omega=(0.0, 0.0, spec.omega), eta=spec.eta,
              tau=spec.tau, tol=spec.tol, creep_tol=spec.creep_tol, t_min=spec.t_min,
              t_max=spec.t_max, gravity=gravity)
    info = {k: r[k] for k in ("residual", "ekin_ratio", "creep", "t_relax", "steps",
                              "wall_time", "converged", "W")}
    info["history"] = r["history"].tolist()
    info["criterion"] = (f"RMS net acceleration (no damping, rotating frame) / RMS gravity "
                         f"< {spec.tol:g} and |change of the half-mass radius| over 1 t_dyn "
                         f"< {spec.creep_tol:g}, after >= {spec.t_min:g} t_dyn")
    _log.info("relaxed in %.1f s (%.1f t_dyn): force residual %.3g, E_kin/|W| %.2e",
              r["wall_time"], r["t_relax"], r["residual"], r["ekin_ratio"])
    planet = RelaxedPlanet(spec=spec, info=info, from_cache=False,
                           path=path if cache else None,
                           **{k: r[k] for k in _ARRAYS})
    if cache:
        _save(path, planet)
        CACHE_STATS["writes"] += 1
    return planet


def _file_key(path: Path, settings: dict) -> str:
    h = hashlib.sha256()
    h.update(Path(path).read_bytes())
    h.update(json.dumps({"version": CACHE_VERSION, **settings}, sort_keys=True).encode())
    return h.hexdigest()[:20]


def relaxed_from_table(path, G: float = 1.0, omega: float = 0.0, eta: float = 1.2,
                       tau: float = 0.3, tol: float = 0.01, creep_tol: float = 1e-3,
                       t_min: float = 2.0, t_max: float = 30.0, cache: bool = True,
                       cache_dir=None, gravity: str = "auto"):
    """Relax the planet of a particle table (``x y z vx vy vz m rho p``) in its own units.

    ``K`` is fitted as the mass-weighted mean of ``p / rho^2`` (the table is
    taken to be an n = 1 polytrope, P = K rho^2); ``omega`` [1/time of the
    file's units] spins it about +z. Returns ``(particles, info)``: the relaxed
    particles centred on their centre of mass, ``u = K rho``, and the
    relaxation record (``info["from_cache"]`` says whether it was cached).
    """
    from .table import read_columns, read_table

    cols = read_columns(path)
    K = float(np.sum(cols["m"] * cols["p"] / cols["rho"]**2) / np.sum(cols["m"]))
    if not K > 0:
        raise ParameterError(f"{path}: all pressures are zero; cannot fit P = K rho^2 to "
                             "relax the planet (use relax = false to take it as it is)")
    settings = {"G": G, "omega": omega, "eta": eta, "tau": tau, "tol": tol,
                "creep_tol": creep_tol, "t_min": t_min, "t_max": t_max, "K": K}
    key = _file_key(Path(path), settings)
    target = planet_cache_dir(cache_dir) / f"table-{Path(path).stem[:40]}-{key}.npz"
    spec = PlanetSpec(n=int(cols["m"].size), omega=0.0)  # shape check only
    if cache:
        hit = _load(target, spec, settings)
        if hit is not None:
            CACHE_STATS["hits"] += 1
            info = dict(hit.info, from_cache=True, K=K)
            return Particles(x=hit.x, v=hit.v, m=hit.m, u=hit.u, h=hit.h, rho=hit.rho), info
        CACHE_STATS["misses"] += 1
    first = read_table(path, gamma=2.0, eta=eta)
    r = relax(first.x, first.m, K=K, G=G, omega=(0.0, 0.0, omega), eta=eta, tau=tau,
              tol=tol, creep_tol=creep_tol, t_min=t_min, t_max=t_max, gravity=gravity,
              h=first.h)
    info = {k: r[k] for k in ("residual", "ekin_ratio", "creep", "t_relax", "steps",
                              "wall_time", "converged", "W")}
    info.update(history=r["history"].tolist(), K=K, source=str(path))
    planet = RelaxedPlanet(spec=spec, info=info, **{k: r[k] for k in _ARRAYS})
    if cache:
        _save(target, planet, settings)
        CACHE_STATS["writes"] += 1
    return (Particles(x=r["x"], v=r["v"], m=r["m"], u=r["u"], h=r["h"], rho=r["rho"]),
            dict(info, from_cache=False))
