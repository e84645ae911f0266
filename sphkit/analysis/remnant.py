r"""The largest gravitationally bound remnant of a collision, the ejected mass, the spin.

Method (Marcus et al. 2009; Carter et al. 2018)
-----------------------------------------------
1. The seed is the particle at the minimum of the total gravitational
   potential (``seed="potential"``) or the densest particle
   (``seed="density"``); the first guess of the remnant is the seed and its
   ``k`` nearest particles (``k = max(8, N/50)``).
2. With the remnant's centre of mass :math:`\mathbf x_c` and velocity
   :math:`\mathbf v_c`, particle *i* is bound when its specific energy
   relative to the remnant is negative,

   .. math:: e_i = \tfrac12|\mathbf v_i - \mathbf v_c|^2 + \Phi^{rem}_i\ (+\,u_i) < 0,
             \qquad \Phi^{rem}_i = G\sum_{j \in rem,\, j\ne i} m_j\,\bar\phi(r_{ij}, h_i, h_j),

   the potential of the remnant's own particles only, softened exactly as
   :class:`sphkit.gravity.DirectGravity` (unsoftened :math:`-1/r` if no
   ``h`` is given). The internal energy :math:`u_i` is left out by default
   (``include_thermal=False``), the usual choice: hot gas that is bound
   gravitationally counts as remnant.
3. The bound set is recomputed until it no longer changes (``max_iter``).

Two bodies that orbit each other are bound to their common centre of mass
and are counted as one remnant by steps 1-3. With ``link`` (in units of h)
the candidates are first restricted to the seed's *clump*: the particles
connected to it through pairs closer than ``link`` times either one's h
(friends of friends; ``link = 2`` joins SPH neighbours). A detached
companion then counts as bound debris, not as part of the remnant.

:func:`dense_cores` counts the dense cores (friends-of-friends groups of the
particles above 0.3 of the peak density): one core inside the remnant
means the bodies have merged; two mean a contact or bound binary.

The **ejected** mass is that of particles outside the remnant that are also
unbound from the whole system: :math:`\tfrac12|\mathbf v_i - \mathbf v_{cm}|^2
+ \Phi^{all}_i > 0`, with the system's centre-of-mass velocity and the
potential of all particles. The rest is bound debris (``debris_mass``):
satellites, a second body or fall-back material.

The **spin** is the remnant's angular momentum about its centre of mass,
:math:`\mathbf L = \sum m (\mathbf x - \mathbf x_c)\times(\mathbf v - \mathbf v_c)`.
A merged body rotates differentially and carries a loosely bound, extended
envelope that dominates its moment of inertia, so the angular velocity is
measured on its *core*, the remnant's particles inside the radius that holds
``core_fraction`` (default half) of its mass:
:math:`\boldsymbol\omega = I_{core}^{-1}\mathbf L_{core}` with the inertia
tensor of those particles (exact for solid-body rotation); the period is
:math:`2\pi/|\boldsymbol\omega|`. ``omega_rigid`` is :math:`I^{-1}\mathbf L` of
the whole remnant, the rate of a rigid body with the same L and I.

Cost: each iteration is a direct sum over N targets times the remnant's
particles, in chunks (about 1 s for 10^4 x 10^4 pairs).
"""
from __future__ import annotations

import attrs
import numpy as np

from ..errors import ParameterError

__all__ = ["RemnantResult", "largest_remnant", "potential_from", "clump_of", "dense_cores"]


@attrs.define
class RemnantResult:
    """What :func:`largest_remnant` found.

    Attributes
    ----------
    mass : float
        Mass of the largest bound remnant.
    bound : (N,) bool array
        Its particles.
    com, v_com : (3,) arrays
        Its centre of mass and velocity.
    ejected_mass : float
        Mass outside the remnant and unbound from the whole system.
    ejected : (N,) bool array
    debris_mass : float
        Mass outside the remnant but bound to the system.
    spin : (3,) array
        Angular momentum of the remnant about its centre of mass.
    omega : (3,) array
        Angular velocity of the core, ``I_core^-1 L_core``.
    period : float
        ``2 pi / |omega|`` (``inf`` if it does not rotate).
    omega_rigid : (3,) array
        ``I^-1 L`` of the whole remnant.
    iterations : int
    converged : bool
        The bound set stopped changing before ``max_iter``.
    """

    mass: float
    bound: np.ndarray
    com: np.ndarray
    v_com: np.ndarray
    ejected_mass: float
    ejected: np.ndarray
    debris_mass: float
    spin: np.ndarray
    omega: np.ndarray
    period: float
    iterations: int
    converged: bool
    omega_rigid: np.ndarray = attrs.field(factory=lambda: np.zeros(3))

    def summary(self, total_mass: float | None = None) -> dict:
        """Plain numbers for JSON (fractions of ``total_mass`` if given)."""
        d = {"remnant_mass": self.mass, "ejected_mass": self.ejected_mass,
             "debris_mass": self.debris_mass, "n_remnant": int(self.bound.sum()),
             "n_ejected": int(self.ejected.sum()), "remnant_com": self.com.tolist(),
             "remnant_velocity": self.v_com.tolist(), "spin_angular_momentum":
             self.spin.tolist(), "spin_omega": self.omega.tolist(),
             "spin_period": self.period, "spin_omega_rigid": self.omega_rigid.tolist(),
             "iterations": self.iterations,
             "converged": self.converged}
        if total_mass:
            d.update(remnant_fraction=self.mass / total_mass,
                     ejected_fraction=self.ejected_mass / total_mass)
        return d


def _pair_potential(r, hi, hj):
    """Softened potential per unit G m_j, the mean of the two kernels (DirectGravity's)."""
    from ..gravity import softened_potential
    return 0.5 * (softened_potential(r, hi) + softened_potential(r, hj))


#: ``potential_from(method="auto")`` sums directly (compiled, exact) below this
#: many particles and walks the tree above: the direct sum costs ~1 s per call
#: at 2 x 10^4 particles and grows as N^2 (at 2 x 10^5 one call would take
#: minutes, and the remnant search calls it once per iteration)
TREE_ABOVE = 20_000


def potential_from(x, m, h, sources, G: float = 1.0, chunk_elements: int = 2**20,
                   method: str = "auto"):
    """Potential per unit mass at every particle due to the ``sources`` subset.

    ``sources`` is a boolean mask or an index array; a particle's own mass is
    never counted. ``h = None`` gives the unsoftened ``-G m / r``.

    ``method``: ``"numpy"`` the chunked array sum (the reference, O(N
    N_sources)); ``"direct"`` :class:`sphkit.gravity.DirectGravity` on the
    masses of the sources (the others weightless), the same sum compiled;
    ``"tree"`` :class:`sphkit.gravity.tree.TreeGravity` (theta 0.5) on the
    same masses, O(N log N) with the tree's potential error (about 1e-4);
    ``"auto"`` (default) the direct sum below :data:`TREE_ABOVE` particles,
    else the tree. Without ``h`` the numpy sum always runs.
    """
    if method not in ("auto", "numpy", "direct", "tree"):
        raise ParameterError(f"potential_from: method = {method!r}; expected 'auto', "
                             "'numpy', 'direct' or 'tree'")
    if h is not None and method != "numpy":
        x = np.asarray(x, dtype=float)
        m = np.asarray(m, dtype=float)
        n = x.shape[0]
        weights = np.zeros(n)
        src = np.flatnonzero(sources) if np.asarray(sources).dtype == bool else \
            np.asarray(sources)
        weights[src] = m[src]
        if n < 2 or src.size == 0:
            return np.zeros(n)
        if method == "auto":
            method = "direct" if n < TREE_ABOVE else "tree"
        if method == "direct":
            from ..gravity import DirectGravity
            solver = DirectGravity(G=G)
        else:
            from ..gravity.tree import TreeGravity
            solver = TreeGravity(G=G, theta=0.5)
        return solver.accelerations(x, weights, np.asarray(h, dtype=float))[1]
    x = np.asarray(x, dtype=float)
    m = np.asarray(m, dtype=float)
    n = x.shape[0]
    src = np.flatnonzero(sources) if np.asarray(sources).dtype == bool else np.asarray(sources)
    phi = np.zeros(n)
    if src.size == 0:
        return phi
    xs, ms = x[src], m[src]
    hs = None if h is None else np.asarray(h, dtype=float)[src]
    rows = max(1, chunk_elements // src.size)
    for s in range(0, n, rows):
        e = min(n, s + rows)
        d = x[s:e, None, :] - xs[None, :, :]
        r = np.sqrt(np.einsum("ijk,ijk->ij", d, d))
        same = np.arange(s, e)[:, None] == src[None, :]
        if h is None:
            with np.errstate(divide="ignore"):
                pot = np.where(same, 0.0, -1.0 / np.where(same, 1.0, r))
        else:
            hi = np.broadcast_to(np.asarray(h, dtype=float)[s:e, None], r.shape)
            pot = _pair_potential(r, hi, np.broadcast_to(hs[None, :], r.shape))
            pot = np.where(same, 0.0, pot)
        phi[s:e] = G * (pot @ ms)
    return phi


def _spin(x, v, m, com, vcom):
    d = x - com
    w = v - vcom
    L = np.cross(d, m[:, None] * w).sum(axis=0)
    r2 = np.einsum("ij,ij->i", d, d)
    inertia = np.eye(3) * np.sum(m * r2) - np.einsum("i,ij,ik->jk", m, d, d)
    try:
        omega = np.linalg.solve(inertia, L)
    except np.linalg.LinAlgError:  # fewer than 3 non-collinear particles
        omega = np.zeros(3)
    mag = float(np.linalg.norm(omega))
    return L, omega, (2 * np.pi / mag if mag > 0 else float("inf"))


def clump_of(x, h, start: int, link: float = 2.0) -> np.ndarray:
    """Mask of the particles connected to ``start`` through pairs with
    ``r < link h_i`` or ``r < link h_j`` (friends of friends)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    x = np.asarray(x, dtype=float)
    n = x.shape[0]
    lists = cKDTree(x).query_ball_point(x, r=link * np.asarray(h, dtype=float))
    counts = np.fromiter((len(a) for a in lists), dtype=np.int64, count=n)
    i = np.repeat(np.arange(n), counts)
    j = np.concatenate([np.asarray(a, dtype=np.int64) for a in lists]) if n else i
    graph = coo_matrix((np.ones(i.size, dtype=np.int8), (i, j)), shape=(n, n))
    _, labels = connected_components(graph, directed=False)
    return labels == labels[start]


def dense_cores(x, m, h, rho, rho_frac: float = 0.3, link: float = 2.0,
                min_mass_frac: float = 0.05) -> list:
    """Masks of the dense cores: friends-of-friends groups (``link`` h) of the
    particles denser than ``rho_frac`` times the densest, that hold at least
    ``min_mass_frac`` of the total mass; largest first. Two cores inside one
    bound remnant mean the bodies have not merged yet."""
    rho = np.asarray(rho, dtype=float)
    m = np.asarray(m, dtype=float)
    dense = np.flatnonzero(rho > rho_frac * rho.max())
    if dense.size == 0:
        return []
    from scipy.sparse.csgraph import connected_components
    from scipy.sparse import coo_matrix
    from scipy.spatial import cKDTree

    xd = np.asarray(x, dtype=float)[dense]
    lists = cKDTree(xd).query_ball_point(xd, r=link * np.asarray(h, dtype=float)[dense])
    i = np.repeat(np.arange(dense.size), [len(a) for a in lists])
    j = np.concatenate([np.asarray(a, dtype=np.int64) for a in lists])
    _, labels = connected_components(coo_matrix((np.ones(i.size, np.int8), (i, j)),
                                                shape=(dense.size,) * 2), directed=False)
    out = []
    for lab in np.unique(labels):
        mask = np.zeros(m.size, dtype=bool)
        mask[dense[labels == lab]] = True
        if m[mask].sum() >= min_mass_frac * m.sum():
            out.append(mask)
    return sorted(out, key=lambda k: -m[k].sum())


def largest_remnant(x, v, m, h=None, G: float = 1.0, rho=None, u=None,
                    seed: str = "potential", include_thermal: bool = False,
                    max_iter: int = 100, k_seed: int | None = None,
                    link: float | None = None, core_fraction: float = 0.5
                    ) -> RemnantResult:
    """Find the largest gravitationally bound clump (see the module docstring).

    Parameters
    ----------
    x, v : (N, 3) arrays
        Positions and velocities.
    m : (N,) array
        Masses.
    h : (N,) array, optional
        Softening (smoothing) lengths; ``None``: point masses.
    G : float
        Gravitational constant of the units used.
    rho : (N,) array, optional
        Densities (needed for ``seed="density"``).
    u : (N,) array, optional
        Specific internal energies (needed for ``include_thermal=True``).
    seed : {"potential", "density"}
        Where the search starts.
    include_thermal : bool
        Add ``u_i`` to the binding energy (stricter).
    max_iter : int
        Iteration cap.
    k_seed : int, optional
        Size of the first guess (default ``max(8, N // 50)``).
    link : float, optional
        Restrict the remnant to the seed's friends-of-friends clump with this
        linking length in units of h (needs ``h``); default: no restriction.
    core_fraction : float
        Mass fraction of the remnant (innermost) whose rotation gives ``omega``.

    Returns
    -------
    RemnantResult
    """
    x = np.asarray(x, dtype=float)
    v = np.asarray(v, dtype=float)
    m = np.asarray(m, dtype=float)
    n = m.size
    if x.shape != (n, 3) or v.shape != (n, 3):
        raise ParameterError(f"largest_remnant: x {x.shape}, v {v.shape}, m {m.shape}; "
                             "expected (N, 3), (N, 3), (N,)")
    if seed not in ("potential", "density"):
        raise ParameterError(f"seed = {seed!r}; expected 'potential' or 'density'")
    if seed == "density" and rho is None:
        raise ParameterError("seed = 'density' needs the densities rho")
    if include_thermal and u is None:
        raise ParameterError("include_thermal = True needs the internal energies u")
    everything = np.ones(n, dtype=bool)
    phi_all = potential_from(x, m, h, everything, G)
    start = int(np.argmin(phi_all)) if seed == "potential" else int(np.argmax(rho))
    if link is not None:
        if h is None:
            raise ParameterError("largest_remnant: link needs the smoothing lengths h")
        candidates = clump_of(x, h, start, link)
    else:
        candidates = everything
    k = min(int(candidates.sum()), k_seed or max(8, n // 50))
    cand = np.flatnonzero(candidates)
    near = cand[np.argsort(np.linalg.norm(x[cand] - x[start], axis=1))[:k]]
    bound = np.zeros(n, dtype=bool)
    bound[near] = True
    eth = np.asarray(u, dtype=float) if include_thermal else 0.0
    converged = False
    it = 0
    for it in range(1, max_iter + 1):
        mb = m[bound]
        vc = np.average(v[bound], axis=0, weights=mb)
        phi = potential_from(x, m, h, bound, G)
        w = v - vc
        e = 0.5 * np.einsum("ij,ij->i", w, w) + phi + eth
        new = (e < 0) & candidates
        if not new.any():
            bound = new
            converged = True
            break
        if np.array_equal(new, bound):
            converged = True
            break
        bound = new
    if bound.any():
        mb = m[bound]
        com = np.average(x[bound], axis=0, weights=mb)
        vc = np.average(v[bound], axis=0, weights=mb)
        L, omega_rigid, _ = _spin(x[bound], v[bound], mb, com, vc)
        xb, vb = x[bound], v[bound]
        r = np.linalg.norm(xb - com, axis=1)
        order = np.argsort(r)
        k = int(np.searchsorted(np.cumsum(mb[order]), core_fraction * mb.sum())) + 1
        core = order[:max(k, min(4, order.size))]
        _, omega, period = _spin(xb[core], vb[core], mb[core], com, vc)
    else:
        com = vc = L = omega = omega_rigid = np.zeros(3)
        period = float("inf")
    vcm = np.average(v, axis=0, weights=m)
    w = v - vcm
    unbound_all = 0.5 * np.einsum("ij,ij->i", w, w) + phi_all > 0
    ejected = unbound_all & ~bound
    mass = float(m[bound].sum())
    mej = float(m[ejected].sum())
    return RemnantResult(mass=mass, bound=bound, com=com, v_com=vc, ejected_mass=mej,
                         ejected=ejected, debris_mass=max(0.0, float(m.sum()) - mass - mej),
                         spin=L, omega=omega, period=period, iterations=it,
                         converged=converged, omega_rigid=omega_rigid)
