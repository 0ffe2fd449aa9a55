"""Prescribed rigid motion of a tool: rate histories (:class:`Ramp`) and the pose they give (:class:`Motion`).

One job: from a translation velocity and an angular velocity given as constants, callables of t or ramps (or
their integrals given directly), give a tool's centre ``c(t)``, its velocity, its angle ``θ(t)`` about ``c(t)``
and its angular velocity (rad, counter-clockwise positive), exactly for constants and ramps.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np


class Ramp:
    """A rate ramping from 0 (before ``start``) to ``final`` over ``ramp_time``, constant afterwards.

    ``shape="linear"``: ``f(t) = final·τ/T``; ``shape="smooth"``: ``f(t) = final·(1 − cos πτ/T)/2`` (zero
    acceleration at both ends), ``τ = t − start``. :meth:`integral` is the closed-form ``∫_0^t f``, so a
    :class:`Ramp` given as an angular velocity also gives the angle exactly. ``final`` may be a scalar (ω in rad/s)
    or a vector (a translation velocity in m/s). ``ramp_time = 0`` is a step at ``start``.
    """

    def __init__(self, final, ramp_time: float, shape: str = "linear", start: float = 0.0):
        if ramp_time < 0:
            raise ValueError(f"ramp_time must be ≥ 0, got {ramp_time}")
        if shape not in ("linear", "smooth"):
            raise ValueError(f"shape must be 'linear' or 'smooth', got {shape!r}")
        self.final = np.asarray(final, dtype=float) if np.ndim(final) else float(final)
        self.ramp_time, self.shape, self.start = float(ramp_time), shape, float(start)

    def _fraction(self, tau: float) -> tuple[float, float]:
        """(rate fraction, integral / final) at ``tau = t − start``."""
        T = self.ramp_time
        if tau <= 0.0:
            return 0.0, 0.0
        if tau >= T:
            return 1.0, tau - 0.5 * T
        if self.shape == "linear":
            return tau / T, 0.5 * tau * tau / T
        a = math.pi * tau / T
        return 0.5 * (1.0 - math.cos(a)), 0.5 * (tau - T / math.pi * math.sin(a))

    def __call__(self, t: float):
        return self.final * self._fraction(float(t) - self.start)[0]

    def integral(self, t: float):
        """``∫_0^t f(s) ds`` (the angle for an angular-velocity ramp, the displacement for a velocity ramp)."""
        return self.final * self._fraction(float(t) - self.start)[1]

    def __repr__(self):
        return f"Ramp(final={self.final!r}, ramp_time={self.ramp_time}, shape={self.shape!r}, start={self.start})"


class _History:
    """A rate and its integral from t = 0, from a constant, a callable, a :class:`Ramp`, or a given integral."""

    def __init__(self, rate=None, integral: Callable | None = None, size: int = 1):
        self.size = size
        zero = 0.0 if size == 1 else np.zeros(size)
        if rate is None and integral is None:
            self.rate_fn, self.integral_fn = (lambda t: zero), (lambda t: zero)
            return
        if rate is not None and not callable(rate):
            c = float(rate) if size == 1 else np.asarray(rate, dtype=float).reshape(size)
            self.rate_fn = lambda t: c
            self.integral_fn = integral or (lambda t: c * float(t))
            return
        if rate is None:  # integral given, rate by central differences
            def rate_fn(t):
                h = 1e-6 * max(1.0, abs(float(t)))
                return (np.asarray(integral(t + h)) - np.asarray(integral(t - h))) / (2 * h) if size > 1 else \
                    (float(integral(t + h)) - float(integral(t - h))) / (2 * h)
            self.rate_fn, self.integral_fn = rate_fn, integral
            return
        self.rate_fn = rate
        if integral is not None:
            self.integral_fn = integral
        elif hasattr(rate, "integral"):
            self.integral_fn = rate.integral
        else:
            self.integral_fn = self._quadrature(rate, size)

    @staticmethod
    def _quadrature(rate: Callable, size: int) -> Callable:
        from scipy.integrate import quad

        def integral_fn(t):
            t = float(t)
            if size == 1:
                return quad(lambda s: float(rate(s)), 0.0, t, limit=200, epsabs=1e-13, epsrel=1e-12)[0]
            return np.array([quad(lambda s, i=i: float(np.asarray(rate(s))[i]), 0.0, t, limit=200,
                                  epsabs=1e-13, epsrel=1e-12)[0] for i in range(size)])
        return integral_fn

    def rate(self, t: float):
        return self.rate_fn(t) if self.size == 1 else np.asarray(self.rate_fn(t), dtype=float).reshape(self.size)

    def integral(self, t: float):
        return float(self.integral_fn(t)) if self.size == 1 else \
            np.asarray(self.integral_fn(t), dtype=float).reshape(self.size)


class Motion:
    """Prescribed rigid motion: centre ``c(t) = centre + s(t)`` and rotation ``θ(t)`` about ``c(t)``.

    ``velocity`` (m/s) and ``angular_velocity`` (rad/s, counter-clockwise positive) are each ``None`` (at rest), a
    constant, a callable of t, or a :class:`Ramp`. The displacement ``s(t)`` and the angle ``θ(t)`` are their
    integrals from t = 0 (closed form for constants and ramps, adaptive quadrature for plain callables), unless given
    directly as ``displacement`` / ``angle`` callables (then a missing rate is their numerical derivative). The tool
    geometry is given at ``s = 0, θ = 0``.
    """

    def __init__(self, centre=(0.0, 0.0), velocity=None, angular_velocity=None, *,
                 displacement: Callable | None = None, angle: Callable | None = None):
        self.origin = np.asarray(centre, dtype=float).reshape(2)
        self._v = _History(velocity, displacement, size=2)
        self._w = _History(angular_velocity, angle, size=1)

    def centre(self, t: float) -> np.ndarray:
        return self.origin + self._v.integral(t)

    def velocity(self, t: float) -> np.ndarray:
        return self._v.rate(t)

    def angle(self, t: float) -> float:
        return self._w.integral(t)

    def angular_velocity(self, t: float) -> float:
        return float(self._w.rate(t))
