"""Combining subsystems: the block pseudo-inverse ``C`` (eq. 5) and eq. (9)-(14).

With per-sensor task functions ``e_i = C_i (s_i − s_i*)``,
``C_i = Ŵ_i⁻¹ L̂_i*⁺``, the global task function is ``e = Σ κ_i e_i``
(eq. 6), the control law ``v_r = −λ ê`` (eq. 10) and the closed loop
``ė = −λ (Σ κ_i M_i) e`` (eq. 12-14).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from toolkit.errors import TaskfnError


def check_weights(weights: Mapping[str, float], tol: float = 1e-9) -> None:
    """Raise unless every κ ≥ 0 and Σ κ = 1 (eq. 5)."""
    vals = list(weights.values())
    if any(k < 0 for k in vals):
        raise TaskfnError(f"κ must be ≥ 0, got {dict(weights)}")
    if abs(sum(vals) - 1.0) > tol:
        raise TaskfnError(f"κ must sum to 1, got {sum(vals):.6g}")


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
    """``(L̂*Ŵ)♯ L W = Σ κ_i M_i`` (eq. 12-14), any backend."""
    out = None
    for k, M in zip(weights, Ms):
        term = k * M
        out = term if out is None else out + term
    return out


def control_velocity(weights: Sequence[float], tasks: Sequence[np.ndarray], gain: float) -> np.ndarray:
    """``v_r = −λ Σ κ_i ê_i`` (eq. 10-11) [m/s, rad/s], twist ``[v; ω]``."""
    e = np.zeros(6)
    for k, ei in zip(weights, tasks):
        e = e + k * np.asarray(ei, float).reshape(6)
    return -gain * e


def renormalize(weights: Mapping[str, float], failed: Sequence[str]) -> dict[str, float]:
    """Weights with failed sensors set to 0 and the others rescaled to sum 1 (§2)."""
    kept = {k: (0.0 if k in failed else v) for k, v in weights.items()}
    s = sum(kept.values())
    if s <= 0:
        raise TaskfnError(f"no sensor left after failures {list(failed)}")
    return {k: v / s for k, v in kept.items()}
