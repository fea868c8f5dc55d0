"""Shift controller of the clutchless-AMT electric vehicle (no FMI imports).

from camt.controller import ShiftController, ControllerParameters, ControllerInputs
ctl = ShiftController(ControllerParameters.from_mapping({"t_D": 0.2}))
out = ctl.step(t, h, ControllerInputs(...))   # applied by the plant over [t, t + h]
v = ctl.step_array(t, h, inputs_array)         # the same on arrays (a live numpy view)

The computation is the C core in ``native/`` (docs/NATIVE.md), loaded through ``_native``
(ctypes) and compiled on first import; parameters and ports stay declared here in Python.
"""

from .errors import (
    ControllerError,
    ControllerInputError,
    ControllerParameterError,
    SampleRateWarning,
)
from .parameters import ControllerParameters, parameter_table
from .ports import (
    INPUT_PORTS,
    OUTPUT_PORTS,
    PARAMETER_PORTS,
    PORTS,
    ControllerInputs,
    ControllerOutputs,
    Port,
    inputs_from_plant,
)
from .profiles import PSI_MAX_SLOPE, psi, psi_and_slope, psi_slope
from .shift_controller import ShiftController, initial_outputs
from .stages import STAGE_NAMES, ControllerEvent, Stage

__all__ = [
    "INPUT_PORTS",
    "OUTPUT_PORTS",
    "PARAMETER_PORTS",
    "PORTS",
    "PSI_MAX_SLOPE",
    "STAGE_NAMES",
    "ControllerError",
    "ControllerEvent",
    "ControllerInputError",
    "ControllerInputs",
    "ControllerOutputs",
    "ControllerParameterError",
    "ControllerParameters",
    "Port",
    "SampleRateWarning",
    "ShiftController",
    "Stage",
    "initial_outputs",
    "inputs_from_plant",
    "parameter_table",
    "psi",
    "psi_and_slope",
    "psi_slope",
]
