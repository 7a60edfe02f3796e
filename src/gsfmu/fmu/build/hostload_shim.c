/*
 * hostload_shim.c - the native front of the gsfmu FMUs: it starts the Python that
 * pythonfmu's binary runs in, wherever the FMU is unpacked, and fixes what pythonfmu
 * 0.7.0 gets wrong for non-Python hosts.
 *
 * Compiled by gsfmu.fmu.build.hostload.build_shim() into binaries/linux64/<modelIdentifier>.so;
 * pythonfmu's own binary is kept next to it under another name (GSFMU_ORIGINAL).  See the
 * docstring of gsfmu/fmu/build/hostload.py for why each step is needed.  At the first fmi2Instantiate
 * the shim
 *   1. leaves everything alone if the process already runs an initialized Python
 *      (fmpy, libcosimpy, ecospy, ...): the original binds to that interpreter; unless,
 *      in a self-contained FMU, that Python cannot run the FMU's code (no numpy, an older
 *      one): then every instance runs in a server process and the p_fmi2* below are the
 *      proxy client's (hostload_proxy.c), nothing is loaded here;
 *   2. otherwise, in a self-contained FMU (GSFMU_BUNDLED_RUNTIME), dlopen()s the bundled
 *      libpython with RTLD_GLOBAL (so that
 *      the original and every extension module Python imports later resolve against it)
 *      and initializes it isolated from the host's environment (PyConfig: home and module
 *      search path inside resources/runtime, no site, no environment variables, no signal
 *      handlers), all found relative to the shim's own file;
 *      in a lean FMU (built with --runtime host), dlopen()s a shared libpython3.X from the
 *      library search path and lets pythonfmu initialize it from the environment;
 *   3. dlopen()s the original binary (RTLD_LOCAL) from the shim's directory and forwards
 *      every fmi2 function it exports;
 *   4. works around a pythonfmu exit-time crash, see finalize_at_exit() below;
 *   5. turns errors that the Python side reports into fmi2Error returns, see
 *      struct shim below, and repairs pythonfmu's reference counting at instantiation;
 *   6. hands pythonfmu a resource location it can parse (a file:// URI decoded to a path;
 *      the FMU's own resources/ folder if the host gives none), and refuses another FMU's
 *      resources, a GUID other than GSFMU_GUID and any fmuType but co-simulation;
 *   7. answers the status inquiries (fmi2Terminated false, fmi2DoStepStatus OK), hands the
 *      host FMU-state handles of its own (updated in place, NULL-safe) and checks
 *      fmi2SetString's values before pythonfmu sees them.
 * If a step fails, fmi2Instantiate returns NULL and the host's logger (stderr without one)
 * gets the reason and the paths that were tried.  The shim is linked -z nodelete (like pythonfmu's binary,
 * which is NODELETE through its STB_GNU_UNIQUE symbols), so the exit handler runs at
 * process exit, not when a host dlclose()s the FMU.
 *
 * The build writes gsfmu_shim_config.h, which defines GSFMU_ORIGINAL, GSFMU_MODEL (C
 * string literals), optionally GSFMU_GUID (the modelDescription.xml's GUID) and GSFMU_ENTRY
 * (the entry module resources/slavemodule.txt names), HAVE_<fn> for each fmi2 function the
 * original exports (only those are exported here, and the five status inquiries always),
 * GSFMU_FINALIZE_OFFSET / GSFMU_INSTANTIATE_OFFSET (0 when not applicable)
 * and either GSFMU_BUNDLED_RUNTIME with GSFMU_LIBPYTHON and GSFMU_SEARCH_PATHS (paths
 * relative to resources/runtime, the list comma-separated), or GSFMU_LIBPYTHON_SONAMES
 * (the sonames a lean FMU tries, comma-separated); a self-contained FMU's also defines
 * GSFMU_SHIM, GSFMU_SERVER (file names in binaries/linux64) and GSFMU_NUMPY_MIN_MAJOR /
 * GSFMU_NUMPY_MIN_MINOR for the proxy.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <link.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "gsfmu_shim_config.h"
#ifdef GSFMU_BUNDLED_RUNTIME
/* Only for the types and struct layouts of the bundled interpreter's PyConfig API; every
 * function is called through dlsym(), the shim does not link libpython. */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#endif
#include "fmi2Functions.h"
#include "hostload_proxy.h"

/* One pointer per forwarded function, resolved in load_once(). */
#define PTR(name) static __attribute__((unused)) name##TYPE *p_##name
PTR(fmi2GetTypesPlatform); PTR(fmi2GetVersion); PTR(fmi2SetDebugLogging);
PTR(fmi2Instantiate); PTR(fmi2FreeInstance); PTR(fmi2SetupExperiment);
PTR(fmi2EnterInitializationMode); PTR(fmi2ExitInitializationMode);
PTR(fmi2Terminate); PTR(fmi2Reset);
PTR(fmi2GetReal); PTR(fmi2GetInteger); PTR(fmi2GetBoolean); PTR(fmi2GetString);
PTR(fmi2SetReal); PTR(fmi2SetInteger); PTR(fmi2SetBoolean); PTR(fmi2SetString);
PTR(fmi2GetFMUstate); PTR(fmi2SetFMUstate); PTR(fmi2FreeFMUstate);
PTR(fmi2SerializedFMUstateSize); PTR(fmi2SerializeFMUstate);
PTR(fmi2DeSerializeFMUstate); PTR(fmi2GetDirectionalDerivative);
PTR(fmi2EnterEventMode); PTR(fmi2NewDiscreteStates);
PTR(fmi2EnterContinuousTimeMode); PTR(fmi2CompletedIntegratorStep);
PTR(fmi2SetTime); PTR(fmi2SetContinuousStates); PTR(fmi2GetDerivatives);
PTR(fmi2GetEventIndicators); PTR(fmi2GetContinuousStates);
PTR(fmi2GetNominalsOfContinuousStates);
PTR(fmi2SetRealInputDerivatives); PTR(fmi2GetRealOutputDerivatives);
PTR(fmi2DoStep); PTR(fmi2CancelStep); PTR(fmi2GetStatus);
PTR(fmi2GetRealStatus); PTR(fmi2GetIntegerStatus); PTR(fmi2GetBooleanStatus);
PTR(fmi2GetStringStatus);

static pthread_once_t g_once = PTHREAD_ONCE_INIT;
static int g_ok = 0;            /* 1 once Python + original are loaded */
static int g_proxy = 0;         /* 1: the p_fmi2* are the proxy client's (hostload_proxy.c) */
static char g_err[8192] = "";   /* reason when g_ok == 0 */
static char g_root[4096] = "";  /* the unpacked FMU: <root>/binaries/linux64/<shim>.so */

typedef int (*py_is_initialized_fn)(void);

/* pythonfmu 0.7.0 keeps its interpreter in a static std::shared_ptr<PyState> and also
 * resets it from an ELF destructor (finalizePythonInterpreter).  At exit() the C++ static
 * destructor runs first (an exit handler), then the ELF destructor assigns to the
 * destroyed shared_ptr: a double free that aborts ("free(): corrupted unsorted chunks")
 * every non-Python host after a successful run.  The library is NODELETE (it has
 * STB_GNU_UNIQUE symbols), so dlclose() cannot fix the order.  An exit handler registered
 * after loading the original runs before its static destructor: it calls
 * finalizePythonInterpreter (not in the dynamic symbol table; its offset is read from the
 * static one at build time) so that the shared_ptr is empty, and both later resets become
 * no-ops. */
static void (*g_finalize)(void) = NULL;

static void finalize_at_exit(void)
{
    if (g_finalize)
        g_finalize();
}

static void setup_finalize_workaround(void *h)
{
#if GSFMU_FINALIZE_OFFSET && GSFMU_INSTANTIATE_OFFSET
    struct link_map *lm = NULL;
    void *inst = dlsym(h, "fmi2Instantiate");
    /* Only if the recorded offsets match the loaded binary. */
    if (dlinfo(h, RTLD_DI_LINKMAP, &lm) == 0 && lm && inst &&
        (char *)lm->l_addr + GSFMU_INSTANTIATE_OFFSET == (char *)inst) {
        g_finalize = (void (*)(void))((char *)lm->l_addr + GSFMU_FINALIZE_OFFSET);
        atexit(finalize_at_exit);
    }
#else
    (void)h;
#endif
}

/* The unpacked FMU's folder, from the shim's own path (binaries/linux64/<id>.so). */
static int find_root(void)
{
    Dl_info info;
    if (!dladdr((void *)&find_root, &info) || !info.dli_fname) {
        snprintf(g_err, sizeof g_err, "gsfmu shim (%s): dladdr cannot locate the shim itself", GSFMU_MODEL);
        return 0;
    }
    char *p = realpath(info.dli_fname, NULL);
    snprintf(g_root, sizeof g_root, "%s", p ? p : info.dli_fname);
    free(p);
    for (int up = 0; up < 3; up++) {             /* strip <id>.so, linux64, binaries */
        char *slash = strrchr(g_root, '/');
        if (!slash) {
            snprintf(g_err, sizeof g_err, "gsfmu shim (%s): %s is not inside an unpacked FMU "
                     "(<fmu>/binaries/linux64/)", GSFMU_MODEL, info.dli_fname);
            return 0;
        }
        *slash = 0;
    }
    if (!g_root[0])
        strcpy(g_root, "/");
    return 1;
}

/* Call f(item) for each item of a comma-separated list; stop at the first failure. */
static int for_each_item(const char *list, int (*f)(const char *))
{
    char buf[4096];
    const char *p = list;
    while (*p) {
        const char *comma = strchr(p, ',');
        size_t n = comma ? (size_t)(comma - p) : strlen(p);
        if (n >= sizeof buf)
            n = sizeof buf - 1;
        memcpy(buf, p, n);
        buf[n] = 0;
        if (n && !f(buf))
            return 0;
        p += n + (comma ? 1 : 0);
    }
    return 1;
}

#ifdef GSFMU_BUNDLED_RUNTIME
static char g_runtime[4200] = "";

/* The bundled CPython's API, resolved from its libpython. */
static struct {
    __typeof__(&PyConfig_InitIsolatedConfig) init_isolated;
    __typeof__(&PyConfig_SetBytesString) set_bytes_string;
    __typeof__(&PyWideStringList_Append) list_append;
    __typeof__(&Py_InitializeFromConfig) initialize;
    __typeof__(&PyConfig_Clear) clear;
    __typeof__(&PyStatus_Exception) is_exception;
    __typeof__(&Py_DecodeLocale) decode;
    __typeof__(&PyMem_RawFree) raw_free;
    __typeof__(&PyEval_SaveThread) save_thread;
    __typeof__(&Py_IsInitialized) is_initialized;
} api;
static PyConfig g_config;

static int append_search_path(const char *rel)
{
    char path[8400];
    snprintf(path, sizeof path, "%s/%s", g_runtime, rel);
    wchar_t *w = api.decode(path, NULL);
    if (!w) {
        snprintf(g_err, sizeof g_err, "gsfmu shim (%s): cannot decode the path %s", GSFMU_MODEL, path);
        return 0;
    }
    PyStatus st = api.list_append(&g_config.module_search_paths, w);
    api.raw_free(w);
    if (api.is_exception(st)) {
        snprintf(g_err, sizeof g_err, "gsfmu shim (%s): %s", GSFMU_MODEL, st.err_msg ? st.err_msg : "?");
        return 0;
    }
    return 1;
}

static int start_bundled_python(void)
{
    char lib[8400];
    struct stat sb;
    snprintf(g_runtime, sizeof g_runtime, "%s/resources/runtime", g_root);
    if (stat(g_runtime, &sb) != 0) {
        snprintf(g_err, sizeof g_err, "gsfmu shim (%s): the bundled Python runtime is missing: no folder %s",
                 GSFMU_MODEL, g_runtime);
        return 0;
    }
    snprintf(lib, sizeof lib, "%s/%s", g_runtime, GSFMU_LIBPYTHON);
    void *py = dlopen(lib, RTLD_NOW | RTLD_GLOBAL);
    if (!py) {
        snprintf(g_err, sizeof g_err, "gsfmu shim (%s): cannot load the bundled libpython %s: %s",
                 GSFMU_MODEL, lib, dlerror());
        return 0;
    }
#define API(field, name) \
    if (!(api.field = (__typeof__(api.field))dlsym(py, #name))) { \
        snprintf(g_err, sizeof g_err, "gsfmu shim (%s): %s lacks %s", GSFMU_MODEL, lib, #name); \
        return 0; }
    API(init_isolated, PyConfig_InitIsolatedConfig) API(set_bytes_string, PyConfig_SetBytesString)
    API(list_append, PyWideStringList_Append) API(initialize, Py_InitializeFromConfig)
    API(clear, PyConfig_Clear) API(is_exception, PyStatus_Exception) API(decode, Py_DecodeLocale)
    API(raw_free, PyMem_RawFree) API(save_thread, PyEval_SaveThread) API(is_initialized, Py_IsInitialized)
#undef API
    if (api.is_initialized())          /* another gsfmu FMU started this very libpython */
        return 1;
    api.init_isolated(&g_config);
    g_config.site_import = 0;             /* the search path below is all there is */
    g_config.install_signal_handlers = 0; /* SIGINT & co. stay the host's */
    g_config.write_bytecode = 0;          /* never write into the unpacked FMU */
    g_config.user_site_directory = 0;
    g_config.pathconfig_warnings = 0;
    g_config.module_search_paths_set = 1;
    PyStatus st = api.set_bytes_string(&g_config, &g_config.home, g_runtime);
    if (!api.is_exception(st))            /* no interpreter binary: sys.executable is "" */
        st = api.set_bytes_string(&g_config, &g_config.executable, "");
    if (api.is_exception(st) || !for_each_item(GSFMU_SEARCH_PATHS, append_search_path)) {
        if (api.is_exception(st))
            snprintf(g_err, sizeof g_err, "gsfmu shim (%s): %s", GSFMU_MODEL, st.err_msg ? st.err_msg : "?");
        api.clear(&g_config);
        return 0;
    }
    st = api.initialize(&g_config);
    api.clear(&g_config);
    if (api.is_exception(st)) {
        snprintf(g_err, sizeof g_err, "gsfmu shim (%s): the bundled Python in %s failed to start: %s%s%s",
                 GSFMU_MODEL, g_runtime, st.func ? st.func : "", st.func ? ": " : "",
                 st.err_msg ? st.err_msg : "?");
        return 0;
    }
    api.save_thread();                 /* pythonfmu takes the GIL per call (PyGILState_Ensure) */
    return 1;
}
#else
static char g_tried[4096] = "";
static int g_found = 0;

static int try_soname(const char *soname)
{
    if (g_found)
        return 1;
    if (dlopen(soname, RTLD_NOW | RTLD_GLOBAL)) {
        g_found = 1;
        return 1;
    }
    size_t n = strlen(g_tried);
    snprintf(g_tried + n, sizeof g_tried - n, "%s%s", n ? ", " : "", soname);
    return 1;
}

/* A lean FMU in a process without Python: a shared libpython from the library search
 * path; pythonfmu initializes it, from the environment (PYTHONHOME, PYTHONPATH). */
static int find_system_python(void)
{
    for_each_item(GSFMU_LIBPYTHON_SONAMES, try_soname);
    if (!g_found) {
        snprintf(g_err, sizeof g_err,
                 "gsfmu shim (%s): this FMU was built without a bundled Python (gsfmu build --runtime host): "
                 "it runs in a Python host (fmpy, libcosimpy, ecospy, ...) that has numpy, or in a process "
                 "that can load a shared libpython 3.10-3.13 with numpy on its path; none of %s was found on "
                 "the library search path (set LD_LIBRARY_PATH or LD_PRELOAD, and PYTHONHOME/PYTHONPATH for "
                 "an interpreter outside the system's), or build the FMU self-contained (the default)",
                 GSFMU_MODEL, g_tried);
        return 0;
    }
    return 1;
}
#endif

static void load_once(void)
{
    if (!find_root())
        return;
    /* 1. A Python host already exports an initialized interpreter globally: use it. */
    py_is_initialized_fn host_init = (py_is_initialized_fn)dlsym(RTLD_DEFAULT, "Py_IsInitialized");
    int python_host = host_init && host_init();
    /* ... unless it cannot run the FMU's code (no numpy, too old): then a self-contained FMU
     * runs each instance in a server process, and the functions below are the proxy
     * client's (hostload_proxy.c); nothing is loaded into this process. */
    g_proxy = python_host && gsfmu_proxy_wanted(g_root);
    if (!python_host) {
#ifdef GSFMU_BUNDLED_RUNTIME
        if (!start_bundled_python())
            return;
#else
        if (!find_system_python())
            return;
#endif
    }

    /* 3. The original pythonfmu binary lives next to this shim. */
    char path[4200];
    snprintf(path, sizeof path, "%s/binaries/linux64/%s", g_root, GSFMU_ORIGINAL);
    void *h = g_proxy ? NULL : dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!h && !g_proxy) {
        snprintf(g_err, sizeof g_err, "gsfmu shim (%s): cannot load %s: %s", GSFMU_MODEL, path, dlerror());
        return;
    }

#define RESOLVE(name) do { \
        p_##name = (name##TYPE *)(g_proxy ? gsfmu_proxy_symbol(#name) : dlsym(h, #name)); \
        if (!p_##name) { \
            snprintf(g_err, sizeof g_err, "gsfmu shim: %s lacks %s", path, #name); \
            return; \
        } } while (0)
#ifdef HAVE_fmi2GetTypesPlatform
    RESOLVE(fmi2GetTypesPlatform);
#endif
#ifdef HAVE_fmi2GetVersion
    RESOLVE(fmi2GetVersion);
#endif
#ifdef HAVE_fmi2SetDebugLogging
    RESOLVE(fmi2SetDebugLogging);
#endif
#ifdef HAVE_fmi2Instantiate
    RESOLVE(fmi2Instantiate);
#endif
#ifdef HAVE_fmi2FreeInstance
    RESOLVE(fmi2FreeInstance);
#endif
#ifdef HAVE_fmi2SetupExperiment
    RESOLVE(fmi2SetupExperiment);
#endif
#ifdef HAVE_fmi2EnterInitializationMode
    RESOLVE(fmi2EnterInitializationMode);
#endif
#ifdef HAVE_fmi2ExitInitializationMode
    RESOLVE(fmi2ExitInitializationMode);
#endif
#ifdef HAVE_fmi2Terminate
    RESOLVE(fmi2Terminate);
#endif
#ifdef HAVE_fmi2Reset
    RESOLVE(fmi2Reset);
#endif
#ifdef HAVE_fmi2GetReal
    RESOLVE(fmi2GetReal);
#endif
#ifdef HAVE_fmi2GetInteger
    RESOLVE(fmi2GetInteger);
#endif
#ifdef HAVE_fmi2GetBoolean
    RESOLVE(fmi2GetBoolean);
#endif
#ifdef HAVE_fmi2GetString
    RESOLVE(fmi2GetString);
#endif
#ifdef HAVE_fmi2SetReal
    RESOLVE(fmi2SetReal);
#endif
#ifdef HAVE_fmi2SetInteger
    RESOLVE(fmi2SetInteger);
#endif
#ifdef HAVE_fmi2SetBoolean
    RESOLVE(fmi2SetBoolean);
#endif
#ifdef HAVE_fmi2SetString
    RESOLVE(fmi2SetString);
#endif
#ifdef HAVE_fmi2GetFMUstate
    RESOLVE(fmi2GetFMUstate);
#endif
#ifdef HAVE_fmi2SetFMUstate
    RESOLVE(fmi2SetFMUstate);
#endif
#ifdef HAVE_fmi2FreeFMUstate
    RESOLVE(fmi2FreeFMUstate);
#endif
#ifdef HAVE_fmi2SerializedFMUstateSize
    RESOLVE(fmi2SerializedFMUstateSize);
#endif
#ifdef HAVE_fmi2SerializeFMUstate
    RESOLVE(fmi2SerializeFMUstate);
#endif
#ifdef HAVE_fmi2DeSerializeFMUstate
    RESOLVE(fmi2DeSerializeFMUstate);
#endif
#ifdef HAVE_fmi2GetDirectionalDerivative
    RESOLVE(fmi2GetDirectionalDerivative);
#endif
#ifdef HAVE_fmi2EnterEventMode
    RESOLVE(fmi2EnterEventMode);
#endif
#ifdef HAVE_fmi2NewDiscreteStates
    RESOLVE(fmi2NewDiscreteStates);
#endif
#ifdef HAVE_fmi2EnterContinuousTimeMode
    RESOLVE(fmi2EnterContinuousTimeMode);
#endif
#ifdef HAVE_fmi2CompletedIntegratorStep
    RESOLVE(fmi2CompletedIntegratorStep);
#endif
#ifdef HAVE_fmi2SetTime
    RESOLVE(fmi2SetTime);
#endif
#ifdef HAVE_fmi2SetContinuousStates
    RESOLVE(fmi2SetContinuousStates);
#endif
#ifdef HAVE_fmi2GetDerivatives
    RESOLVE(fmi2GetDerivatives);
#endif
#ifdef HAVE_fmi2GetEventIndicators
    RESOLVE(fmi2GetEventIndicators);
#endif
#ifdef HAVE_fmi2GetContinuousStates
    RESOLVE(fmi2GetContinuousStates);
#endif
#ifdef HAVE_fmi2GetNominalsOfContinuousStates
    RESOLVE(fmi2GetNominalsOfContinuousStates);
#endif
#ifdef HAVE_fmi2SetRealInputDerivatives
    RESOLVE(fmi2SetRealInputDerivatives);
#endif
#ifdef HAVE_fmi2GetRealOutputDerivatives
    RESOLVE(fmi2GetRealOutputDerivatives);
#endif
#ifdef HAVE_fmi2DoStep
    RESOLVE(fmi2DoStep);
#endif
#ifdef HAVE_fmi2CancelStep
    RESOLVE(fmi2CancelStep);
#endif
#ifdef HAVE_fmi2GetStatus
    RESOLVE(fmi2GetStatus);
#endif
#ifdef HAVE_fmi2GetRealStatus
    RESOLVE(fmi2GetRealStatus);
#endif
#ifdef HAVE_fmi2GetIntegerStatus
    RESOLVE(fmi2GetIntegerStatus);
#endif
#ifdef HAVE_fmi2GetBooleanStatus
    RESOLVE(fmi2GetBooleanStatus);
#endif
#ifdef HAVE_fmi2GetStringStatus
    RESOLVE(fmi2GetStringStatus);
#endif
#undef RESOLVE
    /* Also for Python hosts: a second pythonfmu FMU in a C host sees an
     * initialized Python, yet its original has the same exit-time bug.  In a
     * Python host the call only drops an idle PyState after Py_FinalizeEx. */
    if (!g_proxy)
        setup_finalize_workaround(h);
    g_ok = 1;
}

static int loaded(void)
{
    pthread_once(&g_once, load_once);
    return g_ok;
}

/* ---- error status translation ------------------------------------------ */

/* pythonfmu maps any Python exception to fmi2Fatal and then frees the Python
 * object, so the host's next call crashes.  The gsfmu FMUs therefore never
 * raise: they log a message with status fmi2Error and return normally.  The
 * shim hands each instance a component of its own, instantiates the original
 * with logging always on and its own logger, and returns fmi2Error from any
 * call during which such a message was logged.  Messages of status warning
 * and above always reach the host's logger; others only if the host turned
 * logging on. */
struct shim_state;
struct shim {
    fmi2Component inner;
    fmi2CallbackFunctions inner_cb;   /* what the original sees */
    fmi2CallbackFunctions host_cb;    /* what the host gave us */
    int host_logging;
    int error;                        /* an error was logged during this call */
    char name[256];                   /* the instance name, for the shim's own messages */
    struct shim_state *states;        /* the FMU states not yet freed (see below) */
};
static void free_state(struct shim *s, struct shim_state *h);

static void shim_logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                        fmi2String category, fmi2String message, ...)
{
    struct shim *s = (struct shim *)env;
    char buf[8192];
    va_list ap;
    va_start(ap, message);
    vsnprintf(buf, sizeof buf, message ? message : "", ap);
    va_end(ap);
    if (status >= fmi2Error)
        s->error = 1;
    if (s->host_cb.logger && (s->host_logging || status >= fmi2Warning))
        s->host_cb.logger(s->host_cb.componentEnvironment, name, status, category, "%s", buf);
}

/* The shim's own answer to a call it does not forward: the message is logged (category
 * after the status, as pythonfmu's) and `status` returned. */
static fmi2Status shim_refuse(struct shim *s, fmi2Status status, const char *fmt, ...)
{
    static const char *const category[] = {"logAll", "logStatusWarning", "logStatusDiscard",
                                           "logStatusError", "logStatusFatal", "logAll"};
    char buf[4096];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    shim_logger(s, s->name, status, category[status <= fmi2Pending ? status : 0], "%s", buf);
    return status;
}

/* ---- pythonfmu 0.7.0 reference-count bugs --------------------------------- */

/* pythonfmu's findClass() (run by every fmi2Instantiate) takes the entry
 * module's dict with PyModule_GetDict, a borrowed reference, and then
 * Py_DECREFs it.  Each instantiation thus steals one reference from the
 * module's __dict__; once the references held elsewhere are used up the dict
 * is freed, the next instantiation fails ("module has no attribute ...") and
 * the process crashes.  Its constructor also inserts the resources folder
 * into sys.path as a str it keeps a reference to, which the entry module takes
 * off sys.path and leaves as _gsfmu_path_entry (None if no reference was
 * kept).  After each successful instantiation the shim gives the dict's
 * reference back and releases the str (under the GIL, through the already
 * loaded libpython).  The entry module keeps findClass's other leaks from
 * happening (see the ENTRY template in gsfmu/fmu/build/build.py). */
static void repair_instantiation_refs(const char *resources)
{
    typedef int (*ensure_fn)(void);
    typedef void (*release_fn)(int);
    typedef void *(*addmodule_fn)(const char *);
    typedef void *(*getdict_fn)(void *);
    typedef void (*ref_fn)(void *);
    typedef void *(*getitem_fn)(void *, const char *);
    typedef int (*delitem_fn)(void *, const char *);
    ensure_fn ensure = (ensure_fn)dlsym(RTLD_DEFAULT, "PyGILState_Ensure");
    release_fn release = (release_fn)dlsym(RTLD_DEFAULT, "PyGILState_Release");
    addmodule_fn addmodule = (addmodule_fn)dlsym(RTLD_DEFAULT, "PyImport_AddModule");
    getdict_fn getdict = (getdict_fn)dlsym(RTLD_DEFAULT, "PyModule_GetDict");
    ref_fn incref = (ref_fn)dlsym(RTLD_DEFAULT, "Py_IncRef");
    ref_fn decref = (ref_fn)dlsym(RTLD_DEFAULT, "Py_DecRef");
    getitem_fn getitem = (getitem_fn)dlsym(RTLD_DEFAULT, "PyDict_GetItemString");
    delitem_fn delitem = (delitem_fn)dlsym(RTLD_DEFAULT, "PyDict_DelItemString");
    void *none = dlsym(RTLD_DEFAULT, "_Py_NoneStruct");
    if (g_proxy || !ensure || !release || !addmodule || !getdict || !incref || !decref || !getitem || !delitem || !none)
        return;                        /* in proxy mode these are the host's: not ours to touch */
    char path[4200], name[512];
    snprintf(path, sizeof path, "%s/slavemodule.txt", resources);
    FILE *f = fopen(path, "r");
    if (!f)
        return;
    if (!fgets(name, sizeof name, f)) {
        fclose(f);
        return;
    }
    fclose(f);
    name[strcspn(name, "\r\n")] = 0;
    int g = ensure();
    void *m = addmodule(name);
    if (m) {
        void *dict = getdict(m);
        incref(dict);
        void *entry = getitem(dict, "_gsfmu_path_entry");     /* borrowed */
        if (entry) {
            if (entry != none)
                decref(entry);                 /* pythonfmu's reference; the dict's is the last */
            delitem(dict, "_gsfmu_path_entry");
        }
    }
    release(g);
}

/* ---- the resource location ------------------------------------------------ */

static int hexval(char c)
{
    return c >= '0' && c <= '9' ? c - '0' : c >= 'a' && c <= 'f' ? c - 'a' + 10
         : c >= 'A' && c <= 'F' ? c - 'A' + 10 : -1;
}

/* The first line of a text file (without its line end), "" if it cannot be read. */
static void first_line(const char *path, char *out, size_t size)
{
    FILE *f = fopen(path, "r");
    out[0] = 0;
    if (!f)
        return;
    if (!fgets(out, (int)size, f))
        out[0] = 0;
    fclose(f);
    out[strcspn(out, "\r\n")] = 0;
}

/* The guid attribute of a modelDescription.xml, "" if there is none. */
static void model_guid(const char *path, char *out, size_t size)
{
    char head[16384];
    size_t n = 0;
    FILE *f = fopen(path, "rb");
    out[0] = 0;
    if (!f)
        return;
    n = fread(head, 1, sizeof head - 1, f);
    fclose(f);
    head[n] = 0;
    const char *root = strstr(head, "<fmiModelDescription");
    const char *g = root ? strstr(root, " guid=\"") : NULL;
    const char *end = g ? strchr(g + 7, '"') : NULL;
    if (end && (size_t)(end - (g + 7)) < size)
        snprintf(out, size, "%.*s", (int)(end - (g + 7)), g + 7);
}

/* The resources folder as a plain path, which pythonfmu passes on unchanged: the host's
 * fmuResourceLocation (file:///p, file://localhost/p, file:/p or a path; %XX decoded) if
 * it names a folder with pythonfmu's slavemodule.txt, else the FMU's own resources/.
 * Returns 0, the reason in `out`, for the resources of another FMU: a slavemodule.txt that
 * names another entry module than this FMU's, or a modelDescription.xml next to it with
 * another GUID (pythonfmu would run whatever module the folder names). */
static int resources_path(const char *uri, char *out, size_t size)
{
    char path[4096];
    struct stat sb;
    if (uri) {
        const char *p = uri;
        if (strncmp(p, "file://localhost/", 17) == 0)
            p += 16;
        else if (strncmp(p, "file://", 7) == 0)
            p += 7;
        else if (strncmp(p, "file:", 5) == 0)
            p += 5;
        size_t j = 0;
        for (size_t i = 0; p[i] && j + 1 < sizeof path; i++) {
            if (p[i] == '%' && hexval(p[i + 1]) >= 0 && hexval(p[i + 2]) >= 0) {
                path[j++] = (char)(hexval(p[i + 1]) * 16 + hexval(p[i + 2]));
                i += 2;
            } else {
                path[j++] = p[i];
            }
        }
        path[j] = 0;
        while (j > 1 && path[j - 1] == '/')
            path[--j] = 0;
        char probe[4200];
        snprintf(probe, sizeof probe, "%s/slavemodule.txt", path);
        if (stat(probe, &sb) == 0) {
#ifdef GSFMU_ENTRY
            char entry[512];
            first_line(probe, entry, sizeof entry);
            if (strcmp(entry, GSFMU_ENTRY) != 0) {
                snprintf(out, size, "gsfmu shim (%s): fmuResourceLocation %s belongs to another FMU: its "
                         "slavemodule.txt names the module '%s', this FMU's is '%s'", GSFMU_MODEL, uri, entry,
                         GSFMU_ENTRY);
                return 0;
            }
#endif
#ifdef GSFMU_GUID
            char md[4200], guid[256];
            snprintf(md, sizeof md, "%s/../modelDescription.xml", path);
            model_guid(md, guid, sizeof guid);
            if (guid[0] && strcmp(guid, GSFMU_GUID) != 0) {
                snprintf(out, size, "gsfmu shim (%s): fmuResourceLocation %s belongs to another FMU: the "
                         "modelDescription.xml next to it has the GUID %s, this FMU's is %s", GSFMU_MODEL, uri,
                         guid, GSFMU_GUID);
                return 0;
            }
#endif
            snprintf(out, size, "%s", path);
            return 1;
        }
    }
    snprintf(out, size, "%s/resources", g_root);
    return 1;
}

/* ---- functions without a component ------------------------------------- */

#ifdef HAVE_fmi2GetTypesPlatform
const char *fmi2GetTypesPlatform(void)
{
    return fmi2TypesPlatform;          /* constants: no need to start Python */
}
#endif

#ifdef HAVE_fmi2GetVersion
const char *fmi2GetVersion(void)
{
    return fmi2Version;
}
#endif

#ifdef HAVE_fmi2Instantiate
/* A reason for a NULL fmi2Instantiate, through the host's logger (stderr without one). */
static void instantiate_failed(const fmi2CallbackFunctions *functions, fmi2String instanceName, const char *why)
{
    if (functions && functions->logger)
        functions->logger(functions->componentEnvironment, instanceName, fmi2Error, "logStatusError", "%s", why);
    else
        fprintf(stderr, "%s\n", why);
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn)
{
    char why[8600];
    if (fmuType != fmi2CoSimulation) {
        snprintf(why, sizeof why, "gsfmu shim (%s): fmi2Instantiate: fmuType %d is not fmi2CoSimulation (%d), "
                 "the only interface of this FMU", GSFMU_MODEL, (int)fmuType, (int)fmi2CoSimulation);
        instantiate_failed(functions, instanceName, why);
        return NULL;
    }
#ifdef GSFMU_GUID
    if (fmuGUID == NULL || strcmp(fmuGUID, GSFMU_GUID) != 0) {
        snprintf(why, sizeof why, "gsfmu shim (%s): fmi2Instantiate: fmuGUID %s is not this FMU's GUID %s "
                 "(its modelDescription.xml): the host read another FMU's model description",
                 GSFMU_MODEL, fmuGUID ? fmuGUID : "(NULL)", GSFMU_GUID);
        instantiate_failed(functions, instanceName, why);
        return NULL;
    }
#endif
    if (!loaded()) {
        instantiate_failed(functions, instanceName, g_err);
        return NULL;
    }
    char resources[4096];
    if (!resources_path(fmuResourceLocation, resources, sizeof resources)) {
        instantiate_failed(functions, instanceName, resources);
        return NULL;
    }
    struct shim *s = calloc(1, sizeof *s);
    if (!s)
        return NULL;
    if (functions)
        s->host_cb = *functions;
    s->inner_cb = s->host_cb;
    s->inner_cb.logger = shim_logger;
    s->inner_cb.componentEnvironment = s;
    s->host_logging = loggingOn == fmi2True;
    snprintf(s->name, sizeof s->name, "%s", instanceName ? instanceName : GSFMU_MODEL);
    s->inner = p_fmi2Instantiate(s->name, fmuType, fmuGUID, resources, &s->inner_cb, visible, fmi2True);
    if (!s->inner) {
        free(s);
        return NULL;
    }
    repair_instantiation_refs(resources);
    return s;
}
#endif

#ifdef HAVE_fmi2FreeInstance
void fmi2FreeInstance(fmi2Component c)
{
    struct shim *s = (struct shim *)c;
    if (s == NULL)
        return;
    while (s->states)                 /* FMU states the host did not free */
        free_state(s, s->states);
    if (p_fmi2FreeInstance)
        p_fmi2FreeInstance(s->inner);
    free(s);
}
#endif

/* ---- everything else: forward, or fmi2Error for a NULL component ------- */

/* The inner block's `c` (the original's component) shadows the parameter. */
#define FWD(name, params, args) \
    fmi2Status name params \
    { \
        struct shim *shim_ = (struct shim *)c; \
        fmi2Status st; \
        if (shim_ == NULL || p_##name == NULL) \
            return fmi2Error; \
        shim_->error = 0; \
        { \
            fmi2Component c = shim_->inner; \
            st = p_##name args; \
        } \
        return (st < fmi2Error && shim_->error) ? fmi2Error : st; \
    }

#ifdef HAVE_fmi2SetDebugLogging
/* The original always logs (so that errors are seen); the host's choice only
 * filters what is forwarded to it. */
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[])
{
    struct shim *s = (struct shim *)c;
    (void)n;
    (void)cat;
    if (s == NULL || p_fmi2SetDebugLogging == NULL)
        return fmi2Error;
    s->host_logging = on == fmi2True;
    return p_fmi2SetDebugLogging(s->inner, fmi2True, 0, NULL);
}
#endif
#ifdef HAVE_fmi2SetupExperiment
FWD(fmi2SetupExperiment, (fmi2Component c, fmi2Boolean tolDef, fmi2Real tol, fmi2Real t0,
                          fmi2Boolean stopDef, fmi2Real tStop),
    (c, tolDef, tol, t0, stopDef, tStop))
#endif
#ifdef HAVE_fmi2EnterInitializationMode
FWD(fmi2EnterInitializationMode, (fmi2Component c), (c))
#endif
#ifdef HAVE_fmi2ExitInitializationMode
FWD(fmi2ExitInitializationMode, (fmi2Component c), (c))
#endif
#ifdef HAVE_fmi2Terminate
FWD(fmi2Terminate, (fmi2Component c), (c))
#endif
#ifdef HAVE_fmi2Reset
FWD(fmi2Reset, (fmi2Component c), (c))
#endif
#ifdef HAVE_fmi2GetReal
FWD(fmi2GetReal, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]),
    (c, vr, n, v))
#endif
#ifdef HAVE_fmi2GetInteger
FWD(fmi2GetInteger, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]),
    (c, vr, n, v))
#endif
#ifdef HAVE_fmi2GetBoolean
FWD(fmi2GetBoolean, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]),
    (c, vr, n, v))
#endif
#ifdef HAVE_fmi2GetString
FWD(fmi2GetString, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]),
    (c, vr, n, v))
#endif
#ifdef HAVE_fmi2SetReal
FWD(fmi2SetReal, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]),
    (c, vr, n, v))
#endif
#ifdef HAVE_fmi2SetInteger
FWD(fmi2SetInteger,
    (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]),
    (c, vr, n, v))
#endif
#ifdef HAVE_fmi2SetBoolean
FWD(fmi2SetBoolean,
    (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]),
    (c, vr, n, v))
#endif
#ifdef HAVE_fmi2SetString
/* Strict UTF-8 (no overlong forms, no surrogates, at most U+10FFFF), as Python decodes it. */
static int is_utf8(const unsigned char *p)
{
    while (*p) {
        unsigned c = *p, n = c < 0x80 ? 0 : (c & 0xE0) == 0xC0 ? 1 : (c & 0xF0) == 0xE0 ? 2
                   : (c & 0xF8) == 0xF0 ? 3 : 4;
        if (n == 4)
            return 0;
        unsigned long cp = n == 0 ? c : c & (0x3F >> n);
        for (unsigned k = 1; k <= n; k++) {
            if ((p[k] & 0xC0) != 0x80)
                return 0;
            cp = cp << 6 | (p[k] & 0x3F);
        }
        static const unsigned long smallest[] = {0, 0x80, 0x800, 0x10000};
        if (cp < smallest[n] || cp > 0x10FFFF || (cp >= 0xD800 && cp <= 0xDFFF))
            return 0;
        p += n + 1;
    }
    return 1;
}

/* pythonfmu makes a Python str of each value (a NULL pointer or bytes that are not UTF-8
 * raise there, which it turns into fmi2Fatal): such a call sets nothing and is fmi2Error. */
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[])
{
    struct shim *s = (struct shim *)c;
    if (s == NULL || p_fmi2SetString == NULL)
        return fmi2Error;
    if (n > 0 && (vr == NULL || v == NULL))
        return shim_refuse(s, fmi2Error, "fmi2SetString: NULL value reference or value array");
    for (size_t i = 0; i < n; i++) {
        if (v[i] == NULL)
            return shim_refuse(s, fmi2Error, "fmi2SetString: the value for value reference %u is a NULL "
                               "pointer; nothing was set", (unsigned)vr[i]);
        if (!is_utf8((const unsigned char *)v[i]))
            return shim_refuse(s, fmi2Error, "fmi2SetString: the value for value reference %u is not valid "
                               "UTF-8 text; nothing was set", (unsigned)vr[i]);
    }
    s->error = 0;
    fmi2Status st = p_fmi2SetString(s->inner, vr, n, v);
    return (st < fmi2Error && s->error) ? fmi2Error : st;
}
#endif

/* ---- FMU states ------------------------------------------------------------ */

/* The host gets a handle of the shim's own (struct shim_state) holding pythonfmu's state
 * (a Python object).  fmi2GetFMUstate and fmi2DeSerializeFMUstate into an existing handle
 * replace the object it holds and keep the handle, as FMI 2.0 asks; fmi2FreeFMUstate frees
 * both and sets the host's pointer to NULL (NULL pointers there are a no-op).  The handles
 * of an instance are linked so that fmi2FreeInstance frees those the host did not. */
#define GSFMU_STATE_MAGIC 0x67736673u        /* "gsfs" */
struct shim_state {
    unsigned magic;
    fmi2FMUstate inner;                      /* pythonfmu's state */
    struct shim_state *prev, *next;
};

static struct shim_state *state_handle(struct shim *s, fmi2FMUstate state, const char *call)
{
    struct shim_state *h = (struct shim_state *)state;
    if (h == NULL) {
        shim_refuse(s, fmi2Error, "%s: the FMU state is NULL", call);
        return NULL;
    }
    if (h->magic != GSFMU_STATE_MAGIC) {
        shim_refuse(s, fmi2Error, "%s: not an FMU state of this FMU (or one already freed)", call);
        return NULL;
    }
    return h;
}

/* Put pythonfmu's state `inner` into the host's *state: a new handle if *state is NULL. */
static fmi2Status store_state(struct shim *s, fmi2FMUstate *state, fmi2FMUstate inner, const char *call)
{
    struct shim_state *h = (struct shim_state *)*state;
    if (h != NULL) {
        if (!state_handle(s, h, call)) {
            p_fmi2FreeFMUstate(s->inner, &inner);
            return fmi2Error;
        }
        fmi2FMUstate old = h->inner;
        h->inner = inner;
        p_fmi2FreeFMUstate(s->inner, &old);
        return fmi2OK;
    }
    h = calloc(1, sizeof *h);
    if (h == NULL) {
        p_fmi2FreeFMUstate(s->inner, &inner);
        return shim_refuse(s, fmi2Error, "%s: out of memory", call);
    }
    h->magic = GSFMU_STATE_MAGIC;
    h->inner = inner;
    h->next = s->states;
    if (s->states)
        s->states->prev = h;
    s->states = h;
    *state = h;
    return fmi2OK;
}

static void free_state(struct shim *s, struct shim_state *h)
{
    if (h->prev)
        h->prev->next = h->next;
    else
        s->states = h->next;
    if (h->next)
        h->next->prev = h->prev;
    if (p_fmi2FreeFMUstate)
        p_fmi2FreeFMUstate(s->inner, &h->inner);
    h->magic = 0;
    free(h);
}

#if defined(HAVE_fmi2GetFMUstate) && defined(HAVE_fmi2SetFMUstate) && defined(HAVE_fmi2FreeFMUstate)
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    struct shim *s = (struct shim *)c;
    fmi2FMUstate inner = NULL;
    if (s == NULL)
        return fmi2Error;
    if (state == NULL)
        return shim_refuse(s, fmi2Error, "fmi2GetFMUstate: the FMUstate pointer is NULL");
    s->error = 0;
    fmi2Status st = p_fmi2GetFMUstate(s->inner, &inner);
    if (st >= fmi2Error || s->error || inner == NULL) {
        if (inner)
            p_fmi2FreeFMUstate(s->inner, &inner);
        return st < fmi2Error ? fmi2Error : st;
    }
    return store_state(s, state, inner, "fmi2GetFMUstate");
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state)
{
    struct shim *s = (struct shim *)c;
    if (s == NULL)
        return fmi2Error;
    struct shim_state *h = state_handle(s, state, "fmi2SetFMUstate");
    if (!h)
        return fmi2Error;
    s->error = 0;
    fmi2Status st = p_fmi2SetFMUstate(s->inner, h->inner);
    return (st < fmi2Error && s->error) ? fmi2Error : st;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    struct shim *s = (struct shim *)c;
    if (s == NULL)
        return fmi2Error;
    if (state == NULL || *state == NULL)
        return fmi2OK;                        /* nothing to free */
    struct shim_state *h = state_handle(s, *state, "fmi2FreeFMUstate");
    if (!h)
        return fmi2Error;
    free_state(s, h);
    *state = NULL;
    return fmi2OK;
}
#endif

#if defined(HAVE_fmi2SerializedFMUstateSize) && defined(HAVE_fmi2SerializeFMUstate)
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size)
{
    struct shim *s = (struct shim *)c;
    if (s == NULL)
        return fmi2Error;
    struct shim_state *h = state_handle(s, state, "fmi2SerializedFMUstateSize");
    if (!h)
        return fmi2Error;
    if (size == NULL)
        return shim_refuse(s, fmi2Error, "fmi2SerializedFMUstateSize: the size pointer is NULL");
    s->error = 0;
    fmi2Status st = p_fmi2SerializedFMUstateSize(s->inner, h->inner, size);
    return (st < fmi2Error && s->error) ? fmi2Error : st;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[], size_t size)
{
    struct shim *s = (struct shim *)c;
    size_t needed = 0;
    if (s == NULL)
        return fmi2Error;
    struct shim_state *h = state_handle(s, state, "fmi2SerializeFMUstate");
    if (!h)
        return fmi2Error;
    s->error = 0;
    if (p_fmi2SerializedFMUstateSize(s->inner, h->inner, &needed) != fmi2OK || s->error)
        return fmi2Error;
    if (size < needed || (needed > 0 && bytes == NULL))
        return shim_refuse(s, fmi2Error, "fmi2SerializeFMUstate: the state needs %zu bytes, the buffer has %zu",
                           needed, bytes ? size : 0);
    fmi2Status st = p_fmi2SerializeFMUstate(s->inner, h->inner, bytes, needed);
    return (st < fmi2Error && s->error) ? fmi2Error : st;
}
#endif

#ifdef HAVE_fmi2DeSerializeFMUstate
/* gsfmu's FMUs deserialize bytes that are not one of their states into an "invalid
 * state" object (pythonfmu would turn an exception there into fmi2Fatal) whose own
 * serialization is GSFMU_INVALID_STATE_MARK followed by the reason (gsfmu/fmu/base.py).
 * Such a state is freed and the call returns fmi2Error, the reason logged; the host's
 * *state is left as it was. */
#define GSFMU_INVALID_STATE_MARK "gsfmu-invalid-fmu-state:"
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size,
                                   fmi2FMUstate *state)
{
    struct shim *s = (struct shim *)c;
    const size_t mark = sizeof GSFMU_INVALID_STATE_MARK - 1;
    char text[2048];
    size_t n = 0;
    fmi2FMUstate inner = NULL;
    fmi2Status st;
    if (s == NULL || !p_fmi2SerializedFMUstateSize || !p_fmi2SerializeFMUstate || !p_fmi2FreeFMUstate)
        return fmi2Error;
    if (state == NULL || (bytes == NULL && size > 0))
        return shim_refuse(s, fmi2Error, "fmi2DeSerializeFMUstate: NULL %s", state ? "bytes" : "FMUstate pointer");
    s->error = 0;
    st = p_fmi2DeSerializeFMUstate(s->inner, bytes, size, &inner);
    if (st >= fmi2Error || s->error || inner == NULL) {
        if (inner)
            p_fmi2FreeFMUstate(s->inner, &inner);
        return st < fmi2Error ? fmi2Error : st;
    }
    if (p_fmi2SerializedFMUstateSize(s->inner, inner, &n) == fmi2OK && n >= mark && n < sizeof text &&
        p_fmi2SerializeFMUstate(s->inner, inner, (fmi2Byte *)text, n) == fmi2OK &&
        memcmp(text, GSFMU_INVALID_STATE_MARK, mark) == 0) {
        text[n] = 0;
        p_fmi2FreeFMUstate(s->inner, &inner);
        return shim_refuse(s, fmi2Error, "fmi2DeSerializeFMUstate: %s", text + mark);
    }
    return store_state(s, state, inner, "fmi2DeSerializeFMUstate");
}
#endif
#ifdef HAVE_fmi2GetDirectionalDerivative
FWD(fmi2GetDirectionalDerivative,
    (fmi2Component c, const fmi2ValueReference vu[], size_t nu, const fmi2ValueReference vk[],
     size_t nk, const fmi2Real dvk[], fmi2Real dvu[]),
    (c, vu, nu, vk, nk, dvk, dvu))
#endif
#ifdef HAVE_fmi2EnterEventMode
FWD(fmi2EnterEventMode, (fmi2Component c), (c))
#endif
#ifdef HAVE_fmi2NewDiscreteStates
FWD(fmi2NewDiscreteStates, (fmi2Component c, fmi2EventInfo *info), (c, info))
#endif
#ifdef HAVE_fmi2EnterContinuousTimeMode
FWD(fmi2EnterContinuousTimeMode, (fmi2Component c), (c))
#endif
#ifdef HAVE_fmi2CompletedIntegratorStep
FWD(fmi2CompletedIntegratorStep,
    (fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint, fmi2Boolean *enterEventMode,
     fmi2Boolean *terminateSimulation),
    (c, noSetFMUStatePriorToCurrentPoint, enterEventMode, terminateSimulation))
#endif
#ifdef HAVE_fmi2SetTime
FWD(fmi2SetTime, (fmi2Component c, fmi2Real t), (c, t))
#endif
#ifdef HAVE_fmi2SetContinuousStates
FWD(fmi2SetContinuousStates, (fmi2Component c, const fmi2Real x[], size_t nx), (c, x, nx))
#endif
#ifdef HAVE_fmi2GetDerivatives
FWD(fmi2GetDerivatives, (fmi2Component c, fmi2Real dx[], size_t nx), (c, dx, nx))
#endif
#ifdef HAVE_fmi2GetEventIndicators
FWD(fmi2GetEventIndicators, (fmi2Component c, fmi2Real z[], size_t nz), (c, z, nz))
#endif
#ifdef HAVE_fmi2GetContinuousStates
FWD(fmi2GetContinuousStates, (fmi2Component c, fmi2Real x[], size_t nx), (c, x, nx))
#endif
#ifdef HAVE_fmi2GetNominalsOfContinuousStates
FWD(fmi2GetNominalsOfContinuousStates, (fmi2Component c, fmi2Real xn[], size_t nx), (c, xn, nx))
#endif
#ifdef HAVE_fmi2SetRealInputDerivatives
FWD(fmi2SetRealInputDerivatives,
    (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer order[],
     const fmi2Real value[]),
    (c, vr, n, order, value))
#endif
#ifdef HAVE_fmi2GetRealOutputDerivatives
FWD(fmi2GetRealOutputDerivatives,
    (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer order[],
     fmi2Real value[]),
    (c, vr, n, order, value))
#endif
#ifdef HAVE_fmi2DoStep
FWD(fmi2DoStep, (fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetFMUStatePrior),
    (c, t, h, noSetFMUStatePrior))
#endif
#ifdef HAVE_fmi2CancelStep
FWD(fmi2CancelStep, (fmi2Component c), (c))
#endif

/* ---- status inquiries ------------------------------------------------------ */

/* Exported whether or not the original has them.  Tools (FMUComplianceChecker, fmusim)
 * ask fmi2GetBooleanStatus(fmi2Terminated) after a doStep that is not fmi2OK and end the
 * simulation if the answer is true; pythonfmu answers fmi2Error without writing it.  These
 * FMUs never ask to end a simulation (a discarded step can be retried shorter) and never
 * step asynchronously, so fmi2Terminated is fmi2False and fmi2DoStepStatus fmi2OK;
 * fmi2LastSuccessfulTime is pythonfmu's.  Any other kind is not available: fmi2Discard
 * (FMI 2.0, section 4.2.3), with a logged message. */
static fmi2Status no_such_status(struct shim *s, const char *call, fmi2StatusKind kind)
{
    return shim_refuse(s, fmi2Discard, "%s: status kind %d is not available from this FMU", call, (int)kind);
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind kind, fmi2Status *value)
{
    struct shim *s = (struct shim *)c;
    if (s == NULL || value == NULL)
        return fmi2Error;
    if (kind != fmi2DoStepStatus)
        return no_such_status(s, "fmi2GetStatus", kind);
    *value = fmi2OK;                          /* no asynchronous doStep: never pending */
    return fmi2OK;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind kind, fmi2Real *value)
{
    struct shim *s = (struct shim *)c;
    if (s == NULL || value == NULL)
        return fmi2Error;
    if (kind != fmi2LastSuccessfulTime || p_fmi2GetRealStatus == NULL)
        return no_such_status(s, "fmi2GetRealStatus", kind);
    s->error = 0;
    fmi2Status st = p_fmi2GetRealStatus(s->inner, kind, value);
    return (st < fmi2Error && s->error) ? fmi2Error : st;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind kind, fmi2Integer *value)
{
    struct shim *s = (struct shim *)c;
    if (s == NULL || value == NULL)
        return fmi2Error;
    return no_such_status(s, "fmi2GetIntegerStatus", kind);
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind kind, fmi2Boolean *value)
{
    struct shim *s = (struct shim *)c;
    if (s == NULL || value == NULL)
        return fmi2Error;
    if (kind != fmi2Terminated)
        return no_such_status(s, "fmi2GetBooleanStatus", kind);
    *value = fmi2False;                       /* the FMU never ends the simulation */
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind kind, fmi2String *value)
{
    struct shim *s = (struct shim *)c;
    if (s == NULL || value == NULL)
        return fmi2Error;
    return no_such_status(s, "fmi2GetStringStatus", kind);   /* fmi2PendingStatus: never pending */
}
