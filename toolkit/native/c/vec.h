/* taskfn margins library: lane vectors and their elementary functions.

   Part of the C kernels of toolkit.native.codegen, shipped as package data
   and concatenated (in the order of codegen.KERNEL_FILES) after a short
   generated block of #defines (CPK, TASKFN_DIM, TASKFN_K, ...). Every work
   variable is a vector of W points (GCC vector extensions: one AVX-512
   register holds 8 doubles). */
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

/* FMA contraction is allowed in the eigenvalue routines (never in the model,
   which is compiled with the flags' -ffp-contract) */
#define EIG_FN __attribute__((optimize("fp-contract=fast")))
