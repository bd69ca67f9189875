"""The directional test of a 2.5-D camera's loop (issue 15, trap 1): where ê has a Jacobian and where not.

With exact intrinsics (hand-eye and depth errors only; an isotropic focal error too) the 2.5-D task of the
controller is differentiable at its goal: its one-sided directional derivative g is linear, g(ξ) = M ξ, and
the directional margin min ξᵀ g(ξ) is λ_min(sym M) of central differences (eq. 13-17). With an anisotropic
focal or a principal-point error g stays odd and homogeneous but is not additive: no Jacobian exists there,
and the directional margin is the sufficient test.
"""

from __future__ import annotations

import numpy as np
import pytest

import toolkit as tf
from toolkit.analysis.directional import directional_function, directional_margin, unit_directions
from toolkit.paper.positivity import lambda_min_sym
from toolkit.spec.system_file import example_25d_system_path

#: relative non-additivity |g(a+b) − g(a) − g(b)| / (|g(a)| + |g(b)|) of a linear g at the step used: O(h)
LINEAR_TOL = 1e-4


@pytest.fixture(scope="module")
def system():
    return tf.load_system(example_25d_system_path())


def _theta(system, **kw):
    th = system.box.nominal().copy()
    for k, v in kw.items():
        th[system.box.index(k.replace("__", "."))] = v
    return th


def _nonlinearity(g, rng, n=12):
    worst = 0.0
    for _ in range(n):
        a, b = rng.normal(size=(2, 6))
        worst = max(worst, np.linalg.norm(g(a + b) - g(a) - g(b)) / (np.linalg.norm(g(a)) + np.linalg.norm(g(b))))
    return worst


def test_unit_directions_cover_the_axes_and_are_unit():
    D = unit_directions(20)
    np.testing.assert_allclose(np.linalg.norm(D, axis=1), 1.0, atol=1e-12)
    np.testing.assert_array_equal(D[:6], np.eye(6))
    assert D.shape == (32, 6)


@pytest.mark.parametrize("err", [{"left__handeye_yaw_deg": 4.0, "left__handeye_x_mm": 8.0, "left__depth_scale": 0.3},
                                 {"left__fx_scale": 0.08, "left__fy_scale": 0.08}])
def test_a_differentiable_25d_task_gives_lambda_min_sym_of_its_jacobian(system, err, rng):
    th = _theta(system, **err)
    g = directional_function(system, "left", th)
    assert _nonlinearity(g, rng) < LINEAR_TOL
    M = np.column_stack([g(e) for e in np.eye(6)])
    r = directional_margin(system, "left", th)
    assert r["margin"] == pytest.approx(float(lambda_min_sym(M)), abs=1e-3)
    assert r["margin"] >= float(lambda_min_sym(M)) - 1e-4     # a search over directions cannot go below λ_min


@pytest.mark.parametrize("err,least", [({"left__fx_scale": 0.08}, 0.05), ({"left__u0_px": 15.0}, 0.01)])
def test_an_intrinsic_error_leaves_no_jacobian_at_the_goal(system, err, least, rng):
    g = directional_function(system, "left", _theta(system, **err))
    assert _nonlinearity(g, rng) > least                          # not additive: no M with g(ξ) = M ξ
    for x in rng.normal(size=(5, 6)):                            # but odd and homogeneous of degree 1
        np.testing.assert_allclose(g(-x), -g(x), atol=LINEAR_TOL * np.linalg.norm(g(x)))
        np.testing.assert_allclose(g(2.0 * x), 2.0 * g(x), atol=LINEAR_TOL * np.linalg.norm(g(x)))


def test_combinations_sum_their_sensors_and_force_sensors_are_linear(system, rng):
    th = system.box.sample(1, method="random", seed=3)[0]
    x = rng.normal(size=6)
    gc = directional_function(system, "cover", th)
    parts = {n: directional_function(system, n, th)(x) for n in ("left", "right", "wrist")}
    np.testing.assert_allclose(gc(x), 0.5 * parts["left"] + 0.5 * parts["right"], rtol=1e-12, atol=1e-12)
    Mf = np.asarray(system.subsystem_M("wrist", system.split(th)["wrist"]), float)
    np.testing.assert_allclose(parts["wrist"], Mf @ x, rtol=1e-12)
    assert directional_margin(system, "left", system.box.nominal())["margin"] == pytest.approx(1.0, abs=1e-4)


def test_parameter_radius_breaks_where_the_directional_test_crosses_the_margin(system):
    # depth alone (a differentiable case, g = M ξ): the break is where μ crosses 0, bracketed by the
    # bisection: μ < margin at the break, ≥ margin just inside it
    from toolkit.analysis.directional import directional_parameter_radius

    lo, hi = directional_parameter_radius(system, "left", "left.depth_scale")
    assert lo.break_value is not None and -1.0 < lo.break_value < -0.9
    assert lo.box_multiple == pytest.approx(abs(lo.break_value) / 0.3)
    assert "depth underestimated by more than" in lo.text
    th = system.box.nominal()
    j = system.box.index("left.depth_scale")
    th[j] = lo.break_value
    assert directional_margin(system, "left", th, refine=False)["margin"] < 1e-9
    th[j] = lo.break_value * 0.98
    assert directional_margin(system, "left", th)["margin"] >= 1e-9
    assert hi.break_value is None and "still holds" in hi.text       # overestimated depth never breaks it


def test_cli_radius_of_a_25d_system(capsys):
    import json

    from toolkit import cli

    assert cli.main(["radius", str(example_25d_system_path()), "--of", "right", "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    r = rep["results"][0]
    assert rep["kind"] == "directional" and r["output"] == "right" and r["status"] == "breaks"
    assert r["weakest"][0]["box_multiple"] > 1.0                     # nothing breaks inside the box
    assert cli.main(["radius", str(example_25d_system_path()), "--condition", "eig"]) == 2


def test_cli_worst_case_of_a_25d_system(capsys):
    """Default options: 64 samples, then the coordinate search, which can only lower the sampled minimum; the
    reported θ is re-evaluated here and gives the reported μ (with refinement of the direction)."""
    import json

    from toolkit import cli

    path = str(example_25d_system_path())
    assert cli.main(["worst-case", path, "--of", "left", "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    r = rep["results"][0]
    assert rep["condition"] == "directional" and r["output"] == "left"
    assert r["value"] <= r["sampled_value"]
    assert all(k.startswith("left.") for k in r["theta"])           # only the output's own sensors
    system = tf.load_system(example_25d_system_path())
    th = system.errors_from_dict({k: v["value"] for k, v in r["theta"].items()})
    assert abs(directional_margin(system, "left", th)["margin"] - r["value"]) < 1e-6
    assert cli.main(["worst-case", path, "--condition", "eig"]) == 2


def test_cli_certify_of_a_25d_system_proves_nothing_for_2_5d_outputs_and_the_smooth_part_as_2d(capsys):
    """2.5-D outputs: no proof, the directional worst case decides refuted / undecided; the force sensor is
    certified on the system without its 2.5-D cameras, exactly as in the 2-D default (same sensor, same box)."""
    import json

    from toolkit import cli

    path = str(example_25d_system_path())
    assert cli.main(["certify", path, "--of", "left", "--of", "wrist", "--json"]) == 1
    rep = json.loads(capsys.readouterr().out)
    res = {r["output"]: r for r in rep["results"]}
    assert res["left"]["method"] == "directional" and rep["verdict"]["status"]["left"] == "undecided"
    assert res["left"]["worst"]["margin"] > 0.4 and res["left"]["fractions"]["certified"] == 0.0
    assert cli.main(["certify", "--of", "wrist", "--json"]) == 0    # semidefinite by design: proven (eq. 27)
    ref = json.loads(capsys.readouterr().out)["results"][0]
    assert res["wrist"]["fractions"] == ref["fractions"] and res["wrist"]["n_cells"] == ref["n_cells"]
    assert res["wrist"]["complete"] and res["wrist"]["expected"] == "semidefinite"
    # a slice cannot apply to a 2.5-D output: one line, exit 2
    assert cli.main(["certify", path, "--of", "left", "--params", "left.fx_scale"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "2.5-D" in err
