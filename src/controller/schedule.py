"""Automatic speed-based shift schedule with hysteresis (optional, off by default).

In gear g (1-based) with filtered wheel speed ω_f [rad/s]:

    upshift to g+1     when ω_f > up[g−1]      (g < n_gears)
    downshift to g−1   when ω_f < down[g−2]    (g > 1)

with down[k] < up[k] for every k (checked by ControllerParameters), so that the speed band
between a downshift and the following upshift (and vice versa) is never empty and the
vehicle-speed dip of a shift cannot trigger the opposite shift.

Implementation: ``camt_scheduled_gear`` in ``src/controller/native/profiles.c``.
"""

from __future__ import annotations

from . import _native


def scheduled_gear(
    engaged_gear: int, wheel_speed: float, up: tuple[float, ...], down: tuple[float, ...]
) -> int:
    """The gear the schedule asks for, or 0 if it asks for no shift (also in neutral)."""
    c_up = (_native.c_double * max(1, len(up)))(*up)
    c_down = (_native.c_double * max(1, len(down)))(*down)
    return _native.scheduled_gear(engaged_gear, wheel_speed, len(up), c_up, len(down), c_down)
