/*
 * hostload_server.c - the server process of a self-contained gsfmu FMU in proxy mode.
 *
 * A Python host without a usable numpy cannot run the FMU's code on its own interpreter,
 * and the bundled CPython cannot share that process with it.  The FMU's shim therefore
 * starts this program (binaries/linux64/<modelIdentifier>_server, built by
 * gsfmu.fmu.build.hostload.build_server) once per instance, see hostload_proxy.c:
 *
 *     <id>_server FD SHIM
 *
 * FD is this end of a socketpair, SHIM the FMU's own shim (binaries/linux64/<id>.so).  The
 * process has no Python of its own, so the shim, dlopen()ed here, starts the bundled runtime
 * exactly as in any C host.  The server then serves the FMI calls that arrive on FD
 * (hostload_wire.h) on one instance, in this process's main thread: messages the FMU logs
 * during a call are sent back before the call's result.  It exits after fmi2FreeInstance, or
 * when the host closes its end (the host exited or died); it runs in a process group of its
 * own, so a terminal's Ctrl-C reaches the host only.
 */
#define _GNU_SOURCE
#include <dirent.h>
#include <dlfcn.h>
#include <signal.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "hostload_wire.h"

static int g_fd = -1;
static struct gbuf g_out;            /* the frame being answered */
static struct gbuf g_log;            /* log frames, sent at once */
static char g_err[8192] = "";        /* why the shim could not be loaded */

/* The shim's functions (NULL when it does not export one). */
#define FN(name) static name##TYPE *f_##name
FN(fmi2Instantiate); FN(fmi2FreeInstance); FN(fmi2SetDebugLogging); FN(fmi2SetupExperiment);
FN(fmi2EnterInitializationMode); FN(fmi2ExitInitializationMode); FN(fmi2Terminate); FN(fmi2Reset);
FN(fmi2GetReal); FN(fmi2GetInteger); FN(fmi2GetBoolean); FN(fmi2GetString);
FN(fmi2SetReal); FN(fmi2SetInteger); FN(fmi2SetBoolean); FN(fmi2SetString);
FN(fmi2GetFMUstate); FN(fmi2SetFMUstate); FN(fmi2FreeFMUstate); FN(fmi2SerializedFMUstateSize);
FN(fmi2SerializeFMUstate); FN(fmi2DeSerializeFMUstate); FN(fmi2GetDirectionalDerivative);
FN(fmi2SetRealInputDerivatives); FN(fmi2GetRealOutputDerivatives); FN(fmi2DoStep); FN(fmi2CancelStep);
FN(fmi2GetStatus); FN(fmi2GetRealStatus); FN(fmi2GetIntegerStatus); FN(fmi2GetBooleanStatus);
FN(fmi2GetStringStatus);
#undef FN

static int load_shim(const char *path)
{
    void *h = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!h) {
        snprintf(g_err, sizeof g_err, "gsfmu server: cannot load %s: %s", path, dlerror());
        return 0;
    }
#define GET(name) f_##name = (name##TYPE *)dlsym(h, #name)
    GET(fmi2Instantiate); GET(fmi2FreeInstance); GET(fmi2SetDebugLogging); GET(fmi2SetupExperiment);
    GET(fmi2EnterInitializationMode); GET(fmi2ExitInitializationMode); GET(fmi2Terminate); GET(fmi2Reset);
    GET(fmi2GetReal); GET(fmi2GetInteger); GET(fmi2GetBoolean); GET(fmi2GetString);
    GET(fmi2SetReal); GET(fmi2SetInteger); GET(fmi2SetBoolean); GET(fmi2SetString);
    GET(fmi2GetFMUstate); GET(fmi2SetFMUstate); GET(fmi2FreeFMUstate); GET(fmi2SerializedFMUstateSize);
    GET(fmi2SerializeFMUstate); GET(fmi2DeSerializeFMUstate); GET(fmi2GetDirectionalDerivative);
    GET(fmi2SetRealInputDerivatives); GET(fmi2GetRealOutputDerivatives); GET(fmi2DoStep); GET(fmi2CancelStep);
    GET(fmi2GetStatus); GET(fmi2GetRealStatus); GET(fmi2GetIntegerStatus); GET(fmi2GetBooleanStatus);
    GET(fmi2GetStringStatus);
#undef GET
    if (!f_fmi2Instantiate) {
        snprintf(g_err, sizeof g_err, "gsfmu server: %s does not export fmi2Instantiate", path);
        return 0;
    }
    return 1;
}

/* Each message is sent as it is logged: the host gets them in order, before the result. */
static void send_log(fmi2String name, fmi2Status status, fmi2String category, const char *text)
{
    gb_begin(&g_log, GSFMU_LOG);
    gb_i32(&g_log, status);
    gb_str(&g_log, name);
    gb_str(&g_log, category);
    gb_str(&g_log, text);
    gb_send(g_fd, &g_log);
}

static void server_logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                          fmi2String category, fmi2String message, ...)
{
    char buf[16384];
    va_list ap;
    (void)env;
    va_start(ap, message);
    vsnprintf(buf, sizeof buf, message ? message : "", ap);
    va_end(ap);
    send_log(name, status, category, buf);
}

static void *server_alloc(size_t n, size_t size)
{
    return calloc(n, size);
}

/* ---- the FMU states this instance handed out: only those are accepted back ---- */

static fmi2FMUstate *g_states;
static size_t g_nstates, g_capstates;

static int known_state(uint64_t id)
{
    for (size_t i = 0; i < g_nstates; i++)
        if ((uint64_t)(uintptr_t)g_states[i] == id)
            return 1;
    return 0;
}

static void add_state(fmi2FMUstate s)
{
    if (!s || known_state((uint64_t)(uintptr_t)s))
        return;
    if (g_nstates == g_capstates) {
        size_t cap = g_capstates ? 2 * g_capstates : 16;
        fmi2FMUstate *p = realloc(g_states, cap * sizeof *p);
        if (!p)
            return;
        g_states = p;
        g_capstates = cap;
    }
    g_states[g_nstates++] = s;
}

static void drop_state(uint64_t id)
{
    for (size_t i = 0; i < g_nstates; i++)
        if ((uint64_t)(uintptr_t)g_states[i] == id) {
            g_states[i] = g_states[--g_nstates];
            return;
        }
}

/* The state named by id, or NULL after logging why (the caller returns fmi2Error). */
static fmi2FMUstate state_of(uint64_t id, const char *fn)
{
    if (known_state(id))
        return (fmi2FMUstate)(uintptr_t)id;
    send_log("", fmi2Error, "logStatusError", fn);
    return NULL;
}

/* ---- the calls ---------------------------------------------------------------- */

static fmi2Component g_c;                 /* the instance (one per server) */
static fmi2CallbackFunctions g_cb = {server_logger, server_alloc, free, NULL, NULL};

static void reply_status(fmi2Status st)
{
    gb_i32(&g_out, st);
}

#define NEED(fn) \
    if (!f_##fn || !g_c) { \
        reply_status(fmi2Error); \
        break; \
    }

/* Serve one request; 0 when the server should exit after answering. */
static int serve(uint32_t op, struct gbuf *in)
{
    gb_begin(&g_out, GSFMU_RESULT);
    switch (op) {
    case GSFMU_INSTANTIATE: {
        const char *name = gb_get_str(in);
        int32_t type = gb_get_i32(in);
        const char *guid = gb_get_str(in);
        const char *res = gb_get_str(in);
        int32_t visible = gb_get_i32(in), logging = gb_get_i32(in);
        if (g_err[0])
            send_log(name, fmi2Error, "logStatusError", g_err);
        else if (!g_c && !in->bad)
            g_c = f_fmi2Instantiate(name, (fmi2Type)type, guid, res, &g_cb, visible, logging);
        gb_u32(&g_out, g_c != NULL);
        break;
    }
    case GSFMU_FREE:
        if (g_c && f_fmi2FreeInstance)
            f_fmi2FreeInstance(g_c);
        g_c = NULL;
        return 0;
    case GSFMU_SET_DEBUG_LOGGING: {
        NEED(fmi2SetDebugLogging);
        int32_t on = gb_get_i32(in);
        uint64_t n = gb_get_u64(in);
        const char **cats = calloc(n ? n : 1, sizeof *cats);
        for (uint64_t i = 0; cats && i < n; i++)
            cats[i] = gb_get_str(in);
        reply_status(cats && !in->bad ? f_fmi2SetDebugLogging(g_c, on, n, cats) : fmi2Error);
        free(cats);
        break;
    }
    case GSFMU_SETUP_EXPERIMENT: {
        NEED(fmi2SetupExperiment);
        int32_t tol_def = gb_get_i32(in);
        double tol = gb_get_f64(in), t0 = gb_get_f64(in);
        int32_t stop_def = gb_get_i32(in);
        double stop = gb_get_f64(in);
        reply_status(f_fmi2SetupExperiment(g_c, tol_def, tol, t0, stop_def, stop));
        break;
    }
    case GSFMU_ENTER_INIT: NEED(fmi2EnterInitializationMode); reply_status(f_fmi2EnterInitializationMode(g_c)); break;
    case GSFMU_EXIT_INIT: NEED(fmi2ExitInitializationMode); reply_status(f_fmi2ExitInitializationMode(g_c)); break;
    case GSFMU_TERMINATE: NEED(fmi2Terminate); reply_status(f_fmi2Terminate(g_c)); break;
    case GSFMU_RESET: NEED(fmi2Reset); reply_status(f_fmi2Reset(g_c)); break;
    case GSFMU_CANCEL_STEP: NEED(fmi2CancelStep); reply_status(f_fmi2CancelStep(g_c)); break;
    case GSFMU_DO_STEP: {
        NEED(fmi2DoStep);
        double t = gb_get_f64(in), h = gb_get_f64(in);
        int32_t no_prior = gb_get_i32(in);
        reply_status(f_fmi2DoStep(g_c, t, h, no_prior));
        break;
    }
    /* get: u64 n, u32 vr[n] -> status, values; set: n, vr[n], values -> status */
#define GET_ARRAY(OP, fn, type) \
    case OP: { \
        NEED(fn); \
        uint64_t n = gb_get_u64(in); \
        const fmi2ValueReference *vr = n ? gb_take(in, n * sizeof *vr) : NULL; \
        type *v = calloc(n ? n : 1, sizeof *v); \
        fmi2Status st = v && !in->bad ? f_##fn(g_c, vr, n, v) : fmi2Error; \
        reply_status(st); \
        gb_put(&g_out, v, v ? n * sizeof *v : 0); \
        free(v); \
        break; \
    }
    GET_ARRAY(GSFMU_GET_REAL, fmi2GetReal, fmi2Real)
    GET_ARRAY(GSFMU_GET_INTEGER, fmi2GetInteger, fmi2Integer)
    GET_ARRAY(GSFMU_GET_BOOLEAN, fmi2GetBoolean, fmi2Boolean)
#undef GET_ARRAY
#define SET_ARRAY(OP, fn, type) \
    case OP: { \
        NEED(fn); \
        uint64_t n = gb_get_u64(in); \
        const fmi2ValueReference *vr = n ? gb_take(in, n * sizeof *vr) : NULL; \
        const type *v = n ? gb_take(in, n * sizeof *v) : NULL; \
        reply_status(!in->bad ? f_##fn(g_c, vr, n, v) : fmi2Error); \
        break; \
    }
    SET_ARRAY(GSFMU_SET_REAL, fmi2SetReal, fmi2Real)
    SET_ARRAY(GSFMU_SET_INTEGER, fmi2SetInteger, fmi2Integer)
    SET_ARRAY(GSFMU_SET_BOOLEAN, fmi2SetBoolean, fmi2Boolean)
#undef SET_ARRAY
    case GSFMU_GET_STRING: {
        NEED(fmi2GetString);
        uint64_t n = gb_get_u64(in);
        const fmi2ValueReference *vr = n ? gb_take(in, n * sizeof *vr) : NULL;
        fmi2String *v = calloc(n ? n : 1, sizeof *v);
        fmi2Status st = v && !in->bad ? f_fmi2GetString(g_c, vr, n, v) : fmi2Error;
        reply_status(st);
        for (uint64_t i = 0; v && i < n; i++)
            gb_str(&g_out, st <= fmi2Warning ? v[i] : NULL);
        free(v);
        break;
    }
    case GSFMU_SET_STRING: {
        NEED(fmi2SetString);
        uint64_t n = gb_get_u64(in);
        const fmi2ValueReference *vr = n ? gb_take(in, n * sizeof *vr) : NULL;
        fmi2String *v = calloc(n ? n : 1, sizeof *v);
        for (uint64_t i = 0; v && i < n; i++)
            v[i] = gb_get_str(in);
        reply_status(v && !in->bad ? f_fmi2SetString(g_c, vr, n, v) : fmi2Error);
        free(v);
        break;
    }
    case GSFMU_GET_STATE: {
        NEED(fmi2GetFMUstate);
        uint64_t id = gb_get_u64(in);
        fmi2FMUstate s = id ? state_of(id, "fmi2GetFMUstate: not an FMU state of this instance") : NULL;
        fmi2Status st = (id && !s) ? fmi2Error : f_fmi2GetFMUstate(g_c, &s);
        if (st <= fmi2Warning)
            add_state(s);
        reply_status(st);
        gb_u64(&g_out, (uint64_t)(uintptr_t)s);
        break;
    }
    case GSFMU_SET_STATE: {
        NEED(fmi2SetFMUstate);
        fmi2FMUstate s = state_of(gb_get_u64(in), "fmi2SetFMUstate: not an FMU state of this instance");
        reply_status(s ? f_fmi2SetFMUstate(g_c, s) : fmi2Error);
        break;
    }
    case GSFMU_FREE_STATE: {
        NEED(fmi2FreeFMUstate);
        uint64_t id = gb_get_u64(in);
        fmi2FMUstate s = state_of(id, "fmi2FreeFMUstate: not an FMU state of this instance");
        fmi2Status st = s ? f_fmi2FreeFMUstate(g_c, &s) : fmi2Error;
        if (st <= fmi2Warning)
            drop_state(id);
        reply_status(st);
        break;
    }
    case GSFMU_STATE_SIZE: {
        NEED(fmi2SerializedFMUstateSize);
        fmi2FMUstate s = state_of(gb_get_u64(in), "fmi2SerializedFMUstateSize: not an FMU state of this instance");
        size_t size = 0;
        reply_status(s ? f_fmi2SerializedFMUstateSize(g_c, s, &size) : fmi2Error);
        gb_u64(&g_out, size);
        break;
    }
    case GSFMU_SERIALIZE: {
        NEED(fmi2SerializeFMUstate);
        fmi2FMUstate s = state_of(gb_get_u64(in), "fmi2SerializeFMUstate: not an FMU state of this instance");
        uint64_t size = gb_get_u64(in);
        fmi2Byte *bytes = malloc(size ? size : 1);
        fmi2Status st = s && bytes ? f_fmi2SerializeFMUstate(g_c, s, bytes, size) : fmi2Error;
        reply_status(st);
        gb_bytes(&g_out, bytes, st <= fmi2Warning && bytes ? size : 0);
        free(bytes);
        break;
    }
    case GSFMU_DESERIALIZE: {
        NEED(fmi2DeSerializeFMUstate);
        uint64_t size;
        const fmi2Byte *bytes = gb_get_bytes(in, &size);
        fmi2FMUstate s = NULL;
        fmi2Status st = in->bad ? fmi2Error : f_fmi2DeSerializeFMUstate(g_c, bytes, size, &s);
        if (st <= fmi2Warning)
            add_state(s);
        reply_status(st);
        gb_u64(&g_out, (uint64_t)(uintptr_t)s);
        break;
    }
    case GSFMU_DIRECTIONAL_DERIVATIVE: {
        NEED(fmi2GetDirectionalDerivative);
        uint64_t nu = gb_get_u64(in);
        const fmi2ValueReference *vu = nu ? gb_take(in, nu * sizeof *vu) : NULL;
        uint64_t nk = gb_get_u64(in);
        const fmi2ValueReference *vk = nk ? gb_take(in, nk * sizeof *vk) : NULL;
        const fmi2Real *dvk = nk ? gb_take(in, nk * sizeof *dvk) : NULL;
        fmi2Real *dvu = calloc(nu ? nu : 1, sizeof *dvu);
        reply_status(dvu && !in->bad ? f_fmi2GetDirectionalDerivative(g_c, vu, nu, vk, nk, dvk, dvu) : fmi2Error);
        gb_put(&g_out, dvu, dvu ? nu * sizeof *dvu : 0);
        free(dvu);
        break;
    }
    case GSFMU_SET_INPUT_DERIVATIVES: {
        NEED(fmi2SetRealInputDerivatives);
        uint64_t n = gb_get_u64(in);
        const fmi2ValueReference *vr = n ? gb_take(in, n * sizeof *vr) : NULL;
        const fmi2Integer *order = n ? gb_take(in, n * sizeof *order) : NULL;
        const fmi2Real *v = n ? gb_take(in, n * sizeof *v) : NULL;
        reply_status(!in->bad ? f_fmi2SetRealInputDerivatives(g_c, vr, n, order, v) : fmi2Error);
        break;
    }
    case GSFMU_GET_OUTPUT_DERIVATIVES: {
        NEED(fmi2GetRealOutputDerivatives);
        uint64_t n = gb_get_u64(in);
        const fmi2ValueReference *vr = n ? gb_take(in, n * sizeof *vr) : NULL;
        const fmi2Integer *order = n ? gb_take(in, n * sizeof *order) : NULL;
        fmi2Real *v = calloc(n ? n : 1, sizeof *v);
        reply_status(v && !in->bad ? f_fmi2GetRealOutputDerivatives(g_c, vr, n, order, v) : fmi2Error);
        gb_put(&g_out, v, v ? n * sizeof *v : 0);
        free(v);
        break;
    }
    /* status inquiries: i32 kind -> status, value */
    case GSFMU_GET_STATUS: {
        NEED(fmi2GetStatus);
        fmi2Status v = fmi2OK;
        reply_status(f_fmi2GetStatus(g_c, (fmi2StatusKind)gb_get_i32(in), &v));
        gb_i32(&g_out, v);
        break;
    }
    case GSFMU_GET_REAL_STATUS: {
        NEED(fmi2GetRealStatus);
        fmi2Real v = 0;
        reply_status(f_fmi2GetRealStatus(g_c, (fmi2StatusKind)gb_get_i32(in), &v));
        gb_f64(&g_out, v);
        break;
    }
    case GSFMU_GET_INTEGER_STATUS: {
        NEED(fmi2GetIntegerStatus);
        fmi2Integer v = 0;
        reply_status(f_fmi2GetIntegerStatus(g_c, (fmi2StatusKind)gb_get_i32(in), &v));
        gb_i32(&g_out, v);
        break;
    }
    case GSFMU_GET_BOOLEAN_STATUS: {
        NEED(fmi2GetBooleanStatus);
        fmi2Boolean v = fmi2False;
        reply_status(f_fmi2GetBooleanStatus(g_c, (fmi2StatusKind)gb_get_i32(in), &v));
        gb_i32(&g_out, v);
        break;
    }
    case GSFMU_GET_STRING_STATUS: {
        NEED(fmi2GetStringStatus);
        fmi2String v = NULL;
        fmi2Status st = f_fmi2GetStringStatus(g_c, (fmi2StatusKind)gb_get_i32(in), &v);
        reply_status(st);
        gb_str(&g_out, st <= fmi2Warning ? v : NULL);
        break;
    }
    default:
        send_log("", fmi2Error, "logStatusError", "gsfmu server: unknown request");
        reply_status(fmi2Error);
    }
    return 1;
}

/* Descriptors the host left open without FD_CLOEXEC are not the server's business. */
static void close_inherited(void)
{
    DIR *d = opendir("/proc/self/fd");
    if (!d)
        return;
    int self = dirfd(d);
    struct dirent *e;
    while ((e = readdir(d)) != NULL) {
        int fd = atoi(e->d_name);
        if (e->d_name[0] >= '0' && e->d_name[0] <= '9' && fd > 2 && fd != g_fd && fd != self)
            close(fd);
    }
    closedir(d);
}

int main(int argc, char **argv)
{
    if (argc != 3) {
        fprintf(stderr, "usage: %s FD SHIM (started by a gsfmu FMU's shim, not by hand)\n", argv[0]);
        return 2;
    }
    g_fd = atoi(argv[1]);
    signal(SIGPIPE, SIG_IGN);
    close_inherited();
    load_shim(argv[2]);
    struct gbuf in = {0};
    uint32_t op;
    int more = 1;
    while (more && gb_recv(g_fd, &in, &op)) {
        more = serve(op, &in);
        if (!gb_send(g_fd, &g_out))
            break;
    }
    if (g_c && f_fmi2FreeInstance)       /* the host went away without freeing the instance */
        f_fmi2FreeInstance(g_c);
    close(g_fd);
    return 0;
}
