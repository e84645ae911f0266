r"""Barnes-Hut octree self-gravity, O(N log N), compiled with numba.

Imported only when a scene asks for a tree (:func:`sphkit.gravity.choose_gravity`
with ``method="tree"`` or ``"auto"`` above its size); numba itself is
imported and the kernels compiled only on the first call of
:meth:`TreeGravity.accelerations` (or :meth:`TreeGravity.compile`), so that
importing this module costs nothing. The kernels are plain Python functions
at module level, handed to ``numba.njit(cache=True)`` on first use; the
compiled code is cached on disk (``__pycache__`` next to this file, or
``NUMBA_CACHE_DIR``) and later processes load it instead of recompiling.

Method
------
Particles are sorted along a Morton (Z-order) curve of 21 bits per axis; the
octree is the set of key prefixes, each node a contiguous range of the sorted
particles, split until a node holds at most ``leaf_size`` particles. Each
node carries its mass :math:`M`, centre of mass :math:`\mathbf s`, traceless
quadrupole :math:`Q_{ab} = \sum_k m_k (3 d_a d_b - d^2\delta_{ab})`,
:math:`\mathbf d = \mathbf x_k - \mathbf s`, the tight bounding box of its
particles and their largest h. A target *i* accepts a node as a multipole
when

1. :math:`|\mathbf x_i - \mathbf s| > \ell/\theta + \delta` -- the opening
   criterion with the centre-of-mass offset :math:`\delta` from the cube's
   geometric centre (Barnes 1994; it guards against the "exploding galaxy"
   failure of the plain :math:`\ell/d < \theta` test), :math:`\ell` the
   cube's side; and
2. the node's bounding box lies wholly beyond :math:`2\max(h_i, h_{max})` of
   :math:`\mathbf x_i` -- every pair in it is then unsoftened, so the
   Newtonian multipole is exact to its order and the softening is never
   approximated.

An accepted node contributes, with :math:`\mathbf r = \mathbf x_i - \mathbf s`,

.. math::

    \Phi_i \mathrel{+}= -G\Big[\frac{M}{r} + \frac{\mathbf r^T Q\,\mathbf r}{2 r^5}\Big],
    \qquad
    \mathbf a_i \mathrel{+}= -G\Big[\frac{M\mathbf r}{r^3}
        - \frac{Q\mathbf r}{r^5} + \frac52 \frac{(\mathbf r^T Q\,\mathbf r)\,\mathbf r}{r^7}\Big].

A leaf that is not accepted is summed directly with exactly the symmetrised
cubic-spline softening of :class:`sphkit.gravity.DirectGravity` (mean of
:math:`f(r, h_i)` and :math:`f(r, h_j)`, support 2h, Price & Monaghan
2007), self-pair excluded from force and potential alike. Tree and direct sum
therefore differ only by the truncated multipole expansion. On a
10^4-particle n = 1 polytrope with quadrupoles (tests/test_gravity.py) the
worst per-particle relative force error, reached near the centre where the
net force vanishes, is 6.1e-3 at the default ``theta = 0.45`` (1.26e-3 at
the 99th percentile) and 1.01e-2 at ``theta = 0.5`` (2.0e-3), for 15 % more
time than at 0.5; 6e-4 at the 99th percentile for theta = 0.35.

Conservation: multipole forces are not pairwise antisymmetric, so total
momentum is conserved only to the force error (like every Barnes-Hut code),
not to round-off as with the direct sum.

Alternatives: ``pytreegrav`` (Grudic) implements a similar tree, but its
spline softening has support h and takes :math:`\max(h_i, h_j)` per pair
rather than the mean of the two kernels, so its forces differ from
:class:`~sphkit.gravity.DirectGravity` inside the softening even at
theta -> 0; this module keeps sphkit's softening exact.

References
----------
Barnes J., Hut P., 1986, Nature 324, 446.
Barnes J. E., 1994, in Computational Astrophysics, eds. Barnes et al., Springer, p. 33.
Hernquist L., 1987, ApJS 64, 715 (quadrupole terms).
Price D. J., Monaghan J. J., 2007, MNRAS 374, 1347 (softening).
"""
from __future__ import annotations

import importlib.util
import math
import types

import attrs
import numpy as np

from ..errors import ParameterError
from . import Gravity, _positive_int
from .direct import _check_inputs

__all__ = ["TreeGravity"]

#: bits per axis of the Morton keys, i.e. the deepest tree level
LEVELS = 21

# Replaced by numba.prange when the kernels are compiled (see _kernels); the
# functions below are also valid, serial, Python with the builtin range.
prange = range


# ----------------------------------------------------------------------
# kernels (plain Python; compiled by numba in _kernels)
# ----------------------------------------------------------------------
def _morton_keys(x, lo, side, levels):
    """Interleaved integer keys of positions in the cube [lo, lo + side)^3."""
    n = x.shape[0]
    keys = np.empty(n, dtype=np.int64)
    scale = (1 << levels) / side
    top = (1 << levels) - 1
    for i in prange(n):
        key = 0
        cx = min(max(int((x[i, 0] - lo[0]) * scale), 0), top)
        cy = min(max(int((x[i, 1] - lo[1]) * scale), 0), top)
        cz = min(max(int((x[i, 2] - lo[2]) * scale), 0), top)
        for b in range(levels):
            key |= ((cx >> b) & 1) << (3 * b + 2)
            key |= ((cy >> b) & 1) << (3 * b + 1)
            key |= ((cz >> b) & 1) << (3 * b)
        keys[i] = key
    return keys


def _build(keys, lo, side, leaf_size, levels):
    """Octree on sorted Morton keys: per node its particle range and children.

    Nodes are numbered breadth first, so a node's children follow it and the
    children of one node are contiguous.
    """
    n = keys.shape[0]
    cap = max(64, 2 * (n // max(leaf_size, 1)) + 64)
    start = np.empty(cap, dtype=np.int64)
    end = np.empty(cap, dtype=np.int64)
    first = np.empty(cap, dtype=np.int64)
    count = np.empty(cap, dtype=np.int64)
    level = np.empty(cap, dtype=np.int64)
    cen = np.empty((cap, 3))
    start[0] = 0
    end[0] = n
    level[0] = 0
    for a in range(3):
        cen[0, a] = lo[a] + 0.5 * side
    nnodes = 1
    i = 0
    while i < nnodes:
        s = start[i]
        e = end[i]
        first[i] = -1
        count[i] = 0
        if e - s > leaf_size and level[i] < levels:
            shift = 3 * (levels - level[i] - 1)
            half = side / (1 << level[i]) * 0.25  # child-centre offset
            first[i] = nnodes
            j = s
            while j < e:
                o = (keys[j] >> shift) & 7
                k = j + 1
                while k < e and ((keys[k] >> shift) & 7) == o:
                    k += 1
                if nnodes == cap:  # grow every node array
                    cap *= 2
                    start2 = np.empty(cap, dtype=np.int64)
                    end2 = np.empty(cap, dtype=np.int64)
                    first2 = np.empty(cap, dtype=np.int64)
                    count2 = np.empty(cap, dtype=np.int64)
                    level2 = np.empty(cap, dtype=np.int64)
                    cen2 = np.empty((cap, 3))
                    start2[:nnodes] = start[:nnodes]
                    end2[:nnodes] = end[:nnodes]
                    first2[:nnodes] = first[:nnodes]
                    count2[:nnodes] = count[:nnodes]
                    level2[:nnodes] = level[:nnodes]
                    cen2[:nnodes] = cen[:nnodes]
                    start, end, first, count, level, cen = (
                        start2, end2, first2, count2, level2, cen2)
                start[nnodes] = j
                end[nnodes] = k
                level[nnodes] = level[i] + 1
                cen[nnodes, 0] = cen[i, 0] + (((o >> 2) & 1) - 0.5) * 2.0 * half
                cen[nnodes, 1] = cen[i, 1] + (((o >> 1) & 1) - 0.5) * 2.0 * half
                cen[nnodes, 2] = cen[i, 2] + ((o & 1) - 0.5) * 2.0 * half
                count[i] += 1
                nnodes += 1
                j = k
        i += 1
    return (start[:nnodes].copy(), end[:nnodes].copy(), first[:nnodes].copy(),
            count[:nnodes].copy(), level[:nnodes].copy(), cen[:nnodes].copy())


def _moments(xs, ms, hs, start, end, level, cen, side, theta):
    """Per node: centre of mass, squared opening radius, bounding box, h_max, mass, quadrupole.

    Packed in one (n_nodes, 18) array so that a node's data sit in two or
    three cache lines during the walk. Columns: 0-2 centre of mass, 3 squared
    opening radius (l/theta + delta)^2, 4-6 and 7-9 lower and upper corner of
    the particles' bounding box, 10 largest h, 11 mass, 12-17 quadrupole
    xx, yy, zz, xy, xz, yz of sum m (3 d_a d_b - d^2 delta_ab).
    """
    nn = start.shape[0]
    node = np.zeros((nn, 18))
    for nd in prange(nn):
        s = start[nd]
        e = end[nd]
        mt = 0.0
        sx = 0.0
        sy = 0.0
        sz = 0.0
        hm = 0.0
        lx = np.inf
        ly = np.inf
        lz = np.inf
        ux = -np.inf
        uy = -np.inf
        uz = -np.inf
        for j in range(s, e):
            mj = ms[j]
            mt += mj
            sx += mj * xs[j, 0]
            sy += mj * xs[j, 1]
            sz += mj * xs[j, 2]
            hm = max(hm, hs[j])
            lx = min(lx, xs[j, 0])
            ly = min(ly, xs[j, 1])
            lz = min(lz, xs[j, 2])
            ux = max(ux, xs[j, 0])
            uy = max(uy, xs[j, 1])
            uz = max(uz, xs[j, 2])
        if mt > 0.0:
            cx = sx / mt
            cy = sy / mt
            cz = sz / mt
        else:
            cx = cen[nd, 0]
            cy = cen[nd, 1]
            cz = cen[nd, 2]
        qxx = 0.0
        qyy = 0.0
        qzz = 0.0
        qxy = 0.0
        qxz = 0.0
        qyz = 0.0
        for j in range(s, e):
            dx = xs[j, 0] - cx
            dy = xs[j, 1] - cy
            dz = xs[j, 2] - cz
            d2 = dx * dx + dy * dy + dz * dz
            mj = ms[j]
            qxx += mj * (3.0 * dx * dx - d2)
            qyy += mj * (3.0 * dy * dy - d2)
            qzz += mj * (3.0 * dz * dz - d2)
            qxy += mj * 3.0 * dx * dy
            qxz += mj * 3.0 * dx * dz
            qyz += mj * 3.0 * dy * dz
        ox = cx - cen[nd, 0]
        oy = cy - cen[nd, 1]
        oz = cz - cen[nd, 2]
        ell = side / (1 << level[nd])
        ro = ell / theta + math.sqrt(ox * ox + oy * oy + oz * oz)
        node[nd, 0] = cx
        node[nd, 1] = cy
        node[nd, 2] = cz
        node[nd, 3] = ro * ro
        node[nd, 4] = lx
        node[nd, 5] = ly
        node[nd, 6] = lz
        node[nd, 7] = ux
        node[nd, 8] = uy
        node[nd, 9] = uz
        node[nd, 10] = hm
        node[nd, 11] = mt
        node[nd, 12] = qxx
        node[nd, 13] = qyy
        node[nd, 14] = qzz
        node[nd, 15] = qxy
        node[nd, 16] = qxz
        node[nd, 17] = qyz
    return node


def _walk(xs, ms, hs, links, node, use_quad, stack_size):
    """Tree walk for every (sorted) particle: sum over accepted nodes and open leaves.

    ``links`` (n_nodes, 4) holds first child, number of children, first and
    one-past-last particle; ``node`` is the packed array of :func:`_moments`.

    Returns ``acc`` (N, 3) and ``pot`` (N,) per unit G, in sorted order.
    """
    n = xs.shape[0]
    acc = np.zeros((n, 3))
    pot = np.zeros(n)
    for i in prange(n):
        stack = np.empty(stack_size, dtype=np.int64)
        xi = xs[i, 0]
        yi = xs[i, 1]
        zi = xs[i, 2]
        hi = hs[i]
        ax = 0.0
        ay = 0.0
        az = 0.0
        ph = 0.0
        stack[0] = 0
        sp = 1
        while sp > 0:
            sp -= 1
            nd = stack[sp]
            rx = xi - node[nd, 0]
            ry = yi - node[nd, 1]
            rz = zi - node[nd, 2]
            r2 = rx * rx + ry * ry + rz * rz
            accept = False
            if r2 > node[nd, 3]:
                # distance from x_i to the node's bounding box
                gx = max(node[nd, 4] - xi, 0.0, xi - node[nd, 7])
                gy = max(node[nd, 5] - yi, 0.0, yi - node[nd, 8])
                gz = max(node[nd, 6] - zi, 0.0, zi - node[nd, 9])
                hs2 = 2.0 * max(hi, node[nd, 10])
                accept = gx * gx + gy * gy + gz * gz >= hs2 * hs2
            if accept:
                mass = node[nd, 11]
                inv_r2 = 1.0 / r2
                inv_r = math.sqrt(inv_r2)
                mi3 = mass * inv_r * inv_r2
                ax -= mi3 * rx
                ay -= mi3 * ry
                az -= mi3 * rz
                ph -= mass * inv_r
                if use_quad:
                    qrx = node[nd, 12] * rx + node[nd, 15] * ry + node[nd, 16] * rz
                    qry = node[nd, 15] * rx + node[nd, 13] * ry + node[nd, 17] * rz
                    qrz = node[nd, 16] * rx + node[nd, 17] * ry + node[nd, 14] * rz
                    rqr = rx * qrx + ry * qry + rz * qrz
                    inv_r5 = inv_r * inv_r2 * inv_r2
                    c7 = 2.5 * rqr * inv_r5 * inv_r2
                    ax += qrx * inv_r5 - c7 * rx
                    ay += qry * inv_r5 - c7 * ry
                    az += qrz * inv_r5 - c7 * rz
                    ph -= 0.5 * rqr * inv_r5
            elif links[nd, 1] == 0:
                for j in range(links[nd, 2], links[nd, 3]):
                    if j == i:
                        continue
                    dx = xi - xs[j, 0]
                    dy = yi - xs[j, 1]
                    dz = zi - xs[j, 2]
                    fr, phi = pair_gravity(dx * dx + dy * dy + dz * dz, hi, hs[j])
                    fm = fr * ms[j]
                    ax -= fm * dx
                    ay -= fm * dy
                    az -= fm * dz
                    ph += phi * ms[j]
            else:
                c0 = links[nd, 0]
                for c in range(c0, c0 + links[nd, 1]):
                    stack[sp] = c
                    sp += 1
        acc[i, 0] = ax
        acc[i, 1] = ay
        acc[i, 2] = az
        pot[i] = ph
    return acc, pot


_KERNELS = None
pair_gravity = None   # the compiled pair force and potential, bound in _kernels()


def _kernels():
    """Import numba and compile (or load from its cache) the tree kernels, once."""
    global _KERNELS, prange
    if _KERNELS is None:
        try:
            import numba
        except ImportError as exc:  # pragma: no cover - numba is a dependency of the tree
            raise ImportError("TreeGravity needs numba (pip install numba); "
                              "DirectGravity needs nothing beyond numpy") from exc
        prange = numba.prange  # resolved by numba when each kernel compiles
        global pair_gravity
        from ._compiled import pair_gravity
        par = numba.njit(cache=True, parallel=True)
        _KERNELS = types.SimpleNamespace(
            keys=par(_morton_keys),
            build=numba.njit(cache=True)(_build),
            moments=par(_moments),
            walk=par(_walk),
        )
    return _KERNELS


# ----------------------------------------------------------------------
# the solver
# ----------------------------------------------------------------------
def _check_theta(instance, attribute, value):
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)) \
            or not 0.0 < float(value) <= 1.5:
        raise ParameterError(
            f"{type(instance).__name__}.theta = {value!r}; expected an opening angle "
            "0 < theta <= 1.5 (0.5 is usual; smaller is more accurate and slower)")


@attrs.define
class TreeGravity(Gravity):
    r"""Barnes-Hut octree gravity with quadrupoles and exact SPH softening.

    O(N log N) approximation of :class:`sphkit.gravity.DirectGravity`: same
    symmetrised cubic-spline softening (support 2h, mean of the two
    particles' kernels), self-pair excluded from force and potential;
    distant nodes enter as monopole + quadrupole, accepted when
    :math:`d > \ell/\theta + \delta` and beyond every softening length (see
    :mod:`sphkit.gravity.tree`). Parallel over target particles with numba
    threads (``numba.set_num_threads`` sets how many); results do not
    depend on the thread count.

    Start-up cost: numba is imported and the four kernels compiled on the
    first call, not at construction (constructing only checks that numba is
    installed). Measured with benchmarks/bench_gravity.py in a fresh
    interpreter, first call on N = 1000 (2-core x86-64 VM shared with other
    jobs, numba 0.68.1, numpy 2.4.6, Python 3.11):

    * empty numba cache (the first run after installing or editing this
      file): **~19 s of CPU time** compiling -- 16 s wall on a quiet
      machine, up to 60 s wall when the CPUs were shared 3-4 ways;
    * filled cache (every later process): **~0.7 s CPU** to import numba
      and load the kernels (0.5-2.5 s wall), plus ~0.5 s for the
      ``import sphkit`` that any scene pays.

    :meth:`compile` pays it ahead of time. Per evaluation afterwards (CPU
    time, both threads together, polytrope planet, theta = 0.5): 0.011 s
    at N = 10^3, 0.25 s at 10^4, 3.2 s at 10^5 -- an effective N^1.2 over
    that range, as N log N gives.

    Momentum is conserved only to the force error (multipole forces are not
    pairwise antisymmetric); use the direct sum where round-off
    conservation matters.

    Parameters
    ----------
    G : float
        Gravitational constant, > 0.
    theta : float
        Opening angle, 0 < theta <= 1.5. Default 0.45: per-particle relative
        force error below 1e-2 everywhere on a 10^4-particle polytrope
        (6.1e-3 at worst, 1.3e-3 at the 99th percentile).
    leaf_size : int
        Largest number of particles in a leaf, >= 1 (default 8).
    quadrupole : bool
        Include the quadrupole term (default True); False gives monopoles
        only (cheaper per node, ~4x larger error at the same theta).

    References
    ----------
    Barnes J., Hut P., 1986, Nature 324, 446; Barnes J. E., 1994, in
    Computational Astrophysics (Springer), p. 33; Price D. J., Monaghan
    J. J., 2007, MNRAS 374, 1347.
    """

    theta: float = attrs.field(default=0.45, validator=_check_theta)
    leaf_size: int = attrs.field(default=8, validator=_positive_int)
    quadrupole: bool = attrs.field(default=True, converter=bool)

    def __attrs_post_init__(self):
        # fail at construction, not mid-run, when the optional dependency is missing
        if importlib.util.find_spec("numba") is None:  # pragma: no cover
            raise ImportError("TreeGravity needs numba (pip install numba); "
                              "use DirectGravity or choose_gravity(method='direct')")

    def compile(self) -> None:
        """Import numba and compile (or load from cache) the kernels now."""
        rng = np.random.default_rng(0)
        x = rng.random((64, 3))
        self.accelerations(x, np.full(64, 1.0 / 64), np.full(64, 0.05))

    def accelerations(self, x, m, h):
        """:meth:`Gravity.accelerations` by the tree."""
        x, m, h = _check_inputs(type(self).__name__, x, m, h)
        n = x.shape[0]
        if n < 2:
            return np.zeros((n, 3)), np.zeros(n)
        k = _kernels()
        lo = x.min(axis=0)
        side = float((x.max(axis=0) - lo).max())
        if not side > 0.0:  # all particles coincide
            side = float(h.max())
        side *= 1.0 + 1e-12
        keys = k.keys(x, lo, side, LEVELS)
        order = np.argsort(keys, kind="stable")
        keys = keys[order]
        xs = np.ascontiguousarray(x[order])
        ms = np.ascontiguousarray(m[order])
        hs = np.ascontiguousarray(h[order])
        start, end, first, count, level, cen = k.build(keys, lo, side,
                                                       int(self.leaf_size), LEVELS)
        node = k.moments(xs, ms, hs, start, end, level, cen, side, float(self.theta))
        links = np.stack([first, count, start, end], axis=1)
        acc, pot = k.walk(xs, ms, hs, links, node, bool(self.quadrupole), 8 * (LEVELS + 2))
        G = float(self.G)
        a = np.empty_like(acc)
        a[order] = G * acc
        phi = np.empty_like(pot)
        phi[order] = G * pot
        return a, phi
