"""FMU adapter of the plant: ports ↔ :class:`plant.Plant`, nothing else (no physics here).

Built by `make fmus` into `fmus/build/CamtPlant.fmu` (model identifier CamtPlant).
The build packs `src/plant` and
`fmus/slave_support.py` under module names unique to this FMU and rewrites the two imports
below accordingly, so that the FMU never picks up another FMU's or the host's copy.
"""

from fmus.slave_support import SafeSlave, StepRejectedError
from plant import Plant, PlantError, PlantInputs, consistent_initial_state
from plant.ports import PORTS, parameters_from_ports

_PARAMETERS = tuple(p.name for p in PORTS if p.causality == "parameter")


class CamtPlant(SafeSlave):
    """Clutchless-AMT EV plant: DC motor, 7-DOF driveline, synchronizer, road load."""

    author = "camt-cosim"
    description = (
        "Clutchless AMT electric vehicle plant: DC-equivalent motor, 7-DOF driveline, "
        "synchronizer-engaged 4-speed gearbox, road load (APVC 2015, PHYSICS.md)"
    )
    version = "0.1.0"
    PORTS = PORTS
    INPUT_ERRORS = (PlantError,)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._plant = None

    def _create(self, start_time: float) -> None:
        values = {name: getattr(self, name) for name in _PARAMETERS}
        params = parameters_from_ports(values)
        initial = consistent_initial_state(
            params,
            int(self.initial_gear),
            float(self.initial_vehicle_speed),
            float(self.initial_motor_torque),
            road_grade=float(self.initial_road_grade),
        )
        self._plant = Plant(params, initial, start_time=start_time)
        self._write_outputs(self._plant.outputs[1:])

    def _step(self, t: float, h: float) -> None:
        if self._plant is None:
            raise StepRejectedError("the plant was not initialized (see the initialization error)")
        inputs = PlantInputs(
            self.motor_voltage, self.gear_select, self.sleeve_force, self.road_grade
        )
        self._write_outputs(self._plant.step(t, h, inputs)[1:])

    def _component_state(self):
        return self._plant.get_state()

    def _restore_component_state(self, state) -> None:
        self._plant.set_state(state)
