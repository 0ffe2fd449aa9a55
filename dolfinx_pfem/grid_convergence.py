"""Grid convergence of one scalar answer from three meshes: observed order, Richardson value and Roache's
grid-convergence index (GCI), the discretisation error bar of a headline number.

Meshes 1 (fine), 2 and 3 (coarse) have cell sizes h1 < h2 < h3, refinement ratios r21 = h2/h1, r32 = h3/h2,
and answers f1, f2, f3. With the changes e21 = f2 − f1 and e32 = f3 − f2, the convergence ratio
R = e21/e32 says how the answer converges: 0 < R < 1 monotonically, −1 < R < 0 oscillating, |R| ≥ 1 not at
all. The observed order p solves (the fixed point of Celik et al., J. Fluids Eng. 130, 2008, for unequal
ratios; s = sign R)

    p = |ln|e32/e21| + ln((r21ᵖ − s)/(r32ᵖ − s))| / ln r21,

the Richardson value is f_ext = (r21ᵖ f1 − f2)/(r21ᵖ − 1), and the fine mesh's GCI, an absolute error bar in
the answer's own unit, is

    U = F_s |e21| / (r21ᵖ − 1).

Which p and safety factor F_s are used (Oberkampf & Roy 2010, §8.6): in the asymptotic range, a monotone
convergence whose observed order lies within 10 % of the scheme's formal order, the observed p with
F_s = 1.25; otherwise F_s = 3 with p clipped to [0.5, formal order] (monotone), or the formal order
(oscillating or not converging: the bar is then the two-mesh estimate of the finest pair, and `converging`
says so).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

#: Safety factors of the GCI: three meshes in the asymptotic range, and everything else.
SAFETY_ASYMPTOTIC = 1.25
SAFETY_CONSERVATIVE = 3.0
#: The observed order is "in the asymptotic range" within this share of the formal order.
ORDER_TOLERANCE = 0.1
#: Lowest order used for a bar (below it, a monotone sequence says little about its limit).
LOWEST_ORDER = 0.5


@dataclass(frozen=True)
class GridConvergence:
    """The error bar of the fine mesh's answer `value` (same unit as the answer; `relative`: over |value|)."""

    value: float
    error_bar: float
    relative: float
    extrapolated: float
    observed_order: float | None     # None when the answers do not converge monotonically
    order_used: float
    safety_factor: float
    convergence: str                 # "monotone", "oscillating" or "diverging"
    asymptotic: bool                 # monotone and observed order within ORDER_TOLERANCE of the formal order
    convergence_ratio: float         # R = e21 / e32

    def as_dict(self) -> dict:
        return asdict(self)


def observed_order(f1: float, f2: float, f3: float, r21: float, r32: float, iterations: int = 200) -> float:
    """The order p of the three answers (fine to coarse) at refinement ratios r21, r32 (> 1), by fixed-point
    iteration; equal ratios give p = ln|e32/e21| / ln r in one step. Raises ValueError for a zero change."""
    e21, e32 = f2 - f1, f3 - f2
    if e21 == 0.0 or e32 == 0.0:
        raise ValueError("observed_order: two meshes give the same answer; the order is undefined")
    sign = 1.0 if e32 / e21 > 0 else -1.0
    ratio = math.log(abs(e32 / e21))
    order = abs(ratio) / math.log(r21)
    for _ in range(iterations):
        shift = math.log((r21**order - sign) / (r32**order - sign)) if order > 0 else 0.0
        updated = abs(ratio + shift) / math.log(r21)
        if abs(updated - order) < 1e-12 * max(1.0, order):
            return updated
        order = updated
    return order


def grid_convergence(sizes: tuple[float, float, float], values: tuple[float, float, float],
                     formal_order: float = 1.0) -> GridConvergence:
    """The GCI of the finest answer of three meshes. `sizes` and `values` in any order (sorted here by size);
    the sizes must differ by ratios > 1. `formal_order` is the scheme's order in h for this answer."""
    if len(sizes) != 3 or len(values) != 3:
        raise ValueError("grid_convergence: give three sizes and three values")
    if not all(math.isfinite(v) for v in (*sizes, *values)):
        raise ValueError(f"grid_convergence: sizes {sizes} and values {values} must be finite")
    (h1, f1), (h2, f2), (h3, f3) = sorted(zip(sizes, values))
    if not (0 < h1 < h2 < h3):
        raise ValueError(f"grid_convergence: sizes {sizes} must be positive and distinct")
    r21, r32 = h2 / h1, h3 / h2
    e21, e32 = f2 - f1, f3 - f2
    ratio = e21 / e32 if e32 != 0.0 else math.inf
    if e21 == 0.0:
        # The two finest agree exactly: no measurable discretisation error between them.
        return GridConvergence(f1, 0.0, 0.0, f1, None, formal_order, SAFETY_CONSERVATIVE,
                               "monotone" if e32 != 0.0 else "diverging", False, 0.0)
    if 0.0 < ratio < 1.0:
        convergence = "monotone"
    elif -1.0 < ratio < 0.0:
        convergence = "oscillating"
    else:
        convergence = "diverging"
    order = observed_order(f1, f2, f3, r21, r32) if convergence == "monotone" else None
    asymptotic = order is not None and abs(order - formal_order) <= ORDER_TOLERANCE * formal_order
    if asymptotic:
        used, safety = order, SAFETY_ASYMPTOTIC
    elif order is not None:
        used, safety = min(max(order, LOWEST_ORDER), formal_order), SAFETY_CONSERVATIVE
    else:
        used, safety = formal_order, SAFETY_CONSERVATIVE
    gain = r21**used - 1.0
    bar = safety * abs(e21) / gain
    extrapolated = f1 - e21 / gain
    relative = bar / abs(f1) if f1 != 0.0 else math.inf
    return GridConvergence(f1, bar, relative, extrapolated, order, used, safety, convergence, asymptotic, ratio)
