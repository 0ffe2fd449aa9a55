"""Constitutive schemes and time integrators of the step: implicit Newton against Impl-Ex, Newmark–Bossak.

The plastic flow case is a 1 m × 1 m cohesionless block (b1 = 0.3, plane-strain friction angle
12.2°) on a no-slip floor, released from a stress-free state: it slumps and spreads. Free fall
and a one-degree-of-freedom oscillator check the integrators against their exact discrete
solutions. Everything runs serially and under `mpirun -n 2`.
"""

import numpy as np
import pytest
from dolfinx import mesh as dmesh
from mpi4py import MPI

from dolfinx_pfem import material as mat
from dolfinx_pfem.errors import SimulationError
from dolfinx_pfem.integrator import Integrator
from dolfinx_pfem.linear_system import DirichletCondition
from dolfinx_pfem.solver import MixedStep
from dolfinx_pfem.time_control import TimeControl, advance

FLOOR = 3
DENSITY, GRAVITY = 2300.0, 9.81


def block(scheme: str, friction: float = 0.3, cohesion: float = 0.0, n: int = 8, supported: bool = True,
          integrator: Integrator | None = None, tolerance: float = 1e-8) -> MixedStep:
    msh = dmesh.create_rectangle(MPI.COMM_WORLD, [[0.0, 0.0], [1.0, 1.0]], [n, n],
                                 diagonal=dmesh.DiagonalType.crossed)
    msh.topology.create_connectivity(1, 2)
    floor = np.sort(dmesh.locate_entities_boundary(msh, 1, lambda x: np.isclose(x[1], 0.0)))
    tags = dmesh.meshtags(msh, 1, floor, np.full(floor.size, FLOOR, dtype=np.int32))
    material = mat.DruckerPrager(shear_modulus=7e6, bulk_modulus=60e6, bulk_modulus_slope=0.0, friction=friction,
                                 cohesion=cohesion, relaxation_time=2e-7)
    supports = [DirichletCondition(FLOOR, 0), DirichletCondition(FLOOR, 1)] if supported else []
    return MixedStep(msh, tags, "plane_strain", material, DENSITY, GRAVITY, supports, scheme=scheme,
                     integrator=integrator, tolerance=tolerance)


def run(step: MixedStep, dt: float, end: float) -> list[int]:
    """Fixed-Δt steps to `end`; returns the Newton corrections of every step."""
    iterations = []
    for _ in range(int(round(end / dt))):
        check = step.solve(dt)
        assert check.ok, check.reason
        iterations.append(check.iterations)
        step.commit()
    return iterations


def toe(step: MixedStep) -> float:
    """Largest x of the block, m: the front of the spreading toe."""
    return step.comm.allreduce(float(step.msh.geometry.x[:, 0].max()), op=MPI.MAX)


def test_implex_converges_to_implicit_on_plastic_flow():
    """Slumping block at t = 0.1 s: Impl-Ex's kinetic energy and toe approach the implicit ones as O(Δt).

    Measured (8×8 crossed): relative KE difference 2.9 %, 1.1 %, 0.42 % at Δt = 2, 1, 0.5 ms;
    toe difference 0.7 mm at 0.5 ms. Asserted: < 1 % and < 2 mm at 0.5 ms, the difference falls by
    ≥ 1.6× per halving, and the implicit answer itself moves < 0.5 % between the two Δt.
    """
    end = 0.1
    results = {}
    for dt in (1e-3, 5e-4):
        for scheme in ("implex", "implicit"):
            step = block(scheme)
            run(step, dt, end)
            results[scheme, dt] = (step.kinetic_energy(), toe(step))
    assert results["implicit", 5e-4][1] > 1.05, "b1 = 0.3 must spread: the toe moves out by > 5 cm"
    gaps = {dt: abs(results["implex", dt][0] / results["implicit", dt][0] - 1.0) for dt in (1e-3, 5e-4)}
    assert gaps[5e-4] < 0.01, gaps
    assert gaps[1e-3] / gaps[5e-4] > 1.6, gaps
    assert abs(results["implex", 5e-4][1] - results["implicit", 5e-4][1]) < 2e-3
    assert abs(results["implicit", 1e-3][0] / results["implicit", 5e-4][0] - 1.0) < 5e-3


def test_implicit_newton_converges_quadratically():
    """The return-map tangent makes Newton quadratic: ≤ 3 corrections per step on average to 1e-10 of the
    weight (measured: residuals 0.7 → 1e-5 → 1e-11 of the weight), never more than 6, while the block flows."""
    step = block("implicit", tolerance=1e-10)
    iterations = run(step, 1e-3, 0.05)
    assert np.mean(iterations) <= 3.0 and max(iterations) <= 6, iterations
    assert step.comm.allreduce(float(np.min(step.plastic_factor.x.array)), op=MPI.MIN) < 0.5, "plastic flow"


def test_elastic_step_is_the_same_in_both_schemes():
    """Below the yield surface the return map is the identity: implicit = Impl-Ex within 1e-6 (the only
    difference is the exact vs linearised transport of σ_n, second order in ∇Δu), one or two corrections."""
    moved = {}
    for scheme in ("implex", "implicit"):
        step = block(scheme, friction=1.0, cohesion=1e6)
        start = step.msh.geometry.x[:, :2].copy()
        iterations = run(step, 1e-3, 0.02)
        if scheme == "implicit":
            assert max(iterations) <= 2, iterations
        moved[scheme] = by_start_position(step, start)
    drop = np.abs(moved["implex"][:, 2:] - moved["implex"][:, :2]).max()
    assert np.abs(moved["implex"] - moved["implicit"]).max() < 1e-6 * drop


def by_start_position(step: MixedStep, start: np.ndarray) -> np.ndarray:
    """Rows (x0, y0, x, y) of every node, gathered over ranks and sorted by start position (partition-independent)."""
    owned = step.msh.geometry.index_map().size_local
    rows = np.hstack([start[:owned], step.msh.geometry.x[:owned, :2]])
    rows = np.vstack(step.comm.allgather(rows))
    return rows[np.lexsort((rows[:, 1].round(12), rows[:, 0].round(12)))]


def test_failed_steps_are_retried_with_half_dt_and_diagnosed():
    """A step that would invert an element is halved until it does not (0.5 s → 0.0625 s on the slumping block at
    t = 0.1 s), leaving no inverted cell; a Newton method that cannot converge stops with the reason and min_dt."""
    step = block("implex")
    run(step, 1e-3, 0.1)
    assert not step.solve(0.5).ok and step.solve(0.5).reason == "an element would invert"
    orientation = np.sign(step.signed_areas())
    taken = advance(step, 0.5, TimeControl(dt=0.5, min_dt=1e-4, max_dt=0.5), 0.1)
    assert taken < 0.5 and np.log2(0.5 / taken) == pytest.approx(round(np.log2(0.5 / taken)))
    assert step.comm.allreduce(int(np.sum(step.signed_areas() * orientation <= 0.0)), op=MPI.SUM) == 0

    stuck = block("implicit", tolerance=1e-12)
    stuck.max_iterations = 1
    with pytest.raises(SimulationError, match=r"Newton did not converge in 1 iterations.*min_dt = 0.00025 s"):
        advance(stuck, 1e-3, TimeControl(dt=1e-3, min_dt=2.5e-4, max_dt=1e-3), 0.0)


@pytest.mark.parametrize("integrator, exact", [
    (Integrator("backward_euler"), lambda n, dt: -0.5 * GRAVITY * dt**2 * n * (n + 1)),
    (Integrator("newmark", 0.0), lambda n, dt: -0.5 * GRAVITY * (n * dt) ** 2),
    (Integrator("newmark", -0.1), lambda n, dt: -0.5 * GRAVITY * (n * dt) ** 2),
])
def test_free_fall_follows_the_integrators_exact_discrete_solution(integrator, exact):
    """An unsupported block falls rigidly, stress-free. Backward Euler: y_n = −g Δt² n(n+1)/2; Newmark–Bossak
    started with the consistent a_0 = g is exact for constant acceleration: y_n = −g (nΔt)²/2 (1e-9 relative)."""
    step = block("implex", supported=False, integrator=integrator)
    start = step.msh.geometry.x[:, :2].copy()
    u_dofs = np.concatenate([step.node_ux, step.node_uy])
    step.old_acceleration.x.array[u_dofs] = np.concatenate([np.zeros(step.node_ux.size),
                                                            np.full(step.node_uy.size, -GRAVITY)])
    dt, n = 0.01, 20
    run(step, dt, n * dt)
    drop = step.msh.geometry.x[:, 1] - start[:, 1]
    assert np.allclose(drop, exact(n, dt), rtol=1e-9, atol=0.0)
    assert np.allclose(step.msh.geometry.x[:, 0], start[:, 0], rtol=0.0, atol=1e-12)


def oscillate(integrator: Integrator, omega: float, dt: float, steps: int) -> tuple[np.ndarray, np.ndarray]:
    """x'' + ω² x = 0 from x = 1, v = 0 with the integrator's inertia term and update; returns (x, v) histories."""
    x, v = 1.0, 0.0
    a = -omega**2 * x
    xs, vs = [x], [v]
    for _ in range(steps):
        m1, m2 = integrator.inertia_coefficients(dt)
        # m1 (Δu − Δt v) − m2 a + ω² (x + Δu) = 0
        increment = (m1 * dt * v + m2 * a - omega**2 * x) / (m1 + omega**2)
        velocity, acceleration = integrator.update(np.array([increment]), np.array([v]), np.array([a]), dt)
        x, v, a = x + increment, float(velocity[0]), float(acceleration[0])
        xs.append(x)
        vs.append(v)
    return np.array(xs), np.array(vs)


def test_integrators_on_a_linear_oscillator():
    """Trapezoidal Newmark (α_B = 0) conserves the oscillator's energy exactly (1e-10 over 2000 steps) with the
    known period elongation (ωΔt)²/12; backward Euler keeps exactly (1 + (ωΔt)²)⁻¹ of the energy per step;
    Bossak α_B = −0.1 dissipates, far less than Euler."""
    omega, dt, steps = 2.0 * np.pi, 0.01, 2000

    def energy(xs, vs):
        return 0.5 * vs**2 + 0.5 * omega**2 * xs**2

    xs, vs = oscillate(Integrator("newmark", 0.0), omega, dt, steps)
    e = energy(xs, vs)
    assert np.abs(e / e[0] - 1.0).max() < 1e-10
    crossings = np.flatnonzero((xs[:-1] > 0) & (xs[1:] <= 0))
    t_cross = (crossings + xs[crossings] / (xs[crossings] - xs[crossings + 1])) * dt
    period = np.diff(t_cross).mean()
    assert period / 1.0 - 1.0 == pytest.approx((omega * dt) ** 2 / 12.0, rel=0.02)
    kept_bossak = energy(*oscillate(Integrator("newmark", -0.1), omega, dt, steps))[-1] / e[0]
    kept_euler = energy(*oscillate(Integrator("backward_euler"), omega, dt, steps))[-1] / e[0]
    assert kept_euler == pytest.approx((1.0 + (omega * dt) ** 2) ** -steps, rel=1e-8)
    assert 10.0 * kept_euler < kept_bossak < 1.0
