"""Second-order Taylor models (toolkit.native.taylor): enclosures hold, coefficients are the Taylor coefficients."""

import casadi as ca
import numpy as np
import pytest

from toolkit.errors import CodegenError
from toolkit.native.affine import AffineFunction
from toolkit.native.taylor import TaylorFunction


def _graph():
    # every supported operation: + − × / neg twice sq inv sqrt sin cos
    u = ca.SX.sym("u", 3)
    outs = ca.vertcat(
        ca.sin(u[0]) * u[1] / (2.0 + u[2] ** 2),
        ca.sqrt(3.0 + u[0] * u[1]) - ca.cos(u[2]),
        1.0 / (1.5 + u[0]) + u[1] * u[1] * u[2],
        -(u[0] - u[1]) * 2.0 + ca.cos(u[0] * u[2]) / ca.sqrt(2.5 - u[1]),
    )
    return u, ca.Function("g", [u], [outs])


def _poly(form, E, b):
    """The model's polynomial at points ε (N × d) of cell b."""
    x0, a, q, _ = form
    return x0[:, b] + E @ a[:, :, b].T + np.einsum("nk,mkl,nl->nm", E, q[:, :, :, b], E)


def test_models_enclose_the_function_on_random_cells():
    _, F = _graph()
    T = TaylorFunction(F)
    rng = np.random.default_rng(5)
    c = rng.uniform(-0.5, 0.5, (40, 3))
    r = rng.uniform(0.0, 0.5, (40, 3)) * rng.choice([0.05, 0.3, 1.0], (40, 1))
    (form,) = T(c, r)
    assert np.isfinite(form.error).all()
    for b in range(40):
        E = rng.uniform(-1.0, 1.0, (400, 3))
        E[:8] = np.sign(rng.uniform(-1, 1, (8, 3)))  # vertices too
        vals = np.asarray(F.map(400)((c[b] + r[b] * E).T)).T
        assert (np.abs(vals - _poly(form, E, b)) <= form.error[:, b] + 1e-13).all()


def test_coefficients_are_the_taylor_coefficients():
    u, F = _graph()
    T = TaylorFunction(F)
    c = np.array([[0.2, -0.3, 0.4]])
    r = np.array([[0.1, 0.2, 0.05]])
    (x0, a, q, _), = T(c, r)
    J = np.asarray(ca.Function("J", [u], [ca.jacobian(F(u), u)])(c[0]))
    np.testing.assert_allclose(x0[:, 0], np.asarray(F(c[0])).ravel(), rtol=1e-14, atol=1e-15)
    np.testing.assert_allclose(a[:, :, 0], J * r[0], rtol=1e-12, atol=1e-15)
    for m in range(4):
        H = np.asarray(ca.Function("H", [u], [ca.hessian(F(u)[m], u)[0]])(c[0]))
        np.testing.assert_allclose(q[m, :, :, 0], 0.5 * H * np.outer(r[0], r[0]), rtol=1e-10, atol=1e-15)


def test_remainder_is_third_order_and_tighter_than_affine():
    _, F = _graph()
    T, A = TaylorFunction(F), AffineFunction(F)
    c = np.array([[0.1, 0.2, -0.1]])
    errs = []
    for s in (0.2, 0.1, 0.05):
        (t,) = T(c, np.full((1, 3), s))
        (af,) = A(c, np.full((1, 3), s))
        assert (t.error[:, 0] < af.error[:, 0]).all()
        errs.append(t.error[:, 0].max())
    assert errs[0] / errs[1] > 6.0 and errs[1] / errs[2] > 6.0  # ≈ 8 for a cubic remainder


def test_undefined_ranges_poison_the_model():
    u = ca.SX.sym("u", 1)
    F = ca.Function("f", [u], [ca.vertcat(1.0 / u[0], ca.sqrt(u[0]), u[0] * 2.0)])
    (form,) = TaylorFunction(F)(np.array([[0.5], [0.5]]), np.array([[0.6], [0.1]]))
    assert np.isinf(form.error[:2, 0]).all() and np.isfinite(form.error[2, 0])  # the range [-0.1, 1.1] reaches 0
    assert np.isfinite(form.error[:, 1]).all()


def test_unsupported_operation_is_refused():
    u = ca.SX.sym("u", 1)
    with pytest.raises(CodegenError):
        TaylorFunction(ca.Function("f", [u], [ca.exp(u)]))
