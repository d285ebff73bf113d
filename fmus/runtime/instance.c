/* The FMI-version-independent runtime. See instance.h. */
/* MinGW: C99 printf formats (%zu) in vsnprintf, as on every other platform. */
#if defined(__MINGW32__) && !defined(__USE_MINGW_ANSI_STDIO)
#define __USE_MINGW_ANSI_STDIO 1
#endif

#include "instance.h"

#include <math.h>
#if defined(_WIN32)
#define WIN32_LEAN_AND_MEAN
#define NOMINMAX
#include <windows.h>
#else
#include <pthread.h>
#endif
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* The model, as data (model_info.h). */
#define MI model_info

/* A field of a ModelData at its offset in model_info. */
#define FIELD(m, type, offset) ((type *)(void *)((char *)(m) + MI.offset))

/* ---- which pointers are live instances ---- */

/* No process-wide registry: an importer may unload and reload the library between two calls
 * on one instance (the new copy's static data knows nothing of it), and a registry costs a
 * lock and a scan on every call. An instance carries a magic number and a pointer to itself,
 * as the Reference FMUs' instances do; a freed instance keeps its header, marked dead, on a
 * list of headers for the next instantiation, so that a call on a freed pointer reads
 * allocated memory and is refused. That list is touched only by instantiate and free. */
#define INSTANCE_MAGIC 0x63706762u /* "cpgb" */
#define INSTANCE_DEAD 0x64656164u  /* "dead" */

#if defined(_WIN32)
static SRWLOCK spare_lock = SRWLOCK_INIT;
#define LOCK_SPARE() AcquireSRWLockExclusive(&spare_lock)
#define UNLOCK_SPARE() ReleaseSRWLockExclusive(&spare_lock)
#else
static pthread_mutex_t spare_lock = PTHREAD_MUTEX_INITIALIZER;
#define LOCK_SPARE() pthread_mutex_lock(&spare_lock)
#define UNLOCK_SPARE() pthread_mutex_unlock(&spare_lock)
#endif
static Instance *spare = NULL; /* dead headers, linked through next_spare */

int inst_alive(const Instance *inst) {
    return inst && inst->magic == INSTANCE_MAGIC && inst->self == inst;
}

static Instance *header_new(void) {
    Instance *inst;
    LOCK_SPARE();
    inst = spare;
    if (inst) spare = inst->next_spare;
    UNLOCK_SPARE();
    if (inst) {
        memset(inst, 0, sizeof *inst);
        return inst;
    }
    return calloc(1, sizeof *inst);
}

static void header_free(Instance *inst) {
    memset(inst, 0, sizeof *inst);
    inst->magic = INSTANCE_DEAD;
    LOCK_SPARE();
    inst->next_spare = spare;
    spare = inst;
    UNLOCK_SPARE();
}

#if defined(__GNUC__)
/* The dead headers go with the library (dlclose, exit); the live instances are the
 * importer's. */
__attribute__((destructor)) static void spare_release(void) {
    while (spare) {
        Instance *next = spare->next_spare;
        free(spare);
        spare = next;
    }
}
#endif

/* ---- logging and the state machine ---- */

static const char *mode_name(Mode mode) {
    switch (mode) {
    case MODE_INSTANTIATED: return "instantiated";
    case MODE_INIT: return "initialization mode";
    case MODE_EVENT: return "event mode";
    case MODE_CONTINUOUS: return "continuous-time mode";
    case MODE_STEP: return "step mode";
    case MODE_TERMINATED: return "terminated";
    }
    return "unknown";
}

void inst_log(const Instance *inst, Status status, const char *category, const char *fmt, ...) {
    char message[1024];
    va_list args;
    if (!inst || !inst->log) return;
    if (status < ST_WARNING && !inst->logging_on) return;
    va_start(args, fmt);
    vsnprintf(message, sizeof message, fmt, args);
    va_end(args);
    inst->log(inst, status, category, message);
}

#define LOG_ERROR(inst, ...) inst_log((inst), ST_ERROR, "logStatusError", __VA_ARGS__)

int inst_allowed(const Instance *inst, const char *fn, int allowed) {
    if (inst->mode & allowed) return 1;
    LOG_ERROR(inst, "%s: illegal call in %s", fn, mode_name(inst->mode));
    return 0;
}

Instance *inst_begin(void *p, const char *fn, int allowed, int me_only, LogFunction log) {
    Instance *inst = p;
    if (!inst_alive(inst)) return NULL;
    inst->log = log; /* this copy of the library's, should the importer have reloaded it */
    if (!inst_allowed(inst, fn, allowed)) return NULL;
    if (me_only && inst->iface != IFACE_ME) {
        LOG_ERROR(inst, "%s: not available for co-simulation", fn);
        return NULL;
    }
    return inst;
}

/* ---- life cycle ---- */

static void set_defaults(Instance *inst) {
    memset(inst->m, 0, MI.size);
    for (int i = 0; i < MI.nv; i++) inst->v[i] = MI.variables[i].start;
    inst->mode = MODE_INSTANTIATED;
    inst->dirty = DIRTY_ALL;
    inst->guards_armed = 0;
}

static size_t at_least_1(int n) { return n > 0 ? (size_t)n : 1; }

/* The model's data and the scratch arrays, with the pointers to their fields. */
static int allocate(Instance *inst) {
    const size_t njac = at_least_1(MI.nj_rows) * at_least_1(MI.nj_cols);
    const size_t nx = at_least_1(MI.nx);
    inst->m = calloc(1, MI.size);
    inst->jac = calloc(njac + 4 * nx, sizeof(double));
    if (!inst->m || !inst->jac) return 0;
    inst->x0 = inst->jac + njac;
    inst->acc = inst->x0 + nx;
    inst->xs = inst->acc + nx;
    inst->dxs = inst->xs + nx;
    inst->v = FIELD(inst->m, double, v);
    inst->t0 = FIELD(inst->m, double, t0);
    inst->sample_k = FIELD(inst->m, uint64_t, sample_k);
    inst->g = FIELD(inst->m, double, g);
    inst->prepared = FIELD(inst->m, int, prepared);
    inst->blocks = 1;
    for (int i = 0; i < MI.nx; i++)
        inst->blocks &= MI.state_vrs[i] == MI.state_vrs[0] + (unsigned int)i &&
                        MI.derivative_vrs[i] == MI.derivative_vrs[0] + (unsigned int)i;
    return 1;
}

static void release(Instance *inst) {
    free(inst->m);
    free(inst->jac);
    free(inst->name);
    header_free(inst);
}

Instance *inst_new(const char *name, const char *token, Interface iface, int logging_on,
                   LogFunction log, Callback logger, void *env) {
    Instance probe; /* for logging before allocation succeeds */
    Instance *inst;
    memset(&probe, 0, sizeof probe);
    probe.name = (char *)(name ? name : "?");
    probe.log = log;
    probe.logger = logger;
    probe.env = env;
    if (!name || !name[0]) {
        LOG_ERROR(&probe, "instantiate: missing instance name");
        return NULL;
    }
    if (!token || strcmp(token, MI.token) != 0) {
        LOG_ERROR(&probe, "instantiate: token \"%s\" does not match this FMU's \"%s\"",
                  token ? token : "(null)", MI.token);
        return NULL;
    }
    inst = header_new();
    if (!inst || !(inst->name = malloc(strlen(name) + 1)) || !allocate(inst)) {
        if (inst) release(inst);
        LOG_ERROR(&probe, "instantiate: out of memory");
        return NULL;
    }
    strcpy(inst->name, name);
    inst->iface = iface;
    inst->logging_on = logging_on;
    inst->log = log;
    inst->logger = logger;
    inst->env = env;
    set_defaults(inst);
    inst->self = inst;
    inst->magic = INSTANCE_MAGIC;
    return inst;
}

void inst_free(Instance *inst) {
    if (!inst_alive(inst)) return; /* not live: a double free or a foreign pointer */
    while (inst->states) {
        FmuStateNode *next = inst->states->next;
        free(inst->states);
        inst->states = next;
    }
    release(inst);
}

void inst_reset(Instance *inst) { set_defaults(inst); }

/* ---- variables ---- */

static void prepare(Instance *inst) {
    if (!*inst->prepared) {
        model_prepare(inst->m);
        *inst->prepared = 1;
    }
}

static void evaluate(Instance *inst) {
    prepare(inst);
    if (inst->dirty & DIRTY_LOCALS) {
        model_evaluate(inst->m);
        inst->dirty = 0;
    }
}

/* Only the outputs (cheaper than evaluate when nothing else is read). */
static void evaluate_outputs(Instance *inst) {
    prepare(inst);
    if (inst->dirty & DIRTY_OUTPUTS) {
        model_outputs(inst->m);
        inst->dirty &= ~DIRTY_OUTPUTS;
    }
}

/* Variables whose value in v is always current, or current after evaluate_outputs. */
static int cheap(unsigned int vr) {
    const ModelVariable *var = &MI.variables[vr];
    return var->causality != CAUSALITY_LOCAL || var->variability == VARIABILITY_DISCRETE ||
           var->settable_start; /* states */
}

static int bad_vr(Instance *inst, const char *fn, unsigned int vr) {
    if (vr < (unsigned int)MI.nv) return 0;
    LOG_ERROR(inst, "%s: value reference %u is not a Float64 variable (valid: 0..%d)", fn, vr,
              MI.nv - 1);
    return 1;
}

Status inst_get(Instance *inst, const char *fn, const unsigned int vr[], size_t nvr,
                double values[]) {
    if (!inst_allowed(inst, fn, MODES_AFTER_INSTANTIATED)) return ST_ERROR;
    if (nvr > 0 && (!vr || !values)) {
        LOG_ERROR(inst, "%s: NULL array", fn);
        return ST_ERROR;
    }
    int all_cheap = 1;
    for (size_t i = 0; i < nvr; i++) {
        if (bad_vr(inst, fn, vr[i])) return ST_ERROR;
        all_cheap &= cheap(vr[i]);
    }
    if (all_cheap)
        evaluate_outputs(inst);
    else
        evaluate(inst);
    for (size_t i = 0; i < nvr; i++) values[i] = inst->v[vr[i]];
    return ST_OK;
}

/* The modes in which a variable may be set, or 0 if it is never set through fmiSet. */
static int settable_modes(const ModelVariable *var) {
    switch (var->causality) {
    case CAUSALITY_PARAMETER:
        return var->variability == VARIABILITY_TUNABLE
                   ? MODE_INSTANTIATED | MODE_INIT | MODE_EVENT | MODE_STEP
                   : MODE_INSTANTIATED | MODE_INIT;
    case CAUSALITY_INPUT:
        return MODE_INSTANTIATED | MODE_INIT | MODE_EVENT | MODE_CONTINUOUS | MODE_STEP;
    case CAUSALITY_LOCAL:
        return var->settable_start ? MODE_INSTANTIATED | MODE_INIT : 0;
    default:
        return 0;
    }
}

static const char *causality_name(Causality c) {
    switch (c) {
    case CAUSALITY_INDEPENDENT: return "independent variable";
    case CAUSALITY_PARAMETER: return "parameter";
    case CAUSALITY_INPUT: return "input";
    case CAUSALITY_OUTPUT: return "output";
    case CAUSALITY_LOCAL: return "local variable";
    }
    return "variable";
}

Status inst_set(Instance *inst, const char *fn, const unsigned int vr[], size_t nvr,
                const double values[]) {
    if (!inst_allowed(inst, fn, MODES_ANY & ~MODE_TERMINATED)) return ST_ERROR;
    if (nvr > 0 && (!vr || !values)) {
        LOG_ERROR(inst, "%s: NULL array", fn);
        return ST_ERROR;
    }
    /* Check everything first so that a rejected call changes nothing. */
    for (size_t i = 0; i < nvr; i++) {
        const ModelVariable *var;
        int modes;
        if (bad_vr(inst, fn, vr[i])) return ST_ERROR;
        var = &MI.variables[vr[i]];
        modes = settable_modes(var);
        if (!modes) {
            LOG_ERROR(inst, "%s: %s \"%s\" (vr %u) cannot be set", fn,
                      causality_name(var->causality), var->name, vr[i]);
            return ST_ERROR;
        }
        if (!(inst->mode & modes)) {
            LOG_ERROR(inst, "%s: %s \"%s\" (vr %u) is %s and cannot be set in %s", fn,
                      causality_name(var->causality), var->name, vr[i],
                      var->variability == VARIABILITY_TUNABLE ? "tunable" : "fixed",
                      mode_name(inst->mode));
            return ST_ERROR;
        }
        if (!isfinite(values[i])) {
            LOG_ERROR(inst, "%s: \"%s\" = %g is not a finite number", fn, var->name, values[i]);
            return ST_ERROR;
        }
        if (values[i] < var->min || values[i] > var->max) {
            LOG_ERROR(inst, "%s: \"%s\" = %.17g is outside its allowed range [%.17g, %.17g]", fn,
                      var->name, values[i], var->min, var->max);
            return ST_ERROR;
        }
    }
    for (size_t i = 0; i < nvr; i++) {
        inst->v[vr[i]] = values[i];
        if (MI.variables[vr[i]].causality == CAUSALITY_PARAMETER) *inst->prepared = 0;
    }
    if (nvr > 0) inst->dirty = DIRTY_ALL;
    return ST_OK;
}

Status inst_no_such_type(Instance *inst, const char *fn, const unsigned int vr[], size_t nvr) {
    if (nvr == 0) return ST_OK;
    LOG_ERROR(inst, "%s: value reference %u: this FMU has only Float64 variables", fn,
              vr ? vr[0] : 0u);
    return ST_ERROR;
}

/* ---- sampled parts ---- */

/* Sample indices stay exact in a double below 2^53. */
#define MAX_SAMPLE_INDEX 9007199254740992.0

static double next_hit(double t0, const uint64_t sample_k[], int i) {
    return t0 + (double)sample_k[i] * MI.sample_periods[i];
}

/* Tolerance for "the time has reached a sample hit". */
static double hit_tolerance(double t) { return 1e-9 * (fabs(t) > 1.0 ? fabs(t) : 1.0); }

/* Perform every sample hit due at the current time, samplers in declaration order. */
static void do_samples(Instance *inst) {
    const double t = inst->v[VR_TIME];
    for (int i = 0; i < MI.n_samplers; i++) {
        if (t + hit_tolerance(t) >= next_hit(*inst->t0, inst->sample_k, i)) {
            /* the first hit after now: k = floor((t - t0) / period) + 1 */
            const double k =
                floor((t + hit_tolerance(t) - *inst->t0) / MI.sample_periods[i]) + 1.0;
            evaluate(inst);
            model_sample(inst->m, i);
            inst->dirty = DIRTY_ALL;
            inst->sample_k[i] = k > (double)inst->sample_k[i] && k < MAX_SAMPLE_INDEX
                                    ? (uint64_t)k
                                    : inst->sample_k[i] + 1;
        }
    }
}

static double next_sample_time(const Instance *inst) {
    double t = INFINITY;
    for (int i = 0; i < MI.n_samplers; i++) {
        const double hit = next_hit(*inst->t0, inst->sample_k, i);
        if (hit < t) t = hit;
    }
    return t;
}

/* ---- initialisation ---- */

Status inst_enter_init(Instance *inst, const char *fn, double start_time) {
    if (!inst_allowed(inst, fn, MODE_INSTANTIATED)) return ST_ERROR;
    if (!isfinite(start_time)) {
        LOG_ERROR(inst, "%s: start time %g is not finite", fn, start_time);
        return ST_ERROR;
    }
    inst->v[VR_TIME] = start_time;
    *inst->t0 = start_time;
    inst->mode = MODE_INIT;
    inst->dirty = DIRTY_ALL;
    return ST_OK;
}

Status inst_exit_init(Instance *inst, const char *fn) {
    char msg[512];
    if (!inst_allowed(inst, fn, MODE_INIT)) return ST_ERROR;
    msg[0] = '\0';
    if (model_check(inst->m, msg, sizeof msg)) {
        LOG_ERROR(inst, "%s: %s", fn, msg);
        return ST_ERROR;
    }
    model_init_discrete(inst->m);
    for (int i = 0; i < MI.n_samplers; i++) inst->sample_k[i] = 0;
    inst->dirty = DIRTY_ALL;
    do_samples(inst);
    inst->mode = inst->iface == IFACE_CS ? MODE_STEP : MODE_EVENT;
    inst->guards_armed = inst->iface == IFACE_ME;
    return ST_OK;
}

/* ---- co-simulation ---- */

/* State i and its derivative in v. */
#define X_AT(inst, i) ((inst)->v[MI.state_vrs[i]])
#define DX_AT(inst, i) ((inst)->v[MI.derivative_vrs[i]])

/* Counts the guards engaged at the start of a step on the internal grid (the flags of the
 * step's first derivative evaluation), as the project's scheduler counts them per step. A
 * guard is a safeguard doing its job (a floor, a clip), not a fault: its first engagement is
 * logged as information (status OK, category logEvents, only with logging on). */
static void count_guards(Instance *inst) {
    for (int i = 0; i < MI.ng; i++) {
        double *count = &inst->v[MI.guard_vrs[i]];
        if (inst->g[i] == 0.0) continue;
        if (*count == 0.0)
            inst_log(inst, ST_OK, "logEvents", "%s: engaged for the first time at t = %g",
                     MI.variables[MI.guard_vrs[i]].name, inst->v[VR_TIME]);
        *count += 1.0;
    }
}

/* The arithmetic of the RK4 stages on contiguous arrays (restrict: the states x, their
 * derivatives dx and the scratch x0, acc never overlap), so gcc vectorises it at -O2 pairwise:
 * a loop of n unknown at compile time is not vectorised at -O2, a pair of statements is. */
static void stage_first(double *restrict x, const double *restrict dx,
                        const double *restrict x0, double *restrict acc, double a, int n) {
    int i;
    for (i = 0; i + 1 < n; i += 2) {
        acc[i] = dx[i];
        acc[i + 1] = dx[i + 1];
        x[i] = x0[i] + a * dx[i];
        x[i + 1] = x0[i + 1] + a * dx[i + 1];
    }
    for (; i < n; i++) {
        acc[i] = dx[i];
        x[i] = x0[i] + a * dx[i];
    }
}

static void stage_middle(double *restrict x, const double *restrict dx,
                         const double *restrict x0, double *restrict acc, double a, int n) {
    int i;
    for (i = 0; i + 1 < n; i += 2) {
        acc[i] += 2.0 * dx[i];
        acc[i + 1] += 2.0 * dx[i + 1];
        x[i] = x0[i] + a * dx[i];
        x[i + 1] = x0[i + 1] + a * dx[i + 1];
    }
    for (; i < n; i++) {
        acc[i] += 2.0 * dx[i];
        x[i] = x0[i] + a * dx[i];
    }
}

static void stage_last(double *restrict x, const double *restrict dx,
                       const double *restrict x0, const double *restrict acc, double a, int n) {
    int i;
    for (i = 0; i + 1 < n; i += 2) {
        x[i] = x0[i] + a * (acc[i] + dx[i]);
        x[i + 1] = x0[i + 1] + a * (acc[i + 1] + dx[i + 1]);
    }
    for (; i < n; i++) x[i] = x0[i] + a * (acc[i] + dx[i]);
}

/* The states and derivatives as contiguous arrays: two blocks of v (as the generator lays
 * them out), else copies (xs, dxs) kept in step with v through the tables. */
static void put_states(Instance *inst) {
    if (!inst->blocks)
        for (int i = 0; i < MI.nx; i++) inst->v[MI.state_vrs[i]] = inst->xs[i];
}

static void derivatives(Instance *inst) {
    model_derivatives(inst->m);
    if (!inst->blocks)
        for (int i = 0; i < MI.nx; i++) inst->dxs[i] = inst->v[MI.derivative_vrs[i]];
}

/* One classical Runge-Kutta step of length h from the current time and states, in place:
 * x0 + h/6 (k1 + 2 k2 + 2 k3 + k4), summed left to right. With on_grid, the step starts on
 * the internal grid and its guards are counted. */
static void rk4(Instance *inst, int on_grid, double h) {
    double *v = inst->v, *x0 = inst->x0, *acc = inst->acc;
    double *x = inst->blocks ? v + MI.state_vrs[0] : inst->xs;
    const double *dx = inst->blocks ? v + MI.derivative_vrs[0] : inst->dxs;
    const double t = v[VR_TIME];
    const int nx = MI.nx;
    for (int i = 0; i < nx; i++) x0[i] = X_AT(inst, i);
    if (!inst->blocks) memcpy(inst->xs, x0, (size_t)nx * sizeof *x0);
    derivatives(inst);
    if (on_grid && MI.ng > 0) count_guards(inst);
    stage_first(x, dx, x0, acc, 0.5 * h, nx);
    put_states(inst);
    v[VR_TIME] = t + 0.5 * h;
    derivatives(inst);
    stage_middle(x, dx, x0, acc, 0.5 * h, nx);
    put_states(inst);
    derivatives(inst);
    stage_middle(x, dx, x0, acc, h, nx);
    put_states(inst);
    v[VR_TIME] = t + h;
    derivatives(inst);
    stage_last(x, dx, x0, acc, h / 6.0, nx);
    put_states(inst);
}

static int states_finite(Instance *inst, const char *fn) {
    for (int i = 0; i < MI.nx; i++) {
        double x = X_AT(inst, i);
        if (!isfinite(x)) {
            LOG_ERROR(inst, "%s: state \"%s\" became %g at t = %.17g", fn,
                      MI.variables[MI.state_vrs[i]].name, x, inst->v[VR_TIME]);
            return 0;
        }
    }
    return 1;
}

/* At most this many internal steps per doStep: a communication step far beyond the internal
 * step (doStep(0, 1e300)) is an error status, not a call that never returns. */
#define CPG_MAX_INTERNAL_STEPS 10000000L

Status inst_do_step(Instance *inst, const char *fn, double t, double h) {
    double *v = inst->v;
    const double step = v[VR_STEP];
    double t_end;
    long n = 0, iterations = 0;
    int on_grid;
    if (!inst_allowed(inst, fn, MODE_STEP)) return ST_ERROR;
    if (!(h > 0.0) || !isfinite(h)) {
        LOG_ERROR(inst, "%s: communicationStepSize = %g must be a finite number > 0", fn, h);
        return ST_ERROR;
    }
    if (!isfinite(t) || fabs(t - v[VR_TIME]) > 1e-6 * h + hit_tolerance(t)) {
        LOG_ERROR(inst, "%s: currentCommunicationPoint = %.17g but the FMU is at t = %.17g", fn, t,
                  v[VR_TIME]);
        return ST_ERROR;
    }
    if (h / step > (double)CPG_MAX_INTERNAL_STEPS) {
        LOG_ERROR(inst, "%s: communicationStepSize = %g needs %.3g internal steps of %g s; at "
                  "most %ld are taken per doStep (use shorter communication steps or a larger "
                  "internalStepSize)", fn, h, h / step, step, CPG_MAX_INTERNAL_STEPS);
        return ST_ERROR;
    }
    prepare(inst);
    t_end = t + h;
    /* Internal grid t + n*step, shortened to land on sample hits and on t_end. */
    while (t_end - v[VR_TIME] > hit_tolerance(t_end)) {
        if (++iterations > 2 * CPG_MAX_INTERNAL_STEPS) { /* sample hits cannot take this many */
            LOG_ERROR(inst, "%s: no progress at t = %.17g towards %.17g (internal step %g s)",
                      fn, v[VR_TIME], t_end, step);
            return ST_ERROR;
        }
        double t_next = t + (double)(n + 1) * step;
        double t_hit = next_sample_time(inst);
        if (t_next > t_end - hit_tolerance(t_end)) t_next = t_end;
        if (t_hit < t_next - hit_tolerance(t_hit) && t_hit > v[VR_TIME]) t_next = t_hit;
        on_grid = fabs(v[VR_TIME] - (t + (double)n * step)) <= hit_tolerance(t_next);
        if (t_next >= t + (double)(n + 1) * step - hit_tolerance(t_next)) n++;
        rk4(inst, on_grid, t_next - v[VR_TIME]);
        v[VR_TIME] = t_next;
        inst->dirty = DIRTY_ALL;
        if (!states_finite(inst, fn)) return ST_ERROR;
        do_samples(inst);
    }
    v[VR_TIME] = t_end;
    return ST_OK;
}

/* ---- model exchange ---- */

Status inst_update_discrete(Instance *inst, const char *fn, int *next_defined, double *next,
                            int *states_changed) {
    double t, *x0 = inst->x0;
    int i, changed = 0;
    if (!inst_allowed(inst, fn, MODE_EVENT)) return ST_ERROR;
    for (i = 0; i < MI.nx; i++) x0[i] = X_AT(inst, i);
    do_samples(inst);
    inst->guards_armed = 1;
    /* A hit that changes a held value the derivatives read also steps the model's jumps
     * state (docs/fmus.md), so the importer is told to restart its integrator here. */
    for (i = 0; i < MI.nx; i++) changed |= X_AT(inst, i) != x0[i];
    if (states_changed) *states_changed = changed;
    t = next_sample_time(inst);
    if (next_defined) *next_defined = isfinite(t);
    if (next) *next = isfinite(t) ? t : 0.0;
    return ST_OK;
}

/* Model exchange counts the guards as the scheduler does, once per step at its first stage: at
 * the first derivative evaluation after initialisation, an event or a completed integrator
 * step (docs/fmus.md, "Guards"). */
Status inst_completed_step(Instance *inst, const char *fn) {
    if (!inst_allowed(inst, fn, MODE_CONTINUOUS)) return ST_ERROR;
    inst->guards_armed = 1;
    return ST_OK;
}

Status inst_set_time(Instance *inst, const char *fn, double t) {
    if (!inst_allowed(inst, fn, MODE_EVENT | MODE_CONTINUOUS)) return ST_ERROR;
    if (!isfinite(t)) {
        LOG_ERROR(inst, "%s: time %g is not finite", fn, t);
        return ST_ERROR;
    }
    inst->v[VR_TIME] = t;
    inst->dirty = DIRTY_ALL;
    return ST_OK;
}

Status inst_check_count(Instance *inst, const char *fn, const char *what, size_t n,
                        size_t expected) {
    if (n == expected) return ST_OK;
    LOG_ERROR(inst, "%s: %zu %s given, this FMU has %zu", fn, n, what, expected);
    return ST_ERROR;
}

Status inst_set_states(Instance *inst, const char *fn, const double x[], size_t nx) {
    if (!inst_allowed(inst, fn, MODE_EVENT | MODE_CONTINUOUS)) return ST_ERROR;
    if (inst_check_count(inst, fn, "states", nx, (size_t)MI.nx) != ST_OK) return ST_ERROR;
    if (nx > 0 && !x) return ST_ERROR;
    for (size_t i = 0; i < nx; i++) {
        if (!isfinite(x[i])) {
            LOG_ERROR(inst, "%s: state \"%s\" = %g is not a finite number", fn,
                      MI.variables[MI.state_vrs[i]].name, x[i]);
            return ST_ERROR;
        }
    }
    for (size_t i = 0; i < nx; i++) X_AT(inst, i) = x[i];
    inst->dirty = DIRTY_ALL;
    return ST_OK;
}

Status inst_get_states(Instance *inst, const char *fn, double x[], size_t nx) {
    if (!inst_allowed(inst, fn, MODES_AFTER_INSTANTIATED)) return ST_ERROR;
    if (inst_check_count(inst, fn, "states", nx, (size_t)MI.nx) != ST_OK) return ST_ERROR;
    if (nx > 0 && !x) return ST_ERROR;
    for (size_t i = 0; i < nx; i++) x[i] = X_AT(inst, i);
    return ST_OK;
}

Status inst_get_derivatives(Instance *inst, const char *fn, double dx[], size_t nx) {
    if (!inst_allowed(inst, fn, MODES_AFTER_INSTANTIATED)) return ST_ERROR;
    if (inst_check_count(inst, fn, "derivatives", nx, (size_t)MI.nx) != ST_OK) return ST_ERROR;
    if (nx > 0 && !dx) return ST_ERROR;
    evaluate(inst);
    if (inst->guards_armed) {
        inst->guards_armed = 0;
        count_guards(inst);
    }
    for (size_t i = 0; i < nx; i++) {
        dx[i] = DX_AT(inst, i);
        if (!isfinite(dx[i])) {
            LOG_ERROR(inst, "%s: derivative \"%s\" = %g at t = %.17g", fn,
                      MI.variables[MI.derivative_vrs[i]].name, dx[i], inst->v[VR_TIME]);
            return ST_ERROR;
        }
    }
    return ST_OK;
}

Status inst_get_nominals(Instance *inst, const char *fn, double x[], size_t nx) {
    if (inst_check_count(inst, fn, "nominals", nx, (size_t)MI.nx) != ST_OK) return ST_ERROR;
    if (nx > 0 && !x) return ST_ERROR;
    for (size_t i = 0; i < nx; i++) x[i] = 1.0;
    return ST_OK;
}

/* ---- directional derivatives ---- */

static int find_index(const unsigned int vrs[], int n, unsigned int vr) {
    for (int i = 0; i < n; i++)
        if (vrs[i] == vr) return i;
    return -1;
}

/* Index of vrs[k] in model_info's table, after checking that each one is there. */
static int jac_indices(Instance *inst, const char *fn, const unsigned int vrs[], size_t n,
                       const unsigned int table[], int size, const char *role,
                       const char *allowed) {
    for (size_t k = 0; k < n; k++) {
        if (bad_vr(inst, fn, vrs[k])) return 0;
        if (find_index(table, size, vrs[k]) < 0) {
            LOG_ERROR(inst, "%s: %s \"%s\" (vr %u) is not %s", fn, role,
                      MI.variables[vrs[k]].name, vrs[k], allowed);
            return 0;
        }
    }
    return 1;
}

Status inst_partials(Instance *inst, const char *fn, const unsigned int unknowns[], size_t nu,
                     const unsigned int knowns[], size_t nk, const double seed[],
                     double sensitivity[], int adjoint) {
    const size_t nseed = adjoint ? nu : nk;
    if (!inst_allowed(inst, fn, MODES_AFTER_INSTANTIATED)) return ST_ERROR;
    if ((nu > 0 && !unknowns) || (nk > 0 && !knowns) || (nseed > 0 && !seed) ||
        ((adjoint ? nk : nu) > 0 && !sensitivity)) {
        LOG_ERROR(inst, "%s: NULL array", fn);
        return ST_ERROR;
    }
    if (!jac_indices(inst, fn, knowns, nk, MI.jac_col_vrs, MI.nj_cols, "known",
                     "a continuous state or an input"))
        return ST_ERROR;
    for (size_t j = 0; j < nseed; j++) {
        if (!isfinite(seed[j])) {
            LOG_ERROR(inst, "%s: seed[%zu] = %g is not finite", fn, j, seed[j]);
            return ST_ERROR;
        }
    }
    if (!jac_indices(inst, fn, unknowns, nu, MI.jac_row_vrs, MI.nj_rows, "unknown",
                     "a derivative or an output"))
        return ST_ERROR;
    evaluate(inst);
    model_jacobian(inst->m, inst->jac);
    /* forward: sensitivity[i] = sum_j J[i, j] seed[j]; adjoint: sensitivity[j] = sum_i J[i, j]
     * seed[i] (i over the unknowns, j over the knowns) */
    for (size_t o = 0; o < (adjoint ? nk : nu); o++) sensitivity[o] = 0.0;
    for (size_t i = 0; i < nu; i++) {
        const double *row = inst->jac + find_index(MI.jac_row_vrs, MI.nj_rows, unknowns[i]) *
                                            MI.nj_cols;
        for (size_t j = 0; j < nk; j++) {
            const double d = row[find_index(MI.jac_col_vrs, MI.nj_cols, knowns[j])];
            if (adjoint)
                sensitivity[j] += d * seed[i];
            else
                sensitivity[i] += d * seed[j];
        }
    }
    return ST_OK;
}

Status inst_directional(Instance *inst, const char *fn, const unsigned int unknowns[],
                        size_t nu, const unsigned int knowns[], size_t nk, const double seed[],
                        double sensitivity[]) {
    return inst_partials(inst, fn, unknowns, nu, knowns, nk, seed, sensitivity, 0);
}

/* ---- FMU state ---- */

#define STATE_MAGIC "cpgblocks-fmu-state-1"
typedef struct {
    char magic[24];
    char token[64];
    uint64_t size;
} StateHeader;

static FmuStateNode *find_state(Instance *inst, const void *state) {
    for (FmuStateNode *p = inst->states; p; p = p->next)
        if (p == state) return p;
    return NULL;
}

static FmuStateNode *new_state(Instance *inst, const char *fn, void **state) {
    FmuStateNode *node;
    if (!state) {
        LOG_ERROR(inst, "%s: NULL state pointer", fn);
        return NULL;
    }
    if (*state) {
        node = find_state(inst, *state);
        if (!node) LOG_ERROR(inst, "%s: *FMUState is not a state of this instance", fn);
        return node;
    }
    node = calloc(1, sizeof *node + MI.size);
    if (!node) {
        LOG_ERROR(inst, "%s: out of memory", fn);
        return NULL;
    }
    node->next = inst->states;
    inst->states = node;
    *state = node;
    return node;
}

Status inst_get_state(Instance *inst, const char *fn, void **state) {
    FmuStateNode *node = new_state(inst, fn, state);
    if (!node) return ST_ERROR;
    memcpy(node->data, inst->m, MI.size);
    node->dirty = inst->dirty;
    return ST_OK;
}

Status inst_set_state(Instance *inst, const char *fn, void *state) {
    FmuStateNode *node = find_state(inst, state);
    if (!node) {
        LOG_ERROR(inst, "%s: not a state of this instance (freed or foreign)", fn);
        return ST_ERROR;
    }
    memcpy(inst->m, node->data, MI.size);
    inst->dirty = node->dirty;
    return ST_OK;
}

Status inst_free_state(Instance *inst, const char *fn, void **state) {
    if (!state || !*state) return ST_OK;
    for (FmuStateNode **p = &inst->states; *p; p = &(*p)->next) {
        if (*p == *state) {
            FmuStateNode *node = *p;
            *p = node->next;
            free(node);
            *state = NULL;
            return ST_OK;
        }
    }
    LOG_ERROR(inst, "%s: not a state of this instance (already freed?)", fn);
    return ST_ERROR;
}

/* The one validation point for a state the runtime did not compute itself (deserialized
 * bytes): it must be what a live instance could hold, since the sampled parts index their
 * buffers with it. Returns 0 if valid, else writes what is wrong into msg. */
static int invalid_state(ModelData *m, char *msg, size_t size) {
    const double *v = FIELD(m, double, v);
    const double t0 = *FIELD(m, double, t0);
    const uint64_t *sample_k = FIELD(m, uint64_t, sample_k);
    if (!isfinite(t0)) {
        snprintf(msg, size, "start time = %g is not finite", t0);
        return 1;
    }
    for (int i = 0; i < MI.nv; i++) {
        const ModelVariable *var = &MI.variables[i];
        if (!isfinite(v[i])) {
            snprintf(msg, size, "\"%s\" = %g is not finite", var->name, v[i]);
            return 1;
        }
        if (var->causality == CAUSALITY_PARAMETER && (v[i] < var->min || v[i] > var->max)) {
            snprintf(msg, size, "parameter \"%s\" = %.17g is outside [%.17g, %.17g]", var->name,
                     v[i], var->min, var->max);
            return 1;
        }
    }
    for (int i = 0; i < MI.n_samplers; i++) {
        if ((double)sample_k[i] >= MAX_SAMPLE_INDEX || !isfinite(next_hit(t0, sample_k, i))) {
            snprintf(msg, size, "sample index %llu of sampler %d is out of range",
                     (unsigned long long)sample_k[i], i);
            return 1;
        }
    }
    return model_check(m, msg, size) || model_check_discrete(m, msg, size);
}

size_t inst_serialized_size(void) { return sizeof(StateHeader) + MI.size; }

static void make_header(StateHeader *h) {
    memset(h, 0, sizeof *h);
    strncpy(h->magic, STATE_MAGIC, sizeof h->magic - 1);
    strncpy(h->token, MI.token, sizeof h->token - 1);
    h->size = MI.size;
}

Status inst_serialize(Instance *inst, const char *fn, void *state, unsigned char buf[],
                      size_t size) {
    StateHeader h;
    FmuStateNode *node = find_state(inst, state);
    if (!node) {
        LOG_ERROR(inst, "%s: not a state of this instance", fn);
        return ST_ERROR;
    }
    if (!buf || size < inst_serialized_size()) {
        LOG_ERROR(inst, "%s: buffer of %zu bytes, %zu needed", fn, size, inst_serialized_size());
        return ST_ERROR;
    }
    make_header(&h);
    memcpy(buf, &h, sizeof h);
    memcpy(buf + sizeof h, node->data, MI.size);
    return ST_OK;
}

Status inst_deserialize(Instance *inst, const char *fn, const unsigned char buf[], size_t size,
                        void **state) {
    StateHeader h, expected;
    FmuStateNode *node;
    ModelData *m;
    char msg[512];
    if (!buf || size != inst_serialized_size()) {
        LOG_ERROR(inst, "%s: %zu bytes given, a state of this FMU has %zu", fn, size,
                  inst_serialized_size());
        return ST_ERROR;
    }
    make_header(&expected);
    memcpy(&h, buf, sizeof h);
    if (memcmp(&h, &expected, sizeof h) != 0) {
        LOG_ERROR(inst, "%s: the bytes are not a serialized state of this FMU", fn);
        return ST_ERROR;
    }
    m = malloc(MI.size);
    if (!m) {
        LOG_ERROR(inst, "%s: out of memory", fn);
        return ST_ERROR;
    }
    memcpy(m, buf + sizeof h, MI.size); /* the buffer need not be aligned */
    msg[0] = '\0';
    if (invalid_state(m, msg, sizeof msg)) {
        LOG_ERROR(inst, "%s: the serialized state is corrupt or forged, refused: %s", fn, msg);
        free(m);
        return ST_ERROR;
    }
    node = new_state(inst, fn, state);
    if (node) {
        memcpy(node->data, m, MI.size); /* the copy that was checked, not the importer's bytes */
        *FIELD(node->data, int, prepared) = 0; /* recomputed from the parameters, never trusted */
        node->dirty = DIRTY_ALL;
    }
    free(m);
    return node ? ST_OK : ST_ERROR;
}
