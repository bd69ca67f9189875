"""Eq. 19–23 for 2.5-D cameras: ``ê_i = E_i e_i``, the combined ``E`` and the bias ``b_e``.

§4.1.2: with 2.5-D features each camera's estimated task is ``ê_i = E_i e_i`` (eq. 19), ``e_i`` the task a
perfectly calibrated controller would compute. The global task ``e = K e'`` (eq. 20, ``K = [κ_1 I … κ_N I]``)
gives ``ê = E e + b_e`` with ``E = Σ κ_i² E_i / Σ κ_i²`` (eq. 22) and the bias ``b_e`` of eq. 23, which the
paper neglects ("at the convergence, E_i = I₆ and b_e = 0").

Here, at a pose of the flange, ``E_i`` is the linear map between the two tasks' increments,
``E_i = (∂ê_i/∂ξ)(∂e_i/∂ξ)⁻¹`` (ξ a flange twist; the derivatives by CasADi,
:meth:`toolkit.paper.CameraSubsystem.task_jacobian`), with ``e_i`` the task of the same camera whose estimates
are the true values (intrinsics, hand-eye pose, ``d*``). Then ``E`` follows eq. 22 and
``b_e = ê − E e`` (eq. 22 read as the definition of ``b_e``; eq. 23 is its value for the null-space
components ``φ_i`` of ``e'``). At the goal ``∂e_i/∂ξ = I``, so ``E_i`` is the camera's ``M_i`` there
(:meth:`~toolkit.paper.CameraSubsystem.M_25d`): it is ``I₆`` only without calibration error; the bias is 0
at the goal because every ``e_i`` and ``ê_i`` is. Numeric; where the task has no derivative (an intrinsic
error at the goal) this raises :class:`~toolkit.errors.InputError`.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from toolkit.errors import InputError
from toolkit.models.camera import Intrinsics
from toolkit.models.geometry import angvec2r, homogeneous
from toolkit.paper.system import System


def true_camera(system: System, name: str, err: dict):
    """The camera ``name`` whose estimated intrinsics, hand-eye pose and depth are the true ones under ``err``."""
    c = system.cameras[name]
    A = np.asarray(c.true_intrinsic_matrix(err), float)
    K = Intrinsics(float(A[0, 0]), float(A[1, 1]), float(A[0, 2]), float(A[1, 2]), float(A[0, 1]))
    return dataclasses.replace(c, intrinsics=K, eTc=np.asarray(c.true_eTc(err), float))


def task_bias(system: System, output: str, theta: np.ndarray, p: np.ndarray) -> dict:
    """``E_i``, ``E``, ``b_e`` of eq. 19–23 at the flange displacement ``p = (t [m], θu [rad])`` from the goal.

    Parameters
    ----------
    system : System
    output : str
        A 2.5-D camera or a combination of cameras (at least one 2.5-D).
    theta : (dim,) array
        Calibration error (file units).
    p : (6,) array
        ``e*Te`` of the current flange in the desired one (0: the goal).

    Returns
    -------
    dict
        ``E_i`` {camera: 6×6}, ``E`` (6×6), ``e`` and ``e_hat`` (6,), ``b_e`` (6,), ``bias_ratio``
        (``‖b_e‖/‖ê‖``, 0 at the goal), ``E_minus_I`` (largest ``‖E_i − I‖₂``).
    """
    w = dict(system.combinations.get(output, {output: 1.0}))
    if not all(n in system.cameras for n in w) or not any(system.cameras[n].is_25d for n in w):
        raise InputError(f"eq. 19-23: {output!r} must be a 2.5-D camera or a combination of cameras with one")
    errs = system.split(np.asarray(theta, float))
    X = np.asarray(homogeneous(angvec2r(p[3:]), p[:3]), float)
    at_goal = not np.any(p)
    Ei, e, e_hat = {}, np.zeros(6), np.zeros(6)
    for n in w:
        c, err = system.cameras[n], {k: float(v) for k, v in errs[n].items()}
        cTcs = c.desired_in_current(err, X)
        t = true_camera(system, n, err)
        if at_goal:
            J_hat, J = np.asarray(c.M(err), float), np.asarray(t.M({}), float)
            ei = ehi = np.zeros(6)
        else:
            J_hat, J = c.task_jacobian(err, cTcs), t.task_jacobian({}, cTcs)
            ei, ehi = np.asarray(t.task_function({}, cTcs), float), np.asarray(c.task_function(err, cTcs), float)
        Ei[n] = J_hat @ np.linalg.inv(J)
        e, e_hat = e + w[n] * ei, e_hat + w[n] * ehi
    k2 = sum(k * k for k in w.values())
    E = sum(w[n] ** 2 * Ei[n] for n in w) / k2
    b = e_hat - E @ e
    ne = float(np.linalg.norm(e_hat))
    return {"E_i": Ei, "E": E, "e": e, "e_hat": e_hat, "b_e": b, "bias_ratio": float(np.linalg.norm(b) / ne) if ne > 0 else 0.0,
            "E_minus_I": float(max(np.linalg.norm(M - np.eye(6), 2) for M in Ei.values()))}
