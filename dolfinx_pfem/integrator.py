"""The time integrators of the momentum balance: velocity and acceleration from a step's displacement increment.

The step's unknown is the displacement increment Δu; its inertia term is ρ [m₁ (Δu − Δt v_n) − m₂ a_n]
(`forms.mixed_up`), with (m₁, m₂) from `Integrator.inertia_coefficients`, and `Integrator.update` gives
(v_{n+1}, a_{n+1}) once the step is accepted (tests/test_schemes.py). SI units throughout.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Integrator:
    """Time integrator of the momentum balance, with displacement increment Δu as the unknown.

    backward_euler: v_{n+1} = Δu/Δt, a_{n+1} = (v_{n+1} − v_n)/Δt; first order, strongly dissipative.
    newmark: Newmark with Bossak's modification (Wood, Bossak & Zienkiewicz 1980), α_B ∈ [−1/3, 0],
    β = (1 − α_B)²/4, γ = 1/2 − α_B; the inertia is evaluated at (1 − α_B) a_{n+1} + α_B a_n.
    α_B = 0 is the trapezoidal rule (second order, no numerical damping); α_B < 0 damps high frequencies.
    The run starts with a_0 = 0. Measured: a cohesionless fill released stress-free does not settle under
    Newmark (its ringing is not damped and keeps free-surface cells at the cone's apex); backward Euler does.

    Attributes:
        kind: ``"backward_euler"`` or ``"newmark"``.
        bossak_alpha: α_B (newmark only).
    """

    kind: str = "backward_euler"
    bossak_alpha: float = 0.0

    def __post_init__(self):
        if self.kind not in ("backward_euler", "newmark"):
            raise ValueError(f"integrator must be 'backward_euler' or 'newmark', got {self.kind!r}")
        if not -1.0 / 3.0 <= self.bossak_alpha <= 0.0:
            raise ValueError(f"bossak_alpha must be in [-1/3, 0], got {self.bossak_alpha}")

    @property
    def beta(self) -> float:
        return 0.25 * (1.0 - self.bossak_alpha) ** 2

    @property
    def gamma(self) -> float:
        return 0.5 - self.bossak_alpha

    def inertia_coefficients(self, dt: float) -> tuple[float, float]:
        """(m₁, m₂) of the inertia term ρ [m₁ (Δu − Δt v_n) − m₂ a_n]: 1/s² and dimensionless."""
        if self.kind == "backward_euler":
            return 1.0 / dt**2, 0.0
        alpha, beta = self.bossak_alpha, self.beta
        return (1.0 - alpha) / (beta * dt**2), (1.0 - alpha) * (0.5 - beta) / beta - alpha

    def update(self, increment: np.ndarray, velocity: np.ndarray, acceleration: np.ndarray,
               dt: float) -> tuple[np.ndarray, np.ndarray]:
        """New (velocity, acceleration) from the step's displacement increment and the old ones (SI units)."""
        if self.kind == "backward_euler":
            velocity_new = increment / dt
            return velocity_new, (velocity_new - velocity) / dt
        beta, gamma = self.beta, self.gamma
        acceleration_new = (increment - dt * velocity - dt**2 * (0.5 - beta) * acceleration) / (beta * dt**2)
        return velocity + dt * ((1.0 - gamma) * acceleration + gamma * acceleration_new), acceleration_new
