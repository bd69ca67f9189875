"""Robustness radius (toolkit.analysis.robust.radius): breaks are verified, text in physical units."""

import numpy as np
import pytest

from toolkit.analysis.robust.radius import describe_break, parameter_radius, robustness_radius
from toolkit.analysis.robust.worstcase import condition_value
from toolkit.spec.system_file import load_system

#: Brent's method is asked for 1e-9 of the span; the condition is smooth, so its value at the root is tiny
ROOT_TOL = 1e-6


@pytest.fixture(scope="module")
def system():
    return load_system(None)


@pytest.fixture(scope="module")
def left_radius(system):
    return robustness_radius(system, "left")


def _lam(system, output, theta):
    return float(condition_value(np.asarray(system.matrices(np.asarray(theta, float))[output], float), "sym"))


def test_box_radius_break_is_a_verified_counterexample(system, left_radius):
    r = left_radius
    assert r.status == "breaks"
    assert r.scale_break - r.scale <= 1e-3 * r.scale_break + 1e-12
    th = system.errors_from_dict({k: d["value"] for k, d in r.breaking_theta.items()})
    big = system.box.scaled(r.scale_break)
    assert np.all(th >= big.lo - 1e-9) and np.all(th <= big.hi + 1e-9)
    assert _lam(system, "left", th) <= r.margin
    # the file's box itself holds (the worst case found there is positive), so s* ≥ 1
    assert r.scale >= 1.0


def test_per_parameter_breaks_are_first_sign_changes(system, left_radius):
    broken = [p for p in left_radius.per_parameter if p.break_value is not None]
    assert broken
    for p in broken:
        j = system.box.index(p.key)
        at = np.zeros(system.box.dim)
        at[j] = p.break_value
        assert abs(_lam(system, "left", at)) <= ROOT_TOL
        # every error of smaller magnitude holds (independent dense check through the numpy backend)
        for t in np.linspace(0.0, 0.999, 40) * p.break_value:
            th = np.zeros(system.box.dim)
            th[j] = t
            assert _lam(system, "left", th) >= 0.0, (p.key, t)
        assert p.box_multiple == pytest.approx(abs(p.break_value) / abs(system.box.params[j].lo if p.direction == "-" else system.box.params[j].hi))


def test_breaks_are_reported_in_physical_units(system, left_radius):
    texts = [p.text for p in left_radius.per_parameter if p.break_value is not None]
    assert any("depth underestimated by more than" in t and "%" in t for t in texts)
    assert any("°" in t for t in texts)
    assert describe_break(system, "left", "left.handeye_yaw_deg", 7.3) == "a hand-eye yaw error of +7.3° breaks camera 'left'"
    assert describe_break(system, "left", "left.depth_scale", -0.63) == "depth underestimated by more than 63 % breaks camera 'left'"
    assert describe_break(system, "cover", "left.depth_scale", -0.63).endswith("of camera 'left' breaks combination 'cover'")


def test_a_larger_margin_breaks_sooner(system):
    a, _ = parameter_radius(system, "left", "left.depth_scale", margin=0.0)
    b, _ = parameter_radius(system, "left", "left.depth_scale", margin=0.5)
    assert b.break_value is not None and a.break_value is not None
    assert abs(b.break_value) < abs(a.break_value)


def test_semidefinite_force_sensor_fails_at_nominal(system):
    r = robustness_radius(system, "wrist")
    assert r.status == "fails_at_nominal" and r.scale == 0.0
