"""The calibration-error sets of the study: samples of the error box and worst cases.

Every verdict of :mod:`toolkit.study.tune` and :mod:`toolkit.study.check` holds
on such a set θ_j (nominal point + samples + worst cases), not on the whole box.
For a system with 2.5-D cameras each θ_j comes with
:data:`~toolkit.paper.local25d.LOCAL_DIRECTIONS` directions ξ: the set's rows are
``[θ, ξ]`` and their matrices the local Jacobians of :mod:`toolkit.paper.local25d`;
the worst cases are the directional ones (:func:`toolkit.analysis.directional.directional_worst_case`).
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import minimize

from toolkit.analysis import lmi
from toolkit.paper.calibration import ErrorBox
from toolkit.paper.local25d import sample_rows
from toolkit.paper.positivity import lambda_min_sym
from toolkit.paper.system import System

__all__ = ["describe_set", "robust_worst_cases", "sample_directions", "sample_set", "worst_cases"]


def sample_directions(system: System, rows: np.ndarray) -> np.ndarray | None:
    """The unit twist of each sample row of a system with 2.5-D cameras (``None`` for a 2-D system: its
    positivity is ``λ_min(sym M)``, not the directional margin)."""
    if not system.has_25d:
        return None
    return np.atleast_2d(np.asarray(rows, float))[:, system.box.dim:]


def describe_set(system: System, rows: np.ndarray) -> str:
    """``"257 calibration errors"``, or for a system with 2.5-D cameras ``"1028 samples (257 calibration
    errors × 4 directions)"`` (the local Jacobians along each direction, :mod:`toolkit.paper.local25d`)."""
    n = len(rows)
    if not system.has_25d:
        return f"{n} calibration errors"
    from toolkit.paper.local25d import rows_theta

    k = len(np.unique(rows_theta(system, rows), axis=0)) if n else 0
    return f"{n} samples ({k} calibration errors × {n // max(k, 1)} directions)"


def sample_set(system: System, box: ErrorBox, n: int, method: str, seed: int) -> np.ndarray:
    """Nominal point + ``n`` samples of the box (file units), shape ``(n + 1, box.dim)``; for a system with
    2.5-D cameras the rows ``[θ, ξ]`` of those (``(n + 1)·K × (dim + 6)``)."""
    th = np.vstack([box.nominal(), box.sample(n, method=method, seed=seed)]) if n > 0 else box.nominal()[None]
    return sample_rows(system, th)


def _directional_worst_cases(system: System, box: ErrorBox, outputs) -> np.ndarray:
    """The directional worst case of each output with a 2.5-D camera, as sample rows (the system's box only)."""
    from toolkit.analysis.directional import directional_worst_case

    if not (np.array_equal(box.lo, system.box.lo) and np.array_equal(box.hi, system.box.hi)):
        return sample_rows(system, np.zeros((0, box.dim)))
    th = [np.asarray(directional_worst_case(system, o)["theta"], float) for o in outputs]
    return sample_rows(system, np.array(th) if th else np.zeros((0, box.dim)))


def robust_worst_cases(system: System, outputs, seed: int = 0) -> np.ndarray:
    """Worst calibration errors of ``λ_min(sym M)`` and ``min Re eig M`` per output (toolkit.analysis.robust, IPOPT).

    Returns an empty array when the robustness module is unavailable or the
    system's box differs from the one to verify. A system with 2.5-D cameras: the directional worst case of
    each output (sample rows).
    """
    if system.has_25d:
        return _directional_worst_cases(system, system.box, outputs)
    try:
        from toolkit.analysis.robust import worst_case
    except ImportError:  # pragma: no cover - robust is a sibling feature
        return np.zeros((0, system.box.dim))
    out = []
    for o in outputs:
        for cond in ("sym", "eig"):
            wc = worst_case(system, o, cond, seed=seed)
            out.append(np.asarray(wc.theta, float))
    return np.array(out) if out else np.zeros((0, system.box.dim))


def worst_cases(system: System, box: ErrorBox, thetas: np.ndarray, combos: dict, k: int) -> np.ndarray:
    """Worst cases of every camera and combination: :mod:`toolkit.analysis.robust` (when the
    box is the system's) plus a local minimisation (L-BFGS-B in the box) of
    ``λ_min(sym M_c(θ))`` (eq. 13-14) from the ``k`` worst samples of each combination.

    Returns the points found (file units). A system with 2.5-D cameras: the directional worst case of every
    camera and combination (no local minimisation: the directional margin is not smooth in θ), as rows.
    """
    if system.has_25d:
        if k <= 0 or box.dim == 0:
            return sample_rows(system, np.zeros((0, box.dim)))
        return _directional_worst_cases(system, box, list(system.cameras) + list(combos))
    if k <= 0 or box.dim == 0:
        return np.zeros((0, box.dim))
    extra = np.zeros((0, box.dim))
    if np.array_equal(box.lo, system.box.lo) and np.array_equal(box.hi, system.box.hi):
        extra = robust_worst_cases(system, list(system.cameras) + list(combos))
    F = system.function
    names = system.output_names
    M = system.evaluate(thetas)
    lo, hi = box.lo, box.hi
    out = []
    for w in combos.values():
        marg = lmi.combined_margin(M, w)
        idx = np.argsort(marg)[:k]

        def f(th, w=w):
            res = F(th)
            res = res if isinstance(res, (list, tuple)) else [res]
            Ms = {n_: np.asarray(r.full()) for n_, r in zip(names, res)}
            return float(lambda_min_sym(sum(kk * Ms[s] for s, kk in w.items())))

        for i in idx:
            r = minimize(f, thetas[i], method="L-BFGS-B", bounds=list(zip(lo, hi)), options={"maxiter": 30})
            out.append(np.clip(r.x, lo, hi))
    return np.vstack([extra, np.array(out)]) if out else extra
