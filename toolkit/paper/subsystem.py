"""Sensor subsystems: estimated model, true world, and the matrix ``M_i`` (eq. 15, 17, 26).

A subsystem keeps what the controller *estimates* (intrinsics ``Â``,
hand-eye ``eT̂c``, depths ``ẑ*``) apart from what is *true*. The controller's
own parameters (damping ``B``, dead-zones, the interaction choice) are not
part of a sensor: they live in :class:`toolkit.paper.law.ControlLaw`.
The truth is the estimate perturbed by a named calibration error; the error
is always an explicit argument (a mapping ``name → value`` in file units),
never global state.

Camera calibration-error model (``docs/calibration-errors.md``):

* true intrinsics ``fx = f̂x (1 + fx_scale)``, ``fy = f̂y (1 + fy_scale)``,
  ``u0 = û0 + u0_px``, ``v0 = v̂0 + v0_px``;
* true hand-eye ``eTc = eT̂c · δT`` with ``δT`` from ``handeye_{x,y,z}_mm``
  and ``handeye_{roll,pitch,yaw}_deg``;
* estimated depths ``ẑ*_j = (1 + depth_scale) z*_j`` (per point) or
  ``(1 + depth_scale) Z`` for one constant depth ``Z``;
* the controller reads every point through pixels with ``Â``:
  ``ŝ = Â⁻¹ A (x, y, 1)``, so ``ŝ*`` is recorded the same way (teaching by
  showing) and ``∂ŝ/∂r = D_A L(s, z) W`` with ``D_A`` the linear part of
  ``Â⁻¹A``;
* ``M = Ŵ⁻¹ L̂*⁺ (D_A L) W`` (eq. 15 and 17).

Force subsystem (eq. 24-27): ``M_f = Ŵ_f⁻¹ B⁻¹ K W_f`` with ``K = ∂τ/∂r``
the true contact stiffness, ``B`` the pure-damping impedance (``C = B⁻¹``).
Its entries are in s⁻¹ (N/m over N·s/m), those of a camera are
dimensionless: the paper sums them with one numeric λ; see
``docs/conventions.md``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from toolkit.errors import InputError
from toolkit.models import backend as bk
from toolkit.models import camera as cam
from toolkit.models.contact import (
    ContactModel,
    damping_matrix,
    multipoint_contact_stiffness,
    point_contact_stiffness,
    point_wrench_map,
)
from toolkit.models.features import interaction_for_control, stacked_interaction_matrix
from toolkit.models.features25d import interaction_25d, reference_depth
from toolkit.models.geometry import (
    angvec2r,
    homogeneous,
    inv_transform,
    pose,
    r2thetau,
    rotx,
    roty,
    transform_point,
    twist_transform,
)
from toolkit.models.homography import features_25d_expr, measured_homography

DEG = np.pi / 180.0
MM = 1e-3

#: Error parameters of a camera: name → (unit, factor to SI, description)
CAMERA_ERRORS: dict[str, tuple[str, float, str]] = {
    "fx_scale": ("1", 1.0, "relative error of the focal length fx (true = est·(1+δ))"),
    "fy_scale": ("1", 1.0, "relative error of the focal length fy"),
    "u0_px": ("px", 1.0, "principal point offset u0 (true − est)"),
    "v0_px": ("px", 1.0, "principal point offset v0 (true − est)"),
    "depth_scale": ("1", 1.0, "relative error of the estimated depths (ẑ = z·(1+δ))"),
    "handeye_x_mm": ("mm", MM, "hand-eye translation error along x of the camera frame"),
    "handeye_y_mm": ("mm", MM, "hand-eye translation error along y"),
    "handeye_z_mm": ("mm", MM, "hand-eye translation error along z"),
    "handeye_roll_deg": ("deg", DEG, "hand-eye rotation error about x"),
    "handeye_pitch_deg": ("deg", DEG, "hand-eye rotation error about y"),
    "handeye_yaw_deg": ("deg", DEG, "hand-eye rotation error about z"),
}

#: Error parameters of a force sensor and its contact.
FORCE_ERRORS: dict[str, tuple[str, float, str]] = {
    "normal_tilt_x_deg": ("deg", DEG, "tilt of the true contact normals about the sensor x axis"),
    "normal_tilt_y_deg": ("deg", DEG, "tilt of the true contact normals about the sensor y axis"),
    "stiffness_scale": ("1", 1.0, "relative error of the contact stiffness (true = nominal·(1+δ))"),
    "handeye_x_mm": ("mm", MM, "sensor pose translation error along x"),
    "handeye_y_mm": ("mm", MM, "sensor pose translation error along y"),
    "handeye_z_mm": ("mm", MM, "sensor pose translation error along z"),
    "handeye_roll_deg": ("deg", DEG, "sensor pose rotation error about x"),
    "handeye_pitch_deg": ("deg", DEG, "sensor pose rotation error about y"),
    "handeye_yaw_deg": ("deg", DEG, "sensor pose rotation error about z"),
}


def _err(err: Mapping[str, Any] | None, name: str, table: Mapping[str, tuple[str, float, str]]) -> Any:
    """Error ``name`` converted to SI (0 when absent)."""
    if err is None or name not in err:
        return 0.0
    return err[name] * table[name][1]


def _handeye_delta(err: Mapping[str, Any] | None, table) -> Any:
    d = [_err(err, f"handeye_{a}_mm", table) for a in "xyz"]
    r = [_err(err, f"handeye_{a}_deg", table) for a in ("roll", "pitch", "yaw")]
    if bk.is_symbolic(*d, *r):
        import casadi as ca

        return pose(ca.vertcat(*d), ca.vertcat(*r))
    return pose(np.array(d, float), np.array(r, float))


@dataclass(frozen=True, eq=False)
class CameraSubsystem:
    """A camera observing a point target (2-D visual servoing, §4.1.1).

    Parameters
    ----------
    name : str
    intrinsics : Intrinsics
        Estimated intrinsics ``Â`` [px].
    eTc : (4, 4) ndarray
        Estimated pose of the camera in the end-effector frame (``eT̂c``).
    target_cTo : (4, 4) ndarray
        Pose of the target in the TRUE camera frame at the desired pose.
    target_points : (p, 3) ndarray
        Target points in the target frame [m].
    image_size : (int, int)
        Image width and height [px].
    depth : "per-point" or float
        Depth estimate: per point (``ẑ* = z*`` nominally) or one constant
        depth [m] for all points.
    pixel_noise : float
        Standard deviation of the pixel noise [px] (the simulation's images; the contact analysis' taught goal).
    features : {"points", "2.5d"}
        ``points``: 2-D image points (eq. 16-17, the analysis and the
        simulation). ``2.5d``: 2.5-D features from the homography of a planar
        target (eq. 18, :class:`toolkit.paper.law.Camera25DLaw`): :meth:`M_25d`,
        :meth:`task_jacobian` and the directional test
        (:mod:`toolkit.analysis.directional`) analyse them; :meth:`matrices`
        (point features) raises :class:`~toolkit.errors.InputError`.
    teach_images : int
        Images averaged when the goal ``s*`` is taught by showing (its noise is ``pixel_noise / √n``).
    """

    name: str
    intrinsics: cam.Intrinsics
    eTc: np.ndarray
    target_cTo: np.ndarray
    target_points: np.ndarray
    image_size: tuple[int, int] = (768, 576)
    depth: Any = "per-point"
    pixel_noise: float = 0.0
    features: str = "points"
    teach_images: int = 1

    kind = "camera"
    errors = CAMERA_ERRORS

    @property
    def is_25d(self) -> bool:
        """Whether this camera servoes 2.5-D features (``features = "2.5d"``)."""
        return self.features != "points"

    @staticmethod
    def intrinsics_exact(err: Mapping[str, Any] | None) -> bool:
        """Whether the calibration error ``err`` leaves the intrinsics exact (no focal or principal-point error)."""
        return not any(float((err or {}).get(k, 0.0)) != 0.0 for k in ("fx_scale", "fy_scale", "u0_px", "v0_px"))

    @property
    def n_points(self) -> int:
        return int(np.asarray(self.target_points).shape[0])

    @property
    def signal_size(self) -> int:
        return 2 * self.n_points

    # -- truth -------------------------------------------------------
    def true_intrinsic_matrix(self, err: Mapping[str, Any] | None = None) -> Any:
        """True ``A`` under calibration error ``err``."""
        K = self.intrinsics
        return cam.intrinsic_matrix(
            K.fx * (1.0 + _err(err, "fx_scale", CAMERA_ERRORS)),
            K.fy * (1.0 + _err(err, "fy_scale", CAMERA_ERRORS)),
            K.u0 + _err(err, "u0_px", CAMERA_ERRORS),
            K.v0 + _err(err, "v0_px", CAMERA_ERRORS),
            K.skew,
        )

    def true_eTc(self, err: Mapping[str, Any] | None = None) -> Any:
        """True hand-eye pose ``eTc = eT̂c · δT``."""
        return self.eTc @ _handeye_delta(err, CAMERA_ERRORS)

    def desired_in_current(self, err: Mapping[str, Any] | None, eTe: Any) -> Any:
        """``cTc* = eTc⁻¹ · e*Te⁻¹ · eTc``: the desired camera frame in the current one when the flange is at
        ``e*Te`` from its desired pose (4×4, numbers or CasADi), the camera moving with its TRUE hand-eye pose."""
        eTc = np.asarray(self.true_eTc(err), float)
        if bk.is_symbolic(eTe):
            return ca.mtimes(ca.mtimes(ca.DM(inv_transform(eTc)), inv_transform(eTe)), ca.DM(eTc))
        return inv_transform(eTc) @ inv_transform(np.asarray(eTe, float)) @ eTc

    def desired_points_camera(self) -> np.ndarray:
        """Target points in the true camera frame at the desired pose [m] (p×3)."""
        P = np.asarray(self.target_points, float)
        return (self.target_cTo[:3, :3] @ P.T).T + self.target_cTo[:3, 3]

    # -- the paper's matrices ------------------------------------------
    def estimated_depths(self, z_true: Any, depth_scale: Any = 0.0) -> Any:
        """The controller's depth estimates ``ẑ`` of points at true depths ``z_true`` [m].

        ``ẑ_j = (1 + depth_scale) z_j`` per point, or ``(1 + depth_scale) Z``
        for a constant depth ``Z`` (``depth`` in the system file). The one
        depth model of the analysis and the simulated controller.
        """
        scale = 1.0 + depth_scale
        if isinstance(z_true, (list, tuple)):
            if isinstance(self.depth, str):
                return [scale * z for z in z_true]
            return [scale * float(self.depth) + 0.0 * z for z in z_true]
        z = np.asarray(z_true, float)
        return scale * (z if isinstance(self.depth, str) else np.full_like(z, float(self.depth)))

    def plane_star(self) -> tuple[np.ndarray, float]:
        """The target's plane at the desired pose, ``n*ᵀ c*P = d*`` (2.5-D features).

        Fitted to the target points in the desired camera frame (least squares: the
        normal is the points' direction of least spread, whatever the target frame's
        axes), oriented from the camera towards the plane so that ``d* > 0`` and
        ``n*ᵀ m* > 0`` for every point in front. Returns the unit normal and ``d*`` [m].
        It is the system file's description, which the controller is taught with.
        """
        P = self.desired_points_camera()
        c = P.mean(axis=0)
        n = np.linalg.svd(P - c)[2][-1]
        d = float(n @ c)
        return (n, d) if d > 0 else (-n, -d)

    def _read(self, A: Any, Ahat: Any, s: Any) -> Any:
        """What the controller measures for a true normalized point ``s``."""
        return cam.pixel_to_normalized(Ahat, cam.normalized_to_pixel(A, s))

    def matrices(self, err: Mapping[str, Any] | None = None, cTcstar: Any = None,
                 interaction: str = "desired") -> dict[str, Any]:
        """All matrices of this subsystem at a calibration error (and pose).

        Parameters
        ----------
        err : mapping name → value (file units), optional
            Calibration error; see :data:`CAMERA_ERRORS`.
        cTcstar : (4, 4), optional
            Pose of the desired camera frame in the current (true) camera
            frame; ``None`` (identity) evaluates at the desired pose.
        interaction : {"desired", "current", "mean"}
            The controller's ``L̂`` (:class:`toolkit.paper.law.ControlLaw`).

        Returns
        -------
        dict with ``M`` (6×6, eq. 15/17), ``L_hat`` (2p×6, used by the
        controller), ``L_hat_star`` (at the desired pose), ``L_true`` (2p×6,
        ``D_A L(s, z)``), ``W``, ``W_hat`` (6×6, eq. 2), ``D_A`` (2×2),
        ``s_hat``, ``s_hat_star`` (measured features, 2p).
        """
        if self.is_25d:
            raise InputError(f"camera {self.name!r} (cameras.{self.name}.features = {self.features!r}): the point "
                             "features' matrices (eq. 16-17) do not apply to 2.5-D features; their task's derivative "
                             "is M_25d / task_jacobian (eq. 18, docs/robustness.md)")
        A = self.true_intrinsic_matrix(err)
        Ahat = self.intrinsics.matrix()
        Pstar = self.desired_points_camera()
        p = Pstar.shape[0]
        sym = bk.is_symbolic(*(err or {}).values()) or bk.is_symbolic(cTcstar)
        ds = _err(err, "depth_scale", CAMERA_ERRORS)
        # desired (teaching by showing)
        s_star = [cam.project(Pstar[j]) for j in range(p)]
        z_star = [float(Pstar[j, 2]) for j in range(p)]
        sh_star = [self._read(A, Ahat, s) for s in s_star] if sym else [np.asarray(self._read(A, Ahat, s)) for s in s_star]
        zh_star = self.estimated_depths(z_star, ds)
        L_hat_star = stacked_interaction_matrix([s[0] for s in sh_star], [s[1] for s in sh_star], zh_star)
        # current (true) pose
        if cTcstar is None:
            s_cur, z_cur, sh_cur = s_star, z_star, sh_star
        else:
            Pc = [transform_point(cTcstar, Pstar[j]) for j in range(p)]
            s_cur = [cam.project(P) for P in Pc]
            z_cur = [P[2] for P in Pc]
            sh_cur = [self._read(A, Ahat, s) for s in s_cur]
        if interaction == "desired":
            L_hat = L_hat_star
        else:
            zh_cur = self.estimated_depths(z_cur, ds)
            L_hat_cur = stacked_interaction_matrix([s[0] for s in sh_cur], [s[1] for s in sh_cur], zh_cur)
            L_hat = interaction_for_control(L_hat_star, L_hat_cur, interaction)
        D = cam.measurement_map(A, Ahat)
        L_world = stacked_interaction_matrix([s[0] for s in s_cur], [s[1] for s in s_cur], z_cur)
        L_true = _block_diag_repeat(D, p) @ L_world
        W = twist_transform(self.true_eTc(err))
        W_hat = twist_transform(self.eTc)
        W_hat_inv = twist_transform(inv_transform(self.eTc))
        M = W_hat_inv @ bk.pinv_apply(L_hat, L_true @ W)
        return {
            "M": M,
            "L_hat": L_hat,
            "L_hat_star": L_hat_star,
            "L_true": L_true,
            "W": W,
            "W_hat": W_hat,
            "D_A": D,
            "s_hat": bk.vstack(sh_cur),
            "s_hat_star": bk.vstack(sh_star),
        }

    def M(self, err: Mapping[str, Any] | None = None, cTcstar: Any = None, interaction: str = "desired",
          form: str = "direct") -> Any:
        """``M = Ŵ⁻¹ L̂⁺ D_A L W`` (eq. 15, 17), 6×6, in one of three equal forms.

        Parameters
        ----------
        err, cTcstar, interaction
            As in :meth:`matrices`.
        form : {"direct", "residual", "certified"}
            ``direct``: the definition. ``residual``: ``Ŵ⁻¹ (I + L̂⁺ Δ) W``
            with ``Δ = D_A L − L̂`` (exact, as ``L̂⁺ L̂ = I``; the normal
            equations are solved for the small correction, so rounding is
            relative to ``‖L̂⁺Δ‖`` instead of ``‖I‖``; used by the compiled
            sweeps). ``certified``: for the desired ``L̂*`` at the desired
            pose, ``Ŵ⁻¹ D⁻¹ (Ŵ + R₀⁻¹ L̃⁺ Δ₁)`` (see :func:`_certified_M`;
            tight affine enclosures for :mod:`toolkit.analysis.robust.certify`);
            other cases use ``direct``. All three agree to rounding
            (tests/native, tests/analysis/robust/test_certify.py).
        """
        if self.is_25d:
            return self.M_25d(err, cTcstar)
        if form == "certified" and interaction == "desired" and cTcstar is None:
            return _certified_M(self, err or {})
        m = self.matrices(err, cTcstar, interaction)
        if form == "residual":
            Lh = m["L_hat"]
            X = bk.pinv_apply(Lh, m["L_true"] - Lh)
            W_hat_inv = twist_transform(inv_transform(self.eTc))
            return W_hat_inv @ ((bk.eye(6, like=X) + X) @ m["W"])
        if form not in ("direct", "certified"):
            raise InputError(f"form must be 'direct', 'residual' or 'certified', got {form!r}")
        return m["M"]

    def task_function(self, err: Mapping[str, Any] | None = None, cTcstar: Any = None,
                      interaction: str = "desired") -> Any:
        """Estimated task function ``ê_i = Ŵ⁻¹ L̂⁺ (ŝ − ŝ*)`` (eq. 6) at a pose.

        ``L̂`` is the controller's choice (``interaction``), as in :meth:`matrices`
        and in :class:`toolkit.paper.law.CameraLaw`.
        """
        if self.is_25d:
            return self.task_function_25d(err, cTcstar)
        m = self.matrices(err, cTcstar, interaction)
        W_hat_inv = twist_transform(inv_transform(self.eTc))
        ds = m["s_hat"] - m["s_hat_star"]
        if not bk.is_symbolic(ds):
            ds = np.asarray(ds).reshape(-1, 1)
        e = W_hat_inv @ bk.pinv_apply(m["L_hat"], ds)
        return e if bk.is_symbolic(e) else np.asarray(e).reshape(-1)

    def law_25d(self, err: Mapping[str, Any] | None = None) -> tuple[Any, Any]:
        """The 2.5-D controller of this camera at a calibration error, as the simulation teaches it (eq. 18).

        Returns ``(law, read)``: the :class:`toolkit.paper.law.Camera25DLaw` taught at the desired pose
        from the true camera's exact pixels read with the estimated intrinsics, with
        ``d̂* = d*(1 + depth_scale)`` and the plane's normal (:meth:`plane_star`); and ``read``, the map from
        points in the true current camera frame (p×3) [m] to the normalised features the controller measures.
        """
        A = np.asarray(self.true_intrinsic_matrix(err), float)
        G = np.linalg.inv(np.asarray(self.intrinsics.matrix(), float)) @ A

        def read(cP: np.ndarray) -> np.ndarray:
            h = (G @ (cP / cP[:, 2:3]).T).T
            return (h[:, :2] / h[:, 2:3]).reshape(-1)

        return self.taught_25d_law(read(self.desired_points_camera()), _err(err, "depth_scale", CAMERA_ERRORS)), read

    def taught_25d_law(self, s_star: np.ndarray, depth_scale: float = 0.0) -> Any:
        """The 2.5-D law taught with the measured desired features ``s_star`` (2p,): ``d̂* = d*(1 + depth_scale)``
        (:meth:`estimated_depths`, the one depth model) and the plane's normal (:meth:`plane_star`)."""
        from .law import Camera25DLaw

        n_star, d_star = self.plane_star()
        d_hat = float(np.asarray(self.estimated_depths(np.array([d_star]), float(depth_scale)), float).reshape(-1)[0])
        return Camera25DLaw.from_desired(s_star, d_hat, n_star, np.asarray(self.eTc, float))

    def task_function_25d(self, err: Mapping[str, Any] | None = None, cTcstar: Any = None) -> np.ndarray:
        """``ê_i`` of a 2.5-D camera (eq. 18) at a true pose, as the simulated controller computes it (numeric).

        ``cTcstar``: the desired camera frame in the current (true) one (``None``: the desired pose,
        ``ê = 0``). See :meth:`law_25d`.
        """
        law, read = self.law_25d(err)
        if cTcstar is None:
            return law.task(law.s_star)
        if bk.is_symbolic(cTcstar):
            return self._task_25d_expr(law, err, cTcstar)[0]
        T = np.asarray(cTcstar, float)
        return law.task(read((T[:3, :3] @ self.desired_points_camera().T).T + T[:3, 3]))

    def _task_25d_expr(self, law: Any, err: Mapping[str, Any] | None, cTcstar: Any) -> tuple[Any, Any]:
        """``(ê_i, conditioning)`` of a 2.5-D camera as CasADi expressions of the true pose ``cTcstar`` (SX 4×4).

        With an intrinsic error: the controller's pipeline with the DLT replaced by the homography exact
        pixels of the planar target give it (:func:`toolkit.models.homography.measured_homography`), the
        selection of the solution by ``if_else`` (:func:`~toolkit.models.homography.features_25d_expr`, which
        gives the conditioning) and the same law (:meth:`toolkit.paper.law.Camera25DLaw.task_of_features`).
        With exact intrinsics the measured homography is the true ``R + t n*ᵀ/d*`` and its decomposition
        returns the true motion, so the features are read from the pose itself (``ρ = Z/Z*`` of the reference
        point, ``θu`` of ``c*Rc``): the same values (tests/paper/test_jacobian_25d.py), and an expression
        differentiable everywhere but at ``θ = π`` (the decomposition's is not, e.g. at a translation along
        the target's normal); conditioning 1.
        """
        R, t = cTcstar[0:3, 0:3], cTcstar[0:3, 3]
        G = np.linalg.solve(np.asarray(self.intrinsics.matrix(), float), np.asarray(self.true_intrinsic_matrix(err), float))
        P_ref = self.desired_points_camera()[law.ref]
        cP = R @ ca.DM(P_ref) + t
        mh = ca.DM(G) @ (cP / cP[2])
        xy = mh[0:2] / mh[2]
        if self.intrinsics_exact(err):
            return law.task_of_features(xy, ca.log(cP[2] / float(P_ref[2])), r2thetau(R.T)), ca.SX(1.0)
        n_star, d_star = self.plane_star()
        p_star = law.s_star.reshape(-1, 2)
        H = measured_homography(G, R, t, n_star, d_star, p_star)
        xy, log_rho, thetau, cond = features_25d_expr(H, xy, p_star, law.ref, law.n_star)
        return law.task_of_features(xy, log_rho, thetau), cond

    def conditioning_25d(self, err: Mapping[str, Any] | None, cTcstar: Any) -> Any:
        """How far the pose ``cTcstar`` (SX) is from where the 2.5-D task's expression has no reliable derivative
        (:func:`toolkit.models.homography.features_25d_expr`; 1 with exact intrinsics)."""
        law, _ = self.law_25d(err)
        return self._task_25d_expr(law, err, cTcstar)[1]

    def symbolic_25d_error(self) -> InputError:
        """The one-line refusal of an analysis over symbolic calibration errors of a 2.5-D camera."""
        return InputError(f"camera {self.name!r} (cameras.{self.name}.features = '2.5d'): 2.5-D features have no "
                          "expression symbolic in the calibration errors; their analyses evaluate numeric errors "
                          "(the directional test, local Jacobians: docs/robustness.md)")

    def M_25d(self, err: Mapping[str, Any] | None = None, cTcstar: Any = None) -> Any:
        """``M_i = ∂ê_i/∂ξ`` of a 2.5-D camera (6×6): the derivative of its estimated task along a flange twist.

        ``ξ = [v; ω]`` in the current flange frame (the flange moves to ``e*Te · exp(ξ)``), so that, as for
        2-D points, ``ė_i = M_i v``; at the goal ``M_i = Ŵ⁻¹ L̂⁻¹ ∂ŝ/∂ξ``, away from it the derivative of
        ``L̂(ŝ)⁻¹`` adds its term (``ŝ ≠ ŝ*``). Away from the goal (``cTcstar`` a pose, numbers or
        a CasADi expression): CasADi's derivative of :meth:`_task_25d_expr`. At the goal (``cTcstar=None``)
        the homography is ``I`` and the decomposition is not differentiable; with exact intrinsics the
        measured features are the true ones and ``M_i = Ŵ⁻¹ L̂⁻¹(d̂*, s*) L(d*, s*) W`` (eq. 18). With an
        intrinsic error the task has no Jacobian at the goal (its derivative depends on the direction):
        :mod:`toolkit.analysis.directional` is the test there, and this raises.

        Raises
        ------
        InputError
            Symbolic calibration errors (2.5-D features have no symbolic expression in θ), or an
            intrinsic error at the goal.
        """
        err = dict(err or {})
        if bk.is_symbolic(*err.values()):
            raise self.symbolic_25d_error()
        law, _ = self.law_25d(err)
        eTc = np.asarray(self.true_eTc(err), float)
        if cTcstar is None:
            if not self.intrinsics_exact(err):
                raise InputError(f"camera {self.name!r}: with an intrinsic error the 2.5-D task has no Jacobian at the "
                                 "goal (its derivative depends on the direction): use the directional test "
                                 "(toolkit.analysis.directional, taskfn report)")
            x, y = law.s_star.reshape(-1, 2)[law.ref]
            n_star, d_star = self.plane_star()
            L = np.asarray(interaction_25d(x, y, float(reference_depth(0.0, d_star, n_star, x, y)), np.zeros(3)), float)
            L_hat = np.asarray(law.error_of_features((x, y), 0.0, np.zeros(3))[1], float)   # the law's L̂(d̂*, s*)
            return law.W_hat_inv @ np.linalg.solve(L_hat, L @ twist_transform(eTc))
        return self.task_jacobian(err, cTcstar)

    def task_jacobian(self, err: Mapping[str, Any] | None, cTcstar: Any, interaction: str = "desired") -> Any:
        """``∂ê_i/∂ξ`` (6×6) at a pose by CasADi's derivative of :meth:`task_function` (numeric ``err``).

        The flange moves by the twist ``ξ = [v; ω]`` of its current frame, ``e*Te → e*Te · exp(ξ)``, so the
        desired camera frame in the current one becomes ``cTe exp(−ξ) eTc · cTc*`` (true hand-eye ``eTc``).
        For 2-D points with the desired ``L̂*`` this is :meth:`M` (eq. 17, a test); for 2.5-D features it
        is :meth:`M_25d` away from the goal. ``cTcstar``: numbers (returns numbers) or an SX expression.
        """
        eTc = np.asarray(self.true_eTc(err), float)
        xi = ca.SX.sym("xi", 6)
        T_xi = ca.DM(inv_transform(eTc)) @ homogeneous(angvec2r(-xi[3:6]), -xi[0:3]) @ ca.DM(eTc)
        base = cTcstar if bk.is_symbolic(cTcstar) else ca.DM(np.asarray(cTcstar, float))
        J = ca.jacobian(self.task_function(err, T_xi @ base, interaction), xi)
        J = ca.substitute(J, xi, ca.SX.zeros(6))
        return J if bk.is_symbolic(cTcstar) else np.asarray(ca.evalf(J), float)


def _certified_M(sub: CameraSubsystem, e: Mapping[str, Any]) -> Any:
    """``M`` of a camera with the desired ``L̂*`` rewritten for tight enclosures.

    With ``L̂ = L̂₁ D`` (``L̂₁`` at ``depth_scale = 0``; the translational
    columns of eq. 16 scale with ``1/ẑ``, so ``D = diag(I₃/(1+δ_z), I₃)``),
    ``Δ₁ = L W − L̂₁ Ŵ`` and a constant ``R₀`` (QR of the nominal ``L̂``):

    ``M = Ŵ⁻¹ L̂⁺ L W = Ŵ⁻¹ D⁻¹ (Ŵ + R₀⁻¹ L̃⁺ Δ₁)``, ``L̃ = L̂₁ R₀⁻¹``,

    since ``(L̂₁ D)⁺ = D⁻¹ L̂₁⁺``, ``L̂₁⁺ L̂₁ = I`` and ``L̂₁⁺ = R₀⁻¹ L̃⁺``.
    ``D⁻¹`` is linear in the depth error; the normal matrix ``L̃ᵀL̃`` is close
    to the identity instead of having the squared condition number of ``L̂``;
    ``Δ₁`` is small near θ = 0, so affine enclosures are much tighter.
    Symbolic (CasADi SX) errors only.
    """
    import casadi as ca

    m = sub.matrices(e)
    e1 = dict(e)
    e1["depth_scale"] = 0.0
    L1 = sub.matrices(e1)["L_hat"]
    L0 = np.asarray(sub.matrices({})["L_hat"], float)
    _, R0 = np.linalg.qr(L0)
    R0i = ca.DM(np.linalg.inv(R0))
    Lt = ca.mtimes(L1, R0i)
    What = ca.DM(np.asarray(m["W_hat"], float))
    Delta = ca.mtimes(m["L_true"], m["W"]) - ca.mtimes(L1, What)
    g = 1.0 + _err(e, "depth_scale", CAMERA_ERRORS)
    Dinv = ca.diag(ca.vertcat(g, g, g, 1.0, 1.0, 1.0))
    X = ca.mtimes(R0i, bk.cholesky_solve(ca.mtimes(Lt.T, Lt), ca.mtimes(Lt.T, Delta)))
    Wi = ca.DM(twist_transform(inv_transform(sub.eTc)))
    return ca.mtimes(ca.mtimes(Wi, Dinv), What + X)


def _block_diag_repeat(D: Any, p: int) -> Any:
    if bk.is_symbolic(D):
        import casadi as ca

        return ca.diagcat(*([D] * p))
    return np.kron(np.eye(p), np.asarray(D))


@dataclass(frozen=True, eq=False)
class ForceSubsystem:
    """A wrist force/torque sensor with pure-damping impedance (§4.2).

    Parameters
    ----------
    name : str
    eTf : (4, 4) ndarray
        Estimated pose of the sensor frame in the end-effector frame.
    contact : ContactModel
        The nominal true contact (the controller never uses it).
    noise : (6,) ndarray
        Standard deviation of the wrench noise [N, N·m] (simulation).
    """

    name: str
    eTf: np.ndarray
    contact: ContactModel
    noise: tuple = (0.0,) * 6

    kind = "force"
    errors = FORCE_ERRORS
    signal_size = 6

    def true_eTf(self, err: Mapping[str, Any] | None = None) -> Any:
        return self.eTf @ _handeye_delta(err, FORCE_ERRORS)

    def _contact_points(self, err: Mapping[str, Any] | None) -> list[tuple[Any, Any, Any]]:
        """True stiffness ``k_j`` [N/m], normal ``n_j`` and position ``p_j`` [m] of each contact point under ``err``."""
        scale = 1.0 + _err(err, "stiffness_scale", FORCE_ERRORS)
        tx = _err(err, "normal_tilt_x_deg", FORCE_ERRORS)
        ty = _err(err, "normal_tilt_y_deg", FORCE_ERRORS)
        Rt = rotx(tx) @ roty(ty)
        sym = bk.is_symbolic(scale, tx, ty)

        def _v(a):
            a = np.asarray(a, float)
            if sym:
                import casadi as ca

                return ca.DM(a)
            return a

        return [(scale * c.stiffness, Rt @ _v(c.normal), _v(c.position)) for c in self.contact.points]

    def stiffness(self, err: Mapping[str, Any] | None = None) -> Any:
        """True ``K = ∂τ/∂r`` (6×6, sensor frame) under error ``err`` (eq. 24-25)."""
        pts = self._contact_points(err)
        if self.contact.kind == "point":
            k, n, _ = pts[0]
            return point_contact_stiffness(k, n)
        return multipoint_contact_stiffness([k for k, _, _ in pts], [n for _, n, _ in pts], [p for _, _, p in pts])

    def rank_one_terms(self, err: Mapping[str, Any] | None, damping: np.ndarray) -> list[tuple[Any, Any, Any]]:
        """``M`` (eq. 26) as a sum of rank-one terms, ``M = Σ_j k_j a_j b_jᵀ``.

        With ``K = Σ_j k_j g_j g_jᵀ`` (eq. 25: ``g = [n; 0]`` for a point
        contact, ``g_j = [I; [p_j]×] n_j`` for several points),
        ``a_j = Ŵ⁻¹ B⁻¹ g_j`` and ``b_j = Wᵀ g_j``. Certification uses it
        (:class:`toolkit.analysis.robust.certify.RankOneBounder`): for
        ``k ≥ 0``, ``λ_min(sym(k a bᵀ)) ≥ −k ‖a/c − c b‖² / 4`` for any ``c > 0``.

        Returns
        -------
        list of (k, a, b)
            ``k`` [N/m]; ``a`` (6,) [m/(N·s) ×3, rad·m/(N·m·s) ×3]; ``b`` (6,) [1 ×3, m ×3] (the torque rows
            carry the lever arms of ``g``).
        """
        pts = self._contact_points(err)
        if self.contact.kind == "point":  # eq. (25): linear forces only, at the sensor origin
            k, n, p = pts[0]
            pts = [(k, n, 0.0 * p)]
        elif self.contact.kind != "multi-point":
            raise InputError(f"force sensor {self.name!r}: unknown contact model {self.contact.kind!r}")
        B_inv = damping_matrix(1.0 / np.asarray(damping, float))
        W = twist_transform(self.true_eTf(err))
        W_hat_inv = twist_transform(inv_transform(self.eTf))
        out = []
        for k, n, p in pts:
            g = point_wrench_map(p) @ n
            out.append((k, W_hat_inv @ (B_inv @ g), W.T @ g))
        return out

    def matrices(self, err: Mapping[str, Any] | None, damping: np.ndarray) -> dict[str, Any]:
        """``M`` (eq. 26), ``K`` (eq. 24), ``B``, ``W``, ``W_hat``.

        ``damping`` is the diagonal of the controller's ``B`` [N·s/m ×3,
        N·m·s/rad ×3] (:attr:`toolkit.paper.law.ControlLaw.damping`).
        """
        M = None
        for k, a, b in self.rank_one_terms(err, damping):  # Ŵ⁻¹ B⁻¹ K W = Σ_j k_j a_j b_jᵀ
            t = k * (a @ b.T) if bk.is_symbolic(a, b) else k * np.outer(a, b)
            M = t if M is None else M + t
        return {"M": M, "K": self.stiffness(err), "B": damping_matrix(damping),
                "W": twist_transform(self.true_eTf(err)), "W_hat": twist_transform(self.eTf)}

    def M(self, err: Mapping[str, Any] | None, damping: np.ndarray) -> Any:
        """``Ŵ_f⁻¹ B⁻¹ (∂τ/∂r) W_f`` (eq. 26; eq. 27 for a point contact), 6×6 [s⁻¹]."""
        return self.matrices(err, damping)["M"]


Subsystem = CameraSubsystem | ForceSubsystem
