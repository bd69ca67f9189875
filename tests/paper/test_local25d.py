"""The local Jacobians a study samples for 2.5-D cameras (toolkit.paper.local25d).

References: Euler's identity for the degree-one homogeneous task near the goal, g(ξ) = J(ξ) ξ, with g the
one-sided derivative of the numeric pipeline (toolkit.analysis.directional); central finite differences of
the numeric pipeline (pixels → DLT → decomposition → law) at the displaced pose; and, with exact intrinsics,
the closed form M = Ŵ⁻¹ L̂⁻¹(d̂*, s*) L(d*, s*) W of eq. 18.
"""

from __future__ import annotations

import numpy as np
import pytest

import toolkit as tf
from toolkit.analysis.directional import directional_function
from toolkit.errors import InputError
from toolkit.models.geometry import angvec2r, homogeneous
from toolkit.paper.local25d import LOCAL_DIRECTIONS, LOCAL_STEP, camera_local_jacobians, rows_theta, sample_rows
from toolkit.spec.system_file import example_25d_system_path


@pytest.fixture(scope="module")
def system():
    return tf.load_system(example_25d_system_path())


def _fd_jacobian(cam, err, xi, h=LOCAL_STEP, step=1e-6):
    """Central differences of the numeric task along flange twists at the pose exp(h ξ) (4th order)."""
    base = np.asarray(homogeneous(angvec2r(h * xi[3:]), h * xi[:3]), float)

    def e(eta):
        X = base @ np.asarray(homogeneous(angvec2r(eta[3:]), eta[:3]), float)
        return cam.task_function_25d(err, cam.desired_in_current(err, X))

    J = np.empty((6, 6))
    for k in range(6):
        d = np.zeros(6)
        d[k] = step
        J[:, k] = (8 * (e(d) - e(-d)) - (e(2 * d) - e(-2 * d))) / (12 * step)
    return J


def test_rows_carry_theta_and_different_unit_directions(system):
    th = system.box.sample(4, seed=2)
    rows = sample_rows(system, th)
    assert rows.shape == (4 * LOCAL_DIRECTIONS, system.box.dim + 6)
    np.testing.assert_array_equal(rows_theta(system, rows)[::LOCAL_DIRECTIONS], th)
    np.testing.assert_allclose(np.linalg.norm(rows[:, system.box.dim:], axis=1), 1.0, atol=1e-12)
    assert len({tuple(np.round(r, 12)) for r in rows[:, system.box.dim:]}) == len(rows)
    two_d = tf.load_system()
    assert sample_rows(two_d, two_d.box.sample(4)).shape == (4, two_d.box.dim)
    with pytest.raises(InputError, match="rows"):
        system.evaluate(th)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_local_jacobian_is_the_derivative_of_the_numeric_pipeline(system, seed):
    rng = np.random.default_rng(seed)
    th = system.box.sample(4, seed=seed + 10)[seed]
    err = system.split(th)["left"]
    xi = rng.normal(size=6)
    xi /= np.linalg.norm(xi)
    J = camera_local_jacobians(system.cameras["left"], err, xi[None])[0]
    ref = _fd_jacobian(system.cameras["left"], err, xi)
    assert np.linalg.norm(J - ref) / np.linalg.norm(ref) < 1e-5


def test_euler_identity_g_equals_J_xi_near_the_goal(system):
    rows = sample_rows(system, system.box.sample(8, seed=4))
    M = system.evaluate(rows)
    dim = system.box.dim
    worst = 0.0
    for r in rows[::3]:
        g = directional_function(system, "cover", r[:dim], h=1e-7)
        i = int(np.where((rows == r).all(axis=1))[0][0])
        xi = r[dim:]
        worst = max(worst, np.linalg.norm(g(xi) - M["cover"][i] @ xi) / np.linalg.norm(g(xi)))
    assert worst < 10 * LOCAL_STEP          # O(h): the family is the limit h → 0


def test_eq18_exact_intrinsics_every_local_jacobian_is_M(system):
    err = {"handeye_yaw_deg": 3.0, "handeye_x_mm": -6.0, "depth_scale": 0.2}
    cam = system.cameras["right"]
    M = np.asarray(cam.M_25d(err), float)
    D = np.random.default_rng(5).normal(size=(4, 6))
    D /= np.linalg.norm(D, axis=1, keepdims=True)
    J = camera_local_jacobians(cam, err, D)
    assert max(np.linalg.norm(j - M) for j in J) / np.linalg.norm(M) < 10 * LOCAL_STEP
