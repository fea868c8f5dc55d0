/* The shift controller of a clutchless AMT in C99 (libc + libm): the five-stage state machine,
 * the ψ half-bump profiles, the current (torque) PI and the cascaded speed PI (PHYSICS.md §3).
 * One implementation for the Python package `controller` (through src/controller/_native.py)
 * and the native FMU; the contract is docs/NATIVE.md.
 *
 * Stage codes, exit conditions, request rules and event texts are those of the module
 * docstring of src/controller/shift_controller.py. A model is one plain struct without
 * pointers: the caller allocates it (camt_controller_sizeof()), the core never allocates. */
#ifndef CAMT_CONTROLLER_H
#define CAMT_CONTROLLER_H

#include <stddef.h>

#include "camt_common.h"
#include "camt_controller_ports.h"

/* Values of the shift_stage output (controller/stages.py). */
enum {
    CAMT_STAGE_FAULT = -1,
    CAMT_STAGE_DRIVING = 0,
    CAMT_STAGE_RELEASE = 1,
    CAMT_STAGE_DISENGAGE = 2,
    CAMT_STAGE_SPEED_SYNC = 3,
    CAMT_STAGE_ENGAGE = 4,
    CAMT_STAGE_REINSTATE = 5
};
/* Stage names for messages, indexed by code + 1 (fault first). */
extern const char *const camt_controller_stage_names[7];

/* Relative round-off allowed when checking that a step starts where the previous one ended. */
#define CAMT_CONTROLLER_TIME_RTOL 1e-9
/* A step logs at most three events (a request decision, a schedule decision, a stage
 * change); the buffer holds more so that the bound is never reached. */
#define CAMT_CONTROLLER_MAX_EVENTS 8
#define CAMT_CONTROLLER_REASON_SIZE 400 /* a request for gear 1e308 fits */

/* ------------------------------------------------------------------ profiles (profiles.c) */
/* ψ(s): 1 for s <= 0, e·exp(−1/(1 − s²)) on (0, 1), 0 for s >= 1 (NaN for NaN). */
double camt_psi(double s);
/* ψ(s), and dψ/ds into *slope, with one exp(). */
double camt_psi_and_slope(double s, double *slope);
/* T0·ψ((t − t0)/duration) and B·(1 − ψ((t − t0)/duration)) [N·m] (eqs 16, 17 corrected). */
double camt_torque_release(double t, double t0, double duration, double T0);
double camt_torque_reinstate(double t, double t0, double duration, double B);
/* ω1_ref = i_T·ω_f + Δω0·ψ(s) [rad/s] (eq 18 corrected); *rate = Δω0·ψ'(s)/duration. */
double camt_speed_reference(double t, double t0, double duration, double i_T, double w_f,
                            double dw0, double *rate);
/* The automatic schedule (controller/schedule.py): the gear asked for, 0 for none. */
int camt_scheduled_gear(int engaged_gear, double wheel_speed, int n_up, const double *up,
                        int n_down, const double *down);

/* ------------------------------------------------------------------ loops (loops.c) */
typedef struct {
    double Kp, Ki;  /* L·ω_c [V/A], R·ω_c [V/(A·s)] */
    double R, Ke, KT, V_max, I_max;
} CamtCurrentLoopGains;
typedef struct {
    double integral; /* the R·ω_c·∫e term [V] */
    int saturation;  /* +1 at +V_dc, −1 at −V_dc, 0 otherwise */
} CamtCurrentLoopState;
typedef struct {
    double Kp, Ki;  /* 2ζω_s·J_m [N·m·s/rad], ω_s²·J_m [N·m/rad] */
    double J_m, c_m, T_max;
} CamtSpeedLoopGains;
typedef struct {
    double integral; /* [N·m] */
    double error;    /* e = ω_ref − ω1 of the last torque() [rad/s] */
    int saturation;  /* +1 / −1 at ±T_max, 0 otherwise */
} CamtSpeedLoopState;

void camt_current_loop_gains(const CamtControllerParams *p, CamtCurrentLoopGains *g);
void camt_current_loop_start(const CamtCurrentLoopGains *g, CamtCurrentLoopState *x,
                             double current);
double camt_current_loop_voltage(const CamtCurrentLoopGains *g, CamtCurrentLoopState *x,
                                 double torque_reference, double current, double speed,
                                 double h);
void camt_speed_loop_gains(const CamtControllerParams *p, CamtSpeedLoopGains *g);
void camt_speed_loop_start(const CamtSpeedLoopGains *g, CamtSpeedLoopState *x,
                           double torque_now, double reference, double reference_rate,
                           double speed);
double camt_speed_loop_torque(const CamtSpeedLoopGains *g, CamtSpeedLoopState *x,
                              double reference, double reference_rate, double speed);
void camt_speed_loop_integrate(const CamtSpeedLoopGains *g, CamtSpeedLoopState *x, double h,
                               int inner_saturation);

/* ------------------------------------------------------------------ the controller */
typedef struct {
    double time;
    int from_stage, to_stage; /* equal for a logged request decision or a reset */
    char reason[CAMT_CONTROLLER_REASON_SIZE];
} CamtControllerEvent;

/* The complete state (what get_state / fmi2GetFMUstate save). */
typedef struct {
    int started;               /* 0 until the first step */
    int stage;                 /* CAMT_STAGE_* */
    double t_min;              /* earliest t accepted by the next step [s] (−inf at first) */
    double t_last;             /* t of the last step [s] (NaN before the first) */
    double h;                  /* sample period of the last step [s] (NaN before the first) */
    double alpha;              /* wheel filter gain 1 − exp(−h/τ_f) for h */
    double t0;                 /* entry time of the current stage [s] */
    double shift_t0;           /* start time of the current shift [s] */
    double w_f;                /* filtered wheel speed ω_f [rad/s] */
    double T_prev;             /* torque reference of the previous sample [N·m] */
    double T0;                 /* torque at the start of the release [N·m] */
    double i_T;                /* total ratio of the target gear */
    double dw0;                /* Δω0 = ω1(t0) − i_T·ω_f(t0) [rad/s] */
    double last_request;       /* last gear_request value (an integer) */
    double last_shift_duration; /* [s], NaN before the first completed shift */
    int gear_from, target, queued;
    /* stage 4's blocked-engagement policy (issue 15): where the sleeve last advanced and
     * when, the end of the running freeing pulse [s], the pulses so far */
    double block_position, block_since, free_until;
    double w1_prev; /* the motor speed of the last sample, for the dog-torque estimate */
    double block_speed; /* ω1 at block_since (NaN: take it when the running pulse ends) */
    int block_tries;
    int pulling;    /* stage 2 has started to pull the sleeve (it is not held back again) */
    CamtCurrentLoopState current;
    CamtSpeedLoopState speed;
    /* the last two members are written only when a step succeeds */
    char fault_reason[CAMT_CONTROLLER_REASON_SIZE]; /* "" unless in fault */
    double outputs[CAMT_CONTROLLER_N_OUTPUTS];      /* copy of the model's, for a restore */
} CamtControllerState;

#define CAMT_CONTROLLER_IO_OUTPUTS (2 + CAMT_CONTROLLER_N_INPUTS)
#define CAMT_CONTROLLER_IO_SIZE (CAMT_CONTROLLER_IO_OUTPUTS + CAMT_CONTROLLER_N_OUTPUTS)

typedef struct {
    CamtControllerParams p;
    CamtControllerState s;
    double outputs[CAMT_CONTROLLER_N_OUTPUTS]; /* of the last step, port order */
    int n_events;                              /* events of the last call */
    CamtControllerEvent events[CAMT_CONTROLLER_MAX_EVENTS];
    /* 1 if the last step changed the sample period to one with ω_c·h > max_omega_c_h (the
     * SampleRateWarning); the text is in message */
    int sample_rate_warning;
    char message[CAMT_MESSAGE_SIZE];
    /* scratch of a step: the fault reason it sets (written into s when the step succeeds) */
    int fault_pending;
    char new_fault_reason[CAMT_CONTROLLER_REASON_SIZE];
    /* the binding's exchange buffer (camt_controller_step_io); not state */
    double io[CAMT_CONTROLLER_IO_SIZE];
    /* caches, rebuilt from p by init and restore */
    int n_gears;
    double ratios[CAMT_MAX_TUPLE]; /* i1(g)·i2 */
    double T_max;                  /* KT·I_max */
    CamtCurrentLoopGains current_gains;
    CamtSpeedLoopGains speed_gains;
} CamtController;

size_t camt_controller_sizeof(void);
size_t camt_controller_state_sizeof(void);
size_t camt_controller_params_sizeof(void);

CamtStatus camt_controller_check_params(const CamtControllerParams *p, char *message);
CamtStatus camt_controller_init(CamtController *m, const CamtControllerParams *p);
/* Back to a new controller (driving, no time history); logs a "reset" event (n_events = 1). */
void camt_controller_reset(CamtController *m);
/* The outputs in initialization mode: the holding command for the inputs given (FMI 2.0
 * InitialUnknowns; what initial_outputs() gives in Python). Nothing but the outputs (and
 * their copy in s) changes. */
CamtStatus camt_controller_initial_outputs(CamtController *m,
                                           const double inputs[CAMT_CONTROLLER_N_INPUTS]);
CamtStatus camt_controller_step(CamtController *m, double t, double h,
                                const double inputs[CAMT_CONTROLLER_N_INPUTS]);
/* The checks of camt_controller_step without the step: the first n_items of t, h (with the
 * time order), inputs[0], inputs[1], … in that order (2 + N_INPUTS: all of them). */
CamtStatus camt_controller_check_step(CamtController *m, double t, double h,
                                      const double inputs[CAMT_CONTROLLER_N_INPUTS],
                                      int n_items);
void camt_controller_save(const CamtController *m, CamtControllerState *out);
/* CAMT_BAD_INPUT (nothing changed) if `s` is not a state of a controller with m's params. */
CamtStatus camt_controller_restore(CamtController *m, const CamtControllerState *s);

/* 1 and the SampleRateWarning text in `message` if ω_c·h exceeds max_omega_c_h, else 0. */
int camt_controller_sample_rate_exceeded(const CamtControllerParams *p, double h,
                                         char *message);

/* For the Python binding, whose cheapest way into C is one pointer argument and one block
 * of doubles: m->io[0] = t, m->io[1] = h, m->io[2 ..] = the inputs in port order; on
 * CAMT_OK the outputs are written to m->io[CAMT_CONTROLLER_IO_OUTPUTS ..], the Integer ports
 * (gear_select, shift_stage) as int64 bit patterns so that they unpack as integers. Returns
 * the CamtStatus, plus 8 if the SampleRateWarning was raised, plus 16·n_events. */
int camt_controller_step_io(CamtController *m);
double *camt_controller_io(CamtController *m);
/* Members, for the binding (which mirrors only CamtControllerState and CamtControllerEvent). */
CamtControllerState *camt_controller_state(CamtController *m);
double *camt_controller_outputs(CamtController *m);
CamtControllerEvent *camt_controller_events(CamtController *m);
int camt_controller_n_events(const CamtController *m);
const char *camt_controller_message(const CamtController *m);
/* Layout checks of the binding's ctypes mirrors. */
const char *camt_controller_input_name(int k);
const char *camt_controller_output_name(int k);
size_t camt_controller_state_offset(int k); /* CamtControllerState members in order; 0 past */

#endif /* CAMT_CONTROLLER_H */
