/* A trivial FMI 2.0 co-simulation FMU: the floor of the co-simulation benchmark.
 *
 * It has the ports of the real component (generated into floor_model.h by bench/floor_fmus.py
 * from src/plant/ports.py or src/controller/ports.py): inputs and parameters are stored,
 * fmi2DoStep only advances the time, outputs keep their start values. What a master spends
 * driving two of these is its own cost plus the bare FMI calls.
 */
#include <stddef.h>
#include <stdlib.h>
#include <string.h>

#include "floor_model.h" /* FLOOR_N, FLOOR_TYPE[], FLOOR_START[] (type codes below) */

#define EXPORT __attribute__((visibility("default")))

enum { T_REAL = 0, T_INTEGER = 1, T_BOOLEAN = 2 };
typedef enum { OK = 0, WARNING, DISCARD, ERROR, FATAL, PENDING } Status;
typedef unsigned int VR;

typedef struct {
    double real[FLOOR_N];
    int integer[FLOOR_N]; /* Integer and Boolean */
    double time;
} Floor;

static int bad(const VR *vr, size_t n, int type) {
    for (size_t k = 0; k < n; k++)
        if (vr[k] >= FLOOR_N || FLOOR_TYPE[vr[k]] != type) return 1;
    return 0;
}

EXPORT const char *fmi2GetTypesPlatform(void) { return "default"; }
EXPORT const char *fmi2GetVersion(void) { return "2.0"; }
EXPORT Status fmi2SetDebugLogging(void *c, int on, size_t n, const char *const *cat) {
    (void)c, (void)on, (void)n, (void)cat;
    return OK;
}

EXPORT void *fmi2Instantiate(const char *name, int type, const char *guid, const char *location,
                             const void *functions, int visible, int logging) {
    (void)name, (void)type, (void)guid, (void)location, (void)functions, (void)visible,
        (void)logging;
    Floor *m = calloc(1, sizeof(Floor));
    if (!m) return NULL;
    for (int k = 0; k < FLOOR_N; k++) {
        m->real[k] = FLOOR_START[k];
        m->integer[k] = (int)FLOOR_START[k];
    }
    return m;
}

EXPORT void fmi2FreeInstance(void *c) { free(c); }

EXPORT Status fmi2SetupExperiment(void *c, int tol_defined, double tol, double start,
                                  int stop_defined, double stop) {
    (void)tol_defined, (void)tol, (void)stop_defined, (void)stop;
    ((Floor *)c)->time = start;
    return OK;
}

EXPORT Status fmi2EnterInitializationMode(void *c) { (void)c; return OK; }
EXPORT Status fmi2ExitInitializationMode(void *c) { (void)c; return OK; }
EXPORT Status fmi2Terminate(void *c) { (void)c; return OK; }
EXPORT Status fmi2Reset(void *c) { (void)c; return OK; }

EXPORT Status fmi2GetReal(void *c, const VR *vr, size_t n, double *v) {
    Floor *m = c;
    if (bad(vr, n, T_REAL)) return ERROR;
    for (size_t k = 0; k < n; k++) v[k] = m->real[vr[k]];
    return OK;
}

EXPORT Status fmi2SetReal(void *c, const VR *vr, size_t n, const double *v) {
    Floor *m = c;
    if (bad(vr, n, T_REAL)) return ERROR;
    for (size_t k = 0; k < n; k++) m->real[vr[k]] = v[k];
    return OK;
}

static Status get_int(void *c, const VR *vr, size_t n, int *v, int type) {
    Floor *m = c;
    if (bad(vr, n, type)) return ERROR;
    for (size_t k = 0; k < n; k++) v[k] = m->integer[vr[k]];
    return OK;
}

static Status set_int(void *c, const VR *vr, size_t n, const int *v, int type) {
    Floor *m = c;
    if (bad(vr, n, type)) return ERROR;
    for (size_t k = 0; k < n; k++) m->integer[vr[k]] = v[k];
    return OK;
}

EXPORT Status fmi2GetInteger(void *c, const VR *vr, size_t n, int *v) {
    return get_int(c, vr, n, v, T_INTEGER);
}
EXPORT Status fmi2SetInteger(void *c, const VR *vr, size_t n, const int *v) {
    return set_int(c, vr, n, v, T_INTEGER);
}
EXPORT Status fmi2GetBoolean(void *c, const VR *vr, size_t n, int *v) {
    return get_int(c, vr, n, v, T_BOOLEAN);
}
EXPORT Status fmi2SetBoolean(void *c, const VR *vr, size_t n, const int *v) {
    return set_int(c, vr, n, v, T_BOOLEAN);
}
EXPORT Status fmi2GetString(void *c, const VR *vr, size_t n, const char **v) {
    (void)c, (void)vr, (void)v;
    return n ? ERROR : OK;
}
EXPORT Status fmi2SetString(void *c, const VR *vr, size_t n, const char *const *v) {
    (void)c, (void)vr, (void)v;
    return n ? ERROR : OK;
}

EXPORT Status fmi2DoStep(void *c, double t, double h, int no_prior) {
    (void)no_prior;
    ((Floor *)c)->time = t + h;
    return OK;
}
EXPORT Status fmi2CancelStep(void *c) { (void)c; return ERROR; }

/* not supported (the modelDescription says so) */
EXPORT Status fmi2GetFMUstate(void *c, void **s) { (void)c, (void)s; return ERROR; }
EXPORT Status fmi2SetFMUstate(void *c, void *s) { (void)c, (void)s; return ERROR; }
EXPORT Status fmi2FreeFMUstate(void *c, void **s) { (void)c, (void)s; return ERROR; }
EXPORT Status fmi2SerializedFMUstateSize(void *c, void *s, size_t *n) {
    (void)c, (void)s, (void)n;
    return ERROR;
}
EXPORT Status fmi2SerializeFMUstate(void *c, void *s, char *b, size_t n) {
    (void)c, (void)s, (void)b, (void)n;
    return ERROR;
}
EXPORT Status fmi2DeSerializeFMUstate(void *c, const char *b, size_t n, void **s) {
    (void)c, (void)b, (void)n, (void)s;
    return ERROR;
}
EXPORT Status fmi2GetDirectionalDerivative(void *c, const VR *u, size_t nu, const VR *z,
                                           size_t nz, const double *du, double *dz) {
    (void)c, (void)u, (void)nu, (void)z, (void)nz, (void)du, (void)dz;
    return ERROR;
}
EXPORT Status fmi2SetRealInputDerivatives(void *c, const VR *vr, size_t n, const int *order,
                                          const double *v) {
    (void)c, (void)vr, (void)n, (void)order, (void)v;
    return ERROR;
}
EXPORT Status fmi2GetRealOutputDerivatives(void *c, const VR *vr, size_t n, const int *order,
                                           double *v) {
    (void)c, (void)vr, (void)n, (void)order, (void)v;
    return ERROR;
}
EXPORT Status fmi2GetStatus(void *c, int kind, int *v) { (void)c, (void)kind, (void)v; return DISCARD; }
EXPORT Status fmi2GetRealStatus(void *c, int kind, double *v) {
    (void)c, (void)kind;
    *v = ((Floor *)c)->time;
    return OK;
}
EXPORT Status fmi2GetIntegerStatus(void *c, int kind, int *v) {
    (void)c, (void)kind, (void)v;
    return DISCARD;
}
EXPORT Status fmi2GetBooleanStatus(void *c, int kind, int *v) {
    (void)c, (void)kind;
    *v = 0;
    return OK;
}
EXPORT Status fmi2GetStringStatus(void *c, int kind, const char **v) {
    (void)c, (void)kind, (void)v;
    return DISCARD;
}
