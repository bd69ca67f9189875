"""Compiled margins: C generated from the model, vectorised across points.

The model's named CasADi Function (``System.function``: θ → M_<name>…) is
translated, instruction by instruction, into C in which every work variable
is a vector of :data:`LANES` points (GCC vector extensions: one AVX-512
register holds 8 doubles), so one instruction advances 8 calibration errors
at once. The eigenvalue quantities are computed in the same library:

* ``lambda_min_sym`` = λ_min((M + Mᵀ)/2) (eq. 13, 17, 27): Householder
  tridiagonalisation ``T``, then Laguerre's method on ``det(T − xI)`` from
  the Gershgorin lower bound (monotone and cubically convergent for a
  polynomial with real roots; Sturm bisection for a lane that does not
  converge);
* ``min_real_eig`` = min Re eig(M) (eq. 12): ``A = (M − L·I)/s`` with
  ``L = λ_min(sym M)`` (every eigenvalue of ``M`` has real part ≥ ``L``,
  the field of values), its Hessenberg form and characteristic polynomial
  (Hessenberg recurrence), roots by Laguerre's method (started near the
  nearest root) with forward deflation, stopped as soon as a Routh–Hurwitz
  test certifies that no root lies left of the smallest real part found
  minus ``1e-12·s`` and some root lies left of it plus ``1e-12·s``.
  Lanes the test cannot certify (repeated or clustered eigenvalues, where
  polynomial roots are ill-conditioned) are computed by the Francis
  double-shift QR iteration (EISPACK ``hqr``) on ``M``, 8 lanes per vector;
* an output whose ``M`` is rank 1 by construction (a force sensor with a
  point contact, eq. 25–26) takes the closed forms ``min Re eig =
  min(tr M, 0)`` and ``λ_min = (tr M − ‖M‖_F)/2`` (:func:`rank_one_outputs`).

``evaluate(..., what=3 | 8)`` computes min Re eig of every output by the
lane QR instead (the previous algorithm), a reference for tests and
benchmarks.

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
>>> from toolkit.spec.system_file import load_system
>>> from toolkit.native.codegen import compile_margins
>>> lib = compile_margins(load_system())          # doctest: +SKIP
>>> lmin, minre = lib.evaluate(thetas)             # doctest: +SKIP
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import re
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from toolkit.errors import TaskfnError

#: points per vector (8 doubles = one AVX-512 register)
LANES = 8
#: default compiler flags (no -ffast-math: results must agree with LAPACK to 1e-9)
DEFAULT_FLAGS = ("-O3", "-march=native", "-fopenmp", "-fPIC", "-shared", "-fno-math-errno", "-ffp-contract=off", "-Wno-psabi")
#: flags of the ``fast`` variant: FMA contraction allowed (see :func:`compile_margins`)
FAST_FLAGS = ("-O3", "-march=native", "-fopenmp", "-fPIC", "-shared", "-fno-math-errno", "-ffp-contract=fast",
              "-fno-trapping-math", "-fno-signed-zeros", "-Wno-psabi")
#: version of the generator (part of the cache key)
GENERATOR_VERSION = "20"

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
/* ~2^-28 relative: for iteration steps only, whose precision does not
   limit the result's (the root is where p vanishes, evaluated exactly) */
static inline vd vrcp1(vd x) {
    vd r = (vd)_mm512_rcp14_pd((__m512d)x);
    return r + r * (1.0 - x * r);
}
static inline vd vsqrt1(vd x) {
    vd r = (vd)_mm512_rsqrt14_pd((__m512d)x);
    r = r * (1.5 - 0.5 * x * r * r);
    return vsel(x > 0.0, x * r, vbc(0.0));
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
static inline vd vrcp1(vd x) { return 1.0 / x; }
static inline vd vsqrt1(vd x) { return vsqrt(x); }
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

/* any lane of a mask set */
static inline int anyl(vl m) { int a = 0; for (int l = 0; l < W; l++) a |= m[l] != 0; return a; }
#define LM_MAXIT 40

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
/* lambda_min of sym M = (M + M^T)/2 (eq. 13/17) for LMK matrices of 8 lanes
   at once: Householder tridiagonalisation T of all of them interleaved, then
   Laguerre's method on det(T - xI) (lmin_sym6_k), every step done for all
   matrices so that their dependency chains overlap in the pipeline. */
static void tri6_k(const vd *const *Ms, int nk, vd d[][6], vd e2[][6], vd *lo_, vd *hi_, vd *scale_)
{
    enum { n = 6, KX = 8 };
    /* upper triangle of sym M = (M + M^T)/2 (a[i][j], j >= i), nk matrices interleaved */
    vd a[n][n][KX];
    #pragma GCC unroll 8
    for (int i = 0; i < n; i++)
        #pragma GCC unroll 8
        for (int j = i; j < n; j++)
            #pragma GCC unroll 8
            for (int m = 0; m < LMK; m++) a[i][j][m] = 0.5 * (Ms[m][i * n + j] + Ms[m][j * n + i]);
    vd e[n][KX];
#define AU(i, j) a[(i) < (j) ? (i) : (j)][(i) < (j) ? (j) : (i)]
    #pragma GCC unroll 8
    for (int k = 0; k < n - 2; k++) {
        vd v[n][KX], p[n][KX], beta[KX];
        #pragma GCC unroll 8
        for (int m = 0; m < LMK; m++) {
            vd sig = vbc(0.0);
            #pragma GCC unroll 8
            for (int i = k + 2; i < n; i++) sig += AU(k, i)[m] * AU(k, i)[m];
            vd x0 = AU(k, k + 1)[m];
            vd nrm = vsqrtf(x0 * x0 + sig);
            vd alpha = vsel(x0 >= 0.0, -nrm, nrm);
            v[k + 1][m] = x0 - alpha;
            #pragma GCC unroll 8
            for (int i = k + 2; i < n; i++) v[i][m] = AU(k, i)[m];
            vd vtv = v[k + 1][m] * v[k + 1][m] + sig;
            vl ok = vtv > 0.0;
            beta[m] = vsel(ok, 2.0 * vrcp(vsel(ok, vtv, vbc(1.0))), vbc(0.0));
            e[k][m] = vsel(ok, alpha, x0);
        }
        #pragma GCC unroll 8
        for (int i = k + 1; i < n; i++)
            #pragma GCC unroll 8
            for (int m = 0; m < LMK; m++) {
                vd s = vbc(0.0);
                #pragma GCC unroll 8
                for (int j = k + 1; j < n; j++) s += AU(i, j)[m] * v[j][m];
                p[i][m] = beta[m] * s;
            }
        #pragma GCC unroll 8
        for (int m = 0; m < LMK; m++) {
            vd K = vbc(0.0);
            #pragma GCC unroll 8
            for (int i = k + 1; i < n; i++) K += p[i][m] * v[i][m];
            K = 0.5 * beta[m] * K;
            #pragma GCC unroll 8
            for (int i = k + 1; i < n; i++) p[i][m] -= K * v[i][m];
        }
        #pragma GCC unroll 8
        for (int i = k + 1; i < n; i++)
            #pragma GCC unroll 8
            for (int j = i; j < n; j++)
                #pragma GCC unroll 8
                for (int m = 0; m < LMK; m++) a[i][j][m] = (a[i][j][m] - v[i][m] * p[j][m]) - p[i][m] * v[j][m];
    }
#undef AU
    #pragma GCC unroll 8
    for (int m = 0; m < LMK; m++) {
        e[n - 2][m] = a[n - 2][n - 1][m];
        #pragma GCC unroll 8
        for (int i = 0; i < n; i++) d[m][i] = a[i][i][m];
        vd lo = vbc(INFINITY), hi = vbc(-INFINITY);
        #pragma GCC unroll 8
        for (int i = 0; i < n; i++) {
            vd r = vbc(0.0);
            if (i > 0) r += vabs(e[i - 1][m]);
            if (i < n - 1) r += vabs(e[i][m]);
            lo = vmin(lo, d[m][i] - r);
            hi = vmax(hi, d[m][i] + r);
        }
        vd scale = vmax(vabs(lo), vabs(hi));
        vl nz = scale > 0.0;
        vd inv = vsel(nz, vrcp(vsel(nz, scale, vbc(1.0))), vbc(1.0));
        #pragma GCC unroll 8
        for (int i = 0; i < n; i++) d[m][i] *= inv;
        #pragma GCC unroll 8
        for (int i = 0; i < n - 1; i++) e2[m][i] = (e[i][m] * inv) * (e[i][m] * inv);
        e2[m][n - 1] = vbc(0.0);
        lo_[m] = lo * inv; hi_[m] = hi * inv; scale_[m] = scale;
    }
}

/* start (may be NULL): known lower bounds of lambda_min (e.g. Weyl's for a
   combination, sum kappa_i lambda_min(sym M_i)); the iteration starts from
   the larger of it (less 1e-12 of the scale, for rounding) and Gershgorin's */
static void lmin_sym6_k(const vd *const *Ms, int nk, const vd *start, vd *res)
{
    enum { n = 6, KX = 8 };
    vd d[KX][n], e2[KX][n], lo[KX], hi[KX], scale[KX];
    tri6_k(Ms, LMK, d, e2, lo, hi, scale);
    #pragma GCC unroll 8
    for (int m = 0; m < LMK; m++) {
        /* lambda_min <= min_i T_ii (a Rayleigh quotient): a tighter upper end */
        #pragma GCC unroll 8
        for (int i = 0; i < n; i++) hi[m] = vmin(hi[m], d[m][i]);
        lo[m] = vmin(lo[m], hi[m]);
    }
    /* Laguerre's method on f(x) = det(T - xI) from the Gershgorin lower
       bound: for a polynomial with real roots it increases monotonically to
       the smallest root, cubically for a simple one. f, f', f'' by the
       three-term recurrence; f <= 0 means the root is reached (or passed
       by rounding). The step is computed to ~2^-28: a step that passes the
       root by that fraction of itself is the last one, and the last steps of
       a cubically converging iteration are tiny (a root reached in one long
       step needs T = cI, where the Gershgorin bound is already the root). */
    vd x[KX];
    vl done[KX];
    const vd zero = vbc(0.0), one = vbc(1.0);
    #pragma GCC unroll 8
    for (int m = 0; m < LMK; m++) {
        x[m] = lo[m];
        if (start) {
            vl nz = scale[m] > 0.0;
            vd st = start[m] * vrcp(vsel(nz, scale[m], one)) - 1e-12;
            x[m] = vsel(nz & (st > lo[m]), vmin(st, hi[m]), lo[m]);   /* a NaN start is not used */
        }
        done[m] = ~(scale[m] > 0.0) | ~(x[m] == x[m]);
    }
    for (int it = 0; it < LM_MAXIT; it++) {
        /* every matrix steps until all have converged, each statement for
           all LMK before the next, so that their dependency chains overlap */
        vl alive = done[0] & ~done[0];
        #pragma GCC unroll 8
        for (int m = 0; m < LMK; m++) alive |= ~done[m];
        if (!anyl(alive)) break;
        vd p0[KX], p1[KX], q0[KX], q1[KX], r0[KX], r1[KX];
        #pragma GCC unroll 8
        for (int m = 0; m < LMK; m++) { p0[m] = one; p1[m] = d[m][0] - x[m]; q0[m] = zero; q1[m] = -one; r0[m] = zero; r1[m] = zero; }
        #pragma GCC unroll 8
        for (int i = 1; i < n; i++)
            #pragma GCC unroll 8
            for (int m = 0; m < LMK; m++) {
                vd t = d[m][i] - x[m], e = e2[m][i - 1];
                vd p2 = t * p1[m] - e * p0[m];
                vd q2 = t * q1[m] - p1[m] - e * q0[m];
                vd r2 = t * r1[m] - 2.0 * q1[m] - e * r0[m];
                p0[m] = p1[m]; p1[m] = p2; q0[m] = q1[m]; q1[m] = q2; r0[m] = r1[m]; r1[m] = r2;
            }
        vd G[KX], rad[KX], sq[KX];
        vl pz[KX];
        #pragma GCC unroll 8
        for (int m = 0; m < LMK; m++) {
            pz[m] = ~(p1[m] > 0.0);
            vd ip = vrcp1(vsel(pz[m], one, p1[m]));
            G[m] = q1[m] * ip;
            vd H = G[m] * G[m] - r1[m] * ip;
            rad[m] = vmax(5.0 * (6.0 * H - G[m] * G[m]), zero);
        }
        #pragma GCC unroll 8
        for (int m = 0; m < LMK; m++) sq[m] = vsqrt1(rad[m]);
        #pragma GCC unroll 8
        for (int m = 0; m < LMK; m++) {
            vd den = G[m] - sq[m];          /* G < 0 left of every root */
            vl dz = ~(den < 0.0);
            vd step = -6.0 * vrcp1(vsel(dz, vbc(-1.0), den));
            vl live = ~done[m] & ~pz[m] & ~dz;
            vd xn = vmin(x[m] + vsel(live, step, zero), hi[m]);
            done[m] |= pz[m] | dz | (vabs(xn - x[m]) <= 1e-15);   /* T is scaled to norm <= 1 */
            x[m] = xn;
        }
    }
    #pragma GCC unroll 8
    for (int m = 0; m < LMK; m++) {
        if (anyl(~done[m])) {   /* not converged (never seen): bisection in those lanes */
            vd a_ = lo[m], b_ = hi[m];
            for (int it = 0; it < 64; it++) {
                vd xm = 0.5 * (a_ + b_);
                vd pm2 = one, pm1 = d[m][0] - xm;
                vl pd = pm1 > 0.0;
                #pragma GCC unroll 8
                for (int i = 1; i < n; i++) { vd pk = (d[m][i] - xm) * pm1 - e2[m][i - 1] * pm2; pd &= pk > 0.0; pm2 = pm1; pm1 = pk; }
                a_ = vsel(pd, xm, a_); b_ = vsel(pd, b_, xm);
            }
            x[m] = vsel(done[m], x[m], 0.5 * (a_ + b_));
        }
        res[m] = x[m] * scale[m];
    }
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

_VEC_CP = r"""
/* min Re eig of nk general 6x6 matrices at once (nk <= 8 matrices, 8 lanes
   each), from the characteristic polynomial: A = (M - L I)/s with L =
   lambda_min(sym M) <= min Re eig (field of values), so every root of
   det(zI - A) has Re z >= 0 and they are O(1); Householder Hessenberg
   form of A, its characteristic polynomial by the Hessenberg recurrence,
   roots by Laguerre's method (starts: cp_start) with forward deflation
   (linear for a real root, quadratic for a complex pair; each lane has its
   own degree), min Re. The result is certified by Routh-Hurwitz tests on
   p(alpha - s): no root left of best - CP_TAU, some root left of best +
   CP_TAU. minre_cp_a does the first search of a call's matrices (their
   iterations interleaved, capped at CP_K1); the lanes it leaves go to a
   pool (cp_pool) that cp_flush finishes in passes over full vectors. Lanes
   that do not converge or fail the test are recomputed by the QR
   iteration (min_re_eig6_v on packed lanes, or min_re_eig6 for one or
   two). */
#define CP_MAXIT 8      /* Laguerre iterations per stage */
#define CP_TOLL 1e-5    /* last Laguerre step (relative): cubic, so the error after it is ~1e-15 */
#define CP_TOLN 1e-7    /* last Newton step: quadratic, error after it ~1e-14 (the certificate checks) */
#define CP_NEAR 1e-2    /* switch to Newton when every live lane's step is below this (relative) */
#define CP_TINY 1e-13   /* |M - L I| below this (relative to 1 + |L|): min Re eig = L */
#define CP_TAU 1e-12    /* certificate tolerance, units of s */
#define CP_K1 6         /* iterations of the first search in the block pass (the slower lanes go on in the pool) */
#define CP_G 4          /* pool vectors whose searches are interleaved */
#define CP_KX (CPK > CP_G ? CPK : CP_G)
#define CP_PV (4 * CP_KX)   /* pool capacity, vectors */
long taskfn_cp_fallbacks_ = 0;
#ifdef TASKFN_CP_STATS
long taskfn_cp_stats_[12];   /* matrices, lock-step iterations, lane iterations, stages */
long taskfn_cp_stat(int i) { return taskfn_cp_stats_[i]; }
#define CP_STAT(i, x) __atomic_fetch_add(&taskfn_cp_stats_[i], (x), __ATOMIC_RELAXED)
#else
#define CP_STAT(i, x) ((void)0)
#endif
#ifdef TASKFN_CP_TIMERS
#include <x86intrin.h>
unsigned long long cp_t_[8];
#define CP_T0() unsigned long long cp_t0_ = __rdtsc()
#define CP_T(i) do { unsigned long long t_ = __rdtsc(); cp_t_[i] += t_ - cp_t0_; cp_t0_ = t_; } while (0)
#else
#define CP_T0() ((void)0)
#define CP_T(i) ((void)0)
#endif

/* hess6 for nk matrices at once, every step done for all nk before the
   next, so that their dependency chains overlap */
static void hess6_k(vd a[][6][6], int nk)
{
    /* A <- P A P with P = I - beta v v^T applied as one rank-2 update,
       a_ij -= v_i r'_j + w_i v_j (r = beta v^T A, w = beta A v,
       r' = r - (beta v^T w) v), each element written once per step; the
       zeros below the subdiagonal are not stored (only the Hessenberg part
       is read afterwards) */
    enum { n = 6, KX = 8 };
    #pragma GCC unroll 8
    for (int k = 0; k < n - 2; k++) {
        vd v[KX][n], beta[KX], alpha[KX], x0s[KX];
        vl oks[KX];
        #pragma GCC unroll 8
        for (int m = 0; m < CPK; m++) {
            vd sig = vbc(0.0);
            #pragma GCC unroll 8
            for (int i = k + 2; i < n; i++) sig += a[m][i][k] * a[m][i][k];
            vl ok = sig > 0.0;
            vd x0 = a[m][k + 1][k];
            vd nrm = vsqrtf(x0 * x0 + sig);
            vd al = vsel(x0 >= 0.0, -nrm, nrm);
            v[m][k + 1] = x0 - al;
            #pragma GCC unroll 8
            for (int i = k + 2; i < n; i++) v[m][i] = a[m][i][k];
            vd vtv = v[m][k + 1] * v[m][k + 1] + sig;
            beta[m] = vsel(ok, 2.0 * vrcp(vsel(ok, vtv, vbc(1.0))), vbc(0.0));
            alpha[m] = al; x0s[m] = x0; oks[m] = ok;
        }
        #pragma GCC unroll 8
        for (int m = 0; m < CPK; m++) {
            vd r[n], w[n], g = vbc(0.0);
            #pragma GCC unroll 8
            for (int j = k + 1; j < n; j++) {
                vd t = vbc(0.0);
                #pragma GCC unroll 8
                for (int i = k + 1; i < n; i++) t += v[m][i] * a[m][i][j];
                r[j] = beta[m] * t;
            }
            #pragma GCC unroll 8
            for (int i = 0; i < n; i++) {
                vd t = vbc(0.0);
                #pragma GCC unroll 8
                for (int j = k + 1; j < n; j++) t += a[m][i][j] * v[m][j];
                w[i] = beta[m] * t;
            }
            #pragma GCC unroll 8
            for (int i = k + 1; i < n; i++) g += v[m][i] * w[i];
            g *= beta[m];
            #pragma GCC unroll 8
            for (int j = k + 1; j < n; j++) r[j] -= g * v[m][j];
            #pragma GCC unroll 8
            for (int i = 0; i <= k; i++)
                #pragma GCC unroll 8
                for (int j = k + 1; j < n; j++) a[m][i][j] -= w[i] * v[m][j];
            #pragma GCC unroll 8
            for (int i = k + 1; i < n; i++)
                #pragma GCC unroll 8
                for (int j = k + 1; j < n; j++) a[m][i][j] = (a[m][i][j] - v[m][i] * r[j]) - w[i] * v[m][j];   /* two fused multiply-subtracts */
            a[m][k + 1][k] = vsel(oks[m], alpha[m], x0s[m]);
        }
    }
}


/* charpoly6 for nk matrices, interleaved */
static void charpoly6_k(vd a[][6][6], vd c[][7], int nk)
{
    enum { KX = 8 };
    vd P[7][7][KX];
    #pragma GCC unroll 8
    for (int m = 0; m < CPK; m++) P[0][0][m] = vbc(1.0);
    #pragma GCC unroll 8
    for (int k = 1; k <= 6; k++) {
        #pragma GCC unroll 8
        for (int j = 0; j <= k; j++)
            #pragma GCC unroll 8
            for (int m = 0; m < CPK; m++) P[k][j][m] = vbc(0.0);
        #pragma GCC unroll 8
        for (int j = 0; j < k; j++)
            #pragma GCC unroll 8
            for (int m = 0; m < CPK; m++) {
                P[k][j + 1][m] += P[k - 1][j][m];
                P[k][j][m] -= a[m][k - 1][k - 1] * P[k - 1][j][m];
            }
        vd prod[KX];
        #pragma GCC unroll 8
        for (int m = 0; m < CPK; m++) prod[m] = vbc(1.0);
        #pragma GCC unroll 8
        for (int i = k - 1; i >= 1; i--)
            #pragma GCC unroll 8
            for (int m = 0; m < CPK; m++) {
                prod[m] *= a[m][i][i - 1];
                vd f = prod[m] * a[m][i - 1][k - 1];
                #pragma GCC unroll 8
                for (int j = 0; j < i; j++) P[k][j][m] -= f * P[i - 1][j][m];
            }
    }
    #pragma GCC unroll 8
    for (int m = 0; m < CPK; m++)
        #pragma GCC unroll 8
        for (int j = 0; j <= 6; j++) c[m][j] = P[6][j][m];
}

/* Hurwitz tests of q(s) = p(alpha - s) (p ascending, degree 6, monic) at
   alpha = best[m] -+ CP_TAU for the NK polynomials c[m]: ok_[2m] (minus) and
   ok_[2m+1] (plus) = all roots of p have Re > alpha. One Taylor shift to
   best (t_k = p^(k)(best)/k!), then each side to first order in CP_TAU
   (t_k + (k+1) t_(k+1) (-+CP_TAU); the second-order term, ~CP_TAU^2, is far
   below rounding); the Routh array division-free (each new row scaled by
   the previous pivot, which is positive whenever the test can still pass,
   so that the signs are those of the classical array; the magnitudes stay
   far from overflow for O(1) roots). The 2 NK chains are interleaved. */
static inline __attribute__((always_inline)) void right_of6_pm(vd c[][7], const vd *best, vl *ok_, const int NK)
{
    enum { KX = CP_KX, TX = 2 * CP_KX };
    vd t[KX][7], r0[TX][4], r1[TX][4];
    vl ok[TX];
    #pragma GCC unroll 8
    for (int m = 0; m < NK; m++)
        #pragma GCC unroll 7
        for (int k = 0; k < 7; k++) t[m][k] = c[m][k];
    #pragma GCC unroll 6
    for (int i = 0; i < 6; i++)
        #pragma GCC unroll 6
        for (int k = 5; k >= i; k--)
            #pragma GCC unroll 8
            for (int m = 0; m < NK; m++) t[m][k] += best[m] * t[m][k + 1];
    /* t: p(best + s); descending coefficients of p(best -+ tau - s) */
    #pragma GCC unroll 16
    for (int q = 0; q < 2 * NK; q++) {
        int m = q >> 1;
        vd d = vbc((q & 1) ? CP_TAU : -CP_TAU);
        vd a[7];
        #pragma GCC unroll 7
        for (int k = 0; k < 7; k++) {
            vd tk = k < 6 ? t[m][k] + (double)(k + 1) * t[m][k + 1] * d : t[m][6];
            a[6 - k] = (k & 1) ? -tk : tk;
        }
        vl o = a[0] > 0.0;
        #pragma GCC unroll 7
        for (int k = 1; k < 7; k++) o &= a[k] > 0.0;
        ok[q] = o;
        r0[q][0] = a[0]; r0[q][1] = a[2]; r0[q][2] = a[4]; r0[q][3] = a[6];
        r1[q][0] = a[1]; r1[q][1] = a[3]; r1[q][2] = a[5]; r1[q][3] = vbc(0.0);
    }
    #pragma GCC unroll 5
    for (int row = 2; row < 7; row++)
        #pragma GCC unroll 16
        for (int q = 0; q < 2 * NK; q++) {
            ok[q] &= r1[q][0] > 0.0;
            vd r2[4];
            #pragma GCC unroll 3
            for (int j = 0; j < 3; j++) r2[j] = r1[q][0] * r0[q][j + 1] - r0[q][0] * r1[q][j + 1];
            r2[3] = vbc(0.0);
            #pragma GCC unroll 4
            for (int j = 0; j < 4; j++) { r0[q][j] = r1[q][j]; r1[q][j] = r2[j]; }
        }
    #pragma GCC unroll 16
    for (int q = 0; q < 2 * NK; q++) ok_[q] = ok[q] & (r1[q][0] > 0.0);
}

/* Laguerre start for the lanes in `fresh`: r = |c0 / c1|, Newton's estimate
   of the distance to the nearest root. A polynomial's first search starts
   from r (-1 + i): the leftmost root is reached first on 85-89 % of lanes
   (79-84 % from 0); later searches, on the deflated polynomial, from 2 i r:
   93-98 % of the remaining lanes (89-90 % from i |z1|) (numpy prototype,
   default system) */
static inline __attribute__((always_inline)) void cp_start(const vd c[7], int first, vl fresh, vd *zr, vd *zi)
{
    const vd one = vbc(1.0);
    vd c1 = vabs(c[1]);
    vd r = vabs(c[0]) * vrcp(vsel(c1 > 0.0, c1, one));
    r = vsel(c1 > 0.0, vmin(vmax(r, vbc(1e-4)), vbc(10.0)), one);
    *zr = vsel(fresh, first ? -r : vbc(0.0), *zr);
    *zi = vsel(fresh, first ? r : 2.0 * r, *zi);
}

#define CP_FOR _Pragma("GCC unroll 8") for (int m = 0; m < NK; m++)
/* One root search by Laguerre's method on NK vectors of polynomials, from
   (zr, zi), in the lanes of degree > 2, at most maxit iterations, the NK
   vectors' iterations interleaved (branch-free: every vector steps until
   all have converged). A lane whose step has converged deflates its root
   (linearly for a real root, quadratically for a complex pair), updates its
   smallest root found and stops (cert) if no root of the original
   polynomial c0 lies left of it (two Routh-Hurwitz tests, +-CP_TAU). A lane
   still moving after maxit is a failure (bad) unless `keep`, in which case
   it keeps its polynomial and its iterate for a later call (moving). */
static inline __attribute__((always_inline)) void cp_stage(vd c[][7], vd c0[][7], vd *best, vd *deg, vl *bad, vl *cert,
                                                           vd *zr, vd *zi, vl *moving, const int NK, const int maxit, const int keep)
{
    enum { KX = CP_KX };
    const vd zero = vbc(0.0), one = vbc(1.0);
    vl done[KX], near[KX], act[KX];
    CP_FOR { act[m] = deg[m] > 2.0; done[m] = ~act[m]; near[m] = done[m] & ~done[m]; }
    CP_STAT(3, NK);
    for (int it = 0; it < maxit; it++) {
        vl alive = zero > one, far = zero > one;
        CP_FOR { alive |= ~done[m]; far |= ~done[m] & ~near[m]; }
        if (!anyl(alive)) break;
        CP_STAT(1, NK);
#ifdef TASKFN_CP_STATS
        CP_FOR for (int l = 0; l < W; l++) CP_STAT(2, !done[m][l]);
#endif
        vd u[KX], v[KX], stepr[KX], stepi[KX], tol;
        vl dz[KX], pz[KX];
        CP_FOR { u[m] = 2.0 * zr[m]; v[m] = -(zr[m] * zr[m] + zi[m] * zi[m]); }
        if (!anyl(far)) {
            /* every live lane is close to its root: Newton steps (quadratic, a third of the work) */
            vd b0[KX], b1[KX], b2[KX], d1[KX], d2[KX];
            CP_FOR { b1[m] = zero; b2[m] = zero; d1[m] = zero; d2[m] = zero; }
            #pragma GCC unroll 7
            for (int k = 6; k >= 0; k--)
                CP_FOR {
                    vd bk = c[m][k] + u[m] * b1[m] + v[m] * b2[m];
                    if (k >= 2) { vd d0 = bk + u[m] * d1[m] + v[m] * d2[m]; d2[m] = d1[m]; d1[m] = d0; }
                    b2[m] = b1[m]; b1[m] = bk; b0[m] = bk;
                }
            /* p(z) = b_0 - b_1 zbar... with B1 = b_1 (b2 after the loop), Q(z) from d */
            CP_FOR {
                vd B1 = b2[m], D0 = d1[m], D1 = d2[m];
                vd pr = b0[m] - B1 * zr[m], pi = B1 * zi[m];
                vd qr = D0 - D1 * zr[m], qi = D1 * zi[m];
                vd tz = 2.0 * zi[m];
                vd dpr = B1 - tz * qi, dpi = tz * qr;
                vd dd = dpr * dpr + dpi * dpi;
                dz[m] = ~(dd > 0.0) | ~(dd < INFINITY);
                vd idd = vrcp1(vsel(dz[m], one, dd));
                stepr[m] = (pr * dpr + pi * dpi) * idd;
                stepi[m] = (pi * dpr - pr * dpi) * idd;
                pz[m] = (pr == 0.0) & (pi == 0.0);
            }
            tol = vbc(CP_TOLN * CP_TOLN);
        } else {
            /* p, p', p'' at z by repeated division by x^2 - u x - v (real) */
            vd b[KX][7], d[KX][5], b1[KX], b2[KX], e1[KX], e2[KX];
            CP_FOR { b1[m] = zero; b2[m] = zero; }
            #pragma GCC unroll 7
            for (int k = 6; k >= 0; k--)
                CP_FOR { vd bk = c[m][k] + u[m] * b1[m] + v[m] * b2[m]; b[m][k] = bk; b2[m] = b1[m]; b1[m] = bk; }
            CP_FOR { b1[m] = zero; b2[m] = zero; }
            #pragma GCC unroll 5
            for (int k = 4; k >= 0; k--)
                CP_FOR { vd dk = b[m][k + 2] + u[m] * b1[m] + v[m] * b2[m]; d[m][k] = dk; b2[m] = b1[m]; b1[m] = dk; }
            CP_FOR { e1[m] = zero; e2[m] = zero; }
            #pragma GCC unroll 3
            for (int k = 2; k >= 0; k--)
                CP_FOR { vd ek = d[m][k + 2] + u[m] * e1[m] + v[m] * e2[m]; e2[m] = e1[m]; e1[m] = ek; }
            vd Gr[KX], Gi[KX], Wr[KX], Wi[KX], rw[KX], t[KX];
            CP_FOR {
                vd E0 = e1[m], E1 = e2[m];
                vd pr = b[m][0] - b[m][1] * zr[m], pi = b[m][1] * zi[m];
                vd qr = d[m][0] - d[m][1] * zr[m], qi = d[m][1] * zi[m];
                vd q2r = E0 - E1 * zr[m], q2i = E1 * zi[m];
                vd tz = 2.0 * zi[m];                              /* 2z - u = i tz */
                vd dpr = b[m][1] - tz * qi, dpi = tz * qr;        /* p' = i tz Q + b1 */
                vd qpr = d[m][1] - tz * q2i, qpi = tz * q2r;      /* Q' = i tz Q2 + d1 */
                vd d2r = 2.0 * qr - 2.0 * tz * qpi, d2i = 2.0 * qi + 2.0 * tz * qpr;  /* p'' = 2Q + 2 i tz Q' */
                vd pp = pr * pr + pi * pi;
                pz[m] = pp == 0.0;
                vd ipp = vrcp1(vsel(pz[m], one, pp));
                Gr[m] = (dpr * pr + dpi * pi) * ipp; Gi[m] = (dpi * pr - dpr * pi) * ipp;      /* p'/p */
                vd Fr = (d2r * pr + d2i * pi) * ipp, Fi = (d2i * pr - d2r * pi) * ipp;        /* p''/p */
                vd n = deg[m], n1 = n - 1.0;
                vd GGr = Gr[m] * Gr[m] - Gi[m] * Gi[m], GGi = 2.0 * Gr[m] * Gi[m];
                Wr[m] = n1 * (n1 * GGr - n * Fr); Wi[m] = n1 * (n1 * GGi - n * Fi);
            }
            /* complex sqrt of W */
            CP_FOR rw[m] = vsqrt1(Wr[m] * Wr[m] + Wi[m] * Wi[m]);
            CP_FOR t[m] = vsqrt1(0.5 * (rw[m] + vabs(Wr[m])));
            CP_FOR {
                vl tz0 = t[m] == 0.0;
                vd h = Wi[m] * 0.5 * vrcp1(vsel(tz0, one, t[m]));
                vd sr = vsel(Wr[m] >= 0.0, t[m], vabs(h)), si = vsel(Wr[m] >= 0.0, h, vsel(Wi[m] >= 0.0, t[m], -t[m]));
                sr = vsel(tz0, zero, sr); si = vsel(tz0, zero, si);
                vd ar = Gr[m] + sr, ai = Gi[m] + si, br = Gr[m] - sr, bi = Gi[m] - si;
                vd na = ar * ar + ai * ai, nb = br * br + bi * bi;
                vl usea = na >= nb;
                vd Dr = vsel(usea, ar, br), Di = vsel(usea, ai, bi), DD = vsel(usea, na, nb);
                dz[m] = ~(DD > 0.0) | ~(DD < INFINITY);
                vd iD = deg[m] * vrcp1(vsel(dz[m], one, DD));
                stepr[m] = Dr * iD; stepi[m] = -Di * iD;
            }
            tol = vbc(CP_TOLL * CP_TOLL);
        }
        CP_FOR {
            /* degenerate: a jump away from the stationary point */
            vd az = vabs(zr[m]) + vabs(zi[m]);
            vd sr = vsel(dz[m], -(0.5 + az), stepr[m]), si = vsel(dz[m], 0.25 * (0.5 + az), stepi[m]);
            vl live = ~done[m] & ~pz[m];
            sr = vsel(live, sr, zero); si = vsel(live, si, zero);
            zr[m] -= sr; zi[m] -= si;
            vd zz = vmax(zr[m] * zr[m] + zi[m] * zi[m], vbc(1e-6));
            vd ss = sr * sr + si * si;
            done[m] |= pz[m] | ((ss <= tol * zz) & ~dz[m]);
            near[m] = ss <= (CP_NEAR * CP_NEAR) * zz;
        }
    }
    vl fin[KX];
    CP_FOR {
        fin[m] = act[m] & done[m];
        moving[m] = act[m] & ~done[m];
        if (!keep) bad[m] |= moving[m];
        vd az2 = zr[m] * zr[m] + zi[m] * zi[m];
        vl real = zi[m] * zi[m] <= 1e-18 * vmax(az2, vbc(1e-6));
        best[m] = vsel(fin[m], vmin(best[m], zr[m]), best[m]);
        vd ql[7], qq[7];
        vd b = zero;
        #pragma GCC unroll 6
        for (int k = 6; k >= 1; k--) { b = c[m][k] + zr[m] * b; ql[k - 1] = b; }
        ql[6] = zero;
        vd u = 2.0 * zr[m], v = -az2, b1 = zero, b2 = zero;
        #pragma GCC unroll 5
        for (int k = 6; k >= 2; k--) { vd bk = c[m][k] + u * b1 + v * b2; qq[k - 2] = bk; b2 = b1; b1 = bk; }
        qq[5] = zero; qq[6] = zero;
        vl lin = fin[m] & real, quad = fin[m] & ~real;
        #pragma GCC unroll 7
        for (int k = 0; k < 7; k++) c[m][k] = vsel(lin, ql[k], vsel(quad, qq[k], c[m][k]));
        deg[m] = deg[m] - vsel(lin, one, zero) - vsel(quad, vbc(2.0), zero);
    }
    /* done as soon as no root of p lies left of the smallest found */
    vl rok[2 * KX];
    right_of6_pm(c0, best, rok, NK);
    CP_FOR {
        vl ok = fin[m] & ~bad[m] & rok[2 * m] & ~rok[2 * m + 1];
        cert[m] |= ok;
        deg[m] = vsel(ok | bad[m], zero, deg[m]);
    }
}

/* the last linear or quadratic factor, and the certificate of the result */
static inline __attribute__((always_inline)) void cp_finish(vd c[][7], vd c0[][7], vd *best, vd *deg, vl *bad, vl *cert, const int NK)
{
    enum { KX = CP_KX };
    const vd zero = vbc(0.0), one = vbc(1.0);
    vl fin2[KX], rok[2 * KX];
    CP_FOR {
        vd c0_ = c[m][0], c1 = c[m][1];
        vd disc = c1 * c1 - 4.0 * c0_;
        vd sq = vsqrt(vabs(disc));
        vd q = -0.5 * (c1 + vsel(c1 >= 0.0, sq, -sq));
        vl qz = q == 0.0;
        vd r1 = q, r2 = vsel(qz, zero, c0_ / vsel(qz, one, q));
        vd m2 = vsel(disc >= 0.0, vmin(r1, r2), -0.5 * c1);
        vd m1 = -c0_;
        fin2[m] = (deg[m] == 2.0) | (deg[m] == 1.0);
        best[m] = vsel(fin2[m], vmin(best[m], vsel(deg[m] == 2.0, m2, m1)), best[m]);
    }
    right_of6_pm(c0, best, rok, NK);
    CP_FOR {
        cert[m] |= fin2[m] & ~bad[m] & rok[2 * m] & ~rok[2 * m + 1];
        deg[m] = vsel(fin2[m], zero, deg[m]);
    }
}

/* Lanes whose search goes on after the block pass (their first search did
   not converge within CP_K1 iterations, or the root it found is not the
   leftmost), gathered over several blocks so that their vectors are full
   and several are interleaved; and the lanes for the QR (fallback). A lane
   is (vector slot, lane) of the arrays; its result goes to (*dst)[dl]. */
typedef struct {
    int n, nf;
    vd c[CP_PV][7], c0[CP_PV][7], best[CP_PV], deg[CP_PV], zr[CP_PV], zi[CP_PV], L[CP_PV], s[CP_PV];
    vl fresh[CP_PV], bad[CP_PV], cert[CP_PV];
    vd *dst[CP_PV * W]; int dl[CP_PV * W];
    const vd *fM[CP_PV * W]; int fl[CP_PV * W]; vd *fdst[CP_PV * W]; int fdl[CP_PV * W];
    const vd *pM[CP_PV * W]; int pl[CP_PV * W];
} cp_pool;

static inline void cp_pool_fallback(cp_pool *P, const vd *M, int l, vd *dst, int dl)
{
    int q = P->nf++;
    P->fM[q] = M; P->fl[q] = l; P->fdst[q] = dst; P->fdl[q] = dl;
}

/* one search (one stage) for the pool's vectors v0 .. v0+NK-1, and the last
   factor of the lanes it leaves at degree 1 or 2 */
static inline __attribute__((always_inline)) void cp_pool_pass(cp_pool *P, int v0, const int NK)
{
    enum { KX = CP_G };
    vd (*c)[7] = P->c + v0, (*c0)[7] = P->c0 + v0;
    vd *best = P->best + v0, *deg = P->deg + v0, *zr = P->zr + v0, *zi = P->zi + v0;
    vl *bad = P->bad + v0, *cert = P->cert + v0, moving[KX];
    CP_FOR cp_start(c[m], 0, P->fresh[v0 + m], zr + m, zi + m);
    cp_stage(c, c0, best, deg, bad, cert, zr, zi, moving, NK, CP_MAXIT, 0);
    vl fin2 = P->fresh[v0] & ~P->fresh[v0];
    CP_FOR fin2 |= (deg[m] == 1.0) | (deg[m] == 2.0);
    if (anyl(fin2)) cp_finish(c, c0, best, deg, bad, cert, NK);
}

/* finish every lane of the pool and empty it: passes of one search over all
   its vectors, after each of which the finished lanes leave (their result,
   or the QR list) and the others are packed to the front, so that the
   vectors stay full */
static void cp_flush(cp_pool *P)
{
    CP_T0();
    const vd zero = vbc(0.0);
    while (P->n > 0) {
        int nv = (P->n + W - 1) / W;
        for (int q = P->n; q < nv * W; q++) P->deg[q / W][q % W] = 0.0;   /* unused lanes of the last vector */
        for (int v0 = 0; v0 < nv; v0 += CP_G) {
            int g = nv - v0 < CP_G ? nv - v0 : CP_G;
            switch (g) {   /* compile-time vector counts (unrolled, interleaved) */
            case 1: cp_pool_pass(P, v0, 1); break;
            case 2: cp_pool_pass(P, v0, 2); break;
            case 3: cp_pool_pass(P, v0, 3); break;
            default: cp_pool_pass(P, v0, CP_G); break;
            }
        }
        int n2 = 0;
        for (int q = 0; q < P->n; q++) {
            int v = q / W, l = q % W;
            if (P->bad[v][l] || P->cert[v][l] || !(P->deg[v][l] > 2.0)) {
                if (P->cert[v][l] && !P->bad[v][l]) (*P->dst[q])[P->dl[q]] = P->L[v][l] + P->s[v][l] * P->best[v][l];
                else cp_pool_fallback(P, P->pM[q], P->pl[q], P->dst[q], P->dl[q]);
                continue;
            }
            if (q != n2) {
                int v2 = n2 / W, l2 = n2 % W;
                for (int k = 0; k < 7; k++) { P->c[v2][k][l2] = P->c[v][k][l]; P->c0[v2][k][l2] = P->c0[v][k][l]; }
                P->best[v2][l2] = P->best[v][l]; P->deg[v2][l2] = P->deg[v][l];
                P->L[v2][l2] = P->L[v][l]; P->s[v2][l2] = P->s[v][l];
                P->dst[n2] = P->dst[q]; P->dl[n2] = P->dl[q]; P->pM[n2] = P->pM[q]; P->pl[n2] = P->pl[q];
            }
            n2++;
        }
        P->n = n2;
        /* every lane left has deflated its last root: fresh starts */
        for (int v = 0; v < (n2 + W - 1) / W; v++) { P->fresh[v] = zero == zero; P->bad[v] = zero > zero; P->cert[v] = P->bad[v]; }
    }
    CP_T(4);
    /* lanes without a certified result (clustered or multiple eigenvalues,
       where the roots of the characteristic polynomial are ill-conditioned):
       the QR algorithm on the matrix, packed 8 per vector when there are
       several, else one point at a time */
    int nf = P->nf;
    if (nf) __atomic_fetch_add(&taskfn_cp_fallbacks_, nf, __ATOMIC_RELAXED);
    if (nf <= 2) {
        for (int q = 0; q < nf; q++) {
            double Ml[36];
            for (int q2 = 0; q2 < 36; q2++) Ml[q2] = P->fM[q][q2][P->fl[q]];
            (*P->fdst[q])[P->fdl[q]] = min_re_eig6(Ml);
        }
    } else {
        for (int q0 = 0; q0 < nf; q0 += W) {
            vd Mp[36];
            int cnt = nf - q0 < W ? nf - q0 : W;
            for (int l = 0; l < W; l++) {
                int q = q0 + (l < cnt ? l : 0);
                for (int q2 = 0; q2 < 36; q2++) Mp[q2][l] = P->fM[q][q2][P->fl[q]];
            }
            vd r = min_re_eig6_v(Mp);
            for (int l = 0; l < cnt; l++) {
                int q = q0 + l;
                double v = r[l];
                if (v != v) {   /* the lane QR did not converge: the one-point QR */
                    double Ml[36];
                    for (int q2 = 0; q2 < 36; q2++) Ml[q2] = P->fM[q][q2][P->fl[q]];
                    v = min_re_eig6(Ml);
                }
                (*P->fdst[q])[P->fdl[q]] = v;
            }
        }
    }
    P->nf = 0;
    CP_T(5);
}

/* min Re eig of the nk <= CPK matrices Ms (8 lanes each; Ms[nk..CPK-1] are
   read but not used) with Lm = lambda_min(sym M): the block pass
   (reduction, characteristic polynomial, first search); the results it
   certifies go to *res[m], the other lanes to the pool P, whose cp_flush
   writes theirs. P is flushed here when it could overflow, so the matrices
   and the res vectors must stay valid until the caller's last cp_flush. */
static void minre_cp_a(const vd *const *Ms, int nk, const vd *Lm, vd *const *res, cp_pool *P)
{
    enum { KX = CPK };
    vd c[KX][7], c0[KX][7], sc[KX], best[KX], deg[KX], zr[KX], zi[KX];
    vl bad[KX], cert[KX], moving[KX];
    const vd zero = vbc(0.0), one = vbc(1.0);
    if (P->n > (CP_PV - CPK) * W || P->nf > (CP_PV - CPK) * W) cp_flush(P);
    CP_T0();
    vd a[KX][6][6];
    vl zA[KX], fin[KX];
    #pragma GCC unroll 8
    for (int m = 0; m < CPK; m++) {
        vd s = zero;
        #pragma GCC unroll 8
        for (int i = 0; i < 6; i++)
            #pragma GCC unroll 8
            for (int j = 0; j < 6; j++) {
                a[m][i][j] = Ms[m][6 * i + j] - (i == j ? Lm[m] : zero);
                s += vabs(a[m][i][j]);
            }
        s *= 1.0 / 6.0;
        fin[m] = s == s;
        /* |lambda - L| <= |M - L I|_2 <= 6 s for every eigenvalue lambda of M:
           when that is below rounding, min Re eig = L (e.g. M = I at zero error) */
        zA[m] = 6.0 * s <= CP_TINY * (1.0 + vabs(Lm[m]));
        sc[m] = vsel((s > 0.0) & (s < INFINITY), s, one);
    }
    CP_T(0);
    /* the reduction and the characteristic polynomial of M - L I, whose
       coefficients are then scaled to those of A = (M - L I)/s:
       c_k(A) = c_k(M - L I) s^(k-6) (both are homogeneous in the matrix) */
    hess6_k(a, CPK);
    CP_T(1);
    charpoly6_k(a, c, CPK);
    #pragma GCC unroll 8
    for (int m = 0; m < CPK; m++) {
        vd is = vrcp(sc[m]), f = is;
        #pragma GCC unroll 6
        for (int k = 5; k >= 0; k--) { c[m][k] = vsel(fin[m], c[m][k] * f, zero); f *= is; }
        #pragma GCC unroll 8
        for (int k = 0; k < 7; k++) c0[m][k] = c[m][k];
        best[m] = vsel(zA[m], zero, vbc(INFINITY)); deg[m] = vsel(zA[m], zero, vbc(6.0)); bad[m] = ~fin[m];
        cert[m] = zA[m];
        cp_start(c[m], 1, zero == zero, zr + m, zi + m);
        CP_STAT(0, 1);
    }
    CP_T(2);
    /* the first search, capped at CP_K1 iterations: most lanes converge in
       4-5, and the slow ones would hold up all CPK x 8 */
    cp_stage(c, c0, best, deg, bad, cert, zr, zi, moving, CPK, CP_K1, 1);
    CP_T(3);
    for (int m = 0; m < nk; m++) {
        vl ok = cert[m] & ~bad[m];
        *res[m] = vsel(ok, Lm[m] + sc[m] * best[m], vbc(NAN));
        if (!anyl(~ok)) continue;
        for (int l = 0; l < W; l++) {
            if (ok[l]) continue;
            if (bad[m][l] || !(deg[m][l] > 0.0)) { cp_pool_fallback(P, Ms[m], l, res[m], l); continue; }
            int q = P->n++, v = q / W, pl = q % W;
            for (int k = 0; k < 7; k++) { P->c[v][k][pl] = c[m][k][l]; P->c0[v][k][pl] = c0[m][k][l]; }
            P->best[v][pl] = best[m][l]; P->deg[v][pl] = deg[m][l];
            P->zr[v][pl] = zr[m][l]; P->zi[v][pl] = zi[m][l];
            P->fresh[v][pl] = moving[m][l] ? 0 : -1;
            P->bad[v][pl] = 0; P->cert[v][pl] = 0;
            P->L[v][pl] = Lm[m][l]; P->s[v][pl] = sc[m][l];
            P->dst[q] = res[m]; P->dl[q] = l; P->pM[q] = Ms[m]; P->pl[q] = l;
        }
    }
}

/* min Re eig of nk matrices, every lane finished on return */
static void minre_cp_k(const vd *const *Ms, int nk, const vd *Lm, vd *res)
{
    cp_pool P;
    P.n = 0; P.nf = 0;
    vd *rp[CPK];
    for (int m = 0; m < CPK; m++) rp[m] = res + m;
    minre_cp_a(Ms, nk, Lm, rp, &P);
    cp_flush(&P);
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


def generate_source(F: ca.Function, recip: bool = False, model_fast_math: bool = False,
                    rank1: tuple[int, ...] = (), combos=()) -> str:
    """The complete C source of the margins library for Function ``F``.

    Exported symbol::

        int taskfn_margins(const double *theta, long n, double *lmin,
                           double *minre, double *Mout, int nthreads)

    ``theta`` is ``(n, dim)`` row-major; ``lmin``/``minre`` are ``(n, K)``;
    ``Mout`` (may be NULL) is ``(n, K, 6, 6)``. Returns the number of points
    whose QR iteration did not converge (their ``minre`` is NaN).

    ``rank1``: outputs of rank 1 by construction (closed forms, see
    :func:`rank_one_outputs`); ``combos``: combinations ``Σ κ_i M_i`` (see
    :func:`combination_outputs`), whose λ_min starts from Weyl's bound
    ``Σ κ_i λ_min(sym M_i)``.

    ``model_fast_math``: compile the model function (never the eigenvalue
    routines, which rely on IEEE NaN/∞ semantics) with GCC's ``fast-math``
    (reassociation, reciprocals); only for a well-conditioned formula
    (:func:`residual_function`).
    """
    body, K = _emit_model(F, recip)
    d = F.nnz_in(0)
    r1 = sorted(set(int(k) for k in rank1))
    gen = [k for k in range(K) if k not in r1]
    # combinations among the general outputs whose parts are not combinations
    cmb = {int(k): tuple((int(i), float(w)) for i, w in parts) for k, parts in combos}
    gb = [(k, cmb[k]) for k in gen if k in cmb and all(i not in cmb and w >= 0 for i, w in cmb[k])]
    ga = [k for k in gen if k not in dict(gb)]
    npart = max([len(p) for _, p in gb] or [1])
    eig = _LMIN + _VEC_QR + _VEC_CP
    # FMA contraction is allowed in the eigenvalue routines (not in the model)
    eig = re.sub(r"^static ", 'static __attribute__((optimize("fp-contract=fast"))) ', eig, flags=re.M)
    src = (f"#define CPK {min(max(len(gen), 1), 8)}   /* matrices per min Re eig call (compile-time, for unrolling) */\n"
           "#define LMK 4   /* matrices per lambda_min call */\n" + _PRELUDE + eig)
    src += f"""
enum {{ DIM = {d}, K = {K}, NGEN = {len(gen)}, NR1 = {len(r1)} }};
#define NP 4   /* blocks of 8 points per OpenMP work item */
/* outputs whose M is rank 1 by construction (min Re eig in closed form), and the others */
static const int R1[{max(len(r1), 1)}] = {{{', '.join(map(str, r1)) or '0'}}};
static const int GEN[{max(len(gen), 1)}] = {{{', '.join(map(str, gen)) or '0'}}};
long taskfn_fallbacks(void) {{ return __atomic_load_n(&taskfn_cp_fallbacks_, __ATOMIC_RELAXED); }}
/* lambda_min: the general outputs that are not combinations (GA), then the
   combinations (GB), each from Weyl's bound over its parts CBP with weights CBW */
static const int GA[{max(len(ga), 1)}] = {{{', '.join(map(str, ga)) or '0'}}};
static const int GB[{max(len(gb), 1)}] = {{{', '.join(str(k) for k, _ in gb) or '0'}}};
static const int ALLK[{K}] = {{{', '.join(map(str, range(K)))}}};
static const int CBN[{max(len(gb), 1)}] = {{{', '.join(str(len(p)) for _, p in gb) or '0'}}};
static const int CBP[{max(len(gb), 1)}][{npart}] = {{{', '.join('{' + ', '.join(str(i) for i, _ in p) + '}' for _, p in gb) or '{0}'}}};
static const double CBW[{max(len(gb), 1)}][{npart}] = {{{', '.join('{' + ', '.join(repr(float(w)) for _, w in p) + '}' for _, p in gb) or '{0.0}'}}};
enum {{ NGA = {len(ga)}, NGB = {len(gb)} }};

/* lambda_min of the outputs ks[0..nks-1] of the NP blocks, LMK matrices per
   call (from the starts st when given) */
static void lmin_list(vd out[][K * 36], vd lm[][K], const int *ks, int nks, vd st[][K])
{{
    int tot = NP * nks;
    for (int q0 = 0; q0 < tot; q0 += LMK) {{
        const vd *mp[8];
        vd s8[8], rg[8];
        int cnt = tot - q0 < LMK ? tot - q0 : LMK;
        for (int j = 0; j < LMK; j++) {{
            int q = q0 + (j < cnt ? j : 0), b = q / nks, k = ks[q % nks];
            mp[j] = out[b] + 36 * k;
            s8[j] = st ? st[b][k] : vbc(0.0);
        }}
        lmin_sym6_k(mp, cnt, st ? s8 : NULL, rg);
        for (int j = 0; j < cnt; j++) {{ int q = q0 + j; lm[q / nks][ks[q % nks]] = rg[j]; }}
    }}
}}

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
        const vd *mv[8] = {{Mv, Mv, Mv, Mv, Mv, Mv, Mv, Mv}};
        vd lr8[8];
        lmin_sym6_k(mv, 1, NULL, lr8);
        lr[0] = lr8[0];
        lmin[i] = lr[0][0];
        if (vector == 2) {{
            const vd *mp[8] = {{Mv, Mv, Mv, Mv, Mv, Mv, Mv, Mv}};
            vd r[8], l8[8];
            for (int j = 0; j < 8; j++) l8[j] = lr[0];
            minre_cp_k(mp, 1, l8, r);
            minre[i] = r[0][0];
        }} else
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
        cp_pool pool;   /* the lanes whose min Re eig search goes on after the block pass, over the NP blocks */
        pool.n = 0; pool.nf = 0;
        long b0 = g * NP;
        {{   /* the next work item's theta (most often this thread's next): prefetched a whole item ahead */
            long q0 = (b0 + NP) * W * DIM, q1 = q0 + NP * W * DIM;
            if (q1 > n * DIM) q1 = n * DIM;
            for (long q = q0; q < q1; q += 8) __builtin_prefetch(theta + q, 0, 3);   /* one per 64-byte line */
        }}
        int nb = nblk - b0 < NP ? (int)(nblk - b0) : NP;
        int fast = !(what & 12);                 /* the default path (not the QR references) */
        int cp = (what & 2) && fast;             /* the characteristic-polynomial path needs lambda_min */
        for (int b = 0; b < NP; b++) {{
            long i0 = (b0 + (b < nb ? b : 0)) * W;
            int cnt = (n - i0) < W ? (int)(n - i0) : W;
            vd in[DIM > 0 ? DIM : 1];
#ifdef __AVX512F__
            if (cnt == W) {{   /* a full block: one gather per parameter */
                const __m512i gi = _mm512_set_epi64(7 * DIM, 6 * DIM, 5 * DIM, 4 * DIM, 3 * DIM, 2 * DIM, DIM, 0);
                for (int j = 0; j < DIM; j++) in[j] = (vd)_mm512_i64gather_pd(gi, theta + i0 * DIM + j, 8);
            }} else
#endif
            for (int j = 0; j < DIM; j++)
                for (int l = 0; l < W; l++)
                    in[j][l] = theta[(i0 + (l < cnt ? l : cnt - 1)) * DIM + j];
            model(in, out[b]);
        }}
        if ((what & 1) || cp) {{
            if (fast) {{
                lmin_list(out, lm, GA, NGA, NULL);
                /* rank-1 M = u v^T (a point contact, eq. 25-26): sym M has the eigenvalues
                   (u.v -+ |u||v|)/2 and four zeros, i.e. lambda_min = (tr M - |M|_F)/2 */
                for (int b = 0; b < NP; b++)
                    for (int j = 0; j < NR1; j++) {{
                        const vd *Mk = out[b] + 36 * R1[j];
                        vd tr = Mk[0] + Mk[7] + Mk[14] + Mk[21] + Mk[28] + Mk[35], f2 = vbc(0.0);
                        for (int q = 0; q < 36; q++) f2 += Mk[q] * Mk[q];
                        lm[b][R1[j]] = 0.5 * (tr - vsqrt(f2));
                    }}
                if (NGB) {{
                    /* a combination M = sum kappa_i M_i (eq. 14), kappa_i >= 0: by Weyl's
                       inequality lambda_min(sym M) >= sum kappa_i lambda_min(sym M_i),
                       a start much closer than Gershgorin's bound (2-4 Laguerre
                       steps instead of 9-13 for the insertion of the default system) */
                    vd st[NP][K];
                    for (int b = 0; b < NP; b++)
                        for (int j = 0; j < NGB; j++) {{
                            vd w = vbc(0.0);
                            for (int p = 0; p < CBN[j]; p++) w += CBW[j][p] * lm[b][CBP[j][p]];
                            st[b][GB[j]] = w;
                        }}
                    lmin_list(out, lm, GB, NGB, st);
                }}
            }} else
                lmin_list(out, lm, ALLK, K, NULL);
        }} else
            for (int b = 0; b < NP; b++)
                for (int k = 0; k < K; k++) lm[b][k] = vbc(NAN);
        if (cp)
            for (int b = 0; b < NP; b++) {{
                for (int g0 = 0; g0 < NGEN; g0 += 8) {{
                    int ng = NGEN - g0 < 8 ? NGEN - g0 : 8;
                    const vd *mp[8];
                    vd lg[8];
                    vd *rp[8];
                    for (int j = 0; j < 8; j++) {{ int jj = j < ng ? j : 0; mp[j] = out[b] + 36 * GEN[g0 + jj]; lg[j] = lm[b][GEN[g0 + jj]]; rp[j] = &mr[b][GEN[g0 + jj]]; }}
                    minre_cp_a(mp, ng, lg, rp, &pool);   /* the lanes it leaves are finished by cp_flush below */
                }}
                /* rank-1 M = u v^T (a point contact, eq. 25-26): its eigenvalues are tr M and five zeros */
                for (int j = 0; j < NR1; j++) {{
                    const vd *Mk = out[b] + 36 * R1[j];
                    vd tr = Mk[0] + Mk[7] + Mk[14] + Mk[21] + Mk[28] + Mk[35];
                    mr[b][R1[j]] = vmin(tr, vbc(0.0));
                }}
            }}
        if (cp) cp_flush(&pool);
        for (int k = 0; k < K; k++) {{
            if ((what & 2) && !(what & 4) && !(what & 8)) {{
                /* computed above (characteristic polynomial) */
            }} else if ((what & 2) && !(what & 4)) {{
                for (int b = 0; b < NP; b++) mr[b][k] = min_re_eig6_v(out[b] + k * 36);
            }} else
                for (int b = 0; b < NP; b++) mr[b][k] = vbc(NAN);
        }}
        for (int b = 0; b < nb; b++) {{
            long i0 = (b0 + b) * W;
            int cnt = (n - i0) < W ? (int)(n - i0) : W;
#ifdef __AVX512F__
            if (cnt == W && !Mout && !(what & 4)) {{   /* a full block: one scatter per output and quantity */
                const __m512i idx = _mm512_set_epi64(7 * K, 6 * K, 5 * K, 4 * K, 3 * K, 2 * K, K, 0);
                for (int k = 0; k < K; k++) {{
                    _mm512_i64scatter_pd(lmin + i0 * K + k, idx, (__m512d)lm[b][k], 8);
                    vd v = (what & 2) ? mr[b][k] : vbc(NAN);
                    if (what & 2) bad += __builtin_popcount(_mm512_cmp_pd_mask((__m512d)v, (__m512d)v, _CMP_UNORD_Q));
                    _mm512_i64scatter_pd(minre + i0 * K + k, idx, (__m512d)v, 8);
                }}
                continue;
            }}
#endif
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

    def eig(self, Ms: np.ndarray, vector: bool | str = True):
        """The compiled eigenvalue quantities of given matrices ``(N, 6, 6)`` → (lmin, minre).

        ``vector``: ``"charpoly"`` the characteristic-polynomial path of the
        sweeps, ``True`` the lane (8 points) QR, ``False`` the one-point QR.
        """
        M = np.ascontiguousarray(np.asarray(Ms, float).reshape(-1, 6, 6))
        lmin = np.empty(M.shape[0])
        minre = np.empty(M.shape[0])
        dp = ctypes.POINTER(ctypes.c_double)
        mode = 2 if vector == "charpoly" else int(bool(vector))
        self._g(M.ctypes.data_as(dp), M.shape[0], lmin.ctypes.data_as(dp), minre.ctypes.data_as(dp), mode)
        return lmin, minre

    def evaluate(self, thetas: np.ndarray, threads: int = 0, matrices: bool = False, what: int = 3,
                 count: bool = False):
        """Margins at many points.

        Parameters
        ----------
        thetas : (N, dim) array, file units
        threads : int
            OpenMP threads (0: the OpenMP default, i.e. all cores).
        matrices : bool
            Also return the matrices ``(N, K, 6, 6)``.
        what : int
            Bits: 1 λ_min(sym M), 2 min Re eig(M) (the characteristic-
            polynomial path, which also computes λ_min); with 2, 8 selects the
            lane QR instead and 4 the one-point QR (references for tests and
            benchmarks; rank-1 outputs then take the general path too).
        count : bool
            Also return ``nbad``.

        Returns
        -------
        lmin, minre : (N, K) arrays (K = len(names))
            λ_min(sym M) and min Re eig(M) per point and output.
        Ms : (N, K, 6, 6), only if ``matrices``.
        nbad : int, only if ``count``
            Points with a NaN ``min Re eig`` (an eigenvalue iteration that did
            not converge, or a NaN in ``M``).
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
            nbad = self._f(th.ctypes.data_as(dp), N, lmin.ctypes.data_as(dp), minre.ctypes.data_as(dp),
                           Ms.ctypes.data_as(dp) if matrices else None, int(threads), int(what))
        else:
            nbad = 0
        if count:
            return (lmin, minre, Ms, nbad) if matrices else (lmin, minre, nbad)
        return (lmin, minre, Ms) if matrices else (lmin, minre)


def compile_margins(system, flags: tuple[str, ...] | None = None, cache: Path | None = None,
                    cc: str | None = None, cse: bool = False, recip: bool = False,
                    mvec: bool = False, model: str = "reference", model_fast_math: bool = False) -> CompiledMargins | None:
    """Generate, compile (or reuse from the cache) and load the margins library.

    Parameters
    ----------
    system : toolkit.paper.system.System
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
    src = generate_source(F, recip, model_fast_math, rank1=rank_one_outputs(system, F), combos=combination_outputs(system))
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


def combination_outputs(system) -> tuple:
    """``((k, ((i, κ_i), …)), …)``: output ``k`` is the combination ``Σ κ_i M_i``
    of outputs ``i`` (eq. 14), indices in ``system.output_names``."""
    names = list(system.output_names)
    return tuple((names.index(c), tuple((names.index(i), float(w)) for i, w in ws.items()))
                 for c, ws in system.combinations.items())


def rank_one_outputs(system, F: ca.Function | None = None, samples: int = 16) -> tuple[int, ...]:
    """Indices of the outputs whose ``M`` is rank 1 by construction.

    A force sensor with a single frictionless point contact has
    ``K = k n nᵀ`` (eq. 25), so ``M_f = Ŵ_f⁻¹ B⁻¹ K W_f`` (eq. 26) is
    ``u vᵀ``: its eigenvalues are ``tr M`` and five zeros, and the compiled
    code takes ``min Re eig = min(tr M, 0)`` in closed form. The structure is
    taken from the system (contact kind ``"point"``) and confirmed on
    ``samples`` points of the error box (σ₂ ≤ 1e-12 σ₁); an output that fails
    the check is treated as a general matrix.
    """
    F = F or system.function
    names = list(system.output_names)
    cand = [k for k, n in enumerate(names)
            if n in system.force_sensors and system.force_sensors[n].contact.kind == "point"]
    if not cand:
        return ()
    rng = np.random.default_rng(0)
    lo, hi = system.box.lo, system.box.hi
    th = lo + (hi - lo) * rng.random((samples, system.box.dim))
    keep = []
    for k in cand:
        ok = True
        for t in th:
            Mk = np.asarray(F(t)[k] if F.n_out() > 1 else F(t), float)
            sv = np.linalg.svd(Mk, compute_uv=False)
            if not (np.isfinite(sv).all() and sv[1] <= 1e-12 * sv[0]):
                ok = False
                break
        if ok:
            keep.append(k)
    return tuple(keep)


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
    from toolkit.models import backend as bk
    from toolkit.models.geometry import inv_transform, twist_transform
    from toolkit.paper.combination import closed_loop_matrix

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
