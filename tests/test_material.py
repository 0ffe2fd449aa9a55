"""Material-point tests of dolfinx_pfem.material (no mesh): yield line, Duvaut–Lions, friction angles, apex, Impl-Ex,
objectivity, consistent tangent, vectorisation. Every tolerance is stated in the assert message."""

from __future__ import annotations

import time
import warnings

import numpy as np
import pytest

from dolfinx_pfem import material as mat
from dolfinx_pfem.errors import ConfigError

# Material points only (numpy, no mesh, no communicator): one process says all there is to say.
pytestmark = pytest.mark.serial

G = 7.0e6          # paper data: G = 7 MPa, κ = 60 MPa, a2 = 150
A1 = 60.0e6
CONFINEMENT = 1.0e5  # Pa, compressive confining stress of the triaxial / biaxial / shear tests
DT = 1.0e-3        # s


def paper_model(friction=1.0, cohesion=0.0, relaxation_time=0.0, slope=150.0):
    return mat.DruckerPrager(shear_modulus=G, bulk_modulus=A1, bulk_modulus_slope=slope, friction=friction,
                             cohesion=cohesion, relaxation_time=relaxation_time)


def mixed_control_path(model, axial_increments, lateral, dt=DT, stress0=None):
    """Axial strain (component 1) prescribed; the lateral normal stress(es) held at −CONFINEMENT by Newton on the
    lateral strain, using the consistent tangent. ``lateral`` selects the stress-controlled components with equal
    strain: (1, 0, 1, 0) triaxial (rr = θθ, axisymmetric), (1, 0, 0, 0) biaxial plane strain (ε_zz = 0)."""
    lateral = np.asarray(lateral, dtype=float)
    stress = [-CONFINEMENT * mat.TRACE if stress0 is None else np.asarray(stress0)]
    strain = [np.zeros(4)]
    updates = []
    x = 0.0
    for de_axial in axial_increments:
        old = stress[-1][None, :]
        for _ in range(30):
            increment = (np.array([0.0, de_axial, 0.0, 0.0]) + x * lateral)[None, :]
            new, update = mat.update_stress(model, old, increment, dt)
            residual = new[0, 0] + CONFINEMENT
            if abs(residual) <= 1e-12 * CONFINEMENT:
                break
            ds_de, ds_dp = mat.consistent_tangent(model, mat.trial_deviator(model, old, increment),
                                                  mat.mean_stress(new), dt)
            dp_dx = model.tangent_bulk_modulus(mat.mean_stress(old))[0] * (mat.TRACE @ lateral)
            dsigma_dx = ds_de[0] @ lateral + (ds_dp[0] + mat.TRACE) * dp_dx
            x -= residual / dsigma_dx[0]
        else:
            raise AssertionError("lateral stress control: Newton did not reach |Δσ| <= 1e-12 σc in 30 iterations")
        stress.append(new[0])
        strain.append(strain[-1] + increment[0])
        updates.append(update)
    return np.array(stress), np.array(strain), updates


def principal_friction_angle(stress):
    """Mohr–Coulomb angle (degrees) from the principal stresses: sin φ = (σ1 − σ3)/(σ1 + σ3), compression magnitudes."""
    c = -np.linalg.eigvalsh(mat.to_tensor(stress))
    return np.degrees(np.arcsin((c.max() - c.min()) / (c.max() + c.min())))


# 1. Yield line: triaxial compression (lateral stress control) and simple shear under confinement -----------------

@pytest.mark.parametrize("friction,cohesion", [(1.0, 0.0), (0.5, 2.0e4)])
def test_triaxial_compression_reaches_and_stays_on_yield_line(friction, cohesion):
    model = paper_model(friction, cohesion)
    steps = 800
    stress, strain, updates = mixed_control_path(model, np.full(steps, -5.0e-5), (1.0, 0.0, 1.0, 0.0))
    p = mat.mean_stress(stress)
    phi = model.yield_function(mat.deviator(stress), p)
    alpha = np.array([1.0] + [u.plastic_factor[0] for u in updates])
    first_plastic = int(np.argmax(alpha < 1.0))
    assert 0 < first_plastic < steps // 2, "yield must be reached within the first half of the path"
    elastic = slice(0, first_plastic)
    s_elastic = 2.0 * G * mat.deviator(strain[elastic])
    assert np.allclose(mat.deviator(stress[elastic]), s_elastic, rtol=0, atol=1e-12 * CONFINEMENT), \
        "before yield s = 2G dev ε (abs 1e-12 σc)"
    assert np.all(phi[elastic] < 0.0), "before yield φ < 0"
    assert np.all(np.abs(phi[first_plastic:]) <= 1e-9 * np.abs(p[first_plastic:])), \
        "on the yield line after first yield: |φ| <= 1e-9 |p|"
    assert np.allclose(stress[:, 0], -CONFINEMENT, rtol=1e-12), "lateral stress held (rel 1e-12)"
    # unloading from the yield line (axial extension, lateral stress still controlled) is elastic
    unload_stress, unload_strain, unload_updates = mixed_control_path(model, np.full(10, 2.0e-5),
                                                                      (1.0, 0.0, 1.0, 0.0), stress0=stress[-1])
    assert all(u.plastic_factor[0] == 1.0 for u in unload_updates), "unloading is elastic (α = 1 exactly)"
    ds = np.diff(mat.deviator(unload_stress), axis=0)
    expected = 2.0 * G * mat.deviator(np.diff(unload_strain, axis=0))
    assert np.allclose(ds, expected, rtol=0, atol=1e-12 * CONFINEMENT), "unloading Δs = 2G dev Δε (abs 1e-12 σc)"


@pytest.mark.parametrize("kinematics", ["infinitesimal", "finite"])
def test_simple_shear_under_confinement(kinematics):
    model = paper_model(friction=1.0, cohesion=0.0, slope=0.0)
    dgamma = 2.0e-4  # engineering shear per step, γ = 2 ε_xy
    steps = 100
    if kinematics == "infinitesimal":
        increments = np.tile([0.0, 0.0, 0.0, 0.5 * dgamma], (steps, 1))
    else:
        increments = np.zeros((steps, 3, 3))
        increments[:, 0, 1] = dgamma
    history = mat.integrate_strain_path(model, increments, DT, -CONFINEMENT * mat.TRACE)
    stress = history["stress"]
    p = mat.mean_stress(stress)
    phi = model.yield_function(mat.deviator(stress), p)
    first_plastic = int(np.argmax(history["plastic_factor"] < 1.0))
    yield_step = CONFINEMENT / (np.sqrt(2.0) * 2.0 * G * 0.5 * dgamma)  # ‖s‖ = √2·2G ε_xy = b1 p_c
    assert 0 < first_plastic < steps, "yield reached"
    assert np.all(np.abs(phi[first_plastic:]) <= 1e-9 * np.abs(p[first_plastic:])), "|φ| <= 1e-9 |p| after yield"
    assert np.all(history["yield_function"] <= 1e-9 * CONFINEMENT), "elastoplastic φ <= 1e-9 σc"
    if kinematics == "infinitesimal":
        assert first_plastic == int(np.ceil(yield_step)), "yield in the step predicted by ‖s‖ = √2·2G·ε_xy = b1 p_c"
        gamma = dgamma * np.arange(first_plastic)
        expected = np.zeros((first_plastic, 4))
        expected[:, 3] = G * gamma
        assert np.allclose(mat.deviator(stress[:first_plastic]), expected, rtol=0, atol=1e-12 * CONFINEMENT), \
            "elastic s = 2G dev ε exactly (abs 1e-12 σc)"
        assert np.allclose(p, -CONFINEMENT, rtol=1e-14), "isochoric shear keeps p (rel 1e-14)"


def test_elastic_trial_is_unchanged():
    model = paper_model(friction=1.0, cohesion=1.0e3, relaxation_time=1.0e-2)
    rng = np.random.default_rng(0)
    s_tr = mat.deviator(rng.normal(size=(200, 4)))
    p = -rng.uniform(1e3, 1e5, size=200)
    s_tr *= (0.999 * model.yield_radius(p) / mat.norm(s_tr) * rng.uniform(0, 1, size=200))[:, None]
    update = mat.return_map(model, s_tr, p, DT)
    assert np.array_equal(update.deviatoric_stress, s_tr), "elastic trial returned unchanged (exact)"
    assert np.array_equal(update.plastic_factor, np.ones(200)) and np.array_equal(update.multiplier, np.zeros(200)), \
        "elastic: α = 1, m = 0 exactly"


# 2. Duvaut–Lions relaxation -------------------------------------------------------------------------------------

def relaxation_excess(relaxation_time, dt, steps):
    """Apply a shear strain to 3× the yield strain in one step, hold it; return the excess s − s_ep per step."""
    model = paper_model(friction=1.0, cohesion=0.0, relaxation_time=relaxation_time, slope=0.0)
    eps_xy = 3.0 * CONFINEMENT / (np.sqrt(2.0) * 2.0 * G)
    increments = np.zeros((steps, 4))
    increments[0, 3] = eps_xy
    history = mat.integrate_strain_path(model, increments, dt, -CONFINEMENT * mat.TRACE)
    s = mat.deviator(history["stress"][1:])
    s_ep = history["elastoplastic_deviator"][1:]
    s_tr = np.array([0.0, 0.0, 0.0, 2.0 * G * eps_xy])
    return s - s_ep, s_ep, s_tr


def test_duvaut_lions_discrete_relaxation_is_exact():
    tau, dt, steps = 0.05, 0.01, 30
    excess, s_ep, s_tr = relaxation_excess(tau, dt, steps)
    factor = 1.0 / (1.0 + dt / tau)
    expected = (s_tr - s_ep[0]) * factor ** np.arange(1, steps + 1)[:, None]
    scale = mat.norm(s_tr - s_ep[0])
    assert np.allclose(s_ep, s_ep[0], rtol=0, atol=1e-12 * mat.norm(s_ep[0])), "held strain: s_ep constant (1e-12)"
    assert np.allclose(excess, expected, rtol=0, atol=1e-12 * scale), \
        "s_k − s_ep = (s_tr − s_ep)/(1 + Δt/τ_R)^k (1e-12 relative)"


def test_duvaut_lions_discrete_relaxation_converges_to_exponential_at_first_order():
    tau, total = 0.05, 0.1
    errors = []
    for steps in (10, 20, 40, 80):
        excess, s_ep, s_tr = relaxation_excess(tau, total / steps, steps)
        ratio = mat.norm(excess[-1]) / mat.norm(s_tr - s_ep[0])
        errors.append(abs(ratio - np.exp(-total / tau)))
    rates = np.array(errors[:-1]) / np.array(errors[1:])
    assert np.all((rates > 1.8) & (rates < 2.2)), f"error O(Δt): halves when Δt halves (rate in [1.8, 2.2]): {rates}"


# 3. Friction-angle equivalences from simulated failure ------------------------------------------------------------

@pytest.mark.parametrize("friction,expected_deg", [(1.0, 30.6), (1.15, 34.8)])
def test_triaxial_failure_friction_angle(friction, expected_deg):
    model = paper_model(friction=friction)
    stress, _, updates = mixed_control_path(model, np.full(400, -5.0e-5), (1.0, 0.0, 1.0, 0.0))
    assert updates[-1].plastic_factor[0] < 1.0, "failure reached"
    angle = principal_friction_angle(stress[-1])
    assert abs(angle - expected_deg) <= 0.1, f"triaxial φ = {angle:.4f}° vs {expected_deg}° (±0.1°)"
    closed_form = np.degrees(np.arcsin(3.0 * friction / (2.0 * np.sqrt(6.0) + friction)))
    assert abs(angle - closed_form) <= 1e-6, f"φ = {angle}° vs 3b1/(2√6+b1) → {closed_form}° (±1e-6°)"


@pytest.mark.parametrize("friction", [0.3, 0.5, 0.7, 1.0])
def test_plane_strain_failure_friction_angle(friction):
    model = paper_model(friction=friction)
    stress, strain, updates = mixed_control_path(model, np.full(500, -2.0e-4), (1.0, 0.0, 0.0, 0.0))
    assert np.all(strain[:, 2] == 0.0), "plane strain: ε_zz = 0"
    s_end = mat.deviator(stress[-1])
    assert abs(s_end[2]) <= 1e-3 * mat.norm(s_end), "deviatoric flow drives s_zz → 0 (|s_zz| <= 1e-3 ‖s‖)"
    angle = principal_friction_angle(stress[-1])
    expected = np.degrees(np.arcsin(friction / np.sqrt(2.0)))
    assert abs(angle - expected) <= 0.1, f"plane-strain φ = {angle:.4f}° vs asin(b1/√2) = {expected:.4f}° (±0.1°)"


# 4. Apex --------------------------------------------------------------------------------------------------------

def test_apex_returns_zero_deviator_cleanly():
    model = paper_model(friction=1.0, cohesion=0.0, relaxation_time=1.0e-3)
    rng = np.random.default_rng(1)
    s_tr = mat.deviator(rng.normal(scale=1e4, size=(10, 4)))
    s_tr[0] = 0.0                                    # 0/0 candidate
    pressure = np.abs(rng.normal(scale=1e4, size=10))  # tensile mean stress
    pressure[1] = 0.0                                # exactly at the apex
    with warnings.catch_warnings(), np.errstate(all="raise"):
        warnings.simplefilter("error")
        update = mat.return_map(model, s_tr, pressure, DT)
        ds_de, ds_dp = mat.consistent_tangent(model, s_tr, pressure, DT)
        beta = mat.implex_factor(model, update.multiplier, DT, DT)
    assert np.array_equal(update.elastoplastic_deviator, np.zeros((10, 4))), "apex: s_ep = 0 exactly"
    assert np.all(update.plastic_factor[1:] == 0.0) and update.plastic_factor[0] == 1.0, \
        "apex: α = 0 (α = 1 for a zero trial, nothing to return)"
    for name, value in [("multiplier", update.multiplier), ("phi", update.yield_function), ("tangent", ds_de),
                        ("dsdp", ds_dp), ("beta", beta), ("s", update.deviatoric_stress)]:
        assert np.all(np.isfinite(value)), f"apex: {name} finite"
    assert np.all(update.multiplier[1:] == mat.MAX_MULTIPLIER), "apex: multiplier capped"
    assert np.all((beta > 0.0) & (beta <= 1.0)), "apex: β ∈ (0, 1]"
    w = model.viscous_weight(DT)
    assert np.allclose(update.deviatoric_stress, (1.0 - w) * s_tr, rtol=1e-15, atol=0), "apex: s = (1 − w) s_tr"


# 5. Impl-Ex -----------------------------------------------------------------------------------------------------

def test_implex_factor_limits():
    model = paper_model(relaxation_time=0.01)
    assert np.array_equal(mat.implex_factor(model, np.zeros(3), DT, DT), np.ones(3)), "β = 1 for m = 0 (exact)"
    m_old = np.array([0.01, 1.0, 100.0])
    for tau in (1e-6, 1e-9, 0.0):
        beta = mat.implex_factor(paper_model(relaxation_time=tau), m_old, 2 * DT, DT)
        limit = 1.0 / (1.0 + 2.0 * m_old)
        assert np.all(np.abs(beta - limit) <= tau / (2 * DT) + 1e-15), "β → 1/(1 + m̃) as τ_R → 0 (|err| <= τ_R/Δt)"
        assert np.all((beta > 0.0) & (beta <= 1.0)), "β ∈ (0, 1]"


def implex_error(substeps):
    """Constant-rate simple shear through yield (yield exactly at step ``substeps``); max over the path of
    ‖β s_tr − s‖ / R with β from the previous step's implicit multiplier, and the same over the steady tail."""
    rate = 1.0  # 1/s, ε̇_xy
    model = paper_model(relaxation_time=1.0e-9, slope=0.0)
    eps_yield = CONFINEMENT / (np.sqrt(2.0) * 2.0 * G)
    de = eps_yield / substeps
    dt = de / rate
    steps = 4 * substeps
    increments = np.tile([0.0, 0.0, 0.0, de], (steps, 1))
    history = mat.integrate_strain_path(model, increments, dt, -CONFINEMENT * mat.TRACE)
    s_tr = mat.trial_deviator(model, history["stress"][:-1], increments)
    beta = mat.implex_factor(model, history["multiplier"][:-1], dt, dt)
    error = mat.norm(beta[:, None] * s_tr - mat.deviator(history["stress"][1:])) / CONFINEMENT
    return error.max(), error[substeps + 3:].max()


def test_implex_deviator_matches_implicit_to_first_order():
    results = [implex_error(k) for k in (8, 16, 32)]
    peaks = np.array([r[0] for r in results])
    rates = peaks[:-1] / peaks[1:]
    assert np.all((rates > 1.9) & (rates < 2.1)), f"Impl-Ex error O(Δt): halves when Δt halves ([1.9, 2.1]): {rates}"
    assert all(r[1] <= 1e-6 * r[0] for r in results), "steady flow: Impl-Ex = implicit (1e-6 of the onset error)"


# 6. Objectivity -------------------------------------------------------------------------------------------------

def rotation_gradient(theta):
    c, s = np.cos(theta), np.sin(theta)
    rot = np.zeros((theta.size, 3, 3))
    rot[:, 0, 0], rot[:, 0, 1], rot[:, 1, 0], rot[:, 1, 1], rot[:, 2, 2] = c, -s, s, c, 1.0
    return rot


def test_transport_of_rigid_rotation_is_objective():
    model = paper_model(friction=0.8, cohesion=1e3)
    rng = np.random.default_rng(2)
    stress = rng.normal(scale=1e5, size=(20, 4)) - 1e5 * mat.TRACE
    theta = rng.uniform(-np.pi, np.pi, size=20)
    rot = rotation_gradient(theta)
    transported = mat.transport(stress, rot - np.eye(3))
    expected = mat.from_tensor(np.einsum("nij,njk,nlk->nil", rot, mat.to_tensor(stress), rot))
    scale = mat.norm(stress)
    assert np.all(mat.norm(transported - expected) <= 1e-12 * scale), "σ̂ = R σ Rᵀ (1e-12)"
    assert np.allclose(mat.norm(mat.deviator(transported)), mat.norm(mat.deviator(stress)), rtol=1e-12), \
        "‖dev σ‖ invariant (1e-12)"
    phi_before = model.yield_function(mat.deviator(stress), mat.mean_stress(stress))
    phi_after = model.yield_function(mat.deviator(transported), mat.mean_stress(transported))
    assert np.all(np.abs(phi_after - phi_before) <= 1e-12 * scale), "φ invariant (1e-12 ‖σ‖)"
    # the linearised transport used in the forms differs from the exact one at O(θ²)
    gaps = []
    for angle in (1e-2, 5e-3):
        grad = rotation_gradient(np.full(20, angle)) - np.eye(3)
        t = mat.to_tensor(stress)
        linear = mat.from_tensor(t + grad @ t + t @ np.swapaxes(grad, 1, 2))
        gaps.append(np.max(mat.norm(mat.transport(stress, grad) - linear) / scale))
    assert 3.8 < gaps[0] / gaps[1] < 4.2, "linearised transport error O(θ²) (ratio 4 ± 0.2 when θ halves)"


# 7. Consistent tangent vs central differences -----------------------------------------------------------------

def regularised_deviator(model, stress_old, strain, pressure, dt):
    return mat.return_map(model, mat.trial_deviator(model, stress_old, strain), pressure, dt).deviatoric_stress


@pytest.mark.parametrize("state", ["elastic", "plastic", "apex_adjacent", "apex"])
@pytest.mark.parametrize("relaxation_time", [0.0, 2.0e-3])
def test_consistent_tangent_matches_central_differences(state, relaxation_time):
    model = paper_model(friction=0.9, cohesion=2.0e3, relaxation_time=relaxation_time)
    rng = np.random.default_rng(3)
    n = 6
    stress_old = mat.deviator(rng.normal(size=(n, 4)))
    strain = mat.deviator(rng.normal(size=(n, 4)))
    pressure = np.full(n, -CONFINEMENT)
    target = {"elastic": 0.5, "plastic": 2.0, "apex_adjacent": 1.0e3, "apex": 1.0}[state]
    if state == "apex_adjacent":   # R = 1e-3 ‖s_tr‖ > 0, tiny cone just before the apex
        pressure = np.full(n, (model.cohesion - 20.0) / model.friction)
    if state == "apex":            # R = 0 with margin: tensile beyond the apex
        pressure = np.full(n, 2.0 * model.cohesion / model.friction)
    radius = np.maximum(model.yield_radius(pressure), 20.0)
    # scale the old deviator and strain so that ‖s_tr‖ = target·R
    s_tr = mat.trial_deviator(model, stress_old, strain)
    factor = target * radius / mat.norm(s_tr)
    stress_old, strain = stress_old * factor[:, None], strain * factor[:, None]
    s_tr = mat.trial_deviator(model, stress_old, strain)
    ds_de, ds_dp = mat.consistent_tangent(model, s_tr, pressure, DT)
    h = 1e-6 * np.max(np.abs(strain))
    fd = np.zeros((n, 4, 4))
    for j in range(4):
        e = np.zeros(4)
        e[j] = h
        fd[:, :, j] = (regularised_deviator(model, stress_old, strain + e, pressure, DT)
                       - regularised_deviator(model, stress_old, strain - e, pressure, DT)) / (2 * h)
    err = np.linalg.norm(fd - ds_de, axis=(1, 2)) / np.maximum(np.linalg.norm(ds_de, axis=(1, 2)), 2.0 * G)
    assert np.all(err <= 1e-6), f"ds/dΔε vs central FD, relative 1e-6 (Frobenius, of max(‖D‖, 2G)): {err.max():.2e}"
    hp = 1e-3 * np.min(np.abs(radius)) / model.friction   # never crosses the apex
    fd_p = (regularised_deviator(model, stress_old, strain, pressure + hp, DT)
            - regularised_deviator(model, stress_old, strain, pressure - hp, DT)) / (2 * hp)
    err_p = mat.norm(fd_p - ds_dp) / np.maximum(mat.norm(ds_dp), model.friction)
    assert np.all(err_p <= 1e-6), f"ds/dp vs central FD, relative 1e-6 (of max(‖ds/dp‖, b1)): {err_p.max():.2e}"
    if state in ("elastic", "apex"):
        assert np.all(mat.norm(ds_dp) == 0.0), "ds/dp = 0 when elastic or beyond the apex"
    weighted = mat.WEIGHTS[None, :, None] * ds_de
    assert np.allclose(weighted, np.swapaxes(weighted, 1, 2), rtol=0, atol=1e-12 * G), "diag(W)·D symmetric"


# 8. Vectorisation -----------------------------------------------------------------------------------------------

def test_vectorised_update_equals_pointwise_loop():
    model = paper_model(friction=1.0, cohesion=1.0e3, relaxation_time=1.0e-3)
    rng = np.random.default_rng(4)
    n = 100_000
    stress_old = rng.normal(scale=5e4, size=(n, 4)) - 1e5 * mat.TRACE
    stress_old[: n // 10, :3] += 3e5   # some tensile states (apex)
    grad_du = rng.normal(scale=2e-3, size=(n, 3, 3))
    grad_du[:, 2, :2] = grad_du[:, :2, 2] = 0.0
    start = time.perf_counter()
    stress, update = mat.update_stress(model, stress_old, grad_du, DT)
    ds_de, ds_dp = mat.consistent_tangent(model, mat.trial_deviator(model, stress_old, grad_du),
                                          mat.mean_stress(stress), DT)
    elapsed = time.perf_counter() - start
    print(f"100k-point update + tangent: {elapsed:.3f} s")
    assert np.any(update.plastic_factor < 1.0) and np.any(update.plastic_factor == 1.0), "mix of plastic and elastic"
    picks = rng.choice(n, size=50, replace=False)
    for i in picks:
        s_i, u_i = mat.update_stress(model, stress_old[i:i + 1], grad_du[i:i + 1], DT)
        d_i, p_i = mat.consistent_tangent(model, mat.trial_deviator(model, stress_old[i:i + 1], grad_du[i:i + 1]),
                                          mat.mean_stress(s_i), DT)
        assert np.allclose(s_i[0], stress[i], rtol=1e-14, atol=1e-14 * 1e5), "vectorised = loop (stress, 1e-14)"
        assert np.allclose(u_i.multiplier[0], update.multiplier[i], rtol=1e-14), "vectorised = loop (multiplier)"
        assert np.allclose(d_i[0], ds_de[i], rtol=1e-14, atol=1e-14 * G), "vectorised = loop (tangent)"
        assert np.allclose(p_i[0], ds_dp[i], rtol=1e-14, atol=1e-15), "vectorised = loop (ds/dp)"


def test_invalid_parameters_raise_config_error():
    with pytest.raises(ConfigError):
        paper_model(friction=-1.0)
    with pytest.raises(ConfigError):
        mat.DruckerPrager(0.0, A1, 0.0, 1.0, 0.0, 0.0)
