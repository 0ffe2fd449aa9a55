"""The tool protocol: :class:`Tool`, the base every rigid tool derives from, and the point helpers it uses.

A subclass gives the signed distance and its unit gradient in the tool's reference pose (``_local``); the base
class moves the query points into that pose with the tool's :class:`~.motion.Motion` and derives the normal in
the world, the surface velocity, the rigid increment over a step, the linearised gap and the force resultants
(conventions: the package docstring, :mod:`dolfinx_pfem.tools`).
"""

from __future__ import annotations

import math

import numpy as np

from dolfinx_pfem.tools.motion import Motion

#: standard gravity (m/s²), acting along −y
GRAVITY = 9.81


def _points(points) -> np.ndarray:
    """``(N, 2)`` float view of the points (``(N, 3)`` loses its third column; ``(2,)`` becomes ``(1, 2)``)."""
    p = np.asarray(points, dtype=float)
    if p.ndim == 1:
        p = p[None, :]
    if p.ndim != 2 or p.shape[1] not in (2, 3):
        raise ValueError(f"points must have shape (N, 2) or (N, 3), got {p.shape}")
    return p[:, :2]


def _rotation(theta: float) -> np.ndarray:
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s], [s, c]])


def _cross(omega: float, r: np.ndarray) -> np.ndarray:
    """``ω e_z × r`` for ``(N, 2)`` vectors r."""
    return omega * np.stack([-r[:, 1], r[:, 0]], axis=1)


class Tool:
    """Base of every rigid tool (the protocol :class:`ToolSet` and the contact forms rely on).

    Subclasses implement ``_local(X, t) -> (d, n)``: signed distance and unit gradient at points ``X`` given in the
    tool's reference pose (the coordinates the geometry was built in). The base class applies the motion
    (:meth:`centre`, :meth:`angle`, :meth:`centre_velocity`, :meth:`angular_velocity`) and provides everything else.

    Attributes: ``name`` (str, used in outputs), ``friction`` (Coulomb μ of the material on this tool, ≥ 0).
    """

    def __init__(self, name: str = "tool", friction: float = 0.0, motion: Motion | None = None):
        if friction < 0:
            raise ValueError(f"friction must be ≥ 0, got {friction}")
        self.name, self.friction = str(name), float(friction)
        self.motion = motion if motion is not None else Motion()
        self._origin = self.motion.origin  # the point of the reference geometry that sits at centre(t)

    # ---- pose ---------------------------------------------------------------------------------------------------
    def centre(self, t: float) -> np.ndarray:
        """Centre of rotation at t, ``(2,)`` m."""
        return self.motion.centre(t)

    def centre_velocity(self, t: float) -> np.ndarray:
        """Velocity of the centre at t, ``(2,)`` m/s."""
        return self.motion.velocity(t)

    def angle(self, t: float) -> float:
        """Rotation angle at t from the reference pose, rad, counter-clockwise positive."""
        return self.motion.angle(t)

    def angular_velocity(self, t: float) -> float:
        """Angular velocity ω at t, rad/s, counter-clockwise positive."""
        return self.motion.angular_velocity(t)

    def reference_point(self, t: float) -> np.ndarray:
        """Point about which :meth:`resultant` takes torques: the centre of rotation at t."""
        return self.centre(t)

    # ---- geometry -----------------------------------------------------------------------------------------------
    def _local(self, X: np.ndarray, t: float):  # pragma: no cover - abstract
        raise NotImplementedError

    def _to_reference(self, x: np.ndarray, t: float):
        c, theta = self.centre(t), self.angle(t)
        if theta == 0.0:
            return x - c + self._origin, c, theta
        return (x - c) @ _rotation(theta) + self._origin, c, theta  # row-vector form of R(−θ)(x − c)

    def _geometry(self, x: np.ndarray, t: float):
        X, c, theta = self._to_reference(x, t)
        d, n = self._local(X, t)
        if theta != 0.0:
            n = n @ _rotation(theta).T
        return d, n, c

    def distance(self, points, t: float = 0.0) -> np.ndarray:
        """Signed distance ``(N,)`` m: > 0 in the free region, < 0 inside the tool, +inf if the tool is absent."""
        x = _points(points)
        return self._local(self._to_reference(x, t)[0], t)[0]

    def normal(self, points, t: float = 0.0) -> np.ndarray:
        """Unit gradient of the distance ``(N, 2)``, pointing into the free region."""
        return self._geometry(_points(points), t)[1]

    def evaluate(self, points, t: float = 0.0):
        """``(distance (N,), normal (N, 2), velocity (N, 2))`` in one pass."""
        x = _points(points)
        d, n, c = self._geometry(x, t)
        finite = np.isfinite(d)
        xs = np.where(finite[:, None], x - np.where(finite, d, 0.0)[:, None] * n, x)
        return d, n, self.centre_velocity(t)[None, :] + _cross(self.angular_velocity(t), xs - c)

    def velocity(self, points, t: float = 0.0) -> np.ndarray:
        """Velocity ``(N, 2)`` m/s of the tool surface point nearest to each query: ``v_c + ω × (x_s − c)``."""
        return self.evaluate(points, t)[2]

    def body_velocity(self, points, t: float = 0.0) -> np.ndarray:
        """The rigid velocity field ``v_c + ω × (x − c)`` at the query points themselves, ``(N, 2)`` m/s."""
        x = _points(points)
        return self.centre_velocity(t)[None, :] + _cross(self.angular_velocity(t), x - self.centre(t))

    def linearised_gap(self, points, displacement_increment, t: float = 0.0) -> np.ndarray:
        """The contact's linearised gap ``g = d(x, t) + ∇d(x, t)·Δu`` ``(N,)`` of points at ``x`` moving by ``Δu``
        ``(N, 2)``."""
        x = _points(points)
        d, n, _ = self._geometry(x, t)
        return d + np.einsum("ij,ij->i", n, _points(displacement_increment))

    def rigid_increment(self, points, t0: float, t1: float) -> np.ndarray:
        """Displacement ``(N, 2)`` from t0 to t1 of the tool's material points that sit at ``points`` at t0.

        Exact for the rigid motion: ``c(t1) + R(θ1 − θ0)(x − c(t0)) − x``; equals ``v Δt`` to first order.
        """
        x = _points(points)
        c0, c1 = self.centre(t0), self.centre(t1)
        rel = (x - c0) @ _rotation(self.angle(t1) - self.angle(t0)).T
        return c1 + rel - x

    def resultant(self, points, forces, t: float = 0.0):
        """Total force ``(2,)`` N and torque (N·m, counter-clockwise) about :meth:`reference_point` of forces
        ``(N, 2)`` applied at ``points`` (the forces the material exerts on the tool)."""
        x, f = _points(points), _points(forces)
        r = x - self.reference_point(t)
        return f.sum(axis=0), float(np.sum(r[:, 0] * f[:, 1] - r[:, 1] * f[:, 0]))

    def is_present(self, t: float) -> bool:
        """Whether the tool exists at t (only the gate ever says no)."""
        return True

    def __repr__(self):
        return f"{type(self).__name__}(name={self.name!r}, friction={self.friction})"
