"""Convergence under mesh refinement of one scalar answer: successive changes, observed order, Richardson value."""

from __future__ import annotations

import math


def refinement_table(sizes: list[float], values: list[float]) -> dict:
    """For an answer computed at mesh sizes `sizes` (any order): the successive relative changes from coarse
    to fine, and from the three finest sizes whether the changes shrink, the observed order p and the
    Richardson-extrapolated value v₃ + (v₃ − v₂)/(rᵖ − 1) (r the geometric mean of the two size ratios).

    The order and the extrapolation are given only when the three finest values change monotonically with
    shrinking steps, and the extrapolation only for p ≥ 0.5 (below that it means nothing)."""
    pairs = sorted(zip(sizes, values), key=lambda pair: -pair[0])
    sizes = [size for size, _ in pairs]
    values = [value for _, value in pairs]
    successive = [{"from_size": a, "to_size": b, "size_ratio": a / b, "change_rel": (vb - va) / va}
                  for a, b, va, vb in zip(sizes, sizes[1:], values, values[1:])]
    table = {"sizes": sizes, "values": values, "successive": successive}
    if len(values) >= 3:
        d1, d2 = values[-2] - values[-3], values[-1] - values[-2]
        ratio = math.sqrt(successive[-2]["size_ratio"] * successive[-1]["size_ratio"])
        table["monotone"] = d1 * d2 > 0
        table["contracting"] = abs(d2) < abs(d1)
        if d1 * d2 > 0 and abs(d2) < abs(d1):
            order = math.log(abs(d1 / d2)) / math.log(ratio)
            table["observed_order"] = order
            if order >= 0.5:
                table["richardson_value"] = values[-1] + d2 / (ratio**order - 1.0)
    return table
