"""The matrices a study samples for a system with 2.5-D cameras: local Jacobians near the goal.

With an intrinsic error a 2.5-D camera's estimated task has no Jacobian at
its goal (:mod:`toolkit.analysis.directional`): near it ``ê(x) ≈ g(x)``
with ``g`` positively homogeneous of degree one, so its derivative
``J(ξ) = ∂ê/∂x`` at ``x = hξ`` depends on the direction ``ξ`` only (for
``h → 0``) and ``g(ξ) = J(ξ) ξ`` (Euler). Near the goal the loop
``ẋ = −λ Σ κ_i ê_i(x)`` is then ``ẋ = −λ Σ κ_i J_i(x/‖x‖) x``: a linear loop
whose matrix switches with the direction of the error, among the family
``{J(ξ)}``. With exact intrinsics every ``J(ξ)`` is the one ``M`` (eq. 18).

The studies (:mod:`toolkit.study`: tune, check, contact) work on sets of
matrices ``M_i(θ_j)``, one per calibration error. For a system with 2.5-D
cameras a sample is a pair (θ, ξ): a *row* ``[θ, ξ]`` of ``dim + 6``
columns, and its matrices are every sensor's local Jacobian at the flange
displacement ``exp(h ξ)`` from the goal — the 2.5-D cameras' by CasADi's
derivative of their task expression (:meth:`CameraSubsystem.task_jacobian`,
checked against finite differences in tests/paper/test_jacobian_25d.py),
2-D cameras and force sensors their ``M_i(θ)`` at the goal. The positivity
test of a row is the directional one, ``ξᵀ Σ κ_i J_i(ξ) ξ = ξᵀ g(ξ)`` (V = ½‖x‖²
decreases near the goal; the frozen-family ``λ_min(sym Σ κ J) > 0`` would be
stronger than needed); the sampled-data limits of λ computed per frozen ``J``
are the 2-D analysis applied to each local linearisation (an approximation,
stated in docs/tuning.md §5b).

:func:`sample_rows` builds the rows from calibration errors,
:meth:`toolkit.paper.system.System.evaluate` evaluates them.
"""

from __future__ import annotations

import hashlib
import itertools

import casadi as ca
import numpy as np
from scipy.stats import norm, qmc

from toolkit.errors import InputError
from toolkit.models.geometry import angvec2r, homogeneous

#: distance of the local Jacobians from the goal [m, rad] (the family's limit h → 0 is met to O(h))
LOCAL_STEP = 1e-3
#: directions per calibration error in a study's sample set (consecutive points of one Sobol sequence, so
#: that the set's directions differ from θ to θ)
LOCAL_DIRECTIONS = 4
#: columns a row adds to θ: the unit twist ξ = [v; ω]
DIRECTION_COLUMNS = 6

_CACHE: dict[bytes, np.ndarray] = {}
_CACHE_MAX = 200_000


def local_directions(n: int = LOCAL_DIRECTIONS, seed: int = 0) -> np.ndarray:
    """``n`` unit twists spread over the 5-sphere (scrambled Sobol through the normal's inverse CDF) [-].

    No coordinate axes: with a fronto-parallel target the axis directions lie on the sets where the 2.5-D
    task's decomposition has no derivative (docs/robustness.md).
    """
    m = int(np.ceil(np.log2(max(int(n), 1))))
    z = norm.ppf(np.clip(qmc.Sobol(6, scramble=True, seed=seed + 101).random_base2(m)[: max(int(n), 1)],
                         1e-12, 1 - 1e-12))
    return z / np.linalg.norm(z, axis=1, keepdims=True)


def sample_rows(system, thetas: np.ndarray, directions: np.ndarray | None = None, seed: int = 0) -> np.ndarray:
    """Rows ``[θ, ξ]`` (``N·K × (dim + 6)``): each calibration error with ``K`` directions.

    Default: :data:`LOCAL_DIRECTIONS` per θ, the consecutive points of one sequence of
    :func:`local_directions` (every θ gets other directions); given ``directions`` (K × 6): the same ones
    for every θ. ``seed``: of the direction sequence (sets of rows built separately, e.g. worst cases, use
    another).

    A system without 2.5-D cameras gets ``thetas`` back unchanged (its samples are calibration errors).
    """
    th = np.atleast_2d(np.asarray(thetas, float))
    if not system.has_25d:
        return th
    if th.shape[1] == system.box.dim + DIRECTION_COLUMNS:
        return th
    if th.shape[1] != system.box.dim:
        raise InputError(f"calibration errors must have {system.box.dim} columns, got {th.shape[1]}")
    if directions is None:      # different directions for every θ: the set covers the sphere with few per θ
        D = local_directions(LOCAL_DIRECTIONS * th.shape[0], seed) if th.shape[0] else np.zeros((0, 6))
        return np.hstack([np.repeat(th, LOCAL_DIRECTIONS, axis=0), D])
    D = np.atleast_2d(np.asarray(directions, float))
    return np.hstack([np.repeat(th, D.shape[0], axis=0), np.tile(D, (th.shape[0], 1))])


def rows_theta(system, rows: np.ndarray) -> np.ndarray:
    """The calibration errors θ of sample rows (the first ``dim`` columns)."""
    return np.atleast_2d(np.asarray(rows, float))[:, : system.box.dim]


def _camera_key(cam, err: dict, xi: np.ndarray, h: float) -> bytes:
    d = hashlib.sha1()
    for a in (cam.intrinsics.matrix(), cam.eTc, cam.target_cTo, cam.target_points):
        d.update(np.ascontiguousarray(np.asarray(a, float)).tobytes())
    d.update(repr((cam.name, cam.features, cam.depth, sorted((k, float(v)) for k, v in err.items()), h)).encode())
    d.update(np.ascontiguousarray(xi, float).tobytes())
    return d.digest()


def camera_local_jacobians(cam, err: dict, directions: np.ndarray, h: float = LOCAL_STEP) -> np.ndarray:
    """``J(ξ_k)`` (K × 6 × 6) of a 2.5-D camera at calibration error ``err``: ``∂ê/∂ξ`` at the flange
    displacement ``exp(h ξ_k)`` from the goal (twist in the current flange frame, as ``M``).

    One CasADi function of the displacement per calibration error, mapped over the directions; cached by
    content (the studies evaluate the same rows several times while the design changes).
    """
    D = np.atleast_2d(np.asarray(directions, float))
    keys = [_camera_key(cam, err, xi, h) for xi in D]
    out = np.empty((D.shape[0], 6, 6))
    todo = [k for k, key in enumerate(keys) if key not in _CACHE]
    if todo:
        xi = ca.SX.sym("xi", 6)
        eTe = homogeneous(angvec2r(h * xi[3:6]), h * xi[0:3])
        J = cam.task_jacobian(err, cam.desired_in_current(err, eTe))
        F = ca.Function("J25", [xi], [ca.reshape(J, 36, 1)])
        res = np.asarray(F.map(len(todo))(D[todo].T), float)          # 36 × n, column-major 6×6 blocks
        if len(_CACHE) > _CACHE_MAX:
            _CACHE.clear()
        for j, k in enumerate(todo):
            _CACHE[keys[k]] = res[:, j].reshape(6, 6, order="F")
    for k, key in enumerate(keys):
        out[k] = _CACHE[key]
    return out


def local_matrices(system, rows: np.ndarray, h: float = LOCAL_STEP) -> dict[str, np.ndarray]:
    """Every output's matrix at each row ``[θ, ξ]``: ``{name: (R, 6, 6)}`` in ``system.output_names`` order.

    2.5-D cameras: :func:`camera_local_jacobians`; 2-D cameras and force sensors: ``M_i(θ)`` at the goal
    (smooth there); combinations ``Σ κ_i`` of those.
    """
    R = np.atleast_2d(np.asarray(rows, float))
    dim = system.box.dim
    if R.shape[1] != dim + DIRECTION_COLUMNS:
        raise InputError(f"system {system.name!r} has 2.5-D cameras: its samples are rows [θ, ξ] of "
                         f"{dim + DIRECTION_COLUMNS} columns (toolkit.paper.local25d.sample_rows), got {R.shape[1]}")
    out = {n: np.empty((R.shape[0], 6, 6)) for n in system.subsystems}
    # rows with the same θ are consecutive in a sample set (sample_rows): group them
    th = R[:, :dim]
    starts = [0] + [i for i in range(1, len(R)) if not np.array_equal(th[i], th[i - 1])] + [len(R)]
    for a, b in itertools.pairwise(starts):
        errs = system.split(th[a])
        for n, s in system.subsystems.items():
            if s.kind == "camera" and s.is_25d:
                out[n][a:b] = camera_local_jacobians(s, errs[n], R[a:b, dim:], h)
            else:
                out[n][a:b] = np.asarray(system.subsystem_M(n, errs[n]), float)
    for c, w in system.combinations.items():
        out[c] = sum(float(k) * out[s] for s, k in w.items())
    return {n: out[n] for n in system.output_names}
