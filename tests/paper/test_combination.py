"""Eq. (5), (9), (12)-(14): the block pseudo-inverse combination matrix.

``C = [κ_1 Ŵ_1⁻¹ L̂_1*⁺ … κ_N Ŵ_N⁻¹ L̂_N*⁺]`` (eq. 5) makes ``C L̂* Ŵ = Σ κ_i I = I``
(eq. 9) for any full-rank estimated Jacobians — checked here on random
systems (random intrinsics, hand-eye poses, targets of 4-8 non-coplanar
points, random calibration errors, random force sensors) built from the
subsystems' own ``L_hat_star`` / ``W_hat``.
"""

from __future__ import annotations

import numpy as np
import pytest

from toolkit.models.contact import ContactModel, ContactPoint
from toolkit.models.geometry import pose
from toolkit.paper.combination import block_jacobian, closed_loop_matrix, combination_matrix
from toolkit.paper.subsystem import ForceSubsystem

EPS = np.finfo(float).eps
#: ulps allowed per unit of condition number for products with a pseudo-inverse
ULPS_PER_COND = 16.0


def _random_force(rng) -> tuple[ForceSubsystem, np.ndarray]:
    """A random force sensor and its damping B (diagonal; the controller's parameter)."""
    eTf = pose(rng.uniform(-0.1, 0.1, 3), rng.uniform(-np.pi, np.pi, 3))
    B = np.r_[rng.uniform(100, 2000, 3), rng.uniform(1, 20, 3)]
    n = rng.normal(size=3)
    contact = ContactModel("point", (ContactPoint((0.0, 0.0, 0.0), tuple(n / np.linalg.norm(n)), 1e5),))
    return ForceSubsystem("f", eTf, contact), B


@pytest.mark.parametrize("trial", range(20))
def test_eq9_combination_times_estimated_jacobian_is_identity(trial, rng, make_camera, camera_error):
    n_cam = int(rng.integers(1, 4))
    cams = [make_camera(rng) for _ in range(n_cam)]
    forces = [_random_force(rng) for _ in range(int(rng.integers(0, 2)))]
    kappa = rng.dirichlet(np.ones(n_cam + len(forces)))
    W_hats, L_hats, conds = [], [], []
    for c in cams:
        m = c.matrices(camera_error(rng))
        W_hats.append(np.asarray(m["W_hat"]))
        L_hats.append(np.asarray(m["L_hat_star"]))
        conds.append(np.linalg.cond(L_hats[-1]) * np.linalg.cond(W_hats[-1]))
    for f, B in forces:
        m = f.matrices(None, B)
        W_hats.append(np.asarray(m["W_hat"]))
        L_hats.append(np.asarray(m["B"]))  # the force subsystem's "L̂" is B, so C_f = Ŵ_f⁻¹ B⁻¹ (eq. 26)
        conds.append(np.linalg.cond(L_hats[-1]) * np.linalg.cond(W_hats[-1]))
    C = combination_matrix(kappa, W_hats, L_hats)
    LW_hat = block_jacobian(L_hats, W_hats)
    n = sum(L.shape[0] for L in L_hats)
    assert C.shape == (6, n) and LW_hat.shape == (n, 6)
    tol = ULPS_PER_COND * EPS * max(conds)
    np.testing.assert_allclose(C @ LW_hat, np.eye(6), rtol=0, atol=tol)


@pytest.mark.parametrize("trial", range(5))
def test_eq9_closed_loop_is_identity_without_calibration_error(trial, rng, make_camera):
    """At zero error ``L W = L̂* Ŵ``, so ``Σ κ_i M_i = I`` (eq. 12-14 reduce to eq. 9)."""
    cams = [make_camera(rng) for _ in range(3)]
    kappa = rng.dirichlet(np.ones(3))
    Ms = [np.asarray(c.M(None)) for c in cams]
    conds = [np.linalg.cond(np.asarray(c.matrices()["L_hat_star"])) * np.linalg.cond(np.asarray(c.matrices()["W_hat"])) ** 2 for c in cams]
    tol = ULPS_PER_COND * EPS * max(conds)
    for M in Ms:
        np.testing.assert_allclose(M, np.eye(6), rtol=0, atol=tol)
    np.testing.assert_allclose(closed_loop_matrix(list(kappa), Ms), np.eye(6), rtol=0, atol=tol)


def test_eq14_closed_loop_equals_C_times_true_jacobian(rng, make_camera, camera_error):
    """``(L̂*Ŵ)♯ L W = Σ κ_i Ŵ_i⁻¹ L̂_i*⁺ L_i W_i`` (eq. 12 vs eq. 14) under calibration error."""
    cams = [make_camera(rng) for _ in range(2)]
    kappa = rng.dirichlet(np.ones(2))
    errs = [camera_error(rng) for _ in cams]
    ms = [c.matrices(e) for c, e in zip(cams, errs)]
    C = combination_matrix(kappa, [m["W_hat"] for m in ms], [m["L_hat_star"] for m in ms])
    LW = block_jacobian([m["L_true"] for m in ms], [m["W"] for m in ms])
    lhs = C @ LW
    rhs = closed_loop_matrix(list(kappa), [np.asarray(m["M"]) for m in ms])
    conds = [np.linalg.cond(np.asarray(m["L_hat_star"])) * np.linalg.cond(np.asarray(m["W_hat"])) ** 2 for m in ms]
    np.testing.assert_allclose(lhs, rhs, rtol=0, atol=ULPS_PER_COND * EPS * max(conds) * np.abs(rhs).max())
