/* FMI 2.0 glue: every function checks the instance and the call order, then calls the
 * version-independent runtime (instance.c). */
#include <math.h>

#include "fmi2Functions.h"
#include "instance.h"

#define ME_MODES (MODE_EVENT | MODE_CONTINUOUS)

/* Reject a freed/foreign pointer, then a call in a mode outside M. */
#define BEGIN(F, M)                                                                        \
    Instance *inst = (Instance *)c;                                                        \
    if (!inst_alive(inst)) return fmi2Error;                                               \
    if (!inst_allowed(inst, F, (M))) return fmi2Error

#define REQUIRE_IFACE(F, I)                                                                \
    if (inst->iface != (I)) {                                                              \
        inst_log(inst, ST_ERROR, "logStatusError", "%s: not available for %s", F,          \
                 inst->iface == IFACE_CS ? "co-simulation" : "model exchange");            \
        return fmi2Error;                                                                  \
    }

static void log_fmi2(const Instance *inst, Status status, const char *category, const char *msg) {
    fmi2CallbackLogger logger = (fmi2CallbackLogger)inst->logger;
    if (logger) logger(inst->env, inst->name, (fmi2Status)status, category, "%s", msg);
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    BEGIN("fmi2SetDebugLogging", MODES_ANY);
    (void)nCategories;
    (void)categories;
    inst->logging_on = loggingOn != fmi2False;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn) {
    Callback logger = functions ? (Callback)functions->logger : NULL;
    void *env = functions ? functions->componentEnvironment : NULL;
    (void)fmuResourceLocation;
    (void)visible;
    if (fmuType != fmi2ModelExchange && fmuType != fmi2CoSimulation) return NULL;
    return inst_new(instanceName, fmuGUID, fmuType == fmi2CoSimulation ? IFACE_CS : IFACE_ME,
                    loggingOn != fmi2False, log_fmi2, logger, env);
}

void fmi2FreeInstance(fmi2Component c) { inst_free((Instance *)c); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    BEGIN("fmi2SetupExperiment", MODE_INSTANTIATED);
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    if (!isfinite(startTime)) {
        inst_log(inst, ST_ERROR, "logStatusError", "fmi2SetupExperiment: startTime %g", startTime);
        return fmi2Error;
    }
    *inst->t0 = startTime;
    inst->v[VR_TIME] = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    BEGIN("fmi2EnterInitializationMode", MODE_INSTANTIATED);
    return (fmi2Status)inst_enter_init(inst, "fmi2EnterInitializationMode", *inst->t0);
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    BEGIN("fmi2ExitInitializationMode", MODE_INIT);
    return (fmi2Status)inst_exit_init(inst, "fmi2ExitInitializationMode");
}

fmi2Status fmi2Terminate(fmi2Component c) {
    BEGIN("fmi2Terminate", MODE_EVENT | MODE_CONTINUOUS | MODE_STEP);
    inst->mode = MODE_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    BEGIN("fmi2Reset", MODES_ANY);
    inst_reset(inst);
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[]) {
    BEGIN("fmi2GetReal", MODES_ANY);
    return (fmi2Status)inst_get(inst, "fmi2GetReal", vr, nvr, value);
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[]) {
    BEGIN("fmi2GetInteger", MODES_ANY);
    (void)value;
    return (fmi2Status)inst_no_such_type(inst, "fmi2GetInteger", vr, nvr);
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[]) {
    BEGIN("fmi2GetBoolean", MODES_ANY);
    (void)value;
    return (fmi2Status)inst_no_such_type(inst, "fmi2GetBoolean", vr, nvr);
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[]) {
    BEGIN("fmi2GetString", MODES_ANY);
    (void)value;
    return (fmi2Status)inst_no_such_type(inst, "fmi2GetString", vr, nvr);
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[]) {
    BEGIN("fmi2SetReal", MODES_ANY);
    return (fmi2Status)inst_set(inst, "fmi2SetReal", vr, nvr, value);
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[]) {
    BEGIN("fmi2SetInteger", MODES_ANY);
    (void)value;
    return (fmi2Status)inst_no_such_type(inst, "fmi2SetInteger", vr, nvr);
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[]) {
    BEGIN("fmi2SetBoolean", MODES_ANY);
    (void)value;
    return (fmi2Status)inst_no_such_type(inst, "fmi2SetBoolean", vr, nvr);
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[]) {
    BEGIN("fmi2SetString", MODES_ANY);
    (void)value;
    return (fmi2Status)inst_no_such_type(inst, "fmi2SetString", vr, nvr);
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    BEGIN("fmi2GetFMUstate", MODES_ANY);
    return (fmi2Status)inst_get_state(inst, "fmi2GetFMUstate", FMUstate);
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    BEGIN("fmi2SetFMUstate", MODES_ANY);
    return (fmi2Status)inst_set_state(inst, "fmi2SetFMUstate", FMUstate);
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    BEGIN("fmi2FreeFMUstate", MODES_ANY);
    return (fmi2Status)inst_free_state(inst, "fmi2FreeFMUstate", FMUstate);
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    BEGIN("fmi2SerializedFMUstateSize", MODES_ANY);
    (void)FMUstate;
    if (!size) return fmi2Error;
    *size = inst_serialized_size();
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate,
                                 fmi2Byte serializedState[], size_t size) {
    BEGIN("fmi2SerializeFMUstate", MODES_ANY);
    return (fmi2Status)inst_serialize(inst, "fmi2SerializeFMUstate", FMUstate,
                                      (unsigned char *)serializedState, size);
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[],
                                   size_t size, fmi2FMUstate *FMUstate) {
    BEGIN("fmi2DeSerializeFMUstate", MODES_ANY);
    return (fmi2Status)inst_deserialize(inst, "fmi2DeSerializeFMUstate",
                                        (const unsigned char *)serializedState, size, FMUstate);
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[]) {
    BEGIN("fmi2GetDirectionalDerivative", MODES_AFTER_INSTANTIATED);
    return (fmi2Status)inst_directional(inst, "fmi2GetDirectionalDerivative", vUnknown_ref,
                                        nUnknown, vKnown_ref, nKnown, dvKnown, dvUnknown);
}

/* ---- model exchange ---- */

fmi2Status fmi2EnterEventMode(fmi2Component c) {
    BEGIN("fmi2EnterEventMode", ME_MODES);
    REQUIRE_IFACE("fmi2EnterEventMode", IFACE_ME);
    inst->mode = MODE_EVENT;
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *eventInfo) {
    int defined = 0, changed = 0;
    double next = 0.0;
    Status status;
    BEGIN("fmi2NewDiscreteStates", MODE_EVENT);
    REQUIRE_IFACE("fmi2NewDiscreteStates", IFACE_ME);
    if (!eventInfo) return fmi2Error;
    status = inst_update_discrete(inst, "fmi2NewDiscreteStates", &defined, &next, &changed);
    eventInfo->newDiscreteStatesNeeded = fmi2False;
    eventInfo->terminateSimulation = fmi2False;
    eventInfo->nominalsOfContinuousStatesChanged = fmi2False;
    eventInfo->valuesOfContinuousStatesChanged = changed ? fmi2True : fmi2False;
    eventInfo->nextEventTimeDefined = defined ? fmi2True : fmi2False;
    eventInfo->nextEventTime = next;
    return (fmi2Status)status;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {
    BEGIN("fmi2EnterContinuousTimeMode", MODE_EVENT);
    REQUIRE_IFACE("fmi2EnterContinuousTimeMode", IFACE_ME);
    inst->mode = MODE_CONTINUOUS;
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c,
                                       fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode,
                                       fmi2Boolean *terminateSimulation) {
    BEGIN("fmi2CompletedIntegratorStep", MODE_CONTINUOUS);
    REQUIRE_IFACE("fmi2CompletedIntegratorStep", IFACE_ME);
    (void)noSetFMUStatePriorToCurrentPoint;
    if (enterEventMode) *enterEventMode = fmi2False;
    if (terminateSimulation) *terminateSimulation = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) {
    BEGIN("fmi2SetTime", ME_MODES);
    REQUIRE_IFACE("fmi2SetTime", IFACE_ME);
    return (fmi2Status)inst_set_time(inst, "fmi2SetTime", time);
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    BEGIN("fmi2SetContinuousStates", ME_MODES);
    REQUIRE_IFACE("fmi2SetContinuousStates", IFACE_ME);
    return (fmi2Status)inst_set_states(inst, "fmi2SetContinuousStates", x, nx);
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx) {
    BEGIN("fmi2GetDerivatives", MODES_AFTER_INSTANTIATED & ~MODE_STEP);
    REQUIRE_IFACE("fmi2GetDerivatives", IFACE_ME);
    return (fmi2Status)inst_get_derivatives(inst, "fmi2GetDerivatives", derivatives, nx);
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni) {
    BEGIN("fmi2GetEventIndicators", MODES_AFTER_INSTANTIATED & ~MODE_STEP);
    REQUIRE_IFACE("fmi2GetEventIndicators", IFACE_ME);
    (void)eventIndicators;
    return (fmi2Status)inst_check_count(inst, "fmi2GetEventIndicators", "event indicators", ni,
                                        0);
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    BEGIN("fmi2GetContinuousStates", MODES_AFTER_INSTANTIATED & ~MODE_STEP);
    REQUIRE_IFACE("fmi2GetContinuousStates", IFACE_ME);
    return (fmi2Status)inst_get_states(inst, "fmi2GetContinuousStates", x, nx);
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx) {
    BEGIN("fmi2GetNominalsOfContinuousStates", MODES_ANY & ~MODE_STEP);
    REQUIRE_IFACE("fmi2GetNominalsOfContinuousStates", IFACE_ME);
    return (fmi2Status)inst_get_nominals(inst, "fmi2GetNominalsOfContinuousStates", x_nominal,
                                         nx);
}

/* ---- co-simulation ---- */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[]) {
    BEGIN("fmi2SetRealInputDerivatives", MODES_ANY);
    (void)order;
    (void)value;
    if (nvr == 0) return fmi2OK;
    inst_log(inst, ST_ERROR, "logStatusError",
             "fmi2SetRealInputDerivatives: not supported (canInterpolateInputs=false), vr %u",
             vr ? vr[0] : 0u);
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[],
                                        fmi2Real value[]) {
    BEGIN("fmi2GetRealOutputDerivatives", MODES_ANY);
    (void)order;
    (void)value;
    if (nvr == 0) return fmi2OK;
    inst_log(inst, ST_ERROR, "logStatusError",
             "fmi2GetRealOutputDerivatives: not supported (maxOutputDerivativeOrder=0), vr %u",
             vr ? vr[0] : 0u);
    return fmi2Error;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    BEGIN("fmi2DoStep", MODE_STEP);
    (void)noSetFMUStatePriorToCurrentPoint;
    return (fmi2Status)inst_do_step(inst, "fmi2DoStep", currentCommunicationPoint,
                                    communicationStepSize);
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    BEGIN("fmi2CancelStep", MODE_STEP);
    inst_log(inst, ST_ERROR, "logStatusError", "fmi2CancelStep: doStep never returns pending");
    return fmi2Error;
}

static fmi2Status no_status(fmi2Component c, const char *fn) {
    BEGIN(fn, MODE_STEP);
    inst_log(inst, ST_DISCARD, "logStatusDiscard", "%s: no asynchronous step to report on", fn);
    return fmi2Discard;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)s;
    (void)value;
    return no_status(c, "fmi2GetStatus");
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    BEGIN("fmi2GetRealStatus", MODE_STEP);
    if (s == fmi2LastSuccessfulTime && value) {
        *value = inst->v[VR_TIME];
        return fmi2OK;
    }
    return no_status(c, "fmi2GetRealStatus");
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)s;
    (void)value;
    return no_status(c, "fmi2GetIntegerStatus");
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    BEGIN("fmi2GetBooleanStatus", MODE_STEP);
    if (s == fmi2Terminated && value) {
        *value = fmi2False;
        return fmi2OK;
    }
    return no_status(c, "fmi2GetBooleanStatus");
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)s;
    (void)value;
    return no_status(c, "fmi2GetStringStatus");
}
