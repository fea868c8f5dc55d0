/* Half-bump shift profiles (paper eqs 16–18 corrected, PHYSICS.md §3) and the automatic
 * shift schedule: the C of controller/profiles.py and controller/schedule.py.
 *
 *     ψ(s) = 1 (s <= 0),  e·exp(−1/(1 − s²)) (0 < s < 1),  0 (s >= 1)
 *
 * The exponent is clamped before exp (below −745 exp underflows to 0): no s gives NaN or an
 * overflow, and dψ/ds = −2s/(1 − s²)²·ψ is free of 0·inf. */
#include <math.h>

#include "controller.h"

/* math.e, written out: M_E is not ISO C. */
static const double E = 2.718281828459045;
static const double EXP_FLOOR = -745.0;

double camt_psi(double s) {
    if (s <= 0.0) return 1.0;
    if (s >= 1.0) return 0.0;
    if (s != s) return s;
    double x = -1.0 / (1.0 - s * s);
    if (x < EXP_FLOOR) return 0.0;
    return E * exp(x);
}

double camt_psi_and_slope(double s, double *slope) {
    *slope = 0.0;
    if (s <= 0.0) return 1.0;
    if (s >= 1.0) return 0.0;
    if (s != s) {
        *slope = s;
        return s;
    }
    double u = 1.0 - s * s;
    double x = -1.0 / u;
    if (x < EXP_FLOOR) return 0.0;
    double p = E * exp(x);
    *slope = -2.0 * s * p / (u * u);
    return p;
}

double camt_torque_release(double t, double t0, double duration, double T0) {
    return T0 * camt_psi((t - t0) / duration);
}

double camt_torque_reinstate(double t, double t0, double duration, double B) {
    return B * (1.0 - camt_psi((t - t0) / duration));
}

double camt_speed_reference(double t, double t0, double duration, double i_T, double w_f,
                            double dw0, double *rate) {
    double dp;
    double p = camt_psi_and_slope((t - t0) / duration, &dp);
    *rate = dw0 * dp / duration;
    return i_T * w_f + dw0 * p;
}

int camt_scheduled_gear(int engaged_gear, double wheel_speed, int n_up, const double *up,
                        int n_down, const double *down) {
    if (engaged_gear <= 0) return 0;
    if (engaged_gear <= n_up && wheel_speed > up[engaged_gear - 1]) return engaged_gear + 1;
    if (engaged_gear >= 2 && engaged_gear - 2 < n_down && wheel_speed < down[engaged_gear - 2])
        return engaged_gear - 1;
    return 0;
}
