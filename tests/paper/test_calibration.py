"""The camera calibration-error model (eq. 15, 17) against brute force.

``docs/calibration-errors.md`` states the model. Here the world is simulated
directly, without the model's formulas: the TRUE camera (true hand-eye
``eTc = eT̂c δT``) is moved by a small end-effector motion ``exp(v t)``, the
target points are projected with the TRUE intrinsics ``A`` and read back
into normalized coordinates with the ESTIMATED ``Â`` (a 3×3 solve and a
dehomogenization); central differences of these readings give the true
sensitivity ``∂ŝ/∂r``, which must equal ``D_A L(s, z) W``
(``matrices(err)["L_true"] @ matrices(err)["W"]``). Then
``M = Ŵ⁻¹ L̂*⁺ (D_A L) W`` must equal ``Ŵ⁻¹ L̂*⁺ J_bruteforce``.
"""

from __future__ import annotations

import numpy as np
import pytest

from toolkit.models.geometry import inv_transform, pose

DT = 1e-4
#: central-difference truncation bound |error| ≤ FD_K·dt² for unit end-effector twists
#: (hand-eye lever arms ≤ 0.3 m, depths ≥ 0.2 m, |x|,|y| ≤ 0.6; worst measured over 300 random
#: systems: 16.5)
FD_K = 50.0


def _read(A: np.ndarray, Ahat: np.ndarray, cP: np.ndarray) -> np.ndarray:
    """Brute force: project ``cP`` (p×3, true camera frame) with ``A``, read pixels with ``Â``."""
    xy1 = cP / cP[:, 2:3]
    pix = A @ xy1.T                      # homogeneous pixels (third row = 1)
    sh = np.linalg.solve(Ahat, pix)      # Â⁻¹ A (x, y, 1)
    return (sh[:2] / sh[2]).T.reshape(-1)  # [x̂1, ŷ1, x̂2, ŷ2, …]


def _world(cam, err, cTcstar):
    """The true quantities the brute force needs (from the subsystem's truth accessors)."""
    A = np.asarray(cam.true_intrinsic_matrix(err), float)
    Ahat = cam.intrinsics.matrix()
    eTc = np.asarray(cam.true_eTc(err), float)
    Pstar = cam.desired_points_camera()
    T = np.eye(4) if cTcstar is None else cTcstar
    P = (T[:3, :3] @ Pstar.T).T + T[:3, 3]  # points in the current true camera frame
    return A, Ahat, eTc, P


def _s_hat_after(se3_exp, A, Ahat, eTc, P, v, t):
    """ŝ after the end effector moved by ``exp(v t)`` with the camera rigidly attached by the true ``eTc``."""
    c0Tct = inv_transform(eTc) @ se3_exp(v, t) @ eTc
    ctTc0 = inv_transform(c0Tct)
    Pt = (ctTc0[:3, :3] @ P.T).T + ctTc0[:3, 3]
    return _read(A, Ahat, Pt)


def _bruteforce_jacobian(se3_exp, A, Ahat, eTc, P):
    cols = []
    for k in range(6):
        v = np.zeros(6)
        v[k] = 1.0
        cols.append((_s_hat_after(se3_exp, A, Ahat, eTc, P, v, DT) - _s_hat_after(se3_exp, A, Ahat, eTc, P, v, -DT)) / (2 * DT))
    return np.column_stack(cols)


def _small_pose(rng):
    return pose(rng.uniform(-0.02, 0.02, 3), rng.uniform(-0.05, 0.05, 3))


CASES = [
    ("per-point", "desired", False),
    ("per-point", "desired", True),
    ("constant", "desired", False),
    ("per-point", "current", True),
    ("constant", "mean", True),
]


@pytest.mark.parametrize("depth,interaction,displaced", CASES)
@pytest.mark.parametrize("trial", range(6))
def test_eq17_true_sensitivity_is_DA_L_W_against_bruteforce(trial, depth, interaction, displaced, rng, make_camera, camera_error, se3_exp):
    d = "per-point" if depth == "per-point" else float(rng.uniform(0.4, 1.2))
    cam = make_camera(rng, depth=d)
    err = camera_error(rng)
    cTcstar = _small_pose(rng) if displaced else None
    m = cam.matrices(err, cTcstar, interaction)
    A, Ahat, eTc, P = _world(cam, err, cTcstar)
    assert np.all(P[:, 2] > 0)

    # the readings themselves: ŝ at the pose and ŝ* at the desired pose (teaching by showing)
    np.testing.assert_allclose(np.asarray(m["s_hat"]).reshape(-1), _read(A, Ahat, P), rtol=0, atol=1e-13)
    np.testing.assert_allclose(np.asarray(m["s_hat_star"]).reshape(-1), _read(A, Ahat, cam.desired_points_camera()), rtol=0, atol=1e-13)

    # ∂ŝ/∂r along a random end-effector twist
    v = rng.normal(size=6)
    v /= np.linalg.norm(v)
    fd = (_s_hat_after(se3_exp, A, Ahat, eTc, P, v, DT) - _s_hat_after(se3_exp, A, Ahat, eTc, P, v, -DT)) / (2 * DT)
    model = np.asarray(m["L_true"]) @ np.asarray(m["W"]) @ v
    np.testing.assert_allclose(fd, model, rtol=0, atol=FD_K * DT**2)

    # the whole Jacobian and M = Ŵ⁻¹ L̂⁺ (D_A L) W from it (eq. 15/17)
    J = _bruteforce_jacobian(se3_exp, A, Ahat, eTc, P)
    J_model = np.asarray(m["L_true"]) @ np.asarray(m["W"])
    np.testing.assert_allclose(J, J_model, rtol=0, atol=FD_K * DT**2)
    G = np.linalg.inv(np.asarray(m["W_hat"])) @ np.linalg.pinv(np.asarray(m["L_hat"]))
    M_bf = G @ J
    tol = FD_K * DT**2 * np.linalg.norm(G, np.inf)
    np.testing.assert_allclose(np.asarray(m["M"]), M_bf, rtol=0, atol=tol)


def test_eq17_M_is_identity_without_error_and_not_with_error(rng, make_camera, camera_error, se3_exp):
    """Brute-force M is I at zero error (eq. 9) and differs from I under a calibration error."""
    cam = make_camera(rng)
    for err, expect_identity in ((None, True), (camera_error(rng), False)):
        m = cam.matrices(err)
        A, Ahat, eTc, P = _world(cam, err, None)
        G = np.linalg.inv(np.asarray(m["W_hat"])) @ np.linalg.pinv(np.asarray(m["L_hat_star"]))
        M_bf = G @ _bruteforce_jacobian(se3_exp, A, Ahat, eTc, P)
        dev = np.abs(M_bf - np.eye(6)).max()
        tol = FD_K * DT**2 * np.linalg.norm(G, np.inf)
        if expect_identity:
            assert dev <= tol
        else:
            assert dev >= 100 * tol


def test_calibration_error_truth_accessors_follow_the_documented_model(rng, make_camera):
    """True A from scales/offsets, true hand-eye eTc = eT̂c·δT with δT = pose(δxyz, Rz Ry Rx)."""
    cam = make_camera(rng)
    err = {"fx_scale": 0.05, "fy_scale": -0.02, "u0_px": 7.0, "v0_px": -3.0,
           "handeye_x_mm": 4.0, "handeye_y_mm": -2.0, "handeye_z_mm": 9.0,
           "handeye_roll_deg": 1.0, "handeye_pitch_deg": -2.0, "handeye_yaw_deg": 3.0}
    K = cam.intrinsics
    A = np.asarray(cam.true_intrinsic_matrix(err))
    np.testing.assert_allclose(A, [[K.fx * 1.05, K.skew, K.u0 + 7.0], [0, K.fy * 0.98, K.v0 - 3.0], [0, 0, 1]], rtol=0, atol=1e-12)
    r, p, y = np.deg2rad([1.0, -2.0, 3.0])
    Rx = np.array([[1, 0, 0], [0, np.cos(r), -np.sin(r)], [0, np.sin(r), np.cos(r)]])
    Ry = np.array([[np.cos(p), 0, np.sin(p)], [0, 1, 0], [-np.sin(p), 0, np.cos(p)]])
    Rz = np.array([[np.cos(y), -np.sin(y), 0], [np.sin(y), np.cos(y), 0], [0, 0, 1]])
    dT = np.eye(4)
    dT[:3, :3] = Rz @ Ry @ Rx
    dT[:3, 3] = [0.004, -0.002, 0.009]
    np.testing.assert_allclose(np.asarray(cam.true_eTc(err)), cam.eTc @ dT, rtol=0, atol=1e-12)
    # estimated depths: ẑ* = (1 + depth_scale) z* per point
    m0 = cam.matrices(None)
    m1 = cam.matrices({"depth_scale": 0.25})
    Lt0, Lt1 = np.asarray(m0["L_hat_star"]), np.asarray(m1["L_hat_star"])
    np.testing.assert_allclose(Lt1[:, :3], Lt0[:, :3] / 1.25, rtol=1e-12, atol=0)
    np.testing.assert_allclose(Lt1[:, 3:], Lt0[:, 3:], rtol=0, atol=0)


@pytest.mark.parametrize("trial", range(5))
def test_eq12_task_function_linearization_is_M(trial, rng, make_camera, camera_error, se3_exp):
    """Near the desired pose ``ê ≈ M ξ t`` when the end effector is displaced by ``exp(ξ t)``:
    central differences of ``task_function`` (the controller's ê, eq. 6) at the brute-force pose
    ``cTc* = (eTc⁻¹ exp(ξ t) eTc)⁻¹`` (true hand-eye) give ``M ξ`` (the closed loop of eq. 12)."""
    cam = make_camera(rng)
    err = camera_error(rng)
    eTc = np.asarray(cam.true_eTc(err), float)
    xi = rng.normal(size=6)
    xi /= np.linalg.norm(xi)

    def e_at(t):
        cstarTc = inv_transform(eTc) @ se3_exp(xi, t) @ eTc
        return np.asarray(cam.task_function(err, inv_transform(cstarTc)), float)

    np.testing.assert_allclose(e_at(0.0), 0.0, rtol=0, atol=1e-12)
    de = (e_at(DT) - e_at(-DT)) / (2 * DT)
    m = cam.matrices(err)
    G = np.linalg.inv(np.asarray(m["W_hat"])) @ np.linalg.pinv(np.asarray(m["L_hat_star"]))
    np.testing.assert_allclose(de, np.asarray(m["M"]) @ xi, rtol=0, atol=FD_K * DT**2 * np.linalg.norm(G, np.inf))


@pytest.mark.parametrize("seed", [-1, 1.5, True])
def test_sampling_refuses_a_seed_that_is_not_an_integer_at_least_0(seed):
    """numpy's and scipy's generators take seeds ≥ 0: the box says so in one line instead of numpy's ValueError."""
    import re

    from toolkit.errors import InputError
    from toolkit.spec import load_system

    box = load_system().box
    with pytest.raises(InputError, match=f"^{re.escape(f'seed must be an integer ≥ 0, got {seed!r}')}$"):
        box.sample(4, seed=seed)
    assert box.sample(4, seed=0).shape == (4, box.dim)


def test_a_scaled_box_stops_relative_errors_at_minus_99_9_percent():
    # ×4 of the default depth_scale [−0.3, 0.5] would be −1.2: a negative depth; the scaled box stops at −0.999
    from toolkit.paper.calibration import PHYSICAL_SCALE_MIN
    from toolkit.spec.system_file import load_system

    box = load_system().box
    big = box.scaled(4.0)
    for p, q in zip(box.params, big.params, strict=True):
        if p.name.endswith("_scale"):
            assert q.lo == max(4.0 * p.lo, PHYSICAL_SCALE_MIN) and q.hi == max(4.0 * p.hi, PHYSICAL_SCALE_MIN)
        else:
            assert (q.lo, q.hi) == (4.0 * p.lo, 4.0 * p.hi)
    assert any(q.lo == PHYSICAL_SCALE_MIN for q in big.params)     # the default has such a bound
