"""Contact-force bounds (toolkit.analysis.contact_force) against an independent discrete-time
simulation of the 1-D contact loop, and their use by the κ SDP, `tune` and `check`."""

import numpy as np
import pytest

from toolkit.analysis import contact_force as cf
from toolkit.analysis import lmi

TF, TV, TAU = 0.010, 0.080, 0.020     # force period, vision period, robot lag [s] (default system)


def _sim(lam, kc, kf, b, m, goal, k, p0, t_end, dz=0.0, delay=0, substeps=20):
    """The 1-D loop written here again, independently of cf.simulate_1d: semi-implicit (exact) lag update."""
    n_tick = round(t_end / TF)
    per_v = round(TV / TF)
    h = TF / substeps
    a = np.exp(-h / TAU)
    p, v, hc, queue, F = p0, 0.0, 0.0, [0.0] * (delay + 1), [k * max(p0, 0.0)]
    for t in range(n_tick):
        if t % per_v == 0:
            hc = m * (p - goal)
        tau = k * max(p, 0.0)
        tau = tau if tau > dz else 0.0
        queue.append(-lam * (kc * hc + kf * tau / b))
        u = queue.pop(0)
        for _ in range(substeps):
            v_new = u + (v - u) * a                       # exact first-order lag over h
            p += h * u + (v - u) * TAU * (1 - a)          # exact integral of v over h
            v = v_new
            F.append(k * max(p, 0.0))
    return np.array(F)


@pytest.mark.parametrize("kc,kf,b,k,dz", [(0.5, 0.5, 500.0, 4e5, 0.0), (0.94, 0.06, 1930.0, 4e5, 0.0),
                                         (0.8, 0.2, 100.0, 1e5, 0.0), (0.5, 0.5, 500.0, 2e5, 2.0)])
def test_quasi_static_force_is_the_equilibrium_of_the_1d_loop(kc, kf, b, k, dz):
    lam, m, delta = 0.1, 1.3, 0.005
    # stable at this λ: force-loop rate λκ_f k/b well below a_max
    assert lam * kf * k / b < 150
    F = _sim(lam, kc, kf, b, m, delta, k, 0.0, t_end=12.0 / (lam * min(kc * m, 1.0)), dz=dz)
    expect = cf.quasi_static_force(kc, kf, b, m, delta, k, dz)
    assert expect > dz
    assert F[-1] == pytest.approx(expect, rel=1e-3)
    # and the library's own simulation agrees with this one
    G = cf.simulate_1d(lam, kc, kf, b, m, delta, k, TF, TV, TAU, 0.0, 12.0 / (lam * min(kc * m, 1.0)), dz)["force_N"]
    assert G[-1] == pytest.approx(expect, rel=1e-3)


def test_quasi_static_series_form_is_below_the_ratio_form():
    # F_qs = κ_c m δ / (κ_c m/k + κ_f/b) ≤ (κ_c/κ_f) b m δ, equal as k → ∞
    for kc, kf, b in [(0.5, 0.5, 500.0), (0.9, 0.1, 2000.0)]:
        f = cf.quasi_static_force(kc, kf, b, 1.0, 0.005, 4e5)
        assert f <= kc / kf * b * 0.005
        assert cf.quasi_static_force(kc, kf, b, 1.0, 0.005, 1e12) == pytest.approx(kc / kf * b * 0.005, rel=1e-6)


@pytest.mark.slow
@pytest.mark.parametrize("delay", [0, 1])
def test_impact_bound_holds_and_is_not_vacuous_on_the_1d_loop(delay):
    ratios = []
    for lam in (0.02, 0.1, 0.5, 2.0):
        for kc, kf in ((0.5, 0.5), (0.94, 0.06), (0.8, 0.2)):
            for k in (1e5, 4e5):
                for b in (20.0, 100.0, 500.0, 2000.0):
                    for dz in (0.0, 5.0):
                        if lam * kf * k / b > 60:      # keep to stable force loops (a_max ≈ 218 1/s, 75 with delay)
                            continue
                        e_a, m = 0.03, 1.0
                        # worst case: the tool touches the surface while the vision residual is e_a
                        # (the goal e_a beyond the surface), after an approach from 2 mm away
                        F = _sim(lam, kc, kf, b, m, e_a - 0.002, k, -0.002, t_end=min(40.0, 6 / (lam * kc)), dz=dz,
                                 delay=delay)
                        bound = cf.impact_force(lam, kc, kf, b, m, e_a, k, cf.reaction_time(TF, TAU, delay), dz)
                        ratios.append(F.max() / bound)
    ratios = np.array(ratios)
    assert ratios.max() <= 1.0
    assert np.median(ratios) >= 0.4     # a bound, but within a factor ~2 of the simulated peak


def test_force_ratio_bound_is_exact_at_the_limit():
    b, m, delta, k, fmax = 500.0, 1.2, 0.005, 4e5, 20.0
    r = cf.min_force_ratio(b, m, delta, k, fmax)
    kc = 1.0 / (1.0 + r)
    assert cf.quasi_static_force(kc, r * kc, b, m, delta, k) == pytest.approx(fmax, rel=1e-9)
    assert cf.quasi_static_force(kc, 0.9 * r * kc, b, m, delta, k) > fmax
    assert cf.max_damping(kc, r * kc, m, delta, k, fmax) == pytest.approx(b, rel=1e-9)
    lam = cf.max_gain_impact(0.5, 0.5, 100.0, m, 0.035, k, 0.03, fmax, 5.0)
    assert cf.impact_force(lam, 0.5, 0.5, 100.0, m, 0.035, k, 0.03, 5.0) == pytest.approx(fmax, rel=1e-9)


def test_kappa_sdp_respects_the_force_weight_bound():
    # a camera with full-rank M and a point contact with rank-1 M_f: the plain SDP starves the force sensor
    rng = np.random.default_rng(1)
    N = 12
    cam = np.stack([np.eye(6) + 0.1 * rng.standard_normal((6, 6)) for _ in range(N)])
    n = np.array([0, 0, 1, 0, 0, 0.0])
    force = np.stack([np.outer(n, n) * (1 + 0.2 * rng.random()) for _ in range(N)])
    Ms = {"cam": cam, "wrist": force}
    free = lmi.design_weights(Ms, ["cam", "wrist"], 0.01)
    r = 0.4
    assert free.weights["wrist"] < r * free.weights["cam"]
    con = lmi.design_weights(Ms, ["cam", "wrist"], 0.01, ratio_min=("wrist", ["cam"], r))
    assert con.weights["wrist"] >= r * con.weights["cam"] * (1 - 1e-6)
    assert con.margin <= free.margin + 1e-9
    # brute force over κ on the constraint set: the SDP's margin is the best
    best = max(float(lmi.combined_margin(Ms, {"cam": 1 - x, "wrist": x}).min())
               for x in np.linspace(r / (1 + r), 0.99, 400))
    assert con.margin >= best - 1e-4


# ---------------------------------------------------------------------------
# tune and check on the default system (small sample set)
# ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def tuned(tmp_path_factory):
    from toolkit.spec.design_file import save_design
    from toolkit.spec.system_file import load_system
    from toolkit.study.tune import TuneOptions, tune

    res = tune(load_system(), TuneOptions(samples=16, worst_cases=0, lyapunov_samples=0))
    path = tmp_path_factory.mktemp("contact") / "design.toml"
    save_design(res.design, path)
    return res, path


def _edit(path, tmp_path, old, new):
    text = path.read_text()
    assert old in text
    out = tmp_path / "edited.toml"
    out.write_text(text.replace(old, new, 1))
    return out


@pytest.mark.slow
def test_tuned_design_bounds_the_contact_force(tuned):
    res, _ = tuned
    d = res.design
    v = d.verdicts
    fmax = d.assumptions["max_contact_force_N"]
    for kind in ("static", "impact"):
        x = v[f"contact_{kind}_insertion"]
        assert x["holds"] and x["bound"] == fmax and x["margin"] == pytest.approx(fmax - x["value"])
    # λ within both the sampled-data limit and the impact bound (the latter with the force margin)
    assert d.gain < v["gain"]["bound"]
    assert v["contact_impact_insertion"]["value"] <= fmax / 1.25 * (1 + 1e-6)
    # the SDP's κ respects κ_f ≥ r_min κ_c (r_min with the system's damping)
    w = d.weights["insertion"]
    r = res.tables["contact"]["insertion"]["r_min"]
    assert r > 0 and w["wrist"] >= r * w["right"] * (1 - 1e-5)


@pytest.mark.slow
def test_check_rejects_kappa_f_too_small_or_gain_too_high_for_contact(tuned, tmp_path):
    import tomllib

    from toolkit.cli import main

    res, path = tuned
    assert main(["check", str(path)]) == 0
    d = res.design
    w = d.weights["insertion"]
    doc = tomllib.loads(path.read_text())
    assert doc["combinations"]["insertion"]["wrist"] == w["wrist"]
    # κ_f starved (the SDP's unconstrained answer on the old system was wrist 0.06)
    bad_k = _edit(path, tmp_path, f"right = {w['right']!r}\nwrist = {w['wrist']!r}", "right = 0.99\nwrist = 0.01")
    from toolkit.spec.design_file import load_design
    from toolkit.study.tune import check

    rep = check(load_design(bad_k))
    assert "contact_impact_insertion" in rep["failed"]
    assert main(["check", str(bad_k)]) == 1
    # λ 1.5× higher: still inside the sampled-data limit (gain margin 2), but the impact force exceeds F_max
    g = d.gain
    bad_l = _edit(path, tmp_path, f"gain = {g!r}", f"gain = {1.5 * g!r}")
    assert d.adaptive is None                       # contact tasks: tune writes a fixed λ
    rep = check(load_design(bad_l))
    assert rep["failed"] == ["contact_impact_insertion"]
    assert rep["verdicts"]["contact_impact_insertion"]["value"] > d.assumptions["max_contact_force_N"]
    assert main(["check", str(bad_l)]) == 1
