"""The simulated world: the PA-10, its compliant wrist F/T mount, the tool and
the work piece (a chamfered square hole made of boxes).

The world owns the truth (true sensor poses, true contact). Frames:

* ``w``: world, at the PA-10 base, z up;
* ``e``: end effector = the flange body (:func:`sims.pa10.build_pa10`);
* ``f``: force sensor, ``eTf`` TRUE; a free joint with springs sits there
  (the "slightly compliant F/T mount" of ``shared/notes/dartpy.md``) and the
  tool body hangs from it;
* ``h``: hole frame, at the centre of the hole's top face, z into the hole.

DART's spatial vectors are ``[ω; v]``; conversions to the paper's ``[v; ω]``
happen only in this module and in :mod:`sims.sensors` (the simulation
boundary).
"""

from __future__ import annotations

from dataclasses import dataclass

import dartpy as dart
import numpy as np

from toolkit.errors import SimulationError
from toolkit.models import PegInHole, rotx, roty

from .pa10 import DART_TO_PAPER, PA10Spec, _iso, box_inertia, build_pa10

#: Peg/hole Coulomb friction μ [-] of a world built without an explicit
#: ``PegHoleSpec.friction`` (the default system's ``contact.friction``).
#: Episodes never use it when the system has a force sensor: they take μ from
#: the design (:func:`sims.loop.tool_friction`).
DEFAULT_FRICTION = 0.3


@dataclass(frozen=True)
class MountSpec:
    """Compliant F/T mount between flange and tool (free joint with springs).

    Parameters
    ----------
    k_lin, k_rot : float
        Spring stiffness [N/m], [N·m/rad] (dartpy.md: 2e5, 2e3).
    c_lin, c_rot : float
        Damping [N·s/m], [N·m·s/rad] (light, about 0.5 of critical).
    """

    k_lin: float = 2.0e5
    k_rot: float = 2.0e3
    c_lin: float = 300.0
    c_rot: float = 1.5


#: the system file's default work piece (one description with the analysis, toolkit.models.PegInHole)
_WP = PegInHole()


@dataclass(frozen=True)
class PegHoleSpec:
    """Square peg and its chamfered square hole (boxes only, see dartpy.md).

    Parameters
    ----------
    peg_side : float
        Side of the square peg [m].
    peg_length : float
        Length of the peg [m].
    peg_offset : float
        Distance from the sensor origin to the peg's root along f z [m].
    clearance : float
        Hole side minus peg side [m] (0.1 mm: 0.05 mm per side).
    hole_depth : float
        Depth of the hole walls [m].
    chamfer : float
        Size of the 45° chamfer at the hole entrance [m].
    wall : float
        Thickness of the walls [m].
    insertion_depth : float
        Depth of the peg tip below the hole's top face at the desired pose [m].
    friction : float or None
        Coulomb friction coefficient between peg and hole [-]; None: the
        design's ``force_sensors.<name>.contact.friction`` in an episode
        (:func:`sims.loop.tool_friction`), :data:`DEFAULT_FRICTION` in a
        world built directly.
    tool_mass : float
        Mass of the tool (peg and sensor half) [kg].
    axis_tilt_deg : (float, float)
        Rotation of the peg's axis about the sensor's x then y axis [deg]:
        the TRUE contact normal in the sensor frame, ``R = Rx·Ry`` as in
        :meth:`toolkit.paper.ForceSubsystem.stiffness` (``normal_tilt_*``).
        The hole is aligned with the tilted peg at the desired pose (the
        desired pose is taught with the peg inserted).
    """

    peg_side: float = _WP.peg_side
    peg_length: float = _WP.tip_offset - 0.020
    peg_offset: float = 0.020
    clearance: float = _WP.clearance
    hole_depth: float = _WP.hole_depth
    chamfer: float = _WP.chamfer
    wall: float = 0.050
    insertion_depth: float = _WP.insertion_depth
    friction: float | None = None
    tool_mass: float = 0.4
    axis_tilt_deg: tuple[float, float] = (0.0, 0.0)

    @property
    def mu(self) -> float:
        """Friction used by the world's shapes [-] (:data:`DEFAULT_FRICTION` when unset)."""
        return DEFAULT_FRICTION if self.friction is None else self.friction

    @property
    def tip_z(self) -> float:
        """Peg tip along the peg's axis from the sensor origin [m]."""
        return self.peg_offset + self.peg_length

    def fRp(self) -> np.ndarray:
        """Rotation of the peg's frame in the sensor frame (``axis_tilt_deg``)."""
        return rotx(np.radians(self.axis_tilt_deg[0])) @ roty(np.radians(self.axis_tilt_deg[1]))

    def tip(self) -> np.ndarray:
        """Peg tip in the sensor frame [m]."""
        return self.fRp() @ np.array([0.0, 0.0, self.tip_z])

    def fTh(self) -> np.ndarray:
        """The hole frame in the sensor frame when the peg is inserted ``insertion_depth`` deep."""
        T = np.eye(4)
        T[:3, :3] = self.fRp()
        T[:3, 3] = self.fRp() @ np.array([0.0, 0.0, self.tip_z - self.insertion_depth])
        return T


def _collide(sn, mu: float) -> None:
    sn.createVisualAspect()
    sn.createCollisionAspect()
    sn.createDynamicsAspect().setFrictionCoeff(mu)


def add_tool(skel, flange, eTf: np.ndarray, mount: MountSpec, peg: PegHoleSpec):
    """Attach the compliant mount and the peg tool to the flange.

    Returns
    -------
    joint : FreeJoint
        The mount; its 6 positions are the deflection ``[θ (exp. coords); δp]``
        of the tool in the sensor frame.
    tool : BodyNode
    """
    j, tool = skel.createFreeJointAndBodyNodePair(flange)
    j.setName("ft_mount")
    tool.setName("tool")
    j.setTransformFromParentBodyNode(dart.math.Isometry3(np.asarray(eTf, float)))
    for i in range(3):
        j.setSpringStiffness(i, mount.k_rot)
        j.setDampingCoefficient(i, mount.c_rot)
        j.setSpringStiffness(3 + i, mount.k_lin)
        j.setDampingCoefficient(3 + i, mount.c_lin)
        j.setRestPosition(i, 0.0)
        j.setRestPosition(3 + i, 0.0)
    j.setActuatorType(dart.dynamics.ActuatorType.PASSIVE)
    size = (peg.peg_side, peg.peg_side, peg.peg_length)
    R = peg.fRp()
    com = R @ np.array([0.0, 0.0, peg.peg_offset + 0.5 * peg.peg_length])
    tool.setInertia(dart.dynamics.Inertia(peg.tool_mass, com, R @ box_inertia(peg.tool_mass, size) @ R.T))
    # perfect gravity compensation of the sensor reading: the tool has no weight
    tool.setGravityMode(False)
    sn = tool.createShapeNode(dart.dynamics.BoxShape(np.array(size)))
    sn.setRelativeTransform(_iso(com, R))
    _collide(sn, peg.mu)
    return j, tool


def build_hole(wTh: np.ndarray, peg: PegHoleSpec, name: str = "hole"):
    """A fixed skeleton: four walls (each a lower box, an upper box and a 45°
    chamfer box) around a square opening of side ``peg_side + clearance``.

    The hole frame ``h`` has its origin at the centre of the top face and its
    z axis pointing into the hole (the insertion direction).
    """
    skel = dart.dynamics.Skeleton(name)
    _, body = skel.createWeldJointAndBodyNodePair(None)
    body.setName(name + "_body")
    skel.getJoint(0).setTransformFromParentBodyNode(dart.math.Isometry3(np.asarray(wTh, float)))
    g = 0.5 * (peg.peg_side + peg.clearance)  # half opening
    t, c, D = peg.wall, peg.chamfer, peg.hole_depth
    if not t >= 2.0 * c:
        raise SimulationError(f"peg/hole: the wall thickness ({t * 1e3:g} mm) must be at least twice "
                              f"the chamfer ({c * 1e3:g} mm)")
    boxes = []
    for k in range(4):
        # build the wall on the +y side in a local frame, then rotate about z
        Rz = np.array([[np.cos(k * np.pi / 2), -np.sin(k * np.pi / 2), 0.0],
                       [np.sin(k * np.pi / 2), np.cos(k * np.pi / 2), 0.0],
                       [0.0, 0.0, 1.0]])
        # walls on ±y span the full outer length; walls on ±x only the opening
        length = 2.0 * (g + t) if k % 2 == 0 else 2.0 * g
        # lower part: y ∈ [g, g+t], z ∈ [c, D]   (z into the hole)
        boxes.append((Rz, np.eye(3), (0.0, g + 0.5 * t, 0.5 * (c + D)), (length, t, D - c)))
        # upper part: y ∈ [g+c, g+t], z ∈ [0, c]
        boxes.append((Rz, np.eye(3), (0.0, g + c + 0.5 * (t - c), 0.5 * c), (length, t - c, c)))
        # chamfer: a square bar of side c√2 whose face is the chamfer plane
        # from (y=g, z=c) to (y=g+c, z=0); it lies inside the wall material
        s = c * np.sqrt(2.0)
        ang = np.pi / 4
        Rx = np.array([[1.0, 0.0, 0.0], [0.0, np.cos(ang), -np.sin(ang)], [0.0, np.sin(ang), np.cos(ang)]])
        # centre: midpoint of the chamfer face + s/2 along the inward normal (1, 1)/√2 in (y, z)
        mid = np.array([g + 0.5 * c, 0.5 * c])
        ctr = mid + 0.5 * s * np.array([1.0, 1.0]) / np.sqrt(2.0)
        clen = 2.0 * g if k % 2 == 1 else 2.0 * g + 2 * c
        boxes.append((Rz, Rx, (0.0, ctr[0], ctr[1]), (clen, s, s)))
    for i, (Rz, Rl, p, size) in enumerate(boxes):
        sn = body.createShapeNode(dart.dynamics.BoxShape(np.array(size, float)))
        sn.setName(f"{name}_box{i}")
        sn.setRelativeTransform(_iso(Rz @ np.array(p), Rz @ Rl))
        _collide(sn, peg.mu)
    return skel


@dataclass
class Plant:
    """Working state of the simulated plant (not a fixed description).

    Attributes
    ----------
    world, arm, flange, mount, tool, hole
        DART objects.
    spec : PA10Spec
    dt : float
        Physics step [s].
    """

    world: object
    arm: object
    flange: object
    mount: object
    tool: object
    hole: object
    spec: PA10Spec
    dt: float
    n_arm: int

    def wTe(self) -> np.ndarray:
        """True end-effector (flange) pose in the world (4×4)."""
        return self.flange.getWorldTransform().matrix()

    def wTtool(self) -> np.ndarray:
        """True pose of the tool (sensor frame after the mount's deflection)."""
        return self.tool.getWorldTransform().matrix()

    def q(self) -> np.ndarray:
        return self.arm.getPositions()[: self.n_arm]

    def jacobian_paper(self) -> np.ndarray:
        """Flange body Jacobian (6×7) with rows ``[v; ω]`` in the flange frame."""
        return self.flange.getJacobian(np.zeros(3))[DART_TO_PAPER]

    def transmitted_wrench(self) -> np.ndarray:
        """Wrench ``[f; t]`` the tool exerts on the environment, in the tool's (TRUE sensor) frame about its
        origin [N, N·m]: what the mount transmits in the last step (DART's body force of the tool, which
        balances the contact forces), not ``−K δ`` of the deflection (:meth:`mount_deflection`): DART
        integrates the joint springs implicitly (inertia augmented by ``h²K + hC``), and with a 0.4 kg
        tool at ``h`` = 1 ms the deflection overstates the contact's normal force 2.4× and garbles the
        moments (docs/simulation.md)."""
        bf = np.asarray(self.tool.getBodyForce(), float)      # [t; f] (DART order)
        return np.concatenate([bf[3:], bf[:3]])

    def mount_deflection(self) -> np.ndarray:
        """Mount deflection ``[δp; θ]`` of the tool in the sensor frame [m, rad]."""
        x = self.mount.getPositions()
        return np.concatenate([x[3:], x[:3]])

    def mount_velocity(self) -> np.ndarray:
        x = self.mount.getVelocities()
        return np.concatenate([x[3:], x[:3]])


def ik(arm, flange, wTe_goal: np.ndarray, q0: np.ndarray, n_arm: int = 7, iters: int = 200, tol: float = 1e-10) -> np.ndarray:
    """Kinematic inverse of the flange pose by damped resolved-rate steps.

    Uses ``q ← q + J⁺ log(eTe_goal)`` (minimum-norm joint steps, like the
    controller's ``q̇ = J⁺ v_r``); starts at ``q0`` so the solution stays on
    ``q0``'s branch.
    """
    from toolkit.models import r2thetau

    q = np.array(q0, float)
    full = arm.getPositions()
    for _ in range(iters):
        full[:n_arm] = q
        arm.setPositions(full)
        T = flange.getWorldTransform().matrix()
        eTg = np.linalg.inv(T) @ wTe_goal
        err = np.concatenate([eTg[:3, 3], r2thetau(eTg[:3, :3])])
        if float(err @ err) < tol * tol:
            break
        J = flange.getJacobian(np.zeros(3))[DART_TO_PAPER][:, :n_arm]
        q = q + J.T @ np.linalg.solve(J @ J.T + 1e-9 * np.eye(6), err)
    return q


#: Nominal configuration: elbow up, flange pointing down in front of the robot.
Q_NOMINAL = np.deg2rad([0.0, 30.0, 0.0, 60.0, 0.0, 90.0, 0.0])


def build_plant(eTf_true: np.ndarray, wTe_desired: np.ndarray | None = None, with_hole: bool = False,
                peg: PegHoleSpec = PegHoleSpec(), mount: MountSpec = MountSpec(), dt: float = 1e-3,
                detector: str = "dart") -> Plant:
    """Build the world.

    Parameters
    ----------
    eTf_true : (4, 4)
        TRUE pose of the force sensor in the flange frame.
    wTe_desired : (4, 4), optional
        Desired flange pose; the hole (if any) is placed so that the peg is
        inserted ``peg.insertion_depth`` deep when the flange is there.
    with_hole : bool
    detector : {"dart", "fcl", "ode", "bullet"}
    """
    spec = PA10Spec()
    arm, flange = build_pa10(spec)
    mj, tool = add_tool(arm, flange, eTf_true, mount, peg)
    world = dart.simulation.World()
    world.setTimeStep(dt)
    # Gravity off: the servo is gravity-compensated, as the Mitsubishi
    # controller is.  With gravity on, DART's split (joint springs integrated
    # before the SERVO velocity constraints) turns the arm's gravity into a
    # fake 6 N reading on the compliant mount (measured, docs/simulation.md).
    world.setGravity(np.zeros(3))
    world.addSkeleton(arm)
    hole = None
    if with_hole:
        if wTe_desired is None:
            raise SimulationError("build_plant: wTe_desired (where the hole goes) is required with a hole")
        hole = build_hole(wTe_desired @ eTf_true @ peg.fTh(), peg)
        world.addSkeleton(hole)
    det = {
        "dart": dart.collision.DARTCollisionDetector,
        "fcl": dart.collision.FCLCollisionDetector,
        "ode": dart.collision.OdeCollisionDetector,
        "bullet": dart.collision.BulletCollisionDetector,
    }[detector]()
    world.getConstraintSolver().setCollisionDetector(det)
    return Plant(world, arm, flange, mj, tool, hole, spec, dt, spec.n)
