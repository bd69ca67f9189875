/* taskfn margins library: lane vectors and their elementary functions.

   Part of the C kernels of toolkit.native.codegen, shipped as package data
   and concatenated (in the order of codegen.KERNEL_FILES) after a short
   generated block of #defines (CPK, TASKFN_DIM, TASKFN_K, ...). Every work
   variable is a vector of W points (GCC vector extensions). W is chosen
   here from the compiler's target, so that one vector is one register of
   the CPU the library is built for: 8 doubles with AVX-512, 4 with AVX/AVX2,
   2 with SSE2, NEON or VSX, 1 (scalar code) otherwise.
   -DTASKFN_W=<1|2|4|8> overrides it (tests of every width on one machine). */
#include <math.h>
#include <string.h>
#include <stdint.h>
#ifdef _OPENMP
#include <omp.h>
#endif
#ifndef TASKFN_W
#  if defined(__AVX512F__)
#    define TASKFN_W 8
#  elif defined(__AVX__)
#    define TASKFN_W 4
#  elif defined(__SSE2__) || defined(__ARM_NEON) || defined(__aarch64__) || defined(__VSX__)
#    define TASKFN_W 2
#  else
#    define TASKFN_W 1
#  endif
#endif
#define W TASKFN_W
#if W != 1 && W != 2 && W != 4 && W != 8
#error "TASKFN_W must be 1, 2, 4 or 8"
#endif
/* the width, read by the loader (codegen.CompiledMargins.lanes) */
int taskfn_lanes(void) { return W; }
typedef double vd __attribute__((vector_size(8 * W)));
typedef int64_t vl __attribute__((vector_size(8 * W)));
static inline __attribute__((always_inline)) vd vsel(vl m, vd a, vd b) { return (vd)(((vl)a & m) | ((vl)b & ~m)); }
static inline __attribute__((always_inline)) vd vabs(vd a) { return (vd)((vl)a & 0x7fffffffffffffffLL); }
static inline __attribute__((always_inline)) vd vmax(vd a, vd b) { return vsel(a > b, a, b); }
static inline __attribute__((always_inline)) vd vmin(vd a, vd b) { return vsel(a < b, a, b); }
static inline __attribute__((always_inline)) vd vbc(double x) { vd r; for (int l = 0; l < W; l++) r[l] = x; return r; }
#if defined(__x86_64__) && (W == 8 && defined(__AVX512F__) || W == 4 && defined(__AVX__) || W == 2 && defined(__SSE2__))
#include <immintrin.h>
#endif
/* sin and cos: glibc's libmvec for the width when linked with -lmvec
   (TASKFN_MVEC; codegen falls back to building without it), else per lane */
#if defined(TASKFN_MVEC) && defined(__x86_64__) && W == 8 && defined(__AVX512F__)
extern __m512d _ZGVeN8v_sin(__m512d);
extern __m512d _ZGVeN8v_cos(__m512d);
static inline __attribute__((always_inline)) vd vsin(vd a) { return (vd)_ZGVeN8v_sin((__m512d)a); }
static inline __attribute__((always_inline)) vd vcos(vd a) { return (vd)_ZGVeN8v_cos((__m512d)a); }
#elif defined(TASKFN_MVEC) && defined(__x86_64__) && W == 4 && defined(__AVX2__)
extern __m256d _ZGVdN4v_sin(__m256d);
extern __m256d _ZGVdN4v_cos(__m256d);
static inline __attribute__((always_inline)) vd vsin(vd a) { return (vd)_ZGVdN4v_sin((__m256d)a); }
static inline __attribute__((always_inline)) vd vcos(vd a) { return (vd)_ZGVdN4v_cos((__m256d)a); }
#elif defined(TASKFN_MVEC) && defined(__x86_64__) && W == 2 && defined(__SSE2__)
extern __m128d _ZGVbN2v_sin(__m128d);
extern __m128d _ZGVbN2v_cos(__m128d);
static inline __attribute__((always_inline)) vd vsin(vd a) { return (vd)_ZGVbN2v_sin((__m128d)a); }
static inline __attribute__((always_inline)) vd vcos(vd a) { return (vd)_ZGVbN2v_cos((__m128d)a); }
#else
static inline __attribute__((always_inline)) vd vsin(vd a) { vd r; for (int l = 0; l < W; l++) r[l] = sin(a[l]); return r; }
static inline __attribute__((always_inline)) vd vcos(vd a) { vd r; for (int l = 0; l < W; l++) r[l] = cos(a[l]); return r; }
#endif
#if defined(__x86_64__) && W == 8 && defined(__AVX512F__)
static inline __attribute__((always_inline)) vd vsqrt(vd a) { return (vd)_mm512_sqrt_pd((__m512d)a); }
/* eigenvalue routines only (never the model): 1/x and sqrt(x) from the
   14-bit hardware estimates refined by two Newton steps (relative error
   ~2^-52, 1-2 ulp), several times cheaper than vdivpd / vsqrtpd. The
   callers never pass x = 0 in a lane whose result they use. */
static inline __attribute__((always_inline)) vd vrcp(vd x) {
    vd r = (vd)_mm512_rcp14_pd((__m512d)x);
    r = r + r * (1.0 - x * r);
    r = r + r * (1.0 - x * r);
    return r;
}
/* ~2^-28 relative: for iteration steps only, whose precision does not
   limit the result's (the root is where p vanishes, evaluated exactly) */
static inline __attribute__((always_inline)) vd vrcp1(vd x) {
    vd r = (vd)_mm512_rcp14_pd((__m512d)x);
    return r + r * (1.0 - x * r);
}
static inline __attribute__((always_inline)) vd vsqrt1(vd x) {
    vd r = (vd)_mm512_rsqrt14_pd((__m512d)x);
    r = r * (1.5 - 0.5 * x * r * r);
    return vsel(x > 0.0, x * r, vbc(0.0));
}
static inline __attribute__((always_inline)) vd vsqrtf(vd x) {
    vd r = (vd)_mm512_rsqrt14_pd((__m512d)x);
    r = r * (1.5 - 0.5 * x * r * r);
    r = r * (1.5 - 0.5 * x * r * r);
    vd s = x * r;
    s = s + 0.5 * r * (x - s * s);   /* one correction on the root itself */
    return vsel(x > 0.0, s, vbc(0.0));
}
#else
/* no double-precision estimate instructions below AVX-512: the exact
   operations (vsqrtpd / sqrtpd / fsqrt, one per register) */
#  if defined(__x86_64__) && W == 4 && defined(__AVX__)
static inline __attribute__((always_inline)) vd vsqrt(vd a) { return (vd)_mm256_sqrt_pd((__m256d)a); }
#  elif defined(__x86_64__) && W == 2 && defined(__SSE2__)
static inline __attribute__((always_inline)) vd vsqrt(vd a) { return (vd)_mm_sqrt_pd((__m128d)a); }
#  else
static inline __attribute__((always_inline)) vd vsqrt(vd a) { vd r; for (int l = 0; l < W; l++) r[l] = sqrt(a[l]); return r; }
#  endif
static inline __attribute__((always_inline)) vd vrcp(vd x) { return 1.0 / x; }
static inline __attribute__((always_inline)) vd vsqrtf(vd x) { return vsqrt(x); }
static inline __attribute__((always_inline)) vd vrcp1(vd x) { return 1.0 / x; }
static inline __attribute__((always_inline)) vd vsqrt1(vd x) { return vsqrt(x); }
#endif
static inline __attribute__((always_inline)) vd vtan(vd a) { vd r; for (int l = 0; l < W; l++) r[l] = tan(a[l]); return r; }
static inline __attribute__((always_inline)) vd vatan2(vd a, vd b) { vd r; for (int l = 0; l < W; l++) r[l] = atan2(a[l], b[l]); return r; }
static inline __attribute__((always_inline)) vd vexp(vd a) { vd r; for (int l = 0; l < W; l++) r[l] = exp(a[l]); return r; }
static inline __attribute__((always_inline)) vd vlog(vd a) { vd r; for (int l = 0; l < W; l++) r[l] = log(a[l]); return r; }
static inline __attribute__((always_inline)) vd vpow(vd a, vd b) { vd r; for (int l = 0; l < W; l++) r[l] = pow(a[l], b[l]); return r; }
static inline __attribute__((always_inline)) vd vasin(vd a) { vd r; for (int l = 0; l < W; l++) r[l] = asin(a[l]); return r; }
static inline __attribute__((always_inline)) vd vacos(vd a) { vd r; for (int l = 0; l < W; l++) r[l] = acos(a[l]); return r; }
static inline __attribute__((always_inline)) vd vatan(vd a) { vd r; for (int l = 0; l < W; l++) r[l] = atan(a[l]); return r; }
static inline __attribute__((always_inline)) vd vfabs(vd a) { return vabs(a); }

/* any lane of a mask set (every lane of a mask is 0 or all ones: the sign
   bits tell; one instruction on x86 instead of a lane-by-lane reduction) */
#if defined(__x86_64__) && W == 8 && defined(__AVX512F__)
static inline __attribute__((always_inline)) int anyl(vl m) { return _mm512_test_epi64_mask((__m512i)m, (__m512i)m) != 0; }
#elif defined(__x86_64__) && W == 4 && defined(__AVX__)
static inline __attribute__((always_inline)) int anyl(vl m) { return _mm256_movemask_pd((__m256d)m) != 0; }
#elif defined(__x86_64__) && W == 2 && defined(__SSE2__)
static inline __attribute__((always_inline)) int anyl(vl m) { return _mm_movemask_pd((__m128d)m) != 0; }
#else
static inline __attribute__((always_inline)) int anyl(vl m) { int a = 0; for (int l = 0; l < W; l++) a |= m[l] != 0; return a; }
#endif
#define LM_MAXIT 40

/* FMA contraction is allowed in the eigenvalue routines (never in the model,
   which is compiled with the flags' -ffp-contract) */
#define EIG_FN __attribute__((optimize("fp-contract=fast")))
