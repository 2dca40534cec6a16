/* FMI 2.0 status front end of the WallMo FMUs (Linux).

   pythonfmu 0.7.0's export library can only return fmi2OK, fmi2Discard (do_step
   returned False) or fmi2Fatal (any Python exception, after which its
   fmi2FreeInstance frees the Python objects a second time).  FMI 2.0 wants
   fmi2Error for a bad input or parameter, so build_fmus.py ships this library
   as binaries/linux64/<model>.so and pythonfmu's as <model>_pythonfmu.so beside
   it.  Every FMI call is forwarded unchanged, with one rule added:

       a call during which the slave logged a message with status fmi2Error
       or fmi2Fatal returns at least fmi2Error.

   The slaves signal an error exactly that way (wallmo_fmu_support.report) and
   never raise.  pythonfmu drops every log message unless the instance has
   debug logging on, so pythonfmu's instance always has it on and the filter is
   applied here: error and fatal messages always reach the master's logger (as
   in the Modelica Reference FMUs), others only with logging on and in an
   enabled category, as pythonfmu does.  A message is passed as the format
   string (fmpy, for one, does not format), with every '%' doubled.
*/
#define _GNU_SOURCE
#include <dlfcn.h>
#include <pthread.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#define EXPORT __attribute__((visibility("default")))
#define INNER_SUFFIX "_pythonfmu.so"

/* pythonfmu's entry points, resolved once from <model>_pythonfmu.so. */
static struct {
    void *lib;
    char error[1024];
#define F(name) name##TYPE *name;
    F(fmi2GetTypesPlatform) F(fmi2GetVersion) F(fmi2SetDebugLogging) F(fmi2Instantiate)
    F(fmi2FreeInstance) F(fmi2SetupExperiment) F(fmi2EnterInitializationMode)
    F(fmi2ExitInitializationMode) F(fmi2Terminate) F(fmi2Reset) F(fmi2GetReal) F(fmi2GetInteger)
    F(fmi2GetBoolean) F(fmi2GetString) F(fmi2SetReal) F(fmi2SetInteger) F(fmi2SetBoolean)
    F(fmi2SetString) F(fmi2GetFMUstate) F(fmi2SetFMUstate) F(fmi2FreeFMUstate)
    F(fmi2SerializedFMUstateSize) F(fmi2SerializeFMUstate) F(fmi2DeSerializeFMUstate)
    F(fmi2GetDirectionalDerivative) F(fmi2SetRealInputDerivatives)
    F(fmi2GetRealOutputDerivatives) F(fmi2DoStep) F(fmi2CancelStep) F(fmi2GetStatus)
    F(fmi2GetRealStatus) F(fmi2GetIntegerStatus) F(fmi2GetBooleanStatus) F(fmi2GetStringStatus)
#undef F
} inner;

static pthread_once_t inner_once = PTHREAD_ONCE_INIT;

static void load_inner(void)
{
    Dl_info info;
    if (!dladdr((void *)&load_inner, &info) || !info.dli_fname) {
        strcpy(inner.error, "cannot find the path of the WallMo FMI front end library");
        return;
    }
    size_t n = strlen(info.dli_fname);
    char *path = malloc(n + sizeof INNER_SUFFIX);
    if (!path) {
        strcpy(inner.error, "out of memory");
        return;
    }
    memcpy(path, info.dli_fname, n + 1);
    if (n > 3 && strcmp(path + n - 3, ".so") == 0)
        path[n - 3] = '\0';
    strcat(path, INNER_SUFFIX);
    inner.lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!inner.lib) {
        strncpy(inner.error, dlerror(), sizeof inner.error - 1);
        free(path);
        return;
    }
    free(path);
#define F(name)                                                                             \
    if (!(inner.name = (name##TYPE *)dlsym(inner.lib, #name))) {                             \
        strcpy(inner.error, "pythonfmu library has no " #name);                              \
        return;                                                                             \
    }
    F(fmi2GetTypesPlatform) F(fmi2GetVersion) F(fmi2SetDebugLogging) F(fmi2Instantiate)
    F(fmi2FreeInstance) F(fmi2SetupExperiment) F(fmi2EnterInitializationMode)
    F(fmi2ExitInitializationMode) F(fmi2Terminate) F(fmi2Reset) F(fmi2GetReal) F(fmi2GetInteger)
    F(fmi2GetBoolean) F(fmi2GetString) F(fmi2SetReal) F(fmi2SetInteger) F(fmi2SetBoolean)
    F(fmi2SetString) F(fmi2GetFMUstate) F(fmi2SetFMUstate) F(fmi2FreeFMUstate)
    F(fmi2SerializedFMUstateSize) F(fmi2SerializeFMUstate) F(fmi2DeSerializeFMUstate)
    F(fmi2GetDirectionalDerivative) F(fmi2SetRealInputDerivatives)
    F(fmi2GetRealOutputDerivatives) F(fmi2DoStep) F(fmi2CancelStep) F(fmi2GetStatus)
    F(fmi2GetRealStatus) F(fmi2GetIntegerStatus) F(fmi2GetBooleanStatus) F(fmi2GetStringStatus)
#undef F
    inner.error[0] = '\0';
}

__attribute__((destructor)) static void unload_inner(void)
{
    if (inner.lib)
        dlclose(inner.lib);
}

/* One instance: pythonfmu's component and the master's logging choices. */
typedef struct {
    fmi2Component c;
    fmi2CallbackFunctions master;
    fmi2CallbackFunctions own; /* given to pythonfmu: must live as long as the instance */
    fmi2Boolean loggingOn;
    size_t nCategories;
    char **categories;
    int errorLogged; /* an error or fatal message during the current call */
} Instance;

static int category_on(const Instance *s, fmi2String category)
{
    if (!s->loggingOn)
        return 0;
    if (s->nCategories == 0)
        return 1;
    for (size_t i = 0; i < s->nCategories; i++)
        if (category && strcmp(s->categories[i], category) == 0)
            return 1;
    return 0;
}

/* pythonfmu passes the slave's text as the format string, without arguments. */
static void log_from_slave(fmi2ComponentEnvironment env, fmi2String instanceName, fmi2Status status,
                           fmi2String category, fmi2String message, ...)
{
    Instance *s = (Instance *)env;
    if (status >= fmi2Error)
        s->errorLogged = 1;
    if (!s->master.logger || !(status >= fmi2Error || category_on(s, category)))
        return;
    if (!message)
        message = "";
    if (!strchr(message, '%')) { /* the text is its own format (masters such as fmpy do not format) */
        s->master.logger(s->master.componentEnvironment, instanceName, status, category, message);
        return;
    }
    size_t n = strlen(message);
    char *escaped = malloc(2 * n + 1); /* every '%' doubled, so a formatting master prints it */
    if (!escaped)
        return;
    char *o = escaped;
    for (const char *m = message; *m; m++) {
        *o++ = *m;
        if (*m == '%')
            *o++ = '%';
    }
    *o = '\0';
    s->master.logger(s->master.componentEnvironment, instanceName, status, category, escaped);
    free(escaped);
}

static void free_categories(Instance *s)
{
    for (size_t i = 0; i < s->nCategories; i++)
        free(s->categories[i]);
    free(s->categories);
    s->categories = NULL;
    s->nCategories = 0;
}

static fmi2Status checked(Instance *s, fmi2Status status)
{
    if (s->errorLogged && status < fmi2Error)
        status = fmi2Error;
    s->errorLogged = 0;
    return status;
}

#define INSTANCE(c)                                                                         \
    Instance *s = (Instance *)(c);                                                          \
    if (!s)                                                                                 \
        return fmi2Error;                                                                   \
    s->errorLogged = 0;

#define FORWARD(name, ...)                                                                  \
    INSTANCE(c)                                                                             \
    return checked(s, inner.name(s->c, __VA_ARGS__));

EXPORT const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

EXPORT const char *fmi2GetVersion(void) { return fmi2Version; }

EXPORT fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                                     fmi2String fmuResourceLocation,
                                     const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                                     fmi2Boolean loggingOn)
{
    pthread_once(&inner_once, load_inner);
    if (inner.error[0] || !inner.lib) {
        if (functions && functions->logger)
            functions->logger(functions->componentEnvironment, instanceName, fmi2Fatal, "logStatusFatal",
                              "cannot load pythonfmu's library: %s", inner.error);
        return NULL;
    }
    Instance *s = calloc(1, sizeof *s);
    if (!s)
        return NULL;
    if (functions)
        s->master = *functions;
    s->loggingOn = loggingOn;
    s->own.logger = log_from_slave;
    s->own.allocateMemory = s->master.allocateMemory ? s->master.allocateMemory : calloc;
    s->own.freeMemory = s->master.freeMemory ? s->master.freeMemory : free;
    s->own.stepFinished = NULL;
    s->own.componentEnvironment = s;
    s->c = inner.fmi2Instantiate(instanceName, fmuType, fmuGUID, fmuResourceLocation, &s->own, visible,
                                 fmi2True);
    if (!s->c) {
        free(s);
        return NULL;
    }
    s->errorLogged = 0;
    return s;
}

EXPORT void fmi2FreeInstance(fmi2Component c)
{
    Instance *s = (Instance *)c;
    if (!s)
        return;
    inner.fmi2FreeInstance(s->c);
    free_categories(s);
    free(s);
}

EXPORT fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                                      const fmi2String categories[])
{
    INSTANCE(c)
    free_categories(s);
    s->loggingOn = loggingOn;
    if (nCategories > 0 && categories) {
        s->categories = calloc(nCategories, sizeof *s->categories);
        if (!s->categories)
            return fmi2Error;
        for (size_t i = 0; i < nCategories; i++) {
            s->categories[i] = strdup(categories[i] ? categories[i] : "");
            if (!s->categories[i])
                return fmi2Error;
            s->nCategories = i + 1;
        }
    }
    return fmi2OK;
}

EXPORT fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                                      fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    FORWARD(fmi2SetupExperiment, toleranceDefined, tolerance, startTime, stopTimeDefined, stopTime)
}

EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    INSTANCE(c)
    return checked(s, inner.fmi2EnterInitializationMode(s->c));
}

EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    INSTANCE(c)
    return checked(s, inner.fmi2ExitInitializationMode(s->c));
}

EXPORT fmi2Status fmi2Terminate(fmi2Component c)
{
    INSTANCE(c)
    return checked(s, inner.fmi2Terminate(s->c));
}

EXPORT fmi2Status fmi2Reset(fmi2Component c)
{
    INSTANCE(c)
    return checked(s, inner.fmi2Reset(s->c));
}

EXPORT fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
{
    FORWARD(fmi2GetReal, vr, nvr, value)
}

EXPORT fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                 fmi2Integer value[])
{
    FORWARD(fmi2GetInteger, vr, nvr, value)
}

EXPORT fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                 fmi2Boolean value[])
{
    FORWARD(fmi2GetBoolean, vr, nvr, value)
}

EXPORT fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                fmi2String value[])
{
    FORWARD(fmi2GetString, vr, nvr, value)
}

EXPORT fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                              const fmi2Real value[])
{
    FORWARD(fmi2SetReal, vr, nvr, value)
}

EXPORT fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                 const fmi2Integer value[])
{
    FORWARD(fmi2SetInteger, vr, nvr, value)
}

EXPORT fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                 const fmi2Boolean value[])
{
    FORWARD(fmi2SetBoolean, vr, nvr, value)
}

EXPORT fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                const fmi2String value[])
{
    FORWARD(fmi2SetString, vr, nvr, value)
}

EXPORT fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    FORWARD(fmi2GetFMUstate, state)
}

EXPORT fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state)
{
    FORWARD(fmi2SetFMUstate, state)
}

EXPORT fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    FORWARD(fmi2FreeFMUstate, state)
}

EXPORT fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size)
{
    FORWARD(fmi2SerializedFMUstateSize, state, size)
}

EXPORT fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte serializedState[],
                                        size_t size)
{
    FORWARD(fmi2SerializeFMUstate, state, serializedState, size)
}

EXPORT fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                          fmi2FMUstate *state)
{
    FORWARD(fmi2DeSerializeFMUstate, serializedState, size, state)
}

EXPORT fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                               size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                               size_t nKnown, const fmi2Real dvKnown[], fmi2Real dvUnknown[])
{
    FORWARD(fmi2GetDirectionalDerivative, vUnknown_ref, nUnknown, vKnown_ref, nKnown, dvKnown, dvUnknown)
}

EXPORT fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                              const fmi2Integer order[], const fmi2Real value[])
{
    FORWARD(fmi2SetRealInputDerivatives, vr, nvr, order, value)
}

EXPORT fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                               const fmi2Integer order[], fmi2Real value[])
{
    FORWARD(fmi2GetRealOutputDerivatives, vr, nvr, order, value)
}

EXPORT fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                             fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    FORWARD(fmi2DoStep, currentCommunicationPoint, communicationStepSize, noSetFMUStatePriorToCurrentPoint)
}

EXPORT fmi2Status fmi2CancelStep(fmi2Component c)
{
    INSTANCE(c)
    return checked(s, inner.fmi2CancelStep(s->c));
}

EXPORT fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind kind, fmi2Status *value)
{
    FORWARD(fmi2GetStatus, kind, value)
}

EXPORT fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind kind, fmi2Real *value)
{
    FORWARD(fmi2GetRealStatus, kind, value)
}

EXPORT fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind kind, fmi2Integer *value)
{
    FORWARD(fmi2GetIntegerStatus, kind, value)
}

EXPORT fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind kind, fmi2Boolean *value)
{
    FORWARD(fmi2GetBooleanStatus, kind, value)
}

EXPORT fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind kind, fmi2String *value)
{
    FORWARD(fmi2GetStringStatus, kind, value)
}
