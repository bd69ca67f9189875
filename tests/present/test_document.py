"""`taskfn document`: Markdown + self-contained HTML design documents."""

from __future__ import annotations

import dataclasses
import json
import re
import shutil
import subprocess

import numpy as np
import pytest

from toolkit.cli import main
from toolkit.paper import derivations as dv
from toolkit.paper.positivity import lambda_min_sym
from toolkit.present.document import (
    Document,
    _simulation_section,
    build_document,
    latex_to_mathml,
    load_simulations,
    margin_map,
    to_html,
    verdict_rows,
    verified_verdicts,
)
from toolkit.spec.design_file import load_design
from toolkit.spec.system_file import default_system_path, load_system

MATH = re.compile(r"<math\b.*?</math>", re.S)


@pytest.fixture(scope="module")
def doc():
    return build_document(load_system(), n_samples=256)


@pytest.fixture(scope="module")
def page(doc):
    return to_html(doc)


def _png(path, color=(0.2, 0.4, 0.8)):
    """A small real PNG (matplotlib), like the figures `taskfn simulate` writes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(2, 1.5), dpi=50)
    ax.plot([0, 1], [0, 1], color=color)
    ax.set(xlabel="t [s]", ylabel="N", title="force")
    fig.savefig(path)
    plt.close(fig)
    return path.read_bytes()


def _stats(x):
    return {"mean": x, "std": 0.0, "median": x, "max": x, "n": 1} if x is not None else {"mean": None, "std": None, "n": 0}


def _variant(ok, force, reason="timeout"):
    return {"episodes": 1, "success_rate": 1.0 if ok else 0.0,
            "failures": [] if ok else [{"seed": 0, "reason": reason, "t": 3.0, "detail": "x"}],
            "final_translation_mm": _stats(0.21 if ok else None), "final_rotation_deg": _stats(0.03 if ok else None),
            "time_s": _stats(4.5 if ok else None), "peak_force_N": _stats(force * 1.1), "peak_torque_Nm": _stats(0.5),
            "peak_force_10ms_N": _stats(force), "peak_torque_10ms_Nm": _stats(0.4), "realtime_factor": _stats(5.0),
            "joint_limits_respected": True}


@pytest.fixture
def simdir(tmp_path):
    """A directory shaped like `taskfn simulate --scenario insertion -o DIR` output (metrics keys of a real run)."""
    d = tmp_path / "sim"
    d.mkdir()
    metrics = {
        "scenario": "insertion", "design": str(default_system_path()), "gain": 0.1,
        "variants": {"vision": _variant(False, 91.5, "jam"), "combined": _variant(True, 10.0)},
        "elastic_arm": False,
        "force_ratio_vision_over_combined": {"peak_force_N": 9.15, "peak_torque_Nm": 1.0, "peak_force_10ms_N": 9.15,
                                             "peak_torque_10ms_Nm": 1.0, "per_seed_force_10ms": _stats(9.15), "paper": 9.0},
        "clearance_mm": 0.1, "friction": 0.3,
        "claims": [{"claim": "inserts", "statement": "the combined law inserts the peg", "verdict": "CONFIRMED",
                    "detail": "1/1 inserted"},
                   {"claim": "force ≤ F_max", "statement": "peak contact force ≤ the design's bound", "verdict": "REFUTED",
                    "detail": "peak 31.0 N > 20 N"}],
        "verdict": "REFUTED",
    }
    (d / "insertion_metrics.json").write_text(json.dumps(metrics))
    (d / "insertion_episodes.json").write_text("[]")  # not a metrics file: ignored
    png = _png(d / "fig7_8_forces.png")
    return d, metrics, png


def test_document_has_every_section(doc):
    for title in ("## Verdict", "## 1. The method", "## 2. System and assumptions", "## 3. Nominal conditions",
                  "## 4. Over the calibration-error box", "## 5. Margin maps", "## 5b. Worst case and robustness radius"):
        assert title in doc.markdown
    assert doc.markdown.index("## Verdict") < doc.markdown.index("## 1. The method")
    # the equations come from the sympy derivations, with the paper's numbers; the Markdown keeps LaTeX
    assert "\\tag{16}" in doc.markdown and "(27)" in doc.markdown and "$$" in doc.markdown
    # every error parameter of the box is listed with its range
    for p in load_system().box.params:
        assert f"| {p.key} |" in doc.markdown


def test_verdict_table_is_first_and_names_every_condition(doc, page):
    first = page[page.index("<table>"):page.index("</table>")]
    assert page.index("<table>") > page.index("<h2>Verdict</h2>")
    cells = re.findall(r"<td>(.*?)</td>", first, re.S)
    rows = [cells[i:i + 6] for i in range(0, len(cells), 6)]
    conds = doc.report["verdict"]["conditions"]
    assert [r[0] for r in rows] == [c["output"] for c in conds]
    for r, c in zip(rows, conds):
        assert r[1] == c["condition"]
        assert r[2].startswith(("✔ holds", "✔ semi-definite")) if c["holds"] else r[2].startswith("✘ <strong>FAILS")
        assert "sampled" in r[4] and "taskfn report --samples 256 --seed 0" in re.sub(r"<[^>]+>", "", r[5])
    ok = doc.report["verdict"]["holds"]
    assert ("The design PASSES" in page) is ok and ("The design FAILS" in page) is (not ok)


def test_design_verdicts_listed_with_kind_and_required_decide(doc):
    verdicts = {
        "gain": {"condition": "λ < λ_max", "holds": True, "value": 0.03, "bound": 0.068, "unit": "1/s", "kind": "required"},
        "convergence_cover": {"condition": "time to 1 px", "holds": True, "value": 150.0, "unit": "s", "kind": "information"},
        "insertion_insertion": {"condition": "every start inserts", "holds": False, "kind": "claim"},
        "lyapunov_cover": {"condition": "V decreases", "holds": True, "kind": "certificate"},
        "envelope_insertion": {"condition": "the largest share that inserts", "holds": True, "value": 0.1, "bound": 0.0,
                               "unit": "share", "kind": "claim", "envelope_lateral_mm": 4.0, "envelope_height_mm": 85.0,
                               "envelope_tilt_deg": 0.6},
    }
    design = dataclasses.replace(load_design(default_system_path()), verdicts=verdicts)
    rows = {r["claim"]: r for r in verdict_rows(doc.report, design)}
    assert {n: rows[n]["kind"] for n in design.verdicts} == {n: v["kind"] for n, v in design.verdicts.items()}
    assert rows["gain"]["result"] == "holds: value 0.03 1/s vs bound 0.068 1/s"
    assert rows["insertion_insertion"]["result"].startswith("not certified")
    # the envelope claim gives the envelope itself and the simulation that confirms it
    assert rows["envelope_insertion"]["result"].endswith("envelope 4 mm lateral, 42.5–85 mm above, 0.6°")
    assert "--scenario large-error --envelope design" in rows["envelope_insertion"]["reproduce"]
    assert rows["convergence_cover"]["result"] == "information: 150 s" and rows["convergence_cover"]["holds"] is None
    # a system file loaded as a design: `taskfn report` reproduces the report's rows
    assert rows["left"]["reproduce"].startswith("taskfn report --samples 256")
    assert "taskfn contact" in rows["insertion_insertion"]["reproduce"]
    assert all("taskfn check" in rows[n]["reproduce"] for n in design.verdicts)
    # a claim that does not hold is reported, not a failure of the design
    assert not any(rows[n]["required"] for n in ("convergence_cover", "insertion_insertion", "lyapunov_cover",
                                                 "envelope_insertion"))
    design = dataclasses.replace(design, verdicts={**verdicts, "gain": {**verdicts["gain"], "holds": False}},
                                 source="tuned/design.toml", provenance={"command": "taskfn tune"})
    rows = {r["claim"]: r for r in verdict_rows(doc.report, design, source=design.source)}
    assert rows["gain"]["required"] and rows["gain"]["holds"] is False and rows["gain"]["result"].startswith("FAILS")
    # a tuned design file: `taskfn report` reads system files only, the document reproduces its report
    assert rows["left"]["reproduce"] == "taskfn document tuned/design.toml --samples 256 --seed 0 -o DIR"
    assert rows["gain"]["reproduce"] == "taskfn check tuned/design.toml"


def test_document_verifies_the_design_again_instead_of_trusting_the_file():
    # a file recording a stale verdict (the impact bound "holds") and a Lyapunov certificate that check does not
    # recompute: the document's verdicts are check's, the certificate is kept and marked as recorded
    stale = {"contact_impact_insertion": {"condition": "F_imp ≤ F_max", "holds": True, "value": 1.0, "bound": 20.0,
                                          "kind": "required"},
             "lyapunov_cover": {"condition": "V decreases", "holds": True, "kind": "certificate", "note": "found"}}
    design = dataclasses.replace(load_design(default_system_path()), verdicts=stale)
    got = verified_verdicts(design)
    assert got["contact_impact_insertion"]["holds"] is False and got["contact_impact_insertion"]["value"] > 20.0
    assert got["lyapunov_cover"]["holds"] and got["lyapunov_cover"]["note"] == (
        "found; recorded by taskfn tune, not recomputed by taskfn check")
    assert set(got) >= {"gain", "damping_wrist", "positivity_cover", "sampled_insertion"}


def test_equations_are_mathml_and_no_latex_shows(doc, page):
    maths = MATH.findall(page)
    # 2 display equations of §1, 4 derivations and their 4 sympy matrices
    assert len(maths) == 10
    assert all(m.startswith('<math display="block" xmlns="http://www.w3.org/1998/Math/MathML">') for m in maths)
    outside = MATH.sub("", page)
    for tex in ("\\begin", "\\mathbf", "$$", "\\frac", "\\tag"):
        assert tex not in outside
    assert not any("\\" in m for m in maths)  # every LaTeX command was converted
    # the large 6×6 matrices are folded, the small ones shown
    assert page.count("<details>") == 2


def test_align_keeps_the_papers_numbers_only():
    m = latex_to_mathml(dv.point_interaction_matrix().latex)
    assert re.findall(r"<mtext>\((\d+)\)</mtext>", m) == ["16"]  # no automatic (1), (2)
    assert m.count("<mtr>") >= 2 + 2 + 2  # two aligned rows; the [v; ω] and 2×6 matrices inside
    assert "\U0001D40F" in m  # bold P as the styled character (rendered bold by MathML Core)
    m = latex_to_mathml(dv.force_condition().latex)
    assert re.findall(r"<mtext>\((\d+)\)</mtext>", m) == ["25", "27"]


def test_html_is_self_contained(doc, page):
    assert page.startswith("<!DOCTYPE html>")
    assert "figures/" not in page  # images embedded
    assert page.count("data:image/png;base64,") == len(doc.figures) > 0
    assert not re.search(r"(src|href)=\"https?://", page)
    assert "<script" not in page


def test_simulation_directory_renders_tables_and_figures(simdir):
    d, _, png = simdir
    sims = load_simulations([d])
    assert [s["metrics"]["scenario"] for s in sims] == ["insertion"]
    assert sims[0]["figures"] == {"fig7_8_forces.png": png}
    figures = {}
    md = _simulation_section(sims, figures)
    page = to_html(Document("t", md, figures))
    assert "<pre" not in page and '"variants"' not in page  # tables, not JSON
    tables = re.findall(r"<table>.*?</table>", page, re.S)
    assert len(tables) == 2
    assert "<td>vision</td><td>1</td><td>0</td><td>1 jam</td>" in re.sub(r">\s+<", "><", tables[0])
    assert re.search(r"<td>peak force, 10 ms means</td>\s*<td>9\.15</td>\s*<td>9</td>", tables[1])  # ours beside the paper's
    assert "<strong>REFUTED</strong> force ≤ F_max" in page and "<strong>CONFIRMED</strong> inserts" in page
    import base64

    assert "data:image/png;base64," + base64.b64encode(png).decode() in page
    # one metrics file works as well, with the figures beside it
    assert load_simulations([d / "insertion_metrics.json"])[0]["figures"] == {"fig7_8_forces.png": png}


def test_simulation_claims_join_the_verdict_table(doc, simdir):
    d, _, _ = simdir
    rows = [r for r in verdict_rows(doc.report, None, load_simulations([d])) if r["kind"] == "simulation claim"]
    assert [(r["claim"], r["holds"]) for r in rows] == [("insertion: inserts", True), ("insertion: force ≤ F_max", False)]
    assert all(r["reproduce"] == "taskfn simulate --scenario insertion -o DIR" for r in rows)
    assert all(r["established"] == "simulated (DART PA-10, 2 episodes)" for r in rows)


def test_margin_map_matches_direct_evaluation():
    system = load_system()
    m = margin_map(system, "left", ["left.depth_scale", "left.fx_scale"], n=7)
    j, i = 2, 5  # y index (fx_scale), x index (depth_scale)
    th = system.errors_from_dict({"left.depth_scale": m["x"][i], "left.fx_scale": m["y"][j]})
    M = system.matrices(th)["left"]
    assert m["lambda_min_sym"][j, i] == pytest.approx(float(lambda_min_sym(M)), abs=1e-9)


def test_cli_document_writes_files(tmp_path, simdir, capsys):
    d, _, png = simdir
    out = tmp_path / "doc"
    capsys.readouterr()
    # the shipped default's own design is checked as `taskfn check` does: its impact bound fails (docs/report.md),
    # so the document says FAIL on its last line and exits 1, with every file written
    assert main(["document", "-o", str(out), "--samples", "64", "--sim", str(d)]) == 1
    last = capsys.readouterr().out.strip().splitlines()[-1]
    assert last.startswith("FAIL  1 of 13 required conditions of the design fails: contact_impact_insertion; ")
    md = (out / "design-document.md").read_text()
    assert md.startswith("# Design document") and "### Scenario `insertion`: REFUTED" in md
    page = (out / "design-document.html").read_text()
    assert page.count("<math") == 10 and "fig7_8_forces.png" in page
    assert (out / "figures" / "sim_insertion_fig7_8_forces.png").read_bytes() == png
    rep = json.loads((out / "report.json").read_text())
    assert rep["sampled"]["n_samples"] == 64
    assert list((out / "figures").glob("map_*.png"))


@pytest.mark.parametrize("what", ["none.json", "nodir"])
def test_cli_document_missing_sim(tmp_path, capsys, what):
    assert main(["document", "-o", str(tmp_path / "d"), "--samples", "8", "--sim", str(tmp_path / what)]) == 2
    err = capsys.readouterr().err.strip()
    assert what in err and len(err.splitlines()) == 1
    assert not (tmp_path / "d").exists()  # failed before writing anything


def test_cli_document_sim_dir_without_metrics(tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    assert main(["document", "-o", str(tmp_path / "d"), "--samples", "8", "--sim", str(tmp_path / "empty")]) == 2
    assert "no *_metrics.json" in capsys.readouterr().err


@pytest.mark.skipif(shutil.which("chromium") is None,
                    reason="chromium is not installed (Debian's `chromium` package): the headless rendering is not checked")
def test_html_renders_in_a_headless_browser(page, tmp_path):
    import matplotlib.image as mpimg

    html_file, shot = tmp_path / "doc.html", tmp_path / "shot.png"
    html_file.write_text(page)
    subprocess.run(["chromium", "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
                    f"--screenshot={shot}", "--window-size=1200,1600", html_file.as_uri()],
                   check=True, capture_output=True, timeout=120)
    img = mpimg.imread(shot)[..., :3]
    ink = np.mean(np.any(img < 0.8, axis=-1))  # share of pixels that are not (near) white
    assert img.shape[0] >= 1000 and img.std() > 0.05 and ink > 0.02
