"""sphkit._permute: the compiled reorderings are numpy's fancy indexing, to the bit."""
import numpy as np
import pytest

pytest.importorskip("numba")

from sphkit._permute import gather, inverse, scatter  # noqa: E402

SEED = 31


@pytest.mark.parametrize("shape", [(1000, 3), (1000, 1), (1000, 2), (1000,), (0, 3)])
def test_gather_and_scatter_are_numpy_indexing(shape):
    print(f"seed = {SEED}")
    rng = np.random.default_rng(SEED)
    a = rng.normal(size=shape)
    order = rng.permutation(shape[0])
    inv = inverse(order)
    assert np.array_equal(order[inv], np.arange(shape[0]))
    g = gather(a, order, inv)
    assert g.flags["C_CONTIGUOUS"] and g.dtype == a.dtype
    assert np.array_equal(g, a[order])
    s = scatter(g, order)
    assert np.array_equal(s, a)                  # back in place
    expected = np.empty_like(a)
    expected[order] = a
    assert np.array_equal(scatter(a, order), expected)


def test_gather_converts_and_leaves_the_input():
    rng = np.random.default_rng(SEED)
    a = rng.integers(-5, 5, size=(50, 3)).astype(np.float32)
    a_f = np.asfortranarray(a)                   # not C-contiguous
    a_f.setflags(write=False)
    order = rng.permutation(50)
    g = gather(a_f, order, inverse(order), float)
    assert g.dtype == np.float64 and np.array_equal(g, a[order].astype(float))
    assert np.array_equal(a_f, a)


def test_read_only_rows_reach_the_compiled_loop():
    """A read-only float64 C array is not copied before the loop (unlike the
    converted case above): the loop must take it as it is."""
    rng = np.random.default_rng(SEED)
    a = rng.normal(size=(200, 3))
    a.setflags(write=False)
    order = rng.permutation(200)
    assert np.array_equal(gather(a, order, inverse(order)), a[order])
    expected = np.empty_like(a)
    expected[order] = a
    assert np.array_equal(scatter(a, order), expected)


def test_a_wrong_length_is_numpys_error():
    order = np.arange(4)
    with pytest.raises(IndexError):
        gather(np.zeros((3, 3)), order, inverse(order))
