"""Figures and the post-run analysis of the planet scenarios.

* :func:`snapshot_figure` -- particles projected on the orbital (x-y) plane
  at several times, coloured by log10 density (the report's Figure 2);
* :func:`conserved_figure` -- energies, linear and angular momentum (and the
  bound remnant's mass) against time;
* :func:`profile_figure` -- density against radius with the n = 1 profile;
* :func:`write_analysis` -- ``analysis.json``: the set-up record (orbit,
  relaxation residuals, cache hits) and the largest bound remnant, ejected
  mass and spin at every output time.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from sphkit.plotting import save_figure

__all__ = ["snapshot_figure", "conserved_figure", "profile_figure", "write_analysis",
           "conserved_series", "remnant_series"]

#: the per-frame remnant analysis is skipped above this many particles (it is O(N^2))
REMNANT_EVERY_FRAME_BELOW = 5000
#: friends-of-friends linking length (units of h) of the remnant's clump
REMNANT_LINK = 2.0


def _plt():
    import matplotlib
    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    return plt


def _pick(n_frames, k):
    if n_frames <= k:
        return list(range(n_frames))
    return sorted(set(np.linspace(0, n_frames - 1, k).round().astype(int).tolist()))


def snapshot_figure(recorder, directory, title: str = "", name: str = "snapshots.png",
                    panels: int = 6, extent: float | None = None) -> Path:
    """Particles on the x-y plane at up to ``panels`` output times, coloured by log10 rho.

    Particles are drawn from low to high density so that the cores show;
    every panel has the same colour scale and the same square window about
    the centre of mass (``extent``: half-width; default from the first frame).
    """
    plt = _plt()
    frames = recorder.frames
    pick = _pick(len(frames), panels)
    ncol = min(3, len(pick))
    nrow = int(np.ceil(len(pick) / ncol))
    fig, axes = plt.subplots(nrow, ncol, figsize=(4.0 * ncol, 3.9 * nrow), squeeze=False,
                             constrained_layout=True)
    logs = [np.log10(np.maximum(frames[k]["rho"], 1e-300)) for k in pick]
    top = max(float(np.max(v)) for v in logs)
    lo = top - 3.0
    f0 = frames[0]
    c0 = np.average(f0["x"], axis=0, weights=f0["m"])
    if extent is None:
        extent = 1.25 * float(np.max(np.abs(f0["x"][:, :2] - c0[:2])))
    sc = None
    for ax, k, lg in zip(axes.flat, pick, logs):
        fr = frames[k]
        c = np.average(fr["x"], axis=0, weights=fr["m"])
        order = np.argsort(lg)
        xy = fr["x"][order, :2] - c[:2]
        size = max(0.5, 6000.0 / max(fr["m"].size, 1)) if fr["m"].size > 0 else 1
        sc = ax.scatter(xy[:, 0], xy[:, 1], c=lg[order], s=min(size, 6.0), vmin=lo, vmax=top,
                        cmap="inferno", linewidths=0)
        ax.set_xlim(-extent, extent)
        ax.set_ylim(-extent, extent)
        ax.set_aspect("equal")
        ax.set_facecolor("#202030")
        ax.set_title(f"t = {recorder.times[k]:.4g}", fontsize=10)
        ax.set_xlabel(r"$x - x_{cm}$", fontsize=9)
        ax.set_ylabel(r"$y - y_{cm}$", fontsize=9)
        ax.tick_params(labelsize=8)
    for ax in list(axes.flat)[len(pick):]:
        ax.set_visible(False)
    if sc is not None:
        fig.colorbar(sc, ax=axes, shrink=0.85, label=r"$\log_{10}\rho$")
    if title:
        fig.suptitle(f"{title}: particles projected on the x-y plane")
    return save_figure(fig, Path(directory) / name)


def conserved_series(recorder, directory=None, G: float = 1.0) -> dict:
    """Time series of E_kin, E_th, E_pot, E_tot, |P| and L (3-vector).

    Read from ``directory/report.json`` (the simulation's own numbers) when
    it is there and matches the frames; otherwise computed from the frames
    with a direct-sum potential.
    """
    rep = Path(directory) / "report.json" if directory else None
    if rep is not None and rep.exists():
        try:
            rows = json.loads(rep.read_text())["conserved"]
        except (ValueError, KeyError):
            rows = []
        if rows and len(rows) == len(recorder.frames):
            return {"t": np.array([r["t"] for r in rows]),
                    **{k: np.array([r[k] for r in rows])
                       for k in ("E_kin", "E_th", "E_pot", "E_tot")},
                    "P": np.array([r["momentum"] for r in rows]),
                    "L": np.array([r.get("angular_momentum", [0, 0, 0]) for r in rows])}
    from sphkit.analysis.remnant import potential_from

    out = {k: [] for k in ("E_kin", "E_th", "E_pot", "E_tot", "P", "L")}
    for fr in recorder.frames:
        m, x, v = fr["m"], fr["x"], fr["v"]
        ek = 0.5 * float(np.sum(m * np.einsum("ij,ij->i", v, v)))
        et = float(np.sum(m * fr["u"]))
        ep = 0.5 * float(np.sum(m * potential_from(x, m, fr["h"], np.ones(m.size, bool), G)))
        out["E_kin"].append(ek)
        out["E_th"].append(et)
        out["E_pot"].append(ep)
        out["E_tot"].append(ek + et + ep)
        out["P"].append((m[:, None] * v).sum(axis=0))
        out["L"].append(np.cross(x, m[:, None] * v).sum(axis=0))
    return {"t": np.array(recorder.times), **{k: np.array(v) for k, v in out.items()}}


def remnant_series(recorder, G: float = 1.0, every_frame: bool | None = None,
                   link: float | None = REMNANT_LINK) -> list:
    """The largest bound remnant at each output time (or only the last, for large N).

    ``link``: friends-of-friends linking length in h (see
    :func:`sphkit.analysis.remnant.largest_remnant`), so that a detached
    companion is not counted as part of the remnant."""
    from sphkit.analysis.remnant import largest_remnant

    frames = recorder.frames
    if not frames:
        return []
    n = frames[0]["m"].size
    every = n < REMNANT_EVERY_FRAME_BELOW if every_frame is None else every_frame
    ks = range(len(frames)) if every else [len(frames) - 1]
    out = []
    for k in ks:
        fr = frames[k]
        res = largest_remnant(fr["x"], fr["v"], fr["m"], fr["h"], G=G, rho=fr["rho"],
                              link=link)
        out.append((recorder.times[k], res))
    return out


def conserved_figure(recorder, directory, G: float = 1.0, remnant: bool = False,
                     name: str = "conserved.png", series=None, remnants=None,
                     cores=None) -> Path:
    """Energies; the relative drifts of E_tot, L and P (log scale); and either the
    remnant's, ejecta's and debris' mass fractions (with the number of dense
    cores, ``cores``, if given) or the angular momentum against time."""
    plt = _plt()
    s = series if series is not None else conserved_series(recorder, directory, G)
    fig, axes = plt.subplots(1, 3, figsize=(13.5, 3.8), constrained_layout=True)
    t = s["t"]
    ax = axes[0]
    for k, style in (("E_kin", "-"), ("E_th", "--"), ("E_pot", ":"), ("E_tot", "-")):
        ax.plot(t, s[k], style, lw=2 if k == "E_tot" else 1.2, label=k)
    ax.set_xlabel("t")
    ax.set_ylabel("energy")
    ax.legend(fontsize=8)
    ax = axes[1]
    tiny = 1e-17
    e0, L, P = s["E_tot"][0], s["L"], s["P"]
    mscale = float(np.sum(recorder.frames[0]["m"]
                          * np.linalg.norm(recorder.frames[0]["v"], axis=1))) or 1.0
    lscale = float(np.linalg.norm(L[0])) or 1.0
    later = slice(1, None)  # the drift is zero at t0
    ax.semilogy(t[later], np.maximum(np.abs(s["E_tot"] - e0) / max(abs(e0), 1e-300),
                                     tiny)[later], "o-", ms=3, label=r"$|E - E_0|/|E_0|$")
    ax.semilogy(t[later], np.maximum(np.linalg.norm(L - L[0], axis=1) / lscale,
                                     tiny)[later], "s--", ms=3, label=r"$|L - L_0|/|L_0|$")
    ax.semilogy(t[later], np.maximum(np.linalg.norm(P - P[0], axis=1) / mscale,
                                     tiny)[later], "^:", ms=3,
                label=r"$|P - P_0|/\sum m|v|_0$")
    ax.set_xlabel("t")
    ax.set_ylabel("relative drift")
    ax.legend(fontsize=8)
    ax = axes[2]
    if remnant:
        rem = remnants if remnants is not None else remnant_series(recorder, G)
        mt = float(recorder.frames[0]["m"].sum())
        tr = [r[0] for r in rem]
        ax.plot(tr, [r[1].mass / mt for r in rem], "o-", label="bound remnant")
        ax.plot(tr, [r[1].ejected_mass / mt for r in rem], "s--", label="ejected")
        ax.plot(tr, [r[1].debris_mass / mt for r in rem], "^:", label="bound debris")
        ax.set_ylim(-0.02, 1.02)
        ax.set_ylabel("fraction of the total mass")
        if cores is not None:
            ax2 = ax.twinx()
            ax2.step(tr, cores, "k-", where="mid", lw=0.8, alpha=0.6)
            ax2.set_ylabel("dense cores (black)")
            ax2.set_ylim(0, max(cores + [2]) + 0.5)
    else:
        for k, lab in ((0, "$L_x$"), (1, "$L_y$"), (2, "$L_z$")):
            ax.plot(t, L[:, k], label=lab)
        ax.set_ylabel("angular momentum")
    ax.set_xlabel("t")
    ax.legend(fontsize=8, loc="center right")
    return save_figure(fig, Path(directory) / name)


def profile_figure(recorder, directory, M: float, R: float, name: str = "profile.png") -> Path:
    """SPH density against radius at the first and last output, with the n = 1 profile."""
    from .planet import polytrope_density

    plt = _plt()
    fig, ax = plt.subplots(figsize=(5.5, 4), constrained_layout=True)
    for k, style in ((0, "."), (len(recorder.frames) - 1, "x")):
        fr = recorder.frames[k]
        c = np.average(fr["x"], axis=0, weights=fr["m"])
        r = np.linalg.norm(fr["x"] - c, axis=1)
        ax.plot(r / R, fr["rho"] / (M / R**3), style, ms=2.5, alpha=0.6,
                label=f"SPH, t = {recorder.times[k]:.3g}")
    rr = np.linspace(0, 1, 200)
    ax.plot(rr, polytrope_density(rr), "k-", lw=1.5, label=r"$\rho_c \sin(\pi r/R)/(\pi r/R)$")
    ax.set_xlabel("r / R")
    ax.set_ylabel(r"$\rho\ /\ (M/R^3)$")
    ax.legend(fontsize=8)
    return save_figure(fig, Path(directory) / name)


def write_analysis(recorder, directory, G: float = 1.0, setup: dict | None = None,
                   body=None, name: str = "analysis.json", remnants=None) -> Path:
    """``analysis.json``: set-up record, remnant/ejecta/spin per output time, composition."""
    from sphkit.io.atomic import write_json

    rem = remnants if remnants is not None else remnant_series(recorder, G)
    mt = float(recorder.frames[0]["m"].sum()) if recorder.frames else 0.0
    from sphkit.analysis.remnant import dense_cores

    times = list(recorder.times)
    rows = []
    for t, r in rem:
        row = {"t": t, **r.summary(mt)}
        fr = recorder.frames[times.index(t)]
        cores = dense_cores(fr["x"], fr["m"], fr["h"], fr["rho"])
        row["n_cores"] = len(cores)
        row["n_cores_in_remnant"] = sum(int((c & r.bound).any()) for c in cores)
        if body is not None and len(body) == r.bound.size:
            m = recorder.frames[0]["m"]
            row["remnant_from_planet2"] = float(m[r.bound & (body == 1)].sum()
                                                / max(r.mass, 1e-300))
        rows.append(row)
    return write_json(Path(directory) / name, {"setup": setup or {}, "total_mass": mt,
                                               "remnant": rows})
