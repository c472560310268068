/*
 * rover-cosim's FMI 2.0 loader for pythonfmu FMUs (Linux).
 *
 * pythonfmu's binary calls the Python C API but does not link libpython: it
 * loads only into a process that already has Python (fmpy, libcosimpy).  This
 * library sits in its place as binaries/linux64/<modelIdentifier>.so, with
 * pythonfmu's own binary beside it as libpythonfmu-export.so, and makes the FMU
 * loadable by any host:
 *
 *   1. At fmi2Instantiate it checks whether the process already has the Python
 *      C API (a Python executable, static or dynamic, or a libpython loaded by
 *      the host).  Only if it has none, it dlopens one with RTLD_GLOBAL: the one
 *      named by $ROVER_COSIM_LIBPYTHON, else the build machine's, else
 *      libpython3.X.so.1.0 from the library search path.  A second libpython
 *      is never loaded into a process that has one.
 *   2. If that Python is not initialized yet (a C host), it initializes it, once
 *      per process whatever number of FMUs the process loads, from any thread,
 *      and releases the GIL (see "starting Python" below): so FMUs can be
 *      instantiated, stepped and freed from several threads at once.
 *   3. It dlopens pythonfmu's binary and forwards every FMI call to it.
 *   4. It hands pythonfmu a resource location that pythonfmu's naive parsing
 *      reads correctly (the URI percent-decoded), and a logger that passes
 *      pythonfmu's messages to the host as data: pythonfmu hands its text to
 *      the host as the printf format, so a '%' in it would be read as a
 *      conversion; here every '%' is escaped as "%%".
 *
 * Failing to find a Python is one line through the host's FMI logger (stderr
 * when there is none) saying what was looked for and how to point the FMU at
 * a Python, and fmi2Instantiate returns NULL.
 *
 * Steps 1 and 2 (finding and starting Python) are python_host.h, which the
 * FMI 3.0 loader (python_loader3.c) shares; the rest is FMI 2.0's.
 *
 * Built by build_scripts/build_fmus.py with BUILD_LIBPYTHON (the build
 * Python's shared library, or "") and BUILD_PYTHON_VERSION ("3.11") defined;
 * python_lock.c is built beside it as librover_cosim_python_lock.so.
 */
#define _GNU_SOURCE
#include "python_host.h" /* finding and starting Python, shared with the FMI 3.0 loader */

#define REAL_LIBRARY "libpythonfmu-export.so"

/* ---- FMI 2.0 types (as the standard defines them) ---------------------- */

typedef void *fmi2Component;
typedef void *fmi2ComponentEnvironment;
typedef void *fmi2FMUstate;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Integer;
typedef int fmi2Boolean;
typedef char fmi2Char;
typedef const fmi2Char *fmi2String;
typedef char fmi2Byte;
typedef int fmi2Status; /* fmi2OK .. fmi2Pending */
typedef int fmi2Type;
typedef int fmi2StatusKind;

enum { fmi2OK = 0, fmi2Warning = 1, fmi2Discard = 2, fmi2Error = 3, fmi2Fatal = 4 };

typedef void (*fmi2CallbackLogger)(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String, fmi2String, ...);
typedef void *(*fmi2CallbackAllocateMemory)(size_t, size_t);
typedef void (*fmi2CallbackFreeMemory)(void *);
typedef void (*fmi2StepFinished)(fmi2ComponentEnvironment, fmi2Status);

typedef struct {
    fmi2CallbackLogger logger;
    fmi2CallbackAllocateMemory allocateMemory;
    fmi2CallbackFreeMemory freeMemory;
    fmi2StepFinished stepFinished;
    fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;

/* ---- one instance: the host's callbacks, ours for pythonfmu, its component --- */

typedef struct Instance {
    fmi2CallbackFunctions host;     /* what the host gave us */
    fmi2CallbackFunctions inner;    /* what pythonfmu gets: it keeps a pointer to this */
    fmi2Component real;             /* pythonfmu's component */
    /* What pythonfmu's component was instantiated with: a freed instance is reused
     * (see "reusing instances") only for an fmi2Instantiate with the same. */
    char *name, *guid, *location;
    fmi2Type type;
    fmi2Boolean visible;
    int healthy;                    /* every call so far returned fmi2OK or fmi2Warning */
    struct Instance *next;          /* in the list of idle instances */
} Instance;

#define REAL(c) (((Instance *)(c))->real)

/* ---- pythonfmu's functions, looked up once ------------------------------ */

#define FMI_FUNCTIONS(X)                                                                               \
    X(fmi2Component, fmi2Instantiate, (fmi2String, fmi2Type, fmi2String, fmi2String,                    \
                                       const fmi2CallbackFunctions *, fmi2Boolean, fmi2Boolean))        \
    X(void, fmi2FreeInstance, (fmi2Component))                                                         \
    X(fmi2Status, fmi2SetDebugLogging, (fmi2Component, fmi2Boolean, size_t, const fmi2String[]))       \
    X(fmi2Status, fmi2SetupExperiment, (fmi2Component, fmi2Boolean, fmi2Real, fmi2Real, fmi2Boolean,   \
                                        fmi2Real))                                                     \
    X(fmi2Status, fmi2EnterInitializationMode, (fmi2Component))                                        \
    X(fmi2Status, fmi2ExitInitializationMode, (fmi2Component))                                         \
    X(fmi2Status, fmi2Terminate, (fmi2Component))                                                      \
    X(fmi2Status, fmi2Reset, (fmi2Component))                                                          \
    X(fmi2Status, fmi2GetReal, (fmi2Component, const fmi2ValueReference[], size_t, fmi2Real[]))       \
    X(fmi2Status, fmi2GetInteger, (fmi2Component, const fmi2ValueReference[], size_t, fmi2Integer[]))  \
    X(fmi2Status, fmi2GetBoolean, (fmi2Component, const fmi2ValueReference[], size_t, fmi2Boolean[]))  \
    X(fmi2Status, fmi2GetString, (fmi2Component, const fmi2ValueReference[], size_t, fmi2String[]))    \
    X(fmi2Status, fmi2SetReal, (fmi2Component, const fmi2ValueReference[], size_t, const fmi2Real[]))  \
    X(fmi2Status, fmi2SetInteger, (fmi2Component, const fmi2ValueReference[], size_t,                  \
                                   const fmi2Integer[]))                                               \
    X(fmi2Status, fmi2SetBoolean, (fmi2Component, const fmi2ValueReference[], size_t,                  \
                                   const fmi2Boolean[]))                                               \
    X(fmi2Status, fmi2SetString, (fmi2Component, const fmi2ValueReference[], size_t, const fmi2String[])) \
    X(fmi2Status, fmi2GetFMUstate, (fmi2Component, fmi2FMUstate *))                                    \
    X(fmi2Status, fmi2SetFMUstate, (fmi2Component, fmi2FMUstate))                                      \
    X(fmi2Status, fmi2FreeFMUstate, (fmi2Component, fmi2FMUstate *))                                   \
    X(fmi2Status, fmi2SerializedFMUstateSize, (fmi2Component, fmi2FMUstate, size_t *))                 \
    X(fmi2Status, fmi2SerializeFMUstate, (fmi2Component, fmi2FMUstate, fmi2Byte[], size_t))            \
    X(fmi2Status, fmi2DeSerializeFMUstate, (fmi2Component, const fmi2Byte[], size_t, fmi2FMUstate *))  \
    X(fmi2Status, fmi2GetDirectionalDerivative, (fmi2Component, const fmi2ValueReference[], size_t,    \
                                                 const fmi2ValueReference[], size_t, const fmi2Real[], \
                                                 fmi2Real[]))                                          \
    X(fmi2Status, fmi2SetRealInputDerivatives, (fmi2Component, const fmi2ValueReference[], size_t,     \
                                                const fmi2Integer[], const fmi2Real[]))                \
    X(fmi2Status, fmi2GetRealOutputDerivatives, (fmi2Component, const fmi2ValueReference[], size_t,    \
                                                 const fmi2Integer[], fmi2Real[]))                     \
    X(fmi2Status, fmi2DoStep, (fmi2Component, fmi2Real, fmi2Real, fmi2Boolean))                        \
    X(fmi2Status, fmi2CancelStep, (fmi2Component))                                                     \
    X(fmi2Status, fmi2GetStatus, (fmi2Component, const fmi2StatusKind, fmi2Status *))                  \
    X(fmi2Status, fmi2GetRealStatus, (fmi2Component, const fmi2StatusKind, fmi2Real *))                \
    X(fmi2Status, fmi2GetIntegerStatus, (fmi2Component, const fmi2StatusKind, fmi2Integer *))          \
    X(fmi2Status, fmi2GetBooleanStatus, (fmi2Component, const fmi2StatusKind, fmi2Boolean *))          \
    X(fmi2Status, fmi2GetStringStatus, (fmi2Component, const fmi2StatusKind, fmi2String *))

#define DECLARE(ret, name, args) static ret(*real_##name) args;
FMI_FUNCTIONS(DECLARE)

static void *real_library; /* pythonfmu's binary, once loaded */

/* ---- messages ------------------------------------------------------------- */

/* Hand `text` to the host's logger as data: FMI loggers read the message as a printf
 * format, so every '%' is escaped as "%%" (a host that prints the message as it is
 * shows "%%" for a literal '%'; one that formats it shows '%'). */
static void host_log(const fmi2CallbackFunctions *host, fmi2String instance, fmi2Status status,
                     fmi2String category, const char *text) {
    size_t n = strlen(text), percents = 0;
    for (size_t i = 0; i < n; ++i)
        percents += text[i] == '%';
    if (percents == 0) {
        host->logger(host->componentEnvironment, instance, status, category, text);
        return;
    }
    char *escaped = malloc(n + percents + 1);
    if (!escaped)
        return;
    char *p = escaped;
    for (size_t i = 0; i < n; ++i) {
        *p++ = text[i];
        if (text[i] == '%')
            *p++ = '%';
    }
    *p = '\0';
    host->logger(host->componentEnvironment, instance, status, category, escaped);
    free(escaped);
}

/* One line about why the FMU cannot be instantiated: to the host's logger, or stderr. */
static void report(const fmi2CallbackFunctions *cb, fmi2String instance, const char *fmt, ...) {
    char text[4096];
    va_list args;
    va_start(args, fmt);
    vsnprintf(text, sizeof text, fmt, args);
    va_end(args);
    if (cb && cb->logger)
        host_log(cb, instance ? instance : "", fmi2Fatal, "logStatusFatal", text);
    else
        fprintf(stderr, "%s\n", text);
}

/* pythonfmu passes its text as the format string, with no arguments: pass it on as data. */
static void inner_logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status,
                         fmi2String category, fmi2String message, ...) {
    const Instance *self = (const Instance *)env;
    if (self && self->host.logger)
        host_log(&self->host, instance, status, category ? category : "", message ? message : "");
}

static int load_real(char *error, size_t esize) {
    if (real_library)
        return 1;
    void *lib = open_sibling(REAL_LIBRARY, error, esize);
    if (!lib)
        return 0;
#define LOOKUP(ret, name, args)                                                  \
    real_##name = (ret(*) args)dlsym(lib, #name);                                \
    if (!real_##name) {                                                          \
        snprintf(error, esize, "%s has no %s", REAL_LIBRARY, #name);             \
        dlclose(lib);                                                            \
        return 0;                                                                \
    }
    FMI_FUNCTIONS(LOOKUP)
    real_library = lib;
    return 1;
}

static void free_idle(void);

__attribute__((destructor)) static void unload_real(void) {
    free_idle();
    if (real_library)
        dlclose(real_library);
    real_library = NULL;
}

/* "file:///a%20b/res" -> "/a b/res"; also file:/path and file://localhost/path.  NULL if not a file URI. */
static char *uri_to_path(const char *uri) {
    const char *p;
    if (strncmp(uri, "file://localhost/", 17) == 0)
        p = uri + 16;
    else if (strncmp(uri, "file:///", 8) == 0)
        p = uri + 7;
    else if (strncmp(uri, "file:/", 6) == 0 && uri[6] != '/')
        p = uri + 5;
    else
        return NULL;
    char *out = malloc(strlen(p) + 1), *o = out;
    if (!out)
        return NULL;
    for (; *p; ++p) {
        if (p[0] == '%' && p[1] && p[2] && strchr("0123456789abcdefABCDEF", p[1]) &&
            strchr("0123456789abcdefABCDEF", p[2])) {
            char hex[3] = {p[1], p[2], 0};
            *o++ = (char)strtol(hex, NULL, 16);
            p += 2;
        } else {
            *o++ = *p;
        }
    }
    *o = '\0';
    return out;
}

/* ---- reusing instances ---------------------------------------------------------
 *
 * pythonfmu 0.7.0 leaks at every fmi2Instantiate: it executes the model module's source
 * again (PySlaveInstance.cpp, findClass), which makes new class objects, and keeps
 * them alive through lists it never releases (the PySequence_List of each class's
 * __mro__, and the repr strings it reads from it); it also prepends the resource folder
 * to sys.path once more.  Measured with tests/c_host/fmi2_threads.c: about 17 KiB per
 * instantiate-and-free cycle of RoverPlant, without end.  fmi2Reset, by contrast, makes
 * a new Python object of the class already found, and leaks nothing.
 *
 * So fmi2FreeInstance keeps a healthy instance (every call returned fmi2OK or
 * fmi2Warning) idle, up to MAX_IDLE per FMU binary, and fmi2Instantiate with the same
 * instance name, type, GUID, resource folder and `visible` takes an idle one back
 * through fmi2Reset, which FMI 2.0 defines as the state fmi2Instantiate gives: a new
 * Python object of the model class, constructed exactly as by fmi2Instantiate, with
 * the logging switched as the new call asks and the host's new callbacks.  An instance
 * that failed a call, or any beyond MAX_IDLE, is freed at once, and the idle ones when
 * this library is unloaded.  Memory then stays bounded by the most instances alive at
 * once, however many cycles a host runs. */

#define MAX_IDLE 16

static Instance *idle;  /* under load_lock */
static int idle_count;

/* The host's callbacks, and ours for pythonfmu (pythonfmu keeps a pointer to `inner`). */
static void set_host(Instance *self, const fmi2CallbackFunctions *functions) {
    if (functions)
        self->host = *functions;
    else
        memset(&self->host, 0, sizeof self->host);
    self->inner = self->host;
    self->inner.logger = inner_logger;
    self->inner.componentEnvironment = self;
}

static void destroy(Instance *self) {
    if (!self)
        return;
    if (self->real)
        real_fmi2FreeInstance(self->real);
    free(self->name);
    free(self->guid);
    free(self->location);
    free(self);
}

/* An idle instance made new for these arguments, or NULL. */
static Instance *reuse(const char *name, fmi2Type type, const char *guid, const char *location, fmi2Boolean visible,
                       fmi2Boolean loggingOn, const fmi2CallbackFunctions *functions) {
    pthread_mutex_lock(&load_lock);
    Instance **link = &idle;
    while (*link && !((*link)->type == type && (*link)->visible == visible && strcmp((*link)->name, name) == 0 &&
                      strcmp((*link)->guid, guid) == 0 && strcmp((*link)->location, location) == 0))
        link = &(*link)->next;
    Instance *self = *link;
    if (self) {
        *link = self->next;
        --idle_count;
        self->next = NULL;
    }
    pthread_mutex_unlock(&load_lock);
    if (!self)
        return NULL;
    set_host(self, functions);
    if (real_fmi2Reset(self->real) > fmi2Warning ||
        real_fmi2SetDebugLogging(self->real, loggingOn, 0, NULL) > fmi2Warning) {
        destroy(self);
        return NULL;
    }
    self->healthy = 1;
    return self;
}

/* At unload: free the idle instances, if this thread may call into Python now.
 *
 * This runs as the library's destructor, inside dlclose, which holds the dynamic
 * linker's lock.  Freeing an instance runs Python and needs the GIL, and a thread
 * that holds the GIL may be waiting for that very lock: Python imports an extension
 * module with dlopen while holding the GIL.  A C host that unloads one FMU while
 * another thread of it instantiates another (pythonfmu imports the model's modules)
 * deadlocked so (tests/test_c_host.py, the threads tests).  So only a thread that
 * already holds the GIL frees them: a Python host, which unloads through ctypes
 * without releasing it.  In any other thread they are left as they are: Python
 * objects that nothing will call again (pythonfmu's binary, unloaded below, keeps no
 * pointer into them, nor they into it), at most MAX_IDLE per load of this library.
 * After Python has finished (a Python host at exit) nothing can be freed either. */
static void free_idle(void) {
    int (*is_initialized)(void) = (int (*)(void))dlsym(RTLD_DEFAULT, "Py_IsInitialized");
    int (*holds_gil)(void) = (int (*)(void))dlsym(RTLD_DEFAULT, "PyGILState_Check");
    int may_free = real_library && is_initialized && is_initialized() && holds_gil && holds_gil();
    while (idle) {
        Instance *self = idle;
        idle = self->next;
        if (!may_free)
            self->real = NULL; /* not freed: see above */
        destroy(self);
    }
    idle_count = 0;
}

/* ---- the FMI API ------------------------------------------------------------- */

EXPORT const char *fmi2GetTypesPlatform(void) { return "default"; }

EXPORT const char *fmi2GetVersion(void) { return "2.0"; }

EXPORT fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                                     fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                                     fmi2Boolean visible, fmi2Boolean loggingOn) {
    char base[PATH_MAX], message[2 * PATH_MAX + 4096];
    own_name(base, sizeof base);
    if (!python_ready(base, "pythonfmu", "pythonfmu", load_real, message, sizeof message)) {
        report(functions, instanceName, "%s", message);
        return NULL;
    }

    char *path = fmuResourceLocation ? uri_to_path(fmuResourceLocation) : NULL;
    if (!path) {
        report(functions, instanceName, "%s: fmuResourceLocation %s is not a file: URI", base,
               fmuResourceLocation ? fmuResourceLocation : "(null)");
        return NULL;
    }
    if (strstr(path, "%20")) { /* pythonfmu would turn it into a space */
        report(functions, instanceName, "%s: the FMU's folder %s contains \"%%20\", which pythonfmu cannot read; "
               "extract it elsewhere", base, path);
        free(path);
        return NULL;
    }
    size_t n = strlen(path);
    char *location = malloc(n + 8);
    if (!location) {
        free(path);
        return NULL;
    }
    memcpy(location, "file://", 7);
    memcpy(location + 7, path, n + 1);
    free(path);
    const char *name = instanceName ? instanceName : "", *guid = fmuGUID ? fmuGUID : "";

    Instance *self = reuse(name, fmuType, guid, location, visible, loggingOn, functions);
    if (self) {
        free(location);
        return self;
    }
    self = calloc(1, sizeof *self);
    if (self) {
        self->name = strdup(name);
        self->guid = strdup(guid);
    }
    if (!self || !self->name || !self->guid) {
        destroy(self);
        free(location);
        return NULL;
    }
    self->location = location;
    self->type = fmuType;
    self->visible = visible;
    self->healthy = 1;
    set_host(self, functions);
    self->real = real_fmi2Instantiate(instanceName, fmuType, fmuGUID, location, &self->inner, visible, loggingOn);
    if (!self->real) {
        destroy(self);
        return NULL;
    }
    return self;
}

EXPORT void fmi2FreeInstance(fmi2Component c) {
    if (!c)
        return;
    Instance *self = (Instance *)c;
    if (self->healthy) {
        pthread_mutex_lock(&load_lock);
        int kept = idle_count < MAX_IDLE;
        if (kept) {
            self->next = idle;
            idle = self;
            ++idle_count;
        }
        pthread_mutex_unlock(&load_lock);
        if (kept)
            return;
    }
    destroy(self);
}

/* Every other function: unwrap the component and forward; a status worse than
 * fmi2Warning makes the instance one that is not reused. */
#define FORWARD(ret, name, params, ...)                                     \
    EXPORT ret name params {                                                \
        if (!c)                                                             \
            return fmi2Error;                                               \
        ret status = real_##name(REAL(c), __VA_ARGS__);                     \
        if (status > fmi2Warning)                                           \
            ((Instance *)c)->healthy = 0;                                   \
        return status;                                                      \
    }
#define FORWARD0(ret, name)                                                 \
    EXPORT ret name(fmi2Component c) {                                      \
        if (!c)                                                             \
            return fmi2Error;                                               \
        ret status = real_##name(REAL(c));                                  \
        if (status > fmi2Warning)                                           \
            ((Instance *)c)->healthy = 0;                                   \
        return status;                                                      \
    }

FORWARD(fmi2Status, fmi2SetDebugLogging, (fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]), on, n, cat)
FORWARD(fmi2Status, fmi2SetupExperiment,
        (fmi2Component c, fmi2Boolean tol_defined, fmi2Real tol, fmi2Real start, fmi2Boolean stop_defined,
         fmi2Real stop),
        tol_defined, tol, start, stop_defined, stop)
FORWARD0(fmi2Status, fmi2EnterInitializationMode)
FORWARD0(fmi2Status, fmi2ExitInitializationMode)
FORWARD0(fmi2Status, fmi2Terminate)
FORWARD0(fmi2Status, fmi2Reset)
FORWARD0(fmi2Status, fmi2CancelStep)
FORWARD(fmi2Status, fmi2GetReal, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]), vr, n, v)
FORWARD(fmi2Status, fmi2GetInteger, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]), vr, n, v)
FORWARD(fmi2Status, fmi2GetBoolean, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]), vr, n, v)
FORWARD(fmi2Status, fmi2GetString, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]), vr, n, v)
FORWARD(fmi2Status, fmi2SetReal, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]), vr, n, v)
FORWARD(fmi2Status, fmi2SetInteger, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]), vr, n, v)
FORWARD(fmi2Status, fmi2SetBoolean, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]), vr, n, v)
FORWARD(fmi2Status, fmi2SetString, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]), vr, n, v)
FORWARD(fmi2Status, fmi2GetFMUstate, (fmi2Component c, fmi2FMUstate *s), s)
FORWARD(fmi2Status, fmi2SetFMUstate, (fmi2Component c, fmi2FMUstate s), s)
FORWARD(fmi2Status, fmi2FreeFMUstate, (fmi2Component c, fmi2FMUstate *s), s)
FORWARD(fmi2Status, fmi2SerializedFMUstateSize, (fmi2Component c, fmi2FMUstate s, size_t *n), s, n)
FORWARD(fmi2Status, fmi2SerializeFMUstate, (fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n), s, b, n)
FORWARD(fmi2Status, fmi2DeSerializeFMUstate, (fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s), b, n, s)
FORWARD(fmi2Status, fmi2GetDirectionalDerivative,
        (fmi2Component c, const fmi2ValueReference u[], size_t nu, const fmi2ValueReference k[], size_t nk,
         const fmi2Real dk[], fmi2Real du[]),
        u, nu, k, nk, dk, du)
FORWARD(fmi2Status, fmi2SetRealInputDerivatives,
        (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer order[], const fmi2Real v[]),
        vr, n, order, v)
FORWARD(fmi2Status, fmi2GetRealOutputDerivatives,
        (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer order[], fmi2Real v[]),
        vr, n, order, v)
FORWARD(fmi2Status, fmi2DoStep, (fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no_prior), t, h, no_prior)
FORWARD(fmi2Status, fmi2GetStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Status *v), k, v)
FORWARD(fmi2Status, fmi2GetRealStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Real *v), k, v)
FORWARD(fmi2Status, fmi2GetIntegerStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Integer *v), k, v)
FORWARD(fmi2Status, fmi2GetBooleanStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v), k, v)
FORWARD(fmi2Status, fmi2GetStringStatus, (fmi2Component c, const fmi2StatusKind k, fmi2String *v), k, v)
