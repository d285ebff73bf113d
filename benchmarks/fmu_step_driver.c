/* Time fmi3DoStep of a co-simulation FMU from C (no importer overhead): the model's own cost.
 *   fmu_step_driver BINARY TOKEN RESOURCE_URI STEP N [VR ...]   -> "<microseconds per step>"
 * Each step is followed by one fmi3GetFloat64 of the given value references, if any. */
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "fmi3Functions.h"

static void log_message(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category,
                        fmi3String message) {
    (void)env;
    (void)status;
    fprintf(stderr, "%s: %s\n", category, message);
}

int main(int argc, char **argv) {
    fmi3ValueReference vrs[64];
    double values[64], h, t = 0.0, last;
    fmi3Boolean event, terminate, early;
    struct timespec t0, t1;
    int n, nv = 0;
    void *lib;
    fmi3Instance inst;
    if (argc < 6) {
        fprintf(stderr, "usage: %s BINARY TOKEN RESOURCE_URI STEP N [VR ...]\n", argv[0]);
        return 2;
    }
    lib = dlopen(argv[1], RTLD_NOW);
    if (!lib) {
        fprintf(stderr, "%s\n", dlerror());
        return 1;
    }
    fmi3InstantiateCoSimulationTYPE *instantiate = (fmi3InstantiateCoSimulationTYPE *)dlsym(
        lib, "fmi3InstantiateCoSimulation");
    fmi3EnterInitializationModeTYPE *enter = (fmi3EnterInitializationModeTYPE *)dlsym(
        lib, "fmi3EnterInitializationMode");
    fmi3ExitInitializationModeTYPE *exit_init = (fmi3ExitInitializationModeTYPE *)dlsym(
        lib, "fmi3ExitInitializationMode");
    fmi3DoStepTYPE *do_step = (fmi3DoStepTYPE *)dlsym(lib, "fmi3DoStep");
    fmi3GetFloat64TYPE *get = (fmi3GetFloat64TYPE *)dlsym(lib, "fmi3GetFloat64");
    h = atof(argv[4]);
    n = atoi(argv[5]);
    for (int i = 6; i < argc && nv < 64; i++) vrs[nv++] = (fmi3ValueReference)atoi(argv[i]);
    inst = instantiate("driver", argv[2], argv[3], fmi3False, fmi3False, fmi3False, fmi3False,
                       NULL, 0, NULL, log_message, NULL);
    if (!inst || enter(inst, fmi3False, 0.0, 0.0, fmi3False, 0.0) > fmi3Warning ||
        exit_init(inst) > fmi3Warning) {
        fprintf(stderr, "initialisation failed\n");
        return 1;
    }
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t0);
    for (int i = 0; i < n; i++) {
        if (do_step(inst, t, h, fmi3True, &event, &terminate, &early, &last) > fmi3Warning) {
            fprintf(stderr, "doStep failed at t = %g\n", t);
            return 1;
        }
        t += h;
        if (nv) get(inst, vrs, (size_t)nv, values, (size_t)nv);
    }
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t1);
    printf("%.4f\n", ((double)(t1.tv_sec - t0.tv_sec) * 1e9 + (double)(t1.tv_nsec - t0.tv_nsec)) /
                         n / 1e3);
    return 0;
}
