/* One communication step of an FMU in one foreign call: the per-step sequence of
 * camt.orchestration.cosim.slaves.FmuSlave (push, doStep, read), with the fmi2 functions of the
 * already-loaded FMU binary passed as addresses in a context built once.
 *
 * Same semantics as the pure-ctypes path: the heartbeat code is stored before each fmi2
 * call; the Real inputs are set if there are any; the Integer inputs only when their doubles
 * (bit patterns) changed since the last set (then converted to int); doStep(t, h, fmi2True);
 * getReal; getInteger (written as doubles at their positions of the outputs); hb[t_slot] =
 * t + h; every output tested for finiteness. A status > 1 (worse than Warning) stops the
 * sequence: the function returns which call failed (EX_*) with the status in ctx->status,
 * and the Python side raises its usual error. No FMI headers: the types are declared here.
 *
 * FMI 3.0 (ctx->fmi3): the same sequence over fmi3SetFloat64 / fmi3SetInt32 / fmi3DoStep /
 * fmi3GetFloat64 / fmi3GetInt32, whose addresses take the fmi2 ones' places in the context
 * (the calls take nValues = nValueReferences: every port is a scalar). fmi3DoStep's flags
 * are checked: terminateSimulation or an earlyReturn (the master drives these slaves with
 * earlyReturnAllowed false) stops the sequence with EX_FLAGS, the flags in ctx->flags (bit 0
 * terminateSimulation, bit 1 earlyReturn) and lastSuccessfulTime in ctx->last_time.
 */
#include <math.h>
#include <stdbool.h>
#include <stddef.h>
#include <string.h>

typedef int (*set_real_fn)(void *, const unsigned *, size_t, const double *);
typedef int (*set_int_fn)(void *, const unsigned *, size_t, const int *);
typedef int (*do_step_fn)(void *, double, double, int);
typedef int (*get_real_fn)(void *, const unsigned *, size_t, double *);
typedef int (*get_int_fn)(void *, const unsigned *, size_t, int *);
typedef int (*set_real3_fn)(void *, const unsigned *, size_t, const double *, size_t);
typedef int (*set_int3_fn)(void *, const unsigned *, size_t, const int *, size_t);
typedef int (*do_step3_fn)(void *, double, double, bool, bool *, bool *, bool *, double *);
typedef int (*get_real3_fn)(void *, const unsigned *, size_t, double *, size_t);
typedef int (*get_int3_fn)(void *, const unsigned *, size_t, int *, size_t);

/* keep in step with camt.orchestration.cosim.native.ExchangeContext */
typedef struct {
    void *comp;
    set_real_fn set_real;
    set_int_fn set_int;
    do_step_fn do_step;
    get_real_fn get_real;
    get_int_fn get_int;
    double *hb;
    size_t t_slot;
    double c_set_real, c_set_int, c_do_step, c_get_real, c_get_int;
    size_t n_in_real, n_in_int, n_out_real, n_out_int, n_out;
    const unsigned *vr_in_real, *vr_in_int, *vr_out_real, *vr_out_int;
    const double *inputs;       /* Real inputs, then the Integer ones as doubles */
    int *in_int;                /* n_in_int */
    double *outputs;            /* n_out */
    int *out_int;               /* n_out_int */
    const long long *out_int_positions;
    double *last_ints;          /* n_in_int: the Integer inputs last set */
    int have_last;
    int status;                 /* the failing status */
    int fmi3;                   /* 1: the addresses are the FMI 3 functions */
    int flags;                  /* FMI 3, EX_FLAGS: bit 0 terminateSimulation, bit 1 earlyReturn */
    double last_time;           /* FMI 3: lastSuccessfulTime of the last doStep */
} camt_exchange_ctx;

enum { EX_OK = 0, EX_SET_REAL = 1, EX_SET_INT = 2, EX_DO_STEP = 3, EX_GET_REAL = 4,
       EX_GET_INT = 5, EX_NONFINITE = 6, EX_FLAGS = 7 };

/* The calls of either version (the FMI 3 ones with nValues = nValueReferences). */
static int set_real(camt_exchange_ctx *c, const unsigned *vr, size_t n, const double *v)
{
    return c->fmi3 ? ((set_real3_fn)(void (*)(void))c->set_real)(c->comp, vr, n, v, n)
                   : c->set_real(c->comp, vr, n, v);
}

static int set_int(camt_exchange_ctx *c, const unsigned *vr, size_t n, const int *v)
{
    return c->fmi3 ? ((set_int3_fn)(void (*)(void))c->set_int)(c->comp, vr, n, v, n)
                   : c->set_int(c->comp, vr, n, v);
}

static int get_real(camt_exchange_ctx *c, const unsigned *vr, size_t n, double *v)
{
    return c->fmi3 ? ((get_real3_fn)(void (*)(void))c->get_real)(c->comp, vr, n, v, n)
                   : c->get_real(c->comp, vr, n, v);
}

static int get_int(camt_exchange_ctx *c, const unsigned *vr, size_t n, int *v)
{
    return c->fmi3 ? ((get_int3_fn)(void (*)(void))c->get_int)(c->comp, vr, n, v, n)
                   : c->get_int(c->comp, vr, n, v);
}

int camt_exchange_push(camt_exchange_ctx *c)
{
    int status;
    if (c->n_in_real) {
        c->hb[0] = c->c_set_real;
        status = set_real(c, c->vr_in_real, c->n_in_real, c->inputs);
        if (status > 1) {
            c->status = status;
            return EX_SET_REAL;
        }
    }
    if (c->n_in_int) {
        const double *ints = c->inputs + c->n_in_real;
        size_t bytes = c->n_in_int * sizeof(double);
        if (!c->have_last || memcmp(ints, c->last_ints, bytes) != 0) {
            size_t k;
            for (k = 0; k < c->n_in_int; k++)
                c->in_int[k] = (int)ints[k];
            c->hb[0] = c->c_set_int;
            status = set_int(c, c->vr_in_int, c->n_in_int, c->in_int);
            memcpy(c->last_ints, ints, bytes);
            c->have_last = 1;
            if (status > 1) {
                c->status = status;
                return EX_SET_INT;
            }
        }
    }
    return EX_OK;
}

int camt_exchange_step_read(camt_exchange_ctx *c, double t, double h)
{
    int status;
    size_t k;
    c->hb[0] = c->c_do_step;
    if (c->fmi3) {
        bool event = false, terminate = false, early = false;
        status = ((do_step3_fn)(void (*)(void))c->do_step)(c->comp, t, h, true, &event,
                                                            &terminate, &early, &c->last_time);
        if (status <= 1 && (terminate || early)) {
            c->flags = (terminate ? 1 : 0) | (early ? 2 : 0);
            c->status = status;
            return EX_FLAGS;
        }
    } else {
        status = c->do_step(c->comp, t, h, 1);
    }
    if (status > 1) {
        c->status = status;
        return EX_DO_STEP;
    }
    if (c->n_out_real) {
        c->hb[0] = c->c_get_real;
        status = get_real(c, c->vr_out_real, c->n_out_real, c->outputs);
        if (status > 1) {
            c->status = status;
            return EX_GET_REAL;
        }
    }
    if (c->n_out_int) {
        c->hb[0] = c->c_get_int;
        status = get_int(c, c->vr_out_int, c->n_out_int, c->out_int);
        if (status > 1) {
            c->status = status;
            return EX_GET_INT;
        }
        for (k = 0; k < c->n_out_int; k++)
            c->outputs[c->out_int_positions[k]] = (double)c->out_int[k];
    }
    c->hb[c->t_slot] = t + h;
    for (k = 0; k < c->n_out; k++)
        if (!isfinite(c->outputs[k]))
            return EX_NONFINITE;
    return EX_OK;
}

int camt_exchange_push_step_read(camt_exchange_ctx *c, double t, double h)
{
    int code = camt_exchange_push(c);
    return code ? code : camt_exchange_step_read(c, t, h);
}
