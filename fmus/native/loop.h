/* The fixed part of the native simulation loop (cpgblocks.native), included by the generated
 * C after its model functions: hoist, stage0, stage, sampler_inputs, discrete_init,
 * discrete_update, the sizes NX ... NS, DEPS and the types DiscreteState and Mem. The
 * integrators' steps (run_rk4, ...) are generated from their tableaux after this header. */
#ifndef CPG_NATIVE_LOOP_H
#define CPG_NATIVE_LOOP_H

/* The external inputs on the half-step grid: value i of member b at grid index idx. */
typedef struct {
    const double *E; const long *e_off; const long *e_ts; const long *e_bs;
} Inputs;

static inline void load_e(const Inputs *in, long idx, int b, double *e) {
    for (int i = 0; i < NE; i++)
        e[i] = in->E[in->e_off[i] + idx * in->e_ts[i] + (long)b * in->e_bs[i]];
}

/* The sample hits at step k (periods: each sampled block's, in steps; both the expanding
 * function's), in diagram order: for each block i due, EVALUATE (the sampled blocks' inputs,
 * one expression) and then UPDATE (block i). The inputs are evaluated again only when a block
 * depends on a held output updated since the last evaluation (DEPS: bit masks of the earlier
 * blocks each one reads). One definition for one member (hits) and for LANES of them (hits_x,
 * lanes.h), expanded in place in each: the same code as written out twice. */
#define SAMPLE_HITS(EVALUATE, UPDATE)                                                          \
    do {                                                                                       \
        int fresh = 0;                                                                         \
        uint64_t changed = 0;                                                                  \
        for (int i = 0; i < NS; i++) {                                                         \
            if (k % periods[i]) continue;                                                      \
            if (!fresh || (DEPS[i] & changed)) {                                               \
                EVALUATE;                                                                      \
                fresh = 1;                                                                     \
                changed = 0;                                                                   \
            }                                                                                  \
            UPDATE;                                                                            \
            changed |= (i < 63) ? (1ULL << i) : ~0ULL;                                         \
        }                                                                                      \
    } while (0)

/* The sample hits at step k of member b (SAMPLE_HITS). */
static void hits(long k, double dt, const long *periods, Mem *m,
                 const double *x, const double *p, const double *q,
                 const Inputs *in, int b, double *h, double *sig) {
    if (NS == 0 || periods == 0) return;
    double e[A1(NE)];
    SAMPLE_HITS((load_e(in, 2 * k, b, e), sampler_inputs(x, p, q, e, h, k * dt, sig)),
                discrete_update(i, m, x, p, e, h, sig));
}

static inline void record(double *REC, long T, int nb, int b, long row, int nrec,
                          const int *rec_idx, const double *x, const double *sig,
                          const double *e, const double *h) {
    double all[A1(NALL)];
    memcpy(all, x, sizeof(double) * NX);
    if (NSIG) memcpy(all + NX, sig, sizeof(double) * NSIG);
    if (NE) memcpy(all + NX + NSIG, e, sizeof(double) * NE);
    if (NH) memcpy(all + NX + NSIG + NE, h, sizeof(double) * NH);
    for (int r = 0; r < nrec; r++) REC[((long)r * T + row) * nb + b] = all[rec_idx[r]];
}

static inline int finite_all(const double *x) {
    double z = 0.0;
    for (int i = 0; i < NX; i++) z += x[i] * 0.0;
    return z == z;
}

typedef struct {
    int nb; long k0; long k1; long n_total; double dt;
    double *X; const double *P; double *H; Mem *M;
    Inputs in;
    const long *periods;
    double *REC; long T; int nrec; const int *rec_idx; int rec_every;
    long long *G; long *bad;
} Run;

/* G holds NG counts (steps on which each guard engaged, summed over members), then NG first
 * steps + 1 (0: never engaged): gf of one call, steps k0..k1-1 of some members, merged as the
 * earliest over calls and members. */
static inline void merge_first_guards(const Run *r, const long long *gf) {
    for (int j = 0; j < NG; j++) {
        long long *f = r->G + NG + j;
        if (gf[j] && (!*f || gf[j] < *f)) *f = gf[j];
    }
}

/* One call's counts gc and first steps gf (the single and paired members' steps). */
static inline void add_guards(const Run *r, const long long *gc, const long long *gf) {
    for (int j = 0; j < NG; j++) r->G[j] += gc[j];
    merge_first_guards(r, gf);
}

/* After the last step: the hits at n_total, then the last row. */
static void finish(const Run *r, int b, double *x, const double *p, const double *q,
                   double *h, Mem *m) {
    double sig[A1(NSIG)], e[A1(NE)], dx[A1(NX)];
    int g[A1(NG)];
    long k = r->n_total;
    hits(k, r->dt, r->periods, m, x, p, q, &r->in, b, h, sig);
    if (k % r->rec_every == 0 && r->nrec) {
        load_e(&r->in, 2 * k, b, e);
        stage0(x, p, q, e, h, k * r->dt, sig, dx, g);
        record(r->REC, r->T, r->nb, b, k / r->rec_every, r->nrec, r->rec_idx, x, sig, e, h);
    }
}

#endif
