"""The shock tubes' cases for ``sphkit check`` (entry point ``sphkit.stability``)."""
from __future__ import annotations

from sphkit.stability import Case


def cases():
    """Toro's five tests, a bulk-flow test on a tube too short for it, every
    integrator on Toro's blast (pressure ratio 1e5), and the stiff Tait pulse."""
    out = [
        Case("toro1-sod", "sod", {}, "ok", "Sod: density ratio 8, pressure ratio 10",
             fast=True),
        Case("toro2-near-vacuum", "sod", {"preset": "toro2"}, "ok",
             "two rarefactions moving apart at +-2: a near-vacuum middle"),
        Case("toro3-blast", "sod", {"preset": "toro3"}, "ok",
             "left blast wave, pressure ratio 1e5"),
        Case("toro4-blast", "sod", {"preset": "toro4"}, "ok",
             "right blast wave, pressure ratio 1e4"),
        Case("toro5-long-tube", "sod", {"preset": "toro5", "x_min": -1.5, "x_max": 1.5}, "ok",
             "two colliding blast waves with bulk flow v = 19.6, on a tube long enough"),
        Case("toro5-short-tube", "sod", {"preset": "toro5"}, "suspect",
             "the same on Sod's half-metre tube: the left gas runs out of it; must not be ok"),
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
    ]
    return out
