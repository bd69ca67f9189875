"""The complete example of docs/design-file.md loads and passes `taskfn check`."""

import re
import tomllib
from pathlib import Path

import numpy as np
import pytest

from toolkit.spec.design_file import parse_design
from toolkit.study.tune import check

DOC = Path(__file__).resolve().parents[2] / "docs" / "design-file.md"


def _example() -> str:
    text = DOC.read_text(encoding="utf-8")
    m = re.search(r"<!-- design-example -->\s*```toml\n(.*?)```", text, re.S)
    assert m, "example block missing"
    return m.group(1)


def test_doc_example_parses_with_the_design_values():
    d = parse_design(tomllib.loads(_example()), "docs/design-file.md")
    assert d.gain == 0.075 and d.system.gain == 0.075
    assert d.weights == {"insertion": {"cam": 0.864, "wrist": 0.136}}
    np.testing.assert_array_equal(d.damping["wrist"], [14.0] * 3 + [0.6] * 3)
    # the embedded system evaluates M under the design's controller: M_wrist = Ŵ⁻¹ B⁻¹ K W (eq. 26)
    assert d.system.law is d.law
    th0 = d.system.box.nominal()
    M = d.system.matrices(th0)["wrist"]
    f = d.system.force_sensors["wrist"]
    np.testing.assert_allclose(M, f.M(d.system.split(th0)["wrist"], np.array([14.0] * 3 + [0.6] * 3)), rtol=0, atol=1e-12)
    assert d.system.raw["control"]["gain"] == 0.5      # the embedded system keeps its own values


@pytest.mark.slow
@pytest.mark.filterwarnings("error::RuntimeWarning")   # a diverging loop's overflow is a verdict, not a warning
def test_doc_example_passes_check_and_a_hand_edit_fails():
    doc = tomllib.loads(_example())
    rep = check(parse_design(doc, "docs/design-file.md"))
    assert rep["ok"], rep["failed"]
    # the bounds quoted in the example are what check recomputes (rounded by hand)
    assert rep["verdicts"]["gain"]["bound"] == pytest.approx(0.151, rel=0.05)
    assert rep["verdicts"]["damping_wrist"]["bound"] == pytest.approx(7.02, rel=0.05)
    # the dead-zone window: its B, κ give N₀ = 2.67 N on the top face and a push P₀ = 1.78 N, both below the
    # axial δ_n = 3.75 N, so the face's force and the push are held at it; the lateral δ_t = 1.0 N keeps the
    # face's friction up to μ = 1.0 / (1.25·3.75) = 0.213 (it binds); the face's moment (ρ + rμ)·3.75 N holds up
    # to (0.16 / 3.75 − ρ) / r = 0.215, and the corner at the entrance (δ_r / r = 1.6 N is larger than δ_t, so
    # 1.0 N unanswered) up to the μ with 2(1 + aμ)/(1 − 2aμ) = 3.75, a = √(2/3): 0.226
    dz = rep["verdicts"]["dead_zone_wrist"]
    assert dz["bound"] == pytest.approx(0.2) and dz["value"] == pytest.approx(1.0 / (1.25 * 3.75))
    a = np.sqrt(2 / 3)
    assert dz["value"] < (0.16 / 3.75 - 0.03 / 2**0.5) / 0.1 and dz["value"] < (3.75 - 2) / (2 * a * (1 + 3.75))
    assert "N_face = 3.75 N, P = 3.75 N, held at δ_n" in dz["note"] and "N₀ = 2.67 N" in dz["note"]
    assert rep["verdicts"]["contact_impact_insertion"]["value"] == pytest.approx(12.5, rel=0.05)   # e_a = 25 mm
    doc["control"]["gain"] = 25.0
    rep = check(parse_design(doc, "docs/design-file.md"))
    assert "gain" in rep["failed"]
    note = rep["verdicts"]["convergence_insertion"]["note"]
    assert "the simulated error overflows: the loop diverges" in note
