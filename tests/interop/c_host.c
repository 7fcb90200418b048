/*
 * A plain C FMI 2.0 Co-Simulation host (no Python anywhere in it): loads the
 * plant and the controller FMU binaries with dlopen(RTLD_NOW | RTLD_LOCAL),
 * as FMI hosts usually do, and runs the Gauss-Seidel loop of
 * orchestrator/master.py (plant_substeps = 1) for a number of steps.
 *
 *   c_host PLAN
 *
 * PLAN is a text file, one item per line:
 *
 *   fmu   NAME UNZIPDIR MODEL_IDENTIFIER GUID        (NAME: plant, then controller)
 *   steps N H                                         (communication points t_k = k H)
 *   real  NAME VR VALUE                               (start values, set before initialisation)
 *   int   NAME VR VALUE
 *   bool  NAME VR 0|1
 *   p2c   PLANT_OUT_VR CONTROLLER_IN_VR               (plant output -> controller input)
 *   c2p   CONTROLLER_OUT_VR PLANT_IN_VR               (controller output -> plant input)
 *   rec   NAME VR                                     (a Real written in every row)
 *
 * At every t_k: plant outputs -> controller inputs, controller outputs ->
 * plant inputs, one row "t_k v1 v2 ..." (%.17g) of the recorded values, then
 * doStep(t_k, t_(k+1) - t_k) of the plant and of the controller.  FMU log
 * messages go to stderr.  Exit status: 0 done, 2 bad plan, 3 the FMU binary
 * could not be loaded (dlerror on stderr), 4 an FMI call failed.
 */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef void *fmi2Component;
typedef void *fmi2ComponentEnvironment;
typedef int fmi2Status;          /* 0 OK, 1 Warning, 2 Discard, 3 Error, 4 Fatal, 5 Pending */
typedef int fmi2Boolean;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Integer;
typedef const char *fmi2String;

typedef struct {
    void (*logger)(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String, fmi2String, ...);
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void (*stepFinished)(fmi2ComponentEnvironment, fmi2Status);
    fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;

typedef fmi2Component (*Instantiate)(fmi2String, int, fmi2String, fmi2String,
                                     const fmi2CallbackFunctions *, fmi2Boolean, fmi2Boolean);
typedef fmi2Status (*SetupExperiment)(fmi2Component, fmi2Boolean, fmi2Real, fmi2Real, fmi2Boolean, fmi2Real);
typedef fmi2Status (*Simple)(fmi2Component);
typedef void (*FreeInstance)(fmi2Component);
typedef fmi2Status (*SetReal)(fmi2Component, const fmi2ValueReference *, size_t, const fmi2Real *);
typedef fmi2Status (*GetReal)(fmi2Component, const fmi2ValueReference *, size_t, fmi2Real *);
typedef fmi2Status (*SetInteger)(fmi2Component, const fmi2ValueReference *, size_t, const fmi2Integer *);
typedef fmi2Status (*SetBoolean)(fmi2Component, const fmi2ValueReference *, size_t, const fmi2Boolean *);
typedef fmi2Status (*DoStep)(fmi2Component, fmi2Real, fmi2Real, fmi2Boolean);

typedef struct {
    char name[64], dir[4096], id[256], guid[128];
    void *lib;
    fmi2Component c;
    Instantiate instantiate;
    SetupExperiment setup;
    Simple enter_init, exit_init, terminate;
    FreeInstance free_instance;
    SetReal set_real;
    GetReal get_real;
    SetInteger set_integer;
    SetBoolean set_boolean;
    DoStep do_step;
} Fmu;

#define MAXV 64
static Fmu fmus[2];
static int n_fmus = 0;

static void logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status,
                   fmi2String category, fmi2String message, ...)
{
    va_list ap;
    (void)env;
    fprintf(stderr, "[%s %d %s] ", instance ? instance : "?", status, category ? category : "");
    va_start(ap, message);
    vfprintf(stderr, message ? message : "", ap);
    va_end(ap);
    fputc('\n', stderr);
}

static void *sym(Fmu *f, const char *name)
{
    void *p = dlsym(f->lib, name);
    if (!p) {
        fprintf(stderr, "c_host: %s: no symbol %s\n", f->name, name);
        exit(3);
    }
    return p;
}

static void check(fmi2Status s, const char *what, Fmu *f)
{
    if (s > 1) {
        fprintf(stderr, "c_host: %s: %s returned status %d\n", f->name, what, s);
        exit(4);
    }
}

static Fmu *by_name(const char *name)
{
    for (int i = 0; i < n_fmus; i++)
        if (strcmp(fmus[i].name, name) == 0) return &fmus[i];
    fprintf(stderr, "c_host: unknown FMU name %s\n", name);
    exit(2);
}

int main(int argc, char **argv)
{
    if (argc != 2) {
        fprintf(stderr, "usage: c_host PLAN\n");
        return 2;
    }
    FILE *plan = fopen(argv[1], "r");
    if (!plan) {
        perror(argv[1]);
        return 2;
    }
    long n_steps = 0;
    double h = 0.0;
    fmi2ValueReference p2c_out[MAXV], p2c_in[MAXV], c2p_out[MAXV], c2p_in[MAXV], rec_vr[MAXV];
    Fmu *rec_fmu[MAXV];
    int n_p2c = 0, n_c2p = 0, n_rec = 0;
    struct { char kind[8]; char name[64]; fmi2ValueReference vr; double value; } starts[256];
    int n_starts = 0;
    char key[16];

    while (fscanf(plan, "%15s", key) == 1) {
        if (strcmp(key, "fmu") == 0) {
            Fmu *f = &fmus[n_fmus++];
            if (n_fmus > 2 || fscanf(plan, "%63s %4095s %255s %127s", f->name, f->dir, f->id, f->guid) != 4) return 2;
        } else if (strcmp(key, "steps") == 0) {
            if (fscanf(plan, "%ld %lf", &n_steps, &h) != 2) return 2;
        } else if (!strcmp(key, "real") || !strcmp(key, "int") || !strcmp(key, "bool")) {
            strcpy(starts[n_starts].kind, key);
            if (fscanf(plan, "%63s %u %lf", starts[n_starts].name, &starts[n_starts].vr,
                       &starts[n_starts].value) != 3) return 2;
            n_starts++;
        } else if (strcmp(key, "p2c") == 0) {
            if (fscanf(plan, "%u %u", &p2c_out[n_p2c], &p2c_in[n_p2c]) != 2) return 2;
            n_p2c++;
        } else if (strcmp(key, "c2p") == 0) {
            if (fscanf(plan, "%u %u", &c2p_out[n_c2p], &c2p_in[n_c2p]) != 2) return 2;
            n_c2p++;
        } else if (strcmp(key, "rec") == 0) {
            char name[64];
            if (fscanf(plan, "%63s %u", name, &rec_vr[n_rec]) != 2) return 2;
            rec_fmu[n_rec++] = by_name(name);
        } else {
            fprintf(stderr, "c_host: unknown plan item %s\n", key);
            return 2;
        }
    }
    fclose(plan);
    if (n_fmus != 2 || n_steps <= 0 || !(h > 0.0)) {
        fprintf(stderr, "c_host: the plan needs two fmu lines and steps N H\n");
        return 2;
    }

    static fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    for (int i = 0; i < 2; i++) {
        Fmu *f = &fmus[i];
        char path[8192], uri[8192];
        snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", f->dir, f->id);
        f->lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
        if (!f->lib) {
            fprintf(stderr, "c_host: cannot load %s: %s\n", path, dlerror());
            return 3;
        }
        f->instantiate = (Instantiate)sym(f, "fmi2Instantiate");
        f->setup = (SetupExperiment)sym(f, "fmi2SetupExperiment");
        f->enter_init = (Simple)sym(f, "fmi2EnterInitializationMode");
        f->exit_init = (Simple)sym(f, "fmi2ExitInitializationMode");
        f->terminate = (Simple)sym(f, "fmi2Terminate");
        f->free_instance = (FreeInstance)sym(f, "fmi2FreeInstance");
        f->set_real = (SetReal)sym(f, "fmi2SetReal");
        f->get_real = (GetReal)sym(f, "fmi2GetReal");
        f->set_integer = (SetInteger)sym(f, "fmi2SetInteger");
        f->set_boolean = (SetBoolean)sym(f, "fmi2SetBoolean");
        f->do_step = (DoStep)sym(f, "fmi2DoStep");
        snprintf(uri, sizeof uri, "file://%s/resources", f->dir);
        f->c = f->instantiate(f->name, 1 /* fmi2CoSimulation */, f->guid, uri, &callbacks, 0, 1);
        if (!f->c) {
            fprintf(stderr, "c_host: %s: fmi2Instantiate failed\n", f->name);
            return 4;
        }
    }
    double stop = (double)n_steps * h;
    for (int i = 0; i < 2; i++) {
        Fmu *f = &fmus[i];
        check(f->setup(f->c, 0, 0.0, 0.0, 1, stop), "fmi2SetupExperiment", f);
        for (int j = 0; j < n_starts; j++) {
            if (strcmp(starts[j].name, f->name) != 0) continue;
            if (!strcmp(starts[j].kind, "real")) {
                check(f->set_real(f->c, &starts[j].vr, 1, &starts[j].value), "fmi2SetReal", f);
            } else if (!strcmp(starts[j].kind, "int")) {
                fmi2Integer v = (fmi2Integer)starts[j].value;
                check(f->set_integer(f->c, &starts[j].vr, 1, &v), "fmi2SetInteger", f);
            } else {
                fmi2Boolean v = starts[j].value != 0.0;
                check(f->set_boolean(f->c, &starts[j].vr, 1, &v), "fmi2SetBoolean", f);
            }
        }
        check(f->enter_init(f->c), "fmi2EnterInitializationMode", f);
        check(f->exit_init(f->c), "fmi2ExitInitializationMode", f);
    }
    Fmu *plant = &fmus[0], *ctrl = &fmus[1];
    double y[MAXV], u[MAXV], v;
    for (long k = 0; k < n_steps; k++) {
        double t = (double)k * h;
        check(plant->get_real(plant->c, p2c_out, n_p2c, y), "fmi2GetReal", plant);
        check(ctrl->set_real(ctrl->c, p2c_in, n_p2c, y), "fmi2SetReal", ctrl);
        check(ctrl->get_real(ctrl->c, c2p_out, n_c2p, u), "fmi2GetReal", ctrl);
        check(plant->set_real(plant->c, c2p_in, n_c2p, u), "fmi2SetReal", plant);
        printf("%.17g", t);
        for (int j = 0; j < n_rec; j++) {
            check(rec_fmu[j]->get_real(rec_fmu[j]->c, &rec_vr[j], 1, &v), "fmi2GetReal", rec_fmu[j]);
            printf(" %.17g", v);
        }
        putchar('\n');
        double step = (double)(k + 1) * h - t;
        check(plant->do_step(plant->c, t, step, 1), "fmi2DoStep", plant);
        check(ctrl->do_step(ctrl->c, t, step, 1), "fmi2DoStep", ctrl);
    }
    for (int i = 0; i < 2; i++) {
        fmus[i].terminate(fmus[i].c);
        fmus[i].free_instance(fmus[i].c);
    }
    fflush(stdout);
    return 0;
}
