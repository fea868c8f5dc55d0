/* The plant's step: sub-steps between located events (plant/plant.py), the sleeve servos
 * and regimes (plant/synchronizer.py), validation with the Python implementation's
 * messages. Follows the Python code statement by statement so that the traces agree to
 * round-off; the caches (resolution of a quiet step, matrices of the communication step)
 * reuse exactly what a fresh computation would give. */
#include "plant.h"

#include <float.h>
#include <math.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* y with 1 − (1 + y)e^(−y) = 0.95: a critically damped servo covers 95 % of a step in y/ω_n */
#define Y95 4.743864518390813
#define HALF_PI 1.5707963267948966

enum { V_IN = CAMT_PLANT_IN_MOTOR_VOLTAGE, GEAR_IN = CAMT_PLANT_IN_GEAR_SELECT,
       FORCE_IN = CAMT_PLANT_IN_SLEEVE_FORCE, GRADE_IN = CAMT_PLANT_IN_ROAD_GRADE };

/* repr of an integer-valued double as Python prints an int, else as a float */
static void repr_number(double value, char *out, size_t size)
{
    if (isfinite(value) && value == floor(value) && fabs(value) < 9.007199254740992e15)
        snprintf(out, size, "%.0f", value);
    else
        camt_format_double(out, size, value);
}

#define R(name, value) char name[40]; camt_format_double(name, sizeof name, (value))

/* ------------------------------------------------------------------ layout helpers */

size_t camt_plant_sizeof(void) { return sizeof(CamtPlant); }
size_t camt_plant_state_sizeof(void) { return sizeof(CamtPlantState); }

int camt_plant_offsets(size_t *out, int n)
{
    const size_t offsets[] = {offsetof(CamtPlant, s), offsetof(CamtPlant, outputs),
                              offsetof(CamtPlant, n_events), offsetof(CamtPlant, events),
                              offsetof(CamtPlant, message), offsetof(CamtPlant, call),
                              offsetof(CamtPlant, packed_outputs)};
    int k, count = (int)(sizeof offsets / sizeof offsets[0]);
    if (n < count) count = n;
    for (k = 0; k < count; ++k) out[k] = offsets[k];
    return count;
}

/* ------------------------------------------------------------------ parameters */

typedef struct {
    const char *name, *unit;
    size_t offset;
    double minimum, maximum;
    int min_inclusive;
} ParamRange;

#define P_(name, unit, lo, hi, incl) {#name, unit, offsetof(CamtPlantParams, name), lo, hi, incl}
#define OPEN(name, unit) P_(name, unit, 0.0, INFINITY, 0)
#define CLOSED(name, unit) P_(name, unit, 0.0, INFINITY, 1)

/* PlantParameters' fields and metadata, in field order (gear_ratios between C5 and
 * final_drive; a test pins this table to the dataclass). */
static const ParamRange RANGES_A[] = {
    OPEN(V_dc, "V"), OPEN(Ke, "V.s/rad"), OPEN(KT, "N.m/A"), OPEN(I_max, "A"), OPEN(R, "Ohm"),
    OPEN(L, "H"), CLOSED(c_m, "N.m.s/rad"), OPEN(J1, "kg.m2"), OPEN(J2, "kg.m2"),
    OPEN(K1, "N.m/rad"), CLOSED(C1, "N.m.s/rad"), OPEN(Jeq, "kg.m2"), CLOSED(C_T, "N.m.s/rad"),
    OPEN(K2, "N.m/rad"), CLOSED(C2, "N.m.s/rad"), OPEN(K4, "N.m/rad"), CLOSED(C4, "N.m.s/rad"),
    OPEN(J4, "kg.m2"), OPEN(J6, "kg.m2"), OPEN(K3, "N.m/rad"), CLOSED(C3, "N.m.s/rad"),
    OPEN(K5, "N.m/rad"), CLOSED(C5, "N.m.s/rad"),
};
static const ParamRange RANGES_B[] = {
    OPEN(final_drive, "1"), P_(mu_dynamic, "1", 0.0, 1.0, 0), P_(mu_static, "1", 0.0, 1.0, 0),
    OPEN(cone_radius, "m"), P_(cone_angle, "rad", 0.0, HALF_PI, 0), OPEN(free_fly_gap, "m"),
    OPEN(mesh_position, "m"), OPEN(sleeve_travel, "m"), OPEN(t_free_fly, "s"), OPEN(t_hub, "s"),
    OPEN(t_disengage, "s"), OPEN(dog_release_torque, "N.m"), OPEN(lock_slip_tolerance, "rad/s"),
    OPEN(neutral_tolerance, "m"), OPEN(M, "kg"), OPEN(r_t, "m"), CLOSED(C_R, "1"),
    CLOSED(C_D, "1"), CLOSED(A_V, "m2"), CLOSED(rho, "kg/m3"), OPEN(g, "m/s2"),
    OPEN(rolling_speed_scale, "m/s"),
};
/* the force engagement model's (PHYSICS.md §7), after rolling_speed_scale */
static const ParamRange RANGES_C[] = {
    P_(engagement_model, "1", 0.0, 1.0, 1), OPEN(sleeve_mass, "kg"), CLOSED(sleeve_damping, "N.s/m"),
    OPEN(actuator_stiffness, "N/m"), CLOSED(actuator_damping, "N.s/m"), CLOSED(detent_force, "N"),
    OPEN(detent_width, "m"), OPEN(teeth_position, "m"), OPEN(teeth_count, "1"),
    OPEN(teeth_radius, "m"), OPEN(teeth_backlash, "rad"), P_(chamfer_angle, "rad", 0.0, HALF_PI, 0),
    CLOSED(flat_tip_width, "rad"), P_(mu_dog, "1", 0.0, 1.0, 1), P_(back_taper, "rad", 0.0, HALF_PI, 1),
    P_(dog_angle_initial, "rad", 0.0, 6.283185307179586, 1),
};

static CamtStatus check_range(const CamtPlantParams *p, const ParamRange *r, char *message)
{
    double value = *(const double *)((const char *)p + r->offset);
    char allowed[96];
    R(text, value);
    snprintf(allowed, sizeof allowed, "%s%g, %g%s", r->min_inclusive ? "[" : "(", r->minimum,
             r->maximum, isfinite(r->maximum) ? "]" : ")");
    if (!isfinite(value)) {
        snprintf(message, CAMT_MESSAGE_SIZE, "parameter '%s' = %s is not finite (allowed %s)",
                 r->name, text, allowed);
        return CAMT_BAD_INPUT;
    }
    if (value < r->minimum || (value == r->minimum && !r->min_inclusive) || value > r->maximum) {
        snprintf(message, CAMT_MESSAGE_SIZE,
                 "parameter '%s' = %s %s is out of range: allowed %s", r->name, text, r->unit,
                 allowed);
        return CAMT_BAD_INPUT;
    }
    return CAMT_OK;
}

static void repr_list(const double *v, int n, char *out, size_t size)
{
    size_t len = 0;
    int k;
    len += (size_t)snprintf(out, size, "[");
    for (k = 0; k < n && len < size; ++k) {
        R(text, v[k]);
        len += (size_t)snprintf(out + len, size - len, "%s%s", k ? ", " : "", text);
    }
    if (len < size) snprintf(out + len, size - len, "]");
}

CamtStatus camt_plant_check_params(const CamtPlantParams *p, char *message)
{
    size_t k;
    int g;
    char scratch[CAMT_MESSAGE_SIZE];
    if (message == NULL) message = scratch;
    message[0] = '\0';
    for (k = 0; k < sizeof RANGES_A / sizeof RANGES_A[0]; ++k)
        if (check_range(p, &RANGES_A[k], message) != CAMT_OK) return CAMT_BAD_INPUT;
    if (p->n_gear_ratios < 1 || p->n_gear_ratios > CAMT_MAX_GEARS) {
        snprintf(message, CAMT_MESSAGE_SIZE,
                 "parameter 'gear_ratios' must be a non-empty list of positive numbers "
                 "(at most %d), got %d of them", CAMT_MAX_GEARS, p->n_gear_ratios);
        return CAMT_BAD_INPUT;
    }
    for (g = 0; g < p->n_gear_ratios; ++g) {
        double r = p->gear_ratios[g];
        if (!isfinite(r) || !(r > 0.0)) {
            R(text, r);
            snprintf(message, CAMT_MESSAGE_SIZE,
                     "parameter 'gear_ratios'[%d] (gear %d) = %s must be a finite number > 0", g,
                     g + 1, text);
            return CAMT_BAD_INPUT;
        }
    }
    for (g = 1; g < p->n_gear_ratios; ++g) {
        if (p->gear_ratios[g] >= p->gear_ratios[g - 1]) {
            char list[512];
            repr_list(p->gear_ratios, p->n_gear_ratios, list, sizeof list);
            snprintf(message, CAMT_MESSAGE_SIZE,
                     "parameter 'gear_ratios' = %s must be strictly decreasing (gear 1 lowest)",
                     list);
            return CAMT_BAD_INPUT;
        }
    }
    for (k = 0; k < sizeof RANGES_B / sizeof RANGES_B[0]; ++k)
        if (check_range(p, &RANGES_B[k], message) != CAMT_OK) return CAMT_BAD_INPUT;
    for (k = 0; k < sizeof RANGES_C / sizeof RANGES_C[0]; ++k)
        if (check_range(p, &RANGES_C[k], message) != CAMT_OK) return CAMT_BAD_INPUT;
    if (p->allow_ke_kt_mismatch != 0 && p->allow_ke_kt_mismatch != 1) {
        snprintf(message, CAMT_MESSAGE_SIZE,
                 "parameter 'allow_ke_kt_mismatch' must be true or false, got %d",
                 p->allow_ke_kt_mismatch);
        return CAMT_BAD_INPUT;
    }
    /* _check_relations */
    if (!p->allow_ke_kt_mismatch && !(p->Ke == p->KT || fabs(p->Ke - p->KT) <=
                                      1e-12 * fmax(fabs(p->Ke), fabs(p->KT)))) {
        R(ke, p->Ke);
        R(kt, p->KT);
        snprintf(message, CAMT_MESSAGE_SIZE,
                 "parameters 'Ke' = %s V.s/rad and 'KT' = %s N.m/A must be equal in SI units "
                 "(energy conservation of the motor, PHYSICS.md \xc2\xa7" "2); set "
                 "allow_ke_kt_mismatch=True only to study an inconsistent motor", ke, kt);
        return CAMT_BAD_INPUT;
    }
    if (p->mu_static < p->mu_dynamic) {
        R(s, p->mu_static);
        R(d, p->mu_dynamic);
        snprintf(message, CAMT_MESSAGE_SIZE,
                 "parameter 'mu_static' = %s must be >= 'mu_dynamic' = %s (static friction is "
                 "never below sliding friction)", s, d);
        return CAMT_BAD_INPUT;
    }
    if (!(p->free_fly_gap < p->mesh_position && p->mesh_position < p->sleeve_travel)) {
        R(a, p->free_fly_gap);
        R(b, p->mesh_position);
        R(c, p->sleeve_travel);
        snprintf(message, CAMT_MESSAGE_SIZE,
                 "sleeve geometry must satisfy 0 < free_fly_gap < mesh_position < sleeve_travel, "
                 "got free_fly_gap = %s m, mesh_position = %s m, sleeve_travel = %s m", a, b, c);
        return CAMT_BAD_INPUT;
    }
    if (p->engagement_model != 0.0 && p->engagement_model != 1.0) {
        R(a, p->engagement_model);
        snprintf(message, CAMT_MESSAGE_SIZE,
                 "parameter 'engagement_model' = %s must be 0 (kinematic) or 1 (force)", a);
        return CAMT_BAD_INPUT;
    }
    if (p->engagement_model == 1.0) {
        double pitch = 6.283185307179586 / p->teeth_count;
        if (!(p->free_fly_gap < p->teeth_position && p->teeth_position < p->sleeve_travel)) {
            R(a, p->free_fly_gap);
            R(b, p->teeth_position);
            R(c, p->sleeve_travel);
            snprintf(message, CAMT_MESSAGE_SIZE,
                     "sleeve geometry must satisfy free_fly_gap < teeth_position < sleeve_travel, "
                     "got free_fly_gap = %s m, teeth_position = %s m, sleeve_travel = %s m", a, b, c);
            return CAMT_BAD_INPUT;
        }
        if (p->teeth_count != floor(p->teeth_count)) {
            R(a, p->teeth_count);
            snprintf(message, CAMT_MESSAGE_SIZE,
                     "parameter 'teeth_count' = %s must be a whole number", a);
            return CAMT_BAD_INPUT;
        }
        if (!(p->teeth_backlash + p->flat_tip_width < pitch)) {
            R(a, p->teeth_backlash + p->flat_tip_width);
            R(b, pitch);
            snprintf(message, CAMT_MESSAGE_SIZE,
                     "teeth_backlash + flat_tip_width = %s rad must be below the pitch "
                     "2*pi/teeth_count = %s rad", a, b);
            return CAMT_BAD_INPUT;
        }
        if (p->detent_width >= p->free_fly_gap) {
            R(a, p->detent_width);
            R(b, p->free_fly_gap);
            snprintf(message, CAMT_MESSAGE_SIZE,
                     "parameter 'detent_width' = %s m must be below 'free_fly_gap' = %s m", a, b);
            return CAMT_BAD_INPUT;
        }
    }
    if (p->neutral_tolerance >= p->free_fly_gap) {
        R(a, p->neutral_tolerance);
        R(b, p->free_fly_gap);
        snprintf(message, CAMT_MESSAGE_SIZE,
                 "parameter 'neutral_tolerance' = %s m must be below 'free_fly_gap' = %s m", a, b);
        return CAMT_BAD_INPUT;
    }
    return CAMT_OK;
}

CamtStatus camt_plant_consistent_initial_state(const CamtPlantParams *p, int gear,
                                               double vehicle_speed, double motor_torque,
                                               double road_grade, CamtPlantInitial *out,
                                               char *message)
{
    return camt_consistent_initial_state(p, gear, vehicle_speed, !isnan(motor_torque),
                                         isnan(motor_torque) ? 0.0 : motor_torque, road_grade, 0,
                                         0.0, out, message);
}

/* ------------------------------------------------------------------ sleeve (synchronizer.py) */

static double free_fly_frequency(const CamtPlantParams *p)
{
    double fraction = p->free_fly_gap / p->sleeve_travel;
    double y = 5.0;
    int k;
    for (k = 0; k < 100; ++k) {
        double f = 1.0 - (1.0 + y) * exp(-y) - fraction;
        double df = y * exp(-y);
        double y_new = fmax(y - f / df, 0.5 * y);
        if (fabs(y_new - y) < 1e-15 * y) break;
        y = y_new;
    }
    return y / p->t_free_fly;
}

static void servo_advance(const CamtSleeveServo *sv, double x0, double v0, double tau, double *x,
                          double *v)
{
    double w = sv->omega;
    double e0 = x0 - sv->target;
    double c = v0 + w * e0;
    double decay = exp(-w * tau);
    *x = sv->target + (e0 + c * tau) * decay;
    *v = (v0 - w * c * tau) * decay;
}

/* first τ in (0, τ_max] with x(τ) = level (bisection to machine precision); -1: none */
static double servo_crossing(const CamtSleeveServo *sv, double x0, double v0, double level,
                             double tau_max)
{
    double g0 = x0 - level, x1, v1, lo = 0.0, hi = tau_max;
    int k;
    servo_advance(sv, x0, v0, tau_max, &x1, &v1);
    if (g0 == 0.0 || (g0 > 0.0) == (x1 - level > 0.0)) return -1.0;
    for (k = 0; k < 200; ++k) {
        double mid = 0.5 * (lo + hi), xm, vm;
        if (mid == lo || mid == hi) break;
        servo_advance(sv, x0, v0, mid, &xm, &vm);
        if ((xm - level > 0.0) == (g0 > 0.0))
            lo = mid;
        else
            hi = mid;
    }
    return hi;
}

static int coupled(const CamtSleeve *s) { return s->meshed || s->cone_locked; }

static CamtSleeve sleeve_make(double position, double velocity, int side, int locked, int meshed)
{
    CamtSleeve s;
    s.position = position;
    s.velocity = velocity;
    s.side = side;
    s.cone_locked = locked;
    s.meshed = meshed;
    return s;
}

static int sleeve_equal(const CamtSleeve *a, const CamtSleeve *b)
{
    return a->position == b->position && a->velocity == b->velocity && a->side == b->side &&
           !a->cone_locked == !b->cone_locked && !a->meshed == !b->meshed;
}

static int regime_of(const CamtPlant *m, const CamtSleeve *s, int gear, double force,
                     double lam)
{
    if (force <= 0.0) return CAMT_REGIME_FROZEN;
    if (s->side == 0) return CAMT_REGIME_NEUTRAL;
    if (gear == s->side) {
        if (coupled(s)) return CAMT_REGIME_HUB;
        if (s->position >= m->p.free_fly_gap) return CAMT_REGIME_BLOCKED;
        return CAMT_REGIME_FREE_FLY;
    }
    if (s->meshed && fabs(lam) > m->p.dog_release_torque) return CAMT_REGIME_HELD;
    return CAMT_REGIME_RETURN;
}

static CamtSleeve sleeve_select(const CamtPlant *m, CamtSleeve s, int gear)
{
    int at_neutral = s.position <= m->p.neutral_tolerance && !coupled(&s);
    if (s.side != 0 && gear != s.side && at_neutral) s = sleeve_make(s.position, s.velocity, 0, 0, 0);
    if (s.side == 0 && gear != 0) return sleeve_make(s.position, s.velocity, gear, 0, 0);
    if (s.cone_locked && !s.meshed && gear != s.side)
        return sleeve_make(s.position, s.velocity, s.side, 0, 0);
    return s;
}

static const CamtSleeveServo *servo_of(const CamtPlant *m, int regime)
{
    if (regime == CAMT_REGIME_FREE_FLY) return &m->free_fly;
    if (regime == CAMT_REGIME_HUB) return &m->hub;
    if (regime == CAMT_REGIME_RETURN || regime == CAMT_REGIME_NEUTRAL) return &m->ret;
    return NULL;
}

/* (τ, kind) of the first sleeve event within τ_max; returns 0 if none */
static int sleeve_next_event(const CamtPlant *m, const CamtSleeve *s, int regime, double tau_max,
                             double *tau_out, int *kind_out)
{
    const CamtSleeveServo *sv = servo_of(m, regime);
    int kinds[2], n = 0, k, found = 0;
    double levels[2];
    if (sv == NULL) return 0;
    if (regime == CAMT_REGIME_FREE_FLY) {
        kinds[n] = CAMT_EVENT_CONTACT; levels[n++] = m->p.free_fly_gap;
    } else if (regime == CAMT_REGIME_HUB) {
        if (!s->meshed) { kinds[n] = CAMT_EVENT_MESH; levels[n++] = m->p.mesh_position; }
    } else if (regime == CAMT_REGIME_RETURN) {
        if (s->meshed) { kinds[n] = CAMT_EVENT_UNMESH; levels[n++] = m->p.mesh_position; }
        kinds[n] = CAMT_EVENT_NEUTRAL; levels[n++] = m->p.neutral_tolerance;
    } else {
        return 0;
    }
    for (k = 0; k < n; ++k) {
        double tau = servo_crossing(sv, s->position, s->velocity, levels[k], tau_max);
        if (tau >= 0.0 && (!found || tau < *tau_out)) {
            *tau_out = tau;
            *kind_out = kinds[k];
            found = 1;
        }
    }
    return found;
}

static CamtSleeve sleeve_advance(const CamtPlant *m, CamtSleeve s, int regime, double tau)
{
    const CamtSleeveServo *sv = servo_of(m, regime);
    double x, v;
    if (sv == NULL) {
        if (s.velocity != 0.0) s.velocity = 0.0;
        return s;
    }
    if (s.velocity == 0.0 && s.position == sv->target) return s;
    servo_advance(sv, s.position, s.velocity, tau, &x, &v);
    if (fabs(x - sv->target) < 1e-12 * m->p.sleeve_travel && fabs(v) < 1e-9) {
        x = sv->target;
        v = 0.0;
    }
    if (regime == CAMT_REGIME_FREE_FLY && m->p.free_fly_gap < x) x = m->p.free_fly_gap;
    return sleeve_make(x < 0.0 ? 0.0 : x, v, s.side, s.cone_locked, s.meshed);
}

static CamtSleeve sleeve_apply_event(const CamtPlant *m, CamtSleeve s, int kind)
{
    switch (kind) {
    case CAMT_EVENT_CONTACT: return sleeve_make(m->p.free_fly_gap, 0.0, s.side, 0, 0);
    case CAMT_EVENT_MESH: return sleeve_make(m->p.mesh_position, s.velocity, s.side, 0, 1);
    case CAMT_EVENT_UNMESH: return sleeve_make(m->p.mesh_position, s.velocity, s.side, 0, 0);
    default: return sleeve_make(m->p.neutral_tolerance, 0.0, 0, 0, 0); /* neutral */
    }
}

/* ------------------------------------------------------------------ linear algebra */

static double dot(const double *a, const double *b, int n)
{
    double s = 0.0;
    int k;
    for (k = 0; k < n; ++k) s += a[k] * b[k];
    return s;
}

static void matvec(const double *A, const double *z, double *out)
{
    int i;
    for (i = 0; i < CAMT_N_AUG; ++i) out[i] = dot(A + i * CAMT_N_AUG, z, CAMT_N_AUG);
}

/* ------------------------------------------------------------------ modes and caches */

static int mode_index(int closed, int gear) { return (closed ? CAMT_MAX_GEARS + 1 : 0) + gear; }

static const CamtModeModel *model_of(CamtPlant *m, int mode)
{
    if (!m->model_ready[mode]) {
        int closed = mode > CAMT_MAX_GEARS;
        int gear = closed ? mode - (CAMT_MAX_GEARS + 1) : mode;
        camt_mode_model(&m->p, closed, gear, &m->models[mode]);
        m->model_ready[mode] = 1;
    }
    return &m->models[mode];
}

/* Whether a step of size h starting at t may reuse the matrices of the cached step size hc.
 * A master that holds time as integer nanoseconds (libcosim; FMI 3 masters generally)
 * passes h = double(t_{k+1}) − double(t_k), the difference of two rounded time points:
 * h then jitters by up to ulp(t_{k+1}) — at t ≈ 4 s and h = 0.1 ms some 48 000 ulps of h
 * (6.5e-12 relative), a different double nearly every step — and an exact-match cache
 * would recompute the Van Loan step matrices (11 expm of 38 × 38, milliseconds) on every
 * step. Within 2 ulp(|t| + h) + 4 ulp(hc) the two step sizes are the same step up to the
 * representation of time itself; the step then integrates over hc instead of h (an error
 * in the interval of ~1e-15 s, below what the time continuity check already accepts)
 * while the plant's time still advances to t + h. */
static int same_step(double h, double hc, double t)
{
    double big = fabs(t) + h;
    double tol = 2.0 * (nextafter(big, INFINITY) - big) + 4.0 * (nextafter(hc, INFINITY) - hc);
    return hc > 0.0 && fabs(h - hc) <= tol;
}

/* the cached matrices of the communication step h (Discretizer.step); t: the step's start
 * (same_step) */
static const CamtPlantStepCache *step_of(CamtPlant *m, int mode, double h, double t)
{
    enum { n = CAMT_N_AUG, nn = CAMT_N_AUG * CAMT_N_AUG };
    if (m->step_h[mode] != h && !same_step(h, m->step_h[mode], t)) {
        CamtPlantStepCache *c = &m->steps[mode];
        const double *combined = m->scratch.combined;
        int i, j, k, e;
        camt_step_matrices(model_of(m, mode), h, &m->scratch, &m->van_loan);
        memset(c, 0, sizeof *c);
        for (i = 0; i < n; ++i)
            for (j = 0; j < n; ++j) c->phi_t[j * (n + 1) + i] = combined[i * n + j];
        for (e = 0, i = 0; i < n; ++i)
            for (j = i; j < n; ++j, ++e)
                for (k = 0; k < CAMT_N_FLOW_ROWS; ++k) {
                    const double *W = combined + (1 + k) * nn;
                    double v = i == j ? W[i * n + i] : 2.0 * W[i * n + j];
                    c->w[e * CAMT_FLOW_STRIDE + k] = v;
                    if (v != 0.0) c->row_used[i] = c->row_used[j] = 1;
                }
        m->step_h[mode] = h;
    }
    return &m->steps[mode];
}

/* advance_cached's pair_base table lists 19 rows: this fails to compile if that changes */
typedef char camt_pair_base_lists_every_row[CAMT_N_AUG == 19 ? 1 : -1];

/* z(h) = Φz and the flows zᵀW_k z with the cached matrices. Per flow the pairs are summed
 * in the same order as ever, skipping the pairs whose terms are exactly zero (an unused row
 * or z_i = 0: the cone torque in a closed mode, the grade torque on a level road); the
 * twelve flows are independent, so the vectorized loop (CAMT_VECTORIZE) runs them side by
 * side in vector registers. */
CAMT_VECTORIZE static void advance_cached(const CamtPlantStepCache *c, const double *z,
                                          double *z_out, double *flows)
{
    enum { n = CAMT_N_AUG };
    /* pair_base[i]: the index of the pair (i, i) in the upper triangle, row by row */
    static const int pair_base[CAMT_N_AUG] = {
#define B_(i) ((i) * CAMT_N_AUG - (i) * ((i) - 1) / 2)
        B_(0),  B_(1),  B_(2),  B_(3),  B_(4),  B_(5),  B_(6),  B_(7),  B_(8),  B_(9),
        B_(10), B_(11), B_(12), B_(13), B_(14), B_(15), B_(16), B_(17), B_(18)
#undef B_
    };
    double out[n + 1], acc[CAMT_FLOW_STRIDE];
    const double *w;
    int i, j, k, a, b, used[CAMT_N_AUG], n_used = 0;
    for (i = 0; i <= n; ++i) out[i] = 0.0;
    for (j = 0; j < n; ++j) {
        const double *col = c->phi_t + j * (n + 1);
        double zj = z[j];
        for (i = 0; i <= n; ++i) out[i] += col[i] * zj;
    }
    for (i = 0; i < n; ++i) z_out[i] = out[i];
    for (k = 0; k < CAMT_FLOW_STRIDE; ++k) acc[k] = 0.0;
    for (i = 0; i < n; ++i)
        if (z[i] != 0.0 && c->row_used[i]) used[n_used++] = i;
    for (a = 0; a < n_used; ++a) {
        double zi = z[used[a]];
        const double *row = c->w + pair_base[used[a]] * CAMT_FLOW_STRIDE;
        for (b = a; b < n_used; ++b) {
            double pij = zi * z[used[b]];
            w = row + (used[b] - used[a]) * CAMT_FLOW_STRIDE;
            for (k = 0; k < CAMT_FLOW_STRIDE; ++k) acc[k] += w[k] * pij;
        }
    }
    for (k = 0; k < CAMT_N_FLOW_ROWS; ++k) flows[k] = acc[k];
}

static void drop_caches(CamtPlant *m)
{
    m->resolved_valid = 0;
    m->quiet_valid = 0;
}

/* ------------------------------------------------------------------ outputs */

static double vehicle_acceleration(const CamtPlantParams *p, const double *x, double road_torque)
{
    double Tty_L = p->K3 * x[CAMT_PHI3] + p->C3 * (x[CAMT_W5] - x[CAMT_W4]);
    double Tty_R = p->K5 * x[CAMT_PHI5] + p->C5 * (x[CAMT_W7] - x[CAMT_W6]);
    return 0.5 * p->r_t *
           ((-Tty_L - 0.5 * road_torque) / camt_J5(p) + (-Tty_R - 0.5 * road_torque) / camt_J7(p));
}

static double stored_total(const CamtPlantParams *p, const double *x)
{
    double kinetic, elastic, magnetic;
    camt_stored_energy(p, x, &kinetic, &elastic, &magnetic);
    return kinetic + elastic + magnetic;
}

/* the force engagement model's (below) */
static int force_model(const CamtPlantParams *p);
static double sleeve_stored(const CamtPlantParams *p, double x, double v);
static double reduce_angle(double delta, double pitch);
static double pitch_of(const CamtPlantParams *p);

static void make_outputs(CamtPlant *m)
{
    const CamtPlantParams *p = &m->p;
    const double *x = m->s.x;
    const CamtSleeve *sl = &m->s.sleeve;
    const double *flows = m->s.flows;
    double *o = m->outputs;
    double r_t = p->r_t, K1 = p->K1, K2 = p->K2, K3 = p->K3, K4 = p->K4, K5 = p->K5;
    double C1 = p->C1, C2 = p->C2, C3 = p->C3, C4 = p->C4, C5 = p->C5, C_T = p->C_T;
    double J4 = p->J4, J5 = camt_J5(p), J6 = p->J6, J7 = camt_J7(p), Jeq = p->Jeq, J2 = p->J2;
    double grade = m->s.inputs[GRADE_IN];
    double I = x[CAMT_I], w1 = x[CAMT_W1], w2 = x[CAMT_W2], w3 = x[CAMT_W3], w4 = x[CAMT_W4];
    double w5 = x[CAMT_W5], w6 = x[CAMT_W6], w7 = x[CAMT_W7];
    double phi1 = x[CAMT_PHI1], phi2 = x[CAMT_PHI2], phi3 = x[CAMT_PHI3], phi4 = x[CAMT_PHI4];
    double phi5 = x[CAMT_PHI5], theta_v = x[CAMT_THETA_V];
    double v = r_t * 0.5 * (w5 + w7);
    double T_V = m->T_grade + camt_resistance_torque(p, v, grade);
    double Tty_L = K3 * phi3 + C3 * (w5 - w4);
    double Tty_R = K5 * phi5 + C5 * (w7 - w6);
    double Ths_L = K2 * phi2 + C2 * (w4 - w3);
    double Ths_R = K4 * phi4 + C4 * (w6 - w3);
    double dw4 = (Tty_L - Ths_L) / J4;
    double dw6 = (Tty_R - Ths_R) / J6;
    double dw5 = (-Tty_L - 0.5 * T_V) / J5;
    double dw7 = (-Tty_R - 0.5 * T_V) / J7;
    double a = 0.5 * r_t * (dw5 + dw7);
    double dT_V = camt_resistance_torque_slope(p, v, grade) * a;
    double j5 = (-K3 * (w5 - w4) - C3 * (dw5 - dw4) - 0.5 * dT_V) / J5;
    double j7 = (-K5 * (w7 - w6) - C5 * (dw7 - dw6) - 0.5 * dT_V) / J7;
    int side = sl->side;
    double ratio = m->ratios[side];
    double lam = 0.0, stored;
    if (sl->meshed || sl->cone_locked) {
        double T1 = K1 * phi1 + C1 * (w2 - w1);
        double R3 = -C_T * w3 + Ths_L + Ths_R;
        lam = -(Jeq * T1 + ratio * J2 * R3) / (Jeq + ratio * ratio * J2);
    }
    stored = 0.5 * (p->J1 * w1 * w1 + J2 * w2 * w2 + Jeq * w3 * w3 + J4 * w4 * w4 + J5 * w5 * w5 +
                    J6 * w6 * w6 + J7 * w7 * w7 + p->L * I * I + K1 * phi1 * phi1 +
                    K2 * phi2 * phi2 + K3 * phi3 * phi3 + K4 * phi4 * phi4 + K5 * phi5 * phi5);
    o[CAMT_PLANT_OUT_MOTOR_SPEED] = w1;
    o[CAMT_PLANT_OUT_MOTOR_CURRENT] = I;
    o[CAMT_PLANT_OUT_MOTOR_TORQUE] = p->KT * I;
    o[CAMT_PLANT_OUT_SYNC_SPEED] = w2;
    o[CAMT_PLANT_OUT_OUTPUT_SPEED] = w3;
    o[CAMT_PLANT_OUT_WHEEL_SPEED] = 0.5 * (w4 + w6);
    o[CAMT_PLANT_OUT_VEHICLE_SPEED] = v;
    o[CAMT_PLANT_OUT_VEHICLE_ACCELERATION] = a;
    o[CAMT_PLANT_OUT_VEHICLE_JERK] = 0.5 * r_t * (j5 + j7);
    o[CAMT_PLANT_OUT_VEHICLE_POSITION] = r_t * theta_v;
    o[CAMT_PLANT_OUT_ENGAGED_GEAR] = sl->meshed ? (double)side : 0.0;
    o[CAMT_PLANT_OUT_SLEEVE_POSITION] = sl->position;
    o[CAMT_PLANT_OUT_SYNC_SLIP_SPEED] = side ? w2 - ratio * w3 : 0.0;
    o[CAMT_PLANT_OUT_DOG_TORQUE] = sl->meshed ? lam : 0.0;
    o[CAMT_PLANT_OUT_CONE_TORQUE] = sl->meshed ? 0.0 : (sl->cone_locked ? lam : m->s.cone_torque);
    o[CAMT_PLANT_OUT_ENERGY_INPUT] = flows[CAMT_FLOW_ELECTRICAL_INPUT];
    o[CAMT_PLANT_OUT_ENERGY_STORED] = stored - m->s.initial_stored + flows[CAMT_FLOW_GRADE_WORK];
    o[CAMT_PLANT_OUT_ENERGY_DISSIPATED] = flows[CAMT_FLOW_DISSIPATED] + m->s.lock_loss;
    o[CAMT_PLANT_OUT_ENERGY_ROAD_WORK] = flows[CAMT_FLOW_ROAD_RESISTANCE_WORK];
    if (force_model(p)) {
        /* the sleeve subsystem and the chamfer join the account (PHYSICS.md §7) */
        const CamtEngagement *e = &m->s.eng;
        static const double state_code[] = {0.0, 4.0, 1.0, 2.0, 0.0, 3.0};
        o[CAMT_PLANT_OUT_ENERGY_INPUT] += e->actuator_work;
        o[CAMT_PLANT_OUT_ENERGY_STORED] +=
            sleeve_stored(p, sl->position, sl->velocity) - e->initial_sleeve_stored;
        o[CAMT_PLANT_OUT_ENERGY_DISSIPATED] += e->sleeve_loss + e->impact_loss;
        o[CAMT_PLANT_OUT_SLEEVE_ACTUATOR_FORCE] = e->actuator_force;
        o[CAMT_PLANT_OUT_ENGAGEMENT_STATE] = state_code[(int)e->phase];
        o[CAMT_PLANT_OUT_DOG_ANGLE] =
            side ? reduce_angle(e->dog_angle[side - 1], pitch_of(p)) : 0.0;
        o[CAMT_PLANT_OUT_ENERGY_IMPACT] = e->impact_loss;
        if (!sl->cone_locked) o[CAMT_PLANT_OUT_CONE_TORQUE] = m->s.cone_torque;
    } else {
        o[CAMT_PLANT_OUT_SLEEVE_ACTUATOR_FORCE] = 0.0;
        o[CAMT_PLANT_OUT_ENGAGEMENT_STATE] = sl->meshed ? 3.0 : 0.0;
        o[CAMT_PLANT_OUT_DOG_ANGLE] = 0.0;
        o[CAMT_PLANT_OUT_ENERGY_IMPACT] = 0.0;
    }
    {
        int64_t gear = sl->meshed ? side : 0;
        m->packed_outputs[0] = m->s.time;
        memcpy(m->packed_outputs + 1, o, sizeof m->outputs);
        int64_t state = (int64_t)o[CAMT_PLANT_OUT_ENGAGEMENT_STATE];
        memcpy(m->packed_outputs + 1 + CAMT_PLANT_OUT_ENGAGED_GEAR, &gear, sizeof gear);
        memcpy(m->packed_outputs + 1 + CAMT_PLANT_OUT_ENGAGEMENT_STATE, &state, sizeof state);
    }
}

/* ------------------------------------------------------------------ init, save, restore */

static void setup_constants(CamtPlant *m)
{
    const CamtPlantParams *p = &m->p;
    int g;
    m->n_gears = p->n_gear_ratios;
    memset(m->ratios, 0, sizeof m->ratios);
    memset(m->lambda_rows, 0, sizeof m->lambda_rows);
    for (g = 1; g <= m->n_gears; ++g) {
        m->ratios[g] = camt_total_ratio(p, g);
        camt_coupling_row(p, m->ratios[g], m->lambda_rows[g]);
    }
    m->cone_static = camt_cone_torque_static(p, 1.0);
    m->cone_dynamic = camt_cone_torque_dynamic(p, 1.0);
    m->free_fly.target = p->sleeve_travel;
    m->free_fly.omega = free_fly_frequency(p);
    m->hub.target = p->sleeve_travel;
    m->hub.omega = Y95 / p->t_hub;
    m->ret.target = 0.0;
    m->ret.omega = Y95 / p->t_disengage;
    memset(m->model_ready, 0, sizeof m->model_ready);
    for (g = 0; g < CAMT_PLANT_N_MODES; ++g) m->step_h[g] = m->angle_h[g] = 0.0;
    drop_caches(m);
}

/* _check_coupled and the sleeve's gear; prefix for restore's messages */
static CamtStatus check_sleeve(const CamtPlant *m, const double *x, const CamtSleeve *s,
                               const char *prefix, char *message)
{
    if (s->side < 0 || s->side > m->n_gears) {
        snprintf(message, CAMT_MESSAGE_SIZE, "%ssleeve toward gear %d, which does not exist",
                 prefix, s->side);
        return CAMT_BAD_INPUT;
    }
    if (!isfinite(s->position) || !isfinite(s->velocity)) {
        R(a, s->position);
        R(b, s->velocity);
        snprintf(message, CAMT_MESSAGE_SIZE,
                 "%ssleeve position = %s m and velocity = %s m/s must be finite", prefix, a, b);
        return CAMT_BAD_INPUT;
    }
    if (coupled(s)) {
        double i;
        if (s->side < 1) {
            snprintf(message, CAMT_MESSAGE_SIZE, "%ssleeve coupled to gear %d, which does not exist",
                     prefix, s->side);
            return CAMT_BAD_INPUT;
        }
        i = m->ratios[s->side];
        if (fabs(x[CAMT_W2] - i * x[CAMT_W3]) > 1e-9 * fmax(1.0, fabs(x[CAMT_W2]))) {
            R(a, i * x[CAMT_W3]);
            R(b, x[CAMT_W2]);
            snprintf(message, CAMT_MESSAGE_SIZE,
                     "%sstate coupled in gear %d needs sync speed = i\xc2\xb7output speed = %s "
                     "rad/s, got %s rad/s", prefix, s->side, a, b);
            return CAMT_BAD_INPUT;
        }
    }
    return CAMT_OK;
}

static CamtStatus check_finite_state(const double *x, const char *what, char *message)
{
    int k;
    for (k = 0; k < CAMT_N_STATES; ++k) {
        if (!isfinite(x[k])) {
            char list[768];
            repr_list(x, CAMT_N_STATES, list, sizeof list);
            snprintf(message, CAMT_MESSAGE_SIZE, "%s must be %d finite numbers, got %s", what,
                     CAMT_N_STATES, list);
            return CAMT_BAD_INPUT;
        }
    }
    return CAMT_OK;
}

CamtStatus camt_plant_init(CamtPlant *m, const CamtPlantParams *p,
                           const CamtPlantInitial *initial, double start_time)
{
    char message[CAMT_MESSAGE_SIZE];
    CamtStatus status;
    message[0] = '\0';
    if (camt_plant_check_params(p, message) != CAMT_OK) {
        memcpy(m->message, message, sizeof message);
        return CAMT_BAD_INPUT;
    }
    if (!isfinite(start_time)) {
        R(text, start_time);
        snprintf(m->message, CAMT_MESSAGE_SIZE, "start_time = %s s is not finite", text);
        return CAMT_BAD_INPUT;
    }
    if (check_finite_state(initial->x, "initial state", message) != CAMT_OK) {
        memcpy(m->message, message, sizeof message);
        return CAMT_BAD_INPUT;
    }
    if (!isfinite(initial->motor_voltage) || !isfinite(initial->road_grade)) {
        R(a, initial->motor_voltage);
        R(b, initial->road_grade);
        snprintf(m->message, CAMT_MESSAGE_SIZE,
                 "initial motor_voltage = %s V and road_grade = %s rad must be finite", a, b);
        return CAMT_BAD_INPUT;
    }
    m->p = *p;
    setup_constants(m);
    status = check_sleeve(m, initial->x, &initial->sleeve, "", message);
    if (status != CAMT_OK) {
        memcpy(m->message, message, sizeof message);
        return status;
    }
    memset(&m->s, 0, sizeof m->s);
    memcpy(m->s.x, initial->x, sizeof m->s.x);
    m->s.sleeve = initial->sleeve;
    m->s.sleeve.cone_locked = !!m->s.sleeve.cone_locked;
    m->s.sleeve.meshed = !!m->s.sleeve.meshed;
    m->s.time = start_time;
    m->s.inputs[V_IN] = initial->motor_voltage;
    m->s.inputs[GEAR_IN] = initial->sleeve.meshed ? (double)initial->sleeve.side : 0.0;
    m->s.inputs[FORCE_IN] = 0.0;
    m->s.inputs[GRADE_IN] = initial->road_grade;
    m->T_grade = camt_grade_torque(p, initial->road_grade);
    m->s.initial_stored = stored_total(p, m->s.x);
    m->s.cone_torque = 0.0;
    if (force_model(p)) {
        CamtEngagement *e = &m->s.eng;
        int g;
        e->phase = m->s.sleeve.meshed ? CAMT_PHASE_ENGAGED : CAMT_PHASE_FREE;
        m->s.sleeve.cone_locked = 0;
        for (g = 0; g < m->n_gears; ++g) {
            double d = fmod(p->dog_angle_initial, pitch_of(p));
            e->dog_angle[g] = d < 0.0 ? d + pitch_of(p) : d;
        }
        e->initial_sleeve_stored =
            sleeve_stored(p, m->s.sleeve.position, m->s.sleeve.velocity);
    }
    m->n_events = 0;
    m->message[0] = '\0';
    make_outputs(m);
    return CAMT_OK;
}

/* Every byte of the image is defined: CamtSleeve's padding (after its three ints) holds
 * whatever the stack temporary it was last assigned from held, so the sleeve is written
 * member by member over zeros — the same state saves to the same bytes, and a host that
 * writes a state to disk writes no undefined memory (valgrind: tests/fmus, the C host). */
void camt_plant_save(const CamtPlant *m, CamtPlantState *out)
{
    *out = m->s;
    memset(&out->sleeve, 0, sizeof out->sleeve);
    out->sleeve.position = m->s.sleeve.position;
    out->sleeve.velocity = m->s.sleeve.velocity;
    out->sleeve.side = m->s.sleeve.side;
    out->sleeve.cone_locked = m->s.sleeve.cone_locked;
    out->sleeve.meshed = m->s.sleeve.meshed;
}

CamtStatus camt_plant_restore(CamtPlant *m, const CamtPlantState *s)
{
    char message[CAMT_MESSAGE_SIZE];
    const char *prefix = "not a plant state: ";
    int k;
    double gear = s->inputs[GEAR_IN];
    message[0] = '\0';
    if (!isfinite(s->time) || !isfinite(s->lock_loss) || !isfinite(s->initial_stored) ||
        !isfinite(s->cone_torque) || !(s->n_events >= 0.0) || !isfinite(s->n_events)) {
        snprintf(m->message, CAMT_MESSAGE_SIZE, "%sa time, energy or count is not finite", prefix);
        return CAMT_BAD_INPUT;
    }
    for (k = 0; k < CAMT_N_FLOW_ROWS; ++k)
        if (!isfinite(s->flows[k])) {
            snprintf(m->message, CAMT_MESSAGE_SIZE, "%san energy flow is not finite", prefix);
            return CAMT_BAD_INPUT;
        }
    for (k = 0; k < CAMT_PLANT_N_INPUTS; ++k)
        if (!isfinite(s->inputs[k])) {
            snprintf(m->message, CAMT_MESSAGE_SIZE, "%sa held input is not finite", prefix);
            return CAMT_BAD_INPUT;
        }
    if (gear != floor(gear) || gear < 0 || gear > m->n_gears) {
        snprintf(m->message, CAMT_MESSAGE_SIZE, "%sthe held gear_select is not a gear", prefix);
        return CAMT_BAD_INPUT;
    }
    if (check_finite_state(s->x, "not a plant state: x", message) != CAMT_OK ||
        check_sleeve(m, s->x, &s->sleeve, "", message) != CAMT_OK) {
        memcpy(m->message, message, sizeof message);
        return CAMT_BAD_INPUT;
    }
    if (force_model(&m->p)) {
        const CamtEngagement *e = &s->eng;
        double phase = e->phase;
        int ok = phase == floor(phase) && phase >= 0.0 && phase <= CAMT_PHASE_ENGAGED &&
                 (e->ring_passed == 0.0 || e->ring_passed == 1.0) &&
                 !s->sleeve.meshed == !(phase == CAMT_PHASE_ENGAGED) &&
                 isfinite(e->actuator_force) && isfinite(e->actuator_work) &&
                 isfinite(e->sleeve_loss) && isfinite(e->impact_loss) &&
                 isfinite(e->initial_sleeve_stored);
        for (k = 0; k < CAMT_MAX_GEARS; ++k) ok = ok && isfinite(e->dog_angle[k]);
        if (!ok) {
            snprintf(m->message, CAMT_MESSAGE_SIZE,
                     "%sthe engagement state (phase, ring, dog angles, energies) is not one of "
                     "the force model", prefix);
            return CAMT_BAD_INPUT;
        }
    }
    m->s = *s;
    m->s.sleeve.cone_locked = !!m->s.sleeve.cone_locked;
    m->s.sleeve.meshed = !!m->s.sleeve.meshed;
    m->T_grade = camt_grade_torque(&m->p, m->s.inputs[GRADE_IN]);
    drop_caches(m);
    m->n_events = 0;
    make_outputs(m);
    return CAMT_OK;
}

/* ------------------------------------------------------------------ events */

/* located kinds besides the logged ones; "no event yet" */
#define SLIP_ZERO (-1)
#define NO_EVENT (-100)

typedef struct {
    int n;
    CamtPlantEvent *list;
    int overflow;
} EventLog;

static void log_event(EventLog *log, double t, int kind, int gear, double detail)
{
    if (log->n >= CAMT_PLANT_MAX_EVENTS) {
        log->overflow = 1;
        return;
    }
    log->list[log->n].time = t;
    log->list[log->n].kind = kind;
    log->list[log->n].gear = gear;
    log->list[log->n].detail = detail;
    log->n++;
}

/* Sleeve regime, mode and cone torque at a (sub)step start; immediate switches
 * (Plant._resolve). last_event: -1 none. */
static void resolve(CamtPlant *m, CamtSleeve sleeve, const double *z, int gear, double force,
                    double t, EventLog *log, int last_event, CamtResolved *r)
{
    const CamtPlantParams *p = &m->p;
    int side, needs_lambda, regime;
    double lam = 0.0, lam_regime, cone = 0.0, lock_loss = 0.0;
    sleeve = sleeve_select(m, sleeve, gear);
    side = sleeve.side;
    needs_lambda = side && ((coupled(&sleeve) && !sleeve.meshed) ||
                            (sleeve.meshed && gear != side) || !coupled(&sleeve));
    if (needs_lambda) lam = dot(m->lambda_rows[side], z, CAMT_N_AUG);
    if (sleeve.cone_locked && !sleeve.meshed && fabs(lam) > m->cone_static * force) {
        sleeve = sleeve_make(sleeve.position, sleeve.velocity, side, 0, 0);
        log_event(log, t, CAMT_EVENT_CONE_SLIP, side, lam);
    }
    lam_regime = last_event == CAMT_EVENT_DOG_RELEASE ? 0.0
                 : last_event == CAMT_EVENT_DOG_GRAB  ? INFINITY
                                                      : lam;
    regime = regime_of(m, &sleeve, gear, force, lam_regime);
    r->has_x = 0;
    if (regime == CAMT_REGIME_BLOCKED) {
        double ratio = m->ratios[side];
        double slip = z[CAMT_W2] - ratio * z[CAMT_W3];
        int can_lock = fabs(lam) < m->cone_static * force && last_event != CAMT_EVENT_CONE_SLIP;
        if (fabs(slip) <= p->lock_slip_tolerance && can_lock) {
            double w3;
            memcpy(r->x, z, sizeof r->x);
            camt_lock_momentum(p, r->x, ratio, &w3, &lock_loss);
            r->x[CAMT_W3] = w3;
            r->x[CAMT_W2] = ratio * w3;
            r->has_x = 1;
            sleeve = sleeve_make(sleeve.position, 0.0, side, 1, 0);
            log_event(log, t, CAMT_EVENT_LOCK, side, slip);
            regime = regime_of(m, &sleeve, gear, force, lam);
        } else {
            double direction = fabs(slip) > p->lock_slip_tolerance ? slip : lam;
            cone = copysign(m->cone_dynamic * force, direction);
        }
    }
    r->sleeve = sleeve;
    r->regime = regime;
    r->mode = mode_index(coupled(&sleeve), side);
    r->cone_torque = cone;
    r->lock_loss = lock_loss;
}

/* τ in (0, τ_max] with g(τ) <= 0 at the first crossing, to round-off, given
 * g(0) = g0 > 0 >= g1 = g(τ_max): the Illinois method (regula falsi that halves the value kept
 * at an end that stays put twice, so that one-sided convergence cannot stall). The plant's
 * event functions are written once each below (state_level, angle_level) and share it. */
typedef double (*LevelFunction)(const void *context, double tau);

static double illinois(LevelFunction g, const void *context, double g0, double g1,
                       double tau_max)
{
    double lo = 0.0, hi = tau_max, glo = g0, ghi = g1;
    int side = 0, k;
    for (k = 0; k < 100; ++k) {
        double mid, gm;
        if (hi - lo <= 4e-16 * fmax(hi, 1e-300) || glo == ghi) break;
        mid = (lo * ghi - hi * glo) / (ghi - glo);
        if (!(lo < mid && mid < hi)) mid = 0.5 * (lo + hi);
        gm = g(context, mid);
        if (gm > 0.0) {
            lo = mid;
            glo = gm;
            if (side == -1) ghi *= 0.5;
            side = -1;
        } else {
            hi = mid;
            ghi = gm;
            if (side == 1) glo *= 0.5;
            side = 1;
        }
        if (hi - lo < 1e-15) break;
    }
    return hi;
}

/* g(τ) = row·(expm(F τ) z0) + offset: a level of the state in the mode */
typedef struct {
    const CamtModeModel *model;
    const double *row, *z0;
    double offset;
} StateLevel;

static double state_level(const void *context, double tau)
{
    const StateLevel *l = context;
    double phi[CAMT_N_AUG * CAMT_N_AUG], z[CAMT_N_AUG];
    camt_mode_transition(l->model, tau, phi);
    matvec(phi, l->z0, z);
    return dot(l->row, z, CAMT_N_AUG) + l->offset;
}

/* the first crossing of a state level (illinois on state_level) */
static double locate(const CamtModeModel *model, const double *row, double offset,
                     const double *z0, double g0, double g1, double tau_max)
{
    const StateLevel level = {model, row, z0, offset};
    return illinois(state_level, &level, g0, g1, tau_max);
}

typedef struct {
    int kind;
    double row[CAMT_N_AUG];
    double offset;
} EventFunction;

/* (kind, row, offset): an event where row·z + offset falls from > 0 to <= 0 */
static int event_functions(const CamtPlant *m, const CamtResolved *r, double force,
                           EventFunction *out)
{
    const CamtSleeve *s = &r->sleeve;
    int n = 0, k;
    if (r->regime == CAMT_REGIME_BLOCKED && !coupled(s) && r->cone_torque != 0.0) {
        double sign = copysign(1.0, r->cone_torque);
        double ratio = m->ratios[s->side];
        for (k = 0; k < CAMT_N_AUG; ++k) out[n].row[k] = sign * 0.0;
        out[n].row[CAMT_W2] = sign * 1.0;
        out[n].row[CAMT_W3] = sign * -ratio;
        out[n].offset = 0.0;
        out[n++].kind = SLIP_ZERO;
    }
    if (s->cone_locked && !s->meshed) {
        const double *lam = m->lambda_rows[s->side];
        double cap = m->cone_static * force;
        for (k = 0; k < CAMT_N_AUG; ++k) out[n].row[k] = -lam[k];
        out[n].offset = cap;
        out[n++].kind = CAMT_EVENT_CONE_SLIP;
        memcpy(out[n].row, lam, sizeof out[n].row);
        out[n].offset = cap;
        out[n++].kind = CAMT_EVENT_CONE_SLIP;
    }
    if (r->regime == CAMT_REGIME_HELD || (r->regime == CAMT_REGIME_RETURN && s->meshed)) {
        const double *lam = m->lambda_rows[s->side];
        double release = m->p.dog_release_torque;
        int held = r->regime == CAMT_REGIME_HELD;
        int kind = held ? CAMT_EVENT_DOG_RELEASE : CAMT_EVENT_DOG_GRAB;
        double offset = held ? -release : release;
        /* release: +λ then −λ; grab: −λ then +λ */
        for (k = 0; k < CAMT_N_AUG; ++k) out[n].row[k] = held ? lam[k] : -lam[k];
        out[n].offset = offset;
        out[n++].kind = kind;
        for (k = 0; k < CAMT_N_AUG; ++k) out[n].row[k] = held ? -lam[k] : lam[k];
        out[n].offset = offset;
        out[n++].kind = kind;
    }
    return n;
}


/* (τ, kind) of the first event in (0, τ_max]; 0 if none (Plant._next_event) */
static int next_event(CamtPlant *m, const CamtResolved *r, const double *z0, const double *z1,
                      double tau_max, double force, const CamtModeModel *model, double *tau_out,
                      int *kind_out)
{
    const CamtSleeve *s = &r->sleeve;
    int regime = r->regime, found, n, k;
    EventFunction fns[5];
    if ((regime == CAMT_REGIME_HUB && s->meshed) ||
        (regime == CAMT_REGIME_FROZEN && !s->cone_locked))
        return 0;
    found = sleeve_next_event(m, s, regime, tau_max, tau_out, kind_out);
    if (!(regime == CAMT_REGIME_BLOCKED || regime == CAMT_REGIME_HELD ||
          (regime == CAMT_REGIME_RETURN && s->meshed) || (s->cone_locked && !s->meshed)))
        return found;
    n = event_functions(m, r, force, fns);
    for (k = 0; k < n; ++k) {
        double g0 = dot(fns[k].row, z0, CAMT_N_AUG) + fns[k].offset;
        double g1 = dot(fns[k].row, z1, CAMT_N_AUG) + fns[k].offset;
        if (g0 > 0.0 && g1 <= 0.0) {
            double tau = locate(model, fns[k].row, fns[k].offset, z0, g0, g1, tau_max);
            if (!found || tau < *tau_out) {
                *tau_out = tau;
                *kind_out = fns[k].kind;
                found = 1;
            }
        }
    }
    return found;
}

/* Plant._apply_event: the sleeve and state right after an event */
static CamtSleeve apply_event(CamtPlant *m, int kind, CamtSleeve sleeve, double *z, double force,
                              double t, EventLog *log, double *loss)
{
    const CamtPlantParams *p = &m->p;
    *loss = 0.0;
    if (kind == SLIP_ZERO) {
        double ratio = m->ratios[sleeve.side];
        double lam = dot(m->lambda_rows[sleeve.side], z, CAMT_N_AUG);
        if (fabs(lam) < m->cone_static * force) {
            double slip = z[CAMT_W2] - ratio * z[CAMT_W3], w3;
            camt_lock_momentum(p, z, ratio, &w3, loss);
            z[CAMT_W3] = w3;
            z[CAMT_W2] = ratio * w3;
            sleeve = sleeve_make(sleeve.position, 0.0, sleeve.side, 1, 0);
            log_event(log, t, CAMT_EVENT_LOCK, sleeve.side, slip);
        } else {
            log_event(log, t, CAMT_EVENT_SLIP_REVERSAL, sleeve.side, lam);
        }
    } else if (kind == CAMT_EVENT_CONE_SLIP) {
        double lam = dot(m->lambda_rows[sleeve.side], z, CAMT_N_AUG);
        sleeve = sleeve_make(sleeve.position, 0.0, sleeve.side, 0, 0);
        log_event(log, t, CAMT_EVENT_CONE_SLIP, sleeve.side, lam);
    } else if (kind == CAMT_EVENT_DOG_RELEASE || kind == CAMT_EVENT_DOG_GRAB) {
        log_event(log, t, kind, sleeve.side, dot(m->lambda_rows[sleeve.side], z, CAMT_N_AUG));
        if (kind == CAMT_EVENT_DOG_GRAB) sleeve.velocity = 0.0;
    } else {
        log_event(log, t, kind, sleeve.side, sleeve.position);
        sleeve = sleeve_apply_event(m, sleeve, kind);
    }
    return sleeve;
}

static void add_flows(double *acc, const double *f, int *have)
{
    int k;
    if (!*have) {
        memcpy(acc, f, CAMT_N_FLOW_ROWS * sizeof *acc);
        *have = 1;
        return;
    }
    for (k = 0; k < CAMT_N_FLOW_ROWS; ++k) acc[k] += f[k];
}

/* The general step: sub-steps between located events (Plant._integrate). */
static CamtStatus integrate(CamtPlant *m, double *z, CamtSleeve *sleeve_io, int gear,
                            double force, double t, double h, double *flows, double *lock_out,
                            EventLog *log)
{
    CamtSleeve sleeve = *sleeve_io;
    CamtResolved fresh;
    const CamtResolved *r = NULL;
    double elapsed = 0.0, lock_loss = 0.0;
    double z_end[CAMT_N_AUG], z_tmp[CAMT_N_AUG], f[CAMT_N_FLOW_ROWS];
    double phi[CAMT_N_AUG * CAMT_N_AUG];
    int last_event = NO_EVENT, have_flows = 0, iteration, finished = 0;
    for (iteration = 0; iteration < CAMT_PLANT_MAX_SUBSTEPS; ++iteration) {
        const CamtModeModel *model;
        const CamtPlantStepCache *full = NULL;
        double remaining, tau = 0.0;
        int have_f = 0, kind = 0, event;
        CamtSleeve key = sleeve;
        if (elapsed == 0.0 && m->resolved_valid && sleeve_equal(&key, &m->resolved_sleeve) &&
            gear == m->resolved_gear && force == m->resolved_force) {
            r = &m->resolved;
        } else {
            resolve(m, sleeve, z, gear, force, t + elapsed, log, last_event, &fresh);
            r = &fresh;
        }
        sleeve = r->sleeve;
        if (r->has_x) {
            memcpy(z, r->x, sizeof r->x);
            lock_loss += r->lock_loss;
        }
        z[CAMT_Z_U + CAMT_U_TSYN] = r->cone_torque;
        remaining = h - elapsed;
        model = model_of(m, r->mode);
        if (elapsed == 0.0) {
            full = step_of(m, r->mode, h, t);
            advance_cached(full, z, z_end, f);
            have_f = 1;
        } else {
            camt_mode_transition(model, remaining, phi);
            matvec(phi, z, z_end);
        }
        event = next_event(m, r, z, z_end, remaining, force, model, &tau, &kind);
        if (!event && elapsed == 0.0 && !r->has_x && log->n == 0 && r == &fresh) {
            m->resolved_sleeve = key;
            m->resolved_gear = gear;
            m->resolved_force = force;
            m->resolved = fresh;
            m->resolved_valid = 1;
            r = &m->resolved;
        }
        if (!event) {
            if (!have_f) {
                camt_step_matrices(model, remaining, &m->scratch, &m->van_loan);
                camt_advance_with_flows(&m->scratch, z, z_tmp, f);
            }
            add_flows(flows, f, &have_flows);
            memcpy(z, z_end, sizeof z_end);
            sleeve = sleeve_advance(m, sleeve, r->regime, remaining);
            finished = 1;
            break;
        }
        {
            double loss;
            if (full != NULL && tau >= h) {
                advance_cached(full, z, z_tmp, f);
            } else {
                camt_step_matrices(model, tau, &m->scratch, &m->van_loan);
                camt_advance_with_flows(&m->scratch, z, z_tmp, f);
            }
            add_flows(flows, f, &have_flows);
            memcpy(z, z_tmp, sizeof z_tmp);
            sleeve = sleeve_advance(m, sleeve, r->regime, tau);
            elapsed = tau >= remaining ? h : elapsed + tau;
            sleeve = apply_event(m, kind, sleeve, z, force, t + elapsed, log, &loss);
            last_event = kind;
            lock_loss += loss;
            if (elapsed >= h) {
                finished = 1;
                break;
            }
        }
    }
    if (!finished || log->overflow) {
        char list[800];
        size_t len = 0;
        int k;
        R(tt, t);
        R(hh, h);
        len += (size_t)snprintf(list, sizeof list, "[");
        for (k = 0; k < log->n && len < sizeof list; ++k)
            len += (size_t)snprintf(list + len, sizeof list - len, "%s'%s'", k ? ", " : "",
                                    camt_plant_event_names[log->list[k].kind]);
        if (len < sizeof list) snprintf(list + len, sizeof list - len, "]");
        snprintf(m->message, CAMT_MESSAGE_SIZE,
                 "more than %d mode events in the step at t = %s s (h = %s s): the synchronizer "
                 "chatters; events: %s", CAMT_PLANT_MAX_SUBSTEPS, tt, hh, list);
        return CAMT_BAD_STATE;
    }
    if (log->n == 0 && lock_loss == 0.0) {
        int settled = sleeve_equal(&sleeve, &r->sleeve) && r->cone_torque == 0.0;
        if (settled && ((r->regime == CAMT_REGIME_HUB && sleeve.meshed) ||
                        (r->regime == CAMT_REGIME_FROZEN && !sleeve.cone_locked))) {
            m->quiet_valid = 1;
            m->quiet_sleeve = sleeve;
            m->quiet_gear = gear;
            m->quiet_force = force;
            m->quiet_h = h;
            m->quiet_mode = r->mode;
            step_of(m, r->mode, h, t);
        }
    }
    *sleeve_io = sleeve;
    *lock_out = lock_loss;
    return CAMT_OK;
}

/* ------------------------------------------------------------------ force engagement model
 *
 * PHYSICS.md §7 (engagement_model = 1). The sleeve is a mass m_s driven by a force-limited
 * position servo F_act = sat(k_a (x_ref − x) − c_a x', ±F_lim), F_lim = sleeve_force,
 * x_ref = x_e toward the selected gear, else 0:
 *
 *     m_s x'' = F_act − F_det(x) − c_s x' + F_dog,   F_det = F_d sin(π x / x_d), |x| < x_d.
 *
 * Phases (CamtEngagePhase): free; on the cone at x_c (P = F_act, the ring blocks while the
 * cone slips; a lock lets the ring index and the sleeve pass, the cone then carries no
 * torque); at the teeth tips x_t, where δ of the target gear decides: entry window
 * (|u| < b/2, u = δ reduced to (−p/2, p/2]) → the sleeve enters the gap; chamfer → the axial
 * force turns the gear side with T_idx = F_act r_t,e / tan γ until u is in the window (the
 * sleeve waits, PHYSICS.md §7); flat tip (|u| > p/2 − f/2) → blocked, only the slip frees
 * it. In the gap the backlash closes: at |u| = b/2 the flanks meet in a plastic impact that
 * conserves the generalized momentum about θ3 exactly as the cone lock (§2) does, ΔE_impact
 * booked. Engaged, the flanks hold the sleeve by friction and back-taper: it moves only if
 * |F_act − F_det| > (μ_dog + tan β) |λ| / r_t,e (Coulomb with stiction), and while it slides
 * that force is friction (its work booked as dissipation).
 *
 * δ_g' = (ω2 − i_g ω3)/i1(g) for every gear: δ_g = (θ2 − i_g θ3)/i1(g) + const, so two
 * angles suffice; their increments over a (sub)step are exact linear functions of the mode's
 * z(0) (two rows appended to the mode's dynamics, θ2' = ω2 or i ω3 when closed, θ3' = ω3).
 * The sleeve ODE is integrated by classical RK4 on a grid of at most SLEEVE_DT; its level
 * crossings are located by bisection on the RK4 step. Driveline events (slip zero, the
 * pull-out force balance) are linear in z and δ events linear in the augmented state: both
 * are located by the Illinois method on the exact solution, as in the kinematic model.
 *
 * Choices where §7 is silent or inconsistent (README "The plant"): the chamfer torque is
 * F r / tan γ (a wedge with half-angle γ from the axial; F r tan γ would exceed the cone
 * torque at 500 N and contradict the ring's blocking condition T_SYN >= T_idx); it acts on
 * ω2 − i ω3 as T_idx / i1 (δ is the gear ring's angle); the sleeve stops plastically at
 * the cone, the tips and the end stop x_e (½ m_s x'² booked); the flanks stay in contact
 * once they met (no rattle in gear); the back-taper's work is booked as friction; the tips
 * have no friction. The actuator's work on the sleeve and the chamfer's on the driveline are
 * energy inputs. */

#define SLEEVE_DT 1e-5 /* [s] RK4 grid: ω_a ≈ 800 rad/s, so ω_a·dt < 0.01 */
#define TWO_PI 6.283185307179586
#define PI_VALUE 3.141592653589793

enum { SL_X = 0, SL_V, SL_WORK, SL_LOSS, SL_N };
/* sleeve events (besides the logged kinds) */
#define EV_CONTACT_X CAMT_EVENT_CONTACT
#define EV_NEUTRAL_X CAMT_EVENT_NEUTRAL

static int force_model(const CamtPlantParams *p) { return p->engagement_model == 1.0; }
static double pitch_of(const CamtPlantParams *p) { return TWO_PI / p->teeth_count; }
static double hold_factor(const CamtPlantParams *p)
{
    return (p->mu_dog + tan(p->back_taper)) / p->teeth_radius; /* [1/m]: F_hold = f |λ| */
}

/* u = δ reduced to (−p/2, p/2] around the window centre */
static double reduce_angle(double delta, double pitch)
{
    double u = fmod(delta, pitch);
    if (u < 0.0) u += pitch;
    if (u > 0.5 * pitch) u -= pitch;
    return u;
}

static double detent_force(const CamtPlantParams *p, double x)
{
    if (fabs(x) >= p->detent_width) return 0.0;
    return p->detent_force * sin(PI_VALUE * x / p->detent_width);
}

static double detent_energy(const CamtPlantParams *p, double x)
{
    double a = fmin(fabs(x), p->detent_width);
    return p->detent_force * p->detent_width / PI_VALUE * (1.0 - cos(PI_VALUE * a / p->detent_width));
}

static double sleeve_stored(const CamtPlantParams *p, double x, double v)
{
    return 0.5 * p->sleeve_mass * v * v + detent_energy(p, x);
}

static double actuator_force(const CamtPlantParams *p, double x_ref, double F_lim, double x,
                             double v)
{
    double F = p->actuator_stiffness * (x_ref - x) - p->actuator_damping * v;
    return F > F_lim ? F_lim : (F < -F_lim ? -F_lim : F);
}

/* The torque below which the synchronized cone lets the blocker ring index: the cone must
 * hold zero slip (static capacity μ_S R_C P / sin α) and the torque it holds must be below
 * what the ring's chamfer turns back, P r_t,e / tan γ (the engagement teeth's geometry;
 * §7 gives the ring none of its own). A slip zero crossed with a larger holding torque (the
 * motor shaft still wound up) is a slip reversal: the cone keeps working. */
static double ring_capacity(const CamtPlant *m, double P)
{
    return fmin(m->cone_static * P, P * m->p.teeth_radius / tan(m->p.chamfer_angle));
}

/* What drives the sleeve over a sub-step. */
typedef struct {
    double x_ref, F_lim;
    int sliding;          /* engaged and sliding: flank friction f |λ(τ)| against x' */
    double direction;     /* the sliding direction over the sub-step (±1): the friction keeps
                           * its sign until the located stick, so that RK4 sees no switch */
    const CamtModeModel *model; /* for λ(τ) while sliding */
    const double *z0;
    const double *lambda_row;
    double lam0;          /* λ at τ = 0 */
    double tau0_cache;    /* the last τ λ was evaluated at, and its value */
    double lam_cache;
} SleeveDrive;

static double drive_lambda(SleeveDrive *d, double tau)
{
    double phi[CAMT_N_AUG * CAMT_N_AUG], z[CAMT_N_AUG];
    if (tau == 0.0) return d->lam0;
    if (tau == d->tau0_cache) return d->lam_cache;
    camt_mode_transition(d->model, tau, phi);
    matvec(phi, d->z0, z);
    d->tau0_cache = tau;
    d->lam_cache = dot(d->lambda_row, z, CAMT_N_AUG);
    return d->lam_cache;
}

static void sleeve_rhs(const CamtPlantParams *p, SleeveDrive *d, double tau, const double *y,
                       double *dy)
{
    double x = y[SL_X], v = y[SL_V];
    double F = actuator_force(p, d->x_ref, d->F_lim, x, v);
    double fric = 0.0;
    if (d->sliding) fric = d->direction * hold_factor(p) * fabs(drive_lambda(d, tau));
    dy[SL_X] = v;
    dy[SL_V] = (F - detent_force(p, x) - p->sleeve_damping * v - fric) / p->sleeve_mass;
    dy[SL_WORK] = F * v;
    dy[SL_LOSS] = p->sleeve_damping * v * v + fric * v;
}

static void rk4_step(const CamtPlantParams *p, SleeveDrive *d, double t0, double dt,
                     const double *y, double *out)
{
    double k1[SL_N], k2[SL_N], k3[SL_N], k4[SL_N], yt[SL_N];
    int i;
    sleeve_rhs(p, d, t0, y, k1);
    for (i = 0; i < SL_N; ++i) yt[i] = y[i] + 0.5 * dt * k1[i];
    sleeve_rhs(p, d, t0 + 0.5 * dt, yt, k2);
    for (i = 0; i < SL_N; ++i) yt[i] = y[i] + 0.5 * dt * k2[i];
    sleeve_rhs(p, d, t0 + 0.5 * dt, yt, k3);
    for (i = 0; i < SL_N; ++i) yt[i] = y[i] + dt * k3[i];
    sleeve_rhs(p, d, t0 + dt, yt, k4);
    for (i = 0; i < SL_N; ++i) out[i] = y[i] + dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
}

/* A sleeve level: event when sign·(y[index] − level) falls from > 0 to <= 0. */
typedef struct {
    int kind, index;
    double level, sign;
} SleeveLevel;

static double level_value(const SleeveLevel *l, const double *y)
{
    return l->sign * (y[l->index] - l->level);
}

/* Integrate the sleeve from y0 over (0, tau_max]; stop at the first level crossing. Returns
 * the crossing's index in `levels` (its time in *tau_out, the state there in y_out) or -1
 * (y_out at tau_max). A moving sleeve only: callers handle a sleeve at rest against a stop. */
static int sleeve_run(const CamtPlantParams *p, SleeveDrive *d, const double *y0,
                      double tau_max, const SleeveLevel *levels, int n_levels, double *tau_out,
                      double *y_out)
{
    int n = (int)ceil(tau_max / SLEEVE_DT - 1e-9), k, j, i;
    double dt, y[SL_N], y1[SL_N];
    if (n < 1) n = 1;
    dt = tau_max / n;
    memcpy(y, y0, sizeof y);
    for (k = 0; k < n; ++k) {
        double t0 = k * dt;
        int hit = -1;
        double sigma_hit = 0.0;
        rk4_step(p, d, t0, dt, y, y1);
        for (j = 0; j < n_levels; ++j) {
            if (level_value(&levels[j], y) > 0.0 && level_value(&levels[j], y1) <= 0.0) {
                double lo = 0.0, hi = dt, yt[SL_N];
                for (i = 0; i < 200 && hi - lo > 4e-16 * fmax(t0 + hi, 1e-300); ++i) {
                    double mid = 0.5 * (lo + hi);
                    if (mid == lo || mid == hi) break;
                    rk4_step(p, d, t0, mid, y, yt);
                    if (level_value(&levels[j], yt) > 0.0)
                        lo = mid;
                    else
                        hi = mid;
                }
                if (hit < 0 || hi < sigma_hit) {
                    hit = j;
                    sigma_hit = hi;
                }
            }
        }
        if (hit >= 0) {
            rk4_step(p, d, t0, sigma_hit, y, y_out);
            *tau_out = k == n - 1 && sigma_hit >= dt ? tau_max : t0 + sigma_hit;
            return hit;
        }
        memcpy(y, y1, sizeof y);
    }
    memcpy(y_out, y, sizeof y);
    *tau_out = tau_max;
    return -1;
}

/* ---- the two angles θ2, θ3 over a (sub)step: rows r with θ(τ) − θ(0) = r·z(0) */

static void angle_rows(const CamtModeModel *model, double tau, double rows[2][CAMT_N_AUG])
{
    enum { n = CAMT_N_AUG + 2 };
    double F[n * n], E[n * n];
    int i, j;
    memset(F, 0, sizeof F);
    for (i = 0; i < CAMT_N_AUG; ++i)
        for (j = 0; j < CAMT_N_AUG; ++j) F[i * n + j] = model->F[i * CAMT_N_AUG + j] * tau;
    if (model->closed)
        F[CAMT_N_AUG * n + CAMT_W3] = model->ratio * tau;
    else
        F[CAMT_N_AUG * n + CAMT_W2] = tau;
    F[(CAMT_N_AUG + 1) * n + CAMT_W3] = tau;
    camt_expm(n, F, E);
    for (i = 0; i < 2; ++i)
        for (j = 0; j < CAMT_N_AUG; ++j) rows[i][j] = E[(CAMT_N_AUG + i) * n + j];
}

static void step_angle_rows(CamtPlant *m, int mode, double h, double t, double rows[2][CAMT_N_AUG])
{
    if (m->angle_h[mode] != h && !same_step(h, m->angle_h[mode], t)) {
        angle_rows(model_of(m, mode), h, m->angle_rows[mode]);
        m->angle_h[mode] = h;
    }
    memcpy(rows, m->angle_rows[mode], sizeof m->angle_rows[mode]);
}

/* δ_g += (Δθ2 − i_g Δθ3)/i1(g), reduced to [0, pitch) */
static void advance_dog_angles(CamtPlant *m, CamtEngagement *e, double d2, double d3)
{
    double pitch = pitch_of(&m->p);
    int g;
    for (g = 1; g <= m->n_gears; ++g) {
        double d = e->dog_angle[g - 1] + (d2 - m->ratios[g] * d3) / m->p.gear_ratios[g - 1];
        d = fmod(d, pitch);
        if (d < 0.0) d += pitch;
        e->dog_angle[g - 1] = d;
    }
}

/* ---- what the force model decided at a (sub)step start */

typedef struct {
    int mode;
    double T_syn;     /* the torque in the cone slot: cone friction or the chamfer's */
    int chamfer;      /* 1: T_syn is the chamfer's (its work is the actuator's) */
    int moving;       /* the sleeve moves (RK4) */
    int stuck;        /* engaged and held by the flanks, pulling with |net| */
    double net;       /* F_act − F_det of a stuck sleeve [N] */
    double x_ref;
    double w0;        /* u of the sleeve's gear at the start (tips and gap phases) */
    double P;         /* the axial force on the cone, held over the sub-step [N] */
} ForceResolved;

static double u_of(const CamtPlant *m, const CamtEngagement *e, int side)
{
    return side ? reduce_angle(e->dog_angle[side - 1], pitch_of(&m->p)) : 0.0;
}

/* Classify the tips contact at u: window, flat or chamfer. */
static int tips_phase(const CamtPlantParams *p, double u)
{
    double pitch = pitch_of(p);
    if (fabs(u) < 0.5 * p->teeth_backlash) return CAMT_PHASE_IN_TEETH;
    if (fabs(u) > 0.5 * (pitch - p->flat_tip_width)) return CAMT_PHASE_BLOCKED;
    return CAMT_PHASE_INDEXING;
}

static void sleeve_stop(const CamtPlantParams *p, CamtSleeve *sl, CamtEngagement *e, double x)
{
    e->sleeve_loss += 0.5 * p->sleeve_mass * sl->velocity * sl->velocity;
    sl->position = x;
    sl->velocity = 0.0;
}

/* The cone pressed with P (PHYSICS.md §2, §7): a locked cone slips out above its static
 * capacity; a slipping one locks at once when the slip is within the tolerance and the
 * holding torque within the capacity, else it slips (r->T_syn). On the cone (phase CONE) a
 * locked cone lets the ring index when the holding torque is below the ring's capacity:
 * the sleeve then passes on, the cone still pressed (and locked) until the teeth tips. */
static void cone_resolve(CamtPlant *m, CamtSleeve *sl, CamtEngagement *e, double *z, double P,
                         double t, EventLog *log, double *lock_loss, int last_kind, int *phase,
                         ForceResolved *r)
{
    const CamtPlantParams *p = &m->p;
    int side = sl->side;
    double ratio = m->ratios[side];
    double lam = dot(m->lambda_rows[side], z, CAMT_N_AUG);
    double cap = m->cone_static * P;
    if (sl->cone_locked && fabs(lam) > cap) {
        sl->cone_locked = 0;
        log_event(log, t, CAMT_EVENT_CONE_SLIP, side, lam);
        last_kind = CAMT_EVENT_CONE_SLIP;
    }
    if (!sl->cone_locked) {
        double slip = z[CAMT_W2] - ratio * z[CAMT_W3];
        int can_lock = fabs(lam) < cap && last_kind != CAMT_EVENT_CONE_SLIP;
        if (fabs(slip) <= p->lock_slip_tolerance && can_lock) {
            double w3, loss;
            camt_lock_momentum(p, z, ratio, &w3, &loss);
            z[CAMT_W3] = w3;
            z[CAMT_W2] = ratio * w3;
            *lock_loss += loss;
            sl->cone_locked = 1;
            log_event(log, t, CAMT_EVENT_LOCK, side, slip);
            lam = dot(m->lambda_rows[side], z, CAMT_N_AUG);
        } else {
            double direction = fabs(slip) > p->lock_slip_tolerance ? slip : lam;
            r->T_syn = copysign(m->cone_dynamic * P, direction);
            return;
        }
    }
    if (*phase == CAMT_PHASE_CONE && fabs(lam) < ring_capacity(m, P)) {
        e->ring_passed = 1.0;
        *phase = CAMT_PHASE_FREE;
        log_event(log, t, CAMT_EVENT_RING, side, lam);
    }
}

static void force_resolve(CamtPlant *m, CamtSleeve *sl, CamtEngagement *e, double *z, int gear,
                          double F_lim, double t, EventLog *log, double *lock_loss,
                          int last_kind, ForceResolved *r)
{
    int after_pull_out = last_kind == CAMT_EVENT_PULL_OUT;
    const CamtPlantParams *p = &m->p;
    int phase = (int)e->phase, side;
    double x_e = p->sleeve_travel;
    /* side selection: through neutral only (one sleeve serves every gear) */
    if (sl->side != 0 && gear != sl->side && gear != 0 && phase == CAMT_PHASE_FREE &&
        sl->position <= p->neutral_tolerance) {
        sl->side = gear;
        sl->position = -sl->position;
        sl->velocity = -sl->velocity;
        e->ring_passed = 0.0;
    }
    if (sl->side == 0 && gear != 0) {
        sl->side = gear;
        e->ring_passed = 0.0;
    }
    side = sl->side;
    r->x_ref = (side != 0 && gear == side && F_lim > 0.0) ? x_e : 0.0;
    r->T_syn = 0.0;
    r->chamfer = 0;
    r->stuck = 0;
    r->net = 0.0;
    r->P = 0.0;
    r->w0 = u_of(m, e, side);
    if (phase == CAMT_PHASE_FREE && e->ring_passed != 0.0 && r->x_ref == 0.0 &&
        sl->position < p->free_fly_gap)
        e->ring_passed = 0.0; /* back behind the ring: it blocks again next time */
    if (phase == CAMT_PHASE_FREE && side && e->ring_passed == 0.0 && r->x_ref > 0.0 &&
        sl->position >= p->free_fly_gap) {
        sleeve_stop(p, sl, e, p->free_fly_gap);
        phase = CAMT_PHASE_CONE;
    }
    if (phase == CAMT_PHASE_CONE && r->x_ref == 0.0) phase = CAMT_PHASE_FREE;
    if (phase == CAMT_PHASE_CONE) {
        r->P = actuator_force(p, r->x_ref, F_lim, sl->position, 0.0);
        cone_resolve(m, sl, e, z, r->P, t, log, lock_loss, last_kind, &phase, r);
    } else if (phase == CAMT_PHASE_FREE && side && e->ring_passed != 0.0 && r->x_ref > 0.0 &&
               sl->position < p->teeth_position) {
        /* passing the indexed ring: the cone is still pressed until the teeth tips */
        r->P = actuator_force(p, r->x_ref, F_lim, sl->position, sl->velocity);
        if (r->P > 0.0)
            cone_resolve(m, sl, e, z, r->P, t, log, lock_loss, last_kind, &phase, r);
        else
            sl->cone_locked = 0;
    } else {
        sl->cone_locked = 0;
    }
    if (phase == CAMT_PHASE_BLOCKED || phase == CAMT_PHASE_INDEXING) {
        double F = actuator_force(p, r->x_ref, F_lim, sl->position, 0.0);
        if (r->x_ref == 0.0 || F <= 0.0) {
            phase = CAMT_PHASE_FREE;
        } else {
            /* the phase changes by located events only: at a zone border u is there to
             * round-off, and classifying it again would undo the event */
            if (phase == CAMT_PHASE_INDEXING) {
                /* toward the window at u = 0: u > 0 is pushed down, and δ' < 0 (ω2 − i ω3 < 0)
                 * needs T_SYN > 0 (J2 ω2' = −T1 − T_SYN) */
                double T_ring = F * p->teeth_radius / tan(p->chamfer_angle);
                r->T_syn = copysign(T_ring / p->gear_ratios[side - 1], r->w0);
                r->chamfer = 1;
            }
        }
    }
    if (phase == CAMT_PHASE_IN_TEETH && sl->position < p->teeth_position) phase = CAMT_PHASE_FREE;
    if (phase == CAMT_PHASE_ENGAGED) {
        double lam = dot(m->lambda_rows[side], z, CAMT_N_AUG);
        double hold = hold_factor(p) * fabs(lam);
        if (sl->velocity == 0.0) {
            double net = actuator_force(p, r->x_ref, F_lim, sl->position, 0.0) -
                         detent_force(p, sl->position);
            int at_stop = sl->position >= x_e && net >= 0.0;
            /* right after a located pull-out the balance is an equality to round-off: slide */
            if (at_stop || (fabs(net) <= hold && !after_pull_out)) {
                r->stuck = 1;
                r->net = at_stop ? 0.0 : net;
            } else if (net < 0.0 && !after_pull_out) {
                log_event(log, t, CAMT_EVENT_PULL_OUT, side, lam);
            }
        }
    }
    e->phase = phase;
    sl->meshed = phase == CAMT_PHASE_ENGAGED;
    if (sl->meshed) sl->cone_locked = 0;
    r->mode = mode_index(sl->meshed || sl->cone_locked, side);
    r->moving = !(phase == CAMT_PHASE_CONE || phase == CAMT_PHASE_BLOCKED ||
                  phase == CAMT_PHASE_INDEXING || r->stuck);
    if (r->moving && sl->velocity == 0.0) {
        /* at rest where nothing pushes: at the target, or against the end stop */
        double F = actuator_force(p, r->x_ref, F_lim, sl->position, 0.0) -
                   detent_force(p, sl->position);
        if (F == 0.0 || (sl->position >= x_e && F > 0.0)) r->moving = 0;
    }
}

/* A located candidate event of a sub-step. */
typedef struct {
    double tau;
    int kind; /* logged kind, or SLIP_ZERO; NO_EVENT: none */
    int sleeve_event;
} Candidate;

static void consider(Candidate *c, double tau, int kind)
{
    if (c->kind == NO_EVENT || tau < c->tau) {
        c->tau = tau;
        c->kind = kind;
        c->sleeve_event = 0;
    }
}

/* g(τ) = c2·Δθ2(τ) + c3·Δθ3(τ) + offset: a level of the dog angles δ (angle_rows) */
typedef struct {
    const CamtModeModel *model;
    const double *z0;
    double c2, c3, offset;
} AngleLevel;

static double angle_level(const void *context, double tau)
{
    const AngleLevel *l = context;
    double rows[2][CAMT_N_AUG];
    angle_rows(l->model, tau, rows);
    return l->c2 * dot(rows[0], l->z0, CAMT_N_AUG) + l->c3 * dot(rows[1], l->z0, CAMT_N_AUG) +
           l->offset;
}

/* the first crossing of a δ level (illinois on angle_level) */
static double locate_angle(const CamtModeModel *model, double c2, double c3, double offset,
                           const double *z0, double g0, double g1, double tau_max)
{
    const AngleLevel level = {model, z0, c2, c3, offset};
    return illinois(angle_level, &level, g0, g1, tau_max);
}

/* The δ events of the phase: levels of u (relative to u0 = r->w0, unwrapped in the step) */
static void angle_events(CamtPlant *m, const CamtSleeve *sl, const CamtEngagement *e,
                         const ForceResolved *r, const CamtModeModel *model, const double *z0,
                         const double rows_end[2][CAMT_N_AUG], double tau_max, Candidate *c)
{
    const CamtPlantParams *p = &m->p;
    int phase = (int)e->phase, side = sl->side, k, n = 0;
    double levels[2], signs[2];
    int kinds[2];
    double pitch = pitch_of(p), half_b = 0.5 * p->teeth_backlash;
    double edge = 0.5 * (pitch - p->flat_tip_width), u0 = r->w0, c2, c3, du_end;
    if (!side) return;
    if (phase == CAMT_PHASE_INDEXING) {
        double s = u0 > 0.0 ? 1.0 : -1.0;
        /* into the window (|u| falls to b/2) or onto the flat tip (|u| rises to edge) */
        kinds[n] = CAMT_EVENT_ENTER; levels[n] = s * half_b; signs[n++] = s;
        kinds[n] = CAMT_EVENT_TOOTH_ON_TOOTH; levels[n] = s * edge; signs[n++] = -s;
    } else if (phase == CAMT_PHASE_BLOCKED) {
        double s = u0 > 0.0 ? 1.0 : -1.0;
        /* off the flat zone back onto this chamfer, or across ±p/2 onto the next tooth's */
        kinds[n] = CAMT_EVENT_INDEXING; levels[n] = s * edge; signs[n++] = s;
        kinds[n] = CAMT_EVENT_INDEXING; levels[n] = s * (pitch - edge); signs[n++] = -s;
    } else if (phase == CAMT_PHASE_IN_TEETH) {
        kinds[n] = CAMT_EVENT_IMPACT; levels[n] = half_b; signs[n++] = -1.0;
        kinds[n] = CAMT_EVENT_IMPACT; levels[n] = -half_b; signs[n++] = 1.0;
    } else {
        return;
    }
    /* u(τ) − u0 = (Δθ2 − i Δθ3)/i1 */
    c2 = 1.0 / p->gear_ratios[side - 1];
    c3 = -m->ratios[side] / p->gear_ratios[side - 1];
    du_end = c2 * dot(rows_end[0], z0, CAMT_N_AUG) + c3 * dot(rows_end[1], z0, CAMT_N_AUG);
    for (k = 0; k < n; ++k) {
        /* g = sign·(u − level): > 0 before */
        double g0 = signs[k] * (u0 - levels[k]);
        double g1 = signs[k] * (u0 + du_end - levels[k]);
        if (g0 > 0.0 && g1 <= 0.0) {
            double tau = locate_angle(model, signs[k] * c2, signs[k] * c3,
                                      signs[k] * (u0 - levels[k]), z0, g0, g1, tau_max);
            consider(c, tau, kinds[k]);
        }
    }
}

/* The sleeve levels of the phase */
static int sleeve_levels(const CamtPlant *m, const CamtSleeve *sl, const CamtEngagement *e,
                         const ForceResolved *r, SleeveLevel *lv)
{
    const CamtPlantParams *p = &m->p;
    int phase = (int)e->phase, n = 0;
    double x = sl->position;
    if (!r->moving) return 0;
    if (phase == CAMT_PHASE_FREE) {
        if (sl->side && r->x_ref > 0.0 && e->ring_passed == 0.0 && x < p->free_fly_gap) {
            SleeveLevel l = {CAMT_EVENT_CONTACT, SL_X, p->free_fly_gap, -1.0};
            lv[n++] = l;
        }
        if (sl->side && e->ring_passed != 0.0 && x < p->teeth_position) {
            SleeveLevel l = {CAMT_EVENT_TIPS, SL_X, p->teeth_position, -1.0};
            lv[n++] = l;
        }
        if (r->x_ref == 0.0 && x > p->neutral_tolerance) {
            SleeveLevel l = {CAMT_EVENT_NEUTRAL, SL_X, p->neutral_tolerance, 1.0};
            lv[n++] = l;
        }
    } else if (phase == CAMT_PHASE_IN_TEETH || phase == CAMT_PHASE_ENGAGED) {
        SleeveLevel stop = {CAMT_EVENT_STOP, SL_X, p->sleeve_travel, -1.0};
        SleeveLevel out = {CAMT_EVENT_UNMESH, SL_X, p->teeth_position, 1.0};
        if (x < p->sleeve_travel) lv[n++] = stop;
        lv[n++] = out;
        if (phase == CAMT_PHASE_ENGAGED && sl->velocity != 0.0) {
            SleeveLevel stick = {CAMT_EVENT_STICK, SL_V, 0.0, sl->velocity > 0.0 ? 1.0 : -1.0};
            lv[n++] = stick;
        }
    }
    return n;
}

/* The state right after an event (z may change: impact) */
static void force_apply(CamtPlant *m, int kind, CamtSleeve *sl, CamtEngagement *e, double *z,
                        double P, double t, EventLog *log, double *lock_loss)
{
    const CamtPlantParams *p = &m->p;
    int side = sl->side;
    double ratio = side ? m->ratios[side] : 0.0;
    switch (kind) {
    case SLIP_ZERO: {
        double lam = dot(m->lambda_rows[side], z, CAMT_N_AUG);
        if (fabs(lam) < m->cone_static * P) {
            double slip = z[CAMT_W2] - ratio * z[CAMT_W3], w3, loss;
            camt_lock_momentum(p, z, ratio, &w3, &loss);
            z[CAMT_W3] = w3;
            z[CAMT_W2] = ratio * w3;
            *lock_loss += loss;
            sl->cone_locked = 1;
            log_event(log, t, CAMT_EVENT_LOCK, side, slip);
            lam = dot(m->lambda_rows[side], z, CAMT_N_AUG);
            if (e->phase == CAMT_PHASE_CONE && fabs(lam) < ring_capacity(m, P)) {
                e->ring_passed = 1.0;
                e->phase = CAMT_PHASE_FREE;
                log_event(log, t, CAMT_EVENT_RING, side, lam);
            }
        } else {
            log_event(log, t, CAMT_EVENT_SLIP_REVERSAL, side, lam);
        }
        break;
    }
    case CAMT_EVENT_CONE_SLIP:
        log_event(log, t, kind, side, dot(m->lambda_rows[side], z, CAMT_N_AUG));
        sl->cone_locked = 0;
        break;
    case CAMT_EVENT_RING:
        log_event(log, t, kind, side, dot(m->lambda_rows[side], z, CAMT_N_AUG));
        e->ring_passed = 1.0;
        e->phase = CAMT_PHASE_FREE;
        break;
    case CAMT_EVENT_CONTACT:
        log_event(log, t, kind, side, sl->position);
        sleeve_stop(p, sl, e, p->free_fly_gap);
        e->phase = CAMT_PHASE_CONE;
        break;
    case CAMT_EVENT_TIPS: {
        double u = u_of(m, e, side);
        int next = tips_phase(p, u);
        sl->cone_locked = 0; /* past the ring: the cone is released */
        log_event(log, t, kind, side, u);
        if (next != CAMT_PHASE_IN_TEETH) {
            sleeve_stop(p, sl, e, p->teeth_position);
            log_event(log, t, next == CAMT_PHASE_BLOCKED ? CAMT_EVENT_TOOTH_ON_TOOTH
                                                         : CAMT_EVENT_INDEXING, side, u);
        } else {
            sl->position = p->teeth_position;
        }
        e->phase = next;
        break;
    }
    case CAMT_EVENT_ENTER:
    case CAMT_EVENT_TOOTH_ON_TOOTH:
    case CAMT_EVENT_INDEXING:
        log_event(log, t, kind, side, u_of(m, e, side));
        e->phase = kind == CAMT_EVENT_ENTER ? CAMT_PHASE_IN_TEETH
                   : kind == CAMT_EVENT_INDEXING ? CAMT_PHASE_INDEXING
                                                 : CAMT_PHASE_BLOCKED;
        break;
    case CAMT_EVENT_IMPACT: {
        double slip = z[CAMT_W2] - ratio * z[CAMT_W3], w3, loss;
        camt_lock_momentum(p, z, ratio, &w3, &loss);
        z[CAMT_W3] = w3;
        z[CAMT_W2] = ratio * w3;
        e->impact_loss += loss;
        log_event(log, t, kind, side, slip);
        e->phase = CAMT_PHASE_ENGAGED;
        break;
    }
    case CAMT_EVENT_STOP:
        log_event(log, t, kind, side, sl->velocity);
        sleeve_stop(p, sl, e, p->sleeve_travel);
        break;
    case CAMT_EVENT_UNMESH:
        log_event(log, t, kind, side, sl->position);
        sl->position = p->teeth_position;
        e->phase = CAMT_PHASE_FREE;
        break;
    case CAMT_EVENT_STICK:
        log_event(log, t, kind, side, dot(m->lambda_rows[side], z, CAMT_N_AUG));
        sl->velocity = 0.0;
        break;
    case CAMT_EVENT_PULL_OUT:
        break; /* logged at the resolution that lets the sleeve slide */
    case CAMT_EVENT_NEUTRAL:
        log_event(log, t, kind, side, sl->position);
        sl->position = p->neutral_tolerance;
        break;
    default:
        break;
    }
    sl->meshed = e->phase == CAMT_PHASE_ENGAGED;
}

/* The force model's step: sub-steps between located events. flows: the driveline's; the
 * sleeve's energies go into *e. */
static CamtStatus force_integrate(CamtPlant *m, double *z, CamtSleeve *sleeve_io,
                                  CamtEngagement *e, int gear, double F_lim, double t, double h,
                                  double *flows, double *lock_out, EventLog *log)
{
    const CamtPlantParams *p = &m->p;
    CamtSleeve sl = *sleeve_io;
    double elapsed = 0.0, lock_loss = 0.0;
    double z_end[CAMT_N_AUG], z_tmp[CAMT_N_AUG], f[CAMT_N_FLOW_ROWS];
    double phi[CAMT_N_AUG * CAMT_N_AUG], rows[2][CAMT_N_AUG];
    int have_flows = 0, iteration, finished = 0, k, last_kind = NO_EVENT;
    ForceResolved r;
    for (iteration = 0; iteration < CAMT_PLANT_MAX_SUBSTEPS; ++iteration) {
        const CamtModeModel *model;
        const CamtPlantStepCache *full = NULL;
        double remaining = h - elapsed, y0[SL_N], y_end[SL_N];
        Candidate c;
        SleeveDrive drive;
        SleeveLevel lv[4];
        int n_lv, have_f = 0, hit;
        double tau_s;
        force_resolve(m, &sl, e, z, gear, F_lim, t + elapsed, log, &lock_loss, last_kind, &r);
        z[CAMT_Z_U + CAMT_U_TSYN] = r.T_syn;
        model = model_of(m, r.mode);
        if (elapsed == 0.0) {
            full = step_of(m, r.mode, h, t);
            advance_cached(full, z, z_end, f);
            have_f = 1;
            step_angle_rows(m, r.mode, h, t, rows);
        } else {
            camt_mode_transition(model, remaining, phi);
            matvec(phi, z, z_end);
            angle_rows(model, remaining, rows);
        }
        c.kind = NO_EVENT;
        c.tau = remaining;
        c.sleeve_event = 0;
        /* driveline events, linear in z */
        if (r.T_syn != 0.0 && !r.chamfer) { /* the cone slips: slip zero */
            double sign = copysign(1.0, r.T_syn), row[CAMT_N_AUG];
            double g0, g1;
            memset(row, 0, sizeof row);
            row[CAMT_W2] = sign;
            row[CAMT_W3] = -sign * m->ratios[sl.side];
            g0 = dot(row, z, CAMT_N_AUG);
            g1 = dot(row, z_end, CAMT_N_AUG);
            if (g0 > 0.0 && g1 <= 0.0) consider(&c, locate(model, row, 0.0, z, g0, g1, remaining), SLIP_ZERO);
        }
        if (sl.cone_locked) { /* slip-out above the static capacity; the ring indexes
                               * when the holding torque falls below its capacity */
            const double *lam = m->lambda_rows[sl.side];
            double caps[2] = {m->cone_static * r.P, ring_capacity(m, r.P)}, row[CAMT_N_AUG];
            int s, which;
            for (which = 0; which < (e->phase == CAMT_PHASE_CONE ? 2 : 1); ++which)
                for (s = -1; s <= 1; s += 2) {
                    /* slip-out: cap − s λ falls to 0; index: s λ − cap falls to 0 */
                    double sign = which == 0 ? -1.0 : 1.0, off = -sign * caps[which], g0, g1;
                    for (k = 0; k < CAMT_N_AUG; ++k) row[k] = sign * s * lam[k];
                    g0 = dot(row, z, CAMT_N_AUG) + off;
                    g1 = dot(row, z_end, CAMT_N_AUG) + off;
                    if (g0 > 0.0 && g1 <= 0.0)
                        consider(&c, locate(model, row, off, z, g0, g1, remaining),
                                 which == 0 ? CAMT_EVENT_CONE_SLIP : CAMT_EVENT_RING);
                }
        }
        if (r.stuck && r.net != 0.0) { /* the hold gives way when |λ| < |net| / f */
            double limit = fabs(r.net) / hold_factor(p), row[CAMT_N_AUG];
            const double *lam = m->lambda_rows[sl.side];
            int s;
            for (s = -1; s <= 1; s += 2) {
                double g0, g1;
                for (k = 0; k < CAMT_N_AUG; ++k) row[k] = s * lam[k];
                g0 = dot(row, z, CAMT_N_AUG) - limit;
                g1 = dot(row, z_end, CAMT_N_AUG) - limit;
                if (g0 > 0.0 && g1 <= 0.0)
                    consider(&c, locate(model, row, -limit, z, g0, g1, remaining),
                             CAMT_EVENT_PULL_OUT);
            }
        }
        angle_events(m, &sl, e, &r, model, z, rows, remaining, &c);
        /* the sleeve */
        y0[SL_X] = sl.position;
        y0[SL_V] = sl.velocity;
        y0[SL_WORK] = 0.0;
        y0[SL_LOSS] = 0.0;
        drive.x_ref = r.x_ref;
        drive.F_lim = F_lim;
        drive.sliding = e->phase == CAMT_PHASE_ENGAGED && r.moving;
        drive.direction = sl.velocity > 0.0 ? 1.0 : sl.velocity < 0.0 ? -1.0
                          : (r.x_ref > sl.position ? 1.0 : -1.0);
        drive.model = model;
        drive.z0 = z;
        drive.lambda_row = sl.side ? m->lambda_rows[sl.side] : m->lambda_rows[0];
        drive.lam0 = dot(drive.lambda_row, z, CAMT_N_AUG);
        drive.tau0_cache = -1.0;
        drive.lam_cache = 0.0;
        n_lv = sleeve_levels(m, &sl, e, &r, lv);
        memcpy(y_end, y0, sizeof y0);
        if (r.moving) {
            hit = sleeve_run(p, &drive, y0, c.tau, lv, n_lv, &tau_s, y_end);
            if (hit >= 0 && (c.kind == NO_EVENT || tau_s <= c.tau)) {
                c.tau = tau_s;
                c.kind = lv[hit].kind;
                c.sleeve_event = 1;
            } else if (hit >= 0) {
                /* a driveline event first: the sleeve up to it */
                sleeve_run(p, &drive, y0, c.tau, lv, 0, &tau_s, y_end);
            }
        }
        /* advance the driveline to c.tau */
        if (c.kind == NO_EVENT) {
            if (!have_f) {
                camt_step_matrices(model, remaining, &m->scratch, &m->van_loan);
                camt_advance_with_flows(&m->scratch, z, z_tmp, f);
            }
        } else if (full != NULL && c.tau >= h) {
            advance_cached(full, z, z_end, f);
        } else {
            camt_step_matrices(model, c.tau, &m->scratch, &m->van_loan);
            camt_advance_with_flows(&m->scratch, z, z_end, f);
            angle_rows(model, c.tau, rows);
        }
        if (r.chamfer) { /* the chamfer's work is the actuator's, not a loss */
            e->actuator_work -= f[CAMT_FLOW_CONE_SLIP];
            f[CAMT_FLOW_DISSIPATED] -= f[CAMT_FLOW_CONE_SLIP];
            f[CAMT_FLOW_CONE_SLIP] = 0.0;
        }
        add_flows(flows, f, &have_flows);
        advance_dog_angles(m, e, dot(rows[0], z, CAMT_N_AUG), dot(rows[1], z, CAMT_N_AUG));
        memcpy(z, z_end, sizeof z_end);
        if (r.moving) {
            sl.position = y_end[SL_X];
            sl.velocity = y_end[SL_V];
            e->actuator_work += y_end[SL_WORK];
            e->sleeve_loss += y_end[SL_LOSS];
        }
        e->actuator_force = actuator_force(p, r.x_ref, F_lim, sl.position, sl.velocity);
        if (c.kind == NO_EVENT) {
            finished = 1;
            break;
        }
        elapsed = c.tau >= remaining ? h : elapsed + c.tau;
        last_kind = c.kind;
        if (c.kind == CAMT_EVENT_PULL_OUT) {
            /* the next resolution lets it slide and logs the pull-out */
            log_event(log, t + elapsed, CAMT_EVENT_PULL_OUT, sl.side,
                      dot(m->lambda_rows[sl.side], z, CAMT_N_AUG));
        } else {
            force_apply(m, c.kind, &sl, e, z, r.P, t + elapsed, log, &lock_loss);
        }
        if (elapsed >= h) {
            finished = 1;
            break;
        }
    }
    if (!finished || log->overflow) {
        R(tt, t);
        R(hh, h);
        snprintf(m->message, CAMT_MESSAGE_SIZE,
                 "more than %d mode events in the step at t = %s s (h = %s s): the engagement "
                 "chatters", CAMT_PLANT_MAX_SUBSTEPS, tt, hh);
        return CAMT_BAD_STATE;
    }
    *sleeve_io = sl;
    *lock_out = lock_loss;
    return CAMT_OK;
}

/* ------------------------------------------------------------------ step */

static CamtStatus validate(CamtPlant *m, double t, double h, const double *u)
{
    const char *names[3] = {"motor_voltage", "sleeve_force", "road_grade"};
    const double values[3] = {u[V_IN], u[FORCE_IN], u[GRADE_IN]};
    double V = u[V_IN], force = u[FORCE_IN], grade = u[GRADE_IN], gear = u[GEAR_IN];
    double now = m->s.time;
    int k;
    char tt[40]; /* repr of t, written on the error paths only */
    if (!isfinite(t)) {
        camt_format_double(tt, sizeof tt, t);
        snprintf(m->message, CAMT_MESSAGE_SIZE, "step time t = %s s is not a finite number", tt);
        return CAMT_BAD_INPUT;
    }
    if (!isfinite(h) || h <= 0) {
        R(hh, h);
        snprintf(m->message, CAMT_MESSAGE_SIZE, "step size h = %s s must be a finite number > 0",
                 hh);
        return CAMT_BAD_INPUT;
    }
    if (fabs(t - now) > CAMT_PLANT_TIME_TOLERANCE * fmax(1.0, fabs(now))) {
        camt_format_double(tt, sizeof tt, t);
        R(nn, now);
        snprintf(m->message, CAMT_MESSAGE_SIZE,
                 "step time t = %s s %s: the plant is at t = %s s (each step must start where "
                 "the last one ended)", tt, t < now ? "goes backwards" : "skips ahead", nn);
        return CAMT_BAD_INPUT;
    }
    for (k = 0; k < 3; ++k) {
        if (!isfinite(values[k])) {
            camt_format_double(tt, sizeof tt, t);
            R(vv, values[k]);
            snprintf(m->message, CAMT_MESSAGE_SIZE,
                     "input %s = %s at t = %s s is not a finite number", names[k], vv, tt);
            return CAMT_BAD_INPUT;
        }
    }
    if (fabs(V) > m->p.V_dc) {
        camt_format_double(tt, sizeof tt, t);
        R(vv, V);
        R(vdc, m->p.V_dc);
        snprintf(m->message, CAMT_MESSAGE_SIZE,
                 "input motor_voltage = %s V at t = %s s exceeds the supply: |V| must be <= "
                 "V_dc = %s V (the controller must limit its voltage)", vv, tt, vdc);
        return CAMT_BAD_INPUT;
    }
    if (force < 0.0) {
        camt_format_double(tt, sizeof tt, t);
        R(ff, force);
        snprintf(m->message, CAMT_MESSAGE_SIZE, "input sleeve_force = %s N at t = %s s must be >= 0",
                 ff, tt);
        return CAMT_BAD_INPUT;
    }
    if (!(fabs(grade) < HALF_PI)) {
        camt_format_double(tt, sizeof tt, t);
        R(gg, grade);
        snprintf(m->message, CAMT_MESSAGE_SIZE,
                 "input road_grade = %s rad at t = %s s must be in (-pi/2, pi/2)", gg, tt);
        return CAMT_BAD_INPUT;
    }
    if (!(isfinite(gear) && gear == floor(gear) && gear >= 0.0 && gear <= m->n_gears)) {
        camt_format_double(tt, sizeof tt, t);
        char gg[40];
        repr_number(gear, gg, sizeof gg);
        snprintf(m->message, CAMT_MESSAGE_SIZE,
                 "input gear_select = %s at t = %s s is not a gear: expected an integer in 0..%d "
                 "(0 = neutral)", gg, tt, m->n_gears);
        return CAMT_BAD_INPUT;
    }
    return CAMT_OK;
}

CamtStatus camt_plant_step(CamtPlant *m, double t, double h, const double inputs[CAMT_PLANT_N_INPUTS])
{
    const CamtPlantParams *p = &m->p;
    double V, force, grade, T_grade, a0, v0, lock_loss = 0.0;
    double z[CAMT_N_AUG], z_out[CAMT_N_AUG], flows[CAMT_N_FLOW_ROWS];
    double x_new[CAMT_N_STATES];
    CamtSleeve sleeve;
    CamtEngagement eng;
    CamtStatus status;
    EventLog log;
    int gear, k;
    status = validate(m, t, h, inputs);
    if (status != CAMT_OK) return status;
    V = inputs[V_IN];
    gear = (int)inputs[GEAR_IN];
    force = inputs[FORCE_IN];
    grade = inputs[GRADE_IN];
    v0 = m->outputs[CAMT_PLANT_OUT_VEHICLE_SPEED];
    if (grade == m->s.inputs[GRADE_IN]) {
        T_grade = m->T_grade;
        a0 = m->outputs[CAMT_PLANT_OUT_VEHICLE_ACCELERATION];
    } else {
        T_grade = camt_grade_torque(p, grade);
        a0 = vehicle_acceleration(p, m->s.x, T_grade + camt_resistance_torque(p, v0, grade));
    }
    memcpy(z, m->s.x, sizeof m->s.x);
    z[CAMT_Z_U + CAMT_U_V] = V;
    z[CAMT_Z_U + CAMT_U_TSYN] = 0.0;
    z[CAMT_Z_U + CAMT_U_TGRADE] = T_grade;
    z[CAMT_Z_U + CAMT_U_TRES] = camt_resistance_torque(p, v0, grade);
    z[CAMT_Z_SLOPE] = camt_resistance_torque_slope(p, v0, grade) * a0;
    sleeve = m->s.sleeve;
    log.n = 0;
    log.list = m->events;
    log.overflow = 0;
    eng = m->s.eng;
    if (force_model(p)) {
        status = force_integrate(m, z, &sleeve, &eng, gear, force, t, h, flows, &lock_loss, &log);
        if (status != CAMT_OK) {
            m->n_events = 0;
            return status;
        }
    } else if (m->quiet_valid && sleeve_equal(&sleeve, &m->quiet_sleeve) && gear == m->quiet_gear &&
        force == m->quiet_force && (h == m->quiet_h || same_step(h, m->quiet_h, t))) {
        advance_cached(step_of(m, m->quiet_mode, h, t), z, z_out, flows);
        memcpy(z, z_out, sizeof z);
    } else {
        status = integrate(m, z, &sleeve, gear, force, t, h, flows, &lock_loss, &log);
        if (status != CAMT_OK) {
            m->n_events = 0;
            return status;
        }
    }
    memcpy(x_new, z, sizeof x_new);
    if (coupled(&sleeve)) x_new[CAMT_W2] = m->ratios[sleeve.side] * x_new[CAMT_W3];
    for (k = 0; k < CAMT_N_STATES; ++k) {
        if (!isfinite(x_new[k])) {
            R(tt, t);
            R(hh, h);
            snprintf(m->message, CAMT_MESSAGE_SIZE,
                     "non-finite state after the step at t = %s s (h = %s s)", tt, hh);
            m->n_events = 0;
            return CAMT_BAD_STATE;
        }
    }
    /* commit */
    memcpy(m->s.x, x_new, sizeof x_new);
    m->s.sleeve = sleeve;
    m->s.time = t + h;
    m->s.inputs[V_IN] = V;
    m->s.inputs[GEAR_IN] = (double)gear;
    m->s.inputs[FORCE_IN] = force;
    m->s.inputs[GRADE_IN] = grade;
    m->T_grade = T_grade;
    for (k = 0; k < CAMT_N_FLOW_ROWS; ++k) m->s.flows[k] += flows[k];
    m->s.lock_loss += lock_loss;
    m->s.cone_torque = z[CAMT_Z_U + CAMT_U_TSYN];
    if (force_model(p)) {
        m->s.eng = eng;
        if (eng.phase >= CAMT_PHASE_BLOCKED) m->s.cone_torque = 0.0; /* a chamfer's is no cone's */
    }
    m->n_events = log.n;
    if (log.n) {
        m->s.n_events += log.n;
        drop_caches(m);
    }
    make_outputs(m);
    return CAMT_OK;
}

int camt_plant_step_call(CamtPlant *m)
{
    double inputs[CAMT_PLANT_N_INPUTS];
    CamtStatus status;
    memcpy(inputs, m->call + 2, sizeof inputs);
    status = camt_plant_step(m, m->call[0], m->call[1], inputs);
    return status == CAMT_OK && m->n_events > 0 ? CAMT_PLANT_STEP_EVENTS : (int)status;
}
