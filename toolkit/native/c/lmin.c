/* taskfn margins library: lambda_min of sym M (eq. 13, 17, 27) on lanes.
   Needs vec.h. */
#define LMK 4   /* matrices per lambda_min call */
/* lambda_min of sym M = (M + M^T)/2 (eq. 13/17) for LMK matrices of W lanes
   at once: Householder tridiagonalisation T of all of them interleaved, then
   Laguerre's method on det(T - xI) (lmin_sym6_k), every step done for all
   matrices so that their dependency chains overlap in the pipeline. In each
   reflection v_(k+1) (the entry that waits for the square root) enters the
   products last and beta (which waits for the division) is applied after
   them, as in charpoly.c's hess6_n. */
static EIG_FN void tri6_k(const vd *const *Ms, int nk, vd d[][6], vd e2[][6], vd *lo_, vd *hi_, vd *scale_)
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
            vd nn = x0 * x0 + sig, nrm = vsqrtf(nn);
            vd alpha = vsel(x0 >= 0.0, -nrm, nrm);
            v[k + 1][m] = x0 - alpha;
            #pragma GCC unroll 8
            for (int i = k + 2; i < n; i++) v[i][m] = AU(k, i)[m];
            vd hv = nn + nrm * vabs(x0);   /* v^T v / 2 = |alpha| (|alpha| + |x0|), nrm from vsqrtf (to an ulp) */
            vl ok = hv > 0.0;
            beta[m] = vsel(ok, vrcp(vsel(ok, hv, vbc(1.0))), vbc(0.0));
            e[k][m] = vsel(ok, alpha, x0);
        }
        #pragma GCC unroll 8
        for (int i = k + 1; i < n; i++)
            #pragma GCC unroll 8
            for (int m = 0; m < LMK; m++) {
                vd s = vbc(0.0);
                #pragma GCC unroll 8
                for (int j = k + 2; j < n; j++) s += AU(i, j)[m] * v[j][m];
                p[i][m] = s + AU(i, k + 1)[m] * v[k + 1][m];
            }
        #pragma GCC unroll 8
        for (int m = 0; m < LMK; m++) {
            vd K = vbc(0.0);
            #pragma GCC unroll 8
            for (int i = k + 1; i < n; i++) K += p[i][m] * v[i][m];
            K = (-0.5 * beta[m] * beta[m]) * K;
            #pragma GCC unroll 8
            for (int i = k + 1; i < n; i++) p[i][m] = K * v[i][m] + beta[m] * p[i][m];   /* the K product (the last ready) fused */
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
static EIG_FN void lmin_sym6_k(const vd *const *Ms, int nk, const vd *start, vd *res)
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
    vd x[KX], sp[KX];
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
        sp[m] = zero;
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
        /* f, f', f'' by the recurrence, each new value's last operation a fused
           multiply-add with the previous value of its own sequence (the terms
           ready earlier grouped first), and the radicand below likewise: the
           iteration's dependency chain shorter (docs/sweeps.md, "Eigenvalues
           in C") */
        #pragma GCC unroll 8
        for (int i = 1; i < n; i++)
            #pragma GCC unroll 8
            for (int m = 0; m < LMK; m++) {
                vd t = d[m][i] - x[m], e = e2[m][i - 1];
                vd p2 = t * p1[m] - e * p0[m];
                vd q2 = t * q1[m] - (p1[m] + e * q0[m]);
                vd r2 = t * r1[m] - (2.0 * q1[m] + e * r0[m]);
                p0[m] = p1[m]; p1[m] = p2; q0[m] = q1[m]; q1[m] = q2; r0[m] = r1[m]; r1[m] = r2;
            }
        /* the step -n / (G - sqrt((n-1)(n H - G^2))) (n = 6, G = f'/f, H = G^2 - f''/f)
           multiplied through by f > 0: -6 f / (f' - sqrt(25 f'^2 - 30 f f'')), one division */
        vd rad[KX], sq[KX];
        vl pz[KX];
        #pragma GCC unroll 8
        for (int m = 0; m < LMK; m++) {
            pz[m] = ~(p1[m] > 0.0);
            /* 25 f'^2 - 30 f f'': the product with f'' (the last ready) written
               first, so that it is the one fused into the subtraction */
            vd fr = 30.0 * p1[m] * r1[m], q25 = 25.0 * q1[m] * q1[m];
            rad[m] = vmax(q25 - fr, zero);
        }
        #pragma GCC unroll 8
        for (int m = 0; m < LMK; m++) sq[m] = vsqrt1(rad[m]);
        #pragma GCC unroll 8
        for (int m = 0; m < LMK; m++) {
            vd den = q1[m] - sq[m];          /* f' < 0 left of every root */
            vl dz = ~(den < 0.0);
            vd step = -6.0 * p1[m] * vrcp1(vsel(dz, vbc(-1.0), den));
            vl live = ~done[m] & ~pz[m] & ~dz;
            vd xn = vmin(x[m] + vsel(live, step, zero), hi[m]);
            /* T is scaled to norm <= 1. Converged: a step below 1e-15, or a step
               s below 1e-6 and 1e-3 of the previous one s', i.e. in the cubic
               regime (a multiple root gives a linear rate, s/s' ~ 0.28): the error
               left, ~K s^3 with K ~ s/s'^3, is below s (s/s')^3 <= 1e-15 */
            vd sn = vabs(xn - x[m]);
            done[m] |= pz[m] | dz | (sn <= 1e-15) | ((sn <= 1e-6) & (sn <= 1e-3 * sp[m]));
            sp[m] = sn;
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
