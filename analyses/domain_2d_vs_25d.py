"""2-D against 2.5-D visual servoing: convergence domains and break points of the default two-camera set-up.

The paper (§4.1.2, §5.1) bases its second camera-selection algorithm on 2.5-D
servoing's "very large" stability domain, against a 2-D domain that "is not
analytically known". This script compares, direction by direction, the
default system (2-D points) with the shipped 2.5-D example (the same cameras,
targets and error box; ``features = "2.5d"``), with :func:`toolkit.domain_report`
(what ``taskfn domain`` runs) for the camera ``left`` and the two-camera
combination ``cover``:

* **away from the goal**, per axis of the flange displacement (rotations about
  x, y, z; translations along x, y; along z towards the target and away from
  it): how far the region's test holds from the goal (``condition``), how far
  the targets stay in view (``view``), and the extent of the estimated domain
  (the level set ``‖ê‖ < c*`` inside the region, ``domain``); at θ = 0 and at
  the worst calibration error of the box (2-D: the NLP worst case of
  λ_min(sym M); 2.5-D: the sampled worst of the directional test), with both
  region tests: ``sym`` (λ_min(sym M) ≥ margin, whatever ê) and ``decrease``
  (êᵀMê ≥ margin·‖ê‖², ‖ê‖² decreasing at the pose);
* **locally**, the break point of each calibration error alone
  (``taskfn radius``: 2-D the smooth radius, 2.5-D the directional one).

Usage::

    python analyses/domain_2d_vs_25d.py [-o DIR] [--quick] [--grid N]

``--quick`` (CI): ``left`` only, nominal only, ``sym``, grids of 11. Writes
``DIR/domain_2d_vs_25d.md`` (the tables), ``.json`` and ``.png`` (the figure:
per direction, the three extents for 2-D and 2.5-D). Exit code 0 when every
run ended (the comparison is a measurement, not a claim), 2 on bad input.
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

from toolkit.analysis.directional import directional_radius  # noqa: E402
from toolkit.io import atomic_path  # noqa: E402
from toolkit.present.robust_reports import domain_report, radius_report  # noqa: E402
from toolkit.spec.system_file import default_system_path, example_25d_system_path, load_system  # noqa: E402

NAME = "domain_2d_vs_25d"
#: the directions of the comparison: (label, axis, sign); +tz moves the cameras towards the target
DIRECTIONS = (("rotation about x", "rx", "+"), ("rotation about y", "ry", "+"), ("rotation about z", "rz", "+"),
              ("translation along x", "tx", "+"), ("translation along y", "ty", "+"),
              ("towards the target (+z)", "tz", "+"), ("away from the target (−z)", "tz", "-"))
KINDS = (("2-D", default_system_path), ("2.5-D", example_25d_system_path))


def _extent(r: dict, kind: str, axis: str, sign: str) -> float:
    if kind == "domain":
        return float(r["axis_extent"][axis][sign])
    return float(r["region_extent"][kind][axis][sign])


def run(outputs: list[str], conditions: list[str], with_errors: bool, grid: int) -> dict:
    res: dict = {"domains": [], "radius": {}}
    for label, path in KINDS:
        system = load_system(path())
        for cond in conditions:
            t0 = time.perf_counter()
            rep, _ = domain_report(system, outputs, with_errors=with_errors, n_grid=grid, condition=cond)
            for r in rep["results"]:
                res["domains"].append({"features": label, **r})
            print(f"{label} {cond}: {time.perf_counter() - t0:.0f} s", flush=True)
        t0 = time.perf_counter()
        if label == "2-D":
            rad = radius_report(system, outputs, "sym")["results"]
        else:
            rad = [directional_radius(system, o) for o in outputs]
        res["radius"][label] = {r["output"]: r for r in rad}
        print(f"{label} radius: {time.perf_counter() - t0:.0f} s", flush=True)
    return res


def _fmt(v: float, axis: str, rng: dict) -> str:
    top = rng["translation_mm"] if axis.startswith("t") else rng["rotation_deg"]
    s = f"{v:.3g}"
    return f"≥ {s}" if v >= top * (1 - 1e-9) else s


def tables(res: dict) -> str:
    lines = ["# 2-D against 2.5-D visual servoing: convergence domains and break points", "",
             "Default system (2-D points) against the shipped 2.5-D example (same cameras, targets and error box). "
             "Per direction of the flange displacement from the goal: how far the region's test holds "
             "(**condition**), how far the targets stay in view (**view**) and the extent of the estimated domain "
             "(**domain**: the level set ‖ê‖ < c* inside the region). Translations in mm, rotations in degrees; "
             "`≥` marks the edge of the search range. Estimated (grids, rays, multistart NLP), not proven.", ""]
    keys = sorted({(d["output"], d["calibration"], d["condition"]) for d in res["domains"]},
                  key=lambda k: (k[0], k[2], k[1] != "nominal"))
    for out, cal, cond in keys:
        pair = {d["features"]: d for d in res["domains"] if (d["output"], d["calibration"], d["condition"]) == (out, cal, cond)}
        if len(pair) != 2:
            continue
        a, b = pair["2-D"], pair["2.5-D"]
        rng = a["search_range"]
        lines += [f"## `{out}`, {'θ = 0' if cal == 'nominal' else 'worst θ of the box'}, condition `{cond}`", "",
                  f"c* (‖ê‖): 2-D {a['c_star']:.3g} ({a['c_star_source'].replace('_', ' ')}), "
                  f"2.5-D {b['c_star']:.3g} ({b['c_star_source'].replace('_', ' ')}).", "",
                  "| direction | 2-D condition | 2.5-D condition | 2-D view | 2.5-D view | 2-D domain | 2.5-D domain |",
                  "|---|---:|---:|---:|---:|---:|---:|"]
        for label, axis, sign in DIRECTIONS:
            row = [label]
            for kind in ("condition", "view", "domain"):
                row += [_fmt(_extent(a, kind, axis, sign), axis, rng), _fmt(_extent(b, kind, axis, sign), axis, rng)]
            lines.append("| " + " | ".join(row) + " |")
        lines.append("")
    lines += ["## Locally: each calibration error alone (`taskfn radius`)", "",
              "The error of one parameter at which the condition first fails, as a multiple of its box bound "
              "(2-D: λ_min(sym M) of the smooth M; 2.5-D: the directional test at the goal). "
              "`—`: holds to the search limit.", ""]
    for out in sorted(res["radius"]["2-D"]):
        r2, r25 = res["radius"]["2-D"][out], res["radius"]["2.5-D"][out]
        lines += [f"### `{out}`", "", "| parameter | 2-D − | 2-D + | 2.5-D − | 2.5-D + |", "|---|---:|---:|---:|---:|"]
        idx = {}
        for label, r in (("2-D", r2), ("2.5-D", r25)):
            for p in r.get("per_parameter", []):
                idx.setdefault(p["key"], {})[(label, p["direction"])] = p
        for key in sorted(idx):
            cells = []
            for label in ("2-D", "2.5-D"):
                for sgn in ("-", "+"):
                    p = idx[key].get((label, sgn))
                    m = None if p is None else p.get("box_multiple")
                    cells.append("—" if p is None or p.get("break_value") is None or m is None else f"{m:.3g}×")
            lines.append(f"| `{key}` | " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


def figure(res: dict, path: Path) -> None:
    import matplotlib.pyplot as plt

    sel = [d for d in res["domains"] if d["condition"] == "decrease"] or res["domains"]
    cases = sorted({(d["output"], d["calibration"]) for d in sel})
    fig, axes = plt.subplots(len(cases), 2, figsize=(11, 2.6 * len(cases) + 1.0), squeeze=False)
    for row, (out, cal) in enumerate(cases):
        pair = {d["features"]: d for d in sel if (d["output"], d["calibration"]) == (out, cal)}
        for col, group in enumerate(("rotation", "translation")):
            ax = axes[row][col]
            dirs = [d for d in DIRECTIONS if (d[1][0] == "r") == (group == "rotation")]
            y = np.arange(len(dirs))
            for k, (feat, colour) in enumerate((("2-D", "tab:blue"), ("2.5-D", "tab:orange"))):
                if feat not in pair:
                    continue
                d = pair[feat]
                off = (k - 0.5) * 0.38
                cond = [_extent(d, "condition", a, s) for _, a, s in dirs]
                view = [_extent(d, "view", a, s) for _, a, s in dirs]
                dom = [_extent(d, "domain", a, s) for _, a, s in dirs]
                ax.barh(y + off, cond, 0.36, color=colour, alpha=0.25, label=f"{feat}: condition holds")
                ax.scatter(view, y + off, marker="|", s=120, color=colour, label=f"{feat}: targets in view")
                ax.barh(y + off, dom, 0.36, color=colour, alpha=0.9, label=f"{feat}: estimated domain")
            ax.set_yticks(y, [d[0] for d in dirs], fontsize=8)
            rng = next(iter(pair.values()))["search_range"]
            ax.set_xlim(0, 1.02 * (rng["rotation_deg"] if group == "rotation" else rng["translation_mm"]))
            ax.set_xlabel("deg" if group == "rotation" else "mm")
            ax.set_title(f"{out}, {'θ = 0' if cal == 'nominal' else 'worst θ'}: {group}s "
                         f"(condition {sel[0]['condition']})", fontsize=9)
    h, lab = axes[0][0].get_legend_handles_labels()
    fig.legend(h, lab, loc="lower center", ncol=3, fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0.1 if len(cases) == 1 else 0.05, 1, 1))
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format=path.suffix.lstrip("."))
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="left only, nominal only, sym, grids of 11 (CI)")
    ap.add_argument("--grid", type=int, default=None, help="points per axis of the domain slices (default 61)")
    ap.add_argument("-o", "--output", "--out", dest="out", type=Path, default=HERE / "out")
    a = ap.parse_args(argv)
    if a.grid is not None and a.grid < 5:
        print(f"{NAME}: --grid: expected an integer ≥ 5, got {a.grid}", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    if a.quick:
        res = run(["left"], ["sym"], False, a.grid or 11)
    else:
        res = run(["left", "cover"], ["sym", "decrease"], True, a.grid or 61)
    res["wall_time_s"] = time.perf_counter() - t0
    a.out.mkdir(parents=True, exist_ok=True)
    md = tables(res)
    with atomic_path(a.out / f"{NAME}.md") as tmp:
        tmp.write_text(md + f"\n({res['wall_time_s']:.0f} s)\n", encoding="utf-8")
    figure(res, a.out / f"{NAME}.png")
    with atomic_path(a.out / f"{NAME}.json") as tmp:
        tmp.write_text(json.dumps(res, indent=1, default=float), encoding="utf-8")
    print(md)
    print(f"({res['wall_time_s']:.0f} s; {a.out}/{NAME}.{{md,png,json}})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
