"""Combining subsystems: the block pseudo-inverse ``C`` (eq. 5) and eq. (9)-(14).

With per-sensor task functions ``e_i = C_i (s_i − s_i*)``,
``C_i = Ŵ_i⁻¹ L̂_i*⁺``, the global task function is ``e = Σ κ_i e_i``
(eq. 6), the control law ``v_r = −λ ê`` (eq. 10,
:meth:`toolkit.paper.law.ControlLaw.velocity`) and the closed loop
``ė = −λ (Σ κ_i M_i) e`` (eq. 12-14).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np


def combination_matrix(weights: Sequence[float], W_hats: Sequence[Any], L_hats: Sequence[Any]) -> np.ndarray:
    """``C = [κ_1 Ŵ_1⁻¹ L̂_1*⁺ … κ_N Ŵ_N⁻¹ L̂_N*⁺]`` (eq. 5), 6×n (numeric).

    For a force subsystem pass ``L̂ = B`` (the damping, so ``C_f = B⁻¹``).
    """
    blocks = [k * np.linalg.inv(np.asarray(W, float)) @ np.linalg.pinv(np.asarray(L, float)) for k, W, L in zip(weights, W_hats, L_hats)]
    return np.hstack(blocks)


def block_jacobian(L_list: Sequence[Any], W_list: Sequence[Any]) -> np.ndarray:
    """The stacked sensor Jacobian ``L W`` of eq. (3) (n×6, numeric)."""
    return np.vstack([np.asarray(L, float) @ np.asarray(W, float) for L, W in zip(L_list, W_list)])


def closed_loop_matrix(weights: Sequence[float], Ms: Sequence[Any]) -> Any:
    """``(L̂*Ŵ)♯ L W = Σ κ_i M_i`` (eq. 12-14), any backend.

    Examples
    --------
    >>> import numpy as np
    >>> closed_loop_matrix([0.5, 0.5], [np.eye(2), np.diag([1.0, 0.0])])
    array([[1. , 0. ],
           [0. , 0.5]])
    """
    out = None
    for k, M in zip(weights, Ms):
        term = k * M
        out = term if out is None else out + term
    return out
