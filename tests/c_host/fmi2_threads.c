/*
 * A threaded FMI 2.0 co-simulation host in C, with no Python of its own.
 *
 * It runs co-simulations ("jobs") on several threads of one process at once, to
 * show that rover-cosim's FMUs can be loaded, instantiated, stepped and freed
 * concurrently, and that the results equal those of running the same jobs one
 * after another:
 *
 *   env -i ./fmi2_threads parallel   JOB.txt [JOB.txt ...]   one thread per job, started together
 *   env -i ./fmi2_threads sequential JOB.txt [JOB.txt ...]   the same jobs, one after another
 *   env -i ./fmi2_threads cycles=K   JOB.txt                 the job K times in one thread: prints
 *                                                             the resident set size as it goes
 *   env -i ./fmi2_threads unload-holding-gil JOB.txt         the job, then its binaries unloaded by a
 *                                                             thread while this one holds Python's GIL
 *
 * A job file is a list of lines (blank lines and '#' comments are skipped):
 *
 *   step H                                 communication step (s)
 *   steps N                                number of steps; t_k = k*H, an integer count
 *   fmu NAME BINARY.so RESOURCE_URI GUID   a component: its Linux binary and resource folder
 *   set NAME VR VALUE                      a Real parameter, set before fmi2SetupExperiment
 *   seti NAME VR VALUE                     an Integer parameter, likewise
 *   input NAME VR VALUE                    a Real input, set after initialization, before the first step
 *   connect FROM VR TO VR                  output -> input, copied before TO steps
 *   order NAME [NAME ...]                  Gauss-Seidel order (default: the fmu lines' order)
 *   get NAME VR                            printed after the last step
 *
 * Each job: dlopen every binary (RTLD_LOCAL), fmi2Instantiate every component,
 * parameters, fmi2SetupExperiment, fmi2Enter/ExitInitializationMode, the inputs
 * set once from the outputs after initialization, N Gauss-Seidel steps
 * (each component in order gets its connected inputs from the newest outputs,
 * then steps), the gets, fmi2Terminate, fmi2FreeInstance, dlclose.  In
 * "parallel" every thread waits at a barrier just before its first
 * fmi2Instantiate, so that the instantiations (and a Python's initialization)
 * collide.
 *
 * Output: one line per job, "job I: V1 V2 ..." (%.17g), in the jobs' order.
 * "cycles=K" keeps the binaries loaded, runs the job K times, and prints
 * "cycle C rss_kib R" after cycles 1, 2, 5, 10, 20, 50, 100, 200, ... and K;
 * every cycle's results must equal the first's, bit for bit.
 * "unload-holding-gil" runs the job (its instances are freed, which keeps them
 * idle in the loader), takes the GIL of the Python the FMUs started, and has
 * another thread dlclose the binaries: it prints "unloaded while the GIL was held"
 * if that thread returns within 20 s, else "unloading waited for the GIL" (exit 1;
 * the GIL is then released, so that the unload can finish).  A thread that holds
 * the GIL may itself be waiting for the dynamic linker's lock, which dlclose holds
 * (Python's import of an extension module), so an unload that waits for the GIL
 * can deadlock a threaded host.
 * FMU log messages go to stderr.  Exit status: 0 ok, 1 an FMI call failed (or the
 * unload waited), 2 bad arguments or job file.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <pthread.h>
#include <stdarg.h>
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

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
typedef fmi2Status (*RealGet)(fmi2Component, const fmi2ValueReference *, size_t, double *);
typedef fmi2Status (*RealSet)(fmi2Component, const fmi2ValueReference *, size_t, const double *);
typedef fmi2Status (*IntegerSet)(fmi2Component, const fmi2ValueReference *, size_t, const int *);
typedef void (*FreeInstance)(fmi2Component);

#define MAX_COMPONENTS 8
#define MAX_ITEMS 64
#define MAX_JOBS 64

typedef struct {
    char name[64], binary[4096], uri[4096], guid[128];
    void *lib;
    Instantiate instantiate;
    SetupExperiment setup;
    Simple enter, exit_init, terminate;
    DoStep do_step;
    RealGet get_real;
    RealSet set_real;
    IntegerSet set_integer;
    FreeInstance free_instance;
    fmi2Component c;
} Component;

typedef struct {
    int comp;
    fmi2ValueReference vr;
    double value;
    int integer;
} Setting;

typedef struct {
    int from, to;
    fmi2ValueReference from_vr, to_vr;
} Connection;

typedef struct {
    const char *file;
    double h;
    long n;
    Component comps[MAX_COMPONENTS];
    int ncomps;
    Setting sets[MAX_ITEMS], inputs[MAX_ITEMS];
    int nsets, ninputs;
    Connection conns[MAX_ITEMS];
    int nconns;
    int order[MAX_COMPONENTS], norder;
    Setting gets[MAX_ITEMS];
    int ngets;
    double results[MAX_ITEMS];
    int failed;
    char error[512];
} Job;

static pthread_barrier_t barrier;

static void logger(void *env, const char *instance, fmi2Status status, const char *category,
                   const char *message, ...) {
    char text[2048];
    va_list args;
    (void)env;
    va_start(args, message);
    vsnprintf(text, sizeof text, message, args);
    va_end(args);
    fprintf(stderr, "[%s] status %d %s: %s\n", instance ? instance : "?", status, category ? category : "", text);
}

static void usage_error(const char *file, int line, const char *what) {
    fprintf(stderr, "fmi2_threads: %s:%d: %s\n", file, line, what);
    exit(2);
}

static int find_component(const Job *job, const char *name) {
    for (int i = 0; i < job->ncomps; ++i)
        if (strcmp(job->comps[i].name, name) == 0)
            return i;
    return -1;
}

static void read_job(Job *job, const char *file) {
    memset(job, 0, sizeof *job);
    job->file = file;
    FILE *f = fopen(file, "r");
    if (!f)
        usage_error(file, 0, "cannot open the job file");
    char line[16384];
    int number = 0;
    while (fgets(line, sizeof line, f)) {
        ++number;
        char word[32] = "", a[4096] = "", b[4096] = "", c[4096] = "", d[4096] = "";
        int got = sscanf(line, "%31s %4095s %4095s %4095s %4095s", word, a, b, c, d);
        if (got <= 0 || word[0] == '#')
            continue;
        if (strcmp(word, "step") == 0 && got == 2) {
            job->h = atof(a);
        } else if (strcmp(word, "steps") == 0 && got == 2) {
            job->n = atol(a);
        } else if (strcmp(word, "fmu") == 0 && got == 5) {
            if (job->ncomps == MAX_COMPONENTS)
                usage_error(file, number, "too many components");
            Component *comp = &job->comps[job->ncomps++];
            if (strlen(a) >= sizeof comp->name || strlen(d) >= sizeof comp->guid)
                usage_error(file, number, "name or GUID too long");
            memcpy(comp->name, a, strlen(a) + 1);
            memcpy(comp->binary, b, strlen(b) + 1);
            memcpy(comp->uri, c, strlen(c) + 1);
            memcpy(comp->guid, d, strlen(d) + 1);
        } else if ((strcmp(word, "set") == 0 || strcmp(word, "seti") == 0 || strcmp(word, "input") == 0) &&
                   got == 4) {
            int input = word[0] == 'i';
            if ((input ? job->ninputs : job->nsets) == MAX_ITEMS)
                usage_error(file, number, "too many settings");
            Setting *s = input ? &job->inputs[job->ninputs++] : &job->sets[job->nsets++];
            s->comp = find_component(job, a);
            s->vr = (fmi2ValueReference)strtoul(b, NULL, 10);
            s->value = atof(c);
            s->integer = strcmp(word, "seti") == 0;
            if (s->comp < 0)
                usage_error(file, number, "unknown component");
        } else if (strcmp(word, "connect") == 0 && got == 5) {
            if (job->nconns == MAX_ITEMS)
                usage_error(file, number, "too many connections");
            Connection *k = &job->conns[job->nconns++];
            k->from = find_component(job, a);
            k->from_vr = (fmi2ValueReference)strtoul(b, NULL, 10);
            k->to = find_component(job, c);
            k->to_vr = (fmi2ValueReference)strtoul(d, NULL, 10);
            if (k->from < 0 || k->to < 0)
                usage_error(file, number, "unknown component");
        } else if (strcmp(word, "order") == 0) {
            char *rest = line + strlen("order");
            for (char *name = strtok(rest, " \t\r\n"); name; name = strtok(NULL, " \t\r\n")) {
                int i = find_component(job, name);
                if (i < 0 || job->norder == MAX_COMPONENTS)
                    usage_error(file, number, "unknown component in order");
                job->order[job->norder++] = i;
            }
        } else if (strcmp(word, "get") == 0 && got == 3) {
            if (job->ngets == MAX_ITEMS)
                usage_error(file, number, "too many gets");
            Setting *s = &job->gets[job->ngets++];
            s->comp = find_component(job, a);
            s->vr = (fmi2ValueReference)strtoul(b, NULL, 10);
            if (s->comp < 0)
                usage_error(file, number, "unknown component");
        } else {
            usage_error(file, number, "unknown or incomplete line");
        }
    }
    fclose(f);
    if (job->ncomps == 0 || !(job->h > 0) || job->n < 0)
        usage_error(file, number, "a job needs at least one fmu, a step > 0 and steps >= 0");
    if (job->norder == 0) {
        for (int i = 0; i < job->ncomps; ++i)
            job->order[i] = i;
        job->norder = job->ncomps;
    }
}

static int fail(Job *job, const char *fmt, ...) {
    va_list args;
    va_start(args, fmt);
    vsnprintf(job->error, sizeof job->error, fmt, args);
    va_end(args);
    job->failed = 1;
    return 0;
}

#define CHECK(call, what, comp)                                                                     \
    do {                                                                                            \
        fmi2Status status_ = (call);                                                                \
        if (status_ > 1)                                                                            \
            return fail(job, "%s: %s returned status %d", (comp)->name, what, status_);             \
    } while (0)

static int load(Job *job) {
    for (int i = 0; i < job->ncomps; ++i) {
        Component *comp = &job->comps[i];
        comp->lib = dlopen(comp->binary, RTLD_NOW | RTLD_LOCAL);
        if (!comp->lib)
            return fail(job, "cannot load %s: %s", comp->binary, dlerror());
#define SYMBOL(field, type, name)                                                                   \
        comp->field = (type)dlsym(comp->lib, name);                                                 \
        if (!comp->field)                                                                           \
            return fail(job, "%s: %s not found", comp->binary, name);
        SYMBOL(instantiate, Instantiate, "fmi2Instantiate")
        SYMBOL(setup, SetupExperiment, "fmi2SetupExperiment")
        SYMBOL(enter, Simple, "fmi2EnterInitializationMode")
        SYMBOL(exit_init, Simple, "fmi2ExitInitializationMode")
        SYMBOL(terminate, Simple, "fmi2Terminate")
        SYMBOL(do_step, DoStep, "fmi2DoStep")
        SYMBOL(get_real, RealGet, "fmi2GetReal")
        SYMBOL(set_real, RealSet, "fmi2SetReal")
        SYMBOL(set_integer, IntegerSet, "fmi2SetInteger")
        SYMBOL(free_instance, FreeInstance, "fmi2FreeInstance")
    }
    return 1;
}

static void unload(Job *job) {
    for (int i = 0; i < job->ncomps; ++i)
        if (job->comps[i].lib)
            dlclose(job->comps[i].lib);
}

/* Copy every connection into `to` from the newest outputs. */
static int transfer(Job *job, int to) {
    for (int i = 0; i < job->nconns; ++i) {
        Connection *k = &job->conns[i];
        if (k->to != to)
            continue;
        double value;
        CHECK(job->comps[k->from].get_real(job->comps[k->from].c, &k->from_vr, 1, &value), "fmi2GetReal",
              &job->comps[k->from]);
        CHECK(job->comps[to].set_real(job->comps[to].c, &k->to_vr, 1, &value), "fmi2SetReal", &job->comps[to]);
    }
    return 1;
}

/* One co-simulation, the binaries already loaded.  With `wait`, meet the other threads first. */
static int simulate(Job *job, int wait) {
    static const fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    if (wait)
        pthread_barrier_wait(&barrier);
    for (int i = 0; i < job->ncomps; ++i) {
        Component *comp = &job->comps[i];
        comp->c = comp->instantiate(comp->name, 1 /* fmi2CoSimulation */, comp->guid, comp->uri, &callbacks, 0, 0);
        if (!comp->c)
            return fail(job, "%s: fmi2Instantiate failed", comp->name);
    }
    for (int i = 0; i < job->nsets; ++i) {
        Setting *s = &job->sets[i];
        Component *comp = &job->comps[s->comp];
        if (s->integer) {
            int value = (int)s->value;
            CHECK(comp->set_integer(comp->c, &s->vr, 1, &value), "fmi2SetInteger", comp);
        } else {
            CHECK(comp->set_real(comp->c, &s->vr, 1, &s->value), "fmi2SetReal", comp);
        }
    }
    for (int i = 0; i < job->ncomps; ++i) {
        Component *comp = &job->comps[i];
        CHECK(comp->setup(comp->c, 0, 0.0, 0.0, 1, job->h * job->n), "fmi2SetupExperiment", comp);
        CHECK(comp->enter(comp->c), "fmi2EnterInitializationMode", comp);
        CHECK(comp->exit_init(comp->c), "fmi2ExitInitializationMode", comp);
    }
    for (int i = 0; i < job->ninputs; ++i) {
        Setting *s = &job->inputs[i];
        Component *comp = &job->comps[s->comp];
        CHECK(comp->set_real(comp->c, &s->vr, 1, &s->value), "fmi2SetReal", comp);
    }
    for (int i = 0; i < job->norder; ++i)
        if (!transfer(job, job->order[i]))
            return 0;
    for (long k = 0; k < job->n; ++k) {
        for (int i = 0; i < job->norder; ++i) {
            Component *comp = &job->comps[job->order[i]];
            if (!transfer(job, job->order[i]))
                return 0;
            CHECK(comp->do_step(comp->c, k * job->h, job->h, 1), "fmi2DoStep", comp); /* t_k = k*h */
        }
    }
    for (int i = 0; i < job->ngets; ++i) {
        Setting *s = &job->gets[i];
        Component *comp = &job->comps[s->comp];
        CHECK(comp->get_real(comp->c, &s->vr, 1, &job->results[i]), "fmi2GetReal", comp);
    }
    for (int i = 0; i < job->ncomps; ++i) {
        Component *comp = &job->comps[i];
        CHECK(comp->terminate(comp->c), "fmi2Terminate", comp);
        comp->free_instance(comp->c);
        comp->c = NULL;
    }
    return 1;
}

static void *run_job(void *arg) {
    Job *job = arg;
    int loaded = load(job);
    if (loaded)
        simulate(job, 1);
    else
        pthread_barrier_wait(&barrier);
    unload(job);
    return NULL;
}

static long rss_kib(void) {
    long pages = 0, resident = 0;
    FILE *f = fopen("/proc/self/statm", "r");
    if (!f || fscanf(f, "%ld %ld", &pages, &resident) != 2)
        resident = -1;
    if (f)
        fclose(f);
    return resident < 0 ? -1 : resident * (sysconf(_SC_PAGESIZE) / 1024);
}

static int print_results(Job *jobs, int njobs) {
    int status = 0;
    for (int j = 0; j < njobs; ++j) {
        if (jobs[j].failed) {
            fprintf(stderr, "fmi2_threads: job %d (%s): %s\n", j, jobs[j].file, jobs[j].error);
            status = 1;
            continue;
        }
        printf("job %d:", j);
        for (int i = 0; i < jobs[j].ngets; ++i)
            printf(" %.17g", jobs[j].results[i]);
        printf("\n");
    }
    return status;
}

static void *unload_thread(void *arg) {
    unload((Job *)arg);
    return NULL;
}

/* See "unload-holding-gil" above. */
static int unload_holding_gil(Job *job) {
    if (!load(job) || !simulate(job, 0))
        return print_results(job, 1);
    int (*ensure)(void) = (int (*)(void))dlsym(RTLD_DEFAULT, "PyGILState_Ensure");
    void (*release)(int) = (void (*)(int))dlsym(RTLD_DEFAULT, "PyGILState_Release");
    if (!ensure || !release) {
        fprintf(stderr, "fmi2_threads: the FMUs started no Python (no PyGILState_Ensure in the process)\n");
        return 1;
    }
    int state = ensure();
    pthread_t thread;
    if (pthread_create(&thread, NULL, unload_thread, job) != 0) {
        fprintf(stderr, "fmi2_threads: cannot start a thread\n");
        return 1;
    }
    struct timespec deadline;
    clock_gettime(CLOCK_REALTIME, &deadline);
    deadline.tv_sec += 20;
    int waited = pthread_timedjoin_np(thread, NULL, &deadline) == ETIMEDOUT;
    printf("%s\n", waited ? "unloading waited for the GIL" : "unloaded while the GIL was held");
    fflush(stdout);
    release(state);
    if (waited)
        pthread_join(thread, NULL);
    for (int i = 0; i < job->ncomps; ++i)
        job->comps[i].lib = NULL; /* unloaded */
    return waited;
}

int main(int argc, char **argv) {
    if (argc < 3) {
        fprintf(stderr, "usage: %s parallel|sequential|cycles=K|unload-holding-gil JOB.txt [JOB.txt ...]\n", argv[0]);
        return 2;
    }
    int njobs = argc - 2;
    if (njobs > MAX_JOBS) {
        fprintf(stderr, "fmi2_threads: at most %d jobs\n", MAX_JOBS);
        return 2;
    }
    static Job jobs[MAX_JOBS];
    for (int j = 0; j < njobs; ++j)
        read_job(&jobs[j], argv[j + 2]);

    if (strcmp(argv[1], "parallel") == 0) {
        pthread_t threads[MAX_JOBS];
        pthread_barrier_init(&barrier, NULL, (unsigned)njobs);
        for (int j = 0; j < njobs; ++j)
            if (pthread_create(&threads[j], NULL, run_job, &jobs[j]) != 0) {
                fprintf(stderr, "fmi2_threads: cannot start thread %d\n", j);
                return 1;
            }
        for (int j = 0; j < njobs; ++j)
            pthread_join(threads[j], NULL);
        return print_results(jobs, njobs);
    }
    if (strcmp(argv[1], "sequential") == 0) {
        for (int j = 0; j < njobs; ++j) {
            if (load(&jobs[j]))
                simulate(&jobs[j], 0);
            unload(&jobs[j]);
        }
        return print_results(jobs, njobs);
    }
    if (strncmp(argv[1], "cycles=", 7) == 0 && njobs == 1) {
        long cycles = atol(argv[1] + 7);
        if (cycles < 1) {
            fprintf(stderr, "fmi2_threads: cycles=K needs K >= 1\n");
            return 2;
        }
        Job *job = &jobs[0];
        if (!load(job))
            return print_results(jobs, 1);
        long next = 1, scale = 1;
        double first[MAX_ITEMS];
        for (long c = 1; c <= cycles; ++c) {
            if (!simulate(job, 0))
                return print_results(jobs, 1);
            if (c == 1)
                memcpy(first, job->results, sizeof first);
            else if (memcmp(first, job->results, (size_t)job->ngets * sizeof first[0]) != 0) {
                fprintf(stderr, "fmi2_threads: cycle %ld gave other results than cycle 1\n", c);
                return 1;
            }
            if (c == next || c == cycles) {
                printf("cycle %ld rss_kib %ld\n", c, rss_kib());
                fflush(stdout);
            }
            while (next <= c) { /* 1, 2, 5, 10, 20, 50, ... */
                int digit = (int)(next / scale);
                next = digit == 1 ? 2 * scale : digit == 2 ? 5 * scale : (scale *= 10);
            }
        }
        int status = print_results(jobs, 1);
        unload(job);
        return status;
    }
    if (strcmp(argv[1], "unload-holding-gil") == 0 && njobs == 1)
        return unload_holding_gil(&jobs[0]);
    fprintf(stderr, "fmi2_threads: unknown mode %s (want parallel, sequential, cycles=K or unload-holding-gil "
            "with one job)\n", argv[1]);
    return 2;
}
