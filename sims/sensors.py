"""Sensors simulated from the TRUE parameters of the world.

* :class:`CameraSensor`: pinhole projection with the true intrinsics ``A``
  and the true hand-eye ``eTc``, Gaussian pixel noise, quantisation of the
  measured point centroids, and the field of view (a point outside the image
  or behind the camera is not measured).
* :class:`ForceSensor`: the wrench the compliant mount transmits, in the
  TRUE sensor frame, averaged over the force period, plus Gaussian noise.
  Not ``−K δ`` of the mount's deflection: DART integrates the joint springs
  implicitly, so in contact with this light tool the deflection is not the
  transmitted wrench (docs/simulation.md, "The force sensor's reading").

Both return signals in the paper's order: pixels ``(u, v)`` per point and
wrenches ``[f; t]`` (force first). The controller never sees anything else.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, eq=False)
class CameraSensor:
    """A camera rigidly mounted on the end effector, simulated from the truth.

    Parameters
    ----------
    name : str
    A : (3, 3) ndarray
        TRUE intrinsic matrix [px].
    eTc : (4, 4) ndarray
        TRUE pose of the camera in the end-effector frame.
    wP : (p, 3) ndarray
        Target points in the world frame [m].
    image_size : (int, int)
        Width and height [px].
    noise_px : float
        Standard deviation of the pixel noise [px].
    quant_px : float
        Quantisation step of the measured centroids [px] (0: none).
    """

    name: str
    A: np.ndarray
    eTc: np.ndarray
    wP: np.ndarray
    image_size: tuple
    noise_px: float = 0.0
    quant_px: float = 0.0

    def project(self, wTe: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Noise-free pixels ``(p, 2)`` and depths ``(p,)`` at flange pose ``wTe``."""
        wTc = wTe @ self.eTc
        R = wTc[:3, :3]
        cP = (self.wP - wTc[:3, 3]) @ R  # = (Rᵀ (wP − t))ᵀ
        Z = cP[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            x = cP[:, 0] / Z
            y = cP[:, 1] / Z
        A = self.A
        u = A[0, 0] * x + A[0, 1] * y + A[0, 2]
        v = A[1, 1] * y + A[1, 2]
        return np.column_stack([u, v]), Z

    def capture(self, wTe: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, bool]:
        """One image: measured pixels ``(p, 2)`` and whether every point is seen.

        A point is seen if it is in front of the camera and inside the
        ``[0, w) × [0, h)`` image. Points not seen are NaN.
        """
        uv, Z = self.project(wTe)
        if self.noise_px > 0:
            uv = uv + rng.normal(0.0, self.noise_px, uv.shape)
        if self.quant_px > 0:
            uv = np.round(uv / self.quant_px) * self.quant_px
        w, h = self.image_size
        seen = (Z > 1e-6) & (uv[:, 0] >= 0) & (uv[:, 0] < w) & (uv[:, 1] >= 0) & (uv[:, 1] < h)
        seen &= np.isfinite(uv).all(axis=1)
        if not seen.all():
            uv = uv.copy()
            uv[~seen] = np.nan
        return uv, bool(seen.all())


@dataclass(frozen=True, eq=False)
class ForceSensor:
    """Wrist F/T sensor: the wrench the compliant mount transmits, with noise.

    Parameters
    ----------
    name : str
    noise : (6,) ndarray
        Standard deviation of the noise [N ×3, N·m ×3].
    """

    name: str
    noise: np.ndarray

    def read(self, wrench: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Measured wrench ``[f; t]`` [N, N·m]: ``wrench`` (the tool on the environment, TRUE sensor
        frame; :meth:`sims.world.Plant.transmitted_wrench`) plus Gaussian noise."""
        w = np.asarray(wrench, float)
        if np.any(self.noise > 0):
            w = w + rng.normal(0.0, 1.0, 6) * self.noise
        return w
