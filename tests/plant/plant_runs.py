"""Recorded runs of the plant for the physics tests."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from camt.plant import Plant, PlantInputs, PlantParameters, consistent_initial_state
from camt.plant.scripted_shift import ScriptedShifts

H = 1e-4  # the co-simulation communication step the issue specifies [s]
SAMPLE = 10  # the scripted driver samples every 10 plant steps (1 ms)


@dataclass
class Run:
    """A recorded plant run: outputs and state per step, the inputs per driver sample."""

    plant: Plant
    driver: ScriptedShifts
    initial: object
    outputs: list = field(default_factory=list)
    states: list = field(default_factory=list)
    flows: list = field(default_factory=list)
    inputs: list[PlantInputs] = field(default_factory=list)

    def series(self, name: str) -> np.ndarray:
        return np.array([getattr(o, name) for o in self.outputs])


def run_scripted(p: PlantParameters, gears=(2, 1), seconds=1.7, grade=0.0, **driver) -> Run:
    """Gear 1 at 10 m/s under 200 N·m, then the scripted shifts, at h = 0.1 ms."""
    init = consistent_initial_state(p, 1, 10.0, 200.0, road_grade=grade)
    plant = Plant(p, init)
    drv = ScriptedShifts(p, gears=gears, road_grade=grade, **driver)
    run = Run(plant, drv, init)
    y = plant.outputs
    for k in range(round(seconds / H)):
        t = k * H
        u = drv.inputs(t, y)
        if k % SAMPLE == 0:
            run.inputs.append(u)
        y = plant.step(t, H, u)
        run.outputs.append(y)
        run.states.append(plant.state)
        run.flows.append(plant.energy.flows.copy())
    return run
