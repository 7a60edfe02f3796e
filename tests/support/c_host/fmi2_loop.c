/*
 * fmi2_loop.c - a fixed-sequence FMI 2.0 co-simulation master in C (no Python), for
 * running the gsfmu FMUs' closed loop where no Python is installed.
 *
 *   fmi2_loop <spec file>
 *
 * The spec (written by tests/support/loop_spec.py) is line based, fields separated by tabs:
 *   fmu     NAME  UNZIPPED_DIR  MODEL_IDENTIFIER  GUID   slaves, in Gauss-Seidel order
 *   real    NAME  VR  VALUE        set between enter and exit of initialization
 *   integer NAME  VR  VALUE
 *   boolean NAME  VR  0|1
 *   string  NAME  VR  TEXT
 *   conn    SRC  SRC_VR  DST  DST_VR   a Real connection
 *   record  NAME  VR               printed after every step
 *   start   T0
 *   step    H                      one macro step (as many lines as steps)
 * Every macro step goes slave by slave: read the slave's connected inputs from their
 * sources' current outputs, set them, doStep(t, h); then t += h and one line
 * "t,v1,v2,..." (%.17g) of the recorded values is printed.  Each FMU is dlopen()ed with
 * RTLD_NOW | RTLD_LOCAL (like FMUComplianceChecker).  Exits non-zero on any failure.
 * Build: gcc -I<fmpy>/c-code fmi2_loop.c -o fmi2_loop -ldl
 */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#define MAXS 8
#define MAXC 256

struct slave {
    char name[64];
    void *lib;
    fmi2Component c;
    fmi2SetRealTYPE *set_real;
    fmi2GetRealTYPE *get_real;
    fmi2SetIntegerTYPE *set_integer;
    fmi2SetBooleanTYPE *set_boolean;
    fmi2SetStringTYPE *set_string;
    fmi2DoStepTYPE *do_step;
    fmi2TerminateTYPE *terminate;
    fmi2FreeInstanceTYPE *free_instance;
    fmi2ExitInitializationModeTYPE *exit_init;
};
struct conn { int src, dst; fmi2ValueReference src_vr, dst_vr; };
struct rec { int slave; fmi2ValueReference vr; };

static struct slave S[MAXS];
static int n_slaves;
static struct conn C[MAXC];
static int n_conns;
static struct rec R[MAXC];
static int n_recs;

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

static void die(const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    fputs("fmi2_loop: ", stderr);
    vfprintf(stderr, fmt, ap);
    va_end(ap);
    fputc('\n', stderr);
    exit(4);
}

static void *sym(struct slave *s, const char *name)
{
    void *p = dlsym(s->lib, name);
    if (!p)
        die("%s: missing symbol %s", s->name, name);
    return p;
}

static int slave_index(const char *name)
{
    for (int i = 0; i < n_slaves; i++)
        if (!strcmp(S[i].name, name))
            return i;
    die("unknown slave %s", name);
    return -1;
}

#define CHECK(what, call) do { \
        fmi2Status s_ = (call); \
        if (s_ != fmi2OK) \
            die("%s returned status %d", what, (int)s_); \
    } while (0)

static fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};

static void load(char *name, char *dir, char *mid, char *guid)
{
    if (n_slaves == MAXS)
        die("too many slaves");
    struct slave *s = &S[n_slaves++];
    char path[4096], resources[4096];
    snprintf(s->name, sizeof s->name, "%s", name);
    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", dir, mid);
    snprintf(resources, sizeof resources, "file://%s/resources", dir);
    s->lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!s->lib)
        die("dlopen %s failed: %s", path, dlerror());
    fmi2InstantiateTYPE *instantiate = (fmi2InstantiateTYPE *)sym(s, "fmi2Instantiate");
    fmi2SetupExperimentTYPE *setup = (fmi2SetupExperimentTYPE *)sym(s, "fmi2SetupExperiment");
    fmi2EnterInitializationModeTYPE *enter_init =
        (fmi2EnterInitializationModeTYPE *)sym(s, "fmi2EnterInitializationMode");
    s->exit_init = (fmi2ExitInitializationModeTYPE *)sym(s, "fmi2ExitInitializationMode");
    s->set_real = (fmi2SetRealTYPE *)sym(s, "fmi2SetReal");
    s->get_real = (fmi2GetRealTYPE *)sym(s, "fmi2GetReal");
    s->set_integer = (fmi2SetIntegerTYPE *)sym(s, "fmi2SetInteger");
    s->set_boolean = (fmi2SetBooleanTYPE *)sym(s, "fmi2SetBoolean");
    s->set_string = (fmi2SetStringTYPE *)sym(s, "fmi2SetString");
    s->do_step = (fmi2DoStepTYPE *)sym(s, "fmi2DoStep");
    s->terminate = (fmi2TerminateTYPE *)sym(s, "fmi2Terminate");
    s->free_instance = (fmi2FreeInstanceTYPE *)sym(s, "fmi2FreeInstance");
    s->c = instantiate(s->name, fmi2CoSimulation, guid, resources, &cb, fmi2False, fmi2False);
    if (!s->c)
        die("%s: fmi2Instantiate returned NULL", s->name);
    CHECK("fmi2SetupExperiment", setup(s->c, fmi2False, 0.0, 0.0, fmi2False, 0.0));
    CHECK("fmi2EnterInitializationMode", enter_init(s->c));
}

int main(int argc, char **argv)
{
    if (argc != 2) {
        fprintf(stderr, "usage: %s <spec file>\n", argv[0]);
        return 2;
    }
    FILE *f = fopen(argv[1], "r");
    if (!f) {
        perror(argv[1]);
        return 2;
    }
    char line[8192];
    int initialized = 0;
    double t = 0.0;
    while (fgets(line, sizeof line, f)) {
        line[strcspn(line, "\r\n")] = 0;
        char *field[6] = {0};
        int nf = 0;
        for (char *tok = strtok(line, "\t"); tok && nf < 6; tok = strtok(NULL, "\t"))
            field[nf++] = tok;
        if (nf == 0 || field[0][0] == '#')
            continue;
        const char *kind = field[0];
        if (!strcmp(kind, "fmu") && nf == 5) {
            load(field[1], field[2], field[3], field[4]);
        } else if (!strcmp(kind, "real") && nf == 4) {
            struct slave *s = &S[slave_index(field[1])];
            fmi2ValueReference vr = (fmi2ValueReference)strtoul(field[2], NULL, 10);
            fmi2Real v = strtod(field[3], NULL);
            CHECK("fmi2SetReal", s->set_real(s->c, &vr, 1, &v));
        } else if (!strcmp(kind, "integer") && nf == 4) {
            struct slave *s = &S[slave_index(field[1])];
            fmi2ValueReference vr = (fmi2ValueReference)strtoul(field[2], NULL, 10);
            fmi2Integer v = (fmi2Integer)strtol(field[3], NULL, 10);
            CHECK("fmi2SetInteger", s->set_integer(s->c, &vr, 1, &v));
        } else if (!strcmp(kind, "boolean") && nf == 4) {
            struct slave *s = &S[slave_index(field[1])];
            fmi2ValueReference vr = (fmi2ValueReference)strtoul(field[2], NULL, 10);
            fmi2Boolean v = strtol(field[3], NULL, 10) ? fmi2True : fmi2False;
            CHECK("fmi2SetBoolean", s->set_boolean(s->c, &vr, 1, &v));
        } else if (!strcmp(kind, "string") && nf >= 3) {
            struct slave *s = &S[slave_index(field[1])];
            fmi2ValueReference vr = (fmi2ValueReference)strtoul(field[2], NULL, 10);
            fmi2String v = nf == 4 ? field[3] : "";
            CHECK("fmi2SetString", s->set_string(s->c, &vr, 1, &v));
        } else if (!strcmp(kind, "conn") && nf == 5 && n_conns < MAXC) {
            C[n_conns++] = (struct conn){slave_index(field[1]), slave_index(field[3]),
                                         (fmi2ValueReference)strtoul(field[2], NULL, 10),
                                         (fmi2ValueReference)strtoul(field[4], NULL, 10)};
        } else if (!strcmp(kind, "record") && nf == 3 && n_recs < MAXC) {
            R[n_recs++] = (struct rec){slave_index(field[1]), (fmi2ValueReference)strtoul(field[2], NULL, 10)};
        } else if (!strcmp(kind, "start") && nf == 2) {
            t = strtod(field[1], NULL);
        } else if (!strcmp(kind, "step") && nf == 2) {
            double h = strtod(field[1], NULL);
            if (!initialized) {
                for (int i = 0; i < n_slaves; i++)
                    CHECK("fmi2ExitInitializationMode", S[i].exit_init(S[i].c));
                initialized = 1;
            }
            for (int i = 0; i < n_slaves; i++) {
                for (int k = 0; k < n_conns; k++) {
                    if (C[k].dst != i)
                        continue;
                    fmi2Real v;
                    struct slave *src = &S[C[k].src];
                    CHECK("fmi2GetReal", src->get_real(src->c, &C[k].src_vr, 1, &v));
                    CHECK("fmi2SetReal", S[i].set_real(S[i].c, &C[k].dst_vr, 1, &v));
                }
                CHECK("fmi2DoStep", S[i].do_step(S[i].c, t, h, fmi2True));
            }
            t += h;
            printf("%.17g", t);
            for (int k = 0; k < n_recs; k++) {
                fmi2Real v;
                struct slave *s = &S[R[k].slave];
                CHECK("fmi2GetReal", s->get_real(s->c, &R[k].vr, 1, &v));
                printf(",%.17g", v);
            }
            putchar('\n');
        } else {
            die("bad spec line starting with '%s' (%d fields)", kind, nf);
        }
    }
    fclose(f);
    for (int i = 0; i < n_slaves; i++) {
        CHECK("fmi2Terminate", S[i].terminate(S[i].c));
        S[i].free_instance(S[i].c);
    }
    return 0;
}
