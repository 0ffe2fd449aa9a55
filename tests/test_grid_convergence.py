"""The grid-convergence index (dolfinx_pfem.grid_convergence) against a published worked example and exact
power-law sequences, and the mill's batch-means standard error against signals whose batch means are known."""

import math

import numpy as np
import pytest

from dolfinx_pfem.grid_convergence import grid_convergence, observed_order
from dolfinx_pfem.scenes.mill.report import batch_standard_error, power_standard_error


def test_celik_worked_example():
    """Celik et al. (J. Fluids Eng. 130, 2008), Table 1, the reattachment length on 18,000 / 8,000 / 4,500 cells:
    p = 1.53, φ_ext = 6.1685, e_a = 1.5 %, GCI_fine = 2.2 % (to the digits printed there)."""
    values, ratios = (6.063, 5.972, 5.863), (1.5, 1.333)
    assert observed_order(*values, *ratios) == pytest.approx(1.53, abs=0.01)
    sizes = (1.0, 1.5, 1.5 * 1.333)
    # Formal order 1.5: the observed 1.537 lies within 10 % of it, so F_s = 1.25 with the observed p, as there.
    bar = grid_convergence(sizes, values, formal_order=1.5)
    assert bar.asymptotic and bar.safety_factor == 1.25 and bar.convergence == "monotone"
    assert bar.extrapolated == pytest.approx(6.1685, abs=5e-4)
    assert bar.relative == pytest.approx(0.022, abs=5e-4)


@pytest.mark.parametrize("order, ratios", [(1.0, (2.0, 2.0)), (1.7, (1.5, 1.3)), (0.8, (1.3, 1.6))])
def test_exact_power_law_recovers_order_and_limit(order, ratios):
    """f(h) = 2 + 0.3 h^p on meshes of unequal ratios: the fixed point returns p and the limit 2 to 1e-9."""
    h1 = 0.01
    sizes = (h1, h1 * ratios[0], h1 * ratios[0] * ratios[1])
    values = tuple(2.0 + 0.3 * h**order for h in sizes)
    assert observed_order(*values, *ratios) == pytest.approx(order, rel=1e-9)
    bar = grid_convergence(sizes[::-1], values[::-1], formal_order=order)   # any order of the meshes
    assert bar.asymptotic and bar.safety_factor == 1.25
    assert bar.extrapolated == pytest.approx(2.0, abs=1e-9)
    # The bar is 1.25 times the fine mesh's true error |f1 − 2| when the order is exact.
    assert bar.error_bar == pytest.approx(1.25 * 0.3 * h1**order, rel=1e-9)


def test_observed_order_far_from_formal_is_bounded_with_safety_three():
    """p_obs = 2 against a formal order 1: the bar uses p = 1 and F_s = 3 (Oberkampf and Roy's rule)."""
    sizes = (0.01, 0.02, 0.04)
    values = tuple(1.0 + h**2 for h in sizes)
    bar = grid_convergence(sizes, values, formal_order=1.0)
    assert bar.observed_order == pytest.approx(2.0, rel=1e-9) and not bar.asymptotic
    assert bar.order_used == 1.0 and bar.safety_factor == 3.0
    assert bar.error_bar == pytest.approx(3.0 * abs(values[1] - values[0]) / (2.0 - 1.0))


def test_oscillating_and_diverging_sequences_are_named_and_barred_at_formal_order():
    sizes = (0.01, 0.02, 0.04)
    oscillating = grid_convergence(sizes, (1.00, 1.02, 0.97))
    assert oscillating.convergence == "oscillating" and oscillating.observed_order is None
    assert oscillating.error_bar == pytest.approx(3.0 * 0.02 / (2.0 - 1.0))
    diverging = grid_convergence(sizes, (1.00, 1.05, 1.07))
    assert diverging.convergence == "diverging" and not diverging.asymptotic
    assert diverging.convergence_ratio == pytest.approx(0.05 / 0.02)


def test_bad_meshes_are_refused():
    with pytest.raises(ValueError, match="distinct"):
        grid_convergence((0.01, 0.01, 0.02), (1.0, 1.1, 1.2))
    with pytest.raises(ValueError, match="finite"):
        grid_convergence((0.01, 0.02, 0.04), (1.0, math.nan, 1.2))


def test_batch_standard_error_of_known_batch_means():
    """Batches of 1 s holding constant values 1, 2, 3, 4 (plus a sine of period 0.25 s, which averages out in
    each batch): SE = std(1, 2, 3, 4; ddof 1)/√4 = 0.6455."""
    t = np.linspace(0.0, 4.0, 4001)
    level = np.floor(np.minimum(t, 3.9999)) + 1.0
    signal = level + 0.5 * np.sin(2.0 * np.pi * t / 0.25)
    error, count = batch_standard_error(t, signal, 1.0)
    assert count == 4
    assert error == pytest.approx(np.std([1.0, 2.0, 3.0, 4.0], ddof=1) / 2.0, rel=2e-3)


def test_power_standard_error_batches_by_revolution_or_lifter_passage():
    t = np.linspace(0.0, 2.5, 2501)
    steady = 10.0 + np.sin(2.0 * np.pi * t / 0.125)     # an oscillation of the lifter passage, a steady mean
    by_revolution = power_standard_error(t, steady, period=1.0, lifter_period=0.125)
    assert by_revolution["power_batches"] == 2 and by_revolution["power_batch_s"] == 1.0
    assert by_revolution["mean_power_standard_error_w"] < 1e-6
    one_revolution = power_standard_error(t[t <= 1.0], steady[t <= 1.0], period=1.0, lifter_period=0.125)
    assert one_revolution["power_batches"] == 8 and one_revolution["power_batch_s"] == 0.125
    too_short = power_standard_error(t[t <= 0.2], steady[t <= 0.2], period=1.0, lifter_period=0.125)
    assert too_short["power_batches"] == 1 and math.isnan(too_short["mean_power_standard_error_w"])
