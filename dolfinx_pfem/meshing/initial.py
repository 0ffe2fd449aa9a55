"""Initial PFEM meshes built with gmsh and returned as :class:`~.particles.ParticleMesh`.

Every builder:

- meshes a straight-sided polygon with linear triangles only (no quads, no second order),
  using gmsh's geo kernel and the Frontal-Delaunay algorithm with fixed options and one thread,
  so the same call gives the same mesh;
- controls the size with one background field: ``Threshold`` on a ``Distance`` field, i.e. the
  size is ``fine_size`` within ``fine_distance`` of the given points/segments, grows linearly to
  ``size`` over a further ``transition``, and is ``size`` beyond; without a fine size it is a
  constant ``size``;
- runs gmsh on rank 0 of ``comm`` only (default ``MPI.COMM_WORLD``); the other ranks get
  :meth:`ParticleMesh.empty`.  gmsh is initialised and finalised inside the call;
- snaps nodes gmsh put on a polygon side exactly onto that side, orients triangles
  counter-clockwise, drops nodes no triangle uses, and labels every boundary edge with the marker
  of its polygon side.

Markers (shared by all builders): :data:`AXIS` = 1 (``r = 0`` / left side), :data:`WALL` = 2
(right wall), :data:`BOTTOM` = :data:`FLOOR` = 3 (bottom outside an outlet), :data:`OUTLET` = 4,
:data:`FREE_SURFACE` = 5.
"""

from __future__ import annotations

import math
import signal
from typing import Iterable, Sequence

import numpy as np

from .particles import ParticleMesh, boundary_edges_of, signed_areas

__all__ = ["AXIS", "WALL", "BOTTOM", "FLOOR", "OUTLET", "FREE_SURFACE",
           "rectangle", "silo_fill", "column", "mill_charge", "mill_charge_outline", "polygon"]

AXIS = 1
WALL = 2
BOTTOM = 3
FLOOR = BOTTOM
OUTLET = 4
FREE_SURFACE = 5


def _rank(comm) -> int:
    if comm is None:
        from mpi4py import MPI
        comm = MPI.COMM_WORLD
    return comm.rank


def _import_gmsh():
    # gmsh.py resets SIGINT to SIG_DFL at import (and restores it only in finalize): keep Python's
    # KeyboardInterrupt handling intact for callers that import us but never mesh.
    old = signal.getsignal(signal.SIGINT)
    import gmsh
    if old is not None:
        signal.signal(signal.SIGINT, old)
    return gmsh


def _set_options(gmsh) -> None:
    opts = {
        "General.Terminal": 0,
        "General.Verbosity": 0,
        "General.NumThreads": 1,
        "Mesh.MaxNumThreads1D": 1,
        "Mesh.MaxNumThreads2D": 1,
        "Mesh.Algorithm": 6,                    # Frontal-Delaunay
        "Mesh.ElementOrder": 1,
        "Mesh.RecombineAll": 0,
        "Mesh.SecondOrderLinear": 0,
        "Mesh.MeshSizeExtendFromBoundary": 0,   # the background field alone sets the size
        "Mesh.MeshSizeFromPoints": 0,
        "Mesh.MeshSizeFromCurvature": 0,
        "Mesh.RandomSeed": 1,
        "Mesh.Smoothing": 1,
    }
    for k, v in opts.items():
        try:
            gmsh.option.setNumber(k, v)
        except Exception:  # pragma: no cover - option missing in this gmsh version
            pass


def _as_features(fine_near) -> tuple[list[tuple[float, float]], list[tuple[tuple[float, float], tuple[float, float]]]]:
    """Split ``fine_near`` into points ``(x, y)`` and segments ``((x0, y0), (x1, y1))``."""
    pts, segs = [], []
    for item in fine_near or ():
        a = np.asarray(item, dtype=np.float64)
        if a.shape == (2,):
            pts.append((float(a[0]), float(a[1])))
        elif a.shape == (2, 2):
            segs.append(((float(a[0, 0]), float(a[0, 1])), (float(a[1, 0]), float(a[1, 1]))))
        else:
            raise ValueError(f"fine_near entries are points (x, y) or segments ((x0, y0), (x1, y1)), got {item!r}")
    return pts, segs


def polygon(vertices: Sequence[Sequence[float]], markers: Sequence[int], size: float, *,
            fine_size: float | None = None, fine_near: Iterable | None = None,
            fine_distance: float = 0.0, transition: float | None = None,
            holes: Sequence[Sequence[Sequence[float]]] = (), hole_marker: int = FREE_SURFACE,
            comm=None, name: str = "polygon") -> ParticleMesh:
    """Mesh the counter-clockwise polygon ``vertices`` (side ``i`` joins vertex ``i`` to ``i+1``
    and carries ``markers[i]``); the general builder behind :func:`rectangle`, :func:`silo_fill`
    and :func:`column`. ``holes``: polygons (either orientation) cut out of it, inside it and apart from each
    other, their sides marked ``hole_marker``.

    ``fine_near`` lists points ``(x, y)`` and/or segments ``((x0, y0), (x1, y1))``: the size is
    ``fine_size`` within ``fine_distance`` of them and grows linearly to ``size`` over
    ``transition`` (default ``10 * fine_size``).  Every vertex becomes a mesh node.
    """
    v = np.asarray(vertices, dtype=np.float64).reshape(-1, 2)
    mk = np.asarray(markers, dtype=np.int32).reshape(-1)
    if v.shape[0] < 3 or mk.shape[0] != v.shape[0]:
        raise ValueError("need >= 3 vertices and one marker per side")
    if not size > 0:
        raise ValueError(f"size must be positive, got {size}")
    closed = np.vstack([v, v[:1]])
    if 0.5 * np.sum(closed[:-1, 0] * closed[1:, 1] - closed[1:, 0] * closed[:-1, 1]) <= 0:
        raise ValueError("polygon vertices must run counter-clockwise")
    hole_vertices = [np.asarray(h, dtype=np.float64).reshape(-1, 2) for h in holes]
    if any(h.shape[0] < 3 for h in hole_vertices):
        raise ValueError("every hole needs >= 3 vertices")
    if _rank(comm) != 0:
        return ParticleMesh.empty()
    pts_f, segs_f = _as_features(fine_near)
    if fine_size is not None and not (0 < fine_size <= size):
        raise ValueError(f"fine_size must be in (0, size], got {fine_size}")
    if fine_size is not None and transition is None:
        transition = 10.0 * fine_size

    gmsh = _import_gmsh()
    gmsh.initialize([], readConfigFiles=False)
    try:
        _set_options(gmsh)
        gmsh.model.add(name)
        surf, sides, fpts, fcurves = _add_geometry(gmsh, v, mk, hole_vertices, hole_marker, size, pts_f, segs_f)
        _set_size_field(gmsh.model.mesh.field, size, fine_size, fine_distance, transition, fpts, fcurves)
        gmsh.model.mesh.generate(2)
        xy, tri, side_of = _read_mesh(gmsh, surf, sides)
    finally:
        gmsh.finalize()
    return _particle_mesh(xy, tri, side_of)


def _add_geometry(gmsh, v, mk, hole_vertices, hole_marker, size, pts_f, segs_f):
    """The polygon, its holes and the size features in gmsh's geo kernel, with a physical group per side marker
    and one for the surface; returns (surface tag, sides as (curve, start, end, start point tag, marker), feature
    point tags, feature curve tags)."""
    geo = gmsh.model.geo
    ptags = [geo.addPoint(x, y, 0.0, size) for x, y in v]
    n = len(ptags)
    ctags = [geo.addLine(ptags[i], ptags[(i + 1) % n]) for i in range(n)]
    loop = geo.addCurveLoop(ctags)
    hole_loops, hole_sides = [], []          # hole sides: (curve tag, start, end) for the snapping in _read_mesh
    for hv in hole_vertices:
        htags = [geo.addPoint(x, y, 0.0, size) for x, y in hv]
        k = len(htags)
        curves = [geo.addLine(htags[i], htags[(i + 1) % k]) for i in range(k)]
        hole_loops.append(geo.addCurveLoop(curves))
        hole_sides += [(curves[i], hv[i], hv[(i + 1) % k], htags[i]) for i in range(k)]
    surf = geo.addPlaneSurface([loop, *hole_loops])

    # features for the Distance field: reuse polygon vertices/sides that coincide
    def point_tag(x, y):
        hit = np.nonzero((v[:, 0] == x) & (v[:, 1] == y))[0]
        return ptags[int(hit[0])] if hit.size else geo.addPoint(x, y, 0.0, size)

    fpts = [point_tag(x, y) for x, y in pts_f]
    fcurves = []
    for (a, b) in segs_f:
        ta, tb = point_tag(*a), point_tag(*b)
        same = [ctags[i] for i in range(n)
                if {ptags[i], ptags[(i + 1) % n]} == {ta, tb}]
        fcurves.append(same[0] if same else geo.addLine(ta, tb))
    geo.synchronize()
    curve_marker = [(ctags[i], int(mk[i])) for i in range(n)] + [(c, int(hole_marker)) for c, *_ in hole_sides]
    for m in sorted({marker for _, marker in curve_marker}):
        gmsh.model.addPhysicalGroup(1, [c for c, marker in curve_marker if marker == m], m)
    gmsh.model.addPhysicalGroup(2, [surf], 1)
    sides = [(ctags[i], v[i], v[(i + 1) % n], ptags[i], int(mk[i])) for i in range(n)]
    sides += [(c, a, b, t, int(hole_marker)) for c, a, b, t in hole_sides]
    return surf, sides, fpts, fcurves


def _set_size_field(field, size, fine_size, fine_distance, transition, fpts, fcurves) -> None:
    """gmsh's background size: ``fine_size`` within ``fine_distance`` of the features, growing linearly to
    ``size`` over ``transition``; ``size`` everywhere without a fine size or features."""
    if fine_size is not None and (fpts or fcurves):
        dist = field.add("Distance")
        if fpts:
            field.setNumbers(dist, "PointsList", fpts)
        if fcurves:
            field.setNumbers(dist, "CurvesList", fcurves)
            field.setNumber(dist, "NumPointsPerCurve", 200)
        thr = field.add("Threshold")
        field.setNumber(thr, "InField", dist)
        field.setNumber(thr, "SizeMin", float(fine_size))
        field.setNumber(thr, "SizeMax", float(size))
        field.setNumber(thr, "DistMin", float(fine_distance))
        field.setNumber(thr, "DistMax", float(fine_distance + transition))
        bg = thr
    else:
        bg = field.add("MathEval")
        field.setString(bg, "F", repr(float(size)))
    field.setAsBackgroundMesh(bg)


def _read_mesh(gmsh, surf, sides):
    """The generated mesh: node coordinates (N, 2) with the side nodes snapped exactly onto their sides, the
    triangles (rows into them) and {sorted node pair: marker} of the side edges."""
    tags, coords, _ = gmsh.model.mesh.getNodes()
    tags = np.asarray(tags, dtype=np.int64)
    xy = np.asarray(coords, dtype=np.float64).reshape(-1, 3)[:, :2].copy()
    lookup = np.full(tags.max() + 1, -1, dtype=np.int64)
    lookup[tags] = np.arange(tags.size)

    # snap nodes that lie on a side exactly onto it (gmsh's parametric nodes may be off by ulps)
    for curve, p0, p1, _, _ in sides:
        ntags, _, _ = gmsh.model.mesh.getNodes(1, curve, includeBoundary=True)
        rows = lookup[np.asarray(ntags, dtype=np.int64)]
        d = p1 - p0
        t = np.clip(((xy[rows] - p0) @ d) / (d @ d), 0.0, 1.0)
        xy[rows] = p0 + t[:, None] * d
        xy[rows[t == 0.0]] = p0
        xy[rows[t == 1.0]] = p1
    for _, p0, _, vertex, _ in sides:        # vertices exactly
        ntags, _, _ = gmsh.model.mesh.getNodes(0, vertex)
        xy[lookup[np.asarray(ntags, dtype=np.int64)]] = p0

    etypes, _, enodes = gmsh.model.mesh.getElements(2, surf)
    if list(etypes) != [2]:
        raise RuntimeError(f"gmsh produced element types {list(etypes)}, expected only 3-node triangles")
    tri = lookup[np.asarray(enodes[0], dtype=np.int64)].reshape(-1, 3)

    side_of = {}
    for curve, _, _, _, marker in sides:
        et, _, en = gmsh.model.mesh.getElements(1, curve)
        for typ, nodes in zip(et, en):
            if typ != 1:
                raise RuntimeError(f"unexpected 1-D element type {typ}")
            e = np.sort(lookup[np.asarray(nodes, dtype=np.int64)].reshape(-1, 2), axis=1)
            for a, b in e:
                side_of[(int(a), int(b))] = marker
    return xy, tri, side_of


def _particle_mesh(xy, tri, side_of) -> ParticleMesh:
    """The nodes the triangles use, in gmsh order, counter-clockwise triangles and the marked boundary edges."""
    used = np.unique(tri)
    renum = np.full(xy.shape[0], -1, dtype=np.int64)
    renum[used] = np.arange(used.size)
    points = xy[used]
    tri = renum[tri]
    neg = signed_areas(points, tri) < 0
    tri[neg] = tri[neg][:, [0, 2, 1]]
    edges = boundary_edges_of(tri)
    inv = {}
    for (a, b), m in side_of.items():
        if renum[a] >= 0 and renum[b] >= 0:
            ra, rb = int(renum[a]), int(renum[b])
            inv[(min(ra, rb), max(ra, rb))] = m
    try:
        marks = np.array([inv[(min(a, b), max(a, b))] for a, b in edges], dtype=np.int32)
    except KeyError as exc:  # pragma: no cover - would mean a non-conforming gmsh mesh
        raise RuntimeError(f"boundary edge {exc} is on no polygon side") from None
    return ParticleMesh(points=points, triangles=tri, boundary_edges=edges,
                        boundary_markers=marks, particle_id=np.arange(points.shape[0], dtype=np.int64))


def rectangle(width: float, height: float, size: float, *, fine_size: float | None = None,
              fine_near: Iterable | None = None, origin: Sequence[float] = (0.0, 0.0),
              fine_distance: float = 0.0, transition: float | None = None, comm=None) -> ParticleMesh:
    """The rectangle ``[x0, x0 + width] × [y0, y0 + height]``, size ``size``, ``fine_size`` near
    the points (or segments) in ``fine_near``.

    Markers: left :data:`AXIS`, right :data:`WALL`, bottom :data:`BOTTOM`, top :data:`FREE_SURFACE`.
    """
    x0, y0 = float(origin[0]), float(origin[1])
    x1, y1 = x0 + float(width), y0 + float(height)
    return polygon([(x0, y0), (x1, y0), (x1, y1), (x0, y1)], [BOTTOM, WALL, FREE_SURFACE, AXIS], size,
                   fine_size=fine_size, fine_near=fine_near, fine_distance=fine_distance,
                   transition=transition, comm=comm, name="rectangle")


#: default grading of :func:`silo_fill`, in multiples of the outlet radius: the size is
#: ``fine_size`` within ``SILO_FINE_DISTANCE * outlet_radius`` of the outlet and grows linearly to
#: ``size`` over a further ``SILO_TRANSITION * outlet_radius``.  Chosen so the paper's silo
#: (R 2.1, H 6.4, r_o 0.24, size 0.1, fine 0.025; a target of ~6,250 nodes) gives 6,292 nodes:
#: a fully fine zone of radius 1.44 around the outlet, coarse from 2.52 on.  (The bulk alone at
#: size 0.1 is only ~1,630 nodes, so a ~10 × fine_size grading gives ~2,500 nodes.)
SILO_FINE_DISTANCE = 6.0
SILO_TRANSITION = 4.5


def silo_fill(radius: float, fill_height: float, outlet_radius: float, size: float, fine_size: float, *,
              fine_distance: float | None = None, transition: float | None = None, comm=None) -> ParticleMesh:
    """The granular fill of a flat-bottomed silo in the ``(r, z)`` half-plane.

    The domain is ``[0, radius] × [0, fill_height]``; the outlet is ``0 ≤ r ≤ outlet_radius`` at
    ``z = 0`` and a node sits exactly at ``(outlet_radius, 0)``.  The size is ``fine_size`` within
    ``fine_distance`` of the outlet (the edge point and the outlet segment) and grows linearly to
    ``size`` over ``transition``; defaults ``SILO_FINE_DISTANCE * outlet_radius`` and
    ``SILO_TRANSITION * outlet_radius``.

    Markers: :data:`AXIS` (r = 0), :data:`WALL` (r = radius), :data:`BOTTOM`
    (outlet_radius ≤ r ≤ radius), :data:`OUTLET` (0 ≤ r ≤ outlet_radius), :data:`FREE_SURFACE` (top).
    """
    R, H, ro = float(radius), float(fill_height), float(outlet_radius)
    if not (0.0 < ro < R and H > 0.0):
        raise ValueError(f"need 0 < outlet_radius < radius and fill_height > 0, got {R=}, {H=}, {ro=}")
    if fine_distance is None:
        fine_distance = SILO_FINE_DISTANCE * ro
    if transition is None:
        transition = SILO_TRANSITION * ro
    return polygon([(0.0, 0.0), (ro, 0.0), (R, 0.0), (R, H), (0.0, H)],
                   [OUTLET, BOTTOM, WALL, FREE_SURFACE, AXIS], size,
                   fine_size=fine_size, fine_near=[(ro, 0.0), ((0.0, 0.0), (ro, 0.0))],
                   fine_distance=fine_distance, transition=transition, comm=comm, name="silo_fill")


def column(width: float, height: float, size: float, *, comm=None) -> ParticleMesh:
    """A granular column ``[0, width] × [0, height]`` against a wall (or the axis) at ``x = 0``.

    Markers: :data:`AXIS` left, :data:`FLOOR` bottom, :data:`FREE_SURFACE` top and right side.
    """
    W, H = float(width), float(height)
    return polygon([(0.0, 0.0), (W, 0.0), (W, H), (0.0, H)], [FLOOR, FREE_SURFACE, FREE_SURFACE, AXIS], size,
                   comm=comm, name="column")


def _drum_boundary_radius(phi: np.ndarray, radius: float, lifter_angles: np.ndarray, lifter_radius: float) -> np.ndarray:
    """Distance from the drum's centre to the edge of its free region along the ray at angle ``phi``: the shell
    ``radius``, or the near side of a lifter disc (radius ``lifter_radius``, centred on the shell) the ray meets."""
    rho = np.full(phi.shape, float(radius))
    for angle in lifter_angles:
        offset = np.angle(np.exp(1j * (phi - angle)))
        s = np.sin(offset)
        hits = (np.abs(offset) < 0.5 * np.pi) & (np.abs(s) * radius <= lifter_radius)
        near = radius * np.cos(offset) - np.sqrt(np.clip(lifter_radius ** 2 - (radius * s) ** 2, 0.0, None))
        rho = np.where(hits, np.minimum(rho, near), rho)
    return rho


def mill_charge_outline(radius: float, filling: float, lifters: int, lifter_diameter: float, size: float, *,
                        phase: float = 0.0, surface=None, extra_area: float = 0.0) -> tuple[np.ndarray, np.ndarray,
                                                                                          float]:
    """The charge of a mill at rest: the free region of the drum (shell of ``radius`` minus ``lifters`` discs of
    ``lifter_diameter`` centred on the shell at angles ``phase + 2πk/N``, centre at the origin) below a level
    free surface ``y = level``, with ``level`` chosen so that the charge's area is ``filling · π radius²`` (the
    bulk volume over the drum's internal volume, the mill engineer's J).

    Returns the counter-clockwise outline (vertices about ``size`` apart along the drum, the lifters' arcs
    pushed out by their sagitta so that no chord enters a lifter), one marker per side (:data:`FREE_SURFACE`
    everywhere: the whole boundary is in contact with the turning drum, and a marker change would make two
    corners the remesher never moves, which end up side by side as the charge turns, leaving a sliver element
    that shrinks the adaptive Δt) and ``level`` (m). ``surface``, optional ``points -> (signed
    distance, normal)`` of the actual free region (a drum with filleted lifters, `tools.Drum.evaluate`): outline
    points outside it are moved onto it. ``extra_area`` (m²) is added to the area below the level (the rods'
    holes that :func:`mill_charge` cuts out, so that the sand still fills ``filling``).
    """
    R, h = float(radius), float(size)
    if not 0.0 < filling < 1.0:
        raise ValueError(f"filling must lie in (0, 1), got {filling}")
    lifter_radius = 0.5 * float(lifter_diameter)
    angles = float(phase) + 2.0 * np.pi * np.arange(int(lifters)) / max(int(lifters), 1)
    # Chords of length h cut into a circle of radius r by h²/(8r): sample lifters that much larger.
    lifter_sampled = lifter_radius + h * h / (8.0 * lifter_radius) if lifters else 0.0
    phi = np.linspace(-0.5 * np.pi, 1.5 * np.pi, 20001)
    rho = _drum_boundary_radius(phi, R, angles[:int(lifters)], lifter_sampled) if lifters else np.full(phi.shape, R)
    curve = np.column_stack([rho * np.cos(phi), rho * np.sin(phi)])
    if surface is not None:
        distance, normal = surface(curve)[:2]
        curve = curve + np.clip(-distance, 0.0, None)[:, None] * normal

    def below(level):
        """Dense outline of the free region below `level`, CCW from its left to its right end, then the chord."""
        inside = curve[:, 1] < level
        ends = np.flatnonzero(np.diff(inside.astype(int)))
        if ends.size != 2:
            raise ValueError(f"the level surface y = {level:.4g} m must cut the drum's outline twice, "
                             f"it cuts it {ends.size} times (a lifter at the surface?)")
        points = [curve[k] + (level - curve[k, 1]) / (curve[k + 1, 1] - curve[k, 1]) * (curve[k + 1] - curve[k])
                  for k in ends]
        # phi runs from −π/2 CCW: the charge is the wrap-around run from the second crossing to the first.
        run = np.concatenate([curve[ends[1] + 1:], curve[:ends[0] + 1]])
        return np.vstack([points[1], run, points[0]])

    def area(poly):
        x, y = poly[:, 0], poly[:, 1]
        return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))

    target = float(filling) * np.pi * R * R + float(extra_area)
    low, high = -R * (1.0 - 1e-9), R * (1.0 - 1e-9)
    for _ in range(60):
        level = 0.5 * (low + high)
        if area(below(level)) < target:
            low = level
        else:
            high = level
    dense = below(level)
    # Resample the drum side about h apart, keeping the lifters' kinks (where the outline leaves the shell).
    step = np.hypot(*np.diff(dense, axis=0).T)
    arc = np.concatenate([[0.0], np.cumsum(step)])
    on_shell = np.abs(np.hypot(dense[:, 0], dense[:, 1]) - R) < 1e-6 * R
    kinks = np.flatnonzero(np.diff(on_shell.astype(int))) + 1
    breaks = np.unique(np.concatenate([[0], kinks, [dense.shape[0] - 1]]))
    keep = []
    for a, b in zip(breaks[:-1], breaks[1:]):
        pieces = max(1, int(round((arc[b] - arc[a]) / h)))
        keep.extend(np.searchsorted(arc, np.linspace(arc[a], arc[b], pieces + 1)[:-1]).tolist())
    keep = np.unique(np.concatenate([keep, [dense.shape[0] - 1]])).astype(int)
    outline = dense[keep]
    return outline, np.full(outline.shape[0], FREE_SURFACE, dtype=np.int32), float(level)


def rod_hole(radius: float, size: float) -> np.ndarray:
    """The polygon cut out of the charge for a rod of ``radius``: about ``size``-long sides (at least 8), its
    vertices on the rod's circle, where the nodal contact sees them (vertices pushed out to make the sides
    tangent would leave the nodes a gap, and the rod sinks until two of them touch: 0.8 mm for r = 15 mm and
    10 mm sides, measured). CCW, centred at 0."""
    sides = max(8, int(math.ceil(2.0 * math.pi * radius / size)))
    angle = 2.0 * np.pi * np.arange(sides) / sides
    return radius * np.column_stack([np.cos(angle), np.sin(angle)])


def polygon_area(poly: np.ndarray) -> float:
    """Signed area of a polygon (positive counter-clockwise), m²."""
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def place_rods(outline: np.ndarray, radii: Sequence[float], clearance: float) -> np.ndarray:
    """Centres ``(len(radii), 2)`` for rods inside the charge ``outline``: every rod at least ``clearance`` from
    the outline and from every other rod, the largest first, each at the free candidate nearest the charge's
    centroid (a hexagonal grid of candidates, ``clearance/2`` apart). Deterministic.

    Raises:
        ValueError: when the rods do not fit.
    """
    from matplotlib.path import Path as MplPath

    radii = np.asarray(radii, dtype=float)
    lo, hi = outline.min(axis=0), outline.max(axis=0)
    pitch = 0.5 * clearance
    rows = np.arange(lo[1], hi[1], pitch * math.sqrt(3.0) / 2.0)
    columns = np.arange(lo[0], hi[0], pitch)
    grid = np.concatenate([np.column_stack([columns + (k % 2) * pitch / 2, np.full(columns.size, y)])
                           for k, y in enumerate(rows)])
    grid = grid[MplPath(outline).contains_points(grid)]
    a, b = outline, np.roll(outline, -1, axis=0)
    ab = b - a
    t = np.clip(np.einsum("ijk,jk->ij", grid[:, None, :] - a[None], ab) / np.einsum("ij,ij->i", ab, ab), 0.0, 1.0)
    to_outline = np.hypot(*(grid[:, None, :] - a[None] - t[..., None] * ab[None]).transpose(2, 0, 1)).min(axis=1)
    centroid = outline.mean(axis=0)
    order = np.argsort(np.hypot(*(grid - centroid).T), kind="stable")
    grid, to_outline = grid[order], to_outline[order]
    centres = np.full((radii.size, 2), np.nan)
    placed = []
    for k in np.argsort(-radii, kind="stable"):
        free = to_outline >= radii[k] + clearance
        for j in placed:
            free &= np.hypot(*(grid - centres[j]).T) >= radii[k] + radii[j] + clearance
        if not free.any():
            raise ValueError(f"the rods do not fit in the charge: rod {k + 1} of {radii.size} (radius "
                             f"{radii[k]:g} m) finds no place {clearance:g} m clear of the others and the surface")
        centres[k] = grid[np.argmax(free)]
        placed.append(k)
    return centres


def mill_charge(radius: float, filling: float, lifters: int, lifter_diameter: float, size: float, *,
                phase: float = 0.0, surface=None, rods: Sequence[float] = (), rod_clearance: float | None = None,
                comm=None) -> tuple[ParticleMesh, float, np.ndarray]:
    """The mill charge of :func:`mill_charge_outline` meshed at ``size``, with a hole (:func:`rod_hole`) for
    every rod of radius in ``rods`` placed by :func:`place_rods` (``rod_clearance``, default 2 sizes, from the
    surface and each other); the sand's area stays ``filling · π radius²``. Returns the particles (empty off
    rank 0), the level of the free surface (m) and the rods' centres ``(len(rods), 2)``."""
    holes = [rod_hole(r, size) for r in rods]
    outline, markers, level = mill_charge_outline(radius, filling, lifters, lifter_diameter, size, phase=phase,
                                                  surface=surface, extra_area=sum(map(polygon_area, holes)))
    clearance = 2.0 * size if rod_clearance is None else float(rod_clearance)
    centres = place_rods(outline, rods, clearance) if len(rods) else np.empty((0, 2))
    particles = polygon(outline, markers, size, holes=[c + h for c, h in zip(centres, holes)], comm=comm,
                        name="mill_charge")
    return particles, level, centres
