"""Contact stiffness models: the force subsystem's interaction matrix (eq. 24-25).

The force signal is the wrench ``τ = [f; t]`` the tool exerts on the
environment, expressed in the force-sensor frame. For small elastic
deformations ``∂τ/∂r = K``, with ``r`` the sensor-frame displacement
``[δp; δθ]`` (same ordering as twists).

* Frictionless point contact, linear forces only (eq. 25):
  ``K = [[k n nᵀ, 0], [0, 0]]``.
* General multi-point contact: a point ``p_j`` (sensor frame) with unit
  normal ``n_j`` and stiffness ``k_j`` moves by ``G_jᵀ r`` with
  ``G_j = [I; [p_j]×]`` (the point's wrench map), pushes with
  ``f_j = k_j n_j n_jᵀ G_jᵀ r`` and contributes the wrench ``G_j f_j``,
  so ``K = Σ_j k_j G_j n_j n_jᵀ G_jᵀ``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from toolkit.models import backend as bk

from .geometry import skew


@dataclass(frozen=True)
class ContactPoint:
    """One elastic, frictionless contact point.

    Parameters
    ----------
    position : (3,) array
        Point in the force-sensor frame [m].
    normal : (3,) array
        Unit normal along which the tool pushes [-].
    stiffness : float
        Normal stiffness ``k`` [N/m].
    """

    position: tuple[float, float, float]
    normal: tuple[float, float, float]
    stiffness: float


@dataclass(frozen=True)
class PegInHole:
    """The work piece of the insertion task (§5.2): a square peg into a chamfered square hole.

    One description for the contact-phase analysis
    (:mod:`toolkit.analysis.contact_phase`) and the DART world (``sims/world.py``).
    Lengths in metres; the peg's axis is the force sensor's z axis, which is the
    hole's axis at the desired (taught) pose.

    Parameters
    ----------
    peg_side : float
        Side of the square peg [m].
    tip_offset : float
        Distance from the force sensor's origin to the peg's tip along its axis [m].
    chamfer : float
        Size of the 45° chamfer at the hole's entrance [m].
    clearance : float
        Hole side minus peg side [m].
    insertion_depth : float
        Depth of the peg's tip below the hole's top face at the desired pose [m].
    hole_depth : float
        Depth of the hole [m].
    """

    peg_side: float = 0.030
    tip_offset: float = 0.100
    chamfer: float = 0.003
    clearance: float = 0.1e-3
    insertion_depth: float = 0.025
    hole_depth: float = 0.040

    @property
    def lead_in(self) -> float:
        """Largest lateral offset of the peg's axis that still lands on the chamfer [m].

        ``chamfer + clearance / 2``: beyond it the peg's edge lands on the top face.
        """
        return self.chamfer + 0.5 * self.clearance


@dataclass(frozen=True)
class ContactModel:
    """The world's contact (a *true* quantity; the controller never uses it).

    Parameters
    ----------
    kind : {"point", "multi-point"}
        ``point``: eq. (25), linear forces only, one point at the sensor
        origin. ``multi-point``: full wrench from several points.
    points : tuple of ContactPoint
    friction : float
        Coulomb coefficient μ [-] (used by the dead-zone analysis, eq. 28).
    work_piece : PegInHole
        The insertion's peg and hole (the contact-phase analysis and the simulation).
    """

    kind: str
    points: tuple[ContactPoint, ...] = field(default_factory=tuple)
    friction: float = 0.0
    work_piece: PegInHole = field(default_factory=PegInHole)


def point_wrench_map(p: Any) -> Any:
    """``G = [I; [p]×]`` (6×3): force at point ``p`` → wrench at the origin."""
    return bk.vstack([bk.eye(3, like=p), skew(p)])


def point_contact_stiffness(k: Any, n: Any) -> Any:
    """Eq. (25) embedded in 6×6: ``[[k n nᵀ, 0], [0, 0]]`` [N/m]."""
    nnT = k * (n @ n.T) if bk.is_symbolic(n) else k * np.outer(n, n)
    Z = bk.zeros(3, 3, like=nnT)
    return bk.block([[nnT, Z], [Z, Z]])


def multipoint_contact_stiffness(ks: Sequence[Any], ns: Sequence[Any], ps: Sequence[Any]) -> Any:
    """``K = Σ k_j G_j n_j n_jᵀ G_jᵀ`` (6×6) for the full wrench."""
    K = None
    for k, n, p in zip(ks, ns, ps):
        G = point_wrench_map(p)
        g = G @ n if bk.is_symbolic(G, n) else G @ np.asarray(n)
        term = k * (g @ g.T) if bk.is_symbolic(g) else k * np.outer(g, g)
        K = term if K is None else K + term
    return K


def damping_matrix(b: Any) -> Any:
    """Diagonal damping ``B`` from its six entries (N·s/m ×3, N·m·s/rad ×3)."""
    if bk.is_symbolic(b):
        import casadi as ca

        return ca.diag(b)
    return np.diag(np.asarray(b, float))

