"""The convergence domain of 2.5-D cameras (toolkit.analysis.robust.domain with eq. 18's task).

The pose model's M is CasADi's derivative of the 2.5-D task (tests/paper/test_jacobian_25d.py checks it
against central differences); here: it is the subsystem's M_25d at the same pose, its ê the numeric
controller's, and where the expression has no reliable derivative (the goal, the axes of a fronto-parallel
target) the region's test is the directional one, computed independently here from one-sided differences of
the numeric pipeline.
"""

import numpy as np
import pytest

from toolkit.analysis.robust.domain import COND_MIN, PoseModel, _to_si, convergence_domain
from toolkit.errors import InputError
from toolkit.models.geometry import angvec2r, homogeneous, inv_transform
from toolkit.spec.system_file import example_25d_system_path, load_system

#: CasADi graph vs the numeric pipeline (DLT + SVD) at the same pose: the same formulas, different rounding
BACKEND_TOL = 1e-9
#: one-sided step of the independent directional check (the module's is toolkit.analysis.directional.STEP)
H = 1e-6

INTRINSIC = {"left.fx_scale": 0.08, "left.u0_px": 10.0}


@pytest.fixture(scope="module")
def system():
    return load_system(example_25d_system_path())


def _cTcstar(cam, err, p):
    eTc = np.asarray(cam.true_eTc(err), float)
    return inv_transform(eTc) @ inv_transform(homogeneous(angvec2r(p[3:]), p[:3])) @ eTc


@pytest.mark.parametrize("errors", [{}, {"left.handeye_yaw_deg": 3.0, "left.depth_scale": 0.3}, INTRINSIC])
def test_pose_model_is_the_subsystems_M_and_task(system, errors):
    th = system.errors_from_dict(errors)
    model = PoseModel(system, "left", th)
    cam = system.cameras["left"]
    err = system.split(th)["left"]
    rng = np.random.default_rng(4)
    for _ in range(4):
        p = _to_si(rng.uniform(-1, 1, 6) * [40, 40, 40, 5, 5, 5])
        ev = model.evaluate(p[None])
        cTcs = _cTcstar(cam, err, p)
        assert not ev["directional"][0]
        assert np.abs(ev["M"][0] - cam.M_25d(err, cTcs)).max() <= BACKEND_TOL
        assert np.abs(ev["e_hat"][0] - cam.task_function_25d(err, cTcs)).max() <= BACKEND_TOL


def test_goal_with_exact_intrinsics_is_the_jacobian(system):
    """With exact intrinsics the expression reads the features from the pose: differentiable at the goal too,
    where it is eq. 18's Ŵ⁻¹ L̂⁻¹(d̂*, s*) L(d*, s*) W."""
    th = system.errors_from_dict({"left.handeye_yaw_deg": 3.0, "left.depth_scale": 0.3})
    ev = PoseModel(system, "left", th).evaluate(np.zeros((1, 6)))
    assert not ev["directional"][0] and ev["valid"][0]
    assert np.abs(ev["M"][0] - system.cameras["left"].M_25d(system.split(th)["left"])).max() <= BACKEND_TOL


def test_goal_with_intrinsic_error_is_directional(system):
    th = system.errors_from_dict(INTRINSIC)
    ev = PoseModel(system, "left", th).evaluate(np.zeros((1, 6)))
    assert ev["directional"][0] and ev["valid"][0]
    from toolkit.analysis.directional import directional_margin, unit_directions

    # the same test as the report's at the goal (not refined: an upper bound of it)
    from toolkit.analysis.robust.domain import DIRECTIONAL_DIRECTIONS, DIRECTIONAL_STEP

    mu = directional_margin(system, "left", th, unit_directions(DIRECTIONAL_DIRECTIONS), refine=False,
                            h=DIRECTIONAL_STEP)["margin"]
    assert abs(ev["lam"][0] - mu) < 1e-6      # the expression's values against the numeric pipeline


@pytest.mark.parametrize("condition", ["sym", "decrease"])
def test_approach_axis_with_intrinsic_error_uses_the_directional_test(system, condition):
    """On the approach axis of the fronto-parallel target the decomposition's minors vanish: the expression's
    conditioning is 0 there and the test is the one-sided one along the loop's motion (``decrease``) or the
    smallest over unit twists (``sym``), as an independent one-sided difference of the numeric pipeline says."""
    th = system.errors_from_dict(INTRINSIC)
    model = PoseModel(system, "left", th, condition)
    cam = system.cameras["left"]
    err = system.split(th)["left"]
    p = np.array([0.0, 0.0, 0.02, 0.0, 0.0, 0.0])
    ev = model.evaluate(p[None])
    assert ev["directional"][0] and ev["cond"][0] < COND_MIN
    e0 = cam.task_function_25d(err, _cTcstar(cam, err, p))
    X = homogeneous(angvec2r(p[3:]), p[:3])

    def g(xi):
        Xh = X @ homogeneous(angvec2r(H * xi[3:]), H * xi[:3])
        eTc = np.asarray(cam.true_eTc(err), float)
        return (cam.task_function_25d(err, inv_transform(eTc) @ inv_transform(Xh) @ eTc) - e0) / H

    if condition == "decrease":
        xi = -e0 / np.linalg.norm(e0)
        assert abs(ev["lam"][0] - xi @ g(xi)) < 1e-3
        assert ev["lam"][0] > 0.5         # V = ‖ê‖² decreases along the loop's motion there
    else:
        from toolkit.analysis.directional import unit_directions
        from toolkit.analysis.robust.domain import DIRECTIONAL_DIRECTIONS

        # the same twists, through the controller's numeric pipeline instead of the expression's values
        ref = min(xi @ g(xi) for xi in unit_directions(DIRECTIONAL_DIRECTIONS))
        # the expression's values there are good to ≈ 1e-10, i.e. ≈ 1e-4 after the division by h = 1e-6
        assert np.isfinite(ev["lam"][0]) and abs(ev["lam"][0] - ref) < 1e-3 * max(1.0, abs(ref))


def test_domain_of_a_25d_camera(system):
    d = convergence_domain(system, "left", n_grid=11, n_dirs=10, n_starts=2)
    assert d.condition == "sym"
    assert d.c_star > 0 and np.isfinite(d.c_star)
    for a in ("tx", "ty", "tz", "rx", "ry", "rz"):
        assert d.axis_extent[a]["-"] > 0 and d.axis_extent[a]["+"] > 0
        assert min(d.region_extent["condition"][a]["-"], d.region_extent["view"][a]["-"]) >= d.axis_extent[a]["-"] - 1e-9
    assert d.local_minima == []


def test_decrease_domain_of_a_25d_combination_with_intrinsic_errors(system):
    """End to end with the `decrease` test: on the example's fronto-parallel target with intrinsic errors whole
    slices are directional rows; the domain is limited by the field of view (a point leaves the image), as the
    full run of docs/robustness.md finds."""
    th = system.errors_from_dict({**INTRINSIC, "right.fy_scale": -0.05, "right.v0_px": -12.0})
    d = convergence_domain(system, "cover", th, condition="decrease", n_grid=11, n_dirs=10, n_starts=2)
    assert d.condition == "decrease" and d.c_star_source == "field_of_view"
    for a in ("tx", "ty", "tz", "rx", "ry", "rz"):
        assert d.axis_extent[a]["-"] > 0 and d.axis_extent[a]["+"] > 0


def test_domain_condition_is_validated(system):
    with pytest.raises(InputError, match="condition"):
        PoseModel(system, "left", system.box.nominal(), "both")


def test_loop_decreases_the_error_on_the_approach_axis_where_sym_fails(system):
    """docs/robustness.md: on the approach axis with an intrinsic error the `sym` test fails (kinks), but the
    loop v = −λê (Euler steps of λΔt = 0.05 on the controller's numeric task) decreases ‖ê‖ at every step,
    which is what the `decrease` test says."""
    th = system.errors_from_dict(INTRINSIC)
    cam = system.cameras["left"]
    err = system.split(th)["left"]
    eTc = np.asarray(cam.true_eTc(err), float)
    p = np.array([0.0, 0.0, 0.05, 0.0, 0.0, 0.0])
    assert PoseModel(system, "left", th, "sym").evaluate(p[None])["lam"][0] < 0
    assert PoseModel(system, "left", th, "decrease").evaluate(p[None])["lam"][0] > 0.5
    X = homogeneous(angvec2r(p[3:]), p[:3])
    norms = []
    for _ in range(120):
        e = cam.task_function_25d(err, inv_transform(eTc) @ inv_transform(X) @ eTc)
        norms.append(np.linalg.norm(e))
        X = X @ homogeneous(angvec2r(-0.05 * e[3:]), -0.05 * e[:3])
    r = np.array(norms[1:]) / np.array(norms[:-1])
    assert (r < 0.99).all() and norms[-1] < 0.01 * norms[0]
