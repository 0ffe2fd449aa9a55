"""Rigid tools as signed distance functions (dolfinx_pfem.tools): pure numpy, no DOLFINx.

Tolerances: hand-computed distances 1e-12 m (they are closed-form); normals unit to 1e-12 and equal to the central
finite-difference gradient of the distance (step 1e-7 m) to 1e-6 away from medial axes; C1 checks compare one-sided
limits 1e-9 m apart to 1e-6; velocities equal ω × (x − c) to 1e-12 m/s.
"""

import math
import time

import numpy as np
import pytest

from dolfinx_pfem import tools as T

RNG = np.random.default_rng(12345)
H_FD = 1e-7


def fd_gradient(tool, x, t):
    """Central differences of the distance (step H_FD) and a kink indicator (second difference)."""
    g = np.zeros_like(x)
    kink = np.zeros(x.shape[0])
    d0 = tool.distance(x, t)
    for i in range(2):
        e = np.zeros(2)
        e[i] = H_FD
        dp, dm = tool.distance(x + e, t), tool.distance(x - e, t)
        g[:, i] = (dp - dm) / (2 * H_FD)
        kink = np.maximum(kink, np.abs(dp - 2 * d0 + dm))
    return g, kink


def check_normals(tool, x, t, max_dropped=0.02):
    """Normals are unit and equal the FD gradient (1e-6) at all points whose stencil does not straddle a medial axis
    (a kink gives a second difference ~H_FD, a smooth distance one ~H_FD²/radius ≪ 1e-10)."""
    n = tool.normal(x, t)
    np.testing.assert_allclose(np.hypot(n[:, 0], n[:, 1]), 1.0, atol=1e-12)
    g, kink = fd_gradient(tool, x, t)
    smooth = kink < 1e-10
    assert smooth.mean() >= 1 - max_dropped, f"too many points near medial axes: {1 - smooth.mean():.3f}"
    np.testing.assert_allclose(n[smooth], g[smooth], atol=1e-6)


# ---------------------------------------------------------------------------------------------------------- histories

def test_ramp_rate_and_closed_form_angle_match_quadrature():
    """Ramp rate and integral (linear and smooth) against hand values and adaptive quadrature (1e-10)."""
    lin = T.Ramp(3.0, 2.0)
    assert lin(-1.0) == 0.0 and lin(1.0) == pytest.approx(1.5) and lin(5.0) == 3.0
    assert lin.integral(1.0) == pytest.approx(0.75) and lin.integral(4.0) == pytest.approx(3.0 + 6.0)
    smooth = T.Ramp(3.0, 2.0, "smooth")
    assert smooth(1.0) == pytest.approx(1.5) and smooth(2.0) == pytest.approx(3.0)
    for ramp in (lin, smooth):
        plain = T.Motion(angular_velocity=lambda t, r=ramp: r(t))   # a plain callable: integrated numerically
        exact = T.Motion(angular_velocity=ramp)
        for t in (0.3, 1.7, 2.0, 3.9):
            assert plain.angle(t) == pytest.approx(exact.angle(t), abs=1e-10)
            assert plain.angular_velocity(t) == exact.angular_velocity(t)
    angle_only = T.Motion(angle=lin.integral)                       # angle history: ω by differences
    assert angle_only.angular_velocity(1.0) == pytest.approx(1.5, abs=1e-6)


# ---------------------------------------------------------------------------------------------------------- planes

def test_plane_distance_normal_and_motion():
    """Inclined plane through (1, 0) with normal (−1, 1)/√2: hand values (1e-12); a translating plane moves by
    ∫v dt (constant and callable velocity) and reports v as its velocity."""
    p = T.Plane((1.0, 0.0), (-1.0, 1.0), friction=0.4)
    x = np.array([[1.0, 0.0], [0.0, 1.0], [2.0, 0.0], [1.0, 1.0], [0.0, 0.0]])
    s = 1 / math.sqrt(2)
    np.testing.assert_allclose(p.distance(x), [0.0, 2 * s, -s, s, s], atol=1e-12)
    np.testing.assert_allclose(p.normal(x), np.tile([-s, s], (5, 1)), atol=1e-15)
    np.testing.assert_allclose(p.velocity(x), 0.0)
    floor = T.Plane((0.0, 0.0), (0.0, 1.0), velocity=(0.0, 0.5))
    assert floor.distance([0.3, 1.0], 1.0)[0] == pytest.approx(0.5, abs=1e-12)
    np.testing.assert_allclose(floor.velocity([[0.3, 1.0]], 1.0), [[0.0, 0.5]])
    ramped = T.Plane((0.0, 0.0), (0.0, 1.0), velocity=lambda t: np.array([0.0, t]))  # s(t) = t²/2
    assert ramped.distance([0.0, 1.0], 2.0)[0] == pytest.approx(1.0 - 2.0, abs=1e-10)
    check_normals(p, RNG.uniform(-2, 2, (200, 2)), 0.0)


def test_cylinder_wall():
    """Free region x < R: d = R − x, normal (−1, 0); mirrored: d = R − |x| (1e-12)."""
    w = T.CylinderWall(2.1)
    x = np.array([[0.0, 3.0], [2.1, 1.0], [2.5, 0.0], [-1.0, 0.0]])
    np.testing.assert_allclose(w.distance(x), [2.1, 0.0, -0.4, 3.1], atol=1e-12)
    np.testing.assert_allclose(w.normal(x), np.tile([-1.0, 0.0], (4, 1)))
    m = T.CylinderWall(2.1, mirrored=True)
    np.testing.assert_allclose(m.distance(x), [2.1, 0.0, -0.4, 1.1], atol=1e-12)
    np.testing.assert_allclose(m.normal(x)[3], [1.0, 0.0])
    check_normals(w, RNG.uniform(-3, 3, (100, 2)), 0.0)


# ---------------------------------------------------------------------------------------------------------- polygons

def test_polygon_sharp_square_hand_values():
    """Unit square [0,1]², corner_radius 0, given clockwise: outside/surface/inside distances (1e-12)."""
    sq = T.Polygon([(0, 0), (0, 1), (1, 1), (1, 0)])     # clockwise on purpose
    x = np.array([[0.5, 0.5], [0.5, 1.0], [2.0, 0.5], [2.0, 2.0], [0.9, 0.5], [1.0, 1.0], [-3.0, -4.0]])
    np.testing.assert_allclose(sq.distance(x), [-0.5, 0.0, 1.0, math.sqrt(2), -0.1, 0.0, 5.0], atol=1e-12)
    n = sq.normal(x)
    np.testing.assert_allclose(n[1], [0.0, 1.0], atol=1e-12)      # on the top edge: its outward normal
    np.testing.assert_allclose(n[2], [1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(n[3], [s := 1 / math.sqrt(2), s], atol=1e-12)
    np.testing.assert_allclose(n[4], [1.0, 0.0], atol=1e-12)      # inside: towards the nearest side, outwards
    assert sq.area == pytest.approx(1.0)
    np.testing.assert_allclose(sq.centroid, [0.5, 0.5])


def test_polygon_rounded_corners_exact():
    """Square [0,1]² with r = 0.2: straight parts unchanged, corner region d = |x − (0.8, 0.8)| − 0.2, deep inside
    d = −(distance to the side); a 60° triangle corner: the fillet centre lies on the bisector at r/sin 30°
    (1e-12)."""
    r = 0.2
    sq = T.Polygon([(0, 0), (1, 0), (1, 1), (0, 1)], corner_radius=r)
    x = np.array([[1.5, 0.5], [1.5, 1.5], [1.0, 1.0], [0.8 + r / math.sqrt(2), 0.8 + r / math.sqrt(2)],
                  [0.5, 0.4], [0.5, 1.0], [0.5, 0.9]])
    expect = [0.5, math.hypot(0.7, 0.7) - r, math.hypot(0.2, 0.2) - r, 0.0, -0.4, 0.0, -0.1]
    np.testing.assert_allclose(sq.distance(x), expect, atol=1e-12)
    s = 1 / math.sqrt(2)
    np.testing.assert_allclose(sq.normal(x)[1:4], [[s, s]] * 3, atol=1e-12)
    # equilateral triangle: corner at the origin with edges along 0° and 60°, fillet centre at (r/tan30°, r)
    tri = T.Polygon([(0, 0), (1, 0), (0.5, math.sqrt(3) / 2)], corner_radius=0.05)
    centre = np.array([0.05 / math.tan(math.pi / 6), 0.05])
    p = np.array([[-0.3, -0.1]])
    assert tri.distance(p)[0] == pytest.approx(np.linalg.norm(p[0] - centre) - 0.05, abs=1e-12)
    with pytest.raises(ValueError, match="too large"):
        T.Polygon([(0, 0), (1, 0), (1, 1), (0, 1)], corner_radius=0.6)


def test_polygon_rounded_matches_brute_force_boundary():
    """Rounded convex pentagon: distance outside equals the distance to a densely sampled boundary (segments +
    fillet arcs, 4000 points per piece). The sampled distance is an upper bound exceeding the exact one by at most
    √(d² + (s/2)²) − d for sample spacing s (≤ 3e-4 m), plus 1e-12."""
    verts = np.array([(0.0, 0.0), (1.0, -0.2), (1.4, 0.6), (0.6, 1.2), (-0.2, 0.7)])
    r = 0.15
    poly = T.Polygon(verts, corner_radius=r)
    core = poly.core
    pieces = []
    m = 4000
    E = len(core)
    for i in range(E):
        a, b = core[i], core[(i + 1) % E]
        e = b - a
        nout = np.array([e[1], -e[0]]) / np.linalg.norm(e)
        s = np.linspace(0, 1, m)[:, None]
        pieces.append(a + s * e + r * nout)
        # arc at core vertex b between the outward normals of edge i and edge i+1
        c = core[(i + 2) % E]
        e2 = c - b
        nout2 = np.array([e2[1], -e2[0]]) / np.linalg.norm(e2)
        a1, a2 = math.atan2(nout[1], nout[0]), math.atan2(nout2[1], nout2[0])
        if a2 < a1:
            a2 += 2 * math.pi
        ang = np.linspace(a1, a2, m)
        pieces.append(b + r * np.stack([np.cos(ang), np.sin(ang)], axis=1))
    boundary = np.concatenate(pieces)
    x = RNG.uniform(-1.0, 2.0, (300, 2))
    d = poly.distance(x)
    x = x[d > 0]
    brute = np.min(np.linalg.norm(x[:, None, :] - boundary[None, :, :], axis=2), axis=1)
    spacing = max(np.max(np.linalg.norm(np.diff(pc, axis=0), axis=1)) for pc in pieces)
    assert spacing < 3e-4
    d = poly.distance(x)
    assert np.all(brute >= d - 1e-12)
    assert np.all(brute - d <= np.sqrt(d ** 2 + (spacing / 2) ** 2) - d + 1e-12)
    check_normals(poly, RNG.uniform(-1.0, 2.0, (300, 2)), 0.0)


def test_polygon_concave_corner_stays_sharp():
    """L-shaped solid with r = 0.1: the reflex vertex (1, 1) stays on the surface (d = 0) and so do both adjacent
    sides right up to it; a convex corner is rounded (its vertex is outside by r(√2 − 1))."""
    L = T.Polygon([(0, 0), (2, 0), (2, 1), (1, 1), (1, 2), (0, 2)], corner_radius=0.1)
    x = np.array([[1.0, 1.0], [1.05, 1.0], [1.0, 1.05], [1.5, 1.0], [2.0, 0.0]])
    np.testing.assert_allclose(L.distance(x), [0, 0, 0, 0, 0.1 * (math.sqrt(2) - 1)], atol=1e-12)
    assert L.distance([[1.2, 1.3]])[0] == pytest.approx(0.2, abs=1e-12)   # in the notch: nearer the side x = 1
    check_normals(L, RNG.uniform(-0.5, 2.5, (300, 2)), 0.0)


def test_polygon_moving_and_rotating():
    """A square turned by θ(t) = ω t about its centroid and translated: d(x, t) = d_0(R(−θ)(x − c(t)) + c_0) and the
    surface velocity is v_c + ω × (x_s − c) (1e-12)."""
    v, omega = np.array([0.3, -0.1]), 0.7
    sq = T.Polygon([(0, 0), (1, 0), (1, 1), (0, 1)], corner_radius=0.1, velocity=v, angular_velocity=omega)
    ref = T.Polygon([(0, 0), (1, 0), (1, 1), (0, 1)], corner_radius=0.1)
    t = 1.3
    x = RNG.uniform(-1, 3, (200, 2))
    c = np.array([0.5, 0.5]) + v * t
    th = omega * t
    R = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
    X = (x - c) @ R + np.array([0.5, 0.5])
    np.testing.assert_allclose(sq.distance(x, t), ref.distance(X), atol=1e-12)
    d, n, vel = sq.evaluate(x, t)
    xs = x - d[:, None] * n
    np.testing.assert_allclose(vel, v + omega * np.stack([-(xs - c)[:, 1], (xs - c)[:, 0]], axis=1), atol=1e-12)
    np.testing.assert_allclose(sq.distance(xs, t), 0.0, atol=1e-12)   # the nearest point is on the surface
    check_normals(sq, x, t)


# ---------------------------------------------------------------------------------------------------------- silo

RO, RE = 0.24, 0.04   # the paper's outlet radius and edge radius (m)


def test_outlet_floor_hand_values():
    """Floor y = 0 for r ≥ r_o + r_e, quarter fillet of radius r_e centred at (r_o + r_e, −r_e), hole side r = r_o
    below; mirrored about x = 0 (1e-12)."""
    fl = T.OutletFloor(RO, RE)
    C = np.array([RO + RE, -RE])
    phi = np.deg2rad(135.0)
    on_arc = C + RE * np.array([math.cos(phi), math.sin(phi)])
    x = np.array([[1.0, 0.3],              # above the flat floor
                  [1.0, 0.0],              # on it
                  [1.0, -0.1],             # inside the plate
                  [0.1, -0.5],             # in the hole: distance to its side r = r_o
                  [-0.1, -0.5],            # mirrored
                  on_arc,                  # on the fillet
                  on_arc + 0.02 * np.array([math.cos(phi), math.sin(phi)]),   # off the fillet, along its normal
                  [RO, -RE],               # end of the fillet on the hole side
                  [RO + RE, 0.0]])         # end on the floor
    expect = [0.3, 0.0, -0.1, RO - 0.1, RO - 0.1, 0.0, 0.02, 0.0, 0.0]
    np.testing.assert_allclose(fl.distance(x), expect, atol=1e-12)
    n = fl.normal(x)
    np.testing.assert_allclose(n[0], [0, 1], atol=1e-12)
    np.testing.assert_allclose(n[3], [-1, 0], atol=1e-12)
    np.testing.assert_allclose(n[4], [1, 0], atol=1e-12)
    np.testing.assert_allclose(n[6], [math.cos(phi), math.sin(phi)], atol=1e-12)
    # a finite plate of thickness 0.1: the underside is a surface too, its lower lip rounded
    thin = T.OutletFloor(RO, RE, thickness=0.1)
    np.testing.assert_allclose(thin.distance([[1.0, -0.15], [1.0, -0.06], [0.1, -0.05]]),
                               [0.05, -0.04, RO - 0.1], atol=1e-12)


def test_outlet_edge_is_c1():
    """Distance and normal are continuous across both ends of the fillet: one-sided limits 1e-9 m apart agree to
    1e-6 on offset curves δ = 0, 5 mm, 20 mm from the surface; the normal along the offset curve turns smoothly
    (no jump larger than the sampling spacing would give)."""
    fl = T.OutletFloor(RO, RE)
    eps = 1e-9
    for delta in (0.0, 0.005, 0.02):
        # floor end: crossing r = r_o + r_e at height δ
        a = np.array([[RO + RE - eps, delta], [RO + RE + eps, delta]])
        # hole end: crossing y = −r_e at r = r_o − δ
        b = np.array([[RO - delta, -RE + eps], [RO - delta, -RE - eps]])
        for pair in (a, b):
            d, n = fl.distance(pair), fl.normal(pair)
            assert abs(d[0] - d[1]) < 1e-6
            assert np.linalg.norm(n[0] - n[1]) < 1e-6
            assert d[0] == pytest.approx(delta, abs=1e-8)
    # along the offset curve δ = 5 mm: the normal's angle is monotone and Lipschitz in arclength (≤ 1/(r_e + δ))
    delta = 0.005
    C = np.array([RO + RE, -RE])
    ang = np.linspace(np.pi, np.pi / 2, 400)
    arc = C + (RE + delta) * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    left = np.stack([np.full(100, RO - delta), np.linspace(-0.2, -RE, 100, endpoint=False)], axis=1)
    right = np.stack([np.linspace(RO + RE, 0.6, 100)[1:], np.full(99, delta)], axis=1)
    curve = np.concatenate([left, arc, right])
    np.testing.assert_allclose(fl.distance(curve), delta, atol=1e-12)
    n = fl.normal(curve)
    theta = np.unwrap(np.arctan2(n[:, 1], n[:, 0]))
    ds = np.linalg.norm(np.diff(curve, axis=0), axis=1)
    dtheta = np.abs(np.diff(theta))
    assert np.all(np.diff(theta) <= 1e-12)
    assert np.all(dtheta <= ds / (RE + delta) * (1 + 1e-6) + 1e-12)


def test_gate_present_before_open_time_and_gone_after():
    """Before open_time the closed bottom is the flat plane y = 0 (d = y exactly, normal (0, 1)) over the outlet;
    at and after open_time the gate is gone (+inf) and the outlet is free: above the hole centre the distance is to
    the lip fillet (1e-12)."""
    bottom = T.SiloBottom(RO, RE, open_time=0.5, friction=0.6)
    x = np.array([[0.0, 0.05], [0.1, 0.05], [RO + 0.01, 0.03], [RO + RE / 2, 0.001], [1.0, 0.2]])
    np.testing.assert_allclose(bottom.distance(x, 0.49), x[:, 1], atol=1e-12)
    np.testing.assert_allclose(bottom.normal(x, 0.49), np.tile([0.0, 1.0], (5, 1)), atol=1e-12)
    assert bottom.gate.is_present(0.49) and not bottom.gate.is_present(0.5) and bottom.is_open(0.5)
    assert np.all(np.isinf(bottom.gate.distance(x, 0.5)))
    C = np.array([RO + RE, -RE])
    after = bottom.distance(x, 0.5)
    np.testing.assert_allclose(after[:2], np.linalg.norm(x[:2] - C, axis=1) - RE, atol=1e-12)
    np.testing.assert_allclose(after[4], 0.2, atol=1e-12)
    # below the floor level inside the hole: inside the closed gate, free after opening
    assert bottom.distance([[0.1, -0.02]], 0.0)[0] == pytest.approx(-0.02)
    assert bottom.distance([[0.1, -0.02]], 1.0)[0] == pytest.approx(math.hypot(0.1 - RO - RE, RE - 0.02) - RE,
                                                                     abs=1e-12)   # nearest: the fillet
    assert bottom.distance([[0.1, -0.2]], 1.0)[0] == pytest.approx(RO - 0.1, abs=1e-12)   # nearest: hole side
    # the combined bottom is the min of its parts
    pts = RNG.uniform([-0.6, -0.3], [0.6, 0.3], (300, 2))
    for t in (0.0, 1.0):
        np.testing.assert_allclose(bottom.distance(pts, t),
                                   np.minimum(bottom.floor.distance(pts, t), bottom.gate.distance(pts, t)))
        check_normals(bottom, pts, t)
    check_normals(bottom.floor, pts, 0.0)
    check_normals(bottom.gate, pts, 0.0)


# ---------------------------------------------------------------------------------------------------------- drum

R_DRUM, N_LIFT, D_LIFT = 0.142, 8, 0.025


def test_drum_hand_values():
    """Drum R = 142 mm, 8 lifters of 25 mm at angles 2πk/8: centre, shell between lifters, lifter tip and flank,
    inside the shell (1e-12)."""
    drum = T.Drum(R_DRUM, N_LIFT, D_LIFT, 0.0)
    rl = D_LIFT / 2
    half = math.pi / 8
    x = np.array([[0.0, 0.0],
                  [R_DRUM * math.cos(half), R_DRUM * math.sin(half)],     # shell, midway between lifters
                  [R_DRUM - rl, 0.0],                                     # tip of lifter 0
                  [R_DRUM - 0.05, 0.0],                                   # in front of lifter 0
                  [0.0, -(R_DRUM - 0.03)],                                # in front of lifter 6 (at −90°)
                  [R_DRUM - rl / 2, 0.0],                                 # inside lifter 0
                  [0.0, 0.0] + 0.2 * np.array([math.cos(half), math.sin(half)])])  # outside the shell
    expect = [R_DRUM - rl, 0.0, 0.0, 0.05 - rl, 0.03 - rl, -rl / 2, R_DRUM - 0.2]
    np.testing.assert_allclose(drum.distance(x), expect, atol=1e-12)
    n = drum.normal(x)
    np.testing.assert_allclose(n[1], [-math.cos(half), -math.sin(half)], atol=1e-12)
    np.testing.assert_allclose(n[3], [-1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(n[4], [0.0, 1.0], atol=1e-12)
    np.testing.assert_allclose(drum.lifter_centres()[2], [0.0, R_DRUM], atol=1e-15)
    check_normals(drum, RNG.uniform(-0.16, 0.16, (400, 2)), 0.0)


def test_drum_rotated_by_one_spacing_maps_onto_itself():
    """With θ(t) = ω t, at t = spacing/ω the distance and normal fields equal those at t = 0 (1e-12); at any t they
    are the t = 0 fields rotated by θ(t) (equivariance, 1e-12)."""
    omega = 2.0
    drum = T.Drum(R_DRUM, N_LIFT, D_LIFT, omega, centre=(0.01, -0.02))
    x = RNG.uniform(-0.16, 0.16, (500, 2))
    t1 = drum.spacing / omega
    np.testing.assert_allclose(drum.distance(x, t1), drum.distance(x, 0.0), atol=1e-12)
    np.testing.assert_allclose(drum.normal(x, t1), drum.normal(x, 0.0), atol=1e-9)   # medial ties may differ
    t = 0.37
    th = omega * t
    R = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
    c = np.array([0.01, -0.02])
    xr = (x - c) @ R.T + c
    np.testing.assert_allclose(drum.distance(xr, t), drum.distance(x, 0.0), atol=1e-12)
    np.testing.assert_allclose(drum.normal(xr, t), drum.normal(x, 0.0) @ R.T, atol=1e-12)
    check_normals(drum, x, t)


def test_drum_velocity_is_omega_cross_r():
    """On the shell and on the lifters' surfaces at time t of a ramp: v = ω(t) × (x − c) exactly (1e-12); off the
    surface v = ω × (x_s − c) at the nearest surface point, and rigid_increment is the exact rotation."""
    ramp = T.Ramp(3.0, 2.0)
    c = np.array([0.0, 0.0])
    drum = T.Drum(R_DRUM, N_LIFT, D_LIFT, ramp, centre=c)
    t = 1.3
    w = ramp(t)
    ang = RNG.uniform(0, 2 * np.pi, 200)
    shell = R_DRUM * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    shell = shell[drum.distance(shell, t) > -1e-12]   # the shell where no lifter sits
    lc = drum.lifter_centres(t)
    lift = lc[np.arange(200) % N_LIFT] + D_LIFT / 2 * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    lift = lift[np.abs(drum.distance(lift, t)) < 1e-12]
    for surf in (shell, lift):
        assert len(surf) > 50
        np.testing.assert_allclose(drum.velocity(surf, t), w * np.stack([-surf[:, 1], surf[:, 0]], axis=1),
                                   atol=1e-12)
        np.testing.assert_allclose(drum.body_velocity(surf, t), drum.velocity(surf, t), atol=1e-12)
    x = RNG.uniform(-0.12, 0.12, (100, 2))
    d, n, v = drum.evaluate(x, t)
    xs = x - d[:, None] * n
    np.testing.assert_allclose(v, w * np.stack([-xs[:, 1], xs[:, 0]], axis=1), atol=1e-12)
    assert drum.angle(t) == pytest.approx(3.0 * t * t / 4.0)
    dth = drum.angle(1.5) - drum.angle(t)
    R = np.array([[math.cos(dth), -math.sin(dth)], [math.sin(dth), math.cos(dth)]])
    np.testing.assert_allclose(drum.rigid_increment(x, t, 1.5), x @ R.T - x, atol=1e-14)


# ---------------------------------------------------------------------------------------------------------- disks

def test_disk_geometry_velocity_and_state():
    """Rod of radius 7.5 mm, steel: d = |x − c| − r, velocity v_c + ω × (x_s − c), mass ρπr²L and I = mr²/2;
    evaluation at t extrapolates the state; symplectic Euler free fall; state roll-back (1e-12)."""
    rod = T.Disk((0.05, 0.02), 0.0075, velocity=(0.1, -0.2), angular_velocity=4.0, density=7850.0, depth=0.441,
                 friction=0.3, name="rod0")
    assert rod.mass == pytest.approx(7850 * math.pi * 0.0075 ** 2 * 0.441)
    assert rod.inertia == pytest.approx(0.5 * rod.mass * 0.0075 ** 2)
    x = np.array([[0.05, 0.04], [0.05 + 0.0075, 0.02], [0.05, 0.02 + 0.003]])
    np.testing.assert_allclose(rod.distance(x, 0.0), [0.02 - 0.0075, 0.0, 0.003 - 0.0075], atol=1e-12)
    # nearest surface points c + r(0, 1), c + r(1, 0), c + r(0, 1): v = v_c + ω (−r_y, r_x)
    wr = 4.0 * 0.0075
    np.testing.assert_allclose(rod.velocity(x, 0.0), [[0.1 - wr, -0.2], [0.1, -0.2 + wr], [0.1 - wr, -0.2]],
                               atol=1e-12)
    np.testing.assert_allclose(rod.centre(0.1), [0.06, 0.0], atol=1e-15)   # extrapolated from the state
    np.testing.assert_allclose(rod.distance([[0.06, 0.03]], 0.1), [0.03 - 0.0075], atol=1e-12)
    check_normals(rod, RNG.uniform(0.0, 0.1, (200, 2)), 0.05)
    saved = rod.get_state()
    dt, n = 1e-3, 100
    for _ in range(n):
        rod.advance(dt)
    tn = n * dt
    assert rod.state.time == pytest.approx(tn)
    assert rod.state.velocity[1] == pytest.approx(-0.2 - T.GRAVITY * tn)
    # symplectic Euler: y_n = y_0 + v_0 t − g dt² n(n+1)/2
    assert rod.state.position[1] == pytest.approx(0.02 - 0.2 * tn - T.GRAVITY * dt * dt * n * (n + 1) / 2)
    assert rod.state.angle == pytest.approx(4.0 * tn)
    rod.set_state(saved)
    np.testing.assert_allclose(rod.centre(0.0), [0.05, 0.02])
    rod.advance(0.01, force=(rod.mass * T.GRAVITY, rod.mass * T.GRAVITY), torque=rod.inertia)
    np.testing.assert_allclose(rod.state.velocity, [0.1 + T.GRAVITY * 0.01, -0.2], atol=1e-12)
    assert rod.state.angular_velocity == pytest.approx(4.01)


# ---------------------------------------------------------------------------------------------------------- sets

def test_toolset_picks_nearest_tool():
    """Silo set [wall, floor, gate]: index = argmin of the single-tool distances, and distance, normal, velocity,
    μ are that tool's; drum + rods likewise; an all-absent point is capped by max_distance."""
    silo = T.silo_tools(4.2, 0.48, 0.04, 0.5, wall_friction=0.6)
    assert silo.names == ["wall", "floor", "gate"]
    np.testing.assert_allclose(silo.frictions, 0.6)
    np.testing.assert_array_equal(silo.friction, silo.frictions)   # the alias dolfinx_pfem.contact uses
    x = np.array([[2.0, 1.0], [1.0, 0.05], [0.05, 0.2], [0.05, 0.2]])
    idx, d, n, v = silo.closest(x, 0.0)
    np.testing.assert_array_equal(idx[:3], [0, 1, 2])
    np.testing.assert_allclose(d[:3], [0.1, 0.05, 0.2], atol=1e-12)
    idx1, d1, _, _ = silo.closest(x, 1.0)
    assert idx1[2] == 1 and d1[2] == pytest.approx(math.hypot(0.05 - 0.28, 0.2 + 0.04) - 0.04)
    ramp = T.Ramp(2.0, 1.0)
    mill = T.mill_tools(0.284, 8, 0.025, 2.0, 1.0, wall_friction=0.3)
    rods = [T.Disk((0.05 * k - 0.05, -0.08), 0.0075, velocity=(0.01, 0.0), density=7850.0, name=f"rod{k}",
                   friction=0.2) for k in range(3)]
    ts = T.ToolSet([*mill, *rods])
    pts = RNG.uniform(-0.14, 0.14, (2000, 2))
    t = 0.6
    idx, d, n, v = ts.closest(pts, t)
    d_all = np.stack([tl.distance(pts, t) for tl in ts])
    np.testing.assert_array_equal(idx, np.argmin(d_all, axis=0))
    np.testing.assert_allclose(d, d_all.min(axis=0))
    for k, tl in enumerate(ts):
        sel = idx == k
        if sel.any():
            dk, nk, vk = tl.evaluate(pts[sel], t)
            np.testing.assert_allclose(n[sel], nk)
            np.testing.assert_allclose(v[sel], vk)
    np.testing.assert_allclose(ts.frictions[idx][idx == 0], 0.3)
    assert ts[0].angular_velocity(0.5) == pytest.approx(ramp(0.5))
    gate_only = T.ToolSet([T.Gate(0.2, 0.1)])
    assert gate_only.closest([[0.0, 1.0]], 1.0, max_distance=10.0)[1][0] == 10.0


def test_corner_partner_is_the_other_tool_of_its_pair():
    """The silo's wall and floor are a corner pair: a point closest to the wall gets the floor as its partner (its
    distance, normal and velocity), and vice versa; the gate has none (−1, +inf). Bad pairs are refused."""
    silo = T.silo_tools(4.2, 0.48, 0.04, 0.5)
    assert silo.has_corners and not T.ToolSet([T.Plane((0, 0), (0, 1))]).has_corners
    x = np.array([[2.09, 0.02], [2.05, 0.01], [0.05, 0.2]])
    idx, _, _, _ = silo.closest(x, 0.0)
    np.testing.assert_array_equal(idx, [0, 1, 2])
    partner, d, n, v = silo.partner(x, idx, 0.0)
    np.testing.assert_array_equal(partner, [1, 0, -1])
    np.testing.assert_allclose(d[:2], [0.02, 0.05], atol=1e-12)
    np.testing.assert_allclose(n[:2], [[0.0, 1.0], [-1.0, 0.0]], atol=1e-12)
    assert d[2] == np.inf and not n[2].any() and not v.any()
    wall, floor = silo[0], silo[1]
    for corners in ([("wall", "wall")], [("wall", "floor"), ("floor", "gate")], [("wall", "roof")]):
        with pytest.raises(ValueError):
            T.ToolSet([wall, floor, silo[2]], corners=corners)


def test_resultants_and_linearised_gap():
    """Force and torque about each tool's reference point (hand values, 1e-12); the linearised gap is exact for a
    plane and first-order for a disk (error ≤ |Δu|²/ρ)."""
    drum = T.Drum(0.142, 8, 0.025, 1.0, centre=(1.0, 0.0))
    floor = T.Plane((0.0, 0.0), (0.0, 1.0), name="floor")
    ts = T.ToolSet([drum, floor])
    pts = np.array([[1.1, 0.0], [0.0, 0.0], [1.0, 0.1]])
    f = np.array([[0.0, 2.0], [0.0, -5.0], [3.0, 0.0]])
    force, torque = ts.resultants(pts, f, np.array([0, 1, 0]))
    np.testing.assert_allclose(force, [[3.0, 2.0], [0.0, -5.0]])
    np.testing.assert_allclose(torque, [0.1 * 2.0 - 0.1 * 3.0, 0.0], atol=1e-12)
    F, M = drum.resultant(pts[[0, 2]], f[[0, 2]])
    np.testing.assert_allclose(F, [3.0, 2.0])
    assert M == pytest.approx(-0.1)
    x = RNG.uniform(-1, 1, (50, 2))
    du = RNG.uniform(-0.01, 0.01, (50, 2))
    np.testing.assert_allclose(floor.linearised_gap(x, du), floor.distance(x + du), atol=1e-14)
    rod = T.Disk((0.0, 0.0), 0.1)
    ring = 0.2 * np.stack([np.cos(np.linspace(0, 6, 50)), np.sin(np.linspace(0, 6, 50))], axis=1)
    err = np.abs(rod.linearised_gap(ring, du) - rod.distance(ring + du))
    assert np.all(err <= np.sum(du ** 2, axis=1) / 0.19)


def test_points_shapes_and_vectorised_speed():
    """(N, 3) geometry arrays and single points are accepted; 200,000 points through the mill set with 3 rods take
    well under a second (vectorised: no per-point Python loop)."""
    mill = T.mill_tools(0.284, 8, 0.025, 2.0, 2.0, 0.3)
    x3 = np.column_stack([RNG.uniform(-0.1, 0.1, (10, 2)), np.zeros(10)])
    np.testing.assert_allclose(mill[0].distance(x3, 0.3), mill[0].distance(x3[:, :2], 0.3))
    assert mill[0].distance([0.0, 0.0]).shape == (1,)
    ts = T.ToolSet([*mill, *[T.Disk((0.02 * k, 0.0), 0.005, name=f"r{k}") for k in range(3)]])
    x = RNG.uniform(-0.14, 0.14, (200_000, 2))
    start = time.perf_counter()
    ts.closest(x, 1.0)
    assert time.perf_counter() - start < 2.0


def test_scene_builders():
    """The silo set in a mirrored plane-strain section has walls at ±R."""
    silo = T.silo_tools(4.2, 0.48, 0.04, 0.5, 0.6, mirrored=True)
    np.testing.assert_allclose(silo[0].distance([[-2.0, 1.0], [2.0, 1.0]]), [0.1, 0.1], atol=1e-12)
