"""The geometric PFEM remesh (numpy/scipy only, no DOLFINx), as a pipeline of stages.

:func:`remesh` takes a :class:`~..particles.ParticleMesh` whose nodes have moved with the material (its
triangles are the *old* connectivity, moved with the nodes) and returns a new one plus a :class:`RemeshReport`.
Its options are one :class:`RemeshOptions`.  The stages, in order, one module each:

- :mod:`.sinks` — sinks, and the reference mesh R of the material domain D;
- :mod:`.coarsen` — short boundary edges collapse, the volume kept;
- :mod:`.removal` — interior nodes too close to another leave;
- :mod:`.insert` — boundary splitting and interior insertion;
- :mod:`.triangulate` — Delaunay rounds, boundary recovery, classification (or the alpha shape);
- :mod:`.merge` — merging, pinches, compaction of the free surface, torn slivers;
- :mod:`.smooth` — Laplacian smoothing of poor patches;
- :mod:`.mark` — the new boundary's markers;

with the helpers :mod:`.options`, :mod:`.sizes` (target sizes ``h``, the longest edge of a triangle),
:mod:`.geometry`, :mod:`.topology`, :mod:`.locate`, :mod:`.work` (the work mesh handed between stages) and
:mod:`.report`.  Volumes are areas (m², per metre of depth) in plane strain and ``2π ∫ r dA`` (m³) with
``axisymmetric=True``.
"""

from .geometry import triangle_volumes
from .locate import locate
from .options import RemeshOptions
from .pipeline import first_new_id, remesh
from .report import RemeshReport
from .sinks import Box, HalfPlane, below
from .sizes import SizeField
from .topology import pinch_vertices

__all__ = ["first_new_id", "SizeField", "HalfPlane", "Box", "below", "RemeshOptions", "RemeshReport", "remesh", "locate",
           "triangle_volumes", "pinch_vertices"]
