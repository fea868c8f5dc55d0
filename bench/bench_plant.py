"""Micro-benchmark of `Plant.step` at h = 0.1 ms, with the scipy reference as the baseline."""

from __future__ import annotations

from camt.plant import Plant, PlantInputs, PlantParameters, consistent_initial_state
from camt.plant.continuous_reference import ReferencePlant
from camt.plant.scripted_shift import ScriptedShifts

from .timing import per_call_us

H = 1e-4


def _driving(p, init, steps):
    def make():
        plant = Plant(p, init)
        u = PlantInputs(init.motor_voltage, 1, 0.0, 0.0)
        plant.step(0.0, H, u)  # builds the cached step matrices of the mode

        def run():
            step = plant.step
            for k in range(1, steps + 1):
                step(k * H, H, u)
            return steps

        return run

    return make


def _shifting(p, init, steps):
    """Up- and downshift: every synchronizer event; the driver's inputs precomputed."""
    plant = Plant(p, init)
    drv = ScriptedShifts(p)
    inputs = []
    y = plant.outputs
    for k in range(steps):
        u = drv.inputs(k * H, y)
        inputs.append(u)
        y = plant.step(k * H, H, u)

    def make():
        fresh = Plant(p, init)

        def run():
            step = fresh.step
            for k, u in enumerate(inputs):
                step(k * H, H, u)
            return steps

        return run

    return make


def _reference(p, init, steps):
    def make():
        ref = ReferencePlant(p, init)
        u = PlantInputs(init.motor_voltage, 1, 0.0, 0.0)

        def run():
            for k in range(steps):
                ref.advance(k * H, (k + 1) * H, u, [(k + 1) * H])
            return steps

        return run

    return make


def run() -> list[tuple[str, float, str]]:
    p = PlantParameters()
    init = consistent_initial_state(p, 1, 10.0, 200.0)
    driving = per_call_us(_driving(p, init, 20000))
    shifting = per_call_us(_shifting(p, init, 17000), repetitions=3)
    reference = per_call_us(_reference(p, init, 1000), repetitions=3)
    return [
        driving.row("plant step (h=0.1 ms, driving)"),
        shifting.row("plant step (h=0.1 ms, up- and downshift)"),
        reference.row("scipy reference step (h=0.1 ms, driving)"),
        ("scipy reference / plant step", reference.median / driving.median, "x"),
    ]
