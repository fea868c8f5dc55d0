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
 */
#include <math.h>
#include <stddef.h>
#include <string.h>

typedef int (*set_real_fn)(void *, const unsigned *, size_t, const double *);
typedef int (*set_int_fn)(void *, const unsigned *, size_t, const int *);
typedef int (*do_step_fn)(void *, double, double, int);
typedef int (*get_real_fn)(void *, const unsigned *, size_t, double *);
typedef int (*get_int_fn)(void *, const unsigned *, size_t, int *);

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
} camt_exchange_ctx;

enum { EX_OK = 0, EX_SET_REAL = 1, EX_SET_INT = 2, EX_DO_STEP = 3, EX_GET_REAL = 4,
       EX_GET_INT = 5, EX_NONFINITE = 6 };

int camt_exchange_push(camt_exchange_ctx *c)
{
    int status;
    if (c->n_in_real) {
        c->hb[0] = c->c_set_real;
        status = c->set_real(c->comp, c->vr_in_real, c->n_in_real, c->inputs);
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
            status = c->set_int(c->comp, c->vr_in_int, c->n_in_int, c->in_int);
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
    status = c->do_step(c->comp, t, h, 1);
    if (status > 1) {
        c->status = status;
        return EX_DO_STEP;
    }
    if (c->n_out_real) {
        c->hb[0] = c->c_get_real;
        status = c->get_real(c->comp, c->vr_out_real, c->n_out_real, c->outputs);
        if (status > 1) {
            c->status = status;
            return EX_GET_REAL;
        }
    }
    if (c->n_out_int) {
        c->hb[0] = c->c_get_int;
        status = c->get_int(c->comp, c->vr_out_int, c->n_out_int, c->out_int);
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
