"""`taskfn document` on a system with 2.5-D cameras (issue 15): the directional test's sections.

At exact calibration every 2.5-D camera's M is I₆ (eq. 18 with L̂ = L), so the map's centre (θ = 0) has μ = 1.
"""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest

import toolkit as tf
from toolkit.present.document25d import drivers_25d, margin_map_25d
from toolkit.spec.system_file import example_25d_system_path


@pytest.fixture(scope="module")
def system():
    return tf.load_system(example_25d_system_path())


def test_eq18_map_centre_is_exact_calibration_and_drivers_sorted(system):
    """fy_scale [-0.1, 0.1] × u0_px [-20, 20] on a 3 × 3 grid: the centre is θ = 0, where M = I₆ (eq. 18 with
    L̂ = L): μ = 1; the corners (intrinsic errors, no Jacobian) are below it."""
    m = margin_map_25d(system, "left", ["left.fy_scale", "left.u0_px"], n=3)
    assert m["mu"].shape == (3, 3)
    assert m["mu"][1, 1] == pytest.approx(1.0, abs=1e-4)
    assert np.all(m["mu"][[0, 0, 2, 2], [0, 2, 0, 2]] < m["mu"][1, 1])
    d = drivers_25d(system, "left")
    assert [x["parameter"].split(".")[0] for x in d] == ["left"] * 11
    assert all(a["drop"] >= b["drop"] for a, b in itertools.pairwise(d))
    assert d[0]["parameter"] == "left.depth_scale" and d[0]["at"] == -0.3     # d̂* underestimated: the weakest


def test_cli_document_of_the_25d_example_default_options(tmp_path):
    """Default options (64 samples): verdict from the directional report and the file's own design (checked as
    `taskfn check` does: its hand-set λ and B fail the impact bound, as the default's), eq. 18 section, one map per
    output with a 2.5-D camera, self-contained HTML."""
    from toolkit import cli

    out = tmp_path / "doc"
    assert cli.main(["document", str(example_25d_system_path()), "-o", str(out)]) == 1
    md = (out / "design-document.md").read_text()
    rep = json.loads((out / "report.json").read_text())
    assert rep["kind"] == "directional" and rep["sampled"]["n_samples"] == 64 and rep["verdict"]["holds"]
    assert "**The design FAILS**: 1 of 13 required conditions fail (contact_impact_insertion)." in md
    assert "eq. 18 and the directional test" in md and "## 5. Margin maps" in md
    assert sorted(p.name for p in (out / "figures").iterdir()) == [f"map_{o}.png" for o in
                                                                  ("cover", "insertion", "left", "right")]
    for o, r in rep["sampled"]["results"].items():
        assert f"| {o} | {r['min']:.4g} |" in md
    html = (out / "design-document.html").read_text()
    assert "<script" not in html and "<math" in html and "data:image/png;base64," in html
    assert np.isclose(rep["nominal"]["left"], 1.0, atol=1e-4)
