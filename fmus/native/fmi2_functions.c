/* The FMI 2.0 co-simulation functions, written once for every component of the project over
 * the generic model interface of model.h (the shape of modelica/Reference-FMUs'
 * fmi2Functions.c; this is its own code). What they share with the FMI 3 functions (the
 * instance's storage, the checks worded alike, the variable table, the FMU state's image)
 * is in fmu_instance.c, their cosimulation.c; this file keeps the fmi2* entry points, the
 * status rules and the state machine of FMI 2.
 *
 * State machine (FMI 2.0.4 §4.2.4): instantiated → initializationMode → stepComplete →
 * terminated, plus error (after any fmi2Error: left only by fmi2Reset or fmi2SetFMUstate)
 * and fatal (memory is gone: every call but fmi2FreeInstance returns fmi2Fatal). A doStep
 * never returns Pending, so there is no stepInProgress.
 *
 * Status rules:
 *   - an illegal call or argument (wrong state, unknown or wrong-type value reference, a set
 *     of an output or of a fixed parameter after initialization, a NULL array, bad
 *     setupExperiment arguments, a foreign or corrupt FMU state) is refused: no effect,
 *     fmi2Error, a message "<fmi2 function> refused in state <state>: <why>", the instance in
 *     the error state;
 *   - a doStep in stepComplete whose arguments or inputs the component cannot take (h, t not
 *     continuing from the last point, past the stop time, an input the core rejects, a step
 *     the core rolled back) is rejected: fmi2Discard, nothing computed, lastSuccessfulTime =
 *     t, the instance still in stepComplete so that the master may retry (the project's
 *     retry contract);
 *   - fmi2Fatal only when memory is gone.
 * Log text always reaches the logger as the argument of a "%s" format. */
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "fmu_instance.h" /* what this file shares with fmi3_functions.c */

typedef enum { INSTANTIATED, INITIALIZATION_MODE, STEP_COMPLETE, TERMINATED, ERROR, FATAL } State;
static const char *const STATE_NAMES[] = {"instantiated", "initializationMode", "stepComplete",
                                          "terminated", "error", "fatal"};
static const char *const TYPE_NAMES[] = {"a Real", "an Integer", "a Boolean", "a String"};
#define STRING_TYPE 3

/* The bookkeeping an FMU state saves besides the core's state (POD). */
typedef struct {
    int32_t state, setup_done, has_stop, model_ready, outputs_dirty, has_h;
    double start_time, stop_time, time, h;
    char failed[CAMT_MESSAGE_SIZE]; /* why the instance is in the error state */
} Books;

typedef struct {
    FmuData d; /* the model's storage */
    fmi2CallbackFunctions cb;
    int logging_on;
    Books b;
} Instance;

/* ------------------------------------------------------------------ messages */

/* Warning, Error and Fatal are always reported; OK and Discard messages only with logging on
 * (FMI 2.0.4 §2.1.3: with loggingOn = fmi2False the logger "should not" show them). */
static void emit(Instance *inst, fmi2Status status, const char *category, const char *text) {
    if ((status == fmi2OK || status == fmi2Discard) && !inst->logging_on) return;
    if (inst->cb.logger) inst->cb.logger(inst->cb.componentEnvironment, inst->d.name, status,
                                         category, "%s", text);
}

static void log_status(Instance *inst, fmi2Status status, const char *fmt, ...) {
    static const char *const cat[] = {"logAll", "logStatusWarning", "logStatusDiscard",
                                      "logStatusError", "logStatusFatal", "logAll"};
    char text[LOG_SIZE];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(text, sizeof text, fmt, ap);
    va_end(ap);
    emit(inst, status, cat[status <= fmi2Pending ? status : 0], text);
}

/* An illegal call: no effect, an Error message naming the call and the state, the error
 * state. */
static fmi2Status refuse(Instance *inst, const char *call, const char *fmt, ...) {
    char why[LOG_SIZE];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(why, sizeof why, fmt, ap);
    va_end(ap);
    const char *state = STATE_NAMES[inst->b.state];
    log_status(inst, fmi2Error, "%s refused in state %s: %s", call, state, why);
    if (inst->b.state != ERROR) {
        snprintf(inst->b.failed, sizeof inst->b.failed, "%s was refused in state %s: %.700s",
                 call, state, why);
        inst->b.state = ERROR;
    }
    return fmi2Error;
}

static fmi2Status fail(Instance *inst, const char *fmt, ...) {
    char text[LOG_SIZE];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(text, sizeof text, fmt, ap);
    va_end(ap);
    log_status(inst, fmi2Error, "%s", text);
    if (inst->b.state != ERROR) {
        snprintf(inst->b.failed, sizeof inst->b.failed, "%.1000s", text);
        inst->b.state = ERROR;
    }
    return fmi2Error;
}

static fmi2Status fatal(Instance *inst, const char *call, const char *what) {
    log_status(inst, fmi2Fatal, "%s: out of memory (%s); the instance can only be freed", call,
               what);
    inst->b.state = FATAL;
    return fmi2Fatal;
}

#define INSTANCE(call)                                                                        \
    Instance *inst = (Instance *)c;                                                           \
    if (!inst) return fmi2Error;                                                              \
    if (inst->b.state == FATAL) return fmi2Fatal;                                             \
    (void)(call)

/* ------------------------------------------------------------------ instance */

/* The host's memory functions; calloc/free when a host gives none (fmpy's FMU2Slave with
 * callbacks of its own, for one, leaves them NULL). */
static void *alloc(const fmi2CallbackFunctions *cb, size_t n) {
    return cb->allocateMemory ? cb->allocateMemory(1, n ? n : 1) : calloc(1, n ? n : 1);
}

static void release(const fmi2CallbackFunctions *cb, void *p) {
    if (cb->freeMemory) cb->freeMemory(p);
    else free(p);
}

static void start_values(Instance *inst) {
    memset(&inst->b, 0, sizeof inst->b);
    fmu_start_values(&inst->d);
    inst->b.state = INSTANTIATED;
}


fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn) {
    const CamtModelClass *cls = &camt_model_class;
    (void)fmuResourceLocation;
    (void)visible;
    if (!functions) return NULL; /* no logger to say why */
    const char *problem = NULL;
    char text[512];
    if (!instanceName || !instanceName[0]) problem = "instanceName must be a non-empty string";
    else if (fmuType != fmi2CoSimulation)
        problem = "this FMU implements co-simulation only (fmuType must be fmi2CoSimulation)";
    else problem = fmu_token_problem(cls, "fmuGUID", fmuGUID, text, sizeof text);
    if (problem) {
        if (functions->logger)
            functions->logger(functions->componentEnvironment, instanceName ? instanceName : "",
                              fmi2Error, "logStatusError", "fmi2Instantiate: %s", problem);
        return NULL;
    }
    size_t total = fmu_instance_bytes(cls, sizeof(Instance), instanceName);
    char *block = alloc(functions, total);
    if (!block) {
        if (functions->logger)
            functions->logger(functions->componentEnvironment, instanceName, fmi2Fatal,
                              "logStatusFatal", "%s", "fmi2Instantiate: out of memory");
        return NULL;
    }
    memset(block, 0, total);
    Instance *inst = (Instance *)block;
    fmu_instance_layout(&inst->d, block, sizeof(Instance), cls, instanceName);
    inst->cb = *functions;
    inst->logging_on = loggingOn != fmi2False;
    start_values(inst);
    return inst;
}

void fmi2FreeInstance(fmi2Component c) {
    Instance *inst = (Instance *)c;
    if (!inst) return;
    fmi2CallbackFunctions cb = inst->cb;
    release(&cb, inst);
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    INSTANCE(0);
    const char *call = "fmi2SetDebugLogging";
    if (nCategories > 0 && !categories) return refuse(inst, call, "categories is NULL");
    for (size_t k = 0; k < nCategories; k++)
        if (fmu_log_category(categories[k]) < 0)
            return refuse(inst, call, UNKNOWN_CATEGORY, categories[k] ? categories[k] : "NULL");
    inst->logging_on = loggingOn != fmi2False;
    return fmi2OK;
}

/* ------------------------------------------------------------------ initialization */

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    INSTANCE(0);
    const char *call = "fmi2SetupExperiment";
    if (inst->b.state != INSTANTIATED)
        return refuse(inst, call, "allowed only in state instantiated, before initialization");
    char why[300];
    if (fmu_experiment_problem(toleranceDefined, tolerance, startTime, stopTimeDefined, stopTime,
                               why, sizeof why))
        return refuse(inst, call, "%s", why);
    inst->b.start_time = startTime;
    inst->b.has_stop = stopTimeDefined != fmi2False;
    inst->b.stop_time = stopTimeDefined ? stopTime : 0.0;
    inst->b.setup_done = 1;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    INSTANCE(0);
    const char *call = "fmi2EnterInitializationMode";
    if (inst->b.state != INSTANTIATED) return refuse(inst, call, "allowed only in state instantiated");
    if (!inst->b.setup_done)
        return refuse(inst, call, "fmi2SetupExperiment was not called (FMI 2.0 requires it first)");
    inst->b.state = INITIALIZATION_MODE;
    inst->b.outputs_dirty = 1;
    return fmi2OK;
}

/* The outputs in initialization mode from the parameters and inputs set so far (FMI 2.0
 * InitialUnknowns): what masters with an initialization pass read. A model that cannot be
 * built yet keeps its outputs; the error, if it stays, is exitInitializationMode's. */
static void initial_outputs(Instance *inst) {
    inst->b.outputs_dirty = 0;
    if (fmu_setup_outputs(&inst->d, inst->b.start_time) == CAMT_OK) inst->b.model_ready = 1;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    INSTANCE(0);
    if (inst->b.state != INITIALIZATION_MODE)
        return refuse(inst, "fmi2ExitInitializationMode", "allowed only in state initializationMode");
    inst->b.model_ready = 0;
    if (fmu_setup_outputs(&inst->d, inst->b.start_time) != CAMT_OK)
        return fail(inst, "fmi2ExitInitializationMode: initialization failed: %s", inst->d.message);
    inst->b.model_ready = 1;
    inst->b.outputs_dirty = 0;
    inst->b.time = inst->b.start_time;
    inst->b.has_h = 0;
    inst->b.state = STEP_COMPLETE;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    INSTANCE(0);
    if (inst->b.state != STEP_COMPLETE)
        return refuse(inst, "fmi2Terminate", "allowed only in state stepComplete");
    inst->b.state = TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    INSTANCE(0);
    start_values(inst);
    return fmi2OK;
}

/* ------------------------------------------------------------------ get and set */

static int readable(const Instance *inst) {
    State s = (State)inst->b.state;
    return s == INITIALIZATION_MODE || s == STEP_COMPLETE || s == TERMINATED || s == ERROR;
}

static void describe_bad_vr(const Instance *inst, fmi2ValueReference vr, int type, char *out,
                            size_t n) {
    fmu_describe_bad_vr(&inst->d, vr, TYPE_NAMES, TYPE_NAMES[type], out, n);
}

/* A get that cannot be done is refused; it still returns what it can read, and NaN / 0 /
 * false / "" for the rest. */
#define GET_VALUES(TYPE, CALL, CONVERT, FILL)                                                 \
    INSTANCE(0);                                                                              \
    if (nvr > 0 && (!vr || !value))                                                           \
        return refuse(inst, CALL, "%s is NULL with nvr = %zu", !vr ? "vr" : "value", nvr);    \
    int ok = readable(inst);                                                                  \
    if (ok && inst->b.state == INITIALIZATION_MODE && inst->b.outputs_dirty)                  \
        initial_outputs(inst);                                                                \
    size_t bad = nvr;                                                                         \
    for (size_t k = 0; k < nvr; k++) {                                                        \
        const CamtVariable *v = fmu_lookup(&inst->d, vr[k], TYPE);                            \
        if (v) {                                                                              \
            double x = fmu_value_of(&inst->d, v);                                             \
            value[k] = CONVERT(x);                                                            \
        } else {                                                                              \
            value[k] = FILL;                                                                  \
            if (bad == nvr) bad = k;                                                          \
        }                                                                                     \
    }                                                                                         \
    if (!ok) return refuse(inst, CALL, "variables can be read from initializationMode on");   \
    if (bad < nvr) {                                                                          \
        char why[300];                                                                        \
        describe_bad_vr(inst, vr[bad], TYPE, why, sizeof why);                                \
        return refuse(inst, CALL, "%s", why);                                                 \
    }                                                                                         \
    return fmi2OK

#define TO_REAL(x) (x)
#define TO_INTEGER(x) ((fmi2Integer)(x))
#define TO_BOOLEAN(x) ((x) != 0.0 ? fmi2True : fmi2False)

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[]) {
    GET_VALUES(CAMT_REAL, "fmi2GetReal", TO_REAL, NAN);
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[]) {
    GET_VALUES(CAMT_INTEGER, "fmi2GetInteger", TO_INTEGER, 0);
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[]) {
    GET_VALUES(CAMT_BOOLEAN, "fmi2GetBoolean", TO_BOOLEAN, fmi2False);
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[]) {
    INSTANCE(0);
    const char *call = "fmi2GetString";
    if (nvr > 0 && (!vr || !value)) return refuse(inst, call, "%s is NULL with nvr = %zu",
                                                  !vr ? "vr" : "value", nvr);
    for (size_t k = 0; k < nvr; k++) value[k] = "";
    if (!readable(inst)) return refuse(inst, call, "variables can be read from initializationMode on");
    if (nvr > 0) {
        char why[300];
        describe_bad_vr(inst, vr[0], STRING_TYPE, why, sizeof why);
        return refuse(inst, call, "%s", why);
    }
    return fmi2OK;
}

/* All or nothing: every value reference is checked before any value is written. */
#define SET_VALUES(TYPE, CALL, CONVERT)                                                       \
    INSTANCE(0);                                                                              \
    State s = (State)inst->b.state;                                                           \
    if (s != INSTANTIATED && s != INITIALIZATION_MODE && s != STEP_COMPLETE)                  \
        return refuse(inst, CALL, "no variable can be set in state %s", STATE_NAMES[s]);      \
    if (nvr > 0 && (!vr || !value))                                                           \
        return refuse(inst, CALL, "%s is NULL with nvr = %zu", !vr ? "vr" : "value", nvr);    \
    char why[400];                                                                            \
    for (size_t k = 0; k < nvr; k++) {                                                        \
        const CamtVariable *v = fmu_lookup(&inst->d, vr[k], TYPE);                            \
        if (!v) {                                                                             \
            describe_bad_vr(inst, vr[k], TYPE, why, sizeof why);                              \
            return refuse(inst, CALL, "%s", why);                                             \
        }                                                                                     \
        if (!fmu_settable(v, vr[k], s == INSTANTIATED || s == INITIALIZATION_MODE,            \
                          "fmi2ExitInitializationMode", why, sizeof why))                     \
            return refuse(inst, CALL, "%s", why);                                             \
    }                                                                                         \
    for (size_t k = 0; k < nvr; k++)                                                          \
        fmu_store(&inst->d, &inst->d.cls->variables[vr[k]], CONVERT(value[k]));               \
    if (nvr > 0 && s == INITIALIZATION_MODE) inst->b.outputs_dirty = 1;                       \
    return fmi2OK

#define AS_REAL(x) (x)
#define AS_INTEGER(x) ((double)(x))
#define AS_BOOLEAN(x) ((x) != fmi2False ? 1.0 : 0.0)

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[]) {
    SET_VALUES(CAMT_REAL, "fmi2SetReal", AS_REAL);
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[]) {
    SET_VALUES(CAMT_INTEGER, "fmi2SetInteger", AS_INTEGER);
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[]) {
    SET_VALUES(CAMT_BOOLEAN, "fmi2SetBoolean", AS_BOOLEAN);
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[]) {
    INSTANCE(0);
    const char *call = "fmi2SetString";
    State s = (State)inst->b.state;
    if (s != INSTANTIATED && s != INITIALIZATION_MODE && s != STEP_COMPLETE)
        return refuse(inst, call, "no variable can be set in state %s", STATE_NAMES[s]);
    if (nvr > 0 && (!vr || !value))
        return refuse(inst, call, "%s is NULL with nvr = %zu", !vr ? "vr" : "value", nvr);
    if (nvr > 0) {
        char why[300];
        describe_bad_vr(inst, vr[0], STRING_TYPE, why, sizeof why);
        return refuse(inst, call, "%s", why);
    }
    return fmi2OK;
}

/* ------------------------------------------------------------------ stepping */

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    INSTANCE(0);
    const CamtModelClass *cls = inst->d.cls;
    (void)noSetFMUStatePriorToCurrentPoint;
    char a[REPR_SIZE], b[REPR_SIZE];
    if (inst->b.state != STEP_COMPLETE) {
        if (inst->b.state == ERROR)
            return refuse(inst, "fmi2DoStep", "the instance failed earlier (%s)", inst->b.failed);
        if (inst->b.state == TERMINATED)
            return refuse(inst, "fmi2DoStep",
                          "the instance was terminated (fmi2Reset it to simulate again)");
        return refuse(inst, "fmi2DoStep",
                      "allowed only in state stepComplete, after fmi2ExitInitializationMode");
    }
    const char *why = NULL; /* t is formatted only for a message: repr costs microseconds */
    char text[CAMT_MESSAGE_SIZE + 200];
    double last = inst->b.time;
    if (!(isfinite(h) && h > 0.0)) {
        fmu_repr(h, b);
        snprintf(text, sizeof text, "communication step size h = %s s must be finite and > 0", b);
        why = text;
    } else if (!isfinite(t)) {
        fmu_repr(t, a);
        snprintf(text, sizeof text, "communication point t = %s s is not finite", a);
        why = text;
    } else if (!fmu_continues(t, last)) {
        fmu_repr(t, a), fmu_repr(last, b);
        snprintf(text, sizeof text, "communication point t = %s s does not continue from the "
                 "last one, t = %s s", a, b);
        why = text;
    } else if (fmu_past_stop(inst->b.has_stop, inst->b.stop_time, t + h)) {
        char e[REPR_SIZE];
        fmu_repr(t + h, b), fmu_repr(inst->b.stop_time, e);
        snprintf(text, sizeof text, "step to t = %s s goes past the stop time %s s", b, e);
        why = text;
    } else if (fmu_h_differs(cls, inst->b.has_h, inst->b.h, h)) {
        char e[REPR_SIZE];
        fmu_repr(h, b), fmu_repr(inst->b.h, e);
        snprintf(text, sizeof text, "communication step size h = %s s differs from this run's "
                 "h = %s s: %s runs at one communication step size (its loops are discretized "
                 "at h; canHandleVariableCommunicationStepSize = false)", b, e,
                 cls->model_identifier);
        why = text;
    } else if (cls->do_step(inst->d.model, t, h, inst->d.inputs, inst->d.message) != CAMT_OK) {
        why = inst->d.message;
    }
    if (why) {
        fmu_repr(t, a);
        log_status(inst, fmi2Discard, "fmi2DoStep at t = %s s rejected: %s", a, why);
        return fmi2Discard;
    }
    memcpy(inst->d.outputs, cls->outputs(inst->d.model), sizeof(double) * (size_t)cls->n_outputs);
    inst->b.time = t + h;
    if (!inst->b.has_h) inst->b.h = h, inst->b.has_h = 1;
    const char *warning = cls->warning ? cls->warning(inst->d.model) : NULL;
    if (warning && warning[0]) {
        fmu_repr(t, a);
        log_status(inst, fmi2Warning, "fmi2DoStep at t = %s s: %s", a, warning);
        return fmi2Warning;
    }
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    INSTANCE(0);
    return refuse(inst, "fmi2CancelStep", "no step is in progress (fmi2DoStep never returns "
                  "fmi2Pending here)");
}

static fmi2Status inquiry(Instance *inst, const char *call, fmi2StatusKind s) {
    if (inst->b.state == INSTANTIATED || inst->b.state == INITIALIZATION_MODE)
        return refuse(inst, call, "status inquiries are for a co-simulation under way");
    log_status(inst, fmi2Discard, "%s: status kind %d is not provided by this FMU (it never "
               "returns fmi2Pending)", call, (int)s);
    return fmi2Discard;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    INSTANCE(0);
    (void)value;
    return inquiry(inst, "fmi2GetStatus", s);
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    INSTANCE(0);
    if (s == fmi2LastSuccessfulTime && inst->b.state != INSTANTIATED &&
        inst->b.state != INITIALIZATION_MODE) {
        if (!value) return refuse(inst, "fmi2GetRealStatus", "value is NULL");
        *value = inst->b.time;
        return fmi2OK;
    }
    return inquiry(inst, "fmi2GetRealStatus", s);
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    INSTANCE(0);
    (void)value;
    return inquiry(inst, "fmi2GetIntegerStatus", s);
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    INSTANCE(0);
    if (s == fmi2Terminated && inst->b.state != INSTANTIATED &&
        inst->b.state != INITIALIZATION_MODE) {
        if (!value) return refuse(inst, "fmi2GetBooleanStatus", "value is NULL");
        *value = fmi2False; /* the FMU never asks to end the simulation */
        return fmi2OK;
    }
    return inquiry(inst, "fmi2GetBooleanStatus", s);
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    INSTANCE(0);
    (void)value;
    return inquiry(inst, "fmi2GetStringStatus", s);
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[]) {
    INSTANCE(0);
    (void)vr, (void)nvr, (void)order, (void)value;
    return refuse(inst, "fmi2SetRealInputDerivatives",
                  "canInterpolateInputs is false: this FMU takes no input derivatives");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[],
                                        fmi2Real value[]) {
    INSTANCE(0);
    (void)vr, (void)nvr, (void)order, (void)value;
    return refuse(inst, "fmi2GetRealOutputDerivatives",
                  "maxOutputDerivativeOrder is 0: this FMU provides no output derivatives");
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown[],
                                        size_t nUnknown, const fmi2ValueReference vKnown[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[]) {
    INSTANCE(0);
    (void)vUnknown, (void)nUnknown, (void)vKnown, (void)nKnown, (void)dvKnown, (void)dvUnknown;
    return refuse(inst, "fmi2GetDirectionalDerivative",
                  "providesDirectionalDerivative is false");
}

/* ------------------------------------------------------------------ FMU state
 * The image of fmu_instance.h with this file's bookkeeping. fmi2GetFMUstate writes it into
 * memory from the host's allocator; fmi2SerializeFMUstate copies it; fmi2DeSerializeFMUstate
 * checks a blob and copies it into a new FMU state; fmi2SetFMUstate checks and applies it. */

static int books_valid(const void *books) {
    Books b;
    memcpy(&b, books, sizeof b);
    return b.state >= INSTANTIATED && b.state <= ERROR && memchr(b.failed, 0, sizeof b.failed);
}

static const FmuStateFormat FORMAT = {"CAMTFMU\x01", sizeof(Books),
                                      "not an FMU state of this project's FMUs",
                                      "the FMU state belongs to another FMU (its GUID differs)",
                                      books_valid};

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    INSTANCE(0);
    if (!FMUstate) return refuse(inst, "fmi2GetFMUstate", "FMUstate is NULL");
    size_t n = fmu_state_bytes(&FORMAT, inst->d.cls);
    char *blob = *FMUstate;
    if (blob && fmu_state_problem(&FORMAT, inst->d.cls, blob, n))
        blob = NULL; /* not ours: a new one */
    if (!blob) {
        blob = alloc(&inst->cb, n);
        if (!blob) return fatal(inst, "fmi2GetFMUstate", "no memory for the FMU state");
    }
    fmu_state_write(&FORMAT, &inst->d, &inst->b, inst->b.model_ready, blob);
    *FMUstate = blob;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    INSTANCE(0);
    const char *call = "fmi2SetFMUstate";
    if (!FMUstate) return refuse(inst, call, "FMUstate is NULL");
    const CamtModelClass *cls = inst->d.cls;
    const char *problem = fmu_state_problem(&FORMAT, cls, FMUstate, fmu_state_bytes(&FORMAT, cls));
    if (problem) return refuse(inst, call, "%s", problem);
    Books b;
    memcpy(&b, fmu_state_books(FMUstate), sizeof b);
    if (fmu_state_restore(&FORMAT, &inst->d, FMUstate, b.model_ready, b.start_time) != CAMT_OK) {
        inst->b.model_ready = 0;
        return fail(inst, "%s: the saved state could not be restored: %s", call, inst->d.message);
    }
    inst->b = b;
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    INSTANCE(0);
    if (!FMUstate) return refuse(inst, "fmi2FreeFMUstate", "FMUstate is NULL");
    if (*FMUstate) release(&inst->cb, *FMUstate);
    *FMUstate = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    INSTANCE(0);
    const char *call = "fmi2SerializedFMUstateSize";
    if (!FMUstate || !size) return refuse(inst, call, "%s is NULL", !FMUstate ? "FMUstate" : "size");
    size_t n = fmu_state_bytes(&FORMAT, inst->d.cls);
    const char *problem = fmu_state_problem(&FORMAT, inst->d.cls, FMUstate, n);
    if (problem) return refuse(inst, call, "%s", problem);
    *size = n;
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[],
                                 size_t size) {
    INSTANCE(0);
    const char *call = "fmi2SerializeFMUstate";
    if (!FMUstate || !serializedState)
        return refuse(inst, call, "%s is NULL", !FMUstate ? "FMUstate" : "serializedState");
    char why[200];
    const char *problem = fmu_state_serialize(&FORMAT, inst->d.cls, FMUstate, serializedState,
                                              size, why, sizeof why);
    if (problem) return refuse(inst, call, "%s", problem);
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    INSTANCE(0);
    const char *call = "fmi2DeSerializeFMUstate";
    if (!serializedState || !FMUstate)
        return refuse(inst, call, "%s is NULL", !serializedState ? "serializedState" : "FMUstate");
    size_t n = fmu_state_bytes(&FORMAT, inst->d.cls);
    const char *problem = fmu_state_problem(&FORMAT, inst->d.cls, serializedState, size);
    if (problem) return refuse(inst, call, "%s", problem);
    char *blob = alloc(&inst->cb, n);
    if (!blob) return fatal(inst, call, "no memory for the FMU state");
    memcpy(blob, serializedState, n);
    *FMUstate = blob;
    return fmi2OK;
}
