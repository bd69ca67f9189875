"""Worst case by NLP (toolkit.analysis.robust.worstcase): never above brute force, re-verified."""

import numpy as np
import pytest

from toolkit.analysis.robust.worstcase import VERIFY_TOL, WorstCaseProblem, condition_value, sampled_minimum, worst_case
from toolkit.errors import InputError
from toolkit.spec.system_file import load_system

#: a worst case may tie the brute-force minimum to within rounding
TIE_TOL = 1e-9


@pytest.fixture(scope="module")
def system():
    return load_system(None)


@pytest.mark.parametrize("output", ["left", "cover", "insertion"])
def test_worst_case_sym_is_attained_and_verified(system, output):
    wc = worst_case(system, output, "sym")
    assert wc.verified
    th = np.array(wc.theta)
    # inside the box
    assert np.all(th >= system.box.lo - 1e-12) and np.all(th <= system.box.hi + 1e-12)
    # attained: the CasADi Function gives the same value at theta (independent of the numpy path used inside)
    M = system.evaluate(th[None])[output][0]
    assert abs(condition_value(M, "sym") - wc.value) <= VERIFY_TOL
    # below the nominal value and the seed samples
    assert wc.value <= wc.sampled_value + TIE_TOL
    assert wc.value <= condition_value(system.evaluate(system.box.nominal()[None])[output][0], "sym")


def test_eig_worst_case_is_not_below_sym_worst_case(system):
    # Re λ = Re(v* M v) ≥ λ_min(sym M) for every θ, so min over the box too; both are found, not proven,
    # but the NLP for "eig" must not report a value below a true lower bound of itself at its own θ.
    for out in ("left", "cover"):
        we = worst_case(system, out, "eig")
        th = np.array(we.theta)
        M = np.asarray(system.matrices(th)[out], float)
        assert we.value >= condition_value(M, "sym") - TIE_TOL
        assert we.verified


def test_rayleigh_nlp_matches_brute_force_in_one_dimension(system):
    # force sensor: only tilt and stiffness matter; the minimum of λ_min(sym M_wrist) is 0 (rank 1, eq. 27)
    wc = worst_case(system, "wrist", "sym")
    M = np.asarray(system.matrices(np.array(wc.theta))["wrist"], float)
    assert abs(wc.value) <= 1e-9 * np.abs(M).max()


def test_unknown_output_and_condition_are_user_errors(system):
    with pytest.raises(InputError):
        worst_case(system, "nope")
    with pytest.raises(InputError):
        worst_case(system, "left", "trace")
    with pytest.raises(InputError, match=r"^seed must be an integer ≥ 0, got -1$"):
        worst_case(system, "left", seed=-1)


def test_problem_uses_only_relevant_parameters(system):
    P = WorstCaseProblem(system, "left")
    assert [system.box.keys[i] for i in P.index] == [k for k in system.box.keys if k.startswith("left.")]


@pytest.mark.slow
def test_worst_case_never_above_best_of_a_million_random_samples(system):
    outs = ["left", "right", "cover", "insertion"]
    brute = sampled_minimum(system, 1_000_000, outputs=outs, conditions=("sym", "eig"), seed=12345)
    for o in outs:
        P = WorstCaseProblem(system, o)
        for c in ("sym", "eig"):
            wc = worst_case(system, o, c, problem=P)
            assert brute[o][c]["n"] == 1_000_000
            assert wc.value <= brute[o][c]["value"] + TIE_TOL, (o, c, wc.value, brute[o][c]["value"])


def test_worst_case_of_a_scaled_box_keeps_relative_errors_physical():
    # ×4: the default's depth and focal scale errors would reach −120 %; the search stays at or above −99.9 %
    from toolkit.paper.calibration import PHYSICAL_SCALE_MIN

    system = load_system()
    wc = worst_case(system, "left", scale=4.0, n_samples=16, n_starts=1)
    rel = [v for p, v in zip(system.box.params, wc.theta, strict=True) if p.name.endswith("_scale")]
    assert min(rel) >= PHYSICAL_SCALE_MIN - 1e-12
    assert wc.lo[list(system.box.keys).index("left.depth_scale")] == PHYSICAL_SCALE_MIN     # the box it reports
