/* The native library's exported functions (cpgblocks.native.simulate calls them through
 * ctypes), included last by the generated C: after the integrators' steps and run_method,
 * run_method_x2 and run_method_x, the switches over the method codes generated from the method
 * table (cpgblocks.core.run.METHODS). */
#ifndef CPG_NATIVE_DISPATCH_H
#define CPG_NATIVE_DISPATCH_H

EXPORT long cpg_mem_size(void) { return (long)sizeof(Mem); }
EXPORT int cpg_sizes(int *out) {
    out[0] = NX; out[1] = NP; out[2] = NE; out[3] = NH; out[4] = NSIG; out[5] = NG;
    out[6] = NS; out[7] = NQ;
    return 8;
}
#ifdef CPG_SINGLE
EXPORT int cpg_lanes(void) { return 1; }
#else
EXPORT int cpg_lanes(void) { return LANES; }
#endif

EXPORT void cpg_init(int nb, const double *P, double *H, Mem *M) {
    for (int b = 0; b < nb; b++) discrete_init(M + b, P + (long)b * NP, H + (long)b * NH);
}

/* Steps k0..k1-1 of every member; at k1 == n_total also the final hits and row. Returns the
 * number of members that became non-finite (bad[b] = step + 1). */
EXPORT int cpg_run(int method, int nb, long k0, long k1, long n_total, double dt,
                   double *X, const double *P, double *H, Mem *M,
                   const double *E, const long *e_off, const long *e_ts, const long *e_bs,
                   const long *periods,
                   double *REC, long T, int nrec, const int *rec_idx, int rec_every,
                   long long *G, long *bad) {
    Run r = {nb, k0, k1, n_total, dt, X, P, H, M, {E, e_off, e_ts, e_bs}, periods,
             REC, T, nrec, rec_idx, rec_every, G, bad};
    int nbad = 0;
    int b = 0;
    while (b < nb) {  /* LANES members at a time (run_*_x), then two by two (run_*_x2) */
        if (bad[b]) { b++; continue; }
#ifndef CPG_SINGLE
        int c, group[LANES], n = 0;
        for (c = b; c < nb && n < LANES; c++)
            if (!bad[c]) group[n++] = c;
        if (n == LANES) {
            run_method_x(method, &r, group);
            for (int l = 0; l < LANES; l++) nbad += bad[group[l]] != 0;
            b = c;
            continue;
        }
        for (c = b + 1; c < nb && bad[c]; c++) {}
        if (c < nb) {
            run_method_x2(method, &r, b, c);
            nbad += (bad[b] != 0) + (bad[c] != 0);
            b = c + 1;
            continue;
        }
#endif
        run_method(method, &r, b);
        nbad += bad[b] != 0;
        b++;
    }
    return nbad;
}

/* Every signal of every member at step k (for sampled blocks run from Python). */
EXPORT void cpg_evaluate(int nb, long k, double dt, const double *X, const double *P,
                         const double *H, const double *E, const long *e_off,
                         const long *e_ts, const long *e_bs, double *SIG) {
    Inputs in = {E, e_off, e_ts, e_bs};
    double q[A1(NQ)], e[A1(NE)], dx[A1(NX)];
    int g[A1(NG)];
    for (int b = 0; b < nb; b++) {
        const double *p = P + (long)b * NP;
        hoist(p, q);
        load_e(&in, 2 * k, b, e);
        stage0(X + (long)b * NX, p, q, e, H + (long)b * NH, k * dt, SIG + (long)b * A1(NSIG),
               dx, g);
    }
}

#endif
