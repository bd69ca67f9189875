"""`taskfn document`: a design document (Markdown + self-contained HTML)."""

from __future__ import annotations

from pathlib import Path

import typer

from toolkit.present.document import build_document, overall_verdict, verdict_line, write_document


def document(
    source: Path | None = typer.Argument(None, help="Design or system TOML (default: the shipped paper set-up)."),
    output: Path = typer.Option(Path("design-document"), "-o", "--output", help="Output folder."),
    sim: list[Path] = typer.Option([], "--sim", help="The directory `taskfn simulate -o DIR` wrote (every *_metrics.json "
                                   "in it, with its figures) or one metrics JSON (repeatable)."),
    samples: int | None = typer.Option(None, "--samples", min=1, help="Calibration-error samples for the margins (default 4096; 64 for a system with 2.5-D cameras)."),
    seed: int = typer.Option(0, "--seed", min=0, help="Sampling seed of the margins."),
) -> None:
    """Write the design document: verdict table, equations, assumptions, margins, maps, gains, simulation.

    The HTML is one self-contained file (figures embedded, equations as MathML, no network). Ends with the
    document's verdict: exit 0 when every required condition holds (PASS), 1 when one fails (FAIL, named; the
    document is written in both cases), 2 on bad input.
    """
    from toolkit.io import check_output_dir
    from toolkit.present.document import load_simulations
    from toolkit.spec.design_file import load_design
    from toolkit.spec.system_file import default_system_path

    load_simulations(sim)  # a missing or wrong --sim fails in one line before the analysis runs
    check_output_dir(output)
    # a system file loads as a design without verdicts (the design section says its values are untuned); they
    # are checked like a design's, as `taskfn check SYSTEM.toml` does
    design = load_design(source if source is not None else default_system_path())
    system = design.system
    doc = build_document(system, design, sim, n_samples=samples, seed=seed)
    paths = write_document(doc, output)
    for k, p in paths.items():
        print(f"{k}: {p}")
    print(verdict_line(doc))
    if not overall_verdict(doc.verdicts)[0]:
        raise typer.Exit(1)


def register(app: typer.Typer) -> None:
    """Add ``document`` to ``app``."""
    app.command("document")(document)
