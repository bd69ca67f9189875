"""One simulated episode: world + sensors + controller, stepped at 1 kHz.

Per physics tick (1 ms) the Python work is kept small: a first-order
velocity lag (the robot's, from the design's ``robot_lag``), the resolved
rate ``q̇ = J⁺ v_r`` (minimum joint velocity, joint limits and joint speed
limits respected), one ``setCommands`` and one ``world.step``, and one read
of the mount deflection (for the 1 kHz force trace). Vision runs every
vision period (cameras acquired one after the other, ``inter_camera_delay``
apart), the force loop every force period.

Failures are outcomes, never exceptions: NaN, a torque limit held, a lost
target, a jam, a divergence or a timeout end the episode with
``status``/``reason``/``t_fail``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.linalg.lapack import dposv

from toolkit.models.geometry import inv_transform, r2thetau
from toolkit.paper.law import CameraLaw

from .controller import CameraChannel, Controller, make_force_law
from .design import SimDesign
from .pa10 import build_pa10
from .sensors import CameraSensor, ForceSensor
from .world import Q_NOMINAL, MountSpec, PegHoleSpec, build_plant, ik


@dataclass(frozen=True)
class EpisodeConfig:
    """Fixed description of one episode.

    Parameters
    ----------
    combination : str
        Name of the design's weight set (``cover``, ``insertion``) or
        ``"sensor=κ,sensor=κ"`` to override the weights.
    eTe0 : (4, 4) tuple-of-tuples or ndarray
        Initial flange pose in the DESIRED flange frame (``e*Te0``).
    errors : dict
        Calibration error ``{sensor: {param: value}}`` (file units) turning
        the design's estimates into the world's truth.
    seed : int
        Seed of the sensor noise.
    t_max : float
        Timeout [s].
    task : {"position", "insertion"}
        ``position``: stop when every camera is within ``epsilon_px``;
        ``insertion``: also require the peg inserted (hole present).
    use_dead_zone : bool
    selection : str
        §5.1 camera selection (see :class:`sims.controller.Controller`).
    fail_at : dict sensor → t [s]
        Sensors failing mid-task.
    peg : PegHoleSpec
    mount : MountSpec
    dt : float
        Physics step [s].
    ik_every : int
        Resolved-rate update every ``ik_every`` physics steps.
    quant_px : float
        Centroid quantisation [px].
    gain : float or None
        Override of λ.
    detector : str
    diverge_factor : float
        Pose error above this multiple of the initial one (plus 50 mm / 30°)
        counts as a divergence.
    """

    combination: str
    eTe0: object = None
    errors: dict = field(default_factory=dict)
    seed: int = 0
    t_max: float = 60.0
    task: str = "position"
    use_dead_zone: bool = True
    selection: str = "fov"
    fail_at: dict = field(default_factory=dict)
    peg: PegHoleSpec = PegHoleSpec()
    mount: MountSpec = MountSpec()
    dt: float = 1e-3
    ik_every: int = 1
    quant_px: float = 0.1
    gain: float | None = None
    detector: str = "ode"
    pixel_noise: float | None = None
    dead_zone: tuple | None = None
    force_noise_scale: float = 1.0
    epsilon_px: float = 1.0
    diverge_factor: float = 3.0
    jam_window_s: float = 10.0
    local_min_window_s: float = 30.0
    local_min_recovery: bool = False
    engaged_fraction: float = 0.8
    settle_s: float = 10.0


def desired_flange_pose() -> np.ndarray:
    """The desired flange pose ``wTe*``: the arm at :data:`Q_NOMINAL`."""
    sk, fl = build_pa10()
    sk.setPositions(Q_NOMINAL)
    return fl.getWorldTransform().matrix().copy()


def parse_weights(design: SimDesign, combination: str) -> dict:
    if "=" in combination:
        out = {}
        for part in combination.split(","):
            k, v = part.split("=")
            out[k.strip()] = float(v)
        s = sum(out.values())
        return {k: v / s for k, v in out.items()}
    return design.weights(combination)


def _pose_error(eTe: np.ndarray) -> tuple[float, float]:
    return float(np.linalg.norm(eTe[:3, 3])), float(np.linalg.norm(r2thetau(eTe[:3, :3])))


def run_episode(design: SimDesign, cfg: EpisodeConfig, keep_traces: bool = True) -> dict:
    """Simulate one episode; return metrics (and traces if asked).

    Returns
    -------
    dict with ``status`` ("success" or "failure"), ``reason``, ``t_end``,
    ``t_fail``, ``events`` (list of ``{t, what}``), final pose errors
    (``final_translation_mm``, ``final_rotation_deg``), force statistics
    (``peak_force_N``, ``peak_torque_Nm``, ``peak_force_10ms_N``,
    ``peak_torque_10ms_Nm``), ``wall_time_s``, ``realtime_factor`` and, with
    ``keep_traces``, ``traces`` (arrays, see :mod:`sims.outputs`).
    """
    wall0 = time.perf_counter()
    cpu0 = time.process_time()
    design.check_errors(cfg.errors)
    weights = parse_weights(design, cfg.combination)
    sysm = design.system
    gain = design.gain if cfg.gain is None else float(cfg.gain)
    rng = np.random.default_rng(cfg.seed)
    events: list[dict] = []

    # ---------------- truth and world ---------------------------------
    wTe_star = desired_flange_pose()
    cams_used = [n for n in sysm.cameras if weights.get(n, 0.0) > 0]
    forces_used = [n for n in sysm.force_sensors if weights.get(n, 0.0) > 0]
    fname = next(iter(sysm.force_sensors), None)
    eTf_true = design.true_eTf(fname, cfg.errors) if fname else np.eye(4)
    with_hole = cfg.task == "insertion"
    if cfg.peg.friction is None:
        mu = float(sysm.force_sensors[fname].contact.friction) if fname else 0.3
        cfg = replace(cfg, peg=replace(cfg.peg, friction=mu))
    plant = build_plant(eTf_true, wTe_star, with_hole=with_hole, peg=cfg.peg, mount=cfg.mount,
                        dt=cfg.dt, detector=cfg.detector)
    sensors: dict[str, CameraSensor] = {}
    for n, c in sysm.cameras.items():
        tr = design.true_camera(n, cfg.errors)
        cTo = np.asarray(c.target_cTo, float)
        P = np.asarray(c.target_points, float)
        wTo = wTe_star @ tr["eTc"] @ cTo
        wP = (wTo[:3, :3] @ P.T).T + wTo[:3, 3]
        sensors[n] = CameraSensor(n, tr["A"], tr["eTc"], wP, tuple(c.image_size),
                                  float(c.pixel_noise if cfg.pixel_noise is None else cfg.pixel_noise), cfg.quant_px)
    k6 = np.array([cfg.mount.k_lin] * 3 + [cfg.mount.k_rot] * 3)
    fsens = {n: ForceSensor(n, k6, cfg.force_noise_scale * np.asarray(f.noise, float)) for n, f in sysm.force_sensors.items()}

    # ---------------- teaching by showing (at the desired pose) --------
    channels = {}
    for n in cams_used:
        c = sysm.cameras[n]
        uv_star, seen = sensors[n].capture(wTe_star, rng)
        if not seen:
            return _early_failure(cfg, "target_not_visible_at_desired_pose", n, wall0)
        A_hat = c.intrinsics.matrix()
        A_hat_inv = np.linalg.inv(A_hat)
        z_true = np.asarray(c.desired_points_camera())[:, 2]
        ds = (cfg.errors.get(n, {}) or {}).get("depth_scale", 0.0)
        z_hat = (1.0 + ds) * (z_true if isinstance(c.depth, str) else np.full_like(z_true, float(c.depth)))
        ch0 = CameraChannel(n, A_hat_inv, None, uv_star)  # for normalized()
        s_star = ch0.normalized(uv_star)
        law = CameraLaw.from_desired(s_star, z_hat, np.asarray(c.eTc, float))
        channels[n] = CameraChannel(n, A_hat_inv, law, uv_star)
    flaws = {n: make_force_law(design.damping[n], design.dead_zone[n] if cfg.dead_zone is None else np.asarray(cfg.dead_zone, float), np.asarray(sysm.force_sensors[n].eTf, float),
                               cfg.use_dead_zone) for n in forces_used}
    adaptive = design.adaptive if cfg.gain is None else None  # an explicit λ override is a fixed gain
    ctrl = Controller(channels, flaws, weights, gain, cfg.epsilon_px, cfg.selection, adaptive)

    # ---------------- initial configuration ---------------------------
    eTe0 = np.eye(4) if cfg.eTe0 is None else np.asarray(cfg.eTe0, float)
    q_star = ik(plant.arm, plant.flange, wTe_star, Q_NOMINAL)
    q0 = ik(plant.arm, plant.flange, wTe_star @ eTe0, q_star)
    spec = plant.spec
    ndof = plant.arm.getNumDofs()
    full = np.zeros(ndof)
    full[:7] = q0
    plant.arm.setPositions(full)
    plant.arm.setVelocities(np.zeros(ndof))
    T0 = inv_transform(wTe_star) @ plant.wTe()
    if np.linalg.norm(T0 - eTe0) > 1e-5:
        return _early_failure(cfg, "initial_pose_unreachable", float(np.linalg.norm(T0 - eTe0)), wall0)
    if np.any(q0 < spec.q_lower) or np.any(q0 > spec.q_upper):
        return _early_failure(cfg, "initial_pose_outside_joint_limits", None, wall0)
    tr0, rot0 = _pose_error(T0)

    # ---------------- timing (integer ticks) --------------------------
    dt = cfg.dt
    rates = design.rates
    n_vis = max(1, int(round(rates.vision_period / dt)))
    n_delay = int(round(rates.inter_camera_delay / dt))
    n_force = max(1, int(round(rates.force_period / dt)))
    cam_order = list(sysm.cameras)
    cam_phase = {n: (i * n_delay) % n_vis for i, n in enumerate(cam_order)}
    vis_phase = max(cam_phase[n] for n in cams_used) if cams_used else 0
    lag = rates.robot_lag
    alpha = 1.0 - np.exp(-dt / lag) if lag > 0 else 1.0
    n_steps = int(round(cfg.t_max / dt))
    fail_tick = {n: int(round(t / dt)) for n, t in cfg.fail_at.items()}

    # ---------------- preallocated traces -----------------------------
    n_log = n_steps // n_force + 2
    log_t = np.full(n_log, np.nan)
    log_pose = np.full((n_log, 6), np.nan)   # e*Te: [t (m); θu (rad)]
    log_v = np.full((n_log, 6), np.nan)      # v_r
    log_tip = np.full((n_log, 3), np.nan)    # peg tip in the hole frame [m]
    defl_log = np.zeros((n_steps + 1, 6))    # mount deflection at 1 kHz ([θ; δp], DART order)
    n_vlog = n_steps // n_vis + 2
    vis_t = np.full(n_vlog, np.nan)
    vis_uv = {n: np.full((n_vlog,) + channels[n].uv_star.shape, np.nan) for n in cams_used}
    vis_err = {n: np.full(n_vlog, np.nan) for n in cams_used}

    wTe_star_inv = inv_transform(wTe_star)
    wTh = None
    if with_hole:
        fTh = np.eye(4)
        fTh[2, 3] = cfg.peg.tip_z - cfg.peg.insertion_depth
        wTh_inv = inv_transform(wTe_star @ eTf_true @ fTh)
        tip_f = np.array([0.0, 0.0, cfg.peg.tip_z, 1.0])
        wTh = True

    q_lo, q_hi = spec.q_lower, spec.q_upper
    qd_max = spec.velocity_limits
    tau_max = spec.torque_limits
    margin = np.deg2rad(2.0)
    q_hi_m, q_lo_m = q_hi - margin, q_lo + margin
    inv_qd_max = 1.0 / qd_max
    cmd = np.zeros(ndof)
    v_f = np.zeros(6)
    arm, world, mount = plant.arm, plant.world, plant.mount
    flange = plant.flange
    zero3 = np.zeros(3)
    perm = np.array([3, 4, 5, 0, 1, 2])
    eye6 = 1e-10 * np.eye(6)
    kmount = k6
    status, reason, t_fail, detail = "failure", "timeout", None, None
    ilog = 0
    ivis = 0
    last_visible_tick = 0
    sat_ticks = 0
    sat_total = 0
    joint_clamps = 0
    depth_hist: list = []
    perr_hist: list = []
    k = 0
    done = False
    max_err_init = None
    pending: dict = {}
    was_seen: dict = {}
    image_converged = False
    lm_best, lm_tick, lm_window = np.inf, 0, int(cfg.local_min_window_s / dt)
    lm_tried = False
    lm_acc: dict = {}
    lm_cnt = 0
    near_limits = True
    t_engaged = None
    for k in range(n_steps + 1):
        # ---- sensors and controller (multi-rate) ----------------------
        ph = k % n_vis
        if cams_used:
            for n in cams_used:
                if ph == cam_phase[n]:
                    pending[n] = sensors[n].capture(plant.wTe(), rng)
            if ph == vis_phase:
                pend = pending
                ctrl.on_images(pend)
                pending = {}
                st = ctrl.state
                vis_t[ivis] = k * dt
                for n in cams_used:
                    if n in pend:
                        vis_uv[n][ivis] = pend[n][0]
                    vis_err[n][ivis] = st.pixel_error.get(n, np.nan) if st.visible.get(n, False) else np.nan
                ivis += 1
                for n in cams_used:
                    if n in pend and n not in st.failed:
                        seen = pend[n][1]
                        if seen != was_seen.get(n, True):
                            events.append({"t": k * dt, "what": f"{'target_seen' if seen else 'target_lost'}:{n}"})
                        was_seen[n] = seen
                if ctrl.any_camera_active():
                    last_visible_tick = k
                elif k - last_visible_tick > n_vis:
                    status, reason, t_fail, detail = "failure", "lost_target", k * dt, "no camera sees its target"
                    break
                if max_err_init is None:
                    max_err_init = max(st.pixel_error.values()) if st.pixel_error else None
                conv = ctrl.cameras_converged()
                # §3: a local minimum (ê = 0, ê_i ≠ 0) is detected as a stalled
                # image error; optionally escaped with a new set of camera
                # weights (measured not to help here), else a failure outcome
                if cams_used and not conv and st.pixel_error and cfg.task == "position":
                    cur = max(st.pixel_error.get(n, np.inf) for n in cams_used)
                    if cur < 0.95 * lm_best:
                        lm_best, lm_tick = cur, k
                        lm_acc, lm_cnt = {}, 0
                    else:  # window means of ê_i and of Σ κ_i ê_i (noise averages out)
                        for n in cams_used:
                            if n in st.tasks:
                                lm_acc[n] = lm_acc.get(n, 0.0) + st.tasks[n]
                        lm_acc["Σ"] = lm_acc.get("Σ", 0.0) + sum(
                            st.active.get(n, 0.0) * st.tasks[n] for n in cams_used if n in st.tasks)
                        lm_cnt += 1
                        if k - lm_tick > lm_window:
                            if cfg.local_min_recovery and len(cams_used) > 1 and not lm_tried:
                                worst = max(cams_used, key=lambda n: st.pixel_error.get(n, -1.0))
                                neww = ctrl.reweight_cameras(worst)
                                events.append({"t": k * dt, "what": "local_minimum: camera weights -> "
                                               + ", ".join(f"{n}={neww[n]:.2f}" for n in cams_used)})
                                lm_best, lm_tick, lm_tried = cur, k, True
                                lm_acc, lm_cnt = {}, 0
                            else:
                                # §3: ê = Σ κ_i ê_i ≈ 0 while the ê_i are not → a local minimum;
                                # otherwise the servo is stalled at its noise floor
                                e_max = max((float(np.linalg.norm(lm_acc[n])) for n in cams_used if n in lm_acc), default=0.0)
                                ratio = float(np.linalg.norm(lm_acc.get("Σ", 0.0))) / e_max if e_max > 0 else 1.0
                                lm = len(cams_used) > 1 and ratio < 0.25
                                status, reason, t_fail = "failure", "local_minimum" if lm else "stalled", k * dt
                                detail = (f"image error stuck at {cur:.1f} px for {cfg.local_min_window_s:g} s ("
                                          + ", ".join(f"{n}: {st.pixel_error.get(n, np.nan):.1f} px" for n in cams_used)
                                          + f"); window means ‖Σκê_i‖/max‖ê_i‖ = {ratio:.2f}")
                                break
                image_converged = image_converged or conv
                if conv and cfg.task == "position":
                    status, reason = "success", "converged"
                    done = True
                elif wTh is not None:
                    depth = log_tip[max(ilog - 1, 0), 2]
                    if depth >= cfg.engaged_fraction * cfg.peg.insertion_depth:
                        if t_engaged is None:
                            t_engaged = k * dt
                            events.append({"t": k * dt, "what": "peg_engaged"})
                        if conv and depth >= cfg.peg.insertion_depth - 1e-3:
                            status, reason = "success", "inserted"
                            done = True
                        elif k * dt - t_engaged >= cfg.settle_s:
                            status, reason = "success", "engaged"
                            detail = f"peg {depth * 1e3:.1f} mm deep for {cfg.settle_s:g} s, image not within {cfg.epsilon_px:g} px"
                            done = True
        if k % n_force == 0:
            defl = plant.mount_deflection()
            for n in forces_used:
                ctrl.on_wrench(n, fsens[n].read(defl, rng))
            # ---- log (10 ms) ------------------------------------------
            eTe = wTe_star_inv @ plant.wTe()
            if ilog < n_log:
                log_t[ilog] = k * dt
                log_pose[ilog, :3] = eTe[:3, 3]
                log_pose[ilog, 3:] = r2thetau(eTe[:3, :3])
                log_v[ilog] = v_f
                if wTh is not None:
                    log_tip[ilog] = (wTh_inv @ (plant.wTtool() @ tip_f))[:3]
                ilog += 1
            # ---- failure checks ---------------------------------------
            q = arm.getPositions()
            near_limits = bool(np.any(q[:7] > q_hi - 2 * margin) or np.any(q[:7] < q_lo + 2 * margin))
            if not np.all(np.isfinite(q)) or not np.all(np.isfinite(v_f)):
                status, reason, t_fail, detail = "failure", "nan", k * dt, "non-finite state"
                break
            # torque limit: a SERVO joint at its force limit stops tracking its
            # commanded velocity (dartpy reports no motor torque for SERVO joints)
            qd_act = arm.getVelocities()[:7]
            lag_err = np.abs(qd_act - cmd[:7])
            if np.any(lag_err > 1e-3 + 0.2 * np.abs(cmd[:7])):
                sat_ticks += n_force
                sat_total += n_force
                if sat_ticks >= 50:
                    j = int(np.argmax(lag_err))
                    status, reason, t_fail = "failure", "torque_limit", k * dt
                    detail = (f"joint {spec.links[j].name} stopped tracking (|q̇ − q̇_cmd| = {lag_err[j]:.4f} rad/s) "
                              f"for ≥ 50 ms with {kmount[0] * np.linalg.norm(defl_log[max(k - 1, 0), 3:]):.0f} N at the tool")
                    break
            else:
                sat_ticks = 0
            tr_e, rot_e = _pose_error(eTe)
            if tr_e > cfg.diverge_factor * tr0 + 0.05 or rot_e > cfg.diverge_factor * rot0 + np.deg2rad(30):
                status, reason, t_fail = "failure", "diverged", k * dt
                detail = f"pose error {tr_e * 1e3:.0f} mm, {np.rad2deg(rot_e):.0f}°"
                break
            if wTh is not None:
                depth_hist.append(log_tip[ilog - 1].copy())
                perr_hist.append(max(ctrl.state.pixel_error.values()) if ctrl.state.pixel_error else np.inf)
                w = int(cfg.jam_window_s / (n_force * dt))
                dnow = depth_hist[-1][2]
                if len(depth_hist) > w and dnow < cfg.engaged_fraction * cfg.peg.insertion_depth and dnow > -1e-3:
                    old = depth_hist[-1 - w]
                    fnow = kmount[0] * np.linalg.norm(defl_log[k - 1, 3:])
                    # stuck: no progress in depth nor sideways, image error not decreasing, in contact
                    if (dnow - old[2] < 0.1e-3 and np.linalg.norm(depth_hist[-1][:2] - old[:2]) < 0.2e-3
                            and perr_hist[-1] > 0.95 * perr_hist[-1 - w] and fnow > 5.0):
                        status, reason, t_fail = "failure", "jam", k * dt
                        detail = (f"peg stuck at {dnow * 1e3:.1f} mm depth with {fnow:.0f} N for "
                                  f"{cfg.jam_window_s:g} s (image error {perr_hist[-1]:.1f} px)")
                        break
        if done:
            break
        for n, kt in fail_tick.items():
            if k == kt:
                ctrl.fail(n)
                events.append({"t": k * dt, "what": f"sensor_failed:{n}"})
        # ---- robot: lag + resolved rate at 1 kHz ------------------------
        v_f += alpha * (ctrl.state.v_r - v_f)
        if k % cfg.ik_every == 0:
            J = flange.getJacobian(zero3)[perm]
            qd = J.T @ dposv(J @ J.T + eye6, v_f)[1]
            if near_limits:  # set at the 10 ms check: some joint within 2·margin of a limit
                q = arm.getPositions()[:7]
                near = ((q > q_hi_m) & (qd > 0)) | ((q < q_lo_m) & (qd < 0))
                if near.any():
                    J = J.copy()
                    J[:, near] = 0.0
                    qd = J.T @ np.linalg.solve(J @ J.T + 1e-8 * np.eye(6), v_f)
                    qd[near] = 0.0
                    joint_clamps += 1
                    if joint_clamps == 1:
                        events.append({"t": k * dt, "what": "joint_limit_clamp:" + ",".join(
                            spec.links[j].name for j in np.flatnonzero(near))})
            s = (np.abs(qd) * inv_qd_max).max()
            if s > 1.0:
                qd /= s
            cmd[:7] = qd
        arm.setCommands(cmd)
        world.step()
        defl_log[k] = mount.getPositions()  # [θ; δp] (DART order), wrench computed below
    else:
        t_fail = cfg.t_max
    n_done = k + 1
    wall = time.perf_counter() - wall0
    eTe = wTe_star_inv @ plant.wTe()
    tr_e, rot_e = _pose_error(eTe)
    q = arm.getPositions()[:7]
    D = defl_log[:n_done]
    W = np.empty_like(D)
    W[:, :3] = -kmount[0] * D[:, 3:]
    W[:, 3:] = -kmount[3] * D[:, :3]
    nb = n_done // n_force
    W10 = W[: nb * n_force].reshape(nb, n_force, 6).mean(axis=1) if nb else W[:1]
    fn, tn = np.linalg.norm(W[:, :3], axis=1), np.linalg.norm(W[:, 3:], axis=1)
    fn10, tn10 = np.linalg.norm(W10[:, :3], axis=1), np.linalg.norm(W10[:, 3:], axis=1)
    res = {
        "status": status,
        "reason": reason,
        "detail": detail,
        "t_end": n_done * dt,
        "t_fail": t_fail if status == "failure" else None,
        "events": events,
        "seed": cfg.seed,
        "combination": cfg.combination,
        "weights": weights,
        "friction": cfg.peg.friction,
        "clearance_mm": cfg.peg.clearance * 1e3,
        "gain": gain,
        "adaptive_gain": adaptive,
        "initial_translation_mm": tr0 * 1e3,
        "initial_rotation_deg": float(np.rad2deg(rot0)),
        "final_translation_mm": tr_e * 1e3,
        "final_rotation_deg": float(np.rad2deg(rot_e)),
        "final_error_xyz_mm": (eTe[:3, 3] * 1e3).tolist(),
        "final_pixel_error": {n: ctrl.state.pixel_error.get(n) for n in cams_used},
        "initial_pixel_error": max_err_init,
        "peak_force_N": float(fn.max()),
        "peak_torque_Nm": float(tn.max()),
        "peak_force_10ms_N": float(fn10.max()),
        "peak_torque_10ms_Nm": float(tn10.max()),
        "peak_force_axes_N": np.abs(W[:, :3]).max(axis=0).tolist(),
        "peak_torque_axes_Nm": np.abs(W[:, 3:]).max(axis=0).tolist(),
        "joint_limit_clamps": joint_clamps,
        "torque_saturated_ticks": sat_total,
        "joint_limits_respected": bool(np.all(q >= q_lo - 1e-6) and np.all(q <= q_hi + 1e-6)),
        "wall_time_s": wall,
        "sim_time_s": n_done * dt,
        "realtime_factor": n_done * dt / wall if wall > 0 else None,
        "cpu_time_s": time.process_time() - cpu0,
        "realtime_factor_cpu": n_done * dt / max(time.process_time() - cpu0, 1e-9),
    }
    if wTh is not None:
        res["t_engaged"] = t_engaged
        res["image_converged"] = image_converged
        res["final_depth_mm"] = float(log_tip[ilog - 1, 2] * 1e3) if ilog else None
    if keep_traces:
        res["traces"] = {
            "t": log_t[:ilog], "pose": log_pose[:ilog], "v_r": log_v[:ilog], "tip": log_tip[:ilog],
            "wrench_1kHz": W.astype(np.float32), "wrench_10ms": W10,
            "vision_t": vis_t[:ivis],
            **{f"uv_{n}": vis_uv[n][:ivis] for n in cams_used},
            **{f"pixel_error_{n}": vis_err[n][:ivis] for n in cams_used},
            **{f"uv_star_{n}": channels[n].uv_star for n in cams_used},
        }
    return res


def _early_failure(cfg: EpisodeConfig, reason: str, detail, wall0: float) -> dict:
    return {"status": "failure", "reason": reason, "detail": detail, "t_end": 0.0, "t_fail": 0.0,
            "events": [], "seed": cfg.seed, "combination": cfg.combination,
            "wall_time_s": time.perf_counter() - wall0, "sim_time_s": 0.0, "realtime_factor": None}
