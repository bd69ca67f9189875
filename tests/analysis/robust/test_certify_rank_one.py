"""The rank-one bound of a force sensor's M (eq. 26) and the compositions it decides (taskfn certify)."""

import json
import re

import casadi as ca
import numpy as np
import pytest

from toolkit.analysis.robust.certify import CellBounder, RankOneBounder, certification_matrix, certify
from toolkit.analysis.robust.worstcase import WorstCaseProblem, condition_value
from toolkit.cli import main
from toolkit.spec.system_file import default_system_path, load_system


@pytest.fixture(scope="module")
def system():
    return load_system(None)


def _variant(tmp_path_factory, multi_point: bool):
    """The default system with a wrist sensor whose a_j ∦ b_j: hand-eye errors of the sensor (W ≠ Ŵ) and,
    with ``multi_point``, an offset rotated sensor frame and two contact points."""
    s = default_system_path().read_text(encoding="utf-8")
    s = s.replace("stiffness_scale = [-0.5, 1.0]   # k from 1e5 to 4e5 N/m",
                  "stiffness_scale = [-0.5, 1.0]\nhandeye_x_mm = [-2.0, 2.0]\nhandeye_roll_deg = [-2.0, 2.0]")
    if multi_point:
        s = s.replace("pose = { xyz_mm = [0.0, 0.0, 0.0], rpy_deg = [0.0, 0.0, 0.0] }    # eT̂f",
                      "pose = { xyz_mm = [0.0, 20.0, 60.0], rpy_deg = [0.0, 0.0, 30.0] }")
        s = re.sub(r"\[force_sensors\.wrist\.contact\]  #.*?\n\n", (
            '[force_sensors.wrist.contact]\nmodel = "multi-point"\npoints = [\n'
            '  { position_mm = [10.0, 0.0, 100.0], normal = [0.0, 0.0, 1.0], stiffness_N_per_m = 1.0e5 },\n'
            '  { position_mm = [-10.0, 5.0, 100.0], normal = [0.0, 0.6, 0.8], stiffness_N_per_m = 1.0e5 },\n'
            ']\nfriction = 0.3\n\n'), s, flags=re.S)
    p = tmp_path_factory.mktemp("rank_one") / ("multi.toml" if multi_point else "offset.toml")
    p.write_text(s)
    return load_system(p)


@pytest.fixture(scope="module")
def multi(tmp_path_factory):
    return _variant(tmp_path_factory, True)


@pytest.fixture(scope="module")
def offset(tmp_path_factory):
    return _variant(tmp_path_factory, False)


def test_sym_of_rank_one_eigenvalues_and_the_scaled_square_bound():
    # eig sym(a bᵀ) = (aᵀb ± ‖a‖‖b‖)/2 and 0; −‖a/c − c b‖²/4 below the least, equal at c² = ‖a‖/‖b‖
    rng = np.random.default_rng(5)
    for _ in range(200):
        a, b = rng.normal(size=6) * rng.uniform(0.01, 10.0), rng.normal(size=6)
        lam = np.linalg.eigvalsh(0.5 * (np.outer(a, b) + np.outer(b, a)))[0]
        exact = 0.5 * (a @ b - np.linalg.norm(a) * np.linalg.norm(b))
        assert lam == pytest.approx(exact, abs=1e-12 * np.linalg.norm(a) * np.linalg.norm(b))
        c = rng.uniform(0.1, 10.0)
        assert -0.25 * np.sum((a / c - c * b) ** 2) <= lam + 1e-12
        cs = np.sqrt(np.linalg.norm(a) / np.linalg.norm(b))
        assert -0.25 * np.sum((a / cs - cs * b) ** 2) == pytest.approx(exact, rel=1e-9, abs=1e-12)


@pytest.mark.parametrize("which", ["default", "multi"])
def test_rank_one_terms_sum_to_the_matrix_of_eq26(system, multi, which):
    s = system if which == "default" else multi
    f = s.subsystems["wrist"]
    d = s.law.damping["wrist"]
    rng = np.random.default_rng(2)
    keys = [k.split(".", 1)[1] for k in s.box.keys if k.startswith("wrist.")]
    from toolkit.models.geometry import inv_transform, twist_transform

    W_hat_inv = twist_transform(inv_transform(f.eTf))
    for _ in range(10):
        e = {k: rng.uniform(-1.0, 1.0) for k in keys}
        m = f.matrices(e, d)
        ref = W_hat_inv @ np.diag(1.0 / d) @ m["K"] @ m["W"]  # eq. (26) from K (eq. 24-25) and the frames
        T = sum(k * np.outer(a, b) for k, a, b in f.rank_one_terms(e, d))
        assert np.abs(ref - T).max() <= 1e-12 * max(1.0, np.abs(ref).max())
        assert np.abs(np.asarray(f.M(e, d), float) - ref).max() <= 1e-12 * max(1.0, np.abs(ref).max())
    assert len(f.rank_one_terms({}, d)) == (1 if which == "default" else 2)


def _bounders(s):
    P = WorstCaseProblem(s, "wrist")
    M = certification_matrix(s, "wrist", P.theta_sx)
    generic = CellBounder(ca.Function("M", [P.u], [M]))
    terms = s.subsystems["wrist"].rank_one_terms(s.split(P.theta_sx)["wrist"], s.law.damping["wrist"])
    lo = s.box.lo[P.index] / P.span
    hi = s.box.hi[P.index] / P.span
    return RankOneBounder(generic, terms, P.u), generic, lo, hi


@pytest.mark.parametrize("which", ["offset", "multi"])
def test_rank_one_bound_is_below_the_sampled_minimum_and_close_to_it(offset, multi, which, random_cells):
    b, generic, lo, hi = _bounders(offset if which == "offset" else multi)
    rng = np.random.default_rng(11)
    n_cells = 40
    c, r, frac = random_cells(lo, hi, n_cells, rng)
    lb1 = b.rank_one_bound(c - r, c + r)
    lb, _ = b.bound(c - r, c + r)
    lbg, _ = generic.bound(c - r, c + r)
    assert (lb >= lb1).all() and (lb >= lbg).all() and np.isfinite(lb1).all()
    ratio = []
    for k in range(n_cells):
        E = rng.uniform(-1.0, 1.0, (400, lo.size))
        E[:32] = np.sign(E[:32])
        smin = b.point(c[k] + r[k] * E).min()
        assert lb[k] <= smin and smin < 0.0  # a_j ∦ b_j: the force sensor alone is indefinite here
        ratio.append(lb1[k] / smin)
    if which == "offset":
        # one term: the bound tracks the least eigenvalue (within 40 %, 15 % on the median cell) and is
        # tighter than the generic enclosures of M on the large cells (with two terms, Weyl's sum of the
        # terms' floors is looser, and the generic bound is often the one kept)
        assert max(ratio) < 1.4 and np.median(ratio) < 1.15
        big = frac.min(axis=1) > 0.3
        assert big.any() and (lb1[big] > lbg[big]).all()


def test_default_wrist_is_proven_semidefinite_in_one_cell(system, tmp_path, capsys):
    # eq. (27): sensor frame at the flange, a ∥ b for every normal tilt and stiffness: sym M ⪰ 0 exactly
    cert = certify(system, "wrist", margin=-1e-12)
    assert cert.complete and len(cert.cells) == 1 and -1e-20 <= cert.lower_bound <= 0.0
    # the API's condition at the default margin is refuted (λ_min = 0 < 1e-9: semidefinite, not definite) ...
    assert certify(system, "wrist", max_cells=20).fractions["refuted"] == 1.0
    # ... and `taskfn certify` requires what `taskfn report` requires of it: semidefinite to rounding
    out = tmp_path / "wrist.json"
    assert main(["certify", "--of", "wrist", "-o", str(out)]) == 0
    (r,) = json.loads(out.read_text())["results"]
    nominal = np.linalg.eigvalsh(np.asarray(system.evaluate(system.box.nominal()[None])["wrist"][0]))
    assert r["expected"] == "semidefinite" and r["complete"] and r["n_cells"] == 1
    assert r["margin"] == pytest.approx(-1e-9 * np.abs(nominal).max(), rel=1e-12) and r["lower_bound"] >= r["margin"]
    assert main(["certify", "--of", "wrist"]) == 0
    text = capsys.readouterr().out
    assert "wrist: certified semidefinite, λ_min(sym M) ≥ -" in text and text.strip().splitlines()[-1].startswith("PROVEN")


@pytest.mark.slow
def test_insertion_full_box_is_proven_with_the_default_budget(system, tmp_path, capsys):
    # the user's path: `taskfn certify --of insertion`, every option at its default
    out = tmp_path / "ins.json"
    assert main(["certify", "--of", "insertion", "-o", str(out)]) == 0
    rep = json.loads(out.read_text())
    (res,) = rep["results"]
    assert res["method"] == "composition" and res["complete"] and rep["verdict"]["holds"]
    m = {x["output"]: x for x in res["members"]}
    assert m["wrist"]["n_cells"] == 1 and m["wrist"]["lower_bound"] >= -1e-20
    assert m["right"]["complete"] and m["right"]["margin"] >= 2e-9 and len(res["keys"]) == 14
    lb = res["lower_bound"]
    assert lb >= 1e-9
    th = np.random.default_rng(9).uniform(system.box.lo, system.box.hi, (4000, system.box.dim))
    assert condition_value(system.evaluate(th)["insertion"], "sym").min() >= lb


def test_a_member_certified_earlier_at_a_lower_margin_is_reused_when_its_bound_suffices(system):
    memo = {}
    right = certify(system, "right", scale=0.5, memo=memo)
    ins = certify(system, "insertion", scale=0.5, memo=memo)
    assert ins.complete and ins.method == "composition"
    r = {x.output: x for x in ins.members}["right"]
    assert r.margin > right.margin and r.cells is right.cells  # the same proof, its least bound ≥ the new target
    assert right.lower_bound >= r.margin


def test_an_indefinite_force_member_is_certified_first_and_the_camera_covers_its_bound(offset):
    # hand-eye errors of the sensor make the wrist indefinite (a ∦ b); at a quarter of the box its rank-one
    # bound (< 0) is certified first and the camera's target rises by what it takes: Σ κ_i t_i ≥ margin
    cert = certify(offset, "insertion", scale=0.25, max_cells=400)
    assert cert.complete and cert.method == "composition"
    m = {x.output: x for x in cert.members}
    assert m["wrist"].complete and m["wrist"].lower_bound < 0.0 and m["wrist"].margin <= m["wrist"].lower_bound
    w = offset.combinations["insertion"]
    assert w["wrist"] * m["wrist"].lower_bound + w["right"] * m["right"].margin >= cert.margin
    lb = cert.cells[0].lower_bound
    sb = offset.box.scaled(0.25)
    th = np.random.default_rng(3).uniform(np.minimum(sb.lo, sb.hi), np.maximum(sb.lo, sb.hi), (3000, offset.box.dim))
    vals = condition_value(offset.evaluate(th)["wrist"], "sym")
    assert vals.min() < 0.0 and vals.min() >= m["wrist"].lower_bound
    assert condition_value(offset.evaluate(th)["insertion"], "sym").min() >= lb >= cert.margin


def _pair(tmp_path):
    """The default system with a second point-contact sensor (its own hand-eye errors) and the combination
    'pair' = ½ wrist + ½ wrist2, negative almost everywhere."""
    s = default_system_path().read_text(encoding="utf-8")
    block = s[s.index("[force_sensors.wrist]"):].replace("force_sensors.wrist", "force_sensors.wrist2")  # to the end
    block = block.replace("stiffness_scale = [-0.5, 1.0]   # k from 1e5 to 4e5 N/m",
                          "stiffness_scale = [-0.5, 1.0]\nhandeye_x_mm = [-20.0, 20.0]\nhandeye_roll_deg = [-20.0, 20.0]")
    s = s + "\n" + block + "\n[combinations.pair]\nwrist = 0.5\nwrist2 = 0.5\n"
    p = tmp_path / "pair.toml"
    p.write_text(s)
    return p


def test_a_fixed_member_is_bounded_at_its_point_and_a_false_combination_is_never_proven(tmp_path, capsys):
    # the first member fixed at θ = 0 (λ_min = 0 exactly), the second negative on most of its slice: no proof
    path = _pair(tmp_path)
    s = load_system(path)
    keys = ["wrist2.handeye_x_mm", "wrist2.handeye_roll_deg"]
    th = np.zeros((4000, s.box.dim))
    rng = np.random.default_rng(6)
    for k in keys:
        p = s.box.params[s.box.index(k)]
        th[:, s.box.index(k)] = rng.uniform(p.lo, p.hi, 4000)
    assert condition_value(s.evaluate(th)["pair"], "sym").min() < -1.0
    cert = certify(s, "pair", params=keys, margin=0.0, max_cells=200)
    assert not cert.complete and cert.fractions["certified"] < 1.0
    assert main(["certify", str(path), "--of", "pair", "--params", ",".join(keys), "--margin", "0"]) == 1
    assert "NOT PROVEN  pair" in capsys.readouterr().out
    # a combination that holds on its slice: the fixed wrist is a member certificate at its point (method "point")
    ins = certify(load_system(None), "insertion", params=["right.u0_px", "right.v0_px"])
    m = {x.output: x for x in ins.members}
    assert ins.complete and m["wrist"].method == "point" and m["wrist"].keys == ()
    w = load_system(None).combinations["insertion"]
    assert w["wrist"] * m["wrist"].lower_bound + w["right"] * m["right"].lower_bound >= ins.cells[0].lower_bound


def test_a_member_of_weight_zero_adds_nothing(tmp_path, capsys):
    s = default_system_path().read_text(encoding="utf-8")
    i = s.index("[combinations.insertion]")
    tail = s[i:]
    head = tail.split("\n\n", 1)[0]
    body = "[combinations.insertion]\nright = 1.0\nwrist = 0.0"
    p = tmp_path / "k0.toml"
    p.write_text(s[:i] + body + tail[len(head):])
    system = load_system(p)
    assert system.combinations["insertion"]["wrist"] == 0.0
    cert = certify(system, "insertion", scale=0.5)
    assert cert.complete and [x.output for x in cert.members] == ["right"]
    assert main(["certify", str(p), "--of", "insertion", "--scale", "0.5"]) == 0


def test_a_certificate_is_reused_only_when_complete_and_its_bound_reaches_the_margin(system):
    from toolkit.analysis.robust.certify import _recall

    memo = {}
    keys = ["left.u0_px", "left.v0_px"]
    low = certify(system, "left", params=keys, memo=memo)
    assert low.complete and 0.5 < low.lower_bound < 0.99
    key = next(iter(memo))
    assert _recall(memo, key, low.margin) is low
    assert _recall(memo, key, 0.5 * low.lower_bound).cells is low.cells                 # reached: reused
    assert _recall(memo, key, 1.01 * low.lower_bound) is None                           # not reached
    high = certify(system, "left", params=keys, margin=2.0, max_cells=8, memo=memo)       # incomplete
    assert not high.complete and _recall(memo, key, 1.5) is None
