"""Friction and the dead-zone (eq. 28, velocity = force / damping)."""

import numpy as np
import pytest

from toolkit.analysis import friction as fr


def test_eq28_blocking_error_balances_the_two_velocities():
    mu, Fn, b, kf, kv, mv, lam = 0.3, 10.0, 1000.0, 0.5, 0.5, 0.8, 3.0
    x = float(fr.blocking_error(mu, Fn, b, kf, kv, mv))
    # at x the vision velocity λ κ_v m_v x equals the force velocity λ κ_f μ F_n / b (B⁻¹|τ|)
    assert lam * kv * mv * x == pytest.approx(lam * kf * mu * Fn / b, rel=1e-12)


def test_eq28_dead_zone_above_friction_removes_blocking():
    assert fr.blocking_error(0.3, 10.0, 1000.0, 0.5, 0.5, 1.0, dead_zone=3.0 + 1e-9) == 0.0
    assert fr.blocking_error(0.3, 10.0, 1000.0, 0.5, 0.5, 1.0, dead_zone=2.9) > 0.0


def test_smallest_dead_zone_bound_and_margin():
    d = fr.smallest_dead_zone(0.45, 10.0, noise_sigma=0.2)
    assert d["bound"] == pytest.approx(4.5)
    assert d["value"] == pytest.approx(fr.DEADZONE_FACTOR * 4.5)
    assert d["margin"] == pytest.approx(d["value"] - 4.5)
    # noise dominates a tiny friction force
    assert fr.smallest_dead_zone(0.01, 1.0, noise_sigma=0.2)["value"] == pytest.approx(fr.NOISE_SIGMAS * 0.2)


def test_study_and_tradeoff_curve():
    st = fr.study("wrist", (0.15, 0.45), 10.0, 1000.0, 0.5, 0.5, 1.0, 2000.0, 1e5)
    assert st.error_without_dead_zone_m == pytest.approx(0.45 * 10.0 / 1000.0)
    assert st.residual_penetration_m == pytest.approx(st.dead_zone_N / 1e5)
    c = fr.tradeoff_curve(st, np.linspace(0, 10, 11), np.array([0.15, 0.45]))
    assert c["static_error_mm"].shape == (2, 11)
    # error vanishes once δ exceeds μ F_n (1.5 N and 4.5 N)
    assert np.all(c["static_error_mm"][0, 2:] == 0) and c["static_error_mm"][0, 1] > 0
    assert np.all(c["static_error_mm"][1, 5:] == 0) and c["static_error_mm"][1, 4] > 0
