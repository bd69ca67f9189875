"""Mitsubishi PA-10 (7 axes), variant A, built in code for dartpy 6.20.

Variant A kinematics (see ``sims/README.md`` for the sources): base→shoulder
0.317 m, upper arm 0.450 m, forearm 0.480 m, wrist→flange 0.070 m; joint axes
S1 (z), S2 (y, pitch), S3 (z), E1 (y), E2 (z), W1 (y), W2 (z). At ``q = 0``
the arm stands straight up along the world z axis and the flange frame is
the world frame translated to ``(0, 0, 1.317)``.

Masses are the Choreonoid/MHI figures; link inertias are ESTIMATED from solid
cylinders of the link dimensions (the public tensors are placeholders). Joint
limits are Choreonoid's; torque limits are the software caps of a public
torque-mode controller; velocity limits are ESTIMATED (no datasheet found).

Only the tool and the work piece carry collision shapes (the arm links are
visual only): the scenarios never bring the links near anything, and this
keeps the collision detector's work to the peg and the hole.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import dartpy as dart
import numpy as np

#: Torsional stiffness of the seven joints' harmonic drives [N·m/rad], S1 … W2. ESTIMATE: no PA-10
#: datasheet figure was found; these are the order of magnitude of harmonic-drive catalogue stiffnesses
#: (K3 region) for units of the PA-10's torque classes (200, 200, 80, 80, 15, 15, 10 N·m), used by the
#: ``elastic_arm`` option of an episode only.
JOINT_STIFFNESS_ESTIMATE = np.array([5.4e4, 5.4e4, 2.5e4, 2.5e4, 6.7e3, 6.7e3, 4.7e3])

#: Permutation turning DART's spatial [ω; v] rows into the paper's [v; ω].
DART_TO_PAPER = np.array([3, 4, 5, 0, 1, 2])


@dataclass(frozen=True)
class LinkSpec:
    """One moving link of the arm.

    Parameters
    ----------
    name : str
        Joint name (S1 … W2); the link is named ``<name>_link``.
    axis : (3,) tuple
        Joint axis in the parent link frame.
    offset : float
        Joint origin along the parent frame's z axis [m] (the arm is straight
        up at q = 0, so every offset is along z).
    mass : float
        Link mass [kg] (Choreonoid "data provided by MHI").
    length : float
        Link length used for the ESTIMATED inertia and the visual [m].
    radius : float
        Radius of the ESTIMATED solid-cylinder inertia [m].
    q_limit : float
        Symmetric joint limit [rad].
    torque_limit : float
        Actuator torque limit [N·m].
    velocity_limit : float
        Joint speed limit [rad/s] (ESTIMATED).
    rotor_inertia : float
        Rotor inertia reflected at the joint [kg·m²].
    """

    name: str
    axis: tuple
    offset: float
    mass: float
    length: float
    radius: float
    q_limit: float
    torque_limit: float
    velocity_limit: float
    rotor_inertia: float


def _deg(x: float) -> float:
    return float(np.deg2rad(x))


@dataclass(frozen=True)
class PA10Spec:
    """Variant A of the PA-10 (all lengths in m, masses in kg)."""

    variant: str = "A"
    base_to_shoulder: float = 0.317
    upper_arm: float = 0.450
    forearm: float = 0.480
    wrist_to_flange: float = 0.070
    base_mass: float = 3.04
    links: tuple = field(default_factory=lambda: (
        # name, axis, offset along parent z, mass, length, radius, limit, torque, vel, rotor
        LinkSpec("S1", (0, 0, 1), 0.000, 9.78, 0.317, 0.080, _deg(177), 200.0, 1.0, 3.0e-4),
        LinkSpec("S2", (0, 1, 0), 0.317, 8.41, 0.225, 0.070, _deg(94), 200.0, 1.0, 3.0e-4),
        LinkSpec("S3", (0, 0, 1), 0.225, 3.52, 0.225, 0.060, _deg(174), 80.0, 2.0, 8.5e-5),
        LinkSpec("E1", (0, 1, 0), 0.225, 4.31, 0.240, 0.060, _deg(137), 80.0, 2.0, 8.5e-5),
        LinkSpec("E2", (0, 0, 1), 0.240, 3.45, 0.240, 0.050, _deg(255), 15.0, np.pi, 2.3e-6),
        LinkSpec("W1", (0, 1, 0), 0.240, 1.46, 0.070, 0.045, _deg(165), 15.0, np.pi, 2.3e-6),
        LinkSpec("W2", (0, 0, 1), 0.000, 0.24, 0.070, 0.040, _deg(255), 10.0, np.pi, 2.3e-6),
    ))

    @property
    def n(self) -> int:
        """Number of arm joints (7)."""
        return len(self.links)

    @property
    def q_lower(self) -> np.ndarray:
        return -np.array([l.q_limit for l in self.links])

    @property
    def q_upper(self) -> np.ndarray:
        return np.array([l.q_limit for l in self.links])

    @property
    def torque_limits(self) -> np.ndarray:
        return np.array([l.torque_limit for l in self.links])

    @property
    def velocity_limits(self) -> np.ndarray:
        return np.array([l.velocity_limit for l in self.links])


def cylinder_inertia(m: float, r: float, h: float) -> np.ndarray:
    """ESTIMATED inertia (3×3, about the COM, axis z) of a solid cylinder.

    Parameters
    ----------
    m : float
        Mass [kg].
    r, h : float
        Radius and height [m].
    """
    ixx = m * (3.0 * r * r + h * h) / 12.0
    izz = 0.5 * m * r * r
    return np.diag([ixx, ixx, izz])


def box_inertia(m: float, size) -> np.ndarray:
    """Inertia (3×3, about the COM) of a solid box of side lengths ``size`` [m]."""
    a, b, c = size
    return m / 12.0 * np.diag([b * b + c * c, a * a + c * c, a * a + b * b])


def _iso(t=(0.0, 0.0, 0.0), R=None) -> dart.math.Isometry3:
    T = np.eye(4)
    if R is not None:
        T[:3, :3] = R
    T[:3, 3] = t
    return dart.math.Isometry3(T)


def build_pa10(spec: PA10Spec = PA10Spec(), name: str = "pa10"):
    """Build the arm as a DART skeleton with SERVO joints.

    Returns
    -------
    skel : dart.dynamics.Skeleton
        Root welded to the world at the origin; dofs 0…6 are S1…W2.
    flange : dart.dynamics.BodyNode
        The end-effector (flange) body, frame ``e`` of the paper: origin on the
        W2 axis 0.070 m past W1, axes parallel to the world at ``q = 0``.
    """
    skel = dart.dynamics.Skeleton(name)
    _, base = skel.createWeldJointAndBodyNodePair(None)
    base.setName("base_link")
    base.setInertia(dart.dynamics.Inertia(spec.base_mass, [0, 0, -0.05], cylinder_inertia(spec.base_mass, 0.1, 0.1)))
    parent = base
    for l in spec.links:
        j, b = skel.createRevoluteJointAndBodyNodePair(parent)
        j.setName(l.name)
        b.setName(l.name + "_link")
        j.setAxis(np.array(l.axis, float))
        j.setTransformFromParentBodyNode(_iso((0.0, 0.0, l.offset)))
        com = [0.0, 0.0, 0.5 * l.length]
        b.setInertia(dart.dynamics.Inertia(l.mass, com, cylinder_inertia(l.mass, l.radius, l.length)))
        j.setActuatorType(dart.dynamics.ActuatorType.SERVO)
        j.setForceUpperLimit(0, l.torque_limit)
        j.setForceLowerLimit(0, -l.torque_limit)
        j.setVelocityUpperLimit(0, l.velocity_limit)
        j.setVelocityLowerLimit(0, -l.velocity_limit)
        j.setPositionUpperLimit(0, l.q_limit)
        j.setPositionLowerLimit(0, -l.q_limit)
        j.setLimitEnforcement(True)
        # visual only (see the module docstring)
        sn = b.createShapeNode(dart.dynamics.CylinderShape(l.radius, max(l.length, 0.02)))
        sn.setRelativeTransform(_iso(com))
        sn.createVisualAspect()
        parent = b
    for i, l in enumerate(spec.links):
        dof = skel.getDof(i)
        if hasattr(dof, "setRotorInertia"):
            dof.setRotorInertia(l.rotor_inertia)
    jf, flange = skel.createWeldJointAndBodyNodePair(parent)
    jf.setName("flange_weld")
    flange.setName("flange")
    jf.setTransformFromParentBodyNode(_iso((0.0, 0.0, spec.wrist_to_flange)))
    flange.setInertia(dart.dynamics.Inertia(0.05, [0, 0, 0], box_inertia(0.05, (0.06, 0.06, 0.01))))
    return skel, flange
