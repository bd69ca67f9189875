"""Contact-force bounds of the combined vision + force law (§5.2, eq. 10, 26).

Stability (``toolkit.analysis.sampled``) is not enough for a contact task: the design
must also bound the force the robot exerts. Along the contact normal ``n``
the paper's law, with the velocity = force / damping convention (eq. 26,
``ê_f = B⁻¹ τ``), is

    v_n = −λ (κ_c ê_c,n + κ_f τ_n / b)                          (eq. 10, 26)

where ``κ_c = Σ κ_camera`` and ``ê_c,n = m_n · x_n`` is the vision task's
residual along ``n`` (``m_n = nᵀ M_v n``, ``M_v = Σ κ_i M_i / κ_c`` the
vision part, worst over the samples), ``x_n`` the distance from the pose
to the *vision goal* along ``n``.

**Quasi-static force.** The vision goal lies ``δ`` beyond the true contact
surface (calibration-induced positioning error). With the point contact
``τ_n = k p`` (penetration p), equilibrium ``v_n = 0`` gives
``κ_c m_n (δ − p) = κ_f k p / b``, i.e.

    F_qs = κ_c m_n δ / (κ_c m_n / k + κ_f / b)      ≤ (κ_c/κ_f)·b·m_n·δ   [N]

(the springs ``k`` of the contact and ``κ_f/(κ_c m_n b)`` of the law in
series). With the §5.2 dead-zone δ_dz (the force loop commands nothing
below it) the force can also rest anywhere up to ``min(k δ, δ_dz)``; hence
``F_qs = max(above, min(kδ, δ_dz))``. ``F_qs ≤ F_max`` is the linear
constraint on the weights

    κ_f / κ_c ≥ r_min = m_n b (δ − F_max/k) / F_max                 [-]

(:func:`min_force_ratio`; also ``δ_dz ≤ F_max``).

**Impact.** Far from the goal the vision loop approaches the surface at
``v_a = λ κ_c m_n e_a`` (``e_a`` the vision residual along ``n`` at first
contact, bounded by the initial error). The force loop cannot react before
``t_r = (1 + d) T_f + τ_r`` (one force period to see the contact, ``d``
ticks of computation delay, the robot's first-order lag); during ``t_r`` the
tool keeps moving into the compliant mount (stiffness ``k_max``):

    F_imp = F_qs(e_a) + k_max · v_a · t_r                                 [N]

(the quasi-static force the residual ``e_a`` would hold, plus the overshoot
of the reaction time; tested against a discrete-time simulation of the
1-D multi-rate contact loop with the robot lag, ``tests/analysis/test_contact_force.py``).
Requiring ``F_imp ≤ F_max`` bounds the gain of contact tasks:

    λ ≤ λ_imp = (F_max − F_qs(e_a)) / (k_max κ_c m_n e_a t_r)          [1/s]

(:func:`max_gain_impact`). Units: SI (N, m, s, N·s/m).
"""

from __future__ import annotations

import numpy as np


def reaction_time(force_period: float, robot_lag: float, delay_steps: int = 0) -> float:
    """``t_r = (1 + d)·T_f + τ_r`` [s]: time before the force loop's correction moves the robot."""
    return (1 + int(delay_steps)) * float(force_period) + float(robot_lag)


def normal_gain(Mv: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """``m_n = nᵀ M_v n`` per sample (translation block; ``Mv`` (N, 6, 6) or (6, 6)) [-]."""
    n = np.asarray(normal, float)
    n = n / np.linalg.norm(n)
    return np.einsum("i,...ij,j->...", n, np.asarray(Mv, float)[..., :3, :3], n)


def quasi_static_force(kappa_c: float, kappa_f: float, b: float, m_n: float, delta: float, k: float,
                       dead_zone: float = 0.0) -> float:
    """Equilibrium contact force ``F_qs`` [N] (module docstring).

    Parameters
    ----------
    kappa_c, kappa_f : vision and force weights [-]
    b : damping along the normal [N·s/m]
    m_n : vision gain along the normal [-]
    delta : distance of the vision goal beyond the contact surface [m]
    k : contact (mount) stiffness [N/m]
    dead_zone : force dead-zone [N]
    """
    if delta <= 0:
        return 0.0
    if kappa_f <= 0:
        return float(k * delta)
    f = kappa_c * m_n * delta / (kappa_c * m_n / k + kappa_f / b)
    return float(max(f, min(k * delta, dead_zone)))


def min_force_ratio(b: float, m_n: float, delta: float, k: float, f_max: float) -> float:
    """Smallest ``κ_f / κ_c`` with ``F_qs ≤ F_max`` (dead-zone aside) [-]."""
    return float(max(0.0, m_n * b * (delta - f_max / k) / f_max))


def max_damping(kappa_c: float, kappa_f: float, m_n: float, delta: float, k: float, f_max: float) -> float:
    """Largest ``b`` with ``F_qs ≤ F_max`` [N·s/m] (∞ when ``kδ ≤ F_max``)."""
    if delta - f_max / k <= 0:
        return float("inf")
    return float(kappa_f * f_max / (kappa_c * m_n * (delta - f_max / k)))


def impact_force(lam: float, kappa_c: float, kappa_f: float, b: float, m_n: float, e_a: float, k: float,
                 t_r: float, dead_zone: float = 0.0) -> float:
    """``F_imp = F_qs(e_a) + k·v_a·t_r`` with ``v_a = λ κ_c m_n e_a`` [N]."""
    return quasi_static_force(kappa_c, kappa_f, b, m_n, e_a, k, dead_zone) + k * lam * kappa_c * m_n * e_a * t_r


def max_gain_impact(kappa_c: float, kappa_f: float, b: float, m_n: float, e_a: float, k: float, t_r: float,
                    f_max: float, dead_zone: float = 0.0) -> float:
    """Largest λ with ``F_imp ≤ F_max`` [1/s] (0 when ``F_qs(e_a)`` alone exceeds it)."""
    f0 = quasi_static_force(kappa_c, kappa_f, b, m_n, e_a, k, dead_zone)
    den = k * kappa_c * m_n * e_a * t_r
    return float(max(0.0, f_max - f0) / den) if den > 0 else float("inf")


def simulate_1d(lam: float, kappa_c: float, kappa_f: float, b: float, m_n: float, goal: float, k: float,
                force_period: float, vision_period: float, robot_lag: float, p0: float, t_end: float,
                dead_zone: float = 0.0, delay_steps: int = 0, substeps: int = 20) -> dict:
    """The 1-D contact loop in discrete time (an independent check of the formulas).

    Position ``p`` along the normal (surface at 0, contact force ``k·max(p, 0)``),
    vision goal at ``goal``; the vision residual ``m_n (p − goal)`` is sampled
    every ``vision_period`` and held, the force every ``force_period``; the
    command ``u = −λ(κ_c h_c + κ_f dz(τ)/b)`` is held over the force tick
    (used ``delay_steps`` ticks later) and the robot follows ``τ_r v̇ = u − v``
    (integrated with ``substeps`` Euler steps per tick). Returns the force
    history [N] and the time [s].
    """
    n_tick = round(t_end / force_period)
    per_v = max(1, round(vision_period / force_period))
    h = force_period / substeps
    p, v = float(p0), 0.0
    hc = 0.0
    queue = [0.0] * (delay_steps + 1)
    F = np.zeros(n_tick * substeps + 1)
    F[0] = k * max(p, 0.0)
    i = 1
    for t in range(n_tick):
        if t % per_v == 0:
            hc = m_n * (p - goal)
        tau = k * max(p, 0.0)
        tau = tau if tau > dead_zone else 0.0
        queue.append(-lam * (kappa_c * hc + kappa_f * tau / b))
        u = queue.pop(0)
        for _ in range(substeps):
            if robot_lag > 0:
                v += h * (u - v) / robot_lag
            else:
                v = u
            p += h * v
            F[i] = k * max(p, 0.0)
            i += 1
    return {"t_s": np.arange(F.size) * h, "force_N": F}
