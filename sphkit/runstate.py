"""The run's counters: what the loop's bookkeeping holds and a checkpoint saves.

:class:`RunState` is one plain object of numbers, so that a checkpoint
serialises it whole (:meth:`RunState.to_dict` / :meth:`RunState.from_dict`)
instead of reaching into the :class:`~sphkit.simulation.Simulation`.
"""
from __future__ import annotations

import attrs
import numpy as np

__all__ = ["RunState"]


@attrs.define
class RunState:
    """Counters of a simulation since it was built (or resumed).

    Attributes
    ----------
    steps, rhs_evals : int
        Steps taken and right-hand sides evaluated.
    binding : dict
        Timestep constraint name -> number of steps it set.
    dt_min, dt_max : float
        The range of the steps asked for (a step cut short to land on an
        output time says nothing about stability and is not counted).
    h_failures : int
        Particles whose smoothing-length iteration did not converge, summed
        over evaluations.
    fixed_over : float
        How far a fixed step exceeded the timestep policy's step, at most.
    """

    steps: int = 0
    rhs_evals: int = 0
    binding: dict = attrs.field(factory=dict)
    dt_min: float = np.inf
    dt_max: float = 0.0
    h_failures: int = 0
    fixed_over: float = 0.0

    def record_step(self, dt_asked: float, constraint: str, steps: int = 1) -> None:
        """Count ``steps`` steps whose size ``dt_asked`` was set by ``constraint``."""
        self.steps += steps
        self.binding[constraint] = self.binding.get(constraint, 0) + steps
        self.dt_min = min(self.dt_min, dt_asked)
        self.dt_max = max(self.dt_max, dt_asked)

    def since(self, steps0: int, evals0: int) -> dict:
        """JSON-ready, with steps and evaluations counted from ``steps0`` and
        ``evals0`` (a resumed run starts its own counts at the checkpoint's)."""
        d = attrs.asdict(self)
        d["steps"] -= steps0
        d["rhs_evals"] -= evals0
        d["binding"] = dict(self.binding)
        d["dt_min"] = None if not np.isfinite(self.dt_min) else self.dt_min
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "RunState":
        d = dict(d)
        d["dt_min"] = np.inf if d.get("dt_min") is None else float(d["dt_min"])
        return cls(**d)
