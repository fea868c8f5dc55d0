"""A pythonfmu controller FMU whose Python code raises at a chosen call: pythonfmu turns any
exception in the slave into fmi2Fatal, which the master must contain and then leave alone.

Harmless otherwise (zero motor current, the engaged gear held, the actuator off). Configured
at instantiate from the environment (one build serves every test):

    CAMT_FAULT="kind=raise,call=do_step|exit_initialization_mode,time=0.02"
    CAMT_FAULT_CALLS=FILE   every call into the slave after it raised is appended to FILE

Standalone on purpose (no project imports): it is packed and loaded like a third party's FMU.
The port names are the controller contract's (src/controller/ports.py); `camt check-fmu` and
the scenario loader check them.
"""

import os

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real

KE = 0.5  # V.s/rad, the plant's back-EMF constant
REAL_INPUTS = ("motor_speed", "motor_current", "wheel_speed", "output_speed",
               "sleeve_position", "torque_demand")  # fmt: skip
INT_INPUTS = ("engaged_gear", "gear_request")
REAL_OUTPUTS = ("motor_voltage", "sleeve_force", "torque_reference", "speed_reference")
INT_OUTPUTS = ("gear_select", "shift_stage")


class InjectedFaultError(RuntimeError):
    """The exception the fault raises (its message names the call and the time)."""


class RaisingController(Fmi2Slave):
    author = "camt-cosim fault-injection tests"
    description = "controller-shaped pythonfmu FMU that raises on request"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        for name in (*REAL_INPUTS, *REAL_OUTPUTS):
            setattr(self, name, 0.0)
        for name in (*INT_INPUTS, *INT_OUTPUTS):
            setattr(self, name, 0)
        for name in REAL_INPUTS:
            self.register_variable(Real(name, causality=Fmi2Causality.input))
        for name in INT_INPUTS:
            self.register_variable(
                Integer(name, causality=Fmi2Causality.input, variability=Fmi2Variability.discrete)
            )
        for name in REAL_OUTPUTS:
            self.register_variable(Real(name, causality=Fmi2Causality.output))
        for name in INT_OUTPUTS:
            self.register_variable(
                Integer(name, causality=Fmi2Causality.output, variability=Fmi2Variability.discrete)
            )
        fault = dict(
            item.split("=", 1)
            for item in os.environ.get("CAMT_FAULT", "").split(",")
            if "=" in item
        )
        self._raise_in = fault.get("call") if fault.get("kind") == "raise" else None
        self._raise_at = float(fault.get("time", "0"))
        self._calls_file = os.environ.get("CAMT_FAULT_CALLS")
        self._raised = False
        self._time = 0.0

    # every entry point: record calls after the exception, raise when due
    def _enter(self, call: str, t: float) -> None:
        if self._raised:
            if self._calls_file:
                with open(self._calls_file, "a") as f:
                    f.write(f"{call} after the slave raised (fmi2Fatal)\n")
            return
        if call == self._raise_in and t >= self._raise_at - 1e-12:
            self._raised = True
            raise InjectedFaultError(f"injected exception in {call} at t = {t:g} s")

    def _compute(self) -> None:
        self.motor_voltage = max(-360.0, min(360.0, KE * self.motor_speed))
        self.gear_select = self.engaged_gear
        self.sleeve_force = self.torque_reference = 0.0
        self.shift_stage = 0
        self.speed_reference = self.motor_speed

    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self._enter("setup_experiment", start_time)
        self._time = start_time

    def enter_initialization_mode(self):
        self._enter("enter_initialization_mode", self._time)

    def exit_initialization_mode(self):
        self._enter("exit_initialization_mode", self._time)
        self._compute()

    def do_step(self, current_time, step_size):
        self._enter("do_step", current_time)
        self._compute()
        self._time = current_time + step_size
        return True

    def terminate(self):
        self._enter("terminate", self._time)

    def get_real(self, vrs):
        self._enter("get_real", self._time)
        return super().get_real(vrs)

    def get_integer(self, vrs):
        self._enter("get_integer", self._time)
        return super().get_integer(vrs)

    def set_real(self, vrs, values):
        self._enter("set_real", self._time)
        super().set_real(vrs, values)

    def set_integer(self, vrs, values):
        self._enter("set_integer", self._time)
        super().set_integer(vrs, values)
