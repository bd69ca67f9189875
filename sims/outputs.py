"""Outputs of a scenario: metrics JSON, traces npz, figures (matplotlib Agg).

Everything is written atomically (temporary file in the same directory,
then ``os.replace``). Figures mirror the paper's: Fig. 4 (per-camera
feature errors, image trajectories, velocities), Figs. 7-8 (forces and
torques during insertion), Fig. 9 (the peg's 3-D path).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from toolkit.io import atomic_path


def _atomic(path: Path, write) -> Path:
    """Call ``write(tmp)`` and move the finished file to ``path`` (:func:`toolkit.io.atomic_path`)."""
    with atomic_path(path) as tmp:
        write(str(tmp))
    return Path(path)


def _jsonable(o):
    if isinstance(o, dict):
        return {str(k): _jsonable(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_jsonable(v) for v in o]
    if isinstance(o, (np.floating, float)):
        return None if not np.isfinite(o) else float(o)
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, np.bool_):
        return bool(o)
    if isinstance(o, np.ndarray):
        return _jsonable(o.tolist())
    return o


def write_json(path: Path, obj) -> Path:
    """Write JSON atomically (NaN → null)."""
    def w(tmp):
        with open(tmp, "w", encoding="utf-8") as fh:
            json.dump(_jsonable(obj), fh, indent=2, ensure_ascii=False)
    return _atomic(path, w)


def write_traces(path: Path, traces: dict) -> Path:
    """Write an episode's traces as a compressed npz, atomically."""
    def w(tmp):
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, **{k: np.asarray(v) for k, v in traces.items()})
    return _atomic(path, w)


def _fig_save(fig, path: Path) -> Path:
    def w(tmp):
        fig.savefig(tmp, format="png", dpi=110)
    p = _atomic(path, w)
    import matplotlib.pyplot as plt

    plt.close(fig)
    return p


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def figure_vision(res: dict, path: Path, title: str = "") -> Path:
    """Fig. 4-like: per camera, feature errors (px) vs iteration and image
    trajectories (◇ start, ○ end); last row translation (cm/s) and rotation
    (rad/s) velocities."""
    plt = _plt()
    tr = res["traces"]
    cams = [k[3:] for k in tr if k.startswith("uv_") and not k.startswith("uv_star")]
    n = max(1, len(cams))
    fig, ax = plt.subplots(3, n, figsize=(5 * n, 10), squeeze=False)
    for j, c in enumerate(cams):
        uv = np.asarray(tr[f"uv_{c}"])
        st = np.asarray(tr[f"uv_star_{c}"])
        err = (uv - st[None]).reshape(uv.shape[0], -1)
        ax[0, j].plot(err)
        ax[0, j].set(title=f"{c}: coordinate errors", xlabel="iteration (vision cycle)", ylabel="px")
        for p in range(uv.shape[1]):
            ax[1, j].plot(uv[:, p, 0], uv[:, p, 1], lw=0.8)
            ax[1, j].plot(uv[0, p, 0], uv[0, p, 1], "kd", ms=5)
            ax[1, j].plot(uv[-1, p, 0], uv[-1, p, 1], "ko", ms=5, mfc="none")
        ax[1, j].invert_yaxis()
        ax[1, j].set(title=f"{c}: point trajectories", xlabel="u [px]", ylabel="v [px]")
    v = np.asarray(tr["v_r"])
    t = np.asarray(tr["t"])
    ax[2, 0].plot(t, v[:, :3] * 100)
    ax[2, 0].set(title="translation velocity", xlabel="t [s]", ylabel="cm/s")
    ax[2, 0].legend(["vx", "vy", "vz"])
    ax[2, min(1, n - 1)].plot(t, v[:, 3:]) if n > 1 else ax[2, 0].twinx().plot(t, v[:, 3:], "--")
    if n > 1:
        ax[2, 1].set(title="rotation velocity", xlabel="t [s]", ylabel="rad/s")
        ax[2, 1].legend(["ωx", "ωy", "ωz"])
    fig.suptitle(title)
    fig.tight_layout()
    return _fig_save(fig, path)


def figure_forces(results: dict[str, dict], path: Path, title: str = "") -> Path:
    """Figs. 7-8-like: forces (N) and torques (N·m) vs time, one column per
    variant, 10 ms-averaged (the force loop's rate)."""
    plt = _plt()
    n = len(results)
    fig, ax = plt.subplots(2, n, figsize=(5 * n, 7), squeeze=False)
    for j, (label, r) in enumerate(results.items()):
        W = np.asarray(r["traces"]["wrench_10ms"])
        t = np.arange(W.shape[0]) * 0.01
        ax[0, j].plot(t, W[:, :3])
        ax[0, j].set(title=f"{label}: force (peak {r['peak_force_10ms_N']:.1f} N)", xlabel="t [s]", ylabel="N")
        ax[0, j].legend(["X", "Y", "Z (insertion)"])
        ax[1, j].plot(t, W[:, 3:])
        ax[1, j].set(title=f"{label}: torque (peak {r['peak_torque_10ms_Nm']:.2f} N·m)", xlabel="t [s]", ylabel="N·m")
    fig.suptitle(title)
    fig.tight_layout()
    return _fig_save(fig, path)


def _path_label(r: dict) -> str:
    """Legend text of one episode's path: its variant if recorded, else combination, seed and outcome."""
    if r.get("variant"):
        head = str(r["variant"])
        if r.get("seed") is not None:
            head += f", seed {r['seed']}"
    else:
        head = f"{r.get('combination', 'episode')}" + (f", seed {r['seed']}" if r.get("seed") is not None else "")
    st = r.get("status")
    if st == "success":
        head += ": success"
    elif st:
        head += f": {st}" + (f" ({r['reason']})" if r.get("reason") else "")
    if r.get("final_depth_mm") is not None:
        head += f", final depth {r['final_depth_mm']:.1f} mm"
    return head


def figure_path3d(results, path: Path, title: str = "") -> Path:
    """Fig. 9-like: the peg tip's 3-D path in the hole frame (mm), with a legend.

    Parameters
    ----------
    results : list of dict, or dict label → dict
        Episode results with ``traces["tip"]`` (m, hole frame, z into the
        hole). Each path is named by combination (or a recorded
        ``variant``), seed, outcome and final depth; with a dict, prefixed
        by its key (the variant). Repeated names get ``#1, #2, …``.
    path : Path
        PNG written atomically.
    title : str
        Figure title.

    Every path has its own colour and legend entry; ◇ marks its start, ○
    its end, and ★ the hole entrance (x = y = 0, height 0: the goal axis).
    """
    from matplotlib.lines import Line2D

    plt = _plt()
    items = list(results.items()) if isinstance(results, dict) else [(None, r) for r in results]
    labels = [_path_label(r) if k is None else f"{k} ({_path_label(r)})" for k, r in items]
    for lab in set(labels):
        idx = [i for i, x in enumerate(labels) if x == lab]
        if len(idx) > 1:
            for n, i in enumerate(idx, 1):
                labels[i] = f"{lab} #{n}"
    fig = plt.figure(figsize=(7.5, 6.5))
    ax = fig.add_subplot(projection="3d")
    for (_, r), lab in zip(items, labels):
        P = np.asarray(r["traces"]["tip"]) * 1e3
        (ln,) = ax.plot(P[:, 0], P[:, 1], -P[:, 2], lw=1.2, label=lab)
        ax.plot([P[0, 0]], [P[0, 1]], [-P[0, 2]], "D", color=ln.get_color(), mec="k", ms=6)
        ax.plot([P[-1, 0]], [P[-1, 1]], [-P[-1, 2]], "o", mfc="none", mec=ln.get_color(), mew=1.5, ms=7)
    ax.plot([0.0], [0.0], [0.0], "*", color="k", ms=13)
    handles = ax.get_legend_handles_labels()[0]
    handles += [Line2D([], [], ls="", marker="D", color="0.6", mec="k", ms=6, label="start of a path"),
                Line2D([], [], ls="", marker="o", mfc="none", mec="0.3", mew=1.5, ms=7, label="end of a path"),
                Line2D([], [], ls="", marker="*", color="k", ms=11, label="hole entrance (goal: x = y = 0, height 0)")]
    fig.legend(handles=handles, loc="lower center", ncol=2, fontsize=7, frameon=False)
    fig.subplots_adjust(bottom=0.08 + 0.025 * ((len(handles) + 1) // 2))
    ax.set(xlabel="x [mm]", ylabel="y [mm]", zlabel="height above hole [mm]")
    ax.set_title(title + ("\n" if title else "") + "peg tip in the hole frame", fontsize=10)
    return _fig_save(fig, path)


def figure_refute(rows: list[dict], path: Path) -> Path:
    """Scenario 4: simulation outcome vs the analysis' verdict per variant."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 0.4 * len(rows) + 1.5))
    for i, r in enumerate(rows):
        ok = r["simulation"] == "converged"
        ax.barh(i, 1, color="tab:green" if ok else "tab:red")
        ax.text(0.02, i, f"{r['variant']} s{r['seed']}: sim {r['simulation']}; analysis "
                f"{'stable' if r['stable_eig'] else 'unstable'} (λmin sym {r['lambda_min_sym']:.2f}, "
                f"min Re eig {r['min_real_eig']:.2f}, sampled {r['sampled_data_stable']})", va="center", fontsize=7)
    ax.set_yticks([])
    ax.set_xticks([])
    ax.set_title("scenario 4: simulation (green converged / red failed) vs analysis")
    fig.tight_layout()
    return _fig_save(fig, path)


def write_scenario(outdir: Path, name: str, summary: dict, jobs: list, results: list[dict]) -> list[Path]:
    """Write metrics, per-episode metrics, traces and figures of a scenario."""
    outdir = Path(outdir)
    files = [write_json(outdir / f"{name}_metrics.json", summary)]
    episodes = []
    for (label, _cfg, _), r in zip(jobs, results):
        episodes.append({"variant": label, **{k: v for k, v in r.items() if k not in ("traces", "progress")}})
    files.append(write_json(outdir / f"{name}_episodes.json", episodes))
    traced = {}
    for (label, cfg, _keep), r in zip(jobs, results):
        if "traces" in r:
            tag = f"{label.replace('/', '_').replace('=', '')}_s{cfg.seed}"
            files.append(write_traces(outdir / "traces" / f"{name}_{tag}.npz", r["traces"]))
            traced.setdefault(label, []).append(r)
    try:
        if name == "cover":
            for label, rs in traced.items():
                files.append(figure_vision(rs[0], outdir / f"fig4_{label.replace('/', '_')}.png", f"{name} {label}"))
        elif name == "insertion":
            sel = {l: rs[0] for l, rs in traced.items()}
            if sel:
                files.append(figure_forces(sel, outdir / "fig7_8_forces.png", "insertion: pure vision vs combined"))
                files.append(figure_path3d(sel, outdir / "fig9_paths.png", "peg tip paths"))
        elif name == "large-error":
            rs = [r for v in traced.values() for r in v]
            if rs:
                files.append(figure_path3d(rs, outdir / "fig9_large_error.png", "large initial error: peg tip paths"))
        elif name == "refute" and "refutation" in summary:
            files.append(figure_refute(summary["refutation"], outdir / "refute.png"))
    except Exception as exc:  # a figure never hides the metrics
        files.append(write_json(outdir / f"{name}_figure_error.json", {"error": f"{type(exc).__name__}: {exc}"}))
    return files
