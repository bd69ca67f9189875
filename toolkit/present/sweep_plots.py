"""Maps from saved sweeps: a 2-D slice of a margin with its zero contour.

:func:`plot_slice` takes a grid sweep (``taskfn sweep --grid``), selects one
output and quantity, holds every grid parameter other than ``x`` and ``y``
at the grid value nearest to the requested one (default: nearest to 0), and
draws the margin as a colour map with the contour ``quantity = margin``
(the boundary of the region where the paper's condition holds), traced on
at most :data:`CONTOUR_MAX` grid points per axis.

The colour map is diverging and centred on the margin (by default the
positivity rule's :data:`~toolkit.paper.positivity.DEFAULT_MARGIN`, i.e.
zero): blue where the condition holds, red where it fails, white at the
margin, so a slice that holds everywhere is blue throughout, however
small its spread of values.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import xarray as xr

from toolkit.errors import InputError
from toolkit.io import atomic_path
from toolkit.paper.positivity import DEFAULT_MARGIN, check_margin, holds

#: largest number of grid points per axis used to trace the contour
CONTOUR_MAX = 1024
#: largest number of grid points per axis drawn in the image
IMAGE_MAX = 2048
#: smallest half-range of the colour scale about the margin (relative to max(1, |margin|))
COLOUR_MIN_HALFRANGE = 1e-3
#: iso-lines are drawn when the slice's spread exceeds this (relative to max(1, max |value|)): not on round-off
ISO_MIN_SPREAD = 1e-9


def slice2d(ds: xr.Dataset, output: str, quantity: str | None = None, x: str | None = None,
            y: str | None = None, at: Mapping[str, float] | None = None) -> xr.DataArray:
    """The 2-D slice ``quantity(y, x)`` of ``output`` (other grid parameters at ``at`` or nearest 0;
    ``quantity`` default: the first in the results, ``lambda_min_sym`` or ``directional``).

    Raises
    ------
    InputError
        An unknown quantity or output, axes that are not two grid dimensions with ≥ 2 points, a key of
        ``at`` that is not a grid dimension or is one of the axes.
    """
    quantity = quantity or first_quantity(ds)
    if quantity not in ds.data_vars:
        raise InputError(f"quantity {quantity!r} not in the results (have: {', '.join(map(str, ds.data_vars))})")
    outs = [str(o) for o in ds["output"].values]
    if output not in outs:
        raise InputError(f"output {output!r} not in the results (have: {', '.join(outs)})")
    da = ds[quantity].sel(output=output)
    grid = [d for d in da.dims]
    if "sample" in grid:
        raise InputError("a map needs a grid sweep (taskfn sweep --grid), not samples")
    # default axes: the last two grid parameters with ≥ 2 points (a 1-point axis is held at its value)
    wide = [d for d in grid if da.sizes[d] >= 2]
    if len(wide) < 2 and (x is None or y is None):
        raise InputError(f"a map needs a grid with ≥ 2 points on each of two parameters; this one has "
                         f"{', '.join(f'{d}: {da.sizes[d]}' for d in grid)}")
    x = x or next(d for d in reversed(wide) if d != y)
    y = y or next(d for d in reversed(wide) if d != x)
    for p in (x, y):
        if p not in grid:
            raise InputError(f"parameter {p!r} is not a grid dimension (have: {', '.join(grid)})")
        if da.sizes[p] < 2:
            raise InputError(f"parameter {p!r} has 1 grid point; a map axis needs ≥ 2")
    if x == y:
        raise InputError("x and y must differ")
    for k in at or {}:   # a held value that holds nothing is a typo, not a default
        if k not in grid:
            raise InputError(f"at {k!r}: not a grid dimension of the results (grid dimensions: {', '.join(grid)})")
        if k in (x, y):
            raise InputError(f"at {k!r}: is the map's {'x' if k == x else 'y'} axis; 'at' holds the other grid "
                             f"dimensions ({', '.join(d for d in grid if d not in (x, y)) or 'none'})")
    sel = {}
    for d in grid:
        if d in (x, y):
            continue
        v = (at or {}).get(d, 0.0)
        sel[d] = float(ds[d].values[np.argmin(np.abs(ds[d].values - v))])
    return da.sel(sel).transpose(y, x)


def _marks(ax, X: np.ndarray, Y: np.ndarray, Z: np.ndarray, finite: np.ndarray, m: float, quantity: str,
           unit: str) -> tuple[bool, list]:
    """The margin contour (where the slice crosses it), labelled iso-lines and the minimum's marker.

    Returns whether the slice crosses the margin and the legend handles.
    """
    from matplotlib.lines import Line2D

    crosses = bool(finite.size) and finite.min() <= m <= finite.max() and min(Z.shape) >= 2
    handles = []
    if crosses:
        # the contour is traced on at most CONTOUR_MAX points per axis (the picture has fewer pixels)
        sy, sx = (max(1, -(-n // CONTOUR_MAX)) for n in Z.shape)
        cs = ax.contour(X[::sx], Y[::sy], Z[::sy, ::sx], levels=[m], colors="k", linewidths=1.5)
        ax.clabel(cs, fmt={m: f"{m:g}"})
        handles.append(Line2D([], [], color="k", lw=1.5, label=f"{quantity} = margin {m:g} (boundary)"))
    spread = float(finite.max() - finite.min()) if finite.size else 0.0
    if spread > ISO_MIN_SPREAD * max(1.0, float(np.max(np.abs(finite)))) and min(Z.shape) >= 2:
        # thin iso-lines show where the value is small even when the whole slice is one colour
        sy, sx = (max(1, -(-n // CONTOUR_MAX)) for n in Z.shape)
        lv = np.linspace(finite.min(), finite.max(), 7)[1:-1]
        ci = ax.contour(X[::sx], Y[::sy], Z[::sy, ::sx], levels=lv, colors="0.55", linewidths=0.7)
        ax.clabel(ci, fmt="%.4g", fontsize=7)
        handles.append(Line2D([], [], color="0.55", lw=0.7, label=f"iso-lines of {quantity} (labelled)"))
    if finite.size:
        j, i = np.unravel_index(np.nanargmin(np.where(np.isfinite(Z), Z, np.inf)), Z.shape)
        short_unit = "" if unit == "1" or len(unit) > 6 else f" {unit}"
        (mk,) = ax.plot([X[i]], [Y[j]], "kx", ms=9, mew=2, clip_on=False, zorder=5,
                        label=f"minimum {Z[j, i]:.4g}{short_unit}")
        handles.append(mk)
    return crosses, handles


def _of(quantity: str, output: str, title: bool = True) -> str:
    """``lambda_min_sym(M_left)`` (title) or ``lambda_min_sym of M_left`` (colour bar); for 2.5-D
    ``μ = min ξᵀg(ξ) of left (directional)``."""
    if quantity == "directional":
        return f"μ = min ξᵀg(ξ) of {output} (directional)"
    return f"{quantity}(M_{output})" if title else f"{quantity} of M_{output}"


def first_quantity(ds: xr.Dataset) -> str:
    """The results' first margin: ``lambda_min_sym`` (or ``min_real_eig``) of a 2-D sweep, ``directional`` of a
    2.5-D one."""
    return next((q for q in ("lambda_min_sym", "min_real_eig", "directional") if q in ds.data_vars),
                str(next(iter(ds.data_vars))))


def plot_slice(ds: xr.Dataset, path: str | Path, output: str, quantity: str | None = None,
               x: str | None = None, y: str | None = None, at: Mapping[str, float] | None = None,
               margin: float | None = None) -> dict:
    """Write a PNG/SVG map of a 2-D slice with the contour ``quantity = margin``.

    Returns a dict describing the map (output, quantity, axes, held values,
    min/max, fraction of the slice where the condition holds, path).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import CenteredNorm

    path = Path(path)
    if path.suffix.lower() not in (".png", ".svg", ".pdf"):
        raise InputError(f"{path}: the map must be .png, .svg or .pdf")
    m = float(ds.attrs.get("margin", DEFAULT_MARGIN)) if margin is None else check_margin(margin)
    quantity = quantity or first_quantity(ds)
    sl = slice2d(ds, output, quantity, x, y, at)
    yk, xk = sl.dims
    Z = np.asarray(sl.values, float)
    X, Y = np.asarray(ds[xk].values), np.asarray(ds[yk].values)
    fig, ax = plt.subplots(figsize=(6.4, 5.0), dpi=120)
    # grid axes are evenly spaced (linspace): an image is exact and fast at any size
    dx = (X[-1] - X[0]) / max(len(X) - 1, 1) / 2 or 0.5
    dy = (Y[-1] - Y[0]) / max(len(Y) - 1, 1) / 2 or 0.5
    # the picture has < 1000 pixels per axis: draw every s-th grid point (nearest), at most IMAGE_MAX per axis
    iy, ix = (max(1, -(-n // IMAGE_MAX)) for n in Z.shape)
    finite = Z[np.isfinite(Z)]
    # diverging colours centred on the margin: white at the margin, blue where the condition holds, red where not
    # (at least ±COLOUR_MIN_HALFRANGE: a slice within round-off of the margin is white, not saturated)
    half = float(np.max(np.abs(finite - m))) if finite.size else 1.0
    norm = CenteredNorm(vcenter=m, halfrange=max(half, COLOUR_MIN_HALFRANGE * max(1.0, abs(m))))
    pc = ax.imshow(Z[::iy, ::ix], origin="lower", aspect="auto", cmap="RdBu", norm=norm, interpolation="nearest",
                   extent=(X[0] - dx, X[-1] + dx, Y[0] - dy, Y[-1] + dy))
    cb = fig.colorbar(pc, ax=ax)
    unit = str(ds["output_units"].sel(output=output).values)
    cb.set_label(f"{_of(quantity, output, title=False)} [{unit}]".replace(" [mixed ", "\n[mixed ")
                 + f"\n(blue: ≥ margin {m:g}, condition holds; red: fails)", fontsize=8)
    cb.ax.axhline(m, color="k", lw=1.5)
    crosses, handles = _marks(ax, X, Y, Z, finite, m, quantity, unit)
    if handles:
        # under the axes: never over the data
        ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=min(len(handles), 3),
                  fontsize=7.5, frameon=False)
    if not finite.size:
        verdict = "no finite value in the slice"
    elif crosses:
        verdict = f"holds on {100 * float(np.mean(holds(Z, m))):.1f} % of the slice"
    else:
        verdict = ("holds on the whole slice" if finite.min() >= m else "fails on the whole slice") + \
            f" (min {finite.min():.4g}, max {finite.max():.4g}; margin {m:g}: no boundary to draw)"
    ax.set_xlabel(f"{xk} [{ds[xk].attrs.get('units', '')}]")
    ax.set_ylabel(f"{yk} [{ds[yk].attrs.get('units', '')}]")
    held = {d: float(sl.coords[d].values) for d in sl.coords if d not in (xk, yk, "output", "output_units") and sl.coords[d].ndim == 0}
    ax.set_title(f"{ds.attrs.get('system_name', '')}: {_of(quantity, output)}\n{verdict}"
                 + (f"\nheld: {json.dumps(held)}" if held else ""), fontsize=9)
    fig.tight_layout()
    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format=path.suffix[1:].lower(), bbox_inches="tight")
    finally:
        plt.close(fig)
    return {"path": str(path), "output": output, "quantity": quantity, "x": xk, "y": yk, "held": held,
            "min": float(np.nanmin(Z)), "max": float(np.nanmax(Z)), "margin": m,
            "fraction_holding": float(np.mean(holds(Z, m))), "units": unit}
