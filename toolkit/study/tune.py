"""The gain-tuning study and the re-verification of a design.

:func:`tune` derives a design from a system: κ by SDP (:mod:`toolkit.analysis.lmi`),
λ from the sampled-data limits (:mod:`toolkit.analysis.sampled`), the damping ``B``
from the force-loop limit with the robot lag, the dead-zones from friction and the
hole's entrance (:mod:`toolkit.analysis.contact_phase`), an adaptive law inside the
limit (a fixed λ when there is a contact task); each comes
with the bound it satisfies and its margin (``Design.verdicts``).
:func:`check` (:mod:`toolkit.study.check`) recomputes every condition for a
design — also one edited by hand — and reports which ones fail.

Both return plain data (dicts with units in the key names) that the CLI
prints; curves for the plots are in ``TuneResult.curves``. The settings are a
:class:`~toolkit.study.options.TuneOptions`.

The study, one function per step: samples and worst cases
(:func:`_sample`), κ (:func:`_design_weights`), λ of the vision part
(:func:`_vision_gain`), λ for the contact forces (:func:`_contact_gain`), B
(:func:`_damping_for`), dead-zones (:func:`_dead_zones`), the adaptive law,
assumptions and provenance, the verdicts (:func:`toolkit.study.check.verify`),
the discrete Lyapunov certificates (:func:`_lyapunov_verdicts`) and the
independent validation sample.
"""

from __future__ import annotations

import datetime as _dt
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from toolkit._version import __version__
from toolkit.analysis import contact_force as cfm
from toolkit.analysis import contact_phase as cp
from toolkit.analysis import friction as fr
from toolkit.analysis import lmi
from toolkit.analysis import sampled as tu
from toolkit.errors import InputError, SolverError
from toolkit.paper.positivity import lambda_min_sym
from toolkit.paper.system import System
from toolkit.spec.design_file import Design, design_from_system, embedded_hash
from toolkit.study.check import (
    POSITIVITY_MARGIN,
    check,
    contact_conditions,
    contact_inputs,
    contact_pairs,
    force_condition,
    force_part,
    kappa_force,
    stiffness_range,
    verify,
    vision_part,
)
from toolkit.study.contact import contact_gains, friction_max
from toolkit.study.options import DEFAULTS, TuneOptions
from toolkit.study.samples import describe_set, robust_worst_cases, sample_directions, sample_set, worst_cases

__all__ = [
    "DEFAULTS",
    "POSITIVITY_MARGIN",
    "TuneOptions",
    "TuneResult",
    "check",
    "contact_conditions",
    "contact_inputs",
    "force_condition",
    "robust_worst_cases",
    "sample_set",
    "tune",
    "verify",
    "worst_cases",
]

Progress = Callable[[str], None]

#: the text of ``note`` in the contact table of the κ design
_CONTACT_NOTE = ("SDP constraint κ_f ≥ r_min·κ_c, r_min = m_n·b_ref·(δ − F_max/k_max)/F_max with b_ref the system's "
                 "damping along the normal; the designed b must then stay ≤ b_ref (checked by the contact_static verdict)")


def _noop(msg: str) -> None:
    pass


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


@dataclass
class _Study:
    """Working state of one :func:`tune` run (the system, the options and what the steps found so far)."""

    system: System
    o: TuneOptions
    progress: Progress
    base: Design
    assume: dict
    sched: Any = None
    thetas: np.ndarray = None
    M0: dict = None
    tables: dict = field(default_factory=dict)
    curves: dict = field(default_factory=dict)

    @property
    def rates(self):
        return self.system.rates

    @property
    def tau(self) -> float:
        """Robot lag τ_r [s]."""
        return self.system.rates.robot_lag

    @property
    def dly(self) -> int:
        """Computation delay [force ticks]."""
        return self.o.compute_delay_steps


def _envelope(o: TuneOptions) -> dict:
    """The approach envelope of the options (``assumptions.approach_envelope``)."""
    return {"lateral_mm": o.envelope_lateral_mm, "height_mm": o.envelope_height_mm, "tilt_deg": o.envelope_tilt_deg}


def _setup(system: System, o: TuneOptions, progress: Progress) -> _Study:
    base = design_from_system(system)
    mus = [f.contact.friction for f in system.force_sensors.values()]
    spread = {"friction": [min(mus) * (1 - o.friction_spread), max(mus) * (1 + o.friction_spread)]} if mus else {}
    assume = {**base.assumptions, **spread, "max_contact_force_N": o.max_contact_force_N,
              "position_mismatch_mm": o.position_mismatch_mm, "approach_envelope": _envelope(o),
              **({"approach_error_mm": o.approach_error_mm} if o.approach_error_mm is not None else {})}
    return _Study(system, o, progress, base, assume, sched=tu.schedule(system))


# ---------------------------------------------------------------------------
# 1. samples and worst cases, 2. κ by SDP
# ---------------------------------------------------------------------------
def _sample(st: _Study) -> None:
    o = st.o
    st.progress(f"sampling {o.samples} calibration errors ({o.method}, seed {o.seed})")
    thetas = sample_set(st.system, st.system.box, o.samples, o.method, o.seed)
    st.progress("searching worst cases (" + ("directional, every camera and combination"
                                            if st.system.has_25d else
                                            f"{o.worst_cases} local searches per combination") + ")")
    wc = worst_cases(st.system, st.system.box, thetas, st.system.combinations, o.worst_cases)
    st.thetas = np.vstack([thetas, wc]) if len(wc) else thetas
    st.M0 = st.system.evaluate(st.thetas)


def _contact_ratio(st: _Study, c: str, w: dict) -> tuple | None:
    """Quasi-static contact force: κ_f ≥ r_min·κ_c with b = the system's damping along the normal."""
    ratio = None
    for _cc, n in contact_pairs(st.system, {c: w}):
        ci = contact_inputs(st.system, w, n, st.M0, st.base.damping[n], st.base.dead_zone[n], st.assume,
                            st.rates.force_period, st.tau, st.dly, upper_mix=True)
        r_min = cfm.min_force_ratio(ci["b"], ci["m_n"], ci["delta"], ci["k"], ci["f_max"])
        ratio = (n, ci["cameras"], r_min)
        st.tables.setdefault("contact", {})[c] = {"r_min": r_min, "b_ref_Ns_per_m": ci["b"], "m_n_upper": ci["m_n"],
                                                  "note": _CONTACT_NOTE}
    return ratio


def _design_one(st: _Study, c: str, w: dict) -> lmi.WeightDesign:
    """κ of one combination (eq. 13-14 maximised over the samples), with a second round of worst cases."""
    o = st.o
    ratio = _contact_ratio(st, c, w)
    wd = lmi.design_weights(st.M0, list(w), o.kappa_min, w, o.kappa_tie, ratio_min=ratio,
                            directions=sample_directions(st.system, st.thetas, w))
    if o.worst_cases > 0:
        # second round: the worst cases of the combination with the new weights join the set
        trial = st.base.replace(weights={**st.system.combinations, c: wd.weights}).system
        more = robust_worst_cases(trial, [c])
        if len(more):
            st.thetas = np.vstack([st.thetas, more])
            st.M0 = st.system.evaluate(st.thetas)
            wd = lmi.design_weights(st.M0, list(w), o.kappa_min, w, o.kappa_tie, ratio_min=ratio,
                                    directions=sample_directions(st.system, st.thetas, w))
    if not wd.verified:
        raise SolverError(f"κ design for {c!r}: NumPy re-verification disagrees with the solver ({wd.margin} vs {wd.solver_margin})")
    return wd


def _design_weights(st: _Study) -> dict[str, dict[str, float]]:
    weights: dict[str, dict[str, float]] = {}
    st.tables["weights"] = {}
    for c, w in st.system.combinations.items():
        how = "directional LP" if st.system.has_25d else "SDP"
        st.progress(f"κ design for '{c}' ({how} over {describe_set(st.system, st.thetas)})"
                    if not st.system.has_25d else f"κ design for '{c}' ({how}, {describe_set(st.system, st.thetas)})")
        if len(w) == 1:
            weights[c] = {s: 1.0 for s in w}
            st.tables["weights"][c] = {"weights": weights[c], "note": "single sensor"}
            continue
        wd = _design_one(st, c, w)
        weights[c] = _round_weights(wd.weights)
        st.tables["weights"][c] = wd.as_dict()
    return weights


# ---------------------------------------------------------------------------
# 3. λ from the vision part; contact forces
# ---------------------------------------------------------------------------
def _vision_gain(st: _Study, weights: dict) -> float:
    """λ = min over combinations of min(λ_fast, λ_max / gain_margin) for the vision part [1/s]."""
    st.tables["gain"] = {}
    lam_candidates = []
    for c, w in weights.items():
        wv = vision_part(st.system, w)
        if not wv:
            continue
        st.progress(f"sampled-data limits of λ for '{c}' (vision part, multi-rate with robot lag)")
        g = tu.gain_limits(st.M0, c, wv, st.sched, st.tau, st.rates.vision_period, delay=st.dly)
        st.tables["gain"][c] = {"vision_part": g.as_dict()}
        lam_candidates.append(min(g.lambda_fast, g.lambda_max / st.o.gain_margin))
    if not lam_candidates:
        raise InputError("tune: no camera in any combination; the gain study needs a vision loop")
    return float(min(lam_candidates))


def _pre_dead_zones(st: _Study, final: dict | None = None) -> dict:
    """The force dead-zones the impact bound assumes [N ×3, N·m ×3] (its floor is the axial one).

    Before B is known (``final`` None): the noise floor (3σ), and when the design's largest μ is above
    :func:`toolkit.analysis.contact_phase.mu_star_best` the axial dead-zone of step 6's ``entrance`` rule,
    ``S E(μ) δ_t``, which does not depend on B. ``final``: step 6's dead-zones, for the re-run when they hold
    more axial force than assumed (``tune`` re-runs steps 3-6 once with them)."""
    out = {}
    for n, f in st.system.force_sensors.items():
        floor = fr.NOISE_SIGMAS * float(f.noise[0])
        v = np.full(6, floor)
        if final is not None and n in final:
            v[2] = max(floor, float(final[n][2]))
        else:       # the entrance rule's axial dead-zone when μ_max is above μ*_best and it is below the force bound
            mu = friction_max(st.system, n, st.assume)
            dn = cp.entrance_normal_dead_zone(mu, floor)
            if mu > cp.mu_star_best() and dn < _force_target(st):
                v[2] = dn
        out[n] = v
    return out


def _force_target(st: _Study) -> float:
    """The impact target F_max / force_margin [N]."""
    return st.o.max_contact_force_N / st.o.force_margin


def _impact_at(st: _Study, weights: dict, dz_pre: dict, lam: float, damp: dict | None, Ms: dict) -> tuple[float, dict]:
    """Largest impact force [N] over the contact pairs at gain λ; ``damp = None``: b = damping_margin·b_safe(λ)."""
    worst, info = -np.inf, {}
    for c, n in contact_pairs(st.system, weights):
        kf = kappa_force(weights, n)
        if damp is None:
            bs = st.o.damping_margin * tu.smallest_safe_damping(
                lam, kf, stiffness_range(st.system, n, st.base.assumptions)[1], st.rates.force_period, st.tau, st.dly)
            B = np.asarray(st.base.damping[n], float) * bs / float(np.min(st.base.damping[n][:3]))
        else:
            B = damp[n]
        dzv = np.asarray(dz_pre[n], float)
        ci = contact_inputs(st.system, weights[c], n, Ms, B, dzv, st.assume, st.rates.force_period, st.tau, st.dly)
        f_imp = cfm.impact_force(lam, ci["kappa_c"], ci["kappa_f"], ci["b"], ci["m_n"], ci["e_a"], ci["k"], ci["t_r"],
                                 ci["dead_zone"])
        if f_imp > worst:
            worst, info = f_imp, {"combination": c, "sensor": n, **{k: v for k, v in ci.items() if k != "cameras"}}
    return float(worst), info


def _contact_gain(st: _Study, weights: dict, dz_pre: dict, lam_vision: float) -> float:
    """Contact tasks: λ with F_imp(λ, b(λ)) ≤ F_max / force_margin, b(λ) = damping_margin·b_safe(λ)
    (b grows with λ, so F_imp is increasing in λ: bisection)."""
    f_target = _force_target(st)
    lam = lam_vision
    st.tables["contact_gain"] = {"lambda_vision_per_s": lam_vision, "F_target_N": f_target}
    if contact_pairs(st.system, weights):
        if _impact_at(st, weights, dz_pre, lam, None, st.M0)[0] > f_target:
            f0 = _impact_at(st, weights, dz_pre, lam * 1e-9, None, st.M0)[0]
            if f0 > f_target:       # the quasi-static force alone (at least the axial dead-zone) is above it
                raise InputError(f"tune: no gain λ > 0 keeps the impact force ≤ F_max / force_margin = "
                                 f"{f_target:.3g} N: the quasi-static force alone is {f0:.3g} N (the axial "
                                 "dead-zone or the contact stiffness; --max-contact-force)")
            lo_, hi_ = 0.0, lam
            while hi_ - lo_ > tu.BISECT_RTOL * hi_:
                mid = 0.5 * (lo_ + hi_)
                lo_, hi_ = (mid, hi_) if _impact_at(st, weights, dz_pre, mid, None, st.M0)[0] <= f_target else (lo_, mid)
            lam = lo_
            st.progress(f"contact tasks: λ lowered from {lam_vision:.4g} to {lam:.4g} 1/s so the impact force stays ≤ "
                        f"{f_target:.3g} N (F_max / force_margin)")
        st.tables["contact_gain"]["lambda_impact_design_per_s"] = lam
    if lam <= 0:
        raise InputError("tune: no gain λ > 0 keeps the contact force below max_contact_force_N "
                          "(the dead-zone or the quasi-static force alone exceeds it)")
    return lam


# ---------------------------------------------------------------------------
# 4-5. damping from the force loop, the coupled loop at the gain margin
# ---------------------------------------------------------------------------
def _force_damping(st: _Study, weights: dict, lam: float) -> dict:
    """4. b = damping_margin · b_safe(λ, κ_f, k_max) on the force axes (eq. 26); torques keep the system's ratio."""
    damping = {n: np.asarray(v, float).copy() for n, v in st.base.damping.items()}
    a_max = tu.force_gain_limit(st.rates.force_period, st.tau, st.dly)
    st.tables["damping"] = {}
    for n in st.system.force_sensors:
        kf = kappa_force(weights, n)
        klo, khi = stiffness_range(st.system, n, st.base.assumptions)
        if kf == 0.0:
            continue
        bsafe = tu.smallest_safe_damping(lam, kf, khi, st.rates.force_period, st.tau, st.dly)
        b_force = st.o.damping_margin * bsafe
        b_sys = np.asarray(st.base.damping[n], float)     # the system's B (its law)
        s = b_force / float(np.min(b_sys[:3]))
        damping[n] = b_sys * s
        st.tables["damping"][n] = {"a_max_per_s": a_max, "kappa_force": kf, "k_range_N_per_m": [klo, khi],
                                   "b_safe_Ns_per_m": bsafe, "b_design_Ns_per_m": b_force, "scale_of_system_B": s}
    return damping


def _damping_for(st: _Study, weights: dict, lam: float) -> tuple[dict, Design, dict]:
    """Steps 4-5 at gain λ: B from the force loop, raised until the coupled loop keeps its gain margin."""
    damping = _force_damping(st, weights, lam)
    dz = {n: np.asarray(v, float).copy() for n, v in st.base.dead_zone.items()}
    design = st.base.replace(gain=lam, weights=weights, damping=damping, dead_zone=dz)
    # the coupled loop must keep the gain margin too: ρ(Φ) < 1 at gain_margin·λ (the stable set
    # in λ is an interval), else raise B by 25 % (the force mode is what limits the coupled loop)
    lam_test = st.o.gain_margin * lam * (1 - 1e-3)
    for _ in range(24):
        M = design.system.evaluate(st.thetas)
        bad = [c for c, w in weights.items()
               if tu.MultirateLoop(M, w, st.sched, st.tau, st.dly).radius(lam_test).max() >= 1 - tu.RHO_TOL]
        if not bad or not any(force_part(st.system, weights[c]) for c in bad):
            break
        st.progress(f"coupled loop of {bad} below the gain margin at {lam_test:.4g} 1/s: raising the damping by 25 %")
        damping = {n: 1.25 * v for n, v in damping.items()}
        design = design.replace(damping=damping)
        for n in st.tables["damping"]:
            st.tables["damping"][n]["b_design_Ns_per_m"] = float(np.min(damping[n][:3]))
            st.tables["damping"][n]["raised_for_coupled_gain_margin"] = True
    else:
        raise InputError("tune: no damping found that gives the coupled vision + force loop its gain margin")
    return damping, design, M


def _settle_gain(st: _Study, weights: dict, dz_pre: dict, lam: float) -> tuple[float, dict, Design, dict]:
    """After the coupled-loop raises of B, λ shrinks (× 0.9) until the impact force holds again."""
    f_target = _force_target(st)
    pairs = contact_pairs(st.system, weights)
    for _outer in range(20):
        damping, design, M = _damping_for(st, weights, lam)
        f_imp, info = _impact_at(st, weights, dz_pre, lam, damping, M) if pairs else (-np.inf, {})
        if f_imp <= f_target * (1 + 1e-9):
            break
        st.progress(f"B raised for the coupled loop: impact force {f_imp:.3g} N > {f_target:.3g} N; λ × 0.9")
        lam *= 0.9
    else:
        raise InputError("tune: no λ found that keeps the impact force below the target with the coupled-loop damping")
    st.tables["contact_gain"].update({"lambda_per_s": lam, "impact_force_N": f_imp, **({"worst": info} if info else {})})
    return lam, damping, design, M


# ---------------------------------------------------------------------------
# 6. dead-zone from friction, 7. adaptive law
# ---------------------------------------------------------------------------
def _friction_study(st: _Study, design: Design, M: dict, n: str, f: Any, kf: float) -> tuple[Any, dict]:
    """Friction trade-off of one force sensor (eq. 28) with the normal force the design itself produces on the
    hole's top face (:func:`toolkit.analysis.contact_phase.face_equilibrium`)."""
    weights = design.weights
    mu = f.contact.friction
    mu_range = (mu * (1 - st.o.friction_spread), mu * (1 + st.o.friction_spread))
    cands = [(c, w) for c, w in weights.items() if w.get(n, 0) > 0 and vision_part(st.system, w)]
    c, w = cands[0] if cands else (None, {})
    wv = vision_part(st.system, w)
    kv = sum(wv.values()) if wv else 1.0
    Mv = sum(k * M[s] for s, k in wv.items()) / kv if wv else np.eye(6)[None]
    m_v = float(lambda_min_sym(Mv).min())
    pm = tu.pixel_map(st.system)
    nrm = np.asarray(f.contact.points[0].normal, float)
    tang = np.linalg.svd(nrm[None])[2][1:]
    px_per_m = max(float(np.abs(pm[s][:, :3] @ t).max()) for s in wv for t in tang) if wv else float("nan")
    klo, khi = stiffness_range(st.system, n, st.base.assumptions)
    b_t = float(np.min(design.damping[n][:3]))
    wp = f.contact.work_piece
    if c is not None:
        g, _ = contact_gains(design.replace(assumptions=st.assume), c, n, M, khi)
        N = cp.face_normal_force(g, wp, dead_zone=False)
    else:
        g, N = None, 0.0
    stdy = fr.study(n, mu_range, N, b_t, kf, kv, m_v, px_per_m, klo, float(f.noise[0]))
    st.tables["friction"][n] = {"combination": c, "normal_force_source": "face equilibrium of the design (N_face)",
                                **stdy.as_dict()}
    st.curves.setdefault("friction", {})[n] = {**fr.tradeoff_curve(
        stdy, np.linspace(0, 2 * max(stdy.dead_zone_N, 1e-3), 200), np.linspace(mu_range[0], mu_range[1], 3)),
        "design_N": stdy.dead_zone_N}
    return stdy, {"gains": g, "normal_force_N": N, "work_piece": wp}


def _force_dead_zone(st: _Study, n: str, f: Any, fs: dict, stdy: Any) -> tuple[float, float]:
    """The force dead-zones ``(δ_t, δ_n)`` [N], lateral and axial, at least 3σ of the noise.

    :func:`toolkit.analysis.contact_phase.force_dead_zones` at the design's largest friction, with the box's
    vision gains: one threshold where the face's friction (eq. 28) and the entrance meet when that keeps both
    (``single``); the axial dead-zone at the face's force when only that does (``window``); else the
    entrance alone (``entrance``: the window is empty at that μ for every design of this law), the lateral
    dead-zone at the noise floor and the axial one the push that slides the tip's corner off the chamfer.
    Without a camera in the combination: the friction study's ``factor · μ_max · N`` (eq. 28).
    """
    g, wp = fs["gains"], fs["work_piece"]
    if g is None:
        return float(stdy.dead_zone_N), float(stdy.dead_zone_N)
    floor = fr.NOISE_SIGMAS * float(f.noise[0])
    f_target = _force_target(st)
    rule = cp.force_dead_zones(g, wp, floor=floor, max_normal=f_target)
    dt, dn = rule["dead_zone_N"], rule["normal_dead_zone_N"]
    if rule["rule"] == "single-fallback":
        need = rule["entrance_normal_N"]
        why = (f"needs an axial push of {need:.3g} N, not below the impact target {f_target:.3g} N"
               if np.isfinite(need) else "locks the tip's corner whatever the push (μ ≥ √(3/8) = 0.61)")
        st.progress(f"contact: at μ_max = {rule['mu']:.3g} the entrance {why}: one threshold ({dt:.3g} N) is kept "
                    "and the entrance does not hold")
    h = replace(g, dz_force=dt, dz_force_normal=dn)
    texts = {"single": "one threshold where the face's friction and the chamfer's corner at the entrance meet, "
                       "factor·μ*·N₀ with factor·μ*·N₀ = P₀ / (S·entry_factor(μ*))",
             "window": "the axial dead-zone at the face's force N₀ (the widest window), the lateral one at the "
                       "window's lower end factor·μ_max·N₀",
             "entrance": "the entrance alone (the window is empty at μ_max for every design of this law): the "
                         "lateral dead-zone at the noise floor, the axial one S·entry_factor(μ_max)·δ_t, the push "
                         "that slides the tip's corner off the chamfer",
             "single-fallback": "one threshold where the face's friction and the entrance meet: the entrance's "
                                "axial push is not below F_max / force_margin, and the entrance does not hold"}
    st.tables["friction"][n].update({
        "dead_zone_N": dt, "normal_dead_zone_N": dn, "residual_force_N": dt,
        "residual_penetration_mm": dt / stdy.k_min * 1e3, "dead_zone_rule_name": rule["rule"],
        "dead_zone_rule": texts[rule["rule"]] + " (contact_phase.force_dead_zones; docs/contact.md)",
        "dead_zone_rule_detail": {k: v for k, v in rule.items() if k != "rule"}})
    if rule["rule"] == "entrance":
        st.progress(f"contact: at μ_max = {rule['mu']:.3g} no dead-zones keep the face's friction and pass the "
                    f"entrance (window empty above μ = {rule['mu_star_best']:.3g}): the entrance is kept "
                    f"(δ_t = {dt:.3g} N, δ_n = {dn:.3g} N); a peg landing off the lead-in is held on the face")
    cur = st.curves["friction"][n]
    cur["design_N"] = dt
    cur["entrance_limit_N"] = [cp.entry_push(h, wp)["push_N"] / (cp.ENTRY_PUSH_SAFETY * cp.entry_factor(float(m)))
                               for m in cur["mu"]]
    return dt, dn


def _torque_dead_zone(st: _Study, n: str, f: Any, fs: dict, dz_force: float, dz_normal: float) -> float:
    """Torque dead-zone ``δ_r = r·δ_f`` [N·m] (r: the tip's distance from the sensor), at least 3σ of the noise.

    A lateral force at the tip then reaches the torque loop's threshold when it reaches the force loop's, so the
    largest lateral force the two loops leave unanswered is ``δ_f``, the one the entrance condition assumes. The
    torque dead-zone that would keep the top face's moment out of the torque loop up to the force dead-zone's
    friction limit, ``(ρ + r μ*) N_face``, is recorded beside it (the claim ``dead_zone_<sensor>`` checks it);
    it is not taken (the DART campaigns that chose ``r·δ_f`` read the mount's deflection: superseded,
    docs/contact.md).
    """
    g, wp = fs["gains"], fs["work_piece"]
    floor = fr.NOISE_SIGMAS * float(np.max(f.noise[3:]))
    if g is None:
        return floor
    mu_nom = float(f.contact.friction)
    h = replace(g, dz_force=dz_force, dz_force_normal=dz_normal)
    dr = float(max(wp.tip_offset * dz_force, floor))
    g1 = replace(h, dz_torque=np.inf, mu=mu_nom)
    win = cp.dead_zone_window(replace(h, dz_torque=dr), wp, mu=mu_nom)
    # the torque dead-zone that keeps the face's moment out up to the friction limit of the δ_f written
    mu_f = cp.dead_zone_window(g1, wp)["mu_limit"]
    face_torque = cp.face_moment(wp, win["face_force_N"], mu_f)
    st.tables["friction"][n].update({
        "torque_dead_zone_rule": "δ_r = r·δ_f (the tip's lateral force answered by both loops at δ_f)",
        "torque_dead_zone_face_Nm": face_torque,
        "dead_zone_bound_N": win["window_N"][0], "dead_zone_margin_N": dz_force - win["window_N"][0], "window": win,
        "face_moment_Nm": cp.face_equilibrium(g1, wp).moment, "chamfer_moment_Nm": cp.chamfer_equilibrium(g1, wp)["moment_Nm"]})
    if win["mu_limit"] < mu_nom:
        lim = min(win["limits"], key=win["limits"].get).replace("_", " ")
        st.progress(f"contact: over the error box the dead-zones keep the face's friction and moment and the "
                    f"entrance only up to μ = "
                    f"{win['mu_limit']:.3g} ({lim}), below the work piece's μ = {mu_nom:.3g}: the dead_zone_{n} claim "
                    f"does not hold (docs/contact.md, 'The dead-zone window')")
    return dr


#: the torque loop may hold the peg at most 1/TILT_SAFETY of the chamfer's tilt limit at its dead-zone's edge
TILT_SAFETY = 2.0


def _dead_zones(st: _Study, design: Design, M: dict) -> tuple[dict, dict]:
    """6. Dead-zones: force from the face's friction and the entrance (eq. 28, one threshold), torque
    ``r·δ_f``; both ≥ 3σ of the noise.
    Then the torque damping: the tilt held at the torque dead-zone's edge, ``κ_f δ_r / (κ_c m_r b_r)``
    (:func:`toolkit.analysis.contact_phase.threshold_tilt`), at most the chamfer's tilt limit ``asin(c/D)`` /
    TILT_SAFETY (not the entry limit, which the bore's ``acos(D/(D + clearance))`` makes smaller; chosen on
    DART campaigns that read the mount's deflection, superseded, docs/contact.md)."""
    dz = {n: np.asarray(v, float).copy() for n, v in st.base.dead_zone.items()}
    damping = {n: np.asarray(v, float).copy() for n, v in design.damping.items()}
    st.tables["friction"] = {}
    for n, f in st.system.force_sensors.items():
        kf = kappa_force(design.weights, n)
        if kf == 0.0:
            continue
        stdy, fs = _friction_study(st, design, M, n, f, kf)
        tab = st.tables["friction"][n]
        dz_force, dz_normal = _force_dead_zone(st, n, f, fs, stdy)
        dz[n][:3] = dz_force, dz_force, dz_normal
        dz[n][3:] = _torque_dead_zone(st, n, f, fs, dz_force, dz_normal)
        tab["torque_dead_zone_Nm"] = float(dz[n][3])
        g = fs["gains"]
        if g is not None:
            th = cp.chamfer_tilt_limit(fs["work_piece"]) / TILT_SAFETY
            br_min = g.kappa_f * float(dz[n][3]) / (g.kappa_c * g.m_r * th)
            tab["torque_damping_min_Nms_per_rad"] = br_min
            tab["torque_damping_rule"] = (f"b_r ≥ κ_f δ_r / (κ_c m_r θ), θ = chamfer's tilt limit / {TILT_SAFETY:g} = "
                                          f"{np.degrees(th):.3g}°: the tilt the torque loop holds at its dead-zone")
            damping[n][3:] = np.maximum(damping[n][3:], br_min)
            _entrance(tab, replace(g, dz_force=float(dz[n][0]), dz_force_normal=float(dz[n][2]),
                                   dz_torque=float(dz[n][3]), b_torque=float(damping[n][3])), fs["work_piece"])
    return dz, damping


def _entrance(tab: dict, g: cp.ContactGains, wp: Any) -> None:
    """Record the push at the hole's entrance against what the chamfer's corner needs for the unanswered lateral
    forces (:func:`toolkit.analysis.contact_phase.entry_push`) at the design's largest μ (``g.mu``)."""
    e = cp.entry_push(g, wp)
    need = e["push_N"] / (cp.ENTRY_PUSH_SAFETY * cp.entry_factor(g.mu))   # the largest unanswered lateral force [N]
    tab["entrance"] = {**e, "mu": g.mu, "largest_unanswered_lateral_force_N": need}


def _adaptive(st: _Study, weights: dict, lam: float) -> dict | None:
    """λ(‖e‖∞) from λ₀ = λ down to λ∞ = λ / adaptive_ratio, halfway at adaptive_half_error.

    None (a fixed λ) when a combination weights a camera and a force sensor: there λ is the impact bound's, and
    a gain that falls with the error slows the contact phases (in DART, with the earlier deflection reading of
    the sensor: Fig. 9's starts at box ×0.5 2/5 with it, 4/5 without; docs/contact.md). A hand-edited
    ``[control.adaptive]`` is still verified by :func:`toolkit.study.check.check`.
    """
    if contact_pairs(st.system, weights):
        st.progress("contact tasks: a fixed λ (no adaptive law: it slows the contact phases, docs/contact.md)")
        return None
    o = st.o
    lam_inf = lam / o.adaptive_ratio
    slope = (lam - lam_inf) * np.log(2.0) / o.adaptive_half_error
    return {"lambda_0": lam, "lambda_inf": lam_inf, "slope_0": float(slope)}


# ---------------------------------------------------------------------------
# 8. assumptions and provenance
# ---------------------------------------------------------------------------
def _notes(st: _Study) -> list[str]:
    o, rates = st.o, st.rates
    return [
        "verdicts hold on the sampled set: nominal + samples + worst cases of the error box (not the whole box)",
        f"multi-rate model: force tick {rates.force_period * 1e3:g} ms, cameras sampled {rates.inter_camera_delay * 1e3:g} ms apart every {rates.vision_period * 1e3:g} ms, first-order robot lag {st.tau * 1e3:g} ms, computation delay {st.dly} tick(s)",
        "linearised about the goal (ê_i = M_i x)" + ("" if contact_pairs(st.system, st.system.combinations) else
                                                     "; the adaptive law is verified as a frozen gain (every λ in "
                                                     "[λ∞, λ₀] is below the limit)"),
        "damping convention: velocity = force / damping (C = B⁻¹, eq. 26); the paper's eq. 28 writes B|τ| for B⁻¹|τ|",
        f"gain_margin = {o.gain_margin:g} (λ ≤ λ_max / gain_margin), damping_margin = {o.damping_margin:g} (b = damping_margin · b_safe)",
        f"contact forces (toolkit.analysis.contact_force): F_max = {o.max_contact_force_N:g} N (the robot maker's recommended maximum, ASSUMPTION); "
        f"the vision goal may lie δ = {o.position_mismatch_mm:g} mm beyond the true contact (ASSUMPTION: calibration-induced "
        f"positioning error); first contact with a vision residual ≤ e_a = "
        + (f"{o.approach_error_mm:g} mm" if o.approach_error_mm is not None else "the insertion depth")
        + f" along the normal; λ chosen so the impact force ≤ F_max / {o.force_margin:g}",
        "contact phase (toolkit.analysis.contact_phase): the normal force on the top face follows from B, κ and the "
        "insertion depth; the force dead-zone where friction neither blocks the slide on the face nor holds the peg "
        f"at the entrance for the largest μ, the torque dead-zone r × the force one; approach envelope {o.envelope_lateral_mm:g} mm lateral, "
        f"{o.envelope_height_mm:g} mm above, {o.envelope_tilt_deg:g}° (Fig. 9 by default)",
    ]


def _assumptions(st: _Study) -> dict:
    o, system = st.o, st.system
    assumptions = {
        "error_box": {p.key: [p.lo, p.hi] for p in system.box.params},
        "samples": o.samples, "method": o.method, "seed": o.seed,
        "worst_cases": o.worst_cases, "kappa_min": o.kappa_min,
        "initial_error_px": o.initial_error_px,
        "convergence_px": o.convergence_px, "compute_delay_steps": st.dly,
        "max_contact_force_N": o.max_contact_force_N, "position_mismatch_mm": o.position_mismatch_mm,
        **({"approach_error_mm": o.approach_error_mm} if o.approach_error_mm is not None else {}),
        "approach_envelope": _envelope(o),
        "notes": _notes(st),
    }
    if system.force_sensors:
        mus = [f.contact.friction for f in system.force_sensors.values()]
        klo = min(stiffness_range(system, n, st.base.assumptions)[0] for n in system.force_sensors)
        khi = max(stiffness_range(system, n, st.base.assumptions)[1] for n in system.force_sensors)
        assumptions["stiffness_N_per_m"] = [klo, khi]
        assumptions["friction"] = [min(mus) * (1 - o.friction_spread), max(mus) * (1 + o.friction_spread)]
    return assumptions


def _provenance(system: System) -> dict:
    return {
        "taskfn_version": __version__, "system_file": system.source or "", "system_sha256": system.source_sha256 or "",
        "embedded_system_sha256": embedded_hash(system.raw),
        "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "command": "taskfn tune", "solver": lmi.solver_name(),
    }


# ---------------------------------------------------------------------------
# 9. discrete Lyapunov certificates
# ---------------------------------------------------------------------------
#: the condition of a ``lyapunov_<c>`` verdict
LYAPUNOV_CONDITION = "∃ P ≻ 0: Φ_jᵀ P Φ_j ≺ P for every sampled θ_j (V = zᵀPz decreases each vision period)"


#: rounds of :func:`_cutting_planes` after the first P, each adding the samples the last P covers worst
CUT_ROUNDS = 4
#: samples added per round
CUT_ADD = 4


def _cutting_planes(Phi: np.ndarray, idx: list[int]) -> tuple[lmi.Certificate, list[int], float]:
    """P from the samples ``idx``; while some sample is not covered, add the :data:`CUT_ADD` uncovered samples
    outside the set that the last P covers worst and solve again (at most :data:`CUT_ROUNDS` rounds).

    Returns the certificate, the samples it was computed on and the contraction of √V over all samples.
    Raises :class:`~toolkit.errors.SolverError` when no solver answers on the first set.
    """
    idx = list(idx)
    cert = lmi.discrete_lyapunov(Phi[idx])      # a SolverError here: the caller tries fewer samples
    if cert.P is None:
        return cert, idx, float("inf")
    per = _contraction_per_sample(cert.P, Phi)
    for _ in range(CUT_ROUNDS):
        if per.max() < 1 - lmi.CERT_MARGIN:
            break
        add = [int(j) for j in np.argsort(-per) if j not in idx and per[j] >= 1 - lmi.CERT_MARGIN][:CUT_ADD]
        if not add:                             # every uncovered sample is in the set already
            break
        more = idx + add
        try:
            cert2 = lmi.discrete_lyapunov(Phi[more])
        except SolverError:                     # the added samples broke the solver: keep the last P
            break
        if cert2.P is None:
            return cert2, more, float("inf")
        cert, idx, per = cert2, more, _contraction_per_sample(cert2.P, Phi)
    return cert, idx, float(per.max())


def _contraction_per_sample(P: np.ndarray, Phi: np.ndarray) -> np.ndarray:
    """Contraction of √V = √(zᵀPz) per vision period for every sample (NumPy)."""
    return np.array([lmi.verify_discrete(P, Phi[j:j + 1]) for j in range(len(Phi))])


def _certify(Phi: np.ndarray, n: int) -> tuple[lmi.Certificate, list[int], float]:
    """:func:`_cutting_planes` on the ``n`` worst samples; if every solver fails, on half as many, down to one."""
    worst = [int(j) for j in np.argsort(-tu.spectral_radius(Phi))]
    while True:
        try:
            return _cutting_planes(Phi, worst[:n])
        except SolverError:
            if n <= 1:
                raise
            n = max(1, n // 2)


#: when P from the ``lyapunov_samples`` worst samples does not cover every sample, the samples are doubled up to
#: this many times as many
LYAPUNOV_GROWTH = 4


def _lyapunov_verdict(holds: bool, r_all: float | None, note: str) -> dict:
    """A ``lyapunov_<c>`` verdict; ``value``/``margin`` only when finite (the design file holds finite numbers)."""
    v: dict[str, Any] = {"condition": LYAPUNOV_CONDITION, "holds": holds}
    if r_all is not None and np.isfinite(r_all):
        v.update(value=r_all, bound=1.0, margin=1.0 - r_all)
    else:
        v["bound"] = 1.0
    v.update(unit="contraction of √V per period", kind="certificate", sense="<", note=note)
    return v


def _lyapunov_one(st: _Study, M: dict, w: dict, lam: float) -> tuple[dict, dict]:
    """``lyapunov_<c>`` verdict and table of one combination; a solver failure is a verdict, not an error."""
    loop = tu.MultirateLoop(M, w, st.sched, st.tau, st.dly)
    Phi = lmi.reduce_lifted(loop.monodromy(lam))
    n = st.o.lyapunov_samples
    try:
        cert, idx, r_all = _certify(Phi, n)
    except SolverError as exc:
        verdict = _lyapunov_verdict(False, None, f"lyapunov: not certified (solver failed: {exc})")
        return verdict, {"verified": False, "status": "solver failed", "error": str(exc)}
    ok = bool(cert.verified and r_all < 1 - lmi.CERT_MARGIN)
    while not ok and n < LYAPUNOV_GROWTH * st.o.lyapunov_samples and n < len(Phi):
        n *= 2                      # a P from more of the worst samples (slow loops: the contraction is near 1)
        st.progress(f"discrete Lyapunov certificate: not found on {n // 2} samples, trying the {n} worst")
        try:
            cert, idx, r_all = _certify(Phi, n)
        except SolverError:         # keep the last answer (not certified)
            break
        ok = bool(cert.verified and r_all < 1 - lmi.CERT_MARGIN)
    note = (f"holds on the sampled set ({describe_set(st.system, st.thetas)}); P from the {len(idx)} worst, checked "
            f"with NumPy on all; cond(P) = {cert.condition_number:.3g}") if ok else "not found"
    return _lyapunov_verdict(ok, r_all, note), {**cert.as_dict(), "contraction_all_samples": r_all}


def _lyapunov_verdicts(st: _Study, rep: dict, weights: dict, lam: float) -> None:
    if st.o.lyapunov_samples <= 0:
        return
    for c, w in weights.items():
        st.progress(f"discrete Lyapunov certificate for '{c}' (SDP on the {st.o.lyapunov_samples} worst samples)")
        rep["verdicts"][f"lyapunov_{c}"], table = _lyapunov_one(st, rep["_M"], w, lam)
        st.tables.setdefault("lyapunov", {})[c] = table


# ---------------------------------------------------------------------------
# the study
# ---------------------------------------------------------------------------
def tune(system: System, options: TuneOptions | None = None, *, progress: Progress | None = None) -> TuneResult:
    """Derive λ, κ, B, dead-zones and the adaptive law of a system; verify them.

    Parameters
    ----------
    system : System
        The sensors, targets, rates and calibration-error box (:func:`toolkit.load_system`).
    options : TuneOptions, optional
        Settings of the study (sample counts, margins, contact-force limits);
        default ``TuneOptions()``. Every value is recorded in the design.
    progress : callable, optional
        Called with one line per step (the CLI prints them with a timer).

    Returns
    -------
    TuneResult
        ``design`` (λ [1/s], κ_i of eq. 11, B [N·s/m], dead-zones [N], the
        adaptive law, each with its verdict: bound, margin), ``tables``
        (every number, JSON-ready) and ``curves`` (for the plots).

    Raises
    ------
    toolkit.errors.TaskfnError
        When no design exists (no camera, no λ > 0 below the contact-force
        limit, no damping for the coupled loop). A failing Lyapunov SDP is a
        verdict (``lyapunov_<c>``, kind ``certificate``), not an error.

    Examples
    --------
    A small design set without the Lyapunov certificates (about a minute on
    two cores, hence skipped; ``tests/cli/test_tune_commands.py`` runs it):

    >>> import toolkit as tf
    >>> res = tf.tune(tf.load_system(), tf.TuneOptions(samples=32, worst_cases=1, lyapunov_samples=0))  # doctest: +SKIP
    >>> res.design.verdicts["gain"]["holds"]  # doctest: +SKIP
    True
    """
    o = TuneOptions() if options is None else options
    if not isinstance(o, TuneOptions):
        raise InputError(f"tune: options must be a TuneOptions, got {type(o).__name__}")
    st = _setup(system, o, progress or _noop)
    _sample(st)                                                       # 1.
    weights = _design_weights(st)                                     # 2.
    lam_vision = _vision_gain(st, weights)                            # 3.
    dz_pre = _pre_dead_zones(st)
    for _rerun in range(2):
        lam = _contact_gain(st, weights, dz_pre, lam_vision)
        lam, _, design, M = _settle_gain(st, weights, dz_pre, lam)    # 4.-5.
        dz, damping = _dead_zones(st, design, M)                      # 6.
        if _rerun or all(dz[n][2] <= dz_pre[n][2] * (1 + 1e-9) for n in dz_pre if n in dz):
            break
        # step 6 holds more axial force than the impact bound assumed: bound λ with it (once)
        st.progress("contact: the dead-zones hold more axial force than the impact bound assumed: λ again with them")
        dz_pre = _pre_dead_zones(st, final=dz)
    design = design.replace(dead_zone=dz, damping=damping)
    design = design.replace(adaptive=_adaptive(st, weights, lam))     # 7.
    design = design.replace(assumptions=_assumptions(st), provenance=_provenance(system),     # 8.
                            description=f"Tuned by taskfn {__version__} from {system.name}")
    st.progress("verifying the design (sampled-data limits, force loop, positivity)")    # 9.
    rep = verify(design, thetas=st.thetas, progress=st.progress, curves=st.curves)
    _lyapunov_verdicts(st, rep, weights, lam)
    design = design.replace(verdicts=rep["verdicts"])
    st.progress("validating on an independent sample")              # 10.
    val = verify(design, thetas=sample_set(system, system.box, o.samples, o.method, o.seed + 1))
    st.tables["validation"] = {k: {kk: vv for kk, vv in v.items() if kk in ("holds", "value", "bound", "margin")}
                               for k, v in val["verdicts"].items()}
    st.tables["verdicts"] = rep["verdicts"]
    st.tables["limits"] = rep["limits"]
    return TuneResult(design, st.tables, st.curves)
