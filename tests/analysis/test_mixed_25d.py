"""A system mixing a 2-D camera, a 2.5-D camera and the force sensor (issue: "a system may mix 2-D and 2.5-D
cameras"): the example with ``left`` back to points.

The directional test reads a 2-D camera's g as M ξ, so its margin is λ_min(sym M) of the smooth analysis
(refined from 76 directions: an upper bound of it, within the refinement's ≈ 1e-3); a 2.5-D camera's is the one of the all-2.5-D example; the
mixed combination ``cover`` is κ-weighted; its domain and worst case run.
"""

import tomllib

import numpy as np
import pytest

from toolkit.analysis.directional import directional_margin, directional_worst_case
from toolkit.analysis.robust.domain import convergence_domain
from toolkit.paper.positivity import lambda_min_sym
from toolkit.spec.system_file import example_25d_system_path, load_system, parse_system


@pytest.fixture(scope="module")
def mixed():
    doc = tomllib.loads(example_25d_system_path().read_text(encoding="utf-8"))
    doc["cameras"]["left"]["features"] = "points"
    return parse_system(doc, "mixed.toml")


def test_mixed_system_has_both_kinds(mixed):
    assert not mixed.cameras["left"].is_25d and mixed.cameras["right"].is_25d


def test_2d_camera_margin_is_lambda_min_of_its_M(mixed):
    th = mixed.errors_from_dict({"left.fx_scale": 0.05, "left.handeye_yaw_deg": 3.0})
    mu = directional_margin(mixed, "left", th)["margin"]
    lam = float(lambda_min_sym(np.asarray(mixed.subsystem_M("left", mixed.split(th)["left"]), float)))
    # a search over directions cannot go below λ_min; its Nelder-Mead refinement on the sphere ends within ≈ 1e-3
    # of it (1.4e-3 here; tests/analysis/test_directional.py asks 1e-3 of a 2.5-D camera's linear g)
    assert lam - 1e-9 <= mu <= lam + 2e-3


def test_25d_camera_margin_is_the_all_25d_examples(mixed):
    full = load_system(example_25d_system_path())
    th = mixed.errors_from_dict({"right.fx_scale": 0.05, "right.u0_px": 10.0})
    assert abs(directional_margin(mixed, "right", th)["margin"] - directional_margin(full, "right", th)["margin"]) < 1e-12


def test_mixed_combination_domain_and_worst_case_run(mixed):
    w = directional_worst_case(mixed, "cover", n_samples=8, sweeps=1)
    assert np.isfinite(w["margin"]) and w["margin"] <= w["sampled_margin"]
    d = convergence_domain(mixed, "cover", None, condition="decrease", n_grid=11, n_dirs=10, n_starts=2)
    assert d.c_star > 0 and all(d.axis_extent[a]["+"] > 0 for a in ("tx", "rz"))


def test_mixed_system_sweep_rows_and_certify(mixed):
    """The studies' paths on the mixed system: the sweep's directional margin of the 2-D camera is min ξᵀMξ over
    the 76 directions; the local-Jacobian rows give the 2-D camera its M at the goal (the same for every ξ); the
    2-D camera is certified on the smooth part exactly as in the 2-D default (the same camera and box)."""
    from toolkit.analysis.directional import unit_directions
    from toolkit.analysis.sweeps import grid_design, run_sweep
    from toolkit.paper.local25d import sample_rows
    from toolkit.present.robust_reports import certify_report

    ds = run_sweep(mixed, grid_design(["left.fx_scale"], 3))
    D = unit_directions()
    for i, v in enumerate(ds["left.fx_scale"].values):
        M = np.asarray(mixed.subsystem_M("left", {"fx_scale": float(v)}), float)
        ref = float(np.min(np.einsum("ij,jk,ik->i", D, M, D)))
        assert float(ds["directional"].sel(output="left").values[i]) == pytest.approx(ref, abs=1e-12)
    th = mixed.box.sample(2, seed=7)
    rows = sample_rows(mixed, th)
    Ms = mixed.evaluate(rows)
    M0 = np.asarray(mixed.subsystem_M("left", mixed.split(th[0])["left"]), float)
    np.testing.assert_allclose(Ms["left"][0], M0, atol=1e-12)
    np.testing.assert_allclose(Ms["left"][1], M0, atol=1e-12)
    rep, _ = certify_report(mixed, ["left"], params=["left.handeye_yaw_deg", "left.fx_scale"], max_cells=50)
    ref, _ = certify_report(load_system(), ["left"], params=["left.handeye_yaw_deg", "left.fx_scale"],
                            max_cells=50)         # the 2-D default: the same left camera and box
    assert rep["results"][0]["fractions"] == ref["results"][0]["fractions"]
    assert rep["results"][0]["fractions"]["certified"] > 0.5
