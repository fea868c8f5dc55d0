# Overspeed protection (issue 15): a 2→1 downshift at 14.5 m/s (synchronous motor speed
# 609 rad/s, below max_motor_speed = 680 rad/s, so the request is accepted) with the full
# 200 N·m demand held afterwards: in gear 1 the vehicle accelerates and the motor would pass
# 680 rad/s (and V_dc/Ke = 720 rad/s); the controller's overspeed limit cuts the torque back
# toward max_motor_speed − 5 rad/s (the motor peaks at 678.0 rad/s). Back in gear 2 after an
# upshift at 1.0 s, the request for gear 1 at 1.6 s is refused (its synchronous speed,
# 709.4 rad/s, exceeds the limit): an outcome the run reports, expected below.
# Force engagement model (PHYSICS.md §7).
name: downshift_overspeed_2_1
description: 2→1 downshift at 14.5 m/s under 200 N·m, then held at the motor speed limit
plant:
  parameters:
    engagement_model: 1
controller:
  parameters:
    t_D: 0.1
simulation:
  step: 1.0e-4
  stop_time: 2.0
  coupling: gauss-seidel
initial:
  gear: 2
  vehicle_speed: 14.5
driver:
  torque_demand: 200.0
  shifts:
    - {at: 0.1, gear: 1}
    - {at: 1.0, gear: 2}
    - {at: 1.6, gear: 1}
record:
  interval: 1.0e-4
expect:
  - {metric: duration, shift: 0, max: 0.8}
  - {shift: 2, outcome: refused}   # 2->1 at 1.6 s: synchronous speed above the limit
