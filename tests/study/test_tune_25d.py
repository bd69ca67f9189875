"""`taskfn tune` on a system with 2.5-D cameras with default options, and `taskfn check` of its design (issue 15).

The samples are rows [θ, ξ] with the 2.5-D cameras' local Jacobians (toolkit.paper.local25d); κ maximises
the directional margin ξᵀ Σ κ_i J_i(ξ) ξ (an LP, checked against brute force in tests/analysis/test_lmi.py).
A file of its own: with ``--dist loadfile`` it runs beside the other 2.5-D study tests.
"""

from __future__ import annotations

import json

import pytest

import toolkit as tf
from toolkit.spec.system_file import example_25d_system_path


@pytest.fixture(scope="module")
def tuned_25d(tmp_path_factory):
    """`taskfn tune EXAMPLE -o DIR` with default options (≈ 4.5 min on 2 cores), then `taskfn check` of it."""
    import contextlib
    import io

    from toolkit import cli

    out = tmp_path_factory.mktemp("tune25")
    rc_tune = cli.main(["tune", str(example_25d_system_path()), "-o", str(out)])
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc_check = cli.main(["check", str(out / "design.toml"), "--json"])
    return rc_tune, out, rc_check, json.loads(buf.getvalue())


def test_tune_of_the_25d_example_default_options_holds_and_check_confirms_it(tuned_25d):
    rc_tune, out, rc_check, rep = tuned_25d
    assert rc_tune == 0 and rc_check == 0 and rep["failed"] == []
    from toolkit.analysis.directional import directional_worst_case
    from toolkit.paper.local25d import LOCAL_STEP

    design = tf.load_design(out / "design.toml")
    for c in ("cover", "insertion"):
        v = design.verdicts[f"positivity_{c}"]
        assert v["holds"] and "directional" in v["condition"]
        # check re-verifies on its own set (samples + the directional worst cases of the design's weights),
        # which holds the worst case found, along its worst direction: its minimum is at most that μ
        got = rep["verdicts"][f"positivity_{c}"]
        wc = directional_worst_case(design.system, c)
        assert got["holds"] and 0.0 < got["value"] <= wc["margin"] + 10 * LOCAL_STEP
    # the impact bound sets λ below the vision loop's limit, as on the 2-D default (docs/tuning.md)
    assert design.verdicts["gain"]["bound"] > design.gain
    assert abs(sum(design.weights["insertion"].values()) - 1.0) < 1e-9
