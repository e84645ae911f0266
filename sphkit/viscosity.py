r"""Artificial viscosity on pair arrays."""
from __future__ import annotations

import abc

import attrs
import numpy as np

from .fields import FieldOwner
from .validators import non_negative

__all__ = ["Viscosity", "MonaghanViscosity"]


@attrs.define(frozen=True)
class Viscosity(FieldOwner, abc.ABC):
    """Abstract artificial viscosity :math:`\\Pi_{ij}` on pair arrays."""

    @abc.abstractmethod
    def pi(self, vr, r2, h_ij, rho_ij, c_ij):
        """Return ``(Pi_ij, vsig_ij)`` for each pair.

        Parameters
        ----------
        vr : (P,) array
            :math:`v_{ij}\\cdot x_{ij}` with :math:`x_{ij} = x_i - x_j`.
        r2 : (P,) array
            :math:`|x_{ij}|^2`.
        h_ij, rho_ij, c_ij : (P,) arrays
            Pair means of smoothing length, density and sound speed.

        Returns
        -------
        Pi : (P,) array
            Viscous term added to :math:`p_i/\\rho_i^2 + p_j/\\rho_j^2`.
        vsig : (P,) array
            Signal speed of the pair, used by the CFL timestep.
        """


@attrs.define(frozen=True)
class MonaghanViscosity(Viscosity):
    r"""Monaghan (1992) artificial viscosity.

    .. math::
        \Pi_{ij} = \begin{cases}
            (-\alpha \bar c_{ij} \mu_{ij} + \beta \mu_{ij}^2)/\bar\rho_{ij} & v_{ij}\cdot x_{ij} < 0\\
            0 & \text{otherwise}\end{cases},\qquad
        \mu_{ij} = \frac{\bar h_{ij}\, v_{ij}\cdot x_{ij}}{r_{ij}^2 + \varepsilon \bar h_{ij}^2}

    The signal speed for the timestep is
    :math:`v_{sig} = \bar c_{ij} + 0.6(\alpha \bar c_{ij} + \beta |\mu_{ij}|)`
    for approaching pairs (Monaghan 1989) and :math:`\bar c_{ij}` otherwise.

    Parameters
    ----------
    alpha : float
        Linear (bulk) coefficient, default 1.
    beta : float
        Quadratic (von Neumann-Richtmyer) coefficient, default 2.
    eps : float
        Regulariser, in units of h^2; default 0.01.
    """

    alpha: float = attrs.field(default=1.0, validator=non_negative)
    beta: float = attrs.field(default=2.0, validator=non_negative)
    eps: float = attrs.field(default=0.01, validator=non_negative)

    def pi(self, vr, r2, h_ij, rho_ij, c_ij):
        mu = np.minimum(h_ij * vr / (r2 + self.eps * h_ij * h_ij), 0.0)
        q = self.beta * mu - self.alpha * c_ij          # (both terms share it)
        pi = mu * q / rho_ij                            # (-alpha c mu + beta mu^2) / rho
        vsig = c_ij - 0.6 * q                           # c + 0.6 (alpha c - beta mu)
        return pi, vsig
