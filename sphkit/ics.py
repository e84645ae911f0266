r"""Initial-condition helpers: lattices in a box or a sphere, jitter, radial stretches.

The pieces the scenes and benchmarks set their particles up from, written
once. Each returns plain arrays (positions ``(N, dim)``); the masses, h and
energies stay with the scene, which knows its physics.

- :func:`lattice_axis` and :func:`box_axis`: the 1D cell centres a lattice is
  made of, from a spacing or from a number of cells in ``[lo, hi]``;
- :func:`cubic_lattice`: their Cartesian product, ``(N, dim)``, C order
  (the last axis varies fastest);
- :func:`lattice_points`: the ``n`` points of a unit-spacing HCP or simple
  cubic lattice nearest the origin, sorted by radius;
- :func:`lattice_sphere`: a cubic lattice of about ``n`` points cut to a sphere;
- :func:`inside_sphere`: the points of a set strictly inside a sphere;
- :func:`jitter`: Gaussian displacements from a fixed seed;
- :func:`stretched_sphere`: a radial stretch that gives a uniform-density
  sphere the enclosed-mass profile ``M(<r)`` of another (Evrard's sphere).

The arithmetic is kept as each scene had it, so that their particles are
the same to the last bit as before these helpers existed: the spacing form
``(i + 1/2) a + lo`` and the box form ``lo + (hi - lo) (i + 1/2)/n`` round
differently and both are kept.

Every argument is checked: a count that is not an integer >= 1, a bound
that is not a finite number, an axis that is empty or not 1-D, a seed that
is not fixed, raise :class:`~sphkit.errors.ParameterError` naming the
function, the argument and the value.
"""
from __future__ import annotations

from typing import Callable, Sequence

import numpy as np

from .errors import ParameterError
from .validators import check_choice, check_integer, check_number, is_number, show

__all__ = ["lattice_axis", "box_axis", "cubic_lattice", "lattice_points", "lattice_sphere",
           "inside_sphere", "jitter", "stretched_sphere", "LATTICES"]

#: lattices :func:`lattice_points` builds, with the volume per point at unit spacing
LATTICES = {"hcp": 1.0 / np.sqrt(2.0), "cubic": 1.0}


def lattice_axis(n: int, spacing: float, start: int = 0, lo: float = 0.0) -> np.ndarray:
    """Cell centres ``(i + 1/2) spacing + lo`` for ``i = start .. start + n - 1``.

    ``lattice_axis(n, 1/n, lo=-0.5)``: ``n`` cells of the box ``[-1/2, 1/2]``;
    ``lattice_axis(2k, a, start=-k)``: spacing ``a``, symmetric about 0, no
    point at 0.
    """
    n = check_integer("lattice_axis: n", n, min=1)
    spacing = check_number("lattice_axis: spacing", spacing, gt=0)
    start = check_integer("lattice_axis: start", start)
    lo = check_number("lattice_axis: lo", lo)
    return (np.arange(start, start + n) + 0.5) * spacing + lo


def box_axis(n: int, lo: float = 0.0, hi: float = 1.0) -> np.ndarray:
    """Centres of ``n`` equal cells of ``[lo, hi]``: ``lo + (hi - lo) (i + 1/2)/n``."""
    n = check_integer("box_axis: n", n, min=1)
    lo = check_number("box_axis: lo", lo)
    hi = check_number("box_axis: hi", hi, gt=lo)
    return lo + (hi - lo) * ((np.arange(n) + 0.5) / n)


def cubic_lattice(axes: np.ndarray | Sequence[np.ndarray], dim: int | None = None) -> np.ndarray:
    """The Cartesian product of 1D coordinates: ``(N, dim)`` points, C order.

    ``axes`` is one 1-D array or list of numbers (repeated ``dim`` times, 3
    by default: a cubic lattice) or a list of 1 to 3 1-D arrays, one per
    dimension (``dim``, if given, must match their number).
    """
    if isinstance(axes, np.ndarray) and axes.ndim != 1:
        raise ParameterError(f"cubic_lattice: axes of shape {axes.shape}; expected one 1-D "
                             "array (repeated dim times) or a list of 1-D arrays, one per "
                             "dimension")
    if dim is not None:
        dim = check_integer("cubic_lattice: dim", dim, min=1, max=3)
    one_axis = isinstance(axes, np.ndarray) or (
        isinstance(axes, (list, tuple)) and len(axes) > 0 and all(is_number(a) for a in axes))
    if one_axis:
        axes = [_axis(0, axes)] * (dim if dim is not None else 3)
    else:
        if isinstance(axes, (str, bytes)) or not np.iterable(axes):
            raise ParameterError(f"cubic_lattice: axes = {show(axes)}; expected a 1-D array "
                                 "or a list of 1-D arrays")
        axes = [_axis(i, a) for i, a in enumerate(axes)]
        if not 1 <= len(axes) <= 3:
            raise ParameterError(f"cubic_lattice: {len(axes)} axes; expected 1, 2 or 3 "
                                 "(one per dimension)")
        if dim is not None and dim != len(axes):
            raise ParameterError(f"cubic_lattice: dim = {dim} but {len(axes)} axes given; "
                                 "expected one axis per dimension (or one axis and dim)")
    grids = np.meshgrid(*axes, indexing="ij")
    return np.stack([g.ravel() for g in grids], axis=1)


def _axis(i: int, a) -> np.ndarray:
    """Axis ``i`` of :func:`cubic_lattice` as a 1-D array of finite numbers (its dtype kept)."""
    arr = np.asarray(a)
    if arr.ndim != 1:
        raise ParameterError(f"cubic_lattice: axis {i} has shape {arr.shape}; expected a 1-D "
                             "array")
    if arr.size == 0:
        raise ParameterError(f"cubic_lattice: axis {i} is empty; expected at least one "
                             "coordinate")
    if arr.dtype.kind not in "iuf":
        raise ParameterError(f"cubic_lattice: axis {i} of dtype {arr.dtype}; expected numbers")
    if not np.all(np.isfinite(arr)):
        raise ParameterError(f"cubic_lattice: axis {i} holds non-finite coordinates; expected "
                             "finite numbers")
    return arr


def lattice_points(n: int, lattice: str = "hcp"):
    """At least ``n`` lattice points of unit spacing nearest the origin, sorted by radius.

    ``lattice``: ``"hcp"`` (hexagonal close packing, ABAB layers, unit
    nearest-neighbour distance) or ``"cubic"``. The lattice is moved by a
    small offset, (0.137, 0.071, 0.029), so that no point sits exactly at
    the centre and ties in radius break. Returns ``(points, cell_volume)``.
    """
    n = check_integer("lattice_points: n", n, min=1)
    vcell = LATTICES[check_choice("lattice_points: lattice", lattice, LATTICES)]
    r_need = (3.0 * n * vcell / (4.0 * np.pi))**(1 / 3) + 2.0
    k = int(np.ceil(r_need / 0.8)) + 1
    i, j, l = np.meshgrid(np.arange(-k, k + 1), np.arange(-k, k + 1), np.arange(-k, k + 1),
                          indexing="ij")
    i, j, l = i.ravel().astype(float), j.ravel().astype(float), l.ravel().astype(float)
    if lattice == "hcp":
        # ABAB stacking: layer B sits over the centroids of layer A's triangles
        jm, lm = np.mod(j, 2), np.mod(l, 2)
        pts = np.stack([i + 0.5 * (jm + lm), np.sqrt(3.0) / 2.0 * (j + lm / 3.0),
                        np.sqrt(6.0) / 3.0 * l], axis=1)
    else:
        pts = np.stack([i, j, l], axis=1)
    pts = pts + np.array([0.137, 0.071, 0.029])
    r = np.linalg.norm(pts, axis=1)
    order = np.argsort(r, kind="stable")
    return pts[order], vcell


def inside_sphere(x: np.ndarray, radius: float = 1.0) -> np.ndarray:
    """The points of ``x`` strictly inside the sphere of ``radius`` about the origin."""
    radius = check_number("inside_sphere: radius", radius, gt=0)
    return x[np.linalg.norm(x, axis=1) < radius]


def lattice_sphere(n_target: int, radius: float = 1.0) -> tuple[np.ndarray, float]:
    """A simple cubic lattice cut to a sphere: about ``n_target`` points, and the spacing.

    Spacing :math:`a = R\\,(4\\pi/3/n)^{1/3}` (one point per ``a^3`` of the
    sphere's volume), cell-centred so that no point sits at the centre.
    The surface cuts cells, so the count differs from ``n_target`` by a
    surface term, up to about ``0.6 n_target^(2/3)`` (968 for 1000, 19952
    for 20000). ``n_target`` >= 3: below that the eight cells about the
    centre lie outside the sphere and no point is left.
    """
    n_target = check_integer("lattice_sphere: n_target", n_target, min=1)
    if n_target < 3:
        raise ParameterError(f"lattice_sphere: n_target = {n_target} leaves no lattice point "
                             "inside the sphere; expected an integer >= 3")
    radius = check_number("lattice_sphere: radius", radius, gt=0)
    a = (4.0 * np.pi / 3.0 / n_target) ** (1.0 / 3.0) * radius
    k = int(np.ceil(radius / a)) + 1
    x = cubic_lattice(lattice_axis(2 * k, a, start=-k), 3)
    return inside_sphere(x, radius), a


def jitter(x: np.ndarray, scale: float, seed: int | np.random.Generator) -> np.ndarray:
    """``x`` plus Gaussian displacements of standard deviation ``scale`` per axis.

    ``seed`` (an integer >= 0) seeds :func:`numpy.random.default_rng`, or
    is a Generator to draw from, so the same seed gives the same points;
    ``None`` (a seed from the operating system) is refused: set-ups are
    reproducible.
    """
    scale = check_number("jitter: scale", scale, ge=0)
    if not isinstance(seed, np.random.Generator):
        seed = check_integer("jitter: seed", seed, min=0,
                             expected=">= 0 or a numpy Generator (a fixed seed: set-ups are "
                                      "reproducible)")
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    return x + scale * rng.standard_normal(x.shape)


def stretched_sphere(x: np.ndarray, radius_of_fraction: Callable) -> tuple[np.ndarray, np.ndarray]:
    """Move points radially so that they follow an enclosed-mass profile.

    Each point keeps its direction and its rank in radius: the k-th
    innermost of ``n`` (k = 0 .. n-1) goes to ``radius_of_fraction((k +
    1/2)/n)``, the radius that encloses that fraction of the mass, so equal
    masses reproduce ``M(<r)`` to within half a particle's mass. Points
    keep their order in the array. For Evrard's sphere, ``M(<r) = r^2``:
    ``radius_of_fraction = np.sqrt``. Returns the moved points and their
    radii (as ``radius_of_fraction`` gave them). A point at the origin has
    no direction to move along: it stays there, with radius 0.
    """
    if not callable(radius_of_fraction):
        raise ParameterError(f"stretched_sphere: radius_of_fraction = "
                             f"{show(radius_of_fraction)}; expected a callable, the radius "
                             "enclosing a mass fraction (np.sqrt for M(<r) = r^2)")
    r0 = np.linalg.norm(x, axis=1)
    n = len(x)
    rank = np.argsort(np.argsort(r0, kind="stable"), kind="stable")
    r = np.asarray(radius_of_fraction((rank + 0.5) / n), dtype=float)
    if r.shape != (n,):
        raise ParameterError(f"stretched_sphere: radius_of_fraction gave shape {r.shape}; "
                             f"expected ({n},), one radius per point")
    if not np.all(r >= 0) or not np.all(np.isfinite(r)):
        raise ParameterError("stretched_sphere: radius_of_fraction gave non-finite or "
                             "negative radii; expected finite radii >= 0")
    at_origin = r0 == 0
    if at_origin.any():
        r = np.where(at_origin, 0.0, r)
        factor = np.divide(r, r0, out=np.zeros(n), where=~at_origin)
        return x * factor[:, None], r
    return x * (r / r0)[:, None], r
