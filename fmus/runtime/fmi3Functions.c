/* FMI 3.0 glue: every function checks the instance and the call order, then calls the
 * version-independent runtime (instance.c). Only Float64 variables exist; clocks, scheduled
 * execution and configuration mode are not offered and answer with an error. */
#include <math.h>
#include <string.h>

#include "fmi3Functions.h"
#include "instance.h"

#define ME_MODES (MODE_EVENT | MODE_CONTINUOUS)

/* Reject a freed/foreign pointer, then a call in a mode outside M. */
#define BEGIN(F, M)                                                                        \
    Instance *inst = (Instance *)instance;                                                 \
    if (!inst_alive(inst)) return fmi3Error;                                               \
    if (!inst_allowed(inst, F, (M))) return fmi3Error

#define REQUIRE_IFACE(F, I)                                                                \
    if (inst->iface != (I)) {                                                              \
        inst_log(inst, ST_ERROR, "logStatusError", "%s: not available for %s", F,          \
                 inst->iface == IFACE_CS ? "co-simulation" : "model exchange");            \
        return fmi3Error;                                                                  \
    }

#define UNSUPPORTED(F)                                                                     \
    BEGIN(F, MODES_ANY);                                                                   \
    inst_log(inst, ST_ERROR, "logStatusError", "%s: not supported by this FMU", F);        \
    return fmi3Error

/* Typed get/set for the types this FMU has no variables of. */
#define NO_TYPE(F)                                                                         \
    BEGIN(F, MODES_ANY);                                                                   \
    (void)values;                                                                          \
    (void)nValues;                                                                         \
    return (fmi3Status)inst_no_such_type(inst, F, valueReferences, nValueReferences)

static void log_fmi3(const Instance *inst, Status status, const char *category, const char *msg) {
    fmi3LogMessageCallback logger = (fmi3LogMessageCallback)inst->logger;
    if (logger) logger(inst->env, (fmi3Status)status, category, msg);
}

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    BEGIN("fmi3SetDebugLogging", MODES_ANY);
    (void)nCategories;
    (void)categories;
    inst->logging_on = loggingOn != fmi3False;
    return fmi3OK;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName,
                                          fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible,
                                          fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    (void)resourcePath;
    (void)visible;
    return inst_new(instanceName, instantiationToken, IFACE_ME, loggingOn != fmi3False, log_fmi3,
                    (Callback)logMessage, instanceEnvironment);
}

fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
    fmi3Boolean earlyReturnAllowed, const fmi3ValueReference requiredIntermediateVariables[],
    size_t nRequiredIntermediateVariables, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3IntermediateUpdateCallback intermediateUpdate) {
    (void)resourcePath;
    (void)visible;
    (void)eventModeUsed; /* hasEventMode="false": the FMU handles its sample hits itself */
    (void)earlyReturnAllowed;
    (void)requiredIntermediateVariables;
    (void)nRequiredIntermediateVariables;
    (void)intermediateUpdate;
    return inst_new(instanceName, instantiationToken, IFACE_CS, loggingOn != fmi3False, log_fmi3,
                    (Callback)logMessage, instanceEnvironment);
}

fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
    fmi3LockPreemptionCallback lockPreemption, fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instanceName;
    (void)instantiationToken;
    (void)resourcePath;
    (void)visible;
    (void)loggingOn;
    (void)clockUpdate;
    (void)lockPreemption;
    (void)unlockPreemption;
    if (logMessage)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   "fmi3InstantiateScheduledExecution: not supported by this FMU");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance) { inst_free((Instance *)instance); }

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined,
                                       fmi3Float64 tolerance, fmi3Float64 startTime,
                                       fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    BEGIN("fmi3EnterInitializationMode", MODE_INSTANTIATED);
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    return (fmi3Status)inst_enter_init(inst, "fmi3EnterInitializationMode", startTime);
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    BEGIN("fmi3ExitInitializationMode", MODE_INIT);
    return (fmi3Status)inst_exit_init(inst, "fmi3ExitInitializationMode");
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance) {
    BEGIN("fmi3EnterEventMode", MODE_CONTINUOUS);
    REQUIRE_IFACE("fmi3EnterEventMode", IFACE_ME);
    inst->mode = MODE_EVENT;
    return fmi3OK;
}

fmi3Status fmi3Terminate(fmi3Instance instance) {
    BEGIN("fmi3Terminate", MODE_EVENT | MODE_CONTINUOUS | MODE_STEP);
    inst->mode = MODE_TERMINATED;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance instance) {
    BEGIN("fmi3Reset", MODES_ANY);
    inst_reset(inst);
    return fmi3OK;
}

/* ---- getting and setting ---- */

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, fmi3Float64 values[], size_t nValues) {
    BEGIN("fmi3GetFloat64", MODES_ANY);
    if (nValues != nValueReferences) {
        inst_log(inst, ST_ERROR, "logStatusError",
                 "fmi3GetFloat64: nValues = %zu but nValueReferences = %zu (scalars only)",
                 nValues, nValueReferences);
        return fmi3Error;
    }
    return (fmi3Status)inst_get(inst, "fmi3GetFloat64", valueReferences, nValueReferences,
                                values);
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, const fmi3Float64 values[], size_t nValues) {
    BEGIN("fmi3SetFloat64", MODES_ANY);
    if (nValues != nValueReferences) {
        inst_log(inst, ST_ERROR, "logStatusError",
                 "fmi3SetFloat64: nValues = %zu but nValueReferences = %zu (scalars only)",
                 nValues, nValueReferences);
        return fmi3Error;
    }
    return (fmi3Status)inst_set(inst, "fmi3SetFloat64", valueReferences, nValueReferences,
                                values);
}

#define TYPED_GET(NAME, T)                                                                 \
    fmi3Status NAME(fmi3Instance instance, const fmi3ValueReference valueReferences[],      \
                    size_t nValueReferences, T values[], size_t nValues) {                 \
        NO_TYPE(#NAME);                                                                    \
    }
#define TYPED_SET(NAME, T)                                                                 \
    fmi3Status NAME(fmi3Instance instance, const fmi3ValueReference valueReferences[],      \
                    size_t nValueReferences, const T values[], size_t nValues) {           \
        NO_TYPE(#NAME);                                                                    \
    }

TYPED_GET(fmi3GetFloat32, fmi3Float32)
TYPED_GET(fmi3GetInt8, fmi3Int8)
TYPED_GET(fmi3GetUInt8, fmi3UInt8)
TYPED_GET(fmi3GetInt16, fmi3Int16)
TYPED_GET(fmi3GetUInt16, fmi3UInt16)
TYPED_GET(fmi3GetInt32, fmi3Int32)
TYPED_GET(fmi3GetUInt32, fmi3UInt32)
TYPED_GET(fmi3GetInt64, fmi3Int64)
TYPED_GET(fmi3GetUInt64, fmi3UInt64)
TYPED_GET(fmi3GetBoolean, fmi3Boolean)
TYPED_GET(fmi3GetString, fmi3String)
TYPED_SET(fmi3SetFloat32, fmi3Float32)
TYPED_SET(fmi3SetInt8, fmi3Int8)
TYPED_SET(fmi3SetUInt8, fmi3UInt8)
TYPED_SET(fmi3SetInt16, fmi3Int16)
TYPED_SET(fmi3SetUInt16, fmi3UInt16)
TYPED_SET(fmi3SetInt32, fmi3Int32)
TYPED_SET(fmi3SetUInt32, fmi3UInt32)
TYPED_SET(fmi3SetInt64, fmi3Int64)
TYPED_SET(fmi3SetUInt64, fmi3UInt64)
TYPED_SET(fmi3SetBoolean, fmi3Boolean)
TYPED_SET(fmi3SetString, fmi3String)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                         size_t nValueReferences, size_t valueSizes[], fmi3Binary values[],
                         size_t nValues) {
    (void)valueSizes;
    NO_TYPE("fmi3GetBinary");
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                         size_t nValueReferences, const size_t valueSizes[],
                         const fmi3Binary values[], size_t nValues) {
    (void)valueSizes;
    NO_TYPE("fmi3SetBinary");
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, fmi3Clock values[]) {
    const size_t nValues = nValueReferences;
    NO_TYPE("fmi3GetClock");
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, const fmi3Clock values[]) {
    const size_t nValues = nValueReferences;
    NO_TYPE("fmi3SetClock");
}

/* ---- dependencies ---- */

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance,
                                               fmi3ValueReference valueReference,
                                               size_t *nDependencies) {
    (void)valueReference;
    (void)nDependencies;
    UNSUPPORTED("fmi3GetNumberOfVariableDependencies");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[],
                                       fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[],
                                       fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies) {
    (void)dependent;
    (void)elementIndicesOfDependent;
    (void)independents;
    (void)elementIndicesOfIndependents;
    (void)dependencyKinds;
    (void)nDependencies;
    UNSUPPORTED("fmi3GetVariableDependencies");
}

/* ---- FMU state ---- */

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    BEGIN("fmi3GetFMUState", MODES_ANY);
    return (fmi3Status)inst_get_state(inst, "fmi3GetFMUState", FMUState);
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    BEGIN("fmi3SetFMUState", MODES_ANY);
    return (fmi3Status)inst_set_state(inst, "fmi3SetFMUState", FMUState);
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    BEGIN("fmi3FreeFMUState", MODES_ANY);
    return (fmi3Status)inst_free_state(inst, "fmi3FreeFMUState", FMUState);
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState,
                                      size_t *size) {
    BEGIN("fmi3SerializedFMUStateSize", MODES_ANY);
    (void)FMUState;
    if (!size) return fmi3Error;
    *size = inst_serialized_size();
    return fmi3OK;
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState,
                                 fmi3Byte serializedState[], size_t size) {
    BEGIN("fmi3SerializeFMUState", MODES_ANY);
    return (fmi3Status)inst_serialize(inst, "fmi3SerializeFMUState", FMUState, serializedState,
                                      size);
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[],
                                   size_t size, fmi3FMUState *FMUState) {
    BEGIN("fmi3DeserializeFMUState", MODES_ANY);
    return (fmi3Status)inst_deserialize(inst, "fmi3DeserializeFMUState", serializedState, size,
                                        FMUState);
}

/* ---- derivatives ---- */

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance,
                                        const fmi3ValueReference unknowns[], size_t nUnknowns,
                                        const fmi3ValueReference knowns[], size_t nKnowns,
                                        const fmi3Float64 seed[], size_t nSeed,
                                        fmi3Float64 sensitivity[], size_t nSensitivity) {
    BEGIN("fmi3GetDirectionalDerivative", MODES_AFTER_INSTANTIATED);
    if (nSeed != nKnowns || nSensitivity != nUnknowns) {
        inst_log(inst, ST_ERROR, "logStatusError",
                 "fmi3GetDirectionalDerivative: nSeed = %zu (nKnowns = %zu), nSensitivity = %zu "
                 "(nUnknowns = %zu) must match",
                 nSeed, nKnowns, nSensitivity, nUnknowns);
        return fmi3Error;
    }
    return (fmi3Status)inst_directional(inst, "fmi3GetDirectionalDerivative", unknowns,
                                        nUnknowns, knowns, nKnowns, seed, sensitivity);
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                    size_t nUnknowns, const fmi3ValueReference knowns[],
                                    size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
                                    fmi3Float64 sensitivity[], size_t nSensitivity) {
    BEGIN("fmi3GetAdjointDerivative", MODES_AFTER_INSTANTIATED);
    if (nSeed != nUnknowns || nSensitivity != nKnowns) {
        inst_log(inst, ST_ERROR, "logStatusError",
                 "fmi3GetAdjointDerivative: nSeed = %zu (nUnknowns = %zu), nSensitivity = %zu "
                 "(nKnowns = %zu) must match",
                 nSeed, nUnknowns, nSensitivity, nKnowns);
        return fmi3Error;
    }
    return (fmi3Status)inst_partials(inst, "fmi3GetAdjointDerivative", unknowns, nUnknowns,
                                     knowns, nKnowns, seed, sensitivity, 1);
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance,
                                    const fmi3ValueReference valueReferences[],
                                    size_t nValueReferences, const fmi3Int32 orders[],
                                    fmi3Float64 values[], size_t nValues) {
    (void)valueReferences;
    (void)nValueReferences;
    (void)orders;
    (void)values;
    (void)nValues;
    UNSUPPORTED("fmi3GetOutputDerivatives");
}

/* ---- configuration mode and clocks: not offered ---- */

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) {
    UNSUPPORTED("fmi3EnterConfigurationMode");
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) {
    UNSUPPORTED("fmi3ExitConfigurationMode");
}

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance,
                                  const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, fmi3Float64 intervals[],
                                  fmi3IntervalQualifier qualifiers[]) {
    (void)valueReferences;
    (void)nValueReferences;
    (void)intervals;
    (void)qualifiers;
    UNSUPPORTED("fmi3GetIntervalDecimal");
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance instance,
                                   const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, fmi3UInt64 counters[],
                                   fmi3UInt64 resolutions[], fmi3IntervalQualifier qualifiers[]) {
    (void)valueReferences;
    (void)nValueReferences;
    (void)counters;
    (void)resolutions;
    (void)qualifiers;
    UNSUPPORTED("fmi3GetIntervalFraction");
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, fmi3Float64 shifts[]) {
    (void)valueReferences;
    (void)nValueReferences;
    (void)shifts;
    UNSUPPORTED("fmi3GetShiftDecimal");
}

fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, fmi3UInt64 counters[],
                                fmi3UInt64 resolutions[]) {
    (void)valueReferences;
    (void)nValueReferences;
    (void)counters;
    (void)resolutions;
    UNSUPPORTED("fmi3GetShiftFraction");
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance,
                                  const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, const fmi3Float64 intervals[]) {
    (void)valueReferences;
    (void)nValueReferences;
    (void)intervals;
    UNSUPPORTED("fmi3SetIntervalDecimal");
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance instance,
                                   const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, const fmi3UInt64 counters[],
                                   const fmi3UInt64 resolutions[]) {
    (void)valueReferences;
    (void)nValueReferences;
    (void)counters;
    (void)resolutions;
    UNSUPPORTED("fmi3SetIntervalFraction");
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, const fmi3Float64 shifts[]) {
    (void)valueReferences;
    (void)nValueReferences;
    (void)shifts;
    UNSUPPORTED("fmi3SetShiftDecimal");
}

fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, const fmi3UInt64 counters[],
                                const fmi3UInt64 resolutions[]) {
    (void)valueReferences;
    (void)nValueReferences;
    (void)counters;
    (void)resolutions;
    UNSUPPORTED("fmi3SetShiftFraction");
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) {
    UNSUPPORTED("fmi3EvaluateDiscreteStates");
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation,
                                    fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged,
                                    fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime) {
    int defined = 0, changed = 0;
    double next = 0.0;
    Status status;
    BEGIN("fmi3UpdateDiscreteStates", MODE_EVENT);
    status = inst_update_discrete(inst, "fmi3UpdateDiscreteStates", &defined, &next, &changed);
    if (discreteStatesNeedUpdate) *discreteStatesNeedUpdate = fmi3False;
    if (terminateSimulation) *terminateSimulation = fmi3False;
    if (nominalsOfContinuousStatesChanged) *nominalsOfContinuousStatesChanged = fmi3False;
    if (valuesOfContinuousStatesChanged)
        *valuesOfContinuousStatesChanged = changed ? fmi3True : fmi3False;
    if (nextEventTimeDefined) *nextEventTimeDefined = defined ? fmi3True : fmi3False;
    if (nextEventTime) *nextEventTime = next;
    return (fmi3Status)status;
}

/* ---- model exchange ---- */

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) {
    BEGIN("fmi3EnterContinuousTimeMode", MODE_EVENT);
    REQUIRE_IFACE("fmi3EnterContinuousTimeMode", IFACE_ME);
    inst->mode = MODE_CONTINUOUS;
    return fmi3OK;
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance,
                                       fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode,
                                       fmi3Boolean *terminateSimulation) {
    BEGIN("fmi3CompletedIntegratorStep", MODE_CONTINUOUS);
    (void)noSetFMUStatePriorToCurrentPoint;
    if (enterEventMode) *enterEventMode = fmi3False;
    if (terminateSimulation) *terminateSimulation = fmi3False;
    return fmi3OK;
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
    BEGIN("fmi3SetTime", ME_MODES);
    return (fmi3Status)inst_set_time(inst, "fmi3SetTime", time);
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
                                   size_t nContinuousStates) {
    BEGIN("fmi3SetContinuousStates", MODE_CONTINUOUS);
    return (fmi3Status)inst_set_states(inst, "fmi3SetContinuousStates", continuousStates,
                                       nContinuousStates);
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                             size_t nContinuousStates) {
    BEGIN("fmi3GetContinuousStateDerivatives", MODE_INIT | ME_MODES | MODE_TERMINATED);
    REQUIRE_IFACE("fmi3GetContinuousStateDerivatives", IFACE_ME);
    return (fmi3Status)inst_get_derivatives(inst, "fmi3GetContinuousStateDerivatives",
                                            derivatives, nContinuousStates);
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[],
                                  size_t nEventIndicators) {
    BEGIN("fmi3GetEventIndicators", MODE_INIT | ME_MODES | MODE_TERMINATED);
    (void)eventIndicators;
    return (fmi3Status)inst_check_count(inst, "fmi3GetEventIndicators", "event indicators",
                                        nEventIndicators, 0);
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[],
                                   size_t nContinuousStates) {
    BEGIN("fmi3GetContinuousStates", MODE_INIT | ME_MODES | MODE_TERMINATED);
    REQUIRE_IFACE("fmi3GetContinuousStates", IFACE_ME);
    return (fmi3Status)inst_get_states(inst, "fmi3GetContinuousStates", continuousStates,
                                       nContinuousStates);
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[],
                                             size_t nContinuousStates) {
    BEGIN("fmi3GetNominalsOfContinuousStates", MODES_ANY & ~MODE_STEP);
    return (fmi3Status)inst_get_nominals(inst, "fmi3GetNominalsOfContinuousStates", nominals,
                                         nContinuousStates);
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators) {
    BEGIN("fmi3GetNumberOfEventIndicators", MODES_ANY);
    if (!nEventIndicators) return fmi3Error;
    *nEventIndicators = 0;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates) {
    BEGIN("fmi3GetNumberOfContinuousStates", MODES_ANY);
    if (!nContinuousStates) return fmi3Error;
    *nContinuousStates = (size_t)model_info.nx;
    return fmi3OK;
}

/* ---- co-simulation ---- */

fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    BEGIN("fmi3EnterStepMode", MODES_ANY);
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
    BEGIN("fmi3DoStep", MODE_STEP);
    (void)noSetFMUStatePriorToCurrentPoint;
    status = inst_do_step(inst, "fmi3DoStep", currentCommunicationPoint, communicationStepSize);
    if (eventHandlingNeeded) *eventHandlingNeeded = fmi3False;
    if (terminateSimulation) *terminateSimulation = fmi3False;
    if (earlyReturn) *earlyReturn = fmi3False;
    if (lastSuccessfulTime) *lastSuccessfulTime = inst->v[VR_TIME];
    return (fmi3Status)status;
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime) {
    (void)clockReference;
    (void)activationTime;
    UNSUPPORTED("fmi3ActivateModelPartition");
}
