# Issue 15's case with the force engagement model (PHYSICS.md §7): the 1→2 upshift at
# t_D = 20 ms, 200 N·m, from 4 m/s. The sleeve leaves the teeth under load once the
# controller's estimate of the dog torque is below 50 N·m (the default is 5 N·m; the kinematic
# model waits for |λ| < 5 N·m: 0.441 s); the pull-out itself needs |λ| < F r/(μ_dog + tan β)
# ≈ 148 N·m. With the default anti-jerk the shift takes 0.145 s (monolithic run).
name: upshift_1_2_td20_force
description: 1→2 upshift at 200 N·m, t_D = 20 ms, from 4 m/s, force engagement model
plant:
  parameters:
    engagement_model: 1
controller:
  parameters:
    t_D: 0.02
    disengage_torque: 50.0
simulation:
  step: 1.0e-4
  stop_time: 0.9
  coupling: gauss-seidel
initial:
  gear: 1
  vehicle_speed: 4.0
driver:
  torque_demand: 200.0
  shifts:
    - {at: 0.2, gear: 2}
record:
  interval: 1.0e-4
expect:
  - {metric: duration, shift: 0, max: 0.25}
