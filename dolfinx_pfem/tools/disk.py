"""A free rigid disk (a rod in plane strain): a tool whose motion is a mutable state that an integrator advances."""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import numpy as np

from dolfinx_pfem.tools.base import GRAVITY, Tool


@dataclass
class RigidState:
    """State of a free rigid body at ``time``: centre (m), velocity (m/s), angle (rad), angular velocity (rad/s)."""

    time: float
    position: np.ndarray
    velocity: np.ndarray
    angle: float = 0.0
    angular_velocity: float = 0.0

    def copy(self) -> "RigidState":
        return copy.deepcopy(self)


class Disk(Tool):
    """Rigid disk (a rod in plane strain), free region OUTSIDE: ``d = |x − c(t)| − radius``.

    The motion is a mutable :class:`RigidState` (``state``) that a rigid-body integrator updates; evaluation at a
    time t other than ``state.time`` extrapolates it at constant velocity (``c(t) = c + v (t − t_s)``,
    ``θ(t) = θ + ω (t − t_s)``), which is what a step needs to evaluate the gap at ``t_{n+1}`` from the state at t_n.

    Mass and inertia (for the integrator) are ``mass`` / ``inertia`` if given, otherwise ``density·π r²·depth`` and
    ``m r²/2``. ``depth`` (m, default 1: per metre of depth) must match the depth the contact forces refer to.
    """

    def __init__(self, centre, radius: float, velocity=(0.0, 0.0), angular_velocity: float = 0.0, *,
                 density: float | None = None, mass: float | None = None, inertia: float | None = None,
                 depth: float = 1.0, time: float = 0.0, name: str = "disk", friction: float = 0.0):
        if radius <= 0:
            raise ValueError(f"radius must be > 0, got {radius}")
        self.radius, self.depth = float(radius), float(depth)
        if mass is None and density is not None:
            mass = float(density) * math.pi * self.radius ** 2 * self.depth
        self.mass = None if mass is None else float(mass)
        self.inertia = float(inertia) if inertia is not None else \
            (None if self.mass is None else 0.5 * self.mass * self.radius ** 2)
        self.state = RigidState(float(time), np.asarray(centre, dtype=float).reshape(2).copy(),
                                np.asarray(velocity, dtype=float).reshape(2).copy(), 0.0, float(angular_velocity))
        super().__init__(name, friction)
        self._origin = np.zeros(2)

    # pose from the state
    def centre(self, t: float) -> np.ndarray:
        s = self.state
        return s.position + s.velocity * (t - s.time)

    def centre_velocity(self, t: float) -> np.ndarray:
        return self.state.velocity.copy()

    def angle(self, t: float) -> float:
        s = self.state
        return s.angle + s.angular_velocity * (t - s.time)

    def angular_velocity(self, t: float) -> float:
        return self.state.angular_velocity

    def _local(self, X, t):
        rho = np.hypot(X[:, 0], X[:, 1])
        safe = np.where(rho > 0.0, rho, 1.0)
        n = np.where((rho > 0.0)[:, None], X / safe[:, None], np.array([0.0, 1.0]))
        return rho - self.radius, n

    # state management for an integrator
    def get_state(self) -> RigidState:
        """A copy of the state (to roll back a rejected step)."""
        return self.state.copy()

    def set_state(self, state: RigidState) -> None:
        self.state = state.copy()

    def advance(self, dt: float, force=(0.0, 0.0), torque: float = 0.0, gravity=(0.0, -GRAVITY)) -> None:
        """Symplectic (semi-implicit) Euler step under ``force`` (N, on the disk, for ``depth``), ``torque`` (N·m)
        and gravity (m/s²): velocities first, then positions with the new velocities."""
        if self.mass is None:
            raise ValueError(f"disk {self.name!r} has no mass: give density or mass")
        s = self.state
        s.velocity = s.velocity + dt * (np.asarray(force, dtype=float) / self.mass + np.asarray(gravity, dtype=float))
        s.angular_velocity = s.angular_velocity + dt * float(torque) / self.inertia
        s.position = s.position + dt * s.velocity
        s.angle = s.angle + dt * s.angular_velocity
        s.time = s.time + dt

    def kinetic_energy(self) -> float:
        """``m|v|²/2 + I ω²/2`` (J, for ``depth``)."""
        if self.mass is None:
            raise ValueError(f"disk {self.name!r} has no mass")
        s = self.state
        return 0.5 * self.mass * float(s.velocity @ s.velocity) + 0.5 * self.inertia * s.angular_velocity ** 2
