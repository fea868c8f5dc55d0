"""The scenario's driver as an FMU (CamtDriver.fmu), for the exported systems (`camt
export-ssp`, `camt export-fmu`): the torque-demand and grade tables and the shift requests
of the scenario compiled into a native FMU (fmus/driver_codegen.py, fmus/native/driver_model.c)
that follows the rules of :class:`camt.orchestration.scenario.driver.Driver` on the same doubles.

Under a Jacobi master (Ecos, libcosim, the container FMUs) the driver's outputs at t_k are
its values at t_k: the torque demand, the timed requests and a grade over time equal those
of `camt run` with `coupling: jacobi` exactly. A threshold trigger and a grade over
distance read the plant's outputs, which a Jacobi master hands to the driver one step
later than this project's master evaluates them (its driver is part of the master and sees
the plant outputs of the same instant): the request fires, and the grade follows the
position, one communication step later (:func:`one_step_late`).
"""

from __future__ import annotations

from pathlib import Path

from camt.orchestration.scenario.language import Scenario, Table

#: (driver output, component, component input) of the driver's connections
CONNECTIONS = [
    ("driver", "torque_demand", "controller", "torque_demand"),
    ("driver", "gear_request", "controller", "gear_request"),
    ("driver", "road_grade", "plant", "road_grade"),
]


def tables(scenario: Scenario):
    """The scenario's external inputs as :class:`camt.fmus.driver_codegen.DriverTables`."""
    from camt.fmus.driver_codegen import DriverTables

    def as_table(value) -> tuple[tuple[float, ...], tuple[float, ...], bool]:
        if isinstance(value, Table):
            return tuple(map(float, value.x)), tuple(map(float, value.y)), value.over == "distance"
        return (0.0,), (float(value),), False

    demand_x, demand_y, _ = as_table(scenario.torque_demand)
    grade_x, grade_y, over_distance = as_table(scenario.grade)
    timed = tuple(sorted((float(s.at), int(s.gear)) for s in scenario.shifts if s.at is not None))
    triggers = tuple(
        (s.signal, bool(s.above), float(s.threshold), int(s.gear))
        for s in scenario.shifts
        if s.signal is not None
    )
    return DriverTables(scenario.name, demand_x, demand_y, grade_x, grade_y, over_distance,
                        timed, triggers)  # fmt: skip


def one_step_late(scenario: Scenario) -> list[str]:
    """What of the scenario a Jacobi master's driver FMU sees one step late (empty: the
    exported system reproduces `camt run` with `coupling: jacobi` exactly)."""
    out = [f"shift trigger on {s.signal}" for s in scenario.shifts if s.signal is not None]
    if isinstance(scenario.grade, Table) and scenario.grade.over == "distance":
        out.append("road grade over distance")
    return out


def build(scenario: Scenario, out_dir: Path) -> Path:
    """Build out_dir/CamtDriver.fmu for the scenario; return its path."""
    from camt.fmus.build import build_driver

    return build_driver(tables(scenario), Path(out_dir))
