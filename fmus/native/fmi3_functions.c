/* The FMI 3.0 co-simulation functions, written once for every component of the project over
 * the generic model interface of model.h — the same model, glue and generated tables as
 * fmi2_functions.c (the shape of modelica/Reference-FMUs' fmi3Functions.c beside their
 * fmi2Functions.c; this is its own code). What the two share is in fmu_instance.c (their
 * cosimulation.c); this file keeps the fmi3* entry points, the status rules, the state
 * machine, early return and event mode of FMI 3.
 *
 * Variables: the value reference of a port is its row in the generated table (the same as
 * in the FMI 2 FMU); FMI 3 wants one independent variable, `time`, which gets the value
 * reference one past the table (n_variables). Real ports are Float64, Integer ports Int32,
 * Boolean ports Boolean; every other type's get/set is refused.
 *
 * State machine (FMI 3.0 "State Machine and Semantics", "State Machine for Co-Simulation"):
 * instantiated → initializationMode → stepMode → terminated, plus fatal (memory is gone:
 * every call but fmi3FreeInstance returns fmi3Fatal). providesIntermediateUpdate is false.
 *
 * Early return and event mode exist for a component whose class has do_step_to_event (the
 * plant: mightReturnEarlyFromDoStep and hasEventMode true in its modelDescription):
 *   - earlyReturnAllowed: fmi3DoStep ends at the first event the core locates inside the
 *     step, just past it with its discrete change done (plant_to_event.h), earlyReturn =
 *     true and lastSuccessfulTime = that time; the next step continues from there;
 *   - eventModeUsed: fmi3ExitInitializationMode enters eventMode, and so may
 *     fmi3EnterEventMode from stepMode (after an early return, eventHandlingNeeded is true);
 *     in eventMode inputs and tunable parameters can be set and every variable read,
 *     fmi3UpdateDiscreteStates reports no further update (the core resolves its discrete
 *     state at every step start from its state and inputs, and the event's change was made
 *     in the step), and fmi3EnterStepMode returns to stepMode.
 * Without do_step_to_event (the controller), eventModeUsed is refused at instantiation and
 * earlyReturnAllowed has no effect.
 *
 * Status rules (FMI 3.0 "Status Returned by Functions"):
 *   - an illegal call or argument (wrong state, unknown or wrong-type value reference, a set
 *     of an output, of the independent variable or of a fixed parameter after
 *     initialization, nValues != nValueReferences, a NULL array, a doStep whose t, h or
 *     stop time the standard rules out, a foreign or corrupt FMU state, a function of an
 *     interface or capability this FMU does not have) is refused: no effect, fmi3Error, a
 *     message "<fmi3 function> refused in state <state>: <why>", and the instance enters
 *     terminated ("Super State: FMU State Settable": "If any function ... returns
 *     fmi3Error, the FMU enters state Terminated"), from which fmi3SetFMUState or
 *     fmi3Reset bring it back;
 *   - a doStep whose inputs the core rejects, or a step the core rolled back, is rejected:
 *     fmi3Discard, nothing computed, lastSuccessfulTime = t, the instance still in stepMode
 *     with the state it had (the FMI 3 meaning of Discard), so that the master may retry;
 *   - fmi3Fatal only when memory is gone.
 * Logging (fmi3Instantiate's loggingOn): Error and Fatal always reach logMessage; OK,
 * Warning and Discard only with logging on and their category enabled. */
#include <math.h>
#include <stdint.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "fmu_instance.h" /* what this file shares with fmi2_functions.c */

/* EVENT_MODE is last so that the codes of the other states in a saved FMU state are those
 * of the first format */
typedef enum { INSTANTIATED, INITIALIZATION_MODE, STEP_MODE, TERMINATED, FATAL, EVENT_MODE } State;
static const char *const STATE_NAMES[] = {"instantiated", "initializationMode", "stepMode",
                                          "terminated", "fatal", "eventMode"};
/* The FMI 3 type of each CamtVarType, and the names of the types no variable has. */
static const char *const TYPE_NAMES[] = {"a Float64", "an Int32", "a Boolean"};

#define ALL_CATEGORIES ((1u << N_CATEGORIES) - 1u)
/* the category of a message of each status (OK messages are logAll's) */
static const int STATUS_CATEGORY[] = {4, 0, 1, 2, 3};

/* The bookkeeping an FMU state saves besides the core's state (POD). */
typedef struct {
    int32_t state, has_stop, model_ready, outputs_dirty, has_h, failed_earlier;
    double start_time, stop_time, time, h;
    char failed[CAMT_MESSAGE_SIZE]; /* why the instance was terminated by an error */
} Books;

typedef struct {
    FmuData d; /* the model's storage */
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log;
    int logging_on;
    int event_mode_used, early_return_allowed; /* fmi3InstantiateCoSimulation's */
    unsigned categories; /* bit k: FMU_CATEGORIES[k] enabled */
    Books b;
} Instance;

/* ------------------------------------------------------------------ messages */

static void log_status(Instance *inst, fmi3Status status, const char *fmt, ...) {
    int category = STATUS_CATEGORY[status <= fmi3Fatal ? status : 0];
    int enabled = inst->logging_on && (inst->categories & (1u << category | 1u << 4));
    if (!inst->log || (status < fmi3Error && !enabled)) return;
    char text[LOG_SIZE];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(text, sizeof text, fmt, ap);
    va_end(ap);
    inst->log(inst->env, status, FMU_CATEGORIES[category], text);
}

/* The error an instance is terminated by: remembered for the calls refused after it. */
static fmi3Status terminate_by(Instance *inst, const char *text) {
    log_status(inst, fmi3Error, "%s", text);
    if (!inst->b.failed_earlier) {
        snprintf(inst->b.failed, sizeof inst->b.failed, "%.1000s", text);
        inst->b.failed_earlier = 1;
    }
    inst->b.state = TERMINATED;
    return fmi3Error;
}

/* An illegal call: no effect, an Error message naming the call and the state, terminated. */
static fmi3Status refuse(Instance *inst, const char *call, const char *fmt, ...) {
    char why[LOG_SIZE], text[LOG_SIZE + 200];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(why, sizeof why, fmt, ap);
    va_end(ap);
    snprintf(text, sizeof text, "%s refused in state %s: %.*s", call,
             STATE_NAMES[inst->b.state], (int)(LOG_SIZE - 1), why);
    return terminate_by(inst, text);
}

static fmi3Status fatal(Instance *inst, const char *call, const char *what) {
    log_status(inst, fmi3Fatal, "%s: out of memory (%s); the instance can only be freed", call,
               what);
    inst->b.state = FATAL;
    return fmi3Fatal;
}

#define INSTANCE()                                                                            \
    Instance *inst = (Instance *)instance;                                                    \
    if (!inst) return fmi3Error;                                                              \
    if (inst->b.state == FATAL) return fmi3Fatal

/* A function of an interface type or capability this FMU does not have. */
#define NOT_PROVIDED(CALL, WHY)                                                               \
    INSTANCE();                                                                               \
    return refuse(inst, CALL, "%s", WHY)

#define CS_ONLY "this FMU implements co-simulation only (no <ModelExchange> element)"
#define NO_CLOCKS "this FMU has no clocks"
#define NO_EVENT_MODE "hasEventMode is false: this FMU has no event mode"

/* ------------------------------------------------------------------ instance */

static void start_values(Instance *inst) {
    memset(&inst->b, 0, sizeof inst->b);
    fmu_start_values(&inst->d);
    inst->b.state = INSTANTIATED;
}

/* instantiation failed: say why to the logger, if any (FMI 3.0 fmi3Instantiate) */
static fmi3Instance no_instance(fmi3LogMessageCallback log, fmi3InstanceEnvironment env,
                                fmi3Status status, const char *call, const char *problem) {
    char text[700];
    snprintf(text, sizeof text, "%s: %s", call, problem);
    if (log) log(env, status, status == fmi3Fatal ? "logStatusFatal" : "logStatusError", text);
    return NULL;
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible,
                                         fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
                                         fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
    const CamtModelClass *cls = &camt_model_class;
    const char *call = "fmi3InstantiateCoSimulation";
    /* no intermediate update */
    (void)resourcePath, (void)visible, (void)intermediateUpdate;
    (void)requiredIntermediateVariables;
    char text[512];
    const char *problem = NULL;
    if (!instanceName || !instanceName[0]) problem = "instanceName must be a non-empty string";
    else if (fmu_token_problem(cls, "instantiationToken", instantiationToken, text, sizeof text))
        problem = text;
    else if (eventModeUsed && !cls->do_step_to_event)
        problem = "eventModeUsed must be false: " NO_EVENT_MODE;
    else if (nRequiredIntermediateVariables > 0)
        problem = "requiredIntermediateVariables must be empty: providesIntermediateUpdate is "
                  "false";
    if (problem) return no_instance(logMessage, instanceEnvironment, fmi3Error, call, problem);
    size_t total = fmu_instance_bytes(cls, sizeof(Instance), instanceName);
    /* FMI 3 has no memory callbacks: the FMU's own allocator, one block per instance */
    char *block = calloc(1, total);
    if (!block)
        return no_instance(logMessage, instanceEnvironment, fmi3Fatal, call, "out of memory");
    Instance *inst = (Instance *)block;
    fmu_instance_layout(&inst->d, block, sizeof(Instance), cls, instanceName);
    inst->env = instanceEnvironment;
    inst->log = logMessage;
    inst->logging_on = loggingOn;
    inst->event_mode_used = eventModeUsed && cls->do_step_to_event;
    inst->early_return_allowed = earlyReturnAllowed && cls->do_step_to_event;
    inst->categories = ALL_CATEGORIES;
    start_values(inst);
    return inst;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible,
                                          fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    (void)instanceName, (void)instantiationToken, (void)resourcePath, (void)visible;
    (void)loggingOn;
    return no_instance(logMessage, instanceEnvironment, fmi3Error,
                       "fmi3InstantiateModelExchange", CS_ONLY);
}

fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
    fmi3LockPreemptionCallback lockPreemption, fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instanceName, (void)instantiationToken, (void)resourcePath, (void)visible;
    (void)loggingOn, (void)clockUpdate, (void)lockPreemption, (void)unlockPreemption;
    return no_instance(logMessage, instanceEnvironment, fmi3Error,
                       "fmi3InstantiateScheduledExecution",
                       "this FMU implements co-simulation only (no <ScheduledExecution> element)");
}

void fmi3FreeInstance(fmi3Instance instance) { free(instance); }

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    INSTANCE();
    const char *call = "fmi3SetDebugLogging";
    if (nCategories > 0 && !categories) return refuse(inst, call, "categories is NULL");
    unsigned mask = nCategories ? 0u : ALL_CATEGORIES; /* none named: all of them */
    for (size_t k = 0; k < nCategories; k++) {
        int known = fmu_log_category(categories[k]);
        if (known < 0)
            return refuse(inst, call, UNKNOWN_CATEGORY, categories[k] ? categories[k] : "NULL");
        mask |= 1u << known;
    }
    inst->logging_on = loggingOn;
    inst->categories = mask;
    return fmi3OK;
}

/* ------------------------------------------------------------------ initialization */

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined,
                                       fmi3Float64 tolerance, fmi3Float64 startTime,
                                       fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    INSTANCE();
    const char *call = "fmi3EnterInitializationMode";
    if (inst->b.state != INSTANTIATED)
        return refuse(inst, call, "allowed only in state instantiated");
    char why[300];
    if (fmu_experiment_problem(toleranceDefined, tolerance, startTime, stopTimeDefined, stopTime,
                               why, sizeof why))
        return refuse(inst, call, "%s", why);
    inst->b.start_time = startTime;
    inst->b.time = startTime;
    inst->b.has_stop = stopTimeDefined;
    inst->b.stop_time = stopTimeDefined ? stopTime : 0.0;
    inst->b.state = INITIALIZATION_MODE;
    inst->b.outputs_dirty = 1;
    return fmi3OK;
}

/* The outputs in initialization mode from the parameters and inputs set so far (the
 * InitialUnknowns): what masters with an initialization pass read. A model that cannot be
 * built yet keeps its outputs; the error, if it stays, is exitInitializationMode's. */
static void initial_outputs(Instance *inst) {
    inst->b.outputs_dirty = 0;
    if (fmu_setup_outputs(&inst->d, inst->b.start_time) == CAMT_OK) inst->b.model_ready = 1;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    INSTANCE();
    const char *call = "fmi3ExitInitializationMode";
    if (inst->b.state != INITIALIZATION_MODE)
        return refuse(inst, call, "allowed only in state initializationMode");
    inst->b.model_ready = 0;
    if (fmu_setup_outputs(&inst->d, inst->b.start_time) != CAMT_OK) {
        char text[LOG_SIZE];
        snprintf(text, sizeof text, "%s: initialization failed: %s", call, inst->d.message);
        return terminate_by(inst, text);
    }
    inst->b.model_ready = 1;
    inst->b.outputs_dirty = 0;
    inst->b.time = inst->b.start_time;
    inst->b.has_h = 0;
    /* with eventModeUsed the master first sees the start as an event */
    inst->b.state = inst->event_mode_used ? EVENT_MODE : STEP_MODE;
    return fmi3OK;
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance) {
    INSTANCE();
    const char *call = "fmi3EnterEventMode";
    if (!inst->d.cls->do_step_to_event)
        return refuse(inst, call, "%s", NO_EVENT_MODE " (eventModeUsed must be false)");
    if (!inst->event_mode_used)
        return refuse(inst, call, "the instance was made with eventModeUsed = false");
    if (inst->b.state != STEP_MODE) return refuse(inst, call, "allowed only in state stepMode");
    inst->b.state = EVENT_MODE;
    return fmi3OK;
}

fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    INSTANCE();
    const char *call = "fmi3EnterStepMode";
    if (!inst->d.cls->do_step_to_event)
        return refuse(inst, call, "%s", NO_EVENT_MODE ", to leave with fmi3EnterStepMode: the "
                      "instance is in stepMode after fmi3ExitInitializationMode");
    if (inst->b.state != EVENT_MODE) return refuse(inst, call, "allowed only in state eventMode");
    inst->b.state = STEP_MODE;
    return fmi3OK;
}

fmi3Status fmi3Terminate(fmi3Instance instance) {
    INSTANCE();
    if (inst->b.state != STEP_MODE && inst->b.state != EVENT_MODE)
        return refuse(inst, "fmi3Terminate", "allowed only in state stepMode or eventMode");
    inst->b.state = TERMINATED;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance instance) {
    INSTANCE();
    start_values(inst);
    return fmi3OK;
}

/* ------------------------------------------------------------------ get and set */

static int is_time(const Instance *inst, fmi3ValueReference vr) {
    return vr == (fmi3ValueReference)inst->d.cls->n_variables;
}

/* Whether variable v (NULL: time) has a value now: in instantiated only the start values
 * exist (FMI 3.0 "State: Instantiated"), those of the inputs and parameters; the outputs
 * (initial = calculated) and the time (the start time) come with initialization mode. */
static int has_value(const Instance *inst, const CamtVariable *v) {
    return inst->b.state != INSTANTIATED || (v && v->causality != CAMT_OUTPUT);
}

/* Why vr is no variable of FMI 3 type `type_name`. */
static void describe_bad_vr(const Instance *inst, fmi3ValueReference vr, const char *type_name,
                            char *out, size_t n) {
    if (is_time(inst, vr))
        snprintf(out, n, "variable 'time' (vr %u) is a Float64, not %s", (unsigned)vr, type_name);
    else fmu_describe_bad_vr(&inst->d, vr, TYPE_NAMES, type_name, out, n);
}

/* A get that cannot be done is refused; it still writes what it can read, and NaN / 0 /
 * false for the rest. `time` (Float64 only) reads the current time. */
#define GET_VALUES(TYPE, TYPE_NAME, CALL, CONVERT, FILL, TIME_VALUE)                          \
    INSTANCE();                                                                               \
    if (nValueReferences > 0 && (!valueReferences || !values))                                \
        return refuse(inst, CALL, "%s is NULL with nValueReferences = %zu",                   \
                      !valueReferences ? "valueReferences" : "values", nValueReferences);     \
    if (nValues != nValueReferences)                                                          \
        return refuse(inst, CALL, "nValues = %zu differs from nValueReferences = %zu (every " \
                      "variable of this FMU is a scalar)", nValues, nValueReferences);        \
    if (inst->b.state == INITIALIZATION_MODE && inst->b.outputs_dirty) initial_outputs(inst); \
    size_t bad = nValueReferences, early = nValueReferences;                                  \
    for (size_t k = 0; k < nValueReferences; k++) {                                           \
        const CamtVariable *v = fmu_lookup(&inst->d, valueReferences[k], TYPE);               \
        int at_time = !v && TIME_VALUE && is_time(inst, valueReferences[k]);                  \
        if ((v || at_time) && has_value(inst, v)) {                                           \
            double x = v ? fmu_value_of(&inst->d, v) : inst->b.time;                          \
            values[k] = CONVERT(x);                                                           \
            continue;                                                                         \
        }                                                                                     \
        values[k] = FILL;                                                                     \
        if (bad < nValueReferences || early < nValueReferences) continue;                     \
        if (v || at_time) early = k; /* a variable, but no value yet */                       \
        else bad = k;                                                                         \
    }                                                                                         \
    if (early < nValueReferences)                                                             \
        return refuse(inst, CALL, "variable '%s' (vr %u) has no value before "                \
                      "fmi3EnterInitializationMode (outputs are calculated, time starts "     \
                      "there)", is_time(inst, valueReferences[early]) ? "time"                \
                      : inst->d.cls->variables[valueReferences[early]].name,                  \
                      (unsigned)valueReferences[early]);                                      \
    if (bad < nValueReferences) {                                                             \
        char why[300];                                                                        \
        describe_bad_vr(inst, valueReferences[bad], TYPE_NAME, why, sizeof why);              \
        return refuse(inst, CALL, "%s", why);                                                 \
    }                                                                                         \
    return fmi3OK

#define TO_FLOAT64(x) (x)
#define TO_INT32(x) ((fmi3Int32)(x))
#define TO_BOOLEAN(x) ((x) != 0.0)

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, fmi3Float64 values[], size_t nValues) {
    GET_VALUES(CAMT_REAL, "a Float64", "fmi3GetFloat64", TO_FLOAT64, NAN, 1);
}

fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, fmi3Int32 values[], size_t nValues) {
    GET_VALUES(CAMT_INTEGER, "an Int32", "fmi3GetInt32", TO_INT32, 0, 0);
}

fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, fmi3Boolean values[], size_t nValues) {
    GET_VALUES(CAMT_BOOLEAN, "a Boolean", "fmi3GetBoolean", TO_BOOLEAN, fmi3False, 0);
}

/* A type no variable of this FMU has: any value reference is refused. */
static fmi3Status no_such_type(Instance *inst, const char *call, const char *type_name,
                               const fmi3ValueReference vr[], size_t nvr) {
    if (nvr > 0 && !vr)
        return refuse(inst, call, "valueReferences is NULL with nValueReferences = %zu", nvr);
    if (nvr == 0) return fmi3OK;
    char why[300];
    describe_bad_vr(inst, vr[0], type_name, why, sizeof why);
    return refuse(inst, call, "%s (no variable of this FMU is of that type)", why);
}

#define OTHER_GET(NAME, TYPE, TYPE_NAME)                                                      \
    fmi3Status fmi3Get##NAME(fmi3Instance instance, const fmi3ValueReference valueReferences[], \
                             size_t nValueReferences, TYPE values[], size_t nValues) {        \
        INSTANCE();                                                                           \
        (void)values, (void)nValues;                                                          \
        return no_such_type(inst, "fmi3Get" #NAME, TYPE_NAME, valueReferences,                \
                            nValueReferences);                                                \
    }
#define OTHER_SET(NAME, TYPE, TYPE_NAME)                                                      \
    fmi3Status fmi3Set##NAME(fmi3Instance instance, const fmi3ValueReference valueReferences[], \
                             size_t nValueReferences, const TYPE values[], size_t nValues) {  \
        INSTANCE();                                                                           \
        (void)values, (void)nValues;                                                          \
        return no_such_type(inst, "fmi3Set" #NAME, TYPE_NAME, valueReferences,                \
                            nValueReferences);                                                \
    }

OTHER_GET(Float32, fmi3Float32, "a Float32")
OTHER_GET(Int8, fmi3Int8, "an Int8")
OTHER_GET(UInt8, fmi3UInt8, "a UInt8")
OTHER_GET(Int16, fmi3Int16, "an Int16")
OTHER_GET(UInt16, fmi3UInt16, "a UInt16")
OTHER_GET(UInt32, fmi3UInt32, "a UInt32")
OTHER_GET(Int64, fmi3Int64, "an Int64")
OTHER_GET(UInt64, fmi3UInt64, "a UInt64")
OTHER_GET(String, fmi3String, "a String")
OTHER_SET(Float32, fmi3Float32, "a Float32")
OTHER_SET(Int8, fmi3Int8, "an Int8")
OTHER_SET(UInt8, fmi3UInt8, "a UInt8")
OTHER_SET(Int16, fmi3Int16, "an Int16")
OTHER_SET(UInt16, fmi3UInt16, "a UInt16")
OTHER_SET(UInt32, fmi3UInt32, "a UInt32")
OTHER_SET(Int64, fmi3Int64, "an Int64")
OTHER_SET(UInt64, fmi3UInt64, "a UInt64")
OTHER_SET(String, fmi3String, "a String")

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                         size_t nValueReferences, size_t valueSizes[], fmi3Binary values[],
                         size_t nValues) {
    INSTANCE();
    (void)valueSizes, (void)values, (void)nValues;
    return no_such_type(inst, "fmi3GetBinary", "a Binary", valueReferences, nValueReferences);
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                         size_t nValueReferences, const size_t valueSizes[],
                         const fmi3Binary values[], size_t nValues) {
    INSTANCE();
    (void)valueSizes, (void)values, (void)nValues;
    return no_such_type(inst, "fmi3SetBinary", "a Binary", valueReferences, nValueReferences);
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, fmi3Clock values[]) {
    INSTANCE();
    (void)values;
    return no_such_type(inst, "fmi3GetClock", "a Clock", valueReferences, nValueReferences);
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, const fmi3Clock values[]) {
    INSTANCE();
    (void)values;
    return no_such_type(inst, "fmi3SetClock", "a Clock", valueReferences, nValueReferences);
}

/* All or nothing: every value reference is checked before any value is written. */
#define SET_VALUES(TYPE, TYPE_NAME, CALL, CONVERT)                                            \
    INSTANCE();                                                                               \
    State s = (State)inst->b.state;                                                           \
    if (s != INSTANTIATED && s != INITIALIZATION_MODE && s != STEP_MODE && s != EVENT_MODE)   \
        return refuse(inst, CALL, "no variable can be set in state %s", STATE_NAMES[s]);      \
    if (nValueReferences > 0 && (!valueReferences || !values))                                \
        return refuse(inst, CALL, "%s is NULL with nValueReferences = %zu",                   \
                      !valueReferences ? "valueReferences" : "values", nValueReferences);     \
    if (nValues != nValueReferences)                                                          \
        return refuse(inst, CALL, "nValues = %zu differs from nValueReferences = %zu (every " \
                      "variable of this FMU is a scalar)", nValues, nValueReferences);        \
    char why[400];                                                                            \
    for (size_t k = 0; k < nValueReferences; k++) {                                           \
        const CamtVariable *v = fmu_lookup(&inst->d, valueReferences[k], TYPE);               \
        if (!v && is_time(inst, valueReferences[k]) && TYPE == CAMT_REAL)                     \
            return refuse(inst, CALL, "variable 'time' (vr %u) is the independent variable: " \
                          "only fmi3DoStep advances it", (unsigned)valueReferences[k]);       \
        if (!v) {                                                                             \
            describe_bad_vr(inst, valueReferences[k], TYPE_NAME, why, sizeof why);            \
            return refuse(inst, CALL, "%s", why);                                             \
        }                                                                                     \
        if (!fmu_settable(v, valueReferences[k], s == INSTANTIATED || s == INITIALIZATION_MODE, \
                          "fmi3ExitInitializationMode", why, sizeof why))                     \
            return refuse(inst, CALL, "%s", why);                                             \
    }                                                                                         \
    for (size_t k = 0; k < nValueReferences; k++)                                             \
        fmu_store(&inst->d, &inst->d.cls->variables[valueReferences[k]], CONVERT(values[k])); \
    if (nValueReferences > 0 && s == INITIALIZATION_MODE) inst->b.outputs_dirty = 1;          \
    return fmi3OK

#define AS_FLOAT64(x) (x)
#define AS_INT32(x) ((double)(x))
#define AS_BOOLEAN(x) ((x) ? 1.0 : 0.0)

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, const fmi3Float64 values[], size_t nValues) {
    SET_VALUES(CAMT_REAL, "a Float64", "fmi3SetFloat64", AS_FLOAT64);
}

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, const fmi3Int32 values[], size_t nValues) {
    SET_VALUES(CAMT_INTEGER, "an Int32", "fmi3SetInt32", AS_INT32);
}

fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, const fmi3Boolean values[], size_t nValues) {
    SET_VALUES(CAMT_BOOLEAN, "a Boolean", "fmi3SetBoolean", AS_BOOLEAN);
}

/* ------------------------------------------------------------------ stepping */

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                      fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    INSTANCE();
    const CamtModelClass *cls = inst->d.cls;
    const char *call = "fmi3DoStep";
    double t = currentCommunicationPoint, h = communicationStepSize;
    (void)noSetFMUStatePriorToCurrentPoint;
    char a[REPR_SIZE], b[REPR_SIZE], e[REPR_SIZE];
    if (inst->b.state != STEP_MODE) {
        if (inst->b.state == TERMINATED && inst->b.failed_earlier)
            return refuse(inst, call, "the instance failed earlier (%s)", inst->b.failed);
        if (inst->b.state == TERMINATED)
            return refuse(inst, call,
                          "the instance was terminated (fmi3Reset it to simulate again)");
        return refuse(inst, call,
                      "allowed only in state stepMode, after fmi3ExitInitializationMode");
    }
    if (!eventHandlingNeeded || !terminateSimulation || !earlyReturn || !lastSuccessfulTime)
        return refuse(inst, call, "%s is NULL", !eventHandlingNeeded ? "eventHandlingNeeded"
                      : !terminateSimulation ? "terminateSimulation"
                      : !earlyReturn ? "earlyReturn" : "lastSuccessfulTime");
    *eventHandlingNeeded = fmi3False; /* set below on an early return in event mode */
    *terminateSimulation = fmi3False; /* the FMU never asks to end the simulation */
    *earlyReturn = fmi3False;         /* set below when the step ends at an event */
    *lastSuccessfulTime = inst->b.time;
    /* the arguments FMI 3 rules out are illegal (Error), t formatted only for a message */
    double last = inst->b.time;
    if (!(isfinite(h) && h > 0.0)) {
        fmu_repr(h, b);
        return refuse(inst, call, "communicationStepSize h = %s s must be finite and > 0", b);
    }
    if (!isfinite(t) || !fmu_continues(t, last)) {
        fmu_repr(t, a), fmu_repr(last, b);
        return refuse(inst, call, "currentCommunicationPoint t = %s s does not continue from "
                      "the last communication point, t = %s s", a, b);
    }
    if (fmu_past_stop(inst->b.has_stop, inst->b.stop_time, t + h)) {
        fmu_repr(t + h, b), fmu_repr(inst->b.stop_time, e);
        return refuse(inst, call, "a step to t = %s s goes past the stop time %s s", b, e);
    }
    if (fmu_h_differs(cls, inst->b.has_h, inst->b.h, h)) {
        fmu_repr(h, b), fmu_repr(inst->b.h, e);
        return refuse(inst, call, "communicationStepSize h = %s s differs from this run's h = %s "
                      "s: %s runs at one communication step size (its loops are discretized "
                      "at h; canHandleVariableCommunicationStepSize = false)", b, e,
                      cls->model_identifier);
    }
    /* what the core cannot take is a rejected step: the state is as before (Discard) */
    double reached = t + h;
    CamtStatus status = inst->early_return_allowed
        ? cls->do_step_to_event(inst->d.model, t, h, inst->d.inputs, &reached, inst->d.message)
        : cls->do_step(inst->d.model, t, h, inst->d.inputs, inst->d.message);
    if (status != CAMT_OK) {
        fmu_repr(t, a);
        log_status(inst, fmi3Discard, "fmi3DoStep at t = %s s rejected: %s", a, inst->d.message);
        return fmi3Discard;
    }
    memcpy(inst->d.outputs, cls->outputs(inst->d.model), sizeof(double) * (size_t)cls->n_outputs);
    inst->b.time = reached;
    *lastSuccessfulTime = inst->b.time;
    if (reached < t + h) { /* ended at an event inside the step */
        *earlyReturn = fmi3True;
        *eventHandlingNeeded = inst->event_mode_used ? fmi3True : fmi3False;
    }
    if (!inst->b.has_h) inst->b.h = h, inst->b.has_h = 1;
    const char *warning = cls->warning ? cls->warning(inst->d.model) : NULL;
    if (warning && warning[0]) {
        fmu_repr(t, a);
        log_status(inst, fmi3Warning, "fmi3DoStep at t = %s s: %s", a, warning);
        return fmi3Warning;
    }
    return fmi3OK;
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance,
                                    const fmi3ValueReference valueReferences[],
                                    size_t nValueReferences, const fmi3Int32 orders[],
                                    fmi3Float64 values[], size_t nValues) {
    (void)valueReferences, (void)nValueReferences, (void)orders, (void)values, (void)nValues;
    NOT_PROVIDED("fmi3GetOutputDerivatives",
                 "maxOutputDerivativeOrder is 0: this FMU provides no output derivatives");
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime) {
    (void)clockReference, (void)activationTime;
    NOT_PROVIDED("fmi3ActivateModelPartition",
                 "this FMU implements co-simulation only (no scheduled execution)");
}

/* ------------------------------------------------------------------ dependencies, derivatives */

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance,
                                               fmi3ValueReference valueReference,
                                               size_t *nDependencies) {
    (void)valueReference, (void)nDependencies;
    NOT_PROVIDED("fmi3GetNumberOfVariableDependencies",
                 "providesPerElementDependencies is false (every variable is a scalar: the "
                 "dependencies are the modelDescription's ModelStructure)");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[],
                                       fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[],
                                       fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies) {
    (void)dependent, (void)elementIndicesOfDependent, (void)independents;
    (void)elementIndicesOfIndependents, (void)dependencyKinds, (void)nDependencies;
    NOT_PROVIDED("fmi3GetVariableDependencies",
                 "providesPerElementDependencies is false (every variable is a scalar: the "
                 "dependencies are the modelDescription's ModelStructure)");
}

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                        size_t nUnknowns, const fmi3ValueReference knowns[],
                                        size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
                                        fmi3Float64 sensitivity[], size_t nSensitivity) {
    (void)unknowns, (void)nUnknowns, (void)knowns, (void)nKnowns, (void)seed, (void)nSeed;
    (void)sensitivity, (void)nSensitivity;
    NOT_PROVIDED("fmi3GetDirectionalDerivative", "providesDirectionalDerivatives is false");
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                    size_t nUnknowns, const fmi3ValueReference knowns[],
                                    size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
                                    fmi3Float64 sensitivity[], size_t nSensitivity) {
    (void)unknowns, (void)nUnknowns, (void)knowns, (void)nKnowns, (void)seed, (void)nSeed;
    (void)sensitivity, (void)nSensitivity;
    NOT_PROVIDED("fmi3GetAdjointDerivative", "providesAdjointDerivatives is false");
}

/* ------------------------------------------------------------------ configuration, clocks */

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) {
    NOT_PROVIDED("fmi3EnterConfigurationMode", "this FMU has no structural parameters");
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) {
    NOT_PROVIDED("fmi3ExitConfigurationMode", "this FMU has no structural parameters");
}

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, fmi3Float64 intervals[],
                                  fmi3IntervalQualifier qualifiers[]) {
    (void)valueReferences, (void)nValueReferences, (void)intervals, (void)qualifiers;
    NOT_PROVIDED("fmi3GetIntervalDecimal", NO_CLOCKS);
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance instance,
                                   const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, fmi3UInt64 counters[],
                                   fmi3UInt64 resolutions[], fmi3IntervalQualifier qualifiers[]) {
    (void)valueReferences, (void)nValueReferences, (void)counters, (void)resolutions;
    (void)qualifiers;
    NOT_PROVIDED("fmi3GetIntervalFraction", NO_CLOCKS);
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, fmi3Float64 shifts[]) {
    (void)valueReferences, (void)nValueReferences, (void)shifts;
    NOT_PROVIDED("fmi3GetShiftDecimal", NO_CLOCKS);
}

fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, fmi3UInt64 counters[],
                                fmi3UInt64 resolutions[]) {
    (void)valueReferences, (void)nValueReferences, (void)counters, (void)resolutions;
    NOT_PROVIDED("fmi3GetShiftFraction", NO_CLOCKS);
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, const fmi3Float64 intervals[]) {
    (void)valueReferences, (void)nValueReferences, (void)intervals;
    NOT_PROVIDED("fmi3SetIntervalDecimal", NO_CLOCKS);
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance instance,
                                   const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, const fmi3UInt64 counters[],
                                   const fmi3UInt64 resolutions[]) {
    (void)valueReferences, (void)nValueReferences, (void)counters, (void)resolutions;
    NOT_PROVIDED("fmi3SetIntervalFraction", NO_CLOCKS);
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, const fmi3Float64 shifts[]) {
    (void)valueReferences, (void)nValueReferences, (void)shifts;
    NOT_PROVIDED("fmi3SetShiftDecimal", NO_CLOCKS);
}

fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, const fmi3UInt64 counters[],
                                const fmi3UInt64 resolutions[]) {
    (void)valueReferences, (void)nValueReferences, (void)counters, (void)resolutions;
    NOT_PROVIDED("fmi3SetShiftFraction", NO_CLOCKS);
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) {
    NOT_PROVIDED("fmi3EvaluateDiscreteStates", "providesEvaluateDiscreteStates is false");
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation,
                                    fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged,
                                    fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime) {
    INSTANCE();
    const char *call = "fmi3UpdateDiscreteStates";
    if (!inst->d.cls->do_step_to_event) return refuse(inst, call, "%s", NO_EVENT_MODE);
    if (inst->b.state != EVENT_MODE) return refuse(inst, call, "allowed only in state eventMode");
    if (!discreteStatesNeedUpdate || !terminateSimulation || !nominalsOfContinuousStatesChanged ||
        !valuesOfContinuousStatesChanged || !nextEventTimeDefined || !nextEventTime)
        return refuse(inst, call, "an output argument is NULL");
    /* the event's discrete change was made in the step that ended at it, and the core
     * resolves its discrete state from its state and inputs at every step start: nothing
     * to iterate, no continuous state changed here, no time event scheduled */
    *discreteStatesNeedUpdate = fmi3False;
    *terminateSimulation = fmi3False;
    *nominalsOfContinuousStatesChanged = fmi3False;
    *valuesOfContinuousStatesChanged = fmi3False;
    *nextEventTimeDefined = fmi3False;
    *nextEventTime = 0.0;
    return fmi3OK;
}

/* ------------------------------------------------------------------ model exchange (none) */

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) {
    NOT_PROVIDED("fmi3EnterContinuousTimeMode", CS_ONLY);
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance,
                                       fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode,
                                       fmi3Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint, (void)enterEventMode, (void)terminateSimulation;
    NOT_PROVIDED("fmi3CompletedIntegratorStep", CS_ONLY);
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
    (void)time;
    NOT_PROVIDED("fmi3SetTime", CS_ONLY " (only fmi3DoStep advances time)");
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
                                   size_t nContinuousStates) {
    (void)continuousStates, (void)nContinuousStates;
    NOT_PROVIDED("fmi3SetContinuousStates", CS_ONLY);
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                             size_t nContinuousStates) {
    (void)derivatives, (void)nContinuousStates;
    NOT_PROVIDED("fmi3GetContinuousStateDerivatives", CS_ONLY);
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[],
                                  size_t nEventIndicators) {
    (void)eventIndicators, (void)nEventIndicators;
    NOT_PROVIDED("fmi3GetEventIndicators", CS_ONLY);
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[],
                                   size_t nContinuousStates) {
    (void)continuousStates, (void)nContinuousStates;
    NOT_PROVIDED("fmi3GetContinuousStates", CS_ONLY);
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[],
                                             size_t nContinuousStates) {
    (void)nominals, (void)nContinuousStates;
    NOT_PROVIDED("fmi3GetNominalsOfContinuousStates", CS_ONLY);
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators) {
    (void)nEventIndicators;
    NOT_PROVIDED("fmi3GetNumberOfEventIndicators", CS_ONLY);
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates) {
    (void)nContinuousStates;
    NOT_PROVIDED("fmi3GetNumberOfContinuousStates", CS_ONLY);
}

/* ------------------------------------------------------------------ FMU state
 * The image of fmu_instance.h with this file's bookkeeping. fmi3GetFMUState writes it into
 * memory of its own (reusing a previous one passed back in *FMUState); fmi3SerializeFMUState
 * copies it; fmi3DeserializeFMUState checks a blob and copies it into a new FMU state;
 * fmi3SetFMUState checks and applies it. The magic differs from the FMI 2 FMU's: a state of
 * one is refused by the other. */

static int books_valid(const void *books) {
    Books b;
    memcpy(&b, books, sizeof b);
    return b.state >= INSTANTIATED && (b.state <= TERMINATED || b.state == EVENT_MODE) &&
           memchr(b.failed, 0, sizeof b.failed);
}

static const FmuStateFormat FORMAT = {
    "CAMTFM3\x01", sizeof(Books), "not an FMU state of this project's FMI 3 FMUs",
    "the FMU state belongs to another FMU (its instantiation token differs)", books_valid};

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    INSTANCE();
    if (!FMUState) return refuse(inst, "fmi3GetFMUState", "FMUState is NULL");
    size_t n = fmu_state_bytes(&FORMAT, inst->d.cls);
    char *blob = *FMUState;
    if (blob && fmu_state_problem(&FORMAT, inst->d.cls, blob, n))
        blob = NULL; /* not ours: a new one */
    if (!blob) {
        blob = calloc(1, n);
        if (!blob) return fatal(inst, "fmi3GetFMUState", "no memory for the FMU state");
    }
    fmu_state_write(&FORMAT, &inst->d, &inst->b, inst->b.model_ready, blob);
    *FMUState = blob;
    return fmi3OK;
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    INSTANCE();
    const char *call = "fmi3SetFMUState";
    const CamtModelClass *cls = inst->d.cls;
    if (!FMUState) return refuse(inst, call, "FMUState is NULL");
    const char *problem = fmu_state_problem(&FORMAT, cls, FMUState, fmu_state_bytes(&FORMAT, cls));
    if (problem) return refuse(inst, call, "%s", problem);
    Books b;
    memcpy(&b, fmu_state_books(FMUState), sizeof b);
    if (fmu_state_restore(&FORMAT, &inst->d, FMUState, b.model_ready, b.start_time) != CAMT_OK) {
        char text[LOG_SIZE];
        inst->b.model_ready = 0;
        snprintf(text, sizeof text, "%s: the saved state could not be restored: %s", call,
                 inst->d.message);
        return terminate_by(inst, text);
    }
    inst->b = b;
    return fmi3OK;
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    INSTANCE();
    if (!FMUState) return refuse(inst, "fmi3FreeFMUState", "FMUState is NULL");
    free(*FMUState);
    *FMUState = NULL;
    return fmi3OK;
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState,
                                      size_t *size) {
    INSTANCE();
    const char *call = "fmi3SerializedFMUStateSize";
    if (!FMUState || !size)
        return refuse(inst, call, "%s is NULL", !FMUState ? "FMUState" : "size");
    size_t n = fmu_state_bytes(&FORMAT, inst->d.cls);
    const char *problem = fmu_state_problem(&FORMAT, inst->d.cls, FMUState, n);
    if (problem) return refuse(inst, call, "%s", problem);
    *size = n;
    return fmi3OK;
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState,
                                 fmi3Byte serializedState[], size_t size) {
    INSTANCE();
    const char *call = "fmi3SerializeFMUState";
    if (!FMUState || !serializedState)
        return refuse(inst, call, "%s is NULL", !FMUState ? "FMUState" : "serializedState");
    char why[200];
    const char *problem = fmu_state_serialize(&FORMAT, inst->d.cls, FMUState,
                                              (char *)serializedState, size, why, sizeof why);
    if (problem) return refuse(inst, call, "%s", problem);
    return fmi3OK;
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[],
                                   size_t size, fmi3FMUState *FMUState) {
    INSTANCE();
    const char *call = "fmi3DeserializeFMUState";
    if (!serializedState || !FMUState)
        return refuse(inst, call, "%s is NULL", !serializedState ? "serializedState" : "FMUState");
    size_t n = fmu_state_bytes(&FORMAT, inst->d.cls);
    const char *problem = fmu_state_problem(&FORMAT, inst->d.cls, (const char *)serializedState,
                                            size);
    if (problem) return refuse(inst, call, "%s", problem);
    /* always a new copy (FMI 3.0: it "constructs a copy of the FMU state"; *FMUState is an
     * output only, never read) */
    char *blob = calloc(1, n);
    if (!blob) return fatal(inst, call, "no memory for the FMU state");
    memcpy(blob, serializedState, n);
    *FMUState = blob;
    return fmi3OK;
}
