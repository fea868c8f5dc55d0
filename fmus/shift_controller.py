"""FMU adapter of the shift controller: ports ↔ :class:`controller.ShiftController`, nothing else.

Built by `make fmus` into `fmus/build/ShiftController.fmu` (model identifier
ShiftController). The build packs `src/controller` and `fmus/slave_support.py` under module
names unique to this FMU and rewrites the two imports below accordingly.

Timing: one communication step size h per run (the first doStep's; the modelDescription
says canHandleVariableCommunicationStepSize = false). `doStep(t, h)` takes the inputs set
before it as the measurements at t + h and computes the commands for [t + h, t + 2h]
(`ShiftController.step(t + h, h, inputs)`). Under Gauss–Seidel with the plant first those
inputs are exactly the plant's outputs at t + h, and the loop closes over one communication
step, as on an ECU; under Jacobi they are the plant's outputs at t (one step older). At the
end of initialization (and whenever they are read in initialization mode) the outputs are
the bumpless holding command of `controller.initial_outputs` for the inputs set so far (the
plant's outputs at t0); inputs the step would refuse (non-finite, an engaged gear out of
range) fail the initialization instead.
"""

import math
import warnings

from pythonfmu.enums import Fmi2Status

from camt.controller import ControllerError, ControllerInputs, initial_outputs
from camt.controller import ShiftController as Controller
from camt.controller.ports import PORTS, parameters_from_ports
from camt.fmus.slave_support import SafeSlave, StepRejectedError, escape_log

_PARAMETERS = tuple(p.name for p in PORTS if p.causality == "parameter")
#: relative difference of h from the run's first h accepted as round-off (a master's
#: t_{k+1} - t_k in floating point)
_STEP_RTOL = 1e-9


class ShiftController(SafeSlave):
    """Five-stage clutchless-AMT shift controller with torque (current) and speed loops."""

    author = "camt-cosim"
    description = (
        "Clutchless AMT shift controller: torque release, synchronizer disengagement, motor "
        "speed synchronization, engagement, torque reinstatement (APVC 2015, PHYSICS.md)"
    )
    version = "0.1.0"
    PORTS = PORTS
    INPUT_ERRORS = (ControllerError,)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._controller = None
        self._h = None

    def _create(self, start_time: float) -> None:
        params = parameters_from_ports({name: getattr(self, name) for name in _PARAMETERS})
        inputs = self._inputs()
        _check_initial_inputs(inputs, len(params.gear_ratios))
        self._controller = Controller(params)
        self._h = None
        # outputs at t0, before any step, from the inputs the master set during initialization
        self._write_outputs(initial_outputs(params, inputs))

    def _build_for_restore(self, start_time: float) -> None:
        # the restored state brings its own outputs and inputs: no initial command
        params = parameters_from_ports({name: getattr(self, name) for name in _PARAMETERS})
        self._controller = Controller(params)
        self._h = None

    def _inputs(self) -> ControllerInputs:
        return ControllerInputs(
            self.motor_speed,
            self.motor_current,
            self.wheel_speed,
            self.output_speed,
            self.engaged_gear,
            self.sleeve_position,
            self.torque_demand,
            self.gear_request,
        )

    def _step(self, t: float, h: float) -> None:
        if self._controller is None:
            raise StepRejectedError("the controller was not initialized (see the earlier error)")
        if h != self._h:  # the first step (or h within round-off of it)
            if self._h is not None and abs(h - self._h) > _STEP_RTOL * self._h:
                raise StepRejectedError(
                    f"communication step size h = {h!r} s differs from this run's "
                    f"h = {self._h!r} s: the controller is sampled at one period (its loops are "
                    "discretized at h; canHandleVariableCommunicationStepSize = false)"
                )
            # the controller warns once per new sample period: pass it on
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                outputs = self._controller.step(t + h, h, self._inputs())
            for w in caught:
                self.log(escape_log(w.message), Fmi2Status.warning)
            if self._h is None:
                self._h = h
        else:
            outputs = self._controller.step(t + h, h, self._inputs())
        self._write_outputs(outputs)

    def _component_state(self):
        return {"controller": self._controller.get_state(), "h": self._h}

    def _restore_component_state(self, state) -> None:
        self._controller.set_state(state["controller"])
        self._h = state["h"]


def _check_initial_inputs(inputs: ControllerInputs, n_gears: int) -> None:
    """The initial command is computed from the inputs set during initialization: refuse
    values the controller's step would refuse (a NaN measurement would otherwise clamp to a
    full-supply voltage command)."""
    for name, value in zip(ControllerInputs._fields, inputs, strict=True):
        if name in ("engaged_gear", "gear_request"):
            continue
        if not (isinstance(value, float | int) and math.isfinite(value)):
            raise StepRejectedError(f"input {name!r} = {value!r} is not finite")
    if not (isinstance(inputs.engaged_gear, int) and 0 <= inputs.engaged_gear <= n_gears):
        raise StepRejectedError(
            f"input 'engaged_gear' = {inputs.engaged_gear!r} is out of range 0..{n_gears}"
        )
