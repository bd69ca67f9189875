/* taskfn margins library: min Re eig (eq. 12) of 8 matrices by the lane QR.
   Needs vec.h. */
/* min Re eig of 8 general 6x6 matrices at once (lanes; row-major): the
   algorithm of min_re_eig6 in lock-step. Householder Hessenberg reduction,
   then Francis double-shift QR sweeps in which every lane keeps its own
   active block [l, nn]: reflectors outside a lane's block are the identity
   (zero coefficients), deflations and shifts are selected per lane with
   masks. Lanes that need more than MAXITS sweeps for one eigenvalue get
   NAN (the caller recomputes them with LAPACK). */
#define MAXITS 60
/* Householder reduction of 8 matrices (one per lane) to upper Hessenberg form. */
static EIG_FN void hess6(vd a[6][6])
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

static EIG_FN vd min_re_eig6_v(const vd *M)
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
