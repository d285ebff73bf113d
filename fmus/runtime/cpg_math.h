/* cpg_math.h: inline math shared by every generated model.c (FMUs) and the native
 * simulation loop (cpgblocks.native). Written by hand; see docs/fmus.md "The step is cheap". */
#ifndef CPG_MATH_H
#define CPG_MATH_H

#include <math.h>

/* max/min as Python's max(a, b)/min(a, b): no libm call, same values as the Python path. */
static inline double cpg_max(double a, double b) { return b > a ? b : a; }
static inline double cpg_min(double a, double b) { return b < a ? b : a; }

/* tanh(x) given e = exp(2|x|) (a wave of cpg_exp_n; glibc's tanh costs ~3 exp): absolute
 * error below 4e-16, relative below 2e-14 (the odd series to x^9 near 0, truncation below
 * 1e-20 relative). e = inf (|x| > 354) gives 1. */
static inline double cpg_tanh_e(double x, double e) {
    const double ax = fabs(x);
    double r;
    if (ax < 0.015625) {
        const double a2 = ax * ax;
        r = ax * (1.0 + a2 * (-1.0 / 3.0 + a2 * (2.0 / 15.0 + a2 * (-17.0 / 315.0 +
                                                                  a2 * (62.0 / 2835.0)))));
    } else {
        r = 1.0 - 2.0 / (e + 1.0);
    }
    return copysign(r, x);
}

static inline double cpg_tanh(double x) {
    return cpg_tanh_e(x, exp(2.0 * fabs(x)));
}

/* y[i] = exp(x[i]): libmvec's vector exp (two lanes, four with AVX2; within 4 ulp of glibc's
 * exp) when built with CPG_LIBMVEC (and -lmvec), else scalar exp. */
#if defined(CPG_LIBMVEC) && defined(__x86_64__)
/* <immintrin.h> (every intrinsic up to AVX-512) is slow to parse in every file;
 * without AVX2 only the SSE2 types and loads are used. */
#ifdef __AVX2__
#include <immintrin.h>
#else
#include <emmintrin.h>
#endif
__m128d _ZGVbN2v_exp(__m128d x);
#ifdef __AVX2__
__m256d _ZGVdN4v_exp(__m256d x);
#endif
static inline void cpg_exp_n(const double *x, double *y, int n) {
    int i = 0;
#ifdef __AVX2__
    for (; i + 3 < n; i += 4) _mm256_storeu_pd(y + i, _ZGVdN4v_exp(_mm256_loadu_pd(x + i)));
#endif
    for (; i + 1 < n; i += 2) _mm_storeu_pd(y + i, _ZGVbN2v_exp(_mm_loadu_pd(x + i)));
    for (; i < n; i++) y[i] = exp(x[i]);
}
#else
static inline void cpg_exp_n(const double *x, double *y, int n) {
    for (int i = 0; i < n; i++) y[i] = exp(x[i]);
}
#endif

/* y[i] = exp(x[i]), every value from a vector exp of the build (libmvec: eight lanes with
 * AVX-512 for whole eights, else four with AVX2, else two; a tail shorter than a vector padded
 * with zeros), so a value never depends on its place in x or on n: the native path's SIMD lanes
 * and its single runs use it and agree to the bit. Eight lanes give the four-lane exp's values
 * (glibc 2.36; tests/native/test_native_vector_exp.py), and a short wave keeps the four-lane
 * call's lower latency. Scalar exp without CPG_LIBMVEC. The FMUs keep cpg_exp_n. */
#if defined(CPG_LIBMVEC) && defined(__x86_64__)
#ifdef __AVX2__
#define CPG_EXP_W 4
static inline void cpg_exp_w(const double *x, double *y) {
    _mm256_storeu_pd(y, _ZGVdN4v_exp(_mm256_loadu_pd(x)));
}
#else
#define CPG_EXP_W 2
static inline void cpg_exp_w(const double *x, double *y) {
    _mm_storeu_pd(y, _ZGVbN2v_exp(_mm_loadu_pd(x)));
}
#endif
#ifdef __AVX512F__
__m512d _ZGVeN8v_exp(__m512d x);
#endif
static inline void cpg_exp_v(const double *x, double *y, int n) {
    double a[CPG_EXP_W] = {0.0}, b[CPG_EXP_W];
    int i = 0, j;
#ifdef __AVX512F__
    for (; n - i >= 8; i += 8) _mm512_storeu_pd(y + i, _ZGVeN8v_exp(_mm512_loadu_pd(x + i)));
#endif
    for (; n - i >= CPG_EXP_W; i += CPG_EXP_W) cpg_exp_w(x + i, y + i);
    if (i == n) return;
    for (j = 0; i + j < n; j++) a[j] = x[i + j];
    cpg_exp_w(a, b);
    for (j = 0; i + j < n; j++) y[i + j] = b[j];
}
#else
static inline void cpg_exp_v(const double *x, double *y, int n) {
    for (int i = 0; i < n; i++) y[i] = exp(x[i]);
}
#endif

#endif
