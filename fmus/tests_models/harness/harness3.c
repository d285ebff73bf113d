/* Drives an FMI 3 FMU binary through a full co-simulation and a model-exchange run, FMU state
 * round trips, directional derivatives and a few misuses; used under valgrind memcheck.
 * usage: harness3 BINARY.so TOKEN N_STEPS */
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"

#define LOAD(T, name)                                                                      \
    T *name = (T *)dlsym(lib, #name);                                                      \
    if (!name) {                                                                           \
        fprintf(stderr, "missing %s\n", #name);                                            \
        return 2;                                                                          \
    }

static void logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category,
                   fmi3String message) {
    (void)env;
    (void)status;
    (void)category;
    (void)message;
}

int main(int argc, char **argv) {
    void *lib;
    fmi3Instance cs, me;
    fmi3FMUState state = NULL, copy = NULL;
    size_t size = 0, nx = 0;
    unsigned char *buf;
    double y[4], x[64], dx[64], t = 0.0, h = 1e-3, seed = 1.0, sens = 0.0;
    fmi3ValueReference vr_time = 0;
    fmi3Boolean b1, b2, b3, b4, defined;
    double next;
    int n_steps, fails = 0;
    if (argc < 4) return 2;
    n_steps = atoi(argv[3]);
    lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, "%s\n", dlerror());
        return 2;
    }
    {
        LOAD(fmi3InstantiateCoSimulationTYPE, fmi3InstantiateCoSimulation)
        LOAD(fmi3InstantiateModelExchangeTYPE, fmi3InstantiateModelExchange)
        LOAD(fmi3EnterInitializationModeTYPE, fmi3EnterInitializationMode)
        LOAD(fmi3ExitInitializationModeTYPE, fmi3ExitInitializationMode)
        LOAD(fmi3DoStepTYPE, fmi3DoStep)
        LOAD(fmi3GetFloat64TYPE, fmi3GetFloat64)
        LOAD(fmi3SetFloat64TYPE, fmi3SetFloat64)
        LOAD(fmi3GetFMUStateTYPE, fmi3GetFMUState)
        LOAD(fmi3SetFMUStateTYPE, fmi3SetFMUState)
        LOAD(fmi3FreeFMUStateTYPE, fmi3FreeFMUState)
        LOAD(fmi3SerializedFMUStateSizeTYPE, fmi3SerializedFMUStateSize)
        LOAD(fmi3SerializeFMUStateTYPE, fmi3SerializeFMUState)
        LOAD(fmi3DeserializeFMUStateTYPE, fmi3DeserializeFMUState)
        LOAD(fmi3GetDirectionalDerivativeTYPE, fmi3GetDirectionalDerivative)
        LOAD(fmi3TerminateTYPE, fmi3Terminate)
        LOAD(fmi3FreeInstanceTYPE, fmi3FreeInstance)
        LOAD(fmi3GetNumberOfContinuousStatesTYPE, fmi3GetNumberOfContinuousStates)
        LOAD(fmi3UpdateDiscreteStatesTYPE, fmi3UpdateDiscreteStates)
        LOAD(fmi3EnterContinuousTimeModeTYPE, fmi3EnterContinuousTimeMode)
        LOAD(fmi3EnterEventModeTYPE, fmi3EnterEventMode)
        LOAD(fmi3SetTimeTYPE, fmi3SetTime)
        LOAD(fmi3GetContinuousStatesTYPE, fmi3GetContinuousStates)
        LOAD(fmi3SetContinuousStatesTYPE, fmi3SetContinuousStates)
        LOAD(fmi3GetContinuousStateDerivativesTYPE, fmi3GetContinuousStateDerivatives)

        /* co-simulation */
        cs = fmi3InstantiateCoSimulation("cs", argv[2], NULL, fmi3False, fmi3False, fmi3False,
                                         fmi3False, NULL, 0, NULL, logger, NULL);
        if (!cs) return 3;
        fails += fmi3DoStep(cs, 0.0, h, fmi3True, &b1, &b2, &b3, &next) != fmi3Error;
        fails += fmi3EnterInitializationMode(cs, fmi3False, 0.0, 0.0, fmi3False, 0.0) != fmi3OK;
        fails += fmi3ExitInitializationMode(cs) != fmi3OK;
        for (int k = 0; k < n_steps; k++) {
            fails += fmi3DoStep(cs, t, h, fmi3True, &b1, &b2, &b3, &next) != fmi3OK;
            t += h;
            fmi3GetFloat64(cs, &vr_time, 1, y, 1);
            if (k == n_steps / 2) {
                fails += fmi3GetFMUState(cs, &state) != fmi3OK;
                fails += fmi3SerializedFMUStateSize(cs, state, &size) != fmi3OK;
                buf = malloc(size);
                fails += fmi3SerializeFMUState(cs, state, buf, size) != fmi3OK;
                fails += fmi3DeserializeFMUState(cs, buf, size, &copy) != fmi3OK;
                fails += fmi3DeserializeFMUState(cs, buf, size - 1, &copy) != fmi3Error;
                free(buf);
                fails += fmi3SetFMUState(cs, copy) != fmi3OK;
                fails += fmi3FreeFMUState(cs, &copy) != fmi3OK;
                fails += fmi3FreeFMUState(cs, &copy) != fmi3OK; /* NULL: no-op */
            }
        }
        fails += fmi3DoStep(cs, t, -1.0, fmi3True, &b1, &b2, &b3, &next) != fmi3Error;
        fails += fmi3SetFMUState(cs, state) != fmi3OK; /* state stays owned until freed */
        fmi3Terminate(cs);
        fmi3FreeInstance(cs);
        fmi3FreeInstance(cs); /* double free: ignored */

        /* model exchange with explicit Euler and time events */
        me = fmi3InstantiateModelExchange("me", argv[2], NULL, fmi3False, fmi3False, NULL,
                                          logger);
        if (!me) return 3;
        fmi3GetNumberOfContinuousStates(me, &nx);
        if (nx > 64) return 4;
        fails += fmi3EnterInitializationMode(me, fmi3False, 0.0, 0.0, fmi3False, 0.0) != fmi3OK;
        fails += fmi3ExitInitializationMode(me) != fmi3OK;
        fails += fmi3UpdateDiscreteStates(me, &b1, &b2, &b3, &b4, &defined, &next) != fmi3OK;
        fails += fmi3EnterContinuousTimeMode(me) != fmi3OK;
        t = 0.0;
        for (int k = 0; k < n_steps; k++) {
            fmi3GetContinuousStates(me, x, nx);
            fmi3GetContinuousStateDerivatives(me, dx, nx);
            for (size_t i = 0; i < nx; i++) x[i] += h * dx[i];
            t = (k + 1) * h;
            fmi3SetTime(me, t);
            fmi3SetContinuousStates(me, x, nx);
            if (defined && t + 1e-12 >= next) {
                fmi3EnterEventMode(me);
                fmi3UpdateDiscreteStates(me, &b1, &b2, &b3, &b4, &defined, &next);
                fmi3EnterContinuousTimeMode(me);
            }
        }
        if (nx > 0) {
            fmi3ValueReference unknown = 0, known = 0;
            (void)unknown;
            (void)known;
        }
        fails += fmi3GetDirectionalDerivative(me, &vr_time, 1, &vr_time, 1, &seed, 1, &sens,
                                              1) != fmi3Error; /* time is not a known */
        fmi3Terminate(me);
        fmi3FreeInstance(me);
    }
    dlclose(lib);
    printf("fails=%d\n", fails);
    return fails ? 1 : 0;
}
