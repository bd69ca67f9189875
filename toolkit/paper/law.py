"""The controller: its parameters and the paper's control law (eq. 5, 6, 10, 11, 26, 28).

:class:`ControlLaw` is the ONE place where the controller's parameters live:
the gain λ (or its adaptive law), the weight sets κ, each force sensor's
damping ``B`` and dead-zone, the sample rates and the interaction-matrix
choice. The analysis (:class:`toolkit.paper.system.System` reads it to build
``M``), ``taskfn check`` and the simulation all read the same object.

What a real controller computes each tick, from measured signals and the
*estimated* model only: per camera ``ê_i = Ŵ_i⁻¹ L̂_i⁺ (ŝ_i − ŝ_i*)``, for a
force sensor ``ê_f = Ŵ_f⁻¹ B⁻¹ dz(τ − τ*)`` (``C = B⁻¹``, eq. 26, with the
dead-zone of §5.2), and ``v_r = −λ Σ κ_i ê_i`` (eq. 10-11,
:meth:`ControlLaw.velocity`). The constant matrices are precomputed once
(:class:`CameraLaw`, :class:`ForceLaw`), so the per-tick work is one small
matrix-vector product per sensor.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from toolkit.errors import InputError
from toolkit.models import backend as bk
from toolkit.models.features import interaction_for_control, stacked_interaction_matrix
from toolkit.models.features25d import interaction_25d, reference_depth
from toolkit.models.geometry import inv_transform, twist_transform
from toolkit.models.homography import features_25d

#: choices of the interaction matrix L̂ the controller inverts (eq. 6)
INTERACTION_CHOICES = ("desired", "current", "mean")

#: tolerance of Σ κ = 1
WEIGHT_SUM_TOL = 1e-6


@dataclass(frozen=True)
class Rates:
    """Sample rates and delays of the loop [s].

    Attributes
    ----------
    vision_period : float
        Period of a full vision update (paper: 0.080 s).
    inter_camera_delay : float
        Delay between the acquisitions of consecutive cameras (0.040 s).
    force_period : float
        Period of the force loop (0.010 s).
    robot_lag : float
        Time constant of the robot's velocity tracking (first order).
    """

    vision_period: float = 0.080
    inter_camera_delay: float = 0.040
    force_period: float = 0.010
    robot_lag: float = 0.0


def validate_weights(weights: Mapping[str, float], where: str = "weights") -> None:
    """Raise :class:`~toolkit.errors.InputError` unless every κ ≥ 0 and Σ κ = 1 (eq. 5)."""
    vals = [float(k) for k in weights.values()]
    if any(k < 0 for k in vals):
        raise InputError(f"{where}: κ must be ≥ 0, got {dict(weights)}")
    if abs(sum(vals) - 1.0) > WEIGHT_SUM_TOL:
        raise InputError(f"{where}: κ must sum to 1, got {sum(vals):.6g}")


def renormalize(weights: Mapping[str, float], keep: Sequence[str] | None = None) -> dict[str, float]:
    """Weights restricted to the sensors in ``keep``, rescaled to sum 1 (§2, §5.1).

    A sensor that failed, or a camera whose target is not visible, gets κ = 0
    and the remaining weights are renormalised; with ``keep=None`` all sensors
    with κ > 0 are kept. Returns ``{}`` when no weight is left.

    Examples
    --------
    >>> w = renormalize({"left": 0.5, "right": 0.3, "wrist": 0.2}, keep=["left", "wrist"])
    >>> {n: round(k, 6) for n, k in w.items()}
    {'left': 0.714286, 'wrist': 0.285714}
    """
    k = {n: float(v) for n, v in weights.items() if v > 0 and (keep is None or n in keep)}
    s = sum(k.values())
    return {n: v / s for n, v in k.items()} if s > 0 else {}


@dataclass(frozen=True, eq=False)
class ControlLaw:
    """The controller's parameters: everything a design sets (§2, §4, §5).

    Attributes
    ----------
    gain : float
        Fixed gain λ [1/s] (eq. 10).
    weights : dict combination → {sensor: κ}
        Named weight sets (eq. 5-6), each κ ≥ 0 summing to 1.
    damping : dict force sensor → (6,) ndarray
        Diagonal of ``B`` [N·s/m ×3, N·m·s/rad ×3]; the force task uses
        ``C = B⁻¹`` (eq. 26).
    dead_zone : dict force sensor → (6,) ndarray
        Thresholds below which the force loop commands no velocity
        [N ×3, N·m ×3] (§5.2, eq. 28).
    rates : Rates
    interaction : {"desired", "current", "mean"}
        Which ``L̂`` the camera tasks invert: ``L̂*`` at the desired pose (the
        paper), ``L̂`` at the current measurement, or their mean. The same
        choice is used by the analysis' ``M`` and by the simulated controller.
    adaptive : dict or None
        ``{"lambda_0", "lambda_inf", "slope_0"}``: λ(‖ê‖∞) of
        :func:`adaptive_gain` replaces ``gain`` when present.

    Examples
    --------
    >>> law = ControlLaw(gain=0.1, weights={"cover": {"left": 0.5, "right": 0.5}})
    >>> law.velocity("cover", {"left": np.ones(6), "right": np.zeros(6)})
    array([-0.05, -0.05, -0.05, -0.05, -0.05, -0.05])
    """

    gain: float
    weights: dict[str, dict[str, float]]
    damping: dict[str, np.ndarray] = field(default_factory=dict)
    dead_zone: dict[str, np.ndarray] = field(default_factory=dict)
    rates: Rates = field(default_factory=Rates)
    interaction: str = "desired"
    adaptive: dict | None = None

    def __post_init__(self) -> None:
        if not (np.isfinite(self.gain) and self.gain > 0):
            raise InputError(f"gain: λ must be a finite number > 0, got {self.gain!r}")
        if self.interaction not in INTERACTION_CHOICES:
            raise InputError(f"interaction: must be one of {', '.join(INTERACTION_CHOICES)}, got {self.interaction!r}")
        for c, w in self.weights.items():
            validate_weights(w, f"weights.{c}")

    def replace(self, **changes: Any) -> ControlLaw:
        """A copy with some parameters changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def combination(self, name: str) -> dict[str, float]:
        """The weight set ``name`` ({sensor: κ})."""
        if name not in self.weights:
            raise InputError(f"unknown combination {name!r} (the design has: {', '.join(self.weights)})")
        return dict(self.weights[name])

    def gain_at(self, err_inf: float) -> float:
        """λ at ``‖ê‖∞ = err_inf``: the adaptive law if set, else the fixed gain."""
        a = self.adaptive
        if a is None:
            return float(self.gain)
        return adaptive_gain(float(err_inf), a["lambda_0"], a["lambda_inf"], a["slope_0"])

    def velocity(self, weights: str | Mapping[str, float], tasks: Mapping[str, np.ndarray]) -> np.ndarray:
        """``v_r = −λ Σ κ_i ê_i`` (eq. 10-11) [m/s, rad/s], twist ``[v; ω]``.

        ``weights`` is a combination name or the effective weights (after
        :func:`renormalize`); a sensor without a task counts 0. With an
        adaptive law, λ is evaluated at ``‖Σ κ_i ê_i‖∞``.
        """
        w = self.combination(weights) if isinstance(weights, str) else weights
        e = np.zeros(6)
        for name, k in w.items():
            t = tasks.get(name)
            if k != 0.0 and t is not None:
                e = e + k * np.asarray(t, float).reshape(6)
        return -self.gain_at(float(np.abs(e).max())) * e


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
    """Camera task ``ê = Ŵ⁻¹ L̂⁺ (ŝ − ŝ*)`` (eq. 6, 16-17).

    Build it with :meth:`from_desired` from the *measured* desired features
    (teaching by showing), the estimated depths and the estimated hand-eye.
    With ``interaction = "desired"`` (the paper) ``C = Ŵ⁻¹ L̂*⁺`` is constant;
    with ``"current"`` or ``"mean"`` the task needs the current estimated
    depths ``ẑ`` and rebuilds ``L̂`` from the current measurement each call
    (:func:`toolkit.models.features.interaction_for_control`).
    """

    C: np.ndarray          # 6 × 2p, Ŵ⁻¹ L̂*⁺
    s_star: np.ndarray     # 2p, measured desired features (normalized)
    z_star: np.ndarray | None = None       # p, estimated desired depths [m]
    W_hat_inv: np.ndarray | None = None    # 6 × 6
    interaction: str = "desired"

    @classmethod
    def from_desired(cls, s_star: np.ndarray, z_star: np.ndarray, eTc_hat: np.ndarray,
                     interaction: str = "desired") -> CameraLaw:
        """``C = Ŵ⁻¹ L(ŝ*, ẑ*)⁺`` (eq. 5 block, 16-17).

        Parameters
        ----------
        s_star : (2p,) measured desired normalized features ``[x1 y1 …]``
        z_star : (p,) estimated desired depths [m]
        eTc_hat : (4, 4) estimated camera pose in the end-effector frame
        interaction : {"desired", "current", "mean"}
        """
        if interaction not in INTERACTION_CHOICES:
            raise InputError(f"interaction: must be one of {', '.join(INTERACTION_CHOICES)}, got {interaction!r}")
        s_star = np.asarray(s_star, float).reshape(-1)
        z_star = np.asarray(z_star, float).reshape(-1)
        L = stacked_interaction_matrix(s_star[0::2], s_star[1::2], z_star)
        W_hat_inv = twist_transform(inv_transform(np.asarray(eTc_hat, float)))
        return cls(W_hat_inv @ np.linalg.pinv(L), s_star, z_star, W_hat_inv, interaction)

    def task(self, s: np.ndarray, z_hat: np.ndarray | None = None) -> np.ndarray:
        """``ê_i`` (6,) in the end-effector frame, ``[v; ω]`` units m, rad.

        ``z_hat`` (the current estimated depths [m]) is needed for the
        ``"current"`` and ``"mean"`` interaction choices only.
        """
        s = np.asarray(s, float).reshape(-1)
        if self.interaction == "desired":
            return self.C @ (s - self.s_star)
        if z_hat is None:
            raise InputError(f"interaction {self.interaction!r} needs the current estimated depths z_hat")
        L_star = stacked_interaction_matrix(self.s_star[0::2], self.s_star[1::2], self.z_star)
        L_cur = stacked_interaction_matrix(s[0::2], s[1::2], np.asarray(z_hat, float).reshape(-1))
        L = interaction_for_control(L_star, L_cur, self.interaction)
        return self.W_hat_inv @ np.linalg.lstsq(L, s - self.s_star, rcond=None)[0]


@dataclass(frozen=True, eq=False)
class Camera25DLaw:
    """2.5-D camera task ``ê = Ŵ⁻¹ L̂⁻¹(d̂*, ŝ) (ŝ − ŝ*)`` (eq. 18; Malis, Chaumette & Boudet 1999).

    ``ŝ = (x, y, log ρ, θu)`` of the reference point, from the homography
    between the current and the taught normalised points
    (:func:`toolkit.models.homography.features_25d`, both measured with the
    ESTIMATED intrinsics); ``ŝ* = (x*, y*, 0, 0)``. ``L̂`` is the exact
    interaction matrix (:func:`toolkit.models.features25d.interaction_25d`)
    at the current features with the estimated distance ``d̂*`` to the target
    plane (the one depth parameter) and the plane's normal ``n*``; it is
    non-singular wherever the target is in front of the camera. The design's
    ``interaction`` choice (``desired``/``current``/``mean``) applies to 2-D
    cameras only. Same interface as :class:`CameraLaw` (``task(s)`` from the
    normalised points).

    Parameters
    ----------
    s_star : (2p,) ndarray
        Taught normalised points ``[x1 y1 …]`` (estimated intrinsics).
    d_star : float
        Estimated distance of the desired camera to the target's plane [m].
    n_star : (3,) ndarray
        Unit normal of the target's plane in the desired camera frame, pointing from the camera towards the
        plane (``n*ᵀ m* > 0``), as the system file describes it
        (:meth:`toolkit.paper.CameraSubsystem.plane_star`): the prior of the homography's solution and the
        normal of ``Ẑ* = d̂*/(n*ᵀ m*)``.
    ref : int
        Index of the reference point.
    W_hat_inv : (6, 6) ndarray
        ``Ŵ⁻¹`` (twist from the camera to the end-effector frame, estimated).
    """

    s_star: np.ndarray
    d_star: float
    n_star: np.ndarray
    ref: int
    W_hat_inv: np.ndarray

    @classmethod
    def from_desired(cls, s_star: np.ndarray, d_star: float, n_star: np.ndarray, eTc_hat: np.ndarray) -> Camera25DLaw:
        """The law of a taught image; the reference point is the one nearest the points' centroid."""
        s_star = np.asarray(s_star, float).reshape(-1)
        P = s_star.reshape(-1, 2)
        if P.shape[0] < 4:
            raise InputError(f"2.5-D features need ≥ 4 coplanar target points, got {P.shape[0]}")
        if not d_star > 0:
            raise InputError(f"2.5-D: the estimated distance to the target plane must be > 0, got {d_star}")
        n = np.asarray(n_star, float).reshape(3)
        ref = int(np.argmin(np.linalg.norm(P - P.mean(axis=0), axis=1)))
        W_hat_inv = twist_transform(inv_transform(np.asarray(eTc_hat, float)))
        return cls(s_star, float(d_star), n / np.linalg.norm(n), ref, W_hat_inv)

    def error(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(ŝ − ŝ*, L̂)`` at the normalised points ``s`` (2p,)."""
        P, P_star = np.asarray(s, float).reshape(-1, 2), self.s_star.reshape(-1, 2)
        f = features_25d(P, P_star, self.ref, self.n_star, strict=False)
        e, L = self.error_of_features(f.xy, f.log_rho, np.asarray(f.thetau, float))
        return np.asarray(e, float).reshape(-1), np.asarray(L, float)

    def error_of_features(self, xy: Any, log_rho: Any, thetau: Any) -> tuple[Any, Any]:
        """``(ŝ − ŝ*, L̂(d̂*, ŝ))`` from measured features, any backend (the one formula of the numeric
        controller and the analysis' expression, :meth:`toolkit.paper.CameraSubsystem._task_25d_expr`)."""
        x_star, y_star = self.s_star.reshape(-1, 2)[self.ref]
        e = bk.vec(xy[0] - x_star, xy[1] - y_star, log_rho, thetau[0], thetau[1], thetau[2])
        Z = reference_depth(log_rho, self.d_star, self.n_star, x_star, y_star)
        return e, interaction_25d(xy[0], xy[1], Z, thetau)

    def task_of_features(self, xy: Any, log_rho: Any, thetau: Any) -> Any:
        """``ê_i = Ŵ⁻¹ L̂⁻¹ (ŝ − ŝ*)`` from measured features, any backend [m, rad]."""
        e, L = self.error_of_features(xy, log_rho, thetau)
        return self.W_hat_inv @ bk.solve(L, e)

    def task(self, s: np.ndarray, z_hat: np.ndarray | None = None) -> np.ndarray:
        """``ê_i`` (6,) in the end-effector frame ``[v; ω]`` [m, rad] (``z_hat`` is not used)."""
        P, P_star = np.asarray(s, float).reshape(-1, 2), self.s_star.reshape(-1, 2)
        f = features_25d(P, P_star, self.ref, self.n_star, strict=False)
        return np.asarray(self.task_of_features(f.xy, f.log_rho, np.asarray(f.thetau, float)), float).reshape(-1)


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
