"""Figures of the tuning study (matplotlib, headless; written atomically).

* ``spectral_radius.png`` — worst ρ per vision period against λ for every
  combination (multi-rate; single-rate d = 0, 1 for vision-only ones), with
  λ_max, the fastest λ and the chosen λ.
* ``convergence.png`` — feature error [px] against time for the worst
  sample of each combination (six initial directions).
* ``force_region_<sensor>.png`` — stability region of the force loop in
  (λ, b) for k in its range, with and without the robot lag; the design point.
* ``friction_<sensor>.png`` — static positioning error and residual force
  against the dead-zone (eq. 28).
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from toolkit.io import atomic_path


def _save(fig, path: Path) -> Path:
    try:
        with atomic_path(path, suffix=".png") as tmp:
            fig.savefig(tmp, dpi=110, bbox_inches="tight")
    finally:
        plt.close(fig)
    return path


def spectral_radius(curves: dict, path: Path) -> Path:
    fig, ax = plt.subplots(figsize=(7, 4.2))
    for c, d in curves["radius"].items():
        (ln,) = ax.plot(d["lambdas"], d["rho"], label=f"{c}: multi-rate")
        for dd, r in d.get("single", {}).items():
            ax.plot(d["lambdas"], r, ls="--" if dd == 0 else ":", color=ln.get_color(), label=f"{c}: single-rate d={dd}")
        ax.axvline(d["lambda_max"], color=ln.get_color(), lw=0.8, ls="-.")
    lam = max(d["lambdas"].max() for d in curves["radius"].values())
    chosen = next(iter(curves["radius"].values()))
    ax.axvline(chosen["lambda_design"], color="k", lw=1)
    ax.axhline(1.0, color="r", lw=0.8)
    ax.set_xlabel("λ [1/s]")
    ax.set_ylabel("worst ρ per vision period")
    ax.set_ylim(0, 1.5)
    ax.set_xlim(0, lam)
    ax.set_title("Sampled-data stability: spectral radius vs gain (dash-dot: λ_max, black: design)")
    ax.legend(fontsize=7)
    return _save(fig, path)


def convergence(curves: dict, path: Path, target_px: float) -> Path:
    fig, ax = plt.subplots(figsize=(7, 4.2))
    for c, d in curves["convergence"].items():
        px = d["px"]
        (ln,) = ax.semilogy(d["t_s"], px[0], label=f"{c} (sample {d['sample']})")
        for row in px[1:]:
            ax.semilogy(d["t_s"], row, color=ln.get_color(), lw=0.7)
    ax.axhline(target_px, color="r", lw=0.8)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("feature error ‖s − s*‖∞ [px]")
    ax.set_title("Convergence of the multi-rate loop at the design gain (worst sample, 6 directions)")
    ax.legend(fontsize=8)
    return _save(fig, path)


def force_region(d: dict, sensor: str, path: Path) -> Path:
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    L, B = np.meshgrid(d["lambdas"], d["b"])
    cs = ax.contourf(L, B, np.minimum(d["rho"], 1.5), levels=np.linspace(0, 1.5, 16), cmap="viridis")
    fig.colorbar(cs, ax=ax, label="worst ρ per tick (k ∈ range)")
    ax.contour(L, B, d["rho"], levels=[1.0], colors="r")
    ax.contour(L, B, d["rho_no_lag"], levels=[1.0], colors="w", linestyles="--")
    lam, b = d["design"]
    ax.plot([lam], [b], "r*", ms=12)
    ax.set_xlabel("λ [1/s]")
    ax.set_ylabel("b [N·s/m]")
    klo, khi = d["k_range"]
    ax.set_title(f"Force loop '{sensor}': stable above the red line (robot lag); white: no lag\n"
                 f"k ∈ [{klo:.3g}, {khi:.3g}] N/m, κ = {d['kappa']:.3g}; ★ design")
    return _save(fig, path)


def friction(d: dict, sensor: str, path: Path) -> Path:
    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    for mu, err in zip(d["mu"], d["static_error_mm"]):
        ax.plot(d["dead_zone_N"], err, label=f"μ = {mu:.3g}")
    ax.set_xlabel("force dead-zone δ [N]")
    ax.set_ylabel("static tangential error left by friction [mm]")
    ax2 = ax.twinx()
    ax2.plot(d["dead_zone_N"], d["residual_force_N"], "k--", label="residual force allowed")
    ax2.set_ylabel("residual contact force [N]")
    if "design_N" in d:
        ax.axvline(d["design_N"], color="r", lw=1, label=f"design δ = {d['design_N']:.3g} N")
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title(f"Friction vs dead-zone ('{sensor}', eq. 28, velocity = force / damping)")
    return _save(fig, path)


def all_plots(curves: dict, outdir: str | Path, lam: float, target_px: float) -> list[Path]:
    """Write every figure of a study into ``outdir``; returns the paths."""
    out = Path(outdir)
    paths = []
    if "radius" in curves:
        paths.append(spectral_radius(curves, out / "spectral_radius.png"))
    if "convergence" in curves:
        paths.append(convergence(curves, out / "convergence.png", target_px))
    for n, d in curves.get("force", {}).items():
        paths.append(force_region(d, n, out / f"force_region_{n}.png"))
    for n, d in curves.get("friction", {}).items():
        paths.append(friction(d, n, out / f"friction_{n}.png"))
    return paths
