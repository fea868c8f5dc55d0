/* CamtDriver.fmu: the generic model interface (model.h) onto a scenario's driver — the
 * torque-demand and grade tables and the shift requests of camt_driver_fmu.h, generated from
 * the scenario by fmus/driver_codegen.py. The same rules as orchestration/scenario/driver.py, on the
 * same doubles: a table is held outside its range and linear inside (the same bisection and
 * interpolation formula); the request is the latest timed request due by t
 * (at <= t + 1e-12), then each threshold trigger not yet fired whose plant signal is above
 * (below) its threshold fires once and sets the request.
 *
 * Timing: the outputs after fmi2DoStep(t, h) are the driver's values at t + h, from the plant
 * signals set before the step (those at t); in initialization mode and at its end, the values
 * at the start time. Time-only inputs are thus exact at every communication point; a threshold
 * trigger or a grade over distance sees the plant one step late under a Jacobi master (the
 * driver's outputs cannot depend on plant outputs of the same instant there).
 * The grid is start + k·h, h the run's first step, as the controller's (controller_model.c):
 * the host's t is put back on it, so a table breakpoint or a request time on a grid point is
 * met on the same side whatever the host's time arithmetic. */
#include <math.h>
#include <string.h>

#include "camt_driver_fmu.h"

typedef struct {
    double start_time;
    double h; /* the run's step: the first step's h (0 before it) */
    int request;
    int fired[CAMT_DRIVER_N_TRIGGERS ? CAMT_DRIVER_N_TRIGGERS : 1];
    double outputs[CAMT_DRIVER_N_OUTPUTS];
} CamtDriver;

/* A host's t within this many steps of a grid point is that grid point. */
#define GRID_TOLERANCE 1e-6

static double table(const double *xs, const double *ys, int n, double x) {
    if (x <= xs[0]) return ys[0];
    if (x >= xs[n - 1]) return ys[n - 1];
    int lo = 0, hi = n - 1;
    while (hi - lo > 1) {
        int mid = (lo + hi) / 2;
        if (xs[mid] <= x)
            lo = mid;
        else
            hi = mid;
    }
    double w = (x - xs[lo]) / (xs[hi] - xs[lo]);
    return ys[lo] + w * (ys[hi] - ys[lo]);
}

static void evaluate(CamtDriver *m, double t, const double *u) {
    int due = 0;
    while (due < CAMT_DRIVER_N_TIMED && camt_driver_timed_at[due] <= t + CAMT_DRIVER_DUE_SLACK)
        due++;
    if (due) m->request = camt_driver_timed_gear[due - 1];
    for (int k = 0; k < CAMT_DRIVER_N_TRIGGERS; k++) {
        const CamtDriverTrigger *g = &camt_driver_triggers[k];
        if (m->fired[k]) continue;
        double v = u[g->input];
        if (g->above ? v > g->threshold : v < g->threshold) {
            m->fired[k] = 1;
            m->request = g->gear;
        }
    }
    double grade_x = t;
    if (CAMT_DRIVER_GRADE_POSITION_INPUT >= 0) grade_x = u[CAMT_DRIVER_GRADE_POSITION_INPUT];
    m->outputs[CAMT_DRIVER_OUT_TORQUE_DEMAND] =
        table(camt_driver_demand_x, camt_driver_demand_y, CAMT_DRIVER_N_DEMAND, t);
    m->outputs[CAMT_DRIVER_OUT_GEAR_REQUEST] = m->request;
    m->outputs[CAMT_DRIVER_OUT_ROAD_GRADE] =
        table(camt_driver_grade_x, camt_driver_grade_y, CAMT_DRIVER_N_GRADE, grade_x);
}

static void default_params(void *params) { ((CamtDriverFmuParams *)params)->unused = 0; }

static CamtStatus setup(void *model, const void *params, const double *inputs, double start_time,
                        int for_restore, char *message) {
    CamtDriver *m = model;
    (void)params, (void)message;
    memset(m, 0, sizeof *m);
    m->start_time = start_time;
    if (!for_restore) evaluate(m, start_time, inputs);
    return CAMT_OK;
}

static CamtStatus do_step(void *model, double t, double h, const double *inputs, char *message) {
    CamtDriver *m = model;
    (void)message;
    if (m->h == 0.0) m->h = h;
    /* t + h as a master that counts steps has it: start + (k + 1)·h */
    double k = nearbyint((t - m->start_time) / m->h);
    double next = t + h;
    if (fabs(t - (m->start_time + k * m->h)) <= GRID_TOLERANCE * m->h &&
        fabs(h - m->h) <= GRID_TOLERANCE * m->h)
        next = m->start_time + (k + 1.0) * m->h;
    evaluate(m, next, inputs);
    return CAMT_OK;
}

static const double *outputs(const void *model) { return ((const CamtDriver *)model)->outputs; }

static void save(const void *model, void *state) { memcpy(state, model, sizeof(CamtDriver)); }

static CamtStatus restore(void *model, const void *state, char *message) {
    (void)message;
    memcpy(model, state, sizeof(CamtDriver));
    return CAMT_OK;
}

const CamtModelClass camt_model_class = {
    CAMT_DRIVER_FMU_MODEL_IDENTIFIER,
    CAMT_DRIVER_FMU_GUID,
    sizeof(CamtDriver),
    sizeof(CamtDriverFmuParams),
    sizeof(CamtDriver),
    CAMT_DRIVER_N_INPUTS,
    CAMT_DRIVER_N_OUTPUTS,
    CAMT_DRIVER_FMU_N_VARIABLES,
    camt_driver_fmu_variables,
    CAMT_DRIVER_FMU_VARIABLE_STEP,
    default_params,
    setup,
    do_step,
    outputs,
    save,
    restore,
    NULL,
    NULL, /* do_step_to_event: never returns early */
};
