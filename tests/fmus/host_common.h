/* What the two minimal native test hosts share — native_host.c (FMI 2) and native_host_fmi3.c
 * (FMI 3): reading a modelDescription's attributes, an FMU's port table (its variables, which
 * are outputs and inputs, the outputs' last values), the driver (torque demand, grade, gear
 * requests by time), the command-line options both take, and --set role.NAME=VALUE. The FMI
 * calls themselves are each host's own. Only libc; static functions: one translation unit
 * per host. */
#ifndef CAMT_TEST_HOST_COMMON_H
#define CAMT_TEST_HOST_COMMON_H

#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define MAX_VARS 256
#define MAX_SHIFTS 16
#define MAX_SETS 64

typedef struct {
    char name[64];
    unsigned vr; /* fmi2ValueReference and fmi3ValueReference are both 32-bit unsigned */
    char causality[16];
    char type[16]; /* the modelDescription's type name: Real/Integer/… or Float64/Int32/… */
} Var;

/* One FMU's ports, as the modelDescription lists them */
typedef struct {
    int n_vars;
    Var vars[MAX_VARS];
    int n_out, out[MAX_VARS]; /* indices into vars */
    int n_in, in[MAX_VARS];
    double y[MAX_VARS]; /* output values, by output position */
} Ports;

static void die(int code, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vfprintf(stderr, fmt, ap);
    va_end(ap);
    fputc('\n', stderr);
    exit(code);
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

/* Add the variable of element `p` (of type `type`) to `ports`; `path`: for the message. */
static void add_var(Ports *ports, const char *p, const char *type, const char *path) {
    if (ports->n_vars == MAX_VARS) die(2, "too many variables");
    Var *v = &ports->vars[ports->n_vars];
    char vr[32];
    if (!attribute(p, "name", v->name, sizeof v->name) ||
        !attribute(p, "valueReference", vr, sizeof vr))
        die(2, "%s: a variable without name or valueReference", path);
    v->vr = (unsigned)strtoul(vr, NULL, 10);
    snprintf(v->type, sizeof v->type, "%s", type);
    if (!attribute(p, "causality", v->causality, sizeof v->causality))
        strcpy(v->causality, "local");
    if (!strcmp(v->causality, "output")) ports->out[ports->n_out++] = ports->n_vars;
    if (!strcmp(v->causality, "input")) ports->in[ports->n_in++] = ports->n_vars;
    ports->n_vars++;
}

static const Var *find(const Ports *ports, const char *name) {
    for (int k = 0; k < ports->n_vars; k++)
        if (!strcmp(ports->vars[k].name, name)) return &ports->vars[k];
    return NULL;
}

/* The value of `name` among `other`'s outputs (1 found), or 0: an external input. */
static int output_of(const Ports *other, const char *name, double *x) {
    for (int k = 0; k < other->n_out; k++)
        if (!strcmp(other->vars[other->out[k]].name, name)) {
            *x = other->y[k];
            return 1;
        }
    return 0;
}

/* The external inputs: what orchestration/scenario/driver.py gives with timed requests */
typedef struct {
    double demand, grade;
    int n_shifts;
    double shift_at[MAX_SHIFTS];
    int shift_gear[MAX_SHIFTS];
    int request;
} Driver;

static int gear_request(Driver *d, double t) {
    for (int k = 0; k < d->n_shifts; k++)
        if (d->shift_at[k] <= t + 1e-12) d->request = d->shift_gear[k];
    return d->request;
}

/* The value of an external input named `name` (1), or 0: not one. */
static int external(const Driver *d, const char *name, int request, double *x) {
    if (!strcmp(name, "torque_demand")) *x = d->demand;
    else if (!strcmp(name, "gear_request")) *x = request;
    else if (!strcmp(name, "road_grade")) *x = d->grade;
    else return 0;
    return 1;
}

/* The options both hosts take */
typedef struct {
    double h, stop;
    Driver d;
    const char *sets[MAX_SETS];
    int n_sets;
} Options;

/* Take option `a` with value `v` into `o`: 1 when it is one of the common options. */
static int common_option(Options *o, const char *a, const char *v) {
    if (!strcmp(a, "--step")) o->h = strtod(v, NULL);
    else if (!strcmp(a, "--stop")) o->stop = strtod(v, NULL);
    else if (!strcmp(a, "--torque-demand")) o->d.demand = strtod(v, NULL);
    else if (!strcmp(a, "--grade")) o->d.grade = strtod(v, NULL);
    else if (!strcmp(a, "--shift") && o->d.n_shifts < MAX_SHIFTS) {
        Driver *d = &o->d;
        if (sscanf(v, "%lf:%d", &d->shift_at[d->n_shifts], &d->shift_gear[d->n_shifts]) != 2)
            die(2, "--shift AT:GEAR, not %s", v);
        d->n_shifts++;
    } else if (!strcmp(a, "--set") && o->n_sets < MAX_SETS) o->sets[o->n_sets++] = v;
    else return 0;
    return 1;
}

/* The variable and value of `set` (role.NAME=VALUE) when it is for `role` (1), else 0. */
static int set_for(const Ports *ports, const char *id, const char *set, const char *role,
                   const Var **v, double *value) {
    size_t len = strlen(role);
    if (strncmp(set, role, len) || set[len] != '.') return 0;
    char name[64];
    const char *eq = strchr(set, '=');
    if (!eq) die(2, "--set fmu.NAME=VALUE, not %s", set);
    snprintf(name, sizeof name, "%.*s", (int)(eq - set - len - 1), set + len + 1);
    *v = find(ports, name);
    if (!*v) die(2, "%s has no variable %s", id, name);
    *value = strtod(eq + 1, NULL);
    return 1;
}

/* The CSV header's output columns: time, then the plant's and the controller's outputs */
static void write_output_names(FILE *out, const Ports *plant, const Ports *controller) {
    const Ports *both[2] = {plant, controller};
    fprintf(out, "time");
    for (int j = 0; j < 2; j++)
        for (int k = 0; k < both[j]->n_out; k++)
            fprintf(out, ",%s", both[j]->vars[both[j]->out[k]].name);
}

static void write_outputs(FILE *out, double t, const Ports *plant, const Ports *controller) {
    fprintf(out, "%.17g", t);
    for (int k = 0; k < plant->n_out; k++) fprintf(out, ",%.17g", plant->y[k]);
    for (int k = 0; k < controller->n_out; k++) fprintf(out, ",%.17g", controller->y[k]);
}

#endif
