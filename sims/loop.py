"""One simulated episode: world + sensors + controller, stepped at 1 kHz.

Per physics tick (1 ms) the Python work is kept small: a first-order
velocity lag (the robot's, from the design's ``robot_lag``), the resolved
rate ``q̇ = J⁺ v_r`` (minimum joint velocity, joint limits and joint speed
limits respected), one ``setCommands`` and one ``world.step``, and one read
of the wrench the mount transmits (the 1 kHz force trace; the force sensor
reads its mean over the force period). Vision runs every vision period
(cameras acquired one after the other, ``inter_camera_delay`` apart), the
force loop every force period.

Failures are outcomes, never exceptions: NaN, a torque limit held, a lost
target, a jam, a divergence or a timeout end the episode with
``status``/``reason``/``t_fail``.

An episode is set up once (:func:`_set_up`: world, sensors, teaching by
showing, controller, initial configuration, tick schedule) into an
:class:`Episode`, whose :meth:`Episode.tick` runs one physics tick (sensing,
control, termination checks) and whose :meth:`Episode.result` gives the
metrics. The thresholds of the termination checks are the module constants
below (or :class:`EpisodeConfig` fields).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.linalg.lapack import dposv

from toolkit.errors import InputError, NumericsError
from toolkit.models import inv_transform, r2thetau
from toolkit.paper import CameraLaw, renormalize

from .controller import CameraChannel, Controller, make_force_law
from .design import SimDesign
from .pa10 import DART_TO_PAPER, JOINT_STIFFNESS_ESTIMATE, build_pa10
from .sensors import CameraSensor, ForceSensor
from .world import DEFAULT_FRICTION, Q_NOMINAL, MountSpec, PegHoleSpec, Plant, build_plant, ik

# ---------------------------------------------------------------- thresholds
#: Second key of the stream the teaching images after the first are drawn from (``[seed, TEACH_STREAM]``).
TEACH_STREAM = 7
#: Damping δ of the resolved rate ``q̇ = Jᵀ (J Jᵀ + δ I)⁻¹ v_r`` [m², rad²] (numerical only).
RATE_DAMPING = 1e-10
#: Damping δ of the re-solved rate once joints near a limit are locked [m², rad²].
LOCKED_RATE_DAMPING = 1e-8
#: A joint within this of a limit and moving towards it is locked [rad]; the
#: locking test runs while some joint is within twice this of a limit.
JOINT_LIMIT_MARGIN = np.deg2rad(2.0)
#: Tolerance of ``joint_limits_respected`` on the final configuration [rad].
JOINT_LIMIT_TOLERANCE = 1e-6
#: The initial configuration must put the flange at ``eTe0`` to this
#: (Frobenius norm of the 4×4 difference) [m, -].
INITIAL_POSE_TOLERANCE = 1e-5
#: A SERVO joint "does not track" its command when
#: ``|q̇ − q̇_cmd| > TRACKING_TOLERANCE + TRACKING_TOLERANCE_REL |q̇_cmd|`` [rad/s] …
TRACKING_TOLERANCE = 1e-3
#: … (relative part [-]) …
TRACKING_TOLERANCE_REL = 0.2
#: … for this many consecutive physics ticks: the torque limit is held
#: (dartpy reports no motor torque for SERVO joints) [ticks; 50 ms at 1 kHz].
TORQUE_LIMIT_TICKS = 50
#: Divergence: translation error above ``diverge_factor`` × initial + this [m] …
DIVERGE_TRANSLATION = 0.05
#: … or rotation error above ``diverge_factor`` × initial + this [rad].
DIVERGE_ROTATION = np.deg2rad(30)
#: §3 stall watch: the image error must fall below this fraction of its best
#: value so far to count as progress (else the window keeps running) [-].
LOCAL_MIN_PROGRESS = 0.95
#: §3: at the end of a stalled window, ``‖mean Σ κ_i ê_i‖ / max_i ‖mean ê_i‖``
#: below this is a local minimum (ê ≈ 0, ê_i ≠ 0); above, a stall at the noise floor [-].
LOCAL_MIN_RATIO = 0.25
#: Inserted: the peg tip within this of the full insertion depth [m].
INSERTED_TOLERANCE = 1e-3
#: Jam watch runs while the tip is no more than this above the hole's top face [m].
JAM_ABOVE_HOLE = 1e-3
#: Jam: depth gained over the jam window below this [m] …
JAM_DEPTH_PROGRESS = 0.1e-3
#: … and sideways motion over the window below this [m] …
JAM_LATERAL_PROGRESS = 0.2e-3
#: … and the image error not below this fraction of its value a window ago [-] …
JAM_IMAGE_PROGRESS = 0.95
#: … and a contact force above this [N].
JAM_MIN_FORCE = 5.0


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
        Peg and hole; ``peg.friction = None`` takes μ from the design's
        system (the tool's force sensor's ``contact.friction``).
    mount : MountSpec
    dt : float
        Physics step [s].
    ik_every : int
        Resolved-rate update every ``ik_every`` physics steps.
    quant_px : float
        Centroid quantisation [px].
    gain : float or None
        Override of λ [1/s] (a fixed gain: the adaptive law is then off).
    detector : str
    pixel_noise : float or None
        Override of the cameras' pixel noise [px].
    dead_zone : (6,) sequence or None
        Override of the force dead-zone [N ×3, N·m ×3].
    force_noise_scale : float
        Scale of the force sensor's noise [-].
    epsilon_px : float
        Convergence threshold of every camera [px].
    diverge_factor : float
        Pose error above this multiple of the initial one (plus
        :data:`DIVERGE_TRANSLATION` / :data:`DIVERGE_ROTATION`) counts as a divergence.
    jam_window_s : float
        Window of the jam watch [s].
    local_min_window_s : float
        Window of the §3 stall / local-minimum watch [s].
    local_min_recovery : bool
        Try one new set of camera weights before reporting a local minimum.
    engaged_fraction : float
        The peg counts as engaged beyond this fraction of the insertion depth [-].
    settle_s : float
        Engaged this long without the image converging: success "engaged" [s].
    elastic_arm : bool
        Joint elasticity of the arm (harmonic drives, :data:`sims.pa10.JOINT_STIFFNESS_ESTIMATE`) as a
        quasi-static compliance ``J K⁻¹ Jᵀ`` at the start, in series with the sensor mount
        (:func:`elastic_mount`); False: the rigid arm.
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
    peg: PegHoleSpec = field(default_factory=PegHoleSpec)
    mount: MountSpec = field(default_factory=MountSpec)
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
    elastic_arm: bool = False


def desired_flange_pose() -> np.ndarray:
    """The desired flange pose ``wTe*``: the arm at :data:`Q_NOMINAL`."""
    sk, fl = build_pa10()
    sk.setPositions(Q_NOMINAL)
    return fl.getWorldTransform().matrix().copy()


def parse_weights(design: SimDesign, combination: str) -> dict:
    """The weights ``{sensor: κ}`` of a combination name or of ``"s=κ,s=κ"`` (normalised).

    Raises
    ------
    InputError
        A malformed ``"s=κ,…"`` string or weights not summing to > 0.
    ConfigError
        An unknown combination name.
    """
    if "=" in combination:
        out = {}
        for part in combination.split(","):
            try:
                k, v = part.split("=")
                out[k.strip()] = float(v)
            except ValueError:
                raise InputError(f"combination {combination!r}: expected 'sensor=κ,sensor=κ', got {part!r}") from None
        if any(v < 0 for v in out.values()) or not sum(out.values()) > 0:
            raise InputError(f"combination {combination!r}: the weights must be ≥ 0 and sum to > 0")
        return renormalize(out)
    return design.weights(combination)


def _pose_error(eTe: np.ndarray) -> tuple[float, float]:
    """Translation [m] and rotation angle [rad] of a pose error."""
    return float(np.linalg.norm(eTe[:3, 3])), float(np.linalg.norm(r2thetau(eTe[:3, :3])))


def tool_friction(design: SimDesign) -> float:
    """Peg/hole Coulomb friction μ [-]: the design's contact model of the force
    sensor carrying the tool (the system's first one); :data:`sims.world.DEFAULT_FRICTION`
    for a system without a force sensor (no contact model to read μ from)."""
    name = next(iter(design.system.force_sensors), None)
    if name is None:
        return DEFAULT_FRICTION
    return float(design.system.force_sensors[name].contact.friction)


# ---------------------------------------------------------------- episode parts
@dataclass(frozen=True)
class Schedule:
    """Multi-rate schedule of an episode, in integer physics ticks.

    Attributes
    ----------
    dt : float
        Physics step [s].
    n_steps : int
        Last tick (the loop runs ticks ``0 … n_steps``).
    n_vis, n_force : int
        Vision and force periods [ticks].
    cam_phase : dict camera → int
        Tick within the vision period at which the camera is acquired.
    vis_phase : int
        Tick within the vision period at which the vision cycle completes
        (the last used camera's image).
    alpha : float
        Per-tick factor of the robot's first-order velocity lag [-].
    fail_tick : dict sensor → int
        Tick at which a sensor fails.
    lm_window, jam_window : int
        Stall window [ticks]; jam window [force periods].
    """

    dt: float
    n_steps: int
    n_vis: int
    n_force: int
    cam_phase: dict
    vis_phase: int
    alpha: float
    fail_tick: dict
    lm_window: int
    jam_window: int


def _ticks(seconds: float, dt: float) -> int:
    """A duration [s] as a whole number of physics ticks (nearest; ties to even)."""
    return int(np.rint(seconds / dt))


def _schedule(design: SimDesign, cfg: EpisodeConfig, cams_used: list) -> Schedule:
    dt = cfg.dt
    rates = design.rates
    n_vis = max(1, _ticks(rates.vision_period, dt))
    n_delay = _ticks(rates.inter_camera_delay, dt)
    n_force = max(1, _ticks(rates.force_period, dt))
    cam_phase = {n: (i * n_delay) % n_vis for i, n in enumerate(design.system.cameras)}
    lag = rates.robot_lag
    return Schedule(
        dt=dt,
        n_steps=_ticks(cfg.t_max, dt),
        n_vis=n_vis,
        n_force=n_force,
        cam_phase=cam_phase,
        vis_phase=max(cam_phase[n] for n in cams_used) if cams_used else 0,
        alpha=1.0 - np.exp(-dt / lag) if lag > 0 else 1.0,
        fail_tick={n: _ticks(t, dt) for n, t in cfg.fail_at.items()},
        lm_window=int(cfg.local_min_window_s / dt),
        jam_window=int(cfg.jam_window_s / (n_force * dt)),
    )


@dataclass
class Traces:
    """Preallocated traces of an episode (NaN where not reached).

    Attributes
    ----------
    t, pose, v_r, tip : ndarray
        Every force period: time [s]; ``e*Te`` as ``[t (m); θu (rad)]``; the
        lagged ``v_r`` [m/s, rad/s]; the peg tip in the hole frame [m].
    wrench : (n_steps + 1, 6) ndarray
        Wrench ``[f; t]`` the tool exerts on the environment at 1 kHz, as the mount
        transmits it (:meth:`sims.world.Plant.transmitted_wrench`) [N, N·m].
    vision_t, uv, pixel_error
        Every vision cycle: time [s]; measured pixels per camera [px]; pixel
        error per camera [px] (NaN when not visible).
    ilog, ivis : int
        Number of force-period and vision-cycle rows written.
    """

    t: np.ndarray
    pose: np.ndarray
    v_r: np.ndarray
    tip: np.ndarray
    wrench: np.ndarray
    vision_t: np.ndarray
    uv: dict
    pixel_error: dict
    ilog: int = 0
    ivis: int = 0

    @classmethod
    def allocate(cls, sched: Schedule, channels: dict, cams_used: list) -> Traces:
        n_log = sched.n_steps // sched.n_force + 2
        n_vlog = sched.n_steps // sched.n_vis + 2
        return cls(
            t=np.full(n_log, np.nan), pose=np.full((n_log, 6), np.nan), v_r=np.full((n_log, 6), np.nan),
            tip=np.full((n_log, 3), np.nan), wrench=np.zeros((sched.n_steps + 1, 6)),
            vision_t=np.full(n_vlog, np.nan),
            uv={n: np.full((n_vlog, *channels[n].uv_star.shape), np.nan) for n in cams_used},
            pixel_error={n: np.full(n_vlog, np.nan) for n in cams_used},
        )

    def log_force(self, t: float, eTe: np.ndarray, v_f: np.ndarray, tip: np.ndarray | None) -> None:
        """One force-period row: time [s], pose error ``e*Te``, lagged ``v_r``, peg tip [m]."""
        i = self.ilog
        if i >= self.t.shape[0]:
            return
        self.t[i] = t
        self.pose[i, :3] = eTe[:3, 3]
        self.pose[i, 3:] = r2thetau(eTe[:3, :3])
        self.v_r[i] = v_f
        if tip is not None:
            self.tip[i] = tip
        self.ilog = i + 1

    def log_vision(self, t: float, images: dict, cstate, cams_used: list) -> None:
        """One vision-cycle row: the images just used and the controller's pixel errors."""
        i = self.ivis
        self.vision_t[i] = t
        for n in cams_used:
            if n in images:
                self.uv[n][i] = images[n][0]
            self.pixel_error[n][i] = cstate.pixel_error.get(n, np.nan) if cstate.visible.get(n, False) else np.nan
        self.ivis = i + 1

    def period_wrench(self, k: int, n_force: int) -> np.ndarray:
        """Mean of the 1 kHz wrench over the force period before tick ``k`` (zeros before the first step)."""
        w = self.wrench[max(k - n_force, 0):k]
        return w.mean(axis=0) if len(w) else np.zeros(6)

    def last_tip(self) -> np.ndarray:
        """The last logged peg tip (row 0 before any log) [m]."""
        return self.tip[max(self.ilog - 1, 0)]


@dataclass(frozen=True)
class HoleFrame:
    """Where the peg tip is measured (insertion tasks).

    Attributes
    ----------
    hTw : (4, 4) ndarray
        World in the TRUE hole frame ``h`` (inverse of ``wTh``).
    tip_f : (4,) ndarray
        Peg tip in the tool (sensor) frame, homogeneous [m].
    """

    hTw: np.ndarray
    tip_f: np.ndarray

    def tip(self, wTtool: np.ndarray) -> np.ndarray:
        """Peg tip in the hole frame [m] at tool pose ``wTtool``."""
        return (self.hTw @ (wTtool @ self.tip_f))[:3]


@dataclass
class LocalMinimumWatch:
    """§3 stall / local-minimum watch: best image error and window sums.

    Attributes
    ----------
    best : float
        Best (max over cameras) pixel error so far [px].
    tick : int
        Tick of the last progress (or of the re-weighting).
    tried : bool
        The re-weighting remedy was used.
    acc : dict
        Window sums of ``ê_i`` per camera and of ``Σ κ_i ê_i`` (key ``"Σ"``).
    """

    best: float = np.inf
    tick: int = 0
    tried: bool = False
    acc: dict = field(default_factory=dict)


@dataclass
class EpisodeState:
    """Working state of an episode (changes every tick).

    Attributes
    ----------
    v_f : (6,) ndarray
        ``v_r`` after the robot's first-order lag [m/s, rad/s].
    cmd : (ndof,) ndarray
        Joint velocity commands [rad/s] (the mount's dofs stay 0).
    status, reason, t_fail, detail
        Outcome so far (``failure``/``timeout`` until decided).
    done : bool
        Success decided: the episode ends after this tick's force period.
    """

    v_f: np.ndarray
    cmd: np.ndarray
    status: str = "failure"
    reason: str = "timeout"
    t_fail: float | None = None
    detail: str | None = None
    done: bool = False
    events: list = field(default_factory=list)
    pending: dict = field(default_factory=dict)     # camera → image of the running vision cycle
    was_seen: dict = field(default_factory=dict)    # camera → target seen at its last image
    last_visible_tick: int = 0
    max_err_init: float | None = None                # pixel error at the first vision cycle [px]
    image_converged: bool = False
    t_engaged: float | None = None                   # [s]
    near_limits: bool = True                         # some joint within 2 × JOINT_LIMIT_MARGIN of a limit
    sat_ticks: int = 0                               # consecutive ticks not tracking [ticks]
    sat_total: int = 0                               # all ticks not tracking [ticks]
    joint_clamps: int = 0
    depth_hist: list = field(default_factory=list)   # peg tip per force period [m]
    perr_hist: list = field(default_factory=list)    # max pixel error per force period [px]
    lm: LocalMinimumWatch = field(default_factory=LocalMinimumWatch)

    def event(self, t: float, what: str) -> None:
        self.events.append({"t": t, "what": what})

    def fail(self, reason: str, t: float, detail: str | None = None) -> bool:
        """Record a failure outcome; returns True (the episode ends)."""
        self.status, self.reason, self.t_fail, self.detail = "failure", reason, t, detail
        return True

    def succeed(self, reason: str, detail: str | None = None) -> None:
        self.status, self.reason, self.done = "success", reason, True
        if detail is not None:
            self.detail = detail


class _EarlyFailure(Exception):
    """The episode cannot start (an outcome, reported by :func:`run_episode`)."""

    def __init__(self, reason: str, detail=None):
        super().__init__(reason)
        self.reason = reason
        self.detail = detail


@dataclass(eq=False)
class Episode:
    """A set-up episode: fixed parts, the controller and the working state.

    Built by :func:`_set_up`; :meth:`tick` runs one physics tick and
    :meth:`result` gives the metrics.
    """

    cfg: EpisodeConfig
    plant: Plant
    sched: Schedule
    weights: dict
    gain: float
    adaptive: dict | None
    cams_used: list
    forces_used: list
    sensors: dict          # camera → CameraSensor (TRUE parameters)
    fsens: dict            # force sensor → ForceSensor
    channels: dict         # camera → CameraChannel (estimates + taught s*)
    ctrl: Controller
    rng: np.random.Generator
    wTe_star: np.ndarray
    hole: HoleFrame | None  # None: no hole (position task)
    tr0: float             # initial translation error [m]
    rot0: float            # initial rotation error [rad]
    depths: dict = field(default_factory=dict)  # camera → z ↦ ẑ (interaction current/mean only)
    goal_task: dict = field(default_factory=dict)  # camera → ê_i at the desired pose (the taught s*'s noise)
    traces: Traces = field(init=False)
    state: EpisodeState = field(init=False)
    eTw_star: np.ndarray = field(init=False)      # inverse of wTe*
    q_lo: np.ndarray = field(init=False)          # joint limits [rad]
    q_hi: np.ndarray = field(init=False)
    q_lo_lock: np.ndarray = field(init=False)     # limits − JOINT_LIMIT_MARGIN: locking [rad]
    q_hi_lock: np.ndarray = field(init=False)
    q_lo_near: np.ndarray = field(init=False)     # limits − 2 JOINT_LIMIT_MARGIN: locking test on [rad]
    q_hi_near: np.ndarray = field(init=False)
    inv_qd_max: np.ndarray = field(init=False)    # 1 / joint speed limits [s/rad]
    rate_damping: np.ndarray = field(init=False)  # RATE_DAMPING · I₆
    zero3: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        spec = self.plant.spec
        self.traces = Traces.allocate(self.sched, self.channels, self.cams_used)
        self.state = EpisodeState(v_f=np.zeros(6), cmd=np.zeros(self.plant.arm.getNumDofs()))
        self.eTw_star = inv_transform(self.wTe_star)
        self.q_lo, self.q_hi = spec.q_lower, spec.q_upper
        self.q_lo_lock, self.q_hi_lock = self.q_lo + JOINT_LIMIT_MARGIN, self.q_hi - JOINT_LIMIT_MARGIN
        self.q_lo_near, self.q_hi_near = self.q_lo + 2 * JOINT_LIMIT_MARGIN, self.q_hi - 2 * JOINT_LIMIT_MARGIN
        self.inv_qd_max = 1.0 / spec.velocity_limits
        self.rate_damping = RATE_DAMPING * np.eye(6)
        self.zero3 = np.zeros(3)

    # ---------------------------------------------------------- one tick
    def tick(self, k: int) -> bool:
        """Physics tick ``k``: sensing and control (multi-rate), termination
        checks, the robot and one physics step. True: the episode ends here."""
        if self.cams_used and self._vision(k):
            return True
        if k % self.sched.n_force == 0 and self._force(k):
            return True
        if self.state.done:
            return True
        for n, kt in self.sched.fail_tick.items():
            if k == kt:
                self.ctrl.fail(n)
                self.state.event(k * self.sched.dt, f"sensor_failed:{n}")
        self._robot(k)
        return False

    # ---------------------------------------------------------- vision
    def _vision(self, k: int) -> bool:
        """Acquire the cameras whose phase it is; close the vision cycle."""
        ph = k % self.sched.n_vis
        st = self.state
        for n in self.cams_used:
            if ph == self.sched.cam_phase[n]:
                st.pending[n] = self._capture(n)
        if ph != self.sched.vis_phase:
            return False
        return self._vision_cycle(k)

    def _capture(self, n: str) -> tuple:
        """One image of camera ``n``: ``(uv, seen)``, plus the estimated current
        depths ``ẑ`` when the design's interaction choice needs them."""
        wTe = self.plant.wTe()
        uv, seen = self.sensors[n].capture(wTe, self.rng)
        if n not in self.depths:
            return uv, seen
        return uv, seen, self.depths[n](self.sensors[n].project(wTe)[1])

    def _vision_cycle(self, k: int) -> bool:
        st, ctrl, t = self.state, self.ctrl, k * self.sched.dt
        images, st.pending = st.pending, {}
        try:
            ctrl.on_images(images)
        except NumericsError as exc:       # a 2.5-D camera's homography or depth ratio undefined at this pose
            return st.fail("features_undefined", t, str(exc))
        cs = ctrl.state
        self.traces.log_vision(t, images, cs, self.cams_used)
        for n in self.cams_used:
            if n in images and n not in cs.failed:
                seen = images[n][1]
                if seen != st.was_seen.get(n, True):
                    st.event(t, f"{'target_seen' if seen else 'target_lost'}:{n}")
                st.was_seen[n] = seen
        if ctrl.any_camera_active():
            st.last_visible_tick = k
        elif k - st.last_visible_tick > self.sched.n_vis:
            return st.fail("lost_target", t, "no camera sees its target")
        if st.max_err_init is None:
            st.max_err_init = max(cs.pixel_error.values()) if cs.pixel_error else None
        conv = ctrl.cameras_converged()
        if not conv and cs.pixel_error and self.cfg.task == "position" and self._local_minimum(k):
            return True
        st.image_converged = st.image_converged or conv
        if conv and self.cfg.task == "position":
            st.succeed("converged")
        elif self.hole is not None:
            self._insertion_progress(k, conv)
        return False

    def _local_minimum(self, k: int) -> bool:
        """§3: a local minimum (ê = 0, ê_i ≠ 0) is detected as a stalled image
        error; optionally escaped with a new set of camera weights (measured
        not to help here), else a failure outcome."""
        cs, lm, cams = self.ctrl.state, self.state.lm, self.cams_used
        cur = max(cs.pixel_error.get(n, np.inf) for n in cams)
        if cur < LOCAL_MIN_PROGRESS * lm.best:
            lm.best, lm.tick, lm.acc = cur, k, {}
            return False
        # window means of ê_i and of Σ κ_i ê_i (noise averages out)
        for n in cams:
            if n in cs.tasks:
                lm.acc[n] = lm.acc.get(n, 0.0) + cs.tasks[n]
        lm.acc["Σ"] = lm.acc.get("Σ", 0.0) + sum(cs.active.get(n, 0.0) * cs.tasks[n] for n in cams if n in cs.tasks)
        if k - lm.tick <= self.sched.lm_window:
            return False
        if self.cfg.local_min_recovery and len(cams) > 1 and not lm.tried:
            worst = max(cams, key=lambda n: cs.pixel_error.get(n, -1.0))
            neww = self.ctrl.reweight_cameras(worst)
            self.state.event(k * self.sched.dt, "local_minimum: camera weights -> "
                             + ", ".join(f"{n}={neww[n]:.2f}" for n in cams))
            lm.best, lm.tick, lm.tried, lm.acc = cur, k, True, {}
            return False
        # ê = Σ κ_i ê_i ≈ 0 while the ê_i are not → a local minimum;
        # otherwise the servo is stalled at its noise floor
        e_max = max((float(np.linalg.norm(lm.acc[n])) for n in cams if n in lm.acc), default=0.0)
        ratio = float(np.linalg.norm(lm.acc.get("Σ", 0.0))) / e_max if e_max > 0 else 1.0
        is_lm = len(cams) > 1 and ratio < LOCAL_MIN_RATIO
        detail = (f"image error stuck at {cur:.1f} px for {self.cfg.local_min_window_s:g} s ("
                  + ", ".join(f"{n}: {cs.pixel_error.get(n, np.nan):.1f} px" for n in cams)
                  + f"); window means ‖Σκê_i‖/max‖ê_i‖ = {ratio:.2f}")
        return self.state.fail("local_minimum" if is_lm else "stalled", k * self.sched.dt, detail)

    def _insertion_progress(self, k: int, conv: bool) -> None:
        """Engagement and success of an insertion (at a vision cycle)."""
        st, cfg, t = self.state, self.cfg, k * self.sched.dt
        depth = self.traces.last_tip()[2]
        if not depth >= cfg.engaged_fraction * cfg.peg.insertion_depth:  # NaN before the first log
            return
        if st.t_engaged is None:
            st.t_engaged = t
            st.event(t, "peg_engaged")
        if conv and depth >= cfg.peg.insertion_depth - INSERTED_TOLERANCE:
            st.succeed("inserted")
        elif t - st.t_engaged >= cfg.settle_s:
            st.succeed("engaged", f"peg {depth * 1e3:.1f} mm deep for {cfg.settle_s:g} s, "
                                  f"image not within {cfg.epsilon_px:g} px")

    # ---------------------------------------------------------- force period
    def _force(self, k: int) -> bool:
        """Force loop, 10 ms log and the failure checks (every force period)."""
        plant = self.plant
        w = self.traces.period_wrench(k, self.sched.n_force)
        for n in self.forces_used:
            self.ctrl.on_wrench(n, self.fsens[n].read(w, self.rng))
        eTe = self.eTw_star @ plant.wTe()
        tip = self.hole.tip(plant.wTtool()) if self.hole is not None else None
        self.traces.log_force(k * self.sched.dt, eTe, self.state.v_f, tip)
        return self._failure_checks(k, eTe, float(np.linalg.norm(w[:3])))

    def _failure_checks(self, k: int, eTe: np.ndarray, f_tool: float) -> bool:
        """NaN, torque limit, divergence and jam checks; ``f_tool``: the force period's mean force at the tool [N]."""
        st, cfg, t = self.state, self.cfg, k * self.sched.dt
        q = self.plant.arm.getPositions()
        st.near_limits = bool(np.any(q[:7] > self.q_hi_near) or np.any(q[:7] < self.q_lo_near))
        if not np.all(np.isfinite(q)) or not np.all(np.isfinite(st.v_f)):
            return st.fail("nan", t, "non-finite state")
        if self._torque_limit(k, f_tool):
            return True
        tr_e, rot_e = _pose_error(eTe)
        if (tr_e > cfg.diverge_factor * self.tr0 + DIVERGE_TRANSLATION
                or rot_e > cfg.diverge_factor * self.rot0 + DIVERGE_ROTATION):
            return st.fail("diverged", t, f"pose error {tr_e * 1e3:.0f} mm, {np.rad2deg(rot_e):.0f}°")
        return self.hole is not None and self._jam(k, f_tool)

    def _torque_limit(self, k: int, f_tool: float) -> bool:
        """A SERVO joint at its force limit stops tracking its commanded
        velocity (dartpy reports no motor torque for SERVO joints)."""
        st = self.state
        cmd = st.cmd[:7]
        lag_err = np.abs(self.plant.arm.getVelocities()[:7] - cmd)
        if not np.any(lag_err > TRACKING_TOLERANCE + TRACKING_TOLERANCE_REL * np.abs(cmd)):
            st.sat_ticks = 0
            return False
        st.sat_ticks += self.sched.n_force
        st.sat_total += self.sched.n_force
        if st.sat_ticks < TORQUE_LIMIT_TICKS:
            return False
        j = int(np.argmax(lag_err))
        detail = (f"joint {self.plant.spec.links[j].name} stopped tracking (|q̇ − q̇_cmd| = {lag_err[j]:.4f} rad/s) "
                  f"for ≥ {TORQUE_LIMIT_TICKS * self.sched.dt * 1e3:g} ms with {f_tool:.0f} N at the tool")
        return st.fail("torque_limit", k * self.sched.dt, detail)

    def _jam(self, k: int, fnow: float) -> bool:
        """Stuck: no progress in depth nor sideways, image error not
        decreasing, in contact, over the jam window."""
        st, cfg, tr = self.state, self.cfg, self.traces
        cs = self.ctrl.state
        st.depth_hist.append(tr.tip[tr.ilog - 1].copy())
        st.perr_hist.append(max(cs.pixel_error.values()) if cs.pixel_error else np.inf)
        w = self.sched.jam_window
        dnow = st.depth_hist[-1][2]
        if not (len(st.depth_hist) > w and dnow < cfg.engaged_fraction * cfg.peg.insertion_depth
                and dnow > -JAM_ABOVE_HOLE):
            return False
        old = st.depth_hist[-1 - w]
        if not (dnow - old[2] < JAM_DEPTH_PROGRESS
                and np.linalg.norm(st.depth_hist[-1][:2] - old[:2]) < JAM_LATERAL_PROGRESS
                and st.perr_hist[-1] > JAM_IMAGE_PROGRESS * st.perr_hist[-1 - w] and fnow > JAM_MIN_FORCE):
            return False
        detail = (f"peg stuck at {dnow * 1e3:.1f} mm depth with {fnow:.0f} N for "
                  f"{cfg.jam_window_s:.4g} s (image error {st.perr_hist[-1]:.1f} px)")
        return st.fail("jam", k * self.sched.dt, detail)

    # ---------------------------------------------------------- robot, 1 kHz
    def _robot(self, k: int) -> None:
        """Lag + resolved rate, one ``setCommands`` and one physics step."""
        st, plant = self.state, self.plant
        v_f = st.v_f
        v_f += self.sched.alpha * (self.ctrl.state.v_r - v_f)
        if k % self.cfg.ik_every == 0:
            J = plant.flange.getJacobian(self.zero3)[DART_TO_PAPER]
            qd = J.T @ dposv(J @ J.T + self.rate_damping, v_f)[1]
            if st.near_limits:  # set at the force-period check
                qd = self._lock_joints_near_limits(k, J, qd, v_f)
            s = (np.abs(qd) * self.inv_qd_max).max()
            if s > 1.0:
                qd /= s
            st.cmd[:7] = qd
        plant.arm.setCommands(st.cmd)
        plant.world.step()
        self.traces.wrench[k] = plant.transmitted_wrench()

    def _lock_joints_near_limits(self, k: int, J: np.ndarray, qd: np.ndarray, v_f: np.ndarray) -> np.ndarray:
        """Lock the joints within :data:`JOINT_LIMIT_MARGIN` of a limit and moving
        towards it; re-solve the rate with the others."""
        q = self.plant.arm.getPositions()[:7]
        near = ((q > self.q_hi_lock) & (qd > 0)) | ((q < self.q_lo_lock) & (qd < 0))
        if not near.any():
            return qd
        J = J.copy()
        J[:, near] = 0.0
        qd = J.T @ np.linalg.solve(J @ J.T + LOCKED_RATE_DAMPING * np.eye(6), v_f)
        qd[near] = 0.0
        st = self.state
        st.joint_clamps += 1
        if st.joint_clamps == 1:
            st.event(k * self.sched.dt, "joint_limit_clamp:" + ",".join(
                self.plant.spec.links[j].name for j in np.flatnonzero(near)))
        return qd

    # ---------------------------------------------------------- metrics
    def result(self, n_done: int, wall0: float, cpu0: float, keep_traces: bool) -> dict:
        """Metrics after ``n_done`` ticks (see :func:`run_episode`)."""
        wall = time.perf_counter() - wall0
        st, cfg, dt, tr = self.state, self.cfg, self.sched.dt, self.traces
        eTe = self.eTw_star @ self.plant.wTe()
        tr_e, rot_e = _pose_error(eTe)
        q = self.plant.arm.getPositions()[:7]
        W, W10 = _wrenches(tr.wrench[:n_done], self.sched.n_force)
        fn, tn = np.linalg.norm(W[:, :3], axis=1), np.linalg.norm(W[:, 3:], axis=1)
        fn10, tn10 = np.linalg.norm(W10[:, :3], axis=1), np.linalg.norm(W10[:, 3:], axis=1)
        cpu = time.process_time() - cpu0
        res = {
            "status": st.status,
            "reason": st.reason,
            "detail": st.detail,
            "t_end": n_done * dt,
            "t_fail": st.t_fail if st.status == "failure" else None,
            "events": st.events,
            "seed": cfg.seed,
            "combination": cfg.combination,
            "weights": self.weights,
            "friction": cfg.peg.friction,
            "clearance_mm": cfg.peg.clearance * 1e3,
            "gain": self.gain,
            "adaptive_gain": self.adaptive,
            "initial_translation_mm": self.tr0 * 1e3,
            "initial_rotation_deg": float(np.rad2deg(self.rot0)),
            "final_translation_mm": tr_e * 1e3,
            "final_rotation_deg": float(np.rad2deg(rot_e)),
            "final_error_xyz_mm": (eTe[:3, 3] * 1e3).tolist(),
            "final_pixel_error": {n: self.ctrl.state.pixel_error.get(n) for n in self.cams_used},
            "initial_pixel_error": st.max_err_init,
            "peak_force_N": float(fn.max()),
            "peak_torque_Nm": float(tn.max()),
            "peak_force_10ms_N": float(fn10.max()),
            "peak_torque_10ms_Nm": float(tn10.max()),
            "peak_force_axes_N": np.abs(W[:, :3]).max(axis=0).tolist(),
            "peak_torque_axes_Nm": np.abs(W[:, 3:]).max(axis=0).tolist(),
            "joint_limit_clamps": st.joint_clamps,
            "torque_saturated_ticks": st.sat_total,
            "joint_limits_respected": bool(np.all(q >= self.q_lo - JOINT_LIMIT_TOLERANCE)
                                           and np.all(q <= self.q_hi + JOINT_LIMIT_TOLERANCE)),
            "wall_time_s": wall,
            "sim_time_s": n_done * dt,
            "realtime_factor": n_done * dt / wall if wall > 0 else None,
            "cpu_time_s": cpu,
            "realtime_factor_cpu": n_done * dt / max(time.process_time() - cpu0, 1e-9),
        }
        if self.hole is not None:
            res["t_engaged"] = st.t_engaged
            res["image_converged"] = st.image_converged
            res["final_depth_mm"] = float(tr.tip[tr.ilog - 1, 2] * 1e3) if tr.ilog else None
        res["goal_task"] = {n: v.tolist() for n, v in self.goal_task.items()}
        res["progress"] = self._progress_dict()
        if keep_traces:
            res["traces"] = self._traces_dict(W, W10)
        return res

    def _progress_dict(self) -> dict:
        """What judging a timeout needs (:func:`sims.claims.timeout_outcome`), kept for every episode: the
        tip about once a second and the pixel errors of every vision cycle (a few 10 kB)."""
        tr, i, iv = self.traces, self.traces.ilog, self.traces.ivis
        step = max(1, round(1.0 / (self.sched.n_force * self.sched.dt)))
        keep = np.r_[np.arange(0, i, step), [i - 1]] if i else np.arange(0)
        return {"t": tr.t[keep], "tip": tr.tip[keep], "vision_t": tr.vision_t[:iv],
                **{f"pixel_error_{n}": tr.pixel_error[n][:iv] for n in self.cams_used}}

    def _traces_dict(self, W: np.ndarray, W10: np.ndarray) -> dict:
        tr, cams, i, iv = self.traces, self.cams_used, self.traces.ilog, self.traces.ivis
        return {
            "t": tr.t[:i], "pose": tr.pose[:i], "v_r": tr.v_r[:i], "tip": tr.tip[:i],
            "wrench_1kHz": W.astype(np.float32), "wrench_10ms": W10,
            "vision_t": tr.vision_t[:iv],
            **{f"uv_{n}": tr.uv[n][:iv] for n in cams},
            **{f"pixel_error_{n}": tr.pixel_error[n][:iv] for n in cams},
            **{f"uv_star_{n}": self.channels[n].uv_star for n in cams},
        }


def _wrenches(W: np.ndarray, n_force: int) -> tuple[np.ndarray, np.ndarray]:
    """The 1 kHz wrench ``[f; t]`` [N, N·m] and its means over force periods (10 ms)."""
    nb = W.shape[0] // n_force
    W10 = W[: nb * n_force].reshape(nb, n_force, 6).mean(axis=1) if nb else W[:1]
    return W, W10


# ---------------------------------------------------------------- set-up
def _camera_sensors(design: SimDesign, cfg: EpisodeConfig, wTe_star: np.ndarray) -> dict:
    """Every camera of the system, simulated from its TRUE parameters, its
    target placed where the true camera sees it at the desired pose."""
    sensors = {}
    for n, c in design.system.cameras.items():
        tr = design.true_camera(n, cfg.errors)
        cTo = np.asarray(c.target_cTo, float)
        P = np.asarray(c.target_points, float)
        wTo = wTe_star @ tr["eTc"] @ cTo
        wP = (wTo[:3, :3] @ P.T).T + wTo[:3, 3]
        noise = float(c.pixel_noise if cfg.pixel_noise is None else cfg.pixel_noise)
        sensors[n] = CameraSensor(n, tr["A"], tr["eTc"], wP, tuple(c.image_size), noise, cfg.quant_px)
    return sensors


def _depth_error(cfg: EpisodeConfig, camera: str) -> float:
    """The drawn ``depth_scale`` error of a camera (0 when absent)."""
    return (cfg.errors.get(camera, {}) or {}).get("depth_scale", 0.0)


def _depth_estimators(design: SimDesign, cfg: EpisodeConfig, cams_used: list) -> dict:
    """camera → ``z ↦ ẑ`` (the analysis' depth model) when the design's ``L̂`` needs current depths.

    Empty for ``interaction = "desired"`` (the paper): the controller then never
    needs the current depths.
    """
    if design.law.interaction == "desired":
        return {}
    cams = design.system.cameras
    return {n: (lambda z, c=cams[n], ds=_depth_error(cfg, n): c.estimated_depths(z, ds)) for n in cams_used}


def _teach(design: SimDesign, cfg: EpisodeConfig, sensors: dict, cams_used: list,
           wTe_star: np.ndarray, rng: np.random.Generator) -> dict:
    """Teaching by showing: ``s*`` measured at the desired pose (the mean of the camera's ``teach_images``
    images), with the ESTIMATED intrinsics and depths (scaled by the ``depth_scale`` error).

    The first image of each camera is drawn from the episode's stream ``rng``, the further ones from their
    own stream (seeded by the episode's seed and :data:`TEACH_STREAM`): changing ``teach_images`` changes
    the taught goal only, every later draw of the episode stays the same."""
    channels = {}
    extra = np.random.default_rng([int(cfg.seed), TEACH_STREAM])
    for n in cams_used:
        c = design.system.cameras[n]
        more = max(1, int(getattr(c, "teach_images", 1))) - 1
        shots = [sensors[n].capture(wTe_star, rng)] + [sensors[n].capture(wTe_star, extra) for _ in range(more)]
        uv_star = shots[0][0] if len(shots) == 1 else np.mean([uv for uv, _ in shots], axis=0)
        seen = all(ok for _, ok in shots)
        if not seen:
            raise _EarlyFailure("target_not_visible_at_desired_pose", n)
        A_hat_inv = np.linalg.inv(c.intrinsics.matrix())
        z_true = np.asarray(c.desired_points_camera())[:, 2]
        z_hat = c.estimated_depths(z_true, _depth_error(cfg, n))
        s_star = CameraChannel(n, A_hat_inv, None, uv_star).normalized(uv_star)
        if c.features == "2.5d":
            law = c.taught_25d_law(s_star, _depth_error(cfg, n))
        else:
            law = CameraLaw.from_desired(s_star, z_hat, np.asarray(c.eTc, float), interaction=design.law.interaction)
        channels[n] = CameraChannel(n, A_hat_inv, law, uv_star)
    return channels


def _initial_configuration(plant: Plant, cfg: EpisodeConfig, wTe_star: np.ndarray) -> np.ndarray:
    """Put the arm at ``wTe* e*Te0`` (IK from the desired configuration's
    branch), at rest; returns the initial pose error ``e*Te0`` as reached."""
    eTe0 = np.eye(4) if cfg.eTe0 is None else np.asarray(cfg.eTe0, float)
    q_star = ik(plant.arm, plant.flange, wTe_star, Q_NOMINAL)
    q0 = ik(plant.arm, plant.flange, wTe_star @ eTe0, q_star)
    ndof = plant.arm.getNumDofs()
    full = np.zeros(ndof)
    full[:7] = q0
    plant.arm.setPositions(full)
    plant.arm.setVelocities(np.zeros(ndof))
    T0 = inv_transform(wTe_star) @ plant.wTe()
    if np.linalg.norm(T0 - eTe0) > INITIAL_POSE_TOLERANCE:
        raise _EarlyFailure("initial_pose_unreachable", float(np.linalg.norm(T0 - eTe0)))
    if np.any(q0 < plant.spec.q_lower) or np.any(q0 > plant.spec.q_upper):
        raise _EarlyFailure("initial_pose_outside_joint_limits")
    return T0


def _hole_frame(cfg: EpisodeConfig, wTe_star: np.ndarray, eTf_true: np.ndarray) -> HoleFrame:
    return HoleFrame(inv_transform(wTe_star @ eTf_true @ cfg.peg.fTh()), np.append(cfg.peg.tip(), 1.0))


def elastic_mount(J: np.ndarray, mount: MountSpec, joint_stiffness: np.ndarray = JOINT_STIFFNESS_ESTIMATE) -> MountSpec:
    """The mount in series with the arm's joint compliance at the flange [N/m, N·m/rad].

    ``C = J K⁻¹ Jᵀ`` (flange Jacobian ``[v; ω]``, ``K`` the joints' torsional stiffness): the mean
    translational and rotational compliances are added to the mount's (springs in series), the
    damping scaled to keep the damping ratio. Quasi-static: the joints' own dynamics are not modelled.
    """
    C = np.asarray(J, float) @ np.diag(1.0 / np.asarray(joint_stiffness, float)) @ np.asarray(J, float).T
    c_lin, c_rot = float(np.trace(C[:3, :3]) / 3), float(np.trace(C[3:, 3:]) / 3)
    k_lin = 1.0 / (1.0 / mount.k_lin + c_lin)
    k_rot = 1.0 / (1.0 / mount.k_rot + c_rot)
    return replace(mount, k_lin=k_lin, k_rot=k_rot, c_lin=mount.c_lin * float(np.sqrt(k_lin / mount.k_lin)),
                   c_rot=mount.c_rot * float(np.sqrt(k_rot / mount.k_rot)))


def _apply_mount(plant: Plant, mount: MountSpec) -> None:
    """Set the mount's springs and dampers (DART FreeJoint: rotations first)."""
    for i in range(3):
        plant.mount.setSpringStiffness(i, mount.k_rot)
        plant.mount.setDampingCoefficient(i, mount.c_rot)
        plant.mount.setSpringStiffness(3 + i, mount.k_lin)
        plant.mount.setDampingCoefficient(3 + i, mount.c_lin)


def true_world(design: SimDesign, cfg: EpisodeConfig) -> EpisodeConfig:
    """The episode's work piece and mount drawn from the design's TRUE contact (one error model).

    * peg and hole: the force sensor's ``contact.work_piece`` (side, tip
      offset, chamfer, clearance, depths; :class:`toolkit.models.contact.PegInHole`)
      and its μ (when ``cfg.peg.friction`` is None);
    * the peg's axis in the sensor frame tilted by the error's
      ``normal_tilt_x_deg`` / ``normal_tilt_y_deg`` (the true contact normal,
      :meth:`toolkit.paper.ForceSubsystem.stiffness`), the hole aligned with it;
    * the mount's linear stiffness ``stiffness_N_per_m · (1 + stiffness_scale)``
      of a point contact (its damping scaled to keep the damping ratio).

    A system without a force sensor keeps ``cfg``'s own peg and mount.
    """
    name = next(iter(design.system.force_sensors), None)
    if name is None:
        return cfg
    f = design.system.force_sensors[name]
    wp = f.contact.work_piece
    err = (cfg.errors or {}).get(name, {})
    peg = replace(cfg.peg, peg_side=wp.peg_side, peg_length=wp.tip_offset - cfg.peg.peg_offset, chamfer=wp.chamfer,
                  clearance=wp.clearance, insertion_depth=wp.insertion_depth, hole_depth=wp.hole_depth,
                  axis_tilt_deg=(float(err.get("normal_tilt_x_deg", 0.0)), float(err.get("normal_tilt_y_deg", 0.0))),
                  friction=tool_friction(design) if cfg.peg.friction is None else cfg.peg.friction)
    mount = cfg.mount
    if f.contact.kind == "point":
        k = f.contact.points[0].stiffness * (1.0 + float(err.get("stiffness_scale", 0.0)))
        mount = replace(mount, k_lin=k, c_lin=mount.c_lin * float(np.sqrt(k / mount.k_lin)))
    return replace(cfg, peg=peg, mount=mount)


def _set_up(design: SimDesign, cfg: EpisodeConfig) -> Episode:
    """World (truth), sensors, teaching by showing, controller, initial
    configuration and schedule of an episode.

    Raises
    ------
    _EarlyFailure
        The episode cannot start (target not visible at the desired pose,
        initial pose unreachable or outside the joint limits).
    """
    design.check_errors(cfg.errors)
    weights = parse_weights(design, cfg.combination)
    sysm = design.system
    gain = design.gain if cfg.gain is None else float(cfg.gain)
    rng = np.random.default_rng(cfg.seed)
    wTe_star = desired_flange_pose()
    cams_used = [n for n in sysm.cameras if weights.get(n, 0.0) > 0]
    forces_used = [n for n in sysm.force_sensors if weights.get(n, 0.0) > 0]
    fname = next(iter(sysm.force_sensors), None)  # the sensor carrying the tool
    eTf_true = design.true_eTf(fname, cfg.errors) if fname else np.eye(4)
    cfg = true_world(design, cfg)
    with_hole = cfg.task == "insertion"
    plant = build_plant(eTf_true, wTe_star, with_hole=with_hole, peg=cfg.peg, mount=cfg.mount,
                        dt=cfg.dt, detector=cfg.detector)
    sensors = _camera_sensors(design, cfg, wTe_star)
    fsens = {n: ForceSensor(n, cfg.force_noise_scale * np.asarray(f.noise, float))
             for n, f in sysm.force_sensors.items()}
    channels = _teach(design, cfg, sensors, cams_used, wTe_star, rng)
    dz = {n: design.dead_zone[n] if cfg.dead_zone is None else np.asarray(cfg.dead_zone, float) for n in forces_used}
    flaws = {n: make_force_law(design.damping[n], dz[n], np.asarray(sysm.force_sensors[n].eTf, float),
                               cfg.use_dead_zone) for n in forces_used}
    adaptive = design.adaptive if cfg.gain is None else None  # an explicit λ override is a fixed gain
    law = design.law if cfg.gain is None else design.law.replace(gain=float(cfg.gain), adaptive=None)
    ctrl = Controller(channels, flaws, weights, epsilon_px=cfg.epsilon_px, selection=cfg.selection, law=law)
    tr0, rot0 = _pose_error(_initial_configuration(plant, cfg, wTe_star))
    if cfg.elastic_arm:
        cfg = replace(cfg, mount=elastic_mount(plant.jacobian_paper(), cfg.mount))
        _apply_mount(plant, cfg.mount)
    depths = _depth_estimators(design, cfg, cams_used)
    return Episode(
        cfg=cfg, plant=plant, sched=_schedule(design, cfg, cams_used), weights=weights, gain=gain,
        adaptive=adaptive, cams_used=cams_used, forces_used=forces_used, sensors=sensors, fsens=fsens,
        channels=channels, ctrl=ctrl, rng=rng, wTe_star=wTe_star,
        hole=_hole_frame(cfg, wTe_star, eTf_true) if with_hole else None, tr0=tr0, rot0=rot0,
        depths=depths, goal_task=_goal_tasks(channels, sensors, depths, wTe_star),
    )


def taught_goal_tasks(design: SimDesign, cfg: EpisodeConfig) -> dict:
    """An episode's :func:`_goal_tasks` without running it: the same world, sensors and teaching by showing
    (the first draws of its noise stream) as :func:`_set_up`; ``{}`` when a target is not seen at the desired
    pose (the episode fails before it starts)."""
    design.check_errors(cfg.errors)
    weights = parse_weights(design, cfg.combination)
    rng = np.random.default_rng(cfg.seed)
    wTe_star = desired_flange_pose()
    cams_used = [n for n in design.system.cameras if weights.get(n, 0.0) > 0]
    cfg = true_world(design, cfg)
    sensors = _camera_sensors(design, cfg, wTe_star)
    try:
        channels = _teach(design, cfg, sensors, cams_used, wTe_star, rng)
    except _EarlyFailure:
        return {}
    return _goal_tasks(channels, sensors, _depth_estimators(design, cfg, cams_used), wTe_star)


def _goal_tasks(channels: dict, sensors: dict, depths: dict, wTe_star: np.ndarray) -> dict:
    """Each camera's task ``ê_i`` at the desired pose, noise-free: what the goal taught with pixel noise leaves
    (0 for a noise-free ``s*``). The vision loop converges where ``Σ κ_i ê_i = 0``, away from the desired
    pose by about ``M⁻¹`` times it; the analysis' approach of an episode adds it to its task
    (:func:`sims.claims.predict_episode`). No random draw: the episode's noise stream is unchanged. A camera
    whose features are undefined there (a 2.5-D homography) is left out."""
    out = {}
    for n, ch in channels.items():
        uv, Z = sensors[n].project(wTe_star)
        z = (depths[n](Z),) if n in depths else ()
        try:
            out[n] = np.asarray(ch.law.task(ch.normalized(uv), *z), float)
        except NumericsError:       # a 2.5-D camera's features undefined there: its goal is not known
            continue
    return out


def run_episode(design: SimDesign, cfg: EpisodeConfig, keep_traces: bool = True) -> dict:
    """Simulate one episode; return metrics (and traces if asked).

    Parameters
    ----------
    design : SimDesign
        The design (estimates, gains, weights, rates).
    cfg : EpisodeConfig
        The episode (initial pose, calibration error, seed, task, …).
    keep_traces : bool
        Add ``traces`` (arrays, see :mod:`sims.outputs`) to the result.

    Returns
    -------
    dict with ``status`` ("success" or "failure"), ``reason``, ``t_end``,
    ``t_fail``, ``events`` (list of ``{t, what}``), final pose errors
    (``final_translation_mm``, ``final_rotation_deg``), force statistics
    (``peak_force_N``, ``peak_torque_Nm``, ``peak_force_10ms_N``,
    ``peak_torque_10ms_Nm``), ``wall_time_s``, ``realtime_factor`` and, with
    ``keep_traces``, ``traces``.
    """
    wall0 = time.perf_counter()
    cpu0 = time.process_time()
    try:
        ep = _set_up(design, cfg)
    except _EarlyFailure as e:
        return _early_failure(cfg, e.reason, e.detail, wall0)
    k = 0
    for k in range(ep.sched.n_steps + 1):  # k: the last tick run
        if ep.tick(k):
            break
    else:
        ep.state.t_fail = ep.cfg.t_max
    return ep.result(k + 1, wall0, cpu0, keep_traces)


def _early_failure(cfg: EpisodeConfig, reason: str, detail, wall0: float) -> dict:
    return {"status": "failure", "reason": reason, "detail": detail, "t_end": 0.0, "t_fail": 0.0,
            "events": [], "seed": cfg.seed, "combination": cfg.combination,
            "wall_time_s": time.perf_counter() - wall0, "sim_time_s": 0.0, "realtime_factor": None}
