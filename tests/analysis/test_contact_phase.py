"""The contact-phase equilibria (toolkit.analysis.contact_phase) against an independent planar simulation.

The reference integrates the combined law (eq. 10, 26, with the §5.2 dead-zone)
for a flange carrying a rigid peg whose corner touches a face (penalty
contact, regularised Coulomb friction) in the plane (t, n, θ), and reads where
the tip comes to rest; nothing of the module under test is used in it.
"""

from __future__ import annotations

import numpy as np
import pytest

from toolkit.analysis import contact_force as cfm
from toolkit.analysis import contact_phase as cp
from toolkit.models.contact import PegInHole

SQ2 = np.sqrt(2.0)

WP = PegInHole()


def gains(b=500.0, dzf=2.0, dzr=0.2, mu=0.3, k=2e5, lam=0.1, br=5.0):
    return cp.ContactGains(lam=lam, kappa_c=0.5, kappa_f=0.5, b_force=b, b_torque=br, dz_force=dzf, dz_torque=dzr,
                           m_t=1.0, m_n=1.0, m_r=1.0, mu=mu, k=k)


def planar_face(g: cp.ContactGains, wp: PegInHole, x0: float, rho: float, t_end: float = 250.0, dt: float = 1e-3):
    """Independent planar model: returns (tip offset from the axis [m], normal force [N], tilt [rad]) at rest.

    Flange error x = (p_t, p_n, θ) (goal 0), its velocity v = −λ(κ_c x + κ_f B⁻¹ dz(τ)); the contact
    point c = (ρ, r) in the flange frame (far side from the hole, r = tip offset), the face at n = r − d;
    τ = (f_t, f_n, m) the tool's force on the face at the sensor, m = c_t f_n − c_n f_t.
    """
    r, d = wp.tip_offset, wp.insertion_depth
    p = np.array([x0, -d, 0.0])
    v_eps = 1e-6
    vc_t = 0.0
    b = np.array([g.b_t, g.b_force, g.b_torque])
    dz = np.array([g.dz_force, g.dz_n, g.dz_torque])
    for _ in range(int(t_end / dt)):
        c, s = np.cos(p[2]), np.sin(p[2])
        cw = np.array([rho * c - r * s, rho * s + r * c])          # R(θ)·(ρ, r)
        pen = p[1] + cw[1] - (r - d)
        N = g.k * pen if pen > 0 else 0.0
        ft = g.mu * N * np.tanh(vc_t / v_eps)                      # along the motion of the contact point
        tau = np.array([ft, N, cw[0] * N - cw[1] * ft])
        tau = np.where(np.abs(tau) > dz, tau, 0.0)
        v = -g.lam * (g.kappa_c * p + g.kappa_f * tau / b)
        vc_t = v[0] - v[2] * cw[1]                                  # t-velocity of the contact point
        p = p + dt * v
    tip_t = p[0] - r * np.sin(p[2])
    return tip_t, N, p[2]


def test_eq28_face_normal_force_is_the_quasi_static_force():
    g = gains()
    f = cp.face_equilibrium(g, WP)
    assert f.normal_force == pytest.approx(cfm.quasi_static_force(0.5, 0.5, 500.0, 1.0, WP.insertion_depth, 2e5, 2.0))
    assert f.friction_force == pytest.approx(0.3 * f.normal_force)


@pytest.mark.parametrize("b, dzf, dzr", [(500.0, 2.0, 0.2), (500.0, 4.5, 0.2), (150.0, 2.0, 0.3)])
def test_eq28_face_rest_offset_matches_the_planar_simulation(b, dzf, dzr):
    g = gains(b=b, dzf=dzf, dzr=dzr)
    rho = 0.015
    f = cp.face_equilibrium(g, WP, lever=rho)
    tip, N, tilt = planar_face(g, WP, x0=0.030, rho=rho)
    assert N == pytest.approx(f.normal_force, rel=0.05)
    # the rest offset lies between the bounds (friction relaxed … at its limit), to the planar model's creep
    assert f.x_rest_min - 0.3e-3 <= tip <= f.x_rest + 0.3e-3
    assert -tilt <= f.tilt + np.radians(0.1)
    if f.slides_in or f.x_rest_min >= WP.lead_in:      # the bounds agree: the verdict is the simulation's
        assert f.slides_in == (tip < WP.lead_in)


def test_tip_offset_uses_the_rodrigues_rotation_of_the_geometry_module():
    from toolkit.models.geometry import angvec2r

    x = np.array([0.01, -0.02, -0.05, 0.05, -0.08, 0.02])
    r = np.array([0.0, 0.0, WP.tip_offset])
    ref = x[:3] + np.asarray(angvec2r(x[3:]), float) @ r - r
    assert np.allclose(cp.tip_offset_error(x, WP), ref, atol=1e-15)


def test_threshold_tilt_and_entry_push_formulas():
    g = gains(b=500.0, dzf=4.5, dzr=0.7)
    # κ_f δ_r / (κ_c m_r b_r) = 0.5·0.7 / (0.5·1·5) = 0.14 rad > acos(30/30.1) = 4.67°: tilted at the chamfer
    assert cp.threshold_tilt(g) == pytest.approx(0.14)
    assert cp.entry_tilt_limit(WP) == pytest.approx(np.arccos(30.0 / 30.1))
    assert not cp.chamfer_equilibrium(g, WP)["enters"]
    assert cp.chamfer_equilibrium(gains(), WP)["enters"]          # δ_r = 0.2 N·m: 0.04 rad
    # entrance: push F_qs(d) against entry_factor(μ) min(δ_f, δ_r / r), the chamfer's corner (μ = 0.3: 4.88)
    e = cp.entry_push(gains(b=150.0), WP)
    assert e["push_N"] == pytest.approx(cfm.quasi_static_force(0.5, 0.5, 150.0, 1.0, 0.025, 2e5, 2.0))
    a = np.sqrt(2 / 3)
    assert e["unanswered_lateral_N"] == pytest.approx(2.0) and e["needed_N"] == pytest.approx(
        2 * (1 + 0.3 * a) / (1 - 0.6 * a) * 2.0)
    assert not e["enters"]                                        # DART, B 150: rests on the corner (docs/contact.md)
    assert cp.entry_push(gains(b=500.0), WP)["enters"]            # DART, the system file's B 500: goes in
    weak = cp.ContactGains(lam=0.03, kappa_c=0.835, kappa_f=0.165, b_force=19.7, b_torque=1.67, dz_force=2.1,
                           dz_torque=0.37, m_t=1.0, m_n=1.0, m_r=1.0, mu=0.3, k=2e5)
    assert not cp.entry_push(weak, WP)["enters"]


@pytest.mark.parametrize("mu", [0.0, 0.1, 0.3, 0.5])
def test_entry_factor_is_the_statics_of_the_chamfers_corner(mu):
    """Independent 3-D statics: the corner on two 45° faces (inward normals u₁ = (1, 0, −1)/√2,
    u₂ = (0, 1, −1)/√2, z into the hole) at the threshold of slipping down their seam s = (1, 1, 1)/√3,
    friction μN_i against s on each: solve (−F_l, −F_l, P) + Σ N_i (u_i − μ s) = 0 for (N₁, N₂, P) with
    F_l given, against entry_factor (and its inverse)."""
    u1, u2 = np.array([1.0, 0.0, -1.0]) / SQ2, np.array([0.0, 1.0, -1.0]) / SQ2
    s_dir = np.ones(3) / np.sqrt(3.0)
    F_l = 1.7
    A = np.column_stack([u1 - mu * s_dir, u2 - mu * s_dir, [0.0, 0.0, 1.0]])
    N1, N2, P = np.linalg.solve(A, np.array([F_l, F_l, 0.0]))
    assert N1 > 0 and N2 > 0 and N1 == pytest.approx(N2)
    assert P == pytest.approx(cp.entry_factor(mu) * F_l, rel=1e-12)
    assert cp.entry_mu_limit(cp.entry_factor(mu)) == pytest.approx(mu, abs=1e-12)
    # the seam locks where its friction balances its fall: entry_factor is ∞ from μ = √(3/8)
    assert np.isinf(cp.entry_factor(np.sqrt(3 / 8) + 1e-12)) and cp.entry_mu_limit(np.inf) == pytest.approx(np.sqrt(3 / 8))


def test_region_routes_direct_face_and_blocked_and_the_straight_line_landing():
    lat, hts, tilts = np.array([0.0, 0.03]), np.array([0.085]), np.array([0.0])
    hand = cp.insertion_region(gains(), WP, lat, hts, tilts)
    assert [p.route for p in hand["points"]] == ["direct", "blocked"]
    # B 150 at μ = 0.3: the corner at the entrance needs 4.88 × 2 N, the push is 3.7 N (DART: it rests there)
    assert [p.route for p in cp.insertion_region(gains(b=150.0), WP, lat, hts, tilts)["points"]] == ["stalled"] * 2
    soft = cp.insertion_region(gains(b=150.0, dzf=0.8, dzr=0.12, mu=0.1), WP, lat, hts, tilts)  # needs 2.8 × 0.8 N
    assert [p.route for p in soft["points"]] == ["direct", "face"]
    v = cp.envelope_verdict(soft, f_max=100.0)
    assert v["holds"] and v["kind"] == "claim" and v["value"] == v["bound"] == 2
    assert not cp.envelope_verdict(hand, f_max=100.0)["holds"]
    # the straight-line approach: the landing offset is about x_lat · d / z for an untilted start
    land = cp.landing(gains(), WP, cp.initial_error(0.03, 0.085, 0.0))
    assert land["offset_m"] == pytest.approx(0.03 * 0.025 / 0.085, rel=1e-3)


def test_a_start_on_the_tilted_hole_axis_lands_on_the_axis():
    # flange_error turns the hole-frame start into the flange's frame: a pure height start with the peg
    # tilted 15° in the gripper moves the tip straight down the hole's axis (landing offset 0, not
    # d·tan 15° = 6.7 mm as an approach along the flange's z would)
    fRp = np.asarray(cp.angvec2r(np.array([0.0, np.radians(15.0), 0.0])), float)
    x0 = cp.flange_error(cp.initial_error(0.0, 0.085, 0.0), fRp)
    assert np.allclose(x0[:3], fRp @ [0.0, 0.0, -0.085])
    assert cp.landing(gains(), WP, x0, fRp=fRp)["offset_m"] == pytest.approx(0.0, abs=1e-12)
    oblique = cp.landing(gains(), WP, cp.initial_error(0.0, 0.085, 0.0), fRp=fRp)["offset_m"]
    assert oblique == pytest.approx(0.025 * np.tan(np.radians(15.0)), rel=1e-3)
    # a lateral start keeps its straight-line landing x_lat · d / z in the hole's frame
    x1 = cp.flange_error(cp.initial_error(0.03, 0.085, 0.0), fRp)
    assert cp.landing(gains(), WP, x1, fRp=fRp)["offset_m"] == pytest.approx(0.03 * 0.025 / 0.085, rel=1e-3)


def test_wedging_tilt_is_where_two_point_contact_reaches_mu_D():
    # Whitney's wedging condition: two-point contact at depth l(θ) = (D − d cos θ)/sin θ (the peg's
    # diagonal spans the hole), wedging possible when l < μD; θ_w is the tilt where l = μD
    for mu in (0.15, 0.3, 0.45):
        th = cp.wedging_tilt(WP, mu)
        d, D = WP.peg_side, WP.peg_side + WP.clearance
        assert (D - d * np.cos(th)) / np.sin(th) == pytest.approx(mu * D, rel=1e-9)
        # a smaller tilt touches the second wall deeper than μD, a larger one shallower
        assert (D - d * np.cos(0.9 * th)) / np.sin(0.9 * th) > mu * D > (D - d * np.cos(1.1 * th)) / np.sin(1.1 * th)
        if mu >= 0.3:   # the small-clearance form c/(μD); at smaller μ the d·θ/2 term of l(θ) is not negligible
            assert th == pytest.approx(WP.clearance / (mu * D), rel=0.02)
    assert np.degrees(cp.wedging_tilt(WP, 0.3)) == pytest.approx(0.65, abs=0.01)


def test_wedging_tilt_at_a_tiny_friction_is_never():
    # below μ ≈ 0.082 (R = √(d² + (μD)²) < D) two-point contact is always deeper than μD: no wedging tilt
    d, D = WP.peg_side, WP.peg_side + WP.clearance
    th = np.linspace(1e-4, np.pi / 2, 20000)
    for mu in (0.01, 0.05):
        assert np.all((D - d * np.cos(th)) / np.sin(th) > mu * D)
        assert cp.wedging_tilt(WP, mu) == pytest.approx(np.pi / 2)


def _window_conditions_hold(g: cp.ContactGains, dz_t: float, dz_n: float | None, mu: float,
                            dz_r: float = np.inf) -> bool:
    """The window's conditions, each from its own definition: the face's dead-zone rule (eq. 28, friction
    study, with the face's normal force held at least at the axial dead-zone), the face's moment below the
    torque dead-zone (face_equilibrium's torque loop idle) and the entrance's push (entry_push), for the
    lateral dead-zone ``dz_t``, the axial one ``dz_n`` (None: ``dz_t``, one threshold for the three force
    components), the torque one ``dz_r`` (default ∞: the two force conditions alone) and friction ``mu``."""
    from dataclasses import replace

    from toolkit.analysis import friction as fr

    h = replace(g, dz_force=dz_t, dz_force_normal=dz_n, mu=mu, dz_torque=dz_r)
    face = dz_t >= fr.smallest_dead_zone(mu, cp.face_normal_force(h, WP))["value"]
    return bool(face and not cp.face_equilibrium(h, WP).torque_loop_active and cp.entry_push(h, WP)["enters"])


def _largest_mu(g: cp.ContactGains, dz_n: float | None) -> float:
    """The largest μ for which some lateral dead-zone keeps the face's friction and the entrance, by
    bisection: both get harder with μ, the face's with a smaller δ_t and the entrance's with a larger one, so
    some δ_t does iff the face's smallest (its own bisection) does."""
    from dataclasses import replace

    from toolkit.analysis import friction as fr

    def face_smallest(mu):
        lo, hi = 1e-4, 100.0
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            h = replace(g, dz_force=mid, dz_force_normal=dz_n, dz_torque=np.inf, mu=mu)
            ok = mid >= fr.smallest_dead_zone(mu, cp.face_normal_force(h, WP))["value"]
            lo, hi = (lo, mid) if ok else (mid, hi)
        return hi

    lo, hi = 1e-4, 2.0
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if _window_conditions_hold(g, face_smallest(mid), dz_n, mid) else (lo, mid)
    return lo


@pytest.mark.parametrize("dz_n_rel", [0.3, 1.0, 2.0])
@pytest.mark.parametrize("m_n_min", [1.0, 0.7, 0.3])
def test_dead_zone_window_against_the_definitions_of_its_three_conditions(m_n_min, dz_n_rel):
    from dataclasses import replace

    g0 = replace(gains(b=150.0), m_n=1.5, m_n_min=m_n_min)
    N0 = cp.face_normal_force(g0, WP, dead_zone=False)
    dz_n = dz_n_rel * N0                                              # axial dead-zone: 0.3, 1 and 2 × N₀
    g = replace(g0, dz_force_normal=dz_n)
    w = cp.dead_zone_window(g, WP)
    mu_s, dz_s, dr_s, N = w["mu_star"], w["dead_zone_N"], w["torque_dead_zone_Nm"], w["face_force_N"]
    assert N == pytest.approx(max(N0, dz_n)) and w["normal_dead_zone_N"] == pytest.approx(N0)
    # μ* is the largest friction any lateral dead-zone keeps the face's friction and the entrance for
    assert _largest_mu(g0, dz_n) == pytest.approx(mu_s, abs=1e-6)
    # just below μ*, the window's lateral dead-zone keeps them; just above, none on a fine grid does
    assert _window_conditions_hold(g, dz_s, dz_n, 0.995 * mu_s)
    assert not any(_window_conditions_hold(g, dz, dz_n, 1.005 * mu_s) for dz in np.linspace(0.05, 3 * dz_s, 600))
    # the torque dead-zone that keeps the face's moment up to μ*: just enough at 0.999 μ*, 1 % less is not
    assert _window_conditions_hold(g, dz_s, dz_n, 0.999 * mu_s, dr_s)
    assert not _window_conditions_hold(g, dz_s, dz_n, 0.999 * mu_s, 0.99 * dr_s)
    # μ_limit of given dead-zones: the largest friction of a fine scan where the three hold, with torque
    # dead-zones that make each condition bind (∞, the rule r·δ_t, the face's moment at μ*, and below it)
    mus = np.linspace(0.0, 0.6, 6001)
    for dz, dr in ((0.6 * dz_s, np.inf), (dz_s, np.inf), (1.5 * dz_s, np.inf), (dz_s, WP.tip_offset * dz_s),
                   (dz_s, dr_s), (dz_s, 0.5 * dr_s), (0.6 * dz_s, 0.2 * WP.tip_offset * dz_s)):
        lim = cp.dead_zone_window(replace(g, dz_force=dz, dz_torque=dr), WP)["mu_limit"]
        ok = [m for m in mus if _window_conditions_hold(g, dz, dz_n, m, dr)]
        assert max(ok, default=0.0) == pytest.approx(lim, abs=1.5e-4)
    # the window at μ = 0.8 μ*: the lateral dead-zones of a fine scan that keep the face's friction and entrance
    mu = 0.8 * mu_s
    lo, hi = cp.dead_zone_window(g, WP, mu=mu)["window_N"]
    dzs = np.linspace(0.01, 4 * dz_s, 4000)
    good = dzs[[_window_conditions_hold(g, dz, dz_n, mu) for dz in dzs]]
    assert good.min() == pytest.approx(lo, abs=dzs[1] - dzs[0])
    assert good.max() == pytest.approx(hi, abs=dzs[1] - dzs[0])
    # N, P and the dead-zones scale with B (here k is stiff against b: within 1 %), μ* does not
    g3 = replace(g0, b_force=450.0)
    w3 = cp.dead_zone_window(replace(g3, dz_force_normal=dz_n_rel * cp.face_normal_force(g3, WP, dead_zone=False)), WP)
    assert w3["mu_star"] == pytest.approx(mu_s, rel=1e-3)
    for key in ("face_force_N", "push_N", "dead_zone_N", "normal_dead_zone_N", "torque_dead_zone_Nm"):
        assert w3[key] == pytest.approx(3 * w[key], rel=0.01)


@pytest.mark.parametrize("m_n_min", [1.0, 0.7, 0.3])
def test_dead_zone_window_axial_dead_zone_at_the_face_force_is_the_widest(m_n_min):
    """μ* over axial dead-zones, each by bisection on the conditions' definitions: it grows with δ_n up to N₀
    and stays there (``mu_star_best``: with P = N, 2·1.25·μ·(1 + aμ) = 1 − 2aμ, a = √(2/3): 0.2184)."""
    from dataclasses import replace

    g0 = replace(gains(b=150.0), m_n=1.5, m_n_min=m_n_min)
    N0 = cp.dead_zone_window(g0, WP)["free_face_force_N"]
    best = [_largest_mu(g0, rel * N0) for rel in (0.25, 0.5, 1.0, 1.5)]
    assert best[0] <= best[1] + 1e-9 and best[1] <= best[2] + 1e-9
    a = np.sqrt(2 / 3)
    root = max(np.roots([2.5 * a, 2.5 + 2 * a, -1.0]).real)      # 1.25·2·μ(1 + aμ) = 1 − 2aμ
    assert best[2] == pytest.approx(root, abs=1e-6) and best[3] == pytest.approx(best[2], abs=1e-6)
    assert cp.dead_zone_window(g0, WP)["mu_star_best"] == pytest.approx(root)
    for rel, b in zip((0.25, 0.5, 1.0, 1.5), best):
        assert cp.dead_zone_window(replace(g0, dz_force_normal=rel * N0), WP)["mu_star"] == pytest.approx(b, abs=1e-6)


@pytest.mark.parametrize("m_n_min", [1.0, 0.7, 0.2])
def test_single_dead_zone_against_the_conditions(m_n_min):
    """One threshold δ for the three force components: μ* is where δ* keeps the face's friction and the
    entrance (definitions, δ_r = ∞), no threshold on a fine grid keeps them above it; δ* = factor·μ*·N₀ with
    μ* the root of factor·μ·N₀ = P₀ / entry_factor(μ), below P₀ (a threshold above P₀ holds the push at
    itself, which never passes the corner)."""
    from dataclasses import replace

    g = replace(gains(b=150.0), m_n=1.5, m_n_min=m_n_min)
    sd = cp.single_dead_zone(g, WP)
    w = cp.dead_zone_window(g, WP)
    N0, P0 = w["free_face_force_N"], w["free_push_N"]
    dz, mu_s = sd["dead_zone_N"], sd["mu_star"]
    a = np.sqrt(2 / 3)
    root = max(np.roots([2.5 * N0 * a, 2.5 * N0 + 2 * a * P0, -P0]).real)
    assert not sd["floored"] and mu_s == pytest.approx(root) and dz == pytest.approx(1.25 * root * N0) and dz < P0
    assert _window_conditions_hold(g, dz, None, 0.999 * mu_s)
    assert not any(_window_conditions_hold(g, d, None, 1.001 * mu_s) for d in np.linspace(0.05, 3 * dz, 900))
    # the torque dead-zone it reports keeps the face's moment up to μ*
    assert _window_conditions_hold(g, dz, None, 0.999 * mu_s, sd["torque_dead_zone_Nm"])
    assert not _window_conditions_hold(g, dz, None, 0.999 * mu_s, 0.99 * sd["torque_dead_zone_Nm"])
    # the entrance's largest single threshold at μ: a scan of thresholds above the face's bound
    for mu in (0.2, 0.3, 0.4):
        hi = cp.single_dead_zone(g, WP, mu=mu)["entrance_limit_N"]
        ds = np.linspace(0.01, 5 * max(P0, dz), 5000)
        ok = ds[[cp.entry_push(replace(g, dz_force=d, dz_torque=np.inf, mu=mu), WP)["enters"] for d in ds]]
        assert ok.max() == pytest.approx(hi, abs=ds[1] - ds[0])


@pytest.mark.parametrize("floor", [0.3, 2.0])
@pytest.mark.parametrize("mu", [0.05, 0.2, 0.3, 0.45])
def test_force_dead_zones_keep_what_the_window_allows(mu, floor):
    """The rule tune writes, from the conditions' own definitions: ``single`` keeps the face's friction and the
    entrance with one threshold; ``window`` (the axial dead-zone at N₀) keeps both where one threshold cannot;
    above μ*_best no lateral dead-zone on a fine scan keeps both (with any axial one up to 3 N₀), and the
    ``entrance`` rule keeps the entrance alone, with the axial dead-zone S·E(μ)·δ_t (at least the push P₀ of the
    damping law) and δ_t at the floor."""
    from dataclasses import replace

    g = replace(gains(b=150.0), m_n=1.5, m_n_min=0.7)
    r = cp.force_dead_zones(g, WP, floor=floor, mu=mu)
    w = cp.dead_zone_window(g, WP)
    N0, P0 = w["free_face_force_N"], w["free_push_N"]
    dt, dn = r["dead_zone_N"], r["normal_dead_zone_N"]
    both = _window_conditions_hold(g, dt, dn, mu)
    assert r["enters"] and cp.entry_push(replace(g, dz_force=dt, dz_force_normal=dn, dz_torque=np.inf, mu=mu),
                                         WP)["enters"]
    if r["rule"] == "single":
        assert dt == dn and both and mu <= r["mu_star"]
    elif r["rule"] == "window":
        assert dn == pytest.approx(N0) and both and mu <= r["mu_star_best"]
    else:
        assert dt == floor and (mu > cp.mu_star_best() or floor > r["window_N"][1])
        assert dn == pytest.approx(max(cp.ENTRY_PUSH_SAFETY * cp.entry_factor(mu) * dt, P0))   # at least P₀
        if mu > cp.mu_star_best():
            assert not both and not any(_window_conditions_hold(g, d, n, mu) for d in np.linspace(0.02, 3 * N0, 300)
                                        for n in (None, 0.5 * N0, N0, 3 * N0))
    if floor == 0.3:
        assert [cp.force_dead_zones(g, WP, floor=floor, mu=m)["rule"] for m in (0.05, 0.2, 0.3)] == \
            ["single", "window", "entrance"]
    else:       # a noise floor above the entrance's limit of one threshold: the window, or the entrance rule
        assert r["rule"] in ("window", "entrance") and dt == floor


def test_mu_star_best_is_where_equal_face_and_push_forces_meet():
    """μ*_best: 1.25·μ·N = N / entry_factor(μ) (P = N), by bisection of the definition; the corner locks from
    μ = √(3/8), where no axial dead-zone passes it."""
    lo, hi = 0.0, 0.6
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if 1.25 * mid * cp.entry_factor(mid) <= 1.0 else (lo, mid)
    assert cp.mu_star_best() == pytest.approx(lo, abs=1e-9) and cp.mu_star_best() == pytest.approx(0.218, abs=5e-4)
    r = cp.force_dead_zones(gains(b=150.0), WP, floor=0.3, mu=0.62)
    assert r["rule"] == "entrance" and r["normal_dead_zone_N"] == np.inf and not r["enters"]


def _width_at_corner(D: float, H: float, th: float, y: float) -> float:
    """Independent 2-D geometry: the horizontal width at height ``y`` of a D × H rectangle (the peg's section)
    tilted by ``th`` whose upper bottom corner is at the origin (the bore's corner), by clipping its outline."""
    # bottom edge from the upper corner B = (0, 0) down to A, sides up along the tilted axis
    e = np.array([np.cos(th), -np.sin(th)])          # along the end, B → A (A lower)
    a = np.array([np.sin(th), np.cos(th)])           # the peg's axis, upwards
    corners = [np.zeros(2), D * e, D * e + H * a, H * a]
    xs = []
    for p0, p1 in zip(corners, corners[1:] + corners[:1]):
        if (p0[1] - y) * (p1[1] - y) <= 0 and p0[1] != p1[1]:
            s = (y - p0[1]) / (p1[1] - p0[1])
            xs.append(p0[0] + s * (p1[0] - p0[0]))
    return max(xs) - min(xs)


def test_bore_entry_tilt_is_where_the_tilted_peg_spans_the_hole_at_its_corner():
    D, W = WP.peg_side, WP.peg_side + WP.clearance
    # bisection on the clipped outline: the tilt at which the section through the corner is as wide as the hole
    lo, hi = 1e-4, 0.3
    for _ in range(80):
        m = 0.5 * (lo + hi)
        lo, hi = (m, hi) if _width_at_corner(D, 0.1, m, 0.0) < W else (lo, m)
    assert cp.bore_entry_tilt(WP) == pytest.approx(lo, rel=1e-9)
    assert np.degrees(cp.bore_entry_tilt(WP)) == pytest.approx(4.67, abs=0.01)
    assert cp.bore_entry_tilt(WP) == pytest.approx(np.sqrt(2 * WP.clearance / D), rel=0.01)   # small-clearance form


def test_entry_tilt_limit_is_the_smaller_of_the_chamfer_and_the_bore():
    assert cp.entry_tilt_limit(WP) == pytest.approx(cp.bore_entry_tilt(WP))
    assert cp.bore_entry_tilt(WP) < np.arcsin(WP.chamfer / WP.peg_side)
    loose = PegInHole(clearance=0.001)           # 1 mm: the bore admits 14.6°, the chamfer 5.74°
    assert cp.entry_tilt_limit(loose) == pytest.approx(np.arcsin(0.1))


def test_low_side_toward_axis_by_the_depths_of_the_peg_end():
    # initial_error's tilt moves the tip away from the axis: the end's side towards the axis is the low one
    x = cp.initial_error(0.012, 0.03, np.radians(3.0), azimuth=0.7)
    assert cp.low_side_toward_axis(x, WP) == pytest.approx(1.0)
    x[3:] *= -1
    assert cp.low_side_toward_axis(x, WP) == pytest.approx(-1.0)
    # independent: the depth (z into the hole) of the end's points at ±ρ along the direction to the axis
    rng = np.random.default_rng(3)
    for _ in range(20):
        y = np.r_[rng.uniform(-0.02, 0.02, 2), -0.03, rng.uniform(-0.05, 0.05, 2), 0.0]
        q = cp.tip_offset_error(y, WP)
        u = -q[:2] / np.hypot(q[0], q[1])
        R = np.asarray(cp.angvec2r(y[3:]), float)
        r = np.array([0.0, 0.0, WP.tip_offset])
        dz = [(R @ (r + s * 0.01 * np.r_[u, 0.0]))[2] for s in (1.0, -1.0)]
        assert (cp.low_side_toward_axis(y, WP) > 0) == (dz[0] > dz[1])


def test_the_face_levels_a_peg_whose_low_side_lands_on_it():
    g = gains(b=150.0)
    face = cp.face_equilibrium(g, WP)
    x = cp.initial_error(0.03, 0.04, np.radians(5.0))           # low side over the hole: kept
    land = cp.landing(g, WP, x)
    over = cp.predict(g, WP, x, face, land=land)
    assert over["low_side_toward_axis"] > 0 and over["landing_tilt_deg"] > 1.0
    assert over["entry_tilt_deg"] == pytest.approx(np.degrees(cp.threshold_tilt(g)) + over["landing_tilt_deg"])
    y = x.copy()
    y[3:] *= -1                                                  # low side on the face: levelled
    on = cp.predict(g, WP, y, face)
    assert land["offset_m"] > WP.lead_in and on["landing_offset_m"] > WP.lead_in      # both on the face
    assert on["low_side_toward_axis"] < 0
    assert on["entry_tilt_deg"] == pytest.approx(np.degrees(cp.threshold_tilt(g)))


@pytest.fixture(scope="module")
def right_task():
    from toolkit.spec import load_system
    from toolkit.study.contact import vision_task

    system = load_system()
    return system, vision_task(system, {"right": 0.835, "wrist": 0.165})


def _pose_ode_landing(task, g, wp, x0, dt=0.05):
    """Independent integration of the pose: R' = R [ω]×, t' = R v with v = −λκ_c ê_v (RK4 on R and t)."""
    from scipy.spatial.transform import Rotation

    def f(R, t):
        e = np.asarray(task(np.r_[t, Rotation.from_matrix(R).as_rotvec()][None]), float)[0]
        v = -g.lam * g.kappa_c * e
        W = np.array([[0, -v[5], v[4]], [v[5], 0, -v[3]], [-v[4], v[3], 0]])
        return R @ W, R @ v[:3]
    R, t = np.asarray(cp.angvec2r(x0[3:]), float), np.array(x0[:3])
    assert -cp.tip_offset_error(np.asarray(x0, float), wp)[2] > wp.insertion_depth    # starts above the face
    prev = None
    while True:
        q = cp.tip_offset_error(np.r_[t, Rotation.from_matrix(R).as_rotvec()], wp)
        if -q[2] <= wp.insertion_depth:
            s = (-prev[0][2] - wp.insertion_depth) / (q[2] - prev[0][2])
            qq = prev[0] + s * (q - prev[0])
            ax = prev[1] + s * (R[:, 2] - prev[1])
            return float(np.hypot(qq[0], qq[1])), float(np.arccos(ax[2] / np.linalg.norm(ax)))
        prev = (q, R[:, 2].copy())
        k1 = f(R, t)
        k2 = f(R + 0.5 * dt * k1[0], t + 0.5 * dt * k1[1])
        k3 = f(R + 0.5 * dt * k2[0], t + 0.5 * dt * k2[1])
        k4 = f(R + dt * k3[0], t + dt * k3[1])
        R = R + dt / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        t = t + dt / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        U, _, Vt = np.linalg.svd(R)
        R = U @ Vt


def test_nonlinear_approach_against_an_independent_pose_integration(right_task):
    _, task = right_task
    g = gains(lam=0.0326)
    for x0 in (cp.initial_error(0.03, 0.085, np.radians(6.0)), cp.initial_error(0.01, 0.06, np.radians(-4.0), 1.0)):
        land = cp.landing(g, WP, x0, task=task)
        off, tilt = _pose_ode_landing(task, g, WP, x0)
        assert land["offset_m"] == pytest.approx(off, abs=2e-5)            # 20 µm of a 5–12 mm offset
        assert cp.hole_tilt(land["x"])[0] == pytest.approx(tilt, abs=2e-5)   # rad


def test_nonlinear_approach_is_the_linearised_one_near_the_goal(right_task):
    system, _ = right_task
    from toolkit.study.contact import vision_task

    g = gains(lam=0.0326)
    # two cameras, weights not summing to 1, a force sensor among them, a calibration error: ê_v = Σ κ_i ê_i / κ_c
    w = {"left": 0.3, "right": 0.2, "wrist": 0.5}
    th = system.errors_from_dict({"left.fx_scale": 0.05, "right.handeye_yaw_deg": 3.0, "left.depth_scale": 0.2})
    Ms = system.matrices(th)
    Mv = (0.3 * np.asarray(Ms["left"], float) + 0.2 * np.asarray(Ms["right"], float)) / 0.5
    assert np.abs(Mv - np.eye(6)).max() > 0.01                  # not the identity: the test can see the weights
    task = vision_task(system, w, th)
    x = cp.initial_error(0.02, 0.05, np.radians(3.0), 0.4)
    eps = 1e-6
    assert np.asarray(task((eps * x)[None]), float)[0] / eps == pytest.approx(Mv @ x, rel=1e-4, abs=1e-8)
    # far from it the image-based path bends: Fig. 9's corner start lands elsewhere than the straight decay says
    _, rt = right_task
    M = np.asarray(system.matrices(system.box.nominal())["right"], float)
    far = cp.initial_error(0.04, 0.085, np.radians(6.0))
    assert abs(cp.landing(g, WP, far, task=rt)["offset_m"] - cp.landing(g, WP, far, M)["offset_m"]) > 5e-4


def test_vision_task_needs_a_camera(right_task):
    system, _ = right_task
    from toolkit.analysis.robust.domain import PoseModel
    from toolkit.errors import InputError
    from toolkit.study.contact import vision_task

    with pytest.raises(InputError, match="no camera"):
        vision_task(system, {"wrist": 1.0})
    with pytest.raises(InputError, match="weights must name cameras only"):
        PoseModel(system, "x", system.box.nominal(), weights={"wrist": 1.0})


def test_hole_tilt_is_the_angle_between_the_axes_and_ignores_a_yaw():
    from scipy.spatial.transform import Rotation

    fRp = np.asarray(cp.angvec2r(np.array([np.radians(10.0), np.radians(-6.0), 0.0])), float)
    # a pure yaw about the peg's own axis (in the hole's frame) is no tilt
    x = cp.flange_error(np.r_[0.01, 0.0, -0.03, 0.0, 0.0, np.radians(4.0)], fRp)
    assert cp.hole_tilt(x, fRp)[0] == pytest.approx(0.0, abs=1e-12)
    assert cp.low_side_toward_axis(x, WP, fRp) == 0.0
    rng = np.random.default_rng(5)
    for _ in range(20):
        y = np.r_[rng.uniform(-0.02, 0.02, 3), rng.uniform(-0.1, 0.1, 3)]
        # independent: the peg's axis Rp e_z turned by the flange's rotation, seen from the hole (Rpᵀ)
        axis = fRp.T @ Rotation.from_rotvec(y[3:]).as_matrix() @ fRp @ np.array([0.0, 0.0, 1.0])
        t, low = cp.hole_tilt(y, fRp)
        assert t == pytest.approx(np.arccos(axis[2]), abs=1e-12)
        # the end's lowest point, brute force over the end's rim in the peg's frame, seen in the hole's frame
        Rh = fRp.T @ Rotation.from_rotvec(y[3:]).as_matrix() @ fRp
        ang = np.linspace(0, 2 * np.pi, 3601)
        rim = np.stack([Rh @ np.array([np.cos(a), np.sin(a), 0.0]) for a in ang])
        deepest = rim[int(np.argmax(rim[:, 2])), :2]
        assert low @ (deepest / np.linalg.norm(deepest)) == pytest.approx(1.0, abs=1e-5)
    # with a large yaw about the peg's own axis the low side still points where the end sinks in the hole
    y = np.r_[0.0, 0.0, -0.03, Rotation.from_euler("zy", [np.radians(90.0), np.radians(3.0)]).as_rotvec()]
    Rh = Rotation.from_rotvec(y[3:]).as_matrix()
    rim = np.stack([Rh @ np.array([np.cos(a), np.sin(a), 0.0]) for a in np.linspace(0, 2 * np.pi, 3601)])
    deepest = rim[int(np.argmax(rim[:, 2])), :2]
    assert cp.hole_tilt(y)[1] @ (deepest / np.linalg.norm(deepest)) == pytest.approx(1.0, abs=1e-5)


def test_a_start_that_does_not_reach_the_face_does_not_insert():
    g = gains(b=150.0)
    face = cp.face_equilibrium(g, WP)
    x = cp.initial_error(0.01, 0.3, 0.0)                         # 300 mm above: 1 time constant is too short
    land = cp.landing(g, WP, x, t_end=1.0 / (g.lam * g.kappa_c))
    assert not land["reached"]
    p = cp.predict(g, WP, x, face, land=land)
    assert p["route"] == "unreached" and not p["inserts"]
    assert cp.landing(g, WP, x)["reached"]                       # in the default 8 time constants it does


def test_approach_rejects_a_bad_horizon():
    from toolkit.errors import InputError

    x = cp.initial_error(0.01, 0.05, 0.0)
    with pytest.raises(InputError, match="steps must be ≥ 2"):
        cp.landing(gains(), WP, x, steps=1)
    for bad in (0.0, -1.0, float("inf")):
        with pytest.raises(InputError, match="t_end must be a finite time > 0"):
            cp.landing(gains(), WP, x, t_end=bad)


def test_largest_envelope_is_the_share_where_the_region_stops_inserting():
    """The largest share of the envelope's lateral offset and tilt: the region at that share inserts, one
    bisection step beyond it does not; the design without a share (the system file at μ_max = 0.45: its push,
    12.5 N, is below what the corner needs for δ_t = 2 N) reports 0 and a verdict that does not hold."""
    import toolkit as tf
    from toolkit.spec.design_file import design_from_system
    from toolkit.study.contact import ENVELOPE_STEPS, insertion_study

    system = tf.load_system()
    d = design_from_system(system).replace(dead_zone={"wrist": np.array([0.6, 0.6, 6.2, 0.06, 0.06, 0.06])},
                                          damping={"wrist": np.array([16.0, 16.0, 16.0, 0.27, 0.27, 0.27])},
                                          gain=0.026, weights={**system.law.weights,
                                                               "insertion": {"right": 0.835, "wrist": 0.165}})
    kw = {"samples": 8, "grid": (5, 3, 2)}
    big = insertion_study(d, largest=True, **kw)["pairs"]["insertion"]
    s, v = big["largest"]["share"], big["envelope_verdict"]
    assert 0.0 < s < 1.0 and v["holds"] and v["value"] == s and v["kind"] == "claim"
    env = big["envelope"]

    def holds(share):
        e = {**env, "lateral_mm": share * env["lateral_mm"], "tilt_deg": share * env["tilt_deg"]}
        return insertion_study(d, envelope=e, **kw)["pairs"]["insertion"]["verdict"]["holds"]

    assert holds(s) and not holds(s + 2.0 ** -ENVELOPE_STEPS)
    assert v["envelope_lateral_mm"] == pytest.approx(s * env["lateral_mm"])
    assert v["envelope_tilt_deg"] == pytest.approx(s * env["tilt_deg"]) and v["envelope_height_mm"] == env["height_mm"]
    plain = insertion_study(tf.load_design(tf.default_system_path()), largest=True, **kw)["pairs"]["insertion"]
    assert plain["largest"]["share"] == 0.0 and not plain["envelope_verdict"]["holds"]


def test_a_peg_held_at_a_goal_tilted_beyond_whitneys_wedges():
    """The vision loop holds the peg at its own goal's tilt (the goal taught with noise): the goal is where the
    task vanishes (loop_goal, Newton), and a goal tilted beyond the wedging tilt (Whitney: 0.65° at μ = 0.3)
    turns a direct landing into ``wedged``; below it the prediction is unchanged."""
    import toolkit as tf

    d = tf.load_design("toolkit/data/default_system.toml")
    rep = tf.insertion_study(d, grid=(1, 1, 1), worst_case=False)
    pair = rep["pairs"]["insertion"]
    g, wp, w = pair["gains"], pair["work_piece"], d.weights["insertion"]
    limit = np.degrees(cp.wedging_tilt(wp, g.mu))
    x0 = cp.initial_error(0.0, 0.06, 0.0)
    routes = {}
    for tilt_deg in (0.3, 1.0):
        off = np.zeros(6)
        off[3] = -np.radians(tilt_deg)          # ê = x + off near the goal: the loop settles at x = −off
        cams = {s: off for s in w if s in d.system.cameras}
        task = tf.vision_task(d.system, w, goal_task=cams)
        xg = cp.loop_goal(task)
        assert np.linalg.norm(task(xg[None])) < 1e-9
        assert np.degrees(cp.hole_tilt(xg)[0]) == pytest.approx(tilt_deg, rel=0.1)
        p = cp.predict(g, wp, x0, pair["face"], pair["Mv_nominal"], rep["t_r_s"], task=task)
        routes[tilt_deg] = p["route"]
        assert p["goal_tilt_deg"] == pytest.approx(np.degrees(cp.hole_tilt(xg)[0]))
    assert 0.3 < limit < 1.0 and routes == {0.3: "direct", 1.0: "wedged"}
