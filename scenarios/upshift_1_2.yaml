# The smallest complete example: one 1→2 upshift at 200 N·m, t_D = 0.2 s.
name: upshift_1_2
description: 1→2 upshift at 200 N·m demand, all stage durations 0.2 s (t_D)
controller:
  parameters:
    t_D: 0.2
simulation:
  step: 1.0e-4
  stop_time: 1.5
  coupling: gauss-seidel
initial:
  gear: 1
  vehicle_speed: 10.0
driver:
  torque_demand: 200.0
  shifts:
    - {at: 0.1, gear: 2}
record:
  interval: 1.0e-4
expect:
  - {metric: duration, shift: 0, max: 1.0}
