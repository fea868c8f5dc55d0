# Tooth-on-tooth (PHYSICS.md §7, issue 15): the 1→2 upshift of upshift_1_2 with the force
# engagement model, the engagement teeth of gear 2 set so that the sleeve meets them on the
# flat tips. δ_2 drifts by the same amount whatever its start until the sleeve reaches the
# tips (its rate is ω2 − i_2 ω3 and nothing acts on the teeth before), so the start angle
# is the flat-tip centre π/36 minus that drift: 0.0460005 rad (the drift, 0.0412659 rad, measured
# in this scenario with dog_angle_initial = 0 and the default controller just before the
# sleeve reaches the tips: the drift depends on the controller's policies, so it is
# re-measured when they change). The flat tips are 2° wide (worn teeth; 0.8° new): on the
# new tips the residual slip of ~2 rad/s alone slides them apart within ~7 ms, before any
# controller could tell a block. The sleeve is blocked at
# the tips (engagement_state 1) until the controller, seeing the sleeve stand still although synchronized for 10 ms, turns
# the motor side off the flat tips with a 10 N·m pulse of 10 ms (issue 15 item 2); the
# chamfer then indexes gear 2 into the entry window and it engages.
name: tooth_on_tooth_1_2
description: 1→2 upshift at 200 N·m, t_D = 0.2 s, force engagement model, blocked tooth-on-tooth
plant:
  parameters:
    engagement_model: 1
    dog_angle_initial: 0.046000537743668066
    flat_tip_width: 0.03490658503988659  # 2°: worn tips, see above
controller:
  parameters:
    t_D: 0.2
    block_detect_time: 0.01   # stage 4 frees a blocked engagement with a torque pulse
simulation:
  step: 1.0e-4
  stop_time: 1.2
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
