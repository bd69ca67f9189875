"""`taskfn document`: Markdown + self-contained HTML design documents."""

from __future__ import annotations

import json
import re

import pytest

from toolkit.cli import main
from toolkit.paper.positivity import lambda_min_sym
from toolkit.present.document import build_document, margin_map, to_html
from toolkit.spec.system_file import load_system


@pytest.fixture(scope="module")
def doc():
    return build_document(load_system(), n_samples=256)


def test_document_has_every_section(doc):
    for title in ("## Summary", "## 1. The method", "## 2. System and assumptions", "## 3. Nominal conditions",
                  "## 4. Over the calibration-error box", "## 5. Margin maps", "## 5b. Worst case and robustness radius"):
        assert title in doc.markdown
    # the equations come from the sympy derivations, with the paper's numbers
    assert "\\tag{16}" in doc.markdown and "(27)" in doc.markdown
    # every error parameter of the box is listed with its range
    for p in load_system().box.params:
        assert f"| {p.key} |" in doc.markdown


def test_margin_map_matches_direct_evaluation():
    system = load_system()
    m = margin_map(system, "left", ["left.depth_scale", "left.fx_scale"], n=7)
    j, i = 2, 5  # y index (fx_scale), x index (depth_scale)
    th = system.errors_from_dict({"left.depth_scale": m["x"][i], "left.fx_scale": m["y"][j]})
    M = system.matrices(th)["left"]
    assert m["lambda_min_sym"][j, i] == pytest.approx(float(lambda_min_sym(M)), abs=1e-9)


def test_html_is_self_contained(doc):
    page = to_html(doc)
    assert page.startswith("<!DOCTYPE html>")
    assert "figures/" not in page  # images embedded
    assert page.count("data:image/png;base64,") == len(doc.figures) > 0
    assert not re.search(r"(src|href)=\"https?://", page)


def test_cli_document_writes_files(tmp_path, capsys):
    out = tmp_path / "doc"
    assert main(["document", "-o", str(out), "--samples", "64"]) == 0
    assert (out / "design-document.md").read_text().startswith("# Design document")
    assert (out / "design-document.html").stat().st_size > 10_000
    rep = json.loads((out / "report.json").read_text())
    assert rep["sampled"]["n_samples"] == 64
    assert list((out / "figures").glob("map_*.png"))


def test_cli_document_missing_sim_file(tmp_path, capsys):
    assert main(["document", "-o", str(tmp_path / "d"), "--samples", "8", "--sim", str(tmp_path / "none.json")]) == 2
    assert "none.json" in capsys.readouterr().err
