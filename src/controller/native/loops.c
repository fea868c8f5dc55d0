/* Motor control loops, discrete time: the C of controller/loops.py (whose docstring gives the
 * design). Current loop V = L·ω_c·e + R·ω_c·∫e + Ke·ω1 with |V| <= V_dc; speed loop
 * T_ref = J_m·ω_ref' + c_m·ω1 + Kp·e + ∫Ki·e with |T_ref| <= KT·I_max. Forward-Euler
 * integrals, conditional integration (clamping) against windup, the speed loop also frozen
 * while the current loop is voltage-limited in the same direction. */
#include <math.h>

#include "controller.h"

void camt_current_loop_gains(const CamtControllerParams *p, CamtCurrentLoopGains *g) {
    g->Kp = p->L * p->omega_c;
    g->Ki = p->R * p->omega_c;
    g->R = p->R;
    g->Ke = p->Ke;
    g->KT = p->KT;
    g->V_max = p->V_dc;
    g->I_max = p->I_max;
}

void camt_current_loop_start(const CamtCurrentLoopGains *g, CamtCurrentLoopState *x,
                             double current) {
    x->integral = g->R * current;
    x->saturation = 0;
}

double camt_current_loop_voltage(const CamtCurrentLoopGains *g, CamtCurrentLoopState *x,
                                 double torque_reference, double current, double speed,
                                 double h) {
    double e = torque_reference / g->KT - current;
    double v = g->Kp * e + x->integral + g->Ke * speed;
    double V_max = g->V_max;
    if (v > V_max) {
        x->saturation = 1;
        if (e < 0.0) x->integral += g->Ki * h * e;
        return V_max;
    }
    if (v < -V_max) {
        x->saturation = -1;
        if (e > 0.0) x->integral += g->Ki * h * e;
        return -V_max;
    }
    x->saturation = 0;
    x->integral += g->Ki * h * e;
    return v;
}

void camt_speed_loop_gains(const CamtControllerParams *p, CamtSpeedLoopGains *g) {
    g->Kp = 2.0 * p->zeta * p->omega_s * p->J_m;
    g->Ki = pow(p->omega_s, 2.0) * p->J_m; /* as Python's omega_s**2 */
    g->J_m = p->J_m;
    g->c_m = p->c_m;
    g->T_max = p->KT * p->I_max;
}

void camt_speed_loop_start(const CamtSpeedLoopGains *g, CamtSpeedLoopState *x,
                           double torque_now, double reference, double reference_rate,
                           double speed) {
    double e = reference - speed;
    x->integral = torque_now - (g->J_m * reference_rate + g->c_m * speed + g->Kp * e);
    x->error = e;
    x->saturation = 0;
}

double camt_speed_loop_torque(const CamtSpeedLoopGains *g, CamtSpeedLoopState *x,
                              double reference, double reference_rate, double speed) {
    double e = reference - speed;
    x->error = e;
    double torque = g->J_m * reference_rate + g->c_m * speed + g->Kp * e + x->integral;
    double limit = g->T_max;
    if (torque > limit) {
        x->saturation = 1;
        return limit;
    }
    if (torque < -limit) {
        x->saturation = -1;
        return -limit;
    }
    x->saturation = 0;
    return torque;
}

void camt_speed_loop_integrate(const CamtSpeedLoopGains *g, CamtSpeedLoopState *x, double h,
                               int inner_saturation) {
    double e = x->error;
    if (e > 0.0) {
        if (x->saturation > 0 || inner_saturation > 0) return;
    } else if (e < 0.0 && (x->saturation < 0 || inner_saturation < 0)) {
        return;
    }
    x->integral += g->Ki * h * e;
}
