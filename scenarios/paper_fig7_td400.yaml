# Paper Figure 7: up-shifts 1→2→3→4 then down-shifts 4→3→2→1 at 200 N·m demand, every
# stage duration t_D = 400 ms. Each shift takes ~1.3 s (3 × 0.4 s of profiles plus
# disengagement and engagement), so the shifts are spaced 1.5 s apart.
name: paper_fig7_td400
description: Figure 7 of the paper — up- and down-shifts at 200 N·m, t_D = 400 ms
controller:
  parameters:
    t_D: 0.4
simulation:
  step: 1.0e-4
  stop_time: 9.2
  coupling: gauss-seidel
initial:
  gear: 1
  vehicle_speed: 4.0      # m/s
driver:
  torque_demand: 200.0    # N·m at the motor
  shifts:
    - {at: 0.2, gear: 2}
    - {at: 1.7, gear: 3}
    - {at: 3.2, gear: 4}
    - {at: 4.7, gear: 3}
    - {at: 6.2, gear: 2}
    - {at: 7.7, gear: 1}
record:
  interval: 1.0e-4
expect:
  - {metric: duration, max: 1.45}  # every shift ends before the next request (1.5 s apart)
  - {metric: peak_jerk, shift: 0, min: 15.0, max: 60.0}   # PHYSICS.md §6 invariant 13
