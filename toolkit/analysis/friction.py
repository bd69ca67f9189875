"""Friction, blocking and the force dead-zone (eq. 28, §5.2).

Convention (one for the whole toolkit): **velocity = force / damping**.
The force task is ``ê_f = Ŵ_f⁻¹ B⁻¹ τ`` (``C = B⁻¹``, eq. 26), so the
velocity the force loop commands along a direction with damping ``b`` is
``λ κ_f |τ| / b``. The paper's eq. (28) writes ``|v_vision| > |v_force| =
B|τ|``; that ``B`` is the *admittance* ``B⁻¹`` of eq. (26) — we use
``B⁻¹|τ|`` throughout.

Sliding on the surface with friction coefficient μ under a normal force
``F_n``, the sensor sees a tangential force ``μ F_n`` opposing the motion,
and the force loop commands ``v_force = λ κ_f μ F_n / b_t`` against the
vision loop's ``v_vision = λ κ_v m_v |x_t|`` (``m_v`` the smallest gain of
the vision part along the tangent, ``λ_min(sym M_v)`` over the samples).
The robot blocks when ``v_vision ≤ v_force`` (eq. 28), leaving the static
tangential error

    x_block = κ_f μ F_n / (κ_v m_v b_t)        [m]

(independent of λ). A dead-zone ``δ ≥ μ F_n`` on the tangential force
components (the force loop commands nothing below it, §5.2) removes the
blocking; the price is that contact forces up to ``δ`` per axis are no
longer corrected (residual force ``δ``, residual normal penetration
``δ / k_min``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: default safety factor of the dead-zone over the largest friction force
DEADZONE_FACTOR = 1.25
#: the dead-zone must also exceed this many noise standard deviations
NOISE_SIGMAS = 3.0


def blocking_error(mu: float | np.ndarray, normal_force: float | np.ndarray, b_t: float, kappa_f: float,
                   kappa_v: float, m_v: float, dead_zone: float | np.ndarray = 0.0) -> np.ndarray:
    """Static tangential positioning error left by friction [m] (eq. 28).

    Zero when the dead-zone exceeds the friction force ``μ F_n`` (the force
    loop then ignores it); otherwise ``κ_f μ F_n / (κ_v m_v b_t)``.

    Parameters
    ----------
    mu : friction coefficient [-]
    normal_force : F_n [N]
    b_t : tangential damping [N·s/m]
    kappa_f, kappa_v : weights of the force and vision tasks
    m_v : gain of the vision part along the tangent (λ_min(sym M_v)) [-]
    dead_zone : force threshold δ [N]
    """
    f = np.asarray(mu, float) * np.asarray(normal_force, float)
    x = kappa_f * f / (kappa_v * m_v * b_t)
    return np.where(f > np.asarray(dead_zone, float), x, 0.0)


def smallest_dead_zone(mu_max: float, normal_force: float, noise_sigma: float = 0.0,
                       factor: float = DEADZONE_FACTOR) -> dict:
    """Smallest force dead-zone removing the blocking, with its bound and margin [N].

    ``δ = max(factor · μ_max F_n, NOISE_SIGMAS · σ_noise)``; the bound it
    satisfies is ``δ ≥ μ_max F_n``.
    """
    bound = mu_max * normal_force
    value = max(factor * bound, NOISE_SIGMAS * noise_sigma)
    return {"value": float(value), "bound": float(bound), "margin": float(value - bound)}


@dataclass(frozen=True)
class FrictionStudy:
    """Numbers of the friction / dead-zone trade-off for one force sensor (SI units)."""

    sensor: str
    mu_range: tuple
    normal_force: float
    b_t: float
    kappa_f: float
    kappa_v: float
    m_v: float
    px_per_m: float
    k_min: float
    error_without_dead_zone_m: float
    dead_zone_N: float
    dead_zone_bound_N: float
    residual_force_N: float
    residual_penetration_m: float

    def as_dict(self) -> dict:
        return {
            "sensor": self.sensor, "friction": list(self.mu_range), "normal_force_N": self.normal_force,
            "tangential_damping_Ns_per_m": self.b_t, "kappa_force": self.kappa_f, "kappa_vision": self.kappa_v,
            "vision_gain_along_tangent": self.m_v,
            "static_error_without_dead_zone_mm": self.error_without_dead_zone_m * 1e3,
            "static_error_without_dead_zone_px": self.error_without_dead_zone_m * self.px_per_m,
            "dead_zone_N": self.dead_zone_N, "dead_zone_bound_N": self.dead_zone_bound_N,
            "dead_zone_margin_N": self.dead_zone_N - self.dead_zone_bound_N,
            "residual_force_N": self.residual_force_N, "residual_penetration_mm": self.residual_penetration_m * 1e3,
        }


def study(sensor: str, mu_range, normal_force: float, b_t: float, kappa_f: float, kappa_v: float, m_v: float,
          px_per_m: float, k_min: float, noise_sigma: float = 0.0, factor: float = DEADZONE_FACTOR) -> FrictionStudy:
    """The friction study of one sensor: blocking error, dead-zone, residual force."""
    mu_max = float(max(mu_range))
    x0 = float(blocking_error(mu_max, normal_force, b_t, kappa_f, kappa_v, m_v))
    dz = smallest_dead_zone(mu_max, normal_force, noise_sigma, factor)
    return FrictionStudy(sensor, tuple(float(m) for m in mu_range), float(normal_force), float(b_t), float(kappa_f),
                         float(kappa_v), float(m_v), float(px_per_m), float(k_min), x0, dz["value"], dz["bound"],
                         dz["value"], dz["value"] / k_min)


def tradeoff_curve(fs: FrictionStudy, dead_zones: np.ndarray, mus: np.ndarray) -> dict:
    """Static error [mm] (per μ) and residual force [N] as functions of the dead-zone [N]."""
    dz = np.asarray(dead_zones, float)
    err = np.array([blocking_error(m, fs.normal_force, fs.b_t, fs.kappa_f, fs.kappa_v, fs.m_v, dz) for m in mus]) * 1e3
    return {"dead_zone_N": dz, "mu": np.asarray(mus, float), "static_error_mm": err, "residual_force_N": dz.copy()}
