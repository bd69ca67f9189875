"""Second-order Taylor models over a CasADi SX Function, op by op, batched over boxes.

Affine arithmetic (:mod:`.affine`) keeps the first-order correlations of a
graph and sends every second-order term to an independent error: on the
default camera's ``M(θ)`` (normal equations of a 12 × 6 interaction matrix,
an unrolled Cholesky) those errors add up through a few thousand operations
and exceed the true quadratic variation of ``M`` by a factor of 20 to 60 on
large cells. A *Taylor model of order 2* (Makino & Berz, *Taylor models and
other validated functional inclusion methods*, 2003) keeps the quadratic
terms as well: on a cell ``u = c + r ⊙ ε``, ``ε ∈ [-1, 1]^d``, every
intermediate quantity is

.. math:: \\hat x = x_0 + \\sum_k a_k ε_k + \\sum_{k,l} q_{kl} ε_k ε_l + x_e η, \\qquad η ∈ [-1, 1],

with a symmetric ``q`` and ``x_e ≥ 0``. Sums are exact up to rounding; a
product keeps the product of the linear parts in ``q`` and bounds the
cubic and quartic terms (``|aᵀε| ≤ Σ|a_k|``, ``|εᵀqε| ≤ Σ|q_kl|``) in
``x_e``; ``1/x``, ``sqrt``, ``sin`` and ``cos`` use their second-order
Taylor polynomial at the centre with the Lagrange remainder
``sup|f'''| R³ / 6`` over the range ``[x_0 − R, x_0 + R]`` of the argument
(for ``1/x`` the exact remainder ``−δ³/(x_0³ x)``, at most ``R³/(|x_0|³ min|x|)``).
So the error of a smooth graph is *third* order in the cell's width
instead of second. Rounding is accounted for as in :mod:`.affine`: each
operation adds :data:`~toolkit.native.affine.ROUND` (8 ulps) times a bound
of the sum of the magnitudes of all the terms it adds or multiplies, so
cancellation never hides a rounding error. A ``1/x`` or ``sqrt`` whose
argument range reaches 0 poisons the result (``x_e = inf``): never a false
proof.

:class:`TaylorFunction` is an emitter over the instruction walk of
:mod:`toolkit.native.walker`, like :class:`~toolkit.native.affine.AffineFunction`.
"""

from __future__ import annotations

from typing import NamedTuple

import casadi as ca
import numpy as np

from toolkit.native.affine import ROUND
from toolkit.native.walker import Apply, Const, Input, RangeProgram

_INF = np.inf


class _TM(NamedTuple):
    """One quantity over ``B`` cells.

    ``c`` (B,), ``a`` (d, B), ``q`` (d, d, B) or None (no quadratic part), ``e`` (B,); ``ra = Σ|a_k|``,
    ``rq = Σ|q_kl|`` (B,) are cached.
    """

    c: np.ndarray
    a: np.ndarray
    q: np.ndarray | None
    e: np.ndarray
    ra: np.ndarray
    rq: np.ndarray

    @property
    def mag(self) -> np.ndarray:
        """``|x_0| + Σ|a| + Σ|q| + x_e``: a bound of ``|x|`` and of the sum of the magnitudes of its terms."""
        with np.errstate(invalid="ignore"):
            return np.abs(self.c) + self.ra + self.rq + self.e


def _make(c, a, q, e) -> _TM:
    """A model with its error rounded up (NaN → inf)."""
    e = np.nextafter(np.where(np.isnan(e), _INF, e), _INF)
    ra = np.abs(a).sum(axis=0)
    rq = np.abs(q).sum(axis=(0, 1)) if q is not None else np.zeros_like(ra)
    return _TM(c, a, q, e, ra, rq)


def _qrange(q, rq):
    """Range of ``εᵀ q ε`` over the cube: ``ε_k² ∈ [0, 1]`` on the diagonal, ``|ε_k ε_l| ≤ 1`` off it (``rq = Σ|q_kl|``)."""
    dg = np.einsum("kkb->kb", q)
    off = np.maximum(rq - np.abs(dg).sum(axis=0), 0.0)
    return np.minimum(dg, 0.0).sum(axis=0) - off, np.maximum(dg, 0.0).sum(axis=0) + off


def _range(x: _TM):
    """``[lo, hi] ∋ x`` over the cell, and the radius ``R ≥ |x − x_0|``."""
    ra, rq = x.ra, x.rq
    if x.q is not None:
        qlo, qhi = _qrange(x.q, x.rq)
    else:
        qlo = qhi = 0.0
    with np.errstate(invalid="ignore"):
        lo = np.nextafter(x.c - ra - x.e + qlo, -_INF)
        hi = np.nextafter(x.c + ra + x.e + qhi, _INF)
        R = np.nextafter(ra + rq + x.e, _INF)
    return lo, hi, R


def _qsum(*terms):
    """Sum of the quadratic parts ``coef * q`` that are not None (None if all are)."""
    out = None
    for coef, q in terms:
        if q is None:
            continue
        t = coef * q
        out = t if out is None else out + t
    return out


def _outer(a, b):
    """``sym(a bᵀ)`` per cell: the quadratic form of ``(aᵀε)(bᵀε)``."""
    o = a[:, None, :] * b[None, :, :]
    return 0.5 * (o + o.transpose(1, 0, 2))


def _add(x: _TM, y: _TM) -> _TM:
    q = x.q if y.q is None else (y.q if x.q is None else x.q + y.q)
    with np.errstate(invalid="ignore"):
        return _make(x.c + y.c, x.a + y.a, q, x.e + y.e + ROUND * (x.mag + y.mag))


def _sub(x: _TM, y: _TM) -> _TM:
    q = x.q if y.q is None else (-y.q if x.q is None else x.q - y.q)
    with np.errstate(invalid="ignore"):
        return _make(x.c - y.c, x.a - y.a, q, x.e + y.e + ROUND * (x.mag + y.mag))


def _neg(x: _TM) -> _TM:
    return _TM(-x.c, -x.a, None if x.q is None else -x.q, x.e, x.ra, x.rq)


def _twice(x: _TM) -> _TM:
    return _TM(2.0 * x.c, 2.0 * x.a, None if x.q is None else 2.0 * x.q, 2.0 * x.e, 2.0 * x.ra, 2.0 * x.rq)


def _mul(x: _TM, y: _TM) -> _TM:
    """``(x_0 + L_x + Q_x + E_x)(y_0 + L_y + Q_y + E_y)``: ``L_x L_y`` kept in ``q``, the rest bounded."""
    rax, rqx = x.ra, x.rq
    ray, rqy = y.ra, y.rq
    with np.errstate(invalid="ignore"):
        c = x.c * y.c
        a = x.c * y.a + y.c * x.a
        q = _qsum((1.0, _outer(x.a, y.a)), (x.c, y.q), (y.c, x.q))
        e = (rax * rqy + rqx * ray + rqx * rqy + (np.abs(x.c) + rax + rqx) * y.e + x.e * (np.abs(y.c) + ray + rqy)
             + x.e * y.e + 2.0 * ROUND * x.mag * y.mag)
    return _make(c, a, q, e)


def _sq(x: _TM) -> _TM:
    ra, rq = x.ra, x.rq
    with np.errstate(invalid="ignore"):
        q = _outer(x.a, x.a)
        if x.q is not None:
            q = q + 2.0 * x.c * x.q
        e = 2.0 * ra * rq + rq * rq + 2.0 * (np.abs(x.c) + ra + rq) * x.e + x.e * x.e + 2.0 * ROUND * x.mag * x.mag
        return _make(x.c * x.c, 2.0 * x.c * x.a, q, e)


def _unary(x: _TM, f0, f1, f2, m3, bad) -> _TM:
    """``f(x_0 + δ) = f + f' δ + f'' δ²/2 + R₃``, ``|R₃| ≤ m₃ R³ / 6`` (``m₃ ≥ sup |f'''|`` over the range)."""
    ra, rq = x.ra, x.rq
    R = ra + rq + x.e
    with np.errstate(invalid="ignore", over="ignore"):
        # δ² = (aᵀε)² + [2 (aᵀε)(Q + E) + (Q + E)²]: the first kept, the bracket bounded
        sq_rest = 2.0 * ra * (rq + x.e) + (rq + x.e) ** 2
        q = _qsum((f1, x.q), (0.5 * f2, _outer(x.a, x.a)))
        e = (np.abs(f1) * x.e + 0.5 * np.abs(f2) * sq_rest + m3 * R ** 3 / 6.0
             + 2.0 * ROUND * (np.abs(f0) + np.abs(f1) * R + np.abs(f2) * R * R))
        e = np.where(bad | ~np.isfinite(R), _INF, e)
    return _make(f0, f1 * x.a, q, e)


def _inv(x: _TM) -> _TM:
    lo, hi, _ = _range(x)
    bad = ~((lo > 0) | (hi < 0)) | ~np.isfinite(lo) | ~np.isfinite(hi)
    with np.errstate(all="ignore"):
        m = np.where(bad, 1.0, np.minimum(np.abs(lo), np.abs(hi)))  # min |x| over the range
        c = np.where(bad, 1.0, x.c)
        f0 = 1.0 / c
        # 1/x = 1/c − δ/c² + δ²/c³ − δ³/(c³ x) exactly: the remainder is at most R³/(|c|³ m), i.e. m₃ = 6/(|c|³ m)
        return _unary(x, f0, -f0 * f0, 2.0 * f0 * f0 * f0, 6.0 * np.abs(f0) ** 3 / m, bad)


def _sqrt(x: _TM) -> _TM:
    lo, hi, _ = _range(x)
    bad = ~(lo > 0) | ~np.isfinite(hi)
    with np.errstate(all="ignore"):
        lo = np.where(bad, 1.0, lo)
        c = np.where(bad, 1.0, x.c)
        s = np.sqrt(c)
        # √x: f' = 1/(2√x), f'' = −1/(4 x^{3/2}), f''' = 3/(8 x^{5/2}) ≤ 3/(8 lo^{5/2})
        return _unary(x, s, 0.5 / s, -0.25 / (c * s), 0.375 / (lo * lo * np.sqrt(lo)), bad)


def _sin(x: _TM) -> _TM:
    s, co = np.sin(x.c), np.cos(x.c)
    return _unary(x, s, co, -s, 1.0, np.zeros(x.c.shape, bool))


def _cos(x: _TM) -> _TM:
    s, co = np.sin(x.c), np.cos(x.c)
    return _unary(x, co, -s, -co, 1.0, np.zeros(x.c.shape, bool))


def _div(x: _TM, y: _TM) -> _TM:
    return _mul(x, _inv(y))


#: the operations of the Taylor-model evaluator: CasADi name → models in → model out
TAYLOR_OPS = {"OP_ADD": _add, "OP_SUB": _sub, "OP_MUL": _mul, "OP_DIV": _div, "OP_NEG": _neg, "OP_TWICE": _twice,
              "OP_SQ": _sq, "OP_INV": _inv, "OP_SQRT": _sqrt, "OP_SIN": _sin, "OP_COS": _cos}


class TaylorForm(NamedTuple):
    """Second-order Taylor models of the nonzeros of one output over ``B`` cells.

    Attributes
    ----------
    center : (m, B) array
        ``x_0``: the value at the centre of the cell (floating point).
    linear : (m, d, B) array
        ``a_k``, the coefficients of ``ε_k``.
    quadratic : (m, d, d, B) array
        ``q_kl`` (symmetric in ``k, l``), the coefficients of ``ε_k ε_l``.
    error : (m, B) array
        ``x_e ≥ 0``: the remainder and rounding bound (``inf`` when undefined).
    """

    center: np.ndarray
    linear: np.ndarray
    quadratic: np.ndarray
    error: np.ndarray


class TaylorFunction(RangeProgram):
    """Taylor-model (order 2) evaluator of one SX Function with one vector input.

    Parameters
    ----------
    f : casadi.Function
        SX Function ``u (d) → outputs``; outputs are read densely.
    """

    def __init__(self, f: ca.Function):
        super().__init__(f, TAYLOR_OPS, "Taylor-model evaluation")

    def __call__(self, c: np.ndarray, r: np.ndarray) -> list[TaylorForm]:
        """Taylor models (a list over outputs of :class:`TaylorForm`) of every output nonzero over the ``B``
        cells ``u ∈ c ± r``, ``c`` and ``r ≥ 0`` of shape ``(B, d)``."""
        c = np.asarray(c, float)
        r = np.asarray(r, float)
        B, d = c.shape
        zero_a = np.zeros((d, B))
        zero = np.zeros(B)
        w: list = [None] * self.n_w
        outs = [TaylorForm(np.zeros((m, B)), np.zeros((m, d, B)), np.zeros((m, d, d, B)), np.zeros((m, B)))
                for m in self.out_nnz]
        for op in self.prog:
            if isinstance(op, Apply):
                w[op.out] = TAYLOR_OPS[op.op](*[w[i] for i in op.args])
            elif isinstance(op, Const):
                w[op.out] = _TM(np.full(B, op.value), zero_a, None, zero, zero, zero)
            elif isinstance(op, Input):
                a = np.zeros((d, B))
                a[op.nz] = r[:, op.nz]
                w[op.out] = _make(c[:, op.nz].copy(), a, None, zero)
            else:
                x = w[op.src]
                o = outs[op.res]
                o.center[op.nz] = x.c
                o.linear[op.nz] = x.a
                if x.q is not None:
                    o.quadratic[op.nz] = x.q
                o.error[op.nz] = x.e
        return outs
