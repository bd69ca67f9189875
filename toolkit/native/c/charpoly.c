/* taskfn margins library: min Re eig (eq. 12) from the characteristic
   polynomial, certified by Routh-Hurwitz tests. Needs vec.h, qr_point.c,
   qr_lanes.c and CPK (generated: matrices per call). */
/* min Re eig of nk general 6x6 matrices at once (nk <= 8 matrices, W lanes
   each), from the characteristic polynomial: A = (M - L I)/s with L =
   lambda_min(sym M) <= min Re eig (field of values), so every root of
   det(zI - A) has Re z >= 0 and they are O(1); Householder Hessenberg
   form of A, its characteristic polynomial by the Hessenberg recurrence,
   roots by Laguerre's method (starts: cp_start) with forward deflation
   (linear for a real root, quadratic for a complex pair; each lane has its
   own degree), min Re. The result is certified by Routh-Hurwitz tests on
   p(alpha - s): no root left of best - CP_TAU, some root left of best +
   CP_TAU. minre_cp_search does the first search of a call's matrices (their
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
unsigned long long cp_t_[16];   /* TSC cycles per section (index: the CP_T calls) */
#define CP_T0() unsigned long long cp_t0_ = __rdtsc()
#define CP_T(i) do { unsigned long long t_ = __rdtsc(); cp_t_[i] += t_ - cp_t0_; cp_t0_ = t_; } while (0)
#else
#define CP_T0() ((void)0)
#define CP_T(i) ((void)0)
#endif

/* hess6 for nk (1 or 2, a compile-time constant after inlining) matrices
   at once, every step done for both before the next, so that their
   dependency chains overlap; two rather than all CPK of a call: with four
   interleaved the code spills the registers and the reductions took
   1.25-1.3x as long with 4 and 2 lanes (AVX2, SSE2), 1.2x with 8 (AVX-512)
   (TSC sections, default system, 2026-12-24, with and without
   -falign-functions=64) */
static EIG_FN inline __attribute__((always_inline)) void hess6_n(vd a[][6][6], const int nk)
{
    /* A <- P A P with P = I - beta v v^T applied as one rank-2 update,
       a_ij -= v_i r'_j + w_i v_j (r = beta v^T A, w = beta A v,
       r' = r - (beta v^T w) v), each element written once per step; the
       zeros below the subdiagonal are not stored (only the Hessenberg part
       is read afterwards). Ordered for a short dependency chain per step:
       v_(k+1), the one entry that waits for the square root, enters the
       products v^T A and A v last; beta = 1 / (v^T v / 2), which waits for
       the division, is applied to the finished products (and
       beta v^T w = beta^2 v^T A v); v^T v / 2 = |alpha| (|alpha| + |x0|),
       one operation after the root, which needs nrm from vsqrtf (to an ulp,
       never vsqrt1) (docs/sweeps.md, "Eigenvalues in C") */
    enum { n = 6, KX = 2 };
    #pragma GCC unroll 8
    for (int k = 0; k < n - 2; k++) {
        vd v[KX][n], beta[KX], alpha[KX], x0s[KX];
        vl oks[KX];
        #pragma GCC unroll 8
        for (int m = 0; m < nk; m++) {
            vd sig = vbc(0.0);
            #pragma GCC unroll 8
            for (int i = k + 2; i < n; i++) sig += a[m][i][k] * a[m][i][k];
            vl ok = sig > 0.0;
            vd x0 = a[m][k + 1][k];
            vd nn = x0 * x0 + sig, nrm = vsqrtf(nn);
            vd al = vsel(x0 >= 0.0, -nrm, nrm);
            v[m][k + 1] = x0 - al;
            #pragma GCC unroll 8
            for (int i = k + 2; i < n; i++) v[m][i] = a[m][i][k];
            vd hv = nn + nrm * vabs(x0);   /* v^T v / 2 */
            beta[m] = vsel(ok, vrcp(vsel(ok, hv, vbc(1.0))), vbc(0.0));
            alpha[m] = al; x0s[m] = x0; oks[m] = ok;
        }
        #pragma GCC unroll 8
        for (int m = 0; m < nk; m++) {
            vd r[n], w[n], q = vbc(0.0);
            #pragma GCC unroll 8
            for (int j = k + 1; j < n; j++) {
                vd t = vbc(0.0);
                #pragma GCC unroll 8
                for (int i = k + 2; i < n; i++) t += v[m][i] * a[m][i][j];
                r[j] = t + v[m][k + 1] * a[m][k + 1][j];
            }
            #pragma GCC unroll 8
            for (int i = 0; i < n; i++) {
                vd t = vbc(0.0);
                #pragma GCC unroll 8
                for (int j = k + 2; j < n; j++) t += a[m][i][j] * v[m][j];
                w[i] = t + a[m][i][k + 1] * v[m][k + 1];
            }
            #pragma GCC unroll 8
            for (int j = k + 1; j < n; j++) q += r[j] * v[m][j];
            vd gn = -(beta[m] * beta[m]) * q;   /* -beta v^T w */
            #pragma GCC unroll 8
            for (int j = k + 1; j < n; j++) r[j] = gn * v[m][j] + beta[m] * r[j];   /* the gn product (the last ready) fused */
            #pragma GCC unroll 8
            for (int i = 0; i < n; i++) w[i] *= beta[m];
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
/* out of line (their code alignment is then the flags' -falign-functions) */
#if CPK >= 2
static EIG_FN __attribute__((noinline)) void hess6_2(vd a[][6][6]) { hess6_n(a, 2); }
#endif
#if CPK & 1
static EIG_FN __attribute__((noinline)) void hess6_1(vd a[][6][6]) { hess6_n(a, 1); }
#endif


/* the characteristic polynomial of the Hessenberg matrix a (ascending
   coefficients c, monic) by the Hessenberg recurrence over its leading
   principal submatrices; one matrix per call (four interleaved spilled the
   registers: the section with the starts took 1.8x as long on AVX2, TSC
   sections) */
static EIG_FN __attribute__((noinline)) void charpoly6(vd a[6][6], vd c[7])
{
    vd P[7][7];
    P[0][0] = vbc(1.0);
    #pragma GCC unroll 8
    for (int k = 1; k <= 6; k++) {
        /* P_k = (z - a_(k-1,k-1)) P_(k-1) - sum_i f_i P_(i-1), f_i = a_(i-1,k-1) prod_(l=i)^(k-1) a_(l,l-1):
           (sum over i = 1 .. k-1) the older P_(i-1) terms summed first, P_(k-1)'s
           last, so that each P_k waits for P_(k-1) by one fused multiply-add and
           one addition (were up to k fused multiply-adds) */
        vd f[6], prod = vbc(1.0);
        #pragma GCC unroll 8
        for (int i = k - 1; i >= 1; i--) { prod *= a[i][i - 1]; f[i] = prod * a[i - 1][k - 1]; }
        #pragma GCC unroll 8
        for (int j = 0; j <= k; j++) {
            vd t = vbc(0.0);
            #pragma GCC unroll 8
            for (int i = 1; i < k; i++)
                if (j < i) t -= f[i] * P[i - 1][j];
            if (j < k) t -= a[k - 1][k - 1] * P[k - 1][j];
            if (j >= 1) t += P[k - 1][j - 1];
            P[k][j] = t;
        }
    }
    #pragma GCC unroll 8
    for (int j = 0; j <= 6; j++) c[j] = P[6][j];
}


/* Hurwitz tests of q(s) = p(alpha - s) (p ascending, degree 6, monic) at
   alpha = best -+ CP_TAU for the polynomial c: ok_[0] (minus) and ok_[1]
   (plus) = all roots of p have Re > alpha. One Taylor shift to best
   (t_k = p^(k)(best)/k!), then each side to first order in CP_TAU
   (t_k + (k+1) t_(k+1) (-+CP_TAU); the second-order term, ~CP_TAU^2, is far
   below rounding); the Routh array division-free (each new row scaled by
   the previous pivot, which is positive whenever the test can still pass,
   so that the signs are those of the classical array; the magnitudes stay
   far from overflow for O(1) roots). One polynomial per call, the callers
   looping over theirs with unrolling off (GCC still peels a two-trip loop);
   four interleaved spilled the registers: the stage's deflation and tests
   took 1.1-1.5x as long on AVX2 (TSC sections, two runs) */
static EIG_FN inline __attribute__((always_inline)) void right_of6_pm(const vd c[7], vd best, vl ok_[2])
{
    vd t[7];
    #pragma GCC unroll 7
    for (int k = 0; k < 7; k++) t[k] = c[k];
    #pragma GCC unroll 6
    for (int i = 0; i < 6; i++)
        #pragma GCC unroll 6
        for (int k = 5; k >= i; k--) t[k] += best * t[k + 1];
    /* t: p(best + s); descending coefficients of p(best -+ tau - s) */
    #pragma GCC unroll 2
    for (int q = 0; q < 2; q++) {
        vd d = vbc(q ? CP_TAU : -CP_TAU);
        vd a[7];
        #pragma GCC unroll 7
        for (int k = 0; k < 7; k++) {
            vd tk = k < 6 ? t[k] + (double)(k + 1) * t[k + 1] * d : t[6];
            a[6 - k] = (k & 1) ? -tk : tk;
        }
        vl o = a[0] > 0.0;
        #pragma GCC unroll 7
        for (int k = 1; k < 7; k++) o &= a[k] > 0.0;
        /* the Routh array's rows below (a0 a2 a4 a6) and (a1 a3 a5), only
           their entries that are not structurally zero (lengths 3 2 2 1 1),
           each row times the pivot of the row above: their first entries
           (b1 c1 d1 e1 f1, with a1) must be positive */
        vd b1 = a[1] * a[2] - a[0] * a[3], b2 = a[1] * a[4] - a[0] * a[5], b3 = a[1] * a[6];
        vd c1 = b1 * a[3] - a[1] * b2, c2 = b1 * a[5] - a[1] * b3;
        vd d1 = c1 * b2 - b1 * c2, d2 = c1 * b3;
        vd e1 = d1 * c2 - c1 * d2;
        vd f1 = e1 * d2;
        ok_[q] = o & (b1 > 0.0) & (c1 > 0.0) & (d1 > 0.0) & (e1 > 0.0) & (f1 > 0.0);
    }
}

/* Laguerre start for the lanes in `fresh`: r = |c0 / c1|, Newton's estimate
   of the distance to the nearest root. A polynomial's first search starts
   from r (-1 + 2.5 i): the leftmost root is reached first on 89 % of lanes
   (86 % from r (-1 + i), 79-84 % from 0), and 85 % of lanes converge within
   4 iterations (80 % from r (-1 + i)) (default system, 10^5 random points);
   later searches, on the deflated polynomial, from 2 i r: 93-98 % of the
   remaining lanes (89-90 % from i |z1|) (numpy prototype, default system) */
static EIG_FN inline __attribute__((always_inline)) void cp_start(const vd c[7], int first, vl fresh, vd *zr, vd *zi)
{
    const vd one = vbc(1.0);
    vd c1 = vabs(c[1]);
    vd r = vabs(c[0]) * vrcp(vsel(c1 > 0.0, c1, one));
    r = vsel(c1 > 0.0, vmin(vmax(r, vbc(1e-4)), vbc(10.0)), one);
    *zr = vsel(fresh, first ? -r : vbc(0.0), *zr);
    *zi = vsel(fresh, first ? 2.5 * r : 2.0 * r, *zi);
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
static EIG_FN inline __attribute__((always_inline)) void cp_stage(vd c[][7], vd c0[][7], vd *best, vd *deg, vl *bad, vl *cert,
                                                           vd *zr, vd *zi, vl *moving, const int NK, const int maxit, const int keep)
{
    enum { KX = CP_KX };
    const vd zero = vbc(0.0), one = vbc(1.0);
    vl done[KX], near[KX], act[KX];
    CP_FOR { act[m] = deg[m] > 2.0; done[m] = ~act[m]; near[m] = done[m] & ~done[m]; }
    CP_STAT(3, NK);
    CP_T0();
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
            /* every live lane is close to its root: Newton steps (quadratic, a third
               of the work; the divisions' steps grouped as in the Laguerre branch below) */
            vd b0[KX], b1[KX], b2[KX], d1[KX], d2[KX];
            CP_FOR { b1[m] = zero; b2[m] = zero; d1[m] = zero; d2[m] = zero; }
            #pragma GCC unroll 7
            for (int k = 6; k >= 0; k--)
                CP_FOR {
                    vd bk = (c[m][k] + v[m] * b2[m]) + u[m] * b1[m];
                    if (k >= 2) { vd d0 = (bk + v[m] * d2[m]) + u[m] * d1[m]; d2[m] = d1[m]; d1[m] = d0; }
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
            /* p, p', p'' at z by repeated division by x^2 - u x - v (real); each
               step as (c_k + v b_(k+2)) + u b_(k+1): GCC keeps the order and fuses
               each product into the running sum, so only the last fused
               multiply-add waits for the previous step (the dependency chain of
               the divisions half as long; docs/sweeps.md, "Eigenvalues in C") */
            vd b[KX][7], d[KX][5], b1[KX], b2[KX], e1[KX], e2[KX];
            CP_FOR { b1[m] = zero; b2[m] = zero; }
            #pragma GCC unroll 7
            for (int k = 6; k >= 0; k--)
                CP_FOR { vd bk = (c[m][k] + v[m] * b2[m]) + u[m] * b1[m]; b[m][k] = bk; b2[m] = b1[m]; b1[m] = bk; }
            CP_FOR { b1[m] = zero; b2[m] = zero; }
            #pragma GCC unroll 5
            for (int k = 4; k >= 0; k--)
                CP_FOR { vd dk = (b[m][k + 2] + v[m] * b2[m]) + u[m] * b1[m]; d[m][k] = dk; b2[m] = b1[m]; b1[m] = dk; }
            CP_FOR { e1[m] = zero; e2[m] = zero; }
            #pragma GCC unroll 3
            for (int k = 2; k >= 0; k--)
                CP_FOR { vd ek = (d[m][k + 2] + v[m] * e2[m]) + u[m] * e1[m]; e2[m] = e1[m]; e1[m] = ek; }
            /* the Laguerre step n / (G +- sqrt(W)), G = p'/p, W = (n-1)((n-1) G^2 - n p''/p),
               computed with every term multiplied by p t (t^2 = (|W'| + |Re W'|)/2 below),
               so that one division is left: step = n p t / (t p' +- t S'), with
               W' = p^2 W = (n-1)((n-1) p'^2 - n p p'') and S' = sqrt(W') = (t, Im W'/(2t))
               or (|Im W'|/(2t), +-t) (principal root), whose product with t needs no division */
            vd Pr[KX], Pi[KX], Dr1[KX], Di1[KX], Wr[KX], Wi[KX], rw[KX], t[KX];
            CP_FOR {
                vd E0 = e1[m], E1 = e2[m];
                vd pr = b[m][0] - b[m][1] * zr[m], pi = b[m][1] * zi[m];
                vd qr = d[m][0] - d[m][1] * zr[m], qi = d[m][1] * zi[m];
                vd q2r = E0 - E1 * zr[m], q2i = E1 * zi[m];
                vd tz = 2.0 * zi[m];                              /* 2z - u = i tz */
                vd dpr = b[m][1] - tz * qi, dpi = tz * qr;        /* p' = i tz Q + b1 */
                vd qpr = d[m][1] - tz * q2i, qpi = tz * q2r;      /* Q' = i tz Q2 + d1 */
                vd d2r = 2.0 * qr - 2.0 * tz * qpi, d2i = 2.0 * qi + 2.0 * tz * qpr;  /* p'' = 2Q + 2 i tz Q' */
                pz[m] = (pr == 0.0) & (pi == 0.0);
                vd n = deg[m], n1 = n - 1.0;
                vd PPr = dpr * dpr - dpi * dpi, PPi = 2.0 * dpr * dpi;           /* p'^2 */
                vd QQr = pr * d2r - pi * d2i, QQi = pr * d2i + pi * d2r;         /* p p'' */
                Wr[m] = n1 * (n1 * PPr - n * QQr); Wi[m] = n1 * (n1 * PPi - n * QQi);
                Pr[m] = pr; Pi[m] = pi; Dr1[m] = dpr; Di1[m] = dpi;
            }
            /* complex sqrt of W' */
            CP_FOR rw[m] = vsqrt1(Wr[m] * Wr[m] + Wi[m] * Wi[m]);
            CP_FOR t[m] = vsqrt1(0.5 * (rw[m] + vabs(Wr[m])));
            CP_FOR {
                vl tz0 = t[m] == 0.0;                              /* W' = 0: S' = 0 and no factor t */
                vd tt = 0.5 * (rw[m] + vabs(Wr[m])), h = 0.5 * vabs(Wi[m]);   /* t^2, |Im W'|/2 */
                vd sr = vsel(Wr[m] >= 0.0, tt, h), si = vsel(Wr[m] >= 0.0, 0.5 * Wi[m], vsel(Wi[m] >= 0.0, tt, -tt));   /* t S' */
                vd f = vsel(tz0, one, t[m]);
                vd gr = f * Dr1[m], gi = f * Di1[m];               /* t p' */
                vd ar = gr + sr, ai = gi + si, br = gr - sr, bi = gi - si;
                vd na = ar * ar + ai * ai, nb = br * br + bi * bi;
                vl usea = na >= nb;
                vd Dr = vsel(usea, ar, br), Di = vsel(usea, ai, bi), DD = vsel(usea, na, nb);
                dz[m] = ~(DD > 0.0) | ~(DD < INFINITY);
                vd iD = deg[m] * vrcp1(vsel(dz[m], one, DD));
                vd Nr = f * Pr[m], Ni = f * Pi[m];                 /* t p: step = n t p conj(D) / |D|^2 */
                stepr[m] = (Nr * Dr + Ni * Di) * iD; stepi[m] = (Ni * Dr - Nr * Di) * iD;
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
    CP_T(6);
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
    _Pragma("GCC unroll 1") for (int m = 0; m < NK; m++) right_of6_pm(c0[m], best[m], rok + 2 * m);
    CP_FOR {
        vl ok = fin[m] & ~bad[m] & rok[2 * m] & ~rok[2 * m + 1];
        cert[m] |= ok;
        deg[m] = vsel(ok | bad[m], zero, deg[m]);
    }
    CP_T(7);
}

/* the last linear or quadratic factor, and the certificate of the result */
static EIG_FN inline __attribute__((always_inline)) void cp_finish(vd c[][7], vd c0[][7], vd *best, vd *deg, vl *bad, vl *cert, const int NK)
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
    _Pragma("GCC unroll 1") for (int m = 0; m < NK; m++) right_of6_pm(c0[m], best[m], rok + 2 * m);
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

static EIG_FN inline void cp_pool_fallback(cp_pool *P, const vd *M, int l, vd *dst, int dl)
{
    int q = P->nf++;
    P->fM[q] = M; P->fl[q] = l; P->fdst[q] = dst; P->fdl[q] = dl;
}

/* one search (one stage) for the pool's vectors v0 .. v0+NK-1, and the last
   factor of the lanes it leaves at degree 1 or 2 */
static EIG_FN inline __attribute__((always_inline)) void cp_pool_pass(cp_pool *P, int v0, const int NK)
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
static EIG_FN void cp_flush(cp_pool *P)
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

/* one call's state between the two phases of the block pass: its matrices
   (Ms[0..nk-1] used), their scaled polynomials and the searches' state */
typedef struct {
    const vd *Ms[CPK];
    int nk;
    vd c[CPK][7], c0[CPK][7], sc[CPK], best[CPK], deg[CPK], zr[CPK], zi[CPK], Lm[CPK];
    vl bad[CPK], cert[CPK];
} cp_block;

/* min Re eig of the nk <= CPK matrices Ms (W lanes each; Ms[nk..CPK-1] are
   read but not used) with Lm = lambda_min(sym M): the block pass, in two
   phases. minre_cp_prep: the reduction, characteristic polynomial and
   start of each matrix, into B. The driver runs it for all blocks of a
   work item before their minre_cp_search, so that each phase's code runs
   for NP blocks in a row (together they are about the size of the L1
   instruction cache; docs/sweeps.md, "Eigenvalues in C"). */
static EIG_FN void minre_cp_prep(const vd *const *Ms, int nk, const vd *Lm, cp_block *B)
{
    enum { KX = CPK };
    const vd zero = vbc(0.0), one = vbc(1.0);
    B->nk = nk;
    for (int m = 0; m < CPK; m++) B->Ms[m] = Ms[m];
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
        B->sc[m] = vsel((s > 0.0) & (s < INFINITY), s, one);
        B->Lm[m] = Lm[m];
    }
    CP_T(0);
    /* the reduction and the characteristic polynomial of M - L I, whose
       coefficients are then scaled to those of A = (M - L I)/s:
       c_k(A) = c_k(M - L I) s^(k-6) (both are homogeneous in the matrix) */
#if CPK >= 2
    #pragma GCC unroll 1
    for (int m0 = 0; m0 + 1 < CPK; m0 += 2) hess6_2(a + m0);
#endif
#if CPK & 1
    hess6_1(a + CPK - 1);   /* an odd count: the last matrix alone */
#endif
    CP_T(1);
    #pragma GCC unroll 1
    for (int m = 0; m < CPK; m++) charpoly6(a[m], B->c[m]);
    #pragma GCC unroll 8
    for (int m = 0; m < CPK; m++) {
        vd is = vrcp(B->sc[m]), f = is;
        #pragma GCC unroll 6
        for (int k = 5; k >= 0; k--) { B->c[m][k] = vsel(fin[m], B->c[m][k] * f, zero); f *= is; }
        #pragma GCC unroll 8
        for (int k = 0; k < 7; k++) B->c0[m][k] = B->c[m][k];
        B->best[m] = vsel(zA[m], zero, vbc(INFINITY)); B->deg[m] = vsel(zA[m], zero, vbc(6.0)); B->bad[m] = ~fin[m];
        B->cert[m] = zA[m];
        cp_start(B->c[m], 1, zero == zero, B->zr + m, B->zi + m);
        CP_STAT(0, 1);
    }
    CP_T(2);
}

/* the block pass's second phase: the first search of B's matrices; the
   results it certifies go to *res[m] (m < B->nk), the other lanes to the
   pool P, whose cp_flush writes theirs. P is flushed here when it could
   overflow, so B's matrices and the res vectors must stay valid until the
   caller's last cp_flush. */
static EIG_FN void minre_cp_search(cp_block *B, vd *const *res, cp_pool *P)
{
    enum { KX = CPK };
    vl moving[KX];
    if (P->n > (CP_PV - CPK) * W || P->nf > (CP_PV - CPK) * W) cp_flush(P);
    CP_T0();
    /* the first search, capped at CP_K1 iterations: most lanes converge in
       4-5, and the slow ones would hold up all CPK x W */
    cp_stage(B->c, B->c0, B->best, B->deg, B->bad, B->cert, B->zr, B->zi, moving, CPK, CP_K1, 1);
    CP_T(3);
    for (int m = 0; m < B->nk; m++) {
        vl ok = B->cert[m] & ~B->bad[m];
        *res[m] = vsel(ok, B->Lm[m] + B->sc[m] * B->best[m], vbc(NAN));
        if (!anyl(~ok)) continue;
        for (int l = 0; l < W; l++) {
            if (ok[l]) continue;
            if (B->bad[m][l] || !(B->deg[m][l] > 0.0)) { cp_pool_fallback(P, B->Ms[m], l, res[m], l); continue; }
            int q = P->n++, v = q / W, pl = q % W;
            for (int k = 0; k < 7; k++) { P->c[v][k][pl] = B->c[m][k][l]; P->c0[v][k][pl] = B->c0[m][k][l]; }
            P->best[v][pl] = B->best[m][l]; P->deg[v][pl] = B->deg[m][l];
            P->zr[v][pl] = B->zr[m][l]; P->zi[v][pl] = B->zi[m][l];
            P->fresh[v][pl] = moving[m][l] ? 0 : -1;
            P->bad[v][pl] = 0; P->cert[v][pl] = 0;
            P->L[v][pl] = B->Lm[m][l]; P->s[v][pl] = B->sc[m][l];
            P->dst[q] = res[m]; P->dl[q] = l; P->pM[q] = B->Ms[m]; P->pl[q] = l;
        }
    }
}

/* both phases for one call (taskfn_eig) */
static EIG_FN void minre_cp_a(const vd *const *Ms, int nk, const vd *Lm, vd *const *res, cp_pool *P)
{
    cp_block B;
    minre_cp_prep(Ms, nk, Lm, &B);
    minre_cp_search(&B, res, P);
}

/* min Re eig of nk matrices, every lane finished on return */
static EIG_FN void minre_cp_k(const vd *const *Ms, int nk, const vd *Lm, vd *res)
{
    cp_pool P;
    P.n = 0; P.nf = 0;
    vd *rp[CPK];
    for (int m = 0; m < CPK; m++) rp[m] = res + m;
    minre_cp_a(Ms, nk, Lm, rp, &P);
    cp_flush(&P);
}
