"""The rotating mill drum: a shell with semicircular lifters, optionally with filleted lifter–shell corners."""

from __future__ import annotations

import math
from typing import Callable

import numpy as np

from dolfinx_pfem.tools.base import Tool, _rotation
from dolfinx_pfem.tools.motion import Motion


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
        # (candidate points, whether each lies in E); the shell and bar projections must also lie inside the shell.
        def projected(P):
            return P, outside_bars(P) & (np.hypot(P[:, 0], P[:, 1]) <= shell * (1.0 + 1e-12))

        candidates = [projected(np.where((rho > 0.0)[:, None], rel / safe * shell, np.array([0.0, -shell])))]
        # corners: the shell circle meets a bar circle where the ray from the centre is at ±β from the bar's; a
        # corner is one point for every node, so whether it lies in E is decided once.
        beta = math.acos(np.clip((shell ** 2 + self.radius ** 2 - bar ** 2) / (2.0 * shell * self.radius), -1.0, 1.0))
        for ck in centres:
            relk = rel - ck
            rk = np.hypot(relk[:, 0], relk[:, 1])
            candidates.append(projected(ck + np.where((rk > 0.0)[:, None], relk / np.where(rk > 0.0, rk, 1.0)[:, None],
                                                      -ck / np.hypot(*ck)) * bar))
            phi = math.atan2(ck[1], ck[0])
            for a in (phi - beta, phi + beta):
                corner = shell * np.array([math.cos(a), math.sin(a)])
                candidates.append((np.broadcast_to(corner, rel.shape), bool(outside_bars(corner[None, :])[0])))
        best = np.full(rho.shape, np.inf)
        closest = np.zeros_like(rel)
        for P, valid in candidates:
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
