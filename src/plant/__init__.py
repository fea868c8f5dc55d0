"""Plant model of the clutchless-AMT electric vehicle (pure Python/numpy, no FMI imports).

Typical use::

    from camt.plant import Plant, PlantParameters, PlantInputs, consistent_initial_state

    p = PlantParameters()
    init = consistent_initial_state(p, gear=1, vehicle_speed=10.0, motor_torque=200.0)
    plant = Plant(p, init)
    out = plant.step(0.0, 1e-4, PlantInputs(init.motor_voltage, 1, 0.0, 0.0))
"""

from .errors import ParameterError, PlantError, PlantInputError, PlantStateError
from .initial_state import consistent_initial_state
from .parameters import PlantParameters, parameter_table
from .plant import Plant, PlantEvent, PlantInitialState, PlantInputs, PlantOutputs
from .synchronizer import SleeveState

__all__ = [
    "ParameterError",
    "Plant",
    "PlantError",
    "PlantEvent",
    "PlantInitialState",
    "PlantInputError",
    "PlantInputs",
    "PlantOutputs",
    "PlantParameters",
    "PlantStateError",
    "SleeveState",
    "consistent_initial_state",
    "parameter_table",
]
