/* plant/initial_state.py: a consistent initial state, "gear g at speed v under motor torque T".
 *
 * Every body moves rigidly, every spring carries the torque the common acceleration needs and
 * the current is steady (V = R I + Ke ω1). The unknowns (five twists, [the current], the rigid
 * accelerations) solve one linear system built from the model's right-hand side, as in
 * Python; np.linalg.lstsq is replaced by a Householder QR least-squares solve (the systems
 * are square and regular for valid parameters, so both give the same solution to round-off),
 * followed by the same residual test. */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "plant_math.h"

#define MAX_ROWS 7
#define MAX_COLS 7

/* min ||M s − t||₂ by Householder QR (rows ≥ cols); 0 if R is singular */
static int least_squares(int rows, int cols, double M[MAX_ROWS][MAX_COLS], double *t,
                         double *s)
{
    double A[MAX_ROWS][MAX_COLS], b[MAX_ROWS];
    memcpy(A, M, sizeof A);
    memcpy(b, t, sizeof(double) * (size_t)rows);
    for (int k = 0; k < cols; k++) {
        double norm = 0.0;
        for (int i = k; i < rows; i++) norm = hypot(norm, A[i][k]);
        if (norm == 0.0) return 0;
        double alpha = A[k][k] > 0 ? -norm : norm;
        double v[MAX_ROWS];
        for (int i = k; i < rows; i++) v[i] = A[i][k];
        v[k] -= alpha;
        double vv = 0.0;
        for (int i = k; i < rows; i++) vv += v[i] * v[i];
        for (int j = k; j < cols; j++) {
            double d = 0.0;
            for (int i = k; i < rows; i++) d += v[i] * A[i][j];
            d = 2.0 * d / vv;
            for (int i = k; i < rows; i++) A[i][j] -= d * v[i];
        }
        double d = 0.0;
        for (int i = k; i < rows; i++) d += v[i] * b[i];
        d = 2.0 * d / vv;
        for (int i = k; i < rows; i++) b[i] -= d * v[i];
        A[k][k] = alpha;
    }
    for (int k = cols - 1; k >= 0; k--) {
        double acc = b[k];
        for (int j = k + 1; j < cols; j++) acc -= A[k][j] * s[j];
        s[k] = acc / A[k][k];
    }
    return 1;
}

static double norm2(const double *v, int n)
{
    double acc = 0.0;
    for (int i = 0; i < n; i++) acc += v[i] * v[i];
    return sqrt(acc);
}

CamtStatus camt_consistent_initial_state(const CamtPlantParams *p, int gear, double vehicle_speed,
                                         int has_torque, double motor_torque, double road_grade,
                                         int has_motor_speed, double motor_speed,
                                         CamtPlantInitial *out, char *message)
{
    static const int twists[5] = {CAMT_PHI1, CAMT_PHI2, CAMT_PHI3, CAMT_PHI4, CAMT_PHI5};
    static const int wheel_side[5] = {CAMT_W3, CAMT_W4, CAMT_W5, CAMT_W6, CAMT_W7};
    static const int all_rows[7] = {CAMT_W1, CAMT_W2, CAMT_W3, CAMT_W4,
                                    CAMT_W5, CAMT_W6, CAMT_W7};
    char num[40], num2[40];
    const char *names[2] = {"vehicle_speed", "road_grade"};
    const double values[2] = {vehicle_speed, road_grade};
    for (int k = 0; k < 2; k++)
        if (!isfinite(values[k])) {
            camt_format_double(num, sizeof num, values[k]);
            snprintf(message, CAMT_MESSAGE_SIZE, "initial %s = %s is not finite", names[k], num);
            return CAMT_BAD_INPUT;
        }
    if (gear < 0 || gear > p->n_gear_ratios) {
        snprintf(message, CAMT_MESSAGE_SIZE, "initial gear = %d must be an integer in 0..%d",
                 gear, p->n_gear_ratios);
        return CAMT_BAD_INPUT;
    }
    int closed = gear != 0;
    if (!closed && !has_torque) {
        snprintf(message, CAMT_MESSAGE_SIZE,
                 "an equilibrium torque (motor_torque=None) needs a gear, not neutral");
        return CAMT_BAD_INPUT;
    }
    /* Python has no such test (a NaN would reach lstsq); the C core refuses it plainly */
    if ((has_torque && !isfinite(motor_torque)) ||
        (!closed && has_motor_speed && !isfinite(motor_speed))) {
        int torque = has_torque && !isfinite(motor_torque);
        camt_format_double(num, sizeof num, torque ? motor_torque : motor_speed);
        snprintf(message, CAMT_MESSAGE_SIZE, "initial %s = %s is not finite",
                 torque ? "motor_torque" : "motor_speed", num);
        return CAMT_BAD_INPUT;
    }
    double ratio = camt_total_ratio(p, closed ? gear : 1);
    double w_wheel = vehicle_speed / p->r_t;
    double w_motor = (closed || !has_motor_speed) ? ratio * w_wheel : motor_speed;
    double x0[CAMT_N_STATES] = {0};
    x0[CAMT_W1] = x0[CAMT_W2] = w_motor;
    for (int k = 0; k < 5; k++) x0[wheel_side[k]] = w_wheel;
    if (has_torque) x0[CAMT_I] = motor_torque / p->KT;
    double T_road = camt_grade_torque(p, road_grade) +
                    camt_resistance_torque(p, vehicle_speed, road_grade);

    int unknowns[6], n_unknowns = 0;
    for (int k = 0; k < 5; k++) unknowns[n_unknowns++] = twists[k];
    if (!has_torque) unknowns[n_unknowns++] = CAMT_I;
    double base[CAMT_N_STATES];
    camt_derivatives(p, x0, 0.0, 0.0, T_road, closed, ratio, base);
    int n_acc = !has_torque ? 0 : (closed ? 1 : 2);
    int n = n_unknowns + n_acc;
    double M[MAX_ROWS][MAX_COLS] = {{0}}, target[MAX_ROWS];
    for (int k = 0; k < n_unknowns; k++) {
        double x[CAMT_N_STATES], d[CAMT_N_STATES];
        memcpy(x, x0, sizeof x);
        x[unknowns[k]] = x0[unknowns[k]] + 1.0;
        camt_derivatives(p, x, 0.0, 0.0, T_road, closed, ratio, d);
        for (int r = 0; r < 7; r++) M[r][k] = d[all_rows[r]] - base[all_rows[r]];
    }
    if (n_acc) {
        int col_wheel = n_unknowns;
        int col_motor = closed ? col_wheel : col_wheel + 1;
        for (int r = 0; r < 7; r++) {
            if (all_rows[r] == CAMT_W1 || all_rows[r] == CAMT_W2)
                M[r][col_motor] -= closed ? ratio : 1.0;
            else
                M[r][col_wheel] -= 1.0;
        }
    }
    for (int r = 0; r < 7; r++) target[r] = -base[all_rows[r]];
    int rows = 7;
    if (closed) { /* ω2 ≡ i ω3 in the closed equations: its row duplicates ω3's; drop it */
        for (int r = 1; r < 6; r++) {
            memcpy(M[r], M[r + 1], sizeof M[r]);
            target[r] = target[r + 1];
        }
        rows = 6;
    }
    double solution[MAX_COLS] = {0}, residual[MAX_ROWS];
    int ok = least_squares(rows, n, M, target, solution);
    if (ok) {
        for (int r = 0; r < rows; r++) {
            double acc = 0.0;
            for (int k = 0; k < n; k++) acc += M[r][k] * solution[k];
            residual[r] = acc - target[r];
        }
    }
    double tn = norm2(target, rows);
    if (!ok || !(norm2(residual, rows) <= 1e-9 * (tn > 1.0 ? tn : 1.0))) {
        snprintf(message, CAMT_MESSAGE_SIZE,
                 "no consistent initial state exists for these conditions");
        return CAMT_BAD_INPUT;
    }
    double x[CAMT_N_STATES];
    memcpy(x, x0, sizeof x);
    for (int k = 0; k < n_unknowns; k++) x[unknowns[k]] = x0[unknowns[k]] + solution[k];
    double voltage = p->R * x[CAMT_I] + p->Ke * x[CAMT_W1];
    if (fabs(voltage) > p->V_dc) {
        camt_format_double(num2, sizeof num2, p->V_dc);
        snprintf(message, CAMT_MESSAGE_SIZE,
                 "the initial state needs motor_voltage = %.1f V, beyond V_dc = %s V", voltage,
                 num2);
        return CAMT_BAD_INPUT;
    }
    if (fabs(x[CAMT_I]) > p->I_max) {
        camt_format_double(num2, sizeof num2, p->I_max);
        snprintf(message, CAMT_MESSAGE_SIZE,
                 "the initial state needs motor_current = %.1f A, beyond I_max = %s A", x[CAMT_I],
                 num2);
        return CAMT_BAD_INPUT;
    }
    memcpy(out->x, x, sizeof x);
    if (closed) {
        out->sleeve.position = p->sleeve_travel;
        out->sleeve.side = gear;
        out->sleeve.meshed = 1;
    } else {
        out->sleeve.position = 0.0;
        out->sleeve.side = 0;
        out->sleeve.meshed = 0;
    }
    out->sleeve.velocity = 0.0;
    out->sleeve.cone_locked = 0;
    out->motor_voltage = voltage;
    out->road_grade = road_grade;
    return CAMT_OK;
}
