"""`taskfn tune` (derive and write a design) and `taskfn check` (re-verify one)."""

from __future__ import annotations

import json
import time
from pathlib import Path

import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from toolkit.cli._common import check_output_path, parse_envelope
from toolkit.cli._common import console as _console
from toolkit.io import check_output_dir, write_text_atomic
from toolkit.present.verdicts import bound_text, not_certified, summary_line, value_text
from toolkit.spec.design_file import load_design, save_design
from toolkit.spec.system_file import load_system

# as every command's console: the terminal's width or COLUMNS, else 80
console = _console()
console_stderr = _console(stderr=True)


def _progress(con: Console | None = None):
    """Progress lines on stderr (stdout carries the tables and the verdict), one line each."""
    t0 = time.time()
    con = con or console_stderr

    def cb(msg: str) -> None:
        con.print(f"[dim][{time.time() - t0:6.1f} s][/dim] {msg}", soft_wrap=True)

    return cb


_fmt = value_text


#: short unit labels for the 80-column verdict table (T_v: the vision period; the design file keeps the full text)
_SHORT_UNITS = {"per vision period": "/T_v", "contraction of √V per period": "√V/T_v"}


def verdict_table(verdicts: dict, title: str) -> Table:
    """One row per verdict; fits 80 columns (numbers never cut, the kind abbreviated: req/info/claim/cert)."""
    from rich import box

    t = Table(title=title, box=box.SIMPLE_HEAD, pad_edge=False, title_justify="left", collapse_padding=True)
    for col, num in (("verdict", False), ("holds", False), ("value", True), ("bound", True), ("margin", True),
                     ("unit", False), ("kind", False)):
        t.add_column(col, justify="right" if num else "left", no_wrap=num or col in ("verdict", "holds", "kind"),
                     overflow="fold")
    kinds = {"required": "req", "information": "info", "certificate": "cert", "claim": "claim"}
    for name, v in verdicts.items():
        style = None if v["holds"] or v.get("kind") != "required" else "bold red"
        unit = v.get("unit", "")
        t.add_row(name, _fmt(v["holds"]), _fmt(v.get("value")), bound_text(v),
                  _fmt(v.get("margin")), _SHORT_UNITS.get(unit, unit), kinds.get(v.get("kind", ""), v.get("kind", "")),
                  style=style)
    return t


def verdict_lines(verdicts: dict, failed: list[str]) -> list[str]:
    """The verdict lines of ``check`` and ``tune``: one ``FAIL`` line per failing required condition, then one
    ``PASS``/``FAIL`` summary that also names the claims not certified (reported, never failing)."""
    req = [k for k, v in verdicts.items() if v.get("kind") == "required"]
    out = [f"FAIL  {k}: {verdicts[k]['condition']}: value {_fmt(verdicts[k].get('value'))}, needs "
           f"{bound_text(verdicts[k]) or 'to hold'} {verdicts[k].get('unit', '')}".rstrip() for k in failed]
    return [*out, summary_line("the design", failed, len(req), not_certified(verdicts))]


def _json_default(o):
    import numpy as np

    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    return str(o)


def _options(samples: int, seed: int, worst: int, kappa_min: float, gain_margin: float, damping_margin: float,
             envelope: str, delay: int, f_max: float, mismatch: float, approach: float | None, force_margin: float,
             lyapunov: int):
    """The study's options from the flags (validated by :class:`toolkit.study.options.TuneOptions`)."""
    from toolkit.study.options import TuneOptions

    env = parse_envelope(envelope)
    return TuneOptions(samples=samples, seed=seed, worst_cases=worst, kappa_min=kappa_min, gain_margin=gain_margin,
                       damping_margin=damping_margin, envelope_lateral_mm=env["lateral_mm"],
                       envelope_height_mm=env["height_mm"], envelope_tilt_deg=env["tilt_deg"], lyapunov_samples=lyapunov,
                       compute_delay_steps=delay, max_contact_force_N=f_max, position_mismatch_mm=mismatch,
                       approach_error_mm=approach, force_margin=force_margin)


def design_table(d) -> Table:
    """λ, the adaptive law, κ, B, dead-zones and contact forces of a design, each with its bound and margin.

    Fits 80 columns: long cells are broken into lines where they read well (one κ per line, the unit of a
    quantity under its name), numbers are never cut (a longer sensor name folds instead).
    """
    from rich import box

    t = Table(title="Design", box=box.SIMPLE_HEAD, pad_edge=False, title_justify="left", collapse_padding=True)
    for col in ("quantity", "value", "bound", "margin"):
        t.add_column(col, no_wrap=col == "margin", overflow="fold")
    v = d.verdicts
    t.add_row("λ [1/s]", _fmt(d.gain), f"λ_max = {_fmt(v['gain']['bound'])}", _fmt(v["gain"]["margin"]))
    if d.adaptive:
        t.add_row("adaptive\nλ₀ / λ∞ / λ′₀", f"{d.adaptive['lambda_0']:.4g} /\n{d.adaptive['lambda_inf']:.4g} /\n"
                  f"{d.adaptive['slope_0']:.4g}", f"λ_max = {_fmt(v['gain_adaptive']['bound'])}",
                  _fmt(v["gain_adaptive"]["margin"]))
    for c, w in d.weights.items():
        t.add_row(f"κ {c}", "\n".join(f"{s}={k:.4g}" for s, k in w.items()),
                  ("min ξᵀΣκJξ" if "directional" in v[f"positivity_{c}"]["condition"] else "λ_min(sym ΣκM)")
                  + f"\n= {_fmt(v[f'positivity_{c}']['value'])} ≥ 0",
                  _fmt(v[f"positivity_{c}"]["margin"]))
    for n in d.damping:
        if f"damping_{n}" in v:
            t.add_row(f"B {n} [N·s/m]", _fmt(v[f"damping_{n}"]["value"]), f"b_safe = {_fmt(v[f'damping_{n}']['bound'])}",
                      _fmt(v[f"damping_{n}"]["margin"]))
            t.add_row(f"B {n} torque\n[N·m·s/rad]", _fmt(float(min(d.damping[n][3:]))),
                      "tilt at δ_r ≤\nchamfer limit / 2", "")
            vz = v[f"dead_zone_{n}"]
            dz = (f"{_fmt(float(min(d.dead_zone[n][:2])))} N lateral\n{_fmt(float(d.dead_zone[n][2]))} N axial\n"
                  f"{_fmt(float(min(d.dead_zone[n][3:5])))} N·m")
            label = f"dead-zone {n}"
            if vz.get("kind") == "claim":
                t.add_row(label, dz, f"μ_limit = {_fmt(vz['value'])}\n"
                          f"{'≥' if vz['holds'] else '<'} μ = {_fmt(vz['bound'])}", f"Δμ = {_fmt(vz['margin'])}")
            else:
                t.add_row(label, dz, "not checked (no\ncamera with it)", "")
    for c in d.weights:
        for kind, label in (("static", "quasi-static force"), ("impact", "impact force")):
            vv = v.get(f"contact_{kind}_{c}")
            if vv:
                t.add_row(f"{label}\n{c} [N]", _fmt(vv["value"]), f"F_max = {_fmt(vv['bound'])}", _fmt(vv["margin"]))
    return t


def _design_path(output: str, plots: Path | None) -> tuple[Path, Path | None]:
    """The design file and the plot directory: ``-o DIR/`` (or a name without ``.toml``) puts both in DIR."""
    out = Path(output)
    if out.is_dir() or output.endswith(("/", "\\")) or out.suffix.lower() != ".toml":
        plots = plots or out
        out = out / "design.toml"
    return out, plots


def tune_command(
    system: Path | None = typer.Argument(None, help="System TOML file (default: the shipped paper set-up)."),
    output: str = typer.Option("design.toml", "-o", "--output",
                               help="Design file to write; if a directory, design.toml and the plots go into it."),
    plots: Path | None = typer.Option(None, "--plots", help="Directory for the PNG figures."),
    json_out: bool = typer.Option(False, "--json", help="Print all tables as JSON on stdout (progress on stderr)."),
    json_file: Path | None = typer.Option(None, "--json-file", help="Also write all tables as JSON to this file."),
    samples: int = typer.Option(256, "--samples", min=1, help="Calibration-error samples (design set)."),
    seed: int = typer.Option(0, "--seed", min=0, help="Sampling seed (validation uses seed + 1)."),
    worst: int = typer.Option(8, "--worst-cases", help="Local worst-case searches per combination."),
    kappa_min: float = typer.Option(0.05, "--kappa-min", help="Lower bound of every κ_i."),
    gain_margin: float = typer.Option(2.0, "--gain-margin", help="λ ≤ λ_max / gain_margin."),
    damping_margin: float = typer.Option(2.0, "--damping-margin", help="b = damping_margin · b_safe."),
    envelope: str = typer.Option("40,85,6", "--envelope",
                                 help="Approach envelope LATERAL,HEIGHT,TILT the design must insert from (mm, mm, deg)."),
    delay: int = typer.Option(0, "--compute-delay", help="Computation delay between a sample and its use [force ticks]."),
    f_max: float = typer.Option(20.0, "--max-contact-force",
                                help="Largest contact force allowed F_max [N] (quasi-static and impact)."),
    mismatch: float = typer.Option(5.0, "--position-mismatch",
                                   help="Vision goal beyond the true contact δ (calibration positioning error) [mm]."),
    approach: float | None = typer.Option(None, "--approach-error",
                                          help="Vision residual along the contact normal at first contact [mm] "
                                               "(default: the work piece's insertion depth)."),
    force_margin: float = typer.Option(1.25, "--force-margin", help="Impact force ≤ F_max / force_margin."),
    lyapunov: int = typer.Option(8, "--lyapunov-samples",
                                 help="Worst samples seeding the discrete Lyapunov SDP (0: skip; slow)."),
) -> None:
    """Gain-tuning study: λ, κ_i, damping B, dead-zones; writes a verified design file.

    Ends with the design's verdict, the one ``taskfn check`` gives the file: exit 0 when every required condition
    holds on the design's sample set (PASS), 1 when one fails (FAIL, named; the design is written in both cases).
    """
    from toolkit.present.tuning_plots import all_plots
    from toolkit.study.tune import tune

    opts = _options(samples, seed, worst, kappa_min, gain_margin, damping_margin, envelope, delay, f_max,
                    mismatch, approach, force_margin, lyapunov)
    sysobj = load_system(system)
    out, plots = _design_path(output, plots)
    check_output_path(out)          # before the study runs (minutes)
    check_output_path(json_file)
    if plots is not None:
        check_output_dir(plots)
    con = console_stderr if json_out else console   # with --json, stdout carries the JSON only
    res = tune(sysobj, opts, progress=_progress())      # progress on stderr, as check's
    d = res.design
    save_design(d, out)
    tb = res.tables
    con.print(design_table(d))
    con.print(verdict_table(d.verdicts, "Verdicts (design sample set; conditions in the design file)"))
    for n, f in tb.get("friction", {}).items():
        con.print(f"friction '{n}': static error without dead-zone {f['static_error_without_dead_zone_mm']:.3g} mm "
                      f"({f['static_error_without_dead_zone_px']:.3g} px); residual force allowed {f['residual_force_N']:.3g} N")
    bad_val = [k for k, x in tb["validation"].items() if not x["holds"] and d.verdicts.get(k, {}).get("kind") == "required"]
    con.print(f"independent validation sample (seed + 1; evidence, not the verdict: `taskfn check` judges the "
              f"design's own set): {'every required condition holds' if not bad_val else 'FAILS: ' + ', '.join(bad_val)}")
    claims = [k for k, v in d.verdicts.items() if v.get("kind") == "claim"]
    for k in claims:
        v = d.verdicts[k]
        con.print(escape(f"claim {k}: {'holds' if v['holds'] else 'NOT CERTIFIED'} — {v.get('note', '')}"))
    if plots is not None:
        paths = all_plots(res.curves, plots, d.gain, d.assumptions.get("convergence_px", 1.0))
        con.print("plots: " + ", ".join(str(p) for p in paths))
    text = json.dumps(tb, indent=2, default=_json_default) + "\n"
    if json_file is not None:
        write_text_atomic(json_file, text)
    con.print(f"design written to {out}")
    # the verdict the file records and `taskfn check` recomputes (the validation sample above is evidence only)
    failed = [k for k, v in d.verdicts.items() if v.get("kind") == "required" and not v["holds"]]
    for line in verdict_lines(d.verdicts, failed):
        con.print(escape(line), soft_wrap=True)
    if json_out:
        print(text, end="")
    if failed:
        raise typer.Exit(1)


def check_command(
    design: Path | None = typer.Argument(None, help="Design TOML (or a system TOML: its own values are checked; "
                                                    "default: the shipped system file)."),
    json_out: bool = typer.Option(False, "--json", help="Print the result as JSON."),
) -> None:
    """Re-verify a design (also a hand-edited one); exit 1 naming the failing conditions."""
    from toolkit.spec.system_file import default_system_path
    from toolkit.study.check import check

    design = design if design is not None else default_system_path()
    d = load_design(design)
    rep = check(d, progress=(lambda m: None) if json_out else _progress())
    if json_out:
        print(json.dumps({k: v for k, v in rep.items()}, indent=2, default=_json_default))
    else:
        console.print(verdict_table(rep["verdicts"], f"check {design}: {rep.get('set') or str(rep['samples']) + ' calibration errors'}"))
    con = console_stderr if json_out else console   # with --json, stdout carries the JSON only
    for line in verdict_lines(rep["verdicts"], rep["failed"]):
        con.print(escape(line), soft_wrap=True)
    if rep["failed"]:
        raise typer.Exit(1)


def register(app: typer.Typer) -> None:
    """Add ``taskfn tune`` and ``taskfn check`` to the app."""
    app.command("tune")(tune_command)
    app.command("check")(check_command)
