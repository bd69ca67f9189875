"""`taskfn document`: a design document (Markdown + self-contained HTML)."""

from __future__ import annotations

from pathlib import Path

import typer

from toolkit.present.document import build_document, write_document


def document(
    source: Path | None = typer.Argument(None, help="Design or system TOML (default: the shipped paper set-up)."),
    output: Path = typer.Option(Path("design-document"), "-o", "--output", help="Output folder."),
    sim: list[Path] = typer.Option([], "--sim", help="The directory `taskfn simulate -o DIR` wrote (every *_metrics.json "
                                   "in it, with its figures) or one metrics JSON (repeatable)."),
    samples: int | None = typer.Option(None, "--samples", min=1, help="Calibration-error samples for the margins (default 4096; 64 for a system with 2.5-D cameras)."),
    seed: int = typer.Option(0, "--seed", min=0, help="Sampling seed of the margins."),
) -> None:
    """Write the design document: verdict table, equations, assumptions, margins, maps, gains, simulation.

    The HTML is one self-contained file (figures embedded, equations as MathML, no network).
    """
    from toolkit.io import check_output_dir
    from toolkit.present.document import load_simulations
    from toolkit.spec.design_file import load_design
    from toolkit.spec.system_file import load_system

    load_simulations(sim)  # a missing or wrong --sim fails in one line before the analysis runs
    check_output_dir(output)
    if source is None:
        system, design = load_system(None), None
    else:
        # a system file loads as a design without verdicts: the gains section says it is untuned
        design = load_design(source)
        system = design.system
    doc = build_document(system, design, sim, n_samples=samples, seed=seed)
    paths = write_document(doc, output)
    for k, p in paths.items():
        print(f"{k}: {p}")


def register(app: typer.Typer) -> None:
    """Add ``document`` to ``app``."""
    app.command("document")(document)
