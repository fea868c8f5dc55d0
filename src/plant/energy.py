"""Energy account of the plant (PHYSICS.md section 6, invariant 1).

Stored energy is a function of the state:

    kinetic  ½ Σ J ω²  (J2 at ω2, which in a closed transmission is i ω3)
    elastic  ½ Σ K φ²
    magnetic ½ L I²

The flows are quadratic forms of the augmented vector z = [x, u, s] (state, held inputs,
road-load slope; ``camt_flow_matrices`` in ``src/plant/native/plant_math.c``); integrated
exactly over each step they close the balance

    Δ(stored) + grade work = electrical input − Σ dissipation − road resistance work

to round-off. An error in the equations of motion (a sign, a damper used twice, Ke ≠ KT)
breaks it, because the flows are written from the physics, not from the matrices.
"""

from __future__ import annotations

import numpy as np

from .parameters import PlantParameters
from .state import (
    N_INPUTS,
    N_STATES,
    PHI1,
    PHI2,
    PHI3,
    PHI4,
    PHI5,
    W1,
    W2,
    W3,
    W4,
    W5,
    W6,
    W7,
    I,
)

N_AUGMENTED = N_STATES + N_INPUTS + 1  # z = [x, u, dT_resist/dt]
Z_U = N_STATES  # offset of u in z
Z_SLOPE = N_STATES + N_INPUTS  # index of the road-load slope in z

#: Flows in the order of the plant's energy vector. "electrical_input" and the two road
#: works are signed; every dissipation is ≥ 0 pointwise (invariant 3).
FLOWS = (
    "electrical_input",
    "resistive",
    "motor_bearing",
    "motor_shaft_damping",
    "half_shaft_damping",
    "tyre_damping",
    "transmission_loss",
    "cone_slip",
    "grade_work",
    "road_resistance_work",
)
DISSIPATIONS = FLOWS[1:8]


def stored_energy(p: PlantParameters, x) -> tuple[float, float, float]:
    """(kinetic, elastic, magnetic) energy [J] of state x."""
    kinetic = 0.5 * (
        p.J1 * x[W1] ** 2
        + p.J2 * x[W2] ** 2
        + p.Jeq * x[W3] ** 2
        + p.J4 * x[W4] ** 2
        + p.J5 * x[W5] ** 2
        + p.J6 * x[W6] ** 2
        + p.J7 * x[W7] ** 2
    )
    elastic = 0.5 * (
        p.K1 * x[PHI1] ** 2
        + p.K2 * x[PHI2] ** 2
        + p.K3 * x[PHI3] ** 2
        + p.K4 * x[PHI4] ** 2
        + p.K5 * x[PHI5] ** 2
    )
    magnetic = 0.5 * p.L * x[I] ** 2
    return kinetic, elastic, magnetic


class EnergyAccount:
    """Cumulative energies [J] since the plant's initial state.

    Attributes mirror FLOWS plus `lock` (ΔE_lock of every open → closed switch) and the
    stored energy now and at the start. `residual` is the balance error; `relative_residual`
    divides it by the largest energy moved so far.
    """

    __slots__ = ("flows", "initial_stored", "lock", "stored")

    def __init__(self, initial_stored: float) -> None:
        self.flows = np.zeros(len(FLOWS) + 1)  # the last entry: sum of the dissipations
        self.lock = 0.0
        self.initial_stored = initial_stored
        self.stored = initial_stored

    def copy(self) -> EnergyAccount:
        other = EnergyAccount(self.initial_stored)
        other.flows = self.flows.copy()
        other.lock = self.lock
        other.stored = self.stored
        return other

    def as_dict(self) -> dict[str, float]:
        out = {name: float(v) for name, v in zip(FLOWS, self.flows[: len(FLOWS)], strict=True)}
        out["lock"] = self.lock
        out["stored"] = self.stored
        out["stored_change"] = self.stored - self.initial_stored
        out["dissipated"] = self.dissipated
        out["residual"] = self.residual
        return out

    @property
    def electrical_input(self) -> float:
        return float(self.flows[0])

    @property
    def dissipated(self) -> float:
        """Every loss: resistive, bearing, dampers, transmission, cone slip and lock [J]."""
        return float(self.flows[-1]) + self.lock

    @property
    def grade_work(self) -> float:
        """Work done against gravity = potential energy gained [J]."""
        return float(self.flows[8])

    @property
    def road_work(self) -> float:
        """Work done against rolling resistance and drag [J]."""
        return float(self.flows[9])

    @property
    def residual(self) -> float:
        """Δstored + grade work − (input − dissipated − road work) [J]; 0 for exact physics."""
        return (self.stored - self.initial_stored + self.grade_work) - (
            self.electrical_input - self.dissipated - self.road_work
        )

    @property
    def relative_residual(self) -> float:
        scale = max(
            abs(self.electrical_input),
            self.dissipated,
            abs(self.road_work),
            abs(self.grade_work),
            abs(self.stored - self.initial_stored),
            1e-300,
        )
        return abs(self.residual) / scale
