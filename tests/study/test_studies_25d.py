"""`taskfn check`, `taskfn contact` and `taskfn tune` on a system with 2.5-D cameras (issue 15).

Their samples are rows [θ, ξ] with the 2.5-D cameras' local Jacobians (toolkit.paper.local25d); the
positivity condition is the directional one, ξᵀ Σ κ_i J_i(ξ) ξ = ξᵀ g(ξ) (eq. 13-14 for a homogeneous g).
The force sensor's conditions do not involve the cameras' features: on the 2.5-D example (the default set-up
with 2.5-D cameras, the same wrist sensor and gains) they are the 2-D default's.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

import toolkit as tf
from toolkit.spec.system_file import example_25d_system_path


@pytest.fixture(scope="module")
def check_25d():
    """`taskfn check` of the 2.5-D example with default options (≈ 75 s), its JSON."""
    import contextlib
    import io

    from toolkit import cli

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = cli.main(["check", str(example_25d_system_path()), "--json"])
    return rc, json.loads(buf.getvalue())


def test_check_of_the_25d_example_fails_the_same_force_conditions_as_2d(check_25d):
    rc, rep = check_25d
    assert rc == 1
    assert sorted(rep["failed"]) == ["contact_impact_insertion", "dead_zone_wrist"]   # as the 2-D default
    pos = rep["verdicts"]["positivity_insertion"]
    assert pos["holds"] and "directional" in pos["condition"]
    assert rep["samples"] == 257 * 4          # nominal + 256 samples, 4 directions each
    assert "× 4 directions" in rep["set"]


def test_check_positivity_is_the_directional_margin_of_the_rows(check_25d):
    """Recomputed here from the rows: min over rows of ξᵀ (Σ κ J) ξ for 'cover' (κ 0.5 / 0.5)."""
    from toolkit.analysis import lmi
    from toolkit.study.samples import sample_directions, sample_set

    _, rep = check_25d
    system = tf.load_system(example_25d_system_path())
    rows = sample_set(system, system.box, 256, "sobol", 0)
    M = system.evaluate(rows)
    ref = float(lmi.combined_margin(M, system.combinations["cover"], sample_directions(system, rows)).min())
    assert rep["verdicts"]["positivity_cover"]["value"] == pytest.approx(ref, abs=1e-12)
    assert 0.0 < ref < 1.0


def test_cli_contact_of_the_25d_example_default_options(capsys):
    from toolkit import cli

    rc = cli.main(["contact", str(example_25d_system_path()), "--json"])
    rep = json.loads(capsys.readouterr().out)
    assert rc in (0, 1)
    pair = rep["pairs"]["insertion"] if "pairs" in rep else rep["insertion"]
    assert np.isfinite(pair["gains"]["m_t"]) and pair["gains"]["m_t"] > 0
