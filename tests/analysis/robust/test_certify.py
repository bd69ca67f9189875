"""Certified cells (toolkit.analysis.robust.certify): proofs are sound, planted sign changes are not certified."""

import casadi as ca
import numpy as np
import pytest

from toolkit.analysis.robust.certify import CellBounder, certification_matrix, certify, certify_cells
from toolkit.analysis.robust.worstcase import WorstCaseProblem, condition_value
from toolkit.spec.system_file import load_system

#: the reformulated graph agrees with the system's Function (different rounding paths, cond(L̂*) ≈ 103 on the default system)
REFORM_TOL = 1e-9


@pytest.fixture(scope="module")
def system():
    return load_system(None)


def test_certification_matrix_equals_system_function(system):
    th = ca.SX.sym("th", system.box.dim)
    pts = system.box.sample(16, "random", seed=3)
    for out in system.output_names:
        F = ca.Function("Mc", [th], [certification_matrix(system, out, th)])
        ref = system.evaluate(pts)[out]
        for p, R in zip(pts, ref):
            assert np.abs(np.asarray(F(p)) - R).max() <= REFORM_TOL * max(1.0, np.abs(R).max())


def test_affine_bound_is_below_every_sampled_value(system):
    P = WorstCaseProblem(system, "left")
    M = certification_matrix(system, "left", P.theta_sx)
    b = CellBounder(ca.Function("M", [P.u], [M]))
    rng = np.random.default_rng(7)
    c = rng.uniform(-0.9, 0.9, (20, P.n))
    r = rng.uniform(0.0, 0.02, (20, P.n))
    lb, _ = b.bound(c - r, c + r)
    for k in range(20):
        U = c[k] + r[k] * rng.uniform(-1, 1, (300, P.n))
        vals = b.point(U)
        assert lb[k] <= vals.min()
    assert np.isfinite(lb).sum() >= 10  # the bound is informative on small cells


def _planted_dip():
    # λ_min = f(θ) = 1 − 2/(1 + ((θ − 0.3)/0.01)²): negative only for |θ − 0.3| < 0.01,
    # positive at the corners 0.25, 0.375 and at the centre 0.3125 of the depth-3 cell that contains the dip
    t = ca.SX.sym("t", 1)
    f = 1.0 - 2.0 / (1.0 + ((t - 0.3) / 0.01) ** 2)
    M = ca.vertcat(ca.horzcat(f, 0.1 * t), ca.horzcat(0.1 * t, 2.0 + t))
    F = ca.Function("planted", [t], [M])
    return F, (lambda x: np.linalg.eigvalsh(np.asarray(F(x)))[0])


def test_planted_sign_change_inside_a_cell_is_not_certified():
    F, lam = _planted_dip()
    # the cell [0.25, 0.375]: the condition holds at its corners and centre, fails strictly inside
    assert lam(0.25) > 0 and lam(0.375) > 0 and lam(0.3125) > 0 and lam(0.3) < 0
    leaves, _ = certify_cells(CellBounder(F), np.array([0.0]), np.array([1.0]), max_depth=3)
    dip = [lf for lf in leaves if lf[0][0] <= 0.3 <= lf[1][0]]
    assert dip and all(lf[2] != "certified" for lf in dip)
    assert any(lf[2] == "certified" for lf in leaves)


def test_planted_refinement_certifies_around_but_never_across_the_dip():
    F, lam = _planted_dip()
    leaves, _ = certify_cells(CellBounder(F), np.array([0.0]), np.array([1.0]), max_cells=400, max_depth=30)
    cert = [lf for lf in leaves if lf[2] == "certified"]
    vol = sum(lf[1][0] - lf[0][0] for lf in cert)
    assert vol >= 0.9
    for lo, hi, *_ in cert:
        assert hi[0] <= 0.29 or lo[0] >= 0.31  # the negative set (0.29, 0.31) is never certified
        for x in np.linspace(lo[0], hi[0], 7):
            assert lam(x) >= 0.0


def test_planted_ring_in_two_dimensions():
    # λ = ‖θ‖² − 0.25: positive at every corner of [-1, 1]², negative inside the disc of radius 0.5
    t = ca.SX.sym("t", 2)
    f = t[0] ** 2 + t[1] ** 2 - 0.25
    F = ca.Function("ring", [t], [ca.vertcat(ca.horzcat(f, 0), ca.horzcat(0, 1))])
    leaves, _ = certify_cells(CellBounder(F), -np.ones(2), np.ones(2), max_cells=600)
    assert not any(lf[2] == "certified" and lf[0][0] <= 0 <= lf[1][0] and lf[0][1] <= 0 <= lf[1][1] for lf in leaves)
    for lo, hi, st, *_ in leaves:
        near = np.clip(0.0, lo, hi)  # point of the cell closest to the origin
        if st == "certified":
            assert np.hypot(*near) >= 0.5
        if st == "refuted":
            assert np.hypot(*(0.5 * (lo + hi))) <= 0.5


def test_system_slice_certified_cells_hold_everywhere(system):
    keys = ["left.handeye_roll_deg", "left.handeye_yaw_deg"]
    cert = certify(system, "left", params=keys, scale=20.0, max_cells=3000)
    fr = cert.fractions
    assert abs(sum(fr.values()) - 1.0) <= 1e-12
    assert fr["certified"] > 0.2 and fr["refuted"] > 0.0
    rng = np.random.default_rng(11)
    j = [system.box.index(k) for k in keys]
    for c in cert.by_status("certified")[::10]:
        th = np.zeros((50, system.box.dim))
        th[:, j] = np.array(c.lo) + rng.random((50, 2)) * (np.array(c.hi) - np.array(c.lo))
        assert condition_value(system.evaluate(th)["left"], "sym").min() >= cert.margin
    for c in cert.by_status("refuted"):
        th = np.zeros((1, system.box.dim))
        th[0, j] = 0.5 * (np.array(c.lo) + np.array(c.hi))
        assert condition_value(system.evaluate(th)["left"], "sym")[0] <= cert.margin


def test_semidefinite_force_sensor_is_refuted_not_certified(system):
    cert = certify(system, "wrist", max_cells=20)
    assert cert.fractions["certified"] == 0.0 and not cert.complete


@pytest.mark.slow
def test_combination_certified_by_composition_of_its_cameras(system):
    # §3: the sum of positive matrices is positive; rigorous via λ_min(Σ κ_i M_i) ≥ Σ κ_i λ_min(M_i)
    keys = [f"{c}.{p}" for c in ("left", "right") for p in
            ("depth_scale", "handeye_x_mm", "handeye_y_mm", "handeye_z_mm", "handeye_roll_deg", "handeye_pitch_deg", "handeye_yaw_deg")]
    cert = certify(system, "cover", params=keys, max_cells=3000)
    assert cert.method == "composition" and cert.complete
    assert all(m.complete for m in cert.members)
    lb = cert.cells[0].lower_bound
    assert lb > 0.0
    th = np.zeros((4000, system.box.dim))
    rng = np.random.default_rng(4)
    for k in keys:
        p = system.box.params[system.box.index(k)]
        th[:, system.box.index(k)] = rng.uniform(p.lo, p.hi, 4000)
    assert condition_value(system.evaluate(th)["cover"], "sym").min() >= lb
