"""Certified cells: proofs that ``λ_min(sym M(θ)) ≥ margin`` over whole boxes of errors.

A verdict from samples (``toolkit.analysis.robust.worstcase``, sweeps) is *sampled*:
it says nothing between the points. Here a cell ``C`` of the error box is
*certified* when a rigorous lower bound of ``λ_min(sym M(θ))`` over all of
``C`` exceeds the margin (:class:`CellBounder`): over the CasADi expression
graph of ``M`` (rounding accounted for), a second-order Taylor model
(:mod:`toolkit.native.taylor`) encloses ``sym M`` on the cell as
``S(c) + Σ ε_k A_k + Σ ε_k ε_l Q_kl + R`` with a third-order remainder, and
affine arithmetic (:mod:`toolkit.native.affine`) as ``S_0 + Σ ε_k A_k + R``;
concavity of ``λ_min``, Loewner bounds of the quadratic terms and Weyl's
inequality turn each into a bound, and the larger one is kept.

Cells that are not certified are split along the dimension whose two halves
have the largest smaller bound (largest cells first) up to a budget: the
refinement concentrates near the boundary ``λ_min = margin``. A cell whose
centre violates the condition (re-verified through the numpy backend) is
*refuted*; the others are *undecided*. The result lists every leaf cell
with its status and the certified / refuted / undecided volume fractions.

A force sensor's ``M`` (eq. 26) is a sum of rank-one terms ``k_j a_j b_jᵀ``;
:class:`RankOneBounder` bounds it through ``‖a_j/c_j − c_j b_j‖²``, which is
exactly 0 for the default wrist (semidefinite, eq. 27): one cell. On the
default system the full 11-D box of a camera is certified in about 1600
cells, and the combinations by composition of their members' certificates
(docs/robustness.md, "Certified cells").
"""

from __future__ import annotations

import dataclasses
import heapq
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np

from toolkit.errors import InputError
from toolkit.native.affine import AffineFunction
from toolkit.native.taylor import TaylorFunction
from toolkit.paper.positivity import DEFAULT_MARGIN, check_margin, holds
from toolkit.paper.positivity import sym as sym_part
from toolkit.paper.system import System

from .worstcase import WorstCaseProblem

#: relative allowance for the rounding of numpy's symmetric eigenvalues (≫ n·eps for 6×6)
EIG_ROUND_RTOL = 1e-12
#: default budget of leaf cells
DEFAULT_MAX_CELLS = 2000
#: a cell is not split more than this many times
DEFAULT_MAX_DEPTH = 60
#: cells bounded per affine batch
BATCH = 128
#: dimensions whose vertices are enumerated in the concave bound (2**VERTEX_DIMS matrices per cell)
VERTEX_DIMS = 6

#: noise symbols for the first nonlinear errors of the rank-one enclosure (the normal's sin/cos and their
#: products: correlated between ``a`` and ``b``, they cancel in ``a/c − c b`` only with their own symbols)
RANK_ONE_SYMBOLS = 16

STATUSES = ("certified", "refuted", "undecided")


def _sym(X: np.ndarray) -> np.ndarray:
    return 0.5 * (X + np.swapaxes(X, -1, -2))


def _spectral(X: np.ndarray, fn) -> np.ndarray:
    """``V fn(Λ) Vᵀ`` of symmetric matrices ``X = V Λ Vᵀ`` (stacks)."""
    w, V = np.linalg.eigh(X)
    return np.einsum("...ij,...j,...kj->...ik", V, fn(w), V, optimize=True)


def _centre_radius(lo, hi) -> tuple[np.ndarray, np.ndarray]:
    """Centres ``c`` and half-widths ``r`` (rounded up) of the cells ``[lo_b, hi_b]``: ``[lo, hi] ⊆ c ± r``."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    c = 0.5 * (lo + hi)
    return c, np.nextafter(np.maximum(hi - c, c - lo), np.inf)


def _vertex_bound(S0: np.ndarray, A: np.ndarray, E: np.ndarray, extra_scale: np.ndarray, want_vertex: bool = False) -> tuple:
    """``min_{ε ∈ [-1,1]^D} λ_min(S0 + Σ ε_k A_k) − ρ(E)``, a rigorous lower bound, and ``‖A_k‖₂``.

    ``λ_min`` is concave, so the minimum over the top :data:`VERTEX_DIMS`
    dimensions (largest ``‖A_k‖₂``) is at one of their ``2^T`` vertices; the
    other dimensions are bounded in the Loewner order, ``ε_k A_k ⪰ −|A_k|``
    (``|A| = V |Λ| Vᵀ``; never weaker than Weyl's ``−‖A_k‖₂ I``); ``E ≥ 0``
    bounds the remainder entrywise, and ``‖R‖₂ ≤ ρ(E)`` for ``|R_ij| ≤ E_ij``
    (Perron–Frobenius). Rounding of the eigen-decompositions and sums is
    allowed for by ``EIG_ROUND_RTOL`` times the magnitudes involved
    (``extra_scale``: those of terms already folded into ``S0``).

    Parameters
    ----------
    S0 : (B, n, n)
    A : (B, D, n, n)
        Symmetric.
    E : (B, n, n)
        Nonnegative, symmetric.
    extra_scale : (B,)
    want_vertex : bool
        Also return the minimising vertex (``±1`` on the enumerated dimensions, 0 on the others).

    Returns
    -------
    lb : (B,)
    normA : (B, D)
    vertex : (B, D), with ``want_vertex``
    """
    B, D = A.shape[:2]
    normA = np.abs(np.linalg.eigvalsh(A)).max(axis=-1) * (1.0 + EIG_ROUND_RTOL)  # (B, D)
    T = min(VERTEX_DIMS, D)
    top = np.argsort(-normA, axis=1)[:, :T]
    rest = np.ones((B, D), bool)
    np.put_along_axis(rest, top, False, axis=1)
    absA = _spectral(np.where(rest[:, :, None, None], A, 0.0), np.abs).sum(axis=1) if D > T else 0.0
    V = np.array(np.meshgrid(*[[-1.0, 1.0]] * T, indexing="ij")).reshape(T, -1).T if T else np.zeros((1, 0))
    At = np.take_along_axis(A, top[:, :, None, None], axis=1)
    Xv = (S0 - absA)[:, None] + np.einsum("vt,btij->bvij", V, At, optimize=True)
    lv = np.linalg.eigvalsh(Xv)[..., 0]
    lam = lv.min(axis=1)
    fro = np.sqrt((E * E).sum(axis=(1, 2)))
    rho = np.minimum(np.linalg.eigvalsh(E)[:, -1] + EIG_ROUND_RTOL * fro, fro * (1.0 + 4.0 * np.finfo(float).eps))
    scale = np.linalg.norm(S0, axis=(1, 2)) + 2.0 * normA.sum(axis=1) + fro + extra_scale
    lb = lam - np.nextafter(rho, np.inf) - EIG_ROUND_RTOL * np.maximum(scale, 1.0)
    if not want_vertex:
        return lb, normA
    vertex = np.zeros((B, D))
    np.put_along_axis(vertex, top, V[np.argmin(lv, axis=1)], axis=1)
    return lb, normA, vertex


class CellBounder:
    """Rigorous lower bound of ``λ_min(sym M(u))`` over boxes of ``u``.

    Two enclosures of ``sym M`` on a cell ``u = c + r ⊙ ε`` (``ε ∈ [-1, 1]^d``)
    are computed over the CasADi graph of ``M``, and the larger of their two
    bounds is returned (both are valid):

    * **affine** (:mod:`toolkit.native.affine`):
      ``sym M(u) = S_0 + Σ_k ε_k A_k + R``, ``|R_ij| ≤ e_ij``;
    * **second-order Taylor model** (:mod:`toolkit.native.taylor`), the default
      ``taylor=True``:

      .. math:: \\operatorname{sym} M(u) = S(c) + \\sum_k ε_k A_k + \\sum_{k,l} ε_k ε_l Q_{kl} + R, \\qquad |R_{ij}| ≤ e_{ij},

      with ``S(c)`` the value at the centre, ``A_k = r_k ∂ sym M/∂u_k`` and
      ``Q_kl = r_k r_l ∂² sym M/∂u_k∂u_l / 2`` (symmetric in ``k, l``) and a
      remainder ``e`` of third order in the cell's width. The quadratic part
      is bounded below in the Loewner order,
      ``Σ ε_k² Q_kk + Σ_{k<l} 2 ε_k ε_l Q_kl ⪰ −Σ_k (Q_kk)₋ − Σ_{k<l} |2 Q_kl|``
      (``(Q)₋`` the negative part, ``|Q|`` the matrix absolute value), then
      again with the positive parts kept through the tangent of ``ε²`` at
      the minimising vertex ``τ`` of the first bound,
      ``ε_k² (Q_kk)₊ ⪰ (2 τ_k ε_k − τ_k²)(Q_kk)₊`` (linear in ``ε``, exact at
      ``ε_k = τ_k``), or entrywise (``ε_k² Q_kk = Q_kk/2 + (ε_k² − ½) Q_kk``,
      the rest into ``e``); the best of the three is kept.

    Then, since ``λ_min`` is concave, the minimum of
    ``λ_min(S + Σ_{k ∈ T} ε_k A_k)`` over the cube is attained at a vertex:
    it is enumerated for the ``T`` = :data:`VERTEX_DIMS` dimensions with the
    largest ``‖A_k‖₂``; the other dimensions are bounded by ``ε_k A_k ⪰ −|A_k|``
    and the remainder by ``‖R‖₂ ≤ ρ(e)`` (:func:`_vertex_bound`):

    .. math:: λ_{min}(\\operatorname{sym} M(u)) ≥ \\min_{v ∈ \\{±1\\}^T} λ_{min}(S − L_Q − Σ_{k ∉ T} |A_k| + Σ_T v_k A_k)
              − ρ(e) − ε_{eig}.

    An enclosure that is undefined on the cell (``1/x`` or ``sqrt`` of a range
    reaching 0) gives ``−inf``.

    Parameters
    ----------
    M_fun : casadi.Function
        SX Function ``u (d) → M (n×n)``.
    extra_symbols : int
        Extra noise symbols of the affine enclosure (:class:`~toolkit.native.affine.AffineFunction`).
    taylor : bool
        Also bound with the second-order Taylor model (default).
    """

    def __init__(self, M_fun: ca.Function, extra_symbols: int = 0, taylor: bool = True):
        if not M_fun.is_a("SXFunction"):
            M_fun = M_fun.expand()
        self.M_fun = M_fun
        self.A_M = AffineFunction(M_fun, extra_symbols)
        self.T_M = TaylorFunction(M_fun) if taylor else None
        self.n = M_fun.size1_out(0)
        self.d = M_fun.nnz_in(0)
        if M_fun.size2_out(0) != self.n or M_fun.nnz_out(0) != self.n * self.n:
            raise InputError(f"certify: M must be a dense square matrix, got {self.n}×{M_fun.size2_out(0)} "
                             f"with {M_fun.nnz_out(0)} stored entries")
        self._maps: dict = {}

    def point(self, U: np.ndarray) -> np.ndarray:
        """``λ_min(sym M)`` at points ``U`` (B × d), floating point (not a bound)."""
        B = U.shape[0]
        if B not in self._maps:
            self._maps[B] = self.M_fun.map(B)
        Ms = np.asarray(self._maps[B](U.T).full()).reshape(self.n, B, self.n).transpose(1, 0, 2)
        return np.linalg.eigvalsh(sym_part(Ms))[:, 0]

    def _mat(self, x: np.ndarray) -> np.ndarray:
        """Output nonzeros (column-major ``i + j n``) with trailing axes ``(…, B)`` → ``(B, …, n, n)``."""
        n = self.n
        lead = x.shape[1:-1]
        y = np.moveaxis(x, -1, 0).reshape((x.shape[-1], n, n, *lead))  # [b, j, i, …]
        return np.moveaxis(y, (1, 2), (-1, -2))  # [b, …, i, j]

    def affine_bound(self, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The affine-arithmetic bound over cells ``[lo_b, hi_b]`` (B × d each), and its split scores (B × d)."""
        c, r = _centre_radius(lo, hi)
        d = c.shape[1]
        with np.errstate(all="ignore"):
            (x0, xa, xe), = self.A_M(c, r)
            S0 = _sym(self._mat(x0))
            A = _sym(self._mat(xa))
            E = _sym(self._mat(xe))
            ok = np.isfinite(S0).all(axis=(1, 2)) & np.isfinite(A).all(axis=(1, 2, 3)) & np.isfinite(E).all(axis=(1, 2))
            S0 = np.where(ok[:, None, None], S0, 0.0)
            A = np.where(ok[:, None, None, None], A, 0.0)
            E = np.where(ok[:, None, None], E, 0.0)
            lb, normA = _vertex_bound(S0, A, E, np.zeros(c.shape[0]))
            lb = np.where(ok, lb, -np.inf)
        # split score: the linear part of each dimension, plus the nonlinear error attributed to the widest ones
        e = np.sqrt((E * E).sum(axis=(1, 2)))
        rn = r / np.maximum(r.max(axis=1, keepdims=True), 1e-300)
        extra = normA[:, d:].sum(axis=1) if normA.shape[1] > d else 0.0
        score = np.where(ok[:, None], normA[:, :d] + (e + extra)[:, None] * rn, r)
        return lb, score

    def taylor_bound(self, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """The second-order Taylor-model bound over cells ``[lo_b, hi_b]`` (B × d each), ``-inf`` where undefined."""
        c, r = _centre_radius(lo, hi)
        d = c.shape[1]
        with np.errstate(all="ignore"):
            (x0, xa, xq, xe), = self.T_M(c, r)
            S = _sym(self._mat(x0))
            A = _sym(self._mat(xa))
            Q = _sym(self._mat(xq))  # [b, k, l, i, j]
            E = _sym(self._mat(xe))
            ok = (np.isfinite(S).all(axis=(1, 2)) & np.isfinite(A).all(axis=(1, 2, 3))
                  & np.isfinite(Q).all(axis=(1, 2, 3, 4)) & np.isfinite(E).all(axis=(1, 2)))
            S = np.where(ok[:, None, None], S, 0.0)
            A = np.where(ok[:, None, None, None], A, 0.0)
            Q = np.where(ok[:, None, None, None, None], Q, 0.0)
            E = np.where(ok[:, None, None], E, 0.0)
            Qd = np.einsum("bkkij->bkij", Q)
            qmag = np.abs(Q).sum(axis=(1, 2, 3, 4))
            # Loewner: ε_k² Q_kk = ε_k² (P_k − N_k) ⪰ −N_k, 2 ε_k ε_l Q_kl ⪰ −|2 Q_kl|
            iu = np.triu_indices(d, 1)
            w, V = np.linalg.eigh(Qd)
            Pk = np.einsum("...ij,...j,...kj->...ik", V, np.maximum(w, 0.0), V, optimize=True)
            LQ = np.einsum("...ij,...j,...kj->...ik", V, np.maximum(-w, 0.0), V, optimize=True).sum(axis=1)
            if d > 1:
                LQ = LQ + _spectral(2.0 * Q[:, iu[0], iu[1]], np.abs).sum(axis=1)
            lb1, _, v = _vertex_bound(S - LQ, A, E, qmag, want_vertex=True)
            # and ε_k² P_k ⪰ (2 τ_k ε_k − τ_k²) P_k (tangent of ε² at τ_k), exact at the vertex ε_k = τ_k:
            # τ = the vertex found minimising, a second linear model
            tau = v[:, :, None, None]
            lb3, _ = _vertex_bound(S - LQ - (tau * tau * Pk).sum(axis=1), A + 2.0 * tau * Pk, E, qmag)
            lb1 = np.maximum(lb1, lb3)
            # entrywise: the diagonal terms centred, |ε_k² − ½| ≤ ½
            Eq = E + np.abs(Q).sum(axis=(1, 2)) - 0.5 * np.abs(Qd).sum(axis=1)
            lb2, _ = _vertex_bound(S + 0.5 * Qd.sum(axis=1), A, Eq, qmag)
            return np.where(ok, np.maximum(lb1, lb2), -np.inf)

    def bound(self, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Lower bounds over cells ``[lo_b, hi_b]`` (B × d each), and cheap split scores (B × d).

        The bound is the larger of :meth:`affine_bound` and, with ``taylor=True``,
        :meth:`taylor_bound`. The scores are the affine bound's (``‖A_k‖₂`` plus
        a share of the nonlinear error); :meth:`split_scores` is the better
        choice for the cells that are to be split.
        """
        lb, score = self.affine_bound(lo, hi)
        if self.T_M is not None:
            lb = np.maximum(lb, self.taylor_bound(lo, hi))
        return lb, score

    def split_scores(self, lo: np.ndarray, hi: np.ndarray, score: np.ndarray) -> np.ndarray:
        """Split scores of cells to be split: the smaller Taylor-model bound of the two halves along each dimension.

        A split along ``k`` succeeds when both halves are certified, so the
        score of ``k`` is ``min(bound(lower half), bound(upper half))``: it
        weighs the width of each dimension with the sensitivity of ``M`` to
        it, the nonlinear remainder included. Fixed dimensions
        (``hi_k = lo_k``) are never chosen. Cells whose halves are all
        undefined keep ``score`` (the affine bound's); without the Taylor
        model, ``score``.
        """
        lo, hi = np.asarray(lo, float), np.asarray(hi, float)
        if self.T_M is None or lo.shape[0] == 0:
            return score
        B, d = lo.shape
        mid = 0.5 * (lo + hi)
        ks = [k for k in range(d) if (hi[:, k] > lo[:, k]).any()]
        Ls, Hs = [], []
        for k in ks:
            h1, l2 = hi.copy(), lo.copy()
            h1[:, k] = mid[:, k]
            l2[:, k] = mid[:, k]
            Ls += [lo, l2]
            Hs += [h1, hi]
        L = np.concatenate(Ls)
        H = np.concatenate(Hs)
        lb = np.concatenate([self.taylor_bound(L[s:s + BATCH], H[s:s + BATCH]) for s in range(0, L.shape[0], BATCH)])
        child = np.full((B, d), -np.inf)
        child[:, ks] = lb.reshape(len(ks), 2, B).min(axis=1).T
        child = np.where(hi > lo, child, -np.inf)
        fin = np.isfinite(child).any(axis=1)
        # higher is better; the finite ones above 0, the others 0
        base = np.where(np.isfinite(child), child, np.inf).min(axis=1, keepdims=True)
        probe = np.where(np.isfinite(child), child - np.where(fin[:, None], base, 0.0) + 1.0, 0.0)
        return np.where(fin[:, None], probe, score)


class RankOneBounder:
    """Lower bound of ``λ_min(sym M)`` over boxes for ``M = Σ_j k_j a_j b_jᵀ`` (a force sensor, eq. 26).

    For ``k ≥ 0`` and any scalar ``c > 0``, ``sym(a bᵀ)`` has the
    eigenvalues ``(aᵀb ± ‖a‖‖b‖)/2`` and 0, and
    ``‖a‖‖b‖ − aᵀb ≤ ‖a/c − c b‖²/2`` (expand the square:
    ``‖a/c‖² + ‖c b‖² ≥ 2‖a‖‖b‖``, equality when ``‖a‖ = c²‖b‖``), so by
    Weyl's inequality

    .. math:: λ_{min}(\\operatorname{sym} M) ≥ −\\frac14 \\sum_j k_j \\lVert a_j/c_j − c_j b_j \\rVert^2 .

    Over a cell, ``c_j² = ‖a_j‖/‖b_j‖`` at its centre; ``k_j`` and the
    entries of ``a_j/c_j − c_j b_j`` are enclosed by affine arithmetic
    (:mod:`toolkit.native.affine`, rounding accounted for), and the bound is
    ``−Σ_j max k_j Σ_i max|d_ij|² / 4`` (``−inf`` where ``k_j`` may be
    negative). It is never positive: it proves semidefiniteness (exactly
    0 when ``a_j ∥ b_j``, as for a sensor frame at the flange, eq. 27) or
    a negative floor, which is what a force member of a combination needs
    (:func:`_compose`). Where the generic bound of ``M`` is larger it is
    kept (:class:`CellBounder`, which also gives the split scores).

    Parameters
    ----------
    generic : CellBounder
        Over ``M`` itself.
    terms : list of (k, a, b) casadi.SX
        The rank-one terms as functions of ``v`` (:meth:`toolkit.paper.subsystem.ForceSubsystem.rank_one_terms`).
    v : casadi.SX
        The cell's variables.
    """

    def __init__(self, generic: CellBounder, terms, v: ca.SX):
        self.generic = generic
        self.n_terms = len(terms)
        c = ca.SX.sym("c", self.n_terms)
        # dense outputs: the bound reads 1 stiffness and 6 entries per term, in order
        ks = ca.densify(ca.vertcat(*[ca.SX(k) for k, _, _ in terms]))
        ds = ca.densify(ca.vertcat(*[ca.SX(a) / c[j] - c[j] * ca.SX(b) for j, (_, a, b) in enumerate(terms)]))
        if ks.shape != (self.n_terms, 1) or ds.shape != (6 * self.n_terms, 1):
            raise InputError(f"certify: rank-one terms must be a scalar and two 6-vectors each, got {ks.shape} "
                             f"stiffnesses and {ds.shape} entries for {self.n_terms} terms")
        self._enclose = AffineFunction(ca.Function("rank_one_terms", [ca.vertcat(v, c)], [ks, ds]), RANK_ONE_SYMBOLS)
        norms = ca.vertcat(*[ca.vertcat(ca.norm_2(ca.SX(a)), ca.norm_2(ca.SX(b))) for _, a, b in terms])
        self._norms = ca.Function("rank_one_norms", [v], [norms])
        self._norm_maps: dict = {}

    def point(self, U: np.ndarray) -> np.ndarray:
        """``λ_min(sym M)`` at points ``U`` (B × d), floating point (:meth:`CellBounder.point`)."""
        return self.generic.point(U)

    def split_scores(self, lo: np.ndarray, hi: np.ndarray, score: np.ndarray) -> np.ndarray:
        """The generic split scores (:meth:`CellBounder.split_scores`)."""
        return self.generic.split_scores(lo, hi, score)

    def rank_one_bound(self, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """The rank-one bound over cells.

        Parameters
        ----------
        lo, hi : (B, d) arrays
            The cells, in the normalised variables ``v``.

        Returns
        -------
        (B,) array
            Lower bounds of ``λ_min(sym M)`` [units of ``M``, s⁻¹ for a force sensor]: ``≤ 0``; ``-inf``
            where an enclosure is undefined or a stiffness may be negative.
        """
        c, r = _centre_radius(lo, hi)
        B = c.shape[0]
        if B not in self._norm_maps:
            self._norm_maps[B] = self._norms.map(B)
        nrm = np.asarray(self._norm_maps[B](c.T).full()).reshape(self.n_terms, 2, B)
        with np.errstate(all="ignore"):
            cj = np.sqrt(nrm[:, 0] / nrm[:, 1])  # (terms, B)
        cj = np.where(np.isfinite(cj) & (cj > 0), cj, 1.0).T
        (k0, ka, ke), (d0, da, de) = self._enclose(np.hstack([c, cj]), np.hstack([r, np.zeros_like(cj)]))
        with np.errstate(all="ignore"):
            krad = np.nextafter(np.abs(ka).sum(axis=1) + ke, np.inf)
            k_lo = np.nextafter(k0 - krad, -np.inf)
            k_hi = np.nextafter(k0 + krad, np.inf)
            dmax = np.nextafter(np.abs(d0) + np.abs(da).sum(axis=1) + de, np.inf)  # (6 terms, B)
            sq = (dmax * dmax).reshape(self.n_terms, -1, B).sum(axis=1)  # (terms, B)
            tot = (np.maximum(k_hi, 0.0) * sq).sum(axis=0) / 4.0
            # all terms nonnegative, round to nearest: a term's 6 squares and their sum err by ≤ 7 eps, the
            # product by k and the /4 by 2 eps more, the sum over n terms by n eps: (n + 9) eps relative
            lb = -np.nextafter(tot * (1.0 + max(64.0, 2.0 * (self.n_terms + 9)) * np.finfo(float).eps), np.inf)
        ok = np.isfinite(lb) & (k_lo >= 0.0).all(axis=0)
        return np.where(ok, lb, -np.inf)

    def bound(self, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The larger of the rank-one and the generic bound, and the generic split scores."""
        lb, score = self.generic.bound(lo, hi)
        return np.maximum(lb, self.rank_one_bound(lo, hi)), score


@dataclass(frozen=True)
class Cell:
    """A leaf cell of the refinement (θ in file units).

    Attributes
    ----------
    lo, hi : tuple of float
        Bounds of the varying parameters (ordered like ``Certificate.keys``).
    status : {"certified", "refuted", "undecided"}
    lower_bound : float
        Rigorous lower bound of ``λ_min(sym M)`` over the cell.
    center_value : float
        ``λ_min(sym M)`` at the centre (floating point).
    depth : int
        Number of splits from the initial box.
    """

    lo: tuple
    hi: tuple
    status: str
    lower_bound: float
    center_value: float
    depth: int

    def as_dict(self) -> dict:
        return {"lo": list(self.lo), "hi": list(self.hi), "status": self.status, "lower_bound": self.lower_bound, "center_value": self.center_value, "depth": self.depth}


@dataclass(frozen=True)
class Certificate:
    """Certified, refuted and undecided cells of a (sub-)box of errors.

    Attributes
    ----------
    output : str
    margin : float
    keys, units : tuple of str
        The parameters that vary over the certified region (the others are fixed).
    fixed : dict key → value
        Values of the other parameters the output depends on (file units).
    lo, hi : tuple of float
        The region (file units).
    cells : tuple of Cell
    fractions : dict status → volume fraction
    n_bounded : int
        Cells bounded in total (including the split ones).
    complete : bool
        The whole region is certified.
    time_s : float
    """

    output: str
    margin: float
    keys: tuple
    units: tuple
    fixed: dict
    lo: tuple
    hi: tuple
    cells: tuple
    fractions: dict
    n_bounded: int
    complete: bool
    time_s: float
    method: str = "direct"
    members: tuple = ()

    @property
    def lower_bound(self) -> float:
        """The least certified bound of ``λ_min(sym M)`` over the cells (NaN without cells)."""
        return float(min(c.lower_bound for c in self.cells)) if self.cells else float("nan")

    def by_status(self, status: str) -> list[Cell]:
        return [c for c in self.cells if c.status == status]

    def as_dict(self, cells: bool = True) -> dict:
        d = {
            "output": self.output,
            "condition": "lambda_min(sym M) >= margin",
            "margin": self.margin,
            "label": "certified cells are proofs (affine arithmetic over the CasADi graph with rounding allowances, "
            "concavity of lambda_min and Weyl bound); refuted cells contain a re-verified counterexample; undecided cells neither",
            "keys": list(self.keys),
            "units": list(self.units),
            "fixed": self.fixed,
            "lo": list(self.lo),
            "hi": list(self.hi),
            "fractions": self.fractions,
            "n_cells": len(self.cells),
            "n_bounded": self.n_bounded,
            "lower_bound": self.lower_bound,
            "complete": self.complete,
            "time_s": self.time_s,
            "method": self.method,
            "members": [m.as_dict(cells=False) for m in self.members],
            "uncertified": [c.as_dict() for c in self.cells if c.status != "certified"],
        }
        if cells:
            d["cells"] = [c.as_dict() for c in self.cells]
        return d


def certify_cells(
    bounder: CellBounder,
    lo: np.ndarray,
    hi: np.ndarray,
    *,
    margin: float = DEFAULT_MARGIN,
    max_cells: int = DEFAULT_MAX_CELLS,
    max_depth: int = DEFAULT_MAX_DEPTH,
    verify=None,
) -> tuple[list[tuple[np.ndarray, np.ndarray, str, float, float, int]], int]:
    """Adaptive certification of ``λ_min(sym M(u)) ≥ margin`` over the box ``[lo, hi]`` of ``u``.

    Parameters
    ----------
    bounder : CellBounder
    lo, hi : (d,) arrays
        Dimensions with ``lo == hi`` are held fixed and never split.
    margin : float
    max_cells : int
        Budget of leaf cells; when reached, remaining cells stay undecided.
    max_depth : int
    verify : callable u → float, optional
        Independent recomputation used to confirm a refuting centre.

    Returns
    -------
    leaves : list of (lo, hi, status, lower_bound, center_value, depth)
    n_bounded : int
    """
    lo = np.asarray(lo, float)
    hi = np.asarray(hi, float)
    if lo.shape != hi.shape or np.any(hi < lo):
        raise InputError(f"certify: the region needs lo ≤ hi in every parameter, got lo = {lo}, hi = {hi}")
    free = hi > lo
    vol0 = float(np.prod((hi - lo)[free])) if free.any() else 1.0
    leaves: list = []
    pending = [(lo, hi, 0)]
    heap: list = []  # (refuted?, -volume, counter, lo, hi, depth, score, status, bound, centre): undecided first, largest first
    counter = 0
    n_bounded = 0
    while pending:
        L = np.array([p[0] for p in pending])
        H = np.array([p[1] for p in pending])
        D = [p[2] for p in pending]
        pending = []
        lbs, scores = [], []
        for s in range(0, L.shape[0], BATCH):
            lb, sc = bounder.bound(L[s:s + BATCH], H[s:s + BATCH])
            lbs.append(lb)
            scores.append(sc)
        lb = np.concatenate(lbs)
        sc = np.concatenate(scores)
        open_ = ~np.asarray(holds(lb, margin), bool)
        if open_.any():
            sc[open_] = bounder.split_scores(L[open_], H[open_], sc[open_])
        cv = bounder.point(0.5 * (L + H))
        n_bounded += L.shape[0]
        for b in range(L.shape[0]):
            if holds(lb[b], margin):
                leaves.append((L[b], H[b], "certified", float(lb[b]), float(cv[b]), D[b]))
                continue
            if not holds(cv[b], margin):
                v = verify(0.5 * (L[b] + H[b])) if verify is not None else cv[b]
                if not holds(v, margin):
                    status = "refuted"
                else:
                    status = "undecided"
            else:
                status = "undecided"
            vol = float(np.prod((H[b] - L[b])[free])) / vol0 if free.any() else 1.0
            counter += 1
            heapq.heappush(heap, (status == "refuted", -vol, counter, L[b], H[b], D[b], sc[b], status, float(lb[b]), float(cv[b])))
        # split the largest open cells while the budget allows (each split adds one leaf)
        while heap and len(leaves) + len(heap) + len(pending) < max_cells and len(pending) < BATCH:
            _, _negvol, _, l, h, dep, score, status, lbv, cvv = heapq.heappop(heap)
            if dep >= max_depth or not free.any():
                leaves.append((l, h, status, lbv, cvv, dep))
                continue
            sc_free = np.where(free, score, -1.0)
            k = int(np.argmax(sc_free))
            if not np.isfinite(sc_free[k]) or sc_free[k] <= 0:
                k = int(np.argmax(np.where(free, h - l, -1.0)))
            m = 0.5 * (l[k] + h[k])
            h1 = h.copy()
            h1[k] = m
            l2 = l.copy()
            l2[k] = m
            pending.append((l, h1, dep + 1))
            pending.append((l2, h, dep + 1))
        if not pending:
            break
    for item in heap:
        _, _, _, l, h, dep, _, status, lbv, cvv = item
        leaves.append((l, h, status, lbv, cvv, dep))
    return leaves, n_bounded


def certification_matrix(system: System, output: str, theta: ca.SX) -> ca.SX:
    """``M_output(θ)`` in the form written for tight enclosures (same values as ``system.function``).

    The cameras' ``certified`` form of :meth:`toolkit.paper.subsystem.CameraSubsystem.M`
    (``Ŵ⁻¹ D⁻¹ (Ŵ + R₀⁻¹ L̃⁺ Δ₁)``, algebraically equal to eq. 15/17 for the
    desired interaction matrix; its derivation is in that method's docstring),
    force sensors (eq. 26) as they are, combinations by eq. 14
    (:meth:`toolkit.paper.system.System.matrices`). Equality with
    ``system.function`` is checked in ``tests/analysis/robust/test_certify.py``.
    """
    return ca.SX(system.matrices(theta, form="certified", outputs=[output])[output])


def _point_certificate(system: System, name: str, values: Mapping[str, float]) -> Certificate:
    """A rigorous bound of ``λ_min(sym M_name)`` at one point (a member that does not vary): one degenerate cell.

    ``values``: the member's errors ("sensor.param" → file units; missing ones at 0).
    """
    t0 = time.perf_counter()
    P = WorstCaseProblem(system, name)
    rel = [system.box.keys[j] for j in P.index]
    u = ca.SX.sym("u", len(rel))
    bounder = _bounder(system, name, _theta_of(system.box, rel, rel, {}, np.ones(len(rel)), u), u)
    x = np.array([[float(values.get(k, 0.0)) for k in rel]])
    lb = float(bounder.bound(x, x)[0][0])
    ok = bool(np.isfinite(lb))
    cell = Cell((), (), "certified" if ok else "undecided", lb, float(bounder.point(x)[0]), 0)
    return Certificate(
        output=name, margin=lb if ok else float("nan"), keys=(), units=(),
        fixed={k: float(values.get(k, 0.0)) for k in rel}, lo=(), hi=(), cells=(cell,),
        fractions={"certified": float(ok), "refuted": 0.0, "undecided": float(not ok)}, n_bounded=1, complete=ok,
        time_s=time.perf_counter() - t0, method="point",
    )


def _compose(system: System, output: str, *, scale, params, fixed, margin, max_cells, max_depth,
             memo=None) -> Certificate | None:
    """Certificate of a combination from certificates of its members, or None when no targets can work.

    Members with ``κ = 0`` add exactly 0 (Weyl) and are left out. A member that does not vary (a slice)
    is bounded at its point (:func:`_point_certificate`) and counted at that bound; the members found not
    positive are certified first, at a floor: the lower of 1.25 × their worst case found and 90 % of
    what a quarter of the others' worst cases leave above the margin; the members found positive then
    get equal targets covering the margin and the bounds certified so far. A member that is not certified
    at its target leaves the combination undecided (a direct refinement of the sum cannot do better:
    its cells bound the members' sum, and each split bounds two halves per dimension).
    """
    from .worstcase import worst_case

    weights = {n: float(w) for n, w in system.combinations[output].items() if w > 0}
    P = WorstCaseProblem(system, output)
    rel = [system.box.keys[j] for j in P.index]
    keys = list(params) if params else rel
    fixed = dict(fixed or {})
    sub = {n: [k for k in keys if k.startswith(n + ".")] for n in weights}
    own = {n: {k: v for k, v in fixed.items() if k.startswith(n + ".")} for n in weights}
    members: list[Certificate] = []
    total = 0.0  # Σ κ_i × (what member i is certified at)
    for name in (n for n in weights if not sub[n]):
        c = _point_certificate(system, name, own[name])
        if not c.complete:
            return None
        members.append(c)
        total += weights[name] * c.lower_bound
    wc = {n: worst_case(system, n, "sym", scale=scale, n_samples=256, n_starts=2).value for n in weights if sub[n]}
    pos = [n for n in wc if wc[n] > 0]
    neg = [n for n in wc if n not in pos]
    A = total + sum(weights[n] * wc[n] / 4.0 for n in pos)
    floors = {n: min(1.25 * wc[n], -0.9 * (A - margin) / (len(neg) * weights[n])) for n in neg}

    def member(name: str, t: float) -> bool:
        """Certify member ``name`` at ``t``; on success add its share to ``total``."""
        nonlocal total
        c = certify(system, name, scale=scale, params=sub[name], fixed=own[name], margin=t, max_cells=max_cells,
                    max_depth=max_depth, compose=False, memo=memo)
        members.append(c)
        if c.complete:  # every cell's bound is ≥ t
            total += weights[name] * max(t, c.lower_bound)
        return c.complete

    ok = all(member(n, floors[n]) for n in neg)  # stops at the first failure
    if ok and pos:
        t = (margin - total) / sum(weights[n] for n in pos)
        while not holds(total + sum(weights[n] * t for n in pos), margin):
            t = float(np.nextafter(t, np.inf))
        if not all(t < wc[n] for n in pos):
            return None
        ok = all(member(n, t) for n in pos)
    if ok and not holds(total, margin):
        return None
    box = system.box
    sb = box.scaled(scale)
    lo = tuple(float(min(sb.lo[box.index(k)], sb.hi[box.index(k)])) for k in keys)
    hi = tuple(float(max(sb.lo[box.index(k)], sb.hi[box.index(k)])) for k in keys)
    cell = Cell(lo, hi, "certified" if ok else "undecided", float(total) if ok else float("nan"), float("nan"), 0)
    return Certificate(
        output=output, margin=float(margin), keys=tuple(keys), units=tuple(box.params[box.index(k)].unit for k in keys),
        fixed={k: float(fixed.get(k, 0.0)) for k in rel if k not in keys}, lo=lo, hi=hi, cells=(cell,),
        fractions={"certified": 1.0 if ok else 0.0, "refuted": 0.0, "undecided": 0.0 if ok else 1.0},
        n_bounded=sum(m.n_bounded for m in members), complete=ok, time_s=0.0, method="composition",
        members=tuple(members),
    )


def _check_keys(box, output: str, rel: list[str], keys: list[str], fixed: Mapping[str, float]) -> None:
    """Every varied and fixed parameter exists and affects ``output``."""
    for k in keys:
        box.index(k)
        if k not in rel:
            raise InputError(f"certify: {output!r} does not depend on {k!r}")
    for k in fixed:
        if k not in rel:
            raise InputError(f"certify: {output!r} does not depend on {k!r}")


def _cells_of(leaves, lo_u: np.ndarray, hi_u: np.ndarray, span: np.ndarray) -> tuple[list, dict]:
    """The leaves as :class:`Cell` (file units, sorted by status) and the volume fraction of each status."""
    free = hi_u > lo_u
    vol0 = float(np.prod((hi_u - lo_u)[free])) if free.any() else 1.0
    cells = []
    fr = {s: 0.0 for s in STATUSES}
    for l, h, st, lb, cv, dep in leaves:
        vol = float(np.prod((h - l)[free])) / vol0 if free.any() else 1.0
        fr[st] += vol
        cells.append(Cell(tuple(float(x) for x in l * span), tuple(float(x) for x in h * span), st, lb, cv, dep))
    cells.sort(key=lambda c: (STATUSES.index(c.status), c.lo))
    return cells, fr


def _theta_of(box, rel: Sequence[str], keys: Sequence[str], fixed: Mapping[str, float], span: np.ndarray, v):
    """θ (file units) of a cell's normalised variables ``v`` (casadi.SX or numbers): ``keys`` at ``v ⊙ span``,
    the other parameters of ``rel`` at ``fixed`` (default 0), the rest 0."""
    sym = isinstance(v, ca.SX)
    th = ca.SX.zeros(box.dim, 1) if sym else np.zeros(box.dim)
    for k in rel:
        if k not in keys:
            th[box.index(k)] = float(fixed.get(k, 0.0))
    for a, k in enumerate(keys):
        th[box.index(k)] = v[a] * float(span[a])
    return th


def _recall(memo: dict | None, key: tuple, margin: float) -> Certificate | None:
    """A certificate of ``memo[key]`` at ``margin``, or a complete one whose least cell bound reaches it."""
    for c in (memo or {}).get(key, ()):
        if c.margin == margin:
            return c
        if c.complete and holds(c.lower_bound, margin):  # its cells prove this margin too
            return dataclasses.replace(c, margin=float(margin))
    return None


def _bounder(system: System, output: str, theta: ca.SX, v: ca.SX) -> CellBounder | RankOneBounder:
    """The bounder of ``M_output(θ(v))``: :class:`CellBounder`, and for a force sensor :class:`RankOneBounder`."""
    bounder = CellBounder(ca.Function(f"M_{output}_of_cell", [v], [certification_matrix(system, output, theta)],
                                      ["v"], ["M"]))
    sub = system.subsystems.get(output)
    if sub is not None and sub.kind == "force":
        terms = sub.rank_one_terms(system.split(theta)[output], system.law.damping[output])
        bounder = RankOneBounder(bounder, terms, v)
    return bounder


def certify(
    system: System,
    output: str,
    *,
    scale: float = 1.0,
    params: Sequence[str] | None = None,
    fixed: Mapping[str, float] | None = None,
    margin: float = DEFAULT_MARGIN,
    max_cells: int = DEFAULT_MAX_CELLS,
    max_depth: int = DEFAULT_MAX_DEPTH,
    compose: bool = True,
    memo: dict | None = None,
) -> Certificate:
    """Certify ``λ_min(sym M_output(θ)) ≥ margin`` over the box (or a slice of it).

    For a combination, ``compose=True`` first tries the paper's argument made
    rigorous (§3: "the sum of positive matrices is a positive matrix"): the
    members depend on disjoint parameters, and by Weyl's inequality
    ``λ_min(Σ κ_i M_i) ≥ Σ κ_i λ_min(M_i)``; each member is certified over
    its own sub-box with margin ``t_i`` (``Σ κ_i t_i ≥ margin``). When every
    member is found positive, ``t_i = margin / Σ κ_i``. Otherwise the members
    found not positive (a semidefinite force sensor, eq. 27, whose rank-one
    ``M`` is bounded by :class:`RankOneBounder`) are certified first at a
    floor (the lower of 1.25 × their worst case found and 90 % of what a
    quarter of the others' worst cases leave above the margin, shared), and
    the members found positive then get equal targets
    that cover the margin and the least bounds actually certified. If every
    member is complete, the whole region is one certified cell
    (``method="composition"``); if one is not, the combination is undecided
    (a direct refinement of the sum cannot do better); if no targets can work
    (a sampled worst case below its target), the combination is refined
    directly.

    Parameters
    ----------
    system : System
    output : str
        Subsystem or combination.
    scale : float
        Region = ``system.box.scaled(scale)``.
    params : list of "sensor.param", optional
        Vary only these (a slice, e.g. two parameters for a map); the other
        parameters the output depends on are held at ``fixed`` (default 0).
        Default: all parameters ``M_output`` depends on.
    fixed : dict "sensor.param" → value (file units), optional
    margin : float
    max_cells, max_depth : int
        Refinement budget.
    memo : dict, optional
        Certificates already computed in this run, by output, region and budget (filled here): one at the
        same margin, or a complete one whose cells' least bound reaches ``margin``, is returned instead of
        certifying again (a combination's members: 'cover' after 'left' and 'right').

    Returns
    -------
    Certificate

    Examples
    --------
    >>> from toolkit.spec import load_system
    >>> c = certify(load_system(), "left", params=["left.fx_scale", "left.u0_px"])
    >>> c.complete, c.fractions["certified"]
    (True, 1.0)
    """
    margin = check_margin(margin)
    t0 = time.perf_counter()
    P = WorstCaseProblem(system, output)
    box = system.box
    rel = [box.keys[j] for j in P.index]
    keys = list(params) if params else rel
    fixed = dict(fixed or {})
    _check_keys(box, output, rel, keys, fixed)
    key = (output, float(scale), tuple(keys), tuple(sorted(fixed.items())), int(max_cells), int(max_depth),
           bool(compose and output in system.combinations))
    known = _recall(memo, key, margin)
    if known is not None:
        return known
    if compose and output in system.combinations:
        comp = _compose(system, output, scale=scale, params=params, fixed=fixed, margin=margin, max_cells=max_cells,
                        max_depth=max_depth, memo=memo)
        if comp is not None:
            comp = dataclasses.replace(comp, time_s=time.perf_counter() - t0)
            if memo is not None:
                memo.setdefault(key, []).append(comp)
            return comp
    sb = box.scaled(scale)
    lo_k = np.array([min(sb.lo[box.index(k)], sb.hi[box.index(k)]) for k in keys])
    hi_k = np.array([max(sb.lo[box.index(k)], sb.hi[box.index(k)]) for k in keys])
    span = np.maximum(np.abs(lo_k), np.abs(hi_k))
    span = np.where(span > 0, span, 1.0)
    # M as a function of the varying parameters only (normalised), the others fixed
    v = ca.SX.sym("v", len(keys))
    bounder = _bounder(system, output, _theta_of(box, rel, keys, fixed, span, v), v)

    def verify(vv):
        return P.verify(_theta_of(box, rel, keys, fixed, span, np.asarray(vv, float)), "sym")

    lo_u, hi_u = lo_k / span, hi_k / span
    leaves, nb = certify_cells(bounder, lo_u, hi_u, margin=margin, max_cells=max_cells, max_depth=max_depth, verify=verify)
    cells, fr = _cells_of(leaves, lo_u, hi_u, span)
    cert = Certificate(
        output=output,
        margin=float(margin),
        keys=tuple(keys),
        units=tuple(box.params[box.index(k)].unit for k in keys),
        fixed={k: float(fixed.get(k, 0.0)) for k in rel if k not in keys},
        lo=tuple(float(x) for x in lo_k),
        hi=tuple(float(x) for x in hi_k),
        cells=tuple(cells),
        fractions=fr,
        n_bounded=nb,
        complete=fr["certified"] >= 1.0 - 1e-12 and all(c.status == "certified" for c in cells),
        time_s=time.perf_counter() - t0,
    )
    if memo is not None:
        memo.setdefault(key, []).append(cert)
    return cert
