"""Rigid tools as signed distance functions with prescribed (or integrated) rigid motion.

One job: tell, for any set of points and a time, how far each point is from a rigid tool, in which
direction the free region lies, and how fast the tool's surface moves there — vectorised numpy, no
DOLFINx, no Python loop over points (loops over a handful of tools or lifters only).

Conventions (every tool, every method)
--------------------------------------
* Coordinates ``(x, y)`` in plane strain, ``(r, z)`` in axisymmetry; gravity along −y. SI units: m, s, rad, N.
  Points are ``(N, 2)`` arrays; ``(N, 3)`` arrays (``mesh.geometry.x``) are accepted and the third column ignored,
  and a single point ``(2,)`` is treated as ``(1, 2)``.
* ``distance(points, t)`` is the SIGNED distance to the tool's surface: POSITIVE in the free region (where
  material may be), zero on the surface, NEGATIVE inside the tool (penetration). A tool that is absent at ``t``
  (the outlet gate once open) returns ``+inf``.
* ``normal(points, t)`` is the unit gradient ``∇d`` of that distance: it points INTO THE FREE REGION, away from
  the tool. On a medial axis (equidistant from two surface pieces) one of the pieces is chosen.
* ``velocity(points, t)`` is the rigid-body velocity of the tool's surface point NEAREST to each query,
  ``x_s = x − d ∇d``: ``v = v_c + ω × (x_s − c)``, with ``ω × r = ω (−r_y, r_x)`` (ω about +z, counter-clockwise
  positive, right-handed with x and y). :meth:`Tool.body_velocity` gives the same rigid field at the query points
  themselves; the two agree on the surface and differ by ``ω × d n`` off it.
* The geometry a tool is built with is its pose at ``θ = 0`` and zero displacement (for the histories here: at
  t = 0). At time t the tool is rotated by ``θ(t)`` about its moving centre ``c(t)``.
* Distances are exact signed distances (``|∇d| = 1``) in the free region for every tool here; inside a tool
  (negative values) they are exact for convex pieces and a close, continuous estimate elsewhere.
* Forces passed to :meth:`Tool.resultant` / :meth:`ToolSet.resultants` are the forces the MATERIAL EXERTS ON THE
  TOOL; torques are about the tool's :meth:`Tool.reference_point`, counter-clockwise positive.

Contact (DESIGN §5)
-------------------
The linearised gap of a boundary node is ``g = d(x_n, t_{n+1}) + ∇d(x_n, t_{n+1})·Δu``
(:meth:`Tool.linearised_gap`): evaluate ``d``, ``n`` and ``v`` at the node positions of the step's start with
the tool at the END of the step, interpolate them into nodal (P1) functions on the boundary, and build the Nitsche
terms from them. The tool's displacement over the step at a node is :meth:`Tool.rigid_increment` (exact for the
rigid motion; ``≈ v Δt``); the tangential slip is the material increment minus that one.

Tools
-----
:class:`Plane` (half-space), :class:`CylinderWall` (``r < R``), :class:`Polygon` (solid obstacle with rounded
convex corners), :class:`OutletFloor` + :class:`Gate` = :class:`SiloBottom` (flat floor with a rounded outlet lip
and a gate that opens at a given time), :class:`Drum` (shell with semicircular lifters, rotating), :class:`Disk`
(free rigid rod with mutable state). :class:`ToolSet` (alias :data:`Union`) evaluates several and returns the
closest per point. :func:`silo_tools` and :func:`mill_tools` build the scenes' sets.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

__all__ = ["GRAVITY", "Ramp", "Motion", "Tool", "Plane", "CylinderWall", "Polygon", "OutletFloor", "Gate",
           "SiloBottom", "Drum", "RigidState", "Disk", "ToolSet", "Union", "critical_speed", "silo_tools",
           "mill_tools"]

#: standard gravity (m/s²), acting along −y
GRAVITY = 9.81

_TINY = 1e-300  # guards divisions by a zero length (points exactly at a centre or on a sharp surface)


# --------------------------------------------------------------------------------------------------------------------
# small helpers
# --------------------------------------------------------------------------------------------------------------------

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


def _box_sdf(q1: np.ndarray, q2: np.ndarray):
    """Signed distance to the quadrant ``{q1 ≤ 0, q2 ≤ 0}`` and its gradient with respect to ``(q1, q2)``."""
    p1, p2 = np.maximum(q1, 0.0), np.maximum(q2, 0.0)
    rho = np.hypot(p1, p2)
    outside = rho > 0.0
    d = rho + np.minimum(np.maximum(q1, q2), 0.0)
    safe = np.where(outside, rho, 1.0)
    first = q1 >= q2  # inside: the nearer of the two sides
    g1 = np.where(outside, p1 / safe, np.where(first, 1.0, 0.0))
    g2 = np.where(outside, p2 / safe, np.where(first, 0.0, 1.0))
    return d, g1, g2


# --------------------------------------------------------------------------------------------------------------------
# time histories and rigid motion
# --------------------------------------------------------------------------------------------------------------------

class Ramp:
    """A rate ramping from 0 (before ``start``) to ``final`` over ``ramp_time``, constant afterwards.

    ``shape="linear"``: ``f(t) = final·τ/T``; ``shape="smooth"``: ``f(t) = final·(1 − cos πτ/T)/2`` (zero
    acceleration at both ends), ``τ = t − start``. :meth:`integral` is the closed-form ``∫_0^t f``, so a
    :class:`Ramp` given as an angular velocity also gives the angle exactly. ``final`` may be a scalar (ω in rad/s)
    or a vector (a translation velocity in m/s). ``ramp_time = 0`` is a step at ``start``.
    """

    def __init__(self, final, ramp_time: float, shape: str = "linear", start: float = 0.0):
        if ramp_time < 0:
            raise ValueError(f"ramp_time must be ≥ 0, got {ramp_time}")
        if shape not in ("linear", "smooth"):
            raise ValueError(f"shape must be 'linear' or 'smooth', got {shape!r}")
        self.final = np.asarray(final, dtype=float) if np.ndim(final) else float(final)
        self.ramp_time, self.shape, self.start = float(ramp_time), shape, float(start)

    def _fraction(self, tau: float) -> tuple[float, float]:
        """(rate fraction, integral / final) at ``tau = t − start``."""
        T = self.ramp_time
        if tau <= 0.0:
            return 0.0, 0.0
        if tau >= T:
            return 1.0, tau - 0.5 * T
        if self.shape == "linear":
            return tau / T, 0.5 * tau * tau / T
        a = math.pi * tau / T
        return 0.5 * (1.0 - math.cos(a)), 0.5 * (tau - T / math.pi * math.sin(a))

    def __call__(self, t: float):
        return self.final * self._fraction(float(t) - self.start)[0]

    def integral(self, t: float):
        """``∫_0^t f(s) ds`` (the angle for an angular-velocity ramp, the displacement for a velocity ramp)."""
        return self.final * self._fraction(float(t) - self.start)[1]

    def __repr__(self):
        return f"Ramp(final={self.final!r}, ramp_time={self.ramp_time}, shape={self.shape!r}, start={self.start})"


class _History:
    """A rate and its integral from t = 0, from a constant, a callable, a :class:`Ramp`, or a given integral."""

    def __init__(self, rate=None, integral: Callable | None = None, size: int = 1):
        self.size = size
        zero = 0.0 if size == 1 else np.zeros(size)
        if rate is None and integral is None:
            self.rate_fn, self.integral_fn, self.is_zero = (lambda t: zero), (lambda t: zero), True
            return
        self.is_zero = False
        if rate is not None and not callable(rate):
            c = float(rate) if size == 1 else np.asarray(rate, dtype=float).reshape(size)
            self.is_zero = integral is None and not np.any(c)
            self.rate_fn = lambda t: c
            self.integral_fn = integral or (lambda t: c * float(t))
            return
        if rate is None:  # integral given, rate by central differences
            def rate_fn(t):
                h = 1e-6 * max(1.0, abs(float(t)))
                return (np.asarray(integral(t + h)) - np.asarray(integral(t - h))) / (2 * h) if size > 1 else \
                    (float(integral(t + h)) - float(integral(t - h))) / (2 * h)
            self.rate_fn, self.integral_fn = rate_fn, integral
            return
        self.rate_fn = rate
        if integral is not None:
            self.integral_fn = integral
        elif hasattr(rate, "integral"):
            self.integral_fn = rate.integral
        else:
            self.integral_fn = self._quadrature(rate, size)

    @staticmethod
    def _quadrature(rate: Callable, size: int) -> Callable:
        from scipy.integrate import quad

        def integral_fn(t):
            t = float(t)
            if size == 1:
                return quad(lambda s: float(rate(s)), 0.0, t, limit=200, epsabs=1e-13, epsrel=1e-12)[0]
            return np.array([quad(lambda s, i=i: float(np.asarray(rate(s))[i]), 0.0, t, limit=200,
                                  epsabs=1e-13, epsrel=1e-12)[0] for i in range(size)])
        return integral_fn

    def rate(self, t: float):
        return self.rate_fn(t) if self.size == 1 else np.asarray(self.rate_fn(t), dtype=float).reshape(self.size)

    def integral(self, t: float):
        return float(self.integral_fn(t)) if self.size == 1 else \
            np.asarray(self.integral_fn(t), dtype=float).reshape(self.size)


class Motion:
    """Prescribed rigid motion: centre ``c(t) = centre + s(t)`` and rotation ``θ(t)`` about ``c(t)``.

    ``velocity`` (m/s) and ``angular_velocity`` (rad/s, counter-clockwise positive) are each ``None`` (at rest), a
    constant, a callable of t, or a :class:`Ramp`. The displacement ``s(t)`` and the angle ``θ(t)`` are their
    integrals from t = 0 (closed form for constants and ramps, adaptive quadrature for plain callables), unless given
    directly as ``displacement`` / ``angle`` callables (then a missing rate is their numerical derivative). The tool
    geometry is given at ``s = 0, θ = 0``.
    """

    def __init__(self, centre=(0.0, 0.0), velocity=None, angular_velocity=None, *,
                 displacement: Callable | None = None, angle: Callable | None = None):
        self.origin = np.asarray(centre, dtype=float).reshape(2)
        self._v = _History(velocity, displacement, size=2)
        self._w = _History(angular_velocity, angle, size=1)

    @property
    def rotates(self) -> bool:
        return not self._w.is_zero

    @property
    def translates(self) -> bool:
        return not self._v.is_zero

    def centre(self, t: float) -> np.ndarray:
        return self.origin + self._v.integral(t)

    def velocity(self, t: float) -> np.ndarray:
        return self._v.rate(t)

    def angle(self, t: float) -> float:
        return self._w.integral(t)

    def angular_velocity(self, t: float) -> float:
        return float(self._w.rate(t))


# --------------------------------------------------------------------------------------------------------------------
# the tool protocol
# --------------------------------------------------------------------------------------------------------------------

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

    def closest_point(self, points, t: float = 0.0) -> np.ndarray:
        """Nearest surface point ``x − d ∇d``, ``(N, 2)`` (nan where the tool is absent)."""
        x = _points(points)
        d, n, _ = self._geometry(x, t)
        return x - d[:, None] * n

    def linearised_gap(self, points, displacement_increment, t: float = 0.0) -> np.ndarray:
        """``g = d(x, t) + ∇d(x, t)·Δu`` (DESIGN §5) for points at ``x`` moving by ``Δu`` ``(N, 2)``."""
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


# --------------------------------------------------------------------------------------------------------------------
# planes and walls
# --------------------------------------------------------------------------------------------------------------------

class Plane(Tool):
    """Half-space tool: the free region is ``(x − p)·n > 0``, the solid behind the plane.

    ``point`` is on the plane at the reference pose, ``normal`` (normalised here) points into the free region.
    ``velocity`` (constant, callable of t or :class:`Ramp`, m/s) translates the plane; ``angular_velocity`` turns it
    about ``point``; or pass a full :class:`Motion` (its centre replaces ``point`` as the centre of rotation).
    ``distance = (x − p(t))·n(t)``, ``normal = n(t)``.
    """

    def __init__(self, point, normal, *, velocity=None, angular_velocity=None, displacement=None,
                 motion: Motion | None = None, name: str = "plane", friction: float = 0.0):
        n = np.asarray(normal, dtype=float).reshape(2)
        norm = float(np.hypot(*n))
        if norm == 0.0:
            raise ValueError("plane normal must be non-zero")
        self.point, self.unit_normal = np.asarray(point, dtype=float).reshape(2), n / norm
        if motion is None:
            motion = Motion(self.point, velocity, angular_velocity, displacement=displacement)
        super().__init__(name, friction, motion)

    def _local(self, X, t):
        d = (X - self.point) @ self.unit_normal
        return d, np.broadcast_to(self.unit_normal, X.shape).copy()


class CylinderWall(Plane):
    """Cylindrical silo wall of radius R: free region ``r < R``; in the (r, z) or (x, y) section the plane
    ``x = R`` with free side ``x < R``: ``distance = R − x``, ``normal = (−1, 0)``.

    ``mirrored=True`` (plane-strain section through the whole silo) puts walls at ``x = ±R``:
    ``distance = R − |x|``, ``normal = (−sign x, 0)`` (``x = 0`` is the medial axis; it gets ``(−1, 0)``).
    """

    def __init__(self, radius: float, *, mirrored: bool = False, name: str = "wall", friction: float = 0.0):
        if radius <= 0:
            raise ValueError(f"radius must be > 0, got {radius}")
        self.radius, self.mirrored = float(radius), bool(mirrored)
        super().__init__((radius, 0.0), (-1.0, 0.0), name=name, friction=friction)

    def _local(self, X, t):
        if not self.mirrored:
            return super()._local(X, t)
        s = np.where(X[:, 0] < 0.0, -1.0, 1.0)
        n = np.zeros_like(X)
        n[:, 0] = -s
        return self.radius - np.abs(X[:, 0]), n


# --------------------------------------------------------------------------------------------------------------------
# polygon with rounded convex corners
# --------------------------------------------------------------------------------------------------------------------

def _polygon_sdf(X: np.ndarray, verts: np.ndarray):
    """Signed distance (negative inside) to a simple CCW polygon and its unit gradient, vectorised over (N, E)."""
    a = verts
    b = np.roll(verts, -1, axis=0)
    e = b - a                                                       # (E, 2)
    w = X[:, None, :] - a[None, :, :]                               # (N, E, 2)
    s = np.clip(np.einsum("nek,ek->ne", w, e) / np.einsum("ek,ek->e", e, e), 0.0, 1.0)
    diff = w - s[..., None] * e[None]                               # from the closest point on edge e to x
    d2 = np.einsum("nek,nek->ne", diff, diff)
    k = np.argmin(d2, axis=1)
    rows = np.arange(X.shape[0])
    dist = np.sqrt(d2[rows, k])
    # crossing parity: an edge flips the sign if it crosses the point's horizontal ray to its left
    y, x = X[:, 1:2], X[:, 0:1]
    c1 = y >= a[None, :, 1]
    c2 = y < b[None, :, 1]
    c3 = e[None, :, 0] * (y - a[None, :, 1]) > e[None, :, 1] * (x - a[None, :, 0])
    inside = np.logical_xor.reduce((c1 & c2 & c3) | (~c1 & ~c2 & ~c3), axis=1)
    sign = np.where(inside, -1.0, 1.0)
    scale = np.sqrt(np.max(np.einsum("ek,ek->e", e, e)))
    on_surface = dist <= 1e-14 * scale
    ek = e[k]
    outward = np.stack([ek[:, 1], -ek[:, 0]], axis=1) / np.hypot(ek[:, 0], ek[:, 1])[:, None]
    n = np.where(on_surface[:, None], outward,
                 sign[:, None] * diff[rows, k] / np.where(on_surface, 1.0, dist)[:, None])
    return sign * dist, n


class Polygon(Tool):
    """Solid polygonal obstacle (free region OUTSIDE) with its convex corners rounded by ``corner_radius``.

    The rounded polygon is the morphological opening of the polygon by a disk of radius r: the polygon offset
    inwards by r (each edge moved r inwards, consecutive offset edges meeting at mitred vertices), dilated by r.
    Hence ``d = d_core − r`` with ``d_core`` the signed distance to the inner-offset polygon: convex corners become
    circular fillets of radius r tangent to both edges (C1), concave corners stay sharp. This is exact everywhere
    outside the solid, and inside too for convex polygons. ``vertices`` ``(M, 2)`` in either orientation, simple
    (non-self-intersecting); r must be small enough that no offset edge vanishes (else ``ValueError``).

    Motion: ``velocity`` / ``angular_velocity`` (constants, callables, :class:`Ramp`) about ``centre`` (default: the
    area centroid), or a full :class:`Motion`.
    """

    def __init__(self, vertices, corner_radius: float = 0.0, *, centre=None, velocity=None, angular_velocity=None,
                 motion: Motion | None = None, name: str = "polygon", friction: float = 0.0):
        v = np.asarray(vertices, dtype=float)
        if v.ndim != 2 or v.shape[1] != 2 or v.shape[0] < 3:
            raise ValueError(f"vertices must be (M ≥ 3, 2), got {v.shape}")
        if corner_radius < 0:
            raise ValueError(f"corner_radius must be ≥ 0, got {corner_radius}")
        e = np.roll(v, -1, axis=0) - v
        if np.any(np.hypot(e[:, 0], e[:, 1]) == 0.0):
            raise ValueError("polygon has repeated consecutive vertices")
        cross = v[:, 0] * np.roll(v[:, 1], -1) - np.roll(v[:, 0], -1) * v[:, 1]
        area2 = cross.sum()
        if area2 == 0.0:
            raise ValueError("polygon has zero area")
        if area2 < 0:
            v = v[::-1].copy()
            cross = v[:, 0] * np.roll(v[:, 1], -1) - np.roll(v[:, 0], -1) * v[:, 1]
            area2 = -area2
        self.vertices = v
        self.area = 0.5 * area2
        self.centroid = ((v + np.roll(v, -1, axis=0)) * cross[:, None]).sum(axis=0) / (3.0 * area2)
        self.corner_radius = float(corner_radius)
        self.core = self._offset(v, self.corner_radius)
        if motion is None:
            motion = Motion(self.centroid if centre is None else centre, velocity, angular_velocity)
        super().__init__(name, friction, motion)

    @staticmethod
    def _offset(v: np.ndarray, r: float) -> np.ndarray:
        """Inner offset by r of a CCW polygon, with mitred vertices."""
        if r == 0.0:
            return v.copy()
        e = np.roll(v, -1, axis=0) - v
        n_in = np.stack([-e[:, 1], e[:, 0]], axis=1) / np.hypot(e[:, 0], e[:, 1])[:, None]  # edge i: v_i -> v_i+1
        n_prev = np.roll(n_in, 1, axis=0)                                                   # edge i-1
        denom = 1.0 + np.einsum("ij,ij->i", n_prev, n_in)
        if np.any(denom < 1e-12):
            raise ValueError("polygon has a 180° turn (a zero-width spike)")
        core = v + r * (n_prev + n_in) / denom[:, None]
        e_core = np.roll(core, -1, axis=0) - core
        if np.any(np.einsum("ij,ij->i", e_core, e) <= 0.0):
            raise ValueError(f"corner_radius = {r} m is too large for this polygon: an offset edge vanishes")
        return core

    def _local(self, X, t):
        d, n = _polygon_sdf(X, self.core)
        return d - self.corner_radius, n


# --------------------------------------------------------------------------------------------------------------------
# silo bottom: floor with a rounded outlet lip, and the gate
# --------------------------------------------------------------------------------------------------------------------

class OutletFloor(Tool):
    """Flat floor ``y = level`` with a concentric outlet ``|x| < outlet_radius`` whose lip is rounded.

    The solid is ``{y ≤ level, |x| ≥ r_o}`` (a plate with a hole; mirrored about x = 0, so it is the circular outlet
    of radius r_o in (r, z) and the slot of half-width r_o in a full plane-strain section). The lip corner
    ``(r_o, level)`` is a quarter-circle fillet of radius ``r_e = edge_radius`` centred at ``(r_o + r_e,
    level − r_e)``, tangent to the floor at ``r = r_o + r_e`` and to the hole's side ``r = r_o`` at ``y = level −
    r_e``: the surface is C1. The narrowest opening is r_o. ``thickness = None``: the hole's side goes down
    indefinitely; a finite thickness T ≥ 2 r_e ends the plate at ``y = level − T`` with its lower lip rounded too.

    Distance = (distance to the plate eroded by r_e) − r_e, exact in the free region.
    """

    def __init__(self, outlet_radius: float, edge_radius: float = 0.0, *, thickness: float | None = None,
                 level: float = 0.0, name: str = "floor", friction: float = 0.0):
        if outlet_radius < 0 or edge_radius < 0:
            raise ValueError("outlet_radius and edge_radius must be ≥ 0")
        if thickness is not None and thickness < max(2 * edge_radius, 1e-300):
            raise ValueError(f"thickness = {thickness} m must be ≥ 2 edge_radius = {2 * edge_radius} m and > 0")
        self.outlet_radius, self.edge_radius = float(outlet_radius), float(edge_radius)
        self.thickness, self.level = (None if thickness is None else float(thickness)), float(level)
        super().__init__(name, friction)

    def _local(self, X, t):
        sx = np.where(X[:, 0] < 0.0, -1.0, 1.0)
        r, z = np.abs(X[:, 0]), X[:, 1] - self.level
        re = self.edge_radius
        q1 = self.outlet_radius + re - r                   # > 0: nearer the axis than the eroded plate
        if self.thickness is None:
            q2, s2 = z + re, np.ones_like(z)               # > 0: above the eroded plate
        else:
            zc, h = -0.5 * self.thickness, 0.5 * self.thickness - re
            q2, s2 = np.abs(z - zc) - h, np.where(z < zc, -1.0, 1.0)
        d, g1, g2 = _box_sdf(q1, q2)
        return d - re, np.stack([-g1 * sx, g2 * s2], axis=1)


class Gate(Tool):
    """Outlet gate: the solid ``{y ≤ level, |x| ≤ half_width}``, present only while ``t < open_time``.

    While present: distance = the quadrant's exact signed distance (``y − level`` above it). From ``open_time`` on
    (and at it) the gate is gone: distance ``+inf``, normal ``(0, 1)``, velocity 0.
    """

    def __init__(self, half_width: float, open_time: float = 0.0, *, level: float = 0.0, name: str = "gate",
                 friction: float = 0.0):
        if half_width < 0:
            raise ValueError(f"half_width must be ≥ 0, got {half_width}")
        self.half_width, self.open_time, self.level = float(half_width), float(open_time), float(level)
        super().__init__(name, friction)

    def is_present(self, t: float) -> bool:
        return t < self.open_time

    def _local(self, X, t):
        if not self.is_present(t):
            n = np.zeros_like(X)
            n[:, 1] = 1.0
            return np.full(X.shape[0], np.inf), n
        sx = np.where(X[:, 0] < 0.0, -1.0, 1.0)
        d, g1, g2 = _box_sdf(np.abs(X[:, 0]) - self.half_width, X[:, 1] - self.level)
        return d, np.stack([g1 * sx, g2], axis=1)


class SiloBottom(Tool):
    """Silo bottom = :class:`OutletFloor` ∪ :class:`Gate`: distance ``min(d_floor, d_gate)``.

    ``outlet_radius`` r_o (m), ``edge_radius`` r_e (m) of the lip fillet, ``open_time`` (s): the gate is there while
    ``t < open_time``. ``gate_radius`` (default ``r_o + r_e``) is the gate's half-width: by default the closed bottom
    is the flat plane ``y = level`` everywhere (the gate also covers the fillet's groove, so a fill resting on
    ``y = 0`` is supported everywhere), and the distance is then exactly ``y − level`` above it.
    ``gate_friction`` defaults to ``friction``.

    As one tool the bottom has a single name and friction; to get the floor and the gate reactions separately (and
    a different μ on the gate) put :attr:`floor` and :attr:`gate` into the :class:`ToolSet` instead
    (:attr:`parts`).
    """

    def __init__(self, outlet_radius: float, edge_radius: float = 0.0, open_time: float = 0.0, *,
                 gate_radius: float | None = None, gate_friction: float | None = None,
                 thickness: float | None = None, level: float = 0.0, name: str = "bottom", friction: float = 0.0):
        self.floor = OutletFloor(outlet_radius, edge_radius, thickness=thickness, level=level, name="floor",
                                 friction=friction)
        self.gate = Gate(outlet_radius + edge_radius if gate_radius is None else gate_radius, open_time,
                         level=level, name="gate", friction=friction if gate_friction is None else gate_friction)
        self.outlet_radius, self.edge_radius, self.open_time = float(outlet_radius), float(edge_radius), \
            float(open_time)
        super().__init__(name, friction)

    @property
    def parts(self) -> tuple[Tool, Tool]:
        """``(floor, gate)``, separate tools for a :class:`ToolSet`."""
        return self.floor, self.gate

    def is_open(self, t: float) -> bool:
        return not self.gate.is_present(t)

    def _local(self, X, t):
        d1, n1 = self.floor._local(X, t)
        d2, n2 = self.gate._local(X, t)
        use_gate = d2 < d1
        return np.where(use_gate, d2, d1), np.where(use_gate[:, None], n2, n1)


# --------------------------------------------------------------------------------------------------------------------
# drum with lifters
# --------------------------------------------------------------------------------------------------------------------

class Drum(Tool):
    """Rotating mill drum: free region inside the shell ``|x − c| < R`` minus N lifters.

    Lifters are discs of radius ``r_l = lifter_diameter / 2`` centred ON the shell (so semicircular bars in the free
    region) at angles ``phase + θ(t) + 2πk/N`` (k = 0..N−1; angle 0 is +x), rotating with the drum. The solid is the
    union of the shell's outside and the discs, so in the free region

        ``d = min(R − |x − c|, min_k |x − c_k(t)| − r_l)``  (exact),

    ``normal`` is the gradient of the active piece (``−(x − c)/|x − c|`` for the shell, ``(x − c_k)/|x − c_k|`` for a
    lifter). ``angular_velocity``: constant, callable of t or :class:`Ramp` (rad/s, counter-clockwise positive),
    ``angle``: optional angle history θ(t) (rad). Velocity ``ω × (x_s − c)`` at the nearest surface point.

    ``fillet`` > 0 rounds the right-angled corners where a lifter meets the shell with arcs of that radius (the
    free region is opened: the set of points within ``fillet`` of its ``fillet``-eroded set E). Contact takes one
    closest surface per node, so material pressed into a sharp corner by the lifter is held by one of the two
    surfaces only and squeezes into the other; a fillet makes the surface smooth. Then ``d = fillet − dist(x, E)``
    outside E (exact), ``fillet + sd_E(x)`` inside it, and n points from x to its closest point of E.
    """

    def __init__(self, radius: float, lifters: int = 0, lifter_diameter: float = 0.0, angular_velocity=0.0, *,
                 angle: Callable | None = None, centre=(0.0, 0.0), phase: float = 0.0, name: str = "drum",
                 friction: float = 0.0, fillet: float = 0.0):
        if radius <= 0:
            raise ValueError(f"radius must be > 0, got {radius}")
        if lifters < 0 or (lifters > 0 and not 0 < lifter_diameter < radius):
            raise ValueError("need lifters ≥ 0 and 0 < lifter_diameter < radius when there are lifters")
        self.radius, self.lifters = float(radius), int(lifters)
        self.lifter_radius, self.phase = 0.5 * float(lifter_diameter), float(phase)
        if fillet < 0 or (lifters and fillet >= self.lifter_radius):
            raise ValueError(f"need 0 ≤ fillet < lifter radius, got {fillet}")
        self.fillet = float(fillet)
        omega = None if (angle is not None and angular_velocity == 0.0) else angular_velocity
        super().__init__(name, friction, Motion(centre, None, omega, angle=angle))
        k = np.arange(self.lifters)
        phi = self.phase + 2.0 * np.pi * k / max(self.lifters, 1)
        self._lifter_centres = self._origin + self.radius * np.stack([np.cos(phi), np.sin(phi)], axis=1)

    @property
    def spacing(self) -> float:
        """Angle between neighbouring lifters, rad."""
        return 2.0 * np.pi / self.lifters if self.lifters else 2.0 * np.pi

    def lifter_centres(self, t: float = 0.0) -> np.ndarray:
        """World positions ``(N, 2)`` of the lifter disc centres at t."""
        c = self.centre(t)
        return c + (self._lifter_centres - self._origin) @ _rotation(self.angle(t)).T

    def _local(self, X, t):
        if self.fillet > 0.0 and self.lifters:
            return self._filleted(X)
        rel = X - self._origin
        rho = np.hypot(rel[:, 0], rel[:, 1])
        d = self.radius - rho
        safe = np.where(rho > 0.0, rho, 1.0)
        n = np.where((rho > 0.0)[:, None], -rel / safe[:, None], np.array([0.0, -1.0]))
        for ck in self._lifter_centres:  # a handful of lifters
            relk = X - ck
            rk = np.hypot(relk[:, 0], relk[:, 1])
            dk = rk - self.lifter_radius
            closer = dk < d
            if np.any(closer):
                safek = np.where(rk > 0.0, rk, 1.0)
                nk = np.where((rk > 0.0)[:, None], relk / safek[:, None], -ck + self._origin)
                d = np.where(closer, dk, d)
                n = np.where(closer[:, None], nk, n)
        n /= np.hypot(n[:, 0], n[:, 1])[:, None]
        return d, n


    def _filleted(self, X):
        """Signed distance and normal of the opened free region (see the class doc), reference frame."""
        fillet = self.fillet
        shell, bar = self.radius - fillet, self.lifter_radius + fillet       # the circles bounding E
        rel = X - self._origin
        rho = np.hypot(rel[:, 0], rel[:, 1])
        safe = np.where(rho > 0.0, rho, 1.0)[:, None]
        centres = self._lifter_centres - self._origin

        def outside_bars(P, tol=1e-12):
            gaps = np.hypot(P[:, None, 0] - centres[None, :, 0], P[:, None, 1] - centres[None, :, 1]) - bar
            return np.all(gaps >= -tol * self.radius, axis=1)

        # Inside E: the nearest of its bounding circles.
        to_bars = np.hypot(rel[:, None, 0] - centres[None, :, 0], rel[:, None, 1] - centres[None, :, 1]) - bar
        inside_depth = np.minimum(shell - rho, to_bars.min(axis=1))
        # Outside E: the nearest of the candidate closest points of E (on the shell circle, on a bar circle,
        # or a corner where the two meet).
        candidates = [np.where((rho > 0.0)[:, None], rel / safe * shell, np.array([0.0, -shell]))]
        # corners: the shell circle meets a bar circle where the ray from the centre is at ±β from the bar's
        beta = math.acos(np.clip((shell ** 2 + self.radius ** 2 - bar ** 2) / (2.0 * shell * self.radius), -1.0, 1.0))
        for ck in centres:
            relk = rel - ck
            rk = np.hypot(relk[:, 0], relk[:, 1])
            candidates.append(ck + np.where((rk > 0.0)[:, None], relk / np.where(rk > 0.0, rk, 1.0)[:, None],
                                            -ck / np.hypot(*ck)) * bar)
            phi = math.atan2(ck[1], ck[0])
            for a in (phi - beta, phi + beta):
                candidates.append(np.broadcast_to(shell * np.array([math.cos(a), math.sin(a)]), rel.shape))
        best = np.full(rho.shape, np.inf)
        closest = np.zeros_like(rel)
        for k, P in enumerate(candidates):
            valid = outside_bars(P)
            if k == 0 or (k - 1) % 3 == 0:       # the shell projection and the bar projections must lie in E
                valid &= np.hypot(P[:, 0], P[:, 1]) <= shell * (1.0 + 1e-12)
            dist = np.where(valid, np.hypot(*(P - rel).T), np.inf)
            better = dist < best
            best = np.where(better, dist, best)
            closest = np.where(better[:, None], P, closest)
        inside = inside_depth >= 0.0
        d = np.where(inside, fillet + inside_depth, fillet - best)
        towards = closest - rel
        length = np.hypot(towards[:, 0], towards[:, 1])
        n = towards / np.where(length > 0.0, length, 1.0)[:, None]
        if np.any(inside):      # inside E the normal is that of the nearest bounding circle (pointing away from it)
            shell_n = -rel / safe
            k = np.argmin(to_bars, axis=1)
            bar_rel = rel - centres[k]
            bar_n = bar_rel / np.maximum(np.hypot(bar_rel[:, 0], bar_rel[:, 1]), 1e-300)[:, None]
            n = np.where(inside[:, None], np.where(((shell - rho) <= to_bars.min(axis=1))[:, None], shell_n, bar_n), n)
        return d, n


# --------------------------------------------------------------------------------------------------------------------
# free rigid disk (rod)
# --------------------------------------------------------------------------------------------------------------------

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


# --------------------------------------------------------------------------------------------------------------------
# several tools at once
# --------------------------------------------------------------------------------------------------------------------

class ToolSet:
    """Several tools evaluated together; per point the CLOSEST tool (smallest signed distance) wins.

    The free region of the set is the intersection of the tools' free regions, and ``min_i d_i`` is its exact
    signed distance outside all solids. Ties go to the lower index. Iterable, indexable, ``len``.

    ``corners``: pairs of tool names that meet at a corner of the free region (the silo's wall and floor). A node
    whose closest tool is one of a pair is held by the other too (:meth:`partner`): at the corner the closest
    tool alone leaves one direction free, and a frictionless fill pours through it.
    """

    def __init__(self, tools: Sequence[Tool], corners: Sequence[tuple[str, str]] = ()):
        self.tools = list(tools)
        if not self.tools:
            raise ValueError("a ToolSet needs at least one tool")
        names = [tl.name for tl in self.tools]
        if len(set(names)) != len(names):
            raise ValueError(f"tool names must be unique, got {names}")
        self._partner = np.full(len(self.tools), -1, dtype=np.int64)
        for pair in corners:
            first, second = (self.index(name) for name in pair)
            if first == second or self._partner[first] >= 0 or self._partner[second] >= 0:
                raise ValueError(f"corner pairs must join two different tools, each in one pair at most: {corners}")
            self._partner[first], self._partner[second] = second, first

    @property
    def has_corners(self) -> bool:
        return bool(np.any(self._partner >= 0))

    def __len__(self):
        return len(self.tools)

    def __iter__(self):
        return iter(self.tools)

    def __getitem__(self, i):
        return self.tools[i]

    @property
    def names(self) -> list[str]:
        return [tl.name for tl in self.tools]

    @property
    def frictions(self) -> np.ndarray:
        """Coulomb μ per tool, ``(T,)``: ``frictions[tool_index]`` gives μ per point."""
        return np.array([tl.friction for tl in self.tools])

    @property
    def friction(self) -> np.ndarray:
        """Alias of :attr:`frictions` (``tools.friction[tool_index]``, as ``dolfinx_pfem.contact`` reads it)."""
        return self.frictions

    def index(self, name: str) -> int:
        return self.names.index(name)

    def distances(self, points, t: float = 0.0) -> np.ndarray:
        """Signed distance to every tool, ``(T, N)``."""
        return np.stack([tl.distance(points, t) for tl in self.tools])

    def closest(self, points, t: float = 0.0, max_distance: float = np.inf):
        """``(tool_index (N,) int, distance (N,), normal (N, 2), velocity (N, 2))`` of the nearest tool per point.

        ``max_distance`` caps the returned distance (use a finite cap before interpolating into a FE function:
        absent tools are at +inf, and a point may see only absent tools).
        """
        x = _points(points)
        evals = [tl.evaluate(x, t) for tl in self.tools]
        d_all = np.stack([e[0] for e in evals])
        idx = np.argmin(d_all, axis=0)
        rows = np.arange(x.shape[0])
        d = d_all[idx, rows]
        n = np.stack([e[1] for e in evals])[idx, rows]
        v = np.stack([e[2] for e in evals])[idx, rows]
        return idx, np.minimum(d, max_distance), n, v

    def partner(self, points, tool_index, t: float = 0.0):
        """The corner partner of each point's tool ``tool_index`` (N,): ``(partner index (N,) int, −1 where the tool
        has none; distance (N,), +inf there; normal (N, 2); velocity (N, 2))``."""
        x = _points(points)
        other = self._partner[np.asarray(tool_index)]
        distance = np.full(x.shape[0], np.inf)
        normal = np.zeros((x.shape[0], 2))
        velocity = np.zeros((x.shape[0], 2))
        for k in np.unique(other[other >= 0]):
            mine = other == k
            distance[mine], normal[mine], velocity[mine] = self.tools[k].evaluate(x[mine], t)
        return other, distance, normal, velocity

    def distance(self, points, t: float = 0.0) -> np.ndarray:
        return self.distances(points, t).min(axis=0)

    def normal(self, points, t: float = 0.0) -> np.ndarray:
        return self.closest(points, t)[2]

    def velocity(self, points, t: float = 0.0) -> np.ndarray:
        return self.closest(points, t)[3]

    def evaluate(self, points, t: float = 0.0):
        return self.closest(points, t)[1:]

    def resultants(self, points, forces, tool_index, t: float = 0.0):
        """Per tool: total force ``(T, 2)`` N and torque ``(T,)`` N·m about each tool's reference point, of nodal
        forces ``(N, 2)`` (exerted by the material on the tools) at ``points``, assigned by ``tool_index`` (N,)."""
        x, f = _points(points), _points(forces)
        idx = np.asarray(tool_index)
        T = len(self.tools)
        force = np.stack([np.bincount(idx, weights=f[:, i], minlength=T) for i in range(2)], axis=1)
        ref = np.stack([tl.reference_point(t) for tl in self.tools])[idx]
        r = x - ref
        torque = np.bincount(idx, weights=r[:, 0] * f[:, 1] - r[:, 1] * f[:, 0], minlength=T)
        return force, torque

    def __repr__(self):
        return f"ToolSet({self.tools!r})"


#: a union of tools (the free region is the intersection of theirs): the same thing as :class:`ToolSet`
Union = ToolSet


# --------------------------------------------------------------------------------------------------------------------
# scene builders
# --------------------------------------------------------------------------------------------------------------------

def critical_speed(radius: float, gravity: float = GRAVITY) -> float:
    """Critical speed of a mill of inner radius r: ``ω_c = √(g / r)`` rad/s."""
    return math.sqrt(gravity / radius)


def silo_tools(diameter: float, outlet_diameter: float, outlet_edge_radius: float = 0.0,
               outlet_open_time: float = 0.0, wall_friction: float = 0.0, *, mirrored: bool = False,
               thickness: float | None = None) -> ToolSet:
    """The silo's tools ``[wall, floor, gate]`` (names ``"wall"``, ``"floor"``, ``"gate"``), all with
    ``wall_friction``; axisymmetric (r, z) section or, ``mirrored=True``, a full plane-strain section with walls at
    ``x = ±R`` (the floor and gate are symmetric about x = 0 either way). The wall and the floor are a corner pair
    (:class:`ToolSet`)."""
    bottom = SiloBottom(0.5 * outlet_diameter, outlet_edge_radius, outlet_open_time, thickness=thickness,
                        friction=wall_friction)
    return ToolSet([CylinderWall(0.5 * diameter, mirrored=mirrored, friction=wall_friction), *bottom.parts],
                   corners=[("wall", "floor")])


def mill_tools(diameter: float, lifters: int, lifter_diameter: float, speed: float, ramp_time: float = 0.0,
               wall_friction: float = 0.0, *, centre=(0.0, 0.0), phase: float = 0.0,
               shape: str = "linear", fillet: float = 0.0) -> ToolSet:
    """The mill's drum (name ``"drum"``) as a one-tool set; ``speed`` is the target ω (rad/s, counter-clockwise
    positive; the charge is then lifted on the +x side), reached from rest over ``ramp_time`` (:class:`Ramp`);
    ``fillet``: radius of the arcs rounding the lifter–shell corners (m, see :class:`Drum`).
    Rods are added by the scene as :class:`Disk` tools."""
    drum = Drum(0.5 * diameter, lifters, lifter_diameter, Ramp(speed, ramp_time, shape), centre=centre,
                phase=phase, friction=wall_friction, fillet=fillet)
    return ToolSet([drum])
