"""The short base scenario the sweep tests run their points on (imported by the tests of
this folder, as tests/controller/_controller_plants.py is by its own)."""

#: a short single-shift scenario: 1→2 at 0.05 s with 50 ms stages, 6000 steps
TINY_BASE = """\
name: tiny
controller: {parameters: {t_D: 0.05}}
simulation: {step: 1.0e-4, stop_time: 0.6}
initial: {gear: 1, vehicle_speed: 10.0}
driver: {torque_demand: 200.0, shifts: [{at: 0.05, gear: 2}]}
"""
