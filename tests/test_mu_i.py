"""The μ(I) law (`dolfinx_pfem.mu_i`): simple shear against μ(I), its quasi-static limit, its case keys, and a
silo fill at rest against the Drucker–Prager fill with the same static cone."""

from __future__ import annotations

import numpy as np
import pytest

from dolfinx_pfem import material as mat
from dolfinx_pfem import scenes
from dolfinx_pfem.config import case_to_toml, load_case
from dolfinx_pfem.errors import ConfigError
from dolfinx_pfem.mu_i import MuI

PELLETS = dict(shear_modulus=7e6, bulk_modulus=60e6, bulk_modulus_slope=0.0, mu_static=0.38, mu_dynamic=0.64,
               inertial_number_ref=0.279, grain_diameter=0.012, grain_density=3833.0)
PRESSURE = 1.0e4   # Pa, compressive confinement of the material-point tests


@pytest.mark.serial
@pytest.mark.parametrize("shear_rate", [1e-3, 1.0, 30.0, 300.0])
def test_simple_shear_stress_ratio_follows_mu_of_i(shear_rate):
    """Simple shear γ̇ (1/s) under p = −10 kPa, run to steady flow: τ/P = μ(I) with I = γ̇ d/√(P/ρs) to 1e-6.

    I = 7.4e-6, 7.4e-3, 0.22, 2.2 (quasi-static to fast). In steady flow the stress stands still, so the
    plastic rate of every step is the imposed γ̇ and the discrete return must hit the law exactly."""
    model = MuI(**PELLETS)
    steps = 2000
    dt = 20.0 * model.mu_dynamic * PRESSURE / (model.shear_modulus * shear_rate) / steps   # 20× the elastic ramp
    increments = np.tile([0.0, 0.0, 0.0, 0.5 * shear_rate * dt], (steps, 1))   # ε_xy = γ/2
    history = mat.integrate_strain_path(model, increments, dt, -PRESSURE * mat.TRACE)
    shear_stress = history["stress"][-1, 3]
    assert history["stress"][-1, :3] == pytest.approx(-PRESSURE * np.ones(3), rel=1e-12), "isochoric: p fixed"
    inertial_number = shear_rate * model.grain_diameter / np.sqrt(PRESSURE / model.grain_density)
    expected = model.mu_static + (model.mu_dynamic - model.mu_static) / (1.0 + model.inertial_number_ref
                                                                         / inertial_number)
    assert shear_stress / PRESSURE == pytest.approx(expected, rel=1e-6)


@pytest.mark.serial
def test_quasi_static_limit_is_drucker_prager_with_b1_sqrt2_mu_static():
    """At I → 0 (here Δt = 1e9 s) the μ(I) return is Drucker–Prager's with b1 = √2 μs, b2 = 0, τ_R = 0 (1e-9),
    for 500 random trial deviators and pressures (compression and tension)."""
    rng = np.random.default_rng(3)
    model = MuI(**PELLETS)
    drucker_prager = mat.DruckerPrager(shear_modulus=7e6, bulk_modulus=60e6, bulk_modulus_slope=0.0,
                                       friction=np.sqrt(2.0) * model.mu_static, cohesion=0.0, relaxation_time=0.0)
    s_tr = mat.deviator(rng.normal(scale=1e4, size=(500, 4)))
    pressure = rng.normal(loc=-1e4, scale=1e4, size=500)
    slow = model.return_map(s_tr, pressure, 1e9)
    reference = drucker_prager.return_map(s_tr, pressure, 1e9)
    assert np.any(slow.plastic_factor < 1.0) and np.any(slow.plastic_factor == 1.0), "plastic and elastic trials"
    assert np.allclose(slow.deviatoric_stress, reference.deviatoric_stress, rtol=1e-9, atol=1e-9 * 1e4)
    assert np.allclose(slow.plastic_factor, reference.plastic_factor, rtol=1e-9, atol=1e-12)


MU_I_CASE = "silo-quick-mu-i"


@pytest.mark.parametrize("case, override, key", [
    (MU_I_CASE, "material.mu_dynamic=0.5", "mu_dynamic = 0.5"),
    (MU_I_CASE, "material.grain_diameter=0.0", "grain_diameter = 0.0"),
    (MU_I_CASE, "material.friction=0.8", "friction = 0.8"),
    ("silo-quick", "material.mu_static=0.5", "mu_static = 0.5"),
    (MU_I_CASE, 'solver.scheme="implicit"', 'scheme = "implicit"'),
    (MU_I_CASE, "material.nonlocal_amplitude=-0.5", "nonlocal_amplitude = -0.5"),
    ("silo-quick", "material.nonlocal_amplitude=0.48", "nonlocal_amplitude = 0.48"),
])
def test_bad_mu_i_keys_are_refused_by_name(case, override, key):
    """μ2 ≤ μs, d ≤ 0, a Drucker–Prager key under law = mu_i and the reverse, and μ(I) with the implicit scheme
    (no consistent tangent): a ConfigError naming the key and its value (the CLI turns it into exit 2)."""
    with pytest.raises(ConfigError, match=key.replace("(", r"\(")):
        load_case(case, [override])


TINY_FILL = ["silo.diameter=1.0", "silo.fill_height=1.0", "silo.outlet_diameter=0.2", "silo.outlet_edge_radius=0.01",
             "silo.fill_time=0.15", "mesh.size=0.1", "mesh.fine_size=0.05", "time.end=0.3", "silo.outlet_open_time=0.3",
             "output.every=0.1", "output.fields=false"]


@pytest.mark.parametrize("amplitude", [0.0, 0.48])
def test_filled_silo_at_rest_matches_drucker_prager_with_the_same_static_cone(tmp_path, amplitude):
    """The tiny silo filled over 0.15 s and settled to 0.3 s: with μ(I), local (A = 0) and nonlocal (A = 0.48),
    its floor and wall shares and its lateral pressure ratio K agree with the Drucker–Prager fill of b1 = √2 μs
    within 0.02 (at rest I → 0 and the fluidity vanishes; the fill itself flows briefly at small I, where μ(I)
    is within 1 % of μs). Measured: 1e-7 (local) and 0.001 (nonlocal)."""
    runs = {}
    mu_i = load_case(MU_I_CASE, TINY_FILL + [f"material.nonlocal_amplitude={amplitude}"])
    for name, case in (("mu_i", mu_i), ("dp", load_case("silo-quick", TINY_FILL))):
        (tmp_path / name).mkdir()
        runs[name] = scenes.run(case, tmp_path / name)["confinement"]
    mu_i, drucker_prager = runs["mu_i"], runs["dp"]
    assert load_case(MU_I_CASE).material.mu_static * np.sqrt(2.0) == pytest.approx(1.0, rel=1e-4)
    for key in ("bottom_force_over_weight", "wall_force_over_weight", "lateral_pressure_ratio"):
        assert mu_i[key] == pytest.approx(drucker_prager[key], abs=0.02), key


@pytest.mark.parametrize("name", ["silo-quick-mu-i", "column-mu-i", "mill-mu-i"])
def test_mu_i_cases_write_a_case_file_that_reads_back(tmp_path, name):
    """A run's `case.toml` of a μ(I) case holds the μ(I) keys and none of Drucker–Prager's, so `resume` reads it."""
    case = load_case(name)
    text = case_to_toml(case)
    assert "mu_static =" in text and "friction =" not in text.split("[material]")[1].split("[")[0]
    path = tmp_path / "case.toml"
    path.write_text(text)
    assert load_case(path) == case
