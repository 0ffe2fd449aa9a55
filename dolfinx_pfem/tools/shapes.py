"""Fixed-shape tools: the half-space and the silo wall, the rounded polygon, and the silo bottom (floor with a
rounded outlet lip, and the gate that opens).

Each class gives its exact signed distance in the free region and its unit gradient in the reference pose
(``_local``, the :class:`~.base.Tool` protocol); the motion is the base class's.
"""

from __future__ import annotations

import numpy as np

from dolfinx_pfem.tools.base import Tool
from dolfinx_pfem.tools.motion import Motion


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
