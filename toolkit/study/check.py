"""Re-verification of a design: every condition of ``taskfn check`` and of tune's last step.

:func:`verify` recomputes the verdicts of a design on a set of calibration
errors θ_j; :func:`check` draws that set from the design's own assumptions
(also for a design edited by hand) and compares with the recorded verdicts.
Each verdict is a plain dict ``{"condition", "holds", "value", "bound",
"margin", "unit", "kind", "note"}``; the ``kind = "required"`` ones decide.

One step per family of conditions: the multi-rate loop (``sampled_<c>``,
ρ(Φ) < 1), positivity (``positivity_<c>``, eq. 13-14, or a common Lyapunov
P), the convergence time, the gain limits (``gain``, ``gain_adaptive``), the
force loop (``damping_<n>``, eq. 26), friction and the entrance (``dead_zone_<n>``, eq. 28, a claim)
and the contact forces (``contact_static_<c>``, ``contact_impact_<c>``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from toolkit.analysis import contact_force as cfm
from toolkit.analysis import contact_phase as cp
from toolkit.analysis import friction as fr
from toolkit.analysis import lmi
from toolkit.analysis import sampled as tu
from toolkit.errors import SolverError
from toolkit.paper.law import Rates
from toolkit.paper.positivity import DEFAULT_MARGIN, holds
from toolkit.paper.system import System
from toolkit.spec.design_file import Design, design_from_system, embedded_hash
from toolkit.study.contact import contact_gains, contact_phase
from toolkit.study.options import DEFAULTS
from toolkit.study.samples import describe_set, design_set, n_calibration_errors, sample_directions

__all__ = ["POSITIVITY_MARGIN", "check", "contact_conditions", "contact_inputs", "force_condition", "verify"]

#: the positivity rule's margin (one for every command: :data:`toolkit.paper.positivity.DEFAULT_MARGIN`)
POSITIVITY_MARGIN = DEFAULT_MARGIN

Progress = Callable[[str], None]


def _noop(msg: str) -> None:
    pass


# ---------------------------------------------------------------------------
# per-combination helpers (shared with the study)
# ---------------------------------------------------------------------------
def vision_part(system: System, w: dict) -> dict:
    """The camera weights of a combination."""
    return {s: k for s, k in w.items() if s in system.cameras}


def force_part(system: System, w: dict) -> dict:
    """The force-sensor weights of a combination."""
    return {s: k for s, k in w.items() if s in system.force_sensors}


def kappa_force(design_weights: dict, sensor: str) -> float:
    """Largest κ of a force sensor over the combinations (0 if unused)."""
    return max([w.get(sensor, 0.0) for w in design_weights.values()] + [0.0])


def stiffness_range(system: System, sensor: str, assumptions: dict) -> tuple[float, float]:
    """Contact stiffness range ``(k_min, k_max)`` [N/m]: the assumptions', else the system's."""
    if "stiffness_N_per_m" in assumptions:
        a = assumptions["stiffness_N_per_m"]
        return float(a[0]), float(a[1])
    d = design_from_system(system)
    a = d.assumptions["stiffness_N_per_m"]
    return float(a[0]), float(a[1])


def contact_pairs(system: System, weights: dict) -> list[tuple[str, str]]:
    """(combination, force sensor) pairs with both a camera and the force sensor weighted."""
    return [(c, n) for c, w in weights.items() for n in system.force_sensors
            if w.get(n, 0) > 0 and any(w.get(s, 0) > 0 for s in system.cameras)]


def force_condition(lam: float, kappa_f: float, b: np.ndarray, k_max: float, h: float, tau: float, delay: int = 0) -> dict:
    """The force-loop verdict: smallest force-axis damping ≥ λ κ_f k_max / a_max(T_f, τ_r) (eq. 26)."""
    bsafe = tu.smallest_safe_damping(lam, kappa_f, k_max, h, tau, delay)
    bmin = float(np.min(np.asarray(b, float)[:3]))
    return {"condition": "min(b_force) ≥ b_safe = λ·κ_f·k_max / a_max(T_f, τ_r)  (force loop per direction, robot lag)",
            "holds": bool(bmin >= bsafe), "value": bmin, "bound": bsafe, "margin": bmin - bsafe,
            "relative_margin": bmin / bsafe if bsafe > 0 else float("inf"), "unit": "N·s/m", "kind": "required",
            "sense": "≥"}


def _normal(system: System, sensor: str) -> np.ndarray:
    n = np.asarray(system.force_sensors[sensor].contact.points[0].normal, float)
    return n / np.linalg.norm(n)


def contact_inputs(system: System, w: dict, sensor: str, M: dict, damping: np.ndarray, dead_zone: np.ndarray,
                   assumptions: dict, force_period: float, robot_lag: float, delay: int,
                   upper_mix: bool = False) -> dict:
    """Inputs of the contact-force bounds (:mod:`toolkit.analysis.contact_force`) for one combination (SI units).

    ``m_n = max_j nᵀ M_v(θ_j) n`` over the samples (the vision part
    ``M_v = Σ κ_i M_i / κ_c``; with ``upper_mix`` the largest over the single
    cameras, an upper bound for any mix, used before κ is known); ``b`` and
    the dead-zone along the nominal normal ``n``; ``k = k_max``.
    """
    n = _normal(system, sensor)
    cams = [s for s in w if s in system.cameras and w[s] > 0]
    kc = float(sum(w[s] for s in cams))
    if upper_mix:
        m_n = max(float(cfm.normal_gain(M[s], n).max()) for s in cams)
    else:
        Mv = sum(w[s] * np.asarray(M[s], float) for s in cams) / kc
        m_n = float(cfm.normal_gain(Mv, n).max())
    _, khi = stiffness_range(system, sensor, assumptions)
    b = np.asarray(damping, float)[:3]
    dz = np.asarray(dead_zone, float)[:3]
    return {"kappa_c": kc, "kappa_f": float(w.get(sensor, 0.0)), "cameras": cams, "m_n": m_n,
            "b": float(n @ np.diag(b) @ n), "dead_zone": float(np.max(np.abs(n) * dz)), "k": khi,
            "t_r": cfm.reaction_time(force_period, robot_lag, delay),
            "f_max": float(assumptions.get("max_contact_force_N", DEFAULTS["max_contact_force_N"])),
            "delta": float(assumptions.get("position_mismatch_mm", DEFAULTS["position_mismatch_mm"])) * 1e-3,
            "e_a": approach_error(system, sensor, assumptions)}


def approach_error(system: System, sensor: str, assumptions: dict) -> float:
    """Vision residual e_a along the normal at first contact [m].

    The design's ``approach_error_mm`` if it states one, else the work piece's
    insertion depth: every error decays at the rate of the vision loop, so the
    tip meets the top face when the residual along the axis is the depth
    (:func:`toolkit.analysis.contact_phase.landing`).
    """
    v = assumptions.get("approach_error_mm")
    if v is not None:
        return float(v) * 1e-3
    return float(system.force_sensors[sensor].contact.work_piece.insertion_depth)


def contact_conditions(ci: dict, lam_top: float) -> dict:
    """The two contact-force verdicts (quasi-static, impact) of one combination."""
    f_qs = cfm.quasi_static_force(ci["kappa_c"], ci["kappa_f"], ci["b"], ci["m_n"], ci["delta"], ci["k"], ci["dead_zone"])
    r_min = cfm.min_force_ratio(ci["b"], ci["m_n"], ci["delta"], ci["k"], ci["f_max"])
    ratio = ci["kappa_f"] / ci["kappa_c"] if ci["kappa_c"] > 0 else float("inf")
    f_imp = cfm.impact_force(lam_top, ci["kappa_c"], ci["kappa_f"], ci["b"], ci["m_n"], ci["e_a"], ci["k"], ci["t_r"],
                             ci["dead_zone"])
    lam_imp = cfm.max_gain_impact(ci["kappa_c"], ci["kappa_f"], ci["b"], ci["m_n"], ci["e_a"], ci["k"], ci["t_r"],
                                  ci["f_max"], ci["dead_zone"])
    v_a = lam_top * ci["kappa_c"] * ci["m_n"] * ci["e_a"]
    return {
        "static": {
            "condition": "F_qs = max(κ_c m_n δ / (κ_c m_n/k_max + κ_f/b), min(k_max δ, δ_dz)) ≤ F_max: equilibrium force "
                         "when the vision goal is δ beyond the contact (position_mismatch_mm)",
            "holds": bool(f_qs <= ci["f_max"]), "value": f_qs, "bound": ci["f_max"], "margin": ci["f_max"] - f_qs,
            "unit": "N", "kind": "required", "sense": "≤",
            "note": f"κ_f/κ_c = {ratio:.4g} vs r_min = m_n·b·(δ − F_max/k)/F_max = {r_min:.4g} (b = {ci['b']:.4g} N·s/m, "
                    f"m_n = {ci['m_n']:.4g}, δ = {ci['delta'] * 1e3:g} mm, k_max = {ci['k']:.3g} N/m, δ_dz = {ci['dead_zone']:.3g} N)"},
        "impact": {
            "condition": "F_imp = F_qs(e_a) + k_max·v_a·t_r ≤ F_max with v_a = λ κ_c m_n e_a, t_r = (1+d)T_f + τ_r: "
                         "peak force at first contact (e_a: approach_error_mm, default the insertion depth)",
            "holds": bool(f_imp <= ci["f_max"]), "value": f_imp, "bound": ci["f_max"], "margin": ci["f_max"] - f_imp,
            "unit": "N", "kind": "required", "sense": "≤",
            "note": f"λ = {lam_top:.4g} vs λ_imp = {lam_imp:.4g} 1/s; v_a = {v_a * 1e3:.3g} mm/s, e_a = {ci['e_a'] * 1e3:g} mm, "
                    f"t_r = {ci['t_r'] * 1e3:g} ms"},
        "lambda_impact": lam_imp, "r_min": r_min, "ratio": ratio, "v_a_m_per_s": v_a,
    }


# ---------------------------------------------------------------------------
# verification steps
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class _Loop:
    """What every verification step reads: the design, its rates and the samples' M_i(θ_j)."""

    design: Design
    system: System
    assumptions: dict
    rates: Rates
    sched: Any
    tau: float
    delay: int
    lam: float
    M: dict
    samples: int
    #: the sample rows (θ, or [θ, ξ] for 2.5-D cameras)
    rows: np.ndarray | None = None

    @property
    def lam_top(self) -> float:
        """Largest gain of the design: λ, or λ₀/λ∞ of the adaptive law [1/s]."""
        ad = self.design.adaptive
        return max([self.lam] + ([ad["lambda_0"], ad["lambda_inf"]] if ad else []))


def _loop_of(design: Design, thetas: np.ndarray) -> _Loop:
    system = design.system
    rates = design.rates
    return _Loop(design, system, design.assumptions, rates, tu.schedule(system, rates), rates.robot_lag,
                 int(design.assumptions.get("compute_delay_steps", 0)), design.gain, system.evaluate(thetas), len(thetas),
                 np.asarray(thetas, float))


def _positivity_verdict(M: dict, w: dict, directions: np.ndarray | None = None) -> dict:
    """``λ_min(sym Σ κ_i M_i) ≥ margin`` (eq. 13-14, P = I), else a common Lyapunov P (SDP).

    With ``directions`` (2.5-D cameras): the directional margin ``ξᵀ (Σ κ_i J_i(ξ)) ξ = ξᵀ g(ξ)`` of each
    sample row ≥ margin (V = ½‖x‖² decreases near the goal; :mod:`toolkit.paper.local25d`), no P.
    """
    if directions is not None:
        marg = lmi.combined_margin(M, w, directions)
        return {"condition": "ξᵀ g(ξ) = ξᵀ Σ κ_i J_i(ξ) ξ ≥ margin on every sample row (directional test, 2.5-D; "
                             "J_i the local Jacobians along ξ)",
                "holds": bool(holds(marg.min(), POSITIVITY_MARGIN)), "value": float(marg.min()),
                "bound": POSITIVITY_MARGIN, "margin": float(marg.min() - POSITIVITY_MARGIN), "kind": "required",
                "sense": "≥"}
    marg = lmi.combined_margin(M, w)
    pos = {"condition": "λ_min(sym Σ κ_i M_i) ≥ margin on every sampled θ (paper, P = I)",
           "holds": bool(holds(marg.min(), POSITIVITY_MARGIN)), "value": float(marg.min()), "bound": POSITIVITY_MARGIN,
           "margin": float(marg.min() - POSITIVITY_MARGIN), "kind": "required", "sense": "≥"}
    if pos["holds"]:
        return pos
    Mc = sum(k * M[s] for s, k in w.items())
    try:
        cert = lmi.common_lyapunov(Mc)
    except SolverError as exc:
        pos["note"] = f"P = I fails; common Lyapunov P: not found (solver failed: {exc})"
        return pos
    pos["note"] = f"P = I fails; common Lyapunov P: {cert.label}"
    if cert.verified:
        pos["holds"] = True
        pos["condition"] = "∃ P ≻ 0: M_jᵀP + PM_j ≻ 0 on every sampled θ (common Lyapunov function, less conservative than P = I)"
        pos["value"] = cert.margin
        pos["bound"] = 0.0
        pos["margin"] = cert.margin
    return pos


def _simulated_convergence(L: _Loop, w: dict, cams: list, rho: np.ndarray, t_asym: float, e0: float, e1: float,
                           curves: dict | None, c: str) -> tuple[float, int, bool]:
    """Time [s] for the pixel error to stay below ``e1`` (worst sample, 6 initial directions), the periods
    simulated, and whether the simulated error overflowed (a diverging loop)."""
    pm = tu.pixel_map(L.system)
    T = L.rates.vision_period
    j = int(np.argmax(rho))
    M1 = {s: L.M[s][j] for s in w}
    periods = int(min(2000, max(20, 3 * np.ceil(t_asym / T)) if np.isfinite(t_asym) else 200))
    hist_all = []
    t_sim = 0.0
    for ax in range(6):
        x0 = np.zeros(6)
        x0[ax] = 1.0
        px0 = max(float(np.abs(pm[s] @ x0).max()) for s in cams)
        x0 *= e0 / px0
        xs = tu.history(M1, w, L.lam, L.sched, L.tau, x0, periods, L.delay)
        with np.errstate(over="ignore", invalid="ignore"):   # a diverging loop (tu.history): ∞, reported below
            px = np.array([max(float(np.abs(pm[s] @ x).max()) for s in cams) for x in xs])
        px[~np.isfinite(px)] = np.inf
        hist_all.append(px)
        below = np.where(px <= e1)[0]
        # first period after which the error stays below the target
        above = np.where(px > e1)[0]
        k_conv = (above[-1] + 1) if above.size else 0
        t_sim = max(t_sim, (k_conv if below.size else np.inf) * T)
    if curves is not None:
        curves.setdefault("convergence", {})[c] = {"t_s": np.arange(periods + 1) * T, "px": np.array(hist_all),
                                                   "sample": j}
    return t_sim, periods, bool(any(np.isinf(h).any() for h in hist_all))


def _convergence_verdict(L: _Loop, c: str, w: dict, rho: np.ndarray, curves: dict | None) -> dict:
    """Information: time for the feature error to fall from initial_error_px to convergence_px."""
    cams = [s for s in w if s in L.system.cameras and w[s] > 0]
    e0 = float(L.assumptions.get("initial_error_px", DEFAULTS["initial_error_px"]))
    e1 = float(L.assumptions.get("convergence_px", DEFAULTS["convergence_px"]))
    t_asym = tu.convergence_time(float(rho.max()), L.rates.vision_period, e0, e1)
    t_sim = float("nan")
    conv_note = ""
    if cams:
        t_sim, periods, diverged = _simulated_convergence(L, w, cams, rho, t_asym, e0, e1, curves, c)
        if not np.isfinite(t_sim):
            conv_note = f"; not below {e1:g} px within the {periods} simulated periods: value = asymptotic estimate"
            if diverged:
                conv_note += " (the simulated error overflows: the loop diverges)"
            t_sim = t_asym
    return {
        "condition": f"time for the feature error to fall from {e0:g} px to {e1:g} px (worst sample, worst axis)",
        "holds": bool(np.isfinite(t_sim) or np.isfinite(t_asym)), "value": t_sim if cams else t_asym,
        "bound": t_asym, "unit": "s", "kind": "information",
        "note": "value: simulated multi-rate loop (6 initial directions); bound: asymptotic estimate T_v ln(e0/e1)/(−ln ρ)" + conv_note}


def _radius_curves(L: _Loop, c: str, w: dict, loop: tu.MultirateLoop, g: Any, curves: dict) -> None:
    lam = L.lam
    top = 1.2 * g.lambda_max if np.isfinite(g.lambda_max) else 10 * lam
    lams = np.geomspace(min(0.1 * lam, 0.01 * top), top, 120)   # log-spaced: the design λ and every limit legible
    curves.setdefault("radius", {})[c] = {"lambdas": lams, "rho": np.array([loop.radius(x).max() for x in lams]),
                                          "lambda_max": g.lambda_max, "lambda_fast": g.lambda_fast, "lambda_design": lam}
    if not any(s in L.system.force_sensors for s in w):
        mu = np.linalg.eigvals(sum(k * L.M[s] for s, k in w.items()))
        curves["radius"][c]["single"] = {d: np.array([tu.single_rate_radius(mu, x, L.rates.vision_period, d).max()
                                                      for x in lams]) for d in (0, 1)}


def _combination_verdicts(L: _Loop, c: str, w: dict, verdicts: dict, limits: dict, curves: dict | None,
                          progress: Progress) -> float:
    """``sampled_<c>``, ``positivity_<c>``, ``convergence_<c>``; returns λ_max of the combination [1/s]."""
    progress(f"checking '{c}': multi-rate limit of λ over {describe_set(L.system, L.rows)}")
    g = tu.gain_limits(L.M, c, w, L.sched, L.tau, L.rates.vision_period, delay=L.delay)
    loop = tu.MultirateLoop(L.M, w, L.sched, L.tau, L.delay)
    rho = loop.radius(L.lam)
    rho_w = float(rho.max())
    limits[c] = g.as_dict()
    verdicts[f"sampled_{c}"] = {
        "condition": "ρ(Φ) < 1: multi-rate loop stable at λ for every sampled θ", "holds": bool(rho_w < 1 - tu.RHO_TOL),
        "value": rho_w, "bound": 1.0, "margin": 1.0 - rho_w, "unit": "per vision period", "kind": "required",
        "sense": "<"}
    verdicts[f"positivity_{c}"] = _positivity_verdict(
        L.M, w, sample_directions(L.system, L.rows, w))
    verdicts[f"convergence_{c}"] = _convergence_verdict(L, c, w, rho, curves)
    if curves is not None:
        _radius_curves(L, c, w, loop, g, curves)
    return g.lambda_max


def _gain_verdicts(L: _Loop, lam_max: float, verdicts: dict) -> None:
    """``gain`` and ``gain_adaptive``: every gain below the multi-rate limit."""
    lam = L.lam
    verdicts["gain"] = {"condition": "λ < λ_max: the multi-rate sampled-data limit (min over combinations)",
                        "holds": bool(lam < lam_max), "value": lam, "bound": lam_max, "margin": lam_max - lam,
                        "relative_margin": lam_max / lam, "unit": "1/s", "kind": "required", "sense": "<"}
    ad = L.design.adaptive
    if ad is not None:
        top = max(ad["lambda_0"], ad["lambda_inf"])
        verdicts["gain_adaptive"] = {
            "condition": "max(λ₀, λ∞) < λ_max: every gain of the adaptive law below the sampled-data limit",
            "holds": bool(top < lam_max), "value": top, "bound": lam_max, "margin": lam_max - top,
            "relative_margin": lam_max / top, "unit": "1/s", "kind": "required", "sense": "<"}


def _force_curves(L: _Loop, n: str, kf: float, lam_top: float, k_range: tuple[float, float]) -> dict:
    h = L.rates.force_period
    lams = np.linspace(0, 2.0 * lam_top, 161)[1:]
    b0 = float(np.min(L.design.damping[n][:3]))
    bs = np.linspace(0, 2.5 * b0, 161)[1:]
    return {"lambdas": lams, "b": bs, "rho": tu.force_stability_map(lams, bs, k_range, kf, h, L.tau, L.delay),
            "rho_no_lag": tu.force_stability_map(lams, bs, k_range, kf, h, 0.0),
            "design": (lam_top, b0), "k_range": k_range, "kappa": kf, "a_max": tu.force_gain_limit(h, L.tau, L.delay)}


def _force_verdicts(L: _Loop, verdicts: dict, curves: dict | None) -> None:
    """``damping_<n>`` (eq. 26, force loop with robot lag) and ``dead_zone_<n>`` (eq. 28, a claim) per used force
    sensor."""
    a = L.assumptions
    for n in L.system.force_sensors:
        kf = kappa_force(L.design.weights, n)
        if kf == 0.0:
            continue
        klo, khi = stiffness_range(L.system, n, a)
        lam_top = L.lam_top
        verdicts[f"damping_{n}"] = force_condition(lam_top, kf, L.design.damping[n], khi, L.rates.force_period,
                                                   L.tau, L.delay)
        if curves is not None:
            curves.setdefault("force", {})[n] = _force_curves(L, n, kf, lam_top, (klo, khi))
        verdicts[f"dead_zone_{n}"] = dead_zone_verdict(L, n)


def dead_zone_verdict(L: _Loop, sensor: str) -> dict:
    """``dead_zone_<n>`` (a claim): with the design's dead-zones the top face's friction stays out of the force
    loop (eq. 28) and its moment out of the torque loop, and the peg passes the entrance, up to a friction
    μ_limit (:func:`toolkit.analysis.contact_phase.dead_zone_window`, the box's vision gains, the smallest over
    the combinations weighting the sensor with a camera), which must reach the work piece's μ. Without such a
    combination: information only (no face contact is analysed)."""
    f = L.system.force_sensors[sensor]
    _, khi = stiffness_range(L.system, sensor, L.assumptions)
    val = float(np.min(L.design.dead_zone[sensor][:2]))         # lateral; the axial one is dead_zone[2]
    val_n = float(L.design.dead_zone[sensor][2])
    mu_nom = float(f.contact.friction)
    rows = []
    for c, n in contact_pairs(L.system, L.design.weights):
        if n == sensor:
            g, _ = contact_gains(L.design, c, n, L.M, khi)
            rows.append((c, g, cp.dead_zone_window(g, f.contact.work_piece, mu=mu_nom)))
    if not rows:
        return {"condition": "no combination weights this sensor with a camera: no face contact", "holds": True,
                "value": val, "bound": 0.0, "margin": val, "unit": "N", "kind": "information",
                "note": "the force dead-zone is not checked against friction"}
    c, g, win = min(rows, key=lambda r: r[2]["mu_limit"])
    lo, hi = win["window_N"]
    push = (f"P = {win['push_N']:.3g} N, held at δ_n" if win["floored"] else f"P = {win['push_N']:.3g} N")
    wp = f.contact.work_piece
    m_face = cp.face_moment(wp, win["face_force_N"], mu_nom)
    return {
        "condition": f"μ_limit = min(δ_t / ({fr.DEADZONE_FACTOR:g}·N_face), (δ_r / N_face − ρ) / r, "
                     "the μ with P = S·2(1 + μ√(2/3))/(1 − 2μ√(2/3))·min(δ_t, δ_r / r)) ≥ μ of the work piece: the top face's friction "
                     "cannot drive the force loop (eq. 28) nor its moment the torque loop, and the push P slides the "
                     "tip's corner off the chamfer at the entrance "
                     f"(S = {cp.ENTRY_PUSH_SAFETY:g}); δ_t lateral, δ_n axial, δ_r torque dead-zones, "
                     "N_face = max(N₀, δ_n) and P = max(P₀, δ_n) from the design, over the box",
        "holds": bool(win["mu_limit"] >= mu_nom), "value": win["mu_limit"], "bound": mu_nom,
        "margin": win["mu_limit"] - mu_nom, "unit": "-", "kind": "claim", "sense": "≥",
        "note": f"'{c}': δ_t = {val:.3g} N, δ_n = {val_n:.3g} N, δ_r = {g.dz_torque:.3g} N·m; limits: "
                f"face friction {win['limits']['face_friction']:.3g}, face moment {win['limits']['face_moment']:.3g}, "
                f"entrance {win['limits']['entrance']:.3g}; lateral dead-zones that keep the face's friction and the "
                f"entrance at μ = {mu_nom:g}: [{lo:.3g}, {hi:.3g}] N (none above μ* = {win['mu_star']:.4g}; "
                f"{win['mu_star_best']:.3g} with δ_n ≥ N₀ = {win['free_face_force_N']:.3g} N), the face's moment "
                f"{m_face:.3g} N·m at μ = {mu_nom:g}; "
                f"N_face = {win['face_force_N']:.3g} N, {push}; the design's μ range reaches {g.mu:.3g}"}


def _contact_verdicts(L: _Loop, verdicts: dict, limits: dict) -> None:
    """``contact_static_<c>`` and ``contact_impact_<c>`` for the combinations weighting a camera and a force sensor."""
    d = L.design
    for c, n in contact_pairs(L.system, d.weights):
        ci = contact_inputs(L.system, d.weights[c], n, L.M, d.damping[n], d.dead_zone[n], L.assumptions,
                            L.rates.force_period, L.tau, L.delay)
        cc = contact_conditions(ci, L.lam_top)
        verdicts[f"contact_static_{c}"] = cc["static"]
        verdicts[f"contact_impact_{c}"] = cc["impact"]
        verdicts[f"insertion_{c}"], verdicts[f"envelope_{c}"] = _insertion_verdicts(L, c, ci)
        limits.setdefault("contact", {})[c] = {"lambda_impact_per_s": cc["lambda_impact"], "r_min": cc["r_min"],
                                               "kappa_ratio": cc["ratio"], "approach_speed_m_per_s": cc["v_a_m_per_s"],
                                               **{k: v for k, v in ci.items() if k != "cameras"}}


def _insertion_verdicts(L: _Loop, combination: str, ci: dict) -> tuple[dict, dict]:
    """``insertion_<c>``: the approach envelope lies inside the insertion region, and ``envelope_<c>``:
    the largest share of it that does (:mod:`toolkit.study.contact`)."""
    ph = contact_phase(L.design, L.M, ci["k"], ci["t_r"], largest=True)[combination]
    v = dict(ph["verdict"])
    f, ch = ph["face"], ph["chamfer"]
    v["note"] += (f"; face: N = {f.normal_force:.3g} N, rests ≤ {f.x_rest * 1e3:.2g} mm off (lead-in "
                  f"{f.lead_in * 1e3:.3g} mm); chamfer: tilt {ch['tilt_deg']:.2g}°, at the torque dead-zone "
                  f"{ch['threshold_tilt_deg']:.2g}° (limit {ch['entry_tilt_limit_deg']:.2g}°); "
                  "wedging judged on the loop's goal tilt per episode, not on these tilts")
    g = ph["taught_goal"]
    env = dict(ph["envelope_verdict"])
    if g is not None:
        goal = (f"; not in the landings: the goal taught from {g['teach_images']} image{'s' if g['teach_images'] > 1 else ''} with "
                f"{g['pixel_noise_px']:g} px noise puts the tip "
                f"{g['tip_median_m'] * 1e3:.2g} mm (median), {g['tip_p90_m'] * 1e3:.2g} mm (90 %) off the axis"
                + (f" (teach from ≥ {g['teach_images_needed']} averaged images for ≤ {g['target_m'] * 1e3:.2g} mm)"
                   if g["teach_images_needed"] > g["teach_images"] else ""))
        v["note"] += goal
        env["note"] += goal
    return v, env


def _assumed_samples(design: Design) -> np.ndarray:
    """The design set of the design's assumptions (nominal + samples, no worst cases)."""
    return design_set(design, worst=False)


def verify(design: Design, thetas: np.ndarray | None = None, progress: Progress = _noop,
           curves: dict | None = None) -> dict:
    """Recompute every condition of a design; returns ``{"verdicts", "limits", "failed", "samples", "_M"}``.

    Parameters
    ----------
    design : Design
        The design (λ [1/s], κ, B [N·s/m], dead-zones [N], adaptive law) and its system.
    thetas : (N, dim) ndarray, optional
        Calibration errors θ_j to verify on (file units); default: the nominal
        point and the samples of the design's assumptions.
    progress : callable, optional
        Called with one line per step.
    curves : dict, optional
        If given, filled with the plot curves (spectral radius, convergence, force region).

    Notes
    -----
    Required conditions (a failing one makes :func:`check` fail):
    ``gain`` (λ below the multi-rate limit of every combination),
    ``gain_adaptive`` (λ₀, λ∞ below it), ``damping_<sensor>`` (B above the
    safe damping, eq. 26), ``sampled_<combination>`` (ρ(Φ) < 1 on every sample),
    ``positivity_<combination>`` (``λ_min(sym Σκ_iM_i) ≥ margin``, eq. 13-14,
    or a common Lyapunov ``P`` when ``P = I`` fails), ``contact_static_<c>``
    and ``contact_impact_<c>`` (contact force ≤ F_max). Claims (reported, not
    failing :func:`check`): ``dead_zone_<sensor>`` (the face's friction and moment
    and the entrance hold up to the work piece's μ) and ``insertion_<c>`` (the approach
    envelope). κ summing to 1 is checked when the file is loaded. ``_M`` holds
    the M_i(θ_j) stacks.
    """
    thetas = _assumed_samples(design) if thetas is None else thetas
    L = _loop_of(design, thetas)
    verdicts: dict[str, dict] = {}
    limits: dict[str, Any] = {}
    lam_max = float("inf")
    for c, w in design.weights.items():
        lam_max = min(lam_max, _combination_verdicts(L, c, w, verdicts, limits, curves, progress))
    _gain_verdicts(L, lam_max, verdicts)
    _force_verdicts(L, verdicts, curves)
    _contact_verdicts(L, verdicts, limits)
    failed = [k for k, v in verdicts.items() if v.get("kind") == "required" and not v["holds"]]
    return {"verdicts": verdicts, "limits": limits, "failed": failed, "samples": len(thetas),
            "calibration_errors": n_calibration_errors(design.system, thetas), "set": describe_set(design.system, thetas),
            "_M": L.M}


def check(design: Design, progress: Progress = _noop) -> dict:
    """Re-verify a design on the sample set of its assumptions (``taskfn check``).

    Parameters
    ----------
    design : Design
        A tuned design, one edited by hand, or a system file's own values
        (:func:`toolkit.spec.design_file.load_design` reads both).
    progress : callable, optional
        Called with one line per step.

    Returns
    -------
    dict
        ``{"ok", "failed", "verdicts", "limits", "samples", "recorded"}``:
        ``ok`` when every required condition holds, ``failed`` the names of
        the ones that do not, ``recorded`` the ``holds`` stored in the file.

    Examples
    --------
    The shipped system's own values (λ = 0.1 1/s, κ = 0.5/0.5, a 2 N
    dead-zone) on its 256 samples; skipped because it takes one to a few
    minutes (``tests/cli/test_tune_commands.py`` runs it):

    >>> import toolkit as tf
    >>> rep = tf.check(tf.load_design(tf.default_system_path()))  # doctest: +SKIP
    >>> rep["ok"], rep["failed"]  # doctest: +SKIP
    (False, ['contact_impact_insertion'])
    """
    thetas = design_set(design, progress=progress)
    rep = verify(design, thetas=thetas, progress=progress)
    rep.pop("_M", None)
    rep["ok"] = not rep["failed"]
    rep["recorded"] = {k: v.get("holds") for k, v in design.verdicts.items()}
    recorded = design.provenance.get("embedded_system_sha256")
    if recorded:
        same = recorded == embedded_hash(design.system.raw)
        rep["verdicts"]["provenance"] = {
            "condition": "the embedded [system] is the one the design was tuned from (embedded_system_sha256)",
            "holds": bool(same), "kind": "information",
            "note": "unchanged" if same else "the [system] section was edited after tuning; the conditions above are re-verified on it"}
    return rep
