"""The backends agree: ``System.function`` (CasADi SX, the named Function
``taskfn_M``) vs each subsystem's ``M(err)`` computed with plain numbers,
at random calibration errors θ (eq. 14, 15/17, 26), and the batched
``System.evaluate`` vs both.
"""

from __future__ import annotations

import copy
import tomllib

import numpy as np
import pytest

from toolkit.paper.combination import closed_loop_matrix
from toolkit.spec.system_file import default_system_path, load_system, parse_system

#: CasADi vs numpy on the same formulas (the symbolic Cholesky vs numpy's pinv), relative to max(1, |M|)
BACKEND_TOL = 1e-9


def _numeric_matrices(system, theta):
    errs = system.split([float(t) for t in theta])
    out = {n: np.asarray(system.subsystem_M(n, errs[n]), float) for n in system.subsystems}
    for cname, w in system.combinations.items():
        out[cname] = closed_loop_matrix([w[k] for k in w], [out[k] for k in w])
    return out


def _check(system, thetas):
    F = system.function
    assert F.name() == "taskfn_M"
    assert F.name_in() == ["theta"]
    assert F.name_out() == [f"M_{n}" for n in system.output_names]
    batch = system.evaluate(thetas)
    for i, th in enumerate(thetas):
        ref = _numeric_matrices(system, th)
        res = F(th)
        res = res if isinstance(res, (list, tuple)) else [res]
        for name, r in zip(system.output_names, res):
            tol = BACKEND_TOL * max(1.0, np.abs(ref[name]).max())
            np.testing.assert_allclose(np.asarray(r.full()), ref[name], rtol=0, atol=tol, err_msg=f"{name} at θ #{i}")
            np.testing.assert_allclose(batch[name][i], ref[name], rtol=0, atol=tol, err_msg=f"{name} batched at θ #{i}")


def test_backends_agree_default_system_random_theta():
    s = load_system()
    thetas = np.vstack([s.box.nominal(), s.box.sample(64, "random", seed=7)])
    _check(s, thetas)


def test_backends_agree_default_system_box_vertices_sample(rng):
    """Extreme points of the box (every parameter at a bound) stress the formulas most."""
    s = load_system()
    lo, hi = s.box.lo, s.box.hi
    pick = rng.integers(0, 2, (16, s.box.dim)).astype(bool)
    _check(s, np.where(pick, hi, lo))


@pytest.fixture
def default_doc():
    return tomllib.loads(default_system_path().read_text(encoding="utf-8"))


def test_backends_agree_variant_constant_depth_mean_interaction_multipoint(default_doc):
    """A variant exercising the other code paths: constant depth, "mean" interaction, skewed
    intrinsics, a rotated hand-eye, and a multi-point contact."""
    doc = copy.deepcopy(default_doc)
    doc["control"]["interaction"] = "mean"
    doc["cameras"]["left"]["depth"] = {"constant_mm": 450.0}
    doc["cameras"]["right"]["intrinsics"]["skew"] = 1.5
    doc["cameras"]["right"]["pose"]["rpy_deg"] = [3.0, -4.0, 20.0]
    doc["force_sensors"]["wrist"]["pose"] = {"xyz_mm": [0.0, 10.0, 80.0], "rpy_deg": [0.0, 0.0, 45.0]}
    doc["force_sensors"]["wrist"]["contact"] = {
        "model": "multi-point",
        "friction": 0.2,
        "points": [
            {"position_mm": [20.0, 0.0, 0.0], "normal": [0.0, 0.0, 1.0], "stiffness_N_per_m": 1e5},
            {"position_mm": [-10.0, 17.0, 0.0], "normal": [0.0, 0.0, 1.0], "stiffness_N_per_m": 1e5},
            {"position_mm": [-10.0, -17.0, 0.0], "normal": [0.3, 0.0, 1.0], "stiffness_N_per_m": 2e5},
        ],
    }
    s = parse_system(doc, "variant.toml")
    thetas = np.vstack([s.box.nominal(), s.box.sample(32, "sobol", seed=3)])
    _check(s, thetas)


def test_split_orders_theta_like_the_box():
    s = load_system()
    th = np.arange(s.box.dim, dtype=float)
    errs = s.split(th)
    for i, p in enumerate(s.box.params):
        assert errs[p.sensor][p.name] == th[i]
    np.testing.assert_array_equal(s.errors_from_dict({p.key: i for i, p in enumerate(s.box.params)}), th)


def test_evaluate_pads_the_last_chunk():
    """Batches that are not a multiple of the chunk (padding path) give the same matrices."""
    s = load_system()
    th = s.box.sample(21, "lhs", seed=11)
    small = s.evaluate(th, chunk=8)
    ref = s.evaluate(th)
    for name in s.output_names:
        assert small[name].shape == (21, 6, 6)
        np.testing.assert_allclose(small[name], ref[name], rtol=0, atol=BACKEND_TOL * max(1.0, np.abs(ref[name]).max()))
