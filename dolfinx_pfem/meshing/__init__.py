"""PFEM meshing: particle meshes as plain data (numpy), gmsh initial meshes, quality, remeshing, data transfer.

Only :mod:`dolfinx_pfem.meshing.to_dolfinx` imports DOLFINx; importing this package does not.
"""

from .particles import ParticleMesh, boundary_edges_of, edge_lengths, element_size, signed_areas
from .quality import inverted_count, min_angles, quality_report, shape_metric
from .initial import AXIS, BOTTOM, FLOOR, FREE_SURFACE, OUTLET, WALL, column, rectangle, silo_fill
from .remesh import Box, HalfPlane, RemeshOptions, RemeshReport, SizeField, below, remesh
from .transfer import smearing, transfer_cells, transfer_nodal

__all__ = [
    "ParticleMesh", "boundary_edges_of", "edge_lengths", "element_size", "signed_areas",
    "inverted_count", "min_angles", "quality_report", "shape_metric",
    "AXIS", "WALL", "BOTTOM", "FLOOR", "OUTLET", "FREE_SURFACE", "rectangle", "silo_fill", "column",
    "Box", "HalfPlane", "RemeshOptions", "RemeshReport", "SizeField", "below", "remesh",
    "smearing", "transfer_cells", "transfer_nodal",
]
