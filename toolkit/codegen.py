"""Compiled margins: C generated from the model, vectorised across points.

The model's named CasADi Function (``System.function``: θ → M_<name>…) is
translated, instruction by instruction, into C in which every work variable
is a vector of :data:`LANES` points (GCC vector extensions: one AVX-512
register holds 8 doubles), so one instruction advances 8 calibration errors
at once. The eigenvalue quantities are computed in the same library:

* ``lambda_min_sym`` = λ_min((M + Mᵀ)/2) (eq. 13, 17, 27): Householder
  tridiagonalisation, then bisection on the Sturm sequence of the
  tridiagonal (``T − xI`` is positive definite iff all its leading principal
  minors are positive), vectorised across the 8 lanes, no branches per lane;
* ``min_real_eig`` = min Re eig(M): Householder reduction to Hessenberg
  form and the Francis double-shift QR iteration (EISPACK ``hqr``), in
  lock-step on the 8 lanes (each lane with its own active block).

Two variants (:data:`VARIANTS`, :func:`compile_variant`): ``"fast"`` (the
``compiled`` backend) compiles :func:`residual_function`, an algebraically
identical, better-conditioned form of the model, with CSE, FMA and
fast-math in the model function; ``"exact"`` (``compiled-exact``) compiles
``system.function`` with exactly the CasADi virtual machine's arithmetic.

Blocks of 8 points are distributed over threads with OpenMP. The library
is compiled with the system C compiler (``$CC`` or ``cc``), and cached on
disk under ``$TASKFN_CACHE`` (default ``~/.cache/taskfn``) by the SHA-256
of the C source, the compiler and the flags, so a second run does not
recompile. :func:`compile_margins` returns ``None`` (with a one-line notice
from the caller) when no compiler is found.

Example
-------
>>> from toolkit.config import load_system
>>> from toolkit.codegen import compile_margins
>>> lib = compile_margins(load_system())          # doctest: +SKIP
>>> lmin, minre = lib.evaluate(thetas)             # doctest: +SKIP
"""

from __future__ import annotations

import ctypes
import hashlib
import re
import os
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from .errors import TaskfnError

#: points per vector (8 doubles = one AVX-512 register)
LANES = 8
#: default compiler flags (no -ffast-math: results must agree with LAPACK to 1e-9)
DEFAULT_FLAGS = ("-O3", "-march=native", "-fopenmp", "-fPIC", "-shared", "-fno-math-errno", "-ffp-contract=off", "-Wno-psabi")
#: flags of the ``fast`` variant: FMA contraction allowed (see :func:`compile_margins`)
FAST_FLAGS = ("-O3", "-march=native", "-fopenmp", "-fPIC", "-shared", "-fno-math-errno", "-ffp-contract=fast", "-Wno-psabi")
#: bisection stops when the bracket is below this fraction of the matrix scale (1.4e-14;
#: the error of lambda_min is at most half of it)
BISECT_RTOL = 2.0 ** -46
#: version of the generator (part of the cache key)
GENERATOR_VERSION = "13"

_OPS = {getattr(ca, n): n for n in dir(ca) if n.startswith("OP_")}


class CodegenError(TaskfnError):
    """The generated C could not be compiled or loaded."""


def cache_dir() -> Path:
    """Directory of compiled libraries: ``$TASKFN_CACHE`` or ``~/.cache/taskfn``."""
    d = os.environ.get("TASKFN_CACHE")
    return Path(d) if d else Path.home() / ".cache" / "taskfn"


def find_compiler() -> str | None:
    """The system C compiler (``$CC``, ``cc``, ``gcc`` or ``clang``), or ``None``."""
    for c in (os.environ.get("CC"), "cc", "gcc", "clang"):
        if c and shutil.which(c):
            return shutil.which(c)
    return None


# ---------------------------------------------------------------------------
# C source
# ---------------------------------------------------------------------------

_PRELUDE = r"""
#include <math.h>
#include <string.h>
#include <stdint.h>
#ifdef _OPENMP
#include <omp.h>
#endif
#define W 8
typedef double vd __attribute__((vector_size(64)));
typedef int64_t vl __attribute__((vector_size(64)));
static inline vd vsel(vl m, vd a, vd b) { return (vd)(((vl)a & m) | ((vl)b & ~m)); }
static inline vd vabs(vd a) { vl m = {0x7fffffffffffffffLL,0x7fffffffffffffffLL,0x7fffffffffffffffLL,0x7fffffffffffffffLL,0x7fffffffffffffffLL,0x7fffffffffffffffLL,0x7fffffffffffffffLL,0x7fffffffffffffffLL}; return (vd)((vl)a & m); }
static inline vd vmax(vd a, vd b) { return vsel(a > b, a, b); }
static inline vd vmin(vd a, vd b) { return vsel(a < b, a, b); }
static inline vd vbc(double x) { vd r = {x,x,x,x,x,x,x,x}; return r; }
#if defined(__AVX512F__) && defined(TASKFN_MVEC)
#include <immintrin.h>
extern __m512d _ZGVeN8v_sin(__m512d);
extern __m512d _ZGVeN8v_cos(__m512d);
static inline vd vsin(vd a) { return (vd)_ZGVeN8v_sin((__m512d)a); }
static inline vd vcos(vd a) { return (vd)_ZGVeN8v_cos((__m512d)a); }
#else
static inline vd vsin(vd a) { vd r; for (int l = 0; l < W; l++) r[l] = sin(a[l]); return r; }
static inline vd vcos(vd a) { vd r; for (int l = 0; l < W; l++) r[l] = cos(a[l]); return r; }
#endif
#ifdef __AVX512F__
#include <immintrin.h>
static inline vd vsqrt(vd a) { return (vd)_mm512_sqrt_pd((__m512d)a); }
/* eigenvalue routines only (never the model): 1/x and sqrt(x) from the
   14-bit hardware estimates refined by two Newton steps (relative error
   ~2^-52, 1-2 ulp), several times cheaper than vdivpd / vsqrtpd. The
   callers never pass x = 0 in a lane whose result they use. */
static inline vd vrcp(vd x) {
    vd r = (vd)_mm512_rcp14_pd((__m512d)x);
    r = r + r * (1.0 - x * r);
    r = r + r * (1.0 - x * r);
    return r;
}
static inline vd vsqrtf(vd x) {
    vd r = (vd)_mm512_rsqrt14_pd((__m512d)x);
    r = r * (1.5 - 0.5 * x * r * r);
    r = r * (1.5 - 0.5 * x * r * r);
    vd s = x * r;
    s = s + 0.5 * r * (x - s * s);   /* one correction on the root itself */
    return vsel(x > 0.0, s, vbc(0.0));
}
#else
static inline vd vsqrt(vd a) { vd r; for (int l = 0; l < W; l++) r[l] = sqrt(a[l]); return r; }
static inline vd vrcp(vd x) { return 1.0 / x; }
static inline vd vsqrtf(vd x) { return vsqrt(x); }
#endif
static inline vd vtan(vd a) { vd r; for (int l = 0; l < W; l++) r[l] = tan(a[l]); return r; }
static inline vd vatan2(vd a, vd b) { vd r; for (int l = 0; l < W; l++) r[l] = atan2(a[l], b[l]); return r; }
static inline vd vexp(vd a) { vd r; for (int l = 0; l < W; l++) r[l] = exp(a[l]); return r; }
static inline vd vlog(vd a) { vd r; for (int l = 0; l < W; l++) r[l] = log(a[l]); return r; }
static inline vd vpow(vd a, vd b) { vd r; for (int l = 0; l < W; l++) r[l] = pow(a[l], b[l]); return r; }
static inline vd vasin(vd a) { vd r; for (int l = 0; l < W; l++) r[l] = asin(a[l]); return r; }
static inline vd vacos(vd a) { vd r; for (int l = 0; l < W; l++) r[l] = acos(a[l]); return r; }
static inline vd vatan(vd a) { vd r; for (int l = 0; l < W; l++) r[l] = atan(a[l]); return r; }
static inline vd vfabs(vd a) { return vabs(a); }

/* min Re eig of a general 6x6 (row-major, one point): Householder
   Hessenberg reduction, then the Francis double-shift QR of EISPACK hqr
   (eigenvalues only). Returns NAN if it does not converge. */
static double min_re_eig6(const double *M)
{
    enum { n = 6 };
    double a[n + 1][n + 1];
    for (int i = 0; i < n; i++)
        for (int j = 0; j < n; j++)
            a[i + 1][j + 1] = M[i * n + j];
    /* Householder reduction to upper Hessenberg form (1-based) */
    for (int k = 1; k <= n - 2; k++) {
        double v[n + 1], sig = 0.0;
        for (int i = k + 2; i <= n; i++) sig += a[i][k] * a[i][k];
        if (sig == 0.0) continue;
        double x0 = a[k + 1][k];
        double nrm = sqrt(x0 * x0 + sig);
        double alpha = x0 >= 0.0 ? -nrm : nrm;
        v[k + 1] = x0 - alpha;
        for (int i = k + 2; i <= n; i++) v[i] = a[i][k];
        double beta = 2.0 / (v[k + 1] * v[k + 1] + sig);
        for (int j = 1; j <= n; j++) {           /* A <- (I - b v v') A */
            double s = 0.0;
            for (int i = k + 1; i <= n; i++) s += v[i] * a[i][j];
            s *= beta;
            for (int i = k + 1; i <= n; i++) a[i][j] -= s * v[i];
        }
        for (int i = 1; i <= n; i++) {           /* A <- A (I - b v v') */
            double s = 0.0;
            for (int j = k + 1; j <= n; j++) s += a[i][j] * v[j];
            s *= beta;
            for (int j = k + 1; j <= n; j++) a[i][j] -= s * v[j];
        }
        a[k + 1][k] = alpha;
        for (int i = k + 2; i <= n; i++) a[i][k] = 0.0;
    }
    double best = INFINITY;
    int nn, m, l, k, j, its, i, mmin;
    double z = 0, y = 0, x = 0, w = 0, v = 0, u = 0, t = 0, s = 0, r = 0, q = 0, p = 0, anorm = 0.0;
    for (i = 1; i <= n; i++)
        for (j = (i - 1 > 1 ? i - 1 : 1); j <= n; j++) anorm += fabs(a[i][j]);
    nn = n;
    t = 0.0;
    while (nn >= 1) {
        its = 0;
        do {
            for (l = nn; l >= 2; l--) {
                s = fabs(a[l - 1][l - 1]) + fabs(a[l][l]);
                if (s == 0.0) s = anorm;
                if (fabs(a[l][l - 1]) + s == s) { a[l][l - 1] = 0.0; break; }
            }
            x = a[nn][nn];
            if (l == nn) {
                if (x + t < best) best = x + t;
                nn--;
            } else {
                y = a[nn - 1][nn - 1];
                w = a[nn][nn - 1] * a[nn - 1][nn];
                if (l == nn - 1) {
                    p = 0.5 * (y - x);
                    q = p * p + w;
                    z = sqrt(fabs(q));
                    x += t;
                    if (q >= 0.0) {
                        z = p + (p >= 0.0 ? fabs(z) : -fabs(z));
                        double r1 = x + z, r2 = z != 0.0 ? x - w / z : x + z;
                        if (r1 < best) best = r1;
                        if (r2 < best) best = r2;
                    } else {
                        if (x + p < best) best = x + p;
                    }
                    nn -= 2;
                } else {
                    if (its == 60) return NAN;
                    if (its == 10 || its == 20 || its == 40) {
                        t += x;
                        for (i = 1; i <= nn; i++) a[i][i] -= x;
                        s = fabs(a[nn][nn - 1]) + fabs(a[nn - 1][nn - 2]);
                        y = x = 0.75 * s;
                        w = -0.4375 * s * s;
                    }
                    ++its;
                    for (m = nn - 2; m >= l; m--) {
                        z = a[m][m];
                        r = x - z;
                        s = y - z;
                        p = (r * s - w) / a[m + 1][m] + a[m][m + 1];
                        q = a[m + 1][m + 1] - z - r - s;
                        r = a[m + 2][m + 1];
                        s = fabs(p) + fabs(q) + fabs(r);
                        p /= s; q /= s; r /= s;
                        if (m == l) break;
                        u = fabs(a[m][m - 1]) * (fabs(q) + fabs(r));
                        v = fabs(p) * (fabs(a[m - 1][m - 1]) + fabs(z) + fabs(a[m + 1][m + 1]));
                        if (u + v == v) break;
                    }
                    for (i = m + 2; i <= nn; i++) {
                        a[i][i - 2] = 0.0;
                        if (i != m + 2) a[i][i - 3] = 0.0;
                    }
                    for (k = m; k <= nn - 1; k++) {
                        if (k != m) {
                            p = a[k][k - 1];
                            q = a[k + 1][k - 1];
                            r = 0.0;
                            if (k != nn - 1) r = a[k + 2][k - 1];
                            if ((x = fabs(p) + fabs(q) + fabs(r)) != 0.0) { p /= x; q /= x; r /= x; }
                        }
                        s = sqrt(p * p + q * q + r * r);
                        if (p < 0.0) s = -s;
                        if (s != 0.0) {
                            if (k == m) {
                                if (l != m) a[k][k - 1] = -a[k][k - 1];
                            } else
                                a[k][k - 1] = -s * x;
                            p += s;
                            x = p / s; y = q / s; z = r / s;
                            q /= p; r /= p;
                            for (j = k; j <= nn; j++) {
                                p = a[k][j] + q * a[k + 1][j];
                                if (k != nn - 1) { p += r * a[k + 2][j]; a[k + 2][j] -= p * z; }
                                a[k + 1][j] -= p * y;
                                a[k][j] -= p * x;
                            }
                            mmin = nn < k + 3 ? nn : k + 3;
                            for (i = l; i <= mmin; i++) {
                                p = x * a[i][k] + y * a[i][k + 1];
                                if (k != nn - 1) { p += z * a[i][k + 2]; a[i][k + 2] -= p * r; }
                                a[i][k + 1] -= p * q;
                                a[i][k] -= p;
                            }
                        }
                    }
                }
            }
        } while (l < nn - 1);
    }
    return best;
}
"""




_LMIN = r"""
/* lambda_min of a symmetric 6x6 (row-major, lanes), eq. 13/17: Householder
   tridiagonalisation, then bisection on the leading principal minors of
   T - xI (all > 0 iff x < lambda_min). */
/* lambda_min for nk matrices at once (nk <= 8): one tridiagonalisation each,
   then ONE bisection loop advancing all nk brackets per step, so that the
   nk dependency chains of the Sturm recurrence overlap in the pipeline. */
static void tri6(const vd *M, vd *d, vd *e2, vd *lo_, vd *hi_, vd *scale_)
{
    enum { n = 6 };
    vd a[n][n];
    for (int i = 0; i < n; i++)
        for (int j = 0; j < n; j++)
            a[i][j] = 0.5 * (M[i * n + j] + M[j * n + i]);
    vd e[n];
    for (int k = 0; k < n - 2; k++) {
        vd sig = vbc(0.0);
        for (int i = k + 2; i < n; i++) sig += a[i][k] * a[i][k];
        vd x0 = a[k + 1][k];
        vd nrm = vsqrt(x0 * x0 + sig);
        vd alpha = vsel(x0 >= 0.0, -nrm, nrm);
        vd v[n];
        v[k + 1] = x0 - alpha;
        for (int i = k + 2; i < n; i++) v[i] = a[i][k];
        vd vtv = v[k + 1] * v[k + 1] + sig;
        vl ok = vtv > 0.0;
        vd beta = vsel(ok, 2.0 / vsel(ok, vtv, vbc(1.0)), vbc(0.0));
        vd p[n];
        for (int i = k + 1; i < n; i++) {
            vd s = vbc(0.0);
            for (int j = k + 1; j < n; j++) s += a[i][j] * v[j];
            p[i] = beta * s;
        }
        vd K = vbc(0.0);
        for (int i = k + 1; i < n; i++) K += p[i] * v[i];
        K = 0.5 * beta * K;
        for (int i = k + 1; i < n; i++) p[i] -= K * v[i];
        for (int i = k + 1; i < n; i++)
            for (int j = i; j < n; j++) {
                a[i][j] -= v[i] * p[j] + p[i] * v[j];
                a[j][i] = a[i][j];
            }
        e[k] = vsel(ok, alpha, x0);
    }
    e[n - 2] = a[n - 1][n - 2];
    for (int i = 0; i < n; i++) d[i] = a[i][i];
    vd lo = vbc(INFINITY), hi = vbc(-INFINITY);
    for (int i = 0; i < n; i++) {
        vd r = vbc(0.0);
        if (i > 0) r += vabs(e[i - 1]);
        if (i < n - 1) r += vabs(e[i]);
        lo = vmin(lo, d[i] - r);
        hi = vmax(hi, d[i] + r);
    }
    vd scale = vmax(vabs(lo), vabs(hi));
    vl nz = scale > 0.0;
    vd inv = vsel(nz, 1.0 / vsel(nz, scale, vbc(1.0)), vbc(1.0));
    for (int i = 0; i < n; i++) d[i] *= inv;
    for (int i = 0; i < n - 1; i++) e2[i] = (e[i] * inv) * (e[i] * inv);
    *lo_ = lo * inv; *hi_ = hi * inv; *scale_ = scale;
}

static void lmin_sym6_k(const vd *M, int nk, vd *res)
{
    enum { n = 6, KX = 8 };
    vd d[KX][n], e2[KX][n], lo[KX], hi[KX], scale[KX];
    for (int m = 0; m < nk; m++) {
        tri6(M + 36 * m, d[m], e2[m], &lo[m], &hi[m], &scale[m]);
        /* lambda_min <= min_i T_ii (a Rayleigh quotient): a tighter upper end */
        for (int i = 0; i < n; i++) hi[m] = vmin(hi[m], d[m][i]);
        lo[m] = vmin(lo[m], hi[m]);
    }
    for (int it = 0; it < 64; it++) {
        for (int m = 0; m < nk; m++) {
            vd x = 0.5 * (lo[m] + hi[m]);
            vd pm2 = vbc(1.0);
            vd pm1 = d[m][0] - x;
            vl pd = pm1 > 0.0;
            for (int i = 1; i < n; i++) {
                vd pk = (d[m][i] - x) * pm1 - e2[m][i - 1] * pm2;
                pd &= pk > 0.0;
                pm2 = pm1; pm1 = pk;
            }
            lo[m] = vsel(pd, x, lo[m]);
            hi[m] = vsel(pd, hi[m], x);
        }
        if ((it & 3) == 3) {
            int done = 1;
            for (int m = 0; m < nk; m++) {
                vd w = hi[m] - lo[m];
                for (int l = 0; l < W; l++) done &= !(w[l] > %(rtol)r);
            }
            if (done) break;
        }
    }
    for (int m = 0; m < nk; m++) res[m] = 0.5 * (lo[m] + hi[m]) * scale[m];
}
"""

_VEC_QR = r"""
/* min Re eig of 8 general 6x6 matrices at once (lanes; row-major): the
   algorithm of min_re_eig6 in lock-step. Householder Hessenberg reduction,
   then Francis double-shift QR sweeps in which every lane keeps its own
   active block [l, nn]: reflectors outside a lane's block are the identity
   (zero coefficients), deflations and shifts are selected per lane with
   masks. Lanes that need more than MAXITS sweeps for one eigenvalue get
   NAN (the caller recomputes them with LAPACK). */
#define MAXITS 60
/* Householder reduction of 8 matrices (one per lane) to upper Hessenberg form. */
static void hess6(vd a[6][6])
{
    enum { n = 6 };
    for (int k = 0; k < n - 2; k++) {
        vd sig = vbc(0.0);
        for (int i = k + 2; i < n; i++) sig += a[i][k] * a[i][k];
        vl ok = sig > 0.0;
        vd x0 = a[k + 1][k];
        vd nrm = vsqrt(x0 * x0 + sig);
        vd alpha = vsel(x0 >= 0.0, -nrm, nrm);
        vd v[n];
        v[k + 1] = x0 - alpha;
        for (int i = k + 2; i < n; i++) v[i] = a[i][k];
        vd vtv = v[k + 1] * v[k + 1] + sig;
        vd beta = vsel(ok, 2.0 / vsel(ok, vtv, vbc(1.0)), vbc(0.0));
        for (int j = k + 1; j < n; j++) {
            vd s = vbc(0.0);
            for (int i = k + 1; i < n; i++) s += v[i] * a[i][j];
            s *= beta;
            for (int i = k + 1; i < n; i++) a[i][j] -= s * v[i];
        }
        for (int i = 0; i < n; i++) {
            vd s = vbc(0.0);
            for (int j = k + 1; j < n; j++) s += a[i][j] * v[j];
            s *= beta;
            for (int j = k + 1; j < n; j++) a[i][j] -= s * v[j];
        }
        a[k + 1][k] = vsel(ok, alpha, x0);
        for (int i = k + 2; i < n; i++) a[i][k] = vbc(0.0);
    }
}

static vd min_re_eig6_v(const vd *M)
{
    enum { n = 6 };
    vd a[n][n];
    for (int i = 0; i < n; i++)
        for (int j = 0; j < n; j++) a[i][j] = M[i * n + j];
    hess6(a);  /* Householder reduction to Hessenberg form */
    vd anorm = vbc(0.0);
    for (int i = 0; i < n; i++)
        for (int j = (i > 0 ? i - 1 : 0); j < n; j++) anorm += vabs(a[i][j]);
    vd nn = vbc(n - 1), t = vbc(0.0), its = vbc(0.0), best = vbc(INFINITY);
    const vd zero = vbc(0.0);
    for (int iter = 0; iter < 40 * n; iter++) {
        vl active = nn >= 0.0;
        int any = 0;
        for (int q = 0; q < W; q++) any |= active[q] != 0;
        if (!any) break;
        /* 1. split point l: largest idx <= nn with a negligible subdiagonal */
        vd l = zero;
        for (int i = 1; i < n; i++) {
            vd s = vabs(a[i - 1][i - 1]) + vabs(a[i][i]);
            s = vsel(s == 0.0, anorm, s);
            vl neg = ((vabs(a[i][i - 1]) + s) == s) & (vbc(i) <= nn);
            a[i][i - 1] = vsel(neg, zero, a[i][i - 1]);
            l = vsel(neg, vbc(i), l);
        }
        /* 2. values at nn */
        vd x = zero, y = zero, w = zero;
        for (int i = 0; i < n; i++) {
            vl m = nn == (double)i;
            x = vsel(m, a[i][i], x);
            if (i > 0) {
                y = vsel(m, a[i - 1][i - 1], y);
                w = vsel(m, a[i][i - 1] * a[i - 1][i], w);
            }
        }
        vl one = active & (l == nn);
        vl two = active & (l == nn - 1.0);
        best = vsel(one, vmin(best, x + t), best);
        {
            vd p = 0.5 * (y - x), q = p * p + w, z = vsqrt(vabs(q)), xr = x + t;
            vd z2 = p + vsel(p >= 0.0, z, -z);
            vl zn = z2 != 0.0;
            vd r1 = xr + z2, r2 = vsel(zn, xr - w / vsel(zn, z2, vbc(1.0)), r1);
            vd ev = vsel(q >= 0.0, vmin(r1, r2), xr + p);
            best = vsel(two, vmin(best, ev), best);
        }
        nn = vsel(one, nn - 1.0, vsel(two, nn - 2.0, nn));
        its = vsel(one | two, zero, its);
        vl qr = active & ~one & ~two;
        vl fail = qr & (its >= MAXITS);
        best = vsel(fail, vbc(NAN), best);
        nn = vsel(fail, vbc(-1.0), nn);
        qr &= ~fail;
        int anyqr = 0;
        for (int q = 0; q < W; q++) anyqr |= qr[q] != 0;
        if (!anyqr) continue;
        /* 3. exceptional shifts */
        vl exc = qr & ((its == 10.0) | (its == 20.0) | (its == 40.0));
        for (int i = 0; i < n; i++) a[i][i] -= vsel(exc & (vbc(i) <= nn), x, zero);
        t += vsel(exc, x, zero);
        {
            vd s = zero;
            for (int i = 2; i < n; i++)
                s = vsel(nn == (double)i, vabs(a[i][i - 1]) + vabs(a[i - 1][i - 2]), s);
            x = vsel(exc, 0.75 * s, x);
            y = vsel(exc, 0.75 * s, y);
            w = vsel(exc, -0.4375 * s * s, w);
        }
        its += vsel(qr, vbc(1.0), zero);
        for (int i = 2; i < n; i++) {
            a[i][i - 2] = zero;
            if (i >= 3) a[i][i - 3] = zero;
        }
        /* 4. one double-shift sweep, started at l, per lane; columns up to the
           largest active nn (eigenvalues only, like hqr) */
        int jmax = 0, kmin = n;
        for (int q = 0; q < W; q++)
            if (qr[q]) {
                if ((int)nn[q] > jmax) jmax = (int)nn[q];
                if ((int)l[q] < kmin) kmin = (int)l[q];
            }
        for (int k = kmin; k < jmax; k++) {
            vd kk = vbc(k);
            vl in = qr & (kk >= l) & (kk <= nn - 1.0);
            int anyin = 0;
            for (int q = 0; q < W; q++) anyin |= in[q] != 0;
            if (!anyin) continue;
            vl start = in & (kk == l);
            vl mid = in & (kk > l);
            vl last = kk == nn - 1.0;
            vd p, q, r, xx;
            {
                /* start of the sweep (k == l): first column of (H - s1)(H - s2);
                   inside it (k > l): the bulge a[k..k+2][k-1] */
                vd z0 = a[k][k], rr = x - z0, ss = y - z0;
                vd sub = vsel(start, a[k + 1][k], vbc(1.0));
                vd ps = (rr * ss - w) * vrcp(sub) + a[k][k + 1];
                vd qs = a[k + 1][k + 1] - z0 - rr - ss;
                vd rs = (k + 2 < n) ? a[k + 2][k + 1] : zero;
                vd pm = zero, qm = zero, rm = zero;
                if (k > 0) {
                    pm = a[k][k - 1];
                    qm = a[k + 1][k - 1];
                    rm = (k + 2 < n) ? vsel(last, zero, a[k + 2][k - 1]) : zero;
                }
                p = vsel(start, ps, pm);
                q = vsel(start, qs, qm);
                r = vsel(start, rs, rm);
                xx = vabs(p) + vabs(q) + vabs(r);       /* scaling against over/underflow */
                vd ix = vrcp(vsel(xx != 0.0, xx, vbc(1.0)));
                p *= ix; q *= ix; r *= ix;
            }
            vd s = vsqrtf(p * p + q * q + r * r);
            s = vsel(p < 0.0, -s, s);
            vl doit = in & (s != 0.0);
            if (k > 0) a[k][k - 1] = vsel(doit & mid, -s * xx, a[k][k - 1]);
            vd is = vrcp(vsel(doit, s, vbc(1.0)));
            p += s;
            vd ip = vrcp(vsel(doit, p, vbc(1.0)));
            vd X = vsel(doit, p * is, zero), Y = vsel(doit, q * is, zero), Z = vsel(doit, r * is, zero);
            q = vsel(doit, q * ip, zero);
            r = vsel(doit, r * ip, zero);
            for (int j = k; j <= jmax; j++) {
                vd pp = a[k][j] + q * a[k + 1][j];
                if (k + 2 < n) { pp += r * a[k + 2][j]; a[k + 2][j] -= pp * Z; }
                a[k + 1][j] -= pp * Y;
                a[k][j] -= pp * X;
            }
            int imax = k + 3 < jmax ? k + 3 : jmax;
            for (int i = kmin; i <= imax; i++) {
                vd pp = X * a[i][k] + Y * a[i][k + 1];
                if (k + 2 < n) { pp += Z * a[i][k + 2]; a[i][k + 2] -= pp * r; }
                a[i][k + 1] -= pp * q;
                a[i][k] -= pp;
            }
        }
    }
    /* lanes still active after the sweep budget: not converged */
    return vsel(nn >= 0.0, vbc(NAN), best);
}
"""

_VEC_QR2 = r"""
/* The lock-step QR of min_re_eig6_v on NP independent blocks of 8 matrices
   at once: every step is done for all NP blocks before the next, so that
   their (long, serial) dependency chains overlap in the out-of-order core. */
#define NP 2

static void min_re_eig6_np(const vd *const *Ms, vd *res)
{
    enum { n = 6 };
    vd a[NP][n][n];
    vd anorm[NP], nn[NP], t[NP], its[NP], best[NP];
    const vd zero = vbc(0.0);
    for (int b = 0; b < NP; b++) {
        for (int i = 0; i < n; i++)
            for (int j = 0; j < n; j++) a[b][i][j] = Ms[b][i * n + j];
        hess6(a[b]);
        anorm[b] = zero;
        for (int i = 0; i < n; i++)
            for (int j = (i > 0 ? i - 1 : 0); j < n; j++) anorm[b] += vabs(a[b][i][j]);
        nn[b] = vbc(n - 1); t[b] = zero; its[b] = zero; best[b] = vbc(INFINITY);
    }
    for (int iter = 0; iter < 40 * n; iter++) {
        int any = 0;
        for (int b = 0; b < NP; b++)
            for (int q = 0; q < W; q++) any |= nn[b][q] >= 0.0;
        if (!any) break;
        vd l[NP], x[NP], y[NP], w[NP];
        vl qr[NP];
        int anyqr = 0;
        for (int b = 0; b < NP; b++) {
            vl active = nn[b] >= 0.0;
            l[b] = zero;
            for (int i = 1; i < n; i++) {
                vd s = vabs(a[b][i - 1][i - 1]) + vabs(a[b][i][i]);
                s = vsel(s == 0.0, anorm[b], s);
                vl neg = ((vabs(a[b][i][i - 1]) + s) == s) & (vbc(i) <= nn[b]);
                a[b][i][i - 1] = vsel(neg, zero, a[b][i][i - 1]);
                l[b] = vsel(neg, vbc(i), l[b]);
            }
            x[b] = zero; y[b] = zero; w[b] = zero;
            for (int i = 0; i < n; i++) {
                vl m = nn[b] == (double)i;
                x[b] = vsel(m, a[b][i][i], x[b]);
                if (i > 0) {
                    y[b] = vsel(m, a[b][i - 1][i - 1], y[b]);
                    w[b] = vsel(m, a[b][i][i - 1] * a[b][i - 1][i], w[b]);
                }
            }
            vl one = active & (l[b] == nn[b]);
            vl two = active & (l[b] == nn[b] - 1.0);
            best[b] = vsel(one, vmin(best[b], x[b] + t[b]), best[b]);
            {
                vd p = 0.5 * (y[b] - x[b]), q = p * p + w[b], z = vsqrt(vabs(q)), xr = x[b] + t[b];
                vd z2 = p + vsel(p >= 0.0, z, -z);
                vl zn = z2 != 0.0;
                vd r1 = xr + z2, r2 = vsel(zn, xr - w[b] / vsel(zn, z2, vbc(1.0)), r1);
                vd ev = vsel(q >= 0.0, vmin(r1, r2), xr + p);
                best[b] = vsel(two, vmin(best[b], ev), best[b]);
            }
            nn[b] = vsel(one, nn[b] - 1.0, vsel(two, nn[b] - 2.0, nn[b]));
            its[b] = vsel(one | two, zero, its[b]);
            qr[b] = active & ~one & ~two;
            vl fail = qr[b] & (its[b] >= MAXITS);
            best[b] = vsel(fail, vbc(NAN), best[b]);
            nn[b] = vsel(fail, vbc(-1.0), nn[b]);
            qr[b] &= ~fail;
            for (int q = 0; q < W; q++) anyqr |= qr[b][q] != 0;
        }
        if (!anyqr) continue;
        int jmax = 0, kmin = n;
        for (int b = 0; b < NP; b++) {
            vl exc = qr[b] & ((its[b] == 10.0) | (its[b] == 20.0) | (its[b] == 40.0));
            for (int i = 0; i < n; i++) a[b][i][i] -= vsel(exc & (vbc(i) <= nn[b]), x[b], zero);
            t[b] += vsel(exc, x[b], zero);
            vd s = zero;
            for (int i = 2; i < n; i++)
                s = vsel(nn[b] == (double)i, vabs(a[b][i][i - 1]) + vabs(a[b][i - 1][i - 2]), s);
            x[b] = vsel(exc, 0.75 * s, x[b]);
            y[b] = vsel(exc, 0.75 * s, y[b]);
            w[b] = vsel(exc, -0.4375 * s * s, w[b]);
            its[b] += vsel(qr[b], vbc(1.0), zero);
            for (int i = 2; i < n; i++) {
                a[b][i][i - 2] = zero;
                if (i >= 3) a[b][i][i - 3] = zero;
            }
            for (int q = 0; q < W; q++)
                if (qr[b][q]) {
                    if ((int)nn[b][q] > jmax) jmax = (int)nn[b][q];
                    if ((int)l[b][q] < kmin) kmin = (int)l[b][q];
                }
        }
        for (int k = kmin; k < jmax; k++) {
            vd kk = vbc(k);
            for (int b = 0; b < NP; b++) {
                vl in = qr[b] & (kk >= l[b]) & (kk <= nn[b] - 1.0);
                vl start = in & (kk == l[b]);
                vl mid = in & (kk > l[b]);
                vl last = kk == nn[b] - 1.0;
                vd p, q, r, xx;
                {
                    vd z0 = a[b][k][k], rr = x[b] - z0, ss = y[b] - z0;
                    vd sub = vsel(start, a[b][k + 1][k], vbc(1.0));
                    vd ps = (rr * ss - w[b]) * vrcp(sub) + a[b][k][k + 1];
                    vd qs = a[b][k + 1][k + 1] - z0 - rr - ss;
                    vd rs = (k + 2 < n) ? a[b][k + 2][k + 1] : zero;
                    vd pm = zero, qm = zero, rm = zero;
                    if (k > 0) {
                        pm = a[b][k][k - 1];
                        qm = a[b][k + 1][k - 1];
                        rm = (k + 2 < n) ? vsel(last, zero, a[b][k + 2][k - 1]) : zero;
                    }
                    p = vsel(start, ps, pm);
                    q = vsel(start, qs, qm);
                    r = vsel(start, rs, rm);
                    xx = vabs(p) + vabs(q) + vabs(r);
                    vd ix = vrcp(vsel(xx != 0.0, xx, vbc(1.0)));
                    p *= ix; q *= ix; r *= ix;
                }
                vd s = vsqrtf(p * p + q * q + r * r);
                s = vsel(p < 0.0, -s, s);
                vl doit = in & (s != 0.0);
                if (k > 0) a[b][k][k - 1] = vsel(doit & mid, -s * xx, a[b][k][k - 1]);
                vd is = vrcp(vsel(doit, s, vbc(1.0)));
                p += s;
                vd ip = vrcp(vsel(doit, p, vbc(1.0)));
                vd X = vsel(doit, p * is, zero), Y = vsel(doit, q * is, zero), Z = vsel(doit, r * is, zero);
                q = vsel(doit, q * ip, zero);
                r = vsel(doit, r * ip, zero);
                for (int j = k; j <= jmax; j++) {
                    vd pp = a[b][k][j] + q * a[b][k + 1][j];
                    if (k + 2 < n) { pp += r * a[b][k + 2][j]; a[b][k + 2][j] -= pp * Z; }
                    a[b][k + 1][j] -= pp * Y;
                    a[b][k][j] -= pp * X;
                }
                int imax = k + 3 < jmax ? k + 3 : jmax;
                for (int i = kmin; i <= imax; i++) {
                    vd pp = X * a[b][i][k] + Y * a[b][i][k + 1];
                    if (k + 2 < n) { pp += Z * a[b][i][k + 2]; a[b][i][k + 2] -= pp * r; }
                    a[b][i][k + 1] -= pp * q;
                    a[b][i][k] -= pp;
                }
            }
        }
    }
    for (int b = 0; b < NP; b++) res[b] = vsel(nn[b] >= 0.0, vbc(NAN), best[b]);
}
"""

_BINOPS = {"OP_ADD": "+", "OP_SUB": "-", "OP_MUL": "*", "OP_DIV": "/"}
_UNOPS = {
    "OP_NEG": "-({a})", "OP_SQ": "({a})*({a})", "OP_INV": "1.0/({a})", "OP_SQRT": "vsqrt({a})",
    "OP_SIN": "vsin({a})", "OP_COS": "vcos({a})", "OP_TAN": "vtan({a})", "OP_EXP": "vexp({a})",
    "OP_LOG": "vlog({a})", "OP_FABS": "vfabs({a})", "OP_ASIN": "vasin({a})", "OP_ACOS": "vacos({a})",
    "OP_ATAN": "vatan({a})", "OP_TWICE": "2.0*({a})", "OP_ASSIGN": "({a})",
}
_BINFUN = {"OP_POW": "vpow({a},{b})", "OP_ATAN2": "vatan2({a},{b})", "OP_FMIN": "vmin({a},{b})", "OP_FMAX": "vmax({a},{b})"}


def _emit_model(F: ca.Function, recip: bool = False) -> tuple[str, int]:
    """C body computing every output of the SX Function ``F`` on lanes.

    Work variables are plain locals ``w<i>`` of type ``vd`` (8 points);
    outputs are stored row-major into ``out[k*36 + i*6 + j]``. Divisions by
    a constant become multiplications by its reciprocal (≤ 1 ulp).
    """
    if not F.is_a("SXFunction"):
        raise CodegenError("compiled backend needs an SX Function")
    nw = F.sz_w()
    lines = [f"    vd {', '.join(f'w{i}' for i in range(nw))};"]
    const: dict[int, float] = {}
    out_sp = [F.sparsity_out(k) for k in range(F.n_out())]
    for k in range(F.n_out()):
        if out_sp[k].size() != (6, 6):
            raise CodegenError(f"output {F.name_out(k)} is {out_sp[k].size()}, expected 6×6")
        if out_sp[k].nnz() != 36:
            for r in range(6):
                for c in range(6):
                    lines.append(f"    out[{k * 36 + r * 6 + c}] = vbc(0.0);")
    rowcol = []
    for k in range(F.n_out()):
        rows = out_sp[k].row()
        cols = out_sp[k].get_col()
        rowcol.append(list(zip(rows, cols)))
    for i in range(F.n_instructions()):
        op = _OPS[F.instruction_id(i)]
        ins = F.instruction_input(i)
        outs = F.instruction_output(i)
        if op == "OP_OUTPUT":
            k, nz = outs
            r, c = rowcol[k][nz]
            lines.append(f"    out[{k * 36 + r * 6 + c}] = w{ins[0]};")
            continue
        o = outs[0]
        if op == "OP_CONST":
            val = float(F.instruction_constant(i))
            const[o] = val
            lines.append(f"    w{o} = vbc({val!r});")
            continue
        if op == "OP_INPUT":
            lines.append(f"    w{o} = in[{ins[1]}];")
        elif op in _BINOPS:
            a, b = ins
            if recip and op == "OP_DIV" and b in const and const[b] != 0.0 and np.isfinite(1.0 / const[b]):
                lines.append(f"    w{o} = w{a} * {1.0 / const[b]!r};")
            else:
                lines.append(f"    w{o} = w{a} {_BINOPS[op]} w{b};")
        elif op in _UNOPS:
            lines.append(f"    w{o} = {_UNOPS[op].format(a=f'w{ins[0]}')};")
        elif op in _BINFUN:
            lines.append(f"    w{o} = {_BINFUN[op].format(a=f'w{ins[0]}', b=f'w{ins[1]}')};")
        else:
            raise CodegenError(f"operation {op} is not supported by the compiled backend")
        const.pop(o, None)
    return "\n".join(lines), F.n_out()


def generate_source(F: ca.Function, recip: bool = False, model_fast_math: bool = False) -> str:
    """The complete C source of the margins library for Function ``F``.

    Exported symbol::

        int taskfn_margins(const double *theta, long n, double *lmin,
                           double *minre, double *Mout, int nthreads)

    ``theta`` is ``(n, dim)`` row-major; ``lmin``/``minre`` are ``(n, K)``;
    ``Mout`` (may be NULL) is ``(n, K, 6, 6)``. Returns the number of points
    whose QR iteration did not converge (their ``minre`` is NaN).

    ``model_fast_math``: compile the model function (never the eigenvalue
    routines, which rely on IEEE NaN/∞ semantics) with GCC's ``fast-math``
    (reassociation, reciprocals); only for a well-conditioned formula
    (:func:`residual_function`).
    """
    body, K = _emit_model(F, recip)
    d = F.nnz_in(0)
    eig = _LMIN % {"rtol": BISECT_RTOL} + _VEC_QR + _VEC_QR2
    # FMA contraction is allowed in the eigenvalue routines (not in the model)
    eig = re.sub(r"^static ", 'static __attribute__((optimize("fp-contract=fast"))) ', eig, flags=re.M)
    src = _PRELUDE + eig
    src += f"""
enum {{ DIM = {d}, K = {K} }};

static {'__attribute__((optimize("fast-math"))) ' if model_fast_math else ''}void model(const vd *in, vd *out)
{{
{body}
}}

int taskfn_dim(void) {{ return DIM; }}
int taskfn_nout(void) {{ return K; }}

int taskfn_eig(const double *M, long n, double *lmin, double *minre, int vector)
{{
    for (long i = 0; i < n; i++) {{
        vd Mv[36];
        for (int q = 0; q < 36; q++) Mv[q] = vbc(M[i * 36 + q]);
        vd lr[1];
        lmin_sym6_k(Mv, 1, lr);
        lmin[i] = lr[0][0];
        minre[i] = vector ? min_re_eig6_v(Mv)[0] : min_re_eig6(M + i * 36);
    }}
    return 0;
}}

int taskfn_margins(const double *theta, long n, double *lmin, double *minre, double *Mout, int nthreads, int what)
{{
    long nblk = (n + W - 1) / W;
    long bad = 0;
#ifdef _OPENMP
    if (nthreads > 0) omp_set_num_threads(nthreads);
#endif
    long npair = (nblk + NP - 1) / NP;
#ifdef _OPENMP
#pragma omp parallel for schedule(dynamic, 8) reduction(+:bad)
#endif
    for (long g = 0; g < npair; g++) {{
        vd out[NP][K * 36];
        vd lm[NP][K], mr[NP][K];
        long b0 = g * NP;
        int nb = nblk - b0 < NP ? (int)(nblk - b0) : NP;
        for (int b = 0; b < NP; b++) {{
            long i0 = (b0 + (b < nb ? b : 0)) * W;
            int cnt = (n - i0) < W ? (int)(n - i0) : W;
            vd in[DIM > 0 ? DIM : 1];
            for (int j = 0; j < DIM; j++)
                for (int l = 0; l < W; l++)
                    in[j][l] = theta[(i0 + (l < cnt ? l : cnt - 1)) * DIM + j];
            model(in, out[b]);
            for (int k0 = 0; k0 < K; k0 += 8)
                if (what & 1) lmin_sym6_k(out[b] + 36 * k0, K - k0 < 8 ? K - k0 : 8, lm[b] + k0);
                else for (int k = k0; k < K && k < k0 + 8; k++) lm[b][k] = vbc(NAN);
        }}
        for (int k = 0; k < K; k++) {{
            if ((what & 2) && !(what & 4)) {{
                const vd *Ms[NP];
                vd r[NP];
                for (int b = 0; b < NP; b++) Ms[b] = out[b] + k * 36;
                min_re_eig6_np(Ms, r);
                for (int b = 0; b < NP; b++) mr[b][k] = r[b];
            }} else
                for (int b = 0; b < NP; b++) mr[b][k] = vbc(NAN);
        }}
        for (int b = 0; b < nb; b++) {{
            long i0 = (b0 + b) * W;
            int cnt = (n - i0) < W ? (int)(n - i0) : W;
            for (int k = 0; k < K; k++)
                for (int l = 0; l < cnt; l++) {{
                    double Ml[36];
                    if (Mout || (what & 4))   /* one point's matrix, only when needed */
                        for (int q = 0; q < 36; q++) Ml[q] = out[b][k * 36 + q][l];
                    double v = (what & 2) ? ((what & 4) ? min_re_eig6(Ml) : mr[b][k][l]) : NAN;
                    if ((what & 2) && v != v) bad++;
                    lmin[(i0 + l) * K + k] = lm[b][k][l];
                    minre[(i0 + l) * K + k] = v;
                    if (Mout)
                        for (int q = 0; q < 36; q++) Mout[((i0 + l) * K + k) * 36 + q] = Ml[q];
                }}
        }}
    }}
    return (int)bad;
}}
"""
    return src


# ---------------------------------------------------------------------------
# compile, cache, load
# ---------------------------------------------------------------------------

def _cc_version(cc: str) -> str:
    try:
        return subprocess.run([cc, "--version"], capture_output=True, text=True, timeout=30).stdout.splitlines()[0]
    except Exception:  # pragma: no cover - exotic compilers
        return cc


def _try_compile(cc: str, src_path: Path, out_path: Path, flags: list[str]) -> tuple[bool, str]:
    cmd = [cc, *flags, str(src_path), "-o", str(out_path), "-lm"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    return proc.returncode == 0, proc.stderr


@dataclass
class CompiledMargins:
    """A loaded margins library for one model (see :func:`compile_margins`).

    Attributes
    ----------
    path : Path
        The shared library.
    names : list of str
        Output names, in order (``system.output_names``).
    dim : int
        Length of θ.
    flags : tuple of str
    """

    path: Path
    names: list[str]
    dim: int
    flags: tuple[str, ...]

    def __post_init__(self):
        self._lib = ctypes.CDLL(str(self.path))
        f = self._lib.taskfn_margins
        f.restype = ctypes.c_int
        dp = ctypes.POINTER(ctypes.c_double)
        f.argtypes = [dp, ctypes.c_long, dp, dp, dp, ctypes.c_int, ctypes.c_int]
        self._f = f
        g = self._lib.taskfn_eig
        g.restype = ctypes.c_int
        g.argtypes = [dp, ctypes.c_long, dp, dp, ctypes.c_int]
        self._g = g
        if self._lib.taskfn_dim() != self.dim or self._lib.taskfn_nout() != len(self.names):
            raise CodegenError(f"{self.path}: library does not match the model")

    def eig(self, Ms: np.ndarray, vector: bool = True):
        """The compiled eigenvalue quantities of given matrices ``(N, 6, 6)`` → (lmin, minre).

        ``vector``: the lane (8 points) QR, else the one-point QR.
        """
        M = np.ascontiguousarray(np.asarray(Ms, float).reshape(-1, 6, 6))
        lmin = np.empty(M.shape[0])
        minre = np.empty(M.shape[0])
        dp = ctypes.POINTER(ctypes.c_double)
        self._g(M.ctypes.data_as(dp), M.shape[0], lmin.ctypes.data_as(dp), minre.ctypes.data_as(dp), int(vector))
        return lmin, minre

    def evaluate(self, thetas: np.ndarray, threads: int = 0, matrices: bool = False, what: int = 3):
        """Margins at many points.

        Parameters
        ----------
        thetas : (N, dim) array, file units
        threads : int
            OpenMP threads (0: the OpenMP default, i.e. all cores).
        matrices : bool
            Also return the matrices ``(N, K, 6, 6)``.

        Returns
        -------
        lmin, minre : (N, K) arrays (K = len(names))
            λ_min(sym M) and min Re eig(M) per point and output.
        Ms : (N, K, 6, 6), only if ``matrices``.
        """
        th = np.ascontiguousarray(np.atleast_2d(thetas), dtype=float)
        if th.ndim != 2 or th.shape[1] != self.dim:
            raise TaskfnError(f"thetas must be (N, {self.dim}), got {th.shape}")
        N = th.shape[0]
        K = len(self.names)
        lmin = np.empty((N, K))
        minre = np.empty((N, K))
        Ms = np.empty((N, K, 6, 6)) if matrices else None
        if N:
            dp = ctypes.POINTER(ctypes.c_double)
            self._f(th.ctypes.data_as(dp), N, lmin.ctypes.data_as(dp), minre.ctypes.data_as(dp),
                    Ms.ctypes.data_as(dp) if matrices else None, int(threads), int(what))
        return (lmin, minre, Ms) if matrices else (lmin, minre)


def compile_margins(system, flags: tuple[str, ...] | None = None, cache: Path | None = None,
                    cc: str | None = None, cse: bool = False, recip: bool = False,
                    mvec: bool = False, model: str = "reference", model_fast_math: bool = False) -> CompiledMargins | None:
    """Generate, compile (or reuse from the cache) and load the margins library.

    Parameters
    ----------
    system : toolkit.system.System
    flags : tuple of str, optional
        Compiler flags (default :data:`DEFAULT_FLAGS`).
    cache : Path, optional
        Cache directory (default :func:`cache_dir`).
    cc : str, optional
        Compiler (default :func:`find_compiler`).
    cse, recip, mvec : bool
        Optional rewrites: common-subexpression elimination (``casadi.cse``),
        division by a constant as multiplication by its reciprocal, and
        libmvec's 8-lane ``sin``/``cos``. The default (all off, and
        ``-ffp-contract=off``) performs exactly the arithmetic of the CasADi
        virtual machine, so ``M`` agrees with :meth:`System.evaluate` to the
        last bit. Any rewrite changes rounding; the model amplifies rounding
        about 10⁵-fold (its normal equations), measured on the default
        system: ``M`` then differs by ~7e-11 and min Re eig by up to ~4e-9
        (see ``docs/sweeps.md``).
    model : {"reference", "residual"}
        ``"reference"``: ``system.function`` itself; ``"residual"``: the
        algebraically identical, better-conditioned :func:`residual_function`.
    model_fast_math : bool
        Compile the model (not the eigenvalue code) with ``fast-math``.

    Returns
    -------
    CompiledMargins, or None when no C compiler is available.
    """
    cc = cc or find_compiler()
    if cc is None:
        return None
    flags = tuple(flags or DEFAULT_FLAGS)
    if model not in ("reference", "residual"):
        raise CodegenError(f"model must be 'reference' or 'residual', got {model!r}")
    F = system.function if model == "reference" else residual_function(system)
    F = cse_function(F) if cse else F
    src = generate_source(F, recip, model_fast_math)
    key = hashlib.sha256("\n".join([GENERATOR_VERSION, src, _cc_version(cc), " ".join(flags), f"mvec={mvec}"]).encode()).hexdigest()[:24]
    d = Path(cache or cache_dir())
    d.mkdir(parents=True, exist_ok=True)
    lib = d / f"taskfn_margins_{key}.so"
    if not lib.exists():
        with tempfile.TemporaryDirectory(dir=d) as tmp:
            tmpd = Path(tmp)
            (tmpd / "m.c").write_text(src)
            out = tmpd / "m.so"
            ok = False
            if mvec:
                ok, err = _try_compile(cc, tmpd / "m.c", out, [*flags, "-DTASKFN_MVEC", "-lmvec"])
            if not ok:
                ok, err = _try_compile(cc, tmpd / "m.c", out, list(flags))
            if not ok:
                raise CodegenError(f"compiling the margins library failed: {err.strip().splitlines()[-1] if err.strip() else 'no message'}")
            os.replace(out, lib)
    return CompiledMargins(lib, list(system.output_names), system.box.dim, flags)


def cse_function(F: ca.Function) -> ca.Function:
    """``F`` with common subexpressions eliminated (``casadi.cse``), same I/O names."""
    x = ca.SX.sym(F.name_in(0), F.sparsity_in(0))
    outs = ca.cse(F.call([x]))
    return ca.Function(F.name() + "_cse", [x], outs, [F.name_in(0)], [F.name_out(k) for k in range(F.n_out())])


#: compiled variants: ``fast`` (the ``compiled`` backend) and ``exact`` (``compiled-exact``)
VARIANTS: dict[str, dict] = {
    "fast": {"model": "residual", "flags": FAST_FLAGS, "cse": True, "mvec": True, "model_fast_math": True},
    "exact": {"model": "reference", "flags": DEFAULT_FLAGS, "cse": False, "mvec": False},
}


def compile_variant(system, variant: str = "fast", cache: Path | None = None, cc: str | None = None) -> CompiledMargins | None:
    """:func:`compile_margins` with the options of a named variant (:data:`VARIANTS`).

    ``"fast"``: :func:`residual_function` with CSE, FMA contraction
    (``-ffp-contract=fast``), libmvec ``sin``/``cos`` and GCC ``fast-math``
    in the model function (reassociation, reciprocals); its ``M`` is closer
    to an SVD-based evaluation than the reference's own (docs/sweeps.md).
    ``"exact"``: ``system.function`` with exactly the CasADi virtual
    machine's arithmetic (``M`` bit for bit equal to :meth:`System.evaluate`).
    """
    if variant not in VARIANTS:
        raise CodegenError(f"variant must be one of {', '.join(VARIANTS)}, got {variant!r}")
    return compile_margins(system, cache=cache, cc=cc, **VARIANTS[variant])


def residual_function(system) -> ca.Function:
    """``system.function`` rewritten so that rounding is amplified less.

    For a camera (eq. 15/17) ``M = Ŵ⁻¹ L̂⁺ (D_A L) W``; with ``L̂`` of full
    column rank ``L̂⁺ L̂ = I``, so exactly

        ``M = Ŵ⁻¹ (I + L̂⁺ Δ) W``,  ``Δ = D_A L − L̂``,

    i.e. the normal equations ``(L̂ᵀL̂) X = L̂ᵀ Δ`` are solved for the small
    correction ``X = L̂⁺Δ`` (zero at θ = 0) instead of for ``L̂⁺ D_A L ≈ I``.
    The rounding of the normal equations, ``cond(L̂)²·ε`` relative to the
    solution, is then relative to ``‖X‖`` instead of ``‖I‖``, and ``Ŵ⁻¹`` is
    applied to ``I + X`` before ``W``. Matrices ``L̂``, ``D_A L`` and ``W``
    come from :meth:`CameraSubsystem.matrices` (the model is not restated);
    force sensors (eq. 26) and combinations (eq. 14) are those of
    :meth:`System.matrices`. Same inputs, outputs and names as
    ``system.function``.
    """
    from . import backend as bk
    from .combination import closed_loop_matrix
    from .geometry import inv_transform, twist_transform

    theta = ca.SX.sym("theta", system.box.dim)
    errs = system.split(theta)
    Ms = {}
    for n, c in system.cameras.items():
        m = c.matrices(errs[n])
        Lh = m["L_hat"]
        X = bk.pinv_apply(Lh, m["L_true"] - Lh)
        W_hat_inv = ca.DM(np.asarray(twist_transform(inv_transform(c.eTc)), float))
        Ms[n] = ca.mtimes(W_hat_inv, ca.mtimes(ca.SX.eye(6) + X, m["W"]))
    for n, f in system.force_sensors.items():
        Ms[n] = f.M(errs[n])
    for cname, w in system.combinations.items():
        Ms[cname] = closed_loop_matrix([w[k] for k in w], [Ms[k] for k in w])
    names = system.output_names
    outs = [ca.SX(Ms[n]) for n in names]
    return ca.Function("taskfn_M_residual", [theta], outs, ["theta"], [f"M_{n}" for n in names])
