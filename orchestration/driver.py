"""The scenario's external inputs: torque demand, shift requests, road grade.

Evaluated by the master at the time of the measurements they accompany (see
:mod:`orchestration.master`), from the scenario alone and the plant outputs at that time, so
that both backends see exactly the same values.
"""

from __future__ import annotations

from bisect import bisect_right

from .scenario import Scenario, Table

_PLANT_SIGNAL_INDEX: dict[str, int] = {}


class Driver:
    """Torque demand [N·m], gear request [-] and road grade [rad] of a scenario.

    Called once per communication step: constants are returned as they are, tables looked
    up, and the timed requests found by bisection (no loop over the shift list)."""

    def __init__(self, scenario: Scenario, plant_output_names: tuple[str, ...]) -> None:
        self._demand = scenario.torque_demand
        self._grade = scenario.grade
        self._position = plant_output_names.index("vehicle_position")
        timed = sorted((s.at, s.gear) for s in scenario.shifts if s.at is not None)
        # the latest timed request due by t: the last of those with at <= t + 1e-12
        self._timed_at = [at for at, _ in timed]
        self._timed_gear = [gear for _, gear in timed]
        self._triggers = []
        for s in scenario.shifts:
            if s.signal is not None:
                if s.signal not in plant_output_names:
                    raise KeyError(s.signal)
                self._triggers.append(
                    (plant_output_names.index(s.signal), s.above, s.threshold, s.gear)
                )
        self._fired = [False] * len(self._triggers)
        self.request = 0  # the gear request currently presented to the controller
        if not isinstance(self._demand, Table):
            self.torque_demand = self._constant_demand
        if not isinstance(self._grade, Table):
            self.grade = self._constant_grade

    def _constant_demand(self, t: float) -> float:
        return self._demand

    def _constant_grade(self, t: float, plant_outputs) -> float:
        return self._grade

    def torque_demand(self, t: float) -> float:
        d = self._demand
        return d(t) if isinstance(d, Table) else d

    def grade(self, t: float, plant_outputs) -> float:
        g = self._grade
        if isinstance(g, Table):
            return g(float(plant_outputs[self._position]) if g.over == "distance" else t)
        return g

    def gear_request(self, t: float, plant_outputs) -> int:
        """The latest request due by t: timed requests, then threshold crossings (once each)."""
        due = bisect_right(self._timed_at, t + 1e-12)
        if due:
            self.request = self._timed_gear[due - 1]
        if self._triggers:
            for k, (index, above, threshold, gear) in enumerate(self._triggers):
                if not self._fired[k]:
                    value = float(plant_outputs[index])
                    if (value > threshold) if above else (value < threshold):
                        self._fired[k] = True
                        self.request = gear
        return self.request
