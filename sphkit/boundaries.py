"""Open (inflow/outflow) boundaries: gas beyond the ends is a frozen reservoir.

A :class:`Boundary` tells the :class:`~sphkit.Simulation` which particles
are frozen at a given state ``x``: they take part in every sum (density,
pressure force on their neighbours) but feel no force and keep their
velocity and internal energy, so they hold the far state they were given.
The set is decided from the positions at every evaluation, so a reservoir
particle that drifts across an end joins the fluid at that very step
(inflow), and a fluid particle that leaves becomes reservoir gas carried
out at its own velocity (outflow). Nothing is added or removed: the
scenario lays the reservoir out long enough for the whole run
(:class:`OpenEnds`).
"""
from __future__ import annotations

import abc

import attrs
import numpy as np

from .errors import ParameterError
from .validators import finite, integer, optional

__all__ = ["Boundary", "OpenEnds"]


class Boundary(abc.ABC):
    """Which particles are frozen boundary gas at positions ``x``."""

    @abc.abstractmethod
    def frozen(self, x: np.ndarray) -> np.ndarray:
        """Boolean mask, shape (N,), of the particles frozen at positions ``x``."""

    def work(self, t: float) -> float | None:
        """Work the boundary has done on the fluid over a time ``t``; None: unknown
        (the energy check is then not judged)."""
        return None


@attrs.define(frozen=True)
class OpenEnds(Boundary):
    """Inflow/outflow ends at ``lo`` and ``hi`` along ``axis``.

    Particles with ``x[axis] < lo`` or ``> hi`` are frozen reservoir gas;
    the fluid lies between. A reservoir must reach two kernel supports
    beyond an end at all times (so that the fluid's neighbours have full
    neighbourhoods of their own) plus the distance its gas flows in by the
    end time; :class:`~plugins.sphkit_hydro.shocktube.ShockTube` sizes it so.
    """

    lo: float = attrs.field(validator=finite)
    hi: float = attrs.field(validator=finite)
    axis: int = attrs.field(default=0, validator=integer(min=0, max=2))
    #: the rate at which the reservoirs' pressure does work on the gas between
    #: the ends, ``p_lo v_lo - p_hi v_hi`` (per unit area) while the far states
    #: hold there; given, the energy check is judged against
    #: ``E(t) = E(0) + work_rate t`` instead of not at all
    work_rate: float | None = attrs.field(default=None, validator=optional(finite))

    def __attrs_post_init__(self):
        if not (np.isfinite(self.lo) and np.isfinite(self.hi) and self.lo < self.hi):
            raise ParameterError(f"OpenEnds(lo={self.lo!r}, hi={self.hi!r}); expected finite "
                                 "lo < hi")

    def work(self, t: float) -> float | None:
        """Work done on the gas over a time ``t`` (None if unknown)."""
        return None if self.work_rate is None else self.work_rate * t

    def frozen(self, x):
        c = x[:, self.axis]
        return (c < self.lo) | (c > self.hi)
