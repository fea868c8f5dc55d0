# Controlled experiment for the paper's conclusion 1 (PHYSICS.md §6 invariants 10, 11, 13): one
# 1→2 upshift at 200 N·m from 10 m/s with the speed phase fixed at 200 ms and only the torque
# release and reinstatement durations changed (paper_release_20ms / _200ms / _400ms).
name: paper_release_20ms
description: 1→2 upshift at 200 N·m, t_release = t_reinstate = 0.02 s, t_speed = 0.2 s
controller:
  parameters:
    t_release: 0.02
    t_speed: 0.2
    t_reinstate: 0.02
simulation:
  step: 1.0e-4
  stop_time: 1.6
  coupling: gauss-seidel
initial:
  gear: 1
  vehicle_speed: 10.0     # m/s
driver:
  torque_demand: 200.0    # N·m at the motor
  shifts:
    - {at: 0.1, gear: 2}
record:
  interval: 1.0e-4
expect:
  - {metric: duration, shift: 0, max: 1.5}
