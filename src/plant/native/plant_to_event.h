/* One plant step that ends at the first event located inside it (FMI 3 early return).
 *
 * Kept apart from plant.c: it steps through the core's public camt_plant_step and changes
 * nothing in the step itself; it puts the model back before a shortened step by the members
 * plant.h declares (plant_to_event.c says which). */
#ifndef CAMT_PLANT_TO_EVENT_H
#define CAMT_PLANT_TO_EVENT_H

#include "plant.h"

/* How far past a located event the shortened step ends, relative to the step size h (plus
 * a few ulps of the time): the event's own bracket (Illinois, plant.c) stops at g <= 0,
 * just before the crossing, so a step ending exactly there would leave the discrete change
 * to the next step; this margin puts the crossing inside the shortened step, so that its
 * end state is the state after the event. */
#define CAMT_PLANT_EVENT_OVERSHOOT 1e-9

/* Advance from t by at most h with the inputs held: the whole step when no event is located
 * strictly inside it (events booked at its start, at t, belong to the state the step starts
 * from), else only up to just past the first one (CAMT_PLANT_EVENT_OVERSHOOT). *t_reached is
 * the plant's time after the call (t + h or the shortened end); *event_time the first
 * located event's time (t + h when none). On failure the model is as before the call. */
CamtStatus camt_plant_step_to_event(CamtPlant *m, double t, double h,
                                    const double inputs[CAMT_PLANT_N_INPUTS], double *t_reached,
                                    double *event_time);

#endif /* CAMT_PLANT_TO_EVENT_H */
