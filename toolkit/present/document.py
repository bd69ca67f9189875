"""Design documents (`taskfn document`): Markdown + a self-contained HTML page.

The document gathers, for one system or design file: the equations of the
method (derived with sympy, :mod:`toolkit.paper.derivations`), the assumptions
(sensors, rates, the calibration-error box), the nominal and sampled margins
(:func:`toolkit.present.report.build_report`), margin maps over the two parameters
that drive each combination most (with the zero contour), the design's gains
with the bound each satisfies and the margin it leaves (when a design file
is given) and the simulation confirmation (metrics JSON written by
``taskfn simulate``, when given).

:func:`build_document` returns the content as data (Markdown text, figures
as PNG bytes, the report dict); :func:`write_document` writes
``design-document.md``, ``figures/*.png`` and ``design-document.html``
(figures embedded as data URIs, no external resource) atomically.
"""

from __future__ import annotations

import base64
import datetime as _dt
import html
import io
import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from toolkit._version import __version__
from toolkit.io import write_bytes_atomic, write_text_atomic
from toolkit.paper.positivity import holds, lambda_min_sym
from toolkit.paper.system import System

from .report import build_report

#: grid resolution of the margin maps (points per axis)
MAP_POINTS = 61


@dataclass
class Document:
    """A generated design document.

    Attributes
    ----------
    title : str
    markdown : str
        The document; figures referenced as ``figures/<name>``.
    figures : dict name → PNG bytes
    report : dict
        The stability report it contains (``taskfn report --json``).
    """

    title: str
    markdown: str
    figures: dict[str, bytes] = field(default_factory=dict)
    report: dict = field(default_factory=dict)


def _md_table(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    def cell(x: Any) -> str:
        if isinstance(x, float):
            return f"{x:.4g}"
        return str(x).replace("|", "\\|")

    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(cell(x) for x in r) + " |" for r in rows]
    return "\n".join(out)


def _equations_section() -> str:
    from toolkit.paper import derivations as dv

    parts = [
        "## 1. The method",
        "",
        "Each sensor *i* has a task function e_i = C_i (s_i − s_i*) with "
        "C_i = Ŵ_i⁻¹ L̂_i*⁺ (cameras) or C_f = B⁻¹ (force, pure-damping impedance); "
        "the global task function is their weighted sum and the control law is "
        "proportional (Malis, Morel & Chaumette):",
        "",
        "$$\\mathbf C = \\big[\\kappa_1 \\hat{\\mathbf W}_1^{-1}\\hat{\\mathbf L}_1^{*+} \\;\\cdots\\; "
        "\\kappa_N \\hat{\\mathbf W}_N^{-1}\\hat{\\mathbf L}_N^{*+}\\big] \\quad (5), \\qquad "
        "\\mathbf v_r = -\\lambda \\hat{\\mathbf e} = -\\lambda \\sum_i \\kappa_i \\hat{\\mathbf e}_i \\quad (10, 11)$$",
        "",
        "$$\\dot{\\mathbf e} = -\\lambda \\sum_i \\kappa_i \\mathbf M_i \\mathbf e, \\qquad "
        "\\mathbf M_i = \\hat{\\mathbf W}_i^{-1}\\hat{\\mathbf L}_i^{*+}\\mathbf L_i \\mathbf W_i \\quad (12\\text{–}15)$$",
        "",
        "The loop is stable if every M_i is positive (xᵀM_i x > 0, eq. 15): taskfn tests "
        "λ_min((M+Mᵀ)/2) ≥ margin, and reports min Re eig(M) (local exponential stability) beside it. "
        "A camera's true sensitivity includes the intrinsics error: the controller reads "
        "ŝ = Â⁻¹A(x, y, 1), so L_i = D_A L(s, z) with D_A the linear part of Â⁻¹A (eq. 17).",
        "",
    ]
    for d in (dv.point_interaction_matrix(), dv.twist_transformation(), dv.force_condition(), dv.multipoint_stiffness()):
        parts += [f"### {d.name[0].upper() + d.name[1:]} — eq. {d.equation}", "", "$$" + d.latex.strip() + "$$", ""]
        try:
            import sympy as sp

            parts += ["```", sp.pretty(d.result, use_unicode=True), "```", ""]
        except Exception:  # pragma: no cover - pretty printing is cosmetic
            pass
    return "\n".join(parts)


def _assumptions_section(system: System) -> str:
    rows = []
    for n, c in system.cameras.items():
        K = c.intrinsics
        t = c.eTc[:3, 3] * 1e3
        rows.append([n, "camera", f"fx={K.fx:g}, fy={K.fy:g}, u0={K.u0:g}, v0={K.v0:g} px",
                     f"eT̂c t = ({t[0]:.0f}, {t[1]:.0f}, {t[2]:.0f}) mm", f"{c.n_points} points, depth {c.depth if isinstance(c.depth, str) else f'{c.depth * 1e3:g} mm'}"])
    for n, f in system.force_sensors.items():
        t = f.eTf[:3, 3] * 1e3
        B = system.law.damping[n]
        rows.append([n, "force/torque", f"B = {B[0]:g} N·s/m, {B[3]:g} N·m·s/rad",
                     f"eT̂f t = ({t[0]:.0f}, {t[1]:.0f}, {t[2]:.0f}) mm",
                     f"{f.contact.kind} contact, μ = {f.contact.friction:g}"])
    box = [[p.key, p.lo, p.hi, p.unit, p.description] for p in system.box.params]
    r = system.rates
    return "\n".join([
        "## 2. System and assumptions",
        "",
        f"System **{system.name}** ({system.source}), sha256 `{system.source_sha256}`.",
        "",
        _md_table(["sensor", "kind", "estimated model", "pose", "notes"], rows),
        "",
        f"Gain λ = {system.gain:g} 1/s. Rates: vision every {r.vision_period * 1e3:g} ms "
        f"(cameras {r.inter_camera_delay * 1e3:g} ms apart), force every {r.force_period * 1e3:g} ms, "
        f"robot velocity lag {r.robot_lag * 1e3:g} ms.",
        "",
        "Weight sets κ: " + "; ".join(f"**{c}**: " + ", ".join(f"{s} = {k:g}" for s, k in w.items()) for c, w in system.combinations.items()) + ".",
        "",
        "Calibration-error box (the truth is the estimate perturbed by these; θ = 0 is nominal):",
        "",
        _md_table(["parameter", "lo", "hi", "unit", "meaning"], box),
        "",
    ])


def _report_sections(rep: dict) -> str:
    nom = rep["nominal"]
    rows = [[n, v["kind"], v["lambda_min_sym"], v["min_real_eig"], v["rank"], v["definiteness"],
             v.get("condition_number", "—")] for n, v in nom["subsystems"].items()]
    crow = [[n, ", ".join(f"{k}={w:g}" for k, w in v["weights"].items()), v["lambda_min_sym"], v["min_real_eig"],
             v["definiteness"], f"{v['eq9_residual']:.1e}"] for n, v in nom["combinations"].items()]
    smp = rep["sampled"]
    srows = []
    for n, v in smp["results"].items():
        dr = "; ".join(f"{d['parameter']} = {d['at']:g} {'' if d['unit'] == '1' else d['unit']}" for d in v.get("drivers", [])[:3])
        srows.append([n, v["lambda_min_sym"]["min"], f"{100 * v['lambda_min_sym']['fraction_positive']:.1f} %",
                      f"{100 * v['lambda_min_sym']['fraction_semidefinite']:.1f} %", v["min_real_eig"]["min"], dr])
    notes = [f"- **{n}**: {v['note']}" for n, v in nom["subsystems"].items() if "note" in v]
    return "\n".join([
        "## 3. Nominal conditions (zero calibration error)",
        "",
        _md_table(["subsystem", "kind", "λmin(sym M)", "min Re eig M", "rank", "definiteness", "cond(L̂*)"], rows),
        "",
        *notes,
        "",
        _md_table(["combination", "κ", "λmin(sym Σκ M)", "min Re eig", "definiteness", "‖C L̂*Ŵ − I‖ (eq. 9)"], crow),
        "",
        f"## 4. Over the calibration-error box ({smp['n_samples']} {smp['method']} samples, seed {smp['seed']})",
        "",
        "These verdicts are *sampled* (evidence, not proof).",
        "",
        _md_table(["matrix", "min λmin(sym)", "holds (≥ 1e-9)", "≥ 0 (semi-definite)", "min Re eig", "main drivers (one at a time)"], srows),
        "",
    ])


def margin_map(system: System, name: str, keys: Sequence[str], n: int = MAP_POINTS) -> dict[str, Any]:
    """λ_min(sym M_name) on an n×n grid over two error parameters (others 0).

    Returns ``{"keys", "x", "y", "lambda_min_sym" (n×n, [i_y, i_x])}``.
    """
    box = system.box
    pts = box.grid(list(keys), [n, n])
    lam = lambda_min_sym(system.evaluate(pts)[name]).reshape(n, n)  # [i_key0, i_key1]
    p0, p1 = (box.params[box.index(k)] for k in keys)
    return {"keys": list(keys), "x": np.linspace(p0.lo, p0.hi, n), "y": np.linspace(p1.lo, p1.hi, n),
            "lambda_min_sym": lam.T, "units": [p0.unit, p1.unit]}


def _plot_map(m: dict, title: str) -> bytes:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.2, 4.2), dpi=110)
    X, Y = np.meshgrid(m["x"], m["y"])
    cs = ax.contourf(X, Y, m["lambda_min_sym"], levels=20, cmap="viridis")
    fig.colorbar(cs, ax=ax, label="λmin(sym M)")
    if m["lambda_min_sym"].min() < 0 < m["lambda_min_sym"].max():
        ax.contour(X, Y, m["lambda_min_sym"], levels=[0.0], colors="red", linewidths=2)
    u = ["" if x == "1" else f" [{x}]" for x in m["units"]]
    ax.set_xlabel(m["keys"][0] + u[0])
    ax.set_ylabel(m["keys"][1] + u[1])
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    plt.close(fig)
    return buf.getvalue()


def _maps_section(system: System, rep: dict, figures: dict[str, bytes]) -> str:
    lines = ["## 5. Margin maps", "",
             "λ_min of the symmetric part over the two parameters with the largest one-at-a-time effect "
             "(all other errors at 0); the red line, when present, is the zero contour (the condition fails beyond it).", ""]
    for name, res in rep["sampled"]["results"].items():
        drivers = res.get("drivers", [])
        if len(drivers) < 2:
            continue
        keys = [drivers[0]["parameter"], drivers[1]["parameter"]]
        m = margin_map(system, name, keys)
        fname = f"map_{name}.png"
        figures[fname] = _plot_map(m, f"{name}: λmin(sym M) over {keys[0]}, {keys[1]}")
        lo = float(m["lambda_min_sym"].min())
        lines += [f"![{name}](figures/{fname})", "",
                  f"*{name}*: smallest value on the map {lo:.4g} ({'condition holds on the whole map' if holds(lo) else 'condition fails somewhere on it'}).", ""]
    return "\n".join(lines)


def _robustness_md(rep: dict) -> str:
    sec = rep.get("robustness")
    if not sec:
        return ""
    rad = {r["output"]: r for r in sec["radius"]}
    rows = []
    for w in sec["worst_case"]:
        r = rad.get(w["output"], {})
        fails0 = r.get("status") == "fails_at_nominal"
        rows.append([w["output"], w["value"], w.get("definiteness", ""),
                     "fails at θ = 0" if fails0 else r.get("scale", "—"),
                     "—" if fails0 or r.get("scale_break") is None else r["scale_break"]])
    lines = ["## 5b. Worst case and robustness radius", "",
             f"Condition λ_min(sym M) ≥ 1e-9 (the positivity rule); {sec['label']}. The box scale s* is the largest factor by which the whole "
             "error box can be scaled with the condition still holding.", "",
             _md_table(["matrix", "worst λmin(sym)", "sym M there", "box scale s*", "breaks at scale"], rows), ""]
    for r in sec["radius"]:
        for w in (r.get("weakest") or [])[:2]:
            lines.append(f"- **{r['output']}**: {w['text']} ({w['box_multiple']:.3g} × its bound).")
    lines.append("")
    return "\n".join(lines)


def _design_section(design: Any) -> str:
    lines = ["## 6. The design", ""]
    lines.append(f"Gain λ = {design.gain:g} 1/s" + (
        f"; adaptive λ(‖e‖∞) with λ₀ = {design.adaptive['lambda_0']:g}, λ∞ = {design.adaptive['lambda_inf']:g}, "
        f"λ′₀ = {design.adaptive['slope_0']:g}" if design.adaptive else "") + ".")
    lines.append("")
    lines.append("Weights: " + "; ".join(f"**{c}**: " + ", ".join(f"{s} = {k:.4g}" for s, k in w.items()) for c, w in design.weights.items()) + ".")
    lines.append("")
    for f, B in design.damping.items():
        dz = design.dead_zone[f]
        lines.append(f"Force sensor **{f}**: damping B = diag({', '.join(f'{x:g}' for x in B)}) "
                     f"[N·s/m ×3, N·m·s/rad ×3]; dead-zone ({', '.join(f'{x:g}' for x in dz)}) [N ×3, N·m ×3].")
        lines.append("")
    if design.verdicts:
        rows = [[n, v["condition"], "yes" if v["holds"] else "**NO**", v.get("value", "—"), v.get("bound", "—"),
                 v.get("margin", "—"), v.get("unit", ""), v.get("kind", "")] for n, v in design.verdicts.items()]
        lines += ["Each value with the bound it satisfies and the margin it leaves:", "",
                  _md_table(["item", "condition", "holds", "value", "bound", "margin", "unit", "verdict kind"], rows), ""]
    else:
        lines += ["This file carries no verdicts (a system file, not a tuned design): run `taskfn tune`.", ""]
    return "\n".join(lines)


def _simulation_section(results: Sequence[Path]) -> str:
    lines = ["## 7. Simulation confirmation (DART PA-10)", ""]
    for p in results:
        try:
            data = json.loads(Path(p).read_text())
        except (OSError, json.JSONDecodeError) as exc:
            from toolkit.errors import InputError

            raise InputError(f"{p}: not a readable metrics JSON ({exc})") from None
        lines += [f"### {Path(p).name}", "", "```json", json.dumps(data, indent=2, default=str)[:6000], "```", ""]
    return "\n".join(lines)


def build_document(system: System, design: Any = None, sim_results: Sequence[Path] = (), n_samples: int = 4096,
                   seed: int = 0) -> Document:
    """Assemble the design document.

    Parameters
    ----------
    system : System
        The system (for a design: ``design.system``, the design's values applied).
    design : toolkit.spec.design_file.Design, optional
        Adds the gains, bounds and margins section.
    sim_results : paths of metrics JSON files from ``taskfn simulate``
    n_samples, seed : sampling of the error box for the report section.
    """
    rep = build_report(system, n_samples=n_samples, seed=seed)
    figures: dict[str, bytes] = {}
    title = f"Design document — {system.name}"
    head = [
        f"# {title}",
        "",
        f"Generated by taskfn {__version__} on {_dt.datetime.now(_dt.UTC).strftime('%Y-%m-%d %H:%M UTC')} "
        f"from `{design.source if design is not None and design.source else system.source}`.",
        "",
        "Method: Malis, Morel & Chaumette, *Robot Control Using Disparate Multiple Sensors* "
        "(equation numbers are the paper's).",
        "",
    ]
    summary = ["## Summary", ""]
    srows = []
    for n, v in rep["sampled"]["results"].items():
        nomv = rep["nominal"]["subsystems"].get(n) or rep["nominal"]["combinations"][n]
        lam = v["lambda_min_sym"]
        verdict = ("holds on every sample" if lam["fraction_positive"] == 1.0 else
                   "semi-definite (as expected of a point contact)" if lam["fraction_semidefinite"] == 1.0 else
                   f"FAILS on {100 * (1 - lam['fraction_positive']):.1f} % of samples")
        srows.append([n, nomv["lambda_min_sym"], lam["min"], verdict])
    summary += [_md_table(["matrix", "nominal λmin(sym)", "worst sampled λmin(sym)", "verdict (sampled)"], srows), ""]
    parts = head + summary + [_equations_section(), _assumptions_section(system), _report_sections(rep),
                              _maps_section(system, rep, figures), _robustness_md(rep)]
    if design is not None:
        parts.append(_design_section(design))
    if sim_results:
        parts.append(_simulation_section(sim_results))
    return Document(title, "\n".join(parts) + "\n", figures, rep)


_CSS = """body{font-family:system-ui,sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;line-height:1.45;color:#222}
table{border-collapse:collapse;margin:1em 0;font-size:90%}td,th{border:1px solid #bbb;padding:3px 7px}th{background:#eee}
pre{background:#f6f6f6;padding:.6em;overflow-x:auto}code{background:#f2f2f2}img{max-width:100%}
.math{background:#fafaf0;border-left:3px solid #cc9;padding:.4em .8em;overflow-x:auto;font-family:monospace;white-space:pre-wrap}"""


def to_html(doc: Document) -> str:
    """Self-contained HTML: figures as data URIs, LaTeX shown as source blocks."""
    from markdown_it import MarkdownIt

    md = doc.markdown
    # display math: keep the LaTeX readable without any external renderer
    blocks = md.split("$$")
    out = []
    for i, b in enumerate(blocks):
        if i % 2 == 1:
            out.append(f'\n<div class="math">{html.escape(b.strip())}</div>\n')
        else:
            out.append(b)
    md = "".join(out)
    body = MarkdownIt("commonmark", {"html": True}).enable("table").render(md)
    for name, png in doc.figures.items():
        uri = "data:image/png;base64," + base64.b64encode(png).decode("ascii")
        body = body.replace(f'src="figures/{name}"', f'src="{uri}"')
    return (f"<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>{html.escape(doc.title)}</title>"
            f"<style>{_CSS}</style></head><body>\n{body}\n</body></html>\n")


def write_document(doc: Document, outdir: str | Path) -> dict[str, Path]:
    """Write ``design-document.md``, ``figures/*.png``, ``design-document.html`` and the report JSON."""
    out = Path(outdir)
    (out / "figures").mkdir(parents=True, exist_ok=True)
    for name, png in doc.figures.items():
        write_bytes_atomic(out / "figures" / name, png)
    paths = {"markdown": out / "design-document.md", "html": out / "design-document.html", "report": out / "report.json"}
    write_text_atomic(paths["report"], json.dumps(doc.report, indent=2, default=float) + "\n")
    write_text_atomic(paths["markdown"], doc.markdown)
    write_text_atomic(paths["html"], to_html(doc))
    return paths
