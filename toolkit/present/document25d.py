"""The sections of a design document (`taskfn document`) for a system with 2.5-D cameras.

A 2.5-D camera's task has no Jacobian at its goal under an intrinsic error
(:mod:`toolkit.analysis.directional`): the document's conditions are the
directional margins of :func:`toolkit.present.report25d.build_report_25d`
(``μ = min over unit twists ξ of ξᵀ g(ξ)``), its maps are ``μ`` over the two
parameters that lower it most one at a time, and the equations section adds
eq. 18 and the directional test. The verdict table, the assumptions, the
design and the simulation sections are the 2-D document's.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from toolkit.analysis.directional import directional_margin, unit_directions
from toolkit.paper.positivity import DEFAULT_MARGIN, holds
from toolkit.paper.system import System

#: grid resolution of a 2.5-D margin map (points per axis; ≈ 0.06 s per point and camera)
MAP_POINTS_25D = 11


def equations_25d() -> str:
    """§1b: eq. 18 and the directional test (LaTeX display equations)."""
    return "\n".join([
        "### 2.5-D cameras — eq. 18 and the directional test",
        "",
        "The point-feature matrices above (eq. 16–17) are those of 2-D cameras; the force sensor's (eq. 24–27) "
        "apply unchanged. ",
        "A 2.5-D camera measures the homography of a planar target, decomposes it and servoes "
        "s = (x, y, log ρ, θu) of a reference point (Malis, Chaumette & Boudet 1999):",
        "",
        "$$\\hat{\\mathbf e}_i = \\hat{\\mathbf W}_i^{-1}\\,\\hat{\\mathbf L}_i^{-1}(\\hat d^*, \\hat{\\mathbf s})"
        "\\,(\\hat{\\mathbf s} - \\hat{\\mathbf s}^*) \\quad (18)$$",
        "",
        "With an intrinsic error the measured homography is not of the form R + t nᵀ for one normal: "
        "near the goal ê(hξ) ≈ h g(ξ) with g odd and homogeneous but not linear, so no M_i exists. "
        "taskfn tests instead",
        "",
        "$$\\mu = \\min_{\\|\\xi\\| = 1} \\xi^{\\mathsf T} g(\\xi) \\ \\ge\\ \\text{margin}, \\qquad "
        "g(\\xi) = \\lim_{h \\to 0^+} \\hat{\\mathbf e}(h\\xi)/h$$",
        "",
        "a sufficient condition for V = ½‖x‖² to decrease near the goal (for a linear g = Mξ it is "
        "λ_min(sym M), the test of eq. 13–17), with g from one-sided differences of the controller's "
        f"own pipeline over {len(unit_directions())} unit twists (the 12 axes and 64 Sobol directions). "
        "A minimum over a finite set of directions is an upper bound of the true one: a failure is a "
        "verified direction, a pass is sampled evidence.",
        "",
    ])


def drivers_25d(system: System, output: str, D: np.ndarray | None = None) -> list[dict[str, Any]]:
    """One-at-a-time effect of each parameter of the output's sensors on ``μ``: the parameter at the
    bound of the box that gives the lower ``μ``, sorted by the drop from the nominal ``μ``."""
    D = unit_directions() if D is None else D
    box = system.box
    sensors = set(system.combinations.get(output, {output: 1.0}))
    nom = directional_margin(system, output, box.nominal(), D, refine=False)["margin"]
    out = []
    for j, p in enumerate(box.params):
        if p.sensor not in sensors:
            continue
        best = None
        for v in (p.lo, p.hi):
            if v == 0.0:
                continue
            th = box.nominal()
            th[j] = v
            mu = directional_margin(system, output, th, D, refine=False)["margin"]
            if best is None or mu < best[1]:
                best = (v, mu)
        if best is not None:
            out.append({"parameter": p.key, "at": float(best[0]), "unit": p.unit, "margin": float(best[1]),
                        "drop": float(nom - best[1])})
    return sorted(out, key=lambda d: -d["drop"])


def margin_map_25d(system: System, output: str, keys: list[str], n: int = MAP_POINTS_25D,
                   D: np.ndarray | None = None) -> dict[str, Any]:
    """``μ`` of ``output`` on an n×n grid over two parameters (others 0): ``{"keys", "x", "y", "mu"
    ([i_y, i_x]), "units"}``."""
    D = unit_directions() if D is None else D
    box = system.box
    pts = box.grid(list(keys), [n, n])
    mu = np.array([directional_margin(system, output, th, D, refine=False)["margin"] for th in pts]).reshape(n, n)
    p0, p1 = (box.params[box.index(k)] for k in keys)
    return {"keys": list(keys), "x": np.linspace(p0.lo, p0.hi, n), "y": np.linspace(p1.lo, p1.hi, n),
            "mu": mu.T, "units": [p0.unit, p1.unit]}


def _plot(m: dict, title: str) -> bytes:
    from .document import _plot_map

    return _plot_map(m, title, key="mu", label="μ = min ξᵀ g(ξ)", level=DEFAULT_MARGIN)


def _md_table(header, rows) -> str:
    from .document import _md_table as table

    return table(header, rows)


def report_sections_25d(system: System, rep: dict[str, Any]) -> str:
    """§3–4 of a 2.5-D document: nominal and sampled directional margins (the report's numbers)."""
    kinds = {**rep["system"]["sensors"], **{c: "combination" for c in rep["system"]["combinations"]}}
    smp = rep["sampled"]
    nrows = [[o, kinds.get(o, ""), rep["nominal"][o]] for o in system.output_names]
    srows = []
    box = system.box
    for o, r in smp["results"].items():
        sensors = set(system.combinations.get(o, {o: 1.0}))
        vals = [(f"{s}.{k}", v) for s, kv in r["at"].items() if s in sensors for k, v in kv.items()]
        # the output's own parameters, the largest fractions of their bound first
        rel = {key: abs(v) / max(abs(box.params[box.index(key)].lo), abs(box.params[box.index(key)].hi), 1e-300)
               for key, v in vals}
        vals.sort(key=lambda kv: -rel[kv[0]])
        at = "; ".join(f"{k} = {v:.3g}" for k, v in vals[:4]) + (f" (+{len(vals) - 4} more)" if len(vals) > 4 else "")
        srows.append([o, r["min"], f"{100 * r['fraction']:.1f} %", at or "nominal"])
    src = f" {system.source}" if system.source else ""
    return "\n".join([
        "## 3. Nominal conditions (zero calibration error)",
        "",
        "Directional margin μ (eq. 18, the test above) at θ = 0, refined from the best direction:",
        "",
        _md_table(["output", "kind", "μ"], nrows),
        "",
        f"## 4. Over the calibration-error box ({smp['n_samples']} {smp['method']} samples × "
        f"{smp['directions']} directions, seed {smp['seed']})",
        "",
        "These verdicts are *sampled* (evidence, not proof); the worst sample of each output is refined. "
        f"The worst case over the box and the break points of each parameter: `taskfn worst-case{src}`, "
        f"`taskfn radius{src}` (directional test, docs/robustness.md).",
        "",
        _md_table(["output", "min μ", "holds (≥ 1e-9)", "at (worst sample: its sensors' largest errors)"], srows),
        "",
    ])


def maps_section_25d(system: System, rep: dict[str, Any], figures: dict[str, bytes]) -> str:
    """§5 of a 2.5-D document: ``μ`` over the two parameters with the largest one-at-a-time effect, for each
    output that involves a 2.5-D camera."""
    D = unit_directions()
    lines = ["## 5. Margin maps", "",
             f"The directional margin μ on a {MAP_POINTS_25D} × {MAP_POINTS_25D} grid over the two parameters that "
             "lower it most one at a time (all other errors at 0); the red line, when present, is the contour "
             "μ = margin (the test fails beyond it).", ""]
    for o in system.output_names:
        names = system.combinations.get(o, {o: 1.0})
        if not any(n in system.cameras and system.cameras[n].is_25d for n in names):
            continue
        drv = drivers_25d(system, o, D)
        if len(drv) < 2:
            continue
        keys = [drv[0]["parameter"], drv[1]["parameter"]]
        m = margin_map_25d(system, o, keys, D=D)
        fname = f"map_{o}.png"
        figures[fname] = _plot(m, f"{o}: μ over {keys[0]}, {keys[1]}")
        lo = float(m["mu"].min())
        top = "; ".join(f"{d['parameter']} = {d['at']:g}{'' if d['unit'] == '1' else ' ' + d['unit']}: "
                        f"μ {d['margin']:.3g}" for d in drv[:3])
        lines += [f"![{o}](figures/{fname})", "",
                  f"*{o}*: smallest value on the map {lo:.4g} ("
                  f"{'the test holds on the whole map' if holds(lo) else 'the test fails somewhere on it'}); "
                  f"largest one-at-a-time effects: {top}.", ""]
    return "\n".join(lines)
