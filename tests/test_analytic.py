"""The closed-form laws of `dolfinx_pfem.analytic` by hand, and the module's promise to need no DOLFINx."""

import math
import subprocess
import sys

import numpy as np
import pytest

from dolfinx_pfem import analytic


@pytest.mark.serial
def test_imports_without_dolfinx_ufl_petsc_or_mpi():
    """Imported in a fresh interpreter where DOLFINx, UFL, PETSc and MPI cannot be imported, it loads and works."""
    blocked = ["dolfinx", "ufl", "basix", "ffcx", "petsc4py", "mpi4py"]
    code = ("import sys\n"
            f"for name in {blocked!r}:\n"
            "    sys.modules[name] = None\n"
            "from dolfinx_pfem import analytic\n"
            "assert analytic.critical_speed(1.0, 4.0) == 2.0\n"
            f"print(sorted(n for n in {blocked!r} if sys.modules.get(n) is not None))\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "[]"


def test_beverloo_bands_of_the_slot_and_the_circular_outlet():
    """D = 0.24 m, d = 13 mm, g = 9.81 m/s², by hand. Slot (per metre of slot length), C √g (D − k d)^{3/2} with
    C 1.0-1.1, k 1.4-2.9: 1.0 · 3.1321 · 0.2023^{3/2} = 0.28499 to 1.1 · 3.1321 · 0.2218^{3/2} = 0.35989 m³ s⁻¹ m⁻¹.
    Circular, C √g (D − k d)^{5/2} with C 0.45-0.65, k 0-1.5: 0.45 · 3.1321 · 0.2205^{5/2} = 0.032179 to
    0.65 · 3.1321 · 0.24^{5/2} = 0.057448 m³/s."""
    assert analytic.beverloo_band(0.24, 9.81, axisymmetric=False) == pytest.approx((0.28499, 0.35989), rel=1e-4)
    assert analytic.beverloo_band(0.24, 9.81, axisymmetric=True) == pytest.approx((0.032179, 0.057448), rel=1e-4)


def test_janssen_tends_to_hydrostatic_near_the_surface_and_saturates_deep():
    """ρ g = 2e4 N/m³, K = 0.5, μ = 0.6, R_h = 0.25 m: K ρ g depth at small depth, the asymptote ρ g R_h/μ
    = 8333 Pa deep down, 1 − e⁻¹ of it at depth R_h/(μ K) = 0.8333 m; K ρ g depth for μ = 0; zero above the
    surface, as the hydrostatic pressure."""
    rho_g, k, mu, r_h = 2e4, 0.5, 0.6, 0.25
    assert analytic.janssen_wall_pressure(1e-4, rho_g, k, mu, r_h) == pytest.approx(k * rho_g * 1e-4, rel=1e-3)
    assert analytic.janssen_wall_pressure(50.0, rho_g, k, mu, r_h) == pytest.approx(rho_g * r_h / mu, rel=1e-12)
    assert analytic.janssen_wall_pressure(r_h / (mu * k), rho_g, k, mu, r_h) == \
        pytest.approx((1.0 - math.exp(-1.0)) * rho_g * r_h / mu, rel=1e-12)
    depth = np.array([-1.0, 0.0, 2.0])
    np.testing.assert_allclose(analytic.janssen_wall_pressure(depth, rho_g, k, 0.0, r_h), [0.0, 0.0, 2e4])
    np.testing.assert_allclose(analytic.hydrostatic_pressure(depth, rho_g), [0.0, 0.0, 4e4])


def test_critical_speed_and_repose_torque():
    """ω_c = √(g/r) for the lab mill (8.31 rad/s); a 10 kg charge at 0.1 m below the axis turned by 30°: 4.905 N·m."""
    assert analytic.critical_speed(0.142, 9.81) == pytest.approx(math.sqrt(9.81 / 0.142))
    assert analytic.repose_torque(10.0, 9.81, 0.1, 30.0) == pytest.approx(4.905, rel=1e-12)
    assert analytic.repose_torque(10.0, 9.81, 0.1, 0.0) == 0.0


def test_collapse_runout_bands():
    """a = 1: quasi-2D 1.2-1.6, axisymmetric 1.24; a = 2 is past either law's range."""
    plane = analytic.collapse_runout(1.0, axisymmetric=False)
    assert (plane["low"], plane["high"], plane["valid"]) == (1.2, 1.6, True)
    revolved = analytic.collapse_runout(1.0, axisymmetric=True)
    assert (revolved["low"], revolved["high"], revolved["valid"]) == (1.24, 1.24, True)
    assert not analytic.collapse_runout(2.0, False)["valid"] and not analytic.collapse_runout(2.0, True)["valid"]
