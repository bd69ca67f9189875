"""`taskfn document`: a design document (Markdown + self-contained HTML)."""

from __future__ import annotations

from pathlib import Path

import typer

from toolkit.present.document import build_document, write_document


def document(
    source: Path | None = typer.Argument(None, help="Design or system TOML (default: the shipped paper set-up)."),
    output: Path = typer.Option(Path("design-document"), "-o", "--output", help="Output folder."),
    sim: list[Path] = typer.Option([], "--sim", help="Metrics JSON from `taskfn simulate` (repeatable)."),
    samples: int = typer.Option(4096, "--samples", min=1, help="Calibration-error samples for the margins."),
    seed: int = typer.Option(0, "--seed"),
) -> None:
    """Write the design document: equations, assumptions, margins, maps, gains, simulation."""
    from toolkit.spec.design_file import load_design
    from toolkit.spec.system_file import load_system

    if source is None:
        system, design = load_system(None), None
    else:
        # a system file loads as a design without verdicts: the gains section says it is untuned
        design = load_design(source)
        system = design.system
    for p in sim:
        if not p.exists():
            raise FileNotFoundError(2, "not found", str(p))
    doc = build_document(system, design, sim, n_samples=samples, seed=seed)
    paths = write_document(doc, output)
    for k, p in paths.items():
        print(f"{k}: {p}")


def register(app: typer.Typer) -> None:
    """Add ``document`` to ``app``."""
    app.command("document")(document)
