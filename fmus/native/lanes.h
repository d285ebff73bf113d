/* The fixed part of the batch kernels (cpgblocks.native.lanes): LANES members in lockstep, each
 * value a row of LANES doubles. Included by the generated C after loop.h and before the lane
 * functions it generates (stage0_x, stage_x, sampler_inputs_x, discrete_update_x, declared
 * below) and the integrators' lane steps (run_rk4_x, ...). CPG_LANES is chosen when the library
 * is built (cpgblocks.native.build). */
#ifndef CPG_NATIVE_LANES_H
#define CPG_NATIVE_LANES_H

/* where the build does not choose: two doubles, SSE2 */
#ifndef CPG_LANES
#define CPG_LANES 2
#endif
#define LANES CPG_LANES

/* The selections of cpg_math.h as bit masks: the compiler would sink a ternary's division into
 * a branch, and a loop with a branch does not vectorise. Same operations, same values. */
static inline double select_x(int c, double a, double b) {
    uint64_t m = -(uint64_t)c, ia, ib;
    memcpy(&ia, &a, sizeof ia);
    memcpy(&ib, &b, sizeof ib);
    ia = (ia & m) | (ib & ~m);
    memcpy(&a, &ia, sizeof a);
    return a;
}
/* A wave over every lane; not inlined, so the arrays stay plain memory for the lane loops. */
static __attribute__((noinline)) void exp_x(const double *x, double *y, int n) {
    cpg_exp_v(x, y, n);
}
static inline double max_x(double a, double b) { return select_x(b > a, b, a); }
static inline double min_x(double a, double b) { return select_x(b < a, b, a); }
static inline double tanh_e_x(double x, double e) {
    const double ax = fabs(x), a2 = ax * ax;
    const double small = ax * (1.0 + a2 * (-1.0 / 3.0 + a2 * (2.0 / 15.0 + a2 * (-17.0 / 315.0 +
                                                                  a2 * (62.0 / 2835.0)))));
    const double large = 1.0 - 2.0 / (e + 1.0);
    return copysign(select_x(ax < 0.015625, small, large), x);
}

static inline void load_e_x(const Inputs *in, long idx, const int *b, double (*e)[LANES]) {
    for (int i = 0; i < NE; i++)
        for (int l = 0; l < LANES; l++)
            e[i][l] = in->E[in->e_off[i] + idx * in->e_ts[i] + (long)b[l] * in->e_bs[i]];
}

/* One member's column of lane arrays into a scalar row, and back. */
static inline void lane_get(const double (*a)[LANES], int n, int l, double *row) {
    for (int i = 0; i < n; i++) row[i] = a[i][l];
}
static inline void lane_put(double (*a)[LANES], int n, int l, const double *row) {
    for (int i = 0; i < n; i++) a[i][l] = row[i];
}

/* The lane row of value j of the record() layout (states, signals, inputs, held). */
static inline const double *lane_value(int j, const double (*x)[LANES],
                                       const double (*sig)[LANES], const double (*e)[LANES],
                                       const double (*h)[LANES]) {
    if (j < NX) return x[j];
    if (j < NX + NSIG) return sig[j - NX];
    if (j < NX + NSIG + NE) return e[j - NX - NSIG];
    return h[j - NX - NSIG - NE];
}

/* Generated after this header. */
static void sampler_inputs_x(const double (*restrict x)[LANES], const double (*restrict p)[LANES],
    const double (*restrict q)[LANES], const double (*restrict e)[LANES],
    const double (*restrict h)[LANES], double t, double (*restrict sig)[LANES]);
static void discrete_update_x(int i, Mem *m, int l, const double (*x)[LANES],
                              const double (*p)[LANES], const double (*e)[LANES],
                              double (*h)[LANES], const double (*sig)[LANES]);

/* The sample hits at step k of the LANES members b[] (SAMPLE_HITS, loop.h), their sampled
 * blocks updated lane by lane. */
static void hits_x(long k, double dt, const long *periods, Mem *const *m,
                   const double (*x)[LANES], const double (*p)[LANES],
                   const double (*q)[LANES], const Inputs *in, const int *b,
                   double (*h)[LANES], double (*sig)[LANES]) {
    if (NS == 0 || periods == 0) return;
    double e[A1(NE)][LANES];
    SAMPLE_HITS((load_e_x(in, 2 * k, b, e),
                 sampler_inputs_x(x, p, q, (const double (*)[LANES])e,
                                  (const double (*)[LANES])h, k * dt, sig)),
                for (int l = 0; l < LANES; l++)
                    discrete_update_x(i, m[l], l, x, p, (const double (*)[LANES])e, h,
                                      (const double (*)[LANES])sig));
}

#endif
