"""The pure helpers of benchmarks/bench_pysph_hydro.py (no PySPH needed): PySPH's
outputs, saved as plain arrays, read into sphkit's frames, and the scenes' measures
taken on such frames."""
import importlib.util
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def bench():
    spec = importlib.util.spec_from_file_location(
        "bench_pysph_hydro", ROOT / "benchmarks" / "bench_pysph_hydro.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _output(i, x, y, vx, vy, e, tag):
    n = len(x)
    return {f"{i}__fluid__x": np.asarray(x, float), f"{i}__fluid__y": np.asarray(y, float),
            f"{i}__fluid__u": np.asarray(vx, float), f"{i}__fluid__v": np.asarray(vy, float),
            f"{i}__fluid__e": np.asarray(e, float), f"{i}__fluid__m": np.full(n, 0.5),
            f"{i}__fluid__rho": np.full(n, 2.0), f"{i}__fluid__h": np.full(n, 0.1),
            f"{i}__fluid__tag": np.asarray(tag)}


def test_pysph_outputs_become_sphkit_frames_without_ghosts(bench):
    data = {"t": np.array([0.0, 0.25]), "count": np.array([0, 25]),
            **_output(0, [0.1, 0.2, 0.3], [1.0, 2.0, 3.0], [5.0, 6.0, 7.0], [8.0, 9.0, 10.0],
                      [0.1, 0.2, 0.3], [0, 0, 1]),
            **_output(1, [0.4, 0.5, 0.6], [4.0, 5.0, 6.0], [1.5, 2.5, 3.5], [-1.0, -2.0, -3.0],
                      [0.4, 0.5, 0.6], [0, 1, 0])}
    times, counts, frames = bench.pysph_frames(data, dim=2)
    assert times == [0.0, 0.25] and counts == [0, 25]
    f0, f1 = frames
    # PySPH's u, v are the velocity, its e the internal energy (sphkit's u); the
    # ghost (tag 1) is left out
    np.testing.assert_array_equal(f0["x"], [[0.1, 1.0], [0.2, 2.0]])
    np.testing.assert_array_equal(f0["v"], [[5.0, 8.0], [6.0, 9.0]])
    np.testing.assert_array_equal(f0["u"], [0.1, 0.2])
    np.testing.assert_array_equal(f1["x"], [[0.4, 4.0], [0.6, 6.0]])
    np.testing.assert_array_equal(f1["v"], [[1.5, -1.0], [3.5, -3.0]])
    assert f1["m"].sum() == 1.0 and f1["rho"].tolist() == [2.0, 2.0]


def test_a_1d_output_keeps_only_x_and_u(bench):
    data = {"t": np.array([1.0]), "count": np.array([640]),
            "0__fluid__x": np.array([0.25, 0.75]), "0__fluid__u": np.array([1e-3, -1e-3]),
            "0__fluid__e": np.array([0.9, 0.9]), "0__fluid__m": np.array([0.5, 0.5]),
            "0__fluid__rho": np.array([1.0, 1.0])}
    _, _, (f,) = bench.pysph_frames(data, dim=1)
    assert f["x"].shape == (2, 1) and f["v"].shape == (2, 1)
    assert f["v"][:, 0].tolist() == [1e-3, -1e-3]
    assert np.isnan(f["h"]).all()          # not in the output: NaN, not made up


def test_the_wave_measure_on_frames_is_the_scene_check(bench):
    """Half the velocity mode left after one period (e^{ikt} = 1): 0.5, no lag."""
    from sphkit.scenarios import get_scenario

    params = get_scenario("acoustic-wave").resolve({"n": 64})
    x = (np.arange(64) + 0.5) / 64
    v = 1e-3 * np.sin(2 * np.pi * x)
    frame = {"x": x[:, None], "v": v[:, None]}
    out = bench.measure_acoustic(params, [0.0, 1.0],
                                 [frame, {"x": x[:, None], "v": 0.5 * v[:, None]}])
    assert out["amplitude"] == pytest.approx(0.5, rel=1e-12)
    assert out["phase"] == pytest.approx(0.0, abs=1e-12)


def test_the_kh_measure_reads_the_seed_and_a_growth_at_the_linear_rate(bench):
    """A seed growing as 0.01 e^{sigma t} is fitted at exactly the linear rate."""
    from sphkit.scenarios import get_scenario

    scene = get_scenario("kelvin-helmholtz")
    params = scene.resolve({"n": 32})
    p = scene.initial_particles(params)
    sigma = scene.growth_rate(params)
    times = [0.05 * i for i in range(31)]
    frames = [{"x": p.x, "v": p.v * [1.0, np.exp(sigma * t)], "m": p.m, "rho": p.rho}
              for t in times]
    out = bench.measure_kh(params, times, frames)
    assert out["amplitudes"][0][1] == pytest.approx(0.01, rel=1e-3)   # the seed
    assert out["growth_ratio"] == pytest.approx(1.0, rel=1e-9)
    assert out["window"][0] == pytest.approx(0.25)
    assert out["m_min_seed"] == pytest.approx(1.0, rel=1e-3)


def test_output_times_are_snapped_to_the_requested_ones(bench):
    """PySPH's running sum of steps lands a hair below an asked time; the KH fit
    starts at t >= 0.25, so 0.2499999999999918 must count as 0.25."""
    got = bench.snap_times([0.0, 0.2499999999999918, 0.3000000000000001, 0.31],
                           [0.0, 0.25, 0.3])
    assert got == [0.0, 0.25, 0.3, 0.31]
