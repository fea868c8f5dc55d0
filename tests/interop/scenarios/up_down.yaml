# Both directions in one run, with every driver input in use: a 1→2 upshift at 0.1 s, a 2→1
# downshift at 1.3 s, a torque-demand table and a grade table over time. Used by the
# external-host comparisons (tests/interop): each shift runs from request to driving again.
# The kinematic engagement model (PHYSICS.md §3): the hosts are compared with this
# project's master at 1e-9 of each signal's scale, and with the force model (§7, the default)
# libcosim's trace differs by 1.7e-9 on vehicle_jerk around t = 1.788 s (issue 15; not
# investigated further: the force model locates its sleeve and teeth events inside a step
# only to ~1e-9 s, README "The plant", known limits).
name: up_down
description: 1→2 at 0.1 s, 2→1 at 1.3 s, torque-demand ramps, a 0.02 rad grade ramp over 0.8-0.9 s
plant:
  parameters:
    engagement_model: 0
controller:
  parameters:
    t_D: 0.2
simulation: {step: 1.0e-4, stop_time: 2.6, coupling: jacobi}
initial: {gear: 1, vehicle_speed: 10.0}
driver:
  torque_demand: {table: [[0.0, 150.0], [0.05, 200.0], [1.2, 200.0], [1.25, 120.0]]}
  shifts:
    - {at: 0.1, gear: 2}
    - {at: 1.3, gear: 1}
road:
  grade: {table: [[0.0, 0.0], [0.8, 0.0], [0.9, 0.02]], over: time}
