"""Data transfer of the PFEM remesh (step 3 of `PfemDomain.remesh`), numpy/scipy only (no DOLFINx).

Between an *old* :class:`~.particles.ParticleMesh` (the material's triangles moved with the
nodes) and the *new* one produced by the remesh pass:

- **Nodal data** (P1: velocity, pressure, ...) — :func:`transfer_nodal`.  Particles present in
  both meshes (matched by ``particle_id``) keep their own values bit for bit; new particles get
  the P1 interpolant of the old field at their position.  A new particle outside the old mesh
  (inserted on a boundary edge that moved, moved by smoothing, ...) takes, by default
  (``outside="nearest"``), the P1 value at the *closest point of the old mesh* — which lies on an
  old boundary edge, so it is the edge's linear interpolant at the foot of the perpendicular (the
  barycentric clamp onto the closest triangle); ``outside="extrapolate"`` instead evaluates the
  closest boundary triangle's linear polynomial at the point (reproduces linear fields exactly,
  may leave the old range).  A kept particle that moved (smoothing) keeps its value by default;
  ``moved="interpolate"`` re-interpolates it at its new position.
- **Cell data** (DG0: stress 4-vectors, plastic multiplier, plastic factor) —
  :func:`transfer_cells` with ``method``:

  ``"containing_cell"``
      each new cell takes the value of the old cell containing its centroid (the closest old cell
      if the centroid is outside the old mesh).  Keeps values exactly (no new extrema, a 0/1
      field stays 0/1), does not conserve ∫ field dV.
  ``"projection"``
      the L2 projection of the old piecewise-constant field onto the new cells, by exact
      triangle–triangle intersection (vectorised Sutherland–Hodgman on candidate pairs):
      ``v_j = Σ_i |T_j ∩ S_i| v_i / Σ_i |T_j ∩ S_i|`` with ``|·|`` the area or, axisymmetric, the
      volume ``2π ∫ r dA``.  Where both meshes cover the same region ∫ field dV is preserved to
      round-off; values are convex combinations (no overshoot) but sharp fronts smear.
  ``"sampled"``
      a cheap non-conservative approximation of the projection: each new cell is split into
      ``samples²`` congruent sub-triangles whose centroids are located in the old mesh and
      averaged with the sub-triangle's exact area (or ``∫ r dA``) as weight.

  All three return convex combinations of old values, so bounds (``0 < α ≤ 1``, ``Δλ ≥ 0``)
  hold and, the yield surface being convex, an averaged admissible stress is admissible (it may
  fall strictly inside: averaging two on-yield stresses un-yields the mix).  The transfer is
  componentwise in the stored (xx, yy, zz, xy) / (rr, zz, θθ, rz) frame.

  Measured (``tests/test_transfer.py``, oblique 0/1 band sent 20 times A → B → A between gmsh
  meshes of sizes 0.05 / 0.043): containing cell — integral +0.2 % (reached after the first
  round trip, then fixed), max stays 1, nothing smeared; projection — integral to 1e-16, L2 norm
  −4.7 % / −23 % after 1 / 20 round trips, max 0.89 after 20; sampled — integral −7.8 % after
  20.  Cost on ~57k cells of a PFEM-like remesh (80 % of the cells unchanged): containing cell
  ~0.08 s, projection ~0.16 s; with no cell unchanged ~0.2 s and ~1 s.
- **Smearing metrics** — :func:`smearing` (integral, L2 norm, extrema, pointwise deviation).

Helpers exposed for the remesher and diagnostics: :func:`locate_points`,
:func:`interpolate_p1`, :func:`overlap_matrix`.

Everything is vectorised: candidate (point, triangle) and (triangle, triangle) pairs come from
k-d trees over the triangles' enclosing discs (bucketed by disc radius so graded meshes stay
cheap), then exact tests run on the pair arrays.
"""

from __future__ import annotations

import numpy as np
from scipy import sparse
from scipy.spatial import cKDTree

from .particles import ParticleMesh, boundary_edges_of

__all__ = ["CELL_METHODS", "locate_points", "interpolate_p1", "transfer_nodal", "transfer_cells",
           "overlap_matrix", "smearing"]

#: names accepted by :func:`transfer_cells`
CELL_METHODS = ("containing_cell", "projection", "sampled")

#: barycentric tolerance of point location (a point is inside if every coordinate ≥ -tol)
LOCATE_TOL = 1e-10
#: pairs processed per chunk in :func:`overlap_matrix` (small chunks stay in cache: ~2× faster)
_CHUNK = 8192


# ============================================================================ geometric kernels
def _as_2d(values, n, what):
    v = np.asarray(values, dtype=np.float64)
    squeeze = v.ndim == 1
    v = v.reshape(v.shape[0], -1) if v.ndim else v.reshape(1, 1)
    if v.shape[0] != n:
        raise ValueError(f"{what} has {v.shape[0]} rows, expected {n}")
    return v, squeeze


def _discs(points, triangles):
    """Centroid and enclosing radius (max centroid-vertex distance) of each triangle."""
    v = points[triangles]                                   # (M, 3, 2)
    c = v.mean(axis=1)
    r = np.sqrt(((v - c[:, None, :]) ** 2).sum(axis=2).max(axis=1))
    return c, r


def _size_buckets(r, factor=2.0):
    """Bucket index of each radius (geometric buckets of ratio ``factor``)."""
    if r.size == 0:
        return np.zeros(0, np.int64)
    rmin = max(float(r[r > 0].min()) if np.any(r > 0) else 1.0, 1e-300)
    return np.floor(np.log(np.maximum(r, rmin) / rmin) / np.log(factor)).astype(np.int64)


def _disc_pairs(ca, ra, cb, rb):
    """All pairs ``(i, j)`` with ``|ca_i − cb_j| ≤ ra_i + rb_j`` (a small relative slack added).

    Both sets are bucketed by radius; each bucket pair is one ``sparse_distance_matrix`` call with
    the bucket pair's maximum radius sum, then the exact per-pair test is applied.
    """
    slack = 1e-9 * max(float(np.max(ra, initial=0.0)), float(np.max(rb, initial=0.0)), 1e-300)
    ba, bb = _size_buckets(ra), _size_buckets(rb)
    out_i, out_j = [], []
    groups_a = [np.flatnonzero(ba == k) for k in np.unique(ba)]
    groups_b = [np.flatnonzero(bb == k) for k in np.unique(bb)]
    trees_b = [(g, cKDTree(cb[g]), float(rb[g].max())) for g in groups_b]
    for ga in groups_a:
        ta, rmax_a = cKDTree(ca[ga]), float(ra[ga].max())
        for gb, tb, rmax_b in trees_b:
            m = ta.sparse_distance_matrix(tb, rmax_a + rmax_b + slack, output_type="ndarray")
            if m.size == 0:
                continue
            i, j = ga[m["i"]], gb[m["j"]]
            keep = m["v"] <= ra[i] + rb[j] + slack
            out_i.append(i[keep])
            out_j.append(j[keep])
    if not out_i:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    return np.concatenate(out_i), np.concatenate(out_j)


def _barycentric(points, triangles, cells, xy):
    """Barycentric coordinates ``(P, 3)`` of ``xy[p]`` in triangle ``cells[p]`` (unclamped)."""
    v = points[triangles[cells]]                            # (P, 3, 2)
    a, b, c = v[:, 0], v[:, 1], v[:, 2]
    det = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    det = np.where(det != 0.0, det, np.finfo(float).tiny)
    dx, dy = xy[:, 0] - a[:, 0], xy[:, 1] - a[:, 1]
    l1 = (dx * (c[:, 1] - a[:, 1]) - dy * (c[:, 0] - a[:, 0])) / det
    l2 = ((b[:, 0] - a[:, 0]) * dy - (b[:, 1] - a[:, 1]) * dx) / det
    return np.stack([1.0 - l1 - l2, l1, l2], axis=1)


def _closest_boundary(mesh: ParticleMesh, xy):
    """Closest point of the mesh's boundary to each ``xy``.

    Returns ``edges (E, 2)``, ``owner (E,)`` (the triangle of each boundary edge), and per query
    point the edge row, the parameter ``t ∈ [0, 1]`` of the foot along it and the distance.
    Exact: the k nearest edge midpoints are tested, ``k`` doubling for the points whose answer is
    not yet certified (distance to the k-th midpoint minus half the longest edge ≥ best distance).
    """
    edges, owner = boundary_edges_of(mesh.triangles, return_triangle=True)
    p0, p1 = mesh.points[edges[:, 0]], mesh.points[edges[:, 1]]
    mid, d = 0.5 * (p0 + p1), p1 - p0
    dd = np.maximum((d ** 2).sum(axis=1), np.finfo(float).tiny)
    half = 0.5 * float(np.sqrt(dd.max()))
    tree = cKDTree(mid)
    n, ne = xy.shape[0], edges.shape[0]
    best_e = np.zeros(n, np.int64)
    best_t = np.zeros(n)
    best_d = np.full(n, np.inf)
    todo = np.arange(n)
    k = min(8, ne)
    while todo.size:
        dm, em = tree.query(xy[todo], k=k)
        dm, em = dm.reshape(todo.size, k), em.reshape(todo.size, k)
        q = xy[todo][:, None, :]
        t = np.clip(((q - p0[em]) * d[em]).sum(axis=2) / dd[em], 0.0, 1.0)
        foot = p0[em] + t[..., None] * d[em]
        dist = np.sqrt(((q - foot) ** 2).sum(axis=2))
        j = np.argmin(dist, axis=1)
        r = np.arange(todo.size)
        best_e[todo], best_t[todo], best_d[todo] = em[r, j], t[r, j], dist[r, j]
        if k >= ne:
            break
        todo = todo[dm[:, -1] - half < best_d[todo]]
        k = min(2 * k, ne)
    return edges, owner, best_e, best_t, best_d


def locate_points(mesh: ParticleMesh, xy, tol: float = LOCATE_TOL):
    """Triangle of ``mesh`` containing each point and its barycentric coordinates.

    Works for non-convex meshes and tolerates overlapping or degenerate triangles (the candidate
    with the largest minimum barycentric coordinate wins, so a point on a shared edge gets one of
    the two triangles).

    Returns ``cells (P,) int64`` (``-1`` outside the mesh) and ``bary (P, 3)`` (rows of
    ``cells == -1`` are ``nan``).
    """
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    npts = xy.shape[0]
    cells = np.full(npts, -1, np.int64)
    bary = np.full((npts, 3), np.nan)
    if npts == 0 or mesh.num_triangles == 0:
        return cells, bary
    c, r = _discs(mesh.points, mesh.triangles)
    ip, it = _disc_pairs(xy, np.zeros(npts), c, r)
    if ip.size == 0:
        return cells, bary
    lam = _barycentric(mesh.points, mesh.triangles, it, xy[ip])
    score = lam.min(axis=1)
    order = np.lexsort((-score, ip))                        # per point, best score first
    ip, it, lam, score = ip[order], it[order], lam[order], score[order]
    first = np.flatnonzero(np.r_[True, ip[1:] != ip[:-1]])
    ok = score[first] >= -tol
    sel = first[ok]
    cells[ip[sel]] = it[sel]
    bary[ip[sel]] = lam[sel]
    return cells, bary


def _p1_weights(mesh: ParticleMesh, xy, outside: str):
    """Nodes ``(P, 3)`` and weights ``(P, 3)`` of the P1 evaluation at ``xy``, the old cell used
    ``(P,)``, the mask of points found outside the mesh and their distances to it."""
    if outside not in ("nearest", "extrapolate"):
        raise ValueError(f"outside must be 'nearest' or 'extrapolate', got {outside!r}")
    cells, bary = locate_points(mesh, xy)
    out = cells < 0
    nodes = np.zeros((xy.shape[0], 3), np.int64)
    w = np.zeros((xy.shape[0], 3))
    nodes[~out] = mesh.triangles[cells[~out]]
    w[~out] = bary[~out]
    dist = np.zeros(int(out.sum()))
    if np.any(out):
        edges, owner, e, t, dist = _closest_boundary(mesh, xy[out])
        cells[out] = owner[e]
        if outside == "nearest":
            a, b = edges[e, 0], edges[e, 1]
            nodes[out] = np.stack([a, b, a], axis=1)
            w[out] = np.stack([1.0 - t, t, np.zeros_like(t)], axis=1)
        else:
            nodes[out] = mesh.triangles[owner[e]]
            w[out] = _barycentric(mesh.points, mesh.triangles, owner[e], xy[out])
    return nodes, w, cells, out, dist


def interpolate_p1(mesh: ParticleMesh, values, xy, *, outside: str = "nearest"):
    """Evaluate the P1 field ``values (N, k)`` (or ``(N,)``) of ``mesh`` at the points ``xy``.

    Points outside the mesh: ``outside="nearest"`` takes the value at the closest point of the
    mesh (on a boundary edge); ``"extrapolate"`` evaluates the closest boundary triangle's linear
    polynomial at the point.
    """
    v, squeeze = _as_2d(values, mesh.num_points, "values")
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    if xy.shape[0] == 0:
        res = np.zeros((0, v.shape[1]))
    else:
        if mesh.num_triangles == 0:
            raise ValueError("cannot interpolate from a mesh without triangles")
        nodes, w, _, _, _ = _p1_weights(mesh, xy, outside)
        res = np.einsum("pj,pjk->pk", w, v[nodes])
    return res[:, 0] if squeeze else res


# ============================================================================ nodal transfer
def transfer_nodal(old: ParticleMesh, old_values, new: ParticleMesh, *, outside: str = "nearest",
                   moved: str = "keep", return_info: bool = False):
    """Nodal (P1) data of the new mesh: ``(N_new, k)`` (or ``(N_new,)`` for 1-D input).

    Rows of ``new`` whose ``particle_id`` exists in ``old`` copy their old row exactly (the
    particle keeps its own velocity, pressure, ...); the others get :func:`interpolate_p1` of the
    old field at their position (``outside`` as there).  ``moved="interpolate"`` also
    re-interpolates kept particles whose position changed (e.g. moved by smoothing; bitwise
    comparison); the default ``"keep"`` lets them keep their value wherever they went.

    With ``return_info`` also returns ``{"kept", "interpolated", "moved", "outside",
    "max_outside_distance"}`` (``moved``: kept particles whose position changed, whichever
    option; ``outside``: interpolated points outside the old mesh, and their largest distance).
    """
    if moved not in ("keep", "interpolate"):
        raise ValueError(f"moved must be 'keep' or 'interpolate', got {moved!r}")
    v, squeeze = _as_2d(old_values, old.num_points, "old_values")
    ids = old.particle_id
    order = np.argsort(ids, kind="stable")
    sid = ids[order]
    if sid.size > 1 and np.any(sid[1:] == sid[:-1]):
        raise ValueError("old particle ids are not unique")
    found = np.zeros(new.num_points, bool)
    src = np.zeros(new.num_points, np.int64)
    if sid.size:
        pos = np.minimum(np.searchsorted(sid, new.particle_id), sid.size - 1)
        found = sid[pos] == new.particle_id
        src = order[pos]
    shifted = found & np.any(new.points != old.points[src], axis=1)
    copy = found & ~shifted if moved == "interpolate" else found
    res = np.empty((new.num_points, v.shape[1]))
    res[copy] = v[src[copy]]
    info = {"kept": int(copy.sum()), "interpolated": int((~copy).sum()), "moved": int(shifted.sum()),
            "outside": 0, "max_outside_distance": 0.0}
    if np.any(~copy):
        if old.num_triangles == 0:
            raise ValueError("new particles to interpolate but the old mesh has no triangles")
        nodes, w, _, out, dist = _p1_weights(old, new.points[~copy], outside)
        res[~copy] = np.einsum("pj,pjk->pk", w, v[nodes])
        info["outside"] = int(out.sum())
        info["max_outside_distance"] = float(dist.max(initial=0.0))
    res = res[:, 0] if squeeze else res
    return (res, info) if return_info else res


# ============================================================================ cell transfer
def _clip_triangles(sx, sy, cx, cy):
    """Sutherland–Hodgman: intersection polygons of the triangles ``(sx, sy)`` (each ``(P, 3)``)
    with the counter-clockwise triangles ``(cx, cy)``.

    Returns the vertex coordinates ``(P, n)`` of the polygons, slots past a polygon's vertex count
    repeating its first vertex (zero-length edges, harmless to the moments); an empty
    intersection gives a single repeated point.  Fixed-width arrays: each clipping stage writes
    the crossing point and the end vertex of every edge into interleaved slots, then compacts the
    kept ones with a cumulative-sum scatter (no per-row sorting).
    """
    npair = sx.shape[0]
    px, py = sx, sy
    rows = np.arange(npair)[:, None]
    for e in range(3):
        f = (e + 1) % 3
        ax, ay = cx[:, e:e + 1], cy[:, e:e + 1]
        ex, ey = cx[:, f:f + 1] - ax, cy[:, f:f + 1] - ay
        d = ex * (py - ay) - ey * (px - ax)                 # ≥ 0: left of the CCW edge (inside)
        qx, qy, dq = np.roll(px, -1, axis=1), np.roll(py, -1, axis=1), np.roll(d, -1, axis=1)
        qin = dq >= 0.0
        cross = (d >= 0.0) != qin
        t = np.where(cross, d, 0.0) / np.where(cross, d - dq, 1.0)
        n = px.shape[1]
        ox, oy = np.empty((npair, 2 * n)), np.empty((npair, 2 * n))
        keep = np.empty((npair, 2 * n), bool)
        ox[:, 0::2], oy[:, 0::2], keep[:, 0::2] = px + t * (qx - px), py + t * (qy - py), cross
        ox[:, 1::2], oy[:, 1::2], keep[:, 1::2] = qx, qy, qin
        pos = np.cumsum(keep, axis=1)
        cnt = pos[:, -1]
        m = max(int(cnt.max(initial=0)), 1)
        dest = np.where(keep, pos - 1, m)                   # dropped entries go to a spare column
        nx, ny = np.zeros((npair, m + 1)), np.zeros((npair, m + 1))
        nx[rows, dest], ny[rows, dest] = ox, oy
        pad = np.arange(m)[None, :] >= cnt[:, None]
        px = np.where(pad, nx[:, :1], nx[:, :m])
        py = np.where(pad, ny[:, :1], ny[:, :m])
    return px, py


def _polygon_moments(x, y):
    """Area and first moment ``∫ x dA`` of closed polygons ``(P, n)`` (repeated vertices allowed):
    the sums over edges of the fan triangles (origin, v_i, v_i+1)."""
    xn, yn = np.roll(x, -1, axis=1), np.roll(y, -1, axis=1)
    cr = x * yn - xn * y
    return 0.5 * cr.sum(axis=1), ((x + xn) * cr).sum(axis=1) / 6.0


def _edge_sides(ax, ay, bx, by):
    """``d[:, e, k]``: cross product of edge ``e`` of triangles ``a`` with vertex ``k`` of ``b``
    (``≥ 0``: on the inner side of the CCW edge).  Inputs ``(P, 3)``, output ``(P, 3, 3)``."""
    d = np.empty((ax.shape[0], 3, 3))
    for e in range(3):
        f = (e + 1) % 3
        d[:, e, :] = ((ax[:, f:f + 1] - ax[:, e:e + 1]) * (by - ay[:, e:e + 1])
                      - (ay[:, f:f + 1] - ay[:, e:e + 1]) * (bx - ax[:, e:e + 1]))
    return d


def _identical_cells(old: ParticleMesh, new: ParticleMesh):
    """Pairs ``(j_new, i_old)`` of triangles with the same three vertex *coordinates* (bitwise),
    in any order — in a remesh most cells survive, and they need no clipping."""
    pts = np.vstack([old.points, new.points])
    order = np.lexsort((pts[:, 1], pts[:, 0]))              # one key per distinct coordinate pair
    sp = pts[order]
    first = np.r_[True, np.any(sp[1:] != sp[:-1], axis=1)]
    key = np.empty(pts.shape[0], np.int64)
    key[order] = np.cumsum(first) - 1
    n = int(first.sum())
    if n > 2_000_000:                                   # n³ must fit in int64
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    ko = np.sort(key[:old.num_points][old.triangles], axis=1)
    kn = np.sort(key[old.num_points:][new.triangles], axis=1)
    code = lambda k: (k[:, 0] * n + k[:, 1]) * n + k[:, 2]      # noqa: E731
    _, jn, io = np.intersect1d(code(kn), code(ko), assume_unique=False, return_indices=True)
    return jn.astype(np.int64), io.astype(np.int64)


def overlap_matrix(old: ParticleMesh, new: ParticleMesh, axisymmetric: bool = False):
    """Sparse ``(M_new, M_old)`` matrix of ``|T_j ∩ S_i|``: the intersection area of new cell
    ``j`` and old cell ``i``, or with ``axisymmetric`` the volume ``2π ∫ r dA`` (``r = x``).

    Cells present in both meshes (same vertex coordinates) are paired directly with their own
    measure.  For the others: candidate pairs from enclosing discs and bounding boxes; then per
    pair the separating-axis test on the six edges drops disjoint (or only touching) pairs, a
    triangle inside the other takes its own measure exactly, and the rest are clipped (translated
    to the new cell's first vertex, for round-off).  Row sums are the parts of the new cells
    that the old mesh covers, column sums the parts of the old cells that the new mesh covers.
    Both meshes must be counter-clockwise and non-overlapping.
    """
    mn, mo = new.num_triangles, old.num_triangles
    if mn == 0 or mo == 0:
        return sparse.csr_matrix((mn, mo))
    same_n, same_o = _identical_cells(old, new)
    rest_n = np.setdiff1d(np.arange(mn), same_n, assume_unique=True)
    rest_o = np.setdiff1d(np.arange(mo), same_o, assume_unique=True)
    cn, rn = _discs(new.points, new.triangles[rest_n])
    co, ro = _discs(old.points, old.triangles[rest_o])
    jn, io = _disc_pairs(cn, rn, co, ro)
    jn, io = rest_n[jn], rest_o[io]
    vn, vo = new.points[new.triangles], old.points[old.triangles]
    lo_n, hi_n, lo_o, hi_o = vn.min(axis=1), vn.max(axis=1), vo.min(axis=1), vo.max(axis=1)
    box = np.all((lo_n[jn] <= hi_o[io]) & (lo_o[io] <= hi_n[jn]), axis=1)
    jn, io = np.r_[same_n, jn[box]], np.r_[same_o, io[box]]
    xn, yn = np.ascontiguousarray(vn[..., 0]), np.ascontiguousarray(vn[..., 1])
    xo, yo = np.ascontiguousarray(vo[..., 0]), np.ascontiguousarray(vo[..., 1])
    w = np.zeros(jn.size)
    for s in range(0, jn.size, _CHUNK):
        j, i = jn[s:s + _CHUNK], io[s:s + _CHUNK]
        ox, oy = xn[j, :1], yn[j, :1]                       # local origin: new cell's vertex 0
        nx_, ny_, sx, sy = xn[j] - ox, yn[j] - oy, xo[i] - ox, yo[i] - oy
        d_on = _edge_sides(nx_, ny_, sx, sy)                # old vertices vs new edges
        d_no = _edge_sides(sx, sy, nx_, ny_)                # new vertices vs old edges
        sep = np.any(np.all(d_on <= 0.0, axis=2), axis=1) | np.any(np.all(d_no <= 0.0, axis=2), axis=1)
        old_in = ~sep & np.all(d_on >= 0.0, axis=(1, 2))
        new_in = ~sep & ~old_in & np.all(d_no >= 0.0, axis=(1, 2))
        clip = ~(sep | old_in | new_in)
        area = np.zeros(j.size)
        mx = np.zeros(j.size)
        for mask, x, y in ((old_in, sx, sy), (new_in, nx_, ny_)):
            area[mask], mx[mask] = _polygon_moments(x[mask], y[mask])
        if np.any(clip):
            px, py = _clip_triangles(sx[clip], sy[clip], nx_[clip], ny_[clip])
            area[clip], mx[clip] = _polygon_moments(px, py)
        w[s:s + _CHUNK] = 2.0 * np.pi * (mx + ox[:, 0] * area) if axisymmetric else area
    keep = w > 0.0
    return sparse.csr_matrix((w[keep], (jn[keep], io[keep])), shape=(mn, mo))


def _cell_measure(mesh: ParticleMesh, axisymmetric: bool):
    a = mesh.areas()
    return 2.0 * np.pi * a * mesh.centroids()[:, 0] if axisymmetric else a


def _containing_cells(old: ParticleMesh, xy):
    """Old cell containing each point, or the closest old cell for points outside."""
    cells, _ = locate_points(old, xy)
    out = cells < 0
    if np.any(out):
        _, owner, e, _, _ = _closest_boundary(old, xy[out])
        cells[out] = owner[e]
    return cells, out


def _sampled(old: ParticleMesh, v, vert, n: int, axisymmetric: bool):
    """Weighted average of the old DG0 field ``v`` over the ``n²`` sub-triangle centroids of the
    regular subdivision of each triangle ``vert (M, 3, 2)``; weights: the sub-triangles' area or
    ``∫ r dA`` (exact: area × centroid r).  Returns the values and the mask of outside samples."""
    if n < 1:
        raise ValueError("samples must be >= 1")
    m = vert.shape[0]
    # barycentric sub-centroids: upward (i+1/3, j+1/3)/n, i+j ≤ n-1; downward (i+2/3, j+2/3)/n,
    # i+j ≤ n-2 — all sub-triangles have area A/n²
    up = np.array([(i, j) for i in range(n) for j in range(n - i)], float) + 1.0 / 3.0
    down = np.array([(i, j) for i in range(n) for j in range(n - i - 1)], float).reshape(-1, 2) + 2.0 / 3.0
    lam12 = np.vstack([up, down]) / n                               # (n², 2): weights of v1, v2
    lam = np.column_stack([1.0 - lam12.sum(axis=1), lam12])         # (n², 3)
    xy = np.einsum("sa,mad->msd", lam, vert).reshape(-1, 2)         # (M·n², 2)
    cells, out = _containing_cells(old, xy)
    a = vert[:, 1] - vert[:, 0], vert[:, 2] - vert[:, 0]
    area = np.abs(0.5 * (a[0][:, 0] * a[1][:, 1] - a[0][:, 1] * a[1][:, 0]))
    wts = np.repeat(area, lam.shape[0])
    if axisymmetric:
        wts = wts * xy[:, 0]
    wts = wts.reshape(m, -1)
    vals = v[cells].reshape(m, lam.shape[0], -1)
    tot = wts.sum(axis=1)
    safe = np.where(tot > 0.0, tot, 1.0)
    res = np.where((tot > 0.0)[:, None], np.einsum("ms,msk->mk", wts, vals) / safe[:, None],
                   vals.mean(axis=1))
    return res, out


def transfer_cells(old: ParticleMesh, old_cell_values, new: ParticleMesh,
                   method: str = "containing_cell", axisymmetric: bool = False, *,
                   samples: int = 3, return_info: bool = False):
    """Cellwise-constant (DG0) data of the new mesh: ``(M_new, k)`` (or ``(M_new,)``).

    ``method`` is one of :data:`CELL_METHODS` (see the module docstring).  ``axisymmetric``
    weights the projection / sampling by ``2π r`` (``r`` = first coordinate); it does not affect
    ``"containing_cell"``.  ``samples`` is the subdivision of ``"sampled"`` (``samples²`` points
    per cell).  New cells the old mesh does not cover at all (projection) take the
    containing-cell value.

    With ``return_info`` also returns a dict: ``"outside"`` (new centroids/samples outside the old
    mesh), and for the projection ``"uncovered_fraction"`` (measure of the new mesh not covered by
    the old one, relative) and ``"unused_fraction"`` (measure of the old mesh outside the new one);
    for the other two methods ``"identical"``: new cells with an old twin (same vertex
    coordinates), which copy its value without a search — what locating would give.
    """
    if method not in CELL_METHODS:
        raise ValueError(f"unknown cell transfer method {method!r}; choose from {CELL_METHODS}")
    v, squeeze = _as_2d(old_cell_values, old.num_triangles, "old_cell_values")
    mn = new.num_triangles
    info: dict = {"method": method, "outside": 0}
    if mn == 0:
        res = np.zeros((0, v.shape[1]))
    elif old.num_triangles == 0:
        raise ValueError("cannot transfer cell data from a mesh without triangles")
    elif method == "projection":
        wmat = overlap_matrix(old, new, axisymmetric)
        cover = np.asarray(wmat.sum(axis=1)).reshape(-1)
        meas_n, meas_o = _cell_measure(new, axisymmetric), _cell_measure(old, axisymmetric)
        res = np.asarray(wmat @ v)
        ok = cover > 1e-14 * np.abs(meas_n)
        res[ok] /= cover[ok, None]
        if np.any(~ok):
            cells, _ = _containing_cells(old, new.centroids()[~ok])
            res[~ok] = v[cells]
        used = np.asarray(wmat.sum(axis=0)).reshape(-1)
        info.update(outside=int((~ok).sum()),
                    uncovered_fraction=float((meas_n.sum() - cover.sum()) / meas_n.sum()),
                    unused_fraction=float((meas_o.sum() - used.sum()) / meas_o.sum()))
    else:
        # cells present in both meshes (same vertex coordinates) copy their twin: that is what
        # locating their centroid / interior samples would give, without the search
        same_n, same_o = _identical_cells(old, new)
        res = np.empty((mn, v.shape[1]))
        res[same_n] = v[same_o]
        rest = np.setdiff1d(np.arange(mn), same_n, assume_unique=True)
        info["identical"] = int(same_n.size)
        if method == "containing_cell":
            cells, out = _containing_cells(old, new.centroids()[rest])
            res[rest] = v[cells]
        else:
            res[rest], out = _sampled(old, v, new.points[new.triangles[rest]], int(samples),
                                      axisymmetric)
        info["outside"] = int(out.sum())
    res = res[:, 0] if squeeze else res
    return (res, info) if return_info else res


# ============================================================================ smearing metrics
def smearing(old: ParticleMesh, old_values, new: ParticleMesh, new_values, *,
             axisymmetric: bool = False) -> dict:
    """How much a cell transfer changed a DG0 field (per component; scalars for 1-D input).

    Keys:

    - ``integral_old``, ``integral_new``: ``∫ f dV`` on each mesh (``dV = dA`` or ``2π r dA``);
    - ``integral_rel_change``: ``(∫ f_new − ∫ f_old) / ∫ |f_old|`` (normalised by ``∫|f|`` so a
      zero-mean component such as a shear stress still gives a meaningful number);
    - ``l2_old``, ``l2_new``, ``l2_rel_change``: ``‖f‖ = (∫ f² dV)^½`` and
      ``(‖f_new‖ − ‖f_old‖)/‖f_old‖``;
    - ``max_old``, ``max_new``, ``min_old``, ``min_new``: the extrema (cellwise values);
    - ``max_deviation``: ``max_j |f_new,j − f_old(c_j)|`` at the new centroids ``c_j`` (old value
      of the containing / closest old cell), i.e. the pointwise change;
    - ``volume_old``, ``volume_new``: the two meshes' measures (scalars).
    """
    vo, squeeze = _as_2d(old_values, old.num_triangles, "old_values")
    vn, _ = _as_2d(new_values, new.num_triangles, "new_values")
    mo, mn = _cell_measure(old, axisymmetric), _cell_measure(new, axisymmetric)
    i_o, i_n = mo @ vo, mn @ vn
    abs_o = mo @ np.abs(vo)
    l2_o, l2_n = np.sqrt(mo @ vo ** 2), np.sqrt(mn @ vn ** 2)
    cells, _ = _containing_cells(old, new.centroids())
    tiny = np.finfo(float).tiny
    res = {
        "integral_old": i_o, "integral_new": i_n,
        "integral_rel_change": (i_n - i_o) / np.maximum(abs_o, tiny),
        "l2_old": l2_o, "l2_new": l2_n, "l2_rel_change": (l2_n - l2_o) / np.maximum(l2_o, tiny),
        "max_old": vo.max(axis=0), "max_new": vn.max(axis=0),
        "min_old": vo.min(axis=0), "min_new": vn.min(axis=0),
        "max_deviation": np.abs(vn - vo[cells]).max(axis=0),
    }
    if squeeze:
        res = {k: float(x[0]) for k, x in res.items()}
    res["volume_old"], res["volume_new"] = float(mo.sum()), float(mn.sum())
    return res
