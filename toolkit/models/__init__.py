"""Layer 1 — models: SE(3) geometry, twist and wrench transforms, the pinhole
camera, image point features, contact stiffness, and the backend switch that
lets one formula serve CasADi symbols and numbers.

May import: numpy, casadi, :mod:`toolkit.errors`. Nothing else of taskfn.

Twists are ``[v; ω]`` (the paper's order); frames are in the names
(``eTc``: camera in the end-effector frame). See ``docs/conventions.md``.
"""

from .camera import Intrinsics, intrinsic_matrix, measurement_map, normalized_to_pixel, pixel_to_normalized, project
from .contact import PegInHole
from .geometry import (
    angvec2r,
    homogeneous,
    inv_transform,
    pose,
    r2thetau,
    rot,
    rotx,
    roty,
    rotz,
    rpy2r,
    skew,
    transform_point,
    transl,
    twist_transform,
    wrench_transform,
)

__all__ = [
    "Intrinsics",
    "PegInHole",
    "angvec2r",
    "homogeneous",
    "intrinsic_matrix",
    "inv_transform",
    "measurement_map",
    "normalized_to_pixel",
    "pixel_to_normalized",
    "pose",
    "project",
    "r2thetau",
    "rot",
    "rotx",
    "roty",
    "rotz",
    "rpy2r",
    "skew",
    "transform_point",
    "transl",
    "twist_transform",
    "wrench_transform",
]
