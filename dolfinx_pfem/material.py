"""Integration-point stress update: hypoelastic Drucker–Prager, deviatoric flow, Duvaut–Lions (Cante 2014, Box 1).

One job: given the old stress and the kinematic increment at n points, return the new stress and the state that must
be stored, vectorised over the points (numpy only, no dolfinx; no Python loop over points).

Conventions
-----------
* Stress and strain are ``(n, 4)`` arrays of TENSOR components ``(xx, yy, zz, xy)`` in plane strain and
  ``(rr, zz, θθ, rz)`` in axisymmetry: index 2 is the out-of-plane / hoop component, index 3 the in-plane shear as the
  tensor component (ε_xy, not the engineering γ = 2 ε_xy). Units: stress in Pa, strain dimensionless.
* Tension positive. Mean stress ``p = tr σ / 3`` is NEGATIVE in compression; ``p_c = max(−p, 0)`` is the compressive
  pressure.
* ``‖s‖ = sqrt(s0² + s1² + s2² + 2 s3²)`` (Frobenius norm of the 3×3 tensor); the double contraction of two 4-vectors
  is ``a : b = Σ_i W_i a_i b_i`` with ``W = (1, 1, 1, 2)``. Yield function ``φ = ‖dev σ‖ + b1·p − b2``.
* Displacement-increment gradients are ``(n, 3, 3)``: the in-plane 2×2 block of ∇Δu plus ``[2, 2]`` = hoop strain
  ``Δu_r / r`` (axisymmetric) or 0 (plane strain); the entries coupling index 2 to the plane must be zero.
  ``ΔF = I + ∇Δu``.

Kinematic input (two accepted shapes)
-------------------------------------
``trial_deviator``, ``update_stress`` and ``integrate_strain_path`` take the increment either as

* a displacement-increment gradient ``(..., 3, 3)``: finite increment, the old stress is transported exactly,
  ``σ̂ = ΔF σ_n ΔFᵀ`` (objective; Lie transport of the reference model's Eq. 4), and the strain increment is
  the midpoint one, ``Δε = sym(∇Δu (I + ½∇Δu)⁻¹)`` (objective: zero for a rigid rotation); or
* a strain increment 4-vector ``(..., 4)``: infinitesimal increment, ``σ̂ = σ_n`` (no transport). Material-point tests
  use this to get closed-form elastic responses (``s = 2G dev ε`` exactly).

The forms use the linearised transport ``σ + ∇Δu σ + σ ∇Δuᵀ`` and ``sym ∇Δu``, which agree with the material
update to first order in ∇Δu; the stress that is stored (and so accumulates over steps) is the material update's.
Plain ``sym ∇Δu`` would not be objective at second order: a rigid rotation by θ gives ``(cos θ − 1)`` normal
strains each step, which accumulate in a rigidly turning mill charge into a spurious deviator that reaches the
yield cone. ``tests/test_objectivity.py`` guards the invariant: the strain increment of a rigid rotation is zero
and a block turned ten revolutions at the mill's step angle stays stress-free.

Update per step
---------------
1. ``σ̂`` as above; 2. ``s_tr = dev σ̂ + 2G dev Δε``;
3. radial return to the cone at the GIVEN mean stress ``p`` (in the u-p solver ``p`` is the solved field):
   ``R = max(b2 − b1 p, 0)``, ``α = min(1, R/‖s_tr‖)``, ``s_ep = α s_tr``, dimensionless multiplier
   ``m = 2GΔλ = 1/α − 1`` (``s_ep = s_tr/(1 + m)``);
4. Duvaut–Lions, backward Euler: ``s = (s_tr + (Δt/τ_R) s_ep)/(1 + Δt/τ_R) = s_tr + w (s_ep − s_tr)`` with
   ``w = Δt/(Δt + τ_R)``. ``τ_R = 0`` is accepted as the rate-independent limit (w = 1, s = s_ep).

Apex / tension (``b2 − b1 p ≤ 0``): ``R = 0``, ``s_ep = 0``, ``α = 0`` and the multiplier is capped at
``MAX_MULTIPLIER`` (finite; no NaN/inf/warnings). A deviatoric return cannot change the given pressure, so there the
elastoplastic ``φ = b1 p − b2 > 0``, and ``StressUpdate.yield_function`` is ≤ 0 up to round-off only away from the
apex (``tests/test_material.py``: ``test_simple_shear_under_confinement`` asserts φ ≤ 1e-9 σ_c on a sheared path,
``test_apex_returns_zero_deviator_cleanly`` the apex values).

Pressure in the material-point driver (``update_stress``): hypoelastic with explicit bulk modulus,
``p_{n+1} = p_n + κ(p_n) tr Δε``, ``κ(p) = a1 + a2 p_c`` — the same law as the mass equation of the u-p forms.

Friction-angle equivalences (checked by simulated tests in ``tests/test_material.py``), b2 = 0, compression
magnitudes σ1 ≥ σ2 ≥ σ3 and Mohr–Coulomb ``sin φ = (σ1 − σ3)/(σ1 + σ3)``:

* Triaxial compression (σ2 = σ3): ``‖s‖ = √(2/3)(σ1 − σ3)``, ``p_c = (σ1 + 2σ3)/3``; on the cone this gives
  ``sin φ = 3 b1/(2√6 + b1) = 3√3α/(2 + √3α)`` with ``α = b1/(3√2)`` (b1 = 1 → 30.57°, b1 = 1.15 → 34.78°).
* Plane strain (ε_zz = 0) with deviatoric flow: in steady plastic flow the stress is stationary, so the elastic
  strain rate vanishes and ε̇_zz = 0 = λ̇ s_zz, hence ``s_zz → 0`` (the radial return multiplies s_zz by α < 1 every
  plastic step). Then ``σ_zz = p = (σ1 + σ3)/2``, ``s = ±(σ1 − σ3)/2`` in-plane, ``‖s‖ = (σ1 − σ3)/√2`` and
  ``‖s‖ = b1 p_c`` gives ``sin φ_ps = b1/√2``.

Consistent tangent (fully implicit Newton variant): ``consistent_tangent`` returns ``ds/dΔε`` as ``(n, 4, 4)`` with
``ds_i = Σ_j D_ij dΔε_j`` where ``dΔε_j`` are TENSOR components (``dΔε_3`` perturbs ε_xy = ε_yx together; no factor 2
in D). In a weak form use ``δε : ds = Σ_i W_i δε_i ds_i``; ``diag(W)·D`` is symmetric. It also returns ``ds/dp``
``(n, 4)`` (R depends on p). Both are taken at a fixed transported stress σ̂: the geometric (transport) part of the
linearisation belongs to the forms.

Entry points besides the return map: ``update_stress`` (one vectorised step, the material-point driver), the
methods ``DruckerPrager.yield_function`` / ``viscous_weight``, and ``consistent_tangent(model, trial_deviator,
pressure, dt) -> (ds_dstrain, ds_dpressure)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from dolfinx_pfem.errors import ConfigError

Array = npt.NDArray[np.float64]

TRACE = np.array([1.0, 1.0, 1.0, 0.0])
"""Trace selector: ``tr a = a @ TRACE``; also the 4-vector of the identity tensor."""
WEIGHTS = np.array([1.0, 1.0, 1.0, 2.0])
"""Contraction weights for tensor-component shear: ``a : b = Σ W a b``."""
DEVIATORIC_PROJECTOR = np.eye(4) - np.outer(TRACE, TRACE) / 3.0
"""``dev a = DEVIATORIC_PROJECTOR @ a`` for a 4-vector a."""
MAX_MULTIPLIER = 1.0e15
"""Cap on the dimensionless multiplier 2GΔλ (reached only at the apex, where it is formally infinite)."""


@dataclass(frozen=True)
class Hypoelastic:
    """The paper's elasticity, which every flow law shares: shear modulus G and κ(p) = a1 + a2·p_c."""

    shear_modulus: float
    """G, Pa (> 0)."""
    bulk_modulus: float
    """a1, Pa (> 0): bulk modulus at zero pressure."""
    bulk_modulus_slope: float
    """a2, dimensionless (≥ 0): κ(p) = a1 + a2·p_c."""

    def __post_init__(self) -> None:
        self._check_parameters(positive=("shear_modulus", "bulk_modulus"), non_negative=("bulk_modulus_slope",))

    def _check_parameters(self, positive: tuple[str, ...] = (), non_negative: tuple[str, ...] = ()) -> None:
        """ConfigError naming the class, the field and its value for a non-finite or out-of-range parameter."""
        for names, ok, bound in ((positive, lambda v: v > 0.0, "> 0"), (non_negative, lambda v: v >= 0.0, ">= 0")):
            for name in names:
                value = getattr(self, name)
                if not (np.isfinite(value) and ok(value)):
                    raise ConfigError(f"{type(self).__name__}.{name} must be finite and {bound}, got {value!r}")

    def tangent_bulk_modulus(self, pressure: npt.ArrayLike) -> Array:
        """κ(p) = a1 + a2·max(−p, 0), Pa, at mean stress p (Pa, negative in compression)."""
        return self.bulk_modulus + self.bulk_modulus_slope * np.maximum(-np.asarray(pressure, dtype=float), 0.0)


@dataclass(frozen=True)
class DruckerPrager(Hypoelastic):
    """Material parameters of the hypoelastic Drucker–Prager model with Duvaut–Lions regularisation (paper Box 1)."""

    friction: float
    """b1, dimensionless (≥ 0): slope of the yield line in the (p, ‖s‖) plane."""
    cohesion: float
    """b2, Pa (≥ 0): ‖s‖ at yield under zero mean stress."""
    relaxation_time: float
    """τ_R, s (≥ 0): Duvaut–Lions relaxation time; 0 is the rate-independent limit."""

    def __post_init__(self) -> None:
        super().__post_init__()
        self._check_parameters(non_negative=("friction", "cohesion", "relaxation_time"))

    def yield_radius(self, pressure: npt.ArrayLike) -> Array:
        """Cone radius R = max(b2 − b1·p, 0), Pa: the largest admissible ‖dev σ‖ at mean stress p."""
        return np.maximum(self.cohesion - self.friction * np.asarray(pressure, dtype=float), 0.0)

    def yield_function(self, deviatoric_stress: npt.ArrayLike, pressure: npt.ArrayLike) -> Array:
        """φ = ‖s‖ + b1·p − b2, Pa, for deviator s (..., 4) and mean stress p (...)."""
        return norm(deviatoric_stress) + self.friction * np.asarray(pressure, dtype=float) - self.cohesion

    def return_map(self, trial_deviator: npt.ArrayLike, pressure: npt.ArrayLike, dt: npt.ArrayLike) -> StressUpdate:
        """The module's ``return_map`` with these parameters (the interface the u-p step calls on any law)."""
        return return_map(self, trial_deviator, pressure, dt)

    def viscous_weight(self, dt: npt.ArrayLike) -> Array:
        """w = Δt/(Δt + τ_R) = (Δt/τ_R)/(1 + Δt/τ_R) ∈ (0, 1]: weight of s_ep in the Duvaut–Lions update.

        Args:
            dt: time step Δt > 0, s (scalar or per point).
        """
        dt = np.asarray(dt, dtype=float)
        if np.any(~(dt > 0.0)):
            raise ValueError(f"time step must be > 0, got {dt!r}")
        return dt / (dt + self.relaxation_time)


@dataclass(frozen=True)
class StressUpdate:
    """Result of ``return_map`` at n points."""

    deviatoric_stress: Array
    """s_{n+1}, Duvaut–Lions-regularised deviator, Pa, (n, 4)."""
    elastoplastic_deviator: Array
    """s_ep, the rate-independent return, Pa, (n, 4)."""
    multiplier: Array
    """m = 2GΔλ ≥ 0, dimensionless, (n,): s_ep = s_tr/(1 + m); capped at MAX_MULTIPLIER at the apex."""
    plastic_factor: Array
    """α = ‖s_ep‖/‖s_tr‖ = 1/(1 + m) ∈ [0, 1], (n,): 1 elastic, 0 at the apex."""
    yield_function: Array
    """φ(s_ep, p), Pa, (n,): ≤ 0 up to round-off except in tension beyond the apex (b2 − b1 p < 0)."""


def to_tensor(v4: npt.ArrayLike) -> Array:
    """4-vector (..., 4) of tensor components → symmetric 3×3 tensor (..., 3, 3)."""
    v4 = np.asarray(v4, dtype=float)
    t = np.zeros(v4.shape[:-1] + (3, 3))
    t[..., 0, 0] = v4[..., 0]
    t[..., 1, 1] = v4[..., 1]
    t[..., 2, 2] = v4[..., 2]
    t[..., 0, 1] = t[..., 1, 0] = v4[..., 3]
    return t


def from_tensor(t: npt.ArrayLike) -> Array:
    """3×3 tensor (..., 3, 3) → 4-vector (..., 4) of its symmetric part's (00, 11, 22, 01) components."""
    t = np.asarray(t, dtype=float)
    return np.stack([t[..., 0, 0], t[..., 1, 1], t[..., 2, 2], 0.5 * (t[..., 0, 1] + t[..., 1, 0])], axis=-1)


def mean_stress(v4: npt.ArrayLike) -> Array:
    """p = tr a / 3 of 4-vectors (..., 4) → (...)."""
    return np.asarray(v4, dtype=float) @ TRACE / 3.0


def deviator(v4: npt.ArrayLike) -> Array:
    """dev a = a − (tr a / 3) I of 4-vectors (..., 4)."""
    v4 = np.asarray(v4, dtype=float)
    return v4 - mean_stress(v4)[..., None] * TRACE


def norm(v4: npt.ArrayLike) -> Array:
    """Frobenius norm sqrt(a : a) of 4-vectors (..., 4) with tensor-component shear."""
    v4 = np.asarray(v4, dtype=float)
    return np.sqrt((v4 * v4) @ WEIGHTS)


def transport(stress: npt.ArrayLike, grad_du: npt.ArrayLike) -> Array:
    """Objective transport of the old stress, σ̂ = ΔF σ ΔFᵀ with ΔF = I + ∇Δu; (n, 4), (n, 3, 3) → (n, 4), Pa."""
    df = np.eye(3) + np.asarray(grad_du, dtype=float)
    return from_tensor(df @ to_tensor(stress) @ np.swapaxes(df, -1, -2))


def strain_increment(grad_du: npt.ArrayLike) -> Array:
    """Midpoint strain increment Δε = sym(∇Δu · (I + ½∇Δu)⁻¹), a 4-vector (n, 4) of tensor components.

    ∇Δu (I + ½∇Δu)⁻¹ is the gradient of Δu on the midpoint configuration x_{n+½} (Hughes & Winget 1980). For a
    rigid rotation ΔF = R it is 2(R − I)(R + I)⁻¹, which is skew, so Δε = 0 exactly: the increment is objective
    (guarded by tests/test_objectivity.py). A uniaxial stretch e gives e/(1 + e/2).
    """
    grad = np.asarray(grad_du, dtype=float)
    # M = I + ½∇Δu is block-diagonal (in-plane 2×2, hoop 1×1): invert it in closed form.
    a, b = 1.0 + 0.5 * grad[..., 0, 0], 0.5 * grad[..., 0, 1]
    c, d = 0.5 * grad[..., 1, 0], 1.0 + 0.5 * grad[..., 1, 1]
    det = a * d - b * c
    inverse = np.zeros_like(grad)
    inverse[..., 0, 0], inverse[..., 0, 1] = d / det, -b / det
    inverse[..., 1, 0], inverse[..., 1, 1] = -c / det, a / det
    inverse[..., 2, 2] = 1.0 / (1.0 + 0.5 * grad[..., 2, 2])
    return from_tensor(grad @ inverse)


def _is_gradient(increment: Array) -> bool:
    return increment.shape[-2:] == (3, 3)


def _strain(increment: Array) -> Array:
    return strain_increment(increment) if _is_gradient(increment) else increment


def trial_deviator(model: DruckerPrager, stress_old: npt.ArrayLike, increment: npt.ArrayLike) -> Array:
    """Elastic trial deviator s_tr = dev σ̂ + 2G dev Δε, Pa, (n, 4).

    Args:
        model: material parameters.
        stress_old: σ_n, Pa, (n, 4).
        increment: ∇Δu (n, 3, 3) (finite, exact transport) or Δε (n, 4) (infinitesimal, σ̂ = σ_n).
    """
    stress_old = np.asarray(stress_old, dtype=float)
    increment = np.asarray(increment, dtype=float)
    transported = transport(stress_old, increment) if _is_gradient(increment) else stress_old
    return deviator(transported) + 2.0 * model.shear_modulus * deviator(_strain(increment))


def _radial_return(model: DruckerPrager, s_tr: Array, pressure: Array) -> tuple[Array, Array]:
    """Plastic mask and α = min(1, R/‖s_tr‖) (1 where ‖s_tr‖ ≤ R, including s_tr = 0), without 0/0."""
    trial_norm = norm(s_tr)
    radius = model.yield_radius(pressure)
    plastic = trial_norm > radius
    alpha = np.divide(radius, trial_norm, out=np.ones_like(trial_norm), where=plastic)
    return plastic, alpha


def return_map(model: DruckerPrager, trial_deviator: npt.ArrayLike, pressure: npt.ArrayLike,
               dt: npt.ArrayLike) -> StressUpdate:
    """Radial return of the trial deviator to the cone at the given mean stress, then Duvaut–Lions regularisation.

    Args:
        model: material parameters.
        trial_deviator: s_tr, Pa, (n, 4).
        pressure: mean stress p of the new state, Pa, (n,) (negative in compression).
        dt: time step Δt > 0, s.

    Returns:
        The regularised and elastoplastic deviators, multiplier, plastic factor and elastoplastic yield function.
    """
    s_tr = np.asarray(trial_deviator, dtype=float)
    pressure = np.asarray(pressure, dtype=float)
    _, alpha = _radial_return(model, s_tr, pressure)
    multiplier = np.divide(1.0 - alpha, alpha, out=np.full_like(alpha, MAX_MULTIPLIER),
                           where=alpha * MAX_MULTIPLIER > 1.0)
    s_ep = alpha[..., None] * s_tr
    w = np.asarray(model.viscous_weight(dt))[..., None]
    return StressUpdate(deviatoric_stress=s_tr + w * (s_ep - s_tr), elastoplastic_deviator=s_ep,
                        multiplier=multiplier, plastic_factor=alpha,
                        yield_function=model.yield_function(s_ep, pressure))


def update_stress(model: DruckerPrager, stress_old: npt.ArrayLike, increment: npt.ArrayLike,
                  dt: npt.ArrayLike) -> tuple[Array, StressUpdate]:
    """One material-point step: hypoelastic pressure p_{n+1} = p_n + κ(p_n) tr Δε, deviator by trial + return_map.

    Args:
        model: material parameters.
        stress_old: σ_n, Pa, (n, 4).
        increment: ∇Δu (n, 3, 3) or Δε (n, 4), see the module docstring.
        dt: time step Δt > 0, s.

    Returns:
        σ_{n+1} = s_{n+1} + p_{n+1} I, Pa, (n, 4), and the ``StressUpdate`` of the step.
    """
    stress_old = np.asarray(stress_old, dtype=float)
    increment = np.asarray(increment, dtype=float)
    p_old = mean_stress(stress_old)
    pressure = p_old + model.tangent_bulk_modulus(p_old) * (_strain(increment) @ TRACE)
    update = model.return_map(trial_deviator(model, stress_old, increment), pressure, dt)
    return update.deviatoric_stress + pressure[..., None] * TRACE, update


def implex_factor(model: DruckerPrager, multiplier_old: npt.ArrayLike, dt: npt.ArrayLike,
                  dt_old: npt.ArrayLike) -> Array:
    """Impl-Ex deviator factor β (Oliver et al. 2008): s = β s_tr in the equilibrium solve, known before it.

    The multiplier is extrapolated from the previous implicit one, m̃ = m_n Δt/Δt_old, and
    β = (1 + (Δt/τ_R)/(1 + m̃))/(1 + Δt/τ_R) = 1 − w + w/(1 + m̃) ∈ (0, 1].

    Args:
        model: material parameters.
        multiplier_old: m_n = 2GΔλ_n of the previous step's implicit return, (n,).
        dt: current time step, s.
        dt_old: previous time step, s.
    """
    extrapolated = np.asarray(multiplier_old, dtype=float) * np.asarray(dt, dtype=float) / np.asarray(dt_old, float)
    w = model.viscous_weight(dt)
    return 1.0 - w + w / (1.0 + extrapolated)


def return_map_tangent(model: DruckerPrager, trial_deviator: npt.ArrayLike, pressure: npt.ArrayLike,
                       dt: npt.ArrayLike) -> tuple[Array, Array]:
    """Derivatives of the regularised deviator s of ``return_map`` with respect to its arguments s_tr and p.

    With n = s_tr/‖s_tr‖ and α as in ``return_map``: ds_ep/ds_tr = α (I − n ⊗ W n) when plastic, I when elastic;
    ds/ds_tr = (1 − w) I + w ds_ep/ds_tr and ds/dp = w (dR/dp) n with dR/dp = −b1 where R > 0, else 0.

    Args:
        model: material parameters.
        trial_deviator: s_tr, Pa, (n, 4).
        pressure: mean stress p, Pa, (n,).
        dt: time step Δt > 0, s.

    Returns:
        ``ds_dtrial`` (n, 4, 4), dimensionless, acting on tensor-component 4-vectors (``ds_i = Σ_j T_ij ds_tr_j``),
        and ``ds_dpressure`` (n, 4), dimensionless.
    """
    s_tr = np.asarray(trial_deviator, dtype=float)
    pressure = np.asarray(pressure, dtype=float)
    plastic, alpha = _radial_return(model, s_tr, pressure)
    direction = np.divide(s_tr, norm(s_tr)[..., None], out=np.zeros_like(s_tr), where=plastic[..., None])
    dsep_dstr = alpha[..., None, None] * (np.eye(4) - direction[..., :, None] * (direction * WEIGHTS)[..., None, :])
    w = np.asarray(model.viscous_weight(dt))
    ds_dtrial = (1.0 - w[..., None, None]) * np.eye(4) + w[..., None, None] * dsep_dstr
    dradius_dp = np.where(model.cohesion - model.friction * pressure > 0.0, -model.friction, 0.0)
    return ds_dtrial, (w * dradius_dp)[..., None] * direction


def consistent_tangent(model: DruckerPrager, trial_deviator: npt.ArrayLike, pressure: npt.ArrayLike,
                       dt: npt.ArrayLike) -> tuple[Array, Array]:
    """Derivatives of the regularised deviator s of ``return_map`` with respect to the strain increment and p.

    ds/dΔε = 2G (ds/ds_tr) P_dev at a fixed transported stress σ̂ (see ``return_map_tangent``).

    Returns:
        ``ds_dstrain`` (n, 4, 4), Pa, acting on tensor-component strain 4-vectors (no factor 2 on shear, see the
        module docstring); ``ds_dpressure`` (n, 4), dimensionless.
    """
    ds_dtrial, ds_dpressure = return_map_tangent(model, trial_deviator, pressure, dt)
    return 2.0 * model.shear_modulus * ds_dtrial @ DEVIATORIC_PROJECTOR, ds_dpressure


def integrate_strain_path(model: DruckerPrager, increments: npt.ArrayLike, dt: npt.ArrayLike,
                          stress0: npt.ArrayLike | None = None) -> dict[str, Array]:
    """Material-point driver: one point, m prescribed increments, ``update_stress`` per step.

    Args:
        model: material parameters.
        increments: Δε (m, 4) (infinitesimal) or ∇Δu (m, 3, 3) (finite, exact transport).
        dt: time step(s) Δt > 0, s, scalar or (m,).
        stress0: initial stress σ_0 (4,), Pa; zero if None (note: with b2 = 0 that is the apex).

    Returns:
        Histories indexed by step 0..m (index 0 = initial state): ``stress`` (m+1, 4), ``elastoplastic_deviator``
        (m+1, 4), ``multiplier`` (m+1,), ``plastic_factor`` (m+1,), ``yield_function`` (m+1,) (elastoplastic φ).
    """
    increments = np.asarray(increments, dtype=float)
    steps = increments.shape[0]
    dts = np.broadcast_to(np.asarray(dt, dtype=float), (steps,))
    stress = np.zeros((steps + 1, 4))
    if stress0 is not None:
        stress[0] = stress0
    history = {"stress": stress, "elastoplastic_deviator": np.zeros((steps + 1, 4)),
               "multiplier": np.zeros(steps + 1), "plastic_factor": np.ones(steps + 1),
               "yield_function": np.zeros(steps + 1)}
    history["elastoplastic_deviator"][0] = deviator(stress[0])
    history["yield_function"][0] = model.yield_function(deviator(stress[0]), mean_stress(stress[0]))
    for k in range(steps):
        new, update = update_stress(model, stress[k:k + 1], increments[k:k + 1], dts[k])
        stress[k + 1] = new[0]
        history["elastoplastic_deviator"][k + 1] = update.elastoplastic_deviator[0]
        history["multiplier"][k + 1] = update.multiplier[0]
        history["plastic_factor"][k + 1] = update.plastic_factor[0]
        history["yield_function"][k + 1] = update.yield_function[0]
    return history
