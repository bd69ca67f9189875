"""Shared fixtures: seeded randomness, random camera subsystems, SE(3) exponential."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import expm

from toolkit.models.camera import Intrinsics
from toolkit.models.geometry import pose, skew
from toolkit.paper.subsystem import CameraSubsystem


def _twist_hat(xi: np.ndarray) -> np.ndarray:
    """4×4 matrix of the twist ``[v; ω]``: ``[[[ω]×, v], [0, 0]]``."""
    H = np.zeros((4, 4))
    H[:3, :3] = skew(np.asarray(xi[3:], float))
    H[:3, 3] = xi[:3]
    return H


@pytest.fixture
def se3_exp():
    """``se3_exp(xi, t)``: pose after moving for ``t`` [s] with constant body twist ``xi`` = [v; ω]."""

    def f(xi, t: float = 1.0) -> np.ndarray:
        return expm(_twist_hat(np.asarray(xi, float)) * t)

    return f


@pytest.fixture
def rng(request):
    """A generator seeded by the test's name (reproducible, independent per test)."""
    seed = sum(ord(c) * (i + 1) for i, c in enumerate(request.node.name)) % (2**32)
    return np.random.default_rng(seed)


def _random_camera(rng: np.random.Generator, n_points: int | None = None, depth="per-point",
                   max_cond: float = 1e3) -> CameraSubsystem:
    """A random, well-conditioned camera subsystem (≥ 4 non-coplanar points in front)."""
    for _ in range(1000):
        K = Intrinsics(fx=rng.uniform(500, 1500), fy=rng.uniform(500, 1500),
                       u0=rng.uniform(250, 450), v0=rng.uniform(200, 350), skew=rng.uniform(-2, 2))
        eTc = pose(rng.uniform(-0.3, 0.3, 3), rng.uniform(-np.pi, np.pi, 3))
        cTo = pose(np.r_[rng.uniform(-0.05, 0.05, 2), rng.uniform(0.4, 1.2)], rng.uniform(-0.4, 0.4, 3))
        p = int(n_points if n_points is not None else rng.integers(4, 9))
        P = rng.uniform(-0.12, 0.12, (p, 3))
        cam = CameraSubsystem("rand", K, eTc, cTo, P, depth=depth)
        Pc = cam.desired_points_camera()
        if np.any(Pc[:, 2] < 0.2) or np.any(np.abs(Pc[:, :2] / Pc[:, 2:3]) > 0.6):
            continue
        if np.linalg.cond(np.asarray(cam.matrices()["L_hat_star"])) > max_cond:
            continue
        return cam
    raise RuntimeError("could not draw a well-conditioned random camera")


@pytest.fixture
def make_camera():
    """Factory ``make_camera(rng, n_points=None, depth="per-point")``."""
    return _random_camera


def _random_camera_error(rng: np.random.Generator, scale: float = 1.0) -> dict[str, float]:
    """A random calibration error (file units) inside the default system's ranges × ``scale``."""
    return {
        "fx_scale": scale * rng.uniform(-0.1, 0.1),
        "fy_scale": scale * rng.uniform(-0.1, 0.1),
        "u0_px": scale * rng.uniform(-20, 20),
        "v0_px": scale * rng.uniform(-20, 20),
        "depth_scale": scale * rng.uniform(-0.3, 0.5),
        "handeye_x_mm": scale * rng.uniform(-10, 10),
        "handeye_y_mm": scale * rng.uniform(-10, 10),
        "handeye_z_mm": scale * rng.uniform(-10, 10),
        "handeye_roll_deg": scale * rng.uniform(-5, 5),
        "handeye_pitch_deg": scale * rng.uniform(-5, 5),
        "handeye_yaw_deg": scale * rng.uniform(-5, 5),
    }


@pytest.fixture
def camera_error():
    """Factory ``camera_error(rng, scale=1.0)`` → random calibration-error dict."""
    return _random_camera_error
