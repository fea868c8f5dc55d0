/* CamtPlant.fmu: the generic model interface (model.h) onto the plant core (plant.h).
 *
 * The FMU's parameters are the core's CamtPlantParams plus the initial operating point
 * (initial_gear, initial_vehicle_speed, initial_motor_torque, initial_road_grade), from which
 * the consistent initial state is solved when the model is set up: in initialization mode
 * for the initial outputs, at fmi2ExitInitializationMode, and before a restore. */
#include <string.h>

#include "camt_plant_fmu.h"
#include "plant.h"
#include "plant_to_event.h"

static void default_params(void *params) {
    camt_plant_default_params(&((CamtPlantFmuParams *)params)->core);
}

static CamtStatus setup(void *model, const void *params, const double *inputs, double start_time,
                        int for_restore, char *message) {
    CamtPlant *m = model;
    const CamtPlantFmuParams *p = params;
    CamtPlantInitial initial;
    (void)inputs, (void)for_restore; /* the plant reads no input before its first step */
    CamtStatus status = camt_plant_check_params(&p->core, message);
    if (status != CAMT_OK) return status;
    status = camt_plant_consistent_initial_state(&p->core, p->initial_gear,
                                                 p->initial_vehicle_speed,
                                                 p->initial_motor_torque, p->initial_road_grade,
                                                 &initial, message);
    if (status != CAMT_OK) return status;
    status = camt_plant_init(m, &p->core, &initial, start_time);
    if (status != CAMT_OK) memcpy(message, m->message, CAMT_MESSAGE_SIZE);
    return status;
}

static CamtStatus do_step(void *model, double t, double h, const double *inputs, char *message) {
    CamtPlant *m = model;
    CamtStatus status = camt_plant_step(m, t, h, inputs);
    if (status != CAMT_OK) memcpy(message, m->message, CAMT_MESSAGE_SIZE);
    return status;
}

/* FMI 3 early return: the step ends just past the first event located inside it. */
static CamtStatus do_step_to_event(void *model, double t, double h, const double *inputs,
                                   double *t_reached, char *message) {
    CamtPlant *m = model;
    double event_time;
    CamtStatus status = camt_plant_step_to_event(m, t, h, inputs, t_reached, &event_time);
    if (status != CAMT_OK) memcpy(message, m->message, CAMT_MESSAGE_SIZE);
    return status;
}

static const double *outputs(const void *model) { return ((const CamtPlant *)model)->outputs; }

static void save(const void *model, void *state) { camt_plant_save(model, state); }

static CamtStatus restore(void *model, const void *state, char *message) {
    CamtPlant *m = model;
    CamtStatus status = camt_plant_restore(m, state);
    if (status != CAMT_OK) memcpy(message, m->message, CAMT_MESSAGE_SIZE);
    return status;
}

const CamtModelClass camt_model_class = {
    CAMT_PLANT_FMU_MODEL_IDENTIFIER,
    CAMT_PLANT_FMU_GUID,
    sizeof(CamtPlant),
    sizeof(CamtPlantFmuParams),
    sizeof(CamtPlantState),
    CAMT_PLANT_N_INPUTS,
    CAMT_PLANT_N_OUTPUTS,
    CAMT_PLANT_FMU_N_VARIABLES,
    camt_plant_fmu_variables,
    CAMT_PLANT_FMU_VARIABLE_STEP,
    default_params,
    setup,
    do_step,
    outputs,
    save,
    restore,
    NULL,
    do_step_to_event,
};
