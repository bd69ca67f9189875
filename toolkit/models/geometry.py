"""Rigid-body geometry: rotations, homogeneous transforms, twist transforms.

Conventions (written once, see ``docs/conventions.md``):

* ``aTb`` is the pose of frame *b* expressed in frame *a* (a 4×4 homogeneous
  matrix); ``aRb`` its rotation, ``atb`` its translation, so that a point
  ``bp`` in *b* is ``ap = aRb bp + atb``.
* Roll-pitch-yaw: ``R = Rz(yaw) Ry(pitch) Rx(roll)`` (angles in radians in
  every function; degrees appear only in files and reports).
* Twists are ``[v; ω]`` (linear first, as in the paper), wrenches ``[f; τ]``.
* ``twist_transform(eTs)`` is the paper's ``W`` (eq. 2): it maps the
  end-effector twist, expressed in the end-effector frame, to the twist of
  the rigidly attached sensor frame *s*, expressed in *s*.

Every function works on CasADi symbols and on plain numbers (see
:mod:`toolkit.models.backend`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from toolkit.models import backend as bk


def skew(p: Any) -> Any:
    """Skew-symmetric matrix ``[p]×`` with ``[p]× q = p × q``.

    Parameters
    ----------
    p : (3,) vector
    """
    x, y, z = p[0], p[1], p[2]
    return bk.mat([[0.0 * x, -z, y], [z, 0.0 * x, -x], [-y, x, 0.0 * x]])


def rotx(a: Any) -> Any:
    """Rotation about x by ``a`` [rad]."""
    c, s = bk.cos(a), bk.sin(a)
    return bk.mat([[1.0 + 0 * a, 0 * a, 0 * a], [0 * a, c, -s], [0 * a, s, c]])


def roty(a: Any) -> Any:
    """Rotation about y by ``a`` [rad]."""
    c, s = bk.cos(a), bk.sin(a)
    return bk.mat([[c, 0 * a, s], [0 * a, 1.0 + 0 * a, 0 * a], [-s, 0 * a, c]])


def rotz(a: Any) -> Any:
    """Rotation about z by ``a`` [rad]."""
    c, s = bk.cos(a), bk.sin(a)
    return bk.mat([[c, -s, 0 * a], [s, c, 0 * a], [0 * a, 0 * a, 1.0 + 0 * a]])


def rpy2r(roll: Any, pitch: Any, yaw: Any) -> Any:
    """Rotation from roll-pitch-yaw angles [rad]: ``Rz(yaw) Ry(pitch) Rx(roll)``.

    Examples
    --------
    >>> import numpy as np
    >>> np.allclose(rpy2r(0.0, 0.0, np.pi / 2) @ [1, 0, 0], [0, 1, 0])
    True
    """
    return rotz(yaw) @ roty(pitch) @ rotx(roll)


def angvec2r(thetau: Any) -> Any:
    """Rotation from the axis-angle vector ``θu`` [rad] (Rodrigues' formula).

    Numerically safe at ``θ = 0`` for numbers; for symbols the expression
    uses ``sin θ / θ`` written with a small offset-free series guard.
    """
    if bk.is_symbolic(thetau):
        import casadi as ca

        th2 = thetau[0] ** 2 + thetau[1] ** 2 + thetau[2] ** 2
        th = ca.sqrt(th2 + 1e-300)
        a = ca.if_else(th2 < 1e-12, 1 - th2 / 6, ca.sin(th) / th)
        b = ca.if_else(th2 < 1e-12, 0.5 - th2 / 24, (1 - ca.cos(th)) / (th2 + 1e-300))
        K = skew(thetau)
        return ca.SX.eye(3) + a * K + b * (K @ K) if isinstance(thetau, ca.SX) else ca.MX.eye(3) + a * K + b * (K @ K)
    tu = np.asarray(thetau, float)
    th = float(np.linalg.norm(tu))
    K = skew(tu)
    if th < 1e-8:
        return np.eye(3) + K + 0.5 * K @ K
    return np.eye(3) + np.sin(th) / th * K + (1 - np.cos(th)) / th**2 * (K @ K)


#: symbolic :func:`r2thetau`: below ``1 − cos θ`` of this, ``θ/sin θ = 1 + (1 − cos θ)/3`` (error < 1e-13)
_R2THETAU_SERIES = 1e-6


def r2thetau(R: Any) -> Any:
    """Axis-angle vector ``θu`` [rad] of a rotation matrix (θ ∈ [0, π]).

    Numbers: also near θ = π (the axis from the symmetric part). Symbols (CasADi): ``θu = θ/(2 sin θ) w``
    with ``w`` the skew part's vector, and its series near θ = 0 (differentiable there); not valid near
    θ = π.
    """
    if bk.is_symbolic(R):
        import casadi as ca

        c = ca.fmin(ca.fmax((R[0, 0] + R[1, 1] + R[2, 2] - 1.0) / 2.0, -1.0), 1.0)
        w = ca.vertcat(R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1])
        th = ca.acos(c)
        k = ca.if_else(1.0 - c < _R2THETAU_SERIES, 0.5 * (1.0 + (1.0 - c) / 3.0), th / (2.0 * ca.sin(th)), True)
        return k * w
    R = np.asarray(R, float)
    c = np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)
    th = float(np.arccos(c))
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if th < 1e-8:
        return 0.5 * w
    if np.pi - th < 1e-6:
        # axis from the symmetric part
        B = (R + np.eye(3)) / 2.0
        axis = np.sqrt(np.clip(np.diag(B), 0.0, None))
        i = int(np.argmax(axis))
        axis = B[:, i] / np.sqrt(B[i, i])
        return th * axis / np.linalg.norm(axis)
    return th / (2.0 * np.sin(th)) * w


def homogeneous(R: Any, t: Any) -> Any:
    """4×4 homogeneous transform ``[[R, t], [0, 1]]``."""
    if bk.is_symbolic(R, t):
        import casadi as ca

        kind = ca.MX if isinstance(R, ca.MX) or isinstance(t, ca.MX) else ca.SX
        return ca.vertcat(ca.horzcat(R, t), ca.horzcat(kind.zeros(1, 3), kind.ones(1, 1)))
    T = np.eye(4)
    T[:3, :3] = np.asarray(R, float)
    T[:3, 3] = np.asarray(t, float).reshape(3)
    return T


def rot(T: Any) -> Any:
    """Rotation block of a homogeneous transform."""
    return T[0:3, 0:3]


def transl(T: Any) -> Any:
    """Translation part of a homogeneous transform (a vector)."""
    if bk.is_symbolic(T):
        return T[0:3, 3]
    return np.asarray(T)[0:3, 3]


def pose(xyz: Any, rpy: Any) -> Any:
    """Homogeneous transform from a translation [m] and roll-pitch-yaw [rad]."""
    return homogeneous(rpy2r(rpy[0], rpy[1], rpy[2]), xyz)


def inv_transform(aTb: Any) -> Any:
    """Inverse ``bTa`` of a homogeneous transform (closed form)."""
    R = rot(aTb)
    t = transl(aTb)
    return homogeneous(R.T, -(R.T @ t))


def transform_point(aTb: Any, bp: Any) -> Any:
    """Point ``bp`` (in *b*) expressed in *a*: ``aRb bp + atb``."""
    return rot(aTb) @ bp + transl(aTb)


def twist_transform(eTs: Any) -> Any:
    """The paper's ``W`` (eq. 2): end-effector twist → sensor twist.

    For a sensor frame *s* rigidly attached to the end effector *e* with pose
    ``eTs`` (rotation ``eRs``, origin ``etc``), the sensor's twist in its own
    frame is ``v_s = W v_e`` with

    ``W = [[sRe, -sRe [ets]×], [0, sRe]]``,   ``sRe = eRsᵀ``.

    Twists are ``[v; ω]``.

    Parameters
    ----------
    eTs : (4, 4)
        Pose of the sensor in the end-effector frame.

    Returns
    -------
    (6, 6) matrix ``W``.
    """
    sRe = rot(eTs).T
    p = transl(eTs)
    Z = bk.zeros(3, 3, like=sRe)
    return bk.block([[sRe, -(sRe @ skew(p))], [Z, sRe]])


def wrench_transform(aTb: Any) -> Any:
    """Map a wrench ``[f; τ]`` expressed at frame *b* to frame *a*.

    ``w_a = [[aRb, 0], [[atb]× aRb, aRb]] w_b``; the transpose of
    ``twist_transform(bTa)``-style duality: ``w_aᵀ v_a = w_bᵀ v_b``.
    """
    R = rot(aTb)
    t = transl(aTb)
    Z = bk.zeros(3, 3, like=R)
    return bk.block([[R, Z], [skew(t) @ R, R]])
