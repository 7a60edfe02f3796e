/*
 * fmi2_tool.c - an FMI 2.0 co-simulation host (no Python) that calls an FMU the way
 * third-party tools (FMUComplianceChecker, fmusim) do, including the corner cases of the
 * standard, and prints what it sees, one "key value..." line per observation, for the
 * tests to judge.
 *
 *   fmi2_tool <unzipped_fmu_dir> <modelIdentifier> <guid> <mode> [mode arguments]
 *
 * Modes (VR: a value reference; every "set" happens before fmi2EnterInitializationMode):
 *   steps H STOP [setb VR 0|1] [retry H2]
 *       fmuCheck's stepping loop: doStep(t, H) until t >= STOP; after a doStep that is not
 *       fmi2OK, p_fmi2GetBooleanStatus(fmi2Terminated) and stop if it says true; with retry,
 *       a discarded step is retried once with H2.  Also prints p_fmi2GetStatus(fmi2DoStepStatus),
 *       p_fmi2GetRealStatus(fmi2LastSuccessfulTime) and a kind each status getter does not have.
 *   instantiate GUID TYPE RESOURCE_URI
 *       one fmi2Instantiate (TYPE 0: model exchange, 1: co-simulation); "instance NULL" or
 *       "instance OK".  The host's logger prints to stderr.
 *   nulls STRING_VR
 *       NULL and invalid arguments: p_fmi2FreeFMUstate(NULL), of *state == NULL,
 *       p_fmi2SetFMUstate(NULL), fmi2SetString of NULL and of bytes that are not UTF-8.
 *   states OUT_VR
 *       fmi2GetFMUstate into an existing state: the handle, and the output restored.
 *   cycles WARM N
 *       N instantiate / setup / initialize / one step / free cycles after WARM of them:
 *       "rss BEFORE AFTER" in kB (VmRSS of /proc/self/status, not a high-water mark).
 *   statecycles WARM N
 *       the same for fmi2GetFMUstate (new), fmi2SetFMUstate, fmi2GetFMUstate (update),
 *       fmi2SerializedFMUstateSize, fmi2SerializeFMUstate, fmi2DeSerializeFMUstate (into
 *       the state), fmi2FreeFMUstate, on one instance.
 *   setreal VR VALUE
 *       fmi2SetReal before initialization: "status S".
 * The resource location is file://<dir>/resources.  Exits 0 unless the FMU cannot be
 * loaded or a call needed to reach the tested one fails (exit 4, reason on stderr).
 * Build: gcc -I<fmpy>/c-code fmi2_tool.c -o fmi2_tool -ldl
 */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...)
{
    va_list ap;
    (void)env;
    fprintf(stderr, "[%s|%d|%s] ", name ? name : "?", (int)status, category ? category : "");
    va_start(ap, message);
    vfprintf(stderr, message, ap);
    va_end(ap);
    fputc('\n', stderr);
}

static fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
static void *lib;
static const char *guid;
static char resources[4200];

#define F(name) static name##TYPE *p_##name
F(fmi2Instantiate); F(fmi2FreeInstance); F(fmi2SetupExperiment);
F(fmi2EnterInitializationMode); F(fmi2ExitInitializationMode); F(fmi2Terminate);
F(fmi2SetReal); F(fmi2GetReal); F(fmi2SetBoolean); F(fmi2SetString); F(fmi2DoStep);
F(fmi2GetFMUstate); F(fmi2SetFMUstate); F(fmi2FreeFMUstate);
F(fmi2SerializedFMUstateSize); F(fmi2SerializeFMUstate); F(fmi2DeSerializeFMUstate);
F(fmi2GetStatus); F(fmi2GetRealStatus); F(fmi2GetIntegerStatus); F(fmi2GetBooleanStatus);
F(fmi2GetStringStatus);
#undef F

static void die(const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    fputs("fmi2_tool: ", stderr);
    vfprintf(stderr, fmt, ap);
    va_end(ap);
    fputc('\n', stderr);
    exit(4);
}

static void *sym(const char *name)
{
    void *p = dlsym(lib, name);
    if (!p)
        die("missing symbol %s", name);
    return p;
}

#define CHECK(call) do { \
        fmi2Status s_ = (call); \
        if (s_ != fmi2OK) \
            die("%s returned status %d", #call, (int)s_); \
    } while (0)

static fmi2Component instance(void)
{
    fmi2Component c = p_fmi2Instantiate("tool", fmi2CoSimulation, guid, resources, &cb, fmi2False, fmi2False);
    if (!c)
        die("fmi2Instantiate returned NULL");
    CHECK(p_fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0));
    return c;
}

static void initialize(fmi2Component c)
{
    CHECK(p_fmi2EnterInitializationMode(c));
    CHECK(p_fmi2ExitInitializationMode(c));
}

static long rss_kb(void)
{
    char line[256];
    long kb = -1;
    FILE *f = fopen("/proc/self/status", "r");
    if (!f)
        die("cannot read /proc/self/status");
    while (fgets(line, sizeof line, f))
        if (strncmp(line, "VmRSS:", 6) == 0)
            kb = strtol(line + 6, NULL, 10);
    fclose(f);
    return kb;
}

static int steps(int argc, char **argv)
{
    if (argc < 2)
        die("steps H STOP [setb VR 0|1] [retry H2]");
    double h = strtod(argv[0], NULL), stop = strtod(argv[1], NULL), retry = 0.0;
    fmi2Component c = instance();
    for (int i = 2; i < argc; i++) {
        if (!strcmp(argv[i], "setb") && i + 2 < argc) {
            fmi2ValueReference vr = (fmi2ValueReference)strtoul(argv[i + 1], NULL, 10);
            fmi2Boolean b = atoi(argv[i + 2]) ? fmi2True : fmi2False;
            CHECK(p_fmi2SetBoolean(c, &vr, 1, &b));
            i += 2;
        } else if (!strcmp(argv[i], "retry") && i + 1 < argc) {
            retry = strtod(argv[++i], NULL);
        } else {
            die("bad argument %s", argv[i]);
        }
    }
    initialize(c);
    double t = 0.0;
    long n_ok = 0;
    while (t < stop - 1e-9 * stop) {
        fmi2Status st = p_fmi2DoStep(c, t, h, fmi2True);
        if (st == fmi2OK) {
            t += h;
            n_ok++;
            continue;
        }
        printf("dostep %.17g %d\n", t, (int)st);
        fmi2Boolean terminated = 42;             /* neither fmi2True nor fmi2False */
        fmi2Status bs = p_fmi2GetBooleanStatus(c, fmi2Terminated, &terminated);
        printf("terminated %d %d\n", (int)bs, (int)terminated);
        fmi2Status ds = fmi2Pending, gs = p_fmi2GetStatus(c, fmi2DoStepStatus, &ds);
        printf("dostepstatus %d %d\n", (int)gs, (int)ds);
        fmi2Real last = -1.0;
        fmi2Status ls = p_fmi2GetRealStatus(c, fmi2LastSuccessfulTime, &last);
        printf("lastsuccessful %d %.17g\n", (int)ls, last);
        fmi2Boolean other_b = 42;
        fmi2Integer other_i = 42;
        fmi2String other_s = NULL;
        printf("otherkinds %d %d %d %d\n", (int)p_fmi2GetBooleanStatus(c, fmi2DoStepStatus, &other_b),
               (int)p_fmi2GetStatus(c, fmi2Terminated, &ds), (int)p_fmi2GetIntegerStatus(c, fmi2Terminated, &other_i),
               (int)p_fmi2GetStringStatus(c, fmi2PendingStatus, &other_s));
        if (bs == fmi2OK && terminated == fmi2True)
            break;                               /* what the tools do: the simulation ends */
        if (st == fmi2Discard && retry > 0.0) {
            fmi2Status rs = p_fmi2DoStep(c, t, retry, fmi2True);
            printf("retry %.17g %d\n", t, (int)rs);
            if (rs != fmi2OK)
                break;
            t += retry;
            n_ok++;
        } else {
            break;
        }
    }
    printf("end %.17g %ld\n", t, n_ok);
    p_fmi2Terminate(c);
    p_fmi2FreeInstance(c);
    return 0;
}

static int instantiate(int argc, char **argv)
{
    if (argc < 3)
        die("instantiate GUID TYPE RESOURCE_URI");
    fmi2Component c = p_fmi2Instantiate("tool", (fmi2Type)atoi(argv[1]), argv[0], argv[2], &cb, fmi2False,
                                      fmi2False);
    printf("instance %s\n", c ? "OK" : "NULL");
    if (c)
        p_fmi2FreeInstance(c);
    return 0;
}

static int nulls(int argc, char **argv)
{
    if (argc < 1)
        die("nulls STRING_VR");
    fmi2ValueReference vr = (fmi2ValueReference)strtoul(argv[0], NULL, 10);
    fmi2Component c = instance();
    fmi2FMUstate state = NULL;
    printf("free_null_pointer %d\n", (int)p_fmi2FreeFMUstate(c, NULL));
    printf("free_null_state %d\n", (int)p_fmi2FreeFMUstate(c, &state));
    printf("set_null_state %d\n", (int)p_fmi2SetFMUstate(c, NULL));
    fmi2String null_string = NULL, bad_utf8 = "caf\xe9";
    printf("setstring_null %d\n", (int)p_fmi2SetString(c, &vr, 1, &null_string));
    printf("setstring_not_utf8 %d\n", (int)p_fmi2SetString(c, &vr, 1, &bad_utf8));
    initialize(c);                               /* the instance survived all of them */
    printf("step_after %d\n", (int)p_fmi2DoStep(c, 0.0, 0.01, fmi2True));
    p_fmi2FreeInstance(c);
    return 0;
}

static int states(int argc, char **argv)
{
    if (argc < 1)
        die("states OUT_VR");
    fmi2ValueReference vr = (fmi2ValueReference)strtoul(argv[0], NULL, 10);
    fmi2Component c = instance();
    initialize(c);
    fmi2FMUstate state = NULL;
    fmi2Real y0, y1, y2, y_restored;
    double t = 0.0, h = 0.05;
    CHECK(p_fmi2GetFMUstate(c, &state));
    fmi2FMUstate first = state;
    CHECK(p_fmi2GetReal(c, &vr, 1, &y0));
    for (int k = 0; k < 10; k++, t += h)
        CHECK(p_fmi2DoStep(c, t, h, fmi2False));
    CHECK(p_fmi2GetReal(c, &vr, 1, &y1));
    CHECK(p_fmi2GetFMUstate(c, &state));           /* into the existing state: updates it */
    double t_saved = t;
    printf("same_handle %d\n", state == first);
    for (int k = 0; k < 10; k++, t += h)
        CHECK(p_fmi2DoStep(c, t, h, fmi2False));
    CHECK(p_fmi2GetReal(c, &vr, 1, &y2));
    CHECK(p_fmi2SetFMUstate(c, state));
    CHECK(p_fmi2GetReal(c, &vr, 1, &y_restored));
    printf("values %.17g %.17g %.17g %.17g\n", y0, y1, y2, y_restored);
    /* The same steps again from the restored state give the same value. */
    t = t_saved;
    for (int k = 0; k < 10; k++, t += h)
        CHECK(p_fmi2DoStep(c, t, h, fmi2False));
    CHECK(p_fmi2GetReal(c, &vr, 1, &y_restored));
    printf("replayed %.17g\n", y_restored);
    CHECK(p_fmi2FreeFMUstate(c, &state));
    printf("freed_is_null %d\n", state == NULL);
    p_fmi2FreeInstance(c);
    return 0;
}

static void one_cycle(void)
{
    fmi2Component c = instance();
    initialize(c);
    CHECK(p_fmi2DoStep(c, 0.0, 0.01, fmi2True));
    CHECK(p_fmi2Terminate(c));
    p_fmi2FreeInstance(c);
}

static void one_state_cycle(fmi2Component c, fmi2Byte *buf, size_t cap)
{
    fmi2FMUstate s = NULL;
    size_t n = 0;
    CHECK(p_fmi2GetFMUstate(c, &s));
    CHECK(p_fmi2SetFMUstate(c, s));
    CHECK(p_fmi2GetFMUstate(c, &s));
    CHECK(p_fmi2SerializedFMUstateSize(c, s, &n));
    if (n > cap)
        die("serialized state of %zu bytes", n);
    CHECK(p_fmi2SerializeFMUstate(c, s, buf, n));
    CHECK(p_fmi2DeSerializeFMUstate(c, buf, n, &s));
    CHECK(p_fmi2SetFMUstate(c, s));
    CHECK(p_fmi2FreeFMUstate(c, &s));
}

static int cycles(int argc, char **argv, int of_states)
{
    if (argc < 2)
        die("cycles WARM N");
    long warm = strtol(argv[0], NULL, 10), n = strtol(argv[1], NULL, 10);
    static fmi2Byte buf[1 << 20];
    fmi2Component c = of_states ? instance() : NULL;
    if (c) {
        initialize(c);
        CHECK(p_fmi2DoStep(c, 0.0, 0.01, fmi2True));
    }
    for (long k = 0; k < warm; k++)
        c ? one_state_cycle(c, buf, sizeof buf) : one_cycle();
    long before = rss_kb();
    for (long k = 0; k < n; k++)
        c ? one_state_cycle(c, buf, sizeof buf) : one_cycle();
    long after = rss_kb();
    printf("rss %ld %ld\n", before, after);
    if (c)
        p_fmi2FreeInstance(c);
    return 0;
}

static int setreal(int argc, char **argv)
{
    if (argc < 2)
        die("setreal VR VALUE");
    fmi2ValueReference vr = (fmi2ValueReference)strtoul(argv[0], NULL, 10);
    fmi2Real v = strtod(argv[1], NULL);
    fmi2Component c = instance();
    printf("status %d\n", (int)p_fmi2SetReal(c, &vr, 1, &v));
    p_fmi2FreeInstance(c);
    return 0;
}

int main(int argc, char **argv)
{
    if (argc < 5) {
        fprintf(stderr, "usage: %s <fmu_dir> <modelIdentifier> <guid> <mode> [arguments]\n", argv[0]);
        return 2;
    }
    char path[4200];
    guid = argv[3];
    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", argv[1], argv[2]);
    snprintf(resources, sizeof resources, "file://%s/resources", argv[1]);
    lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib)
        die("dlopen failed: %s", dlerror());
#define R(name) p_##name = (name##TYPE *)sym(#name)
    R(fmi2Instantiate); R(fmi2FreeInstance); R(fmi2SetupExperiment);
    R(fmi2EnterInitializationMode); R(fmi2ExitInitializationMode); R(fmi2Terminate);
    R(fmi2SetReal); R(fmi2GetReal); R(fmi2SetBoolean); R(fmi2SetString); R(fmi2DoStep);
    R(fmi2GetFMUstate); R(fmi2SetFMUstate); R(fmi2FreeFMUstate);
    R(fmi2SerializedFMUstateSize); R(fmi2SerializeFMUstate); R(fmi2DeSerializeFMUstate);
    R(fmi2GetStatus); R(fmi2GetRealStatus); R(fmi2GetIntegerStatus); R(fmi2GetBooleanStatus);
    R(fmi2GetStringStatus);
#undef R
    setvbuf(stdout, NULL, _IOLBF, 0);
    const char *mode = argv[4];
    int n = argc - 5;
    char **args = argv + 5;
    if (!strcmp(mode, "steps"))
        return steps(n, args);
    if (!strcmp(mode, "instantiate"))
        return instantiate(n, args);
    if (!strcmp(mode, "nulls"))
        return nulls(n, args);
    if (!strcmp(mode, "states"))
        return states(n, args);
    if (!strcmp(mode, "cycles"))
        return cycles(n, args, 0);
    if (!strcmp(mode, "statecycles"))
        return cycles(n, args, 1);
    if (!strcmp(mode, "setreal"))
        return setreal(n, args);
    die("unknown mode %s", mode);
    return 2;
}
