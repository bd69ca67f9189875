"""A failing SDP solver is a verdict of the study, never a traceback (toolkit.errors.SolverError caught at the boundary)."""

import numpy as np
import pytest

from toolkit.analysis import lmi
from toolkit.errors import SolverError
from toolkit.study import check as chk
from toolkit.study import tune as tn

_FAIL = "discrete Lyapunov SDP (8 samples, 30 states): CLARABEL: Solver 'CLARABEL' failed; SCS: Solver 'SCS' failed"


def _stable_phis(n=4, N=10, seed=0):
    """Upper-triangular Φ_j, ρ = 0.5, ‖Φ_j‖ > 1: P = I fails, a common P exists."""
    rng = np.random.default_rng(seed)
    A = np.triu(rng.uniform(0.5, 0.7, (N, n, n)), k=1)
    A[:, np.arange(n), np.arange(n)] = 0.5
    return A


def test_certify_retries_with_half_the_samples(monkeypatch):
    Phi = _stable_phis()
    sizes = []
    real = lmi.discrete_lyapunov

    def fails_on_four_or_more(P, r=None):
        sizes.append(len(P))
        if len(P) in (8, 4):
            raise SolverError(_FAIL)
        return real(P, r)

    monkeypatch.setattr(lmi, "discrete_lyapunov", fails_on_four_or_more)
    cert, idx, r_all = tn._certify(Phi, 8)
    assert sizes[:3] == [8, 4, 2]
    assert cert.verified and not cert.trivial and r_all < 1
    # the samples kept are the worst ones by spectral radius
    worst = np.argsort(-np.abs(np.linalg.eigvals(Phi)).max(axis=1), kind="stable")
    assert len(idx) >= 2 and set(idx[:2]) <= set(range(len(Phi)))
    assert idx[:2] == [int(j) for j in worst[:2]]
    assert r_all == pytest.approx(max(lmi.verify_discrete(cert.P, Phi[j:j + 1]) for j in range(len(Phi))))


def test_certify_keeps_the_first_p_when_the_added_samples_break_the_solver(monkeypatch):
    Phi = _stable_phis()
    real = lmi.discrete_lyapunov

    def fails_on_more_than_two(P, r=None):
        if len(P) > 2:
            raise SolverError(_FAIL)
        return real(P, r)

    monkeypatch.setattr(lmi, "discrete_lyapunov", fails_on_more_than_two)
    cert, idx, r_all = tn._certify(Phi, 2)
    assert len(idx) == 2 and cert.P is not None
    assert r_all == pytest.approx(max(lmi.verify_discrete(cert.P, Phi[j:j + 1]) for j in range(len(Phi))))


def test_certify_raises_when_one_sample_fails_too(monkeypatch):
    def always(P, r=None):
        raise SolverError(_FAIL)

    monkeypatch.setattr(lmi, "discrete_lyapunov", always)
    with pytest.raises(SolverError, match="CLARABEL"):
        tn._certify(_stable_phis(), 8)


def test_positivity_verdict_when_the_common_lyapunov_sdp_fails(monkeypatch):
    M = np.eye(6)[None].repeat(3, axis=0)
    M[:, 0, 1] = [5.0, 7.5, 10.0]     # λ_min(sym M) < 0: the SDP is needed

    def fails(Ms):
        raise SolverError("common Lyapunov SDP (3 samples): CLARABEL: failed; SCS: failed")

    monkeypatch.setattr(lmi, "common_lyapunov", fails)
    v = chk._positivity_verdict({"a": M}, {"a": 1.0})
    assert not v["holds"] and v["kind"] == "required"
    assert v["note"] == ("P = I fails; common Lyapunov P: not found (solver failed: common Lyapunov SDP (3 samples): "
                         "CLARABEL: failed; SCS: failed)")


@pytest.mark.slow
def test_tune_writes_the_design_when_every_lyapunov_solve_fails(monkeypatch, tmp_path):
    from toolkit.spec.design_file import load_design, save_design
    from toolkit.spec.system_file import load_system

    def always(P, r=None):
        raise SolverError(_FAIL)

    monkeypatch.setattr(lmi, "discrete_lyapunov", always)
    res = tn.tune(load_system(), tn.TuneOptions(samples=8, worst_cases=0, lyapunov_samples=2))
    v = res.design.verdicts
    for c in res.design.weights:
        assert not v[f"lyapunov_{c}"]["holds"] and v[f"lyapunov_{c}"]["kind"] == "certificate"
        assert v[f"lyapunov_{c}"]["note"] == f"lyapunov: not certified (solver failed: {_FAIL})"
        assert res.tables["lyapunov"][c]["status"] == "solver failed"
        assert "value" not in v[f"lyapunov_{c}"] and "margin" not in v[f"lyapunov_{c}"]   # no NaN in the file
    # the rest of the design is there and saved
    assert v["gain"]["holds"] and "damping_wrist" in v
    d = load_design(save_design(res.design, tmp_path / "d.toml"))
    assert d.verdicts["lyapunov_cover"]["note"].startswith("lyapunov: not certified (solver failed: ")


def test_a_lyapunov_verdict_without_a_finite_contraction_has_no_value():
    # P not found (infeasible SDP: r = ∞) — the design file holds finite numbers only
    v = tn._lyapunov_verdict(False, float("inf"), "not found")
    assert v == {"condition": tn.LYAPUNOV_CONDITION, "holds": False, "bound": 1.0,
                 "unit": "contraction of √V per period", "kind": "certificate", "sense": "<", "note": "not found"}
    v = tn._lyapunov_verdict(True, 0.99, "holds")
    assert list(v) == ["condition", "holds", "value", "bound", "margin", "unit", "kind", "sense", "note"]
    assert v["margin"] == pytest.approx(0.01)
