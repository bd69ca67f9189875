"""Convergence domain (toolkit.analysis.robust.domain): pose model, level set inside the region, extents."""

import numpy as np
import pytest

from toolkit.analysis.robust.domain import AXES, PoseModel, _to_si, convergence_domain
from toolkit.analysis.robust.worstcase import condition_value
from toolkit.errors import InputError
from toolkit.models.geometry import angvec2r, homogeneous, inv_transform
from toolkit.spec.system_file import load_system

#: CasADi graph vs numpy backend at the same pose (same formulas, different rounding)
BACKEND_TOL = 1e-9


@pytest.fixture(scope="module")
def system():
    return load_system(None)


@pytest.fixture(scope="module")
def dom(system):
    return convergence_domain(system, "left", n_grid=31, n_dirs=60)


def test_pose_model_matches_numpy_backend(system):
    th = system.box.sample(1, "random", seed=5)[0]
    model = PoseModel(system, "left", th)
    cam = system.cameras["left"]
    err = system.split(th)["left"]
    rng = np.random.default_rng(2)
    for _ in range(5):
        p = _to_si(rng.uniform(-1, 1, 6) * [50, 50, 50, 5, 5, 5])
        eTc = cam.true_eTc(err)
        cTcs = inv_transform(eTc) @ inv_transform(homogeneous(angvec2r(p[3:]), p[:3])) @ eTc
        ev = model.evaluate(p[None])
        assert np.abs(ev["M"][0] - cam.matrices(err, cTcstar=cTcs)["M"]).max() <= BACKEND_TOL
        assert np.abs(ev["e_hat"][0] - cam.task_function(err, cTcstar=cTcs)).max() <= BACKEND_TOL


def test_goal_is_the_desired_pose_of_eq17(system):
    th = system.box.sample(1, "random", seed=9)[0]
    ev = PoseModel(system, "left", th).evaluate(np.zeros((1, 6)))
    assert np.abs(ev["e_hat"][0]).max() <= BACKEND_TOL  # teaching by showing: ê = 0 at the goal
    M_star = system.evaluate(th[None])["left"][0]
    assert abs(ev["lam"][0] - condition_value(M_star, "sym")) <= BACKEND_TOL


def test_level_set_lies_in_the_region_on_fresh_samples(system, dom):
    model = PoseModel(system, "left", system.box.nominal())
    rng = np.random.default_rng(123)
    U = rng.uniform(-1, 1, (20000, 6)) * np.array([dom.t_range_mm] * 3 + [dom.r_range_deg] * 3)
    U *= rng.uniform(0, 0.3, (20000, 1))  # concentrate near the goal, where the level set is
    ev = model.evaluate(_to_si(U))
    inside = ev["norm_e"] < dom.c_star
    assert inside.sum() > 50
    assert np.all(ev["valid"][inside] & (ev["lam"][inside] > dom.margin))


def test_axis_extents_are_level_set_exits(system, dom):
    model = PoseModel(system, "left", system.box.nominal())
    lim = [dom.t_range_mm] * 3 + [dom.r_range_deg] * 3
    for i, a in enumerate(AXES):
        for sgn in ("-", "+"):
            x = dom.axis_extent[a][sgn]
            s = -1.0 if sgn == "-" else 1.0
            p = np.zeros((2, 6))
            p[0, i] = s * 0.99 * x
            p[1, i] = s * 1.01 * x
            ev = model.evaluate(_to_si(p))
            assert ev["norm_e"][0] < dom.c_star and ev["valid"][0] and ev["lam"][0] > 0
            if x < 0.99 * lim[i]:
                assert ev["norm_e"][1] >= dom.c_star or not ev["valid"][1] or ev["lam"][1] <= 0
    assert 0 < dom.translation_radius_mm <= min(dom.axis_extent[a][s] for a in AXES[:3] for s in "-+") + 1e-6
    assert 0 < dom.rotation_radius_deg <= min(dom.axis_extent[a][s] for a in AXES[3:] for s in "-+") + 1e-6


def test_local_minima_are_roots_away_from_the_goal(dom):
    for m in dom.local_minima:
        assert m["norm_e_hat"] <= 1e-8
        assert max(abs(v) for v in m["pose"].values()) > 1e-3


def test_slices_region_contains_domain(dom):
    for s in dom.slices:
        assert np.all(s.region[s.domain])
        assert s.domain.any()


def test_force_sensor_has_no_pose_domain(system):
    with pytest.raises(InputError):
        convergence_domain(system, "wrist")
