"""The second-order Taylor-model bound of taskfn certify: never above a sampled value, tighter than affine alone."""


import casadi as ca
import numpy as np
import pytest
import sympy as sp
from scipy.optimize import minimize

from toolkit.analysis.robust.certify import CellBounder, certification_matrix, certify
from toolkit.analysis.robust.worstcase import WorstCaseProblem, condition_value
from toolkit.cli import main
from toolkit.spec.system_file import load_system


@pytest.fixture(scope="module")
def system():
    return load_system(None)


def _bounder(system, output):
    P = WorstCaseProblem(system, output)
    M = certification_matrix(system, output, P.theta_sx)
    lo = system.box.lo[P.index] / P.span
    hi = system.box.hi[P.index] / P.span
    return CellBounder(ca.Function("M", [P.u], [M])), lo, hi


@pytest.mark.parametrize("output", ["left", "wrist"])
def test_taylor_bound_is_below_the_sampled_minimum_on_random_cells(system, output, random_cells):
    b, lo, hi = _bounder(system, output)
    rng = np.random.default_rng(21)
    n_cells = 48
    c, r, _ = random_cells(lo, hi, n_cells, rng)
    lb_t = b.taylor_bound(c - r, c + r)
    lb, _ = b.bound(c - r, c + r)
    assert (lb >= lb_t).all()
    for k in range(n_cells):
        E = rng.uniform(-1.0, 1.0, (400, lo.size))
        E[:16] = np.sign(E[:16])  # vertices, where λ_min is often smallest
        assert lb[k] <= b.point(c[k] + r[k] * E).min()
    assert np.isfinite(lb_t).sum() >= n_cells // 3  # informative on cells up to a good part of the box


def _planted():
    """``M(t)`` 2 × 2 with a division, a square root, a product and a sine; its exact ``λ_min`` by sympy."""
    t0, t1 = sp.symbols("t0 t1")
    a = 1 / (sp.Rational(5, 4) + t0) + sp.Rational(3, 10) * t1**2
    c = sp.sqrt(2 + t0 * t1) - sp.sin(t1) / 2
    b = sp.Rational(1, 5) * t0 * t1 + sp.Rational(1, 10)
    lam = (a + c) / 2 - sp.sqrt(((a - c) / 2) ** 2 + b**2)  # the smaller eigenvalue of [[a, b], [b, c]]
    lam_f = sp.lambdify((t0, t1), lam, "numpy")
    t = ca.SX.sym("t", 2)
    cas = {t0: t[0], t1: t[1]}
    to_ca = sp.lambdify((t0, t1), [a, b, c], [{"sqrt": ca.sqrt, "sin": ca.sin}])
    A, B, C = to_ca(cas[t0], cas[t1])
    return ca.Function("planted", [t], [ca.vertcat(ca.horzcat(A, B), ca.horzcat(B, C))]), lam_f


def _true_min(lam_f, lo, hi):
    g = np.linspace(0.0, 1.0, 201)
    X, Y = np.meshgrid(lo[0] + g * (hi[0] - lo[0]), lo[1] + g * (hi[1] - lo[1]))
    V = lam_f(X, Y)
    k = np.unravel_index(np.argmin(V), V.shape)
    res = minimize(lambda x: lam_f(x[0], x[1]), [X[k], Y[k]], bounds=list(zip(lo, hi)), method="L-BFGS-B")
    return min(float(V[k]), float(res.fun))


def test_planted_minimum_is_bounded_and_tighter_than_affine_alone():
    F, lam_f = _planted()
    b = CellBounder(F)
    cells = {"wide, centred": ([-0.4, -0.5], [0.4, 0.5]), "wide, t1 < 0": ([0.1, -1.0], [0.9, 0.2]),
             "1/x steep": ([-0.8, 0.3], [-0.2, 0.9]), "small": ([0.3, 0.3], [0.4, 0.4])}
    gain = {}
    for name, (lo, hi) in cells.items():
        lo, hi = np.array([lo]), np.array([hi])
        true = _true_min(lam_f, lo[0], hi[0])
        lb_t = b.taylor_bound(lo, hi)[0]
        lb_a = b.affine_bound(lo, hi)[0][0]
        assert lb_t <= true and lb_a <= true and b.bound(lo, hi)[0][0] == max(lb_t, lb_a)
        gain[name] = (true - lb_a) / (true - lb_t)
    # the affine enclosure's min-range 1/x wins on the wide centred cell (both are kept), the Taylor model elsewhere
    assert gain["1/x steep"] > 2.0 and gain["wide, t1 < 0"] > 1.05 and gain["small"] > 2.0
    lo, hi = np.array([[0.3, 0.3]]), np.array([[0.4, 0.4]])
    assert _true_min(lam_f, lo[0], hi[0]) - b.taylor_bound(lo, hi)[0] < 1e-3


def test_full_box_of_left_at_half_scale_is_proven(system, capsys):
    cert = certify(system, "left", scale=0.5)
    assert cert.complete and cert.fractions["certified"] == 1.0 and len(cert.keys) == 11
    assert min(c.lower_bound for c in cert.cells) >= cert.margin
    assert main(["certify", "--of", "left", "--scale", "0.5"]) == 0
    assert capsys.readouterr().out.strip().splitlines()[-1].startswith("PROVEN")


def test_insertion_at_half_scale_is_proven_by_composition(system):
    # right camera + semidefinite wrist (eq. 27): the wrist gets a negative target from the camera's slack
    cert = certify(system, "insertion", scale=0.5, max_cells=20000)
    assert cert.method == "composition" and cert.complete
    t = {m.output: m.margin for m in cert.members}
    assert t["right"] > 0.0 > t["wrist"] and all(m.complete for m in cert.members)
    lb = cert.cells[0].lower_bound
    assert lb >= cert.margin
    sb = system.box.scaled(0.5)
    lo, hi = np.minimum(sb.lo, sb.hi), np.maximum(sb.lo, sb.hi)
    th = np.random.default_rng(8).uniform(lo, hi, (3000, system.box.dim))
    assert condition_value(system.evaluate(th)["insertion"], "sym").min() >= lb


def test_a_composition_whose_member_is_not_certified_in_the_budget_is_undecided(system, capsys):
    """'insertion' with 50 cells: the camera member is not certified at its target, so the combination is
    undecided by composition (its members named), without refining the 14-D combination directly."""
    cert = certify(system, "insertion", max_cells=50)
    assert cert.method == "composition" and not cert.complete and cert.fractions["undecided"] == 1.0
    assert not cert.members[-1].complete and cert.members[-1].output == "right"
    assert main(["certify", "--of", "insertion", "--max-cells", "50"]) == 1
    out = capsys.readouterr().out
    assert "FAIL  insertion: not proven by composition: right ≥" in out and "NOT PROVEN  insertion" in out


def test_a_combination_reuses_its_members_certified_in_the_same_run(system):
    """certify_report's memo: 'cover' after 'left' and 'right' takes their certificates (the same region,
    margin and budget) instead of certifying them again."""
    memo = {}
    left = certify(system, "left", scale=0.5, memo=memo)
    right = certify(system, "right", scale=0.5, memo=memo)
    cover = certify(system, "cover", scale=0.5, memo=memo)
    assert cover.complete and cover.method == "composition"
    assert cover.members[0] is left and cover.members[1] is right
    assert certify(system, "left", scale=0.5, memo=memo) is left
