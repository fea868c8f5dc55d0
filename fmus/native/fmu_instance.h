/* What the FMI 2 and the FMI 3 functions (fmi2_functions.c, fmi3_functions.c) share: an
 * instance's storage and start values, the checks and messages both standards word alike,
 * the variable table's reads and writes, and the FMU state's serialized image. The shape of
 * modelica/Reference-FMUs' cosimulation.c beside their fmi2Functions.c and fmi3Functions.c.
 *
 * The model (model.h, the cores) knows nothing of FMI; this layer knows FMI's rules but no
 * FMI header: it speaks in CamtStatus, plain C types and message texts, so that the status
 * types, the entry points, the state machines and the FMI 3 early return and event mode
 * stay in the file of their standard. A function here that can fail returns why (a message
 * text, NULL when nothing is wrong) and the caller refuses with its own status. */
#ifndef CAMT_FMU_INSTANCE_H
#define CAMT_FMU_INSTANCE_H

#include <math.h>
#include <stddef.h>
#include <stdint.h>

#include "model.h"

#define TIME_TOLERANCE 1e-9 /* relative to max(1, |t|): round-off of a running sum of h */
#define STEP_RTOL 1e-9      /* an h within this of the run's first is the same h */
#define REPR_SIZE 64
#define LOG_SIZE (2 * CAMT_MESSAGE_SIZE + 512)

/* The log categories of every FMU of the project (their modelDescription lists them). */
extern const char *const FMU_CATEGORIES[];
#define N_CATEGORIES 5
#define UNKNOWN_CATEGORY                                                                      \
    "'%.200s' is not a log category of this FMU (its categories: logStatusWarning, "          \
    "logStatusDiscard, logStatusError, logStatusFatal, logAll)"

/* An instance's storage besides its standard's bookkeeping: one allocation holds the
 * standard's instance struct (which has an FmuData) and these arrays. */
typedef struct {
    const CamtModelClass *cls;
    char *name;
    double *inputs;  /* n_inputs */
    double *outputs; /* n_outputs: the values a get returns */
    void *params;    /* the parameter block */
    void *model;     /* the core */
    char message[CAMT_MESSAGE_SIZE];
} FmuData;

/* ------------------------------------------------------------------ messages */

/* Python's repr of a float (shortest round trip, "0.0", "1e-05", "nan", "inf"), so that
 * messages read as the Python implementation's did. */
void fmu_repr(double x, char out[REPR_SIZE]);

/* The index of `name` in FMU_CATEGORIES, or -1 (also for NULL). */
int fmu_log_category(const char *name);

/* ------------------------------------------------------------------ instance */

/* Bytes of the allocation of an instance whose standard's struct has `head` bytes. */
size_t fmu_instance_bytes(const CamtModelClass *cls, size_t head, const char *name);

/* Point d's arrays into `block` (zeroed, fmu_instance_bytes long, the struct of `head`
 * bytes first) and copy the name. */
void fmu_instance_layout(FmuData *d, char *block, size_t head, const CamtModelClass *cls,
                         const char *name);

/* The start values of the table (inputs, outputs, parameters) over the parameter block's
 * defaults, the core zeroed: an instance as instantiated or reset. */
void fmu_start_values(FmuData *d);

/* Why `token` (the argument `arg` of instantiation: fmuGUID, instantiationToken) is not this
 * FMU's GUID, into `text`; NULL when it is. */
const char *fmu_token_problem(const CamtModelClass *cls, const char *arg, const char *token,
                              char *text, size_t n);

/* Why the experiment's arguments cannot be taken, into `why`; NULL when they can. */
const char *fmu_experiment_problem(int tolerance_defined, double tolerance, double start_time,
                                   int stop_time_defined, double stop_time, char *why,
                                   size_t n);

/* Build the model at start_time from the parameters and inputs set so far and, when that
 * works, take its outputs; on failure d->message says why and the outputs are kept. */
CamtStatus fmu_setup_outputs(FmuData *d, double start_time);

/* ------------------------------------------------------------------ stepping */

/* Whether t is the last communication point `last` (within the round-off of a sum of h). */
static inline int fmu_continues(double t, double last) {
    return !(fabs(t - last) > TIME_TOLERANCE * fmax(1.0, fabs(last)));
}

/* Whether a step that ends at t_end goes past a defined stop time. */
static inline int fmu_past_stop(int has_stop, double stop_time, double t_end) {
    return has_stop && t_end > stop_time + TIME_TOLERANCE * fmax(1.0, fabs(stop_time));
}

/* Whether h is not the run's first step size h0 for a component that runs at one h. */
static inline int fmu_h_differs(const CamtModelClass *cls, int has_h, double h0, double h) {
    return !cls->variable_step && has_h && h != h0 && fabs(h - h0) > STEP_RTOL * h0;
}

/* ------------------------------------------------------------------ variables */

/* The table row of vr if it is a variable of type `type` (a CamtVarType), else NULL. */
const CamtVariable *fmu_lookup(const FmuData *d, unsigned vr, int type);

double fmu_value_of(const FmuData *d, const CamtVariable *v);

void fmu_store(FmuData *d, const CamtVariable *v, double x);

/* Why vr (not a row of type `type_name`) cannot be read or set as one, into `out`;
 * type_names: the standard's name of each CamtVarType. */
void fmu_describe_bad_vr(const FmuData *d, unsigned vr, const char *const type_names[],
                         const char *type_name, char *out, size_t n);

/* Whether variable v may be set now; if not, why (into `why`). before_exit: the instance is
 * instantiated or in initialization mode, where fixed parameters may still be set before
 * `exit_call` (the standard's ExitInitializationMode). */
int fmu_settable(const CamtVariable *v, unsigned vr, int before_exit, const char *exit_call,
                 char *why, size_t n);

/* ------------------------------------------------------------------ FMU state
 * An FMU state is its own serialized image: a versioned header (magic, format version, byte
 * order mark, GUID, the size of each section), the standard's bookkeeping, inputs, outputs,
 * the parameter block and the core's state. Each standard has its own magic and
 * bookkeeping, so a state of one is refused by the other. */

typedef struct {
    const char *magic;     /* 8 bytes */
    size_t books_size;     /* sizeof the standard's bookkeeping (POD) */
    const char *foreign;   /* the message for a state of another magic */
    const char *other_fmu; /* the message for a state of another GUID */
    /* whether saved bookkeeping holds a state code of the standard's and a NUL-terminated
     * failure text */
    int (*books_valid)(const void *books);
} FmuStateFormat;

size_t fmu_state_bytes(const FmuStateFormat *f, const CamtModelClass *cls);

/* Why `blob` (of `size` bytes) is not a state of this FMU, or NULL. */
const char *fmu_state_problem(const FmuStateFormat *f, const CamtModelClass *cls,
                              const char *blob, size_t size);

/* Write the image of d with bookkeeping `books` into blob (fmu_state_bytes long); the core's
 * state only when the model is built (model_ready), zeros otherwise. */
void fmu_state_write(const FmuStateFormat *f, const FmuData *d, const void *books,
                     int model_ready, char *blob);

/* Where the bookkeeping is in a checked blob. */
const char *fmu_state_books(const char *blob);

/* Apply a checked blob's inputs, outputs, parameters and core state to d (its bookkeeping,
 * read from fmu_state_books, is the caller's: model_ready and start_time come from it).
 * On failure (the core refuses the saved state) d->message says why and only the model may
 * have changed. */
CamtStatus fmu_state_restore(const FmuStateFormat *f, FmuData *d, const char *blob,
                             int model_ready, double start_time);

/* Copy `state` into `out` of `size` bytes; NULL, or why not (into `why`). */
const char *fmu_state_serialize(const FmuStateFormat *f, const CamtModelClass *cls,
                                const char *state, char *out, size_t size, char *why,
                                size_t n);

#endif /* CAMT_FMU_INSTANCE_H */
