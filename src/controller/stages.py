"""Shift stages (the codes of the ``shift_stage`` output) and the event-log record.

    code  stage                   torque command          synchronizer command
     0    driving                 T_ref = torque_demand   hold the engaged gear (actuator off)
     1    torque release          T0·ψ(s)                 hold gear A (actuator off)
     2    disengage               0                       pull to neutral (force on)
     3    speed sync              speed loop              hold neutral (force on)
     4    engage                  0                       move to gear T (force on)
     5    torque reinstatement    B·(1 − ψ(s))            press gear T to full travel (force on)
    -1    fault                   0                       pull to neutral (force on)

The codes are the five stages of the paper (section 3) plus driving and fault. The hot path
compares plain ints; :class:`Stage` gives them names for users and logs.
"""

from __future__ import annotations

import enum
from typing import NamedTuple

DRIVING = 0
RELEASE = 1
DISENGAGE = 2
SPEED_SYNC = 3
ENGAGE = 4
REINSTATE = 5
FAULT = -1


class Stage(enum.IntEnum):
    """Named shift-stage codes (values of the ``shift_stage`` output)."""

    DRIVING = DRIVING
    RELEASE = RELEASE
    DISENGAGE = DISENGAGE
    SPEED_SYNC = SPEED_SYNC
    ENGAGE = ENGAGE
    REINSTATE = REINSTATE
    FAULT = FAULT


STAGE_NAMES = {
    DRIVING: "driving",
    RELEASE: "torque release",
    DISENGAGE: "disengage",
    SPEED_SYNC: "speed sync",
    ENGAGE: "engage",
    REINSTATE: "torque reinstatement",
    FAULT: "fault",
}


class ControllerEvent(NamedTuple):
    """One event-log entry. Stage changes have from_stage != to_stage; request decisions
    (ignored, rejected, queued) and resets are logged with from_stage == to_stage."""

    time: float
    from_stage: int
    to_stage: int
    reason: str
