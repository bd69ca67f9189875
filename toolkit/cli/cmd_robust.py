"""`taskfn worst-case | radius | certify | domain`: robustness to calibration errors.

Thin: parse, call :mod:`toolkit.present.robust_reports`, print with rich (or JSON).
Each command is a module-level function (importable and testable);
:func:`register` adds them to the ``taskfn`` application.
"""

from __future__ import annotations

from pathlib import Path

import typer
from rich.markup import escape

from toolkit.errors import InputError
from toolkit.spec.system_file import load_system

from ._common import (
    JSON_FILE_OPT,
    JSON_OPT,
    MARGIN_OPT,
    OUTPUTS_OPT,
    SYSTEM_ARG,
    check_output_path,
    console,
    emit_json,
    fits,
    fmt,
    split_list,
)

#: what the worst-case table says about how the worst case was found
_WORST_NOTE = ("Found by multistart IPOPT from Sobol points and box vertices, re-verified with numpy eigenvalues; "
               "not a proof (see taskfn certify).")
_CERTIFY_NOTE = ("certified = proof over the whole cell; refuted = a re-verified counterexample inside; "
                 "undecided = neither (see --json for the cells)")
_DOMAIN_NOTE = ("Extents of the level set ‖ê‖ < c* along each axis of the end-effector displacement; ‖t‖, ‖θu‖: smallest "
                "over sampled pure translations / rotations; combined: (‖t‖/ρt)² + (‖θu‖/ρr)² ≤ α².")


def _box_fraction(v: dict) -> float:
    """|error| as a fraction of its box bound (sorting key of the largest errors first)."""
    return abs(v["value"]) / max(abs(v["lo"]), abs(v["hi"]), 1e-300)


# ---------------------------------------------------------------------------
# worst-case
# ---------------------------------------------------------------------------

def worst_case(
    system: Path | None = SYSTEM_ARG,
    outputs: list[str] | None = OUTPUTS_OPT,
    condition: str = typer.Option("sym", "--condition", help="sym (λ_min(sym M)), eig (min Re eig M) or both."),
    scale: float = typer.Option(1.0, "--scale", min=0.0, help="Scale of the error box about θ = 0."),
    samples: int | None = typer.Option(None, "--samples", min=1, help="Sobol seed points (plus box vertices); default 2048, 64 for a system with 2.5-D cameras."),
    starts: int = typer.Option(4, "--starts", min=1, help="IPOPT starts."),
    seed: int = typer.Option(0, "--seed", min=0, help="Sobol seed."),
    json_out: bool = typer.Option(False, "--json", help="Print JSON (with units)."),
    out_file: Path | None = JSON_FILE_OPT,
    plot: Path | None = typer.Option(None, "--plot", help="Margin map (PNG/SVG) around the worst case of the first output."),
) -> None:
    """The smallest margin over the error box, by multistart NLP (IPOPT), re-verified in numpy (2.5-D cameras: the directional test over samples and a search of the box's bounds; --starts does not apply)."""
    from toolkit.present.report25d import has_25d
    from toolkit.present.robust_reports import worst_case_report

    sysobj = load_system(system)
    check_output_path(out_file, sysobj.output_names)
    check_output_path(plot)
    if has_25d(sysobj):
        _worst_case_25d(sysobj, outputs, condition, scale, samples or 64, seed, json_out, out_file, plot)
        return
    rep = worst_case_report(sysobj, outputs, condition, scale=scale, n_samples=samples or 2048, n_starts=starts, seed=seed)
    if plot is not None:
        _plot_worst(sysobj, rep, plot)
    if not emit_json(rep, json_out, out_file):
        _print_worst_case(sysobj, rep, scale)


def _outputs_25d(sysobj, outputs, condition: str, plot) -> list[str]:
    """The outputs of a robustness command on a system with 2.5-D cameras (one test: --condition and --plot refused)."""
    if condition != "sym" or plot is not None:
        raise InputError("a system with 2.5-D cameras has the directional test only (docs/report.md): "
                         "--condition and --plot do not apply")
    names = list(outputs or sysobj.output_names)
    unknown = [o for o in names if o not in sysobj.output_names]
    if unknown:
        raise InputError(f"--of {unknown[0]!r}: unknown output (expected one of: {', '.join(sysobj.output_names)})")
    return names


def _worst_case_25d(sysobj, outputs, condition, scale, samples, seed, json_out, out_file, plot) -> None:
    """``taskfn worst-case`` of a system with 2.5-D cameras: the directional test, sampled and searched."""
    import time

    from toolkit.analysis.directional import directional_worst_case

    names = _outputs_25d(sysobj, outputs, condition, plot)
    t0 = time.perf_counter()
    res = []
    for o in names:
        t1 = time.perf_counter()
        w = directional_worst_case(sysobj, o, n_samples=samples, seed=seed, scale=scale)
        th = {sysobj.box.keys[i]: {"value": float(v), "unit": sysobj.box.params[i].unit,
                                   "lo": float(sysobj.box.params[i].lo), "hi": float(sysobj.box.params[i].hi)}
              for i, v in enumerate(w["theta"])
              if v != 0.0 and sysobj.box.params[i].sensor in sysobj.combinations.get(o, {o: 1.0})}
        res.append({"output": o, "condition": "directional", "value": w["margin"], "sampled_value": w["sampled_margin"],
                    "direction": [float(x) for x in w["direction"]], "theta": th, "evaluations": w["evaluations"],
                    "time_s": time.perf_counter() - t1})
    rep = {"kind": "worst-case", "condition": "directional", "system": sysobj.name, "scale": scale,
           "label": f"{samples} Sobol samples and a coordinate search over the box's bounds; found, not proven",
           "results": res, "time_s": time.perf_counter() - t0}
    if emit_json(rep, json_out, out_file):
        return
    t, shown = _robust_table(f"Worst calibration error — {sysobj.name} (box × {scale:g}), 2.5-D: directional test",
                      (("output", False), ("worst μ", True), ("best\nsample", True), (escape("time\n[s]"), True)))
    for r in res:
        t.add_row(r["output"], fmt(r["value"]), fmt(r["sampled_value"]), f"{r['time_s']:.1f}")
    con = console()
    con.print(shown)
    for r in res:
        con.print(f"[bold]{r['output']}[/bold]: at {escape(_errors_text(r['theta']))}")
    con.print(f"μ = min over unit twists ξ of ξᵀ g(ξ) at the goal (docs/report.md); {rep['label']}. "
              f"total {rep['time_s']:.1f} s")


def _errors_text(theta: dict) -> str:
    """The largest errors (relative to the box) of a worst case, ``key +value unit``; θ = 0 said so."""
    errs = sorted(theta.items(), key=lambda kv: -_box_fraction(kv[1]))
    if not errs:
        return "θ = 0 (no calibration error)"
    # the full sensor.param key (which camera's fx); no unit for relative errors (unit "1")
    es = ", ".join(f"{k} {v['value']:+.3g}" + ("" if v["unit"] in ("1", "") else f" {v['unit']}") for k, v in errs[:4])
    return es + (f" (+{len(errs) - 4} more)" if len(errs) > 4 else "")


def _robust_table(title: str, columns):
    """A table of the robustness commands that fits 80 columns: numbers right-aligned and never cut, text
    wrapped at spaces (``columns``: (header, numeric)); the title is a line of its own above it (wrapped at
    the console's width, not the table's)."""
    from rich import box
    from rich.console import Group
    from rich.table import Table

    t = Table(box=box.SIMPLE_HEAD, pad_edge=False)
    for c, num in columns:
        t.add_column(c, justify="right" if num else "left", no_wrap=num, overflow="fold")
    return t, Group(title, t)


def _conditions_column(results: list[dict]) -> tuple[bool, str]:
    """(show a condition column, the title's words): one condition for every row goes in the title instead."""
    conds = list(dict.fromkeys(r["condition"] for r in results))
    words = {"sym": "λ_min(sym M)", "eig": "min Re eig M"}
    return len(conds) > 1, ("" if len(conds) != 1 else words.get(conds[0], conds[0]))


def _print_worst_case(sysobj, rep: dict, scale: float) -> None:
    many, cond = _conditions_column(rep["results"])
    cols = [("output", False)] + [("condition", False)] * many + [
        ("worst", True), ("sym M there", False), ("best\nsample", True), ("verified", False), (escape("time\n[s]"), True)]
    t, shown = _robust_table(f"Worst calibration error — {sysobj.name} (box × {scale:g}{', ' + cond if cond else ''})", cols)
    for r in rep["results"]:
        t.add_row(r["output"], *[r["condition"]] * many, fmt(r["value"]), r["definiteness"], fmt(r["sampled_value"]),
                  "yes" if r["verified"] else "NO", f"{r['time_s']:.2f}")
    con = console()
    con.print(shown)
    for r in rep["results"]:
        con.print(f"[bold]{r['output']}[/bold] {r['condition']}: at {escape(_errors_text(r['theta']))}")
    con.print(_WORST_NOTE)
    con.print(f"total {rep['time_s']:.2f} s")


def _plot_worst(sysobj, rep: dict, path: Path) -> None:
    """Margin map over the two largest errors (relative to the box) of the first output's worst case."""
    from toolkit.present.robust_plots import margin_map

    r = rep["results"][0]
    th = r["theta"]
    if len(th) < 2:
        raise InputError(f"worst-case --plot: the worst case of {r['output']!r} has fewer than two non-zero errors")
    ks = sorted(th, key=lambda k: -_box_fraction(th[k]))[:2]
    lo = [min(th[k]["lo"], th[k]["hi"]) for k in ks]
    hi = [max(th[k]["lo"], th[k]["hi"]) for k in ks]
    fixed = {k: v["value"] for k, v in th.items() if k not in ks}
    margin_map(sysobj, r["output"], ks, lo, hi, path, fixed=fixed, point=[th[k]["value"] for k in ks],
               condition=r["condition"],
               title=f"{r['output']}: worst {r['condition_text']} = {r['value']:.4g} (others at the worst case)")


# ---------------------------------------------------------------------------
# radius
# ---------------------------------------------------------------------------

def radius(
    system: Path | None = SYSTEM_ARG,
    outputs: list[str] | None = OUTPUTS_OPT,
    condition: str = typer.Option("sym", "--condition", help="sym, eig or both."),
    margin: float = MARGIN_OPT,
    max_scale: float = typer.Option(20.0, "--max-scale", min=0.0, help="Search up to this multiple of the box."),
    weakest: int = typer.Option(5, "--weakest", min=0, help="Parameters listed per output."),
    json_out: bool = JSON_OPT,
    out_file: Path | None = JSON_FILE_OPT,
    plot: Path | None = typer.Option(None, "--plot", help="Margin map of the two weakest parameters of the first output, box at the radius dashed."),
) -> None:
    """How much calibration error the design tolerates: box scale and each parameter alone, in physical units."""
    from toolkit.present.robust_reports import radius_report

    sysobj = load_system(system)
    check_output_path(out_file, sysobj.output_names)
    check_output_path(plot)
    from toolkit.present.report25d import has_25d

    if has_25d(sysobj):
        _radius_25d(sysobj, outputs, condition, margin, max_scale, weakest, json_out, out_file, plot)
        return
    rep = radius_report(sysobj, outputs, condition, margin=margin, max_scale=max_scale)
    if plot is not None:
        _plot_radius(sysobj, rep, plot)
    if not emit_json(rep, json_out, out_file):
        _print_radius(sysobj, rep, margin, weakest)


def _radius_25d(sysobj, outputs, condition, margin, max_scale, weakest, json_out, out_file, plot) -> None:
    """``taskfn radius`` of a system with 2.5-D cameras: each parameter alone under the directional test."""
    import time

    from toolkit.analysis.directional import directional_radius

    names = _outputs_25d(sysobj, outputs, condition, plot)
    t0 = time.perf_counter()
    rep = {"kind": "directional", "system": sysobj.name,
           "results": [directional_radius(sysobj, o, margin=margin, max_scale=max_scale) for o in names]}
    rep["time_s"] = time.perf_counter() - t0
    if emit_json(rep, json_out, out_file):
        return
    con = console()
    con.print(f"Robustness radius — {sysobj.name}: 2.5-D cameras, each parameter alone under the directional "
              f"test μ ≥ {margin:g} (docs/report.md); the box scale s* is not computed")
    for r in rep["results"]:
        if r["status"] == "fails_at_nominal":
            con.print(f"[bold]{r['output']}[/bold]: fails at θ = 0 (μ = {fmt(r['nominal_margin'])})")
            continue
        con.print(f"[bold]{r['output']}[/bold] (μ = {r['nominal_margin']:.4g} at θ = 0, {r['time_s']:.0f} s): "
                  f"{_STATUS_TEXT.get(r['status'], r['status'])}; weakest parameters alone:")
        _bullets(con, [f"{p['text']} ({p['box_multiple']:.3g} × its bound)" for p in r["weakest"][:weakest]])


#: the radius statuses in words (the JSON keeps the names)
_STATUS_TEXT = {"breaks": "breaks", "holds_to_limit": "holds to the limit", "fails_at_nominal": "fails at θ = 0"}


def _bullets(con, items: list[str]) -> None:
    """``  • text`` lines wrapped at the console's width, continuation lines indented under the text."""
    import textwrap

    for it in items:
        con.print(textwrap.fill(it, width=max(con.width, 40), initial_indent="  • ", subsequent_indent="    ",
                                break_long_words=False, break_on_hyphens=False), markup=False, soft_wrap=True)


def _print_radius(sysobj, rep: dict, margin: float, weakest: int) -> None:
    con = console()
    many, cond = _conditions_column(rep["results"])
    cols = [("output", False)] + [("condition", False)] * many + [
        ("status", False), ("box scale s*", True), ("breaks at", True), (escape("time\n[s]"), True)]
    t, shown = _robust_table(f"Robustness radius — {sysobj.name} ({cond + ' ' if cond else ''}≥ {margin:g})", cols)
    for r in rep["results"]:
        s_txt = ("≥ " if r["status"] == "holds_to_limit" else "") + fmt(r["scale"])
        semi = r["status"] == "fails_at_nominal" and sysobj.semidefinite_by_design(r["output"])
        status = "semi exp." if semi else _STATUS_TEXT.get(r["status"], r["status"])
        t.add_row(r["output"], *[r["condition"]] * many, status, "—" if semi else s_txt,
                  "—" if semi else fmt(r["scale_break"]), f"{r['time_s']:.2f}")
    con.print(shown)
    for r in rep["results"]:
        if r["status"] == "fails_at_nominal" and sysobj.semidefinite_by_design(r["output"]):
            con.print(f"[bold]{r['output']}[/bold]: semi-definite by design (rank-1 point contact, eq. 27): "
                      f"λ_min = {fmt(r['breaking_value'])} at θ = 0, as expected, so no positivity radius; "
                      f"`taskfn certify --of {r['output']}` proves it semi-definite on the whole box")
            continue
        if r["status"] == "fails_at_nominal":
            con.print(f"[bold]{r['output']}[/bold]: the condition already fails at θ = 0 "
                      f"(value {fmt(r['breaking_value'])}): no radius")
            continue
        reach = (f"holds to the search limit, {r['scale']:.4g} × the box (no break found)"
                 if r["status"] == "holds_to_limit" else f"holds up to {r['scale']:.4g} × the box")
        con.print(f"[bold]{r['output']}[/bold] ({r['condition']}): {reach}; weakest parameters alone:")
        _bullets(con, [f"{p['text']} ({p['box_multiple']:.3g} × its bound)" for p in r["weakest"][:weakest]])


def _plot_radius(sysobj, rep: dict, path: Path) -> None:
    """Margin map over the two weakest parameters of the first output with a radius, the box at the radius dashed."""
    from toolkit.analysis.robust.radius import PHYSICAL_SCALE_MIN
    from toolkit.present.robust_plots import margin_map

    r = next((x for x in rep["results"] if x["status"] != "fails_at_nominal"), None)
    if r is None:
        raise InputError("radius --plot: every output fails at θ = 0")
    ks = list(dict.fromkeys(p["key"] for p in r["weakest"]))
    if len(ks) < 2:
        ks = list(r["box_at_radius"])[:2]
    ks = ks[:2]
    box = sysobj.box
    lo, hi, rect = [], [], []
    for k in ks:
        p = box.params[box.index(k)]
        reach = max(abs(p.lo), abs(p.hi)) * max(2.5 * r["scale"], 1.5)
        lo.append(max(-reach, PHYSICAL_SCALE_MIN) if p.name.endswith("_scale") and p.lo < 0 else (-reach if p.lo < 0 else 0.0))
        hi.append(reach if p.hi > 0 else 0.0)
        rect.append((p.lo * r["scale"], p.hi * r["scale"]))
    margin_map(sysobj, r["output"], ks, lo, hi, path, box=rect,
               title=f"{r['output']}: the box at the radius s* = {r['scale']:.3g} (dashed)")


# ---------------------------------------------------------------------------
# certify
# ---------------------------------------------------------------------------

def certify(
    system: Path | None = SYSTEM_ARG,
    outputs: list[str] | None = OUTPUTS_OPT,
    params: str | None = typer.Option(None, "--params", help="Comma-separated sensor.param to vary (a slice; others at 0). Default: all."),
    scale: float = typer.Option(1.0, "--scale", min=0.0, help="Scale of the error box about θ = 0."),
    margin: float = MARGIN_OPT,
    max_cells: int = typer.Option(2000, "--max-cells", min=1, help="Budget of cells per output."),
    cells: bool = typer.Option(False, "--cells", help="Include every cell in the JSON."),
    json_out: bool = JSON_OPT,
    out_file: Path | None = JSON_FILE_OPT,
    plot: Path | None = typer.Option(None, "--plot", help="Margin map with the zero contour and the cells shaded (needs exactly two --params)."),
) -> None:
    """Prove λ_min(sym M) ≥ margin over whole cells (Taylor models and affine arithmetic over the CasADi graph); a point-contact force sensor is proven semidefinite (eq. 27) whatever the margin; sampled verdicts stay 'sampled'."""
    from toolkit.present.robust_reports import certify_report

    sysobj = load_system(system)
    check_output_path(out_file, sysobj.output_names)
    check_output_path(plot)
    keys = split_list(params) if params else None
    if plot is not None and sysobj.has_25d:
        raise InputError("certify --plot: a system with 2.5-D cameras has no certified map (docs/robustness.md)")
    if plot is not None and (not keys or len(keys) != 2):
        raise InputError("certify --plot needs exactly two --params (e.g. --params left.handeye_roll_deg,left.handeye_yaw_deg)")
    rep, certs = certify_report(sysobj, outputs, params=keys, scale=scale, margin=margin, max_cells=max_cells, cells=cells)
    if plot is not None:
        from toolkit.present.robust_plots import margin_map

        c = certs[0]
        margin_map(sysobj, c.output, list(c.keys), c.lo, c.hi, plot, fixed=c.fixed, cells=c.cells,
                   title=f"{c.output}: certified {c.fractions['certified']:.1%} (green), refuted {c.fractions['refuted']:.1%} (red)")
    if not emit_json(rep, json_out, out_file):
        _print_certify(sysobj, rep, scale, margin)
        _print_certify_verdict(rep, sliced=keys is not None)
    if not rep["verdict"]["holds"]:
        raise typer.Exit(1)


def _print_certify_verdict(rep: dict, sliced: bool = False) -> None:
    """One line per output that is not proven, then PROVEN / NOT PROVEN (exit 0 / 1)."""
    con = console()
    res = {r["output"]: r for r in rep["results"]}
    for o, st in rep["verdict"]["status"].items():
        f = res[o]["fractions"]
        if res[o].get("method") == "directional":
            w = res[o]["worst"]
            con.print(escape(f"FAIL  {o}: " + (f"refuted (2.5-D: directional worst case μ = {w['margin']:.4g})"
                                               if st == "refuted" else
                                               f"not proven (2.5-D: no proof; worst μ = {w['margin']:.4g} found)")),
                      soft_wrap=True)
        elif st == "refuted":
            semi = " (required semidefinite, eq. 27)" if res[o].get("expected") == "semidefinite" else ""
            con.print(escape(f"FAIL  {o}: refuted: a re-verified counterexample in {f['refuted']:.1%} of the "
                             f"box{semi}"), soft_wrap=True)
        elif st == "undecided" and res[o].get("method") == "composition":
            open_ = [m for m in res[o]["members"] if not m["complete"]]
            why = ", ".join(f"{m['output']} ≥ {m['margin']:.3g} "
                            + (f"refuted in {m['fractions']['refuted']:.1%}" if m["fractions"]["refuted"] > 0 else
                               f"{m['fractions']['undecided']:.1%} undecided")
                            + f" after {m['n_cells']} cells" for m in open_)
            con.print(escape(f"FAIL  {o}: not proven by composition: {why} (raise --max-cells, or narrow --params / "
                             f"--scale)"), soft_wrap=True)
        elif st == "undecided":
            con.print(escape(f"FAIL  {o}: not proven: {f['undecided']:.1%} of the box undecided after "
                             f"{res[o]['n_cells']} cells (raise --max-cells, or narrow --params / --scale)"),
                      soft_wrap=True)
    v = rep["verdict"]
    where = "on the slice of the given --params (the others at 0)" if sliced else "on the whole box"
    con.print(escape(f"PROVEN  every output certified {where} (× {rep['scale']:g})" if v["holds"] else
                     f"NOT PROVEN  {', '.join(v['failed'])}"), soft_wrap=True)


def _print_certify(sysobj, rep: dict, scale: float, margin: float) -> None:
    test = "λ_min(sym M); 2.5-D: directional μ" if sysobj.has_25d else "λ_min(sym M)"
    semi = "; point contacts: semidefinite" if any(r.get("expected") == "semidefinite" for r in rep["results"]) else ""
    t, shown = _robust_table(f"Certified cells — {sysobj.name} (box × {scale:g}, {test} ≥ {margin:g}{semi})",
                             [("output", False)]
                             + [(c, True) for c in ("parameters", "certified", "refuted", "undecided", "cells")]
                             + [(escape("time\n[s]"), True)])
    for r in rep["results"]:
        f = r["fractions"]
        t.add_row(r["output"], str(len(r["keys"])), f"{f['certified']:.1%}", f"{f['refuted']:.1%}",
                  f"{f['undecided']:.1%}", str(r["n_cells"]), f"{r['time_s']:.2f}")
    con = console()
    con.print(shown)
    for r in rep["results"]:     # a slice's parameters by name (the table has their number)
        if 0 < len(r["keys"]) <= 2:
            con.print(f"{r['output']} varies {', '.join(r['keys'])}", markup=False)
    for r in rep["results"]:
        if r.get("complete") and "lower_bound" in r and r.get("expected") == "semidefinite":
            con.print(f"{r['output']}: certified semidefinite, λ_min(sym M) ≥ {r['lower_bound']:.2g} over the whole "
                      f"region (rank-1 point contact, eq. 27: required ≥ {r['margin']:.2g})")
        elif r.get("complete") and "lower_bound" in r:
            con.print(f"{r['output']}: certified λ_min(sym M) ≥ {r['lower_bound']:.4g} over the whole region")
        if r.get("method") == "composition" and r.get("complete"):
            w = sysobj.combinations[r["output"]]
            parts = " + ".join(f"{w[m['output']]:g} × {m['output']} ≥ {m['lower_bound']:.3g} ("
                               + ("at its fixed errors" if m.get("method") == "point" else
                                  f"{m['n_cells']} cell{'s' * (m['n_cells'] != 1)}") + ")" for m in r["members"])
            con.print(f"{r['output']}: by composition, λ_min(Σ κ_i M_i) ≥ Σ κ_i λ_min(M_i): {parts}")
    con.print(_CERTIFY_NOTE)


# ---------------------------------------------------------------------------
# domain
# ---------------------------------------------------------------------------

def domain(
    system: Path | None = SYSTEM_ARG,
    outputs: list[str] | None = typer.Option(None, "--of", help="Camera or camera combination (repeatable; default: all)."),
    with_errors: bool = typer.Option(True, "--with-errors/--nominal-only", help="Also at the worst calibration error of the box."),
    t_range: float = typer.Option(250.0, "--t-range", min=1e-6, help="Translation half-range [mm]."),
    r_range: float = typer.Option(60.0, "--r-range", min=1e-6, help="Rotation half-range [deg]."),
    grid: int = typer.Option(61, "--grid", min=5, help="Points per axis of each slice."),
    condition: str = typer.Option("sym", "--condition", help="The region's test: sym (λ_min(sym M) ≥ margin, whatever ê) or decrease (êᵀMê ≥ margin·‖ê‖², V decreasing at the pose)."),
    margin: float = MARGIN_OPT,
    json_out: bool = JSON_OPT,
    out_file: Path | None = JSON_FILE_OPT,
    plot: Path | None = typer.Option(None, "--plot", help="Slices of the first domain (PNG/SVG); one file per result with a suffix -<n>."),
) -> None:
    """Visual-servoing convergence domain (§4.1.1; 2-D points and 2.5-D features) in mm and degrees, with and without calibration errors."""
    from toolkit.analysis.robust.domain import CONDITIONS
    from toolkit.present.robust_reports import domain_report

    if condition not in CONDITIONS:
        raise InputError(f"--condition: expected one of {', '.join(CONDITIONS)}, got {condition!r}")
    sysobj = load_system(system)
    check_output_path(out_file, sysobj.output_names)
    check_output_path(plot)
    rep, doms = domain_report(sysobj, outputs, with_errors=with_errors, t_range_mm=t_range, r_range_deg=r_range,
                              n_grid=grid, margin=margin, condition=condition)
    if plot is not None:
        from toolkit.present.robust_plots import plot_domain

        for i, (d, r) in enumerate(zip(doms, rep["results"])):
            p = plot if i == 0 else plot.with_name(f"{plot.stem}-{i}{plot.suffix}")
            plot_domain(d, p, title=f"{d.output} ({r['calibration']}): ‖ê‖ < c* = {d.c_star:.3g} (green), λ_min(sym M) = 0 (black)")
    if not emit_json(rep, json_out, out_file):
        _print_domain(sysobj, rep, grid)


def _axis_extent(r: dict, a: str) -> str:
    """``±x`` when the extents along ``-a`` and ``+a`` agree within 2 %, else ``-lo/+hi``."""
    lo, hi = r["axis_extent"][a]["-"], r["axis_extent"][a]["+"]
    return f"±{min(lo, hi):.3g}" if abs(lo - hi) <= 0.02 * max(lo, hi, 1e-12) else f"-{lo:.3g}/+{hi:.3g}"


def _domain_rows() -> list[tuple[str, object]]:
    """(row label, cell of a result) of the domain table."""
    rows = [("c* (‖ê‖)", lambda r: f"{r['c_star']:.3g}"), ("limited by", lambda r: r["c_star_source"].replace("_", " "))]
    rows += [(f"{a} [{'mm' if a.startswith('t') else 'deg'}]", lambda r, a=a: _axis_extent(r, a))
             for a in ("tx", "ty", "tz", "rx", "ry", "rz")]
    rows += [("‖t‖ [mm]", lambda r: f"{r['translation_radius_mm']:.3g}"),
             ("‖θu‖ [deg]", lambda r: f"{r['rotation_radius_deg']:.3g}"),
             ("combined α", lambda r: f"{r['combined_factor']:.2f}"),
             ("local minima", lambda r: f"{len(r['local_minima'])} ({sum(1 for m in r['local_minima'] if m['in_region'])} in region)")]
    return rows


def _domain_table(results: list[dict]):
    """The domain table of ``results`` (one column each, never wrapped: cut to '…' if too narrow, which
    :func:`_print_domain` avoids)."""
    from rich import box
    from rich.table import Table

    t = Table(box=box.SIMPLE_HEAD, pad_edge=False)
    t.add_column("", no_wrap=True)
    for r in results:
        t.add_column(f"{r['output']}\n{'nominal' if r['calibration'] == 'nominal' else 'worst θ'}", justify="right",
                     no_wrap=True)
    for name, cell in _domain_rows():
        t.add_row(escape(name), *[cell(r) for r in results])
    return t


def _print_domain(sysobj, rep: dict, grid: int | None = None) -> None:
    """The domain table, split into as many tables side by side as the console's width needs; ``grid``: the
    points per axis of each slice (said, since a coarser grid sees fewer failing poses)."""
    conds = sorted({r.get("condition", "sym") for r in rep["results"]})
    test = {"sym": "λ_min(sym M) ≥ margin", "decrease": "êᵀMê ≥ margin·‖ê‖²"}
    con = console()
    con.print(f"Convergence domain — {sysobj.name} (estimated, not proven; region: "
              f"{', '.join(test.get(c, c) for c in conds)})")
    res = rep["results"]
    k = len(res)
    while k > 1 and not fits(_domain_table(res[:k]), con.width):
        k -= 1
    if 1 < k < len(res) and res[0]["output"] == res[1]["output"]:
        k -= k % 2          # an output's nominal and worst-θ columns stay side by side
    for i in range(0, len(res), max(k, 1)):
        con.print(_domain_table(res[i:i + k]))
    con.print(_DOMAIN_NOTE)
    if grid is not None:
        con.print(f"grids of {grid} × {grid} per slice (--grid): a coarser grid sees fewer of the poses where the "
                  "condition fails, so it can report a larger domain")


def register(app: typer.Typer) -> None:
    """Add ``worst-case``, ``radius``, ``certify`` and ``domain`` to ``app`` (in this order)."""
    app.command("worst-case")(worst_case)
    app.command("radius")(radius)
    app.command("certify")(certify)
    app.command("domain")(domain)
