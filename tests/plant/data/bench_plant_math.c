/* Cost of camt_step_matrices (one mode, h = 1e-4) and camt_advance_with_flows.
 *   cc -std=c99 -O2 -D_POSIX_C_SOURCE=200809L -Ibuild/native/<plant-hash>/include \
 *      -Isrc/native/include -Isrc/plant/native tests/plant/data/bench_plant_math.c \
 *      src/plant/native/plant_math.c -lm -o /tmp/bench_plant_math && /tmp/bench_plant_math */
#include <stdio.h>
#include <time.h>

#include "plant_math.h"

static double now(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return t.tv_sec + 1e-9 * t.tv_nsec;
}

int main(void)
{
    static CamtModeModel m;
    static CamtStepMatrices s;
    CamtPlantParams p;
    camt_plant_default_params(&p);
    double z[CAMT_N_AUG], z_out[CAMT_N_AUG], flows[CAMT_N_FLOW_ROWS], sink = 0.0;
    for (int i = 0; i < CAMT_N_AUG; i++) z[i] = 0.1 * (i + 1);
    for (int closed = 0; closed <= 1; closed++) {
        camt_mode_model(&p, closed, 2, &m);
        int reps = 200;
        double t0 = now();
        for (int r = 0; r < reps; r++) camt_step_matrices(&m, 1e-4, &s);
        double t1 = now();
        printf("camt_step_matrices (%s, gear 2, h=1e-4): %.1f us\n", closed ? "closed" : "open",
               1e6 * (t1 - t0) / reps);
    }
    int reps = 2000000;
    double t0 = now();
    for (int r = 0; r < reps; r++) {
        camt_advance_with_flows(&s, z, z_out, flows);
        sink += z_out[0] + flows[0];
        z[0] = 1e-9 * sink;
    }
    double t1 = now();
    printf("camt_advance_with_flows: %.3f us (sink %g)\n", 1e6 * (t1 - t0) / reps, sink);
    t0 = now();
    for (int r = 0; r < reps; r++) {
        camt_advance_with_flows(&s, z, z_out, NULL);
        sink += z_out[0];
        z[0] = 1e-9 * sink;
    }
    t1 = now();
    printf("camt_advance_with_flows (flows NULL): %.3f us\n", 1e6 * (t1 - t0) / reps);
    return 0;
}
