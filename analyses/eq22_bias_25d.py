"""Eq. 19–23 (§4.1.2): how far ê = E e + b_e of 2.5-D cameras is from the paper's "E_i ≈ I₆, b_e ≈ 0".

For the shipped 2.5-D example's combination ``cover`` (two 2.5-D cameras, κ = 0.5/0.5), over scrambled-Sobol
samples of the calibration-error box and random flange displacements (±50 mm, ±10° about each axis), with
:func:`toolkit.analysis.bias25d.task_bias`: ``E_i`` (the map from the true task's increments to the
estimated one's), ``E = Σκ_i²E_i/Σκ_i²`` and the bias ``b_e = ê − E e``. The paper neglects ``b_e``
and writes "at the convergence, E_i = I₆ and b_e = 0". Reported: ``‖b_e‖/‖ê‖`` and ``‖E_i − I‖₂`` over
the samples; both at the goal (box samples without intrinsic error: with one the task has no Jacobian
there); and ``‖b_e‖/‖ê‖`` along the worst sample's straight path to the goal.

Usage::

    python analyses/eq22_bias_25d.py [--quick] [--samples N] [--poses N] [-o DIR]

``--quick``: 8 samples × 4 poses (CI). Default 64 × 16 (about 2 min). Writes ``DIR/eq22_bias_25d.md``,
``.json`` and ``.png`` (histogram of ‖b_e‖/‖ê‖). Exit 0 (a measurement), 2 on bad input.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from toolkit.analysis.bias25d import task_bias  # noqa: E402
from toolkit.io import atomic_path  # noqa: E402
from toolkit.spec.system_file import example_25d_system_path, load_system  # noqa: E402

NAME = "eq22_bias_25d"
OUTPUT = "cover"
INTRINSIC = ("fx_scale", "fy_scale", "u0_px", "v0_px")
SCALES = (1.0, 0.3, 0.1, 0.03, 0.01)


def run(n_samples: int, n_poses: int, seed: int = 0) -> dict:
    system = load_system(example_25d_system_path())
    thetas = system.box.sample(n_samples, method="sobol", seed=seed)
    rng = np.random.default_rng(seed)
    poses = np.hstack([rng.uniform(-0.05, 0.05, (n_poses, 3)), np.radians(rng.uniform(-10, 10, (n_poses, 3)))])
    rows = []
    for i, th in enumerate(thetas):
        for j, p in enumerate(poses):
            r = task_bias(system, OUTPUT, th, p)
            rows.append({"sample": i, "pose": j, "bias_ratio": r["bias_ratio"], "E_minus_I": r["E_minus_I"],
                         "e_vs_e_hat": float(np.linalg.norm(r["e"] - r["e_hat"]) / np.linalg.norm(r["e_hat"]))})
    ratios = np.array([r["bias_ratio"] for r in rows])
    emi = np.array([r["E_minus_I"] for r in rows])
    # at the goal: the same samples without their intrinsic errors
    goal = []
    for th in thetas:
        t = th.copy()
        for k, prm in enumerate(system.box.params):
            if prm.name in INTRINSIC:
                t[k] = 0.0
        goal.append(task_bias(system, OUTPUT, t, np.zeros(6))["E_minus_I"])
    w = rows[int(np.argmax(ratios))]
    path = [task_bias(system, OUTPUT, thetas[w["sample"]], s * poses[w["pose"]])["bias_ratio"] for s in SCALES]
    return {"output": OUTPUT, "samples": n_samples, "poses": n_poses,
            "bias_ratio": {"median": float(np.median(ratios)), "p95": float(np.percentile(ratios, 95)), "max": float(ratios.max())},
            "E_minus_I": {"median": float(np.median(emi)), "max": float(emi.max())},
            "goal_E_minus_I": {"median": float(np.median(goal)), "max": float(max(goal))},
            "worst": {"sample": w["sample"], "pose_mm_deg": [*(1e3 * poses[w["pose"]][:3]).tolist(), *np.degrees(poses[w["pose"]][3:]).tolist()],
                      "path_scales": list(SCALES), "path_bias_ratio": path},
            "_ratios": ratios.tolist()}


def table(r: dict) -> str:
    b, e, g, w = r["bias_ratio"], r["E_minus_I"], r["goal_E_minus_I"], r["worst"]
    path = ", ".join(f"{s:g}: {v:.2g}" for s, v in zip(w["path_scales"], w["path_bias_ratio"]))
    return "\n".join([
        "# Eq. 19–23: E_i and the bias b_e of 2.5-D cameras", "",
        f"`{r['output']}` of the shipped 2.5-D example, {r['samples']} box samples × {r['poses']} flange displacements "
        "(±50 mm, ±10°).", "",
        "| check | paper | ours |", "|---|---|---|",
        f"| ‖b_e‖/‖ê‖ (eq. 22–23) | ≈ 0 (neglected) | median {b['median']:.3g}, 95 % {b['p95']:.3g}, max {b['max']:.3g} |",
        f"| ‖E_i − I₆‖₂ away from the goal | E_i ≈ I₆ | median {e['median']:.3g}, max {e['max']:.3g} |",
        f"| ‖E_i − I₆‖₂ at the goal (samples without intrinsic error) | E_i = I₆ at convergence | median {g['median']:.3g}, max {g['max']:.3g} (E_i = M_i there) |",
        "| b_e at the goal | 0 at convergence | 0 (every e_i and ê_i is 0) |",
        f"| ‖b_e‖/‖ê‖ towards the goal (worst case, path scale) | → 0 | {path} |", ""])


def figure(r: dict, path: Path) -> None:
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.2))
    x = np.maximum(np.asarray(r["_ratios"]), 1e-12)
    ax.hist(np.log10(x), bins=30, color="tab:orange")
    ax.set_xlabel("log10 ‖b_e‖/‖ê‖")
    ax.set_ylabel("samples × poses")
    ax.set_title(f"eq. 22–23: bias of `{r['output']}` (2.5-D), {r['samples']} × {r['poses']}", fontsize=9)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="8 samples × 4 poses (CI)")
    ap.add_argument("--samples", type=int, default=None)
    ap.add_argument("--poses", type=int, default=None)
    ap.add_argument("-o", "--output", "--out", dest="out", type=Path, default=HERE / "out")
    a = ap.parse_args(argv)
    n = a.samples if a.samples is not None else (8 if a.quick else 64)
    m = a.poses if a.poses is not None else (4 if a.quick else 16)
    if n < 1 or m < 1:
        print(f"{NAME}: --samples and --poses: expected integers ≥ 1, got {n} and {m}", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    r = run(n, m)
    r["wall_time_s"] = time.perf_counter() - t0
    a.out.mkdir(parents=True, exist_ok=True)
    md = table(r)
    with atomic_path(a.out / f"{NAME}.md") as tmp:
        tmp.write_text(md, encoding="utf-8")
    figure(r, a.out / f"{NAME}.png")
    with atomic_path(a.out / f"{NAME}.json") as tmp:
        tmp.write_text(json.dumps({k: v for k, v in r.items() if not k.startswith("_")}, indent=1), encoding="utf-8")
    print(md)
    print(f"({r['wall_time_s']:.1f} s; {a.out}/{NAME}.{{md,png,json}})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
