"""The contact-phase study of a design: equilibria in contact and the insertion region (§5.2).

Gathers the numbers of :mod:`toolkit.analysis.contact_phase` from a design
(κ, λ, B, dead-zones, the vision gains over its error box, μ, the contact
stiffness, the work piece) and answers: from which initial errors does the
design insert, with which peak force, and does the approach envelope the
design states (default: Fig. 9's, 40 mm lateral, 85 mm above the goal, 6°)
lie inside? Used by ``taskfn contact``, by :func:`toolkit.study.check.verify`
(the ``insertion_<combination>`` verdict) and by :func:`toolkit.study.tune.tune`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from toolkit.analysis import contact_force as cfm
from toolkit.analysis import contact_phase as cp
from toolkit.errors import InputError
from toolkit.paper.positivity import lambda_min_sym
from toolkit.paper.system import System
from toolkit.spec.design_file import Design

#: Fig. 9's approach envelope (§5.2.2): flange start up to this far from the goal.
DEFAULT_ENVELOPE = {"lateral_mm": 40.0, "height_mm": 85.0, "tilt_deg": 6.0}
#: grid of the region: lateral × height × tilt points
DEFAULT_GRID = (9, 5, 3)
#: friction spread of a system file's μ when the design states none [-]
DEFAULT_FRICTION_SPREAD = 0.5


def envelope_of(assumptions: dict) -> dict:
    """The approach envelope a design states (``assumptions.approach_envelope``), else Fig. 9's."""
    env = dict(DEFAULT_ENVELOPE)
    env.update({k: float(v) for k, v in (assumptions.get("approach_envelope") or {}).items()})
    for k, v in env.items():
        if k not in DEFAULT_ENVELOPE or not np.isfinite(v) or v < 0:
            raise InputError(f"approach_envelope.{k} must be one of {', '.join(DEFAULT_ENVELOPE)} and ≥ 0, got {v}")
    return env


def friction_max(system: System, sensor: str, assumptions: dict) -> float:
    """Largest friction coefficient of the design's μ range [-]."""
    mus = assumptions.get("friction")
    if mus:
        return float(max(mus))
    return float(system.force_sensors[sensor].contact.friction) * (1.0 + DEFAULT_FRICTION_SPREAD)


def camera_weights(system: System, weights: dict) -> tuple[dict, float]:
    """The cameras of a combination with κ > 0, and ``κ_c`` their sum."""
    cams = {s: float(k) for s, k in weights.items() if s in system.cameras and k > 0}
    return cams, float(sum(cams.values()))


def vision_gains(system: System, w: dict, M: dict, sensor: str) -> dict:
    """Gains of the vision part ``M_v = Σ κ_i M_i / κ_c`` over the samples [-].

    ``m_t``: smallest λ_min(sym) of the lateral translation block; ``m_n``:
    largest ``nᵀ M_v n`` along the contact normal; ``m_r``: smallest
    λ_min(sym) of the lateral rotation block; ``Mv_nominal``: ``M_v`` at the
    first sample (the nominal point).
    """
    cams, kc = camera_weights(system, w)
    Mv = sum(k * np.asarray(M[s], float) for s, k in cams.items()) / kc
    Mv = Mv.reshape(-1, 6, 6)
    n = np.asarray(system.force_sensors[sensor].contact.points[0].normal, float)
    return {"kappa_c": kc, "m_t": float(lambda_min_sym(Mv[:, :2, :2]).min()),
            "m_n": float(cfm.normal_gain(Mv, n).max()), "m_n_min": float(cfm.normal_gain(Mv, n).min()),
            "m_r": float(lambda_min_sym(Mv[:, 3:5, 3:5]).min()),
            "Mv_nominal": Mv[0]}


def vision_task(system: System, weights: dict, theta: np.ndarray | None = None,
                goal_task: dict | None = None) -> Callable[[np.ndarray], np.ndarray]:
    """The vision part's task function ``ê_v(p) = Σ κ_i ê_i(p) / κ_c`` of a combination's cameras.

    Parameters
    ----------
    system : System
    weights : dict sensor → κ
        The combination's weights; force sensors and zero weights are left out, κ_c is the cameras' sum.
    theta : array, optional
        Calibration error in the box's order and file units (``system.errors_from_dict``); default nominal.
    goal_task : dict camera → (6,) array, optional
        Each camera's ``ê_i`` at the desired pose when its ``s*`` was taught with noise (the simulation
        records it per episode): with the paper's constant ``C`` the taught task is the model's plus that
        offset, ``ê_i(p) + ê_i(goal)``, so the loop converges away from the desired pose. Default: a
        noise-free ``s*``.

    Returns
    -------
    callable
        ``P (n × 6, flange errors [t; θu] in SI) → ê_v (n × 6)``: the image-based loop of
        :class:`toolkit.analysis.robust.domain.PoseModel` with the cameras' weights, for the nonlinear
        approach of :func:`toolkit.analysis.contact_phase.approach_paths`.

    Raises
    ------
    InputError
        No camera with κ > 0.
    """
    from toolkit.analysis.robust.domain import PoseModel

    cams, kc = camera_weights(system, weights)
    if not kc > 0:
        raise InputError(f"vision_task: no camera with κ > 0 in {dict(weights)}; the approach needs one")
    th = system.box.nominal() if theta is None else np.asarray(theta, float)
    model = PoseModel(system, "approach", th, weights={s: k / kc for s, k in cams.items()})
    if not goal_task:
        return model.task
    e0 = sum((k / kc * np.asarray(goal_task.get(s, np.zeros(6)), float) for s, k in cams.items()), np.zeros(6))

    def task(P: np.ndarray) -> np.ndarray:
        return model.task(P) + e0

    return task


def contact_gains(design: Design, combination: str, sensor: str, M: dict, k_max: float) -> tuple[cp.ContactGains, dict]:
    """The :class:`~toolkit.analysis.contact_phase.ContactGains` of one (combination, force sensor) pair."""
    w = design.weights[combination]
    vg = vision_gains(design.system, w, M, sensor)
    B = np.asarray(design.damping[sensor], float)
    dz = np.asarray(design.dead_zone[sensor], float)
    lam = design.gain if not design.adaptive else max(design.adaptive["lambda_0"], design.adaptive["lambda_inf"])
    g = cp.ContactGains(lam=float(lam), kappa_c=vg["kappa_c"], kappa_f=float(w.get(sensor, 0.0)),
                        b_force=float(B[2]), b_torque=float(np.min(B[3:5])), dz_force=float(np.min(dz[:2])),
                        dz_torque=float(np.min(dz[3:5])), m_t=vg["m_t"], m_n=vg["m_n"], m_r=vg["m_r"],
                        mu=friction_max(design.system, sensor, design.assumptions), k=float(k_max),
                        b_force_lateral=float(np.min(B[:2])), m_n_min=vg["m_n_min"],
                        dz_force_normal=float(dz[2]))
    return g, vg


def normal_tilt_max(design: Design, sensor: str) -> float:
    """Largest tilt of the true contact normal over the design's error box [rad] (``normal_tilt_x/y_deg``)."""
    t = {p.name: max(abs(p.lo), abs(p.hi)) for p in design.error_box().params
         if p.sensor == sensor and p.name in ("normal_tilt_x_deg", "normal_tilt_y_deg")}
    return float(np.radians(np.hypot(t.get("normal_tilt_x_deg", 0.0), t.get("normal_tilt_y_deg", 0.0))))


def grid_of(env: dict, grid: tuple[int, int, int] = DEFAULT_GRID) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Lateral [m], height [m] and tilt [rad] points of the envelope's grid (from 0 / the insertion depth's start)."""
    nl, nh, nt = grid
    lat = np.linspace(0.0, env["lateral_mm"], nl) * 1e-3
    hts = np.linspace(max(env["height_mm"] * 0.5, 1.0), env["height_mm"], nh) * 1e-3
    tilts = np.radians(np.linspace(0.0, env["tilt_deg"], nt))
    return lat, hts, tilts


#: noise draws of :func:`taught_goal_spread` (a fixed seed: the same figures every run)
GOAL_DRAWS = 4000
#: the taught goal's tip offset at 90 % should be at most this share of the lead-in (the approach's own landing
#: offset takes the rest): :func:`taught_goal_spread`'s ``teach_images_needed``
TEACH_TARGET = 1.0 / 3.0


def taught_goal_spread(system: System, weights: dict, wp: Any, draws: int = GOAL_DRAWS, seed: int = 0) -> dict | None:
    """Where the goal taught with pixel noise puts the peg's tip (teaching by showing) [SI].

    ``s*`` is measured at the desired pose with each camera's ``pixel_noise`` over its ``teach_images`` images
    (σ / √n, normalised by the focal length: ``n_i``). With the paper's constant ``C_i = Ŵ_i⁻¹ L̂_i*⁺`` the vision loop converges where
    ``Σ κ_i C_i (s_i − s_i* − n_i) = 0``: to first order at ``x_g = M_v⁻¹ Σ (κ_i/κ_c) C_i n_i`` (``M_v`` the
    combination's vision part at the nominal calibration), and the tip's goal is off the hole's axis by
    :func:`toolkit.analysis.contact_phase.tip_offset_error` of it. Monte Carlo over ``n`` (``draws``, fixed
    ``seed``). The simulation teaches the same way; its episodes' own offsets enter
    ``taskfn simulate``'s predictions (:func:`vision_task`'s ``goal_task``).

    Returns
    -------
    dict or None
        ``sigma_px`` (camera → σ / √n of the taught image), ``pixel_noise_px`` (the largest σ of one image),
        ``tip_median_m``, ``tip_p90_m`` (the tip's lateral
        offset at the goal), ``tilt_p90_rad``, ``teach_images`` (n, the smallest of the cameras') and
        ``teach_images_needed``: the images to average for a 90 % offset of at most ``target_m`` =
        :data:`TEACH_TARGET` × the lead-in (the offset falls as 1/√n); None for cameras without the constant
        ``C`` (2.5-D features, or an interaction other than ``desired``) or without noise.
    """
    from toolkit.paper import CameraLaw

    cams, kc = camera_weights(system, weights)
    if not kc > 0 or system.law.interaction != "desired" or any(system.cameras[n].is_25d for n in cams):
        return None
    sig = {n: float(system.cameras[n].pixel_noise) / np.sqrt(max(1, int(system.cameras[n].teach_images)))
           for n in cams}
    if not any(v > 0 for v in sig.values()):
        return None
    rng = np.random.default_rng(seed)
    Mv = sum(k / kc * np.asarray(system.subsystem_M(n, {}), float) for n, k in cams.items())
    rhs = np.zeros((6, draws))
    for n, k in cams.items():
        c = system.cameras[n]
        P = np.asarray(c.desired_points_camera(), float)
        C = CameraLaw.from_desired((P[:, :2] / P[:, 2:3]).reshape(-1), P[:, 2], np.asarray(c.eTc, float),
                                   interaction="desired").C
        f = float(np.asarray(c.intrinsics.matrix(), float)[0, 0])
        rhs += k / kc * C @ (sig[n] / f * rng.standard_normal((C.shape[1], draws)))
    X = np.linalg.solve(Mv, rhs).T
    q = cp.tip_offset_error(X, wp) - cp.tip_offset_error(np.zeros((1, 6)), wp)
    lat = np.hypot(q[:, 0], q[:, 1])
    tilt = np.array([cp.hole_tilt(x)[0] for x in X])
    p90 = float(np.percentile(lat, 90))
    n_now = min(max(1, int(system.cameras[n].teach_images)) for n in cams)
    target = TEACH_TARGET * wp.lead_in
    need = int(np.ceil(n_now * (p90 / target) ** 2 - 1e-9)) if p90 > target else n_now
    return {"sigma_px": sig, "pixel_noise_px": max(float(system.cameras[n].pixel_noise) for n in cams),
            "tip_median_m": float(np.median(lat)), "tip_p90_m": p90,
            "tilt_p90_rad": float(np.percentile(tilt, 90)), "teach_images": n_now, "teach_images_needed": need,
            "target_m": float(target)}


def insertion_start(lateral_mm: float, height_mm: float, tilt_deg: float, azimuth: float = 0.0,
                    fRp: np.ndarray | None = None) -> np.ndarray:
    """The flange's initial error ``[t; θu]`` [m, rad] of a start of the approach envelope, the map of the
    region's grid: ``lateral_mm`` off the hole's axis in the direction ``azimuth`` [rad], ``height_mm`` above
    the goal, tilted ``tilt_deg`` about the lateral axis that moves the tip away from the axis
    (:func:`toolkit.analysis.contact_phase.initial_error`), in the flange's frame for the peg's axis ``fRp``
    in the sensor frame (:func:`toolkit.analysis.contact_phase.flange_error`; default ``I``)."""
    x_h = cp.initial_error(lateral_mm * 1e-3, height_mm * 1e-3, np.radians(tilt_deg), azimuth)
    return cp.flange_error(x_h, fRp)


#: bisection steps of :func:`largest_envelope` (the share to 2⁻⁸ of the envelope)
ENVELOPE_STEPS = 8


def largest_envelope(g: cp.ContactGains, wp: Any, env: dict, grid: tuple[int, int, int], Mv: np.ndarray, t_r: float,
                     normal_tilt: float, task: Any, f_max: float) -> dict:
    """The largest share ``s`` of an approach envelope from which the design inserts [-].

    The envelope's lateral offset and tilt are scaled by ``s`` (its heights, H/2 to H above the goal, kept):
    ``s`` is the largest share (bisection, :data:`ENVELOPE_STEPS` steps, taking the region to shrink with ``s``)
    for which every start of the region's grid (:func:`grid_of`) inserts with the peak force ≤ ``f_max``
    (:func:`toolkit.analysis.contact_phase.envelope_verdict`). 1 when the whole envelope does, 0 when not even
    the starts on the axis, untilted, do.

    Returns
    -------
    dict
        ``share``, ``lateral_mm``, ``height_mm``, ``tilt_deg`` (the envelope at that share), ``starts`` (its
        grid's size) and ``why`` (at share 0: the region's note on the untilted starts on the axis).

    It is the largest along one ray (lateral offset and tilt scaled together): other shapes may insert too
    (a larger offset untilted, a larger tilt on the axis).
    """
    notes: dict = {}

    def inserts(share: float) -> bool:
        e = {**env, "lateral_mm": share * env["lateral_mm"], "tilt_deg": share * env["tilt_deg"]}
        lat, hts, tilts = grid_of(e, grid)
        region = cp.insertion_region(g, wp, lat, hts, tilts, Mv, t_r, normal_tilt, task=task)
        v = cp.envelope_verdict(region, f_max)
        notes[share] = v["note"]
        return bool(v["holds"])

    why = ""
    if inserts(1.0):
        share = 1.0
    elif not inserts(0.0):
        share, why = 0.0, notes[0.0]
    else:
        lo, hi = 0.0, 1.0
        for _ in range(ENVELOPE_STEPS):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if inserts(mid) else (lo, mid)
        share = lo
    return {"share": float(share), "lateral_mm": float(share * env["lateral_mm"]), "height_mm": float(env["height_mm"]),
            "tilt_deg": float(share * env["tilt_deg"]), "starts": int(np.prod(grid)), "why": why}


def envelope_share_verdict(largest: dict) -> dict:
    """The ``envelope_<c>`` verdict (kind ``claim``): the envelope the design inserts from
    (:func:`largest_envelope`), which ``taskfn simulate --scenario large-error --envelope design`` draws from.
    It holds when some share does (value ``s``, bound 0); at share 0 its note says why (``largest["why"]``)."""
    s, L, H, T = largest["share"], largest["lateral_mm"], largest["height_mm"], largest["tilt_deg"]
    why = largest.get("why", "")
    note = (f"inserts from every start within {L:.3g} mm lateral, {0.5 * H:.3g}–{H:.3g} mm above, {T:.2g}° "
            f"({s:.3g} × the approach envelope's lateral offset and tilt; the goal without its taught noise)"
            if s > 0 else "no share of the approach envelope inserts" + (f": {why}" if why else ""))
    return {"condition": "the largest share of the approach envelope's lateral offset and tilt (its heights kept) "
                         "from which every start inserts with the peak contact force ≤ F_max (> 0)",
            "holds": bool(s > 0), "value": s, "bound": 0.0, "margin": s, "unit": "share",
            "kind": "claim", "sense": ">", "note": note, "envelope_lateral_mm": L, "envelope_height_mm": H, "envelope_tilt_deg": T}


def contact_phase(design: Design, M: dict, k_max: float, t_r: float, *, envelope: dict | None = None,
                  grid: tuple[int, int, int] = DEFAULT_GRID, normal_tilt: bool = True,
                  largest: bool = False) -> dict[str, Any]:
    """Contact equilibria and insertion region of every (combination, force sensor) pair of a design.

    Parameters
    ----------
    design : Design
    M : dict sensor → (N, 6, 6)
        ``M_i(θ_j)`` over the samples (``System.evaluate``).
    k_max : float
        Largest contact stiffness [N/m].
    t_r : float
        Reaction time of the force loop [s] (:func:`toolkit.analysis.contact_force.reaction_time`).
    envelope : dict, optional
        ``lateral_mm``, ``height_mm``, ``tilt_deg`` (default: the design's, else Fig. 9's).
    grid : (int, int, int)
        Points of the region's grid (lateral, height, tilt).
    normal_tilt : bool
        Approach along the peg's axis tilted by the largest ``normal_tilt_*`` of the box, worst sign
        (the simulated world's truth); False: the nominal axis.
    largest : bool
        Also the largest share of the envelope that inserts (:func:`largest_envelope`; a few region
        evaluations more) and its verdict.

    Returns
    -------
    dict combination → dict
        ``sensor``, ``gains`` (ContactGains), ``face``, ``chamfer``, ``wall``,
        ``region`` (:func:`toolkit.analysis.contact_phase.insertion_region`),
        ``verdict`` (the ``insertion_<combination>`` verdict), ``envelope`` and ``taught_goal``
        (:func:`taught_goal_spread`: not in the region's landings); with ``largest``, also
        ``largest`` (:func:`largest_envelope`) and ``envelope_verdict`` (:func:`envelope_share_verdict`).
    """
    env = envelope_of(design.assumptions) if envelope is None else envelope
    f_max = float(design.assumptions.get("max_contact_force_N", 20.0))
    out = {}
    for c, w in design.weights.items():
        for n in design.system.force_sensors:
            if w.get(n, 0) <= 0 or not any(w.get(s, 0) > 0 for s in design.system.cameras):
                continue
            g, vg = contact_gains(design, c, n, M, k_max)
            wp = design.system.force_sensors[n].contact.work_piece
            lat, hts, tilts = grid_of(env, grid)
            nt = normal_tilt_max(design, n) if normal_tilt else 0.0
            task = vision_task(design.system, w)
            region = cp.insertion_region(g, wp, lat, hts, tilts, vg["Mv_nominal"], t_r, nt, task=task)
            verdict = cp.envelope_verdict(region, f_max)
            verdict["condition"] += (f" (envelope {env['lateral_mm']:g} mm lateral, {env['height_mm']:g} mm above, "
                                     f"{env['tilt_deg']:g}°; peg axis tilted up to {np.degrees(nt):.3g}° in the sensor)")
            out[c] = {"sensor": n, "gains": g, "face": region["face"], "chamfer": region["chamfer"],
                      "wall": region["wall"], "entry": region["entry"], "region": region, "verdict": verdict, "envelope": env,
                      "work_piece": wp, "Mv_nominal": vg["Mv_nominal"]}
            out[c]["taught_goal"] = taught_goal_spread(design.system, w, wp)
            if largest:
                big = (largest_envelope(g, wp, env, grid, vg["Mv_nominal"], t_r, nt, task, f_max)
                       if not verdict["holds"] else {"share": 1.0, **env, "starts": int(np.prod(grid)), "why": ""})
                out[c].update(largest=big, envelope_verdict=envelope_share_verdict(big))
    return out


def insertion_study(design: Design, *, envelope: dict | None = None, grid: tuple[int, int, int] = DEFAULT_GRID,
                    samples: int | None = None, worst_case: bool = True, largest: bool = False) -> dict[str, Any]:
    """The contact phase of a design on its own sample set (what ``taskfn contact`` prints).

    Parameters
    ----------
    design : Design
        A tuned design or a system file's own values.
    envelope : dict, optional
        ``lateral_mm``, ``height_mm``, ``tilt_deg`` (default: the design's, else Fig. 9's).
    grid : (int, int, int)
        Points of the region's grid (lateral, height, tilt).
    samples : int, optional
        Calibration errors for the vision gains (default: the design's, else 256), with the worst cases of
        the design's combinations when its assumptions ask for some: the set ``taskfn check`` judges it on
        (:func:`toolkit.study.samples.design_set`).
    worst_case : bool
        True: the worst vision gains over the samples and the largest μ of the
        design's range (the design's claim). False: the nominal calibration and
        the system's μ (to compare with a simulation at perfect calibration).
    largest : bool
        Also the largest share of the envelope that inserts (:func:`largest_envelope`, in each pair's
        ``largest`` and ``envelope_verdict``).

    Returns
    -------
    dict
        ``pairs`` (:func:`contact_phase`), ``ok`` (every pair's verdict
        holds), ``samples``, ``k_max_N_per_m``, ``t_r_s``.

    Raises
    ------
    InputError
        The design has no combination weighting a camera and a force sensor.

    Examples
    --------
    >>> import toolkit as tf
    >>> from toolkit.study.contact import insertion_study
    >>> rep = insertion_study(tf.load_design(tf.default_system_path()), samples=8, grid=(3, 2, 2))
    >>> rep["pairs"]["insertion"]["face"].slides_in   # B = 500 N·s/m: friction holds the peg on the face
    False
    """
    from toolkit.analysis.contact_force import reaction_time
    from toolkit.study.check import stiffness_range
    from toolkit.study.samples import design_set

    a = design.assumptions
    if not worst_case:
        fs = list(design.system.force_sensors.values())
        design = design.replace(assumptions={**a, "friction": [f.contact.friction for f in fs],
                                             "stiffness_N_per_m": [min(f.contact.points[0].stiffness for f in fs),
                                                                   max(f.contact.points[0].stiffness for f in fs)],
                                             "worst_cases": 0})
    # the set `taskfn check` judges the design on (samples + worst cases), so both give the same claim
    thetas = design_set(design, n=0 if not worst_case else samples)
    M = design.system.evaluate(thetas)
    names = list(design.system.force_sensors)
    if not names:
        raise InputError(f"{design.source or design.name}: the design has no force sensor (no contact phase)")
    k_max = max(stiffness_range(design.system, s, a)[1] for s in names)
    t_r = reaction_time(design.rates.force_period, design.rates.robot_lag, int(a.get("compute_delay_steps", 0)))
    pairs = contact_phase(design, M, k_max, t_r, envelope=envelope, grid=grid, normal_tilt=worst_case,
                          largest=largest)
    if not pairs:
        raise InputError(f"{design.source or design.name}: no combination weights both a camera and a force sensor")
    return {"pairs": pairs, "ok": all(p["verdict"]["holds"] for p in pairs.values()), "samples": len(thetas),
            "k_max_N_per_m": k_max, "t_r_s": t_r}
