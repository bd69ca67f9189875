"""The paper's control law in numbers (eq. 5, 6, 10, 11, 26, 28).

What a real controller computes each tick, from measured signals and the
*estimated* model only: per camera ``ê_i = Ŵ_i⁻¹ L̂_i⁺ (ŝ_i − ŝ_i*)``, for a
force sensor ``ê_f = Ŵ_f⁻¹ B⁻¹ dz(τ − τ*)`` (``C = B⁻¹``, eq. 26, with the
dead-zone of §5.2), and ``v_r = −λ Σ κ_i ê_i`` (eq. 10-11). The constant
matrices are precomputed once (:class:`CameraLaw`, :class:`ForceLaw`), so
the per-tick work is one small matrix-vector product per sensor.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from toolkit.models.features import stacked_interaction_matrix
from toolkit.models.geometry import inv_transform, twist_transform


def dead_zone(tau: np.ndarray, threshold: np.ndarray) -> np.ndarray:
    """Component-wise dead-zone: 0 where ``|τ_k| ≤ threshold_k``, else ``τ_k``.

    The paper (§5.2): "if the force (in any direction) is smaller than a
    predetermined limit value, then the velocity commanded by the force loop
    is zero". Components above the threshold pass unchanged (no offset), so
    the loop is the plain damping law outside the dead-zone.
    """
    tau = np.asarray(tau, float)
    return np.where(np.abs(tau) > np.asarray(threshold, float), tau, 0.0)


@dataclass(frozen=True, eq=False)
class CameraLaw:
    """Precomputed camera task ``ê = C (ŝ − ŝ*)`` with ``C = Ŵ⁻¹ L̂*⁺``.

    Build it with :meth:`from_desired` from the *measured* desired features
    (teaching by showing), the estimated depths and the estimated hand-eye.
    """

    C: np.ndarray          # 6 × 2p
    s_star: np.ndarray     # 2p, measured desired features (normalized)

    @classmethod
    def from_desired(cls, s_star: np.ndarray, z_star: np.ndarray, eTc_hat: np.ndarray) -> CameraLaw:
        """``C = Ŵ⁻¹ L(ŝ*, ẑ*)⁺`` (eq. 5 block, 16-17).

        Parameters
        ----------
        s_star : (2p,) measured desired normalized features ``[x1 y1 …]``
        z_star : (p,) estimated desired depths [m]
        eTc_hat : (4, 4) estimated camera pose in the end-effector frame
        """
        s_star = np.asarray(s_star, float).reshape(-1)
        L = stacked_interaction_matrix(s_star[0::2], s_star[1::2], np.asarray(z_star, float))
        W_hat_inv = twist_transform(inv_transform(np.asarray(eTc_hat, float)))
        return cls(W_hat_inv @ np.linalg.pinv(L), s_star)

    def task(self, s: np.ndarray) -> np.ndarray:
        """``ê_i`` (6,) in the end-effector frame, ``[v; ω]`` units m, rad."""
        return self.C @ (np.asarray(s, float).reshape(-1) - self.s_star)


@dataclass(frozen=True, eq=False)
class ForceLaw:
    """Precomputed force task ``ê_f = Ŵ_f⁻¹ B⁻¹ dz(τ − τ*)`` (eq. 26, §5.2).

    ``τ`` is the wrench ``[f; t]`` the tool exerts on the environment, in
    the sensor frame; ``ê_f`` is a twist [m/s, rad/s] in the end-effector
    frame (velocity = force / damping).
    """

    C: np.ndarray          # 6 × 6 = Ŵ_f⁻¹ B⁻¹
    threshold: np.ndarray  # (6,) dead-zone [N, N·m]
    tau_star: np.ndarray   # (6,) desired wrench

    @classmethod
    def from_design(cls, damping: np.ndarray, dead_zone_: np.ndarray, eTf_hat: np.ndarray,
                    tau_star: np.ndarray | None = None) -> ForceLaw:
        W_hat_inv = twist_transform(inv_transform(np.asarray(eTf_hat, float)))
        C = W_hat_inv @ np.diag(1.0 / np.asarray(damping, float))
        ts = np.zeros(6) if tau_star is None else np.asarray(tau_star, float)
        return cls(C, np.asarray(dead_zone_, float), ts)

    def task(self, tau: np.ndarray) -> np.ndarray:
        return self.C @ dead_zone(np.asarray(tau, float) - self.tau_star, self.threshold)


def combined_velocity(weights: dict[str, float], tasks: dict[str, np.ndarray], gain: float) -> np.ndarray:
    """``v_r = −λ Σ κ_i ê_i`` (eq. 10-11); sensors missing from ``tasks`` count 0."""
    v = np.zeros(6)
    for name, k in weights.items():
        if k != 0.0 and name in tasks:
            v += k * tasks[name]
    return -gain * v


def adaptive_gain(err_inf: float, lambda_0: float, lambda_inf: float, slope_0: float) -> float:
    """Adaptive gain ``λ(x) = (λ₀ − λ∞) exp(−λ′₀ x / (λ₀ − λ∞)) + λ∞``.

    ``x = ‖e‖∞``; ``λ(0) = λ₀`` (near convergence, high), ``λ(∞) = λ∞``,
    ``λ′(0) = −λ′₀``. This is the form ViSP uses; the paper (§5.1.2)
    suggests raising λ near convergence.
    """
    d = lambda_0 - lambda_inf
    if d == 0:
        return lambda_0
    return d * float(np.exp(-slope_0 * err_inf / d)) + lambda_inf
