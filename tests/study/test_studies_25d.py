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
    assert rep["failed"] == ["contact_impact_insertion"]                             # as the 2-D default
    assert not rep["verdicts"]["dead_zone_wrist"]["holds"]                           # a claim, as in 2-D
    pos = rep["verdicts"]["positivity_insertion"]
    assert pos["holds"] and "directional" in pos["condition"]
    assert rep["samples"] == 257 * 4 and rep["calibration_errors"] == 257   # nominal + 256 samples, 4 directions
    assert "× 4 directions" in rep["set"]


def test_check_positivity_is_xi_g_xi_of_the_numeric_pipeline(check_25d):
    """Independent reference: ξᵀ g(ξ) from one-sided differences of the numeric pipeline (pixels → DLT →
    decomposition → law, h = 1e-7) along each row's direction, for 'cover' (κ 0.5 / 0.5), against check's
    minimum of ξᵀ Σ κ J(ξ) ξ over the rows (Euler's identity, to O(h) with h = 1e-3 of the local Jacobians)."""
    from toolkit.analysis.directional import directional_function
    from toolkit.paper.local25d import LOCAL_STEP
    from toolkit.study.samples import sample_set

    _, rep = check_25d
    system = tf.load_system(example_25d_system_path())
    rows = sample_set(system, system.box, 256, "sobol", 0)
    dim = system.box.dim
    vals = []
    for r in rows[::4]:                      # one direction of each calibration error (257 rows)
        g = directional_function(system, "cover", r[:dim], h=1e-7)
        vals.append(float(r[dim:] @ g(r[dim:])))
    got = rep["verdicts"]["positivity_cover"]["value"]
    assert got <= min(vals) + 10 * LOCAL_STEP          # the check's minimum runs over 4× these rows
    assert got == pytest.approx(min(vals), abs=0.15)   # and is of the same size (a sampled minimum)
    assert 0.0 < got < 1.0


def test_cli_contact_of_the_25d_example_default_options(capsys):
    from toolkit import cli

    rc = cli.main(["contact", str(example_25d_system_path()), "--json"])
    rep = json.loads(capsys.readouterr().out)
    # the system file's own gains (B 500, dead-zone 2 N): as on the 2-D default, Fig. 9's envelope is blocked
    assert rc == 1 and not rep["ok"] and rep["samples"] == 257 * 4
    pair = rep["pairs"]["insertion"]
    assert not pair["verdict"]["holds"]
    assert np.isfinite(pair["gains"]["m_t"]) and pair["gains"]["m_t"] > 0
