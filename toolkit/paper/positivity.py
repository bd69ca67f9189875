"""Stability conditions on ``M`` (eq. 13-17, 26-27), batched over points.

* ``lambda_min_sym``: λ_min of ``(M + Mᵀ)/2``; ``> 0`` is the paper's
  ``M > 0`` (``xᵀMx > 0`` for all ``x``, so ``V = ‖e‖²`` decreases).
* ``min_real_eig``: ``min Re eig(M)``; ``> 0`` means local exponential
  stability of ``ė = −λ M e`` (a weaker, necessary-and-sufficient test
  for the linear loop).
* ``rank`` and :func:`classify`: a point contact gives a rank-1 PSD matrix
  (*semi*-definite), which the combined sum can still make definite.

**The positivity rule** (one for every command and library call): a
condition *holds* where its value is ``≥ margin``, with the default margin
:data:`DEFAULT_MARGIN` (units of ``M``, which is the identity at the nominal
point of a camera). Never test strict positivity (STYLE.md, 6): a point
contact's λ_min of ≈ ±1e-13 fails everywhere, never "holds" in one command and
not in another. Use :func:`holds`; a margin given by a user goes through
:func:`check_margin` (a finite number: with ``-inf`` every condition would hold, with ``+inf`` none).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from toolkit.errors import InputError

#: default relative tolerance for rank / semidefiniteness decisions
RANK_RTOL = 1e-9

#: a matrix semidefinite by design (a point contact, eq. 27) passes where λ_min(sym M) ≥ −SEMIDEFINITE_RTOL·max|eig(sym M)|
SEMIDEFINITE_RTOL = 1e-9

#: default margin of the positivity rule: a condition holds where value ≥ DEFAULT_MARGIN
DEFAULT_MARGIN = 1e-9


def holds(value, margin: float = DEFAULT_MARGIN):
    """The positivity rule: ``value ≥ margin`` (a bool, or a bool array for an array).

    Examples
    --------
    >>> holds(1e-13), holds(0.5), holds(-0.1, margin=-0.2)
    (False, True, True)
    """
    v = np.asarray(value, float) >= margin
    return bool(v) if v.ndim == 0 else v


def check_margin(margin, what: str = "margin") -> float:
    """``margin`` as a float, or an :class:`~toolkit.errors.InputError` unless it is a finite number.

    ``value ≥ -inf`` holds for every value (a proof of nothing) and ``value ≥ inf`` for none; NaN compares
    false with everything.

    Examples
    --------
    >>> check_margin(0.05)
    0.05
    >>> check_margin(float("-inf"))
    Traceback (most recent call last):
    ...
    toolkit.errors.InputError: margin must be a finite number, got -inf
    """
    try:
        m = float(margin)
    except (TypeError, ValueError):
        raise InputError(f"{what} must be a finite number, got {margin!r}") from None
    if isinstance(margin, bool) or not np.isfinite(m):
        raise InputError(f"{what} must be a finite number, got {margin!r}")
    return m


def sym(M: np.ndarray) -> np.ndarray:
    """Symmetric part ``(M + Mᵀ)/2`` (works on stacks ``(..., n, n)``)."""
    M = np.asarray(M, float)
    return 0.5 * (M + np.swapaxes(M, -1, -2))


def lambda_min_sym(M: np.ndarray) -> np.ndarray:
    """λ_min of the symmetric part, for one matrix or a stack."""
    return np.linalg.eigvalsh(sym(M))[..., 0]


def min_real_eig(M: np.ndarray) -> np.ndarray:
    """Smallest real part of the eigenvalues, for one matrix or a stack."""
    return np.linalg.eigvals(np.asarray(M, float)).real.min(axis=-1)


def numerical_rank(M: np.ndarray, rtol: float = RANK_RTOL) -> int:
    """Rank of ``M`` with singular values below ``rtol·σ_max`` treated as 0."""
    s = np.linalg.svd(np.asarray(M, float), compute_uv=False)
    if s[0] == 0:
        return 0
    return int(np.sum(s > rtol * s[0]))


def condition_number(L: np.ndarray) -> float:
    """2-norm condition number ``σ_max/σ_min`` of an interaction matrix."""
    s = np.linalg.svd(np.asarray(L, float), compute_uv=False)
    return float(s[0] / s[-1]) if s[-1] > 0 else float("inf")


@dataclass(frozen=True)
class Verdict:
    """Conditions of one matrix.

    Attributes
    ----------
    lambda_min_sym, min_real_eig : float
    rank : int
    definiteness : {"definite", "semidefinite", "indefinite"}
        Of the symmetric part, with tolerance ``rtol·max|eig(sym M)|``.
    """

    lambda_min_sym: float
    min_real_eig: float
    rank: int
    definiteness: str

    def holds(self, margin: float = DEFAULT_MARGIN) -> bool:
        """The paper's sufficient condition under the positivity rule: ``λ_min(sym M) ≥ margin``."""
        return holds(self.lambda_min_sym, margin)

    def as_dict(self) -> dict:
        return {
            "lambda_min_sym": self.lambda_min_sym,
            "min_real_eig": self.min_real_eig,
            "rank": self.rank,
            "definiteness": self.definiteness,
        }


def classify(M: np.ndarray, rtol: float = RANK_RTOL) -> Verdict:
    """All conditions of one numeric matrix.

    Examples
    --------
    >>> import numpy as np
    >>> classify(np.diag([400.0, 0, 0, 0, 0, 0])).definiteness   # a point contact (eq. 27)
    'semidefinite'
    >>> classify(np.eye(6)).holds()
    True
    """
    M = np.asarray(M, float)
    ev = np.linalg.eigvalsh(sym(M))
    scale = max(np.abs(ev).max(), 1e-300)
    tol = rtol * scale
    if ev[0] > tol:
        kind = "definite"
    elif ev[0] >= -tol:
        kind = "semidefinite"
    else:
        kind = "indefinite"
    return Verdict(float(ev[0]), float(min_real_eig(M)), numerical_rank(M, rtol), kind)
