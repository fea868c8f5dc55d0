/* A minimal native FMI 2.0 co-simulation host: dlopen the plant and the controller FMU
 * (extracted folders), couple them Jacobi-style (orchestration/cosim/master.py "jacobi" with the
 * "exchange" initialization: at t_k read every output, set every input, step both from t_k)
 * and write the trace as CSV (time, plant outputs, controller outputs, torque_demand,
 * gear_request, road_grade). Inputs of one FMU named like an output of the other are
 * connected; torque_demand, gear_request and road_grade come from the command line. Only
 * libc and libdl: no Python anywhere (the test runs it under `env -i`).
 *
 *   native_host PLANT_DIR CONTROLLER_DIR OUT.csv --step H --stop T --torque-demand D
 *               [--shift AT:GEAR]... [--grade G] [--set plant.NAME=VALUE]...
 *
 * Exit status: 0 done, 1 an FMU call failed (status worse than fmi2Warning), 2 bad usage. */
#include <dlfcn.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#define MAX_VARS 256
#define MAX_SHIFTS 16
#define MAX_SETS 64

typedef struct {
    char name[64];
    unsigned vr;
    char causality[16];
    char type[16];
} Var;

typedef struct {
    const char *dir;
    char id[64], guid[80];
    void *lib;
    fmi2Component c;
    int n_vars;
    Var vars[MAX_VARS];
    int n_out, out[MAX_VARS]; /* indices into vars */
    int n_in, in[MAX_VARS];
    double y[MAX_VARS];       /* output values, by output position */
    fmi2InstantiateTYPE *instantiate;
    fmi2FreeInstanceTYPE *free_instance;
    fmi2SetupExperimentTYPE *setup;
    fmi2EnterInitializationModeTYPE *enter;
    fmi2ExitInitializationModeTYPE *exit_init;
    fmi2TerminateTYPE *terminate;
    fmi2SetRealTYPE *set_real;
    fmi2SetIntegerTYPE *set_integer;
    fmi2SetBooleanTYPE *set_boolean;
    fmi2GetRealTYPE *get_real;
    fmi2GetIntegerTYPE *get_integer;
    fmi2DoStepTYPE *do_step;
} Fmu;

static void die(int code, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vfprintf(stderr, fmt, ap);
    va_end(ap);
    fputc('\n', stderr);
    exit(code);
}

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...) {
    char text[4096];
    va_list ap;
    (void)env;
    va_start(ap, message);
    vsnprintf(text, sizeof text, message, ap);
    va_end(ap);
    fprintf(stderr, "[%s] %d %s: %s\n", name, (int)status, category ? category : "", text);
}

static char *read_file(const char *path) {
    FILE *f = fopen(path, "rb");
    if (!f) die(2, "cannot open %s", path);
    fseek(f, 0, SEEK_END);
    long n = ftell(f);
    fseek(f, 0, SEEK_SET);
    char *text = malloc((size_t)n + 1);
    if (!text || fread(text, 1, (size_t)n, f) != (size_t)n) die(2, "cannot read %s", path);
    text[n] = '\0';
    fclose(f);
    return text;
}

/* The value of attribute `name` in the element starting at `p` (up to its '>'). */
static int attribute(const char *p, const char *name, char *out, size_t n) {
    const char *end = strchr(p, '>');
    char key[64];
    snprintf(key, sizeof key, " %s=\"", name);
    const char *a = strstr(p, key);
    if (!a || (end && a > end)) return 0;
    a += strlen(key);
    const char *b = strchr(a, '"');
    size_t len = (size_t)(b - a) < n - 1 ? (size_t)(b - a) : n - 1;
    memcpy(out, a, len);
    out[len] = '\0';
    return 1;
}

static void *symbol(Fmu *f, const char *name) {
    void *s = dlsym(f->lib, name);
    if (!s) die(2, "%s: no symbol %s", f->id, name);
    return s;
}

static void load(Fmu *f, const char *dir) {
    char path[4096];
    f->dir = dir;
    snprintf(path, sizeof path, "%s/modelDescription.xml", dir);
    char *xml = read_file(path);
    const char *root = strstr(xml, "<fmiModelDescription");
    const char *cs = strstr(xml, "<CoSimulation");
    if (!root || !cs || !attribute(root, "guid", f->guid, sizeof f->guid) ||
        !attribute(cs, "modelIdentifier", f->id, sizeof f->id))
        die(2, "%s: not an FMI 2.0 co-simulation modelDescription", path);
    for (const char *p = strstr(xml, "<ScalarVariable"); p; p = strstr(p + 1, "<ScalarVariable")) {
        if (f->n_vars == MAX_VARS) die(2, "too many variables");
        Var *v = &f->vars[f->n_vars];
        char vr[32];
        if (!attribute(p, "name", v->name, sizeof v->name) ||
            !attribute(p, "valueReference", vr, sizeof vr))
            die(2, "%s: a ScalarVariable without name or valueReference", path);
        v->vr = (unsigned)strtoul(vr, NULL, 10);
        if (!attribute(p, "causality", v->causality, sizeof v->causality))
            strcpy(v->causality, "local");
        const char *t = strchr(p, '>') + 1;
        while (*t && *t != '<') t++;
        sscanf(t + 1, "%15[A-Za-z]", v->type);
        if (!strcmp(v->causality, "output")) f->out[f->n_out++] = f->n_vars;
        if (!strcmp(v->causality, "input")) f->in[f->n_in++] = f->n_vars;
        f->n_vars++;
    }
    free(xml);
    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", dir, f->id);
    f->lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!f->lib) die(2, "dlopen %s: %s", path, dlerror());
    f->instantiate = symbol(f, "fmi2Instantiate");
    f->free_instance = symbol(f, "fmi2FreeInstance");
    f->setup = symbol(f, "fmi2SetupExperiment");
    f->enter = symbol(f, "fmi2EnterInitializationMode");
    f->exit_init = symbol(f, "fmi2ExitInitializationMode");
    f->terminate = symbol(f, "fmi2Terminate");
    f->set_real = symbol(f, "fmi2SetReal");
    f->set_integer = symbol(f, "fmi2SetInteger");
    f->set_boolean = symbol(f, "fmi2SetBoolean");
    f->get_real = symbol(f, "fmi2GetReal");
    f->get_integer = symbol(f, "fmi2GetInteger");
    f->do_step = symbol(f, "fmi2DoStep");
}

static void check(const Fmu *f, fmi2Status s, const char *call, double t) {
    if (s > fmi2Warning) die(1, "%s: %s at t = %.17g returned status %d", f->id, call, t, (int)s);
}

static const Var *find(const Fmu *f, const char *name) {
    for (int k = 0; k < f->n_vars; k++)
        if (!strcmp(f->vars[k].name, name)) return &f->vars[k];
    return NULL;
}

static void set_value(Fmu *f, const Var *v, double x, double t) {
    if (!strcmp(v->type, "Real")) {
        check(f, f->set_real(f->c, &v->vr, 1, &x), "fmi2SetReal", t);
    } else if (!strcmp(v->type, "Integer")) {
        fmi2Integer i = (fmi2Integer)x;
        check(f, f->set_integer(f->c, &v->vr, 1, &i), "fmi2SetInteger", t);
    } else if (!strcmp(v->type, "Boolean")) {
        fmi2Boolean b = x != 0.0;
        check(f, f->set_boolean(f->c, &v->vr, 1, &b), "fmi2SetBoolean", t);
    } else {
        die(2, "%s: %s: type %s is not supported", f->id, v->name, v->type);
    }
}

static void read_outputs(Fmu *f, double t) {
    for (int k = 0; k < f->n_out; k++) {
        const Var *v = &f->vars[f->out[k]];
        if (!strcmp(v->type, "Real")) {
            check(f, f->get_real(f->c, &v->vr, 1, &f->y[k]), "fmi2GetReal", t);
        } else {
            fmi2Integer i;
            check(f, f->get_integer(f->c, &v->vr, 1, &i), "fmi2GetInteger", t);
            f->y[k] = i;
        }
    }
}

/* The value of `name` among `other`'s outputs (1 found), or an external input. */
static int output_of(const Fmu *other, const char *name, double *x) {
    for (int k = 0; k < other->n_out; k++)
        if (!strcmp(other->vars[other->out[k]].name, name)) {
            *x = other->y[k];
            return 1;
        }
    return 0;
}

typedef struct {
    double demand, grade;
    int n_shifts;
    double shift_at[MAX_SHIFTS];
    int shift_gear[MAX_SHIFTS];
    int request;
} Driver;

static int gear_request(Driver *d, double t) { /* orchestration/scenario/driver.py, timed requests */
    for (int k = 0; k < d->n_shifts; k++)
        if (d->shift_at[k] <= t + 1e-12) d->request = d->shift_gear[k];
    return d->request;
}

static void set_inputs(Fmu *f, const Fmu *other, const Driver *d, int request, double t) {
    for (int k = 0; k < f->n_in; k++) {
        const Var *v = &f->vars[f->in[k]];
        double x;
        if (output_of(other, v->name, &x)) set_value(f, v, x, t);
        else if (!strcmp(v->name, "torque_demand")) set_value(f, v, d->demand, t);
        else if (!strcmp(v->name, "gear_request")) set_value(f, v, request, t);
        else if (!strcmp(v->name, "road_grade")) set_value(f, v, d->grade, t);
        else die(2, "%s: input %s is connected to nothing", f->id, v->name);
    }
}

static void record(FILE *out, double t, const Fmu *p, const Fmu *c, const Driver *d, int request) {
    fprintf(out, "%.17g", t);
    for (int k = 0; k < p->n_out; k++) fprintf(out, ",%.17g", p->y[k]);
    for (int k = 0; k < c->n_out; k++) fprintf(out, ",%.17g", c->y[k]);
    fprintf(out, ",%.17g,%d,%.17g\n", d->demand, request, d->grade);
}

int main(int argc, char **argv) {
    if (argc < 4) die(2, "usage: native_host PLANT_DIR CONTROLLER_DIR OUT.csv --step H --stop T "
                         "--torque-demand D [--shift AT:GEAR]... [--grade G] [--set fmu.NAME=V]...");
    static Fmu plant, controller;
    Driver d = {0};
    double h = 1e-4, stop = 1.0;
    const char *sets[MAX_SETS];
    int n_sets = 0;
    for (int k = 4; k < argc; k++) {
        const char *a = argv[k], *v = k + 1 < argc ? argv[k + 1] : NULL;
        if (!v) die(2, "%s needs a value", a);
        if (!strcmp(a, "--step")) h = strtod(v, NULL);
        else if (!strcmp(a, "--stop")) stop = strtod(v, NULL);
        else if (!strcmp(a, "--torque-demand")) d.demand = strtod(v, NULL);
        else if (!strcmp(a, "--grade")) d.grade = strtod(v, NULL);
        else if (!strcmp(a, "--shift") && d.n_shifts < MAX_SHIFTS) {
            if (sscanf(v, "%lf:%d", &d.shift_at[d.n_shifts], &d.shift_gear[d.n_shifts]) != 2)
                die(2, "--shift AT:GEAR, not %s", v);
            d.n_shifts++;
        } else if (!strcmp(a, "--set") && n_sets < MAX_SETS) sets[n_sets++] = v;
        else die(2, "unknown option %s", a);
        k++;
    }
    load(&plant, argv[1]);
    load(&controller, argv[2]);
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    Fmu *fmus[2] = {&plant, &controller};
    const char *roles[2] = {"plant", "controller"};
    long n = lround(stop / h);
    const double t0 = 0.0;
    for (int j = 0; j < 2; j++) {
        Fmu *f = fmus[j];
        char resources[4200];
        snprintf(resources, sizeof resources, "file://%s/resources", f->dir);
        f->c = f->instantiate(roles[j], fmi2CoSimulation, f->guid, resources, &cb, fmi2False,
                              fmi2True);
        if (!f->c) die(1, "%s: fmi2Instantiate returned NULL", f->id);
        check(f, f->setup(f->c, fmi2False, 0.0, t0, fmi2True, stop), "fmi2SetupExperiment", t0);
        check(f, f->enter(f->c), "fmi2EnterInitializationMode", t0);
        for (int k = 0; k < n_sets; k++) {
            size_t len = strlen(roles[j]);
            if (strncmp(sets[k], roles[j], len) || sets[k][len] != '.') continue;
            char name[64];
            const char *eq = strchr(sets[k], '=');
            if (!eq) die(2, "--set fmu.NAME=VALUE, not %s", sets[k]);
            snprintf(name, sizeof name, "%.*s", (int)(eq - sets[k] - len - 1), sets[k] + len + 1);
            const Var *v = find(f, name);
            if (!v) die(2, "%s has no variable %s", f->id, name);
            set_value(f, v, strtod(eq + 1, NULL), t0);
        }
        if (j == 1) /* the plant's outputs at t0 reach the controller (exchange) */
            set_inputs(&controller, &plant, &d, gear_request(&d, t0), t0);
        check(f, f->exit_init(f->c), "fmi2ExitInitializationMode", t0);
        read_outputs(f, t0);
    }
    FILE *out = fopen(argv[3], "w");
    if (!out) die(2, "cannot write %s", argv[3]);
    fprintf(out, "time");
    for (int j = 0; j < 2; j++)
        for (int k = 0; k < fmus[j]->n_out; k++) fprintf(out, ",%s", fmus[j]->vars[fmus[j]->out[k]].name);
    fprintf(out, ",torque_demand,gear_request,road_grade\n");
    int request = gear_request(&d, t0);
    record(out, t0, &plant, &controller, &d, request);
    for (long k = 0; k < n; k++) {
        double t = t0 + (double)k * h;
        request = gear_request(&d, t);
        set_inputs(&plant, &controller, &d, request, t);
        set_inputs(&controller, &plant, &d, request, t);
        check(&plant, plant.do_step(plant.c, t, h, fmi2True), "fmi2DoStep", t);
        check(&controller, controller.do_step(controller.c, t, h, fmi2True), "fmi2DoStep", t);
        read_outputs(&plant, t);
        read_outputs(&controller, t);
        record(out, t0 + (double)(k + 1) * h, &plant, &controller, &d, request);
    }
    fclose(out);
    for (int j = 0; j < 2; j++) {
        check(fmus[j], fmus[j]->terminate(fmus[j]->c), "fmi2Terminate", stop);
        fmus[j]->free_instance(fmus[j]->c);
        dlclose(fmus[j]->lib);
    }
    return 0;
}
