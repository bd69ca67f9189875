/* taskfn margins library: the driver (exported symbols taskfn_margins,
   taskfn_eig, taskfn_dim, taskfn_nout, taskfn_fallbacks). Needs vec.h,
   qr_point.c, lmin.c, qr_lanes.c, charpoly.c and the generated block of
   toolkit.native.codegen.generate_source:

     TASKFN_DIM, TASKFN_K             length of theta, number of outputs M_k
     TASKFN_NGEN, TASKFN_NR1          general and rank-1 outputs (counts)
     TASKFN_R1, TASKFN_GEN            their indices (array initialisers, at least one entry)
     TASKFN_NGA, TASKFN_GA            general outputs that are not combinations
     TASKFN_NGB, TASKFN_GB            combinations started from Weyl's bound,
     TASKFN_CBN, TASKFN_CBP, TASKFN_CBW   their number of parts, parts, weights
     TASKFN_NPART                     most parts of a combination
     TASKFN_ALLK                      0, 1, ..., K-1

   and the model function, which replaces the placeholder line further down
   (the only text substitution). */

/* the bits of taskfn_margins' argument `what` (toolkit.native.codegen._what_bits) */
#define WANT_LMIN 1        /* lambda_min(sym M) */
#define WANT_MINRE 2       /* min Re eig(M): by the characteristic polynomial unless */
#define MINRE_QR_POINT 4   /*   ... the one-point QR (reference; all outputs general) */
#define MINRE_QR_LANES 8   /*   ... the lane QR (reference; all outputs general) */
/* the modes of taskfn_eig's argument `vector` */
#define EIG_QR_POINT 0
#define EIG_QR_LANES 1
#define EIG_CHARPOLY 2

enum { DIM = TASKFN_DIM, K = TASKFN_K, NGEN = TASKFN_NGEN, NR1 = TASKFN_NR1 };
#ifndef TASKFN_NP
#define TASKFN_NP (32 / W)
#endif
#define NP TASKFN_NP   /* blocks of W points per OpenMP work item (32 points) */
/* outputs whose M is rank 1 by construction (min Re eig in closed form), and the others */
static const int R1[TASKFN_NR1 > 0 ? TASKFN_NR1 : 1] = TASKFN_R1;
static const int GEN[TASKFN_NGEN > 0 ? TASKFN_NGEN : 1] = TASKFN_GEN;
long taskfn_fallbacks(void) { return __atomic_load_n(&taskfn_cp_fallbacks_, __ATOMIC_RELAXED); }
/* lambda_min: the general outputs that are not combinations (GA), then the
   combinations (GB), each from Weyl's bound over its parts CBP with weights CBW */
static const int GA[TASKFN_NGA > 0 ? TASKFN_NGA : 1] = TASKFN_GA;
static const int GB[TASKFN_NGB > 0 ? TASKFN_NGB : 1] = TASKFN_GB;
static const int ALLK[TASKFN_K] = TASKFN_ALLK;
static const int CBN[TASKFN_NGB > 0 ? TASKFN_NGB : 1] = TASKFN_CBN;
static const int CBP[TASKFN_NGB > 0 ? TASKFN_NGB : 1][TASKFN_NPART] = TASKFN_CBP;
static const double CBW[TASKFN_NGB > 0 ? TASKFN_NGB : 1][TASKFN_NPART] = TASKFN_CBW;
enum { NGA = TASKFN_NGA, NGB = TASKFN_NGB };

/* lambda_min of the outputs ks[0..nks-1] of the NP blocks, LMK matrices per
   call (from the starts st when given) */
static void lmin_list(vd out[][K * 36], vd lm[][K], const int *ks, int nks, vd st[][K])
{
    int tot = NP * nks;
    for (int q0 = 0; q0 < tot; q0 += LMK) {
        const vd *mp[8];
        vd s8[8], rg[8];
        int cnt = tot - q0 < LMK ? tot - q0 : LMK;
        for (int j = 0; j < LMK; j++) {
            int q = q0 + (j < cnt ? j : 0), b = q / nks, k = ks[q % nks];
            mp[j] = out[b] + 36 * k;
            s8[j] = st ? st[b][k] : vbc(0.0);
        }
        lmin_sym6_k(mp, cnt, st ? s8 : NULL, rg);
        for (int j = 0; j < cnt; j++) { int q = q0 + j; lm[q / nks][ks[q % nks]] = rg[j]; }
    }
}

/* the model (generated from the CasADi Function): static void model(const vd *in, vd *out) */
@MODEL@

int taskfn_dim(void) { return DIM; }
int taskfn_nout(void) { return K; }

int taskfn_eig(const double *M, long n, double *lmin, double *minre, int vector)
{
    for (long i = 0; i < n; i++) {
        vd Mv[36];
        for (int q = 0; q < 36; q++) Mv[q] = vbc(M[i * 36 + q]);
        vd lr[1];
        const vd *mv[8] = {Mv, Mv, Mv, Mv, Mv, Mv, Mv, Mv};
        vd lr8[8];
        lmin_sym6_k(mv, 1, NULL, lr8);
        lr[0] = lr8[0];
        lmin[i] = lr[0][0];
        if (vector == EIG_CHARPOLY) {
            const vd *mp[8] = {Mv, Mv, Mv, Mv, Mv, Mv, Mv, Mv};
            vd r[8], l8[8];
            for (int j = 0; j < 8; j++) l8[j] = lr[0];
            minre_cp_k(mp, 1, l8, r);
            minre[i] = r[0][0];
        } else
            minre[i] = vector != EIG_QR_POINT ? min_re_eig6_v(Mv)[0] : min_re_eig6(M + i * 36);
    }
    return 0;
}

int taskfn_margins(const double *theta, long n, double *lmin, double *minre, double *Mout, int nthreads, int what)
{
    long nblk = (n + W - 1) / W;
    long bad = 0;
#ifdef _OPENMP
    if (nthreads > 0) omp_set_num_threads(nthreads);
#endif
    long npair = (nblk + NP - 1) / NP;
#ifdef _OPENMP
#pragma omp parallel for schedule(dynamic, 8) reduction(+:bad)
#endif
    for (long g = 0; g < npair; g++) {
        vd out[NP][K * 36];
        vd lm[NP][K], mr[NP][K];
        cp_pool pool;   /* the lanes whose min Re eig search goes on after the block pass, over the NP blocks */
        pool.n = 0; pool.nf = 0;
        long b0 = g * NP;
        {   /* the next work item's theta (most often this thread's next): prefetched a whole item ahead */
            long q0 = (b0 + NP) * W * DIM, q1 = q0 + NP * W * DIM;
            if (q1 > n * DIM) q1 = n * DIM;
            for (long q = q0; q < q1; q += 8) __builtin_prefetch(theta + q, 0, 3);   /* one per 64-byte line */
        }
        int nb = nblk - b0 < NP ? (int)(nblk - b0) : NP;
        int fast = !(what & (MINRE_QR_POINT | MINRE_QR_LANES));   /* the default path (not the QR references) */
        CP_T0();
        int cp = (what & WANT_MINRE) && fast;   /* the characteristic-polynomial path needs lambda_min */
        for (int b = 0; b < NP; b++) {
            long i0 = (b0 + (b < nb ? b : 0)) * W;
            int cnt = (n - i0) < W ? (int)(n - i0) : W;
            vd in[DIM > 0 ? DIM : 1];
#if defined(__x86_64__) && W == 8 && defined(__AVX512F__)
            if (cnt == W) {   /* a full block: one gather per parameter */
                const __m512i gi = _mm512_set_epi64(7 * DIM, 6 * DIM, 5 * DIM, 4 * DIM, 3 * DIM, 2 * DIM, DIM, 0);
                for (int j = 0; j < DIM; j++) in[j] = (vd)_mm512_i64gather_pd(gi, theta + i0 * DIM + j, 8);
            } else
#elif defined(__x86_64__) && W == 4 && defined(__AVX2__)
            if (cnt == W) {   /* a full block: one gather per parameter */
                const __m256i gi = _mm256_set_epi64x(3 * DIM, 2 * DIM, DIM, 0);
                for (int j = 0; j < DIM; j++) in[j] = (vd)_mm256_i64gather_pd(theta + i0 * DIM + j, gi, 8);
            } else
#endif
            for (int j = 0; j < DIM; j++)
                for (int l = 0; l < W; l++)
                    in[j][l] = theta[(i0 + (l < cnt ? l : cnt - 1)) * DIM + j];
            model(in, out[b]);
        }
        CP_T(8);
        if ((what & WANT_LMIN) || cp) {
            if (fast) {
                lmin_list(out, lm, GA, NGA, NULL);
                /* rank-1 M = u v^T (a point contact, eq. 25-26): sym M has the eigenvalues
                   (u.v -+ |u||v|)/2 and four zeros, i.e. lambda_min = (tr M - |M|_F)/2 */
                for (int b = 0; b < NP; b++)
                    for (int j = 0; j < NR1; j++) {
                        const vd *Mk = out[b] + 36 * R1[j];
                        vd tr = Mk[0] + Mk[7] + Mk[14] + Mk[21] + Mk[28] + Mk[35], f2 = vbc(0.0);
                        for (int q = 0; q < 36; q++) f2 += Mk[q] * Mk[q];
                        lm[b][R1[j]] = 0.5 * (tr - vsqrt(f2));
                    }
                if (NGB) {
                    /* a combination M = sum kappa_i M_i (eq. 14), kappa_i >= 0: by Weyl's
                       inequality lambda_min(sym M) >= sum kappa_i lambda_min(sym M_i),
                       a start much closer than Gershgorin's bound (2-4 Laguerre
                       steps instead of 9-13 for the insertion of the default system) */
                    vd st[NP][K];
                    for (int b = 0; b < NP; b++)
                        for (int j = 0; j < NGB; j++) {
                            vd w = vbc(0.0);
                            for (int p = 0; p < CBN[j]; p++) w += CBW[j][p] * lm[b][CBP[j][p]];
                            st[b][GB[j]] = w;
                        }
                    lmin_list(out, lm, GB, NGB, st);
                }
            } else
                lmin_list(out, lm, ALLK, K, NULL);
        } else
            for (int b = 0; b < NP; b++)
                for (int k = 0; k < K; k++) lm[b][k] = vbc(NAN);
        CP_T(9);
        if (cp) {
            /* min Re eig of the general outputs: the reductions and polynomials of
               all NP blocks, then their first searches (charpoly.c, minre_cp_prep
               and minre_cp_search: each phase's code runs for NP blocks in a row) */
            enum { NG8 = (NGEN + 7) / 8 };
            cp_block CB[NP][NG8 > 0 ? NG8 : 1];
            for (int b = 0; b < NP; b++)
                for (int g0 = 0; g0 < NGEN; g0 += 8) {
                    int ng = NGEN - g0 < 8 ? NGEN - g0 : 8;
                    const vd *mp[8];
                    vd lg[8];
                    for (int j = 0; j < 8; j++) { int jj = j < ng ? j : 0; mp[j] = out[b] + 36 * GEN[g0 + jj]; lg[j] = lm[b][GEN[g0 + jj]]; }
                    minre_cp_prep(mp, ng, lg, &CB[b][g0 / 8]);
                }
            for (int b = 0; b < NP; b++) {
                for (int g0 = 0; g0 < NGEN; g0 += 8) {
                    int ng = NGEN - g0 < 8 ? NGEN - g0 : 8;
                    vd *rp[8];
                    for (int j = 0; j < 8; j++) rp[j] = &mr[b][GEN[g0 + (j < ng ? j : 0)]];
                    minre_cp_search(&CB[b][g0 / 8], rp, &pool);   /* the lanes it leaves are finished by cp_flush below */
                }
                /* rank-1 M = u v^T (a point contact, eq. 25-26): its eigenvalues are tr M and five zeros */
                for (int j = 0; j < NR1; j++) {
                    const vd *Mk = out[b] + 36 * R1[j];
                    vd tr = Mk[0] + Mk[7] + Mk[14] + Mk[21] + Mk[28] + Mk[35];
                    mr[b][R1[j]] = vmin(tr, vbc(0.0));
                }
            }
        }
        if (cp) cp_flush(&pool);
        CP_T(10);
        for (int k = 0; k < K; k++) {
            if ((what & WANT_MINRE) && !(what & MINRE_QR_POINT) && !(what & MINRE_QR_LANES)) {
                /* computed above (characteristic polynomial) */
            } else if ((what & WANT_MINRE) && !(what & MINRE_QR_POINT)) {
                for (int b = 0; b < NP; b++) mr[b][k] = min_re_eig6_v(out[b] + k * 36);
            } else
                for (int b = 0; b < NP; b++) mr[b][k] = vbc(NAN);
        }
        for (int b = 0; b < nb; b++) {
            long i0 = (b0 + b) * W;
            int cnt = (n - i0) < W ? (int)(n - i0) : W;
#if defined(__x86_64__) && W == 8 && defined(__AVX512F__)
            if (cnt == W && !Mout && !(what & MINRE_QR_POINT)) {   /* a full block: one scatter per output and quantity */
                const __m512i idx = _mm512_set_epi64(7 * K, 6 * K, 5 * K, 4 * K, 3 * K, 2 * K, K, 0);
                for (int k = 0; k < K; k++) {
                    _mm512_i64scatter_pd(lmin + i0 * K + k, idx, (__m512d)lm[b][k], 8);
                    vd v = (what & WANT_MINRE) ? mr[b][k] : vbc(NAN);
                    if (what & WANT_MINRE) bad += __builtin_popcount(_mm512_cmp_pd_mask((__m512d)v, (__m512d)v, _CMP_UNORD_Q));
                    _mm512_i64scatter_pd(minre + i0 * K + k, idx, (__m512d)v, 8);
                }
                continue;
            }
#endif
            for (int k = 0; k < K; k++)
                for (int l = 0; l < cnt; l++) {
                    double Ml[36];
                    if (Mout || (what & MINRE_QR_POINT))   /* one point's matrix, only when needed */
                        for (int q = 0; q < 36; q++) Ml[q] = out[b][k * 36 + q][l];
                    double v = (what & WANT_MINRE) ? ((what & MINRE_QR_POINT) ? min_re_eig6(Ml) : mr[b][k][l]) : NAN;
                    if ((what & WANT_MINRE) && v != v) bad++;
                    lmin[(i0 + l) * K + k] = lm[b][k][l];
                    minre[(i0 + l) * K + k] = v;
                    if (Mout)
                        for (int q = 0; q < 36; q++) Mout[((i0 + l) * K + k) * 36 + q] = Ml[q];
                }
        }
    }
    return (int)bad;
}
