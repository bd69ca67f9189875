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
from toolkit.paper.local25d import rows_theta, sample_rows
from toolkit.paper.positivity import lambda_min_sym
from toolkit.paper.system import System

__all__ = ["describe_set", "design_set", "robust_worst_cases", "sample_directions", "sample_set", "worst_cases"]


def sample_directions(system: System, rows: np.ndarray, weights: dict | None = None) -> np.ndarray | None:
    """The unit twist of each sample row, for the directional test of a combination with a 2.5-D camera
    (``weights``; default: any of the system's). ``None`` when the test is ``λ_min(sym M)``: a 2-D system,
    or a combination of 2-D cameras and force sensors only (their ``M`` is the same for every ξ)."""
    if not system.has_25d:
        return None
    if weights is not None and not any(n in system.cameras and system.cameras[n].is_25d and k > 0
                                       for n, k in weights.items()):
        return None
    return np.atleast_2d(np.asarray(rows, float))[:, system.box.dim:]


def n_calibration_errors(system: System, rows: np.ndarray) -> int:
    """How many distinct calibration errors a sample set holds (its rows for a 2-D system)."""
    if not system.has_25d:
        return len(rows)
    return len(np.unique(rows_theta(system, rows), axis=0)) if len(rows) else 0


def describe_set(system: System, rows: np.ndarray) -> str:
    """``"257 calibration errors"``, or for a system with 2.5-D cameras ``"1028 samples = 257 calibration
    errors × 4 directions"`` (the local Jacobians along each direction, :mod:`toolkit.paper.local25d`)."""
    n, k = len(rows), n_calibration_errors(system, rows)
    if not system.has_25d:
        return f"{n} calibration errors"
    return f"{n} samples = {k} calibration errors × {n // max(k, 1)} directions"


def sample_set(system: System, box: ErrorBox, n: int, method: str, seed: int) -> np.ndarray:
    """Nominal point + ``n`` samples of the box (file units), shape ``(n + 1, box.dim)``; for a system with
    2.5-D cameras the rows ``[θ, ξ]`` of those (``(n + 1)·K × (dim + 6)``)."""
    th = np.vstack([box.nominal(), box.sample(n, method=method, seed=seed)]) if n > 0 else box.nominal()[None]
    return sample_rows(system, th)


def _directional_worst_cases(system: System, box: ErrorBox, outputs) -> np.ndarray:
    """The directional worst case of each output over ``box``, as sample rows: each worst θ with the worst
    direction found there and :data:`~toolkit.paper.local25d.LOCAL_DIRECTIONS` others (a sequence of their
    own, seed 1)."""
    import dataclasses

    from toolkit.analysis.directional import directional_worst_case

    on = system if box == system.box else dataclasses.replace(system, box=box)
    rows = [np.zeros((0, box.dim + 6))]
    for k, o in enumerate(outputs):
        wc = directional_worst_case(on, o)
        th = np.asarray(wc["theta"], float)
        rows.append(np.concatenate([th, np.asarray(wc["direction"], float)])[None])
        rows.append(sample_rows(system, th[None], seed=1 + k))
    return np.vstack(rows)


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


def design_set(design, n: int | None = None, progress=None, worst: bool = True) -> np.ndarray:
    """The calibration-error set ``taskfn check`` and ``taskfn contact`` judge a design on: nominal point + the
    samples of its assumptions (``n`` of them when given) + the worst cases of its combinations when its
    assumptions ask for some (``worst_cases``; ``worst=False``: none). ``taskfn tune`` builds its own set (with
    the IPOPT worst cases of :func:`robust_worst_cases` too).

    Parameters
    ----------
    design : toolkit.spec.design_file.Design
    n : int, optional
        Samples instead of the assumptions' ``samples`` (default 256, :data:`toolkit.study.options.DEFAULTS`).
    progress : callable, optional
        Told when the worst-case search starts.
    worst : bool
        Add the worst cases the assumptions ask for.
    """
    from toolkit.study.options import DEFAULTS

    a = design.assumptions
    n = int(a.get("samples", DEFAULTS["samples"])) if n is None else int(n)
    thetas = sample_set(design.system, design.error_box(), n, a.get("method", "sobol"), int(a.get("seed", 0)))
    nwc = int(a.get("worst_cases", 0)) if worst else 0
    if nwc > 0:
        if progress is not None:
            progress("searching worst cases of the design's combinations")
        wc = worst_cases(design.system, design.error_box(), thetas, design.weights, nwc)
        thetas = np.vstack([thetas, wc]) if len(wc) else thetas
    return thetas
