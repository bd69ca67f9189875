"""The 2.5-D camera law (eq. 18; Malis, Chaumette & Boudet 1999) as the simulated controller runs it.

Pixels of the TRUE camera read with the ESTIMATED intrinsics, the taught image, the estimated
distance d̂* to the target plane: at the goal ê = 0, and the central differences of ê at the goal
(the closed loop's M of eq. 12) are I with a perfect calibration and have the eigenvalues
{1 + depth_scale (×3), 1 (×3)} with only a depth error (an independent derivation: L̂ differs from L
by Z/Ẑ in its translation block only, eq. 18's block-triangular form).
"""

from __future__ import annotations

import numpy as np
import pytest

import toolkit as tf
from toolkit.models import inv_transform
from toolkit.paper import Camera25DLaw
from toolkit.spec.system_file import example_25d_system_path

#: central-difference step: the pipeline (DLT + decomposition from pixels) rounds at ≈ 3e-10 near the goal, where
#: the decomposition's singular values merge, and its curvature gives ≈ 1.4 h² (tests/models/test_features25d.py):
#: the error 3e-10/h + 1.4 h² is ≈ 1e-6 at its best step (the issue's "≈ 1e-6 at the goal")
DT = 5e-4
FD_TOL = 2e-6


@pytest.fixture(scope="module")
def system():
    return tf.load_system(example_25d_system_path())


def _law(cam, err):
    A = np.asarray(cam.true_intrinsic_matrix(err), float)
    Ahat_inv = np.linalg.inv(cam.intrinsics.matrix())
    n_star, d_star = cam.plane_star()
    d_hat = float(cam.estimated_depths(np.array([d_star]), err.get("depth_scale", 0.0))[0])

    def read(cP):
        h = (A @ (cP / cP[:, 2:3]).T).T
        return (Ahat_inv[:2, :2] @ h[:, :2].T + Ahat_inv[:2, 2:3]).T.reshape(-1)

    Pstar = cam.desired_points_camera()
    return Camera25DLaw.from_desired(read(Pstar), d_hat, n_star, cam.eTc), read


def _e(law, read, cam, eTc, xi, t):
    Pstar = cam.desired_points_camera()
    cTcstar = inv_transform(inv_transform(eTc) @ _exp(xi * t) @ eTc)
    Pc = (cTcstar[:3, :3] @ Pstar.T).T + cTcstar[:3, 3]
    return law.task(read(Pc))


def _exp(xi):
    from scipy.linalg import expm
    X = np.zeros((4, 4))
    v, w = xi[:3], xi[3:]
    X[:3, :3] = [[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]]
    X[:3, 3] = v
    return expm(X)


def _M(law, read, cam, eTc):
    cols = []
    for k in range(6):
        xi = np.eye(6)[k]
        cols.append((_e(law, read, cam, eTc, xi, DT) - _e(law, read, cam, eTc, xi, -DT)) / (2 * DT))
    return np.column_stack(cols)


@pytest.mark.parametrize("name", ["left", "right"])
def test_eq18_task_is_zero_at_the_goal_and_M_is_identity_when_calibrated(system, name):
    cam = system.cameras[name]
    law, read = _law(cam, {})
    np.testing.assert_allclose(law.task(law.s_star), 0.0, atol=1e-12)
    M = _M(law, read, cam, np.asarray(cam.eTc, float))
    np.testing.assert_allclose(M, np.eye(6), atol=FD_TOL)


@pytest.mark.parametrize("ds", [-0.3, 0.25, 0.5])
def test_eq18_depth_error_scales_the_translation_block_only(system, ds):
    cam = system.cameras["left"]
    law, read = _law(cam, {"depth_scale": ds})
    M = _M(law, read, cam, np.asarray(cam.eTc, float))
    ev = np.sort(np.linalg.eigvals(M).real)
    np.testing.assert_allclose(ev, np.sort([1.0 + ds] * 3 + [1.0] * 3), atol=1e-5)


def test_eq18_calibration_error_keeps_the_goal_and_a_positive_local_loop(system, rng):
    # teaching by showing: ê = 0 at the goal for any intrinsic error; a ±10 % focal and ±20 px error keeps
    # the measured loop's M positive at the goal (min Re eig > 0)
    cam = system.cameras["right"]
    err = {"fx_scale": 0.08, "fy_scale": -0.06, "u0_px": 15.0, "v0_px": -12.0, "depth_scale": 0.2}
    law, read = _law(cam, err)
    np.testing.assert_allclose(_e(law, read, cam, np.asarray(cam.true_eTc(err), float), np.ones(6), 0.0), 0.0,
                               atol=1e-12)
    M = _M(law, read, cam, np.asarray(cam.true_eTc(err), float))
    assert np.linalg.eigvals(M).real.min() > 0.5


def test_the_point_feature_matrices_refuse_25d_cameras_with_one_line(system):
    with pytest.raises(tf.InputError, match=r"2\.5d.*do not apply to 2\.5-D features"):
        system.cameras["left"].matrices()


@pytest.mark.parametrize("name", ["left", "right"])
def test_eq18_analysis_task_is_the_controllers(system, name, rng):
    # one law: the analysis' task_function of a 2.5-D camera equals the controller's ê built as the simulation
    # teaches it, at random poses near the goal under a random calibration error
    cam = system.cameras[name]
    err = {"fx_scale": rng.uniform(-0.1, 0.1), "fy_scale": rng.uniform(-0.1, 0.1), "u0_px": rng.uniform(-20, 20),
           "v0_px": rng.uniform(-20, 20), "depth_scale": rng.uniform(-0.3, 0.5), "handeye_yaw_deg": rng.uniform(-5, 5)}
    law, read = _law(cam, err)
    eTc = np.asarray(cam.true_eTc(err), float)
    for _ in range(3):
        xi = rng.normal(size=6)
        cTcstar = inv_transform(inv_transform(eTc) @ _exp(0.02 * xi / np.linalg.norm(xi)) @ eTc)
        Pc = (cTcstar[:3, :3] @ cam.desired_points_camera().T).T + cTcstar[:3, 3]
        np.testing.assert_allclose(cam.task_function(err, cTcstar), law.task(read(Pc)), atol=1e-12)
