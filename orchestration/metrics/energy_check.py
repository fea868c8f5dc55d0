"""The plant's energy account closes (PHYSICS.md §6, invariant 1), checked on a run's trace —
only when the plant FMU has the account.

The account is four optional plant outputs (docs/PORTS.md): `energy_input` ∫V·I dt,
`energy_stored` (kinetic + elastic + magnetic + potential, change since the start),
`energy_dissipated` and `energy_road_work` [J]. Balance at every communication point:
input − stored − dissipated − road work = 0. The project's plant keeps it to round-off
(~1e-11 of the energy moved); a plant whose account misses by more than
:data:`RELATIVE_TOLERANCE` of the largest energy moved in the run does not conserve energy
(or fakes the account). A plant without the account (a third party's, whose optional
outputs are absent: NaN columns, camt.orchestration.cosim.slaves.absent_signals) is not checked: the
result says so and why, it does not pass or fail.
"""

from __future__ import annotations

import numpy as np

ACCOUNT = ("energy_input", "energy_stored", "energy_dissipated", "energy_road_work")
#: the residual allowed, relative to the largest energy moved in the run
RELATIVE_TOLERANCE = 1e-6


def energy_balance(columns: dict[str, np.ndarray], absent=()) -> dict:
    """{"checked": True, "ok", "max_residual_J", "relative_residual", "tolerance"} from trace
    columns (signal name → array, SI units), or {"checked": False, "unavailable": why} when a
    part of the account is in `absent` (the run's absent signals) or was never recorded."""
    missing = [n for n in ACCOUNT if n in absent or n not in columns]
    if missing:
        why = f"the plant FMU has no {', '.join(missing)} (optional outputs)"
        return {"checked": False, "unavailable": why}
    e_in, stored, lost, road = (np.asarray(columns[n], dtype=float) for n in ACCOUNT)
    if len(e_in) == 0:
        return {"checked": False, "unavailable": "no communication point was recorded"}
    residual = e_in - stored - lost - road
    scale = max(float(np.max(np.abs(a))) for a in (e_in, stored, lost, road))
    worst = float(np.max(np.abs(residual)))
    relative = worst / scale if scale > 0.0 else 0.0
    return {
        "checked": True,
        "ok": bool(np.isfinite(relative) and relative <= RELATIVE_TOLERANCE),
        "max_residual_J": worst,
        "relative_residual": relative,
        "tolerance": RELATIVE_TOLERANCE,
    }
