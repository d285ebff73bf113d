/* FMI 2.0 glue: every function checks the instance and the call order, then calls the
 * version-independent runtime (instance.c). The functions FMI 2 and FMI 3 share are written
 * once in fmi_glue.h. */
#include <math.h>

#include "fmi2Functions.h"

#define FMI_STATUS fmi2Status
#define FMI_INSTANCE fmi2Component
#define FMI_BOOLEAN fmi2Boolean
#define FMI_FALSE fmi2False
#define FMI_TRUE fmi2True
#define FMI_STRING fmi2String
#define FMI_FLOAT64 fmi2Real
#define FMI_VR fmi2ValueReference
#define FMI_STATE fmi2FMUstate
#define FMI_BYTE fmi2Byte
#define FMI_NAME(fmi2_name, fmi3_name) fmi2_name
#define FMI_NVALUES
#define FMI_QUERIES_ME_ONLY 1
#include "fmi_glue.h"

static void glue_log(const Instance *inst, Status status, const char *category,
                     const char *msg) {
    fmi2CallbackLogger logger = (fmi2CallbackLogger)inst->logger;
    if (logger) logger(inst->env, inst->name, (fmi2Status)status, category, "%s", msg);
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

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
                    loggingOn != fmi2False, glue_log, logger, env);
}

fmi2Status fmi2SetupExperiment(fmi2Component instance, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    BEGIN(MODE_INSTANTIATED);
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

fmi2Status fmi2EnterInitializationMode(fmi2Component instance) {
    BEGIN(MODE_INSTANTIATED);
    return (fmi2Status)inst_enter_init(inst, __func__, *inst->t0);
}

fmi2Status fmi2GetReal(fmi2Component instance, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[]) {
    BEGIN(MODES_ANY);
    return (fmi2Status)inst_get(inst, __func__, vr, nvr, value);
}

fmi2Status fmi2SetReal(fmi2Component instance, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[]) {
    BEGIN(MODES_ANY);
    return (fmi2Status)inst_set(inst, __func__, vr, nvr, value);
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component instance,
                                        const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    BEGIN(MODES_AFTER_INSTANTIATED);
    return (fmi2Status)inst_directional(inst, __func__, vUnknown_ref, nUnknown, vKnown_ref,
                                        nKnown, dvKnown, dvUnknown);
}

/* ---- model exchange ---- */

fmi2Status fmi2EnterEventMode(fmi2Component instance) {
    BEGIN_ME(ME_MODES);
    inst->mode = MODE_EVENT;
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component instance, fmi2EventInfo *eventInfo) {
    BEGIN_ME(MODE_EVENT);
    if (!eventInfo) return fmi2Error;
    eventInfo->newDiscreteStatesNeeded = fmi2False;
    eventInfo->terminateSimulation = fmi2False;
    eventInfo->nominalsOfContinuousStatesChanged = fmi2False;
    return (fmi2Status)update_discrete(inst, __func__,
                                       &eventInfo->valuesOfContinuousStatesChanged,
                                       &eventInfo->nextEventTimeDefined,
                                       &eventInfo->nextEventTime);
}

fmi2Status fmi2SetContinuousStates(fmi2Component instance, const fmi2Real x[], size_t nx) {
    BEGIN_ME(ME_MODES);
    return (fmi2Status)inst_set_states(inst, __func__, x, nx);
}

/* ---- co-simulation ---- */

fmi2Status fmi2DoStep(fmi2Component instance, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    BEGIN(MODE_STEP);
    (void)noSetFMUStatePriorToCurrentPoint;
    return (fmi2Status)inst_do_step(inst, __func__, currentCommunicationPoint,
                                    communicationStepSize);
}

fmi2Status fmi2CancelStep(fmi2Component instance) {
    BEGIN(MODE_STEP);
    inst_log(inst, ST_ERROR, "logStatusError", "fmi2CancelStep: doStep never returns pending");
    return fmi2Error;
}

/* The status queries: doStep is never asynchronous. */
static fmi2Status no_status(fmi2Component instance, const char *fn) {
    Instance *inst = inst_begin(instance, fn, MODE_STEP, 0, glue_log);
    if (!inst) return fmi2Error;
    inst_log(inst, ST_DISCARD, "logStatusDiscard", "%s: no asynchronous step to report on", fn);
    return fmi2Discard;
}

fmi2Status fmi2GetRealStatus(fmi2Component instance, const fmi2StatusKind s, fmi2Real *value) {
    BEGIN(MODE_STEP);
    if (s != fmi2LastSuccessfulTime || !value) return no_status(instance, __func__);
    *value = inst->v[VR_TIME];
    return fmi2OK;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component instance, const fmi2StatusKind s,
                                fmi2Boolean *value) {
    BEGIN(MODE_STEP);
    if (s != fmi2Terminated || !value) return no_status(instance, __func__);
    *value = fmi2False;
    return fmi2OK;
}

/* ---- what this FMU does not offer: the arguments are unused ---- */
#if defined(__GNUC__)
#pragma GCC diagnostic ignored "-Wunused-parameter"
#endif

NO_SUCH_TYPE(fmi2GetInteger, fmi2Integer)
NO_SUCH_TYPE(fmi2GetBoolean, fmi2Boolean)
NO_SUCH_TYPE(fmi2GetString, fmi2String)
NO_SUCH_TYPE(fmi2SetInteger, const fmi2Integer)
NO_SUCH_TYPE(fmi2SetBoolean, const fmi2Boolean)
NO_SUCH_TYPE(fmi2SetString, const fmi2String)

#define NO_STATUS(NAME, T)                                                                 \
    fmi2Status NAME(fmi2Component instance, const fmi2StatusKind s, T *value) {           \
        return no_status(instance, __func__);                                              \
    }
NO_STATUS(fmi2GetStatus, fmi2Status)
NO_STATUS(fmi2GetIntegerStatus, fmi2Integer)
NO_STATUS(fmi2GetStringStatus, fmi2String)

/* Input and output derivatives, which the model description does not offer (why). */
static fmi2Status no_derivatives(fmi2Component instance, const char *fn, const char *why,
                                 const fmi2ValueReference vr[], size_t nvr) {
    Instance *inst = inst_begin(instance, fn, MODES_ANY, 0, glue_log);
    if (!inst) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    inst_log(inst, ST_ERROR, "logStatusError", "%s: not supported (%s), vr %u", fn, why,
             vr ? vr[0] : 0u);
    return fmi2Error;
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component instance, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[]) {
    return no_derivatives(instance, __func__, "canInterpolateInputs=false", vr, nvr);
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component instance, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[],
                                        fmi2Real value[]) {
    return no_derivatives(instance, __func__, "maxOutputDerivativeOrder=0", vr, nvr);
}
