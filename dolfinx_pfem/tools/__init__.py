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

Contact
-------
The frictional Nitsche contact (`dolfinx_pfem.contact`, `dolfinx_pfem.forms.contact`) measures a boundary node
by its linearised gap ``g = d(x_n, t_{n+1}) + ∇d(x_n, t_{n+1})·Δu`` (:meth:`Tool.linearised_gap`): ``d``, ``n``
and ``v`` are evaluated at the node positions of the step's start with the tool at the END of the step,
interpolated into nodal (P1) functions on the boundary, and the Nitsche terms are built from them. The tool's
displacement over the step at a node is :meth:`Tool.rigid_increment` (exact for the rigid motion; ``≈ v Δt``);
the tangential slip is the material increment minus that one.

Modules
-------
:mod:`~.motion` (:class:`Ramp`, :class:`Motion`), :mod:`~.base` (:class:`Tool`, :data:`GRAVITY`),
:mod:`~.shapes` (:class:`Plane` (half-space), :class:`CylinderWall` (``r < R``), :class:`Polygon` (solid obstacle
with rounded convex corners), :class:`OutletFloor` + :class:`Gate` = :class:`SiloBottom` (flat floor with a
rounded outlet lip and a gate that opens at a given time)), :mod:`~.drum` (:class:`Drum`: shell with semicircular
lifters, rotating), :mod:`~.disk` (:class:`Disk`: free rigid rod with a mutable :class:`RigidState`),
:mod:`~.toolset` (:class:`ToolSet`: evaluates several tools and returns the closest per point) and
:mod:`~.builders` (:func:`silo_tools` and :func:`mill_tools` build the scenes' sets). Every public name is
importable from this package.
"""

from dolfinx_pfem.tools.base import GRAVITY, Tool
from dolfinx_pfem.tools.builders import mill_tools, silo_tools
from dolfinx_pfem.tools.disk import Disk, RigidState
from dolfinx_pfem.tools.drum import Drum
from dolfinx_pfem.tools.motion import Motion, Ramp
from dolfinx_pfem.tools.shapes import CylinderWall, Gate, OutletFloor, Plane, Polygon, SiloBottom
from dolfinx_pfem.tools.toolset import ToolSet

__all__ = ["GRAVITY", "Ramp", "Motion", "Tool", "Plane", "CylinderWall", "Polygon", "OutletFloor", "Gate",
           "SiloBottom", "Drum", "RigidState", "Disk", "ToolSet", "silo_tools", "mill_tools"]
