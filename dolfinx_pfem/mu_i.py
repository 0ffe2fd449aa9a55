"""The μ(I) law in the elasto-viscoplastic frame of the paper: hypoelastic below the static cone, μ(I) in flow.

One job: the return map of the μ(I) rheology (GDR MiDi 2004; Jop, Forterre & Pouliquen 2006),

  μ(I) = μs + (μ2 − μs)/(1 + I0/I),   I = γ̇ d/√(P/ρs),

for a deviator s (Pa, 4-vector of tensor components as in `material`) at mean stress p (P = max(−p, 0),
compression negative). In simple shear τ = ‖s‖/√2 and γ̇ = √2 ‖ε̇‖ (Frobenius norms), so the law reads
‖s‖ = √2 μ(I) P with I from the plastic shear rate of the step:

  γ̇_p = √2 (‖s_tr‖ − ‖s‖)/(2G Δt),

the radial return s = α s_tr of the trial deviator. Below the static cone (‖s_tr‖ ≤ √2 μs P) the step is
elastic. Above it ‖s‖ = x solves x = √2 P μ(I(x)), a quadratic in the plastic excess y = ‖s_tr‖ − x:

  c y² + (I0 + c (√2 P μ2 − ‖s_tr‖)) y − I0 (‖s_tr‖ − √2 P μs) = 0,   c = √2 d/(2G Δt √(P/ρs)),

whose positive root is taken in the cancellation-free form y = 2 I0 e/(B + √(B² + 4 c I0 e)), e =
‖s_tr‖ − √2 P μs. As Δt → ∞ or d → 0 (I → 0) it is the Drucker–Prager return with b1 = √2 μs; ‖s‖ <
√2 μ2 P always. The rate dependence is the law's own: there is no Duvaut–Lions relaxation (w = 1), and
the Impl-Ex step extrapolates the multiplier m = 1/α − 1 exactly as for Drucker–Prager (what is lagged:
μ(I) of the previous step's plastic rate, through m). Guarded by tests/test_mu_i.py.

The local law is ill-posed at low and high I (Barker et al. 2015). With A > 0 it becomes the nonlocal
granular fluidity law (Kamrin & Koval 2012; Henann & Kamrin 2013), well-posed with the length ℓ = A d:
the plastic rate is γ̇_p = g μ with a fluidity field g (1/s) that solves ℓ² ∇²g + g (μ − μ(I)) = 0,
I = g μ d/√(P/ρs) (the steady form of Zhang & Kamrin 2017, with the μ(I) above as its local law). Its
homogeneous solution is the local law; g spreads into neighbouring cells over ξ = ℓ/√|μ − μs|, so slow
regions next to flowing ones creep and the width of a shear zone is set by ℓ, not by the mesh. The
return is s = s_tr/(1 + G Δt g/P), with g solved over the mesh together with the stress ratio of the
same step (`dolfinx_pfem.fluidity`); lagged as before: the multiplier m = G Δt g/P in the Impl-Ex
momentum solve. Guarded by tests/test_fluidity.py.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from dolfinx_pfem.errors import ConfigError
from dolfinx_pfem.material import MAX_MULTIPLIER, Array, Hypoelastic, StressUpdate, norm

SQRT2 = np.sqrt(2.0)


@dataclass(frozen=True)
class MuI(Hypoelastic):
    """Material parameters of the hypoelastic μ(I) model."""

    mu_static: float
    """μs (≥ 0): friction coefficient τ/P at I → 0."""
    mu_dynamic: float
    """μ2 (> μs): friction coefficient as I → ∞."""
    inertial_number_ref: float
    """I0 (> 0): the inertial number at which μ is halfway from μs to μ2."""
    grain_diameter: float
    """d, m (> 0)."""
    grain_density: float
    """ρs, kg/m³ (> 0): the grains' intrinsic density."""
    nonlocal_amplitude: float = 0.0
    """A (≥ 0): the cooperativity length ℓ = A d of the granular fluidity (0: the local law)."""

    def __post_init__(self) -> None:
        super().__post_init__()
        self._check_parameters(positive=("inertial_number_ref", "grain_diameter", "grain_density"),
                               non_negative=("mu_static", "nonlocal_amplitude"))
        if not (np.isfinite(self.mu_dynamic) and self.mu_dynamic > self.mu_static):
            raise ConfigError(f"MuI.mu_dynamic must exceed mu_static = {self.mu_static!r}, got {self.mu_dynamic!r}")

    @property
    def friction(self) -> float:
        """b1 = √2 μs: the Drucker–Prager slope of the static cone (the law at I → 0)."""
        return SQRT2 * self.mu_static

    cohesion = 0.0
    """b2, Pa: none."""
    relaxation_time = 0.0
    """τ_R, s: none (the rate dependence is μ(I))."""

    def yield_radius(self, pressure: npt.ArrayLike) -> Array:
        """Static cone radius √2 μs max(−p, 0), Pa: the largest ‖dev σ‖ at rest."""
        return self.friction * np.maximum(-np.asarray(pressure, dtype=float), 0.0)

    def yield_function(self, deviatoric_stress: npt.ArrayLike, pressure: npt.ArrayLike) -> Array:
        """The static cone's φ = ‖s‖ − √2 μs max(−p, 0), Pa, for deviator s (..., 4) and mean stress p (...)."""
        return norm(deviatoric_stress) - self.yield_radius(pressure)

    def viscous_weight(self, dt: npt.ArrayLike) -> Array:
        """w = 1 for any Δt > 0: the return is not relaxed (see the module docstring)."""
        dt = np.asarray(dt, dtype=float)
        if np.any(~(dt > 0.0)):
            raise ValueError(f"time step must be > 0, got {dt!r}")
        return np.ones_like(dt)

    def friction_coefficient(self, inertial_number: npt.ArrayLike) -> Array:
        """μ(I) = μs + (μ2 − μs) I/(I0 + I), dimensionless, for I ≥ 0."""
        inertial_number = np.asarray(inertial_number, dtype=float)
        return self.mu_static + (self.mu_dynamic - self.mu_static) * inertial_number / (
            self.inertial_number_ref + inertial_number)

    def inertial_number(self, shear_rate: npt.ArrayLike, pressure: npt.ArrayLike) -> Array:
        """I = γ̇ d/√(P/ρs) for a shear rate γ̇ (1/s) at mean stress p (Pa); inf where P = 0 < γ̇."""
        compression = np.maximum(-np.asarray(pressure, dtype=float), 0.0)
        scale = self.grain_diameter * np.sqrt(self.grain_density)
        rate = np.asarray(shear_rate, dtype=float)
        return np.divide(rate * scale, np.sqrt(compression), out=np.where(rate > 0.0, np.inf, 0.0),
                         where=compression > 0.0)

    def return_map(self, trial_deviator: npt.ArrayLike, pressure: npt.ArrayLike, dt: npt.ArrayLike) -> StressUpdate:
        """Radial return of s_tr (Pa, (n, 4)) at mean stress p (Pa, (n,)) over Δt (s) onto ‖s‖ = √2 μ(I) P."""
        s_tr = np.asarray(trial_deviator, dtype=float)
        pressure = np.asarray(pressure, dtype=float)
        dt = np.asarray(dt, dtype=float)
        trial_norm = norm(s_tr)
        compression = np.maximum(-pressure, 0.0)
        static = SQRT2 * self.mu_static * compression
        excess = trial_norm - static
        plastic = excess > 0.0
        scale = self.grain_diameter * np.sqrt(self.grain_density)
        c = np.divide(SQRT2 * scale, 2.0 * self.shear_modulus * dt * np.sqrt(compression),
                      out=np.zeros_like(compression), where=compression > 0.0)
        i0 = self.inertial_number_ref
        b = i0 + c * (SQRT2 * self.mu_dynamic * compression - trial_norm)
        removed = np.where(plastic, 2.0 * i0 * np.maximum(excess, 0.0)
                           / (b + np.sqrt(b * b + 4.0 * c * i0 * np.maximum(excess, 0.0))), 0.0)
        alpha = np.divide(trial_norm - removed, trial_norm, out=np.ones_like(trial_norm), where=plastic)
        alpha = np.where(plastic & (compression <= 0.0), 0.0, alpha)
        multiplier = np.divide(1.0 - alpha, alpha, out=np.full_like(alpha, MAX_MULTIPLIER),
                               where=alpha * MAX_MULTIPLIER > 1.0)
        s = alpha[..., None] * s_tr
        rate = SQRT2 * removed / (2.0 * self.shear_modulus * dt)       # γ̇_p of the step
        mu = self.friction_coefficient(np.where(compression > 0.0, self.inertial_number(rate, pressure), 0.0))
        return StressUpdate(deviatoric_stress=s, elastoplastic_deviator=s, multiplier=multiplier,
                            plastic_factor=alpha, yield_function=alpha * trial_norm - SQRT2 * mu * compression)

    # ------------------------------------------------------------------ nonlocal granular fluidity
    @property
    def cooperativity_length(self) -> float:
        """ℓ = A d, m: the length over which the fluidity spreads (ξ = ℓ/√|μ − μs| near the local state)."""
        return self.nonlocal_amplitude * self.grain_diameter

    def step_coefficients(self, trial_deviator: npt.ArrayLike, pressure: npt.ArrayLike, dt: float):
        """Per point, the three numbers that tie the stress ratio of the step to a fluidity g (1/s):
        μ_tr = ‖s_tr‖/(√2 P), k = G Δt/P (s) and C = d √(ρs/P) (s), so that μ(g) = μ_tr/(1 + k g) and
        I(g) = C g μ(g); all zero where P = 0 (no shear strength: s = 0 there)."""
        compression = np.maximum(-np.asarray(pressure, dtype=float), 0.0)
        loaded = compression > 0.0
        safe = np.where(loaded, compression, 1.0)
        ratio = np.where(loaded, norm(trial_deviator) / (SQRT2 * safe), 0.0)
        relaxation = np.where(loaded, self.shear_modulus * dt / safe, 0.0)
        inertia = np.where(loaded, self.grain_diameter * np.sqrt(self.grain_density / safe), 0.0)
        return ratio, relaxation, inertia

    def fluidity_source(self, fluidity: npt.ArrayLike, ratio, relaxation, inertia) -> tuple[Array, Array]:
        """f(g) = g (μ(g) − μ(I(g))) (1/s) and df/dg: the source of ℓ² ∇²g + f(g) = 0 (Zhang & Kamrin's
        steady fluidity equation with the local law above). f = 0 at g = 0 and at the local return's
        fluidity; df/dg < 0 there when μ_tr > μs, so that root is the stable one."""
        g = np.asarray(fluidity, dtype=float)
        denominator = 1.0 + relaxation * g
        mu = ratio / denominator
        dmu = -ratio * relaxation / denominator**2
        inertial = inertia * g * mu
        dinertial = inertia * (mu + g * dmu)
        i0, span = self.inertial_number_ref, self.mu_dynamic - self.mu_static
        local = self.mu_static + span * inertial / (i0 + inertial)
        dlocal = span * i0 / (i0 + inertial) ** 2 * dinertial
        return g * (mu - local), (mu - local) + g * (dmu - dlocal)

    def local_fluidity(self, trial_deviator: npt.ArrayLike, pressure: npt.ArrayLike, dt: float) -> Array:
        """g = γ̇_p/μ of the local return (1/s): the root of f(g) = 0 where μ_tr > μs, else 0."""
        update = self.return_map(trial_deviator, pressure, dt)
        ratio, relaxation, _ = self.step_coefficients(trial_deviator, pressure, dt)
        return np.divide(update.multiplier, relaxation, out=np.zeros_like(ratio),
                         where=(relaxation > 0.0) & (update.multiplier < MAX_MULTIPLIER))

    def fluidity_return(self, trial_deviator: npt.ArrayLike, pressure: npt.ArrayLike, dt: float,
                        fluidity: npt.ArrayLike) -> StressUpdate:
        """s = s_tr/(1 + k g) at the fluidity g (1/s) of each point: γ̇_p = g μ, the nonlocal flow rule; s = 0
        where P = 0. The stress ratio is capped at μ2 (the local law's bound, reached only where g lags a
        sudden load)."""
        s_tr = np.asarray(trial_deviator, dtype=float)
        ratio, relaxation, _ = self.step_coefficients(s_tr, pressure, dt)
        loaded = relaxation > 0.0
        capped = np.maximum(relaxation * np.maximum(np.asarray(fluidity, dtype=float), 0.0),
                            ratio / self.mu_dynamic - 1.0)
        # Without compression a trial deviator is removed whole, as by the local return; none leaves the cell
        # elastic (a stress-free state keeps its full stiffness in the next Impl-Ex solve).
        unloaded = np.where(norm(s_tr) > 0.0, MAX_MULTIPLIER, 0.0)
        multiplier = np.where(loaded, capped, unloaded)
        alpha = 1.0 / (1.0 + multiplier)
        s = alpha[..., None] * s_tr
        return StressUpdate(deviatoric_stress=s, elastoplastic_deviator=s, multiplier=multiplier,
                            plastic_factor=alpha, yield_function=self.yield_function(s, pressure))
