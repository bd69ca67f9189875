"""The contact phase of the combined vision + force insertion (§5.2, eq. 10, 26, 28).

Stability (eq. 13-17) says the combined law converges near the goal; an
insertion also needs the peg to *get into* the hole. This module computes,
from the design's numbers only (κ, λ, B, dead-zones, the vision gains
``M_v`` over the error box, μ, the contact stiffness and the work piece), the
quasi-static equilibria of the law

    v_r = −λ (κ_c M_v x + κ_f B⁻¹ dz(τ))                          (eq. 10, 26, 28)

in contact, and from them the set of initial errors from which the design
inserts (:func:`insertion_region`). Conventions: ``x`` is the flange's pose
error in the desired flange frame, ``[t; θu]`` [m, rad], z along the hole's
axis (into the hole); ``τ = [f; m]`` is the wrench the tool exerts on the
environment at the sensor (velocity = force / damping, eq. 26); κ_c = Σ κ of
the cameras, κ_f the force sensor's; the dead-zone passes a component
unchanged above its threshold and gives 0 below (§5.2). Teaching by showing
puts the vision goal exactly at the taught pose (the peg in the hole), so
calibration errors change the *path* (through ``M_v``), not the goal.

**Approach** (:func:`approach_paths`, :func:`landing`). In free space the force loop is idle and
``v_r = −λ κ_c ê_v``. With the vision part's task function (the combination's cameras at a calibration,
``toolkit.study.contact.vision_task``) the path is the image-based loop's own: it bends, and the tilt
left at the face can differ from what a straight decay gives. Without it the loop is linearised at the
goal, ``ẋ = −λ κ_c M_v x``: every component decays together, so the tip moves along an almost straight
line to its goal, and reaches the hole's top face with the lateral offset ``x_land ≈ x_lat · d / z``
(``d`` the insertion depth, ``z`` the height of the start above the goal). It enters directly when
``x_land`` is below the lead-in ``c + clearance/2`` (the chamfer). Landing on the face, a peg whose low
side lands on the face is levelled by it; one whose low side hangs over the hole rests on the rim and keeps
its tilt (:func:`low_side_toward_axis`).

**On the top face** (:func:`face_equilibrium`). The vision loop still wants
to go ``d`` deeper, so the normal force settles where the force loop cancels
it: ``N = F_qs(κ_c, κ_f, b_n, m_n, d, k, δ_n)``
(:func:`toolkit.analysis.contact_force.quasi_static_force`: about
``(κ_c/κ_f) m_n b_n d``, at least the dead-zone δ_n). Sliding towards the
hole, friction ``μN`` acts on the tool at its tip:

* the force loop sees ``μN`` when it exceeds the tangential dead-zone and
  stops the flange at ``x_block = κ_f μN / (κ_c m_t b_t)`` (eq. 28);
* the moment about the sensor, ``m = ρN + r μN`` (``ρ`` the lever of the
  normal force, at most half the peg's side; ``r`` the tip's distance from
  the sensor), drives the torque loop when it exceeds the torque dead-zone;
  the flange then tilts until the vision loop balances it,
  ``θ = κ_f m / (κ_c m_r b_r)``, which holds the tip ``r·θ`` back from the
  axis (the torque loop yields to the friction by rotating the peg's tip
  away from the hole).

The peg rests on the face at most ``x_rest = x_block + r θ`` from the axis
(friction at its limit) and at least ``r sin θ_N`` (friction relaxed once the
tip sticks, the tilt ``θ_N`` of the normal force's moment ``ρN`` alone); it
slides onto the chamfer (and in) when ``x_rest`` is below the lead-in (the
verdict uses the upper bound).

**On the chamfer** (:func:`chamfer_equilibrium`). The 45° surface turns the
vision loop's push into a centring force; friction blocks the slide only if
``μ ≥ tan 45° = 1`` (the normal reaction, yielded to by the force loop,
has no component along the chamfer); the contact force is the quasi-static
force along the chamfer's normal. The peg passes into the bore only with a tilt below
:func:`entry_tilt_limit` (the tilt it carries, plus what the torque loop adds on the chamfer).

**Against a wall** (:func:`wall_equilibrium`). Inside the hole, a flange
offset ``x_w`` from the axis presses the peg on a wall with
``N_w = F_qs(…, b_t, m_t, x_w, …)``; the friction ``μN_w`` stops the descent
(when the force loop sees it) within ``μ (b_t/b_n)(m_t/m_n) x_w`` of the
bottom.

Not modelled: the peg's tilt changing the lever arms, the two-point contact of a tilted peg inside the bore
(Whitney's wedging is judged only on the loop's goal tilt, :func:`predict`'s ``wedged``), the dynamics between the
equilibria (impact: :mod:`toolkit.analysis.contact_force`). The DART
simulation is the judge of these; ``analyses/contact_region.py`` compares the
region with it. Units: SI.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass, replace

import numpy as np
from scipy.linalg import expm
from scipy.spatial.transform import Rotation

from toolkit.errors import InputError
from toolkit.models.contact import PegInHole
from toolkit.models.geometry import angvec2r

from . import contact_force as cfm
from .friction import DEADZONE_FACTOR

SQRT2 = float(np.sqrt(2.0))


@dataclass(frozen=True)
class ContactGains:
    """The combined law's numbers in contact (SI units).

    Parameters
    ----------
    lam : float
        Gain λ [1/s] (eq. 10).
    kappa_c, kappa_f : float
        Σ κ of the cameras and κ of the force sensor [-].
    b_force : float
        Damping along the axis [N·s/m] (eq. 26; laterally ``b_force_lateral``).
    b_torque : float
        Damping about a lateral axis [N·m·s/rad] (eq. 26).
    dz_force, dz_torque : float
        Dead-zones of a lateral force component and of a torque component [N], [N·m] (§5.2).
    m_t, m_n, m_r : float
        Gains of the vision part ``M_v`` laterally, along the axis and about a
        lateral axis [-] (worst over the error box: the smallest ``m_t``,
        ``m_r``; the largest ``m_n``).
    mu : float
        Largest friction coefficient [-].
    k : float
        Largest contact stiffness [N/m].
    b_force_lateral : float or None
        Lateral damping [N·s/m] (None: ``b_force``).
    m_n_min : float or None
        Smallest vision gain along the axis over the box [-] (None: ``m_n``);
        the weakest push at the hole's entrance (:func:`entry_push`).
    dz_force_normal : float or None
        Dead-zone of the force component along the axis [N] (None: ``dz_force``); it holds the normal force
        on the face and the push at the entrance at least at its value (:func:`dead_zone_window`).
    """

    lam: float
    kappa_c: float
    kappa_f: float
    b_force: float
    b_torque: float
    dz_force: float
    dz_torque: float
    m_t: float
    m_n: float
    m_r: float
    mu: float
    k: float
    b_force_lateral: float | None = None
    m_n_min: float | None = None
    dz_force_normal: float | None = None

    @property
    def b_t(self) -> float:
        """Lateral damping [N·s/m]."""
        return self.b_force if self.b_force_lateral is None else self.b_force_lateral

    @property
    def dz_n(self) -> float:
        """Dead-zone of the force component along the axis [N]."""
        return self.dz_force if self.dz_force_normal is None else self.dz_force_normal


@dataclass(frozen=True)
class FaceEquilibrium:
    """Where the peg rests on the hole's top face (module docstring), SI units."""

    normal_force: float
    friction_force: float
    force_loop_blocks: bool
    x_block: float
    moment: float
    torque_loop_active: bool
    tilt: float
    x_rest: float
    x_rest_min: float
    lead_in: float
    slides_in: bool

    def as_dict(self) -> dict:
        d = asdict(self)
        return {"normal_force_N": d["normal_force"], "friction_force_N": d["friction_force"],
                "force_loop_blocks": d["force_loop_blocks"], "x_block_mm": d["x_block"] * 1e3,
                "moment_Nm": d["moment"], "torque_loop_active": d["torque_loop_active"],
                "tilt_deg": float(np.degrees(d["tilt"])), "x_rest_mm": d["x_rest"] * 1e3,
                "x_rest_min_mm": d["x_rest_min"] * 1e3,
                "lead_in_mm": d["lead_in"] * 1e3, "slides_in": d["slides_in"]}


def face_normal_force(g: ContactGains, wp: PegInHole, dead_zone: bool = True) -> float:
    """Quasi-static normal force on the top face [N]: the vision push ``m_n d`` against the force loop.

    ``F_qs(κ_c, κ_f, b_n, m_n, d, k, δ)`` (:func:`toolkit.analysis.contact_force.quasi_static_force`);
    with ``δ`` the axial dead-zone (:attr:`ContactGains.dz_n`: the force loop is silent below it, so the
    force rises to it); ``dead_zone=False`` leaves out that floor (the force of the damping law alone).
    """
    return cfm.quasi_static_force(g.kappa_c, g.kappa_f, g.b_force, g.m_n, wp.insertion_depth, g.k,
                                  g.dz_n if dead_zone else 0.0)


def face_moment(wp: PegInHole, normal_force: float, mu: float, lever: float | None = None) -> float:
    """Moment about the sensor of the peg resting on the top face, ``ρ N + r μ N`` [N·m].

    ``ρ`` the lever of the normal force (default ``D/√2``, a corner of the peg: the largest), ``r`` the tip's
    distance from the sensor (the friction's lever).
    """
    rho = wp.peg_side / SQRT2 if lever is None else float(lever)
    return float((rho + wp.tip_offset * mu) * normal_force)


def face_equilibrium(g: ContactGains, wp: PegInHole, lever: float | None = None) -> FaceEquilibrium:
    """The peg on the top face: normal force, blocking (eq. 28), tilt and rest offset.

    Parameters
    ----------
    g : ContactGains
    wp : PegInHole
    lever : float, optional
        Lever ``ρ`` of the normal force about the peg's axis [m]; default
        ``D/√2``, a corner of the peg (it lands tilted; the largest, the worst case).
    """
    rho = wp.peg_side / SQRT2 if lever is None else float(lever)
    r = wp.tip_offset
    N = face_normal_force(g, wp)
    Ft = g.mu * N
    blocks = bool(Ft > g.dz_force and g.kappa_f > 0)
    x_block = g.kappa_f * Ft / (g.kappa_c * g.m_t * g.b_t) if blocks else 0.0
    m = face_moment(wp, N, g.mu, lever)
    active = bool(m > g.dz_torque and g.kappa_f > 0)
    tilt = g.kappa_f * m / (g.kappa_c * g.m_r * g.b_torque) if active else 0.0
    x_rest = x_block + r * np.sin(tilt)
    mN = rho * N                      # the normal force's moment alone: friction relaxed at rest
    tilt_min = g.kappa_f * mN / (g.kappa_c * g.m_r * g.b_torque) if (mN > g.dz_torque and g.kappa_f > 0) else 0.0
    return FaceEquilibrium(float(N), float(Ft), blocks, float(x_block), float(m), active, float(tilt),
                           float(x_rest), float(r * np.sin(tilt_min)), wp.lead_in, bool(x_rest < wp.lead_in))


def entry_tilt_limit(wp: PegInHole) -> float:
    """Largest tilt of the peg with which it passes the hole's entrance [rad]: the smaller of two limits.

    * The chamfer: a peg tilted by θ has the two edges of its end ``D sin θ`` apart in height; beyond the
      chamfer's depth ``c`` the lower edge meets the wall below the chamfer while the upper one is still on
      the chamfer or the face: ``θ < asin(c / D)``.
    * The bore (:func:`bore_entry_tilt`): when the upper edge reaches the entrance's corner, the peg's width
      there is ``D / cos θ``; it passes only if that fits the hole's side ``D + clearance``:
      ``θ < acos(D / (D + clearance))`` (≈ sqrt(2·clearance / D), 4.7° for the default work piece). A
      tilt above it is a two-point contact between the corner and the opposite wall before the upper edge
      is in: the peg has to level first.
    """
    return float(min(chamfer_tilt_limit(wp), bore_entry_tilt(wp)))


def chamfer_tilt_limit(wp: PegInHole) -> float:
    """The chamfer's limit of :func:`entry_tilt_limit`, ``asin(c / D)`` [rad]."""
    return float(np.arcsin(min(1.0, wp.chamfer / wp.peg_side)))


def bore_entry_tilt(wp: PegInHole) -> float:
    """Largest tilt with which the peg's upper edge passes the entrance's corner into the bore [rad].

    In the plane of the tilt, a peg of side ``D`` tilted by θ whose upper edge is at the corner of one wall
    reaches across the hole's side ``W = D + clearance`` at the height of that corner: its end spans
    ``D cos θ`` and its far side, leaning out by ``tan θ`` over the ``D sin θ`` the lower edge is deeper,
    adds ``D sin²θ / cos θ``; in all ``D / cos θ``. It fits when ``D / cos θ ≤ W``:
    ``θ ≤ acos(D / W)``.
    """
    return float(np.arccos(wp.peg_side / (wp.peg_side + wp.clearance)))


def wedging_tilt(wp: PegInHole, mu: float) -> float:
    """Largest tilt of the peg entering the hole with which it cannot wedge [rad] (Whitney 1982).

    A peg of side ``d`` tilted by θ in a hole of side ``D = d + clearance``
    touches two opposite walls at the depth ``l(θ) = (D − d cos θ) / sin θ``;
    it can wedge (held by friction whatever the push) when that two-point
    contact comes before ``l = μ D``. The limit ``l(θ_w) = μ D`` is
    ``d cos θ + μ D sin θ = D``, so ``θ_w = φ − acos(D / R)`` with
    ``R = √(d² + (μD)²)``, ``φ = atan2(μD, d)`` (≈ clearance / (μ D) for a
    small clearance: 0.65° for the default work piece at μ = 0.3). When
    ``R ≤ D`` (a very small μ) the peg cannot wedge at any tilt: ``π/2``.
    """
    d = wp.peg_side
    D = d + wp.clearance
    if mu <= 0:
        return float(np.pi / 2)
    R = float(np.hypot(d, mu * D))
    if R <= D:                      # d cos θ + μD sin θ ≤ R < D for every θ: two-point contact always deeper than μD
        return float(np.pi / 2)
    return float(np.arctan2(mu * D, d) - np.arccos(D / R))


def chamfer_equilibrium(g: ContactGains, wp: PegInHole, entry_offset: float | None = None,
                        approach_tilt: float = 0.0) -> dict:
    """The peg's edge on the 45° chamfer: contact force, friction, the tilt it enters with [SI].

    The force along the chamfer's normal is the quasi-static force of the
    vision push ``m_n d / √2`` against the damping ``2/(1/b_n + 1/b_t)`` along
    that normal, at least where the first component crosses its dead-zone
    (``√2 min(δ_t, δ_n)`` along the normal). Friction blocks the slide down the chamfer iff ``μ ≥ 1``. The
    chamfer's reaction at the peg's edge ``p = (ρ, 0, r)`` (the tool pushes
    ``N (1, 0, 1)/√2`` outwards and down, friction ``μN (−1, 0, 1)/√2`` along
    its slide) gives the moment ``|m| = N |(r − ρ) − μ (r + ρ)| / √2`` about
    the sensor (it turns the tip towards the axis); above the torque
    dead-zone the torque loop tilts the peg towards ``θ_eq = κ_f m / (κ_c m_r b_r)``
    at the rate of the vision loop's rotation, ``θ(T) = θ_eq (1 − exp(−λ κ_c m_r T))``,
    during the time ``T = x_e / (λ κ_c m_n d)`` the peg takes to slide the
    offset ``x_e`` down the chamfer (default: the whole lead-in). It enters
    when the larger of ``θ(T)`` and the tilt held at the torque dead-zone's edge
    (:func:`threshold_tilt`), plus the tilt left from the approach
    (``approach_tilt`` [rad], :func:`landing`), is below the entry limit
    (:func:`entry_tilt_limit`: the chamfer's ``asin(c / D)`` and the bore's ``acos(D / (D + clearance))``). ``wedging_tilt_deg`` (:func:`wedging_tilt`, at μ) is compared with the loop's goal tilt (:func:`predict`), not with these: the
    tilt below which the peg cannot wedge once in the hole; this tilt estimate is an upper bound too loose
    to judge it (docs/contact.md: DART's tilts at the entrance).
    """
    d = wp.insertion_depth
    b_c = 2.0 / (1.0 / g.b_force + 1.0 / g.b_t)
    N = cfm.quasi_static_force(g.kappa_c, g.kappa_f, b_c, g.m_n, d / SQRT2, g.k,
                               SQRT2 * min(g.dz_force, g.dz_n))
    rho = 0.5 * wp.peg_side
    r = wp.tip_offset
    m = abs(N * ((r - rho) - g.mu * (r + rho)) / SQRT2)
    active = bool(m > g.dz_torque and g.kappa_f > 0)
    tilt_eq = g.kappa_f * m / (g.kappa_c * g.m_r * g.b_torque) if active else 0.0
    xe = wp.lead_in if entry_offset is None else float(min(entry_offset, wp.lead_in))
    T = xe / (g.lam * g.kappa_c * g.m_n * d)
    tilt = tilt_eq * (1.0 - np.exp(-g.lam * g.kappa_c * g.m_r * T))
    limit = entry_tilt_limit(wp)
    th = threshold_tilt(g)
    total = max(tilt, th) + abs(float(approach_tilt))
    return {"normal_force_N": float(N), "blocks": bool(g.mu >= 1.0), "moment_Nm": float(m),
            "torque_loop_active": active, "tilt_equilibrium_deg": float(np.degrees(tilt_eq)),
            "time_on_chamfer_s": float(T), "tilt_deg": float(np.degrees(tilt)),
            "threshold_tilt_deg": float(np.degrees(th)), "approach_tilt_deg": float(np.degrees(approach_tilt)),
            "entry_tilt_deg": float(np.degrees(total)), "entry_tilt_limit_deg": float(np.degrees(limit)),
            "wedging_tilt_deg": float(np.degrees(wedging_tilt(wp, g.mu))),
            "enters": bool(g.mu < 1.0 and total < limit)}


#: the entrance's push must exceed what the corner needs (:func:`entry_factor`) this many times
ENTRY_PUSH_SAFETY = 1.0
#: ``√(2/3)``: the friction's share along the seam of two 45° faces (the seam falls 35.3° from horizontal)
_SEAM = float(np.sqrt(2.0 / 3.0))


def entry_factor(mu: float) -> float:
    """Axial push per unanswered lateral force (each of the two lateral components) that slides the tip's
    corner off the chamfer's corner, ``2 (1 + μ√(2/3)) / (1 − 2μ√(2/3))`` [-] (∞ from μ = √(3/8) = 0.61).

    The corner rests on two 45° faces (inward normals ``(1, 0, −1)/√2`` and ``(0, 1, −1)/√2``, z into the
    hole); in contact with both it can only slide down their seam, ``s = (1, 1, 1)/√3``, friction ``μN``
    against ``s`` on each. The balance with the tool's push ``(−F_l, −F_l, P)`` at the slip's threshold gives
    ``F_l = N (1/√2 − 2μ/√3)`` and ``P = N (√2 + 2μ/√3)``. 4.88 at μ = 0.3.
    """
    den = 1.0 - 2.0 * _SEAM * mu
    if den <= 0.0:
        return float("inf")
    return float(2.0 * (1.0 + _SEAM * mu) / den)


def entry_mu_limit(q: float) -> float:
    """The largest μ with ``entry_factor(μ) ≤ q`` [-]: ``(q − 2) / (2√(2/3) (1 + q))``; 0 when even μ = 0 needs
    more (q < 2), √(3/8) for ``q = ∞``."""
    if not np.isfinite(q):
        return float(0.5 / _SEAM)
    return float(max(0.0, (q - 2.0) / (2.0 * _SEAM * (1.0 + q))))


def entry_push(g: ContactGains, wp: PegInHole) -> dict:
    """Whether the vision loop pushes the peg past the hole's entrance [SI].

    The vision's residual lateral push (the goal taught with noise, the calibration errors) presses the tip's
    corner into a corner of the chamfer, on two 45° faces, and the mount holds that lateral load unanswered up
    to ``F_lat = min(δ_t, δ_r / r)`` per component (below the force dead-zone, and below the torque dead-zone
    at the sensor, lever ``r`` = the tip's distance); the corner can only slide down the faces' seam. The push is at most the quasi-static axial force with
    the weakest vision gain, ``P = F_qs(κ_c, κ_f, b_n, m_n,min, d, k, δ_n)``, held at least at the axial
    dead-zone ``δ_n``. The corner slides off both faces into the bore when
    ``P ≥ ENTRY_PUSH_SAFETY · entry_factor(μ) · F_lat`` (:func:`entry_factor`, 4.88 at μ = 0.3); below it the peg rests on the chamfer's bottom edge, or creeps in while the dead-zone chatters
    (docs/contact.md, "The entrance").

    Returns
    -------
    dict
        ``push_N`` (P), ``unanswered_lateral_N`` (F_lat), ``needed_N`` (``entry_factor(μ) F_lat``), ``ratio``
        (P / needed) and ``enters``.
    """
    m_n = g.m_n if g.m_n_min is None else g.m_n_min
    N = cfm.quasi_static_force(g.kappa_c, g.kappa_f, g.b_force, m_n, wp.insertion_depth, g.k, g.dz_n)
    f_lat = min(g.dz_force, g.dz_torque / wp.tip_offset)
    need = entry_factor(g.mu) * f_lat if f_lat > 0 else 0.0
    ratio = N / need if need > 0 else float("inf")
    return {"push_N": float(N), "unanswered_lateral_N": float(f_lat), "needed_N": float(need),
            "ratio": float(ratio), "enters": bool(ratio >= ENTRY_PUSH_SAFETY)}


def _mu_star(N: float, P: float, factor: float) -> float:
    """The friction where the face's bound ``factor μ N`` meets the entrance's ``P / (S entry_factor(μ))`` [-]:
    the root in [0, √(3/8)) of ``A μ (1 + aμ) = P (1 − 2aμ)``, ``A = 2 factor N S``, ``a = √(2/3)``."""
    A, a = 2.0 * factor * N * ENTRY_PUSH_SAFETY, _SEAM
    if A <= 0:
        return float(0.5 / a)
    b = A + 2.0 * a * P
    return float((-b + np.sqrt(b * b + 4.0 * A * a * P)) / (2.0 * A * a))


def _free_forces(g: ContactGains, wp: PegInHole) -> tuple[float, float]:
    """The face's normal force at the largest vision gain and the entrance's push at the smallest, both of the
    damping law alone (no dead-zone floor): ``(N₀, P₀)`` [N]."""
    m_n = g.m_n if g.m_n_min is None else g.m_n_min
    P0 = cfm.quasi_static_force(g.kappa_c, g.kappa_f, g.b_force, m_n, wp.insertion_depth, g.k, 0.0)
    return face_normal_force(g, wp, dead_zone=False), P0


def dead_zone_window(g: ContactGains, wp: PegInHole, factor: float = DEADZONE_FACTOR, mu: float | None = None) -> dict:
    """The dead-zones with which the top face's friction and moment stay out of the loops and the peg passes
    the entrance [SI].

    With ``δ_t`` the lateral force dead-zone (``g.dz_force``), ``δ_n`` the axial one
    (:attr:`ContactGains.dz_n`) and ``δ_r`` the torque one (``g.dz_torque``), three conditions involve the
    friction μ:

    * the face's friction (eq. 28) must not drive the force loop: ``δ_t ≥ factor · μ N``, with ``N`` the
      face's normal force (:func:`face_normal_force`, the largest vision gain ``m_n``: ``N = max(N₀, δ_n)``
      while ``δ_n ≤ k d``, ``N₀`` the damping law's force alone);
    * the face's moment about the sensor, ``(ρ + r μ) N`` (the corner's lever ``ρ = D/√2``, the largest, and
      the friction's ``r``; :func:`face_equilibrium`), must not drive the torque loop: ``δ_r ≥ (ρ + r μ) N``.
      This is sufficient, not necessary: above it the torque loop tilts the peg on the face, which
      :func:`face_equilibrium` still lets slide in when the tilt is small;
    * the entrance (:func:`entry_push`): ``P ≥ S · E(μ) · min(δ_t, δ_r / r)`` (S = ENTRY_PUSH_SAFETY,
      ``E(μ) = 2 (1 + μ√(2/3)) / (1 − 2μ√(2/3))``, :func:`entry_factor`) with ``P`` the push at the weakest vision gain
      ``m_n,min``, ``P = max(P₀, δ_n)``.

    ``mu_limit`` is the largest μ for which the design's three dead-zones keep all three. The window is the
    lateral dead-zones that keep the face's friction and the entrance at friction μ, whatever the torque
    dead-zone (the unanswered lateral force taken as ``δ_t``, its upper bound): ``[factor μ N, P / (S E(μ))]``.
    It is empty above μ*, the root of ``factor μ N = P / (S E(μ))`` (:func:`_mu_star`); the dead-zone
    ``factor μ* N`` keeps both up to μ*, and the face's moment then needs ``δ_r ≥ (ρ + r μ*) N``
    (``torque_dead_zone_Nm``). With ``m_n,min ≤ m_n``, ``P / N`` is at most 1, reached when ``δ_n ≥ N₀``: the
    axial dead-zone ``δ_n = N₀`` (the smallest that does; it leaves the face's normal force and the impact
    bound at first contact unchanged) gives the widest window, μ* = 0.218 at factor 1.25 and S = 1 (below the
    work piece's μ = 0.3: no dead-zones of this law keep the face's friction and the corner's entrance there).
    With one threshold for the three force components see :func:`single_dead_zone`.

    Returns
    -------
    dict
        ``face_force_N`` (N at ``g``'s δ_n), ``push_N`` (P at ``g``'s δ_n), ``free_face_force_N`` (N₀),
        ``free_push_N`` (P₀), ``normal_dead_zone_N`` (the axial dead-zone with the widest window, N₀),
        ``mu_star`` (μ* at ``g``'s δ_n), ``dead_zone_N`` (the lateral dead-zone that keeps the face's friction
        and the entrance up to it), ``torque_dead_zone_Nm`` (the torque dead-zone that keeps the face's moment
        up to it), ``mu_star_best`` (μ* with δ_n ≥ N₀), ``floored`` (``g``'s δ_n holds the push:
        ``δ_n > P₀``), ``mu_limit`` (for ``g``'s δ_t, δ_n and δ_r: the smallest of ``δ_t / (factor N)``,
        ``(δ_r / N − ρ) / r`` and the μ with ``S E(μ) min(δ_t, δ_r / r) = P``, at least 0), ``limits``
        (its three terms: ``face_friction``, ``face_moment``, ``entrance``) and ``window_N`` (the lateral
        dead-zones of the window at friction ``mu``, default ``g.mu``; ``lo > hi`` when it is empty).
    """
    S, r, rho = ENTRY_PUSH_SAFETY, wp.tip_offset, wp.peg_side / SQRT2
    N0, P0 = _free_forces(g, wp)
    N, P = face_normal_force(g, wp), entry_push(g, wp)["push_N"]
    m = float(g.mu if mu is None else mu)
    out = {"face_force_N": float(N), "push_N": float(P), "free_face_force_N": float(N0), "free_push_N": float(P0),
           "normal_dead_zone_N": float(N0), "mu_limit": 0.0, "mu_star": 0.0, "dead_zone_N": 0.0,
           "torque_dead_zone_Nm": 0.0, "mu_star_best": _mu_star(1.0, 1.0, factor),
           "floored": bool(g.dz_n > P0), "mu": m, "window_N": [0.0, 0.0],
           "limits": {"face_friction": 0.0, "face_moment": 0.0, "entrance": 0.0}}
    if N <= 0 or P <= 0:
        return out
    mu_s = _mu_star(N, P, factor)
    dt, dr = float(g.dz_force), float(g.dz_torque)
    lat = min(dt, dr / r)
    lim = {"face_friction": dt / (factor * N), "face_moment": (dr / N - rho) / r,
           "entrance": entry_mu_limit(P / (S * lat)) if lat > 0 else 1.0}
    out.update({"mu_star": mu_s, "dead_zone_N": float(factor * mu_s * N),
                "torque_dead_zone_Nm": face_moment(wp, N, mu_s),
                "mu_limit": float(max(0.0, min(lim.values()))) if dt > 0 else 0.0,
                "limits": {k: float(v) for k, v in lim.items()},
                "window_N": [float(factor * m * N), float(P / (S * entry_factor(m)))]})
    return out


def single_dead_zone(g: ContactGains, wp: PegInHole, factor: float = DEADZONE_FACTOR, mu: float | None = None) -> dict:
    """One force dead-zone for the three components (the paper's single threshold) from the face's friction
    and the entrance [SI].

    With ``δ_n = δ_t = δ`` (and the unanswered lateral force ``δ``) the two force conditions of
    :func:`dead_zone_window` read ``δ ≥ factor μ N₀`` (while ``δ ≤ N₀``) and ``max(P₀, δ) ≥ S E(μ) δ``. A
    threshold above P₀ would hold the push at itself, which passes the entrance only if ``S E(μ) ≤ 1``, never
    (``E ≥ 2``): so ``δ ≤ P₀ / (S E(μ))``, and the two meet at μ*, the root of ``factor μ N₀ = P₀ / (S E(μ))``
    (:func:`_mu_star`), with ``δ* = factor μ* N₀``. The face's moment is the torque dead-zone's to keep
    (:func:`dead_zone_window`'s ``torque_dead_zone_Nm``).

    Returns
    -------
    dict
        ``dead_zone_N`` (δ*), ``mu_star`` (the friction up to which it keeps both), ``floored`` (False: kept for
        the callers), ``torque_dead_zone_Nm`` (the torque dead-zone that keeps the face's moment out of the
        torque loop up to ``mu_star``: ``(ρ + r μ*) N₀``) and ``entrance_limit_N``: the largest single threshold
        the entrance allows at friction ``mu`` (default ``g.mu``), ``P₀ / (S E(μ))``.
    """
    S = ENTRY_PUSH_SAFETY
    N0, P0 = _free_forces(g, wp)
    m = float(g.mu if mu is None else mu)
    hi = float(P0 / (S * entry_factor(m)))
    if N0 <= 0 or P0 <= 0:
        return {"dead_zone_N": 0.0, "mu_star": 0.0, "floored": False, "entrance_limit_N": hi, "torque_dead_zone_Nm": 0.0}
    mu_s = _mu_star(N0, P0, factor)
    dz = float(factor * mu_s * N0)
    return {"dead_zone_N": dz, "mu_star": mu_s, "floored": False, "entrance_limit_N": hi,
            "torque_dead_zone_Nm": face_moment(wp, max(N0, dz), mu_s)}


def mu_star_best(factor: float = DEADZONE_FACTOR) -> float:
    """The largest friction up to which some dead-zones of this law keep both the face's friction and the
    entrance (:func:`dead_zone_window` with ``P / N = 1``, an axial dead-zone at the face's force): 0.218 at
    factor 1.25 and S = 1 [-]."""
    return _mu_star(1.0, 1.0, factor)


def entrance_normal_dead_zone(mu: float, lateral: float) -> float:
    """The axial dead-zone of the ``entrance`` rule, ``S E(μ) δ_t`` [N]: the push that slides the tip's corner
    off the chamfer with the lateral dead-zone ``lateral`` left unanswered (∞ from μ = √(3/8))."""
    return float(ENTRY_PUSH_SAFETY * entry_factor(mu) * lateral)


def force_dead_zones(g: ContactGains, wp: PegInHole, floor: float = 0.0, factor: float = DEADZONE_FACTOR,
                     mu: float | None = None, max_normal: float = np.inf) -> dict:
    """The force dead-zones ``taskfn tune`` writes: lateral ``δ_t`` and axial ``δ_n`` [N], by the friction μ
    (default ``g.mu``, the design's largest) against the window of :func:`dead_zone_window`.

    * ``single`` (``μ ≤ μ*`` of :func:`single_dead_zone`, and the floored threshold still below the entrance's
      ``P₀ / (S E(μ))``): the paper's one threshold for the three components,
      ``δ_t = δ_n = max(factor μ* N₀, floor)``: it keeps the face's friction and the entrance up to μ*;
    * ``window`` (up to :func:`mu_star_best`): the axial dead-zone at the face's force, ``δ_n = N₀``, which
      gives the widest window, and ``δ_t = max(factor μ N₀, floor)``, the window's lower end (it keeps the
      entrance with the largest margin) when it is below the upper end ``N₀ / (S E(μ))``;
    * ``entrance`` (otherwise): at μ the window is empty for every design of this law, so no dead-zones keep
      the face's friction out of the force loop *and* pass the entrance. The entrance is kept, because every
      insertion passes it (a peg landing within the lead-in never slides on the face): ``δ_t = floor`` (the
      smallest lateral load left unanswered) and ``δ_n = S E(μ) δ_t``, the push the vision builds when the
      peg is held (the force loop is silent below ``δ_n``), at least the damping law's ``P₀``. The face
      then holds every peg that lands off the lead-in (eq. 28): the insertion region is the direct landings.
    * ``single-fallback`` (with a finite ``max_normal``, the force bound): the ``entrance`` rule's axial
      dead-zone is not below it, or infinite (from μ = √(3/8) the corner locks whatever the push): the one
      threshold of ``single``, floored, and ``enters`` False. Without ``max_normal`` the ``entrance`` rule is
      returned as it is (``δ_n = ∞`` from μ = √(3/8), ``enters`` False).

    ``floor`` is the noise's (3σ). The torque dead-zone is the caller's (``r δ_t`` keeps the unanswered
    lateral force at ``δ_t``).

    Returns
    -------
    dict
        ``rule``, ``dead_zone_N`` (δ_t), ``normal_dead_zone_N`` (δ_n), ``mu`` (the friction designed for),
        ``mu_star`` (single's μ*), ``mu_star_best``, ``window_N`` (at μ with ``δ_n = N₀``; ``lo > hi`` when
        empty), ``enters`` (the entrance holds at μ with these dead-zones) and, for ``single-fallback``,
        ``entrance_normal_N`` (the axial dead-zone the entrance would need).
    """
    S = ENTRY_PUSH_SAFETY
    m = float(g.mu if mu is None else mu)
    N0, P0 = _free_forces(g, wp)
    single = single_dead_zone(g, wp, factor, mu=m)
    best = mu_star_best(factor)
    E = entry_factor(m)
    lo, hi = factor * m * N0, (N0 / (S * E) if np.isfinite(E) else 0.0)
    out = {"mu": m, "mu_star": single["mu_star"], "mu_star_best": best, "window_N": [float(lo), float(hi)]}
    if m <= single["mu_star"] and max(single["dead_zone_N"], floor) <= single["entrance_limit_N"]:
        dz = max(single["dead_zone_N"], floor)
        rule, dt, dn = "single", dz, dz
    elif m <= best and max(lo, floor) <= hi:
        rule, dt, dn = "window", max(lo, floor), N0
    else:
        rule, dt = "entrance", floor
        dn = max(entrance_normal_dead_zone(m, dt) * (1.0 + 1e-9), P0)     # rounding: P = S E δ_t enters
        if np.isfinite(max_normal) and not dn < max_normal:
            rule, out["entrance_normal_N"] = "single-fallback", entrance_normal_dead_zone(m, dt)
            dt = dn = max(single["dead_zone_N"], floor)
    h = replace(g, dz_force=dt, dz_force_normal=dn, dz_torque=wp.tip_offset * dt, mu=m)
    return {**out, "rule": rule, "dead_zone_N": float(dt), "normal_dead_zone_N": float(dn),
            "enters": bool(rule != "single-fallback" and np.isfinite(dn) and entry_push(h, wp)["enters"])}


def threshold_tilt(g: ContactGains) -> float:
    """Tilt the torque loop can hold at its dead-zone's edge, ``κ_f δ_r / (κ_c m_r b_r)`` [rad].

    Contact moments hover near the torque dead-zone ``δ_r`` (the dead-zone is
    set just above them, noise and impacts cross it); each crossing passes the
    whole moment (§5.2), and the vision loop's rotation balances the torque
    loop's at this tilt. A peg held tilted beyond :func:`entry_tilt_limit`
    does not enter.
    """
    if g.kappa_f <= 0:
        return 0.0
    return float(g.kappa_f * g.dz_torque / (g.kappa_c * g.m_r * g.b_torque))


def wall_equilibrium(g: ContactGains, wp: PegInHole, offset: float | None = None) -> dict:
    """The peg against a wall of the hole: lateral force and where friction stops the descent [SI].

    ``offset`` is the flange's lateral offset from the hole's axis [m]
    (default: the lead-in, the largest with which the peg enters).
    """
    xw = wp.lead_in if offset is None else float(offset)
    Nw = cfm.quasi_static_force(g.kappa_c, g.kappa_f, g.b_t, g.m_t, xw, g.k, g.dz_force)
    sees = bool(g.mu * Nw > g.dz_n and g.kappa_f > 0)        # the friction is axial
    stall = g.kappa_f * g.mu * Nw / (g.kappa_c * g.m_n * g.b_force) if sees else 0.0
    return {"lateral_force_N": float(Nw), "friction_seen_by_force_loop": sees, "stall_above_bottom_mm": float(stall * 1e3),
            "stall_fraction_of_depth": float(stall / wp.insertion_depth)}


def tip_offset_error(x: np.ndarray, wp: PegInHole, fRp: np.ndarray | None = None) -> np.ndarray:
    """Tip position relative to its desired position for flange errors ``x`` (…, 6), in the hole's frame [m].

    ``q = Rpᵀ (t + (R(θu) − I) r)`` with ``r = Rp (0, 0, tip_offset)``; ``Rp`` (``fRp``, default ``I``)
    is the peg's axis in the sensor frame (the true normal, ``normal_tilt_*``), which is the hole's axis at
    the taught pose: one (3, 3) for every error, or one per row of ``x`` (n × 3 × 3 for ``x`` n × 6).
    """
    x = np.asarray(x, float)
    X = x.reshape(-1, 6)
    Rp = np.eye(3) if fRp is None else np.asarray(fRp, float)
    Rp = np.broadcast_to(Rp, (X.shape[0], 3, 3))
    r = Rp[:, :, 2] * wp.tip_offset                     # Rp (0, 0, tip_offset), per row
    R = Rotation.from_rotvec(X[:, 3:]).as_matrix()     # R(θu), the same map as toolkit.models.geometry.angvec2r
    q = np.einsum("nji,nj->ni", Rp, X[:, :3] + np.einsum("nij,nj->ni", R, r) - r)
    return q.reshape((*x.shape[:-1], 3))


def _body_step(P: np.ndarray, V: np.ndarray, dt: float) -> np.ndarray:
    """Poses ``P`` (n × 6, ``[t; θu]`` of ``e*Te``) moved for ``dt`` by constant body twists ``V`` (n × 6,
    ``[v; ω]``): the rotation exactly, the translation along the rotation of the step's middle (second order)."""
    R = Rotation.from_rotvec(P[:, 3:])
    Rm = R * Rotation.from_rotvec(V[:, 3:] * (0.5 * dt))
    return np.hstack([P[:, :3] + Rm.apply(V[:, :3] * dt), (R * Rotation.from_rotvec(V[:, 3:] * dt)).as_rotvec()])


def approach_paths(g: ContactGains, wp: PegInHole, X0: np.ndarray, Mv: np.ndarray | None = None, *,
                   task: Callable[[np.ndarray], np.ndarray] | None = None, fRps: list | None = None,
                   t_end: float | None = None, steps: int | None = None) -> list[dict]:
    """The approach in free space of several starts at once: where each tip reaches the top face's level [SI].

    The force loop is idle, so ``v_r = −λ κ_c ê_v`` (eq. 10 without the force term). Two models of the
    vision part:

    * ``task`` (poses ``P`` (n × 6) → ``ê_v`` (n × 6), e.g. :func:`toolkit.study.contact.vision_task`):
      the nonlinear image-space loop, the flange moved by the body twist ``v_r`` (the twist of the step's
      middle; the translation along the middle's rotation: second order); its path bends as the image-based
      law bends it, so the tilt and the offset at the face are the loop's own;
    * otherwise the loop linearised at the goal, ``x(t) = exp(−λ κ_c M_v t) x0`` (``Mv``, default ``I``).

    Parameters
    ----------
    g : ContactGains
        λ and κ_c set the rate ``λ κ_c``.
    wp : PegInHole
    X0 : (n, 6) array
        Initial flange errors ``[t; θu]`` [m, rad] in the desired flange frame (z < 0: above the goal).
    Mv : (6, 6) array, optional
        Vision part of the linearised loop (default ``I``; not used with ``task``).
    task : callable, optional
        The vision part's task function, poses (n × 6, SI) → ``ê_v`` (n × 6).
    fRps : list of (3, 3) arrays or None, optional
        Per start, the peg's axis in the sensor frame (:func:`tip_offset_error`; default ``I``).
    t_end : float, optional
        Horizon [s] (default ``8 / (λ κ_c)``).
    steps : int, optional
        Time steps, at least 2 (default 2000 linearised, 400 nonlinear).

    Returns
    -------
    list of dict
        Per start: ``reached`` (the tip reached the face's level within ``t_end``), ``t_s`` (the time it did;
        0 if it starts below it; ``t_end`` if not reached), ``offset_m`` (lateral tip offset then [m]), ``x``
        (the flange error then).
    """
    X0 = np.atleast_2d(np.asarray(X0, float))
    n = X0.shape[0]
    Rps = np.stack([np.eye(3) if f is None else np.asarray(f, float) for f in ([None] * n if fRps is None else fRps)])
    a = g.lam * g.kappa_c
    t_end = 8.0 / a if t_end is None else t_end
    steps = (400 if task is not None else 2000) if steps is None else int(steps)
    if steps < 2:
        raise InputError(f"approach_paths: steps must be ≥ 2, got {steps}")
    if not (np.isfinite(t_end) and t_end > 0):
        raise InputError(f"approach_paths: t_end must be a finite time > 0 [s], got {t_end}")
    dt = t_end / (steps - 1)
    d = wp.insertion_depth

    def tips(X):
        return tip_offset_error(X, wp, Rps)

    if task is None:
        E = expm(-a * (np.eye(6) if Mv is None else np.asarray(Mv, float)) * dt)

        def step(X):
            return X @ E.T
    else:
        def step(X):
            Xm = _body_step(X, -a * np.asarray(task(X), float), 0.5 * dt)
            return _body_step(X, -a * np.asarray(task(Xm), float), dt)
    X = X0.copy()
    q = tips(X)
    out: list = [None] * n
    for i in range(n):
        if -q[i, 2] <= d:
            out[i] = {"reached": True, "t_s": 0.0, "offset_m": float(np.hypot(q[i, 0], q[i, 1])), "x": X[i].copy()}
    for k in range(1, steps):
        if all(o is not None for o in out):
            break
        Xn = step(X)
        qn = tips(Xn)
        for i in range(n):
            if out[i] is None and -qn[i, 2] <= d:
                h0, h1 = -q[i, 2], -qn[i, 2]
                s = (h0 - d) / (h0 - h1) if h0 != h1 else 1.0
                qi = q[i] + s * (qn[i] - q[i])
                out[i] = {"reached": True, "t_s": float((k - 1 + s) * dt), "offset_m": float(np.hypot(qi[0], qi[1])),
                          "x": X[i] + s * (Xn[i] - X[i])}
        X, q = Xn, qn
    for i in range(n):
        if out[i] is None:
            out[i] = {"reached": False, "t_s": float(t_end), "offset_m": float(np.hypot(q[i, 0], q[i, 1])),
                      "x": X[i].copy()}
    return out


def landing(g: ContactGains, wp: PegInHole, x0: np.ndarray, Mv: np.ndarray | None = None, *,
            t_end: float | None = None, steps: int | None = None, fRp: np.ndarray | None = None,
            task: Callable[[np.ndarray], np.ndarray] | None = None) -> dict:
    """The approach in free space of one start: where the tip reaches the top face's level [SI].

    Parameters
    ----------
    g : ContactGains
    wp : PegInHole
    x0 : (6,) array
        Initial flange error ``[t; θu]`` [m, rad] (z < 0: above the goal).
    Mv : (6, 6) array, optional
        Vision part of the linearised loop (default ``I``; not used with ``task``).
    t_end, steps : optional
        Horizon [s] and time steps (:func:`approach_paths`).
    fRp : (3, 3) array, optional
        The peg's axis in the sensor frame (:func:`tip_offset_error`; default ``I``).
    task : callable, optional
        The vision part's task function: the nonlinear loop (:func:`approach_paths`).

    Returns
    -------
    dict
        ``reached``, ``t_s`` (time to reach the face; 0 if the tip starts below it),
        ``offset_m`` (lateral tip offset then), ``x`` (the flange error then).
    """
    return approach_paths(g, wp, np.asarray(x0, float)[None], Mv, task=task, fRps=[fRp], t_end=t_end,
                          steps=steps)[0]


def hole_tilt(x: np.ndarray, fRp: np.ndarray | None = None) -> tuple[float, np.ndarray]:
    """The peg's tilt from the hole's axis for the flange error ``x`` (``[t; θu]``), and its low side.

    The rotation in the hole's frame is ``R_h = Rpᵀ R(θu) Rp`` (``Rp`` = ``fRp``, the peg's axis in the
    sensor frame; :func:`flange_error` is the inverse map) and the peg's axis there is ``a = R_h e_z``.
    Returns the angle between the peg's axis and the hole's, ``acos(a_z)`` [rad], and the unit lateral
    direction, in the hole's frame, of the peg end's lowest side: the end is the plane normal to ``a``, whose
    steepest way down (deeper, +z) is ``e_z − a_z a``, laterally ``−a_z (a_x, a_y)``, so it is ``−(a_x, a_y)``
    normalised (zeros for an untilted peg). A yaw about the peg's own axis is not a tilt.
    """
    Rp = np.eye(3) if fRp is None else np.asarray(fRp, float)
    Rh = Rp.T @ np.asarray(angvec2r(np.asarray(x, float)[3:]), float) @ Rp
    low = -np.array([Rh[0, 2], Rh[1, 2]])
    n = float(np.hypot(low[0], low[1]))
    return float(np.arccos(np.clip(Rh[2, 2], -1.0, 1.0))), (low / n if n > 1e-15 else np.zeros(2))


def low_side_toward_axis(x: np.ndarray, wp: PegInHole, fRp: np.ndarray | None = None) -> float:
    """Cosine between the direction of the peg's lowest side and the direction from the tip to the hole's axis.

    For the flange error ``x`` (``[t; θu]``), the low side's direction is :func:`hole_tilt`'s.
    Positive: the low side hangs over the hole and the peg lands on the face's rim
    with it (the face cannot level it); negative: the low side lands on the face, whose reaction levels the
    peg. 0 for an untilted peg or a tip on the axis.
    """
    _, low = hole_tilt(x, fRp)
    q = tip_offset_error(np.asarray(x, float), wp, fRp)
    nq = float(np.hypot(q[0], q[1]))
    if nq < 1e-12 or not low.any():
        return 0.0
    return float(low @ (-q[:2]) / nq)


def initial_error(lateral: float, height: float, tilt: float, azimuth: float = 0.0) -> np.ndarray:
    """Error of a start ``lateral`` [m] off the axis, ``height`` [m] above the goal, tilted ``tilt`` [rad].

    In the hole's frame (z along the insertion axis, :func:`flange_error` turns it into the flange's
    frame). The tilt is about the lateral axis that moves the tip *away* from the
    axis (the worst sign); ``azimuth`` [rad] is the lateral direction.
    """
    u = np.array([np.cos(azimuth), np.sin(azimuth), 0.0])
    axis = np.cross(np.array([0.0, 0.0, 1.0]), u)          # rotating about it moves the tip along +u
    return np.concatenate([lateral * u + np.array([0.0, 0.0, -height]), tilt * axis])


def flange_error(x_h: np.ndarray, fRp: np.ndarray | None = None) -> np.ndarray:
    """A start error given in the hole's frame ``[t; θu]`` as the flange error in the desired flange frame.

    The insertion starts in front of the hole, on its axis (§5.2: "a pure translation along the insertion
    axis"), which is the peg's axis ``fRp`` in the sensor frame (the true normal, ``normal_tilt_*``), not
    the flange's z: both the offset and the rotation axis are turned by ``fRp``
    (``x_f = [Rp t; Rp θu]``, the rotation ``Rp R(θu) Rpᵀ`` about the flange's origin). The simulation's
    :func:`sims.scenarios.hole_displacement` is the same map when the sensor's frame is the flange's (no
    rotation in ``eTf``, the default); it also turns by the sensor's mounting rotation.
    """
    x = np.asarray(x_h, float)
    Rp = np.eye(3) if fRp is None else np.asarray(fRp, float)
    return np.concatenate([Rp @ x[:3], Rp @ x[3:]])


@dataclass(frozen=True)
class RegionPoint:
    """One initial error of the region grid and what the analysis says of it (SI)."""

    lateral: float
    height: float
    tilt: float
    landing_offset: float
    t_land: float
    route: str   # "direct" (lands on the chamfer), "face" (slides in from the face), "blocked" (rests on the face),
    #              "tilted" (reaches the chamfer but tilts beyond the entry limit), "unreached" (the approach does not
    #              reach the face within its horizon), "stalled" (too weak a push at
    #              the entrance, :func:`entry_push`)
    inserts: bool
    peak_force: float
    entry_tilt: float = 0.0   # tilt at the chamfer: contacts + torque dead-zone + what the approach left [rad]


def loop_goal(task: Callable[[np.ndarray], np.ndarray], steps: int = 6, h: float = 1e-7) -> np.ndarray:
    """Where the vision loop converges: the flange error ``x_g`` with ``ê_v(x_g) = 0`` [m, rad] (Newton from
    the desired pose, the Jacobian by central differences). 0 when the task vanishes at the desired pose; the
    goal taught with pixel noise moves it (:func:`toolkit.study.contact.vision_task`'s ``goal_task``)."""
    x = np.zeros((1, 6))
    for _ in range(steps):
        f = np.asarray(task(x), float)[0]
        if np.linalg.norm(f) < 1e-13:
            break
        E = np.eye(6) * h
        J = (np.asarray(task(x + E), float) - np.asarray(task(x - E), float)).T / (2 * h)
        x = x - np.linalg.solve(J, f)[None]
    return x[0]


def predict(g: ContactGains, wp: PegInHole, x0: np.ndarray, face: FaceEquilibrium, Mv: np.ndarray | None = None,
            t_r: float = 0.0, fRp: np.ndarray | None = None, task: Callable[[np.ndarray], np.ndarray] | None = None,
            land: dict | None = None) -> dict:
    """The analysis' verdict for one initial flange error ``x0 = [t; θu]`` [m, rad] (desired flange frame).

    ``fRp``: the peg's axis in the sensor frame (the true normal; default ``I``). ``task``: the vision part's
    task function for the nonlinear approach (:func:`approach_paths`; default: linearised with ``Mv``);
    ``land``: the approach's result when already computed.

    The tilt the peg carries into the chamfer: all of the approach's when it lands on the chamfer directly;
    from the face, the approach's when its low side hangs over the hole (:func:`low_side_toward_axis` > 0:
    it rests on the rim with it), none when its low side lands on the face (the face's reaction levels it).

    In the hole the vision loop holds the peg at the tilt of its own goal (:func:`loop_goal` of ``task``: the
    goal taught with pixel noise is tilted): above the wedging tilt (:func:`wedging_tilt`, Whitney) the
    two-point contact comes before the depth μD, where friction can hold the peg whatever the push
    (``wedged``).

    Returns ``route`` (``direct``, ``face``, ``blocked``, ``tilted``, ``stalled``, ``wedged``; ``unreached``
    when the approach does not reach the face within its horizon), ``inserts``,
    ``landing_offset_m``, ``t_land_s``, ``peak_force_N``, ``landing_tilt_deg``, ``low_side_toward_axis``,
    ``entry_tilt_deg`` (see :func:`insertion_region`) and ``goal_tilt_deg``.
    """
    if land is None:
        land = landing(g, wp, x0, Mv, fRp=fRp, task=task)
    if not land.get("reached", True):    # the approach does not reach the face in 8 time constants (or is lost)
        return {"route": "unreached", "inserts": False, "landing_offset_m": land["offset_m"], "t_land_s": land["t_s"],
                "peak_force_N": 0.0, "entry_tilt_deg": float("nan"),
                "landing_tilt_deg": float(np.degrees(hole_tilt(land["x"], fRp)[0])), "low_side_toward_axis": 0.0}
    v_a = g.lam * g.kappa_c * g.m_n * wp.insertion_depth
    f_imp = face_normal_force(g, wp) + g.k * v_a * t_r
    pushes = entry_push(g, wp)["enters"]
    tilt0 = hole_tilt(land["x"], fRp)[0]                     # the approach's tilt left at the face
    toward = low_side_toward_axis(land["x"], wp, fRp)
    if land["offset_m"] < wp.lead_in:
        ch = chamfer_equilibrium(g, wp, land["offset_m"], tilt0)
        route = "tilted" if not ch["enters"] else "direct" if pushes else "stalled"
        peak = max(ch["normal_force_N"], f_imp)
    else:
        ch = chamfer_equilibrium(g, wp, None, tilt0 if toward > 0 else 0.0)
        route = ("blocked" if not face.slides_in else "tilted" if not ch["enters"] else
                 "face" if pushes else "stalled")
        peak = max(face.normal_force, ch["normal_force_N"], f_imp)
    goal_tilt = hole_tilt(loop_goal(task), fRp)[0] if task is not None else 0.0
    if route in ("direct", "face") and goal_tilt > wedging_tilt(wp, g.mu):
        route = "wedged"
    return {"route": route, "inserts": route in ("direct", "face"), "landing_offset_m": land["offset_m"],
            "t_land_s": land["t_s"], "peak_force_N": float(peak), "entry_tilt_deg": ch["entry_tilt_deg"],
            "landing_tilt_deg": float(np.degrees(tilt0)), "low_side_toward_axis": toward,
            "goal_tilt_deg": float(np.degrees(goal_tilt))}


def _start_frames(lateral: float, height: float, tilt: float, normal_tilt: float) -> list:
    """The start's flange errors and peg axes for each sign of the normal's tilt (:func:`region_point`)."""
    x0 = initial_error(lateral, height, tilt)
    out = []
    for sgn in ((1.0, -1.0) if normal_tilt else (0.0,)):
        fRp = np.asarray(angvec2r(np.array([0.0, sgn * normal_tilt, 0.0])), float)
        out.append((flange_error(x0, fRp), fRp))
    return out


def _region_point(lateral, height, tilt, ps) -> RegionPoint:
    """The worse of a start's predictions (one per sign of the normal's tilt): one that does not insert, else
    the larger peak force, else the larger landing offset; the peak force is the larger of the signs'."""
    p = max(ps, key=lambda q: (not q["inserts"], q["peak_force_N"], q["landing_offset_m"]))
    peak = max(q["peak_force_N"] for q in ps)       # the peak force of either sign
    return RegionPoint(float(lateral), float(height), float(tilt), p["landing_offset_m"], p["t_land_s"], p["route"],
                       p["inserts"], float(peak), float(np.radians(p["entry_tilt_deg"])))


def region_point(g: ContactGains, wp: PegInHole, lateral: float, height: float, tilt: float,
                 face: FaceEquilibrium, Mv: np.ndarray | None = None, t_r: float = 0.0,
                 normal_tilt: float = 0.0, task: Callable[[np.ndarray], np.ndarray] | None = None) -> RegionPoint:
    """The analysis' verdict for one start of the grid (see :func:`insertion_region`).

    ``normal_tilt`` [rad]: the largest tilt of the peg's axis in the sensor frame (the true normal); the
    start is on the hole's axis (:func:`flange_error`) and the worse of the two signs is kept. ``task``: the
    vision part's task function for the nonlinear approach (:func:`approach_paths`).
    """
    ps = [predict(g, wp, x0, face, Mv, t_r, fRp=fRp, task=task)
          for x0, fRp in _start_frames(lateral, height, tilt, normal_tilt)]
    return _region_point(lateral, height, tilt, ps)


def insertion_region(g: ContactGains, wp: PegInHole, laterals: np.ndarray, heights: np.ndarray,
                     tilts: np.ndarray, Mv: np.ndarray | None = None, t_r: float = 0.0,
                     normal_tilt: float = 0.0, task: Callable[[np.ndarray], np.ndarray] | None = None) -> dict:
    """The set of initial errors from which the design inserts, on a grid [SI].

    A start inserts when its approach lands within the lead-in (``direct``)
    or when the peg resting on the face slides in (``face``,
    :func:`face_equilibrium`), and it then enters from the chamfer with a
    tilt below the entry limit (:func:`chamfer_equilibrium`, :func:`entry_tilt_limit`) and a push that
    beats the entrance's friction (:func:`entry_push`); otherwise it is
    ``blocked`` on the face, ``tilted`` at the chamfer or ``stalled`` at the
    entrance.

    Parameters
    ----------
    laterals, heights, tilts : 1-D arrays
        Lateral offsets [m], heights of the start above the goal [m] and tilts [rad].
    Mv : (6, 6) array, optional
        Vision part for the linearised approach (default ``I``).
    t_r : float
        Reaction time of the force loop [s] (impact term of the peak force).
    normal_tilt : float
        Largest tilt of the peg's axis in the sensor frame over the error box [rad]
        (``normal_tilt_*``; the worst sign at each start).
    task : callable, optional
        The vision part's task function (poses → ``ê_v``) for the nonlinear approach
        (:func:`approach_paths`); all the grid's starts are integrated together.

    Returns
    -------
    dict
        ``points`` (list of :class:`RegionPoint`), ``inserts`` (bool array
        lateral × height × tilt), ``face`` (:class:`FaceEquilibrium`),
        ``chamfer`` and ``wall`` (dicts), ``lead_in_m``.
    """
    face = face_equilibrium(g, wp)
    ch = chamfer_equilibrium(g, wp)
    starts = [(a, h, t) for a in laterals for h in heights for t in tilts]
    frames = [_start_frames(a, h, t, normal_tilt) for a, h, t in starts]
    flat = [xf for fr in frames for xf in fr]
    lands = approach_paths(g, wp, np.array([x for x, _ in flat]), Mv, task=task, fRps=[f for _, f in flat])
    pts, k = [], 0
    for (a, h, t), fr in zip(starts, frames):
        ps = [predict(g, wp, x0, face, Mv, t_r, fRp=fRp, land=lands[k + j]) for j, (x0, fRp) in enumerate(fr)]
        k += len(fr)
        pts.append(_region_point(a, h, t, ps))
    ins = np.array([p.inserts for p in pts]).reshape(len(laterals), len(heights), len(tilts))
    return {"points": pts, "inserts": ins, "face": face, "chamfer": ch, "wall": wall_equilibrium(g, wp),
            "entry": entry_push(g, wp), "lead_in_m": wp.lead_in}


def envelope_verdict(region: dict, f_max: float) -> dict:
    """Whether every grid point of a region inserts with a peak force below ``f_max`` (a verdict dict).

    Its kind is ``claim``: what the design claims of the contact phase, judged by ``taskfn contact`` (exit 1
    when it does not hold) and by the simulation (``taskfn simulate``'s "insertion region"), not one of the
    stability and force conditions that make ``taskfn check`` fail.
    """
    pts = region["points"]
    bad = [p for p in pts if not p.inserts]
    peak = max((p.peak_force for p in pts), default=0.0)
    worst = max(bad, key=lambda p: p.landing_offset) if bad else None
    count = f"{len(pts) - len(bad)}/{len(pts)} starts insert"
    force = f"peak force {peak:.3g} N ({'≤' if peak <= f_max else '>'} F_max {f_max:.3g} N)"
    note = f"{force}; {count}" if peak > f_max and not bad else f"{count}; {force}"
    if worst is not None:
        face, ch, e = region["face"], region["chamfer"], region["entry"]
        why = {"blocked": f"on the face the peg rests {face.x_rest * 1e3:.1f} mm off (lead-in "
                          f"{region['lead_in_m'] * 1e3:.2f} mm)",
               "tilted": f"tilted {np.degrees(worst.entry_tilt):.1f}° at the chamfer (contacts, torque dead-zone "
                         f"and the approach's tilt; entry limit {ch['entry_tilt_limit_deg']:.1f}°)",
               "unreached": "the approach does not reach the top face within 8 time constants",
               "stalled": f"push {e['push_N']:.3g} N < {ENTRY_PUSH_SAFETY:g} × {e['needed_N']:.3g} N, what the "
                          "chamfer's corner needs at the entrance",
               "wedged": "the loop's goal is tilted beyond the wedging tilt (Whitney)"}[worst.route]
        note += (f"; {worst.route}, e.g. from {worst.lateral * 1e3:.0f} mm lateral, {worst.height * 1e3:.0f} mm "
                 f"above, {np.degrees(worst.tilt):.0f}° (lands {worst.landing_offset * 1e3:.1f} mm off): {why}")
    return {"condition": "every start of the approach envelope inserts (direct or sliding from the face) "
                         "with the peak contact force ≤ F_max",
            "holds": bool(not bad and peak <= f_max), "value": float(len(pts) - len(bad)), "bound": float(len(pts)),
            "margin": float(-len(bad)), "unit": "starts", "kind": "claim", "note": note,
            "peak_force_N": float(peak), "force_margin_N": float(f_max - peak)}
