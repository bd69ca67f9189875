"""The worst calibration error: smallest margin over the error box by NLP.

Two conditions on ``M(θ)`` (``toolkit.paper.positivity``):

* ``"sym"`` — ``λ_min(sym M(θ))`` (the paper's ``M > 0``, eq. 13, 17, 27).
  Its minimum over the box is a smooth NLP: minimise the Rayleigh quotient

  .. math:: \\min_{θ ∈ Θ,\\ ‖x‖ = 1} x^T M(θ) x

  (``xᵀMx = xᵀ sym(M) x``), with variables ``(θ, x)`` and exact Hessians
  from the CasADi graph.
* ``"eig"`` — ``min Re eig M(θ)`` (local exponential stability of
  ``ė = −λ M e``, eq. 12). Smooth formulation: the eigen-pair
  ``M (v_r + i v_i) = (a + i b)(v_r + i v_i)`` as 12 equality constraints,
  ``‖v_r‖² + ‖v_i‖² = 1``, the phase fixed by ``Im v_k = 0``, minimise ``a``.

Both are solved by IPOPT (shipped with casadi) from the best points of a
seeded sample of the box (Sobol points plus box vertices), then every
candidate is **re-verified** by recomputing ``M`` through the numpy backend
(``System.matrices`` with numbers, independent of the CasADi Function) and
its eigenvalues with numpy. The reported margin is that re-verified value,
the smallest over all NLP answers *and* the seeds, so it is attained at the
reported ``θ`` and is never above the best sample.

A worst case is an upper bound of the true minimum (found, not proven); for
proofs see :mod:`toolkit.analysis.robust.certify`.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import casadi as ca
import numpy as np
from scipy.stats import qmc

from toolkit.errors import InputError, NumericsError
from toolkit.paper.calibration import check_seed
from toolkit.paper.combination import closed_loop_matrix
from toolkit.paper.positivity import DEFAULT_MARGIN, classify, holds
from toolkit.paper.positivity import sym as sym_part
from toolkit.paper.system import System

#: the two conditions
CONDITIONS = ("sym", "eig")
#: IPOPT's convergence tolerance (solver output ≈ 1e-6 is trusted, STYLE.md 6)
NLP_TOL = 1e-10
#: disagreement allowed between the NLP objective and the numpy recomputation
VERIFY_TOL = 1e-6
#: default sample size used to seed the multistart
DEFAULT_SAMPLES = 2048
#: default number of IPOPT starts
DEFAULT_STARTS = 4
#: box vertices added to the seeds when there are at most 2**MAX_VERTEX_DIM
MAX_VERTEX_DIM = 11


def output_unit(system: System, output: str) -> str:
    """Unit of the entries of ``M_output``: ``1`` (camera), ``1/s`` (force), or mixed."""
    subs = system.subsystems
    if output in subs:
        return "1" if subs[output].kind == "camera" else "1/s"
    kinds = {subs[k].kind for k in system.combinations[output]}
    if kinds == {"camera"}:
        return "1"
    if kinds == {"force"}:
        return "1/s"
    return "1 (camera) + 1/s (force), summed with numeric κ (docs/conventions.md)"


def condition_value(M: np.ndarray, condition: str) -> np.ndarray:
    """``λ_min(sym M)`` or ``min Re eig M`` of one matrix or a stack (numpy)."""
    if condition == "sym":
        return np.linalg.eigvalsh(sym_part(M))[..., 0]
    if condition == "eig":
        return np.linalg.eigvals(np.asarray(M, float)).real.min(axis=-1)
    raise InputError(f"condition must be one of {', '.join(CONDITIONS)}, got {condition!r}")


def _check_output(system: System, output: str) -> None:
    if output not in system.output_names:
        raise InputError(f"unknown subsystem or combination {output!r}; known: {', '.join(system.output_names)}")


def numeric_matrix(system: System, output: str, theta: np.ndarray) -> np.ndarray:
    """``M_output(θ)`` through the numpy backend (only the sensors it needs; eq. 14 for combinations)."""
    errs = system.split(np.asarray(theta, float))
    subs = system.subsystems
    if output in subs:
        return np.asarray(system.subsystem_M(output, errs[output]), float)
    w = system.combinations[output]
    return np.asarray(closed_loop_matrix([w[k] for k in w], [np.asarray(system.subsystem_M(k, errs[k]), float) for k in w]), float)


class WorstCaseProblem:
    """The NLPs of one output (subsystem or combination), built once and reused.

    Only the parameters ``M_output`` depends on are variables (the others
    stay at θ = 0, which does not change ``M_output``). Variables are
    normalised, ``θ_j = u_j · span_j`` with ``span_j = max(|lo_j|, |hi_j|)``,
    so IPOPT sees ranges of order 1.

    Parameters
    ----------
    system : System
    output : str
        A name of ``system.output_names``.
    """

    def __init__(self, system: System, output: str):
        _check_output(system, output)
        self.system = system
        self.output = output
        self.unit = output_unit(system, output)
        k = system.output_names.index(output)
        dim = system.box.dim
        th = ca.SX.sym("theta", dim)
        M_full = system.function(th)[k]
        J = ca.jacobian(ca.vec(M_full), th)
        self.index = np.array([j for j in range(dim) if J[:, j].nnz() > 0], int)
        n = len(self.index)
        self.n = n
        lo, hi = system.box.lo[self.index], system.box.hi[self.index]
        span = np.maximum(np.abs(lo), np.abs(hi))
        self.span = np.where(span > 0, span, 1.0)
        u = ca.SX.sym("u", n)
        full = ca.SX.zeros(dim, 1)
        for a, j in enumerate(self.index):
            full[int(j)] = u[a] * float(self.span[a])
        M = system.function(full)[k]
        self.M_u = M
        self.u = u
        #: the full θ (SX, file units) as a function of ``u``
        self.theta_sx = full
        #: named Function u (normalised) → M
        self.M_fun = ca.Function(f"M_{output}_of_u", [u], [M], ["u"], ["M"])
        self._map = None
        self._sym_solver = None
        self._eig_solver = None

    # -- numbers ---------------------------------------------------------
    def theta_full(self, u: np.ndarray) -> np.ndarray:
        """Full θ (file units) from normalised relevant coordinates ``u`` (… × n)."""
        u = np.atleast_2d(np.asarray(u, float))
        th = np.zeros((u.shape[0], self.system.box.dim))
        th[:, self.index] = u * self.span
        return th

    def u_of_theta(self, theta: np.ndarray) -> np.ndarray:
        theta = np.atleast_2d(np.asarray(theta, float))
        return theta[:, self.index] / self.span

    def evaluate_u(self, U: np.ndarray, chunk: int = 2048) -> np.ndarray:
        """``M`` at many normalised points (N × n) → (N, 6, 6), CasADi map.

        Evaluated through ``Function.buffer()`` on numpy memory (no ``DM``
        round trip: converting a 6 × 6m ``DM`` to numpy element by element
        cost more than the map itself). The buffers belong to the problem:
        one ``WorstCaseProblem`` is not to be evaluated from two threads at
        once (the report's parallel outputs are processes, each with its own).
        """
        U = np.atleast_2d(np.asarray(U, float))
        N = U.shape[0]
        if self._map is None or self._map[0].size2_in(0) != min(chunk, max(N, 1)):
            fmap = self.M_fun.map(min(chunk, max(N, 1)), "thread", 2)
            m = fmap.size2_in(0)
            blk = np.zeros((m, self.n))            # column-major n × m: point i is row i
            res = np.zeros((m, 6, 6))              # column-major 6 × 6m: M_i[r, c] at res[i, c, r]
            buf, trigger = fmap.buffer()
            buf.set_arg(0, memoryview(blk))
            buf.set_res(0, memoryview(res))
            self._map = (fmap, blk, res, buf, trigger)
        _, blk, res, _, trigger = self._map
        m = blk.shape[0]
        out = np.empty((N, 6, 6))
        for s in range(0, N, m):
            nb = min(m, N - s)
            blk[:nb] = U[s:s + nb]
            blk[nb:] = 0.0
            trigger()
            out[s:s + nb] = np.swapaxes(res[:nb], 1, 2)
        return out

    def verify(self, theta: np.ndarray, condition: str) -> float:
        """Condition at ``θ`` recomputed through the numpy backend (independent check)."""
        return float(condition_value(numeric_matrix(self.system, self.output, theta), condition))

    # -- solvers ---------------------------------------------------------
    @staticmethod
    def _opts() -> dict:
        return {
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "print_time": False,
            "ipopt.tol": NLP_TOL,
            "ipopt.max_iter": 200,
        }

    def sym_solver(self) -> ca.Function:
        """IPOPT: ``min xᵀ M(u) x`` s.t. ``xᵀx = 1``, ``u`` in bounds."""
        if self._sym_solver is None:
            x = ca.SX.sym("x", 6)
            f = ca.mtimes([x.T, self.M_u, x])
            g = ca.dot(x, x)
            nlp = {"x": ca.vertcat(self.u, x), "f": f, "g": g}
            self._sym_solver = ca.nlpsol(f"worst_sym_{self.output}", "ipopt", nlp, self._opts())
        return self._sym_solver

    def eig_solver(self) -> ca.Function:
        """IPOPT: ``min a`` s.t. ``M v = (a + ib) v``, ``‖v‖ = 1``, ``pᵀ Im v = 0``."""
        if self._eig_solver is None:
            vr, vi = ca.SX.sym("vr", 6), ca.SX.sym("vi", 6)
            a, b = ca.SX.sym("a"), ca.SX.sym("b")
            p = ca.SX.sym("p", 6)  # one-hot phase selector
            M = self.M_u
            g = ca.vertcat(
                M @ vr - a * vr + b * vi,
                M @ vi - b * vr - a * vi,
                ca.dot(vr, vr) + ca.dot(vi, vi) - 1.0,
                ca.dot(p, vi),
            )
            nlp = {"x": ca.vertcat(self.u, vr, vi, a, b), "f": a, "g": g, "p": p}
            self._eig_solver = ca.nlpsol(f"worst_eig_{self.output}", "ipopt", nlp, self._opts())
        return self._eig_solver


@dataclass(frozen=True)
class WorstCase:
    """The worst calibration error found for one output and condition.

    Attributes
    ----------
    output : str
        Subsystem or combination.
    condition : {"sym", "eig"}
    value : float
        The margin at ``theta`` recomputed in numpy (the reported worst case).
    theta : tuple of float
        Full θ (file units, ordered like ``system.box.params``).
    sampled_value : float
        Best value among the seed samples (numpy eigenvalues).
    nlp_value : float
        Best objective returned by IPOPT (nan if every start failed).
    verified : bool
        The NLP objective and the numpy recomputation agree to ``VERIFY_TOL``
        at the reported point (or the reported point is a sample).
    source : {"nlp", "sample"}
    n_samples, n_starts : int
    statuses : tuple of str
        IPOPT return status of each start.
    scale : float
        The box was ``system.box.scaled(scale)``.
    time_s : float
    unit : str
    """

    output: str
    condition: str
    value: float
    theta: tuple
    sampled_value: float
    nlp_value: float
    verified: bool
    source: str
    n_samples: int
    n_starts: int
    statuses: tuple
    scale: float
    time_s: float
    unit: str
    definiteness: str = ""
    keys: tuple = field(default=(), repr=False)
    units: tuple = field(default=(), repr=False)
    lo: tuple = field(default=(), repr=False)
    hi: tuple = field(default=(), repr=False)

    def holds(self, margin: float = DEFAULT_MARGIN) -> bool:
        """No error in the box brings the condition to ``margin`` or below (as far as found)."""
        return holds(self.value, margin)

    def worst_errors(self, rel_tol: float = 1e-9) -> dict:
        """Non-zero components of ``theta``: ``key → {value, unit, lo, hi, at_bound}``."""
        out = {}
        for k, v, u, lo, hi in zip(self.keys, self.theta, self.units, self.lo, self.hi):
            if v == 0.0:
                continue
            w = max(abs(lo), abs(hi), 1e-300)
            at = "lo" if abs(v - lo) <= rel_tol * w + 1e-9 * w else "hi" if abs(v - hi) <= 1e-9 * w else ""
            out[k] = {"value": v, "unit": u, "lo": lo, "hi": hi, "at_bound": at}
        return out

    def as_dict(self) -> dict:
        return {
            "output": self.output,
            "condition": self.condition,
            "condition_text": "lambda_min(sym M)" if self.condition == "sym" else "min Re eig(M)",
            "value": self.value,
            "unit": self.unit,
            "label": "found (multistart NLP, re-verified in numpy), not proven",
            "source": self.source,
            "verified": self.verified,
            "definiteness": self.definiteness,
            "sampled_value": self.sampled_value,
            "nlp_value": self.nlp_value,
            "n_samples": self.n_samples,
            "n_starts": self.n_starts,
            "statuses": list(self.statuses),
            "scale": self.scale,
            "time_s": self.time_s,
            "theta": self.worst_errors(),
        }


def _seeds(problem: WorstCaseProblem, lo_u: np.ndarray, hi_u: np.ndarray, n_samples: int, seed: int) -> np.ndarray:
    """Sobol points of the (normalised) box plus its vertices (or random vertices)."""
    n = problem.n
    if n == 0:
        return np.zeros((1, 0))
    m = max(int(2 ** np.ceil(np.log2(max(n_samples, 2)))), 2)
    U = qmc.Sobol(d=n, scramble=True, seed=seed).random(m)
    pts = [lo_u + U * (hi_u - lo_u), np.zeros((1, n)).clip(lo_u, hi_u)]
    if n <= MAX_VERTEX_DIM:
        V = np.array(np.meshgrid(*[[a, b] for a, b in zip(lo_u, hi_u)], indexing="ij")).reshape(n, -1).T
    else:
        bits = np.random.default_rng(seed).integers(0, 2, (min(2 ** MAX_VERTEX_DIM, n_samples), n))
        V = np.where(bits == 1, hi_u, lo_u)
    pts.append(V)
    return np.vstack(pts)


def _pick_starts(U: np.ndarray, vals: np.ndarray, k: int) -> list[int]:
    """Indices of the ``k`` best seeds, skipping near-duplicates."""
    order = np.argsort(vals)
    chosen: list[int] = []
    for i in order:
        if all(np.max(np.abs(U[i] - U[j])) > 1e-3 for j in chosen):
            chosen.append(int(i))
        if len(chosen) >= k:
            break
    return chosen


def _nlp_from(P: WorstCaseProblem, condition: str, u0: np.ndarray, M0: np.ndarray, lo_u: np.ndarray,
              hi_u: np.ndarray) -> tuple[tuple[np.ndarray, float, str] | None, str]:
    """One IPOPT local search from seed ``u0`` (``M0`` = M there): the candidate and the solver status."""
    try:
        if condition == "sym":
            _, V = np.linalg.eigh(sym_part(M0))
            solver = P.sym_solver()
            res = solver(x0=np.r_[u0, V[:, 0]], lbx=np.r_[lo_u, -2 * np.ones(6)], ubx=np.r_[hi_u, 2 * np.ones(6)], lbg=1.0, ubg=1.0)
        else:
            w, V = np.linalg.eig(M0)
            j = int(np.argmin(w.real))
            v = V[:, j]
            kk = int(np.argmax(np.abs(v)))
            v = v * np.exp(-1j * np.angle(v[kk]))
            v = v / np.linalg.norm(v)
            solver = P.eig_solver()
            big = 1e6
            x0 = np.r_[u0, v.real, v.imag, w[j].real, w[j].imag]
            lbx = np.r_[lo_u, -2 * np.ones(12), -big, -big]
            ubx = np.r_[hi_u, 2 * np.ones(12), big, big]
            res = solver(x0=x0, lbx=lbx, ubx=ubx, lbg=0.0, ubg=0.0, p=np.eye(6)[kk])
        status = solver.stats()["return_status"]
        z = np.asarray(res["x"]).reshape(-1)
        return (np.clip(z[:P.n], lo_u, hi_u), float(res["f"]), "nlp"), status
    except RuntimeError as exc:  # IPOPT evaluation error (e.g. NaN): keep the seeds
        return None, f"error: {exc}".splitlines()[0][:80]


def _best_verified(P: WorstCaseProblem, condition: str,
                   candidates: list[tuple[np.ndarray, float, str]]) -> tuple[np.ndarray, float, str, bool] | None:
    """Independent re-verification of every candidate (numpy); the smallest, or None if none is finite."""
    best = None
    for u, fval, src in candidates:
        th = P.theta_full(u)[0]
        v = P.verify(th, condition)
        if not np.isfinite(v):
            continue
        ok = src == "sample" or abs(v - fval) <= VERIFY_TOL * max(1.0, abs(v))
        if best is None or v < best[1]:
            best = (th, v, src, ok)
    return best


def worst_case(
    system: System,
    output: str,
    condition: str = "sym",
    *,
    scale: float = 1.0,
    n_samples: int = DEFAULT_SAMPLES,
    n_starts: int = DEFAULT_STARTS,
    seed: int = 0,
    problem: WorstCaseProblem | None = None,
) -> WorstCase:
    """Smallest margin of ``output`` over ``system.box.scaled(scale)``.

    Parameters
    ----------
    system : System
    output : str
        Subsystem or combination name.
    condition : {"sym", "eig"}
        ``λ_min(sym M)`` or ``min Re eig M``.
    scale : float
        Scaling of the box about θ = 0 (1 = the file's box).
    n_samples : int
        Sobol seed points (rounded up to a power of 2); box vertices are added.
    n_starts : int
        IPOPT starts from the best distinct seeds.
    seed : int
        Seed of the scrambled Sobol sequence (reproducible; ≥ 0).
    problem : WorstCaseProblem, optional
        Reuse a built problem (the radius search calls this many times).

    Returns
    -------
    WorstCase

    Examples
    --------
    >>> from toolkit.spec.system_file import load_system
    >>> wc = worst_case(load_system(None), "left")
    >>> wc.value < 1.0 and wc.verified
    True
    """
    if condition not in CONDITIONS:
        raise InputError(f"condition must be one of {', '.join(CONDITIONS)}, got {condition!r}")
    if not scale >= 0:
        raise InputError(f"scale must be ≥ 0, got {scale}")
    seed = check_seed(seed)
    t0 = time.perf_counter()
    P = problem if problem is not None else WorstCaseProblem(system, output)
    if P.output != output or P.system is not system:
        raise InputError("worst_case: the problem given was built for another system or output")
    box = system.box.scaled(scale)      # a relative error's bound stops at −99.9 %
    lo_u = np.minimum(box.lo[P.index], box.hi[P.index]) / P.span
    hi_u = np.maximum(box.lo[P.index], box.hi[P.index]) / P.span
    U = _seeds(P, lo_u, hi_u, n_samples, seed)
    Ms = P.evaluate_u(U)
    vals = condition_value(Ms, condition)
    vals = np.where(np.isfinite(vals), vals, np.inf)
    starts = _pick_starts(U, vals, n_starts) if P.n > 0 else [0]
    candidates: list[tuple[np.ndarray, float, str]] = [(U[int(np.argmin(vals))], float(np.min(vals)), "sample")]
    statuses: list[str] = []
    for i in starts if P.n > 0 else []:
        cand, status = _nlp_from(P, condition, U[i], Ms[i], lo_u, hi_u)
        statuses.append(status)
        if cand is not None:
            candidates.append(cand)
    nlp_vals = [f for _, f, src in candidates if src == "nlp"]
    nlp_best = min(nlp_vals) if nlp_vals else np.nan
    best = _best_verified(P, condition, candidates)
    if best is None:
        raise NumericsError(f"worst case of {output!r}: M is not finite anywhere tried in the box scaled by {scale}")
    th, v, src, ok = best
    definiteness = classify(numeric_matrix(system, output, th)).definiteness
    return WorstCase(
        output=output,
        condition=condition,
        value=float(v),
        theta=tuple(float(a) for a in th),
        sampled_value=float(candidates[0][1]),
        nlp_value=float(nlp_best),
        verified=bool(ok),
        source=src,
        n_samples=int(U.shape[0]),
        n_starts=len(statuses),
        statuses=tuple(statuses),
        scale=float(scale),
        time_s=time.perf_counter() - t0,
        unit=P.unit,
        definiteness=definiteness,
        keys=tuple(box.keys),
        units=tuple(p.unit for p in box.params),
        lo=tuple(float(a) for a in box.lo),
        hi=tuple(float(a) for a in box.hi),
    )


def worst_cases(
    system: System,
    outputs: Sequence[str] | None = None,
    conditions: Sequence[str] = ("sym",),
    **kw,
) -> dict[str, dict[str, WorstCase]]:
    """:func:`worst_case` for several outputs (default: all) and conditions.

    Returns ``{output: {condition: WorstCase}}``.
    """
    outs = list(outputs) if outputs else system.output_names
    res: dict[str, dict[str, WorstCase]] = {}
    for o in outs:
        P = WorstCaseProblem(system, o)
        res[o] = {c: worst_case(system, o, c, problem=P, **kw) for c in conditions}
    return res


def _margins(system: System, th: np.ndarray, outs: Sequence[str], conditions: Sequence[str]) -> dict:
    """Margins at many θ: the sweep engine's fast evaluator when present, else ``system.evaluate``."""
    try:
        from toolkit.analysis.sweeps import evaluate_margins
    except ImportError:  # pragma: no cover - the sweep engine is optional
        evaluate_margins = None
    if evaluate_margins is not None:
        r = evaluate_margins(system, th, backend="auto")
        key = {"sym": "lambda_min_sym", "eig": "min_real_eig"}
        return {o: {c: np.asarray(r[o][key[c]], float) for c in conditions} for o in outs}
    Ms = system.evaluate(th)
    return {o: {c: condition_value(Ms[o], c) for c in conditions} for o in outs}


def sampled_minimum(
    system: System,
    n: int,
    *,
    outputs: Sequence[str] | None = None,
    conditions: Sequence[str] = ("sym",),
    seed: int = 0,
    chunk: int = 50_000,
) -> dict[str, dict[str, dict]]:
    """Best of ``n`` uniform random samples of the box (the brute-force baseline).

    Evaluates in chunks (memory stays bounded) with the sweep engine's
    ``evaluate_margins`` (``toolkit.analysis.sweeps``; falls back to
    ``system.evaluate`` + numpy eigenvalues). Chunk ``i`` uses
    ``box.sample(…, "random", seed + i)``.

    Returns ``{output: {condition: {"value", "theta", "n"}}}``.
    """
    outs = list(outputs) if outputs else system.output_names
    best = {o: {c: {"value": np.inf, "theta": None, "n": 0} for c in conditions} for o in outs}
    done = 0
    i = 0
    while done < n:
        m = min(chunk, n - done)
        th = system.box.sample(m, "random", seed + i)
        vals = _margins(system, th, outs, conditions)
        for o in outs:
            for c in conditions:
                v = vals[o][c]
                j = int(np.nanargmin(v))
                b = best[o][c]
                b["n"] += m
                if v[j] < b["value"]:
                    b["value"], b["theta"] = float(v[j]), th[j].copy()
        done += m
        i += 1
    return best
