"""Image point features and their interaction matrix (eq. 1, 16).

For a static 3-D point seen by a camera moving with twist ``[v; ω]``
(expressed in the camera frame), its normalized image coordinates
``(x, y)`` at depth ``Z`` move as ``ṡ = L(x, y, Z) [v; ω]`` with

``L = [[-1/Z, 0, x/Z, x y, -(1 + x²), y], [0, -1/Z, y/Z, 1 + y², -x y, -x]]``.

The expression is derived independently in :mod:`toolkit.paper.derivations`
(sympy) and checked against finite differences in the tests.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from toolkit.errors import InputError
from toolkit.models import backend as bk


def point_interaction_matrix(x: Any, y: Any, Z: Any) -> Any:
    """Interaction matrix (2×6) of one normalized image point (eq. 16).

    Parameters
    ----------
    x, y : scalar
        Normalized image coordinates [-].
    Z : scalar
        Depth of the point in the camera frame [m], > 0.

    Returns
    -------
    (2, 6) matrix; columns ordered ``[v; ω]``.

    Examples
    --------
    >>> L = point_interaction_matrix(0.0, 0.0, 1.0)
    >>> L[0].tolist()
    [-1.0, 0.0, 0.0, 0.0, -1.0, 0.0]
    """
    iz = 1.0 / Z
    z = 0.0 * x
    return bk.mat(
        [
            [-iz, z, x * iz, x * y, -(1.0 + x * x), y],
            [z, -iz, y * iz, 1.0 + y * y, -x * y, -x],
        ]
    )


def stacked_interaction_matrix(xs: Sequence[Any], ys: Sequence[Any], Zs: Sequence[Any]) -> Any:
    """Stack of point interaction matrices for ``p`` points (2p×6).

    Rows are ordered ``[x1, y1, x2, y2, …]`` like the feature vector
    ``s = [x1 y1 … xp yp]ᵀ`` of §4.1.1.
    """
    return bk.vstack([point_interaction_matrix(x, y, Z) for x, y, Z in zip(xs, ys, Zs)])


def interaction_for_control(L_desired: Any, L_current: Any, choice: str) -> Any:
    """Interaction matrix used by the controller.

    Parameters
    ----------
    choice : {"desired", "current", "mean"}
        ``desired``: ``L̂* = L(ŝ*, ẑ*)`` (the paper's choice, constant);
        ``current``: ``L(ŝ, ẑ)``; ``mean``: ``(L̂* + L̂)/2``.
    """
    if choice == "desired":
        return L_desired
    if choice == "current":
        return L_current
    if choice == "mean":
        return 0.5 * (L_desired + L_current)
    raise InputError(f"interaction choice must be 'desired', 'current' or 'mean', got {choice!r}")
