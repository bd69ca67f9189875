"""``taskfn simulate``: run a DART PA-10 scenario with a design.

Thin: parse, call :mod:`sims`, print: a table per variant (episodes,
successes, failure reasons counted, final error of the successes, peak
10 ms force), one verdict line per claim (:mod:`sims.claims`) and the
overall verdict. Exit code 0 when every claim is CONFIRMED, 1 when one is
REFUTED or UNDECIDED, 2 on bad input. Metrics, traces and figures go to
``OUTDIR`` (atomic writes). :func:`simulate` is importable; :func:`register`
adds it to the ``taskfn`` application.
"""

from __future__ import annotations

from pathlib import Path

import typer

from toolkit.cli._common import finite


def simulate(
    design: Path | None = typer.Argument(None, help="Design or system TOML (default: the shipped paper set-up)."),
    scenario: str = typer.Option(..., "--scenario", "-s", help="cover | insertion | large-error | refute"),
    seeds: int = typer.Option(3, "--seeds", min=1, help="Noise/calibration seeds per variant."),
    workers: int = typer.Option(1, "--workers", min=1, help="Parallel processes."),
    outdir: Path = typer.Option(Path("sim-out"), "-o", "--output", "--outdir",
                                 help="Output directory (--outdir: the former spelling)."),
    short: bool = typer.Option(False, "--short", help="CI-sized version of the scenario."),
    calib_scale: float = typer.Option(1.0, "--calib-scale", min=0.0, callback=finite,
                                      help="Scale of the sampled calibration errors (0: perfect)."),
    elastic_arm: bool = typer.Option(False, "--elastic-arm",
                                     help="Joint elasticity of the arm (harmonic drives, estimate) in series with the mount."),
    time_constants: float | None = typer.Option(None, "--time-constants",
                                                help="Horizon of insertion / large-error episodes in time "
                                                     "constants 1/(λκ_c) of the design (default 8 / 15; at least "
                                                     "90 s / 300 s): run longer to decide the episodes still "
                                                     "going in. Not with --short."),
    envelope: str | None = typer.Option(None, "--envelope",
                                        help="large-error: draw the starts from the envelope LATERAL,HEIGHT,TILT "
                                             "(mm, mm, deg: lateral 0–L, height H/2–H above the goal, tilt 0–T) "
                                             "instead of Fig. 9's, or 'design': the one the design says it "
                                             "inserts from. Without it, a design whose insertion_<c> verdict "
                                             "says fewer than 80 % of Fig. 9's starts insert claims it does "
                                             "not insert from them."),
) -> None:
    """Run a simulation scenario and report whether it confirms the design."""
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    import sims
    from toolkit.io import check_file_input, check_output_dir

    if design is not None and not check_file_input(design).exists():
        raise FileNotFoundError(2, "No such file", str(design))
    check_output_dir(outdir)
    env = _envelope_arg(envelope)
    prog = Progress(TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
                    TimeElapsedColumn(), console=Console(stderr=True))
    task = None

    def advance(done: int, total: int) -> None:  # the bar starts once the design and the jobs are valid
        nonlocal task
        if task is None:
            prog.start()
            task = prog.add_task(scenario, total=total)
        prog.update(task, completed=done)

    try:
        summary = sims.simulate(design, scenario, seeds=seeds, short=short, calib_scale=calib_scale, workers=workers,
                                elastic_arm=elastic_arm, time_constants=time_constants, envelope=env,
                                outdir=outdir, progress=advance)
    finally:
        prog.stop()
    out = Console()
    out.print(variant_table(summary))
    if "force_ratio_vision_over_combined" in summary:
        r = summary["force_ratio_vision_over_combined"]["peak_force_10ms_N"]
        out.print(f"force ratio vision/combined (10 ms peaks): {_num(r, '.1f')} (paper ≈ 9)")
    if summary.get("agreement_rate_eig") is not None:
        out.print(f"analysis/simulation agreement: {summary['agreement_rate_eig'] * 100:.0f}% eig test, "
                  f"{summary['agreement_rate_sufficient'] * 100:.0f}% λmin sym test "
                  f"({summary['decided']} decided, {summary['undecided']} undecided)")
    out.print(f"wrote {len(summary['files'])} files to {outdir}", markup=False)
    for c in summary["claims"]:
        out.print(f"{c['verdict']:10s} {c['claim']}: {c['detail']}", markup=False, highlight=False)
    from sims.scenarios import HORIZON_TIME_CONSTANTS

    if scenario in HORIZON_TIME_CONSTANTS and not short and any(
            c["verdict"] == "UNDECIDED" and ("timeout, progressing" in c["detail"] or "timeout, too short" in c["detail"])
            for c in summary["claims"]):
        n = time_constants or HORIZON_TIME_CONSTANTS[scenario]
        out.print(f"still going in at the horizon: try a longer --time-constants (now {n:g})", markup=False,
                  highlight=False)
    verdict = summary["verdict"]
    counts = [c["verdict"] for c in summary["claims"]]
    out.print(f"verdict: {verdict} (claims: {counts.count('CONFIRMED')} confirmed, "
              f"{counts.count('REFUTED')} refuted, {counts.count('UNDECIDED')} undecided)", highlight=False)
    raise typer.Exit(0 if verdict == "CONFIRMED" else 1)


def _envelope_arg(text: str | None) -> dict | str | None:
    """``--envelope``: None, ``"design"`` (any case) or ``LATERAL,HEIGHT,TILT`` → the envelope dict."""
    from toolkit.cli._common import parse_envelope
    from toolkit.errors import InputError

    if text is None:
        return None
    if text.strip().lower() == "design":
        return "design"
    try:
        return parse_envelope(text)
    except InputError as exc:
        raise InputError(f"{exc} (or 'design': the envelope the design inserts from)") from None


def _num(x, spec: str) -> str:
    """``x`` formatted, ``—`` for None / NaN."""
    return "—" if x is None or x != x else format(x, spec)


def _failures(v: dict, sep: str = ", ") -> str:
    """The failure reasons of a variant counted: ``"2 jam, 1 timeout"`` (``—`` for none)."""
    reasons = [f["reason"] for f in v["failures"]]
    names = sorted(set(reasons), key=lambda x: (-reasons.count(x), x))
    return sep.join(f"{reasons.count(x)} {x}" for x in names) or "—"


def variant_table(summary: dict):
    """Per variant: episodes, successes, failure reasons counted (one a line), mean final error of
    the successes [mm, °], largest 10 ms-averaged force [N] (a :class:`rich.table.Table`)."""
    from rich import box
    from rich.table import Table

    t = Table(box=box.SIMPLE_HEAD, pad_edge=False, title=f"{summary['scenario']}: {summary['design']}",
              title_justify="left", caption="err: mean of successes; F10ms: max 10 ms-mean force",
              caption_justify="left")
    t.add_column("variant", no_wrap=True)
    t.add_column("n", justify="right")
    t.add_column("ok", justify="right")
    t.add_column("failures", no_wrap=True)  # one reason a line: "2 jam" never splits
    for head in ("err mm", "err °", "F10ms N"):
        t.add_column(head, justify="right", no_wrap=True)
    for label, v in summary["variants"].items():
        t.add_row(label, str(v["episodes"]), str(round(v["success_rate"] * v["episodes"])), _failures(v, "\n"),
                  _num(v["final_translation_mm"]["mean"], ".3f"), _num(v["final_rotation_deg"]["mean"], ".3f"),
                  _num(v["peak_force_10ms_N"].get("max"), ".2f"))
    return t


def register(app: typer.Typer) -> None:
    """Add ``simulate`` to ``app``."""
    app.command("simulate")(simulate)
