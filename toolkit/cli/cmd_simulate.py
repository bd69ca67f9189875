"""``taskfn simulate``: run a DART PA-10 scenario with a design.

Thin: parse, call :mod:`sims`, print. Metrics, traces and figures go to
``OUTDIR`` (atomic writes). :func:`simulate` is importable; :func:`register`
adds it to the ``taskfn`` application.
"""

from __future__ import annotations

from pathlib import Path

import typer


def simulate(
    design: Path | None = typer.Argument(None, help="Design or system TOML (default: the shipped paper set-up)."),
    scenario: str = typer.Option(..., "--scenario", "-s", help="cover | insertion | large-error | refute"),
    seeds: int = typer.Option(3, "--seeds", help="Noise/calibration seeds per variant."),
    workers: int = typer.Option(1, "--workers", help="Parallel processes."),
    outdir: Path = typer.Option(Path("sim-out"), "-o", "--outdir", help="Output directory."),
    short: bool = typer.Option(False, "--short", help="CI-sized version of the scenario."),
    calib_scale: float = typer.Option(1.0, "--calib-scale", help="Scale of the sampled calibration errors (0: perfect)."),
) -> None:
    """Run a simulation scenario and report whether it confirms the design."""
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    import sims

    if design is not None and not design.exists():
        raise FileNotFoundError(2, "No such file", str(design))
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
                                outdir=outdir, progress=advance)
    finally:
        prog.stop()
    files = summary["files"]
    out = Console()
    for label, v in summary["variants"].items():
        tr, rot = v["final_translation_mm"], v["final_rotation_deg"]
        fr = v["peak_force_10ms_N"]
        out.print(f"{label:28s} success {v['success_rate'] * 100:5.1f}%  "
                  f"final {tr['mean'] if tr['mean'] is not None else float('nan'):7.3f} mm "
                  f"{rot['mean'] if rot['mean'] is not None else float('nan'):6.3f}°  "
                  f"peak F(10 ms) {fr['mean'] if fr['mean'] is not None else float('nan'):8.2f} N  "
                  f"RT×{v['realtime_factor']['mean'] or float('nan'):5.1f}")
    if "force_ratio_vision_over_combined" in summary:
        r = summary["force_ratio_vision_over_combined"]
        out.print(f"force ratio vision/combined (10 ms peaks): {r['peak_force_10ms_N']:.1f} (paper ≈ 9)")
    if "agreement_rate_eig" in summary:
        out.print(f"analysis/simulation agreement: {summary['agreement_rate_eig'] * 100:.0f}% (eig test), "
                  f"{summary['agreement_rate_sufficient'] * 100:.0f}% (λmin sym test)")
    out.print(f"wrote {len(files)} files to {outdir}")


def register(app: typer.Typer) -> None:
    """Add ``simulate`` to ``app``."""
    app.command("simulate")(simulate)
