/* The logic the FMI 2 and FMI 3 functions share, written once (see fmu_instance.h): an
 * instance's storage and start values, the checks both standards word alike, the variable
 * table's reads and writes, the FMU state's image. No FMI header: the model knows nothing of
 * FMI, and this file nothing of a standard's status types or state machine. */
#include "fmu_instance.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

const char *const FMU_CATEGORIES[N_CATEGORIES] = {"logStatusWarning", "logStatusDiscard",
                                                  "logStatusError", "logStatusFatal", "logAll"};

/* ------------------------------------------------------------------ messages */

void fmu_repr(double x, char out[REPR_SIZE]) {
    if (isnan(x)) { strcpy(out, "nan"); return; }
    if (isinf(x)) { strcpy(out, x > 0 ? "inf" : "-inf"); return; }
    if (x == 0.0) { strcpy(out, signbit(x) ? "-0.0" : "0.0"); return; }
    int p;
    char e[32];
    for (p = 1; p <= 17; p++) {
        snprintf(e, sizeof e, "%.*e", p - 1, x);
        if (strtod(e, NULL) == x) break;
    }
    int exponent = atoi(strchr(e, 'e') + 1);
    if (exponent >= -5 + 1 && exponent < 16) {
        int decimals = p - 1 - exponent;
        snprintf(out, REPR_SIZE, "%.*f", decimals > 0 ? decimals : 0, x);
        if (!strchr(out, '.')) strcat(out, ".0");
    } else {
        char *mark = strchr(e, 'e');
        int sign = exponent < 0;
        int mag = sign ? -exponent : exponent;
        *mark = '\0';
        snprintf(out, REPR_SIZE, "%.30se%c%02d", e, sign ? '-' : '+', mag);
    }
}

int fmu_log_category(const char *name) {
    int known = -1;
    for (int j = 0; j < N_CATEGORIES; j++)
        if (name && strcmp(name, FMU_CATEGORIES[j]) == 0) known = j;
    return known;
}

/* ------------------------------------------------------------------ instance */

static size_t round_up(size_t n) { return (n + 15) & ~(size_t)15; }

/* the parts of an instance's allocation, in order: the standard's struct, inputs, outputs,
 * parameter block, core, name (an empty array still gets a slot of its own) */
static void part_sizes(const CamtModelClass *cls, size_t head, const char *name, size_t s[6]) {
    s[0] = head;
    s[1] = sizeof(double) * (size_t)(cls->n_inputs ? cls->n_inputs : 1);
    s[2] = sizeof(double) * (size_t)(cls->n_outputs ? cls->n_outputs : 1);
    s[3] = cls->params_size;
    s[4] = cls->model_size;
    s[5] = strlen(name) + 1;
}

size_t fmu_instance_bytes(const CamtModelClass *cls, size_t head, const char *name) {
    size_t s[6], total = 0;
    part_sizes(cls, head, name, s);
    for (int k = 0; k < 6; k++) total += round_up(s[k]);
    return total;
}

void fmu_instance_layout(FmuData *d, char *block, size_t head, const CamtModelClass *cls,
                         const char *name) {
    size_t s[6];
    part_sizes(cls, head, name, s);
    char *p = block + round_up(s[0]);
    d->inputs = (double *)p, p += round_up(s[1]);
    d->outputs = (double *)p, p += round_up(s[2]);
    d->params = p, p += round_up(s[3]);
    d->model = p, p += round_up(s[4]);
    d->name = p;
    memcpy(d->name, name, s[5]);
    d->cls = cls;
}

void fmu_start_values(FmuData *d) {
    const CamtModelClass *cls = d->cls;
    memset(d->model, 0, cls->model_size);
    memset(d->params, 0, cls->params_size);
    cls->default_params(d->params);
    for (int vr = 0; vr < cls->n_variables; vr++) {
        const CamtVariable *v = &cls->variables[vr];
        if (v->causality == CAMT_INPUT) d->inputs[v->index] = v->start;
        else if (v->causality == CAMT_OUTPUT) d->outputs[v->index] = v->start;
        else if (v->storage == CAMT_STORE_DOUBLE)
            *(double *)((char *)d->params + v->offset) = v->start;
        else if (v->storage == CAMT_STORE_INT)
            *(int *)((char *)d->params + v->offset) = (int)v->start;
    }
}

const char *fmu_token_problem(const CamtModelClass *cls, const char *arg, const char *token,
                              char *text, size_t n) {
    if (token && strcmp(token, cls->guid) == 0) return NULL;
    snprintf(text, n,
             "%s %.100s%s%s does not match this FMU's %s (a modelDescription.xml of another "
             "build?)", arg, token ? "'" : "", token ? token : "NULL", token ? "'" : "",
             cls->guid);
    return text;
}

const char *fmu_experiment_problem(int tolerance_defined, double tolerance, double start_time,
                                   int stop_time_defined, double stop_time, char *why,
                                   size_t n) {
    char a[REPR_SIZE], b[REPR_SIZE];
    if (!isfinite(start_time)) {
        fmu_repr(start_time, a);
        snprintf(why, n, "startTime = %s s is not a finite number", a);
        return why;
    }
    if (stop_time_defined && !(isfinite(stop_time) && stop_time >= start_time)) {
        fmu_repr(stop_time, a), fmu_repr(start_time, b);
        snprintf(why, n, "stopTime = %s s is not a finite number >= startTime = %s s", a, b);
        return why;
    }
    if (tolerance_defined && !(isfinite(tolerance) && tolerance > 0.0)) {
        fmu_repr(tolerance, a);
        snprintf(why, n, "tolerance = %s is not a finite number > 0", a);
        return why;
    }
    return NULL;
}

CamtStatus fmu_setup_outputs(FmuData *d, double start_time) {
    const CamtModelClass *cls = d->cls;
    CamtStatus status = cls->setup(d->model, d->params, d->inputs, start_time, 0, d->message);
    if (status == CAMT_OK)
        memcpy(d->outputs, cls->outputs(d->model), sizeof(double) * (size_t)cls->n_outputs);
    return status;
}

/* ------------------------------------------------------------------ variables */

const CamtVariable *fmu_lookup(const FmuData *d, unsigned vr, int type) {
    if (vr >= (unsigned)d->cls->n_variables) return NULL;
    const CamtVariable *v = &d->cls->variables[vr];
    return v->type == type ? v : NULL;
}

double fmu_value_of(const FmuData *d, const CamtVariable *v) {
    if (v->causality == CAMT_INPUT) return d->inputs[v->index];
    if (v->causality == CAMT_OUTPUT) return d->outputs[v->index];
    if (v->storage == CAMT_STORE_DOUBLE)
        return *(const double *)((const char *)d->params + v->offset);
    return (double)*(const int *)((const char *)d->params + v->offset);
}

void fmu_store(FmuData *d, const CamtVariable *v, double x) {
    if (v->causality == CAMT_INPUT) d->inputs[v->index] = x;
    else if (v->storage == CAMT_STORE_DOUBLE) *(double *)((char *)d->params + v->offset) = x;
    else *(int *)((char *)d->params + v->offset) = (int)x;
}

void fmu_describe_bad_vr(const FmuData *d, unsigned vr, const char *const type_names[],
                         const char *type_name, char *out, size_t n) {
    if (vr >= (unsigned)d->cls->n_variables) {
        snprintf(out, n, "value reference %u is not a variable of this FMU", vr);
        return;
    }
    const CamtVariable *v = &d->cls->variables[vr];
    snprintf(out, n, "variable '%s' (vr %u) is %s, not %s", v->name, vr, type_names[v->type],
             type_name);
}

int fmu_settable(const CamtVariable *v, unsigned vr, int before_exit, const char *exit_call,
                 char *why, size_t n) {
    if (v->causality == CAMT_OUTPUT) {
        snprintf(why, n, "variable '%s' (vr %u) is an output: outputs are computed by the FMU",
                 v->name, vr);
        return 0;
    }
    if (v->causality == CAMT_INPUT || v->variability == CAMT_TUNABLE) return 1;
    if (before_exit) return 1;
    snprintf(why, n, "variable '%s' (vr %u) is a fixed parameter and can only be set in "
             "instantiated or initializationMode, before %s", v->name, vr, exit_call);
    return 0;
}

/* ------------------------------------------------------------------ FMU state */

#define STATE_VERSION 1u
#define BYTE_ORDER_MARK 0x01020304u

typedef struct {
    char magic[8];
    uint32_t version, byte_order;
    char guid[64];
    uint64_t books, inputs, outputs, params, core, total;
} StateHeader;

size_t fmu_state_bytes(const FmuStateFormat *f, const CamtModelClass *cls) {
    return sizeof(StateHeader) + f->books_size + sizeof(double) * (size_t)cls->n_inputs +
           sizeof(double) * (size_t)cls->n_outputs + cls->params_size + cls->state_size;
}

static void expected_header(const FmuStateFormat *f, const CamtModelClass *cls,
                            StateHeader *h) {
    memset(h, 0, sizeof *h);
    memcpy(h->magic, f->magic, 8);
    h->version = STATE_VERSION;
    h->byte_order = BYTE_ORDER_MARK;
    snprintf(h->guid, sizeof h->guid, "%s", cls->guid);
    h->books = f->books_size;
    h->inputs = sizeof(double) * (uint64_t)cls->n_inputs;
    h->outputs = sizeof(double) * (uint64_t)cls->n_outputs;
    h->params = cls->params_size;
    h->core = cls->state_size;
    h->total = fmu_state_bytes(f, cls);
}

const char *fmu_state_problem(const FmuStateFormat *f, const CamtModelClass *cls,
                              const char *blob, size_t size) {
    StateHeader want, got;
    expected_header(f, cls, &want);
    if (size < sizeof got) return "the FMU state is too short to be a state of this FMU";
    memcpy(&got, blob, sizeof got);
    if (memcmp(got.magic, want.magic, 8) != 0) return f->foreign;
    if (got.version != want.version) return "the FMU state was saved by another format version";
    if (got.byte_order != want.byte_order) return "the FMU state was saved on another platform";
    if (memcmp(got.guid, want.guid, sizeof got.guid) != 0) return f->other_fmu;
    if (memcmp(&got, &want, sizeof got) != 0 || size != want.total)
        return "the FMU state's layout differs from this FMU's";
    if (!f->books_valid(blob + sizeof got)) return "the FMU state is corrupt";
    return NULL;
}

void fmu_state_write(const FmuStateFormat *f, const FmuData *d, const void *books,
                     int model_ready, char *blob) {
    const CamtModelClass *cls = d->cls;
    StateHeader h;
    expected_header(f, cls, &h);
    char *p = blob;
    memcpy(p, &h, sizeof h), p += sizeof h;
    memcpy(p, books, h.books), p += h.books;
    memcpy(p, d->inputs, h.inputs), p += h.inputs;
    memcpy(p, d->outputs, h.outputs), p += h.outputs;
    memcpy(p, d->params, h.params), p += h.params;
    if (model_ready) cls->save(d->model, p);
    else memset(p, 0, h.core);
}

const char *fmu_state_books(const char *blob) { return blob + sizeof(StateHeader); }

CamtStatus fmu_state_restore(const FmuStateFormat *f, FmuData *d, const char *blob,
                             int model_ready, double start_time) {
    const CamtModelClass *cls = d->cls;
    const char *p = blob + sizeof(StateHeader) + f->books_size;
    const char *inputs = p;
    p += sizeof(double) * (size_t)cls->n_inputs;
    const char *outputs = p;
    p += sizeof(double) * (size_t)cls->n_outputs;
    const char *params = p;
    p += cls->params_size;
    if (model_ready) {
        /* the model is rebuilt from the saved parameters, then given the saved state */
        if (cls->setup(d->model, params, (const double *)inputs, start_time, 1, d->message) !=
                CAMT_OK ||
            cls->restore(d->model, p, d->message) != CAMT_OK)
            return CAMT_BAD_STATE;
    } else {
        memset(d->model, 0, cls->model_size);
    }
    memcpy(d->inputs, inputs, sizeof(double) * (size_t)cls->n_inputs);
    memcpy(d->outputs, outputs, sizeof(double) * (size_t)cls->n_outputs);
    memcpy(d->params, params, cls->params_size);
    return CAMT_OK;
}

const char *fmu_state_serialize(const FmuStateFormat *f, const CamtModelClass *cls,
                                const char *state, char *out, size_t size, char *why,
                                size_t n) {
    size_t bytes = fmu_state_bytes(f, cls);
    const char *problem = fmu_state_problem(f, cls, state, bytes);
    if (problem) return problem;
    if (size < bytes) {
        snprintf(why, n, "size = %zu bytes is less than the serialized size, %zu bytes", size,
                 bytes);
        return why;
    }
    memcpy(out, state, bytes);
    return NULL;
}
