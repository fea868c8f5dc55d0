"""Layout of the plant's continuous state vector (PHYSICS.md section 1).

Twist states (relative angles) replace absolute angles, so that a ratio change never moves
a spring's preload:

    φ1 = θ2−θ1,  φ2 = θ4−θ3,  φ3 = θ5−θ4,  φ4 = θ6−θ3,  φ5 = θ7−θ6

The same 14-element layout serves both transmission modes; in a closed transmission ω2 is
slaved to i·ω3 (its derivative row is i times that of ω3), so no state is remapped when the
mode changes.
"""

I = 0  # motor current [A]
W1 = 1  # motor rotor speed ω1 [rad/s]
W2 = 2  # synchronizer-side speed ω2 [rad/s]
W3 = 3  # transmission output speed at the differential ω3 [rad/s]
W4 = 4  # left hub ω4 [rad/s]
W5 = 5  # left half of the vehicle inertia ω5 [rad/s]
W6 = 6  # right hub ω6 [rad/s]
W7 = 7  # right half of the vehicle inertia ω7 [rad/s]
PHI1 = 8  # motor shaft twist θ2−θ1 [rad]
PHI2 = 9  # left half-shaft twist θ4−θ3 [rad]
PHI3 = 10  # left tyre twist θ5−θ4 [rad]
PHI4 = 11  # right half-shaft twist θ6−θ3 [rad]
PHI5 = 12  # right tyre twist θ7−θ6 [rad]
THETA_V = 13  # mean vehicle-inertia angle (θ5+θ7)/2 [rad]; vehicle position = r_t·θ_V

N_STATES = 14

NAMES = (
    "I", "w1", "w2", "w3", "w4", "w5", "w6", "w7",
    "phi1", "phi2", "phi3", "phi4", "phi5", "theta_v",
)  # fmt: skip

# Inputs of the linear model of one mode, held over a (sub)step:
U_V = 0  # motor voltage V [V]
U_TSYN = 1  # cone torque T_SYN [N·m] (open transmission only)
U_TGRADE = 2  # grade part of the road torque, r_t·M·g·sin φ [N·m]
U_TRES = 3  # rolling + drag part of the road torque [N·m], first-order hold
N_INPUTS = 4
