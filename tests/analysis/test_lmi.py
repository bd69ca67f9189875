"""κ design and Lyapunov certificates (toolkit.analysis.lmi), re-verified independently."""

import numpy as np
import pytest

from toolkit.analysis import lmi
from toolkit.errors import InputError
from toolkit.spec.system_file import load_system

#: solver answers vs brute force / NumPy
SOLVER_TOL = 1e-5


@pytest.fixture(scope="module")
def samples():
    s = load_system()
    th = np.vstack([s.box.nominal(), s.box.sample(64, seed=5)])
    return s, s.evaluate(th)


def test_kappa_sdp_matches_brute_force_grid(samples):
    _, M = samples
    wd = lmi.design_weights(M, ["left", "right"], kappa_min=0.05, baseline={"left": 0.5, "right": 0.5})
    assert wd.verified
    assert sum(wd.weights.values()) == pytest.approx(1.0, abs=1e-12)
    assert min(wd.weights.values()) >= 0.05 - 1e-9
    grid = np.linspace(0.05, 0.95, 1801)
    brute = np.array([lmi.combined_margin(M, {"left": k, "right": 1 - k}).min() for k in grid])
    # the SDP optimum is at least the best grid point and no better than the true max (grid step bound)
    assert wd.margin >= brute.max() - SOLVER_TOL
    assert wd.margin <= brute.max() + 1e-3
    assert wd.margin >= wd.baseline_margin - SOLVER_TOL


def test_kappa_min_infeasible_is_an_error(samples):
    _, M = samples
    with pytest.raises(InputError, match="infeasible"):
        lmi.design_weights(M, ["left", "right"], kappa_min=0.6)


def _jordan(a):
    M = np.eye(6)
    M[0, 1] = a
    return M


def test_common_lyapunov_when_p_equals_identity_fails():
    # M = [[1, a], [0, 1]]: λ_min(sym M) = 1 − a/2 < 0 for a > 2, yet P = diag(1, p), p > a²/4, works
    Ms = np.array([_jordan(a) for a in (5.0, 7.5, 10.0)])
    assert lmi.verify_continuous(np.eye(6), Ms) < 0
    cert = lmi.common_lyapunov(Ms)
    assert cert.verified and not cert.trivial
    assert "sampled set" in cert.label
    # independent NumPy re-check
    Q = np.swapaxes(Ms, 1, 2) @ cert.P + cert.P @ Ms
    assert np.linalg.eigvalsh(Q)[:, 0].min() >= lmi.CERT_MARGIN
    assert np.linalg.eigvalsh(cert.P)[0] >= 1 - SOLVER_TOL


def test_kappa_sdp_on_its_active_set_is_the_sdp_over_every_sample(samples):
    """The active-set SDP (a few dozen cones, grown by the violated samples) has the optimum of the SDP
    with one cone per sample, posed here directly."""
    import cvxpy as cp

    _, M = samples
    sensors = ["left", "right", "wrist"]
    wd = lmi.design_weights(M, sensors, kappa_min=0.05)
    S = [lmi.sym(np.asarray(M[s], float)) for s in sensors]
    k, t = cp.Variable(3), cp.Variable()
    cons = [cp.sum(k) == 1, k >= 0.05]
    for j in range(S[0].shape[0]):
        A = sum(k[i] * S[i][j] for i in range(3))
        cons.append(0.5 * (A + A.T) >> t * np.eye(6))
    cp.Problem(cp.Maximize(t), cons).solve(solver="CLARABEL")
    assert wd.margin == pytest.approx(float(t.value), abs=SOLVER_TOL)
    full = lmi.combined_margin(M, dict(zip(sensors, np.asarray(k.value), strict=True))).min()
    assert wd.margin >= full - SOLVER_TOL


def test_kappa_sdp_active_set_grows_until_every_sample_holds(samples, monkeypatch):
    """From 1 sample the first answer violates others: the set grows, and the answer (with the tie-break)
    is that of the full SDP."""
    _, M = samples
    sensors = ["left", "right", "wrist"]
    full = lmi.design_weights(M, sensors, kappa_min=0.05, baseline={"left": 0.4, "right": 0.4, "wrist": 0.2},
                              tie_rtol=0.05)
    sizes = []
    real = lmi.solve_sdp

    def spy(prob, what, first=None):
        sizes.append(sum(1 for c in prob.constraints if c.__class__.__name__ == "PSD"))
        return real(prob, what, first)

    monkeypatch.setattr(lmi, "ACTIVE_START", 1)
    monkeypatch.setattr(lmi, "solve_sdp", spy)
    small = lmi.design_weights(M, sensors, kappa_min=0.05, baseline={"left": 0.4, "right": 0.4, "wrist": 0.2},
                               tie_rtol=0.05)
    assert sizes[0] == 1 and max(sizes) > 1           # it grew
    assert max(sizes) < next(iter(M.values())).shape[0]   # and never needed every sample
    assert small.verified and small.margin == pytest.approx(full.margin, abs=SOLVER_TOL)
    for s in sensors:
        assert small.weights[s] == pytest.approx(full.weights[s], abs=1e-4)


def test_common_lyapunov_trivial_when_paper_test_holds():
    cert = lmi.common_lyapunov(np.array([np.eye(6) * 2.0]))
    # ė = −λ·2e: √V = ‖e‖ decays at rate 2 per unit λ
    assert cert.trivial and cert.margin == pytest.approx(2.0)


def test_discrete_lyapunov_non_normal_contraction():
    # ρ(Φ) = 0.5 but ‖Φ‖ > 1: P = I fails, a weighted P works
    Phis = np.array([[[0.5, a], [0.0, 0.5]] for a in (1.5, 2.0)])
    assert lmi.verify_discrete(np.eye(2), Phis) > 1
    cert = lmi.discrete_lyapunov(Phis)
    assert cert.verified and not cert.trivial
    r = lmi.verify_discrete(cert.P, Phis)
    for F in Phis:   # Φᵀ P Φ ⪯ r² P, checked again with NumPy
        assert np.linalg.eigvalsh(r * r * cert.P - F.T @ cert.P @ F)[0] >= -1e-8
    assert r < 1


def test_discrete_sdp_has_the_optimum_of_the_schur_form():
    """``r²P − ΦᵀPΦ ⪰ 0`` (n × n cones) and the Schur form ``[[r²P, ΦᵀP], [PΦ, P]] ⪰ 0`` (2n × 2n) are
    the same set for P ≻ 0: the same minimum trace, and the answer meets the Schur form's constraint."""
    import cvxpy as cp

    rng = np.random.default_rng(2)
    n = 5
    Q = np.linalg.qr(rng.normal(size=(n, n)))[0]
    T = np.triu(rng.normal(scale=0.8, size=(n, n)), 1) + np.diag(rng.uniform(-0.6, 0.6, n))
    # stable, non-normal (‖Φ‖ > 1 > ρ(Φ)) samples around one Φ, as the calibration errors give
    Phis = np.array([Q @ T @ Q.T + 0.03 * rng.normal(size=(n, n)) for _ in range(6)])
    assert lmi.verify_discrete(np.eye(n), Phis) > 1
    rho = float(np.abs(np.linalg.eigvals(Phis)).max())
    r = 0.5 * (1 + rho)
    P, status = lmi._discrete_sdp(Phis, r, "CLARABEL")
    assert status == "optimal"
    Ps = cp.Variable((n, n), symmetric=True)
    cons = [Ps >> np.eye(n), Ps << lmi.P_COND * np.eye(n)]
    for F in Phis:
        blk = cp.bmat([[r * r * Ps, F.T @ Ps], [Ps @ F, Ps]])
        cons.append(0.5 * (blk + blk.T) >> 0)
    schur = cp.Problem(cp.Minimize(cp.trace(Ps) / n), cons)
    schur.solve(solver="CLARABEL")
    assert np.trace(P) / n == pytest.approx(schur.value, rel=1e-5)
    for F in Phis:
        big = np.block([[r * r * P, F.T @ P], [P @ F, P]])
        assert np.linalg.eigvalsh(0.5 * (big + big.T))[0] >= -1e-6 * np.abs(big).max()


def test_discrete_lyapunov_rejects_an_unstable_sample():
    cert = lmi.discrete_lyapunov(np.array([[[1.1, 0.0], [0.0, 0.2]]]))
    assert not cert.verified


def test_reduce_lifted_keeps_the_spectrum():
    rng = np.random.default_rng(0)
    A = 0.3 * rng.standard_normal((2, 4, 4))
    A[:, :, 3] = 0.0
    R = lmi.reduce_lifted(A)
    assert R.shape == (2, 3, 3)
    for a, r in zip(A, R):
        e1 = np.sort(np.abs(np.linalg.eigvals(a)))[1:]
        np.testing.assert_allclose(e1, np.sort(np.abs(np.linalg.eigvals(r))), atol=1e-12)


# ---------------------------------------------------------------------------
# solver failures: CLARABEL, then SCS, then the balanced problem; else SolverError
# ---------------------------------------------------------------------------
def _failing(monkeypatch, failing):
    """Make the named solvers raise like CLARABEL's numerical breakdown; returns the list of attempts."""
    import cvxpy as cp

    tried = []
    real = lmi._solve

    def fake(prob, solver):
        tried.append(solver)
        if solver in failing:
            raise cp.error.SolverError(f"Solver '{solver}' failed. Try another solver.")
        real(prob, solver)

    monkeypatch.setattr(lmi, "_solve", fake)
    return tried


_NON_NORMAL = np.array([[[0.5, a], [0.0, 0.5]] for a in (1.5, 2.0)])


def test_discrete_lyapunov_falls_back_to_scs(monkeypatch):
    tried = _failing(monkeypatch, {"CLARABEL"})
    cert = lmi.discrete_lyapunov(_NON_NORMAL)
    assert tried == ["CLARABEL", "CLARABEL", "SCS"]       # CLARABEL as posed, balanced, then SCS
    assert cert.solver == "SCS" and cert.status == "optimal"
    # SCS is less accurate: the answer counts only as NumPy re-verifies it
    assert cert.verified == (lmi.verify_discrete(cert.P, _NON_NORMAL) < 1 - lmi.CERT_MARGIN)
    assert cert.verified


def test_discrete_lyapunov_solves_the_balanced_problem_when_the_posed_one_fails(monkeypatch):
    # the problem as posed fails; the balanced one (Φ̃ = D⁻¹ΦD) is solved by the same solver, P = D⁻ᵀP̃D⁻¹ re-verified
    import cvxpy as cp

    Phis = np.array([[[0.5, 1e3 * a], [0.0, 0.5]] for a in (1.5, 2.0)])
    D = lmi._balancing(Phis)
    assert not np.allclose(np.diag(D), 1.0)
    seen = []
    real = lmi._discrete_sdp

    def posed_fails(X, r, solver):
        seen.append((solver, bool(np.allclose(X, Phis))))
        if np.allclose(X, Phis):
            raise cp.error.SolverError(f"Solver '{solver}' failed. Try another solver.")
        return real(X, r, solver)

    monkeypatch.setattr(lmi, "_discrete_sdp", posed_fails)
    cert = lmi.discrete_lyapunov(Phis)
    assert seen == [("CLARABEL", True), ("CLARABEL", False)]
    assert cert.solver == "CLARABEL" and cert.status.endswith("(balanced)")
    assert cert.verified
    assert lmi.verify_discrete(cert.P, Phis) == pytest.approx(1 - cert.margin)
    for F in Phis:
        assert np.linalg.eigvalsh(cert.P - F.T @ cert.P @ F)[0] > 0


def test_every_solver_failing_is_a_solver_error(monkeypatch):
    from toolkit.errors import SolverError

    tried = _failing(monkeypatch, {"CLARABEL", "SCS"})
    with pytest.raises(SolverError) as exc:
        lmi.discrete_lyapunov(_NON_NORMAL)
    assert tried == ["CLARABEL", "CLARABEL", "SCS", "SCS"]
    assert str(exc.value) == ("discrete Lyapunov SDP (2 samples, 2 states): CLARABEL: Solver 'CLARABEL' failed; "
                              "CLARABEL (balanced): Solver 'CLARABEL' failed; SCS: Solver 'SCS' failed; "
                              "SCS (balanced): Solver 'SCS' failed")
    with pytest.raises(SolverError, match=r"^common Lyapunov SDP \(2 samples\): CLARABEL: Solver 'CLARABEL' failed; SCS"):
        lmi.common_lyapunov(np.array([_jordan(a) for a in (5.0, 7.5)]))


def test_kappa_design_falls_back_to_scs(samples, monkeypatch):
    _, M = samples
    ref = lmi.design_weights(M, ["left", "right"], kappa_min=0.05)
    tried = _failing(monkeypatch, {"CLARABEL"})
    wd = lmi.design_weights(M, ["left", "right"], kappa_min=0.05)
    assert tried == ["CLARABEL", "SCS"] and wd.solver == "SCS"
    assert wd.verified
    assert wd.margin == pytest.approx(ref.margin, rel=1e-3)


def test_a_definite_infeasible_answer_is_not_retried(monkeypatch):
    import cvxpy as cp

    tried = _failing(monkeypatch, set())
    x = cp.Variable()
    prob = cp.Problem(cp.Minimize(x), [x >= 1, x <= 0])
    assert lmi.solve_sdp(prob, "infeasible LP") == "CLARABEL"
    assert prob.status == "infeasible" and tried == ["CLARABEL"]


def test_directional_kappa_design_is_the_max_min_of_the_directional_margins():
    """The LP of a 2.5-D combination against a brute-force search over κ (two sensors): the max over κ of
    min_j ξ_jᵀ (κ M_1[j] + (1 − κ) M_2[j]) ξ_j."""
    from toolkit.analysis import lmi

    rng = np.random.default_rng(3)
    N = 40
    D = rng.normal(size=(N, 6))
    D /= np.linalg.norm(D, axis=1, keepdims=True)
    Ms = {"a": np.eye(6) + 0.8 * rng.normal(size=(N, 6, 6)), "b": np.eye(6) + 0.5 * rng.normal(size=(N, 6, 6))}
    wd = lmi.design_weights(Ms, ["a", "b"], 0.05, directions=D)
    a = np.einsum("ni,nij,nj->n", D, Ms["a"], D)
    b = np.einsum("ni,nij,nj->n", D, Ms["b"], D)
    k = np.linspace(0.05, 0.95, 90001)
    best = np.max(np.min(np.outer(k, a) + np.outer(1 - k, b), axis=1))
    assert wd.verified and wd.margin == pytest.approx(best, abs=1e-6)
    assert wd.margin == pytest.approx(float(lmi.combined_margin(Ms, wd.weights, D).min()), abs=1e-12)
