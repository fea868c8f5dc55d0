/* A minimal native FMI 3.0 co-simulation host (the FMI 3 counterpart of native_host.c, for
 * valgrind): dlopen the plant and the controller FMU (extracted folders), couple them
 * Jacobi-style (at t_k read every output, set every input, step both from t_k) and write
 * the trace as CSV (time, plant outputs, controller outputs). With --state-at K, after step
 * K both FMUs' states go through the whole FMU-state API (get, serialized size, serialize,
 * free, deserialize, set, free) before the run continues, so that the trace shows whether
 * the round trip changed anything. Only libc and libdl.
 *
 *   native_host_fmi3 PLANT_DIR CONTROLLER_DIR OUT.csv --step H --stop T --torque-demand D
 *                    [--shift AT:GEAR]... [--state-at K] [--set plant.NAME=VALUE]...
 *
 * Exit status: 0 done, 1 an FMU call failed (status worse than fmi3Warning), 2 bad usage. */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"

#define MAX_VARS 256
#define MAX_SHIFTS 16
#define MAX_SETS 64

typedef struct {
    char name[64];
    fmi3ValueReference vr;
    char causality[16];
    char type[16];
} Var;

typedef struct {
    const char *dir;
    char id[64], token[80];
    void *lib;
    fmi3Instance c;
    int n_vars;
    Var vars[MAX_VARS];
    int n_out, out[MAX_VARS]; /* indices into vars */
    int n_in, in[MAX_VARS];
    double y[MAX_VARS]; /* output values, by output position */
    fmi3InstantiateCoSimulationTYPE *instantiate;
    fmi3FreeInstanceTYPE *free_instance;
    fmi3EnterInitializationModeTYPE *enter;
    fmi3ExitInitializationModeTYPE *exit_init;
    fmi3TerminateTYPE *terminate;
    fmi3SetFloat64TYPE *set_float64;
    fmi3SetInt32TYPE *set_int32;
    fmi3GetFloat64TYPE *get_float64;
    fmi3GetInt32TYPE *get_int32;
    fmi3DoStepTYPE *do_step;
    fmi3GetFMUStateTYPE *get_state;
    fmi3SetFMUStateTYPE *set_state;
    fmi3FreeFMUStateTYPE *free_state;
    fmi3SerializedFMUStateSizeTYPE *state_size;
    fmi3SerializeFMUStateTYPE *serialize;
    fmi3DeserializeFMUStateTYPE *deserialize;
} Fmu;

static void die(int code, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vfprintf(stderr, fmt, ap);
    va_end(ap);
    fputc('\n', stderr);
    exit(code);
}

static void log_message(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category,
                        fmi3String message) {
    fprintf(stderr, "[%s] %d %s: %s\n", (const char *)env, (int)status,
            category ? category : "", message);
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

static void load(Fmu *f, const char *dir, const char *platform) {
    char path[4096];
    f->dir = dir;
    snprintf(path, sizeof path, "%s/modelDescription.xml", dir);
    char *xml = read_file(path);
    const char *root = strstr(xml, "<fmiModelDescription");
    const char *cs = strstr(xml, "<CoSimulation");
    char *vars = strstr(xml, "<ModelVariables");
    char *end = vars ? strstr(vars, "</ModelVariables>") : NULL;
    if (!root || !cs || !end || !attribute(root, "instantiationToken", f->token, sizeof f->token) ||
        !attribute(cs, "modelIdentifier", f->id, sizeof f->id))
        die(2, "%s: not an FMI 3.0 co-simulation modelDescription", path);
    *end = '\0';
    /* the variables are the elements <Float64 …>, <Int32 …>, <Boolean …> of ModelVariables */
    for (const char *p = strchr(vars + 1, '<'); p; p = strchr(p + 1, '<')) {
        Var *v = &f->vars[f->n_vars];
        char vr[32];
        if (sscanf(p + 1, "%15[A-Za-z0-9]", v->type) != 1 || v->type[0] == '/') continue;
        if (strcmp(v->type, "Float64") && strcmp(v->type, "Int32") && strcmp(v->type, "Boolean"))
            continue;
        if (f->n_vars == MAX_VARS) die(2, "too many variables");
        if (!attribute(p, "name", v->name, sizeof v->name) ||
            !attribute(p, "valueReference", vr, sizeof vr))
            die(2, "%s: a variable without name or valueReference", path);
        v->vr = (fmi3ValueReference)strtoul(vr, NULL, 10);
        if (!attribute(p, "causality", v->causality, sizeof v->causality))
            strcpy(v->causality, "local");
        if (!strcmp(v->causality, "output")) f->out[f->n_out++] = f->n_vars;
        if (!strcmp(v->causality, "input")) f->in[f->n_in++] = f->n_vars;
        f->n_vars++;
    }
    free(xml);
    snprintf(path, sizeof path, "%s/binaries/%s/%s.so", dir, platform, f->id);
    f->lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!f->lib) die(2, "dlopen %s: %s", path, dlerror());
    f->instantiate = symbol(f, "fmi3InstantiateCoSimulation");
    f->free_instance = symbol(f, "fmi3FreeInstance");
    f->enter = symbol(f, "fmi3EnterInitializationMode");
    f->exit_init = symbol(f, "fmi3ExitInitializationMode");
    f->terminate = symbol(f, "fmi3Terminate");
    f->set_float64 = symbol(f, "fmi3SetFloat64");
    f->set_int32 = symbol(f, "fmi3SetInt32");
    f->get_float64 = symbol(f, "fmi3GetFloat64");
    f->get_int32 = symbol(f, "fmi3GetInt32");
    f->do_step = symbol(f, "fmi3DoStep");
    f->get_state = symbol(f, "fmi3GetFMUState");
    f->set_state = symbol(f, "fmi3SetFMUState");
    f->free_state = symbol(f, "fmi3FreeFMUState");
    f->state_size = symbol(f, "fmi3SerializedFMUStateSize");
    f->serialize = symbol(f, "fmi3SerializeFMUState");
    f->deserialize = symbol(f, "fmi3DeserializeFMUState");
}

static void check(const Fmu *f, fmi3Status s, const char *call, double t) {
    if (s > fmi3Warning) die(1, "%s: %s at t = %.17g returned status %d", f->id, call, t, (int)s);
}

static const Var *find(const Fmu *f, const char *name) {
    for (int k = 0; k < f->n_vars; k++)
        if (!strcmp(f->vars[k].name, name)) return &f->vars[k];
    return NULL;
}

static void set_value(Fmu *f, const Var *v, double x, double t) {
    if (!strcmp(v->type, "Float64")) {
        check(f, f->set_float64(f->c, &v->vr, 1, &x, 1), "fmi3SetFloat64", t);
    } else if (!strcmp(v->type, "Int32")) {
        fmi3Int32 i = (fmi3Int32)x;
        check(f, f->set_int32(f->c, &v->vr, 1, &i, 1), "fmi3SetInt32", t);
    } else {
        die(2, "%s: %s: type %s is not supported", f->id, v->name, v->type);
    }
}

static void read_outputs(Fmu *f, double t) {
    for (int k = 0; k < f->n_out; k++) {
        const Var *v = &f->vars[f->out[k]];
        if (!strcmp(v->type, "Float64")) {
            check(f, f->get_float64(f->c, &v->vr, 1, &f->y[k], 1), "fmi3GetFloat64", t);
        } else {
            fmi3Int32 i;
            check(f, f->get_int32(f->c, &v->vr, 1, &i, 1), "fmi3GetInt32", t);
            f->y[k] = i;
        }
    }
}

static int output_of(const Fmu *other, const char *name, double *x) {
    for (int k = 0; k < other->n_out; k++)
        if (!strcmp(other->vars[other->out[k]].name, name)) {
            *x = other->y[k];
            return 1;
        }
    return 0;
}

typedef struct {
    double demand;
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
        else if (!strcmp(v->name, "road_grade")) set_value(f, v, 0.0, t);
        else die(2, "%s: input %s is connected to nothing", f->id, v->name);
    }
}

/* The FMU state through every state function: what a master that stores states as bytes
 * (a checkpoint on disk, a process pool) does. */
static void state_round_trip(Fmu *f, double t) {
    fmi3FMUState state = NULL, back = NULL;
    size_t size = 0;
    check(f, f->get_state(f->c, &state), "fmi3GetFMUState", t);
    check(f, f->state_size(f->c, state, &size), "fmi3SerializedFMUStateSize", t);
    fmi3Byte *bytes = malloc(size);
    if (!bytes) die(2, "no memory");
    check(f, f->serialize(f->c, state, bytes, size), "fmi3SerializeFMUState", t);
    /* to a file, as a host that keeps states on disk does: under valgrind, a byte of the
     * image that the FMU left undefined (a struct's padding) is an error of this write */
    FILE *sink = fopen("/dev/null", "wb");
    if (!sink || fwrite(bytes, 1, size, sink) != size || fclose(sink) != 0)
        die(2, "cannot write the serialized state to /dev/null");
    check(f, f->free_state(f->c, &state), "fmi3FreeFMUState", t);
    check(f, f->deserialize(f->c, bytes, size, &back), "fmi3DeserializeFMUState", t);
    free(bytes);
    check(f, f->set_state(f->c, back), "fmi3SetFMUState", t);
    check(f, f->free_state(f->c, &back), "fmi3FreeFMUState", t);
}

static void record(FILE *out, double t, const Fmu *p, const Fmu *c) {
    fprintf(out, "%.17g", t);
    for (int k = 0; k < p->n_out; k++) fprintf(out, ",%.17g", p->y[k]);
    for (int k = 0; k < c->n_out; k++) fprintf(out, ",%.17g", c->y[k]);
    fputc('\n', out);
}

int main(int argc, char **argv) {
    if (argc < 4) die(2, "usage: native_host_fmi3 PLANT_DIR CONTROLLER_DIR OUT.csv --step H "
                         "--stop T --torque-demand D [--shift AT:GEAR]... [--state-at K] "
                         "[--platform TUPLE] [--set fmu.NAME=V]...");
    static Fmu plant, controller;
    Driver d = {0};
    double h = 1e-4, stop = 1.0;
    long state_at = -1;
    const char *platform = "x86_64-linux";
    const char *sets[MAX_SETS];
    int n_sets = 0;
    for (int k = 4; k < argc; k++) {
        const char *a = argv[k], *v = k + 1 < argc ? argv[k + 1] : NULL;
        if (!v) die(2, "%s needs a value", a);
        if (!strcmp(a, "--step")) h = strtod(v, NULL);
        else if (!strcmp(a, "--stop")) stop = strtod(v, NULL);
        else if (!strcmp(a, "--torque-demand")) d.demand = strtod(v, NULL);
        else if (!strcmp(a, "--state-at")) state_at = strtol(v, NULL, 10);
        else if (!strcmp(a, "--platform")) platform = v;
        else if (!strcmp(a, "--shift") && d.n_shifts < MAX_SHIFTS) {
            if (sscanf(v, "%lf:%d", &d.shift_at[d.n_shifts], &d.shift_gear[d.n_shifts]) != 2)
                die(2, "--shift AT:GEAR, not %s", v);
            d.n_shifts++;
        } else if (!strcmp(a, "--set") && n_sets < MAX_SETS) sets[n_sets++] = v;
        else die(2, "unknown option %s", a);
        k++;
    }
    load(&plant, argv[1], platform);
    load(&controller, argv[2], platform);
    Fmu *fmus[2] = {&plant, &controller};
    static char roles[2][16] = {"plant", "controller"};
    long n = (long)(stop / h + 0.5);
    const double t0 = 0.0;
    for (int j = 0; j < 2; j++) {
        Fmu *f = fmus[j];
        char resources[4200];
        snprintf(resources, sizeof resources, "%s/resources/", f->dir);
        f->c = f->instantiate(roles[j], f->token, resources, fmi3False, fmi3False, fmi3False,
                              fmi3False, NULL, 0, roles[j], log_message, NULL);
        if (!f->c) die(1, "%s: fmi3InstantiateCoSimulation returned NULL", f->id);
        check(f, f->enter(f->c, fmi3False, 0.0, t0, fmi3True, stop),
              "fmi3EnterInitializationMode", t0);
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
        check(f, f->exit_init(f->c), "fmi3ExitInitializationMode", t0);
        read_outputs(f, t0);
    }
    FILE *out = fopen(argv[3], "w");
    if (!out) die(2, "cannot write %s", argv[3]);
    fprintf(out, "time");
    for (int j = 0; j < 2; j++)
        for (int k = 0; k < fmus[j]->n_out; k++)
            fprintf(out, ",%s", fmus[j]->vars[fmus[j]->out[k]].name);
    fputc('\n', out);
    record(out, t0, &plant, &controller);
    for (long k = 0; k < n; k++) {
        double t = t0 + (double)k * h;
        int request = gear_request(&d, t);
        fmi3Boolean event, terminate, early;
        fmi3Float64 reached;
        set_inputs(&plant, &controller, &d, request, t);
        set_inputs(&controller, &plant, &d, request, t);
        for (int j = 0; j < 2; j++) {
            check(fmus[j], fmus[j]->do_step(fmus[j]->c, t, h, fmi3True, &event, &terminate,
                                            &early, &reached), "fmi3DoStep", t);
            if (event || terminate || early || reached != t + h)
                die(1, "%s: fmi3DoStep at t = %.17g: event %d, terminate %d, early return %d, "
                    "reached %.17g", fmus[j]->id, t, event, terminate, early, reached);
        }
        read_outputs(&plant, t);
        read_outputs(&controller, t);
        if (k + 1 == state_at)
            for (int j = 0; j < 2; j++) state_round_trip(fmus[j], t + h);
        record(out, t0 + (double)(k + 1) * h, &plant, &controller);
    }
    fclose(out);
    for (int j = 0; j < 2; j++) {
        check(fmus[j], fmus[j]->terminate(fmus[j]->c), "fmi3Terminate", stop);
        fmus[j]->free_instance(fmus[j]->c);
        dlclose(fmus[j]->lib);
    }
    return 0;
}
