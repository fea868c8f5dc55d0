"""The scenario's external inputs: torque demand, shift requests, road grade.

Evaluated by the master at the time of the measurements they accompany (see
:mod:`camt.orchestration.cosim.master`), from the scenario alone and the plant outputs at that time,
so
that both backends see exactly the same values.
"""

from __future__ import annotations

from bisect import bisect_right

from camt.orchestration.scenario.language import Scenario, Table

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

    @property
    def constant(self) -> bool:
        """Whether the inputs depend on time only through the timed requests (constant demand
        and grade, no threshold trigger): then :meth:`request_steps` says all there is."""
        return not (
            isinstance(self._demand, Table) or isinstance(self._grade, Table) or self._triggers
        )

    def request_steps(self, t0: float, h: float, n: int) -> list[tuple[int, int]]:
        """The timed requests on the grid t_j = t0 + j·h, j = 0..n: (j, gear) for each j at
        which :meth:`gear_request` (called at every t_j in order, from a new driver) returns a
        different value than at t_(j-1) (j = 0: than 0), ascending. The same comparisons as
        gear_request (at <= t_j + 1e-12) on the same floats, so the same values; threshold
        triggers are not included."""
        first: list[tuple[int, int]] = []  # (first j at which request i is due, its gear)
        for at, gear in zip(self._timed_at, self._timed_gear, strict=True):
            if not at <= t0 + n * h + 1e-12:
                break  # sorted: this and the later ones are never due on the grid
            j = min(max(int((at - t0) / h) - 1, 0), n)
            while j > 0 and at <= t0 + (j - 1) * h + 1e-12:
                j -= 1
            while not at <= t0 + j * h + 1e-12:
                j += 1
            first.append((j, gear))
        changes: list[tuple[int, int]] = []
        request = 0
        for i, (j, gear) in enumerate(first):
            if i + 1 < len(first) and first[i + 1][0] == j:
                continue  # a later request due at the same point wins (bisect_right)
            if gear != request:
                changes.append((j, gear))
                request = gear
        return changes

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
