/* camt_plant_step_to_event (plant_to_event.h): the plant step of an FMI 3 early return.
 *
 * The step is taken whole first (the common case: no event inside it, nothing more to do).
 * When it located an event strictly inside (t, t + h), the model is put back as it was
 * before the step and the step is taken again up to just past that event's time.
 *
 * Putting it back: the complete state `s` (what camt_plant_save writes), the outputs (the
 * step reads the speed and acceleration it starts from there) and the grade torque of the
 * held grade; the reuse keys of the last quiet step and resolution are dropped. The other
 * caches (the modes' models and step matrices) depend on the parameters, the mode and h
 * only, not on the state, so they stay: camt_plant_restore would drop them too, and
 * rebuilding them costs ~8 ms per event here (measured; ~0.1 ms with them kept). The second step integrates the
 * same mode with the same held inputs over a shorter interval, so up to the event it is the
 * first step's solution (the modes are integrated exactly: plant.c); the one difference is
 * that its end is a new step start, where the core re-linearizes the road load (the only
 * input it evaluates per step) — the O(h²) effect of any extra communication point. */
#include <math.h>
#include <string.h>

#include "plant_to_event.h"

/* The model as before a step (see above). */
static void put_back(CamtPlant *m, const CamtPlantState *s, const double *outputs,
                     double T_grade)
{
    m->s = *s;
    memcpy(m->outputs, outputs, sizeof m->outputs);
    m->T_grade = T_grade;
    m->resolved_valid = 0;
    m->quiet_valid = 0;
    m->n_events = 0;
}

CamtStatus camt_plant_step_to_event(CamtPlant *m, double t, double h,
                                    const double inputs[CAMT_PLANT_N_INPUTS], double *t_reached,
                                    double *event_time)
{
    CamtPlantState before;
    double outputs[CAMT_PLANT_N_OUTPUTS], T_grade = m->T_grade;
    CamtStatus status;
    double end = t + h, first = end, stop;
    /* an event booked within this of the step's start is the start's (a lock or slip-out
     * resolved there); one within it of the end is the end's */
    double ulp = nextafter(fabs(end), INFINITY) - fabs(end);
    double near = CAMT_PLANT_EVENT_OVERSHOOT * h + 64.0 * ulp;
    int k;
    camt_plant_save(m, &before);
    memcpy(outputs, m->outputs, sizeof outputs);
    status = camt_plant_step(m, t, h, inputs);
    *t_reached = m->s.time;
    *event_time = end;
    if (status != CAMT_OK) return status;
    for (k = 0; k < m->n_events; ++k) {
        if (m->events[k].time > t + near) {
            first = m->events[k].time;
            break;
        }
    }
    stop = first + near;
    if (first >= end || stop >= end - near) return CAMT_OK; /* none inside: the whole step */
    *event_time = first;
    put_back(m, &before, outputs, T_grade);
    status = camt_plant_step(m, t, stop - t, inputs);
    if (status != CAMT_OK) /* cannot happen for a step that succeeded whole; be safe */
        put_back(m, &before, outputs, T_grade);
    *t_reached = m->s.time;
    return status;
}
