"""``taskfn simulate``: run a DART PA-10 scenario with a design.

Thin: parse, call :mod:`sims`, print. Metrics, traces and figures go to
``OUTDIR`` (atomic writes). :func:`simulate` is importable; :func:`register`
adds it to the ``taskfn`` application.
"""

from __future__ import annotations

from pathlib import Path

import typer

from toolkit.errors import TaskfnError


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

    from sims.campaign import run_campaign
    from sims.design import load_sim_design
    from sims.outputs import write_scenario
    from sims.scenarios import SCENARIOS, build_jobs, summarize

    if scenario not in SCENARIOS:
        raise TaskfnError(f"--scenario: unknown scenario {scenario!r} (expected one of: {', '.join(SCENARIOS)})")
    if workers < 1:
        raise TaskfnError(f"--workers must be ≥ 1, got {workers}")
    if calib_scale < 0:
        raise TaskfnError(f"--calib-scale must be ≥ 0, got {calib_scale}")
    if design is not None and not design.exists():
        raise FileNotFoundError(2, "No such file", str(design))
    d = load_sim_design(design)
    jobs = build_jobs(scenario, d, seeds, short=short, calib_scale=calib_scale)
    console = Console(stderr=True)
    with Progress(TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
                  TimeElapsedColumn(), console=console) as prog:
        task = prog.add_task(f"{scenario}", total=len(jobs))
        results = run_campaign(str(design) if design else None, jobs, workers,
                               progress=lambda i, r: prog.advance(task), design=d if workers <= 1 else None)
    summary = summarize(scenario, d, jobs, results)
    files = write_scenario(outdir, scenario, summary, jobs, results)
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
