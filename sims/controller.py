"""The paper's controller inside the simulation (eq. 10-11, 26, §5.1, §5.2).

It sees only measured pixels and wrenches and the design's estimates:

* per camera ``ê_i = Ŵ_i⁻¹ L̂_i⁺ (ŝ_i − ŝ_i*)`` with ``ŝ = Â⁻¹ (u, v, 1)``
  (``L̂_i = L̂_i*`` as in the paper, or the current / mean one: the design's
  interaction choice)
  and ``ŝ*`` taught by showing (:class:`toolkit.paper.law.CameraLaw`);
* the force task ``ê_f = Ŵ_f⁻¹ B⁻¹ dz(τ)`` (:class:`toolkit.paper.law.ForceLaw`);
* ``v_r = −λ Σ κ_i ê_i`` with the design's κ
  (:meth:`toolkit.paper.ControlLaw.velocity`, the one implementation), multi-rate: camera tasks are
  refreshed after each vision cycle, the force task every force period, and
  the sum is held in between (zero-order hold);
* camera selection of §5.1 when a target is not visible; a sensor failing
  mid-task gets κ = 0 and the remaining weights are renormalised (§2,
  :func:`toolkit.paper.renormalize`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from toolkit.errors import InputError
from toolkit.paper import CameraLaw, ControlLaw, ForceLaw, renormalize

SELECTION_MODES = ("fov", "sequential", "all")


@dataclass(frozen=True, eq=False)
class CameraChannel:
    """Constant part of one camera in the controller.

    Parameters
    ----------
    name : str
    A_hat_inv : (3, 3) ndarray
        Inverse of the ESTIMATED intrinsics.
    law : CameraLaw
        ``C = Ŵ⁻¹ L̂*⁺`` and the taught ``ŝ*`` (normalized, with Â).
    uv_star : (p, 2) ndarray
        Taught desired pixels (for the pixel error and the stop test).
    """

    name: str
    A_hat_inv: np.ndarray
    law: CameraLaw
    uv_star: np.ndarray

    def normalized(self, uv: np.ndarray) -> np.ndarray:
        """``ŝ = [x1 y1 …]`` from pixels with the ESTIMATED intrinsics."""
        Ai = self.A_hat_inv
        y = Ai[1, 1] * uv[:, 1] + Ai[1, 2]
        x = Ai[0, 0] * uv[:, 0] + Ai[0, 1] * uv[:, 1] + Ai[0, 2]
        return np.column_stack([x, y]).reshape(-1)


@dataclass
class ControllerState:
    """Working state (changes every tick)."""

    tasks: dict = field(default_factory=dict)        # sensor → ê_i (6,)
    pixel_error: dict = field(default_factory=dict)  # camera → max |uv − uv*| [px]
    visible: dict = field(default_factory=dict)      # camera → bool
    failed: set = field(default_factory=set)
    active: dict = field(default_factory=dict)       # sensor → effective κ
    v_r: np.ndarray = field(default_factory=lambda: np.zeros(6))


class Controller:
    """Multi-rate paper law.

    Parameters
    ----------
    cameras : dict name → CameraChannel
    force : dict name → ForceLaw
    weights : dict sensor → κ (the design's combination)
    gain : float
        λ [1/s].
    epsilon_px : float
        Convergence threshold of a camera (§5.1) [px].
    selection : {"fov", "sequential", "all"}
        §5.1 algorithm 2 (converged + visible cameras), algorithm 1 (converged
        + the one nearest to convergence), or every visible camera.
    adaptive : dict or None
        ``{"lambda_0", "lambda_inf", "slope_0"}``: the design's adaptive gain
        λ(‖ê‖∞) (:func:`toolkit.paper.adaptive_gain`) replaces ``gain``.
    law : toolkit.paper.ControlLaw, optional
        The design's control law (its gain or adaptive law; ``gain`` and
        ``adaptive`` are then ignored). The simulation passes the design's own
        ``design.law`` (or a copy with an overridden fixed gain).
    """

    def __init__(self, cameras: dict, force: dict, weights: dict, gain: float | None = None,
                 epsilon_px: float = 1.0, selection: str = "fov", adaptive: dict | None = None,
                 law: ControlLaw | None = None):
        if selection not in SELECTION_MODES:
            raise InputError(f"selection must be one of {SELECTION_MODES}, got {selection!r}")
        self.cameras = {n: c for n, c in cameras.items() if weights.get(n, 0.0) > 0}
        self.force = {n: f for n, f in force.items() if weights.get(n, 0.0) > 0}
        self.weights = {n: float(k) for n, k in weights.items() if k > 0}
        if law is None:
            if gain is None:
                raise InputError("Controller: give the design's law, or a gain")
            law = ControlLaw(gain=float(gain), weights={}, adaptive=dict(adaptive) if adaptive else None)
        self.law = law
        self.eps = float(epsilon_px)
        self.selection = selection
        self.state = ControllerState()
        self._seq_selected: set = set()

    # -- sensor updates ------------------------------------------------
    def on_images(self, images: dict) -> None:
        """New vision cycle: ``images[name] = (uv (p, 2), all_seen[, z_hat (p,)])``.

        ``z_hat``, the current estimated depths [m], is needed when the
        design's interaction choice is ``current`` or ``mean``.
        """
        st = self.state
        for n, ch in self.cameras.items():
            if n in st.failed or n not in images:
                continue
            uv, seen, *z = images[n]
            st.visible[n] = seen
            if seen:
                st.pixel_error[n] = float(np.abs(uv - ch.uv_star).max())
                st.tasks[n] = ch.law.task(ch.normalized(uv), z[0] if z else None)
            else:
                st.tasks.pop(n, None)
        self._select()

    def on_wrench(self, name: str, tau: np.ndarray) -> None:
        """New force sample ``τ = [f; t]`` (sensor frame)."""
        if name in self.force and name not in self.state.failed:
            self.state.tasks[name] = self.force[name].task(tau)
            self._combine()

    def fail(self, name: str) -> None:
        """Sensor ``name`` failed: κ = 0, the others renormalised."""
        self.state.failed.add(name)
        self.state.tasks.pop(name, None)
        self._select()

    # -- §5.1 selection and eq. (10-11) ---------------------------------
    def cameras_converged(self) -> bool:
        """Every camera with κ > 0 that has not failed is below ε."""
        st = self.state
        live = [n for n in self.cameras if n not in st.failed]
        return bool(live) and all(st.visible.get(n, False) and st.pixel_error.get(n, np.inf) <= self.eps for n in live)

    def _select(self) -> None:
        st = self.state
        cams = [n for n in self.cameras if n not in st.failed and st.visible.get(n, False)]
        if self.selection == "sequential" and cams:
            conv = {n for n in cams if st.pixel_error[n] <= self.eps}
            rest = [n for n in cams if n not in conv]
            chosen = set(conv) | set(self._seq_selected & set(cams))
            if rest and not (set(rest) & chosen):
                chosen.add(min(rest, key=lambda n: st.pixel_error[n]))
            self._seq_selected = chosen
            cams = [n for n in cams if n in chosen]
        k = {n: self.weights[n] for n in cams}
        for n in self.force:
            if n not in st.failed:
                k[n] = self.weights[n]
        st.active = renormalize(k)
        self._combine()

    def _combine(self) -> None:
        st = self.state
        st.v_r = self.law.velocity(st.active, st.tasks)

    @property
    def v_r(self) -> np.ndarray:
        """Commanded end-effector twist ``[v; ω]`` (flange frame) [m/s, rad/s]."""
        return self.state.v_r

    def reweight_cameras(self, favour: str, share: float = 0.8) -> dict:
        """§3 remedy for a local minimum (ê = 0 with ê_i ≠ 0): a new set of
        camera weights favouring camera ``favour`` (``share`` of the camera
        total), the force weights unchanged. Returns the new weights."""
        cams = [n for n in self.cameras if n not in self.state.failed]
        total = sum(self.weights[n] for n in cams)
        if len(cams) < 2 or favour not in cams:
            return dict(self.weights)
        rest = (1.0 - share) * total / (len(cams) - 1)
        for n in cams:
            self.weights[n] = share * total if n == favour else rest
        self._select()
        return dict(self.weights)

    def any_camera_active(self) -> bool:
        return any(n in self.state.active for n in self.cameras)


def make_force_law(damping: np.ndarray, dead_zone: np.ndarray, eTf_hat: np.ndarray, use_dead_zone: bool = True) -> ForceLaw:
    """The design's force law (``C = Ŵ_f⁻¹ B⁻¹``), optionally without dead-zone."""
    dz = np.asarray(dead_zone, float) if use_dead_zone else np.zeros(6)
    return ForceLaw.from_design(np.asarray(damping, float), dz, eTf_hat)
