"""The shock tubes' cases for ``sphkit check`` (entry point ``sphkit.stability``)."""
from __future__ import annotations

from sphkit.stability import Case


def cases():
    """Toro's five tests, Toro 5 run past the time its waves leave the tube,
    Noh's planar implosion, the Sedov-Taylor blast with and without viscosity,
    every integrator on Toro's blast (pressure ratio
    1e5), the stiff Tait pulse, two materials in pressure equilibrium, and the
    standard tests of a scheme (the Gresho vortex, a sound wave, Noh's 2D and 3D
    implosions, the square, Kelvin-Helmholtz)."""
    out = [
        Case("toro1-sod", "sod", {}, "ok", "Sod: density ratio 8, pressure ratio 10",
             fast=True),
        Case("toro2-near-vacuum", "sod", {"preset": "toro2"}, "ok",
             "two rarefactions moving apart at +-2: a near-vacuum middle"),
        Case("toro3-blast", "sod", {"preset": "toro3"}, "ok",
             "left blast wave, pressure ratio 1e5"),
        Case("toro4-blast", "sod", {"preset": "toro4"}, "ok",
             "right blast wave, pressure ratio 1e4"),
        Case("toro5", "sod", {"preset": "toro5"}, "ok",
             "two colliding blast waves with bulk flow v = 19.6 on Sod's half-metre tube: "
             "the open ends feed the inflow"),
        Case("toro5-past-ends", "sod", {"preset": "toro5", "n_left": 80, "t_end": 0.045},
             "suspect", "the same run on until the right shock has left the tube; must not "
             "be ok", fast=True),
        Case("noh-planar", "sod", {"preset": "noh"}, "suspect",
             "Noh's implosion, Mach 775 streams into a wall: SPH without artificial "
             "conduction heats the wall (0.45 of the density range off between the waves "
             "at every resolution) and puts the shocks ahead; must not be ok"),
    ]
    out += [
        Case("sedov-2d", "sedov", {}, "ok",
             "Sedov-Taylor blast, 64 x 64 particles, pressure ratio 1e6: the shock where "
             "the similarity solution puts it"),
        Case("sedov-2d-inviscid", "sedov", {"n": 32, "alpha": 0.0, "beta": 0.0}, "suspect",
             "the same without artificial viscosity: the gas streams through itself, no "
             "shock; must not be ok"),
        Case("sedov-3d", "sedov", {"dim": 3, "n": 32}, "suspect",
             "the spherical blast on 32^3 (individual time steps): the shock within 0.6 h0 "
             "of the similarity solution's radius, but its density peak 0.24 of the jump "
             "(the check asks 1/3; 48^3 reaches 0.30 at its first output); must not be ok"),
    ]
    expect = {"leapfrog": "ok", "rk4": "ok", "heun": "ok", "euler": "suspect",
              "solve_ivp": "failed"}
    for integ, verdict in expect.items():
        out.append(Case(f"toro3-{integ}", "sod",
                        {"preset": "toro3", "n_left": 120, "integrator": integ}, verdict,
                        f"Toro 3 at n_left = 120 with {integ}, adaptive step",
                        fast=integ == "euler"))
    out += [
        Case("tait-pulse", "tait-pulse", {}, "ok",
             "stiff EOS: an acoustic pulse in Tait water, c0 = 1480 m/s sets the step",
             fast=True),
        Case("tait-pulse-dt-10x", "tait-pulse", {"dt": 7.5e-6}, "suspect",
             "the same with a fixed step 10x the Courant step: it blows up; must not be ok"),
        Case("tait-pulse-euler", "tait-pulse", {"integrator": "euler"}, "suspect",
             "the same with forward Euler: 3.4x the leapfrog's error"),
        Case("slab-iron-granite", "material-slab", {}, "suspect",
             "iron between granite at 10 GPa (density contrast 2.38), at rest, 10 sound "
             "crossings: the boundary holds, the pressure across it does not; must not be ok"),
    ]
    # the standard tests of a scheme: today's constant viscosity must not pass them
    out += [
        Case("gresho-64", "gresho", {"scheme": "monaghan"}, "suspect",
             "Gresho-Chan vortex at 64^2, constant alpha = 1: L1(v_phi) 0.159 against a "
             "modern scheme's 0.04; must not be ok"),
        Case("acoustic-wave", "acoustic-wave", {}, "suspect",
             "a sound wave over 10 periods, constant alpha = 1: 0.467 of its amplitude left; "
             "must not be ok", fast=True),
        Case("acoustic-wave-inviscid", "acoustic-wave", {"alpha": 0.0, "beta": 0.0}, "ok",
             "the same without viscosity: the amplitude kept to 5e-4", fast=True),
        Case("noh-cylindrical", "noh", {"scheme": "monaghan"}, "suspect",
             "Noh's cylindrical implosion, 100 across: plateau 6.6 % below 16 (wall "
             "heating); must not be ok"),
        Case("noh-spherical", "noh", {"dim": 3, "scheme": "monaghan"}, "suspect",
             "Noh's spherical implosion on a 32^3 lattice: plateau 67 % below 64; must not "
             "be ok"),
        Case("square", "square", {"scheme": "monaghan"}, "suspect",
             "a square of density 4 in pressure equilibrium, 64^2 outside: its corners round "
             "(surface tension of the pressure blip); must not be ok"),
        Case("kelvin-helmholtz-64", "kelvin-helmholtz", {"n": 64, "scheme": "monaghan"},
             "suspect",
             "McNally et al.'s smooth Kelvin-Helmholtz set-up at 64^2 (quintic spline), "
             "constant alpha = 1: the viscosity on the shear damps the mode (to 0.37 of the "
             "seed; -0.11 of the linear rate 2.83, where the switches reach 0.8); must not "
             "be ok"),
    ]
    # the same scenes on their default, the recommended switch (cullen-dehnen)
    out += [
        Case("gresho-64-switch", "gresho", {}, "suspect",
             "the vortex at 64^2 with the recommended switch: L1(v_phi) 0.112, 30 % below "
             "constant alpha's, still over 0.04; must not be ok"),
        Case("kelvin-helmholtz-64-switch", "kelvin-helmholtz", {"n": 64}, "ok",
             "McNally et al.'s layers at 64^2 with the recommended switch: the mode grows "
             "within 20 % of the linear rate"),
    ]
    return out
