"""Eq. (2): the twist transformation ``W`` of a rigidly attached sensor.

The velocity of the sensor frame is computed two ways:

1. by finite differences of the sensor frame's real motion — the end
   effector moves by ``exp(ξ_e t)`` (body twist ``ξ_e`` in the end-effector
   frame) and the sensor, rigidly attached with pose ``eTs``, follows; we
   differentiate the world positions of points fixed in the sensor frame
   and the sensor's rotation;
2. by ``W ξ_e`` with ``W = twist_transform(eTs)``.

Plus: CasADi SX, sympy (:func:`toolkit.paper.derivations.twist_transformation`)
and numbers agree, and the wrench map is ``Wᵀ`` (power is preserved).
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
import sympy as sp

from toolkit.models.geometry import pose, rot, skew, transl, twist_transform, wrench_transform
from toolkit.paper import derivations

DT = 1e-3
#: central-difference truncation bound |error| ≤ FD_K·dt² (‖ξ‖ ≤ 1, lever arms ≤ 0.8 m)
FD_K = 1.0
ULPS = 16 * np.finfo(float).eps


def _random_pose(rng, tmax=0.5):
    return pose(rng.uniform(-tmax, tmax, 3), rng.uniform(-np.pi, np.pi, 3))


def _random_twist(rng):
    xi = rng.normal(size=6)
    return xi * rng.uniform(0.1, 1.0) / np.linalg.norm(xi)


@pytest.fixture(scope="module")
def sympy_W():
    d = derivations.twist_transformation()
    s = d.symbols
    return d, sp.lambdify((s["roll"], s["pitch"], s["yaw"], *s["t"]), d.result, "numpy")


@pytest.mark.parametrize("trial", range(30))
def test_eq2_attached_point_velocity_two_ways(trial, rng, se3_exp):
    wTe0 = _random_pose(rng, 1.0)
    eTs = _random_pose(rng)
    xi_e = _random_twist(rng)
    W = twist_transform(eTs)
    v_s, w_s = np.split(W @ xi_e, 2)

    def wTs(t):
        return wTe0 @ se3_exp(xi_e, t) @ eTs

    Tp, T0, Tm = wTs(DT), wTs(0.0), wTs(-DT)
    sRw = rot(T0).T
    # way 1a: points fixed in the sensor frame
    for q in rng.uniform(-0.3, 0.3, (4, 3)):
        pp = rot(Tp) @ q + transl(Tp)
        pm = rot(Tm) @ q + transl(Tm)
        vel_fd = sRw @ (pp - pm) / (2 * DT)  # expressed in the sensor frame
        np.testing.assert_allclose(vel_fd, v_s + np.cross(w_s, q), rtol=0, atol=FD_K * DT**2)
    # way 1b: the sensor's body twist from its frame's motion
    Rdot = (rot(Tp) - rot(Tm)) / (2 * DT)
    Om = sRw @ Rdot
    np.testing.assert_allclose(Om, -Om.T, rtol=0, atol=FD_K * DT**2)
    w_fd = np.array([Om[2, 1], Om[0, 2], Om[1, 0]])
    v_fd = sRw @ (transl(Tp) - transl(Tm)) / (2 * DT)
    np.testing.assert_allclose(np.r_[v_fd, w_fd], W @ xi_e, rtol=0, atol=FD_K * DT**2)


def test_eq2_identity_and_composition(rng):
    """``W(I) = I`` and ``W(eTa · aTb) = W(aTb) W(eTa)`` (twists pass through frames in turn)."""
    np.testing.assert_allclose(twist_transform(np.eye(4)), np.eye(6), rtol=0, atol=0)
    for _ in range(20):
        eTa, aTb = _random_pose(rng), _random_pose(rng)
        np.testing.assert_allclose(twist_transform(eTa @ aTb), twist_transform(aTb) @ twist_transform(eTa), rtol=0, atol=ULPS * 10)


def test_eq2_casadi_sympy_and_numbers_agree(rng, sympy_W):
    d, Wfun = sympy_W
    assert d.steps["residual"] == sp.zeros(6, 6)
    xyz, rpy = ca.SX.sym("xyz", 3), ca.SX.sym("rpy", 3)
    F = ca.Function("twist_transform", [xyz, rpy], [twist_transform(pose(xyz, rpy))], ["xyz", "rpy"], ["W"])
    for _ in range(100):
        t = rng.uniform(-0.5, 0.5, 3)
        a = rng.uniform(-np.pi, np.pi, 3)
        W_num = twist_transform(pose(t, a))
        W_ca = np.asarray(F(t, a).full())
        W_sp = np.asarray(Wfun(*a, *t), float)
        np.testing.assert_allclose(W_ca, W_num, rtol=0, atol=ULPS)
        np.testing.assert_allclose(W_sp, W_num, rtol=0, atol=ULPS)


def test_wrench_transform_is_the_dual_of_the_twist_transform(rng):
    """``w_a = W(aTb)ᵀ w_b``, so ``w_aᵀ v_a = w_bᵀ v_b`` for ``v_b = W(aTb) v_a``."""
    for _ in range(20):
        aTb = _random_pose(rng)
        W = twist_transform(aTb)
        np.testing.assert_allclose(wrench_transform(aTb), W.T, rtol=0, atol=ULPS)
        v_a, w_b = rng.normal(size=6), rng.normal(size=6)
        assert abs((wrench_transform(aTb) @ w_b) @ v_a - w_b @ (W @ v_a)) <= 100 * ULPS


def test_skew_is_the_cross_product(rng):
    for _ in range(10):
        p, q = rng.normal(size=3), rng.normal(size=3)
        np.testing.assert_allclose(skew(p) @ q, np.cross(p, q), rtol=0, atol=ULPS * 10)
