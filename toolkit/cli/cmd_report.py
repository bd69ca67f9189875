"""`taskfn report`: the stability report of a system (default: the paper's set-up)."""

from __future__ import annotations

from pathlib import Path

import typer

from toolkit.present.report import build_report, render_report, render_verdict
from toolkit.present.report25d import render_report_25d
from toolkit.spec.system_file import load_system

from ._common import SYSTEM_ARG, check_output_path, emit_json


def report(
    system: Path | None = SYSTEM_ARG,
    json_out: bool = typer.Option(False, "--json", help="Print the report as JSON (documented in docs/report.md)."),
    samples: int = typer.Option(None, "--samples", min=1, help="Calibration-error samples (scrambled Sobol; default 4096, 64 for a system with 2.5-D cameras)."),
    seed: int = typer.Option(0, "--seed", min=0, help="Sampling seed."),
    output: Path | None = typer.Option(None, "-o", "--output", help="Also write the JSON report to this file."),
    robust: bool = typer.Option(True, "--robust/--no-robust", help="Include the worst case and the robustness radius (docs/robustness.md)."),
    recompute: bool = typer.Option(False, "--recompute", help="Compute the robustness section again (and store it) instead of reusing the one cached for the same inputs."),
) -> None:
    """Stability report: nominal conditions (eq. 9, 14-17, 26) and a sampled look at the error box.

    Exit 0: every stability condition holds (PASS); 1: one fails (FAIL, named); 2: bad input. The design
    in the file (gain, damping, contact forces, insertion) is checked by `taskfn check`.
    """
    sysobj = load_system(system)
    check_output_path(output)   # before the report is computed and printed
    rep = build_report(sysobj, n_samples=samples, seed=seed, robust=robust, cache="refresh" if recompute else True)
    if emit_json(rep, json_out, output):
        pass
    elif rep.get("kind") == "directional":     # 2.5-D cameras: the directional test, no robustness section
        render_report_25d(rep)
        render_verdict(rep)
    else:
        render_report(rep)
        if "robustness" in rep:
            from toolkit.present.robust_reports import render_robustness

            render_robustness(rep["robustness"], semidefinite=[c["output"] for c in rep["verdict"]["conditions"]
                                                               if c["expected"] == "semidefinite"])
        render_verdict(rep)
    if not rep["verdict"]["holds"]:
        raise typer.Exit(1)


def register(app: typer.Typer) -> None:
    """Add ``report`` to ``app``."""
    app.command("report")(report)
