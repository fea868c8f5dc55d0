/* C micro-benchmarks of the native cores: camt_plant_step and camt_controller_step.
 *
 * A closed loop (plant + controller, 200 N·m, 1→2 upshift requested at 0.1 s, h = 0.1 ms,
 * 1.1 s) is run once to record every input; the recorded inputs are then replayed on fresh
 * instances, each step timed as part of a contiguous run (clock_gettime around the run).
 * Prints "name ns_per_step" lines (median of REPS replays), read by bench/bench_core.py.
 */
#define _POSIX_C_SOURCE 200809L
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "controller.h"
#include "plant.h"

#define H 1e-4
#define STEPS 11000
#define REPS 7

static double now_ns(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return 1e9 * (double)ts.tv_sec + (double)ts.tv_nsec;
}

static int cmp(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

static double median(double *v, int n) {
    qsort(v, (size_t)n, sizeof(double), cmp);
    return v[n / 2];
}

static CamtPlantParams pp;
static CamtControllerParams cp;
static CamtPlantInitial init;
static double plant_in[STEPS][CAMT_PLANT_N_INPUTS];
static double ctl_in[STEPS][CAMT_CONTROLLER_N_INPUTS];

static CamtPlant *new_plant(void) {
    CamtPlant *m = calloc(1, camt_plant_sizeof());
    if (!m || camt_plant_init(m, &pp, &init, 0.0) != CAMT_OK) {
        fprintf(stderr, "plant init failed\n");
        exit(1);
    }
    return m;
}

static CamtController *new_controller(void) {
    CamtController *m = calloc(1, camt_controller_sizeof());
    if (!m || camt_controller_init(m, &cp) != CAMT_OK) {
        fprintf(stderr, "controller init failed\n");
        exit(1);
    }
    return m;
}

int main(void) {
    char message[CAMT_MESSAGE_SIZE];
    camt_plant_default_params(&pp);
    camt_controller_default_params(&cp);
    cp.t_release = cp.t_speed = cp.t_reinstate = 0.2;
    if (camt_plant_consistent_initial_state(&pp, 1, 10.0, 200.0, 0.0, &init, message)) {
        fprintf(stderr, "%s\n", message);
        return 1;
    }
    /* the closed loop, Gauss-Seidel (plant first), recorded */
    CamtPlant *plant = new_plant();
    CamtController *ctl = new_controller();
    double u[CAMT_PLANT_N_INPUTS] = {init.motor_voltage, 1.0, 0.0, 0.0};
    for (int k = 0; k < STEPS; k++) {
        double t = k * H;
        memcpy(plant_in[k], u, sizeof u);
        if (camt_plant_step(plant, t, H, u) != CAMT_OK) {
            fprintf(stderr, "plant: %s\n", plant->message);
            return 1;
        }
        const double *y = plant->outputs;
        double c[CAMT_CONTROLLER_N_INPUTS] = {
            y[CAMT_PLANT_OUT_MOTOR_SPEED],  y[CAMT_PLANT_OUT_MOTOR_CURRENT],
            y[CAMT_PLANT_OUT_WHEEL_SPEED],  y[CAMT_PLANT_OUT_OUTPUT_SPEED],
            y[CAMT_PLANT_OUT_ENGAGED_GEAR], y[CAMT_PLANT_OUT_SLEEVE_POSITION],
            200.0,                          t + H >= 0.1 ? 2.0 : 0.0};
        memcpy(ctl_in[k], c, sizeof c);
        if (camt_controller_step(ctl, t + H, H, c) != CAMT_OK) {
            fprintf(stderr, "controller: %s\n", ctl->message);
            return 1;
        }
        const double *o = ctl->outputs;
        u[0] = o[CAMT_CONTROLLER_OUT_MOTOR_VOLTAGE];
        u[1] = o[CAMT_CONTROLLER_OUT_GEAR_SELECT];
        u[2] = o[CAMT_CONTROLLER_OUT_SLEEVE_FORCE];
    }
    free(plant);
    free(ctl);

    double in_gear[REPS], shift[REPS], controller[REPS], driving[REPS];
    for (int r = 0; r < REPS; r++) {
        /* in gear: the first 0.1 s held inputs, repeated (one mode, cached matrices) */
        CamtPlant *a = new_plant();
        double t0 = now_ns();
        for (int k = 0; k < STEPS; k++) camt_plant_step(a, k * H, H, plant_in[0]);
        in_gear[r] = (now_ns() - t0) / STEPS;
        free(a);
        CamtPlant *b = new_plant();
        t0 = now_ns();
        for (int k = 0; k < STEPS; k++) camt_plant_step(b, k * H, H, plant_in[k]);
        shift[r] = (now_ns() - t0) / STEPS;
        free(b);
        CamtController *c = new_controller();
        t0 = now_ns();
        for (int k = 0; k < STEPS; k++) camt_controller_step(c, (k + 1) * H, H, ctl_in[k]);
        controller[r] = (now_ns() - t0) / STEPS;
        free(c);
        CamtController *d = new_controller();
        t0 = now_ns();
        for (int k = 0; k < STEPS; k++) camt_controller_step(d, (k + 1) * H, H, ctl_in[0]);
        driving[r] = (now_ns() - t0) / STEPS;
        free(d);
    }
    printf("plant_step_in_gear %.2f\n", median(in_gear, REPS));
    printf("plant_step_upshift %.2f\n", median(shift, REPS));
    printf("controller_step_upshift %.2f\n", median(controller, REPS));
    printf("controller_step_driving %.2f\n", median(driving, REPS));
    printf("input_plant %.17g %.17g %.17g %.17g\n", plant_in[0][0], plant_in[0][1],
           plant_in[0][2], plant_in[0][3]);
    printf("input_controller");
    for (int j = 0; j < CAMT_CONTROLLER_N_INPUTS; j++) printf(" %.17g", ctl_in[0][j]);
    printf("\n");
    return 0;
}
