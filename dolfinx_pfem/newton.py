"""The implicit scheme's Newton method on one mesh: the linearised return-mapped deviator, the iterations and
their line search.

The implicit step solves F(Δu, p) = 0 with the deviator s_{n+1} returned to the yield surface at (Δu, p)
(Drucker–Prager, whose return map has a consistent tangent). The residual carries the return-mapped deviator s_k
at the Newton iterate (Δu_k, p_k) plus its linearisation T·(s_trial(Δu) − s_trial(Δu_k)) + t_p (p − p_k): equal
to s_k at the iterate, so the residual is exact, and ufl.derivative gives the consistent Jacobian wherever s
enters (deviatoric work and the contact traction alike). Guarded by tests/test_schemes.py.
"""

from __future__ import annotations

from typing import Callable

import numpy as np
import ufl
from dolfinx import fem

from dolfinx_pfem.forms import mixed_up
from dolfinx_pfem.forms.kinematics import tensor_from_vector4


class ReturnMapLinearisation:
    """s_k, T and t_p of the return map at the iterate (Δu_k, p_k), DG0, and the deviator they give.

    Args:
        W, S4, S16: the step's mixed space and its DG0 spaces of 4- and 16-vectors.
        increment, pressure: the step's unknowns (Δu in m, p in Pa, negative in compression) as UFL.
        coefficients: the step's `mixed_up.StepCoefficients`.
    """

    def __init__(self, W, S4, S16, increment, pressure, coefficients: mixed_up.StepCoefficients):
        self.iterate = fem.Function(W, name="iterate")
        self.deviator_iterate = fem.Function(S4, name="deviator_iterate")
        self.ds_dtrial = fem.Function(S16, name="ds_dtrial")
        self.ds_dpressure = fem.Function(S4, name="ds_dpressure")
        self._unknowns = increment, pressure
        self._coefficients = coefficients
        self._iterate_unknowns = ufl.split(self.iterate)
        self._tangent = ufl.as_matrix([[self.ds_dtrial[4 * i + j] for j in range(4)] for i in range(4)])

    def deviator(self, kinematics):
        """The linearised s_{n+1} (Pa) with the strains of `kinematics` (the bulk's or the contact facets')."""
        (increment, pressure), (increment_k, pressure_k) = self._unknowns, self._iterate_unknowns
        return tensor_from_vector4(self.deviator_iterate) + mixed_up.deviator_linearisation(
            kinematics, increment - increment_k, pressure - pressure_k, self._coefficients, self._tangent,
            self.ds_dpressure, increment_k)

    def set(self, deviatoric_stress: np.ndarray, ds_dtrial: np.ndarray, ds_dpressure: np.ndarray,
            iterate: np.ndarray) -> None:
        """Take the return map at the iterate: s_k (cells, 4) in Pa, T (cells, 4, 4) and t_p (cells, 4)
        dimensionless, and the iterate's dofs."""
        self.deviator_iterate.x.array[:] = deviatoric_stress.ravel()
        self.ds_dtrial.x.array[:] = ds_dtrial.ravel()
        self.ds_dpressure.x.array[:] = ds_dpressure.ravel()
        self.iterate.x.array[:] = iterate


def line_search(residual_norm: Callable[[], float], solution: fem.Function, correction: fem.Function,
                norm_before: float, halvings: int = 4) -> float:
    """Backtrack along the Newton correction just applied until ‖F‖ decreases (Armijo, 1e-4); returns ‖F‖.

    `residual_norm` evaluates ‖F‖₂ at `solution`, the iterate after `correction` was subtracted. Plasticity and
    contact switches make the Newton map non-smooth; a full step can then cycle between two states (measured: a
    block sticking on a slope, residual alternating 0.10/0.14 for 60 iterations).
    """
    full = solution.x.array + correction.x.array      # the iterate before the correction
    step = 1.0
    for _ in range(halvings):
        norm = residual_norm()
        if norm < (1.0 - 1e-4 * step) * norm_before:
            return norm
        step *= 0.5
        solution.x.array[:] = full - step * correction.x.array
    return residual_norm()


def newton_iterations(residual_norm: Callable[[], float], correct: Callable[[], int], solution: fem.Function,
                      correction: fem.Function, force_scale: float, tolerance: float,
                      max_iterations: int) -> tuple[int, str]:
    """Newton iterations from the predictor in `solution` until ‖F‖₂ ≤ tolerance × `force_scale` (N; ×‖F₀‖₂ when
    it is 0, without gravity); returns (iterations, why it failed, "" when it converged).

    `residual_norm` evaluates ‖F‖₂ at `solution`; `correct` solves for the correction, subtracts it from
    `solution` and returns the KSP's converged reason. Collective: every rank takes the same branches.
    """
    iterations, converged = 0, False
    norm = residual_norm()
    scale = force_scale if force_scale > 0.0 else max(norm, 1e-300)
    while np.isfinite(norm):
        if norm <= tolerance * scale:
            converged = True
            break
        if iterations == max_iterations:
            break
        reason = correct()
        iterations += 1
        if reason < 0:
            return iterations, f"linear solver failed (KSP reason {reason})"
        norm = line_search(residual_norm, solution, correction, norm)
    if not np.isfinite(norm):
        return iterations, "NaN or Inf in the Newton residual"
    if not converged:
        return iterations, (f"Newton did not converge in {iterations} iterations "
                            f"(relative residual {norm / scale:.3g} > {tolerance:.3g})")
    return iterations, ""
