r"""Two-body set-up of a collision: the Kepler orbit that reaches contact as asked.

Given the masses :math:`M_1, M_2` (:math:`\mu = G(M_1 + M_2)`), the contact
distance :math:`r_c = R_1 + R_2`, the relative speed at contact :math:`v_c`
and the impact parameter :math:`b = \sin\theta` at contact (:math:`\theta`
the angle between the line of centres and the relative velocity; b = 0
head-on, b = 1 grazing), the relative orbit has

.. math::

    \varepsilon = \tfrac12 v_c^2 - \frac{\mu}{r_c},\qquad \ell = r_c v_c b

(specific energy and angular momentum). Going back to a separation
:math:`d > r_c` on the incoming branch,

.. math::

    v_d = \sqrt{2(\varepsilon + \mu/d)},\qquad
    v_{t} = \ell/d,\qquad v_{r} = -\sqrt{v_d^2 - v_t^2},

and the time to contact is :math:`\int_{r_c}^{d} dr/|\dot r|`,
:math:`\dot r^2 = 2\varepsilon + 2\mu/r - \ell^2/r^2`, evaluated by
quadrature after the substitution :math:`r = r_c + s^2` (finite even for a
grazing contact, where :math:`\dot r = 0`). The mutual escape speed is
:math:`v_{esc} = \sqrt{2\mu/r_c}`.

Body 2 starts at :math:`+d\hat x` relative to body 1, moving in the x-y
plane (the orbital angular momentum along +z); both are placed in the
centre-of-mass frame.
"""
from __future__ import annotations

import attrs
import numpy as np

from sphkit.errors import ParameterError
from sphkit.fields import Field

__all__ = ["Approach", "approach_orbit", "escape_speed", "time_to_contact",
           "place_bodies"]


def escape_speed(M1: float, M2: float, R1: float, R2: float, G: float = 1.0) -> float:
    """Mutual escape speed at contact, ``sqrt(2 G (M1 + M2) / (R1 + R2))``."""
    return float(np.sqrt(2.0 * G * (M1 + M2) / (R1 + R2)))


@attrs.frozen
class Approach:
    """The start of the relative orbit and what it leads to.

    ``r`` and ``v`` are body 2 minus body 1 at the start; ``x1, v1, x2, v2``
    the bodies' centre-of-mass positions and velocities in the system's
    centre-of-mass frame; ``t_contact`` the time until the centres are
    ``r_contact`` apart.
    """

    r: np.ndarray
    v: np.ndarray
    x1: np.ndarray
    v1: np.ndarray
    x2: np.ndarray
    v2: np.ndarray
    t_contact: float
    r_contact: float
    v_contact: float
    b: float
    v_esc: float
    energy: float
    angular_momentum: float
    eccentricity: float
    periapsis: float


def time_to_contact(mu: float, energy: float, ell: float, r_contact: float,
                    d: float) -> float:
    """Time to fall from ``d`` to ``r_contact`` on the orbit (``energy``, ``ell``)."""
    from scipy.integrate import quad

    if d <= r_contact:
        return 0.0

    def rdot2(r):
        return 2.0 * energy + 2.0 * mu / r - ell * ell / (r * r)

    def integrand(s):
        r = r_contact + s * s
        if s == 0.0:
            # the limit 2 s / sqrt(rdot2(r_c + s^2)) when rdot2(r_c) = 0 (grazing)
            f0 = rdot2(r_contact)
            if f0 > 0:
                return 0.0
            df = -2.0 * mu / r_contact**2 + 2.0 * ell * ell / r_contact**3
            return 2.0 / np.sqrt(max(df, 1e-300))
        return 2.0 * s / np.sqrt(max(rdot2(r), 1e-300))

    val, _ = quad(integrand, 0.0, np.sqrt(d - r_contact), limit=200, epsabs=0.0,
                  epsrel=1e-11)
    return float(val)


def approach_orbit(M1: float, M2: float, r_contact: float, v_contact: float, b: float,
                   d: float, G: float = 1.0) -> Approach:
    """The relative orbit that reaches ``r_contact`` at ``v_contact`` with impact parameter ``b``.

    Parameters
    ----------
    M1, M2 : float
        Masses, > 0.
    r_contact : float
        Centre distance at contact (``R1 + R2``), > 0.
    v_contact : float
        Relative speed at contact, > 0 (absolute; see :func:`escape_speed`).
    b : float
        ``sin`` of the impact angle at contact, 0 <= b <= 1.
    d : float
        Start separation, >= ``r_contact``.
    G : float

    Raises
    ------
    ParameterError
        Invalid values, or a bound orbit whose apoapsis is below ``d`` (it
        never was that far apart).
    """
    for name, val in (("M1", M1), ("M2", M2), ("r_contact", r_contact),
                      ("v_contact", v_contact), ("G", G)):
        if not (np.isfinite(val) and val > 0):
            raise ParameterError(f"approach_orbit: {name} = {val!r}; expected > 0")
    if not 0.0 <= b <= 1.0:
        raise ParameterError(f"impact parameter b = {b!r}; expected 0 <= b <= 1 (in units of "
                             "R1 + R2)")
    if not d >= r_contact:
        raise ParameterError(f"start separation d = {d!r} is inside the contact distance "
                             f"{r_contact!r}; expected d >= R1 + R2")
    mu = G * (M1 + M2)
    energy = 0.5 * v_contact**2 - mu / r_contact
    ell = r_contact * v_contact * b
    vd2 = 2.0 * (energy + mu / d)
    vt = ell / d
    vr2 = vd2 - vt * vt
    if vr2 < -1e-12 * max(vd2, 1e-300):
        apo = _apoapsis(mu, energy, ell)
        raise ParameterError(
            f"the orbit with v_contact = {v_contact:.6g} (v_esc = "
            f"{np.sqrt(2 * mu / r_contact):.6g}) and b = {b:.4g} never reaches the start "
            f"separation d = {d:.6g}: its apoapsis is {apo:.6g}; start closer or faster")
    vr = -np.sqrt(max(vr2, 0.0))
    r = np.array([d, 0.0, 0.0])
    v = np.array([vr, vt, 0.0])
    f1, f2 = M2 / (M1 + M2), M1 / (M1 + M2)
    ecc = float(np.sqrt(max(0.0, 1.0 + 2.0 * energy * ell * ell / (mu * mu))))
    peri = ell * ell / (mu * (1.0 + ecc)) if ell > 0 else 0.0
    return Approach(r=r, v=v, x1=-f1 * r, v1=-f1 * v, x2=f2 * r, v2=f2 * v,
                    t_contact=time_to_contact(mu, energy, ell, r_contact, d),
                    r_contact=float(r_contact), v_contact=float(v_contact), b=float(b),
                    v_esc=float(np.sqrt(2 * mu / r_contact)), energy=float(energy),
                    angular_momentum=float(ell), eccentricity=ecc, periapsis=float(peri))


def _apoapsis(mu, energy, ell):
    if energy >= 0:
        return float("inf")
    a = -mu / (2 * energy)
    e = np.sqrt(max(0.0, 1 + 2 * energy * ell * ell / (mu * mu)))
    return float(a * (1 + e))


#: which body a particle started in: a per-particle field of the collision
BODY = Field("body", "constant", dtype=np.int8,
             doc="the body the particle started in (0: planet 1, 1: planet 2)")


def place_bodies(parts1, parts2, approach: Approach):
    """Put two planets (Particles centred on their own centre of mass, at rest
    apart from their spin) on the orbit: a new Particles of both, ids 0..N1-1
    for body 1 and N1.. for body 2, carrying the field :data:`BODY`. Returns
    ``(particles, body)`` with ``body`` 0 or 1 per particle."""
    from sphkit import Particles

    out = []
    for p, xc, vc in ((parts1, approach.x1, approach.v1), (parts2, approach.x2, approach.v2)):
        com = np.average(p.x, axis=0, weights=p.m)
        vcom = np.average(p.v, axis=0, weights=p.m)
        out.append((p.x - com + xc, p.v - vcom + vc, p))
    x = np.concatenate([o[0] for o in out])
    v = np.concatenate([o[1] for o in out])
    cat = lambda name: np.concatenate([getattr(o[2], name) for o in out])  # noqa: E731
    body = np.concatenate([np.zeros(parts1.n, dtype=np.int8), np.ones(parts2.n, dtype=np.int8)])
    return Particles(x=x, v=v, m=cat("m"), u=cat("u"), h=cat("h"), rho=cat("rho"),
                     fields={BODY: body}), body
