# Paper Figure 5: up-shifts 1→2→3→4 then down-shifts 4→3→2→1 at 200 N·m demand, every
# stage duration t_D = 200 ms (release, speed synchronization, reinstatement).
name: paper_fig5_td200
description: Figure 5 of the paper — up- and down-shifts at 200 N·m, t_D = 200 ms
controller:
  parameters:
    t_D: 0.2
simulation:
  step: 1.0e-4            # the binding step of the sampled current loop (PHYSICS.md §3)
  stop_time: 7.0
  coupling: gauss-seidel  # plant first: the controller sees the plant at t+h (ECU-like)
initial:
  gear: 1
  vehicle_speed: 4.0      # m/s
driver:
  torque_demand: 200.0    # N·m at the motor
  shifts:
    - {at: 0.2, gear: 2}
    - {at: 1.3, gear: 3}
    - {at: 2.4, gear: 4}
    - {at: 3.6, gear: 3}
    - {at: 4.7, gear: 2}
    - {at: 5.8, gear: 1}
record:
  interval: 1.0e-4
expect:
  - {metric: duration, max: 1.0}   # the paper's goal for t_D = 0.2 s: every shift < 1 s
