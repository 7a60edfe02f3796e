/*
 * fmi2_host.c - minimal generic FMI 2.0 co-simulation host (no Python).
 *
 *   fmi2_host <unzipped_fmu_dir> <modelIdentifier> <guid> <n_steps> <step_size>
 *             [--set VR=VALUE ...] [--get VR ...]
 *
 * dlopen()s <dir>/binaries/linux64/<modelIdentifier>.so with RTLD_NOW|RTLD_LOCAL
 * (like FMUComplianceChecker), applies the --set values (fmi2SetReal) before
 * initialization, runs n_steps of fmi2DoStep and prints "t,v1,v2,..." (%.17g) of
 * the --get value references after each step.  Exits non-zero on any failure.
 * Build: gcc -I<fmpy>/c-code fmi2_host.c -o fmi2_host -ldl
 */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#define MAXV 64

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

static void *lib;

static void *sym(const char *name)
{
    void *p = dlsym(lib, name);
    if (!p) {
        fprintf(stderr, "fmi2_host: missing symbol %s\n", name);
        exit(3);
    }
    return p;
}

#define CHECK(call) do { \
        fmi2Status s_ = (call); \
        if (s_ != fmi2OK) { \
            fprintf(stderr, "fmi2_host: %s returned status %d\n", #call, (int)s_); \
            exit(4); \
        } } while (0)

int main(int argc, char **argv)
{
    if (argc < 6) {
        fprintf(stderr, "usage: %s <fmu_dir> <modelIdentifier> <guid> <n_steps> <step_size>"
                        " [--set VR=VALUE ...] [--get VR ...]\n", argv[0]);
        return 2;
    }
    const char *dir = argv[1], *mid = argv[2], *guid = argv[3];
    long n_steps = strtol(argv[4], NULL, 10);
    double h = strtod(argv[5], NULL);

    fmi2ValueReference set_vr[MAXV], get_vr[MAXV];
    fmi2Real set_val[MAXV], get_val[MAXV];
    size_t n_set = 0, n_get = 0;
    for (int i = 6; i < argc; i++) {
        if (!strcmp(argv[i], "--set") && i + 1 < argc && n_set < MAXV) {
            char *eq = strchr(argv[++i], '=');
            if (!eq) { fprintf(stderr, "fmi2_host: bad --set %s\n", argv[i]); return 2; }
            set_vr[n_set] = (fmi2ValueReference)strtoul(argv[i], NULL, 10);
            set_val[n_set++] = strtod(eq + 1, NULL);
        } else if (!strcmp(argv[i], "--get") && i + 1 < argc && n_get < MAXV) {
            get_vr[n_get++] = (fmi2ValueReference)strtoul(argv[++i], NULL, 10);
        } else {
            fprintf(stderr, "fmi2_host: bad argument %s\n", argv[i]);
            return 2;
        }
    }

    char path[4096], resources[4096];
    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", dir, mid);
    snprintf(resources, sizeof resources, "file://%s/resources", dir);
    lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, "fmi2_host: dlopen failed: %s\n", dlerror());
        return 3;
    }

    fmi2InstantiateTYPE *instantiate = (fmi2InstantiateTYPE *)sym("fmi2Instantiate");
    fmi2SetupExperimentTYPE *setup = (fmi2SetupExperimentTYPE *)sym("fmi2SetupExperiment");
    fmi2EnterInitializationModeTYPE *enter_init =
        (fmi2EnterInitializationModeTYPE *)sym("fmi2EnterInitializationMode");
    fmi2ExitInitializationModeTYPE *exit_init =
        (fmi2ExitInitializationModeTYPE *)sym("fmi2ExitInitializationMode");
    fmi2SetRealTYPE *set_real = (fmi2SetRealTYPE *)sym("fmi2SetReal");
    fmi2GetRealTYPE *get_real = (fmi2GetRealTYPE *)sym("fmi2GetReal");
    fmi2DoStepTYPE *do_step = (fmi2DoStepTYPE *)sym("fmi2DoStep");
    fmi2TerminateTYPE *terminate = (fmi2TerminateTYPE *)sym("fmi2Terminate");
    fmi2FreeInstanceTYPE *free_instance = (fmi2FreeInstanceTYPE *)sym("fmi2FreeInstance");

    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component c = instantiate("instance", fmi2CoSimulation, guid, resources, &cb,
                                  fmi2False, fmi2False);
    if (!c) {
        fprintf(stderr, "fmi2_host: fmi2Instantiate returned NULL\n");
        return 4;
    }
    CHECK(setup(c, fmi2False, 0.0, 0.0, fmi2False, 0.0));
    if (n_set)
        CHECK(set_real(c, set_vr, n_set, set_val));
    CHECK(enter_init(c));
    CHECK(exit_init(c));

    double t = 0.0;
    for (long k = 0; k < n_steps; k++) {
        CHECK(do_step(c, t, h, fmi2True));
        t += h;
        if (n_get)
            CHECK(get_real(c, get_vr, n_get, get_val));
        printf("%.17g", t);
        for (size_t j = 0; j < n_get; j++)
            printf(",%.17g", get_val[j]);
        putchar('\n');
    }
    CHECK(terminate(c));
    free_instance(c);
    return 0;
}
