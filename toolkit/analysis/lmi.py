"""Weights κ_i and Lyapunov certificates as semidefinite programs (cvxpy).

* :func:`design_weights` — the κ of one combination that maximises the
  worst-case margin ``t = min_j λ_min(sym Σ_i κ_i M_i(θ_j))`` over a set of
  calibration errors θ_j (eq. 13-14: ``Σ κ_i M_i > 0`` is the paper's
  sufficient condition), subject to ``Σ κ_i = 1`` and ``κ_i ≥ κ_min``:
  maximise ``t`` s.t. ``sym(Σ κ_i M_i(θ_j)) ⪰ t I`` for every j — an SDP.
* :func:`common_lyapunov` — when the paper's test (``P = I``) fails: a
  common ``P ≻ 0`` with ``M_jᵀ P + P M_j ⪰ 2α I`` on the set (continuous
  time, ``ė = −λ M e``).
* :func:`discrete_lyapunov` — the sampled-data counterpart for a chosen λ:
  ``Φ_jᵀ P Φ_j ⪯ r² P`` for the monodromy matrices Φ_j of
  :mod:`toolkit.analysis.sampled` (Schur complement form).

Every solver answer is re-verified with NumPy eigenvalues before it is
returned as verified (STYLE.md, 7). A certificate holds **on the sampled
set** θ_j, not on the whole box; results say so.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import cvxpy as cp
import numpy as np

from toolkit.errors import InputError, SolverError
from toolkit.paper.positivity import DEFAULT_MARGIN, holds, lambda_min_sym, sym

#: solver-output tolerance when comparing the SDP optimum with NumPy (relative to the matrix scale)
SOLVER_TOL = 1e-6
#: eigenvalue floor for a certificate to count as verified (never strict positivity)
CERT_MARGIN = DEFAULT_MARGIN
#: relative slack allowed when re-verifying the linear κ constraint of the solver's answer
RATIO_RTOL = 1e-6
#: condition-number cap of P (normalisation I ⪯ P ⪯ P_COND·I)
P_COND = 1e4


def _solve(prob: cp.Problem, solver: str) -> None:
    """Solve; cvxpy's "may be inaccurate" warning is dropped because every
    answer is re-verified with NumPy (the status is kept in the result)."""
    import warnings

    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="Solution may be inaccurate", category=UserWarning)
        prob.solve(solver=solver, **SOLVER_OPTIONS.get(solver, {}))


#: SDP solvers in the order they are tried (cvxpy ships both)
SOLVERS = ("CLARABEL", "SCS")
#: per-solver options: SCS, the fallback, is a first-order method that can grind for minutes on a problem
#: CLARABEL failed on; it stops at its time limit with a status that is a verdict ("not certified")
SOLVER_OPTIONS = {"SCS": {"time_limit_secs": 20.0}}
#: statuses that are an answer of the solver (a definite infeasible/unbounded is one too: no fallback)
_ANSWERED = ("optimal", "optimal_inaccurate", "infeasible", "infeasible_inaccurate", "unbounded",
             "unbounded_inaccurate")


def solvers() -> list[str]:
    """The installed solvers of :data:`SOLVERS`, in order; :class:`~toolkit.errors.SolverError` if none."""
    inst = cp.installed_solvers()
    found = [s for s in SOLVERS if s in inst]
    if not found:
        raise SolverError(f"no SDP solver among {inst}; cvxpy ships Clarabel and SCS")
    return found


def solver_name() -> str:
    """The first SDP solver tried (recorded in a design's provenance)."""
    return solvers()[0]


_solver = solver_name   # the former private name


def solve_sdp(prob: cp.Problem, what: str, first: str | None = None) -> str:
    """Solve ``prob`` with CLARABEL, then SCS when the first one fails; returns the solver that answered.

    A solver *fails* when it raises (``cvxpy.error.SolverError``, e.g.
    CLARABEL's numerical breakdown) or stops without an answer (iteration
    limit); a definite "infeasible" is an answer and is returned as such.

    Parameters
    ----------
    prob : cvxpy.Problem
    what : str
        The problem, for the error message (e.g. ``"discrete Lyapunov SDP (8 samples)"``).
    first : str, optional
        Solver to try first (the others follow in :data:`SOLVERS` order).

    Raises
    ------
    toolkit.errors.SolverError
        Every solver failed; the message names each one and its error.
    """
    order = solvers()
    if first in order:
        order = [first] + [s for s in order if s != first]
    failures = []
    for name in order:
        try:
            _solve(prob, name)
        except cp.error.SolverError as exc:
            failures.append(f"{name}: {_first_sentence(exc)}")
            continue
        if prob.status in _ANSWERED:
            return name
        failures.append(f"{name}: {prob.status}")
    raise SolverError(f"{what}: " + "; ".join(failures))


@dataclass(frozen=True)
class WeightDesign:
    """Result of :func:`design_weights`.

    Attributes
    ----------
    weights : dict sensor → κ (sums to 1)
    margin : float
        ``min_j λ_min(sym Σ κ_i M_i(θ_j))`` recomputed with NumPy.
    solver_margin : float
        ``t`` reported by the solver.
    baseline_margin : float
        The same margin for the weights given as ``baseline`` (e.g. the system's).
    verified : bool
        NumPy agrees with the solver within :data:`SOLVER_TOL`.
    worst_index : int
    """

    weights: dict
    margin: float
    solver_margin: float
    baseline_margin: float
    verified: bool
    worst_index: int
    solver: str
    status: str

    def as_dict(self) -> dict:
        return {"weights": self.weights, "margin": self.margin, "solver_margin": self.solver_margin,
                "baseline_margin": self.baseline_margin, "verified": self.verified,
                "worst_index": self.worst_index, "solver": self.solver, "status": self.status,
                "holds_on": "sampled set"}


def combined_margin(Ms: Mapping[str, np.ndarray], weights: Mapping[str, float],
                    directions: np.ndarray | None = None) -> np.ndarray:
    """``λ_min(sym Σ κ_i M_i)`` per sample (NumPy); with ``directions`` (N × 6, unit), the directional
    margin ``ξ_jᵀ (Σ κ_i M_i[j]) ξ_j`` of each sample instead (2.5-D cameras: ``M_i[j]`` the local Jacobian
    along ``ξ_j``, so this is ``ξᵀ g(ξ)``, :mod:`toolkit.paper.local25d`)."""
    Mc = sum(k * np.asarray(Ms[s], float) for s, k in weights.items())
    if directions is not None:
        D = np.asarray(directions, float)
        return np.einsum("ni,nij,nj->n", D, Mc, D)
    return lambda_min_sym(Mc)


#: samples the κ SDP starts from (the lowest margins at uniform κ), and added per round where violated
ACTIVE_START = 16
#: a sample is violated when its margin is below the SDP's level by more than this (scaled units)
ACTIVE_TOL = 1e-7


def design_weights(Ms: Mapping[str, np.ndarray], sensors: Sequence[str], kappa_min: float = 0.05,
                   baseline: Mapping[str, float] | None = None, tie_rtol: float = 0.0,
                   ratio_min: tuple | None = None, directions: np.ndarray | None = None) -> WeightDesign:
    """κ maximising the worst-case ``λ_min(sym Σ κ_i M_i(θ_j))`` (SDP), or with ``directions`` the worst
    directional margin ``ξ_jᵀ Σ κ_i M_i[j] ξ_j`` (linear in κ: an LP; 2.5-D cameras).

    Parameters
    ----------
    Ms : dict sensor → (N, 6, 6) stacks at the samples θ_j
    sensors : the sensors of the combination
    kappa_min : lower bound of every κ_i (``m·κ_min ≤ 1``)
    baseline : weights to compare with (margin reported)
    tie_rtol : float
        If > 0 (and ``baseline`` given), a second SDP picks, among the κ whose
        margin is within ``tie_rtol·|t*|`` of the optimum ``t*``, the one
        closest to ``baseline``; ``solver_margin`` is then that floor.
    ratio_min : (force_sensor, [vision sensors], r) or None
        Linear constraint ``κ_force ≥ r · Σ κ_vision`` (the quasi-static
        contact-force bound of :mod:`toolkit.analysis.contact_force`); re-verified.
    directions : (N, 6) ndarray, optional
        One unit twist per sample (:func:`combined_margin`).

    The SDP is posed on an active set: the :data:`ACTIVE_START` samples of
    lowest margin at uniform κ, then, round by round, the samples the
    answer violates (by more than :data:`ACTIVE_TOL`), until it holds on
    every sample. Its optimum is then that of the SDP over all samples, to
    that tolerance; the tie-break starts from the first stage's set.
    """
    sensors = list(sensors)
    m = len(sensors)
    if m * kappa_min > 1.0 + 1e-12:
        raise InputError(f"κ_min = {kappa_min} is infeasible for {m} sensors (need m·κ_min ≤ 1)")
    above, margins, scale, N, what = _margin_model(Ms, sensors, directions)
    k, t = cp.Variable(m), cp.Variable()
    cons = [cp.sum(k) == 1, k >= kappa_min]
    if ratio_min is not None:
        fs, vs, r = ratio_min
        cons.append(k[sensors.index(fs)] >= r * sum(k[sensors.index(v)] for v in vs))

    def solve_on_active(objective, level, first=None, rows=None):
        return _solve_on_active(objective, level, k, t, cons, above, margins, N, f"κ design {what}",
                                directions is not None, first, rows)

    prob, solver, active = solve_on_active(cp.Maximize(t), None)
    if k.value is None:
        raise SolverError(f"κ design: solver {solver} returned {prob.status}")
    if baseline and tie_rtol > 0:
        # second stage: within tie_rtol of the optimum, the weights closest to the baseline
        # (the optimum over a finite sample set is often flat; this avoids fitting its noise)
        t_star = float(t.value)
        k0 = np.array([baseline.get(s, 0.0) for s in sensors], float)
        k_star = np.array(k.value, float)
        try:
            prob2, _, _ = solve_on_active(cp.Minimize(cp.sum_squares(k - k0)), t_star - tie_rtol * abs(t_star), solver,
                                          active)
        except SolverError:     # the second stage is optional: keep the optimum of the first
            prob2 = None
        if prob2 is not None and k.value is not None and (prob2.status or "").startswith("optimal"):
            t.value = t_star - tie_rtol * abs(t_star)
        else:
            k.value = k_star
    return _weight_design(Ms, sensors, k.value, float(t.value) * scale, scale, kappa_min, tie_rtol, ratio_min,
                          baseline, solver, prob.status, None if directions is None else np.asarray(directions, float))


def _margin_model(Ms, sensors: list, directions):
    """The constraints and margins of :func:`design_weights`: ``(above(k, level, rows), margins(κ) (N,), scale,
    N, what)``, directional (linear in κ: an LP) or λ_min(sym Σ κ_i M_i) (an SDP), in units of ``scale``;
    ``margins`` is :func:`combined_margin` in those units."""
    m = len(sensors)

    def margins(kv):
        return combined_margin(Ms, dict(zip(sensors, kv, strict=True)), directions) / scale

    if directions is not None:
        D = np.asarray(directions, float)
        A = np.column_stack([np.einsum("ni,nij,nj->n", D, np.asarray(Ms[s], float), D) for s in sensors])  # N × m
        scale = max(float(np.abs(A).max()), 1e-300)

        def above(k, level, rows):  # one vector constraint
            return [(A[rows] / scale) @ k >= level]

        return above, margins, scale, A.shape[0], f"LP ({A.shape[0]} directional samples)"
    S = [sym(np.asarray(Ms[s], float)) for s in sensors]
    scale = max(float(np.abs(x).max()) for x in S)

    def above(k, level, rows):  # λ_min(sym Σ κ_i M_i) ≥ level on the samples ``rows``: one cone each
        out = []
        for j in rows:
            Aj = sum(k[i] * (S[i][j] / scale) for i in range(m))
            out.append(0.5 * (Aj + Aj.T) >> level * np.eye(6))
        return out

    return above, margins, scale, S[0].shape[0], f"SDP ({S[0].shape[0]} samples)"


def _solve_on_active(objective, level, k, t, cons: list, above, margins, N: int, what: str, every: bool,
                     first: str | None = None, rows: list | None = None) -> tuple[cp.Problem, str, list]:
    """``objective`` subject to ``cons`` and ``above(k, level or t, rows)`` on an active set of samples
    (``every``: all of them; else ``rows``, by default the :data:`ACTIVE_START` lowest margins at uniform κ),
    grown by the samples the answer violates by more than :data:`ACTIVE_TOL` until it holds on all: the
    optimum on every sample to that tolerance, with SDPs of a few dozen cones instead of N (whose
    compilation was the cost). Returns the last problem, the solver that answered and the active set."""
    m = k.shape[0]
    if every:
        rows = list(range(N))
    elif rows is None:
        rows = [int(j) for j in np.argsort(margins(np.full(m, 1.0 / m)))[:ACTIVE_START]]
    rows = list(rows)
    while True:
        prob = cp.Problem(objective, [*cons, *above(k, t if level is None else level, rows)])
        solver = solve_sdp(prob, f"{what}, {len(rows)} of them active", first=first)
        if k.value is None or len(rows) == N:
            return prob, solver, rows
        lv = float(t.value) if level is None else float(level)
        marg = margins(np.asarray(k.value, float))
        bad = [int(j) for j in np.argsort(marg) if marg[j] < lv - ACTIVE_TOL and int(j) not in rows]
        if not bad:
            return prob, solver, rows
        rows += bad[:ACTIVE_START]


def _weight_design(Ms, sensors, k_value, tm: float, scale: float, kappa_min: float, tie_rtol: float, ratio_min,
                   baseline, solver: str, status: str, directions: np.ndarray | None = None) -> WeightDesign:
    """The solver's κ (clipped to κ_min, normalised) re-verified in NumPy: the ratio constraint, the margin
    (:func:`combined_margin`, directional when ``directions`` is given) against the solver's ``t``."""
    kv = np.clip(np.asarray(k_value, float), kappa_min, None)
    kv = kv / kv.sum()
    w = {s: float(v) for s, v in zip(sensors, kv)}
    if ratio_min is not None:
        fs, vs, r = ratio_min
        kc = sum(w[v] for v in vs)
        if w[fs] < r * kc * (1 - RATIO_RTOL):
            raise SolverError(f"κ design: solver answer violates κ_{fs} ≥ {r:.4g}·κ_vision ({w[fs]:.6g} vs {r * kc:.6g})")
    marg = combined_margin(Ms, w, directions)
    tol = SOLVER_TOL * scale * 10 + 1e-6 * abs(tm)
    verified = (float(marg.min()) >= tm - tol) if tie_rtol > 0 else abs(float(marg.min()) - tm) <= tol
    base = float(combined_margin(Ms, baseline, directions).min()) if baseline else float("nan")
    return WeightDesign(w, float(marg.min()), tm, base, bool(verified), int(np.argmin(marg)), solver, status)


@dataclass(frozen=True)
class Certificate:
    """A quadratic Lyapunov certificate ``V = eᵀ P e`` on a sampled set.

    Attributes
    ----------
    kind : {"continuous", "discrete"}
    P : (n, n) ndarray or None
    margin : float
        Continuous: ``min_j λ_min(M_jᵀP + PM_j) / (2 λ_max(P))`` (decay rate of √V per unit λ).
        Discrete: ``1 − r`` with ``r² = max_j λ_max(P^{-1/2} Φ_jᵀ P Φ_j P^{-1/2})``.
    verified : bool
        NumPy eigenvalues confirm it (≥ :data:`CERT_MARGIN`).
    trivial : bool
        ``P = I`` already works (the paper's test).
    """

    kind: str
    P: np.ndarray | None
    margin: float
    verified: bool
    trivial: bool
    samples: int
    solver: str
    status: str
    condition_number: float

    @property
    def label(self) -> str:
        return f"holds on the sampled set ({self.samples} calibration errors)" if self.verified else "not found"

    def as_dict(self) -> dict:
        return {"kind": self.kind, "margin": self.margin, "verified": self.verified, "trivial": self.trivial,
                "samples": self.samples, "solver": self.solver, "status": self.status,
                "condition_number": self.condition_number, "label": self.label}


def verify_continuous(P: np.ndarray, Ms: np.ndarray) -> float:
    """``min_j λ_min(M_jᵀP + PM_j) / (2 λ_max(P))`` with NumPy."""
    Ms = np.asarray(Ms, float)
    Q = np.swapaxes(Ms, -1, -2) @ P + P @ Ms
    return float(np.linalg.eigvalsh(0.5 * (Q + np.swapaxes(Q, -1, -2)))[:, 0].min() / (2 * np.linalg.eigvalsh(P)[-1]))


def verify_discrete(P: np.ndarray, Phis: np.ndarray) -> float:
    """``r = max_j sqrt(λ_max(P^{-1/2} Φ_jᵀ P Φ_j P^{-1/2}))`` with NumPy (``V`` shrinks by r² per period)."""
    w, U = np.linalg.eigh(P)
    if w[0] <= 0:
        return float("inf")
    Pih = U @ np.diag(w ** -0.5) @ U.T
    Ph = U @ np.diag(w ** 0.5) @ U.T
    X = Ph @ np.asarray(Phis, float) @ Pih          # P^{1/2} Φ P^{-1/2}
    return float(np.sqrt(np.linalg.eigvalsh(np.swapaxes(X, -1, -2) @ X)[:, -1].max()))


def common_lyapunov(Ms: np.ndarray) -> Certificate:
    """Common ``P ≻ 0`` with ``M_jᵀP + PM_j ≻ 0`` for every sample (``ė = −λ M e``).

    Tries ``P = I`` (the paper's test, eq. 13) first; otherwise maximises α
    subject to ``M_jᵀP + PM_j ⪰ 2α I``, ``I ⪯ P ⪯ P_COND·I``.
    """
    Ms = np.asarray(Ms, float)
    N, n, _ = Ms.shape
    m0 = verify_continuous(np.eye(n), Ms)
    if holds(m0, CERT_MARGIN):
        return Certificate("continuous", np.eye(n), m0, True, True, N, "none", "P = I", 1.0)
    scale = float(np.abs(Ms).max())
    P = cp.Variable((n, n), symmetric=True)
    a = cp.Variable()
    cons = [P >> np.eye(n), P << P_COND * np.eye(n)]
    for j in range(N):
        Mj = Ms[j] / scale
        Q = Mj.T @ P + P @ Mj
        cons.append(0.5 * (Q + Q.T) >> 2 * a * np.eye(n))
    prob = cp.Problem(cp.Maximize(a), cons)
    solver = solve_sdp(prob, f"common Lyapunov SDP ({N} samples)")
    if P.value is None:
        return Certificate("continuous", None, float("nan"), False, False, N, solver, prob.status, float("nan"))
    Pv = 0.5 * (P.value + P.value.T)
    marg = verify_continuous(Pv, Ms)
    ev = np.linalg.eigvalsh(Pv)
    return Certificate("continuous", Pv, marg, bool(marg >= CERT_MARGIN and ev[0] > 0), False, N, solver,
                       prob.status, float(ev[-1] / ev[0]))


def reduce_lifted(Phis: np.ndarray) -> np.ndarray:
    """Drop the coordinates no sample's Φ reads (all-zero columns).

    A held task that is resampled at the first tick of the period is
    overwritten before it is used, so its column of Φ is zero. With those
    coordinates last, ``Φ = [[A, 0], [C, 0]]``: the spectrum is that of ``A``
    plus zeros, and a certificate for ``A`` is one for the loop. Removing
    them keeps the LMI strictly feasible (and ~15× faster to solve).
    """
    keep = np.where(np.abs(Phis).sum(axis=(0, 1)) > 0)[0]
    return Phis[:, keep][:, :, keep]


def discrete_lyapunov(Phis: np.ndarray, r: float | None = None) -> Certificate:
    """Common ``P ≻ 0`` with ``Φ_jᵀ P Φ_j ⪯ r² P`` (sampled-data loop at a chosen λ).

    ``r`` defaults to halfway between the worst spectral radius and 1.
    ``P = I`` is tried first (``‖Φ_j‖₂ ≤ r``). Coordinates Φ never reads
    are removed first (:func:`reduce_lifted`); ``P`` is for the rest. The
    SDP grows fast with the number of samples: pass the worst few and check
    the returned ``P`` on all of them with :func:`verify_discrete`.

    Solvers: CLARABEL, as posed then balanced (:func:`_discrete_attempts`),
    then SCS the same way; the first answer is kept (and re-verified here).

    Raises
    ------
    toolkit.errors.SolverError
        No solver answered (e.g. CLARABEL's numerical breakdown on ρ(Φ) ≈ 0.999
        with SCS failing too); the caller decides (the study reports a verdict).
    """
    Phis = reduce_lifted(np.asarray(Phis, float))
    N, n, _ = Phis.shape
    rho = float(np.abs(np.linalg.eigvals(Phis)).max())
    if rho >= 1.0:
        return Certificate("discrete", None, 1.0 - rho, False, False, N, "none", "unstable sample", float("nan"))
    r = 0.5 * (1.0 + rho) if r is None else r
    rI = verify_discrete(np.eye(n), Phis)
    if rI < 1.0 - CERT_MARGIN:
        return Certificate("discrete", np.eye(n), 1.0 - rI, True, True, N, "none", "P = I", 1.0)
    Pv, solver, status = _discrete_attempts(Phis, r)
    if Pv is None:
        return Certificate("discrete", None, float("nan"), False, False, N, solver, status, float("nan"))
    Pv = 0.5 * (Pv + Pv.T)
    rv = verify_discrete(Pv, Phis)
    ev = np.linalg.eigvalsh(Pv)
    return Certificate("discrete", Pv, 1.0 - rv, bool(rv < 1.0 - CERT_MARGIN and ev[0] > 0), False, N, solver,
                       status, float(ev[-1] / ev[0]))


def _discrete_attempts(Phis: np.ndarray, r: float) -> tuple[np.ndarray | None, str, str]:
    """The SDP of :func:`discrete_lyapunov` with each solver, first as posed, then balanced.

    Balanced: in coordinates ``z = D z̃`` (``Φ̃ = D⁻¹ Φ D``, ``P = D⁻ᵀ P̃ D⁻¹``, D diagonal,
    :func:`_balancing`), which evens out the scales of the lifted force and vision states;
    the answer is mapped back and re-verified on Φ by the caller. The first attempt that
    answers (a P, or a definite "infeasible") is returned as ``(P or None, solver, status)``.

    Raises
    ------
    toolkit.errors.SolverError
        Every attempt failed; the message names each one.
    """
    N, n, _ = Phis.shape
    D = _balancing(Phis)
    Di = np.diag(1.0 / np.diag(D))
    failures = []
    for name in solvers():
        for balanced in (False, True):
            X = np.linalg.solve(D, Phis) @ D if balanced else Phis
            label = f"{name} (balanced)" if balanced else name
            try:
                Pt, status = _discrete_sdp(X, r, name)
            except cp.error.SolverError as exc:
                failures.append(f"{label}: {_first_sentence(exc)}")
                continue
            if status not in _ANSWERED:
                failures.append(f"{label}: {status}")
                continue
            if balanced:
                return (None if Pt is None else Di @ Pt @ Di), name, f"{status} (balanced)"
            return Pt, name, status
    raise SolverError(f"discrete Lyapunov SDP ({N} samples, {n} states): " + "; ".join(failures))


def _first_sentence(exc: Exception) -> str:
    """cvxpy's "Solver 'X' failed. Try another solver, or ..." → "Solver 'X' failed"."""
    text = str(exc).strip()
    return text.split(". ")[0].rstrip(".") if text else type(exc).__name__


def _discrete_sdp(Phis: np.ndarray, r: float, solver: str) -> tuple[np.ndarray | None, str]:
    """min tr P / n s.t. ``r²P − Φ_jᵀ P Φ_j ⪰ 0`` for every Φ_j, ``I ⪯ P ⪯ P_COND·I``, one solver.

    The constraint is linear in P as it stands (Φ_j are numbers), so each sample is an n × n
    cone; the equivalent Schur form ``[[r²P, ΦᵀP], [PΦ, P]] ⪰ 0`` needs 2n × 2n cones, about 4×
    the cone variables and 8× the factorisation work per interior-point iteration.

    Returns ``(P or None, status)``; raises ``cvxpy.error.SolverError`` as the solver does.
    """
    N, n, _ = Phis.shape
    P = cp.Variable((n, n), symmetric=True)
    cons = [P >> np.eye(n), P << P_COND * np.eye(n)]
    for j in range(N):
        F = Phis[j]
        blk = r * r * P - F.T @ P @ F
        cons.append(0.5 * (blk + blk.T) >> 0)
    prob = cp.Problem(cp.Minimize(cp.trace(P) / n), cons)
    _solve(prob, solver)
    return (None if P.value is None else np.array(P.value, float)), prob.status


def _balancing(Phis: np.ndarray) -> np.ndarray:
    """Diagonal D (powers of 2) balancing the rows and columns of Σ_j |Φ_j| (``scipy.linalg.matrix_balance``)."""
    from scipy.linalg import matrix_balance

    _, D = matrix_balance(np.abs(Phis).sum(axis=0), permute=False)
    return D
