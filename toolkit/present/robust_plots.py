"""Pictures of the robustness results (matplotlib, headless), written atomically.

* :func:`margin_map` — ``λ_min(sym M)`` over two error parameters (the others
  fixed), the zero contour, and optionally certified cells shaded, a point
  (worst case) and a box (the box at the robustness radius).
* :func:`plot_domain` — the convergence domain as 2-D slices of poses.
"""

from __future__ import annotations

import io
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from toolkit.analysis.robust.worstcase import condition_value
from toolkit.errors import InputError
from toolkit.io import write_bytes_atomic
from toolkit.paper.system import System


def _fig():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: str | Path) -> None:
    p = Path(path)
    fmt = p.suffix.lower().lstrip(".")
    if fmt not in ("png", "svg", "pdf"):
        raise InputError(f"plot: {p}: the file name must end in .png, .svg or .pdf")
    buf = io.BytesIO()
    fig.savefig(buf, format=fmt, dpi=130, bbox_inches="tight")
    write_bytes_atomic(p, buf.getvalue())


def margin_grid(system: System, output: str, keys: Sequence[str], lo, hi, fixed: Mapping[str, float] | None = None, n: int = 121, condition: str = "sym"):
    """``λ`` over an ``n × n`` grid of two parameters (file units); returns (x, y, Λ[i, j] at (x_i, y_j))."""
    box = system.box
    i, j = box.index(keys[0]), box.index(keys[1])
    x = np.linspace(lo[0], hi[0], n)
    y = np.linspace(lo[1], hi[1], n)
    X, Y = np.meshgrid(x, y, indexing="ij")
    th = np.tile(system.errors_from_dict(dict(fixed or {})), (X.size, 1))
    th[:, i], th[:, j] = X.ravel(), Y.ravel()
    lam = condition_value(system.evaluate(th)[output], condition).reshape(n, n)
    return x, y, lam


def margin_map(
    system: System,
    output: str,
    keys: Sequence[str],
    lo,
    hi,
    path: str | Path,
    *,
    fixed: Mapping[str, float] | None = None,
    cells=None,
    point=None,
    box=None,
    title: str = "",
    condition: str = "sym",
) -> None:
    """Write a margin map with its zero contour.

    Parameters
    ----------
    keys : two "sensor.param"
    lo, hi : (2,) ranges (file units)
    cells : sequence of Cell, optional
        Certified cells shaded green, refuted red, undecided grey.
    point : (2,), optional
        Marked with a cross (e.g. the worst case).
    box : ((lo0, hi0), (lo1, hi1)), optional
        Drawn as a dashed rectangle (e.g. the box at the robustness radius).
    """
    plt = _fig()
    from matplotlib.patches import Rectangle

    x, y, lam = margin_grid(system, output, keys, lo, hi, fixed, condition=condition)
    fig, ax = plt.subplots(figsize=(6.4, 5.2))
    vmax = np.nanmax(np.abs(lam[np.isfinite(lam)])) if np.isfinite(lam).any() else 1.0
    im = ax.pcolormesh(x, y, lam.T, cmap="RdBu", vmin=-vmax, vmax=vmax, shading="auto")
    fig.colorbar(im, ax=ax, label="λ_min(sym M)" if condition == "sym" else "min Re eig M")
    if np.nanmin(lam) < 0 < np.nanmax(lam):
        cs = ax.contour(x, y, lam.T, levels=[0.0], colors="k", linewidths=1.5)
        ax.clabel(cs, fmt="0")
    colors = {"certified": ("#2ca02c", 0.35), "refuted": ("#d62728", 0.35), "undecided": ("#7f7f7f", 0.25)}
    for c in cells or ():
        col, a = colors[c.status]
        ax.add_patch(Rectangle((c.lo[0], c.lo[1]), c.hi[0] - c.lo[0], c.hi[1] - c.lo[1], facecolor=col, alpha=a, edgecolor=col, lw=0.3))
    if point is not None:
        ax.plot([point[0]], [point[1]], "kx", ms=10, mew=2, label="worst case")
        ax.legend(loc="upper right")
    if box is not None:
        (a0, b0), (a1, b1) = box
        ax.add_patch(Rectangle((a0, a1), b0 - a0, b1 - a1, fill=False, ls="--", lw=1.5, edgecolor="k"))
    units = [system.box.params[system.box.index(k)].unit for k in keys]
    ax.set_xlabel(f"{keys[0]} [{units[0]}]")
    ax.set_ylabel(f"{keys[1]} [{units[1]}]")
    ax.set_title(title or f"{output}: margin map")
    _save(fig, path)
    plt.close(fig)


def plot_domain(dom, path: str | Path, title: str = "") -> None:
    """The convergence domain as slices: λ_min(sym M(pose)) colour, its zero contour, the domain shaded."""
    plt = _fig()
    k = len(dom.slices)
    cols = min(k, 3)
    rows = int(np.ceil(k / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(4.6 * cols, 4.0 * rows), squeeze=False)
    for ax, s in zip(axes.ravel(), dom.slices):
        lam = np.where(s.valid, s.lam, np.nan)
        vmax = np.nanmax(np.abs(lam)) if np.isfinite(lam).any() else 1.0
        ax.pcolormesh(s.x, s.y, lam.T, cmap="RdBu", vmin=-vmax, vmax=vmax, shading="auto")
        if np.nanmin(lam) < 0 < np.nanmax(lam):
            ax.contour(s.x, s.y, np.ma.masked_invalid(lam).T, levels=[0.0], colors="k", linewidths=1.2)
        ax.contourf(s.x, s.y, s.domain.T.astype(float), levels=[0.5, 1.5], colors=["#2ca02c"], alpha=0.35)
        ax.contour(s.x, s.y, s.norm_e.T, levels=[dom.c_star], colors="#2ca02c", linewidths=1.2)
        ax.contourf(s.x, s.y, (~s.valid).T.astype(float), levels=[0.5, 1.5], colors="none", hatches=["//"])
        u = ["mm" if a.startswith("t") else "deg" for a in s.axes]
        ax.set_xlabel(f"{s.axes[0]} [{u[0]}]")
        ax.set_ylabel(f"{s.axes[1]} [{u[1]}]")
    for ax in axes.ravel()[k:]:
        ax.axis("off")
    fig.suptitle(title or f"{dom.output}: convergence domain (green: ‖ê‖ < c* = {dom.c_star:.3g}; black: λ_min = 0; hatched: field of view lost)")
    _save(fig, path)
    plt.close(fig)
