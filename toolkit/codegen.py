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
FAST_FLAGS = ("-O3", "-march=native", "-fopenmp", "-fPIC", "-shared", "-fno-math-errno", "-ffp-contract=fast",
              "-fno-trapping-math", "-fno-signed-zeros", "-Wno-psabi")
#: version of the generator (part of the cache key)
GENERATOR_VERSION = "16"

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
/* lambda_min of sym M = (M + M^T)/2 (eq. 13/17) for CPK matrices of 8 lanes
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
            for (int m = 0; m < CPK; m++) a[i][j][m] = 0.5 * (Ms[m][i * n + j] + Ms[m][j * n + i]);
    vd e[n][KX];
#define AU(i, j) a[(i) < (j) ? (i) : (j)][(i) < (j) ? (j) : (i)]
    #pragma GCC unroll 8
    for (int k = 0; k < n - 2; k++) {
        vd v[n][KX], p[n][KX], beta[KX];
        #pragma GCC unroll 8
        for (int m = 0; m < CPK; m++) {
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
            for (int m = 0; m < CPK; m++) {
                vd s = vbc(0.0);
                #pragma GCC unroll 8
                for (int j = k + 1; j < n; j++) s += AU(i, j)[m] * v[j][m];
                p[i][m] = beta[m] * s;
            }
        #pragma GCC unroll 8
        for (int m = 0; m < CPK; m++) {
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
                for (int m = 0; m < CPK; m++) a[i][j][m] -= v[i][m] * p[j][m] + p[i][m] * v[j][m];
    }
#undef AU
    #pragma GCC unroll 8
    for (int m = 0; m < CPK; m++) {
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

static void lmin_sym6_k(const vd *const *Ms, int nk, vd *res)
{
    enum { n = 6, KX = 8 };
    vd d[KX][n], e2[KX][n], lo[KX], hi[KX], scale[KX];
    tri6_k(Ms, CPK, d, e2, lo, hi, scale);
    #pragma GCC unroll 8
    for (int m = 0; m < CPK; m++) {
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
    for (int m = 0; m < CPK; m++) { x[m] = lo[m]; done[m] = ~(scale[m] > 0.0) | ~(x[m] == x[m]); }
    for (int it = 0; it < LM_MAXIT; it++) {
        int act = 0;
        #pragma GCC unroll 8
        for (int m = 0; m < CPK; m++) {
            if (!anyl(~done[m])) continue;
            act = 1;
            vd p0 = one, p1 = d[m][0] - x[m], q0 = zero, q1 = -one, r0 = zero, r1 = zero;
            #pragma GCC unroll 8
            for (int i = 1; i < n; i++) {
                vd t = d[m][i] - x[m], e = e2[m][i - 1];
                vd p2 = t * p1 - e * p0;
                vd q2 = t * q1 - p1 - e * q0;
                vd r2 = t * r1 - 2.0 * q1 - e * r0;
                p0 = p1; p1 = p2; q0 = q1; q1 = q2; r0 = r1; r1 = r2;
            }
            vl pz = ~(p1 > 0.0);
            vd ip = vrcp1(vsel(pz, one, p1));
            vd G = q1 * ip, H = G * G - r1 * ip;
            vd rad = vmax(5.0 * (6.0 * H - G * G), zero);
            vd den = G - vsqrt1(rad);          /* G < 0 left of every root */
            vl dz = ~(den < 0.0);
            vd step = -6.0 * vrcp1(vsel(dz, vbc(-1.0), den));
            vl live = ~done[m] & ~pz & ~dz;
            vd xn = vmin(x[m] + vsel(live, step, zero), hi[m]);
            done[m] |= pz | dz | (vabs(xn - x[m]) <= 1e-15);   /* T is scaled to norm <= 1 */
            x[m] = xn;
        }
        if (!act) break;
    }
    #pragma GCC unroll 8
    for (int m = 0; m < CPK; m++) {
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
   roots by Laguerre's method (see cp_stages for the starts) with forward
   deflation (linear for a real root, quadratic for a complex pair; each
   lane has its own degree), min Re. The result is certified by
   Routh-Hurwitz tests on p(alpha - s): no root left of best - CP_TAU, some
   root left of best + CP_TAU. Lanes that do not converge or fail the test
   are recomputed by the QR iteration (min_re_eig6_v on packed lanes, or
   min_re_eig6 for one or two). The matrices' iterations are interleaved. */
#define CP_MAXIT 8      /* Laguerre iterations per stage */
#define CP_TOLL 1e-10   /* Laguerre step (cubic) */
#define CP_TOLN 1e-10   /* Newton step (quadratic) */
#define CP_NEAR 1e-2    /* switch to Newton when every live lane's step is below this (relative) */
#define CP_TINY 1e-13   /* |M - L I| below this (relative to 1 + |L|): min Re eig = L */
#define CP_TAU 1e-12    /* certificate tolerance, units of s */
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
                for (int j = k + 1; j < n; j++) a[m][i][j] -= v[m][i] * r[j] + w[i] * v[m][j];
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

/* Hurwitz test of q(s) = p(alpha - s) (p ascending, degree 6, monic):
   all roots of p have Re > alpha. */
static inline __attribute__((always_inline)) vl right_of6(const vd c[7], vd alpha)
{
    vd t[7];
    for (int k = 0; k < 7; k++) t[k] = c[k];
    for (int i = 0; i < 6; i++)
        for (int k = 5; k >= i; k--) t[k] += alpha * t[k + 1];
    /* t: p(alpha + s); descending coefficients of p(alpha - s) */
    vd a[7];
    for (int k = 0; k < 7; k++) a[6 - k] = (k & 1) ? -t[k] : t[k];
    vl ok = a[0] > 0.0;
    for (int k = 1; k < 7; k++) ok &= a[k] > 0.0;
    vd r0[4] = {a[0], a[2], a[4], a[6]}, r1[4] = {a[1], a[3], a[5], vbc(0.0)};
    for (int row = 2; row < 7; row++) {
        vl pos = r1[0] > 0.0;
        ok &= pos;
        vd f = r0[0] * vrcp(vsel(pos, r1[0], vbc(1.0)));
        vd r2[4];
        for (int j = 0; j < 3; j++) r2[j] = r0[j + 1] - f * r1[j + 1];
        r2[3] = vbc(0.0);
        for (int j = 0; j < 4; j++) { r0[j] = r1[j]; r1[j] = r2[j]; }
    }
    ok &= r1[0] > 0.0;
    return ok;
}



/* Laguerre stages stage0..stage1-1 of minre_cp_k on nk vectors of polynomials:
   find a root per lane, deflate it, stop the lanes whose smallest root found
   is certified to be the leftmost */
static inline __attribute__((always_inline)) void cp_stages(vd c[][7], vd c0[][7], vd *best, vd *deg, vl *bad, vl *cert, int nk, int stage0, int stage1)
{
    enum { KX = 8 };
    const vd zero = vbc(0.0), one = vbc(1.0);
    for (int stage = stage0; stage < stage1; stage++) {
        int any = 0;
        for (int m = 0; m < nk; m++) any |= anyl(deg[m] > 2.0);
        if (!any) break;
        CP_STAT(3, nk);
        vd zr[KX], zi[KX];
        vl done[KX];
        vl near[KX];
        for (int m = 0; m < nk; m++) {
            /* r = |c0 / c1|, Newton's estimate of the distance to the nearest
               root. First stage from r (-1 + i): the leftmost root is reached
               first on 85-89 % of lanes (79-84 % from 0); later stages, on the
               deflated polynomial, from 2 i r: 93-98 % of the remaining lanes
               (89-90 % from i |z1|) (numpy prototype, default system) */
            vd c1 = vabs(c[m][1]);
            vd r = vabs(c[m][0]) * vrcp(vsel(c1 > 0.0, c1, one));
            r = vsel(c1 > 0.0, vmin(vmax(r, vbc(1e-4)), vbc(10.0)), one);
            zr[m] = stage ? zero : -r;
            zi[m] = stage ? 2.0 * r : r;
            done[m] = ~(deg[m] > 2.0); near[m] = done[m] & ~done[m];
        }
        for (int it = 0; it < CP_MAXIT; it++) {
            int act = 0;
            for (int m = 0; m < nk; m++) {
                if (!anyl(~done[m])) continue;
                act = 1;
                CP_STAT(1, 1);
                CP_STAT(4 + (stage < 3 ? stage : 3), 1);
                for (int l = 0; l < W; l++) CP_STAT(2, !done[m][l]);
                vd u = 2.0 * zr[m], v = -(zr[m] * zr[m] + zi[m] * zi[m]);
                vd stepr, stepi, tol;
                vl dz, pz;
                if (!anyl(~done[m] & ~near[m])) {
                    /* every live lane is close to its root: Newton steps (quadratic, a third of the work) */
                    vd b0 = zero, b1 = zero, b2 = zero;
                    vd d1 = zero, d2 = zero, d0 = zero;
                    for (int k = 6; k >= 0; k--) {
                        vd bk = c[m][k] + u * b1 + v * b2;
                        if (k >= 2) { d0 = bk + u * d1 + v * d2; d2 = d1; d1 = d0; }
                        b2 = b1; b1 = bk; b0 = bk;
                    }
                    /* b0 = b_0, b2 = b_1 after the loop; d1 = d_0, d2 = d_1 */
                    vd B1 = b2, D0 = d1, D1 = d2;
                    vd pr = b0 - B1 * zr[m], pi = B1 * zi[m];
                    vd qr = D0 - D1 * zr[m], qi = D1 * zi[m];
                    vd tz = 2.0 * zi[m];
                    vd dpr = B1 - tz * qi, dpi = tz * qr;
                    vd dd = dpr * dpr + dpi * dpi;
                    dz = ~(dd > 0.0) | ~(dd < INFINITY);
                    vd idd = vrcp1(vsel(dz, one, dd));
                    stepr = (pr * dpr + pi * dpi) * idd;
                    stepi = (pi * dpr - pr * dpi) * idd;
                    pz = (pr == 0.0) & (pi == 0.0);
                    tol = vbc(CP_TOLN * CP_TOLN);
                } else {
                    /* p, p', p'' at z by division by x^2 - u x - v (real) */
                    vd b[7], d[5];
                    vd b1 = zero, b2 = zero;
                    for (int k = 6; k >= 0; k--) { vd bk = c[m][k] + u * b1 + v * b2; b[k] = bk; b2 = b1; b1 = bk; }
                    vd d1 = zero, d2 = zero;
                    for (int k = 4; k >= 0; k--) { vd dk = b[k + 2] + u * d1 + v * d2; d[k] = dk; d2 = d1; d1 = dk; }
                    vd e1 = zero, e2 = zero, e0;
                    for (int k = 2; k >= 0; k--) { vd ek = d[k + 2] + u * e1 + v * e2; e2 = e1; e1 = ek; }
                    e0 = e1; e1 = e2;  /* e0: Q2 coefficient recurrence end, e1 next */
                    vd pr = b[0] - b[1] * zr[m], pi = b[1] * zi[m];
                    vd qr = d[0] - d[1] * zr[m], qi = d[1] * zi[m];
                    vd q2r = e0 - e1 * zr[m], q2i = e1 * zi[m];
                    vd tz = 2.0 * zi[m];                 /* 2z - u = i tz */
                    vd dpr = b[1] - tz * qi, dpi = tz * qr;          /* p' = i tz Q + b1 */
                    vd qpr = d[1] - tz * q2i, qpi = tz * q2r;        /* Q' = i tz Q2 + d1 */
                    vd d2r = 2.0 * qr - 2.0 * tz * qpi, d2i = 2.0 * qi + 2.0 * tz * qpr;  /* p'' = 2Q + 2 i tz Q' */
                    vd pp = pr * pr + pi * pi;
                    pz = pp == 0.0;
                    vd ipp = vrcp1(vsel(pz, one, pp));
                    vd Gr = (dpr * pr + dpi * pi) * ipp, Gi = (dpi * pr - dpr * pi) * ipp;
                    vd Fr = (d2r * pr + d2i * pi) * ipp, Fi = (d2i * pr - d2r * pi) * ipp;  /* p''/p */
                    vd n = deg[m], n1 = n - 1.0;
                    vd GGr = Gr * Gr - Gi * Gi, GGi = 2.0 * Gr * Gi;
                    vd Wr = n1 * (n1 * GGr - n * Fr), Wi = n1 * (n1 * GGi - n * Fi);
                    /* complex sqrt of W */
                    vd rw = vsqrt1(Wr * Wr + Wi * Wi);
                    vd t = vsqrt1(0.5 * (rw + vabs(Wr)));
                    vl tz0 = t == 0.0;
                    vd h = Wi * 0.5 * vrcp1(vsel(tz0, one, t));
                    vd sr = vsel(Wr >= 0.0, t, vabs(h)), si = vsel(Wr >= 0.0, h, vsel(Wi >= 0.0, t, -t));
                    sr = vsel(tz0, zero, sr); si = vsel(tz0, zero, si);
                    vd ar = Gr + sr, ai = Gi + si, br = Gr - sr, bi = Gi - si;
                    vd na = ar * ar + ai * ai, nb = br * br + bi * bi;
                    vl usea = na >= nb;
                    vd Dr = vsel(usea, ar, br), Di = vsel(usea, ai, bi), DD = vsel(usea, na, nb);
                    dz = ~(DD > 0.0) | ~(DD < INFINITY);
                    vd iD = n * vrcp1(vsel(dz, one, DD));
                    stepr = Dr * iD; stepi = -Di * iD;
                    tol = vbc(CP_TOLL * CP_TOLL);
                }
                /* degenerate: a jump away from the stationary point */
                vd az = vabs(zr[m]) + vabs(zi[m]);
                stepr = vsel(dz, -(0.5 + az), stepr);
                stepi = vsel(dz, 0.25 * (0.5 + az), stepi);
                vl live = ~done[m] & ~pz;
                stepr = vsel(live, stepr, zero); stepi = vsel(live, stepi, zero);
                zr[m] -= stepr; zi[m] -= stepi;
                vd zz = zr[m] * zr[m] + zi[m] * zi[m];
                vd ss = stepr * stepr + stepi * stepi;
                done[m] |= pz | ((ss <= tol * vmax(zz, vbc(1e-6))) & ~dz);
                near[m] = ss <= (CP_NEAR * CP_NEAR) * vmax(zz, vbc(1e-6));
            }
            if (!act) break;
        }
        for (int m = 0; m < nk; m++) {
            vl act = deg[m] > 2.0;
            bad[m] |= act & ~done[m];
            vd az2 = zr[m] * zr[m] + zi[m] * zi[m];
            vl real = zi[m] * zi[m] <= 1e-18 * vmax(az2, vbc(1e-6));
            best[m] = vsel(act, vmin(best[m], zr[m]), best[m]);
            /* linear deflation by x - zr */
            vd ql[7], qq[7];
            vd b = zero;
            for (int k = 6; k >= 1; k--) { b = c[m][k] + zr[m] * b; ql[k - 1] = b; }
            ql[6] = zero;
            vd u = 2.0 * zr[m], v = -az2, b1 = zero, b2 = zero;
            for (int k = 6; k >= 2; k--) { vd bk = c[m][k] + u * b1 + v * b2; qq[k - 2] = bk; b2 = b1; b1 = bk; }
            qq[5] = zero; qq[6] = zero;
            vl lin = act & real, quad = act & ~real;
            for (int k = 0; k < 7; k++) c[m][k] = vsel(lin, ql[k], vsel(quad, qq[k], c[m][k]));
            deg[m] = deg[m] - vsel(lin, one, zero) - vsel(quad, vbc(2.0), zero);
            /* done as soon as no root of p lies left of the smallest found */
            vl ok = act & ~bad[m] & right_of6(c0[m], best[m] - CP_TAU) & ~right_of6(c0[m], best[m] + CP_TAU);
            cert[m] |= ok;
            deg[m] = vsel(ok | bad[m], zero, deg[m]);
        }
    }
}

/* the last linear or quadratic factor, and the certificate of the result */
static void cp_finish(vd c[][7], vd c0[][7], vd *best, vd *deg, vl *bad, vl *cert, int nk)
{
    const vd zero = vbc(0.0), one = vbc(1.0);
    for (int m = 0; m < nk; m++) {
        vd c0_ = c[m][0], c1 = c[m][1];
        vd disc = c1 * c1 - 4.0 * c0_;
        vd sq = vsqrt(vabs(disc));
        vd q = -0.5 * (c1 + vsel(c1 >= 0.0, sq, -sq));
        vl qz = q == 0.0;
        vd r1 = q, r2 = vsel(qz, zero, c0_ / vsel(qz, one, q));
        vd m2 = vsel(disc >= 0.0, vmin(r1, r2), -0.5 * c1);
        vd m1 = -c0_;
        vl fin2 = (deg[m] == 2.0) | (deg[m] == 1.0);
        best[m] = vsel(fin2, vmin(best[m], vsel(deg[m] == 2.0, m2, m1)), best[m]);
        cert[m] |= fin2 & ~bad[m] & right_of6(c0[m], best[m] - CP_TAU) & ~right_of6(c0[m], best[m] + CP_TAU);
        deg[m] = vsel(fin2, zero, deg[m]);
    }
}

static void minre_cp_k(const vd *const *Ms, int nk, const vd *Lm, vd *res)
{
    enum { KX = 8 };
    vd c[KX][7], c0[KX][7], sc[KX], best[KX], deg[KX];
    vl bad[KX], cert[KX];
    const vd zero = vbc(0.0), one = vbc(1.0);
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
        s = vsel((s > 0.0) & (s < INFINITY), s, one);
        vd is = vrcp(s);
        #pragma GCC unroll 8
        for (int i = 0; i < 6; i++)
            #pragma GCC unroll 8
            for (int j = 0; j < 6; j++) a[m][i][j] = vsel(fin[m], a[m][i][j] * is, zero);
        sc[m] = s;
    }
    CP_T(0);
    hess6_k(a, CPK);
    CP_T(1);
    charpoly6_k(a, c, CPK);
    #pragma GCC unroll 8
    for (int m = 0; m < CPK; m++) {
        #pragma GCC unroll 8
        for (int k = 0; k < 7; k++) c0[m][k] = c[m][k];
        best[m] = vsel(zA[m], zero, vbc(INFINITY)); deg[m] = vsel(zA[m], zero, vbc(6.0)); bad[m] = ~fin[m];
        cert[m] = zA[m];
        CP_STAT(0, 1);
    }
    CP_T(2);
    /* stage 1 on every lane: the first root found is the leftmost on most lanes */
    cp_stages(c, c0, best, deg, bad, cert, CPK, 0, 1);
    CP_T(3);
    /* the other lanes, packed into as few vectors as they fill */
    int src_m[KX * W], src_l[KX * W], nq = 0;
    for (int m = 0; m < CPK; m++)
        for (int l = 0; l < W; l++)
            if (deg[m][l] > 0.0 && !bad[m][l]) { src_m[nq] = m; src_l[nq] = l; nq++; }
    if (nq) {
        int nv = (nq + W - 1) / W;
        vd pc[KX][7], pc0[KX][7], pbest[KX], pdeg[KX];
        vl pbad[KX], pcert[KX];
        for (int v = 0; v < nv; v++) {
            for (int k = 0; k < 7; k++) { pc[v][k] = zero; pc0[v][k] = zero; }
            pbest[v] = vbc(INFINITY); pdeg[v] = zero; pbad[v] = zero > one; pcert[v] = zero > one;
        }
        for (int q = 0; q < nq; q++) {
            int v = q / W, l = q % W, m = src_m[q], sl = src_l[q];
            for (int k = 0; k < 7; k++) { pc[v][k][l] = c[m][k][sl]; pc0[v][k][l] = c0[m][k][sl]; }
            pbest[v][l] = best[m][sl]; pdeg[v][l] = deg[m][sl];
        }
        cp_stages(pc, pc0, pbest, pdeg, pbad, pcert, nv, 1, 4);
        cp_finish(pc, pc0, pbest, pdeg, pbad, pcert, nv);
        for (int q = 0; q < nq; q++) {
            int v = q / W, l = q % W, m = src_m[q], sl = src_l[q];
            best[m][sl] = pbest[v][l]; bad[m][sl] = pbad[v][l]; cert[m][sl] = pcert[v][l];
        }
    }
    CP_T(4);
    /* lanes without a certified result (clustered or multiple eigenvalues,
       where the roots of the characteristic polynomial are ill-conditioned):
       the QR algorithm on the matrix, packed 8 per vector when there are
       several, else one point at a time */
    int fm[KX * W], fl[KX * W], nf = 0;
    for (int m = 0; m < CPK; m++) {
        vl ok = cert[m] & ~bad[m];
#ifdef TASKFN_CP_STATS
        for (int l = 0; l < W; l++) { if (bad[m][l]) CP_STAT(8, 1); else if (!ok[l]) CP_STAT(9, 1); }
#endif
        res[m] = vsel(ok, Lm[m] + sc[m] * best[m], vbc(NAN));
        for (int l = 0; l < W; l++)
            if (!ok[l]) { fm[nf] = m; fl[nf] = l; nf++; }
    }
    if (nf) __atomic_fetch_add(&taskfn_cp_fallbacks_, nf, __ATOMIC_RELAXED);
    if (nf <= 2) {
        for (int q = 0; q < nf; q++) {
            double Ml[36];
            for (int q2 = 0; q2 < 36; q2++) Ml[q2] = Ms[fm[q]][q2][fl[q]];
            res[fm[q]][fl[q]] = min_re_eig6(Ml);
        }
    } else {
        for (int q0 = 0; q0 < nf; q0 += W) {
            vd Mp[36];
            int cnt = nf - q0 < W ? nf - q0 : W;
            for (int l = 0; l < W; l++) {
                int q = q0 + (l < cnt ? l : 0);
                for (int q2 = 0; q2 < 36; q2++) Mp[q2][l] = Ms[fm[q]][q2][fl[q]];
            }
            vd r = min_re_eig6_v(Mp);
            for (int l = 0; l < cnt; l++) {
                int q = q0 + l;
                double v = r[l];
                if (v != v) {   /* the lane QR did not converge: the one-point QR */
                    double Ml[36];
                    for (int q2 = 0; q2 < 36; q2++) Ml[q2] = Ms[fm[q]][q2][fl[q]];
                    v = min_re_eig6(Ml);
                }
                res[fm[q]][fl[q]] = v;
            }
        }
    }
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
                    rank1: tuple[int, ...] = ()) -> str:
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
    r1 = sorted(set(int(k) for k in rank1))
    gen = [k for k in range(K) if k not in r1]
    eig = _LMIN + _VEC_QR + _VEC_CP
    # FMA contraction is allowed in the eigenvalue routines (not in the model)
    eig = re.sub(r"^static ", 'static __attribute__((optimize("fp-contract=fast"))) ', eig, flags=re.M)
    src = f"#define CPK {min(max(len(gen), 1), 8)}   /* matrices per eigenvalue call (compile-time, for unrolling) */\n" + _PRELUDE + eig
    src += f"""
enum {{ DIM = {d}, K = {K}, NGEN = {len(gen)}, NR1 = {len(r1)} }};
#define NP 2   /* blocks of 8 points per OpenMP work item */
/* outputs whose M is rank 1 by construction (min Re eig in closed form), and the others */
static const int R1[{max(len(r1), 1)}] = {{{', '.join(map(str, r1)) or '0'}}};
static const int GEN[{max(len(gen), 1)}] = {{{', '.join(map(str, gen)) or '0'}}};
long taskfn_fallbacks(void) {{ return __atomic_load_n(&taskfn_cp_fallbacks_, __ATOMIC_RELAXED); }}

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
        lmin_sym6_k(mv, 1, lr8);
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
            int fast = !(what & 12);                 /* the default path (not the QR references) */
            int cp = (what & 2) && fast;             /* the characteristic-polynomial path needs lambda_min */
            if ((what & 1) || cp) {{
                int nl = fast ? NGEN : K;
                for (int g0 = 0; g0 < nl; g0 += 8) {{
                    int ng = nl - g0 < 8 ? nl - g0 : 8;
                    const vd *mp[8];
                    vd rg[8];
                    for (int j = 0; j < 8; j++) mp[j] = out[b] + 36 * (fast ? GEN[g0 + (j < ng ? j : 0)] : g0 + (j < ng ? j : 0));
                    lmin_sym6_k(mp, ng, rg);
                    for (int j = 0; j < ng; j++) lm[b][fast ? GEN[g0 + j] : g0 + j] = rg[j];
                }}
                /* rank-1 M = u v^T (a point contact, eq. 25-26): sym M has the eigenvalues
                   (u.v -+ |u||v|)/2 and four zeros, i.e. lambda_min = (tr M - |M|_F)/2 */
                for (int j = 0; fast && j < NR1; j++) {{
                    const vd *Mk = out[b] + 36 * R1[j];
                    vd tr = Mk[0] + Mk[7] + Mk[14] + Mk[21] + Mk[28] + Mk[35], f2 = vbc(0.0);
                    for (int q = 0; q < 36; q++) f2 += Mk[q] * Mk[q];
                    lm[b][R1[j]] = 0.5 * (tr - vsqrt(f2));
                }}
            }} else
                for (int k = 0; k < K; k++) lm[b][k] = vbc(NAN);
            if (cp) {{
                for (int g0 = 0; g0 < NGEN; g0 += 8) {{
                    int ng = NGEN - g0 < 8 ? NGEN - g0 : 8;
                    const vd *mp[8];
                    vd lg[8], rg[8];
                    for (int j = 0; j < 8; j++) {{ int jj = j < ng ? j : 0; mp[j] = out[b] + 36 * GEN[g0 + jj]; lg[j] = lm[b][GEN[g0 + jj]]; }}
                    minre_cp_k(mp, ng, lg, rg);
                    for (int j = 0; j < ng; j++) mr[b][GEN[g0 + j]] = rg[j];
                }}
                /* rank-1 M = u v^T (a point contact, eq. 25-26): its eigenvalues are tr M and five zeros */
                for (int j = 0; j < NR1; j++) {{
                    const vd *Mk = out[b] + 36 * R1[j];
                    vd tr = Mk[0] + Mk[7] + Mk[14] + Mk[21] + Mk[28] + Mk[35];
                    mr[b][R1[j]] = vmin(tr, vbc(0.0));
                }}
            }}
        }}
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
    src = generate_source(F, recip, model_fast_math, rank1=rank_one_outputs(system, F))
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
