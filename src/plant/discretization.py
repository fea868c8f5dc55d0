"""Exact discretization of one transmission mode over a (sub)step.

Within a mode the plant is linear, dx/dt = A x + B u (see :func:`plant.driveline.linear_model`).
The motor voltage, cone torque and grade torque are held over the step (the voltage *is*
held by the co-simulation; the others are constant between events), and the rolling + drag
torque follows a first-order hold T_res(τ) = T_res(0) + s·τ with the slope s = dT_res/dt at
the start of the step. With the augmented vector z = [x, u, s] and

    dz/dτ = F z,   F = [[A, B, 0], [0, 0, e_res]], (e_res feeds s into T_res)

the step is z(τ) = expm(F τ) z(0): exact for the linear part, second order in h only through
the road load's curvature. Energy flows zᵀQ_k z are integrated exactly with Van Loan's
block-exponential, W_k(τ) = ∫₀^τ Φᵀ Q_k Φ dσ = Φ(τ)ᵀ·[expm([[−Fᵀ, Q_k],[0, F]] τ)]₁₂.

Matrices for the communication step h are cached per mode; event sub-steps are computed on
demand (a few per shift).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy.linalg import expm

from . import driveline, energy
from .energy import N_AUGMENTED, Z_SLOPE, Z_U
from .parameters import PlantParameters
from .state import N_STATES, U_TRES


class Mode(NamedTuple):
    """A transmission mode: closed in `gear`, or open with the cone acting toward `gear`.

    gear 0 (open only) means neutral with no target: the cone torque input is then zero.
    """

    closed: bool
    gear: int


class ModeModel:
    """Continuous model of one mode: F (augmented dynamics) and the flow matrices Q_k."""

    def __init__(self, p: PlantParameters, mode: Mode) -> None:
        self.mode = mode
        self.ratio = p.total_ratio(mode.gear) if mode.gear else 0.0
        A, B = driveline.linear_model(p, mode.closed, self.ratio)
        F = np.zeros((N_AUGMENTED, N_AUGMENTED))
        F[:N_STATES, :N_STATES] = A
        F[:N_STATES, Z_U:Z_SLOPE] = B
        F[Z_U + U_TRES, Z_SLOPE] = 1.0
        self.F = F
        self.F_state = np.ascontiguousarray(F[:N_STATES])  # dx/dt = F_state @ z
        Q = energy.flow_matrices(p, self.ratio)
        # one more flow: the sum of the dissipations, so that a step needs no reduction
        total = Q[[energy.FLOWS.index(k) for k in energy.DISSIPATIONS]].sum(axis=0)
        self.Q = np.concatenate([Q, total[None]])

    def transition(self, tau: float) -> np.ndarray:
        """Φ(τ) = expm(F τ) (n × n)."""
        return expm(self.F * tau)

    def step_matrices(self, tau: float) -> StepMatrices:
        """Φ(τ) and the flow integrals W_k(τ), stacked for one matrix product per step."""
        n = N_AUGMENTED
        k = self.Q.shape[0]
        blocks = np.zeros((k, 2 * n, 2 * n))
        blocks[:, :n, :n] = -self.F.T
        blocks[:, :n, n:] = self.Q
        blocks[:, n:, n:] = self.F
        E = expm(blocks * tau)
        phi = E[0, n:, n:]
        W = np.einsum("ji,kjl->kil", phi, E[:, :n, n:])
        W = 0.5 * (W + W.transpose(0, 2, 1))  # symmetric by construction; remove round-off
        return StepMatrices(tau, phi, W.reshape(k * n, n))


class StepMatrices:
    """Φ(τ) and the flow integrals W_k(τ) of one mode and one (sub)step length τ.

    Φ and the stacked W_k share one matrix, so a step costs one matrix–vector product for
    the state and every flow's linear factor, and one more for the flows.
    """

    __slots__ = ("_n", "combined", "phi", "tau")

    def __init__(self, tau: float, phi: np.ndarray, W: np.ndarray) -> None:
        self.tau = tau
        self.phi = phi
        self._n = phi.shape[0]
        self.combined = np.ascontiguousarray(np.vstack([phi, W]))

    def advance(self, z: np.ndarray) -> np.ndarray:
        """z(τ) from z(0)."""
        return self.phi @ z

    def advance_with_flows(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(z(τ), ∫₀^τ zᵀQ_k z dσ for every flow k [J])."""
        n = self._n
        out = self.combined @ z
        return out[:n], out[n:].reshape(-1, n) @ z

    def flows(self, z: np.ndarray) -> np.ndarray:
        """∫₀^τ zᵀQ_k z dσ for every flow k [J], then their sum of dissipations."""
        return self.advance_with_flows(z)[1]


class Discretizer:
    """Mode models and step matrices of one parameter set, cached."""

    def __init__(self, p: PlantParameters) -> None:
        self.p = p
        self._models: dict[Mode, ModeModel] = {}
        self._steps: dict[tuple[Mode, float], StepMatrices] = {}

    def model(self, mode: Mode) -> ModeModel:
        m = self._models.get(mode)
        if m is None:
            m = self._models[mode] = ModeModel(self.p, mode)
        return m

    def step(self, mode: Mode, h: float) -> StepMatrices:
        """Cached matrices for the communication step h."""
        key = (mode, h)
        s = self._steps.get(key)
        if s is None:
            if len(self._steps) > 64:  # a master that varies h: keep the cache bounded
                self._steps.clear()
            s = self._steps[key] = self.model(mode).step_matrices(h)
        return s


def row_of(p: PlantParameters, function) -> np.ndarray:
    """The z-space row r with r·z = function(x) for a function linear in the state x."""
    r = np.zeros(N_AUGMENTED)
    for j in range(N_STATES):
        e = np.zeros(N_STATES)
        e[j] = 1.0
        r[j] = function(e)
    return r
