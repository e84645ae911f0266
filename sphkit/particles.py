"""The particle container: one attrs object of (N,) and (N, dim) arrays."""
from __future__ import annotations

import attrs
import numpy as np

from .errors import ParticleError, format_indices

__all__ = ["Particles"]


def _as_2d(a):
    a = np.array(a, dtype=float)
    if a.ndim == 1:
        a = a[:, None]
    return a


def _as_1d(a):
    return np.array(a, dtype=float).ravel()


@attrs.define(eq=False)
class Particles:
    """State of N particles in ``dim`` dimensions.

    Parameters
    ----------
    x : (N, dim) array
        Positions. A 1-D array is taken as N positions in one dimension.
    v : (N, dim) array
        Velocities.
    m : (N,) array
        Masses, > 0.
    u : (N,) array
        Specific internal energies, >= 0.
    h : (N,) array
        Smoothing lengths, > 0.
    rho : (N,) array, optional
        Densities. Filled by the density summation; the initial values are
        only a first guess (and the target for scenarios that set them).
    fixed : (N,) bool array, optional
        Particles that take part in the sums but never move (boundary
        buffers). Default: none.
    ids : (N,) int array, optional
        Persistent particle identifiers; default ``arange(N)``.
    fields : dict, optional
        Extra per-particle fields (:mod:`sphkit.fields`): ``{Field: values}``
        (values an (N,) array, a scalar, or None for the field's default).
        Afterwards ``fields`` maps each name to its (N,) array and ``specs``
        each name to its :class:`~sphkit.fields.Field`.
    specs : dict, optional
        name -> Field for ``fields`` given by name (as :meth:`copy` does).
    """

    x: np.ndarray = attrs.field(converter=_as_2d)
    v: np.ndarray = attrs.field(converter=_as_2d)
    m: np.ndarray = attrs.field(converter=_as_1d)
    u: np.ndarray = attrs.field(converter=_as_1d)
    h: np.ndarray = attrs.field(converter=_as_1d)
    rho: np.ndarray | None = attrs.field(default=None)
    fixed: np.ndarray | None = attrs.field(default=None)
    ids: np.ndarray | None = attrs.field(default=None)
    fields: dict = attrs.field(factory=dict)
    specs: dict = attrs.field(factory=dict)

    def __attrs_post_init__(self):
        n = self.x.shape[0]
        if self.rho is None:
            self.rho = np.zeros(n)
        else:
            self.rho = _as_1d(self.rho)
        if self.fixed is None:
            self.fixed = np.zeros(n, dtype=bool)
        else:
            self.fixed = np.asarray(self.fixed, dtype=bool).ravel()
        if self.ids is None:
            self.ids = np.arange(n, dtype=np.int64)
        else:
            self.ids = np.asarray(self.ids, dtype=np.int64).ravel()
        given, self.fields, self.specs = self.fields, {}, dict(self.specs)
        for key, values in dict(given).items():
            from .fields import Field
            if isinstance(key, Field):
                self.add_field(key, values)
            elif key in self.specs:
                self.add_field(self.specs[key], values)
            else:
                raise ParticleError(f"field {key!r} has values but no declaration; give it as "
                                    f"{{Field({key!r}, kind, dtype): values}} "
                                    "(sphkit.fields.Field)", field=str(key))
        self._check_shapes()

    def add_field(self, spec, values=None) -> "Particles":
        """Carry the per-particle field ``spec`` (a :class:`~sphkit.fields.Field`)
        with ``values`` (an (N,) array, a scalar, or None for its default); returns self."""
        from .fields import Field
        if not isinstance(spec, Field):
            raise ParticleError(f"add_field({spec!r}): expected a sphkit.fields.Field")
        have = self.specs.get(spec.name)
        if have is not None and have != spec:
            raise ParticleError(f"field {spec.name!r} is already declared as {have}; "
                                f"got {spec}", field=spec.name)
        self.specs[spec.name] = spec
        self.fields[spec.name] = spec.values(values, self.n)
        return self

    # ------------------------------------------------------------------
    @property
    def n(self) -> int:
        """Number of particles."""
        return self.x.shape[0]

    @property
    def dim(self) -> int:
        """Number of spatial dimensions."""
        return self.x.shape[1]

    def copy(self) -> "Particles":
        """A deep copy (arrays are copied)."""
        self._check_shapes()
        arrays = {f.name: (None if getattr(self, f.name) is None
                           else np.array(getattr(self, f.name)))
                  for f in attrs.fields(Particles) if f.name not in ("fields", "specs")}
        return Particles(**arrays, fields={self.specs[k]: v for k, v in self.fields.items()})

    def _check_shapes(self):
        n, dim = self.x.shape
        if dim not in (1, 2, 3):
            raise ParticleError(f"positions have {dim} columns; expected 1, 2 or 3 "
                                "spatial dimensions", field="x")
        if self.v.shape != (n, dim):
            raise ParticleError(f"v has shape {self.v.shape}; expected {(n, dim)} "
                                "to match x", field="v")
        for name in ("m", "u", "h", "rho", "fixed", "ids"):
            a = getattr(self, name)
            if a.shape != (n,):
                raise ParticleError(f"{name} has shape {a.shape}; expected ({n},) "
                                    "to match x", field=name)
        if set(self.fields) != set(self.specs):
            odd = sorted(set(self.fields) ^ set(self.specs))
            raise ParticleError(f"fields {odd} have values without a declaration or a "
                                "declaration without values; add fields with add_field()",
                                field=odd[0])
        for name, a in self.fields.items():
            if a.shape != (n,):
                raise ParticleError(f"field {name!r} has shape {a.shape}; expected ({n},) "
                                    "to match x", field=name)
            if a.dtype != self.specs[name].dtype:
                raise ParticleError(f"field {name!r} holds dtype {a.dtype}; its declaration "
                                    f"says {self.specs[name].dtype}", field=name)

    def validate(self, check_duplicates: bool = True) -> "Particles":
        """Check the particles can be simulated; raise :class:`ParticleError` if not.

        Checks: finite x, v, m, u, h and float fields; m > 0; h > 0; u >= 0;
        no two particles at the same position. The error names the field, the first offending
        values and their indices.
        """
        self._check_shapes()
        for name in ("x", "v", "m", "u", "h"):
            a = getattr(self, name)
            bad = ~np.isfinite(a)
            if a.ndim == 2:
                bad = bad.any(axis=1)
            if bad.any():
                idx = np.flatnonzero(bad)
                raise ParticleError(
                    f"{name} is not finite at particle(s) {format_indices(idx)} "
                    f"(value {getattr(self, name)[idx[0]].tolist()!r}); expected finite numbers",
                    field=name, indices=idx)
        for name, a in self.fields.items():
            bad = ~np.isfinite(a) if a.dtype.kind == "f" else None
            if bad is not None and bad.any():
                idx = np.flatnonzero(bad)
                raise ParticleError(
                    f"field {name!r} is not finite at particle(s) {format_indices(idx)} "
                    f"(value {a[idx[0]].tolist()!r}); expected finite numbers",
                    field=name, indices=idx)
        for name, ok, expected in (("m", self.m > 0, "m > 0"),
                                   ("h", self.h > 0, "h > 0"),
                                   ("u", self.u >= 0, "u >= 0")):
            if not ok.all():
                idx = np.flatnonzero(~ok)
                raise ParticleError(
                    f"{name} = {getattr(self, name)[idx[0]].tolist()!r} at particle(s) "
                    f"{format_indices(idx)}; expected {expected}",
                    field=name, indices=idx)
        if check_duplicates and self.n > 1:
            _, first, counts = np.unique(self.x, axis=0, return_index=True,
                                         return_counts=True)
            if (counts > 1).any():
                dup_pos = self.x[first[counts > 1][0]]
                idx = np.flatnonzero((self.x == dup_pos).all(axis=1))
                raise ParticleError(
                    f"particles {format_indices(idx)} share the position "
                    f"{dup_pos.tolist()}; expected distinct positions",
                    field="x", indices=idx)
        return self
