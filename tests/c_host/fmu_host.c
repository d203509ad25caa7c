/*
 * A minimal FMI 2.0 co-simulation host in C, to show that the flexjoint FMUs run outside
 * Python hosts.  It loads an extracted FMU's binary with dlopen, holds one real input at a
 * constant value, steps to the stop time and prints the final values of two outputs.
 *
 *   fmu_host SO_PATH RESOURCE_URI GUID VR_IN VALUE VR_OUT1 VR_OUT2 STOP_TIME STEP_SIZE
 *
 * prints "OUT1 OUT2" (%.17g, so the doubles round-trip exactly) and exits with 0 when every
 * call returned fmi2OK and nothing was logged as an error, 1 otherwise.  A pythonfmu FMU
 * needs libpython in the process: run it through python_env.sh beside this file, which sets
 * LD_PRELOAD, PYTHONHOME and PYTHONPATH from a Python that has numpy (docs/interop.md).
 * The FMI headers are the standard's, as fmpy ships them (fmpy/c-code).
 */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>

#include "fmi2FunctionTypes.h"

static int errors_logged = 0;

static void logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status,
                   fmi2String category, fmi2String message, ...) {
    va_list args;
    (void)env;
    if (status >= fmi2Error) errors_logged++;
    fprintf(stderr, "[%s] %s (status %d): ", instance ? instance : "?",
            category ? category : "", (int)status);
    va_start(args, message);
    vfprintf(stderr, message ? message : "", args);
    va_end(args);
    fputc('\n', stderr);
}

static void *symbol(void *library, const char *name) {
    void *address = dlsym(library, name);
    if (!address) {
        fprintf(stderr, "fmu_host: %s not found: %s\n", name, dlerror());
        exit(1);
    }
    return address;
}

#define CHECK(call)                                                     \
    do {                                                                \
        fmi2Status status_ = (call);                                    \
        if (status_ != fmi2OK) {                                        \
            fprintf(stderr, "fmu_host: %s returned %d\n", #call, (int)status_); \
            return 1;                                                   \
        }                                                               \
    } while (0)

int main(int argc, char **argv) {
    if (argc != 10) {
        fprintf(stderr, "usage: %s SO_PATH RESOURCE_URI GUID VR_IN VALUE VR_OUT1 VR_OUT2 "
                        "STOP_TIME STEP_SIZE\n", argv[0]);
        return 2;
    }
    fmi2ValueReference vr_in = (fmi2ValueReference)strtoul(argv[4], NULL, 10);
    fmi2Real value = strtod(argv[5], NULL);
    fmi2ValueReference vr_out[2] = {(fmi2ValueReference)strtoul(argv[6], NULL, 10),
                                    (fmi2ValueReference)strtoul(argv[7], NULL, 10)};
    fmi2Real stop = strtod(argv[8], NULL), h = strtod(argv[9], NULL), out[2];

    void *library = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!library) {
        fprintf(stderr, "fmu_host: dlopen failed: %s\n", dlerror());
        return 1;
    }
    fmi2InstantiateTYPE *instantiate = (fmi2InstantiateTYPE *)symbol(library, "fmi2Instantiate");
    fmi2SetupExperimentTYPE *setup = (fmi2SetupExperimentTYPE *)symbol(library, "fmi2SetupExperiment");
    fmi2EnterInitializationModeTYPE *enter =
        (fmi2EnterInitializationModeTYPE *)symbol(library, "fmi2EnterInitializationMode");
    fmi2ExitInitializationModeTYPE *leave =
        (fmi2ExitInitializationModeTYPE *)symbol(library, "fmi2ExitInitializationMode");
    fmi2SetRealTYPE *set_real = (fmi2SetRealTYPE *)symbol(library, "fmi2SetReal");
    fmi2GetRealTYPE *get_real = (fmi2GetRealTYPE *)symbol(library, "fmi2GetReal");
    fmi2DoStepTYPE *do_step = (fmi2DoStepTYPE *)symbol(library, "fmi2DoStep");
    fmi2TerminateTYPE *terminate = (fmi2TerminateTYPE *)symbol(library, "fmi2Terminate");
    fmi2FreeInstanceTYPE *free_instance = (fmi2FreeInstanceTYPE *)symbol(library, "fmi2FreeInstance");

    fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    fmi2Component c = instantiate("c_host", fmi2CoSimulation, argv[3], argv[2], &callbacks,
                                  fmi2False, fmi2True);
    if (!c) {
        fprintf(stderr, "fmu_host: fmi2Instantiate failed\n");
        return 1;
    }
    CHECK(setup(c, fmi2False, 0.0, 0.0, fmi2True, stop));
    CHECK(enter(c));
    CHECK(set_real(c, &vr_in, 1, &value));
    CHECK(leave(c));
    long steps = (long)(stop / h + 0.5);
    for (long k = 0; k < steps; k++) {
        CHECK(do_step(c, k * h, h, fmi2True));
    }
    CHECK(get_real(c, vr_out, 2, out));
    CHECK(terminate(c));
    free_instance(c);
    dlclose(library);
    printf("%.17g %.17g\n", out[0], out[1]);
    return errors_logged ? 1 : 0;
}
