"""Maps from saved sweeps: a 2-D slice of a margin with its zero contour.

:func:`plot_slice` takes a grid sweep (``taskfn sweep --grid``), selects one
output and quantity, holds every grid parameter other than ``x`` and ``y``
at the grid value nearest to the requested one (default: nearest to 0), and
draws the margin as a colour map with the contour ``quantity = margin``
(the boundary of the region where the paper's condition holds), traced on
at most :data:`CONTOUR_MAX` grid points per axis.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import xarray as xr

from toolkit.errors import InputError
from toolkit.io import atomic_path
from toolkit.paper.positivity import holds

#: largest number of grid points per axis used to trace the contour
CONTOUR_MAX = 1024
#: largest number of grid points per axis drawn in the image
IMAGE_MAX = 2048


def slice2d(ds: xr.Dataset, output: str, quantity: str = "lambda_min_sym", x: str | None = None,
            y: str | None = None, at: Mapping[str, float] | None = None) -> xr.DataArray:
    """The 2-D slice ``quantity(y, x)`` of ``output`` (other grid parameters at ``at`` or nearest 0)."""
    if quantity not in ds.data_vars:
        raise InputError(f"quantity {quantity!r} not in the results (have: {', '.join(map(str, ds.data_vars))})")
    outs = [str(o) for o in ds["output"].values]
    if output not in outs:
        raise InputError(f"output {output!r} not in the results (have: {', '.join(outs)})")
    da = ds[quantity].sel(output=output)
    grid = [d for d in da.dims]
    if "sample" in grid:
        raise InputError("a map needs a grid sweep (taskfn sweep --grid), not samples")
    if len(grid) < 2:
        raise InputError(f"a map needs a grid over ≥ 2 parameters; this one varies {grid}")
    x = x or grid[-1]
    y = y or grid[-2]
    for p in (x, y):
        if p not in grid:
            raise InputError(f"parameter {p!r} is not a grid dimension (have: {', '.join(grid)})")
    if x == y:
        raise InputError("x and y must differ")
    sel = {}
    for d in grid:
        if d in (x, y):
            continue
        v = (at or {}).get(d, 0.0)
        sel[d] = float(ds[d].values[np.argmin(np.abs(ds[d].values - v))])
    return da.sel(sel).transpose(y, x)


def plot_slice(ds: xr.Dataset, path: str | Path, output: str, quantity: str = "lambda_min_sym",
               x: str | None = None, y: str | None = None, at: Mapping[str, float] | None = None,
               margin: float | None = None) -> dict:
    """Write a PNG/SVG map of a 2-D slice with the contour ``quantity = margin``.

    Returns a dict describing the map (output, quantity, axes, held values,
    min/max, fraction of the slice where the condition holds, path).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    if path.suffix.lower() not in (".png", ".svg", ".pdf"):
        raise InputError(f"{path}: the map must be .png, .svg or .pdf")
    m = float(ds.attrs.get("margin", 0.0)) if margin is None else float(margin)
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
    pc = ax.imshow(Z[::iy, ::ix], origin="lower", aspect="auto", cmap="RdYlGn", interpolation="nearest",
                   extent=(X[0] - dx, X[-1] + dx, Y[0] - dy, Y[-1] + dy))
    cb = fig.colorbar(pc, ax=ax)
    unit = str(ds["output_units"].sel(output=output).values)
    cb.set_label(f"{quantity} of M_{output} [{unit}]")
    if np.nanmin(Z) <= m <= np.nanmax(Z) and min(Z.shape) >= 2:
        # the contour is traced on at most CONTOUR_MAX points per axis (the picture has fewer pixels)
        sy, sx = (max(1, -(-n // CONTOUR_MAX)) for n in Z.shape)
        cs = ax.contour(X[::sx], Y[::sy], Z[::sy, ::sx], levels=[m], colors="k", linewidths=1.5)
        ax.clabel(cs, fmt={m: f"{m:g}"})
    ax.set_xlabel(f"{xk} [{ds[xk].attrs.get('units', '')}]")
    ax.set_ylabel(f"{yk} [{ds[yk].attrs.get('units', '')}]")
    held = {d: float(sl.coords[d].values) for d in sl.coords if d not in (xk, yk, "output", "output_units") and sl.coords[d].ndim == 0}
    ax.set_title(f"{ds.attrs.get('system_name', '')}: {quantity}(M_{output})" + (f"\nheld: {json.dumps(held)}" if held else ""), fontsize=9)
    fig.tight_layout()
    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format=path.suffix[1:].lower())
    finally:
        plt.close(fig)
    return {"path": str(path), "output": output, "quantity": quantity, "x": xk, "y": yk, "held": held,
            "min": float(np.nanmin(Z)), "max": float(np.nanmax(Z)), "margin": m,
            "fraction_holding": float(np.mean(holds(Z, m))), "units": unit}
