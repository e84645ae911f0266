"""The run loop (sphkit.loop): its arguments are refused before any work, and
its counters live in one RunState that a checkpoint saves whole."""
from __future__ import annotations

import numpy as np
import pytest

from sphkit import ParameterError, get_scenario
from sphkit.runstate import RunState


def _sim():
    sc = get_scenario("sod")
    return sc.build(sc.resolve({"n_left": 80}))


@pytest.mark.parametrize("kwargs, match", [
    ({"t_end": "0.1"}, r"t_end = '0.1'; expected a number"),
    ({"t_end": True}, r"t_end = True; expected a number"),
    ({"t_end": float("nan")}, r"t_end = nan; expected a finite number"),
    ({"t_end": -1.0}, r"expected a finite time > t = 0"),
    ({"t_end": 0.1, "output_times": "0.05"}, r"output_times = '0.05'; expected a sequence"),
    ({"t_end": 0.1, "output_times": [0.05, "x"]}, r"output time = 'x'; expected a number"),
    ({"t_end": 0.1, "output_times": [0.2]}, r"output times \[0.2\] lie outside"),
    ({"t_end": 0.1, "checkpoint": "ck.npz", "checkpoint_every": 2.5},
     r"checkpoint_every = 2.5; expected an integer >= 1"),
    ({"t_end": 0.1, "checkpoint": "ck.npz", "checkpoint_every": 0},
     r"checkpoint_every = 0; expected an integer >= 1"),
    ({"t_end": 0.1, "checkpoint_minutes": 1.0}, r"needs a checkpoint path"),
    ({"t_end": 0.1, "checkpoint": "ck.npz", "checkpoint_minutes": "5"},
     r"checkpoint_minutes = '5'; expected a number"),
])
def test_run_arguments_are_refused_before_work(tmp_path, monkeypatch, kwargs, match):
    monkeypatch.chdir(tmp_path)
    sim = _sim()
    with pytest.raises(ParameterError, match=match):
        sim.run(**kwargs)
    assert sim.rhs_evals == 0 and sim.steps == 0            # nothing was evaluated
    assert not list(tmp_path.iterdir())                     # nothing was written


def test_counters_are_one_run_state():
    sim = _sim()
    report = sim.run(0.05)
    st = sim.state
    assert isinstance(st, RunState)
    assert (st.steps, st.rhs_evals) == (report.steps, report.rhs_evals) == \
        (sim.steps, sim.rhs_evals)
    assert sum(st.binding.values()) == st.steps == report.steps
    assert report.dt_min == st.dt_min <= st.dt_max == report.dt_max
    back = RunState.from_dict(st.since(0, 0))
    assert back == st
    fresh = RunState.from_dict(RunState().since(0, 0))
    assert fresh.dt_min == np.inf
