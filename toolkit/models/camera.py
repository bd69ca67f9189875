"""Pinhole camera: intrinsics ``A`` and pixel ↔ normalized-coordinate maps.

``A = [[fx, skew, u0], [0, fy, v0], [0, 0, 1]]`` (pixels); a normalized
image point ``(x, y) = (X/Z, Y/Z)`` maps to pixels ``A (x, y, 1)``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from toolkit.models import backend as bk


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics (all in pixels).

    Parameters
    ----------
    fx, fy : float
        Focal lengths [px].
    u0, v0 : float
        Principal point [px].
    skew : float, optional
        Skew term ``A[0, 1]`` [px], default 0.
    """

    fx: float
    fy: float
    u0: float
    v0: float
    skew: float = 0.0

    def matrix(self) -> np.ndarray:
        """The 3×3 matrix ``A``."""
        return intrinsic_matrix(self.fx, self.fy, self.u0, self.v0, self.skew)


def intrinsic_matrix(fx: Any, fy: Any, u0: Any, v0: Any, skew: Any = 0.0) -> Any:
    """``A`` from its entries (any backend)."""
    z = 0.0 * fx
    return bk.mat([[fx, skew + z, u0], [z, fy, v0], [z, z, 1.0 + z]])


def normalized_to_pixel(A: Any, xy: Any) -> Any:
    """Pixel coordinates ``(u, v)`` of normalized point ``(x, y)``.

    ``u = fx x + skew y + u0``, ``v = fy y + v0``.
    """
    x, y = xy[0], xy[1]
    return bk.vec(A[0, 0] * x + A[0, 1] * y + A[0, 2], A[1, 1] * y + A[1, 2])


def pixel_to_normalized(A: Any, uv: Any) -> Any:
    """Normalized coordinates ``(x, y)`` of pixel ``(u, v)`` (inverse of A)."""
    u, v = uv[0], uv[1]
    y = (v - A[1, 2]) / A[1, 1]
    x = (u - A[0, 2] - A[0, 1] * y) / A[0, 0]
    return bk.vec(x, y)


def project(cP: Any) -> Any:
    """Normalized projection ``(X/Z, Y/Z)`` of a point in the camera frame."""
    return bk.vec(cP[0] / cP[2], cP[1] / cP[2])


def measurement_map(A_true: Any, A_est: Any) -> Any:
    """Linear part ``D_A`` (2×2) of ``Â⁻¹A`` acting on normalized points.

    The controller reads a true normalized point ``s`` through pixels:
    ``ŝ = pixel_to_normalized(Â, normalized_to_pixel(A, s)) = D_A s + c``.
    Because both maps are affine, ``D_A`` is the same for every point and is
    the true sensitivity factor ``∂ŝ/∂s`` used in eq. (15)/(17).
    """
    fx, sk, fy = A_true[0, 0], A_true[0, 1], A_true[1, 1]
    gx, gk, gy = A_est[0, 0], A_est[0, 1], A_est[1, 1]
    # rows of Â⁻¹ restricted to the linear block times the linear block of A
    a11 = fx / gx
    a12 = (sk - gk * fy / gy) / gx
    a22 = fy / gy
    return bk.mat([[a11, a12], [0.0 * a11, a22]])
