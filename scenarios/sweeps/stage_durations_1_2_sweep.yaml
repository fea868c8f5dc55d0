# The paper's open question — "a balanced shift algorithm" — as a design sweep: the three
# stage durations of the 1→2 upshift at 200 N·m (scenarios/upshift_1_2.yaml), a Latin-hypercube
# sample of 48 points. Shorter stages shorten the shift and raise the jerk; the Pareto front
# shows the trade-off. ~1 min on 2 cores: camt sweep scenarios/sweeps/stage_durations_1_2_sweep.yaml
name: stage_durations_1_2
description: 1→2 upshift at 200 N·m from 10 m/s; t_release, t_speed, t_reinstate varied
base: ../upshift_1_2.yaml          # relative to this file; its `expect` is not used
sample: {method: lhs, n: 48, seed: 2015}
parameters:
  controller.t_release: {range: [0.02, 0.3]}     # [s]
  controller.t_speed: {range: [0.05, 0.3]}       # [s]
  controller.t_reinstate: {range: [0.02, 0.3]}   # [s]
metrics: [duration, peak_jerk, peak_jerk_lp10, torque_hole_impulse, stage_speed_sync]
constraints:
  - {metric: peak_jerk_lp10, max: 80.0}          # shift impact, 10 Hz low-passed jerk [m/s³]
pareto: {x: duration, y: peak_jerk}
timeout: 120.0                                   # [s] per point
