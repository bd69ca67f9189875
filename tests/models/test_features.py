"""Eq. (1), (16): the point interaction matrix.

* Against finite differences of the real projection: a static point seen by
  a camera that really moves (pose ``exp(ξ t)`` for a body twist ``ξ``), its
  projection recomputed at ``±dt``; central differences, error ``O(dt²)``.
* The three backends — CasADi SX (through a named ``casadi.Function``), the
  sympy derivation of :mod:`toolkit.paper.derivations` and plain numbers — agree
  to a few ulps.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
import sympy as sp

from toolkit.errors import InputError
from toolkit.models.camera import project
from toolkit.models.features import interaction_for_control, point_interaction_matrix, stacked_interaction_matrix
from toolkit.models.geometry import inv_transform, transform_point
from toolkit.paper import derivations

#: time step of the finite differences [s]
DT = 1e-3
#: central-difference truncation bound: |error| ≤ FD_K · dt² (twists ‖ξ‖ ≤ 1, depths ≥ 0.3 m, |x|,|y| ≤ 0.6)
FD_K = 50.0
#: agreement of exact algebra between backends (relative to the entry size)
ULPS = 8 * np.finfo(float).eps


@pytest.fixture(scope="module")
def sympy_L():
    d = derivations.point_interaction_matrix()
    s = d.symbols
    return sp.lambdify((s["x"], s["y"], s["Z"]), d.result, "numpy")


def _random_point_and_twist(rng):
    Z = rng.uniform(0.3, 3.0)
    x, y = rng.uniform(-0.6, 0.6, 2)
    xi = rng.normal(size=6)
    xi *= rng.uniform(0.1, 1.0) / np.linalg.norm(xi)
    return np.array([x * Z, y * Z, Z]), xi


def _projection_after(se3_exp, P0, xi, t):
    """Normalized image point of the static point ``P0`` after the camera moved by ``exp(ξ t)``."""
    c0Tc = se3_exp(xi, t)
    return np.asarray(project(transform_point(inv_transform(c0Tc), P0)))


@pytest.mark.parametrize("trial", range(50))
def test_eq16_interaction_matrix_matches_finite_differences_of_projection(trial, rng, se3_exp):
    P0, xi = _random_point_and_twist(rng)
    x, y = P0[:2] / P0[2]
    L = point_interaction_matrix(x, y, P0[2])
    sdot = {}
    for dt in (DT, DT / 2):
        sdot[dt] = (_projection_after(se3_exp, P0, xi, dt) - _projection_after(se3_exp, P0, xi, -dt)) / (2 * dt)
    err = {dt: np.abs(sdot[dt] - L @ xi).max() for dt in sdot}
    assert err[DT] <= FD_K * DT**2
    # the error is the O(dt²) truncation of a correct derivative: halving dt divides it by ≈ 4
    if err[DT] > 1e-10:
        assert 3.8 <= err[DT] / err[DT / 2] <= 4.2


def test_eq16_static_point_velocity_is_minus_v_minus_omega_cross_P(rng, se3_exp):
    """The motion model of the derivation: ``Ṗ = −v − ω × P`` under a real camera motion."""
    for _ in range(20):
        P0, xi = _random_point_and_twist(rng)
        Pp = transform_point(inv_transform(se3_exp(xi, DT)), P0)
        Pm = transform_point(inv_transform(se3_exp(xi, -DT)), P0)
        Pdot = (Pp - Pm) / (2 * DT)
        np.testing.assert_allclose(Pdot, -xi[:3] - np.cross(xi[3:], P0), rtol=0, atol=FD_K * DT**2)


def test_eq16_stacked_matrix_matches_finite_differences(rng, se3_exp):
    """The stack (§4.1.1, rows x1, y1, x2, y2, …) for p points under one camera motion."""
    p = 6
    pts = [_random_point_and_twist(rng)[0] for _ in range(p)]
    xi = rng.normal(size=6)
    xi /= np.linalg.norm(xi)
    L = stacked_interaction_matrix([P[0] / P[2] for P in pts], [P[1] / P[2] for P in pts], [P[2] for P in pts])
    sp_ = np.concatenate([_projection_after(se3_exp, P, xi, DT) for P in pts])
    sm = np.concatenate([_projection_after(se3_exp, P, xi, -DT) for P in pts])
    assert L.shape == (2 * p, 6)
    np.testing.assert_allclose((sp_ - sm) / (2 * DT), L @ xi, rtol=0, atol=FD_K * DT**2)


def test_eq16_casadi_sympy_and_numbers_agree(rng, sympy_L):
    xs, ys, Zs = ca.SX.sym("x"), ca.SX.sym("y"), ca.SX.sym("Z")
    F = ca.Function("point_interaction_matrix", [xs, ys, Zs], [point_interaction_matrix(xs, ys, Zs)], ["x", "y", "Z"], ["L"])
    for _ in range(200):
        x, y = rng.uniform(-1, 1, 2)
        Z = rng.uniform(0.1, 5.0)
        L_num = point_interaction_matrix(x, y, Z)
        L_ca = np.asarray(F(x, y, Z).full())
        L_sp = np.asarray(sympy_L(x, y, Z), float)
        scale = np.abs(L_num).max()
        np.testing.assert_allclose(L_ca, L_num, rtol=0, atol=ULPS * scale)
        np.testing.assert_allclose(L_sp, L_num, rtol=0, atol=ULPS * scale)


def test_eq16_sympy_derivation_is_the_closed_form_exactly():
    """The derived matrix (from Ṗ = −v − ω × P) equals the closed form of eq. (16) symbolically."""
    d = derivations.point_interaction_matrix()
    x, y, Z = d.symbols["x"], d.symbols["y"], d.symbols["Z"]
    closed = sp.Matrix([[-1 / Z, 0, x / Z, x * y, -(1 + x**2), y], [0, -1 / Z, y / Z, 1 + y**2, -x * y, -x]])
    assert (d.result - closed).applyfunc(sp.simplify) == sp.zeros(2, 6)
    assert "\\tag{16}" in d.latex


def test_interaction_choice_desired_current_mean():
    Ld, Lc = np.ones((2, 6)), 3 * np.ones((2, 6))
    assert interaction_for_control(Ld, Lc, "desired") is Ld
    assert interaction_for_control(Ld, Lc, "current") is Lc
    np.testing.assert_array_equal(interaction_for_control(Ld, Lc, "mean"), 2 * np.ones((2, 6)))
    with pytest.raises(InputError, match="desired"):
        interaction_for_control(Ld, Lc, "average")
