"""One positivity rule (eq. 13): every command decides "holds" as ``value ≥ DEFAULT_MARGIN``.

The default system with an extra weight set ``force_only = {wrist: 1}``: the
wrist's point contact gives a semidefinite ``M_f`` (eq. 27) whose λ_min is 0
up to rounding (±1e-13) — exactly the case where ``> 0`` and ``≥ 1e-9`` used
to disagree between commands. Sweeps, the worst case, the robustness radius,
certification and ``check``'s positivity verdict must all say it fails, and all say the
two-camera ``cover`` holds.
"""

from __future__ import annotations

import tomllib

import numpy as np
import pytest

import toolkit as tf
from toolkit.spec import parse_system


@pytest.fixture(scope="module")
def system():
    doc = tomllib.loads(tf.default_system_path().read_text(encoding="utf-8"))
    doc["combinations"]["force_only"] = {"wrist": 1.0}
    return parse_system(doc, "default+force_only")


def test_eq13_the_point_contact_sits_on_the_boundary(system):
    lam = tf.lambda_min_sym(system.evaluate(system.box.sample(64, seed=1))["force_only"])
    assert np.abs(lam).max() < 1e-10          # 0 up to rounding: neither side of 0 is meaningful
    assert not tf.holds(lam).any()


def test_eq13_sweep_worst_case_radius_certify_agree(system):
    ds = tf.run_sweep(system, tf.sample_design(256, seed=2), backend="numpy")
    frac = {o: float(tf.holds(ds["lambda_min_sym"].sel(output=o).values).mean()) for o in ("force_only", "cover")}
    assert frac == {"force_only": 0.0, "cover": 1.0}
    assert ds.attrs.get("margin", tf.DEFAULT_MARGIN) == tf.DEFAULT_MARGIN
    assert not tf.worst_case(system, "force_only").holds()
    assert tf.worst_case(system, "cover").holds()
    assert tf.radius(system, "force_only", per_parameter=False).status == "fails_at_nominal"
    assert tf.radius(system, "cover", per_parameter=False).status != "fails_at_nominal"
    cert = tf.certify(system, "force_only", params=["wrist.stiffness_scale"], max_cells=16)
    assert not cert.complete and cert.fractions["certified"] == 0.0


def test_eq13_check_agrees(system):
    """``taskfn check``'s positivity verdict (toolkit.study.check) on the same sampled matrices."""
    from toolkit.study.check import POSITIVITY_MARGIN, _positivity_verdict

    assert POSITIVITY_MARGIN == tf.DEFAULT_MARGIN
    M = system.evaluate(system.box.sample(64, seed=1))
    force_only = _positivity_verdict(M, system.combinations["force_only"])
    cover = _positivity_verdict(M, system.combinations["cover"])
    assert force_only["holds"] is False and cover["holds"] is True
    assert cover["bound"] == tf.DEFAULT_MARGIN


@pytest.mark.parametrize("margin", [np.inf, -np.inf, np.nan])
def test_every_entry_point_refuses_a_margin_that_is_not_finite(system, margin):
    """``value ≥ -inf`` holds everywhere (a false PROVEN), ``≥ inf`` nowhere, NaN compares false: one message."""
    from toolkit.analysis.directional import directional_radius
    from toolkit.analysis.robust.certify import certify
    from toolkit.analysis.robust.domain import convergence_domain
    from toolkit.analysis.robust.radius import robustness_radius
    from toolkit.analysis.sweeps import run_sweep, sample_design
    from toolkit.errors import InputError
    from toolkit.present.robust_reports import certify_report, domain_report

    calls = [lambda: robustness_radius(system, "left", margin=margin),
             lambda: certify(system, "left", params=["left.fx_scale", "left.u0_px"], margin=margin),
             lambda: certify_report(system, ["left"], margin=margin),
             lambda: convergence_domain(system, "left", margin=margin),
             lambda: domain_report(system, ["left"], margin=margin),
             lambda: directional_radius(system, "left", margin=margin),
             lambda: run_sweep(system, sample_design(8), margin=margin)]
    for call in calls:
        with pytest.raises(InputError, match=rf"^margin must be a finite number, got {margin!r}$"):
            call()
