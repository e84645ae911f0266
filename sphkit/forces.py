"""Extra body forces added to the SPH accelerations (damping, external fields).

A force is any object with ``acceleration(sim, x, v, t) -> (N, dim) array``;
:class:`Force` is the base class with that one abstract method. The
simulation adds them after hydrodynamics and gravity, and only if the scene
lists any.
"""
from __future__ import annotations

import abc

import attrs
import numpy as np

from .fields import FieldOwner
from .errors import ParameterError
from .validators import check_number, positive

__all__ = ["Force", "VelocityDamping", "ConstantAcceleration"]


@attrs.define(frozen=True)
class Force(FieldOwner, abc.ABC):
    """Abstract body force."""

    @abc.abstractmethod
    def acceleration(self, sim, x, v, t) -> np.ndarray:
        """Acceleration of every particle at state ``(x, v)`` and time ``t``."""


@attrs.define(frozen=True)
class VelocityDamping(Force):
    r"""Damping :math:`a = -v/\tau`, used to relax initial conditions to equilibrium.

    Parameters
    ----------
    tau : float
        Damping time (> 0); about a sound-crossing time relaxes fastest.
    """

    tau: float = attrs.field(default=1.0, validator=positive)

    def acceleration(self, sim, x, v, t):
        return -v / self.tau


def _components(name: str, g) -> tuple:
    """``g`` as a tuple of finite floats, or a ParameterError naming the component."""
    items = list(g) if isinstance(g, (list, tuple, np.ndarray)) else [g]
    return tuple(check_number(f"{name}[{i}]", a) for i, a in enumerate(items))


@attrs.define(frozen=True)
class ConstantAcceleration(Force):
    """A uniform field, e.g. gravity near a surface ``g = (0, -9.81)``."""

    g: tuple = attrs.field(converter=lambda g: _components("ConstantAcceleration.g", g))

    def acceleration(self, sim, x, v, t):
        if len(self.g) != x.shape[1]:
            raise ParameterError(f"ConstantAcceleration.g = {self.g}; expected {x.shape[1]} "
                                 "components")
        return np.broadcast_to(np.array(self.g), x.shape)
