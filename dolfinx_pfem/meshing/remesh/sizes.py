"""Target element sizes ``h`` (m), measured as a triangle's longest edge.

That is the convention of :func:`~..particles.element_size` and of the gmsh fields of :mod:`..initial`.  A
remesh takes a number, a :class:`SizeField` or any callable ``(N, 2) points -> (N,) sizes``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..initial import SILO_FINE_DISTANCE, SILO_TRANSITION
from .geometry import point_segment_distance


@dataclass(frozen=True)
class SizeField:
    """Target element size as a function of position (the convention of :func:`..initial.polygon`), m.

    ``size`` everywhere, or, with ``fine_size`` and ``fine_near`` (points ``(x, y)`` and/or
    segments ``((x0, y0), (x1, y1))``): ``fine_size`` within ``fine_distance`` of the nearest
    feature, growing linearly to ``size`` over a further ``transition`` (default
    ``10 * fine_size``), ``size`` beyond.  Calling it on ``(N, 2)`` points gives ``(N,)`` sizes.
    """

    size: float
    fine_size: float | None = None
    fine_near: tuple = ()
    fine_distance: float = 0.0
    transition: float | None = None

    def __post_init__(self):
        if not self.size > 0:
            raise ValueError(f"size must be positive, got {self.size}")
        pts, segs = [], []
        for item in self.fine_near or ():
            a = np.asarray(item, dtype=np.float64)
            if a.shape == (2,):
                pts.append(tuple(map(float, a)))
            elif a.shape == (2, 2):
                segs.append((tuple(map(float, a[0])), tuple(map(float, a[1]))))
            else:
                raise ValueError(f"fine_near entries are points or segments, got {item!r}")
        object.__setattr__(self, "fine_near", tuple(pts) + tuple(segs))
        object.__setattr__(self, "_points", np.asarray(pts, dtype=np.float64).reshape(-1, 2))
        object.__setattr__(self, "_segments", np.asarray(segs, dtype=np.float64).reshape(-1, 2, 2))
        if self.fine_size is not None:
            if not 0 < self.fine_size <= self.size:
                raise ValueError(f"fine_size must be in (0, size], got {self.fine_size}")
            if self.transition is None:
                object.__setattr__(self, "transition", 10.0 * float(self.fine_size))
            if self.fine_distance < 0 or self.transition < 0:
                raise ValueError("fine_distance and transition must be >= 0")

    @classmethod
    def uniform(cls, size: float) -> "SizeField":
        return cls(float(size))

    @classmethod
    def silo(cls, outlet_radius: float, size: float, fine_size: float, *,
             fine_distance: float | None = None, transition: float | None = None) -> "SizeField":
        """The field of :func:`..initial.silo_fill` (fine near the outlet edge and the outlet)."""
        ro = float(outlet_radius)
        return cls(float(size), float(fine_size), fine_near=((ro, 0.0), ((0.0, 0.0), (ro, 0.0))),
                   fine_distance=SILO_FINE_DISTANCE * ro if fine_distance is None else fine_distance,
                   transition=SILO_TRANSITION * ro if transition is None else transition)

    def distance(self, points: np.ndarray) -> np.ndarray:
        """Distance from each point to the nearest feature, m (``inf`` without features)."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        d = np.full(p.shape[0], np.inf)
        for q in self._points:
            d = np.minimum(d, np.hypot(p[:, 0] - q[0], p[:, 1] - q[1]))
        for a, b in self._segments:
            d = np.minimum(d, point_segment_distance(p, a[None, :], b[None, :]))
        return d

    def __call__(self, points: np.ndarray) -> np.ndarray:
        p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        if self.fine_size is None or not self.fine_near:
            return np.full(p.shape[0], float(self.size))
        d = self.distance(p)
        lo, hi = float(self.fine_size), float(self.size)
        if self.transition > 0:
            s = np.clip((d - self.fine_distance) / self.transition, 0.0, 1.0)
        else:
            s = (d > self.fine_distance).astype(np.float64)
        return lo + s * (hi - lo)


def size_function(target) -> Callable[[np.ndarray], np.ndarray]:
    """``points -> sizes`` (m) from a number, a :class:`SizeField` or a callable; sizes must be positive."""
    if callable(target):
        def h(p):
            p = np.asarray(p, dtype=np.float64).reshape(-1, 2)
            out = np.broadcast_to(np.asarray(target(p), dtype=np.float64), (p.shape[0],)).copy()
            if out.size and not np.all(out > 0):
                raise ValueError("target_size must be positive everywhere")
            return out
        return h
    value = float(target)
    if not value > 0:
        raise ValueError(f"target_size must be positive, got {target}")
    return lambda p: np.full(np.asarray(p).reshape(-1, 2).shape[0], value)
