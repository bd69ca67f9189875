"""The four simulation scenarios (cover, insertion, large-error, refute), as lists of episodes plus a summary.

1. ``cover``: two-camera cover positioning (§5.1.1, Table 1): the paper's
   four displacements, one camera (κ = 0/1) against two (κ = 0.5/0.5),
   stop at 1 px; final position/orientation errors over seeds.
2. ``insertion``: tool-changer insertion (§5.2, Figs. 7-8): square peg,
   0.1 mm clearance, friction 0.3, the start 35 mm in front of the hole on its
   axis (:func:`hole_displacement`); pure vision against combined
   vision + force, with and without the dead-zone; peak and 10 ms-averaged
   forces and torques and their ratio (paper: about 9).
3. ``large-error``: combined insertion from a large 6-DOF initial error
   (Fig. 9; lateral, height and rotations in the hole's frame): success rate over seeds.
4. ``refute``: designs the analysis calls unstable (λ above the sampled-data
   limit; hand-eye rotation errors making ``M`` indefinite) must fail, stable
   ones converge; agreement rate between analysis and simulation.

Every seed draws its own pixel/force noise and its own calibration error
(uniform in the design's error box: "roughly known" calibration, §5.1.2);
the same seed gives the same error for every variant, so variants are
compared on the same worlds.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from toolkit.errors import ConfigError, InputError
from toolkit.models import pose

from .design import SimDesign
from .loop import EpisodeConfig, parse_weights

DEG = np.pi / 180.0
MM = 1e-3

#: Table 1 of the paper: one-camera error and two-camera improvement.
TABLE1 = {
    "D1": {"translation_mm": 1.7, "translation_gain_pct": 31, "rotation_deg": 0.3, "rotation_gain_pct": 36},
    "D2": {"translation_mm": 2.0, "translation_gain_pct": 56, "rotation_deg": 0.4, "rotation_gain_pct": 58},
    "D3": {"translation_mm": 1.9, "translation_gain_pct": 46, "rotation_deg": 0.3, "rotation_gain_pct": 27},
    "D4": {"translation_mm": 2.0, "translation_gain_pct": 48, "rotation_deg": 0.4, "rotation_gain_pct": 44},
}

#: The four displacements of §5.1.1 (initial flange pose in the desired frame):
#: pure translation, mainly rotation about x, about y, large combined one.
DISPLACEMENTS = {
    "D1": ((20.0, 10.0, -30.0), (0.0, 0.0, 0.0)),
    "D2": ((5.0, 0.0, 0.0), (6.0, 0.0, 0.0)),
    "D3": ((0.0, 5.0, 0.0), (0.0, 6.0, 0.0)),
    "D4": ((40.0, 30.0, -60.0), (8.0, 8.0, 0.0)),
}

SCENARIOS = ("cover", "insertion", "large-error", "refute")

#: One episode of a scenario: ``(variant label, config, keep_traces)``.
Job = tuple[str, EpisodeConfig, bool]


def displacement(xyz_mm, rpy_deg) -> np.ndarray:
    return pose(np.asarray(xyz_mm, float) * MM, np.asarray(rpy_deg, float) * DEG)


def hole_rotation(design: SimDesign, errors: dict | None) -> np.ndarray:
    """The true hole's frame in the desired flange frame (rotation, 3×3).

    The force sensor's true ``eTf`` times the peg's axis in the sensor frame
    (``normal_tilt_*`` of ``errors``, :meth:`sims.world.PegHoleSpec.fRp`); ``I``
    without a force sensor.
    """
    from .world import PegHoleSpec

    name = next(iter(design.system.force_sensors), None)
    if name is None:
        return np.eye(3)
    e = (errors or {}).get(name, {})
    fRp = PegHoleSpec(axis_tilt_deg=(float(e.get("normal_tilt_x_deg", 0.0)),
                                     float(e.get("normal_tilt_y_deg", 0.0)))).fRp()
    return design.true_eTf(name, errors)[:3, :3] @ fRp


def hole_displacement(design: SimDesign, errors: dict | None, xyz_mm, rpy_deg) -> np.ndarray:
    """The flange's start ``e*Te0`` for a displacement given in the hole's frame.

    ``xyz_mm`` lateral and along the insertion axis (z into the hole), ``rpy_deg`` about the hole's axes
    through the flange: the insertion starts in front of the hole on its axis (§5.2), whatever the peg's
    tilt in the gripper. The analysis' :func:`toolkit.analysis.contact_phase.flange_error` is the same map.
    """
    return _in_hole_frame(design, errors, displacement(xyz_mm, rpy_deg))


def _in_hole_frame(design: SimDesign, errors: dict | None, D: np.ndarray) -> np.ndarray:
    """A displacement ``D`` (4×4) given in the true hole's frame, as the flange's start ``e*Te0``."""
    C = np.eye(4)
    C[:3, :3] = hole_rotation(design, errors)
    return C @ D @ C.T


def sample_errors(design: SimDesign, seed: int, scale: float = 1.0) -> dict:
    """A calibration error drawn uniformly in the design's box scaled about 0 by ``scale``, per seed.

    The box is :meth:`toolkit.paper.calibration.ErrorBox.scaled` (the analysis' box): ``scale = 0`` is
    perfect calibration, ``0.5`` halves every range about zero (``depth_scale`` [−0.3, 0.5] → [−0.15, 0.25]).
    """
    if design.system.box.dim == 0 or scale == 0:
        return {}
    box = design.system.box.scaled(scale)
    rng = np.random.default_rng(10_000 + seed)
    th = box.lo + (box.hi - box.lo) * rng.random(box.dim)
    out: dict = {}
    for p, v in zip(box.params, th):
        out.setdefault(p.sensor, {})[p.name] = float(v)
    return out


def _camera_pair(design: SimDesign, combination: str) -> str:
    """The one-camera variant of a combination: the camera acquired last (κ = 0/1)."""
    cams = [n for n in design.system.cameras if design.weights(combination).get(n, 0) > 0]
    if not cams:
        raise ConfigError(design.source, f"combinations.{combination}", "has no camera (the scenario needs one)")
    return f"{cams[-1]}=1"


def _combination(design: SimDesign, preferred: str) -> str:
    """``preferred`` if the design has that weight set, else its first one."""
    return preferred if preferred in design.combinations else next(iter(design.combinations))


def _cover_jobs(design: SimDesign, seeds: int, short: bool, calib_scale: float) -> list[Job]:
    """Scenario 1: each displacement, one camera against two, same worlds."""
    two = _combination(design, "cover")
    one = _camera_pair(design, two)
    disp = {"D1": DISPLACEMENTS["D1"]} if short else DISPLACEMENTS
    jobs: list[Job] = []
    for dname, (t, r) in disp.items():
        for s in range(seeds):
            err = sample_errors(design, s, calib_scale)
            for label, comb in (("one", one), ("two", two)):
                cfg = EpisodeConfig(combination=comb, eTe0=displacement(t, r), errors=err, seed=s,
                                    t_max=40.0 if short else 150.0, task="position")
                jobs.append((f"{dname}/{label}", cfg, s == 0))
    return jobs


#: an insertion episode lasts at least this many time constants of its vision loop …
INSERTION_TIME_CONSTANTS = 8.0
#: … a large-error one at least as many as its 300 s give the paper's λ = 0.1, κ_c = 0.5 (1 / 0.05 s⁻¹ each)
LARGE_ERROR_TIME_CONSTANTS = 15.0
#: the scenarios whose horizon is counted in time constants (``--time-constants`` overrides it), with the default
HORIZON_TIME_CONSTANTS = {"insertion": INSERTION_TIME_CONSTANTS, "large-error": LARGE_ERROR_TIME_CONSTANTS}
#: the jam watch's window in time constants of the vision loop (:func:`jam_window`)
JAM_TIME_CONSTANTS = 1.0


def vision_time_constant(design: SimDesign, combination: str) -> float:
    """Time constant ``1 / (λ(d) κ_c)`` of the vision loop of an insertion [s] (``inf`` without a camera).

    ``λ(d)`` is the design's gain at an error of the insertion depth (its adaptive law if any; a law whose
    gain grows near the goal is faster there, so this is the longer of its time constants) and ``κ_c`` the
    cameras' weight in ``combination``.
    """
    w = parse_weights(design, combination)
    kc = sum(k for n, k in w.items() if n in design.system.cameras)
    f = next(iter(design.system.force_sensors.values()), None)
    d = f.contact.work_piece.insertion_depth if f is not None else 0.025
    rate = design.law.gain_at(d) * kc
    return 1.0 / rate if rate > 0 else float("inf")


def insertion_t_max(design: SimDesign, combination: str, base: float,
                    time_constants: float = INSERTION_TIME_CONSTANTS) -> float:
    """Timeout of an insertion episode [s]: ``base``, or longer for a slow design.

    At least ``time_constants`` (default :data:`INSERTION_TIME_CONSTANTS`) time constants
    (:func:`vision_time_constant`): a design slower than the paper's λ = 0.1 gets the time its own rate
    needs (a timeout is then a real failure, not a run too short to decide).
    """
    tau = vision_time_constant(design, combination)
    return float(max(base, time_constants * tau)) if np.isfinite(tau) else float(base)


def jam_window(design: SimDesign, combination: str, t_max: float = np.inf) -> float:
    """The jam watch's window of an insertion episode [s]: :data:`JAM_TIME_CONSTANTS` time constants
    (:func:`vision_time_constant`), at least :class:`EpisodeConfig`'s default (10 s), at most half the
    episode ``t_max`` (a window as long as the episode could never see a jam: the ``--short`` runs).

    The watch's thresholds are distances (0.1 mm deeper, 0.2 mm sideways): over one time constant they
    are a creep speed that scales with the loop's rate. A slow design's peg creeps as slowly (the tuned
    default's, 1/(λκ_c) = 46 s, goes 2.5 µm/s deeper on the chamfer for ≈ 30 s before it drops in), and a
    window fixed in seconds counted that as a jam."""
    tau = vision_time_constant(design, combination)
    floor = EpisodeConfig.jam_window_s
    w = float(max(floor, JAM_TIME_CONSTANTS * tau)) if np.isfinite(tau) else float(floor)
    return float(min(w, 0.5 * t_max))


def _insertion_jobs(design: SimDesign, seeds: int, short: bool, calib_scale: float,
                    time_constants: float | None = None) -> list[Job]:
    """Scenario 2: pure vision, combined, combined without dead-zone."""
    comb = _combination(design, "insertion")
    vision = _camera_pair(design, comb)
    t_max = 20.0 if short else insertion_t_max(design, comb, 90.0,
                                               time_constants or HORIZON_TIME_CONSTANTS["insertion"])
    w_comb, w_vision = jam_window(design, comb, t_max), jam_window(design, vision, t_max)
    jobs: list[Job] = []
    for s in range(seeds):
        err = sample_errors(design, s, calib_scale)
        base = EpisodeConfig(combination=comb, eTe0=hole_displacement(design, err, (0, 0, -35.0), (0, 0, 0)), errors=err,
                             seed=s, task="insertion", jam_window_s=w_comb, t_max=t_max)
        jobs.append(("vision", replace(base, combination=vision, jam_window_s=w_vision), s == 0))
        jobs.append(("combined", base, s == 0))
        if not short:
            jobs.append(("combined-no-dead-zone", replace(base, use_dead_zone=False), s == 0))
    return jobs


#: Scenario 3: draws of a random large initial error until the targets are seen.
LARGE_ERROR_DRAWS = 100
#: Scenario 3: margin of the targets from the image border at the start [px].
LARGE_ERROR_MARGIN_PX = 40.0


#: keys of an approach envelope (the analysis' :func:`toolkit.study.contact.envelope_of`)
ENVELOPE_KEYS = ("lateral_mm", "height_mm", "tilt_deg")


def design_envelope(design: SimDesign, combination: str | None = None) -> dict:
    """The envelope a design says it inserts from: its ``envelope_<combination>`` verdict
    (:func:`toolkit.study.contact.largest_envelope`, written by ``taskfn tune`` and ``taskfn check``).

    Raises
    ------
    ConfigError
        The design file has no such verdict (a system file, or a design written before it existed), or the
        verdict finds no envelope (share 0).
    """
    comb = combination or _combination(design, "insertion")
    key = f"envelope_{comb}"
    v = (getattr(design.design, "verdicts", None) or {}).get(key)
    src = getattr(design.design, "source", None)
    if v is None or not all(f"envelope_{k}" in v for k in ENVELOPE_KEYS):
        raise ConfigError(src, f"verdicts.{key}", "missing: expected the envelope the design inserts from "
                                                  "(re-run `taskfn tune` with this version, or pass --envelope "
                                                  "LATERAL,HEIGHT,TILT; `taskfn contact` prints the largest)")
    if not v.get("holds") or v.get("value", 0.0) <= 0:
        raise ConfigError(src, f"verdicts.{key}", "finds no envelope the design inserts from (share 0)")
    return {k: float(v[f"envelope_{k}"]) for k in ENVELOPE_KEYS}


def envelope_start(design: SimDesign, errors: dict, lateral_mm: float, height_mm: float, tilt_deg: float,
                   azimuth: float) -> np.ndarray:
    """The flange's start ``e*Te0`` for an envelope point, given in the true hole's frame as the analysis'
    region gives it (:func:`toolkit.insertion_start` with the peg's axis along the hole's: ``lateral_mm`` off
    its axis in the direction ``azimuth`` [rad], ``height_mm`` above the goal, tilted ``tilt_deg`` about the
    lateral axis that moves the tip away from the axis), turned into the desired flange frame like
    :func:`hole_displacement` (the true ``eTf`` and the drawn peg axis, :func:`hole_rotation`)."""
    from toolkit import insertion_start
    from toolkit.models import angvec2r

    x = insertion_start(lateral_mm, height_mm, tilt_deg, azimuth)
    D = np.eye(4)
    D[:3, :3] = np.asarray(angvec2r(x[3:]), float)
    D[:3, 3] = x[:3]
    return _in_hole_frame(design, errors, D)


def _large_error_jobs(design: SimDesign, seeds: int, short: bool, calib_scale: float,
                      time_constants: float | None = None, envelope: dict | None = None) -> list[Job]:
    """Scenario 3: combined insertion from a large random 6-DOF error (Fig. 9), or from an envelope.

    Fig. 9's draws: 20–40 mm lateral, 65–85 mm above the goal, 3–6° about each axis. With ``envelope``
    (``lateral_mm``, ``height_mm``, ``tilt_deg``): the box of the analysis' region, lateral uniform in
    [0, L] in a random direction, height uniform in [H/2, H] above the goal and tilt uniform in [0, T], about
    the axis that moves the tip away from the hole's (:func:`envelope_start`).
    """
    comb = _combination(design, "insertion")
    t_max = 60.0 if short else insertion_t_max(design, comb, 300.0,
                                               time_constants or HORIZON_TIME_CONSTANTS["large-error"])
    window = jam_window(design, comb, t_max)
    jobs: list[Job] = []
    for s in range(seeds):
        rng = np.random.default_rng(20_000 + s)
        err = sample_errors(design, s, calib_scale)
        for _ in range(LARGE_ERROR_DRAWS):  # the paper assumes the target is seen at the start
            ang = rng.uniform(0, 2 * np.pi)
            if envelope is None:
                lat = rng.uniform(20.0, 40.0)
                t = (lat * np.cos(ang), lat * np.sin(ang), -35.0 - rng.uniform(30.0, 50.0))
                r = tuple(rng.choice([-1, 1], 3) * rng.uniform(3.0, 6.0, 3))
                eTe0 = hole_displacement(design, err, t, r)
            else:
                L, H, T = (float(envelope[k]) for k in ENVELOPE_KEYS)
                eTe0 = envelope_start(design, err, rng.uniform(0.0, L), rng.uniform(0.5 * H, H), rng.uniform(0.0, T),
                                      ang)
            cfg = EpisodeConfig(combination=comb, eTe0=eTe0, errors=err, seed=s, task="insertion", t_max=t_max,
                                jam_window_s=window)
            if visible_at_start(design, cfg, margin_px=LARGE_ERROR_MARGIN_PX):
                break
        jobs.append(("combined", cfg, s < 3))
    return jobs


def _refute_jobs(design: SimDesign, seeds: int, short: bool, calib_scale: float) -> list[Job]:
    """Scenario 4: gains around the sampled-data limit, hand-eye yaw errors.

    ``calib_scale`` is not used: the calibration errors are the scenario's own.
    """
    comb = _combination(design, "cover")
    cams = [n for n in design.system.cameras if design.weights(comb).get(n, 0) > 0]
    start = displacement((5.0, -3.0, -5.0), (1.0, -1.0, 1.0))
    n_seeds = seeds if not short else 1
    jobs: list[Job] = []
    gains = (0.1, 5.0, 40.0) if short else (0.1, 2.0, 10.0, 20.0, 30.0, 40.0)
    for g in gains:
        for s in range(n_seeds):
            cfg = EpisodeConfig(combination=comb, eTe0=start, seed=s, gain=g, t_max=20.0 if short else 80.0)
            jobs.append((f"gain={g:g}", cfg, s == 0))
    yaws = (0.0, 100.0) if short else (0.0, 45.0, 80.0, 100.0, 135.0, 170.0)
    for y in yaws:
        err = {n: {"handeye_yaw_deg": y} for n in cams}
        for s in range(n_seeds):
            cfg = EpisodeConfig(combination=comb, eTe0=start, seed=s, errors=err, gain=1.0,
                                t_max=20.0 if short else 120.0)
            jobs.append((f"yaw={y:g}", cfg, s == 0))
    return jobs


_BUILDERS = {"cover": _cover_jobs, "insertion": _insertion_jobs, "large-error": _large_error_jobs,
             "refute": _refute_jobs}


def build_jobs(name: str, design: SimDesign, seeds: int, short: bool = False, calib_scale: float = 1.0,
               elastic_arm: bool = False, time_constants: float | None = None,
               envelope: dict | str | None = None) -> list[Job]:
    """Episodes of a scenario: ``(variant, config, keep_traces)``.

    Parameters
    ----------
    name : {"cover", "insertion", "large-error", "refute"}
    design : SimDesign
    seeds : int
        Noise/calibration seeds per variant (≥ 1).
    short : bool
        The CI versions (fewer displacements, shorter runs).
    calib_scale : float
        Scale of the calibration errors drawn in the design's box (0: perfect).
    elastic_arm : bool
        Every episode with the arm's joint elasticity (:func:`sims.loop.elastic_mount`).
    time_constants : float, optional
        Horizon of the insertion and large-error episodes in time constants of the design's vision loop
        (:func:`insertion_t_max`; default :data:`INSERTION_TIME_CONSTANTS`, :data:`LARGE_ERROR_TIME_CONSTANTS`):
        a longer run may decide episodes still going in at the default horizon. Refused for the other
        scenarios and with ``short``.
    envelope : dict or "design", optional
        large-error only: draw the starts from this approach envelope (``lateral_mm``, ``height_mm``,
        ``tilt_deg``; :func:`_large_error_jobs`) instead of Fig. 9's ranges; ``"design"``: the envelope the
        design says it inserts from (:func:`design_envelope`).

    Raises
    ------
    InputError
        Unknown scenario; ``seeds < 1``; ``time_constants`` not a finite number > 0, given with ``short``, or
        given for a scenario other than insertion / large-error; ``envelope`` for another scenario than
        large-error, or not three numbers ≥ 0 with a lateral offset or tilt > 0.
    ConfigError
        ``envelope="design"`` and the design states no envelope it inserts from.
    """
    if name not in SCENARIOS:
        raise InputError(f"unknown scenario {name!r} (expected one of: {', '.join(SCENARIOS)})")
    if seeds < 1:
        raise InputError(f"--seeds must be ≥ 1, got {seeds}")
    if time_constants is not None:
        if not (np.isfinite(time_constants) and time_constants > 0):
            raise InputError(f"--time-constants must be a finite number > 0, got {time_constants}")
        if name not in HORIZON_TIME_CONSTANTS:
            raise InputError(f"--time-constants sets the horizon of {' and '.join(HORIZON_TIME_CONSTANTS)} only, "
                             f"not of {name!r}")
        if short:
            raise InputError("--time-constants has no effect with --short (its episodes last 20 s / 60 s)")
    if envelope is not None:
        if name != "large-error":
            raise InputError(f"--envelope draws the starts of large-error only, not of {name!r}")
        envelope = design_envelope(design) if envelope == "design" else _checked_envelope(envelope)
    if name == "large-error":
        jobs = _large_error_jobs(design, seeds, short, calib_scale, time_constants, envelope)
    elif name in HORIZON_TIME_CONSTANTS:
        jobs = _BUILDERS[name](design, seeds, short, calib_scale, time_constants)
    else:
        jobs = _BUILDERS[name](design, seeds, short, calib_scale)
    if elastic_arm:
        jobs = [(label, replace(cfg, elastic_arm=True), keep) for label, cfg, keep in jobs]
    return jobs


def _checked_envelope(env: Any) -> dict:
    """An explicit envelope: three numbers ≥ 0 (mm, mm, deg), a height > 0, and a lateral offset or tilt > 0."""
    if not isinstance(env, dict) or set(env) != set(ENVELOPE_KEYS):
        raise InputError(f"envelope must be 'design' or {{{', '.join(ENVELOPE_KEYS)}}}, got {env!r}")
    out = {k: float(env[k]) for k in ENVELOPE_KEYS}
    if not all(np.isfinite(v) and v >= 0 for v in out.values()) or out["height_mm"] <= 0 \
            or out["lateral_mm"] + out["tilt_deg"] <= 0:
        got = ",".join(f"{out[k]:g}" for k in ENVELOPE_KEYS)
        raise InputError(f"--envelope must be LATERAL_MM,HEIGHT_MM,TILT_DEG ≥ 0 with a height > 0 and a lateral "
                         f"offset or tilt > 0, got {got}")
    return out


def visible_at_start(design: SimDesign, cfg: EpisodeConfig, margin_px: float = 0.0) -> bool:
    """Every camera of the combination sees all its target points at the start
    (with a margin from the image border) — the paper's working assumption."""
    from .loop import desired_flange_pose, parse_weights
    from .sensors import CameraSensor

    wTe_star = desired_flange_pose()
    wTe0 = wTe_star @ np.asarray(cfg.eTe0, float)
    for n, k in parse_weights(design, cfg.combination).items():
        if k <= 0 or n not in design.system.cameras:
            continue
        c = design.system.cameras[n]
        tr = design.true_camera(n, cfg.errors)
        wTo = wTe_star @ tr["eTc"] @ np.asarray(c.target_cTo, float)
        P = np.asarray(c.target_points, float)
        cam = CameraSensor(n, tr["A"], tr["eTc"], (wTo[:3, :3] @ P.T).T + wTo[:3, 3], tuple(c.image_size))
        uv, Z = cam.project(wTe0)
        w, h = c.image_size
        if not (np.all(Z > 0) and np.all(uv[:, 0] > margin_px) and np.all(uv[:, 0] < w - margin_px)
                and np.all(uv[:, 1] > margin_px) and np.all(uv[:, 1] < h - margin_px)):
            return False
    return True


# ---------------------------------------------------------------- analysis side
def sampled_data_stable(M: np.ndarray, gain: float, period: float, delay_periods: int = 0) -> bool:
    """Independent sampled-data check of ``e_{k+1} = e_k − λT M e_{k−d}``.

    For every eigenvalue μ of ``M`` the roots of ``z^{d+1} − z^d + λTμ`` must
    lie inside the unit circle (d = 0: ``|1 − λTμ| < 1``, i.e. ``λ < 2/(Tμ)``
    for real μ).
    """
    for mu in np.linalg.eigvals(np.asarray(M, float)):
        c = np.zeros(delay_periods + 2, complex)
        c[0], c[1], c[-1] = 1.0, -1.0, c[-1] + gain * period * mu
        if delay_periods == 0:
            c = np.array([1.0, -1.0 + gain * period * mu])
        if np.max(np.abs(np.roots(c))) >= 1.0:
            return False
    return True


def analysis_verdict(design: SimDesign, cfg: EpisodeConfig) -> dict:
    """What the analysis says about an episode's design and calibration error.

    Uses the foundation's ``M_i`` (eq. 15/17, :class:`toolkit.paper.CameraSubsystem`; a 2.5-D camera's
    ``M_25d`` of eq. 18, a Jacobian at the goal since the scenario's errors leave the intrinsics exact) at the
    episode's calibration error, ``Σ κ_i M_i`` (eq. 14), the paper's
    sufficient condition ``λ_min(sym M) ≥ margin``, the continuous-time
    ``min Re eig M ≥ margin`` (the positivity rule, :func:`toolkit.paper.holds`)
    and the sampled-data check at the vision period.
    """
    from toolkit.paper import holds, lambda_min_sym, min_real_eig

    from .loop import parse_weights

    w = parse_weights(design, cfg.combination)
    subs = design.system.subsystems
    M = sum(k * np.asarray(design.system.subsystem_M(n, (cfg.errors or {}).get(n)), float) for n, k in w.items()
            if k > 0 and subs[n].kind == "camera")
    gain = design.gain if cfg.gain is None else cfg.gain
    lmin = float(lambda_min_sym(M))
    mre = float(min_real_eig(M))
    sd = sampled_data_stable(M, gain, design.rates.vision_period, 0)
    return {"lambda_min_sym": lmin, "min_real_eig": mre, "sampled_data_stable": sd,
            "stable_sufficient": bool(holds(lmin) and sd), "stable_eig": bool(holds(mre) and sd)}


# ---------------------------------------------------------------- summaries
def _stats(vals):
    a = np.array([v for v in vals if v is not None and np.isfinite(v)], float)
    if a.size == 0:
        return {"mean": None, "std": None, "n": 0}
    return {"mean": float(a.mean()), "std": float(a.std()), "median": float(np.median(a)), "max": float(a.max()), "n": int(a.size)}


def summarize(name: str, design: SimDesign, jobs: list, results: list[dict]) -> dict:
    """Scenario metrics (JSON-ready) from the episodes' results."""
    by: dict[str, list] = {}
    for (label, cfg, _), r in zip(jobs, results):
        by.setdefault(label, []).append((cfg, r))
    out: dict[str, Any] = {"scenario": name, "design": design.source, "gain": design.gain, "variants": {},
                           "elastic_arm": bool(jobs and jobs[0][1].elastic_arm)}
    for label, rs in by.items():
        res = [r for _, r in rs]
        ok = [r for r in res if r["status"] == "success"]
        v = {
            "episodes": len(res),
            "success_rate": len(ok) / len(res),
            "failures": [{"seed": r["seed"], "reason": r["reason"], "t": r.get("t_fail"), "detail": r.get("detail")}
                         for r in res if r["status"] != "success"],
            "final_translation_mm": _stats([r.get("final_translation_mm") for r in ok]),
            "final_rotation_deg": _stats([r.get("final_rotation_deg") for r in ok]),
            "time_s": _stats([r.get("t_end") for r in ok]),
            "peak_force_N": _stats([r.get("peak_force_N") for r in res]),
            "peak_torque_Nm": _stats([r.get("peak_torque_Nm") for r in res]),
            "peak_force_10ms_N": _stats([r.get("peak_force_10ms_N") for r in res]),
            "peak_torque_10ms_Nm": _stats([r.get("peak_torque_10ms_Nm") for r in res]),
            "realtime_factor": _stats([r.get("realtime_factor") for r in res]),
            "joint_limits_respected": all(r.get("joint_limits_respected", True) for r in res),
        }
        out["variants"][label] = v
    V = out["variants"]
    if name == "cover":
        table = {}
        per = {}
        for (label, cfg, _), r in zip(jobs, results):
            d, which = label.split("/")
            per.setdefault(d, {}).setdefault(cfg.seed, {})[which] = r
        for d in DISPLACEMENTS:
            if f"{d}/one" in V and f"{d}/two" in V:
                o, t = V[f"{d}/one"], V[f"{d}/two"]
                row = {"paper": TABLE1[d]}
                pairs = [(v["one"], v["two"]) for v in per.get(d, {}).values()
                         if "one" in v and "two" in v and v["one"]["status"] == v["two"]["status"] == "success"]
                for q in ("final_translation_mm", "final_rotation_deg"):
                    mo, mt = o[q]["mean"], t[q]["mean"]
                    gains = [100.0 * (1 - b[q] / a[q]) for a, b in pairs if a[q] > 0]
                    row[q] = {"one": mo, "two": mt,
                              "improvement_of_means_pct": (100.0 * (1 - mt / mo)) if mo and mt is not None else None,
                              "paired_improvement_pct": _stats(gains),
                              "paired_one": _stats([a[q] for a, _ in pairs]), "paired_two": _stats([b[q] for _, b in pairs])}
                row["success_rate"] = {"one": o["success_rate"], "two": t["success_rate"]}
                table[d] = row
        out["table1"] = table
    if name == "insertion" and "vision" in V and "combined" in V:
        ratios = {}
        for q in ("peak_force_N", "peak_torque_Nm", "peak_force_10ms_N", "peak_torque_10ms_Nm"):
            a, b = V["vision"][q]["mean"], V["combined"][q]["mean"]
            ratios[q] = a / b if a is not None and b else None
        # per-seed ratio of the 10 ms-averaged peaks (same world for both)
        pv = {cfg.seed: r for (l, cfg, _), r in zip(jobs, results) if l == "vision"}
        pc = {cfg.seed: r for (l, cfg, _), r in zip(jobs, results) if l == "combined"}
        per_seed = [pv[s]["peak_force_10ms_N"] / pc[s]["peak_force_10ms_N"] for s in pv if s in pc and pc[s]["peak_force_10ms_N"] > 0]
        ratios["per_seed_force_10ms"] = _stats(per_seed)
        ratios["paper"] = 9.0
        out["force_ratio_vision_over_combined"] = ratios
        out["clearance_mm"] = jobs[0][1].peg.clearance * 1e3
        out["friction"] = results[0].get("friction")
    if name == "refute":
        rows = refutation_rows(design, jobs, results)
        decided = [x for x in rows if x["outcome"] != "undecided"]
        out["refutation"] = rows
        # agreement over the decided episodes only (None: none decided); undecided ones counted apart
        out["agreement_rate_sufficient"] = float(np.mean([x["agree_sufficient"] for x in decided])) if decided else None
        out["agreement_rate_eig"] = float(np.mean([x["agree_eig"] for x in decided])) if decided else None
        out["decided"] = len(decided)
        out["undecided"] = len(rows) - len(decided)
    return out


def refutation_rows(design: SimDesign, jobs: list, results: list[dict]) -> list[dict]:
    """Scenario 4, per episode: the analysis' verdicts against the simulated outcome.

    ``outcome`` is :func:`sims.claims.episode_outcome` for ``convergence`` with
    the rate ``λ·min Re eig(Σκ M)`` (supports / refutes / undecided, and
    ``outcome_reason``); ``agree_*`` compares a decided outcome with the
    analysis (stable ↔ supports) and is None for an undecided one.
    """
    from .claims import UNDECIDED, episode_outcome

    rows = []
    for (label, cfg, _), r in zip(jobs, results):
        a = analysis_verdict(design, cfg)
        gain = design.gain if cfg.gain is None else cfg.gain
        rate = gain * a["min_real_eig"] if a["min_real_eig"] > 0 else 0.0
        outcome, why = episode_outcome(r, cfg, "convergence", rate=rate)
        sim_ok = outcome == "supports"
        decided = outcome != UNDECIDED
        rows.append({"variant": label, "seed": cfg.seed,
                     "simulation": "converged" if r["status"] == "success" else f"failed: {r['reason']}",
                     "t_fail": r.get("t_fail"), "outcome": outcome, "outcome_reason": why, **a,
                     "agree_sufficient": (sim_ok == a["stable_sufficient"]) if decided else None,
                     "agree_eig": (sim_ok == a["stable_eig"]) if decided else None})
    return rows
