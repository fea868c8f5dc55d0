/* The generic model interface between the FMI functions (fmi2_functions.c, fmi3_functions.c
 * and what they share, fmu_instance.c: each written once) and a component's core: a class descriptor with the sizes, the generated variable table and
 * a handful of callbacks. The core knows nothing of FMI; the glue file of a component
 * (plant_model.c, controller_model.c) fills one CamtModelClass named camt_model_class.
 *
 * Storage the FMI layer owns per instance: the inputs (an array of doubles in input-port
 * order, Integer and Boolean ports as exact doubles, as the cores take them), the parameter
 * block (the generated Camt<C>FmuParams struct: the core's parameter struct plus the
 * parameters only the FMU has) and the core's model struct (model_size bytes, zeroed). */
#ifndef CAMT_MODEL_H
#define CAMT_MODEL_H

#include <stddef.h>

#include "camt_common.h"

typedef enum { CAMT_REAL = 0, CAMT_INTEGER = 1, CAMT_BOOLEAN = 2 } CamtVarType;
typedef enum { CAMT_INPUT = 0, CAMT_OUTPUT = 1, CAMT_PARAMETER = 2 } CamtCausality;
typedef enum {
    CAMT_CONTINUOUS = 0, CAMT_DISCRETE = 1, CAMT_FIXED = 2, CAMT_TUNABLE = 3
} CamtVariability;
/* How a parameter is stored in the parameter block. */
typedef enum { CAMT_STORE_NONE = 0, CAMT_STORE_DOUBLE = 1, CAMT_STORE_INT = 2 } CamtStorage;

/* One row of the generated value-reference table; the value reference is the row index. */
typedef struct {
    const char *name;
    unsigned char type, causality, variability, storage;
    int index;      /* input: index in inputs[]; output: index in outputs[]; parameter: -1 */
    size_t offset;  /* parameter: offset of its member in the parameter block */
    double min, max; /* -INFINITY / INFINITY when the port declares none */
    double start;
} CamtVariable;

typedef struct {
    const char *model_identifier, *guid;
    size_t model_size;  /* sizeof the core's model struct */
    size_t params_size; /* sizeof the parameter block */
    size_t state_size;  /* sizeof the core's complete state (what save writes) */
    int n_inputs, n_outputs, n_variables;
    const CamtVariable *variables;
    int variable_step;  /* canHandleVariableCommunicationStepSize */

    /* The parameter block's defaults (before the table's start values are written). */
    void (*default_params)(void *params);
    /* Check the parameters and build the model at start_time from them (and from the
     * inputs where the component needs them): the outputs are valid after it. Used in
     * initialization mode for the initial outputs (InitialUnknowns), at
     * fmi2ExitInitializationMode, and before restore. `for_restore`: the state restored
     * next brings the outputs (no initial command is computed from the inputs). */
    CamtStatus (*setup)(void *model, const void *params, const double *inputs,
                        double start_time, int for_restore, char *message);
    /* One communication step from t; on failure the model is unchanged or rolled back and
     * the message says why. */
    CamtStatus (*do_step)(void *model, double t, double h, const double *inputs,
                          char *message);
    const double *(*outputs)(const void *model);
    void (*save)(const void *model, void *state);
    CamtStatus (*restore)(void *model, const void *state, char *message);
    /* A warning of the last call, or NULL (e.g. a sample period the loops do not like);
     * optional. */
    const char *(*warning)(void *model);
    /* Optional (NULL: the component never returns early; FMI 3 only): do_step, ending at the
     * first event the core locates inside the step, just past it (the event's discrete
     * change done). *t_reached: the time the model is at after the call (t + h without an
     * event inside). A component with it declares mightReturnEarlyFromDoStep and
     * hasEventMode in its FMI 3 modelDescription. */
    CamtStatus (*do_step_to_event)(void *model, double t, double h, const double *inputs,
                                   double *t_reached, char *message);
} CamtModelClass;

extern const CamtModelClass camt_model_class;

#endif /* CAMT_MODEL_H */
