/* The model's side of the interface: its data, sized by its config.h.
 *
 * A model is two files, config.h and model.c. config.h is written by cpgblocks from the
 * model's declaration: sizes, value references, the variable table and the discrete state of
 * its sampled parts. model.c holds only the model's own equations (the functions declared in
 * model_info.h); model_info.c turns config.h into the data the runtime reads.
 */
#ifndef CPG_MODEL_H
#define CPG_MODEL_H

#include "config.h"
#include "model_info.h"

/* Arrays declared with these sizes are never empty (C99 forbids zero-length arrays). */
#define NX_ALLOC (NX > 0 ? NX : 1)
#define NS_ALLOC (N_SAMPLERS > 0 ? N_SAMPLERS : 1)
#define NJR_ALLOC (NJ_ROWS > 0 ? NJ_ROWS : 1)
#define NJC_ALLOC (NJ_COLS > 0 ? NJ_COLS : 1)
#define NC_ALLOC (NC > 0 ? NC : 1)
#define NG_ALLOC (NG > 0 ? NG : 1)

/* Everything the model computes with. Plain data without pointers: the FMU state is a copy. */
struct ModelData {
    double v[NV];                    /* every variable, by value reference */
    DiscreteState d;                 /* the discrete state of the sampled parts (config.h) */
    double t0;                       /* start time: sample hits are at t0 + k * period */
    uint64_t sample_k[NS_ALLOC];     /* index of the next hit of each sampler */
    double c[NC_ALLOC];              /* parameter-only subexpressions, see model_prepare */
    double g[NG_ALLOC];              /* 1 while guard i engages (set with the derivatives) */
    int prepared;                    /* c is up to date with the parameters */
};

#endif
