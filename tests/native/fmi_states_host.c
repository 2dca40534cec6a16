/* The FMI state-machine table run by a native host: no Python of its own calls the FMU.

       fmi_states_host PLAN

   The plan (written by tests/native/test_fmi_states_native.py from modelDescription.xml; the
   FMU already unzipped) names the FMU and, per line, one case: a state and a function.
   Plan lines (whitespace-separated):
       fmu UNZIP_FOLDER MODEL_IDENTIFIER GUID
       var TYPE VR            the variable the getters of TYPE use (R, I, B, S)
       input TYPE VR          the variable the setters of TYPE use (an input)
       case STATE FUNCTION    STATE: instantiated init step terminated error fatal
       misuse FUNCTION HOW    an FMU-state FUNCTION given a pointer the FMU did not hand out
                              to this instance: HOW is "itself" (the state where its address is
                              due), "never" (a block of garbage never handed out) or "other"
                              (a live state of another instance of the same FMU)

   For each case the host dlopens binaries/linux64/<MODEL_IDENTIFIER>.so (on Windows
   binaries\win64\<MODEL_IDENTIFIER>.dll) (once), makes a new
   instance, brings it into STATE as tests/fmu/test_fmi_states.py does, calls FUNCTION with
   valid arguments, tells the state afterwards by the same three probing calls, and frees the
   instance.  It prints one line per case,
       result STATE FUNCTION STATUS STATE_AFTER
   preceded by every message the FMU logged during the call, as
       log STATUS TEXT
   and followed by the messages logged while freeing, as "free STATUS TEXT".
   For each misuse the host makes two instances in step mode, each with an FMU state, makes the
   wrong call on the first and prints, after the messages logged during the call,
       misuse FUNCTION HOW STATUS WORKS
   WORKS is 1 if afterwards both instances still step, take, restore, serialize and free their
   own FMU states with fmi2OK (their messages as "check STATUS TEXT"), else 0.
   Exit status: 0 all cases ran, 1 bad usage or plan, 2 a setup step failed.
*/
#define _GNU_SOURCE
#ifdef _WIN32
#define WIN32_LEAN_AND_MEAN
#include <windows.h>
#else
#include <dlfcn.h>
#endif
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#include "host_platform.h"

#define H 1e-3

static struct {
    void *lib;
    char folder[2048], identifier[256], guid[128];
    fmi2ValueReference get[4], set[4];
    int has_get[4], has_set[4];
} fmu;

static const char *log_prefix = "log";

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...)
{
    (void)env, (void)name, (void)category;
    char text[2048] = "";
    va_list args;
    va_start(args, message); /* the message is a printf format, as for any FMI master */
    if (message)
        vsnprintf(text, sizeof text, message, args);
    va_end(args);
    for (char *p = text; *p; p++)
        if (*p == '\n')
            *p = ' '; /* one message per output line */
    printf("%s %d %s\n", log_prefix, (int)status, text);
}

static fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};

static void *function(const char *name)
{
    void *f = lib_symbol(fmu.lib, name);
    if (!f) {
        fprintf(stderr, "%s has no %s\n", fmu.identifier, name);
        exit(1);
    }
    return f;
}

#define FN(name) ((name##TYPE *)function(#name))

static int type_index(const char *t)
{
    const char *types = "RIBS";
    const char *p = strchr(types, t[0]);
    return p && t[0] ? (int)(p - types) : -1;
}

/* One instance and what the calls need: an FMU state and its serialization, both taken right
   after instantiation. */
typedef struct {
    fmi2Component c;
    fmi2FMUstate saved, made;
    fmi2Byte *serialized;
    size_t size;
    int fatal;
} Instance;

static void fail(const char *what)
{
    fprintf(stderr, "setup failed: %s\n", what);
    exit(2);
}

static uint64_t fnv1a(const unsigned char *p, size_t n)
{
    uint64_t h = 14695981039346656037ull;
    for (size_t i = 0; i < n; i++)
        h = (h ^ p[i]) * 1099511628211ull;
    return h;
}

static void go(Instance *s, const char *state)
{
    char uri[2200];
    resource_uri(uri, sizeof uri, fmu.folder);
    log_prefix = "setup";
    s->c = FN(fmi2Instantiate)("t", fmi2CoSimulation, fmu.guid, uri, &callbacks, fmi2False, fmi2False);
    if (!s->c)
        fail("fmi2Instantiate");
    if (FN(fmi2GetFMUstate)(s->c, &s->saved) != fmi2OK
        || FN(fmi2SerializedFMUstateSize)(s->c, s->saved, &s->size) != fmi2OK
        || !(s->serialized = malloc(s->size))
        || FN(fmi2SerializeFMUstate)(s->c, s->saved, s->serialized, s->size) != fmi2OK)
        fail("taking the FMU state");
    if (strcmp(state, "fatal") == 0) {
        /* pythonfmu ends with fmi2Fatal when it cannot parse a serialized state: forge one whose
           header the front end accepts (magic, FMI state, time, size, FNV-1a hash) */
        const char payload[] = "{not json";
        uint64_t n = sizeof payload - 1, hash = fnv1a((const unsigned char *)payload, n);
        uint32_t st = 1, reserved = 0;
        double t = 0.0;
        fmi2Byte data[40 + sizeof payload];
        memcpy(data, s->serialized, 8);
        memcpy(data + 8, &st, 4);
        memcpy(data + 12, &reserved, 4);
        memcpy(data + 16, &t, 8);
        memcpy(data + 24, &n, 8);
        memcpy(data + 32, &hash, 8);
        memcpy(data + 40, payload, n);
        fmi2FMUstate forged = NULL;
        if (FN(fmi2DeSerializeFMUstate)(s->c, data, 40 + n, &forged) != fmi2Fatal)
            fail("reaching the fatal state");
        s->fatal = 1;
        return;
    }
    if (strcmp(state, "instantiated") == 0)
        return;
    if (FN(fmi2SetupExperiment)(s->c, fmi2False, 0.0, 0.0, fmi2False, 0.0) != fmi2OK
        || FN(fmi2EnterInitializationMode)(s->c) != fmi2OK)
        fail("entering initialization mode");
    if (strcmp(state, "init") == 0)
        return;
    if (FN(fmi2ExitInitializationMode)(s->c) != fmi2OK)
        fail("fmi2ExitInitializationMode");
    if (strcmp(state, "terminated") == 0 && FN(fmi2Terminate)(s->c) != fmi2OK)
        fail("fmi2Terminate");
    if (strcmp(state, "error") == 0 && FN(fmi2DoStep)(s->c, 0.0, 0.0, fmi2True) != fmi2Error)
        fail("reaching the error state (fmi2DoStep with h = 0)");
}

/* The state, told apart by three calls that change nothing (as the fmpy test does). */
static const char *probe(Instance *s)
{
    fmi2Real t;
    log_prefix = "probe";
    int get = FN(fmi2GetReal)(s->c, NULL, 0, NULL) == fmi2OK;
    int set = FN(fmi2SetReal)(s->c, NULL, 0, NULL) == fmi2OK;
    int status = FN(fmi2GetRealStatus)(s->c, fmi2LastSuccessfulTime, &t) == fmi2OK;
    int key = get * 4 + set * 2 + status;
    switch (key) {
    case 2: return "instantiated";
    case 6: return "init";
    case 7: return "step";
    case 5: return "terminated";
    case 4: return "error";
    case 0: return "fatal";
    }
    return "unknown";
}

static int call(Instance *s, const char *f)
{
    fmi2Component c = s->c;
    fmi2ValueReference vr[1];
    union {
        fmi2Real r;
        fmi2Integer i;
        fmi2Boolean b;
        fmi2String str;
    } value[1];
    memset(value, 0, sizeof value);
    if (!strcmp(f, "fmi2SetDebugLogging"))
        return FN(fmi2SetDebugLogging)(c, fmi2False, 0, NULL);
    if (!strcmp(f, "fmi2SetupExperiment"))
        return FN(fmi2SetupExperiment)(c, fmi2False, 0.0, 0.0, fmi2False, 0.0);
    if (!strcmp(f, "fmi2EnterInitializationMode"))
        return FN(fmi2EnterInitializationMode)(c);
    if (!strcmp(f, "fmi2ExitInitializationMode"))
        return FN(fmi2ExitInitializationMode)(c);
    if (!strcmp(f, "fmi2Terminate"))
        return FN(fmi2Terminate)(c);
    if (!strcmp(f, "fmi2Reset"))
        return FN(fmi2Reset)(c);
    if (!strcmp(f, "fmi2CancelStep"))
        return FN(fmi2CancelStep)(c);
    static const char *const types[] = {"Real", "Integer", "Boolean", "String"};
    for (int k = 0; k < 4; k++) {
        char get[32], set[32];
        snprintf(get, sizeof get, "fmi2Get%s", types[k]);
        snprintf(set, sizeof set, "fmi2Set%s", types[k]);
        int setting = !strcmp(f, set);
        if (!setting && strcmp(f, get))
            continue;
        size_t n = setting ? (size_t)fmu.has_set[k] : (size_t)fmu.has_get[k];
        vr[0] = setting ? fmu.set[k] : fmu.get[k];
        if (k == 3)
            value[0].str = "";
        /* every fmi2Get/SetXXX has the signature (c, vr, nvr, values) */
        typedef fmi2Status Values(fmi2Component, const fmi2ValueReference *, size_t, void *);
        Values *g = (Values *)function(f);
        return g(c, n ? vr : NULL, n, n ? (void *)value : NULL);
    }
    if (!strcmp(f, "fmi2GetFMUstate"))
        return FN(fmi2GetFMUstate)(c, &s->made);
    if (!strcmp(f, "fmi2SetFMUstate"))
        return FN(fmi2SetFMUstate)(c, s->saved);
    if (!strcmp(f, "fmi2FreeFMUstate"))
        return FN(fmi2FreeFMUstate)(c, &s->saved);
    if (!strcmp(f, "fmi2SerializedFMUstateSize")) {
        size_t size;
        return FN(fmi2SerializedFMUstateSize)(c, s->saved, &size);
    }
    if (!strcmp(f, "fmi2SerializeFMUstate")) {
        fmi2Byte *buf = malloc(s->size);
        int status = FN(fmi2SerializeFMUstate)(c, s->saved, buf, s->size);
        free(buf);
        return status;
    }
    if (!strcmp(f, "fmi2DeSerializeFMUstate"))
        return FN(fmi2DeSerializeFMUstate)(c, s->serialized, s->size, &s->made);
    fmi2ValueReference real = fmu.get[0];
    fmi2Real one = 1.0, out = 0.0;
    fmi2Integer order = 1;
    if (!strcmp(f, "fmi2GetDirectionalDerivative"))
        return FN(fmi2GetDirectionalDerivative)(c, &real, 1, &real, 1, &one, &out);
    if (!strcmp(f, "fmi2SetRealInputDerivatives"))
        return FN(fmi2SetRealInputDerivatives)(c, &real, 1, &order, &one);
    if (!strcmp(f, "fmi2GetRealOutputDerivatives"))
        return FN(fmi2GetRealOutputDerivatives)(c, &real, 1, &order, &out);
    if (!strcmp(f, "fmi2DoStep"))
        return FN(fmi2DoStep)(c, 0.0, H, fmi2True);
    fmi2Status st;
    fmi2Real r;
    fmi2Integer i;
    fmi2Boolean b;
    fmi2String str;
    if (!strcmp(f, "fmi2GetStatus"))
        return FN(fmi2GetStatus)(c, fmi2DoStepStatus, &st);
    if (!strcmp(f, "fmi2GetRealStatus"))
        return FN(fmi2GetRealStatus)(c, fmi2LastSuccessfulTime, &r);
    if (!strcmp(f, "fmi2GetIntegerStatus"))
        return FN(fmi2GetIntegerStatus)(c, fmi2DoStepStatus, &i);
    if (!strcmp(f, "fmi2GetBooleanStatus"))
        return FN(fmi2GetBooleanStatus)(c, fmi2Terminated, &b);
    if (!strcmp(f, "fmi2GetStringStatus"))
        return FN(fmi2GetStringStatus)(c, fmi2PendingStatus, &str);
    fprintf(stderr, "unknown function %s\n", f);
    exit(1);
}

static void run_case(const char *state, const char *f)
{
    Instance s;
    memset(&s, 0, sizeof s);
    go(&s, state);
    log_prefix = "log";
    int status = call(&s, f);
    const char *after = probe(&s);
    printf("result %s %s %d %s\n", state, f, status, after);
    log_prefix = "cleanup";
    if (!s.fatal) { /* the standard allows no call after fmi2Fatal */
        FN(fmi2FreeFMUstate)(s.c, &s.made);
        FN(fmi2FreeFMUstate)(s.c, &s.saved);
    }
    log_prefix = "free";
    FN(fmi2FreeInstance)(s.c);
    free(s.serialized);
    fflush(stdout);
}

/* Whether the instance s (in step mode at time 0) and its own FMU state s->saved still work: a
   step, a new state taken, restored, serialized and freed, then s->saved restored and freed. */
static int works(Instance *s)
{
    fmi2FMUstate made = NULL;
    size_t size = 0;
    fmi2Byte buf[1 << 16];
    return FN(fmi2DoStep)(s->c, 0.0, H, fmi2True) == fmi2OK
           && FN(fmi2GetFMUstate)(s->c, &made) == fmi2OK && made
           && FN(fmi2SetFMUstate)(s->c, made) == fmi2OK
           && FN(fmi2SerializedFMUstateSize)(s->c, made, &size) == fmi2OK && size <= sizeof buf
           && FN(fmi2SerializeFMUstate)(s->c, made, buf, size) == fmi2OK
           && FN(fmi2FreeFMUstate)(s->c, &made) == fmi2OK && !made
           && FN(fmi2SetFMUstate)(s->c, s->saved) == fmi2OK
           && FN(fmi2FreeFMUstate)(s->c, &s->saved) == fmi2OK && !s->saved;
}

/* The FMU-state function f called on s with the wrong pointer ``wrong`` (an FMU state, or for
   the functions that take an fmi2FMUstate*, what that pointer points to is wrong: see HOW). */
static int misuse_call(Instance *s, const char *f, const char *how, fmi2FMUstate wrong)
{
    fmi2FMUstate variable = wrong; /* the master's variable holding the wrong state */
    /* "itself": the state passed where the address of the variable holding it is due */
    fmi2FMUstate *address = strcmp(how, "itself") == 0 ? (fmi2FMUstate *)wrong : &variable;
    size_t size = 0;
    if (!strcmp(f, "fmi2SetFMUstate"))
        return FN(fmi2SetFMUstate)(s->c, wrong);
    if (!strcmp(f, "fmi2FreeFMUstate"))
        return FN(fmi2FreeFMUstate)(s->c, address);
    if (!strcmp(f, "fmi2GetFMUstate"))
        return FN(fmi2GetFMUstate)(s->c, address);
    if (!strcmp(f, "fmi2DeSerializeFMUstate"))
        return FN(fmi2DeSerializeFMUstate)(s->c, s->serialized, s->size, address);
    if (!strcmp(f, "fmi2SerializedFMUstateSize"))
        return FN(fmi2SerializedFMUstateSize)(s->c, wrong, &size);
    if (!strcmp(f, "fmi2SerializeFMUstate")) {
        fmi2Byte *buf = malloc(s->size);
        int status = FN(fmi2SerializeFMUstate)(s->c, wrong, buf, s->size);
        free(buf);
        return status;
    }
    fprintf(stderr, "not an FMU-state function: %s\n", f);
    exit(1);
}

static void run_misuse(const char *f, const char *how)
{
    Instance a, b;
    memset(&a, 0, sizeof a);
    memset(&b, 0, sizeof b);
    go(&a, "step");
    go(&b, "step");
    /* a block that no FMU handed out, its bytes such that reading it as an FMU state (or as
       the address of one) would follow a wild pointer */
    static unsigned char garbage[256];
    memset(garbage, 0xa5, sizeof garbage);
    fmi2FMUstate wrong = !strcmp(how, "never") ? (fmi2FMUstate)garbage
                         : !strcmp(how, "other") ? b.saved : a.saved;
    if (strcmp(how, "itself") && strcmp(how, "never") && strcmp(how, "other")) {
        fprintf(stderr, "unknown misuse %s\n", how);
        exit(1);
    }
    log_prefix = "log";
    int status = misuse_call(&a, f, how, wrong);
    log_prefix = "check";
    int ok = works(&a);
    ok = works(&b) && ok;
    printf("misuse %s %s %d %d\n", f, how, status, ok);
    log_prefix = "free";
    FN(fmi2FreeInstance)(a.c);
    FN(fmi2FreeInstance)(b.c);
    free(a.serialized);
    free(b.serialized);
    fflush(stdout);
}

int main(int argc, char **argv)
{
    if (argc != 2) {
        fprintf(stderr, "usage: %s PLAN\n", argv[0]);
        return 1;
    }
    FILE *plan = fopen(argv[1], "r");
    if (!plan) {
        perror(argv[1]);
        return 1;
    }
    char line[4096];
    while (fgets(line, sizeof line, plan)) {
        char a[2048], b[256], c[256];
        int k;
        unsigned vr;
        if (sscanf(line, "fmu %2047s %255s %127s", fmu.folder, fmu.identifier, fmu.guid) == 3) {
            char path[2400];
            snprintf(path, sizeof path, BINARY, fmu.folder, fmu.identifier);
            if (!(fmu.lib = lib_open(path))) {
                fprintf(stderr, "cannot load %s: %s\n", path, lib_error());
                return 2;
            }
        } else if (sscanf(line, "var %255s %u", b, &vr) == 2 && (k = type_index(b)) >= 0) {
            fmu.get[k] = vr;
            fmu.has_get[k] = 1;
        } else if (sscanf(line, "input %255s %u", b, &vr) == 2 && (k = type_index(b)) >= 0) {
            fmu.set[k] = vr;
            fmu.has_set[k] = 1;
        } else if (sscanf(line, "case %255s %255s", b, c) == 2 && fmu.lib) {
            run_case(b, c);
        } else if (sscanf(line, "misuse %255s %255s", b, c) == 2 && fmu.lib) {
            run_misuse(b, c);
        } else if (sscanf(line, "%2047s", a) == 1) {
            fprintf(stderr, "bad plan line: %s", line);
            return 1;
        }
    }
    fclose(plan);
    if (fmu.lib)
        lib_close(fmu.lib);
    return 0;
}
