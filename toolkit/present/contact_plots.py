"""The insertion region of a design (:func:`toolkit.study.contact.insertion_study`), as a figure.

One panel per tilt of the grid: the lateral offset of the start against its
height above the goal, each grid point coloured by the route the analysis
predicts (direct entry, sliding in from the face, blocked on the face, tilted
at the chamfer), the lead-in cone of direct entry and the approach envelope.
Optional simulated outcomes (``analyses/contact_region.py``) are drawn on top:
a filled marker inserted, an open one did not.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from toolkit.present.robust_plots import _fig, _save

#: colour of each route of :class:`toolkit.analysis.contact_phase.RegionPoint`
ROUTE_COLOURS = {"direct": "#1b9e77", "face": "#66a61e", "blocked": "#d95f02", "tilted": "#7570b3",
                 "stalled": "#e7298a", "wedged": "#e6ab02", "unreached": "#666666"}
ROUTE_LABELS = {"direct": "inserts: lands on the chamfer", "face": "inserts: slides in from the face",
                "blocked": "blocked on the top face", "tilted": "tilts beyond entry at the chamfer",
                "stalled": "stalls at the entrance (push too weak)",
                "wedged": "wedges in the hole (the goal's tilt above Whitney's)",
                "unreached": "does not reach the face in 8 time constants"}


def region_figure(pair: dict, path: str | Path, title: str = "", simulated: Sequence[dict] = ()) -> Path:
    """Write the region of one (combination, force sensor) pair; returns the path.

    Parameters
    ----------
    pair : dict
        One entry of ``insertion_study(...)["pairs"]``.
    path : str or Path
        ``.png``, ``.svg`` or ``.pdf`` (written atomically).
    simulated : sequence of dict, optional
        ``{"lateral_mm", "height_mm", "tilt_deg", "inserted"}`` per simulated start.
    """
    plt = _fig()
    fig = region_plot(pair, title, simulated)
    _save(fig, path)
    plt.close(fig)
    return Path(path)


def region_plot(pair: dict, title: str = "", simulated: Sequence[dict] = ()):
    """The figure of :func:`region_figure` (a matplotlib Figure, not saved)."""
    plt = _fig()
    pts = pair["region"]["points"]
    tilts = sorted({p.tilt for p in pts})
    env, wp = pair["envelope"], pair["work_piece"]
    fig, axes = plt.subplots(1, len(tilts), figsize=(4.2 * len(tilts), 4.0), squeeze=False, sharey=True)
    for ax, t in zip(axes[0], tilts):
        sel = [p for p in pts if p.tilt == t]
        for route, col in ROUTE_COLOURS.items():
            q = [p for p in sel if p.route == route]
            if q:
                ax.scatter([p.lateral * 1e3 for p in q], [p.height * 1e3 for p in q], s=60, c=col, marker="s",
                           label=ROUTE_LABELS[route])
        h = np.linspace(wp.insertion_depth * 1e3 + 1e-3, env["height_mm"] * 1.05, 50)
        ax.plot(wp.lead_in * 1e3 * h / (wp.insertion_depth * 1e3), h, "k--", lw=1,
                label="direct entry limit (tilt 0)")
        ax.add_patch(plt.Rectangle((0, 0), env["lateral_mm"], env["height_mm"], fill=False, ec="k", lw=1.5,
                                   label="approach envelope"))
        big = pair.get("largest")
        if big is not None and 0 < big["share"] < 1 and np.degrees(t) <= big["tilt_deg"] + 1e-9:   # its tilts only
            ax.add_patch(plt.Rectangle((0, 0.5 * big["height_mm"]), big["lateral_mm"], 0.5 * big["height_mm"],
                                       fill=False, ec="tab:green", lw=1.5, ls="--",
                                       label=f"largest envelope that inserts (tilt ≤ {big['tilt_deg']:.2g}°)"))
        for s in simulated:
            if abs(s["tilt_deg"] - np.degrees(t)) < 0.5:
                ax.scatter([s["lateral_mm"]], [s["height_mm"]], s=110, marker="o", facecolors="k" if s["inserted"]
                           else "none", edgecolors="k", lw=1.5)
        ax.set_xlim(-2, env["lateral_mm"] * 1.1 + 2)
        ax.set_ylim(0, env["height_mm"] * 1.1)
        ax.set_title(f"start tilted {np.degrees(t):.0f}°")
        ax.set_xlabel("lateral offset of the start [mm]")
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("height of the flange above its goal [mm]")
    if simulated:
        axes[0][0].scatter([], [], s=110, marker="o", c="k", label="DART: inserted")
        axes[0][0].scatter([], [], s=110, marker="o", facecolors="none", edgecolors="k", label="DART: not inserted")
    legend: dict = {}               # every panel's routes (a route may appear in one tilt's panel only)
    for ax in axes[0]:
        for h_, l_ in zip(*ax.get_legend_handles_labels()):
            legend.setdefault(l_, h_)
    fig.legend(list(legend.values()), list(legend), loc="lower center", ncol=3, fontsize=8, frameon=False)
    f = pair["face"]
    fig.suptitle(title or (f"insertion region (B = {pair['gains'].b_force:.3g} N·s/m, dead-zones "
                           f"{pair['gains'].dz_force:.3g} lateral / {pair['gains'].dz_n:.3g} axial N, {pair['gains'].dz_torque:.3g} N·m): on the face "
                           f"N = {f.normal_force:.3g} N, rests ≤ {f.x_rest * 1e3:.2g} mm off"), fontsize=10)
    fig.tight_layout(rect=(0, 0.12, 1, 0.95))
    return fig
