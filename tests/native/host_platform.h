/* The native test hosts' platform layer (wallmo_host.c, fmi_states_host.c): where an FMU's
   binary is, how it is loaded, and its resource URI.  On Windows (the hosts built with zig, run
   natively or under wine) an unzip folder is a Windows path.  Included after <windows.h> or
   <dlfcn.h>, <stdio.h> and <string.h>. */
#ifdef _WIN32
#define BINARY "%s\\binaries\\win64\\%s.dll"

static void *lib_open(const char *path) { return LoadLibraryA(path); }

static void *lib_symbol(void *lib, const char *name)
{
    FARPROC f = GetProcAddress((HMODULE)lib, name);
    void *p;
    memcpy(&p, &f, sizeof p);
    return p;
}

static int lib_close(void *lib) { return FreeLibrary((HMODULE)lib) ? 0 : -1; }

static const char *lib_error(void)
{
    static char text[64];
    snprintf(text, sizeof text, "Windows error %lu", (unsigned long)GetLastError());
    return text;
}

/* file:///C:/folder/resources */
static void resource_uri(char *uri, size_t size, const char *folder)
{
    snprintf(uri, size, "file:///%s/resources", folder);
    for (char *c = uri; *c; c++)
        if (*c == '\\')
            *c = '/';
}
#else
#define BINARY "%s/binaries/linux64/%s.so"

static void *lib_open(const char *path) { return dlopen(path, RTLD_NOW | RTLD_LOCAL); }

static void *lib_symbol(void *lib, const char *name) { return dlsym(lib, name); }

static int lib_close(void *lib) { return dlclose(lib); }

static const char *lib_error(void) { return dlerror(); }

static void resource_uri(char *uri, size_t size, const char *folder)
{
    snprintf(uri, size, "file://%s/resources", folder);
}
#endif
