"""A shift controller written in Python, packaged as an FMU with pythonfmu: a template.

Copy this file, change the class name and the logic in ``do_step``, and build it::

    .venv/bin/python -m pythonfmu build -f my_shift_controller.py      # -> MyShiftController.fmu
    .venv/bin/camt check-fmu MyShiftController.fmu --role controller  # does it fit the contract?

then name it in a scenario (``controller: {fmu: MyShiftController.fmu}``) and run it with
``camt run``; `camt run` runs a Python-written FMU in a child process (``--isolate`` is the
default for third-party FMUs). A native FMI host needs ``eval "$(camt fmu-env)"`` first
(pythonfmu FMUs run inside a Python interpreter).

The ports are the controller contract of ``docs/PORTS.md`` under their contract names, so no
port map is needed. Inputs (measured at the communication point t): motor_speed [rad/s],
motor_current [A], wheel_speed [rad/s], output_speed [rad/s], engaged_gear [-],
sleeve_position [m], torque_demand [N·m], gear_request [-]. Outputs (applied by the plant
over [t, t + h]): motor_voltage [V], gear_select [-], sleeve_force [N], shift_stage [-],
torque_reference [N·m], speed_reference [rad/s]. Outputs must be valid in initialization
mode too: pythonfmu reads them before the first step, so ``exit_initialization_mode``
computes them from the inputs set so far.

The logic here is deliberately simple (linear torque ramps, a proportional current loop with
back-EMF feed-forward, a proportional speed match): a starting point, not a reference.
"""

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real

# Motor and gearbox constants of the nominal plant (PHYSICS.md §4); parameters of your own.
KE, R, L, J_MOTOR = 0.5, 0.025, 0.25e-3, 0.06  # V·s/rad, Ω, H, kg·m²
TOTAL_RATIOS = (12.6, 8.4, 5.88, 4.2)  # i1(g)·i2 for gears 1..4
V_DC = 360.0  # V
STAGES = {"drive": 0, "release": 1, "disengage": 2, "sync": 3, "engage": 4, "reinstate": 5}


class MyShiftController(Fmi2Slave):
    author = "you"
    description = "a shift controller written in Python (camt-cosim template)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        # inputs
        self.motor_speed = self.motor_current = self.wheel_speed = 0.0
        self.output_speed = self.sleeve_position = self.torque_demand = 0.0
        self.engaged_gear = self.gear_request = 0
        # outputs
        self.motor_voltage = self.sleeve_force = 0.0
        self.torque_reference = self.speed_reference = 0.0
        self.gear_select = self.shift_stage = 0
        # parameters
        self.ramp_time = 0.1  # s, torque release and reinstatement
        self.force = 500.0  # N, sleeve actuator force during a shift
        self.current_gain = 500.0  # rad/s, proportional current loop bandwidth
        for name in ("motor_speed", "motor_current", "wheel_speed", "output_speed",
                     "sleeve_position", "torque_demand"):  # fmt: skip
            self.register_variable(Real(name, causality=Fmi2Causality.input))
        for name in ("engaged_gear", "gear_request"):
            self.register_variable(
                Integer(name, causality=Fmi2Causality.input, variability=Fmi2Variability.discrete)
            )
        for name in ("motor_voltage", "sleeve_force", "torque_reference", "speed_reference"):
            self.register_variable(Real(name, causality=Fmi2Causality.output))
        for name in ("gear_select", "shift_stage"):
            self.register_variable(
                Integer(name, causality=Fmi2Causality.output, variability=Fmi2Variability.discrete)
            )
        for name in ("ramp_time", "force", "current_gain"):
            self.register_variable(
                Real(name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed)
            )
        self._phase, self._t0, self._target, self._last_request, self._gear = "drive", 0.0, 0, 0, 0

    def exit_initialization_mode(self):
        # the outputs a master reads before the first step: hold the demanded torque in gear
        self._gear = self.engaged_gear
        self._command(self.torque_demand, self._gear, 0.0)

    def do_step(self, current_time, step_size):
        t = current_time
        if self.gear_request != self._last_request:
            self._last_request = self.gear_request
            if self.gear_request not in (0, self._gear) and self._phase == "drive":
                self._target, self._phase, self._t0 = self.gear_request, "release", t
        torque, gear, force = self.torque_demand, self._gear, 0.0
        s = (t - self._t0) / self.ramp_time
        if self._phase == "release":
            torque *= max(0.0, 1.0 - s)
            if s >= 1.0:
                self._phase = "disengage"
        if self._phase == "disengage":
            torque, gear, force = 0.0, 0, self.force
            if self.engaged_gear == 0 and self.sleeve_position < 1e-4:
                self._phase = "sync"
        if self._phase == "sync":
            gear, force = 0, self.force
            error = self.motor_speed - TOTAL_RATIOS[self._target - 1] * self.wheel_speed
            torque = max(-150.0, min(150.0, -J_MOTOR * 40.0 * error))
            if abs(error) < 1.0:
                self._phase = "engage"
        if self._phase == "engage":
            torque, gear, force = 0.0, self._target, self.force
            if self.engaged_gear == self._target and self.sleeve_position > 8.5e-3:
                self._gear, self._phase, self._t0 = self._target, "reinstate", t
                s = 0.0
        if self._phase == "reinstate":
            gear = self._gear
            torque *= min(1.0, s)
            if s >= 1.0:
                self._phase = "drive"
        self._command(torque, gear, force)
        return True

    def _command(self, torque, gear, force):
        current = torque / KE
        voltage = KE * self.motor_speed + R * current
        voltage += L * self.current_gain * (current - self.motor_current)
        self.motor_voltage = max(-V_DC, min(V_DC, voltage))
        self.gear_select, self.sleeve_force = gear, force
        self.torque_reference, self.speed_reference = torque, self.motor_speed
        self.shift_stage = STAGES[self._phase]
