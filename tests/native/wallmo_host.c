/* A native FMI 2.0 co-simulation host, as C and C++ masters are: no Python of its own.

       wallmo_host [--threads] [--repeat N] [--times] [--python LIBRARY | --private-python LIBRARY]
                   PLAN OUT [PLAN OUT ...]

   Each PLAN (a text file written by the tests from the FMUs' modelDescription.xml and the
   SSD; the FMUs already unzipped) says which FMUs to load, their parameters, how to step
   them and what to record; the result goes to OUT as CSV.  For each plan the host dlopens
   every FMU's binaries/linux64/<modelIdentifier>.so (LoadLibrary of
   binaries\win64\<modelIdentifier>.dll in its Windows build), instantiates, sets the parameters,
   initialises, steps, reads the outputs, terminates, frees and dlcloses.  With --repeat N
   it does all that N times and fails unless every repetition gives the same result; with
   --threads each plan runs in its own thread, all started at once.  With --times it says how
   long each FMU's load and fmi2Instantiate took, as "times ID load S instantiate S cpu S" (wall
   times, then the process's CPU time during fmi2Instantiate).  With --python it first loads the
   CPython shared library LIBRARY and starts its interpreter, as a program that embeds Python
   does, and says "host started CPython VERSION".  --private-python (Linux) does the same with
   LIBRARY loaded RTLD_LOCAL, as an application that embeds a Python of its own without
   exporting its symbols to the libraries it loads.

   Plan lines (whitespace-separated; '#' starts a comment):
       fmu ID MODEL_IDENTIFIER GUID INSTANCE_NAME UNZIP_FOLDER
       param ID TYPE VR VALUE            TYPE: R (Real), I (Integer), B (Boolean)
       master alone|jacobi
       time START STOP STEP
       inputs CSV_FILE                   (alone) the input table, a header line, then numbers
       input ID TYPE VR COLUMN           (alone) an input from column COLUMN (0 = time)
       connect ID TYPE VR ID TYPE VR     (jacobi) an output to an input
       output ID TYPE VR NAME            a recorded output
       logging 0|1
   "alone" steps one FMU as fmpy's simulate_fmu does (inputs interpolated linearly, held for
   Integer and Boolean; outputs recorded at START and after each step).  "jacobi" steps the
   FMUs as fmpy's simulate_ssp does: every connector 0 at the first step, all FMUs stepped
   with the inputs of the previous step, time added up step by step while below STOP; the
   row after step k (from 0) is labelled START + (k + 1) STEP, as wallmo aligns fmpy's result.

   Exit status: 0 success, 1 bad usage or plan, 2 an FMI call failed (fmi2Instantiate
   returned NULL or a call returned fmi2Error or worse), 3 repetitions differ.
*/
#define _GNU_SOURCE
#ifdef _WIN32
#define WIN32_LEAN_AND_MEAN
#include <windows.h>
#else
#include <dlfcn.h>
#include <pthread.h>
#endif
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "fmi2Functions.h"

#include "host_platform.h"

/* The rest of the platform layer (host_platform.h has the loading and the resource URI): on
   Windows --threads is not available. */
#ifdef _WIN32
typedef int Thread; /* no threads */

static int lib_still_loaded(const char *path) { return GetModuleHandleA(path) != NULL; }

/* A CPython shared library for --python, its own DLLs (vcruntime140.dll) looked for beside it. */
static void *python_open(const char *path, int private)
{
    (void)private;
    return LoadLibraryExA(path, NULL, LOAD_WITH_ALTERED_SEARCH_PATH);
}

/* A monotonic clock, s. */
static double now(void)
{
    LARGE_INTEGER t, f;
    QueryPerformanceCounter(&t);
    QueryPerformanceFrequency(&f);
    return (double)t.QuadPart / (double)f.QuadPart;
}

/* This process's CPU time (user and system), s. */
static double cpu_now(void)
{
    FILETIME created, ended, kernel, user;
    GetProcessTimes(GetCurrentProcess(), &created, &ended, &kernel, &user);
    ULONGLONG k = ((ULONGLONG)kernel.dwHighDateTime << 32) | kernel.dwLowDateTime;
    ULONGLONG u = ((ULONGLONG)user.dwHighDateTime << 32) | user.dwLowDateTime;
    return 1e-7 * (double)(k + u);
}
#else
typedef pthread_t Thread;

/* private: RTLD_LOCAL, the symbols not shown to the libraries loaded later. */
static void *python_open(const char *path, int private)
{
    return dlopen(path, RTLD_NOW | (private ? RTLD_LOCAL : RTLD_GLOBAL));
}

static int lib_still_loaded(const char *path)
{
    void *still = dlopen(path, RTLD_NOW | RTLD_NOLOAD);
    if (still)
        dlclose(still);
    return still != NULL;
}

/* A monotonic clock, s. */
static double now(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

/* This process's CPU time (user and system), s. */
static double cpu_now(void)
{
    struct timespec t;
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}
#endif

#define MAX_FMUS 8
#define MAX_ITEMS 256

typedef struct {
    char id[64], identifier[256], guid[128], name[128], folder[2048];
    void *lib;
    fmi2Component c;
    fmi2InstantiateTYPE *instantiate;
    fmi2FreeInstanceTYPE *freeInstance;
    fmi2SetupExperimentTYPE *setupExperiment;
    fmi2EnterInitializationModeTYPE *enterInitializationMode;
    fmi2ExitInitializationModeTYPE *exitInitializationMode;
    fmi2TerminateTYPE *terminate;
    fmi2DoStepTYPE *doStep;
    fmi2GetRealTYPE *getReal;
    fmi2GetIntegerTYPE *getInteger;
    fmi2GetBooleanTYPE *getBoolean;
    fmi2SetRealTYPE *setReal;
    fmi2SetIntegerTYPE *setInteger;
    fmi2SetBooleanTYPE *setBoolean;
} Fmu;

typedef struct {
    int fmu;
    char type;
    fmi2ValueReference vr;
    double value; /* param: the value; connect: the connector's value */
    int column;   /* input: column of the table */
    int to_fmu;   /* connect: the input's FMU, type and vr */
    char to_type;
    fmi2ValueReference to_vr;
    double out;   /* connect: the output read after its FMU's step */
    char name[128];
} Item;

typedef struct {
    const char *path, *out;
    int nfmus, nparams, ninputs, nlinks, noutputs, jacobi, logging;
    Fmu fmus[MAX_FMUS];
    Item params[MAX_ITEMS], inputs[MAX_ITEMS], links[MAX_ITEMS], outputs[MAX_ITEMS];
    double start, stop, step;
    double *table; /* inputs: rows x columns */
    int rows, columns;
    char *result; /* the CSV text of the last run */
    size_t length, capacity;
    int status;
    int runs, still_loaded; /* runs done; binaries still mapped after their dlclose */
} Plan;

static int repeat = 1;
/* --times: say how long each load and fmi2Instantiate took. */
static int times = 0;

static void say(const char *format, ...)
{
    va_list ap;
    va_start(ap, format);
    vfprintf(stderr, format, ap);
    va_end(ap);
    fputc('\n', stderr);
}

static void logger(fmi2ComponentEnvironment env, fmi2String instanceName, fmi2Status status,
                   fmi2String category, fmi2String message, ...)
{
    static const char *names[] = {"OK", "Warning", "Discard", "Error", "Fatal", "Pending"};
    char text[8192];
    va_list ap;
    (void)env;
    va_start(ap, message);
    vsnprintf(text, sizeof text, message ? message : "", ap);
    va_end(ap);
    fprintf(stderr, "[%s] %s (%s): %s\n", status >= 0 && status <= 5 ? names[status] : "?",
            instanceName ? instanceName : "", category ? category : "", text);
}

static void put(Plan *p, const char *format, ...)
{
    char text[512];
    va_list ap;
    va_start(ap, format);
    int n = vsnprintf(text, sizeof text, format, ap);
    va_end(ap);
    if (p->length + (size_t)n + 1 > p->capacity) {
        p->capacity = 2 * (p->length + (size_t)n + 1) + 4096;
        p->result = realloc(p->result, p->capacity);
        if (!p->result) {
            say("out of memory");
            exit(1);
        }
    }
    memcpy(p->result + p->length, text, (size_t)n + 1);
    p->length += (size_t)n;
}

static int find_fmu(Plan *p, const char *id)
{
    for (int i = 0; i < p->nfmus; i++)
        if (strcmp(p->fmus[i].id, id) == 0)
            return i;
    say("%s: no fmu %s", p->path, id);
    exit(1);
}

static void read_table(Plan *p, const char *file)
{
    FILE *f = fopen(file, "r");
    char line[65536];
    if (!f || !fgets(line, sizeof line, f)) {
        say("cannot read the input table %s", file);
        exit(1);
    }
    p->columns = 1;
    for (char *c = line; *c; c++)
        p->columns += *c == ',';
    while (fgets(line, sizeof line, f)) {
        if (!strchr(line, ','))
            continue;
        p->table = realloc(p->table, sizeof(double) * (size_t)(p->rows + 1) * (size_t)p->columns);
        char *c = line;
        for (int j = 0; j < p->columns; j++) {
            p->table[p->rows * p->columns + j] = strtod(c, &c);
            if (*c == ',')
                c++;
        }
        p->rows++;
    }
    fclose(f);
}

static void read_plan(Plan *p)
{
    FILE *f = fopen(p->path, "r");
    char line[4096], word[64];
    if (!f) {
        say("cannot read the plan %s", p->path);
        exit(1);
    }
    while (fgets(line, sizeof line, f)) {
        line[strcspn(line, "\r\n")] = '\0';
        int used = 0;
        if (sscanf(line, "%63s%n", word, &used) != 1 || word[0] == '#')
            continue;
        const char *rest = line + used;
        char a[64], b[64];
        if (strcmp(word, "fmu") == 0 && p->nfmus < MAX_FMUS) {
            Fmu *m = &p->fmus[p->nfmus++];
            int n = 0;
            if (sscanf(rest, "%63s %255s %127s %127s %n", m->id, m->identifier, m->guid, m->name, &n) < 4) {
                say("bad fmu line: %s", line);
                exit(1);
            }
            snprintf(m->folder, sizeof m->folder, "%s", rest + n);
        } else if (strcmp(word, "param") == 0 && p->nparams < MAX_ITEMS) {
            Item *it = &p->params[p->nparams++];
            if (sscanf(rest, "%63s %c %u %lf", a, &it->type, &it->vr, &it->value) != 4) {
                say("bad param line: %s", line);
                exit(1);
            }
            it->fmu = find_fmu(p, a);
        } else if (strcmp(word, "master") == 0) {
            p->jacobi = strstr(rest, "jacobi") != NULL;
        } else if (strcmp(word, "time") == 0) {
            if (sscanf(rest, "%lf %lf %lf", &p->start, &p->stop, &p->step) != 3) {
                say("bad time line: %s", line);
                exit(1);
            }
        } else if (strcmp(word, "inputs") == 0) {
            while (*rest == ' ')
                rest++;
            read_table(p, rest);
        } else if (strcmp(word, "input") == 0 && p->ninputs < MAX_ITEMS) {
            Item *it = &p->inputs[p->ninputs++];
            if (sscanf(rest, "%63s %c %u %d", a, &it->type, &it->vr, &it->column) != 4) {
                say("bad input line: %s", line);
                exit(1);
            }
            it->fmu = find_fmu(p, a);
        } else if (strcmp(word, "connect") == 0 && p->nlinks < MAX_ITEMS) {
            Item *it = &p->links[p->nlinks++];
            if (sscanf(rest, "%63s %c %u %63s %c %u", a, &it->type, &it->vr, b, &it->to_type, &it->to_vr) != 6) {
                say("bad connect line: %s", line);
                exit(1);
            }
            it->fmu = find_fmu(p, a);
            it->to_fmu = find_fmu(p, b);
        } else if (strcmp(word, "output") == 0 && p->noutputs < MAX_ITEMS) {
            Item *it = &p->outputs[p->noutputs++];
            if (sscanf(rest, "%63s %c %u %127s", a, &it->type, &it->vr, it->name) != 4) {
                say("bad output line: %s", line);
                exit(1);
            }
            it->fmu = find_fmu(p, a);
        } else if (strcmp(word, "logging") == 0) {
            p->logging = atoi(rest);
        } else {
            say("%s: unknown or too many: %s", p->path, line);
            exit(1);
        }
    }
    fclose(f);
}

static int ok(Plan *p, const Fmu *m, const char *call, fmi2Status s)
{
    if (s <= fmi2Warning)
        return 1;
    say("%s: %s returned status %d", m->name, call, (int)s);
    p->status = 2;
    return 0;
}

static int set_value(Plan *p, Fmu *m, char type, fmi2ValueReference vr, double value)
{
    if (type == 'R')
        return ok(p, m, "fmi2SetReal", m->setReal(m->c, &vr, 1, &value));
    if (type == 'I') {
        fmi2Integer v = (fmi2Integer)value;
        return ok(p, m, "fmi2SetInteger", m->setInteger(m->c, &vr, 1, &v));
    }
    fmi2Boolean v = value != 0.0;
    return ok(p, m, "fmi2SetBoolean", m->setBoolean(m->c, &vr, 1, &v));
}

static int get_value(Plan *p, Fmu *m, char type, fmi2ValueReference vr, double *value)
{
    if (type == 'R')
        return ok(p, m, "fmi2GetReal", m->getReal(m->c, &vr, 1, value));
    if (type == 'I') {
        fmi2Integer v = 0;
        int r = ok(p, m, "fmi2GetInteger", m->getInteger(m->c, &vr, 1, &v));
        *value = v;
        return r;
    }
    fmi2Boolean v = 0;
    int r = ok(p, m, "fmi2GetBoolean", m->getBoolean(m->c, &vr, 1, &v));
    *value = v != 0;
    return r;
}

static int isclose(double a, double b) { return fabs(a - b) <= 1e-9 * fmax(fabs(a), fabs(b)); }

/* Column j of the input table at time, as fmpy's Input.interpolate with after_event. */
static double interpolate(const Plan *p, int j, double time, int discrete)
{
    const double *tab = p->table;
    int n = p->rows, w = p->columns;
#define T(i) tab[(i) * w]
#define V(i) tab[(i) * w + j]
    if (n < 2)
        return V(0);
    int i0 = 0;
    while (i0 < n && T(i0) < time)
        i0++;
    if (i0 == 0)
        return V(0);
    if (i0 == n)
        return V(n - 1);
    if (discrete) {
        int i = i0 - 1;
        while (i + 1 < n && (T(i + 1) < time || isclose(time, T(i + 1))))
            i++;
        return V(i);
    }
    if (isclose(time, T(i0)) && i0 < n - 1 && isclose(T(i0), T(i0 + 1))) {
        while (i0 < n - 1 && isclose(T(i0), T(i0 + 1)))
            i0++;
        return V(i0);
    }
    i0--;
    double w0 = (T(i0 + 1) - time) / (T(i0 + 1) - T(i0)), w1 = 1 - w0;
    return w0 * V(i0) + w1 * V(i0 + 1);
#undef T
#undef V
}

static int apply_inputs(Plan *p, double time)
{
    for (int i = 0; i < p->ninputs; i++) {
        Item *it = &p->inputs[i];
        if (!set_value(p, &p->fmus[it->fmu], it->type, it->vr, interpolate(p, it->column, time, it->type != 'R')))
            return 0;
    }
    return 1;
}

static int record(Plan *p, double time)
{
    put(p, "%.17g", time);
    for (int i = 0; i < p->noutputs; i++) {
        Item *it = &p->outputs[i];
        double v;
        if (!get_value(p, &p->fmus[it->fmu], it->type, it->vr, &v))
            return 0;
        if (it->type == 'R')
            put(p, ",%.17g", v);
        else
            put(p, ",%d", (int)v);
    }
    put(p, "\n");
    return 1;
}

static int load(Plan *p, Fmu *m)
{
    char path[4096];
    snprintf(path, sizeof path, BINARY, m->folder, m->identifier);
    m->lib = lib_open(path);
    if (!m->lib) {
        say("cannot load %s: %s", path, lib_error());
        p->status = 2;
        return 0;
    }
#define GET(field, symbol)                                                                  \
    if (!(*(void **)&m->field = lib_symbol(m->lib, #symbol))) {                              \
        say("%s has no %s", path, #symbol);                                                  \
        p->status = 2;                                                                      \
        return 0;                                                                           \
    }
    GET(instantiate, fmi2Instantiate) GET(freeInstance, fmi2FreeInstance)
    GET(setupExperiment, fmi2SetupExperiment) GET(enterInitializationMode, fmi2EnterInitializationMode)
    GET(exitInitializationMode, fmi2ExitInitializationMode) GET(terminate, fmi2Terminate)
    GET(doStep, fmi2DoStep) GET(getReal, fmi2GetReal) GET(getInteger, fmi2GetInteger)
    GET(getBoolean, fmi2GetBoolean) GET(setReal, fmi2SetReal) GET(setInteger, fmi2SetInteger)
    GET(setBoolean, fmi2SetBoolean)
#undef GET
    return 1;
}

static const fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};

/* One run of the plan: load, instantiate, initialise, step, record, free, unload. */
static void run(Plan *p)
{
    p->length = 0;
    put(p, "time");
    for (int i = 0; i < p->noutputs; i++)
        put(p, ",%s", p->outputs[i].name);
    put(p, "\n");
    int n = 0;
    for (; n < p->nfmus; n++) {
        Fmu *m = &p->fmus[n];
        double t0 = now();
        if (!load(p, m))
            break;
        char uri[4200];
        resource_uri(uri, sizeof uri, m->folder);
        double t1 = now(), c1 = cpu_now();
        m->c = m->instantiate(m->name, fmi2CoSimulation, m->guid, uri, &callbacks, fmi2False,
                              p->logging ? fmi2True : fmi2False);
        if (times)
            say("times %s load %.6f instantiate %.6f cpu %.6f", m->name, t1 - t0, now() - t1, cpu_now() - c1);
        if (!m->c) {
            say("%s: fmi2Instantiate returned NULL", m->name);
            p->status = 2;
            lib_close(m->lib);
            break;
        }
    }
    int good = n == p->nfmus;
    for (int i = 0; good && i < p->nfmus; i++) {
        Fmu *m = &p->fmus[i];
        good = ok(p, m, "fmi2SetupExperiment",
                  m->setupExperiment(m->c, fmi2False, 0.0, p->start, p->jacobi ? fmi2False : fmi2True, p->stop));
        for (int k = 0; good && k < p->nparams; k++)
            if (p->params[k].fmu == i)
                good = set_value(p, m, p->params[k].type, p->params[k].vr, p->params[k].value);
        good = good && ok(p, m, "fmi2EnterInitializationMode", m->enterInitializationMode(m->c));
        if (good && !p->jacobi)
            good = apply_inputs(p, p->start);
        good = good && ok(p, m, "fmi2ExitInitializationMode", m->exitInitializationMode(m->c));
    }
    if (good && !p->jacobi) {
        Fmu *m = &p->fmus[0];
        double time = p->start;
        good = record(p, time);
        for (long k = 0; good && !(time > p->stop || isclose(time, p->stop)); k++) {
            double next = p->start + (double)(k + 1) * p->step;
            good = apply_inputs(p, time) && ok(p, m, "fmi2DoStep", m->doStep(m->c, time, next - time, fmi2True));
            time = next;
            good = good && record(p, time);
        }
    } else if (good) {
        for (int k = 0; k < p->nlinks; k++)
            p->links[k].value = 0.0;
        long k = 0;
        for (double time = p->start; good && time < p->stop; time += p->step, k++) {
            for (int i = 0; good && i < p->nfmus; i++) {
                Fmu *m = &p->fmus[i];
                for (int k = 0; good && k < p->nlinks; k++)
                    if (p->links[k].to_fmu == i)
                        good = set_value(p, m, p->links[k].to_type, p->links[k].to_vr, p->links[k].value);
                good = good && ok(p, m, "fmi2DoStep", m->doStep(m->c, time, p->step, fmi2True));
                for (int k = 0; good && k < p->nlinks; k++)
                    if (p->links[k].fmu == i)
                        good = get_value(p, m, p->links[k].type, p->links[k].vr, &p->links[k].out);
            }
            for (int k = 0; k < p->nlinks; k++)
                p->links[k].value = p->links[k].out;
            good = good && record(p, p->start + (double)(k + 1) * p->step);
        }
    }
    for (int i = 0; i < n; i++) {
        Fmu *m = &p->fmus[i];
        if (good)
            ok(p, m, "fmi2Terminate", m->terminate(m->c));
        m->freeInstance(m->c);
        m->c = NULL;
        if (lib_close(m->lib) != 0)
            say("dlclose of %s failed: %s", m->identifier, lib_error());
        m->lib = NULL;
        char path[4096];
        snprintf(path, sizeof path, BINARY, m->folder, m->identifier);
        if (lib_still_loaded(path))
            p->still_loaded++;
    }
    p->runs++;
    if (!good && !p->status)
        p->status = 2;
}

#ifndef _WIN32
static pthread_barrier_t barrier;
#endif

static void *job(void *arg)
{
    Plan *p = arg;
    char *first = NULL;
    size_t first_length = 0;
#ifndef _WIN32
    pthread_barrier_wait(&barrier);
#endif
    for (int r = 0; r < repeat && !p->status; r++) {
        run(p);
        if (p->status)
            break;
        if (r == 0) {
            first = malloc(p->length + 1);
            memcpy(first, p->result, p->length + 1);
            first_length = p->length;
        } else if (p->length != first_length || memcmp(first, p->result, p->length) != 0) {
            say("%s: repetition %d differs from the first", p->path, r + 1);
            p->status = 3;
        }
    }
    free(first);
    say("wallmo_host: %s: %d runs, %d binaries still loaded after dlclose", p->path, p->runs, p->still_loaded);
    if (!p->status) {
        FILE *f = fopen(p->out, "w");
        if (!f || fwrite(p->result, 1, p->length, f) != p->length || fclose(f) != 0) {
            say("cannot write %s", p->out);
            p->status = 1;
        }
    }
    return NULL;
}

/* --python: load the CPython at path and start it as an embedding program does (no signal
   handlers, the GIL released for the FMUs); 0, else -1 having said why. */
static int start_host_python(const char *path, int private)
{
    void *lib = python_open(path, private);
    if (!lib) {
        say("cannot load %s: %s", path, lib_error());
        return -1;
    }
    void (*initialize)(int) = (void (*)(int))lib_symbol(lib, "Py_InitializeEx");
    void *(*save_thread)(void) = (void *(*)(void))lib_symbol(lib, "PyEval_SaveThread");
    const char *(*version)(void) = (const char *(*)(void))lib_symbol(lib, "Py_GetVersion");
    if (!initialize || !save_thread || !version) {
        say("%s is not a CPython shared library", path);
        return -1;
    }
    initialize(0);
    save_thread();
    char v[32];
    snprintf(v, sizeof v, "%s", version());
    v[strcspn(v, " ")] = '\0';
    say("host started CPython %s", v);
    return 0;
}

int main(int argc, char **argv)
{
    int threads = 0, a = 1;
    const char *python = NULL;
    int private = 0;
    for (; a < argc && strncmp(argv[a], "--", 2) == 0; a++) {
        if (strcmp(argv[a], "--threads") == 0)
            threads = 1;
        else if (strcmp(argv[a], "--repeat") == 0 && a + 1 < argc)
            repeat = atoi(argv[++a]);
        else if (strcmp(argv[a], "--times") == 0)
            times = 1;
        else if (strcmp(argv[a], "--python") == 0 && a + 1 < argc)
            python = argv[++a];
#ifndef _WIN32
        else if (strcmp(argv[a], "--private-python") == 0 && a + 1 < argc) {
            python = argv[++a];
            private = 1;
        }
#endif
        else
            break;
    }
    int nplans = (argc - a) / 2;
    if (nplans < 1 || (argc - a) % 2 != 0 || repeat < 1) {
        say("usage: %s [--threads] [--repeat N] [--times] [--python LIBRARY | --private-python LIBRARY] "
            "PLAN OUT [PLAN OUT ...]", argv[0]);
        return 1;
    }
#ifdef _WIN32
    if (threads) {
        say("--threads is not available in the Windows build of this host");
        return 1;
    }
#endif
    if (python && start_host_python(python, private) != 0)
        return 2;
    Plan *plans = calloc((size_t)nplans, sizeof *plans);
    Thread *ids = calloc((size_t)nplans, sizeof *ids);
    if (!plans || !ids)
        return 1;
    for (int i = 0; i < nplans; i++) {
        plans[i].path = argv[a + 2 * i];
        plans[i].out = argv[a + 2 * i + 1];
        read_plan(&plans[i]);
    }
#ifndef _WIN32
    pthread_barrier_init(&barrier, NULL, threads ? (unsigned)nplans : 1);
#endif
    int status = 0;
    for (int i = 0; i < nplans; i++) {
#ifndef _WIN32
        if (threads) {
            if (pthread_create(&ids[i], NULL, job, &plans[i]) != 0) {
                say("cannot start a thread");
                return 1;
            }
            continue;
        }
#endif
        job(&plans[i]);
    }
    for (int i = 0; i < nplans; i++) {
#ifndef _WIN32
        if (threads)
            pthread_join(ids[i], NULL);
#endif
        if (plans[i].status > status)
            status = plans[i].status;
        free(plans[i].result);
        free(plans[i].table);
    }
    free(plans);
    free(ids);
    return status;
}
