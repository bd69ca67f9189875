"""Figures of the tuning study (matplotlib, headless; written atomically).

* ``spectral_radius.png`` — worst ρ per vision period against λ (log axis)
  for every combination (multi-rate; single-rate d = 0, 1 for vision-only
  ones), with λ_max, the single-rate limits, the fastest λ and the chosen λ,
  each named with its value in the legend.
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


#: colours of the combinations (no red: ρ = 1; no black: the design)
_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:purple", "tab:brown", "tab:cyan", "tab:olive", "tab:pink")


def _first_crossing(lams: np.ndarray, rho: np.ndarray, level: float = 1.0) -> float:
    """Smallest λ where the sampled curve ``rho(lams)`` reaches ``level`` (linear interpolation); NaN if never."""
    lams, rho = np.asarray(lams, float), np.asarray(rho, float)
    above = np.nonzero(rho >= level)[0]
    if not above.size:
        return float("nan")
    i = int(above[0])
    if i == 0:
        return float(lams[0])
    r0, r1 = rho[i - 1], rho[i]
    return float(lams[i - 1] + (level - r0) * (lams[i] - lams[i - 1]) / (r1 - r0))


def spectral_radius(curves: dict, path: Path) -> Path:
    """Worst ρ per vision period against λ [1/s] on a log λ axis, every limit in the legend.

    Per combination: the multi-rate curve (solid), the single-rate models
    d = 0, 1 (dashed, dotted; vision-only combinations) with their limits
    (○ where they reach ρ = 1), λ_max of the multi-rate loop (dash-dot
    vertical) and the fastest λ (▼, smallest ρ). The design λ is the black
    vertical line, ρ = 1 the red horizontal one. A log axis keeps a design
    λ of a few 1/100 s⁻¹ and vision limits of tens of 1/s legible together.
    """
    fig, ax = plt.subplots(figsize=(10, 4.8))
    rad = curves["radius"]
    xs = []   # every abscissa to keep in view [1/s]
    at_design = []   # "c: ρ = …" at the design gain, where the curve reaches it
    lam_d = float(next(iter(rad.values()))["lambda_design"])
    for n, (c, d) in enumerate(rad.items()):
        lams = np.asarray(d["lambdas"], float)
        col = _COLOURS[n % len(_COLOURS)]
        ax.plot(lams, d["rho"], lw=1.6, color=col, zorder=3, label=f"{c}: multi-rate ρ")
        if lams.min() <= lam_d <= lams.max():
            at_design.append(f"{c}: ρ = {float(np.interp(lam_d, lams, d['rho'])):.6g}")
        xs += [lams[lams > 0].min(), lams.max()]
        for dd, r in d.get("single", {}).items():
            ax.plot(lams, r, ls="--" if dd == 0 else ":", color=col, lw=1.1, label=f"{c}: single-rate ρ, delay d={dd}")
            lim = _first_crossing(lams, r)
            if np.isfinite(lim):
                ax.plot([lim], [1.0], "o", mfc="none", mec=col, ms=7, mew=1.5,
                        label=f"{c}: single-rate d={dd} limit ≈ {lim:.3g} 1/s")
                xs.append(lim)
        lm = float(d["lambda_max"])
        if np.isfinite(lm):
            ax.axvline(lm, color=col, lw=1.2, ls="-.", label=f"{c}: λ_max = {lm:.3g} 1/s (multi-rate limit)")
            xs.append(lm)
        lf = float(d.get("lambda_fast", np.nan))
        if np.isfinite(lf) and lf > 0:
            ax.plot([lf], [float(np.interp(lf, lams, d["rho"]))], "v", color=col, ms=8,
                    label=f"{c}: fastest λ = {lf:.3g} 1/s (smallest ρ)")
            xs.append(lf)
    design_label = f"design λ = {lam_d:.3g} 1/s" + (f"\n({'; '.join(at_design)})" if at_design else "")
    ax.axvline(lam_d, color="k", lw=1.6, label=design_label)
    xs.append(lam_d)
    ax.axhline(1.0, color="r", lw=0.9, zorder=1, label="ρ = 1 (stability limit)")
    ax.set_xscale("log")
    xs = np.asarray([x for x in xs if np.isfinite(x) and x > 0])
    ax.set_xlim(xs.min() / 1.5, xs.max() * 1.5)
    ax.set_ylim(0, 1.5)
    ax.set_xlabel("gain λ [1/s] (log scale)")
    ax.set_ylabel("worst spectral radius ρ per vision period")
    ax.grid(True, which="major", alpha=0.3)
    ax.set_title("Sampled-data stability: worst ρ over the calibration samples vs gain λ\n"
                 "(stable below ρ = 1; limits and the design gain in the legend)", fontsize=10)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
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
    entrance = d.get("entrance_limit_N")      # per μ: the largest dead-zone the entrance allows (the window's top)
    labelled = False
    for i, (mu, err) in enumerate(zip(d["mu"], d["static_error_mm"])):
        line, = ax.plot(d["dead_zone_N"], err, label=f"μ = {mu:.3g}")
        if entrance is not None and np.isfinite(entrance[i]) and entrance[i] <= d["dead_zone_N"][-1]:
            ax.axvline(entrance[i], color=line.get_color(), ls=":", lw=1.5,
                       label=None if labelled else "entrance limit (dotted)")
            labelled = True
    ax.set_xlabel("force dead-zone δ [N]")
    ax.set_ylabel("static tangential error left by friction [mm]")
    ax2 = ax.twinx()
    ax2.plot(d["dead_zone_N"], d["residual_force_N"], "k--", label="residual force allowed")
    ax2.set_ylabel("residual contact force [N]")
    if "design_N" in d:
        ax.axvline(d["design_N"], color="r", lw=1, label=f"design δ = {d['design_N']:.3g} N")
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title(f"Friction vs dead-zone ('{sensor}', eq. 28, velocity = force / damping)"
                 + ("\ndotted, per μ: the largest dead-zone the hole's entrance allows" if entrance is not None else ""),
                 fontsize=10)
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
