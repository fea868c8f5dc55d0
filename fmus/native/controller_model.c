/* ShiftController.fmu: the generic model interface (model.h) onto the controller core
 * (controller.h).
 *
 * Timing: fmi2DoStep(t, h) takes the inputs set before it as the measurements at t + h and
 * computes the commands for [t + h, t + 2h] (camt_controller_step at t + h), so that under
 * Gauss–Seidel with the plant first the loop closes over one communication step, as on an
 * ECU. In initialization mode and at its end the outputs are the bumpless holding command
 * for the inputs set so far (camt_controller_initial_outputs); inputs the step would refuse
 * fail the initialization. */
#include <string.h>

#include "camt_controller_fmu.h"
#include "controller.h"

static void default_params(void *params) {
    camt_controller_default_params(&((CamtControllerFmuParams *)params)->core);
}

static CamtStatus setup(void *model, const void *params, const double *inputs, double start_time,
                        int for_restore, char *message) {
    CamtController *m = model;
    const CamtControllerFmuParams *p = params;
    (void)start_time;
    CamtStatus status = camt_controller_check_params(&p->core, message);
    if (status != CAMT_OK) return status;
    status = camt_controller_init(m, &p->core);
    if (status == CAMT_OK && !for_restore) status = camt_controller_initial_outputs(m, inputs);
    if (status != CAMT_OK) memcpy(message, m->message, CAMT_MESSAGE_SIZE);
    return status;
}

static CamtStatus do_step(void *model, double t, double h, const double *inputs, char *message) {
    CamtController *m = model;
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
    sizeof(CamtController),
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
};
