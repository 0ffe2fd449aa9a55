"""Several tools evaluated together: per point the closest tool, and the corner partner that also holds it."""

from __future__ import annotations

from typing import Sequence

import numpy as np

from dolfinx_pfem.tools.base import Tool, _points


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
