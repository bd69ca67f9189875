"""One control law for the analysis and the simulated controller (eq. 6, 10, 12).

For each interaction choice (``desired``: L̂*, ``current``: L̂(ŝ, ẑ), ``mean``),
one tick of the simulation's controller — pixels of the TRUE camera read with
the ESTIMATED intrinsics, the taught ŝ*, the estimated depths — gives the same
ê as the analysis' :meth:`CameraSubsystem.task_function`, and its central
differences at the goal give the analysis' ``M ξ`` (the closed loop of eq. 12).
"""

from __future__ import annotations

import numpy as np
import pytest

from sims.controller import CameraChannel, Controller
from toolkit.models import inv_transform
from toolkit.paper import INTERACTION_CHOICES, CameraLaw

DT = 1e-5
GAIN = 0.1


def _pixels(A: np.ndarray, cP: np.ndarray) -> np.ndarray:
    """True pixels (p, 2) of camera-frame points (p, 3)."""
    h = (A @ (cP / cP[:, 2:3]).T).T
    return h[:, :2]


def _controller(cam, err, choice):
    """The controller as the simulation builds it: taught ŝ*, ẑ* = estimated depths, eT̂c."""
    A = np.asarray(cam.true_intrinsic_matrix(err), float)
    Ahat_inv = np.linalg.inv(cam.intrinsics.matrix())
    Pstar = cam.desired_points_camera()
    uv_star = _pixels(A, Pstar)
    s_star = (Ahat_inv[:2, :2] @ uv_star.T + Ahat_inv[:2, 2:3]).T.reshape(-1)
    z_star_hat = cam.estimated_depths(Pstar[:, 2], err.get("depth_scale", 0.0))
    law = CameraLaw.from_desired(s_star, z_star_hat, cam.eTc, interaction=choice)
    ch = CameraChannel("c", Ahat_inv, law, uv_star)
    return Controller({"c": ch}, {}, {"c": 1.0}, gain=GAIN), A


def _tick(ctrl, cam, err, A, cTcstar) -> np.ndarray:
    """One vision tick at the true pose ``cTc*``: the controller's ê."""
    Pstar = cam.desired_points_camera()
    Pc = (cTcstar[:3, :3] @ Pstar.T).T + cTcstar[:3, 3]
    z_hat = cam.estimated_depths(Pc[:, 2], err.get("depth_scale", 0.0))
    ctrl.on_images({"c": (_pixels(A, Pc), True, z_hat)})
    return ctrl.state.tasks["c"]


@pytest.mark.parametrize("choice", INTERACTION_CHOICES)
@pytest.mark.parametrize("trial", range(4))
def test_eq6_controller_tick_equals_analysis_task_function(choice, trial, rng, make_camera, camera_error, se3_exp):
    cam = make_camera(rng)
    err = camera_error(rng, scale=0.5)
    ctrl, A = _controller(cam, err, choice)
    eTc = np.asarray(cam.true_eTc(err), float)
    xi = rng.normal(size=6)
    xi /= np.linalg.norm(xi)
    cTcstar = inv_transform(inv_transform(eTc) @ se3_exp(xi, 0.03) @ eTc)
    e_ctrl = _tick(ctrl, cam, err, A, cTcstar)
    e_an = np.asarray(cam.task_function(err, cTcstar, interaction=choice), float)
    scale = max(1.0, float(np.abs(e_an).max()))
    np.testing.assert_allclose(e_ctrl, e_an, rtol=0, atol=1e-9 * scale)
    # eq. 10: the tick's command is −λ ê through the one law
    np.testing.assert_allclose(ctrl.v_r, -GAIN * e_ctrl, rtol=0, atol=1e-15 * scale)


@pytest.mark.parametrize("choice", INTERACTION_CHOICES)
@pytest.mark.parametrize("trial", range(3))
def test_eq12_controller_linearisation_at_the_goal_is_the_analysis_M(choice, trial, rng, make_camera, camera_error, se3_exp):
    cam = make_camera(rng)
    err = camera_error(rng, scale=0.5)
    ctrl, A = _controller(cam, err, choice)
    eTc = np.asarray(cam.true_eTc(err), float)
    xi = rng.normal(size=6)
    xi /= np.linalg.norm(xi)

    def e_at(t):
        return _tick(ctrl, cam, err, A, inv_transform(inv_transform(eTc) @ se3_exp(xi, t) @ eTc)).copy()

    np.testing.assert_allclose(e_at(0.0), 0.0, rtol=0, atol=1e-12)
    de = (e_at(DT) - e_at(-DT)) / (2 * DT)
    M = np.asarray(cam.M(err, interaction=choice), float)
    np.testing.assert_allclose(de, M @ xi, rtol=0, atol=1e-5 * max(1.0, float(np.abs(M).max())))
