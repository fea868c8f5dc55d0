/* The master's communication steps between two stops, in one foreign call: the loop of
 * camt.orchestration.cosim.master.run over two sides that each step with their inputs in place, with
 * the same arithmetic, the same order of calls and the same copies as the Python loop, so
 * that a run is bit for bit the same whichever loop made a step.
 *
 * A side is a function `step(arg, t, h)` (and optionally `push(arg)`, called before it, as
 * the master's push) with its inputs at `inputs` (gathered from the master's signal vector
 * through `gather` before the step) and its outputs at `outputs` (copied into the signal
 * vector at `out_at` after it; none for an FMU, whose reads write the signal vector). The
 * in-process cores of the monolithic backend are sides through the two adapters below (the
 * plant's call block, the controller's exchange block); an FMU is a side through
 * fmu_exchange.c's push and step_read. A side's nonzero return stops the loop right after
 * that call, before its outputs are copied: Python then does what the slave's own step
 * does with the code (events logged, or the error raised) and finishes the step.
 *
 * Rows are recorded as the Python loop records them: the signals after the step (without
 * the time) into row k + 1, then its time t0 + (k + 1) h, last, so that a row with a time is
 * complete. */
#include <stddef.h>
#include <string.h>

typedef int (*camt_side_push)(void *arg);
typedef int (*camt_side_step)(void *arg, double t, double h);

/* keep in step with camt.orchestration.cosim.native.segment_loop.Side */
typedef struct {
    camt_side_push push;    /* NULL, or: set the inputs (an FMU's setReal/setInteger) */
    camt_side_step step;
    void *arg;
    int time_offset;        /* 1: the side steps with t + h (the controller's sample time) */
    double *inputs;         /* n_in: the side's inputs, in its transfer order */
    const long long *gather; /* inputs[j] = signals[gather[j]] */
    size_t n_in;
    const double *outputs;  /* n_out: the side's outputs after a step */
    size_t out_at, n_out;   /* signals[out_at + j] = outputs[j] */
} camt_side;

enum { SCHEME_JACOBI = 0, SCHEME_PLANT_FIRST = 1, SCHEME_CONTROLLER_FIRST = 2 };
enum { STOP_DONE = 0, STOP_PLANT = 1, STOP_CONTROLLER = 2 };

/* keep in step with camt.orchestration.cosim.native.segment_loop.Loop */
typedef struct {
    camt_side plant, controller;
    int scheme;
    double t0, h;
    double *signals; /* width: the master's signal vector (a trace row) */
    double *rows;    /* the trace rows, flat, row k at k · width */
    size_t width;
    long long k;     /* out: the step where the loop stopped */
    int why;         /* out: STOP_* */
    int code;        /* out: the side's return code */
} camt_loop;

static void gather(const camt_side *s, const double *signals)
{
    size_t j;
    for (j = 0; j < s->n_in; j++) s->inputs[j] = signals[s->gather[j]];
}

static int push_side(const camt_side *s)
{
    return s->push ? s->push(s->arg) : 0;
}

static int step_side(const camt_side *s, double t, double h)
{
    return s->step(s->arg, s->time_offset ? t + h : t, h);
}

/* the master's advance: push, then step */
static int advance_side(const camt_side *s, double t, double h)
{
    int rc = push_side(s);
    return rc ? rc : step_side(s, t, h);
}

static void scatter(const camt_side *s, double *signals)
{
    if (s->n_out) memcpy(signals + s->out_at, s->outputs, s->n_out * sizeof(double));
}

static void record(camt_loop *L, long long k)
{
    double *row = L->rows + (size_t)(k + 1) * L->width;
    memcpy(row + 1, L->signals + 1, (L->width - 1) * sizeof(double));
    row[0] = L->t0 + (double)(k + 1) * L->h; /* last: a row with a time is complete */
}

static int stop(camt_loop *L, long long k, int why, int code)
{
    L->k = k;
    L->why = why;
    L->code = code;
    return why;
}

/* Steps k0 .. k1 − 1; returns STOP_DONE (L->k = k1) or which side stopped it at step L->k. */
int camt_loop_run(camt_loop *L, long long k0, long long k1)
{
    const double t0 = L->t0, h = L->h;
    double *sig = L->signals;
    long long k;
    int rc;
    for (k = k0; k < k1; k++) {
        const double t = t0 + (double)k * h;
        if (L->scheme == SCHEME_JACOBI) { /* gather, push, step both; as the master */
            gather(&L->plant, sig);
            gather(&L->controller, sig);
            if ((rc = push_side(&L->plant)) != 0) return stop(L, k, STOP_PLANT, rc);
            if ((rc = push_side(&L->controller)) != 0) return stop(L, k, STOP_CONTROLLER, rc);
            if ((rc = step_side(&L->plant, t, h)) != 0) return stop(L, k, STOP_PLANT, rc);
            scatter(&L->plant, sig);
            if ((rc = step_side(&L->controller, t, h)) != 0)
                return stop(L, k, STOP_CONTROLLER, rc);
            scatter(&L->controller, sig);
        } else if (L->scheme == SCHEME_PLANT_FIRST) {
            gather(&L->plant, sig);
            if ((rc = advance_side(&L->plant, t, h)) != 0) return stop(L, k, STOP_PLANT, rc);
            scatter(&L->plant, sig);
            gather(&L->controller, sig);
            if ((rc = advance_side(&L->controller, t, h)) != 0)
                return stop(L, k, STOP_CONTROLLER, rc);
            scatter(&L->controller, sig);
        } else {
            gather(&L->controller, sig);
            if ((rc = advance_side(&L->controller, t, h)) != 0)
                return stop(L, k, STOP_CONTROLLER, rc);
            scatter(&L->controller, sig);
            gather(&L->plant, sig);
            if ((rc = advance_side(&L->plant, t, h)) != 0) return stop(L, k, STOP_PLANT, rc);
            scatter(&L->plant, sig);
        }
        record(L, k);
    }
    return stop(L, k1, STOP_DONE, 0);
}

/* ------------------------------------------------------------------ the in-process cores */

/* The plant core as a side: t and h into its call block (CamtPlant.call: t, h, inputs),
 * then camt_plant_step_call (its address passed in: this helper links to no core). */
typedef struct {
    int (*step_call)(void *model);
    void *model;
    double *call;
} camt_plant_side;

int camt_loop_plant_step(void *arg, double t, double h)
{
    camt_plant_side *p = arg;
    p->call[0] = t;
    p->call[1] = h;
    return p->step_call(p->model);
}

/* The controller core as a side: t and h into its exchange block (t, h, inputs, outputs),
 * then camt_controller_step_io. */
typedef struct {
    int (*step_io)(void *model);
    void *model;
    double *io;
} camt_controller_side;

int camt_loop_controller_step(void *arg, double t, double h)
{
    camt_controller_side *c = arg;
    c->io[0] = t;
    c->io[1] = h;
    return c->step_io(c->model);
}
