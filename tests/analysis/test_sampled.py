"""Sampled-data limits (toolkit.analysis.sampled): reference problems with closed forms."""

import control
import numpy as np
import pytest

from toolkit.analysis import sampled as tu

#: exact algebra on small matrices
ALG_TOL = 1e-10
#: the bisections stop at this relative width
LIMIT_RTOL = 5 * tu.BISECT_RTOL


def test_single_rate_d0_limit_is_2_over_T_mu():
    # e_{k+1} = (1 − λTμ) e_k: stable iff 0 < λ < 2/(Tμ) for real μ > 0
    T, mu = 0.08, np.array([0.6, 1.0, 1.6])
    lim = tu.largest_stable(lambda lam: float(tu.single_rate_radius(mu, lam, T, 0).max()), 1.0)
    assert lim == pytest.approx(2.0 / (T * mu.max()), rel=LIMIT_RTOL)


def test_single_rate_d1_limit_closed_form():
    # z² − z + a = 0 has a root on |z| = 1 at a = 1 (z = e^{±iπ/3}): λ_max = 1/(Tμ)
    T, mu = 0.08, 1.3
    lim = tu.largest_stable(lambda lam: float(tu.single_rate_radius(np.array([mu]), lam, T, 1).max()), 1.0)
    assert lim == pytest.approx(1.0 / (T * mu), rel=LIMIT_RTOL)


def test_largest_stable_stops_at_the_first_unstable_grid_point():
    """The bracketing grid is evaluated up to its first unstable point only; the limit is the first crossing
    even when the radius comes back below 1 further out (an unstable band)."""
    calls = []

    def rad(lam):
        calls.append(lam)
        return 1.5 if 2.0 <= lam <= 3.0 else 0.5   # unstable on [2, 3] only

    lim = tu.largest_stable(rad, 64.0)
    assert lim == pytest.approx(2.0, rel=LIMIT_RTOL) and lim < 2.0
    grid = np.linspace(0.0, 64.0, 65)[1:]
    assert sum(1 for c in calls if c in grid) == 2   # 1 (stable), 2 (unstable): nothing after the crossing


@pytest.mark.parametrize("d", [0, 1, 2])
def test_companion_matrix_equals_python_control_feedback(d):
    rng = np.random.default_rng(d)
    M = np.eye(6) + 0.3 * rng.standard_normal((6, 6))
    A = tu.single_rate_matrix(M, 4.0, 0.08, d)
    cl = tu.single_rate_system(M, 4.0, 0.08, d)
    assert cl.dt == 0.08
    p1 = np.sort_complex(np.linalg.eigvals(A))
    p2 = np.sort_complex(control.poles(cl))
    np.testing.assert_allclose(p1, p2, atol=1e-9)
    # and the per-eigenvalue polynomial form
    rho = tu.single_rate_radius(np.linalg.eigvals(M), 4.0, 0.08, d).max()
    assert rho == pytest.approx(np.abs(p1).max(), abs=1e-9)


def test_robot_tick_matches_analytic_zoh():
    h, tau = 0.01, 0.02
    Ad, Bd = tu.robot_tick(h, tau)
    e = np.exp(-h / tau)
    np.testing.assert_allclose(Ad, [[1, tau * (1 - e)], [0, e]], atol=ALG_TOL)
    np.testing.assert_allclose(Bd[:, 0], [h - tau * (1 - e), 1 - e], atol=ALG_TOL)


def test_multirate_without_lag_reduces_to_single_rate():
    # one camera held over N ticks, no lag: Φ = I − λ N h M (the single-rate model at T_v, d = 0)
    rng = np.random.default_rng(1)
    M = np.eye(6) + 0.2 * rng.standard_normal((6, 6))
    sched = tu.Schedule(8, 0.01, {"cam": 0})
    Phi = tu.multirate_monodromy({"cam": M}, {"cam": 1.0}, 5.0, sched, 0.0)
    assert np.all(Phi[:, 6:] == 0.0)  # the held task is resampled at tick 0 before it is used
    np.testing.assert_allclose(Phi[:6, :6], np.eye(6) - 5.0 * 0.08 * M, atol=ALG_TOL)
    rho_m = tu.multirate_radius({"cam": M[None]}, {"cam": 1.0}, 5.0, sched, 0.0)[0]
    rho_s = tu.single_rate_radius(np.linalg.eigvals(M), 5.0, 0.08, 0).max()
    assert rho_m == pytest.approx(rho_s, abs=1e-9)


def test_multirate_force_only_every_tick_is_force_tick_loop():
    # force sensor sampled every tick with lag: ρ(Φ) = ρ(tick map)^N along its direction
    k_over_b, kappa, lam, h, tau = 400.0, 0.5, 0.6, 0.01, 0.02
    Mf = np.zeros((6, 6))
    Mf[2, 2] = k_over_b
    sched = tu.Schedule(8, h, {"wrist": None})
    Phi = tu.multirate_monodromy({"wrist": Mf}, {"wrist": kappa}, lam, sched, tau)
    rho_axis = tu.force_tick_radius(np.array([lam * kappa * k_over_b]), h, tau)[0]
    ev = np.abs(np.linalg.eigvals(Phi))
    assert np.any(np.isclose(ev, rho_axis ** 8, atol=1e-9))


def test_force_limit_without_lag_is_2_over_h():
    # |1 − λ T κ k / b| < 1  ⇔  λ κ k / b < 2 / T
    assert tu.force_gain_limit(0.01, 0.0) == pytest.approx(200.0, rel=LIMIT_RTOL)
    b = tu.smallest_safe_damping(2.0, 0.5, 4e5, 0.01, 0.0)
    assert b == pytest.approx(2.0 * 0.5 * 4e5 / 200.0, rel=LIMIT_RTOL)


def test_force_limit_with_lag_is_a_unit_circle_crossing():
    h, tau = 0.01, 0.02
    a = tu.force_gain_limit(h, tau)
    Ad, Bd = tu.robot_tick(h, tau)
    for aa, inside in ((a * (1 - 1e-3), True), (a * (1 + 1e-3), False)):
        A = Ad - Bd @ np.array([[aa, 0.0]])
        r = np.abs(np.roots(np.poly(A))).max()          # independent: polynomial roots
        assert (r < 1) == inside


def test_force_map_region_matches_the_condition():
    lams = np.array([1.0, 5.0])
    bs = np.array([100.0, 1000.0])
    rho = tu.force_stability_map(lams, bs, (1e5, 4e5), 1.0, 0.01, 0.0)
    expect = np.maximum(np.abs(1 - lams[None] * 0.01 * 4e5 / bs[:, None]), np.abs(1 - lams[None] * 0.01 * 1e5 / bs[:, None]))
    np.testing.assert_allclose(rho, expect, atol=ALG_TOL)


def test_fastest_gain_of_real_spectrum_is_2_over_T_sum():
    # min_λ max_μ |1 − λTμ| over μ ∈ [m, M] at λT = 2/(m + M), ρ = (M − m)/(M + m)
    T, mu = 0.08, np.array([0.5, 1.5])
    lam, rho = tu.fastest(lambda x: float(tu.single_rate_radius(mu, x, T, 0).max()), 2 / (T * 1.5))
    assert lam == pytest.approx(2 / (T * 2.0), rel=1e-3)
    assert rho == pytest.approx(0.5, abs=1e-3)


def test_convergence_time():
    assert tu.convergence_time(0.5, 0.08, 64.0, 1.0) == pytest.approx(0.08 * 6)
    assert tu.convergence_time(1.0, 0.08, 64.0, 1.0) == float("inf")


def test_schedule_of_the_default_system():
    from toolkit.spec.system_file import load_system

    s = tu.schedule(load_system())
    assert s.ticks == 8 and s.tick == pytest.approx(0.01)
    assert s.offsets == {"left": 0, "right": 4, "wrist": None}


def test_force_loop_one_tick_delay_closed_form():
    # x_{j+1} = x_j − a h x_{j−1}: z² − z + a h = 0 leaves the unit circle at a h = 1
    assert tu.force_gain_limit(0.01, 0.0, delay=1) == pytest.approx(100.0, rel=LIMIT_RTOL)
    # with the lag the delay still costs: smaller limit than without delay
    assert tu.force_gain_limit(0.01, 0.02, delay=1) < tu.force_gain_limit(0.01, 0.02)


@pytest.mark.parametrize("d", [1, 2])
def test_multirate_delay_equals_single_rate_delay(d):
    # one camera sampled every tick (N = 1), no lag, d ticks of computation delay:
    # e_{k+1} = e_k − λ T M e_{k−d}
    rng = np.random.default_rng(2)
    M = np.eye(6) + 0.2 * rng.standard_normal((6, 6))
    sched = tu.Schedule(1, 0.08, {"cam": 0})
    loop = tu.MultirateLoop({"cam": M[None]}, {"cam": 1.0}, sched, 0.0, delay=d)
    rho_m = loop.radius(3.0)[0]
    rho_s = tu.single_rate_radius(np.linalg.eigvals(M), 3.0, 0.08, d).max()
    assert rho_m == pytest.approx(rho_s, abs=1e-9)
