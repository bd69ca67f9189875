"""The gain-tuning study and the re-verification of a design.

:func:`tune` derives a design from a system: κ by SDP (:mod:`toolkit.analysis.lmi`),
λ from the sampled-data limits (:mod:`toolkit.analysis.sampled`), the damping ``B``
from the force-loop limit with the robot lag, the dead-zone from friction
(:mod:`toolkit.analysis.friction`), an adaptive law inside the limit; each comes
with the bound it satisfies and its margin (``Design.verdicts``).
:func:`check` recomputes every condition for a design — also one edited by
hand — and reports which ones fail.

Both return plain data (dicts with units in the key names) that the CLI
prints; curves for the plots are in ``TuneResult.curves``.
"""

from __future__ import annotations

import datetime as _dt
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.optimize import minimize

from toolkit._version import __version__
from toolkit.analysis import contact_force as cfm
from toolkit.analysis import friction as fr
from toolkit.analysis import lmi
from toolkit.analysis import sampled as tu
from toolkit.errors import TaskfnError
from toolkit.paper.calibration import ErrorBox
from toolkit.paper.positivity import lambda_min_sym
from toolkit.paper.system import System
from toolkit.spec.design_file import Design, design_from_system, embedded_hash

#: default study settings (all recorded in the design's assumptions)
DEFAULTS = dict(samples=256, seed=0, method="sobol", worst_cases=8, kappa_min=0.05, gain_margin=2.0,
                damping_margin=2.0, normal_force_N=10.0, initial_error_px=50.0, convergence_px=1.0,
                friction_spread=0.5, lyapunov_samples=8, kappa_tie=0.01, compute_delay_steps=0, adaptive_ratio=4.0, adaptive_half_error=0.02,
                max_contact_force_N=20.0, position_mismatch_mm=5.0, approach_error_mm=35.0, force_margin=1.25)
#: a positivity verdict holds when λ_min(sym M) ≥ this (never strict positivity)
POSITIVITY_MARGIN = 1e-6

Progress = Callable[[str], None]


def _noop(msg: str) -> None:
    pass


# ---------------------------------------------------------------------------
# calibration-error samples and worst cases
# ---------------------------------------------------------------------------
def sample_set(system: System, box: ErrorBox, n: int, method: str, seed: int) -> np.ndarray:
    """Nominal point + ``n`` samples of the box (file units)."""
    return np.vstack([box.nominal(), box.sample(n, method=method, seed=seed)]) if n > 0 else box.nominal()[None]


def robust_worst_cases(system: System, outputs, seed: int = 0) -> np.ndarray:
    """Worst calibration errors of ``λ_min(sym M)`` and ``min Re eig M`` per output (toolkit.analysis.robust, IPOPT).

    Returns an empty array when the robustness module is unavailable or the
    system's box differs from the one to verify.
    """
    try:
        from toolkit.analysis.robust import worst_case
    except ImportError:  # pragma: no cover - robust is a sibling feature
        return np.zeros((0, system.box.dim))
    out = []
    for o in outputs:
        for cond in ("sym", "eig"):
            wc = worst_case(system, o, cond, seed=seed)
            out.append(np.asarray(wc.theta, float))
    return np.array(out) if out else np.zeros((0, system.box.dim))


def worst_cases(system: System, box: ErrorBox, thetas: np.ndarray, combos: dict, k: int) -> np.ndarray:
    """Worst cases of every camera and combination: :mod:`toolkit.analysis.robust` (when the
    box is the system's) plus a local minimisation (L-BFGS-B in the box) of
    ``λ_min(sym M_c(θ))`` from the ``k`` worst samples of each combination.

    Returns the points found (file units).
    """
    if k <= 0 or box.dim == 0:
        return np.zeros((0, box.dim))
    extra = np.zeros((0, box.dim))
    if np.array_equal(box.lo, system.box.lo) and np.array_equal(box.hi, system.box.hi):
        extra = robust_worst_cases(system, list(system.cameras) + list(combos))
    F = system.function
    names = system.output_names
    M = system.evaluate(thetas)
    lo, hi = box.lo, box.hi
    out = []
    for c, w in combos.items():
        marg = lmi.combined_margin(M, w)
        idx = np.argsort(marg)[:k]

        def f(th, w=w):
            res = F(th)
            res = res if isinstance(res, (list, tuple)) else [res]
            Ms = {n_: np.asarray(r.full()) for n_, r in zip(names, res)}
            return float(lambda_min_sym(sum(kk * Ms[s] for s, kk in w.items())))

        for i in idx:
            r = minimize(f, thetas[i], method="L-BFGS-B", bounds=list(zip(lo, hi)), options={"maxiter": 30})
            out.append(np.clip(r.x, lo, hi))
    return np.vstack([extra, np.array(out)]) if out else extra


# ---------------------------------------------------------------------------
# per-combination helpers
# ---------------------------------------------------------------------------
def _vision_part(system: System, w: dict) -> dict:
    return {s: k for s, k in w.items() if s in system.cameras}


def _force_part(system: System, w: dict) -> dict:
    return {s: k for s, k in w.items() if s in system.force_sensors}


def _kappa_force(design_weights: dict, sensor: str) -> float:
    return max([w.get(sensor, 0.0) for w in design_weights.values()] + [0.0])


def _k_range(system: System, sensor: str, assumptions: dict) -> tuple[float, float]:
    if "stiffness_N_per_m" in assumptions:
        a = assumptions["stiffness_N_per_m"]
        return float(a[0]), float(a[1])
    d = design_from_system(system)
    a = d.assumptions["stiffness_N_per_m"]
    return float(a[0]), float(a[1])


def force_condition(lam: float, kappa_f: float, b: np.ndarray, k_max: float, h: float, tau: float, delay: int = 0) -> dict:
    """The force-loop verdict: smallest force-axis damping ≥ λ κ_f k_max / a_max(T_f, τ_r)."""
    bsafe = tu.smallest_safe_damping(lam, kappa_f, k_max, h, tau, delay)
    bmin = float(np.min(np.asarray(b, float)[:3]))
    return {"condition": "min(b_force) ≥ b_safe = λ·κ_f·k_max / a_max(T_f, τ_r)  (force loop per direction, robot lag)",
            "holds": bool(bmin >= bsafe), "value": bmin, "bound": bsafe, "margin": bmin - bsafe,
            "relative_margin": bmin / bsafe if bsafe > 0 else float("inf"), "unit": "N·s/m", "kind": "required"}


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
    _, khi = _k_range(system, sensor, assumptions)
    b = np.asarray(damping, float)[:3]
    dz = np.asarray(dead_zone, float)[:3]
    return {"kappa_c": kc, "kappa_f": float(w.get(sensor, 0.0)), "cameras": cams, "m_n": m_n,
            "b": float(n @ np.diag(b) @ n), "dead_zone": float(np.max(np.abs(n) * dz)), "k": khi,
            "t_r": cfm.reaction_time(force_period, robot_lag, delay),
            "f_max": float(assumptions.get("max_contact_force_N", DEFAULTS["max_contact_force_N"])),
            "delta": float(assumptions.get("position_mismatch_mm", DEFAULTS["position_mismatch_mm"])) * 1e-3,
            "e_a": float(assumptions.get("approach_error_mm", DEFAULTS["approach_error_mm"])) * 1e-3}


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
            "unit": "N", "kind": "required",
            "note": f"κ_f/κ_c = {ratio:.4g} vs r_min = m_n·b·(δ − F_max/k)/F_max = {r_min:.4g} (b = {ci['b']:.4g} N·s/m, "
                    f"m_n = {ci['m_n']:.4g}, δ = {ci['delta'] * 1e3:g} mm, k_max = {ci['k']:.3g} N/m, δ_dz = {ci['dead_zone']:.3g} N)"},
        "impact": {
            "condition": "F_imp = F_qs(e_a) + k_max·v_a·t_r ≤ F_max with v_a = λ κ_c m_n e_a, t_r = (1+d)T_f + τ_r: "
                         "peak force at first contact (approach_error_mm)",
            "holds": bool(f_imp <= ci["f_max"]), "value": f_imp, "bound": ci["f_max"], "margin": ci["f_max"] - f_imp,
            "unit": "N", "kind": "required",
            "note": f"λ = {lam_top:.4g} vs λ_imp = {lam_imp:.4g} 1/s; v_a = {v_a * 1e3:.3g} mm/s, e_a = {ci['e_a'] * 1e3:g} mm, "
                    f"t_r = {ci['t_r'] * 1e3:g} ms"},
        "lambda_impact": lam_imp, "r_min": r_min, "ratio": ratio, "v_a_m_per_s": v_a,
    }


def _contact_pairs(system: System, weights: dict) -> list[tuple[str, str]]:
    """(combination, force sensor) pairs with both a camera and the force sensor weighted."""
    return [(c, n) for c, w in weights.items() for n in system.force_sensors
            if w.get(n, 0) > 0 and any(w.get(s, 0) > 0 for s in system.cameras)]


def _ms_of(system: System, thetas: np.ndarray) -> dict:
    return system.evaluate(thetas)


def _round_weights(w: dict, digits: int = 6) -> dict:
    """κ rounded to ``digits`` decimals (solver noise off), still summing to 1; verified afterwards."""
    r = {s: round(float(k), digits) for s, k in w.items()}
    big = max(r, key=r.get)
    r[big] = round(1.0 - sum(v for s, v in r.items() if s != big), digits + 6)
    return r


@dataclass
class TuneResult:
    """What :func:`tune` found: the design, tables (JSON-ready) and plot curves."""

    design: Design
    tables: dict = field(default_factory=dict)
    curves: dict = field(default_factory=dict)


# ---------------------------------------------------------------------------
# the study
# ---------------------------------------------------------------------------
def tune(system: System, progress: Progress = _noop, **opts: Any) -> TuneResult:
    """Derive λ, κ, B, dead-zones and the adaptive law of a system; verify them.

    Options (defaults in :data:`DEFAULTS`): ``samples``, ``seed``, ``method``,
    ``worst_cases``, ``kappa_min``, ``gain_margin`` (λ ≤ λ_max / gain_margin),
    ``damping_margin`` (b = damping_margin · b_safe), ``normal_force_N``,
    ``initial_error_px``, ``convergence_px``, ``kappa_tie`` (κ within this relative
    margin of the SDP optimum and closest to the system's κ), ``friction_spread`` (μ range
    ``μ·(1 ± spread)``), ``lyapunov_samples``, ``adaptive_ratio`` (λ₀/λ∞),
    ``adaptive_half_error`` (‖e‖∞ at which λ is halfway [m, rad]),
    ``compute_delay_steps`` (ticks of T_f between a sample and its use).
    """
    unknown = set(opts) - set(DEFAULTS)
    if unknown:
        raise TaskfnError(f"tune: unknown options {sorted(unknown)}; known: {sorted(DEFAULTS)}")
    o = {**DEFAULTS, **opts}
    if o["gain_margin"] < 1 or o["damping_margin"] < 1:
        raise TaskfnError("tune: gain_margin and damping_margin must be ≥ 1")
    base = design_from_system(system)
    box = system.box
    rates = system.rates
    sched = tu.schedule(system)
    tau = rates.robot_lag
    dly = int(o["compute_delay_steps"])
    tables: dict[str, Any] = {}
    curves: dict[str, Any] = {}
    o_assume = {**base.assumptions, "max_contact_force_N": float(o["max_contact_force_N"]),
                "position_mismatch_mm": float(o["position_mismatch_mm"]), "approach_error_mm": float(o["approach_error_mm"])}

    # 1. samples + worst cases --------------------------------------------------
    progress(f"sampling {o['samples']} calibration errors ({o['method']}, seed {o['seed']})")
    thetas = sample_set(system, box, o["samples"], o["method"], o["seed"])
    progress(f"searching worst cases ({o['worst_cases']} local searches per combination)")
    wc = worst_cases(system, box, thetas, system.combinations, o["worst_cases"])
    thetas = np.vstack([thetas, wc]) if len(wc) else thetas
    M0 = _ms_of(system, thetas)

    # 2. κ by SDP ---------------------------------------------------------------
    weights: dict[str, dict[str, float]] = {}
    tables["weights"] = {}
    for c, w in system.combinations.items():
        progress(f"κ design for '{c}' (SDP over {len(thetas)} calibration errors)")
        if len(w) == 1:
            weights[c] = {s: 1.0 for s in w}
            tables["weights"][c] = {"weights": weights[c], "note": "single sensor"}
            continue
        # quasi-static contact force: κ_f ≥ r_min·κ_c with b = the system's damping along the normal
        ratio = None
        for cc, n in _contact_pairs(system, {c: w}):
            ci = contact_inputs(system, w, n, M0, base.damping[n], base.dead_zone[n], o_assume, rates.force_period,
                                tau, dly, upper_mix=True)
            r_min = cfm.min_force_ratio(ci["b"], ci["m_n"], ci["delta"], ci["k"], ci["f_max"])
            ratio = (n, ci["cameras"], r_min)
            tables.setdefault("contact", {})[c] = {"r_min": r_min, "b_ref_Ns_per_m": ci["b"], "m_n_upper": ci["m_n"],
                                                   "note": "SDP constraint κ_f ≥ r_min·κ_c, r_min = m_n·b_ref·(δ − F_max/k_max)/F_max "
                                                           "with b_ref the system's damping along the normal; the designed b must "
                                                           "then stay ≤ b_ref (checked by the contact_static verdict)"}
        wd = lmi.design_weights(M0, list(w), o["kappa_min"], w, o["kappa_tie"], ratio_min=ratio)
        if o["worst_cases"] > 0:
            # second round: the worst cases of the combination with the new weights join the set
            trial = base.replace(weights={**system.combinations, c: wd.weights}).system
            more = robust_worst_cases(trial, [c])
            if len(more):
                thetas = np.vstack([thetas, more])
                M0 = _ms_of(system, thetas)
                wd = lmi.design_weights(M0, list(w), o["kappa_min"], w, o["kappa_tie"], ratio_min=ratio)
        if not wd.verified:
            raise TaskfnError(f"κ design for {c!r}: NumPy re-verification disagrees with the solver ({wd.margin} vs {wd.solver_margin})")
        weights[c] = _round_weights(wd.weights)
        tables["weights"][c] = wd.as_dict()

    # 3. λ from the vision part of every combination ---------------------------
    tables["gain"] = {}
    lam_candidates = []
    for c, w in weights.items():
        wv = _vision_part(system, w)
        if not wv:
            continue
        progress(f"sampled-data limits of λ for '{c}' (vision part, multi-rate with robot lag)")
        g = tu.gain_limits(M0, c, wv, sched, tau, rates.vision_period, delay=dly)
        tables["gain"][c] = {"vision_part": g.as_dict()}
        lam_candidates.append(min(g.lambda_fast, g.lambda_max / o["gain_margin"]))
    if not lam_candidates:
        raise TaskfnError("tune: no camera in any combination; the gain study needs a vision loop")
    lam_vision = float(min(lam_candidates))
    a_max = tu.force_gain_limit(rates.force_period, tau, dly)
    pairs = _contact_pairs(system, weights)
    # the dead-zone depends on friction only (step 6); known now for the contact bounds
    dz_pre = {n: fr.smallest_dead_zone(f.contact.friction * (1 + o["friction_spread"]), o["normal_force_N"],
                                       float(f.noise[0]))["value"] for n, f in system.force_sensors.items()}

    def _damping_for(lam: float):
        """Steps 4-5 at gain λ: B from the force loop, raised until the coupled loop keeps its gain margin."""

        # 4. damping from the force loop -------------------------------------------
        damping = {n: np.asarray(v, float).copy() for n, v in base.damping.items()}
        a_max = tu.force_gain_limit(rates.force_period, tau, dly)
        tables["damping"] = {}
        for n, f in system.force_sensors.items():
            kf = _kappa_force(weights, n)
            klo, khi = _k_range(system, n, base.assumptions)
            if kf == 0.0:
                continue
            bsafe = tu.smallest_safe_damping(lam, kf, khi, rates.force_period, tau, dly)
            b_force = o["damping_margin"] * bsafe
            s = b_force / float(np.min(f.damping[:3]))
            damping[n] = np.asarray(f.damping, float) * s
            tables["damping"][n] = {"a_max_per_s": a_max, "kappa_force": kf, "k_range_N_per_m": [klo, khi],
                                    "b_safe_Ns_per_m": bsafe, "b_design_Ns_per_m": b_force, "scale_of_system_B": s}

        # 5. the full loop at the design (doubling B if the coupled loop needs it) ---
        dz = {n: np.asarray(v, float).copy() for n, v in base.dead_zone.items()}
        design = base.replace(gain=lam, weights=weights, damping=damping, dead_zone=dz)
        # the coupled loop must keep the gain margin too: ρ(Φ) < 1 at gain_margin·λ (the stable set
        # in λ is an interval), else raise B by 25 % (the force mode is what limits the coupled loop)
        lam_test = o["gain_margin"] * lam * (1 - 1e-3)
        for _ in range(24):
            M = _ms_of(design.system, thetas)
            bad = [c for c, w in weights.items()
                   if tu.MultirateLoop(M, w, sched, tau, dly).radius(lam_test).max() >= 1 - tu.RHO_TOL]
            if not bad or not any(_force_part(system, weights[c]) for c in bad):
                break
            progress(f"coupled loop of {bad} below the gain margin at {lam_test:.4g} 1/s: raising the damping by 25 %")
            damping = {n: 1.25 * v for n, v in damping.items()}
            design = design.replace(damping=damping)
            for n in tables["damping"]:
                tables["damping"][n]["b_design_Ns_per_m"] = float(np.min(damping[n][:3]))
                tables["damping"][n]["raised_for_coupled_gain_margin"] = True
        else:
            raise TaskfnError("tune: no damping found that gives the coupled vision + force loop its gain margin")

        return damping, design, M

    # contact tasks: λ with F_imp(λ, b(λ)) ≤ F_max / force_margin, b(λ) = damping_margin·b_safe(λ) (b grows with λ,
    # so F_imp is increasing in λ: bisection); after the coupled-loop raises of B, λ shrinks until it holds
    f_target = o["max_contact_force_N"] / o["force_margin"]

    def _impact_at(lam_: float, damp: dict | None, Ms: dict) -> tuple[float, dict]:
        worst, info = -np.inf, {}
        for c, n in pairs:
            kf = _kappa_force(weights, n)
            if damp is None:
                bs = o["damping_margin"] * tu.smallest_safe_damping(lam_, kf, _k_range(system, n, base.assumptions)[1],
                                                                    rates.force_period, tau, dly)
                B = np.asarray(base.damping[n], float) * bs / float(np.min(base.damping[n][:3]))
            else:
                B = damp[n]
            dzv = np.full(6, dz_pre[n])
            ci = contact_inputs(system, weights[c], n, Ms, B, dzv, o_assume, rates.force_period, tau, dly)
            f_imp = cfm.impact_force(lam_, ci["kappa_c"], ci["kappa_f"], ci["b"], ci["m_n"], ci["e_a"], ci["k"], ci["t_r"],
                                     ci["dead_zone"])
            if f_imp > worst:
                worst, info = f_imp, {"combination": c, "sensor": n, **{k: v for k, v in ci.items() if k != "cameras"}}
        return float(worst), info

    lam = lam_vision
    tables["contact_gain"] = {"lambda_vision_per_s": lam_vision, "F_target_N": f_target}
    if pairs:
        if _impact_at(lam, None, M0)[0] > f_target:
            lo_, hi_ = 0.0, lam
            while hi_ - lo_ > tu.BISECT_RTOL * hi_:
                mid = 0.5 * (lo_ + hi_)
                lo_, hi_ = (mid, hi_) if _impact_at(mid, None, M0)[0] <= f_target else (lo_, mid)
            lam = lo_
            progress(f"contact tasks: λ lowered from {lam_vision:.4g} to {lam:.4g} 1/s so the impact force stays ≤ "
                     f"{f_target:.3g} N (F_max / force_margin)")
        tables["contact_gain"]["lambda_impact_design_per_s"] = lam
    if lam <= 0:
        raise TaskfnError("tune: no gain λ > 0 keeps the contact force below max_contact_force_N "
                          "(the dead-zone or the quasi-static force alone exceeds it)")
    for _outer in range(20):
        damping, design, M = _damping_for(lam)
        f_imp, info = _impact_at(lam, damping, M) if pairs else (-np.inf, {})
        if f_imp <= f_target * (1 + 1e-9):
            break
        progress(f"B raised for the coupled loop: impact force {f_imp:.3g} N > {f_target:.3g} N; λ × 0.9")
        lam *= 0.9
    else:
        raise TaskfnError("tune: no λ found that keeps the impact force below the target with the coupled-loop damping")
    tables["contact_gain"].update({"lambda_per_s": lam, "impact_force_N": f_imp, **({"worst": info} if info else {})})
    dz = {n: np.asarray(v, float).copy() for n, v in base.dead_zone.items()}

    # 6. dead-zone from friction -----------------------------------------------
    tables["friction"] = {}
    for n, f in system.force_sensors.items():
        kf = _kappa_force(weights, n)
        if kf == 0.0:
            continue
        mu = f.contact.friction
        mu_range = (mu * (1 - o["friction_spread"]), mu * (1 + o["friction_spread"]))
        cands = [(c, w) for c, w in weights.items() if w.get(n, 0) > 0 and _vision_part(system, w)]
        c, w = cands[0] if cands else (None, {})
        wv = _vision_part(system, w)
        kv = sum(wv.values()) if wv else 1.0
        Mv = sum(k * M[s] for s, k in wv.items()) / kv if wv else np.eye(6)[None]
        m_v = float(lambda_min_sym(Mv).min())
        pm = tu.pixel_map(system)
        nrm = np.asarray(f.contact.points[0].normal, float)
        tang = np.linalg.svd(nrm[None])[2][1:]
        px_per_m = max(float(np.abs(pm[s][:, :3] @ t).max()) for s in wv for t in tang) if wv else float("nan")
        klo, _ = _k_range(system, n, base.assumptions)
        b_t = float(np.min(damping[n][:3]))
        st = fr.study(n, mu_range, o["normal_force_N"], b_t, kf, kv, m_v, px_per_m, klo, float(f.noise[0]))
        tables["friction"][n] = {"combination": c, **st.as_dict()}
        dz[n] = dz[n].copy()
        dz[n][:3] = st.dead_zone_N
        dz[n][3:] = np.maximum(dz[n][3:], fr.NOISE_SIGMAS * np.asarray(f.noise[3:], float))
        curves.setdefault("friction", {})[n] = {**fr.tradeoff_curve(
            st, np.linspace(0, 2 * st.dead_zone_N, 200), np.linspace(mu_range[0], mu_range[1], 3)),
            "design_N": st.dead_zone_N}
    design = design.replace(dead_zone=dz)

    # 7. adaptive law inside the limit -----------------------------------------
    lam_inf = lam / o["adaptive_ratio"]
    slope = (lam - lam_inf) * np.log(2.0) / o["adaptive_half_error"]
    design = design.replace(adaptive={"lambda_0": lam, "lambda_inf": lam_inf, "slope_0": float(slope)})

    # 8. assumptions and provenance --------------------------------------------
    mus = [f.contact.friction for f in system.force_sensors.values()]
    assumptions = {
        "error_box": {p.key: [p.lo, p.hi] for p in box.params},
        "samples": int(o["samples"]), "method": o["method"], "seed": int(o["seed"]),
        "worst_cases": int(o["worst_cases"]), "kappa_min": float(o["kappa_min"]),
        "normal_force_N": float(o["normal_force_N"]), "initial_error_px": float(o["initial_error_px"]),
        "convergence_px": float(o["convergence_px"]), "compute_delay_steps": dly,
        "max_contact_force_N": float(o["max_contact_force_N"]), "position_mismatch_mm": float(o["position_mismatch_mm"]),
        "approach_error_mm": float(o["approach_error_mm"]),
        "notes": [
            "verdicts hold on the sampled set: nominal + samples + worst cases of the error box (not the whole box)",
            f"multi-rate model: force tick {rates.force_period * 1e3:g} ms, cameras sampled {rates.inter_camera_delay * 1e3:g} ms apart every {rates.vision_period * 1e3:g} ms, first-order robot lag {tau * 1e3:g} ms, computation delay {dly} tick(s)",
            "linearised about the goal (ê_i = M_i x); the adaptive law is verified as a frozen gain (every λ in [λ∞, λ₀] is below the limit)",
            "damping convention: velocity = force / damping (C = B⁻¹, eq. 26); the paper's eq. 28 writes B|τ| for B⁻¹|τ|",
            f"gain_margin = {o['gain_margin']:g} (λ ≤ λ_max / gain_margin), damping_margin = {o['damping_margin']:g} (b = damping_margin · b_safe)",
            f"contact forces (toolkit.analysis.contact_force): F_max = {o['max_contact_force_N']:g} N (the robot maker's recommended maximum, ASSUMPTION); "
            f"the vision goal may lie δ = {o['position_mismatch_mm']:g} mm beyond the true contact (ASSUMPTION: calibration-induced "
            f"positioning error); first contact with a vision residual ≤ e_a = {o['approach_error_mm']:g} mm along the normal "
            f"(the initial error); λ chosen so the impact force ≤ F_max / {o['force_margin']:g}",
        ],
    }
    if system.force_sensors:
        klo = min(_k_range(system, n, base.assumptions)[0] for n in system.force_sensors)
        khi = max(_k_range(system, n, base.assumptions)[1] for n in system.force_sensors)
        assumptions["stiffness_N_per_m"] = [klo, khi]
        assumptions["friction"] = [min(mus) * (1 - o["friction_spread"]), max(mus) * (1 + o["friction_spread"])]
    provenance = {
        "taskfn_version": __version__, "system_file": system.source or "", "system_sha256": system.source_sha256 or "",
        "embedded_system_sha256": embedded_hash(system.raw),
        "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "command": "taskfn tune", "solver": lmi._solver(),
    }
    design = design.replace(assumptions=assumptions, provenance=provenance,
                            description=f"Tuned by taskfn {__version__} from {system.name}")

    # 9. verdicts (the same code as `taskfn check`) + Lyapunov ------------------
    progress("verifying the design (sampled-data limits, force loop, positivity)")
    rep = verify(design, thetas=thetas, progress=progress, curves=curves)
    verdicts = rep["verdicts"]
    for c, w in (weights.items() if o["lyapunov_samples"] > 0 else ()):
        progress(f"discrete Lyapunov certificate for '{c}' (SDP on the {o['lyapunov_samples']} worst samples)")
        loop = tu.MultirateLoop(rep["_M"], w, sched, tau, dly)
        Phi = lmi.reduce_lifted(loop.monodromy(lam))
        idx = list(np.argsort(-tu.spectral_radius(Phi))[:o["lyapunov_samples"]])
        for _round in range(2):   # cutting planes: add the samples the last P does not cover
            cert = lmi.discrete_lyapunov(Phi[idx])
            if cert.P is None:
                r_all = float("inf")
                break
            per = np.array([lmi.verify_discrete(cert.P, Phi[j:j + 1]) for j in range(len(Phi))])
            r_all = float(per.max())
            if r_all < 1 - lmi.CERT_MARGIN:
                break
            idx += [int(j) for j in np.argsort(-per)[:4] if j not in idx]
        ok = bool(cert.verified and r_all < 1 - lmi.CERT_MARGIN)
        verdicts[f"lyapunov_{c}"] = {
            "condition": "∃ P ≻ 0: Φ_jᵀ P Φ_j ≺ P for every sampled θ_j (V = zᵀPz decreases each vision period)",
            "holds": ok, "value": r_all, "bound": 1.0, "margin": 1.0 - r_all, "unit": "contraction of √V per period",
            "kind": "certificate",
            "note": f"holds on the sampled set ({len(thetas)} calibration errors); P from the {len(idx)} worst, checked with NumPy on all; cond(P) = {cert.condition_number:.3g}" if ok else "not found",
        }
        tables.setdefault("lyapunov", {})[c] = {**cert.as_dict(), "contraction_all_samples": r_all}
    design = design.replace(verdicts=verdicts)

    # 10. independent validation sample ---------------------------------------
    progress("validating on an independent sample")
    val = verify(design, thetas=sample_set(system, box, o["samples"], o["method"], o["seed"] + 1))
    tables["validation"] = {k: {kk: vv for kk, vv in v.items() if kk in ("holds", "value", "bound", "margin")}
                            for k, v in val["verdicts"].items()}
    tables["verdicts"] = verdicts
    tables["limits"] = rep["limits"]
    return TuneResult(design, tables, curves)


# ---------------------------------------------------------------------------
# verification (tune's last step and `taskfn check`)
# ---------------------------------------------------------------------------
def verify(design: Design, thetas: np.ndarray | None = None, progress: Progress = _noop,
           curves: dict | None = None) -> dict:
    """Recompute every condition of a design; returns ``{"verdicts", "limits", "failed"}``.

    Required conditions (a failing one makes :func:`check` fail):
    ``gain`` (λ below the multi-rate limit of every combination),
    ``gain_adaptive`` (λ₀, λ∞ below it), ``damping_<sensor>`` (B above the
    safe damping), ``dead_zone_<sensor>`` (above the largest friction force),
    ``sampled_<combination>`` (ρ(Φ) < 1 on every sample),
    ``positivity_<combination>`` (``λ_min(sym Σκ_iM_i) ≥ margin``, or a
    common Lyapunov ``P`` when ``P = I`` fails). κ summing to 1 is checked
    when the file is loaded.
    """
    system = design.system
    a = design.assumptions
    box = design.error_box()
    if thetas is None:
        thetas = sample_set(system, box, int(a.get("samples", DEFAULTS["samples"])), a.get("method", "sobol"),
                            int(a.get("seed", 0)))
    rates = design.rates
    sched = tu.schedule(system, rates)
    tau = rates.robot_lag
    dly = int(a.get("compute_delay_steps", 0))
    lam = design.gain
    M = system.evaluate(thetas)
    verdicts: dict[str, dict] = {}
    limits: dict[str, Any] = {}
    lam_max = float("inf")
    for c, w in design.weights.items():
        progress(f"checking '{c}': multi-rate limit of λ over {len(thetas)} calibration errors")
        g = tu.gain_limits(M, c, w, sched, tau, rates.vision_period, delay=dly)
        loop = tu.MultirateLoop(M, w, sched, tau, dly)
        rho = loop.radius(lam)
        rho_w = float(rho.max())
        limits[c] = g.as_dict()
        lam_max = min(lam_max, g.lambda_max)
        verdicts[f"sampled_{c}"] = {
            "condition": "ρ(Φ) < 1: multi-rate loop stable at λ for every sampled θ", "holds": bool(rho_w < 1 - tu.RHO_TOL),
            "value": rho_w, "bound": 1.0, "margin": 1.0 - rho_w, "unit": "per vision period", "kind": "required"}
        marg = lmi.combined_margin(M, w)
        pos = {"condition": "λ_min(sym Σ κ_i M_i) ≥ margin on every sampled θ (paper, P = I)",
               "holds": bool(marg.min() >= POSITIVITY_MARGIN), "value": float(marg.min()), "bound": POSITIVITY_MARGIN,
               "margin": float(marg.min() - POSITIVITY_MARGIN), "kind": "required"}
        if not pos["holds"]:
            Mc = sum(k * M[s] for s, k in w.items())
            cert = lmi.common_lyapunov(Mc)
            pos["note"] = f"P = I fails; common Lyapunov P: {cert.label}"
            if cert.verified:
                pos["holds"] = True
                pos["condition"] = "∃ P ≻ 0: M_jᵀP + PM_j ≻ 0 on every sampled θ (common Lyapunov function, less conservative than P = I)"
                pos["value"] = cert.margin
                pos["bound"] = 0.0
                pos["margin"] = cert.margin
        verdicts[f"positivity_{c}"] = pos
        # convergence
        pm = tu.pixel_map(system)
        cams = [s for s in w if s in system.cameras and w[s] > 0]
        e0 = float(a.get("initial_error_px", DEFAULTS["initial_error_px"]))
        e1 = float(a.get("convergence_px", DEFAULTS["convergence_px"]))
        t_asym = tu.convergence_time(rho_w, rates.vision_period, e0, e1)
        t_sim = float("nan")
        if cams:
            j = int(np.argmax(rho))
            M1 = {s: M[s][j] for s in w}
            periods = int(min(2000, max(20, 3 * np.ceil(t_asym / rates.vision_period)) if np.isfinite(t_asym) else 200))
            hist_all = []
            t_sim = 0.0
            for ax in range(6):
                x0 = np.zeros(6)
                x0[ax] = 1.0
                px0 = max(float(np.abs(pm[s] @ x0).max()) for s in cams)
                x0 *= e0 / px0
                xs = tu.history(M1, w, lam, sched, tau, x0, periods, dly)
                px = np.array([max(float(np.abs(pm[s] @ x).max()) for s in cams) for x in xs])
                hist_all.append(px)
                below = np.where(px <= e1)[0]
                # first period after which the error stays below the target
                above = np.where(px > e1)[0]
                k_conv = (above[-1] + 1) if above.size else 0
                t_sim = max(t_sim, (k_conv if below.size else np.inf) * rates.vision_period)
            if curves is not None:
                curves.setdefault("convergence", {})[c] = {"t_s": np.arange(periods + 1) * rates.vision_period,
                                                           "px": np.array(hist_all), "sample": j}
        conv_note = ""
        if cams and not np.isfinite(t_sim):
            conv_note = f"; not below {e1:g} px within the {periods} simulated periods: value = asymptotic estimate"
            t_sim = t_asym
        verdicts[f"convergence_{c}"] = {
            "condition": f"time for the feature error to fall from {e0:g} px to {e1:g} px (worst sample, worst axis)",
            "holds": bool(np.isfinite(t_sim) or np.isfinite(t_asym)), "value": t_sim if cams else t_asym,
            "bound": t_asym, "unit": "s", "kind": "information",
            "note": "value: simulated multi-rate loop (6 initial directions); bound: asymptotic estimate T_v ln(e0/e1)/(−ln ρ)" + (conv_note if cams else "")}
        if curves is not None:
            lams = np.linspace(0, 1.2 * g.lambda_max if np.isfinite(g.lambda_max) else 10 * lam, 121)[1:]
            curves.setdefault("radius", {})[c] = {"lambdas": lams, "rho": np.array([loop.radius(x).max() for x in lams]),
                                                  "lambda_max": g.lambda_max, "lambda_fast": g.lambda_fast, "lambda_design": lam}
            if not any(s in system.force_sensors for s in w):
                mu = np.linalg.eigvals(sum(k * M[s] for s, k in w.items()))
                curves["radius"][c]["single"] = {d: np.array([tu.single_rate_radius(mu, x, rates.vision_period, d).max()
                                                              for x in lams]) for d in (0, 1)}
    verdicts["gain"] = {"condition": "λ < λ_max: the multi-rate sampled-data limit (min over combinations)",
                        "holds": bool(lam < lam_max), "value": lam, "bound": lam_max, "margin": lam_max - lam,
                        "relative_margin": lam_max / lam, "unit": "1/s", "kind": "required"}
    if design.adaptive is not None:
        top = max(design.adaptive["lambda_0"], design.adaptive["lambda_inf"])
        verdicts["gain_adaptive"] = {
            "condition": "max(λ₀, λ∞) < λ_max: every gain of the adaptive law below the sampled-data limit",
            "holds": bool(top < lam_max), "value": top, "bound": lam_max, "margin": lam_max - top,
            "relative_margin": lam_max / top, "unit": "1/s", "kind": "required"}
    # force sensors
    for n, f in system.force_sensors.items():
        kf = _kappa_force(design.weights, n)
        if kf == 0.0:
            continue
        klo, khi = _k_range(system, n, a)
        lam_top = max([lam] + ([max(design.adaptive["lambda_0"], design.adaptive["lambda_inf"])] if design.adaptive else []))
        verdicts[f"damping_{n}"] = force_condition(lam_top, kf, design.damping[n], khi, rates.force_period, tau, dly)
        if curves is not None:
            lams = np.linspace(0, 2.0 * lam_top, 161)[1:]
            b0 = float(np.min(design.damping[n][:3]))
            bs = np.linspace(0, 2.5 * b0, 161)[1:]
            curves.setdefault("force", {})[n] = {
                "lambdas": lams, "b": bs, "rho": tu.force_stability_map(lams, bs, (klo, khi), kf, rates.force_period, tau, dly),
                "rho_no_lag": tu.force_stability_map(lams, bs, (klo, khi), kf, rates.force_period, 0.0),
                "design": (lam_top, b0), "k_range": (klo, khi), "kappa": kf,
                "a_max": tu.force_gain_limit(rates.force_period, tau, dly)}
        mus = a.get("friction", [f.contact.friction, f.contact.friction])
        fn = float(a.get("normal_force_N", DEFAULTS["normal_force_N"]))
        dz = fr.smallest_dead_zone(max(mus), fn, 0.0, 1.0)
        val = float(np.min(design.dead_zone[n][:3]))
        verdicts[f"dead_zone_{n}"] = {
            "condition": "min(δ_force) ≥ μ_max·F_n: friction cannot block the vision loop (eq. 28 with the dead-zone)",
            "holds": bool(val >= dz["bound"]), "value": val, "bound": dz["bound"], "margin": val - dz["bound"],
            "unit": "N", "kind": "required",
            "note": f"residual contact force allowed: up to {val:.3g} N per axis (≈ {val / klo * 1e3:.3g} mm at k_min)"}
    # contact forces (combinations weighting a camera and a force sensor)
    lam_top = max([lam] + ([design.adaptive["lambda_0"], design.adaptive["lambda_inf"]] if design.adaptive else []))
    for c, n in _contact_pairs(system, design.weights):
        ci = contact_inputs(system, design.weights[c], n, M, design.damping[n], design.dead_zone[n], a,
                            rates.force_period, tau, dly)
        cc = contact_conditions(ci, lam_top)
        verdicts[f"contact_static_{c}"] = cc["static"]
        verdicts[f"contact_impact_{c}"] = cc["impact"]
        limits.setdefault("contact", {})[c] = {"lambda_impact_per_s": cc["lambda_impact"], "r_min": cc["r_min"],
                                               "kappa_ratio": cc["ratio"], "approach_speed_m_per_s": cc["v_a_m_per_s"],
                                               **{k: v for k, v in ci.items() if k != "cameras"}}
    failed = [k for k, v in verdicts.items() if v.get("kind") == "required" and not v["holds"]]
    return {"verdicts": verdicts, "limits": limits, "failed": failed, "samples": len(thetas), "_M": M}


def check(design: Design, progress: Progress = _noop) -> dict:
    """Re-verify a design on the sample set of its assumptions.

    Returns ``{"ok", "failed", "verdicts", "limits", "samples", "recorded"}``
    where ``recorded`` compares with the verdicts stored in the file.
    """
    a = design.assumptions
    box = design.error_box()
    thetas = sample_set(design.system, box, int(a.get("samples", DEFAULTS["samples"])), a.get("method", "sobol"),
                        int(a.get("seed", 0)))
    nwc = int(a.get("worst_cases", 0))
    if nwc > 0:
        progress("searching worst cases of the design's combinations")
        wc = worst_cases(design.system, box, thetas, design.weights, nwc)
        thetas = np.vstack([thetas, wc]) if len(wc) else thetas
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
