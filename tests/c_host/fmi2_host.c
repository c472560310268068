/*
 * A minimal FMI 2.0 co-simulation host in C, with no Python of its own.
 *
 * It proves that a rover-cosim FMU runs outside a Python process, with a clean
 * environment (rover-cosim's loader finds a libpython for pythonfmu's binary):
 *
 *   env -i ./fmi2_host BINARY.so file:///.../resources GUID STEP N "vr=value,..." "vr,vr,..." [nologger]
 *
 * dlopen()s the FMU binary, then fmi2Instantiate, fmi2SetupExperiment,
 * fmi2Enter/ExitInitializationMode (the "vr=value" pairs are set in between, with
 * fmi2SetReal, or fmi2SetInteger for "ivr=value"),
 * N x fmi2DoStep(t_k = k*STEP), fmi2GetReal of the listed value references,
 * fmi2Terminate, fmi2FreeInstance.  Prints the values, one per line, %.17g.
 * FMU log messages go to stderr, formatted as the FMI standard says (the message
 * is a printf format).  With "nologger" the callbacks carry no logger.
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
typedef fmi2Status (*IntegerIO)(fmi2Component, const fmi2ValueReference *, size_t, int *);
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
    if (argc != 8 && !(argc == 9 && strcmp(argv[8], "nologger") == 0)) {
        fprintf(stderr, "usage: %s BINARY.so RESOURCE_URI GUID STEP N SETS GETS [nologger]\n", argv[0]);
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
    IntegerIO set_integer = (IntegerIO)symbol(lib, "fmi2SetInteger");
    FreeInstance free_instance = (FreeInstance)symbol(lib, "fmi2FreeInstance");

    fmi2CallbackFunctions callbacks = {argc == 9 ? NULL : logger, calloc, free, NULL, NULL};
    fmi2Component c = instantiate("host", 1 /* fmi2CoSimulation */, argv[3], argv[2], &callbacks, 0, 1 /* loggingOn */);
    if (!c) {
        fprintf(stderr, "fmi2_host: fmi2Instantiate failed\n");
        return 1;
    }
    check(setup(c, 0, 0.0, 0.0, 1, h * n), "fmi2SetupExperiment");
    check(enter(c), "fmi2EnterInitializationMode");
    char *sets = strdup(argv[6]);
    for (char *item = strtok(sets, ","); item; item = strtok(NULL, ",")) {
        const int integer = item[0] == 'i';
        fmi2ValueReference vr = (fmi2ValueReference)strtoul(item + integer, NULL, 10);
        char *eq = strchr(item, '=');
        if (!eq) {
            fprintf(stderr, "fmi2_host: bad set %s (want vr=value or ivr=value)\n", item);
            return 2;
        }
        if (integer) {
            int value = atoi(eq + 1);
            check(set_integer(c, &vr, 1, &value), "fmi2SetInteger");
        } else {
            double value = atof(eq + 1);
            check(set_real(c, &vr, 1, &value), "fmi2SetReal");
        }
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
