"""The silo's wall pressures in the designer's frame: the simulation beside EN 1991-4, at rest and in discharge.

From a run's `wall_pressure.csv` (the wall's contact pressure at the wall nodes, every output time; rank 0, no
DOLFINx): the filling pressure is the profile when the gate opens, the discharge pressure the envelope (the
largest value at each height) over the profiles after it. Against them (`eurocode`, depth below the settled
top, γ = ρ g, the wall friction μ, the fill's b1 → φ_i; the angle of repose taken as φ_i):

- EN 1991-4's filling pressure with its own K = 1.1 (1 − sin φ_i), and its discharge pressure C_h p_hf;
- the same law with the K that fits the simulated profile best, and with the lateral pressure ratio measured
  next to the wall (`confinement_summary`).

Deviations are RMS over 5–95 % of the settled height, relative to p_ho = γ (A/U)/μ, the pressure a deep silo
saturates at. The discharge-to-filling ratio is given along the wall (the paper: up to +50 % at the bottom).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from dolfinx_pfem import eurocode
from dolfinx_pfem.scenes.silo.filling import Filling

DESIGN_COLUMNS = ["height_m", "filling_pa", "discharge_envelope_pa", "discharge_over_filling", "en_filling_pa",
                  "en_discharge_pa", "en_filling_fitted_k_pa"]
#: The comparison band, fractions of the settled height.
BAND = (0.05, 0.95)
#: The discharge-to-filling ratio is given where the filling pressure exceeds this fraction of p_ho: near the
#: top, where both are small, a few-kPa transient makes any ratio.
RATIO_FLOOR = 0.25


def _profiles(wall_table: dict[str, np.ndarray]) -> list[tuple[float, np.ndarray, np.ndarray]]:
    """(time s, heights m, wall pressures Pa) per output time, heights ascending."""
    out = []
    for t in np.unique(wall_table["time_s"]):
        rows = wall_table["time_s"] == t
        order = np.argsort(wall_table["height_m"][rows])
        out.append((float(t), wall_table["height_m"][rows][order], wall_table["wall_pressure_pa"][rows][order]))
    return out


def _rms(simulated, model, band, scale) -> float:
    return float(np.sqrt(np.mean((simulated[band] - model[band]) ** 2)) / scale) if band.any() else float("nan")


def fitted_lateral_ratio(depth, pressure, band, law) -> tuple[float, float]:
    """The K in [0.05, 3] that minimises the RMS deviation of `law(depth, K)` from `pressure` over `band`, with
    that RMS (Pa), by golden-section search (the deviation is unimodal in K for these monotone laws)."""
    low, high = 0.05, 3.0
    ratio = (math.sqrt(5.0) - 1.0) / 2.0

    def deviation(k):
        return float(np.sqrt(np.mean((pressure[band] - law(depth[band], k)) ** 2)))

    a, b = high - ratio * (high - low), low + ratio * (high - low)
    fa, fb = deviation(a), deviation(b)
    for _ in range(80):
        if fa < fb:
            high, b, fb = b, a, fa
            a = high - ratio * (high - low)
            fa = deviation(a)
        else:
            low, a, fa = a, b, fb
            b = low + ratio * (high - low)
            fb = deviation(b)
    k = 0.5 * (low + high)
    return k, deviation(k)


def design_pressures(outdir: Path, case, measured_ratio: float) -> dict:
    """Write `wall_pressure_design.csv` and return the comparison's scalars (rank 0; the run's files)."""
    from dolfinx_pfem.scenes.silo.report import read_table

    silo, opening = case.silo, Filling.of(case).opening_time
    profiles = _profiles(read_table(Path(outdir) / "wall_pressure.csv"))
    before = [p for p in profiles if p[0] <= opening * (1 + 1e-9)]
    if not before:
        return {}
    _, height, filling = before[-1]
    top = float(height.max())
    depth = top - height
    unit_weight = case.material.density * case.gravity
    phi = eurocode.friction_angle(case.material.friction if case.material.law == "drucker_prager"
                                  else math.sqrt(2.0) * case.material.mu_static)

    def law(d, k):
        return eurocode.filling_pressure(d, unit_weight, k, silo.wall_friction, silo.diameter, top, phi)

    k_en = eurocode.lateral_pressure_ratio(phi)
    discharge_factor = eurocode.discharge_factor(top, silo.diameter)
    en_filling = law(depth, k_en)
    band = (height > BAND[0] * top) & (height < BAND[1] * top)
    saturation = unit_weight * 0.25 * silo.diameter / silo.wall_friction if silo.wall_friction > 0 else \
        unit_weight * top
    k_fit, rms_fit = fitted_lateral_ratio(depth, filling, band, law)
    after = [p for p in profiles if p[0] > opening * (1 + 1e-9)]
    envelope = np.full(height.shape, np.nan)
    for _, z, pressure in after:
        inside = (height >= z.min()) & (height <= z.max())
        envelope[inside] = np.fmax(envelope[inside], np.interp(height[inside], z, pressure))
    ratio = np.where(filling > RATIO_FLOOR * saturation, envelope / np.where(filling > 0, filling, 1.0), np.nan)
    _write_design_table(Path(outdir) / "wall_pressure_design.csv",
                        [height, filling, envelope, ratio, en_filling, discharge_factor * en_filling,
                         law(depth, k_fit)])
    return {
        "slenderness": eurocode.slenderness(top, silo.diameter), "internal_friction_angle_deg": math.degrees(phi),
        "en_lateral_ratio": k_en, "en_discharge_factor": discharge_factor, "saturation_pressure_pa": saturation,
        "rms_dev_rel_en": _rms(filling, en_filling, band, saturation),
        "fitted_lateral_ratio": k_fit, "rms_dev_rel_fitted": rms_fit / saturation,
        "rms_dev_rel_measured_ratio": _rms(filling, law(depth, measured_ratio), band, saturation)
        if np.isfinite(measured_ratio) else float("nan"),
        "max_over_saturation": float(np.max(filling[band]) / saturation) if band.any() else float("nan"),
        "discharge_over_filling_max": float(np.nanmax(ratio[band])) if np.isfinite(ratio[band]).any()
        else float("nan"),
        "discharge_over_filling_bottom": float(np.nanmean(ratio[band & (height < 0.2 * top)]))
        if np.isfinite(ratio[band & (height < 0.2 * top)]).any() else float("nan"),
    }


def _write_design_table(path: Path, columns: list[np.ndarray]) -> None:
    with open(path, "w", encoding="utf-8") as handle:
        handle.write(",".join(DESIGN_COLUMNS) + "\n")
        for row in zip(*columns):
            handle.write(",".join(f"{value:.9g}" for value in row) + "\n")


def design_figure(outdir: Path, case, design: dict) -> list[str]:
    """`wall_pressure_design.png`: the simulated filling and discharge wall pressures beside EN 1991-4's."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from dolfinx_pfem.scenes.silo.report import read_table

    path = Path(outdir) / "wall_pressure_design.csv"
    if not design or not path.is_file():
        return []
    table = read_table(path)
    fig, ax = plt.subplots(figsize=(5.5, 6.0))
    z = table["height_m"]
    ax.plot(table["filling_pa"] / 1e3, z, "C0-", label="simulation, gate opening")
    if np.isfinite(table["discharge_envelope_pa"]).any():
        ax.plot(table["discharge_envelope_pa"] / 1e3, z, "C3-", label="simulation, discharge envelope")
    ax.plot(table["en_filling_pa"] / 1e3, z, "k--", label=f"EN 1991-4 filling, K = {design['en_lateral_ratio']:.2f}")
    ax.plot(table["en_discharge_pa"] / 1e3, z, "k:",
            label=f"EN 1991-4 discharge, C_h = {design['en_discharge_factor']:.2f}")
    ax.plot(table["en_filling_fitted_k_pa"] / 1e3, z, "C2-.",
            label=f"EN 1991-4 filling, fitted K = {design['fitted_lateral_ratio']:.2f}")
    ax.set_xlabel("horizontal wall pressure (kPa)")
    ax.set_ylabel("height above the floor (m)")
    ax.set_title(f"{case.name}: {design['slenderness']} silo, μ_wall = {case.silo.wall_friction}")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(Path(outdir) / "wall_pressure_design.png", dpi=120)
    plt.close(fig)
    return ["wall_pressure_design.png"]
