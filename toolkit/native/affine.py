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

:class:`AffineFunction` walks ``Function.instruction_id/input/output/constant``.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from toolkit.errors import TaskfnError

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


#: a nonlinear error above this fraction of the magnitude gets its own noise symbol (while any are left)
NEW_SYMBOL_RTOL = 1e-9
_NONLINEAR = {ca.OP_MUL, ca.OP_DIV, ca.OP_SQ, ca.OP_INV, ca.OP_SQRT, ca.OP_SIN, ca.OP_COS}


class AffineFunction:
    """Affine-arithmetic evaluator of one SX Function with one vector input.

    Parameters
    ----------
    f : casadi.Function
        SX Function ``u (d) → outputs``; outputs are read densely.
    """

    def __init__(self, f: ca.Function, extra_symbols: int = 0):
        self.extra = int(extra_symbols)
        if not f.is_a("SXFunction"):
            f = f.expand()
        if f.n_in() != 1:
            raise TaskfnError("affine evaluation needs a Function of one vector input")
        self.f = f
        self.d = f.nnz_in(0)
        self.n_w = f.sz_w()
        self.prog = []
        names = {getattr(ca, n): n for n in dir(ca) if n.startswith("OP_")}
        known = {ca.OP_CONST, ca.OP_INPUT, ca.OP_OUTPUT, ca.OP_ADD, ca.OP_SUB, ca.OP_MUL, ca.OP_DIV, ca.OP_NEG,
                 ca.OP_TWICE, ca.OP_SQ, ca.OP_INV, ca.OP_SQRT, ca.OP_SIN, ca.OP_COS}
        for k in range(f.n_instructions()):
            op = f.instruction_id(k)
            if op not in known:
                raise TaskfnError(f"affine evaluation: operation {names.get(op, op)} is not supported")
            self.prog.append((op, f.instruction_input(k), f.instruction_output(k), f.instruction_constant(k) if op == ca.OP_CONST else None))
        self.out_nnz = [f.nnz_out(i) for i in range(f.n_out())]

    def __call__(self, c: np.ndarray, r: np.ndarray) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """Affine forms of every output nonzero over the cells ``u ∈ c ± r``.

        Parameters
        ----------
        c, r : (B, d) arrays
            Centres and half-widths (``r ≥ 0``) of ``B`` cells.

        Returns
        -------
        list over outputs of ``(x0 (m, B), x (m, d + extra, B), x_e (m, B))``: the
        first ``d`` noise symbols are the inputs', the others (``extra_symbols``)
        carry the errors of the first nonlinear operations whose error exceeds
        :data:`NEW_SYMBOL_RTOL` of their magnitude (standard affine arithmetic:
        a shared error stays correlated downstream instead of adding up).
        """
        c = np.asarray(c, float)
        r = np.asarray(r, float)
        B, d0 = c.shape
        d = d0 + self.extra
        nxt = d0
        zero_a = np.zeros((d, B))
        w: list = [None] * self.n_w
        outs = [(np.zeros((m, B)), np.zeros((m, d, B)), np.zeros((m, B))) for m in self.out_nnz]
        O = ca
        for op, i, o, k in self.prog:
            if op == O.OP_MUL:
                w[o[0]] = _mul(w[i[0]], w[i[1]])
            elif op == O.OP_ADD:
                x, y = w[i[0]], w[i[1]]
                w[o[0]] = _rounded(x[0] + y[0], x[1] + y[1], x[2] + y[2])
            elif op == O.OP_SUB:
                x, y = w[i[0]], w[i[1]]
                w[o[0]] = _rounded(x[0] - y[0], x[1] - y[1], x[2] + y[2])
            elif op == O.OP_DIV:
                w[o[0]] = _mul(w[i[0]], _inv(w[i[1]]))
            elif op == O.OP_CONST:
                w[o[0]] = (np.full(B, k), zero_a, np.zeros(B))
            elif op == O.OP_INPUT:
                j = i[1]
                a = np.zeros((d, B))
                a[j] = r[:, j]
                w[o[0]] = (c[:, j].copy(), a, np.zeros(B))
            elif op == O.OP_OUTPUT:
                x = w[i[0]]
                outs[o[0]][0][o[1]] = x[0]
                outs[o[0]][1][o[1]] = x[1]
                outs[o[0]][2][o[1]] = x[2]
            elif op == O.OP_NEG:
                x = w[i[0]]
                w[o[0]] = (-x[0], -x[1], x[2])
            elif op == O.OP_TWICE:
                x = w[i[0]]
                w[o[0]] = (2.0 * x[0], 2.0 * x[1], 2.0 * x[2])
            elif op == O.OP_SQ:
                xc, xa, xe = w[i[0]]
                R = _radius(xa, xe)
                # (xc + δ)² = xc² + 2 xc δ + δ², δ² ∈ [0, R²]
                w[o[0]] = _rounded(xc * xc + 0.5 * R * R, 2.0 * xc * xa, 2.0 * np.abs(xc) * xe + 0.5 * R * R)
            elif op == O.OP_INV:
                w[o[0]] = _inv(w[i[0]])
            elif op == O.OP_SQRT:
                w[o[0]] = _sqrt(w[i[0]])
            elif op == O.OP_SIN:
                w[o[0]] = _trig(w[i[0]], np.sin, np.cos)
            elif op == O.OP_COS:
                w[o[0]] = _trig(w[i[0]], np.cos, lambda t: -np.sin(t))
            if nxt < d and op in _NONLINEAR:
                xc, xa, xe = w[o[0]]
                mag = np.abs(xc) + np.abs(xa).sum(axis=0)
                if np.all(np.isfinite(xe)) and np.any(xe > NEW_SYMBOL_RTOL * mag):
                    xa = xa.copy()
                    xa[nxt] = xe
                    nxt += 1
                    w[o[0]] = (xc, xa, np.zeros(B))
        return outs
