/* The FMI-version-independent part of an FMU instance: the state machine, get/set with
 * checks, fixed-step RK4 co-simulation, model exchange, sampled parts, FMU state and
 * directional derivatives. fmi2Functions.c and fmi3Functions.c are thin glue over this. The
 * model is reached through model_info (model_info.h), so this code is the same for every
 * model and compiled once. */
#ifndef CPG_INSTANCE_H
#define CPG_INSTANCE_H

#include <stddef.h>
#include <stdint.h>

#include "model_info.h"

/* Status values shared by FMI 2 and FMI 3 (same numbers in both standards). */
typedef enum { ST_OK = 0, ST_WARNING = 1, ST_DISCARD = 2, ST_ERROR = 3, ST_FATAL = 4 } Status;

/* Modes of the state machine; each FMI function lists the modes it may be called in. */
typedef enum {
    MODE_INSTANTIATED = 1 << 0,
    MODE_INIT = 1 << 1,
    MODE_EVENT = 1 << 2,
    MODE_CONTINUOUS = 1 << 3,
    MODE_STEP = 1 << 4,
    MODE_TERMINATED = 1 << 5
} Mode;

#define MODES_ANY                                                                          \
    (MODE_INSTANTIATED | MODE_INIT | MODE_EVENT | MODE_CONTINUOUS | MODE_STEP | MODE_TERMINATED)
#define MODES_AFTER_INSTANTIATED                                                           \
    (MODE_INIT | MODE_EVENT | MODE_CONTINUOUS | MODE_STEP | MODE_TERMINATED)

typedef enum { IFACE_ME, IFACE_CS } Interface;

/* Bits of Instance.dirty: locals (signals, derivatives) and outputs need recomputing. */
#define DIRTY_LOCALS 1
#define DIRTY_OUTPUTS 2
#define DIRTY_ALL (DIRTY_LOCALS | DIRTY_OUTPUTS)

/* The importer's logger, stored as a generic function pointer (each glue casts it back). */
typedef void (*Callback)(void);

struct Instance;
/* Hands one formatted message to the importer's logger (the FMI version's glue). */
typedef void (*LogFunction)(const struct Instance *inst, Status status, const char *category,
                            const char *message);

/* An FMU state: a copy of the model's data (model_info.size bytes, in data). */
typedef struct FmuStateNode {
    struct FmuStateNode *next;
    int dirty;
    double data[]; /* the ModelData; double keeps it aligned */
} FmuStateNode;

typedef struct Instance {
    /* A live instance: magic is INSTANCE_MAGIC and self points to it (inst_alive); first, so
     * that the check reads the start of whatever the importer passed. */
    uint32_t magic;
    struct Instance *self;
    ModelData *m;      /* the model's data, model_info.size bytes */
    /* The fields of *m the runtime uses (model_info's offsets), set once by inst_new. */
    double *v;         /* every variable, by value reference */
    double *t0;        /* start time */
    uint64_t *sample_k; /* index of the next hit of each sampler */
    double *g;         /* guard flags */
    int *prepared;     /* m's parameter-only subexpressions are current */
    double *jac;       /* nj_rows x nj_cols scratch for the Jacobian */
    double *x0, *acc;  /* nx scratch each for the RK4 step */
    int blocks;        /* states and derivatives are two contiguous blocks of v; if not, */
    double *xs, *dxs;  /* nx each: their contiguous copies */
    Mode mode;
    Interface iface;
    int dirty;      /* DIRTY_* bits: what must be recomputed before it is read */
    int logging_on; /* debug logging of events; errors are always logged */
    int guards_armed; /* ME: the next derivative evaluation starts a step (guards counted) */
    char *name;
    /* The glue's log function, set again by every call's inst_begin: an instance outlives an
     * unload and reload of the library by the importer, and then points to the copy loaded. */
    LogFunction log;
    void *env;      /* the importer's environment pointer */
    Callback logger; /* the importer's logger callback */
    FmuStateNode *states; /* FMU states allocated by this instance */
    struct Instance *next_spare; /* a freed header kept for reuse, see inst_alive */
} Instance;

/* Life cycle. inst_new returns NULL (after logging through log) on a bad token or no memory. */
Instance *inst_new(const char *name, const char *token, Interface iface, int logging_on,
                   LogFunction log, Callback logger, void *env);
void inst_free(Instance *inst);
/* Returns 1 if inst is a live instance made by inst_new: its magic and its pointer to itself,
 * no lock and no process-wide list (a freed instance's header stays allocated, marked dead). */
int inst_alive(const Instance *inst);
void inst_reset(Instance *inst);

void inst_log(const Instance *inst, Status status, const char *category, const char *fmt, ...)
#if defined(__MINGW32__)
    __attribute__((format(gnu_printf, 4, 5))) /* C99 formats: see CPG_STDIO in instance.c */
#elif defined(__GNUC__)
    __attribute__((format(printf, 4, 5)))
#endif
    ;
/* Returns 0 (after logging "fn: illegal call ...") if inst->mode is not in allowed. */
int inst_allowed(const Instance *inst, const char *fn, int allowed);
/* The start of every FMI function: the instance behind the importer's pointer p (its log
 * function set to log), or NULL if p is not a live instance, or (after logging) the call is in
 * a mode outside allowed, or me_only and the instance is not for model exchange. */
Instance *inst_begin(void *p, const char *fn, int allowed, int me_only, LogFunction log);

/* Variables. */
Status inst_get(Instance *inst, const char *fn, const unsigned int vr[], size_t nvr,
                double values[]);
Status inst_set(Instance *inst, const char *fn, const unsigned int vr[], size_t nvr,
                const double values[]);
/* Error for get/set of a type this runtime has no variables of (nvr > 0). */
Status inst_no_such_type(Instance *inst, const char *fn, const unsigned int vr[], size_t nvr);

/* Initialisation. */
Status inst_enter_init(Instance *inst, const char *fn, double start_time);
Status inst_exit_init(Instance *inst, const char *fn);

/* Co-simulation: advance from the current time to t + h with fixed-step RK4. */
Status inst_do_step(Instance *inst, const char *fn, double t, double h);

/* Model exchange. */
/* Performs the hits due now; *states_changed = 1 if that changed a continuous state. */
Status inst_update_discrete(Instance *inst, const char *fn, int *next_defined, double *next,
                            int *states_changed);
Status inst_set_time(Instance *inst, const char *fn, double t);
Status inst_completed_step(Instance *inst, const char *fn);
Status inst_set_states(Instance *inst, const char *fn, const double x[], size_t nx);
Status inst_get_states(Instance *inst, const char *fn, double x[], size_t nx);
Status inst_get_derivatives(Instance *inst, const char *fn, double dx[], size_t nx);
Status inst_get_nominals(Instance *inst, const char *fn, double x[], size_t nx);
Status inst_check_count(Instance *inst, const char *fn, const char *what, size_t n,
                        size_t expected);

/* Directional derivatives: sensitivity = J[unknowns, knowns] * seed. */
Status inst_directional(Instance *inst, const char *fn, const unsigned int unknowns[],
                        size_t nu, const unsigned int knowns[], size_t nk, const double seed[],
                        double sensitivity[]);

/* Adjoint derivatives: sensitivity = J[unknowns, knowns]^T * seed (seed per unknown). */
Status inst_partials(Instance *inst, const char *fn, const unsigned int unknowns[], size_t nu,
                     const unsigned int knowns[], size_t nk, const double seed[],
                     double sensitivity[], int adjoint);

/* FMU state: a copy of ModelData, owned by the instance until freed. */
Status inst_get_state(Instance *inst, const char *fn, void **state);
Status inst_set_state(Instance *inst, const char *fn, void *state);
Status inst_free_state(Instance *inst, const char *fn, void **state);
size_t inst_serialized_size(void);
Status inst_serialize(Instance *inst, const char *fn, void *state, unsigned char buf[],
                      size_t size);
Status inst_deserialize(Instance *inst, const char *fn, const unsigned char buf[], size_t size,
                        void **state);

#endif
