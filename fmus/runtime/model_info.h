/* What the runtime knows of a model: its tables and sizes as data (model_info), and the
 * functions model.c implements. Nothing here depends on the model's config.h, so the runtime
 * (instance.c, fmi2Functions.c, fmi3Functions.c) is compiled once and linked with every model;
 * model_info.c, compiled with the model's config.h, defines model_info.
 *
 * All variables are double (FMI 2 Real, FMI 3 Float64) and live in one array, indexed by value
 * reference: v[VR_TIME] is the time, v[VR_STEP] the co-simulation internal step.
 */
#ifndef CPG_MODEL_INFO_H
#define CPG_MODEL_INFO_H

#include <stddef.h>
#include <stdint.h>

#include "cpg_prefix.h"

#define VR_TIME 0
#define VR_STEP 1

typedef enum {
    CAUSALITY_INDEPENDENT,
    CAUSALITY_PARAMETER,
    CAUSALITY_INPUT,
    CAUSALITY_OUTPUT,
    CAUSALITY_LOCAL
} Causality;

typedef enum {
    VARIABILITY_FIXED,
    VARIABILITY_TUNABLE,
    VARIABILITY_DISCRETE,
    VARIABILITY_CONTINUOUS
} Variability;

/* One row of the variable table; row i has value reference i. */
typedef struct {
    const char *name;
    Causality causality;
    Variability variability;
    int settable_start; /* 1 if the start value may be set before initialisation */
    double start;
    double min;
    double max;
} ModelVariable;

/* Everything the model computes with (model.h): plain data without pointers, so an FMU state
 * is a copy of its bytes. The runtime sees it only through model_info. */
struct ModelData;
typedef struct ModelData ModelData;

/* The model's tables and sizes (config.h), and where in ModelData the runtime finds the fields
 * it reads and writes. */
typedef struct {
    const char *token; /* the instantiation token (GUID) */
    int nv;            /* variables */
    int nx;            /* continuous states */
    int nj_rows;       /* Jacobian rows: derivatives, then outputs */
    int nj_cols;       /* Jacobian columns: states, then inputs */
    int n_samplers;
    int ng;            /* guards */
    const ModelVariable *variables;      /* nv rows, by value reference */
    const unsigned int *state_vrs;       /* nx */
    const unsigned int *derivative_vrs;  /* nx, in the order of the states */
    const unsigned int *jac_row_vrs;     /* nj_rows */
    const unsigned int *jac_col_vrs;     /* nj_cols */
    const double *sample_periods;        /* n_samplers */
    const unsigned int *guard_vrs;       /* ng: the guards' counters */
    size_t size;       /* sizeof(ModelData) */
    size_t v;          /* offsetof(ModelData, v): double[nv] */
    size_t t0;         /* offsetof(ModelData, t0): double */
    size_t sample_k;   /* offsetof(ModelData, sample_k): uint64_t[n_samplers] */
    size_t g;          /* offsetof(ModelData, g): double[ng] */
    size_t prepared;   /* offsetof(ModelData, prepared): int */
} ModelInfo;

extern const ModelInfo model_info;

/* Implemented by model.c. ------------------------------------------------------------------ */

/* Initialise the discrete state from the parameters (called when initialisation ends). */
void model_init_discrete(ModelData *m);

/* Compute the parameter-only subexpressions m->c (called after parameters change). */
void model_prepare(ModelData *m);

/* Compute the derivatives only (called at every integrator stage), and the guard flags m->g;
 * outputs may be stale. */
void model_derivatives(ModelData *m);

/* Compute the outputs only (what a co-simulation master reads after each step). */
void model_outputs(ModelData *m);

/* Compute outputs, derivatives and locals from time, parameters, inputs, states and the
 * values held by the sampled parts. */
void model_evaluate(ModelData *m);

/* A sample hit of sampler i at the current time: m has just been evaluated; update m->d and
 * the held values in m->v. */
void model_sample(ModelData *m, int i);

/* Checks across variables that a per-variable range cannot express. Return 0 if all is well,
 * else write a message (naming the variable) into msg and return nonzero. */
int model_check(const ModelData *m, char *msg, size_t size);

/* The invariants the sampled parts declare for m->d (fmus/sampled/sampled.h), checked for any
 * state the runtime did not compute itself. Return 0 if all hold, else write a message naming
 * the block, the field, its value and what is allowed into msg and return nonzero. */
int model_check_discrete(const ModelData *m, char *msg, size_t size);

/* Dense Jacobian at the current point, row-major nj_rows x nj_cols: rows jac_row_vrs,
 * columns jac_col_vrs. m has just been evaluated. */
void model_jacobian(const ModelData *m, double *jac);

#endif
