"""EN 1991-4 wall pressures (`dolfinx_pfem.eurocode`): Janssen's equilibrium, the limits of the intermediate
silo's law, the discharge factor across the slenderness classes, the friction angle of the Drucker–Prager cone."""

import math

import numpy as np
import pytest

from dolfinx_pfem import eurocode

UNIT_WEIGHT = 2300.0 * 9.81     # N/m³


def test_slender_filling_pressure_satisfies_the_slice_equilibrium():
    """p_hf = K σ_v with dσ_v/dz = γ − μ K σ_v U/A (a horizontal slice's balance), σ_v(0) = 0: checked by
    central differences, not by the closed form."""
    K, mu, diameter = 0.55, 0.4, 1.2
    z = np.linspace(0.0, 4.0, 4001)
    p = eurocode.filling_pressure(z, UNIT_WEIGHT, K, mu, diameter, 4.0, math.radians(30.0))
    sigma_v = p / K
    slope = np.gradient(sigma_v, z)[1:-1]
    balance = UNIT_WEIGHT - mu * K * sigma_v[1:-1] / (0.25 * diameter)
    np.testing.assert_allclose(slope, balance, rtol=2e-6, atol=1e-6 * UNIT_WEIGHT)
    assert p[0] == 0.0
    # Deep down the wall carries the whole weight: p_h → γ (A/U)/μ.
    deep = eurocode.filling_pressure(200.0, UNIT_WEIGHT, K, mu, diameter, 4.0, 0.5)
    assert deep == pytest.approx(UNIT_WEIGHT * 0.25 * diameter / mu, rel=1e-12)


def test_intermediate_filling_pressure_limits_and_shape():
    K, mu, diameter, height, repose = 0.54, 0.6, 4.2, 6.4, math.radians(30.0)
    assert eurocode.slenderness(height, diameter) == "intermediate"
    z = np.linspace(0.0, 400.0, 20001)
    p = eurocode.filling_pressure(z, UNIT_WEIGHT, K, mu, diameter, height, repose)
    p_ho = UNIT_WEIGHT * 0.25 * diameter / mu
    assert p[0] == 0.0 and np.all(np.diff(p) > 0) and p[-1] < p_ho
    assert p[-1] == pytest.approx(p_ho, rel=2e-3)
    # Near the surface p_hf ≈ γ K z (1 + tan φ_r): the law's slope at z = 0.
    shallow = eurocode.filling_pressure(1e-4, UNIT_WEIGHT, K, mu, diameter, height, repose)
    assert shallow / 1e-4 == pytest.approx(UNIT_WEIGHT * K * (1.0 + math.tan(repose)), rel=1e-4)
    # Steeper than Janssen's curve of the same K and μ near the top, slower to saturate deep down.
    janssen = p_ho * (1.0 - np.exp(-z * K * mu / (0.25 * diameter)))
    assert p[1] > janssen[1] and p[-1] < janssen[-1]


def test_discharge_factor_is_continuous_over_the_slenderness_classes():
    diameter = 2.0
    assert eurocode.discharge_factor(0.9 * diameter, diameter) == 1.0
    assert eurocode.discharge_factor(1.0 * diameter, diameter) == 1.0
    assert eurocode.discharge_factor(1.5 * diameter, diameter) == pytest.approx(1.075)
    assert eurocode.discharge_factor(2.0 * diameter * (1 - 1e-12), diameter) == pytest.approx(1.15)
    assert eurocode.discharge_factor(3.0 * diameter, diameter) == 1.15


def test_friction_angle_and_lateral_ratio_of_the_reference_material():
    assert math.degrees(eurocode.friction_angle(1.0)) == pytest.approx(30.568, abs=0.001)
    # The inverse of the triaxial-compression match, b1 = 2√6 sin φ/(3 − sin φ), at φ = 30°.
    b1 = 2.0 * math.sqrt(6.0) * 0.5 / 2.5
    assert math.degrees(eurocode.friction_angle(b1)) == pytest.approx(30.0, abs=1e-10)
    assert eurocode.lateral_pressure_ratio(math.radians(30.0)) == pytest.approx(0.55, abs=1e-12)
    assert eurocode.filling_pressure(np.array([1.0, 2.0]), UNIT_WEIGHT, 0.5, 0.0, 1.0, 3.0, 0.5) == \
        pytest.approx([0.5 * UNIT_WEIGHT, UNIT_WEIGHT])
