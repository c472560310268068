/*
 * A minimal FMI 2.0 co-simulation host in C, with no Python of its own.
 *
 * It proves that a rover-cosim FMU runs outside a Python process once libpython
 * is preloaded (pythonfmu's binary does not link it):
 *
 *   LD_PRELOAD=<LIBDIR>/libpython3.11.so.1.0 PYTHONPATH=<venv site-packages> \
 *     ./fmi2_host BINARY.so file:///.../resources GUID STEP N "vr=value,..." "vr,vr,..."
 *
 * dlopen()s the FMU binary, then fmi2Instantiate, fmi2SetupExperiment,
 * fmi2Enter/ExitInitializationMode (the "vr=value" pairs are set in between),
 * N x fmi2DoStep(t_k = k*STEP), fmi2GetReal of the listed value references,
 * fmi2Terminate, fmi2FreeInstance.  Prints the values, one per line, %.17g.
 * Exit status: 0 ok, 1 an FMI call failed, 2 bad arguments.
 */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef void *fmi2Component;
typedef unsigned int fmi2ValueReference;
typedef int fmi2Status; /* 0 OK, 1 Warning, 2 Discard, 3 Error, 4 Fatal, 5 Pending */

typedef struct {
    void (*logger)(void *, const char *, fmi2Status, const char *, const char *, ...);
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void (*stepFinished)(void *, fmi2Status);
    void *componentEnvironment;
} fmi2CallbackFunctions;

typedef fmi2Component (*Instantiate)(const char *, int, const char *, const char *,
                                     const fmi2CallbackFunctions *, int, int);
typedef fmi2Status (*SetupExperiment)(fmi2Component, int, double, double, int, double);
typedef fmi2Status (*Simple)(fmi2Component);
typedef fmi2Status (*DoStep)(fmi2Component, double, double, int);
typedef fmi2Status (*RealIO)(fmi2Component, const fmi2ValueReference *, size_t, double *);
typedef void (*FreeInstance)(fmi2Component);

static void logger(void *env, const char *instance, fmi2Status status, const char *category,
                   const char *message, ...) {
    va_list args;
    (void)env;
    fprintf(stderr, "[%s] status %d %s: ", instance ? instance : "?", status, category ? category : "");
    va_start(args, message);
    vfprintf(stderr, message, args);
    va_end(args);
    fputc('\n', stderr);
}

static void *symbol(void *lib, const char *name) {
    void *f = dlsym(lib, name);
    if (!f) {
        fprintf(stderr, "fmi2_host: %s not found: %s\n", name, dlerror());
        exit(1);
    }
    return f;
}

static void check(fmi2Status status, const char *what) {
    if (status > 1) {
        fprintf(stderr, "fmi2_host: %s returned status %d\n", what, status);
        exit(1);
    }
}

int main(int argc, char **argv) {
    if (argc != 8) {
        fprintf(stderr, "usage: %s BINARY.so RESOURCE_URI GUID STEP N SETS GETS\n", argv[0]);
        return 2;
    }
    const double h = atof(argv[4]);
    const long n = atol(argv[5]);
    void *lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, "fmi2_host: cannot load %s: %s\n", argv[1], dlerror());
        return 1;
    }
    Instantiate instantiate = (Instantiate)symbol(lib, "fmi2Instantiate");
    SetupExperiment setup = (SetupExperiment)symbol(lib, "fmi2SetupExperiment");
    Simple enter = (Simple)symbol(lib, "fmi2EnterInitializationMode");
    Simple exit_init = (Simple)symbol(lib, "fmi2ExitInitializationMode");
    Simple terminate = (Simple)symbol(lib, "fmi2Terminate");
    DoStep do_step = (DoStep)symbol(lib, "fmi2DoStep");
    RealIO set_real = (RealIO)symbol(lib, "fmi2SetReal");
    RealIO get_real = (RealIO)symbol(lib, "fmi2GetReal");
    FreeInstance free_instance = (FreeInstance)symbol(lib, "fmi2FreeInstance");

    fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    fmi2Component c = instantiate("host", 1 /* fmi2CoSimulation */, argv[3], argv[2], &callbacks, 0, 0);
    if (!c) {
        fprintf(stderr, "fmi2_host: fmi2Instantiate failed\n");
        return 1;
    }
    check(setup(c, 0, 0.0, 0.0, 1, h * n), "fmi2SetupExperiment");
    check(enter(c), "fmi2EnterInitializationMode");
    char *sets = strdup(argv[6]);
    for (char *item = strtok(sets, ","); item; item = strtok(NULL, ",")) {
        fmi2ValueReference vr = (fmi2ValueReference)strtoul(item, NULL, 10);
        char *eq = strchr(item, '=');
        if (!eq) {
            fprintf(stderr, "fmi2_host: bad set %s (want vr=value)\n", item);
            return 2;
        }
        double value = atof(eq + 1);
        check(set_real(c, &vr, 1, &value), "fmi2SetReal");
    }
    check(exit_init(c), "fmi2ExitInitializationMode");
    for (long k = 0; k < n; ++k)
        check(do_step(c, k * h, h, 1), "fmi2DoStep"); /* t_k = k*h, an integer count */
    char *gets = strdup(argv[7]);
    for (char *item = strtok(gets, ","); item; item = strtok(NULL, ",")) {
        fmi2ValueReference vr = (fmi2ValueReference)strtoul(item, NULL, 10);
        double value;
        check(get_real(c, &vr, 1, &value), "fmi2GetReal");
        printf("%.17g\n", value);
    }
    check(terminate(c), "fmi2Terminate");
    free_instance(c);
    free(sets);
    free(gets);
    return 0;
}
