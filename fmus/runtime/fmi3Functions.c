/* FMI 3.0 glue: every function checks the instance and the call order, then calls the
 * version-independent runtime (instance.c). The functions FMI 2 and FMI 3 share are written
 * once in fmi_glue.h. Only Float64 variables exist; clocks, scheduled execution and
 * configuration mode are not offered and answer with an error. */
#include "fmi3Functions.h"

#define FMI_STATUS fmi3Status
#define FMI_INSTANCE fmi3Instance
#define FMI_BOOLEAN fmi3Boolean
#define FMI_FALSE fmi3False
#define FMI_TRUE fmi3True
#define FMI_STRING fmi3String
#define FMI_FLOAT64 fmi3Float64
#define FMI_VR fmi3ValueReference
#define FMI_STATE fmi3FMUState
#define FMI_BYTE fmi3Byte
#define FMI_NAME(fmi2_name, fmi3_name) fmi3_name
#define FMI_NVALUES , size_t nValues
#define FMI_QUERIES_ME_ONLY 0
#include "fmi_glue.h"

static void glue_log(const Instance *inst, Status status, const char *category,
                     const char *msg) {
    fmi3LogMessageCallback logger = (fmi3LogMessageCallback)inst->logger;
    if (logger) logger(inst->env, (fmi3Status)status, category, msg);
}

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName,
                                          fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible,
                                          fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    (void)resourcePath;
    (void)visible;
    return inst_new(instanceName, instantiationToken, IFACE_ME, loggingOn != fmi3False, glue_log,
                    (Callback)logMessage, instanceEnvironment);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined,
                                       fmi3Float64 tolerance, fmi3Float64 startTime,
                                       fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    BEGIN(MODE_INSTANTIATED);
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    return (fmi3Status)inst_enter_init(inst, __func__, startTime);
}

/* ---- getting and setting ---- */

/* Only scalar variables: one value per value reference. */
static int scalars(Instance *inst, const char *fn, size_t nValues, size_t nValueReferences) {
    if (nValues == nValueReferences) return 1;
    inst_log(inst, ST_ERROR, "logStatusError",
             "%s: nValues = %zu but nValueReferences = %zu (scalars only)", fn, nValues,
             nValueReferences);
    return 0;
}

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, fmi3Float64 values[], size_t nValues) {
    BEGIN(MODES_ANY);
    if (!scalars(inst, __func__, nValues, nValueReferences)) return fmi3Error;
    return (fmi3Status)inst_get(inst, __func__, valueReferences, nValueReferences, values);
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, const fmi3Float64 values[], size_t nValues) {
    BEGIN(MODES_ANY);
    if (!scalars(inst, __func__, nValues, nValueReferences)) return fmi3Error;
    return (fmi3Status)inst_set(inst, __func__, valueReferences, nValueReferences, values);
}

/* ---- derivatives ---- */

/* Directional (forward) and adjoint derivatives: the same arguments; the seed has one value
 * per known (forward) or per unknown (adjoint), the sensitivity one per the other. */
static fmi3Status partials(fmi3Instance instance, const char *fn,
                           const fmi3ValueReference unknowns[], size_t nUnknowns,
                           const fmi3ValueReference knowns[], size_t nKnowns,
                           const fmi3Float64 seed[], size_t nSeed, fmi3Float64 sensitivity[],
                           size_t nSensitivity, int adjoint) {
    Instance *inst = inst_begin(instance, fn, MODES_AFTER_INSTANTIATED, 0, glue_log);
    if (!inst) return fmi3Error;
    if (nSeed != (adjoint ? nUnknowns : nKnowns) ||
        nSensitivity != (adjoint ? nKnowns : nUnknowns)) {
        inst_log(inst, ST_ERROR, "logStatusError",
                 "%s: nSeed = %zu (%s = %zu), nSensitivity = %zu (%s = %zu) must match", fn,
                 nSeed, adjoint ? "nUnknowns" : "nKnowns", adjoint ? nUnknowns : nKnowns,
                 nSensitivity, adjoint ? "nKnowns" : "nUnknowns", adjoint ? nKnowns : nUnknowns);
        return fmi3Error;
    }
    return (fmi3Status)inst_partials(inst, fn, unknowns, nUnknowns, knowns, nKnowns, seed,
                                     sensitivity, adjoint);
}

#define PARTIALS(NAME, ADJOINT)                                                            \
    fmi3Status NAME(fmi3Instance instance, const fmi3ValueReference unknowns[],            \
                    size_t nUnknowns, const fmi3ValueReference knowns[], size_t nKnowns,   \
                    const fmi3Float64 seed[], size_t nSeed, fmi3Float64 sensitivity[],     \
                    size_t nSensitivity) {                                                 \
        return partials(instance, __func__, unknowns, nUnknowns, knowns, nKnowns, seed,    \
                        nSeed, sensitivity, nSensitivity, ADJOINT);                        \
    }
PARTIALS(fmi3GetDirectionalDerivative, 0)
PARTIALS(fmi3GetAdjointDerivative, 1)

/* ---- model exchange ---- */

fmi3Status fmi3EnterEventMode(fmi3Instance instance) {
    BEGIN_ME(MODE_CONTINUOUS);
    inst->mode = MODE_EVENT;
    return fmi3OK;
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation,
                                    fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged,
                                    fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime) {
    BEGIN(MODE_EVENT);
    if (discreteStatesNeedUpdate) *discreteStatesNeedUpdate = fmi3False;
    if (terminateSimulation) *terminateSimulation = fmi3False;
    if (nominalsOfContinuousStatesChanged) *nominalsOfContinuousStatesChanged = fmi3False;
    return (fmi3Status)update_discrete(inst, __func__, valuesOfContinuousStatesChanged,
                                       nextEventTimeDefined, nextEventTime);
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
                                   size_t nContinuousStates) {
    BEGIN(MODE_CONTINUOUS);
    return (fmi3Status)inst_set_states(inst, __func__, continuousStates, nContinuousStates);
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators) {
    BEGIN(MODES_ANY);
    if (!nEventIndicators) return fmi3Error;
    *nEventIndicators = 0;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates) {
    BEGIN(MODES_ANY);
    if (!nContinuousStates) return fmi3Error;
    *nContinuousStates = (size_t)model_info.nx;
    return fmi3OK;
}

/* ---- co-simulation ---- */

fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
    fmi3Boolean earlyReturnAllowed, const fmi3ValueReference requiredIntermediateVariables[],
    size_t nRequiredIntermediateVariables, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3IntermediateUpdateCallback intermediateUpdate) {
    /* hasEventMode="false": the FMU handles its sample hits itself (eventModeUsed ignored);
     * no early return, no intermediate variables */
    (void)resourcePath;
    (void)visible;
    (void)eventModeUsed;
    (void)earlyReturnAllowed;
    (void)requiredIntermediateVariables;
    (void)nRequiredIntermediateVariables;
    (void)intermediateUpdate;
    return inst_new(instanceName, instantiationToken, IFACE_CS, loggingOn != fmi3False, glue_log,
                    (Callback)logMessage, instanceEnvironment);
}

fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    BEGIN(MODES_ANY);
    inst_log(inst, ST_ERROR, "logStatusError",
             "fmi3EnterStepMode: this FMU has no event mode in co-simulation");
    return fmi3Error;
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                      fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    Status status;
    BEGIN(MODE_STEP);
    (void)noSetFMUStatePriorToCurrentPoint;
    status = inst_do_step(inst, __func__, currentCommunicationPoint, communicationStepSize);
    if (eventHandlingNeeded) *eventHandlingNeeded = fmi3False;
    if (terminateSimulation) *terminateSimulation = fmi3False;
    if (earlyReturn) *earlyReturn = fmi3False;
    if (lastSuccessfulTime) *lastSuccessfulTime = inst->v[VR_TIME];
    return (fmi3Status)status;
}

/* ---- what this FMU does not offer: the arguments are unused ---- */
#if defined(__GNUC__)
#pragma GCC diagnostic ignored "-Wunused-parameter"
#endif

NO_SUCH_TYPE(fmi3GetFloat32, fmi3Float32)
NO_SUCH_TYPE(fmi3GetInt8, fmi3Int8)
NO_SUCH_TYPE(fmi3GetUInt8, fmi3UInt8)
NO_SUCH_TYPE(fmi3GetInt16, fmi3Int16)
NO_SUCH_TYPE(fmi3GetUInt16, fmi3UInt16)
NO_SUCH_TYPE(fmi3GetInt32, fmi3Int32)
NO_SUCH_TYPE(fmi3GetUInt32, fmi3UInt32)
NO_SUCH_TYPE(fmi3GetInt64, fmi3Int64)
NO_SUCH_TYPE(fmi3GetUInt64, fmi3UInt64)
NO_SUCH_TYPE(fmi3GetBoolean, fmi3Boolean)
NO_SUCH_TYPE(fmi3GetString, fmi3String)
NO_SUCH_TYPE(fmi3SetFloat32, const fmi3Float32)
NO_SUCH_TYPE(fmi3SetInt8, const fmi3Int8)
NO_SUCH_TYPE(fmi3SetUInt8, const fmi3UInt8)
NO_SUCH_TYPE(fmi3SetInt16, const fmi3Int16)
NO_SUCH_TYPE(fmi3SetUInt16, const fmi3UInt16)
NO_SUCH_TYPE(fmi3SetInt32, const fmi3Int32)
NO_SUCH_TYPE(fmi3SetUInt32, const fmi3UInt32)
NO_SUCH_TYPE(fmi3SetInt64, const fmi3Int64)
NO_SUCH_TYPE(fmi3SetUInt64, const fmi3UInt64)
NO_SUCH_TYPE(fmi3SetBoolean, const fmi3Boolean)
NO_SUCH_TYPE(fmi3SetString, const fmi3String)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                         size_t nValueReferences, size_t valueSizes[], fmi3Binary values[],
                         size_t nValues) {
    return no_such_type(instance, __func__, valueReferences, nValueReferences);
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                         size_t nValueReferences, const size_t valueSizes[],
                         const fmi3Binary values[], size_t nValues) {
    return no_such_type(instance, __func__, valueReferences, nValueReferences);
}

fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
    fmi3LockPreemptionCallback lockPreemption, fmi3UnlockPreemptionCallback unlockPreemption) {
    if (logMessage)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   "fmi3InstantiateScheduledExecution: not supported by this FMU");
    return NULL;
}

static fmi3Status unsupported(fmi3Instance instance, const char *fn) {
    Instance *inst = inst_begin(instance, fn, MODES_ANY, 0, glue_log);
    if (inst) inst_log(inst, ST_ERROR, "logStatusError", "%s: not supported by this FMU", fn);
    return fmi3Error;
}

/* Functions of (value references, an array of T): clocks are a type this FMU has none of,
 * intervals and shifts belong to clocks. */
#define OF_ONE_ARRAY(NAME, T, ANSWER)                                                      \
    fmi3Status NAME(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,      \
                    T values[]) {                                                          \
        return ANSWER;                                                                     \
    }
OF_ONE_ARRAY(fmi3GetClock, fmi3Clock, no_such_type(instance, __func__, vr, nvr))
OF_ONE_ARRAY(fmi3SetClock, const fmi3Clock, no_such_type(instance, __func__, vr, nvr))
OF_ONE_ARRAY(fmi3GetShiftDecimal, fmi3Float64, unsupported(instance, __func__))
OF_ONE_ARRAY(fmi3SetShiftDecimal, const fmi3Float64, unsupported(instance, __func__))
OF_ONE_ARRAY(fmi3SetIntervalDecimal, const fmi3Float64, unsupported(instance, __func__))

/* (value references, counters, resolutions) */
#define OF_FRACTIONS(NAME, T)                                                              \
    fmi3Status NAME(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,      \
                    T counters[], T resolutions[]) {                                       \
        return unsupported(instance, __func__);                                            \
    }
OF_FRACTIONS(fmi3GetShiftFraction, fmi3UInt64)
OF_FRACTIONS(fmi3SetShiftFraction, const fmi3UInt64)
OF_FRACTIONS(fmi3SetIntervalFraction, const fmi3UInt64)

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance,
                                  const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, fmi3Float64 intervals[],
                                  fmi3IntervalQualifier qualifiers[]) {
    return unsupported(instance, __func__);
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance instance,
                                   const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, fmi3UInt64 counters[],
                                   fmi3UInt64 resolutions[], fmi3IntervalQualifier qualifiers[]) {
    return unsupported(instance, __func__);
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance,
                                               fmi3ValueReference valueReference,
                                               size_t *nDependencies) {
    return unsupported(instance, __func__);
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[],
                                       fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[],
                                       fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies) {
    return unsupported(instance, __func__);
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance,
                                    const fmi3ValueReference valueReferences[],
                                    size_t nValueReferences, const fmi3Int32 orders[],
                                    fmi3Float64 values[], size_t nValues) {
    return unsupported(instance, __func__);
}

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) {
    return unsupported(instance, __func__);
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) {
    return unsupported(instance, __func__);
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) {
    return unsupported(instance, __func__);
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime) {
    return unsupported(instance, __func__);
}
