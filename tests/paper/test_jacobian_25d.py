"""The 2.5-D camera's M = ∂ê/∂ξ (eq. 18) by CasADi's derivative of its pipeline, against central differences
of the numeric pipeline the simulated controller runs (pixels → DLT → decomposition → features → law).

Away from the goal the measured task is differentiable for every calibration error (intrinsic ones too): the
derivative agrees with fourth-order central differences (step 1e-4) to ≤ 1.1e-10 relative (second-order
differences are limited by their own error, up to ≈ 1e-8 here). At the
goal the decomposition is not differentiable (H = I, three equal singular values); with exact intrinsics the
measured features are the true ones and M = Ŵ⁻¹ L̂⁻¹(d̂*, s*) L(d*, s*) W, checked against differences at
the goal (≈ 1e-6: the pipeline rounds at ≈ 3e-10 there, tests/paper/test_law_25d.py). The same machinery
gives the 2-D M = Ŵ⁻¹ L̂*⁺ D_A L W of eq. 17 for point features.
"""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np
import pytest

import toolkit as tf
from toolkit.errors import InputError
from toolkit.models import inv_transform
from toolkit.models.geometry import angvec2r, homogeneous, pose, r2thetau
from toolkit.models.homography import (
    decompose_homography,
    homography_dlt,
    measured_homography,
    middle_singular_value,
    select_solution,
    select_solution_expr,
)
from toolkit.spec.system_file import default_system_path, example_25d_system_path

#: fourth-order central differences away from the goal (rounding ≈ 1e-16/h of ‖ê‖, truncation ≈ h⁴) and the
#: agreement asked: measured ≤ 1.1e-10 relative over these 24 cases
H_AWAY, TOL_AWAY = 1e-4, 3e-10
#: at the goal (see tests/paper/test_law_25d.py: the pipeline rounds at ≈ 3e-10 there): measured ≤ 6.2e-7
H_GOAL, TOL_GOAL = 1e-4, 1.5e-6

ERRORS = [
    {},
    {"handeye_x_mm": 6.0, "handeye_yaw_deg": 3.0, "depth_scale": 0.3},
    {"fx_scale": 0.08, "fy_scale": -0.05, "u0_px": -15.0, "v0_px": 12.0, "handeye_roll_deg": -4.0},
    {"depth_scale": -0.25, "handeye_pitch_deg": 4.5, "handeye_z_mm": -8.0},
]


@pytest.fixture(scope="module")
def camera():
    return tf.load_system(example_25d_system_path()).cameras["left"]


def _random_camera(base, rng):
    """The example camera with a random hand-eye pose and a random tilted planar target in front of it."""
    eTc = pose(rng.uniform(-0.3, 0.3, 3), np.radians(rng.uniform(-20, 20, 3)))
    cTo = pose([rng.uniform(-0.05, 0.05), rng.uniform(-0.05, 0.05), rng.uniform(0.4, 0.8)],
               np.radians([rng.uniform(-30, 30), rng.uniform(-30, 30), rng.uniform(-90, 90)]))
    return dataclasses.replace(base, eTc=np.asarray(eTc, float), target_cTo=np.asarray(cTo, float))


def _physical(cam, cTcstar):
    """Every point in front of the current camera, which is on the target's side of the plane (det H > 0)."""
    n, d = cam.plane_star()
    Pc = (cTcstar[:3, :3] @ cam.desired_points_camera().T).T + cTcstar[:3, 3]
    return bool((Pc[:, 2] > 0.05).all() and np.linalg.det(cTcstar[:3, :3] + np.outer(cTcstar[:3, 3] / d, n)) > 0)


def _pose(cam, err, p):
    """cTc* of the flange displaced by p = (t [m], θu [rad]) from its desired pose."""
    eTc = np.asarray(cam.true_eTc(err), float)
    return inv_transform(eTc) @ inv_transform(homogeneous(angvec2r(p[3:]), p[:3])) @ eTc


def _central_differences(cam, err, cTcstar, h, order=2):
    """∂ê/∂ξ of the numeric pipeline (DLT from the exact points) by central differences along each axis
    (second or fourth order)."""
    eTc = np.asarray(cam.true_eTc(err), float)
    cTe = inv_transform(eTc)

    def e(xi):
        return cam.task_function_25d(err, cTe @ homogeneous(angvec2r(-xi[3:]), -xi[:3]) @ eTc @ cTcstar)

    J = np.zeros((6, 6))
    for k in range(6):
        u = np.zeros(6)
        u[k] = h
        if order == 2:
            J[:, k] = (e(u) - e(-u)) / (2 * h)
        else:
            J[:, k] = (-e(2 * u) + 8 * e(u) - 8 * e(-u) + e(-2 * u)) / (12 * h)
    return J


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("k_err", range(len(ERRORS)))
def test_eq18_M_matches_central_differences_away_from_goal(camera, seed, k_err):
    rng = np.random.default_rng(100 * seed + k_err)
    cam = camera if seed == 0 else _random_camera(camera, rng)
    err = ERRORS[k_err]
    p = np.r_[rng.uniform(-0.05, 0.05, 3), rng.uniform(-0.25, 0.25, 3)]
    cTcstar = _pose(cam, err, p)
    assert _physical(cam, cTcstar)
    M = cam.M_25d(err, cTcstar)
    F = _central_differences(cam, err, cTcstar, H_AWAY, order=4)
    assert np.abs(M - F).max() <= TOL_AWAY * np.abs(M).max()


@pytest.mark.parametrize("k_err", [0, 1, 3])
def test_eq18_M_at_goal_exact_intrinsics_matches_central_differences(camera, k_err):
    err = ERRORS[k_err]
    M = camera.M_25d(err)
    F = _central_differences(camera, err, np.eye(4), H_GOAL)
    assert np.abs(M - F).max() <= TOL_GOAL * np.abs(M).max()


def test_eq18_M_at_goal_perfect_calibration_is_identity(camera):
    assert np.allclose(camera.M_25d({}), np.eye(6), atol=1e-12)


def test_eq18_M_at_goal_with_intrinsic_error_refuses(camera):
    with pytest.raises(InputError, match="no Jacobian at the goal"):
        camera.M_25d({"fx_scale": 0.05})


def test_eq18_M_refuses_symbolic_errors(camera):
    with pytest.raises(InputError, match=r"no expression symbolic in the calibration errors"):
        camera.M_25d({"depth_scale": ca.SX.sym("d")})


def test_eq17_2d_M_from_the_same_machinery():
    """The AD of the 2-D task (desired L̂*) along a flange twist is eq. 17's Ŵ⁻¹ L̂*⁺ D_A L W at any pose."""
    cam = tf.load_system(default_system_path()).cameras["left"]
    err = {"fx_scale": 0.05, "u0_px": 10.0, "handeye_yaw_deg": 3.0, "depth_scale": 0.2}
    rng = np.random.default_rng(7)
    for _ in range(3):
        cTcstar = _pose(cam, err, np.r_[rng.uniform(-0.03, 0.03, 3), rng.uniform(-0.2, 0.2, 3)])
        J = cam.task_jacobian(err, cTcstar)
        M = np.asarray(cam.M(err, cTcstar), float)
        assert np.abs(J - M).max() <= 1e-11 * np.abs(M).max()


def test_measured_homography_equals_dlt_of_exact_points(camera):
    """The closed form G (R + t n*ᵀ/d*) G⁻¹, scaled, is the DLT of the exact points read with Â (eq. 18's input)."""
    rng = np.random.default_rng(3)
    for k_err in range(len(ERRORS)):
        err = ERRORS[k_err]
        law, read = camera.law_25d(err)
        cTcstar = _pose(camera, err, np.r_[rng.uniform(-0.05, 0.05, 3), rng.uniform(-0.2, 0.2, 3)])
        G = np.linalg.solve(camera.intrinsics.matrix(), np.asarray(camera.true_intrinsic_matrix(err), float))
        n, d = camera.plane_star()
        p_star = law.s_star.reshape(-1, 2)
        H = measured_homography(G, cTcstar[:3, :3], cTcstar[:3, 3], n, d, p_star)
        Pc = (cTcstar[:3, :3] @ camera.desired_points_camera().T).T + cTcstar[:3, 3]
        assert np.abs(H - homography_dlt(read(Pc).reshape(-1, 2), p_star)).max() < 1e-10


def test_symbolic_pieces_match_numeric():
    rng = np.random.default_rng(11)
    x = ca.SX.sym("x", 9)
    Hs = ca.reshape(x, 3, 3)
    f_sv = ca.Function("sv", [x], [middle_singular_value(Hs)])
    f_tu = ca.Function("tu", [x], [r2thetau(Hs)])
    for _ in range(5):
        A = rng.normal(size=(3, 3))
        assert abs(float(f_sv(A.reshape(-1, order="F"))) - np.linalg.svd(A, compute_uv=False)[1]) < 1e-12
        R = np.asarray(angvec2r(rng.uniform(-1.5, 1.5, 3)), float)
        assert np.abs(np.asarray(f_tu(R.reshape(-1, order="F"))).ravel() - r2thetau(R)).max() < 1e-12
    # near two (and three) equal singular values, where the trigonometric solution alone loses half the digits
    for gap in (1e-4, 1e-8, 1e-11, 0.0):
        U, _, Vt = np.linalg.svd(rng.normal(size=(3, 3)))
        for sv in ([1.3, 1.0, 1.0 + gap], [1.0 + gap, 1.0, 0.7], [1.0, 1.0, 1.0 + gap]):
            A = U @ np.diag(sv) @ Vt
            assert abs(float(f_sv(A.reshape(-1, order="F"))) - np.linalg.svd(A, compute_uv=False)[1]) < 1e-14
    R = np.asarray(angvec2r([1e-5, -2e-5, 3e-6]), float)       # the series branch near θ = 0
    assert np.abs(np.asarray(f_tu(R.reshape(-1, order="F"))).ravel() - r2thetau(R)).max() < 1e-15


def test_select_solution_expr_picks_the_numeric_choice(camera):
    law, _ = camera.law_25d({})
    p_star = law.s_star.reshape(-1, 2)
    n, d = camera.plane_star()
    x = ca.SX.sym("x", 9)
    Hs = ca.reshape(x, 3, 3)
    sol = select_solution_expr(decompose_homography(Hs), law.n_star, p_star)
    f = ca.Function("sel", [x], [sol.cRc_star, sol.n_star])
    rng = np.random.default_rng(5)
    for _ in range(8):
        cTcstar = _pose(camera, {}, np.r_[rng.uniform(-0.08, 0.08, 3), rng.uniform(-0.3, 0.3, 3)])
        H = measured_homography(np.eye(3), cTcstar[:3, :3], cTcstar[:3, 3], n, d, p_star)
        R, nn = f(H.reshape(-1, order="F"))
        ref = select_solution(decompose_homography(H), law.n_star, p_star)
        assert np.abs(np.asarray(R) - ref.cRc_star).max() < 1e-12
        assert np.abs(np.asarray(nn).ravel() - ref.n_star).max() < 1e-12
