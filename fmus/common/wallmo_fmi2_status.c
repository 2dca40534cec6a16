/* FMI 2.0 status front end of the WallMo FMUs (Linux and Windows).

   pythonfmu 0.7.0's export library can only return fmi2OK, fmi2Discard (do_step
   returned False) or fmi2Fatal (any Python exception, after which its
   fmi2FreeInstance frees the Python objects a second time).  FMI 2.0 wants
   fmi2Error for a bad input or parameter, so build_fmus.py ships this library
   as binaries/linux64/<model>.so and pythonfmu's as <model>_pythonfmu.so beside
   it, and on Windows as binaries/win64/<model>.dll with <model>_pythonfmu.dll
   beside it (the same source, cross-compiled with zig: only the platform layer
   below and the search for CPython differ).  Every FMI call is forwarded
   unchanged, with one rule added:

       a call during which the slave logged a message with status fmi2Error
       or fmi2Fatal returns at least fmi2Error.

   The slaves signal an error exactly that way (wallmo_fmu_support.report) and
   never raise.  pythonfmu drops every log message unless the instance has
   debug logging on, so pythonfmu's instance always has it on and the filter is
   applied here: error and fatal messages always reach the master's logger (as
   in the Modelica Reference FMUs), others only with logging on and in an
   enabled category, as pythonfmu does.  A message is passed as the format
   string (fmpy, for one, does not format), with every '%' doubled.

   pythonfmu's library calls CPython but does not link libpython: it only loads
   in a process that already has libpython's symbols.  Before loading it, the
   front end makes them available (find_python, start_python; on Windows, where
   pythonfmu's DLL imports python3.dll instead, see "finding and starting CPython
   on Windows"):

     1. a host that already has an interpreter (fmpy, libcosimpy, any Python
        process, or another WallMo FMU loaded earlier): that one is used;
     2. else the CPython shared library named by WALLMO_PYTHON_LIBRARY, if set,
        and only that one: an explicit choice wins over every guess, and a
        wrong one is reported instead of silently replaced by another Python;
     3. else, in a portable FMU, its own CPython (LINUX_RUNTIME on Linux), started
        isolated from the host's environment (PYTHONHOME, PYTHONPATH, site);
     4. else the one whose Python built the FMU (its path is recorded in
        resources/wallmo_python_library.txt);
     5. else libpython3.N.so.1.0 (N = PYTHON_MINOR_MAX down to
        PYTHON_MINOR_MIN) and libpython3.so, as the dynamic loader finds them.
   On Linux a libpython the host loaded privately (RTLD_LOCAL) counts as the host's
   interpreter: it is made global and used if it is CPython 3.PYTHON_MINOR_MIN+, else
   refused with one message (never a second interpreter beside it).

   The library is loaded RTLD_GLOBAL (pythonfmu's library and the standard
   library's extension modules resolve against it) and RTLD_NODELETE: an
   interpreter, once started, must never be unmapped.  If Python is not running
   yet, the front end starts it with Py_InitializeEx(0) (no signal handlers:
   Ctrl-C stays the host's) and releases the GIL; pythonfmu takes the GIL in
   every call, so any thread may call any instance.  pythonfmu's own start-up
   (Py_Initialize in a thread of its own, Py_Finalize when its library is
   unloaded) is thereby never used: Python is never finalised, however often the
   host loads and unloads the FMU (CPython does not support starting an
   interpreter again after Py_Finalize).  pythonfmu's library itself needs no
   RTLD_NODELETE: glibc never unloads a library with C++ "unique" symbols, as it
   has.  If no Python is found, fmi2Instantiate logs one message saying what was
   looked for and returns NULL.

   The front end also enforces the FMI 2.0 co-simulation state machine (see
   the section "FMI 2.0 co-simulation state machine" below), as the Modelica
   Reference FMUs do: each function has a mask of the states it may be called
   in.  A call the front end refuses (wrong state, an unknown or mistyped value
   reference, a variable that cannot be set now, a NULL argument, a
   communication point that does not continue the last step, an optional
   function these FMUs do not provide) returns fmi2Error with a logged message
   and changes nothing; pythonfmu never sees it.  A forwarded call that ends in
   fmi2Error (the slave reported an error) puts the instance in the error
   state, and fmi2Fatal in the fatal state.  The value references come from
   the FMU's own modelDescription.xml, compiled in as wallmo_fmi2_variables.h
   by the build (wallmo.system.fmi_status.variables_header).  Each instance
   keeps the FMU states it handed out, and a state function given any other
   pointer refuses it before reading through it.
*/
#define _GNU_SOURCE
#ifdef _WIN32
#define WIN32_LEAN_AND_MEAN
#include <windows.h>
#else
#include <dirent.h>
#include <dlfcn.h>
#include <fcntl.h>
#include <link.h>
#include <pthread.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>
#endif
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <wchar.h>

#include "fmi2Functions.h"

/* pythonfmu's library beside this one: <model>INNER_SUFFIX for <model>.so on Linux,
   <model>INNER_SUFFIX_WIN64 for <model>.dll on Windows. */
#define INNER_SUFFIX "_pythonfmu.so"
#define INNER_SUFFIX_WIN64 "_pythonfmu.dll"

/* -- platform layer: loading libraries, this library's own path, locks --------------------
   Everything else in this file is the same C on Linux and Windows. */
#ifdef _WIN32
#define EXPORT __declspec(dllexport)
#define INNER INNER_SUFFIX_WIN64
#define LIBRARY_EXTENSION ".dll"

static void *library_symbol(void *lib, const char *name)
{
    FARPROC f = GetProcAddress((HMODULE)lib, name);
    void *p;
    memcpy(&p, &f, sizeof p); /* a data symbol (e.g. Py_IgnoreEnvironmentFlag) or a function */
    return p;
}

static int is_separator(char c) { return c == '\\' || c == '/'; }

/* UTF-8 text as UTF-16 (malloc'd), NULL if it is not UTF-8 or memory is short. */
static wchar_t *wide(const char *text)
{
    int n = MultiByteToWideChar(CP_UTF8, MB_ERR_INVALID_CHARS, text, -1, NULL, 0);
    wchar_t *w = n > 0 ? malloc((size_t)n * sizeof *w) : NULL;
    if (w && !MultiByteToWideChar(CP_UTF8, MB_ERR_INVALID_CHARS, text, -1, w, n)) {
        free(w);
        w = NULL;
    }
    return w;
}

/* UTF-16 text as UTF-8 (malloc'd), NULL if memory is short. */
static char *narrow(const wchar_t *text)
{
    int n = WideCharToMultiByte(CP_UTF8, 0, text, -1, NULL, 0, NULL, NULL);
    char *u = n > 0 ? malloc((size_t)n) : NULL;
    if (u && !WideCharToMultiByte(CP_UTF8, 0, text, -1, u, n, NULL, NULL)) {
        free(u);
        u = NULL;
    }
    return u;
}

/* The system's reason for the last failed call (GetLastError) in why. */
static void last_error(char *why, size_t size)
{
    DWORD code = GetLastError();
    char text[512] = "";
    FormatMessageA(FORMAT_MESSAGE_FROM_SYSTEM | FORMAT_MESSAGE_IGNORE_INSERTS, NULL, code, 0, text,
                   sizeof text, NULL);
    text[strcspn(text, "\r\n")] = '\0';
    snprintf(why, size, "Windows error %lu%s%s", (unsigned long)code, text[0] ? ": " : "", text);
}

/* The full path of a loaded module (malloc'd UTF-16), NULL if it cannot be had. */
static wchar_t *module_wpath(HMODULE module)
{
    for (DWORD cap = MAX_PATH; cap <= 65536; cap *= 2) {
        wchar_t *buf = malloc(cap * sizeof *buf);
        if (!buf)
            return NULL;
        DWORD n = GetModuleFileNameW(module, buf, cap);
        if (n > 0 && n < cap)
            return buf;
        free(buf);
        if (n == 0)
            return NULL;
    }
    return NULL;
}

/* The same as UTF-8 (malloc'd). */
static char *module_path(HMODULE module)
{
    wchar_t *w = module_wpath(module);
    char *u = w ? narrow(w) : NULL;
    free(w);
    return u;
}

/* The module containing ``address`` (its reference count unchanged), NULL if none. */
static HMODULE module_of(const void *address)
{
    HMODULE m = NULL;
    if (!GetModuleHandleExW(GET_MODULE_HANDLE_EX_FLAG_FROM_ADDRESS | GET_MODULE_HANDLE_EX_FLAG_UNCHANGED_REFCOUNT,
                            (LPCWSTR)address, &m))
        return NULL;
    return m;
}

/* The library at the full path ``path`` (UTF-8), its own imports looked for in its folder
   first (LOAD_WITH_ALTERED_SEARCH_PATH); NULL with the reason in why. */
static void *load_full_path(const char *path, char *why, size_t size)
{
    wchar_t *w = wide(path);
    HMODULE lib = w ? LoadLibraryExW(w, NULL, LOAD_WITH_ALTERED_SEARCH_PATH) : NULL;
    if (!lib) {
        char reason[600];
        if (w)
            last_error(reason, sizeof reason);
        else
            strcpy(reason, "the path is not UTF-8 text");
        snprintf(why, size, "cannot load %s: %s", path, reason);
    }
    free(w);
    return lib;
}

/* This library's own path (malloc'd UTF-8), NULL if it cannot be had. */
static char *own_path(void)
{
    HMODULE self = module_of((const void *)&own_path);
    return self ? module_path(self) : NULL;
}

/* pythonfmu's library, never unloaded: FreeLibrary is not allowed while Windows unloads this
   one (DllMain and the C runtime's destructors run under the loader lock), and pythonfmu's
   static destructors must not run while Python may still call into its objects. */
static void *open_inner(const char *path, char *why, size_t size) { return load_full_path(path, why, size); }

typedef SRWLOCK Lock;
#define LOCK_INITIALIZER SRWLOCK_INIT
static void lock(Lock *l) { AcquireSRWLockExclusive(l); }
static void unlock(Lock *l) { ReleaseSRWLockExclusive(l); }

static INIT_ONCE inner_once = INIT_ONCE_STATIC_INIT;
static void load_inner(void);
static BOOL CALLBACK load_inner_once(PINIT_ONCE once, PVOID parameter, PVOID *context)
{
    (void)once, (void)parameter, (void)context;
    load_inner();
    return TRUE;
}
static void run_load_inner_once(void) { InitOnceExecuteOnce(&inner_once, load_inner_once, NULL, NULL); }
#else
#define EXPORT __attribute__((visibility("default")))
#define INNER INNER_SUFFIX
#define LIBRARY_EXTENSION ".so"

static void *library_symbol(void *lib, const char *name) { return dlsym(lib, name); }

static int is_separator(char c) { return c == '/'; }

/* This library's own path as the dynamic loader has it (malloc'd; maybe relative). */
static char *own_path(void)
{
    Dl_info info;
    if (!dladdr((void *)&own_path, &info) || !info.dli_fname)
        return NULL;
    return strdup(info.dli_fname);
}

static void *open_inner(const char *path, char *why, size_t size)
{
    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib)
        snprintf(why, size, "%s", dlerror());
    return lib;
}

typedef pthread_mutex_t Lock;
#define LOCK_INITIALIZER PTHREAD_MUTEX_INITIALIZER
static void lock(Lock *l) { pthread_mutex_lock(l); }
static void unlock(Lock *l) { pthread_mutex_unlock(l); }

static pthread_once_t inner_once = PTHREAD_ONCE_INIT;
static void load_inner(void);
static void run_load_inner_once(void) { pthread_once(&inner_once, load_inner); }
#endif

/* The last path separator in path, NULL if none. */
static char *last_separator(char *path)
{
    char *last = NULL;
    for (char *p = path; *p; p++)
        if (is_separator(*p))
            last = p;
    return last;
}

/* Environment variable naming the CPython shared library to use. */
#define PYTHON_ENV "WALLMO_PYTHON_LIBRARY"
/* The build's Python shared library, relative to the FMU's root folder. */
#define RECORDED_PYTHON "resources/wallmo_python_library.txt"
/* CPython 3 minor versions tried by name (the slaves need 3.10; pythonfmu's library uses
   the stable ABI, so later versions work too). */
#define PYTHON_MINOR_MIN 10
#define PYTHON_MINOR_MAX 20

/* pythonfmu's entry points, resolved once from <model>_pythonfmu.so (.dll). */
static struct {
    void *lib;
    char model[256]; /* the model identifier: this library's file name without .so (.dll) */
    char error[4096];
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
    void (*finalizePythonInterpreter)(void); /* optional, see instantiate_inner */
} inner;

/* -- finding and starting CPython ------------------------------------------ */

typedef int PyIsInitializedTYPE(void);
typedef void PyInitializeExTYPE(int);
typedef void *PyEvalSaveThreadTYPE(void);
typedef const char *PyGetVersionTYPE(void);
typedef void PySetProgramNameTYPE(const wchar_t *);
typedef wchar_t *PyDecodeLocaleTYPE(const char *, size_t *);

/* Which Python the instances run in, for the log (set by load_inner). */
static char python_note[1200];


/* The version of the CPython in lib ("3.12.1"), its minor number in *minor; NULL if lib is no
   CPython shared library with the functions used here. */
static const char *python_version(void *lib, int *minor, char *text, size_t size)
{
    PyGetVersionTYPE *version = (PyGetVersionTYPE *)library_symbol(lib, "Py_GetVersion");
    int major = 0;
    *minor = 0;
    if (!version || !library_symbol(lib, "Py_IsInitialized") || !library_symbol(lib, "Py_InitializeEx") ||
        !library_symbol(lib, "PyEval_SaveThread"))
        return NULL;
    snprintf(text, size, "%s", version());
    text[strcspn(text, " ")] = '\0';
    if (sscanf(text, "%d.%d", &major, minor) != 2 || major != 3)
        *minor = -1;
    return text;
}

#ifdef _WIN32
/* -- finding and starting CPython on Windows ----------------------------------------------
   pythonfmu's DLL imports python3.dll (CPython's stable-ABI forwarder, which forwards to
   python3XY.dll), so Windows resolves that import when the DLL loads.  The CPython is chosen
   first and python3.dll is then made to be its own (pair_python3): a module already loaded
   under a name satisfies every later import of that name, whatever folder it came from.

     1. a host that already has an interpreter (python.exe running fmpy, any embedding
        program, or another WallMo FMU loaded earlier): its python3XY.dll (or python3.dll) is
        loaded in the process, and that one is used;
     2. else the CPython DLL that WALLMO_PYTHON_LIBRARY names by its full path (python3XY.dll
        of an installed CPython or of the Windows embeddable package), and only that one;
     3. else the CPython runtime a portable FMU bundles, in the folder RUNTIME_FOLDER_WIN64
        beside this DLL (binaries\win64\python: python3XY.dll, python3.dll, its cut-down
        standard library, python3XY._pth; see wallmo.system.fmu_build.runtime_windows),
        loaded by its full path.

   Whichever is used, Microsoft's C++ runtime DLLs that pythonfmu's DLL imports (msvcp140.dll,
   vcruntime140*.dll), which a bare Windows lacks, are loaded first from that folder when the
   FMU bundles them and the process has none of that name yet.

   A CPython the front end starts ignores the host's PYTHONHOME, PYTHONPATH and user site
   folder (another Python's settings would break it) and has its home in its own folder; the
   bundled one's python3XY._pth also fixes its sys.path to its own zip and folder. */

/* The bundled runtime's folder beside this DLL (RUNTIME_FOLDER_WIN64 in wallmo.system.fmi_status). */
#define RUNTIME_FOLDER_WIN64 "python"
/* Microsoft's C++ runtime, which pythonfmu's DLL imports, in the order they import each other. */
static const char *const RUNTIME_SUPPORT[] = {"vcruntime140.dll", "vcruntime140_1.dll", "msvcp140.dll"};

/* The CPython DLL loaded in this process, NULL if none. */
static void *loaded_python(void)
{
    char name[32];
    for (int minor = PYTHON_MINOR_MAX; minor >= PYTHON_MINOR_MIN; minor--) {
        snprintf(name, sizeof name, "python3%d.dll", minor);
        HMODULE lib = GetModuleHandleA(name);
        char version[64];
        int found;
        if (lib && python_version(lib, &found, version, sizeof version))
            return lib;
    }
    /* only python3.dll by that name (e.g. a debug or renamed build): the module it forwards to */
    HMODULE forwarder = GetModuleHandleA("python3.dll");
    void *f = forwarder ? library_symbol(forwarder, "Py_IsInitialized") : NULL;
    return f ? module_of(f) : NULL;
}

/* Whether path is a full Windows path (C:\... or \\server\...). */
static int full_path(const char *path)
{
    return (((path[0] | 0x20) >= 'a' && (path[0] | 0x20) <= 'z' && path[1] == ':' && is_separator(path[2]))
            || (is_separator(path[0]) && is_separator(path[1])));
}

/* The CPython 3.PYTHON_MINOR_MIN+ DLL at the full path ``path`` (never unloaded once accepted);
   NULL with the reason in why. */
static void *open_python(const char *path, char *why, size_t size)
{
    if (!full_path(path)) {
        snprintf(why, size, "%s is not a full path (such as C:\\Python312\\python312.dll)", path);
        return NULL;
    }
    void *lib = load_full_path(path, why, size);
    if (!lib)
        return NULL;
    char version[64];
    int minor;
    if (!python_version(lib, &minor, version, sizeof version)) {
        snprintf(why, size, "%s is not a CPython DLL", path);
        FreeLibrary((HMODULE)lib);
        return NULL;
    }
    if (minor < PYTHON_MINOR_MIN) {
        snprintf(why, size, "%s is CPython %s, older than 3.%d", path, version, PYTHON_MINOR_MIN);
        FreeLibrary((HMODULE)lib);
        return NULL;
    }
    return lib;
}

/* The value of the environment variable ``name`` (malloc'd UTF-8), NULL if unset or empty. */
static char *environment(const wchar_t *name)
{
    DWORD n = GetEnvironmentVariableW(name, NULL, 0);
    if (n <= 1)
        return NULL;
    wchar_t *w = malloc(n * sizeof *w);
    char *u = NULL;
    if (w && GetEnvironmentVariableW(name, w, n) == n - 1)
        u = narrow(w);
    free(w);
    return u;
}

/* The bundled runtime's folder, root\binaries\win64\RUNTIME_FOLDER_WIN64\ (malloc'd, with the
   separator at the end), NULL if memory is short. */
static char *runtime_folder(const char *root)
{
    static const char tail[] = "\\binaries\\win64\\" RUNTIME_FOLDER_WIN64 "\\";
    char *folder = malloc(strlen(root) + sizeof tail);
    if (folder) {
        strcpy(folder, root);
        strcat(folder, tail);
    }
    return folder;
}

/* Whether the file ``path`` (UTF-8) exists. */
static int file_exists(const char *path)
{
    wchar_t *w = wide(path);
    DWORD attributes = w ? GetFileAttributesW(w) : INVALID_FILE_ATTRIBUTES;
    free(w);
    return attributes != INVALID_FILE_ATTRIBUTES && !(attributes & FILE_ATTRIBUTE_DIRECTORY);
}

/* The C++ runtime DLLs of RUNTIME_SUPPORT from the bundled runtime's ``folder``, each unless the
   process has one of that name already (then that one serves pythonfmu's DLL) or the FMU does
   not bundle it: 0, else -1 with the reason in error. */
static int load_runtime_support(const char *folder, char *error, size_t size)
{
    for (size_t i = 0; i < sizeof RUNTIME_SUPPORT / sizeof RUNTIME_SUPPORT[0]; i++) {
        char path[4096], why[1200];
        snprintf(path, sizeof path, "%s%s", folder, RUNTIME_SUPPORT[i]);
        if (GetModuleHandleA(RUNTIME_SUPPORT[i]) || !file_exists(path))
            continue;
        if (!load_full_path(path, why, sizeof why)) {
            snprintf(error, size, "cannot load the C++ runtime the FMU bundles: %s", why);
            return -1;
        }
    }
    return 0;
}

/* The bundled CPython DLL in ``folder`` (python3XY.dll, XY from PYTHON_MINOR_MAX down), NULL if
   there is none (*why empty) or it cannot be loaded (the reason in why). */
static void *bundled_python(const char *folder, char *why, size_t size)
{
    why[0] = '\0';
    for (int minor = PYTHON_MINOR_MAX; minor >= PYTHON_MINOR_MIN; minor--) {
        char path[4096];
        snprintf(path, sizeof path, "%spython3%d.dll", folder, minor);
        if (file_exists(path))
            return open_python(path, why, size);
    }
    return NULL;
}

static int find_python(const char *root, void **python, char *error, size_t size)
{
    char why[1200];
    char *folder = runtime_folder(root);
    if (!folder) {
        snprintf(error, size, "out of memory");
        return -1;
    }
    if (load_runtime_support(folder, error, size) != 0) {
        free(folder);
        return -1;
    }
    if ((*python = loaded_python()) != NULL) {
        free(folder);
        return 0;
    }
    char *chosen = environment(L"" PYTHON_ENV);
    if (chosen) {
        free(folder);
        *python = open_python(chosen, why, sizeof why);
        free(chosen);
        if (!*python)
            snprintf(error, size,
                     "cannot use the CPython DLL that " PYTHON_ENV " names: %s. Set " PYTHON_ENV " to the "
                     "full path of a CPython 3.%d or newer DLL (python3XY.dll, e.g. of the Windows "
                     "embeddable package), or unset it in a host that has a Python interpreter",
                     why, PYTHON_MINOR_MIN);
        return *python ? 0 : -1;
    }
    *python = bundled_python(folder, why, sizeof why);
    if (!*python && why[0])
        snprintf(error, size, "cannot start the CPython runtime the FMU bundles in %s: %s. Set " PYTHON_ENV
                 " to the full path of another CPython 3.%d or newer DLL", folder, why, PYTHON_MINOR_MIN);
    else if (!*python)
        snprintf(error, size,
                 "found no CPython 3.%d or newer DLL, which it needs: the host has no Python interpreter "
                 "(no python3XY.dll is loaded), " PYTHON_ENV " is not set and the FMU bundles no CPython "
                 "runtime (%s has no python3XY.dll). Set " PYTHON_ENV " to the full "
                 "path of a CPython 3.%d or newer DLL (e.g. " PYTHON_ENV "=C:\\Python312\\python312.dll, or "
                 "python312.dll of the Windows embeddable package)",
                 PYTHON_MINOR_MIN, folder, PYTHON_MINOR_MIN);
    free(folder);
    return *python ? 0 : -1;
}

/* Make the process's python3.dll the one beside ``python`` (loaded by its full path unless a
   python3.dll is loaded already, which must then forward to ``python``): 0, else -1 with the
   reason in error. */
static int pair_python3(void *python, char *error, size_t size)
{
    void *ours = library_symbol(python, "Py_IsInitialized");
    char *path = module_path((HMODULE)python);
    HMODULE forwarder = GetModuleHandleA("python3.dll");
    int status = 0;
    if (!path) {
        snprintf(error, size, "cannot find the path of the CPython DLL");
        return -1;
    }
    if (!forwarder) {
        char *beside = malloc(strlen(path) + sizeof "python3.dll");
        char why[1200];
        if (!beside) {
            free(path);
            snprintf(error, size, "out of memory");
            return -1;
        }
        strcpy(beside, path);
        char *slash = last_separator(beside);
        strcpy(slash ? slash + 1 : beside, "python3.dll");
        forwarder = (HMODULE)load_full_path(beside, why, sizeof why);
        if (!forwarder)
            snprintf(error, size, "pythonfmu's DLL needs python3.dll beside the CPython DLL %s: %s", path, why);
        free(beside);
        status = forwarder ? 0 : -1;
    }
    if (forwarder && library_symbol(forwarder, "Py_IsInitialized") != ours) {
        char *other = module_path(forwarder);
        snprintf(error, size, "the python3.dll loaded in this process (%s) belongs to another CPython than %s",
                 other ? other : "?", path);
        free(other);
        status = -1;
    }
    free(path);
    return status;
}

typedef void PySetPythonHomeTYPE(const wchar_t *);

static int start_python(void *python, char *error, size_t size)
{
    PyIsInitializedTYPE *is_initialized = (PyIsInitializedTYPE *)library_symbol(python, "Py_IsInitialized");
    PyInitializeExTYPE *initialize = (PyInitializeExTYPE *)library_symbol(python, "Py_InitializeEx");
    PyEvalSaveThreadTYPE *save_thread = (PyEvalSaveThreadTYPE *)library_symbol(python, "PyEval_SaveThread");
    PySetPythonHomeTYPE *set_home = (PySetPythonHomeTYPE *)library_symbol(python, "Py_SetPythonHome");
    char version[64] = "3";
    int minor;
    python_version(python, &minor, version, sizeof version);
    char *path = module_path((HMODULE)python);
    const char *shown = path ? path : "?";
    int status = 0;
    if (!is_initialized || !initialize || !save_thread) {
        snprintf(error, size, "%s is not a usable CPython DLL", shown);
        status = -1;
    } else if (pair_python3(python, error, size) != 0) {
        status = -1;
    } else if (is_initialized()) {
        snprintf(python_note, sizeof python_note, "running in the CPython %s already started in this "
                 "process (%s)", version, shown);
    } else {
        /* The FMUs of one process may start at once from several threads, each with its own
           copy of this library: a mutex named after the process lets one of them start Python. */
        char name[64];
        snprintf(name, sizeof name, "Local\\wallmo-python-start-%lu", (unsigned long)GetCurrentProcessId());
        HANDLE mutex = CreateMutexA(NULL, FALSE, name);
        if (mutex)
            WaitForSingleObject(mutex, INFINITE);
        if (is_initialized()) {
            snprintf(python_note, sizeof python_note, "running in the CPython %s another FMU started in "
                     "this process (%s)", version, shown);
        } else {
            /* CPython's legacy configuration reads these globals in Py_InitializeEx: no
               PYTHON* variables, no user site folder, the home in the DLL's own folder (where the
               embeddable package and an installed CPython keep the standard library). */
            int *ignore_environment = (int *)library_symbol(python, "Py_IgnoreEnvironmentFlag");
            int *no_user_site = (int *)library_symbol(python, "Py_NoUserSiteDirectory");
            if (ignore_environment)
                *ignore_environment = 1;
            if (no_user_site)
                *no_user_site = 1;
            wchar_t *home = module_wpath((HMODULE)python); /* must live as long as Python */
            wchar_t *slash = home ? wcsrchr(home, L'\\') : NULL;
            if (slash && set_home) {
                *slash = L'\0';
                set_home(home);
            }
            initialize(0); /* 0: no signal handlers in the host */
            save_thread(); /* release the GIL: pythonfmu takes it in every call, in any thread */
            snprintf(python_note, sizeof python_note, "started CPython %s (%s)", version, shown);
        }
        if (mutex) {
            ReleaseMutex(mutex);
            CloseHandle(mutex);
        }
    }
    free(path);
    return status;
}
#else
/* printf-style text appended to buf (truncated, never overflowing). */
static void append(char *buf, size_t size, const char *format, ...)
{
    size_t n = strlen(buf);
    if (n + 1 >= size)
        return;
    va_list ap;
    va_start(ap, format);
    vsnprintf(buf + n, size - n, format, ap);
    va_end(ap);
}

/* lib of a CPython 3.PYTHON_MINOR_MIN+ shared library at path (a file or a name the dynamic
   loader resolves), loaded RTLD_GLOBAL | RTLD_NODELETE; NULL with the reason in why. It is
   checked while loaded RTLD_LOCAL, so a rejected library leaves no symbols behind. */
static void *open_python(const char *path, char *why, size_t size)
{
    void *probe = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!probe) {
        snprintf(why, size, "%s", dlerror());
        return NULL;
    }
    char version[64];
    int minor;
    if (!python_version(probe, &minor, version, sizeof version)) {
        snprintf(why, size, "%s is not a CPython shared library", path);
        dlclose(probe);
        return NULL;
    }
    if (minor < PYTHON_MINOR_MIN) {
        snprintf(why, size, "%s is CPython %s, older than 3.%d", path, version, PYTHON_MINOR_MIN);
        dlclose(probe);
        return NULL;
    }
    void *lib = dlopen(path, RTLD_NOW | RTLD_GLOBAL | RTLD_NODELETE);
    if (!lib)
        snprintf(why, size, "%s", dlerror());
    dlclose(probe);
    return lib;
}

/* root + "/" + rel (malloc'd), NULL if out of memory. */
static char *joined(const char *root, const char *rel)
{
    size_t n = strlen(root), m = strlen(rel);
    char *path = malloc(n + m + 2);
    if (path) {
        memcpy(path, root, n);
        path[n] = '/';
        memcpy(path + n + 1, rel, m + 1);
    }
    return path;
}

/* The recorded path of the Python shared library that built the FMU (malloc'd), NULL if
   none is recorded.  root: the FMU's unzipped folder. */
static char *recorded_python(const char *root)
{
    char *file = joined(root, RECORDED_PYTHON);
    if (!file)
        return NULL;
    FILE *f = fopen(file, "r");
    free(file);
    if (!f)
        return NULL;
    char line[4096];
    char *path = NULL;
    if (fgets(line, sizeof line, f)) {
        line[strcspn(line, "\r\n")] = '\0';
        if (line[0])
            path = strdup(line);
    }
    fclose(f);
    return path;
}

/* A portable FMU's own CPython (see "the bundled runtime" below): LINUX_RUNTIME, relative to
   the FMU's root folder, holds libpython3.N.so.1.0, the standard library as python3N.zip,
   lib-dynload/ (its extension modules) and deps/ (libraries besides glibc that these and
   pythonfmu's library need: libstdc++, libgcc_s, zlib). */
#define LINUX_RUNTIME "binaries/linux64/runtime"

/* The runtime folder whose interpreter find_python chose (malloc'd; NULL: not the bundled one):
   start_python then starts that interpreter isolated from the host's environment. */
static char *bundled_home;

/* The path of the bundled libpython3.N.so.1.0 in home (malloc'd), NULL if there is none. */
static char *bundled_library(const char *home)
{
    DIR *dir = opendir(home);
    if (!dir)
        return NULL;
    char *found = NULL;
    for (struct dirent *e; !found && (e = readdir(dir));)
        if (strncmp(e->d_name, "libpython3.", 11) == 0 && strstr(e->d_name, ".so"))
            found = joined(home, e->d_name);
    closedir(dir);
    return found;
}

/* Each library of home/deps whose name the dynamic loader cannot resolve on this system is
   loaded from there (RTLD_LOCAL: it only has to be known by its name when pythonfmu's library
   or an extension module needs it).  The system's own copy wins where there is one: it is
   made for this system's glibc, and a library a host has loaded already cannot be loaded
   twice.  A few passes, as a library may need another one of deps. */
static void load_bundled_deps(const char *home)
{
    char *folder = joined(home, "deps");
    for (int pass = 0; folder && pass < 3; pass++) {
        DIR *dir = opendir(folder);
        if (!dir)
            break;
        for (struct dirent *e; (e = readdir(dir));) {
            if (e->d_name[0] == '.' || dlopen(e->d_name, RTLD_NOW | RTLD_LOCAL))
                continue;
            char *path = joined(folder, e->d_name);
            if (path)
                dlopen(path, RTLD_NOW | RTLD_LOCAL); /* kept loaded, as the system's copy */
            free(path);
        }
        closedir(dir);
    }
    free(folder);
}

/* A host's own libpython that it loaded privately (dlopen RTLD_LOCAL: invisible to
   RTLD_DEFAULT), found among the process's loaded objects: its path, if any. */
struct private_search {
    char path[1024];
};

static int find_private_python(struct dl_phdr_info *info, size_t size, void *data)
{
    (void)size;
    const char *name = info->dlpi_name, *slash = name ? strrchr(name, '/') : NULL;
    const char *base = slash ? slash + 1 : name;
    if (!base || strncmp(base, "libpython", 9) != 0)
        return 0;
    snprintf(((struct private_search *)data)->path, sizeof ((struct private_search *)data)->path, "%s", name);
    return 1;
}

/* One lock for the whole process around finding and starting Python: each FMU has its own copy
   of this library (and a portable one its own copy of CPython), so a static mutex is not
   shared; a flock on the process's own /proc/self/stat is (flock locks conflict between open
   files, even in one process, and each process has its own such file, so other processes never
   wait).  -1 if it cannot be had (no /proc): start_python then locks the Python library's file,
   as before there were bundled runtimes. */
static int process_lock = -1;

static void lock_process(void)
{
    process_lock = open("/proc/self/stat", O_RDONLY | O_CLOEXEC);
    if (process_lock >= 0 && flock(process_lock, LOCK_EX) != 0) {
        close(process_lock);
        process_lock = -1;
    }
}

static void unlock_process(void)
{
    if (process_lock >= 0)
        close(process_lock); /* releases the lock */
    process_lock = -1;
}

/* A handle to CPython's symbols in *python (RTLD_DEFAULT if the process has them already),
   found in the documented order: 0, else -1 with one message for the host's logger in error.
   Takes the process lock, which start_python releases (and this on failure). */
static int find_python_locked(const char *root, void **python, char *error, size_t size);

static int find_python(const char *root, void **python, char *error, size_t size)
{
    lock_process();
    int found = find_python_locked(root, python, error, size);
    if (found != 0)
        unlock_process();
    return found;
}

static int find_python_locked(const char *root, void **python, char *error, size_t size)
{
    char why[1200];
    *python = RTLD_DEFAULT; /* NULL in glibc */
    free(bundled_home);
    bundled_home = joined(root, LINUX_RUNTIME);
    struct stat st;
    if (bundled_home && stat(bundled_home, &st) == 0 && S_ISDIR(st.st_mode)) {
        load_bundled_deps(bundled_home);
    } else {
        free(bundled_home);
        bundled_home = NULL;
    }
    char *home = bundled_home;
    bundled_home = NULL; /* set again below if the bundled interpreter is the one chosen */
    if (dlsym(RTLD_DEFAULT, "Py_IsInitialized")) {
        free(home);
        return 0;
    }
    /* A libpython the host loaded privately: a second CPython beside it would share the
       process's global symbol scope with its extension modules, so it is made global and
       used (it is the host's interpreter), or refused. */
    struct private_search private = {""};
    dl_iterate_phdr(find_private_python, &private);
    if (private.path[0]) {
        free(home);
        void *lib = dlopen(private.path, RTLD_NOW | RTLD_NOLOAD | RTLD_GLOBAL | RTLD_NODELETE);
        char version[64] = "?";
        int minor = 0;
        if (lib && python_version(lib, &minor, version, sizeof version) && minor >= PYTHON_MINOR_MIN) {
            *python = lib;
            return 0;
        }
        snprintf(error, size,
                 "this process has loaded %s privately (not RTLD_GLOBAL), %s; the FMU cannot start a "
                 "second CPython beside it (both would share the process's symbols and crash). Load a "
                 "CPython 3.%d or newer RTLD_GLOBAL in the host before the FMU, or run the FMU in a "
                 "process of its own",
                 private.path, lib ? (minor > 0 ? "a CPython older than 3.10" : "which is no usable CPython")
                                   : "which cannot be made global",
                 PYTHON_MINOR_MIN);
        return -1;
    }
    const char *chosen = getenv(PYTHON_ENV);
    if (chosen && chosen[0]) {
        free(home);
        void *lib = *python = open_python(chosen, why, sizeof why);
        if (!lib)
            snprintf(error, size,
                     "cannot use the CPython shared library that " PYTHON_ENV " names: %s. Set " PYTHON_ENV
                     " to the path of a CPython 3.%d or newer shared library (libpython3.N.so.1.0), or unset "
                     "it to let the FMU look for one (its own, the Python that built it, then "
                     "libpython3.N.so.1.0 and libpython3.so on the dynamic loader's path)",
                     why, PYTHON_MINOR_MIN);
        return lib ? 0 : -1;
    }
    snprintf(error, size,
             "found no CPython 3.%d or newer shared library (libpython3.N.so.1.0), which it needs: the "
             "host has no Python interpreter; " PYTHON_ENV " is not set; ",
             PYTHON_MINOR_MIN);
    if (home) {
        char *library = bundled_library(home);
        void *lib = library ? open_python(library, why, sizeof why) : NULL;
        free(library);
        if (lib) {
            *python = lib;
            bundled_home = home;
            return 0;
        }
        append(error, size, "the FMU's own CPython in %s cannot be used (%s); ", home,
               library ? why : "there is no libpython3.N.so in it");
        free(home);
    } else {
        append(error, size, "the FMU carries no CPython of its own (no %s/%s); ", root, LINUX_RUNTIME);
    }
    char *recorded = recorded_python(root);
    if (recorded) {
        void *lib = *python = open_python(recorded, why, sizeof why);
        free(recorded);
        if (lib)
            return 0;
        append(error, size, "the Python that built the FMU cannot be used (%s); ", why);
    } else {
        append(error, size, "the FMU records no Python of its own (no %s/%s); ", root, RECORDED_PYTHON);
    }
    char rejected[2400] = "";
    char name[64];
    for (int minor = PYTHON_MINOR_MAX; minor >= PYTHON_MINOR_MIN - 1; minor--) {
        if (minor >= PYTHON_MINOR_MIN)
            snprintf(name, sizeof name, "libpython3.%d.so.1.0", minor);
        else
            strcpy(name, "libpython3.so");
        void *lib = *python = open_python(name, why, sizeof why);
        if (lib)
            return 0;
        if (!strstr(why, "No such file")) /* found, but unusable: say why */
            append(rejected, sizeof rejected, " (%s)", why);
    }
    append(error, size,
           "the dynamic loader finds none of libpython3.%d.so.1.0 down to libpython3.%d.so.1.0 and "
           "libpython3.so%s. Install CPython 3.%d or newer with its shared library (e.g. `apt-get "
           "install libpython3.11` on Debian or Ubuntu), or set " PYTHON_ENV " to the path of one "
           "(e.g. " PYTHON_ENV "=/usr/lib/x86_64-linux-gnu/libpython3.11.so.1.0)",
           PYTHON_MINOR_MAX, PYTHON_MINOR_MIN, rejected, PYTHON_MINOR_MIN);
    return -1;
}

typedef void PySetPathTYPE(const wchar_t *);

/* The bundled runtime in home started isolated from the host: its standard library and
   extension modules only (Py_SetPath), its own home (Py_SetPythonHome), and the legacy
   configuration flags so that PYTHONHOME, PYTHONPATH and the other PYTHON* variables are
   ignored and neither site nor the user's site-packages are imported.  These pre-3.12
   functions suffice: the bundled version is the build's, 3.10 to 3.12.  -1 with the reason in
   error if one is missing. */
static int isolate_bundled(void *python, const char *home, int minor, char *error, size_t size)
{
    static const char *flags[] = {"Py_IgnoreEnvironmentFlag", "Py_NoUserSiteDirectory", "Py_NoSiteFlag"};
    PyDecodeLocaleTYPE *decode_locale = (PyDecodeLocaleTYPE *)dlsym(python, "Py_DecodeLocale");
    PySetPathTYPE *set_home = (PySetPathTYPE *)dlsym(python, "Py_SetPythonHome");
    PySetPathTYPE *set_path = (PySetPathTYPE *)dlsym(python, "Py_SetPath");
    if (!decode_locale || !set_home || !set_path) {
        snprintf(error, size, "the FMU's own CPython in %s lacks Py_SetPythonHome or Py_SetPath", home);
        return -1;
    }
    for (size_t i = 0; i < sizeof flags / sizeof flags[0]; i++) {
        int *flag = (int *)dlsym(python, flags[i]);
        if (!flag) {
            snprintf(error, size, "the FMU's own CPython in %s lacks %s", home, flags[i]);
            return -1;
        }
        *flag = 1;
    }
    size_t n = strlen(home);
    char *path = malloc(2 * n + 64);
    if (!path) {
        snprintf(error, size, "out of memory");
        return -1;
    }
    snprintf(path, 2 * n + 64, "%s/python3%d.zip:%s/lib-dynload", home, minor, home);
    wchar_t *whome = decode_locale(home, NULL), *wpath = decode_locale(path, NULL); /* live as long as Python */
    free(path);
    if (!whome || !wpath) {
        snprintf(error, size, "cannot decode the path %s", home);
        return -1;
    }
    set_home(whome);
    set_path(wpath);
    return 0;
}

/* Start the interpreter in python (a find_python handle) unless it runs already, and leave
   the GIL released; releases find_python's process lock.  0 on success, else -1 with the
   reason in error. */
static int start_python_locked(void *python, char *error, size_t size);

static int start_python(void *python, char *error, size_t size)
{
    int started = start_python_locked(python, error, size);
    unlock_process();
    return started;
}

static int start_python_locked(void *python, char *error, size_t size)
{
    PyIsInitializedTYPE *is_initialized = (PyIsInitializedTYPE *)dlsym(python, "Py_IsInitialized");
    PyInitializeExTYPE *initialize = (PyInitializeExTYPE *)dlsym(python, "Py_InitializeEx");
    PyEvalSaveThreadTYPE *save_thread = (PyEvalSaveThreadTYPE *)dlsym(python, "PyEval_SaveThread");
    PySetProgramNameTYPE *set_program_name = (PySetProgramNameTYPE *)dlsym(python, "Py_SetProgramName");
    PyDecodeLocaleTYPE *decode_locale = (PyDecodeLocaleTYPE *)dlsym(python, "Py_DecodeLocale");
    char version[64] = "3";
    int minor;
    python_version(python, &minor, version, sizeof version);
    Dl_info where;
    const char *path = dladdr((void *)is_initialized, &where) && where.dli_fname ? where.dli_fname : "?";
    if (!is_initialized || !initialize || !save_thread) {
        snprintf(error, size, "%s is not a usable CPython shared library", path);
        return -1;
    }
    if (is_initialized()) {
        snprintf(python_note, sizeof python_note, "running in the CPython %s already started in this "
                 "process (%s)", version, path);
        return 0;
    }
    /* Without the process lock: a lock on the Python library's file lets one of the FMUs
       that share it start Python. */
    int lock = process_lock >= 0 ? -1 : open(path, O_RDONLY | O_CLOEXEC);
    if (lock >= 0)
        flock(lock, LOCK_EX);
    int status = 0;
    if (is_initialized()) {
        snprintf(python_note, sizeof python_note, "running in the CPython %s another FMU started in this "
                 "process (%s)", version, path);
    } else if (bundled_home && isolate_bundled(python, bundled_home, minor, error, size) != 0) {
        status = -1;
    } else {
        /* CPython finds its standard library from the program name; embedded, that is
           "python3" searched on PATH, whichever Python that is.  Name a program in the library's
           own folder instead: the search then starts there (PYTHONHOME still wins, except for
           the bundled runtime, whose home and path are set). */
        char *program = malloc(strlen(path) + sizeof "/python3");
        if (program && set_program_name && decode_locale) {
            strcpy(program, path);
            char *slash = strrchr(program, '/');
            strcpy(slash ? slash : program, slash ? "/python3" : "python3");
            wchar_t *wide = decode_locale(program, NULL); /* must live as long as Python */
            if (wide)
                set_program_name(wide);
        }
        free(program);
        initialize(0); /* 0: no signal handlers in the host */
        save_thread(); /* release the GIL: pythonfmu takes it in every call, in any thread */
        snprintf(python_note, sizeof python_note, "started CPython %s (%s)%s", version, path,
                 bundled_home ? ", the FMU's own, isolated from the environment" : "");
    }
    if (lock >= 0)
        close(lock); /* releases the lock */
    return status;
}

#endif

/* The FMU's root folder (malloc'd) from the path of this library,
   <root>/binaries/<platform>/<model>.so (.dll) (on Linux a relative path, as some hosts pass to
   dlopen, made absolute first). */
static char *fmu_root(const char *library)
{
#ifdef _WIN32
    char *root = strdup(library); /* GetModuleFileNameW gives the full path */
#else
    char *root = library[0] == '/' ? strdup(library) : realpath(library, NULL);
#endif
    if (!root)
        return NULL;
    for (int up = 0; up < 3; up++) {
        char *slash = last_separator(root);
        if (slash)
            *slash = '\0';
    }
    if (!root[0])
        strcpy(root, "/");
    return root;
}

static void load_inner(void)
{
    char *self = own_path();
    if (!self) {
        strcpy(inner.error, "cannot find the path of the WallMo FMI front end library");
        return;
    }
    const char *slash = last_separator(self);
    snprintf(inner.model, sizeof inner.model, "%s", slash ? slash + 1 : self);
    inner.model[strcspn(inner.model, ".")] = '\0';
    char *root = fmu_root(self);
    if (!root) {
        snprintf(inner.error, sizeof inner.error, "cannot find the FMU's folder from %s", self);
        free(self);
        return;
    }
    void *python;
    int found = find_python(root, &python, inner.error, sizeof inner.error);
    free(root);
    if (found != 0 || start_python(python, inner.error, sizeof inner.error) != 0) {
        free(self);
        return;
    }
    inner.error[0] = '\0';
    size_t n = strlen(self), ext = strlen(LIBRARY_EXTENSION);
    char *path = malloc(n + sizeof INNER);
    if (!path) {
        strcpy(inner.error, "out of memory");
        free(self);
        return;
    }
    memcpy(path, self, n + 1);
    free(self);
    if (n > ext && strcmp(path + n - ext, LIBRARY_EXTENSION) == 0)
        path[n - ext] = '\0';
    strcat(path, INNER);
    char why[2048];
    inner.lib = open_inner(path, why, sizeof why);
    if (!inner.lib) {
        snprintf(inner.error, sizeof inner.error, "cannot load pythonfmu's library: %s", why);
        free(path);
        return;
    }
    free(path);
#define F(name)                                                                             \
    if (!(inner.name = (name##TYPE *)library_symbol(inner.lib, #name))) {                    \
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
    inner.finalizePythonInterpreter = (void (*)(void))library_symbol(inner.lib, "finalizePythonInterpreter");
    inner.error[0] = '\0';
}

/* pythonfmu 0.7.0 keeps a global shared_ptr to its PyState (which owns Python only if
   pythonfmu started it, never here: start_python did) and releases it in an ELF destructor
   that runs after the C++ static destructors at process exit: a double free that corrupts the
   heap at exit (with glibc, whose "unique" C++ symbols keep its library loaded until then).
   Its exported finalizePythonInterpreter() empties that pointer; done right after each
   instantiation (the state is needed only while pythonfmu creates an instance), under a
   lock, as pythonfmu does not lock there. */
static Lock instantiate_lock = LOCK_INITIALIZER;

static fmi2Component instantiate_inner(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                                       fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                                       fmi2Boolean visible)
{
    lock(&instantiate_lock);
    fmi2Component c = inner.fmi2Instantiate(instanceName, fmuType, fmuGUID, fmuResourceLocation, functions,
                                            visible, fmi2True);
    if (inner.finalizePythonInterpreter)
        inner.finalizePythonInterpreter();
    unlock(&instantiate_lock);
    return c;
}

#ifndef _WIN32 /* on Windows pythonfmu's DLL stays loaded (see open_inner) */
__attribute__((destructor)) static void unload_inner(void)
{
    if (inner.lib)
        dlclose(inner.lib);
}
#endif

/* The instance's place in the FMI 2.0 co-simulation state diagram (one bit each, so that a
   function's allowed states are a mask).  pythonfmu never returns fmi2Pending and the slaves
   never fmi2Discard from fmi2DoStep (they report an error), so stepInProgress, stepFailed and
   stepCanceled do not occur. */
typedef enum {
    StateInstantiated = 1 << 0,
    StateInitializationMode = 1 << 1,
    StateStepMode = 1 << 2, /* the standard's stepComplete */
    StateTerminated = 1 << 3,
    StateError = 1 << 4,
    StateFatal = 1 << 5
} MachineState;

typedef struct {
    MachineState state;
    fmi2Real time;      /* the next communication point: the end of the last step */
    char *instanceName; /* for the front end's own messages */
} Machine;

/* One instance: pythonfmu's component and the master's logging choices. */
typedef struct {
    fmi2Component c;
    fmi2CallbackFunctions master;
    fmi2CallbackFunctions own; /* given to pythonfmu: must live as long as the instance */
    fmi2Boolean loggingOn;
    size_t nCategories;
    char **categories;
    int errorLogged; /* an error or fatal message during the current call */
    Machine m;       /* the FMI state machine (see its section below) */
    /* The FMU states this instance handed out and the master has not freed (Saved *, see
       "An FMU state as the master sees it"): a pointer the master passes is used only if it is
       one of them, so a wrong one (the state itself where its address is due, another
       instance's, a freed one) is refused before it is read. */
    void **live;
    size_t nLive, capLive;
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

/* text to the master's logger as the format string (masters such as fmpy do not format),
   every '%' doubled so that a formatting master prints it as it is. */
static void log_text(const fmi2CallbackFunctions *master, fmi2String instanceName, fmi2Status status,
                     fmi2String category, const char *text)
{
    if (!master || !master->logger)
        return;
    if (!text)
        text = "";
    if (!strchr(text, '%')) {
        master->logger(master->componentEnvironment, instanceName, status, category, text);
        return;
    }
    size_t n = strlen(text);
    char *escaped = malloc(2 * n + 1);
    if (!escaped)
        return;
    char *o = escaped;
    for (const char *m = text; *m; m++) {
        *o++ = *m;
        if (*m == '%')
            *o++ = '%';
    }
    *o = '\0';
    master->logger(master->componentEnvironment, instanceName, status, category, escaped);
    free(escaped);
}

/* pythonfmu passes the slave's text as the format string, without arguments. */
static void log_from_slave(fmi2ComponentEnvironment env, fmi2String instanceName, fmi2Status status,
                           fmi2String category, fmi2String message, ...)
{
    Instance *s = (Instance *)env;
    if (status >= fmi2Error)
        s->errorLogged = 1;
    if (status >= fmi2Error || category_on(s, category))
        log_text(&s->master, instanceName, status, category, message);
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

/* ---------------------------------------------------------------------------------------------
   FMI 2.0 co-simulation state machine

   The allowed states of each function are those of the standard's co-simulation calling
   sequence table (FMI 2.0.4, section 4.2.4), as in the Reference FMUs' fmi2Functions.c.
   fmi2GetTypesPlatform and fmi2GetVersion need no instance.  In the error state only what the
   standard allows works: fmi2SetDebugLogging, the getters (values for debugging), the FMU
   state functions (fmi2SetFMUstate returns to the state the FMU state was taken in),
   fmi2Reset and fmi2FreeInstance; fmi2Terminate is not allowed there.  In the fatal state
   nothing is; fmi2FreeInstance then frees only the front end's part, because pythonfmu can
   free its Python objects a second time after an fmi2Fatal.
   --------------------------------------------------------------------------------------------- */

#define ANY_STATE_BUT_FATAL                                                                  \
    (StateInstantiated | StateInitializationMode | StateStepMode | StateTerminated | StateError)
#define MASK_fmi2SetDebugLogging ANY_STATE_BUT_FATAL
#define MASK_fmi2SetupExperiment StateInstantiated
#define MASK_fmi2EnterInitializationMode StateInstantiated
#define MASK_fmi2ExitInitializationMode StateInitializationMode
#define MASK_fmi2Terminate StateStepMode
#define MASK_fmi2Reset ANY_STATE_BUT_FATAL
#define MASK_fmi2GetReal (StateInitializationMode | StateStepMode | StateTerminated | StateError)
#define MASK_fmi2GetInteger MASK_fmi2GetReal
#define MASK_fmi2GetBoolean MASK_fmi2GetReal
#define MASK_fmi2GetString MASK_fmi2GetReal
#define MASK_fmi2SetReal (StateInstantiated | StateInitializationMode | StateStepMode)
#define MASK_fmi2SetInteger MASK_fmi2SetReal
#define MASK_fmi2SetBoolean MASK_fmi2SetReal
#define MASK_fmi2SetString MASK_fmi2SetReal
#define MASK_fmi2GetFMUstate ANY_STATE_BUT_FATAL
#define MASK_fmi2SetFMUstate ANY_STATE_BUT_FATAL
#define MASK_fmi2FreeFMUstate ANY_STATE_BUT_FATAL
#define MASK_fmi2SerializedFMUstateSize ANY_STATE_BUT_FATAL
#define MASK_fmi2SerializeFMUstate ANY_STATE_BUT_FATAL
#define MASK_fmi2DeSerializeFMUstate ANY_STATE_BUT_FATAL
#define MASK_fmi2GetDirectionalDerivative MASK_fmi2GetReal
#define MASK_fmi2SetRealInputDerivatives (StateInstantiated | StateInitializationMode | StateStepMode)
#define MASK_fmi2GetRealOutputDerivatives (StateStepMode | StateTerminated | StateError)
#define MASK_fmi2DoStep StateStepMode
#define MASK_fmi2CancelStep 0 /* stepInProgress only: never, as fmi2DoStep never returns fmi2Pending */
#define MASK_fmi2GetStatus (StateStepMode | StateTerminated)
#define MASK_fmi2GetRealStatus MASK_fmi2GetStatus
#define MASK_fmi2GetIntegerStatus MASK_fmi2GetStatus
#define MASK_fmi2GetBooleanStatus MASK_fmi2GetStatus
#define MASK_fmi2GetStringStatus MASK_fmi2GetStatus

/* Relative tolerance of a communication point against the end of the last step (masters sum
   their steps in floating point). */
#define TIME_TOLERANCE 1e-9

/* One variable of modelDescription.xml, as wallmo_fmi2_variables.h lists them. */
typedef enum { TypeReal, TypeInteger, TypeBoolean, TypeString } VariableType;
typedef struct {
    fmi2ValueReference vr;
    VariableType type;
    const char *name;
    const char *causality;   /* as in modelDescription.xml */
    const char *variability; /* as in modelDescription.xml */
    const char *initial;     /* the effective initial ("" if none applies, e.g. inputs) */
} Variable;

/* MODEL_NAME and VARIABLES[] (sorted by value reference), generated by the build. */
#include "wallmo_fmi2_variables.h"

static const size_t N_VARIABLES = sizeof VARIABLES / sizeof VARIABLES[0];
static const char *const TYPE_NAMES[] = {"Real", "Integer", "Boolean", "String"};

static const char *state_name(MachineState state)
{
    switch (state) {
    case StateInstantiated: return "instantiated";
    case StateInitializationMode: return "initialization mode";
    case StateStepMode: return "step mode";
    case StateTerminated: return "terminated";
    case StateError: return "error";
    case StateFatal: return "fatal";
    }
    return "unknown";
}

/* Log the front end's own message (printf format) with ``status``; errors always reach the
   master, other messages only with logging on in their category. */
static void front_log(const Instance *s, fmi2Status status, const char *format, ...)
{
    static const char *const categories[] = {"logStatusOK", "logStatusWarning", "logStatusDiscard",
                                             "logStatusError", "logStatusFatal"};
    const char *category = categories[status <= fmi2Fatal ? status : fmi2Fatal];
    if (!s->master.logger || !(status >= fmi2Error || category_on(s, category)))
        return;
    char text[1024];
    va_list args;
    va_start(args, format);
    vsnprintf(text, sizeof text, format, args);
    va_end(args);
    log_text(&s->master, s->m.instanceName, status, category, text);
}

static void machine_start(Instance *s, fmi2String instanceName)
{
    s->m.state = StateInstantiated;
    s->m.time = 0.0; /* until fmi2SetupExperiment gives the start time */
    s->m.instanceName = strdup(instanceName ? instanceName : "");
}

static void machine_end(Instance *s)
{
    free(s->m.instanceName);
    s->m.instanceName = NULL;
}

/* Whether ``function`` may be called now; if not, log why (the caller returns fmi2Error). */
static int allowed(const Instance *s, int mask, const char *function)
{
    if (s->m.state & mask)
        return 1;
    front_log(s, fmi2Error, "%s is not allowed in state %s", function, state_name(s->m.state));
    return 0;
}

/* The state after a forwarded call ended with ``status``. */
static fmi2Status settle(Instance *s, fmi2Status status)
{
    if (status == fmi2Fatal)
        s->m.state = StateFatal;
    else if (status == fmi2Error)
        s->m.state = StateError;
    return status;
}

static int null_argument(const Instance *s, const char *function, const char *argument, const void *p)
{
    if (p)
        return 0;
    front_log(s, fmi2Error, "%s: %s must not be NULL", function, argument);
    return 1;
}

static const Variable *find_variable(fmi2ValueReference vr)
{
    size_t lo = 0, hi = N_VARIABLES;
    while (lo < hi) {
        size_t mid = lo + (hi - lo) / 2;
        if (VARIABLES[mid].vr < vr)
            lo = mid + 1;
        else
            hi = mid;
    }
    return lo < N_VARIABLES && VARIABLES[lo].vr == vr ? &VARIABLES[lo] : NULL;
}

/* Whether ``v`` may be set in ``state`` (the notes to fmi2SetXXX in the standard's table):
   before initialisation a variable with initial exact or approx, or an input; in
   initialization mode one with initial exact, or an input; in step mode an input or a tunable
   parameter.  (The standard lists inputs for instantiated only through their start value;
   masters set them there, so it is allowed.) */
static int settable(const Variable *v, MachineState state)
{
    int input = strcmp(v->causality, "input") == 0;
    if (strcmp(v->variability, "constant") == 0)
        return 0;
    switch (state) {
    case StateInstantiated:
        return input || strcmp(v->initial, "exact") == 0 || strcmp(v->initial, "approx") == 0;
    case StateInitializationMode:
        return input || strcmp(v->initial, "exact") == 0;
    case StateStepMode:
        return input || (strcmp(v->causality, "parameter") == 0 && strcmp(v->variability, "tunable") == 0);
    default:
        return 0;
    }
}

/* Whether ``text`` is well-formed UTF-8 (FMI strings are; pythonfmu ends with fmi2Fatal on others). */
static int utf8(const char *text)
{
    const unsigned char *p = (const unsigned char *)text;
    while (*p) {
        int n = *p < 0x80 ? 0 : (*p >> 5) == 0x6 ? 1 : (*p >> 4) == 0xe ? 2 : (*p >> 3) == 0x1e ? 3 : -1;
        if (n < 0 || (n == 1 && *p < 0xc2) || (n == 3 && *p > 0xf4))
            return 0;
        unsigned long code = n ? *p & (0x3f >> n) : *p;
        for (int k = 1; k <= n; k++) {
            if ((p[k] >> 6) != 0x2)
                return 0;
            code = (code << 6) | (p[k] & 0x3f);
        }
        if (n == 2 && (code < 0x800 || (code >= 0xd800 && code <= 0xdfff)))
            return 0; /* overlong, or a surrogate */
        if (n == 3 && (code < 0x10000 || code > 0x10ffff))
            return 0;
        p += n + 1;
    }
    return 1;
}

/* Whether vr[0..nvr) are all variables of ``type`` (and, to set, settable now; a String must be
   given, as UTF-8); if not, log the first problem. */
static int references_ok(const Instance *s, const char *function, VariableType type, int set,
                         const fmi2ValueReference vr[], size_t nvr, const void *value)
{
    if (nvr == 0)
        return 1;
    if (!vr || !value) {
        front_log(s, fmi2Error, "%s: vr[] and value[] must not be NULL when nvr = %zu", function, nvr);
        return 0;
    }
    for (size_t i = 0; i < nvr; i++) {
        const Variable *v = find_variable(vr[i]);
        if (!v) {
            front_log(s, fmi2Error, "%s: %s has no variable with value reference %u (asked for %s)",
                      function, MODEL_NAME, vr[i], TYPE_NAMES[type]);
            return 0;
        }
        if (v->type != type) {
            front_log(s, fmi2Error, "%s: value reference %u is the %s variable %s (asked for %s)", function,
                      vr[i], TYPE_NAMES[v->type], v->name, TYPE_NAMES[type]);
            return 0;
        }
        if (set && !settable(v, s->m.state)) {
            front_log(s, fmi2Error, "%s: %s (value reference %u, causality %s, variability %s) cannot be "
                      "set in state %s", function, v->name, vr[i], v->causality, v->variability,
                      state_name(s->m.state));
            return 0;
        }
        if (set && type == TypeString && !((const fmi2String *)value)[i]) {
            front_log(s, fmi2Error, "%s: value[%zu] (%s) must not be NULL", function, i, v->name);
            return 0;
        }
        if (set && type == TypeString && !utf8(((const fmi2String *)value)[i])) {
            front_log(s, fmi2Error, "%s: value[%zu] (%s) is not UTF-8 text", function, i, v->name);
            return 0;
        }
    }
    return 1;
}

/* Whether a step from ``t`` continues the last one (or the restored FMU state's time). */
static int continues(const Instance *s, fmi2Real t)
{
    fmi2Real scale = fabs(t) > fabs(s->m.time) ? fabs(t) : fabs(s->m.time);
    return isfinite(t) && fabs(t - s->m.time) <= TIME_TOLERANCE * scale;
}

/* An FMU state as the master sees it: pythonfmu's state with the state machine's state and
   time when it was taken, so that fmi2SetFMUstate restores them too. */
typedef struct {
    MachineState state;
    fmi2Real time;
    fmi2FMUstate inner;
} Saved;

/* The index of ``state`` among the instance's live FMU states, or nLive if it is none.  Only
   the pointer values are compared: nothing is read through a pointer the master passes
   before it is found here. */
static size_t live_index(const Instance *s, const void *state)
{
    size_t i = 0;
    while (i < s->nLive && s->live[i] != state)
        i++;
    return i;
}

/* w added to the live states: 0, or -1 (logged) if out of memory. */
static int live_add(Instance *s, const char *function, Saved *w)
{
    if (s->nLive == s->capLive) {
        size_t cap = s->capLive ? 2 * s->capLive : 8;
        void **grown = realloc(s->live, cap * sizeof *grown);
        if (!grown) {
            front_log(s, fmi2Error, "%s: out of memory", function);
            return -1;
        }
        s->live = grown;
        s->capLive = cap;
    }
    s->live[s->nLive++] = w;
    return 0;
}

static void live_remove(Instance *s, const Saved *w)
{
    size_t i = live_index(s, w);
    if (i < s->nLive)
        s->live[i] = s->live[--s->nLive]; /* the order does not matter */
}

/* ``state`` as one of this instance's live FMU states; NULL (logged) if it is not one. */
static Saved *saved_state(const Instance *s, const char *function, fmi2FMUstate state)
{
    if (null_argument(s, function, "FMUstate", state))
        return NULL;
    if (live_index(s, state) == s->nLive) {
        front_log(s, fmi2Error, "%s: FMUstate %p is not a live FMU state of this instance of %s (not "
                  "handed out by its fmi2GetFMUstate or fmi2DeSerializeFMUstate, or freed already; "
                  "fmi2FreeFMUstate takes the FMUstate's address)", function, state, MODEL_NAME);
        return NULL;
    }
    return (Saved *)state;
}

/* Whether ``address`` (where a function that takes an fmi2FMUstate* is to read and write the
   master's FMU state) is one of the instance's live FMU states itself, i.e. the master passed
   the state where its address is due (logged: reading it as the address would read the state's
   contents as a pointer). */
static int state_for_address(const Instance *s, const char *function, const fmi2FMUstate *address)
{
    if (live_index(s, address) == s->nLive)
        return 0;
    front_log(s, fmi2Error, "%s: got the FMU state %p itself where the address of the master's "
              "fmi2FMUstate variable is due (call %s(c, &state))", function, (const void *)address, function);
    return 1;
}

/* The FMU state *state names for ``function`` to fill: the master's (*state from an earlier
   call, to overwrite) or a new one (*made set); NULL (logged) if neither. */
static Saved *state_to_fill(const Instance *s, const char *function, fmi2FMUstate *state, int *made)
{
    if (null_argument(s, function, "FMUstate", state) || state_for_address(s, function, state))
        return NULL;
    *made = !*state;
    if (!*made)
        return saved_state(s, function, *state);
    Saved *w = calloc(1, sizeof *w);
    if (!w)
        front_log(s, fmi2Error, "%s: out of memory", function);
    return w;
}

/* After pythonfmu filled w->inner with ``status``: hand w to the master as *state, holding the
   machine's ``state`` and ``time`` (a new one joins the live states), or drop a new one that
   pythonfmu did not fill. */
static fmi2Status filled(Instance *s, const char *function, Saved *w, int made, fmi2Status status,
                         MachineState state, fmi2Real time, fmi2FMUstate *out)
{
    if (status > fmi2Warning) {
        if (made)
            free(w);
        return status;
    }
    if (made && live_add(s, function, w) != 0) {
        inner.fmi2FreeFMUstate(s->c, &w->inner);
        free(w);
        return fmi2Error;
    }
    w->state = state;
    w->time = time;
    *out = w;
    return status;
}

/* The serialized form: a header, then pythonfmu's bytes.  The header holds the machine's state
   and time and a hash of the rest, so that a truncated or altered copy is refused before
   pythonfmu parses it. */
#define SERIAL_MAGIC "WALLMO2S"
#define SERIAL_HEADER 40 /* magic[8], state u32, reserved u32, time f64, size u64, hash u64 */

static uint64_t fnv1a(const unsigned char *p, size_t n)
{
    uint64_t h = 14695981039346656037ull;
    for (size_t i = 0; i < n; i++)
        h = (h ^ p[i]) * 1099511628211ull;
    return h;
}

static void write_header(fmi2Byte *out, const Saved *w, uint64_t size, uint64_t hash)
{
    uint32_t state = (uint32_t)w->state, reserved = 0;
    memcpy(out, SERIAL_MAGIC, 8);
    memcpy(out + 8, &state, 4);
    memcpy(out + 12, &reserved, 4);
    memcpy(out + 16, &w->time, 8);
    memcpy(out + 24, &size, 8);
    memcpy(out + 32, &hash, 8);
}

/* Check a serialized state's header; on success set ``state`` and ``time`` from it. */
static int read_header(const Instance *s, const fmi2Byte *in, size_t size, MachineState *state,
                       fmi2Real *time)
{
    uint32_t st;
    uint64_t n, hash;
    if (size < SERIAL_HEADER || memcmp(in, SERIAL_MAGIC, 8) != 0) {
        front_log(s, fmi2Error, "fmi2DeSerializeFMUstate: %zu bytes that are not a serialized FMU state of %s",
                  size, MODEL_NAME);
        return 0;
    }
    memcpy(&st, in + 8, 4);
    memcpy(time, in + 16, 8);
    memcpy(&n, in + 24, 8);
    memcpy(&hash, in + 32, 8);
    if (n != size - SERIAL_HEADER || hash != fnv1a((const unsigned char *)in + SERIAL_HEADER, n)) {
        front_log(s, fmi2Error, "fmi2DeSerializeFMUstate: the serialized FMU state (%zu bytes) is truncated "
                  "or altered", size);
        return 0;
    }
    if (!(st & ANY_STATE_BUT_FATAL) || (st & (st - 1))) {
        front_log(s, fmi2Error, "fmi2DeSerializeFMUstate: the serialized FMU state has no valid FMI state");
        return 0;
    }
    *state = (MachineState)st;
    return 1;
}

/* fmi2GetXXXStatus: the status information a co-simulation slave without asynchronous steps
   has.  fmi2LastSuccessfulTime is the end of the last step and fmi2Terminated is false (the
   slaves never ask to end the simulation); the rest exists only after fmi2Pending or
   fmi2Discard from fmi2DoStep, which these FMUs never return, so it is fmi2Discard. */
static fmi2Status no_status(const Instance *s, const char *function, fmi2StatusKind kind)
{
    static const char *const kinds[] = {"fmi2DoStepStatus", "fmi2PendingStatus", "fmi2LastSuccessfulTime",
                                        "fmi2Terminated"};
    if ((unsigned)kind > fmi2Terminated) {
        front_log(s, fmi2Error, "%s: %d is not an fmi2StatusKind", function, (int)kind);
        return fmi2Error;
    }
    front_log(s, fmi2Discard, "%s: no %s information: fmi2DoStep never returns fmi2Pending or fmi2Discard "
              "here", function, kinds[kind]);
    return fmi2Discard;
}

/* ---------------------------------------------------------------------------------------------
   The FMI functions
   --------------------------------------------------------------------------------------------- */

#define INSTANCE(c)                                                                         \
    Instance *s = (Instance *)(c);                                                          \
    if (!s)                                                                                 \
        return fmi2Error;                                                                   \
    s->errorLogged = 0;

/* The instance ``c``, and return fmi2Error unless ``name`` may be called in its state. */
#define ENTER(name)                                                                         \
    INSTANCE(c)                                                                             \
    if (!allowed(s, MASK_##name, #name))                                                    \
        return fmi2Error;

/* Call pythonfmu's ``name`` and move to the error or fatal state if it failed. */
#define CALL_INNER(name, ...) settle(s, checked(s, inner.name(s->c, __VA_ARGS__)))

/* fmi2GetXXX / fmi2SetXXX: the state, then every value reference, then pythonfmu. */
#define VALUES(name, type, set)                                                             \
    ENTER(name)                                                                             \
    if (!references_ok(s, #name, type, set, vr, nvr, value))                                \
        return fmi2Error;                                                                   \
    return CALL_INNER(name, vr, nvr, value);

/* fmi2GetXXXStatus: the state, then the value pointer. */
#define INQUIRY(name)                                                                       \
    ENTER(name)                                                                             \
    if (null_argument(s, #name, "value", value))                                            \
        return fmi2Error;

EXPORT const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

EXPORT const char *fmi2GetVersion(void) { return fmi2Version; }

EXPORT fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                                     fmi2String fmuResourceLocation,
                                     const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                                     fmi2Boolean loggingOn)
{
    run_load_inner_once();
    if (inner.error[0] || !inner.lib) {
        char text[sizeof inner.error + sizeof inner.model + 8];
        snprintf(text, sizeof text, "FMU %s %s.", inner.model, inner.error);
        log_text(functions, instanceName, fmi2Fatal, "logStatusFatal", text);
        return NULL;
    }
    if (loggingOn)
        log_text(functions, instanceName, fmi2OK, "logAll", python_note);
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
    s->c = instantiate_inner(instanceName, fmuType, fmuGUID, fmuResourceLocation, &s->own, visible);
    if (!s->c) {
        free(s);
        return NULL;
    }
    s->errorLogged = 0;
    machine_start(s, instanceName);
    return s;
}

EXPORT void fmi2FreeInstance(fmi2Component c)
{
    Instance *s = (Instance *)c;
    if (!s)
        return;
    int fatal = s->m.state == StateFatal;
    if (fatal) /* the standard allows no call after fmi2Fatal: leak, never crash */
        front_log(s, fmi2Warning, "fmi2FreeInstance in state fatal: only the FMI front end is freed "
                  "(pythonfmu can free the slave's Python objects a second time after fmi2Fatal)");
    /* FMU states the master did not free end with their instance (pythonfmu's part while the
       instance still exists, except after fmi2Fatal) */
    for (size_t i = 0; i < s->nLive; i++) {
        Saved *w = (Saved *)s->live[i];
        if (!fatal)
            inner.fmi2FreeFMUstate(s->c, &w->inner);
        free(w);
    }
    free(s->live);
    if (!fatal)
        inner.fmi2FreeInstance(s->c);
    machine_end(s);
    free_categories(s);
    free(s);
}

EXPORT fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                                      const fmi2String categories[])
{
    ENTER(fmi2SetDebugLogging)
    if (nCategories > 0 && null_argument(s, "fmi2SetDebugLogging", "categories", categories))
        return fmi2Error;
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
    ENTER(fmi2SetupExperiment)
    fmi2Status status = CALL_INNER(fmi2SetupExperiment, toleranceDefined, tolerance, startTime,
                                   stopTimeDefined, stopTime);
    if (status <= fmi2Warning)
        s->m.time = startTime;
    return status;
}

EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    ENTER(fmi2EnterInitializationMode)
    fmi2Status status = settle(s, checked(s, inner.fmi2EnterInitializationMode(s->c)));
    if (status <= fmi2Warning) {
        s->m.state = StateInitializationMode;
    }
    return status;
}

EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    ENTER(fmi2ExitInitializationMode)
    fmi2Status status = settle(s, checked(s, inner.fmi2ExitInitializationMode(s->c)));
    if (status <= fmi2Warning) {
        s->m.state = StateStepMode;
    }
    return status;
}

EXPORT fmi2Status fmi2Terminate(fmi2Component c)
{
    ENTER(fmi2Terminate)
    fmi2Status status = settle(s, checked(s, inner.fmi2Terminate(s->c)));
    if (status <= fmi2Warning) {
        s->m.state = StateTerminated;
    }
    return status;
}

EXPORT fmi2Status fmi2Reset(fmi2Component c)
{
    ENTER(fmi2Reset)
    fmi2Status status = settle(s, checked(s, inner.fmi2Reset(s->c)));
    if (status <= fmi2Warning) {
        s->m.state = StateInstantiated;
        s->m.time = 0.0; /* as after fmi2Instantiate */
    }
    return status;
}

EXPORT fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
{
    VALUES(fmi2GetReal, TypeReal, 0)
}

EXPORT fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                 fmi2Integer value[])
{
    VALUES(fmi2GetInteger, TypeInteger, 0)
}

EXPORT fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                 fmi2Boolean value[])
{
    VALUES(fmi2GetBoolean, TypeBoolean, 0)
}

EXPORT fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                fmi2String value[])
{
    VALUES(fmi2GetString, TypeString, 0)
}

EXPORT fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                              const fmi2Real value[])
{
    VALUES(fmi2SetReal, TypeReal, 1)
}

EXPORT fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                 const fmi2Integer value[])
{
    VALUES(fmi2SetInteger, TypeInteger, 1)
}

EXPORT fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                 const fmi2Boolean value[])
{
    VALUES(fmi2SetBoolean, TypeBoolean, 1)
}

EXPORT fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                const fmi2String value[])
{
    VALUES(fmi2SetString, TypeString, 1)
}

/* A new FMU state, or the given one (*state from an earlier call) overwritten. */
EXPORT fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    ENTER(fmi2GetFMUstate)
    int made;
    Saved *w = state_to_fill(s, "fmi2GetFMUstate", state, &made);
    if (!w)
        return fmi2Error;
    return filled(s, "fmi2GetFMUstate", w, made, CALL_INNER(fmi2GetFMUstate, &w->inner), s->m.state,
                  s->m.time, state);
}

EXPORT fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state)
{
    ENTER(fmi2SetFMUstate)
    Saved *w = saved_state(s, "fmi2SetFMUstate", state);
    if (!w)
        return fmi2Error;
    fmi2Status status = CALL_INNER(fmi2SetFMUstate, w->inner);
    if (status <= fmi2Warning) {
        s->m.state = w->state;
        s->m.time = w->time;
    }
    return status;
}

EXPORT fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    ENTER(fmi2FreeFMUstate)
    if (null_argument(s, "fmi2FreeFMUstate", "FMUstate", state)
        || state_for_address(s, "fmi2FreeFMUstate", state))
        return fmi2Error;
    if (!*state)
        return fmi2OK; /* nothing to free */
    Saved *w = saved_state(s, "fmi2FreeFMUstate", *state);
    if (!w)
        return fmi2Error;
    fmi2Status status = CALL_INNER(fmi2FreeFMUstate, &w->inner);
    live_remove(s, w);
    free(w);
    *state = NULL;
    return status;
}

EXPORT fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size)
{
    ENTER(fmi2SerializedFMUstateSize)
    Saved *w = saved_state(s, "fmi2SerializedFMUstateSize", state);
    if (!w || null_argument(s, "fmi2SerializedFMUstateSize", "size", size))
        return fmi2Error;
    size_t n = 0;
    fmi2Status status = CALL_INNER(fmi2SerializedFMUstateSize, w->inner, &n);
    if (status <= fmi2Warning)
        *size = SERIAL_HEADER + n;
    return status;
}

EXPORT fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte serializedState[],
                                        size_t size)
{
    ENTER(fmi2SerializeFMUstate)
    Saved *w = saved_state(s, "fmi2SerializeFMUstate", state);
    if (!w || null_argument(s, "fmi2SerializeFMUstate", "serializedState", serializedState))
        return fmi2Error;
    size_t n = 0;
    fmi2Status status = CALL_INNER(fmi2SerializedFMUstateSize, w->inner, &n);
    if (status > fmi2Warning)
        return status;
    if (size != SERIAL_HEADER + n) {
        front_log(s, fmi2Error, "fmi2SerializeFMUstate: size = %zu, but fmi2SerializedFMUstateSize gives %zu",
                  size, SERIAL_HEADER + n);
        return fmi2Error;
    }
    status = CALL_INNER(fmi2SerializeFMUstate, w->inner, serializedState + SERIAL_HEADER, n);
    if (status <= fmi2Warning)
        write_header(serializedState, w, n, fnv1a((const unsigned char *)serializedState + SERIAL_HEADER, n));
    return status;
}

EXPORT fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                          fmi2FMUstate *state)
{
    ENTER(fmi2DeSerializeFMUstate)
    MachineState saved;
    fmi2Real time;
    int made;
    if (null_argument(s, "fmi2DeSerializeFMUstate", "serializedState", serializedState)
        || null_argument(s, "fmi2DeSerializeFMUstate", "FMUstate", state)
        || !read_header(s, serializedState, size, &saved, &time))
        return fmi2Error;
    Saved *w = state_to_fill(s, "fmi2DeSerializeFMUstate", state, &made);
    if (!w)
        return fmi2Error;
    fmi2Status status = CALL_INNER(fmi2DeSerializeFMUstate, serializedState + SERIAL_HEADER,
                                   size - SERIAL_HEADER, &w->inner);
    return filled(s, "fmi2DeSerializeFMUstate", w, made, status, saved, time, state);
}

EXPORT fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                               size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                               size_t nKnown, const fmi2Real dvKnown[], fmi2Real dvUnknown[])
{
    (void)vUnknown_ref, (void)nUnknown, (void)vKnown_ref, (void)nKnown, (void)dvKnown, (void)dvUnknown;
    ENTER(fmi2GetDirectionalDerivative)
    front_log(s, fmi2Error, "fmi2GetDirectionalDerivative: %s does not provide directional derivatives "
              "(providesDirectionalDerivative=\"false\")", MODEL_NAME);
    return fmi2Error;
}

EXPORT fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                              const fmi2Integer order[], const fmi2Real value[])
{
    (void)vr, (void)nvr, (void)order, (void)value;
    ENTER(fmi2SetRealInputDerivatives)
    front_log(s, fmi2Error, "fmi2SetRealInputDerivatives: %s cannot interpolate inputs "
              "(canInterpolateInputs=\"false\")", MODEL_NAME);
    return fmi2Error;
}

EXPORT fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                               const fmi2Integer order[], fmi2Real value[])
{
    (void)vr, (void)nvr, (void)order, (void)value;
    ENTER(fmi2GetRealOutputDerivatives)
    front_log(s, fmi2Error, "fmi2GetRealOutputDerivatives: %s has no output derivatives "
              "(maxOutputDerivativeOrder=\"0\")", MODEL_NAME);
    return fmi2Error;
}

EXPORT fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                             fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    ENTER(fmi2DoStep)
    if (!continues(s, currentCommunicationPoint)) {
        front_log(s, fmi2Error, "fmi2DoStep: currentCommunicationPoint = %.17g s, but the last step ended at "
                  "%.17g s (it may differ only after fmi2SetFMUstate, which moves the time to the restored "
                  "state's)", currentCommunicationPoint, s->m.time);
        return fmi2Error;
    }
    fmi2Status status = CALL_INNER(fmi2DoStep, currentCommunicationPoint, communicationStepSize,
                                   noSetFMUStatePriorToCurrentPoint);
    if (status <= fmi2Warning)
        s->m.time = currentCommunicationPoint + communicationStepSize;
    return status;
}

EXPORT fmi2Status fmi2CancelStep(fmi2Component c)
{
    ENTER(fmi2CancelStep)
    return fmi2Error; /* not reached: allowed in no state */
}

EXPORT fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind kind, fmi2Status *value)
{
    INQUIRY(fmi2GetStatus)
    return no_status(s, "fmi2GetStatus", kind);
}

EXPORT fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind kind, fmi2Real *value)
{
    INQUIRY(fmi2GetRealStatus)
    if (kind != fmi2LastSuccessfulTime)
        return no_status(s, "fmi2GetRealStatus", kind);
    *value = s->m.time;
    return fmi2OK;
}

EXPORT fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind kind, fmi2Integer *value)
{
    INQUIRY(fmi2GetIntegerStatus)
    return no_status(s, "fmi2GetIntegerStatus", kind);
}

EXPORT fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind kind, fmi2Boolean *value)
{
    INQUIRY(fmi2GetBooleanStatus)
    if (kind != fmi2Terminated)
        return no_status(s, "fmi2GetBooleanStatus", kind);
    *value = fmi2False;
    return fmi2OK;
}

EXPORT fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind kind, fmi2String *value)
{
    INQUIRY(fmi2GetStringStatus)
    return no_status(s, "fmi2GetStringStatus", kind);
}
