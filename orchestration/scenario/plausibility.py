"""Plausibility of a scenario: values that load but cannot mean what they say.

Each problem names the key, what is wrong and what to write instead; `camt run` and
`camt validate` refuse a scenario with any (exit code 2) unless `--force` is given, which
runs it anyway and records the problems in run.json (`forced`). The checks:

* a stage duration (t_release, t_speed, t_reinstate) longer than the run: durations are in
  seconds (`t_D: 300` meant 300 ms);
* ω_c·h above the controller's damping bound (max_omega_c_h, 0.3): the sampled current loop
  with one step of delay loses its damping near ω_c·h ≈ 1 (PHYSICS.md §3);
* a grade beyond ±45 % (tan θ > 0.45): grades are in radians;
* a step that cannot resolve a stage duration: fewer than MIN_STEPS_PER_STAGE steps per
  half-bump profile ψ (PHYSICS.md §3);
* a shift request that can never fire in the run's range: a time at or after the stop time,
  a threshold outside the signal's declared range or, for `vehicle_speed above`, beyond what
  the motor's peak torque (KT·I_max through the lowest gear) and the steepest downhill grade
  can reach by the stop time; a timed request for the gear the previous request (or the
  initial gear) already asks for, which the controller ignores.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from camt.orchestration.scenario.language import Scenario, Table

#: grades beyond this rise/run are not roads (the steepest public roads are ~35 %)
MAX_GRADE = 0.45
#: communication steps per stage-duration profile: ψ needs them to be a smooth bump
MIN_STEPS_PER_STAGE = 10
STAGES = ("t_release", "t_speed", "t_reinstate")
_G = 9.81


@dataclass(frozen=True)
class Problem:
    """`where` (file: key), what is wrong and what to write instead."""

    where: str
    message: str

    def __str__(self) -> str:
        return f"{self.where}: {self.message}"


def _controller_values(scenario: Scenario) -> dict:
    """The controller's parameter values: its defaults with the scenario's on top (names the
    project's controller does not have are ignored: a third party's own parameters)."""
    import dataclasses

    from camt.controller import ControllerParameters

    values = {f.name: f.default for f in dataclasses.fields(ControllerParameters)}
    values.update({k: v for k, v in scenario.controller.parameters.items() if k in values})
    return values


def problems(scenario: Scenario) -> list[Problem]:
    """Every plausibility problem of `scenario` (empty: plausible)."""
    path = scenario.path
    q = _controller_values(scenario)
    out: list[Problem] = []
    h, stop = scenario.step, scenario.stop_time
    given = scenario.controller.parameters
    # the stage durations matter only to a run that shifts
    shifting = bool(scenario.shifts) or bool(q.get("auto_shift"))
    for name in STAGES if shifting else ():
        value = float(q[name])
        # the loader has expanded t_D into the three; a default is named as t_D would set it
        key = f"controller.parameters.{name}" if name in given else "controller.parameters.t_D"
        if value > stop:
            out.append(
                Problem(
                    f"{path}: {key}",
                    f"{name} = {value:g} s is longer than the run (simulation.stop_time = "
                    f"{stop:g} s): "
                    + (
                        f"durations are in seconds; for {value:g} ms write {value / 1e3:g}"
                        if value >= 1.0
                        else "shorten it or lengthen the run"
                    ),
                )
            )
        elif value < MIN_STEPS_PER_STAGE * h:
            out.append(
                Problem(
                    f"{path}: {key}",
                    f"{name} = {value:g} s is {value / h:.3g} steps of simulation.step = {h:g} "
                    f"s; the stage profile needs at least {MIN_STEPS_PER_STAGE}: write step <= "
                    f"{value / MIN_STEPS_PER_STAGE:.3g} s or {name} >= "
                    f"{MIN_STEPS_PER_STAGE * h:.3g} s",
                )
            )
    omega_c, bound = float(q["omega_c"]), float(q["max_omega_c_h"])
    if omega_c * h > bound:
        out.append(
            Problem(
                f"{path}: simulation.step",
                f"step = {h!r} s gives omega_c*h = {omega_c * h:.3g} > {bound:g}: the sampled "
                f"current loop loses its damping (PHYSICS.md §3); write step <= "
                f"{bound / omega_c:.3g} s",
            )
        )
    out += _grade(scenario)
    out += _requests(scenario, q)
    return out


def _grade(scenario: Scenario) -> list[Problem]:
    g = scenario.grade
    values = g.y if isinstance(g, Table) else (g,)
    worst = max(values, key=abs)
    if abs(math.tan(worst)) <= MAX_GRADE:
        return []
    return [
        Problem(
            f"{scenario.path}: road.grade",
            f"{worst:g} rad is a {100 * math.tan(worst):.0f} % grade, beyond "
            f"±{100 * MAX_GRADE:.0f} %: road.grade is in radians (a 5 % grade is 0.05 rad; "
            "or write grade_percent: 5)",
        )
    ]


def _requests(scenario: Scenario, q: dict) -> list[Problem]:
    from camt.orchestration.running.runner import contract_plant_parameters
    from camt.plant.ports import OUTPUT_PORTS, parameters_from_ports

    path, stop = scenario.path, scenario.stop_time
    out: list[Problem] = []
    ranges = {p.name: (p.minimum, p.maximum) for p in OUTPUT_PORTS}
    previous = scenario.initial_gear
    # with threshold triggers the order of the requests is not known beforehand
    triggers = any(s.signal is not None for s in scenario.shifts)
    timed = sorted(
        ((s.at, k, s) for k, s in enumerate(scenario.shifts) if s.at is not None),
        key=lambda x: (x[0], x[1]),
    )
    for at, k, s in timed:
        where = f"{path}: driver.shifts[{k}]"
        if at >= stop:
            out.append(
                Problem(
                    where,
                    f"at: {at:g} s is not before the run's end "
                    f"(stop_time = {stop:g} s): write at < {stop:g}",
                )
            )
        elif s.gear == previous and not triggers:
            out.append(
                Problem(
                    where,
                    f"gear {s.gear} is already engaged or requested by then: "
                    "the controller ignores the request; request another gear",
                )
            )
        previous = s.gear
    try:
        p = parameters_from_ports(contract_plant_parameters(scenario))
    except Exception:  # a bad plant parameter is check_ports' to report
        p = None
    for k, s in enumerate(scenario.shifts):
        if s.signal is None:
            continue
        where = f"{path}: driver.shifts[{k}].when"
        lo, hi = ranges.get(s.signal, (None, None))
        way = "above" if s.above else "below"
        if s.above and hi is not None and s.threshold >= hi:
            out.append(
                Problem(
                    where,
                    f"{s.signal} never goes above {s.threshold:g} (its "
                    f"maximum is {hi:g}): the request never fires",
                )
            )
        elif not s.above and lo is not None and s.threshold <= lo:
            out.append(
                Problem(
                    where,
                    f"{s.signal} never goes below {s.threshold:g} (its "
                    f"minimum is {lo:g}): the request never fires",
                )
            )
        elif s.signal == "vehicle_speed" and s.above and p is not None:
            reach = _max_speed(scenario, p, q)
            if s.threshold >= reach:
                out.append(
                    Problem(
                        where,
                        f"vehicle_speed cannot go {way} {s.threshold:g} m/s by stop_time = "
                        f"{stop:g} s (from {scenario.initial_speed:g} m/s at most {reach:.3g} "
                        "m/s at the motor's peak torque in the lowest gear): the request "
                        "never fires; lower the threshold or lengthen the run",
                    )
                )
    return out


def _max_speed(scenario: Scenario, p, q: dict) -> float:
    """An upper bound of the vehicle speed by the stop time [m/s]: peak motor torque
    KT·I_max through the largest total ratio, with no resistance, down the steepest grade."""
    g = scenario.grade
    grades = g.y if isinstance(g, Table) else (g,)
    downhill = max(0.0, -math.sin(min(grades)))
    force = (
        float(q["KT"])
        * float(q["I_max"])
        * max(p.total_ratio(k) for k in range(1, p.n_gears + 1))
        / p.r_t
    )
    return scenario.initial_speed + (force / p.M + _G * downhill) * scenario.stop_time
