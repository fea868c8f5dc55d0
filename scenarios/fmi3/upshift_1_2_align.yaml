# scenarios/upshift_1_2.yaml with the FMI 3.0 FMUs (make fmus) and the communication points
# also at the plant's events (issue 17): the plant returns early from a step at each event it
# locates inside it (unmesh, neutral, lock, mesh, dog release/grab), the master adds the point.
# In a folder of its own: the monolithic backend and the FMI 2 scenarios' tests do not run it.
name: upshift_1_2_align
description: 1→2 upshift at 200 N·m demand, t_D = 0.2 s, FMI 3 FMUs, events aligned
plant:
  fmu: ../../fmus/build/CamtPlant-fmi3.fmu
  parameters:
    engagement_model: 0   # the kinematic engagement: the README's align figures were measured on it
controller:
  fmu: ../../fmus/build/ShiftController-fmi3.fmu
  parameters:
    t_D: 0.2
simulation:
  step: 1.0e-4
  stop_time: 1.5
  coupling: gauss-seidel
  events: align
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
