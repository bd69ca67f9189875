"""`taskfn report`: the stability report of a system (default: the paper's set-up)."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from toolkit.io import write_text_atomic
from toolkit.present.report import build_report, render_report
from toolkit.spec.system_file import load_system


def register(app: typer.Typer) -> None:
    @app.command("report")
    def report(
        system: Path | None = typer.Argument(None, help="System TOML file (default: the shipped paper set-up)."),
        json_out: bool = typer.Option(False, "--json", help="Print the report as JSON (documented in docs/report.md)."),
        samples: int = typer.Option(4096, "--samples", min=1, help="Calibration-error samples (scrambled Sobol)."),
        seed: int = typer.Option(0, "--seed", help="Sampling seed."),
        output: Path | None = typer.Option(None, "-o", "--output", help="Also write the JSON report to this file."),
        robust: bool = typer.Option(True, "--robust/--no-robust", help="Include the worst case and the robustness radius (docs/robustness.md)."),
    ) -> None:
        """Stability report: nominal conditions (eq. 9, 14-17, 26) and a sampled look at the error box."""
        sysobj = load_system(system)
        rep = build_report(sysobj, n_samples=samples, seed=seed, robust=robust)
        text = json.dumps(rep, indent=2, default=float)
        if output is not None:
            write_text_atomic(output, text + "\n")
        if json_out:
            print(text)
        else:
            render_report(rep)
            if "robustness" in rep:
                from toolkit.present.robust_reports import render_robustness

                render_robustness(rep["robustness"])
