"""The remesh options: every tunable of one :func:`~.pipeline.remesh`, with its default, written once here.

Callers change what they need with :func:`dataclasses.replace` (``pfem.RemeshSettings`` from a case file, the
pass after a merge without merging).  Lengths are in local target sizes ``h`` (:mod:`.sizes`), angles in degrees.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..initial import FREE_SURFACE

BOUNDARY_METHODS = ("material_surface", "alpha_shape")
SINK_RULES = ("node", "centroid")


@dataclass(frozen=True)
class RemeshOptions:
    """How one remesh rebuilds the mesh.

    Attributes:
        boundary: ``"material_surface"`` (the domain is the oriented boundary of the old triangles) or
            ``"alpha_shape"`` (keep the Delaunay triangles of circumradius below ``alpha · h``).
        alpha: the alpha-shape factor, 1.
        min_quality: Knupp shape below which the result is not ``quality_ok`` (the remesh trigger), 1.
        smoothing: Laplacian smoothing of the free nodes of poor triangles.
        axisymmetric: volumes are ``2π ∫ r dA`` with coordinates ``(r, z)`` (m³), else areas (m²).
        sink_rule: ``"node"`` (a triangle with a vertex in a sink leaves) or ``"centroid"`` (its centroid).
        sink_marker: the marker of boundary edges the sinks expose.
        remove_factor: node–node distances below ``remove_factor · h`` remove a node; so do boundary edges
            shorter than that (collapsed, the volume kept).
        boundary_factor: an interior node closer than ``boundary_factor · h`` to the boundary edge opposite it
            is removed.
        insert_factor: triangles (longest edge) and boundary edges longer than ``insert_factor · h`` get nodes.
        corner_angle: boundary nodes turning more than this, degrees, are corners: collapsed only for edges
            below ``0.7 · remove_factor · h`` (never at a marker change or a turn above 120°).
        smooth_quality: triangles of shape below ``max(smooth_quality, min_quality)`` have their free nodes
            smoothed, for at most ``smoothing_iterations`` sweeps.
        smoothing_iterations: the largest number of smoothing sweeps.
        max_rounds: Delaunay rounds (boundary recovery and at most three insertion rounds).
        merge_factor: material-surface merging (0: off): a void triangle of element size joins the material
            when it spans a gap narrower than ``merge_factor · h`` between two boundary portions, and so do
            enclosed void pockets of area below ``(merge_factor · h)²`` (:mod:`.merge`).
        compact: after a merge, move the free surface near it inward by the merged volume: a merge closes air,
            it does not create material.
    """

    boundary: str = "material_surface"
    alpha: float = 1.4
    min_quality: float = 0.3
    smoothing: bool = True
    axisymmetric: bool = False
    sink_rule: str = "node"
    sink_marker: int = FREE_SURFACE
    remove_factor: float = 0.5
    boundary_factor: float = 0.25
    insert_factor: float = 1.5
    corner_angle: float = 30.0
    smooth_quality: float = 0.7
    smoothing_iterations: int = 6
    max_rounds: int = 12
    merge_factor: float = 0.0
    compact: bool = True

    def __post_init__(self):
        if self.boundary not in BOUNDARY_METHODS:
            raise ValueError(f"boundary must be 'material_surface' or 'alpha_shape', got {self.boundary!r}")
        if self.sink_rule not in SINK_RULES:
            raise ValueError(f"sink_rule must be 'node' or 'centroid', got {self.sink_rule!r}")

    @property
    def material_surface(self) -> bool:
        """The domain is the material surface (not the alpha shape)."""
        return self.boundary == "material_surface"
