"""Minimal backend dispatch so every formula is written once.

A formula in taskfn is written with the helpers below. Given CasADi symbols
(``SX``/``MX``) it builds an expression graph; given plain numbers (floats,
numpy arrays) it returns numpy arrays. This follows spatialmath's
``base/symbolic.py`` idea, restricted to the few operations the paper's
formulas need.

Conventions: numeric vectors are 1-D numpy arrays, CasADi vectors are
column matrices; ``vec``/``mat`` build either from scalars.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import casadi as ca
import numpy as np

_CA_TYPES = (ca.SX, ca.MX, ca.DM)


def is_symbolic(*xs: Any) -> bool:
    """True if any argument (or any element of a list argument) is CasADi."""
    for x in xs:
        if isinstance(x, (ca.SX, ca.MX)):
            return True
        if isinstance(x, (list, tuple)) and is_symbolic(*x):
            return True
    return False


def _ca_kind(*xs: Any):
    for x in xs:
        if isinstance(x, ca.MX):
            return ca.MX
        if isinstance(x, (list, tuple)):
            k = _ca_kind(*x)
            if k is ca.MX:
                return k
    return ca.SX


def sin(x):
    return ca.sin(x) if is_symbolic(x) else np.sin(x)


def cos(x):
    return ca.cos(x) if is_symbolic(x) else np.cos(x)


def sqrt(x):
    return ca.sqrt(x) if is_symbolic(x) else np.sqrt(x)


def atan2(y, x):
    return ca.atan2(y, x) if is_symbolic(y, x) else np.arctan2(y, x)


def vec(*items) -> Any:
    """Column vector from scalars (CasADi) or a 1-D array (numbers)."""
    if is_symbolic(*items):
        return ca.vertcat(*items)
    return np.array([float(np.asarray(i).reshape(())) for i in items])


def mat(rows: Sequence[Sequence[Any]]) -> Any:
    """Matrix from nested rows of scalars."""
    if is_symbolic(*[e for r in rows for e in r]):
        return ca.vertcat(*[ca.horzcat(*r) for r in rows])
    return np.array([[float(np.asarray(e).reshape(())) for e in r] for r in rows])


def vstack(blocks: Sequence[Any]) -> Any:
    """Stack matrices (or vectors) vertically."""
    if is_symbolic(*blocks):
        return ca.vertcat(*blocks)
    return np.concatenate([np.asarray(b) for b in blocks], axis=0)


def hstack(blocks: Sequence[Any]) -> Any:
    """Stack matrices horizontally."""
    if is_symbolic(*blocks):
        return ca.horzcat(*blocks)
    return np.concatenate([np.atleast_2d(np.asarray(b)) if np.ndim(b) == 2 else np.asarray(b).reshape(-1, 1) for b in blocks], axis=1)


def block(rows: Sequence[Sequence[Any]]) -> Any:
    """Block matrix from nested rows of matrices."""
    return vstack([hstack(r) for r in rows])


def zeros(n: int, m: int, like: Any = None) -> Any:
    if like is not None and is_symbolic(like):
        return _ca_kind(like).zeros(n, m)
    return np.zeros((n, m))


def eye(n: int, like: Any = None) -> Any:
    if like is not None and is_symbolic(like):
        return _ca_kind(like).eye(n)
    return np.eye(n)


def solve(A: Any, b: Any) -> Any:
    """``A⁻¹ b`` for a square non-singular ``A`` (CasADi ``solve`` symbolically, numpy's otherwise)."""
    if is_symbolic(A, b):
        return ca.solve(A, b)
    return np.linalg.solve(np.asarray(A, float), np.asarray(b, float))


def cholesky_solve(G: Any, R: Any) -> Any:
    """Solve ``G X = R`` for symmetric positive-definite ``G``.

    Symbolically the Cholesky factorisation is unrolled (CasADi's SX
    ``solve``/``pinv`` lost accuracy and cost more instructions here, see
    ``shared/notes/casadi-performance.md``); numerically numpy's solver is
    used.
    """
    if not is_symbolic(G, R):
        return np.linalg.solve(np.asarray(G, float), np.asarray(R, float))
    n = G.shape[0]
    Lc = [[None] * n for _ in range(n)]
    for j in range(n):
        s = G[j, j]
        for k in range(j):
            s = s - Lc[j][k] * Lc[j][k]
        Lc[j][j] = ca.sqrt(s)
        for i in range(j + 1, n):
            s = G[i, j]
            for k in range(j):
                s = s - Lc[i][k] * Lc[j][k]
            Lc[i][j] = s / Lc[j][j]
    m = R.shape[1]
    cols = []
    for c in range(m):
        # forward: Lc y = r
        y = [None] * n
        for i in range(n):
            s = R[i, c]
            for k in range(i):
                s = s - Lc[i][k] * y[k]
            y[i] = s / Lc[i][i]
        # backward: Lc^T x = y
        x = [None] * n
        for i in reversed(range(n)):
            s = y[i]
            for k in range(i + 1, n):
                s = s - Lc[k][i] * x[k]
            x[i] = s / Lc[i][i]
        cols.append(ca.vertcat(*x))
    return ca.horzcat(*cols)


def pinv_apply(L: Any, R: Any) -> Any:
    """``L⁺ R`` for a full-column-rank ``L`` via the normal equations.

    ``L⁺ = (LᵀL)⁻¹Lᵀ``; the 6×6 normal matrix is factorised by
    :func:`cholesky_solve` symbolically and by an SVD-based ``lstsq``
    numerically (well conditioned for the interaction matrices used here).
    """
    if not is_symbolic(L, R):
        L = np.asarray(L, float)
        return np.linalg.pinv(L) @ np.asarray(R, float)
    return cholesky_solve(L.T @ L, L.T @ R)
