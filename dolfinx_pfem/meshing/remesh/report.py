"""What one remesh did (:class:`RemeshReport`), with its volume bookkeeping and its timings."""

from __future__ import annotations

import time
from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np

from ..particles import ParticleMesh
from ..quality import quality_report


@dataclass
class RemeshReport:
    """What one :func:`~.pipeline.remesh` did, with the volume bookkeeping (m², or m³ in axisymmetry).

    ``volume_before - volume_sink + volume_change == volume_after`` exactly (by definition of
    ``volume_change``, the change made by the remesh itself); ``volume_collapse`` is the part of
    it made by the boundary coarsening (zero up to rounding by construction).  With the alpha
    shape, ``volume_created``/``volume_lost`` are the volumes of the kept triangles outside the
    old domain and of the old domain not covered (centroid classification).  ``volume_merged`` is what
    merging added, ``volume_compacted`` what the free surface near it then gave back, ``volume_torn`` that of
    the flat slivers across films too thin to mesh (:mod:`.merge`).  ``timings`` are wall-clock seconds per
    stage.
    """

    boundary: str
    axisymmetric: bool
    nodes_before: int = 0
    nodes_after: int = 0
    triangles_before: int = 0
    triangles_after: int = 0
    removed_sink: int = 0
    removed_unused: int = 0
    removed_close: int = 0
    removed_boundary: int = 0
    removed_orphan: int = 0
    inserted_interior: int = 0
    inserted_boundary: int = 0
    inserted_recovery: int = 0
    unrecovered_edges: int = 0
    located_fallback: int = 0
    smoothed: int = 0
    rounds: int = 0
    volume_before: float = 0.0
    volume_after: float = 0.0
    volume_sink: float = 0.0
    volume_change: float = 0.0
    volume_collapse: float = 0.0
    volume_created: float = 0.0
    volume_lost: float = 0.0
    volume_merged: float = 0.0
    volume_compacted: float = 0.0
    compacted_nodes: int = 0
    volume_torn: float = 0.0
    torn_triangles: int = 0
    merged_triangles: int = 0
    inverted_before: int = 0
    quality_before: dict = field(default_factory=dict)
    quality: dict = field(default_factory=dict)
    quality_ok: bool = True
    next_id: int = 0
    source: np.ndarray = field(default_factory=lambda: np.empty(0, np.int64), repr=False)
    moved: np.ndarray = field(default_factory=lambda: np.empty(0, bool), repr=False)
    timings: dict = field(default_factory=dict)

    @property
    def removed(self) -> int:
        return self.removed_sink + self.removed_unused + self.removed_close + self.removed_boundary \
            + self.removed_orphan

    @property
    def inserted(self) -> int:
        return self.inserted_interior + self.inserted_boundary + self.inserted_recovery

    @property
    def relative_volume_change(self) -> float:
        return self.volume_change / self.volume_before if self.volume_before else 0.0

    def as_dict(self) -> dict:
        """The scalar fields (no arrays), for logs and JSON."""
        out = {}
        for k, v in self.__dict__.items():
            if isinstance(v, np.ndarray):
                continue
            out[k] = dict(v) if isinstance(v, dict) else v
        out["removed"], out["inserted"] = self.removed, self.inserted
        out["relative_volume_change"] = self.relative_volume_change
        return out

    def measure(self, mesh: ParticleMesh, axisymmetric: bool, min_quality: float) -> None:
        """The result's counts, volume, volume change and quality."""
        self.nodes_after, self.triangles_after = mesh.num_points, mesh.num_triangles
        self.volume_after = mesh.volume(axisymmetric)
        self.volume_change = self.volume_after - self.volume_before + self.volume_sink
        self.quality = quality_report(mesh.points, mesh.triangles)
        self.quality_ok = bool(self.quality["min_shape"] >= min_quality and self.quality["inverted"] == 0)


@contextmanager
def timed(timings: dict, stage: str):
    """Add the wall-clock seconds of the ``with`` block to ``timings[stage]``."""
    start = time.perf_counter()
    try:
        yield
    finally:
        timings[stage] = timings.get(stage, 0.0) + time.perf_counter() - start


_ADDED_COUNTS = ("removed_unused", "removed_close", "removed_boundary", "removed_orphan", "inserted_interior",
                 "inserted_boundary", "inserted_recovery", "unrecovered_edges", "located_fallback", "smoothed",
                 "rounds", "torn_triangles")


def after_second_pass(first: RemeshReport, second: RemeshReport) -> RemeshReport:
    """The report of a remesh followed by a second pass over its output: counts added, volumes and quality from
    the end, ``source`` and ``moved`` composed back to the first pass's input."""
    for name in _ADDED_COUNTS:
        setattr(first, name, getattr(first, name) + getattr(second, name))
    first.volume_collapse += second.volume_collapse
    first.volume_torn += second.volume_torn
    first.nodes_after, first.triangles_after = second.nodes_after, second.triangles_after
    first.volume_after = second.volume_after
    first.volume_change = first.volume_after - first.volume_before + first.volume_sink
    first.quality, first.quality_ok, first.next_id = second.quality, second.quality_ok, second.next_id
    kept = second.source >= 0
    source = np.full(second.source.shape, -1, dtype=np.int64)
    source[kept] = first.source[second.source[kept]]
    moved = second.moved.copy()
    moved[kept] |= first.moved[second.source[kept]]
    first.source, first.moved = source, moved
    first.timings = {k: first.timings.get(k, 0.0) + second.timings.get(k, 0.0)
                     for k in set(first.timings) | set(second.timings)}
    return first
