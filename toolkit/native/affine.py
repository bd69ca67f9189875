"""Affine arithmetic over a CasADi SX Function, op by op, batched over boxes.

Plain interval arithmetic over the expression graph of ``M(θ)`` is useless
here: the pseudo-inverse (normal equations, unrolled Cholesky) cancels large
terms and the intervals explode (a cell of half-width 1e-5 already gave
entries of width 15). Affine arithmetic (Stolfi & de Figueiredo, *Self-
validated numerical methods*, 1997) keeps the first-order correlations: every
intermediate quantity is

.. math:: \\hat x = x_0 + \\sum_{k=1}^{d} x_k ε_k + x_e η, \\qquad ε_k, η ∈ [-1, 1],

with ``ε_k`` the input noise symbols of the cell (``u_k = c_k + r_k ε_k``)
and ``x_e ≥ 0`` the accumulated nonlinear and rounding error. Linear
operations are exact up to rounding; ``x·y`` adds ``R(x) R(y)``; ``1/x`` and
``sqrt`` use the min-range linear approximation; ``sin``/``cos`` the tangent
at the centre with the Lagrange remainder ``R²/2``. After every operation a
rounding allowance ``ROUND · (|x_0| + Σ|x_k| + x_e)`` is added to ``x_e``
(:data:`ROUND` = 8 ulps, several times the worst case of the two or three
floating-point operations that produce each coefficient), so the enclosure
also covers floating-point rounding. A ``1/x`` or ``sqrt`` whose argument
range reaches 0 poisons the result (``x_e = inf``): never a false proof.

:class:`AffineFunction` is an emitter over the instruction walk of
:mod:`toolkit.native.walker` (the same walk as the C and numpy back ends).
"""

from __future__ import annotations

from typing import NamedTuple

import casadi as ca
import numpy as np

from toolkit.native.walker import Apply, Const, Input, RangeProgram

#: rounding allowance per operation, relative to the magnitude of the result
ROUND = 8.0 * np.finfo(float).eps
_INF = np.inf


def _radius(a, e):
    return np.abs(a).sum(axis=0) + e


def _fin(e):
    return np.where(np.isnan(e), _INF, e)


def _rounded(c, a, e):
    e = _fin(e + ROUND * (np.abs(c) + np.abs(a).sum(axis=0) + e))
    return c, a, np.nextafter(e, _INF)


def _mul(x, y):
    xc, xa, xe = x
    yc, ya, ye = y
    c = xc * yc
    a = xc * ya + yc * xa
    with np.errstate(invalid="ignore"):
        e = np.abs(xc) * ye + np.abs(yc) * xe + _radius(xa, xe) * _radius(ya, ye)
    return _rounded(c, a, e)


def _lin(x, alpha, zeta, delta):
    """``α x + ζ ± δ`` (min-range / tangent approximations)."""
    xc, xa, xe = x
    with np.errstate(invalid="ignore"):
        return _rounded(alpha * xc + zeta, alpha * xa, np.abs(alpha) * xe + delta)


def _range(x):
    xc, xa, xe = x
    R = np.nextafter(_radius(xa, xe), _INF)
    return np.nextafter(xc - R, -_INF), np.nextafter(xc + R, _INF), R


def _inv(x):
    lo, hi, _ = _range(x)
    neg = hi < 0
    a = np.where(neg, -hi, lo)
    b = np.where(neg, -lo, hi)
    bad = ~(a > 0) | ~np.isfinite(b)
    a = np.where(bad, 1.0, a)
    b = np.where(bad, 1.0, b)
    # 1/y on [a, b], a > 0: slope -1/b²; g(y) = 1/y + y/b² decreases from g(a) to g(b) = 2/b
    alpha = -1.0 / (b * b)
    ga = 1.0 / a + a / (b * b)
    gb = 2.0 / b
    zeta = 0.5 * (ga + gb)
    delta = 0.5 * (ga - gb) + ROUND * (np.abs(ga) + np.abs(gb))
    # for a negative range, 1/x = -(1/(-x)): same slope, opposite offset
    zeta = np.where(neg, -zeta, zeta)
    c, aa, e = _lin(x, alpha, zeta, delta)
    return c, aa, np.where(bad, _INF, e)


def _sqrt(x):
    lo, hi, _ = _range(x)
    bad = ~(lo >= 0) | ~np.isfinite(hi)
    lo = np.where(bad, 0.0, lo)
    hi = np.where(bad | (hi <= 0), 1.0, hi)
    sb = np.sqrt(hi)
    alpha = 0.5 / sb
    # g(y) = √y − α y increases on [lo, hi]
    ga = np.sqrt(lo) - alpha * lo
    gb = sb - alpha * hi
    zeta = 0.5 * (ga + gb)
    delta = 0.5 * np.abs(gb - ga) + ROUND * (np.abs(ga) + np.abs(gb))
    c, aa, e = _lin(x, alpha, zeta, delta)
    return c, aa, np.where(bad, _INF, e)


def _trig(x, f, df):
    xc = x[0]
    _, _, R = _range(x)
    fc = f(xc)
    d = df(xc)
    # tangent at the centre, Lagrange remainder |f''| ≤ 1; libm value error ≤ 1 ulp, allowed for by ROUND
    c, a, e = _lin(x, d, fc - d * xc, 0.5 * R * R + ROUND * (1.0 + np.abs(d) * R))
    return c, a, np.where(np.isfinite(R), e, _INF)


def _add(x, y):
    return _rounded(x[0] + y[0], x[1] + y[1], x[2] + y[2])


def _sub(x, y):
    return _rounded(x[0] - y[0], x[1] - y[1], x[2] + y[2])


def _div(x, y):
    return _mul(x, _inv(y))


def _neg(x):
    return (-x[0], -x[1], x[2])


def _twice(x):
    return (2.0 * x[0], 2.0 * x[1], 2.0 * x[2])


def _sq(x):
    xc, xa, xe = x
    R = _radius(xa, xe)
    # (xc + δ)² = xc² + 2 xc δ + δ², δ² ∈ [0, R²]
    return _rounded(xc * xc + 0.5 * R * R, 2.0 * xc * xa, 2.0 * np.abs(xc) * xe + 0.5 * R * R)


def _sin(x):
    return _trig(x, np.sin, np.cos)


def _cos(x):
    return _trig(x, np.cos, lambda t: -np.sin(t))


#: the operations of the affine evaluator: CasADi name → affine forms in → affine form out
AFFINE_OPS = {"OP_ADD": _add, "OP_SUB": _sub, "OP_MUL": _mul, "OP_DIV": _div, "OP_NEG": _neg, "OP_TWICE": _twice,
              "OP_SQ": _sq, "OP_INV": _inv, "OP_SQRT": _sqrt, "OP_SIN": _sin, "OP_COS": _cos}
#: a nonlinear error above this fraction of the magnitude gets its own noise symbol (while any are left)
NEW_SYMBOL_RTOL = 1e-9
_NONLINEAR = {ca.OP_MUL, ca.OP_DIV, ca.OP_SQ, ca.OP_INV, ca.OP_SQRT, ca.OP_SIN, ca.OP_COS}


class AffineForm(NamedTuple):
    """Affine forms of the nonzeros of one output over ``B`` cells.

    Attributes
    ----------
    center : (m, B) array
        ``x_0`` of each of the ``m`` nonzeros.
    coeffs : (m, d + extra, B) array
        ``x_k``: input noise symbols first, then the extra symbols.
    error : (m, B) array
        ``x_e ≥ 0``, the accumulated nonlinear and rounding error.
    """

    center: np.ndarray
    coeffs: np.ndarray
    error: np.ndarray


def _new_symbol(w: list, o: int, nxt: int, B: int) -> int:
    """Move the error of ``w[o]`` to noise symbol ``nxt`` if it is large; the next free symbol."""
    xc, xa, xe = w[o]
    mag = np.abs(xc) + np.abs(xa).sum(axis=0)
    if np.all(np.isfinite(xe)) and np.any(xe > NEW_SYMBOL_RTOL * mag):
        xa = xa.copy()
        xa[nxt] = xe
        w[o] = (xc, xa, np.zeros(B))
        return nxt + 1
    return nxt


class AffineFunction(RangeProgram):
    """Affine-arithmetic evaluator of one SX Function with one vector input.

    Parameters
    ----------
    f : casadi.Function
        SX Function ``u (d) → outputs``; outputs are read densely.
    extra_symbols : int
        Noise symbols beyond the ``d`` inputs' (see :meth:`__call__`).
    """

    def __init__(self, f: ca.Function, extra_symbols: int = 0):
        self.extra = int(extra_symbols)
        super().__init__(f, AFFINE_OPS, "affine evaluation")

    def __call__(self, c: np.ndarray, r: np.ndarray) -> list[AffineForm]:
        """Affine forms of every output nonzero over the cells ``u ∈ c ± r``.

        Parameters
        ----------
        c, r : (B, d) arrays
            Centres and half-widths (``r ≥ 0``) of ``B`` cells.

        Returns
        -------
        list over outputs of :class:`AffineForm` ``(x0 (m, B), x (m, d + extra, B),
        x_e (m, B))``: the first ``d`` noise symbols are the inputs', the
        others (``extra_symbols``) carry the errors of the first nonlinear
        operations whose error exceeds :data:`NEW_SYMBOL_RTOL` of their
        magnitude (standard affine arithmetic: a shared error stays
        correlated downstream instead of adding up).
        """
        c = np.asarray(c, float)
        r = np.asarray(r, float)
        B, d0 = c.shape
        d = d0 + self.extra
        nxt = d0
        zero_a = np.zeros((d, B))
        w: list = [None] * self.n_w
        outs = [AffineForm(np.zeros((m, B)), np.zeros((m, d, B)), np.zeros((m, B))) for m in self.out_nnz]
        for op in self.prog:
            if isinstance(op, Apply):
                w[op.out] = AFFINE_OPS[op.op](*[w[i] for i in op.args])
                if nxt < d and op.code in _NONLINEAR:
                    nxt = _new_symbol(w, op.out, nxt, B)
            elif isinstance(op, Const):
                w[op.out] = (np.full(B, op.value), zero_a, np.zeros(B))
            elif isinstance(op, Input):
                a = np.zeros((d, B))
                a[op.nz] = r[:, op.nz]
                w[op.out] = (c[:, op.nz].copy(), a, np.zeros(B))
            else:
                for dst, src in zip(outs[op.res], w[op.src]):
                    dst[op.nz] = src
        return outs
