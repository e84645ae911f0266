"""Initial-condition helpers (sphkit.ics): counts, spacing, bounds, seeds."""
from __future__ import annotations

import numpy as np
import pytest

from sphkit import ics
from sphkit.errors import ParameterError


@pytest.mark.parametrize("n", [1, 2, 7, 33, 64])
def test_lattice_axis_spacing_and_box(n):
    g = ics.lattice_axis(n, 1.0 / n, lo=-0.5)
    assert g.shape == (n,)
    np.testing.assert_allclose(np.diff(g), 1.0 / n, rtol=1e-12)
    assert g[0] > -0.5 and g[-1] < 0.5
    np.testing.assert_allclose(g[0] + 0.5, 0.5 / n, rtol=1e-12)   # half a cell from the wall
    np.testing.assert_allclose(g + g[::-1], 0.0, atol=1e-15)       # symmetric box


def test_lattice_axis_symmetric_about_zero_without_a_point_at_zero():
    g = ics.lattice_axis(10, 0.3, start=-5)
    np.testing.assert_allclose(g, 0.3 * (np.arange(-5, 5) + 0.5), rtol=0, atol=1e-15)
    assert not np.any(g == 0.0)


@pytest.mark.parametrize("n, lo, hi", [(5, -1.0, 1.0), (16, 0.0, 3.0), (3, 2.0, 2.5)])
def test_box_axis(n, lo, hi):
    g = ics.box_axis(n, lo, hi)
    np.testing.assert_allclose(np.diff(g), (hi - lo) / n, rtol=1e-12)
    np.testing.assert_allclose([g[0] - lo, hi - g[-1]], 0.5 * (hi - lo) / n, rtol=1e-12)


@pytest.mark.parametrize("dim", [1, 2, 3])
def test_cubic_lattice_counts_order_and_neighbours(dim):
    n = 6
    x = ics.cubic_lattice(ics.box_axis(n, 0.0, 1.0), dim)
    assert x.shape == (n ** dim, dim) and x.flags.c_contiguous
    assert len(np.unique(x, axis=0)) == n ** dim                    # no point twice
    assert np.all((x > 0) & (x < 1))
    np.testing.assert_allclose(x[1, -1] - x[0, -1], 1.0 / n)          # last axis fastest
    # every interior point has 2 dim nearest neighbours at one spacing
    d = np.linalg.norm(x[:, None, :] - x[None, :, :], axis=-1)
    nearest = np.sort(d, axis=1)[:, 1]
    np.testing.assert_allclose(nearest, 1.0 / n, rtol=1e-12)
    interior = np.all((x > 1.5 / n) & (x < 1 - 1.5 / n), axis=1)
    counts = np.sum(np.isclose(d, 1.0 / n, rtol=1e-9), axis=1)
    assert np.all(counts[interior] == 2 * dim)


def test_cubic_lattice_per_axis():
    x = ics.cubic_lattice([np.array([0.0, 1.0]), np.array([5.0, 6.0, 7.0])])
    assert x.tolist() == [[0, 5], [0, 6], [0, 7], [1, 5], [1, 6], [1, 7]]


@pytest.mark.parametrize("n_target", [50, 100, 1000, 5000, 20_000])
def test_lattice_sphere_count_spacing_and_radius(n_target):
    x, a = ics.lattice_sphere(n_target)
    r = np.linalg.norm(x, axis=1)
    assert np.all(r < 1.0)
    # the surface cuts cells: the count is off by a surface term, ~ n^(2/3)
    assert abs(len(x) / n_target - 1) < 0.7 * n_target ** (-1 / 3)
    np.testing.assert_allclose(a, (4 * np.pi / 3 / n_target) ** (1 / 3))
    np.testing.assert_allclose(np.abs(x[0] - x[1]).max(), a, rtol=1e-12)
    assert r.min() > 0.4 * a                                  # nothing at the centre
    np.testing.assert_allclose(x.mean(axis=0), 0.0, atol=1e-12)  # symmetric cut
    # the points fill the sphere: the outermost is within one cell diagonal of the surface
    assert r.max() > 1.0 - np.sqrt(3) * a


def test_lattice_sphere_radius_scales():
    x1, a1 = ics.lattice_sphere(500)
    x2, a2 = ics.lattice_sphere(500, radius=2.0)
    assert len(x1) == len(x2)
    np.testing.assert_allclose(a2, 2 * a1)
    np.testing.assert_allclose(x2, 2 * x1, rtol=1e-12)


@pytest.mark.parametrize("lattice, vcell", [("hcp", 1 / np.sqrt(2)), ("cubic", 1.0)])
def test_lattice_points(lattice, vcell):
    pts, v = ics.lattice_points(300, lattice)
    assert v == vcell and len(pts) >= 300
    r = np.linalg.norm(pts, axis=1)
    assert np.all(np.diff(r) >= 0)                             # sorted by radius
    inner = pts[:300]
    d = np.linalg.norm(inner[:, None] - inner[None], axis=-1)
    np.fill_diagonal(d, np.inf)
    np.testing.assert_allclose(d.min(), 1.0, rtol=1e-12)       # unit spacing
    # the number density is one per cell volume: n points fill 4/3 pi r^3 = n vcell
    r300 = r[299]
    assert abs(4 / 3 * np.pi * r300 ** 3 / (300 * vcell) - 1) < 0.15
    if lattice == "hcp":   # close packing: 12 nearest neighbours around the centre
        assert np.sum(np.isclose(d[0], 1.0)) == 12


def test_lattice_points_unknown_lattice():
    with pytest.raises(ParameterError, match=r"lattice = 'hpc' \(did you mean 'hcp'\?\); "
                                             r"expected 'hcp' or 'cubic'"):
        ics.lattice_points(10, "hpc")


def test_jitter_seeded():
    seed = 20240602
    print("seed", seed)
    x = ics.cubic_lattice(ics.box_axis(10, 0.0, 1.0), 3)
    a = ics.jitter(x, 0.01, seed)
    b = ics.jitter(x, 0.01, seed)
    c = ics.jitter(x, 0.01, seed + 1)
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    d = (a - x).ravel()
    assert abs(d.std() / 0.01 - 1) < 0.05 and abs(d.mean()) < 0.002
    assert np.array_equal(ics.jitter(x, 0.0, seed), x)
    np.testing.assert_array_equal(x, ics.cubic_lattice(ics.box_axis(10, 0.0, 1.0), 3))  # x kept
    rng = np.random.default_rng(seed)
    assert np.array_equal(ics.jitter(x, 0.01, rng), a)


def test_stretched_sphere_follows_the_mass_profile():
    x, _ = ics.lattice_sphere(4000)
    y, r = ics.stretched_sphere(x, np.sqrt)                   # Evrard: M(<r) = r^2
    n = len(y)
    ry = np.linalg.norm(y, axis=1)
    np.testing.assert_allclose(ry, r, rtol=1e-12)
    # directions kept
    np.testing.assert_allclose(y / ry[:, None], x / np.linalg.norm(x, axis=1)[:, None],
                               rtol=1e-12, atol=1e-14)
    # the enclosed fraction at each particle's radius is its rank + 1/2 over n
    order = np.argsort(ry)
    np.testing.assert_allclose(ry[order] ** 2, (np.arange(n) + 0.5) / n, rtol=1e-12)
    # the rank in radius is kept
    assert np.array_equal(np.argsort(np.linalg.norm(x, axis=1), kind="stable"),
                          np.argsort(ry, kind="stable"))


@pytest.mark.parametrize("call, match", [
    (lambda: ics.lattice_axis(2.5, 0.1), r"n = 2\.5; expected an integer >= 1"),
    (lambda: ics.lattice_axis(3, -0.1), r"spacing = -0\.1; expected > 0"),
    (lambda: ics.box_axis(3, 1.0, 0.5), r"hi = 0\.5; expected > 1\.0"),
    (lambda: ics.lattice_sphere(0), r"n_target = 0; expected an integer >= 1"),
    (lambda: ics.lattice_sphere(100, radius=float("nan")), r"radius = nan"),
    (lambda: ics.jitter(np.zeros((2, 3)), -1.0, 0), r"scale = -1\.0; expected >= 0"),
])
def test_bad_arguments(call, match):
    with pytest.raises(ParameterError, match=match):
        call()


NAN = float("nan")


@pytest.mark.parametrize("call, match", [
    (lambda: ics.lattice_points(0), r"lattice_points: n = 0; expected an integer >= 1"),
    (lambda: ics.lattice_points(-5), r"lattice_points: n = -5; expected an integer >= 1"),
    (lambda: ics.lattice_points(2.5), r"lattice_points: n = 2\.5; expected an integer"),
    (lambda: ics.lattice_points(NAN), r"lattice_points: n = nan; expected an integer"),
    (lambda: ics.lattice_points("10"), r"lattice_points: n = '10'; expected an integer"),
    (lambda: ics.lattice_sphere(1), r"lattice_sphere: n_target = 1 leaves no lattice point "
                                    r"inside the sphere; expected an integer >= 3"),
    (lambda: ics.lattice_sphere(2), r"n_target = 2 leaves no lattice point"),
    (lambda: ics.lattice_axis(3, 0.1, start=0.5), r"lattice_axis: start = 0\.5; expected an "
                                                  r"integer"),
    (lambda: ics.lattice_axis(3, 0.1, start="a"), r"lattice_axis: start = 'a'; expected an "
                                                  r"integer"),
    (lambda: ics.lattice_axis(3, 0.1, lo=NAN), r"lattice_axis: lo = nan; expected a finite"),
    (lambda: ics.lattice_axis(3, 0.1, lo="1"), r"lattice_axis: lo = '1'; expected a number"),
    (lambda: ics.cubic_lattice([np.arange(2.0)] * 4), r"cubic_lattice: 4 axes; expected 1, 2 "
                                                      r"or 3"),
    (lambda: ics.cubic_lattice([np.arange(2.0)] * 2, dim=3),
     r"cubic_lattice: dim = 3 but 2 axes given"),
    (lambda: ics.cubic_lattice(np.zeros((2, 3))), r"cubic_lattice: axes of shape \(2, 3\); "
                                                  r"expected one 1-D array .* or a list"),
    (lambda: ics.cubic_lattice(np.array([]), 2), r"cubic_lattice: axis 0 is empty"),
    (lambda: ics.cubic_lattice([np.arange(2.0), np.zeros((2, 2))]),
     r"cubic_lattice: axis 1 has shape \(2, 2\); expected a 1-D array"),
    (lambda: ics.cubic_lattice([np.arange(2.0), np.array([0.0, NAN])]),
     r"cubic_lattice: axis 1 holds non-finite"),
    (lambda: ics.cubic_lattice(np.array(["a", "b"]), 2),
     r"cubic_lattice: axis 0 of dtype <U1; expected numbers"),
    (lambda: ics.cubic_lattice(np.arange(3.0), 4), r"cubic_lattice: dim = 4; expected an "
                                                   r"integer 1 <= value <= 3|dim = 4"),
    (lambda: ics.inside_sphere(np.zeros((3, 3)), -1), r"inside_sphere: radius = -1; "
                                                      r"expected > 0"),
    (lambda: ics.inside_sphere(np.zeros((3, 3)), NAN), r"inside_sphere: radius = nan"),
    (lambda: ics.inside_sphere(np.zeros((3, 3)), "1"), r"inside_sphere: radius = '1'; "
                                                       r"expected a number"),
    (lambda: ics.jitter(np.zeros((3, 3)), 0.1, "a"), r"jitter: seed = 'a'; expected an "
                                                     r"integer >= 0 or a numpy Generator"),
    (lambda: ics.jitter(np.zeros((3, 3)), 0.1, 1.5), r"jitter: seed = 1\.5; expected an "
                                                     r"integer >= 0"),
    (lambda: ics.jitter(np.zeros((3, 3)), 0.1, -1), r"jitter: seed = -1; expected an "
                                                    r"integer >= 0"),
    (lambda: ics.jitter(np.zeros((3, 3)), 0.1, None), r"jitter: seed = None; expected an "
                                                      r"integer >= 0 .*fixed seed"),
    (lambda: ics.jitter(np.zeros((3, 3)), 0.1, True), r"jitter: seed = True"),
    (lambda: ics.stretched_sphere(np.ones((2, 3)), 3), r"stretched_sphere: radius_of_fraction "
                                                       r"= 3; expected a callable"),
    (lambda: ics.stretched_sphere(np.ones((2, 3)), lambda f: f * NAN),
     r"stretched_sphere: radius_of_fraction gave non-finite or negative radii"),
    (lambda: ics.stretched_sphere(np.ones((2, 3)), lambda f: f[:1]),
     r"stretched_sphere: radius_of_fraction gave shape \(1,\); expected \(2,\)"),
])
def test_bad_arguments_refused(call, match):
    with pytest.raises(ParameterError, match=match):
        call()


def test_cubic_lattice_numbers_list_is_one_axis():
    """A plain list of numbers is one axis, repeated dim times (it was taken as dim
    scalar axes: one point)."""
    x = ics.cubic_lattice([0.0, 1.0], 2)
    np.testing.assert_array_equal(x, [[0, 0], [0, 1], [1, 0], [1, 1]])
    assert ics.cubic_lattice([0.0, 1.0]).shape == (8, 3)
    np.testing.assert_array_equal(ics.cubic_lattice([np.arange(2.0), np.arange(3.0)], dim=2),
                                  ics.cubic_lattice([np.arange(2.0), np.arange(3.0)]))


def test_lattice_sphere_smallest():
    x, a = ics.lattice_sphere(3)
    assert len(x) == 8 and np.all(np.linalg.norm(x, axis=1) < 1.0)


def test_stretched_sphere_point_at_the_origin_stays_there():
    x = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.5, 0.0]])
    y, r = ics.stretched_sphere(x, np.sqrt)
    assert np.all(np.isfinite(y)) and np.all(np.isfinite(r))
    np.testing.assert_array_equal(y[0], [0.0, 0.0, 0.0])
    assert r[0] == 0.0
    # the others as before: the k-th innermost at sqrt((k + 1/2)/n), directions kept
    np.testing.assert_allclose(r[1:], np.sqrt([2.5 / 3, 1.5 / 3]), rtol=1e-15)
    np.testing.assert_allclose(y[1:], [[np.sqrt(2.5 / 3), 0, 0], [0, np.sqrt(1.5 / 3), 0]],
                               rtol=1e-15)


def test_lattice_axis_start_and_lo_numpy_scalars():
    np.testing.assert_array_equal(ics.lattice_axis(np.int64(3), 0.5, start=np.int64(-1),
                                                   lo=np.float64(1.0)),
                                  [0.75, 1.25, 1.75])
