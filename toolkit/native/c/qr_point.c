/* taskfn margins library: min Re eig of one general 6x6 (eq. 12), the
   one-point reference (EISPACK hqr). Needs vec.h. */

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
