"""A shift controller written in Python, packaged as an FMU with pythonfmu: a template.

Copy this file, change the class name, the logic in ``do_step`` and, if you add ports or
parameters, the ``PORTS`` declaration; then build it (from the repository root)::

    .venv/bin/python -m camt.fmus.python_fmu my_shift_controller.py -d out/   #
    MyShiftController.fmu
    .venv/bin/camt check-fmu out/MyShiftController.fmu --role controller  # fits, nothing to say

and name it in a scenario (``controller: {fmu: out/MyShiftController.fmu}``) for
``camt run``, which runs a Python-written FMU in a child process (``--isolate`` is the
default for third-party FMUs). A native FMI host needs ``eval "$(camt fmu-env)"`` first
(pythonfmu FMUs run inside a Python interpreter).

``PORTS`` is the one declaration of the FMU's variables: ``__init__`` registers them from it,
and ``camt.fmus.python_fmu`` completes the modelDescription that pythonfmu writes from it (units,
min/max, descriptions, explicit variability, ``Outputs`` with their dependencies,
``InitialUnknowns``), so that ``camt check-fmu`` and ``fmpy validate`` report nothing. The
FMU itself imports nothing but pythonfmu.

The ports are the controller contract of ``docs/PORTS.md`` under their contract names, so no
port map is needed. Inputs are measured at the communication point t; outputs are applied by
the plant over [t, t + h]. The outputs must be valid in initialization mode too: the master
reads them after initialization, before the first step (a controller that leaves 0 V there
makes the plant's first step coast), so ``exit_initialization_mode`` computes them from the
inputs set so far — ``camt check-fmu`` checks it.

The logic here is deliberately simple (linear torque ramps, a proportional current loop with
back-EMF feed-forward, a proportional speed match): a starting point, not a reference.
"""

from typing import NamedTuple

from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real


class Port(NamedTuple):
    """One variable of the FMU: what its modelDescription says about it (SI units)."""

    name: str
    causality: str  # "input" | "output" | "parameter"
    type: str  # "Real" | "Integer" | "Boolean"
    unit: str  # "" for a dimensionless or Integer port
    description: str
    start: float = 0.0  # inputs and parameters: the value before anything is set
    #: the inputs whose value at t this output's value at t is computed from (documentation
    #: of the algorithm; the outputs change only in doStep, so FMI sees no feedthrough)
    depends_on: tuple = ()
    minimum: float | None = None
    maximum: float | None = None


_STAGE = ("motor_speed", "motor_current", "wheel_speed", "engaged_gear", "sleeve_position",
          "gear_request")  # fmt: skip
_TORQUE = (*_STAGE, "torque_demand")

PORTS = (
    Port("motor_speed", "input", "Real", "rad/s", "measured motor rotor speed ω1"),
    Port("motor_current", "input", "Real", "A", "measured motor current I"),
    Port("wheel_speed", "input", "Real", "rad/s", "measured mean wheel-hub speed"),
    Port("output_speed", "input", "Real", "rad/s", "measured transmission output speed ω3"),
    Port("engaged_gear", "input", "Integer", "", "gear whose dog teeth carry torque, 0 = none", 0),
    Port("sleeve_position", "input", "Real", "m", "synchronizer sleeve travel from neutral"),
    Port("torque_demand", "input", "Real", "N.m", "driver's motor torque demand"),
    Port("gear_request", "input", "Integer", "", "requested gear, 0 = no request", 0),
    Port("motor_voltage", "output", "Real", "V", "motor terminal voltage command", 0.0, _TORQUE),
    Port("gear_select", "output", "Integer", "", "synchronizer command: 0 = neutral, g = gear g",
         0, _STAGE),
    Port("sleeve_force", "output", "Real", "N", "axial sleeve actuator force", 0.0, _STAGE),
    Port("shift_stage", "output", "Integer", "", "0 driving, 1 release, 2 disengage, 3 speed "
         "sync, 4 engage, 5 reinstatement", 0, _STAGE),
    Port("torque_reference", "output", "Real", "N.m", "motor torque reference", 0.0, _TORQUE),
    Port("speed_reference", "output", "Real", "rad/s", "motor speed reference", 0.0, _STAGE),
    Port("ramp_time", "parameter", "Real", "s", "torque release and reinstatement time", 0.1,
         minimum=0.0),
    Port("force", "parameter", "Real", "N", "sleeve actuator force during a shift", 500.0,
         minimum=0.0),
    Port("current_gain", "parameter", "Real", "rad/s", "proportional current loop bandwidth",
         500.0, minimum=0.0),
)  # fmt: skip

_TYPES = {"Real": Real, "Integer": Integer, "Boolean": Boolean}
_CAUSALITY = {"input": Fmi2Causality.input, "output": Fmi2Causality.output,
              "parameter": Fmi2Causality.parameter}  # fmt: skip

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
        for port in PORTS:
            setattr(self, port.name, int(port.start) if port.type == "Integer" else port.start)
            if port.causality == "parameter":
                variability = Fmi2Variability.fixed
            elif port.type == "Real":
                variability = Fmi2Variability.continuous
            else:
                variability = Fmi2Variability.discrete
            self.register_variable(
                _TYPES[port.type](
                    port.name, causality=_CAUSALITY[port.causality], variability=variability
                )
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
