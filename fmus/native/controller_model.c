/* ShiftController.fmu: the generic model interface (model.h) onto the controller core
 * (controller.h).
 *
 * Timing: fmi2DoStep(t, h) takes the inputs set before it as the measurements at t + h and
 * computes the commands for [t + h, t + 2h] (camt_controller_step at t + h), so that under
 * Gauss–Seidel with the plant first the loop closes over one communication step, as on an
 * ECU. In initialization mode and at its end the outputs are the bumpless holding command
 * for the inputs set so far (camt_controller_initial_outputs); inputs the step would refuse
 * fail the initialization.
 *
 * The sample instants are t_k = start + k·h, h the run's first step (the controller runs at
 * one h). A host's communication point and step are put back on that grid before the core
 * sees them: Ecos accumulates its time in floating point (t += h), libcosim converts integer
 * nanoseconds (h = double(t_k+1) - double(t_k) jitters by ulps), so t drifts from
 * start + k·h by ulps; the core ends a stage when elapsed / t_stage >= 1 and stage
 * durations are whole numbers of steps, so an ulp decided whether a stage lasted one step
 * more (Ecos: the engage stage of a 1→2 upshift began one step late, 1e-2 relative). */
#include <math.h>
#include <string.h>

#include "camt_controller_fmu.h"
#include "controller.h"

/* The core and the start of the sample grid. The core comes first: outputs, save and
 * restore see the model as a CamtController. */
typedef struct {
    CamtController core;
    double start_time;
    double h; /* the run's step: the first step's h (0 before it) */
} ControllerModel;

/* A host's t within this many steps of a grid point is that grid point (ulps of a running
 * sum or of a nanosecond conversion are ~1e-10 of h; a t this far off is no round-off). */
#define GRID_TOLERANCE 1e-6

static void default_params(void *params) {
    camt_controller_default_params(&((CamtControllerFmuParams *)params)->core);
}

static CamtStatus setup(void *model, const void *params, const double *inputs, double start_time,
                        int for_restore, char *message) {
    CamtController *m = &((ControllerModel *)model)->core;
    const CamtControllerFmuParams *p = params;
    ((ControllerModel *)model)->start_time = start_time;
    ((ControllerModel *)model)->h = 0.0;
    CamtStatus status = camt_controller_check_params(&p->core, message);
    if (status != CAMT_OK) return status;
    status = camt_controller_init(m, &p->core);
    if (status == CAMT_OK && !for_restore) status = camt_controller_initial_outputs(m, inputs);
    if (status != CAMT_OK) memcpy(message, m->message, CAMT_MESSAGE_SIZE);
    return status;
}

static CamtStatus do_step(void *model, double t, double h, const double *inputs, char *message) {
    CamtController *m = &((ControllerModel *)model)->core;
    ControllerModel *c = model;
    if (c->h == 0.0) c->h = h;
    /* the same expression as a master that counts steps (t0 + k·h): bit-identical there */
    double grid = c->start_time + nearbyint((t - c->start_time) / c->h) * c->h;
    if (fabs(t - grid) <= GRID_TOLERANCE * c->h && fabs(h - c->h) <= GRID_TOLERANCE * c->h)
        t = grid, h = c->h;
    CamtStatus status = camt_controller_step(m, t + h, h, inputs);
    if (status != CAMT_OK) memcpy(message, m->message, CAMT_MESSAGE_SIZE);
    return status;
}

static const double *outputs(const void *model) {
    return ((const CamtController *)model)->outputs;
}

static void save(const void *model, void *state) { camt_controller_save(model, state); }

static CamtStatus restore(void *model, const void *state, char *message) {
    CamtController *m = model;
    CamtStatus status = camt_controller_restore(m, state);
    if (status != CAMT_OK) memcpy(message, m->message, CAMT_MESSAGE_SIZE);
    return status;
}

/* The SampleRateWarning of a step that changed the sample period (ω_c·h too large). */
static const char *warning(void *model) {
    CamtController *m = model;
    return m->sample_rate_warning ? m->message : NULL;
}

const CamtModelClass camt_model_class = {
    CAMT_CONTROLLER_FMU_MODEL_IDENTIFIER,
    CAMT_CONTROLLER_FMU_GUID,
    sizeof(ControllerModel),
    sizeof(CamtControllerFmuParams),
    sizeof(CamtControllerState),
    CAMT_CONTROLLER_N_INPUTS,
    CAMT_CONTROLLER_N_OUTPUTS,
    CAMT_CONTROLLER_FMU_N_VARIABLES,
    camt_controller_fmu_variables,
    CAMT_CONTROLLER_FMU_VARIABLE_STEP,
    default_params,
    setup,
    do_step,
    outputs,
    save,
    restore,
    warning,
    NULL, /* do_step_to_event: never returns early */
};
