"""Design documents (`taskfn document`): Markdown + a self-contained HTML page.

The document gathers, for one system or design file: first the verdict
table (every claim — the report's required conditions, a tuned design's
verdicts, the simulation's claims — with holds / fails, how it was
established and the command that reproduces it, and the overall PASS / FAIL
on the required conditions); then the equations of the method (derived with
sympy, :mod:`toolkit.paper.derivations`), the assumptions (sensors, rates, the
calibration-error box), the nominal and sampled margins
(:func:`toolkit.present.report.build_report`), margin maps over the two
parameters that drive each combination most (with the zero contour), the
design's gains with the bound each satisfies and the margin it leaves (when a
design file is given) and the simulation confirmation (tables and figures from
the directory ``taskfn simulate -o DIR`` wrote, when given).

:func:`build_document` returns the content as data (Markdown text with LaTeX
display equations, figures as PNG bytes, the report dict);
:func:`write_document` writes ``design-document.md``, ``figures/*.png`` and
``design-document.html`` atomically. The HTML is one self-contained file:
figures as data URIs, equations as MathML generated offline (sympy's MathML
printer for the derived matrices, latex2mathml for the hand-written LaTeX), no
script and no external resource.
"""

from __future__ import annotations

import base64
import datetime as _dt
import html
import io
import json
import re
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
from .verdicts import bound_text, summary_line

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
    math : dict LaTeX source → HTML fragment
        Display equations of the Markdown (``$$…$$``) that the HTML shows with a
        given rendering (sympy's MathML of the derived matrices) instead of
        converting the LaTeX.
    verdicts : list of dict
        The verdict table's rows (:func:`verdict_rows`).
    """

    title: str
    markdown: str
    figures: dict[str, bytes] = field(default_factory=dict)
    report: dict = field(default_factory=dict)
    math: dict[str, str] = field(default_factory=dict)
    verdicts: list[dict] = field(default_factory=list)


def _md_table(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    def cell(x: Any) -> str:
        if isinstance(x, float):
            return f"{x:.4g}"
        return str(x).replace("|", "\\|")

    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(cell(x) for x in r) + " |" for r in rows]
    return "\n".join(out)


# ---------------------------------------------------------------- equations as MathML (offline)

_MATHML_NS = "http://www.w3.org/1998/Math/MathML"
#: first code point of the Unicode mathematical alphabets: Latin capital, small, Greek capital, small
_ALPHABETS = {"bold": (0x1D400, 0x1D41A, 0x1D6A8, 0x1D6C2), "bold-italic": (0x1D468, 0x1D482, 0x1D71C, 0x1D736)}
_TAG = re.compile(r"\\tag\{([^}]*)\}")


def _styled_char(c: str, variant: str) -> str:
    """``c`` in the Unicode mathematical alphabet ``variant`` (MathML Core renders
    ``mathvariant`` only as "normal": browsers need the styled code point)."""
    A, a, G, g = _ALPHABETS[variant]
    o = ord(c)
    if "A" <= c <= "Z":
        return chr(A + o - 65)
    if "a" <= c <= "z":
        return chr(a + o - 97)
    if 0x391 <= o <= 0x3A9:
        return chr(G + o - 0x391)
    if 0x3B1 <= o <= 0x3C9:
        return chr(g + o - 0x3B1)
    if variant == "bold" and "0" <= c <= "9":
        return chr(0x1D7CE + o - 48)
    return c


def _core_mathml(m: str) -> str:
    """Bold / bold-italic identifiers as styled characters (rendered bold by every MathML engine)."""
    def sub(mt: re.Match) -> str:
        text = "".join(_styled_char(c, mt.group(1)) for c in html.unescape(mt.group(2)))
        return f"<mi>{html.escape(text, quote=False)}</mi>"

    return re.sub(r'<mi mathvariant="(bold|bold-italic)">([^<]*)</mi>', sub, m)


def _split_top(s: str, sep: str) -> list[str]:
    """Split LaTeX ``s`` at ``sep`` (``\\\\`` or ``&``) outside braces and nested environments."""
    parts, depth, env, i, start = [], 0, 0, 0, 0
    while i < len(s):
        if s.startswith("\\begin{", i) or s.startswith("\\end{", i):
            env += 1 if s[i + 1] == "b" else -1
            i = s.index("}", i) + 1
        elif s.startswith(sep, i) and depth == 0 and env == 0:
            parts.append(s[start:i])
            i = start = i + len(sep)
        elif s[i] == "\\":
            i += 2  # a command or an escaped character (\{, \&, \\ inside a matrix)
        else:
            depth += {"{": 1, "}": -1}.get(s[i], 0)
            i += 1
    parts.append(s[start:])
    return parts


def _inner(tex: str) -> str:
    """The content of latex2mathml's ``<math>`` for a LaTeX fragment ('' → an empty row)."""
    from latex2mathml.converter import convert

    if not tex.strip():
        return "<mrow></mrow>"
    m = convert(tex.strip())
    return m[m.index(">") + 1:m.rindex("</math>")]


def latex_to_mathml(tex: str) -> str:
    """A display equation in LaTeX as a MathML ``<math display="block">`` element (offline, latex2mathml).

    An ``align`` environment becomes a table of right / left aligned columns
    with the ``\\tag{…}`` numbers (the paper's) in a third column; no automatic
    numbering is added.
    """
    tex = tex.strip()
    m = re.fullmatch(r"\\begin\{align\*?\}(.*)\\end\{align\*?\}", tex, re.S)
    if m is None:
        tag = _TAG.search(tex)
        body = _inner(_TAG.sub("", tex))
        if tag:
            body = f"<mrow>{body}<mspace width=\"2em\"></mspace><mtext>({html.escape(tag.group(1))})</mtext></mrow>"
        return _core_mathml(f'<math display="block" xmlns="{_MATHML_NS}">{body}</math>')
    rows = []
    for row in _split_top(m.group(1), "\\\\"):
        if not row.strip():
            continue
        tag = _TAG.search(row)
        cells = _split_top(_TAG.sub("", row), "&")
        lhs, rhs = (cells[0], "".join(cells[1:])) if len(cells) > 1 else ("", cells[0])
        num = f"<mtext>({html.escape(tag.group(1))})</mtext>" if tag else ""
        rows.append(f'<mtr><mtd columnalign="right" style="text-align:right">{_inner(lhs)}</mtd>'
                    f'<mtd columnalign="left" style="text-align:left">{_inner(rhs)}</mtd>'
                    f'<mtd columnalign="right" style="text-align:right;padding-left:2em">{num}</mtd></mtr>')
    return _core_mathml(f'<math display="block" xmlns="{_MATHML_NS}"><mtable displaystyle="true">'
                        + "".join(rows) + "</mtable></math>")


def _display_form(M: Any) -> tuple[Any, str]:
    """A derived matrix in the notation a reader expects, and the legend of what changed.

    Roll, pitch and yaw become φ, θ, ψ and sin / cos of a symbol ``s_x`` / ``c_x``
    (display only; the derivation is unchanged)."""
    import sympy as sp

    greek = {"roll": "φ", "pitch": "θ", "yaw": "ψ"}
    rep = {s: sp.Symbol(greek[s.name]) for s in M.free_symbols if s.name in greek}
    out = M.xreplace(rep)
    trig = {}
    for f in out.atoms(sp.sin, sp.cos):
        if f.args[0].is_Symbol:
            trig[f] = sp.Symbol(f"{'s' if f.func is sp.sin else 'c'}_{f.args[0].name}")
    out = out.xreplace(trig)
    legend = []
    if rep:
        legend.append("roll, pitch, yaw = " + ", ".join(greek[k] for k in ("roll", "pitch", "yaw") if any(s.name == k for s in rep)))
    if trig:
        legend.append("s_x = sin x, c_x = cos x")
    return out, (" (" + "; ".join(legend) + ")") if legend else ""


def _sympy_latex(expr: Any) -> str:
    import sympy as sp

    return sp.latex(expr, mat_delim="[")


def _sympy_math_html(expr: Any, collapsed: bool = False, summary: str = "") -> str:
    """sympy's presentation MathML of ``expr`` as a display ``<math>``; a large one in a closed ``<details>``."""
    from sympy.printing.mathml import mathml

    body = mathml(expr, printer="presentation").replace("<mo>-</mo>", "<mo>&#x2212;</mo>")  # a minus, not a hyphen
    m = f'<math display="block" xmlns="{_MATHML_NS}">{body}</math>'
    frag = f'<div class="eq">{_core_mathml(m)}</div>'
    return f"<details><summary>{html.escape(summary)}</summary>{frag}</details>" if collapsed else frag


# ---------------------------------------------------------------- the verdict up front


def _num(x: Any, spec: str = ".4g") -> str:
    """``x`` formatted; ``—`` for None / NaN."""
    return "—" if x is None or (isinstance(x, float) and x != x) else format(x, spec)


def _arg(path: str | Path | None) -> str:
    """A file as a command argument: nothing for the shipped paper set-up."""
    from toolkit.spec.system_file import default_system_path

    if not path:
        return ""
    try:
        if Path(path).resolve() == default_system_path().resolve():
            return ""
    except OSError:  # pragma: no cover - an unresolvable path is shown as given
        pass
    return " " + str(path)


def _same_file(a: Any, b: Any) -> bool:
    try:
        return bool(a) and bool(b) and Path(a).resolve() == Path(b).resolve()
    except OSError:  # pragma: no cover
        return False


def _design_established(name: str, kind: str) -> str:
    """How a tuned design's verdict was established (from its kind and what ``taskfn tune`` computes)."""
    if kind == "certificate":
        return "Lyapunov certificate (SDP), verified on the sampled set"
    if kind == "claim":
        return ("computed: closed form over the box (face and entrance)" if name.startswith("dead_zone_") else
                "computed: contact-phase analysis over the approach envelope")
    if name.startswith(("damping_", "dead_zone_", "contact_")):
        return "computed: closed-form bound at the ends of the stated ranges"
    return "sampled: nominal + samples + NLP worst cases of the error box"


def verdict_rows(rep: dict, design: Any = None, sims: Sequence[dict] = (), source: str | Path | None = None) -> list[dict]:
    """Every claim of the document with its verdict, how it was established and the command that reproduces it.

    Parameters
    ----------
    rep : dict
        :func:`toolkit.present.report.build_report` output (its ``verdict``).
    design : toolkit.spec.design_file.Design, optional
        Its ``verdicts`` (kind required / information / certificate / claim).
    sims : list of dict
        :func:`load_simulations` output (the claims ``taskfn simulate`` judged).
    source : path, optional
        The system or design file (None or the shipped file: no argument).

    Returns
    -------
    list of dict
        ``{"claim", "condition", "result", "holds" (bool or None), "kind", "required",
        "established", "reproduce"}``; ``holds`` is None for an undecided simulation claim.
    """
    src = _arg(source)
    smp = rep["sampled"]
    wc = {w["output"]: w for w in rep.get("robustness", {}).get("worst_case", [])}
    # `taskfn report` and `worst-case` read system files; a design file's report is this document's
    tuned = design is not None and design.provenance.get("system_file") != design.source
    rows = []
    per = f" × {smp['directions']} directions (directional test)" if rep.get("kind") == "directional" else ""
    for c in rep["verdict"]["conditions"]:
        how = f"sampled: {smp['n_samples']} {smp['method']} points{per} (seed {smp['seed']}) + nominal"
        opts = f" --samples {smp['n_samples']} --seed {smp['seed']}"
        cmd = f"taskfn document{src}{opts} -o DIR" if tuned else f"taskfn report{src}{opts}"
        w = wc.get(c["output"])
        if w is not None:
            lowest = w["value"] < smp["results"][c["output"]]["lambda_min_sym"]["min"]
            how += "; worst case found by multistart NLP" + (" (the lowest value)" if lowest else "")
            if not tuned:
                cmd += f"`; `taskfn worst-case{src} --of {c['output']}"
        share = "semi-definite" if c["expected"] == "semidefinite" else "holds"
        result = (("semi-definite, as expected" if c["expected"] == "semidefinite" else "holds") if c["holds"] else "FAILS")
        rows.append({"claim": c["output"], "condition": c["condition"], "holds": bool(c["holds"]), "required": True,
                     "result": f"{result}: min {_num(c['value'])}, {share} on {100 * c['fraction']:.1f} % of samples",
                     "kind": "required", "established": how, "reproduce": cmd})
    if design is not None:
        dsrc = _arg(design.source) or src
        for name, v in design.verdicts.items():
            kind = v.get("kind", "required")
            unit = "" if v.get("unit", "1") in ("1", "-", "") else " " + v["unit"]
            need = (f", needs {bound_text(v)}{unit}" if v.get("sense") else f" vs bound {_num(v['bound'])}{unit}"
                    if "bound" in v else "")
            val = f": value {_num(v.get('value'))}{unit}{need}" if "value" in v else ""
            word = ("information" if kind == "information" else "holds" if v["holds"]
                    else "not certified" if kind == "claim" else "FAILS")
            if kind == "information":  # a value to know, not a condition: its "bound" is a reference
                val = (f": {_num(v.get('value'))}{unit}" + (f" (reference {_num(v['bound'])}{unit})" if "bound" in v else "")
                       if "value" in v else "") + (f"; {v['note']}" if v.get("note") else "")
            if "envelope_lateral_mm" in v:      # the envelope the design inserts from, and how to confirm it
                val += (f"; envelope {_num(v['envelope_lateral_mm'])} mm lateral, {_num(0.5 * v['envelope_height_mm'])}–"
                        f"{_num(v['envelope_height_mm'])} mm above, {_num(v['envelope_tilt_deg'])}°")
            cmd = f"taskfn check{dsrc}" + (f"`; `taskfn contact{dsrc}" if kind == "claim" else "")
            if "envelope_lateral_mm" in v:
                cmd += f"`; `taskfn simulate{dsrc} --scenario large-error --envelope design"
            rows.append({"claim": name, "condition": v["condition"], "required": kind == "required",
                         "holds": None if kind == "information" else bool(v["holds"]),
                         "result": word + val, "kind": kind, "established": _design_established(name, kind),
                         "reproduce": cmd})
    for s in sims:
        m = s["metrics"]
        n = sum(v["episodes"] for v in m["variants"].values())
        dsrc = _arg(m.get("design"))
        other = (f" with {Path(m['design']).name}, another file than this document's" if source and m.get("design")
                 and not _same_file(m["design"], source) else "")
        for c in m.get("claims", []):
            holds_ = {"CONFIRMED": True, "REFUTED": False}.get(c["verdict"])
            rows.append({"claim": f"{m['scenario']}: {c['claim']}", "condition": c["statement"], "holds": holds_,
                         "required": False, "result": f"{c['verdict'].lower()}: {c['detail']}", "kind": "simulation claim",
                         "established": f"simulated (DART PA-10, {n} episode{'s' if n != 1 else ''}){other}",
                         "reproduce": f"taskfn simulate{dsrc} --scenario {m['scenario']} -o DIR"})
    return rows


#: the verdict column's mark: holds, fails, undecided
_MARK = {True: "✔ ", False: "✘ ", None: ""}


def overall_verdict(rows: list[dict]) -> tuple[bool, list[str], int]:
    """The document's verdict from its rows (:func:`verdict_rows`): (holds, the required rows that fail, how many
    are required)."""
    req = [r for r in rows if r["required"]]
    bad = [r["claim"] for r in req if not r["holds"]]
    return not bad, bad, len(req)


def _open_claims(rows: list[dict]) -> list[str]:
    """The document's claims and certificates that do not hold (simulation claims are listed per scenario)."""
    return [r["claim"] for r in rows if r["kind"] in ("claim", "certificate") and r["holds"] is False]


def verdict_line(doc: Document) -> str:
    """The one-line verdict ``taskfn document`` prints (:func:`toolkit.present.verdicts.summary_line`, over the
    report's conditions and the design's)."""
    _, bad, n = overall_verdict(doc.verdicts)
    return summary_line("the design", bad, n, _open_claims(doc.verdicts))


def _verdict_section(rows: list[dict], sims: Sequence[dict]) -> str:
    _, bad, n = overall_verdict(rows)
    if bad:
        overall = f"**The design FAILS**: {len(bad)} of {n} required conditions fail ({', '.join(bad)})."
    else:
        overall = f"**The design PASSES**: every required condition holds ({n} of {n})."
    lines = ["## Verdict", "", overall, ""]
    open_claims = _open_claims(rows)
    if open_claims:
        lines.append(f"- Claims not certified (reported, not required): {', '.join(open_claims)}.")
    for s in sims:
        m = s["metrics"]
        vs = [c["verdict"] for c in m.get("claims", [])]
        counts = ", ".join(f"{vs.count(v)} {v.lower()}" for v in ("CONFIRMED", "REFUTED", "UNDECIDED") if v in vs)
        lines.append(f"- Simulation `{m['scenario']}`: **{m.get('verdict', '—')}** ({counts or 'no claim'}).")
    lines += ["", "Each claim, how it was established (proven / sampled / found by NLP / computed / simulated — "
              "sampled and NLP verdicts are evidence, not proofs) and the command that reproduces it"
              + (" (add the run's `--seeds` / `--short` to `taskfn simulate`: its metrics do not record them)" if sims else "")
              + ":", "",
              _md_table(["claim", "condition", "verdict", "kind", "established", "reproduce with"],
                        [[r["claim"], r["condition"], ("? " if r["kind"] == "simulation claim" and r["holds"] is None else _MARK[r["holds"]]) + (f"**{r['result']}**" if r["holds"] is False else r["result"]),
                          r["kind"], r["established"], f"`{r['reproduce']}`"]
                         for r in rows]), ""]
    return "\n".join(lines)


# ---------------------------------------------------------------- simulation results (`taskfn simulate -o DIR`)

#: the scenarios in the paper's order (sims.scenarios.SCENARIOS)
_SCENARIO_ORDER = ("cover", "insertion", "large-error", "refute")
#: figures ``taskfn simulate`` writes per scenario (glob, caption)
_SIM_FIGURES = {
    "cover": [("fig4_*.png", "image error and velocities of one episode (cf. the paper's Fig. 4)")],
    "insertion": [("fig7_8_forces.png", "forces and torques (10 ms means) vs time, pure vision vs vision + force "
                   "(cf. Figs. 7–8)"), ("fig9_paths.png", "peg-tip paths in the hole frame (cf. Fig. 9)")],
    "large-error": [("fig9_large_error.png", "peg-tip paths from the large initial errors (cf. Fig. 9)")],
    "refute": [("refute.png", "simulated outcome vs the analysis' verdict per variant")],
}


def load_simulations(paths: Sequence[str | Path]) -> list[dict]:
    """Read the results of ``taskfn simulate``: output directories or ``<scenario>_metrics.json`` files.

    A directory contributes every ``*_metrics.json`` in it, with the scenario's figures
    found beside it. Returns ``[{"path", "metrics", "figures": {file name: PNG bytes}}]``
    in the paper's scenario order.

    Raises
    ------
    InputError
        A path that does not exist, a directory without metrics, a file that is not a
        simulate metrics JSON.
    """
    from toolkit.errors import InputError

    files: list[Path] = []
    for p in map(Path, paths):
        if p.is_dir():
            found = sorted(p.glob("*_metrics.json"))
            if not found:
                raise InputError(f"--sim {p}: no *_metrics.json in this directory (expected what `taskfn simulate -o DIR` writes)")
            files += found
        elif p.is_file():
            files.append(p)
        else:
            raise InputError(f"--sim {p}: no such file or directory")
    out = []
    for f in files:
        try:
            m = json.loads(f.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise InputError(f"--sim {f}: not a readable metrics JSON ({exc})") from None
        if not isinstance(m, dict) or not {"scenario", "variants"} <= set(m):
            raise InputError(f"--sim {f}: not a `taskfn simulate` metrics JSON (no 'scenario' and 'variants')")
        figs = {}
        for pattern, _ in _SIM_FIGURES.get(m["scenario"], []):
            for png in sorted(f.parent.glob(pattern)):
                figs[png.name] = png.read_bytes()
        out.append({"path": f, "metrics": m, "figures": figs})
    rank = {s: i for i, s in enumerate(_SCENARIO_ORDER)}
    return sorted(out, key=lambda s: (rank.get(s["metrics"]["scenario"], len(rank)), str(s["path"])))


def _failures(v: dict) -> str:
    reasons = [f["reason"] for f in v.get("failures", [])]
    return ", ".join(f"{reasons.count(x)} {x}" for x in sorted(set(reasons), key=lambda x: (-reasons.count(x), x))) or "—"


def _stat(v: dict, key: str, which: str = "mean", spec: str = ".3g") -> str:
    return _num((v.get(key) or {}).get(which), spec)


def _variants_table(m: dict) -> str:
    rows = []
    for label, v in m["variants"].items():
        ok = round(v["success_rate"] * v["episodes"])
        rows.append([label, v["episodes"], ok, _failures(v), _stat(v, "final_translation_mm"), _stat(v, "final_rotation_deg"),
                     _stat(v, "time_s"), _stat(v, "peak_force_10ms_N", "max"), _stat(v, "peak_torque_10ms_Nm", "max"),
                     "yes" if v.get("joint_limits_respected", True) else "**no**"])
    return _md_table(["variant", "episodes", "successes", "failures", "final error [mm]", "final error [°]",
                      "time [s]", "peak force 10 ms [N]", "peak torque 10 ms [N·m]", "joint limits kept"], rows)


def _paper_tables(m: dict) -> list[str]:
    """The paper's numbers beside ours, where the metrics carry them."""
    out = []
    if m.get("table1"):
        rows = []
        for d, r in m["table1"].items():
            p, t, q = r["paper"], r["final_translation_mm"], r["final_rotation_deg"]
            rows.append([d, f"{_num(t['one'], '.2f')} / {p['translation_mm']:g}",
                         f"{_num(t['paired_improvement_pct']['mean'], '.0f')} / {p['translation_gain_pct']:g}",
                         f"{_num(q['one'], '.2f')} / {p['rotation_deg']:g}",
                         f"{_num(q['paired_improvement_pct']['mean'], '.0f')} / {p['rotation_gain_pct']:g}",
                         f"{100 * r['success_rate']['one']:.0f} % / {100 * r['success_rate']['two']:.0f} %"])
        out += ["Table 1 of the paper beside ours (ours / paper; improvement = two cameras over one, paired per seed):", "",
                _md_table(["displacement", "one camera [mm]", "improvement translation [%]", "one camera [°]",
                           "improvement rotation [%]", "successes one / two cameras"], rows), ""]
    fr = m.get("force_ratio_vision_over_combined")
    if fr:
        ps = fr.get("per_seed_force_10ms") or {}
        rows = [["peak force, 10 ms means", _num(fr.get("peak_force_10ms_N"), ".3g"), _num(fr.get("paper"), "g")],
                ["peak force, 1 kHz", _num(fr.get("peak_force_N"), ".3g"), "—"],
                ["peak torque, 10 ms means", _num(fr.get("peak_torque_10ms_Nm"), ".3g"), "—"],
                ["per seed (10 ms force)", f"{_num(ps.get('mean'), '.3g')} ± {_num(ps.get('std'), '.2g')} (n = {ps.get('n', 0)})", "—"]]
        out += ["Pure vision over vision + force (ratio of the means of the peaks; Figs. 7–8: about 9)"
                + (f"; clearance {m['clearance_mm']:g} mm" if "clearance_mm" in m else "")
                + (f", friction μ = {m['friction']:g}" if m.get("friction") is not None else "") + ":", "",
                _md_table(["ratio vision / combined", "ours", "paper"], rows), ""]
    if m.get("refutation"):
        rows = [[r["variant"], r["seed"], r["simulation"], f"{r['outcome']} ({r['outcome_reason']})",
                 "stable" if r["stable_eig"] else "unstable", _num(r["lambda_min_sym"]), _num(r["min_real_eig"]),
                 "yes" if r["sampled_data_stable"] else "no",
                 "—" if r["agree_eig"] is None else ("yes" if r["agree_eig"] else "**NO**")] for r in m["refutation"]]
        rate = m.get("agreement_rate_eig")
        out += [f"The analysis against the simulation, per episode (agreement {_num(None if rate is None else 100 * rate, '.0f')} % "
                f"of {m.get('decided', 0)} decided episodes; {m.get('undecided', 0)} undecided):", "",
                _md_table(["variant", "seed", "simulation", "outcome for the claim", "analysis verdict (min Re eig, sampled-data)",
                           "λmin(sym Σκ M)", "min Re eig", "sampled-data stable", "agrees"], rows), ""]
    return out


def _simulation_section(sims: Sequence[dict], figures: dict[str, bytes], source: Any = None) -> str:
    lines = ["## 7. Simulation confirmation (DART PA-10)", "",
             "Results of `taskfn simulate` from " + ", ".join(f"`{s['path']}`" for s in sims) + ".", ""]
    for s in sims:
        m = s["metrics"]
        other = source is not None and m.get("design") and not _same_file(m["design"], source)
        lines += [f"### Scenario `{m['scenario']}`: {m.get('verdict', '—')}", "",
                  *([f"**Note**: simulated with `{m['design']}`, not this document's `{source}`.", ""] if other else []),
                  f"Design `{m.get('design', '—')}`, λ = {_num(m.get('gain'), 'g')} 1/s, "
                  f"{'elastic' if m.get('elastic_arm') else 'rigid'} arm. Final errors and times are means over the "
                  "successful episodes; peak forces the largest 10 ms mean (what the force loop sees).", "",
                  _variants_table(m), "", *_paper_tables(m)]
        if m.get("claims"):
            lines += [f"- **{c['verdict']}** {c['claim']}: {c['statement']} — {c['detail']}" for c in m["claims"]]
            lines.append("")
        captions = dict(_SIM_FIGURES.get(m["scenario"], []))
        for name, png in s["figures"].items():
            key = f"sim_{m['scenario']}_{name}"
            figures[key] = png
            cap = next((c for pat, c in captions.items() if Path(name).match(pat)), name)
            lines += [f"![{m['scenario']}: {cap}](figures/{key})", "", f"*{name}*: {cap}.", ""]
    return "\n".join(lines)


def _equations_section(math: dict[str, str]) -> str:
    """§1: the method's equations (LaTeX in the Markdown) and the sympy derivations.

    ``math`` receives, for each derived matrix, its LaTeX source → the HTML fragment
    of sympy's own MathML (presentation) rendering, which :func:`to_html` uses
    instead of converting the LaTeX."""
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
        shown, legend = _display_form(d.result)
        tex = _sympy_latex(shown)
        rows, cols = d.result.shape
        parts += [f"The {rows}×{cols} matrix as sympy derives it{legend}:", "", "$$" + tex + "$$", ""]
        math[tex] = _sympy_math_html(shown, collapsed=rows * cols > 12, summary=f"the {rows}×{cols} matrix, expanded")
    return "\n".join(parts)


def _assumptions_section(system: System) -> str:
    rows = []
    for n, c in system.cameras.items():
        K = c.intrinsics
        t = c.eTc[:3, 3] * 1e3
        rows.append([n, "camera", f"fx={K.fx:g}, fy={K.fy:g}, u0={K.u0:g}, v0={K.v0:g} px",
                     f"eT̂c t = ({t[0]:.0f}, {t[1]:.0f}, {t[2]:.0f}) mm", f"{c.n_points} points{' (2.5-D features, eq. 18)' if c.is_25d else ''}, depth {c.depth if isinstance(c.depth, str) else f'{c.depth * 1e3:g} mm'}"])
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


def _plot_map(m: dict, title: str, key: str = "lambda_min_sym", label: str = "λmin(sym M)",
              level: float = 0.0) -> bytes:
    """A margin map ``m[key]`` over ``m["x"]`` × ``m["y"]`` with the contour ``level`` when it crosses (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.2, 4.2), dpi=110)
    X, Y = np.meshgrid(m["x"], m["y"])
    cs = ax.contourf(X, Y, m[key], levels=20, cmap="viridis")
    fig.colorbar(cs, ax=ax, label=label)
    if m[key].min() < level < m[key].max():
        ax.contour(X, Y, m[key], levels=[level], colors="red", linewidths=2)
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
    if "command" not in design.provenance:
        lines += ["These are the system file's own values, not a tuned design (`taskfn tune` derives one); they are "
                  "checked below as `taskfn check` checks them.", ""]
    if design.verdicts:
        rows = [[n, v["condition"], "yes" if v["holds"] else "**NO**", v.get("value", "—"), bound_text(v) or "—",
                 v.get("margin", "—"), v.get("unit", ""), v.get("kind", "")] for n, v in design.verdicts.items()]
        lines += ["Each value with the bound it satisfies and the margin it leaves:", "",
                  _md_table(["item", "condition", "holds", "value", "bound", "margin", "unit", "verdict kind"], rows), ""]
    return "\n".join(lines)


def verified_verdicts(design: Any) -> dict:
    """The design's verdicts as ``taskfn check`` computes them now (the file's recorded ones are not trusted: a
    hand edit or another taskfn version could have made them stale), and the recorded certificates check does not
    recompute (the Lyapunov certificates of ``taskfn tune``), marked as recorded (for the λ and κ they were found
    with); any other recorded verdict check no longer computes is dropped. A system file's own values get the
    same verdicts as from ``taskfn check SYSTEM.toml``."""
    from toolkit.study.check import check

    out = dict(check(design)["verdicts"])
    for k, v in design.verdicts.items():
        if k not in out and v.get("kind") == "certificate":
            out[k] = {**v, "note": (v.get("note", "") + "; " if v.get("note") else "")
                      + "recorded by taskfn tune, not recomputed by taskfn check"}
    return out


def build_document(system: System, design: Any = None, sim_results: Sequence[str | Path] = (),
                   n_samples: int | None = None, seed: int = 0) -> Document:
    """Assemble the design document.

    Parameters
    ----------
    system : System
        The system (for a design: ``design.system``, the design's values applied).
    design : toolkit.spec.design_file.Design, optional
        Adds the gains, bounds and margins section and the design's verdicts, verified again
        (:func:`verified_verdicts`: those of ``taskfn check``).
    sim_results : paths
        Output directories of ``taskfn simulate -o DIR`` (every ``*_metrics.json``
        in them, with the figures beside) or single metrics JSON files.
    n_samples, seed : sampling of the error box for the report section (default 4096; 64 for a system
        with 2.5-D cameras, whose sections are :mod:`toolkit.present.document25d`'s: the directional test).

    Raises
    ------
    InputError
        A simulation path is missing or is not simulate output (checked before
        the analysis runs).
    """
    sims = load_simulations(sim_results)
    rep = build_report(system, n_samples=n_samples, seed=seed)
    if design is not None:
        design = design.replace(verdicts=verified_verdicts(design))
    figures: dict[str, bytes] = {}
    math: dict[str, str] = {}
    title = f"Design document — {system.name}"
    source = design.source if design is not None and design.source else system.source
    head = [
        f"# {title}",
        "",
        f"Generated by taskfn {__version__} on {_dt.datetime.now(_dt.UTC).strftime('%Y-%m-%d %H:%M UTC')} "
        f"from `{source}`.",
        "",
        "Method: Malis, Morel & Chaumette, *Robot Control Using Disparate Multiple Sensors* "
        "(equation numbers are the paper's).",
        "",
    ]
    rows = verdict_rows(rep, design, sims, source)
    if system.has_25d:
        from . import document25d as d25

        body = [_equations_section(math), d25.equations_25d(), _assumptions_section(system),
                d25.report_sections_25d(system, rep), d25.maps_section_25d(system, rep, figures)]
    else:
        body = [_equations_section(math), _assumptions_section(system), _report_sections(rep),
                _maps_section(system, rep, figures), _robustness_md(rep)]
    parts = [*head, _verdict_section(rows, sims), *body]
    if design is not None:
        parts.append(_design_section(design))
    if sims:
        parts.append(_simulation_section(sims, figures, source))
    return Document(title, "\n".join(parts) + "\n", figures, rep, math, rows)


_CSS = """body{font-family:system-ui,sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;line-height:1.45;color:#222}
table{border-collapse:collapse;margin:1em 0;font-size:90%}td,th{border:1px solid #bbb;padding:3px 7px;vertical-align:top}th{background:#eee}
pre{background:#f6f6f6;padding:.6em;overflow-x:auto}code{background:#f2f2f2}img{max-width:100%}
.eq{background:#fafaf0;border-left:3px solid #cc9;padding:.4em .8em;margin:.8em 0;overflow-x:auto}
math{font-family:"STIX Two Math","Cambria Math","Latin Modern Math","DejaVu Math TeX Gyre",math}math[display=block]{font-size:115%}
td code{overflow-wrap:anywhere}code .w{white-space:nowrap}details{margin:.6em 0}summary{cursor:pointer;color:#555}"""


def to_html(doc: Document) -> str:
    """Self-contained HTML: figures as data URIs, every display equation as MathML (no script, no network).

    The derived matrices use sympy's MathML (``doc.math``); the other ``$$…$$``
    blocks are converted from LaTeX with :func:`latex_to_mathml`.
    """
    from markdown_it import MarkdownIt

    blocks = doc.markdown.split("$$")
    out, eqs = [], []
    for i, b in enumerate(blocks):
        if i % 2 == 1:
            tex = b.strip()
            eqs.append(doc.math.get(tex) or f'<div class="eq">{latex_to_mathml(tex)}</div>')
            out.append(f"\n\nMATHBLOCK{len(eqs) - 1}END\n\n")  # a paragraph of its own, replaced after rendering
        else:
            out.append(b)
    body = MarkdownIt("commonmark", {"html": True}).enable("table").render("".join(out))
    body = re.sub(r"<p>MATHBLOCK(\d+)END</p>", lambda m: eqs[int(m.group(1))], body)
    # an option of a command never wraps after its hyphen (a long path in a table may; copying gives the same text)
    body = re.sub(r"<code>([^<]* [^<]*)</code>",
                  lambda m: "<code>" + " ".join(f'<span class="w">{t}</span>' if t.startswith("-") else t
                                                for t in m.group(1).split(" ")) + "</code>", body)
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
