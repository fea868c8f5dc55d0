# Paper Figure 6: up-shifts 1→2→3→4 then down-shifts 4→3→2→1 at 200 N·m demand, every
# stage duration t_D = 20 ms. The shifts are spaced 0.7 s apart (each takes < 0.45 s: after a
# 20 ms release the driveline rings and the sleeve leaves the dog teeth only at a zero
# crossing of the hub torque, up to ~0.33 s in gear 1) to keep the run short for CI.
name: paper_fig6_td20
description: Figure 6 of the paper — up- and down-shifts at 200 N·m, t_D = 20 ms
controller:
  parameters:
    t_D: 0.02
simulation:
  step: 1.0e-4
  stop_time: 4.4
  coupling: gauss-seidel
initial:
  gear: 1
  vehicle_speed: 4.0      # m/s
driver:
  torque_demand: 200.0    # N·m at the motor
  shifts:
    - {at: 0.2, gear: 2}
    - {at: 0.9, gear: 3}
    - {at: 1.6, gear: 4}
    - {at: 2.3, gear: 3}
    - {at: 3.0, gear: 2}
    - {at: 3.7, gear: 1}
record:
  interval: 1.0e-4
expect:
  - {metric: duration, max: 0.6}   # every shift ends before the next request (0.7 s apart)
