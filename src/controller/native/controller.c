/* The five-stage shift controller: the C of controller/shift_controller.py (whose module
 * docstring gives the stages, exit conditions and request rules) and of the range and
 * relation checks of controller/parameters.py. Messages and event texts are those of the
 * Python implementation, numbers formatted as Python formats them (repr, :g, :.4g). */
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "controller.h"

const char *const camt_controller_stage_names[7] = {
    "fault", "driving", "torque release", "disengage", "speed sync", "engage",
    "torque reinstatement"};

#define STAGE_NAME(code) camt_controller_stage_names[(code) + 1]

/* Units of the Real input ports (controller/ports.py), for messages. */
static const char *const INPUT_UNITS[CAMT_CONTROLLER_N_INPUTS] = {
    "rad/s", "A", "rad/s", "rad/s", "", "m", "N.m", ""};

/* ------------------------------------------------------------------ Python number formats */
#define NUM 40 /* enough for any repr / %g of a double */

/* repr(x) of a Python float: the shortest string that round-trips, in fixed notation for
 * 1e-4 <= |x| < 1e16 (with ".0" when integral), else d.ddde±XX. */
static const char *py_repr(char *buf, double x) {
    if (x != x) return strcpy(buf, "nan");
    if (isinf(x)) return strcpy(buf, x > 0 ? "inf" : "-inf");
    if (x == 0.0) return strcpy(buf, signbit(x) ? "-0.0" : "0.0");
    char tmp[NUM];
    for (int prec = 1; prec <= 17; ++prec) {
        snprintf(tmp, sizeof tmp, "%.*e", prec - 1, x);
        if (strtod(tmp, NULL) == x) break;
    }
    /* tmp = [-]d[.ddd]e±XX */
    char digits[NUM];
    int nd = 0;
    const char *c = tmp;
    int negative = (*c == '-');
    if (negative) ++c;
    for (; *c && *c != 'e'; ++c)
        if (*c != '.') digits[nd++] = *c;
    int exp10 = atoi(c + 1);
    while (nd > 1 && digits[nd - 1] == '0') --nd;
    digits[nd] = '\0';
    char *o = buf;
    if (negative) *o++ = '-';
    if (exp10 >= -4 && exp10 < 16) {
        if (exp10 < 0) {
            *o++ = '0';
            *o++ = '.';
            for (int k = 0; k < -exp10 - 1; ++k) *o++ = '0';
            for (int k = 0; k < nd; ++k) *o++ = digits[k];
        } else {
            for (int k = 0; k <= exp10; ++k) *o++ = k < nd ? digits[k] : '0';
            *o++ = '.';
            if (nd > exp10 + 1)
                for (int k = exp10 + 1; k < nd; ++k) *o++ = digits[k];
            else
                *o++ = '0';
        }
        *o = '\0';
    } else {
        *o++ = digits[0];
        if (nd > 1) {
            *o++ = '.';
            for (int k = 1; k < nd; ++k) *o++ = digits[k];
        }
        snprintf(o, NUM - (size_t)(o - buf), "e%c%02d", exp10 < 0 ? '-' : '+', abs(exp10));
    }
    return buf;
}

/* format(x, ".{precision}g") (Python's g is C's %g, except that NaN is always "nan"). */
static const char *py_g(char *buf, double x, int precision) {
    if (x != x) return strcpy(buf, "nan");
    snprintf(buf, NUM, "%.*g", precision, x);
    return buf;
}

/* An integral double as Python prints the int (no "-0"). */
static const char *py_int(char *buf, double x) {
    snprintf(buf, NUM, "%.0f", x + 0.0);
    if (strcmp(buf, "-0") == 0) strcpy(buf, "0");
    return buf;
}

/* repr of a tuple of floats: "(3.0, 2.0)", "(3.0,)", "()" */
static const char *py_tuple(char *buf, size_t size, const double *v, int n) {
    size_t used = 0;
    char num[NUM];
    used += (size_t)snprintf(buf, size, "(");
    for (int k = 0; k < n && used < size; ++k)
        used += (size_t)snprintf(buf + used, size - used, "%s%s", k ? ", " : "", py_repr(num, v[k]));
    if (used < size) snprintf(buf + used, size - used, n == 1 ? ",)" : ")");
    return buf;
}

static CamtStatus fail(char *message, const char *format, ...) {
    va_list args;
    va_start(args, format);
    vsnprintf(message, CAMT_MESSAGE_SIZE, format, args);
    va_end(args);
    return CAMT_BAD_INPUT;
}

/* ------------------------------------------------------------------ parameters */
enum { SCALAR, TUPLE, BOOLEAN };
typedef struct {
    const char *name;
    int kind;
    size_t offset, n_offset;
    const char *unit;
    double minimum, maximum;
    int min_inclusive;
} ParamSpec;

#define SPEC(name, unit, lo, hi, incl) \
    {#name, SCALAR, offsetof(CamtControllerParams, name), 0, unit, lo, hi, incl}
#define TSPEC(name, unit) \
    {#name, TUPLE, offsetof(CamtControllerParams, name), \
     offsetof(CamtControllerParams, n_##name), unit, 0.0, INFINITY, 0}

/* ControllerParameters' fields in order, with unit and range (parameters.py metadata; a test
 * compares every message with the dataclass's). */
static const ParamSpec PARAMS[] = {
    SPEC(V_dc, "V", 0.0, INFINITY, 0),
    SPEC(I_max, "A", 0.0, INFINITY, 0),
    SPEC(R, "Ohm", 0.0, INFINITY, 0),
    SPEC(L, "H", 0.0, INFINITY, 0),
    SPEC(Ke, "V.s/rad", 0.0, INFINITY, 0),
    SPEC(KT, "N.m/A", 0.0, INFINITY, 0),
    SPEC(c_m, "N.m.s/rad", 0.0, INFINITY, 1),
    SPEC(J_m, "kg.m2", 0.0, INFINITY, 0),
    TSPEC(gear_ratios, "1"),
    SPEC(final_drive, "1", 0.0, INFINITY, 0),
    SPEC(omega_c, "rad/s", 0.0, INFINITY, 0),
    SPEC(omega_s, "rad/s", 0.0, INFINITY, 0),
    SPEC(zeta, "1", 0.0, 10.0, 0),
    SPEC(max_omega_c_h, "1", 0.0, 2.0, 0),
    SPEC(t_release, "s", 0.0, INFINITY, 0),
    SPEC(t_speed, "s", 0.0, INFINITY, 0),
    SPEC(t_reinstate, "s", 0.0, INFINITY, 0),
    SPEC(sleeve_force_command, "N", 0.0, INFINITY, 0),
    SPEC(wheel_filter_time_constant, "s", 0.0, INFINITY, 1),
    SPEC(release_torque_tolerance, "N.m", 0.0, INFINITY, 0),
    SPEC(sleeve_neutral_position, "m", 0.0, INFINITY, 1),
    SPEC(sync_slip_tolerance, "rad/s", 0.0, INFINITY, 0),
    SPEC(sleeve_engaged_position, "m", 0.0, INFINITY, 0),
    SPEC(release_timeout_margin, "s", 0.0, INFINITY, 0),
    SPEC(disengage_timeout, "s", 0.0, INFINITY, 0),
    SPEC(speed_sync_timeout_margin, "s", 0.0, INFINITY, 0),
    SPEC(engage_timeout, "s", 0.0, INFINITY, 0),
    SPEC(reinstate_timeout_margin, "s", 0.0, INFINITY, 0),
    SPEC(max_motor_speed, "rad/s", 0.0, INFINITY, 0),
    {"auto_shift", BOOLEAN, offsetof(CamtControllerParams, auto_shift), 0, "", 0.0, 0.0, 0},
    TSPEC(upshift_wheel_speeds, "rad/s"),
    TSPEC(downshift_wheel_speeds, "rad/s"),
    SPEC(anti_jerk_gain, "N.m.s/rad", 0.0, INFINITY, 1),
    {"disengage_damping", BOOLEAN, offsetof(CamtControllerParams, disengage_damping), 0, "", 0.0,
     0.0, 0},
    SPEC(disengage_hold_time, "s", 0.0, INFINITY, 1),
    SPEC(overspeed_gain, "N.m.s/rad", 0.0, INFINITY, 1),
    SPEC(overspeed_margin, "rad/s", 0.0, INFINITY, 1),
    SPEC(disengage_torque, "N.m", 0.0, INFINITY, 1),
    SPEC(block_detect_time, "s", 0.0, INFINITY, 1),
    SPEC(block_torque, "N.m", 0.0, INFINITY, 1),
    SPEC(block_free_torque, "N.m", 0.0, INFINITY, 0),
    SPEC(block_free_time, "s", 0.0, INFINITY, 0),
    SPEC(block_max_tries, "1", 0.0, INFINITY, 0),
    SPEC(engage_slip, "rad/s", 0.0, INFINITY, 1),
    SPEC(engage_slip_position, "m", 0.0, INFINITY, 0),
};
#define N_PARAMS ((int)(sizeof PARAMS / sizeof PARAMS[0]))

static CamtStatus check_number(const ParamSpec *f, const char *label, double value,
                               char *message) {
    if (!isfinite(value) || value < f->minimum || (value == f->minimum && !f->min_inclusive) ||
        value > f->maximum) {
        char v[NUM], lo[NUM], hi[NUM];
        return fail(message,
                    "controller parameter %s = %s %s is out of range: allowed %c%s, %s%c",
                    label, py_repr(v, value), f->unit, f->min_inclusive ? '[' : '(',
                    py_g(lo, f->minimum, 6), py_g(hi, f->maximum, 6),
                    isfinite(f->maximum) ? ']' : ')');
    }
    return CAMT_OK;
}

static CamtStatus check_schedule(const CamtControllerParams *p, char *message) {
    int n = p->n_gear_ratios - 1;
    static const char *const names[2] = {"upshift_wheel_speeds", "downshift_wheel_speeds"};
    char text[CAMT_MESSAGE_SIZE / 2];
    const double *const values[2] = {p->upshift_wheel_speeds, p->downshift_wheel_speeds};
    const int lengths[2] = {p->n_upshift_wheel_speeds, p->n_downshift_wheel_speeds};
    for (int j = 0; j < 2; ++j) {
        const double *v = values[j];
        int len = lengths[j];
        if (len != n)
            return fail(message,
                        "controller parameter '%s' = %s must have n_gears - 1 = %d entries "
                        "when auto_shift is on",
                        names[j], py_tuple(text, sizeof text, v, len), n);
        for (int k = 1; k < len; ++k)
            if (v[k] <= v[k - 1])
                return fail(message, "controller parameter '%s' = %s must be strictly increasing",
                            names[j], py_tuple(text, sizeof text, v, len));
    }
    for (int k = 0; k < n; ++k) {
        double u = p->upshift_wheel_speeds[k], d = p->downshift_wheel_speeds[k];
        if (!(d < u)) {
            char a[NUM], b[NUM];
            return fail(message,
                        "automatic schedule needs hysteresis: 'downshift_wheel_speeds'[%d] = %s "
                        "must be below 'upshift_wheel_speeds'[%d] = %s rad/s (gears %d <-> %d)",
                        k, py_repr(a, d), k, py_repr(b, u), k + 1, k + 2);
        }
    }
    return CAMT_OK;
}

CamtStatus camt_controller_check_params(const CamtControllerParams *p, char *message) {
    char label[128];
    for (int k = 0; k < N_PARAMS; ++k) {
        const ParamSpec *f = &PARAMS[k];
        const char *base = (const char *)p + f->offset;
        if (f->kind == BOOLEAN) {
            int value = *(const int *)base;
            if (value != 0 && value != 1)
                return fail(message,
                            "controller parameter '%s' must be true or false, got %d", f->name,
                            value);
        } else if (f->kind == SCALAR) {
            snprintf(label, sizeof label, "'%s'", f->name);
            if (check_number(f, label, *(const double *)base, message)) return CAMT_BAD_INPUT;
        } else {
            int n = *(const int *)((const char *)p + f->n_offset);
            if (n < 1 || n > CAMT_MAX_TUPLE)
                return fail(message,
                            "controller parameter '%s' must be a non-empty sequence of positive "
                            "numbers in %s with at most %d entries, got %d entries",
                            f->name, f->unit, CAMT_MAX_TUPLE, n);
            const double *v = (const double *)base;
            for (int j = 0; j < n; ++j) {
                snprintf(label, sizeof label, "'%s'[%d]", f->name, j);
                if (check_number(f, label, v[j], message)) return CAMT_BAD_INPUT;
            }
        }
    }
    char text[CAMT_MESSAGE_SIZE / 2], a[NUM], b[NUM];
    for (int k = 1; k < p->n_gear_ratios; ++k)
        if (p->gear_ratios[k] >= p->gear_ratios[k - 1])
            return fail(message,
                        "controller parameter 'gear_ratios' = %s must be strictly decreasing "
                        "(gear 1 lowest)",
                        py_tuple(text, sizeof text, p->gear_ratios, p->n_gear_ratios));
    if (!(p->omega_s < p->omega_c))
        return fail(message,
                    "controller parameter 'omega_s' = %s rad/s must be below 'omega_c' = %s "
                    "rad/s: the speed loop is cascaded on the current loop (a separation of >= "
                    "10x is recommended)",
                    py_repr(a, p->omega_s), py_repr(b, p->omega_c));
    if (p->sleeve_neutral_position >= p->sleeve_engaged_position)
        return fail(message,
                    "controller parameter 'sleeve_neutral_position' = %s m must be below "
                    "'sleeve_engaged_position' = %s m",
                    py_repr(a, p->sleeve_neutral_position), py_repr(b, p->sleeve_engaged_position));
    if (p->auto_shift) return check_schedule(p, message);
    return CAMT_OK;
}

int camt_controller_sample_rate_exceeded(const CamtControllerParams *p, double h,
                                         char *message) {
    double wch = p->omega_c * h;
    if (!(wch > p->max_omega_c_h)) return 0;
    char a[NUM], b[NUM], c[NUM], d[NUM], e[NUM];
    snprintf(message, CAMT_MESSAGE_SIZE,
             "controller stepped with h = %s s: omega_c*h = %s exceeds max_omega_c_h = %s "
             "(omega_c = %s rad/s); the discrete current loop with one sample of delay loses its "
             "damping and goes unstable near omega_c*h = 1. Use h <= %s s.",
             py_repr(a, h), py_g(b, wch, 3), py_g(c, p->max_omega_c_h, 6), py_g(d, p->omega_c, 6),
             py_g(e, p->max_omega_c_h / p->omega_c, 3));
    return 1;
}

/* ------------------------------------------------------------------ the model */
size_t camt_controller_sizeof(void) { return sizeof(CamtController); }
size_t camt_controller_state_sizeof(void) { return sizeof(CamtControllerState); }
size_t camt_controller_params_sizeof(void) { return sizeof(CamtControllerParams); }

static void init_state(CamtControllerState *s) {
    double h = s->h, alpha = s->alpha; /* the sample period survives a reset */
    double outputs[CAMT_CONTROLLER_N_OUTPUTS];
    memcpy(outputs, s->outputs, sizeof outputs);
    memset(s, 0, sizeof *s);
    memcpy(s->outputs, outputs, sizeof outputs);
    s->h = h;
    s->alpha = alpha;
    s->stage = CAMT_STAGE_DRIVING;
    s->t_min = -INFINITY;
    s->t_last = NAN;
    s->last_shift_duration = NAN;
}

static void build_caches(CamtController *m) {
    const CamtControllerParams *p = &m->p;
    m->n_gears = p->n_gear_ratios;
    for (int k = 0; k < CAMT_MAX_TUPLE; ++k)
        m->ratios[k] = k < m->n_gears ? p->gear_ratios[k] * p->final_drive : 0.0;
    m->T_max = p->KT * p->I_max;
    camt_current_loop_gains(p, &m->current_gains);
    camt_speed_loop_gains(p, &m->speed_gains);
}

CamtStatus camt_controller_init(CamtController *m, const CamtControllerParams *p) {
    memset(m, 0, sizeof *m);
    if (camt_controller_check_params(p, m->message)) return CAMT_BAD_INPUT;
    m->p = *p;
    build_caches(m);
    m->s.h = NAN;
    m->s.alpha = 1.0;
    init_state(&m->s);
    return CAMT_OK;
}

static void add_event(CamtController *m, double t, int from, int to, const char *format, ...) {
    if (m->n_events >= CAMT_CONTROLLER_MAX_EVENTS) return;
    CamtControllerEvent *e = &m->events[m->n_events++];
    e->time = t;
    e->from_stage = from;
    e->to_stage = to;
    va_list args;
    va_start(args, format);
    vsnprintf(e->reason, sizeof e->reason, format, args);
    va_end(args);
}

void camt_controller_reset(CamtController *m) {
    double t = m->s.t_last;
    int stage = m->s.stage;
    init_state(&m->s);
    m->n_events = 0;
    m->sample_rate_warning = 0;
    add_event(m, t, stage, CAMT_STAGE_DRIVING, "reset");
}

void camt_controller_save(const CamtController *m, CamtControllerState *out) { *out = m->s; }

CamtStatus camt_controller_restore(CamtController *m, const CamtControllerState *s) {
    int n = m->n_gears;
    if (s->started != 0 && s->started != 1)
        return fail(m->message, "'started' = %d is not 0 or 1", s->started);
    if (s->stage < CAMT_STAGE_FAULT || s->stage > CAMT_STAGE_REINSTATE)
        return fail(m->message, "stage code %d is not one of -1..5", s->stage);
    const int gears[3] = {s->gear_from, s->target, s->queued};
    const char *const names[3] = {"gear_from", "target", "queued"};
    for (int k = 0; k < 3; ++k)
        if (gears[k] < 0 || gears[k] > n)
            return fail(m->message, "'%s' = %d is not a gear 0..%d", names[k], gears[k], n);
    if (abs(s->current.saturation) > 1 || abs(s->speed.saturation) > 1)
        return fail(m->message, "a loop saturation flag is not -1, 0 or 1");
    if (memchr(s->fault_reason, '\0', sizeof s->fault_reason) == NULL)
        return fail(m->message, "the fault reason is not a NUL-terminated text");
    if (!(s->alpha >= 0.0 && s->alpha <= 1.0))
        return fail(m->message, "the wheel filter gain is not in [0, 1]");
    m->s = *s;
    memcpy(m->outputs, s->outputs, sizeof m->outputs);
    build_caches(m);
    m->n_events = 0;
    m->sample_rate_warning = 0;
    return CAMT_OK;
}

/* ------------------------------------------------------------------ input checks */
static int is_integer(double x) { return isfinite(x) && x == floor(x); }

/* The checks of a step in the order the Python implementation made them, item by item:
 * item 0 is t, item 1 is h (and the time order), items 2 .. 9 are the inputs in port order.
 * Only the first n_items items are checked (the binding asks for the items before one whose
 * Python type is wrong, so that a multi-fault call names the same fault as before). */
static CamtStatus check_items(CamtController *m, int with_time, double t, double h,
                              const double *in, int n_items) {
    char a[NUM], b[NUM], c[NUM], d[NUM];
    if (with_time) {
        if (n_items < 1) return CAMT_OK;
        if (!isfinite(t)) return fail(m->message, "input 't' = %s s is not finite", py_repr(a, t));
        if (n_items < 2) return CAMT_OK;
        if (!isfinite(h)) return fail(m->message, "input 'h' = %s s is not finite", py_repr(a, h));
        if (!(h > 0.0)) return fail(m->message, "step size h = %s s must be > 0", py_repr(a, h));
        if (t < m->s.t_min)
            return fail(m->message,
                        "t = %s s is before the end of the previous step (t = %s s + h = %s s = "
                        "%s s): time must not go backwards",
                        py_repr(a, t), py_repr(b, m->s.t_last), py_repr(c, m->s.h),
                        py_repr(d, m->s.t_last + m->s.h));
    }
    int n = n_items - 2;
    for (int k = 0; k < CAMT_CONTROLLER_N_INPUTS && k < n; ++k) {
        double x = in[k];
        if (k == CAMT_CONTROLLER_IN_ENGAGED_GEAR) {
            if (!is_integer(x))
                return fail(m->message, "input 'engaged_gear' must be an integer, got %s",
                            py_repr(a, x));
            if (!(x >= 0.0 && x <= m->n_gears))
                return fail(m->message,
                            "input 'engaged_gear' = %s is out of range: allowed 0 (none) .. %d",
                            py_int(a, x), m->n_gears);
        } else if (k == CAMT_CONTROLLER_IN_GEAR_REQUEST) {
            if (!is_integer(x))
                return fail(m->message, "input 'gear_request' must be an integer, got %s",
                            py_repr(a, x));
        } else if (!isfinite(x)) {
            return fail(m->message, "input '%s' = %s %s is not finite",
                        camt_controller_input_names[k], py_repr(a, x), INPUT_UNITS[k]);
        }
    }
    return CAMT_OK;
}

CamtStatus camt_controller_check_step(CamtController *m, double t, double h,
                                      const double inputs[CAMT_CONTROLLER_N_INPUTS],
                                      int n_items) {
    return check_items(m, 1, t, h, inputs, n_items);
}

CamtStatus camt_controller_initial_outputs(CamtController *m,
                                           const double inputs[CAMT_CONTROLLER_N_INPUTS]) {
    if (check_items(m, 0, 0.0, 0.0, inputs, 2 + CAMT_CONTROLLER_N_INPUTS)) return CAMT_BAD_INPUT;
    const CamtControllerParams *p = &m->p;
    double w1 = inputs[CAMT_CONTROLLER_IN_MOTOR_SPEED];
    double i_m = inputs[CAMT_CONTROLLER_IN_MOTOR_CURRENT];
    double v = p->Ke * w1 + p->R * i_m;
    if (!(v < p->V_dc)) v = p->V_dc; /* max(-V_dc, min(V_dc, v)) */
    if (!(v > -p->V_dc)) v = -p->V_dc;
    double *o = m->outputs;
    o[CAMT_CONTROLLER_OUT_MOTOR_VOLTAGE] = v;
    o[CAMT_CONTROLLER_OUT_GEAR_SELECT] = inputs[CAMT_CONTROLLER_IN_ENGAGED_GEAR] + 0.0;
    o[CAMT_CONTROLLER_OUT_SLEEVE_FORCE] = 0.0;
    o[CAMT_CONTROLLER_OUT_SHIFT_STAGE] = CAMT_STAGE_DRIVING;
    o[CAMT_CONTROLLER_OUT_TORQUE_REFERENCE] = p->KT * i_m;
    o[CAMT_CONTROLLER_OUT_SPEED_REFERENCE] = w1;
    memcpy(m->s.outputs, o, sizeof m->s.outputs);
    return CAMT_OK;
}

/* ------------------------------------------------------------------ the stage machine */
static int enter(CamtController *m, double t, int stage, const char *reason) {
    add_event(m, t, m->s.stage, stage, "%s", reason);
    m->s.stage = stage;
    m->s.t0 = t;
    return stage;
}

/* The fault reason is written into s at the end of a successful step (a rolled-back step
 * must leave it as it was, and the rollback copies only the part of s before it). */
static int fault(CamtController *m, double t, const char *format, ...) {
    char reason[CAMT_CONTROLLER_REASON_SIZE - 32]; /* room for the stage name */
    va_list args;
    va_start(args, format);
    vsnprintf(reason, sizeof reason, format, args);
    va_end(args);
    m->s.queued = 0;
    snprintf(m->new_fault_reason, sizeof m->new_fault_reason, "%s: %s", STAGE_NAME(m->s.stage),
             reason);
    m->fault_pending = 1;
    return enter(m, t, CAMT_STAGE_FAULT, m->new_fault_reason);
}

#define LOG(m, t, ...) add_event(m, t, (m)->s.stage, (m)->s.stage, __VA_ARGS__)

/* The request rules (shift_controller.py docstring) for a new gear_request value. */
static void request(CamtController *m, double t, double gear, int engaged) {
    CamtControllerState *s = &m->s;
    int n = m->n_gears;
    if (!(gear >= 1.0 && gear <= n)) {
        char g[NUM];
        LOG(m, t, "request for gear %s rejected: no such gear (1..%d)", py_int(g, gear), n);
        return;
    }
    int g = (int)gear;
    if (s->stage == CAMT_STAGE_FAULT) {
        LOG(m, t, "request for gear %d rejected: in fault, reset() first", g);
    } else if (s->stage == CAMT_STAGE_DRIVING) {
        if (g == engaged)
            LOG(m, t, "request for gear %d ignored: already engaged", g);
        else
            s->queued = g; /* started by drive_requests in this same sample */
    } else if (g == s->target) {
        char cancelled[80] = "";
        if (s->queued)
            snprintf(cancelled, sizeof cancelled, "; queued request for gear %d cancelled",
                     s->queued);
        s->queued = 0;
        LOG(m, t, "request for gear %d: the running shift targets it%s", g, cancelled);
    } else {
        char replaced[40] = "";
        if (s->queued) snprintf(replaced, sizeof replaced, " (replaces gear %d)", s->queued);
        s->queued = g;
        LOG(m, t, "request for gear %d queued%s until the shift to gear %d completes", g, replaced,
            s->target);
    }
}

static int enter_speed_sync(CamtController *m, double t, double w1, double wf,
                            const char *reason) {
    CamtControllerState *s = &m->s;
    /* Δω0 makes the reference start at the measured motor speed (eq 18 corrected); ψ'(0) = 0,
     * so the first reference rate is 0 and the loop starts bumplessly. */
    s->dw0 = w1 - s->i_T * wf;
    camt_speed_loop_start(&m->speed_gains, &s->speed, s->T_prev, s->i_T * wf + s->dw0, 0.0, w1);
    return enter(m, t, CAMT_STAGE_SPEED_SYNC, reason);
}

/* While driving: start the queued shift, or ask the automatic schedule. */
static int drive_requests(CamtController *m, double t, int engaged, double wf, double w1) {
    CamtControllerState *s = &m->s;
    const CamtControllerParams *p = &m->p;
    char a[NUM], b[NUM], reason[CAMT_CONTROLLER_REASON_SIZE];
    int gear = s->queued;
    s->queued = 0;
    if (!gear) {
        gear = camt_scheduled_gear(engaged, wf, p->n_upshift_wheel_speeds, p->upshift_wheel_speeds,
                                   p->n_downshift_wheel_speeds, p->downshift_wheel_speeds);
        if (!gear || m->ratios[gear - 1] * wf > p->max_motor_speed) return CAMT_STAGE_DRIVING;
        LOG(m, t, "automatic schedule requests gear %d at wheel speed %s rad/s", gear,
            py_g(a, wf, 4));
    }
    if (gear == engaged) {
        LOG(m, t, "request for gear %d ignored: already engaged", gear);
        return CAMT_STAGE_DRIVING;
    }
    double i_T = m->ratios[gear - 1];
    if (i_T * wf > p->max_motor_speed) {
        LOG(m, t,
            "request for gear %d rejected: synchronous motor speed %s rad/s exceeds "
            "max_motor_speed = %s rad/s",
            gear, py_g(a, i_T * wf, 4), py_g(b, p->max_motor_speed, 6));
        return CAMT_STAGE_DRIVING;
    }
    s->gear_from = engaged;
    s->target = gear;
    s->i_T = i_T;
    s->shift_t0 = t;
    if (engaged == 0) {
        snprintf(reason, sizeof reason, "shift 0->%d from neutral", gear);
        return enter_speed_sync(m, t, w1, wf, reason);
    }
    s->T0 = s->T_prev;
    snprintf(reason, sizeof reason, "shift %d->%d started", engaged, gear);
    return enter(m, t, CAMT_STAGE_RELEASE, reason);
}

/* The estimated dog torque λ̂ = KT·I − c_m ω1 − J_m ω1' [N·m]: what the motor side's own
 * torque balance leaves for the dog (in gear) or for a chamfer turning it (at the teeth),
 * with ω1' = (ω1 − w_before)/dt: over the last sample, or its mean over a longer wait. */
static double dog_torque_estimate(const CamtControllerParams *p, double w1, double i_m,
                                  double w_before, double dt) {
    return p->KT * i_m - p->c_m * w1 - p->J_m * (w1 - w_before) / dt;
}

/* The anti-jerk damping torque (PHYSICS.md §8) in gear eg: −K·(ω1 − i_g·ω_wheel) [N·m], a
 * damper across the shuffle mode (ω1 − i_g·ω_wheel is the twist rate of the shafts between
 * motor and wheels referred to the motor); zero in neutral and when off. */
static double anti_jerk_torque(const CamtController *m, int eg, double w1, double ww) {
    if (eg == 0 || m->p.anti_jerk_gain <= 0.0) return 0.0;
    return -m->p.anti_jerk_gain * (w1 - m->ratios[eg - 1] * ww);
}

/* The engagement slip s* [rad/s]: engage_slip signed as the torque demand (the backlash
 * then closes on the flank that carries the reinstated torque); 0 when off. */
static double engage_slip_target(const CamtControllerParams *p, double Td) {
    return (Td < 0.0 ? -1.0 : 1.0) * p->engage_slip;
}

/* Stage 3's exit window: |slip − s*| below this. Without a slip target the tolerance; with
 * one at most s*, so that the window (0, 2 s*) has the chosen sign. */
static double sync_window(const CamtControllerParams *p) {
    return p->engage_slip > 0.0 && p->engage_slip < p->sync_slip_tolerance
               ? p->engage_slip
               : p->sync_slip_tolerance;
}

/* Exit condition, gear check and timeout of the current shift stage. */
static int advance(CamtController *m, double t, int eg, double xs, double w1, double i_m,
                   double wf, double Td) {
    CamtControllerState *s = &m->s;
    const CamtControllerParams *p = &m->p;
    char a[NUM], b[NUM], c[NUM], d_[NUM], reason[CAMT_CONTROLLER_REASON_SIZE];
    int stage = s->stage;
    double elapsed = t - s->t0;
    double KT = p->KT;
    switch (stage) {
    case CAMT_STAGE_RELEASE:
        if (eg != s->gear_from)
            return fault(m, t, "gear %d lost (engaged_gear = %d)", s->gear_from, eg);
        if (elapsed / p->t_release >= 1.0 && fabs(KT * i_m) <= p->release_torque_tolerance) {
            s->pulling = 0;
            return enter(m, t, CAMT_STAGE_DISENGAGE, "torque released");
        }
        if (elapsed > p->t_release + p->release_timeout_margin)
            return fault(m, t,
                         "timeout after %s s: motor torque KT*I = %s N.m did not fall below %s "
                         "N.m",
                         py_g(a, elapsed, 4), py_g(b, KT * i_m, 4),
                         py_g(c, p->release_torque_tolerance, 6));
        break;
    case CAMT_STAGE_DISENGAGE:
        if (eg == 0 && xs <= p->sleeve_neutral_position)
            return enter_speed_sync(m, t, w1, wf, "sleeve in neutral");
        if (elapsed > p->disengage_timeout)
            return fault(m, t,
                         "timeout after %s s: sleeve did not reach neutral (engaged_gear = %d, "
                         "sleeve_position = %s m)",
                         py_g(a, elapsed, 4), eg, py_g(b, xs, 4));
        break;
    case CAMT_STAGE_SPEED_SYNC: {
        double slip = w1 - s->i_T * wf;
        if (eg != 0) return fault(m, t, "gear %d engaged during speed sync", eg);
        if (elapsed / p->t_speed >= 1.0 &&
            fabs(slip - engage_slip_target(p, Td)) < sync_window(p)) {
            snprintf(reason, sizeof reason, "speeds synchronized (slip %s rad/s)",
                     py_g(a, slip, 3));
            s->block_position = xs;
            s->block_since = t;
            s->block_speed = w1;
            s->free_until = -INFINITY;
            s->block_tries = 0;
            return enter(m, t, CAMT_STAGE_ENGAGE, reason);
        }
        if (elapsed > p->t_speed + p->speed_sync_timeout_margin)
        {
            char of[NUM + 16] = ""; /* the slip target, when there is one */
            if (p->engage_slip > 0.0)
                snprintf(of, sizeof of, " of %s rad/s", py_g(d_, engage_slip_target(p, Td), 6));
            return fault(m, t, "timeout after %s s: slip %s rad/s not within %s rad/s%s",
                         py_g(a, elapsed, 4), py_g(b, slip, 4), py_g(c, sync_window(p), 6), of);
        }
        break;
    }
    case CAMT_STAGE_ENGAGE: {
        int target = s->target;
        if (eg == target && xs >= p->sleeve_engaged_position) {
            snprintf(reason, sizeof reason, "gear %d engaged", target);
            return enter(m, t, CAMT_STAGE_REINSTATE, reason);
        }
        if (eg != 0 && eg != target)
            return fault(m, t, "wrong gear %d engaged (target %d)", eg, target);
        /* blocked engagement (tooth-on-tooth, PHYSICS.md §7): synchronized, yet the sleeve has
         * not advanced for block_detect_time while nothing turned the motor side: a torque
         * pulse turns it a little (the next pulse the other way); a fault after
         * block_max_tries pulses. A sleeve waiting on a chamfer is not blocked: the chamfer
         * turns the motor side (F r_t,e/(i1 tan γ), 7 N·m at 500 N in gear 2) and indexes
         * it within ~50 ms, and a pulse then would fight it. What turned the motor side is
         * the mean of λ̂ over the wait, KT·I − c_m ω1 − J_m Δω1/Δt (the instantaneous λ̂
         * carries the ±5 N·m of the K1 mode the cone lock rang) */
        if (p->block_detect_time > 0.0 && eg == 0) {
            double slip = w1 - s->i_T * wf;
            if (isnan(s->block_speed) && t >= s->free_until) { /* a pulse ended: wait anew */
                s->block_since = t;
                s->block_speed = w1;
            }
            double waited = t - s->block_since;
            int turned =
                waited > 0.0 &&
                fabs(dog_torque_estimate(p, w1, i_m, s->block_speed, waited)) >= p->block_torque;
            if (fabs(xs - s->block_position) > 1e-5 ||
                (turned && waited >= p->block_detect_time && t >= s->free_until)) {
                s->block_position = xs;
                s->block_since = t;
                s->block_speed = w1;
            } else if (t >= s->free_until && waited >= p->block_detect_time &&
                       fabs(slip) < p->sync_slip_tolerance) {
                if (s->block_tries >= (int)p->block_max_tries)
                    return fault(m, t,
                                 "engagement blocked: the sleeve did not advance after %d "
                                 "freeing pulses (sleeve_position = %s m)",
                                 s->block_tries, py_g(b, xs, 4));
                s->block_tries++;
                s->free_until = t + p->block_free_time;
                s->block_since = s->free_until;
                s->block_speed = NAN;
                LOG(m, t, "engagement blocked at sleeve_position = %s m: freeing pulse %d",
                    py_g(a, xs, 4), s->block_tries);
            }
        }
        if (elapsed > p->engage_timeout)
            return fault(m, t,
                         "timeout after %s s: gear %d not engaged (engaged_gear = %d, "
                         "sleeve_position = %s m)",
                         py_g(a, elapsed, 4), target, eg, py_g(b, xs, 4));
        break;
    }
    case CAMT_STAGE_REINSTATE:
        if (eg != s->target)
            return fault(m, t, "gear %d lost (engaged_gear = %d)", s->target, eg);
        if (elapsed / p->t_reinstate >= 1.0) {
            s->last_shift_duration = t - s->shift_t0;
            snprintf(reason, sizeof reason, "shift %d->%d complete in %s s", s->gear_from,
                     s->target, py_g(a, s->last_shift_duration, 4));
            return enter(m, t, CAMT_STAGE_DRIVING, reason);
        }
        if (elapsed > p->t_reinstate + p->reinstate_timeout_margin)
            return fault(m, t, "watchdog: stage lasted %s s", py_g(a, elapsed, 4));
        break;
    default:
        break;
    }
    return stage;
}

CamtStatus camt_controller_step(CamtController *m, double t, double h,
                                const double inputs[CAMT_CONTROLLER_N_INPUTS]) {
    if (check_items(m, 1, t, h, inputs, 2 + CAMT_CONTROLLER_N_INPUTS)) return CAMT_BAD_INPUT;
    CamtControllerState *s = &m->s;
    const CamtControllerParams *p = &m->p;
    /* for a rollback: the state up to fault_reason (which only the commit below writes) */
    char before[offsetof(CamtControllerState, fault_reason)];
    memcpy(before, s, sizeof before);
    m->fault_pending = 0;
    double w1 = inputs[CAMT_CONTROLLER_IN_MOTOR_SPEED];
    double i_m = inputs[CAMT_CONTROLLER_IN_MOTOR_CURRENT];
    double ww = inputs[CAMT_CONTROLLER_IN_WHEEL_SPEED];
    int eg = (int)inputs[CAMT_CONTROLLER_IN_ENGAGED_GEAR];
    double xs = inputs[CAMT_CONTROLLER_IN_SLEEVE_POSITION];
    double Td = inputs[CAMT_CONTROLLER_IN_TORQUE_DEMAND];
    double req = inputs[CAMT_CONTROLLER_IN_GEAR_REQUEST];
    m->n_events = 0;
    m->sample_rate_warning = 0;

    if (h != s->h) { /* the h-dependent constants (and the SampleRateWarning) */
        m->sample_rate_warning = camt_controller_sample_rate_exceeded(p, h, m->message);
        double tau = p->wheel_filter_time_constant;
        s->alpha = tau > 0.0 ? 1.0 - exp(-h / tau) : 1.0;
        s->h = h;
    }
    if (!s->started) { /* first sample: no startup transient from a consistent state */
        s->started = 1;
        s->w_f = ww;
        camt_current_loop_start(&m->current_gains, &s->current, i_m);
        s->T_prev = p->KT * i_m;
        s->t0 = t;
    }
    double wf = s->w_f + s->alpha * (ww - s->w_f);
    s->w_f = wf;
    if (req != s->last_request) {
        s->last_request = req;
        if (req != 0.0) request(m, t, req, eg);
    }

    int stage = s->stage;
    if (stage == CAMT_STAGE_DRIVING) {
        if (s->queued || p->auto_shift) stage = drive_requests(m, t, eg, wf, w1);
    } else if (stage != CAMT_STAGE_FAULT) {
        stage = advance(m, t, eg, xs, w1, i_m, wf, Td);
    }

    double wref = w1, tq, F;
    int gsel;
    switch (stage) {
    case CAMT_STAGE_DRIVING:
        tq = eg ? Td : 0.0; /* in neutral a torque demand would only race the motor */
        gsel = eg;
        F = 0.0;
        break;
    case CAMT_STAGE_SPEED_SYNC: {
        /* the profile from the measured speed (Δω0) to the synchronous speed plus s* */
        double rate, target = engage_slip_target(p, Td);
        wref = camt_speed_reference(t, s->t0, p->t_speed, s->i_T, wf, s->dw0 - target, &rate) +
               target;
        tq = camt_speed_loop_torque(&m->speed_gains, &s->speed, wref, rate, w1);
        gsel = 0;
        F = p->sleeve_force_command;
        break;
    }
    case CAMT_STAGE_RELEASE:
        tq = camt_torque_release(t, s->t0, p->t_release, s->T0);
        gsel = s->gear_from;
        F = 0.0;
        break;
    case CAMT_STAGE_REINSTATE:
        tq = camt_torque_reinstate(t, s->t0, p->t_reinstate, Td);
        gsel = s->target;
        F = p->sleeve_force_command;
        break;
    case CAMT_STAGE_ENGAGE:
        tq = 0.0;
        /* at the teeth, out of gear: hold the engagement slip s* (signed as the demand, so
         * that the backlash closes on the flank that will carry it) with a proportional
         * speed loop; the free motor side needs no integral (PHYSICS.md §7, issue 15) */
        if (p->engage_slip > 0.0 && eg == 0 && xs >= p->engage_slip_position)
            tq = -m->speed_gains.Kp *
                 ((w1 - s->i_T * inputs[CAMT_CONTROLLER_IN_OUTPUT_SPEED]) -
                  engage_slip_target(p, Td));
        if (t < s->free_until) /* a freeing pulse, alternating in sign */
            tq += (s->block_tries % 2 ? 1.0 : -1.0) * p->block_free_torque;
        gsel = s->target;
        F = p->sleeve_force_command;
        break;
    default: /* disengage and fault: no torque, pull the sleeve to neutral */
        tq = 0.0;
        gsel = 0;
        F = p->sleeve_force_command;
        /* stage 2 may hold the gear first: for disengage_hold_time (the anti-jerk damping the
         * release's ringing), and while the estimated dog torque λ̂ = KT·I − c_m ω1 − J_m ω1'
         * is not below disengage_torque (opening under a large λ is a jerk spike, PHYSICS.md
         * §2); once the sleeve moves out it is not held back (disengage_timeout still
         * applies) */
        if (stage == CAMT_STAGE_DISENGAGE && eg != 0 && !s->pulling) {
            double lam = dog_torque_estimate(p, w1, i_m, s->w1_prev, s->h);
            if (t - s->t0 < p->disengage_hold_time ||
                (p->disengage_torque > 0.0 && fabs(lam) >= p->disengage_torque))
                gsel = s->gear_from;
        }
        if (stage == CAMT_STAGE_DISENGAGE) s->pulling = gsel == 0;
        break;
    }
    /* in gear: the in-gear policies act on the torque reference */
    if (eg != 0 && stage != CAMT_STAGE_ENGAGE && stage != CAMT_STAGE_FAULT) {
        /* overspeed protection (driving, release, a stage 2 that still holds the gear,
         * reinstatement): no driving torque that would take ω1 beyond the limit. On the
         * larger of ω1 and the wheels' speed through the gear: while the torque falls the
         * shafts unwind and ω1 lags the wheels (by 6 rad/s in gear 1 at the limit), then
         * swings past them; the motor catches up with them once the gear is released */
        if (p->overspeed_gain > 0.0) {
            double w_rigid = m->ratios[eg - 1] * ww, w = w1 > w_rigid ? w1 : w_rigid;
            double cap = p->overspeed_gain * (p->max_motor_speed - p->overspeed_margin - w);
            if (tq > cap) tq = cap;
        }
        /* anti-jerk (PHYSICS.md §8): a damper across the shuffle mode, zero in steady state;
         * after the limit, so that it also damps the ringing the limit's torque cut starts.
         * Driving and reinstatement. Not in stage 1: the shafts' twist follows the torque
         * with a lag of K·(their compliance, 8e-3 rad/N·m referred to the motor in gear 1),
         * 40 ms at 5 N·m·s/rad, so a damper there holds the dog torque up at the end of the
         * release. In stage 2 only with disengage_damping (default off): undamped, the
         * shafts unwind through λ = 0 a quarter shuffle period after the release and the
         * sleeve leaves there; damped, λ creeps toward 0 and the sleeve waits (README, The
         * controller) */
        int damped = stage == CAMT_STAGE_DRIVING || stage == CAMT_STAGE_REINSTATE ||
                     (stage == CAMT_STAGE_DISENGAGE && p->disengage_damping);
        if (p->anti_jerk_gain > 0.0 && damped)
            tq += anti_jerk_torque(m, eg, w1, ww); /* not −0 + 0 */
    }
    double limit = m->T_max;
    if (tq > limit)
        tq = limit;
    else if (tq < -limit)
        tq = -limit;
    double V = camt_current_loop_voltage(&m->current_gains, &s->current, tq, i_m, w1, h);
    if (stage == CAMT_STAGE_SPEED_SYNC)
        camt_speed_loop_integrate(&m->speed_gains, &s->speed, h, s->current.saturation);

    if (!isfinite(V) || !isfinite(tq) || !isfinite(wref) || !isfinite(s->current.integral) ||
        !isfinite(s->speed.integral)) {
        char a[NUM];
        memcpy(s, before, sizeof before);
        m->n_events = 0;
        m->sample_rate_warning = 0;
        snprintf(m->message, CAMT_MESSAGE_SIZE,
                 "the controller step at t = %s s gave a non-finite command or loop state (the "
                 "inputs are too large): rolled back",
                 py_repr(a, t));
        return CAMT_BAD_STATE;
    }
    if (m->fault_pending) memcpy(s->fault_reason, m->new_fault_reason, sizeof s->fault_reason);
    s->T_prev = tq;
    s->w1_prev = w1;
    s->t_last = t;
    s->t_min = t + h - CAMT_CONTROLLER_TIME_RTOL * (fabs(t) + h);
    double *o = m->outputs;
    o[CAMT_CONTROLLER_OUT_MOTOR_VOLTAGE] = V;
    o[CAMT_CONTROLLER_OUT_GEAR_SELECT] = gsel;
    o[CAMT_CONTROLLER_OUT_SLEEVE_FORCE] = F;
    o[CAMT_CONTROLLER_OUT_SHIFT_STAGE] = stage;
    o[CAMT_CONTROLLER_OUT_TORQUE_REFERENCE] = tq;
    o[CAMT_CONTROLLER_OUT_SPEED_REFERENCE] = wref;
    memcpy(s->outputs, o, sizeof s->outputs);
    return CAMT_OK;
}

/* ------------------------------------------------------------------ for the binding */
CamtControllerState *camt_controller_state(CamtController *m) { return &m->s; }
double *camt_controller_outputs(CamtController *m) { return m->outputs; }
CamtControllerEvent *camt_controller_events(CamtController *m) { return m->events; }
int camt_controller_n_events(const CamtController *m) { return m->n_events; }
const char *camt_controller_message(const CamtController *m) { return m->message; }

double *camt_controller_io(CamtController *m) { return m->io; }

int camt_controller_step_io(CamtController *m) {
    double *io = m->io;
    CamtStatus status = camt_controller_step(m, io[0], io[1], io + 2);
    if (status != CAMT_OK) return (int)status;
    double *out = io + CAMT_CONTROLLER_IO_OUTPUTS;
    for (int k = 0; k < CAMT_CONTROLLER_N_OUTPUTS; ++k) {
        if (k == CAMT_CONTROLLER_OUT_GEAR_SELECT || k == CAMT_CONTROLLER_OUT_SHIFT_STAGE) {
            int64_t value = (int64_t)m->outputs[k];
            memcpy(&out[k], &value, sizeof value);
        } else {
            out[k] = m->outputs[k];
        }
    }
    return (m->sample_rate_warning ? 8 : 0) + 16 * m->n_events;
}

const char *camt_controller_input_name(int k) {
    return k >= 0 && k < CAMT_CONTROLLER_N_INPUTS ? camt_controller_input_names[k] : NULL;
}

const char *camt_controller_output_name(int k) {
    return k >= 0 && k < CAMT_CONTROLLER_N_OUTPUTS ? camt_controller_output_names[k] : NULL;
}

#define OFF(member) offsetof(CamtControllerState, member)
size_t camt_controller_state_offset(int k) {
    static const size_t offsets[] = {
        OFF(started),  OFF(stage),        OFF(t_min),        OFF(t_last),
        OFF(h),        OFF(alpha),        OFF(t0),           OFF(shift_t0),
        OFF(w_f),      OFF(T_prev),       OFF(T0),           OFF(i_T),
        OFF(dw0),      OFF(last_request), OFF(last_shift_duration), OFF(gear_from),
        OFF(target),   OFF(queued),       OFF(block_position), OFF(block_since),
        OFF(free_until), OFF(w1_prev),    OFF(block_speed), OFF(block_tries), OFF(pulling),
        OFF(current),   OFF(speed),
        OFF(fault_reason), OFF(outputs)};
    return k >= 0 && k < (int)(sizeof offsets / sizeof offsets[0]) ? offsets[k] : 0;
}
