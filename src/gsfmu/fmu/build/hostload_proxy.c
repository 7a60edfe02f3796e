/*
 * hostload_proxy.c - proxy mode of a self-contained gsfmu FMU: the model runs in a server
 * process when the Python host it is loaded into cannot run it.
 *
 * In a Python host the shim normally lets pythonfmu's binary run the FMU on the host's
 * interpreter, whose numpy the FMU's code imports.  A host without numpy (a venv holding
 * only ecospy, a script driving the FMU with ctypes), with a numpy older than the code
 * supports (GSFMU_NUMPY_MIN) or with a CPython older than 3.10 cannot; and the bundled
 * CPython cannot be started next to the host's (one libpython per process and namespace).
 * gsfmu_proxy_wanted() tells these hosts apart at the first fmi2Instantiate, without
 * importing numpy (importlib.util.find_spec, importlib.metadata.version) and without
 * leaving a trace in the host's sys.modules.  The shim then points its p_fmi2* function
 * pointers at the client functions below, which have the FMI signatures: its own wrapping
 * (error translation, resource location, FMU-state checks) stays on top, unchanged.
 *
 * Each fmi2Instantiate starts one server (hostload_server.c, binaries/linux64/<id>_server)
 * with posix_spawn (no fork: hosts such as ecos are multi-threaded), connected by a
 * socketpair; it loads this FMU's shim, which in that Python-free process starts the
 * bundled runtime as in any C host.  Every call is one request and one answer
 * (hostload_wire.h); messages the FMU logs during a call come back first and are handed to
 * the instance's logger in the calling thread before the call returns.  Strings returned
 * by fmi2GetString / fmi2GetStringStatus stay valid until the next call on the instance.
 * FMU states stay in the server; the host holds their ids.  fmi2FreeInstance ends the
 * server and reaps it (waitpid).  A server that died (killed, crashed) makes every later
 * call on its instance return fmi2Error, with a message saying how it ended; nothing
 * blocks on it and no SIGPIPE reaches the host.  The host's sys.path, sys.modules and
 * environment are not touched: the server inherits the environment, and the bundled
 * runtime ignores it (isolated configuration, see hostload_shim.c).
 *
 * The server is started through the dynamic loader when the unpacked file lost its
 * execute bit (zip extractors often drop it), and in a process group of its own.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <fcntl.h>
#include <link.h>
#include <signal.h>
#include <spawn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include "gsfmu_shim_config.h"
#include "fmi2Functions.h"
#include "hostload_proxy.h"
#include "hostload_wire.h"

extern char **environ;

static char g_server[4200] = "";     /* binaries/linux64/<id>_server */
static char g_shim[4200] = "";       /* binaries/linux64/<id>.so */
static char g_reason[512] = "";      /* why the host cannot run the FMU itself */
static int g_announced = 0;

/* ---- the decision, in the host's Python ---------------------------------------- */

/* Sets `reason` ("" when the host's own Python and numpy will do).  find_spec and
 * importlib.metadata do not import numpy; whatever the check imports is taken out of
 * sys.modules (and off its parent package) again. */
static const char CHECK[] =
    "import sys\n"
    "_before = set(sys.modules)\n"
    "reason = ''\n"
    "try:\n"
    "    if sys.version_info < (3, 10):\n"
    "        reason = 'its CPython %d.%d is older than 3.10' % sys.version_info[:2]\n"
    "    else:\n"
    "        import importlib.util\n"
    "        if importlib.util.find_spec('numpy') is None:\n"
    "            reason = 'it has no numpy'\n"
    "        else:\n"
    "            _v = getattr(sys.modules.get('numpy'), '__version__', None)\n"
    "            if _v is None:\n"
    "                import importlib.metadata\n"
    "                try:\n"
    "                    _v = importlib.metadata.version('numpy')\n"
    "                except importlib.metadata.PackageNotFoundError:\n"
    "                    _v = None\n"
    "            if _v is not None:\n"
    "                _n = []\n"
    "                for _p in str(_v).split('.')[:2]:\n"
    "                    _d = ''\n"
    "                    for _ch in _p:\n"
    "                        if not _ch.isdigit():\n"
    "                            break\n"
    "                        _d += _ch\n"
    "                    _n.append(int(_d or 0))\n"
    "                if tuple(_n) < MINIMUM:\n"
    "                    reason = 'its numpy %s is older than %s' % (_v, '.'.join(map(str, MINIMUM)))\n"
    "except Exception as _e:\n"
    "    reason = 'its numpy cannot be inspected (%s: %s)' % (type(_e).__name__, _e)\n"
    "finally:\n"
    "    for _k in [k for k in list(sys.modules) if k not in _before]:\n"
    "        _mod = sys.modules.pop(_k, None)\n"
    "        _parent, _, _child = _k.rpartition('.')\n"
    "        if _mod is not None and _parent in _before and getattr(sys.modules.get(_parent), _child, None) is _mod:\n"
    "            try:\n"
    "                delattr(sys.modules[_parent], _child)\n"
    "            except Exception:\n"
    "                pass\n";

int gsfmu_proxy_wanted(const char *root)
{
    snprintf(g_server, sizeof g_server, "%s/binaries/linux64/%s", root, GSFMU_SERVER);
    snprintf(g_shim, sizeof g_shim, "%s/binaries/linux64/%s", root, GSFMU_SHIM);
    int (*ensure)(void) = (int (*)(void))dlsym(RTLD_DEFAULT, "PyGILState_Ensure");
    void (*release)(int) = (void (*)(int))dlsym(RTLD_DEFAULT, "PyGILState_Release");
    void *(*dict_new)(void) = (void *(*)(void))dlsym(RTLD_DEFAULT, "PyDict_New");
    void *(*run)(const char *, int, void *, void *) =
        (void *(*)(const char *, int, void *, void *))dlsym(RTLD_DEFAULT, "PyRun_String");
    void *(*item)(void *, const char *) = (void *(*)(void *, const char *))dlsym(RTLD_DEFAULT, "PyDict_GetItemString");
    const char *(*utf8)(void *) = (const char *(*)(void *))dlsym(RTLD_DEFAULT, "PyUnicode_AsUTF8");
    void (*decref)(void *) = (void (*)(void *))dlsym(RTLD_DEFAULT, "Py_DecRef");
    void (*clear)(void) = (void (*)(void))dlsym(RTLD_DEFAULT, "PyErr_Clear");
    if (!ensure || !release || !dict_new || !run || !item || !utf8 || !decref || !clear)
        return 0;                         /* not a CPython we can ask: leave it as it was */
    char code[sizeof CHECK + 64];
    snprintf(code, sizeof code, "MINIMUM = (%d, %d)\n%s", GSFMU_NUMPY_MIN_MAJOR, GSFMU_NUMPY_MIN_MINOR, CHECK);
    int wanted = 0;
    int g = ensure();
    void *globals = dict_new();
    if (globals) {
        void *r = run(code, 257 /* Py_file_input */, globals, globals);
        if (r) {
            decref(r);
            void *reason = item(globals, "reason");
            const char *s = reason ? utf8(reason) : NULL;
            if (s && s[0]) {
                snprintf(g_reason, sizeof g_reason, "%s", s);
                wanted = 1;
            }
        }
        clear();
        decref(globals);
    }
    release(g);
    return wanted;
}

/* ---- one instance: its server and connection ------------------------------------ */

struct proxy {
    int fd;
    pid_t pid;
    int dead;                          /* the server is gone: every call fails */
    char name[256];
    fmi2CallbackFunctions cb;
    struct gbuf req, resp;
    char *strings;                     /* what fmi2GetString last returned */
    fmi2String *string_ptrs;
};

static void plog(struct proxy *p, fmi2Status status, const char *category, const char *fmt, ...)
{
    char buf[8192];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    if (p->cb.logger)
        p->cb.logger(p->cb.componentEnvironment, p->name, status, category, "%s", buf);
    else if (status >= fmi2Warning)
        fprintf(stderr, "%s\n", buf);
}

/* Wait for the server to end (up to `ms` milliseconds, then SIGKILL); how it ended. */
static void reap(struct proxy *p, int ms, char *how, size_t size)
{
    int status = 0;
    pid_t r = 0;
    for (int waited = 0; p->pid > 0; waited++) {
        r = waitpid(p->pid, &status, WNOHANG);
        if (r == p->pid || (r < 0 && errno != EINTR))
            break;
        if (waited >= ms) {
            kill(p->pid, SIGKILL);
            r = waitpid(p->pid, &status, 0);
            break;
        }
        struct timespec ts = {0, 1000000};
        nanosleep(&ts, NULL);
    }
    if (how) {
        if (r == p->pid && WIFSIGNALED(status))
            snprintf(how, size, "was killed by signal %d (%s)", WTERMSIG(status), strsignal(WTERMSIG(status)));
        else if (r == p->pid && WIFEXITED(status))
            snprintf(how, size, "exited with status %d", WEXITSTATUS(status));
        else
            snprintf(how, size, "is gone");
    }
    p->pid = -1;
}

/* The connection broke: the server is dead or dying.  Said once, with how it ended. */
static void lost(struct proxy *p, const char *fn)
{
    char how[256];
    if (p->dead)
        return;
    p->dead = 1;
    pid_t pid = p->pid;
    if (p->fd >= 0)
        close(p->fd);
    p->fd = -1;
    reap(p, 2000, how, sizeof how);
    plog(p, fmi2Error, "logStatusError",
         "gsfmu proxy (%s): the server process %d running this instance %s during %s; the instance "
         "cannot be used any more (every call returns fmi2Error)", GSFMU_MODEL, (int)pid, how, fn);
}

/* Send p->req, deliver the log messages, leave the result in p->resp; 0 if the server is gone. */
static int call(struct proxy *p, const char *fn)
{
    uint32_t op;
    if (p->dead) {
        plog(p, fmi2Error, "logStatusError", "gsfmu proxy (%s): %s: the server process of this instance is gone",
             GSFMU_MODEL, fn);
        return 0;
    }
    if (!gb_send(p->fd, &p->req)) {
        if (p->req.bad)
            plog(p, fmi2Error, "logStatusError", "gsfmu proxy (%s): %s: out of memory or request too large",
                 GSFMU_MODEL, fn);
        else
            lost(p, fn);
        return 0;
    }
    for (;;) {
        if (!gb_recv(p->fd, &p->resp, &op)) {
            lost(p, fn);
            return 0;
        }
        if (op == GSFMU_RESULT)
            return 1;
        if (op == GSFMU_LOG && p->cb.logger) {
            fmi2Status st = (fmi2Status)gb_get_i32(&p->resp);
            const char *name = gb_get_str(&p->resp);
            const char *cat = gb_get_str(&p->resp);
            const char *msg = gb_get_str(&p->resp);
            if (!p->resp.bad)
                p->cb.logger(p->cb.componentEnvironment, name ? name : p->name, st, cat ? cat : "",
                             "%s", msg ? msg : "");
        }
    }
}

/* The status that ends every answer (fmi2Error for a broken one). */
static fmi2Status result_status(struct proxy *p)
{
    fmi2Status st = (fmi2Status)gb_get_i32(&p->resp);
    return p->resp.bad ? fmi2Error : st;
}

/* The dynamic loader of this process, to start a server file without its execute bit. */
static int find_loader(struct dl_phdr_info *info, size_t size, void *data)
{
    (void)size;
    if (info->dlpi_name && strstr(info->dlpi_name, "/ld-linux")) {
        snprintf((char *)data, 4096, "%s", info->dlpi_name);
        return 1;
    }
    return 0;
}

static int spawn_server(struct proxy *p)
{
    int sv[2];
    if (socketpair(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0, sv) != 0) {
        plog(p, fmi2Error, "logStatusError", "gsfmu proxy (%s): socketpair: %s", GSFMU_MODEL, strerror(errno));
        return 0;
    }
    /* dup2 onto another number clears FD_CLOEXEC in the child only. */
    int target = sv[1] == 3 ? 4 : 3;
    char fdarg[16], loader[4096] = "/lib64/ld-linux-x86-64.so.2";
    snprintf(fdarg, sizeof fdarg, "%d", target);
    char *argv_direct[] = {g_server, fdarg, g_shim, NULL};
    char *argv_loader[] = {loader, g_server, fdarg, g_shim, NULL};
    int direct = access(g_server, X_OK) == 0;
    if (!direct)
        dl_iterate_phdr(find_loader, loader);
    posix_spawn_file_actions_t fa;
    posix_spawnattr_t attr;
    sigset_t none, all;
    sigemptyset(&none);
    sigfillset(&all);
    posix_spawn_file_actions_init(&fa);
    posix_spawn_file_actions_adddup2(&fa, sv[1], target);
    posix_spawnattr_init(&attr);
    posix_spawnattr_setsigmask(&attr, &none);
    posix_spawnattr_setsigdefault(&attr, &all);
    posix_spawnattr_setpgroup(&attr, 0);
    posix_spawnattr_setflags(&attr, POSIX_SPAWN_SETSIGMASK | POSIX_SPAWN_SETSIGDEF | POSIX_SPAWN_SETPGROUP);
    int err = posix_spawn(&p->pid, direct ? g_server : loader, &fa, &attr,
                          direct ? argv_direct : argv_loader, environ);
    posix_spawn_file_actions_destroy(&fa);
    posix_spawnattr_destroy(&attr);
    close(sv[1]);
    if (err != 0) {
        close(sv[0]);
        p->pid = -1;
        plog(p, fmi2Error, "logStatusError", "gsfmu proxy (%s): cannot start the server %s%s%s: %s", GSFMU_MODEL,
             direct ? "" : loader, direct ? "" : " ", g_server, strerror(err));
        return 0;
    }
    p->fd = sv[0];
    return 1;
}

static void proxy_free(struct proxy *p)
{
    if (p->fd >= 0)
        close(p->fd);
    if (p->pid > 0)
        reap(p, 10000, NULL, 0);
    free(p->req.data);
    free(p->resp.data);
    free(p->strings);
    free(p->string_ptrs);
    free(p);
}

static fmi2Component px_Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String resources,
                                    const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                                    fmi2Boolean loggingOn)
{
    struct proxy *p = calloc(1, sizeof *p);
    if (!p)
        return NULL;
    p->fd = p->pid = -1;
    snprintf(p->name, sizeof p->name, "%s", name ? name : GSFMU_MODEL);
    if (functions)
        p->cb = *functions;
    if (!g_announced) {
        g_announced = 1;
        plog(p, fmi2OK, "logAll", "gsfmu proxy (%s): this Python host cannot run the FMU on its own interpreter "
             "(%s): each instance runs on the bundled runtime in a server process", GSFMU_MODEL, g_reason);
    }
    if (!spawn_server(p)) {
        proxy_free(p);
        return NULL;
    }
    gb_begin(&p->req, GSFMU_INSTANTIATE);
    gb_str(&p->req, name);
    gb_i32(&p->req, type);
    gb_str(&p->req, guid);
    gb_str(&p->req, resources);
    gb_i32(&p->req, visible);
    gb_i32(&p->req, loggingOn);
    if (!call(p, "fmi2Instantiate") || !gb_get_u32(&p->resp) || p->resp.bad) {
        proxy_free(p);
        return NULL;
    }
    return p;
}

static void px_FreeInstance(fmi2Component c)
{
    struct proxy *p = c;
    if (!p)
        return;
    if (!p->dead) {
        gb_begin(&p->req, GSFMU_FREE);
        call(p, "fmi2FreeInstance");
    }
    proxy_free(p);
}

/* The body of a call with a status result: request built by `build`, answer read by `read`. */
#define CALL(fn, OP, build, read) \
    do { \
        struct proxy *p = c; \
        gb_begin(&p->req, OP); \
        build; \
        if (!call(p, fn)) \
            return fmi2Error; \
        fmi2Status st_ = result_status(p); \
        read; \
        return p->resp.bad ? fmi2Error : st_; \
    } while (0)

static fmi2Status px_SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[])
{
    CALL("fmi2SetDebugLogging", GSFMU_SET_DEBUG_LOGGING,
         { gb_i32(&p->req, on); gb_u64(&p->req, cat ? n : 0);
           for (size_t i = 0; cat && i < n; i++) gb_str(&p->req, cat[i]); }, );
}

static fmi2Status px_SetupExperiment(fmi2Component c, fmi2Boolean tolDef, fmi2Real tol, fmi2Real t0,
                                     fmi2Boolean stopDef, fmi2Real stop)
{
    CALL("fmi2SetupExperiment", GSFMU_SETUP_EXPERIMENT,
         { gb_i32(&p->req, tolDef); gb_f64(&p->req, tol); gb_f64(&p->req, t0); gb_i32(&p->req, stopDef);
           gb_f64(&p->req, stop); }, );
}

#define NOARG(px, fn, OP) \
    static fmi2Status px(fmi2Component c) { CALL(fn, OP, , ); }
NOARG(px_EnterInitializationMode, "fmi2EnterInitializationMode", GSFMU_ENTER_INIT)
NOARG(px_ExitInitializationMode, "fmi2ExitInitializationMode", GSFMU_EXIT_INIT)
NOARG(px_Terminate, "fmi2Terminate", GSFMU_TERMINATE)
NOARG(px_Reset, "fmi2Reset", GSFMU_RESET)
NOARG(px_CancelStep, "fmi2CancelStep", GSFMU_CANCEL_STEP)
#undef NOARG

static fmi2Status px_DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior)
{
    CALL("fmi2DoStep", GSFMU_DO_STEP, { gb_f64(&p->req, t); gb_f64(&p->req, h); gb_i32(&p->req, noSetPrior); }, );
}

/* Values come back only when the call did not fail (the caller's array is left alone otherwise). */
#define GETTER(px, fn, OP, type) \
    static fmi2Status px(fmi2Component c, const fmi2ValueReference vr[], size_t n, type v[]) \
    { \
        CALL(fn, OP, { gb_u64(&p->req, n); gb_put(&p->req, vr, n * sizeof *vr); }, \
             { const void *src = gb_take(&p->resp, n * sizeof *v); \
               if (src && n && st_ <= fmi2Warning) memcpy(v, src, n * sizeof *v); }); \
    }
GETTER(px_GetReal, "fmi2GetReal", GSFMU_GET_REAL, fmi2Real)
GETTER(px_GetInteger, "fmi2GetInteger", GSFMU_GET_INTEGER, fmi2Integer)
GETTER(px_GetBoolean, "fmi2GetBoolean", GSFMU_GET_BOOLEAN, fmi2Boolean)
#undef GETTER

#define SETTER(px, fn, OP, type) \
    static fmi2Status px(fmi2Component c, const fmi2ValueReference vr[], size_t n, const type v[]) \
    { \
        CALL(fn, OP, { gb_u64(&p->req, n); gb_put(&p->req, vr, n * sizeof *vr); \
                       gb_put(&p->req, v, n * sizeof *v); }, ); \
    }
SETTER(px_SetReal, "fmi2SetReal", GSFMU_SET_REAL, fmi2Real)
SETTER(px_SetInteger, "fmi2SetInteger", GSFMU_SET_INTEGER, fmi2Integer)
SETTER(px_SetBoolean, "fmi2SetBoolean", GSFMU_SET_BOOLEAN, fmi2Boolean)
#undef SETTER

/* Copy n strings (or NULLs) of the answer into the instance; they live until its next call. */
static int keep_strings(struct proxy *p, size_t n, fmi2String out[])
{
    size_t start = p->resp.pos, total = 0;
    for (size_t i = 0; i < n; i++) {
        const char *s = gb_get_str(&p->resp);
        total += s ? strlen(s) + 1 : 0;
    }
    if (p->resp.bad)
        return 0;
    char *buf = malloc(total ? total : 1);
    fmi2String *ptrs = calloc(n ? n : 1, sizeof *ptrs);
    if (!buf || !ptrs) {
        free(buf);
        free(ptrs);
        return 0;
    }
    free(p->strings);
    free(p->string_ptrs);
    p->strings = buf;
    p->string_ptrs = ptrs;
    p->resp.pos = start;
    for (size_t i = 0; i < n; i++) {
        const char *s = gb_get_str(&p->resp);
        if (s) {
            size_t k = strlen(s) + 1;
            memcpy(buf, s, k);
            ptrs[i] = buf;
            buf += k;
        }
        out[i] = ptrs[i];
    }
    return 1;
}

static fmi2Status px_GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[])
{
    CALL("fmi2GetString", GSFMU_GET_STRING, { gb_u64(&p->req, n); gb_put(&p->req, vr, n * sizeof *vr); },
         { if (st_ <= fmi2Warning && !keep_strings(p, n, v)) st_ = fmi2Error; });
}

static fmi2Status px_SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[])
{
    CALL("fmi2SetString", GSFMU_SET_STRING,
         { gb_u64(&p->req, n); gb_put(&p->req, vr, n * sizeof *vr);
           for (size_t i = 0; i < n; i++) gb_str(&p->req, v[i]); }, );
}

/* FMU states are the server's pointers, carried as opaque 64-bit ids. */
static fmi2Status px_GetFMUstate(fmi2Component c, fmi2FMUstate *s)
{
    CALL("fmi2GetFMUstate", GSFMU_GET_STATE, { gb_u64(&p->req, (uint64_t)(uintptr_t)*s); },
         { uint64_t id = gb_get_u64(&p->resp); if (st_ <= fmi2Warning) *s = (fmi2FMUstate)(uintptr_t)id; });
}

static fmi2Status px_SetFMUstate(fmi2Component c, fmi2FMUstate s)
{
    CALL("fmi2SetFMUstate", GSFMU_SET_STATE, { gb_u64(&p->req, (uint64_t)(uintptr_t)s); }, );
}

static fmi2Status px_FreeFMUstate(fmi2Component c, fmi2FMUstate *s)
{
    if (!s || !*s)
        return fmi2OK;                /* freeing nothing is allowed */
    CALL("fmi2FreeFMUstate", GSFMU_FREE_STATE, { gb_u64(&p->req, (uint64_t)(uintptr_t)*s); },
         { if (st_ <= fmi2Warning) *s = NULL; });
}

static fmi2Status px_SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *size)
{
    CALL("fmi2SerializedFMUstateSize", GSFMU_STATE_SIZE, { gb_u64(&p->req, (uint64_t)(uintptr_t)s); },
         { uint64_t n = gb_get_u64(&p->resp); if (st_ <= fmi2Warning) *size = (size_t)n; });
}

static fmi2Status px_SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte bytes[], size_t size)
{
    CALL("fmi2SerializeFMUstate", GSFMU_SERIALIZE,
         { gb_u64(&p->req, (uint64_t)(uintptr_t)s); gb_u64(&p->req, size); },
         { uint64_t n; const void *src = gb_get_bytes(&p->resp, &n);
           if (st_ <= fmi2Warning) { if (n == size) memcpy(bytes, src, n); else st_ = fmi2Error; } });
}

static fmi2Status px_DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size, fmi2FMUstate *s)
{
    CALL("fmi2DeSerializeFMUstate", GSFMU_DESERIALIZE, { gb_bytes(&p->req, bytes, size); },
         { uint64_t id = gb_get_u64(&p->resp); if (st_ <= fmi2Warning) *s = (fmi2FMUstate)(uintptr_t)id; });
}

static fmi2Status px_GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vu[], size_t nu,
                                              const fmi2ValueReference vk[], size_t nk, const fmi2Real dvk[],
                                              fmi2Real dvu[])
{
    CALL("fmi2GetDirectionalDerivative", GSFMU_DIRECTIONAL_DERIVATIVE,
         { gb_u64(&p->req, nu); gb_put(&p->req, vu, nu * sizeof *vu); gb_u64(&p->req, nk);
           gb_put(&p->req, vk, nk * sizeof *vk); gb_put(&p->req, dvk, nk * sizeof *dvk); },
         { const void *src = gb_take(&p->resp, nu * sizeof *dvu);
           if (src && nu && st_ <= fmi2Warning) memcpy(dvu, src, nu * sizeof *dvu); });
}

static fmi2Status px_SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                             const fmi2Integer order[], const fmi2Real v[])
{
    CALL("fmi2SetRealInputDerivatives", GSFMU_SET_INPUT_DERIVATIVES,
         { gb_u64(&p->req, n); gb_put(&p->req, vr, n * sizeof *vr); gb_put(&p->req, order, n * sizeof *order);
           gb_put(&p->req, v, n * sizeof *v); }, );
}

static fmi2Status px_GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                              const fmi2Integer order[], fmi2Real v[])
{
    CALL("fmi2GetRealOutputDerivatives", GSFMU_GET_OUTPUT_DERIVATIVES,
         { gb_u64(&p->req, n); gb_put(&p->req, vr, n * sizeof *vr); gb_put(&p->req, order, n * sizeof *order); },
         { const void *src = gb_take(&p->resp, n * sizeof *v);
           if (src && n && st_ <= fmi2Warning) memcpy(v, src, n * sizeof *v); });
}

static fmi2Status px_GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status *v)
{
    CALL("fmi2GetStatus", GSFMU_GET_STATUS, { gb_i32(&p->req, k); },
         { int32_t x = gb_get_i32(&p->resp); if (st_ <= fmi2Warning) *v = (fmi2Status)x; });
}

static fmi2Status px_GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v)
{
    CALL("fmi2GetRealStatus", GSFMU_GET_REAL_STATUS, { gb_i32(&p->req, k); },
         { double x = gb_get_f64(&p->resp); if (st_ <= fmi2Warning) *v = x; });
}

static fmi2Status px_GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer *v)
{
    CALL("fmi2GetIntegerStatus", GSFMU_GET_INTEGER_STATUS, { gb_i32(&p->req, k); },
         { int32_t x = gb_get_i32(&p->resp); if (st_ <= fmi2Warning) *v = x; });
}

static fmi2Status px_GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v)
{
    CALL("fmi2GetBooleanStatus", GSFMU_GET_BOOLEAN_STATUS, { gb_i32(&p->req, k); },
         { int32_t x = gb_get_i32(&p->resp); if (st_ <= fmi2Warning) *v = x; });
}

static fmi2Status px_GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String *v)
{
    CALL("fmi2GetStringStatus", GSFMU_GET_STRING_STATUS, { gb_i32(&p->req, k); },
         { if (st_ <= fmi2Warning && !keep_strings(p, 1, v)) st_ = fmi2Error; });
}

/* Model-exchange functions: the FMUs are co-simulation only. */
static fmi2Status not_co_simulation(fmi2Component c, const char *fn)
{
    struct proxy *p = c;
    plog(p, fmi2Error, "logStatusError", "gsfmu proxy (%s): %s: this FMU supports co-simulation only",
         GSFMU_MODEL, fn);
    return fmi2Error;
}
static fmi2Status px_EnterEventMode(fmi2Component c) { return not_co_simulation(c, "fmi2EnterEventMode"); }
static fmi2Status px_NewDiscreteStates(fmi2Component c, fmi2EventInfo *i)
{ (void)i; return not_co_simulation(c, "fmi2NewDiscreteStates"); }
static fmi2Status px_EnterContinuousTimeMode(fmi2Component c)
{ return not_co_simulation(c, "fmi2EnterContinuousTimeMode"); }
static fmi2Status px_CompletedIntegratorStep(fmi2Component c, fmi2Boolean a, fmi2Boolean *b, fmi2Boolean *d)
{ (void)a; (void)b; (void)d; return not_co_simulation(c, "fmi2CompletedIntegratorStep"); }
static fmi2Status px_SetTime(fmi2Component c, fmi2Real t) { (void)t; return not_co_simulation(c, "fmi2SetTime"); }
static fmi2Status px_SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t n)
{ (void)x; (void)n; return not_co_simulation(c, "fmi2SetContinuousStates"); }
#define ME_ARRAY(px, fn) \
    static fmi2Status px(fmi2Component c, fmi2Real x[], size_t n) { (void)x; (void)n; return not_co_simulation(c, fn); }
ME_ARRAY(px_GetDerivatives, "fmi2GetDerivatives")
ME_ARRAY(px_GetEventIndicators, "fmi2GetEventIndicators")
ME_ARRAY(px_GetContinuousStates, "fmi2GetContinuousStates")
ME_ARRAY(px_GetNominalsOfContinuousStates, "fmi2GetNominalsOfContinuousStates")
#undef ME_ARRAY

static const char *types_platform(void) { return fmi2TypesPlatform; }
static const char *version(void) { return fmi2Version; }

void *gsfmu_proxy_symbol(const char *name)
{
    static const struct { const char *name; void *fn; } table[] = {
#define E(fn) {"fmi2" #fn, (void *)px_##fn}
        {"fmi2GetTypesPlatform", (void *)types_platform}, {"fmi2GetVersion", (void *)version},
        E(Instantiate), E(FreeInstance), E(SetDebugLogging), E(SetupExperiment),
        E(EnterInitializationMode), E(ExitInitializationMode), E(Terminate), E(Reset),
        E(GetReal), E(GetInteger), E(GetBoolean), E(GetString),
        E(SetReal), E(SetInteger), E(SetBoolean), E(SetString),
        E(GetFMUstate), E(SetFMUstate), E(FreeFMUstate), E(SerializedFMUstateSize),
        E(SerializeFMUstate), E(DeSerializeFMUstate), E(GetDirectionalDerivative),
        E(EnterEventMode), E(NewDiscreteStates), E(EnterContinuousTimeMode), E(CompletedIntegratorStep),
        E(SetTime), E(SetContinuousStates), E(GetDerivatives), E(GetEventIndicators),
        E(GetContinuousStates), E(GetNominalsOfContinuousStates),
        E(SetRealInputDerivatives), E(GetRealOutputDerivatives), E(DoStep), E(CancelStep),
        E(GetStatus), E(GetRealStatus), E(GetIntegerStatus), E(GetBooleanStatus), E(GetStringStatus),
#undef E
    };
    for (size_t i = 0; i < sizeof table / sizeof table[0]; i++)
        if (strcmp(table[i].name, name) == 0)
            return table[i].fn;
    return NULL;
}
