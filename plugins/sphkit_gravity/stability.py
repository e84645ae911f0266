"""The planets' cases for ``sphkit check`` (entry point ``sphkit.stability``)."""
from __future__ import annotations

from sphkit.stability import Case


def cases():
    """Close encounters (a head-on impact far faster than any sound speed, a fast
    off-centre impact) and Evrard's collapse."""
    return [
        Case("planet-impact-100vesc", "planet-collision",
             {"n": 50, "b": 0.0, "v_contact": 100.0, "t_end": 1.0}, "ok",
             "50 + 50 particles head-on at 100 v_esc: must collide, not pass through",
             fast=True),
        Case("evrard-collapse", "evrard", {}, "ok",
             "Evrard's collapse, 968 particles: self-gravity, a bounce shock, energy to 1e-2"),
        Case("planet-impact-3vesc", "planet-collision",
             {"n": 150, "b": 0.3, "v_contact": 3.0, "t_end": 4.0}, "ok",
             "150 + 150 particles at 3 v_esc, b = 0.3: shocks, ejecta, energy to 1e-3"),
    ]
