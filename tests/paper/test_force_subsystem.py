"""Force subsystem (eq. 24-27) and its combination with vision (eq. 14).

* Eq. (27): ``B⁻¹ ∂τ/∂r = (k/b) n nᵀ`` is positive *semi*-definite of rank 1,
  eigenvalues ``{k/b, 0, 0}`` — numbers, the ForceSubsystem, the sympy
  derivation and CasADi agree; ``classify`` says "semidefinite", rank 1.
* Summed with a vision subsystem (κ = 0.5/0.5) the closed loop is definite.
* Multi-point contact: ``K = Σ k_j G_j n_j n_jᵀ G_jᵀ`` is symmetric PSD and
  equals the Hessian of the elastic energy (sympy) and finite differences of
  the wrench of really displaced contact points.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
import sympy as sp

from toolkit.models.contact import (
    ContactModel,
    ContactPoint,
    damping_matrix,
    multipoint_contact_stiffness,
    point_contact_stiffness,
)
from toolkit.models.geometry import angvec2r, inv_transform, pose, rotx, roty
from toolkit.paper import derivations
from toolkit.paper.combination import closed_loop_matrix
from toolkit.paper.positivity import classify, lambda_min_sym
from toolkit.paper.subsystem import ForceSubsystem
from toolkit.spec.system_file import load_system

EPS = np.finfo(float).eps
ULPS = 16 * EPS
#: finite-difference step of the contact displacement [m, rad]
H = 1e-5
#: |error| ≤ FD_K·h²·max k (measured worst over 500 random contacts: 0.12)
FD_K = 1.0


def _unit(rng, n=3):
    u = rng.normal(size=n)
    return u / np.linalg.norm(u)


@pytest.fixture(scope="module")
def sympy_force():
    d = derivations.force_condition()
    s = d.symbols
    return d, sp.lambdify((s["k"], s["b"], *s["n"]), d.result, "numpy")


# -- eq. (27): the point contact ------------------------------------------------
@pytest.mark.parametrize("trial", range(20))
def test_eq27_point_contact_is_psd_rank1_with_eigenvalues_k_over_b(trial, rng, sympy_force):
    _, Mfun = sympy_force
    k, b = 10 ** rng.uniform(3, 6), 10 ** rng.uniform(1, 3.5)
    n = _unit(rng)
    K6 = point_contact_stiffness(k, n)
    M = np.linalg.inv(damping_matrix(np.full(6, b))) @ K6
    # the 3×3 linear block is (k/b) n nᵀ (eq. 27), = the sympy derivation
    np.testing.assert_allclose(M[:3, :3], (k / b) * np.outer(n, n), rtol=0, atol=ULPS * k / b)
    np.testing.assert_allclose(M[:3, :3], np.asarray(Mfun(k, b, *n), float), rtol=0, atol=ULPS * k / b)
    np.testing.assert_array_equal(M[3:, :], 0.0)
    np.testing.assert_array_equal(M[:, 3:], 0.0)
    ev = np.linalg.eigvalsh(M[:3, :3])
    np.testing.assert_allclose(ev, [0.0, 0.0, k / b], rtol=0, atol=ULPS * k / b)
    for A in (M[:3, :3], M):
        v = classify(A)
        assert v.definiteness == "semidefinite"
        assert v.rank == 1
        assert v.lambda_min_sym >= -ULPS * k / b
    # not "> 0" in the strict sense: any x ⊥ n is in the kernel
    x = np.cross(n, _unit(rng))
    assert abs(x @ M[:3, :3] @ x) <= ULPS * k / b * (x @ x)


def test_eq27_sympy_eigenvalues_and_rank():
    d = derivations.force_condition()
    k, b = d.symbols["k"], d.symbols["b"]
    assert d.steps["eigenvalues"] == {k / b: 1, sp.Integer(0): 2}
    assert d.steps["rank"] == 1
    nx, ny, nz = d.symbols["n"]
    x = sp.symbols("x_1 x_2 x_3", real=True)
    assert sp.simplify(d.steps["quadratic_form"] - k / b * (nx * x[0] + ny * x[1] + nz * x[2]) ** 2) == 0
    assert "\\tag{27}" in d.latex


def test_eq27_casadi_and_numbers_agree(rng):
    ks, ns = ca.SX.sym("k"), ca.SX.sym("n", 3)
    F = ca.Function("point_contact_stiffness", [ks, ns], [point_contact_stiffness(ks, ns)], ["k", "n"], ["K"])
    for _ in range(50):
        k, n = 10 ** rng.uniform(3, 6), _unit(rng)
        np.testing.assert_allclose(np.asarray(F(k, n).full()), point_contact_stiffness(k, n), rtol=0, atol=ULPS * k)


def test_eq27_default_wrist_subsystem_at_nominal():
    """The shipped default's wrist: k = 2e5 N/m, b = 500 N·s/m, n = z → M_f = diag(0, 0, 400, 0, 0, 0) s⁻¹."""
    s = load_system()
    f = s.force_sensors["wrist"]
    M = np.asarray(f.M(None, s.law.damping["wrist"]))
    k, b = f.contact.points[0].stiffness, s.law.damping["wrist"][0]
    expected = np.zeros((6, 6))
    expected[:3, :3] = k / b * np.outer(f.contact.points[0].normal, f.contact.points[0].normal)
    np.testing.assert_allclose(M, expected, rtol=0, atol=ULPS * k / b)
    v = classify(M)
    assert (v.definiteness, v.rank) == ("semidefinite", 1)


# -- eq. (14): force + vision ----------------------------------------------------
def test_eq14_vision_plus_point_contact_is_definite_default_system():
    """``insertion`` = 0.5·M_right + 0.5·M_wrist at θ = 0: definite although M_wrist has rank 1."""
    s = load_system()
    Ms = s.matrices(s.box.nominal())
    vf = classify(np.asarray(Ms["wrist"]))
    vs = classify(np.asarray(Ms["insertion"]))
    assert (vf.definiteness, vf.rank) == ("semidefinite", 1)
    assert vs.definiteness == "definite" and vs.rank == 6
    # M_right = I and M_wrist ⪰ 0, so λ_min(sum) ≥ 0.5 (Weyl)
    assert vs.lambda_min_sym >= 0.5 - 1e-9


#: margin of the vision subsystem's condition used below (never test strict positivity)
MARGIN = 0.05


@pytest.mark.parametrize("trial", range(10))
def test_eq14_vision_plus_point_contact_is_definite(trial, rng, make_camera, camera_error):
    """κ = 0.5/0.5: a camera with ``λ_min(sym M_c) ≥ margin`` plus the rank-1 PSD point contact
    (eq. 27) gives ``λ_min ≥ 0.5·margin`` (Weyl), i.e. definite, though M_f alone is only semidefinite."""
    cam = make_camera(rng)
    Mc = np.asarray(cam.M(camera_error(rng, scale=0.2)))
    lm_c = float(lambda_min_sym(Mc))
    assert lm_c >= MARGIN  # small calibration errors: the camera subsystem satisfies eq. (17)
    b = 10 ** rng.uniform(2, 3)
    f = ForceSubsystem("f", np.eye(4), ContactModel("point", (ContactPoint((0.0, 0.0, 0.0), tuple(_unit(rng)), 10 ** rng.uniform(4, 6)),)))
    Mf = np.asarray(f.M(None, np.r_[np.full(3, b), np.full(3, 5.0)]))
    assert classify(Mf).definiteness == "semidefinite" and classify(Mf).rank == 1
    Msum = closed_loop_matrix([0.5, 0.5], [Mc, Mf])
    v = classify(Msum)
    assert v.definiteness == "definite"
    assert v.lambda_min_sym >= 0.5 * MARGIN


@pytest.mark.parametrize("trial", range(10))
def test_eq14_weyl_bound_for_vision_plus_multipoint_force(trial, rng, make_camera, camera_error):
    """``λ_min(sym(κ_c M_c + κ_f M_f)) ≥ κ_c λ_min(sym M_c) + κ_f λ_min(sym M_f)`` for any weights."""
    cam = make_camera(rng)
    Mc = np.asarray(cam.M(camera_error(rng, scale=0.3)))
    pts = tuple(ContactPoint(tuple(rng.uniform(-0.05, 0.05, 3)), tuple(_unit(rng)), 10 ** rng.uniform(4, 6)) for _ in range(3))
    f = ForceSubsystem("f", np.eye(4), ContactModel("multi-point", pts))
    Mf = np.asarray(f.M(None, np.r_[np.full(3, 500.0), np.full(3, 5.0)]))
    kc = float(rng.uniform(0.1, 0.9))
    Msum = closed_loop_matrix([kc, 1 - kc], [Mc, Mf])
    bound = kc * float(lambda_min_sym(Mc)) + (1 - kc) * float(lambda_min_sym(Mf))
    assert float(lambda_min_sym(Msum)) >= bound - 1e3 * EPS * np.abs(Msum).max()


# -- multi-point contact -----------------------------------------------------------
def _random_contact(rng, J):
    ks = list(10 ** rng.uniform(4, 6, J))
    ns = [_unit(rng) for _ in range(J)]
    ps = [rng.uniform(-0.1, 0.1, 3) for _ in range(J)]
    return ks, ns, ps


def _wrench_of_displaced_contact(ks, ns, ps, r):
    """Wrench [f; τ] in the displaced sensor frame for a finite rigid displacement r = [δp; δθ].

    Each point moves to ``R p_j + δp`` (``R = exp([δθ]×)``), penetrates by
    ``d_j = n_jᵀ(R p_j + δp − p_j)`` along its (fixed, world) normal, pushes with
    ``f_j = k_j d_j n_j``; forces and moment arms are expressed in the moved frame.
    """
    R = angvec2r(r[3:])
    F = np.zeros(3)
    T = np.zeros(3)
    for k, n, p in zip(ks, ns, ps):
        d = n @ (R @ p + r[:3] - p)
        f_s = R.T @ (k * d * n)
        F += f_s
        T += np.cross(p, f_s)
    return np.r_[F, T]


@pytest.mark.parametrize("J", [1, 2, 3, 5])
def test_eq24_multipoint_K_is_symmetric_psd_energy_hessian_and_wrench_jacobian(J, rng):
    ks, ns, ps = _random_contact(rng, J)
    K = multipoint_contact_stiffness(ks, ns, ps)
    kmax = max(ks)
    assert K.shape == (6, 6)
    np.testing.assert_allclose(K, K.T, rtol=0, atol=ULPS * kmax)
    ev = np.linalg.eigvalsh(K)
    assert ev[0] >= -ULPS * kmax * 10
    assert np.linalg.matrix_rank(K, tol=1e-9 * ev[-1]) == min(J, 6)
    # the sympy Hessian of U = ½ Σ k_j (n_jᵀ(δp + δθ × p_j))²
    d = derivations.multipoint_stiffness(J)
    subs = {}
    for j in range(J):
        subs[d.symbols["k"][j]] = ks[j]
        subs.update(dict(zip(d.symbols["n"][j], ns[j])))
        subs.update(dict(zip(d.symbols["p"][j], ps[j])))
    K_sp = np.array(d.result.subs(subs).evalf(), float)
    np.testing.assert_allclose(K, K_sp, rtol=0, atol=ULPS * kmax)
    assert d.steps["residual"] == sp.zeros(6, 6)
    # finite differences of the wrench of displaced contact points
    K_fd = np.column_stack([
        (_wrench_of_displaced_contact(ks, ns, ps, H * e) - _wrench_of_displaced_contact(ks, ns, ps, -H * e)) / (2 * H)
        for e in np.eye(6)
    ])
    np.testing.assert_allclose(K_fd, K, rtol=0, atol=FD_K * H**2 * kmax + 1e3 * EPS * kmax)


def test_eq24_multipoint_casadi_and_numbers_agree(rng):
    J = 3
    ks, ns, ps = _random_contact(rng, J)
    ksym = ca.SX.sym("k", J)
    nsym = [ca.SX.sym(f"n{j}", 3) for j in range(J)]
    psym = [ca.SX.sym(f"p{j}", 3) for j in range(J)]
    F = ca.Function("multipoint_contact_stiffness", [ksym, *nsym, *psym],
                    [multipoint_contact_stiffness([ksym[j] for j in range(J)], nsym, psym)])
    K_ca = np.asarray(F(ks, *ns, *ps).full())
    np.testing.assert_allclose(K_ca, multipoint_contact_stiffness(ks, ns, ps), rtol=0, atol=ULPS * max(ks))


def test_eq24_321_fixture_makes_K_definite():
    """The 3-2-1 fixture (3 normals z, 2 normals x, 1 normal y) constrains every direction: K definite."""
    ps = [np.array(p, float) for p in ([0.05, 0, 0], [-0.05, 0.05, 0], [-0.05, -0.05, 0], [0, 0.05, 0], [0, -0.05, 0], [0, 0, 0])]
    ns = [np.array(n, float) for n in ([0, 0, 1], [0, 0, 1], [0, 0, 1], [1, 0, 0], [1, 0, 0], [0, 1, 0])]
    K = multipoint_contact_stiffness([1e5] * 6, ns, ps)
    v = classify(K)
    assert v.rank == 6 and v.definiteness == "definite"


# -- the force calibration-error model against brute force ------------------------
def _wrench_after_sensor_motion(ks, ns, ps, s0Ts):
    """Wrench in the moved sensor frame after the sensor moved to ``s0Ts`` (in its initial frame).

    Contact point j is at ``p_j`` in the initial sensor frame, on a surface with
    (world-fixed) normal ``n_j``; the tool point that touched it moves to
    ``s0Ts·p_j`` and pushes with ``k_j n_jᵀ(s0Ts·p_j − p_j) n_j``.
    """
    R, t = s0Ts[:3, :3], s0Ts[:3, 3]
    F = np.zeros(3)
    T = np.zeros(3)
    for k, n, p in zip(ks, ns, ps):
        d = n @ (R @ p + t - p)
        f_s = R.T @ (k * d * n)
        F += f_s
        T += np.cross(p, f_s)
    return np.r_[F, T]


@pytest.mark.parametrize("kind", ["point", "multi-point"])
@pytest.mark.parametrize("trial", range(4))
def test_eq26_force_calibration_error_model_against_bruteforce(trial, kind, rng, se3_exp):
    """Move the TRUE sensor (true ``eTf = eT̂f δT``) by an end-effector motion ``exp(v t)``; the
    wrench of the TRUE contact (normals tilted by ``Rx(tilt_x) Ry(tilt_y)``, stiffness ×(1+δk))
    changes at the rate ``K W_f v``; and ``M_f = Ŵ_f⁻¹ B⁻¹ K W_f`` (eq. 26) from it."""
    J = 1 if kind == "point" else 3
    pts = tuple(ContactPoint(tuple(np.zeros(3) if kind == "point" else rng.uniform(-0.05, 0.05, 3)),
                             tuple(_unit(rng)), float(10 ** rng.uniform(4, 6))) for _ in range(J))
    f = ForceSubsystem("f", pose(rng.uniform(-0.1, 0.1, 3), rng.uniform(-np.pi, np.pi, 3)), ContactModel(kind, pts))
    B = np.r_[rng.uniform(100, 1000, 3), rng.uniform(1, 10, 3)]
    err = {"normal_tilt_x_deg": rng.uniform(-15, 15), "normal_tilt_y_deg": rng.uniform(-15, 15),
           "stiffness_scale": rng.uniform(-0.5, 1.0), "handeye_x_mm": rng.uniform(-10, 10),
           "handeye_y_mm": rng.uniform(-10, 10), "handeye_z_mm": rng.uniform(-10, 10),
           "handeye_roll_deg": rng.uniform(-5, 5), "handeye_pitch_deg": rng.uniform(-5, 5), "handeye_yaw_deg": rng.uniform(-5, 5)}
    Rt = rotx(np.deg2rad(err["normal_tilt_x_deg"])) @ roty(np.deg2rad(err["normal_tilt_y_deg"]))
    ks = [c.stiffness * (1 + err["stiffness_scale"]) for c in pts]
    ns = [Rt @ np.asarray(c.normal) for c in pts]
    ps = [np.asarray(c.position) for c in pts]
    eTf = np.asarray(f.true_eTf(err))
    cols = []
    h = 1e-5
    for e in np.eye(6):
        wp = _wrench_after_sensor_motion(ks, ns, ps, inv_transform(eTf) @ se3_exp(e, h) @ eTf)
        wm = _wrench_after_sensor_motion(ks, ns, ps, inv_transform(eTf) @ se3_exp(e, -h) @ eTf)
        cols.append((wp - wm) / (2 * h))
    J_bf = np.column_stack(cols)
    m = f.matrices(err, B)
    kmax = max(ks)
    np.testing.assert_allclose(np.asarray(m["K"]) @ np.asarray(m["W"]), J_bf, rtol=0, atol=FD_K * h**2 * kmax + 1e3 * EPS * kmax)
    M_bf = np.linalg.inv(np.asarray(m["W_hat"])) @ np.linalg.inv(np.asarray(m["B"])) @ J_bf
    scale = np.abs(M_bf).max()
    np.testing.assert_allclose(np.asarray(m["M"]), M_bf, rtol=0, atol=1e-8 * scale)
