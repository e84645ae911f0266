"""The compiled adaptive-h loop (sphkit._fast) against the numpy reference."""
from __future__ import annotations

import numpy as np
import pytest

from sphkit import KERNELS, ParameterError, get_kernel
from sphkit.kernels import CubicSpline
from sphkit.smoothing import AdaptiveH

pytest.importorskip("numba")

SEED = 20261213


@pytest.mark.parametrize("dim", [1, 2, 3])
@pytest.mark.parametrize("name", sorted(KERNELS))
def test_numba_matches_numpy(name, dim):
    """Same h, rho, omega, failures and pairs to round-off, from a poor first guess."""
    rng = np.random.default_rng(SEED + dim)
    n = {1: 400, 2: 900, 3: 1500}[dim]
    x = rng.random((n, dim))**1.5          # a density gradient
    m = rng.uniform(0.5, 1.5, n) / n
    h = np.full(n, 1.7 * n**(-1.0 / dim))
    kernel = get_kernel(name, dim)
    a = AdaptiveH(engine="numpy").density(kernel, x, m, h)
    b = AdaptiveH(engine="numba").density(kernel, x, m, h)
    msg = f"kernel {name} {dim}D seed {SEED + dim}"
    np.testing.assert_allclose(b.h, a.h, rtol=1e-11, err_msg=msg)
    np.testing.assert_allclose(b.rho, a.rho, rtol=1e-11, err_msg=msg)
    np.testing.assert_allclose(b.omega, a.omega, rtol=1e-11, err_msg=msg)
    np.testing.assert_array_equal(b.failed, a.failed, err_msg=msg)
    assert len(b.pairs) == len(a.pairs), msg


def test_numba_isolated_particle_is_reported_not_nan():
    """A particle with no neighbours inside h_max is listed as failed, with finite values."""
    rng = np.random.default_rng(SEED)
    x = np.vstack([rng.random((300, 3)), [[50.0, 50.0, 50.0]]])
    n = len(x)
    m = np.full(n, 1.0 / n)
    h = np.full(n, 0.1)
    res = AdaptiveH(engine="numba", h_max=0.5).density(CubicSpline(3), x, m, h)
    assert n - 1 in res.failed
    assert np.all(np.isfinite(res.rho)) and np.all(np.isfinite(res.h))
    assert res.h[-1] <= 0.5


def test_numba_engine_refuses_custom_kernels():
    class MyCubic(CubicSpline):
        name = ""  # not registered

    with pytest.raises(ParameterError, match="built-in kernels"):
        AdaptiveH(engine="numba").density(MyCubic(1), np.linspace(0, 1, 20)[:, None],
                                          np.full(20, 0.05), np.full(20, 0.06))


def test_engine_name_is_checked():
    with pytest.raises(ParameterError, match="engine"):
        AdaptiveH(engine="cuda")
