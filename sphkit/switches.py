r"""Viscosity switches: per-particle :math:`\alpha` and limiters, and the named schemes.

Each switch is a :class:`~sphkit.viscosity.Viscosity` written in the style of
the built-in one: its per-particle quantities are declared
:class:`~sphkit.fields.Field`\ s, its per-particle update is
:meth:`update_fields` on (N,) arrays (run between the density and the force
passes, on both engine paths), its velocity gradients are asked for in
``gradients``, and its pair term ``pi`` reads both particles' values through
arguments named ``<q>_i``, ``<q>_j``. The compiled engine builds its loops
from these definitions (:mod:`sphkit.engine.codegen`); nothing in the engine
names a switch.

A scene picks one by name with :func:`scheme_viscosity` (the ``scheme``
parameter of the tube and Sedov scenes, :func:`scheme_param`); a module of
one's own adds a name with :func:`register_scheme`.

The recommended set
-------------------
:data:`RECOMMENDED` (``cullen-dehnen``) is the one scheme every 2D and 3D
test scene of ``sphkit_hydro`` runs by default (``gresho``, ``noh``,
``square``, ``kelvin-helmholtz``); the 1D tubes, the sound wave, Sedov and
the planet scenes keep ``monaghan`` (see ``docs/hydro-tests.md``). It is
chosen on measured grounds: against constant alpha it keeps a sound wave
(0.99 of the amplitude after 10 periods against 0.47), grows the
Kelvin-Helmholtz mode within 20 % of the linear rate, cuts the Gresho
vortex's error by 30 %, and raises no Riemann problem's error by more than
4 % over today's (it falls on four of the six presets); conduction (``sphenix``) is not in it, because this simplified
conduction smears the contact of the strong blasts (Toro's tests 3 and 4:
twice the error) although it keeps the square's corners.

Schemes
-------
``monaghan``
    :class:`~sphkit.viscosity.MonaghanViscosity` (1992), constant alpha and beta
    (the default of the 1D, Sedov and planet scenes).
``balsara``
    :class:`BalsaraViscosity`: the same with the Balsara (1995) limiter.
``signal``
    :class:`SignalViscosity`: Monaghan's (1997) signal-velocity form, constant alpha.
``morris-monaghan``
    :class:`MorrisMonaghanViscosity`: an evolved alpha (Morris & Monaghan 1997).
``cullen-dehnen``
    :class:`CullenDehnenViscosity`: the simplified Cullen & Dehnen (2010)
    switch of SPHENIX (Borrow et al. 2022), with the Balsara limiter and the
    signal-velocity form.
``sphenix``
    :class:`SphenixViscosity`: the same with artificial conduction (Price
    2008) and SPHENIX's shock limiter, in simplified forms.
"""
from __future__ import annotations

from typing import Callable, ClassVar

import attrs
import numpy as np

from .errors import ParameterError, did_you_mean
from .fields import Field
from .validators import boolean, non_negative, positive
from .viscosity import MonaghanViscosity, Viscosity

__all__ = ["BalsaraViscosity", "SignalViscosity", "MorrisMonaghanViscosity",
           "CullenDehnenViscosity", "SphenixViscosity", "balsara_factor", "SCHEMES", "register_scheme",
           "scheme_viscosity", "scheme_param", "RECOMMENDED", "ALPHA", "ALPHA_VISC", "BALSARA", "DIV_V",
           "DIV_V_LAG"]

#: an evolved viscosity coefficient (a switch's memory); starts at 1, today's constant alpha
ALPHA = Field("alpha", "evolved", default=1.0,
              doc="artificial viscosity coefficient alpha_i of the switch (evolved)")
#: the coefficient the pair term reads (alpha times the limiter)
ALPHA_VISC = Field("alpha_visc", "derived", default=1.0,
                   doc="artificial viscosity coefficient the pair term reads")
#: the Balsara (1995) limiter
BALSARA = Field("balsara", "derived", default=1.0,
                doc="Balsara limiter |div v| / (|div v| + |curl v| + eps c/h)")
#: the velocity divergence
DIV_V = Field("div_v", "derived", default=0.0, unit="1/time", doc="velocity divergence")
#: a lagged copy of the divergence, whose difference gives its time derivative
DIV_V_LAG = Field("div_v_lag", "evolved", default=0.0, unit="1/time",
                  doc="velocity divergence lagged by tau_lag (its time derivative)")


def balsara_factor(div_v, curl_v, cs, h, eps=1e-4):
    r"""Balsara (1995): :math:`f_i = |\nabla\cdot v|_i / (|\nabla\cdot v|_i +
    |\nabla\times v|_i + \epsilon\, c_i/h_i)`; 1 in pure compression, 0 in
    pure shear (and where the flow is at rest)."""
    a = np.abs(div_v)
    return a / (a + curl_v + eps * cs / h)


@attrs.define(frozen=True)
class BalsaraViscosity(Viscosity):
    r"""Monaghan (1992) viscosity limited by the Balsara (1995) switch.

    .. math::
        \Pi_{ij} = \bar f_{ij}\,\Pi^{M92}_{ij},\qquad
        \bar f_{ij} = \tfrac12 (f_i + f_j),\qquad
        f_i = \frac{|\nabla\cdot v|_i}{|\nabla\cdot v|_i + |\nabla\times v|_i
              + \epsilon_B c_i/h_i}

    with :math:`\Pi^{M92}` of :class:`~sphkit.viscosity.MonaghanViscosity`.
    The limiter removes the viscosity of shear flows (discs, Kelvin-Helmholtz)
    and keeps it in compression. The signal speed for the timestep is the
    unlimited one. Declares the derived field ``balsara``.

    Parameters
    ----------
    alpha, beta, eps : float
        As :class:`~sphkit.viscosity.MonaghanViscosity` (1, 2, 0.01).
    eps_b : float
        The limiter's regulariser :math:`\epsilon_B` (default 1e-4).
    """

    fields: ClassVar[tuple] = (BALSARA,)
    gradients: ClassVar[tuple] = ("div_v", "curl_v")

    alpha: float = attrs.field(default=1.0, validator=non_negative)
    beta: float = attrs.field(default=2.0, validator=non_negative)
    eps: float = attrs.field(default=0.01, validator=non_negative)
    eps_b: float = attrs.field(default=1e-4, validator=positive)

    def update_fields(self, ev, fields):
        return {"balsara": balsara_factor(ev.div_v, ev.curl_v, ev.cs, ev.h, self.eps_b)}

    def pi(self, vr, r2, h_ij, rho_ij, c_ij, balsara_i, balsara_j):
        mu = np.minimum(h_ij * vr / (r2 + self.eps * h_ij * h_ij), 0.0)
        q = self.beta * mu - self.alpha * c_ij
        f = 0.5 * (balsara_i + balsara_j)
        pi = f * (mu * q) / rho_ij
        vsig = c_ij - 0.6 * q
        return pi, vsig


@attrs.define(frozen=True)
class SignalViscosity(Viscosity):
    r"""Monaghan's (1997) signal-velocity viscosity, constant :math:`\alpha`.

    .. math::
        \Pi_{ij} = -\frac{\alpha\, v^{sig}_{ij}\, w_{ij}}{2\bar\rho_{ij}},\qquad
        v^{sig}_{ij} = c_i + c_j - \beta w_{ij},\qquad
        w_{ij} = \min\Big(\frac{v_{ij}\cdot x_{ij}}
                 {\sqrt{r_{ij}^2 + \varepsilon \bar h_{ij}^2}}, 0\Big)

    (:math:`c_i + c_j = 2\bar c_{ij}`). The pair's signal speed for the
    timestep is :math:`v^{sig}_{ij}/2` (:math:`\bar c_{ij}` for receding pairs,
    as for the 1992 form).

    Parameters
    ----------
    alpha : float
        Default 1.
    beta : float
        Default 3 (as in SPHENIX).
    eps : float
        Regulariser of coincident particles, in units of h^2; default 0.01.
    """

    alpha: float = attrs.field(default=1.0, validator=non_negative)
    beta: float = attrs.field(default=3.0, validator=non_negative)
    eps: float = attrs.field(default=0.01, validator=non_negative)

    def pi(self, vr, r2, h_ij, rho_ij, c_ij):
        w = np.minimum(vr / np.sqrt(r2 + self.eps * h_ij * h_ij), 0.0)
        vsig = 2.0 * c_ij - self.beta * w
        return -0.5 * self.alpha * (vsig * w) / rho_ij, 0.5 * vsig


@attrs.define(frozen=True)
class MorrisMonaghanViscosity(Viscosity):
    r"""Morris & Monaghan (1997): an evolved per-particle :math:`\alpha`.

    .. math::
        \frac{d\alpha_i}{dt} = -\frac{(\alpha_i - \alpha_{min})\,\ell\, c_i}{h_i}
            + \max(-\nabla\cdot v_i, 0)\,(\alpha_{max} - \alpha_i)

    (the source with the factor :math:`\alpha_{max} - \alpha_i` of Rosswog
    et al. 2000, which bounds it). The pair term is the Monaghan (1992) form
    with :math:`\alpha_{ij} = \tfrac12(\alpha_i' + \alpha_j')` and
    :math:`\beta_{ij} = \beta_r\,\alpha_{ij}`, where
    :math:`\alpha_i' = \alpha_i` clipped to :math:`[\alpha_{min},
    \alpha_{max}]`, times the Balsara factor when ``balsara`` is set.
    Declares the evolved field ``alpha`` (from 1 unless the scene gives
    values) and the derived ``alpha_visc`` (:math:`\alpha_i'`).

    Parameters
    ----------
    alpha_min, alpha_max : float
        Defaults 0.1 and 2.
    ell : float
        Decay rate in units of c/h (default 0.2: an e-folding over five
        sound-crossing times of h).
    beta_ratio : float
        :math:`\beta_{ij}/\alpha_{ij}`, default 2.
    balsara : bool
        Multiply by the Balsara factor (default False).
    eps, eps_b : float
        Regularisers (0.01 h^2; the limiter's 1e-4).
    """

    fields: ClassVar[tuple] = (ALPHA, ALPHA_VISC)
    gradients: ClassVar[tuple] = ("div_v", "curl_v")

    alpha_min: float = attrs.field(default=0.1, validator=non_negative)
    alpha_max: float = attrs.field(default=2.0, validator=non_negative)
    ell: float = attrs.field(default=0.2, validator=positive)
    beta_ratio: float = attrs.field(default=2.0, validator=non_negative)
    balsara: bool = attrs.field(default=False, validator=boolean)
    eps: float = attrs.field(default=0.01, validator=non_negative)
    eps_b: float = attrs.field(default=1e-4, validator=positive)

    def __attrs_post_init__(self):
        if not self.alpha_min <= self.alpha_max:
            raise ParameterError(f"MorrisMonaghanViscosity: alpha_min = {self.alpha_min!r} > "
                                 f"alpha_max = {self.alpha_max!r}; expected alpha_min <= "
                                 "alpha_max")

    def update_fields(self, ev, fields):
        a = fields["alpha"]
        rate = -(a - self.alpha_min) * (self.ell * ev.cs / ev.h) \
            + np.maximum(-ev.div_v, 0.0) * (self.alpha_max - a)
        visc = np.clip(a, self.alpha_min, self.alpha_max)
        if self.balsara:
            visc = visc * balsara_factor(ev.div_v, ev.curl_v, ev.cs, ev.h, self.eps_b)
        return {"alpha": rate, "alpha_visc": visc}

    def pi(self, vr, r2, h_ij, rho_ij, c_ij, alpha_visc_i, alpha_visc_j):
        mu = np.minimum(h_ij * vr / (r2 + self.eps * h_ij * h_ij), 0.0)
        a = 0.5 * (alpha_visc_i + alpha_visc_j)
        q = (self.beta_ratio * a) * mu - a * c_ij
        return mu * q / rho_ij, c_ij - 0.6 * q


@attrs.define(frozen=True)
class CullenDehnenViscosity(Viscosity):
    r"""The simplified Cullen & Dehnen (2010) switch of SPHENIX (Borrow et al. 2022).

    A shock is detected ahead of it by the steepening of the compression,
    :math:`\dot D_i = d(\nabla\cdot v)_i/dt < 0`:

    .. math::
        S_i = \begin{cases} B_i H_i^2 \max(-\dot D_i, 0) & \nabla\cdot v_i < 0 \\
                            0 & \text{otherwise}\end{cases},\qquad
        \alpha_{loc,i} = \alpha_{max}\frac{S_i}{c_i^2 + S_i}

    with :math:`H_i` the kernel's support radius and :math:`B_i` the Balsara
    factor (:func:`balsara_factor`). SPHENIX sets :math:`\alpha_i =
    \alpha_{loc,i}` where that is larger and otherwise lets :math:`\alpha_i`
    decay towards it at the rate :math:`\ell c_i/H_i`, once per step, with
    :math:`\dot D_i` the difference of :math:`\nabla\cdot v_i` between steps.
    Here the same is written as rates, so that every integrator advances it
    and a resumed run carries it (two evolved fields):

    .. math::
        \frac{d\alpha_i}{dt} = \begin{cases}
            (\alpha_{loc,i} - \alpha_i)\, c_i/(r h_i) & \alpha_{loc,i} > \alpha_i\\
            (\alpha_{loc,i} - \alpha_i)\, \ell c_i/H_i & \text{otherwise}\end{cases},
        \qquad
        \frac{dD^{lag}_i}{dt} = \frac{\nabla\cdot v_i - D^{lag}_i}{\tau_i},\quad
        \dot D_i = \frac{\nabla\cdot v_i - D^{lag}_i}{\tau_i},\quad
        \tau_i = \lambda h_i/c_i

    (:math:`D^{lag}` follows the divergence with the lag :math:`\tau`, and the
    difference is its time derivative, exact for a steady ramp). The pair
    term reads :math:`\alpha'_i = B_i\max(\alpha_i, \alpha_{loc,i})` clipped to
    :math:`[\alpha_{min}, \alpha_{max}]` (the jump to :math:`\alpha_{loc}`
    acts at once) in Monaghan's (1997) signal-velocity form
    (:class:`SignalViscosity`) with :math:`\alpha_{ij} = \tfrac12(\alpha'_i +
    \alpha'_j)`. Fields: ``alpha`` and ``div_v_lag`` (evolved; alpha from 1
    unless the scene gives values), ``alpha_visc`` and ``div_v`` (derived).

    Parameters
    ----------
    alpha_min, alpha_max : float
        SPHENIX's 0 and 2.
    ell : float
        Decay rate in units of c/H: SPHENIX's ``viscosity_length`` 0.25.
    rise : float
        The rise time r in units of h/c (default 1).
    lag : float
        The lag lambda of the divergence in units of h/c (default 0.5).
    beta : float
        Of the signal velocity, 3 as in SPHENIX.
    eps, eps_b : float
        Regularisers (0.01 h^2; the limiter's 1e-4).
    """

    fields: ClassVar[tuple] = (ALPHA, DIV_V_LAG, ALPHA_VISC, DIV_V)
    gradients: ClassVar[tuple] = ("div_v", "curl_v")

    alpha_min: float = attrs.field(default=0.0, validator=non_negative)
    alpha_max: float = attrs.field(default=2.0, validator=non_negative)
    ell: float = attrs.field(default=0.25, validator=positive)
    rise: float = attrs.field(default=1.0, validator=positive)
    lag: float = attrs.field(default=0.5, validator=positive)
    beta: float = attrs.field(default=3.0, validator=non_negative)
    eps: float = attrs.field(default=0.01, validator=non_negative)
    eps_b: float = attrs.field(default=1e-4, validator=positive)

    def __attrs_post_init__(self):
        if not self.alpha_min <= self.alpha_max:
            raise ParameterError(f"CullenDehnenViscosity: alpha_min = {self.alpha_min!r} > "
                                 f"alpha_max = {self.alpha_max!r}; expected alpha_min <= "
                                 "alpha_max")

    def local_alpha(self, ev, fields):
        """:math:`(\\alpha_{loc}, B, \\dot D)` of every particle at stage ``ev``."""
        c, h, div = ev.cs, ev.h, ev.div_v
        ddiv = (div - fields["div_v_lag"]) * (c / (self.lag * h))
        b = balsara_factor(div, ev.curl_v, c, h, self.eps_b)
        H = ev.support * h
        s = np.where(div < 0.0, b * H * H * np.maximum(-ddiv, 0.0), 0.0)
        with np.errstate(invalid="ignore", divide="ignore"):
            loc = np.where(s > 0.0, self.alpha_max * s / (c * c + s), 0.0)
        return loc, b, ddiv

    def update_fields(self, ev, fields):
        a = fields["alpha"]
        loc, b, ddiv = self.local_alpha(ev, fields)
        c, h = ev.cs, ev.h
        rate = np.where(loc > a, (loc - a) * (c / (self.rise * h)),
                        (loc - a) * (self.ell * c / (ev.support * h)))
        visc = b * np.clip(np.maximum(a, loc), self.alpha_min, self.alpha_max)
        return {"alpha": rate, "div_v_lag": ddiv, "alpha_visc": visc,
                "div_v": np.asarray(ev.div_v, dtype=float)}

    def pi(self, vr, r2, h_ij, rho_ij, c_ij, alpha_visc_i, alpha_visc_j):
        w = np.minimum(vr / np.sqrt(r2 + self.eps * h_ij * h_ij), 0.0)
        vsig = 2.0 * c_ij - self.beta * w
        a = 0.5 * (alpha_visc_i + alpha_visc_j)
        return -0.5 * a * (vsig * w) / rho_ij, 0.5 * vsig


#: the artificial conduction coefficient
ALPHA_COND = Field("alpha_cond", "derived", default=0.0,
                   doc="artificial conduction coefficient alpha_c,i")


@attrs.define(frozen=True)
class SphenixViscosity(CullenDehnenViscosity):
    r"""SPHENIX's viscosity and conduction (Borrow et al. 2022), in simplified forms.

    The viscosity is :class:`CullenDehnenViscosity`'s. Artificial conduction
    (Price 2008) adds to the energy equation

    .. math::
        \frac{du_i}{dt} \mathrel{+}= \sum_j m_j\, \alpha^c_{ij}\, v^c_{ij}\,
            \frac{u_i - u_j}{\bar\rho_{ij}}\, \bar g_{ij},\qquad
        v^c_{ij} = \sqrt{|p_i - p_j|/\bar\rho_{ij}}

    (:math:`\bar g_{ij} < 0` the pair's kernel gradient along
    :math:`x_{ij}/r_{ij}`; each pair's exchange conserves energy exactly), with
    SPHENIX's shock limiter, which turns conduction off where the viscosity
    is on:

    .. math::
        \alpha^c_i = \alpha^c_{max}\,(1 - \alpha'_i/\alpha_{max})
            \text{ clipped to } [0, \alpha^c_{max}],\qquad
        \alpha^c_{ij} = \min(\alpha^c_i, \alpha^c_j)

    Simplified against SPHENIX: the limiter of a pair reads the larger
    :math:`\alpha'` of its two particles (SPHENIX limits each particle by the
    largest among all its neighbours'), and the coefficient is this limited
    constant (SPHENIX evolves it with a source from :math:`\nabla^2 u`); the
    conduction speed is Price's (2008) pressure form, which vanishes in
    pressure equilibrium. Declares, besides the fields of
    :class:`CullenDehnenViscosity`, the derived ``alpha_cond``
    (:math:`\alpha^c_i`).

    Parameters
    ----------
    alpha_c_max : float
        :math:`\alpha^c_{max}`, default 1. The others as
        :class:`CullenDehnenViscosity`.
    """

    fields: ClassVar[tuple] = CullenDehnenViscosity.fields + (ALPHA_COND,)
    conducts: ClassVar[bool] = True

    alpha_c_max: float = attrs.field(default=1.0, validator=non_negative)

    def update_fields(self, ev, fields):
        out = CullenDehnenViscosity.update_fields(self, ev, fields)
        share = out["alpha_visc"] / self.alpha_max if self.alpha_max > 0 else 0.0
        out["alpha_cond"] = np.clip(self.alpha_c_max * (1.0 - share), 0.0, self.alpha_c_max)
        return out

    def conduction(self, vr, r2, h_ij, rho_ij, c_ij, u_i, u_j, p_i, p_j, alpha_cond_i,
                   alpha_cond_j):
        vc = np.sqrt(np.abs(p_i - p_j) / rho_ij)
        return np.minimum(alpha_cond_i, alpha_cond_j) * vc * (u_i - u_j) / rho_ij


# ---------------------------------------------------------------- schemes
#: scheme name -> factory(alpha, beta) -> Viscosity
SCHEMES: dict[str, Callable] = {}


def register_scheme(name: str, factory: Callable | None = None):
    """Register ``factory(alpha, beta) -> Viscosity`` under ``name`` (usable as
    a decorator); ``alpha`` and ``beta`` are the scene's parameters, which a
    switch may ignore. A name registered twice is an error."""
    if not (isinstance(name, str) and name.strip() == name and name):
        raise ParameterError(f"register_scheme: name = {name!r}; expected a non-empty "
                             "string without surrounding spaces")

    def add(f):
        if not callable(f):
            raise ParameterError(f"register_scheme({name!r}): {f!r} is not callable; "
                                 "expected factory(alpha, beta) -> Viscosity")
        if name in SCHEMES and SCHEMES[name] is not f:
            raise ParameterError(f"register_scheme: the scheme {name!r} is already "
                                 f"registered ({SCHEMES[name]!r})")
        SCHEMES[name] = f
        return f

    return add if factory is None else add(factory)


def scheme_viscosity(name: str, alpha: float = 1.0, beta: float = 2.0) -> Viscosity:
    """The viscosity of scheme ``name`` (see the module docstring), built with
    the scene's ``alpha`` and ``beta`` where the scheme takes them."""
    if name not in SCHEMES:
        raise ParameterError(f"scheme = {name!r} is not known{did_you_mean(str(name), SCHEMES)}"
                             f"; expected one of {', '.join(SCHEMES)} (or a name added by "
                             "register_scheme in a module given to --import)")
    visc = SCHEMES[name](alpha, beta)
    if not isinstance(visc, Viscosity):
        raise ParameterError(f"scheme {name!r} built {visc!r}; expected a Viscosity")
    return visc


#: the recommended scheme of the 2D and 3D test scenes (see the module docstring)
RECOMMENDED = "cullen-dehnen"


def scheme_param(default: str = "monaghan"):
    """The scenes' ``scheme`` parameter (default ``"monaghan"``, the constant
    coefficients; the 2D and 3D test scenes pass :data:`RECOMMENDED`)."""
    from .scenarios import Param
    return Param(default, "", "artificial viscosity scheme: monaghan (constant alpha, "
                 "beta), balsara, signal (Monaghan 1997), morris-monaghan, cullen-dehnen "
                 "(SPHENIX's form), sphenix (the same with artificial conduction), or a name a module given to --import registers; alpha "
                 "and beta apply to monaghan, balsara and signal")


register_scheme("monaghan", lambda alpha, beta: MonaghanViscosity(alpha=alpha, beta=beta))
register_scheme("balsara", lambda alpha, beta: BalsaraViscosity(alpha=alpha, beta=beta))
register_scheme("signal", lambda alpha, beta: SignalViscosity(alpha=alpha))
register_scheme("morris-monaghan", lambda alpha, beta: MorrisMonaghanViscosity())
register_scheme("cullen-dehnen", lambda alpha, beta: CullenDehnenViscosity())
register_scheme("sphenix", lambda alpha, beta: SphenixViscosity())
