"""Eq. 19–23 for 2.5-D cameras (toolkit.analysis.bias25d): ê_i = E_i e_i, E = Σκ_i²E_i/Σκ_i², b_e = ê − E e.

Independent checks: E_i maps the increments of the true task onto those of the estimated one (central
differences of both numeric pipelines along random flange twists); without calibration error E_i = I₆ and
b_e = 0 everywhere; at the goal E_i is the camera's M_i (eq. 18) and b_e = 0; b_e vanishes towards the goal
faster than ê (the paper: "at the convergence, E_i = I₆ and b_e = 0" — here E_i tends to M_i, which is I₆
only without error).
"""

import numpy as np
import pytest

import toolkit as tf
from toolkit.analysis.bias25d import task_bias, true_camera
from toolkit.errors import InputError
from toolkit.models.geometry import angvec2r, homogeneous, inv_transform
from toolkit.spec.system_file import example_25d_system_path

EXTRINSIC = {"left.handeye_yaw_deg": 3.0, "left.depth_scale": 0.3, "right.handeye_x_mm": 8.0, "right.depth_scale": -0.2}
INTRINSIC = {"left.fx_scale": 0.08, "left.u0_px": 10.0, "right.fy_scale": -0.05, "right.v0_px": -12.0}
P = np.array([0.02, -0.01, 0.03, 0.05, -0.03, 0.1])


@pytest.fixture(scope="module")
def system():
    return tf.load_system(example_25d_system_path())


def test_eq19_no_error_gives_identity_and_no_bias(system):
    r = task_bias(system, "cover", system.box.nominal(), P)
    assert r["E_minus_I"] < 1e-9 and np.abs(r["b_e"]).max() < 1e-12
    assert np.allclose(r["e"], r["e_hat"], atol=1e-12)


@pytest.mark.parametrize("errors", [EXTRINSIC, INTRINSIC])
def test_eq19_E_i_maps_the_true_task_increments(system, errors):
    th = system.errors_from_dict(errors)
    r = task_bias(system, "cover", th, P)
    errs = system.split(th)
    X = homogeneous(angvec2r(P[3:]), P[:3])
    rng = np.random.default_rng(3)
    h = 1e-6
    for n in ("left", "right"):
        c, err = system.cameras[n], errs[n]
        t = true_camera(system, n, err)
        eTc = np.asarray(c.true_eTc(err), float)

        def tasks(xi, c=c, t=t, err=err, eTc=eTc):
            cTcs = inv_transform(eTc) @ inv_transform(X @ homogeneous(angvec2r(xi[3:]), xi[:3])) @ eTc
            return t.task_function_25d({}, cTcs), c.task_function_25d(err, cTcs)

        for _ in range(3):
            xi = rng.normal(size=6)
            (ep, ehp), (em, ehm) = tasks(h * xi), tasks(-h * xi)
            de, deh = (ep - em) / (2 * h), (ehp - ehm) / (2 * h)
            assert np.abs(r["E_i"][n] @ de - deh).max() <= 1e-6 * np.abs(deh).max()


def test_eq22_at_the_goal_E_i_is_M_i_and_the_bias_is_zero(system):
    th = system.errors_from_dict(EXTRINSIC)
    r = task_bias(system, "cover", th, np.zeros(6))
    errs = system.split(th)
    for n in ("left", "right"):
        assert np.abs(r["E_i"][n] - system.cameras[n].M_25d(errs[n])).max() < 1e-12
    assert r["E_minus_I"] > 0.1                 # not I₆ under calibration error
    assert np.abs(r["b_e"]).max() == 0.0 and r["bias_ratio"] == 0.0


def test_eq23_bias_vanishes_faster_than_the_task_towards_the_goal(system):
    th = system.errors_from_dict(EXTRINSIC)
    ratios = [task_bias(system, "cover", th, s * P)["bias_ratio"] for s in (1.0, 0.1, 0.01)]
    assert ratios[0] > 0
    assert ratios[1] < 0.2 * ratios[0] and ratios[2] < 0.2 * ratios[1]      # ‖b_e‖/‖ê‖ = O(‖p‖)


def test_intrinsic_error_at_the_goal_has_no_E_i(system):
    with pytest.raises(InputError, match="no Jacobian at the goal"):
        task_bias(system, "cover", system.errors_from_dict(INTRINSIC), np.zeros(6))
