/* The FMI functions whose logic is the same in FMI 2 and FMI 3, written once. fmi2Functions.c
 * and fmi3Functions.c each include this file once, after naming the version's types:
 *
 *   FMI_STATUS, FMI_INSTANCE, FMI_BOOLEAN, FMI_FALSE, FMI_TRUE, FMI_STRING, FMI_FLOAT64,
 *   FMI_VR (value reference), FMI_STATE (FMU state), FMI_BYTE,
 *   FMI_NAME(fmi2_name, fmi3_name): the version's name of a function,
 *   FMI_NVALUES: the parameters after the values array of a typed get/set (FMI 3: nValues).
 *   FMI_QUERIES_ME_ONLY: 1 if the event-indicator and nominal queries answer only a model
 *   exchange instance (FMI 2), 0 if any instance (FMI 3).
 *
 * Messages name the function through __func__ (with a function prefix, its full name).
 */
#ifndef CPG_FMI_GLUE_H
#define CPG_FMI_GLUE_H

#include "instance.h"

#define ME_MODES (MODE_EVENT | MODE_CONTINUOUS)

/* The version's log function (fmi2Functions.c, fmi3Functions.c), handed to the runtime by
 * every call (inst_begin). */
static void glue_log(const Instance *inst, Status status, const char *category,
                     const char *message);

/* Reject a freed/foreign pointer, then a call in a mode outside M (BEGIN_ME: or for an
 * instance that is not for model exchange). */
#define BEGIN(M)                                                                           \
    Instance *inst = inst_begin(instance, __func__, (M), 0, glue_log);                     \
    if (!inst) return (FMI_STATUS)ST_ERROR
#define BEGIN_ME(M)                                                                        \
    Instance *inst = inst_begin(instance, __func__, (M), 1, glue_log);                     \
    if (!inst) return (FMI_STATUS)ST_ERROR

/* Get and set of a type this FMU has no variables of: an error naming the first value
 * reference (NO_SUCH_TYPE: where the arguments are declared unused). */
static FMI_STATUS no_such_type(FMI_INSTANCE instance, const char *fn, const FMI_VR vr[],
                               size_t nvr) {
    Instance *inst = inst_begin(instance, fn, MODES_ANY, 0, glue_log);
    return inst ? (FMI_STATUS)inst_no_such_type(inst, fn, vr, nvr) : (FMI_STATUS)ST_ERROR;
}
#define NO_SUCH_TYPE(NAME, T)                                                              \
    FMI_STATUS NAME(FMI_INSTANCE instance, const FMI_VR vr[], size_t nvr,                  \
                    T values[] FMI_NVALUES) {                                              \
        return no_such_type(instance, __func__, vr, nvr);                                  \
    }

FMI_STATUS FMI_NAME(fmi2SetDebugLogging, fmi3SetDebugLogging)(FMI_INSTANCE instance,
                                                            FMI_BOOLEAN loggingOn,
                                                            size_t nCategories,
                                                            const FMI_STRING categories[]) {
    BEGIN(MODES_ANY);
    (void)nCategories;
    (void)categories;
    inst->logging_on = loggingOn != FMI_FALSE;
    return (FMI_STATUS)ST_OK;
}

void FMI_NAME(fmi2FreeInstance, fmi3FreeInstance)(FMI_INSTANCE instance) { inst_free(instance); }

FMI_STATUS FMI_NAME(fmi2ExitInitializationMode, fmi3ExitInitializationMode)(
    FMI_INSTANCE instance) {
    BEGIN(MODE_INIT);
    return (FMI_STATUS)inst_exit_init(inst, __func__);
}

FMI_STATUS FMI_NAME(fmi2Terminate, fmi3Terminate)(FMI_INSTANCE instance) {
    BEGIN(MODE_EVENT | MODE_CONTINUOUS | MODE_STEP);
    inst->mode = MODE_TERMINATED;
    return (FMI_STATUS)ST_OK;
}

FMI_STATUS FMI_NAME(fmi2Reset, fmi3Reset)(FMI_INSTANCE instance) {
    BEGIN(MODES_ANY);
    inst_reset(inst);
    return (FMI_STATUS)ST_OK;
}

/* ---- FMU state ---- */

FMI_STATUS FMI_NAME(fmi2GetFMUstate, fmi3GetFMUState)(FMI_INSTANCE instance,
                                                    FMI_STATE *FMUState) {
    BEGIN(MODES_ANY);
    return (FMI_STATUS)inst_get_state(inst, __func__, FMUState);
}

FMI_STATUS FMI_NAME(fmi2SetFMUstate, fmi3SetFMUState)(FMI_INSTANCE instance, FMI_STATE FMUState) {
    BEGIN(MODES_ANY);
    return (FMI_STATUS)inst_set_state(inst, __func__, FMUState);
}

FMI_STATUS FMI_NAME(fmi2FreeFMUstate, fmi3FreeFMUState)(FMI_INSTANCE instance,
                                                      FMI_STATE *FMUState) {
    BEGIN(MODES_ANY);
    return (FMI_STATUS)inst_free_state(inst, __func__, FMUState);
}

FMI_STATUS FMI_NAME(fmi2SerializedFMUstateSize, fmi3SerializedFMUStateSize)(
    FMI_INSTANCE instance, FMI_STATE FMUState, size_t *size) {
    BEGIN(MODES_ANY);
    (void)FMUState;
    if (!size) return (FMI_STATUS)ST_ERROR;
    *size = inst_serialized_size();
    return (FMI_STATUS)ST_OK;
}

FMI_STATUS FMI_NAME(fmi2SerializeFMUstate, fmi3SerializeFMUState)(FMI_INSTANCE instance,
                                                                FMI_STATE FMUState,
                                                                FMI_BYTE serializedState[],
                                                                size_t size) {
    BEGIN(MODES_ANY);
    return (FMI_STATUS)inst_serialize(inst, __func__, FMUState, (unsigned char *)serializedState,
                                      size);
}

FMI_STATUS FMI_NAME(fmi2DeSerializeFMUstate, fmi3DeserializeFMUState)(
    FMI_INSTANCE instance, const FMI_BYTE serializedState[], size_t size, FMI_STATE *FMUState) {
    BEGIN(MODES_ANY);
    return (FMI_STATUS)inst_deserialize(inst, __func__, (const unsigned char *)serializedState,
                                        size, FMUState);
}

/* ---- model exchange ---- */

FMI_STATUS FMI_NAME(fmi2EnterContinuousTimeMode, fmi3EnterContinuousTimeMode)(
    FMI_INSTANCE instance) {
    BEGIN_ME(MODE_EVENT);
    inst->mode = MODE_CONTINUOUS;
    return (FMI_STATUS)ST_OK;
}

FMI_STATUS FMI_NAME(fmi2CompletedIntegratorStep, fmi3CompletedIntegratorStep)(
    FMI_INSTANCE instance, FMI_BOOLEAN noSetFMUStatePriorToCurrentPoint,
    FMI_BOOLEAN *enterEventMode, FMI_BOOLEAN *terminateSimulation) {
    BEGIN_ME(MODE_CONTINUOUS);
    (void)noSetFMUStatePriorToCurrentPoint;
    if (enterEventMode) *enterEventMode = FMI_FALSE;
    if (terminateSimulation) *terminateSimulation = FMI_FALSE;
    return (FMI_STATUS)inst_completed_step(inst, __func__);
}

FMI_STATUS FMI_NAME(fmi2SetTime, fmi3SetTime)(FMI_INSTANCE instance, FMI_FLOAT64 time) {
    BEGIN_ME(ME_MODES);
    return (FMI_STATUS)inst_set_time(inst, __func__, time);
}

FMI_STATUS FMI_NAME(fmi2GetDerivatives, fmi3GetContinuousStateDerivatives)(
    FMI_INSTANCE instance, FMI_FLOAT64 derivatives[], size_t nx) {
    BEGIN_ME(MODE_INIT | ME_MODES | MODE_TERMINATED);
    return (FMI_STATUS)inst_get_derivatives(inst, __func__, derivatives, nx);
}

FMI_STATUS FMI_NAME(fmi2GetContinuousStates, fmi3GetContinuousStates)(FMI_INSTANCE instance,
                                                                    FMI_FLOAT64 x[],
                                                                    size_t nx) {
    BEGIN_ME(MODE_INIT | ME_MODES | MODE_TERMINATED);
    return (FMI_STATUS)inst_get_states(inst, __func__, x, nx);
}

FMI_STATUS FMI_NAME(fmi2GetEventIndicators, fmi3GetEventIndicators)(FMI_INSTANCE instance,
                                                                  FMI_FLOAT64 indicators[],
                                                                  size_t ni) {
    Instance *inst = inst_begin(instance, __func__, MODE_INIT | ME_MODES | MODE_TERMINATED,
                                FMI_QUERIES_ME_ONLY, glue_log);
    if (!inst) return (FMI_STATUS)ST_ERROR;
    (void)indicators;
    return (FMI_STATUS)inst_check_count(inst, __func__, "event indicators", ni, 0);
}

FMI_STATUS FMI_NAME(fmi2GetNominalsOfContinuousStates, fmi3GetNominalsOfContinuousStates)(
    FMI_INSTANCE instance, FMI_FLOAT64 nominals[], size_t nx) {
    Instance *inst = inst_begin(instance, __func__, MODES_ANY & ~MODE_STEP, FMI_QUERIES_ME_ONLY,
                                glue_log);
    if (!inst) return (FMI_STATUS)ST_ERROR;
    return (FMI_STATUS)inst_get_nominals(inst, __func__, nominals, nx);
}

/* The discrete-state update of an event: the sample hits due now. */
static Status update_discrete(Instance *inst, const char *fn, FMI_BOOLEAN *states_changed,
                              FMI_BOOLEAN *next_defined, FMI_FLOAT64 *next_time) {
    int defined = 0, changed = 0;
    double next = 0.0;
    const Status status = inst_update_discrete(inst, fn, &defined, &next, &changed);
    if (states_changed) *states_changed = changed ? FMI_TRUE : FMI_FALSE;
    if (next_defined) *next_defined = defined ? FMI_TRUE : FMI_FALSE;
    if (next_time) *next_time = next;
    return status;
}

#endif
